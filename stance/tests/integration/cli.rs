//! The `stance model` and `stance solve` command lines, run as a user runs them.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

fn stance(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(args)
        .output()
        .unwrap()
}

fn json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn model_json_has_the_documented_fields_in_si_units() {
    let s = scenario("sip-2-2-transient.toml");
    let v = json(&stance(&["model", s.to_str().unwrap(), "--json"]));
    assert_eq!(v["model"], "sip");
    assert_eq!(v["dt_s"], 0.02);
    assert_eq!(v["states"].as_array().unwrap().len(), 2);
    assert_eq!(v["inputs"].as_array().unwrap().len(), 1);
    // Continuous SIP in SI: [[0, 1], [m g L / I0, 0]], B = [0, 1 / I0].
    let a = rows(&v["continuous"]["a"]);
    let b = rows(&v["continuous"]["b"]);
    assert_eq!(a[0], vec![0.0, 1.0]);
    assert!((a[1][0] - 76.0 * 9.8 * 0.87 / 66.0).abs() < 1e-12);
    assert!((b[1][0] - 1.0 / 66.0).abs() < 1e-15);
    // Discrete A = e^{A δ}: cosh / sinh closed form.
    let w = (76.0f64 * 9.8 * 0.87 / 66.0).sqrt();
    let ad = rows(&v["discrete"]["a"]);
    assert!((ad[0][0] - (w * 0.02).cosh()).abs() < 1e-14);
    assert!((ad[0][1] - (w * 0.02).sinh() / w).abs() < 1e-14);
    assert!((v["parameters"]["mass_kg"].as_f64().unwrap() - 76.0).abs() < 1e-15);

    for name in [
        "ankle-hip-ankle-strategy.toml",
        "ankle-hip-cop-transient.toml",
    ] {
        let v = json(&stance(&[
            "model",
            scenario(name).to_str().unwrap(),
            "--json",
        ]));
        assert_eq!(rows(&v["continuous"]["a"]).len(), 4);
        assert_eq!(rows(&v["discrete"]["b"])[0].len(), 2);
    }
}

/// The objective identity documented for `stance solve --json`, recomputed here from the
/// printed numbers alone.
fn objective_from_printed(v: &Value) -> f64 {
    let x = rows(&v["x"]);
    let u = rows(&v["u"]);
    let n = v["horizon"].as_u64().unwrap() as usize;
    let mut j = 0.0;
    for t in v["cost"]["terms"].as_array().unwrap() {
        let w = t["weight"].as_f64().unwrap_or(0.0);
        let p = t["power"].as_u64().unwrap_or(2) as i32;
        // A term of x_N alone (a `tail` terminal's): a state or a form of the state.
        if t["at"] == "terminal" {
            let xn = &x[n];
            let value = match t["kind"].as_str().unwrap() {
                "state" => xn[t["index"].as_u64().unwrap() as usize],
                "linear" => {
                    let c: Vec<f64> = serde_json::from_value(t["c"].clone()).unwrap();
                    c.iter().zip(xn).map(|(a, b)| a * b).sum()
                }
                k => panic!("a terminal term of kind {k}"),
            };
            j += w * value.powi(p);
            continue;
        }
        match t["kind"].as_str().unwrap() {
            "state" => {
                let i = t["index"].as_u64().unwrap() as usize;
                j += (0..=n).map(|k| w * x[k][i].powi(p)).sum::<f64>();
            }
            "input" => {
                let i = t["index"].as_u64().unwrap() as usize;
                j += (0..n).map(|k| w * u[k][i].powi(p)).sum::<f64>();
            }
            "linear" => {
                let c: Vec<f64> = serde_json::from_value(t["c"].clone()).unwrap();
                let e: Vec<f64> = serde_json::from_value(t["e"].clone()).unwrap();
                let form = |k: usize, with_u: bool| {
                    let cx: f64 = c.iter().zip(&x[k]).map(|(a, b)| a * b).sum();
                    let eu: f64 = if with_u {
                        e.iter().zip(&u[k]).map(|(a, b)| a * b).sum()
                    } else {
                        0.0
                    };
                    cx + eu
                };
                j += (0..n).map(|k| w * form(k, true).powi(p)).sum::<f64>();
                if e.iter().all(|&v| v == 0.0) {
                    j += w * form(n, false).powi(p);
                }
            }
            "terminal_quadratic" => {
                let pm = rows(&t["p"]);
                let xn = &x[n];
                j += (0..xn.len())
                    .map(|a| (0..xn.len()).map(|b| xn[a] * pm[a][b] * xn[b]).sum::<f64>())
                    .sum::<f64>();
            }
            k => panic!("unknown term kind {k}"),
        }
    }
    j
}

