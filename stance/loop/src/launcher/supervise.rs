//! Supervision of the loop's processes: a dying plant ends the run; a dying estimator or
//! controller stops the loop, is left to the plant's fallback, or is restarted, as
//! `--on-death` says. Every death is recorded (`processes.deaths` in `summary.json`).

use super::children::{Spawner, describe, reap, terminate};
use super::external::{self, EXTERNAL_TIMEOUT};
use crate::core::{Failure, Role, rundir};
use serde_json::{Value, json};
use stance_common::scenario::FallbackKind;
use stance_common::signals::stop_requested;
use stance_common::wire::services::{self, NodeHandle};
use std::path::Path;
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// What `stance run` does when the estimator or controller dies mid-run (the plant owns the
/// clock and the trajectory: its death always ends the run).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnDeath {
    /// Stop the loop and write the run directory.
    Stop,
    /// Keep the plant running to the end on its `[fallback]` law.
    Continue,
    /// Start a new process of that role, which resumes from the live measurements.
    Restart,
}

/// The supervision policy.
#[derive(Clone, Copy, Debug)]
pub struct Supervision {
    /// What to do on a death.
    pub on_death: OnDeath,
    /// Restarts allowed per role and run.
    pub max_restarts: u32,
    /// Delay between a death and its restart.
    pub restart_delay: Duration,
}

impl Default for Supervision {
    fn default() -> Self {
        Supervision {
            on_death: OnDeath::Stop,
            max_restarts: 3,
            restart_delay: Duration::from_millis(200),
        }
    }
}

/// How a run ended.
#[derive(Debug, Default)]
pub struct Ending {
    /// What stopped the run, if not its end.
    pub failure: Option<String>,
    /// A death the run continued past (`--on-death continue`): the run still fails.
    pub unrecovered: Option<String>,
    /// SIGINT / SIGTERM.
    pub interrupted: bool,
}

/// One supervised process.
struct Proc {
    role: Role,
    child: Child,
    exit: Option<ExitStatus>,
    incarnation: u32,
}

/// The watched external program (`--external ROLE`).
pub struct ExternalWatch {
    role: Role,
    /// Keeps the channel's node alive.
    _node: NodeHandle,
    channel: external::Channel,
    seen: bool,
    died: Option<Value>,
    /// A plant on another host, through a tunnel (`--remote-plant`).
    remote: Option<external::Remote>,
    /// An external plant's end event.
    end: Option<external::EndWatch>,
}

impl ExternalWatch {
    /// `processes.external` of `summary.json`: the role, whether it connected, and for a
    /// remote plant the link's outages.
    pub fn to_json(&self) -> Value {
        let mut v = json!({"role": self.role.as_str(), "connected": self.seen, "died": self.died});
        if let Some(r) = &self.remote {
            v["remote"] = r.to_json();
        }
        v
    }

    /// Watches for a plant on another host, reached through a tunnel on `instance`.
    pub fn remote_plant(instance: &str) -> Result<Self, Failure> {
        eprintln!(
            "stance: waiting for a plant on another host, through the tunnel on instance `{instance}` (`stance tunnel --instance {instance}` on both hosts; up to {} s; see docs/cross-host.md)",
            EXTERNAL_TIMEOUT.as_secs()
        );
        let node = services::node("launcher", instance)?;
        let channel = external::Channel::open(&node, instance, Role::Plant)?;
        let remote = external::Remote::new(&node, instance)?;
        Ok(ExternalWatch {
            role: Role::Plant,
            _node: node,
            channel,
            seen: false,
            died: None,
            remote: Some(remote),
            end: None,
        })
    }

    /// Watches for an external `role` on `instance`, saying so.
    pub fn new(role: Role, instance: &str) -> Result<Self, Failure> {
        eprintln!(
            "stance: waiting for an external {role} on instance `{instance}` (stance/{instance}/{}; up to {} s; see docs/protocol.md)",
            role.publishes().as_str(),
            EXTERNAL_TIMEOUT.as_secs()
        );
        let node = services::node("launcher", instance)?;
        // Dead nodes on the channel now are left from an earlier run (an external program
        // killed then): removed, so they are not taken for this run's.
        let channel = external::Channel::open(&node, instance, role)?;
        let end = (role == Role::Plant)
            .then(|| external::EndWatch::new(&node, instance))
            .transpose()?;
        let (_, stale) = channel.watch(&[]);
        if !stale.is_empty() {
            eprintln!(
                "stance: removed the stale iceoryx2 resources of {} dead node(s) on stance/{instance}/{}",
                stale.len(),
                role.publishes().as_str()
            );
        }
        Ok(ExternalWatch {
            role,
            _node: node,
            channel,
            seen: false,
            died: None,
            remote: None,
            end,
        })
    }
}

