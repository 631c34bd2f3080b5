/* Native kernels of wam_ofc_gym.dynamics.MujocoDynamics: the per-step loops of its rollouts and of its
 * linearisation, moved out of Python.
 *
 * Every kernel reproduces, operation for operation, the pure-Python reference path of dynamics.py
 * (MujocoDynamics._advance, rollout, rollout_closed_loop, _linearize_range), so both leave the same MjData
 * state behind and give the same numbers up to the order of summation in the small matrix products
 * (numpy uses BLAS). Both take atan from the C library (dynamics._atan on the Python side).
 *
 * No MuJoCo header is included. The caller (dynamics.py, through ctypes) hands over
 *   - the mjModel* / mjData* as opaque pointers,
 *   - the MuJoCo functions it needs as function pointers resolved from the loaded libmujoco,
 *   - the few mjModel / mjData arrays the kernels touch (qpos, qvel, ctrl, qfrc_applied, dof_damping) as
 *     double* taken from the numpy views of the mujoco bindings, which alias the structs' memory
 *     (mjtNum is double).
 * All state lives in the caller's structs and arrays: no globals, so different (model, data) pairs can run
 * concurrently in different threads (ctypes releases the GIL during the calls).
 *
 * Units: states x = (q rad, q_dot rad/s), nx = nq + nv; controls u = joint torques, N m (nu = nv, actuator
 * i on dof i with unit gear). All matrices are row-major (C-contiguous numpy arrays).
 */

#include <math.h>
#include <string.h>

/* void mj_step(const mjModel* m, mjData* d) */
typedef void (*wam_mj_step_fn)(const void* m, void* d);
/* void mjd_transitionFD(const mjModel* m, mjData* d, mjtNum eps, mjtBool flg_centered,
 *                       mjtNum* A, mjtNum* B, mjtNum* C, mjtNum* D)   (mjtBool: one byte, 0 or 1) */
typedef void (*wam_mjd_transitionFD_fn)(const void* m, void* d, double eps, unsigned char flg_centered,
                                        double* A, double* B, double* C, double* D);
/* void mj_setState(const mjModel* m, mjData* d, const mjtNum* state, int sig) */
typedef void (*wam_mj_setState_fn)(const void* m, void* d, const double* state, int sig);

/* friction modes of MujocoDynamics._advance */
enum { WAM_FRICTION_NONE = 0, WAM_FRICTION_EXPLICIT = 1, WAM_FRICTION_IMPLICIT = 2 };

/* Largest nx = 2 nv of a WAM (7 DoF); scratch arrays live on the stack. */
#define WAM_MAX_NV 7
#define WAM_MAX_NX (2 * WAM_MAX_NV)

/* One (mjModel, mjData) pair and the model's friction parameters. Mirrors the ctypes Structure
 * dynamics._NativeSim field by field (same order and types). */
typedef struct {
    const void* m;                          /* mjModel* */
    void* d;                                /* mjData* */
    wam_mj_step_fn mj_step;
    wam_mjd_transitionFD_fn mjd_transitionFD;
    wam_mj_setState_fn mj_setState;
    double* qpos;                           /* (nq,) d->qpos, rad */
    double* qvel;                           /* (nv,) d->qvel, rad/s */
    double* ctrl;                           /* (nu,) d->ctrl, N m */
    double* qfrc_applied;                   /* (nv,) d->qfrc_applied, N m */
    double* dof_damping;                    /* (nv,) m->dof_damping, N m s/rad (written by the implicit mode) */
    const double* viscous;                  /* (nv,) B of eq. 10, N m s/rad */
    const double* c;                        /* (nv,) b_c (2/pi), N m */
    double steepness;                       /* s of eq. 10, s/rad */
    int nq, nv, nu;
    int substeps;                           /* MuJoCo steps per planner step */
    int friction_mode;                      /* WAM_FRICTION_* */
    int reset_sig;                          /* mjSTATE_TIME | mjSTATE_WARMSTART (mj_setState's signature) */
} wam_sim;

/* ABI check for the Python side: sizeof(wam_sim). */
int wam_sim_struct_size(void) { return (int)sizeof(wam_sim); }

