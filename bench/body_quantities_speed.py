"""Cost of the env's opt-in body quantities (issue 13): ``body_quantities=True`` calls ``mj_rnePostConstraint`` once
per env step, as Gymnasium's MujocoEnv v5 does after its ``frame_skip`` ``mj_step`` calls.

    python bench/body_quantities_speed.py [--steps 3000] [--rounds 5]

Paired interleaved rounds (``bench/timing.paired``) in one process, medians, 1-minute load beside each figure.
JSON lines ``{"case": "body_quantities", "env", "frame_skip", "steps_per_s_off", "steps_per_s_on", "ratio",
"rne_us", "mj_step_us", "load1"}``: env steps per second with the pass off (default) and on, their ratio
(on / off), and the bare cost of one ``mj_rnePostConstraint`` and of one ``mj_step`` on the env's model, us.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from timing import emit, paired  # noqa: E402

import wam_ofc_gym  # noqa: E402,F401


def env_loop(env, steps: int, actions: np.ndarray):
    """The callable: ``steps`` env steps with the rows of ``actions`` (resetting at episode ends)."""
    env.reset(seed=0)

    def run():
        for i in range(steps):
            *_, term, trunc, _ = env.step(actions[i % len(actions)])
            if term or trunc:
                env.reset()

    return run


def bare(fn, model, steps: int):
    """The callable: ``steps`` calls of ``fn(model, data)`` on a data stepped once from q0."""
    data = mujoco.MjData(model)
    data.qpos[:] = wam_ofc_gym.model.arm_spec(model.nu).q0
    mujoco.mj_step(model, data)

    def run():
        for _ in range(steps):
            fn(model, data)

    return run


def main(argv=None) -> None:
    """Print the JSON lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="env steps per timed call (default 3000)")
    ap.add_argument("--rounds", type=int, default=5, help="paired rounds (default 5)")
    a = ap.parse_args(argv)
    for env_id, fs in (("WamReach4-v0", 1), ("WamReach7-v0", 1), ("WamReach4-v0", 10)):
        off, on = gym.make(env_id, frame_skip=fs), gym.make(env_id, frame_skip=fs, body_quantities=True)
        rng = np.random.default_rng(0)
        lo, hi = off.action_space.low, off.action_space.high
        actions = rng.uniform(0.2 * lo, 0.2 * hi, size=(256, len(lo)))
        model = off.unwrapped.model
        med, _ = paired({"off": env_loop(off, a.steps, actions), "on": env_loop(on, a.steps, actions),
                         "rne": bare(mujoco.mj_rnePostConstraint, model, a.steps),
                         "step": bare(mujoco.mj_step, model, a.steps)}, a.rounds, 1)
        emit({"case": "body_quantities", "env": env_id, "frame_skip": fs,
              "steps_per_s_off": a.steps / (med["off"] / 1e3), "steps_per_s_on": a.steps / (med["on"] / 1e3),
              "ratio": med["off"] / med["on"], "rne_us": 1e3 * med["rne"] / a.steps,
              "mj_step_us": 1e3 * med["step"] / a.steps, "load1": os.getloadavg()[0]})


if __name__ == "__main__":
    main()
