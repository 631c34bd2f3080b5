"""``wam-ofc reproduce``: the paper's section IV comparison in simulation, as tables, figures and claim checks.

For every task and target (Table II: 4-DoF center/left/right; Table III: 7-DoF, same targets; Table IV:
7-DoF with orientation, front/down) it

1. plans the reach with ILQG (:class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`) from the nominal start at
   rest, and saves the plan to ``DIR/policies/<task>_<target>.npz``;
2. builds the minimum-jerk baselines (a)-(d) (eqs. 16-17) with ILQG's final posture as end posture and, for
   (b)/(d), the maximum ILQG gains;
3. runs every controller for N seeded trials on the plant (true Coulomb friction) with the trial variation
   :func:`~wam_ofc_gym.rollout.trial_perturbations`, and reports each metric as mean +- std.

It adds Fig. 4 (plans without/with the limit terms of eqs. 13-14), Fig. 5 (plan vs executed trials with
the gains shaded), Fig. 6 (conditions (a)-(d) vs ILQG, center target), a compliance study in the spirit
of Fig. 7 (a soft obstacle on the reach path, unknown to every controller), and checks the paper's
claims numerically.

Solver: every plan is the default :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy`'s with the solver's
default options: the multi-resolution solve of section IV-C (coarse 10 ms, then 2 ms) on the 4-DoF arm, a
direct 2 ms solve from g(q0) on the 7-DoF arm, whose light wrist the 10 ms step does not resolve
(:func:`~wam_ofc_gym.problem.use_multires`); iteration counts (coarse + fine) are reported beside the
paper's.

Outputs (``DIR``): ``results.json``, ``results.md``, ``fig4_limits.png``, ``fig5_trajectories.png``,
``fig6_comparison.png``, ``table2_wam4.png``, ``table3_wam7.png``, ``table4_wam7pose.png``,
``fig7_compliance.png``, ``fig_mpc_episode.png``, ``noise_gains.png``, ``noise_ucm.png``, ``policies/*.npz``.

Beyond the paper: every table has the receding-horizon controller ``ilqg_mpc``
(:class:`~wam_ofc_gym.policies.mpc.MPCPolicy`), with a push study, an ablation, a 50 Hz run and one recorded
episode (:mod:`wam_ofc_gym.mpc_study`), and the stochastic-ILQG study under signal-dependent motor noise
(:mod:`wam_ofc_gym.noise_study`).
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from .envs.perturbation import Obstacle
from .cluster import check_where, run_jobs
from .fileio import atomic_open, atomic_write_text
from .ilqg import solve
from .noise_study import assemble_study
from .policies.ilqg import ILQGPolicy
from .policies.mpc import MPCPolicy
from .policies.min_jerk import condition_policy
from .problem import make_problem, solve_multires
from . import __version__
from .claims import check_claims
from .results_md import render_markdown
from .reproduce_jobs import expected_cost, job_key, job_list, merge_study, run_job
from .rl_agents import rl_agents, rl_controller_name
from .rollout import run_episode, trial_perturbations

#: Result keys of the paper's controllers, in table order (the paper's claims are checked among these).
PAPER_CONTROLLERS = ("min_jerk_a", "min_jerk_b", "min_jerk_c", "min_jerk_d", "ilqg")

#: Result keys of all controllers, in table order: the paper's, then receding-horizon ILQG (beyond the paper,
#: :class:`~wam_ofc_gym.policies.mpc.MPCPolicy` with its defaults).
CONTROLLERS = PAPER_CONTROLLERS + ("ilqg_mpc",)

#: Short labels of the controllers in the figures.
LABELS = {"min_jerk_a": "(a)", "min_jerk_b": "(b)", "min_jerk_c": "(c)", "min_jerk_d": "(d)", "ilqg": "ILQG",
          "ilqg_mpc": "ILQG-MPC", "rl": "RL"}

#: A controller "chatters" when some joint's torque flips sign on more than this fraction of the steps
#: (:func:`~wam_ofc_gym.metrics.torque_saturation`); ``results.md`` flags those rows.
CHATTER_FLIP_FRACTION = 0.1

#: The paper's hardware numbers (mean, std over 10 trials): target error mm, energy sum|u| N m, orientation
#: errors rad, and ILQG iterations.
PAPER = {
    "wam4": {
        "center": {"target_error_mm": (7.576, 0.148), "energy_abs": (8637.0, 15.0), "iterations": 63},
        "left": {"target_error_mm": (9.707, 0.233), "energy_abs": (9746.0, 20.0), "iterations": 89},
        "right": {"target_error_mm": (9.213, 0.273), "energy_abs": (8994.0, 31.0), "iterations": 68},
    },
    "wam7": {
        "center": {"target_error_mm": (5.494, 0.150), "energy_abs": (16254.0, 23.0), "iterations": 74},
        "left": {"target_error_mm": (6.891, 0.175), "energy_abs": (17690.0, 17.0), "iterations": 80},
        "right": {"target_error_mm": (9.210, 0.156), "energy_abs": (16272.0, 21.0), "iterations": 71},
    },
    "wam7pose": {
        "front": {"target_error_mm": (14.672, 0.501), "yaw_error": (0.0024, 0.0011), "pitch_error": (0.0014, 0.0011),
                  "roll_error": (0.0013, 0.0005), "energy_abs": (12485.0, 43.1)},
        "down": {"target_error_mm": (5.538, 0.329), "yaw_error": (0.0035, 0.0027), "pitch_error": (0.0019, 0.0012),
                 "roll_error": (0.0064, 0.0053), "energy_abs": (13271.0, 677.0)},
    },
}


@dataclass(frozen=True)
class TaskSpec:
    """One of the paper's experiments.

    Attributes:
        key: results key ("wam4", "wam7", "wam7pose"). env_id: the registered env. targets: target names.
        table: the paper's table.
    """

    key: str
    env_id: str
    targets: tuple
    table: str


TASKS = {
    "wam4": TaskSpec("wam4", "WamReach4-v0", ("center", "left", "right"), "II"),
    "wam7": TaskSpec("wam7", "WamReach7-v0", ("center", "left", "right"), "III"),
    "wam7pose": TaskSpec("wam7pose", "WamReach7Pose-v0", ("front", "down"), "IV"),
}

#: The Fig. 4 task: a low target to the right, whose energy-optimal reach folds the elbow past its stop.
FIG4_TARGET = (0.3, -0.3, -0.1)

#: Velocity-gain cap of the minimum-jerk baselines (``MinJerkPolicy(damping_cap=...)``): D_j <= beta M_jj / dt.
#: The printed factory gain D = 500 N m s/rad is unstable in the 2 ms zero-order-hold loop for the distal
#: joints (D dt / M_jj ~ 13 > 2 for joint 4), which then chatter between the torque limits and spend 10-20x
#: ILQG's energy: no fair baseline. beta = 1 (a dead-beat discrete velocity loop) is the largest stable-
#: and-not-oscillating damping; set ``BASELINE_DAMPING_CAP = None`` for the literal numbers.
BASELINE_DAMPING_CAP = 1.0

#: Position-gain cap of the baselines (``MinJerkPolicy(stiffness_cap=...)``): P_j <= gamma M_jj / dt^2. With
#: D at the dead-beat cap the 2 ms loop is stable for gamma < 2; P = 2000 exceeds it only on the 7-DoF wrist
#: (P dt^2 / M_77 ~ 21), so the 4-DoF baselines keep the printed P. ``None`` for the literal gains.
BASELINE_STIFFNESS_CAP = 1.0

#: The compliance study's obstacle: a soft ball on the 4-DoF reach path to the center target.
COMPLIANCE_OBSTACLE = Obstacle()


def _git_commit() -> dict:
    """``{"commit", "dirty"}`` of the package's git checkout (``None`` values outside one)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10, check=True).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": dirty}


