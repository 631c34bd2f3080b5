"""A solved reach as :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` executes it, and the helpers its plans share
with :class:`~wam_ofc_gym.policies.mpc.ILQGMPCPolicy` and the plan files: the plan-cache key of a task, the
model fingerprint a plan file is checked against, and the warm-started re-solve."""

from __future__ import annotations

import dataclasses
import hashlib

import mujoco
import numpy as np

from ..ilqg import ILQGConfig, Solution, solve
from ..problem import ReachProblem
from ..tasks import Target

#: Options of the internal model that :class:`ILQGPolicy` passes to :class:`~wam_ofc_gym.dynamics.MujocoDynamics`.
DYNAMICS_OPTIONS = ("coulomb_steepness", "mass_scale", "friction", "fd_eps", "derivatives", "rollout_coulomb")


def warm_solve(problem: ReachProblem, x: np.ndarray, xs: np.ndarray, us: np.ndarray, K: np.ndarray,
               cfg: ILQGConfig) -> Solution:
    """Solve ``problem`` from ``x`` (nx,) (rad, rad/s), warm-started from the law u = us + K (x − xs) rolled out
    on the problem's rollout model (xs (N+1, nx), us (N, nu) N m, K (N, nu, nx), the problem's N steps)."""
    _, us0 = problem.rollout_closed_loop(x, xs, us, K, np.zeros_like(us), 0.0)
    return solve(problem, x, us0, cfg)


@dataclasses.dataclass(frozen=True)
class Plan:
    """One solved reach, as executed by :class:`ILQGPolicy`.

    With N plan steps of ``dt`` seconds (N = K / frame_skip):

    Attributes:
        xs: (N+1, nx) nominal states x̄_k = (q rad, q̇ rad/s).
        us: (N, nu) nominal torques ū_k, N m (within the actuator bounds).
        K: (N, nu, nx) feedback gains L_k = [L_P L_D]_k (N m/rad, N m s/rad); rows of controls on a bound
            are zero.
        x0: (nx,) the start state the plan was solved from.
        target: the task's :class:`~wam_ofc_gym.tasks.Target`.
        dt: plan step, s. cost: total cost v* of the plan on the internal model (the expected cost under
            the control noise for a stochastic plan, ``ILQGPolicy(control_noise > 0)``).
        stats: solve statistics (``iterations``, ``status``, ``converged``, ``solve_time`` s, and for a
            multi-resolution solve ``coarse_iterations``, ``coarse_time``).
        solution: the full :class:`~wam_ofc_gym.ilqg.Solution` (``None`` for a loaded plan).
    """

    xs: np.ndarray
    us: np.ndarray
    K: np.ndarray
    x0: np.ndarray
    target: Target
    dt: float
    cost: float
    stats: dict
    solution: Solution | None = None

    @property
    def N(self) -> int:
        """Number of plan steps."""
        return len(self.us)


def _task_key(x0: np.ndarray, target: Target) -> tuple:
    """The plan-cache key of a task: the start state x0 (nx,) and the target's position (3,) m and rotation
    (3, 3) or ``None``, as bytes."""
    rot = None if target.rot is None else np.asarray(target.rot, dtype=float).tobytes()
    return (np.asarray(x0, dtype=float).tobytes(), np.asarray(target.pos, dtype=float).tobytes(), rot)


def model_fingerprint(model: mujoco.MjModel) -> str:
    """A short hash of the model parameters a plan depends on (masses, inertias, frames, armature,
    friction, joint and torque ranges, timestep)."""
    h = hashlib.sha256()
    for name in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "dof_armature",
                 "dof_damping", "dof_frictionloss", "jnt_range", "actuator_ctrlrange"):
        h.update(np.ascontiguousarray(getattr(model, name), dtype=np.float64).round(12).tobytes())
    h.update(np.float64(model.opt.timestep).tobytes())
    return h.hexdigest()[:16]


__all__ = ["DYNAMICS_OPTIONS", "Plan", "model_fingerprint", "warm_solve"]
