//! Verification of the renderer's own accuracy by discretization error
//! analysis (Etiene et al., "Verifying volume rendering using
//! discretization error analysis", IEEE TVCG 20(1), 2014).
//!
//! The paper under study (Garcia & Shen 2002) measures image quality
//! only against another rendering. Here the reference integrator
//! (`kernel::reference`, the truth every fast path is tested against) is
//! itself checked on a field whose values are known everywhere, the
//! Marschner–Lobb function: if the error does not fall at the rate the
//! method's order predicts as a discretization parameter halves, the
//! integrator has a bug that no image-against-image comparison would find.
//!
//! Two parameters are refined, each with the other held fixed:
//! - the step along a ray, on the analytic field (no grid error). The
//!   exact integral is unknown in closed form, so, as Etiene et al. do,
//!   the error is taken between successive halvings: D_k = ‖I(h_k) −
//!   I(h_k/2)‖ ≈ C·h_k^p·(1 − 2^−p), and the observed order is
//!   p = log2(D_k / D_{k+1}).
//! - the grid spacing, at a fixed step in world units: the lattice render
//!   against the analytic field rendered with the same samples, so the
//!   step error cancels and what is left is reconstruction. Two lattices:
//!   exact values at the nodes in f64 (the method alone) and the u8
//!   volume ivr actually stores (the method plus 8-bit quantization).
//!
//! Emission–absorption only (shading off, no early termination), as in
//! Etiene et al.: Phong's gradient is a separate approximation with its
//! own order.
use crate::Result;
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::datasets::marschner_lobb;
use kernel::domain::Domain;
use kernel::reference::{render, Field, LatticeField, PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;
use kernel::Rgba;

/// One refinement study: the parameter at each level, the error there
/// and the observed order between successive levels.
#[derive(Clone, Debug, PartialEq)]
pub struct Convergence {
    /// What is refined and against what.
    pub what: String,
    /// The parameter at each level (step in voxels of the grid, or grid
    /// spacing as a fraction of the box edge).
    pub h: Vec<f64>,
    /// RMS error over every pixel and RGBA channel (premultiplied, [0, 1]).
    pub error: Vec<f64>,
    /// log2(error[k] / error[k + 1]) (NaN where an error is 0).
    pub order: Vec<f64>,
}

impl Convergence {
    fn new(what: String, h: Vec<f64>, error: Vec<f64>) -> Self {
        let order = error
            .windows(2)
            .map(|w| (w[0] / w[1]).log2())
            .map(|p| if p.is_finite() { p } else { f64::NAN })
            .collect();
        Convergence {
            what,
            h,
            error,
            order,
        }
    }

    /// The order between the two finest levels (the asymptotic estimate).
    pub fn finest_order(&self) -> f64 {
        self.order.last().copied().unwrap_or(f64::NAN)
    }

    /// Least-squares slope of log2(error) against log2(h) over the
    /// `last` finest levels: one order for a range, less noisy than a
    /// single ratio.
    pub fn fitted_order(&self, last: usize) -> f64 {
        let k = self.h.len().min(self.error.len());
        let pts: Vec<(f64, f64)> = (k.saturating_sub(last)..k)
            .map(|j| (self.h[j].log2(), self.error[j].log2()))
            .filter(|p| p.1.is_finite())
            .collect();
        let n = pts.len() as f64;
        if n < 2.0 {
            return f64::NAN;
        }
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        sxy / sxx
    }
}

/// The analytic Marschner–Lobb field in global voxel coordinates of an
/// n³ lattice over [−1, 1]³, values 0–255 like a voxel.
struct Analytic(usize);

impl Analytic {
    fn coord(&self, v: f64) -> f64 {
        -1.0 + 2.0 * v / (self.0 - 1) as f64
    }
}

impl Field for Analytic {
    fn value(&self, g: [f64; 3]) -> f64 {
        255.0 * marschner_lobb(self.coord(g[0]), self.coord(g[1]), self.coord(g[2]))
    }
    fn gradient(&self, _g: [f64; 3], _s: [f64; 3]) -> [f64; 3] {
        // Shading is off in every study here.
        [0.0; 3]
    }
}

/// The exact field at the nodes of an n³ lattice, in f64, interpolated
/// trilinearly: the reconstruction without quantization. Node values are
/// evaluated when needed (no n³ array, so fine grids cost no memory).
struct ExactLattice(usize);

impl Field for ExactLattice {
    fn value(&self, g: [f64; 3]) -> f64 {
        let n = self.0;
        let a = Analytic(n);
        let mut c = [0f64; 3];
        let mut f = [0f64; 3];
        for k in 0..3 {
            let x = g[k].clamp(0.0, (n - 1) as f64);
            c[k] = x.floor().min((n - 2) as f64);
            f[k] = x - c[k];
        }
        let mut s = 0.0;
        for (dk, wk) in [(0.0, 1.0 - f[2]), (1.0, f[2])] {
            for (dj, wj) in [(0.0, 1.0 - f[1]), (1.0, f[1])] {
                for (di, wi) in [(0.0, 1.0 - f[0]), (1.0, f[0])] {
                    s += wi * wj * wk * a.value([c[0] + di, c[1] + dj, c[2] + dk]);
                }
            }
        }
        s
    }
    fn gradient(&self, _g: [f64; 3], _s: [f64; 3]) -> [f64; 3] {
        [0.0; 3]
    }
}

/// Image size and view of every study frame.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub size: u32,
    pub az_deg: f64,
    pub el_deg: f64,
}

