"""Boilerplate shared by ``train/sac.py`` and ``train/ppo.py`` (TRY NOT TO MODIFY: the algorithms are there).

* :func:`parse_args`: argparse from a dataclass, help from the docstring under each field (like tyro).
* :func:`load_hyperparams`: the zoo-style ``train/hyperparams.yml`` entry of an env id and algorithm.
* :func:`make_train_env` / :func:`make_eval_env`: vectorised envs (wrappers in :mod:`wam_ofc_gym.wrappers`).
* :func:`callbacks`: periodic evaluation on the paper's three targets (raw cost), checkpoints, wall-clock
  limit.
* :func:`train`: the whole run, given the SB3 class and its keyword arguments.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import os
import random
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wam_ofc_gym.config import check_float
from wam_ofc_gym.wrappers import DIR_SIDECAR, RLEnvSpec, check_torque_limit

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams.yml"

#: The training vector envs of :func:`make_train_env` (``--vec-env``).
VEC_ENVS = ("native", "dummy", "subproc")

#: The section IV-A targets used for evaluation (one eval env each).
PAPER_TARGETS = ("center", "left", "right")


@dataclass
class TrainArgs:
    """Arguments common to every training script (``None`` means: take it from hyperparams.yml)."""

    env_id: str = "WamReach4-v0"
    """registered env id (a key of hyperparams.yml)"""
    exp_name: str = ""
    """experiment name; the run directory is <run_dir>/<env_id>__<exp_name>__<seed>"""
    seed: int = 1
    """seed of python, numpy, torch, the envs and the action space"""
    total_timesteps: int | None = None
    """agent decisions (env steps, summed over the vectorised envs) to train for"""
    frame_skip: int | None = None
    """plant steps of 2 ms per decision (the reward integrates the cost over them)"""
    gravity_compensated: bool | None = None
    """agent torque relative to the gravity compensation g(q) (the cost counts the full torque)"""
    reward_scale: float | None = None
    """factor on the reward for learning only (evaluation and logs use the raw cost)"""
    torque_limit: list[float] | None = None
    """the agent's torque box, +-N m (relative to g(q) when gravity-compensated): one number for every joint or
    one per joint (--torque-limit 10 25 10 25 1.5 1.5 0.1); unset: hyperparams.yml's"""
    shaping: str | None = None
    """potential-based shaping for learning: "none", "position", "terminal", "ramp" or "hold" (exact for gamma = 1)"""
    shaping_anneal: float = 0.0
    """fraction in [0, 1] of --total-timesteps over which the shaping's weight falls linearly from 1 to 0 (each
    episode keeps the weight it starts with, so it still telescopes; :class:`ShapingAnneal`): the potential's
    early guidance, and the unshaped cost after it; 0: the full shaping throughout"""
    n_envs: int | None = None
    """number of vectorised training envs"""
    trial_noise: bool | None = None
    """training episodes carry the evaluation's trial variation (wam_ofc_gym.rollout.trial_perturbations:
    start-posture, start-speed and joint-torque noise), as the README's table and train.select score agents"""
    vec_env: str = "native"
    """"native" (the batched vector env, gym.make_vec(..., "vector_entry_point"); fastest), "dummy" (SB3's
    DummyVecEnv, one process, same numbers as native) or "subproc" (one process per env)"""
    eval_freq: int = 20000
    """evaluate on the paper's three targets every this many decisions"""
    checkpoint_freq: int = 100000
    """save a checkpoint every this many decisions (0: never)"""
    max_minutes: float = 0.0
    """stop training after this wall-clock time, min (0: no limit)"""
    torch_threads: int = 1
    """torch.set_num_threads (1 suits a shared 2-core machine)"""
    progress_bar: bool = True
    """show SB3's progress bar (needs tqdm and rich)"""
    run_dir: str = "runs"
    """parent directory of the run (git-ignored)"""
    hyperparams: str = str(HYPERPARAMS)
    """hyperparameter file (YAML, keyed by env id then algorithm)"""
    verbose: int = 0
    """SB3 verbosity (0, 1, 2)"""


