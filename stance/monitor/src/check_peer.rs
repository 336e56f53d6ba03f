//! `stance check-peer --role ROLE --instance X SCENARIO`: watches a running program's samples
//! on the channel its role publishes on and says what is wrong with them, against the
//! protocol (docs/protocol.md) and the scenario: the rate, sequence gaps and repeats, stale or
//! future time stamps, length fields, non-finite values, and for a plant the sign of its
//! torque (a body that accelerates against the torque applied is wired backwards).
//!
//! It only listens (one more subscriber on the channel): start it while the loop runs.

use nalgebra::{Matrix3, Vector3};
use stance_common::clock::monotonic_ns;
use stance_common::limits::Plausible;
use stance_common::signals::stop_requested;
use stance_common::wire::messages::{Estimate, Measurement, Reject, Torque};
use stance_common::wire::services::{self, ChannelPayload, Receiver};
use stance_common::{Model, Scenario};
use stance_loop::core::{Failure, Role};
use std::path::Path;
use std::time::{Duration, Instant};

/// One received sample, as the checks see it.
struct Obs {
    seq: u64,
    t_sample_ns: u64,
    t_publish_ns: u64,
    received_ns: u64,
    /// Why the loop would refuse it, by the wire's own rules (its length, its values, its
    /// time stamps, what no body can do), the sequence rule left to [`findings`].
    refused: Option<Reject>,
    /// Plant only: the first joint's angle and rate, and the torque applied at it.
    joint: Option<(f64, f64, f64)>,
}

/// What one payload type gives the checks.
trait Observe: ChannelPayload {
    fn observe(&self, model: &Model, plausible: &Plausible, received_ns: u64) -> Obs;
}

impl Observe for Measurement {
    fn observe(&self, model: &Model, plausible: &Plausible, received_ns: u64) -> Obs {
        let (nx, nu) = (model.nx(), model.nu());
        let refused = self
            .check(nx, nu, None, received_ns)
            .and_then(|()| plausible.measurement(self))
            .err();
        Obs {
            seq: self.seq,
            t_sample_ns: self.t_sample_ns,
            t_publish_ns: self.t_publish_ns,
            received_ns,
            refused,
            joint: Some((self.y[0], self.y[nu], self.applied_torque_nm[0])),
        }
    }
}

impl Observe for Estimate {
    fn observe(&self, model: &Model, plausible: &Plausible, received_ns: u64) -> Obs {
        Obs {
            seq: self.seq,
            t_sample_ns: self.t_sample_ns,
            t_publish_ns: self.t_publish_ns,
            received_ns,
            refused: self
                .check(model.nx(), None, received_ns)
                .and_then(|()| plausible.estimate(self))
                .err(),
            joint: None,
        }
    }
}

impl Observe for Torque {
    fn observe(&self, model: &Model, _: &Plausible, received_ns: u64) -> Obs {
        Obs {
            seq: self.seq,
            t_sample_ns: self.t_sample_ns,
            t_publish_ns: self.t_publish_ns,
            received_ns,
            refused: self.check(model.nu(), None, received_ns).err(),
            joint: None,
        }
    }
}

/// Watches `role` on `instance` for `seconds` and prints the findings; `Err` (exit 1) when
/// anything is wrong.
pub fn run(role: Role, instance: &str, scenario: &Path, seconds: f64) -> Result<(), Failure> {
    let s = Scenario::load(scenario)?;
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(Failure::usage(format!(
            "--seconds {seconds}: expected a number of seconds > 0"
        )));
    }
    stance_common::signals::install();
    let node = services::node("checker", instance)?;
    let window = Duration::from_secs_f64(seconds);
    let obs = match role {
        Role::Plant => collect::<Measurement>(&node, instance, &s, window)?,
        Role::Estimator => collect::<Estimate>(&node, instance, &s, window)?,
        Role::Controller => collect::<Torque>(&node, instance, &s, window)?,
    };
    println!(
        "check-peer: the {role} on stance/{instance}/{}: {} samples in {seconds} s",
        role.publishes().as_str(),
        obs.len()
    );
    let problems = findings(role, &s, &obs);
    for p in &problems {
        println!("  PROBLEM: {p}");
    }
    if problems.is_empty() {
        println!(
            "  ok: rate, sequence, time stamps, lengths, values{}",
            if role == Role::Plant {
                ", torque sign"
            } else {
                ""
            }
        );
        Ok(())
    } else {
        Err(Failure::runtime(format!(
            "the {role} on instance `{instance}` has {} problem(s) (docs/protocol.md)",
            problems.len()
        )))
    }
}

