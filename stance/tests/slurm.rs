//! `stance fit DIR --slurm` on a real Slurm: Debian's slurm-wlm and munge, started here as a
//! one-node cluster (slurmctld and slurmd on localhost, 2 CPUs, the configuration written into
//! a temporary directory, munged on a socket of its own). A 6-trial array in 3 tasks gives the
//! local run's table byte for byte; a task cancelled with `scancel` is named as missing with
//! its log, and `--resubmit-failed` completes the table.
//!
//! The daemons need root and the packages (`.ci/run` installs them). Where the machine refuses
//! a step (not root, a daemon that does not start, a node that never comes up) the test says
//! which and passes without checking; missing packages are a failure when
//! `STANCE_REQUIRE_SLURM=1` (set by `.ci/run`, which installs them).
#![allow(missing_docs)]

mod support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use support::*;

/// The trials of the test: subject 1's twelve's first six (two per task).
const TRIALS: &str = "BDS00001,BDS00002,BDS00003,BDS00004,BDS00005,BDS00006";
/// Few evaluations: the test checks the tables' equality, not the fits' quality.
const EVALS: &str = "150";

/// A one-node Slurm cluster of this test's own.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<Child>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // SIGTERM first: the daemons stop their own helpers (slurmscriptd, slurmstepd).
        for d in &mut self.daemons {
            // SAFETY: a signal to a daemon this test started.
            unsafe { libc::kill(d.id() as i32, libc::SIGTERM) };
        }
        for d in &mut self.daemons {
            let t0 = Instant::now();
            while d.try_wait().ok().flatten().is_none() && t0.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(100));
            }
            let _ = d.kill();
            let _ = d.wait();
        }
        if let Ok(pid) = std::fs::read_to_string(self.dir.join("munged.pid"))
            && let Ok(pid) = pid.trim().parse::<i32>()
        {
            // SAFETY: a signal to the munged this test started.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
    }
}