def field_docs(cls) -> dict[str, str]:
    """Docstrings written under the fields of a dataclass (and its bases), by name."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                    docs[node.target.id] = nxt.value.value.strip()
    return docs


def parse_args(cls, argv: list[str] | None = None):
    """Parse ``argv`` into the dataclass ``cls``: one ``--flag-name`` per field, help from its docstring."""
    docs = field_docs(cls)
    parser = argparse.ArgumentParser(description=(cls.__doc__ or "").strip())
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        text = f"{docs.get(f.name, '')} (default: {default})"
        kind = str(f.type)
        if "bool" in kind:
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=text)
        elif kind.startswith("list[float]"):
            parser.add_argument(flag, dest=f.name, type=float, nargs="+", default=default, help=text)
        else:
            conv = int if kind.startswith("int") else float if kind.startswith("float") else str
            parser.add_argument(flag, dest=f.name, type=conv, default=default, help=text)
    return cls(**vars(parser.parse_args(argv)))


def load_hyperparams(path: str | Path, env_id: str, algo: str) -> dict:
    """The ``{env: {...}, algo: {...}, total_timesteps}`` entry of ``env_id`` / ``algo`` in ``path``.

    Raises:
        ValueError: the file has no entry for this env id or algorithm.
    """
    import yaml

    table = yaml.safe_load(Path(path).read_text())
    ids = sorted(k for k in table if k.endswith("-v0"))
    if env_id not in table:
        raise ValueError(f"{path} has no hyperparameters for env_id {env_id!r}; it has {ids}")
    if algo not in table[env_id]:
        raise ValueError(f"{path} has no {algo!r} entry for {env_id}; it has {sorted(table[env_id])}")
    return json.loads(json.dumps(table[env_id][algo]))  # a deep copy without YAML anchors' sharing


def ppo_policy_kwargs(hyperparams: str | Path, env_id: str, time_features: bool, hand_features: bool = False,
                      **extra) -> dict:
    """hyperparams.yml's PPO ``policy_kwargs`` of ``env_id``, updated by ``extra``, and with ``time_features`` the
    entries of :class:`~wam_ofc_gym.policies.features.TimeToGoFeatures` for that env (train/ppo.py, train/guided.py),
    with ``hand_features`` also the hand's offset from the target (:class:`~wam_ofc_gym.policies.features.HandError`).

    Raises:
        ValueError: ``hand_features`` without ``time_features`` (the offset is part of the time-to-go extractor)."""
    if hand_features and not time_features:
        raise ValueError("hand_features needs time_features (the hand's offset is part of TimeToGoFeatures)")
    kwargs = {**load_hyperparams(hyperparams, env_id, "ppo").get("algo", {}).get("policy_kwargs", {}), **extra}
    if time_features:
        import gymnasium as gym

        from wam_ofc_gym.policies.features import time_features_kwargs

        kwargs.update(time_features_kwargs(gym.make(env_id), hand=hand_features))
    return kwargs


def resolve(args: TrainArgs, hp: dict) -> dict:
    """The env settings: command-line values where given, else hyperparams.yml's ``env`` entry."""
    env = dict(hp.get("env", {}))
    env.setdefault("trial_noise", False)
    for key in ("frame_skip", "gravity_compensated", "reward_scale", "torque_limit", "shaping", "n_envs", "trial_noise"):
        if getattr(args, key) is not None:
            env[key] = getattr(args, key)
    total = args.total_timesteps if args.total_timesteps is not None else hp["total_timesteps"]
    return {**env, "total_timesteps": int(total)}


def _torque_limit(value):
    """hyperparams.yml's or the command line's torque limit as RLEnvSpec keeps it: ``None``, one float, or a
    list of one float per joint (a one-entry list from ``--torque-limit X`` is the number X)."""
    if isinstance(value, (list, tuple)) and len(value) == 1:
        value = value[0]
    return check_torque_limit(value)


def seed_everything(seed: int, torch_threads: int) -> None:
    """Seed python, numpy and torch; set torch's thread count."""
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(torch_threads)


def trial_noise_kwargs(spec: RLEnvSpec, trial_noise: bool) -> dict:
    """The env keyword arguments that give every episode of ``spec``'s env the trial variation
    (``{"perturbations": trial_perturbations(dof)}``), or ``{}`` for noise-free episodes."""
    if not trial_noise:
        return {}
    from wam_ofc_gym import ENV_IDS
    from wam_ofc_gym.rollout import trial_perturbations

    return {"perturbations": trial_perturbations(ENV_IDS[spec.env_id]["dof"])}


