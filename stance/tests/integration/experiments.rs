//! The dissertation's experiments: `stance reproduce --quick` writes the committed verdicts,
//! and the qualitative claims the model carries hold on the runs (each test cites its
//! section). Claims that do not hold in this implementation are `#[ignore]`d tests that state
//! the thesis's claim unweakened; `docs/EXPERIMENTS.md` reports them with the evidence.

use crate::support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use support::*;

/// One `stance reproduce --quick` for the whole test binary.
fn reproduced() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("reproduce");
        let out = stance(&[
            "reproduce",
            "--quick",
            "--out",
            dir.to_str().unwrap(),
            "--doc",
            dir.join("doc").to_str().unwrap(),
            "--scenarios",
            scenario("thesis").to_str().unwrap(),
            "--data",
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../data/human-sway")
                .to_str()
                .unwrap(),
        ]);
        ok(&out);
        dir
    })
}

fn analysis(name: &str) -> Value {
    json(&reproduced().join("runs").join(name).join("analysis.json"))
}

fn rms_angle(name: &str, joint: usize) -> f64 {
    analysis(name)["joints"][joint]["angle_rad"]["rms"]
        .as_f64()
        .unwrap()
}

fn sd_angle(name: &str, joint: usize) -> f64 {
    analysis(name)["joints"][joint]["angle_rad"]["sd"]
        .as_f64()
        .unwrap()
}

/// Σ|u·ω| of the first joint over window `w` (0..4: Table 4.4's windows; 4: the whole run).
fn energy(name: &str, w: usize) -> f64 {
    analysis(name)["joints"][0]["energy"][w]["abs"]
        .as_f64()
        .unwrap()
}

fn verdict_rows(doc: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(doc).unwrap();
    let start = text.find("## Verdicts").expect("a Verdicts section");
    text[start..]
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| "))
        .map(String::from)
        .collect()
}

