/* mjcsd cart-pole NMPC: the prediction model, written out by hand (compiled in front of
   nmpc_driver.c by mjcsd/control/_nmpc_build.py).

   One controller sample is `substeps` classical RK4 steps of the paper's cart-pole (Section III-A,
   eq. cartpole with the destabilising amplifier d), the force held, with the forward
   sensitivities of the sample's end state to the start state and the force.  The equations are
   those of `_nmpc_build.cartpole_dynamics`, the CasADi expression that the IPOPT reference solves
   and that tests/test_nmpc.py differentiates to check this file (z_next, A and B against CasADi's
   automatic differentiation, to round-off).

   Why by hand and not generated: an iteration of the solver is mostly these steps (80 a horizon).
   CasADi's derivative of each quotient N / det is its own division, and CasADi folds a product
   with 1 / det back into a quotient, so its step with Jacobians took 50 divisions and 709
   operations.  Here each RK4 stage takes one reciprocal of the mass matrix's determinant, uses
   the structure of the sensitivities (the cart position enters no right-hand side, so A's first
   column is e_0 exactly; the rows of x and theta are the velocities' rows), and carries the
   sensitivities through the substeps instead of composing 4 x 4 products.

   With sensitivities or without, the state is computed by the same statements, so a point's
   cost does not depend on whether its Gauss-Newton system is formed (the line search relies on
   it); the build turns floating-point contraction off so that no compiler fuses the two paths'
   products differently. */

#include <math.h>

#define NX 4

/* The parameters' combinations that the right-hand side uses, formed once a solve. */
typedef struct {
    double translational;   /* M + m */
    double rotational;      /* I + m l^2 */
    double mass_product;    /* (M + m) (I + m l^2) */
    double arm;             /* m l */
    double gravity_torque;  /* m l g d */
    double cart_friction;   /* b */
    double pole_damping;    /* c */
} CartPoleModel;

/* `params` in the order of _nmpc_build.PARAMETER_NAMES: cart mass, pole mass, pole length,
   pole inertia, pole damping, cart friction, gravity, destabilising amplifier. */
static void cartpole_model(const double *params, CartPoleModel *model)
{
    const double cart_mass = params[0], pole_mass = params[1], length = params[2], inertia = params[3];
    model->translational = cart_mass + pole_mass;
    model->rotational = inertia + pole_mass * length * length;
    model->mass_product = model->translational * model->rotational;
    model->arm = pole_mass * length;
    model->gravity_torque = model->arm * params[6] * params[7];
    model->cart_friction = params[5];
    model->pole_damping = params[4];
}

/* The accelerations at (xdot, theta, thetadot, u):
     (M+m) xdd + m l cos(th) thdd = u - b xd + m l sin(th) thd^2
     m l cos(th) xdd + (I + m l^2) thdd = -c thd + m l g d sin(th)
   solved by Cramer's rule, given s = sin(th) and c = cos(th).  With `px` and `pt` (not 0): their
   partial derivatives with respect to (xdot, theta, thetadot, u).
   d(N / det) = (dN - (N / det) d det) / det. */
static inline __attribute__((always_inline)) void accelerations(
    const CartPoleModel *m, double xd, double s, double c, double thd, double u, double *xdd, double *thdd,
    double *px, double *pt)
{
    const double coupling = m->arm * c;
    const double rhs_cart = (u - m->cart_friction * xd) + m->arm * s * (thd * thd);
    const double rhs_pole = m->gravity_torque * s - m->pole_damping * thd;
    const double inverse = 1.0 / (m->mass_product - coupling * coupling);
    const double a_cart = (m->rotational * rhs_cart - coupling * rhs_pole) * inverse;
    const double a_pole = (m->translational * rhs_pole - coupling * rhs_cart) * inverse;
    *xdd = a_cart;
    *thdd = a_pole;
    if (px) {
        const double d_coupling = -m->arm * s;                  /* d coupling / d th */
        const double cart_th = coupling * (thd * thd);          /* d rhs_cart / d th */
        const double cart_thd = 2.0 * m->arm * s * thd;         /* d rhs_cart / d thd */
        const double pole_th = m->gravity_torque * c;           /* d rhs_pole / d th */
        const double det_th = -2.0 * coupling * d_coupling;     /* d det / d th */
        px[0] = -(m->rotational * m->cart_friction) * inverse;
        px[1] = (m->rotational * cart_th - d_coupling * rhs_pole - coupling * pole_th - a_cart * det_th) * inverse;
        px[2] = (m->rotational * cart_thd + coupling * m->pole_damping) * inverse;
        px[3] = m->rotational * inverse;
        pt[0] = (coupling * m->cart_friction) * inverse;
        pt[1] = (m->translational * pole_th - d_coupling * rhs_cart - coupling * cart_th - a_pole * det_th) * inverse;
        pt[2] = (-(m->translational * m->pole_damping) - coupling * cart_thd) * inverse;
        pt[3] = -coupling * inverse;
    }
}

