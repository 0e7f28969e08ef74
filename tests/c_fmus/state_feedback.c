/* State feedback with a full-order estimator, the law of the package's StateFeedback FMU
 * ported to C: pendulum3d.controllers.state_feedback.StateFeedbackLaw and
 * pendulum3d.controllers.estimator.AxisEstimator, in the same arithmetic order.
 *
 * U = -K xhat (thesis (4.45)); each axis estimate (angle, angle rate, position, velocity)
 * advances over the step h with the voltage and the measurement held, by the RK4
 * transition of xhat' = (A - L C) xhat + [B L] (u, angle, position) (4.48). */
#include <math.h>

#include "model.h"

enum { PSI = 0, VARTHETA = 1, X = 2, Y = 3, R_X = 4, R_Y = 5, V_X = 6, V_Y = 7 };
#define K_FIRST 8                   /* K[i,j] at K_FIRST + 8 (i - 1) + (j - 1), 2 x 8 */
#define L_FIRST (K_FIRST + 16)      /* L[i,j] at L_FIRST + 4 (i - 1) + (j - 1), 8 x 4 */
#define STATE (L_FIRST + 32)        /* internal: 2 axes x 4 estimates */
#define ROWS (STATE + 8)            /* internal: 2 axes x 4 x 7 transition rows */
#define ROWS_H (ROWS + 56)          /* internal: the step the rows are for (0: none) */

/* NominalPlant of pendulum3d.controllers.linear_model */
static const double ROD = 0.5, GRAVITY = 9.81;
static const double TAU[2] = {0.0714, 0.04}, MOTOR_GAIN[2] = {0.0241, 0.0239};
/* estimator.py: largest |eigenvalue| * substep for one RK4 step */
static const double SUBSTEP_LIMIT = 0.1;

void model_defaults(Model *m) {
    for (int i = 0; i < ROWS_H + 1; i++) m->real[i] = 0.0;
}

void model_initialize(Model *m) {
    for (int i = 0; i < 8; i++) m->real[STATE + i] = 0.0;
    m->real[ROWS_H] = 0.0;
}

void model_outputs(Model *m) { (void)m; }

/* out = a @ b as NumPy computes it on x86-64 (OpenBLAS's kernels): each element a fused
 * multiply-add chain over k ascending, so the transition rows are the same doubles. */
static void matmul(int n, int p, int q, const double *a, const double *b, double *out) {
    for (int i = 0; i < n; i++)
        for (int j = 0; j < q; j++) {
            double sum = 0.0;
            for (int k = 0; k < p; k++) sum = fma(a[i * p + k], b[k * q + j], sum);
            out[i * q + j] = sum;
        }
}

/* rk4_transition(F, G, h) of estimator.py for one axis, into rows[4][7]. The number of
 * substeps bounds the spectral radius by the largest absolute row sum (numpy computes the
 * eigenvalues; for the designed gains both give the same count, 4 at h = 1 ms). */