#[test]
fn solve_json_prints_the_problem_as_solved_and_its_objective_identity_holds() {
    for name in [
        "sip-2-2-transient.toml",
        "ankle-hip-ankle-strategy.toml",
        "ankle-hip-cop-transient.toml",
        "quiet-standing-cop.toml",
    ] {
        let v = json(&stance(&[
            "solve",
            scenario(name).to_str().unwrap(),
            "--json",
        ]));
        for key in [
            "a",
            "b",
            "horizon",
            "x0",
            "cost",
            "u",
            "x",
            "objective",
            "iterations",
            "status",
            "solve_ns",
        ] {
            assert!(v.get(key).is_some(), "{name}: missing {key}");
        }
        let n = v["horizon"].as_u64().unwrap() as usize;
        assert_eq!(rows(&v["u"]).len(), n);
        assert_eq!(rows(&v["x"]).len(), n + 1);
        assert_eq!(v["status"], "converged", "{name}");
        let j = v["objective"].as_f64().unwrap();
        let recomputed = objective_from_printed(&v);
        assert!(
            (j - recomputed).abs() <= 1e-12 * j.abs(),
            "{name}: printed {j} vs recomputed {recomputed}"
        );
        // Dynamics hold for the printed numbers.
        let (a, b, x, u) = (rows(&v["a"]), rows(&v["b"]), rows(&v["x"]), rows(&v["u"]));
        for k in 0..n {
            for i in 0..a.len() {
                let pred: f64 = (0..a.len()).map(|j| a[i][j] * x[k][j]).sum::<f64>()
                    + (0..u[k].len()).map(|j| b[i][j] * u[k][j]).sum::<f64>();
                assert!(
                    (pred - x[k + 1][i]).abs() <= 1e-12 * (1.0 + x[k + 1][i].abs()),
                    "{name}: dynamics at stage {k}"
                );
            }
        }
    }
}

