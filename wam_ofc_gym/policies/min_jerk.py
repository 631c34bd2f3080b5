"""The paper's open-loop baseline: a minimum-jerk joint trajectory tracked by PD or by feed-forward + PD.

Mitrovic et al. (ICRA 2010), section IV-A, compare ILQG with "an open loop optimiser following the minimum
jerk optimisation criterion [3]" (Flash & Hogan, J. Neurosci. 5:1688-1703, 1985) from "the same start and
end position as before", tracked by

    u_k = P (q*_k - q_k) + D (q_dot*_k - q_dot_k)                                  (eq. 16)
    u_k = tau(q*_k, q_dot*_k, q_ddot*_k) + P (q*_k - q_k) + D (q_dot*_k - q_dot_k)  (eq. 17)

with two gain sets: the WAM factory gains P = 2000, D = 500, and P = max diag(L_P), D = max diag(L_D) of
the ILQG feedback gains. These are the paper's conditions (a)-(d) (:data:`CONDITIONS`).

The pieces, each in one place:

* :func:`min_jerk`: the rest-to-rest quintic of Flash & Hogan, sampled on the control grid.
* :func:`~wam_ofc_gym.ik.solve_ik`: an end posture for a target when no ILQG plan is at hand (damped least squares on the
  MuJoCo site Jacobian, joint ranges respected, deterministic).
* :func:`inverse_dynamics`: tau of eq. 17 on the planner's model (:class:`~wam_ofc_gym.dynamics.MujocoDynamics`:
  the robot-only rigid body model with the smooth friction of eq. 10), via ``mujoco.mj_inverse``.
* :func:`gains_from_ilqg`: the (b)/(d) gains from an ILQG gain sequence.
* :class:`MinJerkPolicy`: the controller, with the shared ``reset(obs, info)`` / ``act(obs)`` interface.

Note on the factory gains in simulation: the PD law is evaluated once per 2 ms control step and held
(zero-order hold), as on the robot's 500 Hz loop. A velocity gain D is stable in discrete time only if
D dt / M_ii < 2 (M_ii the joint's inertia incl. the rotor's); with D = 500 this fails for the WAM's distal
joints (joint 4: M_44 ~ 0.08 kg m^2 gives D dt / M_44 ~ 13), so those joints chatter between the torque
limits. We keep the paper's numbers as printed (the default); the chatter shows in the energy of
conditions (a) and (c). ``MinJerkPolicy(damping_cap=beta)`` is the opt-in alternative: each joint's D is
capped at beta M_ii / dt (beta = 1: a dead-beat discrete velocity loop), which removes the chatter.
With that D, the discrete PD loop (MuJoCo's semi-implicit Euler, p = P dt^2 / M_ii, d = D dt / M_ii) is
stable for 0 < p < 4 - 2d = 2; ``stiffness_cap=gamma`` caps P at gamma M_ii / dt^2. It matters for the
7-DoF wrist only (joint 7: M_77 ~ 4e-4 kg m^2 gives P dt^2 / M_77 ~ 21 for P = 2000); on the 4-DoF arm
the cap is above P = 2000 for every joint.

Units: rad, rad/s, rad/s^2, N m, s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics import MujocoDynamics
from ..ik import IKResult, solve_ik  # noqa: F401  (re-exported: the baseline's end posture)
from ..model import full_mass_matrix, load_model
from ..tasks import Target
from .base import ObsLayout, PolicyBase

#: WAM factory PD gains (paper, section IV-A and footnote 6), the same for every joint:
#: P in N m/rad, D in N m s/rad.
FACTORY_GAINS = (2000.0, 500.0)


# ---------------------------------------------------------------------------------------------- reference
@dataclass(frozen=True)
class MinJerkReference:
    """A sampled minimum-jerk joint trajectory (and optionally its feed-forward torque).

    Attributes:
        t: (N+1,) sample times, s (t[0] = 0, t[N] = duration).
        q: (N+1, n) joint angles q*, rad.
        qd: (N+1, n) joint speeds q_dot*, rad/s.
        qdd: (N+1, n) joint accelerations q_ddot*, rad/s^2.
        tau: (N+1, n) inverse-dynamics torque tau(q*, q_dot*, q_ddot*) of eq. 17, N m, or ``None`` (eq. 16).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray | None = None


