//! Helper threads (table spooling, progress lines, the launcher's sentinel bookkeeping) must not
//! compete with the loop. A thread spawned by a process that has already taken SCHED_FIFO and a
//! CPU inherits both; [`demote_current_thread`] gives the calling thread back to the ordinary
//! scheduler, at a lower weight (nice 10), free to run on every CPU, so a FIFO loop thread always
//! preempts it and under default scheduling it yields to the loop.

/// Makes the calling thread a housekeeping thread: SCHED_OTHER, nice 10, every online CPU.
/// Best effort: a refused call leaves the thread as it was (nothing is printed; it is called
/// from helper threads that have no one to tell).
pub fn demote_current_thread() {
    // SAFETY: plain syscalls on the calling thread (pid/tid 0 and gettid() name it); the
    // cpu_set_t is plain data and CPU_SET stays within its fixed size.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 10);
        let n = libc::sysconf(libc::_SC_NPROCESSORS_ONLN).clamp(1, 1024) as usize;
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..n {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_demoted_thread_is_sched_other_at_nice_10() {
        let (policy, nice) = std::thread::spawn(|| {
            demote_current_thread();
            // SAFETY: queries of the calling thread.
            unsafe {
                (
                    libc::sched_getscheduler(0),
                    libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t),
                )
            }
        })
        .join()
        .unwrap();
        assert_eq!(policy, libc::SCHED_OTHER);
        // Raising one's own nice value is always permitted; a test run already at nice > 10
        // keeps its own.
        assert!(nice >= 10, "nice {nice}");
    }
}
