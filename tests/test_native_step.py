"""The compiled env step (envs/native_step.py, csrc/envstep.c) gives the Python step's numbers bit for bit on
the reference cases, both agree with the stored reference (tests/data/env_reference.json), and the compiled one
is really taken where it applies."""

import json

import gymnasium as gym
import numpy as np
import pytest

import wam_ofc_gym  # noqa: F401  (registers the ids)
from env_reference import CASES, PATH, differences, run_case
from wam_ofc_gym.envs import native_step

REFERENCE = json.loads(PATH.read_text())
needs_native = pytest.mark.skipif(not native_step.available(), reason="native library not built")


@pytest.mark.parametrize("name", sorted(CASES))
def test_python_step_matches_reference(name, monkeypatch):
    monkeypatch.setattr(native_step, "ENABLED", False)
    python = run_case(name)
    assert differences(python, REFERENCE[name]) == []
    if native_step.available():  # the same digest of every observation, reward, flag and info value
        monkeypatch.setattr(native_step, "ENABLED", True)
        assert run_case(name)["digest"] == python["digest"], f"{name}: compiled and Python steps differ"


@needs_native
@pytest.mark.parametrize("kwargs, native", [
    ({}, True),
    ({"perturbations": {"torque_noise_std": 0.1, "control_noise_std": 0.1}}, True),
    ({"perturbations": {"force_pulses": ({"body": "link3", "force": (0, 5, 0), "start": 0.0, "duration": 0.01},)}},
     False),
    ({"perturbations": {"obstacle": {"pos": (-0.1, 0.0, 0.66), "radius": 0.06}}}, False),
])
def test_compiled_step_is_taken_where_it_applies(kwargs, native, monkeypatch):
    calls = []
    kernel = native_step._ENV_STEP
    monkeypatch.setattr(native_step, "_ENV_STEP", lambda *a: calls.append(1) or kernel(*a))
    env = gym.make("WamReach4-v0", **kwargs)
    env.reset(seed=0)
    env.step(env.action_space.sample() * 0.1)
    assert len(calls) == int(native)


@needs_native
def test_compiled_step_nan_action_raises_and_changes_nothing():
    env = gym.make("WamReach7-v0", perturbations={"torque_noise_std": 0.1, "control_noise_std": 0.1})
    env.reset(seed=3)
    u = env.unwrapped
    before = (u.state(), u.np_random.bit_generator.state, u._k, u._energy_abs)
    a = np.zeros(7)
    a[2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(a)
    env2 = gym.make("WamReach7-v0")
    env2.reset(seed=3)
    env2.step(np.zeros(7))
    x = env2.unwrapped.state()
    with pytest.raises(ValueError, match="NaN"):
        env2.step(a)  # the plain episode: the kernel refuses it before it changes anything
    assert np.array_equal(env2.unwrapped.state(), x) and env2.unwrapped._k == 1
    after = (u.state(), u.np_random.bit_generator.state, u._k, u._energy_abs)
    assert np.array_equal(before[0], after[0]) and before[1:] == after[1:]


@needs_native
def test_compiled_step_follows_a_new_task_and_episode():
    """The struct is re-pointed at a reset that brings a new cost (target): same numbers as the Python step."""
    out = {}
    for enabled in (True, False):
        native_step.ENABLED = enabled
        try:
            env = gym.make("WamReach4-v0", frame_skip=5)
            rows = []
            for target in ("left", "right", "left"):
                env.reset(seed=1, options={"target": target})
                for _ in range(20):
                    obs, r, *_, info = env.step(np.full(4, 3.0))
                rows.append((obs.tobytes(), float(r).hex(), info["ee_pos"].tobytes(), float(info["distance"]).hex()))
            out[enabled] = rows
        finally:
            native_step.ENABLED = native_step.available()
    assert out[True] == out[False]
    assert len({r[3] for r in out[True]}) == 2  # left, right, left: the distances differ


@pytest.mark.parametrize("env_id, kwargs", [("WamReach4-v0", {"frame_skip": 10, "target": "random"}),
                                            ("WamReach7Pose-v0", {"frame_skip": 20})])
def test_vector_env_numpy_path_bitwise_equals_single_envs(env_id, kwargs, monkeypatch):
    """WAM_OFC_NATIVE=0's vector step (numpy over the arms) against SyncVectorEnv of Python-stepped envs."""
    from test_vector_env import run_pair

    monkeypatch.setattr(native_step, "ENABLED", False)
    assert run_pair(env_id, kwargs, 3, 90, seed=4) >= 3


@needs_native
@pytest.mark.parametrize("kwargs, batched", [({}, True), ({"perturbations": {"torque_noise_std": 0.1}}, True),
                                             ({"perturbations": {"obstacle": {"pos": (-0.1, 0.0, 0.66)}}}, False)])
def test_vector_env_takes_the_compiled_step(kwargs, batched):
    vec = gym.make_vec("WamReach4-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    vec.reset(seed=0)
    io = vec.unwrapped._native.io
    vec.step(np.zeros((2, 4)))
    assert io[:, 0].tolist() == ([1.0, 1.0] if batched else [0.0, 0.0])  # the kernel's step counters
    vec.close()


@needs_native
def test_compiled_step_takes_any_action_form_like_the_python_step():
    """Lists, float32, strided views and ints give the Python step's numbers; a wrong shape the same error."""
    u = np.array([[3.0, -1.5, 100.0, 0.25], [0.0, 0.0, 0.0, 0.0]])
    forms = [u[0].tolist(), u[0].astype(np.float32), np.stack([u[0]] * 2, axis=1)[:, 0],
             np.array([3, -1, 100, 0]), u[0]]
    out = {}
    for enabled in (True, False):
        native_step.ENABLED = enabled
        try:
            env = gym.make("WamReach4-v0")
            env.reset(seed=0)
            out[enabled] = [float(env.step(a)[1]).hex() for a in forms]
            with pytest.raises(ValueError, match="shape"):
                env.step(np.zeros((1, 4)))
        finally:
            native_step.ENABLED = native_step.available()
    assert out[True] == out[False]
