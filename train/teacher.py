"""The teacher of ``train/guided.py``: ILQG plans for a set of random targets on the agent's decision grid, and
the labels (agent actions) it gives any visited state.

Split from ``train/guided.py``, which re-exports these names.
"""

from __future__ import annotations

import numpy as np

from wam_ofc_gym.config import check_float
from wam_ofc_gym.wrappers import unscale_action


#: With ``refine``, a teacher plan costing more than this times the median plan is solved again (:class:`Teacher`:
#: a coarse-to-fine plan on the plan grid from gravity, then refined; any other directly on the stiction model);
#: the cheaper of the two is kept, and its target is dropped when that one is still over this ratio (both solves
#: found a poor optimum, which would teach a poor reach).
REPLAN_RATIO = 2.0

#: The guard of :class:`Teacher`: every plan is executed at plan time on :data:`GUARD_TRIALS` episodes with the trial
#: perturbations, through the agent's box exactly as its labels are applied; a plan whose mean executed cost is
#: more than :data:`GUARD_RATIO` times its planned cost fails (its feedback the noise drives unstable, or torques
#: the box clips). Its other solve (directly on the stiction model) replaces it if that one passes and costs at most
#: :data:`REPLAN_RATIO` times the batch's median plan (a poorer optimum would teach a poor reach), else the target
#: is dropped from the teacher's set. The trials' seeds come from their own stream per target index
#: (:data:`GUARD_STREAM`), so the guard draws nothing from the run's generator: where no plan fails the teacher
#: (and the run) is the same as without it.
GUARD_TRIALS = 4
GUARD_RATIO = 3.0
GUARD_STREAM = 0x6A7D