#[test]
fn the_committed_experiments_document_is_what_reproduce_writes() {
    let fresh = verdict_rows(&reproduced().join("doc").join("EXPERIMENTS.md"));
    let committed =
        verdict_rows(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/EXPERIMENTS.md"));
    assert!(fresh.len() > 10, "{} verdict rows", fresh.len());
    assert_eq!(
        fresh, committed,
        "docs/EXPERIMENTS.md is stale: rerun `stance reproduce`"
    );
    // Every figure the document names was drawn.
    let doc = std::fs::read_to_string(reproduced().join("doc").join("EXPERIMENTS.md")).unwrap();
    for f in doc.split("figures/").skip(1) {
        let name: String = f
            .chars()
            .take_while(|c| !matches!(c, ' ' | ',' | '|' | ')'))
            .collect();
        assert!(
            reproduced().join("doc/figures").join(&name).exists(),
            "figure {name} missing"
        );
    }
}

/// §4.7.2 (Fig. 4.6): "all of the SHOC controllers result in greater sway than the LQR
/// optimal controller", under the same noise sequence, at every noise level.
#[test]
fn shoc_controllers_sway_more_than_lqr() {
    for eps in ["0.1", "0.2", "0.3"] {
        let lqr = rms_angle(&format!("ch4-sip-11-steady-{eps}"), 0);
        for mn in ["12", "21", "22"] {
            let s = rms_angle(&format!("ch4-sip-{mn}-steady-{eps}"), 0);
            assert!(s > lqr, "ε {eps}: [{mn}] rms {s} ≤ LQR {lqr}");
        }
    }
}

/// §5.2.1 (Fig. 5.2): "for both LQR and SDHOC control, the delay effect created more body
/// sway than the model without delay", from each of the four initial states of Table 5.2.
#[test]
fn delay_makes_both_lqr_and_sdhoc_sway_more() {
    for kind in ["lqr", "sdhoc"] {
        for x0 in ["0.1", "0.5", "2", "10"] {
            let d = rms_angle(&format!("ch5-{kind}-{x0}"), 0);
            let nd = rms_angle(&format!("ch5-{kind}-{x0}-nodelay"), 0);
            assert!(d > nd, "{kind} from {x0}: {d} with delay ≤ {nd} without");
        }
    }
}

/// Table 4.4 (§4.7.2): after the restoration, near equilibrium ([10 s, 20 s]), the [2, 2]
/// controller spends less torque energy than LQR [1, 1] under the same noise sequence.
#[test]
fn near_equilibrium_after_restoration_2_2_spends_less_energy_than_lqr() {
    let late = |n: &str| energy(n, 2) + energy(n, 3);
    let (shoc, lqr) = (late("ch4-sip-22-transient"), late("ch4-sip-11-transient"));
    assert!(shoc < lqr, "[2,2] {shoc} ≥ LQR {lqr}");
}

/// Table 4.5 (§4.7.2): maintenance from upright, [0, 20 s]: [2, 2] spends less energy than
/// LQR at every noise level. Not reproduced: the [2, 2] loop drifts to and holds a tilt of
/// ~0.4° (the finite horizon without terminal cost, erratum 4), and holding it costs torque.
#[test]
#[ignore = "not reproduced (docs/EXPERIMENTS.md, Table 4.5): [2,2] drifts to a held tilt and spends more than LQR"]
fn in_maintenance_2_2_spends_less_energy_than_lqr() {
    for eps in ["0.1", "0.2", "0.3"] {
        let (shoc, lqr) = (
            energy(&format!("ch4-sip-22-steady-{eps}"), 4),
            energy(&format!("ch4-sip-11-steady-{eps}"), 4),
        );
        assert!(shoc < lqr, "ε {eps}: [2,2] {shoc} ≥ LQR {lqr}");
    }
}

/// §7.2.2 (Fig. 7.8), the large noise level: under COP control the hip moves more than the
/// ankle.
#[test]
fn under_cop_control_the_hip_moves_more_than_the_ankle_at_the_large_noise_level() {
    let n = "ch7-cop-steady-0.1";
    let (ankle, hip) = (sd_angle(n, 0), sd_angle(n, 1));
    assert!(hip > ankle, "hip {hip} ≤ ankle {ankle}");
}

/// §7.2.2 (Fig. 7.8), the small noise level: the ankle moves more than the hip. Not
/// reproduced: with the same disturbance level at both joints the hip moves more at both
/// levels (the ankle's share of the motion rises with the noise, the opposite trend).
#[test]
#[ignore = "not reproduced (docs/EXPERIMENTS.md, §7.2.2): the hip moves more than the ankle at the small noise level too"]
fn under_cop_control_the_ankle_moves_more_than_the_hip_at_the_small_noise_level() {
    let n = "ch7-cop-steady-0.01";
    let (ankle, hip) = (sd_angle(n, 0), sd_angle(n, 1));
    assert!(ankle > hip, "ankle {ankle} ≤ hip {hip}");
}

/// `stance analyze` reads a run directory and gives the SDF fit; the energy it prints for
/// the whole run equals the sum of its four 5-s windows (a 20-s run).
#[test]
fn analyze_reads_a_run_directory() {
    let run = reproduced().join("runs").join("ch4-sip-22-transient");
    let out = stance(&["analyze", run.to_str().unwrap(), "--json"]);
    ok(&out);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = &v["joints"][0]["energy"];
    let parts: f64 = (0..4).map(|w| e[w]["abs"].as_f64().unwrap()).sum();
    let whole = e[4]["abs"].as_f64().unwrap();
    assert!((parts - whole).abs() <= 1e-9 * whole, "{parts} vs {whole}");
    assert!(
        v["sdf"]["cop_m2"]["fit"]["h_short"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    assert!(run.join("sdf.svg").exists());
}

/// Fig. 4.4: the problem is symmetric under x → -x, so the map is odd: u0(-x) = -u0(x); and
/// one grid point equals `stance solve` from the same state.
#[test]
fn the_torque_map_is_odd_and_agrees_with_stance_solve() {
    let dir = tmp("torquemap");
    let s = scenario("thesis/ch4-sip-22-transient.toml");
    let out = stance(&[
        "torque-map",
        s.to_str().unwrap(),
        "--coarsen",
        "20",
        "--out",
        dir.to_str().unwrap(),
    ]);
    ok(&out);
    let text = std::fs::read_to_string(dir.join("torque-map-ch4-sip-22-transient.csv")).unwrap();
    let rows: Vec<[f64; 3]> = text
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(rows.len(), 11 * 31);
    let find = |a: f64, b: f64| {
        rows.iter()
            .find(|r| (r[0] - a).abs() < 1e-9 && (r[1] - b).abs() < 1e-9)
            .map(|r| r[2])
            .unwrap()
    };
    let scale = rows.iter().map(|r| r[2].abs()).fold(0.0, f64::max);
    for r in &rows {
        let m = find(-r[0], -r[1]);
        assert!(
            (r[2] + m).abs() <= 1e-8 * scale,
            "u0({}, {}) = {} but u0 at the mirror = {m}",
            r[0],
            r[1],
            r[2]
        );
    }
    let (a, b) = (3.0f64, 0.5f64);
    let solve = stance(&[
        "solve",
        s.to_str().unwrap(),
        "--x0",
        &format!("{},{}", a.to_radians(), b.to_radians()),
        "--json",
    ]);
    ok(&solve);
    let v: Value = serde_json::from_slice(&solve.stdout).unwrap();
    let u0 = v["u"][0][0].as_f64().unwrap();
    let m = find(a, b);
    assert!((u0 - m).abs() <= 1e-9 * u0.abs(), "solve {u0} vs map {m}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The section of claim `id` in a SENSITIVITY.md text: from its heading to the next one.
fn sensitivity_section(doc: &str, id: &str) -> String {
    let head = format!("## {id}\n");
    let a = doc.find(&head).unwrap_or_else(|| panic!("no section {id}"));
    let rest = &doc[a + head.len()..];
    let b = rest.find("\n## ").map_or(rest.len(), |b| b + 1);
    doc[a..a + head.len() + b].to_string()
}

/// `stance reproduce --sweep --only 6.3.3` (the cheapest claim: one ankle-hip run per setting
/// and seed) writes the section the committed `docs/SENSITIVITY.md` has for that claim, and
/// the section judges the claim under every setting: one row per setting, each with a
/// verdict or "does not apply".
#[test]
fn the_committed_sensitivity_document_is_what_the_sweep_writes_for_a_claim() {
    let dir = tmp("sweep");
    let id = "§6.3.3 coordination (Figs. 6.7-6.8)";
    let out = stance(&[
        "reproduce",
        "--sweep",
        "--only",
        "6.3.3",
        "--scenarios",
        scenario("thesis").to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--doc",
        dir.join("doc").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fresh = std::fs::read_to_string(dir.join("doc/SENSITIVITY.md")).unwrap();
    let committed = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/SENSITIVITY.md"),
    )
    .unwrap();
    let section = sensitivity_section(&fresh, id);
    assert_eq!(
        section,
        sensitivity_section(&committed, id),
        "docs/SENSITIVITY.md is stale: rerun `stance reproduce --sweep`"
    );
    let rows: Vec<&str> = section
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| setting") && !l.starts_with("| ---"))
        .collect();
    let settings = sensitivity_section(&fresh, "Settings")
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| setting") && !l.starts_with("| ---"))
        .count();
    assert_eq!(rows.len(), settings, "{section}");
    assert!(
        rows.iter().all(|r| r.contains("**reproduced")
            || r.contains("**not reproduced")
            || r.contains("does not apply")),
        "{section}"
    );
    assert!(section.contains("Conclusion: "), "{section}");
}
