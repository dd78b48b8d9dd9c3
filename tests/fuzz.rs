//! A deterministic fuzz campaign (issue #15): a seeded mutator over valid
//! rank files, manifests, NRRD and NIfTI headers, transfer-function files
//! and command-line flag values, every case through the library entry
//! point the `ivr` command uses. Each case must end in a value or a clean
//! error: a panic fails the case, a case running longer than
//! [`CASE_SECONDS`] fails the campaign (a watchdog thread), and no single
//! allocation may exceed [`ALLOC_CAP`] (a counting global allocator; the
//! inputs are a few kilobytes, so anything near the cap is a size taken
//! from a field without a check).
//!
//! `IVR_FUZZ_CASES` scales the campaign (default [`DEFAULT_CASES`]);
//! `IVR_FUZZ_SEED` changes the seed. Cases that once failed are kept in
//! `tests/robust.rs` as crafted inputs.
mod common;
use clap::Parser;
use comm::partition::Layout;
use common::Rng;
use driver::prepare::Manifest;
use kernel::interleave::Filter;
use kernel::rankfile::{RankFile, RankHeader, HEADER_LEN};
use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::path::Path;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Largest single allocation any case may make.
const ALLOC_CAP: usize = 256 << 20;
/// Longest a case may run (a hang is a failure, not a slow pass).
const CASE_SECONDS: u64 = 5;
/// Cases per run: ≥ 100 000 as the issue asks (about 40 s on 2 cores).
const DEFAULT_CASES: u64 = 100_000;

struct Counting;
static BIGGEST: AtomicUsize = AtomicUsize::new(0);

// Safety: forwards to the system allocator unchanged; only records sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: AllocLayout) -> *mut u8 {
        BIGGEST.fetch_max(l.size(), Ordering::Relaxed);
        // Safety: the caller's contract is passed on as it is.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: AllocLayout) {
        // Safety: p was allocated by System with this layout.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn alloc_zeroed(&self, l: AllocLayout) -> *mut u8 {
        BIGGEST.fetch_max(l.size(), Ordering::Relaxed);
        // Safety: as in alloc.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: AllocLayout, n: usize) -> *mut u8 {
        BIGGEST.fetch_max(n, Ordering::Relaxed);
        // Safety: as in alloc.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Values a mutated number takes: the edges where code breaks.
fn special_i64(r: &mut Rng) -> i64 {
    match r.below(12) {
        0 => 0,
        1 => -1,
        2 => 1,
        3 => i64::MAX,
        4 => i64::MIN,
        5 => 1 << 31,
        6 => 1 << 40,
        7 => -(1 << 20),
        8 => 65536,
        9 => 3,
        10 => r.next() as i64,
        _ => (r.below(200) as i64) - 100,
    }
}

fn special_f64(r: &mut Rng) -> f64 {
    match r.below(11) {
        0 => 0.0,
        1 => -1.0,
        2 => f64::NAN,
        3 => f64::INFINITY,
        4 => -f64::INFINITY,
        5 => 1e-300,
        6 => 1e300,
        7 => 1e-9,
        8 => 0.5,
        9 => f64::from_bits(r.next()),
        _ => r.below(1000) as f64 / 7.0,
    }
}

/// What one target found.
#[derive(Default)]
struct Tally {
    cases: u64,
    accepted: u64,
    refused: u64,
    panics: Vec<String>,
}

impl Tally {
    fn run(&mut self, what: impl Fn() -> String, case: impl FnOnce() -> Result<(), String>) {
        self.cases += 1;
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(case)) {
            Ok(Ok(())) => self.accepted += 1,
            // In-process ranks run on threads; a rank that panicked comes
            // back as an error naming it, and counts as a panic.
            Ok(Err(e)) if e.contains("panicked") => {
                if self.panics.len() < 20 {
                    self.panics.push(format!("{}: {e}", what()));
                }
            }
            Ok(Err(_)) => self.refused += 1,
            Err(_) => {
                if self.panics.len() < 20 {
                    self.panics.push(what());
                }
            }
        }
    }
}

