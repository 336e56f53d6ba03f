//! Chapter 6: the ankle-hip body (ankle strategy, hip strategy, coordination under a noise
//! step; Tables 6.1-6.4, Figs. 6.3-6.9).

use super::{Claim, Lab, NOT, REPRODUCED, deg, f, trajectory};
use crate::analyze::sdf_points;
use crate::plots;
use stance_loop::core::Failure;

const ANKLE: &str = "ch6-ankle-strategy";
const HIP: &str = "ch6-hip-strategy";
const CO: &str = "ch6-coordination";

/// §6.3.1: the ankle strategy.
pub(super) fn ankle_strategy(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let ankle = ANKLE;
    let (ua, uh) = (
        lab.runs.torque_rms(ankle, 0, "torque_nm"),
        lab.runs.torque_rms(ankle, 1, "torque_nm"),
    );
    lab.claims.push(Claim {
        id: "§6.3.1 ankle strategy (Figs. 6.3-6.4)",
        section: "§6.3.1",
        thesis: "the ankle starts away from equilibrium: the ankle torque is larger than the hip torque, and stays larger".into(),
        ours: format!("rms torque ankle {ua:.2} N·m, hip {uh:.2} N·m"),
        verdict: if ua > uh { REPRODUCED } else { NOT },
        reason: format!("rms ankle torque > rms hip torque: {}", ua > uh),
    });
    Ok(())
}

/// §6.3.2: the hip strategy.
pub(super) fn hip_strategy(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let hip = HIP;
    let (pa, ph) = (
        f(&lab.runs.get(hip)["joints"][0]["peak_torque_nm"]),
        f(&lab.runs.get(hip)["joints"][1]["peak_torque_nm"]),
    );
    let hip_final = f(&lab.runs.get(hip)["joints"][1]["final_angle_rad"]);
    let hip_start = std::f64::consts::PI / 8.0;
    let hip_ok = ph > pa && hip_final.abs() < 0.5 * hip_start;
    lab.claims.push(Claim {
        id: "§6.3.2 hip strategy (Figs. 6.5-6.6)",
        section: "§6.3.2",
        thesis: "the hip starts away from equilibrium: it is brought back by a large hip torque of short duration, not exactly to equilibrium; some ankle movement".into(),
        ours: format!("peak torque hip {ph:.1} N·m, ankle {pa:.1} N·m; hip angle at 20 s {:.3}° (start 22.5°)", hip_final.to_degrees()),
        verdict: if hip_ok { REPRODUCED } else { NOT },
        reason: format!("peak hip torque > peak ankle torque: {}; hip back within half its start: {}", ph > pa, hip_final.abs() < 0.5 * hip_start),
    });
    Ok(())
}

/// §6.3.3 and Fig. 6.9: coordination under the noise step.
pub(super) fn coordination(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let co = CO;
    let (ua1, uh1) = (
        lab.runs.torque_rms(co, 0, "torque_first_half_nm"),
        lab.runs.torque_rms(co, 1, "torque_first_half_nm"),
    );
    let ankle_ratio = lab.runs.angle_sd(co, 0, "angle_second_half_rad")
        / lab.runs.angle_sd(co, 0, "angle_first_half_rad");
    let hip_ratio = lab.runs.angle_sd(co, 1, "angle_second_half_rad")
        / lab.runs.angle_sd(co, 1, "angle_first_half_rad");
    let coord_ok = ua1 > uh1 && hip_ratio > ankle_ratio;
    lab.claims.push(Claim {
        id: "§6.3.3 coordination (Figs. 6.7-6.8)",
        section: "§6.3.3",
        thesis: "small noise (first 10 s): the correction torque is at the ankle; after the noise step the hip sway grows more than the ankle's (the ankle is less sensitive to the noise change)".into(),
        ours: format!("rms torque in [0,10) ankle {ua1:.2}, hip {uh1:.2} N·m; sd ratio second/first half: ankle {ankle_ratio:.2}, hip {hip_ratio:.2}"),
        verdict: if coord_ok { REPRODUCED } else { NOT },
        reason: format!("ankle torque > hip torque in [0,10): {}; hip more sensitive to the step: {}", ua1 > uh1, hip_ratio > ankle_ratio),
    });
    let msd10 = |key: &str| {
        sdf_points(lab.runs.get(co), key)
            .last()
            .map_or(f64::NAN, |p| p.1)
    };
    let (m1, m2) = (msd10("cop_first_half_m2"), msd10("cop_second_half_m2"));
    lab.claims.push(Claim {
        id: "Fig. 6.9",
        section: "§6.3.3",
        thesis: "the higher noise level gives more sway of the whole body (SDF of the COP higher)"
            .into(),
        ours: format!(
            "COP SDF at the largest lag: first half {m1:.3e} m², second half {m2:.3e} m²"
        ),
        verdict: if m2 > m1 { REPRODUCED } else { NOT },
        reason: format!("second-half SDF above the first half's: {}", m2 > m1),
    });
    Ok(())
}

/// Figs. 6.3-6.9.
pub(super) fn figures(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let (ankle, hip, co) = (ANKLE, HIP, CO);
    for (n, id, cols, label) in [
        (
            ankle,
            "6-3",
            ["true_ankle_rad", "true_hip_rad"],
            "angle [deg]",
        ),
        (
            hip,
            "6-5",
            ["true_ankle_rad", "true_hip_rad"],
            "angle [deg]",
        ),
        (co, "6-7", ["true_ankle_rad", "true_hip_rad"], "angle [deg]"),
    ] {
        let t = trajectory(&lab.run(n), &cols)?;
        let series: Vec<plots::Series> = cols
            .iter()
            .zip(t)
            .map(|(c, s)| (c.replace("true_", "").replace("_rad", ""), deg(&s)))
            .collect();
        lab.figure(
            &format!("fig-{id}.svg"),
            &format!("Fig. {}: {n}", id.replace('-', ".")),
            "t [s]",
            label,
            &series,
            false,
        )?;
    }
    {
        let t = trajectory(&lab.run(co), &["com_m", "cop_m"])?;
        let series = vec![
            ("COM".to_string(), t[0].clone()),
            ("COP".to_string(), t[1].clone()),
        ];
        lab.figure(
            "fig-6-9.svg",
            "Fig. 6.9: COM and COP, noise 0.01 then 0.1",
            "t [s]",
            "[m]",
            &series,
            false,
        )?;
    }
    Ok(())
}
