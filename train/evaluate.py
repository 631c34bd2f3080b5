"""Evaluate a trained agent on the paper's three targets with the raw cost, through the Policy interface.

    python -m train.evaluate runs/WamReach4-v0__sac_main__1/agent.zip [--baseline] [--ilqg]

Prints one JSON line per target: ``target_error_mm``, ``energy_abs`` (N m, the paper's Fig. 6 energy),
``total_cost`` (the paper's v*), for the agent and, with ``--baseline``, for the gravity-compensation-only
controller u = g(q) (the arm stays at q0). The episode runs on the raw env with the model's frame_skip, one
``policy.act`` per env step. ``--ilqg`` adds the paper's controller (ILQG at 500 Hz, the default
:class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`, as ``wam-ofc reproduce`` plans) on the same targets and each agent row gains ``cost_vs_ilqg``, the ratio of the
agent's total cost to ILQG's (the goal of the RL comparison is <= 1.5).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from train.common import PAPER_TARGETS


class GravityHold:
    """Baseline: u = g(q) at every step (holds the arm where it is), N m."""

    def __init__(self, env):
        self.env = env

    def reset(self, obs, info=None):
        """Nothing to plan."""

    def act(self, obs):
        """(nu,) gravity compensation of the current posture, N m."""
        return self.env.unwrapped.gravity_compensation()


def run_episode(env, policy, target, seed: int = 0, perturbations=None) -> dict:
    """One episode to ``target`` (a paper target name or a (3,) position, m); returns the last step's metrics
    (target_error_mm, energy_abs, total_cost) and ``cost_terms``: the total cost split by term (the env's
    ``reward_*`` info, summed and negated). ``perturbations`` (e.g. :func:`~wam_ofc_gym.rollout.trial_perturbations`)
    makes it a noisy trial drawn from the env's generator seeded with ``seed``; ``None``: noise-free."""
    options = {"target": target} if perturbations is None else {"target": target, "perturbations": perturbations}
    obs, info = env.reset(seed=seed, options=options)
    policy.reset(obs, info)
    terminated = truncated = False
    ret = 0.0
    terms: dict[str, float] = {}
    while not (terminated or truncated):
        obs, r, terminated, truncated, info = env.step(policy.act(obs))
        ret += r
        for key, value in info.items():
            if key.startswith("reward_"):
                terms[key[7:]] = terms.get(key[7:], 0.0) - value
    return {
        "target": target, "target_error_mm": round(1e3 * info["target_error"], 3),
        "energy_abs": round(float(info["energy_abs"]), 1), "total_cost": round(float(info["total_cost"]), 2),
        "return_check": bool(np.isclose(-ret, info["total_cost"])),
        "final_speed": round(float(np.linalg.norm(obs[env.unwrapped.obs_slices["qvel"]])), 4),
        "cost_terms": {k: round(v, 2) for k, v in terms.items() if v != 0.0},
    }


def evaluate(policy, env, targets=PAPER_TARGETS, label: str = "rl") -> list[dict]:
    """Metrics of ``policy`` on each of ``targets`` (``label`` names the controller in the rows)."""
    return [{"controller": label, **run_episode(env, policy, t)} for t in targets]


def main(argv=None):
    """Command line: print the JSON lines."""
    from wam_ofc_gym.policies.sb3 import SB3Policy

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model", help="SB3 .zip with its JSON sidecar")
    p.add_argument("--baseline", action="store_true", help="also evaluate u = g(q)")
    p.add_argument("--ilqg", action="store_true", help="also evaluate ILQG at 500 Hz and print cost ratios")
    a = p.parse_args(argv)
    policy = SB3Policy.load(a.model)
    env = policy.make_env()
    rows = evaluate(policy, env)
    if a.ilqg:
        import gymnasium as gym

        from wam_ofc_gym.policies.ilqg import ILQGPolicy
        # the reproduction's planner: the default ILQGPolicy at 500 Hz
        env1 = gym.make(policy.spec.env_id, frame_skip=1)
        ref = evaluate(ILQGPolicy(env1), env1, label="ilqg")
        for row, r in zip(rows, ref):
            row["cost_vs_ilqg"] = round(row["total_cost"] / r["total_cost"], 3)
        rows += ref
    if a.baseline:
        rows += evaluate(GravityHold(env), env, label="gravity_hold")
    for row in rows:
        print(json.dumps(row))
    return rows


if __name__ == "__main__":
    main()