/// The running loop.
pub struct Supervisor<'a> {
    spawner: &'a Spawner,
    policy: Supervision,
    procs: Vec<Proc>,
    /// Every process started in this run (restarts included): a dead iceoryx2 node of one of
    /// these is a death the launcher reaps itself, never the external program's.
    pids: Vec<u32>,
    deaths: Vec<Value>,
    t_start: Instant,
}

/// How often the external program's channel is looked at.
pub const EXTERNAL_POLL: Duration = Duration::from_millis(100);

impl<'a> Supervisor<'a> {
    /// Starts estimator, controller and plant (but not the `external` role), in that order:
    /// the plant starts the clock once the other two are up.
    pub fn start(
        spawner: &'a Spawner,
        external: Option<Role>,
        policy: Supervision,
    ) -> Result<Self, Failure> {
        let mut procs: Vec<Proc> = Vec::new();
        for role in [Role::Estimator, Role::Controller, Role::Plant] {
            if Some(role) == external {
                continue;
            }
            match spawner.spawn(role, 0) {
                Ok(child) => procs.push(Proc {
                    role,
                    child,
                    exit: None,
                    incarnation: 0,
                }),
                Err(e) => {
                    procs.iter_mut().for_each(|p| terminate(&mut p.child));
                    return Err(e);
                }
            }
        }
        let pids = procs.iter().map(|p| p.child.id()).collect();
        Ok(Supervisor {
            spawner,
            policy,
            procs,
            pids,
            deaths: Vec::new(),
            t_start: Instant::now(),
        })
    }

    /// Seconds since the processes were started.
    pub fn elapsed_s(&self) -> f64 {
        self.t_start.elapsed().as_secs_f64()
    }

