//! The MPI backend (cargo feature `mpi`, rsmpi without its libffi-based
//! user operations). Messages are sent from the vectors where they lie:
//! ivr copies nothing on the way; MPI's own transport (shared memory or
//! network) copies as it does, and a receive allocates the vector it
//! hands back.
use crate::{CommError, Communicator, Result};
use mpi::datatype::Equivalence as _;
use mpi::point_to_point::{Destination as _, Source as _};
use mpi::topology::Communicator as _;
use mpi::topology::SimpleCommunicator;

/// A rank of `MPI_COMM_WORLD`.
pub struct MpiComm {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    /// Wait by polling and sleeping instead of in MPI's blocking calls
    /// (which spin a core): see [`Communicator::wait_politely`].
    polite: std::sync::atomic::AtomicBool,
}

/// How a polite wait backs off: a few yields (a message that is nearly
/// there costs no sleep), then sleeps of this long, so a waiting rank
/// uses almost no CPU and answers within tens of microseconds.
const POLITE_YIELDS: u32 = 64;
const POLITE_SLEEP: std::time::Duration = std::time::Duration::from_micros(20);

/// One step of a polite wait.
fn back_off(tries: &mut u32) {
    *tries += 1;
    if *tries <= POLITE_YIELDS {
        std::thread::yield_now();
    } else {
        std::thread::sleep(POLITE_SLEEP);
    }
}

/// How long a rank waits between writing its error and `MPI_Abort`:
/// MPICH's Hydra tears the job down at the abort and dropped the error
/// line a rank had just written to stderr (`tests/mpi.rs` saw an empty
/// output once in CI); OpenMPI forwarded it. A tenth of a second is
/// nothing beside a job that is ending anyway.
pub const ABORT_GRACE: std::time::Duration = std::time::Duration::from_millis(100);

/// The MPI universe; finalizes MPI when dropped.
pub struct MpiUniverse(pub mpi::environment::Universe);

/// The MPI library this binary is linked with, as it names itself (the
/// first line of `MPI_Get_library_version`, which the standard allows
/// before `MPI_Init`): "Open MPI v4.1.4, ..." or "MPICH Version: 4.0.2".
pub fn library() -> String {
    mpi::environment::library_version()
        .map(|v| v.lines().next().unwrap_or("").trim().to_string())
        .unwrap_or_else(|_| "an MPI library whose version is not UTF-8".into())
}

/// True when this process was started by an MPI launcher.
pub fn launched_by_mpirun() -> bool {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_RANK",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .any(|v| std::env::var_os(v).is_some())
}

/// Initializes MPI (funneled: only the main thread calls MPI; rayon
/// workers never do) and installs a panic hook that aborts the whole job,
/// so a failing rank never leaves the others waiting forever.
pub fn init() -> Result<(MpiUniverse, MpiComm)> {
    let (universe, _threading) = mpi::initialize_with_threading(mpi::Threading::Funneled)
        .ok_or_else(|| CommError::Rank {
            rank: 0,
            msg: "MPI is already initialized".into(),
        })?;
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        prev(info);
        eprintln!("ivr: rank {rank} panicked; aborting the MPI job");
        std::thread::sleep(ABORT_GRACE);
        // Safety: MPI_Abort on MPI_COMM_WORLD is callable from any thread
        // once MPI is initialized, and it does not return.
        unsafe {
            mpi::ffi::MPI_Abort(mpi::ffi::RSMPI_COMM_WORLD, 3);
        }
    }));
    Ok((
        MpiUniverse(universe),
        MpiComm {
            world,
            rank,
            size,
            polite: false.into(),
        },
    ))
}

/// Fault injection for `tests/mpi.rs` (issue #15): with
/// `IVR_TEST_LONG_MESSAGE_RANK=R` in its environment, rank R sends its first
/// compositing message 1 MiB longer than it should, so the test can
/// show that the receiver names the size instead of MPI failing with
/// MPI_ERR_TRUNCATE. Read once; no effect without the variable.
fn long_message_fault(rank: usize) -> bool {
    use std::sync::atomic::{AtomicBool, Ordering};
    static ARMED: std::sync::OnceLock<AtomicBool> = std::sync::OnceLock::new();
    let armed = ARMED.get_or_init(|| {
        let r = std::env::var("IVR_TEST_LONG_MESSAGE_RANK").ok();
        AtomicBool::new(r.and_then(|v| v.parse::<usize>().ok()) == Some(rank))
    });
    armed.swap(false, Ordering::Relaxed)
}

