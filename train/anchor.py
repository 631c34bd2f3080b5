"""PPO with a KL penalty toward a fixed reference policy (``train/guided.py``'s ``--finetune-kl-coef``) and a
penalty on the policy's mean outside the action box (``train/ppo.py``'s ``--bound-coef``).

Fine-tuning an imitation with PPO can trade the reaches the imitation did well for the average gain; a penalty

    L(θ) = L_PPO(θ) + β · E_s[ KL(π_θ(·|s) ‖ π_0(·|s)) ]

over the rollout's states s keeps the policy near the imitating one π_0 where the reward does not say
otherwise (as in behaviour-regularised fine-tuning, e.g. Rajeswaran et al., RSS 2018, and the KL-to-reference
term of RL from a pretrained policy). Both policies are SB3's diagonal Gaussians, so the KL is exact.

SB3 clips a Gaussian policy's sampled actions to the action box before the env sees them, and trains on the
unclipped samples. Once a mean μ_j is past the box edge by a few standard deviations, every sample of joint j
reaches the env as the same edge torque: the return no longer depends on μ_j, and nothing pulls it back, not even
the energy term of the cost (PPO from scratch on WamReach4-v0 holds the shoulder at +15 N·m about g(q) for the
first 160 ms this way). The bounds penalty

    L(θ) += c · E_s[ Σ_j max(μ_j(s) − high_j, 0)² + max(low_j − μ_j(s), 0)² ]

(:func:`bounds_penalty`; the WAM agents' box is [−1, 1]; the "bounds loss" of rl_games' continuous PPO) is zero for every mean inside
the box, so it does not bias a policy that keeps to it, and returns a saturated mean to where the cost's gradient
reaches it.

The penalties enter SB3's own ``PPO.train`` through its entropy slot: these PPOs have no entropy bonus
(``ent_coef`` 0), so during :meth:`AnchoredPPO.train` ``ent_coef`` is 1 and the per-sample "entropy" that
``evaluate_actions`` returns is ``-(β · KL + c · bounds)``; SB3's loss ``policy_loss - ent_coef · mean(entropy) +
vf_coef · value_loss`` is then exactly L above, and SB3's clipping, target-KL stop and gradient clipping are
unchanged. (SB3's logged ``train/entropy_loss`` is then the penalty; ``train/kl_to_reference`` logs the KL and
``train/bounds_penalty`` the mean bounds term.)
"""

from __future__ import annotations

import copy

import numpy as np
from stable_baselines3 import PPO


