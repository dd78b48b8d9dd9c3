//! Stored summaries for `--balance cost` (#14, `driver::prepare::summary`):
//! a split probed from a summary places the planes a pass over the volume
//! places, bit for bit, and a summary that is not of the input as it is
//! now is refused.
use driver::prepare::balance::{split, split_with, BalanceMode, FrameView, Probe};
use driver::prepare::summary::{lattice_dims, probe_lattice_step, Summary};
use kernel::camera::{CameraSpec, Projection};
use kernel::source::{RawFile, Sample, VoxelSource};
use kernel::transfer::TransferFunction;
use std::path::Path;

fn view_at(az: f64, el: f64, skip: Option<usize>, cells: bool) -> FrameView {
    FrameView {
        camera: CameraSpec {
            az_deg: az,
            el_deg: el,
            projection: Projection::Ortho,
            width: 1024,
            height: 1024,
            zoom: 1.0,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            focal: None,
            position: None,
        },
        step: 0.5,
        ert: 0.99,
        skip,
        cells,
    }
}

/// A volume with structure on every axis: a ball of rings and an empty
/// margin, so blocks are skipped, kept and partly transparent.
fn write_raw(path: &Path, d: [usize; 3]) {
    let mut data = vec![0u8; d[0] * d[1] * d[2]];
    for (i, v) in data.iter_mut().enumerate() {
        let (x, y, z) = (i % d[0], i / d[0] % d[1], i / (d[0] * d[1]));
        let p = [x, y, z].map(|c| c as f64);
        let u = [0, 1, 2].map(|a| p[a] / d[a] as f64 - 0.5);
        let r = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        *v = if r < 0.45 {
            (110.0 + 100.0 * (14.0 * r).sin() * (0.07 * p[0]).cos()) as u8
        } else {
            0
        };
    }
    std::fs::write(path, data).unwrap();
}

fn open(path: &Path, d: [usize; 3]) -> RawFile {
    RawFile::open(path, d, [1.0; 3], Sample::U8, false, 0).unwrap()
}

#[test]
fn a_summary_places_the_planes_a_pass_over_the_volume_places() {
    // Lattice steps 1, 2 along z and 3 along x (an axis past 256 voxels),
    // with the last lattice point short of the last voxel along the long
    // axis (so the last plane takes the voxels past it); N = 5 and 8;
    // skipping at the kernel's blocks, at bricks of 16, 32 and 64
    // (coarsened ranges) and off; the cell mask on and off; an oblique,
    // a grazing and a perspective view.
    let dir = tempfile::tempdir().unwrap();
    let tf = TransferFunction::preset("hipip").unwrap();
    for (k, d) in [[60, 52, 47], [40, 36, 302], [521, 30, 22]]
        .into_iter()
        .enumerate()
    {
        let path = dir.path().join(format!("v{k}.raw"));
        write_raw(&path, d);
        let src = open(&path, d);
        let sum = Summary::build(&src).unwrap();
        assert_eq!(
            sum.lattice().0,
            [[1, 1, 1], [1, 1, 2], [3, 1, 1]][k],
            "{d:?}"
        );
        let mut persp = view_at(30.0, 20.0, Some(8), true);
        persp.camera.projection = Projection::Persp { fov_deg: 30.0 };
        for view in [
            view_at(30.0, 20.0, Some(8), true),
            view_at(250.0, 10.0, Some(16), true),
            view_at(140.0, -30.0, Some(32), true),
            view_at(200.0, 45.0, Some(64), false),
            view_at(95.0, 60.0, None, false),
            view_at(30.0, 20.0, Some(8), false),
            persp,
        ] {
            let direct = Probe::new(&src, &tf, &view, None).unwrap();
            let stored = Probe::with_summary(&src, &tf, &view, None, Some(&sum)).unwrap();
            for n in [5usize, 8] {
                let layout = comm::partition::Layout::new(n, 0).unwrap();
                let a = split(&src, layout, BalanceMode::Cost, &tf, &view, None).unwrap();
                let b = split_with(
                    &src,
                    layout,
                    BalanceMode::Cost,
                    &tf,
                    &view,
                    None,
                    Some(&sum),
                )
                .unwrap();
                assert_eq!(a, b, "{d:?} N = {n} {view:?}");
                for bx in a.boxes(src.dims().map(|v| v as i64 - 1), layout).unwrap() {
                    assert_eq!(
                        direct.work(&bx).to_bits(),
                        stored.work(&bx).to_bits(),
                        "{d:?} N = {n} box {bx:?}"
                    );
                }
            }
        }
        // The planes moved off the voxel medians for this scene, or the
        // equality above could hold for a probe that saw nothing.
        let layout = comm::partition::Layout::new(8, 0).unwrap();
        let view = view_at(30.0, 20.0, Some(8), true);
        let cost = split_with(
            &src,
            layout,
            BalanceMode::Cost,
            &tf,
            &view,
            None,
            Some(&sum),
        );
        let voxels = split(&src, layout, BalanceMode::Voxels, &tf, &view, None).unwrap();
        assert_ne!(cost.unwrap().planes, voxels.planes, "{d:?}");
    }
}

