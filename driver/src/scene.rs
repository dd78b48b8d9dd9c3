//! The scene a job describes, as plain data: where the volume comes from,
//! the transfer function, and the memory check every frame makes before
//! it allocates. Validation happens here and in the kernel's
//! constructors, before any rendering starts; nothing here knows the
//! command line.
use crate::{DriverError, Result};
use kernel::source::{RawFile, Sample, VoxelSource};
use kernel::transfer::TransferFunction;
use kernel::volume::{Volume, Voxel};
use std::path::PathBuf;

/// Where a volume comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum VolumeSource {
    /// A built-in dataset; `size` is the edge of a synthetic one.
    Dataset { name: String, size: Option<usize> },
    /// A headerless raw u8 file.
    Raw {
        path: PathBuf,
        dims: [usize; 3],
        spacing: [f64; 3],
    },
    /// An NRRD header (`.nhdr` detached or `.nrrd` attached, raw or
    /// gzip); `range` maps non-8-bit data onto the stored range, `voxel`
    /// forces the stored width (None: `RawFile::with_voxel`'s rule).
    Nhdr {
        path: PathBuf,
        range: Option<(f64, f64)>,
        voxel: Option<Voxel>,
    },
    /// A NIfTI-1 file (`.nii` or `.nii.gz`).
    Nifti {
        path: PathBuf,
        range: Option<(f64, f64)>,
        voxel: Option<Voxel>,
    },
}

impl VolumeSource {
    /// The `ivr render` flags that name this input again (the stats'
    /// `input`, #12): `--dataset NAME [--synth-size N]`, `--volume PATH
    /// --dims X,Y,Z --spacing A,B,C` for raw bytes, `--volume PATH
    /// [--range LO,HI]` for NRRD and NIfTI (their headers give the rest).
    pub fn flags(&self) -> String {
        let list = |v: &[String]| v.join(",");
        let range = |r: &Option<(f64, f64)>| match r {
            Some((lo, hi)) => format!(" --range {lo},{hi}"),
            None => String::new(),
        };
        match self {
            VolumeSource::Dataset { name, size } => match size {
                Some(n) => format!("--dataset {name} --synth-size {n}"),
                None => format!("--dataset {name}"),
            },
            VolumeSource::Raw {
                path,
                dims,
                spacing,
            } => format!(
                "--volume {} --dims {} --spacing {}",
                path.display(),
                list(&dims.map(|d| d.to_string())),
                list(&spacing.map(|s| s.to_string()))
            ),
            VolumeSource::Nhdr {
                path,
                range: r,
                voxel,
            }
            | VolumeSource::Nifti {
                path,
                range: r,
                voxel,
            } => format!(
                "--volume {}{}{}",
                path.display(),
                range(r),
                voxel.map_or(String::new(), |v| format!(" --voxel {}", v.name()))
            ),
        }
    }

    /// The `--range` given (None: the data's own min and max, or 8-bit
    /// data).
    pub fn range(&self) -> Option<(f64, f64)> {
        match self {
            VolumeSource::Nhdr { range, .. } | VolumeSource::Nifti { range, .. } => *range,
            _ => None,
        }
    }

    /// The file it reads (None for a built-in dataset).
    pub fn path(&self) -> Option<&std::path::Path> {
        match self {
            VolumeSource::Dataset { .. } => None,
            VolumeSource::Raw { path, .. }
            | VolumeSource::Nhdr { path, .. }
            | VolumeSource::Nifti { path, .. } => Some(path),
        }
    }
}

/// Refuses to allocate `bytes` for `what` when the machine does not have
/// them available now (MemAvailable), instead of dying in the allocator.
pub fn check_memory(what: &str, bytes: u64) -> Result<()> {
    if let Some(avail) = mem_available() {
        if bytes > avail {
            return Err(DriverError::Usage(format!(
                "{what} needs {bytes} bytes ({:.1} GiB) but only {avail} bytes ({:.1} GiB) of memory are available",
                bytes as f64 / 1073741824.0,
                avail as f64 / 1073741824.0
            )));
        }
    }
    Ok(())
}

