"""What two processes can gain on this machine: one CPU-bound job alone against two copies run at once.

    python bench/parallel_ceiling.py [--rounds 5] [--env WamReach4-v0]

The job is one cold default ILQG solve of the env's center reach (a reproduction job is many of these).
Each process builds its env and solves once untimed (imports, caches), then waits at a barrier; per round,
the job runs in one process alone, then in two processes started together (paired, interleaved rounds).
If the two-at-once solves take ``s`` times as long as the lone one, no schedule of such jobs on 2 workers
can beat ``2 / s`` over the serial run, whatever the scheduler (Dask or not). One JSON line per round, then
a summary line, each with the 1-minute load.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time


def _worker(env_id: str, start, done, conn) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import gymnasium as gym

    import wam_ofc_gym  # noqa: F401
    from wam_ofc_gym.policies.ilqg import ILQGPolicy

    env = gym.make(env_id)
    obs, info = env.reset(seed=0, options={"target": "center"})
    ILQGPolicy(env).reset(obs, info)  # untimed: imports, model, caches
    conn.send("ready")
    while True:
        if conn.recv() == "stop":
            return
        start.wait()
        pol = ILQGPolicy(env)  # a fresh policy: a cold solve, no plan cache
        t0 = time.perf_counter()
        pol.reset(obs, info)
        conn.send(time.perf_counter() - t0)
        done.wait()


def main(argv=None) -> list[dict]:
    """Command line: print the JSON lines; returns them."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=5, help="paired rounds (default 5)")
    p.add_argument("--env", default="WamReach4-v0", help="env id of the solve (default WamReach4-v0)")
    a = p.parse_args(argv)
    if a.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {a.rounds}")
    ctx = mp.get_context("spawn")
    lines = []
    pools = {}  # pools of one and of two processes, kept for all rounds
    for n in (1, 2):
        start, done = ctx.Barrier(n), ctx.Barrier(n)
        pipes = [ctx.Pipe() for _ in range(n)]
        procs = [ctx.Process(target=_worker, args=(a.env, start, done, child), daemon=True) for _, child in pipes]
        for pr in procs:
            pr.start()
        for parent, _ in pipes:
            assert parent.recv() == "ready"
        pools[n] = (procs, [parent for parent, _ in pipes])
    alone, together = [], []
    try:
        for r in range(a.rounds):
            for n in (1, 2):
                procs, conns = pools[n]
                for c in conns:
                    c.send("go")
                times = [c.recv() for c in conns]
                (alone if n == 1 else together).extend(times)
            line = {"round": r, "alone_s": round(alone[-1], 4), "together_s": [round(t, 4) for t in together[-2:]],
                    "load1": round(os.getloadavg()[0], 2)}
            print(json.dumps(line), flush=True)
            lines.append(line)
    finally:
        for procs, conns in pools.values():
            for c in conns:
                c.send("stop")
            for pr in procs:
                pr.join(timeout=10)
    slowdown = (sum(together) / len(together)) / (sum(alone) / len(alone))
    summary = {"case": "summary", "env_id": a.env, "rounds": a.rounds, "median_alone_s": sorted(alone)[len(alone) // 2],
               "slowdown_two_at_once": round(slowdown, 3), "two_worker_ceiling": round(2.0 / slowdown, 3),
               "cpus": os.cpu_count(), "load1": round(os.getloadavg()[0], 2)}
    print(json.dumps(summary), flush=True)
    return lines + [summary]


if __name__ == "__main__":
    main()