#[test]
fn processes_with_one_summary_agree_with_the_pass_they_would_share() {
    // Under MPI each process builds every table from its own copy of the
    // summary (after comparing checksums), where without one they share
    // the pass over the volume: threads with in-process communicators
    // stand for the processes, and all of them place the one-process
    // planes.
    let dir = tempfile::tempdir().unwrap();
    // Lattice steps along z of 2 and of 3 (which the processes' block
    // rows of 8 planes do not divide), and along x of 3.
    for (k, d) in [[40, 36, 302], [20, 18, 530], [521, 30, 22]]
        .into_iter()
        .enumerate()
    {
        let path = dir.path().join(format!("v{k}.raw"));
        write_raw(&path, d);
        let src = open(&path, d);
        let sum = Summary::build(&src).unwrap();
        let tf = TransferFunction::preset("hipip").unwrap();
        let view = view_at(30.0, 20.0, Some(8), true);
        let layout = comm::partition::Layout::new(6, 0).unwrap();
        let want = split(&src, layout, BalanceMode::Cost, &tf, &view, None).unwrap();
        for with in [false, true] {
            let comms = comm::local::LocalComm::world(3).unwrap();
            let got: Vec<_> = std::thread::scope(|s| {
                let runs: Vec<_> = comms
                    .into_iter()
                    .map(|c| {
                        let (src, sum, tf, view) = (&src, &sum, &tf, &view);
                        s.spawn(move || {
                            let c: &dyn comm::Communicator = &c;
                            let sum = with.then_some(sum);
                            split_with(src, layout, BalanceMode::Cost, tf, view, Some(c), sum)
                                .unwrap()
                        })
                    })
                    .collect();
                runs.into_iter().map(|r| r.join().unwrap()).collect()
            });
            for (rank, g) in got.iter().enumerate() {
                assert_eq!(g, &want, "{d:?} summary {with}, process {rank}");
            }
        }
    }
}

