"""Gymnasium 1.4's ``tests/envs/test_envs.py``, adapted to the WamReach ids: the env checker, the passive
checker, seeded determinism of a rollout, pickling (the exceptions are argued in the env docstring,
"Gymnasium's env tests")."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import wam_ofc_gym

IDS = list(wam_ofc_gym.ENV_IDS)

#: check_env's warnings that Gymnasium's own test allows (unbounded observations, an unnormalised action box).
CHECK_ENV_IGNORE_WARNINGS = [
    f"\x1b[33mWARN: {message}\x1b[0m"
    for message in [
        "A Box observation space minimum value is -infinity. This is probably too low.",
        "A Box observation space maximum value is infinity. This is probably too high.",
        "For Box action spaces, we recommend using a symmetric and normalized space (range=[-1, 1] or [0, 1]). "
        "See https://stable-baselines3.readthedocs.io/en/master/guide/rl_tips.html for more information.",
    ]
]

SEED = 0
NUM_STEPS = 50

#: a noisy episode, so that the seed decides the start state and every torque-noise draw
NOISY = {"reset_noise_scale": 1.0, "perturbations": {"torque_noise_std": 0.3, "control_noise_std": 0.05}}


@pytest.mark.parametrize("env_id", IDS)
def test_all_env_api(env_id):
    """check_env passes with no warning but the allowed ones."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id).unwrapped
        check_env(env, skip_render_check=True)
        env.close()
    unexpected = [str(w.message) for w in caught if w.message.args[0] not in CHECK_ENV_IGNORE_WARNINGS]
    assert not unexpected


@pytest.mark.parametrize("env_id", IDS)
def test_all_env_passive_env_checker(env_id):
    """With Gymnasium's passive checker switched on (the ids register it off), reset and step warn nothing."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, disable_env_checker=False)
        assert "PassiveEnvChecker" in str(env)
        env.reset()
        env.step(env.action_space.sample())
        env.close()
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize("env_id,kwargs", [(i, {}) for i in IDS] + [("WamReach4-v0", NOISY)])
def test_env_determinism_rollout(env_id, kwargs):
    """Two envs with the same seed: the same observations, rewards, flags and infos, exactly."""
    env_1, env_2 = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    obs_1, info_1 = env_1.reset(seed=SEED)
    obs_2, info_2 = env_2.reset(seed=SEED)
    assert data_equivalence(obs_1, obs_2, exact=True) and data_equivalence(info_1, info_2, exact=True)
    env_1.action_space.seed(SEED)
    for t in range(NUM_STEPS):
        action = env_1.action_space.sample()
        out_1, out_2 = env_1.step(action), env_2.step(action)
        assert data_equivalence(out_1, out_2, exact=True), t
        assert env_1.observation_space.contains(out_1[0])
    # and another seed is another episode when the episode is random
    obs_3, _ = env_2.reset(seed=SEED + 1)
    assert data_equivalence(obs_1, obs_3, exact=True) == (not kwargs)
    env_1.close()
    env_2.close()


@pytest.mark.parametrize("env_id,kwargs", [(i, NOISY) for i in IDS] + [("WamReach4-v0", {"body_quantities": True})])
def test_pickle_env(env_id, kwargs):
    """A pickled env resets and steps as the original."""
    env = gym.make(env_id, **kwargs)
    action = env.action_space.sample()
    env_reset = env.reset(seed=123)
    env_step = env.step(action)
    copy = pickle.loads(pickle.dumps(env))
    assert data_equivalence(copy.reset(seed=123), env_reset, exact=True)
    assert data_equivalence(copy.step(action), env_step, exact=True)
    # mid-episode: the copy continues bit for bit
    more = pickle.loads(pickle.dumps(env))
    a2 = np.asarray(action) * 0.5
    assert data_equivalence(more.step(a2), env.step(a2), exact=True)
    for e in (copy, more):  # each copy steps itself (a bound step of another instance would not)
        assert e.unwrapped.step.__self__ is e.unwrapped if kwargs.get("body_quantities") else "step" not in vars(e.unwrapped)
    env.close()
    copy.close()
