"""bench/joint_stops.py: the plant with and without its joint stops, under the default ILQG plan."""

import importlib.util
import os

PATH = os.path.join(os.path.dirname(__file__), "..", "bench", "joint_stops.py")


def _bench():
    spec = importlib.util.spec_from_file_location("joint_stops_bench", PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_plan_inside_the_range_executes_the_same_without_the_stops():
    rec = _bench().measure("WamReach4-v0", "center")
    assert rec["plan_excess_rad"] == [0.0] * 4  # the 4-DoF center plan keeps the elbow inside its range
    on, off = rec["executed"], rec["executed_without_stops"]
    assert on == off  # the stops never engage: the two episodes are the same, step for step
    assert 0 < rec["plan_cost"] < on["total_cost"] < 1.5 * rec["plan_cost"]
    assert on["error_m"] < 0.005 and on["elbow_max_rad"] < 3.1


def test_the_stops_bind_where_the_plan_passes_the_range(monkeypatch):
    mod = _bench()
    import wam_ofc_gym.policies.ilqg as ilqg

    real = ilqg.ILQGPolicy.solve

    def through_the_stop(self, x0, target):  # the elbow's range narrowed to below the center plan's path
        plan = real(self, x0, target)
        self.env.unwrapped.model.jnt_range[3, 1] = 2.6
        return plan

    monkeypatch.setattr(mod.ILQGPolicy, "solve", through_the_stop)
    rec = mod.measure("WamReach4-v0", "center")
    assert rec["plan_excess_rad"][3] > 0.1 and rec["plan_excess_rad"][:3] == [0.0] * 3
    assert rec["executed"]["elbow_max_rad"] < 2.62 < rec["executed_without_stops"]["elbow_max_rad"]
    assert rec["executed"]["total_cost"] != rec["executed_without_stops"]["total_cost"]
