"""Env step rate through ``gym.make`` vs the raw ``mj_step`` rate on the same model (issue 2).

Prints one JSON line per env id and frame_skip: steps/s of ``env.step`` (plant steps of 2 ms per second,
so frame_skip > 1 is comparable), of a bare ``mujoco.mj_step`` loop on the env's own model, and their
ratio. Both are measured in the same process, interleaved over ``--repeats`` rounds, and the median round
is reported (this machine is shared and noisy).

    python bench/env_speed.py [--steps 4000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np

import wam_ofc_gym


def env_rate(env, steps: int, actions: np.ndarray) -> float:
    """Plant steps per second of ``env.step`` over ``steps`` env steps (resetting at episode ends)."""
    env.reset(seed=0)
    fs = env.unwrapped.frame_skip
    t = time.perf_counter()
    for i in range(steps):
        *_, term, trunc, _ = env.step(actions[i % len(actions)])
        if term or trunc:
            env.reset()
    return steps * fs / (time.perf_counter() - t)


def raw_rate(model, steps: int, actions: np.ndarray) -> float:
    """Steps per second of a bare ``mj_step`` loop with the same controls."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    t = time.perf_counter()
    for i in range(steps):
        data.ctrl[:] = actions[i % len(actions)]
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=4000, help="env steps per round (default 4000)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved rounds (default 5)")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    for env_id in wam_ofc_gym.ENV_IDS:
        for fs in (1, 10):
            env = gym.make(env_id, frame_skip=fs)
            g = env.reset(seed=0)[1]["u_init"]
            actions = g + rng.normal(0, 2.0, size=(512, g.size))
            e, r = [], []
            for _ in range(args.repeats):
                e.append(env_rate(env, args.steps, actions))
                r.append(raw_rate(env.unwrapped.model, args.steps * fs, actions))
            em, rm = float(np.median(e)), float(np.median(r))
            print(json.dumps({
                "bench": "env_speed", "env_id": env_id, "frame_skip": fs,
                "env_plant_steps_per_s": round(em), "raw_mj_step_per_s": round(rm), "ratio": round(em / rm, 3),
                "mujoco": mujoco.__version__, "python": platform.python_version(),
            }), flush=True)


if __name__ == "__main__":
    main()
