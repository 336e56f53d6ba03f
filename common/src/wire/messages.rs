//! The payloads exchanged over the loop's three channels.
//!
//! Plain data: `#[repr(C)]`, `Copy`, fixed-size `[f64; MAX]` arrays with a length field, a
//! sequence number, `t_sample_ns` (the tick a sample belongs to) and `t_publish_ns`, both
//! `CLOCK_MONOTONIC` in ns. Each type carries an explicit, versioned iceoryx2 type name, so a
//! program in another language (or a differently built binary) with the same layout matches,
//! and one with another version is refused when it opens the service. Units are in the field
//! names. `docs/protocol.md` documents the layout byte by byte.

use iceoryx2::prelude::ZeroCopySend;
use nalgebra::SVector;

/// Protocol version carried in every type name.
pub const PROTOCOL_VERSION: u32 = 3;
/// Largest state dimension a message holds.
pub const MAX_STATES: usize = 8;
/// Largest input dimension a message holds.
pub const MAX_INPUTS: usize = 4;

/// Plant → estimator, once per tick `seq = k` at `t_k`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("stance.v3.Measurement")]
pub struct Measurement {
    /// Tick index k.
    pub seq: u64,
    /// Scheduled time of tick k, ns (CLOCK_MONOTONIC in real time; `k·δ` in lockstep).
    pub t_sample_ns: u64,
    /// When the sample was published, ns (CLOCK_MONOTONIC).
    pub t_publish_ns: u64,
    /// Number of valid entries in `y`.
    pub n_states: u32,
    /// Number of valid entries in `applied_torque_nm`.
    pub n_inputs: u32,
    /// Measured state (sensory-delayed and noisy), SI units, model state order.
    pub y: [f64; MAX_STATES],
    /// Torque the plant applies over `[t_k, t_{k+1})`, N·m.
    pub applied_torque_nm: [f64; MAX_INPUTS],
    /// The `seq` of the torque that answered tick `k-1` in time (it is `k-1`), or
    /// [`NO_ANSWER`] when none did: tick `k > 0` was a deadline miss (the plant held its last
    /// torque or applied its fallback). [`NO_ANSWER`] at tick 0. Since protocol v2: receivers
    /// count misses from this without the plant's own table.
    pub answered_seq: u64,
}

/// `answered_seq` of a tick no torque answered in time (and of tick 0).
pub const NO_ANSWER: u64 = u64::MAX;

impl Measurement {
    /// Tick `seq` was a deadline miss: no torque answered tick `seq - 1` in time.
    pub fn missed(&self) -> bool {
        self.seq > 0 && self.answered_seq != self.seq - 1
    }

    /// The measured outputs `y` of a model with `N` states, SI.
    pub fn outputs<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_column_slice(&self.y[..N])
    }

    /// The torque applied at this tick, N·m, for `N` inputs.
    pub fn applied<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_column_slice(&self.applied_torque_nm[..N])
    }

    /// Sets the outputs and the applied torque (the valid lengths stay as they are).
    pub fn set<const NX: usize, const NU: usize>(
        &mut self,
        y: &SVector<f64, NX>,
        applied: &SVector<f64, NU>,
    ) {
        self.y[..NX].copy_from_slice(y.as_slice());
        self.applied_torque_nm[..NU].copy_from_slice(applied.as_slice());
    }
}

/// Estimator → controller, answering measurement `seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("stance.v3.Estimate")]
pub struct Estimate {
    /// Tick index k of the measurement this answers.
    pub seq: u64,
    /// `t_sample_ns` of that measurement.
    pub t_sample_ns: u64,
    /// When the estimate was published, ns.
    pub t_publish_ns: u64,
    /// Number of valid entries in the state arrays.
    pub n_states: u32,
    /// Measurements the filter took since the previous published estimate, this one's
    /// included: 1, or more when several were waiting (which ones: `update_mask`). 0 = not
    /// told (a program that does not count).
    pub updates: u32,
    /// Predicted state at the tick where the answering torque takes effect,
    /// `x̂_{k+1+n_m | k}`, SI.
    pub x_control: [f64; MAX_STATES],
    /// Estimate of the current state `x̂_{k | k}`, SI.
    pub x_now: [f64; MAX_STATES],
    /// Estimator compute time for this sample, ns.
    pub compute_ns: u64,
    /// The tick answered by the newest command (torque) the filter had taken, as its
    /// efference copy, when it made this estimate; [`NO_COMMAND`] when it had taken none (or
    /// does not say). Which torques reached the estimator before its wake is a matter of
    /// timing; this says it exactly, so `stance replay` gives a fresh estimator the same
    /// commands. New in protocol v3.
    pub command_seq: u64,
    /// Which measurements the `updates` were: bit `i` set when the filter took measurement
    /// `seq − i` since the previous published estimate (bit 0, this one, always). Usually
    /// the low `updates` bits, but a receive buffer that overflows while the estimator drains
    /// it leaves a gap. 0 = not told (a program that does not say, or updates spanning more
    /// than 64 ticks). What `stance replay` needs to feed a fresh estimator exactly the
    /// measurements the live one took. New in protocol v3.
    pub update_mask: u64,
}