impl MpiComm {
    fn is_polite(&self) -> bool {
        self.polite.load(std::sync::atomic::Ordering::Relaxed)
    }
    /// The status of the next message from `p`, waiting for it.
    fn probe(&self, p: &mpi::topology::Process<'_>) -> mpi::point_to_point::Status {
        if !self.is_polite() {
            return p.probe();
        }
        let mut tries = 0;
        loop {
            if let Some(st) = p.immediate_probe() {
                return st;
            }
            back_off(&mut tries);
        }
    }
    /// The next message from `p`, matched (no other receive can take it).
    fn matched_probe(
        &self,
        p: &mpi::topology::Process<'_>,
    ) -> (mpi::point_to_point::Message, mpi::point_to_point::Status) {
        if !self.is_polite() {
            return p.matched_probe();
        }
        let mut tries = 0;
        loop {
            if let Some(m) = p.immediate_matched_probe() {
                return m;
            }
            back_off(&mut tries);
        }
    }
    /// Aborts every rank of the job with an exit code, after
    /// [`ABORT_GRACE`] so the launcher has forwarded what this rank wrote.
    pub fn abort(&self, code: i32) -> ! {
        std::thread::sleep(ABORT_GRACE);
        self.world.abort(code)
    }
}

impl Communicator for MpiComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn send(&self, to: usize, data: &[u8]) -> Result<()> {
        self.world.process_at_rank(to as i32).send(data);
        Ok(())
    }
    fn recv(&self, from: usize, buf: &mut [u8]) -> Result<()> {
        let p = self.world.process_at_rank(from as i32);
        // Probe first: receiving a longer message than the buffer is an
        // MPI fatal error (MPI_ERR_TRUNCATE), not an error ivr could name.
        let want = self.probe(&p).count(u8::equivalent_datatype()) as usize;
        if want != buf.len() {
            return Err(CommError::Size {
                rank: self.rank,
                from,
                got: want,
                want: buf.len(),
            });
        }
        let st = p.receive_into(buf);
        let got = st.count(u8::equivalent_datatype()) as usize;
        if got != buf.len() {
            return Err(CommError::Size {
                rank: self.rank,
                from,
                got,
                want: buf.len(),
            });
        }
        Ok(())
    }
    fn sendrecv(
        &self,
        send: Option<(usize, Vec<u8>)>,
        recv: Option<(usize, usize)>,
    ) -> Result<Option<Vec<u8>>> {
        // The send is immediate and waited for after the receive, so two
        // ranks that send to each other in the same step cannot deadlock
        // whatever MPI's eager limit is. The message goes out from the
        // vector where it lies; the receive is sized by a matched probe,
        // so a longer message is an error ivr names, not MPI_ERR_TRUNCATE.
        let rank = self.rank;
        let mut send = send;
        if let Some((_, msg)) = &mut send {
            if long_message_fault(rank) {
                // Longer than any receiver's bound at the test's image size
                // (a sparse message's bound assumes its worst run count).
                msg.resize(msg.len() + (1 << 20), 0);
            }
        }
        // MPI counts in i32: a longer message is an error ivr names.
        if let Some((to, msg)) = &send {
            if msg.len() > i32::MAX as usize {
                return Err(CommError::Size {
                    rank,
                    from: *to,
                    got: msg.len(),
                    want: i32::MAX as usize,
                });
            }
        }
        mpi::request::scope(|scope| {
            let req = send.as_ref().map(|(to, msg)| {
                self.world
                    .process_at_rank(*to as i32)
                    .immediate_send(scope, &msg[..])
            });
            let got = match recv {
                None => Ok(None),
                Some((from, max)) => {
                    let p = self.world.process_at_rank(from as i32);
                    let (msg, st) = self.matched_probe(&p);
                    let n = st.count(u8::equivalent_datatype()) as usize;
                    // Refused before anything is allocated for it (the job
                    // then ends: a rank that returns an error aborts it).
                    if n > max {
                        // The matched message is left unreceived: rsmpi's
                        // Message panics when dropped unreceived, and a
                        // receive would need its n bytes. The job ends on
                        // this error, so the handle is forgotten.
                        std::mem::forget(msg);
                        Err(CommError::Size {
                            rank,
                            from,
                            got: n,
                            want: max,
                        })
                    } else {
                        let mut buf = vec![0u8; n];
                        msg.matched_receive_into(&mut buf[..]);
                        Ok(Some(buf))
                    }
                }
            };
            if let Some(mut r) = req {
                if self.is_polite() {
                    let mut tries = 0;
                    while let Err(again) = r.test() {
                        r = again;
                        back_off(&mut tries);
                    }
                } else {
                    r.wait();
                }
            }
            got
        })
    }
    fn backend(&self) -> &'static str {
        "mpi"
    }
    fn wait_politely(&self, on: bool) {
        self.polite.store(on, std::sync::atomic::Ordering::Relaxed);
    }
}