def _plan_summary(env, pol: ILQGPolicy) -> dict:
    plan = pol.plan
    nq = env.unwrapped.model.nq
    err = float(np.linalg.norm(env.unwrapped.cost.ee_pos(plan.xs[-1][:nq]) - plan.target.pos))
    out = dict(plan.stats)
    out.update(cost=plan.cost, planned_error_mm=1e3 * err)
    return out


def _mpc_summary(env, mpc: MPCPolicy, target: str, seed: int, episode_wall: float) -> dict:
    """Receding-horizon numbers of one task: first plan, periodic replan times and the start replan's (of the
    last trial), mean episode wall time (s), and the noise-free episode's cost against the first plan's (the plan's honesty)."""
    times, start = mpc.replan_times(), mpc.replan_times(start=True)
    out = {"first_plan_cost": mpc.first_plan_cost, "first_plan": mpc.first_plan_stats, "replans": int(len(times)),
           "start_replan_s": float(start.sum()),
           "replan_time_mean_s": float(times.mean()) if len(times) else 0.0,
           "replan_time_max_s": float(times.max()) if len(times) else 0.0, "episode_wall_s": float(episode_wall)}
    tr = run_episode(env, mpc, seed=seed, options={"target": target})
    cost = float(-np.sum(tr.rewards))
    out.update(noise_free_cost=cost, noise_free_ratio=cost / mpc.first_plan_cost,
               noise_free_error_mm=1e3 * float(np.linalg.norm(tr.ee_pos[-1] - tr.target.pos)))
    return out


