"""PPO with a KL penalty toward a fixed reference policy (``train/guided.py``'s ``--finetune-kl-coef``).

Fine-tuning an imitation with PPO can trade the reaches the imitation did well for the average gain; a penalty

    L(θ) = L_PPO(θ) + β · E_s[ KL(π_θ(·|s) ‖ π_0(·|s)) ]

over the rollout's states s keeps the policy near the imitating one π_0 where the reward does not say
otherwise (as in behaviour-regularised fine-tuning, e.g. Rajeswaran et al., RSS 2018, and the KL-to-reference
term of RL from a pretrained policy). Both policies are SB3's diagonal Gaussians, so the KL is exact.

The penalty enters SB3's own ``PPO.train`` through its entropy slot: the guided PPO has no entropy bonus
(``ent_coef`` 0), so during :meth:`AnchoredPPO.train` ``ent_coef`` is 1 and the per-sample "entropy" that
``evaluate_actions`` returns is ``-β · KL``; SB3's loss ``policy_loss - ent_coef · mean(entropy) +
vf_coef · value_loss`` is then exactly L above, and SB3's clipping, target-KL stop and gradient clipping are
unchanged. (SB3's logged ``train/entropy_loss`` is then β · KL; ``train/kl_to_reference`` logs the KL.)
"""

from __future__ import annotations

import copy

import numpy as np
from stable_baselines3 import PPO


class AnchoredPPO(PPO):
    """SB3 PPO plus ``kl_coef`` · KL(π_θ ‖ π_0) toward the policy frozen by :meth:`set_reference`.

    Args:
        kl_coef: β >= 0, weight of the mean KL divergence (nats per state, summed over the action dimensions)
            in the loss; 0 is plain PPO.
        *args, **kwargs: :class:`stable_baselines3.PPO`'s; ``ent_coef`` must be 0 when ``kl_coef > 0``.

    Before :meth:`set_reference` is called, training is plain PPO.
    """

    def __init__(self, *args, kl_coef: float = 0.0, **kwargs):
        super().__init__(*args, **kwargs)
        if not (np.isfinite(kl_coef) and kl_coef >= 0):
            raise ValueError(f"kl_coef must be a finite number >= 0, got {kl_coef!r}")
        if kl_coef > 0 and float(self.ent_coef) != 0.0:
            raise ValueError(f"kl_coef > 0 takes PPO's entropy slot: ent_coef must be 0, got {self.ent_coef!r}")
        self.kl_coef = float(kl_coef)
        self.reference = None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "reference"]  # saved agents stay plain PPO files

    def set_reference(self) -> None:
        """Freeze a copy of the current policy as π_0 (call after the imitation)."""
        ref = copy.deepcopy(self.policy)
        ref.optimizer = None
        self.reference = ref.requires_grad_(False).eval()

    def train(self) -> None:
        """One PPO update (SB3's), with β · KL(π_θ ‖ π_0) in its loss when ``kl_coef > 0``."""
        if self.kl_coef == 0.0 or self.reference is None:
            return super().train()
        import torch as th

        policy, ref, beta, kls = self.policy, self.reference, self.kl_coef, []
        plain = policy.evaluate_actions

        def evaluate_actions(obs, actions):
            values, log_prob, _ = plain(obs, actions)
            dist = policy.get_distribution(obs).distribution
            with th.no_grad():
                dist0 = ref.get_distribution(obs).distribution
            kl = th.distributions.kl_divergence(dist, dist0).sum(dim=-1)
            kls.append(float(kl.mean().detach()))
            return values, log_prob, -beta * kl

        policy.evaluate_actions = evaluate_actions
        ent_coef, self.ent_coef = self.ent_coef, 1.0
        try:
            super().train()
        finally:
            del policy.evaluate_actions
            self.ent_coef = ent_coef
        self.logger.record("train/kl_to_reference", float(np.mean(kls)))
