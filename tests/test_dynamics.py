"""The planner's internal model (wam_ofc_gym.dynamics): eqs. 4, 10, 11."""

import mujoco
import numpy as np
import pytest

from wam_ofc_gym.dynamics import MujocoDynamics
from wam_ofc_gym.model import FRICTION_COULOMB, FRICTION_VISCOUS, gravity_compensation, load_model


def numeric_jacobians(dyn, x, u, eps=1e-6, one_sided_u=None):
    """Centred finite differences of the model's own step (not MuJoCo's FD): x (nx,), u (nu,) ->
    A (nx, nx), B (nx, nu); forward/backward in u_i where ``one_sided_u[i]`` is +1/-1 (at a torque bound)."""
    nx, nu = dyn.nx, dyn.nu
    A = np.empty((nx, nx))
    B = np.empty((nx, nu))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = eps
        A[:, i] = (dyn.step(x + e, u) - dyn.step(x - e, u)) / (2 * eps)
    f0 = dyn.step(x, u)
    for i in range(nu):
        e = np.zeros(nu)
        e[i] = eps
        side = 0 if one_sided_u is None else one_sided_u[i]
        if side == 0:
            B[:, i] = (dyn.step(x, u + e) - dyn.step(x, u - e)) / (2 * eps)
        else:
            B[:, i] = side * (dyn.step(x, u + side * e) - f0) / eps
    return A, B


def random_state(rng, dyn, plant, speed):
    q = rng.uniform(-1.0, 1.0, dyn.nq)
    qd = rng.normal(size=dyn.nv) * speed
    # torques inside the bounds: gravity compensation plus a little, clipped with a margin
    u = np.clip(gravity_compensation(plant, q) + rng.normal(size=dyn.nu), 0.95 * dyn.u_min, 0.95 * dyn.u_max)
    return np.concatenate([q, qd]), u


@pytest.mark.parametrize("dof", [4, 7])
@pytest.mark.parametrize("substeps", [1, 3])
def test_linearize_matches_finite_differences_of_step(dof, substeps):
    plant = load_model(dof)
    dyn = MujocoDynamics(plant, substeps=substeps, derivatives="fd")
    rng = np.random.default_rng(10 * dof + substeps)
    # speeds 0 (exactly where arctan is steepest), 0.01 rad/s (~ 1/s: the curved part), 1 rad/s
    for speed in (0.0, 0.01, 0.03, 1.0):
        x, u = random_state(rng, dyn, plant, speed)
        A, B = dyn.linearize(x[None], u[None])
        An, Bn = numeric_jacobians(dyn, x, u)
        # A is O(1) (identity + dt terms); the arctan term alone changes A by up to dt b_c 2 s / pi / I,
        # so an error in it would show far above these tolerances
        np.testing.assert_allclose(A[0], An, atol=2e-6 * max(1.0, np.abs(An).max()), rtol=0)
        np.testing.assert_allclose(B[0], Bn, atol=1e-6 * np.abs(Bn).max(), rtol=0)


def test_friction_correction_is_what_makes_A_right():
    """Dropping the analytic arctan term (MuJoCo's FD alone) would be visibly wrong near q_dot = 0."""
    plant = load_model(4)
    dyn = MujocoDynamics(plant, derivatives="fd")
    x = np.concatenate([plant.key_qpos[0] if plant.nkey else np.zeros(4), np.zeros(4)])
    u = gravity_compensation(plant, x[:4])
    A, B = dyn.linearize(x[None], u[None])
    An, _ = numeric_jacobians(dyn, x, u)
    correction = B[0] * dyn.coulomb_derivative(x[4:])
    assert np.abs(correction).max() > 100 * np.abs(A[0] - An).max()
    np.testing.assert_allclose(A[0], An, atol=1e-6)


@pytest.mark.parametrize("implicit", [False, True])
def test_step_is_eq_10_friction_on_the_plant_rigid_body(implicit):
    """One step of the internal model = plant without frictionloss + the arctan Coulomb torque of eq. 10,
    explicit, or linearly implicit (damping B + c_s, applied f + c_s q_dot, c_s = -f'(q_dot))."""
    plant = load_model(4)
    dyn = MujocoDynamics(plant, implicit_friction=implicit, derivatives="fd")
    np.testing.assert_array_equal(dyn.viscous, FRICTION_VISCOUS[:4])
    np.testing.assert_array_equal(dyn.coulomb, FRICTION_COULOMB[:4])
    np.testing.assert_array_equal(dyn.model.body_mass[1:], plant.body_mass[1:6])
    np.testing.assert_array_equal(dyn.model.dof_armature, plant.dof_armature)
    ref = load_model(4, scene=False, friction=False)
    ref.dof_damping[:] = FRICTION_VISCOUS[:4]
    ref.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(ref)
    x = np.array([0.1, -0.5, 0.2, 1.5, 0.3, -0.2, 0.05, 0.0])
    u = np.array([1.0, -20.0, 0.5, 3.0])
    d.qpos[:], d.qvel[:], d.ctrl[:] = x[:4], x[4:], u
    d.qfrc_applied[:] = -FRICTION_COULOMB[:4] * (2 / np.pi) * np.arctan(20.0 * x[4:])
    if implicit:
        cs = FRICTION_COULOMB[:4] * (2 / np.pi) * 20.0 / (1.0 + (20.0 * x[4:]) ** 2)
        ref.dof_damping[:] += cs
        d.qfrc_applied[:] += cs * x[4:]
    mujoco.mj_step(ref, d)
    np.testing.assert_allclose(dyn.step(x, u), np.concatenate([d.qpos, d.qvel]), rtol=0, atol=1e-15)
    # the smooth Coulomb torque opposes motion and saturates at b_c
    f = dyn.coulomb_force(np.array([10.0, -10.0, 0.0, 1e-3]))
    assert f[0] < 0 < f[1] and f[2] == 0
    np.testing.assert_allclose(np.abs(f[:2]), FRICTION_COULOMB[:2] * (2 / np.pi) * np.arctan(200.0))


