"""Minimum-jerk baselines: the quintic profile, IK end postures, the eq. 17 feed-forward, gains, conditions (a)-(d)."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from wam_ofc_gym.dynamics import MujocoDynamics
from wam_ofc_gym.model import Q0_4DOF, Q0_7DOF, load_model
from wam_ofc_gym.ik import solve_ik
from wam_ofc_gym.policies.base import Policy
from wam_ofc_gym.policies.min_jerk import (
    CONDITIONS,
    MinJerkPolicy,
    condition_policy,
    gains_from_ilqg,
    inverse_dynamics,
    min_jerk,
)
from wam_ofc_gym.rollout import run_episode
from wam_ofc_gym.tasks import POSE_TARGETS, POSITION_TARGETS, Target, resolve_target


# ------------------------------------------------------------------ profile
def test_min_jerk_rest_to_rest_bell(rng):
    q0, q1 = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    T, dt = 1.6, 0.002
    q, qd, qdd = min_jerk(q0, q1, T, dt)
    N = 800
    assert q.shape == qd.shape == qdd.shape == (N + 1, 4)
    np.testing.assert_allclose(q[0], q0, atol=1e-15)
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    for end in (0, -1):
        np.testing.assert_allclose(qd[end], 0.0, atol=1e-12)
        np.testing.assert_allclose(qdd[end], 0.0, atol=1e-9)
    # symmetric bell: qd(t) = qd(T - t), peak at T/2 equal to 1.875 dq / T, accelerations antisymmetric
    np.testing.assert_allclose(qd, qd[::-1], atol=1e-12)
    np.testing.assert_allclose(qdd, -qdd[::-1], atol=1e-9)
    speed = np.abs(qd)
    assert np.all(np.argmax(speed, axis=0) == N // 2)
    np.testing.assert_allclose(qd[N // 2], 1.875 * (q1 - q0) / T, rtol=1e-12)
    # monotone from start to end (no overshoot), speed rising then falling
    assert np.all(np.diff(q, axis=0) * np.sign(q1 - q0) >= -1e-15)
    assert np.all(np.diff(speed[: N // 2 + 1], axis=0) >= -1e-12)
    # derivatives consistent with the samples (central differences)
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * dt), qd[1:-1], atol=1e-5)
    np.testing.assert_allclose((qd[2:] - qd[:-2]) / (2 * dt), qdd[1:-1], atol=1e-4)


@pytest.mark.parametrize(
    "args",
    [
        (np.zeros(3), np.zeros(4), 1.6, 0.002),
        (np.zeros(4), np.full(4, np.nan), 1.6, 0.002),
        (np.zeros(4), np.ones(4), -1.0, 0.002),
        (np.zeros(4), np.ones(4), 1.6, 0.0),
        (np.zeros(4), np.ones(4), 1.6, 0.003),
    ],
)
def test_min_jerk_rejects_bad_input(args):
    with pytest.raises(ValueError):
        min_jerk(*args)


# ------------------------------------------------------------------ IK
@pytest.mark.parametrize("dof", [4, 7])
@pytest.mark.parametrize("name", sorted(POSITION_TARGETS))
def test_ik_reaches_position_targets(dof, name):
    model = load_model(dof, scene=False)
    target = resolve_target(name, with_orientation=False, reach=2.0)
    res = solve_ik(model, target, Q0_4DOF if dof == 4 else Q0_7DOF)
    assert res.converged and res.pos_error < 1e-3
    d = mujoco.MjData(model)
    d.qpos[:] = res.q
    mujoco.mj_kinematics(model, d)
    assert np.linalg.norm(d.site_xpos[model.site("ee").id] - target.pos) < 1e-3
    assert np.all(res.q > model.jnt_range[:, 0]) and np.all(res.q < model.jnt_range[:, 1])
    again = solve_ik(model, target, Q0_4DOF if dof == 4 else Q0_7DOF)
    np.testing.assert_array_equal(res.q, again.q)  # deterministic


@pytest.mark.parametrize("name", sorted(POSE_TARGETS))
def test_ik_reaches_pose_targets(name):
    model = load_model(7, scene=False)
    target = resolve_target(name, with_orientation=True, reach=2.0)
    res = solve_ik(model, target, Q0_7DOF)
    assert res.converged and res.pos_error < 1e-3 and res.rot_error < 1e-3
    d = mujoco.MjData(model)
    d.qpos[:] = res.q
    mujoco.mj_kinematics(model, d)
    R = d.site_xmat[model.site("ee").id].reshape(3, 3)
    assert np.linalg.norm(R - target.rot) < 2e-3


def test_ik_respects_joint_ranges_for_unreachable_target():
    model = load_model(4, scene=False)
    res = solve_ik(model, Target(pos=np.array([0.0, 0.0, -0.3])), Q0_4DOF, max_iter=100)
    assert not res.converged
    assert np.all(res.q >= model.jnt_range[:, 0] + 0.05 - 1e-12)
    assert np.all(res.q <= model.jnt_range[:, 1] - 0.05 + 1e-12)


# ------------------------------------------------------------------ eq. 17 feed-forward on the planner's model
@pytest.fixture(scope="module")
def planner_reference():
    env = gym.make("WamReach4-v0").unwrapped
    dyn = MujocoDynamics(env.model)
    q_end = solve_ik(env.model, env.target, Q0_4DOF).q
    q, qd, qdd = min_jerk(Q0_4DOF, q_end, 1.6, 0.002)
    return env, dyn, q, qd, qdd, inverse_dynamics(dyn, q, qd, qdd)


def test_feedforward_produces_reference_acceleration(planner_reference):
    """From every reference state, one planner step with tau_k gives exactly the reference acceleration."""
    env, dyn, q, qd, qdd, tau = planner_reference
    assert tau.shape == (801, 4) and np.all(np.abs(tau) < env.model.actuator_ctrlrange[:, 1])
    for k in range(0, 800, 40):
        x_next = dyn.step(np.concatenate([q[k], qd[k]]), tau[k])
        np.testing.assert_allclose((x_next[4:] - qd[k]) / dyn.dt, qdd[k], atol=1e-8)
    # at rest the feed-forward is gravity compensation (friction terms vanish at q_dot = 0)
    np.testing.assert_allclose(tau[0], env.gravity_compensation(Q0_4DOF), atol=1e-9)


def test_feedforward_plus_low_gain_pd_tracks_on_planner_plant(planner_reference):
    """No noise, planner's model as the plant: eq. 17 tracks q* almost exactly; eq. 16 with the same gains does not.

    (The feed-forward alone is exact per step but the open-loop arm is unstable under gravity, which grows
    the O(dt^2) sampling error of the analytic reference; a low-gain PD suffices to hold the path.)
    """
    env, dyn, q, qd, qdd, tau = planner_reference
    P, D = 100.0, 10.0
    errs = {}
    for use_ff in (True, False):
        x = np.concatenate([q[0], qd[0]])
        worst = 0.0
        for k in range(800):
            u = P * (q[k] - x[:4]) + D * (qd[k] - x[4:]) + (tau[k] if use_ff else 0.0)
            x = dyn.step(x, np.clip(u, dyn.u_min, dyn.u_max))
            worst = max(worst, float(np.max(np.abs(x[:4] - q[k + 1]))))
        pos, _ = env.cost.ee_pose(x[:4])
        ref, _ = env.cost.ee_pose(q[-1])
        errs[use_ff] = (worst, float(np.linalg.norm(pos - ref)))
    assert errs[True][0] < 1e-3 and errs[True][1] < 1e-3  # < 1 mrad on the path, < 1 mm at the end
    assert errs[False][0] > 20 * errs[True][0]


# ------------------------------------------------------------------ gains
def test_gains_from_ilqg_hand_case():
    N, n = 5, 4
    K = np.zeros((N, n, 2 * n))
    for k in range(N):
        K[k, np.arange(n), np.arange(n)] = -(k + 1) * np.array([10.0, 20.0, 5.0, 1.0])
        K[k, np.arange(n), n + np.arange(n)] = -(k + 1) * np.array([1.0, 3.0, 0.5, 0.1])
    K[:, 0, 1] = -1000.0  # off-diagonal entries are ignored
    P, D = gains_from_ilqg(K)
    assert P == pytest.approx(100.0) and D == pytest.approx(15.0)
    Pj, Dj = gains_from_ilqg(K, per_joint=True)
    np.testing.assert_allclose(Pj, [50.0, 100.0, 25.0, 5.0])
    np.testing.assert_allclose(Dj, [5.0, 15.0, 2.5, 0.5])
    assert gains_from_ilqg(-K) == (0.0, 0.0)  # destabilising sign: no positive gain
    with pytest.raises(ValueError):
        gains_from_ilqg(np.zeros((5, 4, 7)))


# ------------------------------------------------------------------ the policy and conditions (a)-(d)
@pytest.fixture(scope="module")
def env4():
    env = gym.make("WamReach4-v0")
    yield env
    env.close()


def _synthetic_K(nu=4, N=800):
    """A stand-in ILQG gain sequence (test input only): low gains rising towards the end."""
    ramp = np.linspace(0.05, 1.0, N)[:, None]
    K = np.zeros((N, nu, 2 * nu))
    K[:, np.arange(nu), np.arange(nu)] = -ramp * 300.0
    K[:, np.arange(nu), nu + np.arange(nu)] = -ramp * 30.0
    return K


def test_conditions_run_on_wamreach4(env4):
    K = _synthetic_K()
    out = {}
    for name, cond in CONDITIONS.items():
        pol = condition_policy(env4, name, ilqg_K=K)
        assert isinstance(pol, Policy) and pol.mode == cond.mode
        tr = run_episode(env4, pol, seed=0)
        assert tr.terminated and np.all(np.isfinite(tr.u))
        lo, hi = env4.unwrapped.model.actuator_ctrlrange.T
        assert np.all(tr.u >= lo) and np.all(tr.u <= hi)
        out[name] = tr
        if cond.gain_set == "ilqg":
            np.testing.assert_allclose(pol.P, 300.0) and np.testing.assert_allclose(pol.D, 30.0)
    assert CONDITIONS["c"].key == "min_jerk_c"
    # feed-forward helps: (d) ends closer than (b) with the same low gains
    err = {n: np.linalg.norm(t.ee_pos[-1] - t.target.pos) for n, t in out.items()}
    assert err["d"] < 3e-3 and err["d"] < err["b"]
    with pytest.raises(ValueError):
        condition_policy(env4, "b")  # needs the ILQG gains


def test_id_pd_factory_ends_near_ik_target(env4):
    """Condition (c) with the IK end posture: the paper's gains as printed chatter on the distal joints
    (D dt / M_44 ~ 13 > 2 at 500 Hz), so they end within ~1 cm and burn energy; with the dead-beat damping cap
    the same condition ends within 1 mm."""
    literal = run_episode(env4, MinJerkPolicy(env4, mode="id_pd", gains="factory"), seed=0)
    capped_pol = MinJerkPolicy(env4, mode="id_pd", gains="factory", damping_cap=1.0)
    capped = run_episode(env4, capped_pol, seed=0)
    e_lit = np.linalg.norm(literal.ee_pos[-1] - literal.target.pos)
    e_cap = np.linalg.norm(capped.ee_pos[-1] - capped.target.pos)
    assert e_cap < 1e-3 and e_lit < 2e-2
    assert capped_pol.D_used[3] < 100.0 and capped_pol.D_used[1] == pytest.approx(410.6, abs=5)
    assert literal.info["energy_abs"] > 2.5 * capped.info["energy_abs"]


def test_policy_uses_given_end_posture_and_validates(env4):
    q_end = np.array([0.1, 0.5, -0.1, 1.8])
    pol = MinJerkPolicy(env4, mode="pd", gains=(50.0, 5.0), q_end=q_end)
    obs, info = env4.reset(seed=1)
    pol.reset(obs, info)
    np.testing.assert_array_equal(pol.reference.q[-1], q_end)
    np.testing.assert_array_equal(pol.reference.q[0], obs[:4])
    assert pol.reference.tau is None and pol.ik_result is None
    # act at k = 0 from the reference start is exactly zero torque (PD, no gravity term)
    np.testing.assert_allclose(pol.act(obs), 0.0)
    with pytest.raises(ValueError):
        MinJerkPolicy(env4, mode="lqr")
    with pytest.raises(ValueError):
        MinJerkPolicy(env4, gains=(1.0, -1.0))
    with pytest.raises(ValueError):
        MinJerkPolicy(env4, gains="high")
    with pytest.raises(ValueError):
        MinJerkPolicy(env4, q_end=np.zeros(3))
    with pytest.raises(RuntimeError):
        MinJerkPolicy(env4).act(obs)


def test_pose_task_ik_end_posture():
    env = gym.make("WamReach7Pose-v0", target="down")
    pol = MinJerkPolicy(env, mode="id_pd", gains="factory", damping_cap=1.0)
    tr = run_episode(env, pol, seed=0)
    env.close()
    assert pol.ik_result.converged and pol.ik_result.rot_error < 1e-3
    assert np.linalg.norm(tr.ee_pos[-1] - tr.target.pos) < 5e-3
    assert np.linalg.norm(tr.ee_rot[-1] - tr.target.rot) < 2e-2


def test_stiffness_cap_binds_on_the_7dof_wrist_only():
    """P = 2000 is unstable on the light wrist (P dt^2 / M_77 ~ 21 > 2): the cap lowers it there to
    P dt^2 / M_jj <= 1 (stable with the dead-beat D), and the capped baseline reaches without chatter
    under the trial noise; on the 4-DoF arm the cap leaves P = 2000."""
    from wam_ofc_gym.model import full_mass_matrix
    from wam_ofc_gym.rollout import run_trials

    env4 = gym.make("WamReach4-v0")
    pol4 = MinJerkPolicy(env4, mode="id_pd", damping_cap=1.0, stiffness_cap=1.0)
    obs, info = env4.reset(seed=0)
    pol4.reset(obs, info)
    np.testing.assert_array_equal(pol4.P_used, pol4.P)
    env7 = gym.make("WamReach7Pose-v0")
    pol7 = MinJerkPolicy(env7, mode="pd", damping_cap=1.0, stiffness_cap=1.0)
    res = run_trials(env7, pol7, n_trials=3, seed=0, options={"target": "front"})
    m, d = pol7._dynamics.model, mujoco.MjData(pol7._dynamics.model)
    d.qpos[:] = pol7.q_end_used
    mujoco.mj_forward(m, d)
    M_ii = np.diag(full_mass_matrix(m, d))
    assert np.all(pol7.P_used[:4] == 2000.0) and pol7.P_used[6] < 200.0
    assert np.all(pol7.P_used * 0.002**2 / M_ii <= 1.0 + 1e-9)
    assert 2000.0 * 0.002**2 / M_ii[6] > 2.0  # the printed gain would be unstable there
    for tr in res.trajectories:
        assert np.abs(tr.qd[-50:]).max() < 0.1
