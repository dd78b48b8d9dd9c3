//! ivr communication: the [`Communicator`] trait (in-process threads or
//! MPI), the partition maths of Garcia & Shen 2002 (groups, Kd split,
//! pixel interleaving, swap and gather schedules), the compositing
//! strategies, RGBA→RGB conversion and gathering.
//!
//! Strategies talk only to [`Communicator`], never to MPI directly (the
//! IceT convention), so the same code runs in-process and under `mpirun`
//! and gives the same bytes.
pub mod counting;
pub mod gather;
pub mod local;
#[cfg(feature = "mpi")]
pub mod mpi_backend;

/// The MPI library of this build (`None` without the `mpi` feature).
pub fn mpi_library() -> Option<String> {
    #[cfg(feature = "mpi")]
    return Some(mpi_backend::library());
    #[cfg(not(feature = "mpi"))]
    None
}
pub mod partition;
pub mod pixel;
pub mod sparse;
pub mod strategy;

/// Errors of the communication layer.
#[derive(Debug, thiserror::Error)]
pub enum CommError {
    #[error("rank {rank}: {msg}")]
    Rank { rank: usize, msg: String },
    #[error("rank {rank}: message from rank {from} has {got} bytes, expected {want}")]
    Size {
        rank: usize,
        from: usize,
        got: usize,
        want: usize,
    },
    #[error("rank {rank}: rank {peer} is gone (it failed or exited)")]
    PeerGone { rank: usize, peer: usize },
    #[error("bad partition: {0}")]
    Partition(String),
    #[error("malformed message: {0}")]
    Malformed(String),
}

/// Result with [`CommError`].
pub type Result<T> = std::result::Result<T, CommError>;

/// Point-to-point messaging between ranks. Messages between one ordered
/// pair of ranks arrive in the order they were sent; every receive knows
/// the exact length it expects (the schedules are pure functions, so both
/// sides compute it), and a length mismatch is an error, not a truncation.
pub trait Communicator {
    /// This rank's id, 0..size.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Sends bytes to a rank. May return before the peer receives.
    fn send(&self, to: usize, data: &[u8]) -> Result<()>;
    /// Receives exactly `buf.len()` bytes from a rank.
    fn recv(&self, from: usize, buf: &mut [u8]) -> Result<()>;
    /// One step of a compositing round: sends `send` (peer, message) and
    /// receives one message of at most `max` bytes from `recv` (peer,
    /// max), either side optional, without deadlock whatever the peers do
    /// in the same step. Messages are owned: the in-process backend hands
    /// the vector itself to the receiver (no byte is copied), MPI sends
    /// it from where it lies. A message longer than `max` is
    /// [`CommError::Size`].
    fn sendrecv(
        &self,
        send: Option<(usize, Vec<u8>)>,
        recv: Option<(usize, usize)>,
    ) -> Result<Option<Vec<u8>>>;
    /// "local" or "mpi".
    fn backend(&self) -> &'static str;
    /// Wait for messages without spinning a core (MPI's blocking calls
    /// busy-poll): on while another thread of this rank renders beside
    /// the compositing (overlap, #10), so the waiting thread does not take
    /// the render's core. In process, waits already sleep in the channel.
    fn wait_politely(&self, _on: bool) {}
    /// Waits until every rank has arrived. Built on send/recv so a dead
    /// peer is an error, not a hang.
    fn barrier(&self) -> Result<()> {
        let mut b = [0u8; 1];
        if self.rank() == 0 {
            for r in 1..self.size() {
                self.recv(r, &mut b)?;
            }
            for r in 1..self.size() {
                self.send(r, &b)?;
            }
        } else {
            self.send(0, &b)?;
            self.recv(0, &mut b)?;
        }
        Ok(())
    }
}
