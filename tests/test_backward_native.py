"""The compiled backward pass (wam_ofc_gym/csrc/riccati.c) against the Python reference of Backward.run.

Both paths run on the same loaded :class:`Backward` data; the switch ``backward.USE_NATIVE`` selects one.
They must agree to rounding (order of summation of the small products): gains ``[k | K]`` and ``Ha`` to
1e-9 of their scale, the clamped sets and the number of box-QP steps exactly, ``dV1``/``dV2`` to 1e-9
relative, the success flag exactly; and :func:`solve` must return the same solution with either path.
The comparisons are skipped only when the native library is not available.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

from wam_ofc_gym.ilqg import ILQGConfig, Status, backward, solve
from wam_ofc_gym.ilqg.backward import Backward, native_riccati_plain
from wam_ofc_gym.ilqg.types import CostDerivatives

sys.path.insert(0, os.path.dirname(__file__))
from test_ilqg import LQProblem, PendulumProblem  # noqa: E402  (the test problems of the solver's tests)

NATIVE = backward.native_backward() is not None
needs_native = pytest.mark.skipif(
    not NATIVE, reason="native library not available (not built, or disabled by WAM_OFC_NATIVE=0)"
)
RTOL = 1e-9


# ---------------------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------------------


def random_problem(rng, N, nx, nu):
    """Random Jacobians A (N, nx, nx), B (N, nx, nu) and a convex cost (CostDerivatives)."""
    A = np.eye(nx) + 0.1 * rng.standard_normal((N, nx, nx))
    B = 0.3 * rng.standard_normal((N, nx, nu))
    Mx = rng.standard_normal((N + 1, nx, nx))
    Mu = rng.standard_normal((N, nu, nu))
    d = CostDerivatives(
        lx=rng.standard_normal((N + 1, nx)),
        lu=rng.standard_normal((N, nu)),
        lxx=Mx @ Mx.transpose(0, 2, 1) / nx,
        luu=Mu @ Mu.transpose(0, 2, 1) / nu + 0.1 * np.eye(nu),
        lux=0.05 * rng.standard_normal((N, nu, nx)),
    )
    return A, B, d


def run_path(monkeypatch, use_native, A, B, d, cfg, mu, lo, hi, bounded):
    """Backward.run on one path; returns a dict of its results (copies)."""
    N, nx, nu = B.shape
    monkeypatch.setattr(backward, "USE_NATIVE", use_native)
    bw = Backward(N, nx, nu, cfg)
    bw.load(A, B, d)
    ok = bw.run(mu, lo, hi, bounded)
    assert bw.native_used is use_native
    return {"ok": ok, "KK": bw.KK.copy(), "clamped": bw.clamped.copy(), "dV1": bw.dV1, "dV2": bw.dV2,
            "n_boxqp": bw.n_boxqp, "Ha": bw.Ha.copy(), "Qu": bw.Qu.copy(), "Quu": bw.Quu.copy()}


def assert_same(py, c):
    """Native results ``c`` equal the Python results ``py`` to rounding."""
    assert c["ok"] == py["ok"]
    assert c["n_boxqp"] == py["n_boxqp"]
    if not py["ok"]:
        return
    for key in ("KK", "Ha"):
        scale = max(1.0, float(np.abs(py[key]).max()))
        err = float(np.abs(c[key] - py[key]).max())
        assert err <= RTOL * scale, f"{key}: max error {err:.3g} vs scale {scale:.3g}"
    np.testing.assert_array_equal(c["clamped"], py["clamped"])
    assert np.all(c["KK"][:, :, 1:][c["clamped"]] == 0.0)  # exactly zero gain rows on a bound
    for key in ("dV1", "dV2"):
        assert math.isfinite(c[key])
        assert abs(c[key] - py[key]) <= RTOL * max(abs(py[key]), 1e-300), key
    np.testing.assert_array_equal(c["Qu"], c["Ha"][:, :c["Qu"].shape[1], c["Qu"].shape[1]])


def bounds_for(kind, rng, A, B, d, cfg, mu, monkeypatch):
    """(lo, hi, bounded) of a bound setting: none, finite but inactive, active at many steps."""
    N, nx, nu = B.shape
    if kind == "none":
        return np.full((N, nu), -np.inf), np.full((N, nu), np.inf), False
    ref = run_path(monkeypatch, False, A, B, d, cfg, mu, np.zeros((N, nu)), np.zeros((N, nu)), False)
    k = np.abs(ref["KK"][:, :, 0])
    if kind == "inactive":
        lim = 10.0 * k.max() + 1.0
        return np.full((N, nu), -lim), np.full((N, nu), lim), True
    # active: asymmetric box cutting the unconstrained k at most steps, one control unbounded below
    lim = np.quantile(k, 0.4)
    lo = -lim * (0.5 + rng.random((N, nu)))
    hi = lim * (0.5 + rng.random((N, nu)))
    lo[:, 0] = -np.inf
    return lo, hi, True


# ---------------------------------------------------------------------------------------------------------
# Backward.run: native vs Python
# ---------------------------------------------------------------------------------------------------------


@needs_native
@pytest.mark.parametrize("N,nx,nu", [(50, 4, 2), (200, 14, 7), (120, 4, 7), (80, 14, 2)])
@pytest.mark.parametrize("regularization", ["control", "state"])
@pytest.mark.parametrize("mu", [0.0, 0.05])
@pytest.mark.parametrize("kind", ["none", "inactive", "active"])
def test_native_matches_python(monkeypatch, N, nx, nu, regularization, mu, kind):
    rng = np.random.default_rng(1000 * nx + 10 * nu + N)
    A, B, d = random_problem(rng, N, nx, nu)
    cfg = ILQGConfig(regularization=regularization)
    lo, hi, bounded = bounds_for(kind, rng, A, B, d, cfg, mu, monkeypatch)
    py = run_path(monkeypatch, False, A, B, d, cfg, mu, lo, hi, bounded)
    c = run_path(monkeypatch, True, A, B, d, cfg, mu, lo, hi, bounded)
    assert py["ok"]
    assert_same(py, c)
    if kind == "active":
        assert py["n_boxqp"] >= N // 4 and py["clamped"].sum() >= N // 4  # the box-QP path is exercised
    else:
        assert py["n_boxqp"] == 0 and not py["clamped"].any()


@needs_native
@pytest.mark.parametrize("regularization", ["control", "state"])
def test_native_not_positive_definite_fails_like_python(monkeypatch, regularization):
    """A concave control cost at one step: both paths fail at mu = 0 and at small mu, succeed at a large mu."""
    rng = np.random.default_rng(7)
    N, nx, nu = 60, 4, 2
    A, B, d = random_problem(rng, N, nx, nu)
    luu = d.luu.copy()
    luu[30] = -50.0 * np.eye(nu)
    d = CostDerivatives(d.lx, d.lu, d.lxx, luu, d.lux)
    cfg = ILQGConfig(regularization=regularization)
    inf = np.full((N, nu), np.inf)
    results = {}
    for mu in (0.0, 1e-3, 1e4):
        py = run_path(monkeypatch, False, A, B, d, cfg, mu, -inf, inf, False)
        c = run_path(monkeypatch, True, A, B, d, cfg, mu, -inf, inf, False)
        assert_same(py, c)
        results[mu] = py["ok"]
    assert results == {0.0: False, 1e-3: False, 1e4: True}


@needs_native
def test_native_nonfinite_fails_like_python(monkeypatch):
    """An overflowing recursion (huge dynamics) fails on both paths; a NaN cost derivative too."""
    rng = np.random.default_rng(3)
    N, nx, nu = 80, 4, 2
    A, B, d = random_problem(rng, N, nx, nu)
    inf = np.full((N, nu), np.inf)
    cfg = ILQGConfig()
    for A_bad, d_bad in ((1e40 * A, d), (A, CostDerivatives(d.lx, d.lu, d.lxx, d.luu, np.where(
            np.arange(N)[:, None, None] == 40, np.nan, d.lux)))):
        for bounded in (False, True):
            py = run_path(monkeypatch, False, A_bad, B, d_bad, cfg, 1e-6, -inf, inf, bounded)
            c = run_path(monkeypatch, True, A_bad, B, d_bad, cfg, 1e-6, -inf, inf, bounded)
            assert py["ok"] is False and c["ok"] is False


@needs_native
def test_native_too_large_falls_back_to_python(monkeypatch):
    """nx above the C limit (32): run() takes the Python path and still fills the results."""
    rng = np.random.default_rng(5)
    A, B, d = random_problem(rng, 5, 33, 2)
    inf = np.full((5, 2), np.inf)
    monkeypatch.setattr(backward, "USE_NATIVE", True)
    bw = Backward(5, 33, 2, ILQGConfig())
    bw.load(A, B, d)
    assert bw.run(1e-6, -inf, inf, False)
    assert bw.native_used is False
    ref = run_path(monkeypatch, False, A, B, d, ILQGConfig(), 1e-6, -inf, inf, False)
    np.testing.assert_array_equal(bw.KK, ref["KK"])


@needs_native
def test_native_load_is_bit_identical_and_paths_mix(monkeypatch):
    """Backward.load in C fills Fa, La, VaN bit-identically; either load works with either run."""
    rng = np.random.default_rng(2)
    N, nx, nu = 40, 4, 2
    A, B, d = random_problem(rng, N, nx, nu)
    d = CostDerivatives(d.lx, d.lu, d.lxx + 0.01 * rng.standard_normal(d.lxx.shape),  # not symmetric
                        d.luu + 0.01 * rng.standard_normal(d.luu.shape), d.lux)
    lo, hi = np.full((N, nu), -0.3), np.full((N, nu), 0.3)
    cfg = ILQGConfig()
    loaded = {}
    for use_native in (False, True):
        monkeypatch.setattr(backward, "USE_NATIVE", use_native)
        bw = Backward(N, nx, nu, cfg)
        bw.load(A, B, d)
        loaded[use_native] = bw
    for name in ("Fa", "La", "VaN"):
        np.testing.assert_array_equal(getattr(loaded[True], name), getattr(loaded[False], name))
    ref = run_path(monkeypatch, False, A, B, d, cfg, 1e-6, lo, hi, True)
    for load_native, run_native in ((True, False), (False, True)):
        monkeypatch.setattr(backward, "USE_NATIVE", load_native)
        bw = Backward(N, nx, nu, cfg)
        bw.load(A, B, d)
        monkeypatch.setattr(backward, "USE_NATIVE", run_native)
        assert bw.run(1e-6, lo, hi, True) and bw.native_used is run_native
        assert bw.n_boxqp > 0
        if not run_native:  # Python run after the native load: the same numbers as the pure Python path
            np.testing.assert_array_equal(bw.KK, ref["KK"])
        else:
            assert np.abs(bw.KK - ref["KK"]).max() <= RTOL * np.abs(ref["KK"]).max()
            np.testing.assert_array_equal(bw.clamped, ref["clamped"])


@needs_native
def test_native_is_the_default_path():
    rng = np.random.default_rng(0)
    A, B, d = random_problem(rng, 20, 4, 2)
    bw = Backward(20, 4, 2, ILQGConfig())
    bw.load(A, B, d)
    inf = np.full((20, 2), np.inf)
    assert backward.USE_NATIVE
    assert bw.run(1e-6, -inf, inf, False) and bw.native_used


@needs_native
@pytest.mark.parametrize("N,nx,nu", [(50, 4, 2), (150, 14, 7)])
def test_plain_riccati_floor_matches_unregularised_backward(monkeypatch, N, nx, nu):
    """The benchmark's compiled floor is the unconstrained, unregularised recursion of Backward.run."""
    rng = np.random.default_rng(11)
    A, B, d = random_problem(rng, N, nx, nu)
    inf = np.full((N, nu), np.inf)
    py = run_path(monkeypatch, False, A, B, d, ILQGConfig(), 0.0, -inf, inf, False)
    KK = native_riccati_plain(A, B, d)
    assert np.abs(KK - py["KK"]).max() <= RTOL * np.abs(py["KK"]).max()


