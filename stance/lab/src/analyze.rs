//! `stance analyze RUN_DIR`: the thesis's measures of one run (torque energy over windows,
//! sway of angles, COM and COP, the stabilogram diffusion function with the Collins-De Luca
//! fit, motion shares), written to `analysis.json` and `sdf.svg`.

use super::plots;
use serde_json::{Value, json};
use stance_common::Scenario;
use stance_common::measures::analysis::{self, Sway};
use stance_common::measures::table::{Table, unit_suffix};
use stance_loop::core::Failure;
use std::path::Path;

/// Lags of the SDF, s (thesis §4.7.2: Δt from 0 to 10 s).
pub const SDF_MAX_LAG_S: f64 = 10.0;
/// The rate mean velocities are compared at, Hz: the shared recordings' 100 Hz (a faster
/// signal is block-averaged down to it; a slower one is measured at its own rate).
pub const VELOCITY_RATE_HZ: f64 = 100.0;
/// Energy windows of Table 4.4, s.
pub const WINDOWS_S: [(f64, f64); 4] = [(0.0, 5.0), (5.0, 10.0), (10.0, 15.0), (15.0, 20.0)];

fn sway_json(s: &Sway) -> Value {
    json!({"rms": s.rms, "sd": s.sd, "mean": s.mean, "range": s.range})
}

fn col(t: &Table, name: &str) -> Result<Vec<f64>, Failure> {
    let c = t
        .column(name)
        .ok_or_else(|| Failure::runtime(format!("trajectory.csv has no column `{name}`")))?;
    Ok(t.values(c).collect())
}

/// SDF points and fits of `x`, JSON: `fit` is the fixed-region Collins-De Luca fit (short
/// ≤ 1 s, long 1-10 s), `breakpoint_fit` the two log-log lines with the breakpoint searched
/// in 0.2-3 s.
pub fn sdf_json(x: &[f64], dt_s: f64) -> Value {
    let pts = analysis::sdf(x, dt_s, SDF_MAX_LAG_S);
    let fit = analysis::fit_sdf_regions(&pts, analysis::SHORT_REGION_S, analysis::LONG_REGION_S);
    let breakpoint = analysis::fit_sdf_breakpoint(&pts, analysis::BREAKPOINT_WINDOW_S, 3);
    // Points every 0.1 s (or every sample when coarser) keep the JSON small.
    let stride = ((0.1 / dt_s).round() as usize).max(1);
    let sampled: Vec<[f64; 2]> = pts.iter().step_by(stride).map(|(t, m)| [*t, *m]).collect();
    json!({"fit": fit, "breakpoint_fit": breakpoint, "points": sampled})
}

/// `stance analyze PATH [--json]`: a recording's sway measures (nothing written), or a run
/// directory's whole analysis (written into it), printed or as JSON.
pub fn command(path: &Path, json: bool) -> Result<(), Failure> {
    if path.is_file() {
        let m = recording_measures(&super::recording::load(path)?);
        if json {
            println!("{}", serde_json::to_string_pretty(&m).expect("plain data"));
        } else {
            print_measures(&path.display().to_string(), &m);
        }
    } else {
        let v = analyze(path)?;
        if json {
            println!("{}", serde_json::to_string_pretty(&v).expect("plain data"));
        } else {
            print(&v);
        }
    }
    Ok(())
}

