//! Compositing strategies: siblings behind one trait (the IceT
//! convention), each in its own file, each talking only to a
//! [`Communicator`].
pub mod binary_swap;

use crate::partition::{Layout, Rect};
use crate::pixel::Rgba;
use crate::{Communicator, Result};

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
    /// How partial-image pixels travel between stages.
    pub precision: Precision,
}

/// Precision of partial-image pixels on the wire. Compositing itself is
/// always f32; `U16` and `U8` quantize each premultiplied channel before
/// sending (round to nearest) and trade bytes moved for image error (the
/// paper sent 8-bit RGBA; the study measures all three).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    #[default]
    F32,
    U16,
    U8,
}

impl Precision {
    /// Every precision, finest first.
    pub const ALL: [Precision; 3] = [Precision::F32, Precision::U16, Precision::U8];
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::U16 => "u16",
            Precision::U8 => "u8",
        }
    }
    /// Parses f32|u16|u8.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
    /// Bytes per RGBA pixel on the wire.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Precision::F32 => 16,
            Precision::U16 => 8,
            Precision::U8 => 4,
        }
    }
    /// Encodes pixels for sending (F32: their bytes, unchanged).
    pub fn encode(self, px: &[Rgba], out: &mut Vec<u8>) {
        out.clear();
        match self {
            Precision::F32 => out.extend_from_slice(bytemuck::cast_slice(px)),
            Precision::U16 => {
                for p in px {
                    for &v in p {
                        let q = (v.clamp(0.0, 1.0) * 65535.0).round() as u16;
                        out.extend_from_slice(&q.to_le_bytes());
                    }
                }
            }
            Precision::U8 => {
                for p in px {
                    out.extend(p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
                }
            }
        }
    }
    /// Decodes received bytes (exactly `out.len()` pixels).
    pub fn decode(self, bytes: &[u8], out: &mut [Rgba]) {
        debug_assert_eq!(bytes.len(), out.len() * self.bytes_per_pixel());
        match self {
            Precision::F32 => bytemuck::cast_slice_mut::<Rgba, u8>(out).copy_from_slice(bytes),
            Precision::U16 => {
                for (o, c) in out.iter_mut().zip(bytes.chunks_exact(8)) {
                    *o = [0, 1, 2, 3]
                        .map(|k| u16::from_le_bytes([c[2 * k], c[2 * k + 1]]) as f32 / 65535.0);
                }
            }
            Precision::U8 => {
                for (o, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
                    *o = [0, 1, 2, 3].map(|k| c[k] as f32 / 255.0);
                }
            }
        }
    }
}

/// A compositing strategy.
pub trait Compositor {
    /// Name for stats and CLI.
    fn name(&self) -> &'static str;
    /// Composites `img` (pw×ph, premultiplied RGBA, row-major) with the
    /// partner ranks. On return the rank holds the final pixels of the
    /// returned region of its partial image, in place in `img`. Traffic
    /// is counted by the caller ([`crate::counting::Counting`]), never
    /// here.
    fn composite(
        &self,
        comm: &dyn Communicator,
        plan: &CompositePlan,
        img: &mut [Rgba],
    ) -> Result<Rect>;
}
