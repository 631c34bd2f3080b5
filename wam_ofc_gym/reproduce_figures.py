"""The reproduction's PNG figures (needs matplotlib, the ``[plot]`` extra), from :func:`~wam_ofc_gym.reproduce.reproduce`'s
``results`` and the figure inputs its jobs returned."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import plots as P
from .noise_report import plot_noise_study
from .reproduce import LABELS, PAPER, CONTROLLERS, TASKS

#: PNG file of each task's table figure.
TABLE_FIGURES = {"wam4": "table2_wam4.png", "wam7": "table3_wam7.png", "wam7pose": "table4_wam7pose.png"}


def write_figures(results: dict, figures: dict, out: str | Path) -> None:
    """Write the figures of what ran into ``out``: Fig. 4, 5, 6, 7, the table figures, the MPC episode and the
    noise study. ``figures``: ``fig5`` (the center plan and trials), ``fig4``, ``compliance``, ``mpc_episode``,
    ``noise`` (job results, each ``None`` if that part did not run)."""
    out = Path(out)
    f5 = figures.get("fig5")
    if f5 is not None:
        P.fig5_trajectories(f5["t_plan"], f5["xs4"], f5["t"], f5["qs"], f5["K"], out / "fig5_trajectories.png",
                            task="WamReach4-v0, center target, trial variation")
    f4 = figures.get("fig4")
    if f4 is not None:
        P.fig4_limits(f4["t"], f4["q_without"], f4["q_with"], f4["q_limits"], out / "fig4_limits.png")
    for key in results["tasks"]:
        if key == "wam4":
            P.fig6_comparison(results["tasks"][key], LABELS, PAPER[key], out / "fig6_comparison.png",
                              controllers=CONTROLLERS,
                              title="Fig. 6: minimum jerk (a)-(d) vs ILQG (and ILQG-MPC), 4-DoF arm, every target")
        P.table_figure(results["tasks"][key], PAPER[key], out / TABLE_FIGURES[key],
                       title=f"Table {TASKS[key].table} ({TASKS[key].env_id}): ILQG and ILQG-MPC, simulation vs paper")
    if figures.get("mpc_episode") is not None:
        P.fig_mpc_episode(figures["mpc_episode"], out / "fig_mpc_episode.png")
    if figures.get("noise") is not None:
        plot_noise_study(figures["noise"], out)
    comp = figures.get("compliance")
    if comp is not None:
        traces = comp["traces"]
        P.fig7_compliance(np.arange(1, len(traces["ilqg"][0]) + 1) * 0.002, traces, out / "fig7_compliance.png",
                          final_error_mm={c: a["target_error_mm"]["mean"] for c, a in comp["controllers"].items()})
