//! A process dies mid-run: restart supervision, the plant's fallback law, the recorded gap,
//! tables recovered from their spools, a full disk, and who may open the loop's shared memory.

use crate::support;

use nalgebra::{DMatrix, DVector};
use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};
use support::*;

/// Kills the loop process `role` of `instance` with SIGKILL once the loop has ticked for
/// `after` (the plant's start as the origin).
fn kill_after(role: &str, instance: &str, after: Duration) -> i32 {
    wait_for_plant(instance);
    std::thread::sleep(after);
    let pid = find_pid(role, instance).unwrap_or_else(|| panic!("no {role} of {instance}"));
    // SAFETY: kill(2) on a process this test started (through the launcher).
    unsafe { libc::kill(pid, libc::SIGKILL) };
    pid
}

fn finish(run: std::process::Child) -> Output {
    run.wait_with_output().unwrap()
}

fn read_table(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap();
    assert!(text.ends_with('\n'), "{} ends in a torn line", p.display());
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            let r: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(r.len(), header.len(), "short row in {}", p.display());
            r
        })
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// §7 item 1: SIGKILL to the controller at ~2 s of a 6 s real-time run with `--restart`.
#[test]
fn a_killed_controller_is_restarted_from_the_live_state_and_the_gap_is_recorded() {
    let dir = tmp("restart");
    let inst = format!("restart{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let run = run_bg(
        &s,
        "6",
        &inst,
        &dir,
        &["--restart", "--restart-delay-ms", "300"],
    );
    let killed = kill_after("controller", &inst, Duration::from_secs(2));
    let out = finish(run);
    ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!(
            "controller (pid {killed}) stopped during the run: killed by signal 9 (SIGKILL)"
        )),
        "{err}"
    );
    assert!(
        err.contains("restarted the controller (restart 1 of at most 3"),
        "{err}"
    );

    let sum = json(&dir.join("summary.json"));
    let p = &sum["processes"];
    assert_eq!(p["deaths"][0]["role"], "controller", "{p}");
    assert_eq!(p["deaths"][0]["action"], "restarted", "{p}");
    assert_eq!(p["deaths"][0]["pid"], killed, "{p}");
    assert_eq!(p["controller"]["restarts"], 1, "{p}");
    // The clock was kept: every tick ran.
    assert_eq!(sum["samples"], 300);
    assert_eq!(sum["samples"], sum["expected_samples"]);
    // The gap: at least the 300 ms restart delay (15 ticks at 50 Hz) in one run of misses.
    let gap = &sum["miss_gaps"]["longest"][0];
    let (first, last) = (
        gap["first_tick"].as_u64().unwrap(),
        gap["last_tick"].as_u64().unwrap(),
    );
    assert!(gap["ticks"].as_u64().unwrap() >= 15, "{gap}");
    assert!((60..200).contains(&first), "gap starts at tick {first}");
    assert_eq!(gap["ticks"].as_u64().unwrap(), last - first + 1);
    // The killed controller's rows up to its last spool were recovered from its .partial.
    assert!(dir.join("controller.csv.partial").exists());
    assert!(dir.join("controller.r1.csv").exists());
    let rec = p["recovered_tables"].as_array().expect("recovered tables");
    assert!(
        rec.iter()
            .any(|r| r["file"] == "controller.csv.partial" && r["rows"].as_u64().unwrap() >= 50),
        "{rec:?}"
    );
    // The restarted controller answers: after the gap, (nearly) every tick has a command that
    // the plant applied, and the body is brought back (SIP from 3°).
    let (h, rows) = read_table(&dir.join("trajectory.csv"));
    let (ck, cc, cm) = (
        col(&h, "k"),
        col(&h, "command_ankle_torque_nm"),
        col(&h, "deadline_miss"),
    );
    let after: Vec<&Vec<f64>> = rows.iter().filter(|r| r[ck] as u64 > last + 5).collect();
    assert!(after.len() > 100);
    let answered = after.iter().filter(|r| r[cc].is_finite()).count();
    let on_time = after.iter().filter(|r| r[cm] == 0.0).count();
    assert!(
        answered * 100 >= after.len() * 95,
        "{answered} of {}",
        after.len()
    );
    assert!(
        on_time * 100 >= after.len() * 90,
        "{on_time} of {}",
        after.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// §7 item 1: `--on-death continue` with `[fallback] kind = "lqr"`: the plant keeps its clock
/// and applies `u_k = -K y_(k-1)`, with K the DARE gain of the fallback's weights.
#[test]
fn without_a_controller_the_plant_keeps_its_clock_on_its_lqr_fallback() {
    let dir = tmp("fallback");
    let inst = format!("fallback{}", std::process::id());
    let base = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap();
    let q = [4.0e3, 1.0e2];
    let r = [1.0e-2];
    let text = format!(
        "{base}\n[fallback]\nkind = \"lqr\"\nafter_misses = 2\n[fallback.lqr]\nstate_weights = [{}, {}]\ninput_weights = [{}]\n",
        q[0], q[1], r[0]
    );
    let s = dir.join("fallback.toml");
    std::fs::write(&s, text).unwrap();
    let run = run_bg(
        &s,
        "5",
        &inst,
        &dir.join("run"),
        &["--on-death", "continue"],
    );
    kill_after("controller", &inst, Duration::from_millis(1500));
    let out = finish(run);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the run continued on the plant's fallback"),
        "{err}"
    );
    let run_dir = dir.join("run");
    let pj = json(&run_dir.join("plant.json"));
    assert_eq!(
        pj["ticks"], 250,
        "the plant kept its clock to the end: {pj}"
    );
    assert_eq!(pj["fallback"], "lqr");
    let sum = json(&run_dir.join("summary.json"));
    assert_eq!(sum["processes"]["deaths"][0]["action"], "continued");

    // The same gain, computed here from the scenario's model.
    let sc = stance_common::Scenario::load(&s).unwrap();
    let d = sc.discrete_model(sc.dt_s);
    let (k, _) = stance_common::lq::lqr::lqr(
        &d.a,
        &d.b,
        &DMatrix::from_diagonal(&DVector::from_row_slice(&q)),
        &DMatrix::from_diagonal(&DVector::from_row_slice(&r)),
    )
    .unwrap();
    let (h, rows) = read_table(&run_dir.join("trajectory.csv"));
    let (cm, ca, y0, y1, th) = (
        col(&h, "deadline_miss"),
        col(&h, "applied_ankle_torque_nm"),
        col(&h, "meas_theta_rad"),
        col(&h, "meas_theta_rate_rad_s"),
        col(&h, "true_theta_rad"),
    );
    let mut checked = 0;
    for i in 3..rows.len() {
        // Three misses in a row: past `after_misses = 2`, the fallback sets the torque
        // (the scenario has no motor delay, so it is applied in the same tick).
        if (0..3).all(|j| rows[i - j][cm] == 1.0) {
            let want = -(k[(0, 0)] * rows[i - 1][y0] + k[(0, 1)] * rows[i - 1][y1]);
            let got = rows[i][ca];
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "tick {i}: applied {got}, -K y = {want}"
            );
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} fallback ticks");
    assert_eq!(pj["fallback_ticks"].as_u64().unwrap() as usize, checked);
    // The fallback holds the body up to the end.
    let last = rows.last().unwrap()[th].abs();
    assert!(last < 3.0f64.to_radians(), "|θ| = {last} rad at the end");
    std::fs::remove_dir_all(&dir).ok();
}

