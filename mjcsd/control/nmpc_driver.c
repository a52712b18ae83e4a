/* mjcsd cart-pole NMPC: the Newton-type solver's driver (compiled by mjcsd/control/_nmpc_build.py).

   The cost of the paper's NMPC (Section III-A-1) is a sum of squares, so Gauss-Newton is the
   natural Newton-type method: each iteration forms J^T J and J^T r of the residual vector
   analytically from the shooting sensitivities and solves a dense N_c x N_c system (Cholesky),
   with an Armijo line search.  Single shooting (the moves are the unknowns) adds, after its first
   iterations, a structured secant estimate of the second-order term for large-residual problems;
   multiple shooting (the states are unknowns too) condenses each Gauss-Newton QP onto the moves
   and searches on an L1 merit.  The prediction model, RK4 steps of the paper's equations with
   their sensitivities, is nmpc_model.c, compiled in front of this driver (see `_nmpc_build`);
   everything here is C99 with GCC's always_inline and vector extensions (which Clang has too)
   and libm, so a whole solve is one foreign call from Python.

   Horizons, weights, parameters and the sample time are run-time arguments, so one compiled binary
   serves every condition of a sweep. */

/* ---- mjcsd cart-pole NMPC: Gauss-Newton single-shooting driver ---------------------------- */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <float.h>
#include <stddef.h>
#include <time.h>

