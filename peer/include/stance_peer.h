/* stance_peer.h: the stance loop protocol (version 3) as a C library.
 *
 * Written by cbindgen from peer/src (do not edit; a test compares it with the source).
 * Build and link (from the repository root, after `cargo build --release -p stance-peer`):
 *   cc plant.c -I peer/include target/release/libstance_peer.a -lpthread -ldl -lm
 * or against the shared library:
 *   cc plant.c -I peer/include -L target/release -lstance_peer -Wl,-rpath,$PWD/target/release
 * The protocol (who publishes what, when; units; signs): docs/protocol.md.
 *
 * The transport, all inside the library: iceoryx2 0.10 publish-subscribe services
 * `stance/<instance>/measurement`, `.../estimate`, `.../torque` (and `.../stats`, `.../link`
 * for listeners), each with an event service of the same name; payload type names
 * "stance.v3.Measurement", "stance.v3.Estimate", "stance.v3.Torque", "stance.v3.Stats",
 * "stance.v3.Link"; no user header; event 1 after every sample, 2 a notifier's death, 3 a
 * plant's end of run. The settings a creator of the services must use are in
 * docs/protocol.md ("Settings for iceoryx2's own bindings"), for programs that do not use
 * this library.
 */

#ifndef STANCE_PEER_H
#define STANCE_PEER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Layouts checked by the library's tests against the Rust types (size, alignment, every
 * field's offset); the payloads are the wire format of docs/protocol.md. */


// The protocol version this library speaks (the `v3` of `stance.v3.Measurement`).
#define STANCE_PROTOCOL_VERSION 3

// Entries of a payload's state arrays (`y`, `x_control`, `x_now`); `n_states` are valid.
#define STANCE_MAX_STATES 8

// Entries of a payload's input arrays (`applied_torque_nm`, `torque_nm`); `n_inputs` are valid.
#define STANCE_MAX_INPUTS 4

// `answered_seq` of a tick no torque answered in time (a deadline miss), and of tick 0.
#define STANCE_NO_ANSWER UINT64_MAX

// `command_seq` of an estimate made before any torque was taken.
#define STANCE_NO_COMMAND UINT64_MAX

// Entries of `stance_stats_t::statuses` (one per solver status code).
#define STANCE_MAX_STATUSES 8

// Entries of `stance_stats_t::hops`.
#define STANCE_MAX_HOPS 4

// Bytes of a hop's name (ASCII, zero-padded).
#define STANCE_HOP_NAME_LEN 24

// A deadline that never comes: wait without a time limit.
#define STANCE_FOREVER UINT64_MAX

// Entries of [`stance_scenario_t::parameters`].
#define STANCE_MAX_PARAMETERS 24

// What a call did. Zero and positive: it worked (and how); negative: an error, described
// by [`stance_last_error`].
enum stance_result
#if defined(__cplusplus) || __STDC_VERSION__ >= 202311L
  : int32_t
#endif // defined(__cplusplus) || __STDC_VERSION__ >= 202311L
 {
  // Done.
  STANCE_OK = 0,
  // The deadline passed with nothing to report (no sample; peers not there yet).
  STANCE_TIMEOUT = 1,
  // Nothing is buffered on the channel (a take that found no sample).
  STANCE_EMPTY = 2,
  // The plant ended its run (its end-of-run event came) and no sample is left to take.
  STANCE_END = 3,
  // A signal (SIGINT, SIGTERM, ...) ended the wait early: check your stop flag.
  STANCE_INTERRUPTED = 4,
  // A null pointer, an unknown role or channel, an instance name that is not one, a
  // length field beyond the arrays.
  STANCE_ERROR_ARGUMENT = -1,
  // The header the program was compiled with speaks another protocol version.
  STANCE_ERROR_VERSION = -2,
  // The service exists with another payload (another protocol version or layout) or
  // with settings this library cannot join; the message names both sides.
  STANCE_ERROR_INCOMPATIBLE = -3,
  // Any other failure of the transport (iceoryx2), with its account.
  STANCE_ERROR_IPC = -4,
  // The role does not take part in that channel that way (a plant publishing an
  // estimate, a controller waiting for a measurement).
  STANCE_ERROR_ROLE = -5,
  // The scenario file cannot be read or is not valid (the message names the file, the
  // key, the value and what was expected).
  STANCE_ERROR_SCENARIO = -6,
  // A defect of this library (a Rust panic, caught); please report it.
  STANCE_ERROR_INTERNAL = -7,
};
#ifndef __cplusplus
#if __STDC_VERSION__ >= 202311L
typedef enum stance_result stance_result;
#else
typedef int32_t stance_result;
#endif // __STDC_VERSION__ >= 202311L
#endif // __cplusplus

