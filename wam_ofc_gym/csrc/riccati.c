/* Native backward pass of the iLQG / control-limited DDP solver (wam_ofc_gym.ilqg.backward.Backward.run).
 *
 * wam_ilqg_backward reproduces the pure-Python reference path of Backward.run step for step:
 *   - the augmented Q-function Ha_k = La_k + Fa_k^T Va' Fa_k (z = [du; 1; dx], m = nu + 1 + nx),
 *   - regularisation "control" (Quu + mu I) or "state" (Quu + mu B^T B, Qux + mu B^T A),
 *   - the Cholesky solve Quu [k | K] = -[Qu | Qux] (failure when Quu is not positive definite),
 *   - the projected-Newton box-QP of boxqp._box_qp_core (Tassa, Mansard & Todorov 2014) at the steps where
 *     the unconstrained k violates lo/hi, warm-started at that k, with the same stopping rules and
 *     parameters (max_iter, min_grad, min_rel_improve; step_dec 0.6, min_step 1e-22, Armijo 0.1),
 *   - zero rows of K for the controls on a bound, K_free = -Quu_ff^{-1} Qux_f for the others,
 *   - the value function Va = Ga^T Ha Ga (unregularised Ha), exactly symmetric,
 *   - dV1 = sum_k k^T Qu and dV2 = 1/2 sum_k k^T Quu k (unregularised Qu, Quu).
 * The numbers agree with the reference up to the order of summation of the small products (numpy uses
 * BLAS / LAPACK).
 *
 * Implementation: Ha_k is formed from W = [B 0 A] (rows 1.. of Fa_k) as La_k + W^T Vxx W plus the Vx and v0
 * terms, upper triangle then mirrored; the state regularisation mu B^T W rides along the u rows. When bounds
 * are given, k is solved first and K only once the clamped set is known (free rows, with the box-QP's
 * factor of Quu_ff). Va = Hrr + S + S^T with S = [k | K]^T (1/2 Quu [k | K] + [Qu | Qux]).
 *
 * wam_ilqg_load is Backward.load (the augmented arrays from the raw derivatives; bit-identical to numpy).
 *
 * wam_riccati_plain is a plain unconstrained, unregularised Riccati recursion on the raw A, B and cost
 * derivatives: the compiled floor that wam_ilqg_backward is benchmarked against (python -m wam_ofc_gym.ilqg).
 *
 * All matrices are row-major (C-contiguous numpy arrays); no globals, no allocation: scratch arrays live on
 * the stack (sizes bounded by RIC_MAX_NX, RIC_MAX_NU), so concurrent calls from several threads are safe
 * (ctypes releases the GIL). Units are those of the caller's problem (cost, state, control).
 */

#include <math.h>
#include <stddef.h>
#include <string.h>

#define RIC_MAX_NX 32
#define RIC_MAX_NU 16
#define RIC_MAX_N1 (RIC_MAX_NX + 1)             /* size of the augmented value function [1; dx] */
#define RIC_MAX_N2 (RIC_MAX_NX + RIC_MAX_NU)    /* size of [du; dx] */
#define RIC_MAX_M (RIC_MAX_N2 + 1)              /* size of the augmented z = [du; 1; dx] */

/* return codes (mirrored in backward.py) */
enum {
    RIC_OK = 0,
    RIC_QUU_NOT_PD = 1,      /* the (regularised) Quu of some step is not positive definite */
    RIC_BOXQP_NOT_PD = 2,    /* a box-QP met a free Hessian block that is not positive definite */
    RIC_NONFINITE = 3,       /* the recursion overflowed (non-finite gains, value function or dV) */
    RIC_BAD_SIZE = 4         /* nx or nu outside 1..RIC_MAX_NX / 1..RIC_MAX_NU (caller falls back) */
};

/* Box-QP parameters fixed in boxqp._box_qp_core's call from the backward pass. */
#define BOXQP_STEP_DEC 0.6
#define BOXQP_MIN_STEP 1e-22
#define BOXQP_ARMIJO 0.1

/* In-place lower Cholesky factor of the symmetric n x n matrix A (row-major, leading dimension ld; only the
 * lower triangle is read and written). Returns 0, or 1 when A is not positive definite (or not finite). */
static int ric_chol(int n, double* A, int ld) {
    for (int j = 0; j < n; ++j) {
        double* Aj = A + (size_t)j * ld;
        double d = Aj[j];
        for (int k = 0; k < j; ++k) d -= Aj[k] * Aj[k];
        if (!(d > 0.0) || !isfinite(d)) return 1;
        d = sqrt(d);
        Aj[j] = d;
        const double inv = 1.0 / d;
        for (int i = j + 1; i < n; ++i) {
            double* Ai = A + (size_t)i * ld;
            double s = Ai[j];
            for (int k = 0; k < j; ++k) s -= Ai[k] * Aj[k];
            Ai[j] = s * inv;
        }
    }
    return 0;
}

