"""Wrappers that turn a WAM reaching env into an RL training env, and the metadata to undo them.

The RL agent trains on exactly the env's reward, -(the paper's cost, eqs. 3, 12-15); the wrappers only
change the units the agent works in:

* :class:`GravityCompensatedAction` (optional): the agent's torque is added to the gravity compensation
  g(q) at the decision step, so that the zero action holds the arm still. The env still applies, clips and
  costs the *full* torque g(q) + a (N m), so the cost is unchanged.
* :class:`TorqueLimit` (optional): narrows the agent's torque box to +-``torque_limit`` N m, one number for
  every joint or one per joint (never wider than the actuator's ``ctrlrange``). A units choice that sets the
  size of the agent's exploration noise; ILQG's plans stay within ~11 N m of g(q) on the 4-DoF targets, so
  15 N m loses nothing there.
* gymnasium's ``RescaleAction`` maps the agent's [-1, 1]^nu (float32) onto the torque box (N m), as SB3's
  ``check_env`` asks.
* :class:`~wam_ofc_gym.shaping.PotentialShaping` (optional, learning only; :mod:`wam_ofc_gym.shaping`): adds
  F = Phi(s') - Phi(s) with the potential Phi(s) = -(terminal cost of eq. 3 at s) and Phi = 0 at the end of
  the episode. The shaped return of an episode is the raw return minus Phi(s_0), which no action can change,
  so with an undiscounted learner (gamma = 1) the optimal policy is exactly the one of the paper's cost (Ng,
  Harada & Russell 1999). It turns the terminal-only accuracy cost into a dense signal. Like the scaling it
  sits outside ``Monitor``. The other potentials (``"ramp"``, ``"hold"``) are described at
  :func:`~wam_ofc_gym.shaping.shaping_potential`.
* :class:`ScaleReward` multiplies the reward by a constant for learning only (the cost of doing nothing is
  ~2.7e4, of a good reach a few hundred). It sits *outside* SB3's ``Monitor``, so the episode returns that
  ``Monitor``/``EvalCallback`` report are the raw -(cost).

The observation stays the env's float64 ``Box(-inf, inf)``: SB3's ``check_env`` does not warn about it
(SB3 casts to float32 inside the policy).

Stack built by :func:`make_rl_env`, innermost first::

    WamReachEnv(frame_skip) -> [GravityCompensatedAction] -> [TorqueLimit] -> RescaleAction(-1, 1)
        -> [Monitor] -> [PotentialShaping] -> [ScaleReward]

:class:`RLEnvSpec` records these choices; it is saved as a JSON sidecar beside a trained model so that
:class:`~wam_ofc_gym.policies.sb3.SB3Policy` can rebuild the same env and undo the wrappers.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.wrappers import RescaleAction

from .fileio import atomic_write_text
from .model import gravity_compensation
from .shaping import (  # noqa: F401 (re-exported: the shaping lived in this module)
    RAMP_POWER, SHAPING, PotentialShaping, hold_energy_to_go, shaping_potential)

#: Version of the sidecar format written by :meth:`RLEnvSpec.save`.
SPEC_VERSION = 2

#: Sidecar versions :meth:`RLEnvSpec.load` reads (version 1 had no torque_limit / shaping fields).
READABLE_VERSIONS = (1, 2)

#: File name of the directory-wide sidecar (one per run directory and its checkpoints).
DIR_SIDECAR = "rl_spec.json"


class GravityCompensatedAction(gym.ActionWrapper):
    """Add the gravity compensation g(q) to the agent's torque: applied torque = clip(a + g(q_k)) N m.

    ``q_k`` is the posture at the decision step (the torque is then held for the env's ``frame_skip`` plant
    steps, like any action). The action space is the env's torque box (N m); the agent's torque ``a`` is
    relative to g(q). The raw env clips the sum to its ``ctrlrange``, and the reward and the energy metrics
    count that full applied torque, so the task and its cost are unchanged.

    The wrapper keeps its own ``MjData`` for g(q) and never touches the env's.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise ValueError(f"GravityCompensatedAction needs a Box action space, got {env.action_space}")
        self._model = env.unwrapped.model
        self._scratch = mujoco.MjData(self._model)

    def action(self, action):
        """(nu,) agent torque relative to g(q), N m -> (nu,) torque for the env, N m (unclipped)."""
        q = self.env.unwrapped.data.qpos
        return np.asarray(action, dtype=np.float64) + gravity_compensation(self._model, q, self._scratch)


