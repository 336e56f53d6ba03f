//! `stance human`: the model's sway against the shared recordings of human quiet standing,
//! written to `HUMAN.md` (with `human.json` and the SDF overlays in `figures/`).
//!
//! It measures the 12 recordings, runs `scenarios/quiet-standing.toml` for 60 s with
//! `stance simulate`'s step code and checks it against the recordings' range, fits the
//! template to each recording with its subject's body (`stance fit`), and reports what the
//! fit recovers: per-parameter sensitivity of the objective at the fit, and the spread of
//! each fitted parameter within a subject's three trials against the spread between
//! subjects. Every number in the document comes from this run; nothing is timed in it, so a
//! fresh run reproduces it byte for byte.

use super::fit::{self, FitRequest, FitResult, PARAMS, Target};
use super::plots;
use super::recording;
use serde::Serialize;
use stance_common::Scenario;
use stance_common::measures::analysis::{self, SwayMeasures};
use stance_loop::core::Failure;
use std::fmt::Write as _;
use std::path::Path;

/// One recording of the data set and its subject.
#[derive(Clone, Debug, Serialize)]
pub struct Trial {
    /// Trial id (file stem).
    pub trial: String,
    /// Subject number in the data set.
    pub subject: String,
    /// Body mass, kg.
    pub mass_kg: f64,
    /// Height, m.
    pub height_m: f64,
}

/// The six measures the table compares, with their names and units.
const MEASURES: [(&str, &str); 6] = [
    ("RMS", "mm"),
    ("mean vel.", "mm/s"),
    ("D_s", "mm²/s"),
    ("H_s", ""),
    ("H_l", ""),
    ("Δt_c", "s"),
];

/// The six measures of the tables, in [`MEASURES`] order.
pub(crate) fn six(m: &SwayMeasures) -> [f64; 6] {
    [
        m.rms_mm,
        m.mean_velocity_mm_s,
        m.d_short_mm2_s,
        m.h_short,
        m.h_long,
        m.critical_dt_s,
    ]
}

/// Whether a fitted value is within the tolerance of the recording's: RMS, mean
/// velocity and D_s within ±25 %, H_s within ±0.08, Δt_c within a factor 1.5 (H_l: none set).
pub(crate) fn within(i: usize, model: f64, rec: f64) -> Option<bool> {
    match i {
        0..=2 => Some((model / rec - 1.0).abs() <= 0.25),
        3 => Some((model - rec).abs() <= 0.08),
        5 => Some(model / rec <= 1.5 && rec / model <= 1.5),
        _ => None,
    }
}

/// Reads `trials.csv` of the data directory.
pub fn trials(data: &Path) -> Result<Vec<Trial>, Failure> {
    let path = data.join("trials.csv");
    let text = std::fs::read_to_string(&path).map_err(Failure::io(&path))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .ok_or_else(|| Failure::usage(format!("{}: no column `{n}`", path.display())))
    };
    let (ct, cs, ch, cm) = (
        col("trial")?,
        col("subject")?,
        col("height_cm")?,
        col("mass_kg")?,
    );
    lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let c: Vec<&str> = l.split(',').collect();
            let num = |k: usize| -> Result<f64, Failure> {
                c.get(k).and_then(|v| v.parse().ok()).ok_or_else(|| {
                    Failure::usage(format!(
                        "{}:{}: `{}` is not a number",
                        path.display(),
                        i + 2,
                        header[k]
                    ))
                })
            };
            Ok(Trial {
                trial: c.get(ct).unwrap_or(&"").to_string(),
                subject: c.get(cs).unwrap_or(&"").to_string(),
                height_m: num(ch)? / 100.0,
                mass_kg: num(cm)?,
            })
        })
        .collect()
}

