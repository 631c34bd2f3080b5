"""The paper's reaching tasks: named targets and their checks.

Positions are in Barrett frame 0 (origin at the shoulder centre, z up), m. Section IV-A gives the 4-DoF
and 7-DoF position targets; section IV-B.2 the two 4x4 pose targets (position (0.45, 0, 0.25), tool z-axis
forward for ``front``, down for ``down``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import check_array, check_float

#: Section IV-A position targets, m.
POSITION_TARGETS = {
    "center": np.array([0.55, 0.0, 0.25]),
    "left": np.array([0.55, 0.3, 0.25]),
    "right": np.array([0.55, -0.3, 0.25]),
}

#: Section IV-B.2 pose targets: the printed 4x4 transformation matrices.
POSE_TARGETS = {
    "front": np.array([[0.0, 0.0, 1.0, 0.45], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.25], [0, 0, 0, 1.0]]),
    "down": np.array([[-1.0, 0.0, 0.0, 0.45], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.25], [0, 0, 0, 1.0]]),
}

#: Box (m) from which ``target="random"`` draws positions: around the paper's targets, for goal-conditioned
#: training. Rows: x, y, z; columns: low, high.
RANDOM_TARGET_BOX = np.array([[0.40, 0.60], [-0.35, 0.35], [0.10, 0.40]])

#: Height of the floor (bottom of the WAM base) below frame 0, m.
FLOOR_Z = -0.346


@dataclass(frozen=True)
class Target:
    """A reaching target.

    Attributes:
        pos: (3,) position in frame 0, m.
        rot: (3, 3) desired end-effector rotation (columns: tool axes in frame 0), or ``None`` when the
            task ignores orientation.
        name: the paper's name ("center", "front", ...) or "custom".
    """

    pos: np.ndarray
    rot: np.ndarray | None = None
    name: str = "custom"


def _check_rotation(rot: np.ndarray) -> np.ndarray:
    rot = check_array(rot, "target rotation", (3, 3))
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise ValueError("target rotation must be orthonormal with determinant +1")
    return rot


def resolve_target(spec, *, with_orientation: bool, reach: float, rng: np.random.Generator | None = None) -> Target:
    """Turn a user's target specification into a checked :class:`Target`.

    Args:
        spec: a name ("center", "left", "right" for position tasks; "front", "down" for pose tasks),
            "random" (a position drawn from :data:`RANDOM_TARGET_BOX` with ``rng``), a (3,) position, a
            4x4 homogeneous matrix, or a mapping ``{"pos": (3,), "rot": (3, 3)}``.
        with_orientation: the task needs an orientation (pose task).
        reach: the arm's maximal reach from the shoulder, m; farther targets are rejected.
        rng: generator for ``"random"``.

    Raises:
        ValueError: unknown name, malformed array, non-finite values, missing/invalid orientation, or a
            target out of reach or below the floor.
    """
    name = "custom"
    rot = None
    if isinstance(spec, Target):
        pos, rot, name = spec.pos, spec.rot, spec.name
    elif isinstance(spec, str):
        name = spec
        if spec == "random":
            if rng is None:
                raise ValueError('target "random" needs a random generator')
            pos = rng.uniform(RANDOM_TARGET_BOX[:, 0], RANDOM_TARGET_BOX[:, 1])
            if with_orientation:
                rot = POSE_TARGETS["down" if rng.random() < 0.5 else "front"][:3, :3]
        elif with_orientation:
            if spec not in POSE_TARGETS:
                raise ValueError(f"unknown pose target {spec!r}; allowed: {sorted(POSE_TARGETS)}, 'random'")
            pos, rot = POSE_TARGETS[spec][:3, 3], POSE_TARGETS[spec][:3, :3]
        else:
            if spec not in POSITION_TARGETS:
                raise ValueError(f"unknown target {spec!r}; allowed: {sorted(POSITION_TARGETS)}, 'random'")
            pos = POSITION_TARGETS[spec]
    elif isinstance(spec, dict):
        unknown = set(spec) - {"pos", "rot"}
        if unknown or "pos" not in spec:
            raise ValueError(f"target mapping needs key 'pos' (and optionally 'rot'), got keys {sorted(spec)}")
        pos, rot = spec["pos"], spec.get("rot")
    else:
        try:
            raw = np.asarray(spec)
        except ValueError:  # ragged
            raw = np.asarray(None)
        if raw.dtype.kind not in "iuf" and raw.dtype != object:
            raise TypeError(f"target must be a name, a (3,) position (m), a 4x4 matrix or {{'pos', 'rot'}}, got "
                            f"{type(spec).__name__} {spec!r}")
        if raw.dtype == object:
            raise TypeError(f"target must be a name, a (3,) position (m), a 4x4 matrix or {{'pos', 'rot'}}, got "
                            f"{type(spec).__name__}")
        arr = raw.astype(float)
        if arr.shape == (4, 4):
            pos, rot = arr[:3, 3], arr[:3, :3]
        elif arr.shape == (3,):
            pos = arr
        else:
            raise ValueError(f"target must be a name, a (3,) position or a 4x4 matrix, got shape {arr.shape}")
    pos = check_array(pos, "target position", (3,), unit="m")
    dist = float(np.linalg.norm(pos))
    if dist > reach:
        raise ValueError(f"target {pos.tolist()} is {dist:.3f} m from the shoulder; the arm reaches {reach:.3f} m")
    if pos[2] <= FLOOR_Z:
        raise ValueError(f"target z = {pos[2]:.3f} m is below the floor (z > {FLOOR_Z} m required)")
    if with_orientation:
        if rot is None:
            raise ValueError("this task needs an orientation: give a pose name, a 4x4 matrix or {'pos', 'rot'}")
        rot = _check_rotation(rot)
    else:
        rot = None
    return Target(pos=pos, rot=rot, name=name)


def random_positions(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) target positions, m, drawn one after another as ``target="random"`` draws them (uniform in
    :data:`RANDOM_TARGET_BOX`), for goal-conditioned training and validation sets.

    Raises:
        ValueError: ``n`` < 1.
    """
    if n < 1:
        raise ValueError(f"n_targets must be >= 1, got {n!r}")
    return np.array([resolve_target("random", with_orientation=False, reach=np.inf, rng=rng).pos for _ in range(n)])


