"""The native vector env (issue 10): bit for bit N single envs (SyncVectorEnv of gym.make), Gymnasium 1.x
autoreset, per-env reset options, errors naming the env index."""

import numpy as np
import pytest
import gymnasium as gym
from gymnasium.vector import AutoresetMode, VectorEnv

import wam_ofc_gym  # noqa: F401  (registers the ids)
from wam_ofc_gym.envs.vector import WamReachVectorEnv

PERT = {"torque_noise_std": 0.2, "control_noise_std": 0.05,
        "force_pulses": ({"body": "link3", "force": (0.0, 5.0, -20.0), "start": 0.01, "duration": 0.02},)}


def same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    if a.dtype == object or b.dtype == object:
        assert [repr(x) if not isinstance(x, np.ndarray) else x.tobytes() for x in a.ravel()] == \
               [repr(x) if not isinstance(x, np.ndarray) else x.tobytes() for x in b.ravel()], what
    else:
        assert a.dtype == b.dtype, (what, a.dtype, b.dtype)
        assert a.tobytes() == b.tobytes(), what


def same_info(a, b, where):
    assert sorted(a) == sorted(b), where
    for key in a:
        same(a[key], b[key], f"{where}: info[{key!r}]")


def run_pair(env_id, kwargs, n, steps, seed, options=None, rng_seed=0, num_threads=None):
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=num_threads, **kwargs)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])
    assert isinstance(vec, VectorEnv) and vec.spec.id == env_id
    ov, iv = vec.reset(seed=seed, options=options)
    if isinstance(options, list):  # SyncVectorEnv passes one options dict to all: reset each with its own
        outs = [e.reset(seed=seed + i, options=options[i]) for i, e in enumerate(ref.envs)]
        orf = np.stack([o for o, _ in outs])
        irf = {}
        for i, (_, inf) in enumerate(outs):
            ref._add_info(irf, inf, i)
    else:
        orf, irf = ref.reset(seed=seed, options=options)
    same(ov, orf, "reset obs")
    same_info(iv, irf, "reset")
    rng = np.random.default_rng(rng_seed)
    high = vec.single_action_space.high
    ended = 0
    for t in range(steps):
        a = rng.normal(0.0, 0.5, size=(n, high.size)) * high
        out_v, out_r = vec.step(a), ref.step(a)
        for name, x, y in zip(("obs", "reward", "terminated", "truncated"), out_v[:4], out_r[:4]):
            same(x, y, f"step {t}: {name}")
        same_info(out_v[4], out_r[4], f"step {t}")
        ended += int(out_v[2].sum())
    vec.close()
    ref.close()
    return ended


@pytest.mark.parametrize("env_id,kwargs", [
    ("WamReach4-v0", {"frame_skip": 1, "horizon": 30}),
    ("WamReach4-v0", {"frame_skip": 10, "horizon": 100, "target": "random"}),
    ("WamReach7-v0", {"frame_skip": 5, "horizon": 50}),
    ("WamReach7Pose-v0", {"frame_skip": 10, "horizon": 60}),
])
def test_vector_env_bitwise_equals_single_envs(env_id, kwargs):
    n = 5
    steps = 3 * kwargs["horizon"] // kwargs["frame_skip"] + 4
    assert run_pair(env_id, kwargs, n, steps, seed=7) >= 2 * n  # episodes ended and were autoreset


@pytest.mark.parametrize("num_threads", [2, 3])
def test_vector_env_thread_pool_bitwise_equals_single_envs(num_threads):
    assert run_pair("WamReach7-v0", {"frame_skip": 3, "horizon": 30}, 5, 25, seed=1, num_threads=num_threads) >= 5


def test_vector_env_per_env_options_and_perturbed_arms_bitwise():
    options = [None, {"perturbations": PERT}, {"target": "left", "q0": [0.1, -0.8, 0.1, 1.9]},
               {"perturbations": {"obstacle": {"pos": (-0.1, 0.0, 0.66), "radius": 0.06}}}]
    run_pair("WamReach4-v0", {"frame_skip": 2, "horizon": 40}, 4, 50, seed=3, options=options, num_threads=2)


