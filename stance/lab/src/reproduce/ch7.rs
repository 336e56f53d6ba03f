//! Chapter 7: COP control with the foot (transient and steady, two noise levels; Tables
//! 7.1-7.2, Figs. 7.3-7.9).

use super::{Claim, Lab, NOT, REPRODUCED, deg, f, trajectory};
use crate::analyze::sdf_points;
use crate::human::{range, six};
use crate::{plots, recording};
use stance_common::measures::analysis;
use stance_loop::core::Failure;
use std::fmt::Write as _;

/// The chapter 7 table: sway, motion share, COP, COM and torques per case.
pub(super) fn table(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mut c7 = String::new();
    for case in ["transient", "steady"] {
        for e in ["0.01", "0.1"] {
            let n = format!("ch7-cop-{case}-{e}");
            let _ = writeln!(
                c7,
                "| {case} | {e} | {:.4} | {:.4} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                lab.runs.angle_sd(&n, 0, "angle_rad").to_degrees(),
                lab.runs.angle_sd(&n, 1, "angle_rad").to_degrees(),
                f(&lab.runs.get(&n)["motion_share"]["ankle_share"]),
                f(&lab.runs.get(&n)["cop_m"]["rms"]) * 100.0,
                f(&lab.runs.get(&n)["com_m"]["rms"]) * 100.0,
                lab.runs.torque_rms(&n, 0, "torque_nm"),
                lab.runs.torque_rms(&n, 1, "torque_nm"),
            );
        }
    }
    lab.tables.c7 = c7;
    Ok(())
}

/// §7.2.2: coordination, COP vs COM, hip vs ankle torque.
pub(super) fn claims(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let (lo, hi) = ("ch7-cop-steady-0.01", "ch7-cop-steady-0.1");
    let small_ankle = lab.runs.angle_sd(lo, 0, "angle_rad") > lab.runs.angle_sd(lo, 1, "angle_rad");
    let large_hip = lab.runs.angle_sd(hi, 1, "angle_rad") > lab.runs.angle_sd(hi, 0, "angle_rad");
    lab.claims.push(Claim {
        id: "§7.2.2 coordination (Fig. 7.8)",
        section: "§7.2.2",
        thesis: "steady state under COP control: at the small noise level the ankle moves more than the hip; at the large level the hip moves more than the ankle".into(),
        ours: format!(
            "sd of the angles [deg], ankle / hip: noise 0.01 {:.4} / {:.4}; noise 0.1 {:.4} / {:.4}",
            lab.runs.angle_sd(lo, 0, "angle_rad").to_degrees(),
            lab.runs.angle_sd(lo, 1, "angle_rad").to_degrees(),
            lab.runs.angle_sd(hi, 0, "angle_rad").to_degrees(),
            lab.runs.angle_sd(hi, 1, "angle_rad").to_degrees()
        ),
        verdict: if small_ankle && large_hip { REPRODUCED } else { NOT },
        reason: format!(
            "ankle > hip at 0.01: {small_ankle}; hip > ankle at 0.1: {large_hip}. Likely reason when not: the noise enters both joints with the same torque level (the thesis does not say how it enters), and the hip is the lighter, faster segment"
        ),
    });
    let cop_more = ["ch7-cop-steady-0.01", "ch7-cop-steady-0.1"]
        .iter()
        .all(|n| f(&lab.runs.get(n)["cop_m"]["rms"]) > f(&lab.runs.get(n)["com_m"]["rms"]));
    lab.claims.push(Claim {
        id: "§7.2.2 COP vs COM (Fig. 7.6)",
        section: "§7.2.2",
        thesis: "the COP shows greater displacements than the COM".into(),
        ours: "rms COP and COM [cm]: see the table below".into(),
        verdict: if cop_more { REPRODUCED } else { NOT },
        reason: format!("rms COP > rms COM at both levels: {cop_more}"),
    });
    let hip_torque = ["ch7-cop-steady-0.01", "ch7-cop-steady-0.1"]
        .iter()
        .all(|n| lab.runs.torque_rms(n, 1, "torque_nm") > lab.runs.torque_rms(n, 0, "torque_nm"));
    lab.claims.push(Claim {
        id: "§7.2.2 torques (Fig. 7.7)",
        section: "§7.2.2",
        thesis: "the hip torque is substantially larger than the ankle torque".into(),
        ours: "rms torques [N·m]: see the table below".into(),
        verdict: if hip_torque { REPRODUCED } else { NOT },
        reason: format!("rms hip torque > rms ankle torque at both levels: {hip_torque}"),
    });
    Ok(())
}

