"""The initialisation library at scale: build (serial = LocalCluster), the checked file format, warm starts."""

import json
import os

import gymnasium as gym
import numpy as np
import pytest

from wam_ofc_gym.cli import main
from wam_ofc_gym.library import build_library, load_library, sample_targets
from wam_ofc_gym.policies.ilqg import ILQGPolicy
from wam_ofc_gym.policies.mpc import MPCPolicy


@pytest.fixture(scope="module")
def lib4(tmp_path_factory):
    lib, info = build_library("WamReach4-v0", 4, seed=3, workers=0, progress=False)
    path = lib.save(tmp_path_factory.mktemp("lib") / "wam4.npz")
    return lib, info, path


def test_build_save_load_round_trip(lib4):
    lib, info, path = lib4
    assert info["count"] == len(lib) == 4 - info["unconverged"] and info["N"] == 800 and info["dt"] == 0.002
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    with np.load(path, allow_pickle=False) as z:  # plain arrays only
        assert z["us"].shape == (len(lib), 800, 4)
    back = load_library(path, gym.make("WamReach4-v0"))
    assert back.meta == lib.meta and len(back) == len(lib)
    for a, b in zip(lib.entries, back.entries):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[3], b[3]) and a[1] is None and b[1] is None
    targets = sample_targets("WamReach4-v0", 4, 3)
    assert [e[0].tolist() for e in lib.entries] == targets[:len(lib)]


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    np.savez(dst, **arrays)
    return dst


def test_load_rejects_bad_files(lib4, tmp_path):
    _, _, path = lib4
    with np.load(path, allow_pickle=False) as z:
        md = json.loads(str(z["metadata"]))
        us = z["us"]
    cases = {
        "format": {"format": np.array("something-else")},
        "version": {"metadata": np.array(json.dumps({**md, "version": 99}))},
        "us": {"us": us[:, :10]},
        "non-finite": {"us": np.where(np.arange(us.size).reshape(us.shape) == 5, np.nan, us)},
        "rotation": {"rot": np.ones((md["count"], 3, 3))},
    }
    for what, change in cases.items():
        with pytest.raises(ValueError, match=what if what != "us" else "'us'"):
            load_library(_rewrite(path, tmp_path / f"{what}.npz", **change))
    np.savez(tmp_path / "obj.npz", format=np.array({"pickled": 1}, dtype=object))  # a pickle inside: never loaded
    with pytest.raises(ValueError, match="dtype"):
        load_library(tmp_path / "obj.npz")
    with pytest.raises(ValueError, match="another model"):
        load_library(path, gym.make("WamReach7-v0"))
    with pytest.raises(ValueError, match="frame_skip"):
        ILQGPolicy(gym.make("WamReach4-v0", frame_skip=5), init=path)
    with pytest.raises(ValueError, match="init must be"):
        ILQGPolicy(gym.make("WamReach4-v0"), init=str(tmp_path / "missing.npz"))


def test_warm_start_from_the_library_matches_the_cold_optimum(lib4):
    lib, _, path = lib4
    env = gym.make("WamReach4-v0")
    near = (lib.entries[0][0] + np.array([0.01, 0.0, 0.0])).tolist()  # 1 cm from an entry
    obs, info = env.reset(seed=0, options={"target": near})
    cold = ILQGPolicy(env)
    cold.reset(obs, info)
    warm = ILQGPolicy(env, init=path)
    warm.reset(obs, info)
    assert warm.plan.stats["warm_start"] and not warm.plan.stats["multires"] and warm.plan.stats["converged"]
    assert warm.plan.cost <= 1.01 * cold.plan.cost
    assert len(warm._library) == len(lib) + 1 and len(lib) == len(load_library(path))  # the policy's own copy grows
    mpc = MPCPolicy(env, init=lib)
    assert mpc.planner.init == "library" and len(mpc.planner._library) == len(lib)


def test_local_cluster_builds_the_same_library(lib4):
    lib, _, _ = lib4
    other, info = build_library("WamReach4-v0", 4, seed=3, workers=2, progress=False, log=lambda s: None)
    assert info["where"] == "local:2" and len(other) == len(lib)
    for a, b in zip(lib.entries, other.entries):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[3], b[3])


