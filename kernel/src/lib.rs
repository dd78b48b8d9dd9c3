//! The ivr ray-casting kernel.
//!
//! Layers, from the scene model up:
//! - [`volume`]: whole 8-bit volumes and [`volume::Lattice`], the view every
//!   renderer samples: a box of stored samples with an origin and a per-axis
//!   stride in the *global* voxel grid, so interleaved subvolumes keep their
//!   samples at their original world positions (Garcia & Shen 2002, 3.6).
//! - [`transfer`]: transfer functions, presets and the step-corrected
//!   ("classified") lookup table.
//! - [`camera`]: the VTK-style orbit camera and the global sample lattice
//!   along each ray.
//! - [`domain`]: which part of the volume a rank integrates (Kd boxes).
//! - [`reference`]: the plain f64 renderer every fast path is tested against.
//! - [`march`]: the fast scalar f32 path and the rayon tile loop.
//! - [`simd`]: the SIMD path, 8- or 16-ray packets over [`bricks`], one file of
//!   gathers per instruction set; [`paths`] puts the three paths behind
//!   one entry point.
//! - [`rankfile`]: rank files (linear or bricked), memory-mapped; the
//!   bricked storage they may hold is [`bricks`].
//! - [`datasets`], [`io`], [`image`]: data in, pictures out.
#![forbid(unsafe_op_in_unsafe_fn)]

pub mod bricks;
pub mod camera;
pub mod cells;
pub mod colormaps;
pub mod cpu_clock;
pub mod datasets;
pub mod domain;
pub mod error;
pub mod huge;
pub mod image;
pub mod interleave;
pub mod io;
pub mod isa;
pub mod march;
pub mod paths;
pub mod ranges;
pub mod rankfile;
pub mod reference;
pub mod rows;
pub mod shade;
pub mod simd;
pub mod source;
pub mod transfer;
pub mod volume;

pub use error::{KernelError, Result};

/// One premultiplied RGBA pixel of a partial image (colour already
/// multiplied by opacity, as front-to-back compositing needs). The same
/// `[f32; 4]` as `comm::pixel::Rgba`: the kernel renders straight into the
/// buffers compositing works on, and neither crate depends on the other.
pub type Rgba = [f32; 4];
