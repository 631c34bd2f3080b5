"""The Barrett WAM models: loading, published parameters and small MuJoCo helpers.

The MJCF files live in ``wam_ofc_gym/envs/assets/`` (derivation in the README there). This module is the
one place that turns them into ``mujoco.MjModel`` objects with the options the project uses:
armature (rotor inertia) on or off, plant friction (Table I of the paper) on or off, with or without the
scene (floor, target marker, obstacle).

Units: m, rad, kg, kg m^2, N m, rad/s, s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ASSETS = Path(__file__).resolve().parent / "envs" / "assets"

#: Paper start posture q0 (section IV-A), rad. The 7-DoF arm adds a zero wrist.
Q0_4DOF = np.array([0.0, -0.89, 0.0, 2.0])
Q0_7DOF = np.array([0.0, -0.89, 0.0, 2.0, 0.0, 0.0, 0.0])

#: Paper Table I: viscous friction B (N m s/rad) and kinetic Coulomb friction b_c (N m), joints 1..7.
FRICTION_VISCOUS = np.array([1.142, 0.946, 0.309, 0.255, 0.025, 0.039, 0.004])
FRICTION_COULOMB = np.array([2.516, 2.581, 2.038, 0.956, 0.323, 0.315, 0.066])

#: Joint velocity limits used by the cost's V(q_dot) term (eq. 14), rad/s. Barrett publishes none; these
#: are the theoretical no-load joint speeds derived from the motor data and transmission ratios (digest 4.2).
VELOCITY_LIMITS = np.array([2.386, 3.548, 5.96, 5.568, 20.286, 20.286, 38.113])

#: Rotor inertia reflected to the joints (diagonal), kg m^2 (digest section 5): the MJCF ``armature``.
ARMATURE = np.array([0.2052, 0.1888, 0.0669, 0.0346, 0.0032, 0.0032, 0.0003])


@dataclass(frozen=True)
class ArmSpec:
    """Static description of one WAM variant.

    Attributes:
        dof: number of joints (4 or 7).
        robot_xml: file name of the robot-only MJCF in ``envs/assets``.
        scene_xml: file name of the scene MJCF (robot + floor, light, target marker, obstacle).
        q0: (dof,) the paper's start posture, rad.
    """

    dof: int
    robot_xml: str
    scene_xml: str
    q0: np.ndarray

    @property
    def velocity_limits(self) -> np.ndarray:
        """(dof,) symmetric joint velocity limits of eq. 14, rad/s."""
        return VELOCITY_LIMITS[: self.dof].copy()


ARMS = {
    4: ArmSpec(4, "wam4.xml", "scene4.xml", Q0_4DOF),
    7: ArmSpec(7, "wam7.xml", "scene7.xml", Q0_7DOF),
}


def arm_spec(dof: int) -> ArmSpec:
    """Return the :class:`ArmSpec` for ``dof`` (4 or 7); other values raise ``ValueError``."""
    if dof not in ARMS:
        raise ValueError(f"dof must be 4 or 7, got {dof!r}")
    return ARMS[dof]


def load_model(
    dof: int,
    *,
    scene: bool = True,
    armature: bool = True,
    friction: bool = True,
    offscreen_size: tuple[int, int] | None = None,
) -> mujoco.MjModel:
    """Load a WAM model.

    Args:
        dof: 4 or 7.
        scene: include floor, light, target marker and obstacle (``scene*.xml``); else the robot alone.
        armature: keep the reflected rotor inertia (``dof_armature``); ``False`` zeroes it.
        friction: keep the plant's joint friction of Table I (viscous ``dof_damping`` = B and Coulomb
            ``dof_frictionloss`` = b_c); ``False`` zeroes both.
        offscreen_size: (width, height) in pixels to grow the offscreen framebuffer to, for rendering.

    Returns:
        A new ``mujoco.MjModel`` (timestep 0.002 s, Euler integrator, gravity 9.81 m/s^2 along -z).
    """
    spec = arm_spec(dof)
    model = mujoco.MjModel.from_xml_path(str(ASSETS / (spec.scene_xml if scene else spec.robot_xml)))
    return configure_model(model, armature=armature, friction=friction, offscreen_size=offscreen_size)


def configure_model(model: mujoco.MjModel, *, armature: bool = True, friction: bool = True,
                    offscreen_size: tuple[int, int] | None = None) -> mujoco.MjModel:
    """Apply :func:`load_model`'s options to ``model`` in place (also to a user's MJCF, the env's ``xml_file``);
    returns it."""
    if not armature:
        model.dof_armature[:] = 0.0
    if not friction:
        model.dof_damping[:] = 0.0
        model.dof_frictionloss[:] = 0.0
    if offscreen_size is not None:
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, int(offscreen_size[0]))
        model.vis.global_.offheight = max(model.vis.global_.offheight, int(offscreen_size[1]))
    return model


def gravity_compensation(model: mujoco.MjModel, q: np.ndarray, data: mujoco.MjData | None = None) -> np.ndarray:
    """Joint torques g(q) that hold the arm at rest at posture ``q`` (the paper's u_init, section III-C).

    Computed as MuJoCo's bias force at zero velocity (gravity only; friction and armature do not act at
    rest).

    Args:
        model: a WAM model (its actuators must be unit-gear motors on the joints, as in our MJCF).
        q: (nq,) joint angles, rad.
        data: optional scratch ``MjData`` (overwritten); a new one is made if ``None``.

    Returns:
        (nu,) torques, N m.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (model.nq,):
        raise ValueError(f"q must have shape ({model.nq},), got {q.shape}")
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(model, d)
    return d.qfrc_bias.copy()


def full_mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(nv, nv) joint-space inertia matrix M(q) of eq. 9 at ``data``'s current posture, kg m^2.

    ``mj_forward`` (or at least ``mj_crb``) must have run on ``data``. Works with MuJoCo 3.x and 4.x.
    """
    out = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, out)  # MuJoCo >= 4
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)  # MuJoCo 3.x
    return out
