//! The stance loop protocol as a C library: a program in any language that calls C takes the
//! place of one of the loop's three processes (plant, estimator, controller).
//!
//! The header, `include/stance_peer.h`, is written from this crate by cbindgen (a test fails
//! when the committed header drifts from the source). Everything a program could get wrong
//! about the transport is inside: the service names, the services' settings (buffer, safe
//! overflow, history, ports, nodes), the payloads' iceoryx2 type names, the event ids, the
//! binding of a receiver to the loop's own publisher, the publish time stamp. What is left to
//! the program is the protocol itself (docs/protocol.md): which tick to answer, when.
//!
//! Each function returns a [`stance_result`]: 0 or a positive outcome (a timeout, an empty
//! buffer, the end of the run, a signal), or a negative error whose message
//! [`stance_last_error`] gives. No function panics across the boundary (a panic is an
//! internal error).
#![allow(non_camel_case_types)]
// Every `extern "C"` function checks its pointers for null; the rest of their safety
// contract (valid, aligned, live) is the caller's, as for any C API, and stated in the header.
#![allow(clippy::missing_safety_doc)]

mod ports;
mod scenario;

pub use scenario::{
    STANCE_MAX_PARAMETERS, stance_parameter_t, stance_scenario_load, stance_scenario_parameter,
    stance_scenario_t,
};

use ports::{Peer, Wait};
use stance_common::wire::messages::{Estimate, MAX_INPUTS, MAX_STATES, Measurement, Torque};
use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// The protocol version this library speaks (the `v3` of `stance.v3.Measurement`).
pub const STANCE_PROTOCOL_VERSION: u32 = 3;
/// Entries of a payload's state arrays (`y`, `x_control`, `x_now`); `n_states` are valid.
pub const STANCE_MAX_STATES: usize = 8;
/// Entries of a payload's input arrays (`applied_torque_nm`, `torque_nm`); `n_inputs` are valid.
pub const STANCE_MAX_INPUTS: usize = 4;
/// `answered_seq` of a tick no torque answered in time (a deadline miss), and of tick 0.
pub const STANCE_NO_ANSWER: u64 = u64::MAX;
/// `command_seq` of an estimate made before any torque was taken.
pub const STANCE_NO_COMMAND: u64 = u64::MAX;
/// Entries of `stance_stats_t::statuses` (one per solver status code).
pub const STANCE_MAX_STATUSES: usize = 8;
/// Entries of `stance_stats_t::hops`.
pub const STANCE_MAX_HOPS: usize = 4;
/// Bytes of a hop's name (ASCII, zero-padded).
pub const STANCE_HOP_NAME_LEN: usize = 24;
/// A deadline that never comes: wait without a time limit.
pub const STANCE_FOREVER: u64 = u64::MAX;

const _: () = {
    assert!(STANCE_PROTOCOL_VERSION == stance_common::wire::messages::PROTOCOL_VERSION);
    assert!(STANCE_MAX_STATES == MAX_STATES && STANCE_MAX_INPUTS == MAX_INPUTS);
    assert!(STANCE_NO_ANSWER == stance_common::wire::messages::NO_ANSWER);
    assert!(STANCE_NO_COMMAND == stance_common::wire::messages::NO_COMMAND);
    assert!(STANCE_MAX_STATUSES == stance_common::wire::stats::MAX_STATUSES);
    assert!(STANCE_MAX_HOPS == stance_common::wire::stats::MAX_HOPS);
    assert!(STANCE_HOP_NAME_LEN == stance_common::wire::stats::HOP_NAME_LEN);
};

