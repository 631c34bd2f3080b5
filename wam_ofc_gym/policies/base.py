"""The one controller interface of wam-ofc-gym: ``reset(obs, info)`` then ``act(obs)`` every env step.

Every controller (ILQG, the minimum-jerk baselines, a trained SB3 agent) implements :class:`Policy`, so
that :func:`wam_ofc_gym.rollout.run_episode`, the CLI and SB3's ``evaluate_policy`` (through
:meth:`PolicyBase.predict`) drive them all the same way. Actions are joint torques in N m (the raw env's
action space, not rescaled).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A controller for the WAM reaching envs.

    ``reset(obs, info)`` is called after ``env.reset`` (``info`` may be ``None`` or empty: a policy must
    then work from the observation alone); ``act(obs)`` returns the (nu,) torque in N m for the current
    step, reading the time index from the observation's ``phase``.
    """

    def reset(self, obs: np.ndarray, info: dict | None = None) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ObsLayout:
    """How to read a WAM env observation (from the unwrapped env's ``obs_slices`` and ``horizon``).

    Attributes:
        slices: name -> slice into the observation vector (``qpos``, ``qvel``, ``target_pos``,
            ``target_rot``, ``phase``).
        horizon: K, the episode length in 2 ms steps.
        nq: number of joint angles.
    """

    slices: dict
    horizon: int
    nq: int

    @classmethod
    def from_env(cls, env) -> "ObsLayout":
        """Layout of ``env`` (wrapped or not)."""
        u = env.unwrapped
        return cls(slices=dict(u.obs_slices), horizon=int(u.horizon), nq=int(u.model.nq))

    def state(self, obs: np.ndarray) -> np.ndarray:
        """(nx,) x = (q rad, q_dot rad/s) from an observation."""
        return np.concatenate([obs[self.slices["qpos"]], obs[self.slices["qvel"]]])

    def step_index(self, obs: np.ndarray) -> int:
        """k, the number of 2 ms steps elapsed, from the observation's phase k / K."""
        return int(round(float(obs[self.slices["phase"]][0]) * self.horizon))

    def target_pos(self, obs: np.ndarray) -> np.ndarray:
        """(3,) target position, m."""
        return np.asarray(obs[self.slices["target_pos"]], dtype=float)

    def target_rot(self, obs: np.ndarray) -> np.ndarray | None:
        """(3, 3) target rotation, or ``None`` for position-only tasks."""
        s = self.slices.get("target_rot")
        if s is None or s.stop == s.start:
            return None
        return np.asarray(obs[s], dtype=float).reshape(3, 3)


class PolicyBase:
    """Mixin giving a :class:`Policy` SB3's ``predict`` signature, so ``evaluate_policy`` can run it.

    ``predict`` accepts one observation (obs_dim,) or a batch (1, obs_dim) from a single-env ``VecEnv``.
    It calls :meth:`reset` (with ``info=None``) when ``episode_start`` is set, or at phase 0 unless the
    policy was already reset on that very observation. Subclasses provide ``self.layout`` (an
    :class:`ObsLayout`) and call :meth:`_mark_reset` at the end of their ``reset``.
    """

    def _mark_reset(self, obs: np.ndarray) -> None:
        """Remember the observation the policy was last reset on."""
        self._reset_obs = np.array(obs, dtype=float, copy=True)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Return ``(actions, None)`` like an SB3 model; actions in N m."""
        obs = np.asarray(observation, dtype=float)
        batched = obs.ndim == 2
        rows = obs if batched else obs[None]
        starts = np.zeros(len(rows), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        if len(rows) != 1:
            raise ValueError(f"{type(self).__name__}.predict drives one env at a time, got a batch of {len(rows)}")
        row = rows[0]
        last = getattr(self, "_reset_obs", None)
        at_start = self.layout.step_index(row) == 0 and (last is None or not np.array_equal(last, row))
        if starts[0] or at_start or last is None:
            self.reset(row, None)
        actions = self.act(rows[0])[None]
        return (actions if batched else actions[0]), None
