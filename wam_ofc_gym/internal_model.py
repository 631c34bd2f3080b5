"""The robot-only MuJoCo model the planner's internal model (:class:`~wam_ofc_gym.dynamics.MujocoDynamics`)
steps: the plant's rigid-body and friction parameters copied by name onto a fresh WAM model, with the friction
and constraint settings of eqs. 10-11 or of the plant's own stiction."""

from __future__ import annotations

import mujoco
import numpy as np

from .model import load_model


def internal_model(model: mujoco.MjModel, *, dt: float, mass_scale: float, friction: bool, joint_limits: bool,
                   coulomb_model: str) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """A robot-only copy ``m`` of the WAM ``model`` (4 or 7 DoF, checked by the caller) for the internal model.

    The bodies' masses and inertias (times ``mass_scale``), centres of mass and inertia frames and the joints'
    armature come from ``model``, matched by name; ``dof_damping`` is B (MuJoCo's implicit viscous term); the
    Coulomb friction b_c is MuJoCo's ``frictionloss`` only for ``coulomb_model="stiction"`` (the arctan term of
    eq. 10 is applied by :class:`~wam_ofc_gym.dynamics.MujocoDynamics` itself); ``friction=False`` drops both.
    The timestep is ``dt`` s. For ``"stiction"`` contacts are off, and the joint stops too unless
    ``joint_limits``; for ``"arctan"`` without ``joint_limits`` every constraint is off.

    Returns:
        ``(m, viscous, coulomb)``: the model and the (nv,) B (N m s/rad) and b_c (N m) it uses.

    Raises:
        ValueError: actuators other than unit-gear motors on their own dof, or a body or joint ``model`` lacks.
    """
    dof = model.nv
    gear_ok = np.allclose(model.actuator_gear[:, 0], 1.0) and np.allclose(model.actuator_gear[:, 1:], 0.0)
    if not gear_ok or not np.array_equal(model.jnt_dofadr[model.actuator_trnid[:, 0]], np.arange(dof)):
        raise ValueError("model's actuators must be unit-gear motors, actuator i on dof i (the WAM MJCF)")
    m = load_model(dof, scene=False, armature=True, friction=False)
    # rigid-body parameters of the plant, matched by name
    for b in range(1, m.nbody):
        name = m.body(b).name
        src = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if src < 0:
            raise ValueError(f"model has no body {name!r}: not a WAM model of this package")
        m.body_mass[b] = model.body_mass[src] * mass_scale
        m.body_inertia[b] = model.body_inertia[src] * mass_scale
        m.body_ipos[b] = model.body_ipos[src]
        m.body_iquat[b] = model.body_iquat[src]
    viscous = np.zeros(dof)
    coulomb = np.zeros(dof)
    for j in range(m.njnt):
        src = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, m.joint(j).name)
        if src < 0:
            raise ValueError(f"model has no joint {m.joint(j).name!r}: not a WAM model of this package")
        sd, dd = model.jnt_dofadr[src], m.jnt_dofadr[j]
        m.dof_armature[dd] = model.dof_armature[sd]
        viscous[dd] = model.dof_damping[sd]
        coulomb[dd] = model.dof_frictionloss[sd]
    if not friction:
        viscous[:] = 0.0
        coulomb[:] = 0.0
    m.dof_damping[:] = viscous
    m.dof_frictionloss[:] = coulomb if coulomb_model == "stiction" else 0.0
    m.actuator_ctrlrange[:] = model.actuator_ctrlrange
    m.opt.timestep = dt
    if coulomb_model == "stiction":
        # MuJoCo's constraint solver models the friction; no contacts, and joint stops only on request
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not joint_limits:
            m.jnt_limited[:] = 0
    elif not joint_limits:
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return m, viscous, coulomb
