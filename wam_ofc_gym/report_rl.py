"""The README's RL tables, generated from committed files (``wam-ofc readme``).

* ``reference/rl/results.json``: ``wam-ofc reproduce --tasks wam4,wam7 --rl agents --tables-only --out
  reference/rl`` (every controller and every shipped agent, 10 noisy trials per target; :func:`rl_table`);
* ``reference/rl/finetune_ablation/results.json``: the same command over the fine-tuning comparison's agents
  (:data:`RL_ABLATION_RESULTS`, the same :func:`rl_table`);
* ``reference/rl/recipe_ablation/``: ``train.select`` outputs and ``args.json`` of guided runs with other
  recipes (:data:`RL_RECIPE_DIR`; :func:`recipe_table`);
* ``reference/rl/heldout.json``: ``python -m train.heldout agents/*.zip --out reference/rl/heldout.json``
  (each shipped agent against ILQG on the selection's held-out targets; :data:`RL_HELDOUT`, :func:`heldout_table`);
* ``reference/rl/heldout_test.json``: the same with ``--seed 456 --out reference/rl/heldout_test.json``, on targets
  never used to select a checkpoint or a run (:data:`RL_HELDOUT_TEST`, the test columns of :func:`heldout_table`);
* ``reference/rl/ensft/``, ``reference/rl/ensftkl/``: ``train.select`` outputs and ``args.json`` of the ensembles'
  PPO fine-tuning by KL weight (:data:`RL_KL_DIRS`; :func:`kl_table`);
* ``agents/<name>.train.json``: written by ``python -m train.ship`` beside each shipped agent (how it was
  trained; :func:`agents_table`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .rl_agents import checkpoint_decisions, from_agent_file

__all__ = ["RL_ABLATION_RESULTS", "RL_HELDOUT", "RL_HELDOUT_TEST", "RL_KL_DIRS", "RL_RECIPE_DIR", "RL_RESULTS",
           "agents_table", "heldout_table", "kl_table", "load_agent_records", "recipe_table", "rl_table"]

#: The reproduction run with the shipped agents, looked up beside ``results.json``.
RL_RESULTS = Path("rl") / "results.json"
#: The reproduction run over the fine-tuning comparison's agents (README block ``rl_ablation``).
RL_ABLATION_RESULTS = Path("rl") / "finetune_ablation" / "results.json"
#: Held-out scores of guided runs with other recipes (README block ``rl_recipe``), beside ``results.json``.
RL_RECIPE_DIR = Path("rl") / "recipe_ablation"
#: Each shipped agent against ILQG over the held-out targets (``train.heldout``; README block ``rl_heldout``).
RL_HELDOUT = Path("rl") / "heldout.json"
#: The same on other targets (``train.heldout --seed 456``), never used to select a checkpoint or a run.
RL_HELDOUT_TEST = Path("rl") / "heldout_test.json"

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


def _recipe(args: dict) -> str:
    """A guided run's recipe from its ``args.json`` (its arguments and resolved env settings; flags absent from
    older runs take the values those runs had: 64 independently drawn targets in the box, no hard targets, no augmented
    labels, no hand features, noise-free PPO episodes, GAE λ 0.95)."""
    a = args["args"]
    noisy = args.get("env", {}).get("trial_noise", False)  # the resolved value (flag or hyperparams.yml)
    text = f"{a.get('n_targets', 64)} {a.get('target_design') or 'uniform'} targets"
    if a.get("target_margin", 0):
        text += f" in the box widened by {a['target_margin'] * 1e3:g} mm"
    if a.get("hard_targets", 0):
        text += (f" + {a['hard_targets']} per DAgger round where the student failed "
                 f"(of {a.get('hard_candidates', 128)} fresh ones)")
    if a.get("augment"):
        text += f"; {a['augment']} augmented labels per visited state"
    if a.get("hand_features"):
        text += "; the hand's offset from the target among the features"
    text += (f"; PPO {a['total_timesteps'] / 1e3:.0f}k on {'noisy' if noisy else 'noise-free'} episodes, "
            f"lr {a['finetune_lr']:g}, log std {a['finetune_log_std']:g}")
    if a.get("finetune_target_kl", 0.01) != 0.01:
        text += f", target_kl {a['finetune_target_kl']:g}"
    text += f", GAE λ {a.get('finetune_gae_lambda', 0.95):g}"  # runs before the flag had hyperparams.yml's 0.95
    if not a.get("init_from"):
        return text
    run = Path(a["init_from"])  # the source run directory, or its agent_init.zip
    run = run.parent if run.suffix == ".zip" else run
    return text + f"; fine-tuned from `{run.parent.name}`'s imitation"


def _wall(summary_file: Path) -> str:
    """``"<imitation> + <PPO> min (<load>)"`` from a run's ``summary.json`` (the imitation "-" for an
    ``--init-from`` run, which only loaded one); "-" without the file."""
    if not summary_file.is_file():
        return "-"
    summary = json.loads(summary_file.read_text())
    pre = summary.get("pretrain", {})
    imitation = "-" if "init_from" in pre or "wall_time_s" not in pre else f"{pre['wall_time_s'] / 60:.1f}"
    return f"{imitation} + {summary['wall_time_s'] / 60:.1f} min ({summary.get('loadavg_1min', '-')})"


def recipe_table(directory: str | Path) -> str:
    """One row per run of ``directory/index.json``'s sets and seeds: its recipe (:func:`_recipe`), and the
    held-out validation cost (``train.select``: mean and median over its validation episodes, e.g. 50 targets x
    3 noisy trials, given in their own column) of the imitation, the selected candidate (and its decisions) and the
    last one."""
    directory = Path(directory)
    index = json.loads((directory / "index.json").read_text())
    out = ["| set | seed | recipe | held-out episodes | held-out mean: imitation / selected / last "
           "| median: imitation / selected / last | selected at | wall time: imitation + PPO (1-min load) |",
           "|---|---|---|---|---|---|---|---|"]
    for name in index["sets"]:
        for sel_file in sorted(directory.glob(f"{name}__s*.selection.json")):
            seed = sel_file.name[len(name) + 3:].split(".")[0]
            sel = json.loads(sel_file.read_text())
            args = json.loads((directory / f"{name}__s{seed}.args.json").read_text())
            rows = sel["candidates"]
            chosen = next(c for c in rows if c["file"] == sel["selected"])
            first, last = rows[0], rows[-1]
            steps = checkpoint_decisions(chosen["file"]) or 0
            episodes = (f"{sel['validation_targets']} × {sel['validation_trials']}" if "validation_targets" in sel
                        else "-")
            out.append(f"| `{name}` | {seed} | {_recipe(args)} | {episodes} | {first['validation_mean_cost']:.0f} / "
                       f"**{chosen['validation_mean_cost']:.0f}** / {last['validation_mean_cost']:.0f} | "
                       f"{first['validation_median_cost']:.0f} / {chosen['validation_median_cost']:.0f} / "
                       f"{last['validation_median_cost']:.0f} | {steps / 1e3:.0f}k | "
                       f"{_wall(directory / f'{name}__s{seed}.summary.json')} |")
    return "\n".join(out)


def _reached(record: dict) -> np.ndarray:
    """(n_targets,) bool: the targets of a ``train.heldout`` record that ILQG reaches (not in ``ilqg_missed``)."""
    reached = np.ones(len(record["ilqg_costs"]), dtype=bool)
    reached[record["ilqg_missed"]] = False
    return reached


def _shares(summary: dict) -> str:
    """``"a % / b %"``: the shares within each of :data:`RATIOS` of a :func:`ratio_summary` (or ``train.heldout``
    record)."""
    return " / ".join(f"{100 * summary[f'share_within_{x:g}x']:.0f} %" for x in RATIOS)


def _mean_ratio(record: dict) -> float:
    """A ``train.heldout`` record's mean cost over ILQG's on the same episodes, over the targets ILQG reaches."""
    agent, ilqg = np.asarray(record["agent_costs"], float), np.asarray(record["ilqg_costs"], float)
    keep = _reached(record)
    return float(agent[keep].mean() / ilqg[keep].mean())


def heldout_table(data: dict, test: dict | None = None) -> str:
    """One row per agent of ``train.heldout``'s output (``{"targets_m", "agents": [record, ...]}``): the held-out
    episodes and their seed, the targets ILQG itself misses (left out of the rest), the share of the other targets
    whose mean cost is within 1.2x and 1.5x ILQG's (at 500 Hz, same trials), the median and worst per-target
    ratios with the worst target (m) and the agent's mean cost over ILQG's. ``test``: the same output on other
    targets (another ``--seed``, never used for selection), whose shares and mean ratio per agent (matched by
    file) are added; "-" for an agent it does not score."""
    head = ("| agent | held-out episodes | ILQG misses | targets within 1.2× ILQG | within 1.5× | median ratio "
            "| worst ratio (target, m) | mean ÷ ILQG's |")
    rule = "|---|---|---|---|---|---|---|---|"
    tests = {}
    if test is not None:
        tests = {r["agent"]: r for r in test["agents"]}
        seeds = sorted({r["seed"] for r in test["agents"]})
        head += f" test targets (seed {', '.join(map(str, seeds))}): within 1.2× / 1.5× | mean ÷ ILQG's |"
        rule += "---|---|"
    out = [head, rule]
    for r in data["agents"]:
        worst = ", ".join(f"{v:.3f}" for v in r["worst_target_m"])
        row = (f"| `{Path(r['agent']).stem}` | {r['held_out']}, seed {r['seed']} | {len(r['ilqg_missed'])} "
               f"| {100 * r['share_within_1.2x']:.0f} % | {100 * r['share_within_1.5x']:.0f} % "
               f"| {r['median_ratio']:.2f} | {r['worst_ratio']:.2f} ({worst}) | {_mean_ratio(r):.3f} |")
        if test is not None:
            t = tests.get(r["agent"])
            row += " - | - |" if t is None else f" {_shares(t)} | {_mean_ratio(t):.3f} |"
        out.append(row)
    return "\n".join(out)


#: Cost ratios to ILQG whose share of held-out targets is reported (the issue's goals: 1.2x guided, 1.5x else).
RATIOS = (1.2, 1.5)


def ratio_summary(agent, ilqg, targets, reached=None) -> dict:
    """Per-target ratios of mean costs: ``agent`` and ``ilqg`` (n_targets, trials) costs, ``targets``
    (n_targets, 3) m, ``reached`` (n_targets,) bool, the targets ILQG reaches (default all) -> over those, the
    share within each of :data:`RATIOS` and the median and worst ratio with its target (m); ``ilqg_missed``
    lists the others' indices. ``ratios`` keeps every target's."""
    agent, ilqg = np.asarray(agent, float), np.asarray(ilqg, float)
    if agent.shape != ilqg.shape or agent.ndim != 2 or len(targets) != agent.shape[0]:
        raise ValueError(f"agent {agent.shape} and ilqg {ilqg.shape} costs must both be (n_targets, trials) "
                         f"for {len(targets)} targets")
    reached = np.ones(len(targets), bool) if reached is None else np.asarray(reached, bool)
    if reached.shape != (len(targets),) or not reached.any():
        raise ValueError(f"reached must be ({len(targets)},) bools with at least one True, got {reached!r}")
    ratio = agent.mean(axis=1) / ilqg.mean(axis=1)
    r_ok = ratio[reached]
    worst = int(np.flatnonzero(reached)[np.argmax(r_ok)])
    return {**{f"share_within_{r:g}x": round(float(np.mean(r_ok <= r)), 3) for r in RATIOS},
            "median_ratio": round(float(np.median(r_ok)), 3), "worst_ratio": round(float(ratio[worst]), 3),
            "worst_target_m": [round(float(v), 4) for v in targets[worst]],
            "ilqg_missed": np.flatnonzero(~reached).tolist(), "ratios": ratio.round(4).tolist()}


#: Runs scored beside ILQG on the held-out episodes (README block ``rl_runs``): the 7-DoF arm's runs with the
#: teacher's guard (``wam7_guard``: the +-25 N m box on every joint; ``wam7_box``: a per-joint box, ``--torque-limit``;
#: ``wam7_norm``: ``--bc-normalize``), PPO from scratch (``scratch``: the observation alone; ``scratch_tf``: with the
#: time-to-go features; ``scratch_bc``: and the bounds penalty; ``scratch_bcan``: and the learning rate annealed to 0),
#: the deeper 4-DoF imitations (``deep4``), second imitations of
#: a teacher and their ensembles (``ens4``, ``ens4b``: seed 3's; ``ens7``; ``wam7_members``: today's 7-DoF defaults),
#: the shipped ensembles fine-tuned by PPO (``ensft``) and ``scratch_bcan``'s recipe with one actor pass per
#: minibatch (``scratch_1pass``), the ensembles fine-tuned with a KL penalty toward their start (``ensftkl``) and a
#: second stage of it (``ensft2``), and ``scratch_1pass``'s recipe without the shaping (``scratch_noshape``, today's
#: default, the shipped ppo_wam4_sN) or with it annealed to 0 over the first 30 % (``scratch_anneal``), or with the
#: position potential plus the energy of holding the posture to the end (``scratch_hold``), or today's default with a
#: +-12 N m box instead of 15 (``scratch_tl12``), each set a directory of ``<set>__sN.{args,selection,summary}.json``.
RL_RUN_DIRS = (Path("rl") / "wam7_guard", Path("rl") / "wam7_box", Path("rl") / "wam7_norm", Path("rl") / "scratch",
               Path("rl") / "deep4", Path("rl") / "ens4", Path("rl") / "ens7", Path("rl") / "wam7_members",
               Path("rl") / "ens4b", Path("rl") / "scratch_tf",
               Path("rl") / "scratch_bc", Path("rl") / "scratch_bcan", Path("rl") / "ensft",
               Path("rl") / "scratch_1pass", Path("rl") / "ensftkl", Path("rl") / "ensft2",
               Path("rl") / "scratch_noshape", Path("rl") / "scratch_anneal", Path("rl") / "scratch_hold",
               Path("rl") / "scratch_tl12", Path("rl") / "scratch_box6", Path("rl") / "wam7_margin")

_ENV_TASK = {"WamReach4-v0": "wam4", "WamReach7-v0": "wam7"}


def _heldout_shares(rows: list, sel: dict, heldout: dict, env_id: str) -> str:
    """``"a % / b %"``: :func:`ratio_summary`'s shares within 1.2x / 1.5x of ILQG of ``rows`` (the selected
    candidate's validation costs, target-major) against ``train.heldout``'s ILQG costs on the same episodes for
    ``env_id`` (ILQG's misses left out, as there); "-" where no record has those episodes."""
    rec = next((r for r in heldout["agents"] if r["env_id"] == env_id and r["seed"] == sel["seed"]
                and r["held_out"] == f"{sel['validation_targets']} targets x {sel['validation_trials']} noisy trials"),
               None)
    if rec is None:
        return "-"
    ilqg = np.asarray(rec["ilqg_costs"], dtype=float)
    targets = np.asarray(heldout["targets_m"])
    return _shares(ratio_summary(np.asarray(rows, dtype=float).reshape(ilqg.shape), ilqg, targets, _reached(rec)))


def _run_set(directory: Path):
    """Each run of a set directory of ``<set>__sN.{args,selection,summary}.json``, sorted by file name: (set name,
    seed as written, its ``train.select`` record, its ``args.json`` record). A set name may hold a dot (kl0.1)."""
    for sel_file in sorted(directory.glob("*__s*.selection.json")):
        name, seed = sel_file.name[:-len(".selection.json")].rsplit("__s", 1)
        args = json.loads((directory / f"{name}__s{seed}.args.json").read_text())
        yield name, seed, json.loads(sel_file.read_text()), args


def runs_table(directories: list, heldout: dict, results: dict) -> str:
    """One row per run of each ``directories`` set (:data:`RL_RUN_DIRS`): the teacher's guard (plans replaced /
    targets dropped), the mean cost of DAgger's round-0 teacher rollouts and the range of its student rounds, the
    selected candidate's held-out mean / median and its share of held-out targets within 1.2x / 1.5x of ILQG
    (:func:`_heldout_shares`), its noise-free cost on each paper target over ILQG's mean v* in ``results``
    (``wam-ofc reproduce``'s RL table) and PPO's decisions/s ("-" for what a run did not do)."""
    out = ["| set | seed | guard: replaced / dropped | teacher rollouts, round 0 | student rollouts, rounds ≥ 1 "
           "| selected | held-out mean / median | held-out within 1.2× / 1.5× ILQG "
           "| paper targets, noise-free ÷ ILQG's v* | decisions/s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for directory in map(Path, directories):
        for name, seed, sel, args in _run_set(directory):
            summary = json.loads((directory / f"{name}__s{seed}.summary.json").read_text())
            env_id = args["args"]["env_id"]
            chosen = next(c for c in sel["candidates"] if c["file"] == sel["selected"])
            pre = summary.get("pretrain", {})
            guard = pre.get("guarded")
            guard = "-" if guard is None else " / ".join(
                str(sum(g["action"] == a for g in guard)) for a in ("replaced", "dropped"))
            rounds = [r["rollout_mean_cost"] for r in pre.get("dagger", [])]
            teacher = f"{rounds[0]:.1f}" if rounds else "-"
            student = f"{min(rounds[1:]):.0f}–{max(rounds[1:]):.0f}" if len(rounds) > 1 else "-"
            task = results["tasks"][_ENV_TASK[env_id]]
            paper = " / ".join(f"{c / task[t]['ilqg']['total_cost']['mean']:.2f}"
                               for t, c in chosen["paper_costs"].items())
            at = {"agent_bc.zip": "imitation", "agent.zip": f"{summary.get('decisions', 0) / 1e3:.0f}k (last)"}.get(
                chosen["file"], f"{(checkpoint_decisions(chosen['file']) or 0) / 1e3:.0f}k")
            if summary.get("members"):  # train.ensemble's agent
                at = f"ensemble of {summary['members']}"
            if chosen["file"] == "agent_bc.zip" and from_agent_file(pre.get("init_from")):
                at = "its start"  # fine-tuned from an agent file (train.guided --init-from): no checkpoint better
            rate = summary.get("decisions_per_s", 0)
            out.append(f"| `{directory.name}/{name}` | {seed} | {guard} | {teacher} | {student} | "
                       f"{at} | {chosen['validation_mean_cost']:.0f} / {chosen['validation_median_cost']:.0f} "
                       f"| {_heldout_shares(chosen['validation_costs'], sel, heldout, env_id)} | {paper} "
                       f"| {f'{rate:.0f}' if rate else '-'} |")
    return "\n".join(out)


#: The run sets of :func:`kl_table`: the shipped ensembles fine-tuned by plain PPO (``ensft``) and with a KL
#: penalty toward their start (``ensftkl``), looked up beside ``results.json``.
RL_KL_DIRS = (Path("rl") / "ensft", Path("rl") / "ensftkl")


def kl_table(directories: list) -> str:
    """PPO fine-tuning of an agent file (``train.guided --init-from``) by ``--finetune-kl-coef`` β, from the runs'
    ``<set>__sN.{args,selection}.json`` in ``directories``: one row per start and PPO seed, one column per β, each
    cell the held-out mean cost (``train.select``'s validation episodes) of the selected / the last candidate and
    the selected one's median ("its start" when no checkpoint beat it); then, for each β > 0, a line comparing it
    with β = 0 over the (start, PPO seed) pairs that ran both: the mean of the selected and of the last
    candidates' held-out means and the largest last − selected. Runs from an imitation are left out."""
    runs, starts = {}, {}
    for directory in map(Path, directories):
        for _, _, sel, record in _run_set(directory):
            args = record["args"]
            if not from_agent_file(args.get("init_from")):
                continue
            rows = sel["candidates"]
            chosen = next(c for c in rows if c["file"] == sel["selected"])
            start = Path(args["init_from"]).stem
            starts[start] = rows[0]["validation_mean_cost"]
            runs[(start, args["seed"], float(args.get("finetune_kl_coef") or 0.0))] = (
                chosen["validation_mean_cost"], rows[-1]["validation_mean_cost"], chosen["validation_median_cost"],
                chosen is rows[0])
    betas = sorted({b for _, _, b in runs})
    out = ["| start (its held-out mean) | PPO seed | " + " | ".join(f"β = {b:g}" for b in betas) + " |",
           "|---|---|" + "---|" * len(betas)]
    for start, seed in sorted({(s, n) for s, n, _ in runs}):
        cells = []
        for b in betas:
            r = runs.get((start, seed, b))
            cells.append("-" if r is None else
                         f"{'its start' if r[3] else f'{r[0]:.1f}'} / {r[1]:.1f} (median {r[2]:.0f})")
        out.append(f"| `{start}` ({starts[start]:.1f}) | {seed} | " + " | ".join(cells) + " |")
    lines = []
    for b in (b for b in betas if b > 0):
        pairs = [(s, n) for s, n, x in runs if x == b and (s, n, 0.0) in runs]
        if not pairs:
            continue
        new, old = (np.array([runs[(s, n, x)][:2] for s, n in pairs]) for x in (b, 0.0))
        what = "pair" if len(pairs) == 1 else "pairs"
        lines.append(f"β = {b:g} against β = 0 over the {len(pairs)} (start, PPO seed) {what} that ran both: "
                     f"selected {new[:, 0].mean():.1f} against {old[:, 0].mean():.1f}, "
                     f"last {new[:, 1].mean():.1f} against {old[:, 1].mean():.1f}, largest last − selected {(new[:, 1] - new[:, 0]).max():.1f} against "
                     f"{(old[:, 1] - old[:, 0]).max():.1f}.")
    return "\n".join(out + ([""] + lines if lines else []))
