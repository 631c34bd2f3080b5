"""ILQG on the WAM (issue 3): converged plans, executed accuracy on the plant, limits (Fig. 4), bounds, files.

The solves are the expensive part, so each task is solved once per module (fixtures) and shared.
"""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import wam_ofc_gym  # noqa: F401
from wam_ofc_gym.policies.base import Policy
from wam_ofc_gym.policies.ilqg import ILQGPolicy
from wam_ofc_gym.rollout import TRIAL_PERTURBATIONS, run_episode, run_trials, trial_perturbations

#: Table IV of the paper: hardware orientation errors (yaw, pitch, roll), rad.
TABLE_IV_YPR = {"front": (0.0024, 0.0014, 0.0013), "down": (0.0035, 0.0019, 0.0064)}


def _planned_error(env, plan) -> float:
    cost = env.unwrapped.cost
    nq = env.unwrapped.model.nq
    return float(np.linalg.norm(cost.ee_pos(plan.xs[-1][:nq]) - plan.target.pos))


@pytest.fixture(scope="module")
def env4():
    env = gym.make("WamReach4-v0")
    yield env
    env.close()


@pytest.fixture(scope="module")
def policy4(env4):
    """One ILQG policy with the three section IV-A plans in its cache (multi-resolution solves, section IV-C).

    The plain fine-grid solve from g(q0) stalls in a worse basin for left/right (cost 119.9 against 97.2 / 96.9
    from the coarse-to-fine solve, and 12-14 mm executed error against 2-3 mm): see bench/ilqg_speed.py.
    """
    pol = ILQGPolicy(env4)
    plans = {}
    for name in ("center", "left", "right"):
        obs, info = env4.reset(seed=0, options={"target": name})
        pol.reset(obs, info)
        plans[name] = pol.plan
    return pol, plans


@pytest.mark.parametrize("name", ["center", "left", "right"])
def test_wam4_plans_converge_and_reach(env4, policy4, name):
    pol, plans = policy4
    plan = plans[name]
    print(f"{name}: {plan.stats}")
    assert plan.stats["converged"], plan.stats
    assert plan.stats["coarse_iterations"] + plan.stats["iterations"] < 300  # paper (cold): 63-89
    err = _planned_error(env4, plan)
    # The paper's weights (w_p = 5e4 against w_e = 1) put the optimum's end-point error at 0.78 mm (center),
    # 1.06 mm (left) and 1.28 mm (right); a tighter tolerance (1e-8) moves it by < 0.01 mm.
    assert err <= (1.0e-3 if name == "center" else 1.5e-3), err
    lo, hi = env4.unwrapped.model.actuator_ctrlrange.T
    assert np.all(plan.us >= lo) and np.all(plan.us <= hi)
    assert plan.K.shape == (800, 4, 8) and np.all(np.isfinite(plan.K))


@pytest.mark.parametrize("name", ["center", "left", "right"])
def test_wam4_executed_on_plant_within_10mm(env4, policy4, name):
    """The plan with its feedback gains, on the plant (true Coulomb friction, trial noise): <= 10 mm."""
    pol, plans = policy4
    res = run_trials(env4, pol, n_trials=3, seed=7, options={"target": name})
    errs = [m["target_error_mm"] for m in res.metrics]
    assert max(errs) <= 10.0, errs
    assert pol.plan is plans[name]  # trials of one task reuse the nominal plan (no re-solve)
    lo, hi = env4.unwrapped.model.actuator_ctrlrange.T
    for tr in res.trajectories:
        assert np.all(tr.u >= lo) and np.all(tr.u <= hi)


def test_feedback_gains_are_what_makes_it_accurate(env4, policy4):
    """Open loop (ū only) drifts by centimetres on the plant; the gains L_k bring it back."""
    pol, plans = policy4
    ol = ILQGPolicy(env4, feedback=False)
    ol._store(next(k for k, v in pol._plans.items() if v is plans["center"]), plans["center"])
    closed = run_trials(env4, pol, n_trials=2, seed=3, options={"target": "center"}).aggregate()
    opened = run_trials(env4, ol, n_trials=2, seed=3, options={"target": "center"}).aggregate()
    assert ol.plan is plans["center"]
    assert opened["target_error_mm"]["mean"] > 10 * closed["target_error_mm"]["mean"]


