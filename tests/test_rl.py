"""RL: wrappers, SB3 check_env, tiny training runs, SB3Policy loading and its errors."""

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402

from train.common import TrainArgs, field_docs, load_hyperparams, parse_args, train  # noqa: E402
from train.evaluate import run_episode  # noqa: E402
from wam_ofc_gym.policies.base import Policy  # noqa: E402
from wam_ofc_gym.policies.sb3 import SB3Policy  # noqa: E402
from wam_ofc_gym.wrappers import RLEnvSpec, make_rl_env  # noqa: E402

TINY_SAC = {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "learning_starts": 100, "buffer_size": 5000}


def tiny_args(tmp_path, **kw) -> TrainArgs:
    base = dict(
        run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9, checkpoint_freq=0, total_timesteps=400,
        n_envs=2, frame_skip=10,
    )
    return TrainArgs(**{**base, **kw})


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny SAC agent (400 decisions) trained by train.common.train; returns (run dir, model)."""
    import torch

    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("sac")
    model, run, summary = train(tiny_args(tmp, eval_freq=200), "sac", SAC, TINY_SAC)
    assert summary["decisions"] == 400
    return run, model


@pytest.mark.parametrize("gravity", [False, True])
@pytest.mark.parametrize("env_id", ["WamReach4-v0", "WamReach7Pose-v0"])
def test_check_env_no_warnings(env_id, gravity):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        env = make_rl_env(env_id, frame_skip=10, gravity_compensated=gravity, reward_scale=1e-3, target="random")
        check_env(env)
    assert [str(w.message) for w in rec] == []
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (env.unwrapped.model.nu,), np.float32)


def test_gravity_wrapper_holds_and_cost_counts_full_torque():
    env = make_rl_env("WamReach4-v0", frame_skip=10, gravity_compensated=True, monitor=False)
    raw = gym.make("WamReach4-v0", frame_skip=10)
    obs, info = env.reset(seed=3)
    raw.reset(seed=3)
    g = env.unwrapped.gravity_compensation(info["q0"])
    obs2, r, *_, info2 = env.step(np.zeros(4, np.float32))
    np.testing.assert_allclose(info2["torque"], g, atol=1e-5)  # zero agent action = g(q0)
    assert np.max(np.abs(obs2[4:8])) < 0.05  # nearly at rest (friction, no gravity drop)
    _, r_raw, *_ = raw.step(info2["torque"])
    assert r == r_raw != 0.0  # the cost counts the full applied torque, energy included


def test_monitor_logs_raw_cost_and_reward_is_scaled():
    env = make_rl_env("WamReach4-v0", frame_skip=40, reward_scale=1e-3, target="center")
    env.reset(seed=0)
    env.action_space.seed(0)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, info = env.step(env.action_space.sample())
        total += r
        done = term or trunc
    assert info["episode"]["r"] == pytest.approx(-info["total_cost"], rel=1e-5)
    assert total == pytest.approx(-1e-3 * info["total_cost"], rel=1e-9)


def test_spec_roundtrip_and_errors(tmp_path):
    spec = RLEnvSpec("WamReach4-v0", frame_skip=10, gravity_compensated=True, obs_dim=12, act_dim=4)
    spec.save(tmp_path / "a.zip")
    assert RLEnvSpec.load(tmp_path / "a.zip") == spec
    with pytest.raises(ValueError, match="no metadata sidecar"):
        RLEnvSpec.load(tmp_path / "b.zip")
    with pytest.raises(ValueError, match="frame_skip"):
        RLEnvSpec("WamReach4-v0", frame_skip=0)
    (tmp_path / "c.json").write_text(json.dumps({"version": 1, "env_id": "x", "bogus": 1}))
    with pytest.raises(ValueError, match="unknown keys"):
        RLEnvSpec.load(tmp_path / "c.zip")


def test_parse_args_and_hyperparams():
    from train.sac import Args

    a = parse_args(Args, ["--seed", "7", "--no-gravity-compensated", "--reward-scale", "0.01", "--learning-starts", "9"])
    assert (a.seed, a.gravity_compensated, a.reward_scale, a.learning_starts, a.frame_skip) == (7, False, 0.01, 9, None)
    docs = field_docs(Args)
    assert set(docs) == {f for f in Args.__dataclass_fields__}  # every field documented
    for algo in ("sac", "ppo"):
        hp = load_hyperparams(TrainArgs.hyperparams, "WamReach4-v0", algo)
        assert hp["env"]["frame_skip"] == 10 and hp["total_timesteps"] > 0
    with pytest.raises(ValueError, match="no hyperparameters"):
        load_hyperparams(TrainArgs.hyperparams, "Nope-v0", "sac")


def test_smoke_train_save_load_evaluate(trained):
    run, model = trained
    for name in ("agent.zip", "best_model.zip", "agent.json", "rl_spec.json", "evaluations.npz"):
        assert (run / name).exists(), name
    policy = SB3Policy.load(run / "agent.zip")
    assert isinstance(policy, Policy) and policy.frame_skip_model == 10
    # the policy on the RAW env reproduces model.predict on the wrapped training stack exactly
    wrapped = policy.spec.make_env(target="left")
    obs, _ = wrapped.reset(seed=0)
    done, cost_wrapped = False, None
    while not done:
        obs, _, term, trunc, info = wrapped.step(model.predict(obs, deterministic=True)[0])
        done = term or trunc
    cost_wrapped = info["total_cost"]
    m10 = run_episode(policy.make_env(), policy, "left")
    m1 = run_episode(gym.make("WamReach4-v0", frame_skip=1), SB3Policy.load(run / "agent.zip", gym.make("WamReach4-v0")), "left")
    assert m10["total_cost"] == pytest.approx(cost_wrapped, rel=1e-6)
    assert m1["total_cost"] == pytest.approx(cost_wrapped, rel=1e-6)  # held decisions at 500 Hz: same run
    assert m10["return_check"] and np.isfinite(m10["target_error_mm"])
    best = SB3Policy.load(run / "best_model.zip")  # directory sidecar
    assert best.spec.env_id == "WamReach4-v0"


def test_same_seed_same_actions(tmp_path):
    obs = np.random.default_rng(0).normal(size=(16, 12))
    acts = []
    for i in range(2):
        model, _, _ = train(tiny_args(tmp_path / str(i), total_timesteps=300), "sac", SAC, TINY_SAC)
        acts.append(model.predict(obs, deterministic=True)[0])
    model3, _, _ = train(tiny_args(tmp_path / "2", total_timesteps=300, seed=2), "sac", SAC, TINY_SAC)
    np.testing.assert_array_equal(acts[0], acts[1])
    assert not np.array_equal(acts[0], model3.predict(obs, deterministic=True)[0])


def test_ppo_smoke(tmp_path):
    model, run, summary = train(
        tiny_args(tmp_path, total_timesteps=2000, n_envs=2), "ppo", PPO,
        {"n_steps": 400, "batch_size": 200, "n_epochs": 2, "policy_kwargs": {"net_arch": [32, 32]}},
    )
    assert summary["decisions"] >= 2000
    policy = SB3Policy.load(run / "agent.zip")
    # hyperparams.yml's PPO entry trains with a torque limit and shaping; the policy undoes the limit
    assert policy.spec.torque_limit == 15.0 and policy.spec.shaping == "position"
    wrapped = policy.spec.make_env(target="center")
    obs, _ = wrapped.reset(seed=0)
    done = False
    while not done:
        obs, _, done, _, info = wrapped.step(model.predict(obs, deterministic=True)[0])
    m = run_episode(policy.make_env(), policy, "center")
    assert m["total_cost"] == pytest.approx(info["total_cost"], rel=1e-6)


@pytest.mark.parametrize("terms", ["position", "terminal", "ramp", "hold"])
def test_potential_shaping_telescopes_to_a_constant(terms):
    """Shaped return = raw return - Phi(s_0) exactly, for any actions: the optimum is unchanged (gamma = 1).
    The ramp's Phi(s_0) is 0 (phase 0), so its shaped return is the raw return, while its steps' bonuses are not 0."""
    env = make_rl_env("WamReach4-v0", frame_skip=20, gravity_compensated=True, shaping=terms, target="random")
    returns = []
    for seed in (0, 1):  # two different action sequences from the same start and target
        obs, info = env.reset(seed=5)
        phi0 = env.potential()
        u = env.unwrapped
        expect = -50000.0 * float(np.sum((u.cost.ee_pos(u.data.qpos) - info["target_pos"]) ** 2))
        if terms == "terminal":
            expect -= 5000.0 * float(u.data.qvel @ u.data.qvel)
        if terms == "hold":  # minus w_e dt K |g(q0)|^2, the energy of holding the start to the end (eq. 3)
            g = u.gravity_compensation()
            expect -= u.cost.weights.w_e * u.cost.dt * u.horizon * float(g @ g)
        if terms == "ramp":
            assert phi0 == 0.0 and expect < -1000.0
        else:
            assert phi0 == pytest.approx(expect, rel=1e-12) and phi0 < -1000.0  # -w_p |r - r_tar|^2 (eq. 3)
        env.action_space.seed(seed)
        shaped = bonus = 0.0
        bonuses = []
        done = False
        while not done:
            obs, r, done, _, info = env.step(env.action_space.sample())
            shaped += r
            bonus += info["reward_shaping"]
            bonuses.append(info["reward_shaping"])
            if terms == "ramp" and not done:  # Phi = -(k/K)^2 w_p |r - r_tar|^2 at the step reached
                d2 = float(np.sum((u.cost.ee_pos(u.data.qpos) - info["target_pos"]) ** 2))
                assert env.potential() == pytest.approx(-50000.0 * (u.step_index / u.horizon) ** 2 * d2, rel=1e-12)
        assert min(abs(b) for b in bonuses[:-1]) > 0.0
        raw = -info["total_cost"]
        assert info["episode"]["r"] == pytest.approx(raw, rel=1e-6)  # Monitor sits inside: raw cost
        tol = 1e-12 * abs(raw)  # rounding of the sums (for the ramp, Phi(s_0) = 0)
        assert shaped - raw == pytest.approx(-phi0, rel=1e-9, abs=tol) and bonus == pytest.approx(-phi0, rel=1e-9, abs=tol)
        returns.append((raw, shaped))
    assert returns[0][0] != returns[1][0]
    assert returns[0][0] - returns[1][0] == pytest.approx(returns[0][1] - returns[1][1], rel=1e-9)


def test_hold_energy_to_go_is_the_energy_of_holding_the_posture_at_rest():
    """With zero agent torque about g(q) the arm stays at rest at q0, and the episode's energy term of eq. 3 is
    hold_energy_to_go at the start, to rounding; halfway it is the energy still to come, and 0 at the end."""
    from wam_ofc_gym.shaping import hold_energy_to_go

    env = make_rl_env("WamReach4-v0", frame_skip=10, gravity_compensated=True, shaping="hold", target="left")
    obs, info = env.reset(seed=3)
    u = env.unwrapped
    h0 = hold_energy_to_go(u)
    assert h0 > 50.0  # the 4-DoF start posture is dear to hold
    done, energy, half = False, 0.0, None
    while not done:
        obs, r, done, _, step = env.step(np.zeros(4, np.float32))
        energy -= step["reward_energy"]
        if u.step_index == u.horizon // 2:
            half = (hold_energy_to_go(u), h0 - energy)
    assert float(np.abs(u.data.qvel).max()) < 1e-12
    assert step["energy_sq"] == pytest.approx(h0, rel=1e-12)
    assert half[0] == pytest.approx(half[1], rel=1e-9) and half[0] == pytest.approx(h0 / 2, rel=1e-9)
    assert hold_energy_to_go(u) == 0.0 and env.potential() < 0.0  # Phi's position part stays (the arm never moved)


def test_energy_profile_of_a_held_arm_is_all_holding(capsys):
    """train.energy_profile on a policy that only holds the arm (zero torque about g(q)): each part's energy is
    its holding energy, they sum to the env's own energy term and to hold_energy_to_go at the start, and the
    torque about g(q) is 0; a --bins outside 1-80 is refused by name."""
    from train.energy_profile import energy_profile, main
    from wam_ofc_gym.shaping import hold_energy_to_go

    class Hold:
        def reset(self, obs, info=None):
            pass

        def act(self, obs):
            return np.zeros(4, np.float32)

    env = make_rl_env("WamReach4-v0", frame_skip=10, gravity_compensated=True, monitor=False)
    env.reset(seed=0, options={"target": "right"})
    h0 = hold_energy_to_go(env.unwrapped)
    row = energy_profile(env, Hold(), "right", 4)
    assert row["energy_total"] == pytest.approx(h0, rel=1e-4) and row["energy_sq_env"] == pytest.approx(h0, rel=1e-4)
    assert row["energy_per_part"] == pytest.approx(row["hold_per_part"], abs=0.011)
    assert row["energy_per_part"] == pytest.approx([h0 / 4] * 4, abs=0.011)
    assert row["first_part_torque_about_g_nm"] == pytest.approx([0.0] * 4, abs=1e-9)
    assert row["final_error_mm"] > 100.0  # it never reached
    with pytest.raises(SystemExit):
        main(["--bins", "0"])
    assert "--bins must be in 1-80" in capsys.readouterr().err


def test_torque_limit_box_and_errors():
    env = make_rl_env("WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0, monitor=False)
    obs, info = env.reset(seed=0)
    g = env.unwrapped.gravity_compensation(info["q0"])
    _, _, _, _, step = env.step(np.array([1.0, -1.0, 0.5, 1.0], np.float32))
    np.testing.assert_allclose(step["torque"], g + [15.0, -15.0, 7.5, 15.0], atol=1e-4)
    with pytest.raises(ValueError, match="torque_limit"):
        make_rl_env("WamReach4-v0", torque_limit=-1.0, monitor=False)
    with pytest.raises(ValueError, match="shaping"):
        make_rl_env("WamReach4-v0", shaping="dense", monitor=False)
    with pytest.raises(ValueError, match="torque_limit"):
        RLEnvSpec("WamReach4-v0", torque_limit=float("nan"))
    with pytest.raises(ValueError, match="shaping"):
        RLEnvSpec("WamReach4-v0", shaping="bogus")


def test_per_joint_torque_limit_sizes_each_joints_box(tmp_path):
    limit = [15.0, 9.0, 3.0, 1.5]
    env = make_rl_env("WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=limit, monitor=False)
    obs, info = env.reset(seed=0)
    g = env.unwrapped.gravity_compensation(info["q0"])
    _, _, _, _, step = env.step(np.array([1.0, -1.0, 0.5, 2.0], np.float32))  # 2.0: RescaleAction does not clip
    np.testing.assert_allclose(step["torque"], g + [15.0, -9.0, 1.5, 1.5], atol=1e-4)  # TorqueLimit clips joint 4
    spec = RLEnvSpec("WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=tuple(limit))
    assert spec.torque_limit == limit  # a JSON-ready list
    spec.save(tmp_path / "a.zip")
    assert RLEnvSpec.load(tmp_path / "a.zip").torque_limit == limit
    low, high = spec.agent_box(env)
    np.testing.assert_array_equal(high, limit)
    np.testing.assert_array_equal(low, -np.array(limit))
    with pytest.raises(ValueError, match="torque_limit has 3 per-joint values but the env has 4 joints"):
        make_rl_env("WamReach4-v0", torque_limit=[1.0, 2.0, 3.0], monitor=False)
    with pytest.raises(ValueError, match="torque_limit"):
        RLEnvSpec("WamReach4-v0", torque_limit=[1.0, 0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="torque_limit"):
        RLEnvSpec("WamReach4-v0", torque_limit=[])
    from train.ppo import Args as PPOArgs
    from train.common import _torque_limit, parse_args

    assert parse_args(PPOArgs, ["--torque-limit", "10", "25", "1.5", "2"]).torque_limit == [10.0, 25.0, 1.5, 2.0]
    assert _torque_limit(parse_args(PPOArgs, ["--torque-limit", "9"]).torque_limit) == 9.0
    assert parse_args(PPOArgs, []).torque_limit is None


def test_version_1_sidecar_still_loads(tmp_path):
    old = {"version": 1, "env_id": "WamReach4-v0", "frame_skip": 10, "gravity_compensated": True, "reward_scale": 0.001,
           "obs_dim": 12, "act_dim": 4, "algo": "sac", "env_kwargs": {"target": "random"}}
    (tmp_path / "old.json").write_text(json.dumps(old))
    spec = RLEnvSpec.load(tmp_path / "old.zip")
    assert spec.torque_limit is None and spec.shaping == "none" and spec.frame_skip == 10
    (tmp_path / "new.json").write_text(json.dumps({**old, "version": 3}))
    with pytest.raises(ValueError, match="version 3"):
        RLEnvSpec.load(tmp_path / "new.zip")


def test_mismatched_model_raises(trained, tmp_path):
    run, _ = trained
    with pytest.raises(ValueError, match="trained on 'WamReach4-v0'"):
        SB3Policy.load(run / "agent.zip", gym.make("WamReach7-v0", frame_skip=10))
    with pytest.raises(ValueError, match="frame_skip"):
        SB3Policy.load(run / "agent.zip", gym.make("WamReach4-v0", frame_skip=4))
    # a sidecar claiming another env, or an env built without an id: size checks still catch it
    from wam_ofc_gym.envs.reach import WamReachEnv

    with pytest.raises(ValueError, match="observation size mismatch"):
        SB3Policy.load(run / "agent.zip", WamReachEnv(dof=7, frame_skip=10))
    with pytest.raises(ValueError, match="does not exist"):
        SB3Policy.load(tmp_path / "missing.zip")


def test_guided_rejects_an_unknown_activation(tmp_path):
    """--activation outside train.guided.ACTIVATIONS is a ValueError naming the argument, before any run
    directory or plan is made."""
    from train.guided import main

    with pytest.raises(ValueError, match=r"activation must be one of \['relu', 'tanh'\], got 'sigmoid'"):
        main(["--activation", "sigmoid", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_guided_imitation_smoke(tmp_path):
    """train/guided.py: one ILQG-planned target, DAgger, critic fit; no PPO steps. Each DAgger round records its
    costliest episodes; the imitating agent ends far closer to the target than holding still, its file loads as
    a policy, and the action map inverts."""
    from train.evaluate import GravityHold
    from train.guided import Args, Teacher, action_label, main
    from wam_ofc_gym.wrappers import unscale_action

    args = Args(n_targets=1, dagger_rounds=3, episodes_per_target=4, bc_steps=1000, critic_episodes=2,
                total_timesteps=0, n_envs=2, run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9,
                checkpoint_freq=0, exp_name="g")
    _, run, summary = main(args=args)
    pre = summary["pretrain"]
    assert summary["decisions"] == 0 and [r["rollout"] for r in pre["dagger"]] == ["teacher", "student", "student"]
    assert json.loads((run / "args.json").read_text())["args"]["finetune_kl_coef"] == 0.0  # unset, from an imitation
    assert pre["dagger"][0]["bc_mse"] < 0.01  # the teacher's own reach is fitted (agent units, [-1, 1])
    for rec in pre["dagger"]:  # the 3 costliest of the round's 4 episodes, all to target 0, costliest first
        worst = rec["worst_episodes"]
        assert [i for i, _ in worst] == [0, 0, 0] and [c for _, c in worst] == sorted((c for _, c in worst), reverse=True)
        assert worst[0][1] >= rec["rollout_mean_cost"] - 0.05 > 0
    target = np.array(pre["targets"][0])
    policy = SB3Policy.load(run / "agent_bc.zip")
    env = policy.make_env()
    bc = run_episode(env, policy, target)
    hold = run_episode(env, GravityHold(env), target)
    # the imitating arm gets to the target (its cost can still be high: with one target's data it may not
    # stop in time, which the terminal speed term prices heavily)
    assert bc["target_error_mm"] < 0.25 * hold["target_error_mm"], (bc, hold)

    # the teacher's labels invert exactly the map the training stack applies
    stack = policy.spec.make_env(target=target)
    _, info = stack.reset(seed=0)
    a = np.array([0.3, -0.9, 0.0, 1.0], np.float32)
    g = stack.unwrapped.gravity_compensation(info["q0"])
    low, high = policy.spec.agent_box(stack)
    np.testing.assert_array_equal(low, np.full(4, -15.0))
    np.testing.assert_array_equal(high, np.full(4, 15.0))
    np.testing.assert_allclose(stack.step(a)[4]["torque"], unscale_action(a, low, high) + g, atol=1e-5)
    np.testing.assert_allclose(action_label(unscale_action(a, low, high) + g, g, low, high), a, atol=1e-6)
    with pytest.raises(ValueError, match="n_targets"):
        Teacher(policy.spec, 0, np.random.default_rng(0))


def test_teacher_augmented_labels_are_its_feedback_law():
    """Teacher.rollouts(augment=M): each visited state is followed by M copies with (q, q̇) moved and the rest
    of the observation kept, each labelled with ū_j + L_j (x − x̄_j) of the plan (recomputed here from the
    plan's arrays, clipped to the actuators, relative to g(q) of the moved q); augment=0 gives no copies."""
    from train.guided import Teacher, action_label

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    teacher = Teacher(spec, 1, np.random.default_rng(3), workers=0)
    u = teacher.env.unwrapped
    sq, sqd = u.obs_slices["qpos"], u.obs_slices["qvel"]
    plain, lab0, cost0 = teacher.rollouts(None, 1, np.random.default_rng(5), 0.0)
    obs, lab, cost = teacher.rollouts(None, 1, np.random.default_rng(5), 0.0, augment=2, augment_std=(0.05, 0.5))
    n = len(plain)
    assert n == 80 and obs.shape == (3 * n, plain.shape[1]) and lab.shape == (3 * n, 4)
    # the teacher acts on the visited states only: its path and labels there are the plain rollout's
    np.testing.assert_array_equal(obs[::3], plain)
    np.testing.assert_array_equal(lab[::3], lab0)
    assert cost == cost0
    plan, lo, hi = teacher.plans[0], u.model.actuator_ctrlrange[:, 0], u.model.actuator_ctrlrange[:, 1]
    rest = np.ones(plain.shape[1], bool)
    rest[sq] = rest[sqd] = False
    for j in range(0, n, 7):
        for c in (1, 2):
            o = obs[3 * j + c]
            np.testing.assert_array_equal(o[rest], plain[j][rest])  # target and phase kept
            x = np.concatenate([o[sq], o[sqd]])
            torque = np.clip(plan.us[j] + plan.K[j] @ (x - plan.xs[j]), lo, hi)
            np.testing.assert_allclose(lab[3 * j + c], action_label(torque, teacher._g(o), teacher.low, teacher.high),
                                       atol=1e-12)
    offsets = np.abs(np.concatenate([obs[1::3, sq], obs[2::3, sq]]) - np.concatenate([plain[:, sq]] * 2))
    assert 0.0 < offsets.max() < 5 * 0.05 and np.median(offsets) < 0.05
    with pytest.raises(ValueError, match="augment"):
        teacher.rollouts(None, 1, np.random.default_rng(5), 0.0, augment=-1)


def test_select_by_validation_targets(trained, tmp_path):
    """train/select.py: candidates in step order (numeric), the choice is copied with its sidecar and loads."""
    import shutil

    from train.select import candidates, main, validation_targets

    run, _ = trained
    work = tmp_path / "run"
    shutil.copytree(run, work)
    (work / "checkpoints").mkdir(exist_ok=True)
    for n in (1000, 200):
        shutil.copyfile(work / "agent.zip", work / "checkpoints" / f"agent_{n}_steps.zip")
    names = [str(p.relative_to(work)) for p in candidates(work)]
    assert names == ["checkpoints/agent_200_steps.zip", "checkpoints/agent_1000_steps.zip", "agent.zip"]
    choice = main([str(work), "--n-targets", "2"])
    assert choice["selected"] == "checkpoints/agent_200_steps.zip"  # identical copies: the first is kept
    policy = SB3Policy.load(work / "agent_selected.zip")
    assert policy.spec == RLEnvSpec.load(work / "agent.zip")
    box = np.array([[0.40, 0.60], [-0.35, 0.35], [0.10, 0.40]])
    for t in validation_targets(5, 0):
        assert np.all((box[:, 0] <= t) & (t <= box[:, 1]))
    np.testing.assert_array_equal(validation_targets(3, 7), validation_targets(3, 7))
    with pytest.raises(ValueError, match="n_targets"):
        validation_targets(0, 0)
    saved = json.loads((work / "selection.json").read_text())
    assert saved["validation_trials"] == 3 and len(saved["candidates"]) == 3
    for c in saved["candidates"]:  # per-episode costs kept, and they are what the mean was taken over
        assert len(c["validation_costs"]) == 2 * 3
        assert abs(np.mean(c["validation_costs"]) - c["validation_mean_cost"]) <= 0.01
    from train.select import validation_episodes

    small, large = validation_episodes(2, 3, 9), validation_episodes(5, 3, 9)  # the larger set extends the smaller
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(small, large[:6]))


