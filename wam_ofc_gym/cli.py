"""The ``wam-ofc`` command (also ``python -m wam_ofc_gym``).

Sub-commands:

* ``wam-ofc reproduce [--out results] [--quick] [--trials N] [--seed S] [--tasks wam4,wam7,wam7pose]
  [--workers N | --scheduler ADDR]``: the paper's tables, figures and claim checks
  (:func:`wam_ofc_gym.reproduce.reproduce`), serially or on Dask with the same numbers.
* ``wam-ofc solve --env WamReach4-v0 --target center --out policy.npz [--no-multires] [--quiet]``: plan one
  reach with ILQG and save the policy; one solver line per iteration (cost, step alpha, regularisation mu) on
  stderr unless ``--quiet``.
* ``wam-ofc readme [--check]``: regenerate the README's measured tables from ``reference/``
  (:mod:`wam_ofc_gym.report`).
* ``wam-ofc evaluate policy.npz [--env ...] [--trials 10] [--seed 0]``: run a saved ILQG policy (or an SB3
  agent ``.zip`` saved by ``train/``) for N seeded trials and print the metrics as JSON.
* ``wam-ofc compare --env WamReach4-v0 --target center --controllers ilqg,min_jerk_a,... [--trials 10]``:
  a chosen set of controllers on one task, metrics as JSON (and ``--out FILE`` to save them).
* ``wam-ofc sweep SPEC --out DIR [--workers N | --scheduler tcp://HOST:PORT]``: many seeded episodes from a
  sweep spec, one job each, on Dask; a table and a summary (:mod:`wam_ofc_gym.sweep`).
* ``wam-ofc library build --env WamReach7-v0 --targets N --out LIB [--seed S] [--workers N | --scheduler ADDR]``:
  solve N random reaches on Dask and save the initialisation library (:mod:`wam_ofc_gym.library`), for
  ``ILQGPolicy(env, init=LIB)``.
* ``wam-ofc --version``.

Errors: every error is one line on stderr, ``wam-ofc <command>: error: ...``, with exit status 1 (2 for a
usage error: a bad flag or value, found before anything runs). Arguments and output paths are checked before
any solve and before any output directory is made. ``WAM_OFC_TRACEBACK=1`` re-raises instead (for
debugging). SB3 agents are loaded without unpickling code unless ``--trust-agent`` is given
(:meth:`wam_ofc_gym.policies.sb3.SB3Policy.load`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from .cli_args import (CliError, Parser, check_agent, check_output, controllers_arg, env_id_arg, positive_int_arg,
                       print_json, seed_arg, target_arg, tasks_arg)


def cmd_reproduce(a) -> int:
    from .reproduce import reproduce

    check_output(a.out, "--out", directory=True)
    for name in a.rl or ():
        check_agent(name)
    ref = None
    if a.compare is not None:
        from .compare import load_results

        ref = load_results(a.compare)  # checked before the run
    res = reproduce(a.out, quick=a.quick, n_trials=a.trials, seed=a.seed, tasks=a.tasks, progress=not a.no_progress,
                    plots=not a.no_plots, rl_model=a.rl, rl_trusted=a.trust_agent,
                    workers=0 if a.workers is None and a.scheduler is None else a.workers, scheduler=a.scheduler,
                    studies=not a.tables_only)
    print(f"wrote {Path(a.out) / 'results.json'} and {Path(a.out) / 'results.md'} "
          f"in {res['meta']['wall_time_s']:.0f} s")
    for c in res["claims"]:
        print(f"[{'held' if c['held'] else 'NOT held'}] {c['claim']}: {c['detail']}")
    if ref is not None:
        from .compare import compare_results

        diffs, n = compare_results(json.loads((Path(a.out) / "results.json").read_text()), ref)
        print(f"compared {n} numbers with {a.compare}: {len(diffs)} differ")
        for d in diffs:
            print(f"  differs: {d}")
        return 1 if diffs else 0
    return 0


def _solve_plan(pol, obs, info, quiet: bool) -> None:
    """``pol.reset(obs, info)`` (the ILQG solve); unless ``quiet``, with the solver's line per iteration
    (iteration, cost, reduction, mu, step alpha, gradient, times) on stderr, so that stdout stays JSON."""
    import contextlib

    pol.verbose = not quiet
    with contextlib.redirect_stdout(sys.stderr) if not quiet else contextlib.nullcontext():
        pol.reset(obs, info)


def cmd_solve(a) -> int:
    import gymnasium as gym

    from .policies.ilqg import ILQGPolicy

    check_output(a.out if str(a.out).endswith(".npz") else f"{a.out}.npz", "--out")
    env = gym.make(a.env, frame_skip=a.frame_skip)
    pol = ILQGPolicy(env, multires=a.multires, max_iter=a.max_iter)
    obs, info = env.reset(seed=a.seed, options={"target": a.target})
    _solve_plan(pol, obs, info, a.quiet)
    path = pol.save(a.out)
    print_json({"saved": str(path), "env_id": a.env, "target": a.target, **pol.plan.stats, "cost": pol.plan.cost})
    env.close()
    return 0 if pol.plan.stats["converged"] else 1


def _load_controller(path: Path, env, trusted: bool = False):
    if path.suffix == ".zip":
        from .policies.sb3 import SB3Policy

        return SB3Policy.load(path, env, trusted=trusted)
    from .policies.ilqg import ILQGPolicy

    return ILQGPolicy.load(path, env)


def cmd_evaluate(a) -> int:
    import gymnasium as gym

    from .rollout import run_trials

    path = Path(a.policy)
    if not path.is_file():
        raise CliError(f"no file {str(path)!r}")
    kwargs = {} if a.frame_skip is None else {"frame_skip": a.frame_skip}
    if path.suffix == ".zip":
        from .policies.sb3 import SB3Policy

        pol = SB3Policy.load(path, gym.make(a.env, **kwargs) if a.env else None, trusted=a.trust_agent)
        env = pol.env
    else:
        from .policies import policyfile
        from .policies.ilqg import ILQGPolicy

        if a.env is None and a.frame_skip is None:
            pol = ILQGPolicy.load(path)  # the file's own env: id, frame_skip, horizon, cost
        else:
            meta = policyfile.read_metadata(path)
            kwargs.setdefault("frame_skip", meta["frame_skip"])
            pol = ILQGPolicy.load(path, gym.make(a.env or policyfile.env_id_for(meta), **kwargs))
        env = pol.env
    env_id = env.unwrapped.spec.id if env.unwrapped.spec is not None else a.env
    options = {} if a.target is None else {"target": a.target}
    if a.target is None and path.suffix != ".zip":
        options["target"] = list(pol.plan.target.pos)
        if pol.plan.target.rot is not None:
            options["target"] = {"pos": list(pol.plan.target.pos), "rot": np.asarray(pol.plan.target.rot).tolist()}
    res = run_trials(env, pol, n_trials=a.trials, seed=a.seed, options=options,
                     perturbations=None if a.no_noise else "trial", progress=False if a.no_progress else "evaluate")
    print_json({"policy": str(path), "env_id": env_id, "n_trials": a.trials, "metrics": res.aggregate()})
    env.close()
    return 0


def cmd_compare(a) -> int:
    import gymnasium as gym

    from .policies.ilqg import ILQGPolicy
    from .reproduce import controller
    from .rollout import run_trials

    names = a.controllers
    if a.out:
        check_output(a.out, "--out")
    for name in names:
        if name.endswith(".zip"):
            check_agent(name)
    env = gym.make(a.env)
    agents = {n: _load_controller(Path(n), env, a.trust_agent) for n in names if n.endswith(".zip")}  # before the solve
    obs, info = env.reset(seed=a.seed, options={"target": a.target})
    ilqg = ILQGPolicy(env, multires=a.multires)
    _solve_plan(ilqg, obs, info, a.no_progress)
    out = {"env_id": a.env, "target": a.target, "n_trials": a.trials, "plan": ilqg.plan.stats, "controllers": {}}
    for name in names:
        if name.endswith(".zip"):
            pol = agents[name]
        else:
            pol = controller(env, name, ilqg)
        res = run_trials(env, pol, n_trials=a.trials, seed=a.seed, options={"target": a.target},
                         progress=False if a.no_progress else name)
        out["controllers"][name] = res.aggregate()
    env.close()
    print_json(out)
    if a.out:
        from .fileio import atomic_write_text

        atomic_write_text(a.out, json.dumps(out, indent=1, sort_keys=True, default=float))
    return 0


def cmd_readme(a) -> int:
    from .report import update_readme

    same = update_readme(a.readme, a.results, a.bench, check=a.check)
    if a.check:
        print(f"{a.readme}: {'up to date' if same else 'STALE: run wam-ofc readme'} with {a.results} and {a.bench}")
        return 0 if same else 1
    print(f"{a.readme}: {'unchanged' if same else 'updated'} from {a.results} and {a.bench}")
    return 0


#: The controller names of ``compare`` / sweeps, listed in ``--help`` (``tests/test_cli_help.py`` checks they
#: are ``reproduce.CONTROLLERS``; kept here so that ``--help`` does not import the reproduction).
CONTROLLER_NAMES = ("min_jerk_a", "min_jerk_b", "min_jerk_c", "min_jerk_d", "ilqg", "ilqg_mpc")


def build_parser() -> argparse.ArgumentParser:
    """The ``wam-ofc`` argument parser."""
    from . import __version__

    from . import ENV_IDS

    p = Parser(prog="wam-ofc", description="Optimal feedback control for the Barrett WAM (MuJoCo).",
                epilog=f"env ids: {', '.join(ENV_IDS)}. Targets: center, left, right (position tasks), front, down "
                       f"(WamReach7Pose-v0), or x,y,z in m. Controllers: {', '.join(CONTROLLER_NAMES)}, or an SB3 "
                       "agent .zip. Each sub-command has its own --help.")
    p.add_argument("--version", action="version", version=f"wam-ofc {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    trust = dict(action="store_true", help="unpickle an SB3 agent's pickled entries (runs code from the file: only for "
                                           "files you trust; default: weights and plain data only)")

    r = sub.add_parser("reproduce", help="regenerate the paper's tables and figures in simulation")
    r.add_argument("--out", default="results", help="output directory (default: results)")
    r.add_argument("--quick", action="store_true", help="reduced run (4-DoF center, 3 trials), under 2 minutes")
    r.add_argument("--trials", type=positive_int_arg, default=None, help="trials per controller (default 10; quick 3)")
    r.add_argument("--seed", type=seed_arg, default=0, help="master seed (default 0)")
    r.add_argument("--tasks", type=tasks_arg, default=None, help="comma-separated subset of wam4,wam7,wam7pose")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    r.add_argument("--rl", nargs="+", default=None, metavar="AGENT",
                   help="SB3 agents (.zip files of train/, or directories of them, e.g. agents/) to add as the "
                        "controllers 'rl:<file stem>'")
    r.add_argument("--trust-agent", **trust)
    r.add_argument("--tables-only", action="store_true",
                   help="only the tables (every controller and agent on every target of --tasks): no Fig. 4, "
                        "compliance, MPC and noise studies")
    r.add_argument("--compare", default=None, metavar="REF",
                   help="a reference results.json (e.g. reference/results.json): print where this run differs from it "
                        "beyond the tolerances of wam_ofc_gym.compare (exit status 1 if anywhere)")
    r.set_defaults(func=cmd_reproduce)

    s = sub.add_parser("solve", help="plan one reach with ILQG and save the policy (.npz)")
    s.add_argument("--env", type=env_id_arg, default="WamReach4-v0", help="env id (default: WamReach4-v0)")
    s.add_argument("--target", type=target_arg, default="center", help="a name or x,y,z (m)")
    s.add_argument("--out", required=True, help="policy file (.npz)")
    s.add_argument("--multires", action=argparse.BooleanOptionalAction, default=None,
                   help="coarse-to-fine solve (section IV-C); default: automatic (on whenever the plan grid allows it)")
    s.add_argument("--frame-skip", type=positive_int_arg, default=1, help="plant steps per action (default 1: 500 Hz)")
    s.add_argument("--max-iter", type=positive_int_arg, default=500, help="ILQG iteration limit (default 500)")
    s.add_argument("--seed", type=seed_arg, default=0, help="reset seed of the planned episode (default 0)")
    s.add_argument("--quiet", action="store_true",
                   help="no per-iteration solver lines on stderr (iteration, cost, reduction, regularisation mu, "
                        "step alpha; default: printed)")
    s.set_defaults(func=cmd_solve)

    e = sub.add_parser("evaluate", help="run a saved policy for N seeded trials")
    e.add_argument("policy", help="an ILQG .npz (wam-ofc solve) or an SB3 .zip (train/)")
    e.add_argument("--env", type=env_id_arg, default=None, help="env id (default: the file's, or the agent's sidecar)")
    e.add_argument("--target", type=target_arg, default=None, help="default: the policy's own target")
    e.add_argument("--trials", type=positive_int_arg, default=10, help="seeded trials (default 10, the paper's)")
    e.add_argument("--seed", type=seed_arg, default=0, help="master seed of the trials (default 0)")
    e.add_argument("--frame-skip", type=positive_int_arg, default=None, help="default: the file's")
    e.add_argument("--no-noise", action="store_true", help="no trial variation")
    e.add_argument("--no-progress", action="store_true", help="no progress bar over the trials (stderr)")
    e.add_argument("--trust-agent", **trust)
    e.set_defaults(func=cmd_evaluate)

    c = sub.add_parser("compare", help="a chosen set of controllers on one task")
    c.add_argument("--env", type=env_id_arg, default="WamReach4-v0", help="env id (default: WamReach4-v0)")
    c.add_argument("--target", type=target_arg, default="center", help="a name or x,y,z (m) (default: center)")
    c.add_argument("--controllers", type=controllers_arg,
                   default=["min_jerk_a", "min_jerk_b", "min_jerk_c", "min_jerk_d", "ilqg"],
                   help=f"comma-separated, of {', '.join(CONTROLLER_NAMES)} or SB3 .zip files "
                        "(default: min_jerk_a..d and ilqg)")
    c.add_argument("--trials", type=positive_int_arg, default=10, help="seeded trials per controller (default 10)")
    c.add_argument("--seed", type=seed_arg, default=0, help="master seed of the trials (default 0)")
    c.add_argument("--multires", action=argparse.BooleanOptionalAction, default=None,
                   help="coarse-to-fine solve (default: automatic, as ILQGPolicy)")
    c.add_argument("--out", default=None, help="also write the JSON here")
    c.add_argument("--no-progress", action="store_true",
                   help="no solver lines and progress bars on stderr (default: the ILQG solve's line per iteration, "
                        "a bar per controller)")
    c.add_argument("--trust-agent", **trust)
    c.set_defaults(func=cmd_compare)
    from .cli_cluster import add_cluster_commands, where_args

    add_cluster_commands(sub)
    where_args(r, "run the jobs on a Dask LocalCluster of N processes (default: serially in this process)")
    m = sub.add_parser("readme", help="regenerate the README's measured tables from committed results")
    m.add_argument("--readme", default="README.md", help="the README to update (default: README.md)")
    m.add_argument("--results", default="reference/results.json", help="wam-ofc reproduce --out reference")
    m.add_argument("--bench", default="reference/bench_ilqg.jsonl", help="python bench/ilqg_speed.py > this file")
    m.add_argument("--check", action="store_true", help="exit 1 if the README is not what the results give")
    m.set_defaults(func=cmd_readme)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``wam-ofc``; returns the exit code (0 ok, 1 error, 2 usage error via ``SystemExit``).

    Every error is printed as one line on stderr (see the module docstring)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"wam-ofc {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # one line for every error; WAM_OFC_TRACEBACK=1 for the traceback
        if os.environ.get("WAM_OFC_TRACEBACK"):
            raise
        text = " ".join(str(e).split())
        if not isinstance(e, (ValueError, TypeError, OSError, RuntimeError)) or not text:
            text = f"{type(e).__name__}: {text}" if text else type(e).__name__
        print(f"wam-ofc {args.command}: error: {text}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
