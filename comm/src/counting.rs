//! Traffic counted in one place. IceT counts bytes in its communication
//! layer, never in its strategies; so does ivr: a stage wraps its
//! communicator in [`Counting`], hands the wrapper to the strategy (or the
//! gather), and reads [`Traffic`] afterwards. A strategy cannot forget to
//! count a message, and two strategies are always counted the same way.
use crate::{Communicator, Result};
use std::cell::{Cell, RefCell};
use std::time::Instant;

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

/// One message exchange seen by [`Counting::logged`]: a send, a receive
/// or a sendrecv step, with its peers, bytes and when it ran (seconds
/// after the log's epoch). The timeline of `--trace` draws them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exchange {
    /// Peer sent to, if any.
    pub to: Option<usize>,
    /// Peer received from, if any.
    pub from: Option<usize>,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub t0: f64,
    pub t1: f64,
}

/// A communicator that counts what passes through it. Barriers are
/// passed to the inner communicator and not counted: they are
/// synchronisation, not payload.
pub struct Counting<'a> {
    inner: &'a dyn Communicator,
    traffic: Cell<Traffic>,
    /// Every exchange with its time, when asked for (`logged`).
    log: Option<(Instant, RefCell<Vec<Exchange>>)>,
}

impl<'a> Counting<'a> {
    /// Wraps a communicator with all counters at zero.
    pub fn new(inner: &'a dyn Communicator) -> Self {
        Counting {
            inner,
            traffic: Cell::new(Traffic::default()),
            log: None,
        }
    }
    /// Counts and also logs every exchange, timed from `epoch`.
    pub fn logged(inner: &'a dyn Communicator, epoch: Instant) -> Self {
        Counting {
            log: Some((epoch, RefCell::new(Vec::new()))),
            ..Counting::new(inner)
        }
    }
    /// The exchanges logged so far (empty unless `logged`).
    pub fn exchanges(&self) -> Vec<Exchange> {
        self.log
            .as_ref()
            .map(|(_, l)| l.borrow().clone())
            .unwrap_or_default()
    }
    fn now(&self) -> f64 {
        self.log
            .as_ref()
            .map_or(0.0, |(e, _)| e.elapsed().as_secs_f64())
    }
    fn note(&self, e: Exchange) {
        if let Some((_, l)) = &self.log {
            l.borrow_mut().push(e);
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
        let t0 = self.now();
        self.inner.send(to, data)?;
        self.sent(data.len());
        self.note(Exchange {
            to: Some(to),
            from: None,
            bytes_sent: data.len() as u64,
            bytes_received: 0,
            t0,
            t1: self.now(),
        });
        Ok(())
    }
    fn recv(&self, from: usize, buf: &mut [u8]) -> Result<()> {
        let t0 = self.now();
        self.inner.recv(from, buf)?;
        self.received(buf.len());
        self.note(Exchange {
            to: None,
            from: Some(from),
            bytes_sent: 0,
            bytes_received: buf.len() as u64,
            t0,
            t1: self.now(),
        });
        Ok(())
    }
    fn sendrecv(
        &self,
        send: Option<(usize, Vec<u8>)>,
        recv: Option<(usize, usize)>,
    ) -> Result<Option<Vec<u8>>> {
        let t0 = self.now();
        let (to, n) = (send.as_ref().map(|s| s.0), send.as_ref().map(|s| s.1.len()));
        let got = self.inner.sendrecv(send, recv)?;
        if let Some(n) = n {
            self.sent(n);
        }
        if let Some(m) = &got {
            self.received(m.len());
        }
        // A step that neither sends nor receives (both bands empty) is no
        // exchange.
        if to.is_none() && recv.is_none() {
            return Ok(got);
        }
        self.note(Exchange {
            to,
            from: recv.map(|r| r.0),
            bytes_sent: n.unwrap_or(0) as u64,
            bytes_received: got.as_ref().map_or(0, |m| m.len() as u64),
            t0,
            t1: self.now(),
        });
        Ok(got)
    }
    fn backend(&self) -> &'static str {
        self.inner.backend()
    }
    fn barrier(&self) -> Result<()> {
        self.inner.barrier()
    }
    fn wait_politely(&self, on: bool) {
        self.inner.wait_politely(on)
    }
}