def test_select_scores_noisy_trials_with_fixed_seeds(trained):
    """train.select's validation episodes: ``--trials`` seeded noisy episodes per held-out target, the same for
    every candidate; a noisy trial differs from the noise-free episode and repeats exactly with its seed."""
    from train.select import validation_episodes, validation_targets
    from wam_ofc_gym.rollout import trial_perturbations

    eps = validation_episodes(4, 3, 123)
    assert len(eps) == 12 and len({s for _, s in eps}) == 12
    for i in range(4):  # three trials per target, targets in validation_targets' order
        np.testing.assert_array_equal(eps[3 * i][0], validation_targets(4, 123)[i])
        assert all(np.array_equal(eps[3 * i][0], eps[3 * i + j][0]) for j in (1, 2))
    assert [s for _, s in validation_episodes(4, 3, 123)] == [s for _, s in eps]
    assert [s for _, s in validation_episodes(2, 0, 123)] == [0, 0]
    with pytest.raises(ValueError, match="trials"):
        validation_episodes(4, -1, 123)
    run, _ = trained
    policy = SB3Policy.load(run / "agent.zip")
    env = policy.make_env()
    target, seed = eps[0]
    noise = trial_perturbations(4)
    noisy = run_episode(env, policy, target, seed, noise)
    assert run_episode(env, policy, target, seed, noise) == noisy
    assert noisy["total_cost"] != run_episode(env, policy, target, seed)["total_cost"]