impl Default for View {
    fn default() -> Self {
        // A generic view: at az 0, el 30 most chords through the 41³ box
        // are 80 voxels, a multiple of every step studied, which hides
        // the end-segment error (see `step_convergence`).
        View {
            size: 64,
            az_deg: 20.0,
            el_deg: 25.0,
        }
    }
}

fn frame(vol: &Volume, view: View, step: f64, field: &dyn Field) -> Result<Vec<Rgba>> {
    let tf = TransferFunction::preset("ml")?;
    let c = vol.cells();
    let hi =
        glam::DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * glam::DVec3::from(vol.spacing);
    let spec = CameraSpec {
        az_deg: view.az_deg,
        el_deg: view.el_deg,
        projection: Projection::Ortho,
        width: view.size,
        height: view.size,
        zoom: 1.0,
        up: kernel::camera::DEFAULT_UP,
        roll_deg: 0.0,
        focal: None,
        position: None,
    };
    let lat = vol.whole_lattice();
    let sc = Scene::new(
        lat.view(),
        Domain::WHOLE,
        Camera::new(spec, glam::DVec3::ZERO, hi)?,
        vol.spacing,
        c,
        &tf,
        RenderParams {
            step,
            shading: false,
            ert: 1.0,
            ..RenderParams::default()
        },
        1.0,
    )?;
    let px = PixelSet::full(view.size, view.size);
    let mut out = vec![[0.0f32; 4]; px.len()];
    render(&sc, field, &px, &mut out);
    Ok(out)
}

fn rms(a: &[Rgba], b: &[Rgba]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    (s / (4 * a.len().max(1)) as f64).sqrt()
}

/// Step refinement on the analytic field of an n³ box: the error between
/// successive halvings of `step0` (in voxels), `levels` + 1 renders.
///
/// What to expect: samples sit at the midpoints of equal segments (the
/// midpoint rule, second order inside the ray), but a ray takes
/// round(L/h) segments of its chord L, so its last one overhangs or falls
/// short of the box by up to h/2 — an O(h) term. The observed order lies
/// between the two (measured 1.2–1.6 per halving from 2 to 1/32 voxel,
/// fit 1.46 over the finest four levels); it has not settled on either
/// in that range, and the O(h) end term makes the integrator first order
/// asymptotically.
pub fn step_convergence(n: usize, view: View, step0: f64, levels: usize) -> Result<Convergence> {
    let vol = kernel::datasets::ml(n)?;
    let field = Analytic(n);
    let steps: Vec<f64> = (0..=levels).map(|k| step0 / (1u64 << k) as f64).collect();
    let imgs = steps
        .iter()
        .map(|&s| frame(&vol, view, s, &field))
        .collect::<Result<Vec<_>>>()?;
    let err = imgs.windows(2).map(|w| rms(&w[0], &w[1])).collect();
    Ok(Convergence::new(
        format!("step (voxels of {n}³), analytic field, successive halvings"),
        steps[..levels].to_vec(),
        err,
    ))
}

/// Grid refinement: n = m·2^j + 1 nodes per axis for j = 0..levels, at a
/// step of `step_box` box edges; each lattice render against the
/// analytic field rendered with the same samples. `quantized`: the u8
/// volume ivr stores, else exact node values in f64.
pub fn grid_convergence(
    m: usize,
    levels: usize,
    view: View,
    step_box: f64,
    quantized: bool,
) -> Result<Convergence> {
    let mut h = Vec::new();
    let mut err = Vec::new();
    for j in 0..=levels {
        let n = m * (1 << j) + 1;
        let vol = kernel::datasets::ml(n)?;
        // The same step in world units at every level.
        let step = step_box * (n - 1) as f64;
        let exact = frame(&vol, view, step, &Analytic(n))?;
        let approx = if quantized {
            let lat = vol.whole_lattice();
            frame(&vol, view, step, &LatticeField(lat.view()))?
        } else {
            frame(&vol, view, step, &ExactLattice(n))?
        };
        h.push(1.0 / (n - 1) as f64);
        err.push(rms(&exact, &approx));
    }
    Ok(Convergence::new(
        format!(
            "grid spacing (box edges), {} lattice vs analytic field, step {step_box} box edges",
            if quantized { "u8" } else { "f64" }
        ),
        h,
        err,
    ))
}

/// The three studies `ivr report` prints (and `tests/study.rs` bounds):
/// step 2 → 1/32 voxel on the 41³ box; grids 17³ → 513³.
///
/// What the grid studies show: trilinear reconstruction is second order,
/// but Marschner–Lobb oscillates about 6 times across the box, so the
/// coarse grids are far from the asymptotic range and the f64 order climbs
/// towards 2 only past 129³. The u8 lattice follows it until the
/// reconstruction error nears 8-bit quantization (half a level, about
/// 0.2 % of the range, which does not shrink with the grid), then its
/// order falls below the f64 one: the plateau every 8-bit volume has.
pub fn standard(view: View) -> Result<Vec<Convergence>> {
    Ok(vec![
        step_convergence(kernel::datasets::ML_DEFAULT_N, view, 2.0, 6)?,
        grid_convergence(16, 5, view, STEP_BOX, false)?,
        grid_convergence(16, 5, view, STEP_BOX, true)?,
    ])
}

/// Step of the grid studies: 1/256 of the box edge (a voxel of 257³, two
/// of 513³), fixed in world units so the step error cancels between the
/// lattice and the analytic render.
pub const STEP_BOX: f64 = 1.0 / 256.0;
