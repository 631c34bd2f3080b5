"""The README's measured numbers, generated from committed results (``wam-ofc readme``).

The README quotes two kinds of figures, both produced by commands and committed under ``reference/``:

* ``reference/results.json``: ``wam-ofc reproduce --out reference`` (the reproduction, seed 0);
* ``reference/bench_ilqg.jsonl``: ``python bench/ilqg_speed.py > reference/bench_ilqg.jsonl`` (solver speed
  and optimality against Crocoddyl).

:func:`update_readme` rewrites the blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``
in the README from those files, so that no number there is typed by hand; ``wam-ofc readme --check``
(run by the tests) fails when the README and the committed results disagree.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

__all__ = ["BLOCKS", "bench_tables", "claims_list", "load_bench", "reproduction_table", "update_readme"]

_TASK_LABEL = {"wam4": "4-DoF (II)", "wam7": "7-DoF (III)", "wam7pose": "7-DoF pose (IV)"}


def _pm(stat: dict, digits: int = 2) -> str:
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"


def reproduction_table(results: dict) -> str:
    """The README's headline table (ILQG on the plant against the paper's hardware numbers) from a
    ``results.json`` dict of :func:`wam_ofc_gym.reproduce.reproduce`."""
    from .reproduce import PAPER

    lines = ["| task | target | error [mm] sim / paper | energy Σ\\|u\\| [N·m] sim / paper | "
             "ILQG iterations (coarse + fine) / paper | plan solve time [s] | total cost v* executed / plan |",
             "|---|---|---|---|---|---|---|"]
    for key, rows in results["tasks"].items():
        for target, row in rows.items():
            a = row["ilqg"]
            paper = PAPER[key].get(target, {})
            pe = paper.get("target_error_mm")
            err = f"{_pm(a['target_error_mm'])} / " + (f"{pe[0]:.2f} ± {pe[1]:.2f}" if pe else "–")
            if "yaw_error" in a:
                err += "; ypr " + " / ".join(f"{a[n]['mean']:.4f}" for n in ("yaw_error", "pitch_error", "roll_error"))
                err += " rad"
            pn = paper.get("energy_abs")
            energy = f"{a['energy_abs']['mean']:.0f} / " + (f"{pn[0]:.0f}" if pn else "–")
            p = results["plans"][key][target]
            it = f"{p['coarse_iterations']} + {p['iterations']}" if "coarse_iterations" in p else f"{p['iterations']}"
            lines.append(f"| {_TASK_LABEL.get(key, key)} | {target} | {err} | {energy} | {it} / "
                         f"{paper.get('iterations', '–')} | {p['solve_time']:.2f} | "
                         f"{_pm(a['total_cost'], 1)} / {p['cost']:.1f} |")
    return "\n".join(lines)


def claims_list(results: dict) -> str:
    """The claims of :func:`wam_ofc_gym.reproduce.check_claims` as a bullet list (held or not, measured)."""
    return "\n".join(f"- **{'held' if c['held'] else 'not held'}**: {c['claim']}: {c['detail']}"
                     for c in results.get("claims", []))


def load_bench(path: str | Path) -> list[dict]:
    """The JSON lines of ``bench/ilqg_speed.py`` (``Infinity`` allowed)."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def _t(v) -> str:
    return "never" if v is None or (isinstance(v, float) and math.isinf(v)) else f"{v:.2f}"


def _secs(v) -> str:
    return "never" if v is None or (isinstance(v, float) and math.isinf(v)) else f"in {v:.2f} s"


