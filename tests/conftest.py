"""Shared fixtures: seeded generators and models."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering (CI installs libegl1 / libosmesa6)

import numpy as np
import pytest

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym.model import load_model


@pytest.fixture
def rng():
    """A seeded generator: tests never draw unseeded numbers."""
    return np.random.default_rng(12345)


@pytest.fixture(params=[4, 7], ids=["4dof", "7dof"])
def dof(request):
    return request.param


@pytest.fixture
def robot_model(dof):
    """Robot-only model, links only (armature and friction off), as the digest's test oracles assume."""
    return load_model(dof, scene=False, armature=False, friction=False)
