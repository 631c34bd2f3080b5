"""Features extractors of the SB3 agents on the finite-time reaching envs (needs stable-baselines3, the ``[rl]`` extra):
the time to go (and, optionally, the hand's offset from the target), and the members of an ensemble.

The env's observation carries the elapsed fraction of the horizon, ``phase`` = k / K
(:class:`~wam_ofc_gym.envs.reach.WamReachEnv`). The ILQG reach that the guided agents imitate is fastest just
before its end and stops exactly at the horizon: its torques change most in the last ~0.1 s, where the phase
moves by only 0.0125 per 20 ms decision. An MLP that sees the phase only as one input among a dozen fits that
end poorly, and a student that brakes a decision late pays the terminal speed term of eq. 3.
:class:`TimeToGoFeatures` appends exp(-s / tau_j), with s = (1 - phase)·T the time to go in seconds, for a few
time constants tau_j: features that change by order one over the last decisions, so the network can make its
last decisions sharp. It is part of the policy network (SB3's ``features_extractor_class``), so the env, the
observation and every controller that reads it are unchanged.

With ``hand`` it also appends :class:`HandError`, the hand's offset from the target by forward kinematics in
torch (``--hand-features`` of train/guided.py and train/ppo.py). The observation holds the joint angles and the
target, so an MLP could learn this offset itself, but the final error the cost weighs is millimetres in a
0.7 m reach: an input that is that error makes feedback toward the target a near-linear function to fit.

:class:`EnsembleFeatures` holds the hidden layers of K policy networks (and one value network) side by side,
so that ``train.ensemble`` can store the mean of K agents as one SB3 agent with each member stored once.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp

#: Default time constants tau_j of :class:`TimeToGoFeatures`, s (one to sixteen 20 ms decisions).
DEFAULT_TAUS = (0.02, 0.04, 0.08, 0.16, 0.32)


class HandError(torch.nn.Module):
    """The hand's offset from the target, (r(q) - r_tar) / scale, from the observation: forward kinematics of a
    serial chain of hinge joints in torch, so that it is part of the policy network (no env change).

    The chain is the bodies from the world down to the hand site's body, each placed in its parent's frame by a
    fixed offset ``pos`` (m) and rotation ``quat`` (MuJoCo's w, x, y, z), then turned by its hinge joint, if it
    has one, about ``axis`` (unit, body frame) through ``anchor`` (m, body frame) by the observation's entry
    ``qpos`` (rad). :func:`hand_kwargs` reads all of it from a MuJoCo model, so r(q) is MuJoCo's ``site_xpos``.

    Args:
        n_obs: size of the observation.
        bodies: one dict per body, world side first: ``pos`` (3,), ``quat`` (4,), ``axis`` (3,) or ``None`` (no
            joint), ``anchor`` (3,), ``qpos`` (the joint angle's index in the observation) or ``None``.
        site: the hand site's position in the last body's frame, (3,), m.
        target_index: index of ``target_pos`` (3 entries, m, world frame) in the observation.
        scale: the length that maps to one unit of the features, m (> 0).

    Raises:
        ValueError: an index outside the observation, vectors of the wrong size or not finite, a scale <= 0.
    """

    def __init__(self, n_obs: int, bodies: list[dict], site, target_index: int, scale: float = 0.1):
        import mujoco

        super().__init__()

        def vec(name, v, n):
            arr = np.asarray(v, dtype=float) if isinstance(v, (list, tuple)) else None
            if arr is None or arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be a list of {n} finite numbers, got {v!r}")
            return arr

        def index(name, i, size):
            if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i <= n_obs - size:
                raise ValueError(f"{name} must be an int in [0, {n_obs - size}] (the observation's size {n_obs}), got {i!r}")
            return i

        if not isinstance(bodies, (list, tuple)) or not bodies or not all(isinstance(b, dict) for b in bodies):
            raise ValueError(f"bodies must be a non-empty list of dicts (pos, quat, axis, anchor, qpos), got {bodies!r}")
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a finite length > 0 m, got {scale!r}")
        rot, pos, axis, anchor, self.qpos = [], [], [], [], []
        for i, b in enumerate(bodies):
            quat = vec(f"bodies[{i}].quat", b.get("quat"), 4)
            if not np.linalg.norm(quat) > 0:
                raise ValueError(f"bodies[{i}].quat must be a non-zero quaternion (w, x, y, z), got {b.get('quat')!r}")
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
            rot.append(mat.reshape(3, 3))
            pos.append(vec(f"bodies[{i}].pos", b.get("pos"), 3))
            if (b.get("axis") is None) != (b.get("qpos") is None):
                raise ValueError(f"bodies[{i}] must give both axis and qpos (a hinge) or neither, got {b!r}")
            a = np.zeros(3) if b.get("axis") is None else vec(f"bodies[{i}].axis", b["axis"], 3)
            if b.get("axis") is not None and not a.any():
                raise ValueError(f"bodies[{i}].axis must be a non-zero vector (a hinge's axis), got {b['axis']!r}")
            axis.append(a / np.linalg.norm(a) if a.any() else a)
            anchor.append(vec(f"bodies[{i}].anchor", b.get("anchor", [0.0, 0.0, 0.0]), 3))
            self.qpos.append(None if b.get("qpos") is None else index(f"bodies[{i}].qpos", b["qpos"], 1))
        self.target_index = index("target_index", target_index, 3)
        self.scale = float(scale)
        for name, value in (("rot", rot), ("pos", pos), ("anchor", anchor), ("site", vec("site", site, 3))):
            self.register_buffer(name, torch.tensor(np.asarray(value), dtype=torch.float32), persistent=False)
        # the cross-product matrices K of the unit axes and K @ K in float32, and which fixed offsets are the
        # identity or which anchors zero: skipping those is exact
        K = torch.zeros(len(bodies), 3, 3)
        a = torch.tensor(np.asarray(axis), dtype=torch.float32)
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 0], K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -a[:, 2], a[:, 1], a[:, 2], -a[:, 0], -a[:, 1], a[:, 0]
        self.register_buffer("K", K, persistent=False)
        self.register_buffer("K2", torch.stack([k @ k for k in K]), persistent=False)
        self._moved = [bool(self.pos[i].any()) for i in range(len(bodies))]
        self._turned = [not torch.equal(self.rot[i], torch.eye(3)) for i in range(len(bodies))]
        self._anchored = [bool(self.anchor[i].any()) for i in range(len(bodies))]

    def hand(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) observations -> (B, 3) hand positions r(q), m, world frame."""
        n = observations.shape[0]
        eye = torch.eye(3, dtype=observations.dtype, device=observations.device)
        R = eye.expand(n, 3, 3)
        p = observations.new_zeros(n, 3)
        for i, qi in enumerate(self.qpos):
            if self._moved[i]:
                p = p + R @ self.pos[i]
            if self._turned[i]:
                R = R @ self.rot[i]
            if qi is not None:
                q = observations[:, qi, None, None]
                local = eye + torch.sin(q) * self.K[i] + (1.0 - torch.cos(q)) * self.K2[i]  # Rodrigues, (B, 3, 3)
                if self._anchored[i]:
                    p = p + torch.einsum("bij,bj->bi", R, self.anchor[i] - local @ self.anchor[i])
                R = R @ local
        return p + R @ self.site

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) -> (B, 3): (r(q) - r_tar) / scale, dimensionless."""
        target = observations[:, self.target_index : self.target_index + 3]
        return (self.hand(observations) - target) / self.scale


def hand_kwargs(env: gym.Env, scale: float = 0.1) -> dict:
    """:class:`HandError`'s keyword arguments (plain JSON) for a WAM reaching env (any wrappers): the chain from
    the world to the body of the site ``ee``, read from its MuJoCo model (hinge joints only)."""
    import mujoco

    u = env.unwrapped
    m = u.model
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    chain, body = [], int(m.site_bodyid[site])
    while body != 0:
        chain.append(body)
        body = int(m.body_parentid[body])
    bodies = []
    for b in reversed(chain):
        if m.body_jntnum[b] > 1 or (m.body_jntnum[b] == 1 and m.jnt_type[m.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE):
            raise ValueError(f"body {m.body(b).name!r} has joints other than one hinge; HandError needs a hinge chain")
        entry = {"pos": [float(v) for v in m.body_pos[b]], "quat": [float(v) for v in m.body_quat[b]],
                 "axis": None, "anchor": [0.0, 0.0, 0.0], "qpos": None}
        if m.body_jntnum[b] == 1:
            j = int(m.body_jntadr[b])
            entry.update(axis=[float(v) for v in m.jnt_axis[j]], anchor=[float(v) for v in m.jnt_pos[j]],
                         qpos=int(u.obs_slices["qpos"].start + m.jnt_qposadr[j]))
        bodies.append(entry)
    return {"bodies": bodies, "site": [float(v) for v in m.site_pos[site]],
            "target_index": int(u.obs_slices["target_pos"].start), "scale": float(scale)}


class TimeToGoFeatures(BaseFeaturesExtractor):
    """SB3 features extractor: (B, n_obs) observations -> (B, n_obs + len(taus) [+ 3]) features, the observation
    followed by exp(-(1 - phase)·duration / tau_j) and, with ``hand``, the hand's offset from the target
    (:class:`HandError`).

    Args:
        observation_space: the agent's ``Box`` observation space, shape (n_obs,).
        phase_index: index of ``phase`` (k / K, dimensionless) in the observation
            (``env.unwrapped.obs_slices["phase"].start``).
        duration: the horizon T, s (``horizon`` · 2 ms; 1.6 s for the paper's task).
        taus: the time constants tau_j, s, each > 0 (default :data:`DEFAULT_TAUS`).
        hand: keyword arguments of :class:`HandError` (:func:`hand_kwargs`), which then appends the hand's offset
            from the target (3 more features); ``None``: the time-to-go features alone.

    Raises:
        ValueError: a phase_index outside the observation, a duration or tau that is not a finite positive
            number, bad ``hand`` arguments.
    """

    def __init__(self, observation_space: gym.spaces.Box, phase_index: int, duration: float,
                 taus: list[float] | tuple[float, ...] = DEFAULT_TAUS, hand: dict | None = None):
        n_obs = int(observation_space.shape[0])
        if isinstance(phase_index, bool) or not isinstance(phase_index, int) or not 0 <= phase_index < n_obs:
            raise ValueError(f"phase_index must be an int in [0, {n_obs - 1}] (the observation's size {n_obs}), got {phase_index!r}")
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {duration!r}")
        taus = list(taus)
        if not taus or not all(not isinstance(t, bool) and isinstance(t, (int, float)) and math.isfinite(t) and t > 0
                               for t in taus):
            raise ValueError(f"taus must be a non-empty list of finite time constants > 0 s, got {taus!r}")
        hand_module = HandError(n_obs, **hand) if hand is not None else None
        super().__init__(observation_space, n_obs + len(taus) + (3 if hand_module is not None else 0))
        self.phase_index = phase_index
        self.duration = float(duration)
        self.hand = hand_module
        self.register_buffer("inv_tau", torch.tensor([1.0 / t for t in taus], dtype=torch.float32), persistent=False)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, n_obs) -> (B, features_dim); the time to go is clipped at 0 (phase <= 1)."""
        to_go = (1.0 - observations[:, self.phase_index : self.phase_index + 1]).clamp(min=0.0) * self.duration
        parts = [observations, torch.exp(-to_go * self.inv_tau)]
        if self.hand is not None:
            parts.append(self.hand(observations))
        return torch.cat(parts, dim=1)


def time_features_kwargs(env: gym.Env, taus=DEFAULT_TAUS, hand: bool = False) -> dict:
    """SB3 ``policy_kwargs`` entries that give an agent on ``env`` (a WAM reaching env, any wrappers) the
    :class:`TimeToGoFeatures` (with ``hand``: and the hand's offset from the target, :func:`hand_kwargs`); all
    plain JSON besides the class, so the safe loader rebuilds them."""
    u = env.unwrapped
    kwargs = {"phase_index": int(u.obs_slices["phase"].start), "duration": float(u.horizon * u.model.opt.timestep),
              "taus": [float(t) for t in taus]}
    if hand:
        kwargs["hand"] = hand_kwargs(env)
    return {"features_extractor_class": TimeToGoFeatures, "features_extractor_kwargs": kwargs}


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
                                          or not set(time_features) <= {"phase_index", "duration", "taus", "hand"}):
            raise ValueError("time_features must be None or a dict of TimeToGoFeatures' phase_index, duration, taus, hand, "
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
