"""ILQG-guided RL: imitate ILQG on random targets (DAgger), then fine-tune with PPO on the paper's cost.

    python -m train.guided --env-id WamReach4-v0 --seed 1

Plain RL from scratch (``train/ppo.py``, ``train/sac.py``) has to discover the reach by trial and error. This
script starts the same SB3 PPO agent (same env stack, same observation, same [-1, 1] torque actions about
g(q)) from a policy that imitates the ILQG controller, in the spirit of guided policy search (Levine &
Koltun, ICML 2013):

1. **Teacher.** ``--n-targets`` targets spread over the goal-conditioned training box
   (:data:`~wam_ofc_gym.tasks.RANDOM_TARGET_BOX`, never the paper's targets on purpose; a scrambled Sobol set,
   ``--target-design``; on the 4-DoF arm by default over the box widened by ``--target-margin`` 25 mm on every
   side, so that its faces lie inside the set), one
   :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` plan each, solved on the agent's own decision grid
   (``frame_skip``), so its u = ū_k + L_k (x − x̄_k) is a torque the agent can express, and refined on
   rollouts with the plant's stiction (``ILQGPolicy(refine="stiction")``: on that coarse grid the paper's own
   plan leaves the arm moving at the end; a plan still costing more than ``REPLAN_RATIO`` times the median
   is solved again, and the cheaper kept, its target dropped if that one is as poor:
   :data:`~train.teacher.REPLAN_RATIO`). The guard (``--teacher-guard``, default)
   executes each plan on noisy trials through the agent's box and replaces or drops one that fails there
   (:data:`~train.teacher.GUARD_RATIO`). Each plan is an independent job
   (:func:`wam_ofc_gym.library.plan_targets`), run serially or on Dask (``--workers`` / ``--scheduler``) with
   the same plans.
2. **DAgger** (Ross et al., 2011). Round 0 rolls out the teacher; round r >= 1 rolls out the mixture that
   applies the teacher's action with probability ``dagger_beta``^r and the current student's otherwise, and
   the teacher labels every visited state. The episodes carry the trial perturbations of
   :func:`~wam_ofc_gym.rollout.trial_perturbations` and, in rollouts of the student, Gaussian action noise,
   so the data cover the states around the reaches. ``--augment M`` adds M labelled copies of every visited
   state with (q, q̇) moved at random: the teacher's feedback law there, so the student is shown the gains L_k
   and not only the path (default 0 on the 4-DoF arm, 2 on the 7-DoF arm: :data:`ENV_DEFAULTS`). ``--hard-targets M`` grows the target set where the student fails:
   before each round r >= 1 the student runs one perturbed episode to each of ``--hard-candidates`` fresh
   targets of the training box (its own seeded stream, never the paper's targets or ``train.select``'s), the
   teacher plans the M costliest, and they join the set with teacher rollouts of their own. The policy's mean
   action is fitted to the aggregated labels by mean squared error (in the agent's [-1, 1] units):
   ``--bc-steps`` Adam steps per round with the learning rate annealed to 0, in ReLU networks
   (``--activation``). (The earlier recipe, tanh networks and 30 passes per round, imitated the teacher worse:
   ``python -m train.select RUN`` prints the imitation's held-out cost.)
3. **Critic.** The value network is fitted to Monte-Carlo returns of the imitating policy under the training
   reward, so that PPO's first updates do not follow a random critic.
4. **RL.** PPO (``ppo`` entry of hyperparams.yml, with ``--finetune-*`` overrides) fine-tunes on the
   training reward: -(the paper's cost) with the exact potential shaping, scaled, in episodes with the trial
   variation the agents are scored under (``--trial-noise``). ``--total-timesteps 0``
   stops after imitation.

The imitation-only agent is saved as ``<run>/agent_bc.zip`` (same sidecar), PPO's starting point (the imitation
with the fitted critic) as ``<run>/agent_init.zip`` and ``<run>/agent.zip`` is the fine-tuned one. Evaluate any
with ``python -m train.evaluate <run>/agent.zip``. ``--init-from RUN`` fine-tunes from RUN's ``agent_init.zip``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from train.common import TrainArgs, parse_args, ppo_policy_kwargs, train
from train.imitation import bc_scale, fit, fit_critic, mean_action
from train.init_from import init_policy_kwargs, is_ensemble, pretrain_from
from train.teacher import REPLAN_RATIO, Teacher, action_label, teacher_where  # noqa: F401 (re-exported)
from wam_ofc_gym.config import check_float


@dataclass
class Args(TrainArgs):
    """ILQG-guided PPO on a WAM reaching env (unset values come from train/hyperparams.yml)."""

    total_timesteps: int | None = None
    """agent decisions of PPO fine-tuning after the imitation (0: imitation only); unset: the env's entry of
    :data:`ENV_DEFAULTS` (1,200,000 on the 4-DoF arm, 0 on the 7-DoF arm)"""

    n_targets: int = 64
    """training targets with one ILQG plan each"""
    teacher_seed: int | None = None
    """seed of the teacher's target draw (unset: --seed). Runs with the same --teacher-seed and other --seed
    values imitate the same teacher plans with other network inits and DAgger episodes: the members of an
    ensemble (``python -m train.ensemble``)"""
    target_design: str = "sobol"
    """how the training targets fill the box (wam_ofc_gym.tasks.target_set): "sobol" (a scrambled Sobol set:
    fewer held-out targets far from every training target, where imitations fail) or "uniform" (independent
    draws, the recipe before)"""
    target_margin: float | None = None
    """the teacher's targets fill the held-out box (wam_ofc_gym.tasks.RANDOM_TARGET_BOX) widened by this on
    every side, m, in [0, 0.1], so that its faces, where held-out reaches fail most, lie inside the training set
    (the --hard-targets candidates stay in the box); 0: the box itself, the recipe before; unset: the env's
    entry of :data:`ENV_DEFAULTS` (0.025 on the 4-DoF arm, 0 on the 7-DoF arm), and 0 with --init-from"""
    trial_noise: bool | None = True
    """PPO's training episodes carry the evaluation's trial variation (wam_ofc_gym.rollout.trial_perturbations:
    start-posture, start-speed and joint-torque noise), as DAgger's episodes, train.select and the README's table
    do (the critic is fitted on noise-free episodes)"""
    teacher_refine: bool = True
    """refine each teacher plan on rollouts with the plant's stiction (ILQGPolicy(refine="stiction")); without it
    the paper's plan on the decision grid leaves the arm moving at the end (about 2x the cost)"""
    teacher_guard: bool = True
    """execute each teacher plan at plan time on noisy trials through the agent's box, and replace (by its other
    solve) or drop a plan whose executed cost is far above its planned cost (train.teacher.GUARD_RATIO)"""
    workers: int | None = None
    """plan the targets on a Dask LocalCluster of N processes (default: the core count when Dask, the [cluster]
    extra, is installed, else serially; 0: serially in this process); the plans are the same either way"""
    scheduler: str | None = None
    """plan the targets on an existing Dask cluster, tcp://HOST:PORT (instead of --workers)"""
    dagger_rounds: int = 8
    """rounds of data collection (round 0: teacher rollouts; then student rollouts labelled by the teacher)"""
    episodes_per_target: int = 2
    """perturbed episodes per target and round"""
    dagger_beta: float = 0.5
    """in round r >= 1 each step applies the teacher's action with probability beta^r (Ross et al.'s mixture)"""
    action_noise: float = 0.05
    """std of the Gaussian noise on the student's action in DAgger rollouts (agent units, [-1, 1] = the box)"""
    augment: int | None = None
    """extra labelled states per visited state: the state (q, q̇) moved by Gaussian noise of a uniform random
    fraction of --augment-q-std / --augment-qd-std, labelled by the teacher's feedback law there; unset: the
    env's entry of :data:`ENV_DEFAULTS` (0 on the 4-DoF arm, 2 on the 7-DoF arm)"""
    augment_q_std: float = 0.03
    """largest std of the joint-angle offsets of --augment, rad"""
    augment_qd_std: float = 0.3
    """largest std of the joint-speed offsets of --augment, rad/s"""
    hard_targets: int = 0
    """targets added to the teacher's set before each DAgger round r >= 1 where the student fails: the student
    runs one episode (trial perturbations, no action noise) to each of --hard-candidates fresh targets drawn
    from the training box, and the teacher plans the --hard-targets costliest of them, which join the set
    (their first episodes are the teacher's own); 0: off"""
    hard_candidates: int = 128
    """fresh training-box targets the student is scored on before each round of --hard-targets"""
    bc_steps: int = 20000
    """Adam minibatch steps of the imitation fit per round, over the data aggregated so far (on 64 targets'
    first round about 500 passes, on eight rounds' data about 60)"""
    bc_normalize: bool | None = None
    """weigh each joint's squared imitation error by 1 / s_j^2, s_j the std of the teacher's round-0 labels of joint
    j (agent units, at least :data:`train.imitation.BC_SCALE_FLOOR`), so that the light joints' small torques are
    fitted as closely, relative to their range, as the heavy ones'; unset: the env's entry of :data:`ENV_DEFAULTS`"""
    bc_lr: float = 1e-3
    """Adam learning rate at the start of each round's imitation fit, annealed to 0 over --bc-steps (cosine)"""
    time_features: bool = True
    """give the policy and value networks time-to-go features exp(-(1 - phase) T / tau) beside the observation
    (:class:`~wam_ofc_gym.policies.features.TimeToGoFeatures`), so that the imitation can make the teacher's
    sharp stop in the last decisions"""
    hand_features: bool | None = None
    """also give them the hand's offset from the target, (r(q) - r_tar) / 0.1 m, by forward kinematics inside
    the network (:class:`~wam_ofc_gym.policies.features.HandError`); needs --time-features; unset: the env's
    entry of :data:`ENV_DEFAULTS` (on for the 4-DoF arm, off for the 7-DoF arm), off with --no-time-features,
    and with --init-from the source network's own"""
    activation: str = "relu"
    """hidden-layer activation of the policy and value networks: "relu" (fits the teacher's reaches more
    closely than tanh) or "tanh" (SB3's default, what train/ppo.py uses)"""
    bc_batch: int = 256
    """minibatch size of the imitation and critic fits"""
    critic_episodes: int = 64
    """episodes of the imitating policy for the critic fit (0: skip)"""
    finetune_log_std: float = -3.0
    """log std of PPO's Gaussian policy at the start of fine-tuning (agent units)"""
    finetune_lr: float = 3e-5
    """PPO learning rate at the start of fine-tuning"""
    finetune_lr_final: float | None = 0.0
    """the learning rate falls linearly from --finetune-lr to this over --total-timesteps (equal values: constant)"""
    finetune_clip: float = 0.1
    """PPO clip range for fine-tuning"""
    finetune_target_kl: float = 0.01
    """PPO's target_kl for fine-tuning: stop an update's epochs once the KL divergence passes 1.5x this (0: off)"""
    finetune_gae_lambda: float = 1.0
    """PPO's GAE lambda for fine-tuning, in [0, 1]: 1 (Monte-Carlo advantages, returns-to-go minus the critic)
    is unbiased however far the critic, fitted to the deterministic imitation's returns and learning at PPO's
    small rate, is from the stochastic policy's returns; with 0.95 (hyperparams.yml's, the recipe before) the
    held-out median cost rose through fine-tuning for every seed, with 1 it stays flat"""
    finetune_kl_coef: float | None = None
    """weight β of the penalty β·KL(π ‖ π_imitation) in PPO's loss, nats per state (train/anchor.py; 0: plain
    PPO); unset: :data:`ENSEMBLE_KL_COEF` when --init-from is an ensemble (``train.ensemble``'s file, π_imitation
    the ensemble itself), else 0"""
    init_from: str | None = None
    """start the fine-tuning from another run's finished imitation (its run directory or ``agent_init.zip``:
    the imitating policy, log std and fitted critic), skipping the teacher, DAgger and the critic fit; with the
    same seed and env settings PPO then gives that run's own fine-tuning bit for bit, so fine-tuning settings
    can be compared from one imitation; or from any PPO agent ``.zip`` of the same env settings, e.g. an
    ensemble of ``train.ensemble`` (its own network; its critic fitted anew)"""