fn which(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .chain(["/usr/sbin".into(), "/sbin".into()])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

fn hostname() -> String {
    let o = Command::new("hostname").arg("-s").output().unwrap();
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

impl Cluster {
    /// Starts munged, slurmctld and slurmd; `Err` names the step that was refused.
    fn start() -> Result<Cluster, String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("not root: slurmctld, slurmd and munged run as root here".into());
        }
        let mut bins = Vec::new();
        for b in [
            "munged",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scancel",
            "sinfo",
        ] {
            let Some(p) = which(b) else {
                let why = format!("`{b}` is not installed (apt-get install slurm-wlm munge)");
                assert!(
                    std::env::var("STANCE_REQUIRE_SLURM").as_deref() != Ok("1"),
                    "STANCE_REQUIRE_SLURM=1: {why}"
                );
                return Err(why);
            };
            bins.push(p);
        }
        let dir = tmp("slurm-cluster");
        for d in ["state", "spool", "munge"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let key = dir.join("munge/munge.key");
        // A key of the test's own: 1024 random bytes, readable by root alone.
        let mut k = vec![0u8; 1024];
        let mut f = std::fs::File::open("/dev/urandom").map_err(|e| e.to_string())?;
        std::io::Read::read_exact(&mut f, &mut k).map_err(|e| e.to_string())?;
        std::fs::write(&key, &k).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();
        std::fs::set_permissions(dir.join("munge"), std::fs::Permissions::from_mode(0o700))
            .unwrap();
        let socket = dir.join("munge/munge.socket");
        let munged = Command::new(&bins[0])
            .arg("--force")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--pid-file={}", dir.join("munged.pid").display()))
            .arg(format!("--log-file={}", dir.join("munged.log").display()))
            .arg(format!(
                "--seed-file={}",
                dir.join("munge/munge.seed").display()
            ))
            .output()
            .map_err(|e| format!("munged: {e}"))?;
        if !munged.status.success() {
            return Err(format!(
                "munged refused to start: {}{}",
                String::from_utf8_lossy(&munged.stderr),
                std::fs::read_to_string(dir.join("munged.log")).unwrap_or_default()
            ));
        }
        let host = hostname();
        let (ctld, slurmd) = (free_port(), free_port());
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=stance-test\n\
                 SlurmctldHost={host}(127.0.0.1)\n\
                 SlurmctldPort={ctld}\n\
                 SlurmdPort={slurmd}\n\
                 SlurmUser=root\n\
                 SlurmdUser=root\n\
                 AuthType=auth/munge\n\
                 AuthInfo=socket={socket}\n\
                 StateSaveLocation={state}\n\
                 SlurmdSpoolDir={spool}\n\
                 SlurmctldPidFile={dir}/slurmctld.pid\n\
                 SlurmdPidFile={dir}/slurmd.pid\n\
                 SlurmctldLogFile={dir}/slurmctld.log\n\
                 SlurmdLogFile={dir}/slurmd.log\n\
                 ProctrackType=proctrack/linuxproc\n\
                 TaskPlugin=task/none\n\
                 SelectType=select/cons_tres\n\
                 SelectTypeParameters=CR_CPU\n\
                 JobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\n\
                 JobCompType=jobcomp/none\n\
                 MpiDefault=none\n\
                 ReturnToService=2\n\
                 SchedulerType=sched/backfill\n\
                 MailProg=/bin/true\n\
                 NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN\n\
                 PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                socket = socket.display(),
                state = dir.join("state").display(),
                spool = dir.join("spool").display(),
                dir = dir.display(),
            ),
        )
        .unwrap();
        let daemon = |bin: &Path, extra: &[&str]| {
            Command::new(bin)
                .arg("-D")
                .arg("-f")
                .arg(&conf)
                .args(extra)
                .env("SLURM_CONF", &conf)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
        };
        let mut cluster = Cluster {
            dir: dir.clone(),
            conf: conf.clone(),
            daemons: Vec::new(),
        };
        cluster
            .daemons
            .push(daemon(&bins[1], &["-i"]).map_err(|e| format!("slurmctld: {e}"))?);
        cluster
            .daemons
            .push(daemon(&bins[2], &[]).map_err(|e| format!("slurmd: {e}"))?);
        let t0 = Instant::now();
        loop {
            let o = cluster
                .cmd("sinfo")
                .args(["-h", "-o", "%t"])
                .output()
                .unwrap();
            let state = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if state == "idle" {
                break;
            }
            if t0.elapsed() > Duration::from_secs(60) {
                return Err(format!(
                    "the node did not become idle in 60 s (sinfo: `{state}` {}); slurmctld.log:\n{}\nslurmd.log:\n{}",
                    String::from_utf8_lossy(&o.stderr),
                    std::fs::read_to_string(dir.join("slurmctld.log")).unwrap_or_default(),
                    std::fs::read_to_string(dir.join("slurmd.log")).unwrap_or_default()
                ));
            }
            std::thread::sleep(Duration::from_millis(500));
        }
        Ok(cluster)
    }

    /// A Slurm command (or stance) with this cluster's configuration, from the repository's
    /// root.
    fn cmd(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf).current_dir(repo_root());
        c
    }

    fn stance(&self, args: &[&str]) -> Output {
        self.cmd(env!("CARGO_BIN_EXE_stance"))
            .args(args)
            .output()
            .unwrap()
    }

    /// Waits until job `job` has left the queue (bounded).
    fn wait(&self, job: &str) {
        let t0 = Instant::now();
        loop {
            let o = self.cmd("squeue").args(["-h", "-j", job]).output().unwrap();
            if String::from_utf8_lossy(&o.stdout).trim().is_empty() {
                return;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(600),
                "job {job} still queued after 600 s: {}\nslurmctld.log:\n{}",
                String::from_utf8_lossy(&o.stdout),
                std::fs::read_to_string(self.dir.join("slurmctld.log")).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

/// The job id `stance fit --slurm --submit` or `--resubmit-failed` printed.
fn job_id(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout);
    text.split_whitespace()
        .skip_while(|w| *w != "job")
        .nth(1)
        .unwrap_or_else(|| panic!("no job id in: {text}"))
        .trim_end_matches(|c: char| !c.is_ascii_digit())
        .to_string()
}

fn submit(cluster: &Cluster, out: &Path) -> String {
    let o = cluster.stance(&[
        "fit",
        "data/population",
        "--trials",
        TRIALS,
        "--max-evaluations",
        EVALS,
        "--out",
        out.to_str().unwrap(),
        "--slurm",
        "--chunk",
        "2",
        "--cpus-per-task",
        "1",
        "--submit",
    ]);
    ok(&o);
    job_id(&o)
}

#[test]
fn a_slurm_array_fits_the_population_table_of_a_local_run() {
    let cluster = match Cluster::start() {
        Ok(c) => c,
        Err(why) => {
            eprintln!("SKIPPED: the one-node Slurm cluster could not start: {why}");
            return;
        }
    };
    let local = tmp("slurm-local");
    ok(&cluster.stance(&[
        "fit",
        "data/population",
        "--trials",
        TRIALS,
        "--max-evaluations",
        EVALS,
        "--jobs",
        "2",
        "--out",
        local.to_str().unwrap(),
    ]));
    // The whole array: 3 tasks of 2 trials, two at a time on the node's 2 CPUs.
    let whole = tmp("slurm-whole");
    let job = submit(&cluster, &whole);
    let t0 = Instant::now();
    cluster.wait(&job);
    eprintln!(
        "job {job}: 3 tasks of 2 trials done in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    ok(&cluster.stance(&["fit", "--collect", whole.to_str().unwrap()]));
    for f in ["population.json", "population.csv", "POPULATION.md"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(local.join(f)).unwrap(),
            "{f}: the Slurm run's differs from the local run's"
        );
    }
    // Task 2 cancelled while it waits for a CPU: named as missing with its log; resubmitted,
    // the table is complete and the local run's.
    let cut = tmp("slurm-cancel");
    let job = submit(&cluster, &cut);
    let o = cluster
        .cmd("scancel")
        .arg(format!("{job}_2"))
        .output()
        .unwrap();
    ok(&o);
    cluster.wait(&job);
    let o = cluster.stance(&["fit", "--collect", cut.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    for t in ["BDS00005", "BDS00006"] {
        assert!(err.contains(&format!("{t} (Slurm task 2, log ")), "{err}");
    }
    assert!(err.contains(&format!("{job}_2.out")), "{err}");
    assert!(err.contains("2 of 6 trials have no fit"), "{err}");
    let o = cluster.stance(&[
        "fit",
        "--collect",
        cut.to_str().unwrap(),
        "--resubmit-failed",
    ]);
    ok(&o);
    let again = job_id(&o);
    assert_ne!(again, job);
    eprintln!("job {job}: task 2 cancelled; resubmitted as job {again}");
    cluster.wait(&again);
    ok(&cluster.stance(&["fit", "--collect", cut.to_str().unwrap()]));
    assert!(
        std::fs::read(cut.join("population.json")).unwrap()
            == std::fs::read(local.join("population.json")).unwrap(),
        "the resubmitted run's table differs from the local run's"
    );
    for d in [&local, &whole, &cut] {
        std::fs::remove_dir_all(d).ok();
    }
}