def controller(env, name: str, ilqg: ILQGPolicy):
    """The policy of controller ``name`` (:data:`CONTROLLERS`) for the task ``ilqg`` has planned: ``ilqg``
    itself, a default :class:`~wam_ofc_gym.policies.mpc.MPCPolicy`, or a minimum-jerk :func:`baseline`."""
    if name == "ilqg":
        return ilqg
    if name == "ilqg_mpc":
        return MPCPolicy(env)
    return baseline(env, name, ilqg.plan)


def baseline(env, condition: str, plan):
    """The minimum-jerk condition (a)-(d) for ``plan``'s task: ILQG's final posture as end posture, ILQG's
    gains for (b)/(d), D capped by :data:`BASELINE_DAMPING_CAP`."""
    nq = env.unwrapped.model.nq
    return condition_policy(env, condition, ilqg_K=plan.K, q_end=plan.xs[-1][:nq], damping_cap=BASELINE_DAMPING_CAP,
                            stiffness_cap=BASELINE_STIFFNESS_CAP)


def gain_profile(K: np.ndarray) -> dict:
    """Minimum-intervention and structure numbers of a gain sequence K (N, nu, 2 nq) (N m/rad, N m s/rad).

    Returns ``norm`` (N,) the Frobenius norm |L_k| over time, ``early_to_late`` the ratio of the mean |L_k|
    over the first 5/8 of the movement (k < 500 of 800, the paper's "about 500 time steps") to the peak over
    the rest, ``LP_mean_abs`` (nq, nq) the time-averaged |L_P|, ``diag_dominance`` the ratio of the smallest
    diagonal of it to the largest off-diagonal entry, and ``largest_offdiag`` the (row, col), 1-based, of the
    largest off-diagonal entry.
    """
    N, nu, nx = K.shape
    nq = nx // 2
    norm = np.linalg.norm(K.reshape(N, -1), axis=1)
    split = int(round(N * 5 / 8))
    LP = np.mean(np.abs(K[:, :, :nq]), axis=0)
    off = LP.copy()
    np.fill_diagonal(off, 0.0)
    i, j = np.unravel_index(np.argmax(off), off.shape)
    return {
        "norm": norm,
        "early_to_late": float(np.mean(norm[:split]) / max(np.max(norm[split:]), 1e-300)),
        "LP_mean_abs": LP,
        "diag_dominance": float(np.min(np.diag(LP)) / max(np.max(off), 1e-300)),
        "largest_offdiag": (int(i) + 1, int(j) + 1),
    }


def fig4_plans(seed: int = 0) -> dict:
    """Fig. 4: the 4-DoF plan to :data:`FIG4_TARGET` without the limit terms (w_pb = w_vb = 0), then with
    them (warm-started from the first, so the two differ by the limit terms alone).

    Returns ``{"t" (N+1,) s, "q_without", "q_with" (N+1, 4) rad, "q_limits" (4, 2) rad, "violation_without",
    "violation_with" (max excess over the stops, rad), "iterations"}``.
    """
    out: dict = {}
    us_prev = None
    for label, weights in (("without", {"w_pb": 0.0, "w_vb": 0.0}), ("with", None)):
        env = gym.make("WamReach4-v0", cost_weights=weights)
        env.reset(seed=seed, options={"target": list(FIG4_TARGET)})
        x0 = env.unwrapped.state()
        problem = make_problem(env)
        sol = solve_multires(problem, x0).solution if us_prev is None else solve(problem, x0, us_prev)
        us_prev = sol.us
        c = env.unwrapped.cost
        q = sol.xs[:, :4]
        out[f"q_{label}"] = q
        out[f"violation_{label}"] = float(np.max(np.maximum(q - c.q_max, 0) + np.maximum(c.q_min - q, 0)))
        out[f"converged_{label}"] = bool(sol.converged)
        out["q_limits"] = np.stack([c.q_min, c.q_max], axis=1)
        out["t"] = np.arange(len(q)) * problem.dt
        env.close()
    return out


