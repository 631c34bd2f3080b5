"""The compiled env step (``wam_ofc_gym/csrc/envstep.c``, issue 10): the plant-step loop of
:func:`wam_ofc_gym.envs.stepping._step` in one C call per env step, bit for bit the Python step.

It covers episodes without force pulses and without an obstacle (torque and control noise included: their
standard normal draws are made here, in the Python step's order, with one ``np_random.normal`` call each,
which gives the same numbers as the per-plant-step draws); other episodes, and every episode when the native
library is not built or ``WAM_OFC_NATIVE=0``, take the Python step.

numpy's ``a @ a`` of the cost's small vectors is BLAS ``ddot``; OpenBLAS sums n < 16 entries one by one from
0.0, fused (``fma``) in its Haswell/SkylakeX kernels and plain elsewhere. :data:`DOT_FMA` is which of the two
numpy does on this machine, measured at import on random vectors (:func:`_probe_dot`); when neither matches,
:data:`ENABLED` is False and the env keeps its Python step.

:class:`NativeStep` is one env's C struct (``wam_env``) and buffers; :func:`for_env` gives the env's current
one (rebuilt when the episode's cost or perturbations change), :func:`step` the env step.
:class:`NativeBatch` steps the arms of :class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` (one ctypes call per
thread; ctypes releases the GIL).
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from .. import native
from . import checks

vp, i32, f64 = ctypes.c_void_p, ctypes.c_int, ctypes.c_double

#: Columns of the kernel's io rows (enum in envstep.c).
IO_K, IO_ENERGY_ABS, IO_ENERGY_SQ, IO_STATUS, IO_REWARD, IO_ENERGY, IO_JOINT, IO_VEL, IO_SOFT, IO_DISTANCE, \
    IO_MESSAGES = range(11)
IO_N = 11


class _Env(ctypes.Structure):
    """ctypes mirror of ``wam_env`` in ``csrc/envstep.c`` (same fields, same order)."""

    _fields_ = [(n, vp) for n in (
        "m", "d", "cd", "mj_step", "mj_kinematics", "qpos", "qvel", "ctrl", "qfrc_applied", "cd_qpos", "site_xpos",
        "warning", "bad_warning", "lo", "hi", "soft", "ctrl_low", "ctrl_high", "obs_weights", "act", "u", "obs", "ee",
        "obs_out", "noise", "torque_std", "ctrl_eps", "motor_dof", "motor_gear")] + [
        (n, f64) for n in ("control_noise", "c_e", "c_pb", "c_vb", "dt", "obs_r2")] + [
        (n, i32) for n in ("nq", "nv", "nu", "obs_dim", "target_at", "nwarning", "frame_skip", "horizon", "dot_fma",
                           "torque_noise")]


def _load():
    lib = native.LIB
    if lib is None or native.MJ.lib is None:
        return None, None, None
    try:
        fns = (lib.wam_env_struct_size, lib.wam_env_io_size, lib.wam_env_step_batch, lib.wam_env_ddot)
        kin = ctypes.cast(native.MJ.lib.mj_kinematics, vp)
        from .. import _native  # the CPython entry (csrc/pyentry.c)
    except (AttributeError, ImportError):
        return None, None, None
    fns[0].restype = fns[1].restype = i32
    if fns[0]() != ctypes.sizeof(_Env) or fns[1]() != IO_N:
        return None, None, None
    fns[2].restype, fns[2].argtypes = i32, [vp, vp, i32, vp]
    fns[3].restype, fns[3].argtypes = f64, [i32, vp, vp, i32]
    return lib, kin, _native.env_step


_LIB, _MJ_KINEMATICS, _ENV_STEP = _load()


def _probe_dot() -> int | None:
    """1 if numpy's ``a @ a`` of n < 16 float64 entries is the fused sum of envstep.c, 0 if the plain one,
    ``None`` if neither (on 300 random vectors of 3, 4, 7, 8, 14 entries)."""
    if _LIB is None:
        return None
    rng = np.random.default_rng(12345)
    ok = {0: True, 1: True}
    for n in (3, 4, 7, 8, 14):
        for _ in range(60):
            a = rng.normal(size=n) * rng.uniform(0.0, 100.0, size=n)
            want = float(a @ a)
            for mode in (0, 1):
                ok[mode] &= _LIB.wam_env_ddot(n, a.ctypes.data, a.ctypes.data, mode) == want
    return 1 if ok[1] else 0 if ok[0] else None


#: 1: numpy's small dot products are fused on this machine, 0: plain, None: neither (native step off).
DOT_FMA = _probe_dot()

#: The switch of the compiled step (tests set it to compare both paths); False without the library.
ENABLED = DOT_FMA is not None
_AVAILABLE = ENABLED

_BAD = np.array(checks.BAD_WARNINGS, dtype=np.int32)
_NEG_ZERO = -0.0


def available() -> bool:
    """True when the compiled step can run (library built, numpy's dot order reproduced)."""
    return _AVAILABLE


class NativeStep:
    """One env's ``wam_env`` struct and its buffers.

    Args:
        env: the :class:`~wam_ofc_gym.envs.reach.WamReachEnv`.
        obs, act, u, ee: optional (obs_dim,), (nu,), (nu,), (3,) C-contiguous float64 arrays the kernel writes
            (obs) or reads (act); default: ``env._obs_buffer`` and new arrays (the vector env passes its rows).
    """

    def __init__(self, env, obs=None, act=None, u=None, ee=None):
        m, d = env.model, env.data
        c = env._step_constants
        nq, nv, nu, fs = m.nq, m.nv, m.nu, env.frame_skip
        self.obs = env._obs_buffer if obs is None else obs
        no = self.obs.shape[0]
        # the single env's outputs in one buffer, copied once per step: obs | ee_pos | torque | target_pos
        self.out = np.zeros(no + 3 + nu + 3) if obs is None else None
        self.views = (slice(0, no), slice(no, no + 3), slice(no + 3, no + 3 + nu), slice(no + 3 + nu, no + 6 + nu))
        self.act = np.zeros(nu) if act is None else act
        self.u = (self.out[self.views[2]] if obs is None else np.zeros(nu)) if u is None else u
        self.ee = (self.out[self.views[1]] if obs is None else np.zeros(3)) if ee is None else ee
        self.noise = np.zeros((fs, nv))
        self.ctrl_eps = np.zeros(nu)
        self.shape = (nu,)
        self._soft = np.asarray(c.soft, dtype=float)
        self._dof = np.ascontiguousarray(env._motor_dof, dtype=np.int32)
        self._gear = np.ascontiguousarray(env._motor_gear, dtype=float)
        warning = d.warning.number  # int32 view with the struct's stride: {lastinfo, number} pairs
        base = warning.ctypes.data - 4  # the first lastinfo
        self._keep = (m, d, c.lo, c.hi, env._ctrl_low, env._ctrl_high, env._obs_weights)
        s = self.struct = _Env(
            m=m._address, d=d._address, mj_step=native.MJ.mj_step, mj_kinematics=_MJ_KINEMATICS,
            qpos=d.qpos.ctypes.data, qvel=d.qvel.ctypes.data, ctrl=d.ctrl.ctypes.data,
            qfrc_applied=d.qfrc_applied.ctypes.data, warning=base, bad_warning=_BAD.ctypes.data,
            lo=_p(c.lo), hi=_p(c.hi), soft=_p(self._soft), ctrl_low=_p(env._ctrl_low),
            ctrl_high=_p(env._ctrl_high), obs_weights=_p(env._obs_weights), act=_p(self.act), u=_p(self.u),
            obs=_p(self.obs), ee=_p(self.ee), obs_out=None if self.out is None else _p(self.out), noise=_p(self.noise), ctrl_eps=_p(self.ctrl_eps),
            motor_dof=self._dof.ctypes.data, motor_gear=_p(self._gear), c_e=c.c_e, c_pb=c.c_pb, c_vb=c.c_vb,
            dt=m.opt.timestep, obs_r2=env._obs_r2, nq=nq, nv=nv, nu=nu, obs_dim=self.obs.shape[0],
            target_at=env.obs_slices["target_pos"].start, nwarning=warning.shape[0], frame_skip=fs,
            horizon=env.horizon, dot_fma=DOT_FMA or 0)
        if warning.strides != (8,) or warning.dtype != np.int32:
            raise RuntimeError(f"unexpected MjData.warning layout {warning.dtype} {warning.strides}")
        self.address = ctypes.addressof(s)
        self.episode(env)

    def episode(self, env) -> None:
        """Point the struct at the episode's cost data and perturbations (after a reset)."""
        cd = env.cost.data
        std = np.ascontiguousarray(env._torque_std, dtype=float)
        s = self.struct
        s.cd, s.cd_qpos, s.site_xpos = cd._address, cd.qpos.ctypes.data, cd.site_xpos[env.cost.site_id].ctypes.data
        s.torque_std, s.torque_noise = std.ctypes.data, int(env._has_torque_noise)
        s.control_noise = float(env._control_noise)
        self.torque = bool(env._has_torque_noise)
        self.control = env._control_noise > 0
        self.noisy = self.torque or self.control
        self.cost, self.pert, self.std = env.cost, env._perturbations, env._torque_std  # the episode's key
        if self.out is not None:
            self.out[self.views[3]] = env.target.pos
        self.applies = not (env._perturbations.force_pulses or env._obstacle_on)
        self._episode_keep = (cd, std)


def _p(a: np.ndarray) -> int:
    if not (a.flags["C_CONTIGUOUS"] and a.dtype == np.float64):
        raise ValueError("the native step needs C-contiguous float64 arrays")
    return a.ctypes.data


def for_env(env) -> NativeStep | None:
    """``env``'s :class:`NativeStep` for its current episode, or ``None`` when the episode needs the Python
    step (force pulses, an obstacle, the switch off)."""
    if not ENABLED:
        return None
    ns = env.__dict__.get("_native_step")
    if ns is None or ns.cost is not env.cost or ns.pert is not env._perturbations or ns.std is not env._torque_std:
        if ns is None:
            ns = env.__dict__["_native_step"] = NativeStep(env)
        else:
            ns.episode(env)
    return ns if ns.applies else None


def step(env, ns: NativeStep, action):
    """One env step of ``env`` with its compiled kernel (see :func:`wam_ofc_gym.envs.stepping._step`)."""
    if env._k >= env.horizon or env._diverged is not None:
        from .stepping import check_steppable

        check_steppable(env)
    a = action
    if ns.noisy:  # the action is checked before the noise draws
        if type(a) is np.ndarray and a.dtype.char == "d" and a.shape == ns.shape:
            if not math.isfinite(a @ a):
                checks.check_action(a, env._ctrl_low, env._ctrl_high)
            ns.act[:] = a
        else:
            ns.act[:] = checks.check_action(a, env._ctrl_low, env._ctrl_high)
        if ns.control:
            ns.ctrl_eps[:] = env.np_random.normal(size=ns.ctrl_eps.shape[0])
        if ns.torque:
            ns.noise[:] = env.np_random.normal(size=ns.noise.shape)
        a = None
    # a float64 (nu,) array goes to the kernel as it is (copied there; a non-finite one refused before any change)
    st, k, ea, es, reward, energy, joint, vel, soft, dist, _ = _ENV_STEP(ns.address, a, env._k, env._energy_abs,
                                                                         env._energy_sq)
    if st == -3:  # not a C-contiguous float64 (nu,) buffer: check and convert it in Python
        ns.act[:] = checks.check_action(action, env._ctrl_low, env._ctrl_high)
        st, k, ea, es, reward, energy, joint, vel, soft, dist, _ = _ENV_STEP(ns.address, None, env._k,
                                                                             env._energy_abs, env._energy_sq)
    if st < 0:
        checks.check_action(action, env._ctrl_low, env._ctrl_high)  # a non-finite action: raises
        raise RuntimeError(f"the native env step rejected the model's sizes (status {st})")
    env._k, env._energy_abs, env._energy_sq = k, ea, es
    out = ns.out.copy()  # obs, ee_pos, torque, target_pos: views of one fresh array
    v_obs, v_ee, v_u, v_target = ns.views
    obs = out[v_obs]
    if st:
        env._diverged = checks.divergence_reason(env.model, env.data, obs, env._obs_bound, env.obs_slices,
                                                 env._mj_messages)
    diverged = env._diverged is not None
    if k >= env.horizon or diverged:
        return _terminal(env, out, ns.views, energy, joint, vel, soft, dist, diverged)
    env._total_cost -= reward
    info = {
        "reward_energy": -energy, "reward_joint_limit": -joint, "reward_velocity_limit": -vel,
        "reward_soft_start_stop": -soft, "reward_position": _NEG_ZERO, "reward_velocity": _NEG_ZERO,
        "reward_orientation": _NEG_ZERO, "ee_pos": out[v_ee], "target_pos": out[v_target],
        "distance": dist, "torque": out[v_u], "step_index": k, "contact_force": 0.0, "diverged": False,
    }
    if env.render_mode == "human":
        env.render()
    return obs, reward, False, False, info


def _terminal(env, out, views, energy, joint, vel, soft, dist, diverged):
    """The last step of an episode: the terminal cost (unless diverged) and the end-of-episode info."""
    from .stepping import end_of_episode, step_reward

    reward, (energy, joint, vel, soft, position, velocity, orientation) = step_reward(
        env, energy, joint, vel, soft, not diverged)
    info = {
        "reward_energy": energy, "reward_joint_limit": joint, "reward_velocity_limit": vel,
        "reward_soft_start_stop": soft, "reward_position": position, "reward_velocity": velocity,
        "reward_orientation": orientation, "ee_pos": out[views[1]], "target_pos": out[views[3]],
        "distance": dist, "torque": out[views[2]], "step_index": env._k, "contact_force": 0.0, "diverged": diverged,
    }
    end_of_episode(env, info, diverged, stacklevel=5)
    if env.render_mode == "human":
        env.render()
    return out[views[0]], reward, True, False, info