#: Designs of :func:`target_set`.
TARGET_DESIGNS = ("sobol", "uniform")


#: Largest ``margin`` of :func:`target_set`, m (a wider box leaves the arm's comfortable workspace).
MAX_TARGET_MARGIN = 0.1


def target_set(n: int, rng: np.random.Generator, design: str = "sobol", margin: float = 0.0) -> np.ndarray:
    """(n, 3) target positions, m, in :data:`RANDOM_TARGET_BOX` (widened by ``margin``) for a training set.

    ``design="sobol"``: the first ``n`` points of a scrambled Sobol sequence (``scipy.stats.qmc.Sobol``,
    scrambled with a seed drawn from ``rng``), scaled to the box. They fill the box more evenly than independent
    draws: for 64 targets the 95th percentile of the distance from a point of the box to its nearest target is
    about 74 mm against 91 mm, the largest about 113 mm against 152 mm, so fewer points of the box (its corners
    above all) are far from every training target. A power of two keeps the sequence balanced.
    ``design="uniform"``: independent uniform draws, those of :func:`random_positions` (the earlier training set).

    ``margin`` (m, in [0, :data:`MAX_TARGET_MARGIN`]) widens the box by that much on every side, so that
    training targets also lie beyond the faces of the box the held-out targets are drawn from; the same draws
    (``rng`` and the Sobol points in the unit cube) are scaled to the wider box, and ``margin=0`` gives the box
    itself, bit for bit.

    Raises:
        ValueError: ``n`` < 1, ``design`` not one of :data:`TARGET_DESIGNS`, or ``margin`` outside
            [0, :data:`MAX_TARGET_MARGIN`] (``TypeError`` when it is not a number).
    """
    if design not in TARGET_DESIGNS:
        raise ValueError(f"design must be one of {TARGET_DESIGNS}, got {design!r}")
    margin = check_float(margin, "margin", low=0.0, high=MAX_TARGET_MARGIN, unit="m")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n_targets must be an integer >= 1, got {n!r}")
    low, high = RANDOM_TARGET_BOX[:, 0] - margin, RANDOM_TARGET_BOX[:, 1] + margin
    if design == "uniform":  # with margin 0 exactly random_positions' draws (one (3,) draw per target, in order)
        return rng.uniform(low, high, size=(int(n), 3))
    import warnings

    from scipy.stats import qmc

    sobol = qmc.Sobol(d=3, scramble=True, seed=np.random.default_rng(int(rng.integers(2**63))))
    with warnings.catch_warnings():  # scipy warns that a count other than a power of two loses the balance
        warnings.simplefilter("ignore", UserWarning)
        unit = sobol.random(int(n))
    return low + unit * (high - low)


def ypr_error(rot: np.ndarray, rot_target: np.ndarray) -> np.ndarray:
    """Yaw, pitch, roll of the rotation error, as Table IV reports it.

    The error rotation is R_err = R_target^T R (expressed in the target frame); its Z-Y-X Euler angles
    (yaw about z, pitch about y, roll about x) are returned as absolute values. Using the error rotation
    avoids the gimbal lock that the target ``front`` (pitch 90 deg) gives to a difference of Euler angles.

    Args:
        rot: (3, 3) achieved end-effector rotation.
        rot_target: (3, 3) desired rotation.

    Returns:
        (3,) |yaw|, |pitch|, |roll| errors, rad.
    """
    r = np.asarray(rot_target).T @ np.asarray(rot)
    yaw = np.arctan2(r[1, 0], r[0, 0])
    pitch = np.arcsin(np.clip(-r[2, 0], -1.0, 1.0))
    roll = np.arctan2(r[2, 1], r[2, 2])
    return np.abs(np.array([yaw, pitch, roll]))