/* numpy's clip(u, lo, hi) = minimum(maximum(u, lo), hi), NaN-propagating like numpy's maximum/minimum. */
static double np_maximum(double a, double b) { return (a >= b || a != a) ? a : b; }
static double np_minimum(double a, double b) { return (a <= b || a != a) ? a : b; }
static double np_clip(double u, double lo, double hi) { return np_minimum(np_maximum(u, lo), hi); }

/* MujocoDynamics._prepare_friction: set up one mj_step with the arctan Coulomb friction of eq. 10 treated
 * linearly implicitly: dof_damping = B + c_s, qfrc_applied = -c atan(s q_dot) + c_s q_dot with
 * c_s = c s / (1 + (s q_dot)^2). Returns q_dot_k, s q_dot_k and c_s in qd, sq, cs (nv,) each. */
static void prepare_friction(const wam_sim* s, double* qd, double* sq, double* cs) {
    const double st = s->steepness;
    for (int i = 0; i < s->nv; ++i) {
        qd[i] = s->qvel[i];
        sq[i] = st * qd[i];
        cs[i] = s->c[i] * st / (1.0 + sq[i] * sq[i]);
        s->dof_damping[i] = s->viscous[i] + cs[i];
        s->qfrc_applied[i] = -s->c[i] * atan(sq[i]) + cs[i] * qd[i];
    }
}

/* Explicit arctan Coulomb torque from the current q_dot: qfrc_applied = -c atan(s q_dot); also returns
 * q_dot_k and s q_dot_k (nv,). */
static void explicit_friction(const wam_sim* s, double* qd, double* sq) {
    for (int i = 0; i < s->nv; ++i) {
        qd[i] = s->qvel[i];
        sq[i] = s->steepness * qd[i];
        s->qfrc_applied[i] = -s->c[i] * atan(sq[i]);
    }
}

/* MujocoDynamics._advance: apply u (nu,) N m for `substeps` MuJoCo steps from the current state. */
static void advance(const wam_sim* s, const double* u) {
    double qd[WAM_MAX_NV], sq[WAM_MAX_NV], cs[WAM_MAX_NV];
    memcpy(s->ctrl, u, (size_t)s->nu * sizeof(double));
    if (s->friction_mode == WAM_FRICTION_IMPLICIT) {
        for (int j = 0; j < s->substeps; ++j) {
            prepare_friction(s, qd, sq, cs);
            s->mj_step(s->m, s->d);
        }
        memcpy(s->dof_damping, s->viscous, (size_t)s->nv * sizeof(double));
    } else if (s->friction_mode == WAM_FRICTION_EXPLICIT) {
        for (int j = 0; j < s->substeps; ++j) {
            explicit_friction(s, qd, sq);
            s->mj_step(s->m, s->d);
        }
    } else {
        for (int j = 0; j < s->substeps; ++j) s->mj_step(s->m, s->d);
    }
}

/* x (nx,) <- (d->qpos, d->qvel) */
static void read_state(const wam_sim* s, double* x) {
    memcpy(x, s->qpos, (size_t)s->nq * sizeof(double));
    memcpy(x + s->nq, s->qvel, (size_t)s->nv * sizeof(double));
}

static int check_sizes(const wam_sim* s) {
    if (s->nv < 1 || s->nv > WAM_MAX_NV || s->nq + s->nv > WAM_MAX_NX || s->nu != s->nv || s->substeps < 1)
        return -1;
    return 0;
}

/* Open-loop rollout (MujocoDynamics.rollout) from the state already in d (set by the caller, = xs[0]).
 *   us: (N, nu) controls, N m.   xs: (N+1, nx) output; rows 1..N are written (row 0 is the caller's).
 * Returns 0, or -1 on unsupported sizes (nothing done). */
int wam_sim_rollout(const wam_sim* s, int N, const double* us, double* xs) {
    if (check_sizes(s)) return -1;
    const int nx = s->nq + s->nv, nu = s->nu;
    for (int t = 0; t < N; ++t) {
        advance(s, us + (size_t)t * nu);
        read_state(s, xs + (size_t)(t + 1) * nx);
    }
    return 0;
}