# ---------------------------------------------------------------------------------------------------------
# solve: same solution with either path
# ---------------------------------------------------------------------------------------------------------


def solve_both(monkeypatch, make_problem, x0, us0, cfg):
    out = []
    for use_native in (False, True):
        monkeypatch.setattr(backward, "USE_NATIVE", use_native)
        out.append(solve(make_problem(), x0, us0, cfg))
    return out


def assert_same_solution(a, b, atol):
    assert a.status == b.status and a.iterations == b.iterations
    assert [lg.accepted for lg in a.log] == [lg.accepted for lg in b.log]
    np.testing.assert_array_equal(a.clamped, b.clamped)
    np.testing.assert_allclose(b.us, a.us, rtol=0, atol=atol)
    np.testing.assert_allclose(b.xs, a.xs, rtol=0, atol=atol)
    np.testing.assert_allclose(b.K, a.K, rtol=0, atol=atol * max(1.0, np.abs(a.K).max()))
    assert b.cost == pytest.approx(a.cost, rel=1e-10, abs=1e-12)


@needs_native
@pytest.mark.parametrize("regularization", ["control", "state"])
@pytest.mark.parametrize("bounded", [False, True])
def test_solve_lq_same_with_either_path(monkeypatch, regularization, bounded):
    rng = np.random.default_rng(0)
    prob = LQProblem(rng, N=40, nx=4, nu=3)
    x0 = 2.0 * rng.standard_normal(prob.nx)
    if bounded:
        _, _, _, us_unc = prob.riccati(x0)
        lim = 0.4 * np.max(np.abs(us_unc))
        prob.u_min, prob.u_max = np.full(3, -lim), np.full(3, 0.8 * lim)
    cfg = ILQGConfig(regularization=regularization, tol=1e-12, grad_tol=1e-10)
    a, b = solve_both(monkeypatch, lambda: prob, x0, np.zeros((prob.N, prob.nu)), cfg)
    assert a.converged
    if bounded:
        assert a.clamped.any()
    assert_same_solution(a, b, atol=1e-9)


@needs_native
@pytest.mark.parametrize("u_lim", [np.inf, 4.0])
@pytest.mark.parametrize("regularization", ["control", "state"])
def test_solve_pendulum_same_with_either_path(monkeypatch, u_lim, regularization):
    rng = np.random.default_rng(0)
    us0 = 0.1 * rng.standard_normal((150, 1))
    cfg = ILQGConfig(max_iter=300, regularization=regularization)
    a, b = solve_both(monkeypatch, lambda: PendulumProblem(u_lim=u_lim), np.zeros(2), us0, cfg)
    assert a.converged and a.status is not Status.REGULARIZATION_FAILED
    if np.isfinite(u_lim):
        assert a.clamped.any()
    assert_same_solution(a, b, atol=1e-9)