/// A tiny in-process frame over the given rank files, on the path `k`
/// picks (each path reads samples its own way).
fn render(m: &Manifest, files: &[RankFile], k: u64) -> Result<(), String> {
    let path = [
        kernel::paths::KernelPath::Simd,
        kernel::paths::KernelPath::Scalar,
        kernel::paths::KernelPath::Reference,
    ][(k % 3) as usize];
    let frame = driver::frame::FrameSpec {
        camera: kernel::camera::CameraSpec {
            az_deg: 30.0,
            el_deg: 20.0,
            projection: kernel::camera::Projection::Ortho,
            width: 12,
            height: 12,
            zoom: 1.0,
            up: kernel::camera::DEFAULT_UP,
            roll_deg: 0.0,
            focal: None,
            position: None,
        },
        params: kernel::reference::RenderParams::default(),
        tf: kernel::transfer::TransferFunction::preset("hipip").unwrap(),
        kernel: kernel::paths::KernelOptions {
            path,
            ..Default::default()
        },
        precision: driver::frame::Precision::F32,
        compositor: Default::default(),
        opacity_correction: true,
        background: comm::pixel::Background::BLACK,
    };
    let pool = driver::pool(Some(1)).unwrap();
    let load = vec![0.0; files.len()];
    driver::frame::render_local_files(m, files, &load, &frame, &pool)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Rank files: header fields set to edge values (checksums recomputed so
/// the checks behind them are reached), random bytes anywhere, truncation
/// and extension; accepted files are rendered with the other ranks.
fn rank_files(r: &mut Rng, n: u64, t: &mut Tally, dir: &Path, progress: &AtomicU64) {
    let m = driver::prepare::read_manifest(dir).unwrap();
    let base: Vec<Vec<u8>> = (0..m.ranks)
        .map(|k| std::fs::read(dir.join(&m.entries[k].file)).unwrap())
        .collect();
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        let rank = r.below(m.ranks as u64) as usize;
        let mut b = base[rank].clone();
        let kind = r.below(10);
        let reseal = r.below(10) < 8;
        let mut h: RankHeader = bytemuck::pod_read_unaligned(&b[..HEADER_LEN]);
        let field = r.below(14);
        match kind {
            0..=5 => match field {
                0 => h.layout = special_i64(r) as u32,
                1 => h.dims[r.below(3) as usize] = special_i64(r) as u32,
                2 => h.brick = special_i64(r) as u32,
                3 => h.origin[r.below(3) as usize] = special_i64(r),
                4 => h.stride[r.below(3) as usize] = special_i64(r),
                5 => h.volume_dims[r.below(3) as usize] = special_i64(r) as u32,
                6 => h.rank = special_i64(r) as u32,
                7 => h.spacing[r.below(3) as usize] = special_f64(r),
                8 => h.owned_lo[r.below(3) as usize] = special_i64(r),
                9 => h.owned_hi[r.below(3) as usize] = special_i64(r),
                10 => h.lattice_step = special_f64(r),
                11 => (h.value_min, h.value_max) = (r.next() as u16, r.next() as u16),
                12 => h.data_len = special_i64(r) as u64,
                _ => h.version = special_i64(r) as u32,
            },
            6 => {
                // Bit flips anywhere (header or samples).
                for _ in 0..=r.below(4) {
                    let i = r.below(b.len() as u64) as usize;
                    b[i] ^= 1 << r.below(8);
                }
                h = bytemuck::pod_read_unaligned(&b[..HEADER_LEN]);
            }
            7 => {
                let len = r.below(b.len() as u64) as usize;
                b.truncate(len);
            }
            8 => b.extend((0..=r.below(64)).map(|_| r.next() as u8)),
            _ => {
                // Samples changed with checksums recomputed: a legal file.
                for _ in 0..=r.below(16) {
                    let i = HEADER_LEN + r.below((b.len() - HEADER_LEN) as u64) as usize;
                    b[i] = r.next() as u8;
                }
            }
        }
        if b.len() >= HEADER_LEN {
            if reseal && kind != 7 {
                h.data_checksum = kernel::rankfile::fnv1a(&b[HEADER_LEN..]);
                h.header_checksum = h.checksum();
            }
            b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
        }
        let mm = &m;
        let base = &base;
        t.run(
            || format!("rank file case {c}: rank {rank} kind {kind} field {field} reseal {reseal}"),
            move || {
                let f = RankFile::from_bytes(b, Path::new("fuzz")).map_err(|e| e.to_string())?;
                driver::frame::load::check_header(&f.header, mm, rank)?;
                // The mutated file for its rank, the originals for the rest.
                let mut f = Some(f);
                let files: Vec<RankFile> = base
                    .iter()
                    .enumerate()
                    .map(|(k, b)| match f.take_if(|_| k == rank) {
                        Some(f) => f,
                        None => RankFile::from_bytes(b.clone(), Path::new("b")).unwrap(),
                    })
                    .collect();
                render(mm, &files, c)
            },
        );
    }
}

/// Manifests: a number somewhere in the JSON set to an edge value, a
/// string replaced, an entry dropped; accepted ones are rendered.
fn manifests(r: &mut Rng, n: u64, t: &mut Tally, dir: &Path, progress: &AtomicU64) {
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let base: serde_json::Value = serde_json::from_str(&text).unwrap();
    let work = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), work.path().join(e.file_name())).unwrap();
    }
    fn numbers(v: &mut serde_json::Value, out: &mut Vec<*mut serde_json::Value>) {
        match v {
            serde_json::Value::Number(_) | serde_json::Value::String(_) => out.push(v),
            serde_json::Value::Array(a) => a.iter_mut().for_each(|x| numbers(x, out)),
            serde_json::Value::Object(o) => o.values_mut().for_each(|x| numbers(x, out)),
            _ => {}
        }
    }
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        let mut v = base.clone();
        let mut leaves = Vec::new();
        numbers(&mut v, &mut leaves);
        let k = r.below(leaves.len() as u64) as usize;
        // Safety: the pointers point into `v`, which outlives this use and
        // is not otherwise borrowed while they are.
        let leaf = unsafe { &mut *leaves[k] };
        *leaf = match r.below(4) {
            0 => serde_json::json!(special_i64(r)),
            1 => serde_json::json!(special_f64(r)),
            2 => serde_json::json!("zzz"),
            _ => serde_json::json!(special_i64(r).unsigned_abs()),
        };
        if r.below(20) == 0 {
            if let Some(a) = v["entries"].as_array_mut() {
                a.pop();
            }
        }
        std::fs::write(work.path().join("manifest.json"), v.to_string()).unwrap();
        let d = work.path();
        t.run(
            || format!("manifest case {c}: leaf {k} -> {leaf_s}", leaf_s = v),
            || {
                let m = driver::prepare::read_manifest(d).map_err(|e| e.to_string())?;
                let files = (0..m.ranks)
                    .map(|r| driver::frame::open_rank(d, &m, r).map_err(|e| e.to_string()))
                    .collect::<Result<Vec<_>, _>>()?;
                render(&m, &files, c)
            },
        );
    }
}

