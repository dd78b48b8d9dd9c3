//! The view-dependent partition of one frame (Garcia & Shen 2002, 3.3,
//! 3.5, 3.7: boxes, pixel sets, depth order): pure functions of the manifest and the camera, computed the
//! same way on every rank, so no rank ever has to ask another where its
//! pixels are.
use crate::prepare::Manifest;
use crate::Result;
use comm::gather::TileMap;
use comm::partition::{self, KdBox, Layout, PixelPattern, Plane};
use comm::strategy::{CompositePlan, Precision};
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::reference::PixelSet;

/// View-dependent partition of one frame.
pub struct FramePlan {
    pub layout: Layout,
    pub camera: Camera,
    pub boxes: Vec<KdBox>,
    pub planes: partition::Planes,
    pub columns_first: bool,
    pub width: u32,
    pub height: u32,
}

impl FramePlan {
    /// Builds the plan.
    pub fn new(m: &Manifest, spec: CameraSpec) -> Result<Self> {
        Self::of_tree(m.layout()?, m.cells(), m.spacing, m.tree()?, spec)
    }

    /// The plan of any layout over a volume of `cells` split at the voxel
    /// medians (the compositing benchmark uses it without a volume).
    pub fn of(
        layout: Layout,
        cells: [i64; 3],
        spacing: [f64; 3],
        spec: CameraSpec,
    ) -> Result<Self> {
        let tree = partition::kd_tree(cells, layout.g())?;
        Self::of_tree(layout, cells, spacing, tree, spec)
    }

    /// The plan of a given Kd tree (boxes and planes).
    pub fn of_tree(
        layout: Layout,
        cells: [i64; 3],
        spacing: [f64; 3],
        (boxes, planes): (Vec<KdBox>, partition::Planes),
        spec: CameraSpec,
    ) -> Result<Self> {
        let hi = glam::DVec3::new(
            cells[0] as f64 * spacing[0],
            cells[1] as f64 * spacing[1],
            cells[2] as f64 * spacing[2],
        );
        let camera = Camera::new(spec, glam::DVec3::ZERO, hi)?;
        let r = camera.project_box(glam::DVec3::ZERO, hi);
        // 3.5: the longer side of the projected box is interleaved first.
        let columns_first = (r[2] - r[0]) >= (r[3] - r[1]);
        Ok(FramePlan {
            layout,
            camera,
            boxes,
            planes,
            columns_first,
            width: spec.width,
            height: spec.height,
        })
    }

    /// Pixel pattern of a rank.
    pub fn pattern(&self, rank: usize) -> PixelPattern {
        partition::pixel_pattern(self.layout.local(rank), self.layout.i, self.columns_first)
    }

    /// Is the lower side of a Kd plane nearer the eye?
    pub fn lower_first(&self, p: Plane, spacing: [f64; 3]) -> bool {
        match self.camera.spec.projection {
            // Parallel rays travel along `forward`: they meet the lower
            // side first when forward points up the axis.
            Projection::Ortho => self.camera.forward[p.axis] > 0.0,
            Projection::Persp { .. } => self.camera.eye[p.axis] / spacing[p.axis] < p.pos as f64,
        }
    }

    /// The pixel set of a rank: its pattern, clipped to the projection of
    /// its group's box (3.5: P²/2^i pixels is an upper bound).
    pub fn pixel_set(&self, rank: usize, spacing: [f64; 3]) -> PixelSet {
        let p = self.pattern(rank);
        let (pw, ph) = p.partial_size(self.width, self.height);
        let b = self.boxes[self.layout.group(rank)];
        let w = |v: [i64; 3]| {
            glam::DVec3::new(
                v[0] as f64 * spacing[0],
                v[1] as f64 * spacing[1],
                v[2] as f64 * spacing[2],
            )
        };
        PixelSet {
            ox: p.ox,
            oy: p.oy,
            sx: p.sx,
            sy: p.sy,
            pw,
            ph,
            clip: [0, 0, pw, ph],
        }
        .restricted(self.camera.project_box(w(b.lo), w(b.hi)))
    }

    /// The groups front to back for this view (3.7: the Kd tree orders
    /// its boxes by which side of each plane the eye is on).
    pub fn depth_order(&self, spacing: [f64; 3]) -> Vec<usize> {
        partition::kd_order(&self.planes, self.layout.g(), &|p| {
            self.lower_first(p, spacing)
        })
    }

    /// What a rank composites with: the ranks of its local id, front to
    /// back, and its partial image size.
    pub fn composite_plan(
        &self,
        rank: usize,
        spacing: [f64; 3],
        precision: Precision,
    ) -> CompositePlan {
        let l = self.layout.local(rank);
        let order: Vec<usize> = self
            .depth_order(spacing)
            .into_iter()
            .map(|g| self.layout.rank(g, l))
            .collect();
        let me = order
            .iter()
            .position(|&r| r == rank)
            .expect("every group is in the depth order");
        let (pw, ph) = self.pattern(rank).partial_size(self.width, self.height);
        CompositePlan {
            order,
            me,
            pw,
            ph,
            precision,
        }
    }
}

impl TileMap for FramePlan {
    fn pattern(&self, rank: usize) -> PixelPattern {
        FramePlan::pattern(self, rank)
    }
}
