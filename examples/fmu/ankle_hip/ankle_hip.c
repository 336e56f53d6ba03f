/* The ankle-hip double pendulum (thesis chapter 6) as an FMI 2.0 co-simulation FMU:
 * M(q2) q̈ + C(q, q̇) + G(q) = u, the equations of stance's body (common/src/body/ankle_hip.rs),
 * RK4 with `substeps` steps per communication step and the torques held over the step.
 * Value references: see modelDescription.xml.
 */
#define MODEL_GUID "{a3c7e1f2-4b58-4d0a-8e6f-2b91d7c40e55}"
#define N_REALS 20
#define N_INTEGERS 1

#include <math.h>

enum {
    U1 = 0, U2, Q1, Q2, W1, W2,
    M1, M2, K1, L1, K2, I1, I2, G,
    Q1_0, Q2_0, W1_0, W2_0, SPARE1, SPARE2
};
enum { SUBSTEPS = 0 };

static void model_defaults(double *r, int *i) {
    for (int k = 0; k < N_REALS; k++) r[k] = 0.0;
    /* Table 6.1 (M = 76 kg, L = 1.7 m), as stance derives them. */
    r[M1] = 76.0 / 3.0;
    r[M2] = 76.0 * 2.0 / 3.0;
    r[K1] = 0.424 * 1.7;
    r[L1] = 0.53 * 1.7;
    r[K2] = 0.47 * 1.7;
    r[I1] = 60.0;
    r[I2] = 45.0;
    r[G] = 9.8;
    i[SUBSTEPS] = 100;
}

static void model_start(double *r, const int *i) {
    (void)i;
    r[Q1] = r[Q1_0];
    r[Q2] = r[Q2_0];
    r[W1] = r[W1_0];
    r[W2] = r[W2_0];
}

static void model_step(double *r, const int *i, double dt);
/* No computed outputs: the COP is the plant's, from the states. */
static void model_outputs(double *r, const int *i) { (void)r; (void)i; }

#include "fmu_template.h"

/* q̈ for state x = (q1, q2, w1, w2) under torques (u1, u2): the mass matrix solved by its
 * Cholesky factor, as stance does. */
static void accelerations(const double *r, const double x[4], double u1, double u2, double a[2]) {
    double q1 = x[0], q2 = x[1], w1 = x[2], w2 = x[3];
    double m1 = r[M1], m2 = r[M2], k1 = r[K1], l1 = r[L1], k2 = r[K2], g = r[G];
    double h = m2 * l1 * k2 * sin(q2);
    double c0 = -h * (2.0 * w1 * w2 + w2 * w2), c1 = h * w1 * w1;
    double s12 = sin(q1 + q2);
    double g0 = -g * (m1 * k1 + m2 * l1) * sin(q1) - g * m2 * k2 * s12;
    double g1 = -g * m2 * k2 * s12;
    double c = cos(q2);
    double m11 = r[I1] + r[I2] + m1 * k1 * k1 + m2 * (l1 * l1 + k2 * k2 + 2.0 * l1 * k2 * c);
    double m12 = r[I2] + m2 * (k2 * k2 + l1 * k2 * c);
    double m22 = r[I2] + m2 * k2 * k2;
    double b0 = u1 - c0 - g0, b1 = u2 - c1 - g1;
    double l11 = sqrt(m11), l21 = m12 / l11, l22 = sqrt(m22 - l21 * l21);
    double y0 = b0 / l11, y1 = (b1 - l21 * y0) / l22;
    a[1] = y1 / l22;
    a[0] = (y0 - l21 * a[1]) / l11;
}

static void field(const double *r, const double x[4], double u1, double u2, double d[4]) {
    double a[2];
    accelerations(r, x, u1, u2, a);
    d[0] = x[2];
    d[1] = x[3];
    d[2] = a[0];
    d[3] = a[1];
}

static void model_step(double *r, const int *i, double dt) {
    int n = i[SUBSTEPS];
    double h = dt / n, x[4] = {r[Q1], r[Q2], r[W1], r[W2]}, k1[4], k2[4], k3[4], k4[4], t[4];
    for (int s = 0; s < n; s++) {
        field(r, x, r[U1], r[U2], k1);
        for (int j = 0; j < 4; j++) t[j] = x[j] + k1[j] * (h / 2.0);
        field(r, t, r[U1], r[U2], k2);
        for (int j = 0; j < 4; j++) t[j] = x[j] + k2[j] * (h / 2.0);
        field(r, t, r[U1], r[U2], k3);
        for (int j = 0; j < 4; j++) t[j] = x[j] + k3[j] * h;
        field(r, t, r[U1], r[U2], k4);
        for (int j = 0; j < 4; j++) x[j] += (k1[j] + k2[j] * 2.0 + k3[j] * 2.0 + k4[j]) * (h / 6.0);
    }
    r[Q1] = x[0];
    r[Q2] = x[1];
    r[W1] = x[2];
    r[W2] = x[3];
}