/// Everything the document says, as data.
#[derive(Serialize)]
struct Human {
    trials: Vec<Trial>,
    recordings: Vec<SwayMeasures>,
    quiet_standing: SwayMeasures,
    quiet_standing_inside: Vec<bool>,
    /// The quiet-standing scenario's measures over [`SPREAD_SEEDS`] seeds.
    quiet_standing_seeds: Vec<SwayMeasures>,
    fits: Vec<FitResult>,
    sensitivity: Vec<Vec<f64>>,
    thesis: Vec<(String, f64, Option<SwayMeasures>)>,
}

/// Seeds the quiet-standing scenario runs over to show how much one 60-s trial pins each
/// measure.
const SPREAD_SEEDS: u64 = 12;

/// The thesis's steady-state scenarios (the ones whose sway is steady: chapter 4's steady
/// runs, chapter 5's maintenance, chapter 7's steady COP), run for 60 s: `(name, rate in Hz,
/// measures or None if the body fell)`.
fn thesis_runs(dir: &Path) -> Result<Vec<(String, f64, Option<SwayMeasures>)>, Failure> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(Failure::io(dir))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| {
            n.ends_with(".toml")
                && (n.contains("-steady-") || n.contains("-maintenance"))
                && !n.contains("-map")
        })
        .collect();
    names.sort();
    names
        .iter()
        .map(|n| {
            let mut s = Scenario::load(dir.join(n))?;
            s.duration_s = 60.0;
            let m = fit::simulate_cop(&s)?.map(|cop| {
                stance_common::measures::analysis::sway_measures(
                    &cop,
                    s.dt_s,
                    Some(super::analyze::VELOCITY_RATE_HZ),
                )
            });
            Ok((n.trim_end_matches(".toml").to_string(), 1.0 / s.dt_s, m))
        })
        .collect()
}

/// Runs it all and writes `out/HUMAN.md`, `out/human.json` and `out/figures/human-*.svg`;
/// the fits' own directories go under `work`. With `fits_from` (the `human.json` of an
/// earlier run on the same data set), the fits are that file's instead of new ones (their
/// scenarios rebuilt from their values); every other number is computed again.
pub fn human(
    data: &Path,
    thesis: &Path,
    template: &Path,
    out: &Path,
    work: &Path,
    max_evaluations: usize,
    fits_from: Option<&Path>,
) -> Result<(), Failure> {
    let trials = trials(data)?;
    let mut recordings = Vec::new();
    let mut curves = Vec::new();
    for t in &trials {
        let rec = recording::load(&data.join(format!("{}.csv.gz", t.trial)))?;
        let target = fit::target_of(&rec);
        recordings.push(target.measures);
        curves.push(target);
    }
    let qs = Scenario::load(template)?;
    let (qs_target, _) = fit::model_target(&qs, &[qs.seed])?
        .ok_or_else(|| Failure::runtime(format!("{}: the body falls", template.display())))?;
    let qs_six = six(&qs_target.measures);
    let inside: Vec<bool> = (0..6)
        .map(|i| {
            let (lo, hi) = range(&recordings, i);
            qs_six[i] >= lo && qs_six[i] <= hi
        })
        .collect();
    let seeds: Vec<u64> = (1..=SPREAD_SEEDS).collect();
    let (_, each) = fit::model_target(&qs, &seeds)?.ok_or_else(|| {
        Failure::runtime(format!("{}: the body falls in a seed", template.display()))
    })?;
    let quiet_standing_seeds = each.into_iter().map(|t| t.measures).collect();
    let saved = fits_from.map(fit::saved_fits).transpose()?;
    let mut fits = Vec::new();
    for (n, t) in trials.iter().enumerate() {
        let req = FitRequest {
            recording: &data.join(format!("{}.csv.gz", t.trial)),
            template,
            out: &work.join(format!("fit-{}", t.trial)),
            body: (Some(t.mass_kg), Some(t.height_m)),
            seeds: 2,
            max_evaluations,
            start: 0,
            progress: false,
        };
        let Some((path, saved)) = &saved else {
            eprintln!(
                "stance human: fitting {} ({}/{})",
                t.trial,
                n + 1,
                trials.len()
            );
            fits.push(fit::fit(&req)?);
            continue;
        };
        let outcome = saved.get(&t.trial).cloned().ok_or_else(|| {
            Failure::usage(format!(
                "{}: no fit of trial {}: expected the human.json of a `stance human` on {}",
                path.display(),
                t.trial,
                data.display()
            ))
        })?;
        let scenario = fit::scenario_of(&req, &outcome.values)?;
        fits.push(FitResult { outcome, scenario });
    }
    let sensitivity = fits
        .iter()
        .zip(&curves)
        .map(|(f, target)| fit::sensitivity(f, target))
        .collect::<Result<Vec<_>, _>>()?;
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(Failure::io(&figures))?;
    for ((t, f), c) in trials.iter().zip(&fits).zip(&curves) {
        fit::overlay(
            &figures.join(format!("human-sdf-{}.svg", t.trial)),
            &t.trial,
            c,
            &f.model,
        )?;
    }
    overlay_quiet(
        &figures.join("human-sdf-quiet-standing.svg"),
        &curves,
        &qs_target,
    )?;
    let thesis = thesis_runs(thesis)?;
    let h = Human {
        thesis,
        trials,
        recordings,
        quiet_standing: qs_target.measures,
        quiet_standing_inside: inside,
        quiet_standing_seeds,
        fits,
        sensitivity,
    };
    let path = out.join("human.json");
    std::fs::write(&path, serde_json::to_string_pretty(&h).expect("plain data"))
        .map_err(Failure::io(&path))?;
    let path = out.join("HUMAN.md");
    std::fs::write(&path, document(&h, template)).map_err(Failure::io(&path))?;
    Ok(())
}

