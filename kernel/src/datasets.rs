//! Built-in datasets: two small real volumes shipped in the repository
//! (`data/`, provenance in `data/README.md`), two larger real ones read
//! from a data folder, and three synthetic volumes generated
//! deterministically in code.
use crate::volume::Volume;
use crate::{KernelError, Result};
use rayon::prelude::*;
use std::path::PathBuf;

/// Names accepted by `--dataset`.
pub const NAMES: &[&str] = &[
    "hipip",
    "head",
    "ml",
    "shockwave",
    "skull",
    "shell",
    "chest",
    "brain",
];

static HIPIP: &[u8] = include_bytes!("../../data/hipip_68x68x68_uint8.raw");
static HEADSQ: &[u8] = include_bytes!("../../data/headsq_64x64x93_uint8.raw");

/// Marschner–Lobb constants (Marschner & Lobb 1994): f_M = 6, α = 0.25.
pub const ML_FM: f64 = 6.0;
/// See [`ML_FM`].
pub const ML_ALPHA: f64 = 0.25;
/// Default Marschner–Lobb lattice edge.
pub const ML_DEFAULT_N: usize = 41;

/// The Marschner–Lobb test function on [−1,1]³, values in [0,1].
pub fn marschner_lobb(x: f64, y: f64, z: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * ML_FM * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * z / 2.0).sin() + ML_ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ML_ALPHA))
}

/// Default transfer-function preset for a dataset.
pub fn default_tf(name: &str) -> &'static str {
    match name {
        "hipip" => "hipip",
        "head" | "chest" => "ct-bone",
        "ml" => "ml",
        "shockwave" => "shockwave",
        "skull" => "skull",
        "brain" => "mri",
        "shell" => "shell",
        _ => "gray",
    }
}

/// The view-up a dataset is shown with when `--up` is not given: the way
/// its modality is usually shown. The CT head is stored feet up (VTK's
/// headsq, whose examples view it with view-up (0, 0, −1)), so −Z shows
/// it right side up; every other dataset keeps +Z
/// ([`crate::camera::DEFAULT_UP`]).
pub fn default_up(name: &str) -> [f64; 3] {
    match name {
        "head" => [0.0, 0.0, -1.0],
        _ => crate::camera::DEFAULT_UP,
    }
}

fn generate(dims: [usize; 3], f: impl Fn(usize, usize, usize) -> u8 + Sync) -> Vec<u8> {
    let mut data = vec![0u8; dims[0] * dims[1] * dims[2]];
    data.par_chunks_mut(dims[0] * dims[1])
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    slab[i + dims[0] * j] = f(i, j, k);
                }
            }
        });
    data
}

fn to_u8(v: f64) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Marschner–Lobb sampled on an n³ lattice over [−1,1]³.
pub fn ml(n: usize) -> Result<Volume> {
    if n < 2 {
        return Err(KernelError::BadVolume(format!(
            "Marschner-Lobb size {n} must be at least 2"
        )));
    }
    let c = |i: usize| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
    Volume::new(
        "ml",
        [n; 3],
        [1.0; 3],
        generate([n; 3], |i, j, k| to_u8(marschner_lobb(c(i), c(j), c(k)))),
    )
}

/// Stand-in for the paper's shockwave (128³): four concentric, slightly
/// eccentric spherical fronts, each with a sharp leading edge and an
/// exponential tail behind it, over a faint background.
pub fn shockwave(n: usize) -> Result<Volume> {
    let h = (n - 1) as f64;
    let data = generate([n; 3], |i, j, k| {
        let p = [i as f64 / h - 0.5, j as f64 / h - 0.5, k as f64 / h - 0.5];
        let mut v: f64 = 0.04;
        for f in 0..4 {
            let ff = f as f64;
            // Centres drift along +x and +z: the fronts are eccentric.
            let c = [0.03 * ff, 0.0, 0.015 * ff];
            let r = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
            let front = 0.12 + 0.1 * ff;
            let d = front - r; // > 0 behind the front
            if d >= 0.0 {
                v += (0.95 - 0.18 * ff) * (-d / 0.025).exp();
            }
        }
        to_u8(v)
    });
    Volume::new("shockwave", [n; 3], [1.0; 3], data)
}