/// What a call did. Zero and positive: it worked (and how); negative: an error, described
/// by [`stance_last_error`].
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum stance_result {
    /// Done.
    STANCE_OK = 0,
    /// The deadline passed with nothing to report (no sample; peers not there yet).
    STANCE_TIMEOUT = 1,
    /// Nothing is buffered on the channel (a take that found no sample).
    STANCE_EMPTY = 2,
    /// The plant ended its run (its end-of-run event came) and no sample is left to take.
    STANCE_END = 3,
    /// A signal (SIGINT, SIGTERM, ...) ended the wait early: check your stop flag.
    STANCE_INTERRUPTED = 4,
    /// A null pointer, an unknown role or channel, an instance name that is not one, a
    /// length field beyond the arrays.
    STANCE_ERROR_ARGUMENT = -1,
    /// The header the program was compiled with speaks another protocol version.
    STANCE_ERROR_VERSION = -2,
    /// The service exists with another payload (another protocol version or layout) or
    /// with settings this library cannot join; the message names both sides.
    STANCE_ERROR_INCOMPATIBLE = -3,
    /// Any other failure of the transport (iceoryx2), with its account.
    STANCE_ERROR_IPC = -4,
    /// The role does not take part in that channel that way (a plant publishing an
    /// estimate, a controller waiting for a measurement).
    STANCE_ERROR_ROLE = -5,
    /// The scenario file cannot be read or is not valid (the message names the file, the
    /// key, the value and what was expected).
    STANCE_ERROR_SCENARIO = -6,
    /// A defect of this library (a Rust panic, caught); please report it.
    STANCE_ERROR_INTERNAL = -7,
}
use stance_result::*;

/// The loop's three roles; the values are the roles' wire codes (`stance.v3.Stats::role`).
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum stance_role {
    /// Owns the clock: publishes measurements, takes torques.
    STANCE_PLANT = 0,
    /// Takes measurements and torques, publishes estimates.
    STANCE_ESTIMATOR = 1,
    /// Takes estimates, publishes torques.
    STANCE_CONTROLLER = 2,
}

/// The loop's three channels (`stance/<instance>/measurement`, `.../estimate`, `.../torque`).
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum stance_channel {
    /// Plant → estimator, `stance_measurement_t`.
    STANCE_MEASUREMENT = 0,
    /// Estimator → controller, `stance_estimate_t`.
    STANCE_ESTIMATE = 1,
    /// Controller → plant and estimator, `stance_torque_t`.
    STANCE_TORQUE = 2,
}

/// One program's place in one loop: its node, the ports of its role, what it has seen.
/// Opaque; use from one thread at a time.
pub struct stance_peer_t {
    inner: Peer,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Keeps `message` as this thread's last error and returns `code`.
pub(crate) fn fail(code: stance_result, message: impl Into<String>) -> stance_result {
    let text = message.into().replace('\0', " ");
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(text).unwrap_or_default());
    code
}

/// Runs `f`, turning a panic into [`STANCE_ERROR_INTERNAL`].
fn guard(f: impl FnOnce() -> stance_result) -> stance_result {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let what = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        fail(
            STANCE_ERROR_INTERNAL,
            format!("stance_peer: internal error: {what}"),
        )
    })
}

/// # Safety
/// `p` is null or points to a live peer.
unsafe fn peer<'a>(p: *mut stance_peer_t) -> Result<&'a mut Peer, stance_result> {
    // SAFETY: the caller's contract.
    unsafe { p.as_mut() }
        .map(|p| &mut p.inner)
        .ok_or_else(|| fail(STANCE_ERROR_ARGUMENT, "stance_peer: the peer is NULL"))
}

fn channel(code: u32) -> Result<stance_channel, stance_result> {
    match code {
        0 => Ok(stance_channel::STANCE_MEASUREMENT),
        1 => Ok(stance_channel::STANCE_ESTIMATE),
        2 => Ok(stance_channel::STANCE_TORQUE),
        _ => Err(fail(
            STANCE_ERROR_ARGUMENT,
            format!(
                "stance_peer: channel {code}: expected STANCE_MEASUREMENT (0), STANCE_ESTIMATE (1) or STANCE_TORQUE (2)"
            ),
        )),
    }
}

fn merge(r: Result<stance_result, stance_result>) -> stance_result {
    r.unwrap_or_else(|e| e)
}

/// The protocol version of this library (3). Compare with the header's
/// `STANCE_PROTOCOL_VERSION`; [`stance_peer_open`] does.
#[unsafe(no_mangle)]
pub extern "C" fn stance_protocol_version() -> u32 {
    STANCE_PROTOCOL_VERSION
}

