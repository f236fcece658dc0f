//! The stages' clock: CPU time of the calling thread, and of the whole process.
//!
//! Stages are timed in CPU time, not wall time: on a machine with more busy threads than cores
//! (two workers, the reader, the sink and Rerun's writer on two cores) a wall clock also counts
//! the time a stage waited for a core, and inflates whatever happened to be preempted.

/// Nanoseconds of `clock`'s CPU time (`CLOCK_THREAD_CPUTIME_ID` or `CLOCK_PROCESS_CPUTIME_ID`).
fn cpu_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clocks exist on every Linux since 2.6.12.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The CPU time every thread of this process has used so far, ns.
pub fn process_cpu_ns() -> u64 {
    cpu_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// A stopwatch on the calling thread's CPU time: read it on the thread that started it.
#[derive(Debug, Clone, Copy)]
pub struct ThreadCpu {
    start_ns: u64,
}

impl ThreadCpu {
    pub fn start() -> ThreadCpu {
        ThreadCpu {
            start_ns: cpu_ns(libc::CLOCK_THREAD_CPUTIME_ID),
        }
    }

    /// The CPU time this thread used since [`ThreadCpu::start`], ns.
    pub fn elapsed_ns(&self) -> u64 {
        cpu_ns(libc::CLOCK_THREAD_CPUTIME_ID).saturating_sub(self.start_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// Catches a wall clock behind the stages: a sleeping thread uses (almost) no CPU, so a
    /// 60 ms sleep must read far below 60 ms. (Not a speed assertion: the bound is the sleep.)
    #[test]
    fn a_sleeping_thread_uses_no_cpu_time() {
        let cpu = ThreadCpu::start();
        let wall = Instant::now();
        std::thread::sleep(Duration::from_millis(60));
        assert!(wall.elapsed() >= Duration::from_millis(60));
        assert!(
            cpu.elapsed_ns() < 30_000_000,
            "{} ns of CPU in a 60 ms sleep",
            cpu.elapsed_ns()
        );
    }

    /// Catches a clock that does not move (an error read as 0, the wrong clock id): a thread
    /// that spins reads 20 ms of its own CPU (within 10 s of wall time: a stuck clock fails
    /// rather than hangs), and the process clock counts at least what this thread used.
    #[test]
    fn a_working_thread_moves_its_clock_and_the_process_clock() {
        let cpu = ThreadCpu::start();
        let process0 = process_cpu_ns();
        let wall = Instant::now();
        let mut x = 0u64;
        while cpu.elapsed_ns() < 20_000_000 && wall.elapsed() < Duration::from_secs(10) {
            for i in 0..10_000u64 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
            }
        }
        std::hint::black_box(x);
        let used = cpu.elapsed_ns();
        assert!(
            used >= 20_000_000,
            "{used} ns of CPU after {:?}",
            wall.elapsed()
        );
        assert!(process_cpu_ns() - process0 >= used - 1_000_000);
    }
}