def reproduce(
    out: str | os.PathLike = "results",
    *,
    quick: bool = False,
    n_trials: int | None = None,
    seed: int = 0,
    tasks: tuple | None = None,
    progress: bool = True,
    plots: bool = True,
    rl_model: str | os.PathLike | None = None,
    rl_trusted: bool = False,
    workers: int | None = 0,
    scheduler: str | None = None,
    studies: bool = True,
) -> dict:
    """Run the reproduction and write its files into ``out``; returns the results dict (also ``results.json``).

    Args:
        out: output directory (created).
        quick: the reduced run (4-DoF center only, 3 trials, 2 compliance trials), under 2 minutes.
        n_trials: trials per controller and target (default 10, the paper's; 3 with ``quick``).
        seed: master seed of the trials (:func:`~wam_ofc_gym.rollout.trial_seeds`).
        tasks: subset of :data:`TASKS` keys (default: all; ``("wam4",)`` with ``quick``).
        progress: show a progress bar (tqdm).
        plots: write the PNG figures (needs matplotlib, the ``[plot]`` extra).
        rl_model: SB3 agents saved by ``train/`` (``.zip`` files with their sidecars): one path, a directory of
            them (every ``*.zip`` in it, e.g. ``agents/``) or a sequence of paths. Each adds a controller
            ``"rl:<file stem>"`` (:func:`rl_controller_name`) on the tasks of the env it was trained for
            (``ValueError`` if it fits none of them, or if two agents share a stem).
        rl_trusted: let :meth:`~wam_ofc_gym.policies.sb3.SB3Policy.load` unpickle the agent's pickled entries
            (runs code from the file; only for a file you trust).
        workers, scheduler: where the jobs (each table task and each study, :mod:`wam_ofc_gym.reproduce_jobs`)
            run: ``workers=0`` (default) serially here, ``N`` a Dask LocalCluster of N processes, ``scheduler``
            an existing Dask cluster (:func:`wam_ofc_gym.cluster.run_jobs`). The numbers are the same
            everywhere; only the timings (and ``meta.where``) differ.
        studies: also run the studies (Fig. 4, compliance, the MPC and noise studies); ``False``: the tables
            only (every controller, and the RL agents, on every target of ``tasks``), e.g. to compare agents.

    Every argument is checked before ``out`` is created.
    """
    t_start = time.perf_counter()
    out = Path(out)
    n_trials = (3 if quick else 10) if n_trials is None else int(n_trials)
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    task_keys = tuple(tasks) if tasks is not None else (("wam4",) if quick else tuple(TASKS))
    bad = [k for k in task_keys if k not in TASKS]
    if bad:
        raise ValueError(f"unknown task(s) {bad}; allowed: {list(TASKS)}")
    agents = rl_agents(rl_model, trusted=rl_trusted, env_ids={TASKS[k].env_id for k in task_keys})
    check_where(workers, scheduler)
    jobs = job_list(task_keys, quick=quick, n_trials=n_trials, seed=seed, rl_agents=agents, rl_trusted=rl_trusted,
                    studies=studies)
    (out / "policies").mkdir(parents=True, exist_ok=True)
    results = _results_skeleton(quick, n_trials, seed, studies, agents)
    done: dict = {}
    keys = [job_key(j) for j in jobs]

    def keep_result(job, res):
        done[job_key(job)] = res
        if job["kind"] == "task":  # the saved plan, as each task finishes
            with atomic_open(out / "policies" / f"{job['key']}_{job['target']}.npz", "wb") as f:
                f.write(res.pop("policy_npz"))

    where = run_jobs(run_job, jobs, keys=keys, on_result=keep_result, workers=workers, scheduler=scheduler,
                     progress=progress, desc="reproduce", priorities=[expected_cost(j) for j in jobs])
    results["meta"]["where"] = where["where"]
    atomic_write_text(out / "job_times.json", json.dumps({"where": where["where"], "wall_s": where["wall_s"],
                                                          "loadavg_1min": os.getloadavg()[0],
                                                          "job_s": {k: where["durations"].get(k) for k in keys}},
                                                         indent=1))
    figures = _assemble(results, jobs, keys, done, n_comp=2 if quick else n_trials)
    results["claims"] = check_claims(results)
    results["meta"]["wall_time_s"] = time.perf_counter() - t_start
    results["meta"]["loadavg_1min"] = os.getloadavg()[0]  # beside the timings (a shared machine is noisy)
    if plots:
        from .reproduce_figures import write_figures

        write_figures(results, figures, out)
    atomic_write_text(out / "results.json", json.dumps(results, indent=1, sort_keys=True, default=float))
    atomic_write_text(out / "results.md", render_markdown(results))
    return results


