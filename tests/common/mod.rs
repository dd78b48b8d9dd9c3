//! Helpers shared by the integration tests.
#![allow(dead_code)]
use kernel::camera::{Camera, CameraSpec, Projection};
use kernel::domain::Domain;
use kernel::reference::{LatticeField, PixelSet, RenderParams, Scene};
use kernel::transfer::TransferFunction;
use kernel::volume::{LatticeBuf, Volume};
use kernel::Rgba;

/// The shading cases every path is checked in: emission–absorption, and
/// Phong with each gradient estimator (`kernel::shade::Normals`).
pub const SHADINGS: [(bool, kernel::shade::Normals); 3] = [
    (false, kernel::shade::Normals::Central),
    (true, kernel::shade::Normals::Central),
    (true, kernel::shade::Normals::Cell),
];

pub fn spec(w: u32, h: u32, az: f64, el: f64, persp: bool) -> CameraSpec {
    CameraSpec {
        az_deg: az,
        el_deg: el,
        projection: if persp {
            Projection::Persp { fov_deg: 30.0 }
        } else {
            Projection::Ortho
        },
        width: w,
        height: h,
        zoom: 1.0,
        up: kernel::camera::DEFAULT_UP,
        roll_deg: 0.0,
        focal: None,
        position: None,
    }
}

pub fn camera(vol: &Volume, s: CameraSpec) -> Camera {
    let c = vol.cells();
    let hi = glam::DVec3::new(
        c[0] as f64 * vol.spacing[0],
        c[1] as f64 * vol.spacing[1],
        c[2] as f64 * vol.spacing[2],
    );
    Camera::new(s, glam::DVec3::ZERO, hi).unwrap()
}

pub fn scene<'a>(
    vol: &Volume,
    lat: &'a LatticeBuf,
    tf: &TransferFunction,
    s: CameraSpec,
    p: RenderParams,
) -> Scene<'a> {
    scene_owning(vol, lat, tf, Domain::WHOLE, s, p)
}

/// [`scene`] of a renderer that owns `domain` (a Kd box) of the volume.
pub fn scene_owning<'a>(
    vol: &Volume,
    lat: &'a LatticeBuf,
    tf: &TransferFunction,
    domain: Domain,
    s: CameraSpec,
    p: RenderParams,
) -> Scene<'a> {
    Scene::new(
        lat.view(),
        domain,
        camera(vol, s),
        vol.spacing,
        vol.cells(),
        tf,
        p,
        1.0,
    )
    .unwrap()
}

pub fn render_ref(sc: &Scene) -> Vec<Rgba> {
    let px = PixelSet::full(sc.camera.spec.width, sc.camera.spec.height);
    let mut out = vec![[0.0; 4]; px.len()];
    kernel::reference::render(sc, &LatticeField(sc.lattice), &px, &mut out);
    out
}

pub fn render_fast(sc: &Scene) -> Vec<Rgba> {
    let px = PixelSet::full(sc.camera.spec.width, sc.camera.spec.height);
    let mut out = vec![[0.0; 4]; px.len()];
    kernel::march::render(sc, &px, &mut out);
    out
}

/// SIMD path over the scene's lattice, bricked in memory (skipping on).
pub fn render_simd(sc: &Scene) -> Vec<Rgba> {
    render_simd_with(
        sc,
        true,
        kernel::simd::Isa::Best,
        kernel::bricks::DEFAULT_EDGE,
    )
}

/// SIMD path with explicit skipping, gathers and brick edge (0: linear
/// blocks).
pub fn render_simd_with(sc: &Scene, skip: bool, isa: kernel::simd::Isa, edge: usize) -> Vec<Rgba> {
    render_simd_packet(sc, skip, isa, edge, kernel::simd::Packet::Rays8)
}

/// [`render_simd_with`] in packets of `packet` rays.
pub fn render_simd_packet(
    sc: &Scene,
    skip: bool,
    isa: kernel::simd::Isa,
    edge: usize,
    packet: kernel::simd::Packet,
) -> Vec<Rgba> {
    let px = PixelSet::full(sc.camera.spec.width, sc.camera.spec.height);
    let mut out = vec![[0.0; 4]; px.len()];
    if edge == 0 {
        let b = kernel::bricks::Blocks::new(sc.lattice, kernel::paths::LINEAR_BLOCK).unwrap();
        let src = kernel::simd::Source::Linear(&b);
        kernel::simd::render(sc, &src, skip, isa, packet, &px, &mut out).unwrap();
    } else {
        let b = kernel::bricks::BricksBuf::from_lattice(&sc.lattice, edge).unwrap();
        let src = kernel::simd::Source::Bricks(b.view());
        kernel::simd::render(sc, &src, skip, isa, packet, &px, &mut out).unwrap();
    }
    out
}

