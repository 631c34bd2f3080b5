"""How much of the paper ILQG's execution gap the plant's joint stops cause, per paper task.

    python bench/joint_stops.py --out reference/bench_joint_stops.jsonl

The planner's model has no joint stops (eq. 11); the joint range enters only through eq. 13's soft penalty
(w_pb = 50). For every paper task this plans with the default :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`
(500 Hz, from the nominal start) and prints one JSON line with

* ``plan_cost``: the plan's cost v* on the internal model;
* ``plan_excess_rad``: per joint, how far the plan's q passes the joint range [q_min, q_max] (0 inside);
* ``executed`` / ``executed_without_stops``: the noise-free episode on the plant as it is, and on the same
  plant with its joint stops switched off (``jnt_limited = 0``): total cost, the terminal speed term
  w_v |q̇_K|², final position error (m) and the largest elbow angle reached (rad).

The difference between the two executions is the part of the gap the stops cause; what remains against the
plan is the plant's stiction, which eq. 10's smooth friction does not model. No timings: nothing here is a
speed figure.
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym.policies.ilqg import ILQGPolicy

#: (env id, target name) of the paper's tasks (Tables II-IV).
TASKS = [("WamReach4-v0", t) for t in ("center", "left", "right")] + \
        [("WamReach7-v0", t) for t in ("center", "left", "right")] + \
        [("WamReach7Pose-v0", t) for t in ("front", "down")]


def _execute(env, policy, target) -> dict:
    """One noise-free episode of ``policy`` to ``target``; its cost, terminal speed term, error, elbow peak."""
    obs, info = env.reset(seed=0, options={"target": target})
    policy.reset(obs, info)
    elbow, done = -np.inf, False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs))
        elbow = max(elbow, float(env.unwrapped.data.qpos[3]))
        done = term or trunc
    return {"total_cost": round(float(info["total_cost"]), 2), "terminal_speed_term": round(-float(info["reward_velocity"]), 2),
            "error_m": round(float(info["distance"]), 5), "elbow_max_rad": round(elbow, 3)}


def measure(env_id: str, target: str) -> dict:
    """The record of one task (see the module note)."""
    env = gym.make(env_id)
    policy = ILQGPolicy(env)
    on = _execute(env, policy, target)  # plans (the plan is cached for the second episode)
    q = policy.plan.xs[:, : env.unwrapped.model.nq]
    lo, hi = env.unwrapped.model.jnt_range.T  # the plant's stops (not the cost's copy of eq. 13's range, as
    # multires.leaves_joint_range uses): the quantity whose switching off is measured here
    excess = np.maximum(np.maximum(q - hi, lo - q), 0.0).max(axis=0)
    env.unwrapped.model.jnt_limited[:] = 0  # the same plant without its stops
    off = _execute(env, policy, target)
    env.close()
    return {"env_id": env_id, "target": target, "plan_cost": round(policy.plan.cost, 2),
            "plan_excess_rad": excess.round(3).tolist(), "executed": on, "executed_without_stops": off}


def main(argv=None) -> list[dict]:
    """Command line: one JSON line per paper task, printed and (``--out``) written."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="also write the JSON lines to this file")
    args = ap.parse_args(argv)
    rows = []
    for env_id, target in TASKS:
        rows.append(measure(env_id, target))
        print(json.dumps(rows[-1]), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    return rows


if __name__ == "__main__":
    main(sys.argv[1:])
