"""A Dask scheduler and worker processes on 127.0.0.1 for the cluster tests, started and ended by their pids."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time


def _start(args, tmp_path, name):
    log = open(tmp_path / f"{name}.log", "w")
    return subprocess.Popen([sys.executable, "-m", *args], cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)


@contextlib.contextmanager
def scheduler_and_workers(tmp_path, n_workers: int = 2):
    """Yield ``(address, procs)``: a scheduler (``procs[0]``) and ``n_workers`` single-thread workers without a
    nanny (``procs[1:]``; a killed worker stays dead), all bound to 127.0.0.1, connected and ready. On exit
    each process still running is terminated (killed after 10 s) by its own pid."""
    import distributed

    sched_file = tmp_path / "scheduler.json"
    procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path, "scheduler")]
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(n_workers):
            procs.append(_start(["distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                                 "--host", "127.0.0.1", "--no-dashboard"], tmp_path, f"worker{i}"))
        with distributed.Client(address, timeout=30) as c:
            c.wait_for_workers(n_workers, timeout=60)
        yield address, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