impl Estimate {
    /// The state the answering torque is for, `x̂_{k+1+n_m | k}`, for `N` states, SI.
    pub fn control_state<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_column_slice(&self.x_control[..N])
    }

    /// The estimate of the current state, `x̂_{k | k}`, SI.
    pub fn current_state<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_column_slice(&self.x_now[..N])
    }

    /// Sets both states.
    pub fn set_states<const N: usize>(&mut self, control: &SVector<f64, N>, now: &SVector<f64, N>) {
        self.x_control[..N].copy_from_slice(control.as_slice());
        self.x_now[..N].copy_from_slice(now.as_slice());
    }
}

/// `command_seq` of an estimate made before any command was taken (or by a program that
/// does not say).
pub const NO_COMMAND: u64 = u64::MAX;

/// Controller → plant (and estimator, as efference copy), answering tick `seq`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("stance.v3.Torque")]
pub struct Torque {
    /// Tick index k this torque answers; the plant applies it from `t_{k+1}` (plus motor delay).
    pub seq: u64,
    /// `t_sample_ns` of tick k.
    pub t_sample_ns: u64,
    /// When the torque was published, ns.
    pub t_publish_ns: u64,
    /// Number of valid entries in `torque_nm`.
    pub n_inputs: u32,
    /// Solver status code (`stance_controller::Status::code`; 0 = converged, also for non-MPC).
    pub status: u32,
    /// Joint torques, N·m.
    pub torque_nm: [f64; MAX_INPUTS],
    /// Newton iterations of the solve (0 for non-MPC controllers).
    pub iterations: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Controller compute time, ns.
    pub solve_ns: u64,
    /// Objective of the plan (NaN for non-MPC controllers).
    pub objective: f64,
}

impl Torque {
    /// The joint torques, N·m, for `N` inputs.
    pub fn command<const N: usize>(&self) -> SVector<f64, N> {
        SVector::from_column_slice(&self.torque_nm[..N])
    }

    /// Sets the joint torques.
    pub fn set_command<const N: usize>(&mut self, u: &SVector<f64, N>) {
        self.torque_nm[..N].copy_from_slice(u.as_slice());
    }
}

/// Why a received sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// A NaN or infinity in a value field.
    NonFinite,
    /// A length field beyond the array or different from the model's.
    BadLength,
    /// A sequence number not newer than the last accepted one.
    OutOfOrder,
    /// A `t_publish_ns` later than the receiver's clock (beyond a 1 s tolerance).
    FutureTimestamp,
    /// A `t_sample_ns` after the sample's own `t_publish_ns` (a sample is published after the
    /// tick it belongs to), or more than [`MAX_SAMPLE_AGE_NS`] before it.
    BadSampleTime,
    /// A finite value no body can have: a state or an applied torque beyond the scenario's
    /// physical bounds ([`crate::limits::Plausible`]). Checked by the estimator on
    /// measurements and by the controller on estimates.
    Implausible,
}

/// The longest a sample may travel from its tick (`t_sample_ns`) to its publication
/// (`t_publish_ns`): 10 s, the lockstep plant's patience for one answer (in real time any
/// answer this old missed its deadline long ago).
pub const MAX_SAMPLE_AGE_NS: u64 = 10_000_000_000;

