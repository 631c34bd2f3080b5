"""The time-to-go features of the guided agents (wam_ofc_gym/policies/features.py): exact values, the safe
loader rebuilds them, bad arguments are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from wam_ofc_gym.policies.features import DEFAULT_TAUS, TimeToGoFeatures, time_features_kwargs  # noqa: E402


def _space(n):
    import gymnasium as gym

    return gym.spaces.Box(-np.inf, np.inf, (n,), np.float64)


def test_features_are_the_observation_then_exp_of_minus_time_to_go_over_tau():
    f = TimeToGoFeatures(_space(3), phase_index=2, duration=1.6, taus=[0.02, 0.32])
    phase = torch.tensor([0.0, 1.0 - 0.02 / 1.6, 1.0 - 0.04 / 1.6, 1.0, 1.2], dtype=torch.float32)
    obs = torch.stack([torch.arange(5.0), -torch.arange(5.0), phase], dim=1)
    out = f(obs)
    assert out.shape == (5, 5) and f.features_dim == 5
    torch.testing.assert_close(out[:, :3], obs, rtol=0, atol=0)  # the observation passes unchanged
    to_go = (1.0 - phase.double()).clamp(min=0) * 1.6
    want = torch.stack([torch.exp(-to_go / 0.02), torch.exp(-to_go / 0.32)], dim=1).float()
    torch.testing.assert_close(out[:, 3:], want, rtol=1e-5, atol=1e-7)
    # one 20 ms decision before the end the fastest feature is 1/e, two before 1/e^2; past the end it stays 1
    assert math.isclose(float(out[1, 3]), math.exp(-1), rel_tol=1e-5)
    assert math.isclose(float(out[2, 3]), math.exp(-2), rel_tol=1e-5)
    assert float(out[3, 3]) == float(out[4, 3]) == 1.0


def test_kwargs_of_the_paper_task():
    import gymnasium as gym

    env = gym.make("WamReach4-v0", frame_skip=10)
    kw = time_features_kwargs(env)
    assert kw["features_extractor_class"] is TimeToGoFeatures
    assert kw["features_extractor_kwargs"] == {"phase_index": 11, "duration": 1.6, "taus": list(DEFAULT_TAUS)}
    env7 = gym.make("WamReach7-v0")
    assert time_features_kwargs(env7)["features_extractor_kwargs"]["phase_index"] == 17


@pytest.mark.parametrize("kwargs,fragment", [
    ({"phase_index": 3}, r"phase_index must be an int in \[0, 2\]"),
    ({"phase_index": True}, "phase_index must be an int"),
    ({"duration": 0.0}, "duration must be a finite number of seconds > 0"),
    ({"duration": float("nan")}, "duration must be"),
    ({"taus": []}, "taus must be a non-empty list"),
    ({"taus": [0.02, -1.0]}, "taus must be"),
    ({"taus": [float("inf")]}, "taus must be"),
])
def test_bad_arguments_name_the_argument(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        TimeToGoFeatures(_space(3), **{"phase_index": 2, "duration": 1.6, **kwargs})


@pytest.mark.parametrize("hand", [False, True])
def test_agent_with_time_features_loads_without_unpickling(tmp_path, hand):
    """SB3 pickles policy_kwargs that hold the extractor class; the safe loader rebuilds it from the dump (with
    the hand's offset too: HandError's nested plain-JSON chain) and acts exactly as SB3's own (pickling) load."""
    from stable_baselines3 import PPO

    from wam_ofc_gym.policies import SB3Policy
    from wam_ofc_gym.wrappers import RLEnvSpec, make_rl_env

    env = make_rl_env("WamReach4-v0", frame_skip=40, monitor=False)
    kw = time_features_kwargs(env, hand=hand)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=16, batch_size=8,
                policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.ReLU, **kw})
    with torch.no_grad():  # make the features matter: large weights on them
        model.policy.mlp_extractor.policy_net[0].weight[:, 12:] = 3.0
    model.save(tmp_path / "tf.zip")
    RLEnvSpec("WamReach4-v0", frame_skip=40, algo="ppo", obs_dim=12, act_dim=4).save(tmp_path / "tf.zip")
    pol, ref = SB3Policy.load(tmp_path / "tf.zip"), SB3Policy.load(tmp_path / "tf.zip", trusted=True)
    fx = pol.model.policy.features_extractor
    assert isinstance(fx, TimeToGoFeatures) and (fx.phase_index, fx.duration) == (11, 1.6)
    assert (fx.hand is not None) == hand
    assert pol.model.policy.mlp_extractor.policy_net[0].in_features == 12 + len(DEFAULT_TAUS) + 3 * hand
    obs, info = pol.env.reset(seed=0)
    pol.reset(obs, info)
    ref.reset(obs, info)
    for phase in (0.0, 0.9, 0.99):
        obs = obs.copy()
        obs[11] = phase
        np.testing.assert_array_equal(pol.model.predict(obs, deterministic=True)[0],
                                      ref.model.predict(obs, deterministic=True)[0])
    late = obs.copy()
    late[11] = 0.0
    assert not np.array_equal(pol.model.predict(late, deterministic=True)[0], pol.model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("env_id", ["WamReach4-v0", "WamReach7-v0"])
def test_hand_error_is_mujocos_site_position_minus_the_target(env_id):
    """Oracle: HandError's torch forward kinematics gives MuJoCo's site_xpos of the hand ("ee") at random joint
    angles over the whole joint range (float32, so to 1e-6 m), and the features are (r(q) - r_tar) / scale."""
    import gymnasium as gym
    import mujoco

    from wam_ofc_gym.policies.features import HandError, hand_kwargs

    env = gym.make(env_id)
    u = env.unwrapped
    m, d = u.model, mujoco.MjData(u.model)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    kw = hand_kwargs(env, scale=0.2)
    hand = HandError(u.observation_space.shape[0], **kw)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(3)
    q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1], (64, m.nq))
    batch = np.repeat(obs[None], 64, axis=0)
    batch[:, u.obs_slices["qpos"]] = q
    batch[:, u.obs_slices["target_pos"]] = rng.uniform(-0.5, 0.5, (64, 3))
    want = []
    for qi in q:
        d.qpos[:] = qi
        mujoco.mj_kinematics(m, d)
        want.append(d.site_xpos[site].copy())
    want = np.array(want)
    obs_t = torch.tensor(batch, dtype=torch.float32)
    np.testing.assert_allclose(hand.hand(obs_t).numpy(), want, rtol=0, atol=1e-6)
    got = hand(obs_t).numpy()
    np.testing.assert_allclose(got, (want - batch[:, u.obs_slices["target_pos"]]) / 0.2, rtol=0, atol=1e-5)
    assert np.abs(got).max() > 1.0  # the offsets are not all small: the check above is not vacuous
    f = TimeToGoFeatures(u.observation_space, **time_features_kwargs(env, hand=True)["features_extractor_kwargs"])
    n_obs = u.observation_space.shape[0]
    assert f.features_dim == n_obs + len(DEFAULT_TAUS) + 3
    np.testing.assert_allclose(f(obs_t)[:, -3:].numpy(), (want - batch[:, u.obs_slices["target_pos"]]) / 0.1,
                               rtol=0, atol=1e-5)


