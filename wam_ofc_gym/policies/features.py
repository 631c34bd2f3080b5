"""Features extractors of the SB3 agents on the finite-time reaching envs (needs stable-baselines3, the ``[rl]`` extra):
the time to go, and the members of an ensemble.

The env's observation carries the elapsed fraction of the horizon, ``phase`` = k / K
(:class:`~wam_ofc_gym.envs.reach.WamReachEnv`). The ILQG reach that the guided agents imitate is fastest just
before its end and stops exactly at the horizon: its torques change most in the last ~0.1 s, where the phase
moves by only 0.0125 per 20 ms decision. An MLP that sees the phase only as one input among a dozen fits that
end poorly, and a student that brakes a decision late pays the terminal speed term of eq. 3.
:class:`TimeToGoFeatures` appends exp(-s / tau_j), with s = (1 - phase)·T the time to go in seconds, for a few
time constants tau_j: features that change by order one over the last decisions, so the network can make its
last decisions sharp. It is part of the policy network (SB3's ``features_extractor_class``), so the env, the
observation and every controller that reads it are unchanged.

:class:`EnsembleFeatures` holds the hidden layers of K policy networks (and one value network) side by side,
so that ``train.ensemble`` can store the mean of K agents as one SB3 agent with each member stored once.
"""

from __future__ import annotations

import math

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp

#: Default time constants tau_j of :class:`TimeToGoFeatures`, s (one to sixteen 20 ms decisions).
DEFAULT_TAUS = (0.02, 0.04, 0.08, 0.16, 0.32)


