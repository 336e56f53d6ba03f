//! `stance report RUN_DIR`: regenerates `trajectory.csv` and `summary.json` from the per-role
//! tables and histograms, draws the pictures (SVG) and writes `report.md` linking them:
//! * `latency.svg`: the percentile distribution of every latency histogram, log axes;
//! * `slack.svg`: deadline slack per tick, `δ - (t_publish - t_sample)` of each torque, with
//!   the deadline misses marked;
//! * `states.svg`, `torques.svg`, `cop_com.svg`: trajectories.

use crate::{Failure, rundir};
use plotters::prelude::*;
use serde_json::Value;
use stance_common::Scenario;
use stance_common::table::Table;
use std::fmt::Write as _;
use std::path::Path;

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn draw_err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Failure + '_ {
    move |e| Failure::runtime(format!("drawing {what}: {e:?}"))
}

fn lines(
    path: &Path,
    title: &str,
    y_label: &str,
    x: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<(), Failure> {
    let finite = |v: &f64| v.is_finite();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, s) in series {
        for v in s.iter().filter(|v| finite(v)) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !lo.is_finite() {
        lo = -1.0;
        hi = 1.0;
    }
    if hi - lo < 1e-12 {
        hi = lo + 1e-12 + lo.abs() * 1e-3;
    }
    let pad = 0.05 * (hi - lo);
    let (x0, x1) = (
        x.first().copied().unwrap_or(0.0),
        x.last()
            .copied()
            .unwrap_or(1.0)
            .max(x.first().copied().unwrap_or(0.0) + 1e-9),
    );
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(title))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (lo - pad)..(hi + pad))
        .map_err(draw_err(title))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_label)
        .draw()
        .map_err(draw_err(title))?;
    for (i, (name, s)) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        let pts = x
            .iter()
            .zip(s)
            .filter(|(_, v)| v.is_finite())
            .map(|(a, b)| (*a, *b));
        if name.starts_with("deadline miss") {
            // Events, not a curve.
            chart
                .draw_series(pts.map(|p| Circle::new(p, 3, c.filled())))
                .map_err(draw_err(title))?
                .label(name.clone())
                .legend(move |(px, py)| Circle::new((px + 9, py), 3, c.filled()));
            continue;
        }
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(1)))
            .map_err(draw_err(title))?
            .label(name.clone())
            .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 18, py)], c));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err(title))?;
    root.present().map_err(draw_err(title))?;
    Ok(())
}

fn latency_plot(dir: &Path, path: &Path) -> Result<bool, Failure> {
    let files = rundir::histogram_files(dir);
    let mut curves = Vec::new();
    for f in files {
        let name = f.file_stem().unwrap().to_string_lossy().to_string();
        if name.ends_with(".iterations") {
            continue;
        }
        let Ok(h) = stance_common::histograms::load(&f) else {
            continue;
        };
        if h.is_empty() {
            continue;
        }
        // x = log10(1 / (1 - q)), y = log10(µs).
        let pts: Vec<(f64, f64)> = h
            .iter_quantiles(4)
            .map(|v| (v.quantile_iterated_to(), v.value_iterated_to() as f64 / 1e3))
            .filter(|(q, y)| *q < 0.999999 && *y >= 0.1)
            .map(|(q, y)| ((1.0 / (1.0 - q)).log10(), y.log10()))
            .collect();
        curves.push((name, pts));
    }
    if curves.is_empty() {
        return Ok(false);
    }
    let ymin = curves
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.1))
        .fold(f64::INFINITY, f64::min)
        .floor();
    let ymax = curves
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.1))
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .max(ymin + 1.0);
    let root = SVGBackend::new(path, (900, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err("latency"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("latency percentile distribution", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..5.0, ymin..ymax)
        .map_err(draw_err("latency"))?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("µs (log)")
        .x_labels(6)
        .y_labels(8)
        .x_label_formatter(&|x| {
            let p = 100.0 - 100.0 / 10f64.powf(*x);
            let s = format!("{p:.4}");
            format!("{}%", s.trim_end_matches('0').trim_end_matches('.'))
        })
        .y_label_formatter(&|y| {
            let v = 10f64.powf(*y);
            if v >= 1.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.1}")
            }
        })
        .draw()
        .map_err(draw_err("latency"))?;
    for (i, (name, pts)) in curves.into_iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(draw_err("latency"))?
            .label(name)
            .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 18, py)], c));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err("latency"))?;
    root.present().map_err(draw_err("latency"))?;
    Ok(true)
}

fn column(t: &Table, name: &str) -> Option<Vec<f64>> {
    t.column(name).map(|c| t.values(c).collect())
}

