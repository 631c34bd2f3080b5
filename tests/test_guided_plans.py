"""train/guided.py's teacher plans its targets as independent jobs: the same plans serially and on Dask."""

import numpy as np
import pytest
from dask_servers import scheduler_and_workers

from wam_ofc_gym.wrappers import RLEnvSpec


def test_teacher_plans_serial_equal_a_two_worker_cluster(tmp_path):
    """A scheduler and two workers on 127.0.0.1 (ended by pid); the teacher's plans there are the serial ones
    bit for bit, and the teacher acts from them without solving again."""
    pytest.importorskip("distributed")
    from train.guided import Teacher, teacher_where

    spec = RLEnvSpec(env_id="WamReach4-v0", frame_skip=10, gravity_compensated=True, torque_limit=15.0)
    serial = Teacher(spec, 2, np.random.default_rng(1), workers=0)
    with scheduler_and_workers(tmp_path) as (address, procs):
        remote = Teacher(spec, 2, np.random.default_rng(1), **teacher_where(None, address))
    np.testing.assert_array_equal(serial.targets, remote.targets)
    assert len(remote.plans) == 2 and remote.plan_costs == serial.plan_costs
    for a, b in zip(serial.plans, remote.plans):
        for k in ("xs", "us", "K", "x0"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
    # rollouts use the installed plans: resetting on a target gives its plan object, not a new solve
    for i, t in enumerate(remote.targets):
        obs, info = remote.env.reset(seed=1, options={"target": t, "perturbations": remote.perturbations})
        remote.policy.reset(obs, info)
        assert remote.policy.plan is remote.plans[i]
    with pytest.raises(ValueError, match="workers or scheduler"):
        teacher_where(2, address)
