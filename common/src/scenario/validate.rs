//! Validation of a parsed scenario: one function per section, each refusal naming the file,
//! the key, the value and what was expected.

use super::*;

/// Builds the errors: the file, the key, the value, what was expected.
pub(super) struct Checker<'a> {
    pub(super) file: &'a str,
}

impl Checker<'_> {
    fn fail(
        &self,
        key: impl Into<String>,
        value: impl std::fmt::Debug,
        expected: &str,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_string(),
            key: key.into(),
            value: format!("{value:?}"),
            expected: expected.to_string(),
        }
    }
    fn positive(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number > 0"))
        }
    }
    fn nonneg(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number ≥ 0"))
        }
    }
    fn finite(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number"))
        }
    }
    fn fraction(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 && v <= 1.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a fraction in (0, 1]"))
        }
    }
    fn power(&self, key: &str, p: u32) -> Result<(), ScenarioError> {
        if p >= 2 && p.is_multiple_of(2) && p <= crate::lq::cost::MAX_POWER {
            Ok(())
        } else {
            let expected = format!("an even power from 2 to {}", crate::lq::cost::MAX_POWER);
            Err(self.fail(key, p, &expected))
        }
    }
    /// An optional list of noise levels: empty, or `n` numbers (one per `what`), each ≥ 0.
    fn levels(&self, key: &str, v: &[f64], n: usize, what: &str) -> Result<(), ScenarioError> {
        if v.is_empty() {
            return Ok(());
        }
        self.len(key, v, n, what)?;
        for (i, x) in v.iter().enumerate() {
            self.nonneg(&format!("{key}[{i}]"), *x)?;
        }
        Ok(())
    }
    fn len(&self, key: &str, v: &[f64], n: usize, what: &str) -> Result<(), ScenarioError> {
        if v.len() != n {
            return Err(self.fail(key, v, &format!("{n} numbers, one per {what}")));
        }
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{key}[{i}]"), *x)?;
        }
        Ok(())
    }
}

/// Checks every value of `s`, section by section; `file` names the scenario in errors.
pub(super) fn validate(s: &Scenario, file: &str) -> Result<(), ScenarioError> {
    let ck = Checker { file };
    top(s, &ck)?;
    body(s, &ck)?;
    controller(s, &ck)?;
    fallback(s, &ck)?;
    pid(s, &ck)?;
    plant(s, &ck)?;
    realtime(s, &ck)?;
    cost(s, &ck)?;
    terminal(s, &ck)?;
    initial(s, &ck)?;
    noise(s, &ck)?;
    delay(s, &ck)?;
    actuation(s, &ck)?;
    Ok(())
}

/// The name, the sampling interval and the duration.
fn top(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    if s.name.is_empty()
        || !s
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(ck.fail(
            "name",
            &s.name,
            "a non-empty name of letters, digits, '-', '_' or '.'",
        ));
    }
    ck.positive("dt_s", s.dt_s)?;
    if s.dt_s > 1.0 {
        return Err(ck.fail("dt_s", s.dt_s, "a sampling interval of at most 1 s"));
    }
    ck.positive("duration_s", s.duration_s)?;
    if s.duration_s / s.dt_s > 1e8 {
        return Err(ck.fail("duration_s", s.duration_s, "at most 1e8 samples of dt_s"));
    }
    Ok(())
}

