//! The power spectrum of the COP of a linear template's closed loop, in closed form: no
//! simulation.
//!
//! About upright, every part of the loop of `stance simulate` is linear or has a linearisation,
//! and each is written here in the z-domain (`z = e^{iω}`, `ω` in rad per sample), with the
//! same timing as the step code (`plant::simulation`, `estimator`, `controller::policy`):
//!
//! * body: `x_{k+1} = Ā x_k + B̄ (a_k + w_k + e_k)` (the zero-order-hold discretisation of the
//!   body's linearisation, which the estimator and the LQ gain use too);
//! * motor pathway: `c_k = u_{k-1-n_m}` (one sample of computation, then `n_m` of delay),
//!   motor noise `n_k` added, then activation of order `o`: `a = ((1-φ)/(1-φz⁻¹))^o (c + n)`;
//! * measurement: `y_k = x_{k-n_s} + v_k`, plus the sensory drift `d_k` on the angles;
//! * filter: `x̂ᶠ_k = (I-K)(Ā x̂ᶠ_{k-1} + B̄ a_{k-n_s-1}) + K y_k` (`K` the estimator's own
//!   steady-state gain), then the prediction through the applied torques `a_{k-n_s}..a_k` and
//!   the commands `u_{k-n_m}..u_{k-1}` still in the pathway;
//! * control: `u_k = -L x̂_{k+1+n_m|k}` (`L` the LQ gain of the scenario's weights);
//! * COP: `c·x_k + e_u·(a_k + w_k) + e_e·e_k`, with `(c, e_u, e_e)` the central differences of
//!   the body's exact COP about upright.
//!
//! The noise sources are white innovations through their own filters: the joint disturbance
//! `w`, the motor noise, the measurement noise (white); the external disturbance (AR(1),
//! `φ = e^{-δ/τ}`, stationary variance `σ²`); the sensory drift (AR(1), or the second-order
//! drift of the plant: `d = (1-φ)z⁻¹/(1-φz⁻¹) s`, `s` AR(1) of variance `σ₁² = σ²(1+φ)²/(1+φ²)`).
//! At each frequency the loop is one complex linear system of `2 n_x + 2 n_u` unknowns
//! (`X, X̂ᶠ, A, U`); each source's transfer to the COP is `H = cᵀ M⁻¹ r + d`, and
//! `S(ω) = Σ |H|² |G|²` over the sources (`G` a source's own filter).
//!
//! Convention: `S(ω) = Σ_h γ_h e^{-iωh}` (m² per rad/sample), so the variance is
//! `(1/2π) ∫_{-π}^{π} S(ω) dω`, and the periodogram `|Σ x_t e^{-iωt}|² / N` has mean `S` at the
//! Fourier frequencies. Not modelled (so refused, or stated): the torque limits (the sway of
//! quiet standing is far from them), the innovation gate, a signal-dependent motor noise, a
//! step of the noise, MPC and PID controllers.

use nalgebra::{Complex, DMatrix, DVector};
use stance_common::lq::lqr;
use stance_common::scenario::ControllerKind;
use stance_common::{Body, Scenario, discretize};
use stance_estimator::{DelayKalman, Filtering};
use stance_loop::core::Failure;
use stance_loop::core::sizes::with_sizes;

type C64 = Complex<f64>;

/// The noise of one tick of [`ClosedLoop::tick`], each where it enters.
#[derive(Clone, Debug, PartialEq)]
pub struct Inputs {
    /// Joint disturbance torque `w_k`, N·m.
    pub torque: DVector<f64>,
    /// External couples `e_k`, N·m.
    pub external: DVector<f64>,
    /// Motor noise, N·m (before the activation).
    pub motor: DVector<f64>,
    /// Measurement noise `v_k` (SI, per state).
    pub measurement: DVector<f64>,
    /// Sensory drift on the angles, rad.
    pub drift: DVector<f64>,
}