/// NRRD headers: a line's value replaced by an edge value or junk, a line
/// dropped or duplicated; accepted headers are read whole.
fn nrrd(r: &mut Rng, n: u64, t: &mut Tally, progress: &AtomicU64) {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("v.raw"), vec![7u8; 6 * 5 * 4 * 2]).unwrap();
    let lines = [
        "NRRD0004",
        "type: uint16",
        "dimension: 3",
        "sizes: 6 5 4",
        "spacings: 1 1 2",
        "encoding: raw",
        "endian: little",
        "data file: v.raw",
    ];
    let junk = [
        "",
        "-1",
        "0",
        "nan",
        "1e400",
        "18446744073709551616",
        "6 5",
        "gzip",
        "double",
        "big",
        "../x",
    ];
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        let mut ls: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let k = 1 + r.below(ls.len() as u64 - 1) as usize;
        match r.below(4) {
            0 => ls.remove(k).clear(),
            1 => ls.push(ls[k].clone()),
            _ => {
                let key = ls[k].split(':').next().unwrap_or("").to_string();
                let val = match r.below(3) {
                    0 => junk[r.below(junk.len() as u64) as usize].to_string(),
                    1 => format!("{} {} {}", special_i64(r), special_i64(r), special_i64(r)),
                    _ => format!("{}", special_f64(r)),
                };
                ls[k] = format!("{key}: {val}");
            }
        }
        let p = d.path().join("v.nhdr");
        std::fs::write(&p, ls.join("\n") + "\n").unwrap();
        t.run(
            || format!("nrrd case {c}: {ls:?}"),
            || {
                let f = kernel::io::open_nhdr(&p, None).map_err(|e| e.to_string())?;
                f.read_all().map(|_| ()).map_err(|e| e.to_string())
            },
        );
    }
}

