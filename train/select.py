"""Pick a run's agent by its cost on held-out validation targets, never on the paper's test targets.

    python -m train.select runs/WamReach4-v0__guided__1 [--n-targets 50] [--trials 3] [--seed 123]

Candidates: ``agent_bc.zip`` (if any), every ``checkpoints/agent_<n>_steps.zip`` and ``agent.zip``. Each runs
``--trials`` noisy episodes (the reproduction's trial variation,
:func:`~wam_ofc_gym.rollout.trial_perturbations`, the same seeds for every candidate) to each of ``--n-targets``
targets drawn (seeded) from the training box :data:`~wam_ofc_gym.tasks.RANDOM_TARGET_BOX` (``--trials 0``: one
noise-free episode each, the earlier rule). The README's table scores noisy trials, and an agent can be good
noise-free yet fragile under the trial noise, so the selection scores the same kind of episode. The candidate
with the lowest mean total cost is copied to
``<run>/agent_selected.zip`` with its sidecar. One JSON line per candidate, then the choice; ``selection.json``
also keeps each candidate's per-episode costs (``validation_costs``, target-major). A larger ``--n-targets``
with the same seed extends the smaller set: its first ``n`` targets and their trial seeds are the smaller
set's, so a selection on 20 targets can be recomputed from one on 50. The paper's
targets are evaluated too, for information only; SB3's ``best_model.zip`` of the run was picked *on* the
paper's targets by ``EvalCallback`` and is therefore an optimistic number.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from train.common import PAPER_TARGETS
from train.evaluate import run_episode
from wam_ofc_gym.rl_agents import checkpoint_decisions


def validation_targets(n: int, seed: int) -> list[np.ndarray]:
    """``n`` (3,) target positions (m) drawn with ``default_rng(seed)`` from the training box."""
    from wam_ofc_gym.tasks import random_positions

    return list(random_positions(n, np.random.default_rng(seed)))


def validation_episodes(n_targets: int, trials: int, seed: int) -> list[tuple[np.ndarray, int]]:
    """The (target (3,) m, reset seed) pairs every candidate runs: ``trials`` seeds per target (``trials=0``: one
    noise-free episode per target, seed 0), all derived from ``seed``."""
    from wam_ofc_gym.rollout import trial_seeds

    if not isinstance(trials, int) or trials < 0:
        raise ValueError(f"trials must be an integer >= 0, got {trials!r}")
    targets = validation_targets(n_targets, seed)
    if trials == 0:
        return [(t, 0) for t in targets]
    seeds = trial_seeds(seed, trials * n_targets)
    return [(t, seeds[i * trials + j]) for i, t in enumerate(targets) for j in range(trials)]


def checkpoints(run: Path) -> list[Path]:
    """The run's ``checkpoints/agent_<n>_steps.zip`` files by step."""
    return sorted((run / "checkpoints").glob("agent_*_steps.zip"), key=lambda p: checkpoint_decisions(p.name))


def candidates(run: Path) -> list[Path]:
    """The run's model files in training order: imitation-only, checkpoints by step, final."""
    ckpts = checkpoints(run)
    files = [run / "agent_bc.zip"] + ckpts + [run / "agent.zip"]
    return [f for f in files if f.exists()]


def main(argv=None) -> dict:
    """Command line: evaluate the candidates, copy the best to ``agent_selected.zip``; returns the choice."""
    from wam_ofc_gym.fileio import atomic_open
    from wam_ofc_gym.policies.sb3 import SB3Policy
    from wam_ofc_gym.rollout import trial_perturbations
    from wam_ofc_gym.wrappers import RLEnvSpec

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run directory written by train/*.py")
    p.add_argument("--n-targets", type=int, default=50,
                   help="validation targets (default 50: with 20, an agent's failures on a part of the box the set "
                        "missed went unseen)")
    p.add_argument("--trials", type=int, default=3,
                   help="noisy episodes per validation target (default 3; 0: one noise-free episode each)")
    p.add_argument("--seed", type=int, default=123, help="seed of the validation targets and trials (default 123)")
    a = p.parse_args(argv)
    run = Path(a.run)
    files = candidates(run)
    if not files:
        raise SystemExit(f"no agent files in {run}")
    episodes = validation_episodes(a.n_targets, a.trials, a.seed)  # checked before any evaluation
    rows = []
    for f in files:
        policy = SB3Policy.load(f)
        env = policy.make_env()
        noise = trial_perturbations(int(env.unwrapped.model.nv)) if a.trials else None
        val = [run_episode(env, policy, t, s, noise)["total_cost"] for t, s in episodes]
        paper = [run_episode(env, policy, t)["total_cost"] for t in PAPER_TARGETS]
        rows.append({"file": str(f.relative_to(run)), "validation_mean_cost": round(float(np.mean(val)), 2),
                     "validation_median_cost": round(float(np.median(val)), 2),
                     "validation_max_cost": round(float(np.max(val)), 2),
                     "paper_mean_cost": round(float(np.mean(paper)), 2),
                     "paper_costs": dict(zip(PAPER_TARGETS, (round(float(c), 2) for c in paper))),
                     "validation_costs": [round(float(c), 2) for c in val]})  # episode order: target-major
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "validation_costs"}), flush=True)
    best = min(rows, key=lambda r: r["validation_mean_cost"])
    src = run / best["file"]
    dst = run / "agent_selected.zip"
    with atomic_open(dst, "wb") as f:  # an earlier selection is replaced only by a complete file
        f.write(src.read_bytes())
    RLEnvSpec.load(src).save(dst)
    choice = {"selected": best["file"], "copied_to": str(dst), "validation_targets": a.n_targets,
              "validation_trials": a.trials, "seed": a.seed}
    with atomic_open(run / "selection.json", "w") as f:  # read by train/ship.py
        f.write(json.dumps({**choice, "candidates": rows}, indent=1) + "\n")
    print(json.dumps(choice))
    return choice


if __name__ == "__main__":
    main()
