"""Issue 12, hostile input: simulator faults, bad arguments, safe loading, one-line CLI errors, one API.

One section per item of the issue; every case asserts the exact exception type and a message fragment.
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wam_ofc_gym
from wam_ofc_gym.cli import main
from wam_ofc_gym.envs.checks import DIVERGED_SPEED, DivergenceWarning
from wam_ofc_gym.fileio import atomic_open, remove_stale_temporaries
from wam_ofc_gym.metrics import summarize
from wam_ofc_gym.policies.ilqg import ILQGPolicy, Plan, _task_key
from wam_ofc_gym.rollout import run_episode, run_trials

ROOT = Path(__file__).resolve().parents[1]
PULSE_1E7 = {"force_pulses": [{"body": "link3", "force": (1e7, 0.0, 0.0), "start": 0.1, "duration": 0.05}]}


def _child_env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


# ---------------------------------------------------------------------------------------------- 1. divergence
@pytest.mark.parametrize("env_id", ["WamReach4-v0", "WamReach7-v0"])
@pytest.mark.parametrize("probe,first_step", [({"torque_noise_std": 1e6}, 1), (PULSE_1E7, 51)], ids=["noise1e6", "pulse1e7"])
def test_divergence_is_detected_on_the_step_it_happens(env_id, probe, first_step, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    env = gym.make(env_id)
    _, info = env.reset(seed=0, options={"perturbations": probe})
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for _ in range(800):
            obs, reward, terminated, truncated, step_info = env.step(info["u_init"])
            if terminated:
                break
    assert terminated and not truncated and step_info["diverged"] is True
    assert env.unwrapped.step_index == first_step  # the pulse starts at 0.1 s = step 50: caught on that step
    assert "speed" in step_info["diverged_reason"] or "MuJoCo" in step_info["diverged_reason"]
    assert np.isfinite(reward) and np.isfinite(step_info["total_cost"])
    assert [type(w.message) for w in rec] == [DivergenceWarning]  # one warning, MuJoCo's message folded into it
    assert "diverged at step" in str(rec[0].message)
    with pytest.raises(RuntimeError, match="diverged"):
        env.step(info["u_init"])
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT
    assert capfd.readouterr().out == ""  # MuJoCo printed nothing


def test_mujoco_instability_is_reported_with_its_message(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    env = gym.make("WamReach7-v0")
    _, info = env.reset(seed=0, options={"perturbations": {"torque_noise_std": 1e9}})
    with pytest.warns(DivergenceWarning, match="MuJoCo flagged"):
        *_, terminated, _, step_info = env.step(info["u_init"])
    assert terminated and "bad qacc" in step_info["diverged_reason"] and "QACC" in step_info["diverged_reason"]
    assert list(tmp_path.iterdir()) == [] and capfd.readouterr().out == ""


def test_mujoco_message_handler_is_process_global_safe():
    """The handler keeps a callback installed before it as its target, captures per thread, and uninstalls."""
    import mujoco

    from wam_ofc_gym import mjlog

    got = []
    mjlog.uninstall()
    try:
        mujoco.set_mju_user_warning(got.append)
        mjlog.install()
        mjlog.install()  # idempotent
        assert mujoco.get_mju_user_warning() is mjlog._handler
        with mjlog.capture() as captured:
            mjlog._handler("inside")
        mjlog._handler("outside")
        assert captured == ["inside"] and got == ["outside"]
        mjlog.uninstall()
        assert mujoco.get_mju_user_warning() == got.append
    finally:
        mujoco.set_mju_user_warning(None)
        mjlog.install()
    with pytest.warns(mjlog.MujocoWarning, match="MuJoCo: plain"):
        mjlog._handler("plain")


def test_diverged_episode_metrics_say_so_and_sane_ones_do_not():
    class Hold:
        def reset(self, obs, info=None):
            self.g = info["u_init"]

        def act(self, obs):
            return self.g

    with pytest.warns(DivergenceWarning):
        traj = run_episode(gym.make("WamReach4-v0"), Hold(), seed=0, options={"perturbations": PULSE_1E7})
    assert summarize(traj)["diverged"] == 1.0 and traj.n_steps == 51
    res = run_trials("WamReach4-v0", Hold(), n_trials=2, seed=0, env_kwargs={"frame_skip": 10})
    assert res.aggregate()["diverged"] == {"mean": 0.0, "std": 0.0}
    assert res.trajectories[0].info["diverged"] is False and res.trajectories[0].n_steps == 80


@pytest.mark.parametrize("std", [1e4, 1e8])
def test_absurd_start_speed_noise_is_refused_at_reset(std):
    env = gym.make("WamReach7-v0")
    with pytest.raises(ValueError, match=r"qvel_noise_std must be in \[0, velocity_limits\]"):
        env.reset(seed=0, options={"perturbations": {"qvel_noise_std": std}})
    with pytest.raises(ValueError, match="qvel_noise_std"):
        gym.make("WamReach4-v0", perturbations={"qvel_noise_std": std})


def test_bang_bang_torques_without_armature_are_not_divergence():
    """The divergence bounds leave room: links-only arm, full torques, no false alarm."""
    env = gym.make("WamReach7-v0", armature=False, friction=False, frame_skip=10)
    env.reset(seed=0)
    hi = env.unwrapped.action_space.high
    vmax = 0.0
    for k in range(80):
        *_, terminated, _, info = env.step(hi * (1 if (k // 8) % 2 else -1))
        vmax = max(vmax, float(np.max(np.abs(env.unwrapped.data.qvel))))
    assert terminated and not info["diverged"] and vmax < DIVERGED_SPEED


# ---------------------------------------------------------------------------------------------- 2. reset
def _snapshot(env):
    u = env.unwrapped
    return (u.state(), u.step_index, u.target.pos.copy(), u.np_random.bit_generator.state, u._perturbations)


@pytest.mark.parametrize("options,exc,fragment", [
    ({"q0": [9.0, 9.0, 9.0, 9.0]}, ValueError, "outside the joint ranges"),
    ({"target": [2.0, 0.0, 0.0]}, ValueError, "reaches"),
    ({"perturbations": {"qpos_noise_std": 3.0}}, ValueError, "qpos_noise_std"),
    ({"perturbations": {"force_pulses": [{"body": "link9"}]}}, ValueError, "not a body"),
    ({"target": [0.3, "a", 0.2]}, TypeError, "target must be a name, a (3,) position (m)"),
    ("left", TypeError, "did you mean options={'target': 'left'}"),
])
def test_failed_reset_leaves_the_env_exactly_as_before(options, exc, fragment):
    env, twin = gym.make("WamReach4-v0", perturbations={"torque_noise_std": 0.3}), gym.make("WamReach4-v0", perturbations={"torque_noise_std": 0.3})
    acts = np.random.default_rng(0).normal(0, 3, size=(40, 4))
    for e in (env, twin):
        e.reset(seed=1, options={"target": "left"})
        for a in acts[:20]:
            e.step(a)
    before = _snapshot(env)
    with pytest.raises(exc, match=re.escape(fragment)):
        env.reset(seed=99, options=options)
    after = _snapshot(env)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[2], after[2])
    assert (before[1], before[3]) == (after[1], after[3]) and before[4] is after[4]
    for a in acts[20:]:  # and it continues bit for bit like the env that never saw the bad reset
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_failed_first_reset_through_gym_make_does_not_break_the_env():
    env = gym.make("WamReach4-v0")
    with pytest.raises(ValueError, match="outside the joint ranges"):
        env.reset(options={"q0": [9.0, 9.0, 9.0, 9.0]})
    env.reset(seed=0)
    _, reward, terminated, *_ = env.step(np.zeros(4))
    assert np.isfinite(reward) and not terminated


@pytest.mark.parametrize("horizon,frame_skip", [(1000, 1), (400, 5), (800, 16)])
def test_the_episode_lasts_its_horizon_for_any_horizon_and_frame_skip(horizon, frame_skip):
    env = gym.make("WamReach4-v0", horizon=horizon, frame_skip=frame_skip, friction=False)
    _, info = env.reset(seed=0)
    n = 0
    while True:
        n += 1
        *_, terminated, truncated, step = env.step(info["u_init"])
        if terminated or truncated:
            break
    assert (n, terminated, truncated) == (horizon // frame_skip, True, False)
    assert "total_cost" in step and "target_error" in step


# ---------------------------------------------------------------------------------------------- 3. copies
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("raw", [False, True], ids=["made", "raw"])
def test_copy_and_pickle_of_a_stepped_env_step_identically(how, raw, rng):
    pert = {"torque_noise_std": 0.5, "obstacle": True,
            "force_pulses": [{"body": "link3", "force": (5.0, 0, 0), "start": 0.1, "duration": 0.1}]}
    env = gym.make("WamReach4-v0", perturbations=pert)
    env = env.unwrapped if raw else env
    _, info = env.reset(seed=3, options={"target": "random"})
    for _ in range(40):
        env.step(info["u_init"] + rng.normal(size=4))
    clone = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.step_index == 40 and clone.unwrapped is not env.unwrapped
    for a in info["u_init"] + rng.normal(size=(60, 4)):
        o1, r1, t1, _, i1 = env.step(a)
        o2, r2, t2, _, i2 = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, i1["contact_force"]) == (r2, t2, i2["contact_force"])


def test_raw_env_steps_before_its_first_reset():
    env = gym.make("WamReach4-v0").unwrapped
    obs, reward, terminated, _, info = env.step(env.gravity_compensation())
    np.testing.assert_allclose(obs[:4], env.arm.q0, atol=1e-3)  # it starts at q0 at rest
    assert np.isfinite(reward) and info["step_index"] == 1


# ---------------------------------------------------------------------------------------------- 4. arguments
@pytest.mark.parametrize("kwargs,exc,fragment", [
    ({"velocity_limits": [np.nan] * 4}, ValueError, "velocity_limits must be an array of shape (4,)"),
    ({"frame_skip": True}, TypeError, "frame_skip must be an integer"),
    ({"frame_skip": 3}, ValueError, "must divide horizon (800)"),
    ({"armature": "no"}, TypeError, "armature must be True or False"),
    ({"friction": 1}, TypeError, "friction must be True or False"),
    ({"width": -1}, ValueError, "width must be an integer in [1, 16384]"),
    ({"dof": 7}, ValueError, "contradicts the env id 'WamReach4-v0'"),
    ({"cost_weights": {"w_p": "1"}}, TypeError, "cost weight w_p must be a number"),
    ({"cost_weights": {"K_s": 2.5}}, TypeError, "cost weight K_s must be an integer"),
    ({"perturbations": {"torque_noise_std": "big"}}, TypeError, "torque_noise_std must be numbers"),
    ({"perturbations": {"torque_noise_std": -1.0}}, ValueError, "torque_noise_std must be numbers, finite >= 0"),
    ({"perturbations": {"force_pulses": [{"force": (1.0, 2.0)}]}}, ValueError, "ForcePulse.force must be an array of shape (3,)"),
    ({"q0": [0.0, "a", 0.0, 0.0]}, TypeError, "q0 must be an array of shape (4,)"),
])
def test_bad_env_arguments_name_the_argument_and_the_range(kwargs, exc, fragment):
    with pytest.raises(exc) as e:
        gym.make("WamReach4-v0", **kwargs)
    assert fragment in str(e.value)


def test_bad_actions_and_options():
    env = gym.make("WamReach4-v0")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="real numbers .* complex128"):
        env.step(np.array([1j, 0, 0, 0]))
    with pytest.raises(TypeError, match="real numbers .* bool"):
        env.step([True] * 4)
    with pytest.raises(TypeError, match="reset options must be a dict"):
        env.reset(options="left")


def test_action_bounds_are_the_applied_clip_bit_for_bit():
    for env_id in wam_ofc_gym.ENV_IDS:
        u = gym.make(env_id).unwrapped
        assert u.action_space.dtype == np.float64
        np.testing.assert_array_equal(u.action_space.high, u.model.actuator_ctrlrange[:, 1])
        np.testing.assert_array_equal(u.action_space.low, u.model.actuator_ctrlrange[:, 0])
    env = gym.make("WamReach4-v0")
    hi = env.unwrapped.action_space.high
    env.reset(seed=0)
    at = env.step(hi)[4]["torque"]
    env.reset(seed=0)
    past = env.step(np.nextafter(hi, np.inf))[4]["torque"]
    np.testing.assert_array_equal(at, past)
    np.testing.assert_array_equal(at, hi)
    assert env.unwrapped.action_space.contains(at)


# ---------------------------------------------------------------------------------------------- 5. policy files
def _synthetic_policy(env_id="WamReach4-v0", frame_skip=1) -> ILQGPolicy:
    """A policy with a hand-made plan (hold g(q0), PD gains): saving and loading need no solve."""
    env = gym.make(env_id, frame_skip=frame_skip)
    pol = ILQGPolicy(env)
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    nq = u.model.nq
    x0 = np.concatenate([info["q0"], np.zeros(nq)])
    K = np.zeros((pol.N, nq, 2 * nq))
    K[:, :, :nq] = -20.0 * np.eye(nq)
    K[:, :, nq:] = -2.0 * np.eye(nq)
    plan = Plan(xs=np.tile(x0, (pol.N + 1, 1)), us=np.tile(info["u_init"], (pol.N, 1)), K=K, x0=x0,
                target=u.target, dt=pol.plan_dt, cost=1.0,
                stats={"iterations": 0, "status": "synthetic", "converged": True, "solve_time": 0.0})
    pol._store(_task_key(x0, u.target), plan)
    pol.plan = plan
    return pol


@pytest.fixture(scope="module")
def saved_policy(tmp_path_factory):
    path = _synthetic_policy().save(tmp_path_factory.mktemp("pol") / "p.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in ("xs", "us", "K")}
        meta = json.loads(str(z["metadata"]))
    return path, meta, arrays


def _variant(tmp_path, meta, arrays, **changes):
    meta, arrays = dict(meta), dict(arrays)
    for key, value in changes.items():
        if key in arrays:
            arrays[key] = value
        elif value is KeyError:
            meta.pop(key)
        else:
            meta[key] = value
    path = tmp_path / "variant.npz"
    np.savez(path, metadata=np.array(json.dumps(meta)), **arrays)
    return path


def test_policy_file_round_trip_without_an_env(saved_policy):
    path, meta, arrays = saved_policy
    pol = ILQGPolicy.load(path)  # makes its own env from the file
    assert pol.env.unwrapped.spec.id == "WamReach4-v0" and pol.plan.N == 800
    np.testing.assert_array_equal(pol.plan.K, arrays["K"])


@pytest.mark.parametrize("change,fragment", [
    ({"frame_skip": KeyError}, "metadata lacks ['frame_skip']"),
    ({"frame_skip": "1"}, "metadata field 'frame_skip' must be an integer"),
    ({"orientation": "no"}, "metadata field 'orientation' must be True or False"),
    ({"target_pos": [float("nan"), 0.0, 0.3]}, "metadata field 'target_pos' must be an array of shape (3,)"),
    ({"target_pos": [0.3, 0.0]}, "metadata field 'target_pos' must be an array of shape (3,)"),
    ({"x0": [0.0] * 5}, "metadata field 'x0' must be an array of shape (8,)"),
    ({"plan_dt": 0.5}, "'plan_dt' is 0.5 s; with frame_skip 1 it must be 0.002 s"),
    ({"cost_weights": {"w_p": "1"}}, "cost weight w_p must be a number"),
    ({"solver": {"max_iter": "many"}}, "ILQGConfig.max_iter"),
    ({"dynamics": {"mass_scale": []}}, "dynamics.mass_scale"),
    ({"env_id": "Nope-v0"}, "metadata field 'env_id' must be one of"),
    ({"kind": "other"}, "is not an ILQG policy file"),
    ({"format": 99}, "has file format 99"),
])
def test_bad_policy_metadata_is_a_value_error_naming_the_field(saved_policy, tmp_path, change, fragment):
    path, meta, arrays = saved_policy
    with pytest.raises(ValueError) as e:
        ILQGPolicy.load(_variant(tmp_path, meta, arrays, **change))
    assert fragment in str(e.value)


def test_bad_policy_arrays_are_refused_before_they_are_used(saved_policy, tmp_path):
    path, meta, arrays = saved_policy
    K = arrays["K"].copy()
    K[3, 0, 0] = 1e300
    with pytest.raises(ValueError, match="feedback gains K up to 1e"):
        ILQGPolicy.load(_variant(tmp_path, meta, arrays, K=K))
    with pytest.raises(ValueError, match=r"member 'us' has shape \(5, 4\), expected \(800, 4\)"):
        ILQGPolicy.load(_variant(tmp_path, meta, arrays, us=np.zeros((5, 4))))
    xs = arrays["xs"].copy()
    xs[0, 0] += 0.1
    with pytest.raises(ValueError, match="xs\\[0\\] is not its start state"):
        ILQGPolicy.load(_variant(tmp_path, meta, arrays, xs=xs))


def test_npz_sizes_are_checked_before_decompression(saved_policy, tmp_path):
    path, meta, arrays = saved_policy
    # a header declaring 10^12 elements (8 TB) in a tiny member
    import io

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**6)})
    bomb = tmp_path / "header.npz"
    with zipfile.ZipFile(bomb, "w") as z, zipfile.ZipFile(path) as src:
        for name in src.namelist():
            z.writestr(name, header.getvalue() + b"\0" * 64 if name == "K.npy" else src.read(name))
    with pytest.raises(ValueError, match=r"member 'K' has shape \(1000000, 1000000\)"):
        ILQGPolicy.load(bomb)
    # a member that inflates far beyond its expected size (zip bomb): refused from the zip directory
    inflating = tmp_path / "inflate.npz"
    with zipfile.ZipFile(inflating, "w", zipfile.ZIP_DEFLATED) as z, zipfile.ZipFile(path) as src:
        for name in src.namelist():
            data = src.read(name)
            z.writestr(name, data + b"\0" * (40 << 20) if name == "xs.npy" else data)
    assert inflating.stat().st_size < 2 << 20
    with pytest.raises(ValueError, match=r"member 'xs' declares \d+ bytes uncompressed"):
        ILQGPolicy.load(inflating)


def test_saved_files_get_the_users_umask(tmp_path):
    old = os.umask(0o027)
    try:
        path = _synthetic_policy().save(tmp_path / "p.npz")
        with atomic_open(tmp_path / "t.txt", "w") as f:
            f.write("x")
    finally:
        os.umask(old)
    assert (path.stat().st_mode & 0o777, (tmp_path / "t.txt").stat().st_mode & 0o777) == (0o640, 0o640)


_SLOW_SAVE = """
import sys, time
from wam_ofc_gym.fileio import atomic_open
with atomic_open(sys.argv[1], "wb") as f:
    f.write(b"half of the new file")
    print("saving", flush=True)
    time.sleep(60)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_save_keeps_the_old_file_and_leaves_no_temporary(tmp_path, sig):
    target = tmp_path / "policy.npz"
    target.write_bytes(b"old")
    child = subprocess.Popen([sys.executable, "-c", _SLOW_SAVE, str(target)], stdout=subprocess.PIPE, env=_child_env())
    assert child.stdout.readline() == b"saving\n"
    child.send_signal(sig)
    assert child.wait(timeout=30) == -sig
    assert target.read_bytes() == b"old"
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp"))
    if sig == signal.SIGTERM:
        assert left == []  # the handler removed it
    else:  # SIGKILL cannot be handled: the leftover is removed by the next save (or by hand)
        assert len(left) == 1 and left[0].startswith(".policy.npz.")
        with atomic_open(target, "wb") as f:
            f.write(b"new")
        assert target.read_bytes() == b"new" and not list(tmp_path.glob("*.tmp"))
        assert remove_stale_temporaries(tmp_path) == []


