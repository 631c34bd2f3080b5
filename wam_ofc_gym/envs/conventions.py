"""Gymnasium MuJoCo v5 conventions of :class:`~wam_ofc_gym.envs.reach.WamReachEnv`: the checks of its
``xml_file``, ``reset_noise_scale`` and rendering kwargs, the spec it reports, and rendering with clear errors.

Everything raises before the env changes any state, ``TypeError`` for a value of the wrong type and
``ValueError`` for one out of range, each message naming the argument (the rules of :mod:`wam_ofc_gym.config`).
"""

from __future__ import annotations

import dataclasses
import enum
import os
import sys
from pathlib import Path

import mujoco
import numpy as np

from ..config import check_float, check_int
from .perturbation import TRIAL_QPOS_NOISE_STD, TRIAL_QVEL_NOISE_STD, Perturbations

#: The attributes of ``mujoco.MjvCamera`` a ``default_camera_config`` may set (as ``MujocoRenderer`` does).
CAMERA_KEYS = ("azimuth", "distance", "elevation", "fixedcamid", "lookat", "orthographic", "trackbodyid", "type")

#: Largest ``max_geom`` accepted (MuJoCo allocates the scene's geoms up front: ~1 kB each).
MAX_GEOM = 1_000_000

#: Timestep a user model must have, s: the task's horizon K and its soft start/stop schedule are in 2 ms steps.
TIMESTEP = 0.002


def check_render_kwargs(camera_id, camera_name, default_camera_config, max_geom, visual_options) -> dict:
    """Type and range checks of the rendering kwargs that need no model; returns them normalised.

    ``camera_id`` and ``camera_name`` are mutually exclusive (as ``MujocoRenderer``); the model-dependent
    checks (the camera exists) are :func:`check_camera`.
    """
    if camera_id is not None and camera_name is not None:
        raise ValueError(f"give camera_id or camera_name, not both (got camera_id={camera_id!r}, "
                         f"camera_name={camera_name!r})")
    if camera_id is not None:
        camera_id = check_int(camera_id, "camera_id", low=-1)
    if camera_name is not None and not isinstance(camera_name, str):
        raise TypeError(f"camera_name must be a camera name (str) or None, got {type(camera_name).__name__}")
    if default_camera_config is not None:
        if not isinstance(default_camera_config, dict):
            raise TypeError(f"default_camera_config must be a dict or None, got {type(default_camera_config).__name__}")
        bad = sorted(str(k) for k in default_camera_config if k not in CAMERA_KEYS)
        if bad:
            raise ValueError(f"default_camera_config has unknown key(s) {bad}; allowed (mujoco.MjvCamera): "
                             f"{list(CAMERA_KEYS)}")
        if "lookat" in default_camera_config:
            look = np.asarray(default_camera_config["lookat"], dtype=float)
            if look.shape != (3,) or not np.isfinite(look).all():
                raise ValueError(f"default_camera_config['lookat'] must be 3 finite numbers (m), got "
                                 f"{default_camera_config['lookat']!r}")
            default_camera_config = dict(default_camera_config, lookat=look)
    max_geom = check_int(max_geom, "max_geom", low=1, high=MAX_GEOM, unit="geoms")
    flags = {}
    if visual_options is not None:
        if not isinstance(visual_options, dict):
            raise TypeError(f"visual_options must be a dict {{mjtVisFlag: bool}} or None, got "
                            f"{type(visual_options).__name__}")
        n = int(mujoco.mjtVisFlag.mjNVISFLAG)
        for key, value in visual_options.items():
            flag = (int(key) if isinstance(key, (int, np.integer, mujoco.mjtVisFlag))
                    or (isinstance(key, str) and key.isdigit()) else None)
            if flag is None or isinstance(key, bool) or not 0 <= flag < n:
                raise ValueError(f"visual_options keys must be mujoco.mjtVisFlag values (0..{n - 1}), got {key!r}")
            if not isinstance(value, (bool, np.bool_, int, np.integer)):
                raise TypeError(f"visual_options[{key!r}] must be a bool, got {type(value).__name__}")
            flags[flag] = bool(value)
    return dict(camera_id=camera_id, camera_name=camera_name, default_camera_config=default_camera_config,
                max_geom=max_geom, visual_options=flags)


