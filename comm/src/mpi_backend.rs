//! The MPI backend (cargo feature `mpi`, rsmpi without its libffi-based
//! user operations). Pixel buffers are sent as the byte slices they are
//! (bytemuck casts upstream): ivr packs and copies nothing; MPI's own
//! transport (shared memory or network) copies as it does.
use crate::{CommError, Communicator, Result};
use mpi::datatype::Equivalence as _;
use mpi::point_to_point as p2p;
use mpi::point_to_point::{Destination as _, Source as _};
use mpi::topology::Communicator as _;
use mpi::topology::SimpleCommunicator;

/// A rank of `MPI_COMM_WORLD`.
pub struct MpiComm {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
}

/// The MPI universe; finalizes MPI when dropped.
pub struct MpiUniverse(pub mpi::environment::Universe);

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
        // Safety: MPI_Abort on MPI_COMM_WORLD is callable from any thread
        // once MPI is initialized, and it does not return.
        unsafe {
            mpi::ffi::MPI_Abort(mpi::ffi::RSMPI_COMM_WORLD, 3);
        }
    }));
    Ok((MpiUniverse(universe), MpiComm { world, rank, size }))
}

impl MpiComm {
    /// Aborts every rank of the job with an exit code.
    pub fn abort(&self, code: i32) -> ! {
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
        let want = p.probe().count(u8::equivalent_datatype()) as usize;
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
    fn exchange(&self, peer: usize, send: &[u8], recv: &mut [u8]) -> Result<()> {
        let p = self.world.process_at_rank(peer as i32);
        let st = p2p::send_receive_into(send, &p, recv, &p);
        let got = st.count(u8::equivalent_datatype()) as usize;
        if got != recv.len() {
            return Err(CommError::Size {
                rank: self.rank,
                from: peer,
                got,
                want: recv.len(),
            });
        }
        Ok(())
    }
    fn backend(&self) -> &'static str {
        "mpi"
    }
}
