"""The initialisation library of section IV-C at scale: build it on a cluster, save it, load it safely.

:func:`build_library` solves ``n`` reaches to targets drawn over the reachable workspace (the env's
``target="random"`` box, :data:`~wam_ofc_gym.tasks.RANDOM_TARGET_BOX`, with a seeded generator) from the
nominal start, one job per target on Dask (:func:`wam_ofc_gym.cluster.run_jobs`), each with the default
:class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` solve, and keeps the converged plans' fine-grid controls in
an :class:`~wam_ofc_gym.multires.InitLibrary`. ``ILQGPolicy(env, init=LIB)`` (and ``MPCPolicy(env,
init=LIB)``) then warm-start every new reach from the nearest entry.

File format (``.npz``, no pickle; :data:`FORMAT`, :data:`VERSION`): members ``format`` and ``metadata``
(JSON strings: ``version``, ``env_id``, ``model`` (the plant's fingerprint), ``N``, ``dt`` s, ``nu``,
``nx``, ``count``, ``rot_scale``, ``x0_scale``), and float64 ``pos`` (M, 3) m, ``rot`` (M, 3, 3) (NaN
where an entry has no orientation), ``x0`` (M, nx) rad and rad/s, ``us`` (M, N, nu) N m, ``cost`` (M,).
:func:`load_library` reads each member's header before its data (:class:`~wam_ofc_gym.fileio.NpzReader`)
and checks version, shapes, finiteness and rotations.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from .fileio import NpzReader, atomic_open
from .problem import InitLibrary
from .tasks import Target

FORMAT = "wam-ofc-initlib"
VERSION = 1
#: Largest library accepted by :func:`load_library` (entries), against files that ask for huge arrays.
MAX_ENTRIES = 100_000


def solve_job(job: dict) -> dict:
    """One library job: the default ILQG plan from the nominal start of ``job["env_id"]`` to ``job["target"]``
    (an xyz list, m, or ``{"pos", "rot"}``). Returns ``{"x0" (nx,), "us" (N, nu) N m, "cost", "converged",
    "iterations", "solve_time" s}``; depends on the job alone."""
    env, pol = _planner(job["env_id"])
    obs, info = env.reset(seed=0, options={"target": job["target"]})
    if job.get("us_init") is not None:  # the refinement pass: a warm solve from a neighbour's controls
        import time

        from .ilqg import solve

        x0 = pol.start_state(obs, info)
        target = Target(pos=pol.layout.target_pos(obs), rot=pol.layout.target_rot(obs))
        t0 = time.perf_counter()
        sol = solve(pol.problem_for(target), x0, np.asarray(job["us_init"], dtype=float), pol.config)
        return {"x0": x0, "us": sol.us, "cost": float(sol.cost), "converged": bool(sol.converged),
                "iterations": int(sol.iterations), "solve_time": time.perf_counter() - t0}
    pol.reset(obs, info)
    p = pol.plan
    return {"x0": p.x0, "us": p.us, "cost": float(p.cost), "converged": bool(p.stats["converged"]),
            "iterations": int(p.stats["iterations"]), "solve_time": float(p.stats["solve_time"])}


#: The refinement pass of :func:`build_library` re-solves an entry from the controls of the cheapest of its
#: :data:`REFINE_NEIGHBOURS` nearest entries when that one costs less than :data:`REFINE_RATIO` times its own
#: cost: neighbouring reaches cost about the same, so a much dearer entry sits in a poorer local optimum
#: (measured: 4-DoF cold solves that end at cost ~150 beside neighbours at ~80), which warm starts would copy.
REFINE_NEIGHBOURS = 5
REFINE_RATIO = 0.8


_POLICIES: dict = {}


def _planner(env_id: str, make: dict | None = None, policy: dict | None = None):
    """``(env, ILQGPolicy)`` of ``gym.make(env_id, **make)`` and ``ILQGPolicy(env, **policy)``, one per worker
    process and arguments (a plan depends on its task only; the policy's cache holds one plan)."""
    import gymnasium as gym

    from .policies.ilqg import ILQGPolicy

    key = json.dumps([env_id, make or {}, policy or {}], sort_keys=True)
    if key not in _POLICIES:
        env = gym.make(env_id, **(make or {}))
        _POLICIES[key] = (env, ILQGPolicy(env, cache_size=1, **(policy or {})))
    return _POLICIES[key]


def plan_job(job: dict) -> dict:
    """One plan of :func:`plan_targets`: ``ILQGPolicy(gym.make(job["env_id"], **job["make"]), **job["policy"])``
    reset on ``job["target"]`` (xyz list, m, or ``{"pos", "rot"}``) from the nominal start. Returns the plan's
    arrays ``x0`` (nx,), ``xs`` (N+1, nx), ``us`` (N, nu) N m, ``K`` (N, nu, nx), its target ``pos`` (3,) m and
    ``rot`` ((3, 3) or None), ``dt`` s, ``cost`` and ``stats``; depends on the job alone."""
    env, pol = _planner(job["env_id"], job.get("make"), job.get("policy"))
    obs, info = env.reset(seed=0, options={"target": job["target"]})
    pol.reset(obs, info)
    p = pol.plan
    return {"x0": p.x0, "xs": p.xs, "us": p.us, "K": p.K, "pos": p.target.pos, "rot": p.target.rot, "dt": p.dt,
            "cost": float(p.cost), "stats": dict(p.stats)}


def plan_targets(env_id: str, targets: list, *, make: dict | None = None, policy: dict | None = None,
                 workers: int | None = 0, scheduler: str | None = None, progress: bool = False, log=print,
                 tag: str = "") -> list:
    """ILQG plans of ``targets`` (xyz lists, m, or ``{"pos", "rot"}``) from the nominal start, one
    :func:`plan_job` each on :func:`~wam_ofc_gym.cluster.run_jobs` (``workers``, ``scheduler``): the same plans
    serially and on any cluster. ``make``: ``gym.make`` options (e.g. ``{"frame_skip": 10}``); ``policy``:
    :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` options (JSON-able, e.g. ``{"multires": True}``). ``tag``
    goes into the Dask task keys (``plan-<env_id>-<tag><i>``): calls that follow one another on the same
    scheduler give different tags, so a key still held from an earlier batch is never taken for another plan.

    Returns:
        the :class:`~wam_ofc_gym.policies.ilqg.Plan` of each target, in the order given (see :func:`install_plan`).
    """
    from .cluster import run_jobs
    from .policies.ilqg import Plan

    jobs = [{"env_id": env_id, "target": t, "make": dict(make or {}), "policy": dict(policy or {}), "index": i}
            for i, t in enumerate(targets)]
    out: dict = {}
    run_jobs(plan_job, jobs, keys=[f"plan-{env_id}-{tag}{i}" for i in range(len(jobs))],
             on_result=lambda job, r: out.__setitem__(job["index"], r), workers=workers, scheduler=scheduler,
             progress=progress, desc="plans", log=log)
    return [Plan(xs=r["xs"], us=r["us"], K=r["K"], x0=r["x0"], target=Target(pos=r["pos"], rot=r["rot"]), dt=r["dt"],
                 cost=r["cost"], stats=r["stats"]) for r in (out[i] for i in range(len(jobs)))]


def install_plan(policy, plan) -> None:
    """Give ``policy`` (an :class:`~wam_ofc_gym.policies.ilqg.ILQGPolicy` on the plan's env and grid) ``plan``
    for episodes with its start state and target (as if it had solved it; least recently used dropped past
    its ``cache_size``)."""
    from .policies.ilqg import _task_key

    if plan.us.shape != (policy.N, policy.nu) or abs(plan.dt - policy.plan_dt) > 1e-12:
        raise ValueError(f"the plan has {plan.us.shape} controls of {plan.dt} s; the policy plans "
                         f"({policy.N}, {policy.nu}) of {policy.plan_dt} s")
    policy._store(_task_key(plan.x0, plan.target), plan)


def sample_targets(env_id: str, n: int, seed: int) -> list:
    """``n`` targets of ``env_id`` drawn as its ``target="random"`` draws them, with ``default_rng(seed)``:
    xyz lists (m), or ``{"pos", "rot"}`` on the pose env."""
    import gymnasium as gym

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (targets) must be an integer >= 1, got {n!r}")
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(n)):
        t = env.unwrapped._resolve("random", rng)
        out.append(t.pos.tolist() if t.rot is None else {"pos": t.pos.tolist(), "rot": t.rot.tolist()})
    env.close()
    return out


