//! Data at scale (issue #9): a rank's share read straight from the input
//! equals what the in-memory prepare produces, byte for byte, for every
//! filter and interleaving factor on odd dims; raw files read in place
//! equal volumes in memory; rank files built in memory equal the files
//! `ivr prepare` writes; NRRD u16/f32 inputs map their range as stated.
mod common;
use comm::partition::Layout;
use common::{ivr, nifti, Rng};
use kernel::interleave::{self, Filter, FILTERS};
use kernel::source::{RawFile, Sample, VoxelSource};
use kernel::volume::Volume;

/// Random voxels with some smooth structure (so filters have something
/// to round), from a fixed seed.
fn volume(dims: [usize; 3], seed: u64) -> Volume {
    let mut r = Rng(seed);
    let data = (0..dims[0] * dims[1] * dims[2])
        .map(|i| {
            let x = (i % dims[0]) as f64;
            ((x * 7.3).sin() * 60.0 + 120.0 + (r.next() % 64) as f64) as u8
        })
        .collect();
    Volume::new("t", dims, [1.0; 3], data).unwrap()
}

/// The same with 16-bit voxels over most of 0..65535 (low bits random),
/// so every filter's rounding and the clamps at both ends are exercised.
fn volume16(dims: [usize; 3], seed: u64) -> Volume {
    let mut r = Rng(seed);
    let data: Vec<u16> = (0..dims[0] * dims[1] * dims[2])
        .map(|i| {
            let x = (i % dims[0]) as f64;
            ((x * 7.3).sin() * 30000.0 + 32000.0 + (r.next() % 8192) as f64).min(65535.0) as u16
        })
        .collect();
    Volume::new_u16("t", dims, [1.0; 3], &data).unwrap()
}

/// The in-memory path the streamed one must equal: prefilter the whole
/// volume (none at i = 0), then extract the member's lattice.
fn in_memory(vol: &Volume, m: &driver::prepare::Manifest, rank: usize) -> Vec<u8> {
    let e = &m.entries[rank];
    let f = Filter::parse(&m.filter).unwrap();
    let filtered = if m.interleave > 0 {
        interleave::prefilter(vol, f, e.stride)
    } else {
        vol.clone()
    };
    interleave::extract(&filtered, e.offset, e.stride, e.box_lo, e.box_hi).data
}

fn streamed(src: &dyn VoxelSource, m: &driver::prepare::Manifest, rank: usize) -> Vec<u8> {
    let e = &m.entries[rank];
    let f = Filter::parse(&m.filter).unwrap();
    let mut out = Vec::new();
    interleave::member_from_source(
        src, f, e.stride, e.offset, e.stride, e.box_lo, e.box_hi, &mut out,
    )
    .unwrap();
    out
}

/// The paper's voxel split of a volume.
fn vsplit(vol: &Volume, l: Layout) -> driver::prepare::Split {
    driver::prepare::Split::voxels(vol.dims.map(|d| d as i64 - 1), l).unwrap()
}

fn check_all_ranks(vol: &Volume, src: &dyn VoxelSource, n: usize, i: u32, f: Filter) {
    let l = Layout::new(n, i).unwrap();
    let m = driver::prepare::plan("t", vol.dims, vol.spacing, l, f, &vsplit(vol, l)).unwrap();
    for rank in 0..n {
        let (a, b) = (in_memory(vol, &m, rank), streamed(src, &m, rank));
        assert_eq!(a.len(), m.entries[rank].voxels * vol.voxel.bytes());
        if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k]) {
            panic!(
                "{:?} N={n} i={i} {f:?} rank {rank}: sample {k} streamed {} in memory {}",
                vol.dims, b[k], a[k]
            );
        }
        assert_eq!(a.len(), b.len());
    }
}

#[test]
fn streamed_share_equals_in_memory_prepare_for_every_filter_and_i() {
    let vol = volume([37, 23, 41], 9);
    with_each_row_copy(|| {
        for f in FILTERS {
            for i in 0..=3 {
                check_all_ranks(&vol, &vol, 8, i, f);
            }
        }
    });
}

