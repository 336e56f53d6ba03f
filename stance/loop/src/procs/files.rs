//! What a process writes into the run directory: its table (spooled while it runs), its
//! histograms and its statistics, named `<role>` or `<role>.r<i>` for the i-th restart.

use super::ProcArgs;
use crate::core::{Failure, Role};
use stance_common::measures::histograms::Recorder;
use stance_common::measures::table::{LiveTable, partial_path};
use std::path::PathBuf;

/// How often each process's table is spooled to `<role>.csv.partial` while the loop runs.
pub const SPOOL_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// The files of one process.
pub struct ProcessFiles {
    role: Role,
    dir: PathBuf,
    stem: String,
}

impl ProcessFiles {
    /// The files of `role` for the process started with `args`.
    pub fn new(role: Role, args: &ProcArgs) -> Self {
        ProcessFiles {
            role,
            dir: args.out.clone(),
            stem: role.file_stem(args.incarnation),
        }
    }

    /// The role's table with `rows` rows reserved, spooled into the run directory while the
    /// loop runs.
    pub fn live_table(&self, header: Vec<String>, rows: usize) -> Result<LiveTable, Failure> {
        let path = self.dir.join(format!("{}.csv", self.stem));
        LiveTable::create(header, rows, &path, SPOOL_PERIOD).map_err(|e| {
            Failure::runtime(format!(
                "{}: cannot start the table: {e}",
                partial_path(&path).display()
            ))
        })
    }

    /// The role's timeline (`<stem>.timing.csv`, the columns of
    /// [`crate::core::records::PLANT_TIMING`] and its siblings), spooled like its table.
    pub fn timing_table(&self, header: &[&str], rows: usize) -> Result<LiveTable, Failure> {
        let path = self.dir.join(format!("{}.timing.csv", self.stem));
        let header = header.iter().map(|h| h.to_string()).collect();
        LiveTable::create(header, rows, &path, SPOOL_PERIOD).map_err(|e| {
            Failure::runtime(format!(
                "{}: cannot start the timing table: {e}",
                partial_path(&path).display()
            ))
        })
    }

    /// Finishes the table, saves the histograms and writes the statistics; every error of
    /// the run (`failure`) and of writing, each on its own line (one failed write does not
    /// hide the others).
    pub fn finish(
        &self,
        failure: Option<String>,
        table: LiveTable,
        timing: LiveTable,
        histograms: &[&Recorder],
        stats: &serde_json::Value,
    ) -> Result<(), Failure> {
        let mut errors: Vec<String> = failure.into_iter().collect();
        for t in [table, timing] {
            let dropped = t.dropped();
            match t.finish() {
                Err(e) => errors.push(format!("{}: {e}", self.role)),
                Ok(_) if dropped > 0 => errors.push(format!(
                    "{}: {dropped} rows beyond the reserved capacity were not recorded",
                    self.role
                )),
                Ok(_) => {}
            }
        }
        for h in histograms {
            if let Err(e) = h.save(&self.dir, &self.stem) {
                errors.push(format!(
                    "{}: {}.{}: {e}",
                    self.dir.display(),
                    self.stem,
                    h.name
                ));
                break;
            }
        }
        let path = self.dir.join(format!("{}.json", self.stem));
        if let Err(e) = std::fs::write(
            &path,
            serde_json::to_string_pretty(stats).expect("plain data"),
        ) {
            errors.push(format!("{}: {e}", path.display()));
        }
        if errors.is_empty() {
            Ok(())
        } else {
            Err(Failure::runtime(errors.join("\n")))
        }
    }
}
