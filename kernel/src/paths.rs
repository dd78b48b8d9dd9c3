//! The three kernel paths behind one entry point, and the sample storage
//! each one reads.
//!
//! - [`KernelPath::Simd`]: [`crate::simd`], packets over bricks (default);
//! - [`KernelPath::Scalar`]: [`crate::march`], one ray at a time over the
//!   linear lattice;
//! - [`KernelPath::Reference`]: [`crate::reference`], f64.
//!
//! A rank file holds either layout; [`Samples::for_path`] converts once per
//! frame when the path needs the other one (bricking a linear lattice for
//! the SIMD path, or unbricking for the scalar and reference paths, which
//! exist to check the fast one and so may pay for a copy).
use crate::bricks::{Blocks, Bricks, BricksBuf, Gradients};
use crate::rankfile::Storage;
use crate::reference::{LatticeField, PixelSet, Scene};
use crate::simd::{Counts, Isa, Packet, Source};
use crate::volume::{Lattice, LatticeBuf};
use crate::{Result, Rgba};

/// Which renderer computes a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    Simd,
    Scalar,
    Reference,
}

impl KernelPath {
    /// Lower-case name, as on the command line and in stats.
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Simd => "simd",
            KernelPath::Scalar => "scalar",
            KernelPath::Reference => "reference",
        }
    }
}

/// How a frame is rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KernelOptions {
    pub path: KernelPath,
    /// Empty-space skipping (SIMD path only; changes no pixel).
    pub skip: bool,
    /// With `skip`: the transparent-cell mask inside kept blocks too
    /// ([`crate::simd::Skip::Cells`]; changes no pixel).
    pub cells: bool,
    /// Brick edge when a linear lattice is bricked in memory; 0 keeps it
    /// linear (blocks of [`LINEAR_BLOCK`] cells for skipping).
    pub brick: usize,
    /// Gathers of the SIMD path.
    pub isa: Isa,
    /// SIMD path: read a precomputed gradient per sample (4× the memory)
    /// instead of central differences on the fly. Off by default; it is
    /// there to measure the trade-off (ARCHITECTURE.md, "Gradients").
    pub precomputed_gradients: bool,
    /// Rays per packet of the SIMD path (changes no pixel).
    pub packet: Packet,
    /// Transparent huge pages for the sample buffers ([`crate::huge`];
    /// process-wide, applied by [`KernelOptions::apply`]; changes no pixel).
    pub huge_pages: bool,
}

impl KernelOptions {
    /// Puts the process-wide parts of these options in force (huge pages
    /// for buffers made from now on): call it before the samples are made.
    pub fn apply(&self) {
        crate::huge::set(self.huge_pages);
    }
}

impl KernelOptions {
    /// Whether a frame with these options passes over transparent cells
    /// ([`crate::cells`]): the SIMD path with skipping and the mask on, on
    /// the fly gradients (the precomputed layout has no mask), 8-bit data
    /// (which the caller knows; 16-bit data has no mask).
    pub fn cell_mask(&self) -> bool {
        self.path == KernelPath::Simd && self.skip && self.cells && !self.precomputed_gradients
    }

    /// The SIMD path's skipping these options ask for.
    pub fn simd_skip(&self) -> crate::simd::Skip {
        use crate::simd::Skip;
        match (self.skip, self.cells) {
            (false, _) => Skip::Off,
            (true, false) => Skip::Blocks,
            (true, true) => Skip::Cells,
        }
    }
}

impl Default for KernelOptions {
    fn default() -> Self {
        KernelOptions {
            path: KernelPath::Simd,
            skip: true,
            cells: true,
            brick: 0,
            isa: Isa::Best,
            precomputed_gradients: false,
            packet: Packet::default(),
            huge_pages: true,
        }
    }
}

/// Block edge of a linear lattice on the SIMD path: the granularity of
/// empty-space skipping. The kernel keeps a coarse level of twice the
/// edge over these blocks, so a lane in a skipped region leaves it in
/// jumps of 16 cells where it can and its visible samples are found at 8
/// (#16: against blocks of 16 alone, 0.84–0.98 of the frame over two
/// runs, README "Fewer loads per sample"; bricks keep their own edge,
/// which their apron makes costly to shrink, and get the coarse level
/// too).
pub const LINEAR_BLOCK: usize = 8;

