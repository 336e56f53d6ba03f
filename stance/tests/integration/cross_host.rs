//! The loop split across two "hosts" on this machine: two iceoryx2 domains (`STANCE_DOMAIN`:
//! separate service and node files, nothing shared in memory) joined only by `stance tunnel`
//! over Zenoh on loopback. Host A runs `stance plant`, host B `stance run --remote-plant`.
//! (Network namespaces with a veth pair would separate the hosts further; these tests do not
//! use them: the domains already share no iceoryx2 resource, and loopback is the link.)

use crate::support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use support::*;

/// `stance ARGS` on host `domain`, in the background, its output in `log`.
fn on_host(domain: &str, args: &[&str], log: &Path) -> Child {
    let f = std::fs::File::create(log).unwrap();
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .env("STANCE_DOMAIN", domain)
        .args(args)
        .stdout(Stdio::from(f.try_clone().unwrap()))
        .stderr(Stdio::from(f))
        .spawn()
        .unwrap()
}

/// Stops a child with SIGINT (as Ctrl-C would) and waits for it.
fn interrupt(c: &mut Child) {
    // SAFETY: a plain kill(2) on our own child's pid.
    unsafe { libc::kill(c.id() as i32, libc::SIGINT) };
    let t = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(10) {
            let _ = c.kill();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for `child` to exit within `limit`, its log shown otherwise.
fn wait_exit(child: &mut Child, limit: Duration, log: &Path) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            panic!(
                "did not end within {limit:?}:\n{}",
                std::fs::read_to_string(log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Two hosts and the tunnel between them, for one loop instance.
/// Whether the tunnel `child` (logging to `log`) opened its Zenoh session, its listener bound
/// (it says so with its peer id), rather than exiting; 20 s at most.
fn listening(child: &mut Child, log: &Path) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        if std::fs::read_to_string(log).is_ok_and(|l| l.contains("zenoh peer")) {
            return true;
        }
        if child.try_wait().ok().flatten().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

struct Split {
    dir: PathBuf,
    instance: String,
    port: u16,
    a: String,
    b: String,
    tunnel_a: Option<Child>,
    tunnel_b: Option<Child>,
}

impl Split {
    fn new(label: &str) -> Self {
        let dir = tmp(&format!("xh-{label}"));
        let id = format!("{label}{}", std::process::id());
        let mut s = Split {
            dir,
            instance: format!("xh{id}"),
            port: free_port(),
            a: format!("a{id}"),
            b: format!("b{id}"),
            tunnel_a: None,
            tunnel_b: None,
        };
        // `free_port` releases the port it found, and a port another test's connection left in
        // TIME_WAIT binds for std's listener (SO_REUSEADDR) but not for Zenoh's: tunnel B then
        // exits with "Address already in use" (seen once in a cold CI run). Try other ports.
        for _ in 0..5 {
            let mut b = s.start_tunnel_b();
            if listening(&mut b, &s.dir.join("tunnel-b.log")) {
                s.tunnel_b = Some(b);
                break;
            }
            s.port = free_port();
        }
        assert!(
            s.tunnel_b.is_some(),
            "tunnel B listened on none of 5 ports: {}",
            s.log("tunnel-b.log")
        );
        s.tunnel_a = Some(s.start_tunnel_a("tunnel-a.log"));
        s
    }

    fn start_tunnel_b(&self) -> Child {
        let listen = format!("tcp/127.0.0.1:{}", self.port);
        on_host(
            &self.b,
            &["tunnel", "--instance", &self.instance, "--listen", &listen],
            &self.dir.join("tunnel-b.log"),
        )
    }

    fn start_tunnel_a(&self, log: &str) -> Child {
        let connect = format!("tcp/127.0.0.1:{}", self.port);
        on_host(
            &self.a,
            &[
                "tunnel",
                "--instance",
                &self.instance,
                "--connect",
                &connect,
            ],
            &self.dir.join(log),
        )
    }

    /// `stance run SCENARIO --remote-plant` on host B, writing into `<dir>/b`.
    fn run_b(&self, scenario: &Path, extra: &[&str]) -> Child {
        let out = self.dir.join("b");
        let mut args = vec![
            "run",
            scenario.to_str().unwrap(),
            "--remote-plant",
            "--instance",
            &self.instance,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        on_host(&self.b, &args, &self.dir.join("run-b.log"))
    }

    /// `stance plant` on host A with B's scenario (the same file, as it must be), into
    /// `<dir>/a`.
    fn plant_a(&self, mode: &str) -> Child {
        let sc = self.dir.join("b/scenario.toml");
        let t = Instant::now();
        while !sc.exists() {
            assert!(
                t.elapsed() < Duration::from_secs(20),
                "B's run did not start"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        self.plant_a_with(&sc, &["--mode", mode])
    }

    /// `stance plant SCENARIO ...` on host A with a scenario of its own (`extra` after it).
    fn plant_a_with(&self, scenario: &Path, extra: &[&str]) -> Child {
        let out = self.dir.join("a");
        let mut args = vec![
            "plant",
            scenario.to_str().unwrap(),
            "--instance",
            &self.instance,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        on_host(&self.a, &args, &self.dir.join("plant-a.log"))
    }

    /// The SIP transient with the plant's `lqr` fallback (it balances on its own while no
    /// torque comes), written into the test's folder.
    fn lqr_fallback_scenario(&self) -> PathBuf {
        let base = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap();
        let sc = self.dir.join("lqr-fallback.toml");
        std::fs::write(
            &sc,
            format!(
                "{base}\n[fallback]\nkind = \"lqr\"\nafter_misses = 2\n[fallback.lqr]\nstate_weights = [4.0e3, 1.0e2]\ninput_weights = [1.0e-2]\n"
            ),
        )
        .unwrap();
        sc
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }
}

impl Drop for Split {
    fn drop(&mut self) {
        for t in [self.tunnel_a.as_mut(), self.tunnel_b.as_mut()]
            .into_iter()
            .flatten()
        {
            interrupt(t);
        }
    }
}

/// Rows of a CSV, every column but the timing ones (`*_ns`), as text (shortest round-trip
/// floats: equal text is equal bits).
fn values(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !header[i].ends_with("_ns"))
        .collect();
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| f[i].to_string()).collect()
        })
        .collect();
    (keep.iter().map(|&i| header[i].clone()).collect(), rows)
}

#[test]
fn lockstep_across_the_tunnel_equals_stance_simulate_bit_for_bit() {
    let _one = serial();
    let x = Split::new("ls");
    let sc = scenario("sip-2-2-transient.toml");
    let sim = x.dir.join("sim");
    ok(&stance(&[
        "simulate",
        sc.to_str().unwrap(),
        "--duration",
        "6",
        "--out",
        sim.to_str().unwrap(),
    ]));
    let mut b = x.run_b(&sc, &["--mode", "lockstep", "--duration", "6"]);
    let mut a = x.plant_a("lockstep");
    let sa = wait_exit(&mut a, Duration::from_secs(60), &x.dir.join("plant-a.log"));
    assert!(sa.success(), "plant: {}", x.log("plant-a.log"));
    let sb = wait_exit(&mut b, Duration::from_secs(30), &x.dir.join("run-b.log"));
    assert!(sb.success(), "run: {}", x.log("run-b.log"));
    // Every value of the plant (host A), the estimator and the controller (host B) equals
    // the single-process simulation's.
    for (file, host) in [
        ("plant.csv", "a"),
        ("estimator.csv", "b"),
        ("controller.csv", "b"),
    ] {
        let (h1, r1) = values(&sim.join(file));
        let (h2, r2) = values(&x.dir.join(host).join(file));
        assert_eq!(h1, h2, "{file}: columns");
        assert_eq!(r1.len(), 300, "{file}: 6 s at 50 Hz");
        assert_eq!(r1.len(), r2.len(), "{file}: rows");
        for (i, (p, q)) in r1.iter().zip(&r2).enumerate() {
            assert_eq!(p, q, "{file} row {i}");
        }
    }
    let plant = json(&x.dir.join("a/plant.json"));
    assert_eq!(plant["deadline_misses"], 0);
    assert!(x.log("plant-a.log").contains("through the tunnel"));
}

#[test]
fn a_realtime_loop_across_the_tunnel_runs_and_ends_with_the_plant() {
    let _one = serial();
    let x = Split::new("rt");
    let sc = scenario("sip-2-2-transient.toml");
    let mut b = x.run_b(&sc, &["--duration", "4"]);
    let mut a = x.plant_a("realtime");
    assert!(wait_exit(&mut a, Duration::from_secs(40), &x.dir.join("plant-a.log")).success());
    // B's run ends by itself: the plant's end event crossed the tunnel.
    let sb = wait_exit(&mut b, Duration::from_secs(20), &x.dir.join("run-b.log"));
    assert!(sb.success(), "run: {}", x.log("run-b.log"));
    let plant = json(&x.dir.join("a/plant.json"));
    assert_eq!(plant["ticks"], 200, "4 s at 50 Hz");
    // A loaded CI machine may miss a few; a loop that does not close misses them all.
    let misses = plant["deadline_misses"].as_u64().unwrap();
    assert!(misses <= 10, "{misses} of 200 ticks missed");
    let sum = json(&x.dir.join("b/summary.json"));
    let ext = &sum["processes"]["external"];
    assert_eq!(ext["role"], "plant");
    assert_eq!(ext["connected"], true);
    assert_eq!(ext["remote"]["link_outages"], Value::Array(vec![]));
    assert!(ext["remote"]["tunnel_pid"].as_u64().is_some());
    // Every measurement reached the estimator on B.
    let est = json(&x.dir.join("b/estimator.json"));
    assert_eq!(est["updates"], 200);
    // B stamps and checks times on the plant's clock, learned from its samples: here both
    // hosts share one clock, so the offset is minus the fastest measurement's latency.
    for role in ["estimator", "controller"] {
        let off = json(&x.dir.join(format!("b/{role}.json")))["plant_clock_offset_ns"]
            .as_i64()
            .unwrap();
        assert!((-20_000_000..0).contains(&off), "{role}: offset {off} ns");
    }
    // The plant's end to end (its own clock) is well inside a tick: the tunnel wakes on
    // every sample (a lost wake-up shows as a torque seen only at the deadline, 20 ms).
    let e2e = std::fs::read_to_string(x.dir.join("a/plant.end_to_end.hgrm")).unwrap();
    let p90_us: f64 = e2e
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some("0.900000000000"))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(p90_us < 10_000.0, "end to end p90 {p90_us} us");
}

#[test]
fn a_killed_tunnel_is_an_outage_on_the_fallback_and_the_loop_resumes_on_its_restart() {
    let _one = serial();
    let mut x = Split::new("kill");
    // The plant balances on its own LQR fallback while the link is down (docs/scenarios.md).
    let sc = x.lqr_fallback_scenario();
    let mut b = x.run_b(&sc, &["--duration", "10"]);
    let mut a = x.plant_a("realtime");
    // Until the plant ticks.
    let t = Instant::now();
    while !x.log("plant-a.log").contains("through the tunnel") {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "{}",
            x.log("plant-a.log")
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(2));
    // Host A's tunnel dies (SIGKILL: no goodbye), and comes back 2 s later.
    x.tunnel_a.as_mut().unwrap().kill().unwrap();
    x.tunnel_a.as_mut().unwrap().wait().unwrap();
    std::thread::sleep(Duration::from_secs(2));
    x.tunnel_a = Some(x.start_tunnel_a("tunnel-a2.log"));
    assert!(wait_exit(&mut a, Duration::from_secs(40), &x.dir.join("plant-a.log")).success());
    let sb = wait_exit(&mut b, Duration::from_secs(20), &x.dir.join("run-b.log"));
    assert!(sb.success(), "run: {}", x.log("run-b.log"));
    let plant = json(&x.dir.join("a/plant.json"));
    assert_eq!(
        plant["ticks"], 500,
        "the plant kept its clock: 10 s at 50 Hz"
    );
    // ~2 s without torques, on the fallback.
    let fb = plant["fallback_ticks"].as_u64().unwrap();
    assert!(fb >= 75, "{fb} fallback ticks");
    assert!(plant["deadline_misses"].as_u64().unwrap() >= 75);
    // ...and the loop closed again: the last 2 s answered in time.
    let (h, rows) = values(&x.dir.join("a/plant.csv"));
    let miss = h.iter().position(|c| c == "deadline_miss").unwrap();
    let late: usize = rows[400..].iter().filter(|r| r[miss] != "0").count();
    assert!(late <= 5, "{late} misses in the last 2 s");
    // B's run directory says when the link was down.
    let sum = json(&x.dir.join("b/summary.json"));
    let outages = sum["processes"]["external"]["remote"]["link_outages"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(outages.len(), 1, "{outages:?}");
    let (down, up) = (
        outages[0]["down_at_s"].as_f64().unwrap(),
        outages[0]["up_at_s"].as_f64().unwrap(),
    );
    assert!(
        (1.5..4.5).contains(&(up - down)),
        "down {down:.2} s, up {up:.2} s"
    );
    assert!(x.log("run-b.log").contains("the link to the plant is down"));
}

#[test]
fn a_bad_domain_is_refused_naming_the_variable_and_the_value() {
    let sc = scenario("sip-2-2-transient.toml");
    let model: Vec<&str> = vec!["model", sc.to_str().unwrap()];
    let tunnel: Vec<&str> = vec!["tunnel", "--instance", "x", "--listen", "tcp/127.0.0.1:1"];
    for cmd in [model, tunnel] {
        let out = Command::new(env!("CARGO_BIN_EXE_stance"))
            .env("STANCE_DOMAIN", "no/slashes")
            .args(&cmd)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{cmd:?}: {err}");
        assert!(
            err.contains("STANCE_DOMAIN=\"no/slashes\"") && err.contains("expected"),
            "{cmd:?}: {err}"
        );
    }
}

/// B's run is shorter than the plant's (`--duration 4` on B only; the plant runs 8 s): B stops
/// first, cleanly (exit 0, its run directory written, no process reported unclean), and the
/// plant, left without torques, keeps its clock on its fallback and says that B has gone.
#[test]
fn a_remote_run_that_stops_before_its_plant_ends_cleanly_and_the_plant_says_so() {
    let _one = serial();
    let x = Split::new("bfirst");
    let sc = x.lqr_fallback_scenario();
    // The plant's own copy says 8 s (`stance plant` takes its length from its scenario).
    let plant_sc = x.dir.join("plant-8s.toml");
    let text = std::fs::read_to_string(&sc).unwrap();
    assert!(text.contains("duration_s = 20.0"));
    std::fs::write(
        &plant_sc,
        text.replace("duration_s = 20.0", "duration_s = 8.0"),
    )
    .unwrap();
    let mut b = x.run_b(&sc, &["--duration", "4"]);
    std::thread::sleep(Duration::from_millis(500));
    let mut a = x.plant_a_with(&plant_sc, &[]);
    let sb = wait_exit(&mut b, Duration::from_secs(40), &x.dir.join("run-b.log"));
    let log_b = x.log("run-b.log");
    assert!(sb.success(), "B: {sb:?}: {log_b}");
    assert!(!log_b.contains("did not stop cleanly"), "{log_b}");
    let s = json(&x.dir.join("b/summary.json"));
    for role in ["estimator", "controller"] {
        assert_eq!(
            s["processes"][role]["success"], true,
            "{role}: {}",
            s["processes"]
        );
    }
    let sa = wait_exit(&mut a, Duration::from_secs(40), &x.dir.join("plant-a.log"));
    let log_a = x.log("plant-a.log");
    assert!(sa.success(), "A: {sa:?}: {log_a}");
    let plant = json(&x.dir.join("a/plant.json"));
    assert_eq!(
        plant["ticks"], 400,
        "the plant kept its clock: 8 s at 50 Hz"
    );
    assert!(plant["fallback_ticks"].as_u64().unwrap() >= 150, "{plant}");
    assert!(
        log_a.contains("the estimator and controller have gone"),
        "the plant says B has gone: {log_a}"
    );
    eprintln!("B: {log_b}\nA: {log_a}");
}

/// The C plant of the library (examples/c/plant.c) on host A, across the tunnel from
/// `stance run --remote-plant` on B: the library's wait for peers waits for the tunnel's link
/// state (not merely its ports), so the plant's clock starts once the far side is there and
/// its ticks are answered.
#[test]
fn the_c_library_plant_runs_across_the_tunnel() {
    let _one = serial();
    let x = Split::new("cplant");
    let exe = c_plant();
    let mut b = x.run_b(&scenario("sip-2-2-transient.toml"), &["--duration", "4"]);
    let sc = x.dir.join("b/scenario.toml");
    let t = Instant::now();
    while !sc.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "B's run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    let out_a = x.dir.join("a");
    std::fs::create_dir_all(&out_a).unwrap();
    let plant = Command::new(exe)
        .env("STANCE_DOMAIN", &x.a)
        .arg(&sc)
        .args(["--instance", &x.instance, "--out"])
        .arg(&out_a)
        .output()
        .unwrap();
    ok(&plant);
    let sb = wait_exit(&mut b, Duration::from_secs(30), &x.dir.join("run-b.log"));
    assert!(sb.success(), "B: {}", x.log("run-b.log"));
    let p = json(&out_a.join("external_plant.json"));
    assert_eq!(p["ticks"], 200, "{p}");
    // Answered ticks: all but tick 0 and those the host or the link lost (a few at most).
    let answered = p["answered"].as_u64().unwrap();
    assert!(
        answered >= 190,
        "{answered} of 199 answerable ticks answered: {p}"
    );
    assert!(p["max_abs_theta_rad"].as_f64().unwrap() < 0.06, "{p}");
}
