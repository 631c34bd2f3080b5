"""Stochastic ILQG on the WAM (issue 16): the policy's control_noise option and the noise study end to end."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from wam_ofc_gym.noise_report import plot_noise_study, render_noise_markdown
from wam_ofc_gym.noise_study import NoiseTask, run_noise_study
from wam_ofc_gym.policies.ilqg import ILQGPolicy


@pytest.fixture(scope="module")
def env4():
    env = gym.make("WamReach4-v0", horizon=200)
    yield env
    env.close()


def test_policy_sigma_zero_is_bitwise_the_deterministic_plan_and_sigma_prices_the_noise(env4):
    obs, info = env4.reset(seed=0, options={"target": "left"})
    plans = {}
    for name, kw in (("default", {}), ("zero", {"control_noise": 0.0}), ("noisy", {"control_noise": 0.5})):
        pol = ILQGPolicy(env4, **kw)
        pol.reset(obs, info)
        plans[name] = pol
    a, b = plans["default"].plan, plans["zero"].plan
    for f in ("xs", "us", "K"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert a.cost == b.cost and plans["zero"].solution.noise_cost == 0.0
    s = plans["noisy"]
    sol = s.solution
    assert sol.converged and s.config.control_noise == 0.5 and sol.noise_cost > 0
    det_cost = s.problem_for(s.plan.target).cost(sol.xs, sol.us)
    assert sol.cost - sol.noise_cost == pytest.approx(det_cost, rel=1e-12)
    assert not np.array_equal(sol.us, a.us)
    with pytest.raises(ValueError, match="control_noise"):
        ILQGPolicy(env4, control_noise=-0.1)


def test_noise_study_small_run_is_seeded_and_renders(tmp_path):
    pytest.importorskip("matplotlib")
    task = NoiseTask("wam4", "WamReach4-v0", ("center", "right"), env_kwargs={"horizon": 200})
    kw = dict(sigmas=(0.5,), tasks=(task,))
    study = run_noise_study(0, 3, **kw)
    again = run_noise_study(0, 3, workers=2, **kw)
    def timeless(row):
        return {**row, "plans": {k: {f: v for f, v in p.items() if f != "solve_time_s"} for k, p in row["plans"].items()}}

    for t in ("center", "right"):  # seeded, independent of the workers (all but the solve times)
        assert timeless(study["tasks"]["wam4"][t]) == timeless(again["tasks"]["wam4"][t])
        e = study["tasks"]["wam4"][t]["sigma"]["0.5"]
        c = e["total_cost"]
        assert c["deterministic"]["n"] == 3 and c["deterministic"]["ci"] > 0
        assert c["paired_difference"]["mean"] == pytest.approx(c["stochastic"]["mean"] - c["deterministic"]["mean"])
        assert set(e["ucm"]) == {"deterministic", "stochastic"}
        plans = study["tasks"]["wam4"][t]["plans"]
        assert plans["deterministic"]["noise_cost"] == 0.0 and plans["0.5"]["noise_cost"] > 0
    json.dumps(study)  # JSON-ready
    assert {c["claim"].split(":")[0] for c in study["checks"]} >= {"4-DoF"}
    md = render_noise_markdown(study)
    assert "| wam4 | center | 0.5 |" in md and "Checks:" in md
    for path in plot_noise_study(study, tmp_path):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="trials"):
        run_noise_study(0, 1, **kw)
    with pytest.raises(ValueError, match="sigmas"):
        run_noise_study(0, 3, sigmas=(0.0,), tasks=(task,))
    with pytest.raises(ValueError, match="workers"):
        run_noise_study(0, 3, workers=0, **kw)
