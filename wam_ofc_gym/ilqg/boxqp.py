"""Box-constrained QP by projected Newton (Tassa, Mansard & Todorov, ICRA 2014, Alg. 1, ``boxQP.m``).

The backward pass of the control-limited solver minimises the local quadratic model of the Q-function
over the torque box at every step with :func:`box_qp`; the rows of ``L_k`` of the controls it leaves on a
bound are zero (the paper's "setting L_k to zero whenever an element of the control sequence lies on the
constraint boundary", section III-C).
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np
from scipy.linalg import lapack

__all__ = ["BoxQPResult", "BoxQPStatus", "box_qp"]

_potrf = lapack.dpotrf
_potrs = lapack.dpotrs

class BoxQPStatus(enum.Enum):
    """Termination reason of :func:`box_qp`; :attr:`success` tells whether ``x`` is usable."""

    NOT_POSITIVE_DEFINITE = "Hessian of the free subspace is not positive definite"
    MAX_ITERATIONS = "maximum number of iterations reached"
    LINE_SEARCH_FAILED = "line search step below min_step"
    NO_BOUNDS = "no finite bounds: unconstrained Newton step"
    SMALL_IMPROVEMENT = "relative improvement below min_rel_improve"
    SMALL_GRADIENT = "norm of the free gradient below min_grad"
    ALL_CLAMPED = "all dimensions clamped"
    NO_DESCENT = "no descent direction left (free gradient zero to rounding)"

    @property
    def success(self) -> bool:
        """False only when the Hessian is not positive definite (``x`` is then unreliable)."""
        return self is not BoxQPStatus.NOT_POSITIVE_DEFINITE

    @property
    def message(self) -> str:
        return self.value


@dataclasses.dataclass(frozen=True)
class BoxQPResult:
    """Result of :func:`box_qp`.

    Attributes:
        x: (n,) the minimiser (within ``[lower, upper]``).
        clamped: (n,) bool, ``True`` where ``x`` lies on a bound (``x == lower`` or ``x == upper``).
        chol_free: (m, m) lower Cholesky factor of ``H[free][:, free]`` (``m = n - clamped.sum()``), or
            ``None`` when every dimension is clamped or the factorisation failed.
        status: termination reason.
        iterations: number of projected-Newton iterations.
        value: ``0.5 x^T H x + g^T x`` at ``x``.
    """

    x: np.ndarray
    clamped: np.ndarray
    chol_free: np.ndarray | None
    status: BoxQPStatus
    iterations: int
    value: float


def _chol(M: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of a symmetric matrix (``None`` if not positive definite or not finite)."""
    c, info = _potrf(M, lower=1, clean=1)
    if info != 0 or not math.isfinite(float(c.sum())):
        return None
    return c


