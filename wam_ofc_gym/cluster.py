"""Run independent jobs in this process, on a Dask ``LocalCluster`` or on an existing Dask cluster.

The sweeps (:mod:`wam_ofc_gym.sweep`) and the initialisation-library build (:mod:`wam_ofc_gym.library`) hand a
list of jobs and a pure, importable function to :func:`run_jobs`. Each job's result depends only on the job
(its spec and seed), so where it runs does not change it. Results come back to this process as each job
finishes (``on_result`` stores them there, atomically), in completion order.

Where the jobs run:

* ``workers=0`` (and no scheduler): serially in this process, without Dask.
* ``workers=N``: a ``LocalCluster`` of N single-threaded worker processes bound to 127.0.0.1, closed at
  the end.
* ``scheduler="tcp://HOST:PORT"``: an existing cluster (``dask scheduler`` / ``dask worker``); the workers
  need this package installed (the same version) and read any files the jobs name at the same paths.

A worker that dies mid-job (killed, out of memory) loses its jobs to the scheduler, which runs them again on
another worker (Dask's ``distributed.scheduler.allowed-failures``, 3 by default, before it gives up).

Dask (``dask.distributed``) is the ``[cluster]`` extra: ``pip install -e ".[cluster]"``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence

#: Dask settings of the LocalCluster workers :func:`run_jobs` starts, so that a job runs there as fast as in a
#: plain process (``bench/dask_overhead.py`` measures each; README, "Sweeps"):
#:
#: * no statistical profiler: it samples the running job's stack every 10 ms from a thread of the job's
#:   process, which slows these CPU-bound Python jobs (the dashboard's profile pages stay empty);
#: * no ``MALLOC_TRIM_THRESHOLD_`` (Dask's nanny sets it to 64 KiB before it spawns a worker). Setting it turns
#:   off glibc's adaptive mmap threshold, so every array over 128 KiB (a 7-DoF plan's gains: 800 x 7 x 14
#:   doubles, 613 KiB) is mapped and unmapped afresh and its pages faulted in again: one 7-DoF table job took
#:   2.8 M minor page faults instead of 30 k, 13.6 s of system time instead of 0.2 s, and 1.27x the CPU time.
#:   The thread limits of the same setting (``OMP_NUM_THREADS=1`` ...) are kept.
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                       "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}

#: How a missing Dask is reported.
INSTALL_HINT = 'Dask is not installed: pip install -e ".[cluster]" (or run serially with --workers 0)'


def makespan(durations, workers: int) -> float:
    """Wall time, s, of jobs of ``durations`` (s) on ``workers`` under :func:`run_jobs`'s greedy schedule: each
    job, in the given order, starts on the worker free first (start-up and transfers not counted)."""
    free = [0.0] * workers
    for d in durations:
        free[free.index(min(free))] += d
    return max(free)


def check_where(workers, scheduler) -> tuple[int | None, str | None]:
    """Validate the place to run: ``workers`` an integer >= 0 (or ``None``: the core count) and ``scheduler``
    ``None`` or an address ``"tcp://HOST:PORT"`` (exclusive with ``workers``).

    Returns:
        ``(workers, scheduler)``, ``workers`` resolved to an int when no scheduler is given.
    """
    if scheduler is not None:
        if workers is not None:
            raise ValueError("give either workers or scheduler, not both")
        if not isinstance(scheduler, str) or "://" not in scheduler or not scheduler.rsplit(":", 1)[-1].isdigit():
            raise ValueError(f"scheduler must be an address like tcp://HOST:PORT, got {scheduler!r}")
        return None, scheduler
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers must be an integer >= 0 (0: serial in this process), got {workers!r}")
    return workers, None


def _import_distributed():
    try:
        import distributed
    except ImportError:  # pragma: no cover - the [cluster] extra is installed in CI
        raise RuntimeError(INSTALL_HINT) from None
    return distributed


def timed_call(fn: Callable, job):
    """``(fn(job), seconds)``: the job's result and its wall time where it ran (a worker or this process)."""
    t0 = time.perf_counter()
    res = fn(job)
    return res, time.perf_counter() - t0


def _dashboard(client) -> str | None:
    try:
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:  # pragma: no cover - informational only
        return None
    return None