#: Per-env values of the options left unset (``None``). 4-DoF: the recipe's PPO fine-tuning, no augmentation (2
#: augmented labels made the selected agents' held-out mean worse or no better, the ``aug2`` rows of
#: ``reference/rl/recipe_ablation/``). 7-DoF: the imitation alone with 2 augmented labels per state. There DAgger's
#: student rollouts diverge; the augmented labels lowered the imitation's held-out mean cost from 7088 to 1876
#: (seed 1 before the warm-start fix, ``reference/rl/wam7_augment/`` ``aug0`` / ``aug2``), and PPO
#: from a 7-DoF imitation raised it (the earlier ``guided_wam7_s1`` run: 18869 at the imitation, 122328 at 400k, in
#: its ``agents/guided_wam7_s1.train.json`` before commit de898b8 replaced the agent). ``bc_normalize`` is off on both:
#: on the 7-DoF arm it lowered seed 1's held-out mean but raised its median and paper-target costs
#: (``reference/rl/wam7_norm/``). ``hand_features`` and ``target_margin`` (25 mm) on the 4-DoF arm: with both, seeds 1-3
#: are within 1.2x of ILQG on the paper's targets and have lower held-out means than every other recipe
#: (``reference/rl/recipe_ablation/`` ``margin``, the shipped ``guidedmargin_wam4_sN``); the offset alone (``hand``) met
#: the first and not the second. Both off on the 7-DoF arm: the offset did not stop its students diverging, and the
#: margin was not tried there.
ENV_DEFAULTS = {"WamReach4-v0": {"total_timesteps": 1200000, "augment": 0, "bc_normalize": False,
                                 "hand_features": True, "target_margin": 0.025},
                "WamReach7-v0": {"total_timesteps": 0, "augment": 2, "bc_normalize": False,
                                 "hand_features": False, "target_margin": 0.0}}