/* Solve (L L^T) X = Bm in place for a lower factor L (n x n, leading dim ld) and Bm (n x r, leading dim ldb). */
static void ric_chol_solve(int n, const double* L, int ld, double* Bm, int r, int ldb) {
    for (int i = 0; i < n; ++i) {  /* L Y = B */
        double* bi = Bm + (size_t)i * ldb;
        const double* Li = L + (size_t)i * ld;
        for (int k = 0; k < i; ++k) {
            const double l = Li[k];
            const double* bk = Bm + (size_t)k * ldb;
            for (int c = 0; c < r; ++c) bi[c] -= l * bk[c];
        }
        const double inv = 1.0 / Li[i];
        for (int c = 0; c < r; ++c) bi[c] *= inv;
    }
    for (int i = n - 1; i >= 0; --i) {  /* L^T X = Y */
        double* bi = Bm + (size_t)i * ldb;
        for (int k = i + 1; k < n; ++k) {
            const double l = L[(size_t)k * ld + i];
            const double* bk = Bm + (size_t)k * ldb;
            for (int c = 0; c < r; ++c) bi[c] -= l * bk[c];
        }
        const double inv = 1.0 / L[(size_t)i * ld + i];
        for (int c = 0; c < r; ++c) bi[c] *= inv;
    }
}

/* ric_chol_solve on the rows rows[0..n-1] (each of length r) of a right-hand side scattered in memory. */
static void ric_chol_solve_rows(int n, const double* L, int ld, double* const* rows, int r) {
    for (int i = 0; i < n; ++i) {
        double* bi = rows[i];
        const double* Li = L + (size_t)i * ld;
        for (int k = 0; k < i; ++k) {
            const double l = Li[k];
            const double* bk = rows[k];
            for (int c = 0; c < r; ++c) bi[c] -= l * bk[c];
        }
        const double inv = 1.0 / Li[i];
        for (int c = 0; c < r; ++c) bi[c] *= inv;
    }
    for (int i = n - 1; i >= 0; --i) {
        double* bi = rows[i];
        for (int k = i + 1; k < n; ++k) {
            const double l = L[(size_t)k * ld + i];
            const double* bk = rows[k];
            for (int c = 0; c < r; ++c) bi[c] -= l * bk[c];
        }
        const double inv = 1.0 / L[(size_t)i * ld + i];
        for (int c = 0; c < r; ++c) bi[c] *= inv;
    }
}

/* Projection onto [lo, hi] with numpy's np.minimum(np.maximum(v, lo), hi) semantics (NaN stays NaN). */
static inline double ric_clip(double v, double lo, double hi) {
    if (v < lo) v = lo;
    if (v > hi) v = hi;
    return v;
}

/* y = H x for a symmetric n x n H (row-major, ld n). */
static void ric_symv(int n, const double* H, const double* x, double* y) {
    for (int i = 0; i < n; ++i) {
        const double* Hi = H + (size_t)i * n;
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += Hi[j] * x[j];
        y[i] = s;
    }
}

/* 1 when every x[i] is finite (no NaN, no inf). */
static int ric_all_finite(size_t n, const double* x) {
    double s0 = 0.0, s1 = 0.0;
    size_t i = 0;
    for (; i + 1 < n; i += 2) {
        s0 += x[i] - x[i];
        s1 += x[i + 1] - x[i + 1];
    }
    for (; i < n; ++i) s0 += x[i] - x[i];
    return s0 + s1 == 0.0;
}

static double ric_dot(int n, const double* a, const double* b) {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}

/* Factor H[free][:, free] (free: mask[i] == 0) into Lf (nf x nf, leading dim nf). 0 or 1 (not PD). */
static int ric_chol_free(int n, const double* H, const unsigned char* mask, double* Lf, int* nf_out) {
    int idx[RIC_MAX_NU];
    int nf = 0;
    for (int i = 0; i < n; ++i)
        if (!mask[i]) idx[nf++] = i;
    for (int a = 0; a < nf; ++a)
        for (int b = 0; b <= a; ++b) Lf[a * nf + b] = H[idx[a] * n + idx[b]];
    *nf_out = nf;
    return ric_chol(nf, Lf, nf);
}