def bench_tables(lines: list[dict]) -> str:
    """The README's solver tables from the lines of ``bench/ilqg_speed.py``: the Crocoddyl peer problem,
    the real tasks' speed, the per-phase ratios and the default plans' optimality."""
    out = []
    peers = [ln for ln in lines if ln.get("case") == "crocoddyl_peer" and "skipped" not in ln]
    if peers:
        out += ["| peer problem | solver | final cost | iterations | time to 1 % of best [s] | ms / iteration |",
                "|---|---|---|---|---|---|"]
        for ln in peers:
            for name in ("ours", "ours_cold", "fddp", "boxfddp"):
                s = ln.get(name)
                if s:
                    out.append(f"| {ln['dof']}-DoF (best {ln['best_cost']:.2f}) | {name} | {s['final_cost']:.2f} | "
                               f"{s['iterations']} | {_t(s['time_to_1pct_s'])} | {s['ms_per_iteration']:.1f} |")
        out.append("")
        for ln in peers:
            other = ln.get("time_to_other_final_cost", {})
            out.append(f"{ln['dof']}-DoF: ours / FDDP time to within 1 % of the best: {_t(ln['ratio_time_to_1pct'])} "
                       f"(0 when FDDP never gets there); ours reaches FDDP's final cost "
                       f"{_secs(other.get('ours_to_fddp_final_s'))}, FDDP reaches ours "
                       f"{_secs(other.get('fddp_to_ours_final_s'))}; time per iteration ours / FDDP "
                       f"{ln['ratio_per_iteration']:.2f} (single-threaded both, 1-min load {ln['load_avg_1min']:.2f}).")
        out.append("")
    speed = [ln for ln in lines if ln.get("case") == "real_speed"]
    if speed:
        out += ["| real task (friction on) | default plan time [s] | iterations | 1-min load |", "|---|---|---|---|"]
        out += [f"| {ln['env']} {ln['target']} | {ln['time_s']:.2f} | {ln['iterations']} | {ln['load_avg_1min']:.2f} |"
                for ln in speed]
        out.append("")
    for ln in (ln for ln in lines if ln.get("case") == "phases"):
        out.append(f"Per phase, 7-DoF N = 800, ratio to the floor measured in the same run: linearisation "
                   f"{ln['linearize_ratio']:.2f} (bare mjd_transitionFD × N), closed-loop rollout {ln['rollout_ratio']:.2f} "
                   f"(raw mj_step × N), backward pass {ln['backward_ratio']:.2f} (compiled Riccati recursion).")
        out.append("")
    opt = [ln for ln in lines if ln.get("case") == "default_optimality"]
    if opt:
        out += ["| task | default plan cost | best of cold / multires / warm / long tight | within [%] | strategy |",
                "|---|---|---|---|---|"]
        out += [f"| {ln['env']} {ln['target']} | {ln['default']['cost']:.3f} | {ln['best_cost']:.3f} | "
                f"{ln['default_within_pct']:.3f} | {ln['default'].get('strategy', '')} |" for ln in opt]
    return "\n".join(out).rstrip()


#: README blocks and the function generating each (from the reproduction results and the bench lines).
BLOCKS = {
    "reproduction": lambda results, bench: reproduction_table(results) + "\n\n" + (
        f"Wall time of the run: {results['meta'].get('wall_time_s', 0):.0f} s."),
    "claims": lambda results, bench: claims_list(results),
    "solver": lambda results, bench: bench_tables(bench),
}


def update_readme(readme: str | Path, results: str | Path, bench: str | Path, check: bool = False) -> bool:
    """Rewrite the generated blocks of ``readme`` from ``results`` (results.json) and ``bench`` (JSON lines).

    Returns True when the README was (``check=False``) or would be (``check=True``) left unchanged.
    """
    readme = Path(readme)
    text = readme.read_text()
    res = json.loads(Path(results).read_text())
    lines = load_bench(bench)
    new = text
    for name, make in BLOCKS.items():
        pat = re.compile(rf"(<!-- generated:{name} -->\n)(.*?)(<!-- /generated:{name} -->)", re.S)
        if not pat.search(new):
            raise ValueError(f"{readme}: no <!-- generated:{name} --> ... <!-- /generated:{name} --> block")
        new = pat.sub(lambda m: m.group(1) + make(res, lines) + "\n" + m.group(3), new)
    if not check and new != text:
        readme.write_text(new)
    return new == text
