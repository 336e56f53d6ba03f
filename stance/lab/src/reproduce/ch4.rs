//! Chapter 4: the single inverted pendulum with costs of order [m, n] (torque maps, energy
//! and sway, restoration and maintenance; Tables 4.2-4.5, Figs. 4.4-4.7).

use super::{Claim, Lab, NOT, ORDERING, REPRODUCED, deg, fmt_e, trajectory};
use crate::analyze::sdf_points;
use stance_common::Scenario;
use stance_loop::core::Failure;
use std::fmt::Write as _;

/// The four cost orders [m, n] of chapter 4, as in the scenario names.
const MN: [&str; 4] = ["11", "12", "21", "22"];

/// Fig. 4.4: the four torque maps, and whether [1,1] is linear and m = 2 flat near upright.
pub(super) fn fig_4_4_torque_maps(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    let coarsen = if lab.o.quick { 10 } else { 1 };
    let mut map_note = String::new();
    for m in mn {
        let s = Scenario::load(lab.o.scenarios.join(format!("ch4-sip-{m}-transient.toml")))?;
        let info =
            crate::torque_map::torque_map(&s, coarsen, &lab.o.out, &format!("torque-map-{m}"))?;
        for ext in ["svg", "slice.svg"] {
            let src = lab.o.out.join(format!(
                "torque-map-{m}{}",
                if ext == "svg" {
                    ".svg".to_string()
                } else {
                    "-slice.svg".to_string()
                }
            ));
            let dst = lab.fig.join(src.file_name().expect("file"));
            std::fs::copy(&src, &dst)
                .map_err(|e| Failure::runtime(format!("{}: {e}", dst.display())))?;
        }
        let _ = writeln!(
            map_note,
            "| [{}, {}] | {} | {} | {} / {} / {} | {:.1} |",
            &m[..1],
            &m[1..],
            info.solves,
            info.not_converged,
            info.iterations.median,
            info.iterations.p99,
            info.iterations.max,
            info.seconds
        );
        lab.figures.push((
            format!("Fig. 4.4 [{}, {}]", &m[..1], &m[1..]),
            format!("figures/torque-map-{m}.svg, figures/torque-map-{m}-slice.svg"),
        ));
    }
    // Slopes of the map slices near 0 and at the edge (the thesis: nearly zero slope at x1 = 0
    // for m = 2, steep for large |x1|; [1, 1] linear).
    let slope = |m: &str, a: f64, b: f64| -> Result<f64, Failure> {
        let csv = lab.o.out.join(format!("torque-map-{m}.csv"));
        let t = stance_common::measures::table::Table::read_csv(&csv).map_err(Failure::io(&csv))?;
        // Columns x1_deg, x2_deg_s, u0_nm: u0 at (a, 0) and (b, 0).
        let at = |x1: f64| {
            (0..t.rows())
                .map(|r| t.row(r))
                .find(|v| v[1].abs() < 1e-9 && (v[0] - x1).abs() < 1e-9)
                .map_or(f64::NAN, |v| v[2])
        };
        Ok((at(b) - at(a)) / (b - a))
    };
    let mut near = Vec::new();
    let mut far = Vec::new();
    for m in mn {
        near.push(slope(m, 0.0, 0.5)?);
        far.push(slope(m, 4.5, 5.0)?);
    }
    let linear = (far[0] / near[0] - 1.0).abs() < 0.05;
    // "Nearly zero slope at 0": the edge slope at least 5× the slope at 0; "steeper at the
    // edge" alone (≥ 1.5×) is the ordering.
    let ratio = |i: usize| far[i].abs() / near[i].abs();
    let flat_m2 = [2usize, 3].iter().all(|&i| ratio(i) > 5.0);
    let steeper_m2 = [2usize, 3].iter().all(|&i| ratio(i) > 1.5);
    lab.claims.push(Claim {
        id: "Fig. 4.4",
        section: "§4.7.1",
        thesis: "[1,1] map is linear (LQR); [1,2], [2,1], [2,2] have nearly zero slope at x1 = 0 and steep slope for large |x1|".into(),
        ours: format!(
            "slope of u0(x1, 0) on [0°, 0.5°] / [4.5°, 5°], N·m per degree: {}",
            mn.iter()
                .enumerate()
                .map(|(i, m)| format!("[{},{}] {:.2} / {:.2}", &m[..1], &m[1..], near[i], far[i]))
                .collect::<Vec<_>>()
                .join("; ")
        ),
        verdict: if linear && flat_m2 {
            REPRODUCED
        } else if linear && steeper_m2 {
            ORDERING
        } else {
            NOT
        },
        reason: format!(
            "[1,1] linear (slopes within 5 %): {linear}; m = 2 edge/centre slope ratio [2,1] {:.1}, [2,2] {:.1} (nearly flat at 0 needs > 5, steeper at the edge > 1.5). Near upright the SHOC torque still carries the stabilising term of the unstable pendulum, so its slope at 0 is not near zero in SI units",
            ratio(2),
            ratio(3)
        ),
    });
    lab.tables.maps = map_note;
    Ok(())
}

