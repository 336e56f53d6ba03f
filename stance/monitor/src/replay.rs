//! `stance replay FILE.mcap --role estimator|controller`: a fresh process of the role, on an
//! instance of its own in lockstep mode, gets the role's recorded inputs one at a time and
//! answers each; its answers are compared with the recorded ones, bit for bit in every value
//! field (time stamps and compute times are not compared: they are the machine's).
//!
//! * estimator: the recorded measurements it took and, as its efference copy, the torques it
//!   had taken by then. Each estimate says how many measurements its wake took (`updates`:
//!   which ones in `update_mask`: a full receive buffer drops the oldest, also while it is
//!   being drained, and the recorder's buffer is larger than the loop's) and the newest
//!   command it had taken (`command_seq`). Both are protocol v3; a v2 recording's
//!   measurements are taken to be the newest `updates` and its torques are placed by their
//!   publish times, which a buffer overflowing mid-drain or a late torque defeats.
//!   Every estimate recorded is compared (the live estimator updates on every measurement it
//!   takes but publishes only the newest when several wait).
//! * controller: the recorded estimates it answered (the torques say which: a skipped
//!   estimate never reached the solver, whose warm start follows its solves).
//!
//! Sample times are moved to the replay's clock, keeping each sample's age, so the time
//! checks pass. Lockstep has no time budget; the deadline's decisions are in the recording
//! (a torque's status and iterations), so a solve the deadline cut short after k iterations
//! is given exactly k again (`--iteration-caps`).

use super::codec::Codec;
use super::record::{METADATA, Stamped};
use serde_json::{Value, json};
use stance_common::Mode;
use stance_common::clock::monotonic_ns;
use stance_common::wire::messages::{
    Estimate, MAX_SAMPLE_AGE_NS, Measurement, NO_COMMAND, Torque, masked_seqs,
};
use stance_common::wire::services::{self, ChannelPayload, Receiver, Sender};
use stance_controller::Status;
use stance_loop::core::{Failure, Role};
use stance_loop::launcher::children::{Spawner, reap, terminate};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long one answer may take.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// What a recording holds, decoded.
#[derive(Default)]
pub struct Recording {
    /// Measurements, in file order.
    pub measurements: Vec<Measurement>,
    /// Estimates.
    pub estimates: Vec<Estimate>,
    /// Torques.
    pub torques: Vec<Torque>,
    /// Stats samples.
    pub stats: usize,
    /// The `stance` metadata record.
    pub metadata: std::collections::BTreeMap<String, String>,
}

fn decode<T: Codec>(data: &[u8], file: &Path, k: usize) -> Result<T, Failure> {
    let v: Value = serde_json::from_slice(data).map_err(|e| {
        Failure::usage(format!(
            "{}: message {k} ({}): not JSON: {e}",
            file.display(),
            T::TYPE_NAME
        ))
    })?;
    T::from_json(&v).map_err(|e| {
        Failure::usage(format!(
            "{}: message {k} ({}): {e}",
            file.display(),
            T::TYPE_NAME
        ))
    })
}

/// Reads an MCAP file written by `stance record`.
pub fn read(file: &Path) -> Result<Recording, Failure> {
    let buf = std::fs::read(file).map_err(Failure::io(file))?;
    let bad = |e: mcap::McapError| {
        Failure::usage(format!("{}: not a readable MCAP file: {e}", file.display()))
    };
    let mut r = Recording::default();
    for (k, m) in mcap::MessageStream::new(&buf).map_err(bad)?.enumerate() {
        let m = m.map_err(bad)?;
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        // A v2 recording reads as v3: its JSON lacks only the estimates' `command_seq`.
        let name = schema
            .strip_prefix("stance.v2.")
            .map(|n| format!("stance.v3.{n}"));
        match name.as_deref().unwrap_or(&schema) {
            Measurement::TYPE_NAME => r.measurements.push(decode(&m.data, file, k)?),
            Estimate::TYPE_NAME => r.estimates.push(decode(&m.data, file, k)?),
            Torque::TYPE_NAME => r.torques.push(decode(&m.data, file, k)?),
            <stance_common::wire::stats::Stats as Codec>::TYPE_NAME => r.stats += 1,
            _ => {
                return Err(Failure::usage(format!(
                    "{}: channel `{}` has schema `{schema}`: expected one of {}, {}, {}, {} (or their v2 names; a recording of another protocol version?)",
                    file.display(),
                    m.channel.topic,
                    Measurement::TYPE_NAME,
                    Estimate::TYPE_NAME,
                    Torque::TYPE_NAME,
                    <stance_common::wire::stats::Stats as Codec>::TYPE_NAME,
                )));
            }
        }
    }
    if let Some(summary) = mcap::Summary::read(&buf).map_err(bad)? {
        for idx in &summary.metadata_indexes {
            if idx.name == METADATA {
                r.metadata = mcap::read::metadata(&buf, idx).map_err(bad)?.metadata;
            }
        }
    }
    Ok(r)
}