def check_camera(model: mujoco.MjModel, camera_id, camera_name) -> None:
    """The camera of ``camera_id`` / ``camera_name`` must exist in ``model`` (-1: the free camera)."""
    names = [model.camera(i).name for i in range(model.ncam)]
    if camera_id is not None and camera_id >= model.ncam:
        raise ValueError(f"camera_id must be -1 (free camera) or a camera of the model, 0..{model.ncam - 1} "
                         f"({names}), got {camera_id}")
    if camera_name is not None and camera_name not in names:
        raise ValueError(f"camera_name {camera_name!r} is not a camera of the model; allowed: {names}")


def check_reset_noise_scale(value, perturbations: Perturbations) -> Perturbations:
    """The default perturbations with the initial-state noise of ``reset_noise_scale`` s (a float >= 0).

    ``s`` scales the reproduction's trial variation of the start state: std ``s * 0.005`` rad on q0 and
    ``s * 0.01`` rad/s on q_dot0 (:func:`wam_ofc_gym.rollout.trial_perturbations`); 0 (the default) keeps
    ``perturbations``' own (none by default). Both at once is an error.
    """
    s = check_float(value, "reset_noise_scale", low=0.0, high=100.0, unit="times the trial variation")
    if s == 0.0:
        return perturbations
    if np.any(np.asarray(perturbations.qpos_noise_std)) or np.any(np.asarray(perturbations.qvel_noise_std)):
        raise ValueError("give the initial-state noise once: reset_noise_scale or perturbations' "
                         "qpos_noise_std/qvel_noise_std, not both")
    return dataclasses.replace(perturbations, qpos_noise_std=s * TRIAL_QPOS_NOISE_STD,
                               qvel_noise_std=s * TRIAL_QVEL_NOISE_STD)


def xml_path(xml_file) -> str:
    """The absolute path of a user MJCF (``~`` expanded; relative to the working directory)."""
    if not isinstance(xml_file, (str, os.PathLike)):
        raise TypeError(f"xml_file must be a path (str) to an MJCF file or None, got {type(xml_file).__name__}")
    path = Path(xml_file).expanduser().absolute()
    if not path.is_file():
        raise FileNotFoundError(f"xml_file {str(xml_file)!r}: no such file")
    return str(path)


def load_user_model(path: str) -> mujoco.MjModel:
    """``mujoco.MjModel`` of the MJCF at ``path``; a parse error becomes a ``ValueError`` naming ``xml_file``."""
    try:
        return mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        raise ValueError(f"xml_file {path!r}: MuJoCo could not load it: {e}") from None


def check_model(model: mujoco.MjModel, dof: int, path: str) -> None:
    """A user model (``xml_file``) must be a ``dof``-joint WAM scene as the task expects: ``dof`` limited hinge
    joints, one joint-transmission motor with a control range per joint, bodies ``link1..``, the site ``ee``,
    the mocap bodies ``target`` and ``obstacle`` (with a geom ``obstacle``), and a 2 ms timestep."""
    where = f"xml_file {path!r}"
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    if model.njnt != dof or model.nq != dof or model.nv != dof or any(int(t) != hinge for t in model.jnt_type):
        raise ValueError(f"{where}: the {dof}-DoF task needs {dof} hinge joints (nq = nv = {dof}), got njnt="
                         f"{model.njnt}, nq={model.nq}, nv={model.nv}")
    if not model.jnt_limited.all():
        raise ValueError(f"{where}: every joint needs a range (the cost's joint limits, eq. 13)")
    if model.nu != dof:
        raise ValueError(f"{where}: the {dof}-DoF task needs {dof} actuators (one torque motor per joint), got {model.nu}")
    jnt = int(mujoco.mjtTrn.mjTRN_JOINT)
    if (any(int(t) != jnt for t in model.actuator_trntype) or sorted(model.actuator_trnid[:, 0]) != list(range(dof))
            or not model.actuator_ctrllimited.all()):
        raise ValueError(f"{where}: each actuator must drive one joint (a <motor joint=...>), every joint one "
                         "actuator, each with a ctrlrange (the torque limits)")
    missing = [f"body {n!r}" for n in [f"link{i}" for i in range(1, dof + 1)] + ["target", "obstacle"]
               if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) < 0]
    missing += ["site 'ee'"] * (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee") < 0)
    missing += ["geom 'obstacle'"] * (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle") < 0)
    if missing:
        raise ValueError(f"{where}: the task needs {', '.join(missing)} (see envs/assets/scene{dof}.xml)")
    for n in ("target", "obstacle"):
        if model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)] < 0:
            raise ValueError(f"{where}: body {n!r} must be a mocap body (mocap=\"true\")")
    if model.opt.timestep != TIMESTEP:
        raise ValueError(f"{where}: the task is defined in steps of {TIMESTEP} s (horizon, soft start/stop), "
                         f"got timestep {model.opt.timestep}; set <option timestep=\"{TIMESTEP}\"/>")


