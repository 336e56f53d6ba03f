//! `stance reproduce [--quick]`: runs every experiment of the dissertation (the scenarios in
//! `scenarios/thesis/`), analyses them, draws the figures, solves the torque maps and writes
//! `EXPERIMENTS.md`: for each table and figure the thesis's claim or numbers, ours, and a
//! verdict computed from the runs.

use crate::analyze_cmd::sdf_points;
use crate::{Failure, analyze_cmd, plots, simulate_cmd, torque_map_cmd};
use serde_json::{Value, json};
use stance_common::Scenario;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Options of `stance reproduce`.
pub struct ReproduceOptions {
    /// Coarser torque maps (every 10th grid point per axis); the runs are the same.
    pub quick: bool,
    /// Where the runs and torque-map CSVs go.
    pub out: PathBuf,
    /// Where `EXPERIMENTS.md` and `figures/` go.
    pub doc: PathBuf,
    /// The folder of the thesis scenarios.
    pub scenarios: PathBuf,
}

/// One verdict.
struct Claim {
    id: &'static str,
    section: &'static str,
    thesis: String,
    ours: String,
    verdict: &'static str,
    reason: String,
}

const REPRODUCED: &str = "reproduced";
const ORDERING: &str = "reproduced in ordering only";
const NOT: &str = "not reproduced";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

struct Runs(BTreeMap<String, Value>);

impl Runs {
    fn get(&self, name: &str) -> &Value {
        self.0.get(name).unwrap_or(&Value::Null)
    }
    /// Σ|u·ω| of joint `j` over window `w` (0..4: Table 4.4's; 4: the whole run).
    fn energy(&self, name: &str, j: usize, w: usize) -> f64 {
        f(&self.get(name)["joints"][j]["energy"][w]["abs"])
    }
    fn angle_rms(&self, name: &str, j: usize) -> f64 {
        f(&self.get(name)["joints"][j]["angle_rad"]["rms"])
    }
    fn angle_sd(&self, name: &str, j: usize, key: &str) -> f64 {
        f(&self.get(name)["joints"][j][key]["sd"])
    }
    fn torque_rms(&self, name: &str, j: usize, key: &str) -> f64 {
        f(&self.get(name)["joints"][j][key]["rms"])
    }
}

fn trajectory(dir: &Path, cols: &[&str]) -> Result<Vec<Vec<(f64, f64)>>, Failure> {
    let t = stance_common::table::Table::read_csv(&dir.join("trajectory.csv"))
        .map_err(|e| Failure::runtime(format!("{}: {e}", dir.display())))?;
    let ct = t.column("t_s").expect("t_s");
    cols.iter()
        .map(|c| {
            let i = t
                .column(c)
                .ok_or_else(|| Failure::runtime(format!("{}: no column {c}", dir.display())))?;
            Ok((0..t.rows()).map(|r| (t.row(r)[ct], t.row(r)[i])).collect())
        })
        .collect()
}

/// Draws `figures/<file>` and lists it under its title.
#[allow(clippy::too_many_arguments)]
fn figure(
    list: &mut Vec<(String, String)>,
    dir: &Path,
    file: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[plots::Series],
    log: bool,
) -> Result<(), Failure> {
    plots::xy(&dir.join(file), title, x_label, y_label, series, log)?;
    list.push((title.to_string(), format!("figures/{file}")));
    Ok(())
}

/// A series with its values converted from rad to degrees.
fn deg(s: &[(f64, f64)]) -> Vec<(f64, f64)> {
    s.iter().map(|(t, v)| (*t, v.to_degrees())).collect()
}

fn fmt_e(v: f64) -> String {
    format!("{v:.4}")
}