impl Inputs {
    /// No noise.
    pub fn zeros(nx: usize, nu: usize) -> Inputs {
        Inputs {
            torque: DVector::zeros(nu),
            external: DVector::zeros(nu),
            motor: DVector::zeros(nu),
            measurement: DVector::zeros(nx),
            drift: DVector::zeros(nu),
        }
    }
}

/// Where a source enters the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Entry {
    /// Joint disturbance torque on input `i` (body and COP).
    Torque(usize),
    /// External couple on input `i` (body, and the COP through the ground forces).
    External(usize),
    /// Motor noise on input `i` (before the activation).
    Motor(usize),
    /// Measurement noise on state `i`.
    Measurement(usize),
    /// Sensory drift on angle `i`.
    Drift(usize),
}

impl Entry {
    /// A unit impulse at this entry, as one tick's [`Inputs`].
    pub fn unit(self, nx: usize, nu: usize) -> Inputs {
        let mut i = Inputs::zeros(nx, nu);
        match self {
            Entry::Torque(k) => i.torque[k] = 1.0,
            Entry::External(k) => i.external[k] = 1.0,
            Entry::Motor(k) => i.motor[k] = 1.0,
            Entry::Measurement(k) => i.measurement[k] = 1.0,
            Entry::Drift(k) => i.drift[k] = 1.0,
        }
        i
    }
}

/// A source's own filter from a unit white innovation.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Shape {
    /// White of standard deviation `std`.
    White,
    /// AR(1) of stationary standard deviation `std`, coefficient `phi`.
    Ar1(f64),
    /// The plant's second-order drift of standard deviation `std`, coefficient `phi`.
    Drift2(f64),
}

#[derive(Clone, Copy, Debug)]
struct Source {
    entry: Entry,
    std: f64,
    shape: Shape,
}

impl Source {
    /// `|G(e^{iω})|²`.
    fn power(&self, z_inv: C64) -> f64 {
        let s2 = self.std * self.std;
        match self.shape {
            Shape::White => s2,
            Shape::Ar1(phi) => {
                s2 * (1.0 - phi * phi) / (C64::new(1.0, 0.0) - z_inv * phi).norm_sqr()
            }
            Shape::Drift2(phi) => {
                let s1 = s2 * (1.0 + phi).powi(2) / (1.0 + phi * phi);
                let d = (C64::new(1.0, 0.0) - z_inv * phi).norm_sqr();
                s1 * (1.0 - phi * phi) * (1.0 - phi).powi(2) / (d * d)
            }
        }
    }
}

/// The linearised closed loop of a scenario, ready to give its COP spectrum.
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    nx: usize,
    nu: usize,
    ad: DMatrix<f64>,
    bd: DMatrix<f64>,
    /// The filter's gain `K`.
    kf: DMatrix<f64>,
    n_s: usize,
    n_m: usize,
    act_phi: f64,
    act_order: i32,
    cop_x: DVector<f64>,
    cop_u: DVector<f64>,
    cop_e: DVector<f64>,
    sources: Vec<Source>,
    /// The LQ gain `L`.
    l_full: DMatrix<f64>,
    /// `L Ā^{n_m+1} Ā^{n_s}`: the control's weight on the filtered state.
    l_xf: DMatrix<f64>,
    /// `L Ā^{n_m+1} Ā^{n_s-1-i} B̄`, i = 0..n_s: on `a_{k-n_s+i}`.
    l_pred: Vec<DMatrix<f64>>,
    /// `L Ā^{n_m} B̄`: on `a_k`.
    l_now: DMatrix<f64>,
    /// `L Ā^{n_m-1-i} B̄`, i = 0..n_m: on `u_{k-n_m+i}`.
    l_cmd: Vec<DMatrix<f64>>,
    /// The largest modulus of the closed loop's poles.
    radius: f64,
}

fn power(a: &DMatrix<f64>, n: usize) -> DMatrix<f64> {
    let mut p = DMatrix::identity(a.nrows(), a.nrows());
    for _ in 0..n {
        p = &p * a;
    }
    p
}

/// `exp(-δ/τ)` for a time constant in ms (0 for none), as the plant has it.
fn decay(tau_ms: f64, dt_s: f64) -> f64 {
    if tau_ms > 0.0 {
        (-dt_s / (tau_ms / 1000.0)).exp()
    } else {
        0.0
    }
}