impl Reject {
    /// Every kind, in a fixed order.
    pub const ALL: [Reject; 6] = [
        Reject::NonFinite,
        Reject::BadLength,
        Reject::OutOfOrder,
        Reject::FutureTimestamp,
        Reject::BadSampleTime,
        Reject::Implausible,
    ];
    /// `snake_case` name.
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::NonFinite => "non_finite",
            Reject::BadLength => "bad_length",
            Reject::OutOfOrder => "out_of_order",
            Reject::FutureTimestamp => "future_timestamp",
            Reject::BadSampleTime => "bad_sample_time",
            Reject::Implausible => "implausible",
        }
    }
}

/// The newest accepted `seq` of one channel, with the resynchronisation rule: after
/// [`RESYNC_AFTER`] samples in a row refused as out of order, the next valid sample is
/// accepted whatever its `seq` (and counted as a resync). One sample with a `seq` far ahead
/// (a program's bug, a restarted peer counting from 0) then costs at most that many samples,
/// never the rest of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<u64>,
    out_of_order_in_a_row: u32,
    resyncs: u64,
}

/// Out-of-order refusals in a row after which a channel resynchronises.
pub const RESYNC_AFTER: u32 = 3;

impl SeqTracker {
    /// The newest accepted `seq` to check the next sample against (`None`: any is newer).
    pub fn last(&self) -> Option<u64> {
        self.last
    }
    /// A sample with `seq` was accepted.
    pub fn accepted(&mut self, seq: u64) {
        self.last = Some(seq);
        self.out_of_order_in_a_row = 0;
    }
    /// A sample was refused with `r`.
    pub fn refused(&mut self, r: Reject) {
        if r != Reject::OutOfOrder {
            return;
        }
        self.out_of_order_in_a_row += 1;
        if self.out_of_order_in_a_row >= RESYNC_AFTER {
            self.last = None;
            self.out_of_order_in_a_row = 0;
            self.resyncs += 1;
        }
    }
    /// Resynchronisations so far.
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }

    /// The receiver's verdict on sample `seq`: an accepted one becomes the newest, a refused
    /// one is counted by kind in `rejects` (and may resynchronise). Whether it was accepted.
    pub fn admit(
        &mut self,
        seq: u64,
        verdict: Result<(), Reject>,
        rejects: &mut RejectCounts,
    ) -> bool {
        match verdict {
            Ok(()) => {
                self.accepted(seq);
                true
            }
            Err(r) => {
                rejects.count(r);
                self.refused(r);
                false
            }
        }
    }
}

/// Counts of refused samples, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectCounts(pub [u64; Reject::ALL.len()]);

impl RejectCounts {
    /// The counts by kind, with the samples of a foreign publisher (dropped by the receiver
    /// before any check, `services::Receiver`), as a JSON object
    /// (`{"non_finite": 0, ..., "foreign_publisher": 0}`).
    pub fn to_json(&self, foreign_publisher: u64) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        for (i, k) in Reject::ALL.iter().enumerate() {
            m.insert(k.as_str().into(), self.0[i].into());
        }
        m.insert("foreign_publisher".into(), foreign_publisher.into());
        serde_json::Value::Object(m)
    }

    /// Refusals of every kind.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// Counts one refusal.
    pub fn count(&mut self, r: Reject) {
        self.0[Reject::ALL.iter().position(|k| *k == r).unwrap_or(0)] += 1;
    }
}

const FUTURE_TOLERANCE_NS: u64 = 1_000_000_000;

/// `t_sample_ns` no later than `t_publish_ns` and at most [`MAX_SAMPLE_AGE_NS`] before it
/// (checked arithmetic: any `u64` is safe here).
fn check_sample_time(t_sample_ns: u64, t_publish_ns: u64) -> Result<(), Reject> {
    match t_publish_ns.checked_sub(t_sample_ns) {
        Some(age) if age <= MAX_SAMPLE_AGE_NS => Ok(()),
        _ => Err(Reject::BadSampleTime),
    }
}

fn check_common(
    seq: u64,
    last: Option<u64>,
    t_publish_ns: u64,
    now_ns: u64,
    values: &[f64],
) -> Result<(), Reject> {
    if values.iter().any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite);
    }
    if let Some(l) = last
        && seq <= l
    {
        return Err(Reject::OutOfOrder);
    }
    if t_publish_ns > now_ns.saturating_add(FUTURE_TOLERANCE_NS) {
        return Err(Reject::FutureTimestamp);
    }
    Ok(())
}