/* Closed-loop rollout (MujocoDynamics.rollout_closed_loop) from the state already in d (= xs[0]):
 *   u_t = clip(ff[t] + K[t] (x_t - xs_ref[t]), lo, hi),   ff[t] = us_ref[t] + alpha k[t] (caller's).
 *   xs_ref: rows 0..N-1 of an (>= N, nx) array, row stride nx.   ff: (N, nu) N m.   K: (N, nu, nx).
 *   lo, hi: (nu,) N m.   clip_each: clip every u_t before applying it; 0 when lo/hi are the actuator
 *   bounds that MuJoCo clamps ctrl to anyway (then the controls are only clipped in `us` after the loop,
 *   exactly what the Python path does).
 *   xs: (N+1, nx) output, rows 1..N written.   us: (N, nu) output, the applied (clipped) controls.
 * Returns 0, or -1 on unsupported sizes. */
int wam_sim_rollout_closed_loop(const wam_sim* s, int N, const double* xs_ref, const double* ff,
                                const double* K, const double* lo, const double* hi, int clip_each,
                                double* xs, double* us) {
    if (check_sizes(s)) return -1;
    const int nx = s->nq + s->nv, nu = s->nu;
    double dx[WAM_MAX_NX];
    for (int t = 0; t < N; ++t) {
        const double* x = xs + (size_t)t * nx;
        const double* xr = xs_ref + (size_t)t * nx;
        const double* Kt = K + (size_t)t * nu * nx;
        double* u = us + (size_t)t * nu;
        for (int i = 0; i < nx; ++i) dx[i] = x[i] - xr[i];
        for (int r = 0; r < nu; ++r) {
            const double* Kr = Kt + (size_t)r * nx;
            double acc = 0.0;
            for (int i = 0; i < nx; ++i) acc += Kr[i] * dx[i];
            u[r] = acc + ff[(size_t)t * nu + r];
            if (clip_each) u[r] = np_clip(u[r], lo[r], hi[r]);
        }
        advance(s, u);
        read_state(s, xs + (size_t)(t + 1) * nx);
    }
    if (!clip_each)
        for (size_t i = 0; i < (size_t)N * nu; ++i) us[i] = np_clip(us[i], lo[i % nu], hi[i % nu]);
    return 0;
}

/* out (n x p) = a (n x n) @ b (n x p), row-major; out must not alias a or b. */
static void matmul(int n, int p, const double* a, const double* b, double* out) {
    for (int r = 0; r < n; ++r) {
        double* o = out + (size_t)r * p;
        for (int c = 0; c < p; ++c) o[c] = 0.0;
        for (int k = 0; k < n; ++k) {
            const double ark = a[(size_t)r * n + k];
            const double* bk = b + (size_t)k * p;
            for (int c = 0; c < p; ++c) o[c] += ark * bk[c];
        }
    }
}

/* MujocoDynamics._linearize_range: A[t], B[t] for t in [t0, t1) with one (mjModel, mjData) pair.
 *   eps, centered: mjd_transitionFD's perturbation and scheme.
 *   xs: (>= t1, nx) states, row stride nx.   uc: (N, nu) controls clamped to ctrlrange, N m.
 *   inside: (N, nu) 1 where the unclamped control was inside its range, else 0 (B column masked).
 *   A: (N, nx, nx), B: (N, nx, nu) outputs (rows t0..t1-1 written).   Aj (nx, nx), Bj (nx, nu): scratch
 *   that mjd_transitionFD writes per substep.
 * Per substep: the FD holds qfrc_applied (and dof_damping) fixed, so the analytic derivative of the
 * arctan friction is added to the q_dot columns of Aj; implicit mode steps once after the FD to get
 * q_dot_{k+1}, which the correction needs (and which starts the next substep). Substeps are chained:
 * A = A_s ... A_1, B = sum_j (A_s ... A_{j+1}) B_j.
 * Returns 0, or -1 on unsupported sizes. */
