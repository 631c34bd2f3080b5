"""train/heldout.py: agents against ILQG on the selection's held-out episodes."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]


def test_ratio_summary_counts_the_targets_within_each_ratio():
    """ratio_summary: per-target ratio of trial means, the share of targets at or under 1.2x and 1.5x, the median
    and worst ratio and the worst target, over the targets ILQG reaches; costs of other shapes, or no target
    reached, are a ValueError."""
    from train.heldout import ratio_summary

    ilqg = np.array([[100.0, 100.0], [50.0, 70.0], [200.0, 200.0], [80.0, 120.0]])
    agent = np.array([[110.0, 130.0], [60.0, 84.0], [500.0, 100.0], [150.0, 150.0]])  # 1.2, 1.2, 1.5, 1.5
    targets = np.arange(12.0).reshape(4, 3)
    s = ratio_summary(agent, ilqg, targets)
    assert s["ratios"] == [1.2, 1.2, 1.5, 1.5]
    assert s["share_within_1.2x"] == 0.5 and s["share_within_1.5x"] == 1.0 and s["median_ratio"] == 1.35
    assert s["worst_ratio"] == 1.5 and s["worst_target_m"] == [6.0, 7.0, 8.0]  # the first of the worst
    assert s["ilqg_missed"] == []
    # a target ILQG misses is no reference: out of the shares, median and worst, but its ratio is kept
    m = ratio_summary(agent, ilqg, targets, reached=[True, True, False, True])
    assert m["share_within_1.2x"] == round(2 / 3, 3) and m["median_ratio"] == 1.2 and m["ilqg_missed"] == [2]
    assert m["worst_target_m"] == [9.0, 10.0, 11.0] and m["ratios"] == s["ratios"]
    with pytest.raises(ValueError, match="must both be"):
        ratio_summary(agent[:, :1], ilqg, targets)
    with pytest.raises(ValueError, match="reached must be"):
        ratio_summary(agent, ilqg, targets, reached=[False] * 4)


def test_heldout_scores_the_selection_episodes_against_ilqg(tmp_path):
    """main on a shipped agent: its costs are the ones train.select scored for the same checkpoint (the first
    two held-out targets x 3 noisy trials of guided_wam4_s2's selection, readme_lam1__s2.selection.json), ILQG
    at 500 Hz reaches those targets at a sane cost, the ratios are the cost means' ratios, and --out keeps them."""
    from train.heldout import main

    out = tmp_path / "h.json"
    (rec,) = main([str(ROOT / "agents/guided_wam4_s2.zip"), "--n-targets", "2", "--out", str(out)])
    sel = json.loads((ROOT / "reference/rl/recipe_ablation/readme_lam1__s2.selection.json").read_text())
    (chosen,) = [c for c in sel["candidates"] if c["file"] == sel["selected"]]
    np.testing.assert_allclose(np.ravel(rec["agent_costs"]), chosen["validation_costs"][:6], rtol=1e-6)
    ilqg = np.array(rec["ilqg_costs"])
    assert ilqg.shape == (2, 3) and np.all((ilqg > 50.0) & (ilqg < 200.0)), ilqg
    assert np.all(np.array(rec["ilqg_error_m"]) < 0.02) and rec["ilqg_missed"] == []
    np.testing.assert_allclose(rec["ratios"], np.mean(rec["agent_costs"], 1) / ilqg.mean(1), rtol=1e-3)
    saved = json.loads(out.read_text())
    assert len(saved["targets_m"]) == 2 and saved["agents"][0]["ratios"] == rec["ratios"]


def test_heldout_rejects_bad_arguments(tmp_path, capsys):
    """A missing agent file or --trials 0 is a usage error naming the argument, before any episode runs."""
    from train.heldout import main

    with pytest.raises(SystemExit):
        main([str(tmp_path / "none.zip")])
    assert "agents: no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(ROOT / "agents/guided_wam4_s2.zip"), "--trials", "0"])
    assert "--n-targets and --trials must be >= 1, got 50 and 0" in capsys.readouterr().err