impl ClosedLoop {
    /// The closed loop of `s`, or why it has no closed form here.
    pub fn new(s: &Scenario) -> Result<ClosedLoop, Failure> {
        let refuse = |why: String| {
            Err(Failure::usage(format!(
                "scenario `{}`: {why}: the closed-form spectrum is of a linear loop",
                s.name
            )))
        };
        let Some(w) = s
            .controller
            .lqr
            .as_ref()
            .filter(|_| matches!(s.controller.kind, ControllerKind::Lqg | ControllerKind::Lqr))
        else {
            return refuse(format!(
                "[controller] kind = {:?}: an lqg or lqr controller is expected",
                s.controller.kind
            ));
        };
        if s.actuation.motor_noise_fraction > 0.0 {
            return refuse(format!(
                "[actuation] motor_noise_fraction = {}: signal-dependent noise is not linear; 0 is expected",
                s.actuation.motor_noise_fraction
            ));
        }
        if s.noise.step.is_some() {
            return refuse("[noise.step] changes the noise during the run".into());
        }
        let model = s.model();
        let (nx, nu) = (model.nx(), model.nu());
        let (ac, bc) = model.continuous();
        let d = discretize(&ac, &bc, s.dt_s);
        let l = lqr::gain_from_weights(&s.discrete_model(s.dt_s), w)
            .map_err(|e| Failure::runtime(format!("scenario `{}`: LQ gain: {e}", s.name)))?;
        let filtering = Filtering::for_controller(s.controller.kind);
        let (kf, (cop_x, cop_u, cop_e)) = with_sizes!(model, |NX, NU| {
            let est = DelayKalman::<NX, NU>::new(s, filtering).map_err(|e| {
                Failure::runtime(format!("scenario `{}`: Kalman gain: {e}", s.name))
            })?;
            let k = DMatrix::from_column_slice(NX, NX, est.gain().as_slice());
            (k, cop_differences::<NX, NU>(&model))
        });
        let (n_s, n_m) = s.delay_samples();
        let a1 = power(&d.a, n_m + 1);
        let l_xf = &l * &a1 * power(&d.a, n_s);
        let l_pred = (0..n_s)
            .map(|i| &l * &a1 * power(&d.a, n_s - 1 - i) * &d.b)
            .collect();
        let l_now = &l * power(&d.a, n_m) * &d.b;
        let l_cmd = (0..n_m)
            .map(|i| &l * power(&d.a, n_m - 1 - i) * &d.b)
            .collect();
        let act_phi = decay(s.actuation.activation_ms, s.dt_s);
        let act_order = if act_phi > 0.0 {
            s.actuation.activation_order as i32
        } else {
            0
        };
        let mut cl = ClosedLoop {
            nx,
            nu,
            sources: sources(s),
            ad: d.a,
            bd: d.b,
            kf,
            l_full: l,
            n_s,
            n_m,
            act_phi,
            act_order,
            cop_x,
            cop_u,
            cop_e,
            l_xf,
            l_pred,
            l_now,
            l_cmd,
            radius: f64::NAN,
        };
        cl.radius = cl.poles_radius();
        Ok(cl)
    }

    /// The largest modulus of the closed loop's poles: below 1 when it is stable (then its
    /// spectrum is the COP's; otherwise the body falls, and [`ClosedLoop::psd`] says `None`).
    pub fn spectral_radius(&self) -> f64 {
        self.radius
    }

    /// Every pole inside the unit circle (a NaN radius is not stable).
    pub fn stable(&self) -> bool {
        self.radius < 1.0
    }

    /// The size of the state-space state of [`ClosedLoop::tick`].
    pub fn state_dim(&self) -> usize {
        let (n, m) = (self.nx, self.nu);
        2 * n + self.n_s * n + (self.n_s + 1) * m + (self.n_m + 1) * m + m
    }

