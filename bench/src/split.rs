//! The loop split across two "hosts" on this machine, for one benchmark segment: host B
//! (`<dir>`) runs `stance run --remote-plant`, host A (`<dir>/host-a`) `stance plant`, each
//! in an iceoryx2 domain of its own (`STANCE_DOMAIN`) with its `stance tunnel` (Zenoh on
//! loopback). docs/cross-host.md.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs one split segment of `segment_s` at `rate` Hz; returns host A's directory (the
/// plant's files), host B's being `dir`.
pub fn run(
    stance: &Path,
    scenario: &Path,
    rate: f64,
    segment_s: f64,
    dir: &Path,
) -> Result<PathBuf, String> {
    use std::process::Stdio;
    let tag = format!("{}{}", std::process::id(), rate as u64);
    let (da, db, inst) = (format!("lba{tag}"), format!("lbb{tag}"), format!("lb{tag}"));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| format!("a free port: {e}"))?
        .port();
    let host_a = dir.join("host-a");
    std::fs::create_dir_all(&host_a).map_err(|e| format!("{}: {e}", host_a.display()))?;
    let spawn = |domain: &str, args: &[&str], log: &str| {
        let f = std::fs::File::create(dir.join(log)).map_err(|e| format!("{log}: {e}"))?;
        let g = f.try_clone().map_err(|e| format!("{log}: {e}"))?;
        Command::new(stance)
            .env("STANCE_DOMAIN", domain)
            .args(args)
            .stdout(Stdio::from(f))
            .stderr(Stdio::from(g))
            .spawn()
            .map_err(|e| format!("{}: {e}", stance.display()))
    };
    let ep = |verb: &str| format!("{verb}=tcp/127.0.0.1:{port}");
    let mut tb = spawn(
        &db,
        &["tunnel", "--instance", &inst, &ep("--listen")],
        "tunnel-b.log",
    )?;
    let mut ta = spawn(
        &da,
        &["tunnel", "--instance", &inst, &ep("--connect")],
        "tunnel-a.log",
    )?;
    let (sc, rate_s, dur) = (
        scenario.to_string_lossy().to_string(),
        rate.to_string(),
        segment_s.to_string(),
    );
    let out_b = dir.to_string_lossy().to_string();
    let mut run = spawn(
        &db,
        &[
            "run",
            &sc,
            "--remote-plant",
            "--instance",
            &inst,
            "--rate-hz",
            &rate_s,
            "--duration",
            &dur,
            "--out",
            &out_b,
        ],
        "run-b.log",
    )?;
    let run_sc = dir.join("scenario.toml");
    let t = std::time::Instant::now();
    while !run_sc.exists() && t.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let plant = spawn(
        &da,
        &[
            "plant",
            &run_sc.to_string_lossy(),
            "--instance",
            &inst,
            "--out",
            &host_a.to_string_lossy(),
        ],
        "plant-a.log",
    )?
    .wait_with_output();
    let run_ok = run.wait().is_ok_and(|s| s.success());
    for t in [&mut ta, &mut tb] {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(t.id() as i32, libc::SIGINT) };
        let _ = t.wait();
    }
    let log = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    if !plant.as_ref().is_ok_and(|o| o.status.success()) || !run_ok {
        return Err(format!(
            "tunnel failed for {}:\nplant: {}\nrun: {}",
            dir.display(),
            log("plant-a.log"),
            log("run-b.log")
        ));
    }
    Ok(host_a)
}
