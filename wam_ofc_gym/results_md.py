"""``results.md``: the reproduction's tables beside the paper's numbers, the receding-horizon study, the claims.

Rendered from the results dict of :func:`wam_ofc_gym.reproduce.reproduce` alone (no simulation).
"""

from __future__ import annotations


def _fmt(mean: float, std: float, digits: int = 3) -> str:
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _header(m: dict) -> list:
    """The run's provenance and settings, one bullet each (``results.json``'s ``meta``)."""
    tp = m.get("trial_perturbations", {})
    variation = "; ".join(
        f"{dof}-DoF: q0 noise {p['qpos_noise_std']:g} rad, q̇0 noise {p['qvel_noise_std']:g} rad/s, torque noise "
        + ", ".join(f"{v:.3g}" for v in p["torque_noise_std"]) + " N·m" for dof, p in sorted(tp.items()))
    git = m.get("git") or {}
    commit = git.get("commit") or "unknown"
    if git.get("dirty"):
        commit += " (with uncommitted changes)"
    versions = ", ".join(f"{k} {v}" for k, v in sorted(m.get("versions", {}).items()))
    machine = m.get("machine") or {}
    load = m.get("loadavg_1min")
    return [f"- {m['n_trials']} trials per controller and target, seed {m['seed']}{' (quick run)' if m.get('quick') else ''}",
            f"- trial variation: {variation}",
            f"- commit {commit}; {versions}",
            f"- machine: {machine.get('platform', 'unknown')}, {machine.get('cpus', '?')} CPUs; wall time "
            f"{m.get('wall_time_s', 0):.0f} s" + (f", 1-minute load at the end {load:.1f}" if load is not None else "")]


def _chatter(a: dict, limit: float) -> str:
    """The chatter flag of one controller row (empty when it does not chatter)."""
    if "sign_flip_fraction" not in a or a["sign_flip_fraction"]["mean"] <= limit:
        return ""
    return (f"**chatters**: torque sign flips on {100 * a['sign_flip_fraction']['mean']:.0f} % of steps (joint "
            f"{a['flip_joint']['mean']:.0f}), on a torque limit {100 * a['limit_fraction']['mean']:.0f} % "
            f"(joint {a['limit_joint']['mean']:.0f})")