class TimeToGoFeatures(BaseFeaturesExtractor):
    """SB3 features extractor: (B, n_obs) observations -> (B, n_obs + len(taus)) features, the observation
    followed by exp(-(1 - phase)·duration / tau_j).

    Args:
        observation_space: the agent's ``Box`` observation space, shape (n_obs,).
        phase_index: index of ``phase`` (k / K, dimensionless) in the observation
            (``env.unwrapped.obs_slices["phase"].start``).
        duration: the horizon T, s (``horizon`` · 2 ms; 1.6 s for the paper's task).
        taus: the time constants tau_j, s, each > 0 (default :data:`DEFAULT_TAUS`).

    Raises:
        ValueError: a phase_index outside the observation, a duration or tau that is not a finite positive number.
    """

    def __init__(self, observation_space: gym.spaces.Box, phase_index: int, duration: float,
                 taus: list[float] | tuple[float, ...] = DEFAULT_TAUS):
        n_obs = int(observation_space.shape[0])
        if isinstance(phase_index, bool) or not isinstance(phase_index, int) or not 0 <= phase_index < n_obs:
            raise ValueError(f"phase_index must be an int in [0, {n_obs - 1}] (the observation's size {n_obs}), got {phase_index!r}")
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {duration!r}")
        taus = list(taus)
        if not taus or not all(not isinstance(t, bool) and isinstance(t, (int, float)) and math.isfinite(t) and t > 0
                               for t in taus):
            raise ValueError(f"taus must be a non-empty list of finite time constants > 0 s, got {taus!r}")
        super().__init__(observation_space, n_obs + len(taus))
        self.phase_index = phase_index
        self.duration = float(duration)
        self.register_buffer("inv_tau", torch.tensor([1.0 / t for t in taus], dtype=torch.float32), persistent=False)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) -> (B, n_obs + len(taus)); the time to go is clipped at 0 (phase <= 1)."""
        to_go = (1.0 - observations[:, self.phase_index : self.phase_index + 1]).clamp(min=0.0) * self.duration
        return torch.cat([observations, torch.exp(-to_go * self.inv_tau)], dim=1)


def time_features_kwargs(env: gym.Env, taus=DEFAULT_TAUS) -> dict:
    """SB3 ``policy_kwargs`` entries that give an agent on ``env`` (a WAM reaching env, any wrappers) the
    :class:`TimeToGoFeatures`; all plain JSON besides the class, so the safe loader rebuilds them."""
    u = env.unwrapped
    return {"features_extractor_class": TimeToGoFeatures,
            "features_extractor_kwargs": {"phase_index": int(u.obs_slices["phase"].start),
                                          "duration": float(u.horizon * u.model.opt.timestep),
                                          "taus": [float(t) for t in taus]}}


class EnsembleFeatures(BaseFeaturesExtractor):
    """SB3 features extractor of an ensemble of K policy networks (``train.ensemble``): (B, n_obs) observations
    -> (B, sum of the members' last widths + the value network's last width), each member's last hidden layer
    side by side, then one value network's.

    Each member and the value network is an MLP (Linear, activation, ...) on the same input: the observation, or
    the observation with :class:`TimeToGoFeatures` when ``time_features`` is given. With ``net_arch`` ``{"pi": [],
    "vf": []}`` the policy's ``action_net`` then reads the members' blocks (the members' output layers side by
    side, divided by K: their mean action) and its ``value_net`` reads the value block. Each member is stored
    once, so K members cost K networks (a block-diagonal ``MlpPolicy`` layer would store K² blocks).

    Args:
        observation_space: the agent's ``Box`` observation space, shape (n_obs,).
        hidden: one list of hidden widths per member (K >= 1 lists, each non-empty, widths >= 1).
        value_hidden: the value network's hidden widths (non-empty).
        activation: the name of a ``torch.nn`` activation of
            :data:`~wam_ofc_gym.policies.sb3_zip.SAFE_ACTIVATIONS` (default ``"ReLU"``).
        time_features: keyword arguments of :class:`TimeToGoFeatures` (``phase_index``, ``duration``, ``taus``),
            or ``None`` for the plain observation.

    Raises:
        ValueError: an empty or non-integer width list, an activation outside the allowed names, bad
            ``time_features``.
    """

    def __init__(self, observation_space: gym.spaces.Box, hidden: list[list[int]], value_hidden: list[int],
                 activation: str = "ReLU", time_features: dict | None = None):
        from .sb3_zip import SAFE_ACTIVATIONS

        def widths(name, ws):
            if not isinstance(ws, (list, tuple)) or not ws or not all(
                    isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in ws):
                raise ValueError(f"{name} must be a non-empty list of integer widths >= 1, got {ws!r}")
            return [int(w) for w in ws]

        if not isinstance(hidden, (list, tuple)) or not hidden:
            raise ValueError(f"hidden must be a non-empty list (one list of widths per member), got {hidden!r}")
        hidden = [widths(f"hidden[{i}]", ws) for i, ws in enumerate(hidden)]
        value_hidden = widths("value_hidden", value_hidden)
        if activation not in SAFE_ACTIVATIONS:
            raise ValueError(f"activation must be one of {', '.join(SAFE_ACTIVATIONS)}, got {activation!r}")
        if time_features is not None and (not isinstance(time_features, dict)
                                          or not set(time_features) <= {"phase_index", "duration", "taus"}):
            raise ValueError("time_features must be None or a dict of TimeToGoFeatures' phase_index, duration, taus, "
                             f"got {time_features!r}")
        base = TimeToGoFeatures(observation_space, **time_features) if time_features is not None else None
        n_in = base.features_dim if base is not None else int(observation_space.shape[0])
        super().__init__(observation_space, sum(ws[-1] for ws in hidden) + value_hidden[-1])
        act = getattr(torch.nn, activation)
        self.base = base
        # SB3's own layout of MlpExtractor's nets (Linear, activation, ...), so their state dicts load
        self.members = torch.nn.ModuleList(torch.nn.Sequential(*create_mlp(n_in, -1, ws, act)) for ws in hidden)
        self.value = torch.nn.Sequential(*create_mlp(n_in, -1, value_hidden, act))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) -> (B, features_dim): the members' last hidden layers, then the value network's."""
        x = self.base(observations) if self.base is not None else observations
        return torch.cat([m(x) for m in self.members] + [self.value(x)], dim=1)
