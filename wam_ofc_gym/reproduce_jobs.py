"""The jobs of ``wam-ofc reproduce``: each table task and each study is one job of plain data, run serially or
on Dask by :func:`wam_ofc_gym.cluster.run_jobs` (``reproduce(workers=..., scheduler=...)``).

Every job builds its own envs and plans from its arguments (the ILQG plans are deterministic solves from the
nominal start), so its result is the same wherever and in whatever order it runs; :func:`wam_ofc_gym.reproduce.
reproduce` assembles the results in the serial order.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from .envs.perturbation import Perturbations
from .metrics import aggregate, contact_profile, torque_saturation
from .rollout import run_trials


def job_list(task_keys: tuple, *, quick: bool, n_trials: int, seed: int, rl_agents=(), rl_trusted=False,
             studies: bool = True) -> list[dict]:
    """The reproduction's jobs, in the serial order: one ``"task"`` job per (task, target), then (with
    ``studies``) ``"fig4"``, ``"compliance"``, the MPC studies (``"push"`` and ``"ablation"`` one job per study
    task, ``"rate"``, ``"mpc_episode"``) and one ``"noise"`` job per noise-study (task, target)."""
    from .noise_study import NOISE_TASKS, NoiseTask, study_jobs
    from .reproduce import TASKS

    n_comp = 2 if quick else n_trials
    jobs = []
    for k in task_keys:
        for t in (TASKS[k].targets[:1] if quick else TASKS[k].targets):
            rl = [[a["name"], a["path"]] for a in rl_agents if a["env_id"] == TASKS[k].env_id]
            jobs.append({"kind": "task", "key": k, "target": t, "n_trials": n_trials, "seed": seed, "rl": rl,
                         "rl_trusted": bool(rl_trusted)})
    if not studies:
        return jobs
    jobs.append({"kind": "fig4", "seed": seed})
    jobs.append({"kind": "compliance", "n_trials": n_comp, "seed": seed + 1})
    study_tasks = tuple(k for k in task_keys if k in ("wam4", "wam7"))
    if study_tasks:  # the push study and the ablation: one job per task (each task's rows are independent)
        jobs += [{"kind": "push", "n_trials": n_comp, "seed": seed + 2, "tasks": (k,)} for k in study_tasks]
        jobs += [{"kind": "ablation", "n_trials": n_comp, "seed": seed, "tasks": (k,)} for k in study_tasks]
        if "wam4" in study_tasks:
            targets = TASKS["wam4"].targets[:1] if quick else TASKS["wam4"].targets
            jobs.append({"kind": "rate", "n_trials": n_trials, "seed": seed, "targets": tuple(targets)})
        jobs.append({"kind": "mpc_episode", "env_id": "WamReach7-v0" if "wam7" in study_tasks else "WamReach4-v0",
                     "seed": seed})
    if "wam4" in task_keys:
        if quick:
            args = (seed, 3, (0.5,), (NoiseTask("wam4", "WamReach4-v0", ("center",)),))
        else:
            from .noise_study import NOISE_SIGMAS

            args = (seed, 100, NOISE_SIGMAS, NOISE_TASKS)
        for i, a in enumerate(study_jobs(*args)):
            jobs.append({"kind": "noise", "index": i, "args": a, "study": args})
    return jobs


def job_key(job: dict) -> str:
    """A readable unique name of a job (its Dask key)."""
    extra = {"task": lambda j: f"{j['key']}-{j['target']}", "noise": lambda j: str(j["index"]),
             "push": lambda j: "-".join(j["tasks"]), "ablation": lambda j: "-".join(j["tasks"])}
    return f"reproduce-{job['kind']}" + (f"-{extra[job['kind']](job)}" if job["kind"] in extra else "")


def merge_study(parts: list) -> dict:
    """One study's dict (``"push"``, ``"ablation"``) from its per-task jobs' results, in job order: the first
    part with every part's ``tasks`` rows."""
    out = dict(parts[0])
    out["tasks"] = {k: v for p in parts for k, v in p["tasks"].items()}
    return out


