"""The step of :class:`~wam_ofc_gym.envs.reach.WamReachEnv`, lean (issue 10), and the pieces the batched
:class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` shares with it.

:func:`step` dispatches to the compiled step of :mod:`~wam_ofc_gym.envs.native_step` (``csrc/envstep.c``) when
the library is built and the episode has no force pulse and no obstacle, else to :func:`_step` below, the Python
step (also with ``WAM_OFC_NATIVE=0``); both give the same numbers.

The numbers are bit for bit those of the straightforward implementation (``tests/data/env_reference.json``):
the stage cost of :meth:`~wam_ofc_gym.cost.ReachCost.stage_values` is evaluated with the same floating-point
operations in the same order, only with its constants folded once per env (:class:`StepConstants`: ``dt * w``
products, the per-step soft-start/stop factors) and with preallocated buffers. Products of three factors keep
the cost's left-to-right order ``(dt * w) * s``; sums of squares are ``numpy`` dot products (BLAS ``ddot``,
which the batched env reproduces with :func:`numpy.vecdot`); the reward is Python's ``sum`` of the terms in
the order of :data:`~wam_ofc_gym.envs.reach.REWARD_TERMS`, added left to right from 0.0.
"""

from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np

from .. import mjlog
from ..tasks import ypr_error
from . import checks, native_step


#: ``mj_getState`` signature of x = (q, q_dot).
X_SPEC = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)


class StepConstants:
    """The cost's constants of one env, folded for the step.

    Attributes:
        c_e, c_pb, c_vb: dt * w_e (1/(N^2 m^2)), dt * w_pb (1/rad^2), dt * w_vb (s^2/rad^2).
        soft: (K+1,) list of dt * w_soft * w_v*(k), s (eq. 15), per plant step k.
        lo, hi: (nx,) lower / upper bounds of x = (q, q_dot) in eqs. 13-14 (rad, rad/s).
        nq: joint count.
    """

    def __init__(self, cost):
        w, dt = cost.weights, cost.dt
        self.c_e = dt * w.w_e
        self.c_pb = dt * w.w_pb
        self.c_vb = dt * w.w_vb
        self.soft = [dt * float(s) for s in cost._w_soft]
        self.lo = np.concatenate([cost.q_min, cost._qd_lo])
        self.hi = np.concatenate([cost.q_max, cost.qd_max])
        self.nq = cost.nq


def end_of_episode(env, info: dict, diverged: bool, stacklevel: int = 4) -> None:
    """Add the end-of-episode entries to ``info`` (``target_error``, ``energy_abs``, ``energy_sq``,
    ``total_cost``, pose error, divergence reason) and warn about a divergence."""
    info.update(target_error=info["distance"], energy_abs=env._energy_abs, energy_sq=env._energy_sq,
                total_cost=env._total_cost)
    if env.target.rot is not None:
        info["orientation_error_ypr"] = ypr_error(env.cost.ee_pose(env.data.qpos)[1], env.target.rot)
    if diverged:
        info["diverged_reason"] = env._diverged
        env_id = env.spec.id if env.spec is not None else type(env).__name__
        warnings.warn(f"{env_id}: the simulation diverged at step {env._k} ({env._diverged}); the episode "
                      "ends here (info['diverged'])", checks.DivergenceWarning, stacklevel=stacklevel)


def step_reward(env, energy: float, joint: float, vel: float, soft: float, terminal: bool):
    """The env step's reward from its summed stage costs (energy, joint limit, velocity limit, soft start/stop;
    eqs. 3, 12-15, already times dt), plus, when ``terminal``, the terminal terms at the env's current state.
    Adds the cost to the episode total. Returns ``(reward, terms)``: terms are the seven reward components of
    :data:`~wam_ofc_gym.envs.reach.REWARD_TERMS` (negated costs), summed left to right from 0.0 (Python 3.11's
    ``sum(info.values())`` of the reference; 3.12's sum compensates). Shared by the Python and compiled steps."""
    position = velocity = orientation = 0.0
    if terminal:
        t = env.cost.terminal_terms(np.concatenate([env._qpos, env._qvel]))
        position, velocity, orientation = t["position"], t["velocity"], t["orientation"]
        joint += t["joint_limit"]
        vel += t["velocity_limit"]
        soft += t["soft_start_stop"]
    terms = (-energy, -joint, -vel, -soft, -position, -velocity, -orientation)
    reward = 0.0 + terms[0] + terms[1] + terms[2] + terms[3] + terms[4] + terms[5] + terms[6]
    env._total_cost -= reward
    return reward, terms


def check_steppable(env) -> None:
    """``RuntimeError`` if the episode of ``env`` has ended (horizon reached or diverged)."""
    if env._k >= env.horizon:
        raise RuntimeError("the episode has ended (horizon reached): call reset()")
    if env._diverged is not None:
        raise RuntimeError(f"the episode has ended (the simulation diverged: {env._diverged}): call reset()")