#[test]
fn a_summary_of_sixteen_bit_voxels_places_the_same_planes() {
    // An int16 NRRD spanning more than 256 levels is stored as u16: the
    // summary keeps 16-bit ranges and lattice voxels, and its identity
    // names the mapping.
    let dir = tempfile::tempdir().unwrap();
    let d = [300usize, 24, 20];
    let mut data = Vec::with_capacity(d.iter().product::<usize>() * 2);
    for i in 0..d.iter().product::<usize>() {
        let (x, y, z) = (i % d[0], i / d[0] % d[1], i / (d[0] * d[1]));
        let v: i16 = if (x / 37 + y / 7 + z / 5) % 3 == 0 {
            (x * 9 + y * 3) as i16 - 900
        } else {
            -1000
        };
        data.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(dir.path().join("v.raw"), data).unwrap();
    let hdr = dir.path().join("v.nhdr");
    std::fs::write(
        &hdr,
        format!(
            "NRRD0004\ntype: short\ndimension: 3\nsizes: {} {} {}\nencoding: raw\nendian: little\ndata file: v.raw\n",
            d[0], d[1], d[2]
        ),
    )
    .unwrap();
    let src = driver::scene::open_source(&driver::scene::VolumeSource::Nhdr {
        path: hdr,
        range: None,
        voxel: Some(kernel::volume::Voxel::U16),
    })
    .unwrap();
    assert_eq!(src.voxel(), kernel::volume::Voxel::U16);
    let sum = Summary::build(src.as_ref()).unwrap();
    assert!(sum.lattice().0 == [2, 1, 1]);
    let tf = TransferFunction::preset("hipip").unwrap();
    for view in [
        view_at(30.0, 20.0, Some(8), true),
        view_at(250.0, 10.0, Some(16), false),
    ] {
        let layout = comm::partition::Layout::new(5, 0).unwrap();
        let a = split(src.as_ref(), layout, BalanceMode::Cost, &tf, &view, None).unwrap();
        let b = split_with(
            src.as_ref(),
            layout,
            BalanceMode::Cost,
            &tf,
            &view,
            None,
            Some(&sum),
        );
        assert_eq!(a, b.unwrap(), "{view:?}");
    }
}

#[test]
fn a_summary_holds_the_block_ranges_and_the_lattice_and_checks_itself() {
    let dir = tempfile::tempdir().unwrap();
    let d = [521, 30, 22];
    let path = dir.path().join("v.raw");
    write_raw(&path, d);
    let src = open(&path, d);
    let sum = Summary::build(&src).unwrap();
    // The ranges are the kernel's, at 8 and coarsened to 16.
    for edge in [8, 16] {
        let nz = kernel::ranges::block_counts(d, edge)[2];
        let want = kernel::ranges::block_ranges(&src, edge, 0..nz).unwrap();
        assert_eq!(sum.ranges_at(edge).unwrap(), want, "edge {edge}");
    }
    assert!(sum.ranges_at(12).is_err());
    // The lattice is every s-th voxel.
    let s = probe_lattice_step(d);
    let ld = lattice_dims(d, s);
    assert_eq!((s, ld), ([3, 1, 1], [174, 30, 22]));
    assert_eq!(sum.lattice(), (s, ld));
    let bytes = std::fs::read(&path).unwrap();
    for l in [[0, 0, 0], [173, 29, 21], [87, 5, 3], [100, 2, 16]] {
        let v = bytes[(l[2] * s[2] * d[1] + l[1] * s[1]) * d[0] + l[0] * s[0]] as u32;
        assert_eq!(sum.lattice_value(l), v, "{l:?}");
    }
    // Written and read back: the same summary; the file as a whole is
    // checked (a flipped byte, a cut end, another file).
    let file = dir.path().join("v.sum");
    std::fs::write(&file, sum.encode()).unwrap();
    assert_eq!(Summary::load(&file, &src).unwrap(), sum);
    let enc = sum.encode().to_vec();
    let err = |b: Vec<u8>| Summary::decode(b, "t").unwrap_err().to_string();
    let mut flipped = enc.clone();
    flipped[enc.len() / 2] ^= 1;
    assert!(err(flipped).contains("checksum mismatch"));
    assert!(err(enc[..enc.len() - 9].to_vec()).contains("checksum mismatch"));
    assert!(err(b"P6\n2 2\n255\n".to_vec()).contains("not an ivr summary"));
    // Fields that do not fit, under a checksum made right: the version,
    // the width, a dimension, a lattice step, the tables' length, a block
    // range, the identity's bytes.
    let refit = |mut b: Vec<u8>| {
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        b
    };
    let patched = |at: usize, v: &[u8]| {
        let mut b = enc.clone();
        b[at..at + v.len()].copy_from_slice(v);
        refit(b)
    };
    assert!(err(patched(8, &2u32.to_le_bytes())).contains("version 2"));
    assert!(err(patched(12, &3u32.to_le_bytes())).contains("voxels of 3 bytes"));
    assert!(err(patched(16, &0u64.to_le_bytes())).contains("dimension 0 out of range"));
    assert!(err(patched(16, &70_000u64.to_le_bytes())).contains("out of range"));
    assert!(err(patched(44, &2u32.to_le_bytes())).contains("lattice steps"));
    let id_len = u32::from_le_bytes(enc[56..60].try_into().unwrap()) as usize;
    assert!(err(patched(60, &[0xff])).contains("not UTF-8"));
    let ranges = 60 + id_len;
    assert!(err(patched(ranges, &[9, 0, 3, 0])).contains("block range [9, 3]"));
    let mut short = enc[..enc.len() - 5].to_vec();
    short.extend_from_slice(&[0; 4]);
    assert!(err(refit(short)).contains("bytes of tables"));
    let mut long_id = enc.clone();
    long_id[56..60].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(err(refit(long_id)).contains("truncated header"));
    // A summary of another volume, or of this one before it changed.
    let other = dir.path().join("w.raw");
    write_raw(&other, [60, 52, 47]);
    let e = Summary::load(&file, &open(&other, [60, 52, 47])).unwrap_err();
    assert!(e.to_string().contains("summarizes [521, 30, 22]"), "{e}");
    // A copy elsewhere, with a new modification time, is the same input;
    // the file with one voxel changed in a sampled run is not.
    let copy = dir.path().join("copy.raw");
    std::fs::write(&copy, &bytes).unwrap();
    let f = std::fs::File::options().write(true).open(&copy).unwrap();
    f.set_modified(std::time::SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(86_400))
        .unwrap();
    drop(f);
    assert_eq!(Summary::load(&file, &open(&copy, d)).unwrap(), sum);
    let mut changed = bytes.clone();
    changed[100] ^= 1;
    std::fs::write(&path, &changed).unwrap();
    let e = Summary::load(&file, &open(&path, d)).unwrap_err();
    assert!(e.to_string().contains("another state"), "{e}");
    // A built-in dataset has no file to summarize.
    let hipip = kernel::datasets::load("hipip", None).unwrap();
    let e = Summary::build(&hipip).unwrap_err().to_string();
    assert!(e.contains("not of a built-in dataset"), "{e}");
    let e = Summary::load(&file, &hipip).unwrap_err().to_string();
    assert!(e.contains("is a built-in dataset"), "{e}");
}