#[test]
fn solve_takes_x0_horizon_and_repeat() {
    let s = scenario("sip-2-2-transient.toml");
    let v = json(&stance(&[
        "solve",
        s.to_str().unwrap(),
        "--x0",
        "0.01,-0.02",
        "--horizon",
        "7",
        "--repeat",
        "5",
        "--json",
    ]));
    assert_eq!(v["horizon"], 7);
    assert_eq!(rows(&v["u"]).len(), 7);
    assert_eq!(v["x0"], serde_json::json!([0.01, -0.02]));
    assert_eq!(v["timing"]["repeats"], 5);
    assert!(v["timing"]["median_ns"].as_u64().unwrap() <= v["timing"]["p99_ns"].as_u64().unwrap());
    // Readable summary without --json.
    let out = stance(&["solve", s.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("converged"));
}

#[test]
fn line_search_overrides_the_scenarios_and_reaches_the_same_optimum() {
    // Table 6.2's state of the ankle strategy: Armijo takes 15 Newton iterations, the exact
    // line search 9 (docs/scenarios.md); both converge to the same objective.
    let s = scenario("ankle-hip-ankle-strategy.toml");
    let run = |ls: &str| {
        json(&stance(&[
            "solve",
            s.to_str().unwrap(),
            "--line-search",
            ls,
            "--json",
        ]))
    };
    let (a, e) = (run("armijo"), run("exact"));
    assert_eq!(
        (a["line_search"].as_str(), e["line_search"].as_str()),
        (Some("armijo"), Some("exact"))
    );
    assert_eq!(
        (a["status"].as_str(), e["status"].as_str()),
        (Some("converged"), Some("converged"))
    );
    let (ia, ie) = (
        a["iterations"].as_u64().unwrap(),
        e["iterations"].as_u64().unwrap(),
    );
    assert!(ie < ia, "exact {ie} iterations, Armijo {ia}");
    let (ja, je) = (
        a["objective"].as_f64().unwrap(),
        e["objective"].as_f64().unwrap(),
    );
    assert!(
        (ja - je).abs() <= 1e-9 * ja.abs(),
        "objectives {ja} and {je}"
    );
    // A bad value names the flag and the choices.
    let out = stance(&["solve", s.to_str().unwrap(), "--line-search", "newton"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--line-search") && err.contains("armijo") && err.contains("exact"),
        "{err}"
    );
}

#[test]
fn bad_arguments_and_bad_scenarios_exit_with_code_2_and_say_why() {
    let s = scenario("sip-2-2-transient.toml");
    let out = stance(&["solve", s.to_str().unwrap(), "--x0", "0.1,0.2,0.3"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--x0") && err.contains("expected 2"), "{err}");

    let out = stance(&["solve", s.to_str().unwrap(), "--horizon", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--horizon 0"));

    let out = stance(&["model", "/nonexistent/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/scenario.toml"));

    let dir = std::env::temp_dir().join(format!("stance-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(&s)
        .unwrap()
        .replace("mass_kg = 76.0", "mass_kg = -76.0");
    std::fs::write(&bad, text).unwrap();
    let out = stance(&["solve", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml")
            && err.contains("body.mass_kg")
            && err.contains("-76")
            && err.contains("expected"),
        "{err}"
    );

    let out = stance(&["solve", s.to_str().unwrap(), "--bogus"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn negative_initial_states_parse() {
    let s = scenario("sip-2-2-transient.toml");
    let v = json(&stance(&[
        "solve",
        s.to_str().unwrap(),
        "--x0",
        "-0.05,0",
        "--json",
    ]));
    assert_eq!(rows(&serde_json::json!([v["x0"]]))[0], vec![-0.05, 0.0]);
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::process::Stdio;
    let s = scenario("ankle-hip-cop-transient.toml");
    // Any write into a pipe with no reader fails (EPIPE); Rust would panic on it.
    let mut child = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["model", s.to_str().unwrap(), "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away at once, like `| head -0`
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    use std::os::unix::process::ExitStatusExt;
    assert!(
        out.status.success() || out.status.signal() == Some(libc::SIGPIPE),
        "{:?}: {err}",
        out.status
    );
}

#[test]
fn a_dare_without_a_solution_is_a_bad_scenario_naming_its_keys() {
    let text = std::fs::read_to_string(scenario("thesis/ch5-lqg-maintenance.toml"))
        .unwrap()
        .replace("mass_kg = 76.0", "mass_kg = 1e9");
    assert!(text.contains("1e9"), "the scenario has mass_kg = 76.0");
    let dir = std::env::temp_dir().join(format!("stance-cli-dare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("heavy.toml");
    std::fs::write(&f, text).unwrap();
    let out = stance(&[
        "simulate",
        f.to_str().unwrap(),
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("heavy.toml") && err.contains("[controller.lqr]"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `stance tunnel` without the tunnel's binary beside it (the tunnel is a package of its own,
/// so `cargo build -p stance` does not build it) says the one command that builds it.
#[test]
fn the_tunnel_command_without_its_binary_says_how_to_build_it() {
    let dir = std::env::temp_dir().join(format!("stance-no-tunnel-{}", std::process::id()));
    let debug = dir.join("debug");
    std::fs::create_dir_all(&debug).unwrap();
    let exe = debug.join("stance");
    std::fs::copy(env!("CARGO_BIN_EXE_stance"), &exe).unwrap();
    let out = Command::new(&exe)
        .args(["tunnel", "--instance", "x", "--listen", "tcp/127.0.0.1:0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the tunnel is not built") && err.contains("`cargo build -p stance-tunnel`"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The pre-flight check of the MPC's local loop, as a user meets it: issue 48's variant (the
/// COP⁴ term added to `quiet-standing-mpc.toml`, its `dare` terminal kept) is warned about on
/// stderr before `stance simulate` runs it, naming the COP term and the horizon; the shipped
/// `quiet-standing-cop.toml` (the same kind of cost with the `tail` terminal) is not.
#[test]
fn simulate_warns_before_it_runs_a_cop4_mpc_whose_local_loop_falls() {
    let dir = std::env::temp_dir().join(format!("stance-cli-warn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(scenario("quiet-standing-mpc.toml"))
        .unwrap()
        .replace(
            "\n[terminal]\n",
            "\n[[cost]]\nkind = \"cop\"\nweight = 1.0\npower = 4\nscale = 0.01\n\n[terminal]\n",
        );
    let variant = dir.join("variant.toml");
    std::fs::write(&variant, text).unwrap();
    let run = |s: &Path, out: &str| {
        stance(&[
            "simulate",
            s.to_str().unwrap(),
            "--duration",
            "0.5",
            "--out",
            dir.join(out).to_str().unwrap(),
        ])
    };
    let r = run(&variant, "variant");
    assert!(r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    for want in [
        "variant.toml: warning: the MPC's closed loop linearised about a lean of 1.000°",
        "`[[cost]]` term 7 (cop, power 4, scale 0.01 m)",
        "horizon 20 (0.20 s)",
    ] {
        assert!(err.contains(want), "{want:?} not in {err}");
    }
    let r = run(&scenario("quiet-standing-cop.toml"), "cop");
    assert!(r.status.success());
    assert!(
        !String::from_utf8_lossy(&r.stderr).contains("warning"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}