/// 16-bit voxels (#12) stream through the same passes: the shares equal
/// the per-voxel prefilter's, byte for byte, for every filter, every i
/// and both copies of the row loops, and the group pass of `ivr prepare`
/// writes them.
#[test]
fn sixteen_bit_shares_equal_the_in_memory_prepare() {
    let vol = volume16([37, 23, 41], 12);
    with_each_row_copy(|| {
        for f in FILTERS {
            for i in 0..=3 {
                check_all_ranks(&vol, &vol, 8, i, f);
            }
        }
        check_all_ranks(&vol, &vol, 16, 4, Filter::Lanczos);
    });
    let d = tempfile::tempdir().unwrap();
    group_pass_every_filter(&vol, &d.path().join("g16"));
}

#[test]
fn streamed_share_equals_in_memory_prepare_on_a_larger_odd_volume() {
    let vol = volume([181, 217, 181], 5);
    for f in [Filter::Tent, Filter::Lanczos] {
        for i in [1, 3] {
            check_all_ranks(&vol, &vol, 8, i, f);
        }
    }
    check_all_ranks(&vol, &vol, 4, 0, Filter::Tent);
}

/// `ivr prepare` writes filtered linear files group by group in one
/// streaming pass; they must hold the in-memory prepare's samples.
#[test]
fn group_pass_prepare_equals_in_memory_prepare_for_every_filter() {
    let vol = volume([37, 23, 41], 6);
    let d = tempfile::tempdir().unwrap();
    let k = std::sync::atomic::AtomicUsize::new(0);
    with_each_row_copy(|| {
        let n = k.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        group_pass_every_filter(&vol, &d.path().join(format!("c{n}")));
    });
}

/// Runs `f` with each copy of the row loops (kernel/src/rows.rs): the
/// AVX2 one where this CPU has it, then the baseline. The switch is
/// process-wide, so the tests that flip it take turns.
fn with_each_row_copy(f: impl Fn()) {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    for baseline in [false, true] {
        kernel::rows::force_baseline(baseline);
        f();
    }
    kernel::rows::force_baseline(false);
}

fn group_pass_every_filter(vol: &Volume, dir: &std::path::Path) {
    for f in FILTERS {
        for i in 1..=3 {
            let out = dir.join(format!("{}{i}", f.name()));
            let l = Layout::new(8, i).unwrap();
            let m = driver::prepare::prepare(vol, l, f, 0, &vsplit(vol, l), &out).unwrap();
            for rank in 0..8 {
                let file = kernel::rankfile::RankFile::open(&out.join(&m.entries[rank].file))
                    .unwrap_or_else(|e| panic!("{f:?} i={i} rank {rank}: {e}"));
                assert_eq!(
                    file.bytes()[kernel::rankfile::HEADER_LEN..],
                    in_memory(vol, &m, rank),
                    "{f:?} i={i} rank {rank}"
                );
                // The header's value range is the samples' own, and its
                // width the volume's.
                let data = &file.bytes()[kernel::rankfile::HEADER_LEN..];
                let h = &file.header;
                let w = vol.voxel.bytes();
                let vals: Vec<u32> = (0..data.len() / w)
                    .map(|k| vol.voxel.read(data, k))
                    .collect();
                assert_eq!(
                    (h.value_min as u32, h.value_max as u32),
                    (*vals.iter().min().unwrap(), *vals.iter().max().unwrap()),
                    "{f:?} i={i} rank {rank}"
                );
                assert_eq!(h.voxel_bytes as usize, w);
                assert_eq!(m.voxel, vol.voxel.name());
                // And the header equals the one built in memory.
                let mem = driver::prepare::share_bytes(vol, &m, rank, 0).unwrap();
                assert!(file.bytes() == mem, "{f:?} i={i} rank {rank}: file differs");
            }
            let left: Vec<_> = std::fs::read_dir(&out)
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
                .collect();
            assert!(left.is_empty(), "temporary files left: {left:?}");
        }
    }
}

