//! `stance solve` on every shipped scenario converges and agrees with Clarabel solving the same
//! problem (as printed by `stance solve --json`) as an SOCP.
#![allow(missing_docs)]

#[path = "../socp/mod.rs"]
mod socp;

use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, SVector};
use serde_json::Value;
use stance_common::lq::cost::{CostSpec, Term, TermKind};
use stance_controller::Problem;
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn stance_bin() -> PathBuf {
    // target/<profile>/deps/<this test> → target/<profile>/stance (built for the stance
    // package's own integration tests in the same `cargo test` run).
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("stance");
    assert!(
        bin.exists(),
        "{} not found: run `cargo test --workspace` (or `cargo build -p stance`) first",
        bin.display()
    );
    bin
}

/// `stance solve SCENARIO ARGS --json`, parsed; panics with its stderr if it fails.
fn solve_json(scenario: &Path, args: &[&str]) -> Value {
    let out = Command::new(stance_bin())
        .arg("solve")
        .arg(scenario)
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}: {}",
        scenario.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn spec(v: &Value) -> CostSpec {
    let (mut terms, mut terminal_terms) = (Vec::new(), Vec::new());
    let mut terminal = None;
    for t in v["cost"]["terms"].as_array().unwrap() {
        let weight = t["weight"].as_f64().unwrap_or(0.0);
        let power = t["power"].as_u64().unwrap_or(2) as u32;
        let kind = match t["kind"].as_str().unwrap() {
            "state" => TermKind::State {
                index: t["index"].as_u64().unwrap() as usize,
            },
            "input" => TermKind::Input {
                index: t["index"].as_u64().unwrap() as usize,
            },
            "linear" => TermKind::Linear {
                c: serde_json::from_value(t["c"].clone()).unwrap(),
                e: serde_json::from_value(t["e"].clone()).unwrap(),
            },
            "terminal_quadratic" => {
                terminal = Some(matrix(&t["p"]));
                continue;
            }
            k => panic!("unknown term kind {k}"),
        };
        let term = Term {
            kind,
            weight,
            power,
        };
        // `stance solve --json` marks the terms of x_N alone (a `tail` terminal's).
        if t["at"] == "terminal" {
            terminal_terms.push(term);
        } else {
            terms.push(term);
        }
    }
    CostSpec {
        terms,
        terminal,
        terminal_terms,
    }
}

fn agree<const NX: usize, const NU: usize>(name: &str, out: &Value) {
    let a = matrix(&out["a"]);
    let b = matrix(&out["b"]);
    let n = out["horizon"].as_u64().unwrap() as usize;
    let pb = Problem::<NX, NU>::from_spec(&a, &b, &spec(out), n).unwrap();
    let x0v: Vec<f64> = serde_json::from_value(out["x0"].clone()).unwrap();
    let x0 = SVector::<f64, NX>::from_column_slice(&x0v);
    let ours = out["objective"].as_f64().unwrap();

    let sol = socp::Socp::new(&pb, &x0, true).unwrap().solve::<NU>();
    // At 1e-12 tolerances Clarabel may stop at "almost solved"; the objective check below is
    // what decides agreement.
    assert!(
        matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "{name}: Clarabel status {:?}",
        sol.status
    );
    // Clarabel's optimum is its objective value (its auxiliary variables are tight at the
    // optimum). Its inputs, rolled out through the dynamics and evaluated on the true cost,
    // must not beat ours either: the rollout amplifies its 1e-12 infeasibility through the
    // unstable body, so that check is one-sided.
    let rel = (ours - sol.objective).abs() / sol.objective.abs();
    let mut x = vec![SVector::zeros(); n + 1];
    pb.rollout(&x0, &sol.u, &mut x);
    let rolled = pb.objective(&x, &sol.u);
    eprintln!(
        "{name}: stance {ours:.15e}, Clarabel {:.15e} (its inputs rolled out: {rolled:.15e}), rel {rel:.2e}",
        sol.objective
    );
    assert!(
        rel <= 1e-8,
        "{name}: objective {ours} vs Clarabel {}: relative difference {rel:e} > 1e-8",
        sol.objective
    );
    assert!(
        ours <= rolled * (1.0 + 1e-10),
        "{name}: Clarabel's inputs cost less ({rolled} < {ours})"
    );
}

#[test]
fn stance_solve_agrees_with_clarabel_on_every_shipped_scenario() {
    let dir = workspace().join("scenarios");
    let mut seen = 0;
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    for path in paths {
        let mut v = solve_json(&path, &[]);
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        // A scenario of quiet standing starts upright, where the optimum is 0 and a relative
        // comparison means nothing: its problem is solved from a 1° lean of both joints instead.
        let upright = v["x0"]
            .as_array()
            .is_some_and(|x| x.iter().all(|e| e.as_f64() == Some(0.0)));
        if upright && v["model"] != "sip" {
            v = solve_json(
                &path,
                &["--x0", "0.017453292519943295,0.017453292519943295,0,0"],
            );
        }
        // A scenario closed by an LQ law (quiet-standing: LQG on `[controller.lqr]`) has no
        // MPC stage cost: its printed problem is empty, with nothing to compare.
        if v["cost"]["terms"].as_array().is_some_and(|t| t.is_empty()) {
            eprintln!("{name}: no MPC cost terms (an LQ controller), skipped");
            continue;
        }
        assert_eq!(v["status"], "converged", "{name}: {}", v["status"]);
        match v["model"].as_str().unwrap() {
            "sip" => agree::<2, 1>(&name, &v),
            _ => agree::<4, 2>(&name, &v),
        }
        seen += 1;
    }
    assert!(
        seen >= 3,
        "expected the three shipped scenarios, found {seen}"
    );
}

/// Long horizons on the unstable bodies (N = 120 and 160 stages, 3-4× the thesis's 40; the
/// ankle-hip body's open-loop growth over 16 s is about 1e28), cold, with both line searches:
/// converged, and Clarabel's optimum to 1e-8. Before the closed-loop trials and the proximal
/// safeguard (`stance_controller::solver` docs) the ankle-hip ones stalled at the LQ seed's cost
/// (3302 against 9.011) or, with the exact line search, stopped at 10.79 (N = 120).
#[test]
fn long_horizons_on_the_unstable_body_reach_clarabels_optimum() {
    let dir = workspace().join("scenarios");
    for (file, horizon) in [
        ("ankle-hip-ankle-strategy.toml", 120),
        ("ankle-hip-ankle-strategy.toml", 160),
        ("ankle-hip-cop-transient.toml", 160),
        ("sip-2-2-transient.toml", 160),
    ] {
        for line_search in ["armijo", "exact"] {
            let n = horizon.to_string();
            let args = ["--horizon", &n, "--line-search", line_search];
            let v = solve_json(&dir.join(file), &args);
            let name = format!("{file} N = {horizon} {line_search}");
            assert_eq!(v["status"], "converged", "{name}: {}", v["status"]);
            match v["model"].as_str().unwrap() {
                "sip" => agree::<2, 1>(&name, &v),
                _ => agree::<4, 2>(&name, &v),
            }
        }
    }
}
