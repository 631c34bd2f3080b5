"""Where in the reach each controller spends eq. 3's energy term: ILQG against agents, on the paper's targets.

    python -m train.energy_profile agents/ppo_wam4_s1.zip [more agents] [--targets center left right]
                                   [--bins 8] [--out FILE]

For ILQG at 500 Hz (the default :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`) and each agent, one noise-free
episode per target: the energy term w_e dt sum |u|^2 (cost units) in each of ``--bins`` equal parts of the
episode, the part of it that only holds the arm against gravity (the same sum of |g(q)|^2, g(q) at each applied
torque's posture), and each joint's mean torque about g(q) over the first part (N m). One JSON line per
controller and target; ``--out`` writes them all as one JSON file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from wam_ofc_gym.fileio import atomic_write_text
from wam_ofc_gym.model import gravity_compensation
from wam_ofc_gym.rollout import run_episode


def energy_profile(env, policy, target: str, bins: int) -> dict:
    """The energy profile of ``policy`` on ``env`` (its own wrappers) for one noise-free episode to ``target``.

    Returns ``energy_total`` (the episode's energy term, cost units, from the applied torques), ``energy_per_part``
    and ``hold_per_part`` ((bins,) cost units: w_e dt sum |u|^2 and w_e dt sum |g(q)|^2 over each part),
    ``first_part_torque_about_g_nm`` ((nu,) N m, the mean of u - g(q) over the first part), ``final_error_mm``
    and the env's own ``energy_sq`` (its energy term, a check on ``energy_total``)."""
    raw = env.unwrapped
    tr = run_episode(env, policy, seed=0, options={"target": target})
    u = np.asarray(tr.u, dtype=float)  # (steps, nu) applied torques, each held for frame_skip plant steps
    q = np.asarray(tr.q, dtype=float)[: len(u)]
    scratch = mujoco.MjData(raw.model)
    g = np.array([gravity_compensation(raw.model, qk, scratch) for qk in q])
    rest = np.zeros(raw.model.nv)

    def energy(torques):  # eq. 3's energy term of each decision: frame_skip plant steps at that torque
        return np.array([tr.frame_skip * raw.cost.stage_values(0, qk, rest, uk)[0] for qk, uk in zip(q, torques)])

    e_u, e_g = energy(u), energy(g)
    parts = np.array_split(np.arange(len(u)), bins)
    return {"energy_total": round(float(np.sum(e_u)), 3),
            "energy_sq_env": round(float(tr.info["energy_sq"]), 3),
            "energy_per_part": [round(float(np.sum(e_u[p])), 2) for p in parts],
            "hold_per_part": [round(float(np.sum(e_g[p])), 2) for p in parts],
            "first_part_torque_about_g_nm": np.round((u - g)[parts[0]].mean(axis=0), 2).tolist(),
            "final_error_mm": round(1e3 * float(np.linalg.norm(tr.ee_pos[-1] - tr.reset_info["target_pos"])), 2)}


def main(argv: list[str] | None = None) -> list[dict]:
    """Print (and with ``--out`` write) the energy profiles of ILQG and each agent; returns the rows."""
    import gymnasium as gym

    import wam_ofc_gym  # noqa: F401 (registers the envs)
    from wam_ofc_gym.policies import ILQGPolicy, SB3Policy

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("agents", nargs="*", help="agent .zip files (with their sidecars)")
    p.add_argument("--env-id", default="WamReach4-v0", help="ILQG's env when no agent is given")
    p.add_argument("--targets", nargs="+", default=["center", "left", "right"], help="paper target names")
    p.add_argument("--bins", type=int, default=8, help="equal parts of the episode (1-80)")
    p.add_argument("--out", type=Path, default=None, help="also write the rows here (JSON)")
    argv = sys.argv[1:] if argv is None else list(argv)
    a = p.parse_args(argv)
    if not 1 <= a.bins <= 80:
        p.error(f"--bins must be in 1-80 (80 decisions per episode), got {a.bins}")
    policies = [(Path(f).stem, SB3Policy.load(f)) for f in a.agents]
    env_id = policies[0][1].spec.env_id if policies else a.env_id
    rows = []
    for target in a.targets:
        env = gym.make(env_id)
        rows.append({"controller": "ilqg", "target": target, **energy_profile(env, ILQGPolicy(env), target, a.bins)})
        print(json.dumps(rows[-1]), flush=True)
        for name, policy in policies:
            rows.append({"controller": name, "target": target,
                         **energy_profile(policy.make_env(), policy, target, a.bins)})
            print(json.dumps(rows[-1]), flush=True)
    if a.out is not None:
        atomic_write_text(a.out, json.dumps({"command": " ".join(["python -m train.energy_profile", *argv]),
                                             "rows": rows}, indent=1) + "\n")
    return rows


if __name__ == "__main__":
    main()