def _chol_solve(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``(c c^T) x = b`` for a lower Cholesky factor ``c``; ``b`` (m,) or (m, r)."""
    x, info = _potrs(c, b, lower=1)
    if info != 0:  # pragma: no cover - only on malformed input
        raise ValueError(f"potrs failed with info={info}")
    return x


def box_qp(
    H: np.ndarray,
    g: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    x0: np.ndarray | None = None,
    *,
    max_iter: int = 100,
    min_grad: float = 1e-8,
    min_rel_improve: float = 1e-8,
    step_dec: float = 0.6,
    min_step: float = 1e-22,
    armijo: float = 0.1,
) -> BoxQPResult:
    """Minimise ``0.5 x^T H x + g^T x`` subject to ``lower <= x <= upper`` by projected Newton.

    The algorithm of Tassa, Mansard & Todorov (ICRA 2014, Alg. 1, ``boxQP.m``): at each iteration the
    dimensions on a bound whose gradient points outwards are *clamped*; a Newton step is taken in the free
    subspace (Cholesky of ``H_ff``), projected onto the box, with an Armijo backtracking line search.

    Args:
        H: (n, n) symmetric Hessian; must be positive definite on the free subspace.
        g: (n,) linear term.
        lower, upper: (n,) bounds (entries may be infinite), ``lower <= upper``.
        x0: (n,) warm start (projected onto the box); default the projection of 0.
        max_iter: maximum number of Newton iterations (>= 1).
        min_grad: stop when the 2-norm of the free gradient is below this.
        min_rel_improve: stop when an iteration improves the value by less than this fraction of ``|value|``.
        step_dec: line-search step decrease factor in (0, 1).
        min_step: smallest line-search step before giving up.
        armijo: Armijo sufficient-decrease parameter in (0, 0.5).

    Returns:
        :class:`BoxQPResult`.  ``clamped`` marks the dimensions *lying on a bound* at the returned ``x`` and
        ``chol_free`` factors the Hessian block of the remaining ones (used for the DDP feedback gains).
    """
    H = np.asarray(H, dtype=float)
    g = np.asarray(g, dtype=float)
    n = g.shape[0]
    lower = np.broadcast_to(np.asarray(lower, dtype=float), (n,))
    upper = np.broadcast_to(np.asarray(upper, dtype=float), (n,))
    if H.shape != (n, n):
        raise ValueError(f"box_qp: H must have shape ({n}, {n}), got {H.shape}")
    if np.isnan(lower).any() or np.isnan(upper).any() or (lower > upper).any():
        raise ValueError("box_qp: bounds must satisfy lower <= upper (and not be NaN)")

    if not (np.isfinite(lower).any() or np.isfinite(upper).any()):
        c = _chol(H)
        if c is None:
            return BoxQPResult(np.zeros(n), np.zeros(n, bool), None, BoxQPStatus.NOT_POSITIVE_DEFINITE, 0, 0.0)
        x = -_chol_solve(c, g)
        return BoxQPResult(x, np.zeros(n, bool), c, BoxQPStatus.NO_BOUNDS, 0, float(0.5 * (x @ g)))
    x = np.zeros(n) if x0 is None else np.nan_to_num(np.asarray(x0, dtype=float).reshape(n))
    return _box_qp_core(H, g, lower, upper, x, max_iter, min_grad, min_rel_improve, step_dec, min_step, armijo)


def _box_qp_core(
    H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, x0: np.ndarray, max_iter: int,
    min_grad: float, min_rel_improve: float, step_dec: float = 0.6, min_step: float = 1e-22,
    armijo: float = 0.1,
) -> BoxQPResult:
    """:func:`box_qp` without input validation (called from the backward pass); ``x0`` (n,) finite."""
    n = g.shape[0]
    maximum, minimum, count = np.maximum, np.minimum, np.count_nonzero
    x = minimum(maximum(x0, lower), upper)
    Hx = H @ x
    value = float(x @ g + 0.5 * (x @ Hx))
    status = BoxQPStatus.MAX_ITERATIONS
    chol = None
    fact_clamped: np.ndarray | None = None
    it = 0
    for it in range(1, max_iter + 1):
        grad = g + Hx
        clamped = ((x == lower) & (grad > 0)) | ((x == upper) & (grad < 0))
        if count(clamped) == n:
            status = BoxQPStatus.ALL_CLAMPED
            break
        free = ~clamped
        if fact_clamped is None or count(clamped != fact_clamped):
            chol = _chol(H[free][:, free])
            fact_clamped = clamped
            if chol is None:
                status = BoxQPStatus.NOT_POSITIVE_DEFINITE
                break
        grad_f = grad[free]
        if math.sqrt(float(grad_f @ grad_f)) < min_grad:
            status = BoxQPStatus.SMALL_GRADIENT
            break
        # Newton step in the free subspace, clamped dimensions held: x_f <- -H_ff^{-1}(g_f + H_fc x_c).
        search = np.zeros(n)
        search[free] = -_chol_solve(chol, grad_f)
        sdotg = float(search @ grad)
        if not sdotg < 0.0:  # only when grad_f is zero to rounding (H_ff is PD)
            status = BoxQPStatus.NO_DESCENT
            break
        step = 1.0
        while True:
            xc = minimum(maximum(x + step * search, lower), upper)
            Hxc = H @ xc
            vc = float(xc @ g + 0.5 * (xc @ Hxc))
            if (vc - value) / (step * sdotg) >= armijo:
                break
            step *= step_dec
            if step < min_step:
                status = BoxQPStatus.LINE_SEARCH_FAILED
                break
        if status is BoxQPStatus.LINE_SEARCH_FAILED:
            break
        improvement = value - vc
        x, Hx, value = xc, Hxc, vc
        if improvement < min_rel_improve * abs(value):
            status = BoxQPStatus.SMALL_IMPROVEMENT
            break
    if status is BoxQPStatus.NOT_POSITIVE_DEFINITE:
        return BoxQPResult(x, np.zeros(n, bool), None, status, it, value)

    at_bound = (x == lower) | (x == upper)
    if count(at_bound) == n:
        return BoxQPResult(x, at_bound, None, status, it, value)
    if fact_clamped is None or count(at_bound != fact_clamped):
        free = ~at_bound
        chol = _chol(H[free][:, free])
        if chol is None:
            return BoxQPResult(x, at_bound, None, BoxQPStatus.NOT_POSITIVE_DEFINITE, it, value)
    return BoxQPResult(x, at_bound, chol, status, it, value)