/// Figs. 7.3-7.9.
pub(super) fn figures(lab: &mut Lab<'_>) -> Result<(), Failure> {
    for (case, ids) in [
        ("transient", ["7-3", "7-4", "7-5"]),
        ("steady", ["7-6", "7-8", "7-7"]),
    ] {
        let mut com_cop = Vec::new();
        let mut ang = Vec::new();
        let mut tq = Vec::new();
        for e in ["0.01", "0.1"] {
            let t = trajectory(
                &lab.run(&format!("ch7-cop-{case}-{e}")),
                &[
                    "com_m",
                    "cop_m",
                    "true_ankle_rad",
                    "true_hip_rad",
                    "applied_ankle_torque_nm",
                    "applied_hip_torque_nm",
                ],
            )?;
            com_cop.push((format!("COM {e}"), t[0].clone()));
            com_cop.push((format!("COP {e}"), t[1].clone()));
            ang.push((format!("ankle {e}"), deg(&t[2])));
            ang.push((format!("hip {e}"), deg(&t[3])));
            tq.push((format!("ankle {e}"), t[4].clone()));
            tq.push((format!("hip {e}"), t[5].clone()));
        }
        lab.figure(
            &format!("fig-{}.svg", ids[0]),
            &format!("Fig. {}: COM and COP, {case}", ids[0].replace('-', ".")),
            "t [s]",
            "[m]",
            &com_cop,
            false,
        )?;
        lab.figure(
            &format!("fig-{}.svg", ids[1]),
            &format!("Fig. {}: angles, {case}", ids[1].replace('-', ".")),
            "t [s]",
            "[deg]",
            &ang,
            false,
        )?;
        lab.figure(
            &format!("fig-{}.svg", ids[2]),
            &format!("Fig. {}: torques, {case}", ids[2].replace('-', ".")),
            "t [s]",
            "[N·m]",
            &tq,
            false,
        )?;
    }
    {
        let sdfs: Vec<plots::Series> = ["0.01", "0.1"]
            .iter()
            .map(|e| {
                (
                    format!("COP, noise {e}"),
                    sdf_points(lab.runs.get(&format!("ch7-cop-steady-{e}")), "cop_m2"),
                )
            })
            .collect();
        lab.figure(
            "fig-7-9.svg",
            "Fig. 7.9: SDF of the COP, steady state (model only: no experimental data here)",
            "Δt [s]",
            "<Δl²> [m²]",
            &sdfs,
            true,
        )?;
    }
    Ok(())
}

/// The six measures' names, as `docs/HUMAN.md`'s tables head them.
const SIX: [&str; 6] = [
    "RMS [mm]",
    "mean velocity [mm/s]",
    "D_s [mm²/s]",
    "H_s",
    "H_l",
    "Δt_c [s]",
];

/// The model's steady COP of the run `name` (every sample), m, and its interval.
fn cop_of(lab: &Lab<'_>, name: &str) -> Result<(Vec<f64>, f64), Failure> {
    let t = trajectory(&lab.run(name), &["cop_m"])?;
    let dt = t[0].get(1).map_or(f64::NAN, |b| b.0 - t[0][0].0);
    Ok((t[0].iter().map(|p| p.1).collect(), dt))
}

