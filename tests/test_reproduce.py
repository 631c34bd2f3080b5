"""``wam-ofc reproduce --quick`` end to end, and the other sub-commands on its saved policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wam_ofc_gym.cli import main
from wam_ofc_gym.compare import without_timings
from wam_ofc_gym.metrics import contact_profile
from wam_ofc_gym.reproduce import CONTROLLERS, gain_profile

pytest.importorskip("matplotlib")

FILES = ["results.json", "results.md", "fig4_limits.png", "fig5_trajectories.png", "fig6_comparison.png",
         "table2_wam4.png", "fig7_compliance.png", "fig_mpc_episode.png", "noise_gains.png", "noise_ucm.png",
         "policies/wam4_center.npz"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


def test_quick_reproduce_writes_every_file(quick_run):
    for name in FILES:
        path = quick_run / name
        assert path.is_file() and path.stat().st_size > 0, name
    assert not list(quick_run.glob(".*.tmp"))
    for png in quick_run.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_results_json_schema_and_values(quick_run):
    res = json.loads((quick_run / "results.json").read_text())
    row = res["tasks"]["wam4"]["center"]
    assert set(row) == set(CONTROLLERS)
    for ctrl in CONTROLLERS:
        for metric in ("target_error_mm", "energy_abs", "total_cost", "joint_limit_violation"):
            v = row[ctrl][metric]
            assert set(v) == {"mean", "std"} and np.isfinite(v["mean"]) and v["std"] >= 0
    # ILQG's executed accuracy and the paper's energy claim (c) > ILQG
    assert row["ilqg"]["target_error_mm"]["mean"] < 10.0
    assert row["min_jerk_c"]["energy_abs"]["mean"] > row["ilqg"]["energy_abs"]["mean"]
    assert res["plans"]["wam4"]["center"]["converged"]
    assert res["fig4"]["violation_without"] > res["fig4"]["violation_with"]
    claims = {c["claim"]: c for c in res["claims"]}
    assert len(claims) >= 6 and all(isinstance(c["held"], bool) for c in claims.values())
    md = (quick_run / "results.md").read_text()
    assert "7.576 ± 0.148" in md  # the paper's Table II number beside ours
    assert "| center | ilqg |" in md
    # receding horizon: in the table, its plan honest on the noise-free plant, the push and the ablation
    assert "| center | ilqg_mpc |" in md and "## A push in mid-reach" in md
    assert row["ilqg_mpc"]["total_cost"]["mean"] < row["ilqg"]["total_cost"]["mean"]
    m = res["mpc"]["wam4"]["center"]
    assert abs(m["noise_free_ratio"] - 1.0) < 0.05 and m["replans"] == 79 and m["start_replan_s"] > 0 and m["replan_time_max_s"] > 0
    assert set(res["push"]["tasks"]["wam4"]) == set(CONTROLLERS)
    assert set(res["ablation"]["tasks"]["wam4"]) == {"ilqg", "stiction_plan", "mpc_arctan", "ilqg_mpc"}
    for ctrl in CONTROLLERS:  # the chatter numbers of every row
        assert 0.0 <= row[ctrl]["sign_flip_fraction"]["mean"] <= 1.0


def test_evaluate_and_compare_subcommands(quick_run, tmp_path, capsys):
    policy = quick_run / "policies" / "wam4_center.npz"
    assert main(["evaluate", str(policy), "--trials", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_id"] == "WamReach4-v0" and out["metrics"]["target_error_mm"]["mean"] < 10.0
    assert main(["evaluate", str(policy), "--env", "WamReach7-v0", "--trials", "1"]) == 1
    err = capsys.readouterr().err
    assert "does not match" in err and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main(["compare", "--controllers", "ilqg,nonsense"])
    with pytest.raises(SystemExit):
        main(["reproduce", "--trials", "0"])


def test_gain_profile_and_contact_profile_on_constructed_input():
    N = 800
    K = np.zeros((N, 2, 4))
    K[:, 0, 0] = K[:, 1, 1] = np.r_[np.full(500, 1.0), np.linspace(1.0, 100.0, 300)]
    K[:, 1, 0] = 5.0
    g = gain_profile(K)
    assert g["early_to_late"] == pytest.approx(np.sqrt(1 + 1 + 25) / np.sqrt(2 * 100**2 + 25))
    assert g["largest_offdiag"] == (2, 1)
    assert g["diag_dominance"] == pytest.approx(np.mean(K[:, 0, 0]) / 5.0)
    f = np.zeros(100)
    f[40:60] = np.linspace(10, 1, 20)
    f[90] = 50
    c = contact_profile(f, 0.01, impact_window=0.1)
    assert c["impact_force"] == 10 and c["contact_time"] == pytest.approx(0.21)
    assert c["mean_contact_force"] == pytest.approx(f.mean())
    assert contact_profile(np.zeros(5), 0.01)["impact_force"] == 0.0


def test_quick_run_agrees_with_the_committed_reference(quick_run):
    """The quick run's plans equal the reference's (deterministic) and its executed means lie within the
    reference's spread; a changed number is reported with where it is."""
    from pathlib import Path

    from wam_ofc_gym.compare import compare_results, load_results

    ref = load_results(Path(__file__).resolve().parents[1] / "reference" / "results.json")
    run = load_results(quick_run / "results.json")
    diffs, n = compare_results(run, ref)
    assert n >= 20 and diffs == [], [str(d) for d in diffs]
    run["plans"]["wam4"]["center"]["cost"] *= 1.001
    run["tasks"]["wam4"]["center"]["ilqg_mpc"]["total_cost"]["mean"] += 50.0
    where = {d.where for d in compare_results(run, ref)[0]}
    assert where == {"plans/wam4/center/cost", "tasks/wam4/center/ilqg_mpc/total_cost"}
    with pytest.raises(ValueError, match="not a readable results.json"):
        load_results(quick_run / "missing.json")


def test_quick_reproduce_on_a_local_cluster_gives_the_serial_results(quick_run, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "w2"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-plots", "--workers", "2"]) == 0
    serial = json.loads((quick_run / "results.json").read_text())
    local = json.loads((out / "results.json").read_text())
    assert serial["meta"]["where"] == "serial" and local["meta"]["where"] == "local:2"
    assert without_timings(local) == without_timings(serial)
    assert serial["tasks"]["wam4"]["center"]["ilqg"]["energy_abs"]["mean"] > 0  # the comparison is not vacuous
    assert (out / "policies" / "wam4_center.npz").is_file() and (out / "results.md").is_file()


def test_reproduce_compare_refuses_a_bad_reference_before_running(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--compare", str(tmp_path / "nope.json")]) == 1
    err = capsys.readouterr().err.strip()
    assert "not a readable results.json" in err and len(err.splitlines()) == 1
    assert not out.exists()  # nothing was run or written
