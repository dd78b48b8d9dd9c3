//! The in-process backend: ranks are threads, messages are byte vectors on
//! channels. The default backend; needs no MPI.
//!
//! A rank whose thread fails drops its channel ends, so a peer waiting on
//! it gets [`CommError::PeerGone`] instead of hanging; a receive also gives
//! up after [`RECV_TIMEOUT`].
use crate::{CommError, Communicator, Result};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::Duration;

/// Longest a receive waits before reporting the peer as hung.
pub const RECV_TIMEOUT: Duration = Duration::from_secs(600);

/// Most in-process ranks: each is a thread and every pair a channel (N²
/// of them), so beyond this an in-process world would exhaust memory or
/// threads before a frame starts; larger worlds are what MPI is for.
pub const MAX_RANKS: usize = 1024;

/// One rank's end of the in-process network.
pub struct LocalComm {
    rank: usize,
    to: Vec<Sender<Vec<u8>>>,
    from: Vec<Receiver<Vec<u8>>>,
}

impl LocalComm {
    /// Creates the communicators of an n-rank world, one per thread
    /// (1 ≤ n ≤ [`MAX_RANKS`]).
    pub fn world(n: usize) -> Result<Vec<LocalComm>> {
        if n == 0 || n > MAX_RANKS {
            return Err(CommError::Partition(format!(
                "{n} in-process ranks: between 1 and {MAX_RANKS} run in one process (each is a thread); run more under mpirun"
            )));
        }
        // chans[from][to]
        let mut senders: Vec<Vec<Option<Sender<Vec<u8>>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        let mut receivers: Vec<Vec<Option<Receiver<Vec<u8>>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        for (from, row) in senders.iter_mut().enumerate() {
            for (to, slot) in row.iter_mut().enumerate() {
                let (s, r) = channel();
                *slot = Some(s);
                receivers[to][from] = Some(r);
            }
        }
        Ok(senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (s, r))| LocalComm {
                rank,
                to: s.into_iter().map(|x| x.expect("filled above")).collect(),
                from: r.into_iter().map(|x| x.expect("filled above")).collect(),
            })
            .collect())
    }
}

impl Communicator for LocalComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.to.len()
    }
    fn send(&self, to: usize, data: &[u8]) -> Result<()> {
        // Copy 1 of 2 per message: the bytes move into the channel (copy 2
        // is into the receiver's buffer, in `recv`).
        self.to[to]
            .send(data.to_vec())
            .map_err(|_| CommError::PeerGone {
                rank: self.rank,
                peer: to,
            })
    }
    fn recv(&self, from: usize, buf: &mut [u8]) -> Result<()> {
        let msg = self.take(from)?;
        if msg.len() != buf.len() {
            return Err(CommError::Size {
                rank: self.rank,
                from,
                got: msg.len(),
                want: buf.len(),
            });
        }
        // Copy 2 of 2: out of the channel into the caller's buffer.
        buf.copy_from_slice(&msg);
        Ok(())
    }
    fn sendrecv(
        &self,
        send: Option<(usize, Vec<u8>)>,
        recv: Option<(usize, usize)>,
    ) -> Result<Option<Vec<u8>>> {
        // The vector itself moves through the channel: no byte is copied
        // (tests/composite.rs checks the receiver gets the sender's
        // allocation). Channels are unbounded, so sending first cannot
        // deadlock.
        if let Some((to, msg)) = send {
            self.to[to].send(msg).map_err(|_| CommError::PeerGone {
                rank: self.rank,
                peer: to,
            })?;
        }
        let Some((from, max)) = recv else {
            return Ok(None);
        };
        let msg = self.take(from)?;
        if msg.len() > max {
            return Err(CommError::Size {
                rank: self.rank,
                from,
                got: msg.len(),
                want: max,
            });
        }
        Ok(Some(msg))
    }
    fn backend(&self) -> &'static str {
        "local"
    }
}

impl LocalComm {
    /// The next message from a rank, as sent.
    fn take(&self, from: usize) -> Result<Vec<u8>> {
        match self.from[from].recv_timeout(RECV_TIMEOUT) {
            Ok(m) => Ok(m),
            Err(RecvTimeoutError::Disconnected) => Err(CommError::PeerGone {
                rank: self.rank,
                peer: from,
            }),
            Err(RecvTimeoutError::Timeout) => Err(CommError::Rank {
                rank: self.rank,
                msg: format!("no message from rank {from} in {RECV_TIMEOUT:?}"),
            }),
        }
    }
}
