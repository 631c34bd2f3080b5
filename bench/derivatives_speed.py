"""Speed and agreement of the planner's linearisation: MuJoCo finite differences vs Pinocchio's ABA derivatives.

For the 4- and 7-DoF reach (``WamReach{4,7}-v0``, ``reset(seed=0, options={"target": "left"})``,
``make_problem(env, threads=1, derivatives="fd")``: dt = 2 ms, N = 800) along the real state trajectory of the gravity guess plus
small random torques, prints one JSON object per line:

* ``{"case": "linearize", "dof", "N", "dt", "fd_ms", "pinocchio_ms", "bare_transitionFD_ms",
  "max_abs_diff_A", "max_abs_diff_B", "max_abs_A", "max_abs_B", "speedup", "load_avg_1min"}``:
  ``fd_ms`` is :meth:`MujocoDynamics.linearize` (one thread; forward differences at 2 ms, through the C
  kernels when they are built), ``pinocchio_ms`` :meth:`PinocchioLinearizer.linearize`, and
  ``bare_transitionFD_ms`` the floor of the FD path: bare ``mujoco.mjd_transitionFD`` x N (the model's
  ``fd_eps`` and ``fd_centered``) in a Python loop into preallocated matrices, without setting any state;
  ``max_abs_diff_*`` the largest entry of |A_pin - A_fd| (|B_pin - B_fd|) over the trajectory, next to the
  largest entry of A_fd (B_fd); ``speedup`` = median over rounds of fd / pinocchio of the same round;
* ``{"case": "linearize_coarse", ...}``: the same at the coarse multi-resolution step (dt = 10 ms, every 5th
  state of the trajectory, N = 160), where MujocoDynamics uses centred differences.

Times are medians over ``--rounds`` paired, interleaved rounds (each round times the three variants back to
back, in a rotating order; a variant's time in a round is the fastest of ``--repeat`` consecutive calls, which
filters out the scheduler's preemptions on a shared machine). ``load_avg_1min`` is ``os.getloadavg()[0]`` at
the end of the case.

Usage: ``python bench/derivatives_speed.py [--rounds 7] [--repeat 5] [--dof 4 7] [--no-coarse]``.
"""

from __future__ import annotations

import argparse
import os
import statistics

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym.analytic import PinocchioLinearizer, available
from wam_ofc_gym.problem import make_problem

from timing import emit, paired, transition_fd_floor  # noqa: E402  (bench/timing.py)

N = 800




def setup(dof: int):
    """(MujocoDynamics with threads=1, xs (N+1, nx), us (N, nu) N m): the left reach's gravity guess plus
    small random torques (5% of the bounds), rolled out on the internal model."""
    env = gym.make(f"WamReach{dof}-v0")
    env.reset(seed=0, options={"target": "left"})
    p = make_problem(env, threads=1, derivatives="fd")  # the FD path (the default linearises with Pinocchio)
    if p.N != N:
        raise RuntimeError(f"expected a horizon of {N} steps, got {p.N}")
    x0 = env.unwrapped.state()
    rng = np.random.default_rng(dof)
    us = p.gravity_guess(x0) + 0.05 * p.u_max * rng.normal(size=(N, p.dynamics.nu))
    us = np.clip(us, 0.9 * p.u_min, 0.9 * p.u_max)
    xs = p.rollout(x0, us)
    env.close()
    if not np.all(np.isfinite(xs)):
        raise RuntimeError("the bench trajectory diverged")
    return p.dynamics, xs, us






def bench(case: str, dyn, xs, us, rounds: int, repeat: int) -> dict:
    """One JSON line (see the module docstring)."""
    if dyn.threads != 1:
        raise RuntimeError("the bench needs threads=1")
    n = len(us)
    lin = PinocchioLinearizer(dyn)
    centered = dyn.fd_centered
    bare = transition_fd_floor(dyn.model, xs[n // 2], us[n // 2], dyn.fd_eps, centered, n)

    med, per_round = paired({"fd": lambda: dyn.linearize(xs, us), "pinocchio": lambda: lin.linearize(xs, us),
                             "bare": bare}, rounds, repeat)
    A0, B0 = dyn.linearize(xs, us)
    A1, B1 = lin.linearize(xs, us)
    return {
        "case": case, "dof": dyn.nv, "N": n, "dt": dyn.step_dt, "fd_centered": bool(centered),
        "fd_ms": round(med["fd"], 3), "pinocchio_ms": round(med["pinocchio"], 3),
        "bare_transitionFD_ms": round(med["bare"], 3),
        "max_abs_diff_A": float(np.abs(A1 - A0).max()), "max_abs_diff_B": float(np.abs(B1 - B0).max()),
        "max_abs_A": float(np.abs(A0).max()), "max_abs_B": float(np.abs(B0).max()),
        "speedup": round(statistics.median(t["fd"] / t["pinocchio"] for t in per_round), 2),
        "load_avg_1min": os.getloadavg()[0],
    }


def main() -> None:
    """Run the cases and print their JSON lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="paired rounds per case (median)")
    ap.add_argument("--repeat", type=int, default=5, help="calls per variant and round (fastest kept)")
    ap.add_argument("--dof", type=int, nargs="+", default=[4, 7], choices=[4, 7])
    ap.add_argument("--no-coarse", dest="coarse", action="store_false", help="skip the 10 ms case")
    args = ap.parse_args()
    if not available():
        emit({"case": "linearize", "skipped": "pinocchio not importable: pip install pin==4.0.0"})
        return
    for dof in args.dof:
        dyn, xs, us = setup(dof)
        emit(bench("linearize", dyn, xs, us, args.rounds, args.repeat))
        if args.coarse:
            emit(bench("linearize_coarse", dyn.with_timestep(0.01), xs[::5], us[::5], args.rounds, args.repeat))


if __name__ == "__main__":
    main()