/// NIfTI headers: a field set to an edge value (either byte order).
fn nifti(r: &mut Rng, n: u64, t: &mut Tally, progress: &AtomicU64) {
    let d = tempfile::tempdir().unwrap();
    let mut base = vec![0u8; 352 + 6 * 5 * 4 * 2];
    base[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (k, v) in [3i16, 6, 5, 4, 1, 1, 1, 1].iter().enumerate() {
        base[40 + 2 * k..42 + 2 * k].copy_from_slice(&v.to_le_bytes());
    }
    base[70..72].copy_from_slice(&4i16.to_le_bytes());
    base[72..74].copy_from_slice(&16i16.to_le_bytes());
    for k in 0..4 {
        base[76 + 4 * k..80 + 4 * k].copy_from_slice(&1f32.to_le_bytes());
    }
    base[108..112].copy_from_slice(&352f32.to_le_bytes());
    base[112..116].copy_from_slice(&1f32.to_le_bytes());
    base[344..348].copy_from_slice(b"n+1\0");
    let p = d.path().join("v.nii");
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        let mut b = base.clone();
        let (off, width) = match r.below(8) {
            0 => (40 + 2 * r.below(8) as usize, 2),
            1 => (70, 2),
            2 => (72, 2),
            3 => (76 + 4 * r.below(8) as usize, 4),
            4 => (108, 4),
            5 => (112 + 4 * r.below(2) as usize, 4),
            6 => (0, 4),
            _ => (r.below(352) as usize, 1),
        };
        let v = special_i64(r);
        match width {
            1 => b[off] = v as u8,
            2 => b[off..off + 2].copy_from_slice(&(v as i16).to_le_bytes()),
            _ => {
                if r.below(2) == 0 {
                    b[off..off + 4].copy_from_slice(&(special_f64(r) as f32).to_le_bytes())
                } else {
                    b[off..off + 4].copy_from_slice(&(v as i32).to_le_bytes())
                }
            }
        }
        if r.below(10) == 0 {
            let len = r.below(b.len() as u64) as usize;
            b.truncate(len);
        }
        std::fs::write(&p, &b).unwrap();
        t.run(
            || format!("nifti case {c}: offset {off} width {width} value {v}"),
            || {
                let f = kernel::io::open_nifti(&p, None).map_err(|e| e.to_string())?;
                f.read_all().map(|_| ()).map_err(|e| e.to_string())
            },
        );
    }
}

