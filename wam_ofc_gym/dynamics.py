"""The planner's internal model of the WAM: eq. 11 with the smooth friction of eq. 10.

The plant (the env) has true Coulomb friction (MuJoCo ``frictionloss``, with stiction), viscous friction
B q_dot and hard joint stops. ILQG needs a differentiable model, so the planner uses the rigid-body
dynamics of eq. 11 with the same rigid-body parameters (masses, inertias, armature) and the smooth friction
of eq. 10,

    b(q_dot) = b_c (2/pi) arctan(s q_dot) + B q_dot,        s = 20 (the paper's steepness),

and no joint stops (the paper's model has none; the limits enter only through the cost, eqs. 13-14).
That is the only default mismatch between planner and plant, the one the paper describes.

``coulomb_model="stiction"`` builds the other model a receding-horizon planner needs: the plant's own true
Coulomb friction (MuJoCo ``frictionloss`` = b_c, solved as a soft constraint in every step, with its
stiction) and its joint stops, no arctan term. It is not smooth; it serves as the rollout model of a
:class:`~wam_ofc_gym.problem.ReachProblem` whose derivatives come from the eq. 10 model
(:func:`~wam_ofc_gym.problem.stiction_twin`).

Implementation: a robot-only copy of the model (:func:`~wam_ofc_gym.internal_model.internal_model`) with
``dof_damping = B`` (MuJoCo's Euler integrator treats damping implicitly, as it does in the plant) and the
arctan Coulomb term applied as ``qfrc_applied = -b_c (2/pi) arctan(s q_dot)``, recomputed before every
``mj_step``. The class owns its ``MjData`` and never touches the env's.

Discrete step (eq. 4): ``substeps`` MuJoCo steps of ``dt`` with the control held, so one planner step
lasts ``dt * substeps`` seconds (``substeps = frame_skip`` matches one env step). State x = (q, q_dot)
(nx = 2 nv; rad, rad/s), control u = joint torques (nu = nv; N m).

Linearisation (A_k, B_k of eq. 4): Pinocchio's analytic derivatives by default (:mod:`wam_ofc_gym.analytic`),
else MuJoCo's finite differences plus the friction correction (:mod:`wam_ofc_gym.fd_linearize`).
Rollouts use MuJoCo's own ``ctrlrange`` clamping instead of a per-step ``np.clip`` when the clip bounds are
the actuator bounds (identical arithmetic).

Native kernels: when the optional C library is loaded (:data:`wam_ofc_gym.native.LIB`) and the module switch
:data:`NATIVE` is true, :meth:`MujocoDynamics.step`, :meth:`~MujocoDynamics.rollout`,
:meth:`~MujocoDynamics.rollout_closed_loop` and the per-thread ranges of :meth:`~MujocoDynamics.linearize`
run their per-step loops in C (``wam_ofc_gym/csrc/sim.c``), calling ``mj_step`` / ``mjd_transitionFD``
through function pointers on the same ``MjModel`` / ``MjData`` and writing the same arrays
(``qpos``, ``qvel``, ``ctrl``, ``qfrc_applied``, ``dof_damping``, through the bindings' numpy views, which
alias MuJoCo's memory). They repeat the Python path's operations one for one (both take ``atan`` from the C
library, see :func:`_atan`), so they leave the same ``MjData`` state and the same numbers, up to the
summation order of the small matrix products (numpy's BLAS): ~1e-16 relative in rollouts, ~1e-14 in A, B.
(ILQG's line search branches on such bits: a solve may take a different number of iterations on each path.)
The Python path stays as the reference (``NATIVE = False`` or ``WAM_OFC_NATIVE=0`` selects it);
``tests/test_native_sim.py`` compares the two. On the 7-DoF reach (N = 800, one thread) the C closed-loop
rollout costs ~1.1x raw ``mj_step`` x N in a Python loop (the Python path ~5x) and :meth:`~MujocoDynamics.linearize`
~1.1x bare ``mjd_transitionFD`` x N (the Python path ~1.7x); ``bench/dynamics_speed.py`` measures it.
"""

from __future__ import annotations

import ctypes
import os

import mujoco
import numpy as np