// The loop's three roles; the values are the roles' wire codes (`stance.v3.Stats::role`).
enum stance_role
#if defined(__cplusplus) || __STDC_VERSION__ >= 202311L
  : uint32_t
#endif // defined(__cplusplus) || __STDC_VERSION__ >= 202311L
 {
  // Owns the clock: publishes measurements, takes torques.
  STANCE_PLANT = 0,
  // Takes measurements and torques, publishes estimates.
  STANCE_ESTIMATOR = 1,
  // Takes estimates, publishes torques.
  STANCE_CONTROLLER = 2,
};
#ifndef __cplusplus
#if __STDC_VERSION__ >= 202311L
typedef enum stance_role stance_role;
#else
typedef uint32_t stance_role;
#endif // __STDC_VERSION__ >= 202311L
#endif // __cplusplus

// The loop's three channels (`stance/<instance>/measurement`, `.../estimate`, `.../torque`).
enum stance_channel
#if defined(__cplusplus) || __STDC_VERSION__ >= 202311L
  : uint32_t
#endif // defined(__cplusplus) || __STDC_VERSION__ >= 202311L
 {
  // Plant → estimator, `stance_measurement_t`.
  STANCE_MEASUREMENT = 0,
  // Estimator → controller, `stance_estimate_t`.
  STANCE_ESTIMATE = 1,
  // Controller → plant and estimator, `stance_torque_t`.
  STANCE_TORQUE = 2,
};
#ifndef __cplusplus
#if __STDC_VERSION__ >= 202311L
typedef enum stance_channel stance_channel;
#else
typedef uint32_t stance_channel;
#endif // __STDC_VERSION__ >= 202311L
#endif // __cplusplus

// One program's place in one loop: its node, the ports of its role, what it has seen.
// Opaque; use from one thread at a time.
typedef struct stance_peer_t stance_peer_t;

// Plant → estimator, once per tick `seq = k` at `t_k`.
typedef struct {
  // Tick index k.
  uint64_t seq;
  // Scheduled time of tick k, ns (CLOCK_MONOTONIC in real time; `k·δ` in lockstep).
  uint64_t t_sample_ns;
  // When the sample was published, ns (CLOCK_MONOTONIC).
  uint64_t t_publish_ns;
  // Number of valid entries in `y`.
  uint32_t n_states;
  // Number of valid entries in `applied_torque_nm`.
  uint32_t n_inputs;
  // Measured state (sensory-delayed and noisy), SI units, model state order.
  double y[STANCE_MAX_STATES];
  // Torque the plant applies over `[t_k, t_{k+1})`, N·m.
  double applied_torque_nm[STANCE_MAX_INPUTS];
  // The `seq` of the torque that answered tick `k-1` in time (it is `k-1`), or
  // [`NO_ANSWER`] when none did: tick `k > 0` was a deadline miss (the plant held its last
  // torque or applied its fallback). [`NO_ANSWER`] at tick 0. Since protocol v2: receivers
  // count misses from this without the plant's own table.
  uint64_t answered_seq;
} stance_measurement_t;

