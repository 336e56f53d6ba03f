//! Helpers shared by the integration tests that run the `stance` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// One real-time loop at a time within a test binary (its tests run in parallel): two loops, or
/// a loop beside a lockstep run, on two cores would measure the harness, not the loop. Hold the
/// guard for the test's length.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A shipped scenario (or the scenarios folder for `""`).
pub fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// A fresh temporary directory for one test. A label names one directory of the test binary's
/// run: the tests of `tests/integration` share a binary (and a process id) and run two at a
/// time, so a label taken twice is two tests writing one directory, refused here.
pub fn tmp(label: &str) -> PathBuf {
    static TAKEN: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut taken = TAKEN.lock().unwrap_or_else(|e| e.into_inner());
    assert!(
        !taken.iter().any(|t| t == label),
        "tmp({label:?}) is taken by another test of this binary: give each test its own label"
    );
    taken.push(label.to_string());
    drop(taken);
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

/// `stance run SCENARIO --external ROLE --instance INSTANCE --out DIR [extra...]` in the
/// background.
pub fn external_run(
    scenario: &Path,
    role: &str,
    instance: &str,
    dir: &Path,
    extra: &[&str],
) -> Child {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--external",
        role,
        "--instance",
        instance,
        "--out",
        dir.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    stance_bg(&args)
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

/// `stance run SCENARIO --mode lockstep --duration S --instance I --out DIR`, to completion.
pub fn lockstep(scenario: &Path, duration_s: &str, instance: &str, out: &Path) -> Output {
    stance(&[
        "run",
        scenario.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration",
        duration_s,
        "--instance",
        instance,
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The repository's root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The venv's python with `iceoryx2==0.10.0` and the `extra` packages (PyPI names, each
/// importable as the module of the same name): `$STANCE_PYTHON`, or `target/py-venv`, created
/// and completed here on first use when `.ci/run` has not done it.
pub fn python_with(extra: &[&str]) -> &'static Path {
    static PY: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    static INSTALL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let py = PY.get_or_init(|| {
        if let Ok(p) = std::env::var("STANCE_PYTHON") {
            return PathBuf::from(p);
        }
        let venv = repo_root().join("target/py-venv");
        let py = venv.join("bin/python");
        if !py.exists() {
            let s = Command::new("python3")
                .arg("-m")
                .arg("venv")
                .arg(&venv)
                .status()
                .expect("python3");
            assert!(s.success(), "python3 -m venv failed");
        }
        py
    });
    let _one = INSTALL.lock().unwrap_or_else(|e| e.into_inner());
    let imports = |module: &str| {
        Command::new(py)
            .args(["-c", &format!("import {module}")])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    for (module, package) in
        std::iter::once(("iceoryx2", "iceoryx2==0.10.0")).chain(extra.iter().map(|p| (*p, *p)))
    {
        if !imports(module) {
            let s = Command::new(py)
                .args(["-m", "pip", "install", "-q", package])
                .status()
                .expect("pip");
            assert!(s.success(), "pip install {package} failed");
        }
    }
    py
}

/// Ticks of a real-time run at `period_ns` the host took: the run's sentinel (a timer thread
/// beside the loop, `sentinel.stalls.csv`) records every wake-up later than a quarter period;
/// a stall of lateness L blocks about L / period + 1 ticks, which no protocol can answer (this
/// VM's host stalls for up to 64 ms: docs/realtime.md). Only those are excused by the tests
/// of external programs.
pub fn host_stall_ticks(dir: &Path, period_ns: u64) -> (u64, String) {
    let stalls = std::fs::read_to_string(dir.join("sentinel.stalls.csv")).unwrap_or_default();
    let ticks = stalls
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(1)?.parse::<u64>().ok())
        .map(|late_ns| late_ns / period_ns + 1)
        .sum();
    (ticks, stalls)
}

/// The C library as this test's build made it (`stance-peer` is a dev-dependency: cargo
/// builds its `staticlib` and `cdylib` beside the test binary).
pub fn library(ext: &str) -> PathBuf {
    let deps = std::env::current_exe()
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    let lib = deps.join(format!("libstance_peer.{ext}"));
    assert!(lib.exists(), "{} was not built", lib.display());
    lib
}

/// `cc` the example with the README's build line, once per test binary.
pub fn c_plant() -> &'static Path {
    static EXE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    EXE.get_or_init(|| {
        let dir = tmp("c-plant-build");
        let exe = dir.join("plant");
        let root = repo_root();
        let out = Command::new("cc")
            .args(["-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-o"])
            .arg(&exe)
            .arg(root.join("examples/c/plant.c"))
            .arg("-I")
            .arg(root.join("peer/include"))
            .arg(library("a"))
            .args(["-lpthread", "-ldl", "-lm"])
            .output()
            .expect("a C compiler (cc): .ci/run installs one");
        ok(&out);
        exe
    })
}

/// A free TCP port on loopback (bound, then released for a daemon to listen on).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `examples/fmu/build.sh DIR`: the example FMUs (`sip.fmu`, `ankle_hip.fmu`) into `dir`.
pub fn build_example_fmus(dir: &Path) {
    let out = Command::new("sh")
        .arg(repo_root().join("examples/fmu/build.sh"))
        .arg(dir)
        .output()
        .unwrap();
    ok(&out);
}