/// Samples in the layout a path reads.
pub enum Samples<'a> {
    Linear(Lattice<'a>),
    LinearOwned(LatticeBuf),
    LinearBlocks(Blocks<'a>),
    Bricked(Bricks<'a>),
    BrickedOwned(BricksBuf),
    Precomputed(Gradients),
}

impl<'a> Samples<'a> {
    /// Storage as `path` needs it (borrowed when it already is).
    pub fn for_path(s: Storage<'a>, o: &KernelOptions) -> Result<Self> {
        if o.path == KernelPath::Simd && o.precomputed_gradients {
            let g = match s {
                Storage::Linear(l) => Gradients::new(&l, LINEAR_BLOCK)?,
                Storage::Bricked(b) => Gradients::new(&b.to_linear().view(), LINEAR_BLOCK)?,
            };
            return Ok(Samples::Precomputed(g));
        }
        Ok(match (s, o.path) {
            (Storage::Bricked(b), KernelPath::Simd) => Samples::Bricked(b),
            (Storage::Linear(l), KernelPath::Simd) if o.brick == 0 => {
                Samples::LinearBlocks(Blocks::new(l, LINEAR_BLOCK)?)
            }
            (Storage::Linear(l), KernelPath::Simd) => {
                Samples::BrickedOwned(BricksBuf::from_lattice(&l, o.brick)?)
            }
            (Storage::Linear(l), _) => Samples::Linear(l),
            (Storage::Bricked(b), _) => Samples::LinearOwned(b.to_linear()),
        })
    }

    /// The lattice for [`Scene::new`]. For bricks it carries the
    /// description only (no samples): the SIMD path reads the bricks.
    pub fn lattice(&self) -> Lattice<'_> {
        match self {
            Samples::Linear(l) => *l,
            Samples::LinearOwned(l) => l.view(),
            Samples::LinearBlocks(b) => b.lat,
            Samples::Bricked(b) => Lattice::descriptor(b.geom.desc),
            Samples::BrickedOwned(b) => Lattice::descriptor(b.geom.desc),
            Samples::Precomputed(b) => Lattice::descriptor(b.geom.desc),
        }
    }

    /// Bytes held for the samples in this layout (the samples at their
    /// width, and the block tables of two u16 per block).
    pub fn resident_bytes(&self) -> usize {
        let t = |m: &[[u16; 2]]| std::mem::size_of_val(m);
        match self {
            Samples::Linear(l) => l.data.len(),
            Samples::LinearOwned(l) => l.data.len(),
            Samples::LinearBlocks(b) => b.lat.data.len() + t(&b.minmax),
            Samples::Bricked(b) => b.data.len() + t(b.minmax),
            Samples::BrickedOwned(b) => b.data.len() + t(&b.minmax),
            Samples::Precomputed(b) => 4 * b.packed.len() + t(&b.minmax),
        }
    }

    fn source(&self) -> Option<Source<'_>> {
        match self {
            Samples::Bricked(b) => Some(Source::Bricks(*b)),
            Samples::BrickedOwned(b) => Some(Source::Bricks(b.view())),
            Samples::LinearBlocks(b) => Some(Source::Linear(b)),
            Samples::Precomputed(b) => Some(Source::Precomputed(b)),
            _ => None,
        }
    }
}

/// Renders `pixels` of a scene whose lattice came from
/// [`Samples::lattice`] of the same `samples`.
pub fn render(
    o: &KernelOptions,
    scene: &Scene,
    samples: &Samples,
    pixels: &PixelSet,
    out: &mut [Rgba],
) -> Result<Counts> {
    if let Some(src) = samples.source() {
        return crate::simd::render(scene, &src, o.simd_skip(), o.isa, o.packet, pixels, out);
    }
    let lat = samples.lattice();
    Ok(match o.path {
        KernelPath::Reference => {
            let n = crate::reference::render(scene, &LatticeField(lat), pixels, out);
            Counts {
                samples: n,
                evaluated: n,
                cell_skipped: 0,
                rays: pixels.clip_len(),
                shaded: 0,
            }
        }
        _ => crate::march::render(scene, pixels, out),
    })
}