/// The message of the last error on this thread (an empty string when none). Valid until
/// the next call of this library on this thread.
#[unsafe(no_mangle)]
pub extern "C" fn stance_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The name of a result code (`"STANCE_TIMEOUT"`), or `"unknown"`. Static storage.
#[unsafe(no_mangle)]
pub extern "C" fn stance_result_name(result: i32) -> *const c_char {
    let name: &'static CStr = match result {
        0 => c"STANCE_OK",
        1 => c"STANCE_TIMEOUT",
        2 => c"STANCE_EMPTY",
        3 => c"STANCE_END",
        4 => c"STANCE_INTERRUPTED",
        -1 => c"STANCE_ERROR_ARGUMENT",
        -2 => c"STANCE_ERROR_VERSION",
        -3 => c"STANCE_ERROR_INCOMPATIBLE",
        -4 => c"STANCE_ERROR_IPC",
        -5 => c"STANCE_ERROR_ROLE",
        -6 => c"STANCE_ERROR_SCENARIO",
        -7 => c"STANCE_ERROR_INTERNAL",
        _ => c"unknown",
    };
    name.as_ptr()
}

/// `CLOCK_MONOTONIC` now, ns: the clock of every time field.
#[unsafe(no_mangle)]
pub extern "C" fn stance_monotonic_ns() -> u64 {
    stance_common::clock::monotonic_ns()
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (`clock_nanosleep`, `TIMER_ABSTIME`: no
/// drift across ticks). [`STANCE_OK`] at the deadline (at once when it has passed), or
/// [`STANCE_INTERRUPTED`] when a signal came first.
#[unsafe(no_mangle)]
pub extern "C" fn stance_sleep_until(deadline_ns: u64) -> stance_result {
    match stance_common::clock::sleep_until_once(deadline_ns) {
        0 => STANCE_OK,
        libc::EINTR => STANCE_INTERRUPTED,
        e => fail(
            STANCE_ERROR_ARGUMENT,
            format!("stance_sleep_until({deadline_ns}): clock_nanosleep failed with errno {e}"),
        ),
    }
}

/// Opens `role`'s place on the loop `instance` (the name given to `stance run --instance`):
/// an iceoryx2 node `peer-<role>-<instance>`, the role's services (created with the loop's
/// settings when this program is the first, as an external plant usually is) and ports.
/// `header_version` is `STANCE_PROTOCOL_VERSION` as the program's header has it: another
/// version than the library's is refused ([`STANCE_ERROR_VERSION`]). A service that exists
/// with another payload type is refused ([`STANCE_ERROR_INCOMPATIBLE`]; the message names
/// both). Joins the iceoryx2 domain named by `STANCE_DOMAIN` when it is set, as stance does.
/// On success `*out` is the peer, to be closed with [`stance_peer_close`].
///
/// # Safety
/// `instance` is a NUL-terminated string; `out` points to writable storage for a pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_open(
    role: u32,
    instance: *const c_char,
    header_version: u32,
    out: *mut *mut stance_peer_t,
) -> stance_result {
    guard(|| {
        if out.is_null() || instance.is_null() {
            return fail(
                STANCE_ERROR_ARGUMENT,
                "stance_peer_open: `instance` and `out` must not be NULL",
            );
        }
        // SAFETY: checked non-null; NUL-terminated by the caller's contract.
        let instance = unsafe { CStr::from_ptr(instance) }.to_string_lossy();
        if header_version != STANCE_PROTOCOL_VERSION {
            return fail(
                STANCE_ERROR_VERSION,
                format!(
                    "stance_peer_open: the program's header speaks protocol version {header_version}, this library version {STANCE_PROTOCOL_VERSION} (rebuild against the library's own stance_peer.h)"
                ),
            );
        }
        match Peer::open(role, &instance) {
            Ok(inner) => {
                // SAFETY: checked non-null, writable by the caller's contract.
                unsafe { *out = Box::into_raw(Box::new(stance_peer_t { inner })) };
                STANCE_OK
            }
            Err(e) => e,
        }
    })
}

/// Closes the peer: its ports leave the services (the launcher sees an external plant's
/// publisher go: the end of the run). NULL is ignored.
///
/// # Safety
/// `peer` is NULL or was returned by [`stance_peer_open`] and not closed since.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_close(peer: *mut stance_peer_t) {
    if !peer.is_null() {
        // SAFETY: the caller's contract: a live peer from `stance_peer_open`.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(peer) })));
    }
}