def test_rollout_and_closed_loop_agree_with_step():
    plant = load_model(7)
    dyn = MujocoDynamics(plant, substeps=2, derivatives="fd")
    rng = np.random.default_rng(3)
    x0 = np.concatenate([rng.uniform(-0.5, 0.5, 7), np.zeros(7)])
    us = gravity_compensation(plant, x0[:7]) + rng.normal(size=(20, 7)) * 0.3
    xs = dyn.rollout(x0, us)
    assert xs.shape == (21, 14)
    x = x0
    for t in range(20):
        x = dyn.step(x, us[t])
        np.testing.assert_array_equal(xs[t + 1], x)
    # with zero gains and alpha = 0 the closed loop replays us (inside the bounds)
    K = rng.normal(size=(20, 7, 14))
    xs2, us2 = dyn.rollout_closed_loop(x0, xs, us, K, np.ones((20, 7)), alpha=0.0)
    np.testing.assert_array_equal(xs2, xs)
    np.testing.assert_array_equal(us2, np.clip(us, dyn.u_min, dyn.u_max))


def test_mismatched_models_and_bad_arguments():
    plant = load_model(4)
    heavy = MujocoDynamics(plant, mass_scale=1.2, derivatives="fd")
    np.testing.assert_allclose(heavy.model.body_mass[1:], 1.2 * plant.body_mass[1:6])
    np.testing.assert_allclose(heavy.model.body_inertia[1:], 1.2 * plant.body_inertia[1:6])
    frictionless = MujocoDynamics(plant, friction=False, derivatives="fd")
    assert not frictionless.viscous.any() and not frictionless.coulomb.any()
    assert not frictionless.model.dof_damping.any()
    x = np.concatenate([np.zeros(4), 0.5 * np.ones(4)])
    u = np.zeros(4)
    # friction decelerates the arm
    assert np.all(MujocoDynamics(plant, derivatives="fd").step(x, u)[4:] < frictionless.step(x, u)[4:])
    # env without plant friction -> internal model without friction
    assert not MujocoDynamics(load_model(4, friction=False), derivatives="fd").coulomb.any()
    coarse = MujocoDynamics(plant, dt=0.01, derivatives="fd")
    assert coarse.model.opt.timestep == 0.01 and coarse.step_dt == 0.01
    for kwargs in ({"dt": 0.0}, {"substeps": 0}, {"substeps": 1.5}, {"mass_scale": -1.0}, {"coulomb_steepness": 0.0}):
        with pytest.raises(ValueError):
            MujocoDynamics(plant, **kwargs, derivatives="fd")
    with pytest.raises(ValueError, match="x0"):
        heavy.rollout(np.zeros(3), np.zeros((5, 4)))
    with pytest.raises(ValueError, match="us"):
        heavy.rollout(np.zeros(8), np.zeros((5, 3)))


def test_control_outside_bounds_has_zero_B_column():
    plant = load_model(4)
    dyn = MujocoDynamics(plant, derivatives="fd")
    x = np.zeros(8)
    u = np.array([0.0, 2 * dyn.u_max[1], 0.0, 0.0])
    _, B = dyn.linearize(x[None], u[None])
    assert not B[0][:, 1].any() and np.abs(B[0][:, 0]).max() > 0
    # at the bound the derivative is the one-sided (inward) one, = the torque derivative
    u[1] = dyn.u_max[1]
    _, Bb = dyn.linearize(x[None], u[None])
    _, Bi = dyn.linearize(x[None], (u - [0, 1, 0, 0])[None])
    np.testing.assert_allclose(Bb[0][:, 1], Bi[0][:, 1], rtol=1e-4)


def _trajectory(dof, N, seed=0, **kwargs):
    plant = load_model(dof)
    dyn = MujocoDynamics(plant, **kwargs, derivatives="fd")
    rng = np.random.default_rng(seed)
    x0 = np.concatenate([rng.uniform(-0.5, 0.5, dof), 0.1 * rng.normal(size=dof)])
    us = gravity_compensation(plant, x0[:dof]) + rng.normal(size=(N, dof))
    return plant, dyn, dyn.rollout(x0, us), us