/* sin and cos of th + delta from those of th, for |delta| <= 1/16 (otherwise 0: not done):
   the angle-addition formulas with the Taylor series of sin delta to delta^9 and of cos delta to
   delta^8 (truncated below 3e-19).  A RK4 stage's angle is the step's plus delta = step *
   thetadot of the previous stage, which is small unless the pole spins (|thetadot| > 6 rad/s at
   h = 10 ms), so three of the step's four stages take a polynomial instead of a libm call, which
   the model's time was mostly made of.  Within 3 units in the last place of the larger of
   |sin th| and |delta|, and so more accurate than libm's sine of the rounded stage angle, whose
   rounding alone costs up to half a unit of th (tests/test_nmpc.py). */
static inline __attribute__((always_inline)) int sin_cos_shifted(double s0, double c0, double delta,
                                                                 double *s, double *c)
{
    double d2, sin_d, cos_d;
    if (!(fabs(delta) <= 0.0625)) return 0;
    d2 = delta * delta;
    sin_d = delta + delta * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 + d2 * (1.0 / 362880.0))));
    cos_d = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
    *s = s0 * cos_d + c0 * sin_d;
    *c = c0 * cos_d - s0 * sin_d;
    return 1;
}

/* A row of the sensitivities: d z_i / d(xdot, theta, thetadot, u).  GCC's vector extension:
   each operation acts on the four lanes alike (two SSE2 instructions on x86-64), with the same
   rounding as the scalar operations it stands for. */
typedef double Row4 __attribute__((vector_size(4 * sizeof(double))));
_Static_assert(NX == 4, "a Row4 is one row of the NX states' sensitivities, and G's rows in the driver");

/* For the tests: `sin_cos_shifted` at n pairs (theta, delta); done[i] = 0 where it declined. */
void mjcsd_nmpc_sin_cos_shifted(int n, const double *theta, const double *delta, double *s, double *c, int *done)
{
    int i;
    for (i = 0; i < n; ++i) done[i] = sin_cos_shifted(sin(theta[i]), cos(theta[i]), delta[i], &s[i], &c[i]);
}

/* One RK4 stage at the stage state zs = z + step * k_prev (the first stage: zs = z, step = 0
   and no k_prev): its slope k.  s0 and c0 are the sine and cosine of z's angle (the step's).
   With `d` (not 0, the sensitivities of z, NX rows): `dk` receives the slope's sensitivities,
   the stage state's being d + step * dk_prev (rows of xdot, theta, thetadot: x enters nowhere). */
