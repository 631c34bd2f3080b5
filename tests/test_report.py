"""The README's measured tables are generated from the committed results (``wam-ofc readme``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from wam_ofc_gym.report import bench_tables, update_readme

ROOT = Path(__file__).resolve().parents[1]


def test_readme_matches_the_committed_results():
    results, bench = ROOT / "reference" / "results.json", ROOT / "reference" / "bench_ilqg.jsonl"
    assert update_readme(ROOT / "README.md", results, bench, check=True), (
        "README.md is stale: run `wam-ofc readme` after `wam-ofc reproduce --out reference` / the bench")


def test_readme_update_rewrites_only_the_blocks(tmp_path):
    readme = tmp_path / "README.md"
    text = (ROOT / "README.md").read_text()
    stale = text.replace("<!-- generated:claims -->\n", "<!-- generated:claims -->\n- a typed, stale line\n", 1)
    readme.write_text(stale)
    args = (readme, ROOT / "reference" / "results.json", ROOT / "reference" / "bench_ilqg.jsonl")
    assert not update_readme(*args, check=True)
    assert readme.read_text() == stale  # --check writes nothing
    assert not update_readme(*args)
    assert readme.read_text() == text
    readme.write_text("no blocks here\n")
    with pytest.raises(ValueError, match="generated:reproduction"):
        update_readme(*args)


def test_bench_table_says_never_for_infinity():
    solver = {"final_cost": 176.0, "iterations": 500, "time_to_1pct_s": math.inf, "ms_per_iteration": 35.0}
    ours = {"final_cost": 168.7, "iterations": 156, "time_to_1pct_s": 4.2, "ms_per_iteration": 25.0}
    line = json.loads(json.dumps({"case": "crocoddyl_peer", "dof": 7, "best_cost": 168.7, "ours": ours,
                                  "fddp": solver, "ratio_time_to_1pct": 0.0, "ratio_per_iteration": 0.71,
                                  "load_avg_1min": 0.5}))
    out = bench_tables([line])
    assert "| 7-DoF (best 168.70) | fddp | 176.00 | 500 | never | 35.0 |" in out
    assert "| 7-DoF (best 168.70) | ours | 168.70 | 156 | 4.20 | 25.0 |" in out
    assert "FDDP reaches ours never" in out  # no time_to_other_final_cost given


def test_throughput_tables_from_bench_lines():
    from wam_ofc_gym.report import throughput_tables

    lines = [{"case": "env_step", "env": "Reacher-v5", "frame_skip": 2, "steps_per_s": 9000, "ratio": 0.51,
              "load1": 1.0},
             {"case": "env_step", "env": "WamReach4-v0", "frame_skip": 1, "steps_per_s": 80000, "ratio": 0.7,
              "python_ratio": 0.2, "load1": 1.5},
             {"case": "vector", "env": "WamReach4-v0", "num_envs": 16, "frame_skip": 10, "steps_per_s": 150000,
              "ratio": 1.25, "ratio_to_sync_python": 2.5, "steps_per_s_2threads": 140000, "load1": 2.0},
             {"case": "ppo", "vec_env": "train_stack_native", "n_envs": 16, "frame_skip": 10,
              "decisions_per_s": 3100.4, "load1": 2.5}]
    out = throughput_tables(lines)
    assert "| Reacher-v5 | 2 | 0.510 | (anchor) | 9000 | 1.00 |" in out
    assert "| WamReach4-v0 | 1 | 0.700 | 0.200 | 80000 | 1.50 |" in out
    assert "| WamReach4-v0 (16) | 10 | 150000 | 1.25 | 2.50 | 140000 | 2.00 |" in out
    assert "| train_stack_native (16, 10) | 3100 | 2.50 |" in out
    assert throughput_tables([]) == ""


def test_library_and_parallel_tables():
    from wam_ofc_gym.report import library_table, parallel_table

    arm = {"env_id": "WamReach4-v0", "library_entries": 500, "held_out": 20, "median_nearest_m": 0.0226,
           "median_cold_s": 0.79, "loadavg_1min": 1.25,
           "default": {"median_s": 0.12, "median_speedup": 6.1, "median_gap": 5e-5, "max_gap": 0.0033, "converged": 19},
           "tight": {"median_s": 0.23, "median_speedup": 3.5}}
    assert ("| WamReach4-v0 | 500 | 23 mm | 0.79 / 0.12 / 0.23 s | **6.1x** (3.5x) | +0.005 %, +0.33 % | 19 of 20 "
            "| 1.2 |") in library_table([arm])
    meta = {"wall_time_s": 600.0, "loadavg_1min": 0.5, "where": "serial", "git": {"commit": "a" * 40}}
    serial = {"meta": meta, "tasks": {"wam4": {"center": {"ilqg": {"total_cost": {"mean": 97.5}}}}}}
    parallel = {"meta": {**meta, "wall_time_s": 300.0, "where": "local:2", "git": {"commit": "b" * 40}},
                "tasks": serial["tasks"]}
    out = parallel_table(serial, parallel)
    assert "| local:2 | 300 s | 0.5 |" in out and "Speed-up 2.00x" in out and "yes, exactly" in out
    changed = {**parallel, "tasks": {"wam4": {"center": {"ilqg": {"total_cost": {"mean": 97.6}}}}}}
    assert "apart from timings: no" in parallel_table(serial, changed)


def test_parallel_why_from_job_times_and_the_overhead_bench():
    """The 2-worker run's explanation: per-job slowdown (sum of job times), the greedy longest-first schedule
    of the serial times (cluster.makespan, worked by hand) and the bench's ratios, every number from its input."""
    from wam_ofc_gym.cluster import makespan
    from wam_ofc_gym.report import parallel_why

    assert makespan([5.0, 4.0, 3.0, 3.0, 3.0], 2) == 10.0  # 5 | 4, then 3 on the 4 (7), on the 5 (8), on the 7 (10)
    assert makespan([3.0, 3.0, 3.0, 4.0, 5.0], 2) == 11.0  # the given order matters: 3|3, 6|3, 6|7, 11|7
    assert makespan([], 2) == 0.0 and makespan([2.0], 3) == 2.0
    serial = {"wall_s": 20.0, "job_s": {"a": 8.0, "b": 6.0, "c": 4.0, "d": 2.0}}
    par = {"wall_s": 13.0, "job_s": {"a": 10.0, "b": 7.5, "c": 5.0, "d": 2.5}}
    ovh = {"task": "wam4", "target": "center", "rounds": 1, "load1": 2.2, "worker_over_process": 0.96,
           "two_processes_over_one": 1.24, "median_job_s": {"process": 53.0, "local1": 51.0, "local1_profiler": 70.0,
                                                            "process2": 65.5, "local2": 75.0}}
    text = parallel_why(serial, par, ovh)
    assert "a job took 1.25x its serial time" in text  # 25 / 20
    assert "would take 10 s (2.00x)" in text  # 8 | 6, then 4 on the 6 (10), 2 on the 8 (10)
    assert "53 s in a plain process, 51 s on one Dask worker (0.96x), 70 s with Dask's profiler (off on" in text
    assert "66 s each (median) in two plain processes (1.24x" in text and "75 s on two workers (1.15x that)" in text
    assert "dask_overhead" not in parallel_why(serial, par, None)
    ovh["median_job_s"]["local1_trim"] = 64.4  # a bench file with the MALLOC_TRIM_THRESHOLD_ case
    assert "70 s with Dask's profiler, 64 s with its `MALLOC_TRIM_THRESHOLD_` (both off" in parallel_why(serial, par, ovh)


