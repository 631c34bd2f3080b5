"""Speed and optimality of the ILQG planner (issue 3): a single-threaded Crocoddyl peer, the default planner
on the paper's tasks, and per-phase costs against their floors.

Prints one JSON object per line (``json.dumps``: a time a solver never reaches is ``Infinity``, never
``null``; every timing is a median over paired, interleaved rounds unless said otherwise):

* ``{"case": "machine", "cpus", "python", "load_avg_1min", "versions": {"mujoco", "numpy", "crocoddyl",
  "pinocchio"}}``: first line (a missing package's version is the string ``"absent"``).
* ``{"case": "crocoddyl_peer", "dof", "env", "target", "N", "dt", "threads": 1, "rounds", "load_avg_1min",
  "best_cost", "ours", "ours_cold", "fddp", "boxfddp", "ratio_time_to_1pct", "ratio_per_iteration",
  "model_check_max_abs_diff", "time_to_other_final_cost"}``, per dof (``WamReach4-v0`` / ``WamReach7-v0``,
  target "center"): the peer problem (energy + joint-limit penalty + terminal position/velocity, friction
  and damping off, Euler dt = 0.002 s, N = 800, gravity-compensation initial guess), solved single-threaded
  by every solver: ours with ``make_problem(..., threads=1)`` (``ours``: the default planner
  :func:`~wam_ofc_gym.problem.plan_reach`; ``ours_cold``: :func:`~wam_ofc_gym.ilqg.solve` from g(q0)), and
  Crocoddyl 3.2.1 with ``ShootingProblem.nthreads = 1`` (``fddp``: ``SolverFDDP``, unconstrained controls;
  ``boxfddp``: ``SolverBoxFDDP`` with ``u_lb``/``u_ub`` = the actuators' ctrlrange, our box: the like-for-like
  peer), each from the same start (Crocoddyl: the gravity guess and its rollout, ``solve(xs, us, 500, True,
  1e-9)``: at most 500 iterations like our default ``ILQGConfig().max_iter``). Each solver object has

  - ``final_cost``: the solver's own final cost (Crocoddyl's cost and ours agree on the same trajectory to
    rounding, relative ~1e-15: ``model_check_max_abs_diff.initial_cost`` and ``final_cost_*_vs_our_model``);
    Crocoddyl's also ``cost_on_our_model`` (its controls rolled out and costed by our model; MuJoCo clamps
    controls outside ctrlrange, so it differs from ``final_cost`` when they leave the box), ``feasible`` (no
    gaps) and
    ``max_ctrl_violation_Nm`` (largest excursion outside ctrlrange, 0 if inside);
  - ``iterations`` (Crocoddyl: ``solver.iter + 1``, the number of callbacks; ours: fine-grid ones);
    ``time_s``: wall time of the whole call (ours: including plan_reach's coarse solve);
  - ``time_to_1pct_s``: first wall time (since the solver's start, recorded by a per-iteration callback)
    at which its cost is <= best_cost (1 + 0.01); ``Infinity`` if never;
  - ``ms_per_iteration``: mean wall time between consecutive iteration callbacks (one fine-grid iteration:
    for ``ours`` this excludes the coarse solve, so it is comparable to a Crocoddyl iteration);
  - ``final_cost_spread``: max - min of the final cost over the rounds (0: deterministic);
  - ours: also ``status`` (and ``strategy``, ``coarse_iterations`` for ``ours``).

  ``best_cost`` = min over rounds of the four ``final_cost`` (a Crocoddyl run that ends infeasible, i.e. with
  gaps, does not count); ``ratio_time_to_1pct`` = ours / fddp time_to_1pct_s
  (``Infinity`` if ours never gets within 1 %, 0 if only FDDP never does); ``ratio_per_iteration`` = ours /
  fddp ms_per_iteration; ``time_to_other_final_cost``: ``ours_to_fddp_final_s`` (first time ours' cost is
  <= FDDP's final cost) and ``fddp_to_ours_final_s`` (vice versa), ``Infinity`` if never;
  ``model_check_max_abs_diff``: Pinocchio's model (from the same MJCF) vs ours: per-joint mass, centre of
  mass, armature, M(q) and g(q) at 5 random q, the gravity-guess rollout, the initial cost, and each
  Crocoddyl solver's final cost vs its controls costed on our model.
  When Crocoddyl or Pinocchio cannot be imported, or with ``--no-crocoddyl``:
  ``{"case": "crocoddyl_peer", "skipped": reason}`` (one line).
* ``{"case": "default_optimality", "env", "target", "default": {"cost", "iterations", "coarse_iterations",
  "time_s", "status", "strategy"}, "candidates": {"cold", "multires", "warm_from_<target>", ...,
  "long_tight"}, "long_tight_from", "long_tight_iterations", "long_tight_status", "best_cost",
  "default_within_pct"}``, per paper task (``WamReach4-v0`` and ``WamReach7-v0`` center/left/right,
  ``WamReach7Pose-v0`` front/down; env cost, friction on, threads=1): ``default`` =
  ``plan_reach(problem, x0)`` (one run); candidates: ``cold`` = ``solve`` from g(q0), ``multires`` =
  ``solve_multires``, ``warm_from_X`` = ``solve`` from the default plan's controls of the env's other
  target X, ``long_tight`` = the best of default and the other candidates re-solved with
  ``ILQGConfig(tol=1e-10, grad_tol=1e-9, max_iter=2000)`` (``long_tight_from`` names it); ``best_cost`` =
  min of default and candidates; ``default_within_pct`` = 100 (default - best) / best.
* ``{"case": "real_speed", "env", "target": "center", "time_s", "time_s_rounds", "iterations",
  "coarse_iterations", "cost", "cost_spread", "load_avg_1min"}``: the default plan of the 4-DoF and 7-DoF center task
  (friction on, threads=1), rounds interleaved between the two envs.
* ``{"case": "phases", "dof", "env", "target", "N", "rounds", "plan_status", "linearize_ms",
  "floor_transitionFD_ms", "linearize_ratio", "rollout_closed_loop_ms", "floor_mj_step_ms", "rollout_ratio",
  "backward_ms", "floor_riccati_ms", "backward_ratio", "floor_kind", "backward_load_ms", "backward_ok",
  "backward_boxqp_steps", "backward_native", ["floor_native_vs_numpy_max_abs_diff", "floor_riccati_numpy_ms"],
  "native_kernels", "load_avg_1min"}`` (7-DoF center, N = 800, friction
  on, threads=1, about the converged default plan): ``problem.linearize(xs, us)`` vs bare
  ``mujoco.mjd_transitionFD(eps=1e-6, forward)`` x N on ``problem.dynamics.model`` at the plan's middle
  state, setting no state in between; ``problem.rollout_closed_loop(x0, xs, us, K, k, 1.0)`` vs raw
  ``mujoco.mj_step`` x N (the first control held; the floors of ``bench/timing.py``, shared with
  ``bench/dynamics_speed.py``); ``Backward.run`` (after ``load(A, B, problem.quadratize(xs, us))``, at the plan's final mu, with
  the box) vs a plain unconstrained Riccati recursion: ``floor_kind`` ``"native"`` (the compiled one of
  ``wam_ofc_gym/csrc/riccati.c``, when ``wam_ofc_gym.native.LIB`` has it) or ``"numpy"`` (a per-step numpy
  loop, :func:`numpy_riccati`). ``*_ratio`` = phase / floor, measured in the same paired rounds (R pairs,
  alternating which runs first). ``backward_load_ms``: ``Backward.load`` (not in ``backward_ms``);
  ``backward_ok``: ``run`` succeeded; ``backward_boxqp_steps``: steps where the box-QP ran;
  ``backward_native``: ``Backward.native_used`` (``null`` if the attribute does not exist); with the native
  floor also its max abs difference in [k | K] from the numpy one and the numpy floor's time;
  ``native_kernels``: ``wam_ofc_gym.native.available()``.

Usage: ``python bench/ilqg_speed.py [--quick] [--no-crocoddyl] [--rounds R] [--cases LIST]``, LIST a comma
list of ``peer,optimality,speed,phases`` (default: all).
``--quick``: 4-DoF only (peer, speed and phases on the 4-DoF center task), 1 round, optimality only for
4-DoF center (without warm_from candidates). BLAS/OpenMP pools default to one thread
(``OMP_NUM_THREADS`` etc. are set to 1 unless already set). Crocoddyl is the optional ``[bench]`` extra
(``pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0``).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # single-threaded on every side (before numpy is imported)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # bench/timing.py, also when loaded by path

import wam_ofc_gym  # noqa: E402,F401  (registers the envs)
from wam_ofc_gym import native  # noqa: E402
from wam_ofc_gym.cost import ReachCost  # noqa: E402
from wam_ofc_gym.ilqg import ILQGConfig, solve  # noqa: E402
from wam_ofc_gym.ilqg.backward import Backward, native_riccati_plain  # noqa: E402
from wam_ofc_gym.problem import make_problem, plan_reach, solve_multires  # noqa: E402
from timing import mj_step_floor, transition_fd_floor  # noqa: E402  (bench/timing.py)

ASSETS = os.path.join(os.path.dirname(wam_ofc_gym.__file__), "envs", "assets")
INF = float("inf")
PAPER_TASKS = {
    "WamReach4-v0": ("center", "left", "right"),
    "WamReach7-v0": ("center", "left", "right"),
    "WamReach7Pose-v0": ("front", "down"),
}
ENV_OF_DOF = {4: "WamReach4-v0", 7: "WamReach7-v0"}
LONG_TIGHT = ILQGConfig(tol=1e-10, grad_tol=1e-9, max_iter=2000)
ALL_CASES = ("peer", "optimality", "speed", "phases")


# ------------------------------------------------------------------ helpers
def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (np.floating, np.bool_)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj: dict) -> str:
    """One JSON line; non-finite floats as ``Infinity``/``NaN`` (Python's json.loads accepts them)."""
    return json.dumps(obj, default=_json_default)


def emit(obj: dict) -> None:
    """Print one JSON line (flushed)."""
    print(dumps(obj), flush=True)


def load_avg() -> float:
    """1-minute load average of the machine."""
    return round(os.getloadavg()[0], 2)


def start(env_id: str, target: str):
    """(env, x0 (nx,)) after ``reset(seed=0, options={"target": target})``."""
    env = gym.make(env_id)
    env.reset(seed=0, options={"target": target})
    d = env.unwrapped.data
    return env, np.concatenate([d.qpos, d.qvel])


def time_to_reach(trace, level: float) -> float:
    """First time (s) in ``trace`` [(t s, cost)] with cost <= level; ``inf`` if never."""
    for t, c in trace:
        if c <= level:
            return float(t)
    return INF


def time_to_within(trace, best: float, rel: float = 0.01) -> float:
    """First time (s) in ``trace`` with cost <= best (1 + rel); ``inf`` if never."""
    return time_to_reach(trace, best * (1.0 + rel))


def ratio(ours: float, peer: float) -> float:
    """ours / peer in float math: ``inf`` when ours is ``inf`` (never got there), 0 when only peer is."""
    if math.isinf(ours):
        return INF
    if math.isinf(peer):
        return 0.0
    return ours / peer


def ms_per_iteration(trace, time_s: float, iterations: int) -> float:
    """Mean wall time between consecutive iteration callbacks, ms (``time_s / iterations`` with < 2)."""
    if len(trace) >= 2:
        return 1e3 * (trace[-1][0] - trace[0][0]) / (len(trace) - 1)
    return 1e3 * time_s / max(iterations, 1)


def median(values) -> float:
    """Median (``inf`` entries sort last, so a solver that never gets there in most rounds stays inf)."""
    return float(statistics.median(values))


def interleaved(names, r: int):
    """The run order of round ``r``: as given on even rounds, reversed on odd ones."""
    return list(names) if r % 2 == 0 else list(reversed(names))


def versions() -> dict:
    """Versions of the packages the comparison depends on."""
    out = {"mujoco": mujoco.__version__, "numpy": np.__version__}
    for name, mod in (("crocoddyl", "crocoddyl"), ("pinocchio", "pinocchio")):
        try:
            out[name] = __import__(mod).__version__
        except Exception:  # noqa: BLE001 - optional packages
            out[name] = "absent"
    return out


class Trace:
    """Per-iteration (wall time since :meth:`start`, cost) records; callable as our solver's callback."""

    def __init__(self):
        self.points: list[tuple[float, float]] = []
        self.t0 = time.perf_counter()

    def start(self) -> "Trace":
        self.points.clear()
        self.t0 = time.perf_counter()
        return self

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def __call__(self, entry) -> None:
        self.points.append((self.elapsed(), float(entry.cost)))


# ------------------------------------------------------------------ Crocoddyl peer problem
def peer_cost(env) -> ReachCost:
    """The env's task cost with the terms Crocoddyl cannot express switched off: no velocity-limit penalty
    (w_vb = 0) and no soft start/stop (w_soft = 0); energy, joint-limit penalty, terminal position and
    velocity as in the paper."""
    c = env.unwrapped.cost
    w = dataclasses.replace(c.weights, w_vb=0.0, w_soft=0.0)
    return ReachCost(c.model, c.target, horizon=c.horizon, dt=c.dt, weights=w,
                     q_limits=np.stack([c.q_min, c.q_max], axis=1), qd_limits=c.qd_max, site=c.site)


def model_check(pin, pm, mj) -> dict:
    """Max abs differences between Pinocchio's model and MuJoCo's: per-joint mass, com, armature, and
    M(q), g(q) at 5 random configurations."""
    nv = mj.nv
    check = {"mass": 0.0, "com": 0.0, "armature": float(np.abs(pm.armature - mj.dof_armature).max())}
    for j in range(nv):
        b = mj.jnt_bodyid[j]
        check["mass"] = max(check["mass"], abs(pm.inertias[j + 1].mass - mj.body_mass[b]))
        check["com"] = max(check["com"], float(np.abs(pm.inertias[j + 1].lever - mj.body_ipos[b]).max()))
    pd = pm.createData()
    rng = np.random.default_rng(0)
    md = mujoco.MjData(mj)
    Mj = np.zeros((nv, nv))
    err_M = err_g = 0.0
    for _ in range(5):
        q = rng.uniform(-1, 1, nv)
        md.qpos[:] = q
        md.qvel[:] = 0
        mujoco.mj_forward(mj, md)
        mujoco.mj_fullM(mj, Mj, md.qM) if hasattr(md, "qM") else mujoco.mj_fullM(mj, md, Mj)  # API of mujoco < / >= 3.3
        Mp = pin.crba(pm, pd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        err_M = max(err_M, float(np.abs(Mp - Mj).max()))
        err_g = max(err_g, float(np.abs(pin.computeGeneralizedGravity(pm, pd, q) - md.qfrc_bias).max()))
    check["M(q)"], check["g(q)"] = err_M, err_g
    return check


def croc_problem(crocoddyl, pm, cost: ReachCost, x0, u_bounds=None):
    """Crocoddyl's shooting problem of the peer task (``nthreads = 1``); ``u_bounds`` = (lb, ub) sets the
    running model's control box (for SolverBoxFDDP)."""
    w, dt, N = cost.weights, cost.dt, cost.horizon
    nq = nv = pm.nv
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
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics
    running = crocoddyl.IntegratedActionModelEuler(dam(state, act, run), dt)
    if u_bounds is not None:
        running.u_lb, running.u_ub = np.asarray(u_bounds[0], float), np.asarray(u_bounds[1], float)
    terminal = crocoddyl.IntegratedActionModelEuler(dam(state, act, term), 0.0)
    problem = crocoddyl.ShootingProblem(x0, [running] * N, terminal)
    problem.nthreads = 1  # its default is 2, and OMP_NUM_THREADS does not reach it
    return problem


def build_peer(crocoddyl, pin, env_id: str, target: str = "center") -> dict:
    """Our peer problem, Crocoddyl's two problems (unboxed, boxed) and the model checks."""
    env, x0 = start(env_id, target)
    cost = peer_cost(env)
    ours = make_problem(env, cost, friction=False, threads=1)  # no Coulomb friction and no damping
    mj = ours.dynamics.model
    pm = pin.buildModelFromMJCF(os.path.join(ASSETS, f"wam{mj.nv}.xml"))
    check = model_check(pin, pm, mj)
    croc = croc_problem(crocoddyl, pm, cost, x0)
    croc_box = croc_problem(crocoddyl, pm, cost, x0, (ours.u_min, ours.u_max))
    us0 = ours.gravity_guess(x0)
    xs_ours = ours.rollout(x0, us0)
    xs_croc = np.array(croc.rollout(list(us0)))
    check["rollout"] = float(np.abs(xs_croc - xs_ours).max())
    check["initial_cost"] = abs(float(croc.calc(list(xs_ours), list(us0))) - ours.cost(xs_ours, us0))
    threads = {"crocoddyl": [int(croc.nthreads), int(croc_box.nthreads)], "ours": ours.dynamics.threads}
    if threads["crocoddyl"] != [1, 1] or threads["ours"] != 1:
        raise RuntimeError(f"not single-threaded: {threads}")
    return {"env": env, "x0": x0, "ours": ours, "croc": croc, "croc_box": croc_box, "us0": us0, "xs0": xs_croc,
            "check": check, "N": cost.horizon, "dt": cost.dt}


# ------------------------------------------------------------------ one run of each solver
def run_ours(problem, x0, planner: str) -> dict:
    """One run of our default planner (``"ours"``) or of a cold solve (``"ours_cold"``)."""
    tr = Trace().start()
    if planner == "ours":
        plan = plan_reach(problem, x0, callback=tr)
        T = tr.elapsed()
        sol = plan.solution
        extra = {"strategy": plan.strategy, "coarse_iterations": plan.coarse_iterations}
        iters = plan.iterations
    else:
        sol = solve(problem, x0, problem.gravity_guess(x0), ILQGConfig(), callback=tr)
        T = tr.elapsed()
        extra, iters = {}, sol.iterations
    return {"final_cost": float(sol.cost), "iterations": int(iters), "time_s": T, "trace": list(tr.points),
            "status": sol.status.name, "us": sol.us, **extra}


def run_crocoddyl(crocoddyl, peer: dict, kind: str) -> dict:
    """One run of Crocoddyl's FDDP (``"fddp"``) or BoxFDDP (``"boxfddp"``) from the gravity guess (its
    rollout: a feasible start), at most 500 iterations, initial regularisation 1e-9."""
    problem = peer["croc_box"] if kind == "boxfddp" else peer["croc"]
    solver = (crocoddyl.SolverBoxFDDP if kind == "boxfddp" else crocoddyl.SolverFDDP)(problem)
    points: list[tuple[float, float]] = []
    clock = {"t0": time.perf_counter()}

    class Callback(crocoddyl.CallbackAbstract):
        def __init__(self):
            crocoddyl.CallbackAbstract.__init__(self)

        def __call__(self, s):
            points.append((time.perf_counter() - clock["t0"], float(s.cost)))

    solver.setCallbacks([Callback()])
    xs0, us0 = list(peer["xs0"]), list(peer["us0"])
    clock["t0"] = time.perf_counter()
    solver.solve(xs0, us0, 500, True, 1e-9)
    T = time.perf_counter() - clock["t0"]
    ours, x0 = peer["ours"], peer["x0"]
    us = np.array(solver.us)
    viol = float(np.maximum(np.maximum(us - ours.u_max, ours.u_min - us), 0.0).max())
    # solver.iter is the 0-based index of the last iteration; the callback runs once per iteration
    return {"final_cost": float(solver.cost), "iterations": len(points), "time_s": T, "trace": points,
            "cost_on_our_model": float(ours.cost(ours.rollout(x0, us), us)),
            "feasible": bool(solver.isFeasible), "max_ctrl_violation_Nm": viol}


def run_peer_solver(name: str, crocoddyl, peer: dict) -> dict:
    if name in ("ours", "ours_cold"):
        return run_ours(peer["ours"], peer["x0"], name)
    return run_crocoddyl(crocoddyl, peer, name)


def summarize(runs: list[dict], best: float) -> dict:
    """Median timings over rounds of one solver's runs (costs: the first round's, plus their spread)."""
    first = runs[0]
    costs = [r["final_cost"] for r in runs]
    out = {"final_cost": first["final_cost"], "final_cost_spread": max(costs) - min(costs),
           "iterations": first["iterations"],
           "time_s": median([r["time_s"] for r in runs]),
           "time_to_1pct_s": median([time_to_within(r["trace"], best) for r in runs]),
           "ms_per_iteration": median([ms_per_iteration(r["trace"], r["time_s"], r["iterations"]) for r in runs])}
    if len({r["iterations"] for r in runs}) > 1:
        out["iterations_rounds"] = [r["iterations"] for r in runs]
    for k in ("status", "strategy", "coarse_iterations", "cost_on_our_model", "feasible", "max_ctrl_violation_Nm"):
        if k in first:
            out[k] = first[k]
    return out


def crocoddyl_peer(dof: int, rounds: int) -> None:
    """The peer comparison of one dof, ``rounds`` paired rounds in alternating order; prints one line."""
    try:
        import crocoddyl
        import pinocchio as pin
    except Exception as e:  # pragma: no cover - depends on the optional extra
        emit({"case": "crocoddyl_peer", "skipped": f"crocoddyl/pinocchio not importable ({type(e).__name__}: {e}); "
              "pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0"})
        return
    env_id = ENV_OF_DOF[dof]
    peer = build_peer(crocoddyl, pin, env_id)
    names = ["ours", "ours_cold", "fddp", "boxfddp"]
    runs = {n: [] for n in names}
    for r in range(rounds):
        for n in interleaved(names, r):
            runs[n].append(run_peer_solver(n, crocoddyl, peer))
    # Crocoddyl's cost of an infeasible (gapped) trajectory is not the cost of any control sequence
    best = min(run["final_cost"] for n in names for run in runs[n] if run.get("feasible", True))
    res = {n: summarize(runs[n], best) for n in names}
    check = dict(peer["check"])
    for n in ("fddp", "boxfddp"):
        check[f"final_cost_{n}_vs_our_model"] = abs(res[n]["final_cost"] - res[n]["cost_on_our_model"])
    # and the other way round: our final controls rolled out and priced by Crocoddyl's problem
    for n in ("ours", "ours_cold"):
        us = runs[n][0]["us"]
        xs_c = peer["croc"].rollout(list(us))
        check[f"final_cost_{n}_on_crocoddyl_model"] = abs(float(peer["croc"].calc(xs_c, list(us))) - res[n]["final_cost"])
    other = {
        "ours_to_fddp_final_s": median([time_to_reach(r["trace"], res["fddp"]["final_cost"]) for r in runs["ours"]]),
        "fddp_to_ours_final_s": median([time_to_reach(r["trace"], res["ours"]["final_cost"]) for r in runs["fddp"]]),
    }
    emit({"case": "crocoddyl_peer", "dof": dof, "env": env_id, "target": "center", "N": peer["N"], "dt": peer["dt"],
          "threads": 1, "rounds": rounds, "load_avg_1min": load_avg(), "best_cost": best, **res,
          "ratio_time_to_1pct": ratio(res["ours"]["time_to_1pct_s"], res["fddp"]["time_to_1pct_s"]),
          "ratio_per_iteration": ratio(res["ours"]["ms_per_iteration"], res["fddp"]["ms_per_iteration"]),
          "model_check_max_abs_diff": check, "time_to_other_final_cost": other})


# ------------------------------------------------------------------ default planner on the paper's tasks
def default_plan(env_id: str, target: str) -> dict:
    """Problem, x0 and the default plan (``plan_reach``, one timed run) of one real task."""
    env, x0 = start(env_id, target)
    problem = make_problem(env, threads=1)
    t0 = time.perf_counter()
    plan = plan_reach(problem, x0)
    T = time.perf_counter() - t0
    return {"problem": problem, "x0": x0, "plan": plan, "time_s": T}


def candidates(task: dict, others: dict) -> tuple[dict, dict]:
    """The candidate costs of one task (see the module docstring) and the long_tight solve's details."""
    p, x0, plan = task["problem"], task["x0"], task["plan"]
    sols = {"default": plan.solution,
            "cold": solve(p, x0, p.gravity_guess(x0)),
            "multires": solve_multires(p, x0).solution}
    for name, o in others.items():
        sols[f"warm_from_{name}"] = solve(p, x0, o["plan"].solution.us)
    best_name = min(sols, key=lambda n: sols[n].cost)
    tight = solve(p, x0, sols[best_name].us, LONG_TIGHT)
    costs = {n: float(s.cost) for n, s in sols.items() if n != "default"}
    costs["long_tight"] = float(tight.cost)
    info = {"long_tight_from": best_name, "long_tight_iterations": tight.iterations,
            "long_tight_status": tight.status.name}
    return costs, info


def default_optimality(env_id: str, targets) -> None:
    """One ``default_optimality`` line per target of ``env_id`` (the default plans of all targets first)."""
    tasks = {t: default_plan(env_id, t) for t in targets}
    for t, task in tasks.items():
        plan = task["plan"]
        cand, info = candidates(task, {o: tasks[o] for o in targets if o != t})
        dflt = float(plan.solution.cost)
        best = min([dflt, *cand.values()])
        emit({"case": "default_optimality", "env": env_id, "target": t,
              "default": {"cost": dflt, "iterations": plan.iterations, "coarse_iterations": plan.coarse_iterations,
                          "time_s": task["time_s"], "status": plan.solution.status.name, "strategy": plan.strategy},
              "candidates": cand, **info, "best_cost": best, "default_within_pct": 100.0 * (dflt - best) / best})


def real_speed(dofs, rounds: int) -> None:
    """Median wall time of the default plan of each dof's center task, rounds interleaved over the envs."""
    setup = {d: start(ENV_OF_DOF[d], "center") for d in dofs}
    problems = {d: make_problem(setup[d][0], threads=1) for d in dofs}
    res = {d: [] for d in dofs}
    for r in range(rounds):
        for d in interleaved(dofs, r):
            t0 = time.perf_counter()
            plan = plan_reach(problems[d], setup[d][1])
            res[d].append((time.perf_counter() - t0, plan))
    for d in dofs:
        plans = [p for _, p in res[d]]
        costs = [p.solution.cost for p in plans]
        emit({"case": "real_speed", "env": ENV_OF_DOF[d], "target": "center",
              "time_s": median([t for t, _ in res[d]]), "time_s_rounds": [t for t, _ in res[d]],
              "iterations": plans[0].iterations, "coarse_iterations": plans[0].coarse_iterations,
              "cost": costs[0], "cost_spread": max(costs) - min(costs), "load_avg_1min": load_avg()})


# ------------------------------------------------------------------ per-phase costs vs their floors
def numpy_riccati(A, B, d):
    """Plain unconstrained Riccati recursion (no box, no regularisation): (k (N, nu), K (N, nu, nx)).

    The floor of the backward pass: the same Q-function algebra in per-step numpy products and one LAPACK
    ``posv`` per step (as :class:`~wam_ofc_gym.ilqg.backward.Backward` uses), nothing else."""
    from scipy.linalg import lapack

    N, nx, nu = B.shape
    Vx, Vxx = d.lx[N].copy(), d.lxx[N].copy()
    k, K = np.empty((N, nu)), np.empty((N, nu, nx))
    rhs = np.empty((nu, 1 + nx))
    for t in range(N - 1, -1, -1):
        At, Bt = A[t], B[t]
        AtV, BtV = At.T @ Vxx, Bt.T @ Vxx
        Quu = d.luu[t] + BtV @ Bt
        rhs[:, 0] = d.lu[t] + Bt.T @ Vx
        rhs[:, 1:] = d.lux[t] + BtV @ At
        _, X, info = lapack.dposv(Quu, rhs)
        if info != 0:
            raise RuntimeError(f"numpy_riccati: Quu not positive definite at t = {t}")
        k[t], K[t] = -X[:, 0], -X[:, 1:]
        Qux = rhs[:, 1:]
        Vx = d.lx[t] + At.T @ Vx + Qux.T @ k[t]
        Vxx = d.lxx[t] + AtV @ At + Qux.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K


def native_riccati():
    """The compiled plain Riccati recursion of ``wam_ofc_gym/csrc/riccati.c``,
    :func:`wam_ofc_gym.ilqg.backward.native_riccati_plain` (``f(A, B, d) -> KK (N, nu, nx+1) = [k | K]``),
    or ``None`` when the native library does not have it."""
    lib = native.LIB
    if lib is None or not hasattr(lib, "wam_riccati_plain"):
        return None
    return native_riccati_plain


def timed(fn) -> float:
    """Wall time of one call, ms."""
    t0 = time.perf_counter()
    fn()
    return 1e3 * (time.perf_counter() - t0)


def phase_floors(problem, x0, xs, us):
    """Callables of the two simulation floors (``bench/timing.py``, as ``bench/dynamics_speed.py`` uses):
    bare mjd_transitionFD x N (forward differences, eps 1e-6, at the plan's middle state) and raw mj_step x N
    from x0 (the first control held)."""
    m, N = problem.dynamics.model, len(us)
    return (transition_fd_floor(m, xs[N // 2], us[N // 2], 1e-6, False, N),
            mj_step_floor(m, x0, us[0], N))


def phase_setup(dof: int) -> dict:
    """The converged default plan of the dof's center task and everything the phase timings need."""
    env_id = ENV_OF_DOF[dof]
    env, x0 = start(env_id, "center")
    p = make_problem(env, threads=1)
    sol = plan_reach(p, x0).solution
    xs, us = sol.xs, sol.us
    A, B = p.linearize(xs, us)
    d = p.quadratize(xs, us)
    bw = Backward(p.N, p.nx, p.nu, ILQGConfig())
    bw.load(A, B, d)
    return {"env_id": env_id, "p": p, "x0": x0, "sol": sol, "A": A, "B": B, "d": d, "bw": bw,
            "lo": p.u_min - us, "hi": p.u_max - us}


def phases(dof: int, rounds: int) -> None:
    """Linearisation, closed-loop rollout and backward pass about the converged default plan, each timed
    against its floor in paired rounds (alternating which of the pair runs first); prints one line."""
    s = phase_setup(dof)
    p, x0, sol, A, B, d, bw, lo, hi = (s[k] for k in ("p", "x0", "sol", "A", "B", "d", "bw", "lo", "hi"))
    xs, us, K, k = sol.xs, sol.us, sol.K, sol.k
    ok = bw.run(sol.mu, lo, hi, True)
    riccati = native_riccati()
    kind = "native" if riccati is not None else "numpy"
    extra = {"backward_ok": bool(ok), "backward_boxqp_steps": int(bw.n_boxqp),
             "backward_native": getattr(bw, "native_used", None)}
    if riccati is not None:  # the compiled floor computes what the numpy one does
        k_np, K_np = numpy_riccati(A, B, d)
        KK = riccati(A, B, d)
        extra["floor_native_vs_numpy_max_abs_diff"] = float(max(np.abs(KK[:, :, 0] - k_np).max(),
                                                                np.abs(KK[:, :, 1:] - K_np).max()))
    riccati = riccati or numpy_riccati
    fd, step = phase_floors(p, x0, xs, us)
    pairs = {
        "linearize": (lambda: p.linearize(xs, us), fd),
        "rollout": (lambda: p.rollout_closed_loop(x0, xs, us, K, k, 1.0), step),
        "backward": (lambda: bw.run(sol.mu, lo, hi, True), lambda: riccati(A, B, d)),
    }
    t = {name: ([], []) for name in pairs}
    load_ms, numpy_ms = [], []
    for r in range(rounds):
        for name, (phase, floor) in pairs.items():
            for which in interleaved((0, 1), r):
                t[name][which].append(timed(phase if which == 0 else floor))
        load_ms.append(timed(lambda: bw.load(A, B, d)))
        if kind == "native":
            numpy_ms.append(timed(lambda: numpy_riccati(A, B, d)))
    med = {name: (median(a), median(b)) for name, (a, b) in t.items()}
    if numpy_ms:
        extra["floor_riccati_numpy_ms"] = median(numpy_ms)
    emit({"case": "phases", "dof": dof, "env": s["env_id"], "target": "center", "N": p.N, "rounds": rounds,
          "plan_status": sol.status.name,
          "linearize_ms": med["linearize"][0], "floor_transitionFD_ms": med["linearize"][1],
          "linearize_ratio": med["linearize"][0] / med["linearize"][1],
          "rollout_closed_loop_ms": med["rollout"][0], "floor_mj_step_ms": med["rollout"][1],
          "rollout_ratio": med["rollout"][0] / med["rollout"][1],
          "backward_ms": med["backward"][0], "floor_riccati_ms": med["backward"][1],
          "backward_ratio": med["backward"][0] / med["backward"][1], "floor_kind": kind,
          "backward_load_ms": median(load_ms), **extra,
          "native_kernels": native.available(), "load_avg_1min": load_avg()})


# ------------------------------------------------------------------ command line
def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4-DoF only, 1 round, optimality of 4-DoF center only")
    ap.add_argument("--no-crocoddyl", action="store_true", help="skip the Crocoddyl peer comparison")
    ap.add_argument("--rounds", type=int, default=None, help="paired interleaved rounds (default 3; 1 with --quick)")
    ap.add_argument("--cases", default=",".join(ALL_CASES), help=f"comma list of {','.join(ALL_CASES)}")
    args = ap.parse_args(argv)
    args.cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in args.cases if c not in ALL_CASES]
    if bad:
        ap.error(f"unknown case(s) {bad}; allowed: {','.join(ALL_CASES)}")
    if args.rounds is None:
        args.rounds = 1 if args.quick else 3
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    return args


def main(argv=None) -> None:
    """Command line entry point (see the module docstring)."""
    args = parse_args(argv)
    warnings.filterwarnings("ignore")
    emit({"case": "machine", "cpus": os.cpu_count(), "python": sys.version.split()[0],
          "load_avg_1min": load_avg(), "versions": versions()})
    dofs = [4] if args.quick else [4, 7]
    if "peer" in args.cases:
        if args.no_crocoddyl:
            emit({"case": "crocoddyl_peer", "skipped": "--no-crocoddyl"})
        else:
            for dof in dofs:
                crocoddyl_peer(dof, args.rounds)
    if "optimality" in args.cases:
        tasks = {"WamReach4-v0": ("center",)} if args.quick else PAPER_TASKS
        for env_id, targets in tasks.items():
            default_optimality(env_id, targets)
    if "speed" in args.cases:
        real_speed(dofs, args.rounds)
    if "phases" in args.cases:
        phases(4 if args.quick else 7, args.rounds)


if __name__ == "__main__":
    main()
