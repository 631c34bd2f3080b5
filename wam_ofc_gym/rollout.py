"""Run controllers on the WAM reaching envs: one episode (:func:`run_episode`) or N seeded trials (:func:`run_trials`).

Every controller with the shared ``reset(obs, info)`` / ``act(obs)`` interface (:class:`~wam_ofc_gym.policies.base.Policy`)
runs the same way; the result is a :class:`Trajectory`, which :func:`wam_ofc_gym.metrics.summarize` turns
into the paper's numbers.

Trial variation (NOTES.md item 10): the paper reports mean +- std over 10 reaches on the real WAM, whose
spread comes from the hardware. The simulation gets its own seeded variation, :func:`trial_perturbations`,
used by :func:`run_trials` unless told otherwise.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np

from .envs.perturbation import TRIAL_QPOS_NOISE_STD, TRIAL_QVEL_NOISE_STD, Perturbations
from .metrics import aggregate, summarize
from .model import FRICTION_COULOMB
from .tasks import Target

#: Fraction of each joint's Coulomb friction b_c (Table I) used as the std of the trial torque noise.
TRIAL_TORQUE_NOISE_FRACTION = 0.1


def trial_perturbations(dof: int) -> Perturbations:
    """The default trial-to-trial variation of the simulated "hardware" for a ``dof``-joint arm (4 or 7).

    Every draw comes from the env's seeded generator:

    * ``qpos_noise_std = 0.005 rad``: the start posture is not repeatable exactly. The arm is brought to q0
      and held there by gravity compensation against stiction (b_c ~ 1-2.6 N m, Table I), so it rests
      anywhere in a band around q0 of a few mrad; 5 mrad on joints 1-2 moves the hand by ~3 mm (lever
      ~0.55 m), small against the 0.73 m reach.
    * ``qvel_noise_std = 0.01 rad/s``: residual motion at the start (the arm is "at rest" only to within
      encoder-differentiation noise at 500 Hz: one encoder count of the WAM's joint 1 (~4e-5 rad) per
      2 ms step is 0.02 rad/s).
    * ``torque_noise_std = 0.1 b_c`` per joint and 2 ms step (0.25, 0.26, 0.20, 0.096 N m on joints 1-4;
      0.032, 0.031, 0.0066 N m on the wrist): unmodelled joint torques (torque ripple, cable drive and
      friction variation) in proportion to each joint's friction. A joint-independent std would swamp
      the wrist, whose rotor inertia is 1/700 of the shoulder's.

    These are deliberately modest: the paper's ILQG spread over 10 trials is small (target error std
    0.15-0.23 mm, energy std ~0.2 %).
    """
    if dof not in (4, 7):
        raise ValueError(f"dof must be 4 or 7, got {dof!r}")
    return Perturbations(
        qpos_noise_std=TRIAL_QPOS_NOISE_STD, qvel_noise_std=TRIAL_QVEL_NOISE_STD,
        torque_noise_std=tuple(float(v) for v in TRIAL_TORQUE_NOISE_FRACTION * FRICTION_COULOMB[:dof]),
    )


#: The 4-DoF :func:`trial_perturbations` (kept for convenience); ``run_trials`` picks the arm's own.
TRIAL_PERTURBATIONS = trial_perturbations(4)


@dataclass(frozen=True)
class Trajectory:
    """One episode's record, sampled at env steps (each ``frame_skip`` plant steps of ``dt``).

    With T env steps (T = K / frame_skip):

    Attributes:
        q: (T+1, nq) joint angles at reset and after every env step, rad.
        qd: (T+1, nv) joint speeds, rad/s.
        u: (T, nu) applied (clipped) torques, held for ``frame_skip`` plant steps each, N m.
        ee_pos: (T+1, 3) end-effector position, m.
        ee_rot: (T+1, 3, 3) end-effector rotation.
        contact_force: (T,) peak arm-obstacle contact force within each env step, N.
        rewards: (T,) rewards.
        info: the ``info`` of the last step (``energy_abs``, ``total_cost``, ...).
        reset_info: the ``info`` of ``reset``.
        target: the episode's :class:`~wam_ofc_gym.tasks.Target`.
        dt: plant step, s (0.002). frame_skip: plant steps per env step.
        q_limits: (nq, 2) joint stops [min, max], rad. qd_limits: (nv,) symmetric speed limits, rad/s.
        terminated, truncated: how the episode ended.
    """

    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    ee_pos: np.ndarray
    ee_rot: np.ndarray
    contact_force: np.ndarray
    rewards: np.ndarray
    info: dict
    reset_info: dict
    target: Target
    dt: float
    frame_skip: int
    q_limits: np.ndarray
    qd_limits: np.ndarray
    terminated: bool
    truncated: bool

    @property
    def t(self) -> np.ndarray:
        """(T+1,) times of the samples of ``q``, s."""
        return np.arange(len(self.q)) * self.dt * self.frame_skip

    @property
    def n_steps(self) -> int:
        """T, the number of env steps."""
        return len(self.u)


def run_episode(env, policy, *, seed: int | None = None, options: dict | None = None) -> Trajectory:
    """Run one episode: ``env.reset(seed, options)``, ``policy.reset(obs, info)``, then act/step to the end.

    Args:
        env: a WAM reaching env, raw or ``gym.make``'d (stepping goes through the wrappers; the model,
            target and cost are read from ``env.unwrapped``).
        policy: any :class:`~wam_ofc_gym.policies.base.Policy`.
        seed: the reset seed (``None``: continue the env's generator).
        options: reset options (``target``, ``q0``, ``perturbations``).

    Returns:
        The :class:`Trajectory` (all arrays are copies).
    """
    u_env = env.unwrapped
    obs, info = env.reset(seed=seed, options=options)
    policy.reset(obs, info)
    cost = u_env.cost
    nq = u_env.model.nq
    layout = u_env.obs_slices
    qs, qds = [obs[layout["qpos"]].copy()], [obs[layout["qvel"]].copy()]
    us, forces, rewards = [], [], []
    terminated = truncated = False
    step_info: dict = {}
    while not (terminated or truncated):
        action = policy.act(obs)
        obs, reward, terminated, truncated, step_info = env.step(action)
        qs.append(obs[layout["qpos"]].copy())
        qds.append(obs[layout["qvel"]].copy())
        us.append(np.array(step_info["torque"], dtype=float))
        forces.append(float(step_info.get("contact_force", 0.0)))
        rewards.append(float(reward))
    q = np.array(qs)
    poses = [cost.ee_pose(qq[:nq]) for qq in q]
    return Trajectory(
        q=q,
        qd=np.array(qds),
        u=np.array(us).reshape(len(us), u_env.model.nu),
        ee_pos=np.array([p for p, _ in poses]),
        ee_rot=np.array([r for _, r in poses]),
        contact_force=np.array(forces),
        rewards=np.array(rewards),
        info=dict(step_info),
        reset_info=dict(info),
        target=u_env.target,
        dt=float(u_env.model.opt.timestep),
        frame_skip=int(u_env.frame_skip),
        q_limits=np.stack([cost.q_min, cost.q_max], axis=1),
        qd_limits=cost.qd_max.copy(),
        terminated=bool(terminated),
        truncated=bool(truncated),
    )


@dataclass(frozen=True)
class TrialResults:
    """The outcome of :func:`run_trials`.

    Attributes:
        trajectories: one :class:`Trajectory` per trial.
        metrics: one :func:`~wam_ofc_gym.metrics.summarize` dict per trial.
        seeds: the reset seed of each trial.
    """

    trajectories: list
    metrics: list
    seeds: list

    def aggregate(self) -> dict:
        """``{metric: {"mean", "std"}}`` over the trials (:func:`~wam_ofc_gym.metrics.aggregate`)."""
        return aggregate(self.metrics)


def trial_seeds(seed: int, n_trials: int) -> list[int]:
    """``n_trials`` independent reset seeds derived from ``seed`` (``numpy.random.SeedSequence``)."""
    if not isinstance(n_trials, (int, np.integer)) or n_trials < 1:
        raise ValueError(f"n_trials must be an integer >= 1, got {n_trials!r}")
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(int(n_trials), dtype=np.uint32)]


def run_trials(
    env,
    policy,
    n_trials: int = 10,
    seed: int = 0,
    perturbations: Perturbations | dict | str | None = "trial",
    *,
    options: dict | None = None,
    env_kwargs: dict | None = None,
    progress: bool | str = False,
) -> TrialResults:
    """Run ``n_trials`` seeded episodes of one controller on one task (the paper's 10 trials).

    Args:
        env: an env id (``"WamReach4-v0"``, made with ``env_kwargs`` and closed afterwards), a callable
            returning an env (closed afterwards), or an env instance (left open).
        policy: a :class:`~wam_ofc_gym.policies.base.Policy`, or a callable ``policy(env) -> Policy`` called
            once (policies are reset at every episode).
        n_trials: number of episodes.
        seed: master seed; trial i resets with ``trial_seeds(seed, n_trials)[i]``.
        perturbations: the trial variation: ``"trial"`` (default, :func:`trial_perturbations` of the env's
            arm), a :class:`Perturbations` (or dict), or ``None`` for none.
            It is passed as the ``perturbations`` reset option, merged over any other perturbation fields
            given in ``options["perturbations"]`` (e.g. an obstacle, or a ``control_noise_std``, which is
            kept unless ``perturbations`` sets one of its own).
        options: further reset options (``target``, ``q0``, ``perturbations``).
        env_kwargs: kwargs for ``gym.make`` when ``env`` is an id.
        progress: a tqdm bar over the trials on stderr (a string: its label); off by default.

    Returns:
        :class:`TrialResults` (trajectories, per-trial metrics, seeds; ``.aggregate()`` for mean +- std).
    """
    own = False
    if isinstance(env, str):
        env = gym.make(env, **(env_kwargs or {}))
        own = True
    elif not hasattr(env, "reset") and callable(env):
        env = env()
        own = True
    try:
        if not hasattr(policy, "act") and callable(policy):
            policy = policy(env)
        opts = dict(options or {})
        base = Perturbations.from_any(opts.get("perturbations"))
        if isinstance(perturbations, str):
            if perturbations != "trial":
                raise ValueError(f"perturbations must be 'trial', a Perturbations, a dict or None, got {perturbations!r}")
            perturbations = trial_perturbations(int(env.unwrapped.model.nv))
        if perturbations is not None:
            p = Perturbations.from_any(perturbations)
            base = replace(
                base, torque_noise_std=p.torque_noise_std, qpos_noise_std=p.qpos_noise_std,
                qvel_noise_std=p.qvel_noise_std,
                force_pulses=p.force_pulses or base.force_pulses,
                obstacle=p.obstacle if p.obstacle is not None else base.obstacle,
                control_noise_std=p.control_noise_std or base.control_noise_std,
            )
        opts["perturbations"] = base
        seeds = trial_seeds(seed, n_trials)
        if progress:
            from tqdm.auto import tqdm

            seeds_iter = tqdm(seeds, desc=progress if isinstance(progress, str) else "trials", unit="trial",
                              file=sys.stderr)
        else:
            seeds_iter = seeds
        trajs = [run_episode(env, policy, seed=s, options=opts) for s in seeds_iter]
        return TrialResults(trajectories=trajs, metrics=[summarize(t) for t in trajs], seeds=seeds)
    finally:
        if own:
            env.close()
