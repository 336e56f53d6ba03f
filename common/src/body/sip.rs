//! Single inverted pendulum (thesis eq. 4.1): `I0 θ̈ = m g L sin θ + u`.
//!
//! `I0` is the body's moment of inertia about the ankle axis, `L` the COM height over the
//! ankle, `u` the ankle torque on the body (positive forward). The foot is massless and the
//! ankle on the ground, so the COP is `-u / f_v` with `f_v = m (g + ÿ_com)` (erratum 9).
//!
//! The thesis's dimensionless constants follow from these (erratum 2: the printed α = 9.26 and
//! β = 0.092 do not): `α = m g L / I0 = 9.82 s⁻²`, `β = sqrt(L / g) = 0.298 s`.

use super::Body;
use nalgebra::{SMatrix, SVector, Vector1, Vector2};
use std::collections::BTreeMap;

/// Single inverted pendulum parameters (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct Sip {
    /// Body mass above the ankles, kg.
    pub mass_kg: f64,
    /// Moment of inertia about the ankle axis, kg·m².
    pub inertia_kg_m2: f64,
    /// Height of the COM over the ankle axis, m.
    pub com_height_m: f64,
    /// Gravitational acceleration, m/s².
    pub gravity_m_s2: f64,
}

impl Sip {
    /// Peterka's parameters (thesis Table 4.1): M = 76 kg, I0 = 66 kg·m², L = 0.87 m, g = 9.8.
    pub fn peterka() -> Self {
        Sip {
            mass_kg: 76.0,
            inertia_kg_m2: 66.0,
            com_height_m: 0.87,
            gravity_m_s2: 9.8,
        }
    }
    /// `m g L / I0`, s⁻² (the thesis's α).
    pub fn alpha(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2 * self.com_height_m / self.inertia_kg_m2
    }
    /// Vertical ground reaction force for state `x` under torque `u`, N.
    pub fn vertical_force_n(&self, x: &Vector2<f64>, u: &Vector1<f64>) -> f64 {
        let (th, w) = (x[0], x[1]);
        let acc = self.vector_field(x, u)[1];
        let l = self.com_height_m;
        // y_com = L cos θ, ÿ_com = -L (θ̈ sin θ + θ̇² cos θ).
        let y_dd = -l * (acc * th.sin() + w * w * th.cos());
        self.mass_kg * (self.gravity_m_s2 + y_dd)
    }
    /// The parameters by name, with the derived α and β.
    pub fn parameters(&self) -> BTreeMap<&'static str, f64> {
        BTreeMap::from([
            ("mass_kg", self.mass_kg),
            ("inertia_kg_m2", self.inertia_kg_m2),
            ("com_height_m", self.com_height_m),
            ("gravity_m_s2", self.gravity_m_s2),
            ("alpha_per_s2", self.alpha()),
            ("beta_s", (self.com_height_m / self.gravity_m_s2).sqrt()),
        ])
    }
}