#: Relative cost of the reproduction's work, in seconds of one 4-DoF MPC episode: an ILQG plan and a fixed-
#: gain (ILQG, minimum-jerk) episode per arm, and an MPC episode (replanning every 10 steps). Measured
#: once per arm on this 2-core machine (plan / ILQG episode / MPC episode: 4-DoF 10 / 2.7 / 59 s, 7-DoF 17 /
#: 0.8 / 115 s, pose 23 / 0.6 / 152 s at load 8.5, so only the ratios count); they order the jobs for a
#: longest-first schedule (:func:`expected_cost`), never change a result.
UNIT_COST = {4: {"plan": 0.17, "episode": 0.02, "mpc": 1.0}, 7: {"plan": 0.29, "episode": 0.014, "mpc": 1.95},
             "pose": {"plan": 0.39, "episode": 0.01, "mpc": 2.58}}


#: One episode of the 50 Hz study (``"rate"``) in 4-DoF MPC episodes: the quick run's serial job times
#: (``job_times.json``, load 5) gave 100 s for its 3 episodes against 76 s for the 4-DoF center task's 4 MPC
#: episodes (and 15 fixed-gain ones).
RATE_EPISODE = 1.8


def expected_cost(job: dict) -> float:
    """A job's expected run time in units of :data:`UNIT_COST` (episodes and plans it runs), for the
    longest-first submission of :func:`wam_ofc_gym.reproduce.reproduce` on Dask."""
    from .reproduce import CONTROLLERS, TASKS

    def arm(key):
        return "pose" if key == "wam7pose" else int(TASKS[key].env_id[len("WamReach")])

    kind, n = job["kind"], job.get("n_trials", 1)
    if kind == "task":
        c = UNIT_COST[arm(job["key"])]
        return c["plan"] + n * ((len(CONTROLLERS) - 1) * c["episode"] + c["mpc"]) + c["mpc"]
    if kind == "compliance":
        c = UNIT_COST[4]
        return c["plan"] + n * ((len(CONTROLLERS) - 1) * c["episode"] + c["mpc"])
    if kind in ("push", "ablation"):
        c = UNIT_COST[arm(job["tasks"][0])]
        if kind == "push":
            return c["plan"] + n * ((len(CONTROLLERS) - 1) * c["episode"] + c["mpc"])
        return n * (c["episode"] + (c["plan"] + c["episode"]) + 2 * c["mpc"])  # ilqg, stiction plan, 2 MPC
    if kind == "rate":  # a replan at every 20 ms decision: measured 1.8 plant-rate MPC episodes per episode
        return len(job["targets"]) * n * RATE_EPISODE * UNIT_COST[4]["mpc"]
    if kind == "mpc_episode":
        c = UNIT_COST[7 if "7" in job["env_id"] else 4]
        return c["mpc"] + c["plan"] + c["episode"]
    if kind == "noise":
        task, target, sigmas, trials, _ = job["args"]
        c = UNIT_COST[7 if "7" in task.env_id else 4]
        return (1 + len(sigmas)) * c["plan"] + 2 * len(sigmas) * trials * c["episode"]
    if kind == "fig4":
        return 2 * UNIT_COST[4]["plan"]
    raise ValueError(f"unknown reproduce job kind {kind!r}")


def run_job(job: dict):
    """Run one job of :func:`job_list` and return its result (plain data and arrays)."""
    kind = job["kind"]
    if kind == "task":
        return _task(job)
    if kind == "fig4":
        from .reproduce import fig4_plans

        return fig4_plans(job["seed"])
    if kind == "compliance":
        return _compliance(job)
    from . import mpc_study

    if kind == "push":
        from .reproduce import PAPER_CONTROLLERS, baseline

        def conditions(env, ilqg):
            return {c: baseline(env, c, ilqg.plan) for c in PAPER_CONTROLLERS if c != "ilqg"}

        return mpc_study.push_study(conditions, n_trials=job["n_trials"], seed=job["seed"], tasks=job["tasks"])
    if kind == "ablation":
        return mpc_study.ablation(n_trials=job["n_trials"], seed=job["seed"], tasks=job["tasks"])
    if kind == "rate":
        return mpc_study.rate_study(n_trials=job["n_trials"], seed=job["seed"], targets=job["targets"])
    if kind == "mpc_episode":
        return mpc_study.mpc_episode(job["env_id"], "center", job["seed"])
    if kind == "noise":
        from .noise_study import _run_job

        return _run_job(job["args"])
    raise ValueError(f"unknown reproduce job kind {kind!r}")