def step(env, action):
    """One env step of ``env`` (a WamReachEnv): Gymnasium's 5-tuple; see the env's docstring."""
    local = mjlog.local  # MuJoCo's messages of this step go to the env (mjlog.set_sink, inlined)
    previous = getattr(local, "sink", None)
    local.sink = env._mj_messages
    try:
        ns = native_step.for_env(env)
        if ns is not None:  # the compiled step (csrc/envstep.c), same numbers
            return native_step.step(env, ns, action)
        return _step(env, action)
    finally:
        local.sink = previous
        if env._mj_messages and env._diverged is None:  # a message that was not a divergence: pass it on
            mjlog.forward(env._mj_messages)


def _step(env, action):
    if env._k >= env.horizon or env._diverged is not None:
        check_steppable(env)
    a = action
    if type(a) is np.ndarray and a.dtype.char == "d" and a.shape == env._ctrl_low.shape:
        if not math.isfinite(a @ a):  # NaN, inf (or a huge value: the exact check decides)
            checks.check_action(a, env._ctrl_low, env._ctrl_high)
        u = np.minimum(np.maximum(a, env._ctrl_low), env._ctrl_high)
    else:
        u = checks.check_action(a, env._ctrl_low, env._ctrl_high)
    m, d, cost, c = env.model, env.data, env.cost, env._step_constants
    qpos, x, e = env._qpos, env._x_buf, env._e_buf
    ep, ev, xv = env._e_q, env._e_qd, env._x_qd
    energy = joint = vel = soft = 0.0
    peak_force = 0.0
    dt = m.opt.timestep
    noise = env._has_torque_noise
    pulses = env._perturbations.force_pulses
    abs_u = float(np.abs(u).sum())
    sq_u = float(u @ u)
    e_u = c.c_e * sq_u
    d.ctrl[:] = u
    if env._control_noise > 0:  # signal-dependent noise sigma u * eps, once per env step (Perturbations)
        motor = np.zeros(m.nv)
        motor[env._motor_dof] = env._motor_gear * (env._control_noise * u * env.np_random.normal(size=m.nu))
        if not noise:
            d.qfrc_applied[:] = motor
    else:
        motor = None
    lo, hi, soft_c, c_pb, c_vb = c.lo, c.hi, c.soft, c.c_pb, c.c_vb
    get_state, x_spec = mujoco.mj_getState, X_SPEC
    for _ in range(env.frame_skip):
        k = env._k
        get_state(m, d, x, x_spec)  # x = (q, q_dot)
        np.maximum(x, lo, out=e)
        np.minimum(e, hi, out=e)
        np.subtract(x, e, out=e)
        energy += e_u
        joint += c_pb * float(ep @ ep)
        vel += c_vb * float(ev @ ev)
        soft += soft_c[k] * float(xv @ xv)
        if noise:
            d.qfrc_applied[:] = env.np_random.normal(size=m.nv) * env._torque_std
            if motor is not None:
                d.qfrc_applied += motor
        if pulses:
            d.xfrc_applied[:] = 0.0
            t = k * dt
            for p, b in zip(pulses, env._pulse_bodies):
                if p.active(t):
                    d.xfrc_applied[b, :3] += p.force
        mujoco.mj_step(m, d)
        if env._obstacle_on:
            peak_force = max(peak_force, env._obstacle_force())
        env._energy_abs += abs_u
        env._energy_sq += sq_u * dt
        env._k = k + 1
    obs = env._obs_buffer
    get_state(m, d, env._obs_x, x_spec)  # the observation starts with (q, q_dot)
    obs[-1] = env._k / env.horizon
    obs = obs.copy()
    if not checks.fast_ok(env._warning_counts, obs, env._obs_weights, env._obs_r2):
        env._diverged = checks.divergence_reason(m, d, obs, env._obs_bound, env.obs_slices, env._mj_messages)
    diverged = env._diverged is not None
    terminated = env._k >= env.horizon or diverged
    # no terminal cost for a diverged (meaningless) state
    reward, (energy, joint, vel, soft, position, velocity, orientation) = step_reward(
        env, energy, joint, vel, soft, terminated and not diverged)
    cd = cost.data
    cd.qpos[:] = qpos
    mujoco.mj_kinematics(m, cd)
    pos = cd.site_xpos[cost.site_id].copy()
    tpos = env.target.pos
    diff = pos - tpos
    info = {
        "reward_energy": energy, "reward_joint_limit": joint, "reward_velocity_limit": vel,
        "reward_soft_start_stop": soft, "reward_position": position, "reward_velocity": velocity,
        "reward_orientation": orientation, "ee_pos": pos, "target_pos": tpos.copy(),
        "distance": float(np.sqrt(diff @ diff)), "torque": u, "step_index": env._k, "contact_force": peak_force,
        "diverged": diverged,
    }
    if terminated:
        end_of_episode(env, info, diverged)
    if env.render_mode == "human":
        env.render()
    return obs, reward, terminated, False, info