static double monotonic_seconds(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

/* The arguments of one solve, in one struct: mjcsd_nmpc_solve takes a pointer to it.  The list
   below is the only place the fields are written down: it declares the struct, and
   mjcsd/control/_nmpc_build.py reads it from this file to build the matching ctypes.Structure,
   then checks the field names, offsets and size against mjcsd_nmpc_argument_layout() of the
   compiled library before the first call.  One X(type, name) per field; the types are int,
   double, const double * (an input array) and double * (an output array). */
#define MJCSD_NMPC_ARGUMENTS(X) \
    X(int, np)                          /* prediction horizon N_p */ \
    X(int, nc)                          /* control horizon N_c */ \
    X(int, substeps)                    /* RK4 steps per controller sample */ \
    X(double, dt)                       /* controller sample time [s] */ \
    X(int, first_move_penalised)        /* 1: the effort of u_0 is in the cost */ \
    X(const double *, params)           /* the model parameters, PARAMETER_NAMES order */ \
    X(const double *, q)                /* diagonal state weights, z order (NX) */ \
    X(const double *, p)                /* diagonal terminal weights, z order (NX) */ \
    X(double, r)                        /* effort weight */ \
    X(double, s)                        /* rate weight */ \
    X(const double *, z0)               /* the measured state (NX) */ \
    X(double, u_prev)                   /* the previous command u_{-1} [N] */ \
    X(const double *, ref)              /* np x NX references, row k for z_{k+1} */ \
    X(const double *, u_init)           /* nc start moves */ \
    X(int, robust)                      /* 1: also try the linear-MPC start */ \
    X(int, multiple_shooting)           /* 1: multiple shooting, 0: single */ \
    X(int, secant_from)                 /* structured secant from this iteration (0: never) */ \
    X(const double *, nodes_init)       /* (np+1) x NX multiple-shooting start */ \
    X(int, have_nodes)                  /* 1: nodes_init is given */ \
    X(int, max_iterations)              /* iteration limit */ \
    X(double, step_tol)                 /* relative step tolerance */ \
    X(double, decrease_tol)             /* predicted-decrease tolerance */ \
    X(double *, u_out)                  /* out: nc moves */ \
    X(double *, states_out)             /* out: (np+1) x NX predicted states */ \
    X(double *, nodes_out)              /* out: (np+1) x NX shooting nodes */ \
    X(double *, info)                   /* out: INFO_SIZE values (INFO_* indices) */

#define MJCSD_FIELD(type, name) type name;
typedef struct { MJCSD_NMPC_ARGUMENTS(MJCSD_FIELD) } MjcsdNmpcArguments;
#undef MJCSD_FIELD

/* The struct's layout as compiled: "name offset" for each field, in order, one per line, then
   "size <sizeof>".  _nmpc_build refuses a library whose layout differs from its Structure. */
const char *mjcsd_nmpc_argument_layout(void)
{
    static char text[2048];
    size_t used = 0;
    if (text[0] == 0) {
#define MJCSD_LAYOUT(type, name) \
        used += (size_t)snprintf(text + used, sizeof text - used, "%s %zu\n", #name, \
                                 offsetof(MjcsdNmpcArguments, name));
        MJCSD_NMPC_ARGUMENTS(MJCSD_LAYOUT)
#undef MJCSD_LAYOUT
        snprintf(text + used, sizeof text - used, "size %zu\n", sizeof(MjcsdNmpcArguments));
    }
    return text;
}

/* NX, the state's size, is nmpc_model.c's. */

/* Info vector written by mjcsd_nmpc_solve (indices shared with Python). */
#define INFO_ITERATIONS 0
#define INFO_CONVERGED 1
#define INFO_COST 2
#define INFO_START_LINEAR 3
#define INFO_COST_SHIFTED_START 4
#define INFO_COST_LINEAR_START 5
#define INFO_GRADIENT_NORM 6
#define INFO_LAST_STEP_NORM 7
#define INFO_STATUS 8
#define INFO_DEFECT_MAX 9
#define INFO_SOLVE_TIME 10  /* [s] wall time of this call, monotonic clock */
#define INFO_SIZE 11

/* Status codes. */
#define STATUS_CONVERGED 0
#define STATUS_MAX_ITERATIONS 1
#define STATUS_LINE_SEARCH_FAILED 2
#define STATUS_NOT_POSITIVE_DEFINITE 3
#define STATUS_NONFINITE 4
#define STATUS_OUT_OF_MEMORY 5
#define STATUS_STALLED 6

/* A line-search step that lowers the cost by less than this many round-off units has stalled. */
#define STALL_ULPS 8.0

typedef struct {
    int np, nc, substeps, first_move_penalised;
    double dt;
    const double *q, *p;     /* diagonal state and terminal weights, in z order */
    double r, s;             /* effort and rate weights */
    const double *z0;
    double u_prev;
    const double *ref;       /* np x NX, row k is the reference for z_{k+1} */
    CartPoleModel model;     /* the parameters' combinations (nmpc_model.c) */
    double lin_a[NX * NX], lin_b[NX], lin_c[NX];  /* discrete model linearised at the upright */
    double *next_system;                           /* single shooting: nc^2 + nc, the next J^T J, J^T r */
    double *a_all, *b_all, *d_all;                 /* np x: A_k, B_k; multiple shooting: defects */
    double *we_all;                                /* np x NX: W_k e_{k+1} (see evaluate) */
    double *held_all;                              /* (np+1) x NX: d z_k / d u_last */
    double *early_all;                             /* nc x nc x NX: d z_j / d u_c, c < j < nc */
    double free_response[NX];                      /* multiple shooting: defects propagated */
    double defect_l1, defect_max;
    double *node_work;                             /* multiple shooting: 2 x (np+1) x NX */
    double *secant_work;                           /* single shooting: 2 nc^2 + 5 nc */
} Problem;

/* One controller sample of the prediction model (nmpc_model.c): z_next and, when a != 0, the
   Jacobians a = d z_next / d z (row-major NX x NX) and b = d z_next / d u.  A non-finite state
   reaches the cost, which the solver checks. */
static void model_step(Problem *pb, const double *z, double u, double *z_next, double *a, double *b)
{
    if (a) cartpole_sample(&pb->model, z, u, pb->dt, pb->substeps, z_next, a, b);
    else cartpole_sample(&pb->model, z, u, pb->dt, pb->substeps, z_next, 0, 0);
}

/* Four consecutive doubles as a Row4 (nmpc_model.c), from memory of any double's alignment. */
static inline __attribute__((always_inline)) Row4 load_row(const double *v)
{
    Row4 row;
    memcpy(&row, v, sizeof row);
    return row;
}

/* The sum of a row's lanes, left to right. */
static inline __attribute__((always_inline)) double lane_sum(Row4 v)
{
    return ((v[0] + v[1]) + v[2]) + v[3];
}

/* The backward part of the Gauss-Newton system's condensing (after evaluate's forward pass).
   The state terms are sum_j S_j^T W_{j-1} S_j and sum_j S_j^T W_{j-1} e_j over the predicted
   states z_1 .. z_np, where S_j = d z_j / dU.  A move c < nc - 1 acts in one step only, so
   S_j[:, c] = Phi(j, c + 1) B_c for j > c, with Phi(j, i) = A_{j-1} ... A_i; hence, with the
   backward recursions (j = np .. 1, W_{j-1} the weight of z_j)
       G_j = W_{j-1} + A_j^T G_{j+1} A_j         (G_np = W_{np-1})
       lambda_j = W_{j-1} e_j + A_j^T lambda_{j+1}
       mu_j = W_{j-1} t_j + A_j^T mu_{j+1}       (t_j = S_j[:, nc - 1], the held move's)
   the entries for c2 <= c1 < nc - 1 are
       hess[c1][c2] = B_c1^T G_{c1+1} S_{c1+1}[:, c2],   grad[c1] = B_c1^T lambda_{c1+1},
       hess[nc-1][c1] = B_c1^T mu_{c1+1},
   and the held move's own entries were summed forward.  This costs O(N_p NX^2 + N_c^2 NX)
   instead of the O(N_p N_c^2 NX) of summing every S_j^T W S_j (the usual condensing by a
   backward Riccati-like recursion).  Only hess's lower triangle is formed; it is mirrored. */
static void condense_backward(Problem *pb, double *hess, double *grad)
{
    const int np = pb->np, nc = pb->nc, last = nc - 1;
    const Row4 q = load_row(pb->q), p = load_row(pb->p);
    Row4 g[NX], lambda, mu;  /* G_j's rows, lambda_j, mu_j */
    int j, i, c;
    for (i = 0; i < NX; ++i) {
        g[i] = (Row4){0.0, 0.0, 0.0, 0.0};
        g[i][i] = p[i];
    }
    lambda = load_row(pb->we_all + (size_t)(np - 1) * NX);
    mu = p * load_row(pb->held_all + (size_t)np * NX);
    for (j = np; j >= 1; --j) {
        const int step = j - 1;  /* the step into z_j, whose move is `step` if step < nc - 1 */
        if (step < last) {
            const Row4 b = load_row(pb->b_all + (size_t)step * NX);
            const double *s = pb->early_all + (size_t)j * nc * NX;
            const Row4 g_b = ((b[0] * g[0] + b[1] * g[1]) + b[2] * g[2]) + b[3] * g[3];  /* G b (G = G^T) */
            grad[step] += lane_sum(b * lambda);
            hess[last * nc + step] += lane_sum(b * mu);
            for (c = 0; c <= step; ++c) hess[step * nc + c] += lane_sum(g_b * load_row(s + (size_t)c * NX));
        }
        if (j == 1) break;
        {   /* to j - 1: A = A_{j-1} (its rows a[l]), the weight of z_{j-1} is q */
            const double *a_rows = pb->a_all + (size_t)(j - 1) * NX * NX;
            const Row4 a[NX] = {load_row(a_rows), load_row(a_rows + NX), load_row(a_rows + 2 * NX),
                                load_row(a_rows + 3 * NX)};
            Row4 ga[NX];
            for (i = 0; i < NX; ++i)  /* (G A)'s rows */
                ga[i] = ((g[i][0] * a[0] + g[i][1] * a[1]) + g[i][2] * a[2]) + g[i][3] * a[3];
            lambda = load_row(pb->we_all + (size_t)(j - 2) * NX)
                     + (((lambda[0] * a[0] + lambda[1] * a[1]) + lambda[2] * a[2]) + lambda[3] * a[3]);
            mu = q * load_row(pb->held_all + (size_t)(j - 1) * NX)
                 + (((mu[0] * a[0] + mu[1] * a[1]) + mu[2] * a[2]) + mu[3] * a[3]);
            for (i = 0; i < NX; ++i) {  /* W + A^T (G A), row i */
                g[i] = ((a[0][i] * ga[0] + a[1][i] * ga[1]) + a[2][i] * ga[2]) + a[3][i] * ga[3];
                g[i][i] += q[i];
            }
        }
    }
    for (c = 0; c < nc; ++c)
        for (i = 0; i < c; ++i) hess[i * nc + c] = hess[c * nc + i];
}

/* Cost J(U) of the paper's NMPC and, when hess != 0, the Gauss-Newton system
   hess = sum J_r^T W J_r and grad = sum J_r^T W r (so that dJ/dU = 2 grad).
   linear != 0 replaces the model by its linearisation about the upright (the linear MPC).
   nodes != 0 (multiple shooting): the states are the given nodes s_0 .. s_np instead of a
   simulation; the cost is then J on the nodes, pb->defect_l1 / defect_max receive the defects
   d_k = F(s_k, u_k) - s_{k+1}, and the Gauss-Newton system is the condensed one of the
   linearised step (predicted state s_{k+1} + free response of the defects + sensitivity * dU),
   with d_k kept in pb->d_all for the state step (and A_k, B_k in pb->a_all, b_all whenever
   hess is formed: see condense_backward).
   states, when given, receives the predicted z_0 .. z_np (row-major, (np+1) x NX). */
static double evaluate(Problem *pb, const double *u_seq, int linear, const double *nodes,
                       double *hess, double *grad, double *states)
{
    const int np = pb->np, nc = pb->nc, last = nc - 1;
    double z[NX], zn[NX], a[NX * NX], b[NX], e[NX], e_lin[NX], free_next[NX];
    double cost = 0.0;
    int k, i, l, c;
    memcpy(z, pb->z0, sizeof z);
    if (states) memcpy(states, z, sizeof z);
    pb->defect_l1 = 0.0; pb->defect_max = 0.0;
    if (hess) {
        memset(hess, 0, (size_t)nc * nc * sizeof(double));
        memset(grad, 0, (size_t)nc * sizeof(double));
        memset(pb->held_all, 0, NX * sizeof(double));
        memset(pb->free_response, 0, NX * sizeof(double));
    }
    for (k = 0; k < np; ++k) {
        const int move = k < nc ? k : last;  /* the last move is held to the end of N_p */
        const double u = u_seq[move];
        const int penalised = pb->first_move_penalised || k > 0;
        const double *w = (k + 1 < np) ? pb->q : pb->p;
        if (penalised) {
            cost += pb->r * u * u;
            if (hess) { hess[move * nc + move] += pb->r; grad[move] += pb->r * u; }
            if (k < nc) {  /* held moves have zero rate */
                const double du = u - (k == 0 ? pb->u_prev : u_seq[k - 1]);
                cost += pb->s * du * du;
                if (hess) {
                    hess[k * nc + k] += pb->s; grad[k] += pb->s * du;
                    if (k > 0) {
                        hess[(k - 1) * nc + (k - 1)] += pb->s;
                        hess[k * nc + (k - 1)] -= pb->s;
                        hess[(k - 1) * nc + k] -= pb->s;
                        grad[k - 1] -= pb->s * du;
                    }
                }
            }
        }
        if (nodes) memcpy(z, nodes + (size_t)k * NX, sizeof z);
        if (linear) {
            for (i = 0; i < NX; ++i) {
                double acc = pb->lin_c[i] + pb->lin_b[i] * u;
                for (l = 0; l < NX; ++l) acc += pb->lin_a[i * NX + l] * z[l];
                zn[i] = acc;
            }
            if (hess) { memcpy(a, pb->lin_a, sizeof a); memcpy(b, pb->lin_b, sizeof b); }
        } else {
            model_step(pb, z, u, zn, hess ? a : 0, hess ? b : 0);
        }
        if (hess) {
            memcpy(pb->a_all + (size_t)k * NX * NX, a, sizeof a);
            memcpy(pb->b_all + (size_t)k * NX, b, sizeof b);
        }
        if (nodes) {
            const double *node_next = nodes + (size_t)(k + 1) * NX;
            for (i = 0; i < NX; ++i) {
                const double defect = zn[i] - node_next[i];
                pb->defect_l1 += fabs(defect);
                if (fabs(defect) > pb->defect_max) pb->defect_max = fabs(defect);
                if (hess) pb->d_all[(size_t)k * NX + i] = defect;
            }
            if (hess) {
                for (i = 0; i < NX; ++i) {
                    double acc = pb->d_all[(size_t)k * NX + i];
                    for (l = 0; l < NX; ++l) acc += a[i * NX + l] * pb->free_response[l];
                    free_next[i] = acc;
                }
                memcpy(pb->free_response, free_next, sizeof free_next);
            }
            memcpy(zn, node_next, sizeof zn);
        }
        memcpy(z, zn, sizeof z);
        if (states) memcpy(states + (size_t)(k + 1) * NX, z, sizeof z);
        for (i = 0; i < NX; ++i) {
            e[i] = z[i] - pb->ref[(size_t)k * NX + i];
            cost += w[i] * e[i] * e[i];
            e_lin[i] = e[i] + ((nodes && hess) ? pb->free_response[i] : 0.0);
        }
        if (hess) {
            /* The forward part of the condensing: the held move's sensitivities t_{k+1} = A_k t_k
               (+ B_k while it is applied), with its own terms of hess and grad; and while
               k + 1 < nc the earlier moves' sensitivities S_{k+1}[:, c] = A_k S_k[:, c] (c < k),
               S_{k+1}[:, k] = B_k, which the backward part needs (below). */
            const double *t_old = pb->held_all + (size_t)k * NX;
            double *t_new = pb->held_all + (size_t)(k + 1) * NX, *we = pb->we_all + (size_t)k * NX;
            double h_acc = 0.0, g_acc = 0.0;
            for (i = 0; i < NX; ++i) {
                double acc = move == last ? b[i] : 0.0;
                for (l = 0; l < NX; ++l) acc += a[i * NX + l] * t_old[l];
                t_new[i] = acc;
                we[i] = w[i] * e_lin[i];
                h_acc += w[i] * acc * acc;
                g_acc += acc * we[i];
            }
            hess[last * nc + last] += h_acc;
            grad[last] += g_acc;
            if (k < last) {
                const double *s_old = pb->early_all + (size_t)k * nc * NX;
                double *s_new = pb->early_all + (size_t)(k + 1) * nc * NX;
                for (c = 0; c < k; ++c)
                    for (i = 0; i < NX; ++i) {
                        double acc = 0.0;
                        for (l = 0; l < NX; ++l) acc += a[i * NX + l] * s_old[c * NX + l];
                        s_new[c * NX + i] = acc;
                    }
                memcpy(s_new + (size_t)k * NX, b, sizeof b);
            }
        }
    }
    if (hess) condense_backward(pb, hess, grad);
    return cost;
}

/* Solves hess x = -grad by Cholesky (hess is overwritten).  Returns 1 if not positive definite. */
static int cholesky_step(int n, double *hess, const double *grad, double *x)
{
    int i, j, l;
    for (j = 0; j < n; ++j) {
        double d = hess[j * n + j];
        for (l = 0; l < j; ++l) d -= hess[j * n + l] * hess[j * n + l];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        hess[j * n + j] = d;
        for (i = j + 1; i < n; ++i) {
            double v = hess[i * n + j];
            for (l = 0; l < j; ++l) v -= hess[i * n + l] * hess[j * n + l];
            hess[i * n + j] = v / d;
        }
    }
    for (i = 0; i < n; ++i) {  /* L y = -grad */
        double v = -grad[i];
        for (l = 0; l < i; ++l) v -= hess[i * n + l] * x[l];
        x[i] = v / hess[i * n + i];
    }
    for (i = n - 1; i >= 0; --i) {  /* L^T x = y */
        double v = x[i];
        for (l = i + 1; l < n; ++l) v -= hess[l * n + i] * x[l];
        x[i] = v / hess[i * n + i];
    }
    return 0;
}

static double max_abs(int n, const double *v)
{
    double m = 0.0;
    int i;
    for (i = 0; i < n; ++i) if (fabs(v[i]) > m) m = fabs(v[i]);
    return m;
}

/* Directional derivative of the effort and rate terms of J along dir. */
static double effort_slope(const Problem *pb, const double *u_seq, const double *dir)
{
    double slope = 0.0;
    int k;
    for (k = 0; k < pb->np; ++k) {
        const int move = k < pb->nc ? k : pb->nc - 1;
        if (!(pb->first_move_penalised || k > 0)) continue;
        slope += 2.0 * pb->r * u_seq[move] * dir[move];
        if (k < pb->nc) {
            const double du = u_seq[k] - (k == 0 ? pb->u_prev : u_seq[k - 1]);
            const double ddu = dir[k] - (k == 0 ? 0.0 : dir[k - 1]);
            slope += 2.0 * pb->s * du * ddu;
        }
    }
    return slope;
}

/* Structured secant update (Dennis, Gay and Welsch, NL2SOL) of `second`, the estimate of the
   second-order term sum r_i grad^2 r_i that Gauss-Newton drops: after the step `step`, with
   y = change of the gradient and y_second = y - (J^T J) step, it sizes `second` down and
   makes it satisfy second * step = y_second.  Skipped where y^T step <= 0. */
static void secant_update(int n, double *second, const double *step, const double *y,
                          const double *y_second, double *work)
{
    double ys = 0.0, s_second_s = 0.0, s_y_second = 0.0, v_s = 0.0, size = 1.0;
    int i, j;
    for (i = 0; i < n; ++i) {
        double acc = 0.0;
        for (j = 0; j < n; ++j) acc += second[i * n + j] * step[j];
        work[i] = acc;  /* second * step */
        ys += y[i] * step[i];
        s_second_s += step[i] * acc;
        s_y_second += step[i] * y_second[i];
    }
    if (!(ys > 0.0)) return;
    if (s_second_s != 0.0 && fabs(s_y_second / s_second_s) < 1.0) size = fabs(s_y_second / s_second_s);
    for (i = 0; i < n * n; ++i) second[i] *= size;
    for (i = 0; i < n; ++i) { work[i] = y_second[i] - size * work[i]; v_s += work[i] * step[i]; }
    for (i = 0; i < n; ++i)
        for (j = 0; j < n; ++j)
            second[i * n + j] += (work[i] * y[j] + y[i] * work[j]) / ys - v_s * y[i] * y[j] / (ys * ys);
}

/* Single shooting: Newton-type iteration on U with the states eliminated by simulation, Armijo
   backtracking on J.  The matrix is J^T J (Gauss-Newton); from iteration `secant_from` on
   (0: never) it is J^T J plus the structured secant estimate of the second-order term, which
   restores fast convergence where the residuals are large (predicted swing-overs far from the
   upright), with Gauss-Newton as the fallback whenever the sum is not positive definite.
   Near the upright Gauss-Newton converges in a few iterations and the estimate would only add
   noise, hence the late switch.  Returns the status; u_out holds the start on entry. */
static int solve_single_shooting(Problem *pb, double *u_out, double cost, int have_start_system, int secant_from,
                                 int max_iterations, double step_tol, double decrease_tol, double *work,
                                 double *info, int *iterations)
{
    const int nc = pb->nc;
    const size_t nn = (size_t)nc * nc;
    double *hess = work, *grad = hess + nn, *dir = grad + nc, *trial = dir + nc;
    double *second = pb->secant_work, *matrix = second + nn, *grad_old = matrix + nn;
    double *step = grad_old + nc, *y = step + nc, *y_second = y + nc, *scratch = y_second + nc;
    double *hess_next = pb->next_system, *grad_next = hess_next + nn, *swap;
    int it, i, j, have_step = 0, have_system = have_start_system;
    if (!isfinite(cost)) return STATUS_NONFINITE;
    memset(second, 0, nn * sizeof(double));
    for (it = 1; it <= max_iterations; ++it) {
        double step_norm, slope = 0.0, alpha = 1.0, trial_cost;
        int use_second = 0;
        if (have_system) {  /* formed at this point by the line search */
            swap = hess; hess = hess_next; hess_next = swap;
            swap = grad; grad = grad_next; grad_next = swap;
        } else {
            evaluate(pb, u_out, 0, 0, hess, grad, 0);
        }
        info[INFO_GRADIENT_NORM] = 2.0 * max_abs(nc, grad);
        if (secant_from > 0 && have_step) {
            for (i = 0; i < nc; ++i) {
                double acc = 0.0;
                for (j = 0; j < nc; ++j) acc += hess[i * nc + j] * step[j];
                y[i] = grad[i] - grad_old[i];
                y_second[i] = y[i] - acc;
            }
            secant_update(nc, second, step, y, y_second, scratch);
            for (i = 0; i < (int)nn; ++i) matrix[i] = hess[i] + second[i];
            if (it >= secant_from && !cholesky_step(nc, matrix, grad, dir)) {
                for (i = 0; i < nc; ++i) slope += 2.0 * grad[i] * dir[i];
                use_second = slope < 0.0;
            }
        }
        if (!use_second) {
            if (cholesky_step(nc, hess, grad, dir)) return STATUS_NOT_POSITIVE_DEFINITE;
            slope = 0.0;
            for (i = 0; i < nc; ++i) slope += 2.0 * grad[i] * dir[i];
        }
        step_norm = max_abs(nc, dir);
        *iterations = it;
        if (step_norm <= step_tol * (1.0 + max_abs(nc, u_out)) || -slope <= decrease_tol * (1.0 + cost)) {
            /* Converged (or at the round-off floor of the sensitivities, which for the unstable
               pendulum lies well above machine precision): the Armijo test is meaningless here,
               so take the full step. */
            for (i = 0; i < nc; ++i) u_out[i] += dir[i];
            info[INFO_LAST_STEP_NORM] = step_norm;
            return STATUS_CONVERGED;
        }
        /* Backtracking (Armijo) line search on the true cost.  Each trial is evaluated with the
           Gauss-Newton system (the same cost: the same z_k to the bit), so that the next
           iteration need not simulate the accepted point again: the full step is taken in most
           iterations, and a halved one in most of the rest. */
        have_system = 1;
        for (;;) {
            for (i = 0; i < nc; ++i) trial[i] = u_out[i] + alpha * dir[i];
            trial_cost = evaluate(pb, trial, 0, 0, hess_next, grad_next, 0);
            if (isfinite(trial_cost) && trial_cost <= cost + 1e-4 * alpha * slope) break;
            alpha *= 0.5;
            if (alpha < 1e-12) return STATUS_LINE_SEARCH_FAILED;
        }
        for (i = 0; i < nc; ++i) step[i] = trial[i] - u_out[i];
        memcpy(grad_old, grad, (size_t)nc * sizeof(double));
        have_step = 1;
        memcpy(u_out, trial, (size_t)nc * sizeof(double));
        info[INFO_LAST_STEP_NORM] = alpha * step_norm;
        /* Far from the upright the Gauss-Newton matrix of the unstable pendulum can be so badly
           conditioned that the cost stops falling at round-off before the step test is met. */
        if (cost - trial_cost <= STALL_ULPS * DBL_EPSILON * (1.0 + fabs(cost))) return STATUS_STALLED;
        cost = trial_cost;
    }
    return STATUS_MAX_ITERATIONS;
}

/* Multiple shooting: Gauss-Newton SQP on (U, s_1 .. s_np) with the continuity conditions
   s_{k+1} = F(s_k, u_k) as equality constraints, each QP condensed onto dU (N_c unknowns),
   and a backtracking line search on the exact L1 merit J + mu * sum |defects|.  Iterates may
   be off the dynamics, which keeps them away from the distant optima that a simulation of
   the unstable pendulum drags single shooting into. */
static int solve_multiple_shooting(Problem *pb, double *u_out, double *nodes, int max_iterations,
                                   double step_tol, double decrease_tol, double *work, double *info,
                                   int *iterations)
{
    const int np = pb->np, nc = pb->nc;
    const size_t node_size = (size_t)(np + 1) * NX;
    double *hess = work, *grad = hess + (size_t)nc * nc, *dir = grad + nc, *trial = dir + nc;
    double *node_step = pb->node_work, *trial_nodes = node_step + node_size;
    double mu = 0.0;
    int it, i, k, l;
    for (it = 1; it <= max_iterations; ++it) {
        double step_norm, state_slope = 0.0, slope, merit, alpha = 1.0, trial_merit, defect_l1;
        double cost = evaluate(pb, u_out, 0, nodes, hess, grad, 0);
        if (!isfinite(cost)) return STATUS_NONFINITE;
        defect_l1 = pb->defect_l1;
        info[INFO_DEFECT_MAX] = pb->defect_max;
        info[INFO_GRADIENT_NORM] = 2.0 * max_abs(nc, grad);
        if (cholesky_step(nc, hess, grad, dir)) return STATUS_NOT_POSITIVE_DEFINITE;
        memset(node_step, 0, NX * sizeof(double));
        for (k = 0; k < np; ++k) {  /* ds_{k+1} = A_k ds_k + B_k du_k + d_k */
            const int move = k < nc ? k : nc - 1;
            const double *a = pb->a_all + (size_t)k * NX * NX, *b = pb->b_all + (size_t)k * NX;
            const double *w = (k + 1 < np) ? pb->q : pb->p;
            for (i = 0; i < NX; ++i) {
                double acc = pb->d_all[(size_t)k * NX + i] + b[i] * dir[move];
                for (l = 0; l < NX; ++l) acc += a[i * NX + l] * node_step[(size_t)k * NX + l];
                node_step[(size_t)(k + 1) * NX + i] = acc;
                state_slope += 2.0 * w[i] * (nodes[(size_t)(k + 1) * NX + i] - pb->ref[(size_t)k * NX + i]) * acc;
            }
        }
        slope = state_slope + effort_slope(pb, u_out, dir);
        if (defect_l1 > 0.0 && 2.0 * fabs(slope) / defect_l1 > mu) mu = 2.0 * fabs(slope) / defect_l1;
        merit = cost + mu * defect_l1;
        slope -= mu * defect_l1;  /* the full step removes the linearised defects */
        step_norm = max_abs(nc, dir);
        *iterations = it;
        if (pb->defect_max <= step_tol * (1.0 + max_abs((int)node_size, nodes))
            && (step_norm <= step_tol * (1.0 + max_abs(nc, u_out)) || -slope <= decrease_tol * (1.0 + merit))) {
            for (i = 0; i < nc; ++i) u_out[i] += dir[i];
            for (i = 0; i < (int)node_size; ++i) nodes[i] += node_step[i];
            info[INFO_LAST_STEP_NORM] = step_norm;
            return STATUS_CONVERGED;
        }
        for (;;) {
            for (i = 0; i < nc; ++i) trial[i] = u_out[i] + alpha * dir[i];
            for (i = 0; i < (int)node_size; ++i) trial_nodes[i] = nodes[i] + alpha * node_step[i];
            trial_merit = evaluate(pb, trial, 0, trial_nodes, 0, 0, 0) + mu * pb->defect_l1;
            if (isfinite(trial_merit) && trial_merit <= merit + 1e-4 * alpha * slope) break;
            alpha *= 0.5;
            if (alpha < 1e-12) return STATUS_LINE_SEARCH_FAILED;
        }
        memcpy(u_out, trial, (size_t)nc * sizeof(double));
        memcpy(nodes, trial_nodes, node_size * sizeof(double));
        info[INFO_LAST_STEP_NORM] = alpha * step_norm;
        if (pb->defect_max <= step_tol * (1.0 + max_abs((int)node_size, nodes))
            && merit - trial_merit <= STALL_ULPS * DBL_EPSILON * (1.0 + fabs(merit)))
            return STATUS_STALLED;
    }
    return STATUS_MAX_ITERATIONS;
}

/* Solves the NMPC problem from u_init (robust != 0: from the cheaper of u_init and the
   linear-MPC solution).  Multiple shooting starts its nodes from nodes_init (when have_nodes
   and the shifted start is used; node 0 is replaced by z0) or else from a simulation of the
   start.  Converged when the largest Gauss-Newton step component is
   <= step_tol * (1 + the largest |move|), a relative test because the moves span 1e-3 .. 1e2 N,
   or when the decrease the Gauss-Newton model predicts is <= decrease_tol * (1 + cost); with
   multiple shooting the defects must also be <= step_tol * (1 + the largest |state|).
   The arguments are the fields of MjcsdNmpcArguments (MJCSD_NMPC_ARGUMENTS above), unpacked
   into locals of the same names.  Returns the status code (also in info). */
int mjcsd_nmpc_solve(const MjcsdNmpcArguments *args)
{
#define MJCSD_UNPACK(type, name) type name = args->name;
    MJCSD_NMPC_ARGUMENTS(MJCSD_UNPACK)
#undef MJCSD_UNPACK
    Problem pb;
    double *block, *work, *u_lin;
    double cost, zero_state[NX] = {0.0, 0.0, 0.0, 0.0};
    const size_t node_size = (size_t)(np + 1) * NX;
    int status, iterations = 0, i, start_system;
    const double started = monotonic_seconds();

    memset(&pb, 0, sizeof pb);
    pb.np = np; pb.nc = nc; pb.substeps = substeps; pb.dt = dt;
    pb.first_move_penalised = first_move_penalised;
    cartpole_model(params, &pb.model); pb.q = q; pb.p = p; pb.r = r; pb.s = s;
    pb.z0 = z0; pb.u_prev = u_prev; pb.ref = ref;
    for (i = 0; i < INFO_SIZE; ++i) info[i] = 0.0;
    info[INFO_COST_LINEAR_START] = NAN;

    {   /* One block for every work array, carved in this order. */
        const size_t sizes[] = {
            (size_t)nc * nc + 3 * (size_t)nc,            /* work: hess, grad, dir, trial */
            (size_t)nc,                                  /* u_lin */
            (size_t)np * NX * NX, (size_t)np * NX,       /* a_all, b_all */
            (size_t)np * NX, 2 * node_size,              /* d_all, node_work */
            2 * (size_t)nc * nc + 5 * (size_t)nc,        /* secant_work */
            (size_t)nc * nc + (size_t)nc,                /* next_system */
            (size_t)np * NX, node_size,                  /* we_all, held_all */
            (size_t)nc * nc * NX,                        /* early_all */
        };
        double **parts[] = {&work, &u_lin, &pb.a_all, &pb.b_all, &pb.d_all, &pb.node_work, &pb.secant_work,
                            &pb.next_system, &pb.we_all, &pb.held_all, &pb.early_all};
        size_t total = 0, n_parts = sizeof sizes / sizeof sizes[0], part;
        for (part = 0; part < n_parts; ++part) total += sizes[part];
        block = (double *)malloc(sizeof(double) * total);
        if (!block) { info[INFO_STATUS] = STATUS_OUT_OF_MEMORY; return STATUS_OUT_OF_MEMORY; }
        for (total = 0, part = 0; part < n_parts; ++part) { *parts[part] = block + total; total += sizes[part]; }
    }

    memcpy(u_out, u_init, (size_t)nc * sizeof(double));
    /* Single shooting from the given start: the start's Gauss-Newton system is formed with its
       cost (the same cost: a point's cost does not depend on whether its Jacobians are formed),
       so that the first iteration need not simulate the start again. */
    start_system = !robust && !multiple_shooting;
    cost = evaluate(&pb, u_out, 0, 0, start_system ? pb.next_system : 0,
                    start_system ? pb.next_system + (size_t)nc * nc : 0, 0);
    info[INFO_COST_SHIFTED_START] = cost;
    if (robust) {
        /* Linear MPC about the upright: the cost is quadratic in U, so one Gauss-Newton step
           from U = 0 is its exact minimiser. */
        double *hess = work, *grad = hess + (size_t)nc * nc, *zeros = grad + nc;
        model_step(&pb, zero_state, 0.0, pb.lin_c, pb.lin_a, pb.lin_b);
        memset(zeros, 0, (size_t)nc * sizeof(double));
        evaluate(&pb, zeros, 1, 0, hess, grad, 0);
        if (cholesky_step(nc, hess, grad, u_lin)) { status = STATUS_NOT_POSITIVE_DEFINITE; goto done; }
        info[INFO_COST_LINEAR_START] = evaluate(&pb, u_lin, 0, 0, 0, 0, 0);
        if (info[INFO_COST_LINEAR_START] < cost || !isfinite(cost)) {
            memcpy(u_out, u_lin, (size_t)nc * sizeof(double));
            info[INFO_START_LINEAR] = 1.0;
        }
    }
    if (multiple_shooting) {
        if (have_nodes && info[INFO_START_LINEAR] == 0.0) {
            memcpy(nodes_out, nodes_init, node_size * sizeof(double));
            memcpy(nodes_out, z0, NX * sizeof(double));
        } else {
            evaluate(&pb, u_out, 0, 0, 0, 0, nodes_out);
        }
        status = solve_multiple_shooting(&pb, u_out, nodes_out, max_iterations, step_tol,
                                         decrease_tol, work, info, &iterations);
    } else {
        /* The start's cost, as evaluated above (the shifted start's or the linear one's). */
        const double start_cost = info[INFO_START_LINEAR] != 0.0 ? info[INFO_COST_LINEAR_START] : cost;
        status = solve_single_shooting(&pb, u_out, start_cost, start_system, secant_from, max_iterations,
                                       step_tol, decrease_tol, work, info, &iterations);
    }

done:
    info[INFO_COST] = evaluate(&pb, u_out, 0, 0, 0, 0, states_out);
    if (!multiple_shooting || status == STATUS_NONFINITE || status == STATUS_NOT_POSITIVE_DEFINITE)
        memcpy(nodes_out, states_out, node_size * sizeof(double));
    info[INFO_ITERATIONS] = iterations;
    info[INFO_CONVERGED] = (status == STATUS_CONVERGED || status == STATUS_STALLED) ? 1.0 : 0.0;
    info[INFO_STATUS] = status;
    free(block);
    info[INFO_SOLVE_TIME] = monotonic_seconds() - started;
    return status;
}