/// Regenerates the summary and draws the report of `dir`.
pub fn report(dir: &Path) -> Result<(), Failure> {
    let scenario = Scenario::load(dir.join("scenario.toml"))?;
    let io = |e: std::io::Error| Failure::runtime(format!("{}: {e}", dir.display()));
    let previous: Value = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let (traj, _) = rundir::merge(dir).map_err(io)?;
    let mode = previous["mode"].as_str().unwrap_or("unknown").to_string();
    let summary = rundir::summarize(dir, &scenario, &traj, &mode, previous["processes"].clone())
        .map_err(io)?;
    let model = scenario.model();
    let t = column(&traj, "t_s").unwrap_or_default();
    let mut md = String::new();
    let _ = writeln!(md, "# Run report: {}\n", scenario.name);
    let _ = writeln!(
        md,
        "{} ({}), {} mode, {} samples of {} s, controller {}.\n",
        scenario.description,
        model.name(),
        mode,
        summary["samples"],
        scenario.dt_s,
        summary["controller"].as_str().unwrap_or("?")
    );
    let _ = writeln!(
        md,
        "Deadline misses: {} ({:.3} %).\n",
        summary["deadline_misses"],
        100.0 * summary["miss_rate"].as_f64().unwrap_or(0.0)
    );
    if let Some(m) = summary["latency_ns"].as_object().filter(|m| !m.is_empty()) {
        let _ = writeln!(
            md,
            "| histogram | p50 | p90 | p99 | p99.9 | p99.99 | max | count |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        );
        for (k, v) in m {
            let scale = if k.ends_with(".iterations") { 1.0 } else { 1e3 };
            let f = |q: &str| {
                v[q].as_f64()
                    .map_or("-".into(), |x| format!("{:.1}", x / scale))
            };
            let _ = writeln!(
                md,
                "| {k} ({}) | {} | {} | {} | {} | {} | {} | {} |",
                if scale == 1.0 { "iterations" } else { "µs" },
                f("p50"),
                f("p90"),
                f("p99"),
                f("p99_9"),
                f("p99_99"),
                f("max"),
                v["count"]
            );
        }
        let _ = writeln!(md);
    }
    if latency_plot(dir, &dir.join("latency.svg"))? {
        let _ = writeln!(md, "![latency](latency.svg)\n");
    }
    if let Some(lat) = column(&traj, "torque_latency_ns") {
        let slack: Vec<f64> = lat
            .iter()
            .map(|l| (scenario.dt_s * 1e9 - l) / 1e3)
            .collect();
        let miss: Vec<f64> = column(&traj, "deadline_miss")
            .unwrap_or_default()
            .iter()
            .map(|m| if *m > 0.5 { 0.0 } else { f64::NAN })
            .collect();
        lines(
            &dir.join("slack.svg"),
            "deadline slack per tick (misses at 0)",
            "slack [µs]",
            &t,
            &[
                ("δ − (publish − sample)".into(), slack),
                ("deadline miss".into(), miss),
            ],
        )?;
        let _ = writeln!(md, "![deadline slack](slack.svg)\n");
    }
    let states: Vec<(String, Vec<f64>)> = model
        .states()
        .iter()
        .filter(|s| s.unit == "rad")
        .flat_map(|s| {
            let u = stance_common::table::unit_suffix(s.unit);
            [
                format!("true_{}_{u}", s.name),
                format!("est_{}_{u}", s.name),
            ]
        })
        .filter_map(|c| column(&traj, &c).map(|v| (c, v)))
        .collect();
    if !states.is_empty() {
        lines(
            &dir.join("states.svg"),
            "joint angles: true and estimated",
            "rad",
            &t,
            &states,
        )?;
        let _ = writeln!(md, "![states](states.svg)\n");
    }
    let torques: Vec<(String, Vec<f64>)> = model
        .inputs()
        .iter()
        .map(|u| format!("applied_{}_nm", u.name))
        .filter_map(|c| column(&traj, &c).map(|v| (c, v)))
        .collect();
    if !torques.is_empty() {
        lines(
            &dir.join("torques.svg"),
            "applied joint torques",
            "N·m",
            &t,
            &torques,
        )?;
        let _ = writeln!(md, "![torques](torques.svg)\n");
    }
    let cc: Vec<(String, Vec<f64>)> = ["cop_m", "com_m"]
        .iter()
        .filter_map(|c| column(&traj, c).map(|v| (c.to_string(), v)))
        .collect();
    if !cc.is_empty() {
        lines(
            &dir.join("cop_com.svg"),
            "centre of pressure and centre of mass",
            "m ahead of the ankle",
            &t,
            &cc,
        )?;
        let _ = writeln!(md, "![COP and COM](cop_com.svg)\n");
    }
    let _ = writeln!(
        md,
        "Files: `trajectory.csv` and `summary.json` (see docs/run-directory.md), per-process `*.hgrm` percentile tables and `*.hdr` histograms."
    );
    std::fs::write(dir.join("report.md"), md).map_err(io)?;
    Ok(())
}
