"""Where a reproduction run differs from the reference (``wam-ofc reproduce --compare REF``).

Two kinds of numbers are compared between a run's ``results.json`` and the committed reference
(``reference/results.json``), over the tasks and targets both hold:

* the plans (``plans``: planned cost, planned error): deterministic, so they must agree to ``plan_rtol``
  whatever the number of trials (bit for bit on one machine; on another CPU numpy and MuJoCo take other SIMD
  code paths, and the solver's last iterations move the planned error by up to ~1e-5 relative: 0.790321 mm
  against 0.790328 mm on wam4/center, an AVX2 CPU against the machine that wrote the reference);
* the executed metrics of every controller (``tasks``: mean over trials): a run with other trials (e.g.
  ``--quick``'s 3 of the reference's 10, the same first seeds) differs by sampling, so a mean counts as
  different when it lies more than ``k_std`` reference standard deviations (plus ``abs_tol``) away.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

#: Executed metrics compared (mean over trials).
METRICS = ("target_error_mm", "energy_abs", "total_cost", "final_joint_speed")


@dataclass(frozen=True)
class Difference:
    """One number that differs: ``where`` (e.g. ``"tasks/wam4/center/ilqg/total_cost"``), the run's and the
    reference's value, and the tolerance it broke (same unit as the values)."""

    where: str
    run: float
    reference: float
    tolerance: float

    def __str__(self) -> str:
        return f"{self.where}: run {self.run:.6g}, reference {self.reference:.6g} (tolerance {self.tolerance:.3g})"


_RUN_KEYS = re.compile(r"time|wall|loadavg|^where$|_s$|^git$")


def without_timings(obj):
    """A results dict (or part of one) without what differs from run to run of the same code: wall-clock
    numbers, the load, where it ran and the git commit. Two runs of one reproduction agree exactly on the rest."""
    if isinstance(obj, dict):
        return {k: without_timings(v) for k, v in obj.items() if not _RUN_KEYS.search(k)}
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj


def load_results(path) -> dict:
    """A ``results.json`` as a dict (``ValueError`` naming the file when it is missing or not one)."""
    path = Path(path)
    try:
        res = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{str(path)!r} is not a readable results.json ({type(e).__name__}: {e})") from None
    if not isinstance(res, dict) or not isinstance(res.get("tasks"), dict) or not isinstance(res.get("plans"), dict):
        raise ValueError(f"{str(path)!r} is not a results.json of wam-ofc reproduce (no 'tasks' / 'plans')")
    return res


def compare_results(run: dict, reference: dict, *, plan_rtol: float = 1e-4, k_std: float = 4.0,
                    abs_tol: float = 1e-6) -> tuple[list[Difference], int]:
    """Compare ``run`` with ``reference`` (two results dicts, see the module docstring).

    Returns ``(differences, n_compared)``: the numbers outside their tolerance and how many were compared.
    """
    if not (plan_rtol >= 0 and k_std >= 0 and abs_tol >= 0):
        raise ValueError("plan_rtol, k_std and abs_tol must be >= 0")
    diffs: list[Difference] = []
    n = 0
    for key, targets in run["plans"].items():
        for target, p in targets.items():
            q = reference["plans"].get(key, {}).get(target)
            if q is None:
                continue
            for name in ("cost", "planned_error_mm"):
                a, b = float(p[name]), float(q[name])
                tol = plan_rtol * max(abs(b), 1.0)
                n += 1
                if not (math.isfinite(a) and abs(a - b) <= tol):
                    diffs.append(Difference(f"plans/{key}/{target}/{name}", a, b, tol))
    for key, targets in run["tasks"].items():
        for target, row in targets.items():
            ref_row = reference["tasks"].get(key, {}).get(target, {})
            for ctrl, metrics in row.items():
                ref = ref_row.get(ctrl)
                if ref is None:
                    continue
                for m in METRICS:
                    if m not in metrics or m not in ref:
                        continue
                    a, b, s = float(metrics[m]["mean"]), float(ref[m]["mean"]), float(ref[m]["std"])
                    tol = k_std * s + abs_tol * max(abs(b), 1.0)
                    n += 1
                    if not (math.isfinite(a) and abs(a - b) <= tol):
                        diffs.append(Difference(f"tasks/{key}/{target}/{ctrl}/{m}", a, b, tol))
    return diffs, n


__all__ = ["METRICS", "Difference", "compare_results", "load_results"]