# ---------------------------------------------------------------------------------------------- 6. SB3 agents
@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    """Untrained PPO and SAC agents on the RL stack (no learning: loading is what is tested), with sidecars."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("torch")
    from stable_baselines3 import PPO, SAC

    from wam_ofc_gym.wrappers import RLEnvSpec, make_rl_env

    tmp = tmp_path_factory.mktemp("agents")
    env = make_rl_env("WamReach4-v0", frame_skip=40, monitor=False)
    out = {}
    for name, cls, kw in (("ppo", PPO, {"n_steps": 16, "batch_size": 8}), ("sac", SAC, {"buffer_size": 100})):
        model = cls("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, **kw)
        model.save(tmp / f"{name}.zip")
        RLEnvSpec("WamReach4-v0", frame_skip=40, algo=name, obs_dim=12, act_dim=4).save(tmp / f"{name}.zip")
        out[name] = tmp / f"{name}.zip"
    return out


class _Touch:
    """A pickled payload: unpickling it creates a file (what a hostile zip would do with a shell command)."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def _rewrite_zip(src: Path, dst: Path, **entries) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "data":
                d = json.loads(data)
                d.update(entries)
                data = json.dumps(d).encode()
            zout.writestr(name, data)
    sidecar = src.with_suffix(".json")
    dst.with_suffix(".json").write_text(sidecar.read_text())
    return dst