/* The projected-Newton box-QP of boxqp._box_qp_core: minimise 1/2 x^T H x + g^T x over lo <= x <= hi.
 *   n          problem size (<= RIC_MAX_NU)
 *   H          (n, n) symmetric Hessian (here the regularised Quu)
 *   g          (n,) linear term (Qu)
 *   lo, hi     (n,) bounds (may be +-inf), lo <= hi
 *   x          (n,) in: warm start (projected onto the box); out: the minimiser
 *   at_bound   (n,) out: 1 where x lies on a bound (x == lo or x == hi)
 *   Lf         (n*n,) out: lower Cholesky factor of H over the free (not at_bound) dimensions, nf x nf
 *   nf         out: number of free dimensions (0: all on a bound, Lf unused)
 * Returns 0, or 1 when a free Hessian block is not positive definite (status NOT_POSITIVE_DEFINITE). */
static int ric_boxqp(int n, const double* H, const double* g, const double* lo, const double* hi, double* x,
                     unsigned char* at_bound, double* Lf, int* nf, int max_iter, double min_grad,
                     double min_rel_improve) {
    double Hx[RIC_MAX_NU], grad[RIC_MAX_NU], search[RIC_MAX_NU], xc[RIC_MAX_NU], Hxc[RIC_MAX_NU];
    double sf[RIC_MAX_NU];
    unsigned char clamped[RIC_MAX_NU], fact[RIC_MAX_NU];
    int have_fact = 0, nff = 0;

    for (int i = 0; i < n; ++i) x[i] = ric_clip(x[i], lo[i], hi[i]);
    ric_symv(n, H, x, Hx);
    double value = ric_dot(n, x, g) + 0.5 * ric_dot(n, x, Hx);

    for (int it = 1; it <= max_iter; ++it) {
        int nclamped = 0;
        for (int i = 0; i < n; ++i) {
            grad[i] = g[i] + Hx[i];
            clamped[i] = (unsigned char)((x[i] == lo[i] && grad[i] > 0.0) || (x[i] == hi[i] && grad[i] < 0.0));
            nclamped += clamped[i];
        }
        if (nclamped == n) break;  /* ALL_CLAMPED */
        int changed = !have_fact;
        for (int i = 0; i < n && !changed; ++i) changed = clamped[i] != fact[i];
        if (changed) {
            for (int i = 0; i < n; ++i) fact[i] = clamped[i];
            have_fact = 1;
            if (ric_chol_free(n, H, clamped, Lf, &nff)) return 1;  /* NOT_POSITIVE_DEFINITE */
        }
        double gn = 0.0;
        int a = 0;
        for (int i = 0; i < n; ++i)
            if (!clamped[i]) {
                sf[a++] = grad[i];
                gn += grad[i] * grad[i];
            }
        if (sqrt(gn) < min_grad) break;  /* SMALL_GRADIENT */
        /* Newton step in the free subspace, clamped dimensions held */
        ric_chol_solve(nff, Lf, nff, sf, 1, 1);
        a = 0;
        for (int i = 0; i < n; ++i) search[i] = clamped[i] ? 0.0 : -sf[a++];
        const double sdotg = ric_dot(n, search, grad);
        if (!(sdotg < 0.0)) break;  /* NO_DESCENT */
        double step = 1.0, vc;
        int ls_failed = 0;
        for (;;) {
            for (int i = 0; i < n; ++i) xc[i] = ric_clip(x[i] + step * search[i], lo[i], hi[i]);
            ric_symv(n, H, xc, Hxc);
            vc = ric_dot(n, xc, g) + 0.5 * ric_dot(n, xc, Hxc);
            if ((vc - value) / (step * sdotg) >= BOXQP_ARMIJO) break;
            step *= BOXQP_STEP_DEC;
            if (step < BOXQP_MIN_STEP) {
                ls_failed = 1;
                break;
            }
        }
        if (ls_failed) break;  /* LINE_SEARCH_FAILED */
        const double improvement = value - vc;
        memcpy(x, xc, (size_t)n * sizeof(double));
        memcpy(Hx, Hxc, (size_t)n * sizeof(double));
        value = vc;
        if (improvement < min_rel_improve * fabs(value)) break;  /* SMALL_IMPROVEMENT */
    }  /* else MAX_ITERATIONS */

    int nb = 0;
    for (int i = 0; i < n; ++i) {
        at_bound[i] = (unsigned char)(x[i] == lo[i] || x[i] == hi[i]);
        nb += at_bound[i];
    }
    if (nb == n) {
        *nf = 0;
        return 0;
    }
    int changed = !have_fact;
    for (int i = 0; i < n && !changed; ++i) changed = at_bound[i] != fact[i];
    if (changed && ric_chol_free(n, H, at_bound, Lf, &nff)) return 1;
    *nf = nff;
    return 0;
}