def run_jobs(
    fn: Callable,
    jobs: Sequence,
    *,
    keys: Sequence[str],
    on_result: Callable,
    workers: int | None = 0,
    scheduler: str | None = None,
    progress: bool = True,
    desc: str = "jobs",
    log: Callable[[str], None] = print,
    priorities: Sequence[float] | None = None,
) -> dict:
    """Run ``fn(job)`` for every job and call ``on_result(job, result)`` here as each one finishes.

    Args:
        fn: an importable (module-level) function of one job; it must not depend on the process it runs in.
        jobs: the jobs (plain data: dicts, lists, numbers, strings).
        keys: one unique name per job (the Dask task keys; shown on the dashboard).
        on_result: called in this process with each ``(job, result)``, in completion order.
        workers, scheduler: where to run (:func:`check_where`; module docstring).
        progress: a tqdm progress bar over the jobs (with an ETA).
        desc: the bar's label. log: where the dashboard address and the cluster's size are reported.
        priorities: one number per job (e.g. its expected duration, for a longest-first schedule): on Dask the
            jobs are then handed out highest first, one per worker thread at a time, so a free worker always
            takes the highest waiting one. Serially the jobs run in the given order. ``None``: all submitted
            at once, in the given order, placed by Dask.

    Returns:
        ``{"jobs": n, "wall_s": s, "where": "serial" | "local:N" | address, "dashboard": link or None,
        "durations": {key: s}}`` (each finished job's wall time where it ran).

    Raises:
        RuntimeError: a job raised (the others still finish and are stored first); the message names the
        failed jobs' keys and the first error.
    """
    workers, scheduler = check_where(workers, scheduler)
    if len(keys) != len(jobs) or len(set(keys)) != len(keys):
        raise ValueError(f"keys must name the {len(jobs)} jobs uniquely, got {len(keys)} ({len(set(keys))} distinct)")
    t0 = time.perf_counter()
    bar = None
    if progress and jobs:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc=desc, unit="job")
    if priorities is not None and (len(priorities) != len(jobs) or not all(map(math.isfinite, priorities))):
        raise ValueError(f"priorities must be {len(jobs)} finite numbers, got {len(priorities)}")
    failed: list[tuple[str, BaseException]] = []
    durations: dict = {}
    info = {"jobs": len(jobs), "where": "serial", "dashboard": None, "durations": durations}
    try:
        if scheduler is None and workers == 0:
            for key, job in zip(keys, jobs):
                try:
                    res, durations[key] = timed_call(fn, job)
                except Exception as e:  # noqa: BLE001 - reported below with the job's key
                    failed.append((key, e))
                else:
                    on_result(job, res)
                if bar is not None:
                    bar.update(1)
        elif jobs:
            distributed = _import_distributed()
            cluster = None
            if scheduler is None:
                import dask

                with dask.config.set(LOCAL_WORKER_CONFIG):  # the workers are started with it
                    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                       host="127.0.0.1", dashboard_address="127.0.0.1:0")
                info["where"] = f"local:{workers}"
            else:
                info["where"] = scheduler
            try:
                with distributed.Client(cluster if cluster is not None else scheduler) as client:
                    info["dashboard"] = _dashboard(client)
                    if info["dashboard"]:
                        log(f"Dask dashboard: {info['dashboard']}")
                    by_key = dict(zip(keys, jobs))
                    if priorities is None:  # all at once: Dask places them (ties run in submission order)
                        order, limit = list(range(len(jobs))), len(jobs)
                    else:  # highest first, one per worker thread at a time: a greedy longest-first schedule
                        order = sorted(range(len(jobs)), key=lambda i: -priorities[i])
                        limit = None
                    pending = iter(order)
                    ac = distributed.as_completed()

                    def top_up():
                        cap = limit if limit is not None else max(1, sum(client.nthreads().values()))
                        while ac.count() < cap:
                            i = next(pending, None)
                            if i is None:
                                return
                            ac.add(client.submit(timed_call, fn, jobs[i], key=keys[i], pure=False))

                    top_up()
                    for fut in ac:
                        try:
                            res, durations[fut.key] = fut.result()
                        except Exception as e:  # noqa: BLE001
                            failed.append((fut.key, e))
                        else:
                            on_result(by_key[fut.key], res)
                        fut.release()
                        if bar is not None:
                            bar.update(1)
                        top_up()
            finally:
                if cluster is not None:
                    cluster.close()
    finally:
        if bar is not None:
            bar.close()
    info["wall_s"] = time.perf_counter() - t0
    if failed:
        key, err = failed[0]
        raise RuntimeError(f"{len(failed)} of {len(jobs)} job(s) failed ({', '.join(k for k, _ in failed[:5])}"
                           f"{', ...' if len(failed) > 5 else ''}); first: {type(err).__name__}: {err}")
    return info


__all__ = ["INSTALL_HINT", "LOCAL_WORKER_CONFIG", "check_where", "makespan", "run_jobs"]