    /// The state-space state of a run that starts at body state `x0` at rest, whose first
    /// measurement will be `y0` (what the plant, the estimator and the controller hold before
    /// their first tick: the filter's first estimate is the first measurement).
    pub fn initial_state(&self, x0: &[f64], y0: &[f64]) -> DVector<f64> {
        let n = self.nx;
        let x0 = DVector::from_column_slice(x0);
        let mut v = DVector::zeros(self.state_dim());
        v.rows_mut(0, n).copy_from(&x0);
        // x̂ᶠ_{-1} with Ā x̂ᶠ_{-1} = y0, so that the first filtered state is y0 whatever K.
        let prev = self
            .ad
            .clone()
            .lu()
            .solve(&DVector::from_column_slice(y0))
            .expect("Ā = e^{Aδ} is invertible");
        v.rows_mut(n, n).copy_from(&prev);
        for i in 0..self.n_s {
            v.rows_mut(2 * n + i * n, n).copy_from(&x0);
        }
        v
    }

    /// One tick of the loop on its state-space state, as the step code runs it, under the
    /// tick's noise `inputs`: the next state and the tick's COP deviation. The state is
    /// `[x_k, x̂ᶠ_{k-1}, x_{k-1} .. x_{k-n_s}, a_{k-1} .. a_{k-1-n_s}, u_{k-1} .. u_{k-1-n_m},
    /// stage_{k-1}]` (the activation's first stage when it has two).
    pub fn tick(&self, v: &DVector<f64>, inputs: &Inputs) -> (DVector<f64>, f64) {
        let (n, m, ns, nm) = (self.nx, self.nu, self.n_s, self.n_m);
        let xs = |i: usize| v.rows(2 * n + (i - 1) * n, n).into_owned(); // x_{k-i}, i >= 1
        let a_off = 2 * n + ns * n;
        let ap = |i: usize| v.rows(a_off + (i - 1) * m, m).into_owned(); // a_{k-i}, i >= 1
        let u_off = a_off + (ns + 1) * m;
        let up = |i: usize| v.rows(u_off + (i - 1) * m, m).into_owned(); // u_{k-i}
        let st_off = u_off + (nm + 1) * m;
        let x = v.rows(0, n).into_owned();
        let xf_prev = v.rows(n, n).into_owned();
        // Plant: the command leaving the pathway, the activation, the measurement.
        let c = up(1 + nm) + &inputs.motor;
        let phi = self.act_phi;
        let (a, stage) = match self.act_order {
            0 => (c.clone(), DVector::zeros(m)),
            1 => (ap(1) * phi + &c * (1.0 - phi), DVector::zeros(m)),
            _ => {
                let st = v.rows(st_off, m) * phi + &c * (1.0 - phi);
                (ap(1) * phi + &st * (1.0 - phi), st)
            }
        };
        let mut y = if ns == 0 { x.clone() } else { xs(ns) } + &inputs.measurement;
        for i in 0..m {
            y[i] += inputs.drift[i];
        }
        // Estimator: filter, prediction to now, then to the torque's time.
        let pred = &self.ad * &xf_prev + &self.bd * ap(ns + 1);
        let xf = &pred + &self.kf * (&y - &pred);
        let mut now = xf.clone();
        for i in 0..ns {
            now = &self.ad * now + &self.bd * ap(ns - i);
        }
        let mut xc = &self.ad * now + &self.bd * &a;
        for i in 0..nm {
            xc = &self.ad * xc + &self.bd * up(nm - i);
        }
        let u = -(&self.l_full * xc);
        // The COP of the tick; the body over the sample.
        let cop = self.cop_x.dot(&x)
            + self.cop_u.dot(&(&a + &inputs.torque))
            + self.cop_e.dot(&inputs.external);
        let x_next = &self.ad * &x + &self.bd * (&a + &inputs.torque + &inputs.external);
        let mut out = DVector::zeros(v.len());
        out.rows_mut(0, n).copy_from(&x_next);
        out.rows_mut(n, n).copy_from(&xf);
        if ns > 0 {
            out.rows_mut(2 * n, n).copy_from(&x);
            for i in 1..ns {
                out.rows_mut(2 * n + i * n, n).copy_from(&xs(i));
            }
        }
        out.rows_mut(a_off, m).copy_from(&a);
        for i in 1..=ns {
            out.rows_mut(a_off + i * m, m).copy_from(&ap(i));
        }
        out.rows_mut(u_off, m).copy_from(&u);
        for i in 1..=nm {
            out.rows_mut(u_off + i * m, m).copy_from(&up(i));
        }
        if self.act_order >= 2 {
            out.rows_mut(st_off, m).copy_from(&stage);
        }
        (out, cop)
    }

