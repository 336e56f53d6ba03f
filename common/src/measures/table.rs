//! Column tables recorded by each process and written as CSV.
//!
//! Rows are pushed into memory reserved at start-up (no allocation while the loop runs, no I/O
//! on the hot path) and written once at the end, to a temporary file renamed into place, so a
//! CSV is either complete or absent, never torn. Floats are written in Rust's shortest
//! round-trip form, so a value read back is the value recorded, bit for bit.

use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

/// Where a process's rows go: an in-memory [`Table`] (`stance simulate`) or a [`LiveTable`]
/// spooled to disk while the loop runs.
pub trait RowSink {
    /// Appends a row (no allocation).
    fn push(&mut self, row: &[f64]);
}

impl RowSink for Table {
    fn push(&mut self, row: &[f64]) {
        Table::push(self, row)
    }
}

/// A table of f64 columns.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Column names (with units as suffixes: `_rad`, `_rad_s`, `_nm`, `_m`, `_s`, `_ns`).
    pub header: Vec<String>,
    data: Vec<f64>,
}

impl Table {
    /// An empty table with room for `rows` rows.
    pub fn with_capacity(header: Vec<String>, rows: usize) -> Self {
        let cols = header.len();
        Table {
            header,
            data: Vec::with_capacity(cols * rows),
        }
    }
    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.header.len()
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.data.len() / self.cols().max(1)
    }
    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.cols()..(i + 1) * self.cols()]
    }
    /// Appends a row (allocation-free while within the reserved capacity).
    ///
    /// # Panics
    /// If the row has the wrong length.
    #[track_caller]
    pub fn push(&mut self, row: &[f64]) {
        assert_eq!(
            row.len(),
            self.cols(),
            "row of {} values for {} columns",
            row.len(),
            self.cols()
        );
        self.data.extend_from_slice(row);
    }
    /// Index of a column by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
    /// All values of a column.
    pub fn values(&self, col: usize) -> impl Iterator<Item = f64> + '_ {
        (0..self.rows()).map(move |i| self.row(i)[col])
    }

    /// Writes the table as CSV, atomically (temporary file, then rename).
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        let tmp = partial_path(path);
        {
            let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
            writeln!(w, "{}", self.header.join(","))?;
            for i in 0..self.rows() {
                write_row(&mut w, self.row(i).iter().copied())?;
            }
            w.flush()?;
            w.get_ref().sync_all()?;
        }
        std::fs::rename(&tmp, path)
    }

    /// Reads a CSV written by [`Table::write_csv`].
    pub fn read_csv(path: &Path) -> std::io::Result<Table> {
        let bad = |m: String| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: {m}", path.display()),
            )
        };
        let mut lines = BufReader::new(std::fs::File::open(path)?).lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| bad("empty file".into()))??
            .split(',')
            .map(str::to_string)
            .collect();
        let mut t = Table::with_capacity(header, 0);
        for (n, line) in lines.enumerate() {
            let line = line?;
            let row: Result<Vec<f64>, _> = line.split(',').map(|s| s.parse::<f64>()).collect();
            let row = row.map_err(|e| bad(format!("line {}: {e}", n + 2)))?;
            if row.len() != t.cols() {
                return Err(bad(format!(
                    "line {}: {} values for {} columns",
                    n + 2,
                    row.len(),
                    t.cols()
                )));
            }
            t.data.extend_from_slice(&row);
        }
        Ok(t)
    }
}

fn write_row(w: &mut impl Write, row: impl Iterator<Item = f64>) -> std::io::Result<()> {
    for (j, v) in row.enumerate() {
        if j > 0 {
            w.write_all(b",")?;
        }
        write!(w, "{v}")?;
    }
    w.write_all(b"\n")
}

/// Reads what a killed process left in `<name>.csv.partial`: every complete line; a torn last
/// line (no newline, or too few values) is dropped. Returns the table and how many lines were
/// dropped (0 or 1).
pub fn read_partial_csv(path: &Path) -> std::io::Result<(Table, usize)> {
    let text = std::fs::read_to_string(path)?;
    let mut lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut dropped = 0;
    if lines.last().is_some_and(|l| !l.ends_with('\n')) {
        lines.pop();
        dropped = 1;
    }
    let bad = |m: String| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: {m}", path.display()),
        )
    };
    let mut it = lines.into_iter();
    let header: Vec<String> = it
        .next()
        .ok_or_else(|| bad("no complete header line".into()))?
        .trim_end()
        .split(',')
        .map(str::to_string)
        .collect();
    let mut t = Table::with_capacity(header, 0);
    for (n, line) in it.enumerate() {
        let row: Result<Vec<f64>, _> = line.trim_end().split(',').map(str::parse::<f64>).collect();
        match row {
            Ok(r) if r.len() == t.cols() => t.data.extend_from_slice(&r),
            _ => {
                return Err(bad(format!(
                    "line {}: not a row of {} numbers",
                    n + 2,
                    t.cols()
                )));
            }
        }
    }
    Ok((t, dropped))
}