// Estimator → controller, answering measurement `seq`.
typedef struct {
  // Tick index k of the measurement this answers.
  uint64_t seq;
  // `t_sample_ns` of that measurement.
  uint64_t t_sample_ns;
  // When the estimate was published, ns.
  uint64_t t_publish_ns;
  // Number of valid entries in the state arrays.
  uint32_t n_states;
  // Measurements the filter took since the previous published estimate, this one's
  // included: 1, or more when several were waiting (which ones: `update_mask`). 0 = not
  // told (a program that does not count).
  uint32_t updates;
  // Predicted state at the tick where the answering torque takes effect,
  // `x̂_{k+1+n_m | k}`, SI.
  double x_control[STANCE_MAX_STATES];
  // Estimate of the current state `x̂_{k | k}`, SI.
  double x_now[STANCE_MAX_STATES];
  // Estimator compute time for this sample, ns.
  uint64_t compute_ns;
  // The tick answered by the newest command (torque) the filter had taken, as its
  // efference copy, when it made this estimate; [`NO_COMMAND`] when it had taken none (or
  // does not say). Which torques reached the estimator before its wake is a matter of
  // timing; this says it exactly, so `stance replay` gives a fresh estimator the same
  // commands. New in protocol v3.
  uint64_t command_seq;
  // Which measurements the `updates` were: bit `i` set when the filter took measurement
  // `seq − i` since the previous published estimate (bit 0, this one, always). Usually
  // the low `updates` bits, but a receive buffer that overflows while the estimator drains
  // it leaves a gap. 0 = not told (a program that does not say, or updates spanning more
  // than 64 ticks). What `stance replay` needs to feed a fresh estimator exactly the
  // measurements the live one took. New in protocol v3.
  uint64_t update_mask;
} stance_estimate_t;

// Controller → plant (and estimator, as efference copy), answering tick `seq`.
typedef struct {
  // Tick index k this torque answers; the plant applies it from `t_{k+1}` (plus motor delay).
  uint64_t seq;
  // `t_sample_ns` of tick k.
  uint64_t t_sample_ns;
  // When the torque was published, ns.
  uint64_t t_publish_ns;
  // Number of valid entries in `torque_nm`.
  uint32_t n_inputs;
  // Solver status code (`stance_controller::Status::code`; 0 = converged, also for non-MPC).
  uint32_t status;
  // Joint torques, N·m.
  double torque_nm[STANCE_MAX_INPUTS];
  // Newton iterations of the solve (0 for non-MPC controllers).
  uint32_t iterations;
  // Reserved, zero.
  uint32_t reserved;
  // Controller compute time, ns.
  uint64_t solve_ns;
  // Objective of the plan (NaN for non-MPC controllers).
  double objective;
} stance_torque_t;

// One named body parameter, SI (`mass_kg`, `inertia_kg_m2`, `com_height_m`,
// `gravity_m_s2`, ...: what `stance model SCENARIO` lists).
typedef struct {
  // NUL-terminated ASCII name.
  char name[32];
  // Its value, in the unit its name ends with.
  double value;
} stance_parameter_t;