#: ``--finetune-kl-coef`` of a run fine-tuned from an ensemble. Measured from the shipped 4-DoF ensembles with
#: their own PPO seeds (``reference/rl/ensftkl/`` against plain PPO's ``reference/rl/ensft/``): β = 0.1 lowered the
#: selected and the last checkpoint's held-out mean on average, and for seed 1, whose plain fine-tuning never
#: beat its start and ended with reaches that blow up, its last checkpoint was its best with PPO seed 1 (with PPO
#: seed 101 it still had blow-ups in mid-run, fewer than plain PPO's); β = 0.01 did not stop the blow-ups, β = 1
#: did not either and ended worse. From a plain imitation, plain PPO (β = 0) repaired reaches that a KL penalty kept
#: (``reference/rl/finetune_ablation/``), so β = 0 stays the default there.
ENSEMBLE_KL_COEF = 0.1


def resolve_env_defaults(args: Args) -> Args:
    """``args`` with its unset values taken from :data:`ENV_DEFAULTS` (an env without an entry gets the 4-DoF
    arm's), except that an unset ``hand_features`` is off without the time features and is the source network's
    with ``init_from``, where an unset ``target_margin`` is 0 (the recipe of the runs it starts from); negative
    ``total_timesteps`` / ``augment`` are a ``ValueError``."""
    defaults = dict(ENV_DEFAULTS.get(args.env_id, ENV_DEFAULTS["WamReach4-v0"]))
    if not args.time_features:
        defaults["hand_features"] = False
    if args.init_from is not None:
        from train.init_from import source_has_hand

        defaults.update(hand_features=source_has_hand(Path(args.init_from)), target_margin=0.0)
    out = dataclasses.replace(args, **{k: v for k, v in defaults.items() if getattr(args, k) is None})
    for name in ("total_timesteps", "augment"):
        if getattr(out, name) < 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(out, name)!r}")
    return out


