//! Benchmarks of stance; see `benches/` and the README. The library holds what `loop-bench`
//! computes from its segments and how the solver bench reads back its estimates, so both are
//! tested apart from the machine they run on.

pub mod estimates;
pub mod hogs;
pub mod split;

use statrs::distribution::{ContinuousCDF, StudentsT};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The repository's root (the defaults of the benchmark binaries' paths hang off it).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("bench/ has a parent")
        .to_path_buf()
}

/// The `stance` executable beside the running benchmark binary (`cargo build --release -p stance
/// -p stance-bench` puts both in one directory, wherever `CARGO_TARGET_DIR` points), or the
/// workspace's `target/release/stance` when the binary runs from elsewhere.
pub fn stance_beside() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|dir| dir.join("stance")))
        .filter(|p| p.exists())
        .unwrap_or_else(|| root().join("target/release/stance"))
}

/// A benchmark binary's exit: the error on stderr as `<name>: error: …`.
pub fn exit(name: &str, r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A mean with its two-sided 95 % confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// The mean.
    pub mean: f64,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Pairs (or values) it rests on.
    pub n: usize,
}

impl Interval {
    /// The mean of `d` with the Student-t 95 % interval (NaN ends for fewer than 2 values).
    pub fn of(d: &[f64]) -> Interval {
        let n = d.len();
        let mean = d.iter().sum::<f64>() / n.max(1) as f64;
        if n < 2 {
            return Interval {
                mean,
                lo: f64::NAN,
                hi: f64::NAN,
                n,
            };
        }
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
            .expect("n ≥ 2 degrees of freedom")
            .inverse_cdf(0.975);
        let half = t * (var / n as f64).sqrt();
        Interval {
            mean,
            lo: mean - half,
            hi: mean + half,
            n,
        }
    }

    /// The paired difference `a_i − b_i` (segment by segment).
    ///
    /// # Panics
    /// When the two have different lengths.
    pub fn paired(a: &[f64], b: &[f64]) -> Interval {
        assert_eq!(a.len(), b.len(), "paired samples of different lengths");
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        Interval::of(&d)
    }
}

impl std::fmt::Display for Interval {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:+.3} [{:+.3}, {:+.3}]", self.mean, self.lo, self.hi)
    }
}

/// The order of the arms in segment `s`: rotated by one each segment (ABC, BCA, CAB, …), so no
/// arm always runs first or after the same neighbour.
pub fn rotation(arms: usize, s: usize) -> Vec<usize> {
    (0..arms).map(|i| (i + s) % arms.max(1)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_is_the_t_interval_of_the_differences() {
        // d = 1, 2, 3, 4: mean 2.5, s = sqrt(5/3), t(0.975, 3) = 3.182446305284263.
        let iv = Interval::paired(&[2.0, 4.0, 6.0, 8.0], &[1.0, 2.0, 3.0, 4.0]);
        let half = 3.182446305284263 * (5.0f64 / 3.0).sqrt() / 2.0;
        assert!((iv.mean - 2.5).abs() < 1e-15);
        assert!((iv.lo - (2.5 - half)).abs() < 1e-9, "{iv}");
        assert!((iv.hi - (2.5 + half)).abs() < 1e-9, "{iv}");
        assert_eq!(iv.n, 4);
    }

    #[test]
    fn one_pair_has_no_interval_and_equal_pairs_a_point() {
        let one = Interval::paired(&[1.0], &[0.5]);
        assert_eq!(one.mean, 0.5);
        assert!(one.lo.is_nan() && one.hi.is_nan());
        let same = Interval::paired(&[1.0, 2.0, 3.0], &[0.0, 1.0, 2.0]);
        assert_eq!((same.lo, same.mean, same.hi), (1.0, 1.0, 1.0));
    }

    #[test]
    fn every_arm_takes_every_place_once_in_as_many_segments() {
        let orders: Vec<Vec<usize>> = (0..3).map(|s| rotation(3, s)).collect();
        assert_eq!(orders, vec![vec![0, 1, 2], vec![1, 2, 0], vec![2, 0, 1]]);
        for place in 0..3 {
            let mut seen: Vec<usize> = orders.iter().map(|o| o[place]).collect();
            seen.sort();
            assert_eq!(seen, vec![0, 1, 2]);
        }
    }
}