def test_vector_env_default_perturbations_kwarg_bitwise():
    run_pair("WamReach7-v0", {"frame_skip": 4, "horizon": 40, "perturbations": {"qpos_noise_std": 0.01}}, 3, 25,
             seed=11)


def make(n=3, **kw):
    return gym.make_vec("WamReach4-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_next_step_autoreset_semantics():
    vec = make(2, frame_skip=10, horizon=20)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=0)
    g = np.stack([info["u_init"][0]] * 2)
    vec.step(g)
    obs, r, term, trunc, info = vec.step(g)
    assert term.all() and not trunc.any() and info["_total_cost"].all()
    obs2, r2, term2, _, info2 = vec.step(g + 20.0)  # the autoreset step: the action is ignored
    assert not term2.any() and np.all(r2 == 0.0) and np.all(obs2[:, -1] == 0.0)
    assert info2["_u_init"].all() and "reward_energy" not in info2
    np.testing.assert_array_equal(obs2[:, :4], info2["q0"])  # at rest at q0: no torque was applied
    np.testing.assert_array_equal(obs2[:, 4:8], 0.0)
    vec.close()


def test_disabled_autoreset_raises_and_same_step_refused():
    vec = make(2, frame_skip=10, horizon=10, autoreset_mode="Disabled")
    _, info = vec.reset(seed=0)
    g = np.stack([info["u_init"][0]] * 2)
    assert vec.step(g)[2].all()
    with pytest.raises(RuntimeError, match="env 0"):
        vec.step(g)
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([False, False])})
    obs, _ = vec.reset(options={"reset_mask": np.array([True, True])})
    assert np.all(obs[:, -1] == 0.0)
    obs, _, term, _, _ = vec.step(g)  # steppable again after the reset
    assert term.all() and np.all(obs[:, -1] == 1.0)
    vec.close()
    with pytest.raises(ValueError, match="autoreset_mode"):
        make(2, autoreset_mode=AutoresetMode.SAME_STEP)


def test_bad_actions_name_the_env_and_change_nothing():
    vec = make(3)
    obs, info = vec.reset(seed=1)
    a = np.stack([info["u_init"][i] for i in range(3)])
    with pytest.raises(ValueError, match=r"shape \(3, 4\)"):
        vec.step(a[:2])
    bad = a.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="env 2"):
        vec.step(bad)
    with pytest.raises(TypeError, match="real numbers"):
        vec.step(a.astype(complex))
    ref = make(3)
    ref.reset(seed=1)
    same(vec.step(a)[0], ref.step(a)[0], "after refused actions")
    vec.close()
    ref.close()


def test_bad_reset_options_name_the_env_and_change_nothing():
    vec = make(3, frame_skip=10)
    vec.reset(seed=2)
    g = np.zeros((3, 4))
    vec.step(g)
    with pytest.raises(ValueError, match="env 1.*q0"):
        vec.reset(seed=5, options=[None, {"q0": [9.0, 0, 0, 0]}, None])
    with pytest.raises(ValueError, match="env 2: unknown reset option"):
        vec.reset(options=[None, None, {"targett": "left"}])
    with pytest.raises(ValueError, match="num_envs=3"):
        vec.reset(options=[None, None])
    with pytest.raises(ValueError, match="num_envs=3"):
        vec.reset(seed=[1, 2])
    with pytest.raises(TypeError, match="options must be"):
        vec.reset(options="left")
    ref = make(3, frame_skip=10)
    ref.reset(seed=2)
    ref.step(g)
    for _ in range(3):
        same(vec.step(g)[0], ref.step(g)[0], "after refused resets")
    vec.close()
    ref.close()


