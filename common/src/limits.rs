//! Joint torque limits (`[plant] torque_limit_nm`): what the controller and the plant both
//! apply to every command, and count; and the physical bounds of a body ([`Plausible`]), what
//! the receivers refuse beyond.

use crate::Scenario;
use crate::messages::{Estimate, Measurement, Reject};
use nalgebra::SVector;

/// Saturates commands to the scenario's joint torque limits and counts the commands it cut.
/// Allocation-free.
#[derive(Clone, Debug, PartialEq)]
pub struct TorqueLimit<const NU: usize> {
    limit: SVector<f64, NU>,
    saturated: u64,
    non_finite: u64,
}

impl<const NU: usize> TorqueLimit<NU> {
    /// The limits of the scenario ([`Scenario::torque_limits`]).
    pub fn for_scenario(scenario: &Scenario) -> Self {
        TorqueLimit {
            limit: SVector::from_column_slice(&scenario.torque_limits()),
            saturated: 0,
            non_finite: 0,
        }
    }

    /// `u` with each torque clamped to `±limit`; counts it when any was beyond. A command with
    /// a NaN or an infinity is no torque at all: it becomes zero torque (the fallback of a law
    /// that failed), counted apart ([`TorqueLimit::non_finite`]), never passed through.
    pub fn apply(&mut self, u: SVector<f64, NU>) -> SVector<f64, NU> {
        if !u.iter().all(|v| v.is_finite()) {
            self.non_finite += 1;
            return SVector::zeros();
        }
        let clamped = u.zip_map(&self.limit, |v, l| v.clamp(-l, l));
        if clamped != u {
            self.saturated += 1;
        }
        clamped
    }

    /// The limits, N·m.
    pub fn limit(&self) -> &SVector<f64, NU> {
        &self.limit
    }

    /// Commands cut so far.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Non-finite commands replaced by zero torque so far.
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }
}

/// The largest joint angle any sample may carry, rad: half a turn from upright. The models are
/// of quiet standing: a body is judged fallen at ±90° ([`crate::body::fallen`]) and the
/// built-in plant stops there, so an angle beyond ±180° is no body's but a program's error.
pub const MAX_ANGLE_RAD: f64 = std::f64::consts::PI;

/// The largest joint rate any sample may carry, rad/s. The shipped bodies reach about 5 rad/s
/// falling from upright to the floor under the default torque limit (SIP: `√(2 m g L / I)` plus
/// the limit's work over 90°); the fastest human joint motions (a throw's shoulder rotation)
/// reach about 100 rad/s. A rate beyond it is no body's.
pub const MAX_RATE_RAD_S: f64 = 100.0;

/// The largest applied torque a sample may carry where the scenario's body is unlimited
/// (`torque_limit_nm = inf`, the thesis's experiments), N·m: 4000 times the default limit.
pub const MAX_UNLIMITED_TORQUE_NM: f64 = 1e6;

/// How many standard deviations of the motor noise an applied torque may exceed the torque
/// limit by (the plant saturates the command, then adds its motor noise: `[actuation]`).
pub const MOTOR_NOISE_SIGMAS: f64 = 10.0;

/// What a received sample may hold: the physical bounds of the scenario's body, beyond which
/// a finite value is no body's (an absurd value a buggy program sends: `1e20`, `f64::MAX`).
/// The wire checks (`messages`) refuse non-finite values; these refuse the finite absurd
/// ones, before any of them reaches the filter, the solver or the judgement of a fall.
///
/// States are the joint angles then their rates (both models: `x = [q, q̇]`), bounded by
/// [`MAX_ANGLE_RAD`] and [`MAX_RATE_RAD_S`]. Applied torques (the plant's report of what acts
/// on the joints) are bounded by the scenario's limit plus [`MOTOR_NOISE_SIGMAS`] of its motor
/// noise at the limit (`σ_m + κ·limit`), or [`MAX_UNLIMITED_TORQUE_NM`] for an unlimited joint.
/// Commands (torques) are not bounded here: a command beyond the limit is saturated by whoever
/// applies it (and counted).
#[derive(Clone, Debug, PartialEq)]
pub struct Plausible {
    state: Vec<f64>,
    applied: Vec<f64>,
}

impl Plausible {
    /// The bounds of the scenario's body.
    pub fn for_scenario(scenario: &Scenario) -> Self {
        let nu = scenario.model().nu();
        let motor = scenario.motor_noise_std();
        let kappa = scenario.actuation.motor_noise_fraction;
        let applied = scenario
            .torque_limits()
            .iter()
            .zip(&motor)
            .map(|(&l, &s)| {
                if l.is_finite() {
                    l + MOTOR_NOISE_SIGMAS * (s + kappa * l)
                } else {
                    MAX_UNLIMITED_TORQUE_NM
                }
            })
            .collect();
        let state = (0..2 * nu)
            .map(|i| {
                if i < nu {
                    MAX_ANGLE_RAD
                } else {
                    MAX_RATE_RAD_S
                }
            })
            .collect();
        Plausible { state, applied }
    }

    /// Every state within its bound (`x` the model's states; a NaN is not within).
    pub fn state(&self, x: &[f64]) -> bool {
        debug_assert_eq!(x.len(), self.state.len());
        x.iter().zip(&self.state).all(|(v, b)| v.abs() <= *b)
    }

