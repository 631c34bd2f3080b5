"""The two speed-ups of the paper's section IV-C on a :class:`~wam_ofc_gym.problem.ReachProblem`.

* :func:`solve_multires`: solve on a coarse grid (Delta t = 0.01 s, 160 steps for the 1.6 s reach), resample
  the plan to the fine grid (Delta t = 0.002 s, 800 steps) and refine there.
* :class:`InitLibrary`: remember solved problems (target, controls) and warm-start a new target from its
  nearest neighbour.

Both are re-exported by :mod:`wam_ofc_gym.problem`; :func:`~wam_ofc_gym.problem.plan_reach` chooses between
them and a direct solve.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .ilqg import ILQGConfig, Solution, solve
from .problem import ReachProblem
from .tasks import Target


# ------------------------------------------------------------------ section IV-C: multi-resolution
def resample_controls(us: np.ndarray, n_fine: int, method: str = "zoh") -> np.ndarray:
    """Resample a control sequence (N, nu) on a uniform grid to ``n_fine`` steps of the same duration.

    ``method="zoh"`` (zero-order hold: each coarse control held for ``n_fine / N`` fine steps, exactly what
    the coarse plan applies; needs ``N`` to divide ``n_fine``) or ``"linear"`` (linear interpolation between
    the centres of the coarse intervals, held constant beyond the first/last centre).
    """
    us = np.asarray(us, dtype=float)
    N = len(us)
    if method == "zoh":
        if n_fine % N:
            raise ValueError(f"zoh resampling needs N ({N}) to divide n_fine ({n_fine})")
        return np.repeat(us, n_fine // N, axis=0)
    if method == "linear":
        tc = (np.arange(N) + 0.5) / N
        tf = (np.arange(n_fine) + 0.5) / n_fine
        return np.stack([np.interp(tf, tc, us[:, i]) for i in range(us.shape[1])], axis=1)
    raise ValueError(f"method must be 'zoh' or 'linear', got {method!r}")


@dataclass(frozen=True)
class MultiresResult:
    """Result of :func:`solve_multires`.

    Attributes:
        solution: the refined fine-grid :class:`~wam_ofc_gym.ilqg.Solution`.
        coarse: the coarse-grid solution.
        coarse_iterations, fine_iterations: iteration counts of the two solves.
        coarse_time, fine_time: wall-clock seconds of the two solves (the fine one includes resampling).
        fine_from: the fine solve's initial guess: ``"coarse"`` (the tracked coarse plan) or ``"gravity"``
            (g(q0): the guard rejected the coarse plan, or the plan refined from it left the joint range
            and the solve from g(q0) cost less).
        range_resolved: the guard found the plan refined from the coarse one outside the joint range
            (:data:`JOINT_RANGE_TOL`) and also solved from g(q0), keeping the cheaper.
    """

    solution: Solution
    coarse: Solution
    coarse_iterations: int
    fine_iterations: int
    coarse_time: float
    fine_time: float
    fine_from: str = "coarse"
    range_resolved: bool = False


def solve_multires(
    problem: ReachProblem,
    x0: np.ndarray,
    us_init: np.ndarray | None = None,
    *,
    coarse_dt: float = 0.01,
    coarse_substeps: int = 1,
    method: str = "zoh",
    track: bool = True,
    config: ILQGConfig = ILQGConfig(),
    coarse_config: ILQGConfig | None = None,
    callback=None,
    guard: bool = False,
    verbose: bool = False,
) -> MultiresResult:
    """Multi-resolution solve (section IV-C): coarse solve at ``coarse_dt``, resample, refine on ``problem``.

    The coarse problem has the same model options and task, with the cost resampled by
    :meth:`ReachCost.with_timestep` and the internal model integrated with ``coarse_substeps`` MuJoCo Euler
    steps of ``coarse_dt / coarse_substeps`` per coarse step (control held). One step (default) is the
    paper's coarse model and the cheapest; it is stable for the 4-DoF arm but not for the 7-DoF wrist, whose
    tiny inertias (down to 4e-4 kg m^2) make the explicit arctan friction (slope 2 b_c s / pi) and the
    velocity-product terms diverge at 0.01 s (MuJoCo's "Nan, Inf or huge value in QACC"): the coarse rollouts
    then come back non-finite, the coarse plan is poor and the refinement needs many iterations. Substeps make
    the coarse model stabler at the cost of ``coarse_substeps`` FD linearisations per coarse step, but on
    the 7-DoF reach (center, measured 2026-12-13) neither helped: 2 substeps of 0.005 s still diverge
    (coarse solve REGULARIZATION_FAILED) and 5 substeps of 0.002 s (the fine model with the control held
    10 ms) are stable but the coarse solve stops at a poor plan (cost 2.7e4 vs 189), after which the fine
    solve needs ~220 iterations. Also tried and dropped: friction treated implicitly with its maximum slope
    added to MuJoCo's implicit damping (stable, but it adds dt * slope of apparent inertia to every joint, a
    large model error at 0.01 s). So the default stays the paper's single Euler step; for the 7-DoF arm a
    plain fine solve (or a warm start, :class:`InitLibrary`) is currently faster than this function.
    Its controls are resampled to the fine grid with :func:`resample_controls` (``method``). With
    ``track=True`` (default) the initial fine guess is the control actually applied when the fine model
    tracks the coarse plan with the coarse feedback gains (u = u_bar + L (x - x_bar) with x_bar, L held over
    each coarse interval): the coarse Euler model and the fine one differ slightly, and open-loop resampled
    torques would drift away from the coarse trajectory over 1.6 s, costing refinement iterations.

    Args:
        problem: the fine-grid problem (e.g. Delta t = 0.002 s, N = 800).
        x0: (nx,) start state. us_init: (N_coarse, nu) coarse initial guess (default g(q0) repeated).
        coarse_dt: coarse step, s (must divide the task duration; a multiple of the fine step).
        coarse_substeps: MuJoCo steps per coarse step (integer >= 1), see above.
        config / coarse_config: solver options of the refinement / coarse solve (default: ``config``).
        callback: passed to the refinement's :func:`~wam_ofc_gym.ilqg.solve` (called after every fine
            iteration with its :class:`~wam_ofc_gym.ilqg.IterLog`).
        guard: check the coarse plan before refining it (:data:`COARSE_GUARD_RATIO`): its solve is capped
            at :data:`COARSE_GUARD_MAX_ITER` iterations and a poor coarse plan is replaced by g(q0); and check
            the refined plan after: one that leaves the joint range (:data:`JOINT_RANGE_TOL`) is solved
            again from g(q0) and the cheaper of the two kept.

    Control noise: ``config.control_noise`` (sigma) is the noise per fine step (:mod:`wam_ofc_gym.ilqg.noise`).
    A coarse step of ``r`` fine steps sums ``r`` independent draws, whose covariance ``r (B_c / r)^2 sigma^2
    diag(u^2)`` (``B_c ~ r B_fine``) is that of one draw of ``sigma / sqrt(r)``: the coarse solve derived from
    ``config`` (``coarse_config=None``) plans with :func:`coarse_control_noise`. The guard compares the
    deterministic costs.
    """
    dyn = problem.dynamics
    ratio = coarse_dt / problem.dt
    if not (coarse_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
        raise ValueError(f"coarse_dt ({coarse_dt} s) must be a positive multiple of the problem's dt ({problem.dt} s)")
    ratio = int(round(ratio))
    if not isinstance(coarse_substeps, (int, np.integer)) or isinstance(coarse_substeps, bool) or coarse_substeps < 1:
        raise ValueError(f"coarse_substeps must be an integer >= 1, got {coarse_substeps!r}")
    coarse_cost = problem.cost_fn.with_timestep(coarse_dt)
    coarse = ReachProblem(dyn.with_timestep(coarse_dt / coarse_substeps, int(coarse_substeps)), coarse_cost)
    x0 = np.asarray(x0, dtype=float)
    t0 = time.perf_counter()
    us0 = coarse.gravity_guess(x0) if us_init is None else us_init
    ccfg = coarse_config or config
    if coarse_config is None and config.control_noise > 0:
        ccfg = dataclasses.replace(config, control_noise=coarse_control_noise(config.control_noise, ratio))
    if guard and ccfg.max_iter > COARSE_GUARD_MAX_ITER:
        ccfg = dataclasses.replace(ccfg, max_iter=COARSE_GUARD_MAX_ITER)
    sol_c = solve(coarse, x0, us0, ccfg, verbose=verbose)
    t1 = time.perf_counter()
    if track:
        us_ref = resample_controls(sol_c.us, problem.N, method)
        xs_ref = np.repeat(sol_c.xs[:-1], ratio, axis=0)
        K = np.repeat(sol_c.K, ratio, axis=0)
        xs_fine, us_fine = problem.rollout_closed_loop(x0, xs_ref, us_ref, K, np.zeros_like(us_ref), 0.0)
    else:
        us_fine = np.clip(resample_controls(sol_c.us, problem.N, method), problem.u_min, problem.u_max)
        xs_fine = None
    fine_from = "coarse"
    if guard and not _coarse_plan_usable(problem, x0, sol_c, xs_fine, us_fine):
        us_fine, fine_from = problem.gravity_guess(x0), "gravity"
    sol = solve(problem, x0, us_fine, config, callback=callback, verbose=verbose)
    resolved = guard and fine_from == "coarse" and leaves_joint_range(problem, sol.xs)
    if resolved:
        cold = solve(problem, x0, problem.gravity_guess(x0), config, callback=callback, verbose=verbose)
        if cold.cost < sol.cost:
            sol, fine_from = cold, "gravity"
    t2 = time.perf_counter()
    return MultiresResult(sol, sol_c, sol_c.iterations, sol.iterations, t1 - t0, t2 - t1, fine_from, resolved)


def coarse_control_noise(sigma: float, ratio: int) -> float:
    """The control-noise level (dimensionless) of a coarse step of ``ratio`` fine steps that carries the same
    noise covariance as ``ratio`` independent fine-step draws of level ``sigma`` (:func:`solve_multires`):
    ``sigma / sqrt(ratio)``."""
    return float(sigma) / float(np.sqrt(ratio))


#: :func:`solve_multires` with ``guard=True`` refines from g(q0) instead of the coarse plan when the coarse
#: solve did not converge or when the coarse plan, tracked on the fine model, costs more than this many
#: times its coarse cost: the coarse grid then does not resolve the dynamics. Measured ratios: 4.6-6.7 on
#: the 4-DoF tasks and 5.8 on the 4-DoF Crocoddyl peer problem (good starts); 3.9 / 1422 / 31 on the 7-DoF
#: center / left / pose-down tasks and 14.9 on the frictionless 7-DoF peer problem, whose coarse solve
#: also ran into its iteration limit.
COARSE_GUARD_RATIO = 10.0

#: Iteration limit of the guarded coarse solve (it only provides the initial guess).
COARSE_GUARD_MAX_ITER = 150

#: How far (rad) a plan refined from the coarse one may pass the joint range [q_min, q_max] of eq. 13 before
#: :func:`solve_multires` (``guard=True``) also solves from g(q0). The penalty of eq. 13 is soft and the planner's
#: model has no joint stops, so a coarse plan can lead the refinement to a local optimum through a stop, which
#: the plant cannot follow: at the 4-DoF held-out target (0.487065, -0.010051, 0.255735) m the coarse-to-fine
#: plan folds the elbow to 4.59 rad (stop 3.1 rad) at a planned cost of 150.7, executed 12,430 (486 mm short);
#: the solve from g(q0) stays in the range at 80.1. Reaches to the edge of the box touch the elbow's stop by up
#: to about 0.02 rad in both solves (the soft penalty's balance, which the plant's stop absorbs), hence the margin.
JOINT_RANGE_TOL = 0.1


def leaves_joint_range(problem: ReachProblem, xs: np.ndarray, tol: float = JOINT_RANGE_TOL) -> bool:
    """Whether the states ``xs`` ((N+1, nx): q rad, q̇ rad/s) pass the joint range of ``problem``'s cost
    (eq. 13's [q_min, q_max], the model's joint stops by default) by more than ``tol`` rad anywhere."""
    cost = problem.cost_fn
    q = np.asarray(xs, dtype=float)[:, : len(cost.q_min)]
    return bool(np.any(q > cost.q_max + tol) or np.any(q < cost.q_min - tol))


def _coarse_plan_usable(problem: ReachProblem, x0: np.ndarray, sol_c: Solution, xs_fine: np.ndarray | None,
                        us_fine: np.ndarray) -> bool:
    """Whether the coarse plan is a good start for the fine solve (see :data:`COARSE_GUARD_RATIO`):
    ``us_fine`` (N, nu) N m on the fine grid, ``xs_fine`` (N+1, nx) its fine rollout (the tracking's states;
    ``None``: rolled out here)."""
    if not sol_c.converged:
        return False
    if xs_fine is None:
        xs_fine = problem.rollout(x0, us_fine)
    c_fine = problem.cost(xs_fine, us_fine)
    return bool(np.isfinite(c_fine) and c_fine <= COARSE_GUARD_RATIO * (sol_c.cost - sol_c.noise_cost))


# ------------------------------------------------------------------ section IV-C: initialisation library
@dataclass
class InitLibrary:
    """Solved problems, for warm-starting a new target from its nearest neighbour (section IV-C).

    Entries are (target position (3,) m, target rotation (3, 3) or None, start state x0 (nx,), controls
    us (N, nu) N m, dt s). The distance between tasks is |p - p'| (m) + ``rot_scale`` |R - R'|_F (m per unit
    of Frobenius norm) + ``x0_scale`` |x0 - x0'|; only entries with the same N, dt and nu are candidates.

    Attributes:
        rot_scale: weight of the orientation difference, m.
        x0_scale: weight of the start-state difference, m per (rad, rad/s).
    """

    rot_scale: float = 0.1
    x0_scale: float = 0.1
    entries: list = field(default_factory=list)
    #: each entry's solved cost (NaN when not given), parallel to ``entries``.
    costs: list = field(default_factory=list)
    #: what the library was built for (``env_id``, ``model`` fingerprint, ``N``, ``dt``), set by
    #: :func:`wam_ofc_gym.library.build_library` and by loading; empty for a policy's own library.
    meta: dict = field(default_factory=dict)

    def add(self, target: Target, x0: np.ndarray, us: np.ndarray, dt: float, cost: float = float("nan")) -> None:
        """Store a solved problem (copies the arrays): ``x0`` (nx,), ``us`` (N, nu) N m on steps of ``dt`` s,
        and optionally its cost."""
        us = np.array(us, dtype=float, copy=True)
        if us.ndim != 2:
            raise ValueError(f"us must have shape (N, nu), got {us.shape}")
        rot = None if target.rot is None else np.array(target.rot, dtype=float)
        self.entries.append((np.array(target.pos, dtype=float), rot, np.array(x0, dtype=float), us, float(dt)))
        self.costs.append(float(cost))

    def save(self, path):
        """Write the library file (:func:`wam_ofc_gym.library.save_library`); returns its path."""
        from .library import save_library

        return save_library(self, path)

    @classmethod
    def load(cls, path, env=None) -> "InitLibrary":
        """Read and check a library file (:func:`wam_ofc_gym.library.load_library`), for ``env`` if given."""
        from .library import load_library

        return load_library(path, env)

    def __len__(self) -> int:
        return len(self.entries)

    def distance(self, entry, target: Target, x0: np.ndarray) -> float:
        """Task distance of ``entry`` to (target, x0) (see the class docstring)."""
        pos, rot, ex0, _, _ = entry
        d = float(np.linalg.norm(pos - target.pos)) + self.x0_scale * float(np.linalg.norm(ex0 - x0))
        if (rot is None) != (target.rot is None):
            return np.inf
        if rot is not None:
            d += self.rot_scale * float(np.linalg.norm(rot - target.rot))
        return d

    def nearest(self, target: Target, x0: np.ndarray, N: int, dt: float):
        """``(us (N, nu), distance)`` of the nearest compatible entry, or ``(None, inf)`` if there is none."""
        x0 = np.asarray(x0, dtype=float)
        best, best_d = None, np.inf
        for e in self.entries:
            if e[3].shape[0] != N or abs(e[4] - dt) > 1e-12 or e[2].shape != x0.shape:
                continue
            d = self.distance(e, target, x0)
            if d < best_d:
                best, best_d = e, d
        return (None, np.inf) if best is None else (best[3].copy(), best_d)
