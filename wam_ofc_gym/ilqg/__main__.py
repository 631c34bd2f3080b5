"""``python -m wam_ofc_gym.ilqg``: time one backward pass on a random LQ problem (N = 800, nx = 14, nu = 7)."""

from __future__ import annotations

import math
import time

import numpy as np

from .backward import Backward
from .types import CostDerivatives, ILQGConfig


def benchmark_backward(N: int = 800, nx: int = 14, nu: int = 7, repeats: int = 20, seed: int = 0,
                       bounds: float | None = None) -> dict[str, float]:
    """Time one backward pass on random ``A, B`` and a random convex cost (seconds, best/median of ``repeats``).

    ``bounds``: if given, ``|du| <= bounds`` boxes (exercise the box-QP path); default unconstrained.
    """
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
    bw = Backward(N, nx, nu, ILQGConfig())
    bw.load(A, B, d)
    b = math.inf if bounds is None else float(bounds)
    lo, hi = np.full((N, nu), -b), np.full((N, nu), b)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        if not bw.run(1e-6, lo, hi, bounds is not None):  # pragma: no cover
            raise RuntimeError("benchmark backward pass failed")
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    bw.load(A, B, d)
    t_load = time.perf_counter() - t0
    return {"best": min(times), "median": float(np.median(times)), "load": t_load, "n_boxqp": bw.n_boxqp}


def main() -> None:
    """Print the backward-pass timings for three bound settings."""
    for bnd in (None, 1e3, 0.5):  # no bounds / finite but inactive / active at most steps
        r = benchmark_backward(bounds=bnd)
        print(
            f"backward pass N=800 nx=14 nu=7 bounds={bnd}: best {1e3 * r['best']:.2f} ms, "
            f"median {1e3 * r['median']:.2f} ms (load {1e3 * r['load']:.2f} ms, box-QP steps {r['n_boxqp']})"
        )


if __name__ == "__main__":  # pragma: no cover
    main()