from . import fd_linearize, native
from .internal_model import internal_model
from .sim_native import (  # noqa: F401  (re-exported: the tests read dynamics._KERNELS)
    _FRICTION_EXPLICIT,
    _FRICTION_IMPLICIT,
    _FRICTION_NONE,
    _KERNELS,
    _MJ_SET_STATE,
    _NativeSim,
    _atan,
)

TWO_OVER_PI = 2.0 / np.pi
FD_CENTERED_FROM_DT = 0.005
"""MuJoCo step (s) from which ``fd_centered=None`` uses centred differences (forward ones below)."""

NATIVE = True
"""Switch of the C kernels (``wam_ofc_gym/csrc/sim.c``): when true and the native library is loaded, the
per-step loops run in C; when false (or without the library) the pure-Python reference path runs. Read at
every call, so tests can monkeypatch it (``monkeypatch.setattr(dynamics, "NATIVE", False)``)."""

def _use_native() -> bool:
    """True when the C kernels are loaded and :data:`NATIVE` is set."""
    return NATIVE and _KERNELS is not None


def _call(fn, *args) -> None:
    """Call a kernel of sim.c; its only failure (-1) is a size it does not support, never the WAM's."""
    if fn(*args) != 0:  # pragma: no cover - guarded by the constructor's nv in (4, 7)
        raise RuntimeError(f"native kernel {fn.__name__} rejected the model's sizes")


def start_state(d: mujoco.MjData, x: np.ndarray, nq: int) -> None:
    """Put x (nx,) = (q (nq,) rad, q̇ rad/s) into ``d`` at time 0 with no warm start of MuJoCo's constraint
    solver (the stiction model's friction and stops), so that the step from it depends on its state and control
    alone, not on what this ``MjData`` solved before (else plans differ in their last bits by the jobs solved
    before them in a process, serially vs on Dask). Every rollout and linearization point starts so (the C
    kernels' ``reset_sig`` likewise); the plant starts each episode the same way (``mj_resetData`` zeroes
    ``qacc_warmstart``)."""
    d.qpos[:] = x[:nq]
    d.qvel[:] = x[nq:]
    d.time = 0.0
    d.qacc_warmstart[:] = 0.0