def test_guided_rejects_an_unknown_target_design(tmp_path):
    """--target-design outside wam_ofc_gym.tasks.TARGET_DESIGNS is a ValueError naming the argument, before any
    run directory or plan is made."""
    from train.guided import main

    with pytest.raises(ValueError, match=r"target_design must be one of \['sobol', 'uniform'\], got 'grid'"):
        main(["--target-design", "grid", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_guided_rejects_a_gae_lambda_outside_0_1(tmp_path):
    """--finetune-gae-lambda outside [0, 1] is a ValueError naming the argument and the range, before any run
    directory or plan is made."""
    from train.guided import main

    with pytest.raises(ValueError, match=r"finetune_gae_lambda must be a finite number in \[0, 1\], got 1.5"):
        main(["--finetune-gae-lambda", "1.5", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_guided_rejects_a_negative_kl_coef(tmp_path):
    """--finetune-kl-coef below 0 is a ValueError naming the argument, before any run directory or plan is made."""
    from train.guided import main

    with pytest.raises(ValueError, match=r"finetune_kl_coef must be a finite number >= 0, got -0.1"):
        main(["--finetune-kl-coef", "-0.1", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_ppo_rejects_a_gae_lambda_outside_0_1_and_passes_one_inside(tmp_path):
    """train.ppo's --gae-lambda outside [0, 1] is a ValueError naming the argument and the range, before any run
    directory is made; one inside reaches SB3's PPO and the run's args.json."""
    from train.ppo import main

    for bad in ("1.5", "-0.1"):
        with pytest.raises(ValueError, match=r"gae_lambda must be a finite number in \[0, 1\], got " + bad):
            main(["--gae-lambda", bad, "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []
    model, run, _ = main(["--gae-lambda", "1.0", "--total-timesteps", "0", "--n-envs", "2", "--run-dir", str(tmp_path),
                          "--no-progress-bar", "--no-time-features"])
    assert model.gae_lambda == 1.0
    assert json.loads((run / "args.json").read_text())["algo"]["gae_lambda"] == 1.0
    assert type(model.policy.features_extractor).__name__ == "FlattenExtractor"  # --no-time-features


def test_ppo_learning_rate_flags_are_checked_and_give_a_linear_schedule(tmp_path):
    """train.ppo's --learning-rate <= 0 or not finite, --lr-final < 0 or not finite, and --log-std-init outside [-10, 2] are ValueErrors naming the
    argument, before any run directory is made; --log-std-init reaches the policy; --lr-final gives SB3 a schedule that starts at --learning-rate (or hyperparams.yml's) and falls
    linearly to --lr-final (default 0) at the end of --total-timesteps."""
    from train.ppo import main

    for flag, bad, name in (("--learning-rate", "0", "learning_rate must be a finite number > 0"),
                            ("--learning-rate", "inf", "learning_rate must be a finite number > 0"),
                            ("--lr-final", "-1e-4", "lr_final must be a finite number >= 0"),
                            ("--lr-final", "nan", "lr_final must be a finite number >= 0"),
                            ("--log-std-init", "3", r"log_std_init must be in \[-10, 2\]"),
                            ("--bound-coef", "-1", "bound_coef must be a finite number >= 0")):
        with pytest.raises(ValueError, match=name + ", got"):
            main([f"{flag}={bad}", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []
    model, _, _ = main(["--lr-final", "1e-5", "--log-std-init", "-2.5", "--total-timesteps", "0", "--n-envs", "2",
                        "--run-dir", str(tmp_path), "--no-progress-bar", "--no-time-features"])
    assert model.policy.log_std.detach().numpy().tolist() == [-2.5] * 4  # one per joint of WamReach4-v0
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)  # hyperparams.yml's, at the start (progress remaining 1)
    assert model.lr_schedule(0.5) == pytest.approx(0.5 * (3e-4 + 1e-5))
    assert model.lr_schedule(0.0) == pytest.approx(1e-5)
    model, _, _ = main(["--learning-rate", "1e-3", "--total-timesteps", "0", "--n-envs", "2", "--run-dir",
                        str(tmp_path / "default"), "--no-progress-bar", "--no-time-features"])
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.0) == 0.0  # annealed to 0 by default
    model, _, _ = main(["--learning-rate", "1e-3", "--lr-final", "1e-3", "--total-timesteps", "0", "--n-envs", "2",
                        "--run-dir", str(tmp_path / "constant"), "--no-progress-bar", "--no-time-features"])
    assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == pytest.approx(1e-3)


def test_ppo_time_features_reach_the_policy_and_the_safe_loader(tmp_path):
    """train.ppo's default --time-features gives the policy TimeToGoFeatures (the env's phase slot and horizon, 1.6 s), and
    the saved agent loads with SB3Policy.load's safe loader and acts as the trained model does."""
    from train.ppo import main
    from wam_ofc_gym.policies.features import TimeToGoFeatures
    from wam_ofc_gym.policies.sb3 import SB3Policy

    model, run, _ = main(["--total-timesteps", "0", "--n-envs", "2", "--run-dir", str(tmp_path),
                          "--no-progress-bar"])
    fx = model.policy.features_extractor
    assert isinstance(fx, TimeToGoFeatures) and fx.features_dim == model.observation_space.shape[0] + 5
    loaded = SB3Policy.load(run / "agent.zip")
    assert isinstance(loaded.model.policy.features_extractor, TimeToGoFeatures)
    obs = np.random.default_rng(0).normal(size=(4, model.observation_space.shape[0]))
    obs[:, fx.phase_index] = [0.0, 0.5, 0.9, 1.0]
    np.testing.assert_array_equal(loaded.model.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_ppo_trains_without_shaping_by_default_and_takes_the_flag(tmp_path):
    """train.ppo's default --shaping is "none" (not hyperparams.yml's "position", which train.guided keeps): the
    saved spec and the training reward carry no potential; --shaping position restores it; an unknown value is a
    ValueError naming the argument and the allowed values."""
    from train.ppo import main

    common = ["--total-timesteps", "0", "--n-envs", "2", "--no-progress-bar", "--no-time-features"]
    assert load_hyperparams(TrainArgs.hyperparams, "WamReach4-v0", "ppo")["env"]["shaping"] == "position"
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "default")])
    spec = SB3Policy.load(run / "agent.zip").spec
    assert spec.shaping == "none"
    assert json.loads((run / "args.json").read_text())["env"]["shaping"] == "none"
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "position"), "--shaping", "position"])
    shaped = SB3Policy.load(run / "agent.zip").spec
    assert shaped.shaping == "position"
    for s, has_bonus in ((spec, False), (shaped, True)):  # the training reward of each spec
        env = s.make_env(scale_reward=True, target="center")
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.ones(4))  # the box's edge: the arm moves, so the potential changes
        assert ("reward_shaping" in info) == has_bonus
        if has_bonus:
            assert info["reward_shaping"] != 0.0
    with pytest.raises(ValueError, match="shaping must be one of"):
        main(common + ["--run-dir", str(tmp_path / "bad"), "--shaping", "velocity"])


def test_ppo_from_scratch_takes_a_per_joint_box_by_default_on_the_4dof_arm(tmp_path):
    """train.ppo's default --torque-limit on WamReach4-v0 is SCRATCH_TORQUE_LIMIT's per-joint box (not
    hyperparams.yml's 15 N m, which train.guided keeps): the spec and args.json carry it (the box it makes is
    test_per_joint_torque_limit_sizes_each_joints_box's); --torque-limit 15 restores the one number; WamReach7-v0,
    without an entry, keeps hyperparams.yml's box; a box with the wrong number of joints is a ValueError naming the
    argument."""
    from train.ppo import SCRATCH_TORQUE_LIMIT, main

    common = ["--total-timesteps", "0", "--n-envs", "2", "--no-progress-bar", "--no-time-features"]
    assert SCRATCH_TORQUE_LIMIT["WamReach4-v0"] == [6.0, 12.0, 6.0, 12.0]
    assert load_hyperparams(TrainArgs.hyperparams, "WamReach4-v0", "ppo")["env"]["torque_limit"] == 15.0
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "default")])
    policy = SB3Policy.load(run / "agent.zip")
    assert policy.spec.torque_limit == [6.0, 12.0, 6.0, 12.0]
    assert json.loads((run / "args.json").read_text())["env"]["torque_limit"] == [6.0, 12.0, 6.0, 12.0]
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "15"), "--torque-limit", "15"])
    assert SB3Policy.load(run / "agent.zip").spec.torque_limit == 15.0
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "wam7"), "--env-id", "WamReach7-v0"])
    assert SB3Policy.load(run / "agent.zip").spec.torque_limit == 25.0
    with pytest.raises(ValueError, match="torque_limit has 3 per-joint values but the env has 4 joints"):
        main(common + ["--run-dir", str(tmp_path / "bad"), "--torque-limit", "6", "12", "6"])


