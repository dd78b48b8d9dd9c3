//! Compositing strategies (Garcia & Shen 2002, 3.7): siblings behind one
//! trait (the IceT convention), each in its own file, each talking only
//! to a [`Communicator`].
//!
//! Binary swap, radix-k and direct send are one family (Peterka et al.
//! 2009): rounds in which k ranks split the region they share into k
//! bands of rows and each keeps one, receiving that band from the other
//! k − 1 ([`round`]). A strategy is the list of k per round
//! ([`Schedule`]): all 2 for binary swap (with folding when G is not a
//! power of two, as IceT's bswap does), factors of G near a "magic k" for
//! radix-k, one round of G for direct send. Ranks take their places in
//! the rounds by their position in this view's front-to-back order, so
//! each band always holds a run of neighbours in depth order and `over`
//! is applied in order, for any G and any Kd tree.
//!
//! # References
//! K.-L. Ma, J. S. Painter, C. D. Hansen, M. F. Krogh. Parallel volume
//! rendering using binary-swap image composition. IEEE CG&A 14(4), 1994.
//! T. Peterka, D. Goodell, R. Ross, H.-W. Shen, R. Thakur. A configurable
//! algorithm for parallel image-compositing applications. SC 2009.
pub mod binary_swap;
pub mod direct_send;
pub mod radix_k;
pub mod reference;
pub mod round;

use crate::partition::Rect;
use crate::pixel::Rgba;
use crate::sparse::Tile;
use crate::{Communicator, Result};
pub use round::Schedule;

/// What a rank needs to know to composite its partial image with the
/// ranks of the other groups that share its local id (3.7).
#[derive(Clone, Debug)]
pub struct CompositePlan {
    /// The ranks that composite together (one per group, all with this
    /// rank's local id), front to back for this view.
    pub order: Vec<usize>,
    /// This rank's place in `order`.
    pub me: usize,
    /// Partial image size.
    pub pw: u32,
    pub ph: u32,
    /// How partial-image pixels travel between ranks.
    pub precision: Precision,
}

/// The range a quantized wire covers, per channel: premultiplied colour
/// up to 1.25, opacity up to 1. Colour can exceed opacity, and 1: a
/// specular highlight adds light that opacity does not scale (the
/// kernel's Phong model, ambient 0.2 + diffuse 0.7 + specular 0.2,
/// reaches 1.1·α), and clamping it to 1 before it was blended behind a
/// translucent front changed a highlight pixel by 5 levels (hipip, N = 8,
/// 512², u16 and u8). A wider range costs u8 precision: with 2, u8 was off
/// by 3 levels where 1.25 gives 2 (hipip, shockwave, skull, N = 8).
pub const WIRE_RANGE: Rgba = [1.25, 1.25, 1.25, 1.0];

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
    /// The default of a backend ("local" or "mpi"): in process no byte
    /// travels, so quantizing is pure cost and f32 is faster (and exact);
    /// under MPI u8 moves a quarter of the bytes and composites faster
    /// even over shared memory (`ivr bench composite`, README
    /// "Compositing"), for at most 2 levels of the final image (the study).
    pub fn default_for(backend: &str) -> Precision {
        if backend == "local" {
            Precision::F32
        } else {
            Precision::U8
        }
    }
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
    /// Writes one pixel as it travels into `out` (exactly
    /// [`Precision::bytes_per_pixel`] bytes): F32 its bytes, unchanged;
    /// U16 and U8 each channel clamped to [0, `WIRE_RANGE`], scaled and
    /// rounded half up, four at once.
    #[inline(always)]
    pub fn write(self, p: &Rgba, out: &mut [u8]) {
        use wide::f32x4;
        let range = f32x4::from(WIRE_RANGE);
        let q = |scale: f32| {
            (f32x4::from(*p).fast_max(f32x4::ZERO).fast_min(range) * (f32x4::splat(scale) / range)
                + 0.5)
                .fast_trunc_int()
                .to_array()
        };
        match self {
            Precision::F32 => out.copy_from_slice(bytemuck::bytes_of(p)),
            Precision::U16 => {
                for (o, v) in out.chunks_exact_mut(2).zip(q(65535.0)) {
                    o.copy_from_slice(&(v as u16).to_le_bytes());
                }
            }
            Precision::U8 => {
                let v = q(255.0);
                out.copy_from_slice(&[v[0] as u8, v[1] as u8, v[2] as u8, v[3] as u8]);
            }
        }
    }
}

/// The strategies, as the command line names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Strategy {
    BinarySwap,
    /// The default: the fastest where the strategies differ (N = 64 in
    /// process), the same schedule as direct send at N = 8 (README,
    /// "Compositing").
    #[default]
    RadixK,
    DirectSend,
}

impl Strategy {
    /// Every strategy.
    pub const ALL: [Strategy; 3] = [Strategy::BinarySwap, Strategy::RadixK, Strategy::DirectSend];
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        self.compositor().name()
    }
    /// Parses binary-swap|radix-k|direct-send.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
    /// The strategy itself.
    pub fn compositor(self) -> &'static dyn Compositor {
        match self {
            Strategy::BinarySwap => &binary_swap::BinarySwap,
            Strategy::RadixK => &radix_k::RadixK {
                magic_k: radix_k::MAGIC_K,
            },
            Strategy::DirectSend => &direct_send::DirectSend,
        }
    }
}

/// A compositing strategy.
pub trait Compositor: Sync {
    /// Name for stats and CLI.
    fn name(&self) -> &'static str;
    /// Its rounds for G ranks.
    fn schedule(&self, g: usize) -> Schedule;
    /// Composites `tile` (this rank's partial image, premultiplied RGBA)
    /// with the ranks of `plan.order`. Returns the final pixels of the
    /// band this rank ends with ([`Schedule::final_band`]), everything
    /// else of the band transparent. Traffic is counted by the caller
    /// ([`crate::counting::Counting`]), never here.
    fn composite(&self, comm: &dyn Communicator, plan: &CompositePlan, tile: Tile) -> Result<Tile> {
        self.schedule(plan.order.len()).run(comm, plan, tile)
    }
}

/// The whole partial image of a plan.
pub fn full(plan: &CompositePlan) -> Rect {
    Rect::of_size(plan.pw, plan.ph)
}