/// `[body]`: masses, lengths and fractions.
fn body(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    match &s.body {
        BodyConfig::Sip {
            mass_kg,
            inertia_kg_m2,
            com_height_m,
            gravity_m_s2,
        } => {
            ck.positive("body.mass_kg", *mass_kg)?;
            ck.positive("body.inertia_kg_m2", *inertia_kg_m2)?;
            ck.positive("body.com_height_m", *com_height_m)?;
            ck.positive("body.gravity_m_s2", *gravity_m_s2)?;
        }
        BodyConfig::AnkleHip {
            mass_kg,
            height_m,
            gravity_m_s2,
            leg_mass_fraction,
            trunk_mass_fraction,
            leg_com_fraction,
            leg_length_fraction,
            trunk_com_fraction,
            leg_inertia_kg_m2,
            trunk_inertia_kg_m2,
            foot,
        } => {
            ck.positive("body.mass_kg", *mass_kg)?;
            ck.positive("body.height_m", *height_m)?;
            ck.positive("body.gravity_m_s2", *gravity_m_s2)?;
            ck.fraction("body.leg_mass_fraction", *leg_mass_fraction)?;
            ck.fraction("body.trunk_mass_fraction", *trunk_mass_fraction)?;
            ck.fraction("body.leg_com_fraction", *leg_com_fraction)?;
            ck.fraction("body.leg_length_fraction", *leg_length_fraction)?;
            ck.fraction("body.trunk_com_fraction", *trunk_com_fraction)?;
            ck.nonneg("body.leg_inertia_kg_m2", *leg_inertia_kg_m2)?;
            ck.nonneg("body.trunk_inertia_kg_m2", *trunk_inertia_kg_m2)?;
            let mut total = leg_mass_fraction + trunk_mass_fraction;
            if let Some(f) = foot {
                ck.fraction("body.foot.mass_fraction", f.mass_fraction)?;
                ck.nonneg("body.foot.ankle_height_fraction", f.ankle_height_fraction)?;
                ck.finite("body.foot.com_forward_fraction", f.com_forward_fraction)?;
                total += f.mass_fraction;
            }
            if total > 1.0 + 1e-9 {
                return Err(ck.fail(
                    "body.trunk_mass_fraction",
                    trunk_mass_fraction,
                    "mass fractions that sum to at most 1",
                ));
            }
        }
    }
    Ok(())
}

/// `[controller]`: horizon, solver settings, the weights or map its kind needs.
fn controller(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let (nx, nu) = (model.nx(), model.nu());
    let c = &s.controller;
    if c.horizon == 0 || c.horizon > MAX_HORIZON {
        return Err(ck.fail(
            "controller.horizon",
            c.horizon,
            &format!("a horizon from 1 to {MAX_HORIZON} stages"),
        ));
    }
    if c.max_iterations == 0 || c.max_iterations > 10_000 {
        return Err(ck.fail(
            "controller.max_iterations",
            c.max_iterations,
            "from 1 to 10000",
        ));
    }
    if !(c.tolerance.is_finite() && c.tolerance > 0.0 && c.tolerance < 1.0) {
        return Err(ck.fail("controller.tolerance", c.tolerance, "a number in (0, 1)"));
    }
    if let Some(w) = &c.lqr {
        check_quadratic(ck, "controller.lqr", w, nx, nu)?;
    }
    if matches!(c.kind, ControllerKind::Lqr | ControllerKind::Lqg) && c.lqr.is_none() {
        return Err(ck.fail("controller.lqr", "missing", "a [controller.lqr] table with state_weights and input_weights for an lqr or lqg controller"));
    }
    if c.kind == ControllerKind::Map && !matches!(s.body, BodyConfig::Sip { .. }) {
        return Err(ck.fail(
            "controller.kind",
            "map",
            "a sip body for a torque-map controller (the map is over the SIP's two states)",
        ));
    }
    if !(1..=100).contains(&c.map_coarsen) {
        return Err(ck.fail("controller.map_coarsen", c.map_coarsen, "from 1 to 100"));
    }
    Ok(())
}

/// `[fallback]`: an `lqr` fallback has weights.
fn fallback(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let (nx, nu) = (model.nx(), model.nu());
    if let Some(w) = &s.fallback.lqr {
        check_quadratic(ck, "fallback.lqr", w, nx, nu)?;
    }
    if s.fallback.kind == FallbackKind::Lqr && s.fallback_weights().is_none() {
        return Err(ck.fail("fallback.lqr", "missing", "a [fallback.lqr] (or [controller.lqr]) table with state_weights and input_weights for an lqr fallback"));
    }
    Ok(())
}

