"""Env throughput (issue 10): the single env's step against raw ``mj_step``, and the native vector env against
``SyncVectorEnv``.

    python bench/env_speed.py [--steps 3000] [--rounds 5] [--num-envs 16] [--decisions 300] [--only env|vector]

Every figure is in plant steps (2 ms) per second, so frame_skip 1 and 10 compare; each pair of variants is
timed in the same process in paired rounds of rotating order (``bench/timing.paired``), medians reported, with
the 1-minute load average beside it (the machine is shared). JSON lines:

* ``{"case": "env_step", "env", "frame_skip", "steps_per_s", "raw_steps_per_s", "ratio", "load1"}``: ``gym.make``
  env.step vs a bare ``mujoco.mj_step`` loop on ``env.unwrapped.model``; also for ``Reacher-v5`` (the anchor).
  The WAM lines add ``python_steps_per_s`` / ``python_ratio``: the same env with the compiled step switched off
  (the Python step, ``WAM_OFC_NATIVE=0``), timed in the same rounds: before / after the kernel, paired.
* ``{"case": "vector", "env", "num_envs", "frame_skip", "steps_per_s", "sync_steps_per_s", "ratio", "load1"}``:
  ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (default ``num_threads=1``;
  ``steps_per_s_2threads`` with ``num_threads=2``) vs ``vectorization_mode="sync"`` (whose envs take the compiled
  step too); ``sync_python_steps_per_s`` / ``ratio_to_sync_python``: SyncVectorEnv with the Python step.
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

import wam_ofc_gym  # noqa: E402
from wam_ofc_gym.envs import native_step  # noqa: E402


def env_loop(env, steps: int, actions: np.ndarray):
    """The callable: ``steps`` env steps with the rows of ``actions`` (resetting at episode ends)."""
    env.reset(seed=0)

    def run():
        for i in range(steps):
            *_, term, trunc, _ = env.step(actions[i % len(actions)])
            if term or trunc:
                env.reset()

    return run


def raw_loop(model, steps: int, actions: np.ndarray):
    """The callable: ``steps`` bare ``mj_step`` calls on a fresh ``MjData`` of ``model`` with the same controls."""
    data = mujoco.MjData(model)

    def run():
        mujoco.mj_resetData(model, data)
        for i in range(steps):
            data.ctrl[:] = actions[i % len(actions)]
            mujoco.mj_step(model, data)

    return run


def vec_loop(venv, decisions: int, actions: np.ndarray):
    """The callable: ``decisions`` vector steps with the (num_envs, nu) slices of ``actions``."""
    venv.reset(seed=0)

    def run():
        for i in range(decisions):
            venv.step(actions[i % len(actions)])

    return run


def python_step(run):
    """``run`` with the compiled env step switched off (the Python step of ``WAM_OFC_NATIVE=0``, same numbers)."""

    def wrapped():
        saved = native_step.ENABLED
        native_step.ENABLED = False
        try:
            run()
        finally:
            native_step.ENABLED = saved

    return wrapped


def load1() -> float:
    return round(os.getloadavg()[0], 2)


def env_case(env_id: str, fs: int, steps: int, rounds: int, rng) -> None:
    kw = {"frame_skip": fs} if env_id in wam_ofc_gym.ENV_IDS else {}
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    fs = env.unwrapped.frame_skip
    low, high = env.action_space.low, env.action_space.high
    if env_id in wam_ofc_gym.ENV_IDS:
        g = env.unwrapped.gravity_compensation(env.unwrapped._q0)
        actions = np.clip(g + rng.normal(0, 2.0, size=(512, g.size)), low, high)
    else:
        actions = rng.uniform(low, high, size=(512, low.size))
    variants = {"env": env_loop(env, steps, actions), "raw": raw_loop(env.unwrapped.model, steps * fs, actions)}
    wam = env_id in wam_ofc_gym.ENV_IDS
    if wam:  # the same env with its Python step (the step before the compiled kernel), in the same rounds
        python_env = gym.make(env_id, **kw)
        variants["env_python"] = python_step(env_loop(python_env, steps, actions))
    med, _ = paired(variants, rounds, 1)
    e, r = steps * fs / med["env"] * 1e3, steps * fs / med["raw"] * 1e3
    line = {"case": "env_step", "env": env_id, "frame_skip": fs, "steps_per_s": round(e), "raw_steps_per_s": round(r),
            "ratio": round(e / r, 3), "load1": load1(), "mujoco": mujoco.__version__}
    if wam:
        p = steps * fs / med["env_python"] * 1e3
        line.update(native=native_step.available(), python_steps_per_s=round(p), python_ratio=round(p / r, 3))
        python_env.close()
    emit(line)
    env.close()


def vector_case(env_id: str, fs: int, n: int, decisions: int, rounds: int, rng) -> None:
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", frame_skip=fs)
    vec1 = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", frame_skip=fs, num_threads=2)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", frame_skip=fs)
    _, info = vec.reset(seed=0)
    high = vec.single_action_space.high
    actions = np.clip(info["u_init"][None] + rng.normal(0, 0.1, size=(64, n, high.size)) * high, -high, high)
    med, _ = paired({"vector": vec_loop(vec, decisions, actions), "vector_2threads": vec_loop(vec1, decisions, actions),
                     "sync": vec_loop(sync, decisions, actions),
                     "sync_python": python_step(vec_loop(sync, decisions, actions))}, rounds, 1)
    steps = decisions * n * fs
    v, s, p = (steps / med[k] * 1e3 for k in ("vector", "sync", "sync_python"))
    emit({"case": "vector", "env": env_id, "num_envs": n, "frame_skip": fs, "steps_per_s": round(v),
          "sync_steps_per_s": round(s), "ratio": round(v / s, 2), "num_threads": vec.unwrapped.num_threads,
          "steps_per_s_2threads": round(steps / med["vector_2threads"] * 1e3), "sync_python_steps_per_s": round(p),
          "ratio_to_sync_python": round(v / p, 2), "native": native_step.available(), "load1": load1()})
    vec.close()
    vec1.close()
    sync.close()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000, help="env steps per round (default 3000)")
    p.add_argument("--rounds", type=int, default=5, help="paired rounds (default 5)")
    p.add_argument("--num-envs", type=int, default=16, help="arms of the vector cases (default 16)")
    p.add_argument("--decisions", type=int, default=300, help="vector steps per round (default 300)")
    p.add_argument("--only", choices=("env", "vector"), default=None, help="run one part only")
    args = p.parse_args()
    rng = np.random.default_rng(0)
    if args.only != "vector":
        env_case("Reacher-v5", 2, args.steps, args.rounds, rng)
        for env_id in wam_ofc_gym.ENV_IDS:
            for fs in (1, 10):
                env_case(env_id, fs, args.steps, args.rounds, rng)
    if args.only != "env":
        for env_id in wam_ofc_gym.ENV_IDS:
            for fs in (1, 10):
                vector_case(env_id, fs, args.num_envs, args.decisions, args.rounds, rng)


if __name__ == "__main__":
    main()
