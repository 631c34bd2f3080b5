"""Perturbations of the reaching task: force pulses, joint-torque noise, signal-dependent control noise,
initial-state noise, an obstacle.

All are frozen dataclasses grouped in :class:`Perturbations`, which the env takes as a kwarg and as a
per-episode reset option. Every random draw comes from the env's seeded generator (``env.np_random``).
Torque noise, control noise and force pulses are disturbances acting on the plant; they are not part of
the commanded torque u that the cost and the energy metrics count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import check_array, check_float, dataclass_from_any
from ..ilqg.noise import check_sigma

#: The reproduction's trial variation of the start state (:func:`wam_ofc_gym.rollout.trial_perturbations`):
#: std of the initial joint angles, rad, and of the initial joint speeds, rad/s. The env's
#: ``reset_noise_scale`` s gives the default episode s times these.
TRIAL_QPOS_NOISE_STD = 0.005
TRIAL_QVEL_NOISE_STD = 0.01


@dataclass(frozen=True)
class ForcePulse:
    """A Cartesian force applied to one body's centre of mass during a time window.

    Attributes:
        body: MuJoCo body name (e.g. "link4").
        force: (3,) force in the world frame, N.
        start: window start, s after the episode start.
        duration: window length, s.
    """

    body: str = "link4"
    force: tuple[float, float, float] = (0.0, 0.0, -20.0)
    start: float = 0.4
    duration: float = 0.05

    def __post_init__(self):
        if not isinstance(self.body, str):
            raise TypeError(f"ForcePulse.body must be a body name (str), got {type(self.body).__name__} {self.body!r}")
        check_array(self.force, "ForcePulse.force", (3,), unit="N")
        check_float(self.start, "ForcePulse.start", low=0.0, unit="s")
        check_float(self.duration, "ForcePulse.duration", low=0.0, low_open=True, unit="s")

    def active(self, t: float) -> bool:
        """True while ``start <= t < start + duration`` (t in s)."""
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class Obstacle:
    """The soft "balloon" of the compliance study (Fig. 7): a sphere on the reach path.

    Attributes:
        pos: (3,) centre in frame 0, m.
        radius: m.
        stiffness_time: contact softness, the MuJoCo solref time constant, s (larger is softer).
    """

    pos: tuple[float, float, float] = (0.22, 0.0, 0.42)
    radius: float = 0.08
    stiffness_time: float = 0.05

    def __post_init__(self):
        check_array(self.pos, "Obstacle.pos", (3,), unit="m")
        check_float(self.radius, "Obstacle.radius", low=0.0, high=0.5, low_open=True, unit="m")
        check_float(self.stiffness_time, "Obstacle.stiffness_time", low=0.004, high=1.0, unit="s")


def _std(value, n: int, name: str) -> np.ndarray:
    arr = check_array(value, name, low=0.0)
    if arr.ndim == 0:
        return np.broadcast_to(arr, (n,))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a number or ({n},) numbers >= 0 (one per joint), got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class Perturbations:
    """All perturbations of one episode.

    Attributes:
        force_pulses: tuple of :class:`ForcePulse`.
        torque_noise_std: std of zero-mean Gaussian joint-torque noise drawn every 2 ms step, N m
            (scalar or per joint).
        qpos_noise_std: std of Gaussian noise on the initial joint angles, rad (scalar or per joint).
        qvel_noise_std: std of Gaussian noise on the initial joint speeds, rad/s (scalar or per joint).
        obstacle: an :class:`Obstacle`, or ``None`` for none.
        control_noise_std: sigma of the signal-dependent (multiplicative) motor noise, dimensionless, finite
            and >= 0: the torque delivered to the joints is ``u + sigma u * eps`` (elementwise) with
            ``eps ~ N(0, I_nu)`` drawn once per env step (held with the action over its ``frame_skip``
            plant steps) and ``u`` the commanded (clipped) torque; the noise part is not clipped to the
            torque limits. The noise model of :mod:`wam_ofc_gym.ilqg.noise` (Todorov & Li 2005), which
            ``ILQGPolicy(env, control_noise=sigma)`` plans for.
    """

    force_pulses: tuple[ForcePulse, ...] = ()
    torque_noise_std: float | tuple = 0.0
    qpos_noise_std: float | tuple = 0.0
    qvel_noise_std: float | tuple = 0.0
    obstacle: Obstacle | None = None
    control_noise_std: float = 0.0

    def __post_init__(self):
        pulses = self.force_pulses
        if isinstance(pulses, (ForcePulse, dict)):
            pulses = (pulses,)
        if not isinstance(pulses, (tuple, list)):
            raise TypeError(f"force_pulses must be a ForcePulse, a dict or a sequence of them, got {type(pulses).__name__}")
        for p in pulses:
            if not isinstance(p, (ForcePulse, dict)):
                raise TypeError(f"force_pulses entries must be ForcePulse or dict, got {type(p).__name__} {p!r}")
        pulses = tuple(p if isinstance(p, ForcePulse) else ForcePulse(**p) for p in pulses)
        object.__setattr__(self, "force_pulses", pulses)
        if isinstance(self.obstacle, dict):
            object.__setattr__(self, "obstacle", Obstacle(**self.obstacle))
        elif self.obstacle is True:
            object.__setattr__(self, "obstacle", Obstacle())
        elif self.obstacle is False:
            object.__setattr__(self, "obstacle", None)
        elif self.obstacle is not None and not isinstance(self.obstacle, Obstacle):
            raise TypeError(f"obstacle must be an Obstacle, a dict, True/False or None, got {type(self.obstacle).__name__}")
        for name in ("torque_noise_std", "qpos_noise_std", "qvel_noise_std"):
            check_array(getattr(self, name), name, low=0.0)
        object.__setattr__(self, "control_noise_std", check_sigma(self.control_noise_std, "control_noise_std"))

    @classmethod
    def from_any(cls, value) -> "Perturbations":
        """Accept a :class:`Perturbations`, a mapping of its fields, or ``None`` (no perturbation)."""
        return dataclass_from_any(cls, value, arg="perturbations", what="perturbation")

    def stds(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-joint (torque, qpos, qvel) noise stds, each (nv,)."""
        return (
            _std(self.torque_noise_std, nv, "torque_noise_std"),
            _std(self.qpos_noise_std, nv, "qpos_noise_std"),
            _std(self.qvel_noise_std, nv, "qvel_noise_std"),
        )
