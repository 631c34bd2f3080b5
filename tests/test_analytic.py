"""Analytic linearisation through Pinocchio (wam_ofc_gym.analytic) vs MuJoCo's finite differences.

Errors are measured per step relative to the matrix's scale, max |A_k - A_ref,k| / max |A_ref,k|.

Reference 1: :meth:`MujocoDynamics.linearize` (MuJoCo's ``mjd_transitionFD`` + the analytic friction terms),
with centred differences (required < 1e-6; measured <= 3e-7, the worst being the 7-DoF arm without friction
at 10 ms, where the FD's rounding error dominates: it shrinks as eps grows) and with the default
(forward differences below 5 ms; required < 5e-6, measured <= 1.4e-6: their O(eps) truncation error).
Reference 2: centred finite differences of :meth:`MujocoDynamics.step` (the planner step itself: friction
set-up, substeps, control clamping), eps = 1e-6 (required < 1e-6; measured <= 1.2e-7, mostly ~1e-9).
"""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("pinocchio")

import wam_ofc_gym  # noqa: E402,F401  (registers the envs)
from wam_ofc_gym.analytic import PinocchioLinearizer, available  # noqa: E402
from wam_ofc_gym.dynamics import MujocoDynamics  # noqa: E402
from wam_ofc_gym.problem import make_problem  # noqa: E402
from test_dynamics import numeric_jacobians  # noqa: E402  (tests/ is on sys.path under pytest)

TOL = 1e-6  # relative to the matrix scale, vs centred differences
TOL_FORWARD = 5e-6  # vs forward differences (MujocoDynamics' default below 5 ms)
TIMINGS = {"fine": (0.002, 1), "coarse": (0.01, 1), "substeps5": (0.002, 5)}


@pytest.fixture(scope="module")
def trajectories():
    """Per (dof, friction): (dynamics at 2 ms, xs (N+1, nx), us (N, nu)): the left reach's gravity guess
    plus small random torques, rolled out on the internal model (velocities from 0 to ~1 rad/s)."""
    cache = {}

    def get(dof, friction=True, **kwargs):
        key = (dof, friction, tuple(sorted(kwargs.items())))
        if key not in cache:
            env = gym.make(f"WamReach{dof}-v0")
            env.reset(seed=0, options={"target": "left"})
            p = make_problem(env, threads=1, friction=friction, derivatives="fd", **kwargs)
            x0 = env.unwrapped.state()
            rng = np.random.default_rng(dof)
            us = p.gravity_guess(x0) + 0.05 * p.u_max * rng.normal(size=(p.N, p.dynamics.nu))
            us = np.clip(us, 0.9 * p.u_min, 0.9 * p.u_max)
            xs = p.rollout(x0, us)
            env.close()
            assert np.all(np.isfinite(xs))
            cache[key] = (p.dynamics, xs, us)
        return cache[key]

    return get


def dynamics_at(dyn, timing, fd_centered=None):
    """The same internal model at one of TIMINGS (threads=1; FD centred, forward or per dt when None)."""
    dt, substeps = TIMINGS[timing]
    return MujocoDynamics(dyn.source_model, dt=dt, substeps=substeps, coulomb_steepness=dyn.steepness,
                          mass_scale=dyn.mass_scale, friction=dyn.friction, implicit_friction=dyn.implicit_friction,
                          threads=1, fd_centered=fd_centered, derivatives="fd")


def fd_tol(dyn):
    return TOL if dyn.fd_centered else TOL_FORWARD


def rel_err(X, ref):
    """max over steps of max |X_k - ref_k| / max |ref_k|."""
    scale = np.abs(ref).reshape(len(ref), -1).max(axis=1)
    return float((np.abs(X - ref).reshape(len(ref), -1).max(axis=1) / scale).max())


def test_available():
    assert available()


@pytest.mark.parametrize("timing", list(TIMINGS))
@pytest.mark.parametrize("friction", [True, False], ids=["friction", "nofriction"])
@pytest.mark.parametrize("dof", [4, 7])
def test_matches_mujoco_fd_linearize(trajectories, dof, friction, timing):
    dyn0, xs, us = trajectories(dof, friction)
    if timing != "fine":  # every 4th state of the fine trajectory (200 steps)
        xs, us = xs[::4], us[::4]
    A, B = PinocchioLinearizer(dynamics_at(dyn0, timing)).linearize(xs, us)
    for fd_centered in (True, None):
        dyn = dynamics_at(dyn0, timing, fd_centered)
        A0, B0 = dyn.linearize(xs, us)
        assert A.shape == A0.shape == (len(us), dyn.nx, dyn.nx)
        assert B.shape == B0.shape == (len(us), dyn.nx, dyn.nu)
        assert rel_err(A, A0) < fd_tol(dyn)
        assert rel_err(B, B0) < fd_tol(dyn)