@pytest.mark.parametrize("dof", [4, 7])
def test_forward_differences_close_to_centred(dof):
    plant, fwd, xs, us = _trajectory(dof, 40, threads=1)
    assert not fwd.fd_centered  # the default at dt = 2 ms
    assert fwd.with_timestep(0.01).fd_centered and not fwd.with_timestep(0.002, 5).fd_centered
    cen = MujocoDynamics(plant, fd_centered=True, threads=1, derivatives="fd")
    A, B = fwd.linearize(xs, us)
    Ac, Bc = cen.linearize(xs, us)
    # forward FD error ~ eps |f''|: far below what matters to the solver (A ~ I, B ~ dt / inertia)
    np.testing.assert_allclose(A, Ac, atol=1e-5 * np.abs(Ac).max(), rtol=0)
    np.testing.assert_allclose(B, Bc, atol=1e-6 * np.abs(Bc).max(), rtol=0)


@pytest.mark.parametrize("substeps", [1, 2])
def test_threaded_linearize_identical_to_serial(substeps):
    plant, serial, xs, us = _trajectory(7, 150, seed=1, substeps=substeps, threads=1)
    threaded = MujocoDynamics(plant, substeps=substeps, threads=2, derivatives="fd")
    A1, B1 = serial.linearize(xs, us)
    A2, B2 = threaded.linearize(xs, us)
    np.testing.assert_array_equal(A1, A2)
    np.testing.assert_array_equal(B1, B2)
    A3, B3 = threaded.linearize(xs[:-1], us)  # repeated calls reuse the per-thread data
    np.testing.assert_array_equal(A1, A3)
    np.testing.assert_array_equal(B1, B3)


def test_new_option_validation():
    plant = load_model(4)
    for kwargs in ({"threads": 0}, {"threads": 1.5}, {"fd_centered": "yes"}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            MujocoDynamics(plant, **kwargs, derivatives="fd")
    with pytest.raises(ValueError, match="derivatives"):
        MujocoDynamics(plant, derivatives="symbolic")
    with pytest.raises(ValueError, match="joint limits"):
        MujocoDynamics(plant, joint_limits=True, derivatives="pinocchio")
    # the default picks Pinocchio where it reproduces the model, FD where it cannot (joint limits)
    assert MujocoDynamics(plant).derivatives == "pinocchio"
    assert MujocoDynamics(plant, joint_limits=True).derivatives == "fd"


@pytest.mark.parametrize("native", [True, False])
def test_stiction_twin_steps_depend_on_their_inputs_alone(monkeypatch, native):
    """The plant-like twin (MuJoCo's constraint solver for stiction and the stops) starts every rollout and
    every linearization point without a warm start: the same (x0, us) gives the same states and Jacobians
    bit for bit whatever the same MjData solved before, so a plan does not depend on the plans solved before
    it in a process (serial vs Dask). Measured before the fix: a 4-DoF rollout off by 6e-17 and A by 2e-11."""
    from wam_ofc_gym import dynamics
    from wam_ofc_gym.problem import stiction_twin

    if native and dynamics._KERNELS is None:
        pytest.skip("native kernels not available")
    monkeypatch.setattr(dynamics, "NATIVE", native)
    model = load_model(4)
    twin = stiction_twin(MujocoDynamics(model, dt=0.002, substeps=5))
    fresh = stiction_twin(MujocoDynamics(model, dt=0.002, substeps=5))
    rng = np.random.default_rng(0)
    x0 = np.zeros(twin.nx)
    us = rng.normal(0.0, 3.0, (40, twin.nu))
    xs = twin.rollout(x0, us)
    A, B = twin.linearize(xs, us)
    for _ in range(3):  # unrelated work on the same MjData: other states, torques at the bounds
        other = twin.rollout(x0 + rng.normal(0.0, 0.3, twin.nx), rng.normal(0.0, 8.0, (40, twin.nu)))
        twin.linearize(other, rng.normal(0.0, 8.0, (40, twin.nu)))
    assert np.array_equal(twin.rollout(x0, us), xs)
    assert np.array_equal(fresh.rollout(x0, us), xs)
    A2, B2 = twin.linearize(xs, us)
    assert np.array_equal(A2, A) and np.array_equal(B2, B)
    K = rng.normal(0.0, 1.0, (40, twin.nu, twin.nx))
    k = np.zeros((40, twin.nu))
    cl = twin.rollout_closed_loop(x0, xs, us, K, k)
    twin.rollout(x0 + 0.2, rng.normal(0.0, 8.0, (40, twin.nu)))
    cl2 = twin.rollout_closed_loop(x0, xs, us, K, k)
    assert np.array_equal(cl[0], cl2[0]) and np.array_equal(cl[1], cl2[1])