/* Backward pass of Backward.run (see the file header).
 *
 * Inputs (row-major, as filled by Backward.load):
 *   N, nx, nu        horizon (steps), state and control dimensions (nx <= RIC_MAX_NX, nu <= RIC_MAX_NU)
 *   Fa               (N, nx+1, m) augmented dynamics [[0, 1, 0], [B, 0, A]], m = nu + 1 + nx
 *   La               (N, m, m) augmented stage-cost Hessians [[luu, lu, lux], [lu^T, 0, lx^T], [lux^T, lx, lxx]]
 *   VaN              (nx+1, nx+1) terminal value function [[0, lx_N^T], [lx_N, lxx_N]]
 *   mu               regularisation (>= 0; units of Quu for "control", of Vxx for "state")
 *   reg_state        1: "state" regularisation, 0: "control"
 *   lo, hi           (N, nu) bounds of du (read only when bounded != 0)
 *   bounded          nonzero: solve the box-QP at the steps where the unconstrained k leaves [lo, hi]
 *   boxqp_max_iter, boxqp_min_grad, boxqp_min_rel_improve   the box-QP stopping rules (ILQGConfig)
 * Outputs:
 *   Ha               (N, m, m) unregularised augmented Q Hessians [[Quu, Qu, Qux], [Qu^T, *, Qx^T], [Qux^T, Qx, Qxx]]
 *   KK               (N, nu, nx+1) [k | K] per step (rows of K of clamped controls exactly zero)
 *   clamped          (N, nu) 1 for the controls on a bound in the box-QP solution, else 0
 *   dV               (2,) dV1 = sum k^T Qu, dV2 = 1/2 sum k^T Quu k (cost units)
 *   info             (2,) number of box-QP steps; the step t at which the recursion failed (-1 if none)
 * Returns RIC_OK or a failure code (RIC_*); on failure the outputs are partly filled. */
