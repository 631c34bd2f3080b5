"""The paper's reaching task as an optimal control problem for the generic solver (:mod:`wam_ofc_gym.ilqg`).

:class:`ReachProblem` glues the planner's internal model (:class:`~wam_ofc_gym.dynamics.MujocoDynamics`,
eqs. 4, 10, 11) to the reaching cost (:class:`~wam_ofc_gym.cost.ReachCost`, eqs. 3, 12-15) through the
solver's ``Problem`` protocol; :func:`plan_reach` is the default planner on top of it. The two speed-ups
of section IV-C, :func:`solve_multires` and :class:`InitLibrary`, live in :mod:`wam_ofc_gym.multires` and
are re-exported here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from .cost import ReachCost
from .dynamics import MujocoDynamics
from .ilqg import ILQGConfig, Solution, solve
from .model import full_mass_matrix, gravity_compensation
from .tasks import Target


class ReachProblem:
    """The reaching task (eqs. 3, 4, 10-15) in the solver's ``Problem`` protocol.

    Args:
        dynamics: the internal model; its planner step ``dynamics.step_dt`` must equal ``cost.dt``.
        cost: the task's :class:`ReachCost`; the number of controls is ``N = cost.horizon``.
        rollout_dynamics: ``None`` (default: ``dynamics`` does everything) or a second model with the same
            step, arm and bounds that makes the rollouts (nominal trajectories, line search, the cost the
            solver minimises) while ``dynamics`` gives the derivatives A, B: e.g. the plant's true Coulomb
            friction with stiction (``MujocoDynamics(coulomb_model="stiction")``, not smooth) rolled out,
            the smooth eq. 10 linearised. ILQG then descends the rollout model's cost along directions of
            the smooth model (an inexact-derivative iLQR); the line search keeps every accepted step a
            decrease of the rollout model's cost.

    Attributes:
        nx, nu, N: sizes (nx = 2 nv, nu = nv, N controls).
        u_min, u_max: (nu,) torque bounds = the actuators' ``ctrlrange``, N m.
        dt: planner step, s.
    """

    def __init__(self, dynamics: MujocoDynamics, cost: ReachCost, rollout_dynamics: MujocoDynamics | None = None):
        if not isinstance(dynamics, MujocoDynamics):
            raise ValueError(f"dynamics must be a MujocoDynamics, got {type(dynamics).__name__}")
        if rollout_dynamics is not None and (
            not isinstance(rollout_dynamics, MujocoDynamics) or rollout_dynamics.nx != dynamics.nx
            or abs(rollout_dynamics.step_dt - dynamics.step_dt) > 1e-12
            or not np.array_equal(rollout_dynamics.u_min, dynamics.u_min)
            or not np.array_equal(rollout_dynamics.u_max, dynamics.u_max)):
            raise ValueError("rollout_dynamics must be None or a MujocoDynamics of the same arm, step and torque "
                             "bounds as dynamics")
        if not isinstance(cost, ReachCost):
            raise ValueError(f"cost must be a ReachCost, got {type(cost).__name__}")
        if abs(dynamics.step_dt - cost.dt) > 1e-12:
            raise ValueError(
                f"the dynamics' step ({dynamics.step_dt} s = {dynamics.substeps} x {dynamics.dt} s) must equal "
                f"the cost's dt ({cost.dt} s)"
            )
        if cost.nx != dynamics.nx or cost.nu != dynamics.nu:
            raise ValueError(f"cost (nx={cost.nx}, nu={cost.nu}) and dynamics (nx={dynamics.nx}, nu={dynamics.nu}) differ")
        self.dynamics = dynamics
        self.rollout_dynamics = dynamics if rollout_dynamics is None else rollout_dynamics
        self.cost_fn = cost
        self.nx, self.nu, self.N = dynamics.nx, dynamics.nu, cost.horizon
        self.u_min = dynamics.u_min.copy()
        self.u_max = dynamics.u_max.copy()
        self.dt = cost.dt

    @property
    def target(self) -> Target:
        """The cost's target."""
        return self.cost_fn.target

    # -- Problem protocol
    def rollout(self, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Open-loop rollout on the rollout model: x0 (nx,), us (N, nu) N m -> xs (N+1, nx)."""
        return self.rollout_dynamics.rollout(x0, us)

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_{k+1} = f(x_k, u_k) on the rollout model (time-invariant: ``k`` is unused)."""
        return self.rollout_dynamics.step(x, u)

    def linearize(self, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N, nx, nx), B (N, nx, nu) of eq. 4 along (xs, us)."""
        return self.dynamics.linearize(xs, us)

    def cost(self, xs: np.ndarray, us: np.ndarray) -> float:
        """Total cost v* (eq. 15), :meth:`ReachCost.total`."""
        return self.cost_fn.total(xs, us)

    def quadratize(self, xs: np.ndarray, us: np.ndarray):
        """Cost derivatives (eqs. 5-6), :meth:`ReachCost.quadratize`."""
        return self.cost_fn.quadratize(xs, us)

    def rollout_closed_loop(self, x0, xs_ref, us_ref, K, k, alpha):
        """u_t = clip(us_ref[t] + alpha k[t] + K[t] (x_t - xs_ref[t]), u_min, u_max) on the rollout model.

        Returns ``(xs (N+1, nx), us (N, nu))``.
        """
        return self.rollout_dynamics.rollout_closed_loop(x0, xs_ref, us_ref, K, k, alpha, self.u_min, self.u_max)

    # -- helpers
    def tail(self, k0: int) -> "ReachProblem":
        """The rest of the task from its step ``k0`` (receding-horizon replanning): the same models and the
        cost :meth:`ReachCost.tail`, ``N - k0`` steps. ``k0`` in [0, N - 1]."""
        if k0 == 0:
            return self
        return ReachProblem(self.dynamics, self.cost_fn.tail(k0), self.rollout_dynamics)

    def gravity_guess(self, x0: np.ndarray) -> np.ndarray:
        """(N, nu) the paper's initial guess: g(q0) repeated (NOTES.md item 8), clipped to the bounds."""
        g = gravity_compensation(self.dynamics.model, np.asarray(x0, dtype=float)[: self.dynamics.nq])
        return np.tile(np.clip(g, self.u_min, self.u_max), (self.N, 1))


def make_problem(
    env_or_model,
    cost: ReachCost | None = None,
    *,
    dt: float | None = None,
    substeps: int = 1,
    rollout_coulomb: str = "arctan",
    **dynamics_kwargs,
) -> ReachProblem:
    """Build a :class:`ReachProblem` from an env (wrapped or not) or a plant ``MjModel``.

    Args:
        env_or_model: a WamReach env (its plant model and, by default, its episode cost are used) or a
            ``mujoco.MjModel`` (then ``cost`` is required).
        cost: the task cost (default: ``env.unwrapped.cost``). If ``dt`` differs from ``cost.dt`` the cost is
            resampled with :meth:`ReachCost.with_timestep` (same task duration).
        dt: planner step, s (default ``cost.dt``). The coarse solve of section IV-C uses 0.01.
        substeps: MuJoCo steps per planner step (the MuJoCo step is ``dt / substeps``); use the env's
            ``frame_skip`` with ``dt = frame_skip * 0.002`` to plan in env steps.
        rollout_coulomb: the Coulomb friction of the rollouts: ``"arctan"`` (default: one smooth eq. 10 model
            for rollouts and derivatives, the paper's) or ``"stiction"`` (rollouts on a twin with the plant's
            true Coulomb friction, ``MujocoDynamics(coulomb_model="stiction")``, derivatives from the smooth
            model: :class:`ReachProblem`'s ``rollout_dynamics``).
        **dynamics_kwargs: passed to :class:`MujocoDynamics` (``mass_scale``, ``friction``, ...).
    """
    if rollout_coulomb not in ("arctan", "stiction"):
        raise ValueError(f"rollout_coulomb must be 'arctan' or 'stiction', got {rollout_coulomb!r}")
    if isinstance(env_or_model, mujoco.MjModel):
        model = env_or_model
        if cost is None:
            raise ValueError("make_problem(model, cost): a cost is required when given a model")
    elif hasattr(env_or_model, "unwrapped") and hasattr(env_or_model.unwrapped, "model"):
        u = env_or_model.unwrapped
        model = u.model
        cost = u.cost if cost is None else cost
    else:
        raise ValueError(f"env_or_model must be a WamReach env or a mujoco.MjModel, got {type(env_or_model).__name__}")
    if not isinstance(cost, ReachCost):
        raise ValueError(f"cost must be a ReachCost, got {type(cost).__name__}")
    dt = cost.dt if dt is None else float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    if abs(dt - cost.dt) > 1e-12:
        cost = cost.with_timestep(dt)
    dynamics = MujocoDynamics(model, dt=dt / substeps, substeps=substeps, **dynamics_kwargs)
    return ReachProblem(dynamics, cost, stiction_twin(dynamics) if rollout_coulomb == "stiction" else None)


def stiction_twin(dynamics: MujocoDynamics) -> MujocoDynamics:
    """The plant-like twin of an internal model, for rollouts (:class:`ReachProblem`'s ``rollout_dynamics``).

    The same rigid body, step, substeps, viscous friction and bounds as ``dynamics``, with the plant's true
    Coulomb friction with stiction (``coulomb_model="stiction"``: MuJoCo ``frictionloss`` = b_c) and the
    plant's joint stops in place of eq. 10's smooth arctan term: rolled out, it reproduces the noise-free
    plant's trajectory under the same torques (the plant differs only in its contacts with the scene), so
    a plan made on it predicts the stops of the reach that the smooth model does not. Not smooth: its own
    derivatives are finite differences; pair it with ``dynamics`` for those.
    """
    return MujocoDynamics(
        dynamics.source_model, dt=dynamics.dt, substeps=dynamics.substeps, mass_scale=dynamics.mass_scale,
        friction=dynamics.friction, fd_eps=dynamics.fd_eps, threads=dynamics.threads, joint_limits=True,
        coulomb_model="stiction", derivatives="fd",
    )


# ------------------------------------------------------------------ the default planner
#: Largest ``coarse_dt * rate`` for which :func:`use_multires` picks the coarse grid, where ``rate`` (1/s) is
#: the fastest dissipative rate of the internal model at the start posture (:func:`dissipation_rate`).
#: Measured at the paper's start posture: 2.2 for the 4-DoF arm at 10 ms (the coarse plan is a good start:
#: 4-DoF plans in 0.5-0.8 s, within 0.1 % of the best found), 22.6 for the 7-DoF arm, whose wrist
#: (M_77 ~ 4e-4 kg m^2) the 10 ms Euler step does not resolve: tracking its coarse plan on the 2 ms model
#: starts the refinement at costs of 1e5 and the multi-resolution solve took 1.2-7.7 s against 1.2-4.5 s
#: for a direct 2 ms solve from g(q0) (both within 0.3 % of the best found).
COARSE_RATE_LIMIT = 4.0


def coarse_ratio(coarse_dt: float, dt: float, N: int) -> int:
    """Fine steps per coarse step when a coarse grid of ``coarse_dt`` s can serve a multi-resolution solve
    of ``N`` steps of ``dt`` s (a whole multiple > 1 of ``dt`` that divides the task), else 0."""
    ratio = coarse_dt / dt
    r = int(round(ratio))
    return r if (coarse_dt > 0 and abs(ratio - r) < 1e-9 and r > 1 and N % r == 0) else 0


def dissipation_rate(dynamics: MujocoDynamics, q: np.ndarray) -> float:
    """Fastest rate (1/s) of the joints' friction and damping at posture ``q`` (nq,) rad: the largest
    ``|eig(M(q)^-1 diag(B + c_s))|`` with ``c_s = b_c (2/pi) s`` the arctan friction's slope at rest (eq. 10).
    An Euler step of ``dt`` resolves those dynamics only where ``dt * rate`` is small."""
    m = dynamics.model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(q, dtype=float)
    mujoco.mj_forward(m, d)
    M = full_mass_matrix(m, d)
    D = dynamics.viscous - dynamics.coulomb_derivative(np.zeros(dynamics.nv))  # B + c_s at rest
    return float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(M, np.diag(D))))))