/// Largest channel difference and where (pixel index, channel).
pub fn worst(a: &[Rgba], b: &[Rgba]) -> (f32, usize, usize) {
    let mut w = (0.0f32, 0, 0);
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        for c in 0..4 {
            let d = (p[c] - q[c]).abs();
            if d > w.0 || d.is_nan() {
                w = (d, i, c);
            }
        }
    }
    w
}

/// Deterministic xorshift generator (fixed seeds, CONTRIBUTING.md 6).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A random smooth-ish volume: random values blurred so gradients matter.
pub fn random_volume(dims: [usize; 3], seed: u64) -> Volume {
    let mut r = Rng(seed);
    let n = dims[0] * dims[1] * dims[2];
    let raw: Vec<u8> = (0..n).map(|_| r.below(256) as u8).collect();
    let mut data = raw.clone();
    for i in 0..n {
        let x = i % dims[0];
        let nb = if x + 1 < dims[0] { raw[i + 1] } else { raw[i] };
        data[i] = ((raw[i] as u16 + nb as u16) / 2) as u8;
    }
    Volume::new("random", dims, [1.0; 3], data).unwrap()
}

/// An int16 NRRD `dir/NAME.nhdr` (+ `NAME.raw`) of `n`³ voxels: a ball of
/// `core` HU (radius `r_core`) inside a shell of `shell` HU (radius 9) in
/// −1000 HU air, centred at 11.5 — a CT-like volume in data units.
pub fn hu_ball_nhdr(
    dir: &std::path::Path,
    name: &str,
    n: usize,
    (r_core, core, shell): (f64, i16, i16),
) -> std::path::PathBuf {
    let mut raw = Vec::with_capacity(n * n * n * 2);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r = [x, y, z]
                    .iter()
                    .map(|&c| (c as f64 - 11.5).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let v: i16 = if r < r_core {
                    core
                } else if r < 9.0 {
                    shell
                } else {
                    -1000
                };
                raw.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(dir.join(format!("{name}.raw")), &raw).unwrap();
    let h = dir.join(format!("{name}.nhdr"));
    std::fs::write(
        &h,
        format!("NRRD0004\ntype: short\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\ndata file: {name}.raw\n"),
    )
    .unwrap();
    h
}

/// The same volume with 16-bit samples v·257: the 8-bit levels exactly
/// (0 → 0, 255 → 65535), as `RawFile::with_voxel` widens 8-bit data.
pub fn widened(vol: &Volume) -> Volume {
    let w: Vec<u16> = vol.data.iter().map(|&v| v as u16 * 257).collect();
    Volume::new_u16(format!("{}16", vol.name), vol.dims, vol.spacing, &w).unwrap()
}

/// A random smooth-ish 16-bit volume over the whole range 0..65535 (low
/// bits random too, so no value is an 8-bit level by construction).
pub fn random_volume16(dims: [usize; 3], seed: u64) -> Volume {
    let mut r = Rng(seed);
    let n = dims[0] * dims[1] * dims[2];
    let raw: Vec<u32> = (0..n).map(|_| r.below(65536) as u32).collect();
    let data: Vec<u16> = (0..n)
        .map(|i| {
            let x = i % dims[0];
            let nb = if x + 1 < dims[0] { raw[i + 1] } else { raw[i] };
            ((raw[i] + nb) / 2) as u16
        })
        .collect();
    Volume::new_u16("random16", dims, [1.0; 3], &data).unwrap()
}

/// The built-in datasets every fast path is checked on, with their
/// default transfer functions; the skull at an odd edge (`skull_edge`) so
/// blocks and bricks leave partial ones.
pub fn builtins(skull_edge: usize) -> Vec<(String, Volume, TransferFunction)> {
    let mut v: Vec<(String, Volume, TransferFunction)> = ["hipip", "head", "ml"]
        .iter()
        .map(|&n| {
            let vol = kernel::datasets::load(n, None).unwrap();
            let tf = TransferFunction::preset(kernel::datasets::default_tf(n)).unwrap();
            (n.to_string(), vol, tf)
        })
        .collect();
    v.push((
        format!("skull{skull_edge}"),
        kernel::datasets::skull(skull_edge).unwrap(),
        TransferFunction::preset("skull").unwrap(),
    ));
    v
}

/// Random volumes whose sizes fit no tile, packet or block (one edge of
/// 2 or 3 included), each with the gray transfer function.
pub fn odd_random_volumes() -> Vec<(String, Volume, TransferFunction)> {
    [
        (1u64, [7usize, 11, 5]),
        (2, [13, 3, 9]),
        (3, [33, 17, 2]),
        (4, [37, 23, 41]),
    ]
    .into_iter()
    .map(|(seed, dims)| {
        (
            format!("random{dims:?}"),
            random_volume(dims, seed),
            TransferFunction::preset("gray").unwrap(),
        )
    })
    .collect()
}

/// Runs the `ivr` binary: (exit code, stderr).
pub fn ivr(args: &[&str]) -> (i32, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ivr"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Checks the structure of a `--trace` file (#10) and returns its
/// complete events: valid Chrome trace-event JSON, one named track per
/// rank, every span inside its (pid, tid) track either disjoint from or
/// nested in the others, every frame's stages on every rank, rank 0's
/// rearrange and write, and every compositing exchange inside a composite
/// of its frame with a peer.
pub fn check_trace(path: &std::path::Path, ranks: usize, frames: usize) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).expect("the trace is JSON");
    let ev = doc["traceEvents"].as_array().expect("traceEvents").clone();
    let names: Vec<u64> = ev
        .iter()
        .filter(|e| e["ph"] == "M" && e["name"] == "process_name")
        .map(|e| e["pid"].as_u64().unwrap())
        .collect();
    assert_eq!(
        names,
        (0..ranks as u64).collect::<Vec<_>>(),
        "one track per rank"
    );
    let spans: Vec<serde_json::Value> = ev.into_iter().filter(|e| e["ph"] == "X").collect();
    let key = |e: &serde_json::Value| {
        (
            e["pid"].as_u64().unwrap(),
            e["tid"].as_u64().unwrap(),
            e["ts"].as_f64().unwrap(),
            e["dur"].as_f64().unwrap(),
        )
    };
    for e in &spans {
        let (pid, _, ts, dur) = key(e);
        assert!((pid as usize) < ranks, "{e}");
        assert!(ts >= 0.0 && dur >= 0.0, "{e}");
        assert!(e["args"]["frame"].as_u64().unwrap() < frames as u64, "{e}");
    }
    // Nesting: two spans of one track are disjoint or one holds the
    // other (0.01 µs slack for the rounding of µs floats).
    const SLACK: f64 = 0.01;
    for (i, a) in spans.iter().enumerate() {
        for b in &spans[i + 1..] {
            let (pa, ta, sa, da) = key(a);
            let (pb, tb, sb, db) = key(b);
            if (pa, ta) != (pb, tb) {
                continue;
            }
            let (ea, eb) = (sa + da, sb + db);
            let disjoint = ea <= sb + SLACK || eb <= sa + SLACK;
            let a_in_b = sa + SLACK >= sb && ea <= eb + SLACK;
            let b_in_a = sb + SLACK >= sa && eb <= ea + SLACK;
            assert!(
                disjoint || a_in_b || b_in_a,
                "spans overlap without nesting: {a} and {b}"
            );
        }
    }
    let has = |pid: usize, name: &str, f: usize| {
        spans
            .iter()
            .any(|e| e["pid"] == pid as u64 && e["name"] == name && e["args"]["frame"] == f as u64)
    };
    for f in 0..frames {
        for r in 0..ranks {
            for st in ["render", "composite", "convert", "gather"] {
                assert!(has(r, st, f), "rank {r} frame {f} lacks {st}");
            }
        }
        assert!(has(0, "rearrange", f) && has(0, "write", f), "frame {f}");
    }
    for r in 0..ranks {
        assert!(
            spans
                .iter()
                .any(|e| e["pid"] == r as u64 && e["name"] == "load"),
            "rank {r} load"
        );
    }
    for x in spans.iter().filter(|e| e["name"] == "exchange") {
        assert!(
            x["args"].get("to").is_some() || x["args"].get("from").is_some(),
            "{x}"
        );
        let (p, t, s, d) = key(x);
        assert!(
            spans.iter().any(|c| {
                let (pc, tc, sc, dc) = key(c);
                c["name"] == "composite"
                    && (pc, tc) == (p, t)
                    && c["args"]["frame"] == x["args"]["frame"]
                    && s + SLACK >= sc
                    && s + d <= sc + dc + SLACK
            }),
            "exchange outside its composite: {x}"
        );
    }
    spans
}

/// A PNG's size and decoded RGB pixels: how two renders whose parameters
/// differ in a way that must not change the image (a file for a preset,
/// a prepared folder for its volume, a time step for its own render) are
/// compared, since each PNG carries its own parameters in a text chunk.
pub fn pixels(path: impl AsRef<std::path::Path>) -> (u32, u32, Vec<u8>) {
    kernel::image::read_png(path.as_ref()).unwrap()
}

/// A NIfTI-1 single file: header fields at their offsets of the standard.
pub fn nifti(
    dims: [i16; 3],
    datatype: i16,
    bitpix: i16,
    pixdim: [f32; 3],
    slope: f32,
    inter: f32,
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (k, v) in [3i16, dims[0], dims[1], dims[2], 1, 1, 1, 1]
        .iter()
        .enumerate()
    {
        h[40 + 2 * k..42 + 2 * k].copy_from_slice(&v.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    for (k, v) in [1.0f32, pixdim[0], pixdim[1], pixdim[2]].iter().enumerate() {
        h[76 + 4 * k..80 + 4 * k].copy_from_slice(&v.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&slope.to_le_bytes());
    h[116..120].copy_from_slice(&inter.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}
