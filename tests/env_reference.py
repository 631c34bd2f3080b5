"""The env's reference numbers on fixed action sequences: a digest of every observation, reward, flag and info
value (computed, not stored), and the numbers themselves at a few points (the totals, the summed rewards and
the final observations), stored.

Two checks use them (issue 10: a faster step must not change the numbers):

* on one machine, the compiled step and the Python step give the same digest, bit for bit
  (``tests/test_native_step.py``);
* on any machine, the numbers agree with the stored ones to ``RTOL`` (``tests/test_env_reference.py``). They
  do not agree bit for bit across CPUs: numpy and MuJoCo take CPU-dependent SIMD code paths, and the last
  bits of a sum differ (measured on an AVX2 CPU against the recording machine: 2e-16 relative on the totals).

``python tests/env_reference.py`` rewrites ``tests/data/env_reference.json`` from the current implementation.
Only regenerate when a change of the numbers is intended (the committed reference results depend on them).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401  (registers the ids)

PATH = Path(__file__).parent / "data" / "env_reference.json"

#: Relative tolerance of the stored numbers across machines (the CPU-dependent last bits are ~1e-16; a change
#: of the physics, the cost or the observation is far larger).
RTOL = 1e-9

_PERT = {"torque_noise_std": 0.3, "control_noise_std": 0.05, "qpos_noise_std": 0.002, "qvel_noise_std": 0.01,
         "force_pulses": ({"body": "link3", "force": (0.0, 5.0, -20.0), "start": 0.05, "duration": 0.05},),
         "obstacle": {"pos": (-0.1, 0.0, 0.66), "radius": 0.06}}

#: name -> (env id, make kwargs, reset options of the two episodes, seed)
CASES = {
    "reach4_fs1": ("WamReach4-v0", {"frame_skip": 1}, [None, {"target": "left"}], 0),
    "reach4_fs10_random": ("WamReach4-v0", {"frame_skip": 10, "target": "random"}, [None, None], 1),
    "reach7_fs1_h200": ("WamReach7-v0", {"frame_skip": 1, "horizon": 200}, [None, {"target": "right"}], 2),
    "reach7pose_fs10": ("WamReach7Pose-v0", {"frame_skip": 10}, [None, {"target": "down"}], 3),
    "reach4_fs5_perturbed": ("WamReach4-v0", {"frame_skip": 5, "horizon": 200, "perturbations": _PERT},
                             [None, {"q0": [0.1, -0.8, 0.1, 1.9]}], 4),
    "reach7_fs2_noise": ("WamReach7-v0", {"frame_skip": 2, "horizon": 100,
                                          "perturbations": {"torque_noise_std": 0.2, "control_noise_std": 0.1}},
                         [None, None], 5),
}


def _encode(value) -> bytes:
    if isinstance(value, (bool, np.bool_)):
        return b"b1" if value else b"b0"
    if isinstance(value, (int, np.integer)):
        return b"i" + str(int(value)).encode()
    if isinstance(value, (float, np.floating)):
        return b"f" + float(value).hex().encode()
    if isinstance(value, str):
        return b"s" + value.encode()
    if isinstance(value, np.ndarray):
        return b"a" + str(value.dtype).encode() + str(value.shape).encode() + np.ascontiguousarray(value).tobytes()
    raise TypeError(f"cannot encode {type(value).__name__} {value!r}")


def _actions(env, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, nu) torques, N m: gravity compensation plus noise, some beyond the limits (clipped by the env)."""
    u = env.unwrapped
    g = u.gravity_compensation(u._q0)
    high = u.action_space.high
    return g + rng.normal(0.0, 0.4, size=(n, g.size)) * high


def run_case(name: str) -> dict:
    """The case's two episodes: ``digest`` (sha256 hex of every number), ``steps``, and per episode
    ``total_cost`` (float hex, the cost's units), ``reward_sum`` and ``final_obs`` (the last observation)."""
    env_id, kwargs, options, seed = CASES[name]
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(100 + seed)
    h = hashlib.sha256()
    steps, totals, reward_sums, finals = 0, [], [], []
    for ep, opt in enumerate(options):
        obs, info = env.reset(seed=seed + 10 * ep, options=opt)
        h.update(_encode(obs))
        for key in sorted(info):
            h.update(key.encode() + _encode(info[key]))
        acts = _actions(env, rng, env.unwrapped.horizon // env.unwrapped.frame_skip)
        reward_sum = 0.0
        for a in acts:
            obs, r, term, trunc, info = env.step(a)
            steps += 1
            reward_sum += float(r)
            for v in (obs, r, term, trunc):
                h.update(_encode(v))
            for key in sorted(info):
                h.update(key.encode() + _encode(info[key]))
            if term:
                totals.append(float(info["total_cost"]).hex())
                break
        reward_sums.append(reward_sum)
        finals.append([float(v) for v in obs])
    env.close()
    return {"digest": h.hexdigest(), "steps": steps, "total_cost": totals, "reward_sum": reward_sums,
            "final_obs": finals}


def differences(got: dict, want: dict, rtol: float = RTOL) -> list[str]:
    """The numbers of ``got`` (a :func:`run_case` result) that differ from ``want`` (the stored one) by more
    than ``rtol`` relative to their scale (the largest magnitude of that quantity, at least 1)."""
    out = [] if got["steps"] == want["steps"] else [f"steps {got['steps']} != {want['steps']}"]
    pairs = {"total_cost": ([float.fromhex(x) for x in got["total_cost"]], [float.fromhex(x) for x in want["total_cost"]]),
             "reward_sum": (got["reward_sum"], want["reward_sum"]),
             "final_obs": (np.ravel(got["final_obs"]), np.ravel(want["final_obs"]))}
    for key, (a, b) in pairs.items():
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if a.shape != b.shape:
            out.append(f"{key}: shape {a.shape} != {b.shape}")
            continue
        scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
        err = float(np.max(np.abs(a - b))) / scale if a.size else 0.0
        if not (np.all(np.isfinite(a)) and err <= rtol):
            out.append(f"{key}: relative difference {err:.3g} > {rtol:g}")
    return out


if __name__ == "__main__":
    # the digest is machine-specific (compared in-run only): not stored
    PATH.write_text(json.dumps({n: {k: v for k, v in run_case(n).items() if k != "digest"} for n in CASES},
                               indent=1) + "\n")
    print(PATH.read_text())
