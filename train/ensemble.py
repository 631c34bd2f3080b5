"""Average several PPO agents of one env into one SB3 agent: the ensemble's mean action, as one network.

    python -m train.ensemble RUN_A RUN_B [...] --out runs/WamReach4-v0__ensemble__3

Each member is a run directory (its ``agent_selected.zip`` when ``train.select`` has run, else its
``agent_bc.zip``) or an agent ``.zip``. Imitations of one teacher by other network inits and DAgger episodes
(``train.guided --teacher-seed S --seed N``) err in different places of the training box, so their mean errs
less. The members' policy networks (same activation and features; any depths and widths) become one network
whose mean action is exactly the mean of theirs (:func:`combine`): an
:class:`~wam_ofc_gym.policies.features.EnsembleFeatures` extractor holds each member's hidden layers once
(and the first member's value network), and the output layer is the members' output layers side by side
divided by their number. The value network and the Gaussian's log std are the first member's. The result is a
PPO ``MlpPolicy`` agent whose extractor the safe loader knows, so ``SB3Policy.load``, ``train.select``,
``train.ship`` and ``wam-ofc reproduce --rl`` take it.

Writes into ``--out``: ``agent.zip`` (with its sidecar), ``args.json`` (the command and the members) and
``summary.json`` (the members' training summed: PPO decisions trained and in the selected members, PPO and
imitation wall times); then
``python -m train.select OUT`` scores it on the held-out targets.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from train.ship import _decisions, imitation_wall_time


def member_file(path: str | Path) -> Path:
    """The agent file of a member given as a run directory (``agent_selected.zip``, else ``agent_bc.zip``) or
    a ``.zip``; ``ValueError`` when there is none."""
    path = Path(path)
    if path.is_dir():
        for name in ("agent_selected.zip", "agent_bc.zip"):
            if (path / name).is_file():
                return path / name
        raise ValueError(f"member {path} has neither agent_selected.zip nor agent_bc.zip")
    if not path.is_file() or path.suffix != ".zip":
        raise ValueError(f"member {path} is neither a run directory nor an agent .zip")
    return path


def _linears(seq) -> list:
    from torch import nn

    return [m for m in seq if isinstance(m, nn.Linear)]


def _structure(policy) -> tuple:
    """What members must share: activation, features extractor and its settings."""
    return (policy.activation_fn.__name__, type(policy.features_extractor).__name__,
            json.dumps(policy.features_extractor_kwargs, sort_keys=True, default=str))


def _check_member(i: int, model, base) -> None:
    """``ValueError`` unless member ``i`` can join ``base`` (member 0) in an ensemble."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from wam_ofc_gym.policies.features import TimeToGoFeatures

    pol = model.policy
    if not isinstance(pol.features_extractor, (TimeToGoFeatures, FlattenExtractor)) or not pol.share_features_extractor:
        raise ValueError(f"member {i} has a {type(pol.features_extractor).__name__} features extractor "
                         f"(shared: {pol.share_features_extractor}); train.ensemble combines agents with the shared "
                         "time-to-go features or none (an ensemble is not a member)")
    if model.observation_space != base.observation_space or model.action_space != base.action_space:
        raise ValueError(f"member {i} has other observation/action spaces than member 0")
    if _structure(pol) != _structure(base.policy):
        raise ValueError(f"member {i}'s network (activation, features) differs from member 0's: "
                         f"{_structure(pol)} against {_structure(base.policy)}")