def render_markdown(results: dict) -> str:
    """``results.md``: the tables beside the paper's numbers, the receding-horizon study, the figures, and the
    claims."""
    from .reproduce import (BASELINE_DAMPING_CAP, BASELINE_STIFFNESS_CAP, CHATTER_FLIP_FRACTION, CONTROLLERS,
                            PAPER, TASKS)

    m = results["meta"]
    lines = ["# wam-ofc-gym: the paper's section IV in simulation", "", *_header(m), "",
             "The paper's numbers are hardware measurements (10 trials on the real WAM); ours come from the MuJoCo "
             "plant with true Coulomb friction. Energy = sum_k sum_i |u_k(i)| (N m), Fig. 6.",
             f"Minimum-jerk baselines: velocity gain capped at {BASELINE_DAMPING_CAP} M_jj / dt per joint (the printed "
             "D = 500 N m s/rad is unstable in the 2 ms loop for the distal joints; see reproduce.BASELINE_DAMPING_CAP), "
             f"position gain at {BASELINE_STIFFNESS_CAP} M_jj / dt^2 (binding on the 7-DoF wrist only).", ""]
    for key, rows in results["tasks"].items():
        spec = TASKS[key]
        note = ([] if spec.env_id == "WamReach4-v0" else
                ["Baselines on the 7-DoF arm: the printed P = 2000 N m/rad is unstable for the light wrist in the 2 ms "
                 f"loop (P dt^2 / M_77 ~ 21); P is capped at {BASELINE_STIFFNESS_CAP} M_jj / dt^2 "
                 "(reproduce.BASELINE_STIFFNESS_CAP). The paper compares baselines on the 4-DoF arm only.", ""])
        lines += [f"## Table {spec.table}: {spec.env_id}", "", *note,
                  "| target | controller | target error [mm] | paper [mm] | energy [N·m] | paper [N·m] | total cost v* | extra |",
                  "|---|---|---|---|---|---|---|---|"]
        for target, row in rows.items():
            paper = PAPER[key].get(target, {})
            for ctrl in CONTROLLERS + tuple(sorted(c for c in row if c.startswith("rl:"))):
                a = row[ctrl]
                pe = paper.get("target_error_mm") if ctrl == "ilqg" else None
                pn = paper.get("energy_abs") if ctrl == "ilqg" else None
                extra = _chatter(a, CHATTER_FLIP_FRACTION)
                if "yaw_error" in a:
                    extra = (extra + "; " if extra else "") + "ypr " + " / ".join(_fmt(a[n]["mean"], a[n]["std"], 4) for n in ("yaw_error", "pitch_error", "roll_error"))
                    if ctrl == "ilqg" and "yaw_error" in paper:
                        extra += " (paper " + " / ".join(f"{paper[n][0]:.4f}" for n in ("yaw_error", "pitch_error", "roll_error")) + ")"
                lines.append(
                    f"| {target} | {ctrl} | {_fmt(a['target_error_mm']['mean'], a['target_error_mm']['std'])} | "
                    f"{_fmt(*pe) if pe else ''} | {a['energy_abs']['mean']:.0f} ± {a['energy_abs']['std']:.0f} | "
                    f"{f'{pn[0]:.0f} ± {pn[1]:.0f}' if pn else ''} | {_fmt(a['total_cost']['mean'], a['total_cost']['std'], 1)} | "
                    f"{extra} |")
        lines += ["", "ILQG plans (internal model):", "",
                  "| target | iterations (coarse + fine) | paper iterations | solve time [s] | planned error [mm] | cost |",
                  "|---|---|---|---|---|---|"]
        for target, p in results["plans"].get(key, {}).items():
            it = f"{p['coarse_iterations']} + {p['iterations']}" if "coarse_iterations" in p else f"{p['iterations']}"
            lines.append(f"| {target} | {it} | {PAPER[key].get(target, {}).get('iterations', '')} | {p['solve_time']:.1f} | "
                         f"{p['planned_error_mm']:.3f} | {p['cost']:.3f} |")
        lines.append("")
    comp = results.get("compliance")
    if comp:
        lines += ["## Compliance (in the spirit of Fig. 7): a soft obstacle on the 4-DoF reach to the center", "",
                  f"Obstacle {comp['obstacle']}, unknown to every controller; {comp['n_trials']} trials.", "",
                  "| controller | impact force [N] | mean force [N] | peak force [N] | target error [mm] | energy [N·m] |",
                  "|---|---|---|---|---|---|"]
        for ctrl, a in comp["controllers"].items():
            lines.append(f"| {ctrl} | {_fmt(a['impact_force']['mean'], a['impact_force']['std'], 1)} | "
                         f"{_fmt(a['mean_contact_force']['mean'], a['mean_contact_force']['std'], 1)} | "
                         f"{_fmt(a['peak_contact_force']['mean'], a['peak_contact_force']['std'], 1)} | "
                         f"{_fmt(a['target_error_mm']['mean'], a['target_error_mm']['std'], 1)} | {a['energy_abs']['mean']:.0f} |")
        lines.append("")
    lines += _mpc_sections(results)
    if "noise_study" in results:
        from .noise_report import render_noise_markdown

        lines += render_noise_markdown(results["noise_study"]).splitlines() + [""]
    lines += ["## The paper's claims", "", "| claim | held | measured |", "|---|---|---|"]
    for c in results["claims"]:
        lines.append(f"| {c['claim']} | {'yes' if c['held'] else '**no**'} | {c['detail']} |")
    lines += ["", "Figures: fig4_limits.png, fig5_trajectories.png, fig6_comparison.png, table2_wam4.png, "
              "table3_wam7.png, table4_wam7pose.png (those of the tasks run), fig7_compliance.png, fig_mpc_episode.png, noise_gains.png, noise_ucm.png.", ""]
    return "\n".join(lines)