// What a program taking one of the loop's places must match, SI unless a name says
// otherwise. Arrays hold `n_states` / `n_inputs` valid entries (the rest 0); matrices are
// row-major, entry `[i][j]` of row `i`.
typedef struct {
  // The scenario's name, NUL-terminated (cut to 63 bytes).
  char name[64];
  // 0: single inverted pendulum (`[θ, θ̇]`, input ankle torque); 1: ankle-hip double
  // pendulum (`[q1, q2, q̇1, q̇2]`, inputs ankle and hip torque); 2: ankle-hip with a
  // foot (the COP model of chapter 7).
  uint32_t model;
  // States of the model (2 or 4).
  uint32_t n_states;
  // Inputs (joint torques) of the model (1 or 2).
  uint32_t n_inputs;
  // 0: the nonlinear equations of motion (RK4, `substeps` per sample); 1: the
  // linearisation, stepped exactly with `a_discrete`, `b_discrete`.
  uint32_t linear;
  // Sampling interval δ, s: a plant ticks every `dt_s`.
  double dt_s;
  // Length of the run, s.
  double duration_s;
  // Ticks of the run, `round(duration_s / dt_s)`: a plant publishes measurements
  // `0 .. ticks-1`, then ends.
  uint64_t ticks;
  // RK4 sub-steps per sample of stance's own plant.
  uint32_t substeps;
  // Sensory delay in ticks, `round(sensory_delay_ms / 1000 / dt_s)`: a plant measures the
  // state this many ticks old.
  uint32_t sensory_delay_ticks;
  // Motor delay in ticks: a plant applies a torque this many ticks after its tick.
  uint32_t motor_delay_ticks;
  // Reserved, 0.
  uint32_t reserved;
  // Sensory delay, ms (as the scenario gives it).
  double sensory_delay_ms;
  // Motor delay, ms.
  double motor_delay_ms;
  // The run's random seed.
  uint64_t seed;
  // Initial state, SI (rad, rad/s).
  double initial_state[STANCE_MAX_STATES];
  // The largest joint torque, N·m (`INFINITY`: none): a plant saturates what it applies.
  double torque_limit_nm[STANCE_MAX_INPUTS];
  // Standard deviation of the white joint disturbance torque of each input, N·m (drawn
  // once per tick, held over it, added to the applied torque inside the body; not part of
  // a measurement's `applied_torque_nm`).
  double process_torque_std_nm[STANCE_MAX_INPUTS];
  // Standard deviation of the white noise added to each measured state, SI.
  double measurement_std[STANCE_MAX_STATES];
  // 1 when the scenario uses noise or actuation this struct does not describe (an
  // external coloured disturbance, sensory drift, motor noise, muscle activation
  // dynamics, a step in the noise): a program that leaves those out is another plant
  // than stance's (`stance model SCENARIO --json` gives them all).
  uint32_t more_noise;
  // Valid entries of `parameters`.
  uint32_t n_parameters;
  // Continuous-time linearisation about upright, `ẋ = A x + B u`.
  double a_continuous[STANCE_MAX_STATES][STANCE_MAX_STATES];
  // Its input matrix.
  double b_continuous[STANCE_MAX_STATES][STANCE_MAX_INPUTS];
  // Its zero-order-hold discretisation at `dt_s`, `x_{k+1} = A x_k + B u_k`.
  double a_discrete[STANCE_MAX_STATES][STANCE_MAX_STATES];
  // Its input matrix.
  double b_discrete[STANCE_MAX_STATES][STANCE_MAX_INPUTS];
  // The body's parameters by name, SI.
  stance_parameter_t parameters[STANCE_MAX_PARAMETERS];
} stance_scenario_t;

// One hop's last window.
typedef struct {
  // The hop's histogram name (`end_to_end`, `measurement_hop`, `solve`, ...), ASCII,
  // zero-padded; empty for an unused slot.
  uint8_t name[STANCE_HOP_NAME_LEN];
  // Values recorded in the window.
  uint64_t count;
  // Median over the window, ns (0 when `count` is 0).
  uint64_t p50_ns;
  // 99th percentile over the window, ns.
  uint64_t p99_ns;
  // Largest value in the window, ns.
  uint64_t max_ns;
} stance_hop_window_t;

// A process's live statistics (protocol v3, `stance.v3.Stats`).
typedef struct {
  // Sample number of this process's stats, from 0.
  uint64_t seq;
  // When the sample was published, ns (CLOCK_MONOTONIC).
  uint64_t t_publish_ns;
  // The publishing process.
  uint32_t pid;
  // [`Role`] code.
  uint32_t role;
  // 0 for the first process of its role, i for its i-th restart (`stance run --restart`).
  uint32_t incarnation;
  // Number of valid entries in `hops`.
  uint32_t n_hops;
  // Samples handled since start: ticks (plant), measurements (estimator), solves
  // (controller).
  uint64_t samples;
  // Samples handled in the last window.
  uint64_t window_samples;
  // Length of the last window, ns.
  uint64_t window_ns;
  // Deadline misses since start (the plant's count; the estimator's from the measurements'
  // `answered_seq`), or [`UNKNOWN`].
  uint64_t misses;
  // Miss events since start (a run of consecutive missed ticks is one), or [`UNKNOWN`].
  uint64_t miss_events;
  // Received samples refused since start (any reason, foreign publishers included).
  uint64_t rejected;
  // Solver statuses since start, indexed by status code (controller; zeros otherwise).
  uint64_t statuses[STANCE_MAX_STATUSES];
  // Median Newton iterations per solve over the last window (controller; 0 otherwise).
  uint32_t iterations_p50;
  // Most Newton iterations of one solve in the last window.
  uint32_t iterations_max;
  // The process's hops over the last window.
  stance_hop_window_t hops[STANCE_MAX_HOPS];
} stance_stats_t;