/// The group pass called on its own with a filter that changes nothing
/// (`ivr prepare` copies bytes per rank then) still gives each member's
/// in-memory samples.
#[test]
fn group_pass_without_filtering_equals_in_memory() {
    let vol = volume([37, 23, 41], 7);
    for (f, i) in [(Filter::None, 2u32), (Filter::Tent, 0)] {
        let l = Layout::new(8, i).unwrap();
        let m = driver::prepare::plan("t", vol.dims, vol.spacing, l, f, &vsplit(&vol, l)).unwrap();
        for g in 0..(8 >> i) {
            let ranks: Vec<usize> = (0..8).filter(|&r| m.entries[r].group == g).collect();
            let members: Vec<([i64; 3], [i64; 3])> = ranks
                .iter()
                .map(|&r| (m.entries[r].offset, m.entries[r].stride))
                .collect();
            let e = &m.entries[ranks[0]];
            let mut got = vec![Vec::new(); ranks.len()];
            let mut sink = |planes: &[Vec<u8>]| {
                got.iter_mut()
                    .zip(planes)
                    .for_each(|(g, p)| g.extend_from_slice(p));
                Ok(())
            };
            interleave::group_from_source(
                &vol, f, e.stride, &members, e.box_lo, e.box_hi, &mut sink,
            )
            .unwrap();
            for (k, &r) in ranks.iter().enumerate() {
                assert!(got[k] == in_memory(&vol, &m, r), "{f:?} i={i} rank {r}");
            }
        }
    }
}

#[test]
fn raw_file_read_in_place_equals_the_volume_in_memory() {
    let vol = volume([37, 23, 41], 3);
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("v.raw");
    std::fs::write(&p, &vol.data).unwrap();
    let raw = RawFile::open(&p, vol.dims, vol.spacing, Sample::U8, false, 0).unwrap();
    assert_eq!(raw.read_all().unwrap().data, vol.data);
    // Every box here spans over a quarter of a row, so blocks are read as
    // whole rows (`RawFile::read_block`).
    for (n, i) in [(8, 0), (8, 1), (8, 3), (2, 0)] {
        check_all_ranks(&vol, &raw, n, i, Filter::Tent);
    }
    // Long in x: N = 8 cuts x into eighths, narrower than a quarter of a
    // row, so each row is read on its own.
    let long = volume([400, 9, 11], 8);
    let p = d.path().join("long.raw");
    std::fs::write(&p, &long.data).unwrap();
    let raw = RawFile::open(&p, long.dims, long.spacing, Sample::U8, false, 0).unwrap();
    for (n, i) in [(8, 0), (8, 2)] {
        check_all_ranks(&long, &raw, n, i, Filter::Tent);
    }
}

/// Strides of 4 (i = 4: two halvings of one axis) take the general
/// strided pick and taps of 7.
#[test]
fn streamed_share_equals_in_memory_prepare_at_stride_four() {
    let vol = volume([29, 31, 27], 10);
    for f in [Filter::Tent, Filter::Lanczos, Filter::Box] {
        with_each_row_copy(|| check_all_ranks(&vol, &vol, 16, 4, f));
    }
}

#[test]
fn rank_files_built_in_memory_equal_the_prepared_files() {
    let vol = volume([37, 23, 41], 4);
    let d = tempfile::tempdir().unwrap();
    for (i, edge) in [(0u32, 0usize), (2, 0), (3, 16)] {
        let out = d.path().join(format!("p{i}"));
        let layout = Layout::new(8, i).unwrap();
        let m = driver::prepare::prepare(
            &vol,
            layout,
            Filter::Tent,
            edge,
            &vsplit(&vol, layout),
            &out,
        )
        .unwrap();
        for rank in 0..8 {
            let file = std::fs::read(out.join(&m.entries[rank].file)).unwrap();
            let mem = driver::prepare::share_bytes(&vol, &m, rank, edge).unwrap();
            assert!(file == mem, "i={i} edge={edge} rank {rank}: bytes differ");
            // A share a rank of `render --volume` builds for itself: the
            // file's samples (and brick table) and header, but for the
            // data checksum it is not hashed for.
            let share = driver::frame::load::share(&vol, &m, rank, edge).unwrap();
            let on_disk =
                kernel::rankfile::RankFile::open(&out.join(&m.entries[rank].file)).unwrap();
            assert!(
                share.bytes()[kernel::rankfile::HEADER_LEN..]
                    == file[kernel::rankfile::HEADER_LEN..],
                "i={i} edge={edge} rank {rank}: in-memory share's samples differ"
            );
            let mut want = on_disk.header;
            want.data_checksum = kernel::rankfile::UNHASHED;
            want.header_checksum = want.checksum();
            assert_eq!(share.header, want, "i={i} edge={edge} rank {rank}");
            assert!(
                share.bytes()[..kernel::rankfile::HEADER_LEN] == *bytemuck::bytes_of(&want),
                "i={i} edge={edge} rank {rank}: the header in its bytes"
            );
            // And the prepared file holds the in-memory prepare's samples.
            if edge == 0 {
                assert_eq!(
                    file[kernel::rankfile::HEADER_LEN..],
                    in_memory(&vol, &m, rank)
                );
            }
        }
    }
}

