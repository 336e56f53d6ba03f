//! Helpers shared by the integration tests that run the `stance` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A shipped scenario (or the scenarios folder for `""`).
pub fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// A fresh temporary directory for one test.
pub fn tmp(label: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stance-test-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `stance` to completion.
pub fn stance(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(args)
        .output()
        .unwrap()
}

/// The pid of the loop process `role` of `instance`, from /proc.
pub fn find_pid(role: &str, instance: &str) -> Option<i32> {
    for e in std::fs::read_dir("/proc").ok()? {
        let e = e.ok()?;
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|b| *b == 0)
            .map(|s| String::from_utf8_lossy(s).to_string())
            .collect();
        if args.get(1).is_some_and(|a| a == role) && args.iter().any(|a| a == instance) {
            return Some(pid);
        }
    }
    None
}

/// Waits until the plant of `instance` runs (then half a second more, so the loop ticks).
pub fn wait_for_plant(instance: &str) {
    let t = Instant::now();
    while find_pid("plant", instance).is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "loop {instance} did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
}

/// Starts `stance` in the background, stdout and stderr piped.
pub fn stance_bg(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Asserts a finished command succeeded, showing its output otherwise.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "status {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Reads a JSON file.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

/// Starts `stance run SCENARIO --duration S --instance I --out DIR [extra...]` in the
/// background.
pub fn run_bg(
    scenario: &Path,
    duration_s: &str,
    instance: &str,
    out: &Path,
    extra: &[&str],
) -> Child {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--duration",
        duration_s,
        "--instance",
        instance,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    stance_bg(&args)
}
