"""Forward pass of the iLQG solver: closed-loop rollouts and the backtracking line search.

The update ``u^{i+1} = u^i + du^i`` of section II-A is applied as the closed-loop rollout

    u_t = clip(us[t] + alpha k[t] + K[t] (x_t - xs[t]), u_min, u_max),   x_{t+1} = f(x_t, u_t)

for ``alpha = 1, alpha_factor, ...``; a step is accepted when the actual cost reduction is at least
``z_min`` times the reduction ``-(alpha dV1 + alpha^2 dV2)`` that the local quadratic model predicts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .types import Problem

__all__ = ["LineSearchResult", "as_array", "finite_cost", "line_search", "rollout_closed_loop_python"]


def as_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of exactly ``shape``; ``ValueError`` naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def finite_cost(problem: Problem, xs: np.ndarray, us: np.ndarray) -> float:
    """Total cost of ``xs`` (N+1, nx), ``us`` (N, nu), with NaN/inf (or a non-finite trajectory) mapped to +inf."""
    if not np.isfinite(xs).all():
        return math.inf
    with np.errstate(all="ignore"):
        c = float(problem.cost(xs, us))
    return c if math.isfinite(c) else math.inf


def rollout_closed_loop_python(
    problem: Problem, x0: np.ndarray, xs: np.ndarray, us: np.ndarray, K: np.ndarray, k: np.ndarray,
    alpha: float, u_min: np.ndarray, u_max: np.ndarray, bounded: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop rollout ``u = clip(us[t] + alpha k[t] + K[t] (x - xs[t]))`` with ``problem.step``.

    ``x0`` (nx,), ``xs`` (N+1, nx), ``us`` (N, nu), ``K`` (N, nu, nx), ``k`` (N, nu); returns the visited
    states (N+1, nx) and applied controls (N, nu). Stops early (remaining states NaN) once the state becomes
    non-finite.
    """
    N, nx = xs.shape[0] - 1, xs.shape[1]
    xs_new = np.empty_like(xs)
    us_new = us + alpha * k
    x = np.array(x0, dtype=float)
    xs_new[0] = x
    step = problem.step
    for t in range(N):
        u = us_new[t]
        u += K[t] @ (x - xs[t])
        if bounded:
            np.clip(u, u_min, u_max, out=u)
        x = np.asarray(step(t, x, u.copy()), dtype=float)
        if x.shape != (nx,):
            raise ValueError(f"problem.step must return shape ({nx},), got {x.shape}")
        if not np.isfinite(x).all():
            xs_new[t + 1 :] = np.nan
            break
        xs_new[t + 1] = x
    return xs_new, us_new


@dataclasses.dataclass
class LineSearchResult:
    """Outcome of :func:`line_search`.

    Attributes:
        accepted: whether a step was accepted.
        index: index of the accepted step in the ``alphas`` sequence (-1 if none).
        alpha: the accepted step (0.0 if none).
        xs, us: (N+1, nx), (N, nu) the accepted trajectory (``None`` if none).
        cost: its total cost (the old cost if none).
        reduction: actual cost reduction (0.0 if none).
        expected: the model's expected reduction at the accepted ``alpha`` (at ``alpha = 1`` if none).
    """

    accepted: bool
    index: int
    alpha: float
    xs: np.ndarray | None
    us: np.ndarray | None
    cost: float
    reduction: float
    expected: float


def line_search(
    forward: Callable[[float], tuple[np.ndarray, np.ndarray]],
    cost_of: Callable[[np.ndarray, np.ndarray], float],
    cost: float,
    dV1: float,
    dV2: float,
    alphas: Sequence[float],
    z_min: float,
    start: int = 0,
) -> LineSearchResult:
    """Backtracking line search over ``alphas[start:]`` (the longest acceptable step wins).

    Args:
        forward: ``alpha -> (xs, us)``, the closed-loop rollout with step ``alpha``.
        cost_of: ``(xs, us) -> total cost`` (non-finite mapped to +inf).
        cost: the current cost.
        dV1, dV2: terms of the expected reduction ``-(alpha dV1 + alpha^2 dV2)`` (cost units).
        alphas: step sizes, decreasing. z_min: acceptance ratio of actual to expected reduction.
        start: index of the first step tried.
    """
    for i in range(start, len(alphas)):
        a = alphas[i]
        xs_n, us_n = forward(a)
        cost_n = cost_of(xs_n, us_n)
        actual = cost - cost_n
        exp_a = -(a * dV1 + a * a * dV2)
        z = actual / exp_a if exp_a > 0 else math.copysign(1.0, actual)
        if actual > 0 and z > z_min:
            return LineSearchResult(True, i, a, xs_n, us_n, cost_n, actual, exp_a)
    return LineSearchResult(False, -1, 0.0, None, None, cost, 0.0, -(dV1 + dV2))
