//! `stance report RUN_DIR`: regenerates `trajectory.csv` and `summary.json` from the per-role
//! tables and histograms, draws the pictures (SVG) and writes `report.md` linking them:
//! * `latency.svg`: the percentile distribution of every latency histogram, log axes;
//! * `slack.svg`: deadline slack per tick, `δ - (t_publish - t_sample)` of each torque, with
//!   the deadline misses marked;
//! * `states.svg`, `torques.svg`, `cop_com.svg`: trajectories.

use super::plots::{self, COLORS, Series};
use plotters::prelude::*;
use stance_common::Scenario;
use stance_common::measures::table::Table;
use stance_loop::core::Failure;
use stance_loop::core::rundir::{self, Summarised};
use std::fmt::Write as _;
use std::path::Path;

fn draw_err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Failure + '_ {
    move |e| Failure::runtime(format!("drawing {what}: {e:?}"))
}

/// A time plot of `columns` of the trajectory (those it has), and whether it was drawn.
fn columns_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    traj: &Table,
    t: &[f64],
    columns: &[String],
) -> Result<bool, Failure> {
    let series: Vec<Series> = columns
        .iter()
        .filter_map(|c| column(traj, c).map(|v| plots::over(t, c.as_str(), &v)))
        .collect();
    if series.is_empty() {
        return Ok(false);
    }
    plots::xy(path, title, "t [s]", y_label, &series, false)?;
    Ok(true)
}

fn latency_plot(dir: &Path, path: &Path) -> Result<bool, Failure> {
    let mut hists = Vec::new();
    for f in rundir::histogram_files(dir) {
        let name = f.file_stem().unwrap().to_string_lossy().to_string();
        if name.ends_with(".iterations") {
            continue;
        }
        if let Ok(h) = stance_common::measures::histograms::load(&f) {
            hists.push((name, h));
        }
    }
    percentile_plot(&hists, path, "latency percentile distribution")
}

/// The percentile distribution of each named histogram (ns) on log axes: x = log10(1/(1-q)),
/// y = µs; `false` when none has values.
pub fn percentile_plot(
    hists: &[(String, hdrhistogram::Histogram<u64>)],
    path: &Path,
    title: &str,
) -> Result<bool, Failure> {
    let mut curves = Vec::new();
    for (name, h) in hists {
        if h.is_empty() {
            continue;
        }
        let pts: Vec<(f64, f64)> = h
            .iter_quantiles(4)
            .map(|v| (v.quantile_iterated_to(), v.value_iterated_to() as f64 / 1e3))
            .filter(|(q, y)| *q < 0.999999 && *y >= 0.1)
            .map(|(q, y)| ((1.0 / (1.0 - q)).log10(), y.log10()))
            .collect();
        curves.push((name.clone(), pts));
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
        .caption(title, ("sans-serif", 18))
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

/// `stance report RUN_DIR`: merges and summarises the run directory again from its files,
/// then draws its report.
pub fn regenerate(dir: &Path) -> Result<(), Failure> {
    let scenario = Scenario::load(dir.join("scenario.toml"))?;
    let s = rundir::resummarise(dir, &scenario).map_err(Failure::io(dir))?;
    draw(dir, &scenario, &s)
}

/// Draws the report of a run already merged and summarised (`s`).
pub fn draw(dir: &Path, scenario: &Scenario, s: &Summarised) -> Result<(), Failure> {
    let io = Failure::io(dir);
    let (traj, summary) = (&s.trajectory, &s.summary);
    let mode = summary["mode"].as_str().unwrap_or("unknown");
    let model = scenario.model();
    let t = column(traj, "t_s").unwrap_or_default();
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
        "Deadline misses: {}.\n",
        rundir::describe_misses(summary)
    );
    let rows = rundir::latency_rows(&summary["latency_ns"]);
    if !rows.is_empty() {
        let _ = writeln!(
            md,
            "| histogram | p50 | p90 | p99 | p99.9 | p99.99 | max | count |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        );
        for (k, unit, c, count) in rows {
            let _ = writeln!(md, "| {k} ({unit}) | {} | {count} |", c.join(" | "));
        }
        let _ = writeln!(md);
    }
    if latency_plot(dir, &dir.join("latency.svg"))? {
        let _ = writeln!(md, "![latency](latency.svg)\n");
    }
    if let Some(lat) = column(traj, "torque_latency_ns") {
        let slack: Vec<f64> = lat
            .iter()
            .map(|l| (scenario.dt_s * 1e9 - l) / 1e3)
            .collect();
        let miss: Vec<f64> = column(traj, "deadline_miss")
            .unwrap_or_default()
            .iter()
            .map(|m| if *m > 0.5 { 0.0 } else { f64::NAN })
            .collect();
        plots::xy_with_markers(
            &dir.join("slack.svg"),
            "deadline slack per tick (misses at 0)",
            "t [s]",
            "slack [µs]",
            &[plots::over(&t, "δ − (publish − sample)", &slack)],
            &[plots::over(&t, "deadline miss", &miss)],
            false,
        )?;
        let _ = writeln!(md, "![deadline slack](slack.svg)\n");
    }
    let angles: Vec<String> = model
        .states()
        .iter()
        .filter(|s| s.unit == "rad")
        .flat_map(|s| {
            let u = stance_common::measures::table::unit_suffix(s.unit);
            [
                format!("true_{}_{u}", s.name),
                format!("est_{}_{u}", s.name),
            ]
        })
        .collect();
    let torques: Vec<String> = model
        .inputs()
        .iter()
        .map(|u| format!("applied_{}_nm", u.name))
        .collect();
    let cop_com = vec!["cop_m".to_string(), "com_m".to_string()];
    for (file, title, y_label, columns, alt) in [
        (
            "states.svg",
            "joint angles: true and estimated",
            "rad",
            &angles,
            "states",
        ),
        (
            "torques.svg",
            "applied joint torques",
            "N·m",
            &torques,
            "torques",
        ),
        (
            "cop_com.svg",
            "centre of pressure and centre of mass",
            "m ahead of the ankle",
            &cop_com,
            "COP and COM",
        ),
    ] {
        if columns_plot(&dir.join(file), title, y_label, traj, &t, columns)? {
            let _ = writeln!(md, "![{alt}]({file})\n");
        }
    }
    let _ = writeln!(
        md,
        "Files: `trajectory.csv` and `summary.json` (see docs/run-directory.md), per-process `*.hgrm` percentile tables and `*.hdr` histograms."
    );
    std::fs::write(dir.join("report.md"), md).map_err(io)?;
    Ok(())
}