def test_actions_clipped_and_time_indexed(env4, policy4):
    pol, plans = policy4
    obs, info = env4.reset(seed=0, options={"target": "center"})
    pol.reset(obs, info)
    lo, hi = env4.unwrapped.model.actuator_ctrlrange.T
    wild = obs.copy()
    wild[pol.layout.slices["qvel"]] = 50.0  # far off the plan: the feedback asks for huge torques
    a = pol.act(wild)
    assert np.all(a >= lo) and np.all(a <= hi) and np.any((a == lo) | (a == hi))
    # on the nominal state the action is exactly the nominal torque of that step
    plan = pol.plan
    for k in (0, 17, 799):
        o = obs.copy()
        o[pol.layout.slices["qpos"]] = plan.xs[k][:4]
        o[pol.layout.slices["qvel"]] = plan.xs[k][4:]
        o[pol.layout.slices["phase"]] = k / 800
        np.testing.assert_allclose(pol.act(o), plan.us[k], atol=1e-12)
    assert isinstance(pol, Policy)


def test_joint_limit_terms_prevent_violation_fig4():
    """Fig. 4: without P(q), V(q̇) (eqs. 13-14) the plan to a low target drives the elbow past its stop.

    The constrained solve is warm-started from the unconstrained plan (:func:`reproduce.fig4_plans`), so both
    start in the same basin and the difference is the limit terms alone.
    """
    from wam_ofc_gym.reproduce import fig4_plans

    f4 = fig4_plans(seed=0)
    assert f4["converged_without"] and f4["converged_with"]
    viol = {"off": f4["violation_without"], "on": f4["violation_with"]}
    assert viol["off"] > 0.1, viol  # measured 0.16 rad past the elbow stop
    # the paper's penalty is soft (w_pb = 50, times dt): it pulls the plan back to within ~1.5 deg
    assert viol["on"] < viol["off"] / 5, viol


def test_frame_skip_plans_in_env_steps():
    env = gym.make("WamReach4-v0", frame_skip=10)
    pol = ILQGPolicy(env)
    tr = run_episode(env, pol, seed=1, options={"target": "center", "perturbations": TRIAL_PERTURBATIONS})
    assert pol.plan.N == 80 and pol.plan.dt == pytest.approx(0.02)
    assert pol.plan.stats["converged"]
    assert tr.info["target_error"] <= 0.010
    env.close()


def test_refined_plan_on_a_coarse_grid_executes_as_planned():
    """ILQGPolicy(refine="stiction") on 20 ms decisions: the paper's plan (eq. 10 friction) leaves the arm moving
    at the end on the plant, whose Coulomb friction has stiction, so its executed cost is far above its plan's;
    the plan refined on rollouts with the plant's friction executes within 1 % of its own cost and costs less
    than the paper's plan executed, and the paper's plan it started from is recorded."""
    env = gym.make("WamReach4-v0", frame_skip=10)
    runs = {}
    for refine in (None, "stiction"):
        pol = ILQGPolicy(env, multires=True, coarse_dt=0.04, refine=refine)
        tr = run_episode(env, pol, seed=0, options={"target": "center"})
        runs[refine] = (pol.plan, tr.info["total_cost"], float(np.linalg.norm(tr.qd[-1])))
    (paper, paper_exec, paper_speed), (ref, ref_exec, ref_speed) = runs[None], runs["stiction"]
    assert paper_exec > 1.5 * paper.cost and paper_speed > 0.05  # rad/s: still moving at the end
    assert ref_exec == pytest.approx(ref.cost, rel=0.01) and ref_speed < 0.02
    assert ref_exec < 0.6 * paper_exec
    assert ref.stats["paper_plan_cost"] == pytest.approx(paper.cost)
    assert ref.stats["refine_iterations"] >= 1
    with pytest.raises(ValueError, match="refine"):
        ILQGPolicy(env, refine="coulomb")
    with pytest.raises(ValueError, match="rollout_coulomb"):
        ILQGPolicy(env, refine="stiction", dynamics={"rollout_coulomb": "stiction"})
    env.close()


