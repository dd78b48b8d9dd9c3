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
use crate::shade::{phong_f64, Normals};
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
    /// The gradient estimator shading uses ([`Normals`]).
    pub normals: Normals,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            step: 0.5,
            shading: true,
            ert: 0.99,
            normals: Normals::Central,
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
    /// The screen rectangle ([`Camera::project_box`], one pixel of margin)
    /// of the box this scene owns: its domain within the whole volume. No
    /// ray outside it meets an owned sample, so a renderer may leave those
    /// pixels empty without looking (a rank's pixel set is already this
    /// rectangle, [`PixelSet`]; a whole-volume render is not).
    pub fn screen_rect(&self) -> [u32; 4] {
        let (lo, hi) = self.owned_world_box();
        self.camera.project_box(lo, hi)
    }

    /// Per partial row of `pixels`, the partial columns [a0, a1) whose rays
    /// may meet the box this scene owns ([`Camera::project_box_rows`]),
    /// within the clip; every column of the clip where that is unknown (a
    /// perspective eye near the box).
    pub fn row_spans(&self, pixels: &PixelSet) -> Vec<[u32; 2]> {
        let (lo, hi) = self.owned_world_box();
        let rows = self.camera.project_box_rows(lo, hi);
        let [a0, _, a1, _] = pixels.clip;
        (0..pixels.ph)
            .map(|b| {
                let Some(rows) = &rows else { return [a0, a1] };
                let (_, y) = pixels.screen(0, b);
                let [x0, x1] = rows.get(y as usize).copied().unwrap_or([0, 0]);
                let r = pixels.restricted([x0, y, x1, y + 1]).clip;
                [r[0], r[2]]
            })
            .collect()
    }

    /// What the fast paths render of `pixels`: the set narrowed to the
    /// screen rectangle of the box this scene owns ([`Scene::screen_rect`])
    /// and its rows' spans ([`Scene::row_spans`]). No ray outside them
    /// meets an owned sample, so none is set up (`march::for_each_tile`
    /// leaves those pixels empty); a whole-volume render otherwise set up
    /// every pixel of the screen.
    pub fn cull(&self, pixels: &PixelSet) -> (PixelSet, Vec<[u32; 2]>) {
        let px = pixels.restricted(self.screen_rect());
        let spans = self.row_spans(&px);
        (px, spans)
    }

    /// The rays the fast paths set up for `pixels`: the pixels of the
    /// rows' spans within the culled clip ([`Scene::cull`]).
    pub fn span_rays(&self, pixels: &PixelSet) -> u64 {
        let (px, spans) = self.cull(pixels);
        let [a0, b0, a1, b1] = px.clip;
        (b0..b1)
            .map(|b| {
                let [s0, s1] = spans[b as usize];
                s1.min(a1).saturating_sub(s0.max(a0)) as u64
            })
            .sum()
    }

    /// The box this scene owns, in world coordinates: its domain within
    /// the whole volume.
    fn owned_world_box(&self) -> (glam::DVec3, glam::DVec3) {
        let (mut lo, mut hi) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
        for a in 0..3 {
            let c = self.cells[a] as f64;
            lo[a] = self.domain.lo[a].clamp(0.0, c) * self.spacing[a];
            hi[a] = self.domain.hi[a].clamp(0.0, c) * self.spacing[a];
        }
        (lo, hi)
    }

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

    /// The pixels of this set whose screen position lies in the screen
    /// rectangle [x0, x1)×[y0, y1) (and in the clip already): the clip
    /// narrowed to the partial pixels (a, b) with x0 ≤ ox + a·sx < x1 and
    /// the same along y.
    pub fn restricted(&self, [x0, y0, x1, y1]: [u32; 4]) -> PixelSet {
        // The first partial index whose screen position is ≥ v.
        let first = |v: u32, o: u32, s: u32| if v <= o { 0 } else { (v - o).div_ceil(s) };
        let [a0, b0, a1, b1] = self.clip;
        let a1 = a1.min(first(x1, self.ox, self.sx));
        let b1 = b1.min(first(y1, self.oy, self.sy));
        PixelSet {
            clip: [
                a0.max(first(x0, self.ox, self.sx)).min(a1),
                b0.max(first(y0, self.oy, self.sy)).min(b1),
                a1,
                b1,
            ],
            ..*self
        }
    }

    /// Pixels of the clip rectangle.
    pub fn clip_len(&self) -> u64 {
        let [a0, b0, a1, b1] = self.clip;
        a1.saturating_sub(a0) as u64 * b1.saturating_sub(b0) as u64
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
    /// The gradient [`Normals::Cell`] shades with: for a lattice the
    /// derivative of the trilinear interpolant in g's cell. A field that
    /// is not a lattice has no cells; by default it gives its gradient.
    fn cell_gradient(&self, g: [f64; 3], spacing: [f64; 3]) -> [f64; 3] {
        self.gradient(g, spacing)
    }
}

/// Trilinear interpolation of a lattice with central-difference gradients
/// (one lattice sample either side; in world units).
pub struct LatticeField<'a>(pub Lattice<'a>);

