//! Human-like sway: the recordings' measures against the data set's own reference values, bad
//! recordings refused, `stance human` reproducing `docs/HUMAN.md` from its committed fits (one
//! of them fitted again),
//! a fitted scenario re-running to its fit, and the quiet-standing scenario inside the
//! recordings' range through the three-process loop.

use crate::support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use support::{scenario, stance, tmp};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/human-sway")
}

const TRIALS: [&str; 12] = [
    "BDS00028", "BDS00029", "BDS00030", "BDS00088", "BDS00089", "BDS00090", "BDS00139", "BDS00140",
    "BDS00141", "BDS00172", "BDS00173", "BDS00174",
];
const KEYS: [&str; 6] = [
    "rms_mm",
    "mean_velocity_mm_s",
    "d_short_mm2_s",
    "h_short",
    "h_long",
    "critical_dt_s",
];

fn analyze(file: &Path) -> Value {
    let out = stance(&["analyze", file.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn min_med_max(mut v: Vec<f64>) -> [f64; 3] {
    v.sort_by(f64::total_cmp);
    [v[0], (v[5] + v[6]) / 2.0, v[11]]
}

/// The data set's README (`data/human-sway/README.md`) gives min / median / max of the six
/// measures over the 12 trials from a plain, independent implementation, to 2-3 digits;
/// `stance analyze` agrees to the last printed digit (half a unit of it).
#[test]
fn the_recordings_measure_as_the_data_sets_reference_says() {
    let want: [[f64; 3]; 6] = [
        [2.59, 4.33, 5.71],
        [5.52, 6.41, 9.37],
        [3.21, 6.53, 10.17],
        [0.586, 0.722, 0.782],
        [0.019, 0.204, 0.419],
        [0.056, 1.03, 1.79],
    ];
    let digits = [0.005, 0.005, 0.005, 0.0005, 0.0005, 0.005];
    let all: Vec<Value> = TRIALS
        .iter()
        .map(|t| analyze(&data().join(format!("{t}.csv.gz"))))
        .collect();
    for (i, key) in KEYS.iter().enumerate() {
        let got = min_med_max(all.iter().map(|v| v[key].as_f64().unwrap()).collect());
        for j in 0..3 {
            // The README's median of D_s is 6.53 where the mean of the middle two is
            // 6.525: half a unit more slack there.
            let tol = digits[i] * if i == 2 && j == 1 { 2.0 } else { 1.0 } + 1e-12;
            assert!(
                (got[j] - want[i][j]).abs() <= tol,
                "{key} [{j}]: {} vs {}",
                got[j],
                want[i][j]
            );
        }
    }
}

/// The data set's own text format (`Time[s]`, …, `COPx[cm]` tab-separated) reads to the
/// same measures as the CSV of the same trial.
#[test]
fn the_data_sets_text_format_reads_like_the_csv() {
    let dir = tmp("human-txt");
    let csv = data().join("BDS00089.csv.gz");
    let text = gunzip(&csv);
    let mut out =
        String::from("Time[s]\tFx[N]\tFy[N]\tFz[N]\tMx[Nm]\tMy[Nm]\tMz[Nm]\tCOPx[cm]\tCOPy[cm]\n");
    for l in text.lines().skip(1) {
        let c: Vec<&str> = l.split(',').collect();
        let ap: f64 = c[1].parse().unwrap();
        let ml: f64 = c[2].parse().unwrap();
        out.push_str(&format!(
            "{}\t0\t0\t600\t0\t0\t0\t{}\t{}\n",
            c[0],
            ap / 10.0,
            ml / 10.0
        ));
    }
    let f = dir.join("BDS00089.txt");
    std::fs::write(&f, out).unwrap();
    let (a, b) = (analyze(&csv), analyze(&f));
    for key in KEYS {
        let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "{key}: {x} vs {y}"
        );
    }
}

/// The text of a .gz file, by the system's gzip (an independent reader of it).
fn gunzip(path: &Path) -> String {
    let o = std::process::Command::new("gzip")
        .arg("-dc")
        .arg(path)
        .output()
        .expect("gzip");
    assert!(o.status.success());
    String::from_utf8(o.stdout).unwrap()
}

/// A recording with a gap, a NaN, time going backwards, less than 20 s, a COP column of
/// unknown unit or none is refused with exit 2, the file, the line and the reason; `stance
/// fit` writes nothing.
#[test]
fn bad_recordings_are_refused_with_the_line_and_the_reason() {
    let dir = tmp("human-bad");
    let good = |n: usize| -> Vec<String> {
        (1..=n)
            .map(|k| format!("{:.2},{:.4}", k as f64 * 0.01, (k as f64 * 0.01).sin()))
            .collect()
    };
    let with = |header: &str, rows: Vec<String>| format!("{header}\n{}\n", rows.join("\n"));
    let mut gap = good(3000);
    gap.remove(1500);
    let mut nan = good(3000);
    nan[99] = "1.00,NaN".into();
    let mut back = good(3000);
    back.swap(200, 201);
    let cases: [(&str, String, &[&str]); 6] = [
        ("gap", with("t_s,cop_ap_mm", gap), &[":1502:", "gap"]),
        ("nan", with("t_s,cop_ap_mm", nan), &[":101:", "finite"]),
        (
            "back",
            with("t_s,cop_ap_mm", back),
            &[":203:", "non-monotonic"],
        ),
        (
            "short",
            with("t_s,cop_ap_mm", good(1500)),
            &["15.00 s", "20 s"],
        ),
        (
            "unit",
            with("t_s,cop_ap_in", good(3000)),
            &[":1:", "cop_ap_in", "unit"],
        ),
        (
            "none",
            with("t_s,force_n", good(3000)),
            &[":1:", "no COP column"],
        ),
    ];
    for (name, text, words) in cases {
        let f = dir.join(format!("{name}.csv"));
        std::fs::write(&f, text).unwrap();
        let out_dir = dir.join(format!("fit-{name}"));
        for args in [
            vec!["analyze", f.to_str().unwrap()],
            vec![
                "fit",
                f.to_str().unwrap(),
                "--out",
                out_dir.to_str().unwrap(),
            ],
        ] {
            let out = stance(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} {args:?}: {err}");
            assert!(err.contains(&format!("{name}.csv")), "{name}: {err}");
            for w in words {
                assert!(err.contains(w), "{name}: `{w}` not in {err}");
            }
        }
        assert!(
            !out_dir.exists(),
            "{name}: stance fit wrote {}",
            out_dir.display()
        );
    }
}

/// `stance human` reproduces `docs/HUMAN.md` and `docs/human.json` byte for byte from the
/// committed fits (every measure of the recordings, the quiet-standing and thesis runs, the
/// sensitivities computed anew), one of those fits made again equals its committed result,
/// the fits are within every target, and a fitted scenario re-run by `stance simulate` gives
/// the measures its fit reported for its first seed. (All twelve fits again: `stance human`,
/// 3-4 minutes; this test refits one so that CI stays short.)
#[test]
fn stance_human_reproduces_the_document_and_a_fit_reruns_to_its_result() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tmp("human-doc");
    let out = stance(&[
        "human",
        "--data",
        data().to_str().unwrap(),
        "--thesis",
        scenario("thesis").to_str().unwrap(),
        "--template",
        scenario("quiet-standing.toml").to_str().unwrap(),
        "--out",
        dir.join("doc").to_str().unwrap(),
        "--work",
        dir.join("work").to_str().unwrap(),
        "--fits",
        root.join("docs/human.json").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fresh = std::fs::read_to_string(dir.join("doc/HUMAN.md")).unwrap();
    let committed = std::fs::read_to_string(root.join("docs/HUMAN.md")).unwrap();
    // The template path is printed as given: compare past it.
    let strip = |s: &str| {
        s.lines()
            .filter(|l| !l.starts_with("## `"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(
        strip(&fresh) == strip(&committed),
        "docs/HUMAN.md is stale: rerun `stance human`"
    );
    let committed_json = std::fs::read_to_string(root.join("docs/human.json")).unwrap();
    assert!(
        std::fs::read_to_string(dir.join("doc/human.json")).unwrap() == committed_json,
        "docs/human.json is stale: rerun `stance human`"
    );
    let h: Value = serde_json::from_str(&committed_json).unwrap();
    let inside = h["quiet_standing_inside"].as_array().unwrap();
    assert_eq!(inside.len(), 6);
    assert!(
        inside.iter().all(|b| b.as_bool() == Some(true)),
        "quiet-standing outside the recordings' range: {inside:?} {}",
        h["quiet_standing"]
    );
    // The fit's targets (issue 13): RMS, mean velocity, D_s within ±25 %, H_s within ±0.08,
    // Δt_c within a factor 1.5: each error is stored over its tolerance, so within is ≤ 1.
    // Every one of the 12 shared trials.
    let fits = h["fits"].as_array().unwrap();
    assert_eq!(fits.len(), 12);
    let within: Vec<bool> = fits
        .iter()
        .map(|f| {
            ["rms", "mean_velocity", "d_short", "h_short", "critical_dt"]
                .iter()
                .all(|k| f["errors"][k].as_f64().is_some_and(|e| e.abs() <= 1.0))
        })
        .collect();
    assert!(within.iter().all(|w| *w), "fits within target: {within:?}");
    // One fit made again, as `stance human` makes it: the same result but its wall time.
    let k = TRIALS.iter().position(|t| *t == "BDS00141").unwrap();
    let trial = &h["trials"][k];
    assert_eq!(trial["trial"], "BDS00141");
    let fit_dir = dir.join("fit-BDS00141");
    let o = stance(&[
        "fit",
        data().join("BDS00141.csv.gz").to_str().unwrap(),
        "--template",
        scenario("quiet-standing.toml").to_str().unwrap(),
        "--mass-kg",
        &trial["mass_kg"].as_f64().unwrap().to_string(),
        "--height-m",
        &trial["height_m"].as_f64().unwrap().to_string(),
        "--out",
        fit_dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fit: Value =
        serde_json::from_str(&std::fs::read_to_string(fit_dir.join("fit.json")).unwrap()).unwrap();
    let without_time = |v: &Value| {
        let mut v = v.clone();
        v.as_object_mut().unwrap().remove("elapsed_s");
        v
    };
    assert_eq!(without_time(&fit["result"]), without_time(&fits[k]));
    // Re-run its scenario: its first seed's measures come back.
    let run = dir.join("rerun");
    let o = stance(&[
        "simulate",
        fit_dir.join("fitted.toml").to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = analyze(&run.join("trajectory.csv"));
    let want = &fit["result"]["model_per_seed"][0]["measures"];
    for key in KEYS {
        let (x, y) = (got[key].as_f64().unwrap(), want[key].as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-12 * y.abs().max(1.0),
            "{key}: {x} vs {y}"
        );
    }
}

/// The quiet-standing scenario through the three real processes (60 s at 100 Hz, real time):
/// its COP is inside the range of the 12 recordings on all six measures.
#[test]
fn quiet_standing_through_the_three_process_loop_is_inside_the_recordings_range() {
    let dir = tmp("human-loop");
    let run = dir.join("run");
    let out = stance(&[
        "run",
        scenario("quiet-standing.toml").to_str().unwrap(),
        "--instance",
        &format!("human-{}", std::process::id()),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = analyze(&run.join("trajectory.csv"));
    let recs: Vec<Value> = TRIALS
        .iter()
        .map(|t| analyze(&data().join(format!("{t}.csv.gz"))))
        .collect();
    for key in KEYS {
        let v: Vec<f64> = recs.iter().map(|r| r[key].as_f64().unwrap()).collect();
        let [lo, _, hi] = min_med_max(v);
        let x = got[key].as_f64().unwrap();
        assert!(
            (lo..=hi).contains(&x),
            "{key} = {x} outside the recordings' [{lo}, {hi}]"
        );
    }
}
