//! The fast scalar path: the reference's integrator in f32, with the
//! lattice addressed directly (no clamping: lattices are padded, see
//! [`crate::volume::PAD_LO`]) and a rayon loop over cache-friendly tiles.
//!
//! It is tested against [`crate::reference`] (tolerance in the tests); the
//! SIMD path is tested against it.
use crate::camera::{ray_samples, ray_samples_along, Projection, RayDir, RaySamples};
use crate::domain::RaySamplesF32;
use crate::reference::{PixelSet, Scene};
use crate::shade::{phong_f32, Normals};
use crate::simd::Counts;
use crate::volume::locate_f32;
use crate::Rgba;
use rayon::prelude::*;

/// Edge of the square pixel tiles the image loop hands to threads: 16×16
/// rays stay close in the volume, so their voxels share cache lines.
pub const TILE: u32 = 16;

/// Per-ray setup shared by the fast paths: the ray's f32 sample lattice,
/// the range [k0,k1) this scene owns, and the direction to the eye.
#[derive(Clone, Copy, Debug)]
pub struct RaySetup {
    pub rs: RaySamplesF32,
    pub k0: u32,
    pub k1: u32,
    pub to_eye: [f32; 3],
}

/// What every ray of a frame shares in its setup: the image-plane
/// coordinates of every pixel column and row, and with an orthographic
/// camera the direction in voxel coordinates and its reciprocals — the
/// same expressions as computing them per ray ([`crate::camera::Camera::
/// ray`], [`crate::camera::RayDir`]), so the same bits, with eight of a
/// ray's ten divisions done once per frame. Ray setup runs once per pixel
/// inside the rows' spans ([`Scene::row_spans`]) and was 13 % of a skull
/// frame on the AMD EPYC when it ran for every pixel of the screen.
#[derive(Clone, Debug)]
pub struct SetupConsts {
    ortho: Option<RayDir>,
    us: Vec<f64>,
    vs: Vec<f64>,
}

impl SetupConsts {
    pub fn new(scene: &Scene) -> Self {
        let c = &scene.camera;
        SetupConsts {
            ortho: match c.spec.projection {
                Projection::Ortho => Some(RayDir::new(c.forward, scene.spacing)),
                Projection::Persp { .. } => None,
            },
            us: (0..c.spec.width).map(|i| c.pixel_u(i)).collect(),
            vs: (0..c.spec.height).map(|j| c.pixel_v(j)).collect(),
        }
    }

    /// Sets up the ray through screen pixel (i, j) with the frame's
    /// constants, or None if it owns no sample.
    #[inline]
    pub fn setup(&self, scene: &Scene, i: u32, j: u32) -> Option<RaySetup> {
        let c = &scene.camera;
        // Each projection builds its ray in its own branch ([`Camera::ray`]
        // is ray_at of the same u, v): rays of two branches met on the
        // stack, and the origin written there in 8-byte pieces came back
        // as one 16-byte load that no store forwards to (a fifth of the
        // setup's time on the AMD EPYC).
        let u = self
            .us
            .get(i as usize)
            .copied()
            .unwrap_or_else(|| c.pixel_u(i));
        let v = self
            .vs
            .get(j as usize)
            .copied()
            .unwrap_or_else(|| c.pixel_v(j));
        match &self.ortho {
            Some(d) => {
                let origin = c.ortho_origin(u, v);
                let rs =
                    ray_samples_along(origin, d, scene.spacing, scene.cells, scene.step_world)?;
                finish_setup(scene, c.forward, rs)
            }
            None => {
                let ray = c.ray_at(u, v);
                let rs = ray_samples(&ray, scene.spacing, scene.cells, scene.step_world)?;
                finish_setup(scene, ray.dir, rs)
            }
        }
    }
}

