/* Native env step of wam_ofc_gym.envs.reach.WamReachEnv (issue 10): the inner loop of
 * wam_ofc_gym.envs.stepping._step for the common case (no force pulse, no obstacle), one call per env step.
 *
 * Bit for bit the Python step (tests/test_env_reference.py runs both): every floating-point operation is the
 * Python step's, in its order:
 *   - numpy's 1-D dot a @ b (BLAS ddot) of the n < 16 vectors here: OpenBLAS sums them one by one from 0.0,
 *     and its Haswell/SkylakeX kernels (compiled with FMA) contract each term: dot = fma(a_i, b_i, dot).
 *     Which of the two (fma or a plain multiply-add) numpy uses on this machine is measured at load time by
 *     wam_ofc_gym.envs.native_step (dot_fma below); the native step is off when neither matches;
 *   - np.abs(u).sum() of n < 8 entries: left to right from 0.0 (numpy's pairwise sum below 8 entries);
 *   - np.minimum(np.maximum(x, lo), hi): NaN-propagating;
 *   - products of three factors left to right, as numpy/Python evaluate them.
 * The terminal cost, the divergence diagnosis and the info dict stay in Python (once per episode / rare / objects).
 *
 * No MuJoCo header: mjModel / mjData are opaque, mj_step and mj_kinematics are function pointers resolved from
 * the loaded libmujoco, and the MjData arrays are the numpy views' memory (mjtNum is double). No globals: arms
 * of a vector env run concurrently on different threads (the ctypes call releases the GIL).
 *
 * Units: x = (q rad, q_dot rad/s); u joint torques N m; dt s; positions m.
 */

#include <math.h>
#include <string.h>

typedef void (*wam_mj_fn)(const void* m, void* d);

#define WAM_ENV_MAX_NV 7
#define WAM_ENV_MAX_NX (2 * WAM_ENV_MAX_NV)

/* One env (arm). Mirrors wam_ofc_gym.envs.native_step._Env field by field. */
typedef struct {
    const void* m;             /* mjModel* of the env */
    void* d;                   /* mjData* of the env */
    void* cd;                  /* mjData* of the cost (forward kinematics of the result) */
    wam_mj_fn mj_step;
    wam_mj_fn mj_kinematics;
    double* qpos;              /* (nq,) d->qpos */
    double* qvel;              /* (nv,) d->qvel */
    double* ctrl;              /* (nu,) d->ctrl */
    double* qfrc_applied;      /* (nv,) d->qfrc_applied */
    double* cd_qpos;           /* (nq,) cd->qpos */
    const double* site_xpos;   /* (3,) cd->site_xpos of the end-effector site, m */
    const int* warning;        /* d->warning: (nwarning,) {lastinfo, number} int pairs */
    const int* bad_warning;    /* (4,) indices of the instability warnings */
    const double* lo;          /* (nx,) lower bounds of x (eqs. 13-14) */
    const double* hi;          /* (nx,) upper bounds */
    const double* soft;        /* (horizon+1,) dt w_soft w_v*(k) (eq. 15) */
    const double* ctrl_low;    /* (nu,) N m */
    const double* ctrl_high;   /* (nu,) N m */
    const double* obs_weights; /* (obs_dim,) 1/bound^2 of the divergence screen */
    const double* act;         /* (nu,) the action, N m (input) */
    double* u;                 /* (nu,) the clipped torque, N m (output) */
    double* obs;               /* (obs_dim,) observation: (q, q_dot) and the phase written; target entries read */
    double* ee;                /* (3,) end-effector position after the step, m (output) */
    double* obs_out;           /* (obs_dim,) a second copy of the observation, or NULL */
    const double* noise;       /* (frame_skip, nv) standard normal draws of the torque noise (torque_noise) */
    const double* torque_std;  /* (nv,) N m */
    const double* ctrl_eps;    /* (nu,) standard normal draw of the control noise (control_noise > 0) */
    const int* motor_dof;      /* (nu,) dof of each motor */
    const double* motor_gear;  /* (nu,) */
    double control_noise;      /* sigma of the signal-dependent control noise, 1 */
    double c_e, c_pb, c_vb;    /* dt w_e, dt w_pb, dt w_vb */
    double dt;                 /* plant step, s */
    double obs_r2;             /* plain radius^2 of the divergence screen */
    int nq, nv, nu, obs_dim, target_at; /* target_at: index of target_pos in obs */
    int nwarning, frame_skip, horizon;
    int dot_fma;               /* 1: numpy's dot contracts with fma (see the header) */
    int torque_noise;          /* 1: add noise * torque_std to every plant step */
} wam_env;