#: ``--activation`` -> the ``torch.nn`` class of the hidden layers (both load with ``SB3Policy.load``'s safe loader).
ACTIVATIONS = {"relu": "ReLU", "tanh": "Tanh"}


def make_pretrain(args: Args):
    """The ``pretrain`` hook of :func:`train.common.train`: teacher, DAgger, critic fit; returns its stats."""

    if args.init_from is not None:
        return pretrain_from(Path(args.init_from), args)
    where = teacher_where(args.workers, args.scheduler)  # checked before any training

    def pretrain(model, spec, run: Path) -> dict:
        import torch

        rng = np.random.default_rng(args.seed)
        # the teacher's targets come from the run's generator (its DAgger episodes continue it) unless
        # --teacher-seed names another; then DAgger's generator is the run's own, untouched by the draw
        same = args.teacher_seed is None or args.teacher_seed == args.seed
        t_rng = rng if same else np.random.default_rng(args.teacher_seed)
        t0 = time.time()
        reserve = args.hard_targets * max(0, args.dagger_rounds - 1)
        teacher = Teacher(spec, args.n_targets, t_rng, **where, refine=args.teacher_refine, design=args.target_design,
                          reserve=reserve, guard=args.teacher_guard, margin=args.target_margin)
        t_plan = time.time() - t0
        costs = np.array(teacher.plan_costs)
        print(json.dumps({"teacher": {"plan_time_s": round(t_plan, 1), "plan_cost_median": round(float(np.median(costs)), 2),
                                      "plan_cost_max": round(float(costs.max()), 2), "replanned": teacher.replanned,
                                      "guarded": teacher.guarded}}),
              flush=True)
        policy = model.policy

        student = mean_action(policy)
        actor = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
        data_o, data_a, rounds = [], [], []
        scale = inv = None  # --bc-normalize: per-joint label scales from round 0's teacher labels, their inverses
        hard_rng = np.random.default_rng([args.seed, HARD_STREAM])  # its own stream: off, the run is unchanged
        augment = (args.augment, (args.augment_q_std, args.augment_qd_std))
        for r in range(args.dagger_rounds):
            hard = {}
            if r >= 1 and args.hard_targets > 0:
                first = len(teacher.targets)
                hard = _add_hard_targets(teacher, student, args.hard_targets, args.hard_candidates, hard_rng)
                o, a, _ = teacher.rollouts(None, args.episodes_per_target, rng, 0.0, 1.0, *augment, first=first)
                data_o.append(o)
                data_a.append(a)
            o, a, cost = teacher.rollouts(None if r == 0 else student, args.episodes_per_target, rng,
                                          args.action_noise, args.dagger_beta ** r, *augment)
            data_o.append(o)
            data_a.append(a)
            O = torch.as_tensor(np.concatenate(data_o), dtype=torch.float32)
            A = torch.as_tensor(np.concatenate(data_a), dtype=torch.float32)
            if r == 0 and args.bc_normalize:
                scale = bc_scale(data_a[0])
                inv = torch.as_tensor(1.0 / scale, dtype=torch.float32)

            def bc_loss(idx):
                err = policy.get_distribution(O[idx]).distribution.mean - A[idx]
                return ((err if inv is None else err * inv) ** 2).mean()

            loss = fit(actor, bc_loss, len(O), args.bc_steps, args.bc_batch, args.bc_lr, args.seed + r, cosine=True)
            worst = sorted(teacher.episode_costs, key=lambda e: -e[1])[:WORST_EPISODES]
            rounds.append({"round": r, "rollout": "teacher" if r == 0 else "student", "rollout_mean_cost": round(cost, 1),
                           "worst_episodes": [[int(i), round(float(c), 1)] for i, c in worst],
                           "samples": int(len(O)), "bc_mse": loss, **hard})
            print(json.dumps({"dagger": rounds[-1]}), flush=True)

        with torch.no_grad():
            policy.log_std.fill_(args.finetune_log_std)
        model.save(run / "agent_bc.zip")
        spec.save(run / "agent_bc.zip")

        critic = fit_critic(policy, spec, student, teacher.targets, rng, args) if args.critic_episodes > 0 else None
        model.save(run / "agent_init.zip")  # PPO's starting point (--init-from)
        spec.save(run / "agent_init.zip")
        return {"targets": teacher.targets.round(6).tolist(), "plan_time_s": round(t_plan, 1), "replanned": teacher.replanned,
                "guarded": teacher.guarded, "plan_cost_mean": round(float(np.mean(teacher.plan_costs)), 2), "dagger": rounds,
                "bc_scale": None if scale is None else np.round(scale, 5).tolist(),
                "critic_mse": critic}

    return pretrain