def _task(job: dict) -> dict:
    """One table task: the ILQG plan (and its saved policy file's bytes), every controller's trials, the MPC
    numbers, the RL agent's trials (if any), and the Fig. 5 data for the 4-DoF center task."""
    from .policies.ilqg import ILQGPolicy
    from .reproduce import CONTROLLERS, TASKS, _mpc_summary, _plan_summary, controller

    key, target, n_trials, seed = job["key"], job["target"], job["n_trials"], job["seed"]
    env = gym.make(TASKS[key].env_id)
    try:
        pol = ILQGPolicy(env)
        obs, info = env.reset(seed=seed, options={"target": target})
        pol.reset(obs, info)
        with tempfile.TemporaryDirectory() as d:
            policy_npz = Path(pol.save(Path(d) / "policy.npz")).read_bytes()
        out = {"plan": _plan_summary(env, pol), "policy_npz": policy_npz, "row": {}, "mpc": None, "fig5": None}
        lo, hi = env.unwrapped.model.actuator_ctrlrange.T
        for ctrl in CONTROLLERS:
            policy = controller(env, ctrl, pol)
            t0 = time.perf_counter()
            res = run_trials(env, policy, n_trials=n_trials, seed=seed, options={"target": target})
            out["row"][ctrl] = res.aggregate()
            out["row"][ctrl].update(aggregate([torque_saturation(tr.u, lo, hi) for tr in res.trajectories]))
            if ctrl == "ilqg_mpc":
                out["mpc"] = _mpc_summary(env, policy, target, seed, (time.perf_counter() - t0) / n_trials)
            if key == "wam4" and target == "center" and ctrl == "ilqg":
                plan = pol.plan
                out["fig5"] = {"t_plan": np.arange(plan.N + 1) * plan.dt, "xs4": plan.xs[:, :4], "K": plan.K,
                               "t": res.trajectories[0].t, "qs": [tr.q for tr in res.trajectories]}
        for name, path in job["rl"]:  # the RL agents trained on this env (reproduce.rl_agents)
            from .policies.sb3 import SB3Policy

            res = run_trials(env, SB3Policy.load(path, env, trusted=job["rl_trusted"]), n_trials=n_trials,
                             seed=seed, options={"target": target})
            out["row"][name] = res.aggregate()
        return out
    finally:
        env.close()


def _compliance(job: dict) -> dict:
    """The compliance study (Fig. 7 spirit): 4-DoF center, :data:`~wam_ofc_gym.reproduce.COMPLIANCE_OBSTACLE`
    on the path, every controller; returns ``{"controllers": {name: metrics}, "traces": {name: [(T,) N]}}``."""
    from .policies.ilqg import ILQGPolicy
    from .reproduce import COMPLIANCE_OBSTACLE, CONTROLLERS, controller

    env = gym.make("WamReach4-v0")
    try:
        pol = ILQGPolicy(env)
        obs, info = env.reset(seed=job["seed"] - 1, options={"target": "center"})
        pol.reset(obs, info)  # the nominal start's plan: the table's
        comp, traces = {}, {}
        opts = {"target": "center", "perturbations": Perturbations(obstacle=COMPLIANCE_OBSTACLE)}
        for ctrl in CONTROLLERS:
            res = run_trials(env, controller(env, ctrl, pol), n_trials=job["n_trials"], seed=job["seed"], options=opts)
            agg = res.aggregate()
            agg.update(aggregate([contact_profile(tr.contact_force, tr.dt * tr.frame_skip) for tr in res.trajectories]))
            comp[ctrl] = agg
            traces[ctrl] = [tr.contact_force for tr in res.trajectories]
        return {"controllers": comp, "traces": traces}
    finally:
        env.close()


__all__ = ["RATE_EPISODE", "UNIT_COST", "expected_cost", "job_key", "job_list", "merge_study", "run_job"]
