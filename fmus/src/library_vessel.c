/* The library vessels' hull model and its fixed-step RK4 integrator (see library_vessel.h).
 *
 * The equations are those of cosim/vessel/library/vessel.py; the tests check the FMUs against an
 * independent implementation of each vessel's published equations (cosim/vessel/library/reference.py). */
#include <math.h>
#include <string.h>
#include "fmu_model.h"   /* library_vessel.h, and the integrator both models share */

/* inverse of a 3x3 matrix (adjugate / det); det is nonzero (vessel_check_params) */
static void inverse3(const double *a, double *inv)
{
    double det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
               + a[2] * (a[3] * a[7] - a[4] * a[6]);
    inv[0] = (a[4] * a[8] - a[5] * a[7]) / det;
    inv[1] = (a[2] * a[7] - a[1] * a[8]) / det;
    inv[2] = (a[1] * a[5] - a[2] * a[4]) / det;
    inv[3] = (a[5] * a[6] - a[3] * a[8]) / det;
    inv[4] = (a[0] * a[8] - a[2] * a[6]) / det;
    inv[5] = (a[2] * a[3] - a[0] * a[5]) / det;
    inv[6] = (a[3] * a[7] - a[4] * a[6]) / det;
    inv[7] = (a[1] * a[6] - a[0] * a[7]) / det;
    inv[8] = (a[0] * a[4] - a[1] * a[3]) / det;
}

void vessel_init_states(VesselModel *M)
{
    const VesselParams *p = &M->p;
    int i;
    M->x[0] = p->u0; M->x[1] = p->v0; M->x[2] = p->r0;
    M->x[3] = p->x0; M->x[4] = p->y0; M->x[5] = p->psi0;
    for (i = 6; i < VESSEL_NX; i++) M->x[i] = 0.0;   /* thrusters start at rest */
    M->meas[0] = p->x0; M->meas[1] = p->y0; M->meas[2] = p->psi0;
    M->zeta = 0.0;
    inverse3(p->M, M->Minv);
    for (i = 0; i < LIB_NTHR; i++) {
        /* column [cos a, sin a, x sin a - y cos a]: the force and moment of one newton of thrust */
        double c = cos(p->thr[i].alpha), s = sin(p->thr[i].alpha);
        M->B[i][0] = c;
        M->B[i][1] = s;
        M->B[i][2] = p->thr[i].x * s - p->thr[i].y * c;
    }
}

const char *vessel_check_params(const VesselModel *M)
{
    const VesselParams *p = &M->p;
    const double *a = p->M;
    double s01, s12, s02;
    int i;
#define CHECK_FINITE(vr_, name_, field_, start_) \
    if (!isfinite(M->field_)) return "parameter " name_ " is not finite";
    VESSEL_PARAM_FLOAT64(CHECK_FINITE)
#undef CHECK_FINITE
    /* M positive definite: the leading principal minors of its symmetric part */
    s01 = 0.5 * (a[1] + a[3]); s12 = 0.5 * (a[5] + a[7]); s02 = 0.5 * (a[2] + a[6]);
    if (!(a[0] > 0 && a[0] * a[4] - s01 * s01 > 0
          && a[0] * (a[4] * a[8] - s12 * s12) - s01 * (s01 * a[8] - s12 * s02)
             + s02 * (s01 * s12 - a[4] * s02) > 0))
        return "the mass matrix M (M_11..M_33) is not positive definite";
    if (p->coriolis != 0 && p->coriolis != 1) return "coriolis must be 0 or 1";
    if (p->munk != 0 && p->munk != 1) return "munk must be 0 or 1";
    if (p->coriolis && (p->MA[1] != 0.0 || p->MA[2] != 0.0 || p->MA[3] != 0.0 || p->MA[6] != 0.0))
        return "C_A of this model has surge decoupled from sway and yaw: MA_12, MA_13, MA_21, MA_31 must be 0";
    if (p->cf_strips > 0 && !(p->cf_L > 0 && p->cf_T >= 0 && p->cf_Cd >= 0 && p->cf_rho > 0))
        return "cross-flow drag: cf_L must be positive, cf_T, cf_Cd non-negative, cf_rho positive";
    for (i = 0; i < LIB_NTHR; i++) {
        const LibThruster *t = &p->thr[i];
        if (!(t->n_min <= 0.0 && t->n_max >= 0.0)) return "a thruster's rpm limits must satisfy n_min <= 0 <= n_max";
        if (!(t->k_fwd >= 0.0 && t->k_rev >= 0.0)) return "thrust coefficients k_fwd, k_rev must be non-negative";
        if (!(t->T_n >= 0.0)) return "a thruster's time constant T_n must be non-negative (0: no dynamics)";
    }
    return sea_check(&M->sea);
}

