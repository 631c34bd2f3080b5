"""Timing helpers shared by the bench scripts: paired, interleaved rounds on a shared, noisy machine."""

from __future__ import annotations

import json
import statistics
import time


def emit(obj: dict) -> None:
    """Print one JSON line (flushed; ``Infinity`` for a never-reached target, never ``null``)."""
    print(json.dumps(obj), flush=True)


def timed(fn, repeat: int) -> float:
    """Wall time of the fastest of ``repeat`` consecutive calls of ``fn()``, ms."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def paired(variants: dict, rounds: int, repeat: int) -> tuple[dict, list]:
    """Median ms of each variant (name -> callable) over paired rounds in rotating order, and the per-round
    times (ms, each the fastest of ``repeat`` calls). Every variant runs once first as a warm-up."""
    names = list(variants)
    for f in variants.values():  # warm-up (workers, caches)
        f()
    per_round = []
    for r in range(rounds):
        order = names[r % len(names):] + names[: r % len(names)]
        per_round.append({n: timed(variants[n], repeat) for n in order})
    return {n: statistics.median(t[n] for t in per_round) for n in names}, per_round


def transition_fd_floor(model, x, u, eps: float, centered: bool, n: int):
    """The linearisation floor: ``n`` bare ``mujoco.mjd_transitionFD`` calls at one state ``x`` (nx,) and
    control ``u`` (nu,) N m of ``model``, into preallocated A (nx, nx), B (nx, nu), setting no state in
    between. Returns the callable to time."""
    import mujoco
    import numpy as np

    d = mujoco.MjData(model)
    d.qpos[:] = x[: model.nq]
    d.qvel[:] = x[model.nq:]
    d.ctrl[:] = u
    A = np.zeros((2 * model.nv, 2 * model.nv))
    B = np.zeros((2 * model.nv, model.nu))

    def floor():
        for _ in range(n):
            mujoco.mjd_transitionFD(model, d, eps, centered, A, B, None, None)

    return floor


def mj_step_floor(model, x0, u, n: int):
    """The rollout floor: ``n`` raw ``mujoco.mj_step`` calls of ``model`` from ``x0`` (nx,) with the control
    ``u`` (nu,) N m held (no control law, no friction update). Returns the callable to time."""
    import mujoco

    d = mujoco.MjData(model)

    def floor():
        d.qpos[:] = x0[: model.nq]
        d.qvel[:] = x0[model.nq:]
        d.time = 0.0
        d.ctrl[:] = u
        for _ in range(n):
            mujoco.mj_step(model, d)

    return floor