fn write_nhdr(
    dir: &std::path::Path,
    ty: &str,
    dims: [usize; 3],
    data: &[u8],
) -> std::path::PathBuf {
    std::fs::write(dir.join("v.raw"), data).unwrap();
    let h = dir.join("v.nhdr");
    std::fs::write(
        &h,
        format!(
            "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {} {} {}\nencoding: raw\nendian: little\ndata file: v.raw\n",
            dims[0], dims[1], dims[2]
        ),
    )
    .unwrap();
    h
}

#[test]
fn u16_nrrd_maps_its_range_streaming_or_given() {
    let dims = [9, 7, 5];
    let vals: Vec<u16> = (0..9 * 7 * 5).map(|k| 1000 + 10 * k as u16).collect();
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let d = tempfile::tempdir().unwrap();
    let h = write_nhdr(d.path(), "uint16", dims, &bytes);
    // Streaming range: min → 0, max → 255.
    let f = kernel::io::open_nhdr(&h, None).unwrap();
    let r = f.rescale.unwrap();
    assert_eq!((r.min, r.max), (1000.0, 1000.0 + 10.0 * 314.0));
    let v = f.read_all().unwrap();
    assert_eq!((v.data[0], v.data[314]), (0, 255));
    // The value halfway maps to 128 (127.5 rounds away from zero).
    assert_eq!(v.data[157], ((157.0f64 * 255.0 / 314.0).round()) as u8);
    // A given range clamps outside it.
    let g = kernel::io::open_nhdr(&h, Some((1000.0, 2000.0))).unwrap();
    let v = g.read_all().unwrap();
    assert_eq!(v.data[0], 0);
    assert_eq!(v.data[50], 128); // 1500 → 127.5 → 128
    assert_eq!(v.data[314], 255); // 4140 clamps
                                  // The whole-volume reader agrees with the in-place reader.
    let (w, _) = kernel::io::read_nhdr(&h).unwrap();
    assert_eq!(w.data, f.read_all().unwrap().data);
}

