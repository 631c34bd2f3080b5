"""C kernels of the internal model (wam_ofc_gym/csrc/sim.c) against the pure-Python reference path.

The two paths of :class:`~wam_ofc_gym.dynamics.MujocoDynamics` are toggled with the module switch
``wam_ofc_gym.dynamics.NATIVE`` (monkeypatched). They repeat the same operations on the same ``MjData`` with
the same ``atan`` (libm's; ``dynamics._atan`` on the Python side) but are not bitwise equal: ``K @ dx`` and
the substep chaining sum in another order than numpy's BLAS. The trajectories here are therefore well
conditioned (the arm held near a posture by PD-like gains, smooth torques), where those last-bit differences
stay last-bit; on a chaotic motion (a flailing arm at saturated torques) any two implementations drift apart
exponentially, whatever their quality.

Tolerances (the brief's): states and controls to 1e-12 relative to the largest magnitude of the array
(normwise; entries cross zero); A and B to 1e-9 absolute, for identical inputs (xs, us).
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np
import pytest

from wam_ofc_gym import dynamics, native
from wam_ofc_gym.dynamics import MujocoDynamics
from wam_ofc_gym.model import gravity_compensation, load_model

FRICTION = {
    "implicit": {},  # the default with Coulomb friction: linearly implicit arctan term
    "explicit": {"implicit_friction": False},
    "off": {"friction": False},
}
REL = 1e-12  # states, controls: normwise relative
ABS_AB = 1e-9  # A, B: absolute


def need_native():
    """Skip the comparison part of a test when the C kernels are not loaded."""
    if dynamics._KERNELS is None:
        pytest.skip("native kernels not available (wam_ofc_gym._native not built, or WAM_OFC_NATIVE=0)")


def run_both(monkeypatch, fn):
    """``(fn() on the C path, fn() on the Python path)``."""
    monkeypatch.setattr(dynamics, "NATIVE", True)
    a = fn()
    monkeypatch.setattr(dynamics, "NATIVE", False)
    b = fn()
    return a, b


def assert_rel(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    scale = max(1.0, float(np.abs(b).max()))
    err = float(np.abs(a - b).max()) / scale
    assert err <= REL, f"{what}: normwise relative difference {err:.2e} > {REL:.0e}"


def data_state(dyn: MujocoDynamics) -> dict:
    """What other code may read from the model's ``MjData`` / ``MjModel`` after a call."""
    d, m = dyn.data, dyn.model
    return {
        "qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "ctrl": d.ctrl.copy(), "qacc": d.qacc.copy(),
        "qfrc_applied": d.qfrc_applied.copy(), "time": np.array(d.time), "dof_damping": m.dof_damping.copy(),
        "badqacc": np.array(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number),
    }


def case(dof: int, friction: str, substeps: int, N: int = 120, seed: int = 0):
    """(dyn, x0 (nx,), us (N, nu) N m, K (N, nu, nx), k (N, nu) N m): a posture held against gravity by
    PD-like gains, smooth torque wiggles on top, a small initial velocity."""
    plant = load_model(dof)
    dyn = MujocoDynamics(plant, substeps=substeps, threads=1, **FRICTION[friction], derivatives="fd")
    rng = np.random.default_rng(seed + 10 * dof + substeps)
    q0 = rng.uniform(-0.4, 0.4, dof)
    x0 = np.concatenate([q0, 0.05 * rng.normal(size=dof)])
    g = gravity_compensation(plant, q0)
    t = np.arange(N)[:, None] * dyn.step_dt
    amp = 0.05 * dyn.u_max  # small against the torque range of each joint
    us = g + amp * np.sin(2 * np.pi * (1.0 + np.arange(dof)) * t)
    # K = -(Kp, Kd) scaled with each joint's armature (the wrist is ~700x lighter than the shoulder)
    arm = plant.dof_armature / plant.dof_armature.max()
    Kpd = np.hstack([-np.diag(40.0 * arm), -np.diag(4.0 * arm)])
    K = np.tile(Kpd, (N, 1, 1)) * (1.0 + 0.1 * rng.normal(size=(N, dof, 2 * dof)))
    k = amp * rng.normal(size=(N, dof))
    return dyn, x0, us, K, k


