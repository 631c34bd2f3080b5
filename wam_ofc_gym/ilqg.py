"""Generic iLQG / control-limited DDP solver (Mitrovic et al., ICRA 2010, section II-A, eqs. 4-8).

The solver is model-agnostic: it works on any object satisfying the :class:`Problem` protocol (no MuJoCo
here).  One iteration is

1. *Linearise* the dynamics about the nominal trajectory ``(xs, us)``:
   ``dx_{k+1} = A_k dx_k + B_k du_k`` (**eq. 4**), via :meth:`Problem.linearize`.
2. *Quadratise* the cost about the same trajectory (**eqs. 5-6**), via :meth:`Problem.quadratize`.
3. *Backward pass*: the Riccati-like recursion of the local LQ problem gives the affine correction
   ``du_k = l_k + L_k dx_k`` (``k[t]`` and ``K[t]`` here).  Control bounds are handled with a projected-Newton
   box-QP per step (Tassa, Mansard & Todorov, ICRA 2014, "Control-limited differential dynamic
   programming"); the rows of ``L_k`` of controls clamped on a bound are exactly zero, as the paper requires
   ("setting L_k to zero whenever an element of the control sequence lies on the constraint boundary").
4. *Forward pass*: closed-loop rollout ``u = us[t] + alpha k[t] + K[t] (x - xs[t])`` clipped to the bounds,
   with a backtracking line search on ``alpha`` accepted by the ratio of actual to expected cost reduction.
   This is the update ``u^{i+1} = u^i + du^i`` of section II-A.

It stops "once the cost cannot be significantly decreased" (relative cost change below ``tol``), on a small
feed-forward gradient, on the iteration limit, or when the regularisation exceeds ``mu_max``.  The result's
``K`` is the paper's feedback matrix ``L_k`` of **eqs. 7-8**: ``u_plant = u_bar_k + L_k (x_k - x_bar_k)``.

Regularisation (design choice)
------------------------------
Levenberg-Marquardt regularisation with a multiplicative schedule (Tassa, Erez & Todorov, IROS 2012).  Two
variants are available through :attr:`ILQGConfig.regularization`:

* ``"control"`` (default): ``Quu + mu I`` -- the plain Levenberg-Marquardt term on the control Hessian (what
  Tassa's reference ``iLQG.m`` uses by default).  ``mu`` has the units of ``Quu`` (cost / control^2).
* ``"state"``: ``mu`` added to ``V'xx`` (Tassa 2012, eq. 10): ``Quu + mu B^T B``, ``Qux + mu B^T A``.

In both cases the gains are computed from the regularised quantities and the value-function update and the
expected reduction use the *unregularised* ``Q`` (Tassa 2012, eq. 11).

Implementation notes (speed)
----------------------------
The backward pass works on an *augmented* Q-function.  With ``z = [du; 1; dx]`` (length ``nu + 1 + nx``) and
``y = [1; dx']`` the linearised step is ``y = Fa_k z`` with ``Fa_k = [[0, 1, 0], [B_k, 0, A_k]]`` and the
value function is ``V'(y) = 1/2 y^T Va' y`` with ``Va' = [[*, Vx'^T], [Vx', Vxx']]``.  Then

    Ha_k = La_k + Fa_k^T Va' Fa_k = [[Quu, Qu, Qux], [Qu^T, *, Qx^T], [Qux^T, Qx, Qxx]]

gives every Q-function term in two small matrix products, ``[Qu | Qux]`` is contiguous in memory, and one
LAPACK ``posv`` call solves ``Quu [k | K] = -[Qu | Qux]`` (and tests positive-definiteness).  The new value
function is ``Va = Ga^T Ha Ga`` with ``Ga = [[k, K], [1, 0], [0, I]]``.  The box-QP runs only when the
unconstrained step violates a bound (if it does not, it is the exact solution of the box-QP).  For
``N = 800, nx = 14, nu = 7`` this is ~12 numpy/LAPACK calls per step; run ``python -m wam_ofc_gym.ilqg``
for a timing.

The line search is sequential (1, 1/2, ...; each trial one closed-loop rollout). ``alpha_adaptive=True``
starts it one step above the last accepted step instead; it is off by default because it measured better on
the 4-DoF reach (31 instead of 45 iterations, cost +0.05 %) but worse on the 7-DoF one (441 instead of 129
iterations, cost +3 %): shorter accepted steps there slow the progress more than the saved rollouts gain.
"""


from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from scipy.linalg import lapack

__all__ = [
    "BoxQPResult",
    "BoxQPStatus",
    "CostDerivatives",
    "ILQGConfig",
    "IterLog",
    "NonFiniteError",
    "Problem",
    "Solution",
    "Status",
    "box_qp",
    "solve",
]

