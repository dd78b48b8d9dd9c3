//! The manifest of a prepared directory: which rank file holds which
//! rank's share (Garcia & Shen 2002, 3.2–3.4), written by
//! [`crate::prepare::prepare`] beside the rank files and read by every
//! rank before it loads its own.
use super::balance::{planes_text, BalanceMode, PlaneRecord, Split};
use crate::{DriverError, Result};
use comm::partition::Layout;
use kernel::domain::Domain;
use kernel::rankfile::RankMeta;
use kernel::volume::{LatticeDesc, Voxel};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Manifest file name inside a prepared directory.
pub const MANIFEST: &str = "manifest.json";

/// One rank's entry in the manifest.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RankEntry {
    pub rank: usize,
    pub group: usize,
    pub local: usize,
    pub file: String,
    pub box_lo: [i64; 3],
    pub box_hi: [i64; 3],
    pub offset: [i64; 3],
    pub stride: [i64; 3],
    pub voxels: usize,
}

/// What `ivr prepare` writes next to the rank files.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub ranks: usize,
    pub interleave: u32,
    pub filter: String,
    pub volume: String,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    /// How the Kd planes were placed: "voxels" (the paper; manifests
    /// older than #14 say nothing and mean this) or "cost".
    #[serde(default = "voxels")]
    pub balance: String,
    /// The Kd planes (empty in older manifests: the voxel split's).
    #[serde(default)]
    pub planes: Vec<PlaneRecord>,
    pub entries: Vec<RankEntry>,
    /// The data values voxels 0 and 255 stand for, when the input's values
    /// were mapped onto 0..255 (u16, i16, f32; absent for u8 data and in
    /// older manifests): what a control-point `--tf` in data units needs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_units: Option<[f64; 2]>,
    /// The width of the stored samples: "u8" or "u16" (#12; older
    /// manifests say nothing and mean u8).
    #[serde(default = "u8_name")]
    pub voxel: String,
}

fn voxels() -> String {
    BalanceMode::Voxels.name().into()
}

fn u8_name() -> String {
    Voxel::U8.name().into()
}

impl Manifest {
    /// [`Manifest::data_units`] as the kernel takes it.
    pub fn units(&self) -> Option<kernel::transfer::DataUnits> {
        self.data_units
            .map(|[min, max]| kernel::transfer::DataUnits { min, max })
    }
    /// The width of its samples (checked by [`read_manifest`]).
    pub fn voxel(&self) -> Voxel {
        Voxel::parse(&self.voxel).unwrap_or_default()
    }
    /// The layout it describes.
    pub fn layout(&self) -> Result<Layout> {
        Ok(Layout::new(self.ranks, self.interleave)?)
    }
    /// How its planes were placed.
    pub fn balance(&self) -> Result<BalanceMode> {
        BalanceMode::parse(&self.balance)
    }
    /// Its Kd split.
    pub fn split(&self) -> Result<Split> {
        let mode = self.balance()?;
        if self.planes.is_empty() && mode == BalanceMode::Voxels {
            return Split::voxels(self.cells(), self.layout()?);
        }
        Ok(Split {
            mode,
            planes: PlaneRecord::planes(&self.planes),
        })
    }
    /// Its Kd boxes and planes, checked against the volume.
    pub fn tree(&self) -> Result<(Vec<comm::partition::KdBox>, comm::partition::Planes)> {
        let s = self.split()?;
        Ok(comm::partition::kd_tree_from_planes(
            self.cells(),
            self.layout()?.g(),
            &s.planes,
        )?)
    }
    /// Cells of the whole volume.
    pub fn cells(&self) -> [i64; 3] {
        self.dims.map(|d| d as i64 - 1)
    }
    /// What rank `rank`'s file header must say (every field follows from
    /// its entry): the lattice covering its box, its domain, its step.
    pub fn meta(&self, rank: usize) -> RankMeta {
        let e = &self.entries[rank];
        RankMeta {
            desc: LatticeDesc::covering(e.offset, e.stride, e.box_lo, e.box_hi)
                .with_voxel(self.voxel()),
            volume_dims: self.dims,
            spacing: self.spacing,
            domain: Domain::new(e.box_lo, e.box_hi, self.cells()),
            lattice_step: kernel::interleave::lattice_step(e.stride),
            rank: rank as u32,
        }
    }
}