def _payload(path):
    import base64

    return {":type:": "<class 'x'>", ":serialized:": base64.b64encode(pickle.dumps(_Touch(path))).decode()}


def test_sb3_agents_load_without_running_code_from_the_file(agents, tmp_path):
    from wam_ofc_gym.policies import SB3Policy

    marker = tmp_path / "pwned"
    evil = _rewrite_zip(agents["ppo"], tmp_path / "evil.zip", lr_schedule=_payload(marker))
    pol = SB3Policy.load(evil)
    assert not marker.exists()
    ref = SB3Policy.load(agents["ppo"], trusted=True)  # the same weights through SB3's own (pickling) load
    obs, info = pol.env.reset(seed=0)
    pol.reset(obs, info)
    ref.reset(obs, info)
    np.testing.assert_array_equal(pol.act(obs), ref.act(obs))
    assert main(["evaluate", str(evil), "--trials", "1", "--no-noise"]) == 0 and not marker.exists()
    SB3Policy.load(evil, trusted=True)  # the explicit opt-in does what SB3 does: it unpickles
    assert marker.exists()


def test_sb3_custom_policy_class_needs_trust(agents, tmp_path):
    from wam_ofc_gym.policies import SB3Policy

    entry = {**_payload(tmp_path / "x"), "__module__": "evil.module", "__init__": "<function Evil.__init__ at 0x1>"}
    with pytest.raises(ValueError, match="policy class evil.module.Evil.*trusted=True"):
        SB3Policy.load(_rewrite_zip(agents["sac"], tmp_path / "custom.zip", policy_class=entry))
    assert not (tmp_path / "x").exists()


