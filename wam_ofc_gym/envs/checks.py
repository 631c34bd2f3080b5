"""Checks of :class:`~wam_ofc_gym.envs.reach.WamReachEnv`: its kwargs, reset options, actions, start states, and
the detection of a diverged simulation.

Everything here raises before the env changes any state: ``TypeError`` for a value of the wrong type,
``ValueError`` for one out of its range, each message naming the argument and what is allowed (the rules of
:mod:`wam_ofc_gym.config`).

Divergence. A step *diverged* when MuJoCo flagged an unstable state (``mjWARN_BADQPOS``, ``mjWARN_BADQVEL``,
``mjWARN_BADQACC``, ``mjWARN_BADCTRL``: MuJoCo then resets the state by itself) or when the joint state is
absurd: a non-finite value, a joint speed above :data:`DIVERGED_SPEED`, or a joint angle beyond
+-(max |stop| + :data:`DIVERGED_ANGLE_MARGIN`). The bounds are far outside anything the plant reaches with
bang-bang torques at the actuator limits, even with rotor inertia and friction switched off (measured:
<= 903 rad/s, <= 6.2 rad beyond a stop), so no physical episode is cut. The per-step test reads four
counters and one sum of squares (:func:`fast_ok`); :func:`divergence_reason` runs only when that screen fails.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..config import check_array, check_bool, check_int

#: Joint speed above which the simulation counts as diverged, rad/s (50x the WAM's fastest no-load speed).
DIVERGED_SPEED = 2000.0

#: A joint angle beyond +-(max(|lower stop|, |upper stop|) + this margin) counts as diverged, rad (two turns).
DIVERGED_ANGLE_MARGIN = 4.0 * np.pi

#: MuJoCo warnings that mean an unstable simulation (MuJoCo resets the state on the first three).
BAD_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADCTRL),
)

#: Largest render size accepted, pixels.
MAX_RENDER_SIZE = 16384


class DivergenceWarning(RuntimeWarning):
    """The WAM simulation diverged; the env ended the episode (``info["diverged"]``)."""


def check_env_kwargs(dof, orientation, frame_skip, horizon, armature, friction, render_mode, width, height,
                     render_modes) -> dict:
    """Validate the scalar kwargs of :class:`~wam_ofc_gym.envs.reach.WamReachEnv`; returns them normalised."""
    dof = check_int(dof, "dof")
    if dof not in (4, 7):
        raise ValueError(f"dof must be 4 or 7, got {dof}")
    orientation = check_bool(orientation, "orientation")
    if orientation and dof != 7:
        raise ValueError("orientation=True needs dof=7 (the pose task of section IV-B.2)")
    frame_skip = check_int(frame_skip, "frame_skip", low=1, unit="plant steps of 2 ms")
    horizon = check_int(horizon, "horizon", low=1, unit="plant steps of 2 ms")
    if horizon % frame_skip:
        divisors = [d for d in range(1, min(horizon, 100) + 1) if horizon % d == 0]
        raise ValueError(f"frame_skip ({frame_skip}) must divide horizon ({horizon}); divisors up to 100: {divisors}")
    out = dict(dof=dof, orientation=orientation, frame_skip=frame_skip, horizon=horizon,
               armature=check_bool(armature, "armature"), friction=check_bool(friction, "friction"))
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {list(render_modes)} or None, got {render_mode!r}")
    out["width"] = check_int(width, "width", low=1, high=MAX_RENDER_SIZE, unit="pixels")
    out["height"] = check_int(height, "height", low=1, high=MAX_RENDER_SIZE, unit="pixels")
    return out


def check_velocity_limits(value, default: np.ndarray) -> np.ndarray:
    """(nv,) speed limits of eq. 14, rad/s: ``None`` -> ``default``; else nv finite numbers > 0."""
    if value is None:
        return np.array(default, dtype=float)
    return check_array(value, "velocity_limits", default.shape, low=0.0, low_open=True, unit="rad/s")


def check_spec(spec, dof: int, orientation: bool, env_ids: dict) -> None:
    """A registered id must match the env it names: ``gym.make("WamReach4-v0", dof=7)`` is an error."""
    fixed = env_ids.get(getattr(spec, "id", None))
    if fixed is None:
        return
    mine = {"dof": dof, "orientation": orientation}
    for key in mine:
        want = fixed.get(key, False if key == "orientation" else None)
        if mine[key] != want:
            others = [i for i, kw in env_ids.items() if all(mine[k] == kw.get(k, False) for k in mine)]
            raise ValueError(f"{key}={mine[key]!r} contradicts the env id {spec.id!r} ({key}={want!r}); "
                             f"drop {key} or use {others[0] if others else 'another id'!r}")


def check_reset_options(options) -> dict:
    """``reset(options=...)``: ``None`` or a dict with keys among ``target``, ``q0``, ``perturbations``."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        hint = f"; did you mean options={{'target': {options!r}}}?" if isinstance(options, str) else ""
        raise TypeError(f"reset options must be a dict with keys 'target', 'q0', 'perturbations' (or None), "
                        f"got {type(options).__name__} {options!r}{hint}")
    unknown = set(options) - {"target", "q0", "perturbations"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown, key=str)}; allowed: ['perturbations', 'q0', 'target']")
    return dict(options)


