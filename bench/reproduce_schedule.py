"""The 2-worker schedule of ``wam-ofc reproduce`` from measured per-job durations (no solving).

    wam-ofc reproduce --out /tmp/r0 --workers 0 --no-plots      # serial: writes /tmp/r0/job_times.json
    python bench/reproduce_schedule.py --times /tmp/r0/job_times.json --workers 2

Replays the jobs' measured durations (``job_times.json``, written by every reproduce run) through the greedy
schedule :func:`wam_ofc_gym.cluster.run_jobs` uses (a free worker takes the next job), once in the order of
:func:`wam_ofc_gym.reproduce_jobs.expected_cost` (longest expected first: what ``--workers`` does) and once
in the serial order, and prints one JSON line: the serial total, each schedule's makespan and speed-up
(cluster start-up and transfer not included), the longest job, and the run's load.
"""

from __future__ import annotations

import argparse
import json

from wam_ofc_gym.cluster import makespan
from wam_ofc_gym.reproduce import TASKS
from wam_ofc_gym.reproduce_jobs import expected_cost, job_key, job_list


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--times", required=True, help="job_times.json of a full reproduce run")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    rec = json.loads(open(a.times).read())
    times = rec["job_s"]
    jobs = {job_key(j): j for j in job_list(tuple(TASKS), quick=False, n_trials=10, seed=0)}
    missing = sorted(set(times) - set(jobs))
    if missing or any(v is None for v in times.values()):
        raise SystemExit(f"{a.times} is not a full default run's (unknown or unfinished jobs: {missing[:3]})")
    serial_order = [k for k in jobs if k in times]
    lpt = sorted(serial_order, key=lambda k: -expected_cost(jobs[k]))
    total = sum(times.values())
    out = {"serial_s": total, "workers": a.workers,
           "expected_first_s": makespan([times[k] for k in lpt], a.workers),
           "serial_order_s": makespan([times[k] for k in serial_order], a.workers),
           "ideal_s": max(total / a.workers, max(times.values())),
           "longest_job": max(times, key=times.get), "longest_job_s": max(times.values()),
           "loadavg_1min_of_run": rec.get("loadavg_1min"), "where": rec.get("where")}
    for k in ("expected_first", "serial_order", "ideal"):
        out[f"{k}_speedup"] = total / out[f"{k}_s"]
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