/* In/out values of one step (a row of doubles, WAM_IO_N of them). */
enum {
    WAM_IO_K = 0,          /* in/out: plant steps taken in the episode */
    WAM_IO_ENERGY_ABS,     /* in/out: sum |u| */
    WAM_IO_ENERGY_SQ,      /* in/out: sum u^2 dt */
    WAM_IO_STATUS,         /* out: 0 ok, 1 divergence screen failed, -1 non-finite action, -2 bad sizes */
    WAM_IO_REWARD,         /* out: reward without terminal cost */
    WAM_IO_ENERGY,         /* out: the four stage sums (positive, not negated) */
    WAM_IO_JOINT,
    WAM_IO_VEL,
    WAM_IO_SOFT,
    WAM_IO_DISTANCE,       /* out: |ee - target|, m */
    WAM_IO_MESSAGES,       /* out: warnings raised for the first time in this step (MuJoCo printed one each) */
    WAM_IO_N
};

int wam_env_struct_size(void) { return (int)sizeof(wam_env); }

/* Copy n doubles of an action into the struct's act buffer; -1 (nothing copied) unless n == nu. */
int wam_env_set_action(const wam_env* s, const double* a, long n) {
    if (n != s->nu) return -1;
    memcpy((double*)s->act, a, (size_t)n * sizeof(double));
    return 0;
}
int wam_env_io_size(void) { return WAM_IO_N; }

static double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }
static double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }

/* numpy's a @ b for n < 16 (see the header) */
static double ddot(int n, const double* a, const double* b, int fused) {
    double s = 0.0;
    if (fused)
        for (int i = 0; i < n; ++i) s = fma(b[i], a[i], s);
    else
        for (int i = 0; i < n; ++i) s += b[i] * a[i];
    return s;
}

static int warnings_total(const wam_env* s, int* first) {
    int seen = 0;
    for (int w = 0; w < s->nwarning; ++w) seen += s->warning[2 * w + 1] != 0;
    if (first) *first = seen;
    return seen;
}

/* The observation after the step: (q, q_dot) and the phase k / horizon into obs (and obs_out); returns the
 * divergence screen of checks.fast_ok: no instability warning, and sum obs^2 <= r2 or sum w obs^2 <= 1 (a failure
 * is diagnosed by checks.divergence_reason in Python, so the screen's summation order does not matter). */
static int observe(const wam_env* s, int k) {
    double* obs = s->obs;
    memcpy(obs, s->qpos, (size_t)s->nq * sizeof(double));
    memcpy(obs + s->nq, s->qvel, (size_t)s->nv * sizeof(double));
    obs[s->obs_dim - 1] = (double)k / (double)s->horizon;
    if (s->obs_out) memcpy(s->obs_out, obs, (size_t)s->obs_dim * sizeof(double));
    for (int w = 0; w < 4; ++w)
        if (s->warning[2 * s->bad_warning[w] + 1]) return 0;
    double a = 0.0, b = 0.0;
    for (int i = 0; i < s->obs_dim; ++i) {
        a += obs[i] * obs[i];
        b += obs[i] * (obs[i] * s->obs_weights[i]);
    }
    return (a <= s->obs_r2) || (b <= 1.0);
}

/* The end-effector position of the result (forward kinematics on the cost's MjData) into ee; returns its
 * distance to the target (the observation's target entries), m. */
static double end_effector(const wam_env* s) {
    memcpy(s->cd_qpos, s->qpos, (size_t)s->nq * sizeof(double));
    s->mj_kinematics(s->m, s->cd);
    double diff[3];
    for (int i = 0; i < 3; ++i) {
        s->ee[i] = s->site_xpos[i];
        diff[i] = s->ee[i] - s->obs[s->target_at + i];
    }
    return sqrt(ddot(3, diff, diff, s->dot_fma));
}