def action_label(u: np.ndarray, g: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Invert the training stack's action map ``u = unscale_action(a, low, high) + g(q)``
    (:func:`~wam_ofc_gym.wrappers.unscale_action`): applied torque ``u`` (N m), gravity compensation ``g``
    (N m) and the agent's box ``[low, high]`` about g(q) (N m) -> agent action in [-1, 1]^nu (labels outside
    the box, :class:`~wam_ofc_gym.wrappers.TorqueLimit`, are clipped to it)."""
    a = 2.0 * (np.asarray(u) - np.asarray(g) - low) / (high - low) - 1.0
    return np.clip(a, -1.0, 1.0)


class Teacher:
    """ILQG plans for a fixed set of targets on the agent's decision grid; labels states with its torque.

    Args:
        spec: the run's :class:`~wam_ofc_gym.wrappers.RLEnvSpec` (env id, frame_skip, torque_limit).
        n_targets: number of targets in the training box (:data:`~wam_ofc_gym.tasks.RANDOM_TARGET_BOX`).
        rng: the run's seeded generator.
        workers, scheduler: where the plans are solved (:func:`wam_ofc_gym.cluster.run_jobs`): ``workers=0``
            serially here, ``N`` a Dask LocalCluster of N processes, ``scheduler`` an existing Dask cluster
            (each plan is one :func:`~wam_ofc_gym.library.plan_job`; the plans are the same everywhere).
        design: how the targets fill the box, :func:`~wam_ofc_gym.tasks.target_set`: ``"sobol"`` (default, a
            scrambled Sobol set seeded from ``rng``) or ``"uniform"`` (independent draws from ``rng``).
        margin: the box widened by this on every side, m (:func:`~wam_ofc_gym.tasks.target_set`; default 0).
        refine: refine each plan on rollouts with the plant's true Coulomb friction
            (:class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` ``refine="stiction"``; default). At 20 ms decisions
            the paper's plans leave the arm moving at the end, so they execute at about twice their planned cost;
            the refined plans execute as planned (``tests/test_ilqg_wam.py`` checks both).
        reserve: room for this many more targets, added later with :meth:`add_targets` (>= 0).
        guard: execute every plan at plan time and replace or drop those whose noisy execution fails
            (:data:`GUARD_RATIO`; default). Failures are listed in ``guarded``.

    Attributes:
        targets: (n_targets, 3) target positions, m. plans: their
            :class:`~wam_ofc_gym.policies.ilqg.Plan`. plan_costs: the plans' costs on the internal model.
        replanned, guarded: the re-plans of :data:`REPLAN_RATIO` and the guard's failures (dicts with the
            target's index among those offered to :meth:`add_targets`, its position and the costs).
        low, high: (nu,) the agent's torque box about g(q), N m.
    """

    def __init__(self, spec, n_targets: int, rng: np.random.Generator, *, workers: int | None = 0,
                 scheduler: str | None = None, refine: bool = True, design: str = "sobol", reserve: int = 0,
                 guard: bool = True, margin: float = 0.0):
        from functools import partial

        import gymnasium as gym

        from wam_ofc_gym.library import plan_targets
        from wam_ofc_gym.policies.ilqg import ILQGPolicy
        from wam_ofc_gym.rollout import trial_perturbations
        from wam_ofc_gym.tasks import target_set

        if isinstance(reserve, bool) or not isinstance(reserve, int) or reserve < 0:
            raise ValueError(f"reserve must be an integer >= 0, got {reserve!r}")
        self.env = gym.make(spec.env_id, frame_skip=spec.frame_skip)
        u = self.env.unwrapped
        # every batch of plans: this env on the agent's decision grid, serially or on the same Dask cluster
        self._plan_batch = partial(plan_targets, spec.env_id, make={"frame_skip": spec.frame_skip}, workers=workers,
                                   scheduler=scheduler)
        self.low, self.high = spec.agent_box(u)
        self.perturbations = trial_perturbations(u.model.nu)
        plan_dt = spec.frame_skip * float(u.model.opt.timestep)
        coarse = plan_dt * max(1, int(round(0.04 / plan_dt)))
        # the 4-DoF arm: coarse-to-fine from a 40 ms grid; the 7-DoF arm's light wrist needs the direct solve
        # (ILQGPolicy's automatic choice: a 40 ms coarse plan of it diverges)
        options = {"multires": True, "coarse_dt": coarse} if u.model.nv == 4 else {}
        if refine:
            options["refine"] = "stiction"
        self._options, self._refine, self._guard = options, refine, bool(guard)
        self._capacity = n_targets + reserve
        self.policy = ILQGPolicy(self.env, cache_size=self._capacity + 1, **options)
        self.targets = np.zeros((0, 3))
        self.plans: list = []
        self.plan_costs: list[float] = []
        self.replanned: list[dict] = []
        self.guarded: list[dict] = []
        self._offered = 0
        self.add_targets(target_set(n_targets, rng, design, margin))

    def add_targets(self, targets: np.ndarray) -> None:
        """Plan ``targets`` ((n, 3) positions, m) from the nominal start q0 and add them to the teacher's set.

        Each plan is an independent job (the same plans serially and on any Dask cluster). With ``refine``, a
        plan costing more than :data:`REPLAN_RATIO` times the median of this batch is solved again
        (:data:`REPLAN_RATIO`; ``replanned``'s ``resolve``) and the cheaper kept (a refinement can stall from a
        poor start); when that one still costs more, its target is dropped (``replanned``'s ``dropped``). With
        ``guard``, a plan that fails in noisy execution (:data:`GUARD_RATIO`) is replaced by its other solve or
        its target dropped, so fewer than ``n`` targets may join.
        """
        from wam_ofc_gym.library import install_plan

        targets = np.asarray(targets, dtype=float).reshape(-1, 3)
        if len(self.targets) + len(targets) > self._capacity:
            raise ValueError(f"targets: the teacher has room for {self._capacity - len(self.targets)} more "
                             f"(its reserve), got {len(targets)}")
        first = self._offered  # targets offered so far: distinct Dask keys and guard seeds for every batch
        self._offered += len(targets)
        plans = self._plan_batch(targets.tolist(), policy=self._options, tag=f"{first}+")
        direct = {k: v for k, v in self._options.items() if k != "refine"} | {"dynamics": {"rollout_coulomb": "stiction"}}
        others: dict = {}  # i -> the other solve of target first + i, where there is one
        n_replanned = len(self.replanned)
        if self._refine and plans:
            median = float(np.median([p.cost for p in plans]))
            redo = [i for i, p in enumerate(plans) if p.cost > REPLAN_RATIO * median]
            # coarse-to-fine plans: again on the plan grid from gravity, then refined (a 40 ms start can lead the
            # fine solve and its refinement to a poor optimum; the direct solve on the stiction model can stall
            # there too); else directly on the stiction model
            fine = {k: v for k, v in self._options.items() if k not in ("multires", "coarse_dt")}
            again, how = (fine, "fine") if self._options.get("multires") else (direct, "direct")
            alt = self._plan_batch([targets[i].tolist() for i in redo], policy=again,
                                   tag=f"{how}-{first}+") if redo else []
            for i, p in zip(redo, alt):
                self.replanned.append({"target": first + i, "refined_cost": round(plans[i].cost, 2),
                                       "resolve": how, "resolved_cost": round(p.cost, 2)})
                if p.cost < plans[i].cost:
                    plans[i], p = p, plans[i]
                others[i] = p
        for plan in plans:
            install_plan(self.policy, plan)
        keep = np.ones(len(plans), dtype=bool)
        if self._guard and plans:
            keep = self._guard_batch(targets, plans, first, others, direct)
        for rec in self.replanned[n_replanned:]:
            i = rec["target"] - first  # this batch's re-plans: dropped when the cheaper solve is still poor
            rec["dropped"] = bool(keep[i] and plans[i].cost > REPLAN_RATIO * median)
            keep[i] = keep[i] and not rec["dropped"]
        targets, plans = targets[keep], [p for p, k in zip(plans, keep) if k]
        self.targets = np.concatenate([self.targets, targets])
        self.plans += plans
        self.plan_costs += [p.cost for p in plans]

    def _guard_seeds(self, index: int) -> list[int]:
        return [int(s) for s in np.random.default_rng([GUARD_STREAM, index]).integers(2**31, size=GUARD_TRIALS)]

    def _guard_batch(self, targets: np.ndarray, plans: list, first: int, others: dict, direct: dict) -> np.ndarray:
        """The guard (:data:`GUARD_RATIO`) on a batch of installed ``plans`` of ``targets`` (indices from
        ``first``); ``others``: the other solve of some targets (more are solved here with ``direct`` options).
        A failing plan is replaced by its other solve only if that one passes and is no poor optimum (its cost
        at most :data:`REPLAN_RATIO` times the median cost of ``plans`` as given); else its target is dropped.
        Replaces failing plans in ``plans`` in place, records each failure in ``guarded`` and returns the (n,)
        mask of the targets kept."""
        from wam_ofc_gym.library import install_plan

        def executed(i: int) -> float:
            return float(np.mean(self.teacher_costs(np.repeat(targets[i:i + 1], GUARD_TRIALS, axis=0),
                                                    self._guard_seeds(first + i))))

        median = float(np.median([p.cost for p in plans]))  # before any replacement below
        costs = [executed(i) for i in range(len(plans))]
        bad = [i for i, (p, c) in enumerate(zip(plans, costs)) if not c <= GUARD_RATIO * p.cost]
        need = [i for i in bad if i not in others]
        if need:
            others.update(zip(need, self._plan_batch([targets[i].tolist() for i in need], policy=direct,
                                                     tag=f"guard-{first}+")))
        keep = np.ones(len(plans), dtype=bool)
        for i in bad:
            alt = others[i]
            install_plan(self.policy, alt)
            alt_cost = executed(i)
            passed = alt_cost <= GUARD_RATIO * alt.cost and alt.cost <= REPLAN_RATIO * median
            self.guarded.append({"target": first + i, "pos": targets[i].round(6).tolist(),
                                 "plan_cost": round(plans[i].cost, 2),
                                 "executed": round(costs[i], 1), "other_plan_cost": round(alt.cost, 2),
                                 "other_executed": round(alt_cost, 1), "action": "replaced" if passed else "dropped"})
            if passed:
                plans[i] = alt
            else:
                keep[i] = False
        return keep

    def _g(self, obs: np.ndarray) -> np.ndarray:
        u = self.env.unwrapped
        return u.gravity_compensation(obs[u.obs_slices["qpos"]])

    def label(self, obs: np.ndarray) -> np.ndarray:
        """The teacher's action at ``obs`` in agent units ((nu,) in [-1, 1]): its plan's torque
        ū_k + L_k (x − x̄_k) (N m) mapped by :func:`action_label` (for the episode its policy was last reset on)."""
        return action_label(self.policy.act(obs), self._g(obs), self.low, self.high)

    def rollouts(self, student, n_episodes: int, rng: np.random.Generator, noise: float, beta: float = 0.0,
                 augment: int = 0, augment_std: tuple[float, float] = (0.03, 0.3), first: int = 0):
        """Run ``n_episodes`` perturbed episodes per target; returns (obs (M, n_obs), labels (M, nu) in agent
        units, mean total cost of the episodes).

        ``student`` is ``None`` (the teacher acts) or ``obs -> agent action``; ``noise`` is the std of the
        Gaussian noise added to the student's action; with probability ``beta`` a step applies the teacher's
        action instead (DAgger's mixture policy). ``augment``: labelled copies of every visited state with
        (q, q̇) moved by N(0, (s·σ_q)², (s·σ_q̇)²), s ~ U(0, 1), ``augment_std = (σ_q rad, σ_q̇ rad/s)``: the
        teacher's u = ū_k + L_k (x − x̄_k) there, so the student sees the gains and not only the path.
        ``first``: roll out only the targets from this index on (those added by :meth:`add_targets` since).
        Afterwards ``episode_costs`` lists each episode's (target index, total cost): where the teacher's own
        reach fails (a plan the trial noise drives unstable, or one clipped by the agent's box).
        """
        check_float(beta, "beta", low=0.0, high=1.0)
        if augment < 0 or min(augment_std) < 0:
            raise ValueError(f"augment and augment_std must be >= 0, got {augment!r}, {augment_std!r}")
        obs_list, lab_list, episodes = [], [], []
        env, policy = self.env, self.policy
        sq, sqd = env.unwrapped.obs_slices["qpos"], env.unwrapped.obs_slices["qvel"]
        for i, t in enumerate(self.targets[first:], start=first):
            for _ in range(n_episodes):
                obs, info = env.reset(seed=int(rng.integers(2**31)), options={"target": t, "perturbations": self.perturbations})
                policy.reset(obs, info)
                done = False
                while not done:
                    a_t = self.label(obs)
                    obs_list.append(obs.copy())
                    lab_list.append(a_t)
                    for _ in range(augment):
                        o, scale = obs.copy(), rng.uniform()
                        o[sq] += scale * augment_std[0] * rng.standard_normal(sq.stop - sq.start)
                        o[sqd] += scale * augment_std[1] * rng.standard_normal(sqd.stop - sqd.start)
                        obs_list.append(o)
                        lab_list.append(self.label(o))
                    if student is None or (beta > 0.0 and rng.random() < beta):
                        a = a_t
                    else:
                        a = np.clip(student(obs) + noise * rng.standard_normal(a_t.shape), -1.0, 1.0)
                    obs, _, done, _, info = env.step(self.from_agent(a, obs))
                episodes.append((i, info["total_cost"]))
        self.episode_costs = episodes
        return np.array(obs_list), np.array(lab_list), float(np.mean([c for _, c in episodes]))

    def student_costs(self, student, targets: np.ndarray, seeds: list[int]) -> np.ndarray:
        """Total cost (the paper's, eq. 3) of one episode of ``student`` (``obs -> agent action``, no added
        noise) to each of ``targets`` ((n, 3) positions, m), reset with ``seeds`` ((n,) ints) and the trial
        perturbations: where the student fails, before the teacher has a plan there. Returns (n,)."""
        return self._episode_costs(student, targets, seeds)

    def teacher_costs(self, targets: np.ndarray, seeds: list[int]) -> np.ndarray:
        """Total cost (eq. 3) of one episode of the teacher itself (its installed plans, through the agent's
        box exactly as :meth:`rollouts` applies them) to each of ``targets`` ((n, 3) positions, m, each with a
        plan), reset with ``seeds`` ((n,) ints) and the trial perturbations. Returns (n,)."""
        return self._episode_costs(None, targets, seeds)

    def _episode_costs(self, student, targets: np.ndarray, seeds: list[int]) -> np.ndarray:
        costs = []
        for t, seed in zip(np.asarray(targets, dtype=float).reshape(-1, 3), seeds, strict=True):
            obs, info = self.env.reset(seed=int(seed), options={"target": t, "perturbations": self.perturbations})
            if student is None:
                self.policy.reset(obs, info)
            act = self.label if student is None else (lambda o: np.clip(student(o), -1.0, 1.0))
            done = False
            while not done:
                obs, _, done, _, info = self.env.step(self.from_agent(act(obs), obs))
            costs.append(info["total_cost"])
        return np.array(costs)

    def from_agent(self, a: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Agent action -> applied torque (N m), exactly as the training stack maps it."""
        return unscale_action(a, self.low, self.high) + self._g(obs)


def teacher_where(workers: int | None, scheduler: str | None) -> dict:
    """The teacher's ``workers`` / ``scheduler`` (:class:`Teacher`) from ``--workers`` / ``--scheduler``:
    ``workers=None`` is the core count when Dask is installed, else 0 (serial)."""
    import importlib.util

    from wam_ofc_gym.cluster import check_where

    if scheduler is not None:
        return dict(zip(("workers", "scheduler"), check_where(workers, scheduler)))
    if workers is None and importlib.util.find_spec("distributed") is None:
        print("Dask is not installed: planning the teacher's targets serially", flush=True)
        workers = 0
    workers, _ = check_where(workers, None)
    return {"workers": workers, "scheduler": None}
