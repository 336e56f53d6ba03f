//! Ankle-hip double inverted pendulum (thesis §6.1, eq. 6.2-6.3; nonlinear form §7, 7.2),
//! derived here from the Lagrangian in the conventions of [`super`].
//!
//! Segment 1 (legs): mass `m1`, COM at `k1` above the ankle, length `L1` (ankle to hip),
//! inertia `I1` about its COM. Segment 2 (trunk, head, arms): mass `m2`, COM at `k2` above the
//! hip (the thesis calls this distance `L2`), inertia `I2` about its COM.
//! With `h = m2 L1 k2 sin q2`:
//!
//! ```text
//! M(q) = [[I1 + I2 + m1 k1² + m2 (L1² + k2² + 2 L1 k2 cos q2),  I2 + m2 (k2² + L1 k2 cos q2)],
//!         [I2 + m2 (k2² + L1 k2 cos q2),                        I2 + m2 k2²                ]]
//! c(q, q̇) = [-h (2 q̇1 q̇2 + q̇2²),  h q̇1²]
//! G(q)    = [-g (m1 k1 + m2 L1) sin q1 - g m2 k2 sin(q1 + q2),  -g m2 k2 sin(q1 + q2)]
//! M q̈ + c + G = [u_ankle, u_hip]
//! ```
//!
//! At upright `M(0)` is the thesis's `Q` and `-∂G/∂q` its `F` (6.3).
//!
//! With a [`Foot`] (chapter 7) the foot stays on the ground; its mass and the ankle height
//! enter the ground reaction and so the COP. Moments about the ankle on the static foot give
//! `cop = (-u_ankle - h_a f_x + m0 g x_f) / f_v`, with `f_x`, `f_v` the horizontal and
//! vertical ground forces (erratum 9 and 10: `f_v` is vertical).

use super::Body;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector4};
use std::collections::BTreeMap;

/// The foot of chapter 7: fixed to the ground, it carries the ankle.
#[derive(Clone, Debug, PartialEq)]
pub struct Foot {
    /// Foot mass `m0`, kg.
    pub mass_kg: f64,
    /// Height of the ankle axis over the ground, m.
    pub ankle_height_m: f64,
    /// Horizontal position of the foot's COM ahead of the ankle, m.
    pub com_forward_m: f64,
}

/// Ankle-hip double pendulum parameters (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct AnkleHip {
    /// Leg mass `m1`, kg.
    pub m1: f64,
    /// Trunk mass `m2`, kg.
    pub m2: f64,
    /// Leg COM height over the ankle `k1`, m.
    pub k1: f64,
    /// Leg length, ankle to hip `L1`, m.
    pub l1: f64,
    /// Trunk COM distance over the hip `k2` (the thesis's `L2`), m.
    pub k2: f64,
    /// Leg inertia about its COM `I1`, kg·m².
    pub i1: f64,
    /// Trunk inertia about its COM `I2`, kg·m².
    pub i2: f64,
    /// Gravitational acceleration, m/s².
    pub g: f64,
    /// The foot, for the COP model of chapter 7; `None` for chapter 6.
    pub foot: Option<Foot>,
}

impl AnkleHip {
    fn mass_matrix(&self, q2: f64) -> Matrix2<f64> {
        let c = q2.cos();
        let m11 = self.i1
            + self.i2
            + self.m1 * self.k1 * self.k1
            + self.m2 * (self.l1 * self.l1 + self.k2 * self.k2 + 2.0 * self.l1 * self.k2 * c);
        let m12 = self.i2 + self.m2 * (self.k2 * self.k2 + self.l1 * self.k2 * c);
        let m22 = self.i2 + self.m2 * self.k2 * self.k2;
        Matrix2::new(m11, m12, m12, m22)
    }

    /// `F = -∂G/∂q` at upright (thesis 6.3).
    fn gravity_stiffness(&self) -> Matrix2<f64> {
        let g2 = self.g * self.m2 * self.k2;
        Matrix2::new(
            self.g * (self.m1 * self.k1 + self.m2 * self.l1) + g2,
            g2,
            g2,
            g2,
        )
    }

