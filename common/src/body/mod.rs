//! Body models of the dissertation: the single inverted pendulum (chapter 4) and the ankle-hip
//! double pendulum (chapter 6), optionally standing on a foot whose ground reaction gives the
//! centre of pressure (chapter 7).
//!
//! Conventions (chosen here, tested, and used by every process):
//! * angles are deviations from upright in rad, positive = leaning forward (toes side);
//!   the ankle angle `q1` is the leg's lean from vertical, the hip angle `q2` is the trunk's
//!   angle relative to the leg, so the trunk's absolute lean is `q1 + q2`;
//! * torques in N·m act on the distal segment in the direction of positive angle;
//! * positions are horizontal, in m, relative to the ankle joint's ground projection,
//!   positive forward. The COP is where the resultant vertical ground force acts; for a
//!   massless foot with the ankle on the ground it is `-u_ankle / f_v` (erratum 9).
//!
//! The thesis works in dimensionless time `t = τ/β`; stance keeps SI seconds everywhere and
//! states the reference scale of every cost term instead (erratum 3).

mod ankle_hip;
mod sip;

pub use ankle_hip::{AnkleHip, Foot};
pub use sip::Sip;

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;
use std::collections::BTreeMap;

/// A rigid-body model with `NX` states and `NU` torques.
pub trait Body<const NX: usize, const NU: usize> {
    /// The nonlinear vector field `ẋ = f(x, u)` in SI units.
    fn vector_field(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX>;
    /// The analytic linearisation `(∂f/∂x, ∂f/∂u)` about upright, at rest, zero torque.
    fn linearization(&self) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>);
    /// Horizontal COP position in m (nonlinear, exact for the model) when every joint torque
    /// `u` is produced at the joints (so acts through the ground).
    fn cop_m(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> f64 {
        self.cop_under(x, u, &SVector::zeros())
    }
    /// Horizontal COP position in m under joint torques `u` (produced at the joints: the
    /// ground pushes back on the foot) and external generalised torques `e` (pure couples on
    /// the segments from outside: they accelerate the body, so enter the ground forces, but
    /// no torque of theirs acts on the foot).
    fn cop_under(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>, e: &SVector<f64, NU>) -> f64;
    /// The analytic linearisation of the COP deviation about upright: `δcop ≈ c·x + e·u`.
    fn cop_linear(&self) -> (SVector<f64, NX>, SVector<f64, NU>);
    /// Horizontal position of the centre of mass of the segments above the ankle, in m.
    fn com_m(&self, x: &SVector<f64, NX>) -> f64;
}

/// The body has fallen: a non-finite state, or one of the `nu` joint angles (the first `nu`
/// states of both models) beyond ±90°. The models are of quiet standing, not of a fall: the
/// plant stops a run there, and the estimator reports it from an external plant's
/// measurements.
pub fn fallen(x: &[f64], nu: usize) -> bool {
    !x.iter().all(|v| v.is_finite())
        || x.iter()
            .take(nu)
            .any(|q| q.abs() > std::f64::consts::FRAC_PI_2)
}

/// How long a fall must be seen before it is one, s ([`FallWatch`]): a body that fell stays
/// fallen (it lies on the floor), a lone glitch of a sensor or a program does not.
pub const FALL_CONFIRM_S: f64 = 0.05;
/// The fewest samples in a row that confirm a fall, whatever the rate.
pub const FALL_CONFIRM_MIN_SAMPLES: u32 = 3;

/// Judges a fall on a stream of validated states (the estimator's, from an external plant's
/// measurements): the body fell at the first tick of a run of [`fallen`] states lasting
/// [`FALL_CONFIRM_S`] (rounded to samples, at least [`FALL_CONFIRM_MIN_SAMPLES`] samples). One absurd sample is
/// not a fall. Allocation-free.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FallWatch {
    nu: usize,
    needed: u32,
    in_a_row: u32,
    first: u64,
    fell_at: Option<u64>,
}

impl FallWatch {
    /// A watch for a body of `nu` joints sampled every `dt_s`.
    pub fn new(nu: usize, dt_s: f64) -> Self {
        let needed = ((FALL_CONFIRM_S / dt_s).round() as u32).max(FALL_CONFIRM_MIN_SAMPLES);
        FallWatch {
            nu,
            needed,
            in_a_row: 0,
            first: 0,
            fell_at: None,
        }
    }

    /// The state of tick `seq` (in increasing `seq`); the tick the body fell at, once it has.
    pub fn observe(&mut self, seq: u64, x: &[f64]) -> Option<u64> {
        if self.fell_at.is_some() {
            return self.fell_at;
        }
        if !fallen(x, self.nu) {
            self.in_a_row = 0;
            return None;
        }
        if self.in_a_row == 0 {
            self.first = seq;
        }
        self.in_a_row += 1;
        if self.in_a_row >= self.needed {
            self.fell_at = Some(self.first);
        }
        self.fell_at
    }

    /// The tick the body fell at, if it has.
    pub fn fell_at(&self) -> Option<u64> {
        self.fell_at
    }

