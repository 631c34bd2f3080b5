"""Train SB3's SAC on a WAM reaching env, on exactly the env's reward -(the paper's cost).

    python -m train.sac --env-id WamReach4-v0 --seed 1 --max-minutes 65

Goal-conditioned: every training episode draws its target from ``tasks.RANDOM_TARGET_BOX`` with the env's
seeded generator; evaluation (every ``--eval-freq`` decisions, and ``train/evaluate.py``) runs the paper's
targets center/left/right with the raw cost. Hyperparameters: ``train/hyperparams.yml`` (``sac`` entry of
the env id); flags override its ``env`` part. Output: ``runs/<env_id>__<exp_name>__<seed>/`` (see
:func:`train.common.train`). Load the result with ``wam_ofc_gym.policies.sb3.SB3Policy.load(path, env)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from train.common import TrainArgs, parse_args, train


@dataclass
class Args(TrainArgs):
    """SAC on a WAM reaching env (unset values come from train/hyperparams.yml)."""

    learning_starts: int | None = None
    """decisions of uniform random actions before learning starts"""
    buffer_size: int | None = None
    """replay buffer size, transitions"""


def main(argv: list[str] | None = None, args: Args | None = None):
    """Parse ``argv`` (or take ``args``) and train; returns (model, run directory, summary)."""
    from stable_baselines3 import SAC

    args = parse_args(Args, argv) if args is None else args
    # ALGO LOGIC: everything SAC-specific is in hyperparams.yml's "algo" entry and these two overrides
    override = {k: getattr(args, k) for k in ("learning_starts", "buffer_size") if getattr(args, k) is not None}
    return train(args, "sac", SAC, override)


if __name__ == "__main__":
    main()
