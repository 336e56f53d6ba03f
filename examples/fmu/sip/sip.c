/* The single inverted pendulum (thesis eq. 4.1) as an FMI 2.0 co-simulation FMU:
 * I0 θ̈ = m g L sin θ + u, RK4 with `substeps` steps per communication step and the torque
 * held over the step, the same arithmetic as stance's own plant (plant/src/simulation.rs), so
 * the two agree to the last bit. Value references: see modelDescription.xml.
 */
#define MODEL_GUID "{5f1c2a4e-7b1d-4c61-9a3e-3d2f0c8e51a1}"
#define N_REALS 10
#define N_INTEGERS 1

enum { U = 0, THETA, OMEGA, MASS, INERTIA, COM_HEIGHT, GRAVITY, THETA0, OMEGA0, COP };
enum { SUBSTEPS = 0 };

static void model_defaults(double *r, int *i) {
    r[U] = 0.0;
    r[MASS] = 76.0;       /* kg, Peterka (thesis Table 4.1) */
    r[INERTIA] = 66.0;    /* kg m^2 about the ankle */
    r[COM_HEIGHT] = 0.87; /* m */
    r[GRAVITY] = 9.8;     /* m/s^2 */
    r[THETA0] = 0.0;
    r[OMEGA0] = 0.0;
    r[THETA] = r[THETA0];
    r[OMEGA] = r[OMEGA0];
    i[SUBSTEPS] = 20;
}

static void model_step(double *r, const int *i, double dt);
static void model_outputs(double *r, const int *i);

/* The initial state (parameters theta0, omega0, set by the importer before or during
 * initialisation) becomes the state at its end. */
static void model_start(double *r, const int *i) {
    (void)i;
    r[THETA] = r[THETA0];
    r[OMEGA] = r[OMEGA0];
}

#include "fmu_template.h"

#include <math.h>

static void field(const double *r, double th, double w, double tau, double *dth, double *dw) {
    double mgl = r[MASS] * r[GRAVITY] * r[COM_HEIGHT];
    *dth = w;
    *dw = (mgl * sin(th) + tau) / r[INERTIA];
}

/* The centre of pressure forward of the ankle, m: -u / f_v with the vertical ground force
 * f_v = m (g + ÿ_com), ÿ_com = -L (θ̈ sin θ + θ̇² cos θ) (common/src/body/sip.rs). */
static void model_outputs(double *r, const int *i) {
    (void)i;
    double th = r[THETA], w = r[OMEGA], dth, dw;
    field(r, th, w, r[U], &dth, &dw);
    double y_dd = -r[COM_HEIGHT] * (dw * sin(th) + w * w * cos(th));
    r[COP] = -r[U] / (r[MASS] * (r[GRAVITY] + y_dd));
}

static void model_step(double *r, const int *i, double dt) {
    int n = i[SUBSTEPS];
    double h = dt / n, tau = r[U], th = r[THETA], w = r[OMEGA];
    for (int s = 0; s < n; s++) {
        double a1, b1, a2, b2, a3, b3, a4, b4;
        field(r, th, w, tau, &a1, &b1);
        field(r, th + a1 * (h / 2.0), w + b1 * (h / 2.0), tau, &a2, &b2);
        field(r, th + a2 * (h / 2.0), w + b2 * (h / 2.0), tau, &a3, &b3);
        field(r, th + a3 * h, w + b3 * h, tau, &a4, &b4);
        th += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        w += (b1 + b2 * 2.0 + b3 * 2.0 + b4) * (h / 6.0);
    }
    r[THETA] = th;
    r[OMEGA] = w;
}