def test_recipe_table_reads_the_selection_and_the_recipe_of_each_run(tmp_path):
    """recipe_table: one row per set (index order) and seed, the recipe from the run's resolved arguments (a run
    made before --target-design / --trial-noise / --hard-targets / --augment existed reads as uniform targets, none
    added, no augmented labels and noise-free PPO), the held-out episodes it was scored on ("-" for a selection that did not record them), the
    held-out mean and median of the imitation, the selected candidate (bold) and the last, the selected decisions
    and the wall times of the run's summary.json."""
    from wam_ofc_gym.report_rl import recipe_table

    def cand(name, mean, median):
        return {"file": name, "validation_mean_cost": mean, "validation_median_cost": median}

    (tmp_path / "index.json").write_text(json.dumps({"sets": ["new", "old"]}))
    for name, episodes, args, sel in (
            ("old", {}, {"args": {"total_timesteps": 1200000, "finetune_lr": 3e-5, "finetune_log_std": -3.0}},
             "checkpoints/agent_800000_steps.zip"),
            ("new", {"validation_targets": 50, "validation_trials": 3},
             {"args": {"n_targets": 128, "total_timesteps": 400000, "finetune_lr": 1e-5, "finetune_log_std": -4.0,
                       "target_design": "sobol", "trial_noise": True, "finetune_gae_lambda": 1.0,
                       "hard_targets": 8, "hard_candidates": 96, "augment": 2, "init_from": "/x/base/run/agent_init.zip"},
              "env": {"trial_noise": True}},
             "agent_bc.zip")):
        (tmp_path / f"{name}__s2.args.json").write_text(json.dumps(args))
        (tmp_path / f"{name}__s2.selection.json").write_text(json.dumps({"selected": sel, **episodes, "candidates": [
            cand("agent_bc.zip", 900.4, 120.2), cand("checkpoints/agent_800000_steps.zip", 150.6, 118.0),
            cand("agent.zip", 210.0, 160.4)]}))
    (tmp_path / "old__s2.summary.json").write_text(json.dumps(
        {"wall_time_s": 1500.0, "loadavg_1min": 2.5, "pretrain": {"wall_time_s": 1710.0}}))
    rows = recipe_table(tmp_path).splitlines()[2:]
    assert len(rows) == 2 and rows[0].startswith("| `new` | 2 |") and rows[1].startswith("| `old` | 2 |")
    assert ("| 128 sobol targets + 8 per DAgger round where the student failed (of 96 fresh ones); 2 augmented labels "
            "per visited state; PPO 400k on "
            "noisy episodes, lr 1e-05, log std -4, GAE λ 1; fine-tuned from `base`'s imitation | 50 × 3 |") in rows[0], rows[0]
    assert "| 900 / **900** / 210 | 120 / 120 / 160 | 0k |" in rows[0], rows[0]
    assert ("| 64 uniform targets; PPO 1200k on noise-free episodes, lr 3e-05, log std -3, GAE λ 0.95 | - | "
            "900 / **151** / 210 | 120 / 118 / 160 | 800k | 28.5 + 25.0 min (2.5) |") in rows[1], rows[1]
    assert rows[0].endswith("| 0k | - |"), rows[0]  # no summary.json: no wall time