/// Fig. 7.9 against real sway: the model's steady COP (noise 0.1 and 0.01) against the
/// recordings of quiet standing in `--data` (the shared trials of Santos & Duarte 2016): the
/// six measures of `docs/HUMAN.md` and the SDF on one figure. The model runs at 10 Hz, the
/// recordings at 100 Hz: the mean velocity of both is taken at 10 Hz (the recordings averaged
/// over 10 samples, then decimated), the SDF at each one's own rate.
pub(super) fn fig_7_9_recordings(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let data = lab.o.data.clone();
    let mut files: Vec<_> = std::fs::read_dir(&data)
        .map_err(Failure::io(&data))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".csv.gz"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Failure::usage(format!(
            "{}: no recordings (*.csv.gz with t_s and cop_ap_mm) for Fig. 7.9",
            data.display()
        )));
    }
    let (cop, dt) = cop_of(lab, "ch7-cop-steady-0.1")?;
    let rate = 1.0 / dt;
    let mut recs = Vec::new();
    let mut curves = Vec::new();
    for p in &files {
        let r = recording::load(p)?;
        recs.push(analysis::sway_measures(&r.cop_m, r.dt_s, Some(rate)));
        curves.push(analysis::sdf(&r.cop_m, r.dt_s, 10.0));
    }
    let model = analysis::sway_measures(&cop, dt, Some(rate));
    let mut outside = Vec::new();
    let mut cells = Vec::new();
    for (i, (name, v)) in SIX.iter().zip(six(&model)).enumerate() {
        let (lo, hi) = range(&recs, i);
        if !(lo..=hi).contains(&v) {
            outside.push(*name);
        }
        cells.push(format!("{name} {v:.3} [{lo:.3}, {hi:.3}]"));
    }
    let inside = outside.is_empty();
    lab.claims.push(Claim {
        id: "Fig. 7.9 against recordings",
        section: "§7.2.2",
        thesis: "the model's SDF of the COP (steady state) does not match a single trial of a quiet-standing adult (76 kg, 1.76 m): \"the mismatch is almost certainly due to the omission of the neural delays from our model\"".into(),
        ours: format!(
            "noise 0.1, model [range of the {} recordings]: {}",
            recs.len(),
            cells.join("; ")
        ),
        verdict: if inside { NOT } else { REPRODUCED },
        reason: if inside {
            "no mismatch: inside the recordings' range on all six measures".into()
        } else {
            format!(
                "the mismatch holds: outside the recordings' range on {} (mean velocity at 10 Hz for both). Beside the delays the thesis names, its white joint torque is in the COP itself, so the COP is rough at short lags; `scenarios/quiet-standing.toml` (sensory and motor delay, muscle activation, an external disturbance) is inside on all six (docs/HUMAN.md)",
                outside.join(", ")
            )
        },
    });
    // The figure: the model's two levels and the recordings' min / median / max per lag.
    let mut series: Vec<plots::Series> = Vec::new();
    for e in ["0.01", "0.1"] {
        series.push((
            format!("model COP, noise {e}"),
            sdf_points(lab.runs.get(&format!("ch7-cop-steady-{e}")), "cop_m2"),
        ));
    }
    let n = curves.iter().map(Vec::len).min().unwrap_or(0);
    for (label, pick) in [("min", 0usize), ("median", 1), ("max", 2)] {
        let pts = (1..n)
            .step_by(5)
            .map(|j| {
                let mut v: Vec<f64> = curves.iter().map(|c| c[j].1).collect();
                // Sorted by the median.
                let med = analysis::median(&mut v).unwrap_or(f64::NAN);
                (curves[0][j].0, [v[0], med, v[v.len() - 1]][pick])
            })
            .collect();
        series.push((format!("recordings ({label} of {})", curves.len()), pts));
    }
    lab.figure(
        "fig-7-9-recordings.svg",
        "Fig. 7.9 against real sway: SDF of the COP, model and recordings (Santos & Duarte 2016)",
        "Δt [s]",
        "<Δl²> [m²]",
        &series,
        true,
    )
}
