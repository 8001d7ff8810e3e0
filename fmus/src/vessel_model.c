/* The vessel ODE of docs/model.md and its fixed-step RK4 integrator (see vessel_model.h).
 * Every line mirrors cosim/vessel/model.py so that the FMUs and the reference model cannot drift. */
#include <math.h>
#include <string.h>
#include "fmu_model.h"   /* vessel_model.h, and the integrator both models share */

void vessel_init_states(VesselModel *M)
{
    const VesselParams *p = &M->p;
    M->x[0] = p->u0; M->x[1] = p->v0; M->x[2] = p->r0;
    M->x[3] = p->x0; M->x[4] = p->y0; M->x[5] = p->psi0;
#if VESSEL_FIDELITY == VESSEL_ACTUATED
    M->x[6] = M->x[7] = M->x[8] = 0.0;   /* thrusters start at rest */
#endif
}

#if VESSEL_FIDELITY == VESSEL_MATRIX
/* det and inverse (adjugate / det) of a 3x3 matrix stored row by row */
static double matrix_det(const double *a)
{
    return a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
         + a[2] * (a[3] * a[7] - a[4] * a[6]);
}

static void matrix_inverse(const double *a, double det, double *inv)
{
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
#endif

const char *vessel_check_params(const VesselModel *M)
{
    const VesselParams *p = &M->p;
    if (p->substeps < 1) return "substeps must be >= 1";
#define CHECK_FINITE(vr_, name_, field_, start_) \
    if (!isfinite(M->field_)) return "parameter " name_ " is not finite";
    VESSEL_PARAM_FLOAT64(CHECK_FINITE)
#undef CHECK_FINITE
    {
        /* M = M_RB + M_A (or diag(m, m, I_z) for F0) must be invertible and positive definite */
#if VESSEL_FIDELITY == VESSEL_NOMINAL
        if (!(p->m > 0 && p->I_z > 0)) return "m and I_z must be positive";
#elif VESSEL_FIDELITY == VESSEL_MATRIX
        /* any invertible M (an identified one need not be symmetric); a condition number
         * (infinity norm) above 1e12 leaves too few digits in M^-1 */
        const double *a = p->Mmat;
        double det = matrix_det(a), inv[9], na = 0.0, ni = 0.0;
        int i;
        if (!(det != 0.0)) return "the mass matrix M (M_11..M_33) is singular";
        matrix_inverse(a, det, inv);
        for (i = 0; i < 3; i++) {
            double ra = fabs(a[3 * i]) + fabs(a[3 * i + 1]) + fabs(a[3 * i + 2]);
            double ri = fabs(inv[3 * i]) + fabs(inv[3 * i + 1]) + fabs(inv[3 * i + 2]);
            na = ra > na ? ra : na;
            ni = ri > ni ? ri : ni;
        }
        if (!(na * ni < 1e12)) return "the mass matrix M (M_11..M_33) is singular (condition number above 1e12)";
#else
        double m11 = p->m - p->X_udot, m22 = p->m - p->Y_vdot, m33 = p->I_z - p->N_rdot;
        double m23 = p->m * p->x_g - p->Y_rdot, m32 = p->m * p->x_g - p->N_vdot;
        if (!(m11 > 0 && m22 > 0 && m22 * m33 - m23 * m32 > 0))
            return "the mass matrix M = M_RB + M_A is not positive definite";
#endif
    }
#if VESSEL_FIDELITY == VESSEL_ACTUATED
    if (!(p->T_motor > 0)) return "T_motor must be positive";
    if (!(p->n_max >= 0 && p->T_max_stern >= 0 && p->T_max_bow >= 0))
        return "n_max, T_max_stern and T_max_bow must be non-negative";
#endif
    return 0;
}

#if VESSEL_FIDELITY == VESSEL_ACTUATED
static double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* tau = B_thr [T_port T_stbd T_bow]: port at -y_stern, starboard at +y_stern, bow tunnel at x_bow */
static void thruster_force(const VesselParams *p, const double T[3], double force[3])
{
    force[0] = T[0] + T[1];
    force[1] = T[2];
    force[2] = p->y_stern * (T[0] - T[1]) + p->x_bow * T[2];
}
#endif

/* Solve M nu_dot = b for the plant's own M (block structure: surge decoupled). */
static void solve_M(const VesselParams *p, const double b[3], double nud[3])
{
#if VESSEL_FIDELITY == VESSEL_MATRIX
    /* Gaussian elimination with partial pivoting (M was checked to be well conditioned) */
    double a[3][4];
    int i, j, k;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) a[i][j] = p->Mmat[3 * i + j];
        a[i][3] = b[i];
    }
    for (k = 0; k < 3; k++) {
        int piv = k;
        for (i = k + 1; i < 3; i++) if (fabs(a[i][k]) > fabs(a[piv][k])) piv = i;
        if (piv != k) for (j = 0; j < 4; j++) { double t = a[k][j]; a[k][j] = a[piv][j]; a[piv][j] = t; }
        for (i = k + 1; i < 3; i++) {
            double f = a[i][k] / a[k][k];
            for (j = k; j < 4; j++) a[i][j] -= f * a[k][j];
        }
    }
    for (i = 2; i >= 0; i--) {
        double sum = a[i][3];
        for (j = i + 1; j < 3; j++) sum -= a[i][j] * nud[j];
        nud[i] = sum / a[i][i];
    }
