"""Env steps per second during SB3 training on WamReach4-v0 (SAC and PPO; frame_skip 1 and 10).

    python bench/rl_speed.py [--decisions 2000] [--torch-threads 1]

One JSON line per (algo, frame_skip): ``decisions_per_s`` (agent env steps/s, summed over the vectorised
envs, while learning, i.e. after SAC's learning_starts), ``plant_steps_per_s`` (= decisions x frame_skip,
2 ms MuJoCo steps/s), the thread setting and the hyperparameters of train/hyperparams.yml used. A row
``algo: "none"`` gives the wrapped env alone under random actions. Numbers depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from train.common import HYPERPARAMS, load_hyperparams, make_train_env  # noqa: E402
from wam_ofc_gym.wrappers import RLEnvSpec  # noqa: E402


def env_only(spec: RLEnvSpec, n_envs: int, decisions: int) -> float:
    """Decisions/s of the vectorised training envs (make_train_env's default, the native vector env) under random
    actions."""
    venv = make_train_env(spec, n_envs, 0)
    venv.reset()
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(decisions // n_envs):
        venv.step(rng.uniform(-1, 1, size=(n_envs, spec.act_dim)).astype(np.float32))
    return decisions / (time.perf_counter() - t)


def learn_speed(algo: str, spec: RLEnvSpec, n_envs: int, decisions: int, hp: dict) -> float:
    """Decisions/s of ``model.learn`` (SAC: timed after learning_starts, so every step has its updates)."""
    from stable_baselines3 import PPO, SAC

    venv = make_train_env(spec, n_envs, 0)
    kwargs = dict(hp["algo"])
    if algo == "sac":
        kwargs.update(learning_starts=200, buffer_size=50000)
        model = SAC("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
        model.learn(200)  # fill to learning_starts
        t = time.perf_counter()
        model.learn(decisions, reset_num_timesteps=False)
    else:
        kwargs["n_steps"] = max(decisions // n_envs, 64)
        model = PPO("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
        t = time.perf_counter()
        model.learn(kwargs["n_steps"] * n_envs)  # one rollout + one update
        decisions = kwargs["n_steps"] * n_envs
    return decisions / (time.perf_counter() - t)


def main(argv=None):
    """Print the JSON lines."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--decisions", type=int, default=2000, help="agent steps timed per row")
    p.add_argument("--torch-threads", type=int, default=1)
    a = p.parse_args(argv)
    torch.set_num_threads(a.torch_threads)
    for frame_skip in (10, 1):
        for algo in ("none", "sac", "ppo"):
            hp = load_hyperparams(HYPERPARAMS, "WamReach4-v0", "sac" if algo == "none" else algo)
            env = hp["env"]
            spec = RLEnvSpec("WamReach4-v0", frame_skip=frame_skip, gravity_compensated=env["gravity_compensated"],
                             reward_scale=env["reward_scale"], obs_dim=12, act_dim=4, env_kwargs={"target": "random"})
            n_envs = int(env["n_envs"])
            rate = env_only(spec, n_envs, a.decisions) if algo == "none" else learn_speed(algo, spec, n_envs, a.decisions, hp)
            print(json.dumps({
                "bench": "rl_speed", "algo": algo, "env_id": "WamReach4-v0", "frame_skip": frame_skip, "n_envs": n_envs,
                "vec_env": "native", "torch_threads": torch.get_num_threads(), "decisions_per_s": round(rate, 1),
                "plant_steps_per_s": round(rate * frame_skip, 1), "decisions_timed": a.decisions,
                "net_arch": hp["algo"].get("policy_kwargs", {}).get("net_arch") if algo != "none" else None,
                "batch_size": hp["algo"].get("batch_size") if algo != "none" else None,
                "cpu_count": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2),
            }), flush=True)


if __name__ == "__main__":
    main()
