"""Analytic linearisation of the planner's internal model (eq. 4) with Pinocchio's ABA derivatives.

:class:`PinocchioLinearizer` computes the same A_k = df/dx, B_k = df/du as
:meth:`wam_ofc_gym.dynamics.MujocoDynamics.linearize` (MuJoCo's finite differences plus the analytic arctan
correction), but from the closed-form derivatives of the articulated-body algorithm
(``pinocchio.computeABADerivatives``, one call per MuJoCo step) instead of 2 nx + nu + 1 (forward) or
2 (2 nx + nu) (centred) model evaluations per step. Pinocchio is optional (``pip install pin==4.0.0``);
:func:`available` tells whether it imports.

The step being differentiated
-----------------------------
One MuJoCo step of :class:`~wam_ofc_gym.dynamics.MujocoDynamics` (robot-only model, hinge joints,
``mjINT_EULER``, constraints disabled, unit-gear motors) from x = (q, v) with the clamped torque u is
MuJoCo's semi-implicit Euler step with implicit joint damping D = diag(``dof_damping``) (``mj_Euler``):

    (M(q) + h D) a = u + f_app - D v - b(q, v),        v' = v + h a,        q' = q + h v',

with h the MuJoCo step (s), M the mass matrix including the armature, b = C(q, v) v + g(q) the bias force
(``qfrc_bias``, Pinocchio's ``rnea(q, v, 0)``) and f_app = ``qfrc_applied``. The smooth friction of eq. 10,
phi(v) = -c arctan(s v) - B v (c = b_c 2/pi, N m; s the steepness, s/rad; B the viscous coefficients,
N m s/rad), enters in one of three ways (the model's options):

* linearly implicit (default, ``implicit_friction=True``): D = B + c_s(v), f_app = -c arctan(s v) + c_s(v) v
  with c_s(v) = c s / (1 + s^2 v^2) = -d(-c arctan(s v))/dv;
* explicit (``implicit_friction=False``): D = B, f_app = -c arctan(s v);
* none (``friction=False``): D = 0, f_app = 0.

In all three u + f_app - D v = u + phi(v), so  (M + h D) a = u + phi(v) - b(q, v).

ABA with a shifted armature
---------------------------
D is diagonal and constant in q, so M + h D is the mass matrix of the same arm with the armature
increased by h D. Pinocchio's ABA (and its derivatives) include ``model.armature``; with it set to
``armature + h D(v)`` (per step, D depends on v in the implicit mode) and tau = u + phi(v),
``computeABADerivatives(q, v, tau)`` returns

    a          = (M + hD)^-1 (tau - b)                         (data.ddq: the step's acceleration)
    ddq_dq     = -(M + hD)^-1 (dM/dq a + db/dq)   = da/dq       (exact: hD does not depend on q)
    ddq_dv     = -(M + hD)^-1 db/dv                            (the rigid-body part of da/dv)
    W = Minv   = (M + hD)^-1                     = da/du       (data.Minv, full symmetric)

Differentiating (M + h D(v)) a = u + phi(v) - b in v, with phi'(v) = -(B + c_s(v)) and, in the implicit
mode, D'(v) = c_s'(v) = -2 c s^2 (s v) / (1 + s^2 v^2)^2 (diagonal):

    da/dv = ddq_dv - W diag(B + c_s(v) + h c_s'(v) a)          (the last term only in the implicit mode)

(the explicit mode has the same formula without h c_s' a; no friction: B = c = 0, da/dv = ddq_dv).
MuJoCo's FD holds ``qfrc_applied`` and ``dof_damping`` fixed, which is why
:meth:`~wam_ofc_gym.dynamics.MujocoDynamics.linearize` adds those friction terms by hand; here they are part
of the formula. With these, one MuJoCo step has the Jacobians (nv x nv blocks, I the identity)

    A_j = [[I + h^2 da/dq,  h I + h^2 da/dv],        B_j = [[h^2 W],
           [    h da/dq,      I + h da/dv  ]],              [ h W ]],

and the planner step of ``substeps`` MuJoCo steps with the control held is their chain (eq. 4)

    A_k = A_{s-1} ... A_0,        B_k = sum_j (A_{s-1} ... A_{j+1}) B_j.

The column i of every B_j is zeroed when u_k,i is strictly outside its ``ctrlrange`` (MuJoCo clamps it, so
it has no effect); the dynamics are evaluated at the clamped control (at a bound the result is the derivative
w.r.t. the joint torque, what MuJoCo's inward one-sided FD returns too).

Implementation
--------------
The substep states are MuJoCo's own: substep 0 of step k is xs[k]; substeps j >= 1 (``substeps`` > 1 only)
are obtained by stepping a private copy of the dynamics' MjModel / MjData exactly as the dynamics steps
(same friction set-up per step), as :meth:`MujocoDynamics.linearize` does. The friction terms are computed
for all N * substeps steps at once in numpy; then one Python loop makes one ``computeABADerivatives`` call per
step and copies ddq_dq, ddq_dv, Minv, ddq out of Pinocchio's data; everything else (the friction column
terms, the block assembly, the substep chain, the control mask) is batched numpy over the N steps.

Rigid-body parameters: the Pinocchio model is built from the MJCF asset of the dynamics' model
(``envs/assets/wam{4,7}.xml``, kinematics: joint placements and axes), and each link's inertia (mass,
centre of mass, rotational inertia from MuJoCo's principal inertia and ``body_iquat``), the armature and the
gravity vector are then copied from ``dynamics.model`` -- the model MujocoDynamics integrates, i.e. already
with the source model's parameters and ``mass_scale`` applied to masses and inertias (armature unscaled).
The constructor checks M(q) and b(q, v) against MuJoCo at a few random states (relative 1e-9).

The friction parameters and options are read from the dynamics at every call (``viscous``, ``_c`` = b_c 2/pi,
``steepness``, ``implicit_friction``, ``_has_coulomb``; the substep chain calls its ``_prepare_friction``),
so this module follows :mod:`wam_ofc_gym.dynamics`'s internals and must change with them.

Accuracy (``tests/test_analytic.py``, errors per step relative to max |A_k|, resp. max |B_k|, on a real
trajectory of the left reach; 4 and 7 DoF, friction on / off, 2 ms, 10 ms, 5 substeps of 2 ms):
vs centred differences of ``MujocoDynamics.step`` (eps 1e-6) ~1e-9 typically, at most 1.2e-7 (7-DoF without
friction at 10 ms, where the FD's rounding error dominates: 8.7e-9 with eps 1e-4); vs
:meth:`MujocoDynamics.linearize` with centred differences <= 3e-7, with its default forward differences at
2 ms <= 1.4e-6 (their O(eps) truncation error). On the ILQG solves the two linearisations give the same plans
(7-DoF left / center reaches: same iterations, costs equal to 1e-7 relative; 4-DoF: the multi-resolution
path differs by a few iterations, costs within 0.06%).

Speed (``bench/derivatives_speed.py``, N = 800 at 2 ms, one thread, shared 2-core machine): 4-DoF 5.1 ms vs
18 ms for the FD path, 7-DoF 7.4 ms vs 32 ms (x3.6-3.9); at 10 ms, where the FD is centred, x5-7. The floor
is the Python binding: pin 4.0.0 copies the whole ``Model`` at every ``computeABADerivatives`` call (its
mimic-joint check extracts the model by value), ~3-4 us of the ~6.5 us per call on the 7-DoF arm, which is
why the model here is a frame-free copy of the MJCF's (:func:`_frameless_copy`). Not thread-parallel (one
Pinocchio data; the FD path can split the steps over threads).
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from .model import ASSETS, arm_spec, full_mass_matrix

_AVAILABLE: bool | None = None


def available() -> bool:
    """True when ``pinocchio`` (pip package ``pin``) imports."""
    global _AVAILABLE
    if _AVAILABLE is None:
        try:
            import pinocchio  # noqa: F401
        except Exception:  # pragma: no cover - depends on the optional extra
            _AVAILABLE = False
        else:
            _AVAILABLE = True
    return _AVAILABLE


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a MuJoCo unit quaternion (w, x, y, z)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=float))
    return R.reshape(3, 3)


def _frameless_copy(pin, model):
    """The same kinematic tree (joints, placements, inertias) without the MJCF's frames (bodies, sites).

    pin 4.0.0's Python bindings copy the whole ``Model`` on every call of ``aba`` /
    ``computeABADerivatives`` (their mimic-joint check extracts it by value), which costs more than the
    algorithm itself on a 7-DoF arm; a model without the 16 named frames copies about 1 us faster."""
    out = pin.Model()
    for j in range(1, model.njoints):
        jid = out.addJoint(model.parents[j], model.joints[j], model.jointPlacements[j], model.names[j])
        out.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
    out.armature = model.armature.copy()
    out.gravity = model.gravity
    return out


class PinocchioLinearizer:
    """Analytic A_k, B_k of a :class:`~wam_ofc_gym.dynamics.MujocoDynamics` (eq. 4) via Pinocchio.

    Args:
        dynamics: the internal model to linearise (4 or 7 DoF, any ``dt``, ``substeps``, ``mass_scale``,
            ``friction``, ``implicit_friction``). Its friction parameters (``viscous``, ``coulomb``,
            ``steepness``, ``implicit_friction``) are read at every :meth:`linearize` call; its rigid-body
            parameters at construction.

    Raises:
        ImportError: pinocchio is not installed (see :func:`available`).
        ValueError: options whose dynamics this class does not reproduce: ``joint_limits=True`` (MuJoCo's
            joint-limit constraints), a non-Euler integrator, ``eulerdamp`` disabled, joint springs,
            gravity compensation, fluid forces, non-hinge joints; or a Pinocchio model whose M(q), b(q, v)
            do not match MuJoCo's.

    Attributes:
        dynamics: the linearised model. pin_model, pin_data: the Pinocchio model (armature = MuJoCo's) and
        its data. nq, nv, nu, nx: sizes. h: MuJoCo step, s. substeps: MuJoCo steps per planner step.
    """

    def __init__(self, dynamics):
        if not available():
            raise ImportError("PinocchioLinearizer needs pinocchio: pip install pin==4.0.0")
        import pinocchio as pin

        self._pin = pin
        m = dynamics.model
        if dynamics.joint_limits:
            raise ValueError("PinocchioLinearizer does not model joint limits (MujocoDynamics(joint_limits=True)): "
                             "MuJoCo's limit constraints are not in the ABA derivatives")
        if not (m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)):
            raise ValueError("PinocchioLinearizer needs MuJoCo's constraints disabled (no joint limits, no contacts)")
        if m.opt.integrator != int(mujoco.mjtIntegrator.mjINT_EULER):
            raise ValueError("PinocchioLinearizer reproduces MuJoCo's Euler step only, "
                             f"got integrator {m.opt.integrator}")
        if m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP):
            raise ValueError("PinocchioLinearizer needs MuJoCo's implicit damping (eulerdamp enabled)")
        if not np.all(m.jnt_type == int(mujoco.mjtJoint.mjJNT_HINGE)):
            raise ValueError("PinocchioLinearizer supports hinge joints only")
        if np.any(m.jnt_stiffness) or np.any(m.body_gravcomp) or m.opt.density or m.opt.viscosity \
                or np.any(m.opt.wind) or np.any(m.dof_frictionloss):
            raise ValueError("PinocchioLinearizer: joint springs, gravity compensation, fluid forces or "
                             "frictionloss in the model are not supported")
        if m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_GRAVITY):
            raise ValueError("PinocchioLinearizer: gravity disabled in the model is not supported")
        if np.any(m.actuator_forcelimited) or np.any(m.actuator_biastype) or np.any(m.actuator_dyntype):
            raise ValueError("PinocchioLinearizer supports plain motors (no force limits, bias or dynamics)")
        dof = m.nv
        xml = ASSETS / arm_spec(dof).robot_xml
        pm = pin.buildModelFromMJCF(str(xml))
        if pm.nq != m.nq or pm.nv != m.nv:
            raise ValueError(f"Pinocchio model of {xml.name} has nq={pm.nq} nv={pm.nv}, "
                             f"MuJoCo model nq={m.nq} nv={m.nv}")
        pm = _frameless_copy(pin, pm)
        # rigid-body parameters from the MuJoCo model MujocoDynamics integrates (mass_scale applied there)
        for j in range(m.njnt):
            name = m.joint(j).name
            if not pm.existJointName(name):
                raise ValueError(f"Pinocchio model of {xml.name} has no joint {name!r}")
            pj = pm.getJointId(name)
            if pm.joints[pj].idx_v != m.jnt_dofadr[j]:
                raise ValueError(f"joint {name!r}: Pinocchio dof {pm.joints[pj].idx_v}, MuJoCo dof {m.jnt_dofadr[j]}")
            b = m.jnt_bodyid[j]
            if np.any(m.jnt_pos[j]):
                raise ValueError(f"joint {name!r} is offset from its body frame (not the WAM MJCF)")
            R = _quat_to_mat(m.body_iquat[b])
            inertia = R @ np.diag(m.body_inertia[b]) @ R.T
            pm.inertias[pj] = pin.Inertia(float(m.body_mass[b]), m.body_ipos[b].copy(), inertia)
        pm.armature = m.dof_armature.copy()
        pm.gravity = pin.Motion(np.concatenate([m.opt.gravity, np.zeros(3)]))
        self.dynamics = dynamics
        self.pin_model = pm
        self.pin_data = pm.createData()
        self.nq, self.nv, self.nu, self.nx = dynamics.nq, dynamics.nv, dynamics.nu, dynamics.nx
        self.h = float(m.opt.timestep)
        self.substeps = int(dynamics.substeps)
        self._armature = m.dof_armature.copy()
        self._check_against_mujoco()
        # private MuJoCo copy for the substep chain (the implicit friction writes dof_damping per step)
        self._mj_model = copy.deepcopy(m)
        self._mj_data = mujoco.MjData(self._mj_model)

    def _check_against_mujoco(self, tol: float = 1e-9) -> None:
        """M(q) (with armature) and b(q, v) of Pinocchio vs MuJoCo at 3 random states; ValueError if off."""
        pin, pm = self._pin, self.pin_model
        m = self.dynamics.model
        d = mujoco.MjData(m)
        pd = pm.createData()
        rng = np.random.default_rng(0)
        pm.armature = self._armature
        for _ in range(3):
            q = rng.uniform(-1.5, 1.5, self.nq)
            v = rng.uniform(-2.0, 2.0, self.nv)
            d.qpos[:] = q
            d.qvel[:] = v
            mujoco.mj_forward(m, d)
            M = full_mass_matrix(m, d)
            Mp = pin.crba(pm, pd, q)
            Mp = np.triu(Mp) + np.triu(Mp, 1).T
            bp = pin.rnea(pm, pd, q, v, np.zeros(self.nv))
            eM = np.abs(Mp - M).max() / np.abs(M).max()
            eb = np.abs(bp - d.qfrc_bias).max() / max(1.0, np.abs(d.qfrc_bias).max())
            if not (eM < tol and eb < tol):
                raise ValueError(f"Pinocchio model does not match MuJoCo's: relative errors M {eM:.1e}, bias {eb:.1e}")

    # ------------------------------------------------------------------ substep states
    def _substep_states(self, xs: np.ndarray, uc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's own states at the start of every substep: (Q (N s, nq) rad, V (N s, nv) rad/s), row
        k s + j = substep j of planner step k (j = 0: xs[k])."""
        from .dynamics import start_state

        dyn, s, nq = self.dynamics, self.substeps, self.nq
        N = len(uc)
        if s == 1:
            return np.ascontiguousarray(xs[:N, :nq]), np.ascontiguousarray(xs[:N, nq:])
        Q = np.empty((N, s, nq))
        V = np.empty((N, s, self.nv))
        m, d = self._mj_model, self._mj_data
        m.dof_damping[:] = dyn.viscous
        for t in range(N):
            start_state(d, xs[t], nq)
            d.ctrl[:] = uc[t]
            Q[t, 0] = xs[t, :nq]
            V[t, 0] = xs[t, nq:]
            for j in range(1, s):
                dyn._substep(m, d)  # the friction set up as the dynamics steps it
                Q[t, j] = d.qpos
                V[t, j] = d.qvel
        m.dof_damping[:] = dyn.viscous
        return Q.reshape(N * s, nq), V.reshape(N * s, self.nv)

    # ------------------------------------------------------------------ eq. 4
    def linearize(self, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians A_k = df/dx, B_k = df/du of the planner step along a trajectory (eq. 4), analytically.

        Same contract as :meth:`MujocoDynamics.linearize`:

        Args:
            xs: (N+1, nx) or (N, nx) states x = (q rad, q_dot rad/s) (row N, if present, is ignored).
            us: (N, nu) joint torques, N m (clamped to ``ctrlrange`` for the evaluation).

        Returns:
            ``(A (N, nx, nx), B (N, nx, nu))`` (B in (rad, rad/s) per N m); the columns of B of controls
            strictly outside ``ctrlrange`` are zero. Substep j >= 1 of step k is evaluated on the model's own
            rollout from xs[k].
        """
        dyn = self.dynamics
        us = dyn._check_us(us)
        N = len(us)
        xs = np.asarray(xs, dtype=float)
        if xs.ndim != 2 or xs.shape[0] < N or xs.shape[1] != self.nx:
            raise ValueError(f"xs must have shape ({N + 1}, {self.nx}) or ({N}, {self.nx}), got {xs.shape}")
        nv, nx, h, s = self.nv, self.nx, self.h, self.substeps
        uc = np.clip(us, dyn.u_min, dyn.u_max)
        inside = ((us >= dyn.u_min) & (us <= dyn.u_max)).astype(float)  # (N, nu)
        Q, V = self._substep_states(xs, uc)  # (n, nv), n = N s
        n = N * s
        U = np.repeat(uc, s, axis=0) if s > 1 else uc
        # friction phi(v) = -c atan(s v) - B v, its slope -(B + c_s), implicit damping D
        Bv, c, st = dyn.viscous, dyn._c, dyn.steepness
        sq = st * V
        cs = c * st / (1.0 + sq * sq)  # c_s(v) >= 0, N m s/rad
        tau = np.ascontiguousarray(U - c * np.arctan(sq) - Bv * V)  # u + phi(v), N m
        slope = Bv + cs  # -(d phi / dv), (n, nv)
        implicit = dyn.implicit_friction
        D = (Bv + cs) if implicit else np.broadcast_to(Bv, (n, nv))
        arm = np.ascontiguousarray(self._armature + h * D)  # armature of M + h D, (n, nv)

        pin, pm, pd = self._pin, self.pin_model, self.pin_data
        Jq = np.empty((n, nv, nv))
        Jv = np.empty((n, nv, nv))
        W = np.empty((n, nv, nv))
        acc = np.empty((n, nv)) if implicit else None
        aba_derivatives = pin.computeABADerivatives
        # one call per step; the rows are copied out of pin's data (the returned arrays alias it)
        if implicit:
            for q, v, t, ar, jq, jv, w, ac in zip(Q, V, tau, arm, Jq, Jv, W, acc):
                pm.armature = ar
                dq, dv, Mi = aba_derivatives(pm, pd, q, v, t)
                jq[...] = dq
                jv[...] = dv
                w[...] = Mi
                ac[...] = pd.ddq
        else:
            pm.armature = arm[0]
            for q, v, t, jq, jv, w in zip(Q, V, tau, Jq, Jv, W):
                dq, dv, Mi = aba_derivatives(pm, pd, q, v, t)
                jq[...] = dq
                jv[...] = dv
                w[...] = Mi
        pm.armature = self._armature

        # da/dv = ddq_dv - W diag(B + c_s + h c_s' a)
        if implicit:
            dcs = -2.0 * c * st * st * sq / (1.0 + sq * sq) ** 2  # c_s'(v), N m s^2/rad^2
            slope = slope + h * dcs * acc
        Jv -= W * slope[:, None, :]
        mask = np.repeat(inside, s, axis=0) if s > 1 else inside
        W *= mask[:, None, :]  # da/du with the columns of clamped-away controls zeroed

        # one MuJoCo step: A_j, B_j (block form of the module docstring)
        Aj = np.empty((n, nx, nx))
        Aj[:, :nv, :nv] = (h * h) * Jq
        Aj[:, :nv, nv:] = (h * h) * Jv
        Aj[:, nv:, :nv] = h * Jq
        Aj[:, nv:, nv:] = h * Jv
        idx = np.arange(nv)
        Aj[:, idx, idx] += 1.0
        Aj[:, idx, nv + idx] += h
        Aj[:, nv + idx, nv + idx] += 1.0
        Bj = np.empty((n, nx, self.nu))
        Bj[:, :nv] = (h * h) * W
        Bj[:, nv:] = h * W
        if s == 1:
            return Aj, Bj
        # chain the substeps: A = A_{s-1} ... A_0, B = sum_j (A_{s-1} ... A_{j+1}) B_j
        Aj = Aj.reshape(N, s, nx, nx)
        Bj = Bj.reshape(N, s, nx, self.nu)
        A = Aj[:, 0].copy()
        B = Bj[:, 0].copy()
        for j in range(1, s):
            A = np.matmul(Aj[:, j], A)
            B = np.matmul(Aj[:, j], B) + Bj[:, j]
        return A, B