    /// The state-space matrix of [`ClosedLoop::tick`] (its columns the ticks of unit
    /// vectors) and its eigenvalues' largest modulus.
    fn poles_radius(&self) -> f64 {
        let dim = self.state_dim();
        let quiet = Inputs::zeros(self.nx, self.nu);
        let mut phi = DMatrix::<f64>::zeros(dim, dim);
        for j in 0..dim {
            let mut e = DVector::zeros(dim);
            e[j] = 1.0;
            phi.set_column(j, &self.tick(&e, &quiet).0);
        }
        phi.complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    }

    /// The system matrix `M(z)` at `z⁻¹ = zi` and the COP's row `c`.
    fn system(&self, zi: C64) -> (DMatrix<C64>, DVector<C64>) {
        let (n, m) = (self.nx, self.nu);
        let dim = 2 * n + 2 * m;
        let (xo, fo, ao, uo) = (0, n, 2 * n, 2 * n + m);
        let re = |v: f64| C64::new(v, 0.0);
        let zp = |k: i64| zi.powi(k as i32); // z^{-k}
        let z = C64::new(1.0, 0.0) / zi;
        let mut mat = DMatrix::<C64>::zeros(dim, dim);
        let ik = DMatrix::identity(n, n) - &self.kf;
        let ik_a = &ik * &self.ad;
        let ik_b = &ik * &self.bd;
        for i in 0..n {
            // Body: (zI - Ā) X - B̄ A = B̄ (W + E).
            for j in 0..n {
                mat[(xo + i, xo + j)] = re(-self.ad[(i, j)]) + if i == j { z } else { re(0.0) };
            }
            for j in 0..m {
                mat[(xo + i, ao + j)] = re(-self.bd[(i, j)]);
            }
            // Filter: (I - (I-K)Ā z⁻¹) X̂ᶠ - (I-K)B̄ z^{-n_s-1} A - K z^{-n_s} X = K (V + D).
            for j in 0..n {
                mat[(fo + i, fo + j)] = re(if i == j { 1.0 } else { 0.0 }) - zi * ik_a[(i, j)];
                mat[(fo + i, xo + j)] = -zp(self.n_s as i64) * self.kf[(i, j)];
            }
            for j in 0..m {
                mat[(fo + i, ao + j)] = -zp(self.n_s as i64 + 1) * ik_b[(i, j)];
            }
        }
        // Activation: (1-φz⁻¹)^o A - (1-φ)^o z^{-1-n_m} U = (1-φ)^o N.
        let lag = (C64::new(1.0, 0.0) - zi * self.act_phi).powi(self.act_order);
        let gain = (1.0 - self.act_phi).powi(self.act_order);
        for i in 0..m {
            mat[(ao + i, ao + i)] = lag;
            mat[(ao + i, uo + i)] = -zp(1 + self.n_m as i64) * gain;
        }
        // Control: U + L x̂_{k+1+n_m|k} = 0, the prediction written out in X̂ᶠ, A and U.
        let mut on_a = self.l_now.map(re);
        for (i, p) in self.l_pred.iter().enumerate() {
            on_a += p.map(re) * zp(self.n_s as i64 - i as i64);
        }
        let mut on_u = DMatrix::<C64>::identity(m, m);
        for (i, q) in self.l_cmd.iter().enumerate() {
            on_u += q.map(re) * zp(self.n_m as i64 - i as i64);
        }
        for i in 0..m {
            for j in 0..n {
                mat[(uo + i, fo + j)] = re(self.l_xf[(i, j)]);
            }
            for j in 0..m {
                mat[(uo + i, ao + j)] = on_a[(i, j)];
                mat[(uo + i, uo + j)] = on_u[(i, j)];
            }
        }
        let mut c = DVector::<C64>::zeros(dim);
        for j in 0..n {
            c[xo + j] = re(self.cop_x[j]);
        }
        for j in 0..m {
            c[ao + j] = re(self.cop_u[j]);
        }
        (mat, c)
    }