def make_train_env(spec: RLEnvSpec, n_envs: int, seed: int, vec_env: str = "native", trial_noise: bool = False):
    """``n_envs`` goal-conditioned training envs (random targets), seeded ``seed + i``, scaled reward;
    ``trial_noise``: every episode carries the trial variation (:func:`trial_noise_kwargs`; the saved
    :class:`~wam_ofc_gym.wrappers.RLEnvSpec` stays noise-free, so evaluation chooses its own noise).

    ``vec_env``: "native" (:func:`wam_ofc_gym.sb3_vec.make_rl_vec_env`: the arms of one vector env, the
    wrappers batched; for the same seed the numbers of "dummy"), "dummy" (SB3 ``DummyVecEnv`` of
    ``spec.make_env``) or "subproc" (``SubprocVecEnv``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {list(VEC_ENVS)}, got {vec_env!r}")
    noise = trial_noise_kwargs(spec, trial_noise)
    if vec_env == "native":
        from wam_ofc_gym.sb3_vec import make_rl_vec_env

        venv = make_rl_vec_env(spec, n_envs, monitor=True, scale_reward=True, **noise)
    else:
        thunks = [lambda: spec.make_env(monitor=True, scale_reward=True, **noise) for _ in range(n_envs)]
        venv = (DummyVecEnv if vec_env == "dummy" else SubprocVecEnv)(thunks)
    venv.seed(seed)
    return venv


def make_eval_env(spec: RLEnvSpec, targets=PAPER_TARGETS):
    """One env per paper target (fixed), raw reward, ``Monitor``-ed: an episode return is -(total cost)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    thunks = [lambda t=t: spec.make_env(monitor=True, scale_reward=False, target=t) for t in targets]
    return DummyVecEnv(thunks)


def check_shaping_anneal(args: TrainArgs, shaping: str) -> None:
    """``--shaping-anneal`` must be in [0, 1], and above 0 only with a shaping to anneal."""
    if check_float(args.shaping_anneal, "shaping_anneal", low=0.0, high=1.0) > 0 and shaping == "none":
        raise ValueError("shaping_anneal > 0 needs a shaping to anneal (--shaping position, terminal, ramp or hold), "
                         "got shaping 'none'")


def shaping_anneal_callback(fraction: float, total: int):
    """An SB3 callback that, at each rollout's start, sets the training env's shaping weight to
    max(0, 1 - decisions / (fraction * total)) (``set_shaping_weight`` of :class:`~wam_ofc_gym.sb3_vec.Sb3RLVecEnv`
    or, through ``env_method``, of each arm's :class:`~wam_ofc_gym.shaping.PotentialShaping`)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ShapingAnneal(BaseCallback):
        """The shaping's weight, linear from 1 at the start to 0 at ``fraction`` of ``total`` decisions."""

        def weight(self) -> float:
            return max(0.0, 1.0 - self.num_timesteps / (fraction * total))

        def _on_rollout_start(self) -> None:
            env, w = self.training_env, self.weight()
            if hasattr(env, "set_shaping_weight"):
                env.set_shaping_weight(w)
            else:
                env.env_method("set_shaping_weight", w)
            self.logger.record("train/shaping_weight", w)

        def _on_step(self) -> bool:
            return True

    return ShapingAnneal()


def callbacks(args: TrainArgs, spec: RLEnvSpec, run: Path, n_envs: int, total: int):
    """EvalCallback (paper targets, raw cost), CheckpointCallback, a wall-clock limit and, with
    ``--shaping-anneal`` > 0, the shaping's schedule over ``total`` decisions."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    class WallClockLimit(BaseCallback):
        """Stop training after ``minutes`` of wall-clock time."""

        def __init__(self, minutes: float):
            super().__init__()
            self.minutes = minutes
            self.t0 = time.time()

        def _on_step(self) -> bool:
            return self.minutes <= 0 or (time.time() - self.t0) < 60.0 * self.minutes

    eval_env = make_eval_env(spec)
    cbs = [
        EvalCallback(
            eval_env, n_eval_episodes=len(PAPER_TARGETS), eval_freq=max(args.eval_freq // n_envs, 1),
            deterministic=True, best_model_save_path=str(run), log_path=str(run), verbose=1,
        ),
        WallClockLimit(args.max_minutes),
    ]
    if args.checkpoint_freq > 0:
        cbs.append(CheckpointCallback(max(args.checkpoint_freq // n_envs, 1), str(run / "checkpoints"), name_prefix="agent"))
    if args.shaping_anneal > 0:
        cbs.append(shaping_anneal_callback(args.shaping_anneal, total))
    return cbs


def tensorboard_dir(run: Path) -> str | None:
    """The TensorBoard log directory if tensorboard is installed, else ``None`` (no TB logs)."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(run / "tb")


