"""Speed of the ILQG planner (issue 3): time to a converged solve on the WAM reach, and a Crocoddyl peer.

Prints one JSON object per line:

* ``{"case": "cold", "env": ..., "N": 800, "time_s", "iterations", "cost", "status", "per_iteration_ms":
  {"linearize", "quadratize", "backward", "forward", "total"}}``: solve from gravity compensation (4-DoF
  ``WamReach4-v0`` and 7-DoF ``WamReach7-v0``, target "center", dt = 0.002 s, N = 800);
* ``{"case": "multires", ...}``: :func:`wam_ofc_gym.problem.solve_multires` (coarse dt = 0.01 s, then refine);
* ``{"case": "warm", ...}``: target "left" warm-started from the "center" solution's controls;
* ``{"case": "crocoddyl_peer", ...}``: the same peer problem solved by our solver and by Crocoddyl's FDDP
  (energy + joint-limit penalty + terminal position/velocity, friction and damping off, Euler dt = 0.002 s,
  N = 800, gravity-compensation initial guess): time of each to reach within 1 % of the best final cost of
  the two, their ratio (ours / Crocoddyl's), and the per-iteration time ratio.

Usage: ``python bench/ilqg_speed.py [--quick] [--no-crocoddyl]`` (``--quick``: 4-DoF only).
Crocoddyl is the optional ``[bench]`` extra (``pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0``);
without it the script prints ``{"case": "crocoddyl_peer", "skipped": ...}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
import warnings

import gymnasium as gym
import numpy as np

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym.cost import ReachCost
from wam_ofc_gym.ilqg import ILQGConfig, solve
from wam_ofc_gym.problem import make_problem, solve_multires

ASSETS = os.path.join(os.path.dirname(wam_ofc_gym.__file__), "envs", "assets")


def emit(obj: dict) -> None:
    """Print one JSON line (flushed)."""
    print(json.dumps(obj), flush=True)


def start(env_id: str, target: str):
    """(env, x0 (nx,)) after ``reset(seed=0, options={"target": target})``."""
    env = gym.make(env_id)
    env.reset(seed=0, options={"target": target})
    d = env.unwrapped.data
    return env, np.concatenate([d.qpos, d.qvel])


def split(sol) -> dict:
    """Mean per-iteration wall time of each phase, ms (from ``Solution.log``)."""
    n = max(len(sol.log), 1)
    out = {f: 1e3 * sum(getattr(l, "t_" + f) for l in sol.log) / n
           for f in ("linearize", "quadratize", "backward", "forward")}
    out["total"] = sum(out.values())
    return {k: round(v, 2) for k, v in out.items()}


def timed_solve(problem, x0, us0, config=ILQGConfig()):
    """Solve, recording the wall time after every iteration; returns (solution, total s, [(t s, cost)])."""
    trace = []
    t0 = time.perf_counter()

    def cb(entry):
        trace.append((time.perf_counter() - t0, entry.cost))

    sol = solve(problem, x0, us0, config, callback=cb)
    return sol, time.perf_counter() - t0, trace


def bench_env(env_id: str) -> dict:
    """Cold, multi-resolution and warm-start solves of one env; returns the cold center solution's data."""
    env, x0 = start(env_id, "center")
    p = make_problem(env)
    sol, T, _ = timed_solve(p, x0, p.gravity_guess(x0))
    emit({"case": "cold", "env": env_id, "target": "center", "N": p.N, "time_s": round(T, 3),
          "iterations": sol.iterations, "cost": sol.cost, "status": sol.status.name, "per_iteration_ms": split(sol)})
    t0 = time.perf_counter()
    mr = solve_multires(p, x0)
    Tm = time.perf_counter() - t0
    emit({"case": "multires", "env": env_id, "target": "center", "N": p.N, "time_s": round(Tm, 3),
          "coarse_iterations": mr.coarse_iterations, "coarse_time_s": round(mr.coarse_time, 3),
          "fine_iterations": mr.fine_iterations, "fine_time_s": round(mr.fine_time, 3),
          "cost": mr.solution.cost, "cold_cost": sol.cost, "status": mr.solution.status.name,
          "speedup_vs_cold": round(T / Tm, 2)})
    env_l, x0_l = start(env_id, "left")
    pl = make_problem(env_l)
    cold_l, Tl, _ = timed_solve(pl, x0_l, pl.gravity_guess(x0_l))
    warm, Tw, _ = timed_solve(pl, x0_l, sol.us)
    emit({"case": "warm", "env": env_id, "target": "left", "from": "center", "N": pl.N, "time_s": round(Tw, 3),
          "iterations": warm.iterations, "cost": warm.cost, "status": warm.status.name,
          "cold_time_s": round(Tl, 3), "cold_iterations": cold_l.iterations, "cold_cost": cold_l.cost,
          "speedup_vs_cold": round(Tl / Tw, 2), "per_iteration_ms": split(warm)})
    return {"env": env, "x0": x0, "problem": p, "solution": sol}


