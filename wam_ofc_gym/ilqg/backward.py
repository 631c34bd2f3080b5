"""Backward pass of the iLQG solver: the Riccati-like recursion that gives ``du_k = l_k + L_k dx_k``.

From the linearised dynamics (**eq. 4**) and the quadratic cost model (**eqs. 5-6**) it computes the
affine correction of **eq. 8** (``k[t]`` and ``K[t]`` here; ``K`` is the paper's ``L_k`` of eqs. 7-8).
Control bounds are handled with the projected-Newton box-QP of :mod:`.boxqp` per step; the rows of ``L_k``
of controls clamped on a bound are exactly zero.

Regularisation (Tassa, Erez & Todorov, IROS 2012): ``"control"`` adds ``mu I`` to ``Quu``; ``"state"`` adds
``mu`` to ``V'xx`` (their eq. 10: ``Quu + mu B^T B``, ``Qux + mu B^T A``). The gains use the regularised
terms; the value-function update and the expected reduction use the unregularised ``Q`` (their eq. 11).

Implementation (speed). The recursion works on an *augmented* Q-function. With ``z = [du; 1; dx]`` (length
``nu + 1 + nx``) and ``y = [1; dx']`` the linearised step is ``y = Fa_k z`` with
``Fa_k = [[0, 1, 0], [B_k, 0, A_k]]`` and the value function is ``V'(y) = 1/2 y^T Va' y`` with
``Va' = [[*, Vx'^T], [Vx', Vxx']]``.  Then

    Ha_k = La_k + Fa_k^T Va' Fa_k = [[Quu, Qu, Qux], [Qu^T, *, Qx^T], [Qux^T, Qx, Qxx]]

gives every Q-function term in two small matrix products, ``[Qu | Qux]`` is contiguous, and one LAPACK
``posv`` call solves ``Quu [k | K] = -[Qu | Qux]`` (and tests positive-definiteness).  The new value
function is ``Va = Ga^T Ha Ga`` with ``Ga = [[k, K], [1, 0], [0, I]]``.  The box-QP runs only when the
unconstrained step violates a bound (if it does not, it is the exact solution of the box-QP).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg import lapack

from .boxqp import _box_qp_core, _chol_solve
from .types import ILQGConfig

__all__ = ["Backward"]

_posv = lapack.dposv


class Backward:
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
