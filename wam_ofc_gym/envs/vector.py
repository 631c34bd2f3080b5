"""A native batched vector env of the WAM reaching task: ``gym.make_vec(id, num_envs, vectorization_mode=
"vector_entry_point")`` (issue 10).

:class:`WamReachVectorEnv` holds ``num_envs`` :class:`~wam_ofc_gym.envs.reach.WamReachEnv` instances and uses their
own ``MjModel`` / ``MjData``, costs and generators, so that each arm's numbers are bit for bit those of the single
env (``tests/test_vector_env.py`` compares with ``SyncVectorEnv``). A step of arms whose episode has no
perturbation (the default) runs the single env's compiled step (``csrc/envstep.c``) over all arms in one C call
(or one per thread of a persistent pool of ``num_threads`` threads; the calls release the GIL) and batches the
rest (:mod:`~wam_ofc_gym.envs.vector_native`). Without the native library (or with ``WAM_OFC_NATIVE=0``) the
plant steps of all arms run in one loop around ``mujoco.mj_step`` (or on the pool) and the cost of all arms and
plant steps at once in numpy, with the same floating-point operations as :mod:`~wam_ofc_gym.envs.stepping` (sums
of squares via :func:`numpy.vecdot`, i.e. the BLAS ``ddot`` of the single env's ``a @ a``). Arms with force
pulses or an obstacle in their episode take the single env's own ``step`` (as do noisy ones without the native
library; the compiled batch draws each noisy arm's noise with the single env's calls).

Autoreset: Gymnasium 1.x ``AutoresetMode.NEXT_STEP`` (default: the step after a termination resets that arm,
ignores its action and returns its reset observation and info, reward 0, ``terminated=False``) and
``AutoresetMode.DISABLED`` (stepping an ended arm raises); ``SAME_STEP`` is not supported.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import mjlog
from ..config import check_int
from . import checks, episode, native_step, stepping, vector_native
from .reach import WamReachEnv
from .vector_api import ArmsAccess

_W = checks.BAD_WARNINGS
_X_SPEC = stepping.X_SPEC  # x = (q, q_dot)
_Q_SPEC = int(mujoco.mjtState.mjSTATE_QPOS)
_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED)


class WamReachVectorEnv(ArmsAccess, VectorEnv):
    """``num_envs`` WAM reaching arms stepped together.

    Args:
        num_envs: number of arms, >= 1.
        num_threads: threads stepping the plants, 1..256 (default 1: on the shared 2-core test machine a second
            thread was slower, with the Python loop and with the compiled batch alike: the pool's hand-off per
            step costs more than the arm steps it overlaps on a loaded machine; ``bench/env_speed.py`` prints
            both).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.DISABLED`` (or their strings).
        render_mode: as the single env (``render()`` returns one frame per arm).
        **env_kwargs: the kwargs of :class:`~wam_ofc_gym.envs.reach.WamReachEnv` (the same for every arm).

    Spaces: ``action_space`` Box (num_envs, nu) float64, N m; ``observation_space`` Box (num_envs, obs_dim)
    float64 (the single env's layout per row). ``step`` returns obs (num_envs, obs_dim), rewards
    (num_envs,) float64, terminations and truncations (num_envs,) bool and Gymnasium's vector info (per key an
    array over the arms and a ``_key`` mask).

    ``reset(seed=..., options=...)``: ``seed`` None, an int (arm i gets seed + i) or a list of num_envs ints /
    None; ``options`` None, one dict for every arm (keys ``target``, ``q0``, ``perturbations``, and Gymnasium's
    ``reset_mask``: (num_envs,) bool, which arms to reset) or a list of num_envs dicts / None, one per arm.
    Every arm's options are checked before any arm changes: a bad one raises with the arm's index.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(self, num_envs: int = 1, *, num_threads: int | None = None, autoreset_mode=AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **env_kwargs):
        self.num_envs = check_int(num_envs, "num_envs", low=1)
        if env_kwargs.get("body_quantities"):  # the batched step has no mj_rnePostConstraint pass
            raise ValueError("body_quantities=True is not offered by the batched vector env; use "
                             "gym.make_vec(id, n, vectorization_mode='sync', body_quantities=True)")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in _MODES:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in _MODES]}, got {autoreset_mode!r}")
        self.num_threads = 1 if num_threads is None else check_int(num_threads, "num_threads", low=1, high=256)
        self.envs = [WamReachEnv(render_mode=render_mode, **env_kwargs) for _ in range(self.num_envs)]
        e0 = self.envs[0]
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, autoreset_mode=mode, render_fps=e0.metadata["render_fps"])
        self.autoreset_mode = mode
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(e0.observation_space, self.num_envs)
        self.action_space = batch_space(e0.action_space, self.num_envs)
        self.frame_skip, self.horizon = e0.frame_skip, e0.horizon
        m = e0.model
        self._nq, self._nv, self._nu = m.nq, m.nv, m.nu
        self._c = e0._step_constants
        self._soft = np.asarray(self._c.soft)
        self._low, self._high = e0._ctrl_low, e0._ctrl_high
        n, fs, nx = self.num_envs, self.frame_skip, m.nq + m.nv
        self._X = np.zeros((n, fs, nx))  # the state before each plant step (the stage cost's x_k)
        self._Xf = np.zeros((n, nx))  # the state after the step
        self._ee = np.zeros((n, 3))
        self._bad = np.zeros(n, dtype=bool)
        self._obs = np.zeros((n, e0.observation_space.shape[0]))  # the arms' latest observations
        self._plain = np.zeros(n, dtype=bool)  # episode without perturbations: the batched path
        self._autoreset = np.zeros(n, dtype=bool)
        self._pool = ThreadPoolExecutor(self.num_threads - 1) if self.num_threads > 1 else None
        self._slots = [self._slot(i) for i in range(n)]
        # the compiled step of the plain arms (csrc/envstep.c), or the numpy one of _step_fast
        self._native = vector_native.NativeBatch(self) if native_step.ENABLED else None
        for i in range(n):
            self._obs[i] = self.envs[i]._obs_buffer
            self._plain[i] = self._is_plain(self.envs[i])
        self._all = np.arange(n)
        self._ones = np.ones(n, dtype=bool)

    def _is_plain(self, env) -> bool:
        """The batched step applies to the episode of ``env``: no force pulse, no obstacle, no human rendering,
        and no torque or control noise unless the step is the compiled one (which draws it per arm)."""
        if env._perturbations.force_pulses or env._obstacle_on or env.render_mode == "human":
            return False
        return self._native is not None or not (env._has_torque_noise or env._control_noise > 0)

    # ------------------------------------------------------------------ reset
    def _per_env(self, seed, options):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ValueError(f"seed as a list must have num_envs={n} entries, got {len(seed)}")
            seeds = list(seed)
        else:
            raise TypeError(f"seed must be None, an int or a list of {n} ints/None, got {type(seed).__name__}")
        mask = None
        if options is None or isinstance(options, dict):
            opts = dict(options or {})
            if "reset_mask" in opts:
                mask = opts.pop("reset_mask")
                if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
                    raise TypeError(f"options['reset_mask'] must be a numpy bool array of shape ({n},)")
                if mask.shape != (n,) or not mask.any():
                    raise ValueError(f"options['reset_mask'] must have shape ({n},) and a True entry, got {mask}")
            per = [opts or None] * n
        elif isinstance(options, (list, tuple)):
            if len(options) != n:
                raise ValueError(f"options as a list must have num_envs={n} entries (a dict or None per env), "
                                 f"got {len(options)}")
            per = list(options)
        else:
            raise TypeError(f"options must be None, a dict or a list of {n} dicts/None, got {type(options).__name__}")
        return seeds, per, np.ones(n, dtype=bool) if mask is None else mask

    def reset(self, *, seed=None, options=None):
        """Reset the arms (all, or those of ``options["reset_mask"]``); (obs (num_envs, obs_dim), info)."""
        self._check_open()
        seeds, per, mask = self._per_env(seed, options)
        for i in np.flatnonzero(mask):  # check every arm's episode before any arm changes
            env = self.envs[i]
            saved = episode.rng_snapshot(env)
            try:
                opts = checks.check_reset_options(per[i])
                seeding_env_reset(env, seeds[i])
                episode.plan_episode(env, opts)
            except (TypeError, ValueError) as err:
                raise type(err)(f"env {i}: {err}") from err
            finally:
                episode.rng_restore(env, saved)
        infos: dict = {}
        for i in np.flatnonzero(mask):
            self._reset_one(i, infos, seed=seeds[i], options=per[i])
        self._autoreset[mask] = False
        return self._obs.copy(), infos

    def _reset_one(self, i: int, infos: dict, **kwargs) -> None:
        env = self.envs[i]
        obs, info = env.reset(**kwargs)
        self._obs[i] = obs
        self._plain[i] = self._is_plain(env)
        self._slots[i] = self._slot(i)
        if self._native is not None:
            self._native.episode(i, env)
        self._add_info(infos, info, i)

    # ------------------------------------------------------------------ step
    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf":
            raise TypeError(f"actions must be real numbers (joint torques, N m), got dtype {a.dtype}")
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape} (num_envs, nu) of joint torques, "
                             f"N m, got {a.shape}")
        a = a.astype(np.float64, copy=False)
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ValueError(f"actions of env {i} contain NaN or inf: {a[i].tolist()}")
        return np.minimum(np.maximum(a, self._low), self._high)

    def _slot(self, i: int) -> tuple:
        """Arm i's objects for :meth:`_plant` (refreshed at each reset: a new task may bring a new cost)."""
        env = self.envs[i]
        cd = env.cost.data
        mujoco.mj_getState(env.model, env.data, self._Xf[i], _X_SPEC)  # the state now: x_0 of the next step
        return (env.model, env.data, [self._X[i, j] for j in range(1, self.frame_skip)], self._Xf[i],
                self._Xf[i, : self._nq], cd, cd.site_xpos[env.cost.site_id], env._warning_counts, env._mj_messages)

    def _plant(self, idx) -> None:
        """Plant steps of the arms ``idx`` (on one thread): record x_k, step, forward kinematics of the result."""
        ee, bad, slots = self._ee, self._bad, self._slots
        step, get, setstate, kin = mujoco.mj_step, mujoco.mj_getState, mujoco.mj_setState, mujoco.mj_kinematics
        x_spec, q_spec = _X_SPEC, _Q_SPEC
        w0, w1, w2, w3 = _W
        local = mjlog.local
        previous = getattr(local, "sink", None)
        try:
            for i in idx:
                m, d, rows, xf, xq, cd, site, c, messages = slots[i]
                local.sink = messages
                step(m, d)  # x_0 was copied from the previous step's result
                for row in rows:
                    get(m, d, row, x_spec)
                    step(m, d)
                get(m, d, xf, x_spec)
                setstate(m, cd, xq, q_spec)
                kin(m, cd)
                ee[i] = site
                bad[i] = bool(c[w0] or c[w1] or c[w2] or c[w3])
        finally:
            local.sink = previous

    def step(self, actions):
        """Step every arm with its row of ``actions`` (num_envs, nu), N m; Gymnasium's batched 5-tuple."""
        self._check_open()
        u_all = self._check_actions(actions)
        n, envs = self.num_envs, self.envs
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            i = int(np.flatnonzero(self._autoreset)[0])
            raise RuntimeError(f"env {i}: its episode has ended and autoreset_mode is DISABLED: call reset()")
        infos: dict = {}
        rewards = np.zeros(n)
        terms = np.zeros(n, dtype=bool)
        resetting = self._autoreset.copy()
        common = self._plain.all() and not resetting.any()  # every arm plain, none resetting
        fast = self._all if common else np.flatnonzero(self._plain & ~resetting)
        if len(fast) and self._native is not None:
            self._native.step(self, fast, u_all, rewards, terms, infos)
        elif len(fast):
            self._step_fast(fast, u_all, rewards, terms, infos)
        if not common:
            for i in np.flatnonzero(~self._plain & ~resetting).tolist():
                self._obs[i], rewards[i], terms[i], _, info = envs[i].step(u_all[i])
                self._add_info(infos, info, i)
            for i in np.flatnonzero(resetting):
                self._reset_one(i, infos)
        self._autoreset = terms.copy()
        return self._obs.copy(), rewards, terms, np.zeros(n, dtype=bool), infos

    def _step_fast(self, idx: np.ndarray, u_all, rewards, terms, infos) -> None:
        envs, fs, nq, c = self.envs, self.frame_skip, self._nq, self._c
        n = self.num_envs
        sel = slice(None) if len(idx) == n else idx  # every arm (the common case): views, not copies
        U = u_all[sel]
        self._X[sel, 0] = self._Xf[sel]
        for i, u in zip(idx, U):
            envs[i].data.ctrl[:] = u
        ilist = idx.tolist()
        chunks = [ilist[t::self.num_threads] for t in range(min(self.num_threads, len(ilist)))]
        futures = [self._pool.submit(self._plant, ch) for ch in chunks[1:]] if self._pool else []
        self._plant(chunks[0])
        for f in futures:
            f.result()
        X = self._X[sel]
        fenvs = [envs[i] for i in ilist]
        st = np.array([(e._k, e._energy_abs, e._energy_sq, e._total_cost) for e in fenvs])
        k0 = st[:, 0].astype(np.int64)
        # stage cost of every plant step (stepping._step's operations, batched)
        E = X - np.minimum(np.maximum(X, c.lo), c.hi)
        Eq, Ed, Xd = E[..., :nq].copy(), E[..., nq:].copy(), X[..., nq:].copy()
        jp = c.c_pb * np.vecdot(Eq, Eq)
        vp = c.c_vb * np.vecdot(Ed, Ed)
        sp = self._soft[k0[:, None] + np.arange(fs)] * np.vecdot(Xd, Xd)
        abs_u = np.abs(U).sum(axis=1)
        sq_u = np.vecdot(U, U)
        e_u = c.c_e * sq_u
        nb = len(ilist)
        energy = joint = vel = soft = np.zeros(nb)
        tot_abs, tot_sq = st[:, 1], st[:, 2]
        dt = envs[0].model.opt.timestep
        for j in range(fs):
            energy = energy + e_u
            joint = joint + jp[:, j]
            vel = vel + vp[:, j]
            soft = soft + sp[:, j]
            tot_abs = tot_abs + abs_u
            tot_sq = tot_sq + sq_u * dt
        k1 = k0 + fs
        e0 = envs[0]
        obs = self._obs[idx]
        Xf = self._Xf[sel]
        obs[:, e0._sl_q] = Xf[:, :nq]
        obs[:, e0._sl_qd] = Xf[:, nq:]
        obs[:, -1] = k1 / self.horizon
        ok = ~self._bad[sel] & ((np.vecdot(obs, obs) <= e0._obs_r2) | (np.vecdot(obs, obs * e0._obs_weights) <= 1.0))
        position, velocity, orientation = np.zeros(nb), np.zeros(nb), np.zeros(nb)
        diverged = np.zeros(nb, dtype=bool)
        for r in ([] if ok.all() else np.flatnonzero(~ok).tolist()):  # rare: the single env's divergence test
            env = fenvs[r]
            env._diverged = checks.divergence_reason(env.model, env.data, obs[r], env._obs_bound, env.obs_slices,
                                                     env._mj_messages)
            diverged[r] = env._diverged is not None
        terminated = (k1 >= self.horizon) | diverged
        for r in np.flatnonzero(terminated & ~diverged).tolist():  # once per episode: the terminal cost
            t = fenvs[r].cost.terminal_terms(Xf[r].copy())
            position[r], velocity[r], orientation[r] = t["position"], t["velocity"], t["orientation"]
            joint[r] += t["joint_limit"]
            vel[r] += t["velocity_limit"]
            soft[r] += t["soft_start_stop"]
        terms_ = (-energy, -joint, -vel, -soft, -position, -velocity, -orientation)
        reward = 0.0 + terms_[0]  # left to right from 0.0, as stepping._step
        for t in terms_[1:]:
            reward = reward + t
        rewards[idx] = reward
        terms[idx] = terminated
        self._obs[idx] = obs
        for env, k, ea, es, tc, rw in zip(fenvs, k1.tolist(), tot_abs.tolist(), tot_sq.tolist(), st[:, 3].tolist(),
                                          reward.tolist()):
            env._k, env._energy_abs, env._energy_sq, env._total_cost = k, ea, es, tc - rw
            if env._mj_messages and env._diverged is None:  # a message that was not a divergence: pass it on
                mjlog.forward(env._mj_messages)
        tpos = obs[:, e0.obs_slices["target_pos"]].copy()
        ee = self._ee[idx]  # a copy: the info keeps it
        diff = ee - tpos
        dist = np.sqrt(np.vecdot(diff, diff))
        values = {
            "reward_energy": terms_[0], "reward_joint_limit": terms_[1], "reward_velocity_limit": terms_[2],
            "reward_soft_start_stop": terms_[3], "reward_position": terms_[4], "reward_velocity": terms_[5],
            "reward_orientation": terms_[6], "ee_pos": ee, "target_pos": tpos, "distance": dist,
            "torque": U, "step_index": k1, "contact_force": np.zeros(nb), "diverged": diverged,
        }
        self._put_info(infos, values, idx)
        for r in (np.flatnonzero(terminated).tolist() if terminated.any() else []):
            info = {"distance": float(dist[r])}
            stepping.end_of_episode(fenvs[r], info, bool(diverged[r]), stacklevel=3)
            del info["distance"]
            self._add_info(infos, info, ilist[r])

    def _put_info(self, infos: dict, values: dict, idx: np.ndarray) -> None:
        """Gymnasium's vector info of the arms ``idx`` from per-key arrays over them (``values``)."""
        n = self.num_envs
        if len(idx) == n:  # every arm: the arrays are the info
            for key, v in values.items():
                infos[key] = v
                infos["_" + key] = self._ones.copy()
        else:
            mask = np.zeros(n, dtype=bool)
            mask[idx] = True
            for key, v in values.items():
                arr = np.zeros((n,) + v.shape[1:], dtype=v.dtype)
                arr[idx] = v
                infos[key], infos["_" + key] = arr, mask.copy()

    # ------------------------------------------------------------------ rendering, closing
    def render(self):
        """One frame per arm (a tuple), as ``SyncVectorEnv``; ``None`` entries without a render mode."""
        self._check_open()
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs) -> None:
        """Close every arm and stop the thread pool."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        for env in self.envs:
            env.close()


def seeding_env_reset(env, seed) -> None:
    """Seed ``env``'s generator as ``Env.reset(seed=...)`` does (nothing for ``None``)."""
    from gymnasium import Env

    Env.reset(env, seed=seed)
