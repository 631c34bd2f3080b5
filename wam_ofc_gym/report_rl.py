"""The README's RL tables, generated from committed files (``wam-ofc readme``).

* ``reference/rl/results.json``: ``wam-ofc reproduce --tasks wam4,wam7 --rl agents --tables-only --out
  reference/rl`` (every controller and every shipped agent, 10 noisy trials per target; :func:`rl_table`);
* ``reference/rl/finetune_ablation/results.json``: the same command over the fine-tuning comparison's agents
  (:data:`RL_ABLATION_RESULTS`, the same :func:`rl_table`);
* ``agents/<name>.train.json``: written by ``python -m train.ship`` beside each shipped agent (how it was
  trained; :func:`agents_table`).
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["RL_ABLATION_RESULTS", "RL_RESULTS", "agents_table", "load_agent_records", "rl_table"]

#: The reproduction run with the shipped agents, looked up beside ``results.json``.
RL_RESULTS = Path("rl") / "results.json"
#: The reproduction run over the fine-tuning comparison's agents (README block ``rl_ablation``).
RL_ABLATION_RESULTS = Path("rl") / "finetune_ablation" / "results.json"

_ARM = {"wam4": "4-DoF (`WamReach4-v0`)", "wam7": "7-DoF (`WamReach7-v0`)", "wam7pose": "7-DoF pose"}
_BASELINES = ("ilqg", "ilqg_mpc", "min_jerk_a", "min_jerk_b", "min_jerk_c", "min_jerk_d")


def _controllers(rows: dict) -> list[str]:
    first = next(iter(rows.values()))
    return [c for c in _BASELINES if c in first] + sorted(c for c in first if c.startswith("rl:"))


def rl_table(results: dict) -> str:
    """Per arm: each controller's total cost v* (mean ± std over the trials) on each target, its ratio to ILQG
    at 500 Hz on each, and its target error, energy and final joint speed (means over the targets)."""
    out = []
    for key, rows in results["tasks"].items():
        targets = list(rows)
        if not any(c.startswith("rl:") for c in rows[targets[0]]):
            continue
        out += [f"**{_ARM.get(key, key)}**, {results['meta']['n_trials']} noisy trials per target (seed "
                f"{results['meta']['seed']}):", "",
                "| controller | " + " | ".join(f"{t}: v*" for t in targets) + " | × ILQG (" + " / ".join(targets)
                + ") | error [mm] | energy [N·m] | final speed [rad/s] |",
                "|---|" + "---|" * (len(targets) + 4)]
        for c in _controllers(rows):
            a = [rows[t][c] for t in targets]
            cost = [x["total_cost"]["mean"] for x in a]
            ratio = [x["total_cost"]["mean"] / rows[t]["ilqg"]["total_cost"]["mean"] for x, t in zip(a, targets)]
            mean = lambda name: sum(x[name]["mean"] for x in a) / len(a)  # noqa: E731
            label = f"`{c[3:]}`" if c.startswith("rl:") else c
            worst = max(ratio)
            out.append(f"| {label} | " + " | ".join(f"{m:.1f} ± {x['total_cost']['std']:.1f}" for m, x in zip(cost, a))
                       + " | " + " / ".join(f"**{r:.2f}**" if r == worst and c.startswith("rl:") else f"{r:.2f}"
                                            for r in ratio)
                       + f" | {mean('target_error_mm'):.1f} | {mean('energy_abs'):.1f} | {mean('final_speed'):.3f} |")
        out.append("")
    return "\n".join(out).rstrip()


def load_agent_records(agent_dir: str | Path) -> list[dict]:
    """The ``*.train.json`` records of ``agent_dir``, by name."""
    return [json.loads(p.read_text()) for p in sorted(Path(agent_dir).glob("*.train.json"))]


def agents_table(records: list[dict]) -> str:
    """How each shipped agent was trained: command, seed, decisions (selected / trained), the mean cost on the
    held-out validation targets of the imitation-only agent, the selected one and the last candidate (does
    fine-tuning keep its gains?) with the episodes they were scored on (``train.select --trials``), wall times and decisions/s on this machine, the 1-minute load at the end of
    training, the file size."""
    out = ["| agent | env | command | seed | selected at / trained decisions | validation v*: imitation / selected / "
           "last | imitation (of which planning) | PPO wall time | decisions/s | 1-min load | file |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        pre = r.get("pretrain_wall_time_s")
        plan = r.get("plan_time_s")
        pre_s = "-" if pre is None else f"{pre / 60:.1f} min" + ("" if plan is None else f" ({plan / 60:.1f} min)")
        curve = r["validation"]["curve"]
        n, trials = r["validation"]["targets"], r["validation"].get("trials", 0)
        episodes = f"{n} targets x {trials} noisy trials" if trials else f"{n} targets, noise-free"
        trained = f"{r['decisions'] / 1e3:.0f}k" + (f" (stopped; planned {r['planned_decisions'] / 1e3:.0f}k)"
                                                    if r.get("stopped_early") else "")
        out.append(f"| `{r['name']}` | {r['env_id']} | `{r['command']}` | {r['seed']} | "
                   f"{r['selected_decisions'] / 1e3:.0f}k / {trained} | {curve[0][1]:.0f} / "
                   f"{r['validation']['mean_cost']:.0f} / {curve[-1][1]:.0f} ({episodes}) | {pre_s} | "
                   f"{r['ppo_wall_time_s'] / 60:.1f} min | {r['decisions_per_s']:.0f} | "
                   f"{r['loadavg_1min'] if r.get('loadavg_1min') is not None else '-'} | {r['bytes'] / 1e6:.2f} MB |")
    return "\n".join(out)