fn collect<T: Observe>(
    node: &services::NodeHandle,
    instance: &str,
    scenario: &Scenario,
    window: Duration,
) -> Result<Vec<Obs>, Failure> {
    let rx = Receiver::<T>::new(node, instance)?;
    let model = scenario.model();
    let plausible = Plausible::for_scenario(scenario);
    let t0 = Instant::now();
    let mut out = Vec::new();
    while t0.elapsed() < window && !stop_requested() {
        rx.wait(Duration::from_millis(20))?;
        while let Some(v) = rx.take()? {
            out.push(v.observe(&model, &plausible, monotonic_ns()));
        }
    }
    Ok(out)
}

/// Every problem found in `obs`, one sentence each.
fn findings(role: Role, s: &Scenario, obs: &[Obs]) -> Vec<String> {
    let mut p = Vec::new();
    if obs.len() < 3 {
        p.push(format!(
            "only {} samples: is the {role} running on this instance?",
            obs.len()
        ));
        return p;
    }
    let dt_ns = s.dt_s * 1e9;
    let (mut gaps, mut repeats, mut steps) = (0usize, 0usize, Vec::new());
    for w in obs.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.seq <= a.seq {
            repeats += 1;
        } else {
            if b.seq > a.seq + 1 {
                gaps += 1;
            }
            steps.push(b.t_sample_ns.wrapping_sub(a.t_sample_ns) as f64 / (b.seq - a.seq) as f64);
        }
    }
    if let Some(median) = stance_common::measures::analysis::median(&mut steps)
        && (median / dt_ns - 1.0).abs() > 0.05
    {
        p.push(format!(
            "ticks every {:.3} ms (median t_sample_ns step per seq), the scenario's dt_s is {:.3} ms",
            median / 1e6,
            dt_ns / 1e6
        ));
    }
    if gaps > 0 {
        p.push(format!("{gaps} gaps in seq (a sequence number skipped)"));
    }
    if repeats > 0 {
        p.push(format!(
            "{repeats} samples whose seq is not newer than the one before"
        ));
    }
    let stale_ns = dt_ns.max(50e6);
    let stale = obs
        .iter()
        .filter(|o| o.received_ns.saturating_sub(o.t_publish_ns) as f64 > stale_ns)
        .count();
    let future = obs
        .iter()
        .filter(|o| o.t_publish_ns > o.received_ns + 1_000_000)
        .count();
    if stale > 0 {
        p.push(format!(
            "{stale} samples arrived more than {:.0} ms after their t_publish_ns (stale, or not CLOCK_MONOTONIC)",
            stale_ns / 1e6
        ));
    }
    if future > 0 {
        p.push(format!(
            "{future} samples with t_publish_ns in the future (not CLOCK_MONOTONIC?)"
        ));
    }
    p.extend(refusals(s, obs));
    if role == Role::Plant {
        p.extend(torque_sign(s, obs));
    }
    p
}