class MujocoDynamics:
    """Discrete-time internal model x_{k+1} = f(x_k, u_k) of the WAM (eqs. 4, 10, 11).

    Args:
        model: the plant's ``MjModel`` (the env's, scene or robot-only, 4 or 7 DoF). Its rigid-body
            parameters (body masses, inertias, centres of mass, armature) and its friction parameters
            (``dof_damping`` = B, ``dof_frictionloss`` = b_c) are copied; the model itself is not modified.
        dt: integration step of one MuJoCo step, s (default: ``model.opt.timestep``).
        substeps: MuJoCo steps per planner step (control held); the planner's step is ``dt * substeps``.
        coulomb_steepness: s of eq. 10, s/rad (paper: 20).
        mass_scale: factor on every body mass and inertia (a deliberately mismatched model for robustness
            studies; the armature, a motor property, is not scaled). 1 = the plant's values.
        friction: ``False`` drops the whole friction model b(q_dot) of eq. 10 (viscous and Coulomb).
        joint_limits: keep MuJoCo's joint-limit constraints (hard stops) in the model. Default ``False``:
            eq. 11 has none, and the stops make the dynamics non-smooth.
        fd_eps: perturbation of the finite differences in :meth:`linearize` (rad, rad/s, N m).
        fd_centered: centred (True) or forward (False) differences in :meth:`linearize`; ``None``
            (default): forward for ``dt`` < :data:`FD_CENTERED_FROM_DT` (5 ms), centred above (see the module
            docstring).
        threads: threads of :meth:`linearize` (default ``min(2, os.cpu_count())``; 1 = serial). Horizons
            shorter than 64 steps always run serially.
        derivatives: how :meth:`linearize` computes A, B: ``"pinocchio"`` (analytic, Pinocchio's ABA
            derivatives, :mod:`wam_ofc_gym.analytic`: 4x faster than the FD and more accurate),
            ``"fd"`` (MuJoCo's ``mjd_transitionFD`` plus the friction correction) or ``None`` (default):
            Pinocchio where it is installed and reproduces the model (not with ``joint_limits=True``),
            else FD.
        coulomb_model: the Coulomb friction model: ``"arctan"`` (default, eq. 10's smooth b_c (2/pi) arctan(s q_dot))
            or ``"stiction"``: the plant's own true Coulomb friction with stiction (MuJoCo ``frictionloss``
            = b_c, a soft constraint solved in every step), so that rollouts predict the plant's stops.
            It is not smooth: pair it, as the *rollout* model, with an ``"arctan"`` model for the derivatives
            (:class:`~wam_ofc_gym.problem.ReachProblem`'s ``rollout_dynamics``); its own :meth:`linearize` is
            finite differences through MuJoCo's constraint solver (``derivatives`` must not be
            ``"pinocchio"``).

    Attributes:
        model, data: the model's own ``MjModel`` / ``MjData``.
        source_model: the model it was built from (kept to rebuild it at another step, not modified).
        nq, nv, nu, nx: sizes (nx = nq + nv).
        viscous: (nv,) B, N m s/rad. coulomb: (nv,) b_c, N m (both zero with ``friction=False``).
        fd_eps, fd_centered, threads: the linearisation options above.
        step_dt: duration of one planner step, ``dt * substeps``, s.
        u_min, u_max: (nu,) actuator torque bounds (``ctrlrange``), N m.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        dt: float | None = None,
        substeps: int = 1,
        coulomb_steepness: float = 20.0,
        mass_scale: float = 1.0,
        friction: bool = True,
        joint_limits: bool = False,
        fd_eps: float = 1e-6,
        fd_centered: bool | None = None,
        threads: int | None = None,
        implicit_friction: bool = True,
        derivatives: str | None = None,
        coulomb_model: str = "arctan",
    ):
        if not isinstance(model, mujoco.MjModel):
            raise ValueError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if model.nv not in (4, 7) or model.nq != model.nv or model.nu != model.nv:
            raise ValueError(f"model must be a 4- or 7-DoF WAM (nq = nv = nu), got nq={model.nq} nv={model.nv} nu={model.nu}")
        dt = float(model.opt.timestep) if dt is None else dt
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (np.isfinite(coulomb_steepness) and coulomb_steepness > 0):
            raise ValueError(f"coulomb_steepness must be > 0 s/rad, got {coulomb_steepness!r}")
        if not (np.isfinite(mass_scale) and mass_scale > 0):
            raise ValueError(f"mass_scale must be > 0, got {mass_scale!r}")
        if not (np.isfinite(fd_eps) and 0 < fd_eps < 1e-2):
            raise ValueError(f"fd_eps must be in (0, 1e-2), got {fd_eps!r}")
        if fd_centered is not None and not isinstance(fd_centered, (bool, np.bool_)):
            raise ValueError(f"fd_centered must be None or a bool, got {fd_centered!r}")
        if threads is None:
            threads = min(2, os.cpu_count() or 1)
        if not isinstance(threads, (int, np.integer)) or isinstance(threads, bool) or threads < 1:
            raise ValueError(f"threads must be None or an integer >= 1, got {threads!r}")
        if coulomb_model not in ("arctan", "stiction"):
            raise ValueError(f"coulomb_model must be 'arctan' or 'stiction', got {coulomb_model!r}")
        if coulomb_model == "stiction" and derivatives == "pinocchio":
            raise ValueError("derivatives='pinocchio' needs coulomb_model='arctan' (Pinocchio has no stiction model)")
        m, viscous, coulomb = internal_model(model, dt=dt, mass_scale=mass_scale, friction=friction,
                                             joint_limits=joint_limits, coulomb_model=coulomb_model)
        dof = m.nv
        self.source_model = model
        self.model = m
        self.data = mujoco.MjData(m)
        mujoco.mj_setConst(m, self.data)
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self.nx = self.nq + self.nv
        self.dt = dt
        self.substeps = int(substeps)
        self.step_dt = dt * self.substeps
        self.steepness = float(coulomb_steepness)
        self.mass_scale = float(mass_scale)
        self.friction = bool(friction)
        self.joint_limits = bool(joint_limits)
        self.viscous = viscous
        self.coulomb = coulomb
        self.coulomb_model = coulomb_model
        # the arctan term of eq. 10 that this class adds itself (none when MuJoCo models stiction)
        self._has_coulomb = bool(np.any(coulomb)) and coulomb_model == "arctan"
        self._c = TWO_OVER_PI * coulomb if coulomb_model == "arctan" else np.zeros(dof)  # b_c (2/pi)
        self.fd_eps = float(fd_eps)
        self._fd_centered_arg = fd_centered
        # auto: forward differences at the fine step, centred ones from 5 ms up (see the module docstring)
        self.fd_centered = bool(dt >= FD_CENTERED_FROM_DT) if fd_centered is None else bool(fd_centered)
        self.threads = int(threads)
        if not isinstance(implicit_friction, (bool, np.bool_)):
            raise ValueError(f"implicit_friction must be a bool, got {implicit_friction!r}")
        self.implicit_friction = bool(implicit_friction) and self._has_coulomb
        self._workers: list = []  # per-thread (MjModel, MjData, Aj, Bj) of linearize, created on first use
        # controls are clamped to ctrlrange by MuJoCo itself (identically to np.clip): rollouts with these
        # bounds can skip the per-step clip
        self._mj_clamps = not (m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)) and bool(
            np.all(m.actuator_ctrllimited))
        self.u_min = m.actuator_ctrlrange[:, 0].copy()
        self.u_max = m.actuator_ctrlrange[:, 1].copy()
        self._Aj = np.zeros((self.nx, self.nx))
        self._Bj = np.zeros((self.nx, self.nu))
        self._native_main = None  # (key, referenced objects, _NativeSim) of self.model / self.data, on first use
        if derivatives not in (None, "fd", "pinocchio"):
            raise ValueError(f"derivatives must be None, 'fd' or 'pinocchio', got {derivatives!r}")
        self._derivatives_arg = derivatives
        self._linearizer = None
        if derivatives != "fd":
            from . import analytic

            if derivatives == "pinocchio" or (analytic.available() and not self.joint_limits
                                              and coulomb_model == "arctan"):
                self._linearizer = analytic.PinocchioLinearizer(self)
        self.derivatives = "fd" if self._linearizer is None else "pinocchio"

    def __getstate__(self) -> dict:
        """Pickling / ``copy.deepcopy``: everything but the C kernels' cached view (raw addresses, rebuilt on
        first use)."""
        state = self.__dict__.copy()
        state["_native_main"] = None
        state["_linearizer"] = None  # Pinocchio objects: rebuilt by __setstate__
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickled / copied model (rebuilding its Pinocchio linearizer)."""
        self.__dict__.update(state)
        if self.derivatives == "pinocchio":
            from . import analytic

            self._linearizer = analytic.PinocchioLinearizer(self)

    # ------------------------------------------------------------------ native kernels
    def _native_sim(self, m: mujoco.MjModel, d: mujoco.MjData) -> _NativeSim:
        """The C kernels' view of one (model, data) pair: addresses of the arrays they read and write (the
        numpy views of the bindings alias MuJoCo's memory, so these are the structs' own arrays), the
        MuJoCo function pointers and this model's friction parameters (``self.viscous``, ``self._c``, read in
        place)."""
        if self.implicit_friction:
            mode = _FRICTION_IMPLICIT
        elif self._has_coulomb:
            mode = _FRICTION_EXPLICIT
        else:
            mode = _FRICTION_NONE
        return _NativeSim(
            m=m._address, d=d._address, mj_step=native.MJ.mj_step, mjd_transitionFD=native.MJ.mjd_transitionFD,
            mj_setState=_MJ_SET_STATE, qpos=native.ptr(d.qpos), qvel=native.ptr(d.qvel), ctrl=native.ptr(d.ctrl),
            qfrc_applied=native.ptr(d.qfrc_applied), dof_damping=native.ptr(m.dof_damping),
            viscous=native.ptr(self.viscous), c=native.ptr(self._c), steepness=self.steepness, nq=self.nq,
            nv=self.nv, nu=self.nu, substeps=self.substeps, friction_mode=mode,
            reset_sig=int(mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_WARMSTART),
        )

    def _main_sim(self) -> _NativeSim:
        """:meth:`_native_sim` of ``self.model`` / ``self.data``, cached; rebuilt when one of the objects it
        points into or one of its parameters was replaced (the cache holds the objects, so ids stay unique)."""
        objs = (self.model, self.data, self.viscous, self._c)
        key = tuple(map(id, objs)) + (self.steepness, self.substeps, self.implicit_friction, self._has_coulomb)
        c = self._native_main
        if c is None or c[0] != key:
            c = self._native_main = (key, objs, self._native_sim(self.model, self.data))
        return c[2]

    def with_timestep(self, dt: float, substeps: int = 1) -> "MujocoDynamics":
        """The same internal model (same source model and options) with another step ``dt`` (s) and
        ``substeps`` (multi-resolution, section IV-C)."""
        return MujocoDynamics(
            self.source_model, dt=dt, substeps=substeps, coulomb_steepness=self.steepness,
            mass_scale=self.mass_scale, friction=self.friction, joint_limits=self.joint_limits, fd_eps=self.fd_eps,
            fd_centered=self._fd_centered_arg, threads=self.threads, implicit_friction=self.implicit_friction,
            derivatives=self._derivatives_arg, coulomb_model=self.coulomb_model,
        )

    # ------------------------------------------------------------------ eq. 10 (smooth Coulomb part)
    def coulomb_force(self, qd: np.ndarray) -> np.ndarray:
        """Smooth Coulomb friction torque -b_c (2/pi) arctan(s q_dot) of eq. 10 (the part MuJoCo does not
        model; the viscous part is ``dof_damping``), (nv,) or (..., nv) N m."""
        return -self._c * np.arctan(self.steepness * np.asarray(qd))

    def coulomb_derivative(self, qd: np.ndarray) -> np.ndarray:
        """d(coulomb_force)/d q_dot (diagonal), (nv,) or (..., nv), N m s/rad (<= 0)."""
        sq = self.steepness * np.asarray(qd)
        return -self._c * self.steepness / (1.0 + sq * sq)

    # ------------------------------------------------------------------ stepping
    def _set_state(self, x: np.ndarray) -> None:
        """Start a step or rollout of ``self.data`` from x (nx,) (:func:`start_state`)."""
        start_state(self.data, x, self.nq)
        self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 0

    def _diverged(self) -> bool:
        """True when MuJoCo hit a non-finite or huge acceleration since :meth:`_set_state` (it then resets
        the state silently, so the rest of a rollout would be meaningless)."""
        return self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0

    def _advance(self, u: np.ndarray) -> None:
        """Apply u for ``substeps`` MuJoCo steps from the current state of ``self.data``."""
        m, d = self.model, self.data
        d.ctrl[:] = u
        for _ in range(self.substeps):
            self._substep(m, d)
        if self.implicit_friction:
            m.dof_damping[:] = self.viscous

    def _substep(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """One MuJoCo step of ``(m, d)`` (a copy of :attr:`model`) with the friction of eq. 10 set up as this
        model steps it (linearly implicit, explicit or none). With implicit friction it leaves
        ``m.dof_damping = B + c_s``: the caller restores ``viscous`` after its last substep."""
        if self.implicit_friction:
            self._prepare_friction(m, d)
        elif self._has_coulomb:
            d.qfrc_applied[:] = -self._c * _atan(self.steepness * d.qvel)
        mujoco.mj_step(m, d)

    def _prepare_friction(self, m: mujoco.MjModel, d: mujoco.MjData):
        """Set up one MuJoCo step with the arctan Coulomb friction of eq. 10 treated linearly implicitly.

        With f(q_dot) = -b_c (2/pi) arctan(s q_dot) and its slope -c_s(q_dot) (c_s >= 0), the step uses
        f(q_dot_k) + f'(q_dot_k) (q_dot_{k+1} - q_dot_k): MuJoCo's Euler integrator treats ``dof_damping``
        implicitly, so ``dof_damping = B + c_s`` and ``qfrc_applied = f + c_s q_dot_k`` give exactly that.
        An explicit f is unstable where dt c_s / M_jj > 2: at rest c_s = b_c (2/pi) s, 0.84 N m s/rad for the
        wrist's joint 7 (M_77 ~ 4e-4 kg m^2, ratio 4.4), which made ILQG's velocity gains on the wrist
        positive (cancelling a spurious oscillation of the model) and unstable on the plant.

        Returns ``(q_dot_k, s q_dot_k, c_s)`` (nv,) each, for :meth:`linearize`.
        """
        qd = d.qvel.copy()
        sq = self.steepness * qd
        cs = self._c * self.steepness / (1.0 + sq * sq)
        m.dof_damping[:] = self.viscous + cs
        d.qfrc_applied[:] = -self._c * _atan(sq) + cs * qd
        return qd, sq, cs

    def _check_x(self, x, name="x") -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.nx,):
            raise ValueError(f"{name} must have shape ({self.nx},) (q rad, q_dot rad/s), got {x.shape}")
        return x

    def _check_us(self, us) -> np.ndarray:
        us = np.asarray(us, dtype=float)
        if us.ndim != 2 or us.shape[1] != self.nu:
            raise ValueError(f"us must have shape (N, {self.nu}) (N m), got {us.shape}")
        return us

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One planner step: x (nx,) and u (nu,) N m -> x_next (nx,) after ``step_dt`` s.

        u is applied as is, except that MuJoCo clamps it to the actuator ``ctrlrange`` (as the plant does).
        """
        x = self._check_x(x)
        u = np.asarray(u, dtype=float)
        if u.shape != (self.nu,):
            raise ValueError(f"u must have shape ({self.nu},) (N m), got {u.shape}")
        self._set_state(x)
        if _use_native():
            xs = np.empty((2, self.nx))
            u = np.ascontiguousarray(u)  # bound to a name: alive during the call
            _call(_KERNELS.wam_sim_rollout, ctypes.byref(self._main_sim()), 1, native.ptr(u), native.ptr(xs))
            return np.full(self.nx, np.nan) if self._diverged() else xs[1].copy()
        self._advance(u)
        if self._diverged():
            return np.full(self.nx, np.nan)
        return np.concatenate([self.data.qpos, self.data.qvel])

    def rollout(self, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Open-loop rollout: x0 (nx,), us (N, nu) N m -> xs (N+1, nx) with xs[0] = x0."""
        x0 = self._check_x(x0, "x0")
        us = self._check_us(us)
        nq, d = self.nq, self.data
        xs = np.empty((len(us) + 1, self.nx))
        xs[0] = x0
        self._set_state(x0)
        if _use_native():
            us = np.ascontiguousarray(us)  # bound to a name: alive during the call
            _call(_KERNELS.wam_sim_rollout, ctypes.byref(self._main_sim()), len(us), native.ptr(us), native.ptr(xs))
            if self._diverged():
                xs[1:] = np.nan
            return xs
        for t in range(len(us)):
            self._advance(us[t])
            xs[t + 1, :nq] = d.qpos
            xs[t + 1, nq:] = d.qvel
        if self._diverged():  # an unstable rollout: report it as non-finite, never as a reset state
            xs[1:] = np.nan
        return xs

    def rollout_closed_loop(
        self,
        x0: np.ndarray,
        xs_ref: np.ndarray,
        us_ref: np.ndarray,
        K: np.ndarray,
        k: np.ndarray,
        alpha: float = 1.0,
        u_min: np.ndarray | None = None,
        u_max: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop rollout u_t = clip(us_ref[t] + alpha k[t] + K[t] (x_t - xs_ref[t])) (eqs. 7-8).

        Args:
            x0: (nx,) start state. xs_ref: (N+1, nx) or (N, nx) reference states. us_ref: (N, nu) N m.
            K: (N, nu, nx) feedback gains. k: (N, nu) feed-forward corrections, N m. alpha: step size.
            u_min, u_max: (nu,) clip bounds, N m (default: the actuator bounds).

        Returns:
            ``(xs (N+1, nx), us (N, nu))``: the visited states and the applied (clipped) controls.
        """
        x0 = self._check_x(x0, "x0")
        us_ref = self._check_us(us_ref)
        N = len(us_ref)
        lo = self.u_min if u_min is None else np.asarray(u_min, dtype=float)
        hi = self.u_max if u_max is None else np.asarray(u_max, dtype=float)
        K = np.asarray(K, dtype=float)
        xs_ref = np.asarray(xs_ref, dtype=float)
        ff = us_ref + alpha * np.asarray(k, dtype=float)
        # with the actuator bounds MuJoCo's own ctrl clamping is the clip (same min/max): clip once at the end
        clip_each = not (self._mj_clamps and np.array_equal(lo, self.u_min) and np.array_equal(hi, self.u_max))
        nq, d = self.nq, self.data
        xs = np.empty((N + 1, self.nx))
        us = np.empty((N, self.nu))
        xs[0] = x0
        native_args = self._closed_loop_args(N, xs_ref, ff, K, lo, hi) if _use_native() else None
        self._set_state(x0)
        if native_args is not None:  # (the arrays stay alive in native_args during the call)
            _call(_KERNELS.wam_sim_rollout_closed_loop, ctypes.byref(self._main_sim()), N,
                  *[native.ptr(a) for a in native_args], int(clip_each), native.ptr(xs), native.ptr(us))
            if self._diverged():
                xs[1:] = np.nan
            return xs, us
        x = xs[0]
        dx = np.empty(self.nx)
        matmul, subtract, clip, advance = np.matmul, np.subtract, np.clip, self._advance
        for t in range(N):
            u = us[t]
            subtract(x, xs_ref[t], out=dx)
            matmul(K[t], dx, out=u)
            u += ff[t]
            if clip_each:
                clip(u, lo, hi, out=u)
            advance(u)
            x = xs[t + 1]
            x[:nq] = d.qpos
            x[nq:] = d.qvel
        if not clip_each:
            np.clip(us, lo, hi, out=us)
        if self._diverged():  # an unstable rollout: report it as non-finite, never as a reset state
            xs[1:] = np.nan
        return xs, us

    def _closed_loop_args(self, N, xs_ref, ff, K, lo, hi):
        """C-contiguous float64 arrays (xs_ref, ff, K, lo, hi) for the C closed loop, or ``None`` when the
        arguments are not of the standard shapes ((>= N, nx), (N, nu), (N, nu, nx), (nu,) after
        broadcasting the bounds): the Python path then handles them (and raises its own errors)."""
        nx, nu = self.nx, self.nu
        if (K.shape != (N, nu, nx) or ff.shape != (N, nu) or xs_ref.ndim != 2 or xs_ref.shape[0] < N
                or xs_ref.shape[1] != nx):
            return None
        try:
            lo = np.ascontiguousarray(np.broadcast_to(lo, (nu,)), dtype=float)
            hi = np.ascontiguousarray(np.broadcast_to(hi, (nu,)), dtype=float)
        except ValueError:
            return None
        return [np.ascontiguousarray(a, dtype=float) for a in (xs_ref, ff, K)] + [lo, hi]

    # ------------------------------------------------------------------ eq. 4: linearisation
    def linearize(self, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians A_k = df/dx, B_k = df/du of the planner step along a trajectory (eq. 4).

        Args:
            xs: (N+1, nx) or (N, nx) states (row N, if present, is ignored). us: (N, nu) N m.

        Returns:
            ``(A (N, nx, nx), B (N, nx, nu))``. MuJoCo's FD (``mjd_transitionFD``, forward or centred per
            ``fd_centered``; steps split over ``threads`` threads) per substep plus
            the analytic derivative of the arctan Coulomb term; substeps chained. Each substep is evaluated
            on the model's own rollout from xs[k] (xs[k+1] is not used).
        """
        us = self._check_us(us)
        N = len(us)
        xs = np.asarray(xs, dtype=float)
        if xs.ndim != 2 or xs.shape[0] < N or xs.shape[1] != self.nx:
            raise ValueError(f"xs must have shape ({N + 1}, {self.nx}) or ({N}, {self.nx}), got {xs.shape}")
        if self._linearizer is not None:
            return self._linearizer.linearize(xs, us)
        return fd_linearize.linearize(self, xs, us)