/// Says the verdict of `stance replay` (JSON on stdout with `json`, the line on stderr then):
/// `Ok` when every recorded answer was reproduced bit for bit, otherwise the first and the
/// largest difference as the error.
pub fn tell(v: &Verdict, role: Role, json: bool) -> Result<(), Failure> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&v.to_json()).expect("JSON")
        );
    }
    if let Some(m) = v
        .mid_run
        .as_ref()
        .filter(|_| !v.identical() && v.resynchronised())
    {
        let sync = v.last_difference.map_or(m.first_seq, |s| s + 1);
        let line = format!(
            "replay: {} recorded {} answers bit for bit from seq {sync} ({} answers); the {} before it within {:e} relative ({} of them differ, the largest by {:e} at seq {}): the recording began at seq {}, mid-run, and the controller's warm start from the solves before it is not recorded, so the replayed controller started cold and its first converged plans differ at the solver's tolerance",
            v.compared,
            role.as_str(),
            v.equal_after_sync,
            v.compared - v.equal_after_sync,
            m.tolerance,
            v.compared - v.equal,
            v.largest_relative.map_or(0.0, |(d, _)| d),
            v.largest_relative.map_or(0, |(_, s)| s),
            m.first_seq,
        );
        if json {
            eprintln!("{line}")
        } else {
            println!("{line}")
        }
        return Ok(());
    }
    if !v.identical() {
        let reason = match &v.mid_run {
            Some(m) => format!(
                " (the recording began mid-run, at seq {}: answers before a resynchronisation may differ within {:e} relative, but {})",
                m.first_seq,
                m.tolerance,
                if v.largest_relative.is_some_and(|(d, _)| d > m.tolerance) {
                    "one differs by more"
                } else {
                    "the replay never became bit for bit"
                }
            ),
            None => String::new(),
        };
        let first = v.first_difference.as_ref().map_or_else(
            || "nothing to compare".to_string(),
            |(seq, field, a, b)| format!("first at seq {seq}: {field} recorded {a}, replayed {b}"),
        );
        return Err(Failure::runtime(
            format!(
                "replay: {} of {} recorded {} answers differ; {first}; largest difference {}",
                v.compared - v.equal,
                v.compared,
                role.as_str(),
                v.largest
                    .map_or("—".to_string(), |(d, seq)| format!("{d:e} at seq {seq}"))
            ) + &reason,
        ));
    }
    let line = format!(
        "replay: {} of {} recorded {} answers equal bit for bit ({} inputs fed)",
        v.equal,
        v.compared,
        role.as_str(),
        v.fed
    );
    if json {
        eprintln!("{line}")
    } else {
        println!("{line}")
    }
    Ok(())
}

/// The comparison's result.
#[derive(Clone, Debug, Default)]
pub struct Verdict {
    /// Recorded answers compared.
    pub compared: u64,
    /// Of which equal bit for bit.
    pub equal: u64,
    /// Inputs fed.
    pub fed: u64,
    /// Inputs the answers name that the recording does not hold (its recorder missed them).
    pub missing_inputs: u64,
    /// The first differing answer: its seq, the field, recorded and replayed values.
    pub first_difference: Option<(u64, String, String, String)>,
    /// The largest absolute difference of a value field, and the seq where it is.
    pub largest: Option<(f64, u64)>,
    /// The largest difference relative to `max(1, |recorded|)`, and its seq.
    pub largest_relative: Option<(f64, u64)>,
    /// The seq of the last differing answer.
    pub last_difference: Option<u64>,
    /// Answers equal bit for bit after the last differing one.
    pub equal_after_sync: u64,
    /// A controller's recording that began mid-run (its first estimate's seq > 0).
    pub mid_run: Option<MidRun>,
}

/// A recording that began mid-run: the controller's state before it (the warm start its
/// solves left) is not in it, so the replay starts cold and converged answers may differ at
/// the solver's tolerance until it meets the recorded ones again.
#[derive(Clone, Debug)]
pub struct MidRun {
    /// The first recorded estimate's seq.
    pub first_seq: u64,
    /// How far an answer before the resynchronisation may be, relative: `√tolerance` of
    /// `[controller]` (a converged minimiser is fixed to about the square root of the
    /// objective's relative tolerance; 1e-6 for the default 1e-12).
    pub tolerance: f64,
}