#elif VESSEL_FIDELITY == VESSEL_NOMINAL
    nud[0] = b[0] / p->m;
    nud[1] = b[1] / p->m;
    nud[2] = b[2] / p->I_z;
#else
    double m11 = p->m - p->X_udot;
    double m22 = p->m - p->Y_vdot, m23 = p->m * p->x_g - p->Y_rdot;
    double m32 = p->m * p->x_g - p->N_vdot, m33 = p->I_z - p->N_rdot;
    double det = m22 * m33 - m23 * m32;
    nud[0] = b[0] / m11;
    nud[1] = (m33 * b[1] - m23 * b[2]) / det;
    nud[2] = (m22 * b[2] - m32 * b[1]) / det;
#endif
}

/* M a for the plant's own M (a_ext is applied as M a_ext, docs/scenarios.md). */
static void mul_M(const VesselParams *p, const double a[3], double f[3])
{
#if VESSEL_FIDELITY == VESSEL_MATRIX
    int i;
    for (i = 0; i < 3; i++)
        f[i] = p->Mmat[3 * i] * a[0] + p->Mmat[3 * i + 1] * a[1] + p->Mmat[3 * i + 2] * a[2];
#elif VESSEL_FIDELITY == VESSEL_NOMINAL
    f[0] = p->m * a[0];
    f[1] = p->m * a[1];
    f[2] = p->I_z * a[2];
#else
    f[0] = (p->m - p->X_udot) * a[0];
    f[1] = (p->m - p->Y_vdot) * a[1] + (p->m * p->x_g - p->Y_rdot) * a[2];
    f[2] = (p->m * p->x_g - p->N_vdot) * a[1] + (p->I_z - p->N_rdot) * a[2];
#endif
}

#if VESSEL_FIDELITY >= VESSEL_NONLINEAR
/* C_A(w) w + (D_L + D_NL(w)) w for a velocity w (nu in F2, nu_r = nu - nu_c in F3). */
static void added_mass_and_damping(const VesselParams *p, const double w[3], double n[3])
{
    double u = w[0], v = w[1], r = w[2];
    double a = p->Y_vdot * v + p->Y_rdot * r;   /* C_A entries */
    double b = p->X_udot * u;
    n[0] = a * r - (p->X_u + p->X_uu * fabs(u)) * u;
    n[1] = -b * r - (p->Y_v + p->Y_vv * fabs(v)) * v - (p->Y_r + p->Y_rr * fabs(r)) * r;
    n[2] = -a * u + b * v - (p->N_v + p->N_vv * fabs(v)) * v - (p->N_r + p->N_rr * fabs(r)) * r;
}

/* C_RB(nu) nu, Fossen's rigid-body Coriolis-centripetal term. */
static void rigid_body_coriolis(const VesselParams *p, const double nu[3], double n[3])
{
    double u = nu[0], v = nu[1], r = nu[2];
    double c = p->m * (p->x_g * r + v);
    n[0] = -c * r;
    n[1] = p->m * u * r;
    n[2] = c * u - p->m * u * v;
}
#endif