    /// The transfer `H(e^{iω})` from a unit impulse at `entry` to the COP deviation (m per
    /// unit of the entry); `None` where the system is singular.
    pub fn transfer(&self, entry: Entry, omega: f64) -> Option<C64> {
        let zi = C64::from_polar(1.0, -omega);
        let (mat, c) = self.system(zi);
        let y = mat.transpose().lu().solve(&c)?;
        Some(self.response(&y, entry))
    }

    /// `cᵀ M⁻¹ r + d` of `entry`, with `y = M⁻ᵀ c`.
    fn response(&self, y: &DVector<C64>, entry: Entry) -> C64 {
        let n = self.nx;
        let (xo, fo, ao) = (0, n, 2 * n);
        let gain = (1.0 - self.act_phi).powi(self.act_order);
        match entry {
            Entry::Torque(i) => {
                (0..n).map(|r| y[xo + r] * self.bd[(r, i)]).sum::<C64>() + self.cop_u[i]
            }
            Entry::External(i) => {
                (0..n).map(|r| y[xo + r] * self.bd[(r, i)]).sum::<C64>() + self.cop_e[i]
            }
            Entry::Motor(i) => y[ao + i] * gain,
            Entry::Measurement(j) | Entry::Drift(j) => {
                (0..n).map(|r| y[fo + r] * self.kf[(r, j)]).sum::<C64>()
            }
        }
    }

    /// `S(ω)` at `ω` rad per sample (m² per rad/sample); `None` where the loop has no finite
    /// response (a pole on the unit circle, or a singular system).
    pub fn psd(&self, omega: f64) -> Option<f64> {
        let zi = C64::from_polar(1.0, -omega);
        let (mat, c) = self.system(zi);
        // H_s = cᵀ M⁻¹ r_s: one solve of the transposed system for every source.
        let y = mat.transpose().lu().solve(&c)?;
        let mut total = 0.0;
        for s in &self.sources {
            total += self.response(&y, s.entry).norm_sqr() * s.power(zi);
        }
        total.is_finite().then_some(total)
    }

    /// `S` at the Fourier frequencies `ω_j = 2πj/N`, `j = 1..=J` with `J` the last below `f_max`
    /// (rad per sample) and below Nyquist.
    pub fn psd_at_bins(&self, n: usize, omega_max: f64) -> Option<Vec<f64>> {
        if !self.stable() {
            return None;
        }
        fourier_bins(n, omega_max).map(|w| self.psd(w)).collect()
    }

    /// The stationary variance, m²: the spectrum's integral on a fine grid (midpoint rule).
    pub fn variance(&self, grid: usize) -> Option<f64> {
        if !self.stable() {
            return None;
        }
        let h = std::f64::consts::PI / grid as f64;
        let mut sum = 0.0;
        for j in 0..grid {
            sum += self.psd((j as f64 + 0.5) * h)?;
        }
        Some(sum * h / std::f64::consts::PI)
    }
}

/// The Fourier frequencies `2πj/n`, `j = 1, 2, …` below `omega_max` and below π.
pub fn fourier_bins(n: usize, omega_max: f64) -> impl Iterator<Item = f64> {
    let top = omega_max.min(std::f64::consts::PI);
    (1..n.div_ceil(2))
        .map(move |j| 2.0 * std::f64::consts::PI * j as f64 / n as f64)
        .take_while(move |w| *w < top)
}

