"""Finite-difference linearisation of :class:`~wam_ofc_gym.dynamics.MujocoDynamics` (A_k, B_k of eq. 4).

``mujoco.mjd_transitionFD`` (forward differences in C by default, centred with ``fd_centered=True``) per
substep holds ``qfrc_applied`` fixed, so it sees the damping but not the arctan friction of eq. 10; because
``qfrc_applied`` enters the dynamics exactly like the unit-gear motor force, the missing term is
``A[:, nv:] += B @ diag(-db_c/dq_dot)``, added analytically. Substeps are chained:
A = A_s ... A_1, B = sum_j (A_s ... A_{j+1}) B_j. The N steps are independent, so :func:`linearize` splits
them into ``dyn.threads`` contiguous chunks with one ``MjData`` per thread (MuJoCo's bindings release the
GIL in ``mjd_transitionFD`` and ``mj_step``); the result is bitwise the same for any split. With the native
kernels the per-thread ranges run in C (``wam_sim_linearize_range`` of ``csrc/sim.c``).

Speed (measured on the 7-DoF reach, N = 800): forward differences cost about half of centred ones
(22 instead of 43 model evaluations per step) and differ from them by ~1e-7 in A (entries O(1)) and
~1e-9 relative in B, far below anything the solver notices at dt = 2 ms (4-DoF center: same 45
iterations, cost equal to 1e-8). At the coarse multi-resolution step (10 ms) they are not: the 4-DoF coarse
solve took 29 + 20 fine iterations instead of 22 + 6, so ``fd_centered=None`` picks centred differences
from 5 ms up.

The default derivatives are Pinocchio's (:mod:`wam_ofc_gym.analytic`); this path serves
``derivatives="fd"``, ``joint_limits=True`` and the stiction model.
"""

from __future__ import annotations

import copy
import ctypes
import threading

import mujoco
import numpy as np

from . import native
from .sim_native import _KERNELS, _atan


def linearize(dyn, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (N, nx, nx), B (N, nx, nu) of ``dyn`` (a MujocoDynamics) along xs (>= N rows, nx), us (N, nu) N m,
    both already checked by ``MujocoDynamics.linearize``; each step from xs[k] on the model's own rollout."""
    from . import dynamics

    N = len(us)
    A = np.empty((N, dyn.nx, dyn.nx))
    B = np.empty((N, dyn.nx, dyn.nu))
    # FD at the clamped control: at a bound MuJoCo differences one-sidedly inwards, so Bj is the
    # derivative w.r.t. a joint torque (what the friction correction needs); a control strictly outside
    # its range has no effect (MuJoCo clamps it), so its column of B is zeroed.
    uc = np.clip(us, dyn.u_min, dyn.u_max)
    inside = ((us >= dyn.u_min) & (us <= dyn.u_max)).astype(float)
    use_native = dynamics._use_native()  # read at call time (tests monkeypatch dynamics.NATIVE)
    if use_native:
        xs = np.ascontiguousarray(xs)  # the C kernel reads rows of stride nx
    n_threads = max(1, min(dyn.threads, N // 32))  # short horizons are not worth a thread
    while len(dyn._workers) < n_threads:
        # each worker owns a model copy: the implicit friction sets dof_damping per step
        wm = copy.deepcopy(dyn.model)
        dyn._workers.append((wm, mujoco.MjData(wm), np.zeros((dyn.nx, dyn.nx)), np.zeros((dyn.nx, dyn.nu))))
    # the C kernels' view of each worker (built per call: it points into the current dyn.viscous, ...)
    sims = [dyn._native_sim(w[0], w[1]) if use_native else None for w in dyn._workers[:n_threads]]
    if n_threads == 1:
        linearize_range(dyn, dyn._workers[0], xs, uc, inside, A, B, 0, N, sims[0])
        return A, B
    # contiguous chunks, one MjData per thread (MuJoCo releases the GIL in mjd_transitionFD / mj_step);
    # every step restarts from xs[t], so the result does not depend on the split
    bounds = np.linspace(0, N, n_threads + 1).round().astype(int)
    errors: list[BaseException] = []

    def run(i):
        try:
            linearize_range(dyn, dyn._workers[i], xs, uc, inside, A, B, bounds[i], bounds[i + 1], sims[i])
        except BaseException as e:  # pragma: no cover - re-raised below
            errors.append(e)

    workers = [threading.Thread(target=run, args=(i,)) for i in range(1, n_threads)]
    for w in workers:
        w.start()
    run(0)
    for w in workers:
        w.join()
    if errors:  # pragma: no cover
        raise errors[0]
    return A, B



def linearize_range(dyn, worker, xs, uc, inside, A, B, t0: int, t1: int, sim=None) -> None:
    """Fill A[t0:t1], B[t0:t1] of :func:`linearize` with one worker's (MjModel, MjData, Aj, Bj): in C
    when ``sim`` (its ``MujocoDynamics._native_sim``) is given, then xs, uc, inside, A, B must be C-contiguous
    float64; else in Python (the reference)."""
    from . import dynamics

    nq, nv, eps, centered = dyn.nq, dyn.nv, dyn.fd_eps, dyn.fd_centered
    m, d, Aj, Bj = worker
    if sim is not None:
        dynamics._call(_KERNELS.wam_sim_linearize_range, ctypes.byref(sim), eps, int(centered), int(t0), int(t1),
              native.ptr(xs), native.ptr(uc), native.ptr(inside), native.ptr(A), native.ptr(B),
              native.ptr(Aj), native.ptr(Bj))
        return
    c, s = dyn._c, dyn.steepness
    coul = dyn._has_coulomb
    implicit = dyn.implicit_friction
    stepped = False
    for t in range(t0, t1):
        dynamics.start_state(d, xs[t], nq)  # each step from xs[t] alone
        d.ctrl[:] = uc[t]
        for j in range(dyn.substeps):
            stepped = False
            if implicit:
                qd, sq, cs = dyn._prepare_friction(m, d)
            elif coul:
                qd = d.qvel.copy()
                sq = s * qd
                d.qfrc_applied[:] = -c * _atan(sq)
            mujoco.mjd_transitionFD(m, d, eps, centered, Aj, Bj, None, None)
            if implicit:
                # the FD holds dof_damping = B + c_s(q_dot_k) and qfrc_applied fixed; their dependence on
                # q_dot_k adds -B_j c_s'(q_dot_k,j) (q_dot_{k+1,j} - q_dot_{k,j}) to column q_dot_j
                mujoco.mj_step(m, d)
                stepped = True
                dcs = -2.0 * c * s * s * sq / (1.0 + sq * sq) ** 2
                Aj[:, nv:] -= Bj * (dcs * (d.qvel - qd))
            elif coul:
                # d qfrc_applied / d q_dot (diagonal), which the FD (holding qfrc_applied) misses
                dfdv = -c * s / (1.0 + sq * sq)
                Aj[:, nv:] += Bj * dfdv
            if j == 0:
                A[t] = Aj
                B[t] = Bj * inside[t]
            else:
                A[t] = Aj @ A[t]
                B[t] = Aj @ B[t] + Bj * inside[t]
            if j + 1 < dyn.substeps and not stepped:
                mujoco.mj_step(m, d)