    /// Watches the processes (every 20 ms) until the plant ends, a failure, or a stop request.
    pub fn watch(
        &mut self,
        fallback: FallbackKind,
        mut external: Option<&mut ExternalWatch>,
    ) -> Result<Ending, Failure> {
        let mut ending = Ending::default();
        let mut next_poll = Instant::now();
        loop {
            for i in 0..self.procs.len() {
                if self.procs[i].exit.is_some() {
                    continue;
                }
                let Ok(Some(s)) = self.procs[i].child.try_wait() else {
                    continue;
                };
                self.procs[i].exit = Some(s);
                self.on_exit(i, s, fallback, &mut ending);
            }
            if let Some(x) = external.as_deref_mut()
                && Instant::now() >= next_poll
            {
                next_poll = Instant::now() + EXTERNAL_POLL;
                if self.poll_external(x, &mut ending)? {
                    break;
                }
            }
            let plant_done = self
                .procs
                .iter()
                .any(|p| p.role == Role::Plant && p.exit.is_some());
            // Around a plant not ours (external, remote): the run is over when ours have
            // answered its last tick and ended, whatever the plant still does.
            let ours_done = !self.procs.iter().any(|p| p.role == Role::Plant)
                && self
                    .procs
                    .iter()
                    .all(|p| p.exit.is_some_and(|s| s.success()));
            if plant_done || ours_done || ending.failure.is_some() {
                break;
            }
            if stop_requested() {
                ending.interrupted = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(ending)
    }

    /// Whether the role's process says it stopped at the scenario's last tick (its JSON).
    fn ended_at_last_tick(&self, role: Role, incarnation: u32) -> bool {
        let path = self
            .spawner
            .dir
            .join(format!("{}.json", role.file_stem(incarnation)));
        std::fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .is_some_and(|v| v["ended_at_last_tick"] == true)
    }

    /// `true` when the external program has ended the run: an external plant, once seen, has
    /// gone (the end of its run), or the external program died (a failure).
    fn poll_external(&self, x: &mut ExternalWatch, ending: &mut Ending) -> Result<bool, Failure> {
        if x.remote.is_some() {
            return Ok(self.poll_remote(x, ending));
        }
        let (n, dead) = x.channel.watch(&self.pids);
        if let Some(d) = dead.first() {
            ending.failure.get_or_insert(format!(
                "the external {} died at {:.2} s: its iceoryx2 node `{}` (pid {}) is dead (killed, or crashed without closing its ports)",
                x.role,
                self.elapsed_s(),
                d.name,
                d.pid
            ));
            x.died = Some(json!({"name": d.name, "pid": d.pid, "at_s": self.elapsed_s()}));
            return Ok(true);
        }
        // A plant that said its run is over was there, however briefly.
        let ended = x.end.as_ref().is_some_and(|e| e.ended());
        if n > 0 && !x.seen {
            // The loop's processes take samples only from a peer named for the role: say at
            // once when the program is not, rather than let every sample be refused.
            let names = x.channel.publisher_nodes();
            let channel = x.role.publishes();
            let instance = &self.spawner.instance;
            if !names.is_empty()
                && !names
                    .iter()
                    .any(|n| services::may_publish(n, channel, instance))
            {
                ending.failure.get_or_insert(format!(
                    "the external {}'s iceoryx2 node is named {names:?}: the loop takes samples on stance/{instance}/{} only from a node named `<program>-{}-{instance}` (the C library's is `peer-{}-{instance}`; docs/protocol.md, \"Who may publish\")",
                    x.role,
                    channel.as_str(),
                    x.role,
                    x.role
                ));
                return Ok(true);
            }
        }
        if (n > 0 || ended) && !x.seen {
            x.seen = true;
            eprintln!("stance: the external {} is connected", x.role);
        }
        if x.role == Role::Plant && x.seen && (n == 0 || ended) {
            return Ok(true);
        }
        if !x.seen && self.t_start.elapsed() > EXTERNAL_TIMEOUT {
            ending.failure.get_or_insert(format!(
                "no external {} appeared on instance `{}` within {} s",
                x.role,
                self.spawner.instance,
                EXTERNAL_TIMEOUT.as_secs()
            ));
        }
        Ok(false)
    }

    /// [`Self::poll_external`] for a plant on another host: connected and up while the local
    /// tunnel carries the plant's channels; ended by the plant's end event; a link down is
    /// recorded (the plant keeps its clock on its fallback meanwhile) and waited out for up to
    /// [`EXTERNAL_TIMEOUT`].
    fn poll_remote(&self, x: &mut ExternalWatch, ending: &mut Ending) -> bool {
        // A dead tunnel here (killed) leaves its ports: removed, so its successor's bind.
        let _ = x.channel.watch(&self.pids);
        let Some(r) = x.remote.as_mut() else {
            return false;
        };
        let t = self.elapsed_s();
        let seen = x.seen;
        match r.poll(t, seen) {
            external::RemoteEvent::None => {}
            external::RemoteEvent::Connected(pid) => {
                x.seen = true;
                eprintln!(
                    "stance: the plant on the other host is connected (through the tunnel, pid {pid})"
                );
            }
            external::RemoteEvent::Down(why) => eprintln!(
                "\nstance: the link to the plant is down at {t:.2} s ({why}); the plant keeps its clock on its fallback"
            ),
            external::RemoteEvent::Up => {
                eprintln!("\nstance: the link to the plant is up again at {t:.2} s")
            }
            external::RemoteEvent::Ended => return true,
        }
        if !x.seen && self.t_start.elapsed() > EXTERNAL_TIMEOUT {
            ending.failure.get_or_insert(format!(
                "no plant reached through a tunnel on instance `{}` within {} s ({})",
                self.spawner.instance,
                EXTERNAL_TIMEOUT.as_secs(),
                r.describe()
            ));
        }
        if let Some(down_s) = r.down_for(t)
            && down_s > EXTERNAL_TIMEOUT.as_secs_f64()
        {
            ending.failure.get_or_insert(format!(
                "the link to the plant has been down for {down_s:.0} s ({})",
                r.describe()
            ));
        }
        false
    }

    /// A process has exited with `s` during the run.
    fn on_exit(&mut self, i: usize, s: ExitStatus, fallback: FallbackKind, ending: &mut Ending) {
        let (role, pid, incarnation) = {
            let p = &self.procs[i];
            (p.role, p.child.id(), p.incarnation)
        };
        let what = format!(
            "{role} (pid {pid}) stopped during the run: {}",
            describe(&s)
        );
        if role == Role::Plant {
            if !s.success() {
                ending.failure.get_or_insert(what);
            }
            return;
        }
        if s.success() && self.ended_at_last_tick(role, incarnation) {
            // It answered the scenario's last tick and stopped (`--last-tick-ends`): done,
            // not dead.
            return;
        }
        let t_s = self.elapsed_s();
        eprintln!("\nstance: {what} at {t_s:.2} s");
        let mut event = json!({"role": role.as_str(), "pid": pid, "exit": describe(&s), "at_s": t_s, "incarnation": incarnation});
        let p = self.policy;
        match p.on_death {
            OnDeath::Stop => {
                ending.failure.get_or_insert(what);
            }
            OnDeath::Continue => {
                eprintln!(
                    "stance: continuing without the {role}; the plant applies its fallback ({fallback:?})"
                );
                ending
                    .unrecovered
                    .get_or_insert(format!("{what}; the run continued on the plant's fallback"));
                event["action"] = json!("continued");
            }
            OnDeath::Restart if incarnation >= p.max_restarts => {
                ending.failure.get_or_insert(format!(
                    "{what}; not restarted: {incarnation} restarts of the {role} already (--max-restarts)"
                ));
                event["action"] = json!("gave up");
            }
            OnDeath::Restart => {
                std::thread::sleep(p.restart_delay);
                let (cleaned, _) = services::cleanup_dead_nodes_of(&self.spawner.instance);
                let n = incarnation + 1;
                match self.spawner.spawn(role, n) {
                    Ok(new) => {
                        eprintln!(
                            "stance: restarted the {role} (restart {n} of at most {}, pid {}; {cleaned} dead node(s) cleaned up)",
                            p.max_restarts,
                            new.id()
                        );
                        event["action"] = json!("restarted");
                        event["restarted_at_s"] = json!(self.elapsed_s());
                        event["new_pid"] = json!(new.id());
                        self.pids.push(new.id());
                        let proc = &mut self.procs[i];
                        proc.child = new;
                        proc.exit = None;
                        proc.incarnation = n;
                    }
                    Err(e) => {
                        ending
                            .failure
                            .get_or_insert(format!("{what}; the restart failed: {}", e.message));
                        event["action"] = json!("restart failed");
                    }
                }
            }
        }
        self.deaths.push(event);
    }

    /// Stops every process still running, the plant first (it owns the clock and the
    /// trajectory), then the others; a process that does not stop cleanly fails a run that
    /// had not failed otherwise.
    pub fn stop_all(&mut self, ending: &mut Ending) {
        let mut order: Vec<usize> = (0..self.procs.len()).collect();
        order.sort_by_key(|&i| self.procs[i].role != Role::Plant);
        for i in order {
            let p = &mut self.procs[i];
            if p.exit.is_none() {
                terminate(&mut p.child);
                p.exit = Some(reap(p.role, &mut p.child, Duration::from_secs(10)));
            }
        }
        for p in &self.procs {
            let s = p.exit.expect("reaped");
            if !s.success()
                && ending.failure.is_none()
                && ending.unrecovered.is_none()
                && !ending.interrupted
            {
                let what = format!("{} did not stop cleanly: {}", p.role, describe(&s));
                eprintln!("stance: {what}");
                ending.failure = Some(what);
            }
        }
    }

    /// `processes` of `summary.json`: each role's exit, restarts and statistics, the deaths.
    pub fn processes_json(&self, dir: &Path, ending: &Ending) -> Value {
        let mut procs = serde_json::Map::new();
        for p in &self.procs {
            let s = p.exit.expect("reaped");
            let stats = rundir::read_stats(dir, &p.role.file_stem(p.incarnation));
            procs.insert(
                p.role.as_str().into(),
                json!({"pid": p.child.id(), "exit": describe(&s), "success": s.success(), "restarts": p.incarnation, "stats": stats}),
            );
        }
        let mut processes = Value::Object(procs);
        processes["wall_time_s"] = json!(self.elapsed_s());
        if let Some(f) = &ending.failure {
            processes["failure"] = json!(f);
        }
        if ending.interrupted {
            processes["interrupted"] = json!(true);
        }
        if !self.deaths.is_empty() {
            processes["deaths"] = Value::Array(self.deaths.clone());
            processes["on_death"] = json!(format!("{:?}", self.policy.on_death).to_lowercase());
        }
        processes
    }
}
