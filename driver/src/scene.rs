//! Building the scene from command-line arguments: volume, transfer
//! function, camera, parameters. All validation happens here, before any
//! rendering starts.
use crate::cli::{parse_list, OnOff, Proj, RenderArgs, VolumeArgs};
use crate::{DriverError, Result};
use kernel::camera::{CameraSpec, Projection};
use kernel::reference::RenderParams;
use kernel::transfer::TransferFunction;
use kernel::volume::Volume;

/// Loads the volume named by the arguments.
pub fn load_volume(v: &VolumeArgs) -> Result<Volume> {
    match (&v.dataset, &v.volume) {
        (Some(name), None) => Ok(kernel::datasets::load(name, v.synth_size)?),
        (None, Some(path)) => {
            let is_nhdr = path.extension().is_some_and(|e| e == "nhdr");
            if is_nhdr {
                let (vol, r) = kernel::io::read_nhdr(path)?;
                eprintln!(
                    "ivr: {}: value range [{}, {}] mapped to 0..255",
                    path.display(),
                    r.min,
                    r.max
                );
                return Ok(vol);
            }
            let dims = v.dims.as_ref().ok_or_else(|| {
                DriverError::Usage(format!(
                    "{}: a raw volume needs --dims X,Y,Z",
                    path.display()
                ))
            })?;
            let d: Vec<usize> = parse_list("--dims", dims, 3)?;
            let s: Vec<f64> = match &v.spacing {
                Some(s) => parse_list("--spacing", s, 3)?,
                None => vec![1.0; 3],
            };
            Ok(kernel::io::read_raw(
                path,
                [d[0], d[1], d[2]],
                [s[0], s[1], s[2]],
            )?)
        }
        (None, None) => Err(DriverError::Usage(
            "give --dataset NAME or --volume FILE".into(),
        )),
        (Some(_), Some(_)) => Err(DriverError::Usage(
            "give either --dataset or --volume, not both".into(),
        )),
    }
}

/// The transfer function: `--tf`, else the dataset's default preset.
pub fn load_tf(arg: Option<&str>, volume_name: &str) -> Result<TransferFunction> {
    let name = arg.unwrap_or(kernel::datasets::default_tf(volume_name));
    Ok(TransferFunction::from_arg(name)?)
}

/// Camera spec from `--size --view --projection --fov --zoom`.
pub fn camera_spec(a: &RenderArgs) -> Result<CameraSpec> {
    let size: Vec<u32> = parse_list("--size", &a.size, 2)?;
    let view: Vec<f64> = parse_list("--view", &a.view, 2)?;
    check_image_memory(size[0], size[1])?;
    Ok(CameraSpec {
        az_deg: view[0],
        el_deg: view[1],
        projection: match a.projection {
            Proj::Ortho => Projection::Ortho,
            Proj::Persp => Projection::Persp { fov_deg: a.fov },
        },
        width: size[0],
        height: size[1],
        zoom: a.zoom,
    })
}

/// Render parameters from `--step --shading --ert`.
pub fn params(a: &RenderArgs) -> Result<RenderParams> {
    let p = RenderParams {
        step: a.step,
        shading: a.shading == OnOff::On,
        ert: a.ert,
    };
    p.validate()?;
    Ok(p)
}

/// Bytes a frame needs per pixel at most: an f32 RGBA partial image, a
/// scratch copy for compositing, and the RGB result.
pub const FRAME_BYTES_PER_PIXEL: u64 = 16 + 16 + 3;

/// Refuses images whose buffers would not fit in the memory available now
/// (MemAvailable), instead of dying in the allocator.
pub fn check_image_memory(w: u32, h: u32) -> Result<()> {
    let need = w as u64 * h as u64 * FRAME_BYTES_PER_PIXEL;
    if let Some(avail) = mem_available() {
        if need > avail {
            return Err(DriverError::Usage(format!(
                "image {w}x{h} needs {:.1} GiB of frame buffers but only {:.1} GiB of memory is available",
                need as f64 / 1073741824.0,
                avail as f64 / 1073741824.0
            )));
        }
    }
    Ok(())
}

fn mem_available() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Kernel path, skipping and brick edge from the command line.
pub fn kernel_options(a: &RenderArgs) -> Result<kernel::paths::KernelOptions> {
    if a.brick != 0 && !kernel::bricks::EDGES.contains(&a.brick) {
        return Err(DriverError::Usage(format!(
            "--brick {} must be 0 (linear) or one of {:?}",
            a.brick,
            kernel::bricks::EDGES
        )));
    }
    Ok(kernel::paths::KernelOptions {
        path: a.path.kernel(),
        skip: a.skip == crate::cli::OnOff::On,
        brick: a.brick,
        isa: kernel::simd::Isa::Best,
        precomputed_gradients: a.gradient == crate::cli::GradientArg::Precomputed,
    })
}
