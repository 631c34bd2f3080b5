"""What a Dask worker costs one reproduction job: the same job in this process, on a LocalCluster of one
worker (as :func:`wam_ofc_gym.cluster.run_jobs` starts it, and with either of the two Dask defaults it turns
off put back) and on two workers at once.

    python bench/dask_overhead.py [--rounds 1] [--task wam7] [--target center]

The job is one table task of ``wam-ofc reproduce`` (:func:`wam_ofc_gym.reproduce_jobs.run_job`: the plan, the
baselines and every controller's trials), timed where it runs (:func:`wam_ofc_gym.cluster.run_jobs`'s
durations). Every case runs with one BLAS/OpenMP thread per process, as Dask's workers do. Per round the
cases run one after another (paired, interleaved rounds):

* ``process``: serially in this process (``workers=0``), as ``wam-ofc reproduce`` runs it;
* ``local1``: on a LocalCluster of one worker started by :func:`~wam_ofc_gym.cluster.run_jobs` (its
  :data:`~wam_ofc_gym.cluster.LOCAL_WORKER_CONFIG`: no profiler, no ``MALLOC_TRIM_THRESHOLD_``);
* ``local1_trim``: the same with Dask's ``MALLOC_TRIM_THRESHOLD_`` (64 KiB) back;
* ``local1_profiler``: the same as ``local1`` with Dask's statistical profiler back;
* ``local2``: two copies of the job at once on a LocalCluster of two workers;
* ``process2``: two copies at once in two plain processes (no Dask).

``local1 / process`` is the cost of running on a worker; ``local2 / local1`` what two workers cost each other,
``process2 / process`` what two processes cost each other without Dask (the machine's share).
One JSON line per case and round (with the 1-minute load), then a summary line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from unittest import mock

#: One BLAS/OpenMP thread in every case (set before numpy is imported), as Dask's nanny gives its workers.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
for _v in THREAD_VARS:
    os.environ[_v] = "1"

#: The cases, in the order of a round.
CASES = ("process", "local1", "local1_trim", "local1_profiler", "local2", "process2")


def _timed_job(job: dict) -> float:
    from wam_ofc_gym.cluster import timed_call
    from wam_ofc_gym.reproduce_jobs import run_job

    return timed_call(run_job, job)[1]


def run_case(case: str, job: dict) -> list[float]:
    """The job's duration(s), s, in ``case`` (module docstring)."""
    if case == "process2":  # two plain processes at once, no Dask
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(2) as pool:
            return pool.map(_timed_job, [job, job])

    from wam_ofc_gym import cluster
    from wam_ofc_gym.reproduce_jobs import run_job

    n = 2 if case == "local2" else 1
    keys = [f"job-{i}" for i in range(n)]
    config = dict(cluster.LOCAL_WORKER_CONFIG)  # local1_*: one of Dask's defaults put back
    if case == "local1_trim":
        del config["distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"]
    elif case == "local1_profiler":
        config["distributed.worker.profile.enabled"] = True
    # patch.dict: Dask's nanny copies the variables it sets into this process's environment, which later
    # workers and processes would inherit
    with mock.patch.object(cluster, "LOCAL_WORKER_CONFIG", config), mock.patch.dict(os.environ):
        out = cluster.run_jobs(run_job, [job] * n, keys=keys, on_result=lambda j, r: None,
                               workers=0 if case == "process" else n, progress=False, priorities=[1.0] * n,
                               log=lambda *a: None)
    return [out["durations"][k] for k in keys]


def main(argv=None) -> list[dict]:
    """Command line: print the JSON lines; returns them."""
    from wam_ofc_gym.reproduce import TASKS
    from wam_ofc_gym.reproduce_jobs import job_list

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=1, help="paired rounds (default 1)")
    p.add_argument("--task", default="wam7", choices=list(TASKS),
                   help="table task (default wam7: the 7-DoF jobs are the reproduction's longest)")
    p.add_argument("--target", default="center", help="target of the task (default center)")
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {','.join(CASES)}")
    a = p.parse_args(argv)
    if a.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {a.rounds}")
    jobs = [j for j in job_list((a.task,), quick=False, n_trials=10, seed=0, rl_agents=[], rl_trusted=False, studies=False)
            if j.get("target") == a.target]
    if len(jobs) != 1:
        raise SystemExit(f"--target must be one of {list(TASKS[a.task].targets)}, got {a.target!r}")
    cases = tuple(a.cases.split(","))
    if not cases or not set(cases) <= set(CASES):
        raise SystemExit(f"--cases must be a subset of {list(CASES)}, got {a.cases!r}")
    times: dict = {c: [] for c in cases}
    lines = []
    for r in range(a.rounds):
        for case in cases:
            d = run_case(case, jobs[0])
            times[case] += d
            line = {"round": r, "case": case, "job_s": [round(x, 2) for x in d], "load1": round(os.getloadavg()[0], 2)}
            print(json.dumps(line), flush=True)
            lines.append(line)
    med = {c: statistics.median(v) for c, v in times.items()}
    ratios = {"worker_over_process": ("local1", "process"), "profiler_over_no_profiler": ("local1_profiler", "local1"),
              "trim_over_no_trim": ("local1_trim", "local1"),
              "two_workers_over_one": ("local2", "local1"), "two_processes_over_one": ("process2", "process")}
    summary = {"case": "summary", "task": a.task, "target": a.target, "rounds": a.rounds,
               "median_job_s": {c: round(v, 2) for c, v in med.items()},
               **{k: round(med[n] / med[d], 3) for k, (n, d) in ratios.items() if n in med and d in med},
               "cpus": os.cpu_count(), "blas_threads": 1, "load1": round(os.getloadavg()[0], 2)}
    print(json.dumps(summary), flush=True)
    return lines + [summary]


if __name__ == "__main__":
    main()
