"""``python -m wam_ofc_gym.ilqg``: time one backward pass on a random LQ problem (N = 800, nx = 14, nu = 7).

Prints, for three bound settings (none / finite but inactive / active at most steps), the Python reference
path and the compiled path of :meth:`~.backward.Backward.run`, and the compiled floor: a plain
unconstrained, unregularised Riccati recursion in C (:func:`~.backward.native_riccati_plain`) on the same
data, timed alternately with the native path. Times are wall-clock medians (the machine may be shared).
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import backward
from .backward import Backward, native_backward, native_riccati_plain
from .types import CostDerivatives, ILQGConfig


def _random_lq(N: int, nx: int, nu: int, seed: int) -> tuple[np.ndarray, np.ndarray, CostDerivatives]:
    """Random ``A`` (N, nx, nx) near identity, ``B`` (N, nx, nu) and a random convex cost."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.01 * rng.standard_normal((N, nx, nx))
    B = 0.01 * rng.standard_normal((N, nx, nu))
    Mx = rng.standard_normal((N + 1, nx, nx))
    Mu = rng.standard_normal((N, nu, nu))
    d = CostDerivatives(
        lx=rng.standard_normal((N + 1, nx)), lu=rng.standard_normal((N, nu)),
        lxx=Mx @ Mx.transpose(0, 2, 1) / nx, luu=Mu @ Mu.transpose(0, 2, 1) / nu + np.eye(nu),
        lux=0.01 * rng.standard_normal((N, nu, nx)),
    )
    return A, B, d


def benchmark_backward(N: int = 800, nx: int = 14, nu: int = 7, repeats: int = 20, seed: int = 0,
                       bounds: float | None = None, native: bool = False) -> dict[str, float]:
    """Time one backward pass on random ``A, B`` and a random convex cost (seconds, best/median of ``repeats``).

    ``bounds``: if given, ``|du| <= bounds`` boxes (exercise the box-QP path); default unconstrained.
    ``native``: run the compiled path (``wam_ofc_gym/csrc/riccati.c``; falls back to Python when the library
    is not available, see ``"native"`` in the result); default the Python reference path.

    Returns ``best``, ``median`` (s) of :meth:`Backward.run` at ``mu = 1e-6`` (default config: state
    regularisation), ``load`` (s, median of 5 :meth:`Backward.load` on the same path), ``n_boxqp`` (steps
    that ran the box-QP) and ``native`` (1.0 if the compiled path ran, else 0.0).
    """
    A, B, d = _random_lq(N, nx, nu, seed)
    bw = Backward(N, nx, nu, ILQGConfig())
    b = math.inf if bounds is None else float(bounds)
    lo, hi = np.full((N, nu), -b), np.full((N, nu), b)
    times, t_load = [], []
    saved = backward.USE_NATIVE
    backward.USE_NATIVE = bool(native)
    try:
        for _ in range(5):
            t0 = time.perf_counter()
            bw.load(A, B, d)
            t_load.append(time.perf_counter() - t0)
        for _ in range(repeats):
            t0 = time.perf_counter()
            if not bw.run(1e-6, lo, hi, bounds is not None):  # pragma: no cover
                raise RuntimeError("benchmark backward pass failed")
            times.append(time.perf_counter() - t0)
    finally:
        backward.USE_NATIVE = saved
    return {"best": min(times), "median": float(np.median(times)), "load": float(np.median(t_load)),
            "n_boxqp": bw.n_boxqp, "native": float(bw.native_used)}


def benchmark_native_vs_floor(N: int = 800, nx: int = 14, nu: int = 7, repeats: int = 100, seed: int = 0,
                              bounds: float | None = None) -> dict[str, float]:
    """Time the native :meth:`Backward.run` and the compiled floor on the data of :func:`benchmark_backward`.

    The floor is :func:`~.backward.native_riccati_plain` (plain Riccati recursion in C, no bounds, no
    regularisation). The two are called alternately, ``repeats`` times each, so that the load of a shared
    machine affects both alike. Returns ``native`` and ``floor`` (median seconds), ``ratio`` (native / floor)
    and ``n_boxqp``. Requires the native library (``RuntimeError`` otherwise).
    """
    if native_backward() is None:
        raise RuntimeError("native library (wam_ofc_gym._native with riccati.c) not available")
    A, B, d = _random_lq(N, nx, nu, seed)
    dc = CostDerivatives(*(np.ascontiguousarray(getattr(d, f)) for f in ("lx", "lu", "lxx", "luu", "lux")))
    A, B = np.ascontiguousarray(A), np.ascontiguousarray(B)
    KK = np.empty((N, nu, nx + 1))
    bw = Backward(N, nx, nu, ILQGConfig())
    b = math.inf if bounds is None else float(bounds)
    lo, hi = np.full((N, nu), -b), np.full((N, nu), b)
    t_native, t_floor = [], []
    saved = backward.USE_NATIVE
    backward.USE_NATIVE = True
    try:
        bw.load(A, B, d)
        for _ in range(repeats):
            t0 = time.perf_counter()
            if not bw.run(1e-6, lo, hi, bounds is not None) or not bw.native_used:  # pragma: no cover
                raise RuntimeError("native benchmark backward pass failed")
            t1 = time.perf_counter()
            native_riccati_plain(A, B, dc, KK)
            t2 = time.perf_counter()
            t_native.append(t1 - t0)
            t_floor.append(t2 - t1)
    finally:
        backward.USE_NATIVE = saved
    tn, tf = float(np.median(t_native)), float(np.median(t_floor))
    return {"native": tn, "floor": tf, "ratio": tn / tf, "n_boxqp": bw.n_boxqp}


def main() -> None:
    """Print the backward-pass timings (Python, native, compiled floor) for three bound settings."""
    have_native = native_backward() is not None
    if not have_native:
        print("native library not available (not built or WAM_OFC_NATIVE=0): Python path only")
    for bnd in (None, 1e3, 0.5):  # no bounds / finite but inactive / active at most steps
        r = benchmark_backward(bounds=bnd)
        print(
            f"backward pass N=800 nx=14 nu=7 bounds={bnd}: python median {1e3 * r['median']:.2f} ms "
            f"(best {1e3 * r['best']:.2f} ms, load {1e3 * r['load']:.2f} ms, box-QP steps {r['n_boxqp']})"
        )
        if have_native:
            c = benchmark_native_vs_floor(bounds=bnd)
            ld = benchmark_backward(bounds=bnd, native=True, repeats=1)["load"]
            print(
                f"    native median {1e3 * c['native']:.2f} ms ({r['median'] / c['native']:.1f}x faster than "
                f"python; load {1e3 * ld:.2f} ms); compiled floor (plain Riccati in C, no bounds, no regularisation) median "
                f"{1e3 * c['floor']:.2f} ms; native / floor = {c['ratio']:.2f}"
            )


if __name__ == "__main__":  # pragma: no cover
    main()