def test_spaces_seeding_render_close():
    vec = make(4, frame_skip=5, render_mode="rgb_array", width=64, height=48)
    assert vec.action_space.shape == (4, 4) and vec.observation_space.shape == (4, 12)
    obs, _ = vec.reset(seed=9)
    assert obs in vec.observation_space
    obs, *_ = vec.step(vec.action_space.sample())
    assert obs in vec.observation_space
    frames = vec.render()
    assert len(frames) == 4 and frames[0].shape == (48, 64, 3)
    a, _ = make(2, target="random").reset(seed=4)
    b, _ = make(2, target="random").reset(seed=4)
    c, _ = make(2, target="random").reset(seed=5)
    same(a, b, "same seed")
    assert not np.array_equal(a, c)
    vec.close()
    assert vec.closed
    vec.close()  # idempotent


def test_constructor_checks():
    with pytest.raises(ValueError, match="num_envs"):
        WamReachVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="num_threads"):
        WamReachVectorEnv(num_envs=2, num_threads=0)
    with pytest.raises(ValueError, match="dof"):
        WamReachVectorEnv(num_envs=2, dof=5)


def test_gymnasium_vector_wrappers_accept_it():
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    vec = RecordEpisodeStatistics(make(3, frame_skip=10, horizon=50))
    _, info = vec.reset(seed=0)
    g = info["u_init"].copy()
    for _ in range(5):
        _, _, term, _, info = vec.step(g)
    assert term.all() and info["_episode"].all()
    np.testing.assert_array_equal(info["episode"]["l"], 5)
    np.testing.assert_array_equal(info["episode"]["r"], -info["total_cost"])  # the episode return is -(v*)
    vec.close()


def test_arm_access_seeds_and_closed_errors_as_sync_vector_env():
    vec = make(3, frame_skip=10)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make("WamReach4-v0", frame_skip=10) for _ in range(3)])
    vec.reset(seed=3)
    ref.reset(seed=3)
    assert vec.np_random_seed == ref.np_random_seed == (3, 4, 5)
    assert [g.bit_generator.state for g in vec.np_random] == [g.bit_generator.state for g in ref.np_random]
    assert vec.get_attr("horizon") == ref.get_attr("horizon") == (800,) * 3
    for x, y in zip(vec.call("gravity_compensation"), ref.call("gravity_compensation")):
        same(x, y, "call")
    with pytest.raises(NotImplementedError, match="set_attr"):
        vec.set_attr("horizon", 100)
    vec.close()
    ref.close()
    for bad in (lambda: vec.step(np.zeros((3, 4))), lambda: vec.reset(seed=0), vec.render,
                lambda: vec.get_attr("horizon")):
        with pytest.raises(RuntimeError, match="closed"):
            bad()


@pytest.mark.parametrize("num_threads", [1, 2])
def test_vector_env_noisy_arms_bitwise(num_threads):
    """Torque and control noise (batched by the compiled step: per-arm draws) against SyncVectorEnv."""
    noise = {"torque_noise_std": 0.3, "control_noise_std": 0.1}
    options = [{"perturbations": noise}, None, {"perturbations": {"control_noise_std": 0.2}},
               {"perturbations": {"torque_noise_std": 0.5}}]
    run_pair("WamReach7-v0", {"frame_skip": 3, "horizon": 30}, 4, 25, seed=8, options=options,
             num_threads=num_threads)
    run_pair("WamReach4-v0", {"frame_skip": 1, "horizon": 20, "perturbations": noise}, 3, 45, seed=2,
             num_threads=num_threads)


@pytest.mark.parametrize("num_threads", [1, 2])
def test_vector_env_divergence_and_mujoco_message_bitwise(num_threads):
    """An arm whose simulation blows up (MuJoCo's instability warning, its message folded into the reason) while
    the others go on: the same reasons, flags and numbers as SyncVectorEnv; the message reaches its own arm."""
    from wam_ofc_gym.envs.checks import DivergenceWarning

    options = [None, {"perturbations": {"torque_noise_std": 1e9}}, None]
    with pytest.warns(DivergenceWarning):
        run_pair("WamReach7-v0", {"frame_skip": 2, "horizon": 20}, 3, 12, seed=0, options=options,
                 num_threads=num_threads)