    /// Every applied torque within its bound (`a` the model's inputs).
    pub fn applied(&self, a: &[f64]) -> bool {
        debug_assert_eq!(a.len(), self.applied.len());
        a.iter().zip(&self.applied).all(|(v, b)| v.abs() <= *b)
    }

    /// The state bounds, in the model's state order.
    pub fn state_bounds(&self) -> &[f64] {
        &self.state
    }

    /// The applied torque bounds, N·m.
    pub fn applied_bounds(&self) -> &[f64] {
        &self.applied
    }

    /// A measurement that passed its wire checks (`Measurement::check`, so its lengths are the
    /// model's): [`Reject::Implausible`] when its state or its applied torque is beyond the
    /// bounds.
    pub fn measurement(&self, m: &Measurement) -> Result<(), Reject> {
        let (nx, nu) = (self.state.len(), self.applied.len());
        if self.state(&m.y[..nx]) && self.applied(&m.applied_torque_nm[..nu]) {
            Ok(())
        } else {
            Err(Reject::Implausible)
        }
    }

    /// An estimate that passed its wire checks (`Estimate::check`): [`Reject::Implausible`]
    /// when either of its states is beyond the bounds.
    pub fn estimate(&self, e: &Estimate) -> Result<(), Reject> {
        let nx = self.state.len();
        if self.state(&e.x_control[..nx]) && self.state(&e.x_now[..nx]) {
            Ok(())
        } else {
            Err(Reject::Implausible)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{MAX_INPUTS, MAX_STATES, NO_ANSWER, NO_COMMAND};

    fn sip() -> Scenario {
        Scenario::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/sip-2-2-transient.toml"
        ))
        .unwrap()
    }

    fn meas(y: [f64; 2], a: f64) -> Measurement {
        let mut m = Measurement {
            seq: 1,
            t_sample_ns: 1,
            t_publish_ns: 1,
            n_states: 2,
            n_inputs: 1,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
            answered_seq: NO_ANSWER,
        };
        m.y[..2].copy_from_slice(&y);
        m.applied_torque_nm[0] = a;
        m
    }

    #[test]
    fn a_non_finite_command_becomes_zero_torque_and_is_counted() {
        let mut l = TorqueLimit::<2> {
            limit: SVector::from([250.0, 100.0]),
            saturated: 0,
            non_finite: 0,
        };
        assert_eq!(
            l.apply(SVector::from([300.0, -50.0])),
            SVector::from([250.0, -50.0])
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(
                l.apply(SVector::from([1.0, bad])),
                SVector::<f64, 2>::zeros()
            );
        }
        assert_eq!((l.saturated(), l.non_finite()), (1, 3));
    }

    #[test]
    fn the_bounds_refuse_what_no_body_can_do_and_nothing_a_body_can() {
        let p = Plausible::for_scenario(&sip());
        assert_eq!(p.state_bounds(), &[MAX_ANGLE_RAD, MAX_RATE_RAD_S]);
        // No motor noise: the default limit itself.
        assert_eq!(p.applied_bounds(), &[250.0]);
        for ok in [meas([0.05, -0.3], 40.0), meas([-3.1, 99.0], -250.0)] {
            assert_eq!(p.measurement(&ok), Ok(()));
        }
        for (y, a) in [
            ([1e20, 0.0], 0.0),
            ([-f64::MAX, 0.0], 0.0),
            ([0.0, 100.5], 0.0),
            ([3.2, 0.0], 0.0),
            ([0.0, 0.0], 1.7e308),
            ([0.0, 0.0], -250.01),
            ([f64::NAN, 0.0], 0.0),
        ] {
            assert_eq!(
                p.measurement(&meas(y, a)),
                Err(Reject::Implausible),
                "{y:?} {a}"
            );
        }
        let mut e = Estimate {
            seq: 1,
            t_sample_ns: 1,
            t_publish_ns: 1,
            n_states: 2,
            updates: 1,
            x_control: [0.0; MAX_STATES],
            x_now: [0.0; MAX_STATES],
            compute_ns: 0,
            command_seq: NO_COMMAND,
            update_mask: 1,
        };
        assert_eq!(p.estimate(&e), Ok(()));
        e.x_now[1] = -1e20;
        assert_eq!(p.estimate(&e), Err(Reject::Implausible));
        e.x_now[1] = 0.0;
        e.x_control[0] = 4.0;
        assert_eq!(p.estimate(&e), Err(Reject::Implausible));
    }

    #[test]
    fn applied_torques_may_exceed_the_limit_by_the_motor_noise_and_unlimited_joints_by_far() {
        let mut s = sip();
        s.plant.torque_limit_nm = Some(vec![100.0]);
        s.actuation.motor_noise_std_nm = vec![2.0];
        s.actuation.motor_noise_fraction = 0.01;
        let p = Plausible::for_scenario(&s);
        // 100 + 10 (2 + 0.01·100) = 130.
        assert_eq!(p.applied_bounds(), &[130.0]);
        s.plant.torque_limit_nm = Some(vec![f64::INFINITY]);
        let p = Plausible::for_scenario(&s);
        assert_eq!(p.applied_bounds(), &[MAX_UNLIMITED_TORQUE_NM]);
    }
}