int wam_ilqg_backward(int N, int nx, int nu, const double* Fa, const double* La, const double* VaN, double mu,
                      int reg_state, const double* lo, const double* hi, int bounded, int boxqp_max_iter,
                      double boxqp_min_grad, double boxqp_min_rel_improve, double* Ha, double* KK,
                      unsigned char* clamped, double* dV, int* info) {
    info[0] = 0;
    info[1] = -1;
    dV[0] = dV[1] = 0.0;
    if (nx < 1 || nx > RIC_MAX_NX || nu < 1 || nu > RIC_MAX_NU || N < 0) return RIC_BAD_SIZE;
    const int m = nu + 1 + nx, n1 = nx + 1;

    double V[RIC_MAX_N1 * RIC_MAX_N1];  /* augmented value function [[v0, Vx^T], [Vx, Vxx]] */
    double P[RIC_MAX_NX * RIC_MAX_M];   /* Vxx W with column nu replaced by Vx; W = Fa[t, 1:] = [B 0 A] */
    double R[RIC_MAX_NU * RIC_MAX_M];   /* mu B^T W (upper part): the state regularisation of the u rows */
    double Quu[RIC_MAX_NU * RIC_MAX_NU], L[RIC_MAX_NU * RIC_MAX_NU], Lf[RIC_MAX_NU * RIC_MAX_NU];
    double rhs[RIC_MAX_NU * RIC_MAX_N1];  /* [Qu | Qux] (+ regularisation) */
    double Z[RIC_MAX_NU * RIC_MAX_N1];    /* 1/2 Quu [k | K] + [Qu | Qux] (unregularised) */
    double S[RIC_MAX_N1 * RIC_MAX_N1];    /* [k | K]^T Z */
    double x[RIC_MAX_NU], g0[RIC_MAX_NU];
    unsigned char atb[RIC_MAX_NU];

    memcpy(V, VaN, (size_t)n1 * n1 * sizeof(double));
    const int state_reg = reg_state && mu > 0.0;
    const int control_reg = !reg_state && mu > 0.0;
    double dV1 = 0.0, dV2 = 0.0;
    int n_boxqp = 0;

    for (int t = N - 1; t >= 0; --t) {
        const double* W = Fa + (size_t)t * n1 * m + m;  /* nx x m, column nu is zero */
        const double* Lat = La + (size_t)t * m * m;
        double* H = Ha + (size_t)t * m * m;
        double* G = KK + (size_t)t * nu * n1;  /* [k | K], nu x n1 */

        /* P = Vxx W, P[:, nu] = Vx */
        for (int i = 0; i < nx; ++i) {
            const double* v = V + (size_t)(1 + i) * n1 + 1;
            double* p = P + i * m;
            const double v0 = v[0];
            for (int b = 0; b < m; ++b) p[b] = v0 * W[b];
            for (int k = 1; k < nx; ++k) {
                const double vik = v[k];
                const double* w = W + k * m;
                for (int b = 0; b < m; ++b) p[b] += vik * w[b];
            }
            p[nu] = v[-1];
        }
        /* H = La + Fa^T Va Fa, upper triangle: rows p != nu get W^T P, row nu gets Vx^T W (and v0) */
        for (int p = 0; p < nu; ++p) {  /* u rows, and mu B^T [B 0 A] for the state regularisation */
            double* Hp = H + p * m;
            const double* Lp = Lat + p * m;
            for (int q = p; q < m; ++q) Hp[q] = Lp[q];
            if (state_reg) {
                double* Rp = R + p * m;
                for (int q = p; q < m; ++q) Rp[q] = 0.0;
                for (int i = 0; i < nx; ++i) {
                    const double* w = W + i * m;
                    const double* pi = P + i * m;
                    const double wp = w[p], mwp = mu * w[p];
                    for (int q = p; q < m; ++q) {
                        Hp[q] += wp * pi[q];
                        Rp[q] += mwp * w[q];
                    }
                }
            } else {
                for (int i = 0; i < nx; ++i) {
                    const double* pi = P + i * m;
                    const double wp = W[i * m + p];
                    for (int q = p; q < m; ++q) Hp[q] += wp * pi[q];
                }
            }
        }
        {  /* row nu */
            double* Hn = H + nu * m;
            const double* Ln = Lat + nu * m;
            Hn[nu] = Ln[nu] + V[0];
            for (int q = nu + 1; q < m; ++q) Hn[q] = Ln[q];
            for (int i = 0; i < nx; ++i) {
                const double* w = W + i * m;
                const double vx = P[i * m + nu];
                for (int q = nu + 1; q < m; ++q) Hn[q] += vx * w[q];
            }
        }
        for (int p = nu + 1; p < m; ++p) {  /* x rows */
            double* Hp = H + p * m;
            const double* Lp = Lat + p * m;
            for (int q = p; q < m; ++q) Hp[q] = Lp[q];
            for (int i = 0; i < nx; ++i) {
                const double* pi = P + i * m;
                const double wp = W[i * m + p];
                for (int q = p; q < m; ++q) Hp[q] += wp * pi[q];
            }
        }
        for (int p = 0; p < m; ++p)  /* exactly symmetric */
            for (int q = p + 1; q < m; ++q) H[q * m + p] = H[p * m + q];

        /* regularised Quu (symmetric) and rhs = [Qu | Qux] */
        for (int a = 0; a < nu; ++a) {
            const double* Hr = H + a * m;
            double* qa = Quu + a * nu;
            double* ra = rhs + a * n1;
            for (int b = 0; b < nu; ++b) qa[b] = Hr[b];
            for (int c = 0; c < n1; ++c) ra[c] = Hr[nu + c];
            if (control_reg) {
                qa[a] += mu;
            } else if (state_reg) {
                const double* Ra = R + a * m;
                for (int b = a; b < nu; ++b) qa[b] += Ra[b];
                for (int b = 0; b < a; ++b) qa[b] += R[b * m + a];
                for (int c = 1; c < n1; ++c) ra[c] += Ra[nu + c];
            }
        }

        /* Quu [k | K] = -[Qu | Qux]: k first; K after the box-QP (rows of the free controls only) */
        unsigned char zrow[RIC_MAX_NU];  /* 1: row of K exactly zero (control on a bound) */
        memset(zrow, 0, (size_t)nu);
        memcpy(L, Quu, (size_t)nu * nu * sizeof(double));
        if (ric_chol(nu, L, nu)) {
            info[0] = n_boxqp;
            info[1] = t;
            return RIC_QUU_NOT_PD;
        }
        if (!bounded) {  /* one solve for [k | K] */
            memcpy(G, rhs, (size_t)nu * n1 * sizeof(double));
            ric_chol_solve(nu, L, nu, G, n1, n1);
            for (int j = 0; j < nu * n1; ++j) G[j] = -G[j];
        } else {
            for (int a = 0; a < nu; ++a) x[a] = rhs[a * n1];
            ric_chol_solve(nu, L, nu, x, 1, 1);
            for (int a = 0; a < nu; ++a) x[a] = -x[a];
            int full_K = 1;  /* K = -Quu^{-1} Qux (no control on a bound) */
            const double* lot = lo + (size_t)t * nu;
            const double* hit = hi + (size_t)t * nu;
            int violates = 0;
            for (int a = 0; a < nu; ++a) violates |= (x[a] < lot[a]) | (x[a] > hit[a]);
            if (violates) {
                ++n_boxqp;
                int nf = 0;
                for (int a = 0; a < nu; ++a) g0[a] = rhs[a * n1];
                if (ric_boxqp(nu, Quu, g0, lot, hit, x, atb, Lf, &nf, boxqp_max_iter, boxqp_min_grad,
                              boxqp_min_rel_improve)) {
                    info[0] = n_boxqp;
                    info[1] = t;
                    return RIC_BOXQP_NOT_PD;
                }
                int any = 0;
                for (int a = 0; a < nu; ++a) any |= atb[a];
                if (any) {  /* L_k = 0 on a bound, K_free = -Quu_ff^{-1} Qux_f */
                    full_K = 0;
                    memcpy(zrow, atb, (size_t)nu);
                    memcpy(clamped + (size_t)t * nu, atb, (size_t)nu);
                    double* rows[RIC_MAX_NU];
                    int r = 0;
                    for (int a = 0; a < nu; ++a) {
                        double* Ga = G + a * n1 + 1;
                        if (atb[a]) {
                            for (int c = 0; c < nx; ++c) Ga[c] = 0.0;
                        } else {
                            memcpy(Ga, rhs + a * n1 + 1, (size_t)nx * sizeof(double));
                            rows[r++] = Ga;
                        }
                    }
                    ric_chol_solve_rows(nf, Lf, nf, rows, nx);
                    for (int j = 0; j < nf; ++j)
                        for (int c = 0; c < nx; ++c) rows[j][c] = -rows[j][c];
                }
            }
            if (full_K) {
                for (int a = 0; a < nu; ++a)
                    memcpy(G + a * n1 + 1, rhs + a * n1 + 1, (size_t)nx * sizeof(double));
                ric_chol_solve(nu, L, nu, G + 1, nx, n1);
                for (int a = 0; a < nu; ++a)
                    for (int c = 1; c < n1; ++c) G[a * n1 + c] = -G[a * n1 + c];
            }
            for (int a = 0; a < nu; ++a) G[a * n1] = x[a];
        }

        /* Va = Ga^T Ha Ga with Ga = [[k, K], [1, 0], [0, I]]:
         *   Va = Hrr + S + S^T,  S = [k | K]^T (1/2 Quu [k | K] + [Qu | Qux])   (unregularised Quu, Qu, Qux)
         * (the zero rows of K of the clamped controls are skipped) */
        double kQu = 0.0, kQuuk = 0.0;
        for (int a = 0; a < nu; ++a) {
            const double* Hr = H + a * m;
            double* z = Z + a * n1;
            for (int c = 0; c < n1; ++c) z[c] = 0.0;
            for (int b = 0; b < nu; ++b) {
                const double h = Hr[b];
                const double* gb = G + b * n1;
                if (zrow[b]) {
                    z[0] += h * gb[0];
                } else {
                    for (int c = 0; c < n1; ++c) z[c] += h * gb[c];
                }
            }
            const double ka = G[a * n1];
            kQu += ka * Hr[nu];
            kQuuk += ka * z[0];
            for (int c = 0; c < n1; ++c) z[c] = 0.5 * z[c] + Hr[nu + c];
        }
        dV1 += kQu;
        dV2 += 0.5 * kQuuk;
        for (int j = 0; j < n1 * n1; ++j) S[j] = 0.0;
        for (int a = 0; a < nu; ++a) {
            const double* ga = G + a * n1;
            const double* z = Z + a * n1;
            const int nc = zrow[a] ? 1 : n1;
            for (int c = 0; c < nc; ++c) {
                const double w = ga[c];
                double* sc = S + c * n1;
                for (int e = 0; e < n1; ++e) sc[e] += w * z[e];
            }
        }
        for (int c = 0; c < n1; ++c) {
            const double* Hc = H + (size_t)(nu + c) * m + nu;
            for (int e = c; e < n1; ++e) {
                const double v = Hc[e] + S[c * n1 + e] + S[e * n1 + c];
                V[c * n1 + e] = v;
                V[e * n1 + c] = v;
            }
        }
    }
    dV[0] = dV1;
    dV[1] = dV2;
    info[0] = n_boxqp;
    /* as the reference: fail when some gain, the final value function or dV is not finite (a NaN / inf of an
     * intermediate value function reaches every later step, whose Cholesky factorisation then fails) */
    if (!ric_all_finite((size_t)N * nu * n1, KK) || !ric_all_finite((size_t)n1 * n1, V) || !isfinite(dV1) ||
        !isfinite(dV2))
        return RIC_NONFINITE;
    return RIC_OK;
}