fn finish_setup(scene: &Scene, dir: glam::DVec3, rs: RaySamples) -> Option<RaySetup> {
    let rs = RaySamplesF32::from(&rs);
    let (k0, k1) = scene.domain.owned_range_f32(&rs);
    if k0 >= k1 {
        return None;
    }
    Some(RaySetup {
        rs,
        k0,
        k1,
        to_eye: (-dir).to_array().map(|v| v as f32),
    })
}

/// Lattice constants hoisted out of the sample loop.
#[derive(Clone, Copy, Debug)]
pub struct LatticeConsts {
    pub origin: [i32; 3],
    pub stride: [i32; 3],
    /// Index steps of one stored sample along x, y, z.
    pub dy: usize,
    pub dz: usize,
    /// Clamp bounds of global positions (the whole volume box).
    pub hi: [f32; 3],
    /// Central-difference denominators 1/(2·stride·spacing), times the
    /// sample width's gradient unit (1 for u8).
    pub gscale: [f32; 3],
    /// Table position per stored unit and the last entry a lookup starts
    /// at (1 and 254 for u8).
    pub scale: f32,
    pub last: usize,
}

impl LatticeConsts {
    pub fn new(scene: &Scene) -> Self {
        let d = &scene.lattice.desc;
        LatticeConsts {
            origin: d.origin.map(|v| v as i32),
            stride: d.stride.map(|v| v as i32),
            dy: d.dims[0],
            dz: d.dims[0] * d.dims[1],
            hi: scene.cells.map(|c| c as f32),
            gscale: [0, 1, 2].map(|a| {
                (1.0 / (2.0 * d.stride[a] as f64 * scene.spacing[a]) * d.voxel.gradient_unit())
                    as f32
            }),
            scale: d.voxel.table_scale() as f32,
            last: d.voxel.table_entries() - 2,
        }
    }
}

#[inline(always)]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + t * (b - a)
}

/// Stored sample `i` as f32: a byte, or a little-endian u16 (`W16`).
#[inline(always)]
fn sample<const W16: bool>(data: &[u8], i: usize) -> f32 {
    if W16 {
        u16::from_le_bytes([data[2 * i], data[2 * i + 1]]) as f32
    } else {
        data[i] as f32
    }
}

/// Trilinear interpolation at stored index `base` with fractions f.
#[inline(always)]
fn tri<const W16: bool>(data: &[u8], base: usize, lc: &LatticeConsts, f: [f32; 3]) -> f32 {
    let v = |o: usize| sample::<W16>(data, base + o);
    let (dy, dz) = (lc.dy, lc.dz);
    let x00 = lerp(v(0), v(1), f[0]);
    let x10 = lerp(v(dy), v(dy + 1), f[0]);
    let x01 = lerp(v(dz), v(dz + 1), f[0]);
    let x11 = lerp(v(dz + dy), v(dz + dy + 1), f[0]);
    lerp(lerp(x00, x10, f[1]), lerp(x01, x11, f[1]), f[2])
}

/// The derivative of the trilinear interpolant in the cell at `base`
/// ([`Normals::Cell`]), per world unit: the x, y and z differences across
/// the cell, interpolated over the other two axes. `gscale` is the
/// central difference's 1/(2·stride·spacing), so the cell's one-step
/// difference takes twice it (exact in binary).
#[inline(always)]
fn cell_gradient<const W16: bool>(
    data: &[u8],
    base: usize,
    lc: &LatticeConsts,
    f: [f32; 3],
) -> [f32; 3] {
    let v = |o: usize| sample::<W16>(data, base + o);
    let (dy, dz) = (lc.dy, lc.dz);
    let c = [0, 1, dy, dy + 1, dz, dz + 1, dz + dy, dz + dy + 1].map(v);
    let (x00, x10) = (lerp(c[0], c[1], f[0]), lerp(c[2], c[3], f[0]));
    let (x01, x11) = (lerp(c[4], c[5], f[0]), lerp(c[6], c[7], f[0]));
    let gx = lerp(
        lerp(c[1] - c[0], c[3] - c[2], f[1]),
        lerp(c[5] - c[4], c[7] - c[6], f[1]),
        f[2],
    );
    let gy = lerp(x10 - x00, x11 - x01, f[2]);
    let gz = lerp(x01 - x00, x11 - x10, f[1]);
    [
        gx * (2.0 * lc.gscale[0]),
        gy * (2.0 * lc.gscale[1]),
        gz * (2.0 * lc.gscale[2]),
    ]
}