def build_library(env_id: str, n: int, *, seed: int = 0, workers: int | None = 0, scheduler: str | None = None,
                  progress: bool = True, log=print, store=None) -> tuple[InitLibrary, dict]:
    """Solve ``n`` random reaches of ``env_id`` (module docstring) and return ``(library, info)``.

    Entries are in draw order whatever order the jobs finish in; unconverged solves are left out
    (``info["unconverged"]`` counts them). A refinement pass (:data:`REFINE_RATIO`) then re-solves, also as
    jobs, the entries much dearer than a neighbour from that neighbour's controls and keeps the cheaper plan
    (``info["refined"]`` counts the replaced entries). ``info`` also has ``env_id``, ``model``, ``N``, ``dt``, ``wall_s``,
    ``where``, the median solve time ``median_solve_s`` and ``resumed`` (jobs found in ``store``).

    ``store``: a directory (created) where each finished job is written atomically as it finishes
    (``<key>.npz``, plain arrays); a rerun with the same arguments and store skips the jobs stored there
    (resume after an interruption). ``None``: nothing stored.
    """
    import gymnasium as gym

    from . import ENV_IDS
    from .cluster import check_where
    from .policies.ilqg import ILQGPolicy, model_fingerprint

    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; allowed: {list(ENV_IDS)}")
    check_where(workers, scheduler)
    targets = sample_targets(env_id, n, seed)
    env = gym.make(env_id)
    model = model_fingerprint(env.unwrapped.model)
    jobs = [{"env_id": env_id, "target": t, "index": i} for i, t in enumerate(targets)]
    results: dict = {}
    n_refined = 0
    info, resumed = _run_stored(jobs, [f"library-{env_id}-{seed}-{i}" for i in range(len(jobs))], results, store,
                                model, dict(workers=workers, scheduler=scheduler, progress=progress, desc="library",
                                            log=log))
    refine = _refine_jobs(jobs, results)
    if refine:
        better: dict = {}
        _, r_resumed = _run_stored(refine, [f"library-{env_id}-{seed}-{j['index']}-refine" for j in refine], better,
                                   store, model, dict(workers=workers, scheduler=scheduler, progress=progress,
                                                      desc="library refine", log=log))
        resumed += r_resumed
        for i, r in better.items():
            if r["converged"] and r["cost"] < results[i]["cost"]:
                results[i] = r
                n_refined += 1
    pol = ILQGPolicy(env)
    lib = InitLibrary()
    lib.meta = {"env_id": env_id, "model": model, "N": pol.N, "dt": pol.plan_dt}
    env.close()
    bad = 0
    for i, t in enumerate(targets):
        r = results[i]
        if not r["converged"]:
            bad += 1
            continue
        tg = Target(pos=np.asarray(t if isinstance(t, list) else t["pos"], dtype=float),
                    rot=None if isinstance(t, list) else np.asarray(t["rot"], dtype=float))
        lib.add(tg, r["x0"], r["us"], pol.plan_dt, cost=r["cost"])
    info = {**lib.meta, "count": len(lib), "unconverged": bad, "refined": n_refined, "wall_s": info["wall_s"], "where": info["where"], "resumed": resumed,
            "median_solve_s": float(np.median([r["solve_time"] for r in results.values()]))}
    return lib, info


