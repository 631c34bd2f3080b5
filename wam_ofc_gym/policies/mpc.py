"""Receding-horizon ILQG (model-predictive control): replan the rest of the reach from the measured state.

:class:`MPCPolicy` goes beyond the paper, which plans once and runs the plan's time-indexed gains
(eqs. 7-8) open to everything the plan did not foresee. Every ``replan_every`` plant steps it re-solves the
*remaining* task, shrinking to the episode's fixed end time T = K dt,

    min over u_j .. u_{N-1} of  sum_{k=j}^{N-1} l(k, x_k, u_k) + h(x_N),   x_j = the measured state,

(the cost of eqs. 3, 12-15 from step j on: :meth:`~wam_ofc_gym.problem.ReachProblem.tail`), warm-started
from the previous plan's feedback law rolled out from the measured state, with a small iteration budget;
between replans it applies u = ū_k + L_k (x − x̄_k) of the latest plan.

The internal model. The plant's friction is true Coulomb friction with stiction (MuJoCo ``frictionloss``);
the paper's planning model is eq. 10's smooth arctan. The two agree while the joints move and disagree
where a joint stops: with stiction, friction holds a joint against the braking torque, and through the
inertia coupling that shakes the light wrist in the last milliseconds of the reach, where the terminal
speed cost w_v |q̇_K|² is weighed. With ``rollout_coulomb="stiction"`` (default) every rollout of the
solver (nominal trajectory, line search, the cost it minimises) runs on a twin of the internal model with
the plant's own stiction and joint stops (:func:`~wam_ofc_gym.problem.stiction_twin`), while the
derivatives A_k, B_k still come from the smooth eq. 10 model; a plan is then what the noise-free plant
executes. ``rollout_coulomb="arctan"`` replans on the paper's model alone (the ablation: replanning
without the honest rollouts). ``bench/mpc_study.py`` and the reproduction measure both beside plain ILQG.

Episode flow. :meth:`reset` takes the nominal plan of the task (the default
:class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` plan from the rest posture, refined on the rollout model
with ``first_iterations``; cached per task, so repeated trials cost one solve) and, when the observed start
differs from the nominal one, replans once from the observed state. :meth:`act` replans at the plan steps
j = replan_every/frame_skip, 2 replan_every/frame_skip, ... while at least one step remains. Each replan is
recorded in :attr:`replans` (its step, wall time and result). A replan's work is the solve alone: the
models, the tail costs (cached per step) and the warm start are prepared without any other simulation.

Frame skip. With ``frame_skip = s`` the plan has N = K / s steps of s · 2 ms; ``replan_every`` (plant
steps) must then be a multiple of s.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..ilqg import ILQGConfig
from ..problem import ReachProblem, stiction_twin
from ..tasks import Target
from .base import ObsLayout, PolicyBase
from .ilqg import ILQGPolicy
from .plan import _task_key, warm_solve
from .plan_cache import PlanCache


@dataclasses.dataclass(frozen=True)
class Replan:
    """One re-solve of the remaining task.

    Attributes:
        step: plant step (2 ms steps elapsed) whose measured state the replan started from.
        time: wall time of the solve, s.
        iterations: solver iterations. status: the solver's stop reason (``Status`` name).
        cost: planned cost of the remaining task (steps ``step`` .. K), cost units.
        initial_cost: cost of the warm start (the previous plan's feedback law from the measured state).
    """

    step: int
    time: float
    iterations: int
    status: str
    cost: float
    initial_cost: float


@dataclasses.dataclass(frozen=True)
class _Nominal:
    """A task's first plan: arrays on the plan grid (N+1, nx), (N, nu), (N, nu, nx); its cost and stats."""

    xs: np.ndarray
    us: np.ndarray
    K: np.ndarray
    x0: np.ndarray
    cost: float
    stats: dict


class MPCPolicy(PolicyBase):
    """Receding-horizon ILQG: replans the remaining reach from the measured state every ``replan_every``
    plant steps; u = ū_k + L_k (x − x̄_k) of the latest plan in between (module docstring).

    Args:
        env: a WAM reaching env (its model, cost, limits, horizon and ``frame_skip`` define the problem).
        replan_every: plant steps between replans, >= 1, a multiple of the env's ``frame_skip``.
        iterations: solver iterations per replan (the budget), >= 1.
        first_iterations: iterations refining the paper's plan on the rollout model into the task's first
            plan (``rollout_coulomb="stiction"`` only), >= 1.
        start_iterations: iterations of the replan from the observed start at :meth:`reset`, >= 1. More than
            a replan's: a start a few mrad off the nominal one can leave a shoulder joint held by stiction,
            which the smooth derivatives do not see; 3 iterations then kept that posture and missed the pose
            task's orientation (2 of 10 trials, roll error 0.012-0.017 rad), 15-30 found the wrist's
            compensation (roll < 1e-4 rad).
        rollout_coulomb: ``"stiction"`` (default: rollouts with the plant's true Coulomb friction and joint
            stops, derivatives from eq. 10) or ``"arctan"`` (eq. 10 for both, the paper's model).
        config: solver options (:class:`~wam_ofc_gym.ilqg.ILQGConfig`) of the first plan; the replans use
            them with ``max_iter = iterations``.
        multires, coarse_dt, dynamics, cache_size: as :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` (the
            first plan's solve and the internal model; ``dynamics`` must not hold ``rollout_coulomb``).
        replan_at_reset: replan from the observed start when it differs from the nominal one (default);
            ``False`` with ``replan_every = K`` runs the first plan with its fixed gains (an ablation).
        record_plans: keep every plan of the episode in :attr:`plans` (for figures).
        verbose: print one line per replan.
        init: the first plan's initial controls, as :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`'s ``init``
            (``"gravity"``, ``"library"``, or an initialisation library or its file).

    Attributes:
        replans: the current episode's :class:`Replan` records, in order.
        plans: with ``record_plans``, ``(plan step, xs (N - step + 1, nx))`` of the first plan and of every
            replan of the current episode.
        first_plan_cost: cost of the current task's first plan (the nominal start), cost units.
        planner: the :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` that makes the paper's plan.
        xs, us, K: the plan being executed (from plan step :attr:`plan_start` on).
        N: plan steps; frame_skip: the env's.
    """

    def __init__(
        self,
        env,
        replan_every: int = 10,
        iterations: int = 3,
        *,
        first_iterations: int = 50,
        start_iterations: int = 20,
        rollout_coulomb: str = "stiction",
        config: ILQGConfig | None = None,
        multires: bool | None = None,
        coarse_dt: float = 0.01,
        dynamics: dict | None = None,
        cache_size: int = 16,
        replan_at_reset: bool = True,
        record_plans: bool = False,
        verbose: bool = False,
        init="gravity",
    ):
        u = env.unwrapped
        fs = int(getattr(u, "frame_skip", 1))
        for name, v in (("replan_every", replan_every), ("iterations", iterations), ("first_iterations", first_iterations),
                        ("start_iterations", start_iterations)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if replan_every % fs:
            raise ValueError(f"replan_every must be a multiple of the env's frame_skip ({fs}), got {replan_every!r}")
        if rollout_coulomb not in ("stiction", "arctan"):
            raise ValueError(f"rollout_coulomb must be 'stiction' or 'arctan', got {rollout_coulomb!r}")
        dynamics = dict(dynamics or {})
        if "rollout_coulomb" in dynamics:
            raise ValueError("give rollout_coulomb as MPCPolicy's own argument, not in dynamics")
        self.planner = ILQGPolicy(env, config, multires=multires, coarse_dt=coarse_dt, dynamics=dynamics,
                                  cache_size=cache_size, init=init)
        self.env = env
        self.layout = ObsLayout.from_env(env)
        self.frame_skip = fs
        self.N = self.planner.N
        self.replan_every = int(replan_every)
        self._every = self.replan_every // fs  # plan steps between replans
        self.iterations = int(iterations)
        self.first_iterations = int(first_iterations)
        self.start_iterations = int(start_iterations)
        self.rollout_coulomb = rollout_coulomb
        self.config = self.planner.config
        self._replan_cfg = dataclasses.replace(self.config, max_iter=self.iterations)
        self._first_cfg = dataclasses.replace(self.config, max_iter=self.first_iterations)
        self.verbose = bool(verbose)
        self.replan_at_reset = bool(replan_at_reset)
        self.record_plans = bool(record_plans)
        self.plans: list = []
        self._low, self._high = self.planner._low, self.planner._high
        self._twin = None  # the rollout model (stiction twin), built with the first problem
        self._nominals = PlanCache(int(cache_size))
        self._tails: dict = {}
        self._tails_key = None
        self.replans: list[Replan] = []
        self.first_plan_cost = float("nan")
        self.xs = self.us = self.K = None
        self.plan_start = 0

    # ------------------------------------------------------------------ problems
    def problem_for(self, target: Target) -> ReachProblem:
        """The whole task's planning problem: the planner's internal model for the derivatives, the
        rollout model (:attr:`rollout_coulomb`) for the rollouts."""
        base = self.planner.problem_for(target)
        if self.rollout_coulomb == "arctan":
            return base
        if self._twin is None:
            self._twin = stiction_twin(base.dynamics)
        return ReachProblem(base.dynamics, base.cost_fn, self._twin)

    def _tail(self, j: int) -> ReachProblem:
        """The remaining task from plan step j (cached per task and step)."""
        prob = self._tails.get(j)
        if prob is None:
            prob = self._tails[j] = self._tails[0].tail(j)
        return prob

    def _nominal(self, x0: np.ndarray, target: Target) -> _Nominal:
        """The task's first plan from the nominal start ``x0`` (nx,) (cached per start and target)."""
        key = _task_key(x0, target)
        nom = self._nominals.get(key)
        if nom is not None:
            return nom
        t0 = time.perf_counter()
        plan = self.planner.solve(x0, target)  # the paper's plan (eq. 10), itself cached
        stats = {"paper_plan_cost": plan.cost, "paper_plan_iterations": plan.stats["iterations"],
                 "paper_plan_time": plan.stats["solve_time"]}
        xs, us, K, cost = plan.xs, plan.us, plan.K, plan.cost
        if self.rollout_coulomb == "stiction":
            sol = warm_solve(self._tails[0], x0, xs, us, K, self._first_cfg)
            xs, us, K, cost = sol.xs, sol.us, sol.K, sol.cost
            stats.update(refine_iterations=sol.iterations, refine_status=sol.status.name)
        stats["time"] = time.perf_counter() - t0
        nom = _Nominal(xs=xs, us=us, K=K, x0=np.array(x0, dtype=float), cost=float(cost), stats=stats)
        self._nominals.put(key, nom)
        return nom

    # ------------------------------------------------------------------ replanning
    def replan(self, j: int, x: np.ndarray, max_iter: int | None = None) -> Replan:
        """Re-solve the task from plan step ``j`` (0 <= j < N) and the measured state ``x`` (nx,) (rad,
        rad/s) with ``max_iter`` iterations (default :attr:`iterations`); the new plan replaces the current
        one from step j on. Returns its :class:`Replan` record."""
        i = j - self.plan_start
        t0 = time.perf_counter()
        problem = self._tail(j)
        cfg = self._replan_cfg if max_iter is None else dataclasses.replace(self.config, max_iter=int(max_iter))
        sol = warm_solve(problem, x, self.xs[i:], self.us[i:], self.K[i:], cfg)
        dt = time.perf_counter() - t0
        rec = Replan(step=j * self.frame_skip, time=dt, iterations=int(sol.iterations), status=sol.status.name,
                     cost=float(sol.cost), initial_cost=sol.initial_cost)
        self.xs, self.us, self.K, self.plan_start = sol.xs, sol.us, sol.K, j
        self.replans.append(rec)
        if self.record_plans:
            self.plans.append((j, sol.xs.copy()))
        if self.verbose:
            print(f"MPC replan at step {rec.step}: cost {rec.initial_cost:.4g} -> {rec.cost:.4g} "
                  f"({rec.iterations} it, {rec.status}, {1e3 * rec.time:.1f} ms)")
        return rec

    # ------------------------------------------------------------------ Policy interface
    def reset(self, obs: np.ndarray, info: dict | None = None) -> None:
        """Take the task's first plan (from the nominal start, cached) and replan from the observed start
        when it differs."""
        obs = np.asarray(obs, dtype=float)
        target = Target(pos=self.layout.target_pos(obs), rot=self.layout.target_rot(obs))
        key = _task_key(np.zeros(0), target)
        if self._tails_key != key:
            self._tails = {0: self.problem_for(target)}
            self._tails_key = key
        x_nom = self.planner.start_state(obs, info)
        nom = self._nominal(x_nom, target)
        self.first_plan_cost = nom.cost
        self.first_plan_stats = dict(nom.stats)
        self.xs, self.us, self.K, self.plan_start = nom.xs, nom.us, nom.K, 0
        self.replans = []
        self.plans = [(0, nom.xs.copy())] if self.record_plans else []
        x = self.layout.state(obs)
        if self.replan_at_reset and not np.array_equal(x, nom.x0):
            self.replan(0, x, self.start_iterations)
        self._mark_reset(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(nu,) torque ū_k + L_k (x − x̄_k) of the latest plan for the observation's step, replanning first
        at the replan steps; clipped to the actuator bounds, N m."""
        if self.xs is None:
            raise RuntimeError("call reset(obs, info) before act(obs)")
        obs = np.asarray(obs, dtype=float)
        j = min(max(self.layout.step_index(obs) // self.frame_skip, 0), self.N - 1)
        x = self.layout.state(obs)
        if j > self.plan_start and j % self._every == 0:
            self.replan(j, x)
        i = j - self.plan_start
        u = self.us[i] + self.K[i] @ (x - self.xs[i])
        return np.clip(u, self._low, self._high)

    # ------------------------------------------------------------------ reporting
    def replan_times(self, start: bool = False) -> np.ndarray:
        """(n,) wall time of each periodic replan of the current episode (steps > 0), s; ``start=True``: of
        the replan from the observed start at :meth:`reset` instead (0 or 1 entries)."""
        return np.array([r.time for r in self.replans if (r.step == 0) == start])


__all__ = ["MPCPolicy", "Replan"]