/// What a single-rank load of a file is called in a memory error, with
/// the way out.
fn whole_volume(path: &std::path::Path) -> String {
    format!(
        "the whole volume {} (on more ranks each reads only its share)",
        path.display()
    )
}

/// Loads the whole volume a source names (one rank rendering it all).
pub fn load_volume(src: &VolumeSource) -> Result<Volume> {
    Ok(load_volume_in_units(src)?.0)
}

/// [`load_volume`], and what its voxels stand for in the data's units when
/// its values were mapped onto 0..255 (`VoxelSource::data_units`).
pub fn load_volume_in_units(
    src: &VolumeSource,
) -> Result<(Volume, Option<kernel::transfer::DataUnits>)> {
    if let VolumeSource::Raw { path, dims, .. } = src {
        let n = kernel::source::checked_bytes(*dims, 1, &path.display().to_string())?;
        check_memory(&whole_volume(path), n)?;
    }
    match src {
        VolumeSource::Dataset { name, size } => {
            if let Some(n) = *size {
                // Generation holds up to three copies (the skull smooths).
                let v = (n as u64).saturating_pow(3);
                check_memory(&format!("--synth-size {n}"), v.saturating_mul(3))?;
            }
            Ok((kernel::datasets::load(name, *size)?, None))
        }
        VolumeSource::Raw {
            path,
            dims,
            spacing,
        } => Ok((kernel::io::read_raw(path, *dims, *spacing)?, None)),
        VolumeSource::Nhdr { path, range, voxel } => whole(open_nhdr(path, *range, *voxel)?),
        VolumeSource::Nifti { path, range, voxel } => whole(open_nifti(path, *range, *voxel)?),
    }
}

/// Opens a source for reading in place: files are read by positioned
/// reads, so a rank touches only its share (`kernel::source`). Built-in
/// datasets are generated whole in memory: they are test data (≤ 256³
/// unless `--synth-size` asks for more), and big data come from files.
pub fn open_source(src: &VolumeSource) -> Result<Box<dyn VoxelSource>> {
    Ok(match src {
        VolumeSource::Dataset { .. } => Box::new(load_volume(src)?),
        VolumeSource::Raw {
            path,
            dims,
            spacing,
        } => Box::new(RawFile::open(path, *dims, *spacing, Sample::U8, false, 0)?),
        VolumeSource::Nhdr { path, range, voxel } => Box::new(open_nhdr(path, *range, *voxel)?),
        VolumeSource::Nifti { path, range, voxel } => Box::new(open_nifti(path, *range, *voxel)?),
    })
}

/// Reads all of a file source, if memory allows.
fn whole(f: RawFile) -> Result<(Volume, Option<kernel::transfer::DataUnits>)> {
    let n =
        kernel::source::checked_bytes(f.dims(), f.voxel.bytes(), &f.path.display().to_string())?;
    check_memory(&whole_volume(&f.path), n)?;
    Ok((f.read_all()?, f.data_units()))
}

fn open_nhdr(
    path: &std::path::Path,
    range: Option<(f64, f64)>,
    voxel: Option<Voxel>,
) -> Result<RawFile> {
    report_range(path, kernel::io::open_nhdr(path, range)?, voxel)
}

fn open_nifti(
    path: &std::path::Path,
    range: Option<(f64, f64)>,
    voxel: Option<Voxel>,
) -> Result<RawFile> {
    report_range(path, kernel::io::open_nifti(path, range)?, voxel)
}

