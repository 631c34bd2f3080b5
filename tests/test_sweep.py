"""``wam-ofc sweep``: spec validation, per-job storage and resume, and the same table serial, on a LocalCluster
and on a separate scheduler whose worker is killed mid-sweep."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest
from dask_servers import scheduler_and_workers

from wam_ofc_gym.cli import main
from wam_ofc_gym.rollout import run_trials
from wam_ofc_gym.sweep import expand, sweep

SPEC = {"envs": ["WamReach4-v0"], "targets": ["center", [0.5, -0.1, 0.2]], "controllers": ["ilqg", "min_jerk_a"],
        "seeds": [3, 4], "perturbations": ["trial", "none"]}


def _serial(tmp_path, spec=SPEC):
    out = tmp_path / "serial"
    sweep(spec, out, workers=0, progress=False)
    return (out / "results.csv").read_text()


@pytest.mark.parametrize("change, field", [
    ({"envs": ["WamReach9-v0"]}, "envs[0]"),
    ({"controllers": ["ilqg", "pid"]}, "controllers[1]"),
    ({"controllers": ["missing.zip"]}, "controllers[0]"),
    ({"targets": ["center", "front"]}, "targets[1]"),
    ({"targets": [[0.5, 0.1]]}, "targets[0]"),
    ({"targets": [[3.0, 0.0, 0.0]]}, "targets[0]"),
    ({"targets": [{"random": 0, "seed": 1}]}, "targets[0]"),
    ({"seeds": [1, -2]}, "seeds"),
    ({"seeds": {"trials": 2}}, "seeds"),
    ({"seeds": "0"}, "seeds"),
    ({"perturbations": ["heavy"]}, "perturbations[0]"),
    ({"perturbations": [{"name": "x", "torque_noise_std": -1.0}]}, "perturbations[0]"),
    ({"trials": 3}, "trials"),
    ({"targets": {"WamReach7-v0": ["center"]}}, "targets"),
])
def test_bad_specs_fail_naming_the_field(tmp_path, change, field):
    spec = {**SPEC, **change}
    with pytest.raises((ValueError, TypeError), match=field.replace("[", r"\[").replace("]", r"\]")):
        sweep(spec, tmp_path / "out", workers=0, progress=False)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing made


def test_cli_bad_spec_is_one_line_before_any_job(tmp_path, capsys):
    spec = tmp_path / "s.json"
    spec.write_text(json.dumps({**SPEC, "controllers": ["ilqg", "lqr"]}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "controllers[1]" in err and "min_jerk_a" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit):
        main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "localhost"])


def test_random_targets_and_pose_env_expand_deterministically():
    spec = {"envs": ["WamReach4-v0", "WamReach7Pose-v0"],
            "targets": {"WamReach4-v0": [{"random": 3, "seed": 5}], "WamReach7Pose-v0": ["front", {"random": 2, "seed": 5}]},
            "controllers": ["ilqg", "mpc"], "seeds": {"trials": 2, "seed": 0}}
    jobs = expand(spec)
    assert len(jobs) == (3 + 3) * 2 * 2 and jobs == expand(spec)
    pose = [j for j in jobs if j["env_id"] == "WamReach7Pose-v0" and j["target_label"].startswith("random")]
    assert all(np.asarray(j["target"]["rot"]).shape == (3, 3) for j in pose)
    assert {j["controller"] for j in jobs} == {"ilqg", "ilqg_mpc"}
    first = [j["target"] for j in jobs if j["target_label"] == "random5_0" and j["env_id"] == "WamReach4-v0"]
    assert len({json.dumps(t) for t in first}) == 1 and first[0] != [j["target"] for j in jobs if j["target_label"] == "random5_1"][0]


def test_serial_sweep_matches_run_trials_stores_each_job_and_resumes(tmp_path):
    spec = {"envs": ["WamReach4-v0"], "targets": ["center"], "controllers": ["ilqg", "min_jerk_c"],
            "seeds": {"trials": 2, "seed": 7}}
    out = tmp_path / "s"
    r = sweep(spec, out, workers=0, progress=False)
    assert (r["ran"], r["resumed"]) == (4, 0)
    files = sorted((out / "jobs").glob("*.json"))
    assert len(files) == 4
    mode = files[0].stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    import csv

    rows = list(csv.DictReader((out / "results.csv").open()))
    ilqg = sorted((r for r in rows if r["controller"] == "ilqg"), key=lambda r: int(r["seed"]))
    # the same episodes as run_trials(n=2, seed=7) with the plan of the nominal start
    import gymnasium as gym

    from wam_ofc_gym.policies.ilqg import ILQGPolicy
    from wam_ofc_gym.rollout import trial_seeds

    env = gym.make("WamReach4-v0")
    ref = run_trials(env, ILQGPolicy(env), n_trials=2, seed=7, options={"target": "center"})
    seeds = trial_seeds(7, 2)
    for row in ilqg:
        m = ref.metrics[seeds.index(int(row["seed"]))]
        assert all(float(row[k]) == m[k] for k in m)
    table = (out / "results.csv").read_text()
    files[1].unlink()  # a lost job is run again; the others are skipped
    r2 = sweep(spec, out, workers=0, progress=False)
    assert (r2["ran"], r2["resumed"]) == (1, 3)
    assert (out / "results.csv").read_text() == table
    assert "| WamReach4-v0 | center | min_jerk_c | trial | 2 |" in (out / "summary.md").read_text()


def test_local_cluster_gives_the_serial_table(tmp_path):
    r = sweep(SPEC, tmp_path / "local", workers=2, progress=False, log=lambda s: None)
    assert r["where"] == "local:2" and r["ran"] == 16
    assert (tmp_path / "local" / "results.csv").read_text() == _serial(tmp_path)


def test_remote_scheduler_survives_a_killed_worker_with_the_same_table(tmp_path):
    """A scheduler and two worker processes on 127.0.0.1 (no nanny: a killed worker stays dead); one worker is
    SIGKILLed once the first job is stored; its jobs run on the other and the table is the serial one."""
    pytest.importorskip("distributed")
    with scheduler_and_workers(tmp_path) as (address, procs):
        out = tmp_path / "remote"
        killed = {}

        def kill_one():
            while not killed:
                if len(list((out / "jobs").glob("*.json"))) >= 1:
                    killed["done_before"] = len(list((out / "jobs").glob("*.json")))
                    os.kill(procs[1].pid, signal.SIGKILL)
                    killed["pid"] = procs[1].pid
                time.sleep(0.02)

        watcher = threading.Thread(target=kill_one, daemon=True)
        watcher.start()
        spec = {**SPEC, "seeds": [3, 4, 5]}
        r = sweep(spec, out, scheduler=address, progress=False, log=lambda s: None)
        watcher.join(5)
        assert killed and killed["done_before"] < 24 and procs[1].wait(5) == -signal.SIGKILL
        assert r["where"] == address and r["ran"] == 24
        assert (out / "results.csv").read_text() == _serial(tmp_path, spec)


def test_local_workers_keep_plain_malloc_and_no_profiler(monkeypatch):
    """The LocalCluster's workers run without Dask's MALLOC_TRIM_THRESHOLD_ (glibc's adaptive mmap threshold
    stays on) and without its profiler, but with its one-thread BLAS limit; this process's settings are kept."""
    pytest.importorskip("distributed")
    import dask

    from wam_ofc_gym.cluster import run_jobs

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    got = {}
    names = ["MALLOC_TRIM_THRESHOLD_", "OPENBLAS_NUM_THREADS"]
    run_jobs(os.getenv, names, keys=names, on_result=got.__setitem__, workers=1, progress=False, log=lambda s: None)
    assert got == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1"}
    key = "distributed.worker.profile.enabled"
    run_jobs(dask.config.get, [key], keys=["profile"], on_result=got.__setitem__, workers=1, progress=False,
             log=lambda s: None)
    assert got[key] is False
    assert dask.config.get(key) is True and "MALLOC_TRIM_THRESHOLD_" not in os.environ