/// Transfer-function files: rows with edge values, wrong counts, junk.
fn transfer_files(r: &mut Rng, n: u64, t: &mut Tally, progress: &AtomicU64) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("tf.txt");
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        // Half the files are valid; the others carry one defect.
        let defect = if r.below(2) == 0 {
            None
        } else {
            Some(r.below(5))
        };
        let rows = match defect {
            Some(0) => [0, 1, 255, 257, 1000][r.below(5) as usize],
            _ => 256,
        };
        let bad = r.below(256);
        let mut s = String::new();
        for k in 0..rows {
            let v = k as f64 / 255.0;
            match defect {
                Some(1) if k == bad => s += &format!("{v},{v},{v},{}\n", special_f64(r)),
                Some(2) if k == bad => s += &format!("{},{v},{v},{v}\n", special_f64(r)),
                Some(3) if k == bad => s += "x,y,z,w\n",
                Some(4) if k == bad => s += &format!("{v},{v},{v}\n"),
                _ => s += &format!("{v},{v},{v},{}\n", v * 0.5),
            }
            if k == 0 && r.below(4) == 0 {
                s += "# a comment\n";
            }
        }
        std::fs::write(&p, s).unwrap();
        t.run(
            || format!("transfer case {c}"),
            || {
                let tf = kernel::transfer::TransferFunction::from_arg(p.to_str().unwrap())
                    .map_err(|e| e.to_string())?;
                let table = tf.classify_f32(1.5);
                if table.iter().flatten().any(|x| !x.is_finite()) {
                    panic!("accepted transfer function classifies to a non-finite value");
                }
                Ok(())
            },
        );
    }
}

/// Flag values: each render flag given an edge value, through the same
/// parse and validation `ivr render` runs before it renders. Each flag is
/// given with an input it applies to (`--dims` and `--spacing` a raw
/// volume, `--range` a u16 NRRD, `--synth-size` a synthetic dataset) and
/// an output in a folder that exists, so a refusal is the value's, not the
/// context's (with `--dataset hipip` and a missing folder every case was
/// refused before its value was looked at).
fn flags(r: &mut Rng, n: u64, t: &mut Tally, progress: &AtomicU64) {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("v.raw");
    std::fs::write(&raw, vec![60u8; 16 * 16 * 16]).unwrap();
    std::fs::write(dir.path().join("w.raw"), vec![7u8; 2 * 16 * 16 * 16]).unwrap();
    let nhdr = dir.path().join("w.nhdr");
    std::fs::write(
        &nhdr,
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 16 16 16\nendian: little\nencoding: raw\ndata file: w.raw\n",
    )
    .unwrap();
    let out = dir.path().join("o.png");
    let (raw, nhdr, out) = (
        raw.to_str().unwrap().to_string(),
        nhdr.to_str().unwrap().to_string(),
        out.to_str().unwrap().to_string(),
    );
    let names = [
        "--size",
        "--view",
        "--step",
        "--ert",
        "--ranks",
        "--interleave",
        "--zoom",
        "--fov",
        "--threads",
        "--synth-size",
        "--filter",
        "--precision",
        "--repeat",
        "--brick",
        "--dims",
        "--spacing",
        "--range",
    ];
    for c in 0..n {
        progress.fetch_add(1, Ordering::Relaxed);
        let name = names[r.below(names.len() as u64) as usize];
        let val = match r.below(4) {
            0 => format!("{}", special_i64(r)),
            1 => format!("{}", special_f64(r)),
            2 => format!("{},{}", special_i64(r), special_f64(r)),
            _ => format!("{},{},{}", special_i64(r), special_i64(r), special_f64(r)),
        };
        let mut args = vec!["ivr", "render", "--out", &out];
        args.extend_from_slice(&match name {
            "--dims" => vec!["--volume", raw.as_str()],
            "--spacing" => vec!["--volume", raw.as_str(), "--dims", "16,16,16"],
            "--range" => vec!["--volume", nhdr.as_str()],
            "--synth-size" => vec!["--dataset", "skull"],
            _ => vec!["--dataset", "hipip"],
        });
        args.extend_from_slice(&[name, &val]);
        t.run(
            || format!("flag case {c}: {name} {val}"),
            || {
                let cli = driver::cli::Cli::try_parse_from(&args).map_err(|e| e.to_string())?;
                match cli.cmd {
                    driver::cli::Command::Render(a) => {
                        a.job().map(|_| ()).map_err(|e| e.to_string())
                    }
                    _ => unreachable!("render parses as render"),
                }
            },
        );
    }
}