/// Waits until the role's peers are on the services, or until `deadline_ns`
/// (`CLOCK_MONOTONIC`): every channel the role takes has a publisher and every channel it
/// publishes has a subscriber. A plant calls it before its first tick (the estimator and the
/// controller are then there). Across a tunnel (`stance tunnel`), where the ports are the
/// tunnel's as soon as it runs, a plant waits until the tunnel's link state says the far side
/// offers the measurement and torque channels and both are bridged, as stance's plant does
/// (docs/cross-host.md). Sleeps 1 ms between looks (no busy wait). [`STANCE_OK`],
/// [`STANCE_TIMEOUT`] or [`STANCE_INTERRUPTED`].
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_wait_for_peers(
    peer: *mut stance_peer_t,
    deadline_ns: u64,
) -> stance_result {
    guard(|| merge(unsafe { self::peer(peer) }.map(|p| p.wait_for_peers(deadline_ns))))
}

/// Waits until a sample is waiting on `channel` (one the role takes), or until
/// `deadline_ns` (`CLOCK_MONOTONIC`; 0 looks without waiting, [`STANCE_FOREVER`] has no
/// limit). Blocks on the channel's event (no busy wait). [`STANCE_OK`]: a sample is
/// waiting (take it with `stance_peer_take_*`); [`STANCE_TIMEOUT`]; [`STANCE_END`]: the
/// plant ended its run and nothing is left (measurement channel); [`STANCE_INTERRUPTED`]:
/// a signal. A plant waits on the torque channel until its next tick's deadline, then
/// takes the newest torque.
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_wait(
    peer: *mut stance_peer_t,
    channel: u32,
    deadline_ns: u64,
) -> stance_result {
    guard(|| {
        merge((|| {
            let p = unsafe { self::peer(peer) }?;
            p.wait(self::channel(channel)?, deadline_ns)
        })())
    })
}

/// Publishes a copy of `*sample` on the measurement channel and wakes its receivers (event 1).
/// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
/// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
///
/// # Safety
/// `peer` is a live peer; `sample` points to a valid payload.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_publish_measurement(
    peer: *mut stance_peer_t,
    sample: *const Measurement,
) -> stance_result {
    guard(|| merge(publish(peer, sample)))
}

/// Takes the next (oldest) measurement waiting, from the loop's own publisher (samples of any
/// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
/// [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_measurement(
    peer: *mut stance_peer_t,
    out: *mut Measurement,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Next)))
}

/// Takes the newest measurement waiting (the older ones are dropped), into `*out`.
/// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_newest_measurement(
    peer: *mut stance_peer_t,
    out: *mut Measurement,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Newest)))
}

/// Publishes a copy of `*sample` on the estimate channel and wakes its receivers (event 1).
/// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
/// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
///
/// # Safety
/// `peer` is a live peer; `sample` points to a valid payload.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_publish_estimate(
    peer: *mut stance_peer_t,
    sample: *const Estimate,
) -> stance_result {
    guard(|| merge(publish(peer, sample)))
}

/// Takes the next (oldest) estimate waiting, from the loop's own publisher (samples of any
/// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
/// [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_estimate(
    peer: *mut stance_peer_t,
    out: *mut Estimate,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Next)))
}

/// Takes the newest estimate waiting (the older ones are dropped), into `*out`.
/// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_newest_estimate(
    peer: *mut stance_peer_t,
    out: *mut Estimate,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Newest)))
}

/// Publishes a copy of `*sample` on the torque channel and wakes its receivers (event 1).
/// The library stamps `t_publish_ns` (now, `CLOCK_MONOTONIC`); the rest is sent as given.
/// A length field beyond the arrays is refused ([`STANCE_ERROR_ARGUMENT`]).
///
/// # Safety
/// `peer` is a live peer; `sample` points to a valid payload.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_publish_torque(
    peer: *mut stance_peer_t,
    sample: *const Torque,
) -> stance_result {
    guard(|| merge(publish(peer, sample)))
}