#[test]
fn bad_big_data_input_is_one_clear_error() {
    let d = tempfile::tempdir().unwrap();
    let p = |s: &str| d.path().join(s).to_string_lossy().into_owned();
    std::fs::write(d.path().join("short.raw"), vec![0u8; 100]).unwrap();
    let f32s: Vec<u8> = [1.0f32, f32::NAN, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let sub = tempfile::tempdir().unwrap();
    let nan = write_nhdr(sub.path(), "float", [2, 2, 2], &f32s);
    let sub2 = tempfile::tempdir().unwrap();
    let dbl = write_nhdr(sub2.path(), "double", [2, 2, 2], &[0u8; 64]);
    let (nan, dbl) = (nan.to_string_lossy(), dbl.to_string_lossy());
    // A sparse 1 TiB file: valid dims and length, more than any memory.
    std::fs::File::create(d.path().join("huge.raw"))
        .unwrap()
        .set_len(1 << 40)
        .unwrap();
    let out = p("o.png");
    for (args, needle) in [
        (
            vec![
                "render",
                "--volume",
                &p("huge.raw"),
                "--dims",
                "16384,16384,4096",
            ],
            "of memory are available",
        ),
        (
            vec![
                "render",
                "--volume",
                &p("huge.raw"),
                "--dims",
                "16384,16384,4096",
                "--ranks",
                "2",
            ],
            "share needs",
        ),
        (
            vec![
                "render",
                "--volume",
                &p("short.raw"),
                "--dims",
                "8,8,8",
                "--ranks",
                "2",
            ],
            "truncated",
        ),
        (
            vec![
                "prepare",
                "--volume",
                &p("short.raw"),
                "--dims",
                "8,8,8",
                "--ranks",
                "2",
                "--out",
                &p("pp"),
            ],
            "truncated",
        ),
        (
            vec![
                "render",
                "--volume",
                &p("short.raw"),
                "--dims",
                "65536,65536,65536",
            ],
            "",
        ),
        (
            vec!["render", "--volume", &nan, "--ranks", "2"],
            "not finite",
        ),
        (
            vec!["render", "--volume", &nan, "--range", "5,1"],
            "--range",
        ),
        (vec!["render", "--volume", &dbl], "double"),
        (
            vec!["render", "--dataset", "hipip", "--range", "0,1"],
            "--range",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["--out", &out, "--size", "16,16"]);
        if a[0] == "prepare" {
            a.truncate(a.len() - 4);
        }
        let (code, err) = ivr(&a);
        assert_eq!(code, 2, "{a:?}: {err}");
        assert!(err.starts_with("ivr: error: "), "{a:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: '{needle}' not in {err}");
        assert!(!d.path().join("o.png").exists(), "{a:?} left an output");
        assert!(!d.path().join("pp").join("manifest.json").exists());
    }
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn gzip_and_attached_nrrd_read_like_raw() {
    let vol = volume([19, 13, 11], 8);
    let d = tempfile::tempdir().unwrap();
    let hdr = |extra: &str| {
        format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 19 13 11\nspacings: 1 2 3\n{extra}")
    };
    // Detached gzip.
    std::fs::write(d.path().join("v.raw.gz"), gzip(&vol.data)).unwrap();
    std::fs::write(
        d.path().join("g.nhdr"),
        hdr("encoding: gzip\ndata file: v.raw.gz\n"),
    )
    .unwrap();
    // Attached raw and attached gzip.
    let mut a = hdr("encoding: raw\n\n").into_bytes();
    a.extend_from_slice(&vol.data);
    std::fs::write(d.path().join("a.nrrd"), a).unwrap();
    let mut z = hdr("encoding: gzip\n\n").into_bytes();
    z.extend(gzip(&vol.data));
    std::fs::write(d.path().join("z.nrrd"), z).unwrap();
    for f in ["g.nhdr", "a.nrrd", "z.nrrd"] {
        let r = kernel::io::open_nhdr(&d.path().join(f), None).unwrap();
        assert_eq!(r.spacing(), [1.0, 2.0, 3.0], "{f}");
        assert!(r.read_all().unwrap().data == vol.data, "{f}: voxels differ");
        // And a share read in place from it equals the in-memory prepare.
        check_all_ranks(&vol, &r, 8, 2, Filter::Tent);
    }
    // The gzip inputs were decompressed once, into a cache beside them.
    assert!(d.path().join("v.raw.gz.ivr-cache").exists());
    assert!(d.path().join("z.nrrd.ivr-cache").exists());
    // Corrupt gzip: a clear error, no cache left.
    std::fs::write(d.path().join("bad.raw.gz"), b"not gzip at all").unwrap();
    std::fs::write(
        d.path().join("bad.nhdr"),
        hdr("encoding: gzip\ndata file: bad.raw.gz\n"),
    )
    .unwrap();
    let e = kernel::io::open_nhdr(&d.path().join("bad.nhdr"), None).unwrap_err();
    assert!(e.to_string().contains("gzip"), "{e}");
    assert!(!d.path().join("bad.raw.gz.ivr-cache").exists());
}

#[test]
fn nifti_u8_i16_and_gzip_with_scaling() {
    let d = tempfile::tempdir().unwrap();
    let vol = volume([11, 7, 5], 2);
    std::fs::write(
        d.path().join("u8.nii"),
        nifti([11, 7, 5], 2, 8, [0.5, 0.75, 2.0], 0.0, 0.0, &vol.data),
    )
    .unwrap();
    let f = kernel::io::open_nifti(&d.path().join("u8.nii"), None).unwrap();
    assert_eq!(f.spacing(), [0.5, 0.75, 2.0]);
    assert!(f.rescale.is_none(), "8-bit without scaling keeps its bytes");
    assert!(f.read_all().unwrap().data == vol.data);
    // int16 with slope 2, intercept −100: values −100 + 2·(−50 … 334).
    let raw: Vec<i16> = (0..11 * 7 * 5).map(|k| k as i16 - 50).collect();
    let bytes: Vec<u8> = raw.iter().flat_map(|v| v.to_le_bytes()).collect();
    let n = nifti([11, 7, 5], 4, 16, [1.0; 3], 2.0, -100.0, &bytes);
    std::fs::write(d.path().join("s.nii.gz"), gzip(&n)).unwrap();
    let f = kernel::io::open_nifti(&d.path().join("s.nii.gz"), None).unwrap();
    let r = f.rescale.unwrap();
    assert_eq!((r.min, r.max), (-200.0, -100.0 + 2.0 * 334.0));
    let v = f.read_all().unwrap();
    assert_eq!((v.data[0], v.data[384]), (0, 255));
    // Unsupported datatype (64 = float64): one clear error.
    std::fs::write(
        d.path().join("f64.nii"),
        nifti([2, 2, 2], 64, 64, [1.0; 3], 0.0, 0.0, &[0u8; 64]),
    )
    .unwrap();
    let (code, err) = ivr(&[
        "render",
        "--volume",
        d.path().join("f64.nii").to_str().unwrap(),
        "--out",
        d.path().join("o.png").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.starts_with("ivr: error: ") && err.contains("datatype 64"),
        "{err}"
    );
    assert!(!d.path().join("o.png").exists());
    // And it renders through the command line on several ranks.
    let (code, err) = ivr(&[
        "render",
        "--volume",
        d.path().join("s.nii.gz").to_str().unwrap(),
        "--ranks",
        "4",
        "--interleave",
        "1",
        "--size",
        "32,32",
        "--out",
        d.path().join("s.png").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("int16 value range [-200, 568]"), "{err}");
}

/// NIfTI geometry (#12): the sform's axes give the voxel size (NIfTI
/// readers prefer it to pixdim), else the qform's rotation of pixdim;
/// flips keep their lengths; a rotated frame and a voxel size of 0 are
/// clear errors (pixdim 0 used to become 1 without a word).
#[test]
fn nifti_geometry_is_applied_or_refused() {
    let d = tempfile::tempdir().unwrap();
    let vol = volume([6, 5, 4], 3);
    let base = nifti([6, 5, 4], 2, 8, [1.0, 1.0, 1.0], 0.0, 0.0, &vol.data);
    let put_i16 = |h: &mut Vec<u8>, o: usize, v: i16| h[o..o + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, o: usize, v: f32| h[o..o + 4].copy_from_slice(&v.to_le_bytes());
    let open = |name: &str, h: &[u8]| {
        let p = d.path().join(name);
        std::fs::write(&p, h).unwrap();
        kernel::io::open_nifti(&p, None)
            .map(|f| f.spacing())
            .map_err(|e| e.to_string())
    };
    // An sform of 0.5, 0.75, 2 (one axis flipped) wins over pixdim 1.
    let mut s = base.clone();
    put_i16(&mut s, 254, 1);
    for (r, row) in [[-0.5f32, 0.0, 0.0], [0.0, 0.75, 0.0], [0.0, 0.0, 2.0]]
        .iter()
        .enumerate()
    {
        for (c, v) in row.iter().enumerate() {
            put_f32(&mut s, 280 + 16 * r + 4 * c, *v);
        }
    }
    assert_eq!(open("sform.nii", &s).unwrap(), [0.5, 0.75, 2.0]);
    // An sform that swaps x and y: refused.
    let mut p = s.clone();
    put_f32(&mut p, 280, 0.0);
    put_f32(&mut p, 284, 0.75);
    put_f32(&mut p, 296, 0.5);
    put_f32(&mut p, 300, 0.0);
    let e = open("perm.nii", &p).unwrap_err();
    assert!(
        e.contains("sform") && e.contains("not along world axis"),
        "{e}"
    );
    // A qform of 180° about x (b = 1): axis-aligned, pixdim kept.
    let mut q = nifti([6, 5, 4], 2, 8, [0.5, 0.75, 2.0], 0.0, 0.0, &vol.data);
    put_i16(&mut q, 252, 1);
    put_f32(&mut q, 256, 1.0);
    assert_eq!(open("q180.nii", &q).unwrap(), [0.5, 0.75, 2.0]);
    // 45° about z: refused.
    let h = (22.5f32).to_radians().sin();
    put_f32(&mut q, 256, 0.0);
    put_f32(&mut q, 264, h);
    let e = open("q45.nii", &q).unwrap_err();
    assert!(e.contains("qform") && e.contains("rotated"), "{e}");
    // pixdim 0 (no sform or qform): the voxel size is unknown.
    let z = nifti([6, 5, 4], 2, 8, [1.0, 0.0, 1.0], 0.0, 0.0, &vol.data);
    let e = open("zero.nii", &z).unwrap_err();
    assert!(e.contains("axis 1") && e.contains("positive"), "{e}");
    // Without orientation, pixdim as it is.
    let plain = nifti([6, 5, 4], 2, 8, [0.5, 0.75, 2.0], 0.0, 0.0, &vol.data);
    assert_eq!(open("plain.nii", &plain).unwrap(), [0.5, 0.75, 2.0]);
}