/// Chooses the stored width and says which range of the stored values
/// becomes 0..255 or 0..65535.
fn report_range(path: &std::path::Path, f: RawFile, voxel: Option<Voxel>) -> Result<RawFile> {
    let f = f.with_voxel(voxel);
    if let Some(r) = f.rescale {
        eprintln!(
            "ivr: {}: {} value range [{}, {}] mapped to 0..{} ({}{})",
            path.display(),
            f.sample.name(),
            r.min,
            r.max,
            f.voxel.max(),
            f.voxel.name(),
            if voxel.is_some() {
                ", --voxel"
            } else {
                ", chosen: see --voxel"
            }
        );
    }
    Ok(f)
}

/// The transfer function: a preset or file, else the dataset's default
/// preset.
pub fn load_tf(
    arg: Option<&str>,
    volume_name: &str,
    units: Option<kernel::transfer::DataUnits>,
) -> Result<TransferFunction> {
    Ok(TransferFunction::from_arg_in(
        tf_name(arg, volume_name),
        units,
    )?)
}

/// The transfer function `--tf` names, else the volume's default.
pub fn tf_name<'a>(arg: Option<&'a str>, volume_name: &str) -> &'a str {
    arg.unwrap_or(kernel::datasets::default_tf(volume_name))
}

/// Bytes a frame needs per pixel at most: an f32 RGBA partial image, a
/// scratch copy for compositing, and the RGB (RGBA when transparent)
/// result.
pub const FRAME_BYTES_PER_PIXEL: u64 = 16 + 16 + 4;

/// Processes of this job on this node: under an MPI launcher its
/// node-local size (`OMPI_COMM_WORLD_LOCAL_SIZE`, MPICH's
/// `MPI_LOCALNRANKS`), else 1. They share the node's memory and cores.
pub fn node_local_processes() -> u64 {
    ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse::<u64>().ok())
        .filter(|&n| n >= 1)
        .unwrap_or(1)
}

/// Refuses images whose buffers would not fit in the memory available now
/// ([`mem_available`]), instead of dying in the allocator. Under MPI every
/// process of this node makes its own buffers, so the need is theirs
/// together (issue #15: 64 ranks of 16384² on one node each passed a
/// check of one image).
pub fn check_image_memory(w: u32, h: u32) -> Result<()> {
    let local = node_local_processes();
    let need = (w as u64 * h as u64 * FRAME_BYTES_PER_PIXEL).saturating_mul(local);
    let what = if local > 1 {
        format!("{local} processes on this node with image {w}x{h}'s frame buffers")
    } else {
        format!("image {w}x{h}'s frame buffers")
    };
    check_memory(&what, need)
}

/// The memory this process may still take, in bytes: the least of the
/// machine's MemAvailable, its cgroup's limit less its usage (v2
/// `memory.max`, v1 `memory.limit_in_bytes`: a container's own limit,
/// which MemAvailable does not show), and its address-space limit
/// (`ulimit -v`) less what it has mapped. None if none is known.
pub fn mem_available() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let num = |p: &str| read(p)?.trim().parse::<u64>().ok();
    let meminfo = read("/proc/meminfo").and_then(|s| {
        let line = s
            .lines()
            .find(|l| l.starts_with("MemAvailable:"))?
            .to_string();
        Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
    });
    let cgroup = [
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        (
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
            "/sys/fs/cgroup/memory/memory.usage_in_bytes",
        ),
    ]
    .iter()
    .find_map(|(max, cur)| Some(num(max)?.saturating_sub(num(cur).unwrap_or(0))));
    let address_space = read("/proc/self/limits").and_then(|s| {
        let line = s
            .lines()
            .find(|l| l.starts_with("Max address space"))?
            .to_string();
        let limit: u64 = line.split_whitespace().nth(3)?.parse().ok()?;
        let mapped = read("/proc/self/status").and_then(|st| {
            let l = st.lines().find(|l| l.starts_with("VmSize:"))?.to_string();
            Some(l.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
        });
        Some(limit.saturating_sub(mapped.unwrap_or(0)))
    });
    [meminfo, cgroup, address_space].into_iter().flatten().min()
}
