"""Tests of the generic iLQG / control-limited DDP solver (wam_ofc_gym.ilqg)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

from wam_ofc_gym.ilqg import (
    BoxQPStatus,
    CostDerivatives,
    ILQGConfig,
    IterLog,
    NonFiniteError,
    Problem,
    Status,
    box_qp,
    solve,
)

# ---------------------------------------------------------------------------------------------------------
# Test problems
# ---------------------------------------------------------------------------------------------------------


class LQProblem:
    """Time-varying affine dynamics x' = A_k x + B_k u + c_k and quadratic cost with a cross term.

    l_k = 1/2 x^T Q_k x + 1/2 u^T R_k u + u^T P_k x + q_k^T x + r_k^T u, h = 1/2 x^T Qf x + qf^T x.
    """

    def __init__(self, rng: np.random.Generator, N: int = 40, nx: int = 4, nu: int = 2,
                 u_min: float = -np.inf, u_max: float = np.inf) -> None:
        self.N, self.nx, self.nu = N, nx, nu
        self.u_min = np.full(nu, u_min, dtype=float)
        self.u_max = np.full(nu, u_max, dtype=float)
        self.A = np.eye(nx) + 0.1 * rng.standard_normal((N, nx, nx))
        self.B = 0.3 * rng.standard_normal((N, nx, nu))
        self.c = 0.1 * rng.standard_normal((N, nx))
        Mq = rng.standard_normal((N, nx, nx))
        self.Q = Mq @ Mq.transpose(0, 2, 1) / nx + 0.1 * np.eye(nx)
        Mr = rng.standard_normal((N, nu, nu))
        self.R = Mr @ Mr.transpose(0, 2, 1) / nu + 0.5 * np.eye(nu)
        # cross term small enough to keep the stage Hessian [[Q, P^T], [P, R]] positive definite
        self.P = 0.1 * rng.standard_normal((N, nu, nx))
        self.q = rng.standard_normal((N, nx))
        self.r = rng.standard_normal((N, nu))
        Mf = rng.standard_normal((nx, nx))
        self.Qf = Mf @ Mf.T + np.eye(nx)
        self.qf = rng.standard_normal(nx)

    def step(self, k, x, u):
        return self.A[k] @ x + self.B[k] @ u + self.c[k]

    def rollout(self, x0, us):
        xs = np.empty((self.N + 1, self.nx))
        xs[0] = x0
        for k in range(self.N):
            xs[k + 1] = self.step(k, xs[k], us[k])
        return xs

    def linearize(self, xs, us):
        return self.A.copy(), self.B.copy()

    def cost(self, xs, us):
        x, xN = xs[:-1], xs[-1]
        c = 0.5 * np.einsum("ti,tij,tj->", x, self.Q, x) + 0.5 * np.einsum("ti,tij,tj->", us, self.R, us)
        c += np.einsum("ti,tij,tj->", us, self.P, x) + np.sum(self.q * x) + np.sum(self.r * us)
        c += 0.5 * xN @ self.Qf @ xN + self.qf @ xN
        return float(c)

    def quadratize(self, xs, us):
        x = xs[:-1]
        lx = np.empty((self.N + 1, self.nx))
        lx[:-1] = np.einsum("tij,tj->ti", self.Q, x) + np.einsum("tji,tj->ti", self.P, us) + self.q
        lx[-1] = self.Qf @ xs[-1] + self.qf
        lu = np.einsum("tij,tj->ti", self.R, us) + np.einsum("tij,tj->ti", self.P, x) + self.r
        lxx = np.concatenate([self.Q, self.Qf[None]], axis=0)
        return CostDerivatives(lx=lx, lu=lu, lxx=lxx, luu=self.R.copy(), lux=self.P.copy())

    def riccati(self, x0):
        """Hand-written discrete Riccati recursion (affine LQ): u_k = Kr_k x_k + kr_k (absolute coordinates)."""
        N, nx, nu = self.N, self.nx, self.nu
        S, s = self.Qf.copy(), self.qf.copy()
        Kr, kr = np.zeros((N, nu, nx)), np.zeros((N, nu))
        for k in range(N - 1, -1, -1):
            A, B, c = self.A[k], self.B[k], self.c[k]
            sc = S @ c + s
            Qxx = self.Q[k] + A.T @ S @ A
            Quu = self.R[k] + B.T @ S @ B
            Qux = self.P[k] + B.T @ S @ A
            Qx = self.q[k] + A.T @ sc
            Qu = self.r[k] + B.T @ sc
            Kr[k] = -np.linalg.solve(Quu, Qux)
            kr[k] = -np.linalg.solve(Quu, Qu)
            S = Qxx + Qux.T @ Kr[k]
            S = 0.5 * (S + S.T)
            s = Qx + Qux.T @ kr[k]
        xs = np.empty((N + 1, nx))
        us = np.empty((N, nu))
        xs[0] = x0
        for k in range(N):
            us[k] = Kr[k] @ xs[k] + kr[k]
            xs[k + 1] = self.step(k, xs[k], us[k])
        return Kr, kr, xs, us

    def stacked_qp(self, x0):
        """The cost as an explicit QP in the stacked controls U (N*nu,): J(U) = 1/2 U^T H U + g^T U + c0."""
        N, nx, nu = self.N, self.nx, self.nu
        n = N * nu
        M = np.zeros((nx, n))  # d x_k / d U
        m = np.array(x0, dtype=float)  # x_k at U = 0
        H = np.zeros((n, n))
        g = np.zeros(n)
        c0 = 0.0
        for k in range(N):
            E = np.zeros((nu, n))
            E[:, k * nu:(k + 1) * nu] = np.eye(nu)
            Q, R, P = self.Q[k], self.R[k], self.P[k]
            H += M.T @ Q @ M + E.T @ R @ E + E.T @ P @ M + M.T @ P.T @ E
            g += M.T @ (Q @ m) + E.T @ (P @ m) + M.T @ self.q[k] + E.T @ self.r[k]
            c0 += 0.5 * m @ Q @ m + self.q[k] @ m
            M, m = self.A[k] @ M + self.B[k] @ E, self.A[k] @ m + self.c[k]
        H += M.T @ self.Qf @ M
        g += M.T @ (self.Qf @ m) + M.T @ self.qf
        c0 += 0.5 * m @ self.Qf @ m + self.qf @ m
        return 0.5 * (H + H.T), g, c0


class PendulumProblem:
    """Pendulum swing-up with explicit Euler steps (as in the paper's eq. 4), torque-limited.

    x = (theta, omega), theta = 0 hanging down; theta'' = (u - b omega - m g l sin theta) / (m l^2).
    Cost: dt w_u u_k^2 per step and w_T |x_N - x_goal|^2 at the end (x_goal = upright, at rest).
    """

    nx, nu = 2, 1

    def __init__(self, N: int = 150, dt: float = 0.02, u_lim: float = np.inf) -> None:
        self.N, self.dt = N, dt
        self.m, self.l, self.g, self.b = 1.0, 1.0, 9.81, 0.1
        self.u_min, self.u_max = np.array([-u_lim]), np.array([u_lim])
        self.goal = np.array([np.pi, 0.0])
        self.w_u, self.w_T = 0.01, 100.0

    def f(self, x, u):
        th, om = x
        acc = (u[0] - self.b * om - self.m * self.g * self.l * np.sin(th)) / (self.m * self.l**2)
        return np.array([om, acc])

    def step(self, k, x, u):
        return x + self.dt * self.f(x, u)

    def rollout(self, x0, us):
        xs = np.empty((self.N + 1, 2))
        xs[0] = x0
        for k in range(self.N):
            xs[k + 1] = self.step(k, xs[k], us[k])
        return xs

    def linearize(self, xs, us):
        N, dt = self.N, self.dt
        ml2 = self.m * self.l**2
        A = np.zeros((N, 2, 2))
        A[:, 0, 0] = 1.0
        A[:, 0, 1] = dt
        A[:, 1, 0] = -dt * self.m * self.g * self.l * np.cos(xs[:-1, 0]) / ml2
        A[:, 1, 1] = 1.0 - dt * self.b / ml2
        B = np.zeros((N, 2, 1))
        B[:, 1, 0] = dt / ml2
        return A, B

    def cost(self, xs, us):
        e = xs[-1] - self.goal
        return float(self.dt * self.w_u * np.sum(us**2) + self.w_T * e @ e)

    def quadratize(self, xs, us):
        N = self.N
        lx = np.zeros((N + 1, 2))
        lxx = np.zeros((N + 1, 2, 2))
        lx[N] = 2 * self.w_T * (xs[-1] - self.goal)
        lxx[N] = 2 * self.w_T * np.eye(2)
        lu = 2 * self.dt * self.w_u * us
        luu = np.full((N, 1, 1), 2 * self.dt * self.w_u)
        return CostDerivatives(lx=lx, lu=lu, lxx=lxx, luu=luu, lux=np.zeros((N, 1, 2)))


def _fd_jacobians(problem, x, u, k=0, eps=1e-6):
    nx, nu = len(x), len(u)
    A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = eps
        A[:, i] = (problem.step(k, x + e, u) - problem.step(k, x - e, u)) / (2 * eps)
    for i in range(nu):
        e = np.zeros(nu)
        e[i] = eps
        B[:, i] = (problem.step(k, x, u + e) - problem.step(k, x, u - e)) / (2 * eps)
    return A, B


# ---------------------------------------------------------------------------------------------------------
# 1. LQ: one iteration, Riccati gains
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("regularization", ["control", "state"])
def test_lq_converges_in_one_iteration_and_matches_riccati(regularization):
    rng = np.random.default_rng(0)
    prob = LQProblem(rng)
    assert isinstance(prob, Problem)
    x0 = rng.standard_normal(prob.nx)
    us0 = rng.standard_normal((prob.N, prob.nu))
    snapshots = []

    def cb(log: IterLog):
        assert isinstance(log, IterLog)
        snapshots.append(log)

    sol = solve(prob, x0, us0, ILQGConfig(mu_init=0.0, regularization=regularization), callback=cb)
    Kr, kr, xs_opt, us_opt = prob.riccati(x0)

    # Iteration 1 takes the full Newton step with exactly the predicted reduction; iteration 2 finds nothing.
    assert sol.log[0].accepted and sol.log[0].alpha == 1.0
    assert sol.log[0].reduction == pytest.approx(sol.log[0].expected, rel=1e-9)
    assert sol.status.converged, sol.status
    assert sol.iterations <= 2
    if sol.iterations == 2:
        assert not sol.log[1].accepted or abs(sol.log[1].reduction) <= 1e-12 * abs(sol.cost)
    assert len(snapshots) == sol.iterations
    assert sol.gains_current

    np.testing.assert_allclose(sol.K, Kr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.us, us_opt, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.xs, xs_opt, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.k, 0.0, atol=1e-9)
    assert sol.cost == pytest.approx(prob.cost(xs_opt, us_opt), rel=1e-12)
    # the optimum of the stacked QP agrees
    H, g, c0 = prob.stacked_qp(x0)
    U = np.linalg.solve(H, -g)
    np.testing.assert_allclose(sol.us.ravel(), U, atol=1e-8)
    assert not sol.clamped.any()


def test_lq_solution_feedback_sign_convention():
    """u = us + K (x - xs) reproduces the optimal (Riccati) law from a perturbed start."""
    rng = np.random.default_rng(0)
    prob = LQProblem(rng)
    x0 = rng.standard_normal(prob.nx)
    sol = solve(prob, x0, np.zeros((prob.N, prob.nu)), ILQGConfig(mu_init=0.0))
    x0p = x0 + 0.1 * rng.standard_normal(prob.nx)
    _, _, _, us_opt_p = prob.riccati(x0p)
    x = x0p.copy()
    for t in range(prob.N):
        u = sol.us[t] + sol.K[t] @ (x - sol.xs[t])
        np.testing.assert_allclose(u, us_opt_p[t], atol=1e-9)
        x = prob.step(t, x, u)


def test_default_config_lq_converges():
    rng = np.random.default_rng(0)
    prob = LQProblem(rng)
    x0 = rng.standard_normal(prob.nx)
    sol = solve(prob, x0, np.zeros((prob.N, prob.nu)))
    _, _, xs_opt, us_opt = prob.riccati(x0)
    assert sol.converged
    # the default stops once the full step's expected reduction is below tol |cost|
    c_opt = prob.cost(xs_opt, us_opt)
    assert c_opt <= sol.cost <= c_opt + ILQGConfig().tol * abs(sol.cost)
    np.testing.assert_allclose(sol.us, us_opt, atol=1e-4)
    tight = solve(prob, x0, np.zeros((prob.N, prob.nu)), ILQGConfig(tol=1e-12, grad_tol=1e-12))
    assert tight.converged
    np.testing.assert_allclose(tight.us, us_opt, atol=1e-8)


# ---------------------------------------------------------------------------------------------------------
# 2. Nonlinear: monotone cost
# ---------------------------------------------------------------------------------------------------------


def test_pendulum_linearize_matches_finite_differences():
    rng = np.random.default_rng(0)
    prob = PendulumProblem(N=5)
    xs = rng.standard_normal((6, 2))
    us = rng.standard_normal((5, 1))
    A, B = prob.linearize(xs, us)
    for k in range(5):
        Afd, Bfd = _fd_jacobians(prob, xs[k], us[k], k)
        np.testing.assert_allclose(A[k], Afd, atol=1e-7)
        np.testing.assert_allclose(B[k], Bfd, atol=1e-7)


@pytest.mark.parametrize("u_lim", [np.inf, 4.0])
def test_pendulum_cost_never_increases(u_lim):
    rng = np.random.default_rng(0)
    prob = PendulumProblem(u_lim=u_lim)
    x0 = np.array([0.0, 0.0])
    us0 = 0.1 * rng.standard_normal((prob.N, 1))
    costs = []
    sol = solve(prob, x0, us0, ILQGConfig(max_iter=300), callback=lambda log: costs.append(log.cost))
    c0 = prob.cost(prob.rollout(x0, np.clip(us0, prob.u_min, prob.u_max)), us0)
    accepted = [lg.cost for lg in sol.log if lg.accepted]
    assert len(accepted) >= 3
    assert all(b <= a for a, b in zip([c0] + accepted[:-1], accepted))
    assert all(b <= a for a, b in zip(costs[:-1], costs[1:]))  # rejected iterations keep the cost
    assert sol.converged, sol.status
    assert sol.cost < 0.05 * c0
    assert abs(sol.xs[-1, 0] - np.pi) < 0.1
    np.testing.assert_allclose(sol.xs, prob.rollout(x0, sol.us), atol=1e-12)
    assert np.all(sol.us >= prob.u_min) and np.all(sol.us <= prob.u_max)
    for lg in sol.log:
        assert lg.mu >= 0 and lg.t_backward >= 0 and np.isfinite(lg.cost)
    assert sol.gains_current
    if np.isfinite(u_lim):
        assert sol.clamped.any()
        assert np.all(sol.K[sol.clamped] == 0.0)


def test_state_regularization_matches_control_regularization():
    prob = PendulumProblem()
    us0 = np.zeros((prob.N, 1))
    a = solve(prob, np.zeros(2), us0, ILQGConfig(regularization="control", mu_init=1.0))
    b = solve(prob, np.zeros(2), us0, ILQGConfig(regularization="state", mu_init=1.0))
    assert a.converged and b.converged
    assert b.log[0].mu == 1.0
    assert b.cost == pytest.approx(a.cost, rel=1e-4)


def test_pendulum_feedback_rejects_perturbation():
    """The returned gains (eq. 8) make a perturbed start cheaper than open-loop replay of us."""
    prob = PendulumProblem()
    x0 = np.zeros(2)
    sol = solve(prob, x0, np.zeros((prob.N, 1)))
    assert sol.converged
    x0p = x0 + np.array([0.05, -0.1])
    open_loop = prob.cost(prob.rollout(x0p, sol.us), sol.us)
    x, xs, us = x0p.copy(), [x0p.copy()], []
    for t in range(prob.N):
        u = sol.us[t] + sol.K[t] @ (x - sol.xs[t])
        x = prob.step(t, x, u)
        xs.append(x)
        us.append(u)
    closed_loop = prob.cost(np.array(xs), np.array(us))
    assert closed_loop < open_loop


def test_closed_loop_hook_is_used_and_equivalent():
    class Hooked(PendulumProblem):
        calls = 0

        def rollout_closed_loop(self, x0, xs_ref, us_ref, K, k, alpha):
            type(self).calls += 1
            xs = np.empty_like(xs_ref)
            us = np.empty_like(us_ref)
            xs[0] = x0
            for t in range(self.N):
                us[t] = np.clip(us_ref[t] + alpha * k[t] + K[t] @ (xs[t] - xs_ref[t]), self.u_min, self.u_max)
                xs[t + 1] = self.step(t, xs[t], us[t])
            return xs, us

    x0 = np.zeros(2)
    us0 = np.zeros((150, 1))
    a = solve(PendulumProblem(u_lim=4.0), x0, us0)
    b = solve(Hooked(u_lim=4.0), x0, us0)
    assert Hooked.calls > 0
    assert a.iterations == b.iterations and a.status == b.status
    np.testing.assert_allclose(a.us, b.us, atol=1e-12)
    np.testing.assert_allclose(a.K, b.K, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------
# 3. Box bounds vs scipy
# ---------------------------------------------------------------------------------------------------------


def test_box_bounds_lq_matches_scipy():
    rng = np.random.default_rng(0)
    prob = LQProblem(rng, N=10, nx=4, nu=3)
    x0 = 2.0 * rng.standard_normal(prob.nx)
    # unconstrained optimum, then bounds that cut it
    _, _, _, us_unc = prob.riccati(x0)
    lim = 0.4 * np.max(np.abs(us_unc))
    prob.u_min, prob.u_max = np.full(3, -lim), np.full(3, 0.8 * lim)
    sol = solve(prob, x0, np.zeros((prob.N, prob.nu)), ILQGConfig(tol=1e-12, grad_tol=1e-10))
    assert sol.converged, sol.status

    assert np.all(sol.us >= prob.u_min) and np.all(sol.us <= prob.u_max)
    on_bound = (sol.us == prob.u_min) | (sol.us == prob.u_max)
    assert on_bound.sum() >= 3  # the bounds are tight
    assert np.array_equal(sol.clamped, on_bound)
    assert np.all(sol.K[sol.clamped] == 0.0)  # exactly zero gain rows (paper: L_k = 0 on the bound)
    assert np.any(sol.K[~sol.clamped] != 0.0)

    H, g, c0 = prob.stacked_qp(x0)
    lb = np.tile(prob.u_min, prob.N)
    ub = np.tile(prob.u_max, prob.N)
    res = minimize(lambda U: 0.5 * U @ H @ U + g @ U + c0, np.zeros(H.shape[0]), jac=lambda U: H @ U + g,
                   method="L-BFGS-B", bounds=list(zip(lb, ub)),
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
    assert res.fun == pytest.approx(prob.cost(prob.rollout(x0, res.x.reshape(prob.N, prob.nu)),
                                              res.x.reshape(prob.N, prob.nu)), rel=1e-10)
    assert abs(sol.cost - res.fun) <= 1e-5 * max(1.0, abs(res.fun))
    assert sol.cost <= res.fun + 1e-9 * max(1.0, abs(res.fun))
    np.testing.assert_allclose(sol.us.ravel(), res.x, atol=1e-4)
    # and against the exact stacked box-QP
    ref = box_qp(H, g, lb, ub)
    assert ref.status.success
    assert abs(sol.cost - (ref.value + c0)) <= 1e-8 * max(1.0, abs(ref.value + c0))
    np.testing.assert_allclose(sol.us.ravel(), ref.x, atol=1e-6)


def test_us_init_outside_bounds_is_clipped():
    rng = np.random.default_rng(0)
    prob = LQProblem(rng, N=10, u_min=-0.2, u_max=0.2)
    sol = solve(prob, np.ones(prob.nx), 5.0 * np.ones((prob.N, prob.nu)))
    assert np.all(np.abs(sol.us) <= 0.2)
    assert np.all(np.isfinite(sol.xs))


# ---------------------------------------------------------------------------------------------------------
# 4. Box-QP alone
# ---------------------------------------------------------------------------------------------------------


def _random_box_qp(rng, trial):
    n = int(rng.integers(1, 9))
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    g = 3.0 * rng.standard_normal(n)
    lower = -rng.uniform(0.0, 1.0, n)
    upper = rng.uniform(0.0, 1.0, n)
    lower[rng.random(n) < 0.2] = -np.inf
    upper[rng.random(n) < 0.2] = np.inf
    x0 = None if trial % 2 else rng.standard_normal(n)
    return H, g, lower, upper, x0


def test_box_qp_matches_lbfgsb():
    rng = np.random.default_rng(0)
    n_clamped = 0
    for trial in range(40):
        H, g, lower, upper, x0 = _random_box_qp(rng, trial)
        n = len(g)
        res = box_qp(H, g, lower, upper, x0)
        assert res.status.success, res.status

        f = lambda x: 0.5 * x @ H @ x + g @ x  # noqa: E731
        bounds = [(None if np.isinf(lo) else lo, None if np.isinf(hi) else hi) for lo, hi in zip(lower, upper)]
        ref = minimize(f, np.clip(np.zeros(n), lower, upper), jac=lambda x: H @ x + g, method="L-BFGS-B",
                       bounds=bounds, options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
        assert np.all(res.x >= lower) and np.all(res.x <= upper)
        assert res.value == pytest.approx(f(res.x), rel=1e-12, abs=1e-12)
        assert res.value <= ref.fun + 1e-9 * max(1.0, abs(ref.fun))
        np.testing.assert_allclose(res.x, ref.x, atol=1e-5)
        # KKT at the box-QP solution
        grad = H @ res.x + g
        free = ~res.clamped
        np.testing.assert_allclose(grad[free], 0.0, atol=1e-8)
        assert np.all(grad[res.clamped & (res.x == lower)] >= -1e-8)
        assert np.all(grad[res.clamped & (res.x == upper)] <= 1e-8)
        # the returned Cholesky factor is that of the free block
        if free.any():
            L = res.chol_free
            np.testing.assert_allclose(L @ L.T, H[np.ix_(free, free)], atol=1e-10)
        else:
            assert res.chol_free is None
        n_clamped += int(res.clamped.sum())
    assert n_clamped > 10  # the bounds were active in many problems


def test_box_qp_special_cases():
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = np.array([-1.0, 4.0])
    # no bounds: Newton step
    r = box_qp(H, g, [-np.inf, -np.inf], [np.inf, np.inf])
    assert r.status is BoxQPStatus.NO_BOUNDS
    np.testing.assert_allclose(r.x, np.linalg.solve(H, -g))
    # everything pushed onto a bound
    r = box_qp(np.eye(2), np.array([5.0, -5.0]), [-1.0, -1.0], [1.0, 1.0])
    np.testing.assert_array_equal(r.x, [-1.0, 1.0])
    assert r.clamped.all() and r.chol_free is None
    # non positive-definite free block
    r = box_qp(np.array([[-1.0, 0.0], [0.0, 1.0]]), np.array([0.1, 0.0]), [-1.0, -1.0], [1.0, 1.0])
    assert r.status is BoxQPStatus.NOT_POSITIVE_DEFINITE and not r.status.success
    with pytest.raises(ValueError, match="lower <= upper"):
        box_qp(H, g, [1.0, 0.0], [0.0, 1.0])


# ---------------------------------------------------------------------------------------------------------
# 5. Config validation and non-finite problems
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("max_iter", 0),
        ("max_iter", 2.5),
        ("tol", -1e-3),
        ("tol", float("nan")),
        ("grad_tol", -1.0),
        ("mu_init", -1.0),
        ("mu_min", 0.0),
        ("mu_max", 1e-9),
        ("mu_factor", 1.0),
        ("alpha_min", 0.0),
        ("alpha_min", 2.0),
        ("alpha_factor", 1.0),
        ("z_min", 1.0),
        ("z_min", -0.1),
        ("mu_inc_alpha", 1.0),
        ("mu_inc_alpha", -0.1),
        ("mu_dec_alpha", 1.0),
        ("mu_dec_alpha", 0.2),  # below mu_inc_alpha (0.3)
        ("regularization", "tikhonov"),
        ("boxqp_max_iter", 0),
        ("refresh_gains", "yes"),
        ("alpha_adaptive", 1),
    ],
)
def test_bad_config_raises_naming_field(field, value):
    with pytest.raises(ValueError, match=rf"ILQGConfig\.{field}\b"):
        ILQGConfig(**{field: value})


def test_config_is_frozen_and_alphas():
    cfg = ILQGConfig(alpha_min=0.125)
    assert cfg.alphas == (1.0, 0.5, 0.25, 0.125)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.tol = 1.0  # type: ignore[misc]


class NaNDerivativesPendulum(PendulumProblem):
    """Derivatives become NaN after a few linearisations."""

    def __init__(self, after: int = 3):
        super().__init__()
        self.count, self.after = 0, after

    def linearize(self, xs, us):
        self.count += 1
        A, B = super().linearize(xs, us)
        if self.count > self.after:
            A[3, 0, 0] = np.nan
        return A, B


def test_nan_derivatives_give_nonfinite_status():
    prob = NaNDerivativesPendulum(after=3)
    sol = solve(prob, np.zeros(2), np.zeros((prob.N, 1)))
    assert sol.status is Status.NONFINITE
    assert "non-finite" in sol.status.message
    assert sol.iterations == 4
    for arr in (sol.xs, sol.us, sol.K, sol.k):
        assert np.all(np.isfinite(arr))
    assert np.isfinite(sol.cost)
    assert not sol.gains_current


def test_nan_dynamics_step_rejected_and_initial_nan_raises():
    class Blowup(PendulumProblem):
        """Dynamics return NaN when |u| > 1: large steps are rejected by the line search."""

        def step(self, k, x, u):
            if abs(u[0]) > 1.0:
                return np.full(2, np.nan)
            return super().step(k, x, u)  # the inherited rollout calls this step

    prob = Blowup()
    sol = solve(prob, np.zeros(2), np.zeros((prob.N, 1)), ILQGConfig(max_iter=30))
    assert np.all(np.isfinite(sol.xs)) and np.isfinite(sol.cost)
    assert all(np.isfinite(lg.cost) for lg in sol.log)
    assert np.all(np.abs(sol.us) <= 1.0)
    with pytest.raises(NonFiniteError, match="initial rollout"):
        solve(prob, np.zeros(2), np.full((prob.N, 1), 2.0))


def test_not_positive_definite_problem_hits_regularization_or_converges_safely():
    """A concave control cost: Quu is never PD for any mu <= mu_max -> REGULARIZATION_FAILED."""

    class Concave(PendulumProblem):
        def quadratize(self, xs, us):
            d = super().quadratize(xs, us)
            return dataclasses.replace(d, luu=-1e3 * np.ones_like(d.luu))

    prob = Concave()
    sol = solve(prob, np.zeros(2), np.zeros((prob.N, 1)), ILQGConfig(mu_max=1e2))
    assert sol.status is Status.REGULARIZATION_FAILED
    assert np.all(np.isfinite(sol.xs)) and np.isfinite(sol.cost)


def test_bad_shapes_raise():
    prob = PendulumProblem(N=10)
    with pytest.raises(ValueError, match="us_init"):
        solve(prob, np.zeros(2), np.zeros((9, 1)))
    with pytest.raises(ValueError, match="x0"):
        solve(prob, np.zeros(3), np.zeros((10, 1)))


# ---------------------------------------------------------------------------------------------------------
# 6. Callback / max iterations / verbose
# ---------------------------------------------------------------------------------------------------------


def test_callback_returning_true_stops():
    prob = PendulumProblem()
    seen = []

    def cb(log):
        seen.append(log.iteration)
        return len(seen) >= 2

    sol = solve(prob, np.zeros(2), np.zeros((prob.N, 1)), callback=cb)
    assert sol.status is Status.USER_STOPPED
    assert sol.iterations == 2 and seen == [1, 2]
    assert len(sol.log) == 2
    assert sol.gains_current  # refreshed about the returned trajectory


def test_max_iterations_and_verbose(capsys):
    prob = PendulumProblem()
    sol = solve(prob, np.zeros(2), np.zeros((prob.N, 1)), ILQGConfig(max_iter=3, refresh_gains=False),
                verbose=True)
    assert sol.status is Status.MAX_ITERATIONS and sol.iterations == 3
    assert not sol.gains_current
    out = capsys.readouterr().out
    assert sum(line.startswith("iter ") for line in out.splitlines()) == 3


@pytest.mark.parametrize("u_lim", [np.inf, 4.0])
def test_adaptive_line_search_reaches_the_same_optimum(u_lim):
    """alpha_adaptive starts each line search one step above the last accepted one: same optimum."""
    rng = np.random.default_rng(0)
    prob = PendulumProblem(u_lim=u_lim)
    x0 = np.array([0.0, 0.0])
    us0 = 0.1 * rng.standard_normal((prob.N, 1))
    ref = solve(prob, x0, us0, ILQGConfig(max_iter=300, tol=1e-10))
    ada = solve(prob, x0, us0, ILQGConfig(max_iter=300, tol=1e-10, alpha_adaptive=True))
    assert ref.converged and ada.converged
    assert ada.cost == pytest.approx(ref.cost, rel=1e-4)
    accepted = [lg for lg in ada.log if lg.accepted]
    costs = [lg.cost for lg in accepted]
    assert all(b <= a for a, b in zip(costs[:-1], costs[1:]))
    # after an accepted step the next one is at most twice as long
    for a, b in zip(ada.log[:-1], ada.log[1:]):
        if a.accepted and b.accepted:
            assert b.alpha <= 2 * a.alpha + 1e-15
