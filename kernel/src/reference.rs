//! The reference renderer: plain, obviously correct, f64 where it matters.
//!
//! Every fast path is tested against it (CONTRIBUTING.md 2, "three levels of
//! truth"); it is in turn tested against analytic fields. It walks every
//! sample of the global ray lattice, keeps those its [`Domain`] owns,
//! interpolates trilinearly, takes central-difference gradients, shades
//! with Phong and composites front to back with early termination.
//!
//! It samples through the [`Field`] trait, so tests can render an analytic
//! function (Marschner–Lobb) with exactly the same integrator.
use crate::camera::{ray_samples, Camera};
use crate::domain::Domain;
use crate::shade::phong_f64;
use crate::transfer::TransferFunction;
use crate::volume::{locate_f64, Lattice};
use crate::{KernelError, Result, Rgba};

/// Step and compositing parameters of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderParams {
    /// Distance between samples along a ray, in voxels (of the smallest
    /// spacing).
    pub step: f64,
    /// Phong shading on or off (pure emission–absorption).
    pub shading: bool,
    /// Early ray termination threshold on accumulated opacity (1 = off).
    pub ert: f64,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            step: 0.5,
            shading: true,
            ert: 0.99,
        }
    }
}

impl RenderParams {
    /// Rejects steps and thresholds that cannot make an image.
    pub fn validate(&self) -> Result<()> {
        if !(self.step.is_finite() && (1e-3..=1e3).contains(&self.step)) {
            return Err(KernelError::BadParam(format!(
                "step {} must be in [0.001, 1000] voxels",
                self.step
            )));
        }
        if !(self.ert.is_finite() && self.ert > 0.0 && self.ert <= 1.0) {
            return Err(KernelError::BadParam(format!(
                "early-termination threshold {} must be in (0, 1]",
                self.ert
            )));
        }
        Ok(())
    }
}

/// Everything one renderer needs for one frame: the lattice it holds, the
/// part of the volume it owns, the camera and the classified transfer
/// function.
#[derive(Clone, Debug)]
pub struct Scene<'a> {
    pub lattice: Lattice<'a>,
    pub domain: Domain,
    pub camera: Camera,
    /// World size of one global voxel.
    pub spacing: [f64; 3],
    /// Cells of the *whole* volume (dims − 1): rays are clipped to it.
    pub cells: [i64; 3],
    pub params: RenderParams,
    /// Step in world units.
    pub step_world: f64,
    /// Step-corrected, premultiplied tables.
    pub tf64: Vec<[f64; 4]>,
    pub tf32: Vec<[f32; 4]>,
}

impl<'a> Scene<'a> {
    /// Builds a scene; `lattice_step` ≥ 1 is the coarsening of an
    /// interleaved lattice (1 for the original resolution): rays step
    /// `params.step · lattice_step` voxels and opacity is corrected for that
    /// length (Garcia & Shen 2002, 3.6).
    #[allow(clippy::too_many_arguments)] // every argument is a distinct part of the scene model
    pub fn new(
        lattice: Lattice<'a>,
        domain: Domain,
        camera: Camera,
        spacing: [f64; 3],
        cells: [i64; 3],
        tf: &TransferFunction,
        params: RenderParams,
        lattice_step: f64,
    ) -> Result<Self> {
        params.validate()?;
        let s = params.step * lattice_step;
        let min_sp = spacing.iter().cloned().fold(f64::INFINITY, f64::min);
        // The table at the resolution of the lattice's samples (256
        // entries for u8, 4081 for u16: `volume::TABLE_ENTRIES_U16`).
        let table = tf.table_for(lattice.desc.voxel);
        Ok(Scene {
            lattice,
            domain,
            camera,
            spacing,
            cells,
            params,
            step_world: s * min_sp,
            tf64: TransferFunction::classify_table_f64(&table, s),
            tf32: TransferFunction::classify_table_f32(&table, s),
        })
    }
}