#: Costliest episodes of each DAgger round recorded as [target index, total cost] (``worst_episodes`` of its
#: ``summary.json`` entry): a teacher target whose own reach fails shows in round 0.
WORST_EPISODES = 3


#: Second seed word of the generator of ``--hard-targets``' candidates and their episodes (with the run's seed).
HARD_STREAM = 0x4A7D


def _add_hard_targets(teacher: Teacher, student, n: int, n_candidates: int, rng: np.random.Generator) -> dict:
    """Score ``student`` (``obs -> agent action``) on ``n_candidates`` fresh targets drawn with ``rng`` from the
    training box (one perturbed episode each, :meth:`Teacher.student_costs`) and add the ``n`` costliest to
    ``teacher``'s set (planned there); returns the round's record (candidate costs, the added targets' costs,
    planning time, s)."""
    from wam_ofc_gym.tasks import random_positions

    cand = random_positions(n_candidates, rng)
    costs = teacher.student_costs(student, cand, [int(s) for s in rng.integers(2**31, size=n_candidates)])
    worst = np.argsort(costs)[::-1][:n]
    t0 = time.time()
    before = len(teacher.plan_costs)
    teacher.add_targets(cand[worst])
    return {"hard_added": len(worst), "hard_candidate_median_cost": round(float(np.median(costs)), 1),
            "hard_added_costs": [round(float(c), 1) for c in costs[worst]],
            "hard_plan_costs": [round(float(c), 2) for c in teacher.plan_costs[before:]],
            "hard_plan_time_s": round(time.time() - t0, 1)}