def plain(value):
    """``value`` as JSON data (for ``env.spec.to_json()``): arrays and numpy scalars as Python numbers and lists,
    dataclasses (``Perturbations``, ``CostWeights``, ``Target``) as dicts of their fields, paths as strings,
    dict keys as ``str`` / ``int``. The env accepts each result in place of the original."""
    from ..tasks import Target

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Target):
        pos = np.asarray(value.pos).tolist()
        return pos if value.rot is None else {"pos": pos, "rot": np.asarray(value.rot).tolist()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {(int(k) if isinstance(k, (enum.IntEnum, np.integer, mujoco.mjtVisFlag)) else k): plain(v)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def report_spec(spec, horizon: int, frame_skip: int):
    """The spec the env reports: ``max_episode_steps`` = horizon / frame_skip (the env ends its episodes there
    itself) unless a ``TimeLimit`` set one, and the kwargs as JSON data (:func:`plain`)."""
    steps = spec.max_episode_steps if spec.max_episode_steps is not None else horizon // frame_skip
    return dataclasses.replace(spec, max_episode_steps=steps, kwargs=plain(spec.kwargs))


def check_display(render_mode) -> None:
    """``render_mode="human"`` opens a GLFW window: on Linux without ``DISPLAY`` / ``WAYLAND_DISPLAY`` GLFW
    aborts the interpreter, so refuse it here with a Python error."""
    if render_mode == "human" and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("render_mode='human' opens a window and needs a display, but neither DISPLAY nor "
                           "WAYLAND_DISPLAY is set; headless, use render_mode='rgb_array' (or 'depth_array', "
                           "'rgbd_tuple') with MUJOCO_GL=egl or MUJOCO_GL=osmesa")


def render(env):
    """``env.render()`` through Gymnasium's ``MujocoRenderer``; the first frame of a mode that cannot get an
    OpenGL context raises a ``RuntimeError`` saying which ``MUJOCO_GL`` to set. Without a ``render_mode``: a
    warning and ``None``."""
    renderer, mode = env.mujoco_renderer, env.render_mode
    if mode is None:  # as Gymnasium's classic-control envs
        from gymnasium import logger

        logger.warn("render() was called without a render_mode: make the env with render_mode='rgb_array' (or "
                    "'depth_array', 'rgbd_tuple', 'human'); nothing rendered")
        return None
    if mode in renderer._viewers:
        return renderer.render(mode)
    try:
        return renderer.render(mode)
    except Exception as e:  # noqa: BLE001 -- GLFW, EGL, OSMesa and MuJoCo each raise their own type
        gl = os.environ.get("MUJOCO_GL")
        where = ("MUJOCO_GL is not set and no OpenGL backend gave a context" if not gl else
                 f"MUJOCO_GL={gl!r} gave no OpenGL context")
        raise RuntimeError(f"render_mode={mode!r}: {where} ({type(e).__name__}: {e}); set MUJOCO_GL=egl (GPU, "
                           "headless) or MUJOCO_GL=osmesa (software) in the environment before starting Python"
                           ) from e