/// Stand-in for the paper's skull (256³). **Synthetic**: an ellipsoidal
/// head of soft tissue and brain inside a bone shell, with the dense
/// material (thick facial bone, jaw, teeth) concentrated on the −y side,
/// as the paper's skull concentrates its data on one side (Figure 6).
pub fn skull(n: usize) -> Result<Volume> {
    let h = (n - 1) as f64;
    let data = generate([n; 3], |i, j, k| {
        let (x, y, z) = (
            i as f64 / h * 2.0 - 1.0,
            j as f64 / h * 2.0 - 1.0,
            k as f64 / h * 2.0 - 1.0,
        );
        // Head ellipsoid radius (normalized) and shell.
        let e = ((x / 0.72).powi(2) + (y / 0.85).powi(2) + ((z - 0.05) / 0.8).powi(2)).sqrt();
        let mut v: f64 = 0.0;
        if e < 1.0 {
            v = 0.25; // skin and soft tissue
        }
        // Bone shell: thicker towards −y (the face).
        let front = (-y).max(0.0);
        let thick = 0.05 + 0.09 * front;
        if e < 0.95 && e > 0.95 - thick {
            v = 0.72 + 0.2 * front;
        }
        if e <= 0.95 - thick {
            v = 0.36 + 0.04 * (8.0 * x).sin() * (7.0 * z).cos(); // brain
        }
        // Jaw and teeth: dense arcs low on the front.
        let jaw_r = ((x / 0.5).powi(2) + ((y + 0.45) / 0.35).powi(2)).sqrt();
        if (-0.75..-0.35).contains(&z) && y < -0.2 && (jaw_r - 0.85).abs() < 0.12 {
            let tooth = ((x * 40.0).sin() > 0.0) && z > -0.5;
            v = if tooth { 1.0 } else { 0.85 };
        }
        // Cheekbones and eye sockets.
        for sx in [-1.0, 1.0] {
            let cb = ((x - 0.38 * sx).powi(2) + (y + 0.62).powi(2) + (z + 0.1).powi(2)).sqrt();
            if cb < 0.14 {
                v = 0.9;
            }
            let eye = ((x - 0.3 * sx).powi(2) + (y + 0.7).powi(2) + (z - 0.15).powi(2)).sqrt();
            if eye < 0.13 {
                v = 0.0;
            }
        }
        to_u8(v)
    });
    // The material classes above are piecewise constant; two passes of a
    // separable [1,2,1]/4 blur turn their staircase edges into the
    // partial-volume ramps a CT scanner would record.
    let data = smooth121(smooth121(data, [n; 3]), [n; 3]);
    Volume::new("skull", [n; 3], [1.0; 3], data)
}

/// Folder that holds the larger real volumes (`IVR_DATA_DIR`, else the
/// repository's `data/`).
pub fn data_dir() -> PathBuf {
    std::env::var_os("IVR_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data")))
}

fn from_data_dir(name: &str, file: &str, dims: [usize; 3], spacing: [f64; 3]) -> Result<Volume> {
    let path = data_dir().join(file);
    if !path.exists() {
        return Err(KernelError::bad_file(
            &path,
            format!("dataset '{name}' is not shipped in the repository; set IVR_DATA_DIR to the folder holding {file} (e.g. ../shared/data)"),
        ));
    }
    let mut v = crate::io::read_raw(&path, dims, spacing)?;
    v.name = name.into();
    Ok(v)
}

/// Thickness of the [`shell`]'s wall and radius of its wires, in voxels.
pub const SHELL_THICKNESS: f64 = 1.2;

