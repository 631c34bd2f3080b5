"""The README's measured numbers, generated from committed results (``wam-ofc readme``).

The README quotes two kinds of figures, both produced by commands and committed under ``reference/``:

* ``reference/results.json``: ``wam-ofc reproduce --out reference`` (the reproduction, seed 0);
* ``reference/bench_ilqg.jsonl``: ``python bench/ilqg_speed.py > reference/bench_ilqg.jsonl`` (solver speed
  and optimality against Crocoddyl);
* ``reference/bench_env.jsonl`` (beside it): ``(python bench/env_speed.py; python bench/ppo_vec_speed.py) >
  reference/bench_env.jsonl`` (env and vector env throughput, PPO decisions/s; :func:`throughput_tables`).
* ``reference/library_warm_wam4.json`` / ``_wam7.json`` (beside it): ``python bench/library_warm.py --lib LIB
  --held-out 20 > ...`` (library-warm against cold solves; :func:`library_table`).
* ``reference/workers2/results.json`` (beside ``results.json``): ``wam-ofc reproduce --out reference/workers2
  --workers 2`` (the same reproduction on a 2-process LocalCluster; :func:`parallel_table`).
* ``reference/rl/results.json`` and ``agents/*.train.json``: the shipped RL agents
  (:mod:`wam_ofc_gym.report_rl`).

:func:`update_readme` rewrites the blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``
in the README from those files, so that no number there is typed by hand; ``wam-ofc readme --check``
(run by the tests) fails when the README and the committed results disagree.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

__all__ = ["BLOCKS", "ENV_BENCH", "LIBRARY_BENCH", "PARALLEL_RESULTS", "bench_tables", "claims_list", "library_table",
           "load_bench", "mpc_table", "parallel_table", "parallel_why", "reproduction_table", "throughput_tables",
           "update_readme"]

#: File name of the throughput bench lines, looked up beside the solver bench file.
ENV_BENCH = "bench_env.jsonl"
#: Files of ``bench/library_warm.py``'s JSON line per arm, looked up beside the solver bench file.
LIBRARY_BENCH = ("library_warm_wam4.json", "library_warm_wam7.json")
#: ``bench/dask_overhead.py``'s lines, looked up beside the solver bench file.
OVERHEAD_BENCH = "bench_dask_overhead.jsonl"
#: The reproduction run on 2 workers, looked up beside ``results.json``.
PARALLEL_RESULTS = Path("workers2") / "results.json"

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


def mpc_table(results: dict) -> str:
    """The README's receding-horizon table (every task: ILQG-MPC beside plain ILQG and the best other
    controller, its plans' honesty and replan times), then the push and the ablation, from ``results.json``."""
    from .mpc_study import ABLATION
    from .reproduce import CONTROLLERS, LABELS

    def ordered(row: dict, order) -> list:
        order = list(order)
        return sorted(row.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order))

    lines = ["| task | target | total cost v*: ILQG-MPC / plain ILQG / best other | ILQG-MPC error [mm] | "
             "final max abs(q̇) [rad/s] | noise-free executed / first plan | replan mean / max [ms] (from the start) | "
             "episode [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for key, rows in results["tasks"].items():
        for target, row in rows.items():
            a = row["ilqg_mpc"]
            others = {c: v["total_cost"]["mean"] for c, v in row.items() if c not in ("ilqg_mpc", "ilqg")}
            best = min(others, key=others.get)
            m = results["mpc"][key][target]
            lines.append(f"| {_TASK_LABEL.get(key, key)} | {target} | {_pm(a['total_cost'], 1)} / "
                         f"{row['ilqg']['total_cost']['mean']:.1f} / {others[best]:.1f} {LABELS.get(best, best)} | "
                         f"{_pm(a['target_error_mm'])} | {a['final_joint_speed']['mean']:.4f} | "
                         f"{m['noise_free_ratio']:.3f} | {1e3 * m['replan_time_mean_s']:.0f} / "
                         f"{1e3 * m['replan_time_max_s']:.0f} ({1e3 * m['start_replan_s']:.0f}) | "
                         f"{m['episode_wall_s']:.1f} |")
    push = results.get("push")
    if push:
        p = push["push"]
        lines += ["", f"Push ({-p['force'][2]:.0f} N down on `{p['body']}`, {1e3 * p['duration']:.0f} ms at "
                  f"t = {p['start']} s, {push['n_trials']} trials), target error [mm] / total cost:"]
        for key, row in push["tasks"].items():
            lines.append(f"- {_TASK_LABEL.get(key, key)} center: " + ", ".join(
                f"{LABELS.get(c, c)} {v['target_error_mm']['mean']:.2f} / {v['total_cost']['mean']:.0f}"
                for c, v in ordered(row, CONTROLLERS)))
    abl = results.get("ablation")
    if abl:
        lines += ["", f"What carries it (center targets, {abl['n_trials']} trials), total cost: "]
        for key, row in abl["tasks"].items():
            lines.append(f"- {_TASK_LABEL.get(key, key)}: " + ", ".join(
                f"{c} {v['total_cost']['mean']:.1f}" for c, v in ordered(row, ABLATION)))
        lines += ["", "(" + "; ".join(f"{k}: {v}" for k, v in ordered(abl["variants"], ABLATION)) + ")"]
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


def throughput_tables(lines: list[dict]) -> str:
    """The README's throughput tables from the lines of ``bench/env_speed.py`` and ``bench/ppo_vec_speed.py``:
    env step / raw ``mj_step`` (compiled and Python step, same rounds), the vector env against SyncVectorEnv,
    PPO decisions/s per training stack."""
    out = []
    env = [ln for ln in lines if ln.get("case") == "env_step"]
    if env:
        out += ["| env | frame_skip | env.step / raw mj_step: compiled step | Python step | plant steps/s | 1-min load |",
                "|---|---|---|---|---|---|"]
        for ln in env:
            py = f"{ln['python_ratio']:.3f}" if "python_ratio" in ln else "(anchor)"
            out.append(f"| {ln['env']} | {ln['frame_skip']} | {ln['ratio']:.3f} | {py} | {ln['steps_per_s']} | "
                       f"{ln['load1']:.2f} |")
        out.append("")
    vec = [ln for ln in lines if ln.get("case") == "vector"]
    if vec:
        out += ["| vector env (num_envs) | frame_skip | plant steps/s | / SyncVectorEnv | / SyncVectorEnv, Python step "
                "| 2 threads, steps/s | 1-min load |", "|---|---|---|---|---|---|---|"]
        for ln in vec:
            out.append(f"| {ln['env']} ({ln['num_envs']}) | {ln['frame_skip']} | {ln['steps_per_s']} | "
                       f"{ln['ratio']:.2f} | {ln.get('ratio_to_sync_python', float('nan')):.2f} | "
                       f"{ln['steps_per_s_2threads']} | {ln['load1']:.2f} |")
        out.append("")
    ppo = [ln for ln in lines if ln.get("case") == "ppo"]
    if ppo:
        out += ["| PPO on (n_envs, frame_skip) | decisions/s | 1-min load |", "|---|---|---|"]
        out += [f"| {ln['vec_env']} ({ln['n_envs']}, {ln['frame_skip']}) | {ln['decisions_per_s']:.0f} | "
                f"{ln['load1']:.2f} |" for ln in ppo]
    return "\n".join(out).rstrip()


def library_table(lines: list[dict]) -> str:
    """The README's library table from ``bench/library_warm.py``'s lines (one per arm): median cold, warm
    (``default`` = ``ILQGPolicy(init=LIB)``) and tight-warm solve times, speed-ups and cost gaps."""
    out = ["| arm | library entries | median nearest entry | median solve: cold / default warm / tight warm "
           "| median speed-up: default (tight) | cost gap (warm - cold) / cold: median, worst | warm converged "
           "| 1-min load |", "|---|---|---|---|---|---|---|---|"]
    for ln in lines:
        dft, tight = ln["default"], ln["tight"]
        out.append(f"| {ln['env_id']} | {ln['library_entries']} | {1e3 * ln['median_nearest_m']:.0f} mm | "
                   f"{ln['median_cold_s']:.2f} / {dft['median_s']:.2f} / {tight['median_s']:.2f} s | "
                   f"**{dft['median_speedup']:.1f}x** ({tight['median_speedup']:.1f}x) | "
                   f"{100 * dft['median_gap']:+.3f} %, {100 * dft['max_gap']:+.2f} % | "
                   f"{dft['converged']} of {ln['held_out']} | {ln['loadavg_1min']:.1f} |")
    return "\n".join(out)


def parallel_why(serial_times: dict, parallel_times: dict, overhead: dict | None) -> str:
    """Where the 2-worker run's time goes: each job's slowdown on the workers (``job_times.json`` of both
    runs), the schedule the serial job times would allow, and ``bench/dask_overhead.py``'s summary line."""
    from .cluster import makespan

    js, jp = serial_times["job_s"], parallel_times["job_s"]
    slow = sum(jp.values()) / sum(js.values())
    ms = makespan(sorted(js.values(), reverse=True), 2)
    text = (f"Summed over the {len(js)} jobs, a job took {slow:.2f}x its serial time on the workers. The serial job "
            f"times, longest first on 2 workers, would take {ms:.0f} s ({serial_times['wall_s'] / ms:.2f}x): the rest "
            "of the gap is that slowdown.")
    if overhead is not None:
        m = overhead["median_job_s"]
        # the Dask defaults the workers run without, each timed back on (older bench files lack the trim case)
        back = [f"{m['local1_profiler']:.0f} s with Dask's profiler"] + (
            [f"{m['local1_trim']:.0f} s with its `MALLOC_TRIM_THRESHOLD_`"] if "local1_trim" in m else [])
        text += (f" `python bench/dask_overhead.py` (the {overhead['task']} {overhead['target']} task, {overhead['rounds']} "
                 f"round(s), load {overhead['load1']:.1f}) times one job alone: {m['process']:.0f} s in a plain process, "
                 f"{m['local1']:.0f} s on one Dask worker ({overhead['worker_over_process']:.2f}x), {', '.join(back)} "
                 f"({'both ' if len(back) == 2 else ''}off on the workers `run_jobs` starts); and two at once: "
                 f"{m['process2']:.0f} s each (median) in two plain processes "
                 f"({overhead['two_processes_over_one']:.2f}x: what the two cores cost each other on this job, without "
                 f"Dask), {m['local2']:.0f} s on two workers ({m['local2'] / m['process2']:.2f}x that).")
    return text


def _parallel_why_from_files(serial: Path, parallel: Path, overhead: Path) -> str | None:
    """:func:`parallel_why` from the ``job_times.json`` beside each results file and the last summary line of
    the ``overhead`` bench file (if any); ``None`` without both job-time files."""
    times = [p.with_name("job_times.json") for p in (serial, parallel)]
    if not all(t.exists() for t in times):
        return None
    summaries = [ln for ln in load_bench(overhead) if ln.get("case") == "summary"] if overhead.exists() else []
    return parallel_why(*(json.loads(t.read_text()) for t in times), summaries[-1] if summaries else None)


def parallel_table(serial: dict, parallel: dict, why: str | None = None) -> str:
    """Wall times of the serial reproduction (``serial`` results.json) and of the same run on 2 workers
    (``parallel``), their ratio, and whether the two agree outside their timings
    (:func:`~wam_ofc_gym.compare.without_timings`: every number but wall times, load, place and commit);
    ``why`` (:func:`parallel_why`) is appended."""
    from .compare import without_timings

    same = without_timings(parallel) == without_timings(serial)
    ts, tp = serial["meta"]["wall_time_s"], parallel["meta"]["wall_time_s"]
    return "\n".join([
        "| run | where | wall time | 1-min load at its end |", "|---|---|---|---|",
        f"| `wam-ofc reproduce --out reference` | {serial['meta'].get('where', 'serial')} | {ts:.0f} s | "
        f"{serial['meta']['loadavg_1min']:.1f} |",
        f"| `wam-ofc reproduce --out reference/workers2 --workers 2` | {parallel['meta'].get('where', '?')} | "
        f"{tp:.0f} s | {parallel['meta']['loadavg_1min']:.1f} |",
        "", f"Speed-up {ts / tp:.2f}x; the two results agree apart from timings: "
        f"{'yes, exactly' if same else 'no'} (commits {serial['meta']['git']['commit'][:7]} / "
        f"{parallel['meta']['git']['commit'][:7]})."] + ([] if why is None else ["", why]))


#: README blocks and the function generating each (from the reproduction results and the bench lines).
BLOCKS = {
    "reproduction": lambda results, bench: reproduction_table(results) + "\n\n" + (
        f"Wall time of the run: {results['meta'].get('wall_time_s', 0):.0f} s "
        f"(1-minute load at its end: {results['meta'].get('loadavg_1min', float('nan')):.1f})."),
    "claims": lambda results, bench: claims_list(results),
    "mpc": lambda results, bench: mpc_table(results),
    "solver": lambda results, bench: bench_tables(bench),
}


def update_readme(readme: str | Path, results: str | Path, bench: str | Path, check: bool = False) -> bool:
    """Rewrite the generated blocks of ``readme`` from ``results`` (results.json) and ``bench`` (JSON lines),
    and the ``throughput`` block from :data:`ENV_BENCH` beside ``bench`` when that file exists.

    Returns True when the README was (``check=False``) or would be (``check=True``) left unchanged.
    """
    readme = Path(readme)
    text = readme.read_text()
    res = json.loads(Path(results).read_text())
    lines = load_bench(bench)
    env_bench = Path(bench).with_name(ENV_BENCH)
    new = text
    blocks = dict(BLOCKS)
    if env_bench.exists():
        env_lines = load_bench(env_bench)
        blocks["throughput"] = lambda results, bench: throughput_tables(env_lines)
    lib_files = [Path(bench).with_name(n) for n in LIBRARY_BENCH]
    if all(f.exists() for f in lib_files):
        lib_lines = [ln for f in lib_files for ln in load_bench(f)]
        blocks["library"] = lambda results, bench: library_table(lib_lines)
    par = Path(results).parent / PARALLEL_RESULTS
    if par.exists():
        par_res = json.loads(par.read_text())
        why = _parallel_why_from_files(Path(results), par, Path(bench).with_name(OVERHEAD_BENCH))
        blocks["parallel"] = lambda results, bench: parallel_table(results, par_res, why)
    from .report_rl import (RL_ABLATION_RESULTS, RL_HELDOUT, RL_HELDOUT_TEST, RL_KL_DIRS, RL_RECIPE_DIR, RL_RESULTS,
                            RL_RUN_DIRS, agents_table, heldout_table, kl_table, load_agent_records, recipe_table,
                            rl_table, runs_table)

    for name, rel in (("rl", RL_RESULTS), ("rl_ablation", RL_ABLATION_RESULTS)):
        rl = Path(results).parent / rel
        if rl.exists():
            blocks[name] = lambda results, bench, rl_res=json.loads(rl.read_text()): rl_table(rl_res)
    recipes = Path(results).parent / RL_RECIPE_DIR
    if (recipes / "index.json").exists():
        blocks["rl_recipe"] = lambda results, bench: recipe_table(recipes)
    kl_dirs = [Path(results).parent / d for d in RL_KL_DIRS]
    if all(d.is_dir() for d in kl_dirs):
        blocks["rl_kl"] = lambda results, bench: kl_table(kl_dirs)
    heldout = Path(results).parent / RL_HELDOUT
    if heldout.exists():
        h = json.loads(heldout.read_text())
        test = Path(results).parent / RL_HELDOUT_TEST
        h_test = json.loads(test.read_text()) if test.exists() else None
        blocks["rl_heldout"] = lambda results, bench: heldout_table(h, h_test)
        runs = [Path(results).parent / d for d in RL_RUN_DIRS]
        rl = Path(results).parent / RL_RESULTS
        if rl.exists() and all(d.is_dir() for d in runs):
            blocks["rl_runs"] = lambda results, bench, r=json.loads(rl.read_text()): runs_table(runs, h, r)
    records = load_agent_records(readme.parent / "agents")
    if records:
        blocks["agents"] = lambda results, bench: agents_table(records)
    for name, make in blocks.items():
        pat = re.compile(rf"(<!-- generated:{name} -->\n)(.*?)(<!-- /generated:{name} -->)", re.S)
        if not pat.search(new):
            raise ValueError(f"{readme}: no <!-- generated:{name} --> ... <!-- /generated:{name} --> block")
        new = pat.sub(lambda m: m.group(1) + make(res, lines) + "\n" + m.group(3), new)
    if not check and new != text:
        readme.write_text(new)
    return new == text