def test_sb3_agent_with_a_torch_activation_loads_without_unpickling(tmp_path):
    """policy_kwargs with activation_fn=ReLU are pickled by SB3; the safe loader rebuilds them from the dump
    (same actions as SB3's own load), and refuses a class it does not know, naming the entry."""
    import torch
    from stable_baselines3 import PPO

    from wam_ofc_gym.policies import SB3Policy
    from wam_ofc_gym.wrappers import RLEnvSpec, make_rl_env

    env = make_rl_env("WamReach4-v0", frame_skip=40, monitor=False)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=16, batch_size=8,
                policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.ReLU, "log_std_init": -2.0})
    model.save(tmp_path / "relu.zip")
    RLEnvSpec("WamReach4-v0", frame_skip=40, algo="ppo", obs_dim=12, act_dim=4).save(tmp_path / "relu.zip")
    pol, ref = SB3Policy.load(tmp_path / "relu.zip"), SB3Policy.load(tmp_path / "relu.zip", trusted=True)
    assert isinstance(pol.model.policy.mlp_extractor.policy_net[1], torch.nn.ReLU)
    assert float(pol.model.policy.log_std.detach()[0]) == -2.0
    obs, info = pol.env.reset(seed=0)
    pol.reset(obs, info)
    ref.reset(obs, info)
    np.testing.assert_array_equal(pol.act(obs), ref.act(obs))
    marker = tmp_path / "pwned"
    data = json.loads(zipfile.ZipFile(tmp_path / "relu.zip").read("data"))["policy_kwargs"]
    for name, value in (("activation_fn", "<class 'evil.Act'>"), ("features_extractor_class", "<class 'evil.X'>")):
        entry = {**data, **_payload(marker), ":type:": "<class 'dict'>", name: value}
        with pytest.raises(ValueError, match=rf"policy_kwargs\['{name}'\].*trusted=True"):
            SB3Policy.load(_rewrite_zip(tmp_path / "relu.zip", tmp_path / "evil.zip", policy_kwargs=entry))
    assert not marker.exists()