def test_heldout_table_rows_from_train_heldout_records():
    """heldout_table: one row per agent of train.heldout's output, named by the file's stem, with the episodes'
    seed, ILQG's misses, the shares as percentages, the median and worst ratio, the worst target and the mean cost
    over ILQG's without the missed targets; a test set adds its shares and mean ratio per agent, "-" where it has
    no record of the agent."""
    from wam_ofc_gym.report_rl import heldout_table

    rec = {"agent": "agents/guided_wam4_s9.zip", "held_out": "50 targets x 3 noisy trials", "seed": 123,
           "ilqg_missed": [1], "share_within_1.2x": 0.612, "share_within_1.5x": 0.837, "median_ratio": 1.1049,
           "worst_ratio": 3.7591, "worst_target_m": [0.5847, -0.1564, 0.3459],
           # target 1 is ILQG's miss: left out, so the mean ratio is (110 + 130) / (100 + 100), not 1240 / 300
           "agent_costs": [[100.0, 120.0], [1000.0, 1000.0], [130.0, 130.0]],
           "ilqg_costs": [[100.0, 100.0], [100.0, 100.0], [100.0, 100.0]]}
    rows = heldout_table({"targets_m": [], "agents": [rec]}).splitlines()
    assert len(rows) == 3 and rows[0].startswith("| agent | held-out episodes | ILQG misses |")
    assert rows[2] == ("| `guided_wam4_s9` | 50 targets x 3 noisy trials, seed 123 | 1 | 61 % | 84 % | 1.10 | 3.76 "
                       "(0.585, -0.156, 0.346) | 1.200 |"), rows[2]
    test = {**rec, "seed": 456, "ilqg_missed": [], "share_within_1.2x": 0.5, "share_within_1.5x": 0.75}
    other = {**rec, "agent": "agents/ppo_wam4_s9.zip"}
    rows = heldout_table({"targets_m": [], "agents": [rec, other]}, {"agents": [test]}).splitlines()
    assert rows[0].endswith("| test targets (seed 456): within 1.2× / 1.5× | mean ÷ ILQG's |"), rows[0]
    assert rows[1].count("---") == 10 and rows[2].endswith("| 1.200 | 50 % / 75 % | 4.133 |"), rows[2]
    assert rows[3].endswith("| 1.200 | - | - |"), rows[3]