/// A thin-feature test case (issue #5, "where methods break"): a
/// spherical shell of radius 0.35·n whose wall is [`SHELL_THICKNESS`]
/// voxels thick, and three wires of that radius along the coordinate
/// axes through the centre. Interleaving with stride 2^(i/3) and more
/// can step over features this thin; the study measures when they fade.
/// Values: 220 on the features (antialiased over one voxel), 0 elsewhere.
pub fn shell(n: usize) -> Result<Volume> {
    let c = (n - 1) as f64 / 2.0;
    let r0 = 0.35 * n as f64;
    let data = generate([n; 3], |i, j, k| {
        let p = [i as f64 - c, j as f64 - c, k as f64 - c];
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        let wall = (r - r0).abs() - SHELL_THICKNESS / 2.0;
        let wire = |a: usize, b: usize| (p[a] * p[a] + p[b] * p[b]).sqrt() - SHELL_THICKNESS;
        let d = wall.min(wire(1, 2)).min(wire(0, 2)).min(wire(0, 1));
        to_u8((0.5 - d).clamp(0.0, 1.0) * 220.0 / 255.0)
    });
    Volume::new("shell", [n; 3], [1.0; 3], data)
}

/// Largest edge of a synthetic dataset (2048³ = 8 GiB; bigger test data
/// come from `scripts/big_volume.sh`).
pub const MAX_SYNTH: usize = 2048;

/// The built-in datasets made in code, whose edge `--synth-size` sets (the
/// others are stored volumes of fixed dims).
pub const SYNTHETIC: &[&str] = &["ml", "shockwave", "skull", "shell"];

/// Loads a built-in dataset by name; `size` overrides the edge of the
/// synthetic ones (and is an error with a stored one: it used to be
/// ignored).
pub fn load(name: &str, size: Option<usize>) -> Result<Volume> {
    if size.is_some() && NAMES.contains(&name) && !SYNTHETIC.contains(&name) {
        return Err(KernelError::BadParam(format!(
            "--synth-size applies to the synthetic datasets ({}); {name} is a stored volume of fixed dims",
            SYNTHETIC.join(", ")
        )));
    }
    if let Some(n) = size {
        // Generation allocates n³ voxels (and the skull's smoothing twice
        // that) before anything else could check them.
        if !(2..=MAX_SYNTH).contains(&n) {
            return Err(KernelError::BadParam(format!(
                "--synth-size {n} must be between 2 and {MAX_SYNTH} voxels per axis"
            )));
        }
    }
    match name {
        "hipip" => Volume::new("hipip", [68; 3], [1.0; 3], HIPIP.to_vec()),
        "head" => Volume::new("head", [64, 64, 93], [3.2, 3.2, 1.5], HEADSQ.to_vec()),
        "ml" => ml(size.unwrap_or(ML_DEFAULT_N)),
        "shockwave" => shockwave(size.unwrap_or(128).max(2)),
        "skull" => skull(size.unwrap_or(256).max(2)),
        "shell" => shell(size.unwrap_or(96).max(8)),
        "chest" => from_data_dir(
            "chest",
            "lidc2_chest_ct_256x256x133_uint8.raw",
            [256, 256, 133],
            [1.40625, 1.40625, 2.5],
        ),
        "brain" => from_data_dir(
            "brain",
            "mni152_t1_2009a_197x233x189_uint8.raw",
            [197, 233, 189],
            [1.0; 3],
        ),
        _ => Err(KernelError::UnknownDataset(name.into())),
    }
}

/// One separable [1,2,1]/4 smoothing pass (edges clamped), rounding to u8.
fn smooth121(mut data: Vec<u8>, dims: [usize; 3]) -> Vec<u8> {
    let strides = [1, dims[0], dims[0] * dims[1]];
    for a in 0..3 {
        let src = data.clone();
        let (st, n) = (strides[a], dims[a]);
        data.par_iter_mut().enumerate().for_each(|(idx, out)| {
            let c = (idx / st) % n;
            let lo = if c > 0 { idx - st } else { idx };
            let hi = if c + 1 < n { idx + st } else { idx };
            *out = ((src[lo] as u32 + 2 * src[idx] as u32 + src[hi] as u32 + 2) / 4) as u8;
        });
    }
    data
}