void vessel_derivatives(const VesselParams *p, const VesselInputs *in, const double *x,
                        double *dx, double *T)
{
    const double *nu = x;             /* u v r */
    double psi = x[5];
    double force[3], Ma[3], a_ext[3], n[3] = {0.0, 0.0, 0.0}, b[3];
    double thrust[3] = {0.0, 0.0, 0.0};
    int i;

#if VESSEL_FIDELITY == VESSEL_ACTUATED
    {
        /* thrust k n|n| limited to +-T_max; rpm follows the limited command with lag T_motor */
        double cmd[3] = {in->n_port, in->n_stbd, in->n_bow};
        double k[3] = {p->k_stern, p->k_stern, p->k_bow};
        double Tmax[3] = {p->T_max_stern, p->T_max_stern, p->T_max_bow};
        for (i = 0; i < 3; i++) {
            double ni = x[6 + i];
            thrust[i] = clip(k[i] * ni * fabs(ni), -Tmax[i], Tmax[i]);
            dx[6 + i] = (clip(cmd[i], -p->n_max, p->n_max) - ni) / p->T_motor;
        }
        thruster_force(p, thrust, force);
    }
#else
    force[0] = in->tau_X;
    force[1] = in->tau_Y;
    force[2] = in->tau_N;
#endif
    force[0] += in->tau_ext_X;
    force[1] += in->tau_ext_Y;
    force[2] += in->tau_ext_N;
    a_ext[0] = in->a_ext_u; a_ext[1] = in->a_ext_v; a_ext[2] = in->a_ext_r;
    mul_M(p, a_ext, Ma);
    for (i = 0; i < 3; i++) force[i] += Ma[i];

#if VESSEL_FIDELITY == VESSEL_NOMINAL
    n[0] = -p->X_u * nu[0];
    n[1] = -p->Y_v * nu[1];
    n[2] = -p->N_r * nu[2];
#elif VESSEL_FIDELITY == VESSEL_MATRIX
    /* D nu minus the constant force f0 that the model adds (M nu_dot + D nu = tau + f0) */
    for (i = 0; i < 3; i++)
        n[i] = p->Dmat[3 * i] * nu[0] + p->Dmat[3 * i + 1] * nu[1] + p->Dmat[3 * i + 2] * nu[2] - p->f0[i];
#elif VESSEL_FIDELITY == VESSEL_LINEAR
    n[0] = -p->X_u * nu[0];
    n[1] = -p->Y_v * nu[1] - p->Y_r * nu[2];
    n[2] = -p->N_v * nu[1] - p->N_r * nu[2];
#elif VESSEL_FIDELITY == VESSEL_NONLINEAR
    {
        double crb[3], rest[3];
        rigid_body_coriolis(p, nu, crb);
        added_mass_and_damping(p, nu, rest);
        for (i = 0; i < 3; i++) n[i] = crb[i] + rest[i];
    }
#else
    {
        /* Fossen (2021) eq. 10.138, constant irrotational current in NED:
         * M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r = tau,
         * nu_c = [Vc cos(beta_c - psi), Vc sin(beta_c - psi), 0], nu_c_dot = [r v_c, -r u_c, 0]. */
        double uc = in->current_speed * cos(in->current_dir - psi);
        double vc = in->current_speed * sin(in->current_dir - psi);
        double nu_r[3] = {nu[0] - uc, nu[1] - vc, nu[2]};
        double ncd0 = nu[2] * vc, ncd1 = -nu[2] * uc;   /* nu_c_dot (yaw component 0) */
        double crb[3], rest[3], MAncd[3];
        rigid_body_coriolis(p, nu, crb);
        added_mass_and_damping(p, nu_r, rest);
        /* M_A nu_c_dot with M_A = -[[X_udot,0,0],[0,Y_vdot,Y_rdot],[0,N_vdot,N_rdot]] */
        MAncd[0] = -p->X_udot * ncd0;
        MAncd[1] = -p->Y_vdot * ncd1;
        MAncd[2] = -p->N_vdot * ncd1;
        for (i = 0; i < 3; i++) n[i] = crb[i] + rest[i] - MAncd[i];
    }
#endif
    for (i = 0; i < 3; i++) b[i] = force[i] - n[i];
    solve_M(p, b, dx);

    /* kinematics eta_dot = J(psi) nu */
    dx[3] = cos(psi) * nu[0] - sin(psi) * nu[1];
    dx[4] = sin(psi) * nu[0] + cos(psi) * nu[1];
    dx[5] = nu[2];

    if (T) for (i = 0; i < 3; i++) T[i] = thrust[i];
}

