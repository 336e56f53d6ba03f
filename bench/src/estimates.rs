//! Reading back what criterion estimated, for the solver bench's summary tables: only what was
//! measured in the running invocation (a filter on the command line skips cases, and their
//! estimates from an earlier run are still on disk; a table headed "measured in this run" must not
//! mix them in).

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Where criterion writes its estimates, in its own order of preference (`$CRITERION_HOME`, then
/// `$CARGO_TARGET_DIR/criterion`, then the workspace's `target/criterion`), so the summary
/// finds them however the build directory is set (`.ci/run` sets `CARGO_TARGET_DIR`).
pub fn criterion_dir() -> PathBuf {
    if let Some(home) = std::env::var_os("CRITERION_HOME") {
        PathBuf::from(home)
    } else if let Some(target) = std::env::var_os("CARGO_TARGET_DIR") {
        PathBuf::from(target).join("criterion")
    } else {
        crate::root().join("target/criterion")
    }
}

/// `now` truncated to whole seconds: the run's start against which an estimate's modification
/// time is judged (some filesystems store modification times that coarsely, and an estimate
/// written in the run's first second must count as this run's).
pub fn run_start(now: SystemTime) -> SystemTime {
    SystemTime::UNIX_EPOCH
        + Duration::from_secs(
            now.duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        )
}

/// The median (ns) criterion estimated for `group/id` under `dir`, if its estimate was written
/// at or after `started`; `None` where it is older (a case this run did not measure), missing,
/// or not criterion's `estimates.json` with a numeric `median.point_estimate`.
fn median_ns(dir: &Path, group: &str, id: &str, started: SystemTime) -> Option<f64> {
    let path = dir.join(group).join(id).join("new/estimates.json");
    if std::fs::metadata(&path).ok()?.modified().ok()? < started {
        return None;
    }
    let text = std::fs::read_to_string(path).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["median"]["point_estimate"].as_f64()
}

/// One group's medians (ns) measured in this run, each read once ([`median_ns`]).
pub struct GroupMedians {
    ids: &'static [&'static str],
    ns: Vec<Option<f64>>,
}

impl GroupMedians {
    /// Reads `ids` of `group` under `dir` written since `started`.
    pub fn read(
        dir: &Path,
        group: &str,
        ids: &'static [&'static str],
        started: SystemTime,
    ) -> Self {
        let ns = ids
            .iter()
            .map(|id| median_ns(dir, group, id, started))
            .collect();
        Self { ids, ns }
    }

    /// Whether any of the group's cases was measured in this run (a filter may skip them all).
    pub fn any(&self) -> bool {
        self.ns.iter().any(Option::is_some)
    }

    /// The median of `id`, NaN where this run did not measure it. Panics on an id not read (a
    /// misspelt case in the bench's table).
    pub fn ns(&self, id: &str) -> f64 {
        let i = self
            .ids
            .iter()
            .position(|i| *i == id)
            .unwrap_or_else(|| panic!("{id} is not among the ids read: {:?}", self.ids));
        self.ns[i].unwrap_or(f64::NAN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::{self, File};

    /// An estimates file as criterion writes it (the fields the reader uses).
    fn write(dir: &Path, group: &str, id: &str, median: f64, modified: SystemTime) {
        let d = dir.join(group).join(id).join("new");
        fs::create_dir_all(&d).unwrap();
        let p = d.join("estimates.json");
        fs::write(
            &p,
            format!(
                r#"{{"mean":{{"point_estimate":1.0}},"median":{{"point_estimate":{median}}}}}"#
            ),
        )
        .unwrap();
        File::options()
            .write(true)
            .open(&p)
            .unwrap()
            .set_modified(modified)
            .unwrap();
    }

    #[test]
    fn only_estimates_written_since_the_runs_start_are_read() {
        let dir = std::env::temp_dir().join(format!("stance-estimates-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let now = SystemTime::now();
        let started = run_start(now);
        // Written in the run (within its first, truncated second too), before it, and not at all.
        write(&dir, "g", "fresh", 2740.5, now);
        write(&dir, "g", "first_second", 1810.0, started);
        write(
            &dir,
            "g",
            "stale",
            99.0,
            started - Duration::from_secs(3600),
        );
        write(
            &dir,
            "g",
            "just_before",
            98.0,
            started - Duration::from_millis(1),
        );
        fs::create_dir_all(dir.join("g/bad/new")).unwrap();
        fs::write(dir.join("g/bad/new/estimates.json"), "{\"median\":{}}").unwrap();

        assert_eq!(median_ns(&dir, "g", "fresh", started), Some(2740.5));
        assert_eq!(median_ns(&dir, "g", "first_second", started), Some(1810.0));
        assert_eq!(median_ns(&dir, "g", "stale", started), None);
        assert_eq!(median_ns(&dir, "g", "just_before", started), None);
        assert_eq!(median_ns(&dir, "g", "missing", started), None);
        assert_eq!(median_ns(&dir, "other", "fresh", started), None);
        assert_eq!(median_ns(&dir, "g", "bad", started), None);
        let g = GroupMedians::read(&dir, "g", &["fresh", "stale", "missing"], started);
        assert!(g.any());
        assert_eq!(g.ns("fresh"), 2740.5);
        assert!(g.ns("stale").is_nan() && g.ns("missing").is_nan());
        assert!(!GroupMedians::read(&dir, "g", &["stale", "bad"], started).any());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_run_start_is_its_whole_second() {
        let t = SystemTime::UNIX_EPOCH + Duration::from_millis(1_766_352_000_999);
        assert_eq!(
            run_start(t),
            SystemTime::UNIX_EPOCH + Duration::from_secs(1_766_352_000)
        );
    }
}