/* One env step (stepping._step's common case). io: WAM_IO_N doubles. Returns the status. */
int wam_env_step(const wam_env* s, double* io) {
    const int nq = s->nq, nv = s->nv, nu = s->nu, nx = nq + nv, fused = s->dot_fma;
    if (nv > WAM_ENV_MAX_NV || nq > WAM_ENV_MAX_NV || nu > WAM_ENV_MAX_NV || s->frame_skip < 1 || nq + nv >= 16) {
        io[WAM_IO_STATUS] = -2;
        return -2;
    }
    for (int i = 0; i < nu; ++i)
        if (!isfinite(s->act[i])) {  /* nothing changed: the caller raises the action check's error */
            io[WAM_IO_STATUS] = -1;
            return -1;
        }
    int warned0;
    warnings_total(s, &warned0);
    double x[WAM_ENV_MAX_NX], e[WAM_ENV_MAX_NX], motor[WAM_ENV_MAX_NV];
    for (int i = 0; i < nu; ++i) s->u[i] = np_min(np_max(s->act[i], s->ctrl_low[i]), s->ctrl_high[i]);
    double abs_u = 0.0;
    for (int i = 0; i < nu; ++i) abs_u += fabs(s->u[i]);
    const double sq_u = ddot(nu, s->u, s->u, fused);
    const double e_u = s->c_e * sq_u;
    memcpy(s->ctrl, s->u, (size_t)nu * sizeof(double));
    const int control = s->control_noise > 0;
    if (control) {  /* motor = zeros(nv); motor[dof] = gear * (sigma * u * eps) */
        for (int i = 0; i < nv; ++i) motor[i] = 0.0;
        for (int i = 0; i < nu; ++i)
            motor[s->motor_dof[i]] = s->motor_gear[i] * ((s->control_noise * s->u[i]) * s->ctrl_eps[i]);
        if (!s->torque_noise) memcpy(s->qfrc_applied, motor, (size_t)nv * sizeof(double));
    }
    double energy = 0.0, joint = 0.0, vel = 0.0, soft = 0.0;
    double energy_abs = io[WAM_IO_ENERGY_ABS], energy_sq = io[WAM_IO_ENERGY_SQ];
    int k = (int)io[WAM_IO_K];
    for (int j = 0; j < s->frame_skip; ++j) {
        memcpy(x, s->qpos, (size_t)nq * sizeof(double));
        memcpy(x + nq, s->qvel, (size_t)nv * sizeof(double));
        for (int i = 0; i < nx; ++i) e[i] = x[i] - np_min(np_max(x[i], s->lo[i]), s->hi[i]);
        energy += e_u;
        joint += s->c_pb * ddot(nq, e, e, fused);
        vel += s->c_vb * ddot(nv, e + nq, e + nq, fused);
        soft += s->soft[k] * ddot(nv, x + nq, x + nq, fused);
        if (s->torque_noise) {
            const double* z = s->noise + (size_t)j * nv;
            for (int i = 0; i < nv; ++i) s->qfrc_applied[i] = z[i] * s->torque_std[i];
            if (control)
                for (int i = 0; i < nv; ++i) s->qfrc_applied[i] += motor[i];
        }
        s->mj_step(s->m, s->d);
        energy_abs += abs_u;
        energy_sq += sq_u * s->dt;
        k += 1;
    }
    const int ok = observe(s, k);
    /* reward = 0.0 + (-energy) + (-joint) + (-vel) + (-soft) + (-0.0) * 3, left to right (stepping._step) */
    double reward = 0.0 + -energy;
    reward = reward + -joint;
    reward = reward + -vel;
    reward = reward + -soft;
    reward = reward + -0.0;
    reward = reward + -0.0;
    reward = reward + -0.0;
    const double distance = end_effector(s);
    int warned1;
    warnings_total(s, &warned1);
    io[WAM_IO_K] = k;
    io[WAM_IO_ENERGY_ABS] = energy_abs;
    io[WAM_IO_ENERGY_SQ] = energy_sq;
    io[WAM_IO_STATUS] = ok ? 0 : 1;
    io[WAM_IO_REWARD] = reward;
    io[WAM_IO_ENERGY] = energy;
    io[WAM_IO_JOINT] = joint;
    io[WAM_IO_VEL] = vel;
    io[WAM_IO_SOFT] = soft;
    io[WAM_IO_DISTANCE] = distance;
    io[WAM_IO_MESSAGES] = warned1 - warned0;
    return ok ? 0 : 1;
}

/* The step of the arms idx[0..n-1], one after the other: arms[idx[j]] with io row idx[j] (io: one row of
 * WAM_IO_N doubles per arm of `arms`). Returns the number of these arms with a nonzero status. */
int wam_env_step_batch(const wam_env* const* arms, const int* idx, int n, double* io) {
    int flagged = 0;
    for (int j = 0; j < n; ++j) flagged += wam_env_step(arms[idx[j]], io + (size_t)idx[j] * WAM_IO_N) != 0;
    return flagged;
}

/* numpy's a @ b as this file computes it (the load-time probe of dot_fma). */
double wam_env_ddot(int n, const double* a, const double* b, int fused) { return ddot(n, a, b, fused); }
