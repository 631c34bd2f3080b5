"""Warm starts from an initialisation library against cold solves, on held-out random targets (section IV-C).

    wam-ofc library build --env WamReach7-v0 --targets 250 --out lib7.npz --workers 2
    python bench/library_warm.py --lib lib7.npz --held-out 20 --seed 1000

For each of ``--held-out`` targets drawn with ``default_rng(--seed)`` (a seed the library was not built
with), from the nominal start: the cold solve is the default :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`'s
(multi-resolution on the 4-DoF arm, direct from g(q0) on the 7-DoF arm), the warm one
``ILQGPolicy(env, init=lib)``'s (a direct solve from the nearest entry's controls: ``default``, stopped at
``LIBRARY_TOL``, and ``tight``, stopped at the solver's default tolerance), the arms interleaved per target. All are timed after one untimed solve (imports, caches).
Prints one JSON line: per warm arm the median speed-up (cold time / warm time), the cost gap
(warm - cold) / cold (median and worst), the median iterations, the nearest-entry distances (m) and every
target's numbers, with the 1-minute load average beside the timings.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401
from wam_ofc_gym.ilqg import ILQGConfig
from wam_ofc_gym.library import load_library, sample_targets
from wam_ofc_gym.policies.ilqg import ILQGPolicy
from wam_ofc_gym.tasks import Target


#: The warm arms: ``default`` is ``ILQGPolicy(env, init=lib)`` as it is (stop at ``LIBRARY_TOL``); ``tight``
#: stops at the solver's default tolerance, as the cold solve does.
ARMS = {"default": {}, "tight": {"library_tol": ILQGConfig().tol}}


def _solve(env, target, **kwargs):
    pol = ILQGPolicy(env, **kwargs)
    obs, info = env.reset(seed=0, options={"target": target})
    t0 = time.perf_counter()
    pol.reset(obs, info)
    return time.perf_counter() - t0, pol.plan


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--lib", required=True, help="a library file (wam-ofc library build)")
    p.add_argument("--held-out", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000)
    a = p.parse_args(argv)
    lib = load_library(a.lib)
    env = gym.make(lib.meta["env_id"])
    load_library(a.lib, env)  # checks the model and grid
    targets = sample_targets(lib.meta["env_id"], a.held_out, a.seed)
    _solve(env, targets[0])  # untimed warm-up
    rows = []
    for t in targets:  # the arms interleaved per target (a shared machine's load drifts)
        row = {"target": t, "loadavg_1min": os.getloadavg()[0]}
        tc, cold = _solve(env, t)
        row.update(cold_s=tc, cold_cost=cold.cost, cold_iterations=cold.stats["iterations"])
        for arm, kw in ARMS.items():
            tw, warm = _solve(env, t, init=lib, **kw)
            row.update({f"{arm}_s": tw, f"{arm}_speedup": tc / tw, f"{arm}_cost": warm.cost,
                        f"{arm}_gap": (warm.cost - cold.cost) / cold.cost,
                        f"{arm}_iterations": warm.stats["iterations"], f"{arm}_converged": warm.stats["converged"]})
        tg = Target(pos=np.asarray(t if isinstance(t, list) else t["pos"]),
                    rot=None if isinstance(t, list) else np.asarray(t["rot"]))
        row["nearest_m"] = lib.nearest(tg, cold.x0, len(cold.us), cold.dt)[1]
        rows.append(row)
    out = {"env_id": lib.meta["env_id"], "library_entries": len(lib), "held_out": a.held_out, "seed": a.seed,
           "median_nearest_m": float(np.median([r["nearest_m"] for r in rows])),
           "median_cold_s": float(np.median([r["cold_s"] for r in rows]))}
    for arm in ARMS:
        out[arm] = {"median_speedup": float(np.median([r[f"{arm}_speedup"] for r in rows])),
                    "median_gap": float(np.median([r[f"{arm}_gap"] for r in rows])),
                    "max_gap": float(max(r[f"{arm}_gap"] for r in rows)),
                    "median_s": float(np.median([r[f"{arm}_s"] for r in rows])),
                    "median_iterations": float(np.median([r[f"{arm}_iterations"] for r in rows])),
                    "converged": int(sum(r[f"{arm}_converged"] for r in rows))}
    out.update(loadavg_1min=os.getloadavg()[0], targets=rows)
    print(json.dumps(out, default=float))
    return out


if __name__ == "__main__":
    main()
