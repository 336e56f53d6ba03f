//! The plant's progress line, printed by a helper thread from two atomics: no terminal I/O
//! on the loop thread. On a terminal it is rewritten in place 4 times a second; into a file or
//! a pipe it is one plain line every 5 s.

use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// A running progress line; [`Progress::finish`] stops it.
pub struct Progress {
    state: Arc<(AtomicU64, AtomicU64, AtomicBool)>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Progress {
    /// Prints `plant: tick k of n (t = …), m misses` every 250 ms.
    pub fn start(n: usize, dt_s: f64) -> Self {
        let state = Arc::new((AtomicU64::new(0), AtomicU64::new(0), AtomicBool::new(false)));
        let p = state.clone();
        let terminal = std::io::stderr().is_terminal();
        let thread = std::thread::spawn(move || {
            stance_common::housekeeping::demote_current_thread();
            let mut last_line = std::time::Instant::now();
            while !p.2.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(250));
                let (k, m) = (p.0.load(Ordering::Relaxed), p.1.load(Ordering::Relaxed));
                if k == 0 {
                    continue;
                }
                let t = k as f64 * dt_s;
                if terminal {
                    eprint!("\rplant: tick {k} of {n} (t = {t:.1} s), {m} misses   ");
                } else if last_line.elapsed() >= Duration::from_secs(5) {
                    last_line = std::time::Instant::now();
                    eprintln!("plant: tick {k} of {n} (t = {t:.1} s), {m} misses");
                }
            }
        });
        Progress {
            state,
            thread: Some(thread),
        }
    }

    /// Ticks done and misses so far (two relaxed stores; allocation-free).
    pub fn update(&self, ticks: u64, misses: u64) {
        self.state.0.store(ticks, Ordering::Relaxed);
        self.state.1.store(misses, Ordering::Relaxed);
    }

    /// Stops the line.
    pub fn finish(mut self) {
        self.state.2.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