void vessel_initialize(VesselModel *M)
{
    vessel_init_states(M);
    sea_init(&M->sea, &M->p.hull, &M->ss);
    /* the sensors' first sample, at the start time (a step of length zero) */
    sea_step_end(&M->sea, &M->ss, M->time, 0.0, M->x + 3, M->meas);
    /* the elevation at the vessel: summed once here, then from the sea's step window */
    M->zeta = sea_elevation(&M->sea, &M->ss, M->time, M->x[3], M->x[4]);
}

#if LIB_THRUSTER_DRIVEN
static double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* thrust k n|n| with the coefficient of the shaft's direction of turn */
static double thrust_of(const LibThruster *t, double n)
{
    return (n >= 0.0 ? t->k_fwd : t->k_rev) * n * fabs(n);
}
#endif

/* x_dot at time t (in the current communication step, whose sea_step_begin has been called) */
static void rhs(const VesselModel *M, double t, const double *x, double *dx)
{
    const VesselParams *p = &M->p;
    const VesselInputs *in = &M->in;
    const double *nu = x, *eta = x + 3;
    double psi = x[5], force[3], env[3], nu_c[3], nu_r[3], n[3], b[3];
    int i;

#if LIB_THRUSTER_DRIVEN
    force[0] = force[1] = force[2] = 0.0;
    for (i = 0; i < LIB_NTHR; i++) {
        const LibThruster *th = &p->thr[i];
        double T = thrust_of(th, x[6 + i]);
        force[0] += T * M->B[i][0];
        force[1] += T * M->B[i][1];
        force[2] += T * M->B[i][2];
        /* no dynamics: the step began with the shaft at its limited command (vessel_step) */
        dx[6 + i] = th->T_n > 0.0 ? (clip(in->n[i], th->n_min, th->n_max) - x[6 + i]) / th->T_n : 0.0;
    }
#else
    force[0] = in->tau_X;
    force[1] = in->tau_Y;
    force[2] = in->tau_N;
#endif
    force[0] += in->tau_ext_X + p->M[0] * in->a_ext_u + p->M[1] * in->a_ext_v + p->M[2] * in->a_ext_r;
    force[1] += in->tau_ext_Y + p->M[3] * in->a_ext_u + p->M[4] * in->a_ext_v + p->M[5] * in->a_ext_r;
    force[2] += in->tau_ext_N + p->M[6] * in->a_ext_u + p->M[7] * in->a_ext_v + p->M[8] * in->a_ext_r;
    sea_loads(&M->sea, &p->hull, &M->ss, t, eta, nu, env);
    for (i = 0; i < 3; i++) force[i] += env[i];

    /* the current (constant in NED): relative velocity and nu_c_dot = [r v_c, -r u_c, 0] */
    sea_current_body(&M->sea, psi, nu_c);
    for (i = 0; i < 3; i++) nu_r[i] = nu[i] - nu_c[i];
    {
        double cd0 = nu[2] * nu_c[1], cd1 = -nu[2] * nu_c[0];
        for (i = 0; i < 3; i++)
            n[i] = p->D[3 * i] * nu_r[0] + p->D[3 * i + 1] * nu_r[1] + p->D[3 * i + 2] * nu_r[2]
                 - (p->MA[3 * i] * cd0 + p->MA[3 * i + 1] * cd1);
    }
    if (p->coriolis) {
        /* C_RB(nu) nu (y_g = 0) and C_A(nu_r) nu_r (surge decoupled; Fossen 2021, eq. 6.43, 6.51) */
        double u = nu[0], v = nu[1], r = nu[2], ur = nu_r[0], vr = nu_r[1], rr = nu_r[2];
        double a11 = p->MA[0], a22 = p->MA[4], a23 = 0.5 * (p->MA[5] + p->MA[7]);
        double sway = a22 * vr + a23 * rr;
        n[0] += -p->m * r * (v + p->x_g * r) - sway * rr;
        n[1] += p->m * u * r + a11 * ur * rr;
        n[2] += p->m * p->x_g * u * r;
        if (p->munk) n[2] += sway * ur - a11 * ur * vr;
    }
    n[2] -= p->N_rr * fabs(nu_r[2]) * nu_r[2];
    if (p->cf_strips > 0) {
        /* cross-flow drag over the stations -L/2 + i dx, i = 0..n (crossFlowDrag's summation) */
        double dx_s = p->cf_L / p->cf_strips, k = 0.5 * p->cf_rho * p->cf_T * p->cf_Cd * dx_s;
        double Yh = 0.0, Nh = 0.0;
        for (i = 0; i <= p->cf_strips; i++) {
            double xs = -0.5 * p->cf_L + i * dx_s, w = nu_r[1] + xs * nu_r[2], q = fabs(w) * w;
            Yh -= k * q;
            Nh -= k * xs * q;
        }
        n[1] -= Yh;
        n[2] -= Nh;
    }
    for (i = 0; i < 3; i++) b[i] = force[i] - n[i];
    for (i = 0; i < 3; i++) dx[i] = M->Minv[3 * i] * b[0] + M->Minv[3 * i + 1] * b[1] + M->Minv[3 * i + 2] * b[2];
    dx[3] = cos(psi) * nu[0] - sin(psi) * nu[1];
    dx[4] = sin(psi) * nu[0] + cos(psi) * nu[1];
    dx[5] = nu[2];
}