/// Takes the next (oldest) torque waiting, from the loop's own publisher (samples of any
/// other publisher are dropped: docs/protocol.md), into `*out`. [`STANCE_OK`] or
/// [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_torque(
    peer: *mut stance_peer_t,
    out: *mut Torque,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Next)))
}

/// Takes the newest torque waiting (the older ones are dropped), into `*out`.
/// [`STANCE_OK`] or [`STANCE_EMPTY`]; never blocks.
///
/// # Safety
/// `peer` is a live peer; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_take_newest_torque(
    peer: *mut stance_peer_t,
    out: *mut Torque,
) -> stance_result {
    guard(|| merge(take(peer, out, Wait::Newest)))
}

fn publish<T: ports::Payload>(
    peer: *mut stance_peer_t,
    sample: *const T,
) -> Result<stance_result, stance_result> {
    // SAFETY: the exported functions' contract.
    let p = unsafe { self::peer(peer) }?;
    // SAFETY: the exported functions' contract.
    let s = unsafe { sample.as_ref() }.ok_or_else(|| {
        fail(
            STANCE_ERROR_ARGUMENT,
            "stance_peer_publish: the sample is NULL",
        )
    })?;
    p.publish(*s)
}

fn take<T: ports::Payload>(
    peer: *mut stance_peer_t,
    out: *mut T,
    which: Wait,
) -> Result<stance_result, stance_result> {
    // SAFETY: the exported functions' contract.
    let p = unsafe { self::peer(peer) }?;
    if out.is_null() {
        return Err(fail(
            STANCE_ERROR_ARGUMENT,
            "stance_peer_take: `out` is NULL",
        ));
    }
    Ok(match p.take::<T>(which)? {
        Some(s) => {
            // SAFETY: checked non-null; writable by the caller's contract.
            unsafe { out.write(s) };
            STANCE_OK
        }
        None => STANCE_EMPTY,
    })
}

/// A plant's end of run: sends the end-of-run event (id 3) on the measurement channel,
/// after its last measurement. Across a tunnel it is how the far side learns the run is
/// over (there the tunnel's ports stay). [`STANCE_ERROR_ROLE`] for the other roles.
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_end(peer: *mut stance_peer_t) -> stance_result {
    guard(|| merge(unsafe { self::peer(peer) }.and_then(|p| p.end())))
}

/// Whether the plant's end-of-run event has come (on the measurement channel: an estimator
/// sees it; it stays true).
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_ended(peer: *mut stance_peer_t) -> bool {
    // SAFETY: the caller's contract.
    unsafe { peer.as_ref() }.is_some_and(|p| p.inner.ended())
}

/// Whether a process attached to one of the peer's channels has died (killed, or crashed
/// without closing its ports), by iceoryx2's node registry: the state of each node's
/// process. (The dead-notifier event, id 2, is only a claim any process can send; this is
/// the check.)
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_peer_died(peer: *mut stance_peer_t) -> bool {
    // SAFETY: the caller's contract.
    unsafe { peer.as_ref() }.is_some_and(|p| p.inner.peer_died())
}

/// The number of publishers on `channel` now (an estimator's program sees the plant's
/// publisher go at the end of its run), or -1 with an error message.
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_publishers(peer: *mut stance_peer_t, channel: u32) -> i64 {
    ports_count(peer, channel, true)
}

/// The number of subscribers on `channel` now, or -1 with an error message.
///
/// # Safety
/// `peer` is a live peer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_peer_subscribers(peer: *mut stance_peer_t, channel: u32) -> i64 {
    ports_count(peer, channel, false)
}

fn ports_count(peer: *mut stance_peer_t, channel: u32, publishers: bool) -> i64 {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the exported functions' contract.
        let p = unsafe { self::peer(peer) }?;
        Ok::<_, stance_result>(p.count(self::channel(channel)?, publishers)? as i64)
    }));
    match r {
        Ok(Ok(n)) => n,
        Ok(Err(_)) => -1,
        Err(_) => {
            fail(STANCE_ERROR_INTERNAL, "stance_peer: internal error");
            -1
        }
    }
}
