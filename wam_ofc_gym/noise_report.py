"""The report of the noise study (:mod:`wam_ofc_gym.noise_study`, issue 16): the issue's checks, the
``results.md`` section and the two figures, all from the JSON-ready dict of
:func:`~wam_ofc_gym.noise_study.run_noise_study`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["noise_checks", "plot_noise_study", "render_noise_markdown"]


def noise_checks(study: dict) -> list:
    """The issue's goals on a :func:`run_noise_study` dict: a list of ``{"claim", "held", "detail"}``."""
    checks = []
    for key, rows in study["tasks"].items():
        dof = {"wam4": "4-DoF", "wam7": "7-DoF"}.get(key, key)
        changes = {(t, s): e["total_cost"]["change_pct"] for t, row in rows.items() for s, e in row["sigma"].items()}
        hi = {k: v for k, v in changes.items() if float(k[1]) >= 0.3}
        if hi:
            checks.append({"claim": f"{dof}: the stochastic plan's mean executed cost is lower at every sigma >= 0.3",
                           "held": all(v < 0 for v in hi.values()),
                           "detail": ", ".join(f"{t} {s}: {v:+.1f} %" for (t, s), v in hi.items())})
        top = {k: v for k, v in changes.items() if k[1] == "0.5"}
        if top:
            checks.append({"claim": f"{dof}: ... by at least 10 % at sigma = 0.5",
                           "held": all(v <= -10.0 for v in top.values()),
                           "detail": ", ".join(f"{t}: {v:+.1f} %" for (t, _), v in top.items())})
        for t, row in rows.items():
            s = max(row["sigma"], key=float)
            u = row["sigma"][s]["ucm"]
            checks.append({
                "claim": f"{dof} {t}: trial-to-trial joint variance is larger in task-irrelevant (UCM) than in "
                         f"task-relevant directions at the end, stochastic plan, sigma = {s}",
                "held": u["stochastic"]["ratio_end"] > 1.0,
                "detail": f"V_UCM / V_ORT at t = T: stochastic {u['stochastic']['ratio_end']:.2f}, deterministic "
                          f"{u['deterministic']['ratio_end']:.2f}; over the second half: "
                          f"{u['stochastic']['ratio_second_half']:.2f} / {u['deterministic']['ratio_second_half']:.2f}"})
    return checks


def _ci(stat: dict, digits: int) -> str:
    return f"{stat['mean']:.{digits}f} ± {stat['ci']:.{digits}f}"


def render_noise_markdown(study: dict) -> str:
    """The study's ``results.md`` section (tables, checks) from a :func:`run_noise_study` dict."""
    m = study["meta"]
    lines = ["## Signal-dependent motor noise: stochastic vs deterministic ILQG (issue 16)", "",
             f"Plant: {m['plant']}; the applied torque is u + sigma u * eps, eps ~ N(0, I) per 2 ms step. "
             f"{m['trials']} trials per row (seed {m['seed']}; both plans see the same noise draws), mean ± 95 % "
             f"CI (Student t). The stochastic plan is ILQGPolicy(env, control_noise=sigma) (Todorov & Li 2005). "
             f"Wall time {m.get('wall_time_s', 0):.0f} s.", "",
             "| task | target | sigma | cost v* det | cost v* stoch | paired change [%] | error [mm] det / stoch "
             "| energy Σ\\|u\\| [N·m] det / stoch |", "|---|---|---|---|---|---|---|---|"]
    for key, rows in study["tasks"].items():
        for t, row in rows.items():
            for s, e in row["sigma"].items():
                c, err, en = e["total_cost"], e["target_error_mm"], e["energy_abs"]
                d = c["paired_difference"]
                pct = 100.0 / c["deterministic"]["mean"]
                lines.append(f"| {key} | {t} | {s} | {_ci(c['deterministic'], 1)} | {_ci(c['stochastic'], 1)} | "
                             f"{c['change_pct']:+.1f} (± {pct * d['ci']:.1f}) | {_ci(err['deterministic'], 2)} / "
                             f"{_ci(err['stochastic'], 2)} | {en['deterministic']['mean']:.0f} / "
                             f"{en['stochastic']['mean']:.0f} |")
    lines += ["", "Plans (internal model): expected cost = deterministic cost + noise term; gains averaged over time.",
              "", "| task | target | plan | expected cost | noise term | iterations (coarse + fine) | solve time [s] | "
              "mean \\|L_P\\| [N·m/rad] | mean \\|L_D\\| [N·m·s/rad] |", "|---|---|---|---|---|---|---|---|---|"]
    for key, rows in study["tasks"].items():
        for t, row in rows.items():
            for name, p in row["plans"].items():
                label = name if name == "deterministic" else f"sigma = {name}"
                it = f"{p['coarse_iterations']} + {p['iterations']}" if p["coarse_iterations"] else f"{p['iterations']}"
                lines.append(f"| {key} | {t} | {label} | {p['expected_cost']:.2f} | {p['noise_cost']:.2f} | {it} | "
                             f"{p['solve_time_s']:.2f} | {p['mean_LP']:.1f} | {p['mean_LD']:.2f} |")
    lines += ["", "Checks:", "", "| check | held | measured |", "|---|---|---|"]
    for c in study["checks"]:
        lines.append(f"| {c['claim']} | {'yes' if c['held'] else '**no**'} | {c['detail']} |")
    lines += ["", "The plant has true Coulomb friction, both plans the smooth friction of eq. 10 (a mismatch the light "
              "7-DoF wrist feels most); `python -m wam_ofc_gym.noise_study --matched` runs the 7-DoF center with "
              "friction off in plant and plans, which separates the effect of the noise from that mismatch.",
              "", "Figures: noise_gains.png (|L_P|, |L_D| over time), noise_ucm.png (V_UCM, V_ORT over time).", ""]
    return "\n".join(lines)


def plot_noise_study(study: dict, out_dir) -> list:
    """Write ``noise_gains.png`` and ``noise_ucm.png`` into ``out_dir`` from a :func:`run_noise_study` dict
    (:func:`wam_ofc_gym.plots.noise_gains`, :func:`wam_ofc_gym.plots.noise_ucm`); returns the paths written."""
    from . import plots as P

    out_dir = Path(out_dir)
    series = study["series"]
    paths = [out_dir / "noise_gains.png", out_dir / "noise_ucm.png"]
    gains = {sr.get("label", name): (np.asarray(sr["t_gains"]), {("deterministic" if plan == "deterministic" else f"stochastic, σ = {plan}"):
                                                (np.asarray(g["LP"]), np.asarray(g["LD"])) for plan, g in sr["gains"].items()})
             for name, sr in series.items()}
    P.noise_gains(gains, paths[0])
    ucm = {sr.get("label", name): (np.asarray(sr["t_ucm"]), {plan: (np.asarray(v["V_ucm"]), np.asarray(v["V_ort"]))
                                            for plan, v in sr["ucm"].items()}) for name, sr in series.items()}
    P.noise_ucm(ucm, paths[1], title=f"Trial-to-trial spread of the joint paths ({study['meta']['trials']} trials, "
                f"plant σ = {max(study['meta']['sigmas']):g}):\nnull space of the hand Jacobian (UCM) vs its row space (ORT)")
    return paths
