//! Column tables recorded by each process and written as CSV.
//!
//! Rows are pushed into memory reserved at start-up (no allocation while the loop runs, no I/O
//! on the hot path) and written once at the end, to a temporary file renamed into place, so a
//! CSV is either complete or absent, never torn. Floats are written in Rust's shortest
//! round-trip form, so a value read back is the value recorded, bit for bit.

use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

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
        let tmp = path.with_extension("csv.partial");
        {
            let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
            writeln!(w, "{}", self.header.join(","))?;
            for i in 0..self.rows() {
                let row = self.row(i);
                for (j, v) in row.iter().enumerate() {
                    if j > 0 {
                        w.write_all(b",")?;
                    }
                    write!(w, "{v}")?;
                }
                w.write_all(b"\n")?;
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
}