def check_torque_limit(limit, name: str = "torque_limit"):
    """``limit`` checked: ``None``, a finite number > 0 (N m, every joint) or a non-empty list of them (one per
    joint, N m); returns it as ``None``, a float or a list of floats (JSON-ready).

    Raises:
        TypeError / ValueError: anything else, naming ``name`` and the allowed range.
    """
    from .config import check_array, check_float

    if limit is None:
        return None
    if isinstance(limit, (list, tuple, np.ndarray)):
        arr = check_array(limit, name, low=0.0, low_open=True, unit="N m")
        if arr.ndim != 1 or arr.size == 0:
            raise ValueError(f"{name} must be a number or a flat list of one number > 0 per joint (N m), got {limit!r}")
        return [float(v) for v in arr]
    return check_float(limit, name, low=0.0, low_open=True, unit="N m")


def limited_box(low, high, limit) -> tuple[np.ndarray, np.ndarray]:
    """The torque box [max(low, -limit), min(high, limit)] (N m, float64); ``limit``: ``None`` ([low, high]), a
    number (every joint) or a (nu,) sequence (per joint), N m, as :func:`check_torque_limit` accepts.

    Raises:
        ValueError: a per-joint ``limit`` whose length is not the box's nu.
    """
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    limit = check_torque_limit(limit)
    if limit is None:
        return low.copy(), high.copy()
    lim = np.asarray(limit, dtype=np.float64)
    if lim.ndim == 1 and lim.shape != low.shape:
        raise ValueError(f"torque_limit has {lim.size} per-joint values but the env has {low.size} joints (N m)")
    return np.maximum(low, -lim), np.minimum(high, lim)


class TorqueLimit(gym.ActionWrapper):
    """Narrow the action box to [-min(limit, -low), min(limit, high)] N m per joint; actions are clipped to it.

    Args:
        env: an env with a Box torque action space (N m), e.g. the raw env or :class:`GravityCompensatedAction`.
        limit: > 0, the largest torque magnitude the agent may ask for, N m (relative to g(q) when wrapped
            around :class:`GravityCompensatedAction`): one number for every joint or a (nu,) list, one per joint
            (a box sized to each joint's torques, e.g. the light wrist of the 7-DoF arm).
    """

    def __init__(self, env: gym.Env, limit):
        super().__init__(env)
        box = env.action_space
        self._low, self._high = limited_box(box.low, box.high, limit)
        self.action_space = gym.spaces.Box(self._low.astype(box.dtype), self._high.astype(box.dtype), dtype=box.dtype)

    def action(self, action):
        """(nu,) torque, N m -> the same, clipped to the narrowed box."""
        return np.clip(np.asarray(action, dtype=np.float64), self._low, self._high)


class ScaleReward(gym.RewardWrapper):
    """Multiply the reward by a constant ``scale`` > 0 (for learning only; ``info`` is unchanged)."""

    def __init__(self, env: gym.Env, scale: float):
        super().__init__(env)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"reward scale must be finite and > 0, got {scale!r}")
        self.scale = float(scale)

    def reward(self, reward):
        """Scaled reward (dimensionless)."""
        return self.scale * reward