void vessel_model_derivatives(const VesselModel *M, double *dx) { rhs(M, M->time, M->x, dx); }

void vessel_state_nominals(double *x)
{
    int i;
    for (i = 0; i < 6; i++) x[i] = 1.0;
    for (i = 6; i < VESSEL_NX; i++) x[i] = 100.0;   /* rpm */
}

void vessel_aux(const VesselModel *M, VesselAux *A)
{
    int i;
    A->tau_del[0] = A->tau_del[1] = A->tau_del[2] = 0.0;
#if LIB_THRUSTER_DRIVEN
    for (i = 0; i < LIB_NTHR; i++) {
        A->T[i] = thrust_of(&M->p.thr[i], M->x[6 + i]);
        A->tau_del[0] += A->T[i] * M->B[i][0];
        A->tau_del[1] += A->T[i] * M->B[i][1];
        A->tau_del[2] += A->T[i] * M->B[i][2];
    }
#else
    A->T[0] = 0.0;
#endif
    for (i = 0; i < 3; i++) A->meas[i] = M->meas[i];
    A->zeta = M->zeta;
}

/* One classical RK4 step of length hs from (t, x), in place. */
#if LIB_THRUSTER_DRIVEN
/* Instants in (0, hs) where a shaft speed crosses zero, the kink of k n|n| (and of the switch from
 * k_fwd to k_rev). With the command c held, n(t) = c + (n0 - c) exp(-t / T_n) exactly, so the
 * instants are known in closed form; RK4 across a kink would drop to second order, so the sub-step
 * is split there instead (as the paper vessel's F3). The limits act on the held command and make no
 * kink. Returns the count, times sorted ascending. */
static int thrust_kinks(const VesselModel *M, const double *x, double hs, double *tk)
{
    int i, n = 0;
    for (i = 0; i < LIB_NTHR; i++) {
        const LibThruster *th = &M->p.thr[i];
        double c, a, ratio;
        if (!(th->T_n > 0.0)) continue;
        c = clip(M->in.n[i], th->n_min, th->n_max);
        a = x[6 + i] - c;
        if (a == 0.0) continue;
        ratio = -c / a;
        if (ratio > 0.0 && ratio < 1.0) {
            double t = -th->T_n * log(ratio);
            if (t > 1e-9 * hs && t < hs * (1.0 - 1e-9)) tk[n++] = t;
        }
    }
    vessel_sort_times(tk, n);
    return n;
}
#endif

int vessel_step(VesselModel *M, double h)
{
    double x[VESSEL_NX], t0 = M->time;
    int s, i, n = M->p.substeps;
    double hs = h / n;

    memcpy(x, M->x, sizeof(x));
    sea_step_begin(&M->sea, &M->p.hull, &M->ss, t0, h, x + 3);
#if LIB_THRUSTER_DRIVEN
    for (i = 0; i < LIB_NTHR; i++)   /* no dynamics: the shaft is at the limited command at once */
        if (!(M->p.thr[i].T_n > 0.0))
            x[6 + i] = clip(M->in.n[i], M->p.thr[i].n_min, M->p.thr[i].n_max);
#endif
    for (s = 0; s < n; s++) {
        double ts = t0 + s * hs;
#if LIB_THRUSTER_DRIVEN
        double tk[LIB_NTHR_ALLOC], t = 0.0;
        int nk = thrust_kinks(M, x, hs, tk), j;
        for (j = 0; j < nk; j++) {
            vessel_rk4(rhs, M, ts + t, x, tk[j] - t);
            t = tk[j];
        }
        vessel_rk4(rhs, M, ts + t, x, hs - t);
#else
        vessel_rk4(rhs, M, ts, x, hs);
#endif
    }
    for (i = 0; i < VESSEL_NX; i++)
        if (!isfinite(x[i])) return 1 + i;   /* leave the states untouched so the caller may retry */
    memcpy(M->x, x, sizeof(x));
    M->time = t0 + h;
    sea_step_end(&M->sea, &M->ss, M->time, h, M->x + 3, M->meas);
    M->zeta = sea_elevation_at_vessel(&M->ss, M->time);
    return 0;
}