@pytest.mark.parametrize("change,fragment", [
    ({"target_index": 11}, r"target_index must be an int in \[0, 9\]"),
    ({"scale": 0.0}, "scale must be a finite length > 0 m"),
    ({"site": [0.0, 0.0]}, "site must be a list of 3 finite numbers"),
    ({"bodies": []}, "bodies must be a non-empty list"),
    ({"body0": {"quat": [1.0, 0.0, float("nan"), 0.0]}}, r"bodies\[0\].quat must be a list of 4 finite numbers"),
    ({"body0": {"qpos": 12}}, r"bodies\[0\].qpos must be an int in \[0, 11\]"),
    ({"body0": {"axis": None}}, r"bodies\[0\] must give both axis and qpos"),
    ({"body0": {"quat": [0.0, 0.0, 0.0, 0.0]}}, r"bodies\[0\].quat must be a non-zero quaternion"),
    ({"body0": {"axis": [0.0, 0.0, 0.0]}}, r"bodies\[0\].axis must be a non-zero vector"),
])
def test_hand_error_refuses_bad_arguments_by_name(change, fragment):
    import gymnasium as gym

    from wam_ofc_gym.policies.features import HandError, hand_kwargs

    kw = hand_kwargs(gym.make("WamReach4-v0"))  # bodies[1] is joint 1's: a hinge
    body0 = change.pop("body0", None)
    if body0 is not None:
        kw["bodies"][1] = {**kw["bodies"][1], **body0}
        fragment = fragment.replace(r"bodies\[0\]", r"bodies\[1\]")
    kw.update(change)
    with pytest.raises(ValueError, match=fragment):
        HandError(12, **kw)


def test_hand_features_need_the_time_features():
    """--hand-features without --time-features is refused by name (train/common.py's ppo_policy_kwargs)."""
    from train.common import ppo_policy_kwargs

    with pytest.raises(ValueError, match="hand_features needs time_features"):
        ppo_policy_kwargs("train/hyperparams.yml", "WamReach4-v0", False, True)
    kw = ppo_policy_kwargs("train/hyperparams.yml", "WamReach4-v0", True, True)
    assert set(kw["features_extractor_kwargs"]["hand"]) == {"bodies", "site", "target_index", "scale"}