#[test]
fn fuzz_campaign() {
    let total: u64 = std::env::var("IVR_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_CASES);
    let seed: u64 = std::env::var("IVR_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x1b5_2002);
    // Quiet the default panic message (each panic is counted and listed).
    std::panic::set_hook(Box::new(|_| {}));
    let progress = std::sync::Arc::new(AtomicU64::new(0));
    {
        let p = progress.clone();
        std::thread::spawn(move || {
            let (mut last, mut since) = (u64::MAX, Instant::now());
            loop {
                std::thread::sleep(Duration::from_millis(250));
                let now = p.load(Ordering::Relaxed);
                if now != last {
                    (last, since) = (now, Instant::now());
                } else if since.elapsed() > Duration::from_secs(CASE_SECONDS) {
                    eprintln!("fuzz: case {now} ran more than {CASE_SECONDS} s (a hang)");
                    std::process::exit(101);
                }
            }
        });
    }
    let dir = tempfile::tempdir().unwrap();
    let vol = kernel::datasets::load("hipip", None).unwrap();
    let layout = Layout::new(4, 1).unwrap();
    let split = driver::prepare::Split::voxels(vol.dims.map(|d| d as i64 - 1), layout).unwrap();
    driver::prepare::prepare(&vol, layout, Filter::Tent, 0, &split, dir.path()).unwrap();
    let before = BIGGEST.load(Ordering::Relaxed);
    let mut rng = Rng(seed);
    let share = |f: u64| total * f / 100;
    let mut report = Vec::new();
    let mut all_panics = Vec::new();
    let t0 = Instant::now();
    for (name, n) in [
        ("rank files", share(45)),
        ("manifests", share(8)),
        ("nrrd headers", share(17)),
        ("nifti headers", share(17)),
        ("transfer files", share(3)),
        ("flags", share(10)),
    ] {
        let mut t = Tally::default();
        match name {
            "rank files" => rank_files(&mut rng, n, &mut t, dir.path(), &progress),
            "manifests" => manifests(&mut rng, n, &mut t, dir.path(), &progress),
            "nrrd headers" => nrrd(&mut rng, n, &mut t, &progress),
            "nifti headers" => nifti(&mut rng, n, &mut t, &progress),
            "transfer files" => transfer_files(&mut rng, n, &mut t, &progress),
            _ => flags(&mut rng, n, &mut t, &progress),
        }
        report.push(format!(
            "{name}: {} cases, {} accepted, {} refused, {} panics",
            t.cases,
            t.accepted,
            t.refused,
            t.panics.len()
        ));
        // A category whose every case is refused tests only its context
        // (this happened to the flags when output folders began to be
        // checked first): some mutations must be valid and run.
        if t.cases >= 100 {
            assert!(
                t.accepted > 0 && t.refused > 0,
                "{name}: {} accepted, {} refused of {}: the mutations do not reach the checks",
                t.accepted,
                t.refused,
                t.cases
            );
        }
        all_panics.extend(t.panics);
    }
    let _ = std::panic::take_hook();
    let biggest = BIGGEST.load(Ordering::Relaxed);
    eprintln!(
        "fuzz: seed {seed:#x}, {} cases in {:.1} s, biggest allocation {} bytes (setup {before})\n  {}",
        progress.load(Ordering::Relaxed),
        t0.elapsed().as_secs_f64(),
        biggest,
        report.join("\n  ")
    );
    assert!(all_panics.is_empty(), "panics:\n{}", all_panics.join("\n"));
    assert!(
        biggest <= ALLOC_CAP,
        "an allocation of {biggest} bytes exceeds the cap {ALLOC_CAP}"
    );
}
