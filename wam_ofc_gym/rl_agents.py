"""The RL agents of a reproduction (``wam-ofc reproduce --rl``): agent files found, named and checked."""

from __future__ import annotations

import os
import re
from pathlib import Path


def checkpoint_decisions(name: str) -> int | None:
    """The agent decisions of a training checkpoint's file name (``agent_300000_steps.zip`` or
    ``checkpoints/agent_300000_steps.zip`` -> 300000); ``None`` for any other file (``agent_bc.zip``, ``agent.zip``)."""
    found = re.findall(r"_(\d+)_steps", name)
    return int(found[0]) if found else None


def from_agent_file(init_from) -> bool:
    """True when a run's ``--init-from`` (its ``pretrain`` record's ``init_from``) is an agent ``.zip`` (a shipped
    agent or ensemble), which is itself the run's start, and not a run's ``agent_init.zip`` (an imitation)."""
    src = Path(init_from or "")
    return src.suffix == ".zip" and src.name != "agent_init.zip"


def rl_controller_name(path: str | os.PathLike) -> str:
    """The result key of an RL agent in ``results.json``: ``"rl:"`` + the file's stem (``agents/ppo_s1.zip`` ->
    ``"rl:ppo_s1"``)."""
    return "rl:" + Path(path).stem


def rl_agents(rl_model, *, trusted: bool = False, env_ids=None) -> list[dict]:
    """The RL agents of :func:`reproduce`'s ``rl_model`` (``None``, a path, a directory or a sequence of them):
    one ``{"name", "path", "env_id", "sha256", "bytes"}`` per agent file, each loaded (and so checked) now.

    Raises:
        ValueError: a missing file, a directory without ``*.zip``, two agents with one name, an agent that
            does not load, or (with ``env_ids``) one trained on an env none of the tasks uses.
    """
    import hashlib

    from .policies.sb3 import SB3Policy

    if rl_model is None:
        return []
    items = [rl_model] if isinstance(rl_model, (str, os.PathLike)) else list(rl_model)
    files: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.zip"))
            if not found:
                raise ValueError(f"rl_model: the directory {p} holds no agent .zip")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise ValueError(f"rl_model: no agent file or directory {p}")
    agents, names = [], {}
    for f in files:
        name = rl_controller_name(f)
        if name in names:
            raise ValueError(f"rl_model: {f} and {names[name]} would both be the controller {name!r}; rename one")
        names[name] = f
        env_id = SB3Policy.load(f, trusted=trusted).spec.env_id  # the whole agent checked now
        if env_ids is not None and env_id not in env_ids:
            raise ValueError(f"rl_model {f} was trained on {env_id!r}, which none of the tasks uses ({sorted(env_ids)})")
        data = f.read_bytes()
        agents.append({"name": name, "path": str(f), "env_id": env_id, "sha256": hashlib.sha256(data).hexdigest(),
                       "bytes": len(data)})
    return agents