def combine(models: list):
    """One PPO model whose policy mean is the mean of the ``models``' policy means (the first model, changed in
    place and returned).

    Args:
        models: K >= 1 SB3 PPO models with ``MlpPolicy`` of the same observation/action spaces, activation and
            features (the time-to-go features with the same settings, or none); depths and widths may differ.

    Returns:
        The first model with an :class:`~wam_ofc_gym.policies.features.EnsembleFeatures` extractor holding
        each member's hidden layers and the first member's value network, and ``net_arch = {"pi": [], "vf":
        []}``: its ``action_net`` is the members' output layers side by side divided by K, its ``value_net``
        the first member's. For any observation (n, obs_dim) the distribution mean (n, act_dim), agent units,
        equals the members' mean to float32 rounding; value and log std are the first member's.

    Raises:
        ValueError: no models, or members with other spaces, activation or features.
    """
    import torch

    from wam_ofc_gym.policies.features import EnsembleFeatures, TimeToGoFeatures

    if not models:
        raise ValueError("members: give at least one agent")
    base = models[0]
    for i, m in enumerate(models):
        _check_member(i, m, base)
    pols = [m.policy for m in models]
    nets = [p.mlp_extractor.policy_net for p in pols]
    value = pols[0].mlp_extractor.value_net
    fx = pols[0].features_extractor
    fx_kwargs = {"hidden": [[lin.out_features for lin in _linears(n)] for n in nets],
                 "value_hidden": [lin.out_features for lin in _linears(value)],
                 "activation": pols[0].activation_fn.__name__,
                 "time_features": dict(pols[0].features_extractor_kwargs) if isinstance(fx, TimeToGoFeatures) else None}
    kwargs = {**base.policy_kwargs, "net_arch": {"pi": [], "vf": []}, "features_extractor_class": EnsembleFeatures,
              "features_extractor_kwargs": fx_kwargs}
    new = base.policy_class(base.observation_space, base.action_space, base.lr_schedule, **kwargs)
    k = len(models)
    with torch.no_grad():
        for dst, src in zip(new.features_extractor.members, nets):
            dst.load_state_dict(src.state_dict())
        new.features_extractor.value.load_state_dict(value.state_dict())
        n_value = fx_kwargs["value_hidden"][-1]
        new.action_net.weight.copy_(torch.cat([p.action_net.weight / k for p in pols]
                                              + [torch.zeros(new.action_net.weight.shape[0], n_value)], dim=1))
        new.action_net.bias.copy_(torch.stack([p.action_net.bias for p in pols]).mean(0))
        new.value_net.weight.zero_()
        new.value_net.weight[:, -n_value:] = pols[0].value_net.weight
        new.value_net.bias.copy_(pols[0].value_net.bias)
        new.log_std.copy_(pols[0].log_std)
    base.policy, base.policy_kwargs = new, kwargs
    return base


def keep_blocks(policy) -> int:
    """Keep an ensemble policy's actor and critic apart while PPO trains it (``train.guided --init-from`` an
    ensemble): gradient hooks zero the gradients of ``action_net``'s weights on the value network's features and of
    ``value_net``'s on the members' features, so those entries stay exactly 0 under Adam (no update from a zero
    gradient) and the value loss never reaches the members' layers, as with separate networks. Returns the number
    of value features (the last columns of the extractor's output).

    Raises:
        ValueError: ``policy``'s features extractor is not an
            :class:`~wam_ofc_gym.policies.features.EnsembleFeatures`.
    """
    import torch

    from wam_ofc_gym.policies.features import EnsembleFeatures

    fx = policy.features_extractor
    if not isinstance(fx, EnsembleFeatures):
        raise ValueError(f"keep_blocks takes an ensemble policy (EnsembleFeatures), got {type(fx).__name__}")
    n_value = _linears(fx.value)[-1].out_features
    n = policy.action_net.weight.shape[1]
    pi_mask = torch.ones(1, n)
    pi_mask[:, n - n_value:] = 0.0
    policy.action_net.weight.register_hook(lambda g: g * pi_mask)
    policy.value_net.weight.register_hook(lambda g: g * (1.0 - pi_mask))
    return n_value


