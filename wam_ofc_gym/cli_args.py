"""Argument types and checks shared by the ``wam-ofc`` sub-commands (:mod:`wam_ofc_gym.cli`,
:mod:`wam_ofc_gym.cli_cluster`): the argparse types, which refuse a bad value with the allowed range or names, the
output and agent checks, which fail with one line before anything runs, and the JSON printer."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path


class CliError(ValueError):
    """A user error found by a sub-command; printed as one line, exit status 1."""


class Parser(argparse.ArgumentParser):
    """``argparse`` with one-line usage errors (exit status 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def target_arg(spec: str):
    """A target name, or "x,y,z" in m."""
    if "," in spec:
        try:
            vals = [float(v) for v in spec.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"--target must be a name or x,y,z in m, got {spec!r}") from None
        if len(vals) != 3:
            raise argparse.ArgumentTypeError(f"--target x,y,z needs 3 numbers, got {spec!r}")
        return vals
    return spec


def int_at_least(v: str, low: int, what: str) -> int:
    """Parse ``v`` as an integer >= ``low`` (an argparse type; ``what`` names it in the error)."""
    try:
        n = int(v)
    except ValueError:
        n = None
    if n is None or n < low:
        raise argparse.ArgumentTypeError(f"expected {what} >= {low}, got {v!r}")
    return n


def positive_int_arg(v: str) -> int:
    """Parse ``v`` as an integer >= 1 (an argparse type)."""
    return int_at_least(v, 1, "an integer")


def seed_arg(v: str) -> int:
    """Parse ``v`` as an integer seed >= 0 (an argparse type)."""
    return int_at_least(v, 0, "an integer seed")


def env_id_arg(v: str) -> str:
    """``v`` if it is a registered WAM env id (an argparse type)."""
    from . import ENV_IDS

    if v not in ENV_IDS:
        raise argparse.ArgumentTypeError(f"unknown env id {v!r}; allowed: {', '.join(ENV_IDS)}")
    return v


def tasks_arg(v: str) -> tuple:
    """Comma-separated reproduction task names (:data:`wam_ofc_gym.reproduce.TASKS`) as a tuple (an argparse type)."""
    from .reproduce import TASKS

    tasks = tuple(t.strip() for t in v.split(",") if t.strip())
    bad = [t for t in tasks if t not in TASKS]
    if bad or not tasks:
        raise argparse.ArgumentTypeError(f"unknown task(s) {bad or [v]}; allowed: {','.join(TASKS)}")
    return tasks


def controllers_arg(v: str) -> list:
    """Comma-separated controller names (:data:`wam_ofc_gym.reproduce.CONTROLLERS`) or SB3 agent ``.zip`` files (an
    argparse type)."""
    from .reproduce import CONTROLLERS

    names = [c.strip() for c in v.split(",") if c.strip()]
    extra = [n for n in names if n not in CONTROLLERS and not n.endswith(".zip")]
    if extra or not names:
        raise argparse.ArgumentTypeError(f"unknown controller(s) {extra or [v]}; allowed: {','.join(CONTROLLERS)} "
                                         "or an SB3 agent .zip")
    return names


def check_output(path, flag: str, *, directory: bool = False) -> Path:
    """Fail early (before any solve or mkdir) when ``path`` cannot be written."""
    p = Path(path).absolute()
    if directory and p.exists() and not p.is_dir():
        raise CliError(f"{flag} {path}: exists and is not a directory")
    if not directory and p.is_dir():
        raise CliError(f"{flag} {path}: is a directory; give a file name")
    anc = p if directory else p.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise CliError(f"{flag} {path}: {anc} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise CliError(f"{flag} {path}: cannot write in {anc} (permission denied)")
    return Path(path)


def check_agent(name: str) -> Path:
    """``name`` as a Path if it is an existing file or directory (an SB3 agent); else a :class:`CliError`."""
    path = Path(name)
    if not (path.is_file() or path.is_dir()):
        raise CliError(f"no SB3 agent file or directory {name!r}")
    return path


def print_json(obj) -> None:
    """Print ``obj`` as indented, key-sorted JSON (NumPy scalars as floats)."""
    print(json.dumps(obj, indent=1, sort_keys=True, default=float))