def _results_skeleton(quick: bool, n_trials: int, seed: int, studies: bool, agents: list[dict]) -> dict:
    """``results.json`` before any job: the run's settings, versions, git commit and machine."""
    return {
        "meta": {
            "quick": quick, "n_trials": n_trials, "seed": seed, "trial_perturbations": {
                str(dof): {"qpos_noise_std": p.qpos_noise_std, "qvel_noise_std": p.qvel_noise_std,
                           "torque_noise_std": list(p.torque_noise_std)}
                for dof, p in ((d, trial_perturbations(d)) for d in (4, 7))},
            "versions": {"wam_ofc_gym": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                         "gymnasium": gym.__version__, "python": platform.python_version()},
            "git": _git_commit(), "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
            "studies": bool(studies),
        },
        "rl_agents": agents,
        "tasks": {},
        "plans": {},
        "mpc": {},
    }


def _assemble(results: dict, jobs: list[dict], keys: list[str], done: dict, n_comp: int) -> dict:
    """Fill ``results`` from the finished jobs (``done``, by key) in the serial order, whatever order they
    finished in; returns the figure inputs for :func:`~wam_ofc_gym.reproduce_figures.write_figures`
    (``fig5``, ``fig4``, ``compliance``, ``mpc_episode``, ``noise``: each ``None`` if not run)."""
    figures: dict = {"fig5": None}
    for job, key in zip(jobs, keys):
        if job["kind"] != "task":
            continue
        r = done[key]
        results["plans"].setdefault(job["key"], {})[job["target"]] = r["plan"]
        results["tasks"].setdefault(job["key"], {})[job["target"]] = r["row"]
        results["mpc"].setdefault(job["key"], {})[job["target"]] = r["mpc"]
        if r["fig5"] is not None:
            figures["fig5"] = r["fig5"]
    f4 = figures["fig4"] = done.get("reproduce-fig4")
    if f4 is not None:
        results["fig4"] = {k: f4[k] for k in ("violation_without", "violation_with", "converged_without", "converged_with")}
        results["fig4"]["target"] = list(FIG4_TARGET)
    comp = figures["compliance"] = done.get("reproduce-compliance")
    if comp is not None:
        results["compliance"] = {"obstacle": {"pos": list(COMPLIANCE_OBSTACLE.pos), "radius": COMPLIANCE_OBSTACLE.radius,
                                              "stiffness_time": COMPLIANCE_OBSTACLE.stiffness_time},
                                 "n_trials": n_comp, "controllers": comp["controllers"]}
    for name in ("push", "ablation"):  # one job per study task
        parts = [done[job_key(j)] for j in jobs if j["kind"] == name]
        if parts:
            results[name] = merge_study(parts)
    if "reproduce-rate" in done:
        results["rate"] = done["reproduce-rate"]
    figures["mpc_episode"] = done.get("reproduce-mpc_episode")
    noise_jobs = [j for j in jobs if j["kind"] == "noise"]
    figures["noise"] = None
    if noise_jobs:
        seed_n, trials_n, sigmas_n, tasks_n = noise_jobs[0]["study"]
        noise = figures["noise"] = assemble_study([j["args"] for j in noise_jobs], [done[job_key(j)] for j in noise_jobs],
                                                  seed_n, trials_n, sigmas_n, tasks_n)
        results["noise_study"] = {k: v for k, v in noise.items() if k != "series"}  # series only feed the figures
    if figures["fig5"] is not None:  # gains of the center plan (Fig. 5 claims)
        gp = gain_profile(figures["fig5"]["K"])
        results["gains_center"] = {k: (v.tolist() if isinstance(v, np.ndarray) and k != "norm" else v)
                                   for k, v in gp.items() if k != "norm"}
    return figures


__all__ = ["CONTROLLERS", "PAPER", "PAPER_CONTROLLERS", "TASKS", "check_claims", "render_markdown", "reproduce", "rl_agents",
           "rl_controller_name"]