def check_q0(q0, model: mujoco.MjModel) -> np.ndarray:
    """(nq,) start posture, rad, inside the joint ranges."""
    q0 = check_array(q0, "q0", (model.nq,), unit="rad")
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    if np.any(q0 < lo) or np.any(q0 > hi):
        raise ValueError(f"q0 {q0.tolist()} is outside the joint ranges [{lo.tolist()}, {hi.tolist()}] rad")
    return q0


def pulse_bodies(model: mujoco.MjModel, pulses) -> list:
    """Body ids of the force pulses' bodies (``ValueError`` names an unknown body and the allowed ones)."""
    ids = []
    for p in pulses:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p.body)
        if b < 0:
            names = [model.body(i).name for i in range(1, model.nbody) if model.body(i).name.startswith("link")]
            raise ValueError(f"ForcePulse.body {p.body!r} is not a body of the model; allowed: {names}")
        ids.append(b)
    return ids


def check_qvel_noise(qvel_std: np.ndarray, velocity_limits: np.ndarray) -> None:
    """Initial-speed noise must stay within the speed limits of eq. 14 (per joint, rad/s)."""
    if np.any(qvel_std > velocity_limits):
        raise ValueError(f"qvel_noise_std must be in [0, velocity_limits] = [0, {velocity_limits.tolist()}] rad/s per "
                         f"joint (initial-state noise, not a launch), got {qvel_std.tolist()}")


def check_start_posture(qpos: np.ndarray, q0: np.ndarray, qpos_std: np.ndarray, model: mujoco.MjModel) -> None:
    """The noisy start posture q0 + noise must lie inside the joint ranges."""
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    out = np.flatnonzero((qpos < lo) | (qpos > hi))
    if len(out):
        j = int(out[0])
        margin = np.minimum(q0 - lo, hi - q0)
        raise ValueError(f"qpos_noise_std {qpos_std.tolist()} rad drew a start posture outside the joint ranges "
                         f"(joint {j + 1}: {qpos[j]:.4f} rad not in [{lo[j]}, {hi[j]}]); keep the std well below the "
                         f"margins of q0 to the stops, {margin.tolist()} rad")