@pytest.mark.parametrize("sidecar,fragment", [
    ({"frame_skip": "40"}, "frame_skip must be an integer"),
    ({"gravity_compensated": "yes"}, "gravity_compensated must be True or False"),
    ({"env_id": 4}, "env_id must be a registered env id"),
    ({"algo": "sac"}, "holds a PPO agent, but its spec says algo 'sac'"),
    ({"wind": 1}, "unknown keys ['wind']"),
    ([1, 2], "must hold a JSON object"),
])
def test_malformed_sidecars_are_value_errors(agents, tmp_path, sidecar, fragment):
    from wam_ofc_gym.policies import SB3Policy

    zip_path = tmp_path / "agent.zip"
    zip_path.write_bytes(agents["ppo"].read_bytes())
    data = json.loads(agents["ppo"].with_suffix(".json").read_text())
    zip_path.with_suffix(".json").write_text(json.dumps({**data, **sidecar} if isinstance(sidecar, dict) else sidecar))
    with pytest.raises(ValueError) as e:
        SB3Policy.load(zip_path)
    assert fragment in str(e.value)


def test_sb3_agent_without_sidecar(agents, tmp_path):
    from wam_ofc_gym.policies import SB3Policy

    plain = tmp_path / "plain.zip"
    plain.write_bytes(agents["sac"].read_bytes())
    with pytest.raises(ValueError, match="give spec="):
        SB3Policy.load(plain)
    pol = SB3Policy.load(plain, gym.make("WamReach4-v0"))  # RescaleAction(gym.make(id)) defaults
    assert (pol.spec.env_id, pol.spec.frame_skip, pol.spec.algo, pol.spec.gravity_compensated) == ("WamReach4-v0", 1, "sac", False)
    pol = SB3Policy.load(plain, spec={"env_id": "WamReach4-v0", "frame_skip": 40})
    assert pol.frame_skip_model == 40 and pol.env.unwrapped.frame_skip == 40