impl Verdict {
    /// Whether every recorded answer was reproduced bit for bit.
    pub fn identical(&self) -> bool {
        self.compared > 0 && self.compared == self.equal
    }
    /// For a mid-run recording: whether the replay met the recorded answers again (bit for
    /// bit from some seq to the end) after differences all within the tolerance.
    pub fn resynchronised(&self) -> bool {
        self.mid_run.as_ref().is_some_and(|m| {
            self.equal_after_sync > 0 && self.largest_relative.is_none_or(|(d, _)| d <= m.tolerance)
        })
    }
    /// As JSON.
    pub fn to_json(&self) -> Value {
        json!({
            "compared": self.compared,
            "equal": self.equal,
            "fed": self.fed,
            "missing_inputs": self.missing_inputs,
            "identical": self.identical(),
            "first_difference": self.first_difference.as_ref().map(|(seq, field, rec, rep)| json!({"seq": seq, "field": field, "recorded": rec, "replayed": rep})),
            "largest_difference": self.largest.map(|(d, seq)| json!({"abs": d, "seq": seq})),
            "largest_relative_difference": self.largest_relative.map(|(d, seq)| json!({"relative": d, "seq": seq})),
            "mid_run": self.mid_run.as_ref().map(|m| json!({
                "first_seq": m.first_seq,
                "tolerance_relative": m.tolerance,
                "bit_for_bit_from_seq": self.last_difference.map_or(m.first_seq, |s| s + 1),
                "equal_after": self.equal_after_sync,
                "resynchronised": self.resynchronised(),
            })),
        })
    }

    fn compare(&mut self, seq: u64, fields: &[(&str, &[f64], &[f64])], ints: &[(&str, u64, u64)]) {
        self.compared += 1;
        let mut same = true;
        for (name, rec, rep) in fields {
            for (i, (a, b)) in rec.iter().zip(rep.iter()).enumerate() {
                let equal = a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                if !equal {
                    let d = (a - b).abs();
                    if self.largest.is_none_or(|(l, _)| d > l) {
                        self.largest = Some((d, seq));
                    }
                    // NaN against a number: no tolerance covers it.
                    let rel = if d.is_nan() {
                        f64::INFINITY
                    } else {
                        d / a.abs().max(1.0)
                    };
                    if self.largest_relative.is_none_or(|(l, _)| rel > l) {
                        self.largest_relative = Some((rel, seq));
                    }
                    if same && self.first_difference.is_none() {
                        self.first_difference = Some((
                            seq,
                            format!("{name}[{i}]"),
                            format!("{a:e}"),
                            format!("{b:e}"),
                        ));
                    }
                    same = false;
                }
            }
        }
        for (name, a, b) in ints {
            if a != b {
                if same && self.first_difference.is_none() {
                    self.first_difference =
                        Some((seq, name.to_string(), a.to_string(), b.to_string()));
                }
                same = false;
            }
        }
        if same {
            self.equal += 1;
            self.equal_after_sync += 1;
        } else {
            self.last_difference = Some(seq);
            self.equal_after_sync = 0;
        }
    }
}

/// A recorded sample's `(t_sample_ns, t_publish_ns)` moved to the replay's clock: published
/// now, as old as it was.
fn restamp(t_sample_ns: u64, t_publish_ns: u64) -> (u64, u64) {
    let now = monotonic_ns();
    let age = t_publish_ns.saturating_sub(t_sample_ns);
    (now.saturating_sub(age.min(MAX_SAMPLE_AGE_NS)), now)
}

/// Waits for the answer to `seq` on `rx`, dropping older ones.
fn answer<T: ChannelPayload + Stamped>(rx: &Receiver<T>, seq: u64) -> Result<T, Failure> {
    let t0 = Instant::now();
    loop {
        while let Some(v) = rx.take()? {
            if v.seq() == seq {
                return Ok(v);
            }
        }
        if t0.elapsed() > ANSWER_TIMEOUT {
            return Err(Failure::runtime(format!(
                "replay: no answer to seq {seq} within {} s",
                ANSWER_TIMEOUT.as_secs()
            )));
        }
        rx.wait(Duration::from_millis(5))?;
    }
}