/// Table 4.4: energy per window in the restoration from 3°.
pub(super) fn table_4_4(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    let t44 = [
        [1.8480, 0.03, 0.0014, 0.0034],
        [3.1806, 0.1337, 0.0032, 0.0021],
        [3.6549, 0.0180, 0.0017, 0.0014],
        [6.6331, 0.5014, 0.0008, 0.0008],
    ];
    let mut t44_rows = String::new();
    let mut decreasing = true;
    for (i, m) in mn.iter().enumerate() {
        let n = format!("ch4-sip-{m}-transient");
        let e: Vec<f64> = (0..4).map(|w| lab.runs.energy(&n, 0, w)).collect();
        decreasing &= e[0] > 10.0 * e[1].max(e[2]).max(e[3]);
        let _ = writeln!(
            t44_rows,
            "| [{}, {}] | {} | {} |",
            &m[..1],
            &m[1..],
            t44[i]
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(" / "),
            e.iter().map(|v| fmt_e(*v)).collect::<Vec<_>>().join(" / ")
        );
    }
    let late = |m: &str| {
        let n = format!("ch4-sip-{m}-transient");
        lab.runs.energy(&n, 0, 2) + lab.runs.energy(&n, 0, 3)
    };
    let lqr_most_late = mn[1..].iter().all(|m| late(m) < late("11"));
    let first_order = (1..4).all(|i| {
        lab.runs
            .energy(&format!("ch4-sip-{}-transient", mn[i]), 0, 0)
            >= lab.runs.energy("ch4-sip-11-transient", 0, 0)
    });
    lab.claims.push(Claim {
        id: "Table 4.4",
        section: "§4.7.2",
        thesis: "E_ab falls rapidly after the first window for all four; near equilibrium ([10 s, 20 s]) LQR [1,1] spends the most, the SHOC controllers less; SHOC spends more in [0, 5 s] (more aggressive)".into(),
        ours: format!(
            "Σ|u·ω| [N·m·rad/s] in [0,5) [5,10) [10,15) [15,20): see the table below; [10,20) sums: {}",
            mn.iter()
                .map(|m| format!("[{},{}] {:.4}", &m[..1], &m[1..], late(m)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        verdict: if decreasing && lqr_most_late && first_order {
            ORDERING
        } else {
            NOT
        },
        reason: format!(
            "falls ≥ 10× after [0,5): {decreasing}; LQR most in [10,20): {lqr_most_late}; SHOC ≥ LQR in [0,5): {first_order}. Magnitudes differ: the thesis's energy unit is not stated (erratum 12)"
        ),
    });

    lab.tables.t44 = t44_rows;
    Ok(())
}

/// Table 4.5 and the sway of §4.7.2: energy and rms x1 in maintenance.
pub(super) fn table_4_5_and_sway(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    let t45 = [
        [0.0261, 0.0098, 0.014, 0.0076],
        [0.064, 0.0387, 0.0391, 0.0305],
        [0.1128, 0.84, 0.077, 0.0687],
    ];
    let mut t45_rows = String::new();
    let (mut lqr_most, mut mn22_least, mut shoc_sway_more) = (true, true, true);
    let mut sway_rows = String::new();
    for (k, eps) in ["0.1", "0.2", "0.3"].iter().enumerate() {
        let e: Vec<f64> = mn
            .iter()
            .map(|m| lab.runs.energy(&format!("ch4-sip-{m}-steady-{eps}"), 0, 4))
            .collect();
        let s: Vec<f64> = mn
            .iter()
            .map(|m| {
                lab.runs
                    .angle_rms(&format!("ch4-sip-{m}-steady-{eps}"), 0)
                    .to_degrees()
            })
            .collect();
        lqr_most &= e[1..].iter().all(|v| *v < e[0]);
        mn22_least &= e[..3].iter().all(|v| *v > e[3]);
        shoc_sway_more &= s[1..].iter().all(|v| *v > s[0]);
        let _ = writeln!(
            t45_rows,
            "| ε = {eps} | {} | {} |",
            t45[k]
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(" / "),
            e.iter().map(|v| fmt_e(*v)).collect::<Vec<_>>().join(" / ")
        );
        let _ = writeln!(
            sway_rows,
            "| ε = {eps} | {} |",
            s.iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(" / ")
        );
    }
    lab.claims.push(Claim {
        id: "Table 4.5",
        section: "§4.7.2",
        thesis: "maintenance from upright, [0, 20 s]: [1,1] spends the most energy at every noise level, [2,2] the least".into(),
        ours: "Σ|u·ω| per [m,n] and level: see the table below".into(),
        verdict: if lqr_most && mn22_least { ORDERING } else { NOT },
        reason: format!("[1,1] most at every level: {lqr_most}; [2,2] least at every level: {mn22_least}"),
    });
    lab.claims.push(Claim {
        id: "§4.7.2 sway (Fig. 4.6)",
        section: "§4.7.2",
        thesis: "all SHOC controllers sway more than the LQR [1,1] under the same noise".into(),
        ours: "rms x1 [deg] per [m,n] and level: see the table below".into(),
        verdict: if shoc_sway_more { REPRODUCED } else { NOT },
        reason: format!("every SHOC rms > [1,1] rms at every level: {shoc_sway_more}"),
    });
    lab.tables.t45 = t45_rows;
    lab.tables.sway = sway_rows;
    Ok(())
}

/// Fig. 4.5: SHOC restores faster than LQR and leaves small deviations alone.
pub(super) fn fig_4_5(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    let at = |m: &str, t_s: f64| -> Result<f64, Failure> {
        let t = trajectory(
            &lab.run(&format!("ch4-sip-{m}-transient")),
            &["true_theta_rad"],
        )?;
        Ok(t[0]
            .iter()
            .find(|(t, _)| *t >= t_s - 1e-9)
            .map_or(f64::NAN, |p| p.1.to_degrees()))
    };
    let mut x5 = Vec::new();
    let mut x20 = Vec::new();
    for m in mn {
        x5.push(at(m, 5.0)?);
        x20.push(at(m, 19.98)?);
    }
    let aggressive = x5[1..].iter().all(|v| v.abs() < x5[0].abs());
    let lazy = x20[1..].iter().filter(|v| v.abs() > x20[0].abs()).count();
    lab.claims.push(Claim {
            id: "Fig. 4.5",
            section: "§4.7.2",
            thesis: "all SHOC controllers reduce the large initial deviation faster than LQR, and respond less to the small deviations left after ~10 s".into(),
            ours: format!(
                "x1 at 5 s / at 20 s [deg]: {}",
                mn.iter()
                    .enumerate()
                    .map(|(i, m)| format!("[{},{}] {:.3} / {:.3}", &m[..1], &m[1..], x5[i], x20[i]))
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            verdict: if aggressive && lazy == 3 { REPRODUCED } else if aggressive { ORDERING } else { NOT },
            reason: format!(
                "every SHOC closer to upright than LQR at 5 s: {aggressive}; SHOC farther from upright than LQR at 20 s: {lazy} of 3 ([1,2] and [2,2] hold a tilt: the finite horizon without terminal cost, erratum 4)"
            ),
        });
    Ok(())
}

/// §4.7.2 through the map: the loop closed through the interpolated torque map.
pub(super) fn through_the_map(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    // The thesis closed the chapter 4 loop through the interpolated map; so can we.
    let mut cells = Vec::new();
    let mut worst = 0.0f64;
    for m in mn {
        let live = trajectory(
            &lab.run(&format!("ch4-sip-{m}-transient")),
            &["true_theta_rad"],
        )?;
        let map = trajectory(
            &lab.run(&format!("ch4-sip-{m}-transient-map")),
            &["true_theta_rad", "iterations"],
        )?;
        let dev = live[0]
            .iter()
            .zip(&map[0])
            .map(|(a, b)| (a.1 - b.1).abs().to_degrees())
            .fold(0.0, f64::max);
        let off = map[1].iter().filter(|(_, it)| *it > 0.0).count();
        worst = worst.max(dev);
        cells.push(format!(
            "[{},{}] {dev:.4}° ({off} of {} ticks off the grid)",
            &m[..1],
            &m[1..],
            map[1].len()
        ));
    }
    lab.claims.push(Claim {
            id: "§4.7.2 through the map",
            section: "§4.7.1-4.7.2",
            thesis: "the loop closed through the interpolated torque map (Fig. 4.4; the thesis's method) stands for the MPC law".into(),
            ours: format!(
                "max |x1(map) - x1(live solve)| over the restoration, same noise: {}",
                cells.join("; ")
            ),
            verdict: if worst < 0.05 { REPRODUCED } else { NOT },
            reason: format!(
                "the largest deviation, {worst:.4}°, is {} 0.05° (grid every 0.1° × 0.01 °/s, bilinear)",
                if worst < 0.05 { "below" } else { "above" }
            ),
        });
    Ok(())
}

/// Figs. 4.5-4.7: restoration, maintenance and the COP's SDF.
pub(super) fn figures_4_5_to_4_7(lab: &mut Lab<'_>) -> Result<(), Failure> {
    let mn = MN;
    let mut series = Vec::new();
    for m in mn {
        let t = trajectory(
            &lab.run(&format!("ch4-sip-{m}-transient")),
            &["true_theta_rad"],
        )?;
        series.push((format!("[{},{}]", &m[..1], &m[1..]), deg(&t[0])));
    }
    lab.figure(
        "fig-4-5.svg",
        "Fig. 4.5: restoration from 3°, x1",
        "t [s]",
        "x1 [deg]",
        &series,
        false,
    )?;
    for eps in ["0.1", "0.3"] {
        let mut series = Vec::new();
        let mut sdfs = Vec::new();
        for m in mn {
            let n = format!("ch4-sip-{m}-steady-{eps}");
            let t = trajectory(&lab.run(&n), &["true_theta_rad"])?;
            series.push((format!("[{},{}]", &m[..1], &m[1..]), deg(&t[0])));
            sdfs.push((
                format!("[{},{}]", &m[..1], &m[1..]),
                sdf_points(lab.runs.get(&n), "cop_m2"),
            ));
        }
        let tag = eps.replace('.', "");
        lab.figure(
            &format!("fig-4-6-{tag}.svg"),
            &format!("Fig. 4.6: maintenance, noise {eps}, x1"),
            "t [s]",
            "x1 [deg]",
            &series,
            false,
        )?;
        lab.figure(
            &format!("fig-4-7-{tag}.svg"),
            &format!("Fig. 4.7: SDF of the COP, noise {eps}"),
            "Δt [s]",
            "<Δl²> [m²]",
            &sdfs,
            true,
        )?;
    }
    Ok(())
}