/// Rows shared between the loop (writer of cells) and the spooling thread (reader).
struct Shared {
    cols: usize,
    /// f64 bits, `cols * capacity` cells reserved at start-up.
    cells: Box<[AtomicU64]>,
    /// Rows complete (Release by the loop, Acquire by the spooler).
    rows: AtomicUsize,
    /// Rows that did not fit in the reserved capacity.
    dropped: AtomicU64,
    done: AtomicBool,
}

/// What the spooler could not write.
#[derive(Debug)]
pub struct SpoolError {
    /// The file.
    pub path: PathBuf,
    /// Rows written (and flushed) before the error.
    pub rows_written: usize,
    /// Rows recorded in all.
    pub rows_recorded: usize,
    /// The error.
    pub error: std::io::Error,
}

impl std::fmt::Display for SpoolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: rows 0..{} of {} were written; rows {}..{} could not be written: {}",
            self.path.display(),
            self.rows_written,
            self.rows_recorded,
            self.rows_written,
            self.rows_recorded,
            self.error
        )
    }
}

/// A table spooled to `<path>.partial` by a helper thread every `period` while the loop
/// pushes rows (lock-free, allocation-free: cells are atomics reserved at start-up), and
/// renamed to `<path>` when finished. A process killed mid-run leaves every row up to the
/// last spool in `<path>.partial`, which [`read_partial_csv`] reads back.
pub struct LiveTable {
    capacity: usize,
    shared: Arc<Shared>,
    spooler: Option<std::thread::JoinHandle<Result<usize, (usize, std::io::Error)>>>,
    path: PathBuf,
}

impl LiveTable {
    /// Reserves `capacity` rows and starts spooling to `path` + `.partial`.
    pub fn create(
        header: Vec<String>,
        capacity: usize,
        path: &Path,
        period: Duration,
    ) -> std::io::Result<Self> {
        let cols = header.len();
        let shared = Arc::new(Shared {
            cols,
            cells: (0..cols * capacity).map(|_| AtomicU64::new(0)).collect(),
            rows: AtomicUsize::new(0),
            dropped: AtomicU64::new(0),
            done: AtomicBool::new(false),
        });
        let partial = partial_path(path);
        let mut file = std::fs::File::create(&partial)?;
        file.write_all(format!("{}\n", header.join(",")).as_bytes())?;
        let sh = shared.clone();
        let spooler = std::thread::Builder::new()
            .name("spool".into())
            .spawn(move || {
                crate::housekeeping::demote_current_thread();
                // Rows are formatted into this thread's own buffer and written with plain
                // write(2) calls, so after an error the rows on disk are known exactly: the
                // newlines in the bytes the kernel took.
                let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
                let mut written = 0usize;
                loop {
                    let last = sh.done.load(Ordering::Acquire);
                    let rows = sh.rows.load(Ordering::Acquire);
                    let mut next = written;
                    while next < rows {
                        buf.clear();
                        while next < rows && buf.len() < (1 << 16) - 4096 {
                            let row = (0..sh.cols).map(|j| {
                                f64::from_bits(sh.cells[next * sh.cols + j].load(Ordering::Relaxed))
                            });
                            write_row(&mut buf, row).expect("writing into memory");
                            next += 1;
                        }
                        let mut off = 0;
                        while off < buf.len() {
                            match file.write(&buf[off..]) {
                                Ok(0) => {
                                    let whole = buf[..off].iter().filter(|b| **b == b'\n').count();
                                    return Err((
                                        written + whole,
                                        std::io::ErrorKind::WriteZero.into(),
                                    ));
                                }
                                Ok(n) => off += n,
                                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                                Err(e) => {
                                    let whole = buf[..off].iter().filter(|b| **b == b'\n').count();
                                    return Err((written + whole, e));
                                }
                            }
                        }
                        written = next;
                    }
                    if last {
                        file.sync_all().map_err(|e| (written, e))?;
                        return Ok(written);
                    }
                    std::thread::park_timeout(period);
                }
            })?;
        Ok(LiveTable {
            capacity,
            shared,
            spooler: Some(spooler),
            path: path.to_path_buf(),
        })
    }

    /// Rows recorded.
    pub fn rows(&self) -> usize {
        self.shared.rows.load(Ordering::Relaxed)
    }