/// `[controller.pid]`: one gain per input, present for a `pid` controller.
fn pid(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let nu = model.nu();
    let c = &s.controller;
    if let Some(p) = &c.pid {
        ck.len(
            "controller.pid.kp_nm_per_rad",
            &p.kp_nm_per_rad,
            nu,
            "input",
        )?;
        ck.len(
            "controller.pid.ki_nm_per_rad_s",
            &p.ki_nm_per_rad_s,
            nu,
            "input",
        )?;
        ck.len(
            "controller.pid.kd_nm_s_per_rad",
            &p.kd_nm_s_per_rad,
            nu,
            "input",
        )?;
    }
    if c.kind == ControllerKind::Pid && c.pid.is_none() {
        return Err(ck.fail("controller.pid", "missing", "a [controller.pid] table with kp_nm_per_rad, ki_nm_per_rad_s and kd_nm_s_per_rad for a pid controller"));
    }
    Ok(())
}

/// `[plant]`: RK4 sub-steps, torque limits.
fn plant(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    if let Some(l) = &s.plant.torque_limit_nm {
        let nu = s.model().nu();
        if l.len() != nu {
            return Err(ck.fail(
                "plant.torque_limit_nm",
                l,
                &format!("{nu} limits, one per input (inf for none)"),
            ));
        }
        for (i, v) in l.iter().enumerate() {
            if v.is_nan() || *v <= 0.0 {
                return Err(ck.fail(
                    format!("plant.torque_limit_nm[{i}]"),
                    v,
                    "a torque limit > 0 N·m (inf for none)",
                ));
            }
        }
    }
    if let Some(n) = s.plant.substeps
        && (n == 0 || n > 10_000)
    {
        return Err(ck.fail("plant.substeps", n, "from 1 to 10000"));
    }
    Ok(())
}

/// `[realtime]`: margin, synthetic load, per-process scheduling.
fn realtime(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let rt = &s.realtime;
    ck.nonneg("realtime.margin_ms", rt.margin_ms)?;
    if rt.margin_ms / 1000.0 >= s.dt_s {
        return Err(ck.fail(
            "realtime.margin_ms",
            rt.margin_ms,
            &format!(
                "a margin shorter than the sampling interval ({} ms)",
                s.dt_s * 1000.0
            ),
        ));
    }
    ck.nonneg(
        "realtime.synthetic_iteration_load_us",
        rt.synthetic_iteration_load_us,
    )?;
    if !(rt.stats_hz >= 0.0 && rt.stats_hz <= 100.0) {
        return Err(ck.fail(
            "realtime.stats_hz",
            rt.stats_hz,
            "a rate from 0 (no statistics) to 100 Hz",
        ));
    }
    for (role, p) in [
        ("plant", &rt.plant),
        ("estimator", &rt.estimator),
        ("controller", &rt.controller),
    ] {
        if let Some(pr) = p.fifo_priority
            && !(1..=99).contains(&pr)
        {
            return Err(ck.fail(
                format!("realtime.{role}.fifo_priority"),
                pr,
                "a SCHED_FIFO priority from 1 to 99",
            ));
        }
        if let Some(c) = &p.cpus
            && (c.is_empty() || c.iter().any(|&x| x >= 1024))
        {
            return Err(ck.fail(
                format!("realtime.{role}.cpus"),
                c,
                "a non-empty list of CPU numbers below 1024",
            ));
        }
    }
    Ok(())
}

