"""Gymnasium 1.4's ``tests/envs/mujoco/test_mujoco_v5.py``, adapted to the WamReach ids, plus the v5 kwargs it
implies (``xml_file``, ``reset_noise_scale``, body quantities) and the spec (``max_episode_steps``,
``to_json``). Exceptions are argued in the env docstring ("Gymnasium's env tests")."""

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.envs.mujoco.utils import check_mujoco_reset_state
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env, data_equivalence

import wam_ofc_gym
from wam_ofc_gym.cost import CostWeights
from wam_ofc_gym.envs import ForcePulse, Perturbations
from wam_ofc_gym.envs.reach import REWARD_TERMS
from wam_ofc_gym.model import ASSETS

from test_gym_anchor_envs import CHECK_ENV_IGNORE_WARNINGS

IDS = list(wam_ofc_gym.ENV_IDS)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("frame_skip", [1, 2, 4, 5])
def test_frame_skip(env_id, frame_skip):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, frame_skip=frame_skip)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()
    assert not [str(w.message) for w in caught if w.message.args[0] not in CHECK_ENV_IGNORE_WARNINGS]
    assert env.unwrapped.dt == pytest.approx(0.002 * frame_skip, rel=1e-15)


def test_frame_skip_that_does_not_divide_the_horizon_is_a_clear_error():
    with pytest.raises(ValueError, match=r"frame_skip \(3\) must divide horizon \(800\)"):
        gym.make("WamReach4-v0", frame_skip=3)
    assert gym.make("WamReach4-v0", frame_skip=3, horizon=600).spec.max_episode_steps == 200


@pytest.mark.parametrize("env_id", IDS)
def test_reward_sum(env_id):
    """The reward is the sum of the info's reward terms, in REWARD_TERMS order, to the last bit."""
    env = gym.make(env_id, frame_skip=8)
    env.reset(seed=0)
    env.action_space.seed(0)
    term = False
    while not term:
        _, reward, term, _, info = env.step(env.action_space.sample())
        total = 0.0
        for name in REWARD_TERMS:
            total += info[f"reward_{name}"]
        assert reward == total
    assert info["reward_position"] < 0.0  # the terminal terms are in the last step's sum