static inline __attribute__((always_inline)) void rk4_stage(
    const CartPoleModel *m, const double *z, double s0, double c0, double u, double step, const double *k_prev,
    double *k, const Row4 *d, const Row4 *dk_prev, Row4 *dk)
{
    double zs[NX], px[4], pt[4], s = s0, c = c0;
    int i;
    if (k_prev) {
        for (i = 0; i < NX; ++i) zs[i] = z[i] + step * k_prev[i];
        if (!sin_cos_shifted(s0, c0, step * k_prev[2], &s, &c)) {
            s = sin(zs[2]);
            c = cos(zs[2]);
        }
    } else {
        for (i = 0; i < NX; ++i) zs[i] = z[i];
    }
    k[0] = zs[1];
    k[2] = zs[3];
    accelerations(m, zs[1], s, c, zs[3], u, &k[1], &k[3], d ? px : 0, d ? pt : 0);
    if (d) {
        const Row4 v = dk_prev ? d[1] + step * dk_prev[1] : d[1];
        const Row4 th = dk_prev ? d[2] + step * dk_prev[2] : d[2];
        const Row4 w = dk_prev ? d[3] + step * dk_prev[3] : d[3];
        dk[0] = v;
        dk[1] = (px[0] * v + px[1] * th) + px[2] * w;
        dk[2] = w;
        dk[3] = (pt[0] * v + pt[1] * th) + pt[2] * w;
        dk[1][3] += px[3];
        dk[3][3] += pt[3];
    }
}

/* One RK4 step of length h from z (overwritten by the end state).  With `d` (not 0): d holds
   the sensitivities of z to the sample's start (xdot, theta, thetadot) and to u, NX rows (row i:
   d z_i / d(xdot, theta, thetadot, u); the sensitivity to x is e_0 throughout), and is carried
   through the step.  The state's statements are the same with d or without. */
static inline __attribute__((always_inline)) void rk4_step(
    const CartPoleModel *m, double *z, double u, double h, Row4 *d)
{
    const double half = 0.5 * h, sixth = h / 6.0;
    double k1[NX], k2[NX], k3[NX], k4[NX], s0, c0;
    Row4 dk1[NX], dk2[NX], dk3[NX], dk4[NX];
    int i;
    s0 = sin(z[2]);  /* GCC makes the pair one sincos call where libm has it */
    c0 = cos(z[2]);
    rk4_stage(m, z, s0, c0, u, 0.0, 0, k1, d, 0, dk1);
    rk4_stage(m, z, s0, c0, u, half, k1, k2, d, dk1, dk2);
    rk4_stage(m, z, s0, c0, u, half, k2, k3, d, dk2, dk3);
    rk4_stage(m, z, s0, c0, u, h, k3, k4, d, dk3, dk4);
    for (i = 0; i < NX; ++i) z[i] = z[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (d)
        for (i = 0; i < NX; ++i) d[i] += sixth * (dk1[i] + 2.0 * dk2[i] + 2.0 * dk3[i] + dk4[i]);
}

/* One controller sample: `substeps` RK4 steps of dt / substeps from z to z_next, with (a not 0)
   the Jacobians a = d z_next / d z (row-major NX x NX) and b = d z_next / d u. */
static inline __attribute__((always_inline)) void cartpole_sample(
    const CartPoleModel *m, const double *z, double u, double dt, int substeps, double *z_next,
    double *a, double *b)
{
    const double h = dt / substeps;
    double zs[NX];
    Row4 d[NX] = {{0.0, 0.0, 0.0, 0.0}, {1.0, 0.0, 0.0, 0.0}, {0.0, 1.0, 0.0, 0.0}, {0.0, 0.0, 1.0, 0.0}};
    int i, sub;
    for (i = 0; i < NX; ++i) zs[i] = z[i];
    for (sub = 0; sub < substeps; ++sub) rk4_step(m, zs, u, h, a ? d : 0);
    for (i = 0; i < NX; ++i) z_next[i] = zs[i];
    if (a) {
        for (i = 0; i < NX; ++i) {
            a[i * NX + 0] = i == 0 ? 1.0 : 0.0;
            a[i * NX + 1] = d[i][0];
            a[i * NX + 2] = d[i][1];
            a[i * NX + 3] = d[i][2];
            b[i] = d[i][3];
        }
    }
}

/* The model for tests and tools: one sample from z with the parameters `params`; a and b may be
   0 (no Jacobians). */
void mjcsd_nmpc_model_sample(const double *params, const double *z, double u, double dt, int substeps,
                             double *z_next, double *a, double *b)
{
    CartPoleModel model;
    cartpole_model(params, &model);
    if (a && b) cartpole_sample(&model, z, u, dt, substeps, z_next, a, b);
    else cartpole_sample(&model, z, u, dt, substeps, z_next, 0, 0);
}