_posv = lapack.dposv
_potrf = lapack.dpotrf
_potrs = lapack.dpotrs


# ---------------------------------------------------------------------------------------------------------
# Problem interface
# ---------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CostDerivatives:
    """First and second derivatives of the total cost along a trajectory (eqs. 5-6 of the paper).

    Row ``k < N`` holds the derivatives of the stage cost ``l_k(x_k, u_k)`` (the paper's ``Delta t v_k``, so the
    ``Delta t`` factor of eq. 6 is already included); row ``N`` of ``lx``/``lxx`` holds the terminal cost
    ``h(x_N)``.  In the paper's notation ``lx = q_k``, ``lxx = Q_k``, ``lu = r_k``, ``luu = R_k``, ``lux = P_k``.

    Attributes:
        lx: (N+1, nx) gradient w.r.t. the state.
        lu: (N, nu) gradient w.r.t. the control.
        lxx: (N+1, nx, nx) state Hessian (symmetric).
        luu: (N, nu, nu) control Hessian (symmetric).
        lux: (N, nu, nx) mixed second derivative ``d^2 l / du dx``.

    The solver only reads these five attributes, so any object carrying them (e.g. another module's
    dataclass with the same fields) is accepted by :func:`solve`.
    """

    lx: np.ndarray
    lu: np.ndarray
    lxx: np.ndarray
    luu: np.ndarray
    lux: np.ndarray


