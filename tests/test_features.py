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


def test_agent_with_time_features_loads_without_unpickling(tmp_path):
    """SB3 pickles policy_kwargs that hold the extractor class; the safe loader rebuilds it from the dump and
    acts exactly as SB3's own (pickling) load."""
    from stable_baselines3 import PPO

    from wam_ofc_gym.policies import SB3Policy
    from wam_ofc_gym.wrappers import RLEnvSpec, make_rl_env

    env = make_rl_env("WamReach4-v0", frame_skip=40, monitor=False)
    kw = time_features_kwargs(env)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=16, batch_size=8,
                policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.ReLU, **kw})
    with torch.no_grad():  # make the features matter: large weights on them
        model.policy.mlp_extractor.policy_net[0].weight[:, -5:] = 3.0
    model.save(tmp_path / "tf.zip")
    RLEnvSpec("WamReach4-v0", frame_skip=40, algo="ppo", obs_dim=12, act_dim=4).save(tmp_path / "tf.zip")
    pol, ref = SB3Policy.load(tmp_path / "tf.zip"), SB3Policy.load(tmp_path / "tf.zip", trusted=True)
    fx = pol.model.policy.features_extractor
    assert isinstance(fx, TimeToGoFeatures) and (fx.phase_index, fx.duration) == (11, 1.6)
    assert pol.model.policy.mlp_extractor.policy_net[0].in_features == 12 + len(DEFAULT_TAUS)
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
