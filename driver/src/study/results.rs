//! results.csv: one row per run of a sweep, written by [`super::sweep`]
//! and read by the charts, the model and the report (so every figure can
//! be regenerated from the file alone).
use crate::{DriverError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One row of results.csv.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Row {
    pub id: String,
    /// "grid" (the paper's N × i × size grid) or the knob the row varies:
    /// filter, step, ert, precision, opacity, or "break".
    pub series: String,
    /// What the row varies, e.g. "step=2" or "view inside".
    pub label: String,
    pub status: String,
    pub error: String,
    pub dataset: String,
    pub dims: String,
    pub ranks: usize,
    pub interleave: u32,
    pub groups: usize,
    pub width: u32,
    pub height: u32,
    pub filter: String,
    pub step: f64,
    pub ert: f64,
    pub precision: String,
    pub opacity_correction: bool,
    pub skip: bool,
    pub tf: String,
    pub view: String,
    pub backend: String,
    pub isa: String,
    pub threads: usize,
    pub repeat: usize,
    pub render_s_max: f64,
    pub load_imbalance_pct: f64,
    pub composite_s: f64,
    pub convert_s: f64,
    pub gather_s: f64,
    pub rearrange_s: f64,
    pub frame_s: f64,
    /// render_s_max + the communication stages: what N nodes would see.
    pub frame_s_emulated: f64,
    pub frame_s_emulated_min: f64,
    pub frame_s_emulated_max: f64,
    pub composite_stages: u32,
    pub bytes_sent: u64,
    pub resident_voxels_max: u64,
    pub resident_bytes_max: u64,
    pub samples_total: u64,
    pub samples_evaluated: u64,
    pub msamples_per_s: f64,
    pub max_abs: Option<u8>,
    pub mean_abs: Option<f64>,
    /// Empty when the image equals the reference (PSNR = ∞) or failed.
    pub psnr_db: Option<f64>,
    pub ssim: Option<f64>,
    pub image: String,
    /// The reference image the row is scored against.
    pub reference: String,
    /// Logical cores of the machine that ran the row (0: not recorded,
    /// a CSV from before the column existed).
    #[serde(default)]
    pub cores: usize,
    /// Its CPU model, as /proc/cpuinfo names it.
    #[serde(default)]
    pub cpu: String,
    /// Compositing strategy (empty: a CSV from before the column, when
    /// binary swap was the only one).
    #[serde(default)]
    pub compositor: String,
    /// How the Kd planes were placed (empty: a CSV from before the
    /// column, when the voxel split was the only one).
    #[serde(default)]
    pub balance: String,
    /// (max − mean)/max of the ranks' work (`prepare::balance::kernel_work`:
    /// evaluated samples, `CELL_COST` of those the cell mask passed over,
    /// `EMPTY_COST` of the skipped ones and `RAY_COST`
    /// of each ray set up; before c5ef627 no cell term, before 46bee61 10 of each partial-image pixel,
    /// before 57aca14 a quarter of the skipped ones and no pixels), percent.
    #[serde(default)]
    pub work_imbalance_pct: f64,
    /// Frames per second at steady state with overlap, from the stages
    /// (the stats' `frames_per_s_emulated`; 0: a CSV from before #10).
    #[serde(default)]
    pub frames_per_s: f64,
}

impl Row {
    /// The strategy the row composited with.
    pub fn strategy(&self) -> comm::strategy::Strategy {
        comm::strategy::Strategy::parse(&self.compositor)
            .unwrap_or(comm::strategy::Strategy::BinarySwap)
    }
}

/// Writes rows atomically.
pub fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| DriverError::Usage(format!("{}: {e}", path.display())))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| DriverError::Usage(format!("{}: {e}", path.display())))?;
    Ok(kernel::image::write_atomic(path, &bytes)?)
}

/// Reads results.csv.
pub fn read_csv(path: &Path) -> Result<Vec<Row>> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| DriverError::Usage(format!("{}: {e}", path.display())))?;
    r.deserialize()
        .map(|x| x.map_err(|e| DriverError::Usage(format!("{}: {e}", path.display()))))
        .collect()
}