/// The smallest and largest of measure `i` (in [`six`] order) over `recs`.
pub(crate) fn range(recs: &[SwayMeasures], i: usize) -> (f64, f64) {
    let v: Vec<f64> = recs.iter().map(|m| six(m)[i]).collect();
    (
        v.iter().copied().fold(f64::INFINITY, f64::min),
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

/// [`analysis::median`] of values gathered for it (NaN where there are none).
fn median(mut v: Vec<f64>) -> f64 {
    analysis::median(&mut v).unwrap_or(f64::NAN)
}

fn overlay_quiet(path: &Path, recs: &[Target], qs: &Target) -> Result<(), Failure> {
    let lags = fit::curve_lags();
    let lo: Vec<(f64, f64)> = (0..lags.len())
        .map(|i| {
            (
                lags[i],
                recs.iter()
                    .map(|r| r.curve_mm2[i])
                    .fold(f64::INFINITY, f64::min),
            )
        })
        .collect();
    let hi: Vec<(f64, f64)> = (0..lags.len())
        .map(|i| {
            (
                lags[i],
                recs.iter().map(|r| r.curve_mm2[i]).fold(0.0, f64::max),
            )
        })
        .collect();
    let med: Vec<(f64, f64)> = (0..lags.len())
        .map(|i| {
            (
                lags[i],
                median(recs.iter().map(|r| r.curve_mm2[i]).collect()),
            )
        })
        .collect();
    let q: Vec<(f64, f64)> = lags
        .iter()
        .copied()
        .zip(qs.curve_mm2.iter().copied())
        .collect();
    plots::xy(
        path,
        "SDF of the AP COP: quiet-standing against the 12 recordings",
        "Δt [s]",
        "<Δx²> [mm²]",
        &[
            ("recordings, lowest".to_string(), lo),
            ("recordings, median".to_string(), med),
            ("recordings, highest".to_string(), hi),
            ("quiet-standing (60 s)".to_string(), q),
        ],
        true,
    )
}

fn fmt(i: usize, v: f64) -> String {
    match i {
        3 | 4 => format!("{v:.3}"),
        _ => format!("{v:.2}"),
    }
}

fn document(h: &Human, template: &Path) -> String {
    let mut d = String::new();
    let w = &mut d;
    let _ = writeln!(
        w,
        "# Human-like sway: the model against recordings of quiet standing\n"
    );
    let _ = writeln!(
        w,
        "Written by `stance human` (do not edit; a test checks that a fresh run reproduces it). \
         Recordings: 12 trials of 4 young adults (eyes open, firm surface, 60 s at 100 Hz) from \
         the public data set of Santos, D. A. & Duarte, M. (2016), *A public data set of human \
         balance evaluations*, PeerJ 4:e2648, CC BY 4.0 (copied to `data/human-sway/`).\n"
    );
    let _ = writeln!(
        w,
        "Measures of the AP centre of pressure (`stance analyze`, `common/src/measures/analysis.rs`): RMS \
         about the mean; mean velocity at 100 Hz; the stabilogram diffusion function with fixed \
         regions (short ≤ 1 s, long 1-10 s): D_s half the lin-lin slope of the short region, H_s \
         and H_l half the log-log slopes, Δt_c where the two lin-lin lines cross.\n"
    );
    let _ = writeln!(w, "## The recordings\n");
    header(w, &["trial (subject)"]);
    for (t, m) in h.trials.iter().zip(&h.recordings) {
        let v = six(m);
        let _ = writeln!(
            w,
            "| {} ({}) | {} |",
            t.trial,
            t.subject,
            (0..6).map(|i| fmt(i, v[i])).collect::<Vec<_>>().join(" | ")
        );
    }
    for (name, pick) in [("min", 0usize), ("median", 1), ("max", 2)] {
        let row: Vec<String> = (0..6)
            .map(|i| {
                let v: Vec<f64> = h.recordings.iter().map(|m| six(m)[i]).collect();
                let (lo, hi) = range(&h.recordings, i);
                fmt(i, [lo, median(v), hi][pick])
            })
            .collect();
        let _ = writeln!(w, "| **{name}** | {} |", row.join(" | "));
    }
    let _ = writeln!(
        w,
        "\n## `{}` (60 s, `stance simulate`)\n",
        template.display()
    );
    header(w, &["run"]);
    let q = six(&h.quiet_standing);
    let _ = writeln!(
        w,
        "| quiet-standing | {} |",
        (0..6).map(|i| fmt(i, q[i])).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(
        w,
        "| inside the recordings' range | {} |",
        h.quiet_standing_inside
            .iter()
            .map(|b| if *b { "yes" } else { "**no**" })
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(
        w,
        "\n![SDF of quiet-standing and the recordings](figures/human-sdf-quiet-standing.svg)\n"
    );
    spread_section(w, h);
    thesis_section(w, h);
    fits_section(w, h);
    params_section(w, h);
    let _ = writeln!(w, "## SDF overlays\n");
    for t in &h.trials {
        let _ = writeln!(w, "![{0}](figures/human-sdf-{0}.svg)", t.trial);
    }
    d
}

/// A table's header: the `first` columns, then the six measures with their units.
fn header(w: &mut String, first: &[&str]) {
    let _ = write!(w, "|");
    for c in first {
        let _ = write!(w, " {c} |");
    }
    for (n, u) in MEASURES {
        let unit = if u.is_empty() {
            String::new()
        } else {
            format!(" [{u}]")
        };
        let _ = write!(w, " {n}{unit} |");
    }
    let _ = writeln!(w);
    let _ = writeln!(w, "|{}", "---|".repeat(first.len() + MEASURES.len()));
}

fn thesis_section(w: &mut String, h: &Human) {
    let _ = writeln!(
        w,
        "## The thesis's steady scenarios (60 s each, `stance simulate`'s step code)\n\n\
         For comparison: the dissertation's disturbance is a white torque at the joints, \
         redrawn every sample, so it is in the COP itself. Mean velocity is at the run's own \
         rate where that is below 100 Hz.\n"
    );
    header(w, &["scenario", "rate [Hz]"]);
    for (name, rate, m) in &h.thesis {
        match m {
            Some(m) => {
                let v = six(m);
                let _ = writeln!(
                    w,
                    "| {name} | {rate:.0} | {} |",
                    (0..6).map(|i| fmt(i, v[i])).collect::<Vec<_>>().join(" | ")
                );
            }
            None => {
                let _ = writeln!(w, "| {name} | {rate:.0} | the body fell |||||| ");
            }
        }
    }
    let _ = writeln!(w);
}

/// The seed-to-seed spread of the quiet-standing scenario's measures: how far one 60-s
/// realisation of the same body and the same parameters lands from another.
fn spread_section(w: &mut String, h: &Human) {
    let _ = writeln!(
        w,
        "### How much one 60-s trial pins each measure\n\n\
         The same scenario over seeds 1-{SPREAD_SEEDS} (only the random numbers differ): a \
         recording is one such realisation, so a fit cannot be asked to match a measure closer \
         than this spread.\n"
    );
    header(w, &["over the seeds"]);
    let seeds = &h.quiet_standing_seeds;
    for (name, pick) in [("min", 0usize), ("median", 1), ("max", 2)] {
        let row: Vec<String> = (0..6)
            .map(|i| {
                let (lo, hi) = range(seeds, i);
                let med = median(seeds.iter().map(|m| six(m)[i]).collect());
                fmt(i, [lo, med, hi][pick])
            })
            .collect();
        let _ = writeln!(w, "| **{name}** | {} |", row.join(" | "));
    }
    let _ = writeln!(w);
}

fn fits_section(w: &mut String, h: &Human) {
    let _ = writeln!(
        w,
        "## A fit of each recording (`stance fit TRIAL --mass-kg M --height-m H`)\n\n\
         Each cell: recording → fitted model (mean of the two seeds), with ✓ where within the \
         target (RMS, mean velocity, D_s ±25 %; H_s ±0.08; Δt_c within a factor 1.5; H_l has \
         no target).\n"
    );
    let _ = writeln!(
        w,
        "| trial | {} | all five |",
        MEASURES.map(|m| m.0).join(" | ")
    );
    let _ = writeln!(w, "|---|{}---|", "---|".repeat(6));
    let mut count = [0usize; 6];
    let mut all = 0;
    for (t, f) in h.trials.iter().zip(&h.fits) {
        let (r, m) = (six(&f.recording.measures), six(&f.model.measures));
        let mut ok_all = true;
        let cells: Vec<String> = (0..6)
            .map(|i| {
                let ok = within(i, m[i], r[i]);
                if ok == Some(true) {
                    count[i] += 1;
                }
                if ok == Some(false) {
                    ok_all = false;
                }
                let mark = match ok {
                    Some(true) => " ✓",
                    Some(false) => " ✗",
                    None => "",
                };
                format!("{} → {}{mark}", fmt(i, r[i]), fmt(i, m[i]))
            })
            .collect();
        all += usize::from(ok_all);
        let _ = writeln!(
            w,
            "| {} | {} | {} |",
            t.trial,
            cells.join(" | "),
            if ok_all { "✓" } else { "✗" }
        );
    }
    let n = h.fits.len();
    let c = |i: usize| format!("{} of {n}", count[i]);
    let _ = writeln!(
        w,
        "| **within target** | {} | {} | {} | {} | – | {} | **{all} of {n}** |\n",
        c(0),
        c(1),
        c(2),
        c(3),
        c(5)
    );
    failures(w, h);
}

/// What failed in each fit outside the target, and for a Δt_c how well the recording defines
/// it: Δt_c is where the short-region line (slope 2 D_s) crosses the long-region one
/// (slope 2 D_l), so a shift of either intercept by 1 mm² moves it by 1 / (2 (D_s - D_l)) s.
fn failures(w: &mut String, h: &Human) {
    for (t, f) in h.trials.iter().zip(&h.fits) {
        let (r, m) = (six(&f.recording.measures), six(&f.model.measures));
        let failed: Vec<&str> = (0..6)
            .filter(|i| within(*i, m[*i], r[*i]) == Some(false))
            .map(|i| MEASURES[i].0)
            .collect();
        if failed.is_empty() {
            continue;
        }
        let _ = write!(w, "- {}: outside on {}.", t.trial, failed.join(", "));
        if within(5, m[5], r[5]) == Some(false) {
            let rm = &f.recording.measures;
            let per_mm2 = 1.0 / (2.0 * (rm.d_short_mm2_s - rm.d_long_mm2_s));
            let _ = write!(
                w,
                " Its Δt_c of {:.3} s is where lines of slopes {:.1} and {:.1} mm²/s cross, at \
                 <Δx²> = {:.1} mm²: a shift of an intercept by 1 mm² moves it by {:.2} s. The \
                 fitted model's two seeds give {}.",
                rm.critical_dt_s,
                2.0 * rm.d_short_mm2_s,
                2.0 * rm.d_long_mm2_s,
                rm.critical_msd_mm2,
                per_mm2,
                f.model_per_seed
                    .iter()
                    .map(|s| format!("{:.2} s", s.measures.critical_dt_s))
                    .collect::<Vec<_>>()
                    .join(" and ")
            );
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(w);
}

fn params_section(w: &mut String, h: &Human) {
    let _ = writeln!(w, "## What the fit recovers\n");
    let _ = writeln!(
        w,
        "| trial (subject) | {} | objective |",
        PARAMS
            .map(|p| format!("{} [{}]", p.name, p.unit))
            .join(" | ")
    );
    let _ = writeln!(w, "|---|{}---|", "---|".repeat(PARAMS.len()));
    for (t, f) in h.trials.iter().zip(&h.fits) {
        let _ = writeln!(
            w,
            "| {} ({}) | {} | {:.3} |",
            t.trial,
            t.subject,
            f.values
                .iter()
                .map(|v| significant(*v))
                .collect::<Vec<_>>()
                .join(" | "),
            f.objective
        );
    }
    // Spread of ln(value): within a subject's trials against between subjects' means.
    let subjects: Vec<String> = {
        let mut s: Vec<String> = h.trials.iter().map(|t| t.subject.clone()).collect();
        s.dedup();
        s
    };
    let _ = writeln!(
        w,
        "\nSpread of each fitted parameter (standard deviation of its natural log): within a \
         subject's three trials (mean over subjects) against between the subjects' means. A \
         parameter the recordings identify varies less within a subject than between \
         subjects; the objective's sensitivity is the rise of the objective when the parameter \
         alone is multiplied or divided by 1.5 at the fit (median over the fits; below 0.1: \
         the COP hardly constrains it).\n"
    );
    let _ = writeln!(
        w,
        "| parameter | within | between | sensitivity | identified |"
    );
    let _ = writeln!(w, "|---|---|---|---|---|");
    for (k, p) in PARAMS.iter().enumerate() {
        let mut within = Vec::new();
        let mut means = Vec::new();
        for s in &subjects {
            let v: Vec<f64> = h
                .trials
                .iter()
                .zip(&h.fits)
                .filter(|(t, _)| &t.subject == s)
                .map(|(_, f)| f.values[k].ln())
                .collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            within.push(sd(&v));
            means.push(m);
        }
        let wsd = within.iter().sum::<f64>() / within.len() as f64;
        let bsd = sd(&means);
        let sens = median(h.sensitivity.iter().map(|s| s[k]).collect());
        let verdict = if sens < 0.1 {
            "no: the objective is flat in it"
        } else if wsd < bsd {
            "yes"
        } else {
            "weakly: it varies as much within a subject as between"
        };
        let _ = writeln!(
            w,
            "| {} | {wsd:.2} | {bsd:.2} | {sens:.3} | {verdict} |",
            p.name
        );
    }
    let _ = writeln!(w);
}

/// Four significant digits (the parameters span 10⁻⁵ rad to 6·10⁴ ms).
fn significant(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}
