/* A pendulum FMU written the way an outside user would, from docs/fmu.md and the FMI 2.0
 * standard only (no stance code, not examples/fmu/fmu_template.h): its own names (dotted,
 * as Modelica tools write them), non-contiguous value references, units through
 * <TypeDefinitions>, memory from the importer's callbacks, its own integrator (semi-implicit
 * Euler at a fixed internal step of 0.5 ms), the initial state from parameters set before
 * initialisation. stance/tests/integration/fmu.rs runs it as the plant with a [plant.fmu] table written
 * for it.
 *
 *   J phi'' = m g h sin(phi) + tau        (phi: lean from upright, positive forward)
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{0d4c3b2a-1f0e-4d9c-8b7a-6a5f4e3d2c1b}"

/* value references */
#define VR_TAU 100
#define VR_PHI 200
#define VR_W 201
#define VR_MASS 300
#define VR_J 301
#define VR_H 302
#define VR_G 303
#define VR_PHI_START 400
#define VR_W_START 401

typedef struct {
    const fmi2CallbackFunctions *cb;
    fmi2String name;
    double tau, phi, w, mass, j, h, g, phi_start, w_start, time;
    int initialised;
} Pendulum;

static double *slot(Pendulum *p, fmi2ValueReference vr) {
    switch (vr) {
    case VR_TAU: return &p->tau;
    case VR_PHI: return &p->phi;
    case VR_W: return &p->w;
    case VR_MASS: return &p->mass;
    case VR_J: return &p->j;
    case VR_H: return &p->h;
    case VR_G: return &p->g;
    case VR_PHI_START: return &p->phi_start;
    case VR_W_START: return &p->w_start;
    default: return NULL;
    }
}

static void complain(Pendulum *p, const char *msg) {
    if (p->cb && p->cb->logger) p->cb->logger(p->cb->componentEnvironment, p->name, fmi2Error, "error", "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || !cb || !cb->allocateMemory || strcmp(guid, GUID) != 0) return NULL;
    Pendulum *p = cb->allocateMemory(1, sizeof(Pendulum));
    if (!p) return NULL;
    p->cb = cb;
    p->name = name;
    fmi2Reset(p);
    return p;
}

void fmi2FreeInstance(fmi2Component c) {
    Pendulum *p = c;
    if (p) p->cb->freeMemory(p);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    ((Pendulum *)c)->time = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Pendulum *p = c;
    p->phi = p->phi_start;
    p->w = p->w_start;
    p->initialised = 1;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Pendulum *p = c;
    p->tau = 0.0; p->mass = 70.0; p->j = 60.0; p->h = 0.9; p->g = 9.81;
    p->phi_start = 0.0; p->w_start = 0.0; p->phi = 0.0; p->w = 0.0;
    p->time = 0.0; p->initialised = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        double *s = slot(c, vr[k]);
        if (!s) { complain(c, "fmi2GetReal: unknown value reference"); return fmi2Error; }
        v[k] = *s;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Pendulum *p = c;
    for (size_t k = 0; k < n; k++) {
        double *s = slot(p, vr[k]);
        if (!s || vr[k] == VR_PHI || vr[k] == VR_W) { complain(p, "fmi2SetReal: not settable"); return fmi2Error; }
        if (p->initialised && vr[k] != VR_TAU) { complain(p, "fmi2SetReal: a fixed parameter after initialisation"); return fmi2Error; }
        *s = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no integers"); return fmi2Error; } return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no integers"); return fmi2Error; } return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no booleans"); return fmi2Error; } return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no booleans"); return fmi2Error; } return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no strings"); return fmi2Error; } return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)vr; (void)v; if (n) { complain(c, "no strings"); return fmi2Error; } return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real dt, fmi2Boolean no_prior) {
    Pendulum *p = c;
    (void)no_prior;
    if (fabs(t - p->time) > 1e-9 * (1.0 + fabs(t))) { complain(p, "fmi2DoStep: not at the current time"); return fmi2Error; }
    int n = (int)ceil(dt / 0.0005 - 1e-9);
    if (n < 1) n = 1;
    double step = dt / n, mgh = p->mass * p->g * p->h;
    for (int i = 0; i < n; i++) {
        p->w += step * (mgh * sin(p->phi) + p->tau) / p->j;
        p->phi += step * p->w;
    }
    p->time = t + dt;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Pendulum *)c)->time; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)c; (void)s; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)c; (void)s; (void)v; return fmi2Discard; }

/* Not provided (the modelDescription says so): state saving, derivatives, model exchange. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { (void)c; (void)b; (void)n; (void)s; return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) { (void)c; (void)e; return fmi2Error; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *b, fmi2Boolean *d) { (void)c; (void)a; (void)b; (void)d; return fmi2Error; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { (void)c; (void)t; return fmi2Error; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) { (void)c; (void)x; (void)n; return fmi2Error; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) { (void)c; (void)d; (void)n; return fmi2Error; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void)c; (void)e; (void)n; return fmi2Error; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { (void)c; (void)x; (void)n; return fmi2Error; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { (void)c; (void)x; (void)n; return fmi2Error; }
