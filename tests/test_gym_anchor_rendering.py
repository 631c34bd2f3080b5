"""Gymnasium 1.4's ``tests/envs/mujoco/test_mujoco_rendering.py``, adapted to the WamReach env: render modes,
``camera_id`` / ``camera_name``, ``rgbd_tuple``, ``max_geom``, ``default_camera_config``, ``visual_options``,
frame sizes, the errors without a display or OpenGL backend, and ``RecordVideo`` (headless, ``MUJOCO_GL=egl``
from conftest). Frames are small, and each env's model renders without multisampling and shadows (set before
its first frame, when the OpenGL context is made) to keep the file fast with a software renderer."""

import os
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

SMALL = dict(width=48, height=32)
MODES = ["rgb_array", "depth_array", "rgbd_tuple"]


def make(render_mode, **kwargs):
    """A 4-DoF env at seed 0 that renders cheaply (no multisampling, no shadow map, a small offscreen buffer)."""
    env = gym.make("WamReach4-v0", render_mode=render_mode, **{**SMALL, **kwargs})
    cheap(env.unwrapped.model)
    env.reset(seed=0)
    return env.unwrapped


def cheap(model):
    vis = model.vis
    vis.quality.offsamples, vis.quality.shadowsize = 0, 0
    vis.global_.offwidth, vis.global_.offheight = 64, 48


def frames(env):
    out = env.render()
    return out if isinstance(out, tuple) else (out,)


@pytest.fixture(scope="module")
def free():
    """One env per render mode with the default (free) camera, and their first frames."""
    envs = {mode: make(mode) for mode in MODES}
    shots = {mode: frames(e) for mode, e in envs.items()}
    yield envs, shots
    for e in envs.values():
        e.close()


def test_metadata_render_modes():
    env = gym.make("WamReach7-v0")
    assert env.metadata["render_modes"] == ["human", "rgb_array", "depth_array", "rgbd_tuple"]


def test_render_without_a_render_mode_warns_and_returns_none():
    env = gym.make("WamReach4-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None
    assert env.mujoco_renderer._viewers == {}


def test_custom_dimensions():
    env = make("rgb_array", width=12, height=40)
    img = env.render()
    assert img.shape == (40, 12, 3) and img.dtype == np.uint8
    env.close()


def test_camera_id(free):
    """camera_id=0 (the model's ``side`` camera) and camera_name="side" give the same first frames (rgb and
    depth), the free camera (camera_id=-1, the default) others."""
    envs, shots = free
    a, name = make("rgbd_tuple", camera_id=0), make("rgbd_tuple", camera_name="side")
    assert a.mujoco_renderer.camera_id == name.mujoco_renderer.camera_id == 0
    assert envs["rgbd_tuple"].mujoco_renderer.camera_id == -1
    for fa, fn, fc in zip(frames(a), frames(name), shots["rgbd_tuple"]):
        assert (fa == fn).all() and (fa != fc).any()
    a.close()
    name.close()


@pytest.mark.parametrize("kwargs,match", [
    ({"camera_id": 0, "camera_name": "side"}, "camera_id or camera_name, not both"),
    ({"camera_id": 1}, r"camera_id must be -1 \(free camera\) or a camera of the model, 0..0 \(\['side'\]\)"),
    ({"camera_id": -2}, "camera_id"),
    ({"camera_name": "top"}, r"camera_name 'top' is not a camera of the model; allowed: \['side'\]"),
    ({"default_camera_config": {"zoom": 2.0}}, "unknown key"),
    ({"default_camera_config": {"lookat": [0.0, 1.0]}}, "lookat"),
    ({"max_geom": 0}, "max_geom"),
    ({"visual_options": {99: True}}, "visual_options"),
    ({"render_mode": "ascii"}, "render_mode"),
])
def test_bad_render_kwargs_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("WamReach4-v0", **kwargs)


def test_rgbd_tuple_is_rgb_and_depth(free):
    _, shots = free
    (rgb, depth), (rgb_only,), (depth_only,) = shots["rgbd_tuple"], shots["rgb_array"], shots["depth_array"]
    assert rgb.dtype == np.uint8 and rgb.shape == (32, 48, 3)
    assert depth.dtype == np.float32 and depth.shape == (32, 48)
    assert (rgb == rgb_only).all() and (depth == depth_only).all()
    assert rgb.std() > 0 and 0 < depth.min() < depth.max()


def test_max_geom_attribute():
    env = make("rgb_array", max_geom=10)
    assert env.mujoco_renderer.max_geom == 10
    env.render()
    assert env.mujoco_renderer.viewer.scn.maxgeom == 10
    env.close()


def test_default_camera_config_and_visual_options_change_the_frame(free):
    _, shots = free
    base = shots["rgb_array"][0]
    turned = make("rgb_array", default_camera_config={"azimuth": 60.0, "distance": 1.5, "lookat": np.zeros(3)})
    assert (turned.render() != base).any()
    assert turned.mujoco_renderer.viewer.cam.azimuth == 60.0 and turned.mujoco_renderer.viewer.cam.distance == 1.5
    transparent = make("rgb_array", visual_options={mujoco.mjtVisFlag.mjVIS_TRANSPARENT: True}).render()
    assert (transparent != base).any()


def test_human_mode_without_a_display_is_a_python_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(RuntimeError, match="needs a display.*MUJOCO_GL=egl"):
        gym.make("WamReach4-v0", render_mode="human")


def test_unusable_opengl_backend_names_mujoco_gl(monkeypatch):
    env = gym.make("WamReach4-v0", render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    monkeypatch.setenv("MUJOCO_GL", "vulkan")  # read by Gymnasium's renderer when it makes the first context
    with pytest.raises(RuntimeError, match=r"MUJOCO_GL='vulkan' gave no OpenGL context.*set MUJOCO_GL=egl"):
        env.render()


def test_no_opengl_backend_configured_is_a_clear_error_or_renders():
    """MUJOCO_GL unset (and no display): either some backend renders, or the error says to set MUJOCO_GL."""
    code = ("import gymnasium as gym, wam_ofc_gym\n"
            "e = gym.make('WamReach4-v0', render_mode='rgb_array', width=16, height=16); e.reset(seed=0)\n"
            "try:\n    print('shape', e.render().shape)\n"
            "except RuntimeError as x:\n    print('error', x)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                             "WAYLAND_DISPLAY")}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    out = run.stdout.strip().splitlines()[-1]
    assert out == "shape (16, 16, 3)" or (
        out.startswith("error render_mode='rgb_array': MUJOCO_GL is not set") and "set MUJOCO_GL=egl" in out), out


def test_record_video_writes_an_mp4_headless(tmp_path):
    """gymnasium.wrappers.RecordVideo on an rgb_array env (needs the [video] extra: moviepy)."""
    if os.environ.get("CI", "").lower() != "true":  # CI installs the [video] extra: there it must run
        pytest.importorskip("moviepy")
    import imageio.v3 as iio

    env = gym.make("WamReach4-v0", render_mode="rgb_array", width=64, height=48, frame_skip=40)
    cheap(env.unwrapped.model)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda i: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    assert len(env.recorded_frames) == 21  # the reset frame and 20 steps
    env.close()
    videos = sorted(tmp_path.glob("*.mp4"))
    assert len(videos) == 1
    video = iio.imread(videos[0])
    assert video.shape[0] >= 20 and video.shape[1:3] == (48, 64) and video.std() > 0