def check_multires(multires) -> bool | None:
    """The ``multires`` option of :func:`plan_reach` and :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`:
    ``True``, ``False`` or ``None`` (automatic, :func:`use_multires`); ``ValueError`` otherwise."""
    if multires is not None and not isinstance(multires, (bool, np.bool_)):
        raise ValueError(f"multires must be True, False or None (automatic), got {multires!r}")
    return None if multires is None else bool(multires)


def use_multires(problem: ReachProblem, x0: np.ndarray, coarse_dt: float = 0.01) -> bool:
    """The default choice of :func:`plan_reach` and :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`: plan
    coarse-to-fine (section IV-C) when the coarse grid fits the task (:func:`coarse_ratio`) and resolves the
    arm's fastest friction dynamics (``coarse_dt * dissipation_rate <= COARSE_RATE_LIMIT``); else solve
    directly on the fine grid from g(q0)."""
    if not coarse_ratio(coarse_dt, problem.dt, problem.N):
        return False
    q0 = np.asarray(x0, dtype=float)[: problem.dynamics.nq]
    return coarse_dt * dissipation_rate(problem.dynamics, q0) <= COARSE_RATE_LIMIT


@dataclass(frozen=True)
class ReachPlan:
    """Result of :func:`plan_reach`.

    Attributes:
        solution: the fine-grid :class:`~wam_ofc_gym.ilqg.Solution` (the plan).
        strategy: how it was found (``"multires"``, ``"cold"``, ``"warm"``, ``"cold after a rejected
            coarse plan"`` or ``"cold after a plan outside the joint range"``, :func:`solve_multires`'s guard).
        coarse: the coarse solution of a multi-resolution solve (``None`` otherwise).
        iterations: fine-grid iterations; coarse_iterations: coarse ones (0 if none).
        time_s: wall-clock seconds of the whole solve; coarse_time_s: of its coarse solve (0 if none).
    """

    solution: Solution
    strategy: str
    coarse: Solution | None
    iterations: int
    coarse_iterations: int
    time_s: float
    coarse_time_s: float = 0.0