def test_runs_table_scores_each_run_against_ilqg_on_the_same_episodes(tmp_path):
    """runs_table: one row per run file set; the guard's replaced / dropped counts, DAgger's round-0 teacher cost
    and the range of its student rounds; the selected candidate's held-out shares within 1.2x / 1.5x of ILQG's
    per-target means (ILQG's misses left out, as train.heldout does) and its paper costs over ILQG's v*; "-" for
    what a PPO-only run did not do; a set name may hold a dot (kl0.1)."""
    from wam_ofc_gym.report_rl import runs_table

    sel = {"selected": "checkpoints/agent_200000_steps.zip", "seed": 7, "validation_targets": 3, "validation_trials": 2,
           "candidates": [{"file": "agent_bc.zip", "validation_mean_cost": 1.0, "validation_median_cost": 1.0,
                           "paper_costs": {"center": 1.0}, "validation_costs": [1.0] * 6},
                          {"file": "checkpoints/agent_200000_steps.zip", "validation_mean_cost": 160.4,
                           "validation_median_cost": 150.2, "paper_costs": {"center": 150.0},
                           # per-target means 110, 140, 500 against ILQG's 100: ratios 1.1, 1.4, 5.0
                           "validation_costs": [100.0, 120.0, 130.0, 150.0, 400.0, 600.0]}]}
    (tmp_path / "g0.1__s2.selection.json").write_text(json.dumps(sel))
    (tmp_path / "g0.1__s2.args.json").write_text(json.dumps({"args": {"env_id": "WamReach4-v0"}}))
    pre = {"guarded": [{"action": "replaced"}, {"action": "dropped"}, {"action": "replaced"}],
           "dagger": [{"rollout_mean_cost": 99.94}, {"rollout_mean_cost": 5000.4}, {"rollout_mean_cost": 700.6}]}
    (tmp_path / "g0.1__s2.summary.json").write_text(json.dumps({"pretrain": pre, "decisions": 0, "decisions_per_s": 812.4}))
    heldout = {"targets_m": [[0.5, 0.0, 0.2]] * 3, "agents": [
        {"env_id": "WamReach4-v0", "seed": 7, "held_out": "3 targets x 2 noisy trials", "ilqg_missed": [],
         "ilqg_costs": [[100.0, 100.0]] * 3}]}
    results = {"tasks": {"wam4": {"center": {"ilqg": {"total_cost": {"mean": 100.0}}}}}}
    rows = runs_table([tmp_path], heldout, results).splitlines()
    assert len(rows) == 3
    assert rows[2] == ("| `" + tmp_path.name + "/g0.1` | 2 | 2 / 1 | 99.9 | 701–5000 | 200k | 160 / 150 | 33 % / 67 % "
                       "| 1.50 | 812 |"), rows[2]
    heldout["agents"][0]["ilqg_missed"] = [1]  # the 1.4x target left out: 1 of 2 within 1.2x and within 1.5x
    assert "| 50 % / 50 % |" in runs_table([tmp_path], heldout, results)
    (tmp_path / "g0.1__s2.summary.json").write_text(json.dumps({"decisions": 3000000}))
    heldout["agents"][0]["seed"] = 8  # no held-out record of these episodes
    row = runs_table([tmp_path], heldout, results).splitlines()[2]
    assert row.startswith(f"| `{tmp_path.name}/g0.1` | 2 | - | - | - | 200k |") and row.endswith("| - | 1.50 | - |"), row


