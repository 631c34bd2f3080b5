"""Does planning for signal-dependent motor noise pay? Stochastic against deterministic ILQG (issue 16).

The paper plans with the deterministic part of ILQG only (section II: "we ignore stochasticity"). This
study puts signal-dependent noise in the plant (``Perturbations.control_noise_std = sigma``: the torque
delivered is ``u + sigma u * eps`` per 2 ms step, :mod:`wam_ofc_gym.envs.perturbation`) on top of the
reproduction's trial variation (:func:`~wam_ofc_gym.rollout.trial_perturbations`), and runs on it

* the deterministic plan, ``ILQGPolicy(env)`` (the reproduction's), and
* the stochastic plan for the same sigma, ``ILQGPolicy(env, control_noise=sigma)`` (Todorov & Li 2005,
  :mod:`wam_ofc_gym.ilqg.noise`), which minimises the expected cost under that noise,

for every task of :data:`NOISE_TASKS` and sigma of :data:`NOISE_SIGMAS`, ``trials`` seeded trials each.
Both plans see the very same noise draws in trial ``i`` (the same reset seed: common random numbers), so
the paired difference of their costs has a much tighter confidence interval than either mean.

It reports the executed cost v*, target error and energy (mean and 95 % confidence interval, Student t),
the paired cost change, the gains L_P and L_D over time of the deterministic and the stochastic plans, and
the uncontrolled-manifold analysis of the trial-to-trial spread of the joint paths (Scholz & Schoener
1999; Todorov & Jordan 2002): the variance per degree of freedom of the joint configuration across trials
in the null space of the end-effector Jacobian (task-irrelevant, ``V_UCM``) and in its row space
(task-relevant, ``V_ORT``), :func:`ucm_variances`.

API: :func:`run_noise_study` (a JSON-ready dict); :mod:`wam_ofc_gym.noise_report` renders it
(:func:`~wam_ofc_gym.noise_report.render_noise_markdown`, its ``results.md`` section) and plots it
(:func:`~wam_ofc_gym.noise_report.plot_noise_study`, ``noise_gains.png``, ``noise_ucm.png``).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy import stats

from .envs.perturbation import Perturbations
from .noise_report import noise_checks, plot_noise_study, render_noise_markdown
from .policies.ilqg import ILQGPolicy
from .rollout import run_trials, trial_perturbations

__all__ = ["MATCHED_FRICTIONLESS_TASKS", "NOISE_SIGMAS", "NOISE_TASKS", "NoiseTask", "SERIES_STRIDE", "gain_norms",
           "mean_ci", "noise_perturbations", "run_noise_study", "ucm_variances"]

#: Plant noise levels sigma (dimensionless) of the study.
NOISE_SIGMAS = (0.1, 0.3, 0.5)


@dataclass(frozen=True)
class NoiseTask:
    """One arm of the study.

    Attributes:
        key: results key (``"wam4"``, ``"wam7"``, ...). env_id: the registered env. targets: target names.
        env_kwargs: extra ``gym.make`` kwargs of the plant (e.g. ``{"friction": False}``).
        dynamics: options of both plans' internal model (``ILQGPolicy(dynamics=...)``).
    """

    key: str
    env_id: str
    targets: tuple
    env_kwargs: dict = field(default_factory=dict)
    dynamics: dict = field(default_factory=dict)


#: The study's tasks: the 4-DoF arm's three targets and the 7-DoF center, on the reproduction's plant.
NOISE_TASKS = (NoiseTask("wam4", "WamReach4-v0", ("center", "left", "right")),
               NoiseTask("wam7", "WamReach7-v0", ("center",)))

#: A diagnostic (not in the default run): the 7-DoF center with friction off in both the plant and the plans'
#: model, so that the plan/plant friction mismatch at the light wrist (true Coulomb friction in the plant,
#: the smooth eq. 10 in the model) does not mask the effect of the noise.
MATCHED_FRICTIONLESS_TASKS = (NoiseTask("wam7_frictionless", "WamReach7-v0", ("center",), {"friction": False},
                                        {"friction": False}),)

#: Time series (gains, UCM variances) are stored every this many 2 ms steps.
SERIES_STRIDE = 4

#: The metrics compared: key of :func:`~wam_ofc_gym.metrics.summarize` -> label with unit.
METRICS = {"total_cost": "cost v*", "target_error_mm": "error [mm]", "energy_abs": "energy Σ|u| [N·m]"}


def noise_perturbations(dof: int, sigma: float) -> Perturbations:
    """The study's plant: the reproduction's trial variation (:func:`~wam_ofc_gym.rollout.trial_perturbations`)
    plus signal-dependent control noise ``sigma`` (dimensionless, >= 0) for a ``dof``-joint arm (4 or 7)."""
    return replace(trial_perturbations(dof), control_noise_std=sigma)


def mean_ci(values, level: float = 0.95) -> dict:
    """Mean and the half-width of its two-sided Student-t confidence interval.

    Args:
        values: (n,) samples, n >= 1. level: confidence level in (0, 1).

    Returns:
        ``{"mean", "ci" (half-width; 0 for n = 1), "std" (ddof 1), "n"}`` in the units of ``values``.
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size < 1 or not np.all(np.isfinite(v)):
        raise ValueError(f"values must be >= 1 finite numbers, got {v.size} values")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    n = v.size
    std = float(np.std(v, ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * std / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": float(np.mean(v)), "ci": half, "std": std, "n": n}


def gain_norms(K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frobenius norms over time of the two blocks of ``L_k = [L_P L_D]_k`` (eq. 8).

    Args:
        K: (N, nu, 2 nq) gains, N m/rad (first nq columns) and N m s/rad (last nq).

    Returns:
        ``(|L_P| (N,) N m/rad, |L_D| (N,) N m s/rad)``.
    """
    K = np.asarray(K, dtype=float)
    nq = K.shape[2] // 2
    return np.linalg.norm(K[:, :, :nq], axis=(1, 2)), np.linalg.norm(K[:, :, nq:], axis=(1, 2))


def ucm_variances(q: np.ndarray, cost) -> tuple[np.ndarray, np.ndarray]:
    """Uncontrolled-manifold analysis of the trial-to-trial spread of joint paths (Scholz & Schoener 1999).

    At every sample t, the trials' joint configurations ``q[:, t]`` deviate from their mean ``q_bar_t``; with
    ``J`` the (3, nq) end-effector position Jacobian at ``q_bar_t`` (``cost.ee_pose``), the deviations are
    split into the null space of ``J`` (dimension nq - 3: they leave the hand where it is, task-irrelevant)
    and its row space (dimension 3, task-relevant). The variance per dimension in each is
    ``V = trace(P C P^T) / dim`` with ``C`` the sample covariance (ddof 1) and ``P`` an orthonormal basis.

    Args:
        q: (n_trials, T+1, nq) joint angles, rad (n_trials >= 2).
        cost: a :class:`~wam_ofc_gym.cost.ReachCost` of the arm (its ``ee_pose(q, jacobians=True)``).

    Returns:
        ``(V_UCM (T+1,), V_ORT (T+1,))``, rad^2 per degree of freedom.
    """
    q = np.asarray(q, dtype=float)
    n, T1, nq = q.shape
    if n < 2 or nq <= 3:
        raise ValueError(f"q must be (n_trials >= 2, T+1, nq > 3) joint angles, got shape {q.shape}")
    qm = q.mean(axis=0)
    v_ucm, v_ort = np.empty(T1), np.empty(T1)
    for t in range(T1):
        jacp = cost.ee_pose(qm[t], jacobians=True)[2]
        _, _, vt = np.linalg.svd(jacp)  # rows 0..2: row space, 3..nq-1: null space
        dev = q[:, t] - qm[t]
        ort, ucm = dev @ vt[:3].T, dev @ vt[3:].T
        v_ort[t] = np.sum(ort * ort) / ((n - 1) * 3)
        v_ucm[t] = np.sum(ucm * ucm) / ((n - 1) * (nq - 3))
    return v_ucm, v_ort


def _series(v: np.ndarray) -> list:
    """Every :data:`SERIES_STRIDE`-th sample of ``v`` as a list of floats with 4 significant digits."""
    return [float(f"{x:.4g}") for x in np.asarray(v, dtype=float)[::SERIES_STRIDE]]


def _plan_entry(pol: ILQGPolicy) -> dict:
    """JSON summary of a policy's current plan."""
    sol, plan = pol.solution, pol.plan
    lp, ld = gain_norms(plan.K)
    return {"expected_cost": float(plan.cost), "noise_cost": float(sol.noise_cost),
            "deterministic_cost": float(plan.cost - sol.noise_cost), "iterations": int(plan.stats["iterations"]),
            "coarse_iterations": int(plan.stats.get("coarse_iterations", 0)), "status": plan.stats["status"],
            "solve_time_s": float(plan.stats["solve_time"]), "mean_LP": float(np.mean(lp)),
            "mean_LD": float(np.mean(ld))}


def _compare(det, sto) -> dict:
    """Per-metric mean +- CI of the two plans' trials and the paired change of the cost."""
    out = {}
    for key in METRICS:
        a = np.array([m[key] for m in det.metrics])
        b = np.array([m[key] for m in sto.metrics])
        out[key] = {"deterministic": mean_ci(a), "stochastic": mean_ci(b), "paired_difference": mean_ci(b - a)}
    c = out["total_cost"]
    c["change_pct"] = 100.0 * (c["stochastic"]["mean"] / c["deterministic"]["mean"] - 1.0)
    return out


def _ucm_entry(trajs, cost) -> tuple[dict, np.ndarray, np.ndarray]:
    """UCM numbers of a set of trials: the ratio V_UCM / V_ORT at the end and over the second half."""
    v_ucm, v_ort = ucm_variances(np.stack([tr.q for tr in trajs]), cost)
    half = len(v_ucm) // 2
    entry = {"V_ucm_end": float(v_ucm[-1]), "V_ort_end": float(v_ort[-1]),
             "ratio_end": float(v_ucm[-1] / max(v_ort[-1], 1e-300)),
             "ratio_second_half": float(np.mean(v_ucm[half:]) / max(np.mean(v_ort[half:]), 1e-300))}
    return entry, v_ucm, v_ort


def _run_task(task: NoiseTask, target: str, sigmas: tuple, trials: int, seed: int) -> tuple[dict, dict]:
    """One task and target of :func:`run_noise_study`: its ``tasks[key][target]`` entry and its time series."""
    env = gym.make(task.env_id, **task.env_kwargs)
    try:
        u = env.unwrapped
        dof = int(u.model.nv)
        obs, info = env.reset(seed=seed, options={"target": target})
        det = ILQGPolicy(env, dynamics=task.dynamics)
        det.reset(obs, info)
        row = {"plans": {"deterministic": _plan_entry(det)}, "sigma": {}}
        sr: dict = {"label": f"{task.env_id} {target}" + "".join(f", {k}={v}" for k, v in task.env_kwargs.items()),
                    "gains": {}, "ucm": {}, "t_gains": _series(np.arange(det.plan.N) * det.plan.dt)}
        lp, ld = gain_norms(det.plan.K)
        sr["gains"]["deterministic"] = {"LP": _series(lp), "LD": _series(ld)}
        for sigma in sigmas:
            sto = ILQGPolicy(env, dynamics=task.dynamics, control_noise=sigma)
            sto.reset(obs, info)
            row["plans"][f"{sigma:g}"] = _plan_entry(sto)
            lp, ld = gain_norms(sto.plan.K)
            sr["gains"][f"{sigma:g}"] = {"LP": _series(lp), "LD": _series(ld)}
            plant = noise_perturbations(dof, sigma)
            res = {name: run_trials(env, pol, n_trials=trials, seed=seed, perturbations=plant,
                                    options={"target": target})
                   for name, pol in (("deterministic", det), ("stochastic", sto))}
            entry = _compare(res["deterministic"], res["stochastic"])
            entry["ucm"] = {}
            for name, r in res.items():
                entry["ucm"][name], v_ucm, v_ort = _ucm_entry(r.trajectories, u.cost)
                if sigma == max(sigmas):
                    sr["ucm"][name] = {"V_ucm": _series(v_ucm), "V_ort": _series(v_ort)}
                    sr["t_ucm"] = _series(r.trajectories[0].t)
            row["sigma"][f"{sigma:g}"] = entry
        return row, sr
    finally:
        env.close()


def _run_job(args) -> tuple[dict, dict]:
    """:func:`_run_task` on one tuple of arguments (the process pool's entry point)."""
    return _run_task(*args)


def run_noise_study(seed: int = 0, trials: int = 100, *, sigmas=NOISE_SIGMAS, tasks=NOISE_TASKS,
                    workers: int = 1, progress: bool = False) -> dict:
    """Run the study (module docstring): stochastic vs deterministic ILQG under signal-dependent noise.

    Args:
        seed: master seed; trial i of every (task, sigma, plan) resets with ``trial_seeds(seed, trials)[i]``,
            and the plans are made from the nominal start of ``reset(seed)``.
        trials: trials per (task, target, sigma, plan), >= 2 (default 100, as the issue asks).
        sigmas: plant and plan noise levels, each > 0 (dimensionless).
        tasks: :class:`NoiseTask` s (default :data:`NOISE_TASKS`).
        workers: processes running the (task, target) jobs, >= 1; every job is seeded on its own, so the
            numbers do not depend on it.
        progress: show a tqdm bar (one step per task and target).

    Returns:
        A JSON-ready dict: ``meta`` (seed, trials, sigmas, plant, wall time s), ``tasks[key][target]`` with
        ``plans`` (per plan: expected, noise and deterministic cost, iterations, solve time s, mean |L_P|
        N m/rad, mean |L_D| N m s/rad) and ``sigma[s]`` (per metric ``deterministic``, ``stochastic``,
        ``paired_difference`` as :func:`mean_ci`; ``total_cost.change_pct``; ``ucm`` numbers per plan),
        ``series["<key>_<target>"]`` (time series for :func:`plot_noise_study`, every :data:`SERIES_STRIDE`
        steps) and ``checks`` (:func:`noise_checks`).
    """
    if not isinstance(trials, (int, np.integer)) or isinstance(trials, bool) or trials < 2:
        raise ValueError(f"trials must be an integer >= 2, got {trials!r}")
    if not isinstance(workers, (int, np.integer)) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    sigmas = tuple(float(s) for s in sigmas)
    if not sigmas or any(not (math.isfinite(s) and s > 0) for s in sigmas):
        raise ValueError(f"sigmas must be one or more finite numbers > 0, got {sigmas!r}")
    tasks = tuple(tasks)
    if not tasks or not all(isinstance(t, NoiseTask) for t in tasks):
        raise ValueError(f"tasks must be one or more NoiseTask, got {tasks!r}")
    t0 = time.perf_counter()
    jobs = study_jobs(seed, trials, sigmas, tasks)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc="noise study", unit="task")
    if workers == 1:
        results = []
        for job in jobs:
            results.append(_run_job(job))
            if bar is not None:
                bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=min(int(workers), len(jobs))) as pool:
            futures = [pool.submit(_run_job, job) for job in jobs]
            results = []
            for f in futures:  # in job order: the output does not depend on the completion order
                results.append(f.result())
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    out = assemble_study(jobs, results, seed, trials, sigmas, tasks)
    out["meta"]["wall_time_s"] = time.perf_counter() - t0
    return out


def study_jobs(seed: int, trials: int, sigmas, tasks) -> list[tuple]:
    """The (task, target) jobs of :func:`run_noise_study`, each the argument tuple of one :func:`_run_job`."""
    return [(task, target, tuple(float(s) for s in sigmas), int(trials), int(seed)) for task in tasks
            for target in task.targets]


def assemble_study(jobs: list, results: list, seed: int, trials: int, sigmas, tasks) -> dict:
    """The study dict of :func:`run_noise_study` (without ``meta.wall_time_s``) from its jobs' results, in job
    order (:func:`study_jobs`)."""
    sigmas = tuple(float(s) for s in sigmas)
    out: dict = {"meta": {"seed": int(seed), "trials": int(trials), "sigmas": list(sigmas),
                          "plant": "trial_perturbations(dof) + control_noise_std = sigma",
                          "tasks": {t.key: {"env_id": t.env_id, "env_kwargs": dict(t.env_kwargs),
                                            "dynamics": dict(t.dynamics)} for t in tasks}},
                 "tasks": {}, "series": {}}
    for (task, target, *_), (row, sr) in zip(jobs, results):
        out["tasks"].setdefault(task.key, {})[target] = row
        out["series"][f"{task.key}_{target}"] = sr
    out["checks"] = noise_checks(out)
    return out


def main(argv=None) -> int:
    """``python -m wam_ofc_gym.noise_study [--trials 100] [--seed 0] [--workers 1] [--out DIR] [--matched]``:
    run the study, print its markdown and write ``noise_study.json``, ``noise_study.md`` and the figures
    into ``--out`` (default ``results``); ``--matched`` runs :data:`MATCHED_FRICTIONLESS_TASKS` instead."""
    import argparse
    import json

    from .fileio import atomic_write_text

    ap = argparse.ArgumentParser(prog="python -m wam_ofc_gym.noise_study", description=main.__doc__)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="results")
    ap.add_argument("--matched", action="store_true", help="the frictionless 7-DoF diagnostic")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    study = run_noise_study(a.seed, a.trials, workers=a.workers, progress=False,
                            tasks=MATCHED_FRICTIONLESS_TASKS if a.matched else NOISE_TASKS)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = "noise_study_matched" if a.matched else "noise_study"
    atomic_write_text(out / f"{stem}.json", json.dumps(study, indent=1, sort_keys=True))
    md = render_noise_markdown(study)
    atomic_write_text(out / f"{stem}.md", md)
    if not a.no_plots and not a.matched:
        plot_noise_study(study, out)
    print(md)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
