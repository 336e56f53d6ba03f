//! `stance replay --role estimator` feeds a fresh estimator exactly what the live one took,
//! also when timing made that irregular: a receive buffer that overflowed while the estimator
//! drained it (a gap inside one wake's updates, protocol v3 `update_mask`), and a torque that
//! reached it only after a wake its publish time precedes (`command_seq`).
//!
//! Such a wake is rare and cannot be provoked on demand, so this test writes it: a real
//! recorded run's measurements and torques, and estimates computed here by the estimator's
//! own filter (`stance_estimator::DelayKalman`, the type the process runs) for a chosen
//! pattern of wakes. The replayed answers must equal them bit for bit; with either field
//! taken away (as a v2 recording has them) the replay must report a difference.

use crate::support;

use nalgebra::SVector;
use serde_json::{Value, json};
use stance_common::Scenario;
use stance_common::wire::messages::NO_COMMAND;
use stance_estimator::{DelayKalman, Filtering};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use support::*;

/// One wake of the written estimator: the measurements it takes (increasing), and whether
/// the newest torque published before it reached it only at the next wake.
struct Wake {
    seqs: Vec<u64>,
    late: bool,
}

/// Wakes over measurements `0..n`: mostly one measurement each; every tenth from tick 3 a
/// wake that lost a measurement to its buffer mid-drain (takes k, k+2, k+3); every tenth from
/// tick 7 a wake that the previous torque reached late.
fn wakes(n: u64) -> Vec<Wake> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < n {
        if k % 10 == 3 && k + 3 < n {
            out.push(Wake {
                seqs: vec![k, k + 2, k + 3],
                late: false,
            });
            k += 4;
        } else {
            out.push(Wake {
                seqs: vec![k],
                late: k % 10 == 7,
            });
            k += 1;
        }
    }
    out
}

fn u64_of(v: &Value, f: &str) -> u64 {
    v[f].as_u64().unwrap_or_else(|| panic!("{f} in {v}"))
}

fn floats(v: &Value, f: &str) -> Vec<f64> {
    v[f].as_array()
        .unwrap_or_else(|| panic!("{f} in {v}"))
        .iter()
        .map(|x| x.as_f64().expect("a finite float"))
        .collect()
}

