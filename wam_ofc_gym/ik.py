"""Inverse kinematics of the WAM's end-effector site: the end posture of a reach when no ILQG plan is at hand.

Used by the minimum-jerk baselines (:class:`~wam_ofc_gym.policies.min_jerk.MinJerkPolicy`). Units: rad, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .tasks import Target

@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_ik`.

    Attributes:
        q: (nq,) joint angles, rad (inside the joint ranges minus the margin).
        pos_error: |r(q) - r_target|, m.
        rot_error: rotation angle between R(q) and R_target, rad (0 for position-only).
        iterations: iterations used.
        converged: both errors below the tolerances.
    """

    q: np.ndarray
    pos_error: float
    rot_error: float
    iterations: int
    converged: bool


def _rotation_error(rot: np.ndarray, rot_target: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (axis * angle, world frame) taking ``rot`` to ``rot_target``, rad."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (rot_target @ rot.T).ravel())
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def solve_ik(
    model: mujoco.MjModel,
    target: Target,
    q_init,
    *,
    site: str = "ee",
    orientation: bool | None = None,
    damping: float = 0.05,
    max_step: float = 0.2,
    limit_margin: float = 0.05,
    rot_scale: float = 0.2,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-4,
    max_iter: int = 500,
) -> IKResult:
    """End posture for a target: damped least squares (Levenberg-Marquardt) on the MuJoCo site Jacobian.

    Each iteration solves dq = J^T (J J^T + damping^2 I)^-1 e with the task error e (position, plus the
    rotation vector scaled by ``rot_scale`` m/rad for a pose target), limits |dq| to ``max_step`` and clips q
    to the joint ranges shrunk by ``limit_margin``. No randomness: the same inputs give the same posture.
    Uses its own ``MjData`` (the model is only read).

    Args:
        model: a WAM ``MjModel`` (scene or robot-only).
        target: the :class:`~wam_ofc_gym.tasks.Target`.
        q_init: (nq,) initial guess, rad (e.g. the paper's q0); it picks the redundant solution.
        site: end-effector site name.
        orientation: also match ``target.rot`` (default: whenever the target has one).
        damping: lambda of the damped least squares, m.
        max_step: largest joint step norm per iteration, rad.
        limit_margin: distance kept from every joint stop, rad.
        rot_scale: weight of the rotation error against the position error, m/rad.
        tol_pos, tol_rot: convergence tolerances, m and rad.
        max_iter: iteration limit.

    Returns:
        :class:`IKResult` (check ``converged``; the best posture found is returned either way).
    """
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        raise ValueError(f"model has no site named {site!r}")
    q = np.array(q_init, dtype=float)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q_init must be {model.nq} finite joint angles (rad), got {q_init!r}")
    use_rot = target.rot is not None if orientation is None else bool(orientation)
    if use_rot and target.rot is None:
        raise ValueError("orientation=True needs a target with a rotation")
    for name, v in (("damping", damping), ("max_step", max_step), ("rot_scale", rot_scale), ("tol_pos", tol_pos), ("tol_rot", tol_rot)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    lo = model.jnt_range[:, 0] + limit_margin
    hi = model.jnt_range[:, 1] - limit_margin
    if np.any(lo >= hi):
        raise ValueError(f"limit_margin = {limit_margin} rad leaves no room inside the joint ranges")
    q = np.clip(q, lo, hi)
    d = mujoco.MjData(model)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    best = None
    it = 0
    for it in range(max_iter + 1):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        e_pos = target.pos - d.site_xpos[site_id]
        e_rot = _rotation_error(d.site_xmat[site_id].reshape(3, 3), target.rot) if use_rot else np.zeros(3)
        pe, re = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
        score = pe + rot_scale * re
        if best is None or score < best[0]:
            best = (score, q.copy(), pe, re)
        if pe < tol_pos and re < tol_rot:
            break
        if it == max_iter:
            break
        mujoco.mj_jacSite(model, d, jacp, jacr, site_id)
        if use_rot:
            J = np.vstack([jacp, rot_scale * jacr])
            e = np.concatenate([e_pos, rot_scale * e_rot])
        else:
            J, e = jacp, e_pos
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(len(e)), e)
        n = float(np.linalg.norm(dq))
        if n > max_step:
            dq *= max_step / n
        q = np.clip(q + dq, lo, hi)
    _, q_best, pe, re = best
    return IKResult(q=q_best, pos_error=pe, rot_error=re, iterations=it, converged=pe < tol_pos and re < tol_rot)