def test_cli_library_build(tmp_path, capsys):
    out = tmp_path / "lib"
    assert main(["library", "build", "--env", "WamReach4-v0", "--targets", "2", "--out", str(out), "--workers", "0",
                 "--no-progress"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["saved"] == str(out) + ".npz" and len(load_library(rep["saved"])) == rep["count"]
    for bad in (["--targets", "0"], ["--targets", "2", "--env", "WamReach9-v0"], ["--targets", "2", "--workers", "-1"]):
        with pytest.raises(SystemExit) as e:
            main(["library", "build", "--out", str(out), *bad])
        assert e.value.code == 2


def test_refinement_picks_entries_much_dearer_than_a_neighbour():
    from wam_ofc_gym.library import REFINE_RATIO, _refine_jobs

    jobs = [{"env_id": "WamReach4-v0", "target": [0.5, 0.01 * i, 0.2], "index": i} for i in range(4)]
    costs = [80.0, 150.0, 82.0, 79.0 / REFINE_RATIO]  # entry 1 sits in a poorer optimum; 3 is just within the ratio
    results = {i: {"converged": True, "cost": c, "us": np.full((3, 4), float(i))} for i, c in enumerate(costs)}
    refine = _refine_jobs(jobs, results)
    assert [j["index"] for j in refine] == [1]
    assert np.array_equal(refine[0]["us_init"], results[0]["us"])  # from the cheapest nearby entry
    results[0]["converged"] = False  # unconverged entries are no neighbours
    refine = _refine_jobs(jobs, results)
    assert [j["index"] for j in refine] == [1] and np.array_equal(refine[0]["us_init"], results[2]["us"])


def test_build_stores_each_job_and_a_rerun_resumes(tmp_path, monkeypatch):
    import wam_ofc_gym.library as L

    real, calls = L.solve_job, []

    def failing(job):  # an interrupted build: the solve of target 1 dies, the others finish and are stored
        if job["index"] == 1:
            raise RuntimeError("worker lost")
        calls.append(job["index"])
        return real(job)

    store = tmp_path / "lib.jobs"
    monkeypatch.setattr(L, "solve_job", failing)
    with pytest.raises(RuntimeError, match="library-WamReach4-v0-5-1"):
        build_library("WamReach4-v0", 3, seed=5, workers=0, progress=False, store=store)
    assert sorted(calls) == [0, 2] and sorted(p.name for p in store.iterdir()) == [
        "library-WamReach4-v0-5-0.npz", "library-WamReach4-v0-5-2.npz"]

    def counting(job):
        calls.append(job["index"])
        return real(job)

    calls.clear()
    monkeypatch.setattr(L, "solve_job", counting)
    lib, info = build_library("WamReach4-v0", 3, seed=5, workers=0, progress=False, store=store)
    n_refine = len(calls) - 1
    assert calls[:1] == [1] and info["resumed"] == 2  # only the lost job is solved again (then any refinement)
    (store / "library-WamReach4-v0-5-2.npz").write_bytes(b"torn")  # an unreadable part is solved again
    calls.clear()
    again, info2 = build_library("WamReach4-v0", 3, seed=5, workers=0, progress=False, store=store)
    assert calls == [2] and info2["resumed"] == 2 + n_refine  # the refinement jobs were stored too
    monkeypatch.setattr(L, "solve_job", real)
    fresh, _ = build_library("WamReach4-v0", 3, seed=5, workers=0, progress=False)
    for lib_ in (lib, again):
        assert len(lib_) == len(fresh) and all(np.array_equal(a[3], b[3]) for a, b in zip(lib_.entries, fresh.entries))


def test_library_warm_solves_stop_at_the_library_tolerance(lib4, monkeypatch):
    import wam_ofc_gym.policies.ilqg as P

    lib, _, _ = lib4
    env = gym.make("WamReach4-v0")
    near = (lib.entries[1][0] + np.array([0.0, 0.01, 0.0])).tolist()
    obs, info = env.reset(seed=0, options={"target": near})
    tols, real = [], P.solve
    monkeypatch.setattr(P, "solve", lambda problem, x0, us, config, **kw: tols.append(config.tol) or real(
        problem, x0, us, config, **kw))
    cold = ILQGPolicy(env, multires=False)
    cold.reset(obs, info)
    warm = ILQGPolicy(env, init=lib)
    warm.reset(obs, info)
    tight = ILQGPolicy(env, init=lib, library_tol=1e-4)
    tight.reset(obs, info)
    assert tols == [1e-4, P.LIBRARY_TOL, 1e-4]  # only the warm start from the library is looser
    assert warm.plan.stats["iterations"] <= tight.plan.stats["iterations"]
    assert warm.plan.cost <= 1.01 * cold.plan.cost and warm.plan.stats["converged"]
    for bad in (0.0, 1.0, "x", True):
        with pytest.raises(ValueError, match="library_tol"):
            ILQGPolicy(env, init=lib, library_tol=bad)