@dataclass
class RLEnvSpec:
    """How the env a model was trained on is built; saved as a JSON sidecar beside the model.

    Attributes:
        env_id: registered env id, e.g. ``"WamReach4-v0"``.
        frame_skip: plant steps of 2 ms per agent decision.
        gravity_compensated: the agent's action is relative to g(q) (:class:`GravityCompensatedAction`).
        reward_scale: factor applied to the reward during training (the evaluation uses the raw cost).
        obs_dim: size of the observation vector.
        act_dim: number of actions (joint torques).
        algo: SB3 algorithm name (``"sac"``, ``"ppo"``), used to pick the class at load time.
        env_kwargs: other kwargs passed to ``gym.make`` (e.g. ``{"target": "random"}`` for training).
        torque_limit: the agent's torque box, +-N m (:class:`TorqueLimit`): one number for every joint or a
            list of one per joint; ``None``: the actuators' ``ctrlrange``.
        shaping: potential-based shaping used in training (:class:`PotentialShaping`), one of
            :data:`SHAPING`; it never changes how the trained agent acts.
    """

    env_id: str
    frame_skip: int = 1
    gravity_compensated: bool = False
    reward_scale: float = 1.0
    obs_dim: int | None = None
    act_dim: int | None = None
    algo: str = "sac"
    env_kwargs: dict = field(default_factory=dict)
    torque_limit: float | list[float] | None = None
    shaping: str = "none"

    def __post_init__(self):
        from . import ENV_IDS
        from .config import check_bool, check_float, check_int

        if not isinstance(self.env_id, str) or self.env_id not in gym.registry:
            raise ValueError(f"env_id must be a registered env id (the WAM ones: {sorted(ENV_IDS)}), got {self.env_id!r}")
        check_int(self.frame_skip, "frame_skip", low=1, unit="plant steps of 2 ms")
        check_bool(self.gravity_compensated, "gravity_compensated")
        check_float(self.reward_scale, "reward_scale", low=0.0, low_open=True)
        for name in ("obs_dim", "act_dim"):
            if getattr(self, name) is not None:
                check_int(getattr(self, name), name, low=1)
        from .policies.sb3 import ALGOS

        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        if not isinstance(self.env_kwargs, dict) or not all(isinstance(k, str) for k in self.env_kwargs):
            raise TypeError(f"env_kwargs must be a dict of gym.make keyword arguments, got {self.env_kwargs!r}")
        self.torque_limit = check_torque_limit(self.torque_limit)
        if self.shaping not in SHAPING:
            raise ValueError(f"shaping must be one of {list(SHAPING)}, got {self.shaping!r}")
        for key in ("frame_skip", "env_id"):
            if key in self.env_kwargs:
                raise ValueError(f"env_kwargs must not contain {key!r}; it is a field of RLEnvSpec")

    @classmethod
    def from_dict(cls, data, *, where: str) -> "RLEnvSpec":
        """An :class:`RLEnvSpec` from a mapping of its fields; every problem is a ``ValueError`` naming ``where``."""
        if not isinstance(data, dict):
            raise ValueError(f"{where} must be a mapping of RLEnvSpec fields, got {type(data).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{where} has unknown keys {sorted(map(str, unknown))}; allowed: {sorted(known)}")
        if "env_id" not in data:
            raise ValueError(f"{where} lacks the env_id")
        try:
            return cls(**data)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from None

    @staticmethod
    def sidecar_path(model_path: str | Path) -> Path:
        """The JSON sidecar of a model file: ``agent.zip`` -> ``agent.json``; if that does not exist, the
        directory's shared ``rl_spec.json`` (:data:`DIR_SIDECAR`, used for checkpoints and best models)."""
        p = Path(model_path)
        own = p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json")
        shared = p.parent / DIR_SIDECAR
        return own if own.exists() or not shared.exists() else shared

    def write(self, path: str | Path) -> Path:
        """Write this spec as JSON to exactly ``path``; returns it."""
        return atomic_write_text(path, json.dumps({"version": SPEC_VERSION, **asdict(self)}, indent=2) + "\n")

    def save(self, model_path: str | Path) -> Path:
        """Write the sidecar of ``model_path`` (``agent.zip`` -> ``agent.json``); returns its path."""
        p = Path(model_path)
        return self.write(p.with_suffix(".json") if p.suffix == ".zip" else p.with_name(p.name + ".json"))

    @classmethod
    def load(cls, model_path: str | Path) -> "RLEnvSpec":
        """Read the sidecar of ``model_path`` (see :meth:`sidecar_path`).

        Raises:
            ValueError: no sidecar, or one of an unknown version or with unknown keys.
        """
        path = cls.sidecar_path(model_path)
        if not path.is_file():
            raise ValueError(f"no metadata sidecar {path} beside the model {model_path} (written by train/*.py)")
        if path.stat().st_size > 1 << 20:
            raise ValueError(f"sidecar {path} is {path.stat().st_size} bytes; a sidecar is a small JSON file")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"sidecar {path} is not JSON ({e})") from None
        if not isinstance(data, dict):
            raise ValueError(f"sidecar {path} must hold a JSON object, got {type(data).__name__}")
        data = dict(data)
        version = data.pop("version", None)
        if version not in READABLE_VERSIONS:
            raise ValueError(f"sidecar {path} has version {version!r}; this code reads versions {list(READABLE_VERSIONS)}")
        return cls.from_dict(data, where=f"sidecar {path}")

    def agent_box(self, env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
        """(low, high), each (nu,) N m: the torque box that the agent's [-1, 1] maps onto for ``env`` (the
        raw env's torque box narrowed by :attr:`torque_limit`; relative to g(q) if gravity-compensated)."""
        box = env.unwrapped.action_space
        return limited_box(box.low, box.high, self.torque_limit)

    def make_env(self, *, monitor: bool = False, scale_reward: bool = False, **overrides) -> gym.Env:
        """The wrapped env of this spec (see :func:`make_rl_env`); ``overrides`` update ``env_kwargs``.

        ``scale_reward=True`` builds the training reward (shaping and scaling); otherwise the reward is raw.
        """
        return make_rl_env(
            self.env_id, frame_skip=self.frame_skip, gravity_compensated=self.gravity_compensated,
            torque_limit=self.torque_limit, shaping=self.shaping if scale_reward else "none",
            reward_scale=self.reward_scale if scale_reward else None, monitor=monitor,
            **{**self.env_kwargs, **overrides},
        )


def make_rl_env(
    env_id: str,
    *,
    frame_skip: int = 10,
    gravity_compensated: bool = False,
    torque_limit: float | list[float] | None = None,
    shaping: str = "none",
    reward_scale: float | None = None,
    monitor: bool = True,
    **env_kwargs,
) -> gym.Env:
    """Build the RL stack
    ``env -> [gravity] -> [TorqueLimit] -> RescaleAction(-1, 1) -> [Monitor] -> [PotentialShaping] -> [ScaleReward]``.

    Args:
        env_id: a registered WAM env id.
        frame_skip: plant steps (2 ms) per agent decision; must divide the env's horizon.
        gravity_compensated: wrap with :class:`GravityCompensatedAction`.
        torque_limit: wrap with :class:`TorqueLimit` (N m, one number or one per joint; ``None``: the full
            ``ctrlrange``).
        shaping: one of :data:`SHAPING`; not ``"none"``: wrap with :class:`PotentialShaping`.
        reward_scale: wrap with :class:`ScaleReward` (``None``: raw reward).
        monitor: wrap with SB3's ``Monitor`` (inside the scaling, so it logs the raw -(cost)); needs
            stable-baselines3.
        **env_kwargs: passed to ``gym.make`` (``target="random"`` for goal-conditioned training).

    Returns:
        The wrapped env; its action space is ``Box(-1, 1, (nu,), float32)``.
    """
    import wam_ofc_gym  # noqa: F401  (registers the ids)

    env = gym.make(env_id, frame_skip=frame_skip, **env_kwargs)
    if shaping not in SHAPING:
        raise ValueError(f"shaping must be one of {list(SHAPING)}, got {shaping!r}")
    if gravity_compensated:
        env = GravityCompensatedAction(env)
    if torque_limit is not None:
        env = TorqueLimit(env, torque_limit)
    n = env.action_space.shape[0]
    env = RescaleAction(env, np.full(n, -1.0), np.full(n, 1.0))
    # the agent's box is float32 (SB3's recommendation); the map onto the float64 torque box stays float64
    env.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env, info_keywords=("total_cost", "target_error", "energy_abs"))
    if shaping != "none":
        env = PotentialShaping(env, shaping)
    if reward_scale is not None:
        env = ScaleReward(env, reward_scale)
    return env


def unscale_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map an agent action in [-1, 1]^nu to the torque box [low, high] (N m), as ``RescaleAction`` does.

    Args:
        action: (nu,) agent action (clipped to [-1, 1] first, as SB3's ``predict`` already does).
        low, high: (nu,) bounds of the wrapped env's action space, N m.

    Returns:
        (nu,) torque, N m.
    """
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    return low + (high - low) * (a + 1.0) / 2.0
