//! Traffic counted in one place. IceT counts bytes in its communication
//! layer, never in its strategies; so does ivr: a stage wraps its
//! communicator in [`Counting`], hands the wrapper to the strategy (or the
//! gather), and reads [`Traffic`] afterwards. A strategy cannot forget to
//! count a message, and two strategies are always counted the same way.
use crate::{Communicator, Result};
use std::cell::Cell;

/// Bytes and messages that crossed a communicator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    pub bytes_sent: u64,
    pub messages_sent: u64,
    pub bytes_received: u64,
    pub messages_received: u64,
}

impl std::ops::Add for Traffic {
    type Output = Traffic;
    fn add(self, o: Traffic) -> Traffic {
        Traffic {
            bytes_sent: self.bytes_sent + o.bytes_sent,
            messages_sent: self.messages_sent + o.messages_sent,
            bytes_received: self.bytes_received + o.bytes_received,
            messages_received: self.messages_received + o.messages_received,
        }
    }
}

/// A communicator that counts what passes through it. Barriers are
/// passed to the inner communicator and not counted: they are
/// synchronisation, not payload.
pub struct Counting<'a> {
    inner: &'a dyn Communicator,
    traffic: Cell<Traffic>,
}

impl<'a> Counting<'a> {
    /// Wraps a communicator with all counters at zero.
    pub fn new(inner: &'a dyn Communicator) -> Self {
        Counting {
            inner,
            traffic: Cell::new(Traffic::default()),
        }
    }
    /// What has been counted so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic.get()
    }
    fn sent(&self, bytes: usize) {
        let mut t = self.traffic.get();
        t.bytes_sent += bytes as u64;
        t.messages_sent += 1;
        self.traffic.set(t);
    }
    fn received(&self, bytes: usize) {
        let mut t = self.traffic.get();
        t.bytes_received += bytes as u64;
        t.messages_received += 1;
        self.traffic.set(t);
    }
}

impl Communicator for Counting<'_> {
    fn rank(&self) -> usize {
        self.inner.rank()
    }
    fn size(&self) -> usize {
        self.inner.size()
    }
    fn send(&self, to: usize, data: &[u8]) -> Result<()> {
        self.inner.send(to, data)?;
        self.sent(data.len());
        Ok(())
    }
    fn recv(&self, from: usize, buf: &mut [u8]) -> Result<()> {
        self.inner.recv(from, buf)?;
        self.received(buf.len());
        Ok(())
    }
    fn sendrecv(
        &self,
        send: Option<(usize, Vec<u8>)>,
        recv: Option<(usize, usize)>,
    ) -> Result<Option<Vec<u8>>> {
        let n = send.as_ref().map(|s| s.1.len());
        let got = self.inner.sendrecv(send, recv)?;
        if let Some(n) = n {
            self.sent(n);
        }
        if let Some(m) = &got {
            self.received(m.len());
        }
        Ok(got)
    }
    fn backend(&self) -> &'static str {
        self.inner.backend()
    }
    fn barrier(&self) -> Result<()> {
        self.inner.barrier()
    }
}
