//! The CPU time of a render (#14): what the pool's workers spent running,
//! from their thread CPU clocks, beside the wall clock.
//!
//! A rank's render time is what a frame waits for, and `--rebalance time`
//! moves the Kd planes by it. In process the ranks take turns on the
//! machine's cores as if each had its own node, but the wall clock of a
//! turn also counts what no node of the rank's own would see: a worker
//! waiting for its virtual CPU to be woken or given back by the
//! hypervisor, or descheduled for another process. Measured on a 2-vCPU
//! VM (AMD EPYC, skull 1024², N = 64, 9–11 ms renders, 40 frames): the
//! wall time of 10 % of the renders exceeds the busiest worker's CPU time
//! by more than 4.9 ms (p99 10.7 ms, median 0.06 ms); a rank's render
//! time varies from frame to frame by 22 % (coefficient of variation) on
//! the wall clock and by 12 % on the CPU clocks. A thread's CPU clock
//! (`CLOCK_THREAD_CPUTIME_ID`) advances only while the thread runs; on a
//! Linux guest with steal-time accounting (`CONFIG_PARAVIRT_TIME_ACCOUNTING`)
//! it also leaves out the time the hypervisor ran someone else.
//!
//! The render's CPU time is that of its **busiest worker**: with every
//! band its own job ([`crate::march::for_each_tile`]) the workers share
//! the bands until the last one, so the busiest worker's time is the wall
//! time of the same render on cores of its own (the others' is less by
//! the last band's tail). Where the clock is not available ([`available`]
//! false: not Unix) every reading is 0 and callers use the wall clock.
use rayon::ThreadPool;

/// CPU seconds the calling thread has run so far (0 where unavailable).
pub fn thread_seconds() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // Safety: clock_gettime writes one timespec through a pointer to
        // a live, writable local; CLOCK_THREAD_CPUTIME_ID names this
        // thread's clock and needs no other state.
        let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0;
        if ok {
            ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
        } else {
            0.0
        }
    }
    #[cfg(not(unix))]
    {
        0.0
    }
}

/// Whether thread CPU clocks are read on this platform.
pub fn available() -> bool {
    cfg!(unix)
}

/// The CPU clocks of a pool's workers at one moment, to measure what each
/// ran since. Taking it runs a no-op on every worker, so it also wakes the
/// pool before the work is timed.
pub struct PoolClock {
    start: Vec<f64>,
}

impl PoolClock {
    /// Reads every worker's clock (a rayon broadcast).
    pub fn start(pool: &ThreadPool) -> Self {
        PoolClock {
            start: pool.broadcast(|_| thread_seconds()),
        }
    }

    /// CPU seconds each worker ran since [`PoolClock::start`], in worker
    /// order (a broadcast; call it after the timed work, outside its wall
    /// clock).
    pub fn per_worker(&self, pool: &ThreadPool) -> Vec<f64> {
        pool.broadcast(|_| thread_seconds())
            .iter()
            .zip(&self.start)
            .map(|(now, then)| (now - then).max(0.0))
            .collect()
    }

    /// CPU seconds of the busiest worker since [`PoolClock::start`] (see
    /// the module doc).
    pub fn busiest(&self, pool: &ThreadPool) -> f64 {
        self.per_worker(pool).into_iter().fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_worker_advances_its_clock_and_an_idle_one_does_not() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let clock = PoolClock::start(&pool);
        // Keep exactly one worker spinning for 50 ms of its own CPU time.
        pool.install(|| {
            let t0 = thread_seconds();
            let mut x = 0u64;
            while thread_seconds() - t0 < 0.05 {
                x = std::hint::black_box(x.wrapping_add(1));
            }
        });
        let w = clock.per_worker(&pool);
        assert_eq!(w.len(), 2);
        if available() {
            let (hi, lo) = (w[0].max(w[1]), w[0].min(w[1]));
            assert!(hi >= 0.05, "the spinning worker ran {hi} s, want >= 0.05");
            // The other worker only ran the two broadcasts and its idle
            // spins: far less than the 50 ms.
            assert!(lo < 0.025, "the idle worker ran {lo} s");
            // Read again later: the busiest worker's clock only grows.
            assert!(clock.busiest(&pool) >= hi);
        } else {
            assert!(w.iter().all(|&s| s == 0.0));
        }
    }
}
