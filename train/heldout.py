"""Score agents against ILQG over the training box: on how many held-out targets is each within a cost ratio.

    python -m train.heldout agents/guided_wam4_s1.zip [more agents] [--n-targets 50] [--trials 3] [--out FILE]

The README's table compares each agent with ILQG on the paper's three targets only. An imitation's cost varies
from one part of the training box to the next (a good reach beside a poor one), so three targets say little
about how often an agent meets a ratio such as the 1.2x goal. This runs each agent and ILQG at 500 Hz (the
default :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`, as ``wam-ofc reproduce`` plans it) on
:func:`train.select.validation_episodes`: the same held-out targets, noisy trials and seeds as the selection
(never the paper's targets). Per target, the ratio is the agent's mean total cost (the paper's v*, eq. 3) over the
trials divided by ILQG's. A target ILQG itself misses (mean final error over :data:`ILQG_REACH`) is no reference
and is left out of the shares and listed (``ilqg_missed``). One JSON line per agent: the share of targets within
1.2x and 1.5x, the median and worst ratios and the worst target; ``--out`` also writes every target's costs,
ILQG's errors and the ratios (JSON).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from train.evaluate import run_episode
from train.select import validation_episodes
from wam_ofc_gym.report_rl import RATIOS, ratio_summary  # noqa: F401 (RATIOS re-exported)

#: A target where ILQG's mean final error is larger than this (m) is no reference: left out of the shares.
ILQG_REACH = 0.02


def episode_costs(policy, env, episodes: list, perturbations) -> tuple[np.ndarray, np.ndarray]:
    """Total cost (v*) and final target error (m) of ``policy`` on ``env`` for each ``(target (3,) m, seed)``
    of ``episodes``, the ``perturbations`` noisy trial (``None``: noise-free); returns two (len(episodes),)."""
    rows = [run_episode(env, policy, t, s, perturbations) for t, s in episodes]
    return np.array([r["total_cost"] for r in rows]), 1e-3 * np.array([r["target_error_mm"] for r in rows])



def main(argv=None) -> list[dict]:
    """Command line: score each agent against ILQG on the held-out episodes; returns one record per agent."""
    import gymnasium as gym

    import wam_ofc_gym  # noqa: F401 (registers the envs)
    from wam_ofc_gym.fileio import atomic_open
    from wam_ofc_gym.policies.ilqg import ILQGPolicy
    from wam_ofc_gym.policies.sb3 import SB3Policy
    from wam_ofc_gym.rollout import trial_perturbations

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("agents", nargs="+", help="agent files (SB3 zip with its sidecar), e.g. agents/guided_wam4_s1.zip")
    p.add_argument("--n-targets", type=int, default=50, help="held-out targets (default 50, as train.select)")
    p.add_argument("--trials", type=int, default=3, help="noisy trials per target (default 3, as train.select)")
    p.add_argument("--seed", type=int, default=123, help="seed of the targets and trials (default 123, as train.select)")
    p.add_argument("--out", type=Path, default=None, help="write every target's costs and ratios here (JSON)")
    a = p.parse_args(argv)
    if a.n_targets < 1 or a.trials < 1:
        p.error(f"--n-targets and --trials must be >= 1, got {a.n_targets} and {a.trials}")
    missing = [f for f in a.agents if not Path(f).is_file()]
    if missing:
        p.error(f"agents: no such file {missing}")
    episodes = validation_episodes(a.n_targets, a.trials, a.seed)
    targets = np.array([t for t, _ in episodes[::a.trials]])
    ilqg: dict[str, np.ndarray] = {}
    records = []
    for f in a.agents:
        policy = SB3Policy.load(f)
        env = policy.make_env()
        env_id = policy.spec.env_id
        noise = trial_perturbations(int(env.unwrapped.model.nv))
        if env_id not in ilqg:  # ILQG at 500 Hz, once per arm
            ref_env = gym.make(env_id)
            c, e = episode_costs(ILQGPolicy(ref_env), ref_env, episodes, noise)
            ilqg[env_id] = (c.reshape(a.n_targets, a.trials), e.reshape(a.n_targets, a.trials))
        costs = episode_costs(policy, env, episodes, noise)[0].reshape(a.n_targets, a.trials)
        ref, err = ilqg[env_id]
        record = {"agent": str(f), "env_id": env_id, "held_out": f"{a.n_targets} targets x {a.trials} noisy trials",
                  "seed": a.seed, **ratio_summary(costs, ref, targets, err.mean(axis=1) <= ILQG_REACH),
                  "agent_costs": costs.round(2).tolist(), "ilqg_costs": ref.round(2).tolist(),
                  "ilqg_error_m": err.round(5).tolist()}
        records.append(record)
        print(json.dumps({k: v for k, v in record.items() if k not in ("ratios", "agent_costs", "ilqg_costs")}),
              flush=True)
    if a.out is not None:
        with atomic_open(a.out, "w") as fh:
            fh.write(json.dumps({"targets_m": targets.round(6).tolist(), "agents": records}, indent=1) + "\n")
    return records


if __name__ == "__main__":
    main()
