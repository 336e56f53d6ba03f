/* stance loop protocol, version 3: the payloads of the three iceoryx2 services.
 *
 * Services (iceoryx2 publish-subscribe, each with an event service of the same name):
 *   stance/<instance>/measurement   plant -> estimator           payload stance_measurement_t
 *   stance/<instance>/estimate      estimator -> controller      payload stance_estimate_t
 *   stance/<instance>/torque        controller -> plant, estimator  payload stance_torque_t
 * iceoryx2 type names: "stance.v3.Measurement", "stance.v3.Estimate", "stance.v3.Torque".
 * Event id 1 follows every published sample; event id 2 is the service's dead-notifier event.
 * Units are SI unless the field name says otherwise; times are CLOCK_MONOTONIC nanoseconds.
 * See docs/protocol.md. A test checks size, alignment and every offset against the Rust types.
 */
#ifndef STANCE_PROTOCOL_H
#define STANCE_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define STANCE_PROTOCOL_VERSION 3
#define STANCE_MAX_STATES 8
#define STANCE_MAX_INPUTS 4
#define STANCE_SAMPLE_EVENT 1
#define STANCE_DEAD_EVENT 2
#define STANCE_END_EVENT 3 /* a plant's end of run, on the measurement event service */
/* answered_seq of a tick no torque answered in time (a deadline miss), and of tick 0 */
#define STANCE_NO_ANSWER UINT64_MAX
/* command_seq of an estimate made before any command was taken */
#define STANCE_NO_COMMAND UINT64_MAX

typedef struct {
    uint64_t seq;            /* tick k */
    uint64_t t_sample_ns;    /* scheduled time of tick k */
    uint64_t t_publish_ns;   /* when published */
    uint32_t n_states;       /* valid entries of y */
    uint32_t n_inputs;       /* valid entries of applied_torque_nm */
    double y[STANCE_MAX_STATES];                 /* measured state (delayed, noisy), SI */
    double applied_torque_nm[STANCE_MAX_INPUTS]; /* torque applied over [t_k, t_k+1) */
    uint64_t answered_seq;   /* k-1 when the torque answering tick k-1 arrived in time,
                                STANCE_NO_ANSWER on a deadline miss and at tick 0 (v2) */
} stance_measurement_t;

typedef struct {
    uint64_t seq;            /* tick k of the measurement answered */
    uint64_t t_sample_ns;
    uint64_t t_publish_ns;
    uint32_t n_states;
    uint32_t updates;        /* measurements taken since the previous estimate (1; 0 = not counted);
                                which ones: update_mask */
    double x_control[STANCE_MAX_STATES]; /* predicted state where the answering torque acts */
    double x_now[STANCE_MAX_STATES];     /* estimate of the current state */
    uint64_t compute_ns;
    uint64_t command_seq;    /* tick answered by the newest torque taken (efference copy) when
                                this estimate was made; STANCE_NO_COMMAND before any (v3) */
    uint64_t update_mask;    /* bit i set: measurement seq - i was one of the updates (bit 0
                                always); 0 = not told (v3) */
} stance_estimate_t;

typedef struct {
    uint64_t seq;            /* tick k answered; applied from t_k+1 (plus motor delay) */
    uint64_t t_sample_ns;
    uint64_t t_publish_ns;
    uint32_t n_inputs;
    uint32_t status;         /* 0 converged, 1 iteration limit, 2 line search stalled,
                                3 budget exhausted, 4 fallback, 5 invalid input,
                                6 numerical failure (torque 0) */
    double torque_nm[STANCE_MAX_INPUTS];
    uint32_t iterations;
    uint32_t reserved;       /* zero */
    uint64_t solve_ns;
    double objective;        /* NaN for non-MPC controllers */
} stance_torque_t;

_Static_assert(sizeof(stance_measurement_t) == 136, "stance_measurement_t layout");
_Static_assert(sizeof(stance_estimate_t) == 184, "stance_estimate_t layout");
_Static_assert(sizeof(stance_torque_t) == 88, "stance_torque_t layout");

#endif