    /// Joint accelerations `q̈` for state `x` and torques `u`.
    pub fn accelerations(&self, x: &Vector4<f64>, u: &Vector2<f64>) -> Vector2<f64> {
        let (q1, q2, w1, w2) = (x[0], x[1], x[2], x[3]);
        let h = self.m2 * self.l1 * self.k2 * q2.sin();
        let c = Vector2::new(-h * (2.0 * w1 * w2 + w2 * w2), h * w1 * w1);
        let s12 = (q1 + q2).sin();
        let g = Vector2::new(
            -self.g * (self.m1 * self.k1 + self.m2 * self.l1) * q1.sin()
                - self.g * self.m2 * self.k2 * s12,
            -self.g * self.m2 * self.k2 * s12,
        );
        let m = self.mass_matrix(q2);
        // 2x2 SPD: solve by Cholesky; the mass matrix is positive definite for all finite q
        // (a non-finite state gives non-finite accelerations, never a panic).
        m.cholesky()
            .map(|ch| ch.solve(&(u - c - g)))
            .unwrap_or(Vector2::repeat(f64::NAN))
    }

    /// Horizontal and vertical ground reaction forces `(f_x, f_v)` in N.
    pub fn ground_forces_n(&self, x: &Vector4<f64>, u: &Vector2<f64>) -> (f64, f64) {
        let (q1, q2, w1, w2) = (x[0], x[1], x[2], x[3]);
        let a = self.accelerations(x, u);
        let (s1, c1) = q1.sin_cos();
        let (s12, c12) = (q1 + q2).sin_cos();
        let (wt, at) = (w1 + w2, a[0] + a[1]);
        let xdd1 = self.k1 * (a[0] * c1 - w1 * w1 * s1);
        let ydd1 = -self.k1 * (a[0] * s1 + w1 * w1 * c1);
        let xdd2 = self.l1 * (a[0] * c1 - w1 * w1 * s1) + self.k2 * (at * c12 - wt * wt * s12);
        let ydd2 = -self.l1 * (a[0] * s1 + w1 * w1 * c1) - self.k2 * (at * s12 + wt * wt * c12);
        let m0 = self.foot.as_ref().map_or(0.0, |f| f.mass_kg);
        let fx = self.m1 * xdd1 + self.m2 * xdd2;
        let fv = (m0 + self.m1 + self.m2) * self.g + self.m1 * ydd1 + self.m2 * ydd2;
        (fx, fv)
    }

    /// The parameters by name.
    pub fn parameters(&self) -> BTreeMap<&'static str, f64> {
        let mut p = BTreeMap::from([
            ("leg_mass_kg", self.m1),
            ("trunk_mass_kg", self.m2),
            ("leg_com_height_m", self.k1),
            ("leg_length_m", self.l1),
            ("trunk_com_over_hip_m", self.k2),
            ("leg_inertia_kg_m2", self.i1),
            ("trunk_inertia_kg_m2", self.i2),
            ("gravity_m_s2", self.g),
        ]);
        if let Some(f) = &self.foot {
            p.insert("foot_mass_kg", f.mass_kg);
            p.insert("ankle_height_m", f.ankle_height_m);
            p.insert("foot_com_forward_m", f.com_forward_m);
        }
        p
    }
}

impl Body<4, 2> for AnkleHip {
    fn vector_field(&self, x: &SVector<f64, 4>, u: &SVector<f64, 2>) -> SVector<f64, 4> {
        let a = self.accelerations(x, u);
        Vector4::new(x[2], x[3], a[0], a[1])
    }

    fn linearization(&self) -> (SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>) {
        let minv = self
            .mass_matrix(0.0)
            .try_inverse()
            .expect("mass matrix is invertible");
        let kq = minv * self.gravity_stiffness();
        let mut a = SMatrix::<f64, 4, 4>::zeros();
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        a.fixed_view_mut::<2, 2>(2, 0).copy_from(&kq);
        let mut b = SMatrix::<f64, 4, 2>::zeros();
        b.fixed_view_mut::<2, 2>(2, 0).copy_from(&minv);
        (a, b)
    }

    fn cop_under(&self, x: &SVector<f64, 4>, u: &SVector<f64, 2>, e: &SVector<f64, 2>) -> f64 {
        // External couples accelerate the body (so enter the ground forces); only the joint
        // torque u acts on the foot.
        let (fx, fv) = self.ground_forces_n(x, &(u + e));
        let (m0, ha, xf) = self.foot.as_ref().map_or((0.0, 0.0, 0.0), |f| {
            (f.mass_kg, f.ankle_height_m, f.com_forward_m)
        });
        (-u[0] - ha * fx + m0 * self.g * xf) / fv
    }

