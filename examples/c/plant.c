/* An external plant for stance in C: the single inverted pendulum of the scenario,
 * I0 θ̈ = m g L sin θ + u + w, integrated by RK4 with the scenario's sub-steps, with its
 * sensory and motor delays, torque limit and noise. It owns the clock: tick k at
 * t_k = t_0 + k δ on absolute deadlines (real time), or as soon as the torque answering tick
 * k-1 has come (lockstep). Written against peer/include/stance_peer.h and docs/protocol.md
 * only.
 *
 *   stance run scenarios/sip-2-2-transient.toml --external plant --instance lab --out runs/c
 *   ./plant runs/c/scenario.toml --instance lab [--lockstep] [--out runs/c]
 *
 * Build (README, "Your own program in C"):
 *   cargo build --release -p stance-peer
 *   cc -O2 -std=c11 -o plant examples/c/plant.c -I peer/include \
 *      target/release/libstance_peer.a -lpthread -ldl -lm
 *
 * Exit codes: 0 the run's ticks were published; 1 the loop failed (no peers, an iceoryx2
 * error, the body fell); 2 bad arguments or scenario.
 */
#include "stance_peer.h"

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_DELAY 1024
#define PI 3.14159265358979323846

static volatile sig_atomic_t stop = 0;
static void on_signal(int sig) { (void)sig; stop = 1; }

/* A small deterministic normal generator (xorshift64*, Box-Muller): the noise's law, not
 * stance's own stream of numbers. */
static uint64_t rng_state;
static double uniform01(void) {
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return ((rng_state * 2685821657736338717ULL) >> 11) * (1.0 / 9007199254740992.0);
}
static double normal(void) {
    double u1 = uniform01(), u2 = uniform01();
    if (u1 < 1e-300) u1 = 1e-300;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * PI * u2);
}

typedef struct { double mgl, inertia; } body_t;

static void field(const body_t *b, const double x[2], double tau, double dx[2]) {
    dx[0] = x[1];
    dx[1] = (b->mgl * sin(x[0]) + tau) / b->inertia;
}

/* One sample of the body under a torque held over it: RK4, `substeps` steps. */
static void step(const body_t *b, double x[2], double tau, double dt, unsigned substeps) {
    double h = dt / substeps, k1[2], k2[2], k3[2], k4[2], t[2];
    for (unsigned s = 0; s < substeps; s++) {
        field(b, x, tau, k1);
        t[0] = x[0] + h / 2 * k1[0]; t[1] = x[1] + h / 2 * k1[1];
        field(b, t, tau, k2);
        t[0] = x[0] + h / 2 * k2[0]; t[1] = x[1] + h / 2 * k2[1];
        field(b, t, tau, k3);
        t[0] = x[0] + h * k3[0]; t[1] = x[1] + h * k3[1];
        field(b, t, tau, k4);
        x[0] += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
        x[1] += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    }
}

static int failed(const char *what, stance_result r) {
    fprintf(stderr, "plant.c: %s: %s: %s\n", what, stance_result_name(r), stance_last_error());
    return r == STANCE_ERROR_SCENARIO || r == STANCE_ERROR_ARGUMENT ? 2 : 1;
}

/* Waits until `deadline_ns` for the torque answering tick `k - 1`; 1 when it came (into *u). */
static int answer(stance_peer_t *peer, uint64_t k, uint64_t deadline_ns, double *u) {
    for (;;) {
        stance_result r = stance_peer_wait(peer, STANCE_TORQUE, deadline_ns);
        if (r != STANCE_OK) return 0; /* a timeout (a deadline miss), a signal or an error */
        stance_torque_t t;
        while (stance_peer_take_torque(peer, &t) == STANCE_OK) {
            if (t.seq == k - 1 && t.n_inputs == 1 && isfinite(t.torque_nm[0])) {
                *u = t.torque_nm[0];
                return 1;
            }
            /* An older answer (stale) or a malformed one: not this tick's. */
        }
    }
}

