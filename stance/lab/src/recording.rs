//! A force-plate recording of the centre of pressure, read from a file a user brings:
//!
//! * CSV (or CSV.gz) with a header: a time column `t_s` and a COP column whose name states
//!   its unit: `cop_ap_mm`, `cop_ap_cm`, `cop_ap_m` (anterior-posterior), or `cop_mm`,
//!   `cop_cm`, `cop_m` (a run directory's `trajectory.csv` is one);
//! * the public data set of Santos & Duarte (2016, PeerJ 4:e2648, CC BY 4.0) in its own
//!   tab-separated text: `Time[s]`, …, `COPx[cm]` (its AP coordinate), `COPy[cm]`.
//!
//! Every refusal names the file, the line and the reason; nothing is written before the whole
//! file has been read and checked.

use stance_loop::core::Failure;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The shortest recording the sway measures mean anything for: the SDF's long region runs to
/// 10 s of lag, and half the record at least is wanted for it.
pub const MIN_DURATION_S: f64 = 20.0;
/// Relative deviation of one time step from the median step beyond which the record has a
/// gap (or a jump) there.
const STEP_TOLERANCE: f64 = 0.01;

/// The AP centre of pressure of one recording, SI.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Where it came from.
    pub path: PathBuf,
    /// The column it was read from, as named in the file.
    pub column: String,
    /// Sampling interval (the median step of the time column), s.
    pub dt_s: f64,
    /// The COP, m (the file's values times the unit's factor, mean not removed).
    pub cop_m: Vec<f64>,
}

impl Recording {
    /// The file's name up to its first dot (`BDS00089` of `BDS00089.csv.gz`).
    pub fn stem(&self) -> String {
        Self::stem_of(&self.path)
    }

    /// [`Recording::stem`] of a path.
    pub fn stem_of(path: &Path) -> String {
        path.file_name()
            .map(|n| {
                n.to_string_lossy()
                    .split('.')
                    .next()
                    .unwrap_or("")
                    .to_string()
            })
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| "recording".into())
    }

    /// Duration covered, s.
    pub fn duration_s(&self) -> f64 {
        self.cop_m.len() as f64 * self.dt_s
    }
}

fn refuse(path: &Path, line: Option<usize>, reason: impl std::fmt::Display) -> Failure {
    match line {
        Some(l) => Failure::usage(format!("{}:{l}: {reason}", path.display())),
        None => Failure::usage(format!("{}: {reason}", path.display())),
    }
}

/// The COP columns a header may have, with the factor to metres of each unit.
const COP_COLUMNS: [(&str, f64); 6] = [
    ("cop_ap_mm", 1e-3),
    ("cop_ap_cm", 1e-2),
    ("cop_ap_m", 1.0),
    ("cop_mm", 1e-3),
    ("cop_cm", 1e-2),
    ("cop_m", 1.0),
];

/// Reads and checks a recording (see the module's formats).
pub fn load(path: &Path) -> Result<Recording, Failure> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| refuse(path, None, e))?;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .map_err(|e| refuse(path, None, format!("not a readable gzip text: {e}")))?;
        s
    } else {
        String::from_utf8(bytes).map_err(|_| refuse(path, None, "not UTF-8 text"))?
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| refuse(path, None, "empty file"))?;
    let dataset = header.contains("Time[s]");
    let split = |l: &str| -> Vec<String> {
        if dataset {
            l.split(['\t', ' '])
                .filter(|c| !c.is_empty())
                .map(|c| c.trim().to_string())
                .collect()
        } else {
            l.split(',').map(|c| c.trim().to_string()).collect()
        }
    };
    let names = split(header);
    let (t_col, cop_col, factor) = columns(path, &names, dataset)?;
    let (mut t, mut x) = (Vec::new(), Vec::new());
    for (i, l) in lines {
        let line = i + 1;
        let cells = split(l);
        if cells.len() < names.len() {
            return Err(refuse(
                path,
                Some(line),
                format!("{} fields, the header has {}", cells.len(), names.len()),
            ));
        }
        let num = |c: usize| -> Result<f64, Failure> {
            let v: f64 = cells[c].parse().map_err(|_| {
                refuse(
                    path,
                    Some(line),
                    format!("`{}` = {:?} is not a number", names[c], cells[c]),
                )
            })?;
            if !v.is_finite() {
                return Err(refuse(
                    path,
                    Some(line),
                    format!("`{}` = {v}: a finite number is expected", names[c]),
                ));
            }
            Ok(v)
        };
        t.push((num(t_col)?, line));
        x.push(num(cop_col)? * factor);
    }
    let dt_s = check_time(path, &t)?;
    let rec = Recording {
        path: path.to_path_buf(),
        column: names[cop_col].clone(),
        dt_s,
        cop_m: x,
    };
    if rec.duration_s() < MIN_DURATION_S {
        return Err(refuse(
            path,
            None,
            format!(
                "{:.2} s of data: at least {MIN_DURATION_S} s is needed (the SDF's long region runs to 10 s)",
                rec.duration_s()
            ),
        ));
    }
    Ok(rec)
}

/// The time column, the COP column and its factor to metres.
fn columns(path: &Path, names: &[String], dataset: bool) -> Result<(usize, usize, f64), Failure> {
    let find = |n: &str| names.iter().position(|c| c == n);
    if dataset {
        let t = find("Time[s]").expect("the header has it");
        let x = find("COPx[cm]").ok_or_else(|| {
            refuse(
                path,
                Some(1),
                "the data set's header has no `COPx[cm]` column",
            )
        })?;
        return Ok((t, x, 1e-2));
    }
    let t = find("t_s").ok_or_else(|| {
        refuse(
            path,
            Some(1),
            format!("no time column `t_s` in the header {names:?}"),
        )
    })?;
    for (n, f) in COP_COLUMNS {
        if let Some(c) = find(n) {
            return Ok((t, c, f));
        }
    }
    let known: Vec<&str> = COP_COLUMNS.iter().map(|(n, _)| *n).collect();
    match names.iter().find(|c| c.starts_with("cop")) {
        Some(c) => Err(refuse(
            path,
            Some(1),
            format!("COP column `{c}` has no known unit: expected one of {known:?}"),
        )),
        None => Err(refuse(
            path,
            Some(1),
            format!("no COP column in the header {names:?}: expected one of {known:?}"),
        )),
    }
}

/// Checks that time increases by one steady step; returns the step.
fn check_time(path: &Path, t: &[(f64, usize)]) -> Result<f64, Failure> {
    if t.len() < 2 {
        return Err(refuse(
            path,
            None,
            format!("{} samples: a time series is expected", t.len()),
        ));
    }
    for w in t.windows(2) {
        if w[1].0 <= w[0].0 {
            return Err(refuse(
                path,
                Some(w[1].1),
                format!(
                    "time {} s after {} s: time must increase (non-monotonic)",
                    w[1].0, w[0].0
                ),
            ));
        }
    }
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1].0 - w[0].0).collect();
    // At least one step (two samples, checked above).
    let dt = stance_common::measures::analysis::median(&mut steps).expect("two samples or more");
    for w in t.windows(2) {
        let step = w[1].0 - w[0].0;
        if (step - dt).abs() > STEP_TOLERANCE * dt {
            return Err(refuse(
                path,
                Some(w[1].1),
                format!(
                    "a gap: time steps by {step} s from {} s, the sampling interval is {dt} s",
                    w[0].0
                ),
            ));
        }
    }
    Ok(dt)
}
