"""The ILQG policy: a locally optimal plan (ū_k, x̄_k) with time-indexed feedback gains L_k (eqs. 7-8).

:class:`ILQGPolicy` plans, at :meth:`~ILQGPolicy.reset`, the episode's reach with the env's own
:class:`~wam_ofc_gym.cost.ReachCost` (eqs. 3, 12-15) on the planner's internal model
(:class:`~wam_ofc_gym.dynamics.MujocoDynamics`: smooth friction of eq. 10, no joint stops), solved by
:func:`wam_ofc_gym.ilqg.solve`. At every env step :meth:`~ILQGPolicy.act` applies the feedback law

    u_k = ū_k + L_k (x_k − x̄_k)                                              (eqs. 7-8)

clipped to the actuators' torque bounds, with k read from the observation's phase.

Plans and trials. The paper plans once, offline, and runs that plan (with its gains) ten times on the
robot. By default (``plan_from="nominal"``) the policy plans from the nominal start: the episode's rest
posture ``info["q0"]`` at zero speed, without the trial's initial-state noise; the feedback gains absorb
that noise. Plans are cached by (start state, target), so repeated trials of one task cost one solve.
``plan_from="observed"`` plans from the observed start state of every episode instead (replanning).
When ``reset`` gets no ``info`` (e.g. through :meth:`predict` from SB3's ``evaluate_policy``), the
observed state is used.

Frame skip. With ``frame_skip = s > 1`` the env holds each action for s plant steps; the plan then has
N = K / s steps of s · 2 ms (the internal model takes s MuJoCo steps with the control held and the cost is
resampled with :meth:`ReachCost.with_timestep`).

Files. :meth:`ILQGPolicy.save` writes one ``.npz`` (arrays ``xs``, ``us``, ``K`` plus a JSON metadata
string: env id, arm, task, cost weights, model fingerprint, solver options, package versions, solve
statistics), atomically (a temporary file renamed over the target, so an interrupted save never destroys
an existing file). :meth:`ILQGPolicy.load` checks the file as untrusted input and against the env it is
given (or makes that env from the file), and raises ``ValueError`` on a mismatch or a corrupt file.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import mujoco
import numpy as np

from ..fileio import atomic_open
from ..ilqg import ILQGConfig, Solution, solve
from ..ilqg.noise import check_sigma
from ..problem import (InitLibrary, ReachProblem, check_multires, make_problem, solve_multires, stiction_twin,
                       use_multires)
from ..tasks import Target
from .base import ObsLayout, PolicyBase
from .plan import DYNAMICS_OPTIONS, Plan, _task_key, model_fingerprint, warm_solve  # noqa: F401 (re-exported)
from .plan_cache import PlanCache

#: Version of the ``.npz`` file layout written by :meth:`ILQGPolicy.save`.
FILE_FORMAT = 1

#: The stop tolerance of solves warm-started from a built initialisation library (``ILQGPolicy(init=LIB)``):
#: 30x the solver's default. From the nearest entry the cost is within about 0.3 % of the cold optimum after
#: one or two iterations, and the default's last iterations each gain under 0.1 %; ``bench/library_warm.py``
#: measures the speed-up and the gap to the cold solve against the default tolerance (``tight`` arm).
LIBRARY_TOL = 3e-3


class ILQGPolicy(PolicyBase):
    """ILQG reaching controller: plans at reset, applies u = ū_k + L_k (x − x̄_k) (eqs. 7-8) at each step.

    Args:
        env: a WAM reaching env (``gym.make``'d or raw); its plant model, cost weights, limits, horizon and
            ``frame_skip`` define the planning problem.
        config: an :class:`~wam_ofc_gym.ilqg.ILQGConfig`, or ``None`` (defaults); individual solver options
            may also be given as keyword arguments (``max_iter=200``, ``tol=1e-5``, ...).
        multires: solve coarse-then-fine (section IV-C, :func:`~wam_ofc_gym.problem.solve_multires`);
            ``None`` (default): per task, :func:`~wam_ofc_gym.problem.use_multires`: coarse-to-fine when the
            10 ms grid fits the plan grid and resolves the arm's fastest friction dynamics (the 4-DoF arm),
            else a direct solve from g(q0) (the 7-DoF arm, whose light wrist the 10 ms step does not
            resolve). ``bench/ilqg_speed.py`` (``default_optimality``) checks the result against cold,
            multi-resolution, warm-started and long tight solves on all 8 paper tasks.
        coarse_dt: coarse step of the multi-resolution solve, s (default 0.01: 160 steps for 1.6 s).
        init: initial control sequence: ``"gravity"`` (the paper's g(q0) repeated), ``"library"`` (warm
            start from the nearest task solved so far by this policy, section IV-C; g(q0) for the first), or
            an initialisation library (an :class:`~wam_ofc_gym.multires.InitLibrary` built for this env, or
            the path of a file ``wam-ofc library build`` wrote): every solve then starts, on the plan grid
            and without the coarse solve, from the controls of the library's nearest entry (and adds its
            result to this policy's copy of the library).
        plan_from: ``"nominal"`` (default) or ``"observed"``: the start state to plan from (module note).
        feedback: apply the gains L_k (``False``: open-loop ū_k only, an ablation).
        dynamics: options of the internal model (``mass_scale``, ``friction``, ``coulomb_steepness``,
            ``fd_eps``, ``derivatives``, ``rollout_coulomb``), e.g. ``{"mass_scale": 1.1}`` for a mismatched
            model or ``{"rollout_coulomb": "stiction"}`` to plan on rollouts with the plant's true Coulomb
            friction (derivatives still from eq. 10; :func:`~wam_ofc_gym.problem.make_problem`). The default
            is the paper's model: eq. 10 for both.
        cache_size: number of plans kept (least recently used dropped), >= 1.
        library_tol: with a built library (``init=LIB``), the stop tolerance (:attr:`ILQGConfig.tol`, the
            expected decrease relative to the cost) of the solves warm-started from its nearest entry, when
            looser than the config's (default :data:`LIBRARY_TOL`).
        verbose: print the solver's per-iteration log.
        control_noise: sigma of the signal-dependent motor noise to plan for (dimensionless, >= 0; the
            plant's ``Perturbations.control_noise_std``): the stochastic ILQG of Todorov & Li (2005), which
            minimises the expected cost under that noise (:mod:`wam_ofc_gym.ilqg.noise`); sets
            ``config.control_noise``. ``None`` (default): the config's (0 unless set there: the paper's
            deterministic ILQG). ``plan.cost`` is then the expected cost.
        refine: ``None`` (default: the paper's plan) or ``"stiction"``: after the paper's solve, solve again with
            rollouts on the plant's true Coulomb friction (:func:`~wam_ofc_gym.problem.stiction_twin`; the
            derivatives stay eq. 10's), warm-started from the paper's law u = ū + L (x − x̄) rolled out on that
            model (:func:`warm_solve`, as :class:`~wam_ofc_gym.policies.mpc.MPCPolicy`'s first plan). On a
            coarse decision grid (e.g. 20 ms, ``frame_skip=10``) the paper's plan leaves the arm moving at
            the end (the stiction it does not model); the refined plan executes as planned. ``plan.stats``
            then holds ``paper_plan_cost``, ``refine_iterations`` and ``refine_status``.

    Attributes:
        plan: the current episode's :class:`Plan` (after :meth:`reset`).
        solution: ``plan.solution``, the solver's :class:`~wam_ofc_gym.ilqg.Solution` (``None`` for a
            loaded plan).
        config: the :class:`ILQGConfig` used. frame_skip: the env's frame skip. N: plan steps.
    """

    def __init__(
        self,
        env,
        config: ILQGConfig | None = None,
        *,
        multires: bool | None = None,
        coarse_dt: float = 0.01,
        init: str = "gravity",
        plan_from: str = "nominal",
        feedback: bool = True,
        dynamics: dict | None = None,
        cache_size: int = 16,
        library_tol: float = LIBRARY_TOL,
        verbose: bool = False,
        control_noise: float | None = None,
        refine: str | None = None,
        **config_kwargs,
    ):
        u = env.unwrapped
        if not (hasattr(u, "cost") and hasattr(u, "obs_slices")):
            raise ValueError(f"env must be a WamReach env, got {type(u).__name__}")
        if config is None:
            config = ILQGConfig()
        elif not isinstance(config, ILQGConfig):
            raise ValueError(f"config must be an ILQGConfig or None, got {type(config).__name__}")
        if config_kwargs:
            names = {f.name for f in dataclasses.fields(ILQGConfig)}
            unknown = sorted(set(config_kwargs) - names)
            if unknown:
                raise ValueError(f"unknown ILQGPolicy option(s) {unknown}; solver options are {sorted(names)}")
            config = dataclasses.replace(config, **config_kwargs)
        if control_noise is not None:
            config = dataclasses.replace(config, control_noise=check_sigma(control_noise, "control_noise"))
        library = InitLibrary()
        if isinstance(init, InitLibrary) or (isinstance(init, (str, Path)) and init not in ("gravity", "library")):
            from ..library import check_library, load_library

            if isinstance(init, InitLibrary):
                check_library(init, env)
                library = InitLibrary(init.rot_scale, init.x0_scale, list(init.entries), list(init.costs), dict(init.meta))
            else:
                if not Path(init).is_file():
                    raise ValueError(f"init must be 'gravity', 'library', an InitLibrary or a library file, got {init!r}")
                library = load_library(init, env)
            init = "library"
        elif init not in ("gravity", "library"):
            raise ValueError(f"init must be 'gravity', 'library', an InitLibrary or a library file, got {init!r}")
        if plan_from not in ("nominal", "observed"):
            raise ValueError(f"plan_from must be 'nominal' or 'observed', got {plan_from!r}")
        dynamics = dict(dynamics or {})
        bad = sorted(set(dynamics) - set(DYNAMICS_OPTIONS))
        if bad:
            raise ValueError(f"unknown dynamics option(s) {bad}; allowed: {list(DYNAMICS_OPTIONS)}")
        if isinstance(library_tol, bool) or not isinstance(library_tol, (int, float)) or not 0 < library_tol < 1:
            raise ValueError(f"library_tol must be a number in (0, 1), got {library_tol!r}")
        if not isinstance(cache_size, (int, np.integer)) or cache_size < 1:
            raise ValueError(f"cache_size must be an integer >= 1, got {cache_size!r}")
        self.env = env
        self.layout = ObsLayout.from_env(env)
        self.config = config
        self.coarse_dt = float(coarse_dt)
        self.init = init
        self.plan_from = plan_from
        self.feedback = bool(feedback)
        self.dynamics_options = dynamics
        if refine not in (None, "stiction"):
            raise ValueError(f"refine must be None or 'stiction', got {refine!r}")
        if refine is not None and dynamics.get("rollout_coulomb", "arctan") != "arctan":
            raise ValueError("refine='stiction' refines the paper's plan: dynamics must not set rollout_coulomb")
        self.refine = refine
        self._twin = None
        self.verbose = bool(verbose)
        self.frame_skip = int(u.frame_skip)
        self.horizon = int(u.horizon)
        self.N = self.horizon // self.frame_skip
        self.plan_dt = float(u.model.opt.timestep) * self.frame_skip
        self.multires = check_multires(multires)
        if self.multires:
            ratio = self.coarse_dt / self.plan_dt
            if not (self.coarse_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1
                    and self.N % int(round(ratio)) == 0):
                raise ValueError(
                    f"coarse_dt must be a multiple of the plan step ({self.plan_dt} s) dividing the "
                    f"{self.horizon * float(u.model.opt.timestep)} s task, got {coarse_dt!r}"
                )
        self._low = u.model.actuator_ctrlrange[:, 0].copy()
        self._high = u.model.actuator_ctrlrange[:, 1].copy()
        self.nq, self.nu = int(u.model.nq), int(u.model.nu)
        self._plans = PlanCache(int(cache_size))
        self._library = library
        self.library_tol = float(library_tol)
        self._problem: ReachProblem | None = None
        self.plan: Plan | None = None

    # ------------------------------------------------------------------ planning
    @property
    def solution(self) -> Solution | None:
        """The current plan's solver :class:`~wam_ofc_gym.ilqg.Solution` (``None`` before reset / when loaded)."""
        return None if self.plan is None else self.plan.solution

    def problem_for(self, target: Target) -> ReachProblem:
        """The planning problem for ``target``: the env's cost on the plan grid and the internal model."""
        cost = self.env.unwrapped.cost.with_target(target)
        if self._problem is None:
            self._problem = make_problem(
                self.env, cost, dt=self.plan_dt, substeps=self.frame_skip, **self.dynamics_options
            )
            return self._problem
        if abs(cost.dt - self.plan_dt) > 1e-12:
            cost = cost.with_timestep(self.plan_dt)
        return ReachProblem(self._problem.dynamics, cost, self._problem.rollout_dynamics)

    def solve(self, x0: np.ndarray, target: Target) -> Plan:
        """Solve the reach from ``x0`` (nx,) (rad, rad/s) to ``target`` and return the :class:`Plan`
        (also cached for episodes with the same start and target)."""
        x0 = np.asarray(x0, dtype=float).copy()
        if x0.shape != (2 * self.nq,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be {2 * self.nq} finite numbers (q rad, q_dot rad/s), got {x0!r}")
        key = _task_key(x0, target)
        cached = self._plans.get(key)
        if cached is not None:
            return cached
        problem = self.problem_for(target)
        multires = use_multires(problem, x0, self.coarse_dt) if self.multires is None else self.multires
        us0 = None
        config = self.config
        if self.init == "library" and self._library.meta:  # a built library: warm start on the plan grid
            us0, _ = self._library.nearest(target, x0, self.N, self.plan_dt)
            multires = multires and us0 is None
            if us0 is not None:
                config = dataclasses.replace(config, tol=max(config.tol, self.library_tol))
        if self.init == "library" and us0 is None:
            n = self.N if not multires else int(round(self.N * self.plan_dt / self.coarse_dt))
            dt = self.plan_dt if not multires else self.coarse_dt
            us0, _ = self._library.nearest(target, x0, n, dt)
        t0 = time.perf_counter()
        if multires:
            # the default (multires=None) checks the coarse plan as plan_reach does (problem.COARSE_GUARD_RATIO)
            res = solve_multires(problem, x0, us0, coarse_dt=self.coarse_dt, config=self.config,
                                 guard=self.multires is None, verbose=self.verbose)
            sol = res.solution
            stats = {"coarse_iterations": res.coarse_iterations, "coarse_time": res.coarse_time,
                     "fine_from": res.fine_from, "range_resolved": res.range_resolved}
            if self.init == "library":
                self._library.add(target, x0, res.coarse.us, self.coarse_dt)
        else:
            sol = solve(problem, x0, problem.gravity_guess(x0) if us0 is None else us0, config,
                        verbose=self.verbose)
            stats = {}
            if self.init == "library":
                self._library.add(target, x0, sol.us, self.plan_dt)
        if self.refine == "stiction":
            if self._twin is None:
                self._twin = stiction_twin(problem.dynamics)
            paper = sol
            sol = warm_solve(ReachProblem(problem.dynamics, problem.cost_fn, self._twin), x0, paper.xs, paper.us,
                             paper.K, self.config)
            stats.update(paper_plan_cost=float(paper.cost), paper_iterations=int(paper.iterations),
                         refine_iterations=int(sol.iterations), refine_status=sol.status.name)
        stats.update(
            iterations=int(sol.iterations), status=sol.status.name, converged=bool(sol.converged),
            solve_time=time.perf_counter() - t0, warm_start=us0 is not None, multires=bool(multires),
        )
        plan = Plan(xs=sol.xs, us=sol.us, K=sol.K, x0=x0, target=target, dt=self.plan_dt, cost=float(sol.cost),
                    stats=stats, solution=sol)
        self._store(key, plan)
        return plan

    def _store(self, key, plan: Plan) -> None:
        self._plans.put(key, plan)

    def start_state(self, obs: np.ndarray, info: dict | None) -> np.ndarray:
        """(nx,) the state to plan from (``plan_from``; see the module note), rad and rad/s."""
        if self.plan_from == "nominal" and info and "q0" in info:
            q0 = np.asarray(info["q0"], dtype=float)
            return np.concatenate([q0, np.zeros(self.nq)])
        return self.layout.state(np.asarray(obs, dtype=float))

    # ------------------------------------------------------------------ Policy interface
    def reset(self, obs: np.ndarray, info: dict | None = None) -> None:
        """Plan (or reuse the cached plan of) this episode's reach from its start state to its target."""
        obs = np.asarray(obs, dtype=float)
        target = Target(pos=self.layout.target_pos(obs), rot=self.layout.target_rot(obs))
        self.plan = self.solve(self.start_state(obs, info), target)
        self._mark_reset(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(nu,) torque ū_k + L_k (x − x̄_k) for the observation's step k, clipped to the bounds, N m."""
        if self.plan is None:
            raise RuntimeError("call reset(obs, info) before act(obs)")
        obs = np.asarray(obs, dtype=float)
        j = min(max(self.layout.step_index(obs) // self.frame_skip, 0), self.plan.N - 1)
        u = self.plan.us[j]
        if self.feedback:
            u = u + self.plan.K[j] @ (self.layout.state(obs) - self.plan.xs[j])
        return np.clip(u, self._low, self._high)

    # ------------------------------------------------------------------ files
    def metadata(self) -> dict:
        """The JSON metadata :meth:`save` writes (and :meth:`load` checks) for the current plan."""
        from .. import __version__
        from .policyfile import env_fields

        u = self.env.unwrapped
        plan = self.plan
        return {
            "format": FILE_FORMAT,
            "kind": "wam_ofc_gym.ILQGPolicy",
            "env_id": None if u.spec is None else u.spec.id,
            **env_fields(self.env),
            "orientation": plan.target.rot is not None,
            "plan_dt": self.plan_dt,
            "target_pos": plan.target.pos.tolist(),
            "target_rot": None if plan.target.rot is None else np.asarray(plan.target.rot).tolist(),
            "target_name": getattr(plan.target, "name", None),
            "x0": plan.x0.tolist(),
            "dynamics": self.dynamics_options,
            "feedback": self.feedback,
            "solver": dataclasses.asdict(self.config),
            "multires": self.multires,
            "coarse_dt": self.coarse_dt,
            "refine": self.refine,
            "plan_cost": plan.cost,
            "stats": plan.stats,
            "versions": {"wam_ofc_gym": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__},
        }

    def save(self, path) -> Path:
        """Write the current plan and its metadata to ``path`` (``.npz`` appended if missing), atomically.

        Returns the path written. Raises ``RuntimeError`` before the first :meth:`reset`.
        """
        if self.plan is None:
            raise RuntimeError("nothing to save: call reset(obs, info) (which plans) first")
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps(self.metadata(), sort_keys=True)
        with atomic_open(path, "wb") as f:
            np.savez(f, xs=self.plan.xs, us=self.plan.us, K=self.plan.K, metadata=np.array(meta))
        return path

    @classmethod
    def load(cls, path, env=None, **kwargs) -> "ILQGPolicy":
        """Load a policy saved by :meth:`save`, for ``env`` (default: a new raw env made from the file: its env
        id, frame_skip, horizon, cost weights and speed limits; ``policy.env``).

        The file is checked as untrusted input (:mod:`~wam_ofc_gym.policies.policyfile`): its metadata field by
        field, each array's header before it is decompressed, then the values (finite, bounded gains, torques
        within the bounds, the plan starting at its x0). The file's arm, task type, frame skip, horizon, cost
        weights, limits and model fingerprint must match ``env``. Every problem (a missing, truncated, foreign
        or corrupt file, or a mismatch) is a ``ValueError`` naming the file and the field. The stored plan
        serves episodes with the same start state and target; other episodes are planned afresh with the
        stored solver options (``kwargs`` override them).
        """
        from . import policyfile

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no ILQG policy file at {str(path)!r}")
        meta = policyfile.read_metadata(path)
        if env is None:
            env = policyfile.env_for(meta, path)
        u = env.unwrapped
        N, nx, nu = policyfile.check_env(meta, path, env)
        x0 = np.array(meta["x0"], dtype=float)
        lo, hi = u.model.actuator_ctrlrange[:, 0], u.model.actuator_ctrlrange[:, 1]
        xs, us, K = policyfile.read_plan(path, N, nx, nu, lo, hi, x0, u.model.jnt_range)
        solver = {k: v for k, v in meta.get("solver", {}).items() if k in {f.name for f in dataclasses.fields(ILQGConfig)}}
        opts = dict(config=ILQGConfig(**solver), multires=meta.get("multires", False),
                    coarse_dt=meta.get("coarse_dt", 0.01), dynamics=meta.get("dynamics") or {},
                    feedback=meta.get("feedback", True))
        opts.update(kwargs)
        policy = cls(env, **opts)
        rot = meta.get("target_rot")
        target = Target(pos=np.array(meta["target_pos"], dtype=float), rot=None if rot is None else np.array(rot, dtype=float))
        plan = Plan(xs=xs, us=us, K=K, x0=x0, target=target, dt=policy.plan_dt, cost=float(meta["plan_cost"]),
                    stats=dict(meta.get("stats", {}), loaded_from=str(path)))
        policy._store(_task_key(x0, target), plan)
        policy.plan = plan
        return policy


__all__ = ["ILQGPolicy", "Plan", "model_fingerprint"]