/* Plain unconstrained, unregularised Riccati recursion (the compiled floor of the benchmark).
 *
 * Inputs (row-major): A (N, nx, nx), B (N, nx, nu) dynamics Jacobians; lx (N+1, nx), lu (N, nu),
 * lxx (N+1, nx, nx) and luu (N, nu, nu) symmetric, lux (N, nu, nx) cost derivatives.
 * Output: KK (N, nu, nx+1) = [k | K] with Quu [k | K] = -[Qu | Qux] and
 *   Qx = lx + A^T Vx, Qu = lu + B^T Vx, Qxx = lxx + A^T Vxx A, Quu = luu + B^T Vxx B, Qux = lux + B^T Vxx A,
 *   Vx = Qx + Qux^T k, Vxx = Qxx + Qux^T K (upper triangle, mirrored).
 * Returns RIC_OK, RIC_QUU_NOT_PD or RIC_BAD_SIZE. */
int wam_riccati_plain(int N, int nx, int nu, const double* A, const double* B, const double* lx,
                      const double* lu, const double* lxx, const double* luu, const double* lux, double* KK) {
    if (nx < 1 || nx > RIC_MAX_NX || nu < 1 || nu > RIC_MAX_NU || N < 0) return RIC_BAD_SIZE;
    const int n1 = nx + 1;
    double Vx[RIC_MAX_NX], Vxx[RIC_MAX_NX * RIC_MAX_NX];
    double VA[RIC_MAX_NX * RIC_MAX_NX], VB[RIC_MAX_NX * RIC_MAX_NU];
    double Qx[RIC_MAX_NX], Qxx[RIC_MAX_NX * RIC_MAX_NX], Quu[RIC_MAX_NU * RIC_MAX_NU];
    double R[RIC_MAX_NU * RIC_MAX_N1];  /* [Qu | Qux] */
    memcpy(Vx, lx + (size_t)N * nx, (size_t)nx * sizeof(double));
    memcpy(Vxx, lxx + (size_t)N * nx * nx, (size_t)nx * nx * sizeof(double));
    for (int t = N - 1; t >= 0; --t) {
        const double* At = A + (size_t)t * nx * nx;
        const double* Bt = B + (size_t)t * nx * nu;
        double* G = KK + (size_t)t * nu * n1;
        /* VA = Vxx A, VB = Vxx B */
        for (int i = 0; i < nx; ++i) {
            double* va = VA + i * nx;
            double* vb = VB + i * nu;
            for (int b = 0; b < nx; ++b) va[b] = 0.0;
            for (int b = 0; b < nu; ++b) vb[b] = 0.0;
            for (int k = 0; k < nx; ++k) {
                const double v = Vxx[i * nx + k];
                const double* ak = At + k * nx;
                const double* bk = Bt + k * nu;
                for (int b = 0; b < nx; ++b) va[b] += v * ak[b];
                for (int b = 0; b < nu; ++b) vb[b] += v * bk[b];
            }
        }
        /* Q terms */
        memcpy(Qx, lx + (size_t)t * nx, (size_t)nx * sizeof(double));
        memcpy(Qxx, lxx + (size_t)t * nx * nx, (size_t)nx * nx * sizeof(double));
        memcpy(Quu, luu + (size_t)t * nu * nu, (size_t)nu * nu * sizeof(double));
        for (int a = 0; a < nu; ++a) {
            R[a * n1] = lu[(size_t)t * nu + a];
            memcpy(R + a * n1 + 1, lux + ((size_t)t * nu + a) * nx, (size_t)nx * sizeof(double));
        }
        for (int i = 0; i < nx; ++i) {
            const double* ai = At + i * nx;
            const double* bi = Bt + i * nu;
            const double* va = VA + i * nx;
            const double* vb = VB + i * nu;
            const double vx = Vx[i];
            for (int a = 0; a < nx; ++a) {
                const double w = ai[a];
                double* q = Qxx + a * nx;
                Qx[a] += w * vx;
                for (int b = a; b < nx; ++b) q[b] += w * va[b];
            }
            for (int a = 0; a < nu; ++a) {
                const double w = bi[a];
                double* q = Quu + a * nu;
                double* r = R + a * n1;
                r[0] += w * vx;
                for (int b = a; b < nu; ++b) q[b] += w * vb[b];
                for (int b = 0; b < nx; ++b) r[1 + b] += w * va[b];
            }
        }
        /* [k | K] = -Quu^{-1} [Qu | Qux] */
        for (int a = 0; a < nu; ++a)
            for (int b = 0; b < a; ++b) Quu[a * nu + b] = Quu[b * nu + a];
        if (ric_chol(nu, Quu, nu)) return RIC_QUU_NOT_PD;
        memcpy(G, R, (size_t)nu * n1 * sizeof(double));
        ric_chol_solve(nu, Quu, nu, G, n1, n1);
        for (int j = 0; j < nu * n1; ++j) G[j] = -G[j];
        /* Vx = Qx + Qux^T k, Vxx = Qxx + Qux^T K */
        for (int a = 0; a < nu; ++a) {
            const double* r = R + a * n1 + 1;
            const double* g = G + a * n1;
            const double ka = g[0];
            for (int c = 0; c < nx; ++c) {
                const double w = r[c];
                double* q = Qxx + c * nx;
                Qx[c] += w * ka;
                for (int e = c; e < nx; ++e) q[e] += w * g[1 + e];
            }
        }
        for (int c = 0; c < nx; ++c) {
            Vx[c] = Qx[c];
            for (int e = c; e < nx; ++e) Vxx[c * nx + e] = Vxx[e * nx + c] = Qxx[c * nx + e];
        }
    }
    return RIC_OK;
}