void vessel_initialize(VesselModel *M) { vessel_init_states(M); }

void vessel_model_derivatives(const VesselModel *M, double *dx)
{
    vessel_derivatives(&M->p, &M->in, M->x, dx, 0);
}

void vessel_state_nominals(double *x)
{
    int i;
    for (i = 0; i < VESSEL_NX; i++) x[i] = 1.0;
#if VESSEL_FIDELITY == VESSEL_ACTUATED
    x[6] = x[7] = x[8] = 1000.0;   /* rpm: the solver's absolute tolerance scales with this */
#endif
}

void vessel_aux(const VesselModel *M, VesselAux *A)
{
    vessel_derivatives(&M->p, &M->in, M->x, A->dx, A->T);
#if VESSEL_FIDELITY == VESSEL_ACTUATED
    thruster_force(&M->p, A->T, A->tau_del);
#else
    A->tau_del[0] = A->tau_del[1] = A->tau_del[2] = 0.0;
#endif
}

/* One classical RK4 step of length hs from x (in place). */
/* eq. 1 as the shared RK4 wants it: the paper's vessel is time-invariant, its inputs held */
static void rhs(const VesselModel *M, double t, const double *x, double *dx)
{
    (void)t;
    vessel_derivatives(&M->p, &M->in, x, dx, 0);
}

#if VESSEL_FIDELITY == VESSEL_ACTUATED
/* Instants in (0, hs) where a thrust T_i = clip(k n|n|) is not smooth in time: n_i crosses 0
 * (n|n|) or +-sqrt(T_max/k) (the thrust limit). With the command held, n_i(t) = c + (n0 - c)
 * exp(-t/T_motor) exactly, so the instants are known in closed form; RK4 across such a kink
 * would drop to second order, so the sub-step is split there instead. Returns the count,
 * times sorted ascending. */
static int thrust_kinks(const VesselModel *M, const double *x, double hs, double *tk)
{
    const VesselParams *p = &M->p;
    double cmd[3] = {M->in.n_port, M->in.n_stbd, M->in.n_bow};
    double k[3] = {p->k_stern, p->k_stern, p->k_bow};
    double Tmax[3] = {p->T_max_stern, p->T_max_stern, p->T_max_bow};
    int i, j, n = 0;
    for (i = 0; i < 3; i++) {
        double c = clip(cmd[i], -p->n_max, p->n_max), a = x[6 + i] - c;
        double nsat = k[i] > 0 ? sqrt(Tmax[i] / k[i]) : 0.0;
        double levels[3] = {0.0, nsat, -nsat};
        if (a == 0.0) continue;
        for (j = 0; j < 3; j++) {
            double ratio = (levels[j] - c) / a;
            if (ratio > 0.0 && ratio < 1.0) {
                double t = -p->T_motor * log(ratio);
                if (t > 1e-9 * hs && t < hs * (1.0 - 1e-9)) tk[n++] = t;
            }
        }
    }
    vessel_sort_times(tk, n);
    return n;
}
#endif

int vessel_step(VesselModel *M, double h)
{
    double x[VESSEL_NX];
    int s, i, n = M->p.substeps;
    double hs = h / n;

    memcpy(x, M->x, sizeof(x));
    for (s = 0; s < n; s++) {
#if VESSEL_FIDELITY == VESSEL_ACTUATED
        double tk[9], t = 0.0;
        int nk = thrust_kinks(M, x, hs, tk), j;
        for (j = 0; j < nk; j++) {
            vessel_rk4(rhs, M, 0.0, x, tk[j] - t);
            t = tk[j];
        }
        vessel_rk4(rhs, M, 0.0, x, hs - t);
#else
        vessel_rk4(rhs, M, 0.0, x, hs);
#endif
    }
    for (i = 0; i < VESSEL_NX; i++)
        if (!isfinite(x[i])) return 1 + i;   /* leave M untouched so the caller may retry */
    memcpy(M->x, x, sizeof(x));
    M->time += h;
    return 0;
}