/// Integrates one ray over the scene's lattice (f32). Returns premultiplied
/// RGBA, the samples evaluated and those of them with opacity above zero.
#[inline]
pub fn march_ray(scene: &Scene, lc: &LatticeConsts, r: &RaySetup) -> (Rgba, u64, u64) {
    match scene.lattice.desc.voxel {
        crate::volume::Voxel::U8 => march_ray_w::<false>(scene, lc, r),
        crate::volume::Voxel::U16 => march_ray_w::<true>(scene, lc, r),
    }
}

/// [`march_ray`] for one sample width.
#[inline]
fn march_ray_w<const W16: bool>(
    scene: &Scene,
    lc: &LatticeConsts,
    r: &RaySetup,
) -> (Rgba, u64, u64) {
    let data = scene.lattice.data;
    let tf = &scene.tf32;
    let ert = scene.params.ert as f32;
    let mut acc = [0.0f32; 4];
    let mut k = r.k0;
    let mut shaded = 0;
    while k < r.k1 {
        let p = r.rs.pos(k);
        k += 1;
        // -- locate the cell (global cell first, then the lattice's index).
        let mut n = [0i32; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            let (na, fa) = locate_f32(p[a].clamp(0.0, lc.hi[a]), lc.origin[a], lc.stride[a]);
            n[a] = na;
            f[a] = fa;
        }
        let base = n[0] as usize + lc.dy * n[1] as usize + lc.dz * n[2] as usize;
        // -- classify: linear lookup in the corrected, premultiplied table.
        let v = tri::<W16>(data, base, lc, f);
        // Table position: v itself for u8 (scale 1 leaves its bits).
        let v = if W16 { v * lc.scale } else { v };
        let i0 = (v as usize).min(lc.last);
        let t = v - i0 as f32;
        let (e0, e1) = (tf[i0], tf[i0 + 1]);
        let mut c = [
            lerp(e0[0], e1[0], t),
            lerp(e0[1], e1[1], t),
            lerp(e0[2], e1[2], t),
            lerp(e0[3], e1[3], t),
        ];
        if c[3] <= 0.0 {
            continue;
        }
        shaded += 1;
        // -- shade: central differences one stored sample either side, or
        //    the cell's own derivative (shade::Normals).
        if scene.params.shading {
            let g = match scene.params.normals {
                Normals::Central => [
                    (tri::<W16>(data, base + 1, lc, f) - tri::<W16>(data, base - 1, lc, f))
                        * lc.gscale[0],
                    (tri::<W16>(data, base + lc.dy, lc, f) - tri::<W16>(data, base - lc.dy, lc, f))
                        * lc.gscale[1],
                    (tri::<W16>(data, base + lc.dz, lc, f) - tri::<W16>(data, base - lc.dz, lc, f))
                        * lc.gscale[2],
                ],
                Normals::Cell => cell_gradient::<W16>(data, base, lc, f),
            };
            c = phong_f32(c, g, r.to_eye);
        }
        // -- composite front to back; terminate early.
        let w = 1.0 - acc[3];
        for ch in 0..4 {
            acc[ch] += w * c[ch];
        }
        if acc[3] >= ert {
            break;
        }
    }
    (acc, (k - r.k0) as u64, shaded)
}

