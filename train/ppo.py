"""Train SB3's PPO on a WAM reaching env, on exactly the env's reward -(the paper's cost).

    python -m train.ppo --env-id WamReach4-v0 --seed 1 --max-minutes 65

Same set-up as ``train/sac.py`` (goal-conditioned training over random targets, evaluation on the paper's
targets with the raw cost); hyperparameters from the ``ppo`` entry of ``train/hyperparams.yml``.
"""

from __future__ import annotations

from dataclasses import dataclass

from train.common import TrainArgs, parse_args, ppo_policy_kwargs, train


@dataclass
class Args(TrainArgs):
    """PPO on a WAM reaching env (unset values come from train/hyperparams.yml)."""

    n_steps: int | None = None
    """decisions per env between updates (the rollout is n_steps x n_envs)"""
    batch_size: int | None = None
    """minibatch size"""
    gae_lambda: float | None = None
    """GAE lambda in [0, 1] (1: Monte-Carlo advantages, under which the potential shaping is exactly a baseline)"""
    time_features: bool = True
    """give the policy and value networks the time-to-go features exp(-(1 - phase) T / tau) beside the observation
    (:class:`~wam_ofc_gym.policies.features.TimeToGoFeatures`, as train/guided.py does; on WamReach4-v0 seeds 1-3
    they lowered the held-out cost of PPO from scratch for every seed, reference/rl/scratch_tf against rl/scratch;
    --no-time-features: the observation alone, the recipe before)"""


def main(argv: list[str] | None = None, args: Args | None = None):
    """Parse ``argv`` (or take ``args``) and train; returns (model, run directory, summary)."""
    from stable_baselines3 import PPO

    args = parse_args(Args, argv) if args is None else args
    # ALGO LOGIC: PPO's settings are in hyperparams.yml's "algo" entry and these overrides
    if args.gae_lambda is not None and not (0.0 <= args.gae_lambda <= 1.0):
        raise ValueError(f"gae_lambda must be in [0, 1], got {args.gae_lambda!r}")
    override = {k: getattr(args, k) for k in ("n_steps", "batch_size", "gae_lambda") if getattr(args, k) is not None}
    if args.time_features:
        override["policy_kwargs"] = ppo_policy_kwargs(args.hyperparams, args.env_id, time_features=True)
    return train(args, "ppo", PPO, override)


if __name__ == "__main__":
    main()
