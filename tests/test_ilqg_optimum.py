"""The solver reaches the optimum with its defaults (issue: "a converged and fast ILQG").

* Regression: a short (0.4 s) 4-DoF reach to "left", solved cold from g(q0). The solver of 6b0633a stopped
  there at cost 830.8 after 49 iterations ("converged": an accepted step lowered the cost by < 1e-6
  relative while its regularisation had collapsed to 0); the optimum is 416.6.
* Regression: at a held-out 4-DoF target the coarse-to-fine plan folds the elbow 1.5 rad past its stop (a local
  optimum the plant cannot follow); the default guard solves again from g(q0) and keeps that in-range plan.
* The default plan of ``ILQGPolicy(env)`` on the three 4-DoF paper targets is within 1 % of the best of a
  cold solve, a multi-resolution solve, warm starts from the other paper targets and a long tight solve.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import wam_ofc_gym  # noqa: F401  (registers the envs)
from wam_ofc_gym.ilqg import ILQGConfig, solve
from wam_ofc_gym.policies.ilqg import ILQGPolicy
from wam_ofc_gym.multires import JOINT_RANGE_TOL, leaves_joint_range
from wam_ofc_gym.problem import make_problem, plan_reach, solve_multires, use_multires

TIGHT = ILQGConfig(tol=1e-10, grad_tol=1e-9, max_iter=1000)


def _start(target: str, **env_kwargs):
    env = gym.make("WamReach4-v0", **env_kwargs)
    obs, info = env.reset(seed=0, options={"target": target})
    return env, obs, info, env.unwrapped.state()


def test_regression_short_left_reach_reaches_the_optimum():
    env, _, _, x0 = _start("left", horizon=200)
    p = make_problem(env, threads=1)
    sol = solve(p, x0, p.gravity_guess(x0))
    tight = solve(p, x0, sol.us, TIGHT)
    assert sol.converged, sol.status
    assert math.isfinite(sol.grad_norm) and math.isfinite(sol.expected_reduction)
    assert sol.expected_reduction < ILQGConfig().tol * sol.cost or sol.grad_norm < ILQGConfig().grad_tol
    assert sol.cost < 500.0  # the old stopping rule ended at 830.8
    assert tight.cost <= sol.cost <= tight.cost * (1 + 1e-3)
    env.close()


def test_plan_reach_strategies_and_bad_input():
    env, _, _, x0 = _start("center", horizon=200)
    p = make_problem(env, threads=1)
    assert use_multires(p, x0)  # the 4-DoF arm: 10 ms resolves its friction dynamics
    env7 = gym.make("WamReach7-v0")
    env7.reset(seed=0)
    assert not use_multires(make_problem(env7, threads=1), env7.unwrapped.state())  # the light wrist does not
    cold = plan_reach(p, x0, multires=False)
    assert cold.strategy == "cold" and cold.coarse is None and cold.coarse_iterations == 0
    warm = plan_reach(p, x0, cold.solution.us)
    assert warm.strategy == "warm" and warm.solution.cost <= cold.solution.cost * (1 + 1e-6)
    with pytest.raises(ValueError, match="multires"):
        plan_reach(p, x0, multires="yes")
    env.close()
    env7.close()


#: train.heldout's target 23 (seed 123), where the coarse-to-fine plan left the elbow's range.
THROUGH_THE_STOP = np.array([0.487065, -0.010051, 0.255735])


def test_guard_rejects_a_plan_through_a_joint_stop():
    env, obs, info, x0 = _start(THROUGH_THE_STOP)
    p = make_problem(env, threads=1)
    q_max = env.unwrapped.model.jnt_range[:, 1]
    unguarded = solve_multires(p, x0)  # multires=True as given: no checks
    assert unguarded.solution.xs[:, 3].max() > q_max[3] + 1.0  # the elbow 1.5 rad past its stop
    assert leaves_joint_range(p, unguarded.solution.xs) and not unguarded.range_resolved
    plan = plan_reach(p, x0)  # the default: use_multires, guarded
    assert plan.strategy == "cold after a plan outside the joint range"
    assert not leaves_joint_range(p, plan.solution.xs)
    assert np.all(plan.solution.xs[:, :4] <= q_max + JOINT_RANGE_TOL)
    assert plan.solution.cost < 0.6 * unguarded.solution.cost  # 80.1 against 150.7
    pol = ILQGPolicy(env)  # the policy's default takes the same path and executes what it planned
    pol.reset(obs, info)
    assert pol.plan.stats["range_resolved"] and pol.plan.stats["fine_from"] == "gravity"
    assert pol.plan.cost == pytest.approx(plan.solution.cost, rel=1e-9)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(pol.act(obs))
        done = term or trunc
    assert info["total_cost"] < 1.5 * pol.plan.cost  # the plan through the stop executed at 12,430
    centre = _start("center")
    assert not leaves_joint_range(p, solve_multires(make_problem(centre[0], threads=1), centre[3]).solution.xs)
    env.close()
    centre[0].close()


@pytest.mark.slow
def test_default_policy_plans_are_within_one_percent_of_the_best():
    targets = ("center", "left", "right")
    default, probs = {}, {}
    for tg in targets:
        env, obs, info, x0 = _start(tg)
        pol = ILQGPolicy(env)
        pol.reset(obs, info)
        assert pol.plan.stats["converged"], pol.plan.stats
        default[tg] = pol.plan
        probs[tg] = (make_problem(env, threads=1), x0)
    for tg in targets:
        p, x0 = probs[tg]
        cands = {"cold": solve(p, x0, p.gravity_guess(x0)), "multires": solve_multires(p, x0).solution}
        for other in targets:
            if other != tg:
                cands[f"warm_from_{other}"] = solve(p, x0, default[other].us)
        best_name = min(cands, key=lambda k: cands[k].cost)
        cands["long_tight"] = solve(p, x0, cands[best_name].us, TIGHT)
        best = min(s.cost for s in cands.values())
        costs = {k: round(s.cost, 3) for k, s in cands.items()}
        assert default[tg].cost <= best * 1.01, (tg, default[tg].cost, costs)
        # the plan's cost is the cost of its own rollout on the internal model
        xs = p.rollout(x0, default[tg].us)
        np.testing.assert_allclose(xs, default[tg].xs, atol=1e-9)