# ---------------------------------------------------------------------------------------------- aliasing
def test_numpy_views_alias_mujoco_memory():
    """The kernels write d.qpos, d.qvel, d.ctrl, d.qfrc_applied and m.dof_damping through the addresses of
    the bindings' numpy views: MuJoCo must see those writes (and the addresses must be stable)."""
    dyn = MujocoDynamics(load_model(7), threads=1, derivatives="fd")
    m, d = dyn.model, dyn.data
    for name, arr in (("qpos", lambda: d.qpos), ("qvel", lambda: d.qvel), ("ctrl", lambda: d.ctrl),
                      ("qfrc_applied", lambda: d.qfrc_applied), ("dof_damping", lambda: m.dof_damping)):
        assert native.ptr(arr()).value == native.ptr(arr()).value, name
        assert arr().flags["C_CONTIGUOUS"] and arr().dtype == np.float64, name

    def poke(view, values):  # raw write, bypassing numpy
        buf = np.ascontiguousarray(values, dtype=np.float64)
        ctypes.memmove(native.ptr(view).value, buf.ctypes.data, buf.nbytes)

    x = np.linspace(-0.3, 0.4, 7)
    poke(d.qpos, x)
    poke(d.qvel, 0.5 * np.ones(7))
    poke(d.ctrl, 0.1 * np.arange(7.0))
    poke(d.qfrc_applied, -np.arange(7.0))
    poke(m.dof_damping, 2.0 * np.ones(7))
    mujoco.mj_forward(m, d)
    ref = mujoco.MjData(m)
    ref.qpos[:], ref.qvel[:], ref.ctrl[:], ref.qfrc_applied[:] = x, 0.5, 0.1 * np.arange(7.0), -np.arange(7.0)
    mujoco.mj_forward(m, ref)
    np.testing.assert_array_equal(d.xpos, ref.xpos)  # qpos seen by the kinematics
    np.testing.assert_array_equal(d.qfrc_passive, -2.0 * 0.5 * np.ones(7))  # dof_damping and qvel
    np.testing.assert_array_equal(d.actuator_force, 0.1 * np.arange(7.0))  # ctrl (inside ctrlrange)
    np.testing.assert_array_equal(d.qacc, ref.qacc)  # qfrc_applied


def test_switch_selects_the_python_path(monkeypatch):
    """``NATIVE = False`` runs the reference path even with the library loaded (it is read per call)."""
    monkeypatch.setattr(dynamics, "NATIVE", False)
    assert not dynamics._use_native()
    monkeypatch.setattr(dynamics, "NATIVE", True)
    assert dynamics._use_native() == (dynamics._KERNELS is not None)
    assert (dynamics._KERNELS is not None) <= native.available()


# ---------------------------------------------------------------------------------------------- rollouts
@pytest.mark.parametrize("dof", [4, 7])
@pytest.mark.parametrize("friction", list(FRICTION))
@pytest.mark.parametrize("substeps", [1, 5])
def test_open_loop_rollout_and_step_agree(monkeypatch, dof, friction, substeps):
    need_native()
    dyn, x0, us, _, _ = case(dof, friction, substeps)

    def run():
        xs = dyn.rollout(x0, us)
        return xs, data_state(dyn), dyn.step(xs[7], us[7]), data_state(dyn)

    (xs_c, st_c, x1_c, st1_c), (xs_p, st_p, x1_p, st1_p) = run_both(monkeypatch, run)
    assert np.isfinite(xs_p).all()
    assert_rel(xs_c, xs_p, "rollout xs")
    assert_rel(x1_c, x1_p, "step")
    for state_c, state_p in ((st_c, st_p), (st1_c, st1_p)):
        for key in state_p:
            assert_rel(state_c[key], state_p[key], f"MjData {key} after the call")