# ------------------------------------------------------------------ Crocoddyl peer
def peer_cost(env) -> ReachCost:
    """The env's task cost with the terms Crocoddyl cannot express switched off: no velocity-limit penalty
    (w_vb = 0) and no soft start/stop (w_soft = 0); energy, joint-limit penalty, terminal position and
    velocity as in the paper."""
    c = env.unwrapped.cost
    w = dataclasses.replace(c.weights, w_vb=0.0, w_soft=0.0)
    return ReachCost(c.model, c.target, horizon=c.horizon, dt=c.dt, weights=w,
                     q_limits=np.stack([c.q_min, c.q_max], axis=1), qd_limits=c.qd_max, site=c.site)


def time_to_within(trace, best: float, rel: float = 0.01) -> float | None:
    """First time (s) in ``trace`` [(t, cost)] with cost <= best (1 + rel), or None."""
    for t, c in trace:
        if c <= best * (1 + rel) + 1e-12:
            return t
    return None


def crocoddyl_peer(env_id: str = "WamReach7-v0", target: str = "center") -> None:
    """Solve the peer problem with our solver and with Crocoddyl's FDDP; print one JSON line."""
    try:
        import crocoddyl
        import pinocchio as pin
    except Exception as e:  # pragma: no cover - depends on the optional extra
        emit({"case": "crocoddyl_peer", "skipped": f"crocoddyl/pinocchio not importable ({type(e).__name__}: {e}); "
              "pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0"})
        return
    env, x0 = start(env_id, target)
    cost = peer_cost(env)
    ours = make_problem(env, cost, friction=False)  # no Coulomb friction and no damping
    mj = ours.dynamics.model
    w, dt, N = cost.weights, cost.dt, cost.horizon
    nq = nv = mj.nv
    xml = os.path.join(ASSETS, f"wam{nv}.xml")
    pm = pin.buildModelFromMJCF(xml)
    # the same rigid-body parameters as the MuJoCo model (per joint: mass, com, inertia, armature)
    check = {"mass": 0.0, "com": 0.0, "armature": float(np.abs(pm.armature - mj.dof_armature).max())}
    for j in range(nv):
        b = mj.jnt_bodyid[j]
        check["mass"] = max(check["mass"], abs(pm.inertias[j + 1].mass - mj.body_mass[b]))
        check["com"] = max(check["com"], float(np.abs(pm.inertias[j + 1].lever - mj.body_ipos[b]).max()))
    pd = pm.createData()
    rng = np.random.default_rng(0)
    import mujoco
    md = mujoco.MjData(mj)
    Mj = np.zeros((nv, nv))
    err_M = err_g = 0.0
    for _ in range(5):
        q = rng.uniform(-1, 1, nq)
        md.qpos[:] = q
        md.qvel[:] = 0
        mujoco.mj_forward(mj, md)
        mujoco.mj_fullM(mj, Mj, md.qM) if hasattr(md, "qM") else mujoco.mj_fullM(mj, md, Mj)
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        err_M = max(err_M, float(np.abs(Mp - Mj).max()))
        err_g = max(err_g, float(np.abs(pin.computeGeneralizedGravity(pm, pd, q) - md.qfrc_bias).max()))
    check["M(q)"], check["g(q)"] = err_M, err_g

    state = crocoddyl.StateMultibody(pm)
    act = crocoddyl.ActuationModelFull(state)
    nu = act.nu
    big = 1e10
    lim_bounds = crocoddyl.ActivationBounds(np.r_[cost.q_min, -big * np.ones(nv)], np.r_[cost.q_max, big * np.ones(nv)])

    def limit_cost():
        return crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelQuadraticBarrier(lim_bounds),
                                           crocoddyl.ResidualModelState(state, nu))

    # crocoddyl costs are 1/2 w |r|^2 and the Euler running cost is dt * l: weights 2 w (see cost.py)
    run = crocoddyl.CostModelSum(state, nu)
    run.addCost("energy", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelControl(state, nu)), 2 * w.w_e)
    run.addCost("joint_limit", limit_cost(), 2 * w.w_pb)
    term = crocoddyl.CostModelSum(state, nu)
    fid = pm.getFrameId(cost.site)
    term.addCost("position", crocoddyl.CostModelResidual(
        state, crocoddyl.ResidualModelFrameTranslation(state, fid, np.asarray(cost.target.pos, float), nu)), 2 * w.w_p)
    term.addCost("velocity", crocoddyl.CostModelResidual(
        state, crocoddyl.ActivationModelWeightedQuad(np.r_[np.zeros(nq), np.ones(nv)]),
        crocoddyl.ResidualModelState(state, nu)), 2 * w.w_v)
    term.addCost("joint_limit", limit_cost(), 2 * w.w_pb * dt)  # the k = K running state term
    running = crocoddyl.IntegratedActionModelEuler(crocoddyl.DifferentialActionModelFreeFwdDynamics(state, act, run), dt)
    terminal = crocoddyl.IntegratedActionModelEuler(crocoddyl.DifferentialActionModelFreeFwdDynamics(state, act, term), 0.0)
    problem = crocoddyl.ShootingProblem(x0, [running] * N, terminal)

    us0 = ours.gravity_guess(x0)
    xs_ours = ours.rollout(x0, us0)
    xs_croc = np.array(problem.rollout(list(us0)))
    check["rollout_max_abs_diff"] = float(np.abs(xs_croc - xs_ours).max())
    c_croc = problem.calc(list(xs_ours), list(us0))
    c_ours = ours.cost(xs_ours, us0)
    check["initial_cost_ours"], check["initial_cost_crocoddyl"] = c_ours, float(c_croc)

    # ours (cold, then multi-resolution)
    sol, T_ours, tr_ours = timed_solve(ours, x0, us0)
    t0 = time.perf_counter()
    mr = solve_multires(ours, x0)
    T_mr = time.perf_counter() - t0

    # Crocoddyl FDDP, same initial guess (its rollout: a feasible start)
    solver = crocoddyl.SolverFDDP(problem)
    tr_croc = []

    class Trace(crocoddyl.CallbackAbstract):
        def __init__(self):
            crocoddyl.CallbackAbstract.__init__(self)

        def __call__(self, s):
            tr_croc.append((time.perf_counter() - t_start, float(s.cost)))

    solver.setCallbacks([Trace()])
    t_start = time.perf_counter()
    solver.solve(list(xs_croc), list(us0), 500, True, 1e-9)
    T_croc = time.perf_counter() - t_start
    it_croc = int(solver.iter) + 1
    us_c = np.array(solver.us)
    c_croc_ours_model = ours.cost(ours.rollout(x0, us_c), us_c)  # Crocoddyl's controls on our model

    best = min(sol.cost, float(solver.cost), mr.solution.cost)
    t_ours = time_to_within(tr_ours, best)
    t_croc = time_to_within(tr_croc, best)
    t_mr = T_mr if mr.solution.cost <= best * 1.01 else None
    per_ours = T_ours / max(sol.iterations, 1)
    per_croc = T_croc / max(it_croc, 1)
    emit({
        "case": "crocoddyl_peer", "env": env_id, "target": target, "N": N, "dt": dt,
        "model_check_max_abs_diff": check, "crocoddyl_threads": int(getattr(problem, "nthreads", 1)),
        "ours": {"time_s": round(T_ours, 3), "iterations": sol.iterations, "cost": sol.cost,
                 "status": sol.status.name, "time_to_1pct_s": t_ours, "per_iteration_ms": round(1e3 * per_ours, 2),
                 "bounds_active_steps": int(sol.clamped.any(axis=1).sum())},
        "ours_multires": {"time_s": round(T_mr, 3), "cost": mr.solution.cost, "coarse_iterations": mr.coarse_iterations,
                          "fine_iterations": mr.fine_iterations},
        "crocoddyl": {"time_s": round(T_croc, 3), "iterations": it_croc, "cost": float(solver.cost),
                      "cost_on_our_model": c_croc_ours_model, "time_to_1pct_s": t_croc,
                      "per_iteration_ms": round(1e3 * per_croc, 2)},
        "best_cost": best,
        "ratio_time_to_1pct": None if (t_ours is None or t_croc is None) else round(t_ours / t_croc, 3),
        "ratio_multires_time_to_1pct": None if (t_mr is None or t_croc is None) else round(t_mr / t_croc, 3),
        "ratio_per_iteration": round(per_ours / per_croc, 3),
    })


def main(argv=None) -> None:
    """Command line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4-DoF only")
    ap.add_argument("--no-crocoddyl", action="store_true", help="skip the Crocoddyl peer comparison")
    ap.add_argument("--only-crocoddyl", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    emit({"case": "machine", "cpus": os.cpu_count(), "python": sys.version.split()[0],
          "load_avg_1min": os.getloadavg()[0]})
    if not args.only_crocoddyl:
        for env_id in (["WamReach4-v0"] if args.quick else ["WamReach4-v0", "WamReach7-v0"]):
            bench_env(env_id)
    if not args.no_crocoddyl:
        crocoddyl_peer("WamReach4-v0" if args.quick else "WamReach7-v0")


if __name__ == "__main__":
    main()
