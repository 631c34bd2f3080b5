"""``train/guided.py --init-from``: fine-tune from a finished imitation's ``agent_init.zip`` or from any agent
``.zip`` (a shipped agent, a ``train.ensemble`` output), with the source's network when it is an ensemble."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from train.imitation import fit_critic, mean_action


def agent_file(source: Path) -> Path:
    """The agent file ``--init-from`` names: a run directory's ``agent_init.zip``, or ``source`` itself."""
    return source / "agent_init.zip" if source.is_dir() else source


def source_policy_kwargs(source: Path) -> dict | None:
    """The SB3 policy kwargs of ``--init-from``'s agent, read without unpickling (``{}`` when it saved none);
    ``None`` for a missing file (:func:`pretrain_from` names the argument). ``source``: a run directory (its
    ``agent_init.zip``) or an agent ``.zip``."""
    from stable_baselines3 import PPO

    from wam_ofc_gym.policies import sb3_zip

    path = agent_file(source)
    if not path.is_file():
        return None
    return sb3_zip.custom_objects(sb3_zip.read_data(path), PPO, path).get("policy_kwargs") or {}


def init_policy_kwargs(source: Path, default: dict | None) -> dict | None:
    """The policy kwargs of ``--init-from``'s agent (:func:`source_policy_kwargs`) when it is an ensemble
    (``train.ensemble``: an :class:`~wam_ofc_gym.policies.features.EnsembleFeatures` extractor, ``net_arch``
    empty); else, or for a missing file, ``default`` (the source must then have this run's network:
    ``set_parameters`` checks)."""
    kwargs = source_policy_kwargs(source)
    return kwargs if is_ensemble(kwargs) else default


def source_has_hand(source: Path) -> bool:
    """Whether ``--init-from``'s agent (:func:`source_policy_kwargs`) has the hand's offset among its features, in
    its own time-to-go features or an ensemble's (``False`` for a missing file)."""
    fx = (source_policy_kwargs(source) or {}).get("features_extractor_kwargs") or {}
    return (fx.get("time_features") or fx).get("hand") is not None


def is_ensemble(policy_kwargs: dict | None) -> bool:
    """True when ``policy_kwargs`` (SB3's) name an :class:`~wam_ofc_gym.policies.features.EnsembleFeatures`
    extractor, i.e. a ``train.ensemble`` network."""
    fx = (policy_kwargs or {}).get("features_extractor_class")
    return fx is not None and fx.__name__ == "EnsembleFeatures"


def pretrain_from(source: Path, args):
    """The ``pretrain`` hook of ``--init-from``: load ``agent_init.zip`` of a finished imitation (a run directory
    or the file) into the model, after checking that its env settings are this run's, and set the policy's log
    std to ``args.finetune_log_std`` (the source's own when it is the same); its imitation record and
    ``agent_bc.zip`` are copied into the new run (so ``train.select`` and ``train.ship`` see the imitation).

    Any other agent ``.zip`` (a shipped agent, a ``train.ensemble`` output) is itself the starting point and is
    copied in as ``agent_bc.zip``. An ensemble keeps its actor and critic apart (:func:`train.ensemble.keep_blocks`)
    and gets its critic fitted to its own returns (its value network is its first member's), in
    ``args.critic_episodes`` episodes to ``args.n_targets`` targets of the training box drawn with the seed."""
    import shutil

    from wam_ofc_gym.wrappers import RLEnvSpec

    path = agent_file(source)
    if not path.is_file():
        raise ValueError(f"init_from must be a guided run directory holding agent_init.zip, or an agent .zip; "
                         f"{str(source)!r} is neither")
    src_spec = RLEnvSpec.load(path)

    def pretrain(model, spec, run: Path) -> dict:
        if src_spec != spec:
            raise ValueError(f"init_from {str(path)!r} was trained on other env settings: {src_spec} "
                             f"against this run's {spec}")
        import torch

        model.set_parameters(str(path), exact_match=True, device="cpu")  # weights only, no unpickling
        with torch.no_grad():
            model.policy.log_std.fill_(args.finetune_log_std)
        from wam_ofc_gym.policies.features import EnsembleFeatures

        ensemble = isinstance(model.policy.features_extractor, EnsembleFeatures)  # init_policy_kwargs' network
        if ensemble:
            from train.ensemble import keep_blocks

            keep_blocks(model.policy)
            if args.critic_episodes > 0:
                from wam_ofc_gym.tasks import target_set

                rng = np.random.default_rng(args.seed)
                targets = target_set(args.n_targets, rng, args.target_design, args.target_margin)
                critic_mse = fit_critic(model.policy, spec, mean_action(model.policy), targets, rng, args)
            model.save(run / "agent_init.zip")  # PPO's starting point: the ensemble with its own critic
            spec.save(run / "agent_init.zip")
        record = path.parent / "pretrain.json"
        pre = json.loads(record.read_text()) if record.is_file() and path.name == "agent_init.zip" else {}
        # a run's imitation (agent_bc.zip) and starting point beside its agent_init.zip; any other agent file
        # (a shipped agent, an ensemble) is itself the starting point, so train.select scores it as the imitation
        sources = ({name: path.parent / name for name in ("agent_bc.zip", "agent_init.zip")}
                   if path.name == "agent_init.zip" else {"agent_bc.zip": path} if ensemble
                   else {"agent_bc.zip": path, "agent_init.zip": path})
        for name, src in sources.items():
            if src.is_file() and src.resolve() != (run / name).resolve():
                shutil.copyfile(src, run / name)
                spec.save(run / name)
        # train() replaces wall_time_s by this run's (loading only); the imitation's own stays beside it
        if ensemble and args.critic_episodes > 0:
            pre = {**pre, "critic_mse": critic_mse}
        return {**pre, "init_from": str(path),
                "imitation_wall_time_s": pre.get("imitation_wall_time_s", pre.get("wall_time_s"))}

    return pretrain