def test_kl_table_pairs_each_start_and_seed_across_kl_weights(tmp_path):
    """kl_table: one row per (start, PPO seed) of the runs fine-tuned from an agent file, one column per β, each
    cell the selected / last held-out means and the selected median ("its start" when the start was kept); the
    comparison line averages only the pairs that ran both β = 0 and β; runs from an imitation are left out."""
    from wam_ofc_gym.report_rl import kl_table

    def run(directory, name, seed, beta, init_from, means, selected):
        directory.mkdir(exist_ok=True)
        files = ["agent_bc.zip"] + [f"checkpoints/agent_{k}00000_steps.zip" for k in range(1, len(means))]
        cands = [{"file": f, "validation_mean_cost": m, "validation_median_cost": m - 10.0}
                 for f, m in zip(files, means)]
        (directory / f"{name}__s{seed}.selection.json").write_text(
            json.dumps({"selected": files[selected], "candidates": cands}))
        (directory / f"{name}__s{seed}.args.json").write_text(
            json.dumps({"args": {"seed": seed, "finetune_kl_coef": beta, "init_from": init_from}}))

    plain, kl = tmp_path / "plain", tmp_path / "kl"
    run(plain, "ft", 1, 0.0, "agents/ens_s1.zip", [130.0, 140.0, 150.0], 0)
    run(plain, "ft", 2, 0.0, "agents/ens_s2.zip", [120.0, 110.0, 112.0], 1)
    run(plain, "ft", 3, 0.0, "agents/ens_s3.zip", [125.0, 100.0], 1)  # no β = 0.1 run: not in the comparison
    run(kl, "ft_kl0.1", 1, 0.1, "agents/ens_s1.zip", [130.0, 121.0, 120.0], 2)
    run(kl, "ft_kl0.1", 2, 0.1, "agents/ens_s2.zip", [120.0, 108.0, 118.0], 1)
    run(kl, "imit", 4, 0.1, "runs/x/agent_init.zip", [1.0, 1.0], 1)  # from an imitation: left out
    lines = kl_table([plain, kl]).splitlines()
    assert lines[0] == "| start (its held-out mean) | PPO seed | β = 0 | β = 0.1 |"
    assert lines[2] == "| `ens_s1` (130.0) | 1 | its start / 150.0 (median 120) | 120.0 / 120.0 (median 110) |"
    assert lines[3] == "| `ens_s2` (120.0) | 2 | 110.0 / 112.0 (median 100) | 108.0 / 118.0 (median 98) |"
    assert lines[4] == "| `ens_s3` (125.0) | 3 | 100.0 / 100.0 (median 90) | - |"
    assert lines[-1] == ("β = 0.1 against β = 0 over the 2 (start, PPO seed) pairs that ran both: selected 114.0 "
                         "against 120.0, last 119.0 against 131.0, largest last − selected 10.0 against 20.0.")