def train(args: TrainArgs, algo: str, algo_cls, algo_kwargs_override: dict | None = None, pretrain=None):
    """Run one training: build envs from hyperparams.yml + ``args``, learn, save ``<run>/agent.zip``.

    ``pretrain(model, spec, run) -> dict``, if given, runs after the model is built and before ``learn``
    (``train/guided.py``: imitation of ILQG); its dict is stored under ``"pretrain"`` in ``summary.json``.

    Writes into the run directory: ``agent.zip`` (final model), ``best_model.zip`` (best evaluation),
    ``checkpoints/``, one JSON sidecar ``rl_spec.json`` (env id, frame_skip, wrappers, obs/action sizes:
    :class:`~wam_ofc_gym.wrappers.RLEnvSpec`) plus ``agent.json``, ``evaluations.npz`` (raw returns on the
    paper targets), ``args.json`` and ``summary.json`` (steps, wall time, steps/s).

    Returns:
        (model, run directory, summary dict).
    """
    hp = load_hyperparams(args.hyperparams, args.env_id, algo)
    env_cfg = resolve(args, hp)
    check_shaping_anneal(args, str(env_cfg.get("shaping", "none")))  # before the run directory is made
    algo_kwargs = {**hp.get("algo", {}), **(algo_kwargs_override or {})}
    seed_everything(args.seed, args.torch_threads)
    name = "__".join(filter(None, [args.env_id, args.exp_name or algo, str(args.seed)]))
    run = Path(args.run_dir) / name
    run.mkdir(parents=True, exist_ok=True)

    spec = RLEnvSpec(
        env_id=args.env_id, frame_skip=int(env_cfg["frame_skip"]), gravity_compensated=bool(env_cfg["gravity_compensated"]),
        reward_scale=float(env_cfg["reward_scale"]), algo=algo, env_kwargs={"target": "random"},
        torque_limit=_torque_limit(env_cfg.get("torque_limit")),
        shaping=str(env_cfg.get("shaping", "none")),
    )
    n_envs = int(env_cfg["n_envs"])
    venv = make_train_env(spec, n_envs, args.seed, args.vec_env, bool(env_cfg["trial_noise"]))
    spec.obs_dim, spec.act_dim = int(venv.observation_space.shape[0]), int(venv.action_space.shape[0])
    spec.write(run / DIR_SIDECAR)  # sidecar for best_model.zip (directory fallback)
    (run / "checkpoints").mkdir(exist_ok=True)
    spec.write(run / "checkpoints" / DIR_SIDECAR)
    spec.save(run / "agent.zip")
    command = f"python -m train.{Path(sys.argv[0]).stem} " + " ".join(sys.argv[1:])  # as typed, for the record
    (run / "args.json").write_text(json.dumps({"command": command, "args": dataclasses.asdict(args), "env": env_cfg,
                                               "algo": algo_kwargs}, indent=2, default=str) + "\n")
    print(f"run {run}: {json.dumps(env_cfg)}\n{algo}: {json.dumps(algo_kwargs, default=str)}", file=sys.stderr)

    model = algo_cls("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=args.verbose,
                     tensorboard_log=tensorboard_dir(run), **algo_kwargs)
    pre = None
    if pretrain is not None:
        t_pre = time.time()
        pre = {**pretrain(model, spec, run), "wall_time_s": round(time.time() - t_pre, 1)}
        (run / "pretrain.json").write_text(json.dumps(pre, indent=1) + "\n")  # also for a run stopped later
    t0 = time.time()
    if env_cfg["total_timesteps"] > 0:
        model.learn(env_cfg["total_timesteps"], callback=callbacks(args, spec, run, n_envs, env_cfg["total_timesteps"]),
                    progress_bar=args.progress_bar)
    wall = max(time.time() - t0, 1e-9)
    model.save(run / "agent.zip")
    summary = {
        "run": str(run), "algo": algo, "env_id": args.env_id, "decisions": int(model.num_timesteps),
        "plant_steps": int(model.num_timesteps) * spec.frame_skip, "wall_time_s": round(wall, 1),
        "decisions_per_s": round(model.num_timesteps / wall, 1), "torch_threads": args.torch_threads,
        "n_envs": n_envs, "pid": os.getpid(), "loadavg_1min": round(os.getloadavg()[0], 2),
    }
    if pre is not None:
        summary["pretrain"] = pre
    (run / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    venv.close()
    return model, run, summary
