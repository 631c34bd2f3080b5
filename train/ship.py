"""Copy a run's selected agent into the repository's ``agents/`` with its sidecar and a training record.

    python -m train.ship runs/WamReach4-v0__guided__1 --name guided_wam4_s1 [--out agents]

Writes ``<out>/<name>.zip`` (the run's ``agent_selected.zip``, byte for byte), ``<out>/<name>.json`` (its
:class:`~wam_ofc_gym.wrappers.RLEnvSpec` sidecar) and ``<out>/<name>.train.json``: how it was trained (the
command as typed, seed, decisions, wall times, decisions/s, the 1-minute load, the selected candidate and
its validation cost, the library versions; a run stopped before its planned decisions, without
``summary.json``, is recorded as such with the decisions of its last checkpoint: :func:`stopped_summary`).
``wam-ofc readme`` builds the README's agents table from these
records; ``wam-ofc reproduce --rl agents --tables-only`` evaluates the agents beside the other controllers.
An agent of 2 MB or more (the repository ships small files) is shipped without its optimizer's state
(:func:`without_optimizer_state`: Adam's moments, for resuming training, not for acting), and refused if it is
still that large; an existing name is refused unless ``--force``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import re
from pathlib import Path

import numpy as np

from train.select import checkpoints
from wam_ofc_gym.rl_agents import checkpoint_decisions, from_agent_file

#: Largest agent file shipped in the repository, bytes.
MAX_AGENT_BYTES = 2 * 1024 * 1024


def without_optimizer_state(data: bytes) -> bytes:
    """The SB3 agent zip ``data`` with its optimizers' per-parameter state (each ``*optimizer.pth`` entry: Adam's
    moments, twice the weights, used to resume training, never to act) emptied and their parameter groups kept;
    every other entry is copied unchanged. It loads as before, its optimizers then as fresh ones. ``ValueError``
    for a zip without an optimizer entry."""
    import io
    import zipfile

    import torch

    src, out = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
    if not any(n.endswith("optimizer.pth") for n in src.namelist()):
        raise ValueError("the agent zip has no optimizer state (*optimizer.pth)")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            raw = src.read(info.filename)
            if info.filename.endswith("optimizer.pth"):
                state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
                buf = io.BytesIO()
                torch.save({"state": {}, "param_groups": state["param_groups"]}, buf)
                raw = buf.getvalue()
            dst.writestr(info, raw)
    return out.getvalue()


def _decisions(file: str, final: int) -> int:
    """PPO decisions of a candidate file of train/select.py (``agent_bc.zip``: 0; ``agent.zip``: ``final``)."""
    steps = checkpoint_decisions(file)
    return steps if steps is not None else (0 if file == "agent_bc.zip" else final)


def source_record(pre: dict) -> dict:
    """The shipped record (``<name>.train.json``) of the agent file a run was fine-tuned from with ``--init-from``
    (a shipped agent or ensemble, not a run's ``agent_init.zip``); ``{}`` when there is none."""
    if not from_agent_file(pre.get("init_from")):
        return {}
    record = Path(pre["init_from"]).with_suffix(".train.json")
    return json.loads(record.read_text()) if record.is_file() else {}


def imitation_wall_time(pre: dict) -> float | None:
    """The imitation's wall time, s, of a run's ``pretrain`` record: its own, or for a run fine-tuned with
    ``--init-from`` the source imitation's (recorded as ``imitation_wall_time_s``, or read from the source run's
    ``pretrain.json`` for runs made before that was recorded, or from a shipped source agent's record, whose
    figure for an ensemble sums its members'); ``None`` when unknown."""
    if "init_from" not in pre:
        return pre.get("wall_time_s")
    if pre.get("imitation_wall_time_s") is not None:
        return pre["imitation_wall_time_s"]
    shipped = source_record(pre)
    if shipped:
        return shipped.get("pretrain_wall_time_s")
    record = Path(pre["init_from"]).parent / "pretrain.json"
    return json.loads(record.read_text()).get("wall_time_s") if record.is_file() else None


def stopped_summary(run: Path, args: dict) -> dict:
    """What ``summary.json`` would hold for a run stopped before its end (killed, so it never wrote one): its
    decisions are the last checkpoint's, its PPO wall time runs from ``agent_bc.zip`` (the end of the
    imitation) to that checkpoint's file time. The checkpoints before the stop are the ones the full run
    would have written (training is deterministic, and the learning-rate schedule depends only on the
    planned total)."""
    ckpts = checkpoints(run)
    if not ckpts:
        raise SystemExit(f"{run} has neither summary.json nor checkpoints")
    last = ckpts[-1]
    decisions = checkpoint_decisions(last.name)
    start = (run / "agent_bc.zip") if (run / "agent_bc.zip").is_file() else (run / "args.json")
    wall = last.stat().st_mtime - start.stat().st_mtime
    a = args["args"]
    pre_file = run / "pretrain.json"
    pre = json.loads(pre_file.read_text()) if pre_file.is_file() else \
        {"wall_time_s": round(start.stat().st_mtime - (run / "args.json").stat().st_mtime, 1)}  # to agent_bc.zip
    return {"env_id": a["env_id"], "algo": "ppo", "decisions": decisions, "pretrain": pre,
            "wall_time_s": round(wall, 1), "decisions_per_s": round(decisions / max(wall, 1e-9), 1),
            "n_envs": int(args["env"]["n_envs"]), "torch_threads": a["torch_threads"], "loadavg_1min": None,
            "stopped_early": True}


def training_record(run: Path, name: str, zip_bytes: bytes) -> dict:
    """The ``<name>.train.json`` record of ``run`` (its ``args.json``, ``summary.json``, ``selection.json``)."""
    import stable_baselines3
    import torch

    args = json.loads((run / "args.json").read_text())
    sel = json.loads((run / "selection.json").read_text())
    summary = stopped_summary(run, args) if not (run / "summary.json").is_file() else \
        json.loads((run / "summary.json").read_text())
    chosen = next(c for c in sel["candidates"] if c["file"] == sel["selected"])
    pre = summary.get("pretrain", {})
    decisions = summary["selected_decisions"] if summary.get("members") else \
        _decisions(sel["selected"], summary["decisions"])  # train.ensemble: its members' selected decisions summed
    curve = [[_decisions(c["file"], summary["decisions"]), c["validation_mean_cost"]] for c in sel["candidates"]]
    evals = run / "evaluations.npz"
    paper_curve = []
    if evals.is_file():  # EvalCallback's noise-free episodes on the paper's targets, for information
        with np.load(evals) as z:
            paper_curve = [[int(t), round(float(-r.mean()), 2)] for t, r in zip(z["timesteps"], z["results"])]
    return {
        "name": name, "env_id": summary["env_id"], "algo": summary["algo"], "command": args.get("command"),
        "seed": args["args"]["seed"], "run": run.name,
        "selected": sel["selected"], "selected_decisions": decisions,
        "validation": {"targets": sel["validation_targets"], "trials": sel.get("validation_trials", 0), "seed": sel["seed"],
                       "mean_cost": chosen["validation_mean_cost"], "max_cost": chosen.get("validation_max_cost"),
                       "curve": curve},
        "paper_targets_curve": paper_curve,
        "decisions": summary["decisions"], "ppo_wall_time_s": summary["wall_time_s"],
        "decisions_per_s": summary["decisions_per_s"], "pretrain_wall_time_s": imitation_wall_time(pre),
        "plan_time_s": pre.get("plan_time_s", source_record(pre).get("plan_time_s")), "n_envs": summary["n_envs"], "torch_threads": summary["torch_threads"],
        "loadavg_1min": summary.get("loadavg_1min"), "stopped_early": summary.get("stopped_early", False),
        "planned_decisions": int(args["env"]["total_timesteps"]), "sha256": hashlib.sha256(zip_bytes).hexdigest(),
        "bytes": len(zip_bytes),
        "versions": {"torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
                     "python": platform.python_version()},
    }


def main(argv=None) -> dict:
    """Command line: ship the run's selected agent; returns the training record."""
    from wam_ofc_gym.fileio import atomic_open
    from wam_ofc_gym.wrappers import RLEnvSpec

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", help="run directory of train/*.py, after python -m train.select RUN")
    p.add_argument("--name", required=True, help="the agent's name: letters, digits, _ and - (the file stem)")
    p.add_argument("--out", default="agents", help="directory of the shipped agents (default: agents)")
    p.add_argument("--force", action="store_true", help="replace an agent of the same name")
    a = p.parse_args(argv)
    run, out = Path(a.run), Path(a.out)
    if not re.fullmatch(r"[A-Za-z0-9_-]+", a.name):
        raise SystemExit(f"--name {a.name!r}: use letters, digits, _ and - only")
    src = run / "agent_selected.zip"
    for need in (src, run / "selection.json", run / "args.json"):
        if not need.is_file():
            raise SystemExit(f"{need} is missing: train the run, then python -m train.select {run}")
    data, optimizer = src.read_bytes(), "kept"
    if len(data) >= MAX_AGENT_BYTES:
        full, data, optimizer = len(data), without_optimizer_state(data), "dropped"
        print(f"{src} is {full} bytes: shipped without its optimizer's state, {len(data)} bytes")
    if len(data) >= MAX_AGENT_BYTES:
        raise SystemExit(f"{src} is {len(data)} bytes without its optimizer's state; agents shipped in the "
                         f"repository must be < {MAX_AGENT_BYTES}")
    dst = out / f"{a.name}.zip"
    if dst.exists() and not a.force:
        raise SystemExit(f"{dst} exists; --force replaces it")
    record = {**training_record(run, a.name, data), "optimizer_state": optimizer}
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(dst, "wb") as f:
        f.write(data)
    RLEnvSpec.load(src).save(dst)
    with atomic_open(out / f"{a.name}.train.json", "w") as f:
        f.write(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