# ------------------------------------------------------------------ files
def test_save_load_roundtrip_and_mismatch(env4, policy4, tmp_path):
    pol, plans = policy4
    obs, info = env4.reset(seed=0, options={"target": "left"})
    pol.reset(obs, info)
    path = pol.save(tmp_path / "left")
    assert path.name == "left.npz" and path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["left.npz"]  # no temporary file left behind
    loaded = ILQGPolicy.load(path, env4)
    loaded.reset(obs, info)
    assert loaded.plan.stats.get("loaded_from") == str(path)  # served from the file, not re-solved
    for k in (0, 100, 799):
        o = obs.copy()
        o[pol.layout.slices["phase"]] = k / 800
        np.testing.assert_array_equal(loaded.act(o), pol.act(o))
    with np.load(path) as z:
        meta = json.loads(str(z["metadata"]))
    assert meta["env_id"] == "WamReach4-v0" and meta["target_pos"] == plans["left"].target.pos.tolist()

    env7 = gym.make("WamReach7-v0")
    with pytest.raises(ValueError, match="dof"):
        ILQGPolicy.load(path, env7)
    env7.close()
    env_w = gym.make("WamReach4-v0", cost_weights={"w_p": 1e4})
    with pytest.raises(ValueError, match="cost_weights"):
        ILQGPolicy.load(path, env_w)
    env_w.close()
    env_fs = gym.make("WamReach4-v0", frame_skip=2)
    with pytest.raises(ValueError, match="frame_skip"):
        ILQGPolicy.load(path, env_fs)
    env_fs.close()


def test_load_rejects_corrupt_files(env4, policy4, tmp_path):
    pol, _ = policy4
    good = pol.save(tmp_path / "good.npz")
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a zip file at all")
    np.savez(tmp_path / "foreign.npz", xs=np.zeros(3))
    for name in ("trunc.npz", "junk.npz", "foreign.npz", "missing.npz"):
        with pytest.raises(ValueError):
            ILQGPolicy.load(tmp_path / name, env4)
    with zipfile.ZipFile(good) as z:
        assert {"xs.npy", "us.npy", "K.npy", "metadata.npy"} <= set(z.namelist())


def test_bad_options_are_clear_errors(env4):
    with pytest.raises(ValueError, match="unknown ILQGPolicy option"):
        ILQGPolicy(env4, max_iters=3)
    with pytest.raises(ValueError, match="init"):
        ILQGPolicy(env4, init="zeros")
    with pytest.raises(ValueError, match="plan_from"):
        ILQGPolicy(env4, plan_from="somewhere")
    with pytest.raises(ValueError, match="coarse_dt"):
        ILQGPolicy(env4, multires=True, coarse_dt=0.003)
    with pytest.raises(ValueError, match="multires"):
        ILQGPolicy(env4, multires="yes")
    with pytest.raises(ValueError, match="max_iter"):
        ILQGPolicy(env4, max_iter=0)
    with pytest.raises(RuntimeError, match="reset"):
        ILQGPolicy(env4).act(np.zeros(env4.observation_space.shape))


def test_sb3_evaluate_policy_drives_it(env4, policy4):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy

    pol, plans = policy4
    env = gym.make("WamReach4-v0", target="center")
    n_plans = len(pol._plans)
    rewards, lengths = evaluate_policy(pol, env, n_eval_episodes=1, return_episode_rewards=True)
    assert lengths == [800]
    # predict() plans from the observed start (no reset info): here the noise-free q0, i.e. the cached plan
    assert pol.plan is plans["center"] and len(pol._plans) == n_plans
    tr = run_episode(env, pol, seed=0)
    assert rewards[0] == pytest.approx(float(np.sum(tr.rewards)), rel=1e-6)  # VecEnv rewards are float32
    env.close()


# ------------------------------------------------------------------ 7-DoF
@pytest.mark.parametrize("env_id,target", [("WamReach7-v0", "center"), ("WamReach7Pose-v0", "front"), ("WamReach7Pose-v0", "down")])
def test_wam7_converges_and_orientation_within_table_iv(env_id, target):
    env = gym.make(env_id)
    pol = ILQGPolicy(env)  # the default: coarse 10 ms, then 2 ms
    tr = run_episode(env, pol, seed=0, options={"target": target, "perturbations": trial_perturbations(7)})
    print(f"{env_id} {target}: {pol.plan.stats}, executed error {tr.info['target_error'] * 1e3:.2f} mm")
    assert pol.plan.stats["converged"], pol.plan.stats
    assert _planned_error(env, pol.plan) <= 0.005
    # position-only 7-DoF: the redundant wrist is left to drift (low gains off the task), and stiction holds
    # it where the smooth-friction plan expects motion: measured 10 +- 2 mm (paper's hardware: 5.5-9.2 mm)
    assert tr.info["target_error"] <= (0.020 if target == "center" else 0.010)
    if target in TABLE_IV_YPR:
        ypr = np.abs(tr.info["orientation_error_ypr"])
        assert np.all(ypr <= np.array(TABLE_IV_YPR[target])), ypr
    env.close()
