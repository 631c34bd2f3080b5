"""The compiled step of :class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv`'s batched arms (issue 10; torque and
control noise included, drawn per arm before the C call with the single env's calls): the kernel of
the single env (``csrc/envstep.c``, :mod:`~wam_ofc_gym.envs.native_step`) looped over the arms in C, one ctypes
call per thread (ctypes releases the GIL, so ``num_threads`` threads step disjoint arms at once), the rest
(terminal cost, divergence diagnosis, info arrays) batched in numpy with the single env's operations: every
arm's numbers are bit for bit its single env's (``tests/test_vector_env.py``).

MuJoCo's messages: each thread's calls go to one capture list (:mod:`wam_ofc_gym.mjlog`); the kernel counts,
per arm, the warnings raised for the first time in the step (MuJoCo prints one message each), which hands the
captured messages back to their arms in order.
"""

from __future__ import annotations

import ctypes

import numpy as np

from .. import mjlog
from . import checks, native_step, stepping
from .native_step import IO_DISTANCE, IO_ENERGY, IO_JOINT, IO_K, IO_MESSAGES, IO_N, IO_REWARD, IO_SOFT, IO_STATUS, \
    IO_VEL


class NativeBatch:
    """The arms' ``wam_env`` structs (their observation, action, torque and end-effector rows are the vector
    env's (num_envs, .) arrays) and the (num_envs, IO_N) io rows of the kernel."""

    def __init__(self, venv):
        n, nu = venv.num_envs, venv._nu
        self.io = np.zeros((n, IO_N))
        self.act = np.zeros((n, nu))
        self.U = np.zeros((n, nu))
        self.steps = [native_step.NativeStep(env, obs=venv._obs[i], act=self.act[i], u=self.U[i], ee=venv._ee[i])
                      for i, env in enumerate(venv.envs)]
        self.arms = (ctypes.c_void_p * n)(*[s.address for s in self.steps])
        self.all = np.arange(n, dtype=np.int32)
        self._fn = native_step._LIB.wam_env_step_batch
        self.target = venv.envs[0].obs_slices["target_pos"]
        self.noisy = np.array([s.noisy for s in self.steps], dtype=bool)  # arms drawing torque / control noise
        for i, env in enumerate(venv.envs):
            self.io[i, :3] = env._k, env._energy_abs, env._energy_sq

    def episode(self, i: int, env) -> None:
        """Re-point arm i at its new episode's cost data and take its step count and sums (after its reset)."""
        self.steps[i].episode(env)
        self.noisy[i] = self.steps[i].noisy
        self.io[i, :3] = env._k, env._energy_abs, env._energy_sq

    def _run(self, idx: np.ndarray, sink: list) -> None:
        local = mjlog.local
        previous = getattr(local, "sink", None)
        local.sink = sink
        try:
            self._fn(self.arms, idx.ctypes.data, len(idx), self.io.ctypes.data)
        finally:
            local.sink = previous

    def plant(self, venv, idx: np.ndarray) -> None:
        """Run the kernel on the arms ``idx`` (int32), split over ``venv.num_threads`` threads."""
        envs, io = venv.envs, self.io
        chunks = [np.ascontiguousarray(idx[t::venv.num_threads]) for t in range(min(venv.num_threads, len(idx)))]
        sinks = [[] for _ in chunks]
        futures = [venv._pool.submit(self._run, ch, s) for ch, s in zip(chunks[1:], sinks[1:])] if venv._pool else []
        self._run(chunks[0], sinks[0])
        for f in futures:
            f.result()
        for ch, sink in zip(chunks, sinks):
            if sink:  # rare: hand the messages back to their arms
                for i in ch.tolist():
                    take = int(io[i, IO_MESSAGES])
                    envs[i]._mj_messages.extend(sink[:take])
                    del sink[:take]
                if sink:
                    mjlog.forward(sink)

    def step(self, venv, idx: np.ndarray, u_all, rewards, terms, infos) -> None:
        """The step of the plain arms ``idx`` (see ``WamReachVectorEnv._step_fast``). The io rows hold each
        arm's step count and energy sums between steps (:meth:`episode` sets them at a reset)."""
        n, envs, io = venv.num_envs, venv.envs, self.io
        every = len(idx) == n
        sel = slice(None) if every else idx
        ilist = idx.tolist()
        fenvs = envs if every else [envs[i] for i in ilist]
        self.act[sel] = u_all[sel]
        if self.noisy.any():  # the noisy arms' draws, in the single env's order (control noise, then torque noise)
            for j in np.flatnonzero(self.noisy[sel]).tolist():
                ns, rng = self.steps[ilist[j]], fenvs[j].np_random
                if ns.control:
                    ns.ctrl_eps[:] = rng.normal(size=ns.ctrl_eps.shape[0])
                if ns.torque:
                    ns.noise[:] = rng.normal(size=ns.noise.shape)
        self.plant(venv, self.all if every else idx.astype(np.int32))
        r = io[sel]
        st = r[:, IO_STATUS]
        nb = len(ilist)
        diverged = np.zeros(nb, dtype=bool)
        if st.any():  # rare: a rejected arm, or the divergence screen failed
            if (st < 0).any():
                raise RuntimeError("the native env step rejected an arm (non-finite action or model sizes)")
            obs = venv._obs[sel]
            for j in np.flatnonzero(st).tolist():  # the single env's divergence test
                env = fenvs[j]
                env._diverged = checks.divergence_reason(env.model, env.data, obs[j], env._obs_bound,
                                                         env.obs_slices, env._mj_messages)
                diverged[j] = env._diverged is not None
        k1 = r[:, IO_K].astype(np.int64)
        energy, joint, vel, soft, reward, dist = (r[:, c].copy() for c in (IO_ENERGY, IO_JOINT, IO_VEL, IO_SOFT,
                                                                           IO_REWARD, IO_DISTANCE))
        terminated = k1 >= venv.horizon
        terminated |= diverged
        position, velocity, orientation = np.zeros(nb), np.zeros(nb), np.zeros(nb)
        ended = np.flatnonzero(terminated).tolist() if terminated.any() else []
        for j in ended:  # once per episode: the terminal cost, the single env's sum
            if not diverged[j]:
                e = fenvs[j]
                t = e.cost.terminal_terms(np.concatenate([e._qpos, e._qvel]))
                position[j], velocity[j], orientation[j] = t["position"], t["velocity"], t["orientation"]
                joint[j] += t["joint_limit"]
                vel[j] += t["velocity_limit"]
                soft[j] += t["soft_start_stop"]
            reward[j] = (0.0 + -float(energy[j]) + -float(joint[j]) + -float(vel[j]) + -float(soft[j])
                         + -float(position[j]) + -float(velocity[j]) + -float(orientation[j]))
        rewards[sel] = reward
        terms[sel] = terminated
        for env, k, ea, es, rw, m in zip(fenvs, k1.tolist(), r[:, 1].tolist(), r[:, 2].tolist(), reward.tolist(),
                                         r[:, IO_MESSAGES].tolist()):
            env._k, env._energy_abs, env._energy_sq = k, ea, es
            env._total_cost -= rw
            if m and env._mj_messages and env._diverged is None:  # a message that was not a divergence
                mjlog.forward(env._mj_messages)
        values = {
            "reward_energy": -energy, "reward_joint_limit": -joint, "reward_velocity_limit": -vel,
            "reward_soft_start_stop": -soft, "reward_position": -position, "reward_velocity": -velocity,
            "reward_orientation": -orientation, "ee_pos": venv._ee[sel].copy(),
            "target_pos": venv._obs[sel, self.target].copy(), "distance": dist, "torque": self.U[sel].copy(),
            "step_index": k1, "contact_force": np.zeros(nb), "diverged": diverged,
        }
        venv._put_info(infos, values, idx)
        for j in ended:
            info = {"distance": float(dist[j])}
            stepping.end_of_episode(fenvs[j], info, bool(diverged[j]), stacklevel=4)
            del info["distance"]
            venv._add_info(infos, info, ilist[j])
