"""Speed of the planner's internal model (wam_ofc_gym.dynamics.MujocoDynamics): C kernels vs Python path.

For the 4- and 7-DoF reach (``WamReach4-v0`` / ``WamReach7-v0``, ``reset(seed=0)``, dt = 2 ms, N = 800, the
real state trajectory of the gravity-compensation guess, ``threads=1``) prints one JSON object per line:

* ``{"case": "rollout_closed_loop", "dof", "N", "native_ms", "python_ms", "raw_mj_step_ms", "ratio_to_floor",
  "loadavg"}``: :meth:`~MujocoDynamics.rollout_closed_loop` (the forward pass of ILQG; PD-like gains around
  the reference, feed-forward ``k`` = 0.1 N m noise, ``alpha`` = 0.5, the actuator bounds) on the C path and
  on the Python path, and the floor: raw ``mujoco.mj_step`` x N in a Python loop on the same internal model
  (no friction update, no control law);
* ``{"case": "linearize", "dof", "N", "native_ms", "python_ms", "bare_transitionFD_ms", "ratio_to_floor",
  "loadavg"}``: :meth:`~MujocoDynamics.linearize` along the trajectory, and the floor: bare
  ``mujoco.mjd_transitionFD`` x N (forward differences, the model's ``fd_eps``, as the model uses at
  dt = 2 ms) in a Python loop into preallocated matrices, without setting any state.

Times are medians over ``--rounds`` paired, interleaved rounds (each round times the three variants back to
back, in a rotating order; a variant's time in a round is the fastest of ``--repeat`` consecutive calls, which
filters out the scheduler's preemptions on a shared machine); ``ratio_to_floor`` is the median over rounds of
native / floor of the same round. ``loadavg`` is ``os.getloadavg()[0]`` at the end of the case.

Usage: ``python bench/dynamics_speed.py [--rounds 7] [--repeat 5] [--dof 4 7]``.
"""

from __future__ import annotations

import argparse
import os
import statistics

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym import dynamics as dynamics_module
from wam_ofc_gym.problem import make_problem

from timing import emit, mj_step_floor, paired, transition_fd_floor  # noqa: E402  (bench/timing.py)

N = 800




def setup(dof: int):
    """(MujocoDynamics with threads=1, x0 (nx,), us (N, nu) N m, xs (N+1, nx)) of the reach's initial guess."""
    env = gym.make(f"WamReach{dof}-v0")
    env.reset(seed=0)
    d = env.unwrapped.data
    x0 = np.concatenate([d.qpos, d.qvel])
    p = make_problem(env, threads=1, derivatives="fd")  # the FD path (the default linearises with Pinocchio)
    if p.N != N:
        raise RuntimeError(f"expected a horizon of {N} steps, got {p.N}")
    us = p.gravity_guess(x0)
    xs = p.rollout(x0, us)
    env.close()
    return p.dynamics, x0, us, xs




def with_path(native: bool, fn):
    """fn run on the C path (native) or on the Python path."""

    def run():
        old = dynamics_module.NATIVE
        dynamics_module.NATIVE = native
        try:
            fn()
        finally:
            dynamics_module.NATIVE = old

    return run




def bench_closed_loop(dyn, x0, us, xs, rounds: int, repeat: int) -> dict:
    """The ``rollout_closed_loop`` line (see the module docstring)."""
    nu = dyn.nu
    rng = np.random.default_rng(0)
    arm = dyn.model.dof_armature / dyn.model.dof_armature.max()
    K = np.tile(np.hstack([-np.diag(40.0 * arm), -np.diag(4.0 * arm)]), (N, 1, 1))
    k = 0.1 * rng.normal(size=(N, nu))
    raw = mj_step_floor(dyn.model, x0, us[0], N)

    def closed_loop():
        dyn.rollout_closed_loop(x0, xs, us, K, k, 0.5)

    med, rounds_t = paired({"native": with_path(True, closed_loop), "python": with_path(False, closed_loop),
                            "floor": raw}, rounds, repeat)
    ratio = statistics.median(t["native"] / t["floor"] for t in rounds_t)
    return {"case": "rollout_closed_loop", "dof": dyn.nv, "N": N, "native_ms": round(med["native"], 3),
            "python_ms": round(med["python"], 3), "raw_mj_step_ms": round(med["floor"], 3),
            "ratio_to_floor": round(ratio, 3), "loadavg": os.getloadavg()[0]}


def bench_linearize(dyn, x0, us, xs, rounds: int, repeat: int) -> dict:
    """The ``linearize`` line (see the module docstring)."""
    assert not dyn.fd_centered  # forward differences at dt = 2 ms
    bare = transition_fd_floor(dyn.model, xs[N // 2], us[N // 2], dyn.fd_eps, dyn.fd_centered, N)

    def lin():
        dyn.linearize(xs, us)

    med, rounds_t = paired({"native": with_path(True, lin), "python": with_path(False, lin), "floor": bare},
                           rounds, repeat)
    ratio = statistics.median(t["native"] / t["floor"] for t in rounds_t)
    return {"case": "linearize", "dof": dyn.nv, "N": N, "native_ms": round(med["native"], 3),
            "python_ms": round(med["python"], 3), "bare_transitionFD_ms": round(med["floor"], 3),
            "ratio_to_floor": round(ratio, 3), "loadavg": os.getloadavg()[0]}


def main() -> None:
    """Run the cases and print their JSON lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="paired rounds per case (median)")
    ap.add_argument("--repeat", type=int, default=5, help="calls per variant and round (fastest kept)")
    ap.add_argument("--dof", type=int, nargs="+", default=[4, 7], choices=[4, 7])
    args = ap.parse_args()
    if dynamics_module._KERNELS is None:
        emit({"case": "native", "skipped": "native kernels not available (wam_ofc_gym._native not built, or "
                                           "WAM_OFC_NATIVE=0)"})
        return
    for dof in args.dof:
        dyn, x0, us, xs = setup(dof)
        if dyn.threads != 1:
            raise RuntimeError("the bench needs threads=1")
        emit(bench_closed_loop(dyn, x0, us, xs, args.rounds, args.repeat))
        emit(bench_linearize(dyn, x0, us, xs, args.rounds, args.repeat))


if __name__ == "__main__":
    main()