def plan_reach(
    problem: ReachProblem,
    x0: np.ndarray,
    us_init: np.ndarray | None = None,
    config: ILQGConfig = ILQGConfig(),
    *,
    multires: bool | None = None,
    coarse_dt: float = 0.01,
    callback=None,
    verbose: bool = False,
) -> ReachPlan:
    """The default way to plan a reach: what :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` and
    ``wam-ofc solve`` do without options.

    Args:
        problem: the fine-grid problem. x0: (nx,) start state (rad, rad/s).
        us_init: (N, nu) warm start on the fine grid, N m (``None``: from g(q0), coarse-to-fine or not).
        config: solver options.
        multires: coarse-to-fine (``True``), direct (``False``) or ``None``: :func:`use_multires`, with the
            coarse plan checked before it is refined (``guard`` of :func:`solve_multires`).
        coarse_dt: coarse step of the multi-resolution solve, s.
        callback: called after every fine-grid iteration with its :class:`~wam_ofc_gym.ilqg.IterLog`.
    """
    multires = check_multires(multires)
    t0 = time.perf_counter()
    x0 = np.asarray(x0, dtype=float)
    if us_init is not None:
        sol = solve(problem, x0, us_init, config, callback=callback, verbose=verbose)
        return ReachPlan(sol, "warm", None, sol.iterations, 0, time.perf_counter() - t0, 0.0)
    if use_multires(problem, x0, coarse_dt) if multires is None else multires:
        # the automatic choice checks the coarse plan (COARSE_GUARD_RATIO); multires=True is obeyed as given
        mr = solve_multires(problem, x0, coarse_dt=coarse_dt, config=config, callback=callback,
                            guard=multires is None, verbose=verbose)
        strategy = ("multires" if mr.fine_from == "coarse" else "cold after a plan outside the joint range"
                    if mr.range_resolved else "cold after a rejected coarse plan")
        return ReachPlan(mr.solution, strategy, mr.coarse, mr.fine_iterations, mr.coarse_iterations,
                         time.perf_counter() - t0, mr.coarse_time)
    sol = solve(problem, x0, problem.gravity_guess(x0), config, callback=callback, verbose=verbose)
    return ReachPlan(sol, "cold", None, sol.iterations, 0, time.perf_counter() - t0, 0.0)


# the two speed-ups of section IV-C (their module imports ReachProblem from this one)
from .multires import (  # noqa: E402
    COARSE_GUARD_MAX_ITER,
    COARSE_GUARD_RATIO,
    InitLibrary,
    MultiresResult,
    coarse_control_noise,
    resample_controls,
    solve_multires,
)

__all__ = [
    "COARSE_GUARD_MAX_ITER", "COARSE_GUARD_RATIO", "COARSE_RATE_LIMIT", "InitLibrary", "MultiresResult", "ReachPlan",
    "ReachProblem", "check_multires", "coarse_control_noise", "coarse_ratio", "dissipation_rate", "make_problem", "plan_reach",
    "resample_controls", "solve_multires", "stiction_twin", "use_multires",
]
