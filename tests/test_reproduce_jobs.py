"""The reproduction's Dask jobs: unique keys, a cost estimate for every job, per-task study jobs merged in order."""

import math

from wam_ofc_gym.reproduce import TASKS
from wam_ofc_gym.reproduce_jobs import expected_cost, job_key, job_list, merge_study


def test_full_job_list_keys_costs_and_study_split():
    jobs = job_list(tuple(TASKS), quick=False, n_trials=10, seed=0)
    keys = [job_key(j) for j in jobs]
    assert len(set(keys)) == len(keys)
    costs = {k: expected_cost(j) for k, j in zip(keys, jobs)}
    assert all(math.isfinite(c) and c > 0 for c in costs.values())
    assert [j["tasks"] for j in jobs if j["kind"] == "ablation"] == [("wam4",), ("wam7",)]
    assert [j["tasks"] for j in jobs if j["kind"] == "push"] == [("wam4",), ("wam7",)]
    # 7-DoF work costs more than the same 4-DoF work; no single job holds half the reproduction
    assert costs["reproduce-task-wam7-center"] > costs["reproduce-task-wam4-center"]
    assert costs["reproduce-ablation-wam7"] > costs["reproduce-ablation-wam4"]
    assert max(costs.values()) < 0.5 * sum(costs.values())
    quick = job_list(("wam4",), quick=True, n_trials=3, seed=0)
    assert [job_key(j) for j in quick if j["kind"] in ("push", "ablation")] == ["reproduce-push-wam4",
                                                                                 "reproduce-ablation-wam4"]


def test_merge_study_keeps_the_job_order():
    parts = [{"n_trials": 2, "tasks": {"wam4": {"a": 1}}}, {"n_trials": 2, "tasks": {"wam7": {"a": 2}}}]
    merged = merge_study(parts)
    assert list(merged["tasks"]) == ["wam4", "wam7"] and merged["tasks"]["wam7"] == {"a": 2}
    assert parts[0]["tasks"] == {"wam4": {"a": 1}}  # the parts are not changed
