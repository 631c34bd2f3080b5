"""The SB3 adapter of the vector env gives DummyVecEnv's numbers (issue 10)."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import wam_ofc_gym  # noqa: E402,F401
from wam_ofc_gym.sb3_vec import Sb3VecEnv  # noqa: E402


def same_value(a, b, where):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    elif isinstance(a, float) or isinstance(b, float):
        assert float(a).hex() == float(b).hex(), where
    else:
        assert a == b, where


@pytest.mark.parametrize("kwargs", [{"frame_skip": 10, "horizon": 60, "target": "random"},
                                    {"frame_skip": 1, "horizon": 12}])
def test_adapter_matches_dummy_vec_env(kwargs):
    n = 3
    ours = Sb3VecEnv(gym.make_vec("WamReach4-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs))
    ref = DummyVecEnv([lambda: gym.make("WamReach4-v0", **kwargs) for _ in range(n)])
    ours.seed(5)
    ref.seed(5)
    same_value(ours.reset(), ref.reset(), "reset obs")
    rng = np.random.default_rng(0)
    high = ref.action_space.high
    dones_seen = 0
    for t in range(2 * kwargs["horizon"] // kwargs["frame_skip"] + 3):
        a = rng.normal(0.0, 0.5, size=(n, high.size)) * high
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        same_value(o1, o2, f"step {t} obs")
        same_value(r1, r2, f"step {t} rewards")
        same_value(d1, d2, f"step {t} dones")
        for k in range(n):
            assert sorted(i1[k]) == sorted(i2[k]), (t, k)
            for key in i1[k]:
                same_value(i1[k][key], i2[k][key], f"step {t} env {k} info[{key!r}]")
        dones_seen += int(d1.sum())
    assert dones_seen >= 2 * n
    for k in range(n):
        assert sorted(ours.reset_infos[k]) == sorted(ref.reset_infos[k])
    assert ours.get_attr("horizon") == [kwargs["horizon"]] * n
    ours.close()
    ref.close()


def test_adapter_refuses_a_single_env():
    with pytest.raises(TypeError, match="VectorEnv"):
        Sb3VecEnv(gym.make("WamReach4-v0"))


@pytest.mark.parametrize("spec_kw", [
    {"gravity_compensated": True, "torque_limit": 15.0, "shaping": "position", "reward_scale": 1e-3},
    {"gravity_compensated": False, "torque_limit": None, "shaping": "terminal", "reward_scale": 0.5},
    {"gravity_compensated": True, "torque_limit": 15.0, "shaping": "ramp", "reward_scale": 1e-3},
    {"gravity_compensated": True, "torque_limit": 15.0, "shaping": "hold", "reward_scale": 1e-3},
    {"gravity_compensated": True, "torque_limit": [15.0, 9.0, 3.0, 1.5], "shaping": "position", "reward_scale": 1e-3},
])
def test_rl_stack_matches_dummy_vec_env_of_wrapped_envs(spec_kw):
    """make_rl_vec_env = DummyVecEnv of spec.make_env (training wrappers, Monitor, shaping, scale)."""
    from wam_ofc_gym.sb3_vec import make_rl_vec_env
    from wam_ofc_gym.wrappers import RLEnvSpec

    n = 3
    spec = RLEnvSpec("WamReach4-v0", frame_skip=10, algo="ppo", env_kwargs={"target": "random", "horizon": 60},
                     **spec_kw)
    ours = make_rl_vec_env(spec, n)
    ref = DummyVecEnv([lambda: spec.make_env(monitor=True, scale_reward=True) for _ in range(n)])
    assert ours.action_space == ref.action_space and ours.observation_space == ref.observation_space
    ours.seed(7)
    ref.seed(7)
    same_value(ours.reset(), ref.reset(), "reset obs")
    rng = np.random.default_rng(1)
    episodes = 0
    for t in range(15):
        a = rng.uniform(-1.0, 1.0, size=(n, 4)).astype(np.float32)
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        same_value(o1, o2, f"step {t} obs")
        same_value(r1, r2, f"step {t} rewards")
        same_value(d1, d2, f"step {t} dones")
        for k in range(n):
            assert sorted(i1[k]) == sorted(i2[k]), (t, k)
            for key in i1[k]:
                if key == "episode":
                    e1, e2 = dict(i1[k][key]), dict(i2[k][key])
                    assert abs(e1.pop("t") - e2.pop("t")) < 60 and e1 == e2, (t, k)
                    episodes += 1
                elif key == "terminal_observation":
                    same_value(i1[k][key], i2[k][key], f"step {t} env {k} terminal obs")
                else:
                    same_value(i1[k][key], i2[k][key], f"step {t} env {k} info[{key!r}]")
    assert episodes == 2 * n  # horizon 60 / frame_skip 10: two episodes per arm in 15 steps
    ours.close()
    ref.close()


def test_shaping_weight_is_kept_per_episode_and_matches_dummy_vec_env():
    """A shaping weight set mid-episode applies from each arm's next episode on, the same in the native stack and
    in DummyVecEnv (through env_method); weight 0 gives the unshaped stack's rewards bit for bit; a weight outside
    [0, 1] is a ValueError naming it."""
    from wam_ofc_gym.sb3_vec import make_rl_vec_env
    from wam_ofc_gym.wrappers import RLEnvSpec

    n, kw = 2, {"frame_skip": 10, "algo": "ppo", "env_kwargs": {"target": "random", "horizon": 60},
                "gravity_compensated": True, "torque_limit": 15.0, "reward_scale": 1e-3}
    spec, plain = RLEnvSpec("WamReach4-v0", shaping="position", **kw), RLEnvSpec("WamReach4-v0", shaping="none", **kw)
    ours, full, unshaped = make_rl_vec_env(spec, n), make_rl_vec_env(spec, n), make_rl_vec_env(plain, n)
    ref = DummyVecEnv([lambda: spec.make_env(monitor=True, scale_reward=True) for _ in range(n)])
    for env in (ours, full, unshaped, ref):
        env.seed(7)
        env.reset()
    rng = np.random.default_rng(1)
    for t in range(18):  # three episodes of 6 decisions per arm
        if t == 3:  # mid-way through the first episodes: they keep weight 1, the second ones get 0.5
            ours.set_shaping_weight(0.5)
            ref.env_method("set_shaping_weight", 0.5)
        if t == 9:  # the third episodes (from decision 12 on) get 0
            ours.set_shaping_weight(0.0)
            ref.env_method("set_shaping_weight", 0.0)
        a = rng.uniform(-1.0, 1.0, size=(n, 4)).astype(np.float32)
        _, r1, _, i1 = ours.step(a)
        _, r2, _, i2 = ref.step(a)
        _, r0, _, _ = unshaped.step(a)
        _, _, _, i3 = full.step(a)  # weight 1 throughout; the same states (shaping does not move the arm)
        same_value(r1, r2, f"step {t} rewards")
        w = (1.0, 0.5, 0.0)[t // 6]
        for k in range(n):
            same_value(i1[k]["reward_shaping"], i2[k]["reward_shaping"], f"step {t} env {k} shaping")
            assert i3[k]["reward_shaping"] != 0.0
            same_value(i1[k]["reward_shaping"], w * i3[k]["reward_shaping"], f"step {t} env {k} weighted")
        if w == 0.0:
            same_value(r1, r0, f"step {t} rewards with weight 0 and without shaping")
    with pytest.raises(ValueError, match=r"shaping weight must be a finite number in \[0, 1\], got 1.5"):
        ours.set_shaping_weight(1.5)
    with pytest.raises(ValueError, match=r"shaping weight must be a finite number in \[0, 1\], got nan"):
        ref.env_method("set_shaping_weight", float("nan"), indices=0)
    assert ours.shaping_weight == 0.0  # unchanged by the refused values
    for env in (ours, full, unshaped, ref):
        env.close()