/// Analyses the run directory `dir` (its `trajectory.csv` and `scenario.toml`).
pub fn analyze(dir: &Path) -> Result<Value, Failure> {
    let scenario = Scenario::load(dir.join("scenario.toml"))?;
    let traj = Table::read_csv(&dir.join("trajectory.csv"))
        .map_err(|e| Failure::runtime(format!("{}: {e}", dir.join("trajectory.csv").display())))?;
    let model = scenario.model();
    let dt = scenario.dt_s;
    let nu = model.nu();
    let mut joints = Vec::new();
    let t_end = traj.rows() as f64 * dt;
    let half = |x: &[f64], first: bool| -> Vec<f64> {
        let h = x.len() / 2;
        if first {
            x[..h].to_vec()
        } else {
            x[h..].to_vec()
        }
    };
    let mut angles: Vec<Vec<f64>> = Vec::new();
    for (i, u) in model.inputs().iter().enumerate() {
        let (sa, sr) = (&model.states()[i], &model.states()[nu + i]);
        let angle = col(&traj, &format!("true_{}_{}", sa.name, unit_suffix(sa.unit)))?;
        let rate = col(&traj, &format!("true_{}_{}", sr.name, unit_suffix(sr.unit)))?;
        let torque = col(&traj, &format!("applied_{}_nm", u.name))?;
        let abs_u: Vec<f64> = torque.iter().map(|v| v.abs()).collect();
        let windows: Vec<Value> = WINDOWS_S
            .iter()
            .copied()
            .chain(std::iter::once((0.0, t_end)))
            .map(|w| {
                let signed = analysis::energy(&torque, &rate, dt, w);
                let abs_rate: Vec<f64> = rate.iter().map(|v| v.abs()).collect();
                let abs = analysis::energy(&abs_u, &abs_rate, dt, w);
                json!({"from_s": w.0, "to_s": w.1, "signed": signed, "abs": abs})
            })
            .collect();
        joints.push(json!({
            "joint": sa.name,
            "input": u.name,
            "angle_rad": sway_json(&analysis::sway(&angle)),
            "angle_first_half_rad": sway_json(&analysis::sway(&half(&angle, true))),
            "angle_second_half_rad": sway_json(&analysis::sway(&half(&angle, false))),
            "rate_rad_s": sway_json(&analysis::sway(&rate)),
            "torque_nm": sway_json(&analysis::sway(&torque)),
            "torque_first_half_nm": sway_json(&analysis::sway(&half(&torque, true))),
            "torque_second_half_nm": sway_json(&analysis::sway(&half(&torque, false))),
            "peak_torque_nm": abs_u.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max),
            "final_angle_rad": angle.last().copied(),
            "energy": windows,
        }));
        angles.push(angle);
    }
    let cop = col(&traj, "cop_m")?;
    let com = col(&traj, "com_m")?;
    let share = (angles.len() == 2).then(|| {
        json!({
            "ankle_share": analysis::motion_share(&angles[0], &angles[1]),
            "ankle_share_first_half": analysis::motion_share(&half(&angles[0], true), &half(&angles[1], true)),
            "ankle_share_second_half": analysis::motion_share(&half(&angles[0], false), &half(&angles[1], false)),
        })
    });
    let summary: Value = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let v = json!({
        "scenario": scenario.name,
        "description": scenario.description,
        "dt_s": dt,
        "samples": traj.rows(),
        "expected_samples": scenario.samples(),
        "fell_at_s": summary["processes"]["fell_at_s"],
        "joints": joints,
        "cop_m": sway_json(&analysis::sway(&cop)),
        "cop_first_half_m": sway_json(&analysis::sway(&half(&cop, true))),
        "cop_second_half_m": sway_json(&analysis::sway(&half(&cop, false))),
        "com_m": sway_json(&analysis::sway(&com)),
        "cop_measures": analysis::sway_measures(&cop, dt, Some(VELOCITY_RATE_HZ)),
        "com_measures": analysis::sway_measures(&com, dt, Some(VELOCITY_RATE_HZ)),
        "motion_share": share,
        "sdf": {
            "cop_m2": sdf_json(&cop, dt),
            "cop_first_half_m2": sdf_json(&half(&cop, true), dt),
            "cop_second_half_m2": sdf_json(&half(&cop, false), dt),
            "angle0_rad2": sdf_json(&angles[0], dt),
        },
    });
    std::fs::write(
        dir.join("analysis.json"),
        serde_json::to_string_pretty(&v).expect("plain data"),
    )
    .map_err(|e| Failure::runtime(format!("{}: {e}", dir.join("analysis.json").display())))?;
    let pts = |key: &str| sdf_points(&v, key);
    plots::xy(
        &dir.join("sdf.svg"),
        &format!("{}: stabilogram diffusion function", scenario.name),
        "Δt [s]",
        "<Δx²>",
        &[
            ("COP [m²]".to_string(), pts("cop_m2")),
            (
                format!("{} [rad²]", model.states()[0].name),
                pts("angle0_rad2"),
            ),
        ],
        true,
    )?;
    Ok(v)
}

