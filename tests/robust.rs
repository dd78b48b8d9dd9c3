//! Crafted bad inputs (issue #15): rank files whose headers disagree with
//! their manifest (checksums recomputed, so only the comparison can catch
//! them), edited manifests, and flags beyond any machine. Each must end in
//! one `ivr: error: ...` line naming the field, exit 2, no output file.
mod common;
use common::ivr;
use kernel::rankfile::{RankHeader, HEADER_LEN};
use std::path::{Path, PathBuf};

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// Rewrites rank 1's header with `edit`, the header checksum recomputed.
fn edit_header(dir: &Path, edit: impl Fn(&mut RankHeader)) {
    let p = dir.join("rank00001.ivrb");
    let mut b = std::fs::read(&p).unwrap();
    let mut h: RankHeader = bytemuck::pod_read_unaligned(&b[..HEADER_LEN]);
    edit(&mut h);
    h.header_checksum = h.checksum();
    b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
    std::fs::write(p, b).unwrap();
}

fn edit_manifest(dir: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let p = dir.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(p, serde_json::to_string(&v).unwrap()).unwrap();
}

fn expect_error(args: &[&str], out: &Path, needle: &str) {
    let (code, err) = ivr(args);
    assert_eq!(code, 2, "{args:?}: exit {code}: {err}");
    assert!(err.starts_with("ivr: error: "), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: '{needle}' not in: {err}");
    assert!(!out.exists(), "{args:?} left {}", out.display());
}

/// A prepared hipip directory for N ranks at i = 1.
fn prepared(dir: &Path, ranks: &str) {
    let (code, err) = ivr(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        ranks,
        "--interleave",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}

type HeaderEdit = (&'static str, fn(&mut RankHeader));
type ManifestEdit = (&'static str, fn(&mut serde_json::Value));

#[test]
fn rank_files_and_manifests_that_disagree_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let good = d.path().join("good");
    prepared(&good, "4");
    let out = d.path().join("o.png");
    let render = |dir: &PathBuf| {
        vec![
            "render".to_string(),
            "--prepared".into(),
            dir.to_string_lossy().into_owned(),
            "--size".into(),
            "32,32".into(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
        ]
    };
    // The untouched files render.
    let a = render(&good);
    let (code, err) = ivr(&a.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
    std::fs::remove_file(&out).unwrap();
    let headers: [HeaderEdit; 9] = [
        ("lattice_step", |h| h.lattice_step = 0.0),
        ("lattice_step", |h| h.lattice_step = 1e-9),
        ("origin", |h| h.origin[2] = -1000),
        ("spacing", |h| h.spacing = [0.0, 1.0, 1.0]),
        ("owned_lo", |h| h.owned_lo[0] = 5),
        ("owned_hi", |h| h.owned_hi = [i64::MAX; 3]),
        ("value range", |h| (h.value_min, h.value_max) = (200, 10)),
        ("volume_dims", |h| h.volume_dims[1] = 67),
        ("rank", |h| h.rank = 0),
    ];
    for (k, (field, edit)) in headers.iter().enumerate() {
        let dir = d.path().join(format!("h{k}"));
        copy_dir(&good, &dir);
        edit_header(&dir, edit);
        let a = render(&dir);
        expect_error(
            &a.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            &out,
            field,
        );
    }
    let manifests: [ManifestEdit; 12] = [
        ("spacing", |v| {
            v["spacing"] = serde_json::json!([0.0, 1.0, 1.0])
        }),
        ("spacing", |v| {
            v["spacing"] = serde_json::json!([-1.0, 1.0, 1.0])
        }),
        ("spacing", |v| {
            v["spacing"] = serde_json::json!([1e-300, 1.0, 1.0])
        }),
        ("filter 'zzz'", |v| v["filter"] = "zzz".into()),
        ("box_hi", |v| {
            v["entries"][1]["box_hi"] = serde_json::json!([500, 67, 67])
        }),
        ("voxels", |v| v["entries"][2]["voxels"] = 7.into()),
        ("stride", |v| {
            v["entries"][3]["stride"] = serde_json::json!([1, 1, 1])
        }),
        ("dimension z is 0", |v| {
            v["dims"] = serde_json::json!([68, 68, 0])
        }),
        // The Kd planes (#14): a voxel split's are recomputed, a cost
        // split's checked for shape and replayed into the boxes.
        ("balance \"zzz\"", |v| v["balance"] = "zzz".into()),
        ("planes are", |v| v["planes"][0]["pos"] = 30.into()),
        ("is not inside its node", |v| {
            v["balance"] = "cost".into();
            v["planes"][0]["pos"] = 500.into()
        }),
        ("box_hi", |v| {
            v["balance"] = "cost".into();
            v["planes"][0]["pos"] = 30.into()
        }),
    ];
    for (k, (field, edit)) in manifests.iter().enumerate() {
        let dir = d.path().join(format!("m{k}"));
        copy_dir(&good, &dir);
        edit_manifest(&dir, edit);
        let a = render(&dir);
        expect_error(
            &a.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            &out,
            field,
        );
    }
}

#[test]
fn flags_beyond_any_machine_are_refused_before_allocating() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o.png");
    let o = out.to_str().unwrap();
    let pdir = d.path().join("p");
    let p = pdir.to_str().unwrap();
    for (args, needle) in [
        (
            vec![
                "render",
                "--dataset",
                "hipip",
                "--ranks",
                "1099511627776",
                "--out",
                o,
            ],
            "at most",
        ),
        (
            vec![
                "prepare",
                "--dataset",
                "hipip",
                "--ranks",
                "1099511627776",
                "--out",
                p,
            ],
            "at most",
        ),
        (
            vec![
                "render",
                "--dataset",
                "skull",
                "--synth-size",
                "100000",
                "--out",
                o,
            ],
            "synth-size",
        ),
        (
            vec![
                "render",
                "--dataset",
                "skull",
                "--synth-size",
                "0",
                "--out",
                o,
            ],
            "synth-size",
        ),
        (
            vec![
                "render",
                "--dataset",
                "hipip",
                "--ranks",
                "1024",
                "--size",
                "4096,4096",
                "--out",
                o,
            ],
            "frame buffers",
        ),
        (
            vec![
                "render",
                "--dataset",
                "hipip",
                "--ranks",
                "4096",
                "--out",
                o,
            ],
            "4096 in-process ranks: at most 1024 run in one process",
        ),
    ] {
        expect_error(&args, &out, needle);
        assert!(!pdir.join("manifest.json").exists());
    }
}

/// The library alone (no manifest to compare with) refuses headers that
/// would hang or index outside the data: a step that does not match the
/// strides, an origin far outside the volume, dims whose product
/// overflows, a non-positive spacing.
#[test]
fn rank_file_open_refuses_impossible_headers() {
    let d = tempfile::tempdir().unwrap();
    let good = d.path().join("good");
    prepared(&good, "2");
    let edits: [HeaderEdit; 6] = [
        ("lattice_step", |h| h.lattice_step = 0.0),
        ("lattice_step", |h| h.lattice_step = 1e-9),
        ("origin", |h| h.origin[2] = -1000),
        ("origin", |h| h.origin[0] = 1 << 40),
        ("dims", |h| h.dims = [1 << 24; 3]),
        ("spacing", |h| h.spacing[1] = -1.0),
    ];
    for (k, (field, edit)) in edits.iter().enumerate() {
        let dir = d.path().join(format!("k{k}"));
        copy_dir(&good, &dir);
        edit_header(&dir, edit);
        match kernel::rankfile::RankFile::open(&dir.join("rank00001.ivrb")) {
            Ok(_) => panic!("edit {k} ({field}) accepted"),
            Err(e) => assert!(e.to_string().contains(field), "edit {k}: {e}"),
        }
    }
}