@pytest.mark.parametrize("env_id", IDS)
def test_verify_info_and_observation(env_id):
    """obs holds data.qpos / qvel; info's end-effector position is the ``ee`` site's, its distance the norm."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    obs, *_, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs[env.obs_slices["qpos"]], env.data.qpos)
    np.testing.assert_array_equal(obs[env.obs_slices["qvel"]], env.data.qvel)
    mujoco.mj_kinematics(env.model, env.data)
    np.testing.assert_array_equal(info["ee_pos"], env.data.site("ee").xpos)
    assert info["distance"] == pytest.approx(np.linalg.norm(info["ee_pos"] - info["target_pos"]), rel=1e-15)


def test_set_state():
    env = gym.make("WamReach4-v0").unwrapped
    assert isinstance(env, MujocoEnv)
    env.reset()
    qpos, qvel = np.array([0.1, -0.8, 0.05, 1.9]), np.array([0.01, -0.02, 0.03, 0.0])
    env.set_state(qpos, qvel)
    assert np.all(env.data.qpos == qpos) and np.all(env.data.qvel == qvel)


@pytest.mark.parametrize("env_id", IDS)
def test_observation_structure(env_id):
    env = gym.make(env_id).unwrapped
    s = env.observation_structure
    assert env.model.nq == s["qpos"] and env.model.nv == s["qvel"]
    assert sum(s.values()) == env.observation_space.shape[0]
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[env.obs_slices["target_pos"]], env.target.pos)
    assert obs[env.obs_slices["phase"]][0] == 0.0


@pytest.mark.parametrize("env_id", IDS)
def test_reset_info(env_id):
    _, info = gym.make(env_id).reset(seed=0)
    assert len(info) > 0 and {"target_pos", "q0", "u_init", "x0"} <= set(info)


@pytest.mark.parametrize("env_id,dof", [("WamReach4-v0", 4), ("WamReach7-v0", 7), ("WamReach7Pose-v0", 7)])
def test_model_object_count(env_id, dof):
    m = gym.make(env_id).unwrapped.model
    assert (m.nq, m.nv, m.nu, m.njnt, m.nmocap) == (dof, dof, dof, dof, 2)
    assert m.nbody == dof + 4  # world, the fixed base, the links, the target and obstacle mocap bodies


def test_dt():
    a = gym.make("WamReach4-v0", frame_skip=5).unwrapped
    b = gym.make("WamReach4-v0", frame_skip=1).unwrapped
    b.model.opt.timestep = 0.01
    assert a.dt == b.dt == pytest.approx(0.01)


@pytest.mark.parametrize("env_id", IDS)
def test_reset_state(env_id):
    """reset(seed) restores the whole integration state, whatever was stepped before."""
    check_mujoco_reset_state(gym.make(env_id, reset_noise_scale=1.0))


# ------------------------------------------------------------------ reset_noise_scale


@pytest.mark.parametrize("env_id", IDS)
def test_reset_noise_scale_zero_is_the_exact_start(env_id):
    env = gym.make(env_id, reset_noise_scale=0).unwrapped
    env.reset(seed=5)
    assert np.all(env.data.qpos == env.init_qpos) and np.all(env.data.qvel == env.init_qvel)
    np.testing.assert_array_equal(env.init_qpos, env.arm.q0)


def test_reset_noise_scale_scales_the_trial_variation():
    """s = 2: start noise of std 0.01 rad / 0.02 rad/s (2 x the trial variation), seeded."""
    env = gym.make("WamReach4-v0", reset_noise_scale=2.0).unwrapped
    starts = np.array([env.reset(seed=s)[1]["x0"] for s in range(100)])
    dq, dqd = starts[:, :4] - env.init_qpos, starts[:, 4:]
    assert np.std(dq) == pytest.approx(0.01, rel=0.1) and np.std(dqd) == pytest.approx(0.02, rel=0.1)
    again = gym.make("WamReach4-v0", reset_noise_scale=2.0).unwrapped
    np.testing.assert_array_equal(again.reset(seed=7)[1]["x0"], starts[7])
    # s = 1 is exactly the reproduction's trial variation of the start state
    one = gym.make("WamReach7-v0", reset_noise_scale=1.0)
    trial = gym.make("WamReach7-v0", perturbations={"qpos_noise_std": 0.005, "qvel_noise_std": 0.01})
    np.testing.assert_array_equal(one.reset(seed=3)[0], trial.reset(seed=3)[0])


@pytest.mark.parametrize("value,exc,match", [(-1.0, ValueError, "reset_noise_scale"), ("big", TypeError, "reset_noise_scale"),
                                             (np.nan, ValueError, "reset_noise_scale")])
def test_bad_reset_noise_scale(value, exc, match):
    with pytest.raises(exc, match=match):
        gym.make("WamReach4-v0", reset_noise_scale=value)
    with pytest.raises(ValueError, match="initial-state noise once"):
        gym.make("WamReach4-v0", reset_noise_scale=1.0, perturbations={"qpos_noise_std": 0.01})


# ------------------------------------------------------------------ body quantities


def test_body_quantities_are_computed_on_request():
    """body_quantities=True: cacc, cfrc_int and cfrc_ext (here from a force pulse) after the step; off: zero."""
    pulse = Perturbations(force_pulses=(ForcePulse(body="link3", force=(0.0, 5.0, -20.0), start=0.0, duration=1.0),))
    out = {}
    for on in (False, True):
        env = gym.make("WamReach4-v0", body_quantities=on, perturbations=pulse).unwrapped
        env.reset(seed=0)
        out[on] = env.step(env.gravity_compensation())
        d = env.data
        sums = [np.abs(d.cacc).sum(), np.abs(d.cfrc_int).sum(), np.abs(d.cfrc_ext).sum()]
        if on:
            assert all(v > 0 for v in sums)
            np.testing.assert_allclose(d.cfrc_ext[env.model.body("link3").id, 3:], [0.0, 5.0, -20.0], atol=1e-9)
        else:
            assert sums == [0.0, 0.0, 0.0]
    assert data_equivalence(out[False], out[True], exact=True)  # the numbers of the env do not change
    with pytest.raises(ValueError, match="body_quantities"):
        gym.make_vec("WamReach4-v0", 2, vectorization_mode="vector_entry_point", body_quantities=True)


# ------------------------------------------------------------------ xml_file


def _scene_xml(tmp_path, dof=4, edit=None):
    """The built-in scene (compiled, one file) with ``edit(spec)`` applied, written to tmp_path."""
    spec = mujoco.MjSpec.from_file(str(ASSETS / f"scene{dof}.xml"))
    if edit is not None:
        edit(spec)
    path = tmp_path / "user.xml"
    path.write_text(spec.to_xml())
    return path


def _first_steps(env, n=20):
    env.reset(seed=0)
    g = env.unwrapped.gravity_compensation()
    return [env.step(g + 1.0) for _ in range(n)]


def test_xml_file_replaces_the_plant(tmp_path, monkeypatch):
    base = _first_steps(gym.make("WamReach4-v0"))
    same = _first_steps(gym.make("WamReach4-v0", xml_file=str(ASSETS / "scene4.xml")))
    assert data_equivalence(base, same, exact=True)

    def heavier(spec):
        spec.body("link3").mass *= 1.5

    path = _scene_xml(tmp_path, edit=heavier)
    monkeypatch.chdir(tmp_path)  # a relative path is relative to the working directory
    env = gym.make("WamReach4-v0", xml_file="user.xml")
    assert env.unwrapped.model.body("link3").mass[0] == pytest.approx(1.5 * gym.make("WamReach4-v0").unwrapped.model.body("link3").mass[0])
    other = _first_steps(env)
    assert not np.array_equal(other[-1][0], base[-1][0])
    assert env.spec.kwargs["xml_file"] == "user.xml" and path.is_file()


def _drop_site(spec):
    spec.delete(spec.site("ee"))


def _slow_timestep(spec):
    spec.option.timestep = 0.001


def _no_ctrlrange(spec):
    spec.actuator("motor2").ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


@pytest.mark.parametrize("edit,match", [(_drop_site, "site 'ee'"), (_slow_timestep, "timestep"),
                                        (_no_ctrlrange, "ctrlrange")])
def test_xml_file_that_is_not_the_task_is_a_clear_error(tmp_path, edit, match):
    path = _scene_xml(tmp_path, edit=edit)
    with pytest.raises(ValueError, match=f"xml_file .*{match}"):
        gym.make("WamReach4-v0", xml_file=str(path))


def test_xml_file_with_the_wrong_joint_count_or_no_file(tmp_path):
    path = _scene_xml(tmp_path, dof=7)
    with pytest.raises(ValueError, match=r"xml_file .*4 hinge joints .* njnt=7"):
        gym.make("WamReach4-v0", xml_file=str(path))
    with pytest.raises(FileNotFoundError, match="xml_file"):
        gym.make("WamReach4-v0", xml_file=str(tmp_path / "missing.xml"))
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="xml_file .*could not load"):
        gym.make("WamReach4-v0", xml_file=str(tmp_path / "broken.xml"))
    with pytest.raises(TypeError, match="xml_file"):
        gym.make("WamReach4-v0", xml_file=4)


# ------------------------------------------------------------------ spec, action errors


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("frame_skip,horizon", [(1, 200), (4, 800), (5, 400)])
def test_max_episode_steps_is_the_episode_length(env_id, frame_skip, horizon):
    env = gym.make(env_id, frame_skip=frame_skip, horizon=horizon)
    assert env.spec.max_episode_steps == horizon // frame_skip == env.unwrapped.spec.max_episode_steps
    env.reset(seed=0)
    n, term, trunc = 0, False, False
    while not (term or trunc):
        *_, term, trunc, _ = env.step(env.action_space.sample())
        n += 1
    assert (n, term, trunc) == (env.spec.max_episode_steps, True, False)
    assert gym.make(env_id, frame_skip=frame_skip, horizon=horizon, max_episode_steps=7).spec.max_episode_steps == 7


def test_spec_to_json_with_numpy_and_dataclass_kwargs():
    kwargs = dict(q0=np.array([0.05, -0.89, 0.0, 2.0]), target=np.array([0.45, 0.1, 0.3]),
                  velocity_limits=np.full(4, 3.0), cost_weights=CostWeights(w_p=np.float64(2e5)),
                  perturbations=Perturbations(torque_noise_std=np.array([0.1, 0.1, 0.05, 0.05]),
                                              force_pulses=(ForcePulse(),)),
                  default_camera_config={"azimuth": 120.0, "lookat": np.zeros(3)},
                  visual_options={mujoco.mjtVisFlag.mjVIS_TRANSPARENT: True}, frame_skip=4)
    env = gym.make("WamReach4-v0", **kwargs)
    text = env.spec.to_json()
    remade = gym.make(EnvSpec.from_json(text))
    assert remade.spec.to_json() == text
    for e in (env, remade):
        e.reset(seed=1)
    action = env.action_space.sample()
    assert data_equivalence(env.step(action), remade.step(action), exact=True)


def test_action_shape_error_uses_mujoco_env_wording():
    env = gym.make("WamReach4-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^Action dimension mismatch. Expected \(4,\), found \(3,\)"):
        env.step(np.zeros(3))
