//! Latency histograms (HdrHistogram, values in ns): recorded without allocation in the loop,
//! saved per process as `<role>.<name>.hgrm` (percentile distribution text, values in µs) and
//! `<role>.<name>.hdr` (the V2 serialised histogram, for merging and re-analysis).

use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use serde_json::{Value, json};
use std::io::Write;
use std::path::Path;

/// Highest trackable value: 60 s in ns.
pub const HIGHEST_NS: u64 = 60_000_000_000;

/// A named latency histogram.
pub struct Recorder {
    /// File-name stem, e.g. `end_to_end`.
    pub name: &'static str,
    /// What it measures (written into the `.hgrm` header).
    pub what: &'static str,
    /// Unit of the recorded values (`ns`, or `iterations`).
    pub unit: &'static str,
    /// The histogram.
    pub hist: Histogram<u64>,
    /// The same values since the last live-statistics window (`stats::StatsWindow::take`
    /// reads and resets it), when the recorder is [`Recorder::windowed`].
    pub window: Option<Histogram<u64>>,
}

impl Recorder {
    /// A histogram of values 1 ns ..= 60 s with 3 significant digits (all memory allocated here).
    pub fn new(name: &'static str, what: &'static str, unit: &'static str) -> Self {
        Recorder {
            name,
            what,
            unit,
            hist: Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("valid bounds"),
            window: None,
        }
    }
    /// Also keeps the values of the current live-statistics window (2 significant digits;
    /// allocated here).
    pub fn windowed(mut self) -> Self {
        self.window = Some(Histogram::new_with_bounds(1, HIGHEST_NS, 2).expect("valid bounds"));
        self
    }
    /// Records one value (clamped to the trackable range; no allocation).
    #[inline]
    pub fn record(&mut self, v: u64) {
        self.hist.saturating_record(v.max(1));
        if let Some(w) = &mut self.window {
            w.saturating_record(v.max(1));
        }
    }
    /// Writes `<role>.<name>.hgrm` and `<role>.<name>.hdr` into `dir`.
    pub fn save(&self, dir: &Path, role: &str) -> std::io::Result<()> {
        let stem = format!("{role}.{}", self.name);
        let mut bin = Vec::new();
        V2Serializer::new()
            .serialize(&self.hist, &mut bin)
            .map_err(|e| std::io::Error::other(format!("{e:?}")))?;
        std::fs::write(dir.join(format!("{stem}.hdr")), bin)?;
        let mut f =
            std::io::BufWriter::new(std::fs::File::create(dir.join(format!("{stem}.hgrm")))?);
        write_hgrm(&mut f, &self.hist, self.what, self.unit)?;
        f.flush()
    }
}

/// Reads a `.hdr` file written by [`Recorder::save`].
pub fn load(path: &Path) -> std::io::Result<Histogram<u64>> {
    let bytes = std::fs::read(path)?;
    Deserializer::new()
        .deserialize(&mut bytes.as_slice())
        .map_err(|e| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: {e:?}", path.display()),
            )
        })
}

/// The percentile distribution in HdrHistogram's text form; `ns` values are printed in µs.
pub fn write_hgrm(
    w: &mut impl Write,
    h: &Histogram<u64>,
    what: &str,
    unit: &str,
) -> std::io::Result<()> {
    let (scale, shown) = if unit == "ns" {
        (1000.0, "us")
    } else {
        (1.0, unit)
    };
    writeln!(w, "# {what} (values in {shown})")?;
    writeln!(
        w,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    )?;
    let mut total = 0u64;
    for v in h.iter_quantiles(5) {
        total += v.count_since_last_iteration();
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 {
            format!("{:>14.2}", 1.0 / (1.0 - q))
        } else {
            format!("{:>14}", "")
        };
        writeln!(
            w,
            "{:>12.3} {:>14.12} {:>10} {inv}",
            v.value_iterated_to() as f64 / scale,
            q,
            total
        )?;
    }
    writeln!(
        w,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / scale,
        h.stdev() / scale
    )?;
    writeln!(
        w,
        "#[Max     = {:>12.3}, Total count    = {:>12}]",
        h.max() as f64 / scale,
        h.len()
    )?;
    Ok(())
}

/// p50, p90, p99, p99.9, p99.99, max and count, in the histogram's unit.
pub fn summary(h: &Histogram<u64>) -> Value {
    if h.is_empty() {
        return json!({"count": 0});
    }
    json!({
        "count": h.len(),
        "p50": h.value_at_quantile(0.5),
        "p90": h.value_at_quantile(0.9),
        "p99": h.value_at_quantile(0.99),
        "p99_9": h.value_at_quantile(0.999),
        "p99_99": h.value_at_quantile(0.9999),
        "max": h.max(),
        "mean": h.mean(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histograms_round_trip_through_their_files() {
        let mut r = Recorder::new("probe", "a test distribution", "ns");
        for i in 1..=10_000u64 {
            r.record(i * 1000 + (i % 7) * 13);
        }
        r.record(0); // clamped to 1 ns
        r.record(u64::MAX); // clamped to the highest trackable value
        let dir = std::env::temp_dir().join(format!("stance-hist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        r.save(&dir, "plant").unwrap();
        let back = load(&dir.join("plant.probe.hdr")).unwrap();
        assert_eq!(back.len(), r.hist.len());
        assert_eq!(back, r.hist);
        for q in [0.5, 0.9, 0.99, 0.999] {
            assert_eq!(back.value_at_quantile(q), r.hist.value_at_quantile(q));
        }
        let text = std::fs::read_to_string(dir.join("plant.probe.hgrm")).unwrap();
        assert!(text.starts_with("# a test distribution (values in us)"));
        assert!(text.contains("Total count    =        10002"), "{text}");
        // The p50 line is there, in µs: 5000 µs ± the histogram's 3-digit resolution.
        let s = summary(&back);
        let p50 = s["p50"].as_u64().unwrap();
        assert!((4_990_000..=5_010_000).contains(&p50), "{p50}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
