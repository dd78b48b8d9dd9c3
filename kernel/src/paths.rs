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
//! exist to check the fast one and so may pay for a copy), and builds what
//! the path derives from the samples (the linear block table, precomputed
//! gradients); [`Samples::for_path_kept`] keeps those for the next frame of
//! the same share ([`Tables`]).
use crate::bricks::{Blocks, BrickGeom, Bricks, BricksBuf, Gradients};
use crate::rankfile::Storage;
use crate::reference::{LatticeField, PixelSet, Scene};
use crate::simd::{Counts, Isa, Packet, Source};
use crate::volume::LatticeDesc;
use crate::volume::{Lattice, LatticeBuf};
use crate::{Result, Rgba};
use std::sync::{Arc, Mutex};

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
    /// Rays per packet of the SIMD path (changes no pixel); by default the
    /// CPU's built-in choice ([`Packet::builtin`]).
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
            packet: Packet::builtin(Isa::Best),
            huge_pages: true,
        }
    }
}

/// Block edge of a linear lattice on the SIMD path: the granularity of
/// empty-space skipping. A lane in a skipped region leaves the whole box
/// of skipped blocks around it in one jump (`simd::reach_level`: a cube
/// of up to 4 blocks each side, or the aligned 2×2×2 blocks), so its
/// visible samples are found at 8 cells without walking empty space in
/// 8-cell steps (#16: a coarse level of 2×2×2 blocks against blocks of 16
/// alone, 0.84–0.98 of the frame over two runs, README "Fewer loads per
/// sample"; bricks keep their own edge, which their apron makes costly to
/// shrink, and jump the same way).
pub const LINEAR_BLOCK: usize = 8;

