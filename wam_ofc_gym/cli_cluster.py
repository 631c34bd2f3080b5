"""The ``wam-ofc`` sub-commands that run on Dask: ``sweep`` and ``library build`` (see :mod:`wam_ofc_gym.cli`)."""

from __future__ import annotations

import argparse

from .cli_args import CliError, check_output, env_id_arg, int_at_least, positive_int_arg, print_json, seed_arg


def _workers(v: str) -> int:
    return int_at_least(v, 0, "a worker count (0: serial in this process)")


def _scheduler(v: str) -> str:
    from .cluster import check_where

    try:
        return check_where(None, v)[1]
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def where_args(p, workers_help: str = "a Dask LocalCluster of N worker processes on this machine (default: the core "
                                          "count; 0: serial)") -> None:
    """Add the exclusive ``--workers N`` / ``--scheduler tcp://HOST:PORT`` options to the sub-parser ``p``."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_workers, default=None, help=workers_help)
    g.add_argument("--scheduler", type=_scheduler, default=None, help="an existing Dask cluster, tcp://HOST:PORT")


def cmd_sweep(a) -> int:
    from .sweep import sweep

    check_output(a.out, "--out", directory=True)
    res = sweep(a.spec, a.out, workers=a.workers, scheduler=a.scheduler, progress=not a.no_progress)
    print(f"{res['jobs']} jobs ({res['ran']} run on {res['where']} in {res['wall_s']:.1f} s, {res['resumed']} stored "
          f"before): {res['table']}, {res['summary']}")
    return 0


def library_store(out) -> str:
    """Where ``wam-ofc library build --out LIB.npz`` stores each finished job (``LIB.jobs/``), for resume."""
    return str(out)[: -len(".npz")] + ".jobs"


def cmd_library_build(a) -> int:
    from .library import build_library

    out = a.out if str(a.out).endswith(".npz") else f"{a.out}.npz"
    check_output(out, "--out")
    lib, info = build_library(a.env, a.targets, seed=a.seed, workers=a.workers, scheduler=a.scheduler,
                              progress=not a.no_progress, store=library_store(out))
    if len(lib) == 0:
        raise CliError(f"none of the {a.targets} solves converged; no library written")
    path = lib.save(out)
    print_json({"saved": str(path), **info})
    return 0


def add_cluster_commands(sub) -> None:
    """Add ``sweep`` and ``library build`` to the ``wam-ofc`` sub-parsers ``sub``."""
    w = sub.add_parser("sweep", help="many seeded episodes from a sweep spec, on Dask (a table and a summary)")
    w.add_argument("spec", help="a sweep spec, JSON or YAML (see wam_ofc_gym.sweep)")
    w.add_argument("--out", required=True, help="output directory (jobs/, results.csv, summary.md); rerun to resume")
    where_args(w)
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.set_defaults(func=cmd_sweep)
    lb = sub.add_parser("library", help="the initialisation library of section IV-C").add_subparsers(
        dest="library_command", required=True).add_parser(
        "build", help="solve N random reaches (on Dask) and save them as an initialisation library (.npz)")
    lb.add_argument("--env", type=env_id_arg, default="WamReach4-v0", help="env id (default: WamReach4-v0)")
    lb.add_argument("--targets", type=positive_int_arg, required=True, help="number of random targets to solve")
    lb.add_argument("--out", required=True, help="library file (.npz); each finished solve is also stored in "
                    "LIB.jobs/, and rerunning the same command skips the solves stored there (resume)")
    lb.add_argument("--seed", type=seed_arg, default=0, help="seed of the target draws (default 0)")
    where_args(lb)
    lb.add_argument("--no-progress", action="store_true", help="no progress bar")
    lb.set_defaults(func=cmd_library_build)


__all__ = ["add_cluster_commands", "cmd_library_build", "cmd_sweep", "where_args"]
