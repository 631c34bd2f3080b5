"""Train SB3's PPO on a WAM reaching env, on exactly the env's reward -(the paper's cost).

    python -m train.ppo --env-id WamReach4-v0 --seed 1 --exp-name ppo

Same set-up as ``train/sac.py`` (goal-conditioned training over random targets, evaluation on the paper's
targets with the raw cost); hyperparameters from the ``ppo`` entry of ``train/hyperparams.yml``, with the
overrides below (no shaping, time-to-go features, the bounds penalty, an annealed learning rate, a per-joint torque
box on the 4-DoF arm).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from train.common import TrainArgs, load_hyperparams, parse_args, ppo_policy_kwargs, train
from wam_ofc_gym.config import check_float


#: PPO from scratch's torque box about g(q) per env, N m per joint, when --torque-limit is unset. WamReach4-v0: +-6
#: on the base (joint 1) and the upper-arm rotation (joint 3), which do not lift the arm against gravity, and +-12 on
#: the shoulder and elbow, which do (on held-out targets ILQG's plans stay within the box but for brief peaks); the
#: +-15 box of hyperparams.yml let the agents spend a burst on the shoulder and the base in the first 0.2 s
#: (reference/rl/scratch_noshape/energy_profile.json), and a +-12 box on every joint let seed 2 turn the base the
#: far way round and never reach the box's left edge (reference/rl/scratch_tl12); the shipped ppo_wam4_sN are this
#: box's runs (reference/rl/scratch_box6). An env without an entry keeps hyperparams.yml's box.
SCRATCH_TORQUE_LIMIT = {"WamReach4-v0": [6.0, 12.0, 6.0, 12.0]}


@dataclass
class Args(TrainArgs):
    """PPO on a WAM reaching env (unset values come from train/hyperparams.yml)."""

    torque_limit: list[float] | None = None
    """the agent's torque box, +-N m about g(q): one number for every joint or one per joint; unset:
    :data:`SCRATCH_TORQUE_LIMIT`'s for the env (on WamReach4-v0 +-6 N m on the base and upper-arm rotation, +-12 N m
    on the shoulder and elbow), else hyperparams.yml's (the box train/guided.py's fine-tuning keeps); --torque-limit
    15: the 4-DoF recipe before"""
    shaping: str | None = "none"
    """potential-based shaping for learning: "none" (default), "position", "terminal", "ramp" or "hold". Default "none" and
    not hyperparams.yml's "position" (which train/guided.py's fine-tuning keeps): on WamReach4-v0 seeds 1-3 it
    lowered the held-out mean of PPO from scratch for every seed (reference/rl/scratch_noshape against
    rl/scratch_1pass); the shipped ppo_wam4_sN are those runs'; --shaping position: the recipe before; None from
    Python: hyperparams.yml's"""
    n_steps: int | None = None
    """decisions per env between updates (the rollout is n_steps x n_envs)"""
    batch_size: int | None = None
    """minibatch size"""
    gae_lambda: float | None = None
    """GAE lambda in [0, 1] (1: Monte-Carlo advantages, under which the potential shaping is exactly a baseline)"""
    learning_rate: float | None = None
    """Adam's learning rate at the start (unset: hyperparams.yml's); must be > 0"""
    lr_final: float | None = 0.0
    """the learning rate falls linearly to this over --total-timesteps (SB3's LinearSchedule; >= 0). Default 0: on
    WamReach4-v0 with the bounds penalty, the annealed runs' held-out mean over seeds 1-3 (reference/rl/scratch_bcan)
    is about that of the constant rate (rl/scratch_bc), both below rl/scratch_tf's; the shipped ppo_wam4_sN are
    these runs'; the start rate (--lr-final 3e-4, hyperparams.yml's) or None from Python: constant, the recipe
    before"""
    log_std_init: float | None = None
    """log std of the Gaussian policy at the start, agent units ([-1, 1] = the torque box), in [-10, 2] (unset:
    hyperparams.yml's)"""
    bound_coef: float = 1.0
    """weight c >= 0 of the penalty c * sum_j max(|mu_j| - 1, 0)^2 on the policy's mean outside the action box
    (agent units; :func:`train.anchor.bounds_penalty`): SB3 clips the sampled actions to the box, so a mean past the
    edge gets no gradient from the cost and stays saturated (the shoulder's, for the first 140-180 ms of the reach,
    in PPO from scratch without it); 0: plain PPO, the recipe before"""
    time_features: bool = True
    """give the policy and value networks the time-to-go features exp(-(1 - phase) T / tau) beside the observation
    (:class:`~wam_ofc_gym.policies.features.TimeToGoFeatures`, as train/guided.py does; on WamReach4-v0 seeds 1-3
    they lowered the held-out cost of PPO from scratch for every seed, reference/rl/scratch_tf against rl/scratch;
    --no-time-features: the observation alone, the recipe before)"""
    hand_features: bool = False
    """also give them the hand's offset from the target, (r(q) - r_tar) / 0.1 m, by forward kinematics inside the
    network (:class:`~wam_ofc_gym.policies.features.HandError`); needs --time-features"""


def main(argv: list[str] | None = None, args: Args | None = None):
    """Parse ``argv`` (or take ``args``) and train; returns (model, run directory, summary)."""
    from stable_baselines3 import PPO

    from train.anchor import AnchoredPPO, check_weight

    args = parse_args(Args, argv) if args is None else args
    if args.torque_limit is None and args.env_id in SCRATCH_TORQUE_LIMIT:
        args = dataclasses.replace(args, torque_limit=list(SCRATCH_TORQUE_LIMIT[args.env_id]))
    # ALGO LOGIC: PPO's settings are in hyperparams.yml's "algo" entry and these overrides
    if args.gae_lambda is not None:
        check_float(args.gae_lambda, "gae_lambda", low=0.0, high=1.0)
    if args.learning_rate is not None and not (math.isfinite(args.learning_rate) and args.learning_rate > 0):
        raise ValueError(f"learning_rate must be a finite number > 0, got {args.learning_rate!r}")
    if args.lr_final is not None and not (math.isfinite(args.lr_final) and args.lr_final >= 0):
        raise ValueError(f"lr_final must be a finite number >= 0, got {args.lr_final!r}")
    if args.log_std_init is not None and not (-10.0 <= args.log_std_init <= 2.0):
        raise ValueError(f"log_std_init must be in [-10, 2], got {args.log_std_init!r}")
    check_weight("bound_coef", args.bound_coef)  # before the run directory is made (AnchoredPPO checks it again)
    override = {k: getattr(args, k) for k in ("n_steps", "batch_size", "gae_lambda", "learning_rate")
                if getattr(args, k) is not None}
    if args.lr_final is not None:
        from stable_baselines3.common.utils import LinearSchedule

        lr0 = args.learning_rate if args.learning_rate is not None else load_hyperparams(
            args.hyperparams, args.env_id, "ppo").get("algo", {}).get("learning_rate", 3e-4)
        override["learning_rate"] = LinearSchedule(lr0, args.lr_final, 1.0)  # over the whole total_timesteps
    if args.time_features or args.log_std_init is not None or args.hand_features:
        extra = {} if args.log_std_init is None else {"log_std_init": args.log_std_init}
        override["policy_kwargs"] = ppo_policy_kwargs(args.hyperparams, args.env_id, args.time_features,
                                                      args.hand_features, **extra)
    if args.bound_coef > 0:
        return train(args, "ppo", AnchoredPPO, {**override, "bound_coef": args.bound_coef})
    return train(args, "ppo", PPO, override)


if __name__ == "__main__":
    main()