#[test]
fn replay_feeds_the_measurements_and_commands_the_estimates_name() {
    let _one = serial();
    let dir = tmp("replay-irregular");
    let inst = format!("rpirr{}", std::process::id());
    // A delayed body (sensory 60 ms, motor 40 ms): the prediction uses the commands.
    let sc = scenario("quiet-standing.toml");
    ok(&run_bg(&sc, "1", &inst, &dir, &["--record"])
        .wait_with_output()
        .unwrap());
    let bytes = std::fs::read(dir.join("recording.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let idx = summary
        .metadata_indexes
        .iter()
        .find(|i| i.name == "stance")
        .expect("the stance metadata record");
    let metadata = mcap::read::metadata(&bytes, idx).unwrap();
    let toml = &metadata.metadata["scenario_toml"];
    let scenario = Scenario::from_toml_str(toml, "recording").unwrap();
    assert_eq!(scenario.delay_samples(), (6, 4), "quiet-standing's delays");

    let mut measurements = BTreeMap::new();
    let mut torques = BTreeMap::new();
    let mut estimate_channel = None;
    let mut live_commands = 0;
    let mut kept = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let name = m.channel.schema.as_ref().unwrap().name.clone();
        match name.as_str() {
            "stance.v3.Measurement" => {
                measurements.insert(u64_of(&v, "seq"), v);
                kept.push(m);
            }
            "stance.v3.Torque" => {
                torques.insert(u64_of(&v, "seq"), v);
                kept.push(m);
            }
            "stance.v3.Estimate" => {
                // What the live estimator said of its wake.
                let (seq, mask) = (u64_of(&v, "seq"), u64_of(&v, "update_mask"));
                assert_eq!(mask & 1, 1, "{v}");
                assert_eq!(u64::from(mask.count_ones()), u64_of(&v, "updates"), "{v}");
                let c = u64_of(&v, "command_seq");
                assert!(c == NO_COMMAND || c < seq, "{v}");
                live_commands += u64::from(c != NO_COMMAND);
                estimate_channel = Some(m.channel.clone());
            }
            _ => {}
        }
    }
    let estimate_channel = estimate_channel.expect("an estimate channel");
    assert!(
        live_commands >= 80,
        "{live_commands} live estimates name a command"
    );
    let n = measurements.len() as u64;
    assert!(n >= 90, "{n} measurements in 1 s at 100 Hz");
    assert!(
        (0..n).all(|k| measurements.contains_key(&k)),
        "the recorder missed a measurement"
    );

    // The wakes, and the torques they leave: none answers a measurement inside a wake (its
    // estimate was never published).
    let plan = wakes(n);
    for w in plan.iter().filter(|w| w.seqs.len() > 1) {
        for k in w.seqs[0]..*w.seqs.last().unwrap() {
            torques.remove(&k);
        }
    }
    kept.retain(|m| {
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        m.channel.schema.as_ref().unwrap().name != "stance.v3.Torque"
            || torques.contains_key(&u64_of(&v, "seq"))
    });
    // The newest torque a wake took: the newest published before it (as timing had it live),
    // or the one before that for a late wake.
    let command_seq = |w: &Wake| {
        let t_wake = u64_of(&measurements[w.seqs.last().unwrap()], "t_publish_ns");
        let mut before = torques
            .iter()
            .filter(|(_, t)| u64_of(t, "t_publish_ns") < t_wake)
            .map(|(s, _)| *s)
            .rev();
        let newest = before.next();
        if w.late { before.next() } else { newest }.unwrap_or(NO_COMMAND)
    };

    // The estimates a live estimator makes on these wakes, by its own filter.
    let mut filter = DelayKalman::<4, 2>::new(
        &scenario,
        Filtering::for_controller(scenario.controller.kind),
    )
    .unwrap();
    let mut given = None::<u64>;
    let mut estimates = Vec::new();
    for w in &plan {
        let through = command_seq(w);
        for (s, t) in torques.range(given.map_or(0, |g| g + 1)..) {
            if through == NO_COMMAND || *s > through {
                break;
            }
            let u = floats(t, "torque_nm");
            filter.record_command(*s, SVector::from_fn(|i, _| u[i]));
            given = Some(*s);
        }
        let mut out = None;
        for &k in &w.seqs {
            let m = &measurements[&k];
            let y = floats(m, "y");
            let a = floats(m, "applied_torque_nm");
            out = Some(filter.update(
                k,
                &SVector::from_fn(|i, _| y[i]),
                &SVector::from_fn(|i, _| a[i]),
            ));
        }
        let (out, last) = (out.unwrap(), *w.seqs.last().unwrap());
        let m = &measurements[&last];
        let mask: u64 = w.seqs.iter().map(|k| 1u64 << (last - k)).sum();
        estimates.push(json!({
            "seq": last,
            "t_sample_ns": u64_of(m, "t_sample_ns"),
            "t_publish_ns": u64_of(m, "t_publish_ns") + 1_000,
            "n_states": 4,
            "updates": w.seqs.len(),
            "x_control": out.control.as_slice(),
            "x_now": out.now.as_slice(),
            "compute_ns": 100,
            "command_seq": through,
            "update_mask": mask,
        }));
    }
    let gaps = plan.iter().filter(|w| w.seqs.len() > 1).count();
    let late: Vec<u64> = plan.iter().filter(|w| w.late).map(|w| w.seqs[0]).collect();
    assert!(
        gaps >= 8 && late.len() >= 8,
        "{gaps} gap wakes, {late:?} late"
    );

    let write = |file: &Path, strip: &[&str]| {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(file).unwrap(),
        ))
        .unwrap();
        for m in &kept {
            w.write(m).unwrap();
        }
        for (i, e) in estimates.iter().enumerate() {
            let mut e = e.clone();
            for f in strip {
                e.as_object_mut().unwrap().remove(*f);
            }
            let t = u64_of(&e, "t_publish_ns");
            w.write(&mcap::Message {
                channel: Arc::clone(&estimate_channel),
                sequence: i as u32,
                log_time: t,
                publish_time: t,
                data: Cow::Owned(serde_json::to_vec(&e).unwrap()),
            })
            .unwrap();
        }
        w.write_metadata(&metadata).unwrap();
        w.finish().unwrap();
    };
    let replay = |file: &Path| {
        let out = stance(&[
            "replay",
            file.to_str().unwrap(),
            "--role",
            "estimator",
            "--json",
        ]);
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
        (out.status.success(), v)
    };

    let exact = dir.join("irregular.mcap");
    write(&exact, &[]);
    let (success, v) = replay(&exact);
    assert!(success, "{v:#}");
    assert_eq!(v["identical"], true, "{v:#}");
    assert_eq!(v["compared"], plan.len(), "{v:#}");
    assert_eq!(v["equal"], plan.len(), "{v:#}");
    assert_eq!(v["fed"], plan.iter().map(|w| w.seqs.len()).sum::<usize>());
    assert_eq!(v["missing_inputs"], 0);

    // Without the mask the newest `updates` are fed: the first gap wake (3, 5, 6) differs.
    let no_mask = dir.join("no-mask.mcap");
    write(&no_mask, &["update_mask"]);
    let (success, v) = replay(&no_mask);
    assert!(!success && v["identical"] == false, "{v:#}");
    assert_eq!(v["first_difference"]["seq"], 6, "{v:#}");

    // Without `command_seq` the torques go by publish time: the first late one is fed before
    // its wake, which differs.
    let no_command = dir.join("no-command-seq.mcap");
    write(&no_command, &["command_seq"]);
    let (success, v) = replay(&no_command);
    assert!(!success && v["identical"] == false, "{v:#}");
    assert_eq!(v["first_difference"]["seq"], late[0], "{v:#}");
}