/// `[[cost]]`: indices, even powers, finite folded weights, a quadratic on every input.
fn cost(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let (nx, nu) = (model.nx(), model.nu());
    let c = &s.controller;
    if c.kind == ControllerKind::Mpc && s.cost.is_empty() {
        return Err(ck.fail(
            "cost",
            "[]",
            "at least one [[cost]] term for an mpc controller",
        ));
    }
    let mut has_input_quadratic = vec![false; nu];
    for (i, t) in s.cost.iter().enumerate() {
        let key = |f: &str| format!("cost[{i}].{f}");
        let (weight, power, scale) = match t {
            CostTermConfig::State {
                index,
                weight,
                power,
                scale,
            } => {
                if *index >= nx {
                    return Err(ck.fail(
                        key("index"),
                        index,
                        &format!("a state index below {nx} for model {}", model.name()),
                    ));
                }
                (*weight, *power, *scale)
            }
            CostTermConfig::Input {
                index,
                weight,
                power,
                scale,
            } => {
                if *index >= nu {
                    return Err(ck.fail(
                        key("index"),
                        index,
                        &format!("an input index below {nu} for model {}", model.name()),
                    ));
                }
                if *power == 2 && *weight > 0.0 {
                    has_input_quadratic[*index] = true;
                }
                (*weight, *power, *scale)
            }
            CostTermConfig::Cop {
                weight,
                power,
                scale,
            } => (*weight, *power, *scale),
            CostTermConfig::Linear {
                c,
                e,
                weight,
                power,
                scale,
            } => {
                ck.len(&key("c"), c, nx, "state")?;
                ck.len(&key("e"), e, nu, "input")?;
                (*weight, *power, *scale)
            }
        };
        ck.nonneg(&key("weight"), weight)?;
        ck.power(&key("power"), power)?;
        ck.positive(&key("scale"), scale)?;
        if !(weight / scale.powi(power as i32)).is_finite() {
            return Err(ck.fail(
                key("scale"),
                scale,
                "a scale whose weight / scale^power is finite",
            ));
        }
    }
    if let (ControllerKind::Mpc, Some(j)) = (c.kind, has_input_quadratic.iter().position(|h| !h)) {
        return Err(ck.fail(
            "cost",
            format!("no quadratic term on input {j}"),
            "a `kind = \"input\"` term with power 2 and weight > 0 on every input (it makes each Newton step well defined)",
        ));
    }
    Ok(())
}

/// `[terminal]`: DARE weights, or a symmetric explicit matrix.
fn terminal(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let (nx, nu) = (model.nx(), model.nu());
    match &s.terminal {
        Some(TerminalConfig::Dare {
            state_weights,
            input_weights,
        }) => check_quadratic(
            ck,
            "terminal",
            &QuadraticWeights {
                state_weights: state_weights.clone(),
                input_weights: input_weights.clone(),
            },
            nx,
            nu,
        )?,
        // Its weights are the `[[cost]]` terms' (checked above); whether their DARE has a
        // stabilising solution is the run's pre-flight check.
        Some(TerminalConfig::Tail) => {}
        Some(TerminalConfig::Matrix { p }) => {
            if p.len() != nx || p.iter().any(|r| r.len() != nx) {
                return Err(ck.fail("terminal.p", p, &format!("a {nx}x{nx} matrix")));
            }
            for (i, r) in p.iter().enumerate() {
                for (j, v) in r.iter().enumerate() {
                    ck.finite(&format!("terminal.p[{i}][{j}]"), *v)?;
                    if (v - p[j][i]).abs() > 1e-12 * v.abs().max(1.0) {
                        return Err(ck.fail(
                            format!("terminal.p[{i}][{j}]"),
                            v,
                            &format!("a symmetric matrix (p[{j}][{i}] = {})", p[j][i]),
                        ));
                    }
                }
            }
        }
        None => {}
    }
    Ok(())
}

/// `[initial]`: exactly one of `state` and `state_deg`, one value per state.
fn initial(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let nx = model.nx();
    match (&s.initial.state, &s.initial.state_deg) {
        (Some(v), None) => ck.len("initial.state", v, nx, "state")?,
        (None, Some(v)) => ck.len("initial.state_deg", v, nx, "state")?,
        (Some(_), Some(_)) => {
            return Err(ck.fail(
                "initial",
                "state and state_deg",
                "one of `state` (SI) or `state_deg`, not both",
            ));
        }
        (None, None) => return Err(ck.fail("initial", "{}", "`state` (SI) or `state_deg`")),
    }
    Ok(())
}