/// The samples the loop would refuse, by kind (the wire's rules, `docs/protocol.md`).
fn refusals(s: &Scenario, obs: &[Obs]) -> Option<String> {
    let kinds: Vec<String> = Reject::ALL
        .iter()
        .map(|k| (k, obs.iter().filter(|o| o.refused == Some(*k)).count()))
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{} {n}", k.as_str()))
        .collect();
    let n = obs.iter().filter(|o| o.refused.is_some()).count();
    (n > 0).then(|| {
        format!(
            "{n} samples the loop refuses ({}; the model has {} states, {} inputs; docs/protocol.md)",
            kinds.join(", "),
            s.model().nx(),
            s.model().nu()
        )
    })
}

/// A plant's sign of torque: the first joint's acceleration `(ω_{k+1} - ω_k) / δ` regressed
/// on its angle and the torque applied over the tick, over the ticks where it still stands
/// (|angle| < 0.3 rad). stance's convention (docs/protocol.md) makes the torque's coefficient
/// positive (the model's `B` says by how much); a negative one is a plant wired backwards.
fn torque_sign(s: &Scenario, obs: &[Obs]) -> Option<String> {
    let mut rows = Vec::new();
    for w in obs.windows(2) {
        let (Some((q, w0, u)), Some((_, w1, _))) = (w[0].joint, w[1].joint) else {
            continue;
        };
        if w[1].seq == w[0].seq + 1 && q.abs() < 0.3 {
            rows.push((q, u, (w1 - w0) / s.dt_s));
        }
    }
    // Too few ticks, or no torque variation to judge by: no verdict.
    if rows.len() < 10 || rows.iter().all(|r| (r.1 - rows[0].1).abs() < 1e-9) {
        return None;
    }
    // Least squares acc ≈ a q + b u + c, by the normal equations (3 × 3).
    let (mut xtx, mut xty) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
    for &(q, u, acc) in &rows {
        let x = Vector3::new(q, u, 1.0);
        xtx += x * x.transpose();
        xty += x * acc;
    }
    let b = xtx.cholesky()?.solve(&xty)[1];
    if !b.is_finite() {
        return None;
    }
    let (_, bc) = s.model().continuous();
    let expected = bc[(s.model().nu(), 0)];
    (b * expected < 0.0).then(|| {
        format!(
            "the body accelerates against the torque applied (fitted {b:.3e} rad/s² per N·m, the model's {expected:.3e}): the plant is wired backwards (docs/protocol.md, signs)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use stance_common::wire::messages::{MAX_INPUTS, MAX_STATES, NO_ANSWER};

    fn scenario() -> Scenario {
        Scenario::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/sip-2-2-transient.toml"
        ))
        .unwrap()
    }

    #[test]
    fn a_sample_is_refused_by_the_loops_own_rules_and_named_by_kind() {
        let s = scenario();
        let (model, plausible) = (s.model(), Plausible::for_scenario(&s));
        let now = monotonic_ns();
        let good = Measurement {
            seq: 1,
            t_sample_ns: now,
            t_publish_ns: now,
            n_states: 2,
            n_inputs: 1,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
            answered_seq: NO_ANSWER,
        };
        let mut nan = good;
        nan.y[1] = f64::NAN;
        let mut long = good;
        long.n_states = 7;
        let mut absurd = good;
        absurd.y[0] = 1e20;
        // Padding beyond the valid length is not the loop's business, nor check-peer's.
        let mut padded = good;
        padded.y[5] = f64::NAN;
        let obs: Vec<Obs> = [good, nan, long, absurd, padded]
            .iter()
            .map(|m| m.observe(&model, &plausible, now))
            .collect();
        let refused: Vec<_> = obs.iter().map(|o| o.refused).collect();
        assert_eq!(
            refused,
            [
                None,
                Some(Reject::NonFinite),
                Some(Reject::BadLength),
                Some(Reject::Implausible),
                None
            ]
        );
        let line = refusals(&s, &obs).unwrap();
        assert!(
            line.starts_with(
                "3 samples the loop refuses (non_finite 1, bad_length 1, implausible 1;"
            ),
            "{line}"
        );
        assert_eq!(refusals(&s, &obs[..1]), None);
    }
}