def check_weight(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number >= 0 (a penalty weight), else a ValueError naming ``name``."""
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def bounds_penalty(mean, low, high):
    """Σ_j max(μ_j − high_j, 0)² + max(low_j − μ_j, 0)²: the squared distance of each mean from the action box.

    Args:
        mean: torch tensor (n, act_dim), the policy's means (action-space units; the WAM agents' box is [-1, 1]).
        low, high: the box's bounds, tensors or arrays broadcastable to (act_dim,).

    Returns:
        torch tensor (n,), zero for every mean inside the box.
    """
    import torch as th

    low, high = (th.as_tensor(b, dtype=mean.dtype) for b in (low, high))
    return ((mean - high).clamp(min=0.0) ** 2 + (low - mean).clamp(min=0.0) ** 2).sum(dim=-1)


class AnchoredPPO(PPO):
    """SB3 PPO plus ``kl_coef`` · KL(π_θ ‖ π_0) toward the policy frozen by :meth:`set_reference`, plus
    ``bound_coef`` · :func:`bounds_penalty` of the policy's mean.

    Args:
        kl_coef: β >= 0, weight of the mean KL divergence (nats per state, summed over the action dimensions)
            in the loss; 0: none.
        bound_coef: c >= 0, weight of the mean bounds penalty (squared agent units per state); 0: none. Both 0
            is plain PPO.
        *args, **kwargs: :class:`stable_baselines3.PPO`'s; ``ent_coef`` must be 0 when either is > 0.

    Before :meth:`set_reference` is called, the KL term is off.
    """

    def __init__(self, *args, kl_coef: float = 0.0, bound_coef: float = 0.0, **kwargs):
        super().__init__(*args, **kwargs)
        for name, value in (("kl_coef", kl_coef), ("bound_coef", bound_coef)):
            if check_weight(name, value) > 0 and float(self.ent_coef) != 0.0:
                raise ValueError(f"{name} > 0 takes PPO's entropy slot: ent_coef must be 0, got {self.ent_coef!r}")
        self.kl_coef, self.bound_coef = float(kl_coef), float(bound_coef)
        self.reference = None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "reference"]  # saved agents stay plain PPO files

    def set_reference(self) -> None:
        """Freeze a copy of the current policy as π_0 (call after the imitation)."""
        ref = copy.deepcopy(self.policy)
        ref.optimizer = None
        self.reference = ref.requires_grad_(False).eval()

    def evaluate_with_penalty(self, obs, actions):
        """SB3's ``policy.evaluate_actions`` with the penalty in the entropy slot, in one actor pass.

        Args:
            obs: (B, obs_dim) observations; actions: (B, act_dim) actions, agent units.

        Returns:
            values (B, 1), log_prob (B,) as SB3's; minus the penalty, (B,): β · KL(π_θ ‖ π_0) (when a reference
            is set and β > 0) plus c · :func:`bounds_penalty` of the mean; the batch means of the KL and the
            bounds penalty (``None`` for a term that is off).
        """
        import torch as th

        policy = self.policy
        features = policy.extract_features(obs)  # SB3's evaluate_actions, keeping the distribution
        if policy.share_features_extractor:
            latent_pi, latent_vf = policy.mlp_extractor(features)
        else:
            latent_pi = policy.mlp_extractor.forward_actor(features[0])
            latent_vf = policy.mlp_extractor.forward_critic(features[1])
        distribution = policy._get_action_dist_from_latent(latent_pi)
        log_prob = distribution.log_prob(actions)
        values = policy.value_net(latent_vf)
        dist = distribution.distribution
        penalty, kl_mean, bound_mean = th.zeros_like(log_prob), None, None
        if self.kl_coef > 0.0 and self.reference is not None:
            with th.no_grad():
                dist0 = self.reference.get_distribution(obs).distribution
            kl = th.distributions.kl_divergence(dist, dist0).sum(dim=-1)
            kl_mean = float(kl.mean().detach())
            penalty = penalty + self.kl_coef * kl
        if self.bound_coef > 0.0:
            b = bounds_penalty(dist.mean, self.action_space.low, self.action_space.high)
            bound_mean = float(b.mean().detach())
            penalty = penalty + self.bound_coef * b
        return values, log_prob, -penalty, kl_mean, bound_mean

    def train(self) -> None:
        """One PPO update (SB3's), with β · KL(π_θ ‖ π_0) and c · bounds in its loss when their weights are > 0."""
        use_kl = self.kl_coef > 0.0 and self.reference is not None
        if not use_kl and self.bound_coef == 0.0:
            return super().train()
        policy, kls, bounds = self.policy, [], []

        def evaluate_actions(obs, actions):
            values, log_prob, neg_penalty, kl, bound = self.evaluate_with_penalty(obs, actions)
            if kl is not None:
                kls.append(kl)
            if bound is not None:
                bounds.append(bound)
            return values, log_prob, neg_penalty

        policy.evaluate_actions = evaluate_actions
        ent_coef, self.ent_coef = self.ent_coef, 1.0
        try:
            super().train()
        finally:
            del policy.evaluate_actions
            self.ent_coef = ent_coef
        if kls:
            self.logger.record("train/kl_to_reference", float(np.mean(kls)))
        if bounds:
            self.logger.record("train/bounds_penalty", float(np.mean(bounds)))