# ---------------------------------------------------------------------------------------------- 7. CLI
@pytest.mark.parametrize("argv,code,fragment", [
    (["solve", "--env", "Nope-v0", "--out", "x.npz"], 2, "unknown env id 'Nope-v0'"),
    (["solve", "--seed", "-1", "--out", "x.npz"], 2, "expected an integer seed >= 0"),
    (["solve", "--frame-skip", "3", "--out", "{tmp}/x.npz"], 1, "must divide horizon (800)"),
    (["solve", "--target", "north", "--out", "{tmp}/x.npz"], 1, "unknown target 'north'"),
    (["solve", "--out", "{tmp}/file.txt/x.npz"], 1, "is not a directory"),
    (["evaluate", "{tmp}/file.txt"], 1, "is not an .npz archive"),
    (["evaluate", "{tmp}/missing.npz"], 1, "no file"),
    (["compare", "--controllers", "ilqg,nope"], 2, "unknown controller(s) ['nope']"),
    (["compare", "--controllers", "ilqg,{tmp}/missing.zip"], 1, "no SB3 agent file or directory"),
    (["reproduce", "--tasks", "bogus", "--out", "{tmp}/out"], 2, "unknown task(s) ['bogus']"),
    (["reproduce", "--rl", "{tmp}/missing.zip", "--out", "{tmp}/out"], 1, "no SB3 agent file or directory"),
    (["reproduce", "--out", "{tmp}/file.txt"], 1, "exists and is not a directory"),
])
def test_cli_errors_are_one_line(argv, code, fragment, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("not a policy")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if code == 2:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
    else:
        assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and fragment in err
    assert not (tmp_path / "out").exists()  # nothing made before the arguments were checked


def test_cli_version_and_exit_status_of_the_real_command():
    run = subprocess.run([sys.executable, "-m", "wam_ofc_gym", "--version"], capture_output=True, text=True,
                         env=_child_env(), timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == f"wam-ofc {wam_ofc_gym.__version__}"
    run = subprocess.run([sys.executable, "-m", "wam_ofc_gym", "evaluate", "/nonexistent.npz"], capture_output=True,
                         text=True, env=_child_env(), timeout=120)
    assert run.returncode == 1 and run.stderr.count("\n") == 1 and "no file" in run.stderr


def test_cli_evaluate_takes_the_frame_skip_from_the_file(tmp_path, capsys):
    path = _synthetic_policy(frame_skip=10).save(tmp_path / "fs10.npz")
    assert main(["evaluate", str(path), "--trials", "1", "--no-noise"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_id"] == "WamReach4-v0" and out["metrics"]["diverged"]["mean"] == 0.0


# ---------------------------------------------------------------------------------------------- 8. one API
def test_one_import_path_and_loaders_make_their_own_env(saved_policy):
    import importlib

    policies = importlib.import_module("wam_ofc_gym.policies")
    from wam_ofc_gym.policies import ILQGPolicy as A, MinJerkPolicy, SB3Policy  # noqa: F401
    from wam_ofc_gym.policies.ilqg import ILQGPolicy as B
    from wam_ofc_gym.policies.min_jerk import MinJerkPolicy as M

    assert A is B and MinJerkPolicy is M and set(policies.__all__) >= {"ILQGPolicy", "MinJerkPolicy", "SB3Policy"}
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        policies.Nope  # noqa: B018
    import inspect

    for cls in (A, SB3Policy):
        assert inspect.signature(cls.load).parameters["env"].default is None
    assert A.load(saved_policy[0]).env.unwrapped.spec.id == "WamReach4-v0"