/// Reads and checks a manifest.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let p = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| DriverError::Usage(format!("{}: not a valid manifest: {e}", p.display())))?;
    if m.format != "ivr-prepared" || m.version != 1 {
        return Err(DriverError::Usage(format!(
            "{}: not an ivr manifest of version 1",
            p.display()
        )));
    }
    let l = m
        .layout()
        .map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    if m.entries.len() != l.n || m.entries.iter().enumerate().any(|(r, e)| e.rank != r) {
        return Err(DriverError::Usage(format!(
            "{}: manifest lists {} rank files for {} ranks (or out of order)",
            p.display(),
            m.entries.len(),
            l.n
        )));
    }
    check_against_plan(&m).map_err(|e| DriverError::Usage(format!("{}: {e}", p.display())))?;
    Ok(m)
}

/// Every field of a manifest is determined by the volume's dims, spacing,
/// N, i, the filter and the Kd planes: recompute the plan and name the
/// first field that differs (an edited or corrupted manifest must not
/// render silently).
fn check_against_plan(m: &Manifest) -> std::result::Result<(), String> {
    kernel::volume::Volume::check(m.dims, m.spacing).map_err(|e| e.to_string())?;
    if Voxel::parse(&m.voxel).is_none() {
        return Err(format!("voxel is '{}', not u8 or u16", m.voxel));
    }
    let filter = kernel::interleave::Filter::parse(&m.filter).map_err(|e| e.to_string())?;
    let layout = m.layout().map_err(|e| e.to_string())?;
    // Voxel planes are a function of the dims; cost planes of the data,
    // so only their shape can be checked: one per node, on its longest
    // axis, strictly inside it (kd_tree_from_planes).
    let split = m.split().map_err(|e| e.to_string())?;
    if split.mode == BalanceMode::Voxels {
        let want = Split::voxels(m.cells(), layout).map_err(|e| e.to_string())?;
        // The same planes in any order (replay looks them up by node).
        let sorted = |p: &comm::partition::Planes| {
            let mut v: Vec<(usize, usize, usize, i64)> =
                p.iter().map(|&(a, c, q)| (a, c, q.axis, q.pos)).collect();
            v.sort();
            v
        };
        if sorted(&want.planes) != sorted(&split.planes) {
            return Err(format!(
                "planes are {}, but a voxel split of {}x{}x{} at N={} i={} gives {}",
                planes_text(&m.planes),
                m.dims[0],
                m.dims[1],
                m.dims[2],
                m.ranks,
                m.interleave,
                planes_text(&PlaneRecord::of(&want.planes))
            ));
        }
    }
    let want = super::plan(&m.volume, m.dims, m.spacing, layout, filter, &split)
        .map_err(|e| e.to_string())?;
    for (e, w) in m.entries.iter().zip(&want.entries) {
        let fields = [
            field("group", &e.group, &w.group),
            field("local", &e.local, &w.local),
            field("file", &e.file, &w.file),
            field("box_lo", &e.box_lo, &w.box_lo),
            field("box_hi", &e.box_hi, &w.box_hi),
            field("offset", &e.offset, &w.offset),
            field("stride", &e.stride, &w.stride),
            field("voxels", &e.voxels, &w.voxels),
        ];
        if let Some((f, have, exp)) = first_difference(&fields) {
            return Err(format!(
                "rank {}: {f} is {have}, but {}x{}x{} at N={} i={} gives {exp}",
                e.rank, m.dims[0], m.dims[1], m.dims[2], m.ranks, m.interleave
            ));
        }
    }
    Ok(())
}

/// One field of a consistency check: its name, the value found and the
/// value expected, as text.
pub type Field = (&'static str, String, String);

/// A field as found and as expected (compared by their `Debug` text, which
/// is also what the error shows).
pub fn field<T: std::fmt::Debug + ?Sized>(name: &'static str, have: &T, want: &T) -> Field {
    (name, format!("{have:?}"), format!("{want:?}"))
}

/// The first field whose found and expected values differ.
pub fn first_difference(fields: &[Field]) -> Option<&Field> {
    fields.iter().find(|f| f.1 != f.2)
}