    /// Samples in a row that confirm a fall.
    pub fn needed(&self) -> u32 {
        self.needed
    }
}

/// One of the shipped body models, chosen by the scenario.
#[derive(Clone, Debug, PartialEq)]
pub enum Model {
    /// Single inverted pendulum (chapters 4 and 5): `x = [θ, θ̇]`, `u = [u_ankle]`.
    Sip(Sip),
    /// Ankle-hip double pendulum (chapter 6), with a foot for chapter 7:
    /// `x = [q1, q2, q̇1, q̇2]`, `u = [u_ankle, u_hip]`.
    AnkleHip(AnkleHip),
}

/// Name and unit of one state or input.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Signal {
    /// Short name, as used in CSV headers (`ankle`, `ankle_rate`, ...).
    pub name: &'static str,
    /// SI unit.
    pub unit: &'static str,
}

const SIP_STATES: [Signal; 2] = [
    Signal {
        name: "theta",
        unit: "rad",
    },
    Signal {
        name: "theta_rate",
        unit: "rad/s",
    },
];
const SIP_INPUTS: [Signal; 1] = [Signal {
    name: "ankle_torque",
    unit: "N*m",
}];
const AH_STATES: [Signal; 4] = [
    Signal {
        name: "ankle",
        unit: "rad",
    },
    Signal {
        name: "hip",
        unit: "rad",
    },
    Signal {
        name: "ankle_rate",
        unit: "rad/s",
    },
    Signal {
        name: "hip_rate",
        unit: "rad/s",
    },
];
const AH_INPUTS: [Signal; 2] = [
    Signal {
        name: "ankle_torque",
        unit: "N*m",
    },
    Signal {
        name: "hip_torque",
        unit: "N*m",
    },
];

impl Model {
    /// `"sip"`, `"ankle_hip"` or `"ankle_hip_foot"`.
    pub fn name(&self) -> &'static str {
        match self {
            Model::Sip(_) => "sip",
            Model::AnkleHip(m) if m.foot.is_some() => "ankle_hip_foot",
            Model::AnkleHip(_) => "ankle_hip",
        }
    }
    /// Number of states.
    pub fn nx(&self) -> usize {
        self.states().len()
    }
    /// Number of inputs (joint torques).
    pub fn nu(&self) -> usize {
        self.inputs().len()
    }
    /// Names and units of the states.
    pub fn states(&self) -> &'static [Signal] {
        match self {
            Model::Sip(_) => &SIP_STATES,
            Model::AnkleHip(_) => &AH_STATES,
        }
    }
    /// Names and units of the inputs.
    pub fn inputs(&self) -> &'static [Signal] {
        match self {
            Model::Sip(_) => &SIP_INPUTS,
            Model::AnkleHip(_) => &AH_INPUTS,
        }
    }
    /// Continuous-time linearisation `(A, B)` about upright, SI units per second.
    pub fn continuous(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        fn dyn_of<const NX: usize, const NU: usize>(
            (a, b): (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>),
        ) -> (DMatrix<f64>, DMatrix<f64>) {
            (
                DMatrix::from_column_slice(NX, NX, a.as_slice()),
                DMatrix::from_column_slice(NX, NU, b.as_slice()),
            )
        }
        match self {
            Model::Sip(m) => dyn_of(m.linearization()),
            Model::AnkleHip(m) => dyn_of(m.linearization()),
        }
    }
    /// The linearised COP deviation as a linear form `(c, e)`: `δcop ≈ c·x + e·u` (m).
    pub fn cop_linear(&self) -> (Vec<f64>, Vec<f64>) {
        match self {
            Model::Sip(m) => {
                let (c, e) = m.cop_linear();
                (c.as_slice().to_vec(), e.as_slice().to_vec())
            }
            Model::AnkleHip(m) => {
                let (c, e) = m.cop_linear();
                (c.as_slice().to_vec(), e.as_slice().to_vec())
            }
        }
    }
    /// The physical parameters, SI, by name.
    pub fn parameters(&self) -> BTreeMap<&'static str, f64> {
        match self {
            Model::Sip(m) => m.parameters(),
            Model::AnkleHip(m) => m.parameters(),
        }
    }
}