@pytest.mark.parametrize("dof", [4, 7])
@pytest.mark.parametrize("friction", list(FRICTION))
@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize("bounds", ["actuator", "box", "wide"])
def test_closed_loop_rollout_agrees(monkeypatch, dof, friction, substeps, bounds):
    """bounds: "actuator" = default (MuJoCo's clamp, clipped once after the loop; k drives joint 1 into its
    torque limit for a few steps), "box" = active clip bounds around gravity compensation (clipped every
    step), "wide" = inactive bounds (clipped every step, never binding)."""
    need_native()
    dyn, x0, us, K, k = case(dof, friction, substeps)
    lo = hi = None
    if bounds == "actuator":
        k = k.copy()
        k[20:24, 1] = 4.0 * dyn.u_max[1]  # alpha = 0.5: ff beyond u_max
    elif bounds == "box":
        g = gravity_compensation(dyn.model, x0[:dof])
        lo, hi = g - 0.03 * dyn.u_max, g + 0.03 * dyn.u_max
    else:
        lo, hi = -1e3 * np.ones(dof), 1e3 * np.ones(dof)
    xs_ref = dyn.rollout(x0, us)

    def run():
        xs, u = dyn.rollout_closed_loop(x0, xs_ref, us, K, k, 0.5, lo, hi)
        return xs, u, data_state(dyn)

    (xs_c, us_c, st_c), (xs_p, us_p, st_p) = run_both(monkeypatch, run)
    assert np.isfinite(xs_p).all()
    assert_rel(xs_c, xs_p, "closed-loop xs")
    assert_rel(us_c, us_p, "closed-loop us")
    for key in st_p:
        assert_rel(st_c[key], st_p[key], f"MjData {key} after the call")
    lo_ = dyn.u_min if lo is None else lo
    hi_ = dyn.u_max if hi is None else hi
    clipped = np.mean((us_p == lo_) | (us_p == hi_))
    if bounds == "wide":
        assert clipped == 0
    else:  # the bounds really bind somewhere
        assert clipped > 0
    # the reference rows beyond N are not read: an (N, nx) reference gives the same
    xs2, us2 = dyn.rollout_closed_loop(x0, xs_ref[:-1], us, K, k, 0.5, lo, hi)
    np.testing.assert_array_equal(xs2, xs_p)
    np.testing.assert_array_equal(us2, us_p)


def test_closed_loop_odd_arguments_take_the_python_path(monkeypatch):
    """Scalar bounds broadcast like np.clip; non-contiguous inputs are copied; a wrong K shape still raises."""
    need_native()
    dyn, x0, us, K, k = case(4, "implicit", 1, N=40)
    xs_ref = dyn.rollout(x0, us)
    Kf = np.asfortranarray(K)

    def run():
        return dyn.rollout_closed_loop(x0, xs_ref, us, Kf, np.asfortranarray(k), 1.0, -5.0, 5.0)

    (xs_c, us_c), (xs_p, us_p) = run_both(monkeypatch, run)
    assert_rel(xs_c, xs_p, "xs")
    assert_rel(us_c, us_p, "us")
    assert us_p.max() <= 5.0 and us_p.min() >= -5.0
    for flag in (True, False):
        monkeypatch.setattr(dynamics, "NATIVE", flag)
        with pytest.raises(ValueError):
            dyn.rollout_closed_loop(x0, xs_ref, us, K[:, :, :3], k)
        with pytest.raises(ValueError, match="x0"):
            dyn.rollout_closed_loop(x0[:3], xs_ref, us, K, k)


# ---------------------------------------------------------------------------------------------- divergence
@pytest.mark.parametrize("dof", [4, 7])
def test_diverging_rollouts_are_nan_in_both(monkeypatch, dof):
    """A state MuJoCo rejects (huge acceleration: it warns and resets silently) comes back as NaN states
    from rollout, rollout_closed_loop and step on both paths, and the warning counter is left the same."""
    dyn, x0, us, K, k = case(dof, "implicit", 1, N=30)
    x_bad = x0.copy()
    x_bad[dof:] = 1e9  # rad/s: Coriolis accelerations beyond MuJoCo's 1e10 limit
    xs_ref = dyn.rollout(x0, us)
    flags = [True, False] if dynamics._KERNELS is not None else [False]
    results = []
    for flag in flags:
        monkeypatch.setattr(dynamics, "NATIVE", flag)
        xs = dyn.rollout(x_bad, us)
        xc, uc = dyn.rollout_closed_loop(x_bad, xs_ref, us, K, k)
        x1 = dyn.step(x_bad, us[0])
        for a in (xs, xc):
            np.testing.assert_array_equal(a[0], x_bad)
            assert np.isnan(a[1:]).all()
        assert np.isnan(x1).all()
        results.append((uc, data_state(dyn)))
        # and the next, healthy rollout is fine again (the counter is reset per call)
        assert np.isfinite(dyn.rollout(x0, us)).all()
    if len(results) == 2:
        (uc_c, st_c), (uc_p, st_p) = results
        assert st_c["badqacc"] > 0 and st_c["badqacc"] == st_p["badqacc"]
        np.testing.assert_array_equal(np.isnan(uc_c), np.isnan(uc_p))


