//! Chapter 5: delays (SDHOC vs LQR, Tables 5.1-5.3, Fig. 5.2) and estimation (SEHOC vs LQG
//! vs PID, Tables 5.4-5.7, Figs. 5.5-5.8).

use super::{Claim, Lab, NOT, ORDERING, REPRODUCED, deg, f, fmt_e, trajectory};
use crate::analyze::sdf_points;
use crate::plots;
use stance_loop::core::Failure;
use std::fmt::Write as _;

/// The three controllers of §5.3, as in the scenario names.
const CTL: [&str; 3] = ["pid", "lqg", "sehoc"];

/// Table 5.3 and §5.2.1: energy from four initial states, sway with and without delay.
pub(super) fn table_5_3_and_delay(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let t53 = [
        [0.3161, 0.7243, 1.4204, 3.0829],
        [0.2145, 0.4795, 0.9591, 1.9658],
    ];
    let x0s = ["0.1", "0.5", "2", "10"];
    let mut t53_rows = String::new();
    let mut lqr_more = 0;
    let mut delay_more = true;
    let mut delay_rows = String::new();
    for (k, kind) in ["lqr", "sdhoc"].iter().enumerate() {
        let e: Vec<f64> = x0s
            .iter()
            .map(|x| lab.runs.energy(&format!("ch5-{kind}-{x}"), 0, 4))
            .collect();
        let _ = writeln!(
            t53_rows,
            "| {} | {} | {} |",
            kind.to_uppercase(),
            t53[k]
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(" / "),
            e.iter().map(|v| fmt_e(*v)).collect::<Vec<_>>().join(" / ")
        );
        let mut cells = Vec::new();
        for x in x0s {
            let (d, nd) = (
                lab.runs.angle_rms(&format!("ch5-{kind}-{x}"), 0),
                lab.runs.angle_rms(&format!("ch5-{kind}-{x}-nodelay"), 0),
            );
            delay_more &= d > nd;
            cells.push(format!("{:.4} / {:.4}", d.to_degrees(), nd.to_degrees()));
        }
        let _ = writeln!(
            delay_rows,
            "| {} | {} |",
            kind.to_uppercase(),
            cells.join(" | ")
        );
    }
    for x in x0s {
        if lab.runs.energy(&format!("ch5-lqr-{x}"), 0, 4)
            > lab.runs.energy(&format!("ch5-sdhoc-{x}"), 0, 4)
        {
            lqr_more += 1;
        }
    }
    lab.claims.push(Claim {
        id: "Table 5.3",
        section: "§5.2.1",
        thesis: "with one unit of delay, LQR spends more energy than SDHOC [2,2] from each of the four initial states".into(),
        ours: "Σ|u·ω| from [0.1, 0.1], [0.5, 0.5], [2, 2], [10, 10] (deg, deg/s): see the table below".into(),
        verdict: if lqr_more == 4 { ORDERING } else { NOT },
        reason: format!("LQR > SDHOC in {lqr_more} of 4 initial states (the thesis's LQR here is not defined beyond \"LQR\"; ours is the infinite-horizon gain of the same quadratic weights)"),
    });
    lab.claims.push(Claim {
        id: "§5.2.1 delay (Fig. 5.2)",
        section: "§5.2.1",
        thesis: "for both LQR and SDHOC the delay creates more sway than the model without delay"
            .into(),
        ours: "rms x1 [deg] with / without delay: see the table below".into(),
        verdict: if delay_more { REPRODUCED } else { NOT },
        reason: format!(
            "rms with delay > without, both controllers, all four initial states: {delay_more}"
        ),
    });
    lab.tables.t53 = t53_rows;
    lab.tables.delay = delay_rows;
    Ok(())
}

/// Fig. 5.2: from [2°, 2°/s] with and without delay.
pub(super) fn fig_5_2(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mut series = Vec::new();
    for (kind, d) in [
        ("lqr", ""),
        ("lqr", "-nodelay"),
        ("sdhoc", ""),
        ("sdhoc", "-nodelay"),
    ] {
        let t = trajectory(&lab.run(&format!("ch5-{kind}-2{d}")), &["true_theta_rad"])?;
        series.push((
            format!(
                "{}{}",
                kind.to_uppercase(),
                if d.is_empty() { " delay" } else { " no delay" }
            ),
            deg(&t[0]),
        ));
    }
    lab.figure(
        "fig-5-2.svg",
        "Fig. 5.2: from [2°, 2°/s], x1",
        "t [s]",
        "x1 [deg]",
        &series,
        false,
    )?;
    Ok(())
}