/// The runtime model as a fixed-size body: states and inputs are copied through at the edge.
///
/// # Panics
/// If `NX`, `NU` are not the model's sizes (a caller bug: dispatch on [`Model::nx`] first).
impl<const NX: usize, const NU: usize> Body<NX, NU> for Model {
    fn vector_field(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX> {
        match self {
            Model::Sip(m) => {
                assert!(
                    NX == 2 && NU == 1,
                    "SIP has 2 states, 1 input; got {NX}, {NU}"
                );
                let f = m.vector_field(
                    &SVector::<f64, 2>::from_fn(|i, _| x[i]),
                    &SVector::<f64, 1>::from_fn(|i, _| u[i]),
                );
                SVector::from_fn(|i, _| f[i])
            }
            Model::AnkleHip(m) => {
                assert!(
                    NX == 4 && NU == 2,
                    "ankle-hip has 4 states, 2 inputs; got {NX}, {NU}"
                );
                let f = m.vector_field(
                    &SVector::<f64, 4>::from_fn(|i, _| x[i]),
                    &SVector::<f64, 2>::from_fn(|i, _| u[i]),
                );
                SVector::from_fn(|i, _| f[i])
            }
        }
    }
    fn linearization(&self) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>) {
        let (a, b) = self.continuous();
        (
            SMatrix::from_fn(|i, j| a[(i, j)]),
            SMatrix::from_fn(|i, j| b[(i, j)]),
        )
    }
    fn cop_under(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>, e: &SVector<f64, NU>) -> f64 {
        match self {
            Model::Sip(m) => m.cop_under(
                &SVector::<f64, 2>::from_fn(|i, _| x[i]),
                &SVector::<f64, 1>::from_fn(|i, _| u[i]),
                &SVector::<f64, 1>::from_fn(|i, _| e[i]),
            ),
            Model::AnkleHip(m) => m.cop_under(
                &SVector::<f64, 4>::from_fn(|i, _| x[i]),
                &SVector::<f64, 2>::from_fn(|i, _| u[i]),
                &SVector::<f64, 2>::from_fn(|i, _| e[i]),
            ),
        }
    }
    fn cop_linear(&self) -> (SVector<f64, NX>, SVector<f64, NU>) {
        let (c, e) = Model::cop_linear(self);
        (SVector::from_fn(|i, _| c[i]), SVector::from_fn(|i, _| e[i]))
    }
    fn com_m(&self, x: &SVector<f64, NX>) -> f64 {
        match self {
            Model::Sip(m) => m.com_m(&SVector::<f64, 2>::from_fn(|i, _| x[i])),
            Model::AnkleHip(m) => m.com_m(&SVector::<f64, 4>::from_fn(|i, _| x[i])),
        }
    }
}

#[cfg(test)]
pub(crate) mod testing {
    use super::Body;
    use nalgebra::{SMatrix, SVector};

    /// Central finite differences of the vector field at (x, u), step `h`.
    pub fn fd_jacobians<const NX: usize, const NU: usize>(
        body: &impl Body<NX, NU>,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        h: f64,
    ) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>) {
        let mut a = SMatrix::<f64, NX, NX>::zeros();
        let mut b = SMatrix::<f64, NX, NU>::zeros();
        for j in 0..NX {
            let mut xp = *x;
            let mut xm = *x;
            xp[j] += h;
            xm[j] -= h;
            let d = (body.vector_field(&xp, u) - body.vector_field(&xm, u)) / (2.0 * h);
            a.set_column(j, &d);
        }
        for j in 0..NU {
            let mut up = *u;
            let mut um = *u;
            up[j] += h;
            um[j] -= h;
            let d = (body.vector_field(x, &up) - body.vector_field(x, &um)) / (2.0 * h);
            b.set_column(j, &d);
        }
        (a, b)
    }

    /// Central finite differences of the COP at (x, u).
    pub fn fd_cop<const NX: usize, const NU: usize>(
        body: &impl Body<NX, NU>,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        hx: f64,
        hu: f64,
    ) -> (SVector<f64, NX>, SVector<f64, NU>) {
        let mut c = SVector::<f64, NX>::zeros();
        let mut e = SVector::<f64, NU>::zeros();
        for j in 0..NX {
            let mut xp = *x;
            let mut xm = *x;
            xp[j] += hx;
            xm[j] -= hx;
            c[j] = (body.cop_m(&xp, u) - body.cop_m(&xm, u)) / (2.0 * hx);
        }
        for j in 0..NU {
            let mut up = *u;
            let mut um = *u;
            up[j] += hu;
            um[j] -= hu;
            e[j] = (body.cop_m(x, &up) - body.cop_m(x, &um)) / (2.0 * hu);
        }
        (c, e)
    }
}

#[cfg(test)]
mod fall_tests {
    use super::*;

    #[test]
    fn a_fall_is_a_run_of_fallen_states_and_dates_from_its_first() {
        // 100 Hz: 5 samples make 50 ms.
        let mut w = FallWatch::new(1, 0.01);
        assert_eq!(w.needed(), 5);
        let up = [0.05, 0.0];
        let down = [1.7, 2.0];
        // Lone absurd samples, and four in a row, are no fall.
        for (k, x) in [up, down, up, down, down, down, down, up]
            .iter()
            .enumerate()
        {
            assert_eq!(w.observe(k as u64, x), None, "tick {k}");
        }
        for k in 8..12 {
            assert_eq!(w.observe(k, &down), None);
        }
        assert_eq!(w.observe(12, &[f64::NAN, 0.0]), Some(8));
        // Once fallen, it stays fallen at that tick.
        assert_eq!(w.observe(13, &up), Some(8));
        assert_eq!(w.fell_at(), Some(8));
        // A slow rate still needs three samples; a fast one 50 ms.
        assert_eq!(FallWatch::new(2, 0.1).needed(), FALL_CONFIRM_MIN_SAMPLES);
        assert_eq!(FallWatch::new(2, 0.001).needed(), 50);
    }
}
