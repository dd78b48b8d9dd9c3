//! Compositing strategies: siblings behind one trait (the IceT
//! convention), each in its own file, each talking only to a
//! [`Communicator`].
pub mod binary_swap;

use crate::partition::{Layout, Rect};
use crate::{Communicator, Result};
use kernel::Rgba;

/// What a rank needs to know to composite its partial image with the
/// ranks of the other groups that share its local id (3.7).
#[derive(Clone, Debug)]
pub struct CompositePlan {
    pub layout: Layout,
    /// This rank's group and local id.
    pub group: usize,
    pub local: usize,
    /// Partial image size.
    pub pw: u32,
    pub ph: u32,
    /// First split dimension is x (the full volume's projected box is at
    /// least as wide as tall).
    pub x_first: bool,
    /// Per stage: is this rank's side of the stage's Kd plane nearer the
    /// eye? Decides the order of `over`.
    pub in_front: Vec<bool>,
}

/// Timing and traffic of one rank's compositing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CompositeStats {
    pub stages: u32,
    pub bytes_sent: u64,
    pub seconds: f64,
}

/// A compositing strategy.
pub trait Compositor {
    /// Name for stats and CLI.
    fn name(&self) -> &'static str;
    /// Composites `img` (pw×ph, premultiplied RGBA, row-major) with the
    /// partner ranks. On return the rank holds the final pixels of the
    /// returned region of its partial image, in place in `img`.
    fn composite(
        &self,
        comm: &dyn Communicator,
        plan: &CompositePlan,
        img: &mut [Rgba],
    ) -> Result<(Rect, CompositeStats)>;
}

/// Front-to-back `over` of premultiplied colours: front + (1 − α_front)·back.
#[inline(always)]
pub fn over(front: Rgba, back: Rgba) -> Rgba {
    let t = 1.0 - front[3];
    [
        front[0] + t * back[0],
        front[1] + t * back[1],
        front[2] + t * back[2],
        front[3] + t * back[3],
    ]
}