/// The noise sources of `s`, those with a level above zero.
fn sources(s: &Scenario) -> Vec<Source> {
    let mut out = Vec::new();
    let mut add = |entry, std: f64, shape| {
        if std > 0.0 {
            out.push(Source { entry, std, shape });
        }
    };
    let ext_phi = decay(s.noise.external_tau_ms, s.dt_s);
    let drift_phi = decay(s.noise.sensory_drift_tau_ms, s.dt_s);
    for (i, v) in s.process_torque_std().into_iter().enumerate() {
        add(Entry::Torque(i), v, Shape::White);
    }
    for (i, v) in s.external_torque_std().into_iter().enumerate() {
        add(Entry::External(i), v, Shape::Ar1(ext_phi));
    }
    for (i, v) in s.motor_noise_std().into_iter().enumerate() {
        add(Entry::Motor(i), v, Shape::White);
    }
    for (i, v) in s.measurement_std().into_iter().enumerate() {
        add(Entry::Measurement(i), v, Shape::White);
    }
    let drift_shape = if s.noise.sensory_drift_order == 2 {
        Shape::Drift2(drift_phi)
    } else {
        Shape::Ar1(drift_phi)
    };
    for (i, v) in s.sensory_drift_std().into_iter().enumerate() {
        add(Entry::Drift(i), v, drift_shape);
    }
    out
}

/// `(c, e_u, e_e)`: the central differences of the body's COP about upright in the state, the
/// joint torques and the external couples (step 1e-6; the COP is smooth there, so the error
/// is of the order of 1e-12 relative).
fn cop_differences<const NX: usize, const NU: usize>(
    body: &impl Body<NX, NU>,
) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let h = 1e-6;
    let x0 = nalgebra::SVector::<f64, NX>::zeros();
    let u0 = nalgebra::SVector::<f64, NU>::zeros();
    let cx = DVector::from_fn(NX, |j, _| {
        let (mut p, mut q) = (x0, x0);
        p[j] += h;
        q[j] -= h;
        (body.cop_under(&p, &u0, &u0) - body.cop_under(&q, &u0, &u0)) / (2.0 * h)
    });
    let cu = DVector::from_fn(NU, |j, _| {
        let (mut p, mut q) = (u0, u0);
        p[j] += h;
        q[j] -= h;
        (body.cop_under(&x0, &p, &u0) - body.cop_under(&x0, &q, &u0)) / (2.0 * h)
    });
    let ce = DVector::from_fn(NU, |j, _| {
        let (mut p, mut q) = (u0, u0);
        p[j] += h;
        q[j] -= h;
        (body.cop_under(&x0, &u0, &p) - body.cop_under(&x0, &u0, &q)) / (2.0 * h)
    });
    (cx, cu, ce)
}

/// The Hann-tapered periodogram of `x` (its mean removed) at the Fourier frequencies of
/// [`fourier_bins`]`(x.len(), omega_max)`: `|Σ w_t x_t e^{-iω t}|² / Σ w_t²`, whose mean is `S`
/// smoothed over a few bins; and the taper's variance factor `N Σw⁴ / (Σw²)²` (1.94 for Hann),
/// by which fewer frequencies are independent than without a taper. The taper keeps the
/// leakage of the steep low-frequency power out of the high frequencies.
pub fn periodogram(x: &[f64], omega_max: f64) -> (Vec<f64>, f64) {
    use rustfft::FftPlanner;
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let w: Vec<f64> = (0..n)
        .map(|t| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * t as f64 / n as f64).cos())
        .collect();
    let mut buf: Vec<C64> = x
        .iter()
        .zip(&w)
        .map(|(v, w)| C64::new((v - mean) * w, 0.0))
        .collect();
    FftPlanner::<f64>::new()
        .plan_fft_forward(n)
        .process(&mut buf);
    let s2: f64 = w.iter().map(|w| w * w).sum();
    let s4: f64 = w.iter().map(|w| w.powi(4)).sum();
    let bins = fourier_bins(n, omega_max).count();
    let p = (1..=bins).map(|j| buf[j].norm_sqr() / s2).collect();
    (p, n as f64 * s4 / (s2 * s2))
}

#[cfg(test)]
#[path = "spectrum_tests.rs"]
mod tests;
