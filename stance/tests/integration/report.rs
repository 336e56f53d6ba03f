//! `stance report` on run directories with values no plot can show (±1.7e308, ±inf, NaN, as a
//! rogue sample on the wire can leave them in a process's table): it reports and exits.

use crate::support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::*;

#[test]
fn a_report_of_absurd_and_infinite_values_finishes() {
    let dir = tmp("absurd");
    let run = dir.join("run");
    ok(&stance(&[
        "simulate",
        scenario("sip-2-2-transient.toml").to_str().unwrap(),
        "--duration",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]));
    // Poison the plant's table: every column of rows 5..10 (after k and t_s) gets a value no
    // axis can hold.
    let path = run.join("plant.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let poison = ["1.7e308", "-1.7e308", "inf", "-inf", "NaN"];
    let out: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if (6..11).contains(&i) {
                let mut cells: Vec<String> = l.split(',').map(String::from).collect();
                for (j, c) in cells.iter_mut().enumerate().skip(2) {
                    *c = poison[(i + j) % poison.len()].to_string();
                }
                cells.join(",")
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(&path, out.join("\n") + "\n").unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["report", run.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(60) {
            child.kill().ok();
            panic!("stance report did not finish in 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    ok(&out);
    for f in [
        "report.md",
        "states.svg",
        "torques.svg",
        "cop_com.svg",
        "summary.json",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