@pytest.mark.parametrize("timing", list(TIMINGS))
@pytest.mark.parametrize("friction", [True, False], ids=["friction", "nofriction"])
@pytest.mark.parametrize("dof", [4, 7])
def test_matches_centred_fd_of_step(trajectories, dof, friction, timing):
    dyn0, xs, us = trajectories(dof, friction)
    dyn = dynamics_at(dyn0, timing)
    ks = np.linspace(0, len(us) - 1, 12).round().astype(int)  # incl. the start (q_dot = 0)
    A, B = PinocchioLinearizer(dyn).linearize(xs[ks], us[ks])
    ref = [numeric_jacobians(dyn, xs[k], us[k]) for k in ks]
    An = np.stack([r[0] for r in ref])
    Bn = np.stack([r[1] for r in ref])
    assert rel_err(A, An) < TOL
    assert rel_err(B, Bn) < TOL


@pytest.mark.parametrize("dof", [4, 7])
def test_controls_at_and_beyond_the_bounds(trajectories, dof):
    dyn, xs, us = trajectories(dof)
    ks = np.arange(0, len(us), 80)
    xs, us = xs[ks].copy(), us[ks].copy()
    lo, hi = dyn.u_min, dyn.u_max
    us[:, 0] = hi[0]  # at the bound
    us[:, 1] = lo[1] - 3.0  # beyond
    us[::2, 2] = hi[2] + 1e-3  # beyond, just
    us[1::2, 2] = lo[2]  # at
    lin = PinocchioLinearizer(dyn)
    A, B = lin.linearize(xs, us)
    A0, B0 = dyn.linearize(xs, us)
    assert rel_err(A, A0) < fd_tol(dyn)
    assert rel_err(B, B0) < fd_tol(dyn)
    np.testing.assert_array_equal(B[:, :, 1], 0.0)
    np.testing.assert_array_equal(B[::2, :, 2], 0.0)
    assert np.all(np.abs(B[:, :, 0]).max(axis=1) > 0)
    assert np.all(np.abs(B[1::2, :, 2]).max(axis=1) > 0)
    # A is the one at the clamped control
    Ac, _ = lin.linearize(xs, np.clip(us, lo, hi))
    np.testing.assert_array_equal(A, Ac)
    # against FD of the step: one-sided inwards at a bound, centred inside (outside: zero column, above)
    for k in range(0, len(ks), 3):
        side = np.zeros(dyn.nu, dtype=int)
        side[0] = -1
        side[2] = 0 if k % 2 == 0 else 1
        An, Bn = numeric_jacobians(dyn, xs[k], us[k], one_sided_u=side)
        Bn[:, 1] = 0.0
        if k % 2 == 0:
            Bn[:, 2] = 0.0
        assert rel_err(A[k:k + 1], An[None]) < TOL
        assert rel_err(B[k:k + 1], Bn[None]) < 1e-5  # one-sided FD: O(eps) truncation error


@pytest.mark.parametrize("options", [{"implicit_friction": False}, {"mass_scale": 1.3}],
                         ids=["explicit_friction", "mass_scale"])
def test_other_model_options(trajectories, options):
    dyn, xs, us = trajectories(7, True, **options)
    for key, value in options.items():
        assert getattr(dyn, key) == value
    A, B = PinocchioLinearizer(dyn).linearize(xs, us)
    A0, B0 = dyn.linearize(xs, us)
    assert rel_err(A, A0) < fd_tol(dyn)
    assert rel_err(B, B0) < fd_tol(dyn)
    # the option matters: the default model's linearisation is far off
    plain = MujocoDynamics(dyn.source_model, threads=1, derivatives="fd")
    A2, B2 = PinocchioLinearizer(plain).linearize(xs, us)
    assert max(rel_err(A2, A0), rel_err(B2, B0)) > 1e3 * TOL


def test_contract_and_errors(trajectories):
    dyn, xs, us = trajectories(4)
    lin = PinocchioLinearizer(dyn)
    A1, B1 = lin.linearize(xs, us)
    A2, B2 = lin.linearize(xs[:-1], us)  # (N, nx) states: the same
    np.testing.assert_array_equal(A1, A2)
    np.testing.assert_array_equal(B1, B2)
    with pytest.raises(ValueError):
        lin.linearize(xs[:-2], us)
    with pytest.raises(ValueError):
        lin.linearize(xs, us[:, :2])
    with pytest.raises(ValueError, match="joint limits"):
        PinocchioLinearizer(MujocoDynamics(dyn.source_model, joint_limits=True, derivatives="fd"))