fn wait_until(what: &str, ok: impl Fn() -> bool) -> Result<(), Failure> {
    let t0 = Instant::now();
    while !ok() {
        if t0.elapsed() > Duration::from_secs(30) {
            return Err(Failure::runtime(format!("replay: {what} within 30 s")));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// `stance replay`: runs the role against the recording and compares.
pub fn replay(
    file: &Path,
    role: Role,
    scenario: Option<&Path>,
    out: Option<PathBuf>,
) -> Result<Verdict, Failure> {
    if role == Role::Plant {
        return Err(Failure::usage(
            "--role plant: a plant owns the clock and the body; replay takes estimator or controller",
        ));
    }
    let rec = read(file)?;
    let dir = out.unwrap_or_else(|| file.with_extension("replay"));
    std::fs::create_dir_all(&dir).map_err(Failure::io(&dir))?;
    let toml = match scenario {
        Some(p) => std::fs::read_to_string(p).map_err(Failure::io(p))?,
        None => rec.metadata.get("scenario_toml").cloned().ok_or_else(|| {
            Failure::usage(format!(
                "{}: the recording holds no scenario (recorded without --scenario): give --scenario FILE",
                file.display()
            ))
        })?,
    };
    let scen_path = dir.join("scenario.toml");
    std::fs::write(&scen_path, &toml).map_err(Failure::io(&scen_path))?;
    let instance = format!("replay{}", std::process::id());
    stance_common::signals::install();
    let node = services::node("replay", &instance)?;
    let mut spawner = Spawner::new(
        scen_path,
        instance.clone(),
        Mode::Lockstep,
        dir.clone(),
        false,
    )?;
    if role == Role::Controller {
        // The deadline's decisions, as recorded: the solves it cut short get the same number
        // of iterations again.
        let cut = [Status::Fallback.code(), Status::BudgetExhausted.code()];
        let caps: String = rec
            .torques
            .iter()
            .filter(|t| cut.contains(&t.status))
            .map(|t| format!("{},{}\n", t.seq, t.iterations))
            .collect();
        let p = dir.join("iteration_caps.csv");
        std::fs::write(&p, caps).map_err(Failure::io(&p))?;
        spawner.extra_args = vec!["--iteration-caps".into(), p.into()];
    }
    let mut verdict = Verdict::default();
    if role == Role::Controller
        && let Some(first_seq) = rec.estimates.first().map(|e| e.seq).filter(|s| *s > 0)
    {
        let tol = stance_common::Scenario::from_toml_str(&toml, "the replayed scenario")
            .map_or(1e-12, |s| s.controller.tolerance);
        verdict.mid_run = Some(MidRun {
            first_seq,
            tolerance: tol.sqrt(),
        });
    }
    let result = (|| -> Result<(), Failure> {
        match role {
            Role::Estimator => {
                let tx_m = Sender::<Measurement>::new(&node, &instance)?;
                let tx_t = Sender::<Torque>::new(&node, &instance)?;
                let rx = Receiver::<Estimate>::new(&node, &instance)?;
                let mut child = spawner.spawn(role, 0)?;
                let r = feed_estimator(&rec, &tx_m, &tx_t, &rx, &mut verdict);
                terminate(&mut child);
                reap(role, &mut child, Duration::from_secs(10));
                r
            }
            _ => {
                let tx = Sender::<Estimate>::new(&node, &instance)?;
                let rx = Receiver::<Torque>::new(&node, &instance)?;
                let mut child = spawner.spawn(role, 0)?;
                let r = feed_controller(&rec, &tx, &rx, &mut verdict);
                terminate(&mut child);
                reap(role, &mut child, Duration::from_secs(10));
                r
            }
        }
    })();
    let v = json!({"file": file, "role": role.as_str(), "verdict": verdict.to_json(), "error": result.as_ref().err().map(|e| e.message.clone())});
    let _ = std::fs::write(
        dir.join("replay.json"),
        serde_json::to_string_pretty(&v).expect("JSON"),
    );
    result?;
    Ok(verdict)
}

fn feed_estimator(
    rec: &Recording,
    tx_m: &Sender<Measurement>,
    tx_t: &Sender<Torque>,
    rx: &Receiver<Estimate>,
    v: &mut Verdict,
) -> Result<(), Failure> {
    wait_until("the estimator subscribed", || {
        tx_m.subscribers() >= 1 && tx_t.subscribers() >= 1 && rx.publishers() >= 1
    })?;
    // Each estimate says which commands the live filter had taken (`command_seq`, protocol
    // v3): those, in tick order. A v2 recording does not say: then the torques published
    // before the estimator's wake, estimated as its publish time less the updates' compute
    // time (a torque published between the wake's take and that instant is fed early; the
    // answers then differ).
    let exact = rec.estimates.iter().any(|e| e.command_seq != NO_COMMAND);
    let mut torques: Vec<&Torque> = rec.torques.iter().collect();
    if exact {
        torques.sort_by_key(|t| (t.seq, t.t_publish_ns));
    } else {
        torques.sort_by_key(|t| t.t_publish_ns);
    }
    let mut next_torque = 0;
    let mut send_torques_while = |taken: &dyn Fn(&Torque) -> bool| -> Result<(), Failure> {
        while let Some(t) = torques.get(next_torque).filter(|t| taken(t)) {
            let mut t = **t;
            (t.t_sample_ns, t.t_publish_ns) = restamp(t.t_sample_ns, t.t_publish_ns);
            tx_t.send(t)?;
            next_torque += 1;
        }
        Ok(())
    };
    let feed = |m: &Measurement, v: &mut Verdict| -> Result<Estimate, Failure> {
        let mut s = *m;
        (s.t_sample_ns, s.t_publish_ns) = restamp(m.t_sample_ns, m.t_publish_ns);
        tx_m.send(s)?;
        v.fed += 1;
        answer(rx, m.seq)
    };
    let compare = |v: &mut Verdict, want: &Estimate, got: &Estimate| {
        let n = (want.n_states as usize).min(want.x_now.len());
        v.compare(
            want.seq,
            &[
                ("x_control", &want.x_control[..n], &got.x_control[..n]),
                ("x_now", &want.x_now[..n], &got.x_now[..n]),
            ],
            &[("n_states", want.n_states.into(), got.n_states.into())],
        );
    };
    if !rec.estimates.is_empty() && rec.estimates.iter().all(|e| e.updates > 0) {
        // As the live estimator saw them: each estimate says which measurements its wake
        // took and which commands it had taken by then.
        let by_seq: std::collections::HashMap<u64, &Measurement> =
            rec.measurements.iter().map(|m| (m.seq, m)).collect();
        for want in &rec.estimates {
            let u = u64::from(want.updates);
            if exact {
                let through = want.command_seq;
                send_torques_while(&|t| through != NO_COMMAND && t.seq <= through)?;
            } else {
                let wake = want
                    .t_publish_ns
                    .saturating_sub(want.compute_ns.saturating_mul(u));
                send_torques_while(&|t| t.t_publish_ns < wake)?;
            }
            // Which ones (protocol v3); a v2 recording's are taken to be the newest `u`
            // (wrong when the buffer overflowed while the live estimator drained it).
            let mask = match want.update_mask {
                0 if u >= 64 => u64::MAX,
                0 => (1u64 << u) - 1,
                m => m,
            };
            let mut last = None;
            for seq in masked_seqs(want.seq, mask) {
                match by_seq.get(&seq) {
                    Some(m) => last = Some(feed(m, v)?),
                    None => v.missing_inputs += 1,
                }
            }
            if let Some(got) = last.filter(|g| g.seq == want.seq) {
                compare(v, want, &got);
            }
        }
        return Ok(());
    }
    // A recording of an estimator that does not count its updates: every measurement, and
    // the torques in publish order before each.
    let recorded: std::collections::HashMap<u64, &Estimate> =
        rec.estimates.iter().map(|e| (e.seq, e)).collect();
    let mut ms: Vec<&Measurement> = rec.measurements.iter().collect();
    ms.sort_by_key(|m| m.t_publish_ns);
    for m in ms {
        send_torques_while(&|t| t.t_publish_ns < m.t_publish_ns)?;
        let got = feed(m, v)?;
        if let Some(want) = recorded.get(&m.seq) {
            compare(v, want, &got);
        }
    }
    Ok(())
}

fn feed_controller(
    rec: &Recording,
    tx: &Sender<Estimate>,
    rx: &Receiver<Torque>,
    v: &mut Verdict,
) -> Result<(), Failure> {
    wait_until("the controller subscribed", || {
        tx.subscribers() >= 1 && rx.publishers() >= 1
    })?;
    let answered: std::collections::HashMap<u64, &Torque> =
        rec.torques.iter().map(|t| (t.seq, t)).collect();
    for e in &rec.estimates {
        let Some(want) = answered.get(&e.seq) else {
            continue;
        };
        let mut s = *e;
        (s.t_sample_ns, s.t_publish_ns) = restamp(e.t_sample_ns, e.t_publish_ns);
        tx.send(s)?;
        v.fed += 1;
        let got = answer(rx, e.seq)?;
        let n = (want.n_inputs as usize).min(want.torque_nm.len());
        v.compare(
            e.seq,
            &[
                ("torque_nm", &want.torque_nm[..n], &got.torque_nm[..n]),
                ("objective", &[want.objective], &[got.objective]),
            ],
            &[
                ("status", want.status.into(), got.status.into()),
                ("iterations", want.iterations.into(), got.iterations.into()),
            ],
        );
    }
    Ok(())
}