@runtime_checkable
class Problem(Protocol):
    """A discrete-time optimal control problem ``min_u sum_{k<N} l_k(x_k, u_k) + h(x_N)``, ``x_{k+1} = f_k(x_k, u_k)``.

    Attributes:
        nx: state dimension.
        nu: control dimension.
        N: number of controls (time steps); state trajectories have ``N + 1`` rows.
        u_min, u_max: (nu,) control bounds (entries may be ``-inf`` / ``+inf``), in control units.

    Optional fast path (not part of the protocol's required members): a problem MAY define

        ``rollout_closed_loop(x0, xs_ref, us_ref, K, k, alpha) -> (xs, us)``

    with ``x0`` (nx,), ``xs_ref`` (N+1, nx), ``us_ref`` (N, nu), ``K`` (N, nu, nx), ``k`` (N, nu), ``alpha``
    float, returning ``xs`` (N+1, nx) and the applied ``us`` (N, nu) of the closed-loop rollout
    ``u_t = clip(us_ref[t] + alpha k[t] + K[t] (x_t - xs_ref[t]), u_min, u_max)``, ``x_{t+1} = step(t, x_t, u_t)``.
    If absent, :func:`solve` runs that loop in Python with :meth:`step`.
    """

    nx: int
    nu: int
    N: int
    u_min: np.ndarray
    u_max: np.ndarray

    def rollout(self, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Open-loop rollout: ``x0`` (nx,), ``us`` (N, nu) -> ``xs`` (N+1, nx) with ``xs[0] = x0``."""
        ...

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the dynamics at time index ``k``: ``x`` (nx,), ``u`` (nu,) -> ``x_{k+1}`` (nx,)."""
        ...

    def linearize(self, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians of the step about ``xs`` (N+1, nx), ``us`` (N, nu) (eq. 4).

        Returns ``A`` (N, nx, nx) and ``B`` (N, nx, nu) with ``x_{k+1} + dx_{k+1} ~ f_k(x_k, u_k) + A_k dx_k + B_k du_k``
        (for the paper's Euler step ``A_k = I + dt df/dx``, ``B_k = dt df/du``).
        """
        ...

    def cost(self, xs: np.ndarray, us: np.ndarray) -> float:
        """Total cost: stage costs ``k = 0..N-1`` plus the terminal cost at ``xs[N]``."""
        ...

    def quadratize(self, xs: np.ndarray, us: np.ndarray) -> CostDerivatives:
        """Cost derivatives about ``xs`` (N+1, nx), ``us`` (N, nu) (eqs. 5-6); see :class:`CostDerivatives`."""
        ...


class NonFiniteError(ValueError):
    """The problem returned non-finite values where the solver cannot recover (e.g. the initial rollout)."""


# ---------------------------------------------------------------------------------------------------------
# Box-constrained QP (projected Newton, Tassa et al. 2014)
# ---------------------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------------------
# Configuration, status, results
# ---------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ILQGConfig:
    """Options of :func:`solve`.  All fields are validated in ``__post_init__`` (``ValueError`` names the field)."""

    max_iter: int = 500
    """Maximum number of iterations (backward pass + line search), >= 1."""

    tol: float = 1e-6
    """Stop (CONVERGED_COST) when an accepted step lowers the cost by less than ``tol * |cost|``, or when no
    step is accepted and the expected reduction is below that: "the cost cannot be significantly decreased".
    Dimensionless, >= 0."""

    grad_tol: float = 1e-6
    """Stop (CONVERGED_GRADIENT) when ``max_t max_i |k_t,i| / (|u_t,i| + 1) < grad_tol`` (Tassa's feed-forward
    gradient norm, here the max over time) and ``mu <= grad_mu_max``.  Control units, >= 0."""

    grad_mu_max: float = 1e-5
    """The gradient criterion (and the no-acceptable-step convergence test) only applies while
    ``mu <= grad_mu_max``, so that a step shrunk by heavy regularisation is not mistaken for convergence. >= 0."""

    mu_init: float = 1e-6
    """Initial regularisation, >= 0 (0: plain Newton/Riccati step).  Units of ``Quu`` (cost / control^2) for
    ``regularization="control"``, of ``Vxx`` (cost / state^2) for ``"state"``."""

    mu_min: float = 1e-6
    """Smallest non-zero regularisation, > 0: a decrease below it sets ``mu = 0``; an increase starts from it."""

    mu_max: float = 1e10
    """Stop (REGULARIZATION_FAILED) when ``mu`` would exceed this; must be > ``mu_min``."""

    mu_factor: float = 1.6
    """Base factor of the regularisation schedule (Tassa 2012, Sec. II-F), > 1.  Increase:
    ``dmu = max(dmu * f, f); mu = max(mu * dmu, mu_min)``; decrease: ``dmu = min(dmu / f, 1 / f);
    mu = mu * dmu if mu * dmu >= mu_min else 0``."""

    regularization: Literal["control", "state"] = "control"
    """``"control"``: ``Quu + mu I``; ``"state"``: ``mu`` on ``V'xx`` (``Quu + mu B^T B``, ``Qux + mu B^T A``)."""

    alpha_min: float = 2.0**-10
    """Smallest line-search step; steps are ``1, alpha_factor, alpha_factor^2, ... >= alpha_min``; in (0, 1]."""

    alpha_factor: float = 0.5
    """Line-search step decrease factor, in (0, 1)."""

    alpha_adaptive: bool = False
    """Start each line search one step above the previous accepted step (``alpha_prev / alpha_factor``,
    capped at 1) instead of at 1: saves the rollouts of steps that were too long in the last iteration
    (on the 7-DoF reach most accepted steps are < 0.1). The accepted step can then be shorter than the
    longest acceptable one, but it may double every iteration."""

    z_min: float = 1e-4
    """Accept a step when ``actual / expected`` cost reduction exceeds ``z_min`` (and actual > 0); in [0, 1)."""

    refresh_gains: bool = True
    """After stopping on an accepted step, run one more linearise/quadratise/backward pass so that the returned
    ``K`` is computed about the returned ``(xs, us)`` (costs one extra linearisation)."""

    boxqp_max_iter: int = 100
    """Maximum projected-Newton iterations of the per-step box-QP, >= 1."""

    boxqp_min_grad: float = 1e-8
    """Box-QP stop: free-gradient norm, >= 0."""

    boxqp_min_rel_improve: float = 1e-8
    """Box-QP stop: relative improvement of the QP value, >= 0."""

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, allowed: str) -> None:
            if not ok:
                raise ValueError(f"ILQGConfig.{name} must be {allowed}, got {getattr(self, name)!r}")

        def is_int(v: Any) -> bool:
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

        def is_real(v: Any) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)

        check("max_iter", is_int(self.max_iter) and self.max_iter >= 1, "an integer >= 1")
        check("boxqp_max_iter", is_int(self.boxqp_max_iter) and self.boxqp_max_iter >= 1, "an integer >= 1")
        for name in ("tol", "grad_tol", "grad_mu_max", "mu_init", "boxqp_min_grad", "boxqp_min_rel_improve"):
            check(name, is_real(getattr(self, name)) and getattr(self, name) >= 0, "a finite number >= 0")
        check("mu_min", is_real(self.mu_min) and self.mu_min > 0, "a finite number > 0")
        check("mu_max", is_real(self.mu_max) and is_real(self.mu_min) and self.mu_max > self.mu_min,
              f"a finite number > mu_min ({self.mu_min!r})")
        check("mu_init", self.mu_init <= self.mu_max, f"<= mu_max ({self.mu_max!r})")
        check("mu_factor", is_real(self.mu_factor) and self.mu_factor > 1, "a finite number > 1")
        check("regularization", self.regularization in ("control", "state"), "'control' or 'state'")
        check("alpha_min", is_real(self.alpha_min) and 0 < self.alpha_min <= 1, "in (0, 1]")
        check("alpha_factor", is_real(self.alpha_factor) and 0 < self.alpha_factor < 1, "in (0, 1)")
        check("z_min", is_real(self.z_min) and 0 <= self.z_min < 1, "in [0, 1)")
        check("refresh_gains", isinstance(self.refresh_gains, (bool, np.bool_)), "a bool")
        check("alpha_adaptive", isinstance(self.alpha_adaptive, (bool, np.bool_)), "a bool")

    @property
    def alphas(self) -> tuple[float, ...]:
        """The line-search steps ``1, alpha_factor, ...`` down to ``alpha_min``."""
        out, a = [], 1.0
        while a >= self.alpha_min * (1 - 1e-12):
            out.append(a)
            a *= self.alpha_factor
        return tuple(out)


class Status(enum.Enum):
    """Why :func:`solve` stopped.  ``status.message`` is a human-readable explanation."""

    CONVERGED_COST = "converged: the cost cannot be significantly decreased (relative change < tol)"
    CONVERGED_GRADIENT = "converged: feed-forward gradient max|k|/(|u|+1) < grad_tol"
    MAX_ITERATIONS = "stopped: maximum number of iterations reached"
    REGULARIZATION_FAILED = (
        "failed: regularisation mu exceeded mu_max (Quu not positive definite or no line-search step accepted)"
    )
    NONFINITE = "failed: the problem returned non-finite derivatives; last finite trajectory returned"
    USER_STOPPED = "stopped: the callback returned True"

    @property
    def message(self) -> str:
        return self.value

    @property
    def converged(self) -> bool:
        return self in (Status.CONVERGED_COST, Status.CONVERGED_GRADIENT)


@dataclasses.dataclass(frozen=True)
class IterLog:
    """One iteration of :func:`solve`.

    Attributes:
        iteration: 1-based iteration number.
        cost: total cost after the iteration (of the accepted trajectory, or unchanged if rejected).
        reduction: actual cost reduction of the accepted step (0.0 if no step was accepted).
        expected: expected reduction ``-(alpha dV1 + alpha^2 dV2)`` at the accepted ``alpha`` (at ``alpha = 1``
            if none was accepted).
        mu: regularisation used by this iteration's backward pass.
        alpha: accepted line-search step (0.0 if none was accepted).
        accepted: whether a step was accepted.
        grad_norm: ``max_t max_i |k_t,i| / (|u_t,i| + 1)`` of this backward pass.
        t_linearize, t_quadratize, t_backward, t_forward: wall-clock seconds spent in each phase (0.0 when the
            phase was skipped, e.g. derivatives reused after a rejected step).
    """

    iteration: int
    cost: float
    reduction: float
    expected: float
    mu: float
    alpha: float
    accepted: bool
    grad_norm: float
    t_linearize: float
    t_quadratize: float
    t_backward: float
    t_forward: float


@dataclasses.dataclass(frozen=True)
class Solution:
    """Result of :func:`solve`.

    Sign convention (the paper's eqs. 7-8, ``L_k = K[t]``): the locally optimal feedback law is

        ``u = us[t] + K[t] @ (x - xs[t])``

    (plus ``alpha * k[t]`` inside the solver's line search).

    Attributes:
        xs: (N+1, nx) nominal states (the rollout of ``us`` from ``x0``).
        us: (N, nu) nominal controls, within ``[u_min, u_max]``.
        K: (N, nu, nx) feedback gains ``L_k``; rows of clamped controls are exactly zero.
        k: (N, nu) feed-forward correction of the last backward pass (about 0 at convergence).
        clamped: (N, nu) bool, control dimensions on a bound in the last backward pass's box-QP (their ``K``
            rows are zero).
        cost: total cost of ``(xs, us)``.
        iterations: number of iterations run.
        status: why the solver stopped (``status.message`` explains).
        log: per-iteration :class:`IterLog` records.
        mu: final regularisation.
        gains_current: True when ``K``/``k`` were computed about the returned ``(xs, us)``; False when they come
            from the trajectory before the last accepted step (no refresh possible or ``refresh_gains=False``)
            or no backward pass succeeded (then ``K`` and ``k`` are zero).
    """

    xs: np.ndarray
    us: np.ndarray
    K: np.ndarray
    k: np.ndarray
    clamped: np.ndarray
    cost: float
    iterations: int
    status: Status
    log: tuple[IterLog, ...]
    mu: float
    gains_current: bool

    @property
    def converged(self) -> bool:
        """True for CONVERGED_COST and CONVERGED_GRADIENT."""
        return self.status.converged

    @property
    def message(self) -> str:
        return self.status.message


# ---------------------------------------------------------------------------------------------------------
# Backward pass
# ---------------------------------------------------------------------------------------------------------


class _Backward:
    """Preallocated workspace and the backward pass (eqs. 5-6 -> the affine law l_k + L_k dx of eq. 8).

    Layout: augmented variable ``z = [du; 1; dx]`` (size ``m = nu + 1 + nx``); see the module docstring.
    """

    def __init__(self, N: int, nx: int, nu: int, cfg: ILQGConfig) -> None:
        self.N, self.nx, self.nu, self.cfg = N, nx, nu, cfg
        m = nu + 1 + nx
        self.Fa = np.zeros((N, nx + 1, m))  # [[0, 1, 0], [B, 0, A]]
        self.Fa[:, 0, nu] = 1.0
        self.FaT = np.zeros((N, m, nx + 1))
        self.La = np.zeros((N, m, m))  # [[luu, lu, lux], [lu^T, 0, lx^T], [lux^T, lx, lxx]]
        self.Ha = np.zeros((N, m, m))  # augmented Q-function Hessians (unregularised)
        self.VaN = np.zeros((nx + 1, nx + 1))  # terminal value function
        self.KK = np.zeros((N, nu, nx + 1))  # [k | K] per step
        self.clamped = np.zeros((N, nu), dtype=bool)
        self.G = np.zeros((m, nx + 1))  # [[k, K], [1, 0], [0, I]]
        self.G[nu, 0] = 1.0
        self.G[nu + 1 :, 1:] = np.eye(nx)
        self.dV1 = 0.0
        self.dV2 = 0.0
        self.n_boxqp = 0

    def load(self, A: np.ndarray, B: np.ndarray, d: Any) -> None:
        """Copy the dynamics Jacobians (eq. 4) and cost derivatives (eqs. 5-6) into the augmented arrays."""
        N, nx, nu = self.N, self.nx, self.nu
        s = nu + 1
        Fa, La = self.Fa, self.La
        Fa[:, 1:, :nu] = B
        Fa[:, 1:, s:] = A
        self.FaT[:] = Fa.transpose(0, 2, 1)
        lx, lu = d.lx, d.lu
        luu = d.luu
        lxx = d.lxx
        La[:, :nu, :nu] = luu
        La[:, :nu, :nu] += luu.transpose(0, 2, 1)
        La[:, :nu, :nu] *= 0.5
        La[:, :nu, nu] = lu
        La[:, :nu, s:] = d.lux
        La[:, nu, :nu] = lu
        La[:, nu, s:] = lx[:N]
        La[:, s:, :nu] = d.lux.transpose(0, 2, 1)
        La[:, s:, nu] = lx[:N]
        La[:, s:, s:] = lxx[:N]
        La[:, s:, s:] += lxx[:N].transpose(0, 2, 1)
        La[:, s:, s:] *= 0.5
        self.VaN[0, 1:] = lx[N]
        self.VaN[1:, 0] = lx[N]
        self.VaN[1:, 1:] = 0.5 * (lxx[N] + lxx[N].T)

    def run(self, mu: float, lo: np.ndarray, hi: np.ndarray, bounded: bool) -> bool:
        """Riccati-like recursion from ``t = N-1`` down to 0 with regularisation ``mu``.

        ``lo = u_min - us``, ``hi = u_max - us`` (N, nu) bound the correction ``du``.  Fills ``KK`` ([k | K]),
        ``clamped``, ``Ha`` and the expected-reduction terms ``dV1 = sum k^T Qu`` and
        ``dV2 = 1/2 sum k^T Quu k``.  Returns False if some (regularised) ``Quu`` is not positive definite, a
        box-QP fails, or the recursion overflows.
        """
        nu, nx = self.nu, self.nx
        Fa, FaT, La, Ha, KK, G = self.Fa, self.FaT, self.La, self.Ha, self.KK, self.G
        clamped = self.clamped
        clamped[:] = False
        Gu = G[:nu]  # view: rows [k | K]
        Gt = G.T
        state_reg = self.cfg.regularization == "state" and mu > 0.0
        muI = mu * np.eye(nu) if (mu > 0.0 and not state_reg) else None
        cfg = self.cfg
        posv = _posv
        matmul = np.matmul
        V = self.VaN.copy()
        self.n_boxqp = 0
        with np.errstate(all="ignore"):
            for t in range(self.N - 1, -1, -1):
                H = Ha[t]
                matmul(FaT[t] @ V, Fa[t], out=H)
                H += La[t]
                if state_reg:
                    R = mu * (FaT[t, :nu, 1:] @ Fa[t, 1:])  # mu [B^T B, 0, B^T A]
                    Quu = H[:nu, :nu] + R[:, :nu]
                    rhs = H[:nu, nu:] + R[:, nu:]
                elif muI is not None:
                    Quu = H[:nu, :nu] + muI
                    rhs = H[:nu, nu:]
                else:
                    Quu = H[:nu, :nu]
                    rhs = H[:nu, nu:]
                # Quu [k | K] = -[Qu | Qux]  (one Cholesky factorisation + solve; info > 0: not PD)
                _, X, info = posv(Quu, rhs)
                if info != 0:
                    return False
                np.negative(X, out=Gu)
                if bounded and (np.count_nonzero(Gu[:, 0] < lo[t]) or np.count_nonzero(Gu[:, 0] > hi[t])):
                    self.n_boxqp += 1
                    res = _box_qp_core(
                        Quu, rhs[:, 0], lo[t], hi[t], Gu[:, 0],
                        cfg.boxqp_max_iter, cfg.boxqp_min_grad, cfg.boxqp_min_rel_improve,
                    )
                    if not res.status.success:
                        return False
                    c = res.clamped
                    Gu[:, 0] = res.x
                    if c.any():
                        free = ~c
                        Gu[c, 1:] = 0.0  # L_k = 0 for controls on a bound (paper, Sec. III-C)
                        if res.chol_free is not None:
                            Gu[free, 1:] = -_chol_solve(res.chol_free, rhs[free, 1:])
                        clamped[t] = c
                KK[t] = Gu
                # Va = Ga^T Ha Ga: Vx = Qx + K^T Qu + Qxu k + K^T Quu k, Vxx = Qxx + K^T Quu K + K^T Qux + Qux^T K
                V = Gt @ (H @ G)
                V += V.T
                V *= 0.5
            if not (np.isfinite(KK).all() and np.isfinite(V).all()):
                return False
            kk = KK[:, :, 0]
            self.dV1 = float(np.einsum("ti,ti->", kk, Ha[:, :nu, nu]))
            self.dV2 = 0.5 * float(np.einsum("ti,tij,tj->", kk, Ha[:, :nu, :nu], kk))
        return math.isfinite(self.dV1) and math.isfinite(self.dV2)


# ---------------------------------------------------------------------------------------------------------
# Solver
# ---------------------------------------------------------------------------------------------------------


def _as_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _finite_cost(problem: Problem, xs: np.ndarray, us: np.ndarray) -> float:
    """Total cost, with NaN/inf (or a non-finite trajectory) mapped to +inf."""
    if not np.isfinite(xs).all():
        return math.inf
    with np.errstate(all="ignore"):
        c = float(problem.cost(xs, us))
    return c if math.isfinite(c) else math.inf


def _rollout_closed_loop_python(
    problem: Problem, x0: np.ndarray, xs: np.ndarray, us: np.ndarray, K: np.ndarray, k: np.ndarray,
    alpha: float, u_min: np.ndarray, u_max: np.ndarray, bounded: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop rollout ``u = clip(us[t] + alpha k[t] + K[t] (x - xs[t]))`` with ``problem.step``.

    Stops early (remaining states NaN) once the state becomes non-finite.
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


def _increase(mu: float, dmu: float, cfg: ILQGConfig) -> tuple[float, float]:
    dmu = max(dmu * cfg.mu_factor, cfg.mu_factor)
    return max(mu * dmu, cfg.mu_min), dmu


def _decrease(mu: float, dmu: float, cfg: ILQGConfig) -> tuple[float, float]:
    dmu = min(dmu / cfg.mu_factor, 1.0 / cfg.mu_factor)
    mu = mu * dmu
    return (mu if mu >= cfg.mu_min else 0.0), dmu


def solve(
    problem: Problem,
    x0: np.ndarray,
    us_init: np.ndarray,
    config: ILQGConfig = ILQGConfig(),
    *,
    callback: Callable[[IterLog], bool | None] | None = None,
    verbose: bool = False,
) -> Solution:
    """Solve the optimal control problem with iLQG / control-limited DDP (paper, Sec. II-A).

    Args:
        problem: see :class:`Problem`.
        x0: (nx,) initial state.
        us_init: (N, nu) initial control sequence (e.g. gravity compensation repeated); clipped to the bounds.
        config: solver options.
        callback: called with the :class:`IterLog` after every iteration; returning True stops the solver
            (status USER_STOPPED, unless it had converged in that iteration).
        verbose: print one line per iteration.

    Returns:
        :class:`Solution` (``K`` is the paper's ``L_k``; the feedback law is ``u = us[t] + K[t] (x - xs[t])``).

    Raises:
        ValueError: inconsistent shapes / bounds.
        NonFiniteError: the initial rollout or its cost is not finite (nothing valid to return).
    """
    cfg = config
    if not isinstance(cfg, ILQGConfig):
        raise TypeError(f"config must be an ILQGConfig, got {type(cfg).__name__}")
    nx, nu, N = int(problem.nx), int(problem.nu), int(problem.N)
    if nx < 1 or nu < 1 or N < 1:
        raise ValueError(f"problem dimensions must be >= 1, got nx={nx}, nu={nu}, N={N}")
    x0 = _as_array("x0", x0, (nx,)).copy()
    if not np.isfinite(x0).all():
        raise NonFiniteError("x0 is not finite")
    us_init = _as_array("us_init", us_init, (N, nu))
    u_min = np.broadcast_to(np.asarray(problem.u_min, dtype=float), (nu,)).copy()
    u_max = np.broadcast_to(np.asarray(problem.u_max, dtype=float), (nu,)).copy()
    if np.isnan(u_min).any() or np.isnan(u_max).any() or (u_min > u_max).any():
        raise ValueError("problem bounds must satisfy u_min <= u_max (no NaN)")
    bounded = bool(np.isfinite(u_min).any() or np.isfinite(u_max).any())
    if not np.isfinite(us_init).all():
        raise NonFiniteError("us_init is not finite")
    fast_forward = getattr(problem, "rollout_closed_loop", None)

    def forward(xs_ref, us_ref, K, k, alpha):
        if fast_forward is not None:
            xs_n, us_n = fast_forward(x0, xs_ref, us_ref, K, k, alpha)
            xs_n = _as_array("rollout_closed_loop xs", xs_n, (N + 1, nx))
            us_n = _as_array("rollout_closed_loop us", us_n, (N, nu))
            if bounded and ((us_n < u_min).any() or (us_n > u_max).any()):
                raise ValueError("problem.rollout_closed_loop must clip the controls to [u_min, u_max]")
            return xs_n, us_n
        return _rollout_closed_loop_python(problem, x0, xs_ref, us_ref, K, k, alpha, u_min, u_max, bounded)

    us = np.clip(us_init, u_min, u_max)
    xs = _as_array("problem.rollout(x0, us)", problem.rollout(x0, us), (N + 1, nx))
    cost = _finite_cost(problem, xs, us)
    if not math.isfinite(cost):
        raise NonFiniteError("the initial rollout or its cost is not finite: check x0, us_init and the model")

    bw = _Backward(N, nx, nu, cfg)
    alphas = cfg.alphas
    first_alpha = 0  # index into alphas where the next line search starts (alpha_adaptive)
    mu, dmu = float(cfg.mu_init), 1.0
    K = np.zeros((N, nu, nx))
    kff = np.zeros((N, nu))
    clamped = np.zeros((N, nu), dtype=bool)
    gains_current = False  # K/kff computed about the current (xs, us)?
    derivs_current = False
    logs: list[IterLog] = []
    status: Status | None = None
    iteration = 0

    def derivatives() -> tuple[bool, float, float]:
        """Linearise + quadratise about (xs, us) and load the backward workspace; False if non-finite."""
        t0 = time.perf_counter()
        A, B = problem.linearize(xs, us)
        t1 = time.perf_counter()
        d = problem.quadratize(xs, us)
        t2 = time.perf_counter()
        A = _as_array("linearize A", A, (N, nx, nx))
        B = _as_array("linearize B", B, (N, nx, nu))
        lx = _as_array("quadratize lx", d.lx, (N + 1, nx))
        lu = _as_array("quadratize lu", d.lu, (N, nu))
        lxx = _as_array("quadratize lxx", d.lxx, (N + 1, nx, nx))
        luu = _as_array("quadratize luu", d.luu, (N, nu, nu))
        lux = _as_array("quadratize lux", d.lux, (N, nu, nx))
        arrays = (A, B, lx, lu, lxx, luu, lux)
        if not all(np.isfinite(a).all() for a in arrays):
            return False, t1 - t0, t2 - t1
        bw.load(A, B, CostDerivatives(lx=lx, lu=lu, lxx=lxx, luu=luu, lux=lux))
        return True, t1 - t0, t2 - t1

    def backward_with_retries() -> bool:
        """Backward pass, raising mu until it succeeds; False once mu exceeds mu_max."""
        nonlocal mu, dmu
        lo, hi = u_min - us, u_max - us
        while not bw.run(mu, lo, hi, bounded):
            mu, dmu = _increase(mu, dmu, cfg)
            if mu > cfg.mu_max:
                return False
        return True

    if verbose:
        print(f"iLQG: N={N} nx={nx} nu={nu} initial cost {cost:.6e}")
    while iteration < cfg.max_iter:
        iteration += 1
        t_lin = t_quad = t_fwd = 0.0
        if not derivs_current:
            ok, t_lin, t_quad = derivatives()
            if not ok:
                status = Status.NONFINITE
                break
            derivs_current = True

        t0 = time.perf_counter()
        ok = backward_with_retries()
        t_bwd = time.perf_counter() - t0
        if not ok:
            status = Status.REGULARIZATION_FAILED
            break
        mu_used = mu
        K_new = bw.KK[:, :, 1:].copy()
        k_new = bw.KK[:, :, 0].copy()
        dV1, dV2 = bw.dV1, bw.dV2
        grad_norm = float(np.max(np.abs(k_new) / (np.abs(us) + 1.0)))

        accepted, alpha, reduction = False, 0.0, 0.0
        expected = -(dV1 + dV2)
        if grad_norm < cfg.grad_tol and mu <= cfg.grad_mu_max:
            status = Status.CONVERGED_GRADIENT
            K, kff, clamped, gains_current = K_new, k_new, bw.clamped.copy(), True
        else:
            t0 = time.perf_counter()
            for ia in range(first_alpha, len(alphas)):
                a = alphas[ia]
                xs_n, us_n = forward(xs, us, K_new, k_new, a)
                cost_n = _finite_cost(problem, xs_n, us_n)
                actual = cost - cost_n
                exp_a = -(a * dV1 + a * a * dV2)
                z = actual / exp_a if exp_a > 0 else math.copysign(1.0, actual)
                if actual > 0 and z > cfg.z_min:
                    accepted, alpha, reduction, expected = True, a, actual, exp_a
                    if cfg.alpha_adaptive:
                        first_alpha = max(ia - 1, 0)
                    break
            t_fwd = time.perf_counter() - t0
            K, kff, clamped = K_new, k_new, bw.clamped.copy()
            if accepted:
                rel = reduction / max(abs(cost), 1e-300)
                xs, us, cost = xs_n, us_n, cost_n
                derivs_current = False
                gains_current = False
                mu, dmu = _decrease(mu, dmu, cfg)
                if rel < cfg.tol:
                    status = Status.CONVERGED_COST
            else:
                gains_current = True
                first_alpha = 0  # the next (more regularised) search tries every step again
                if expected < cfg.tol * abs(cost) and mu <= cfg.grad_mu_max:
                    status = Status.CONVERGED_COST
                else:
                    mu, dmu = _increase(mu, dmu, cfg)
                    if mu > cfg.mu_max:
                        status = Status.REGULARIZATION_FAILED

        entry = IterLog(
            iteration=iteration, cost=cost, reduction=reduction, expected=expected, mu=mu_used, alpha=alpha,
            accepted=accepted, grad_norm=grad_norm, t_linearize=t_lin, t_quadratize=t_quad, t_backward=t_bwd,
            t_forward=t_fwd,
        )
        logs.append(entry)
        if verbose:
            print(
                f"iter {iteration:4d}  cost {cost:.8e}  red {reduction:.3e}  exp {expected:.3e}  "
                f"mu {mu_used:.2e}  alpha {alpha:.4g}  grad {grad_norm:.2e}  "
                f"[ms: lin {1e3 * t_lin:.1f} quad {1e3 * t_quad:.1f} bwd {1e3 * t_bwd:.1f} fwd {1e3 * t_fwd:.1f}]"
            )
        if callback is not None and callback(entry) is True and status is None:
            status = Status.USER_STOPPED
        if status is not None:
            break
    if status is None:
        status = Status.MAX_ITERATIONS

    if cfg.refresh_gains and not gains_current and status is not Status.NONFINITE \
            and status is not Status.REGULARIZATION_FAILED:
        ok = derivs_current or derivatives()[0]
        if ok:
            derivs_current = True
            mu_save, dmu_save = mu, dmu
            if backward_with_retries():
                K, kff, clamped = bw.KK[:, :, 1:].copy(), bw.KK[:, :, 0].copy(), bw.clamped.copy()
                gains_current = True
            else:
                mu, dmu = mu_save, dmu_save
    if verbose:
        print(f"iLQG: {status.name} after {iteration} iterations, cost {cost:.8e}: {status.message}")
    return Solution(
        xs=xs, us=us, K=K, k=kff, clamped=clamped, cost=float(cost), iterations=iteration, status=status,
        log=tuple(logs), mu=float(mu), gains_current=gains_current,
    )


# ---------------------------------------------------------------------------------------------------------
# Benchmark: python -m wam_ofc_gym.ilqg
# ---------------------------------------------------------------------------------------------------------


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
    bw = _Backward(N, nx, nu, ILQGConfig())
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


if __name__ == "__main__":  # pragma: no cover
    for bnd in (None, 1e3, 0.5):  # no bounds / finite but inactive / active at most steps
        r = benchmark_backward(bounds=bnd)
        print(
            f"backward pass N=800 nx=14 nu=7 bounds={bnd}: best {1e3 * r['best']:.2f} ms, "
            f"median {1e3 * r['median']:.2f} ms (load {1e3 * r['load']:.2f} ms, box-QP steps {r['n_boxqp']})"
        )