def _record(file: Path) -> dict:
    """How a member was trained: from a shipped agent's ``<name>.train.json`` beside it, else from its run's
    ``args.json`` / ``summary.json`` / ``selection.json`` (fields ``None`` when absent). Times in s."""
    keys = ("command", "seed", "selected", "decisions", "selected_decisions", "ppo_wall_time_s",
            "imitation_wall_time_s", "plan_time_s")
    shipped = file.with_suffix(".train.json")
    if shipped.is_file():
        t = json.loads(shipped.read_text())
        t["imitation_wall_time_s"] = t.get("pretrain_wall_time_s")
        return {"file": str(file), **{k: t.get(k) for k in keys}}
    run = file.parent
    got = {n: json.loads((run / f"{n}.json").read_text()) for n in ("args", "summary", "selection")
           if (run / f"{n}.json").is_file()}
    summary = got.get("summary", {})
    pre = summary.get("pretrain", {})
    selected = got.get("selection", {}).get("selected", file.name) if file.name == "agent_selected.zip" else file.name
    return {"file": str(file), "command": got.get("args", {}).get("command"),
            "seed": got.get("args", {}).get("args", {}).get("seed"), "selected": selected,
            "decisions": summary.get("decisions"), "selected_decisions": _decisions(selected, summary.get("decisions")),
            "ppo_wall_time_s": summary.get("wall_time_s"),
            "imitation_wall_time_s": imitation_wall_time(pre) if pre else None, "plan_time_s": pre.get("plan_time_s")}


def main(argv=None) -> Path:
    """Command line: combine the members, write ``--out``; returns the ``agent.zip`` path."""
    from wam_ofc_gym.fileio import atomic_open
    from wam_ofc_gym.policies.sb3 import SB3Policy

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("members", nargs="+", help="run directories (agent_selected.zip, else agent_bc.zip) or agent .zip files")
    p.add_argument("--out", required=True, help="run directory to write (agent.zip, args.json, summary.json)")
    p.add_argument("--force", action="store_true", help="replace an agent.zip already in --out")
    a = p.parse_args(argv)
    out = Path(a.out)
    if (out / "agent.zip").exists() and not a.force:
        raise SystemExit(f"{out / 'agent.zip'} exists; --force replaces it")
    files = [member_file(m) for m in a.members]
    pols = [SB3Policy.load(f) for f in files]
    for i, pol in enumerate(pols):
        if pol.spec.algo != "ppo":
            raise ValueError(f"member {i} ({files[i]}) is a {pol.spec.algo} agent; train.ensemble combines PPO agents")
        if dataclasses.asdict(pol.spec) != dataclasses.asdict(pols[0].spec):
            raise ValueError(f"member {i} ({files[i]}) was trained with another env spec than member 0 ({files[0]})")
    model = combine([pol.model for pol in pols])
    records = [_record(f) for f in files]
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "agent.zip", "wb") as f:  # an earlier agent is replaced only by a complete file
        model.save(f)
    pols[0].spec.save(out / "agent.zip")

    def total(key: str) -> float:
        return round(float(sum(r[key] for r in records if r[key] is not None)), 1)

    command = "python -m train.ensemble " + " ".join(sys.argv[1:] if argv is None else argv)
    with atomic_open(out / "args.json", "w") as f:
        f.write(json.dumps({"command": command, "members": records,
                            "args": {"seed": records[0]["seed"], "env_id": pols[0].spec.env_id},
                            "env": {"total_timesteps": 0, "n_envs": 1}}, indent=2) + "\n")
    summary = {"run": str(out), "algo": "ppo", "env_id": pols[0].spec.env_id, "members": len(files),
               "decisions": int(total("decisions")), "selected_decisions": int(total("selected_decisions")),
               "wall_time_s": total("ppo_wall_time_s"), "decisions_per_s": 0.0,
               "torch_threads": 1, "n_envs": 1, "loadavg_1min": None,
               "pretrain": {"wall_time_s": total("imitation_wall_time_s"), "plan_time_s": total("plan_time_s")}}
    with atomic_open(out / "summary.json", "w") as f:
        f.write(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    return out / "agent.zip"


if __name__ == "__main__":
    main()
