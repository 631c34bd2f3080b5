"""Reading an ILQG policy file (``.npz`` written by :meth:`~wam_ofc_gym.policies.ilqg.ILQGPolicy.save`) safely.

The file is untrusted input: :func:`read_metadata` reads the JSON metadata (bounded size, no pickle) and
checks it field by field (:func:`check_metadata`); :func:`env_for` makes the env the file was solved for;
:func:`read_plan` reads ``xs``, ``us``, ``K`` with the shapes the metadata and the env imply, checking each
member's header before it is decompressed (:class:`~wam_ofc_gym.fileio.NpzReader`), then their values.
Every problem is a ``ValueError`` naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from ..config import check_array, check_bool, check_float, check_int
from ..cost import CostWeights
from ..envs.checks import DIVERGED_ANGLE_MARGIN, DIVERGED_SPEED
from ..fileio import NpzReader
from ..ilqg import ILQGConfig
from .plan import DYNAMICS_OPTIONS, model_fingerprint

#: Largest metadata string accepted, bytes.
MAX_METADATA_BYTES = 1 << 20

#: Largest plan (xs + us + K) accepted, bytes (a 7-DoF plan of 800 steps is 0.7 MB).
MAX_PLAN_BYTES = 256 << 20

#: Largest feedback gain accepted, N m/rad or N m s/rad (the paper's plans stay below 3e3; a gain of M/dt^2
#: for the heaviest link is ~1e6, beyond which the 2 ms loop cannot be stable).
GAIN_LIMIT = 1e7

#: Plant step of the WAM models, s.
PLANT_DT = 0.002

#: Keys of the ``dynamics`` metadata and their checks.
_DYNAMICS_CHECKS = {
    "coulomb_steepness": lambda v, n: check_float(v, n, low=0.0, low_open=True, unit="s/rad"),
    "mass_scale": lambda v, n: check_float(v, n, low=0.0, low_open=True),
    "fd_eps": lambda v, n: check_float(v, n, low=0.0, high=1e-2, low_open=True),
    "friction": lambda v, n: check_bool(v, n),
    "derivatives": lambda v, n: v if v is None or isinstance(v, str) else check_bool(v, n),
}


class PolicyFileError(ValueError):
    """A policy file that cannot be used: missing, foreign, corrupt or made for another env."""


def _fail(path, text: str):
    raise PolicyFileError(f"{str(path)!r} {text}")


def read_metadata(path) -> dict:
    """The metadata dict of the policy file at ``path``, checked (:func:`check_metadata`)."""
    with NpzReader(path) as z:
        raw = z.array("metadata", kind="U", shape=(), max_bytes=4 * MAX_METADATA_BYTES)
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as e:
        _fail(path, f"is not an ILQG policy file (metadata is not JSON: {e})")
    if not isinstance(meta, dict) or meta.get("kind") != "wam_ofc_gym.ILQGPolicy":
        kind = meta.get("kind") if isinstance(meta, dict) else type(meta).__name__
        _fail(path, f"is not an ILQG policy file (kind={kind!r}; expected 'wam_ofc_gym.ILQGPolicy')")
    check_metadata(meta, path)
    return meta


def check_metadata(meta: dict, path, file_format: int = 1) -> None:
    """Check every field :meth:`ILQGPolicy.load` uses; ``PolicyFileError`` names the first bad one."""
    from .. import ENV_IDS

    if meta.get("format") != file_format:
        _fail(path, f"has file format {meta.get('format')!r}; this version reads {file_format}")
    required = ("env_id", "dof", "orientation", "frame_skip", "horizon", "plan_dt", "target_pos", "target_rot", "x0",
                "cost_weights", "q_limits", "qd_limits", "model_fingerprint", "plan_cost")
    missing = [k for k in required if k not in meta]
    if missing:
        _fail(path, f"is corrupt: metadata lacks {missing}")

    def field(name, check):
        try:
            return check(meta[name], f"metadata field {name!r}")
        except (TypeError, ValueError) as e:
            _fail(path, f"is corrupt: {e}" if repr(name) in str(e) else f"is corrupt: metadata field {name!r}: {e}")

    env_id = meta["env_id"]
    if env_id is not None and env_id not in ENV_IDS:
        _fail(path, f"is corrupt: metadata field 'env_id' must be one of {sorted(ENV_IDS)} or null, got {env_id!r}")
    dof = field("dof", lambda v, n: check_int(v, n, low=4, high=7))
    if dof not in (4, 7):
        _fail(path, f"is corrupt: metadata field 'dof' must be 4 or 7, got {dof}")
    orientation = field("orientation", check_bool)
    if orientation and dof != 7:
        _fail(path, "is corrupt: metadata says an orientation task on a 4-DoF arm")
    fs = field("frame_skip", lambda v, n: check_int(v, n, low=1))
    horizon = field("horizon", lambda v, n: check_int(v, n, low=1))
    if horizon % fs:
        _fail(path, f"is corrupt: frame_skip {fs} does not divide horizon {horizon}")
    if (horizon // fs) * (2 * dof * dof + 3 * dof) * 8 > MAX_PLAN_BYTES:
        _fail(path, f"is corrupt: a horizon of {horizon} steps would be a plan above {MAX_PLAN_BYTES >> 20} MB")
    plan_dt = field("plan_dt", lambda v, n: check_float(v, n, low=0.0, low_open=True, unit="s"))
    if not math.isclose(plan_dt, PLANT_DT * fs, rel_tol=1e-12):
        _fail(path, f"is corrupt: metadata field 'plan_dt' is {plan_dt} s; with frame_skip {fs} it must be "
                    f"{PLANT_DT * fs:g} s (frame_skip x {PLANT_DT} s)")
    field("target_pos", lambda v, n: check_array(v, n, (3,), unit="m"))
    if (meta["target_rot"] is None) == orientation:
        _fail(path, f"is corrupt: metadata field 'target_rot' must be {'a 3x3 rotation' if orientation else 'null'} "
                    f"for {'an orientation' if orientation else 'a position'} task")
    if orientation:
        rot = field("target_rot", lambda v, n: check_array(v, n, (3, 3)))
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            _fail(path, "is corrupt: metadata field 'target_rot' is not a rotation matrix")
    if meta.get("target_name") is not None and not isinstance(meta["target_name"], str):
        _fail(path, "is corrupt: metadata field 'target_name' must be a string or null")
    field("x0", lambda v, n: check_array(v, n, (2 * dof,), unit="rad, rad/s"))
    if not isinstance(meta["cost_weights"], dict):
        _fail(path, "is corrupt: metadata field 'cost_weights' must be a mapping of cost weights")
    field("cost_weights", lambda v, n: CostWeights.from_any(v))
    field("q_limits", lambda v, n: check_array(v, n, (dof, 2), unit="rad"))
    field("qd_limits", lambda v, n: check_array(v, n, (dof,), low=0.0, low_open=True, unit="rad/s"))
    if not isinstance(meta["model_fingerprint"], str):
        _fail(path, "is corrupt: metadata field 'model_fingerprint' must be a string")
    field("plan_cost", lambda v, n: check_float(v, n))
    dyn = meta.get("dynamics") or {}
    if not isinstance(dyn, dict) or set(dyn) - set(DYNAMICS_OPTIONS):
        _fail(path, f"is corrupt: metadata field 'dynamics' must be a mapping with keys in {list(DYNAMICS_OPTIONS)}")
    for key, value in dyn.items():
        try:
            _DYNAMICS_CHECKS[key](value, f"metadata field 'dynamics.{key}'")
        except (TypeError, ValueError) as e:
            _fail(path, f"is corrupt: {e}")
    for name, check in (("feedback", check_bool), ("coarse_dt", lambda v, n: check_float(v, n, low=0.0, low_open=True))):
        if name in meta:
            field(name, check)
    if meta.get("multires") is not None:
        field("multires", check_bool)
    solver = meta.get("solver", {})
    if not isinstance(solver, dict):
        _fail(path, "is corrupt: metadata field 'solver' must be a mapping of ILQGConfig options")
    names = {f.name for f in dataclasses.fields(ILQGConfig)}
    try:
        ILQGConfig(**{k: v for k, v in solver.items() if k in names})
    except (TypeError, ValueError) as e:
        _fail(path, f"is corrupt: metadata field 'solver': {e}")
    for name in ("stats", "versions"):
        if not isinstance(meta.get(name, {}), dict):
            _fail(path, f"is corrupt: metadata field {name!r} must be a mapping")


def env_id_for(meta: dict) -> str:
    """The registered env id of a checked metadata dict (its ``env_id``, else from its dof and task)."""
    if meta["env_id"] is not None:
        return meta["env_id"]
    return "WamReach7Pose-v0" if meta["orientation"] else f"WamReach{meta['dof']}-v0"


def env_for(meta: dict, path):
    """A raw ``gym.make``'d env matching a checked metadata dict: its id, frame_skip, horizon, and (when not
    the defaults) its cost weights and speed limits."""
    import gymnasium as gym

    import wam_ofc_gym  # noqa: F401  (registers the ids)
    from ..model import arm_spec

    kwargs = {"frame_skip": meta["frame_skip"], "horizon": meta["horizon"]}
    if CostWeights.from_any(meta["cost_weights"]) != CostWeights():
        kwargs["cost_weights"] = meta["cost_weights"]
    if not np.array_equal(np.asarray(meta["qd_limits"], float), arm_spec(meta["dof"]).velocity_limits):
        kwargs["velocity_limits"] = meta["qd_limits"]
    try:
        return gym.make(env_id_for(meta), **kwargs)
    except (TypeError, ValueError) as e:
        _fail(path, f"describes an env that cannot be made ({e})")


def env_fields(env) -> dict:
    """The metadata fields of a plan file that describe the (WamReach) ``env`` it was solved for: its arm
    (``dof``), ``frame_skip``, ``horizon``, cost weights, joint-angle and speed limits and model fingerprint
    (:func:`model_fingerprint`); :meth:`~wam_ofc_gym.policies.ilqg.ILQGPolicy.save` writes them and
    :func:`check_env` compares them."""
    u = env.unwrapped
    cost = u.cost
    return {
        "dof": int(u.model.nv),
        "frame_skip": int(u.frame_skip),
        "horizon": int(u.horizon),
        "cost_weights": dataclasses.asdict(cost.weights),
        "qd_limits": cost.qd_max.tolist(),
        "q_limits": np.stack([cost.q_min, cost.q_max], axis=1).tolist(),
        "model_fingerprint": model_fingerprint(u.model),
    }


def check_env(meta: dict, path, env) -> tuple[int, int, int]:
    """``(N, nx, nu)`` (plan steps, state and control sizes) of a file whose checked ``meta`` was solved for
    ``env`` (:func:`env_fields`, and the task type); ``ValueError`` when ``env`` is no WamReach env,
    ``PolicyFileError`` naming the first field that differs."""
    u = env.unwrapped
    if not (hasattr(u, "cost") and hasattr(u, "obs_slices")):
        raise ValueError(f"env must be a WamReach env, got {type(u).__name__}")
    expect = env_fields(env)
    for name, value in expect.items():
        if meta.get(name) != value:
            _fail(path, f"does not match the env: {name} is {meta.get(name)!r} in the file, {value!r} in the env")
    has_rot = u.cost.target.rot is not None
    if bool(meta["orientation"]) != has_rot:
        _fail(path, f"does not match the env: orientation task {meta['orientation']} in the file, {has_rot} in the env")
    return expect["horizon"] // expect["frame_skip"], 2 * expect["dof"], expect["dof"]


def read_plan(path, N: int, nx: int, nu: int, low: np.ndarray, high: np.ndarray, x0: np.ndarray, jnt_range: np.ndarray):
    """``(xs (N+1, nx), us (N, nu), K (N, nu, nx))`` of the file, checked: shapes before decompression, then
    finite, |K| <= :data:`GAIN_LIMIT`, us within [low, high] N m, xs[0] = x0 and xs within the divergence
    bounds of :mod:`~wam_ofc_gym.envs.checks`."""
    shapes = {"xs": (N + 1, nx), "us": (N, nu), "K": (N, nu, nx)}
    with NpzReader(path) as z:
        xs, us, K = (z.array(n, kind="f", shape=s, max_bytes=8 * int(np.prod(s))) for n, s in shapes.items())
    for name, arr in (("xs", xs), ("us", us), ("K", K)):
        if not np.all(np.isfinite(arr)):
            _fail(path, f"is corrupt: non-finite values in {name}")
    if np.max(np.abs(K), initial=0.0) > GAIN_LIMIT:
        _fail(path, f"is corrupt: feedback gains K up to {np.max(np.abs(K)):.3g}; at most {GAIN_LIMIT:g} N m/rad accepted")
    tol = 1e-9 * np.maximum(1.0, np.abs(high))
    if np.any(us < low - tol) or np.any(us > high + tol):
        _fail(path, "is corrupt: nominal torques us outside the actuator bounds")
    if not np.allclose(xs[0], x0, rtol=0.0, atol=1e-9):
        _fail(path, "is corrupt: the plan's first state xs[0] is not its start state x0")
    nq = nx // 2
    qb = np.max(np.abs(jnt_range), axis=1) + DIVERGED_ANGLE_MARGIN
    if np.any(np.abs(xs[:, :nq]) > qb) or np.any(np.abs(xs[:, nq:]) > DIVERGED_SPEED):
        _fail(path, "is corrupt: the plan's states xs leave the joints' plausible range")
    return xs, us, K