def check_action(action, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(nu,) torque, N m, clipped to [low, high]; ``TypeError`` for non-real input, ``ValueError`` for a wrong
    shape or NaN/inf."""
    a = np.asarray(action)
    if a.dtype.char != "d":  # not float64
        if a.dtype.kind not in "iuf":
            raise TypeError(f"action must be {len(low)} real numbers (joint torques, N m), got dtype {a.dtype}")
        a = a.astype(np.float64)
    if a.shape != low.shape:
        # MujocoEnv.do_simulation's wording
        raise ValueError(f"Action dimension mismatch. Expected {low.shape}, found {a.shape} (the action is the "
                         f"joint torques, N m, shape {low.shape})")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a.tolist()}")
    return np.minimum(np.maximum(a, low), high)


def observation_bound(model: mujoco.MjModel, obs_slices: dict, size: int) -> np.ndarray:
    """(obs_dim,) largest |entry| of a sane observation: joint angles and speeds bounded, the rest inf."""
    bound = np.full(size, np.inf)
    stops = np.max(np.abs(model.jnt_range), axis=1)
    bound[obs_slices["qpos"]] = stops + DIVERGED_ANGLE_MARGIN
    bound[obs_slices["qvel"]] = DIVERGED_SPEED
    return bound


def screen_weights(bound: np.ndarray) -> tuple[np.ndarray, float]:
    """The two screens of :func:`fast_ok`: weights w = 1 / bound^2 (0 where unbounded) and the plain radius^2
    r2 = min(bound)^2 below which sum_i obs_i^2 implies every |obs_i| <= bound_i."""
    finite = np.isfinite(bound)
    return np.where(finite, 1.0 / np.square(np.where(finite, bound, 1.0)), 0.0), float(np.min(bound[finite])) ** 2


_W1, _W2, _W3, _W4 = BAD_WARNINGS


def fast_ok(counts: np.ndarray, obs: np.ndarray, weights: np.ndarray, r2: float) -> bool:
    """The cheap per-step test (< 1 us): no MuJoCo instability warning in ``counts`` (a view of
    ``MjData.warning.number``), and sum_i obs_i^2 <= r2 or else sum_i w_i obs_i^2 <= 1 (NaN fails both). Either
    implies every |obs_i| <= bound_i, so ``True`` is never a divergence; ``False`` is confirmed (or not) by
    :func:`divergence_reason`."""
    if counts[_W1] or counts[_W2] or counts[_W3] or counts[_W4]:
        return False
    return bool(obs.dot(obs) <= r2 or obs.dot(obs * weights) <= 1.0)


def divergence_reason(model: mujoco.MjModel, data: mujoco.MjData, obs: np.ndarray, bound: np.ndarray,
                      obs_slices: dict, messages: list) -> str | None:
    """Why the step diverged (``None``: it did not), from MuJoCo's warnings and the observation."""
    names = {int(mujoco.mjtWarning.mjWARN_BADQPOS): "bad qpos", int(mujoco.mjtWarning.mjWARN_BADQVEL): "bad qvel",
             int(mujoco.mjtWarning.mjWARN_BADQACC): "bad qacc", int(mujoco.mjtWarning.mjWARN_BADCTRL): "bad ctrl"}
    flagged = [i for i in BAD_WARNINGS if data.warning.number[i]]
    if flagged:
        parts = [f"{names[i]} at DOF {int(data.warning.lastinfo[i])}" for i in flagged]
        text = f"MuJoCo flagged an unstable simulation ({', '.join(parts)}) and reset its state"
        return text + (f": {messages[-1]}" if messages else "")
    q, qd = obs[obs_slices["qpos"]], obs[obs_slices["qvel"]]
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return "non-finite joint state"
    j = int(np.argmax(np.abs(qd) - bound[obs_slices["qvel"]]))
    if abs(qd[j]) > bound[obs_slices["qvel"]][j]:
        return f"joint {j + 1} speed {qd[j]:.4g} rad/s beyond {DIVERGED_SPEED:g} rad/s"
    qb = bound[obs_slices["qpos"]]
    j = int(np.argmax(np.abs(q) - qb))
    if abs(q[j]) > qb[j]:
        return f"joint {j + 1} angle {q[j]:.4g} rad beyond +-{qb[j]:.4g} rad (its stops + {DIVERGED_ANGLE_MARGIN:.4g})"
    return None