    fn cop_linear(&self) -> (SVector<f64, 4>, SVector<f64, 2>) {
        // About upright f_x = r·q̈ with r = [m1 k1 + m2 (L1 + k2), m2 k2], q̈ = M⁻¹(F q + u),
        // and f_v = (m0 + m1 + m2) g to first order.
        let minv = self
            .mass_matrix(0.0)
            .try_inverse()
            .expect("mass matrix is invertible");
        let r = Vector2::new(
            self.m1 * self.k1 + self.m2 * (self.l1 + self.k2),
            self.m2 * self.k2,
        );
        let (m0, ha) = self
            .foot
            .as_ref()
            .map_or((0.0, 0.0), |f| (f.mass_kg, f.ankle_height_m));
        let fv = (m0 + self.m1 + self.m2) * self.g;
        let rq = minv.transpose() * r; // f_x = rq·(F q + u)
        let cq = -ha * (self.gravity_stiffness().transpose() * rq) / fv;
        let eu = (-ha * rq - Vector2::new(1.0, 0.0)) / fv;
        (Vector4::new(cq[0], cq[1], 0.0, 0.0), eu)
    }

    fn com_m(&self, x: &SVector<f64, 4>) -> f64 {
        let (q1, q2) = (x[0], x[1]);
        let x1 = self.k1 * q1.sin();
        let x2 = self.l1 * q1.sin() + self.k2 * (q1 + q2).sin();
        (self.m1 * x1 + self.m2 * x2) / (self.m1 + self.m2)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{fd_cop, fd_jacobians};
    use super::*;

    fn chapter6() -> AnkleHip {
        let (m, l) = (76.0, 1.7);
        AnkleHip {
            m1: m / 3.0,
            m2: 2.0 * m / 3.0,
            k1: 0.424 * l,
            l1: 0.53 * l,
            k2: 0.47 * l,
            i1: 60.0,
            i2: 45.0,
            g: 9.8,
            foot: None,
        }
    }

    fn chapter7() -> AnkleHip {
        let (m, l) = (76.0, 1.7);
        AnkleHip {
            m1: m / 3.0,
            m2: 13.0 * m / 20.0,
            foot: Some(Foot {
                mass_kg: m / 60.0,
                ankle_height_m: 0.039 * l,
                com_forward_m: 0.03 * l,
            }),
            ..chapter6()
        }
    }

    #[test]
    fn linearization_matches_finite_differences_of_the_nonlinear_field() {
        for m in [chapter6(), chapter7()] {
            let (a, b) = m.linearization();
            let (fa, fb) = fd_jacobians(&m, &Vector4::zeros(), &Vector2::zeros(), 1e-6);
            assert!((a - fa).amax() < 1e-7 * a.amax(), "A {a} vs {fa}");
            assert!((b - fb).amax() < 1e-7 * b.amax(), "B {b} vs {fb}");
        }
    }

    #[test]
    fn linearization_is_the_thesis_q_and_f_form() {
        // Thesis (6.3): q̈ = Q⁻¹ F q + Q⁻¹ u with Q, F written out term by term.
        let m = chapter6();
        let (i1, i2, m1, m2, l1, k1, k2, g) = (m.i1, m.i2, m.m1, m.m2, m.l1, m.k1, m.k2, m.g);
        let q = Matrix2::new(
            i1 + i2 + m1 * k1 * k1 + m2 * (l1 * l1 + k2 * k2 + 2.0 * l1 * k2),
            i2 + m2 * k2 * k2 + m2 * l1 * k2,
            i2 + m2 * k2 * k2 + m2 * l1 * k2,
            i2 + m2 * k2 * k2,
        );
        let f = Matrix2::new(
            m1 * g * k1 + m2 * g * l1 + m2 * g * k2,
            m2 * g * k2,
            m2 * g * k2,
            m2 * g * k2,
        );
        let qi = q.try_inverse().unwrap();
        let (a, b) = m.linearization();
        assert!((a.fixed_view::<2, 2>(2, 0) - qi * f).amax() < 1e-12);
        assert!((b.fixed_view::<2, 2>(2, 0) - qi).amax() < 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences_away_from_upright() {
        // Guards the nonlinear terms (Coriolis, gravity) that vanish at upright: compare the
        // vector field's FD Jacobian at two step sizes (Richardson consistency) and the
        // energy balance below.
        let m = chapter6();
        let x = Vector4::new(0.1, -0.2, 0.3, -0.4);
        let u = Vector2::new(5.0, -3.0);
        let (a1, _) = fd_jacobians(&m, &x, &u, 1e-4);
        let (a2, _) = fd_jacobians(&m, &x, &u, 1e-5);
        assert!((a1 - a2).amax() < 1e-6);
    }

    #[test]
    fn unforced_motion_conserves_energy() {
        // Checks M(q), c(q, q̇) and G(q) together: with u = 0 the Lagrangian system conserves
        // T + V. RK4 with a small step keeps the drift far below the tolerance.
        let m = chapter6();
        let energy = |x: &Vector4<f64>| {
            let mm = m.mass_matrix(x[1]);
            let w = Vector2::new(x[2], x[3]);
            let t = 0.5 * (w.transpose() * mm * w)[0];
            let v = m.g
                * (m.m1 * m.k1 * x[0].cos()
                    + m.m2 * (m.l1 * x[0].cos() + m.k2 * (x[0] + x[1]).cos()));
            t + v
        };
        let mut x = Vector4::new(0.05, -0.1, 0.2, 0.1);
        let e0 = energy(&x);
        let h = 1e-4;
        let u = Vector2::zeros();
        for _ in 0..5000 {
            let k1 = m.vector_field(&x, &u);
            let k2 = m.vector_field(&(x + k1 * (h / 2.0)), &u);
            let k3 = m.vector_field(&(x + k2 * (h / 2.0)), &u);
            let k4 = m.vector_field(&(x + k3 * h), &u);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        assert!(
            x[0].abs() > 0.06,
            "the pendulum should have fallen further: {x}"
        );
        assert!(
            (energy(&x) - e0).abs() < 1e-9 * e0.abs(),
            "{} vs {}",
            energy(&x),
            e0
        );
    }

    #[test]
    fn cop_linearization_matches_finite_differences() {
        for m in [chapter6(), chapter7()] {
            let (c, e) = m.cop_linear();
            let (fc, fe) = fd_cop(&m, &Vector4::zeros(), &Vector2::zeros(), 1e-6, 1e-3);
            assert!((c - fc).amax() < 1e-8, "c {c} vs {fc}");
            assert!((e - fe).amax() < 1e-10, "e {e} vs {fe}");
        }
    }

    /// Closed form: upright at rest, external couples `e` held by joint torques `u = -e`
    /// leave the body at rest (f_x = 0, f_v = (m0 + m1 + m2) g), so the COP is
    /// `(e_ankle + m0 g x_f) / f_v`: the held external couple shows, the couple itself does
    /// not act on the foot.
    #[test]
    fn an_external_couple_held_by_the_joints_shows_in_the_cop_as_its_holding_torque() {
        let m = chapter7();
        let e = Vector2::new(2.5, -1.0);
        let x = Vector4::zeros();
        assert!(m.accelerations(&x, &(-e + e)).amax() < 1e-15);
        let f = m.foot.as_ref().unwrap();
        let fv = (f.mass_kg + m.m1 + m.m2) * m.g;
        let want = (e[0] + f.mass_kg * m.g * f.com_forward_m) / fv;
        assert!((m.cop_under(&x, &(-e), &e) - want).abs() < 1e-15);
        // Away from rest the external couple enters only through the ground forces.
        let x = Vector4::new(0.02, -0.01, 0.05, -0.02);
        let u = Vector2::new(-10.0, 3.0);
        let (fx, fv) = m.ground_forces_n(&x, &(u + e));
        let want = (-u[0] - f.ankle_height_m * fx + f.mass_kg * m.g * f.com_forward_m) / fv;
        assert!((m.cop_under(&x, &u, &e) - want).abs() < 1e-15);
    }

    #[test]
    fn static_cop_is_under_the_whole_body_com() {
        // Holding a static lean, the ground force passes through the COM of body + foot.
        let m = chapter7();
        let x = Vector4::<f64>::new(0.02, -0.01, 0.0, 0.0);
        // Static torques = gravity torques: u = G(q).
        let s12 = (x[0] + x[1]).sin();
        let u = Vector2::new(
            -m.g * (m.m1 * m.k1 + m.m2 * m.l1) * x[0].sin() - m.g * m.m2 * m.k2 * s12,
            -m.g * m.m2 * m.k2 * s12,
        );
        assert!(m.accelerations(&x, &u).amax() < 1e-12);
        let f = m.foot.as_ref().unwrap();
        let mb = m.m1 + m.m2;
        let com_all = (m.com_m(&x) * mb + f.mass_kg * f.com_forward_m) / (mb + f.mass_kg);
        assert!((m.cop_m(&x, &u) - com_all).abs() < 1e-12);
    }
}