def _study_table(rows: dict, names: dict | None = None) -> list:
    out = ["| task | controller | target error [mm] | final max abs(q̇) [rad/s] | energy [N·m] | total cost v* |",
           "|---|---|---|---|---|---|"]
    for key, row in rows.items():
        for c, a in row.items():
            out.append(f"| {key} | {(names or {}).get(c, c)} | {_fmt(a['target_error_mm']['mean'], a['target_error_mm']['std'], 2)} | "
                       f"{_fmt(a['final_joint_speed']['mean'], a['final_joint_speed']['std'], 4)} | "
                       f"{a['energy_abs']['mean']:.0f} | {_fmt(a['total_cost']['mean'], a['total_cost']['std'], 1)} |")
    return out + [""]


def _mpc_sections(results: dict) -> list:
    """The receding-horizon sections (beyond the paper): per-task plans and replans, the push, the ablation."""
    lines = []
    mpc = results.get("mpc")
    if mpc:
        lines += ["## Receding-horizon ILQG (ilqg_mpc, beyond the paper)", "",
                  "`MPCPolicy(env)`: replans the rest of the reach from the measured state every 10 plant steps "
                  "(3 iterations, warm-started from the previous plan; 20 for the replan from the observed start), rollouts with the plant's true Coulomb "
                  "friction and stops, derivatives from eq. 10 (`wam_ofc_gym/policies/mpc.py`). Its rows are in the "
                  "tables above. Replan times are those of the last trial; the noise-free episode has no trial "
                  "variation.", "",
                  "| task | first plan cost | noise-free executed cost (ratio) | noise-free error [mm] | replans | "
                  "mean / max replan [ms] | start replan [ms] | episode wall time [s] |",
                  "|---|---|---|---|---|---|---|---|"]
        for key, tasks in mpc.items():
            for t, m in tasks.items():
                lines.append(f"| {key} {t} | {m['first_plan_cost']:.1f} | {m['noise_free_cost']:.1f} "
                             f"({m['noise_free_ratio']:.3f}) | {m['noise_free_error_mm']:.2f} | {m['replans']} | "
                             f"{1e3 * m['replan_time_mean_s']:.0f} / {1e3 * m['replan_time_max_s']:.0f} | "
                             f"{1e3 * m['start_replan_s']:.0f} | {m['episode_wall_s']:.1f} |")
        lines.append("")
    push = results.get("push")
    if push:
        p = push["push"]
        lines += ["## A push in mid-reach", "",
                  f"Force {p['force']} N on `{p['body']}` for {1e3 * p['duration']:.0f} ms from t = {p['start']} s, "
                  f"unknown to every controller, on top of the trial variation; center target, {push['n_trials']} trials.",
                  "", *_study_table(push["tasks"])]
    rate = results.get("rate")
    if rate:
        lines += ["## At the RL agents' rate", "",
                  f"4-DoF, frame_skip = {rate['frame_skip']} (50 Hz decisions, a replan at every decision), "
                  f"{rate['n_trials']} trials with the trial variation (the tables' seeds):", "",
                  *_study_table({f"wam4 {t}": {"ilqg_mpc": v} for t, v in rate["targets"].items()})]
    abl = results.get("ablation")
    if abl:
        lines += ["## What carries the receding-horizon result", "",
                  "Center targets with the trial variation, " + f"{abl['n_trials']} trials. Variants: " +
                  "; ".join(f"`{k}`: {v}" for k, v in abl["variants"].items()) + ".", "",
                  *_study_table(abl["tasks"])]
    return lines