/// The tile loop every fast path shares: bands of [`TILE`] rows go to
/// rayon (each band's rows zeroed first), and [`TILE`]-wide tiles inside a
/// band, clipped to the pixel set's clip rectangle, go to `tile(rows, by0,
/// [x0, y0, x1, y1])`, which renders partial pixel (a, b) into
/// `rows[(b − by0)·pw + a]`. Results are summed. Deterministic for any
/// thread count as long as `tile` computes each pixel alone.
///
/// Every band is a job of its own (`with_max_len(1)`). Rayon's adaptive
/// split otherwise cuts the bands into about two pieces per thread and
/// cuts a piece again only when it is stolen, so a piece nobody stole
/// runs its bands one after another where no idle worker can take them.
/// A volume's cost sits in a few bands (the skull's dense middle), and the
/// worker that drew them ran alone at the end: measured on 2 threads (AMD
/// EPYC, skull 1024², N = 2, 40 frames, each worker's CPU clock printed
/// by a temporary probe) one worker of a rank did 0.125 s of a 0.226 s
/// render while the other did 0.225 s; with a job per band the busier
/// worker's median was within 3 % of the two workers' mean. A band (16 rows of
/// pixels) is a fraction of a millisecond to a few milliseconds of work,
/// a job of rayon's a few microseconds.
pub fn for_each_tile<R>(
    pixels: &PixelSet,
    out: &mut [Rgba],
    tile: impl Fn(&mut [Rgba], u32, [u32; 4]) -> R + Sync,
) -> R
where
    R: Send + Default + std::ops::Add<Output = R>,
{
    let pw = pixels.pw as usize;
    let [a0, b0, a1, b1] = pixels.clip;
    out.par_chunks_mut(pw * TILE as usize)
        .enumerate()
        .with_max_len(1)
        .map(|(band, rows)| {
            rows.fill([0.0; 4]);
            let by0 = band as u32 * TILE;
            let (ya, yb) = (by0.max(b0), (by0 + TILE).min(pixels.ph).min(b1));
            let mut acc = R::default();
            let mut tx = a0;
            while tx < a1 && ya < yb {
                let tx1 = (tx + TILE).min(a1);
                acc = acc + tile(rows, by0, [tx, ya, tx1, yb]);
                tx = tx1;
            }
            acc
        })
        .reduce(R::default, |x, y| x + y)
}

/// Is partial pixel (a, b) in its row's span ([`Scene::row_spans`])?
#[inline(always)]
pub fn in_span(spans: &[[u32; 2]], a: u32, b: u32) -> bool {
    let [s0, s1] = spans[b as usize];
    s0 <= a && a < s1
}

/// Renders a pixel set with the fast scalar path: bands of [`TILE`] rows
/// over rayon, tiles of [`TILE`] columns inside a band ([`for_each_tile`]).
/// Deterministic for any thread count (each pixel is computed alone).
/// Returns its counts: every sample walked is evaluated (no skipping).
pub fn render(scene: &Scene, pixels: &PixelSet, out: &mut [Rgba]) -> Counts {
    assert_eq!(out.len(), pixels.len());
    if pixels.pw == 0 || pixels.ph == 0 {
        return Counts::default();
    }
    let (culled, spans) = scene.cull(pixels);
    let pixels = &culled;
    let lc = LatticeConsts::new(scene);
    let setup = SetupConsts::new(scene);
    let pw = pixels.pw as usize;
    for_each_tile(pixels, out, |rows, by0, [x0, y0, x1, y1]| {
        let mut n = Counts::default();
        for b in y0..y1 {
            let [s0, s1] = spans[b as usize];
            for a in x0.max(s0)..x1.min(s1) {
                let (i, j) = pixels.screen(a, b);
                n.rays += 1;
                if let Some(r) = setup.setup(scene, i, j) {
                    let (c, k, shaded) = march_ray(scene, &lc, &r);
                    rows[(b - by0) as usize * pw + a as usize] = c;
                    n.samples += k;
                    n.shaded += shaded;
                }
            }
        }
        n.evaluated = n.samples;
        n
    })
}