/// Samples in the layout a path reads. What a path builds from the
/// stored samples is held in an `Arc`, so [`Tables`] can keep it for the
/// next frame without a copy.
pub enum Samples<'a> {
    Linear(Lattice<'a>),
    LinearOwned(Arc<LatticeBuf>),
    LinearBlocks(Blocks<'a>),
    Bricked(Bricks<'a>),
    BrickedOwned(Arc<BricksBuf>),
    Precomputed(Arc<Gradients>),
}

/// What [`Samples::for_path`] built from a share's stored samples for a
/// kernel path, kept from one frame to the next ([`Samples::for_path_kept`]):
/// a rank renders the same share frame after frame, and rebuilding the
/// precomputed gradients each frame added 0.28–0.44 s to every frame of
/// an orbit of the 256³ skull at 1024² (one rank, renders of 0.13–0.20 s;
/// AMD EPYC, README "Many frames per run").
///
/// The key is the samples' address, length and description and the
/// options that shape the build, not their content: keep one `Tables`
/// per share, dropped with it (a buffer freed and another allocated at
/// the same address would otherwise find the old build). It holds the
/// last build only. The block table (4 bytes a block) is always kept;
/// builds as large as the share or larger (gradients at 4 bytes a
/// sample, a converted layout) only with [`Tables::keeping_large`], for a
/// process that holds one rank: in process every rank would keep its own
/// for the whole run where, rendering in turn, only one existed at a time.
#[derive(Default)]
pub struct Tables {
    last: Mutex<Option<(TablesKey, Built)>>,
    keep_large: bool,
}

/// The samples (address, length, description) and the options a build
/// depends on (path, precomputed gradients, brick edge).
type TablesKey = (usize, usize, LatticeDesc, KernelPath, bool, usize);

/// A build of [`Samples::for_path`], without the borrowed samples.
#[derive(Clone)]
enum Built {
    /// Nothing built: the path reads the stored samples as they are.
    Nothing,
    LinearOwned(Arc<LatticeBuf>),
    Blocks(BrickGeom, Arc<Vec<[u16; 2]>>),
    BrickedOwned(Arc<BricksBuf>),
    Precomputed(Arc<Gradients>),
}

impl Tables {
    /// Tables that keep every build, large ones too (see [`Tables`]).
    pub fn keeping_large() -> Self {
        Tables {
            last: Mutex::new(None),
            keep_large: true,
        }
    }
    /// Whether a build is kept (for tests).
    pub fn is_kept(&self) -> bool {
        self.last
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some()
    }
}

impl<'a> Samples<'a> {
    /// Storage as `path` needs it (borrowed when it already is).
    pub fn for_path(s: Storage<'a>, o: &KernelOptions) -> Result<Self> {
        if o.path == KernelPath::Simd && o.precomputed_gradients {
            let g = match s {
                Storage::Linear(l) => Gradients::new(&l, LINEAR_BLOCK)?,
                Storage::Bricked(b) => Gradients::new(&b.to_linear().view(), LINEAR_BLOCK)?,
            };
            return Ok(Samples::Precomputed(Arc::new(g)));
        }
        Ok(match (s, o.path) {
            (Storage::Bricked(b), KernelPath::Simd) => Samples::Bricked(b),
            (Storage::Linear(l), KernelPath::Simd) if o.brick == 0 => {
                Samples::LinearBlocks(Blocks::new(l, LINEAR_BLOCK)?)
            }
            (Storage::Linear(l), KernelPath::Simd) => {
                Samples::BrickedOwned(Arc::new(BricksBuf::from_lattice(&l, o.brick)?))
            }
            (Storage::Linear(l), _) => Samples::Linear(l),
            (Storage::Bricked(b), _) => Samples::LinearOwned(Arc::new(b.to_linear())),
        })
    }

    /// [`Samples::for_path`], reusing what `tables` kept from the last call
    /// for the same samples and options (the same bytes: every build is a
    /// function of those two), or building and keeping it.
    pub fn for_path_kept(s: Storage<'a>, o: &KernelOptions, tables: &Tables) -> Result<Self> {
        let (data, desc) = match s {
            Storage::Linear(l) => (l.data, l.desc),
            Storage::Bricked(b) => (b.data, b.geom.desc),
        };
        let key = (
            data.as_ptr() as usize,
            data.len(),
            desc,
            o.path,
            o.precomputed_gradients,
            o.brick,
        );
        let mut last = tables.last.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((k, built)) = last.as_ref() {
            if let Some(kept) = (*k == key)
                .then(|| Self::from_built(s, built.clone()))
                .flatten()
            {
                return Ok(kept);
            }
        }
        let samples = Self::for_path(s, o)?;
        let built = samples.built();
        let large = !matches!(built, Built::Nothing | Built::Blocks(..));
        *last = (tables.keep_large || !large).then_some((key, built));
        Ok(samples)
    }

    /// What this holds beyond the stored samples.
    fn built(&self) -> Built {
        match self {
            Samples::Linear(_) | Samples::Bricked(_) => Built::Nothing,
            Samples::LinearOwned(b) => Built::LinearOwned(b.clone()),
            Samples::LinearBlocks(b) => Built::Blocks(b.geom, b.minmax.clone()),
            Samples::BrickedOwned(b) => Built::BrickedOwned(b.clone()),
            Samples::Precomputed(g) => Built::Precomputed(g.clone()),
        }
    }

    /// The samples of `s` with a kept build of the same samples (None
    /// where the build does not fit the layout: then it is built again).
    fn from_built(s: Storage<'a>, built: Built) -> Option<Self> {
        Some(match (built, s) {
            (Built::Nothing, Storage::Linear(l)) => Samples::Linear(l),
            (Built::Nothing, Storage::Bricked(b)) => Samples::Bricked(b),
            (Built::LinearOwned(b), _) => Samples::LinearOwned(b),
            (Built::Blocks(geom, minmax), Storage::Linear(lat)) => {
                Samples::LinearBlocks(Blocks { lat, geom, minmax })
            }
            (Built::Blocks(..), Storage::Bricked(_)) => return None,
            (Built::BrickedOwned(b), _) => Samples::BrickedOwned(b),
            (Built::Precomputed(g), _) => Samples::Precomputed(g),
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

#[cfg(test)]
mod kept_tests {
    use super::*;
    use crate::volume::Volume;

    /// A kept build is reused for the same samples and options (the same
    /// gradients, not a copy), rebuilt when the options or the samples
    /// change, and a kept block table is a fresh one's (tests/cli.rs
    /// renders orbits from kept builds against single frames).
    #[test]
    fn tables_keep_the_build_for_the_same_samples_and_options() {
        let vol = crate::datasets::load("hipip", None).unwrap();
        let lat = vol.whole_lattice();
        let st = Storage::Linear(lat.view());
        // Without keeping large builds the gradients are built each time
        // and not kept; the block table is.
        let small = Tables::default();
        let pre = KernelOptions {
            precomputed_gradients: true,
            ..KernelOptions::default()
        };
        Samples::for_path_kept(st, &pre, &small).unwrap();
        assert!(!small.is_kept());
        Samples::for_path_kept(st, &KernelOptions::default(), &small).unwrap();
        assert!(small.is_kept());
        let tables = Tables::keeping_large();
        assert!(!tables.is_kept());
        let grads = |s: &Samples| match s {
            Samples::Precomputed(g) => g.clone(),
            _ => panic!("expected precomputed gradients"),
        };
        let a = grads(&Samples::for_path_kept(st, &pre, &tables).unwrap());
        assert!(tables.is_kept());
        let b = grads(&Samples::for_path_kept(st, &pre, &tables).unwrap());
        assert!(Arc::ptr_eq(&a, &b), "the kept gradients are reused");
        // Other options: a block table, then the gradients built anew.
        let def = KernelOptions::default();
        let blocks = Samples::for_path_kept(st, &def, &tables).unwrap();
        assert!(matches!(blocks, Samples::LinearBlocks(_)));
        let c = grads(&Samples::for_path_kept(st, &pre, &tables).unwrap());
        assert!(!Arc::ptr_eq(&a, &c), "rebuilt after other options");
        // Other samples (another volume's lattice): built anew.
        let other = Volume::new("o", [16; 3], [1.0; 3], vec![7; 16 * 16 * 16]).unwrap();
        let olat = other.whole_lattice();
        let d =
            grads(&Samples::for_path_kept(Storage::Linear(olat.view()), &pre, &tables).unwrap());
        assert_ne!(d.geom.desc.dims, c.geom.desc.dims);
        // A kept block table is the first build's (not a copy) and what a
        // fresh one is.
        let first = Samples::for_path_kept(st, &def, &tables).unwrap();
        let kept = Samples::for_path_kept(st, &def, &tables).unwrap();
        let fresh = Samples::for_path(st, &def).unwrap();
        match (&first, &kept, &fresh) {
            (Samples::LinearBlocks(a), Samples::LinearBlocks(k), Samples::LinearBlocks(f)) => {
                assert!(
                    Arc::ptr_eq(&a.minmax, &k.minmax),
                    "the kept table is reused"
                );
                assert_eq!(k.minmax, f.minmax);
                assert_eq!(k.geom, f.geom);
                assert_eq!(k.lat.data.as_ptr(), f.lat.data.as_ptr());
            }
            _ => panic!("expected block tables"),
        }
    }
}