/// The SDF points `(Δt, <Δx²>)` stored under `sdf.<key>` of an analysis.
pub fn sdf_points(v: &Value, key: &str) -> Vec<(f64, f64)> {
    v["sdf"][key]["points"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// The sway measures of a recording's COP.
pub fn recording_measures(rec: &super::recording::Recording) -> analysis::SwayMeasures {
    analysis::sway_measures(&rec.cop_m, rec.dt_s, Some(VELOCITY_RATE_HZ))
}

/// Prints sway measures in one block, mm.
pub fn print_measures(what: &str, m: &analysis::SwayMeasures) {
    println!(
        "{what}: {} samples at {:.0} Hz ({:.1} s)",
        m.samples,
        m.rate_hz,
        m.samples as f64 / m.rate_hz
    );
    println!(
        "  RMS {:.2} mm   mean velocity {:.2} mm/s (at {:.0} Hz)",
        m.rms_mm, m.mean_velocity_mm_s, m.velocity_rate_hz
    );
    println!(
        "  SDF, fixed regions (short ≤ 1 s, long 1-10 s): D_s {:.2} mm²/s  D_l {:.2} mm²/s  H_s {:.3}  H_l {:.3}  Δt_c {:.2} s  x_c² {:.2} mm²",
        m.d_short_mm2_s, m.d_long_mm2_s, m.h_short, m.h_long, m.critical_dt_s, m.critical_msd_mm2
    );
    if let Some(b) = &m.breakpoint {
        println!(
            "  SDF, breakpoint searched in {:.1}-{:.1} s: D_s {:.2} mm²/s  D_l {:.2} mm²/s  H_s {:.3}  H_l {:.3}  Δt_c {:.2} s  x_c² {:.2} mm²",
            analysis::BREAKPOINT_WINDOW_S.0,
            analysis::BREAKPOINT_WINDOW_S.1,
            b.d_short,
            b.d_long,
            b.h_short,
            b.h_long,
            b.critical_dt_s,
            b.critical_msd
        );
    }
}

/// Prints the analysis in a few lines.
pub fn print(v: &Value) {
    println!("── {} ──", v["scenario"].as_str().unwrap_or("?"));
    for j in v["joints"].as_array().into_iter().flatten() {
        let e: Vec<String> = j["energy"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|w| {
                format!(
                    "[{},{}) {:.4}",
                    w["from_s"],
                    w["to_s"].as_f64().map_or("?".into(), |t| format!("{t}")),
                    w["abs"].as_f64().unwrap_or(f64::NAN)
                )
            })
            .collect();
        println!(
            "{:<12} angle rms {:.3e} rad  sd {:.3e}  torque rms {:.3e} N·m  Σ|u·ω| {}",
            j["joint"].as_str().unwrap_or("?"),
            j["angle_rad"]["rms"].as_f64().unwrap_or(f64::NAN),
            j["angle_rad"]["sd"].as_f64().unwrap_or(f64::NAN),
            j["torque_nm"]["rms"].as_f64().unwrap_or(f64::NAN),
            e.join("  ")
        );
    }
    println!(
        "COP rms {:.3e} m  range {:.3e} m;  COM rms {:.3e} m",
        v["cop_m"]["rms"].as_f64().unwrap_or(f64::NAN),
        v["cop_m"]["range"].as_f64().unwrap_or(f64::NAN),
        v["com_m"]["rms"].as_f64().unwrap_or(f64::NAN)
    );
    let f = &v["sdf"]["cop_m2"]["fit"];
    if !f.is_null() {
        println!(
            "SDF of the COP: D_s {:.3e} m²/s, D_l {:.3e} m²/s, H_s {:.3}, H_l {:.3}, critical Δt {:.2} s",
            f["d_short"].as_f64().unwrap_or(f64::NAN),
            f["d_long"].as_f64().unwrap_or(f64::NAN),
            f["h_short"].as_f64().unwrap_or(f64::NAN),
            f["h_long"].as_f64().unwrap_or(f64::NAN),
            f["critical_dt_s"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let m = |k: &str| v["cop_measures"][k].as_f64().unwrap_or(f64::NAN);
    if !v["cop_measures"].is_null() {
        println!(
            "COP sway: RMS {:.2} mm, mean velocity {:.2} mm/s (at {:.0} Hz), D_s {:.2} mm²/s, H_s {:.3}, H_l {:.3}, Δt_c {:.2} s (fixed regions)",
            m("rms_mm"),
            m("mean_velocity_mm_s"),
            m("velocity_rate_hz"),
            m("d_short_mm2_s"),
            m("h_short"),
            m("h_long"),
            m("critical_dt_s")
        );
    }
    if let Some(s) = v["motion_share"]["ankle_share"].as_f64() {
        println!("ankle share of the joint motion {s:.3} (0.5: equal)");
    }
}