impl Scene<'_> {
    /// The same scene with opacity correction turned off: every sample
    /// uses the per-voxel opacity of the table whatever the step (and the
    /// interleaved lattice's coarsening). Wrong on purpose: the study
    /// (issue #5) measures what the correction buys at large steps.
    pub fn without_opacity_correction(mut self, tf: &TransferFunction) -> Self {
        let table = tf.table_for(self.lattice.desc.voxel);
        self.tf64 = TransferFunction::classify_table_f64(&table, 1.0);
        self.tf32 = TransferFunction::classify_table_f32(&table, 1.0);
        self
    }
}

/// Which pixels a renderer computes: the screen pixels
/// (ox + a·sx, oy + b·sy) for 0 ≤ a < pw, 0 ≤ b < ph (pixel interleaving,
/// Garcia & Shen 2002, 3.5), restricted to a clip rectangle in partial-image
/// coordinates (the projected box of the subvolume); the rest stay
/// transparent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelSet {
    pub ox: u32,
    pub oy: u32,
    pub sx: u32,
    pub sy: u32,
    pub pw: u32,
    pub ph: u32,
    /// [a0, b0, a1, b1) in partial coordinates.
    pub clip: [u32; 4],
}

impl PixelSet {
    /// Every pixel of a w×h screen.
    pub fn full(w: u32, h: u32) -> Self {
        PixelSet {
            ox: 0,
            oy: 0,
            sx: 1,
            sy: 1,
            pw: w,
            ph: h,
            clip: [0, 0, w, h],
        }
    }

    /// Screen pixel of partial pixel (a, b).
    #[inline]
    pub fn screen(&self, a: u32, b: u32) -> (u32, u32) {
        (self.ox + a * self.sx, self.oy + b * self.sy)
    }

    /// The same pixels of the clip rectangle as a set of their own: origin
    /// moved to the clip's first pixel, size the clip's, so a renderer
    /// writes a clip-sized image (each pixel is computed from its screen
    /// position alone, so the values are those of the full set).
    pub fn cropped(&self) -> PixelSet {
        let [a0, b0, a1, b1] = self.clip;
        let (w, h) = (a1.saturating_sub(a0), b1.saturating_sub(b0));
        PixelSet {
            ox: self.ox + a0 * self.sx,
            oy: self.oy + b0 * self.sy,
            sx: self.sx,
            sy: self.sy,
            pw: w,
            ph: h,
            clip: [0, 0, w, h],
        }
    }

    /// Partial image pixel count.
    pub fn len(&self) -> usize {
        self.pw as usize * self.ph as usize
    }

    /// True for an empty set.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A scalar field the reference can integrate, in global voxel coordinates.
pub trait Field: Sync {
    /// Value in stored units at g: [0, 255] for 8-bit samples (analytic
    /// fields too), [0, 65535] for 16-bit ones (the scene's
    /// `lattice.desc.voxel`).
    fn value(&self, g: [f64; 3]) -> f64;
    /// Gradient in stored units per world unit at g.
    fn gradient(&self, g: [f64; 3], spacing: [f64; 3]) -> [f64; 3];
}

/// Trilinear interpolation of a lattice with central-difference gradients
/// (one lattice sample either side; in world units).
pub struct LatticeField<'a>(pub Lattice<'a>);

impl LatticeField<'_> {
    /// Trilinear value with the cell's lower corner shifted by `shift`
    /// stored samples along each axis (central differences shift by ±1).
    fn tri(&self, g: [f64; 3], shift: [i64; 3]) -> f64 {
        let l = &self.0;
        let mut n = [0i64; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            let (na, fa) = locate_f64(g[a], l.desc.origin[a], l.desc.stride[a]);
            n[a] = na + shift[a];
            f[a] = fa;
        }
        let at = |a: i64, b: i64, c: i64| {
            let cl = |v: i64, d: usize| v.clamp(0, d as i64 - 1) as usize;
            l.at(
                cl(a, l.desc.dims[0]),
                cl(b, l.desc.dims[1]),
                cl(c, l.desc.dims[2]),
            ) as f64
        };
        let mut v = 0.0;
        for c in 0..2 {
            for b in 0..2 {
                for a in 0..2 {
                    let w = (if a == 1 { f[0] } else { 1.0 - f[0] })
                        * (if b == 1 { f[1] } else { 1.0 - f[1] })
                        * (if c == 1 { f[2] } else { 1.0 - f[2] });
                    v += w * at(n[0] + a, n[1] + b, n[2] + c);
                }
            }
        }
        v
    }
}