/// Table 5.5: restoration speed and control amplitude.
pub(super) fn table_5_5(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let ctl = CTL;
    let settle = |n: &str| -> Result<f64, Failure> {
        // First time |x1| falls below 0.5° (a sixth of the 3° start).
        let t = trajectory(&lab.run(n), &["true_theta_rad"])?;
        Ok(t[0]
            .iter()
            .find(|(_, v)| v.abs() < 0.5f64.to_radians())
            .map_or(f64::NAN, |p| p.0))
    };
    let mut rest = Vec::new();
    for c in ctl {
        let n = format!("ch5-{c}-restoration");
        rest.push((
            settle(&n)?,
            f(&lab.runs.get(&n)["joints"][0]["peak_torque_nm"]),
        ));
    }
    let pid_fastest = rest[0].0 <= rest[1].0 && rest[0].0 <= rest[2].0;
    let sehoc_second = rest[2].0 <= rest[1].0;
    let sehoc_peak = rest[2].1 >= rest[0].1 && rest[2].1 >= rest[1].1;
    lab.claims.push(Claim {
        id: "Table 5.5 (Fig. 5.5)",
        section: "§5.3.2",
        thesis: "restoration from [3°, 0.5°/s]: PID is fastest, SEHOC second; SEHOC's control amplitude is the largest".into(),
        ours: format!(
            "first time |x1| < 0.5° and peak |u| [N·m]: {}",
            ctl.iter()
                .zip(&rest)
                .map(|(c, (t, u))| format!("{} {t:.2} s, {u:.1}", c.to_uppercase()))
                .collect::<Vec<_>>()
                .join("; ")
        ),
        verdict: if pid_fastest && sehoc_second && sehoc_peak { REPRODUCED } else { NOT },
        reason: format!("PID fastest: {pid_fastest}; SEHOC second: {sehoc_second}; SEHOC largest peak torque: {sehoc_peak}"),
    });
    Ok(())
}

/// Table 5.7 and Figs. 5.6-5.7: energy and sway in maintenance.
pub(super) fn table_5_7_and_sway(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let ctl = CTL;
    let t57 = [1.4157, 0.5787, 0.2159];
    let e57: Vec<f64> = ctl
        .iter()
        .map(|c| lab.runs.energy(&format!("ch5-{c}-maintenance"), 0, 4))
        .collect();
    let s57: Vec<f64> = ctl
        .iter()
        .map(|c| {
            lab.runs
                .angle_rms(&format!("ch5-{c}-maintenance"), 0)
                .to_degrees()
        })
        .collect();
    let e_order = e57[0] > e57[1] && e57[1] > e57[2];
    let s_order = s57[2] > s57[1] && s57[2] > s57[0] && s57[0] <= s57[1];
    lab.claims.push(Claim {
        id: "Table 5.7",
        section: "§5.3.2",
        thesis: format!(
            "maintenance: energy PID > LQG > SEHOC ({} / {} / {})",
            t57[0], t57[1], t57[2]
        ),
        ours: format!(
            "Σ|u·ω| PID / LQG / SEHOC: {}",
            e57.iter()
                .map(|v| fmt_e(*v))
                .collect::<Vec<_>>()
                .join(" / ")
        ),
        verdict: if e_order { ORDERING } else { NOT },
        reason: format!("PID > LQG > SEHOC: {e_order}"),
    });
    lab.claims.push(Claim {
        id: "Figs. 5.6-5.7 sway",
        section: "§5.3.2",
        thesis: "maintenance: SEHOC sways the most, PID the least".into(),
        ours: format!(
            "rms x1 [deg] PID / LQG / SEHOC: {}",
            s57.iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(" / ")
        ),
        verdict: if s_order { REPRODUCED } else { NOT },
        reason: format!("SEHOC most and PID least: {s_order}"),
    });
    Ok(())
}

/// Figs. 5.5-5.8: restoration, maintenance and the SDF of x1.
pub(super) fn figures_5_5_to_5_8(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let ctl = CTL;
    for (case, id) in [("restoration", "5-5"), ("maintenance", "5-6")] {
        let mut series = Vec::new();
        for c in ctl {
            let t = trajectory(&lab.run(&format!("ch5-{c}-{case}")), &["true_theta_rad"])?;
            series.push((c.to_uppercase(), deg(&t[0])));
        }
        lab.figure(
            &format!("fig-{id}.svg"),
            &format!("Fig. {}: {case}, x1", id.replace('-', ".")),
            "t [s]",
            "x1 [deg]",
            &series,
            false,
        )?;
    }
    let sdfs: Vec<plots::Series> = ctl
        .iter()
        .map(|c| {
            (
                c.to_uppercase(),
                sdf_points(lab.runs.get(&format!("ch5-{c}-maintenance")), "angle0_rad2"),
            )
        })
        .collect();
    lab.figure(
        "fig-5-8.svg",
        "Fig. 5.8: SDF of x1, maintenance",
        "Δt [s]",
        "<Δx1²> [rad²]",
        &sdfs,
        true,
    )?;
    Ok(())
}

/// Fig. 5.8: two slopes of the SDF.
pub(super) fn fig_5_8(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let ctl = CTL;
    let two_slopes = ctl.iter().all(|c| {
        let fit = &lab.runs.get(&format!("ch5-{c}-maintenance"))["sdf"]["angle0_rad2"]["fit"];
        f(&fit["h_short"]) > f(&fit["h_long"])
    });
    lab.claims.push(Claim {
        id: "Fig. 5.8",
        section: "§5.3.2",
        thesis: "the SDFs of LQG and SEHOC show two slopes, the steeper at short intervals".into(),
        ours: ctl
            .iter()
            .map(|c| {
                let fit =
                    &lab.runs.get(&format!("ch5-{c}-maintenance"))["sdf"]["angle0_rad2"]["fit"];
                format!(
                    "{} H_s {:.2}, H_l {:.2}, Δt_c {:.2} s",
                    c.to_uppercase(),
                    f(&fit["h_short"]),
                    f(&fit["h_long"]),
                    f(&fit["critical_dt_s"])
                )
            })
            .collect::<Vec<_>>()
            .join("; "),
        verdict: if two_slopes { REPRODUCED } else { NOT },
        reason: format!("H_s > H_l for all three: {two_slopes}"),
    });
    Ok(())
}
