"""Smoke tests of bench/ilqg_speed.py's helpers (no solves: a few milliseconds)."""

import importlib.util
import json
import math
import os
import types

import numpy as np
import pytest

from wam_ofc_gym.ilqg import ILQGConfig
from wam_ofc_gym.ilqg.backward import Backward

PATH = os.path.join(os.path.dirname(__file__), os.pardir, "bench", "ilqg_speed.py")


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("ilqg_speed_bench", PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_time_to_within(bench):
    trace = [(0.1, 100.0), (0.2, 10.3), (0.3, 10.05), (0.4, 10.0)]
    assert bench.time_to_within(trace, 10.0) == 0.3  # first cost <= 10.1
    assert bench.time_to_within(trace, 10.0, rel=0.05) == 0.2
    assert bench.time_to_within(trace, 5.0) == math.inf  # never: inf, not None
    assert bench.time_to_within([], 5.0) == math.inf
    assert bench.time_to_reach(trace, 10.0) == 0.4


def test_ratio_and_median_propagate_inf(bench):
    assert bench.ratio(math.inf, 2.0) == math.inf
    assert bench.ratio(math.inf, math.inf) == math.inf
    assert bench.ratio(1.0, math.inf) == 0.0
    assert bench.ratio(1.0, 4.0) == 0.25
    assert bench.median([math.inf, math.inf, 1.0]) == math.inf
    assert bench.interleaved(["a", "b", "c"], 0) == ["a", "b", "c"]
    assert bench.interleaved(["a", "b", "c"], 1) == ["c", "b", "a"]


def test_json_writes_infinity_not_null(bench):
    line = bench.dumps({"t": bench.time_to_within([(0.1, 3.0)], 1.0), "n": np.int64(3), "x": np.float64(0.5)})
    assert "Infinity" in line and "null" not in line
    assert json.loads(line) == {"t": math.inf, "n": 3, "x": 0.5}


def test_ms_per_iteration(bench):
    assert bench.ms_per_iteration([(0.5, 3.0), (0.6, 2.0), (0.8, 1.0)], 1.0, 3) == pytest.approx(150.0)
    assert bench.ms_per_iteration([(0.5, 3.0)], 1.0, 4) == pytest.approx(250.0)


def test_riccati_floors_match_unconstrained_backward(bench, rng):
    """The numpy (and, if built, the native) floor = Backward.run without box and regularisation."""
    N, nx, nu = 6, 4, 2
    A = np.eye(nx) + 0.1 * rng.standard_normal((N, nx, nx))
    B = 0.1 * rng.standard_normal((N, nx, nu))
    Lx = rng.standard_normal((N + 1, nx, nx))
    Lu = rng.standard_normal((N, nu, nu))
    d = types.SimpleNamespace(lx=rng.standard_normal((N + 1, nx)), lu=rng.standard_normal((N, nu)),
                              lxx=np.einsum("tij,tkj->tik", Lx, Lx) + np.eye(nx),
                              luu=np.einsum("tij,tkj->tik", Lu, Lu) + np.eye(nu),
                              lux=0.1 * rng.standard_normal((N, nu, nx)))
    bw = Backward(N, nx, nu, ILQGConfig())
    bw.load(A, B, d)
    zeros = np.zeros((N, nu))
    assert bw.run(0.0, zeros - np.inf, zeros + np.inf, False)
    k, K = bench.numpy_riccati(A, B, d)
    np.testing.assert_allclose(k, bw.KK[:, :, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(K, bw.KK[:, :, 1:], rtol=1e-9, atol=1e-12)
    native = bench.native_riccati()
    if native is not None:
        KK = native(A, B, d)
        np.testing.assert_allclose(KK, bw.KK, rtol=1e-9, atol=1e-12)