impl Field for LatticeField<'_> {
    fn value(&self, g: [f64; 3]) -> f64 {
        self.tri(g, [0; 3])
    }
    fn gradient(&self, g: [f64; 3], spacing: [f64; 3]) -> [f64; 3] {
        let s = self.0.desc.stride;
        [0, 1, 2].map(|a| {
            let mut up = [0; 3];
            up[a] = 1;
            let mut dn = [0; 3];
            dn[a] = -1;
            (self.tri(g, up) - self.tri(g, dn)) / (2.0 * s[a] as f64 * spacing[a])
        })
    }
}

/// Integrates one pixel's ray; returns premultiplied RGBA and the number of
/// samples evaluated.
pub fn render_pixel(scene: &Scene, field: &dyn Field, i: u32, j: u32) -> ([f64; 4], u64) {
    let ray = scene.camera.ray(i, j);
    let Some(rs) = ray_samples(&ray, scene.spacing, scene.cells, scene.step_world) else {
        return ([0.0; 4], 0);
    };
    let to_eye = (-ray.dir).to_array();
    let hi = scene.cells.map(|c| c as f64);
    let voxel = scene.lattice.desc.voxel;
    let (vmax, scale, last) = (
        voxel.max() as f64,
        voxel.table_scale(),
        voxel.table_entries() - 2,
    );
    let unit = voxel.gradient_unit();
    let mut acc = [0.0f64; 4];
    let mut n = 0;
    for k in 0..rs.count {
        let s = (k as f64 + 0.5) * rs.step;
        let g = (rs.g0 + s * rs.gd).to_array();
        if !scene.domain.owns_f64(g) {
            continue;
        }
        n += 1;
        // Rounding can put the first or last sample a hair outside the box.
        let g = [0, 1, 2].map(|a| g[a].clamp(0.0, hi[a]));
        // Table position (the stored value itself for u8, scale = 1).
        let v = field.value(g).clamp(0.0, vmax) * scale;
        let i0 = (v.floor() as usize).min(last);
        let f = v - i0 as f64;
        let (e0, e1) = (scene.tf64[i0], scene.tf64[i0 + 1]);
        let mut c = [0, 1, 2, 3].map(|ch| e0[ch] * (1.0 - f) + e1[ch] * f);
        if c[3] <= 0.0 {
            continue;
        }
        if scene.params.shading {
            let gr = field.gradient(g, scene.spacing).map(|d| d * unit);
            c = phong_f64(c, gr, to_eye);
        }
        let t = 1.0 - acc[3];
        for ch in 0..4 {
            acc[ch] += t * c[ch];
        }
        if acc[3] >= scene.params.ert {
            break;
        }
    }
    (acc, n)
}

/// Renders a pixel set with the reference path (one thread per band of
/// rows via rayon; each pixel is independent so the result does not depend
/// on the thread count). Returns the samples evaluated.
pub fn render(scene: &Scene, field: &dyn Field, pixels: &PixelSet, out: &mut [Rgba]) -> u64 {
    use rayon::prelude::*;
    assert_eq!(out.len(), pixels.len());
    if pixels.pw == 0 {
        return 0;
    }
    out.par_chunks_mut(pixels.pw as usize)
        .enumerate()
        .map(|(b, row)| {
            let b = b as u32;
            let mut n = 0;
            for (a, px) in row.iter_mut().enumerate() {
                let a = a as u32;
                *px = [0.0; 4];
                let [a0, b0, a1, b1] = pixels.clip;
                if a < a0 || a >= a1 || b < b0 || b >= b1 {
                    continue;
                }
                let (i, j) = pixels.screen(a, b);
                let (c, k) = render_pixel(scene, field, i, j);
                *px = c.map(|v| v as f32);
                n += k;
            }
            n
        })
        .sum()
}