# ---------------------------------------------------------------------------------------------- linearize
@pytest.mark.parametrize("dof", [4, 7])
@pytest.mark.parametrize("friction", list(FRICTION))
@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize("bounds", ["inside", "outside"])
def test_linearize_agrees(monkeypatch, dof, friction, substeps, bounds):
    """A and B on identical (xs, us); "outside": some controls beyond the actuator bounds (B column masked,
    FD at the clamped control)."""
    need_native()
    dyn, x0, us, _, _ = case(dof, friction, substeps, N=80)
    xs = dyn.rollout(x0, us)
    if bounds == "outside":
        us = us.copy()
        us[::3, 0] = 1.5 * dyn.u_max[0]
        us[1::5, dof - 1] = dyn.u_min[dof - 1]  # exactly at the bound: inside, one-sided FD
    (A_c, B_c), (A_p, B_p) = run_both(monkeypatch, lambda: dyn.linearize(xs, us))
    assert np.isfinite(A_p).all() and np.isfinite(B_p).all()
    np.testing.assert_allclose(A_c, A_p, rtol=0, atol=ABS_AB)
    np.testing.assert_allclose(B_c, B_p, rtol=0, atol=ABS_AB)
    if bounds == "outside":
        assert not B_c[::3, :, 0].any() and np.abs(B_c[1::3, :, 0]).max() > 0
    # the worker's MjData / MjModel are left as the Python path leaves them
    m, d = dyn._workers[0][:2]
    monkeypatch.setattr(dynamics, "NATIVE", True)
    dyn.linearize(xs, us)
    st_c = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.qfrc_applied.copy(), d.time, m.dof_damping.copy())
    monkeypatch.setattr(dynamics, "NATIVE", False)
    dyn.linearize(xs, us)
    st_p = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.qfrc_applied.copy(), d.time, m.dof_damping.copy())
    for a, b, name in zip(st_c, st_p, ("qpos", "qvel", "ctrl", "qfrc_applied", "time", "dof_damping")):
        assert_rel(a, b, f"worker {name}")


@pytest.mark.parametrize("substeps", [1, 2])
def test_native_threaded_linearize_identical_to_serial(monkeypatch, substeps):
    """With the C kernels the thread split still does not change a bit (one MjData per thread)."""
    need_native()
    monkeypatch.setattr(dynamics, "NATIVE", True)
    serial, x0, us, _, _ = case(7, "implicit", substeps, N=160)
    threaded = MujocoDynamics(serial.source_model, substeps=substeps, threads=2, derivatives="fd")
    xs = serial.rollout(x0, us)
    A1, B1 = serial.linearize(xs, us)
    A2, B2 = threaded.linearize(xs, us)
    assert len(threaded._workers) == 2
    np.testing.assert_array_equal(A1, A2)
    np.testing.assert_array_equal(B1, B2)
    xs_f = np.asfortranarray(xs)  # non-contiguous input: copied for the kernel
    A3, B3 = threaded.linearize(xs_f, us)
    np.testing.assert_array_equal(A1, A3)
    np.testing.assert_array_equal(B1, B3)


def test_copies_and_pickles_rebuild_the_native_view(monkeypatch):
    """The cached C view (raw addresses) is not copied: a deep copy or an unpickled model steps its own
    MjData, with the same numbers."""
    import copy
    import pickle

    dyn, x0, us, _, _ = case(4, "implicit", 2, N=20)
    xs = dyn.rollout(x0, us)  # builds the cache on the C path
    for other in (copy.deepcopy(dyn), pickle.loads(pickle.dumps(dyn))):
        assert other.data is not dyn.data
        np.testing.assert_array_equal(other.rollout(x0, us), xs)
        if dynamics._KERNELS is not None:
            assert other._main_sim().d != dyn._main_sim().d