def test_hand_features_flag_reaches_the_saved_agent(tmp_path):
    """train.ppo --hand-features: the saved agent's features extractor computes the hand's offset (3 inputs more
    than the time-to-go features), args.json records the flag, and the safe loader's agent acts like SB3's own
    load; with --no-time-features it is a ValueError naming both flags, before any run directory is made."""
    from train.ppo import main

    common = ["--total-timesteps", "0", "--n-envs", "2", "--no-progress-bar"]
    _, run, _ = main(common + ["--run-dir", str(tmp_path / "hand"), "--hand-features"])
    policy, trusted = SB3Policy.load(run / "agent.zip"), SB3Policy.load(run / "agent.zip", trusted=True)
    fx = policy.model.policy.features_extractor
    assert fx.hand is not None and fx.features_dim == 12 + 5 + 3
    assert json.loads((run / "args.json").read_text())["args"]["hand_features"] is True
    obs, _ = policy.make_env().reset(seed=0)
    np.testing.assert_array_equal(policy.model.predict(obs, deterministic=True)[0],
                                  trusted.model.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="hand_features needs time_features"):
        main(common + ["--run-dir", str(tmp_path / "bad"), "--hand-features", "--no-time-features"])
    assert not (tmp_path / "bad").exists()


def test_shaping_anneal_sets_the_weight_at_each_rollout_and_checks_its_arguments(tmp_path):
    """--shaping-anneal F: at each rollout's start the training env's shaping weight is max(0, 1 - t / (F T)), t
    the decisions so far of T; outside [0, 1], or above 0 without a shaping, it is a ValueError naming the argument,
    before any run directory is made."""
    from train.ppo import main

    common = ["--n-envs", "2", "--n-steps", "512", "--batch-size", "512", "--total-timesteps", "4096",
              "--no-progress-bar", "--no-time-features", "--checkpoint-freq", "0", "--eval-freq", "100000"]
    for bad, match in ((["--shaping", "position", "--shaping-anneal", "1.5"], r"shaping_anneal must be a finite number in \[0, 1\]"),
                       (["--shaping-anneal", "0.5"], "needs a shaping to anneal")):
        with pytest.raises(ValueError, match=match):
            main(common + bad + ["--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []
    for frac, last in ((0.5, 0.0), (1.0, 0.25)):  # rollouts of 1024 decisions start at 0, 1024, 2048 and 3072
        model, run, _ = main(common + ["--shaping", "position", "--shaping-anneal", str(frac),
                                       "--run-dir", str(tmp_path / str(frac))])
        assert model.get_env().shaping_weight == pytest.approx(last)
        assert json.loads((run / "args.json").read_text())["args"]["shaping_anneal"] == frac


def test_sobol_target_set_fills_the_box_better_than_independent_draws():
    """target_set: seeded (same rng seed, same targets), inside RANDOM_TARGET_BOX, "uniform" is exactly
    random_positions, and for 64 targets the Sobol set leaves the box's points nearer to a target than independent
    draws do: over 8 seeds each, the mean 95th-percentile and largest nearest-target distances over 4000 points of
    the box are smaller (about 74 vs 91 mm and 113 vs 152 mm). Bad arguments are ValueErrors naming them."""
    from wam_ofc_gym.tasks import RANDOM_TARGET_BOX, random_positions, target_set

    lo, hi = RANDOM_TARGET_BOX[:, 0], RANDOM_TARGET_BOX[:, 1]
    a = target_set(64, np.random.default_rng(7))
    np.testing.assert_array_equal(a, target_set(64, np.random.default_rng(7)))
    assert a.shape == (64, 3) and np.all(a >= lo) and np.all(a <= hi)
    assert not np.array_equal(a, target_set(64, np.random.default_rng(8)))
    np.testing.assert_array_equal(target_set(5, np.random.default_rng(7), "uniform"),
                                  random_positions(5, np.random.default_rng(7)))
    probe = np.random.default_rng(0).uniform(lo, hi, (4000, 3))

    def fill(t):
        d = np.linalg.norm(probe[:, None] - t[None], axis=-1).min(axis=1)
        return np.percentile(d, 95), d.max()

    sobol = np.mean([fill(target_set(64, np.random.default_rng(s))) for s in range(8)], axis=0)
    iid = np.mean([fill(target_set(64, np.random.default_rng(s), "uniform")) for s in range(8)], axis=0)
    assert np.all(sobol < 0.9 * iid), (sobol, iid)
    with pytest.raises(ValueError, match="design must be one of"):
        target_set(4, np.random.default_rng(0), "grid")
    with pytest.raises(ValueError, match="n_targets"):
        target_set(0, np.random.default_rng(0))


def test_target_set_margin_widens_the_box_with_the_same_draws(tmp_path):
    """target_set(margin=m): the same draws (Sobol points, or independent ones) scaled to the box widened by m on
    every side, so some targets lie beyond the box's faces and none beyond the wider box's; margin 0 is the box
    bit for bit. A bad margin is an error naming it, and train.guided refuses --target-margin outside [0, 0.1]
    before it makes a run directory."""
    from train.guided import main as guided_main
    from wam_ofc_gym.tasks import RANDOM_TARGET_BOX, target_set

    lo, hi = RANDOM_TARGET_BOX[:, 0], RANDOM_TARGET_BOX[:, 1]
    m = 0.025
    for design in ("sobol", "uniform"):
        a = target_set(64, np.random.default_rng(3), design)
        np.testing.assert_array_equal(a, target_set(64, np.random.default_rng(3), design, 0.0))
        b = target_set(64, np.random.default_rng(3), design, m)
        np.testing.assert_allclose((b - (lo - m)) / (hi - lo + 2 * m), (a - lo) / (hi - lo), atol=1e-12)
        assert np.all(b >= lo - m) and np.all(b <= hi + m)
        assert np.any((b < lo) | (b > hi)), design
    for bad, err in ((-0.01, ValueError), (0.2, ValueError), (float("nan"), ValueError), ("0.1", TypeError)):
        with pytest.raises(err, match="margin"):
            target_set(8, np.random.default_rng(0), "sobol", bad)
    with pytest.raises(ValueError, match="target_margin"):
        guided_main(["--target-margin", "0.2", "--run-dir", str(tmp_path), "--exp-name", "bad"])
    assert not any(tmp_path.iterdir())


def test_guided_defaults_per_env_hand_and_margin():
    """train.guided's unset --hand-features / --target-margin: on for the 4-DoF arm (25 mm), off for the 7-DoF arm;
    the hand is off without the time features; with --init-from the source network's features decide the hand
    (a shipped agent without it, one with it, an ensemble) and the margin is 0; explicit flags win."""
    from train.guided import Args, resolve_env_defaults

    def resolved(*argv):
        a = resolve_env_defaults(parse_args(Args, list(argv)))
        return a.hand_features, a.target_margin

    agents = Path(__file__).resolve().parents[1] / "agents"
    assert resolved() == (True, 0.025)
    assert resolved("--env-id", "WamReach7-v0") == (False, 0.0)
    assert resolved("--no-time-features") == (False, 0.025)
    assert resolved("--init-from", str(agents / "guided_wam4_s1.zip")) == (False, 0.0)
    assert resolved("--init-from", str(agents / "guidedhand_wam4_s1.zip")) == (True, 0.0)
    assert resolved("--init-from", str(agents / "ensemble_wam4_s1.zip")) == (False, 0.0)
    assert resolved("--no-hand-features", "--target-margin", "0") == (False, 0.0)
    assert resolved("--env-id", "WamReach7-v0", "--hand-features", "--target-margin", "0.01") == (True, 0.01)


def test_train_env_trial_noise_native_equals_dummy_and_perturbs_the_start():
    """make_train_env(trial_noise=True): the native vector env and SB3's DummyVecEnv draw the same trial noise
    (same observations, rewards for the same seed and actions), the start posture is off q0 by the trial's
    ~5 mrad, and without it every arm starts exactly at q0; resolve() takes --trial-noise over the yml (False)."""
    from train.common import TrainArgs, make_train_env, resolve
    from wam_ofc_gym.envs.perturbation import TRIAL_QPOS_NOISE_STD
    from wam_ofc_gym.wrappers import RLEnvSpec

    spec = RLEnvSpec("WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0, algo="ppo",
                     shaping="position", reward_scale=1e-3, env_kwargs={"target": "random"})
    n = 4
    native, dummy = (make_train_env(spec, n, 3, v, trial_noise=True) for v in ("native", "dummy"))
    plain = make_train_env(spec, n, 3, "native")
    o_n, o_d, o_p = native.reset(), dummy.reset(), plain.reset()
    np.testing.assert_array_equal(o_n, o_d)
    single = spec.make_env().unwrapped
    sq, start = single.obs_slices["qpos"], single.init_qpos
    np.testing.assert_array_equal(o_p[:, sq], np.tile(start, (n, 1)).astype(o_p.dtype))
    offsets = o_n[:, sq] - start
    assert 0.3 * TRIAL_QPOS_NOISE_STD < np.std(offsets) < 3 * TRIAL_QPOS_NOISE_STD, offsets
    a = np.random.default_rng(0).uniform(-1, 1, (n, 4)).astype(np.float32)
    (s_n, r_n, _, _), (s_d, r_d, _, _) = native.step(a), dummy.step(a)
    np.testing.assert_array_equal(s_n, s_d)
    np.testing.assert_array_equal(r_n, r_d)
    for v in (native, dummy, plain):
        v.close()
    assert resolve(TrainArgs(), {"env": {}, "total_timesteps": 1})["trial_noise"] is False
    assert resolve(TrainArgs(trial_noise=True), {"env": {"trial_noise": False}, "total_timesteps": 1})["trial_noise"]


def test_ship_takes_the_imitation_time_of_an_init_from_run_from_its_source(tmp_path):
    """train.ship.imitation_wall_time: a run's own imitation time; for an ``--init-from`` run (whose own
    ``wall_time_s`` is the loading only) the recorded source time, else the source run's ``pretrain.json``,
    else None."""
    from train.ship import imitation_wall_time

    assert imitation_wall_time({"wall_time_s": 1700.0}) == 1700.0
    src = tmp_path / "src"
    src.mkdir()
    (src / "pretrain.json").write_text(json.dumps({"wall_time_s": 1675.5}))
    init = str(src / "agent_init.zip")
    assert imitation_wall_time({"wall_time_s": 0.1, "init_from": init, "imitation_wall_time_s": 1600.0}) == 1600.0
    assert imitation_wall_time({"wall_time_s": 0.1, "init_from": init}) == 1675.5
    assert imitation_wall_time({"wall_time_s": 0.1, "init_from": str(tmp_path / "gone" / "agent_init.zip")}) is None
    # a shipped agent (an ensemble) as the source: its record's imitation time, which sums its members'
    (src / "ens.train.json").write_text(json.dumps({"pretrain_wall_time_s": 5124.0, "plan_time_s": 1080.0}))
    assert imitation_wall_time({"wall_time_s": 0.1, "init_from": str(src / "ens.zip")}) == 5124.0
    assert imitation_wall_time({"wall_time_s": 0.1, "init_from": str(tmp_path / "other.zip")}) is None


def test_hard_targets_are_where_the_student_fails():
    """train.guided._add_hard_targets: the student is scored on fresh training-box targets (one perturbed episode
    each, Teacher.student_costs: the same seeds give the same costs), the costliest join the teacher's set with
    their own plans, which then reach them far more cheaply than the student did; rollouts(first=...) runs only
    the added targets; adding past the teacher's reserve is a ValueError naming the argument."""
    from train.guided import Teacher, _add_hard_targets
    from wam_ofc_gym.tasks import RANDOM_TARGET_BOX, random_positions

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    teacher = Teacher(spec, 1, np.random.default_rng(3), workers=0, reserve=2)

    def hold(obs):  # the agent's zero action: hold against gravity, a student that never reaches
        return np.zeros(4)

    record = _add_hard_targets(teacher, hold, 2, 5, np.random.default_rng(11))
    rng = np.random.default_rng(11)  # the same draws, scored again
    cand = random_positions(5, rng)
    costs = teacher.student_costs(hold, cand, [int(s) for s in rng.integers(2**31, size=5)])
    worst = np.argsort(costs)[::-1][:2]
    assert record["hard_added"] == 2 and record["hard_added_costs"] == [round(float(c), 1) for c in costs[worst]]
    assert teacher.targets.shape == (3, 3) and len(teacher.plans) == len(teacher.plan_costs) == 3
    np.testing.assert_array_equal(teacher.targets[1:], cand[worst])
    assert np.all((cand >= RANDOM_TARGET_BOX[:, 0]) & (cand <= RANDOM_TARGET_BOX[:, 1]))
    obs, lab, cost = teacher.rollouts(None, 1, np.random.default_rng(5), 0.0, first=1)
    assert obs.shape[0] == lab.shape[0] == 2 * 80
    assert cost < 0.2 * costs[worst].mean(), (cost, costs[worst])  # the teacher's plans reach the added targets
    assert max(record["hard_plan_costs"]) < 0.2 * min(record["hard_added_costs"])
    with pytest.raises(ValueError, match="targets: the teacher has room for 0 more"):
        teacher.add_targets(cand[:1])


def test_teacher_guard_replaces_or_drops_plans_that_fail_in_execution():
    """Teacher's guard executes every plan at plan time (noisy trials through the agent's box): a sound plan
    passes (nothing recorded); a plan whose feedback is reversed (u = ū − L (x − x̄), which the trial noise drives
    unstable, as a 7-DoF teacher plan did) is replaced by its other solve, or its target dropped when that one
    fails too or is a poor optimum (over REPLAN_RATIO x the batch's median plan cost); a box that clips the plans'
    torques drops the target at plan time; the guard draws nothing from the run's generator."""
    import dataclasses

    from train.teacher import GUARD_RATIO, GUARD_TRIALS, REPLAN_RATIO, Teacher
    from wam_ofc_gym.library import install_plan
    from wam_ofc_gym.tasks import target_set

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    teacher = Teacher(spec, 1, np.random.default_rng(3), workers=0)
    good = teacher.plans[0]
    assert teacher.guarded == [] and teacher.targets.shape == (1, 3)
    trials = np.repeat(teacher.targets, GUARD_TRIALS, axis=0)
    assert np.mean(teacher.teacher_costs(trials, teacher._guard_seeds(0))) < 1.1 * good.cost
    reversed_ = dataclasses.replace(good, K=-good.K)
    # the sound feedback with a cost over REPLAN_RATIO x the batch's median (reversed_'s, good.cost): a poor optimum
    poor = dataclasses.replace(good, cost=1.01 * REPLAN_RATIO * good.cost)
    for other, action in ((good, "replaced"), (reversed_, "dropped"), (poor, "dropped")):
        plans = [reversed_]
        install_plan(teacher.policy, reversed_)
        keep = teacher._guard_batch(teacher.targets, plans, 0, {0: other}, {})
        rec = teacher.guarded[-1]
        assert rec["action"] == action and keep.tolist() == [action == "replaced"]
        assert rec["executed"] > 100 * GUARD_RATIO * good.cost, rec
        assert plans[0] is (good if action == "replaced" else reversed_)
        assert (rec["other_executed"] <= GUARD_RATIO * good.cost) == (other is not reversed_)
    assert len(teacher.guarded) == 3

    rng = np.random.default_rng(3)
    tight = Teacher(dataclasses.replace(spec, torque_limit=3.0), 1, rng, workers=0)  # ILQG's plans need ~11 N m
    assert tight.targets.shape == (0, 3) and tight.plans == [] and tight.plan_costs == []
    (rec,) = tight.guarded
    assert rec["action"] == "dropped" and rec["plan_cost"] == round(good.cost, 2), rec
    assert rec["executed"] > 10 * GUARD_RATIO * good.cost
    assert rec["other_executed"] > 10 * GUARD_RATIO * rec["other_plan_cost"]
    ref = np.random.default_rng(3)
    target_set(1, ref, "sobol")
    assert rng.random() == ref.random()


def test_teacher_drops_a_target_whose_replan_is_still_a_poor_optimum():
    """Teacher.add_targets with refine: a plan over REPLAN_RATIO x the batch's median is solved again (for the
    4-DoF teacher's coarse-to-fine plans, on the plan grid); the cheaper solve is kept when it is within the
    ratio, and the target dropped (recorded, ``dropped``) when both solves are poor optima. The plans are
    stand-ins of one solved plan with other costs (``_plan_batch`` replaced), so no solve runs; the real case is
    test_teacher_replans_a_poor_coarse_to_fine_optimum_on_the_plan_grid."""
    import dataclasses

    from train.teacher import REPLAN_RATIO, Teacher
    from wam_ofc_gym.tasks import Target

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    teacher = Teacher(spec, 1, np.random.default_rng(3), workers=0, guard=False, reserve=6)
    good = teacher.plans[0]
    c = good.cost
    targets = teacher.targets[0] + np.array([[0.0, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, -0.02, 0.0]])

    def stand_ins(direct: float):
        def batch(ts, policy=None, tag=""):
            costs = [direct] if tag.startswith("fine") else [c, c, 10 * c]
            return [dataclasses.replace(good, target=Target(pos=np.array(t)), cost=k) for t, k in zip(ts, costs)]
        return batch

    for direct, kept in ((1.5 * c, True), (1.01 * REPLAN_RATIO * c, False)):
        before = len(teacher.targets)
        teacher._plan_batch = stand_ins(direct)
        teacher.add_targets(targets)
        rec = teacher.replanned[-1]
        assert rec["refined_cost"] == round(10 * c, 2) and rec["resolved_cost"] == round(direct, 2)
        assert rec["resolve"] == "fine"  # the 4-DoF teacher's plans are coarse-to-fine
        assert rec["dropped"] is (not kept)
        assert len(teacher.targets) == before + (3 if kept else 2)
        assert teacher.plan_costs[-1] == (direct if kept else c)
        assert max(teacher.plan_costs) <= REPLAN_RATIO * c


def test_teacher_replans_a_poor_coarse_to_fine_optimum_on_the_plan_grid():
    """A target where the 4-DoF teacher's coarse-to-fine plan, refined, is a poor optimum (about 3500, against
    about 83 from the plan grid: the seed-1 teacher target 12 of --target-margin 0.025; the direct solve on the
    stiction model stalls at about 1200 there): ILQG's re-solve on the plan grid, refined, gets it back within
    REPLAN_RATIO of the batch's median, so it is kept and the target stays."""
    from train.teacher import REPLAN_RATIO, Teacher

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    teacher = Teacher(spec, 1, np.random.default_rng(3), workers=0, guard=False, reserve=3)
    hard = [0.41910109, -0.01379927, 0.18437503]
    teacher.add_targets(np.array([teacher.targets[0] + [0.0, 0.03, 0.0], teacher.targets[0] - [0.0, 0.03, 0.0], hard]))
    (rec,) = teacher.replanned  # the median is one of the two ordinary targets' plans
    assert rec["target"] == 3 and rec["resolve"] == "fine" and not rec["dropped"], rec
    median = np.median(teacher.plan_costs[1:3] + [rec["refined_cost"]])
    assert rec["refined_cost"] > 10 * REPLAN_RATIO * median, rec
    assert len(teacher.targets) == 4 and round(teacher.plan_costs[-1], 2) == rec["resolved_cost"] < 1.2 * median


def test_bc_scale_is_each_joints_label_std_with_a_floor():
    """--bc-normalize's per-joint scale: the std of each joint's labels, and BC_SCALE_FLOOR for a joint whose labels
    hardly vary (so its weight 1 / s^2 stays bounded)."""
    from train.imitation import BC_SCALE_FLOOR, bc_scale

    rng = np.random.default_rng(0)
    labels = np.column_stack([rng.normal(0, 0.3, 20000), rng.normal(0.5, 0.05, 20000), np.full(20000, 0.2)])
    s = bc_scale(labels)
    np.testing.assert_allclose(s[:2], [0.3, 0.05], rtol=0.03)
    assert s[2] == BC_SCALE_FLOOR


def test_guided_rejects_negative_hard_targets(tmp_path):
    """--hard-targets < 0, or fewer --hard-candidates than --hard-targets, is a ValueError naming both, before any
    run directory or plan is made."""
    from train.guided import main

    with pytest.raises(ValueError, match="hard_targets must be >= 0 and hard_candidates >= max"):
        main(["--hard-targets", "-1", "--run-dir", str(tmp_path)])
    with pytest.raises(ValueError, match="hard_candidates"):
        main(["--hard-targets", "9", "--hard-candidates", "8", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_guided_env_defaults_per_arm(tmp_path):
    """Unset --total-timesteps / --augment take the arm's entry of ENV_DEFAULTS (4-DoF: PPO 1.2 M decisions, no
    augmentation; 7-DoF: the imitation alone with 2 augmented labels); given values win; a negative one is a
    ValueError naming it, before any run directory is made."""
    from train.guided import ENV_DEFAULTS, Args, main, resolve_env_defaults

    four = resolve_env_defaults(parse_args(Args, []))
    assert (four.total_timesteps, four.augment) == (1200000, 0)
    seven = resolve_env_defaults(parse_args(Args, ["--env-id", "WamReach7-v0"]))
    assert (seven.total_timesteps, seven.augment) == (0, 2)
    assert {k: getattr(seven, k) for k in ENV_DEFAULTS["WamReach7-v0"]} == ENV_DEFAULTS["WamReach7-v0"]
    assert four.bc_normalize is False and resolve_env_defaults(parse_args(Args, ["--bc-normalize"])).bc_normalize
    given = resolve_env_defaults(parse_args(Args, ["--env-id", "WamReach7-v0", "--total-timesteps", "5", "--augment", "0"]))
    assert (given.total_timesteps, given.augment) == (5, 0)
    with pytest.raises(ValueError, match="augment must be >= 0"):
        main(["--augment", "-1", "--run-dir", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []
