//! The camera and the global sample lattice along each ray.
//!
//! Scene model (VTK/ParaView defaults): the camera looks at the box centre C
//! from direction d = (cos el·cos az, cos el·sin az, sin el) (azimuth 0
//! puts the eye on +X, elevation 90 on +Z); view-up +Z (+Y when
//! |el| > 89.9°) unless `up` says otherwise (VTK's SetViewUp), then the
//! camera turned `roll_deg` about its view axis (VTK's Roll: view-up
//! rotated by +roll about the direction of projection, so the image turns
//! counter-clockwise); R = ½·|box diagonal|. Orthographic: half image
//! height = R/zoom world units, eye at C + 3R·d. Perspective: vertical field
//! of view `fov`, eye at C + R/sin(fov/2)·d/zoom. Pixel centres at
//! (i+½, j+½); row 0 is the top; screen right = forward × up.
//!
//! A `focal` point replaces C (the orthographic eye then steps back by
//! its distance from the centre too, so the box stays in front), and a
//! `position` replaces d by the unit vector from the focal point to it:
//! a perspective eye sits exactly there with the half-angle tangent
//! tan(fov/2)/zoom (VTK's Zoom); an orthographic one keeps its rule.
use crate::{KernelError, Result};
use glam::DVec3;

/// Largest accepted image edge (a 65536² RGBA f32 image is 64 GiB).
pub const MAX_IMAGE_EDGE: u32 = 65536;

/// Projection type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    Ortho,
    /// Vertical field of view in degrees.
    Persp {
        fov_deg: f64,
    },
}

/// What the user asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    pub az_deg: f64,
    pub el_deg: f64,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Magnification (1 = the volume's bounding sphere fills the height).
    pub zoom: f64,
    /// World direction that points up on the screen ([`DEFAULT_UP`]: +Z,
    /// or +Y when looking along Z).
    pub up: [f64; 3],
    /// Turn of the camera about its view axis, degrees (VTK's Roll:
    /// positive turns the image counter-clockwise).
    pub roll_deg: f64,
    /// The world point the camera looks at (VTK's focal point; world
    /// coordinates are voxel index × spacing). None: the volume's centre.
    pub focal: Option<[f64; 3]>,
    /// The eye's world position (VTK's position), in place of `az_deg` and
    /// `el_deg`: the view direction is from it to the focal point; a
    /// perspective eye sits exactly there (and `zoom` narrows its field of
    /// view, as VTK's Zoom), an orthographic one only takes the direction.
    pub position: Option<[f64; 3]>,
}

/// The largest world coordinate a focal point or position may have (far
/// beyond any volume; keeps every product finite).
pub const MAX_WORLD: f64 = 1e12;

/// The view-up of a camera that says none: +Z (ParaView's for a volume
/// seen from the side).
pub const DEFAULT_UP: [f64; 3] = [0.0, 0.0, 1.0];

/// A validated camera for one volume box.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub spec: CameraSpec,
    pub eye: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    /// Ortho: half extents of the image plane in world units.
    /// Persp: tangents of the half angles.
    pub half_w: f64,
    pub half_h: f64,
}

/// A ray in world space with a unit direction.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

impl Camera {
    /// Builds the camera for the world box [lo, hi].
    pub fn new(spec: CameraSpec, lo: DVec3, hi: DVec3) -> Result<Self> {
        let bad = |m: String| Err(KernelError::BadCamera(m));
        if !(spec.az_deg.is_finite() && spec.el_deg.is_finite()) {
            return bad(format!(
                "view {},{} is not finite",
                spec.az_deg, spec.el_deg
            ));
        }
        if spec.width == 0
            || spec.height == 0
            || spec.width > MAX_IMAGE_EDGE
            || spec.height > MAX_IMAGE_EDGE
        {
            return bad(format!(
                "image size {}x{}: each edge must be between 1 and {MAX_IMAGE_EDGE}",
                spec.width, spec.height
            ));
        }
        if !(spec.zoom.is_finite() && spec.zoom > 0.0 && spec.zoom < 1e6) {
            return bad(format!("zoom {} must be finite and positive", spec.zoom));
        }
        if let Projection::Persp { fov_deg } = spec.projection {
            if !(fov_deg.is_finite() && fov_deg > 0.01 && fov_deg < 179.0) {
                return bad(format!("field of view {fov_deg}° must be in (0.01, 179)"));
            }
        }
        // Scaled by its largest component first: only its direction
        // counts, and a huge or tiny vector must not overflow or vanish.
        let given = DVec3::from_array(spec.up);
        let given = given / given.abs().max_element();
        if !(given.is_finite() && given.length() > 0.5) {
            return bad(format!(
                "view-up ({}, {}, {}) must be a finite non-zero vector",
                spec.up[0], spec.up[1], spec.up[2]
            ));
        }
        if !spec.roll_deg.is_finite() {
            return bad(format!("roll {} is not finite", spec.roll_deg));
        }
        let c_box = 0.5 * (lo + hi);
        let point = |name: &str, p: [f64; 3]| {
            let v = DVec3::from_array(p);
            if v.is_finite() && v.abs().max_element() < MAX_WORLD {
                Ok(v)
            } else {
                Err(KernelError::BadCamera(format!(
                    "{name} ({}, {}, {}) must be finite, each coordinate below {MAX_WORLD:e}",
                    p[0], p[1], p[2]
                )))
            }
        };
        let c = match spec.focal {
            Some(f) => point("focal point", f)?,
            None => c_box,
        };
        // From the eye's position or from azimuth and elevation; "steep"
        // (within 0.1° of a pole) picks +Y as the default view-up.
        let (d, steep) = match spec.position {
            Some(p) => {
                let v = point("position", p)? - c;
                let len = v.length();
                if len <= 1e-9 * (1.0 + c.abs().max_element()) {
                    return bad(format!(
                        "position ({}, {}, {}) is the focal point: the view direction is undefined",
                        p[0], p[1], p[2]
                    ));
                }
                let d = v / len;
                (d, d.z.abs() > 89.9f64.to_radians().sin())
            }
            None => {
                let (az, el) = (spec.az_deg.to_radians(), spec.el_deg.to_radians());
                let d = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                (d, spec.el_deg.abs() > 89.9)
            }
        };
        // Looking along Z, an up of +Z (the default) or −Z (the CT head's)
        // says nothing: +Y, or −Y for −Z, stands in.
        let minus_z = spec.up == [0.0, 0.0, -1.0];
        let world_up = if (spec.up == DEFAULT_UP || minus_z) && steep {
            if minus_z {
                -DVec3::Y
            } else {
                DVec3::Y
            }
        } else {
            given.normalize()
        };
        let forward = -d;
        let side = forward.cross(world_up);
        // A view-up along the view direction leaves "up" undefined.
        if side.length() < 1e-6 {
            return bad(format!(
                "view-up ({}, {}, {}) is parallel to the view direction ({:.3}, {:.3}, {:.3}): give another --up",
                spec.up[0], spec.up[1], spec.up[2], forward.x, forward.y, forward.z
            ));
        }
        let right = side.normalize();
        let up = right.cross(forward);
        let (sr, cr) = spec.roll_deg.to_radians().sin_cos();
        let (right, up) = (cr * right - sr * up, cr * up + sr * right);
        let r = 0.5 * (hi - lo).length();
        if !(r.is_finite() && r > 0.0) {
            return bad("the volume box is empty".into());
        }
        let aspect = spec.width as f64 / spec.height as f64;
        let (eye, half_h) = match (spec.projection, spec.position) {
            // Far enough back that the whole box is in front of the rays'
            // origins, wherever the focal point is (the offset is 0 for
            // the centre, so the default view keeps its bits).
            (Projection::Ortho, _) => (c + (3.0 * r + (c - c_box).length()) * d, r / spec.zoom),
            (Projection::Persp { fov_deg }, None) => {
                let half = (fov_deg.to_radians() * 0.5).tan();
                (
                    c + r / (fov_deg.to_radians() * 0.5).sin() / spec.zoom * d,
                    half,
                )
            }
            (Projection::Persp { fov_deg }, Some(p)) => (
                DVec3::from_array(p),
                (fov_deg.to_radians() * 0.5).tan() / spec.zoom,
            ),
        };
        Ok(Camera {
            spec,
            eye,
            forward,
            right,
            up,
            half_w: half_h * aspect,
            half_h,
        })
    }

    /// Ray through the centre of pixel (i, j), row 0 at the top.
    #[inline]
    pub fn ray(&self, i: u32, j: u32) -> Ray {
        self.ray_at(self.pixel_u(i), self.pixel_v(j))
    }

    /// The horizontal image-plane coordinate of pixel column i's centre.
    #[inline]
    pub fn pixel_u(&self, i: u32) -> f64 {
        ((i as f64 + 0.5) / self.spec.width as f64 * 2.0 - 1.0) * self.half_w
    }

    /// The vertical image-plane coordinate of pixel row j's centre.
    #[inline]
    pub fn pixel_v(&self, j: u32) -> f64 {
        (1.0 - (j as f64 + 0.5) / self.spec.height as f64 * 2.0) * self.half_h
    }

    /// The ray through image-plane point (u, v) ([`Camera::pixel_u`],
    /// [`Camera::pixel_v`]).
    #[inline]
    pub fn ray_at(&self, u: f64, v: f64) -> Ray {
        match self.spec.projection {
            Projection::Ortho => Ray {
                origin: self.ortho_origin(u, v),
                dir: self.forward,
            },
            Projection::Persp { .. } => Ray {
                origin: self.eye,
                dir: (self.forward + u * self.right + v * self.up).normalize(),
            },
        }
    }

    /// The origin of the orthographic ray through image-plane point
    /// (u, v); its direction is `forward`.
    #[inline(always)]
    pub fn ortho_origin(&self, u: f64, v: f64) -> DVec3 {
        self.eye + u * self.right + v * self.up
    }

    /// Image-plane coordinates (u right, v up, as [`Camera::ray_at`] takes
    /// them; a perspective camera's at unit depth) of a world point, or
    /// None if it is behind a perspective eye.
    pub fn to_plane(&self, p: DVec3) -> Option<(f64, f64)> {
        let q = p - self.eye;
        match self.spec.projection {
            Projection::Ortho => Some((q.dot(self.right), q.dot(self.up))),
            Projection::Persp { .. } => {
                let z = q.dot(self.forward);
                if z <= 1e-12 {
                    return None;
                }
                Some((q.dot(self.right) / z, q.dot(self.up) / z))
            }
        }
    }

    /// Continuous pixel coordinates (x right, y down; pixel centres at +½)
    /// of image-plane point (u, v).
    fn plane_to_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let x = (u / self.half_w + 1.0) * 0.5 * self.spec.width as f64;
        let y = (1.0 - v / self.half_h) * 0.5 * self.spec.height as f64;
        (x, y)
    }

    /// Continuous pixel coordinates (x right, y down; pixel centres at +½)
    /// of a world point, or None if it is behind a perspective eye.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let (u, v) = self.to_plane(p)?;
        Some(self.plane_to_pixel(u, v))
    }

    /// The bounding rectangle [u0, v0, u1, v1] on the image plane
    /// ([`Camera::to_plane`]) of a world box's projection, unclipped; None
    /// if a corner is behind a perspective eye.
    pub fn plane_box(&self, lo: DVec3, hi: DVec3) -> Option<[f64; 4]> {
        let r = self.plane_corners(lo, hi)?.iter().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |r, &(u, v)| [r[0].min(u), r[1].min(v), r[2].max(u), r[3].max(v)],
        );
        Some(r)
    }

    /// A world box's 8 corners on the image plane ([`Camera::to_plane`]),
    /// corner c at x = hi.x where bit 0 of c is set (y bit 1, z bit 2);
    /// None if one is behind a perspective eye or so near its plane
    /// (depth below a millionth of its distance) that its coordinates,
    /// ~1/depth, would swamp the one-pixel margins of the rectangles and
    /// spans built on them.
    fn plane_corners(&self, lo: DVec3, hi: DVec3) -> Option<[(f64, f64); 8]> {
        let mut p = [(0.0, 0.0); 8];
        for (c, q) in p.iter_mut().enumerate() {
            let w = DVec3::new(
                if c & 1 == 0 { lo.x } else { hi.x },
                if c & 2 == 0 { lo.y } else { hi.y },
                if c & 4 == 0 { lo.z } else { hi.z },
            );
            if let Projection::Persp { .. } = self.spec.projection {
                let d = w - self.eye;
                if d.dot(self.forward) <= 1e-6 * d.length() {
                    return None;
                }
            }
            *q = self.to_plane(w)?;
        }
        Some(p)
    }

    /// The outline on the image plane ([`Camera::to_plane`]) of a world
    /// box's projection: the convex hull of its corners, counter-clockwise
    /// (u right, v up), unclipped; None if a corner is behind a
    /// perspective eye. Its area is the rays the box can take
    /// ([`Camera::project_box_rows`] is its rasterisation with a margin).
    pub fn plane_outline(&self, lo: DVec3, hi: DVec3) -> Option<Vec<(f64, f64)>> {
        let mut p = self.plane_corners(lo, hi)?;
        p.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        // Andrew's monotone chain: the lower hull left to right, then the
        // upper hull right to left, dropping turns that are not left ones.
        let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
            (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
        };
        let mut hull: Vec<(f64, f64)> = Vec::with_capacity(16);
        for pass in 0..2 {
            let start = hull.len();
            for k in 0..8 {
                let q = if pass == 0 { p[k] } else { p[7 - k] };
                while hull.len() >= start + 2
                    && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
                {
                    hull.pop();
                }
                hull.push(q);
            }
            hull.pop();
        }
        Some(hull)
    }

    /// Pixel rectangle [x0,x1)×[y0,y1) covering the projection of a world
    /// box, clipped to the screen; the whole screen if any corner is behind
    /// a perspective eye (the box then surrounds or straddles the eye).
    pub fn project_box(&self, lo: DVec3, hi: DVec3) -> [u32; 4] {
        let (w, h) = (self.spec.width as f64, self.spec.height as f64);
        let Some([u0, v0, u1, v1]) = self.plane_box(lo, hi) else {
            return [0, 0, self.spec.width, self.spec.height];
        };
        // The map to pixels is monotone (y falls as v rises), so the
        // corners' extremes map to the extremes of their pixels.
        let (ax, ay) = self.plane_to_pixel(u0, v1);
        let (bx, by) = self.plane_to_pixel(u1, v0);
        // One pixel of margin: a pixel whose centre is outside the
        // projected box can still be hit through its corner by rounding.
        let x0 = (ax - 1.0).floor().clamp(0.0, w) as u32;
        let y0 = (ay - 1.0).floor().clamp(0.0, h) as u32;
        let x1 = (bx + 1.0).ceil().clamp(0.0, w) as u32;
        let y1 = (by + 1.0).ceil().clamp(0.0, h) as u32;
        [x0, y0, x1.max(x0), y1.max(y0)]
    }

    /// Per screen row j, the columns [x0, x1) whose rays may meet a world
    /// box: the row's band (one pixel of margin above and below) across
    /// the convex hull of the box's projected corners (the projection of a
    /// box is that hull, under perspective too while every corner is in
    /// front of the eye), widened by a pixel either side as
    /// [`Camera::project_box`] is. Finer than that rectangle: a box seen
    /// at an angle projects to a hexagon that leaves its rectangle's
    /// corners empty. None if a corner is behind a perspective eye.
    pub fn project_box_rows(&self, lo: DVec3, hi: DVec3) -> Option<Vec<[u32; 2]>> {
        let p = self
            .plane_corners(lo, hi)?
            .map(|(u, v)| self.plane_to_pixel(u, v));
        let w = self.spec.width as f64;
        let row = |j: u32| {
            let (ya, yb) = (j as f64 - 1.0, j as f64 + 2.0);
            let (mut xa, mut xb) = (f64::INFINITY, f64::NEG_INFINITY);
            let mut take = |x: f64| {
                xa = xa.min(x);
                xb = xb.max(x);
            };
            // The band's part of the hull is a convex polygon whose corners
            // are hull corners inside the band or where hull edges cross
            // its two lines; every hull edge joins two of the points and
            // every such segment lies in the hull, so the extremes over all
            // 28 segments are the polygon's.
            for (a, &(xa0, ya0)) in p.iter().enumerate() {
                if (ya..=yb).contains(&ya0) {
                    take(xa0);
                }
                for &(xb0, yb0) in &p[a + 1..] {
                    for y in [ya, yb] {
                        if (ya0 - y) * (yb0 - y) < 0.0 {
                            take(xa0 + (y - ya0) / (yb0 - ya0) * (xb0 - xa0));
                        }
                    }
                }
            }
            if xa > xb {
                return [0, 0];
            }
            let x0 = (xa - 1.0).floor().clamp(0.0, w) as u32;
            let x1 = (xb + 1.0).ceil().clamp(0.0, w) as u32;
            [x0, x1.max(x0)]
        };
        Some((0..self.spec.height).map(row).collect())
    }
}

/// Where a ray meets the whole volume, in voxel coordinates, and the global
/// sample lattice along it: sample k sits at t_k = t_entry + (k+½)·step for
/// k < count. Every rank derives it from the *whole* volume box, so a split
/// render samples exactly the points of the whole render.
#[derive(Clone, Copy, Debug)]
pub struct RaySamples {
    /// Entry point in global voxel coordinates (world / spacing).
    pub g0: DVec3,
    /// Direction in voxel coordinates per unit of world length.
    pub gd: DVec3,
    /// World length between samples.
    pub step: f64,
    /// Number of samples inside the volume.
    pub count: u32,
}

/// Intersects a ray with the volume box [0, cells] (voxel coordinates).
/// Returns None when the ray misses the box or the box is behind the eye.
pub fn ray_samples(ray: &Ray, spacing: [f64; 3], cells: [i64; 3], step: f64) -> Option<RaySamples> {
    ray_samples_along(
        ray.origin,
        &RayDir::new(ray.dir, spacing),
        spacing,
        cells,
        step,
    )
}

/// A ray direction in voxel coordinates and its reciprocals: the same for
/// every ray of an orthographic camera, so a frame computes it once
/// ([`crate::march::SetupConsts`]) with the expressions [`ray_samples`]
/// uses, and every ray gets the same bits.
#[derive(Clone, Copy, Debug)]
pub struct RayDir {
    gd: DVec3,
    inv: [f64; 3],
}

impl RayDir {
    /// `dir` (world) over voxels of `spacing`.
    pub fn new(dir: DVec3, spacing: [f64; 3]) -> Self {
        let gd = dir / DVec3::from_array(spacing);
        RayDir {
            gd,
            inv: [0, 1, 2].map(|a| 1.0 / gd[a]),
        }
    }
}

/// [`ray_samples`] of a ray from `origin` along `dir`. Inlined into the
/// per-ray setup (`march::SetupConsts::setup`), which runs it once per ray.
#[inline(always)]
pub fn ray_samples_along(
    origin: DVec3,
    dir: &RayDir,
    spacing: [f64; 3],
    cells: [i64; 3],
    step: f64,
) -> Option<RaySamples> {
    // x / 1 is x exactly: unit spacing (most volumes) needs no division.
    let go = if spacing == [1.0; 3] {
        origin
    } else {
        origin / DVec3::from_array(spacing)
    };
    let gd = dir.gd;
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let hi = cells[a] as f64;
        if gd[a] == 0.0 {
            if go[a] < 0.0 || go[a] > hi {
                return None;
            }
        } else {
            let inv = dir.inv[a];
            let (ta, tb) = ((0.0 - go[a]) * inv, (hi - go[a]) * inv);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    if t1.is_nan() || t1 <= t0 {
        return None;
    }
    // The samples are floor((t1 − t0)/step + 0.5): fewer than one exactly
    // when x < 1, and for x ≥ 1 (or NaN) the conversion's truncation is
    // the floor, without the libm call `floor` is on baseline x86-64 (no
    // SSE4.1): this runs once per ray.
    let x = (t1 - t0) / step + 0.5;
    if x < 1.0 {
        return None;
    }
    Some(RaySamples {
        g0: go + t0 * gd,
        gd,
        step,
        count: x.min(u32::MAX as f64) as u32,
    })
}
