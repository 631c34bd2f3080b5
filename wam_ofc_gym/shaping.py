"""Potential-based reward shaping for learning (Ng, Harada & Russell 1999), in the env's cost units.

:class:`PotentialShaping` adds F = Phi(s') - Phi(s) to each reward, Phi from :func:`shaping_potential` and 0 once
the episode has terminated, so an episode's shaped return is the raw return minus Phi(s_0) and, with an
undiscounted learner (gamma = 1), the optimum of the paper's cost (eq. 3) is unchanged. The native vector env
(:mod:`wam_ofc_gym.sb3_vec`) computes the same potentials through :func:`shaping_potential`.

``"ramp"`` weights the position potential by phase^RAMP_POWER, so Phi(s_0) = 0 and the shaped return *is* the raw
return; the dense signal then grows towards the end of the reach, where the paper's optimum moves, instead of
paying for an early approach. ``"hold"`` also charges the energy of holding the current posture against gravity
to the end (:func:`hold_energy_to_go`), so that an early approach to a posture that is dear to hold is not paid for.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from .config import check_float
from .model import gravity_compensation

#: Allowed values of ``shaping``: no shaping, the position (and orientation) terms of eq. 3 as potential,
#: the whole terminal cost of eq. 3 (adds the terminal speed term), the position terms weighted by
#: phase^RAMP_POWER, or the position terms plus the energy of holding the current posture to the end
#: (:func:`shaping_potential`).
SHAPING = ("none", "position", "terminal", "ramp", "hold")

#: The exponent of the phase weight of ``shaping="ramp"``: Phi(s) = -(k/K)^RAMP_POWER (position terms of eq. 3).
RAMP_POWER = 2


def hold_energy_to_go(env, scratch: mujoco.MjData | None = None) -> float:
    """Eq. 3's energy term for holding the raw env's current posture q at rest to the end of the episode:
    w_e dt (K - k) |g(q)|^2 (cost units, >= 0; k the env's step index of K 2 ms steps, g(q) N m).

    ``scratch``: a ``MjData`` of the env's model for g(q) (overwritten; a new one if ``None``)."""
    q = env.data.qpos
    g = gravity_compensation(env.model, q, scratch)
    per_step = env.cost.stage_values(0, q, np.zeros(env.model.nv), g)[0]  # eq. 3's energy term of one step at u = g(q)
    return float((env.horizon - env.step_index) * per_step)


def shaping_potential(env, terms: str, scratch: mujoco.MjData | None = None) -> float:
    """The shaping potential Phi of a raw WAM reaching env's current state (<= 0, cost units).

    ``terms``: ``"position"``: -(position [+ orientation] terms of eq. 3's terminal cost,
    :meth:`~wam_ofc_gym.cost.ReachCost.terminal_terms`); ``"terminal"``: also minus its speed term; ``"ramp"``: the
    ``"position"`` potential times (k/K)^:data:`RAMP_POWER`, k the env's step index (2 ms steps) of K; ``"hold"``:
    the ``"position"`` potential minus :func:`hold_energy_to_go` (0 at k = K), so that a posture that costs
    more to hold against gravity is worth less the more time is left. ``scratch``: a ``MjData`` for g(q)
    (``"hold"`` only; a new one if ``None``).
    """
    t = env.cost.terminal_terms(env.state())
    value = t["position"] + t["orientation"]
    if terms == "terminal":
        value += t["velocity"]
    elif terms == "ramp":
        value *= (env.step_index / env.horizon) ** RAMP_POWER
    elif terms == "hold":
        value += hold_energy_to_go(env, scratch)
    return -float(value)


class PotentialShaping(gym.Wrapper):
    """Potential-based shaping for learning: reward += Phi(s') - Phi(s), in the env's cost units.

    Phi(s) = -(w_p |r(q) - r_tar|^2 [+ orientation term] [+ w_v |q_dot|^2]) is minus the terminal cost of
    eq. 3 (:meth:`~wam_ofc_gym.cost.ReachCost.terminal_terms`) evaluated at the current state, and Phi = 0
    once the episode has terminated. Summed over an episode the added rewards telescope to -Phi(s_0): a
    constant of the start state and target, so the undiscounted optimum is unchanged. ``info`` gains
    ``reward_shaping`` (the added amount); the raw reward terms in ``info`` are untouched. A weight w in [0, 1]
    (:meth:`set_shaping_weight`, default 1) scales the added amount; each episode keeps the weight it started
    with, so it still telescopes, to -w Phi(s_0) (a schedule that anneals the shaping away, train/common.py).

    Args:
        env: a (wrapped) :class:`~wam_ofc_gym.envs.reach.WamReachEnv`.
        terms: ``"position"`` (position, and orientation for the pose task), ``"terminal"`` (also the
            terminal speed term), ``"ramp"`` (the position terms weighted by phase^:data:`RAMP_POWER`) or
            ``"hold"`` (the position terms plus :func:`hold_energy_to_go`).
    """

    def __init__(self, env: gym.Env, terms: str = "position"):
        super().__init__(env)
        if terms not in SHAPING[1:]:
            raise ValueError(f"shaping terms must be one of {list(SHAPING[1:])}, got {terms!r}")
        self.terms = terms
        self._scratch = mujoco.MjData(env.unwrapped.model) if terms == "hold" else None
        self._phi = 0.0
        self.shaping_weight = 1.0
        self._w = 1.0

    def set_shaping_weight(self, weight: float) -> None:
        """Weight in [0, 1] on the potential difference, for episodes that start from the next reset on."""
        self.shaping_weight = check_float(weight, "shaping weight", low=0.0, high=1.0)

    def potential(self) -> float:
        """Phi of the env's current state (<= 0, cost units)."""
        return shaping_potential(self.env.unwrapped, self.terms, self._scratch)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential()
        self._w = self.shaping_weight
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self.potential()
        bonus = phi - self._phi
        bonus = self._w * bonus  # 1.0 * x is x bit for bit
        self._phi = phi
        info["reward_shaping"] = bonus
        return obs, reward + bonus, terminated, truncated, info