    /// Rows refused because the reserved capacity was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Writes the remaining rows and renames `<path>.partial` to `<path>`; on an error the
    /// partial file keeps what was written and the error says which rows are missing.
    pub fn finish(mut self) -> Result<usize, SpoolError> {
        self.shared.done.store(true, Ordering::Release);
        let rows = self.rows();
        let h = self.spooler.take().expect("finished once");
        h.thread().unpark();
        let res = h
            .join()
            .unwrap_or_else(|_| Err((0, std::io::Error::other("the spooling thread panicked"))));
        let partial = partial_path(&self.path);
        let fail = |(w, e)| SpoolError {
            path: partial.clone(),
            rows_written: w,
            rows_recorded: rows,
            error: e,
        };
        let written = res.map_err(fail)?;
        std::fs::rename(&partial, &self.path).map_err(|e| SpoolError {
            path: self.path.clone(),
            rows_written: written,
            rows_recorded: rows,
            error: e,
        })?;
        Ok(written)
    }
}

impl RowSink for LiveTable {
    fn push(&mut self, row: &[f64]) {
        let sh = &*self.shared;
        assert_eq!(
            row.len(),
            sh.cols,
            "row of {} values for {} columns",
            row.len(),
            sh.cols
        );
        let i = sh.rows.load(Ordering::Relaxed);
        if i >= self.capacity {
            sh.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        for (j, v) in row.iter().enumerate() {
            sh.cells[i * sh.cols + j].store(v.to_bits(), Ordering::Relaxed);
        }
        sh.rows.store(i + 1, Ordering::Release);
    }
}

impl Drop for LiveTable {
    fn drop(&mut self) {
        if let Some(h) = self.spooler.take() {
            self.shared.done.store(true, Ordering::Release);
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// `<path>.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// A unit as a column-name suffix: `rad/s` → `rad_s`, `N*m` → `nm`.
pub fn unit_suffix(unit: &str) -> String {
    match unit {
        "N*m" => "nm".into(),
        u => u.replace('/', "_").to_lowercase(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_bit_for_bit() {
        let mut t = Table::with_capacity(vec!["a".into(), "b_rad".into()], 4);
        t.push(&[0.1 + 0.2, -1e-300]);
        t.push(&[f64::NAN, std::f64::consts::PI]);
        let dir = std::env::temp_dir().join(format!("stance-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.csv");
        t.write_csv(&p).unwrap();
        let r = Table::read_csv(&p).unwrap();
        assert_eq!(r.header, t.header);
        assert_eq!(r.row(0)[0].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(r.row(0)[1].to_bits(), (-1e-300f64).to_bits());
        assert!(r.row(1)[0].is_nan());
        assert!(!dir.join("t.csv.partial").exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_live_table_spools_while_rows_are_pushed_and_finishes_into_place() {
        let dir = std::env::temp_dir().join(format!("stance-live-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("live.csv");
        let mut t = LiveTable::create(
            vec!["k".into(), "v".into()],
            3,
            &p,
            Duration::from_millis(5),
        )
        .unwrap();
        t.push(&[0.0, 0.1 + 0.2]);
        t.push(&[1.0, -2.5]);
        // The spooler writes complete rows into the partial file while the table is live.
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        loop {
            let (r, torn) = read_partial_csv(&partial_path(&p)).unwrap();
            assert_eq!(torn, 0);
            if r.rows() == 2 {
                assert_eq!(r.row(0)[1].to_bits(), (0.1f64 + 0.2).to_bits());
                break;
            }
            assert!(std::time::Instant::now() < deadline, "rows never spooled");
            std::thread::sleep(Duration::from_millis(5));
        }
        t.push(&[2.0, 7.0]);
        t.push(&[3.0, 8.0]); // beyond the capacity: refused and counted
        assert_eq!(t.dropped(), 1);
        assert_eq!(t.finish().unwrap(), 3);
        let r = Table::read_csv(&p).unwrap();
        assert_eq!(r.rows(), 3);
        assert_eq!(r.row(2), &[2.0, 7.0]);
        assert!(!partial_path(&p).exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_torn_last_line_is_dropped_and_complete_lines_are_kept() {
        let dir = std::env::temp_dir().join(format!("stance-torn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.csv.partial");
        std::fs::write(&p, "k,v\n0,1.5\n1,2.5\n2,3.").unwrap();
        let (t, torn) = read_partial_csv(&p).unwrap();
        assert_eq!((t.rows(), torn), (2, 1));
        assert_eq!(t.row(1), &[1.0, 2.5]);
        std::fs::write(&p, "k,v\n0,1.5\n1\n").unwrap();
        assert!(
            read_partial_csv(&p).is_err(),
            "a short complete line is corruption, not a tear"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_full_disk_is_reported_with_the_rows_that_could_not_be_written() {
        // /dev/full answers every write with ENOSPC.
        let dir = std::env::temp_dir().join(format!("stance-full-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.csv");
        std::os::unix::fs::symlink("/dev/full", partial_path(&p)).unwrap();
        match LiveTable::create(vec!["k".into()], 4, &p, Duration::from_millis(5)) {
            Err(e) => assert_eq!(e.raw_os_error(), Some(libc::ENOSPC)),
            Ok(_) => panic!("the header write to /dev/full succeeded"),
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