static void transition(const Model *m, int axis, double h, double *rows) {
    const double *Lm = m->real + L_FIRST;
    double tau = TAU[axis], gain = MOTOR_GAIN[axis];
    double A[16] = {0.0, 1.0, 0.0, 0.0,
                    GRAVITY / ROD, 0.0, 0.0, 1.0 / (ROD * tau),
                    0.0, 0.0, 0.0, 1.0,
                    0.0, 0.0, 0.0, -1.0 / tau};
    double B[4] = {0.0, -gain / (ROD * tau), 0.0, gain / tau};
    double L[8], F[16], G[12];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 2; j++) L[i * 2 + j] = Lm[(4 * axis + i) * 4 + 2 * axis + j];
    /* F = A - L @ AXIS_C, AXIS_C = [[1, 0, 0, 0], [0, 0, 1, 0]] */
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double lc = L[i * 2] * (j == 0 ? 1.0 : 0.0) + L[i * 2 + 1] * (j == 2 ? 1.0 : 0.0);
            F[i * 4 + j] = A[i * 4 + j] - lc;
        }
    for (int i = 0; i < 4; i++) {
        G[i * 3] = B[i];
        G[i * 3 + 1] = L[i * 2];
        G[i * 3 + 2] = L[i * 2 + 1];
    }
    double radius = 0.0;
    for (int i = 0; i < 4; i++) {
        double sum = 0.0;
        for (int j = 0; j < 4; j++) sum += fabs(F[i * 4 + j]);
        if (sum > radius) radius = sum;
    }
    int substeps = (int)ceil(radius * h / SUBSTEP_LIMIT);
    if (substeps < 1) substeps = 1;
    double k = h / substeps;
    double Fk[16], Fk2[16], Fk3[16], Fk4[16], phi[16], s[16], gamma[12];
    for (int i = 0; i < 16; i++) Fk[i] = F[i] * k;
    matmul(4, 4, 4, Fk, Fk, Fk2);
    matmul(4, 4, 4, Fk2, Fk, Fk3);
    matmul(4, 4, 4, Fk3, Fk, Fk4);
    for (int i = 0; i < 16; i++) {
        double eye = (i % 5 == 0) ? 1.0 : 0.0;
        phi[i] = eye + Fk[i] + Fk2[i] / 2.0 + Fk3[i] / 6.0 + Fk4[i] / 24.0;
        s[i] = k * (eye + Fk[i] / 2.0 + Fk2[i] / 6.0 + Fk3[i] / 24.0);
    }
    matmul(4, 4, 3, s, G, gamma);
    double Phi[16], Gamma[12], next_phi[16], next_gamma[12];
    for (int i = 0; i < 16; i++) Phi[i] = (i % 5 == 0) ? 1.0 : 0.0;
    for (int i = 0; i < 12; i++) Gamma[i] = 0.0;
    for (int n = 0; n < substeps; n++) {
        matmul(4, 4, 4, phi, Phi, next_phi);
        matmul(4, 4, 3, phi, Gamma, next_gamma);
        for (int i = 0; i < 16; i++) Phi[i] = next_phi[i];
        for (int i = 0; i < 12; i++) Gamma[i] = next_gamma[i] + gamma[i];
    }
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < 4; j++) rows[i * 7 + j] = Phi[i * 4 + j];
        for (int j = 0; j < 3; j++) rows[i * 7 + 4 + j] = Gamma[i * 3 + j];
    }
}

/* AxisEstimator.update */
static void update(double *e, const double *r, double u, double angle, double position) {
    double a = e[0], b = e[1], c = e[2], d = e[3];
    for (int i = 0; i < 4; i++) {
        const double *ri = r + 7 * i;
        e[i] = ri[0] * a + ri[1] * b + ri[2] * c + ri[3] * d + ri[4] * u + ri[5] * angle
               + ri[6] * position;
    }
}

int model_step(Model *m, double h) {
    double *v = m->real, *ex = v + STATE, *ey = v + STATE + 4;
    if (v[ROWS_H] != h) {
        transition(m, 0, h, v + ROWS);
        transition(m, 1, h, v + ROWS + 28);
        v[ROWS_H] = h;
    }
    const double *K0 = v + K_FIRST, *K1 = v + K_FIRST + 8;
    double a = ex[0], b = ex[1], c = ex[2], d = ex[3];
    double e = ey[0], f = ey[1], g = ey[2], k = ey[3];
    /* StateFeedbackLaw.step with K_r = 0 (regulation): r[0] r_x + r[1] r_y = 0.0 */
    double V_x = (0.0 * v[R_X] + 0.0 * v[R_Y])
                 - (K0[0] * a + K0[1] * b + K0[2] * c + K0[3] * d + K0[4] * e + K0[5] * f
                    + K0[6] * g + K0[7] * k);
    double V_y = (0.0 * v[R_X] + 0.0 * v[R_Y])
                 - (K1[0] * a + K1[1] * b + K1[2] * c + K1[3] * d + K1[4] * e + K1[5] * f
                    + K1[6] * g + K1[7] * k);
    update(ex, v + ROWS, V_x, v[PSI], v[X]);
    update(ey, v + ROWS + 28, V_y, v[VARTHETA], v[Y]);
    v[V_X] = V_x;
    v[V_Y] = V_y;
    return 0;
}