// A tunnel's state (protocol v3, `stance.v3.Link`), published when it changes and every
// [`HEARTBEAT_MS`] ms.
typedef struct {
  // Sample number, from 0.
  uint64_t seq;
  // When published, ns (CLOCK_MONOTONIC of this host).
  uint64_t t_publish_ns;
  // The tunnel's process id.
  uint32_t pid;
  // Zenoh peers the tunnel's session is connected to.
  uint32_t peers;
  // Channels (by [`bit`]) the far side offers: a process there holds a port on them.
  uint32_t remote;
  // Channels the tunnel has bridged (a bridge carries samples and events both ways).
  uint32_t bridged;
  // Channels the far side offers under another payload type (another protocol version):
  // never bridged, their samples never reach this side.
  uint32_t disputed;
  // Reserved, zero.
  uint32_t reserved;
} stance_link_t;









#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

// The protocol version of this library (3). Compare with the header's
// `STANCE_PROTOCOL_VERSION`; [`stance_peer_open`] does.
uint32_t stance_protocol_version(void);

// The message of the last error on this thread (an empty string when none). Valid until
// the next call of this library on this thread.
const char *stance_last_error(void);

// The name of a result code (`"STANCE_TIMEOUT"`), or `"unknown"`. Static storage.
const char *stance_result_name(int32_t result);

// `CLOCK_MONOTONIC` now, ns: the clock of every time field.
uint64_t stance_monotonic_ns(void);

// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (`clock_nanosleep`, `TIMER_ABSTIME`: no
// drift across ticks). [`STANCE_OK`] at the deadline (at once when it has passed), or
// [`STANCE_INTERRUPTED`] when a signal came first.
stance_result stance_sleep_until(uint64_t deadline_ns);

// Opens `role`'s place on the loop `instance` (the name given to `stance run --instance`):
// an iceoryx2 node `peer-<role>-<instance>`, the role's services (created with the loop's
// settings when this program is the first, as an external plant usually is) and ports.
// `header_version` is `STANCE_PROTOCOL_VERSION` as the program's header has it: another
// version than the library's is refused ([`STANCE_ERROR_VERSION`]). A service that exists
// with another payload type is refused ([`STANCE_ERROR_INCOMPATIBLE`]; the message names
// both). Joins the iceoryx2 domain named by `STANCE_DOMAIN` when it is set, as stance does.
// On success `*out` is the peer, to be closed with [`stance_peer_close`].
//
// # Safety
// `instance` is a NUL-terminated string; `out` points to writable storage for a pointer.
stance_result stance_peer_open(uint32_t role,
                               const char *instance,
                               uint32_t header_version,
                               stance_peer_t **out);

// Closes the peer: its ports leave the services (the launcher sees an external plant's
// publisher go: the end of the run). NULL is ignored.
//
// # Safety
// `peer` is NULL or was returned by [`stance_peer_open`] and not closed since.
void stance_peer_close(stance_peer_t *peer);

// Waits until the role's peers are on the services, or until `deadline_ns`
// (`CLOCK_MONOTONIC`): every channel the role takes has a publisher and every channel it
// publishes has a subscriber. A plant calls it before its first tick (the estimator and the
// controller are then there). Across a tunnel (`stance tunnel`), where the ports are the
// tunnel's as soon as it runs, a plant waits until the tunnel's link state says the far side
// offers the measurement and torque channels and both are bridged, as stance's plant does
// (docs/cross-host.md). Sleeps 1 ms between looks (no busy wait). [`STANCE_OK`],
// [`STANCE_TIMEOUT`] or [`STANCE_INTERRUPTED`].
//
// # Safety
// `peer` is a live peer.
stance_result stance_peer_wait_for_peers(stance_peer_t *peer, uint64_t deadline_ns);

// Waits until a sample is waiting on `channel` (one the role takes), or until
// `deadline_ns` (`CLOCK_MONOTONIC`; 0 looks without waiting, [`STANCE_FOREVER`] has no
// limit). Blocks on the channel's event (no busy wait). [`STANCE_OK`]: a sample is
// waiting (take it with `stance_peer_take_*`); [`STANCE_TIMEOUT`]; [`STANCE_END`]: the
// plant ended its run and nothing is left (measurement channel); [`STANCE_INTERRUPTED`]:
// a signal. A plant waits on the torque channel until its next tick's deadline, then
// takes the newest torque.
//
// # Safety
// `peer` is a live peer.
stance_result stance_peer_wait(stance_peer_t *peer, uint32_t channel, uint64_t deadline_ns);