def main(argv: list[str] | None = None, args: Args | None = None):
    """Parse ``argv`` (or take ``args``), imitate ILQG, fine-tune; returns (model, run directory, summary)."""
    from stable_baselines3 import PPO

    args = resolve_env_defaults(parse_args(Args, argv) if args is None else args)
    import torch

    if args.activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {list(ACTIVATIONS)}, got {args.activation!r}")
    from wam_ofc_gym.tasks import TARGET_DESIGNS

    if args.target_design not in TARGET_DESIGNS:
        raise ValueError(f"target_design must be one of {list(TARGET_DESIGNS)}, got {args.target_design!r}")
    check_float(args.finetune_gae_lambda, "finetune_gae_lambda", low=0.0, high=1.0)
    from wam_ofc_gym.tasks import MAX_TARGET_MARGIN

    check_float(args.target_margin, "target_margin", low=0.0, high=MAX_TARGET_MARGIN)
    if args.hard_targets < 0 or args.hard_candidates < max(1, args.hard_targets):
        raise ValueError(f"hard_targets must be >= 0 and hard_candidates >= max(1, hard_targets), got "
                         f"{args.hard_targets!r} and {args.hard_candidates!r}")
    # ALGO LOGIC: PPO from hyperparams.yml, with the fine-tuning overrides
    policy_kwargs = ppo_policy_kwargs(args.hyperparams, args.env_id, args.time_features, args.hand_features,
                                      activation_fn=getattr(torch.nn, ACTIVATIONS[args.activation]))
    if args.init_from is not None:  # an ensemble brings its own network
        policy_kwargs = init_policy_kwargs(Path(args.init_from), policy_kwargs)
    if args.finetune_kl_coef is None:  # recorded resolved in args.json
        kl = ENSEMBLE_KL_COEF if is_ensemble(policy_kwargs) else 0.0
        args = dataclasses.replace(args, finetune_kl_coef=kl)
    from train.anchor import check_weight

    check_weight("finetune_kl_coef", args.finetune_kl_coef)
    lr = args.finetune_lr
    if args.finetune_lr_final is not None:
        from stable_baselines3.common.utils import LinearSchedule

        lr = LinearSchedule(args.finetune_lr, args.finetune_lr_final, 1.0)  # over the whole total_timesteps
    override = {"learning_rate": lr, "clip_range": args.finetune_clip, "policy_kwargs": policy_kwargs,
                "gae_lambda": args.finetune_gae_lambda}
    if args.finetune_target_kl > 0:
        override["target_kl"] = args.finetune_target_kl
    pretrain = make_pretrain(args)
    if args.finetune_kl_coef != 0:  # PPO with a KL penalty toward the imitation, frozen once it is done
        from train.anchor import AnchoredPPO

        imitate = pretrain

        def pretrain(model, spec, run):
            out = imitate(model, spec, run)
            model.set_reference()
            return out

        return train(args, "ppo", AnchoredPPO, {**override, "kl_coef": args.finetune_kl_coef}, pretrain=pretrain)
    return train(args, "ppo", PPO, override, pretrain=pretrain)


if __name__ == "__main__":
    main()