/* Backward.load: fill the augmented arrays from the raw derivatives (the same operations as the numpy code,
 * so the results are bit-identical).
 *
 * Inputs (row-major): A (N, nx, nx), B (N, nx, nu) dynamics Jacobians; lx (N+1, nx), lu (N, nu),
 * lxx (N+1, nx, nx), luu (N, nu, nu), lux (N, nu, nx) cost derivatives.
 * Outputs (m = nu + 1 + nx), written only where the data goes (the other entries keep their constant values,
 * zero or the one of Fa[:, 0, nu]):
 *   Fa  (N, nx+1, m): rows 1.. = [B, 0, A]
 *   La  (N, m, m): [[luu_s, lu, lux], [lu^T, *, lx^T], [lux^T, lx, lxx_s]], X_s = 0.5 (X + X^T)
 *   VaN (nx+1, nx+1): [[*, lx_N^T], [lx_N, lxx_N_s]]
 * Returns RIC_OK or RIC_BAD_SIZE. */
int wam_ilqg_load(int N, int nx, int nu, const double* A, const double* B, const double* lx, const double* lu,
                  const double* lxx, const double* luu, const double* lux, double* Fa, double* La, double* VaN) {
    if (nx < 1 || nu < 1 || N < 0) return RIC_BAD_SIZE;
    const int m = nu + 1 + nx, n1 = nx + 1, s = nu + 1;
    for (int t = 0; t < N; ++t) {
        const double* At = A + (size_t)t * nx * nx;
        const double* Bt = B + (size_t)t * nx * nu;
        const double* luut = luu + (size_t)t * nu * nu;
        const double* luxt = lux + (size_t)t * nu * nx;
        const double* lxxt = lxx + (size_t)t * nx * nx;
        const double* lxt = lx + (size_t)t * nx;
        const double* lut = lu + (size_t)t * nu;
        double* F = Fa + (size_t)t * n1 * m;
        double* Lt = La + (size_t)t * m * m;
        for (int i = 0; i < nx; ++i) {
            double* f = F + (size_t)(1 + i) * m;
            memcpy(f, Bt + i * nu, (size_t)nu * sizeof(double));
            memcpy(f + s, At + i * nx, (size_t)nx * sizeof(double));
        }
        for (int a = 0; a < nu; ++a) {
            double* r = Lt + a * m;
            for (int b = 0; b < nu; ++b) r[b] = (luut[a * nu + b] + luut[b * nu + a]) * 0.5;
            r[nu] = lut[a];
            memcpy(r + s, luxt + a * nx, (size_t)nx * sizeof(double));
        }
        double* rn = Lt + nu * m;
        memcpy(rn, lut, (size_t)nu * sizeof(double));
        memcpy(rn + s, lxt, (size_t)nx * sizeof(double));
        for (int i = 0; i < nx; ++i) {
            double* r = Lt + (size_t)(s + i) * m;
            for (int a = 0; a < nu; ++a) r[a] = luxt[a * nx + i];
            r[nu] = lxt[i];
            for (int j = 0; j < nx; ++j) r[s + j] = (lxxt[i * nx + j] + lxxt[j * nx + i]) * 0.5;
        }
    }
    const double* lxN = lx + (size_t)N * nx;
    const double* lxxN = lxx + (size_t)N * nx * nx;
    for (int i = 0; i < nx; ++i) {
        VaN[1 + i] = lxN[i];
        VaN[(size_t)(1 + i) * n1] = lxN[i];
        for (int j = 0; j < nx; ++j) VaN[(size_t)(1 + i) * n1 + 1 + j] = (lxxN[i * nx + j] + lxxN[j * nx + i]) * 0.5;
    }
    return RIC_OK;
}