/// Runs the whole reproduction.
pub fn reproduce(o: &ReproduceOptions) -> Result<(), Failure> {
    let t0 = std::time::Instant::now();
    let mut names: Vec<String> = std::fs::read_dir(&o.scenarios)
        .map_err(|e| Failure::runtime(format!("{}: {e}", o.scenarios.display())))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .collect();
    names.sort();
    let runs_dir = o.out.join("runs");
    let fig = o.doc.join("figures");
    std::fs::create_dir_all(&fig)
        .map_err(|e| Failure::runtime(format!("{}: {e}", fig.display())))?;
    let mut runs = Runs(BTreeMap::new());
    for name in &names {
        let path = o.scenarios.join(format!("{name}.toml"));
        let s = Scenario::load(&path)?;
        let dir = runs_dir.join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)
            .map_err(|e| Failure::runtime(format!("{}: {e}", dir.display())))?;
        crate::rundir::write_scenario(&dir, &s)
            .map_err(|e| Failure::runtime(format!("{}: {e}", dir.display())))?;
        let model = s.model();
        crate::dispatch::with_sizes!(model, |NX, NU| simulate_cmd::simulate::<NX, NU>(
            &s, &dir, false
        ))?;
        let a = analyze_cmd::analyze(&dir)?;
        eprint!("\rreproduce: {name:<32}");
        runs.0.insert(name.clone(), a);
    }
    eprintln!();
    let run = |n: &str| runs_dir.join(n);
    let mut claims: Vec<Claim> = Vec::new();
    let mut figures: Vec<(String, String)> = Vec::new();
    let mn = ["11", "12", "21", "22"];

    // ---------------------------------------------------------------- Fig. 4.4: torque maps
    let coarsen = if o.quick { 10 } else { 1 };
    let mut map_note = String::new();
    for m in mn {
        let s = Scenario::load(o.scenarios.join(format!("ch4-sip-{m}-transient.toml")))?;
        let info = torque_map_cmd::torque_map(&s, coarsen, &o.out, &format!("torque-map-{m}"))?;
        for ext in ["svg", "slice.svg"] {
            let src = o.out.join(format!(
                "torque-map-{m}{}",
                if ext == "svg" {
                    ".svg".to_string()
                } else {
                    "-slice.svg".to_string()
                }
            ));
            let dst = fig.join(src.file_name().expect("file"));
            std::fs::copy(&src, &dst)
                .map_err(|e| Failure::runtime(format!("{}: {e}", dst.display())))?;
        }
        let _ = writeln!(
            map_note,
            "| [{}, {}] | {} | {} | {:.1} |",
            &m[..1],
            &m[1..],
            info.solves,
            info.not_converged,
            info.seconds
        );
        figures.push((
            format!("Fig. 4.4 [{}, {}]", &m[..1], &m[1..]),
            format!("figures/torque-map-{m}.svg, figures/torque-map-{m}-slice.svg"),
        ));
    }
    // Slopes of the map slices near 0 and at the edge (the thesis: nearly zero slope at x1 = 0
    // for m = 2, steep for large |x1|; [1, 1] linear).
    let slope = |m: &str, a: f64, b: f64| -> Result<f64, Failure> {
        let text = std::fs::read_to_string(o.out.join(format!("torque-map-{m}.csv")))
            .map_err(|e| Failure::runtime(e.to_string()))?;
        let mut ua = f64::NAN;
        let mut ub = f64::NAN;
        for l in text.lines().skip(1) {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
            if v.len() == 3 && v[1].abs() < 1e-9 {
                if (v[0] - a).abs() < 1e-9 {
                    ua = v[2];
                }
                if (v[0] - b).abs() < 1e-9 {
                    ub = v[2];
                }
            }
        }
        Ok((ub - ua) / (b - a))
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
    claims.push(Claim {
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

    // ---------------------------------------------------------------- Table 4.4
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
        let e: Vec<f64> = (0..4).map(|w| runs.energy(&n, 0, w)).collect();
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
        runs.energy(&n, 0, 2) + runs.energy(&n, 0, 3)
    };
    let lqr_most_late = mn[1..].iter().all(|m| late(m) < late("11"));
    let first_order = (1..4).all(|i| {
        runs.energy(&format!("ch4-sip-{}-transient", mn[i]), 0, 0)
            >= runs.energy("ch4-sip-11-transient", 0, 0)
    });
    claims.push(Claim {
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

    // ---------------------------------------------------------------- Table 4.5 and §4.7.2 sway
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
            .map(|m| runs.energy(&format!("ch4-sip-{m}-steady-{eps}"), 0, 4))
            .collect();
        let s: Vec<f64> = mn
            .iter()
            .map(|m| {
                runs.angle_rms(&format!("ch4-sip-{m}-steady-{eps}"), 0)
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
    claims.push(Claim {
        id: "Table 4.5",
        section: "§4.7.2",
        thesis: "maintenance from upright, [0, 20 s]: [1,1] spends the most energy at every noise level, [2,2] the least".into(),
        ours: "Σ|u·ω| per [m,n] and level: see the table below".into(),
        verdict: if lqr_most && mn22_least { ORDERING } else { NOT },
        reason: format!("[1,1] most at every level: {lqr_most}; [2,2] least at every level: {mn22_least}"),
    });
    claims.push(Claim {
        id: "§4.7.2 sway (Fig. 4.6)",
        section: "§4.7.2",
        thesis: "all SHOC controllers sway more than the LQR [1,1] under the same noise".into(),
        ours: "rms x1 [deg] per [m,n] and level: see the table below".into(),
        verdict: if shoc_sway_more { REPRODUCED } else { NOT },
        reason: format!("every SHOC rms > [1,1] rms at every level: {shoc_sway_more}"),
    });
    {
        let at = |m: &str, t_s: f64| -> Result<f64, Failure> {
            let t = trajectory(&run(&format!("ch4-sip-{m}-transient")), &["true_theta_rad"])?;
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
        claims.push(Claim {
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
    }
    {
        // The thesis closed the chapter 4 loop through the interpolated map; so can we.
        let mut cells = Vec::new();
        let mut worst = 0.0f64;
        for m in mn {
            let live = trajectory(&run(&format!("ch4-sip-{m}-transient")), &["true_theta_rad"])?;
            let map = trajectory(
                &run(&format!("ch4-sip-{m}-transient-map")),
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
        claims.push(Claim {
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
    }
    // Fig. 4.5 / 4.6 / 4.7 figures.
    {
        let mut series = Vec::new();
        for m in mn {
            let t = trajectory(&run(&format!("ch4-sip-{m}-transient")), &["true_theta_rad"])?;
            series.push((format!("[{},{}]", &m[..1], &m[1..]), deg(&t[0])));
        }
        figure(
            &mut figures,
            &fig,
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
                let t = trajectory(&run(&n), &["true_theta_rad"])?;
                series.push((format!("[{},{}]", &m[..1], &m[1..]), deg(&t[0])));
                sdfs.push((
                    format!("[{},{}]", &m[..1], &m[1..]),
                    sdf_points(runs.get(&n), "cop_m2"),
                ));
            }
            let tag = eps.replace('.', "");
            figure(
                &mut figures,
                &fig,
                &format!("fig-4-6-{tag}.svg"),
                &format!("Fig. 4.6: maintenance, noise {eps}, x1"),
                "t [s]",
                "x1 [deg]",
                &series,
                false,
            )?;
            figure(
                &mut figures,
                &fig,
                &format!("fig-4-7-{tag}.svg"),
                &format!("Fig. 4.7: SDF of the COP, noise {eps}"),
                "Δt [s]",
                "<Δl²> [m²]",
                &sdfs,
                true,
            )?;
        }
    }

    // ---------------------------------------------------------------- Tables 5.2-5.3, §5.2.1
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
            .map(|x| runs.energy(&format!("ch5-{kind}-{x}"), 0, 4))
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
                runs.angle_rms(&format!("ch5-{kind}-{x}"), 0),
                runs.angle_rms(&format!("ch5-{kind}-{x}-nodelay"), 0),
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
        if runs.energy(&format!("ch5-lqr-{x}"), 0, 4) > runs.energy(&format!("ch5-sdhoc-{x}"), 0, 4)
        {
            lqr_more += 1;
        }
    }
    claims.push(Claim {
        id: "Table 5.3",
        section: "§5.2.1",
        thesis: "with one unit of delay, LQR spends more energy than SDHOC [2,2] from each of the four initial states".into(),
        ours: "Σ|u·ω| from [0.1, 0.1], [0.5, 0.5], [2, 2], [10, 10] (deg, deg/s): see the table below".into(),
        verdict: if lqr_more == 4 { ORDERING } else { NOT },
        reason: format!("LQR > SDHOC in {lqr_more} of 4 initial states (the thesis's LQR here is not defined beyond \"LQR\"; ours is the infinite-horizon gain of the same quadratic weights)"),
    });
    claims.push(Claim {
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
    {
        let mut series = Vec::new();
        for (kind, d) in [
            ("lqr", ""),
            ("lqr", "-nodelay"),
            ("sdhoc", ""),
            ("sdhoc", "-nodelay"),
        ] {
            let t = trajectory(&run(&format!("ch5-{kind}-2{d}")), &["true_theta_rad"])?;
            series.push((
                format!(
                    "{}{}",
                    kind.to_uppercase(),
                    if d.is_empty() { " delay" } else { " no delay" }
                ),
                deg(&t[0]),
            ));
        }
        figure(
            &mut figures,
            &fig,
            "fig-5-2.svg",
            "Fig. 5.2: from [2°, 2°/s], x1",
            "t [s]",
            "x1 [deg]",
            &series,
            false,
        )?;
    }

    // ---------------------------------------------------------------- Tables 5.4-5.7
    let ctl = ["pid", "lqg", "sehoc"];
    let settle = |n: &str| -> Result<f64, Failure> {
        // First time |x1| falls below 0.5° (a sixth of the 3° start).
        let t = trajectory(&run(n), &["true_theta_rad"])?;
        Ok(t[0]
            .iter()
            .find(|(_, v)| v.abs() < 0.5f64.to_radians())
            .map_or(f64::NAN, |p| p.0))
    };
    let mut rest = Vec::new();
    for c in ctl {
        let n = format!("ch5-{c}-restoration");
        rest.push((settle(&n)?, f(&runs.get(&n)["joints"][0]["peak_torque_nm"])));
    }
    let pid_fastest = rest[0].0 <= rest[1].0 && rest[0].0 <= rest[2].0;
    let sehoc_second = rest[2].0 <= rest[1].0;
    let sehoc_peak = rest[2].1 >= rest[0].1 && rest[2].1 >= rest[1].1;
    claims.push(Claim {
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
    let t57 = [1.4157, 0.5787, 0.2159];
    let e57: Vec<f64> = ctl
        .iter()
        .map(|c| runs.energy(&format!("ch5-{c}-maintenance"), 0, 4))
        .collect();
    let s57: Vec<f64> = ctl
        .iter()
        .map(|c| {
            runs.angle_rms(&format!("ch5-{c}-maintenance"), 0)
                .to_degrees()
        })
        .collect();
    let e_order = e57[0] > e57[1] && e57[1] > e57[2];
    let s_order = s57[2] > s57[1] && s57[2] > s57[0] && s57[0] <= s57[1];
    claims.push(Claim {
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
    claims.push(Claim {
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
    {
        for (case, id) in [("restoration", "5-5"), ("maintenance", "5-6")] {
            let mut series = Vec::new();
            for c in ctl {
                let t = trajectory(&run(&format!("ch5-{c}-{case}")), &["true_theta_rad"])?;
                series.push((c.to_uppercase(), deg(&t[0])));
            }
            figure(
                &mut figures,
                &fig,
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
                    sdf_points(runs.get(&format!("ch5-{c}-maintenance")), "angle0_rad2"),
                )
            })
            .collect();
        figure(
            &mut figures,
            &fig,
            "fig-5-8.svg",
            "Fig. 5.8: SDF of x1, maintenance",
            "Δt [s]",
            "<Δx1²> [rad²]",
            &sdfs,
            true,
        )?;
    }
    let two_slopes = ctl.iter().all(|c| {
        let fit = &runs.get(&format!("ch5-{c}-maintenance"))["sdf"]["angle0_rad2"]["fit"];
        f(&fit["h_short"]) > f(&fit["h_long"])
    });
    claims.push(Claim {
        id: "Fig. 5.8",
        section: "§5.3.2",
        thesis: "the SDFs of LQG and SEHOC show two slopes, the steeper at short intervals".into(),
        ours: ctl
            .iter()
            .map(|c| {
                let fit = &runs.get(&format!("ch5-{c}-maintenance"))["sdf"]["angle0_rad2"]["fit"];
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

    // ---------------------------------------------------------------- chapter 6
    let ankle = "ch6-ankle-strategy";
    let (ua, uh) = (
        runs.torque_rms(ankle, 0, "torque_nm"),
        runs.torque_rms(ankle, 1, "torque_nm"),
    );
    claims.push(Claim {
        id: "§6.3.1 ankle strategy (Figs. 6.3-6.4)",
        section: "§6.3.1",
        thesis: "the ankle starts away from equilibrium: the ankle torque is larger than the hip torque, and stays larger".into(),
        ours: format!("rms torque ankle {ua:.2} N·m, hip {uh:.2} N·m"),
        verdict: if ua > uh { REPRODUCED } else { NOT },
        reason: format!("rms ankle torque > rms hip torque: {}", ua > uh),
    });
    let hip = "ch6-hip-strategy";
    let (pa, ph) = (
        f(&runs.get(hip)["joints"][0]["peak_torque_nm"]),
        f(&runs.get(hip)["joints"][1]["peak_torque_nm"]),
    );
    let hip_final = f(&runs.get(hip)["joints"][1]["final_angle_rad"]);
    let hip_start = std::f64::consts::PI / 8.0;
    let hip_ok = ph > pa && hip_final.abs() < 0.5 * hip_start;
    claims.push(Claim {
        id: "§6.3.2 hip strategy (Figs. 6.5-6.6)",
        section: "§6.3.2",
        thesis: "the hip starts away from equilibrium: it is brought back by a large hip torque of short duration, not exactly to equilibrium; some ankle movement".into(),
        ours: format!("peak torque hip {ph:.1} N·m, ankle {pa:.1} N·m; hip angle at 20 s {:.3}° (start 22.5°)", hip_final.to_degrees()),
        verdict: if hip_ok { REPRODUCED } else { NOT },
        reason: format!("peak hip torque > peak ankle torque: {}; hip back within half its start: {}", ph > pa, hip_final.abs() < 0.5 * hip_start),
    });
    let co = "ch6-coordination";
    let (ua1, uh1) = (
        runs.torque_rms(co, 0, "torque_first_half_nm"),
        runs.torque_rms(co, 1, "torque_first_half_nm"),
    );
    let ankle_ratio = runs.angle_sd(co, 0, "angle_second_half_rad")
        / runs.angle_sd(co, 0, "angle_first_half_rad");
    let hip_ratio = runs.angle_sd(co, 1, "angle_second_half_rad")
        / runs.angle_sd(co, 1, "angle_first_half_rad");
    let coord_ok = ua1 > uh1 && hip_ratio > ankle_ratio;
    claims.push(Claim {
        id: "§6.3.3 coordination (Figs. 6.7-6.8)",
        section: "§6.3.3",
        thesis: "small noise (first 10 s): the correction torque is at the ankle; after the noise step the hip sway grows more than the ankle's (the ankle is less sensitive to the noise change)".into(),
        ours: format!("rms torque in [0,10) ankle {ua1:.2}, hip {uh1:.2} N·m; sd ratio second/first half: ankle {ankle_ratio:.2}, hip {hip_ratio:.2}"),
        verdict: if coord_ok { REPRODUCED } else { NOT },
        reason: format!("ankle torque > hip torque in [0,10): {}; hip more sensitive to the step: {}", ua1 > uh1, hip_ratio > ankle_ratio),
    });
    let msd10 = |key: &str| {
        sdf_points(runs.get(co), key)
            .last()
            .map_or(f64::NAN, |p| p.1)
    };
    let (m1, m2) = (msd10("cop_first_half_m2"), msd10("cop_second_half_m2"));
    claims.push(Claim {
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
        let t = trajectory(&run(n), &cols)?;
        let series: Vec<plots::Series> = cols
            .iter()
            .zip(t)
            .map(|(c, s)| (c.replace("true_", "").replace("_rad", ""), deg(&s)))
            .collect();
        figure(
            &mut figures,
            &fig,
            &format!("fig-{id}.svg"),
            &format!("Fig. {}: {n}", id.replace('-', ".")),
            "t [s]",
            label,
            &series,
            false,
        )?;
    }
    {
        let t = trajectory(&run(co), &["com_m", "cop_m"])?;
        let series = vec![
            ("COM".to_string(), t[0].clone()),
            ("COP".to_string(), t[1].clone()),
        ];
        figure(
            &mut figures,
            &fig,
            "fig-6-9.svg",
            "Fig. 6.9: COM and COP, noise 0.01 then 0.1",
            "t [s]",
            "[m]",
            &series,
            false,
        )?;
    }

    // ---------------------------------------------------------------- chapter 7
    let mut c7 = String::new();
    for case in ["transient", "steady"] {
        for e in ["0.01", "0.1"] {
            let n = format!("ch7-cop-{case}-{e}");
            let _ = writeln!(
                c7,
                "| {case} | {e} | {:.4} | {:.4} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                runs.angle_sd(&n, 0, "angle_rad").to_degrees(),
                runs.angle_sd(&n, 1, "angle_rad").to_degrees(),
                f(&runs.get(&n)["motion_share"]["ankle_share"]),
                f(&runs.get(&n)["cop_m"]["rms"]) * 100.0,
                f(&runs.get(&n)["com_m"]["rms"]) * 100.0,
                runs.torque_rms(&n, 0, "torque_nm"),
                runs.torque_rms(&n, 1, "torque_nm"),
            );
        }
    }
    let (lo, hi) = ("ch7-cop-steady-0.01", "ch7-cop-steady-0.1");
    let small_ankle = runs.angle_sd(lo, 0, "angle_rad") > runs.angle_sd(lo, 1, "angle_rad");
    let large_hip = runs.angle_sd(hi, 1, "angle_rad") > runs.angle_sd(hi, 0, "angle_rad");
    claims.push(Claim {
        id: "§7.2.2 coordination (Fig. 7.8)",
        section: "§7.2.2",
        thesis: "steady state under COP control: at the small noise level the ankle moves more than the hip; at the large level the hip moves more than the ankle".into(),
        ours: format!(
            "sd of the angles [deg], ankle / hip: noise 0.01 {:.4} / {:.4}; noise 0.1 {:.4} / {:.4}",
            runs.angle_sd(lo, 0, "angle_rad").to_degrees(),
            runs.angle_sd(lo, 1, "angle_rad").to_degrees(),
            runs.angle_sd(hi, 0, "angle_rad").to_degrees(),
            runs.angle_sd(hi, 1, "angle_rad").to_degrees()
        ),
        verdict: if small_ankle && large_hip { REPRODUCED } else { NOT },
        reason: format!(
            "ankle > hip at 0.01: {small_ankle}; hip > ankle at 0.1: {large_hip}. Likely reason when not: the noise enters both joints with the same torque level (the thesis does not say how it enters), and the hip is the lighter, faster segment"
        ),
    });
    let cop_more = ["ch7-cop-steady-0.01", "ch7-cop-steady-0.1"]
        .iter()
        .all(|n| f(&runs.get(n)["cop_m"]["rms"]) > f(&runs.get(n)["com_m"]["rms"]));
    claims.push(Claim {
        id: "§7.2.2 COP vs COM (Fig. 7.6)",
        section: "§7.2.2",
        thesis: "the COP shows greater displacements than the COM".into(),
        ours: "rms COP and COM [cm]: see the table below".into(),
        verdict: if cop_more { REPRODUCED } else { NOT },
        reason: format!("rms COP > rms COM at both levels: {cop_more}"),
    });
    let hip_torque = ["ch7-cop-steady-0.01", "ch7-cop-steady-0.1"]
        .iter()
        .all(|n| runs.torque_rms(n, 1, "torque_nm") > runs.torque_rms(n, 0, "torque_nm"));
    claims.push(Claim {
        id: "§7.2.2 torques (Fig. 7.7)",
        section: "§7.2.2",
        thesis: "the hip torque is substantially larger than the ankle torque".into(),
        ours: "rms torques [N·m]: see the table below".into(),
        verdict: if hip_torque { REPRODUCED } else { NOT },
        reason: format!("rms hip torque > rms ankle torque at both levels: {hip_torque}"),
    });
    for (case, ids) in [
        ("transient", ["7-3", "7-4", "7-5"]),
        ("steady", ["7-6", "7-8", "7-7"]),
    ] {
        let mut com_cop = Vec::new();
        let mut ang = Vec::new();
        let mut tq = Vec::new();
        for e in ["0.01", "0.1"] {
            let t = trajectory(
                &run(&format!("ch7-cop-{case}-{e}")),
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
        figure(
            &mut figures,
            &fig,
            &format!("fig-{}.svg", ids[0]),
            &format!("Fig. {}: COM and COP, {case}", ids[0].replace('-', ".")),
            "t [s]",
            "[m]",
            &com_cop,
            false,
        )?;
        figure(
            &mut figures,
            &fig,
            &format!("fig-{}.svg", ids[1]),
            &format!("Fig. {}: angles, {case}", ids[1].replace('-', ".")),
            "t [s]",
            "[deg]",
            &ang,
            false,
        )?;
        figure(
            &mut figures,
            &fig,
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
                    sdf_points(runs.get(&format!("ch7-cop-steady-{e}")), "cop_m2"),
                )
            })
            .collect();
        figure(
            &mut figures,
            &fig,
            "fig-7-9.svg",
            "Fig. 7.9: SDF of the COP, steady state (model only: no experimental data here)",
            "Δt [s]",
            "<Δl²> [m²]",
            &sdfs,
            true,
        )?;
    }

    // ---------------------------------------------------------------- the document
    let took = t0.elapsed().as_secs_f64();
    let mut md = String::new();
    let _ = writeln!(md, "# Reproducing the dissertation's experiments\n");
    let _ = writeln!(
        md,
        "Written by `stance reproduce{}` ({} scenarios in `scenarios/thesis/`, each run with `stance simulate`'s step code — \
the same plant, estimator and controller as the three-process loop, lockstep-equal to it; torque maps on the {} grid). \
Do not edit by hand: rerun the command. The verdicts below are computed from the runs by the rules stated in each row; \
the thesis prints its tables without units or seeds (erratum 12), so numbers are shown side by side and only orderings and \
qualitative claims are judged.\n",
        if o.quick { " --quick" } else { "" },
        names.len(),
        if o.quick {
            "coarse (every 10th point per axis: 21 × 61)"
        } else {
            "full Table 4.2 (201 × 601)"
        }
    );
    let _ = writeln!(
        md,
        "Energy is `Σ |u_k · ω_k|` over the window (N·m·rad/s; the thesis's `E_ab = Σ u x2`, whose printed values are all positive, read as the magnitude of each sample's power; the signed sums are in each run's `analysis.json`). Sway is the rms about upright unless said otherwise.\n"
    );
    let count = |v: &str| claims.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        md,
        "**{} claims: {} reproduced, {} reproduced in ordering only, {} not reproduced.**\n",
        claims.len(),
        count(REPRODUCED),
        count(ORDERING),
        count(NOT)
    );
    let _ = writeln!(
        md,
        "## Verdicts\n\n| table / figure | section | thesis | ours | verdict | why |\n| --- | --- | --- | --- | --- | --- |"
    );
    for c in &claims {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | **{}** | {} |",
            c.id, c.section, c.thesis, c.ours, c.verdict, c.reason
        );
    }
    let _ = writeln!(
        md,
        "\n## Table 4.4 — torque energy per window, restoration from 3°\n\n| [m, n] | thesis E[0,5] / E[5,10] / E[10,15] / E[15,20] | ours |\n| --- | --- | --- |\n{t44_rows}"
    );
    let _ = writeln!(
        md,
        "## Table 4.5 — torque energy [0, 20 s], maintenance\n\n| noise | thesis [1,1] / [1,2] / [2,1] / [2,2] | ours |\n| --- | --- | --- |\n{t45_rows}"
    );
    let _ = writeln!(
        md,
        "## §4.7.2 — sway (rms x1, deg), maintenance\n\n| noise | [1,1] / [1,2] / [2,1] / [2,2] |\n| --- | --- |\n{sway_rows}"
    );
    let _ = writeln!(
        md,
        "## Table 5.3 — torque energy from four initial states, one unit of delay\n\n| controller | thesis [0.1] / [0.5] / [2] / [10] | ours |\n| --- | --- | --- |\n{t53_rows}"
    );
    let _ = writeln!(
        md,
        "## §5.2.1 — sway with / without delay (rms x1, deg)\n\n| controller | [0.1, 0.1] | [0.5, 0.5] | [2, 2] | [10, 10] |\n| --- | --- | --- | --- | --- |\n{delay_rows}"
    );
    let _ = writeln!(
        md,
        "## Chapter 7 — COP control\n\n| case | noise | sd ankle [deg] | sd hip [deg] | ankle share | rms COP [cm] | rms COM [cm] | rms ankle torque [N·m] | rms hip torque [N·m] |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n{c7}"
    );
    let _ = writeln!(
        md,
        "## Fig. 4.4 — torque maps\n\n| [m, n] | solves | not converged | seconds |\n| --- | --- | --- | --- |\n{map_note}\nThe closed-loop runs above use the live solver at every sample, not the interpolated map the thesis used; the map is drawn to compare its shape. CSVs: `{}/torque-map-<mn>.csv`.\n",
        o.out.display()
    );
    let _ = writeln!(md, "## Figures\n\n| figure | file |\n| --- | --- |");
    for (a, b) in &figures {
        let _ = writeln!(md, "| {a} | {b} |");
    }
    let _ = writeln!(
        md,
        "\nRuns: `{}/runs/<scenario>/` (trajectory.csv, summary.json, analysis.json with SDF fits, report.md). This reproduction took {took:.0} s.",
        o.out.display()
    );
    let doc = o.doc.join("EXPERIMENTS.md");
    std::fs::write(&doc, md).map_err(|e| Failure::runtime(format!("{}: {e}", doc.display())))?;
    let verdicts: Vec<Value> = claims
        .iter()
        .map(|c| json!({"id": c.id, "section": c.section, "verdict": c.verdict, "ours": c.ours, "why": c.reason}))
        .collect();
    let vj = o.out.join("verdicts.json");
    std::fs::write(
        &vj,
        serde_json::to_string_pretty(&verdicts).expect("plain data"),
    )
    .map_err(|e| Failure::runtime(format!("{}: {e}", vj.display())))?;
    println!(
        "reproduce: {} claims — {} reproduced, {} in ordering only, {} not reproduced; {} written in {took:.0} s",
        claims.len(),
        count(REPRODUCED),
        count(ORDERING),
        count(NOT),
        doc.display()
    );
    Ok(())
}
