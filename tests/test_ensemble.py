"""train/ensemble.py: several PPO agents averaged into one network, exactly, and loaded like any agent."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from stable_baselines3 import PPO  # noqa: E402

from train.common import TrainArgs, train  # noqa: E402
from wam_ofc_gym.policies.sb3 import SB3Policy  # noqa: E402


def _agent(tmp_path, seed: int, net_arch, exp: str = "m", activation=None, hand: bool = False):
    """An untrained PPO agent of WamReach4-v0 with the time-to-go features (with ``hand``: and the hand's offset
    from the target) (train.common.train, 0 decisions)."""
    import gymnasium as gym

    from wam_ofc_gym.policies.features import time_features_kwargs

    torch.set_num_threads(1)
    kwargs = {"net_arch": net_arch, "activation_fn": activation or torch.nn.ReLU,
              **time_features_kwargs(gym.make("WamReach4-v0"), hand=hand)}
    args = TrainArgs(run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9, checkpoint_freq=0, total_timesteps=0,
                     n_envs=2, frame_skip=10, seed=seed, exp_name=exp)
    _, run, _ = train(args, "ppo", PPO, {"n_steps": 64, "batch_size": 64, "policy_kwargs": kwargs})
    return run / "agent.zip"


def _means(policy: SB3Policy, obs: np.ndarray) -> np.ndarray:
    o = torch.as_tensor(obs, dtype=torch.float32)
    with torch.no_grad():
        return policy.model.policy.get_distribution(o).distribution.mean.numpy()


def test_ensemble_mean_action_is_the_members_mean(tmp_path):
    """Two members of different widths: the combined network's mean action equals the members' mean on states
    around the start (the members themselves differ there), its value and log std are member 0's, it stores each
    member once, it loads with the safe loader and drives an episode. A member of another depth joins; one of
    another activation, an ensemble or a SAC agent is refused; an existing --out is kept unless --force."""
    from train.ensemble import main, member_file

    a = _agent(tmp_path, 1, [32, 32], "a")
    b = _agent(tmp_path, 2, [16, 24], "b")
    out = tmp_path / "ens"
    path = main([str(a), str(b), "--out", str(out)])
    ens, pa, pb = SB3Policy.load(path), SB3Policy.load(a), SB3Policy.load(b)
    env = ens.make_env()
    obs0, _ = env.reset(seed=0)
    obs = obs0 + np.random.default_rng(0).normal(0.0, 0.3, size=(128, obs0.size))
    obs[:, ens.layout.slices["phase"]] = np.random.default_rng(1).uniform(0, 1, size=(128, 1))
    ma, mb = _means(pa, obs), _means(pb, obs)
    assert np.abs(ma - mb).max() > 1e-3  # different inits: the check below is not trivially met
    np.testing.assert_allclose(_means(ens, obs), (ma + mb) / 2, atol=1e-5)
    o = torch.as_tensor(obs, dtype=torch.float32)
    with torch.no_grad():
        np.testing.assert_allclose(ens.model.policy.predict_values(o).numpy(), pa.model.policy.predict_values(o).numpy(),
                                   atol=1e-6)
    np.testing.assert_array_equal(ens.model.policy.log_std.detach().numpy(), pa.model.policy.log_std.detach().numpy())
    assert ens.model.policy_kwargs["net_arch"] == {"pi": [], "vf": []}
    assert ens.model.policy_kwargs["features_extractor_kwargs"]["hidden"] == [[32, 32], [16, 24]]

    def n_params(module):
        return sum(t.numel() for t in module.parameters())

    pol_a, pol_b, fx = pa.model.policy, pb.model.policy, ens.model.policy.features_extractor
    # each member's hidden layers once, and member 0's value network: no block stored twice
    assert n_params(fx) == (n_params(pol_a.mlp_extractor.policy_net) + n_params(pol_b.mlp_extractor.policy_net)
                            + n_params(pol_a.mlp_extractor.value_net))
    width = 32 + 24 + 32  # the members' last widths and the value network's
    assert n_params(ens.model.policy) == n_params(fx) + (width * 4 + 4) + (width + 1) + 4  # heads and log std
    from train.evaluate import run_episode

    assert np.isfinite(run_episode(env, ens, "center")["total_cost"])
    record = json.loads((out / "args.json").read_text())
    assert [m["file"] for m in record["members"]] == [str(a), str(b)] and record["args"]["seed"] == 1
    assert json.loads((out / "summary.json").read_text())["members"] == 2

    deep = _agent(tmp_path, 3, [16, 16, 16], "deep")
    ens3 = SB3Policy.load(main([str(a), str(b), str(deep), "--out", str(tmp_path / "ens3")]))
    np.testing.assert_allclose(_means(ens3, obs), (ma + mb + _means(SB3Policy.load(deep), obs)) / 3, atol=1e-5)
    tanh = _agent(tmp_path, 5, [32, 32], "tanh", activation=torch.nn.Tanh)
    with pytest.raises(ValueError, match="member 1's network"):
        main([str(a), str(tanh), "--out", str(tmp_path / "bad")])
    with pytest.raises(ValueError, match="an ensemble is not a member"):
        main([str(a), str(path), "--out", str(tmp_path / "bad")])
    from stable_baselines3 import SAC

    sac_args = TrainArgs(run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9, checkpoint_freq=0,
                         total_timesteps=0, n_envs=1, frame_skip=10, seed=4, exp_name="sac")
    _, sac_run, _ = train(sac_args, "sac", SAC, {"policy_kwargs": {"net_arch": [16, 16]}, "buffer_size": 100})
    with pytest.raises(ValueError, match="sac agent"):
        main([str(sac_run / "agent.zip"), str(a), "--out", str(tmp_path / "bad")])
    assert not (tmp_path / "bad").exists()
    before = path.read_bytes()
    with pytest.raises(SystemExit, match="--force"):
        main([str(b), str(a), "--out", str(out)])
    assert path.read_bytes() == before
    main([str(b), str(a), "--out", str(out), "--force"])
    assert path.read_bytes() != before
    with pytest.raises(ValueError, match="neither agent_selected.zip nor agent_bc.zip"):
        member_file(tmp_path)
    with pytest.raises(ValueError, match="neither a run directory nor an agent .zip"):
        member_file(tmp_path / "missing.zip")


def test_ensemble_of_members_with_the_hand_features(tmp_path):
    """Members with the hand's offset among their features combine into one agent whose mean action is theirs,
    and the safe loader rebuilds it; a member without that feature is refused (its network differs)."""
    from train.ensemble import main

    a = _agent(tmp_path, 1, [16, 16], "ha", hand=True)
    b = _agent(tmp_path, 2, [16, 16], "hb", hand=True)
    ens, pa, pb = SB3Policy.load(main([str(a), str(b), "--out", str(tmp_path / "ens")])), SB3Policy.load(a), SB3Policy.load(b)
    assert ens.model.policy.features_extractor.base.hand is not None
    obs0, _ = ens.make_env().reset(seed=0)
    obs = obs0 + np.random.default_rng(0).normal(0.0, 0.3, size=(64, obs0.size))
    ma, mb = _means(pa, obs), _means(pb, obs)
    assert np.abs(ma - mb).max() > 1e-3
    np.testing.assert_allclose(_means(ens, obs), (ma + mb) / 2, atol=1e-5)
    plain = _agent(tmp_path, 3, [16, 16], "plain")
    with pytest.raises(ValueError, match="member 1's network"):
        main([str(a), str(plain), "--out", str(tmp_path / "bad")])


def test_teacher_seed_shares_the_teacher_and_not_the_episodes(tmp_path):
    """Two guided runs with --teacher-seed 1 and --seed 1 / 5 plan the same teacher targets, but the second draws
    its own DAgger episodes (round 0's teacher rollouts cost otherwise) and its own network init."""
    from train.guided import Args, main

    def run(seed: int):
        args = Args(n_targets=1, dagger_rounds=1, episodes_per_target=2, bc_steps=20, critic_episodes=0,
                    total_timesteps=0, n_envs=2, run_dir=str(tmp_path), progress_bar=False, eval_freq=10**9,
                    checkpoint_freq=0, exp_name="g", seed=seed, teacher_seed=1, workers=0)
        model, _, summary = main(args=args)
        return model, summary["pretrain"]

    m1, p1 = run(1)
    m5, p5 = run(5)
    assert p1["targets"] == p5["targets"] and p1["plan_cost_mean"] == p5["plan_cost_mean"]
    assert p1["dagger"][0]["rollout_mean_cost"] != p5["dagger"][0]["rollout_mean_cost"]
    w1 = m1.policy.action_net.weight.detach().numpy()
    assert not np.array_equal(w1, m5.policy.action_net.weight.detach().numpy())


def test_ensemble_features_refuse_bad_settings():
    """EnsembleFeatures names the bad argument: no members, a zero width, an activation outside the safe list,
    time-feature settings that are not TimeToGoFeatures'."""
    import gymnasium as gym

    from wam_ofc_gym.policies.features import EnsembleFeatures

    space = gym.spaces.Box(-1.0, 1.0, shape=(6,))
    with pytest.raises(ValueError, match="hidden must be a non-empty list"):
        EnsembleFeatures(space, hidden=[], value_hidden=[8])
    with pytest.raises(ValueError, match=r"hidden\[1\] must be"):
        EnsembleFeatures(space, hidden=[[8], [0]], value_hidden=[8])
    with pytest.raises(ValueError, match="value_hidden must be"):
        EnsembleFeatures(space, hidden=[[8]], value_hidden=[])
    with pytest.raises(ValueError, match="activation must be one of"):
        EnsembleFeatures(space, hidden=[[8]], value_hidden=[8], activation="os.system")
    with pytest.raises(ValueError, match="time_features must be None or a dict"):
        EnsembleFeatures(space, hidden=[[8]], value_hidden=[8], time_features={"phase_index": 5, "cmd": "x"})
    fx = EnsembleFeatures(space, hidden=[[8, 3], [5]], value_hidden=[4], activation="Tanh")
    assert fx.features_dim == 3 + 5 + 4 and fx(torch.zeros(2, 6)).shape == (2, 12)


def _weights(path):
    import zipfile

    with zipfile.ZipFile(path) as z, z.open("policy.pth") as f:
        return torch.load(f, weights_only=True)


def test_ppo_fine_tunes_an_ensemble_as_one_network_with_actor_and_critic_apart(tmp_path):
    """train.guided --init-from an ensemble's zip: the run starts from the ensemble (copied in as agent_bc.zip,
    so train.select scores it), refits its critic, and PPO moves the members' layers while the action layer's
    weights on the value features and the value layer's on the members' stay exactly 0 (keep_blocks); the result
    is still an ensemble network the safe loader takes. keep_blocks refuses a plain policy. Unset, the KL penalty
    toward the start is ENSEMBLE_KL_COEF's."""
    from train.ensemble import keep_blocks, main as ensemble
    from train.guided import ENSEMBLE_KL_COEF, Args, main

    a = _agent(tmp_path, 1, [32, 32], "a")
    b = _agent(tmp_path, 2, [16, 24], "b")
    ens = ensemble([str(a), str(b), "--out", str(tmp_path / "ens")])
    _, run, summary = main(args=Args(total_timesteps=64, n_envs=2, run_dir=str(tmp_path), progress_bar=False,
                                     eval_freq=10**9, checkpoint_freq=0, exp_name="ft", init_from=str(ens),
                                     critic_episodes=1, finetune_lr_final=None))
    assert summary["pretrain"]["init_from"] == str(ens) and summary["pretrain"]["critic_mse"] >= 0
    # unset --finetune-kl-coef from an ensemble: the KL penalty toward the ensemble (ENSEMBLE_KL_COEF), recorded
    assert json.loads((run / "args.json").read_text())["args"]["finetune_kl_coef"] == ENSEMBLE_KL_COEF > 0
    w0, w_bc, w1 = _weights(ens), _weights(run / "agent_bc.zip"), _weights(run / "agent.zip")
    assert all(torch.equal(w0[k], w_bc[k]) for k in w0)
    w_init = _weights(run / "agent_init.zip")  # PPO's start: the ensemble's actor, its critic refitted
    assert torch.equal(w_init["action_net.weight"], w0["action_net.weight"])
    assert not torch.equal(w_init["features_extractor.value.0.weight"], w0["features_extractor.value.0.weight"])
    n_value = w0["features_extractor.value.2.weight"].shape[0]
    assert torch.count_nonzero(w1["action_net.weight"][:, -n_value:]) == 0
    assert torch.count_nonzero(w1["value_net.weight"][:, :-n_value]) == 0
    for k in ("features_extractor.members.0.0.weight", "features_extractor.members.1.0.weight", "action_net.weight",
              "features_extractor.value.0.weight"):
        assert not torch.equal(w0[k], w1[k]), k  # PPO (and the critic fit) moved each block
    tuned = SB3Policy.load(run / "agent.zip")
    assert type(tuned.model.policy.features_extractor).__name__ == "EnsembleFeatures"
    with pytest.raises(ValueError, match="keep_blocks takes an ensemble"):
        keep_blocks(SB3Policy.load(a).model.policy)
