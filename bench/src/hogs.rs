//! Load beside the loop, local and bounded, at default scheduling (as a user's other programs
//! would run): busy CPUs, a memory-bandwidth hog, and file writes with `fsync`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// A kind of load.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Load {
    /// One busy thread per CPU.
    Cpu,
    /// One thread streaming writes through a 1 GiB buffer.
    Memory,
    /// One thread writing 8 MiB blocks into a 256 MiB file and `fsync`ing each.
    Io,
}

impl Load {
    /// Its name in arm labels.
    pub fn as_str(self) -> &'static str {
        match self {
            Load::Cpu => "cpu",
            Load::Memory => "memory",
            Load::Io => "io",
        }
    }
}

/// Running load; stopped and joined when dropped.
pub struct Hog {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// Work done (loop turns, bytes), to show the load was real.
    pub work: Arc<AtomicU64>,
    file: Option<PathBuf>,
}

impl Hog {
    /// Starts `load`; the I/O hog writes into `dir`.
    pub fn start(load: Load, dir: &Path) -> std::io::Result<Hog> {
        let stop = Arc::new(AtomicBool::new(false));
        let work = Arc::new(AtomicU64::new(0));
        let mut threads = Vec::new();
        let mut file = None;
        let spawn = |f: Box<dyn FnOnce() + Send>| std::thread::Builder::new().spawn(f);
        match load {
            Load::Cpu => {
                let n = std::thread::available_parallelism().map_or(2, |n| n.get());
                for _ in 0..n {
                    let (s, w) = (stop.clone(), work.clone());
                    threads.push(spawn(Box::new(move || {
                        let mut x = 1u64;
                        while !s.load(Ordering::Relaxed) {
                            for _ in 0..10_000 {
                                x = std::hint::black_box(x.wrapping_mul(6364136223846793005) + 1);
                            }
                            w.fetch_add(1, Ordering::Relaxed);
                        }
                    }))?);
                }
            }
            Load::Memory => {
                let (s, w) = (stop.clone(), work.clone());
                threads.push(spawn(Box::new(move || {
                    let mut buf = vec![0u8; 1 << 30];
                    let mut v = 0u8;
                    while !s.load(Ordering::Relaxed) {
                        for chunk in buf.chunks_mut(1 << 20) {
                            chunk.fill(v);
                            w.fetch_add(chunk.len() as u64, Ordering::Relaxed);
                            if s.load(Ordering::Relaxed) {
                                break;
                            }
                        }
                        v = v.wrapping_add(1);
                        std::hint::black_box(&buf);
                    }
                }))?);
            }
            Load::Io => {
                let path = dir.join("io-hog.bin");
                let mut f = std::fs::File::create(&path)?;
                file = Some(path);
                let (s, w) = (stop.clone(), work.clone());
                threads.push(spawn(Box::new(move || {
                    let block = vec![0x5au8; 8 << 20];
                    let mut written = 0u64;
                    while !s.load(Ordering::Relaxed) {
                        if written >= 256 << 20 {
                            let _ = std::io::Seek::rewind(&mut f);
                            written = 0;
                        }
                        if f.write_all(&block).and_then(|_| f.sync_data()).is_err() {
                            break;
                        }
                        written += block.len() as u64;
                        w.fetch_add(block.len() as u64, Ordering::Relaxed);
                    }
                }))?);
            }
        }
        Ok(Hog {
            stop,
            threads,
            work,
            file,
        })
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        if let Some(f) = &self.file {
            let _ = std::fs::remove_file(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_hog_does_work_and_stops_when_dropped() {
        let dir = std::env::temp_dir().join(format!("hogs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for load in [Load::Cpu, Load::Memory, Load::Io] {
            let h = Hog::start(load, &dir).unwrap();
            // Until it has done some work (an fsync on a slow disk can take a while).
            let t = std::time::Instant::now();
            while h.work.load(Ordering::Relaxed) == 0 && t.elapsed().as_secs() < 30 {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            let w = h.work.clone();
            drop(h);
            let done = w.load(Ordering::Relaxed);
            assert!(done > 0, "{load:?} did no work");
            std::thread::sleep(std::time::Duration::from_millis(50));
            assert_eq!(w.load(Ordering::Relaxed), done, "{load:?} still running");
        }
        assert!(!dir.join("io-hog.bin").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
