"""PPO decisions/s (issue 10): SB3 PPO on the native vector env (``wam_ofc_gym.sb3_vec.Sb3VecEnv``) against
``DummyVecEnv`` over the same raw envs, and against today's training stack (``train.common.make_train_env``:
DummyVecEnv of the wrapped envs of train/hyperparams.yml).

    python bench/ppo_vec_speed.py [--n-envs 16] [--frame-skip 10] [--n-steps 128] [--rounds 3]

Each row: one ``model.learn`` of n_envs x n_steps decisions (one rollout and one update with PPO's
hyperparameters of train/hyperparams.yml), in paired rounds of rotating order, median reported, with the
1-minute load. JSON lines ``{"case": "ppo", "vec_env", "n_envs", "frame_skip", "decisions_per_s", ...}``.
The "native" and "dummy_raw" rows act on raw torques (N m) (``Sb3VecEnv`` without the training wrappers);
"train_stack" is the trainer on ``DummyVecEnv`` (``vec_env="dummy"``), "train_stack_native" the trainer's
default (``vec_env="native"``: ``Sb3RLVecEnv``, the same wrappers batched over the vector env, same numbers).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402
from timing import emit  # noqa: E402

from train.common import HYPERPARAMS, load_hyperparams, make_train_env  # noqa: E402
from wam_ofc_gym.sb3_vec import Sb3VecEnv  # noqa: E402
from wam_ofc_gym.wrappers import RLEnvSpec  # noqa: E402


def venvs(n: int, fs: int, hp: dict) -> dict:
    """name -> the SB3 VecEnv of that row."""
    kw = {"frame_skip": fs, "target": "random"}
    env = hp["env"]
    spec = RLEnvSpec("WamReach4-v0", frame_skip=fs, gravity_compensated=env["gravity_compensated"],
                     reward_scale=env["reward_scale"], torque_limit=env["torque_limit"], shaping=env["shaping"],
                     algo="ppo", env_kwargs={"target": "random"})
    return {
        "native": VecMonitor(Sb3VecEnv(gym.make_vec("WamReach4-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                                    **kw))),
        "dummy_raw": VecMonitor(DummyVecEnv([lambda: gym.make("WamReach4-v0", **kw) for _ in range(n)])),
        "train_stack": make_train_env(spec, n, 0, vec_env="dummy"),
        "train_stack_native": make_train_env(spec, n, 0, vec_env="native"),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-envs", type=int, default=16)
    p.add_argument("--frame-skip", type=int, default=10)
    p.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per env (default 128)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--torch-threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.torch_threads)
    hp = load_hyperparams(HYPERPARAMS, "WamReach4-v0", "ppo")
    kwargs = dict(hp["algo"], n_steps=a.n_steps)
    envs = venvs(a.n_envs, a.frame_skip, hp)
    models = {name: PPO("MlpPolicy", v, seed=0, device="cpu", **kwargs) for name, v in envs.items()}
    decisions = a.n_steps * a.n_envs
    times = {name: [] for name in models}
    names = list(models)
    for r in range(a.rounds):
        for name in names[r % len(names):] + names[: r % len(names)]:
            t = time.perf_counter()
            models[name].learn(decisions, reset_num_timesteps=False)
            times[name].append(time.perf_counter() - t)
    for name in names:
        emit({"case": "ppo", "vec_env": name, "n_envs": a.n_envs, "frame_skip": a.frame_skip,
              "decisions_per_s": round(decisions / statistics.median(times[name]), 1), "n_steps": a.n_steps,
              "batch_size": kwargs.get("batch_size"), "n_epochs": kwargs.get("n_epochs"),
              "torch_threads": torch.get_num_threads(), "load1": round(os.getloadavg()[0], 2)})
    for v in envs.values():
        v.close()


if __name__ == "__main__":
    main()