impl LatticeField<'_> {
    /// Trilinear value with the cell's lower corner shifted by `shift`
    /// stored samples along each axis (central differences shift by ±1).
    fn tri(&self, g: [f64; 3], shift: [i64; 3]) -> f64 {
        self.weighted(g, shift, None)
    }

    /// Σ over the 8 corners of the cell at g (its lower corner shifted by
    /// `shift`) of the corner's value times its trilinear weight, Π over
    /// the axes of f or 1 − f; the axis `deriv`, if any, takes the weight
    /// +1 / −1 of the interpolant's derivative instead, so
    /// `weighted(g, [0; 3], Some(a))` is ∂/∂f_a of the trilinear value in
    /// the cell.
    fn weighted(&self, g: [f64; 3], shift: [i64; 3], deriv: Option<usize>) -> f64 {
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
                    let bits = [a, b, c];
                    let mut wt = 1.0;
                    for ax in 0..3 {
                        wt *= match (deriv == Some(ax), bits[ax] == 1) {
                            (true, true) => 1.0,
                            (true, false) => -1.0,
                            (false, true) => f[ax],
                            (false, false) => 1.0 - f[ax],
                        };
                    }
                    v += wt * at(n[0] + a, n[1] + b, n[2] + c);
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
    fn cell_gradient(&self, g: [f64; 3], spacing: [f64; 3]) -> [f64; 3] {
        let s = self.0.desc.stride;
        [0, 1, 2].map(|a| self.weighted(g, [0; 3], Some(a)) / (s[a] as f64 * spacing[a]))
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
            let gr = match scene.params.normals {
                Normals::Central => field.gradient(g, scene.spacing),
                Normals::Cell => field.cell_gradient(g, scene.spacing),
            };
            let gr = gr.map(|d| d * unit);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Volume;

    /// `restricted` keeps exactly the clip's pixels whose screen position
    /// is in the rectangle, for every pattern offset and stride.
    #[test]
    fn restricted_keeps_the_pixels_in_the_rectangle() {
        for (ox, oy, sx, sy) in [(0, 0, 1, 1), (1, 0, 2, 2), (3, 2, 4, 2), (0, 1, 1, 3)] {
            let (pw, ph) = (9u32, 7u32);
            for clip in [[0, 0, pw, ph], [2, 1, 8, 5], [4, 4, 4, 6]] {
                let set = PixelSet {
                    ox,
                    oy,
                    sx,
                    sy,
                    pw,
                    ph,
                    clip,
                };
                for rect in [
                    [0, 0, 40, 30],
                    [3, 2, 11, 9],
                    [7, 5, 8, 6],
                    [20, 20, 10, 10],
                ] {
                    let [a0, b0, a1, b1] = set.restricted(rect).clip;
                    for b in 0..ph {
                        for a in 0..pw {
                            let (x, y) = set.screen(a, b);
                            let want = (clip[0]..clip[2]).contains(&a)
                                && (clip[1]..clip[3]).contains(&b)
                                && (rect[0]..rect[2]).contains(&x)
                                && (rect[1]..rect[3]).contains(&y);
                            let got = (a0..a1).contains(&a) && (b0..b1).contains(&b);
                            assert_eq!(got, want, "{set:?} {rect:?} pixel ({a}, {b})");
                        }
                    }
                    assert!(a0 <= a1 && b0 <= b1);
                }
            }
        }
    }

    fn field_of(dims: [usize; 3], f: impl Fn(usize, usize, usize) -> u8) -> Volume {
        let mut data = Vec::with_capacity(dims.iter().product());
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    data.push(f(x, y, z));
                }
            }
        }
        Volume::new("t", dims, [1.0, 2.0, 0.5], data).unwrap()
    }

    /// On a linear field the trilinear interpolant is the field, so both
    /// estimators give its exact gradient inside the volume (per world
    /// unit: the spacing divides); on a curved one the cell's derivative
    /// is the secant across the cell and differs from the central one.
    #[test]
    fn cell_gradient_is_the_interpolants_derivative() {
        let sp = [1.0, 2.0, 0.5];
        let lin = field_of([9, 8, 7], |x, y, z| (3 * x + 5 * y + 7 * z) as u8);
        let lat = lin.whole_lattice();
        let f = LatticeField(lat.view());
        let want = [3.0 / sp[0], 5.0 / sp[1], 7.0 / sp[2]];
        for g in [[1.25, 2.5, 3.75], [4.0, 3.0, 2.0], [6.9, 5.1, 1.01]] {
            for (name, got) in [
                ("cell", f.cell_gradient(g, sp)),
                ("central", f.gradient(g, sp)),
            ] {
                for a in 0..3 {
                    assert!(
                        (got[a] - want[a]).abs() < 1e-9,
                        "{name} at {g:?} axis {a}: {} vs {}",
                        got[a],
                        want[a]
                    );
                }
            }
        }
        // x²: at x = 2.5 the cell [2, 3] gives 9 − 4 = 5 = the exact
        // derivative 2x; at x = 2.25 still 5 (constant in the cell), where
        // the central difference of the interpolant gives 4.5 (2·2.25 = 4.5).
        let sq = field_of([8, 4, 4], |x, _, _| (x * x) as u8);
        let lat = sq.whole_lattice();
        let f = LatticeField(lat.view());
        let c = f.cell_gradient([2.25, 1.0, 1.0], sp);
        assert!((c[0] - 5.0).abs() < 1e-9, "cell x: {}", c[0]);
        assert!(c[1].abs() < 1e-12 && c[2].abs() < 1e-12);
        let d = f.gradient([2.25, 1.0, 1.0], sp);
        assert!((d[0] - 4.5).abs() < 1e-9, "central x: {}", d[0]);
    }
}