/// §7 item 6: the plant itself SIGKILLed: its rows up to the last spool are recovered from
/// `plant.csv.partial` and `trajectory.csv` ends in a whole line.
#[test]
fn a_killed_plant_loses_at_most_its_last_spool_period_and_the_trajectory_is_whole() {
    let dir = tmp("plantkill");
    let inst = format!("plantkill{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let run = run_bg(&s, "20", &inst, &dir, &[]);
    let t0 = Instant::now();
    kill_after("plant", &inst, Duration::from_millis(2500));
    let out = finish(run);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("plant (pid"), "{err}");
    assert!(err.contains("killed by signal 9 (SIGKILL)"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(15),
        "the run was not stopped"
    );
    let sum = json(&dir.join("summary.json"));
    let rec = sum["processes"]["recovered_tables"].as_array().unwrap();
    let plant = rec
        .iter()
        .find(|r| r["file"] == "plant.csv.partial")
        .expect("plant.csv.partial recovered");
    // ≥ 2 s of 50 Hz ticks minus one 0.5 s spool period.
    assert!(plant["rows"].as_u64().unwrap() >= 75, "{plant}");
    let (_, rows) = read_table(&dir.join("trajectory.csv"));
    assert_eq!(rows.len() as u64, plant["rows"].as_u64().unwrap());
    assert_eq!(sum["samples"].as_u64().unwrap(), rows.len() as u64);
    std::fs::remove_dir_all(&dir).ok();
}

/// §7 item 6: a full disk. The run directory is a 96 KiB tmpfs; the loop keeps its clock, every
/// process says which rows of which file could not be written, and what fitted is whole.
#[test]
fn a_full_disk_keeps_the_loop_running_and_every_error_names_the_rows_it_lost() {
    let dir = tmp("fulldisk");
    let mnt = dir.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let m = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=96k", "tmpfs"])
        .arg(&mnt)
        .output()
        .unwrap();
    assert!(
        m.status.success(),
        "this test mounts a tmpfs (root, as in CI): {}",
        String::from_utf8_lossy(&m.stderr)
    );
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(self.0).status();
        }
    }
    let _guard = Unmount(&mnt);
    let inst = format!("full{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let out = lockstep(&s, "60", &inst, &mnt.join("run"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    // The plant kept going to the end of the run (3000 ticks in lockstep).
    assert!(err.contains("plant: 3000 ticks"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    let re_rows = err
        .lines()
        .find(|l| l.contains("plant.csv.partial: rows 0.."))
        .unwrap_or_else(|| panic!("no plant row report in: {err}"));
    assert!(re_rows.contains("of 3000 were written"), "{re_rows}");
    // What fitted reads back as whole rows (a torn last line, cut by ENOSPC, is dropped).
    let run = mnt.join("run");
    let text = std::fs::read(run.join("plant.csv.partial")).unwrap();
    let text = String::from_utf8_lossy(&text);
    let whole = text.lines().count() - usize::from(!text.ends_with('\n'));
    let reported: usize = re_rows
        .split("rows 0..")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no row count in {re_rows}"));
    // The report is exact: the whole lines on disk are the header and the reported rows.
    assert_eq!(whole, reported + 1, "{re_rows}");
    assert!(reported > 5, "{reported} rows fitted");
    std::fs::remove_dir_all(&dir).ok();
}

/// §7 item 7: the loop's shared memory and sockets are open to its user only.
#[test]
fn the_loops_shared_memory_is_open_to_its_user_only() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let dir = tmp("perm");
    let inst = format!("perm{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let t0 = std::time::SystemTime::now() - Duration::from_secs(1);
    let run = run_bg(&s, "4", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let me = unsafe { libc::geteuid() };
    let mut files = Vec::new();
    let mut stack = vec![
        std::path::PathBuf::from("/dev/shm"),
        std::path::PathBuf::from("/tmp/iceoryx2"),
    ];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let Ok(md) = std::fs::symlink_metadata(&p) else {
                continue;
            };
            if md.is_dir() {
                stack.push(p);
            } else if (p.to_string_lossy().contains("iox2") || p.starts_with("/tmp/iceoryx2"))
                && md.modified().is_ok_and(|m| m >= t0)
            {
                files.push((p, md));
            }
        }
    }
    // The measurement, estimate and torque services, their ports and events: dozens of files.
    assert!(files.len() >= 10, "{} iceoryx2 files found", files.len());
    for (p, md) in &files {
        let mode = md.permissions().mode() & 0o777;
        // iceoryx2's one global counter (no data) is world-readable by design.
        if p.to_string_lossy().ends_with("global_mgmt") {
            continue;
        }
        assert_eq!(md.uid(), me, "{} is owned by uid {}", p.display(), md.uid());
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", p.display());
    }
    if me == 0 {
        // Root reads anything: show the effect of the mode through another user. The files are
        // the machine's (the tests beside this one run loops too, whose files come and go), so
        // the first segment still there when read is the one shown.
        use std::os::unix::process::CommandExt;
        let denied = files
            .iter()
            .filter(|(p, md)| p.starts_with("/dev/shm") && md.is_file())
            .find_map(|(p, _)| {
                let other = std::process::Command::new("cat")
                    .arg(p)
                    .uid(65534)
                    .gid(65534)
                    .output()
                    .unwrap();
                assert!(
                    !other.status.success(),
                    "uid 65534 could read {}",
                    p.display()
                );
                let err = String::from_utf8_lossy(&other.stderr).to_string();
                (!err.contains("No such file")).then_some(err)
            })
            .expect("a shared-memory segment");
        assert!(denied.contains("Permission denied"), "{denied}");
    }
    ok(&finish(run));
    std::fs::remove_dir_all(&dir).ok();
}

/// §7 item 6: Ctrl-C (SIGINT) or SIGTERM to the launcher mid-run: every process writes what
/// it recorded, the trajectory is whole, the summary says the run was interrupted.
#[test]
fn an_interrupted_run_writes_everything_recorded_up_to_then() {
    for (sig, label) in [(libc::SIGINT, "int"), (libc::SIGTERM, "term")] {
        let dir = tmp(&format!("interrupt-{label}"));
        let inst = format!("intr{label}{}", std::process::id());
        let s = scenario("sip-2-2-transient.toml");
        let run = run_bg(&s, "30", &inst, &dir, &[]);
        wait_for_plant(&inst);
        // 1.5 s of ticks, of which at least 1 s is checked below: the plant's service appears
        // before its clock starts (a CI run recorded 72 rows after a 1 s wait).
        std::thread::sleep(Duration::from_millis(1500));
        // SAFETY: kill(2) on this test's own child.
        unsafe { libc::kill(run.id() as i32, sig) };
        let out = finish(run);
        assert_eq!(out.status.code(), Some(130), "{label}: {out:?}");
        let sum = json(&dir.join("summary.json"));
        assert_eq!(sum["processes"]["interrupted"], true);
        let (_, rows) = read_table(&dir.join("trajectory.csv"));
        // ≥ 1 s of 50 Hz ticks, and all of what the plant recorded.
        assert!(rows.len() >= 50, "{label}: {} rows", rows.len());
        assert_eq!(sum["samples"].as_u64().unwrap(), rows.len() as u64);
        for f in ["plant.csv", "estimator.csv", "controller.csv"] {
            assert!(dir.join(f).exists(), "{label}: {f}");
            assert!(
                !dir.join(format!("{f}.partial")).exists(),
                "{label}: {f}.partial left"
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// `--on-death continue` with the default `hold` fallback: the plant keeps applying the last
/// torque after the controller dies, the unstable body falls, and the plant stops the run
/// there, saying so (no panic, the run directory written).
#[test]
fn holding_the_last_torque_lets_the_body_fall_and_the_plant_stops_the_run_there() {
    let dir = tmp("hold");
    let inst = format!("hold{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let run = run_bg(&s, "30", &inst, &dir, &["--on-death", "continue"]);
    kill_after("controller", &inst, Duration::from_millis(500));
    let out = finish(run);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("the body fell at tick"), "{err}");
    let pj = json(&dir.join("plant.json"));
    let fell = pj["fell_at_tick"].as_u64().expect("fell_at_tick");
    assert!(fell < 1500, "fell at tick {fell} of a 30-s run");
    assert_eq!(pj["ticks"].as_u64().unwrap(), fell);
    let (h, rows) = read_table(&dir.join("trajectory.csv"));
    assert_eq!(rows.len() as u64, fell);
    // After the death every torque is the held one.
    let (cm, ca) = (col(&h, "deadline_miss"), col(&h, "applied_ankle_torque_nm"));
    let first = rows.iter().position(|r| r[cm] == 1.0).unwrap();
    let held = rows[first][ca];
    assert!(rows[first..].iter().all(|r| r[ca] == held && r[cm] == 1.0));
    let last = rows.last().unwrap()[col(&h, "true_theta_rad")].abs();
    assert!(last > 1.0, "|θ| = {last} rad at the last tick");
    std::fs::remove_dir_all(&dir).ok();
}