_PART_KEYS = ("x0", "us", "cost", "converged", "iterations", "solve_time")


def _part_job(job: dict, model: str) -> str:
    """What a stored job answers (compared on resume): the job without its warm start, the warm start's
    checksum, and the plant model's fingerprint."""
    spec = {k: v for k, v in job.items() if k != "us_init"}
    if job.get("us_init") is not None:
        spec["us_init_sha"] = hashlib.sha256(np.ascontiguousarray(job["us_init"], dtype=float).tobytes()).hexdigest()
    return json.dumps({"job": spec, "model": model}, sort_keys=True)


def _load_part(path: Path, job: dict, model: str) -> dict | None:
    """The stored result of ``job`` at ``path``, or ``None`` (absent, unreadable, or another job's)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["job"]) != _part_job(job, model):
                return None
            r = {k: z[k] for k in _PART_KEYS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    return {"x0": r["x0"], "us": r["us"], "cost": float(r["cost"]), "converged": bool(r["converged"]),
            "iterations": int(r["iterations"]), "solve_time": float(r["solve_time"])}


def _run_stored(jobs: list, keys: list, results: dict, store, model: str, where: dict) -> tuple[dict, int]:
    """Run the ``jobs`` not already in ``store`` (:func:`build_library`), storing each as it finishes; fills
    ``results[job["index"]]``; returns ``(run_jobs info, number of jobs found stored)``."""
    from .cluster import run_jobs

    paths = {}
    todo, todo_keys = [], []
    if store is not None:
        Path(store).mkdir(parents=True, exist_ok=True)
    for job, key in zip(jobs, keys):
        paths[job["index"]] = None if store is None else Path(store) / f"{key}.npz"
        res = None if store is None else _load_part(paths[job["index"]], job, model)
        if res is None:
            todo.append(job)
            todo_keys.append(key)
        else:
            results[job["index"]] = res

    def keep(job, res):
        results[job["index"]] = res
        if store is not None:
            buf = io.BytesIO()
            np.savez_compressed(buf, job=np.array(_part_job(job, model)), **{k: np.asarray(res[k]) for k in _PART_KEYS})
            with atomic_open(paths[job["index"]], "wb") as f:
                f.write(buf.getvalue())

    info = run_jobs(solve_job, todo, keys=todo_keys, on_result=keep, **where)
    return info, len(jobs) - len(todo)


def _refine_jobs(jobs: list, results: dict) -> list:
    """The refinement jobs (see :data:`REFINE_RATIO`): one per converged entry whose cheapest converged neighbour
    among its :data:`REFINE_NEIGHBOURS` nearest costs less than :data:`REFINE_RATIO` times its own cost."""
    ok = [j["index"] for j in jobs if results[j["index"]]["converged"]]
    if len(ok) < 2:
        return []
    def feature(t):  # position, m, and (pose targets) 0.1 m per unit of the rotation's entries, as InitLibrary
        return list(t) if isinstance(t, list) else list(t["pos"]) + (0.1 * np.asarray(t["rot"]).ravel()).tolist()

    pos = np.array([feature(jobs[i]["target"]) for i in ok], dtype=float)
    cost = np.array([results[i]["cost"] for i in ok])
    out = []
    for a, i in enumerate(ok):
        d = np.linalg.norm(pos - pos[a], axis=1)
        d[a] = np.inf
        near = np.argsort(d)[:REFINE_NEIGHBOURS]
        b = near[np.argmin(cost[near])]
        if cost[b] < REFINE_RATIO * cost[a]:
            out.append({**jobs[i], "us_init": np.asarray(results[ok[b]]["us"])})
    return out


def save_library(lib: InitLibrary, path) -> Path:
    """Write ``lib`` (with ``lib.meta`` from :func:`build_library`: env_id, model, N, dt) to ``path`` (the
    module's format), atomically with the user's umask. All entries must share N, dt, nu and nx."""
    meta = getattr(lib, "meta", None)
    if not meta or len(lib) == 0:
        raise ValueError("save_library needs a non-empty library with .meta (env_id, model, N, dt): use build_library")
    pos, rot, x0, us, dt = zip(*[e[:5] for e in lib.entries])
    shapes = {u.shape for u in us}
    if len(shapes) != 1 or len({x.shape for x in x0}) != 1 or any(abs(d - meta["dt"]) > 1e-12 for d in dt):
        raise ValueError(f"library entries differ in grid or size: us shapes {sorted(shapes)}")
    N, nu = shapes.pop()
    arrays = {"pos": np.array(pos), "x0": np.array(x0), "us": np.array(us),
              "rot": np.array([np.full((3, 3), np.nan) if r is None else r for r in rot]),
              "cost": np.array([lib.costs[i] if i < len(lib.costs) else np.nan for i in range(len(lib))])}
    md = {"version": VERSION, "env_id": meta["env_id"], "model": meta["model"], "N": int(N), "dt": float(meta["dt"]),
          "nu": int(nu), "nx": int(arrays["x0"].shape[1]), "count": len(lib), "rot_scale": lib.rot_scale,
          "x0_scale": lib.x0_scale}
    path = Path(path)
    buf = io.BytesIO()
    np.savez_compressed(buf, format=np.array(FORMAT), metadata=np.array(json.dumps(md, sort_keys=True)), **arrays)
    with atomic_open(path, "wb") as f:
        f.write(buf.getvalue())
    return path


def load_library(path, env=None) -> InitLibrary:
    """Read a library file (module docstring), checking it before use; with ``env``, also that it was built for
    that env's plant (model fingerprint) and plan grid.

    Raises:
        ValueError: not such a file, another version, malformed or non-finite arrays, or another model.
    """
    path = Path(path)
    where = f"initialisation library {str(path)!r}"
    if not path.is_file():
        raise ValueError(f"no {where}")
    with NpzReader(path) as z:
        if str(z.array("format", kind="U", shape=(), max_bytes=256)) != FORMAT:
            raise ValueError(f"{where} is not a {FORMAT} file")
        try:
            md = json.loads(str(z.array("metadata", kind="U", shape=(), max_bytes=1 << 16)))
        except json.JSONDecodeError:
            raise ValueError(f"{where}: metadata is not JSON") from None
        need = {"version", "env_id", "model", "N", "dt", "nu", "nx", "count", "rot_scale", "x0_scale"}
        if not isinstance(md, dict) or need - set(md):
            raise ValueError(f"{where}: metadata lacks {sorted(need - set(md if isinstance(md, dict) else {}))}")
        if md["version"] != VERSION:
            raise ValueError(f"{where} has format version {md['version']!r}; this version reads {VERSION}")
        M, N, nu, nx = (md[k] for k in ("count", "N", "nu", "nx"))
        if not all(isinstance(v, int) and 1 <= v for v in (M, N, nu, nx)) or M > MAX_ENTRIES or N > 100_000 or nu > 7 \
                or nx != 2 * nu:
            raise ValueError(f"{where}: bad sizes count={M!r}, N={N!r}, nu={nu!r}, nx={nx!r}")
        shapes = {"pos": (M, 3), "rot": (M, 3, 3), "x0": (M, nx), "us": (M, N, nu), "cost": (M,)}
        a = {k: z.array(k, kind="f", shape=s, max_bytes=8 * int(np.prod(s))) for k, s in shapes.items()}
    for k in ("pos", "x0", "us"):
        if not np.all(np.isfinite(a[k])):
            raise ValueError(f"{where}: {k} has non-finite values")
    lib = InitLibrary(rot_scale=float(md["rot_scale"]), x0_scale=float(md["x0_scale"]))
    for i in range(M):
        r = a["rot"][i]
        rot = None if np.all(np.isnan(r)) else r
        if rot is not None and not (np.allclose(r.T @ r, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
            raise ValueError(f"{where}: rot[{i}] is not a rotation")
        lib.add(Target(pos=a["pos"][i], rot=rot), a["x0"][i], a["us"][i], float(md["dt"]), cost=float(a["cost"][i]))
    lib.meta = {k: md[k] for k in ("env_id", "model", "N", "dt")}
    if env is not None:
        check_library(lib, env)
    return lib


def check_library(lib: InitLibrary, env) -> None:
    """``ValueError`` unless ``lib`` (with ``.meta``) was built for ``env``'s plant model and plan grid."""
    from .policies.ilqg import model_fingerprint

    u = env.unwrapped
    meta = getattr(lib, "meta", None) or {}
    N, dt = int(u.horizon) // int(u.frame_skip), float(u.model.opt.timestep) * int(u.frame_skip)
    if meta.get("model") != model_fingerprint(u.model):
        raise ValueError(f"the initialisation library was built for another model ({meta.get('env_id')!r}, "
                         f"fingerprint {meta.get('model')!r}) than this env's")
    if meta.get("N") != N or abs(float(meta.get("dt", 0.0)) - dt) > 1e-12:
        raise ValueError(f"the initialisation library plans N={meta.get('N')} steps of {meta.get('dt')} s; this env "
                         f"plans N={N} of {dt} s (frame_skip)")


__all__ = ["FORMAT", "VERSION", "build_library", "check_library", "install_plan", "load_library", "plan_job",
           "plan_targets", "sample_targets", "save_library", "solve_job"]
