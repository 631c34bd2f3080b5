"""A Stable-Baselines3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (issue 10): SB3 agents on the batched
:class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` (needs the ``[rl]`` extra).

SB3's conventions differ from Gymnasium 1.x's: an arm that ends is reset *in the same step* (the returned
observation is the new episode's, ``info["terminal_observation"]`` holds the last one), ``dones`` merges
terminated and truncated (``info["TimeLimit.truncated"]``), and infos are a list of per-arm dicts. The adapter
resets the ended arms with ``reset(options={"reset_mask": ...})``, so on a NEXT_STEP vector env it gives, for
the same seeds, the numbers of SB3's ``DummyVecEnv`` over single envs (``tests/test_sb3_vec.py``).

:class:`Sb3RLVecEnv` / :func:`make_rl_vec_env` add the training wrappers of
:func:`wam_ofc_gym.wrappers.make_rl_env` (batched over the arms): what ``train/`` trains on by default.
"""

from __future__ import annotations

import mujoco
import numpy as np
from stable_baselines3.common.vec_env import VecEnv


class Sb3VecEnv(VecEnv):
    """SB3 view of ``venv`` (a Gymnasium ``VectorEnv`` accepting ``options={"reset_mask": (num_envs,) bool}``).

    Observations (num_envs, obs_dim) and actions (num_envs, nu) are the vector env's; rewards (num_envs,)
    float64, dones (num_envs,) bool; infos: a list of num_envs dicts (each info key the arm has).
    """

    def __init__(self, venv):
        if not hasattr(venv, "single_observation_space"):
            raise TypeError(f"venv must be a gymnasium.vector.VectorEnv, got {type(venv).__name__}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self.render_mode = venv.render_mode

    @staticmethod
    def _split(infos: dict, n: int) -> list[dict]:
        """Gymnasium's vector info (arrays with ``_key`` masks) as one dict per arm (Python scalars)."""
        out = [{} for _ in range(n)]
        for key, arr in infos.items():
            if key.startswith("_"):
                continue
            mask = infos.get("_" + key)
            arms = range(n) if mask is None or mask.all() else np.flatnonzero(mask).tolist()
            if isinstance(arr, np.ndarray) and arr.dtype != object:  # numbers: one conversion per key
                values = arr.tolist() if arr.ndim == 1 else list(arr.copy())  # scalars, or rows of one copy
                for i in arms:
                    out[i][key] = values[i]
                continue
            for i in arms:
                v = arr[i]
                out[i][key] = v.copy() if isinstance(v, np.ndarray) else (v.item() if isinstance(v, np.generic) else v)
        return out

    def reset(self):
        """Reset every arm (with the seeds of :meth:`seed` and the options of ``set_options``, once)."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        opts = self._options if any(self._options) else None
        obs, infos = self.venv.reset(seed=seeds, options=[o or None for o in opts] if opts else None)
        self.reset_infos = self._split(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, term, trunc, infos = self.venv.step(self._actions)
        dones = term | trunc
        per = self._split(infos, self.num_envs)
        for i in range(self.num_envs):
            per[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        if dones.any():
            new_obs, reset_infos = self.venv.reset(options={"reset_mask": dones.copy()})
            reset_per = self._split(reset_infos, self.num_envs)
            for i in np.flatnonzero(dones).tolist():
                per[i]["terminal_observation"] = obs[i].copy()
                obs[i] = new_obs[i]
                self.reset_infos[i] = reset_per[i]
        return obs, rewards.astype(np.float32), dones, per

    def close(self) -> None:
        self.venv.close()

    def _arms(self, indices):
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.venv.envs[i], attr_name) for i in self._arms(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        raise NotImplementedError("the arms' attributes are the vector env's; set them through it")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        return [getattr(self.venv.envs[i], method_name)(*args, **kwargs) for i in self._arms(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False for _ in self._arms(indices)]

    def get_images(self):
        return list(self.venv.render())


class Sb3RLVecEnv(Sb3VecEnv):
    """The RL training stack of :func:`wam_ofc_gym.wrappers.make_rl_env` over a native vector env, as one SB3
    ``VecEnv``: for the same seeds, the numbers of SB3's ``DummyVecEnv`` over ``spec.make_env`` envs
    (``tests/test_sb3_vec.py``), with the arms stepped together by the vector env.

    Per arm, outermost first, the stack is ``[ScaleReward] -> [PotentialShaping] -> Monitor -> RescaleAction
    -> [TorqueLimit] -> [GravityCompensatedAction] -> env``; here the action maps run batched over the arms
    (the same element-wise operations), g(q) and the potential per arm with the wrappers' own functions, and
    the monitor keeps SB3 ``Monitor``'s per-arm float64 sums (``info["episode"]`` with ``r``, ``l``, ``t``
    and ``total_cost``, ``target_error``, ``energy_abs``).

    Args:
        venv: a :class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` (``gym.make_vec(..., "vector_entry_point")``).
        spec: the :class:`~wam_ofc_gym.wrappers.RLEnvSpec` (gravity, torque limit, shaping, reward scale).
        scale_reward: apply ``spec.shaping`` and ``spec.reward_scale`` (training); False: raw reward.
        monitor: add Monitor's ``info["episode"]`` at episode ends.
    """

    INFO_KEYWORDS = ("total_cost", "target_error", "energy_abs")

    def __init__(self, venv, spec, *, scale_reward: bool = True, monitor: bool = True):
        import time

        from gymnasium import spaces
        from gymnasium.wrappers.utils import rescale_box

        from .wrappers import limited_box

        super().__init__(venv)
        box = venv.single_action_space
        self._limit = None
        if spec.torque_limit is not None:
            low, high = limited_box(box.low, box.high, spec.torque_limit)
            self._limit = (low, high)
            box = spaces.Box(low.astype(box.dtype), high.astype(box.dtype), dtype=box.dtype)
        nu = box.shape[0]
        _, _, self._to_torque = rescale_box(box, np.full(nu, -1.0), np.full(nu, 1.0))  # as RescaleAction
        self.action_space = spaces.Box(-1.0, 1.0, (nu,), np.float32)
        self._gravity = bool(spec.gravity_compensated)
        self._shaping = spec.shaping if scale_reward and spec.shaping != "none" else None
        # one scratch MjData per arm for g(q): GravityCompensatedAction's and shaping "hold"'s (never at once)
        self._scratch = ([mujoco.MjData(e.model) for e in venv.envs] if self._gravity or self._shaping == "hold"
                         else [None] * self.num_envs)
        self._scale = float(spec.reward_scale) if scale_reward else None
        self._monitor = monitor
        self._clock = time.time
        self._t_start = time.time()
        self._rewards = [[] for _ in range(self.num_envs)]
        self._phi = np.zeros(self.num_envs)
        self.shaping_weight = 1.0
        self._w = np.ones(self.num_envs)  # each episode's weight on the shaping, fixed at its start

    def set_shaping_weight(self, weight: float) -> None:
        """Weight in [0, 1] on the potential difference for episodes that start from now on (as
        :meth:`~wam_ofc_gym.shaping.PotentialShaping.set_shaping_weight`)."""
        from .config import check_float

        self.shaping_weight = check_float(weight, "shaping weight", low=0.0, high=1.0)

    def _potential(self, i: int) -> float:
        """PotentialShaping.potential of arm i."""
        from .shaping import shaping_potential

        return shaping_potential(self.venv.envs[i], self._shaping, self._scratch[i])

    def _started(self, arms) -> None:
        for i in arms:
            self._rewards[i] = []
            if self._shaping is not None:
                self._phi[i] = self._potential(i)
                self._w[i] = self.shaping_weight

    def reset(self):
        obs = super().reset()
        self._started(range(self.num_envs))
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        from .model import gravity_compensation

        a = self._to_torque(actions)  # RescaleAction
        if self._limit is not None:  # TorqueLimit
            a = np.clip(np.asarray(a, dtype=np.float64), *self._limit)
        if self._gravity:  # GravityCompensatedAction, with the arm's posture at the decision step
            g = np.stack([gravity_compensation(e.model, e.data.qpos, s) for e, s in zip(self.venv.envs, self._scratch)])
            a = np.asarray(a, dtype=np.float64) + g
        self._actions = a

    def step_wait(self):
        obs, raw, term, trunc, infos = self.venv.step(self._actions)
        dones = term | trunc
        per = self._split(infos, self.num_envs)
        rewards = np.empty(self.num_envs)
        for i, r in enumerate(raw.tolist()):
            info = per[i]
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            self._rewards[i].append(r)
            if self._monitor and dones[i]:  # SB3 Monitor
                ep_rew = sum(self._rewards[i])
                ep = {"r": round(ep_rew, 6), "l": len(self._rewards[i]), "t": round(self._clock() - self._t_start, 6)}
                for key in self.INFO_KEYWORDS:
                    ep[key] = info[key]
                info["episode"] = ep
            if self._shaping is not None:  # PotentialShaping
                phi = 0.0 if term[i] else self._potential(i)
                bonus = phi - self._phi[i].item()
                bonus = self._w[i].item() * bonus  # 1.0 * x is x bit for bit
                self._phi[i] = phi
                info["reward_shaping"] = bonus
                r = r + bonus
            if self._scale is not None:  # ScaleReward
                r = self._scale * r
            rewards[i] = r
        if dones.any():
            new_obs, reset_infos = self.venv.reset(options={"reset_mask": dones.copy()})
            reset_per = self._split(reset_infos, self.num_envs)
            ended = np.flatnonzero(dones).tolist()
            for i in ended:
                per[i]["terminal_observation"] = obs[i].copy()
                obs[i] = new_obs[i]
                self.reset_infos[i] = reset_per[i]
            self._started(ended)
        return obs, rewards.astype(np.float32), dones, per


def make_rl_vec_env(spec, n_envs: int, *, scale_reward: bool = True, monitor: bool = True, num_threads=None,
                    **overrides) -> Sb3RLVecEnv:
    """:class:`Sb3RLVecEnv` of ``n_envs`` arms of ``spec`` (an :class:`~wam_ofc_gym.wrappers.RLEnvSpec`):
    the native vector env of ``spec.env_id`` with ``spec.frame_skip`` and ``spec.env_kwargs`` (``overrides``
    on top), wrapped like ``spec.make_env(monitor, scale_reward)``."""
    import gymnasium as gym

    from . import ENV_IDS

    if spec.env_id not in ENV_IDS:
        raise ValueError(f"spec.env_id must be one of {list(ENV_IDS)}, got {spec.env_id!r}")
    venv = gym.make_vec(spec.env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        frame_skip=spec.frame_skip, num_threads=num_threads, **{**spec.env_kwargs, **overrides})
    return Sb3RLVecEnv(venv, spec, scale_reward=scale_reward, monitor=monitor)
