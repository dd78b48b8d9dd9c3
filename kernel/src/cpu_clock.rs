//! The CPU time of a render (#14): what the pool's workers spent running,
//! from their thread CPU clocks, beside the wall clock.
//!
//! A rank's render time is what a frame waits for, and `--rebalance time`
//! moves the Kd planes by it. In process the ranks take turns on the
//! machine's cores as if each had its own node, but the wall clock of a
//! turn also counts time no node of the rank's own would lose: a worker
//! whose virtual CPU the hypervisor gave to another guest, or that was
//! descheduled for another process. A thread's CPU clock
//! (`CLOCK_THREAD_CPUTIME_ID`) advances only while the thread runs; on a
//! Linux guest with steal-time accounting (`CONFIG_PARAVIRT_TIME_ACCOUNTING`)
//! it also leaves out the time the hypervisor ran someone else.
//!
//! The render's CPU time is the workers' CPU seconds **shared among
//! them** (their sum over their number). Every band of pixels is a job of
//! its own ([`crate::march::for_each_tile`]), so while one worker is off
//! its CPU the others take its bands: the busiest worker's time would
//! still hold half of that absence (2 workers), the share holds none of
//! it. The share is the render's time on cores of its own up to the last
//! band's tail, where a worker that has run out of bands waits (rayon's
//! workers spin a little before they sleep, and spinning is CPU time, so
//! the share can exceed the wall time by that little).
//! `scripts/clock_gap.py` prints, from the stats of a run, how far the
//! two clocks are apart and how much each varies from frame to frame.
//! Where the clock cannot be read ([`available`] false: not Unix, or a
//! read failed) the reading is 0 and callers use the wall clock.
use rayon::ThreadPool;

/// CPU seconds the calling thread has run so far; None where the clock
/// cannot be read.
pub fn thread_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = std::mem::MaybeUninit::<libc::timespec>::uninit();
        // Safety: clock_gettime writes one whole timespec through a
        // pointer to this live, writable local; CLOCK_THREAD_CPUTIME_ID
        // names the calling thread's clock and needs no other state. The
        // value is read only when the call reports success (0), that is
        // when it was written.
        let ok =
            unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, ts.as_mut_ptr()) } == 0;
        ok.then(|| {
            // Safety: written by the successful call above.
            let ts = unsafe { ts.assume_init() };
            ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
        })
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Whether thread CPU clocks can be read here.
pub fn available() -> bool {
    thread_seconds().is_some()
}

/// The CPU clocks of a pool's workers at one moment, to measure what they
/// ran since. Taking it runs a clock read on every worker (a rayon
/// broadcast), so it also wakes the pool before the work is timed.
pub struct PoolClock {
    start: Vec<Option<f64>>,
}

impl PoolClock {
    /// Reads every worker's clock.
    pub fn start(pool: &ThreadPool) -> Self {
        PoolClock {
            start: pool.broadcast(|_| thread_seconds()),
        }
    }

    /// CPU seconds each worker ran since [`PoolClock::start`], in worker
    /// order (a broadcast: call it after the timed work, outside its wall
    /// clock); None if any clock could not be read.
    pub fn per_worker(&self, pool: &ThreadPool) -> Option<Vec<f64>> {
        pool.broadcast(|_| thread_seconds())
            .iter()
            .zip(&self.start)
            .map(|(now, then)| Some((now.as_ref()? - then.as_ref()?).max(0.0)))
            .collect()
    }

    /// The workers' CPU seconds since [`PoolClock::start`], shared among
    /// them (see the module doc); 0 if a clock could not be read.
    pub fn shared(&self, pool: &ThreadPool) -> f64 {
        match self.per_worker(pool) {
            Some(w) if !w.is_empty() => w.iter().sum::<f64>() / w.len() as f64,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_busy_worker_advances_its_clock_and_an_idle_one_does_not() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        if !available() {
            // No clock: every reading is absent and the share 0.
            let clock = PoolClock::start(&pool);
            assert!(clock.per_worker(&pool).is_none());
            assert_eq!(clock.shared(&pool), 0.0);
            return;
        }
        let clock = PoolClock::start(&pool);
        // Keep exactly one worker spinning for 50 ms of its own CPU time
        // (bounded by 10 s of wall time, should that clock stall).
        pool.install(|| {
            let (t0, w0) = (thread_seconds().unwrap(), Instant::now());
            let mut x = 0u64;
            while thread_seconds().unwrap() - t0 < 0.05 && w0.elapsed() < Duration::from_secs(10) {
                x = std::hint::black_box(x.wrapping_add(1));
            }
        });
        let w = clock.per_worker(&pool).unwrap();
        assert_eq!(w.len(), 2);
        let (hi, lo) = (w[0].max(w[1]), w[0].min(w[1]));
        assert!(hi >= 0.05, "the spinning worker ran {hi} s, want >= 0.05");
        // The other worker only ran the two broadcasts and its idle
        // spins: far less than the 50 ms.
        assert!(lo < 0.025, "the idle worker ran {lo} s");
        // The share is the mean of the two, read again later: the clocks
        // only grow.
        assert!(clock.shared(&pool) >= (hi + lo) / 2.0);
    }
}