/// `[noise]` and `[noise.step]`: one level per input / state, each ≥ 0.
fn noise(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let model = s.model();
    let (nx, nu) = (model.nx(), model.nu());
    let n = &s.noise;
    ck.levels(
        "noise.process_torque_std_nm",
        &n.process_torque_std_nm,
        nu,
        "input",
    )?;
    ck.levels("noise.measurement_std", &n.measurement_std, nx, "state")?;
    ck.levels(
        "noise.external_torque_std_nm",
        &n.external_torque_std_nm,
        nu,
        "input",
    )?;
    ck.nonneg("noise.external_tau_ms", n.external_tau_ms)?;
    ck.levels(
        "noise.sensory_drift_std_rad",
        &n.sensory_drift_std_rad,
        nu,
        "joint",
    )?;
    ck.nonneg("noise.sensory_drift_tau_ms", n.sensory_drift_tau_ms)?;
    if !(1..=2).contains(&n.sensory_drift_order) {
        return Err(ck.fail(
            "noise.sensory_drift_order",
            n.sensory_drift_order,
            "1 (one first-order stage) or 2 (two)",
        ));
    }
    if n.sensory_drift_std_rad.iter().any(|v| *v > 0.0) && n.sensory_drift_tau_ms <= 0.0 {
        return Err(ck.fail(
            "noise.sensory_drift_tau_ms",
            n.sensory_drift_tau_ms,
            "a time constant > 0 ms with `sensory_drift_std_rad` (a drift is slow: seconds)",
        ));
    }
    if let Some(st) = &n.step {
        ck.nonneg("noise.step.at_s", st.at_s)?;
        ck.len(
            "noise.step.process_torque_std_nm",
            &st.process_torque_std_nm,
            nu,
            "input",
        )?;
        ck.len(
            "noise.step.measurement_std",
            &st.measurement_std,
            nx,
            "state",
        )?;
        for (i, v) in st.process_torque_std_nm.iter().enumerate() {
            ck.nonneg(&format!("noise.step.process_torque_std_nm[{i}]"), *v)?;
        }
        for (i, v) in st.measurement_std.iter().enumerate() {
            ck.nonneg(&format!("noise.step.measurement_std[{i}]"), *v)?;
        }
    }
    Ok(())
}

/// `[actuation]`: a time constant ≥ 0 (at most 10 s), one motor noise level per input ≥ 0.
fn actuation(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    let a = &s.actuation;
    ck.nonneg("actuation.activation_ms", a.activation_ms)?;
    if a.activation_ms > 10_000.0 {
        return Err(ck.fail(
            "actuation.activation_ms",
            a.activation_ms,
            "a time constant of at most 10000 ms (muscle activation: tens of ms)",
        ));
    }
    if !(1..=2).contains(&a.activation_order) {
        return Err(ck.fail(
            "actuation.activation_order",
            a.activation_order,
            "1 (first-order activation) or 2 (two stages in cascade)",
        ));
    }
    ck.levels(
        "actuation.motor_noise_std_nm",
        &a.motor_noise_std_nm,
        s.model().nu(),
        "input",
    )?;
    ck.nonneg("actuation.motor_noise_fraction", a.motor_noise_fraction)?;
    Ok(())
}

/// `[delay]`: within the delay buffers.
fn delay(s: &Scenario, ck: &Checker<'_>) -> Result<(), ScenarioError> {
    for (key, ms) in [
        ("delay.sensory_ms", s.delay.sensory_ms),
        ("delay.motor_ms", s.delay.motor_ms),
    ] {
        ck.nonneg(key, ms)?;
        let samples = (ms / 1000.0 / s.dt_s).round();
        if samples > MAX_DELAY_SAMPLES as f64 {
            return Err(ck.fail(
                key,
                ms,
                &format!(
                    "a delay of at most {MAX_DELAY_SAMPLES} samples ({} ms at dt_s = {})",
                    MAX_DELAY_SAMPLES as f64 * s.dt_s * 1000.0,
                    s.dt_s
                ),
            ));
        }
    }
    Ok(())
}

fn check_quadratic(
    ck: &Checker<'_>,
    key: &str,
    w: &QuadraticWeights,
    nx: usize,
    nu: usize,
) -> Result<(), ScenarioError> {
    ck.len(
        &format!("{key}.state_weights"),
        &w.state_weights,
        nx,
        "state",
    )?;
    ck.len(
        &format!("{key}.input_weights"),
        &w.input_weights,
        nu,
        "input",
    )?;
    for (i, v) in w.state_weights.iter().enumerate() {
        ck.nonneg(&format!("{key}.state_weights[{i}]"), *v)?;
    }
    for (i, v) in w.input_weights.iter().enumerate() {
        ck.positive(&format!("{key}.input_weights[{i}]"), *v)?;
    }
    Ok(())
}