int main(int argc, char **argv) {
    const char *path = NULL, *instance = NULL, *out = NULL;
    int lockstep = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--instance") && i + 1 < argc) instance = argv[++i];
        else if (!strcmp(argv[i], "--out") && i + 1 < argc) out = argv[++i];
        else if (!strcmp(argv[i], "--lockstep")) lockstep = 1;
        else if (argv[i][0] != '-' && !path) path = argv[i];
        else { fprintf(stderr, "plant.c: unknown argument %s\n", argv[i]); return 2; }
    }
    if (!path || !instance) {
        fprintf(stderr, "usage: plant SCENARIO.toml --instance NAME [--lockstep] [--out DIR]\n");
        return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    stance_scenario_t sc;
    stance_result r = stance_scenario_load(path, &sc);
    if (r != STANCE_OK) return failed("the scenario", r);
    if (sc.model != 0 || sc.n_states != 2 || sc.n_inputs != 1) {
        fprintf(stderr, "plant.c: %s: this plant is the single inverted pendulum (model 0); the scenario's is model %u\n", path, sc.model);
        return 2;
    }
    if (sc.sensory_delay_ticks >= MAX_DELAY || sc.motor_delay_ticks >= MAX_DELAY) {
        fprintf(stderr, "plant.c: delays of %u / %u ticks: at most %d\n", sc.sensory_delay_ticks, sc.motor_delay_ticks, MAX_DELAY - 1);
        return 2;
    }
    if (sc.more_noise)
        fprintf(stderr, "plant.c: warning: the scenario has noise this plant leaves out (only [noise] process_torque_std_nm and measurement_std are applied)\n");
    body_t body = {
        stance_scenario_parameter(&sc, "mass_kg") * stance_scenario_parameter(&sc, "gravity_m_s2") *
            stance_scenario_parameter(&sc, "com_height_m"),
        stance_scenario_parameter(&sc, "inertia_kg_m2"),
    };
    rng_state = sc.seed * 0x9E3779B97F4A7C15ULL + 1;

    stance_peer_t *peer = NULL;
    r = stance_peer_open(STANCE_PLANT, instance, STANCE_PROTOCOL_VERSION, &peer);
    if (r != STANCE_OK) return failed("open", r);
    r = stance_peer_wait_for_peers(peer, stance_monotonic_ns() + 30ull * 1000000000ull);
    if (r != STANCE_OK) {
        fprintf(stderr, "plant.c: no estimator and controller on instance %s within 30 s (%s)\n", instance, stance_result_name(r));
        stance_peer_close(peer);
        return 1;
    }

    /* x_{k-n_s} .. x_k: the sensory pathway; the commands still in the motor pathway. */
    static double seen[MAX_DELAY][2], motor[MAX_DELAY];
    double x[2] = {sc.initial_state[0], sc.initial_state[1]};
    unsigned ns = sc.sensory_delay_ticks, nm = sc.motor_delay_ticks;
    for (unsigned i = 0; i <= ns; i++) { seen[i][0] = x[0]; seen[i][1] = x[1]; }
    for (unsigned i = 0; i < nm; i++) motor[i] = 0.0;
    double held = 0.0, max_lean = 0.0, limit = sc.torque_limit_nm[0];
    uint64_t dt_ns = (uint64_t)llround(sc.dt_s * 1e9), ticks = 0, answered = 0, misses = 0;
    uint64_t t0 = stance_monotonic_ns() + 20000000ull;
    int fell = 0;

    for (uint64_t k = 0; k < sc.ticks && !stop; k++) {
        uint64_t t_k = t0 + k * dt_ns;
        int got = 0;
        if (k > 0) {
            double u;
            /* Lockstep: the answer, however long it takes (10 s at most); real time: until t_k. */
            got = answer(peer, k, lockstep ? stance_monotonic_ns() + 10000000000ull : t_k, &u);
            if (got) { held = fmax(-limit, fmin(limit, u)); answered++; }
            else if (lockstep && !stop) { fprintf(stderr, "plant.c: no torque answering tick %llu within 10 s\n", (unsigned long long)(k - 1)); break; }
            else misses++;
        }
        if (!lockstep && stance_sleep_until(t_k) == STANCE_INTERRUPTED && stop) break;
        /* The torque the body gets this tick: the held command, `nm` ticks late. */
        double applied = held;
        if (nm > 0) { applied = motor[k % nm]; motor[k % nm] = held; }
        stance_measurement_t m;
        memset(&m, 0, sizeof m);
        m.seq = k;
        m.t_sample_ns = lockstep ? stance_monotonic_ns() : t_k;
        m.n_states = 2;
        m.n_inputs = 1;
        for (int i = 0; i < 2; i++) m.y[i] = seen[(k + 1) % (ns + 1)][i] + sc.measurement_std[i] * normal();
        m.applied_torque_nm[0] = applied;
        m.answered_seq = got ? k - 1 : STANCE_NO_ANSWER;
        r = stance_peer_publish_measurement(peer, &m);
        if (r != STANCE_OK) { failed("publish", r); break; }
        ticks++;
        double w = sc.process_torque_std_nm[0] * normal();
        step(&body, x, applied + w, sc.dt_s, sc.substeps);
        /* Slot j mod (n_s + 1) holds x_j for j = k-n_s .. k, so x_{k-n_s} (just measured) is in
         * slot (k + 1) mod (n_s + 1): x_{k+1} takes its place. */
        seen[(k + 1) % (ns + 1)][0] = x[0];
        seen[(k + 1) % (ns + 1)][1] = x[1];
        max_lean = fmax(max_lean, fabs(x[0]));
        if (fabs(x[0]) > PI / 2) { fell = 1; break; }
    }
    stance_peer_end(peer);
    stance_peer_close(peer);
    fprintf(stderr, "plant.c: %llu ticks, %llu answered, %llu deadline misses, max lean %.4f rad%s\n",
            (unsigned long long)ticks, (unsigned long long)answered, (unsigned long long)misses,
            max_lean, fell ? " (the body fell)" : "");
    if (out) {
        char file[4096];
        snprintf(file, sizeof file, "%s/external_plant.json", out);
        FILE *f = fopen(file, "w");
        if (!f) { perror(file); return 1; }
        fprintf(f, "{\n  \"ticks\": %llu,\n  \"answered\": %llu,\n  \"deadline_misses\": %llu,\n"
                   "  \"max_abs_theta_rad\": %.17g,\n  \"fell\": %s,\n  \"lockstep\": %s\n}\n",
                (unsigned long long)ticks, (unsigned long long)answered, (unsigned long long)misses,
                max_lean, fell ? "true" : "false", lockstep ? "true" : "false");
        fclose(f);
    }
    return fell || (ticks < sc.ticks && !stop) ? 1 : 0;
}
