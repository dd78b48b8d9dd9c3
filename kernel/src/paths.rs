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
use crate::brick::Storage;
use crate::bricks::{Bricks, BricksBuf};
use crate::reference::{LatticeField, PixelSet, Scene};
use crate::simd::{Counts, Isa};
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
    /// Brick edge when a linear lattice is bricked in memory.
    pub brick: usize,
    /// Gathers of the SIMD path.
    pub isa: Isa,
}

impl Default for KernelOptions {
    fn default() -> Self {
        KernelOptions {
            path: KernelPath::Simd,
            skip: true,
            brick: crate::bricks::DEFAULT_EDGE,
            isa: Isa::Best,
        }
    }
}

/// Samples in the layout a path reads.
pub enum Samples<'a> {
    Linear(Lattice<'a>),
    LinearOwned(LatticeBuf),
    Bricked(Bricks<'a>),
    BrickedOwned(BricksBuf),
}

impl<'a> Samples<'a> {
    /// Storage as `path` needs it (borrowed when it already is).
    pub fn for_path(s: Storage<'a>, o: &KernelOptions) -> Result<Self> {
        Ok(match (s, o.path) {
            (Storage::Bricked(b), KernelPath::Simd) => Samples::Bricked(b),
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
            Samples::Bricked(b) => Lattice::descriptor(b.geom.desc),
            Samples::BrickedOwned(b) => Lattice::descriptor(b.geom.desc),
        }
    }

    fn bricks(&self) -> Option<Bricks<'_>> {
        match self {
            Samples::Bricked(b) => Some(*b),
            Samples::BrickedOwned(b) => Some(b.view()),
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
    if let Some(b) = samples.bricks() {
        return crate::simd::render(scene, &b, o.skip, o.isa, pixels, out);
    }
    let lat = samples.lattice();
    let n = match o.path {
        KernelPath::Reference => crate::reference::render(scene, &LatticeField(lat), pixels, out),
        _ => crate::march::render(scene, pixels, out),
    };
    Ok(Counts {
        samples: n,
        evaluated: n,
    })
}