impl Measurement {
    /// Checks a received measurement against the model's sizes and the last accepted `seq`.
    pub fn check(
        &self,
        nx: usize,
        nu: usize,
        last: Option<u64>,
        now_ns: u64,
    ) -> Result<(), Reject> {
        if self.n_states as usize != nx
            || self.n_inputs as usize != nu
            || nx > MAX_STATES
            || nu > MAX_INPUTS
        {
            return Err(Reject::BadLength);
        }
        check_common(self.seq, last, self.t_publish_ns, now_ns, &self.y[..nx])?;
        check_common(self.seq, None, 0, now_ns, &self.applied_torque_nm[..nu])?;
        check_sample_time(self.t_sample_ns, self.t_publish_ns)
    }
}

/// Builds an estimate's `updates` and `update_mask` from the measurements a wake takes, in
/// increasing `seq`. No allocation.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateMask {
    newest: Option<u64>,
    mask: u64,
    count: u32,
    spans_more: bool,
}

impl UpdateMask {
    /// Measurement `seq` was taken (after every earlier one of this wake).
    pub fn took(&mut self, seq: u64) {
        match self.newest {
            Some(p) if seq > p => {
                let d = seq - p;
                if d >= 64 || self.mask.leading_zeros() < d as u32 {
                    self.spans_more = true;
                    self.mask = 0;
                } else {
                    self.mask <<= d;
                }
            }
            Some(_) => self.spans_more = true,
            None => {}
        }
        self.mask |= 1;
        self.newest = Some(seq);
        self.count += 1;
    }
    /// The measurements taken so far (`updates`).
    pub fn count(&self) -> u32 {
        self.count
    }
    /// The mask so far (0 when the takes span more than 64 ticks or went backwards).
    pub fn mask(&self) -> u64 {
        if self.spans_more { 0 } else { self.mask }
    }
    /// Starts the next estimate's mask.
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

/// The measurement `seq`s an `update_mask` names for an estimate of `seq`, oldest first.
pub fn masked_seqs(seq: u64, mask: u64) -> impl Iterator<Item = u64> {
    (0..64u64)
        .rev()
        .filter(move |i| mask >> i & 1 == 1 && *i <= seq)
        .map(move |i| seq - i)
}

impl Estimate {
    /// Checks a received estimate.
    pub fn check(&self, nx: usize, last: Option<u64>, now_ns: u64) -> Result<(), Reject> {
        if self.n_states as usize != nx || nx > MAX_STATES {
            return Err(Reject::BadLength);
        }
        check_common(
            self.seq,
            last,
            self.t_publish_ns,
            now_ns,
            &self.x_control[..nx],
        )?;
        check_common(self.seq, None, 0, now_ns, &self.x_now[..nx])?;
        check_sample_time(self.t_sample_ns, self.t_publish_ns)
    }
}

impl Torque {
    /// Checks a received torque.
    pub fn check(&self, nu: usize, last: Option<u64>, now_ns: u64) -> Result<(), Reject> {
        if self.n_inputs as usize != nu || nu > MAX_INPUTS {
            return Err(Reject::BadLength);
        }
        check_common(
            self.seq,
            last,
            self.t_publish_ns,
            now_ns,
            &self.torque_nm[..nu],
        )?;
        check_sample_time(self.t_sample_ns, self.t_publish_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::monotonic_ns;

    #[test]
    fn admission_counts_refusals_by_kind_and_resynchronises_on_out_of_order_ones() {
        let (mut t, mut r) = (SeqTracker::default(), RejectCounts::default());
        assert!(t.admit(10, Ok(()), &mut r));
        assert!(!t.admit(11, Err(Reject::NonFinite), &mut r));
        assert_eq!(t.last(), Some(10), "a refused sample is not the newest");
        for _ in 0..RESYNC_AFTER {
            assert!(!t.admit(3, Err(Reject::OutOfOrder), &mut r));
        }
        assert_eq!((t.last(), t.resyncs()), (None, 1));
        assert!(t.admit(4, Ok(()), &mut r));
        assert_eq!(r.total(), 1 + u64::from(RESYNC_AFTER));
        assert_eq!(
            r.0[Reject::ALL
                .iter()
                .position(|k| *k == Reject::OutOfOrder)
                .unwrap()],
            3
        );
    }

    #[test]
    fn vectors_are_the_valid_prefix_of_the_arrays_both_ways() {
        let mut m = meas();
        m.y = [1.0, 2.0, 3.0, 4.0, 9.0, 9.0, 9.0, 9.0];
        m.applied_torque_nm[..2].copy_from_slice(&[5.0, 6.0]);
        assert_eq!(m.outputs::<2>(), SVector::<f64, 2>::new(1.0, 2.0));
        assert_eq!(m.outputs::<4>(), SVector::<f64, 4>::new(1.0, 2.0, 3.0, 4.0));
        assert_eq!(m.applied::<1>()[0], 5.0);
        m.set(
            &SVector::<f64, 2>::new(-1.0, -2.0),
            &SVector::<f64, 1>::new(-5.0),
        );
        assert_eq!(&m.y[..3], &[-1.0, -2.0, 3.0]);
        assert_eq!(&m.applied_torque_nm[..2], &[-5.0, 6.0]);

        let mut t = Torque {
            seq: 0,
            t_sample_ns: 0,
            t_publish_ns: 0,
            n_inputs: 2,
            status: 0,
            torque_nm: [7.0; MAX_INPUTS],
            iterations: 0,
            reserved: 0,
            solve_ns: 0,
            objective: 0.0,
        };
        t.set_command(&SVector::<f64, 1>::new(1.5));
        assert_eq!(t.command::<2>(), SVector::<f64, 2>::new(1.5, 7.0));

        let mut e = Estimate {
            seq: 0,
            t_sample_ns: 0,
            t_publish_ns: 0,
            n_states: 2,
            updates: 1,
            x_control: [0.0; MAX_STATES],
            x_now: [0.0; MAX_STATES],
            compute_ns: 0,
            command_seq: NO_COMMAND,
            update_mask: 1,
        };
        e.set_states(
            &SVector::<f64, 2>::new(1.0, 2.0),
            &SVector::<f64, 2>::new(3.0, 4.0),
        );
        assert_eq!(e.control_state::<2>(), SVector::<f64, 2>::new(1.0, 2.0));
        assert_eq!(e.current_state::<2>(), SVector::<f64, 2>::new(3.0, 4.0));
        assert_eq!(e.x_control[2], 0.0);
    }

    fn meas() -> Measurement {
        Measurement {
            seq: 5,
            t_sample_ns: 1,
            t_publish_ns: 1,
            n_states: 2,
            n_inputs: 1,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
            answered_seq: 4,
        }
    }

    #[test]
    fn one_sample_far_ahead_costs_a_few_samples_not_the_channel() {
        let now = monotonic_ns();
        let mut t = SeqTracker::default();
        let mut accepted = vec![];
        // Real samples 0..10, one rogue-ish seq far ahead after 3.
        let seqs = [0, 1, 2, 3, u64::MAX / 2, 4, 5, 6, 7, 8, 9];
        for s in seqs {
            let m = Measurement { seq: s, ..meas() };
            match m.check(2, 1, t.last(), now) {
                Ok(()) => {
                    t.accepted(s);
                    accepted.push(s);
                }
                Err(r) => t.refused(r),
            }
        }
        // 4, 5, 6 refused (out of order against the far one), then a resync: 7 onwards.
        assert_eq!(accepted, vec![0, 1, 2, 3, u64::MAX / 2, 7, 8, 9]);
        assert_eq!(t.resyncs(), 1);
    }

    #[test]
    fn a_measurement_says_whether_its_tick_was_missed() {
        assert!(!meas().missed());
        let m = Measurement {
            answered_seq: NO_ANSWER,
            ..meas()
        };
        assert!(m.missed());
        let m = Measurement {
            answered_seq: 2,
            ..meas()
        };
        assert!(m.missed(), "an older answer is a miss");
        let first = Measurement {
            seq: 0,
            answered_seq: NO_ANSWER,
            ..meas()
        };
        assert!(!first.missed(), "tick 0 answers nothing");
    }

    #[test]
    fn bad_samples_are_refused_by_kind() {
        let now = monotonic_ns();
        assert_eq!(meas().check(2, 1, Some(4), now), Ok(()));
        let mut m = meas();
        m.y[1] = f64::NAN;
        assert_eq!(m.check(2, 1, None, now), Err(Reject::NonFinite));
        let mut m = meas();
        m.applied_torque_nm[0] = f64::INFINITY;
        assert_eq!(m.check(2, 1, None, now), Err(Reject::NonFinite));
        let mut m = meas();
        m.n_states = 99;
        assert_eq!(m.check(2, 1, None, now), Err(Reject::BadLength));
        assert_eq!(meas().check(2, 1, Some(5), now), Err(Reject::OutOfOrder));
        assert_eq!(meas().check(2, 1, Some(9), now), Err(Reject::OutOfOrder));
        let mut m = meas();
        m.t_publish_ns = now + 10_000_000_000;
        assert_eq!(m.check(2, 1, None, now), Err(Reject::FutureTimestamp));
    }

    #[test]
    fn a_sample_time_after_publication_or_a_second_before_it_is_refused() {
        let now = monotonic_ns();
        let at = |t_sample_ns: u64, t_publish_ns: u64| Measurement {
            t_sample_ns,
            t_publish_ns,
            ..meas()
        };
        assert_eq!(at(now - 5_000, now).check(2, 1, None, now), Ok(()));
        assert_eq!(at(now, now).check(2, 1, None, now), Ok(()));
        for (s, p) in [
            (now + 1, now),                     // sampled after it was published
            (u64::MAX, now),                    // no overflow anywhere
            (0, now),                           // a second and more before
            (now - MAX_SAMPLE_AGE_NS - 1, now), // just over the limit
        ] {
            assert_eq!(
                at(s, p).check(2, 1, None, now),
                Err(Reject::BadSampleTime),
                "t_sample {s}, t_publish {p}"
            );
        }
    }

    #[test]
    fn an_update_mask_names_the_measurements_taken() {
        let mask_of = |seqs: &[u64]| {
            let mut m = UpdateMask::default();
            for &s in seqs {
                m.took(s);
            }
            assert_eq!(m.count() as usize, seqs.len());
            m.mask()
        };
        assert_eq!(mask_of(&[7]), 1);
        assert_eq!(mask_of(&[5, 6, 7]), 0b111);
        // A gap (the buffer overflowed while it was drained).
        assert_eq!(mask_of(&[7295, 7297, 7298]), 0b1011);
        for seqs in [&[3u64, 9, 10, 40][..], &[100, 163], &[0, 1, 2], &[64, 127]] {
            let m = mask_of(seqs);
            let last = *seqs.last().unwrap();
            assert_eq!(masked_seqs(last, m).collect::<Vec<_>>(), seqs, "{m:b}");
            assert_eq!(m.count_ones() as usize, seqs.len());
        }
        // More than 64 ticks: not told.
        assert_eq!(mask_of(&[100, 164]), 0);
        assert_eq!(mask_of(&[0, 40, 70]), 0);
        // Backwards: not told.
        assert_eq!(mask_of(&[5, 5]), 0);
        let mut m = UpdateMask::default();
        m.took(1);
        m.took(90);
        m.clear();
        m.took(91);
        assert_eq!(m.mask(), 1);
        assert_eq!(masked_seqs(2, 0b1111).collect::<Vec<_>>(), [0, 1, 2]);
    }

    #[test]
    fn type_names_carry_the_protocol_version() {
        // SAFETY: type_name only returns the literal given in #[type_name].
        unsafe {
            assert_eq!(
                <Measurement as ZeroCopySend>::type_name(),
                "stance.v3.Measurement"
            );
            assert_eq!(
                <Estimate as ZeroCopySend>::type_name(),
                "stance.v3.Estimate"
            );
            assert_eq!(<Torque as ZeroCopySend>::type_name(), "stance.v3.Torque");
        }
        assert_eq!(PROTOCOL_VERSION, 3);
    }

    #[test]
    fn layouts_are_fixed() {
        assert_eq!(
            std::mem::size_of::<Measurement>(),
            8 * 3 + 4 * 2 + 8 * MAX_STATES + 8 * MAX_INPUTS + 8
        );
        assert_eq!(
            std::mem::size_of::<Estimate>(),
            8 * 3 + 4 * 2 + 8 * 2 * MAX_STATES + 8 * 3
        );
        assert_eq!(
            std::mem::size_of::<Torque>(),
            8 * 3 + 4 * 2 + 8 * MAX_INPUTS + 4 * 2 + 8 + 8
        );
    }
}