int wam_sim_linearize_range(const wam_sim* s, double eps, int centered, int t0, int t1, const double* xs,
                            const double* uc, const double* inside, double* A, double* B, double* Aj,
                            double* Bj) {
    if (check_sizes(s)) return -1;
    const int nq = s->nq, nv = s->nv, nu = s->nu, nx = nq + nv;
    const int implicit = s->friction_mode == WAM_FRICTION_IMPLICIT;
    const int coul = s->friction_mode != WAM_FRICTION_NONE;
    const double c_s = s->steepness;
    const double zero_state[1 + WAM_MAX_NV] = {0.0}; /* time, qacc_warmstart (nv) */
    double qd[WAM_MAX_NV], sq[WAM_MAX_NV], cs[WAM_MAX_NV], w[WAM_MAX_NV];
    double tmp[WAM_MAX_NX * WAM_MAX_NX];
    for (int t = t0; t < t1; ++t) {
        double* At = A + (size_t)t * nx * nx;
        double* Bt = B + (size_t)t * nx * nu;
        const double* in = inside + (size_t)t * nu;
        memcpy(s->qpos, xs + (size_t)t * nx, (size_t)nq * sizeof(double));
        memcpy(s->qvel, xs + (size_t)t * nx + nq, (size_t)nv * sizeof(double));
        s->mj_setState(s->m, s->d, zero_state, s->reset_sig); /* d->time = 0, no warm start */
        memcpy(s->ctrl, uc + (size_t)t * nu, (size_t)nu * sizeof(double));
        for (int j = 0; j < s->substeps; ++j) {
            int stepped = 0;
            if (implicit)
                prepare_friction(s, qd, sq, cs);
            else if (coul)
                explicit_friction(s, qd, sq);
            s->mjd_transitionFD(s->m, s->d, eps, (unsigned char)(centered ? 1 : 0), Aj, Bj, NULL, NULL);
            if (implicit) {
                /* the FD held dof_damping = B + c_s(q_dot_k) and qfrc_applied fixed; their dependence on
                 * q_dot_k adds -B_j c_s'(q_dot_k,j) (q_dot_{k+1,j} - q_dot_{k,j}) to column q_dot_j */
                s->mj_step(s->m, s->d);
                stepped = 1;
                for (int i = 0; i < nv; ++i) {
                    const double den = 1.0 + sq[i] * sq[i];
                    const double dcs = -2.0 * s->c[i] * c_s * c_s * sq[i] / (den * den);
                    w[i] = dcs * (s->qvel[i] - qd[i]);
                }
                for (int r = 0; r < nx; ++r)
                    for (int i = 0; i < nv; ++i) Aj[(size_t)r * nx + nv + i] -= Bj[(size_t)r * nu + i] * w[i];
            } else if (coul) {
                /* d qfrc_applied / d q_dot (diagonal), which the FD (holding qfrc_applied) misses */
                for (int i = 0; i < nv; ++i) w[i] = -s->c[i] * c_s / (1.0 + sq[i] * sq[i]);
                for (int r = 0; r < nx; ++r)
                    for (int i = 0; i < nv; ++i) Aj[(size_t)r * nx + nv + i] += Bj[(size_t)r * nu + i] * w[i];
            }
            if (j == 0) {
                memcpy(At, Aj, (size_t)nx * nx * sizeof(double));
                for (int r = 0; r < nx; ++r)
                    for (int i = 0; i < nu; ++i) Bt[(size_t)r * nu + i] = Bj[(size_t)r * nu + i] * in[i];
            } else {
                matmul(nx, nx, Aj, At, tmp);
                memcpy(At, tmp, (size_t)nx * nx * sizeof(double));
                matmul(nx, nu, Aj, Bt, tmp);
                for (int r = 0; r < nx; ++r)
                    for (int i = 0; i < nu; ++i)
                        Bt[(size_t)r * nu + i] = tmp[(size_t)r * nu + i] + Bj[(size_t)r * nu + i] * in[i];
            }
            if (j + 1 < s->substeps && !stepped) s->mj_step(s->m, s->d);
        }
    }
    return 0;
}