def min_jerk(q_start, q_end, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest minimum-jerk trajectory (Flash & Hogan 1985, the paper's ref. [3]), per joint.

    With s = t / T and dq = q_end - q_start:
        q*(t)     = q_start + dq (10 s^3 - 15 s^4 + 6 s^5)
        q_dot*(t) = dq / T (30 s^2 - 60 s^3 + 30 s^4)
        q_ddot*(t) = dq / T^2 (60 s - 180 s^2 + 120 s^3)
    Speed and acceleration are zero at both ends; the speed is a symmetric bell with peak 1.875 dq / T at
    t = T / 2.

    Args:
        q_start: (n,) start posture, rad.
        q_end: (n,) end posture, rad.
        duration: T, s (> 0); must be a whole number of steps dt (to 1e-9 s).
        dt: sample step, s (> 0).

    Returns:
        ``(q, qd, qdd)``, each (N+1, n) with N = T / dt: rad, rad/s, rad/s^2, sampled at t = k dt.

    Raises:
        ValueError: mismatched or non-finite postures, non-positive times, or dt not dividing T.
    """
    q_start = np.asarray(q_start, dtype=float)
    q_end = np.asarray(q_end, dtype=float)
    if q_start.ndim != 1 or q_start.shape != q_end.shape:
        raise ValueError(f"q_start and q_end must be (n,) arrays of the same shape, got {q_start.shape} and {q_end.shape}")
    if not (np.all(np.isfinite(q_start)) and np.all(np.isfinite(q_end))):
        raise ValueError("q_start and q_end must be finite (rad)")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    N = int(round(duration / dt))
    if N < 1 or abs(N * dt - duration) > 1e-9:
        raise ValueError(f"dt = {dt} s must divide duration = {duration} s into a whole number (>= 1) of steps")
    T = N * dt
    s = (np.arange(N + 1) / N)[:, None]
    dq = (q_end - q_start)[None, :]
    q = q_start[None, :] + dq * (s**3 * (10.0 - 15.0 * s + 6.0 * s**2))
    qd = dq / T * (s**2 * (30.0 - 60.0 * s + 30.0 * s**2))
    qdd = dq / T**2 * (s * (60.0 - 180.0 * s + 120.0 * s**2))
    q[-1] = q_end  # exact end posture (no rounding in q_start + dq)
    return q, qd, qdd


# ---------------------------------------------------------------------------------------------- eq. 17
def inverse_dynamics(dynamics: MujocoDynamics, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Joint torques tau(q, q_dot, q_ddot) of eq. 17 on the planner's model (eq. 9 with the friction of eq. 10).

    tau = M(q) q_ddot + C(q, q_dot) q_dot + g(q) + b_c (2/pi) arctan(s q_dot) + B q_dot, computed with
    ``mujoco.mj_inverse`` on ``dynamics.model`` (rigid body + armature + viscous ``dof_damping`` = B; no
    joint stops) plus the smooth Coulomb term of ``dynamics.coulomb_force``. MuJoCo's discrete-time inverse
    (``mjENBL_INVDISCRETE``) is used, so that the planner's Euler step with its implicit damping produces
    exactly q_ddot from these torques.

    Args:
        dynamics: the planner's model (:class:`~wam_ofc_gym.dynamics.MujocoDynamics`); its ``model`` is
            not modified (a copy with the flag set is used).
        q, qd, qdd: (N, nv) angles rad, speeds rad/s, accelerations rad/s^2.

    Returns:
        (N, nu) torques, N m (unit-gear motors: joint torque = motor torque).
    """
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    nv = dynamics.nv
    if not (q.shape == qd.shape == qdd.shape) or q.shape[1] != nv:
        raise ValueError(f"q, qd, qdd must all have shape (N, {nv}), got {q.shape}, {qd.shape}, {qdd.shape}")
    m = copy.deepcopy(dynamics.model)
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
    d = mujoco.MjData(m)
    tau = np.empty((len(q), m.nu))
    # with the linearly implicit friction of the planner's step (MujocoDynamics._prepare_friction) the slope
    # c_s = -f'(q_dot_k) joins the implicit damping and its explicit part c_s q_dot_k is added back
    implicit = bool(getattr(dynamics, "implicit_friction", False))
    for k in range(len(q)):
        d.qpos[:] = q[k]
        d.qvel[:] = qd[k]
        d.qacc[:] = qdd[k]
        d.qfrc_applied[:] = 0.0
        if implicit:
            cs = -dynamics.coulomb_derivative(qd[k])
            m.dof_damping[:] = dynamics.viscous + cs
        mujoco.mj_inverse(m, d)
        tau[k] = d.qfrc_inverse - (cs * qd[k] if implicit else 0.0)
    return tau - dynamics.coulomb_force(qd)


# ---------------------------------------------------------------------------------------------- gains
def _gain_vector(value, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be a number or ({n},) numbers, finite and >= 0, got {value!r}")
    return arr.copy()


def gains_from_ilqg(K, *, per_joint: bool = False) -> tuple:
    """The PD gains of conditions (b) and (d): P = max diag(L_P), D = max diag(L_D) (section IV-A).

    ``K`` is an ILQG feedback gain sequence with our sign convention u = us[t] + K[t] (x - xs[t]) (the
    paper's L_k = [L_P L_D]_k, eq. 8), x = (q, q_dot). A stabilising gain pushes back, so its diagonal
    entries are negative; the PD gains of eq. 16 are their negatives: P_i(k) = -K[k, i, i],
    D_i(k) = -K[k, i, nq + i].

    Args:
        K: (N, nu, 2 nv) gains (nu = nv), N m/rad and N m s/rad.
        per_joint: ``False`` (default, NOTES.md item 6's plainest reading): one scalar each, the maximum over
            all k and joints. ``True`` (the alternative reading): (nu,) arrays, the maximum over k per joint.

    Returns:
        ``(P, D)``: floats (N m/rad, N m s/rad), or (nu,) arrays with ``per_joint=True``; never negative
        (a maximum below zero is reported as 0).
    """
    K = np.asarray(K, dtype=float)
    if K.ndim != 3 or K.shape[2] != 2 * K.shape[1] or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be a finite (N, nu, 2 nu) gain sequence, got shape {K.shape}")
    n = K.shape[1]
    idx = np.arange(n)
    P_kj = -K[:, idx, idx]
    D_kj = -K[:, idx, n + idx]
    if per_joint:
        return np.maximum(P_kj.max(axis=0), 0.0), np.maximum(D_kj.max(axis=0), 0.0)
    return max(float(P_kj.max()), 0.0), max(float(D_kj.max()), 0.0)


# ---------------------------------------------------------------------------------------------- policy
class MinJerkPolicy(PolicyBase):
    """Minimum-jerk reference tracked by PD (eq. 16) or inverse-dynamics feed-forward + PD (eq. 17).

    At :meth:`reset` the reference is planned from the measured start posture (the observation's q) to
    the end posture over the task's duration (K 2 ms steps), sampled every 2 ms; with ``mode="id_pd"`` its
    feed-forward torque tau(q*, q_dot*, q_ddot*) is computed on the planner's model (:func:`inverse_dynamics`).
    :meth:`act` reads the plant step k from the observation's phase and returns
    u = tau_k (id_pd only) + P (q*_k - q) + D (q_dot*_k - q_dot), clipped to the actuator bounds.
    No gravity term in ``"pd"`` mode: the paper's eq. 16 has none.

    Args:
        env: a WAM reaching env (wrapped or not); read for its model, horizon, step and bounds.
        mode: ``"pd"`` (eq. 16) or ``"id_pd"`` (eq. 17).
        gains: ``"factory"`` (P = 2000 N m/rad, D = 500 N m s/rad for every joint) or ``(P, D)``, each a
            scalar or an (nu,) array (e.g. :func:`gains_from_ilqg`).
        q_end: the end posture: an (nq,) array in rad (e.g. the last state of the ILQG plan for the same
            target, the paper's "same start and end position"), or ``None`` / ``"ik"`` for
            :func:`solve_ik` towards the episode's target from the arm's nominal q0 (position-only for
            position tasks, position + orientation for pose tasks; cached per target, so all trials of a
            target share one end posture).
        ik_options: extra keyword arguments for :func:`solve_ik`.
        stiffness_cap: ``None`` (default) or gamma in (0, 2): cap each joint's P at gamma M_ii / dt^2, with
            M_ii as for ``damping_cap`` (see the module note).
        damping_cap: ``None`` (default: the gains as given) or beta > 0: cap each joint's D at
            beta M_ii / dt, with M_ii the smaller diagonal inertia of the planner's model at the start and
            end postures (discrete-time stability of the 2 ms zero-order-hold loop needs D dt / M_ii < 2;
            see the module note). Applied at every :meth:`reset`.

    Attributes:
        reference: the episode's :class:`MinJerkReference` (after :meth:`reset`).
        P, D: (nu,) gains as given; P_used, D_used: (nu,) the gains of the episode (after ``stiffness_cap``,
            ``damping_cap``).
        mode: as given. q_end_used: (nq,) end posture of the episode, rad.
        ik_result: the :class:`IKResult` of the episode's end posture (``None`` for a given ``q_end``).
    """

    def __init__(
        self, env, *, mode: str = "pd", gains="factory", q_end=None, ik_options: dict | None = None,
        damping_cap: float | None = None,
        stiffness_cap: float | None = None,
    ):
        if mode not in ("pd", "id_pd"):
            raise ValueError(f"mode must be 'pd' (eq. 16) or 'id_pd' (eq. 17), got {mode!r}")
        u = env.unwrapped
        self.layout = ObsLayout.from_env(env)
        self.mode = mode
        self.nq, self.nu = int(u.model.nq), int(u.model.nu)
        self.dt = float(u.model.opt.timestep)
        self.horizon = int(u.horizon)
        self._low = u.model.actuator_ctrlrange[:, 0].copy()
        self._high = u.model.actuator_ctrlrange[:, 1].copy()
        if isinstance(gains, str):
            if gains != "factory":
                raise ValueError(f"gains must be 'factory' or (P, D), got {gains!r}")
            gains = FACTORY_GAINS
        try:
            P, D = gains
        except (TypeError, ValueError):
            raise ValueError(f"gains must be 'factory' or a pair (P, D), got {gains!r}") from None
        self.P = _gain_vector(P, self.nu, "P gain (N m/rad)")
        self.D = _gain_vector(D, self.nu, "D gain (N m s/rad)")
        if q_end is None or (isinstance(q_end, str) and q_end == "ik"):
            self._q_end = None
        elif isinstance(q_end, str):
            raise ValueError(f"q_end must be None, 'ik' or an ({self.nq},) posture (rad), got {q_end!r}")
        else:
            q_end = np.array(q_end, dtype=float)
            if q_end.shape != (self.nq,) or not np.all(np.isfinite(q_end)):
                raise ValueError(f"q_end must be None, 'ik' or {self.nq} finite joint angles (rad), got {q_end!r}")
            self._q_end = q_end
        self._ik_options = dict(ik_options or {})
        self._ik_model = load_model(u.arm.dof, scene=False)
        self._q_nominal = np.asarray(u.arm.q0, dtype=float).copy()
        self._ik_cache: dict = {}
        if damping_cap is not None and not (np.isfinite(damping_cap) and damping_cap > 0):
            raise ValueError(f"damping_cap must be None or > 0, got {damping_cap!r}")
        self.damping_cap = None if damping_cap is None else float(damping_cap)
        if stiffness_cap is not None and not (np.isfinite(stiffness_cap) and 0 < stiffness_cap < 2):
            raise ValueError(f"stiffness_cap must be None or in (0, 2), got {stiffness_cap!r}")
        self.stiffness_cap = None if stiffness_cap is None else float(stiffness_cap)
        capped = damping_cap is not None or stiffness_cap is not None
        self._dynamics = MujocoDynamics(u.model) if (mode == "id_pd" or capped) else None
        self.P_used = self.P.copy()
        self.D_used = self.D.copy()
        self.reference: MinJerkReference | None = None
        self.q_end_used: np.ndarray | None = None
        self.ik_result: IKResult | None = None

    def end_posture(self, target: Target) -> tuple[np.ndarray, IKResult | None]:
        """The end posture for ``target``: the given ``q_end``, or the (cached) IK solution, rad."""
        if self._q_end is not None:
            return self._q_end.copy(), None
        key = (target.pos.tobytes(), None if target.rot is None else target.rot.tobytes())
        if key not in self._ik_cache:
            res = solve_ik(self._ik_model, target, self._q_nominal, **self._ik_options)
            if not res.converged:
                raise ValueError(
                    f"IK did not reach target {target.pos.tolist()} (position error {res.pos_error:.2e} m, "
                    f"rotation error {res.rot_error:.2e} rad): give q_end explicitly"
                )
            self._ik_cache[key] = res
        res = self._ik_cache[key]
        return res.q.copy(), res

    def reset(self, obs: np.ndarray, info: dict | None = None) -> None:
        """Plan the episode's minimum-jerk reference from the observed posture to the end posture."""
        obs = np.asarray(obs, dtype=float)
        q_start = obs[self.layout.slices["qpos"]].copy()
        target = Target(pos=self.layout.target_pos(obs), rot=self.layout.target_rot(obs))
        self.q_end_used, self.ik_result = self.end_posture(target)
        q, qd, qdd = min_jerk(q_start, self.q_end_used, self.horizon * self.dt, self.dt)
        tau = inverse_dynamics(self._dynamics, q, qd, qdd) if self.mode == "id_pd" else None
        t = np.arange(self.horizon + 1) * self.dt
        self.D_used = self.D.copy()
        self.P_used = self.P.copy()
        if self.damping_cap is not None or self.stiffness_cap is not None:
            m, d = self._dynamics.model, mujoco.MjData(self._dynamics.model)
            M_ii = np.full(self.nu, np.inf)
            for qq in (q_start, self.q_end_used):
                d.qpos[:] = qq
                mujoco.mj_forward(m, d)
                M_ii = np.minimum(M_ii, np.diag(full_mass_matrix(m, d)))
            if self.damping_cap is not None:
                self.D_used = np.minimum(self.D, self.damping_cap * M_ii / self.dt)
            if self.stiffness_cap is not None:
                self.P_used = np.minimum(self.P, self.stiffness_cap * M_ii / self.dt**2)
        self.reference = MinJerkReference(t=t, q=q, qd=qd, qdd=qdd, tau=tau)
        self._mark_reset(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(nu,) torque for the observation's step k, N m (eq. 16 or 17, clipped to the actuator bounds)."""
        if self.reference is None:
            raise RuntimeError("call reset(obs, info) before act(obs)")
        obs = np.asarray(obs, dtype=float)
        k = min(max(self.layout.step_index(obs), 0), self.horizon)
        ref = self.reference
        q, qd = obs[self.layout.slices["qpos"]], obs[self.layout.slices["qvel"]]
        u = self.P_used * (ref.q[k] - q) + self.D_used * (ref.qd[k] - qd)
        if ref.tau is not None:
            u = u + ref.tau[k]
        return np.clip(u, self._low, self._high)


# ---------------------------------------------------------------------------------------------- (a)-(d)
@dataclass(frozen=True)
class Condition:
    """One of the paper's minimum-jerk conditions (section IV-A, Fig. 6).

    Attributes:
        name: "a".."d". key: the results key ("min_jerk_a", ...). mode: "pd" or "id_pd".
        gain_set: "factory" (P = 2000, D = 500) or "ilqg" (max diagonal of the ILQG gains).
        label: a short description for tables and plots.
    """

    name: str
    key: str
    mode: str
    gain_set: str
    label: str


#: The paper's conditions: (a) PD, factory gains; (b) PD, max(L); (c) feed-forward + PD, factory gains;
#: (d) feed-forward + PD, max(L).
CONDITIONS = {
    "a": Condition("a", "min_jerk_a", "pd", "factory", "min-jerk PD, factory gains"),
    "b": Condition("b", "min_jerk_b", "pd", "ilqg", "min-jerk PD, max(L) gains"),
    "c": Condition("c", "min_jerk_c", "id_pd", "factory", "min-jerk ID + PD, factory gains"),
    "d": Condition("d", "min_jerk_d", "id_pd", "ilqg", "min-jerk ID + PD, max(L) gains"),
}


def condition_policy(env, condition, *, ilqg_K=None, q_end=None, per_joint: bool = False, **kwargs) -> MinJerkPolicy:
    """Build the :class:`MinJerkPolicy` of a paper condition.

    Args:
        env: the WAM env.
        condition: "a".."d", a key "min_jerk_a".., or a :class:`Condition`.
        ilqg_K: (N, nu, 2 nv) ILQG gain sequence, needed for (b) and (d) (see :func:`gains_from_ilqg`).
        q_end: end posture (see :class:`MinJerkPolicy`; the paper's is ILQG's final posture).
        per_joint: use the per-joint reading of max diag(L) for (b)/(d).
        **kwargs: passed to :class:`MinJerkPolicy` (e.g. ``ik_options``).
    """
    if not isinstance(condition, Condition):
        by_key = {c.key: c for c in CONDITIONS.values()}
        if condition in CONDITIONS:
            condition = CONDITIONS[condition]
        elif condition in by_key:
            condition = by_key[condition]
        else:
            raise ValueError(f"condition must be one of {sorted(CONDITIONS)} or {sorted(by_key)}, got {condition!r}")
    if condition.gain_set == "ilqg":
        if ilqg_K is None:
            raise ValueError(f"condition ({condition.name}) needs the ILQG gain sequence ilqg_K")
        gains = gains_from_ilqg(ilqg_K, per_joint=per_joint)
    else:
        gains = "factory"
    return MinJerkPolicy(env, mode=condition.mode, gains=gains, q_end=q_end, **kwargs)