// Publishes a copy of `*sample` on the measurement channel and wakes its receivers (event 1).
// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
//
// # Safety
// `peer` is a live peer; `sample` points to a valid payload.
stance_result stance_peer_publish_measurement(stance_peer_t *peer,
                                              const stance_measurement_t *sample);

// Takes the next (oldest) measurement waiting, from the loop's own publisher (samples of any
// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
// [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_measurement(stance_peer_t *peer, stance_measurement_t *out);

// Takes the newest measurement waiting (the older ones are dropped), into `*out`.
// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_newest_measurement(stance_peer_t *peer, stance_measurement_t *out);

// Publishes a copy of `*sample` on the estimate channel and wakes its receivers (event 1).
// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
//
// # Safety
// `peer` is a live peer; `sample` points to a valid payload.
stance_result stance_peer_publish_estimate(stance_peer_t *peer, const stance_estimate_t *sample);

// Takes the next (oldest) estimate waiting, from the loop's own publisher (samples of any
// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
// [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_estimate(stance_peer_t *peer, stance_estimate_t *out);

// Takes the newest estimate waiting (the older ones are dropped), into `*out`.
// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_newest_estimate(stance_peer_t *peer, stance_estimate_t *out);

// Publishes a copy of `*sample` on the torque channel and wakes its receivers (event 1).
// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
//
// # Safety
// `peer` is a live peer; `sample` points to a valid payload.
stance_result stance_peer_publish_torque(stance_peer_t *peer, const stance_torque_t *sample);

// Takes the next (oldest) torque waiting, from the loop's own publisher (samples of any
// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
// [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_torque(stance_peer_t *peer, stance_torque_t *out);

// Takes the newest torque waiting (the older ones are dropped), into `*out`.
// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
//
// # Safety
// `peer` is a live peer; `out` points to writable storage.
stance_result stance_peer_take_newest_torque(stance_peer_t *peer, stance_torque_t *out);

// A plant's end of run: sends the end-of-run event (id 3) on the measurement channel,
// after its last measurement. Across a tunnel it is how the far side learns the run is
// over (there the tunnel's ports stay). [`STANCE_ERROR_ROLE`] for the other roles.
//
// # Safety
// `peer` is a live peer.
stance_result stance_peer_end(stance_peer_t *peer);

// Whether the plant's end-of-run event has come (on the measurement channel: an estimator
// sees it; it stays true).
//
// # Safety
// `peer` is a live peer.
bool stance_peer_ended(stance_peer_t *peer);

// Whether a process attached to one of the peer's channels has died (killed, or crashed
// without closing its ports), by iceoryx2's node registry: the state of each node's
// process. (The dead-notifier event, id 2, is only a claim any process can send; this is
// the check.)
//
// # Safety
// `peer` is a live peer.
bool stance_peer_peer_died(stance_peer_t *peer);

// The number of publishers on `channel` now (an estimator's program sees the plant's
// publisher go at the end of its run), or -1 with an error message.
//
// # Safety
// `peer` is a live peer.
int64_t stance_peer_publishers(stance_peer_t *peer, uint32_t channel);

// The number of subscribers on `channel` now, or -1 with an error message.
//
// # Safety
// `peer` is a live peer.
int64_t stance_peer_subscribers(stance_peer_t *peer, uint32_t channel);

// Reads and validates the scenario at `path` into `*out`. [`STANCE_OK`], or
// [`STANCE_ERROR_SCENARIO`] with a message naming the file, the key, the value and what
// was expected. Give it the run directory's `scenario.toml`: it has every override of the
// run (`--rate-hz`, `--duration`) applied and every default written out.
//
// # Safety
// `path` is a NUL-terminated string; `out` points to writable storage.
stance_result stance_scenario_load(const char *path, stance_scenario_t *out);

// The parameter `name` of the scenario's body (`"mass_kg"`), or NaN when it has none of
// that name (or an argument is NULL).
//
// # Safety
// `scenario` points to a loaded scenario; `name` is a NUL-terminated string.
double stance_scenario_parameter(const stance_scenario_t *scenario, const char *name);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* STANCE_PEER_H */