impl Body<2, 1> for Sip {
    fn vector_field(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>) -> SVector<f64, 2> {
        let mgl = self.mass_kg * self.gravity_m_s2 * self.com_height_m;
        Vector2::new(x[1], (mgl * x[0].sin() + u[0]) / self.inertia_kg_m2)
    }
    fn linearization(&self) -> (SMatrix<f64, 2, 2>, SMatrix<f64, 2, 1>) {
        let a = SMatrix::<f64, 2, 2>::new(0.0, 1.0, self.alpha(), 0.0);
        let b = SMatrix::<f64, 2, 1>::new(0.0, 1.0 / self.inertia_kg_m2);
        (a, b)
    }
    fn cop_under(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>, e: &SVector<f64, 1>) -> f64 {
        // The body accelerates under u + e; only the ankle torque u acts on the foot.
        -u[0] / self.vertical_force_n(x, &(u + e))
    }
    fn cop_linear(&self) -> (SVector<f64, 2>, SVector<f64, 1>) {
        // f_v = m g + O(|x|², |x||u|) about upright, so δcop = -δu / (m g).
        (
            Vector2::zeros(),
            Vector1::new(-1.0 / (self.mass_kg * self.gravity_m_s2)),
        )
    }
    fn com_m(&self, x: &SVector<f64, 2>) -> f64 {
        self.com_height_m * x[0].sin()
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{fd_cop, fd_jacobians};
    use super::*;

    #[test]
    fn linearization_matches_finite_differences_of_the_nonlinear_field() {
        let m = Sip::peterka();
        let (a, b) = m.linearization();
        let (fa, fb) = fd_jacobians(&m, &Vector2::zeros(), &Vector1::zeros(), 1e-6);
        assert!((a - fa).amax() < 1e-8, "A {a} vs {fa}");
        assert!((b - fb).amax() < 1e-10, "B {b} vs {fb}");
    }

    #[test]
    fn alpha_is_derived_not_copied_from_table_4_1() {
        // Erratum 2: 76 * 9.8 * 0.87 / 66 = 9.8178..., not the printed 9.26.
        assert!((Sip::peterka().alpha() - 76.0 * 9.8 * 0.87 / 66.0).abs() < 1e-14);
        assert!((Sip::peterka().alpha() - 9.8178).abs() < 1e-4);
    }

    #[test]
    fn cop_linearization_matches_finite_differences() {
        let m = Sip::peterka();
        let (c, e) = m.cop_linear();
        let (fc, fe) = fd_cop(&m, &Vector2::zeros(), &Vector1::zeros(), 1e-6, 1e-3);
        assert!((c - fc).amax() < 1e-9);
        assert!((e - fe).amax() < 1e-12);
    }

    /// Closed form: upright at rest, an external couple `e` held by the ankle torque `u = -e`
    /// leaves the body at rest (θ̈ = 0, f_v = m g), so the COP is `e / (m g)`; the same
    /// disturbance as a joint torque (summed into `u`) leaves the COP at 0. Away from rest,
    /// the hand-derived `-u / (m (g - L(θ̈ sin θ + θ̇² cos θ)))` with θ̈ under `u + e`.
    #[test]
    fn an_external_couple_moves_the_body_but_is_not_in_the_cop() {
        let m = Sip::peterka();
        let mg = m.mass_kg * m.gravity_m_s2;
        let e = Vector1::new(3.0);
        let x0 = Vector2::zeros();
        assert!((m.cop_under(&x0, &(-e), &e) - 3.0 / mg).abs() < 1e-15);
        assert_eq!(m.cop_m(&x0, &(-e + e)), 0.0);
        let (th, w, u, ext) = (0.03_f64, -0.1_f64, -15.0_f64, 4.0_f64);
        let acc = (mg * m.com_height_m * th.sin() + u + ext) / m.inertia_kg_m2;
        let fv =
            m.mass_kg * (m.gravity_m_s2 - m.com_height_m * (acc * th.sin() + w * w * th.cos()));
        let got = m.cop_under(&Vector2::new(th, w), &Vector1::new(u), &Vector1::new(ext));
        assert!((got - (-u / fv)).abs() < 1e-15, "{got} vs {}", -u / fv);
    }

    #[test]
    fn cop_is_ahead_of_the_ankle_when_holding_a_forward_lean() {
        let m = Sip::peterka();
        let th = 0.02_f64;
        // Torque that holds the lean statically: u = -m g L sin θ.
        let u = Vector1::new(-m.mass_kg * m.gravity_m_s2 * m.com_height_m * th.sin());
        let x = Vector2::new(th, 0.0);
        assert!(m.vector_field(&x, &u)[1].abs() < 1e-12);
        // Static: COP under the COM.
        assert!((m.cop_m(&x, &u) - m.com_m(&x)).abs() < 1e-12);
    }
}
