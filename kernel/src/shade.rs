//! Phong shading with one white headlight at the eye.
//!
//! Scene model: ambient 0.2, diffuse 0.7, specular 0.2, power 10. The light
//! sits at the eye, so light, view and half vectors coincide and
//! n·h = n·l; lighting is two-sided (|n·l|) because a scalar field's
//! gradient points either way across a boundary. The specular term is white
//! and weighted by the sample's opacity, so it stays premultiplied.

/// Ambient coefficient.
pub const AMBIENT: f64 = 0.2;
/// Diffuse coefficient.
pub const DIFFUSE: f64 = 0.7;
/// Specular coefficient.
pub const SPECULAR: f64 = 0.2;
/// Specular power.
pub const SHININESS: i32 = 10;
/// Gradients shorter than this (value units per world unit) are treated as
/// "no surface": the sample gets ambient + diffuse, as if it faced the
/// light, so homogeneous regions are not darkened by noise directions.
pub const GRAD_EPS: f64 = 1e-3;

/// How the gradient that Phong shades with is estimated: part of the
/// scene model (it changes pixels), so every path implements both and is
/// tested against the reference in each.
///
/// - `Central`: central differences one stored sample either side,
///   each taken of the trilinear field (the reference's definition, and
///   the default). Smooth across cell faces; a sample reads the 4×4×4
///   neighbourhood of its cell (the SIMD path: 12 row gathers).
/// - `Cell`: the derivative of the trilinear interpolant inside the
///   sample's cell, from its 8 corners only, which the value already
///   read (the SIMD path: 4 row gathers, none for the gradient). A
///   forward difference across the cell, continuous inside a cell and
///   not across its faces, so shading can show the lattice on smooth
///   surfaces; the README's "Normals" table charts its speed against its
///   distance from `Central`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Normals {
    #[default]
    Central,
    Cell,
}

impl Normals {
    /// The stats and image-parameters name (the `--normals` value).
    pub fn name(self) -> &'static str {
        match self {
            Normals::Central => "central",
            Normals::Cell => "cell",
        }
    }
}

/// Shades a premultiplied sample (f64, reference).
#[inline]
pub fn phong_f64(c: [f64; 4], grad: [f64; 3], to_eye: [f64; 3]) -> [f64; 4] {
    let len = (grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]).sqrt();
    let (factor, spec) = if len < GRAD_EPS {
        (AMBIENT + DIFFUSE, 0.0)
    } else {
        let ndl = ((grad[0] * to_eye[0] + grad[1] * to_eye[1] + grad[2] * to_eye[2]) / len).abs();
        (AMBIENT + DIFFUSE * ndl, SPECULAR * ndl.powi(SHININESS))
    };
    [
        c[0] * factor + c[3] * spec,
        c[1] * factor + c[3] * spec,
        c[2] * factor + c[3] * spec,
        c[3],
    ]
}

/// f32 twin of [`phong_f64`], same operation order.
#[inline(always)]
pub fn phong_f32(c: [f32; 4], grad: [f32; 3], to_eye: [f32; 3]) -> [f32; 4] {
    let len2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2];
    let (factor, spec) = if len2 < (GRAD_EPS * GRAD_EPS) as f32 {
        ((AMBIENT + DIFFUSE) as f32, 0.0)
    } else {
        let ndl =
            ((grad[0] * to_eye[0] + grad[1] * to_eye[1] + grad[2] * to_eye[2]) / len2.sqrt()).abs();
        let n2 = ndl * ndl;
        let n4 = n2 * n2;
        let n8 = n4 * n4;
        (
            AMBIENT as f32 + DIFFUSE as f32 * ndl,
            SPECULAR as f32 * (n8 * n2),
        )
    };
    [
        c[0] * factor + c[3] * spec,
        c[1] * factor + c[3] * spec,
        c[2] * factor + c[3] * spec,
        c[3],
    ]
}
