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

/// Rewrites rank 1's samples with `edit`, both checksums recomputed.
fn edit_body(dir: &Path, edit: impl Fn(&mut [u8])) {
    let p = dir.join("rank00001.ivrb");
    let mut b = std::fs::read(&p).unwrap();
    edit(&mut b[HEADER_LEN..]);
    let mut h: RankHeader = bytemuck::pod_read_unaligned(&b[..HEADER_LEN]);
    h.data_checksum = kernel::rankfile::fnv1a(&b[HEADER_LEN..]);
    h.header_checksum = h.checksum();
    b[..HEADER_LEN].copy_from_slice(bytemuck::bytes_of(&h));
    std::fs::write(p, b).unwrap();
}

/// Every path under `dir` (files and folders), relative to it.
fn listing(dir: &Path) -> std::collections::BTreeSet<PathBuf> {
    let mut out = std::collections::BTreeSet::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p.clone());
            }
            out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
        }
    }
    out
}

fn edit_manifest(dir: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let p = dir.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(p, serde_json::to_string(&v).unwrap()).unwrap();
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
/// (row, the text the error must contain, header fields replaced).
type NrrdCase = (
    &'static str,
    &'static str,
    Vec<(&'static str, &'static str)>,
);
/// (row, the text the error must contain, an edit of the file's bytes).
type NiftiEdit = (&'static str, &'static str, fn(&mut Vec<u8>));

/// One crafted bad input: a row of the table, the text its error must
/// contain (the field it names), and the `ivr` arguments, in which `{d}`
/// stands for the case's own folder (its input files, its `o.png`, its
/// `p/` output folder).
struct Case {
    what: String,
    needle: &'static str,
    args: Vec<String>,
}

/// Longest a case may take: a crafted input must be refused at once, and
/// the issue counts anything beyond 5 s as a hang.
const CASE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// The address space each case may use (`ulimit -v`, KiB): 3 GiB, so a
/// flag or header that makes ivr allocate before it checks aborts (exit
/// 134) instead of passing on a machine with memory to spare. The valid
/// hipip render needs well under 1 GiB.
const CASE_ADDRESS_SPACE_KIB: u64 = 3 << 20;

/// The table's cases, their files written under `base/<k>/`.
struct Cases {
    base: PathBuf,
    good: PathBuf,
    list: Vec<Case>,
}

impl Cases {
    /// The next case's folder (made).
    fn dir(&self) -> PathBuf {
        let d = self.base.join(self.list.len().to_string());
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn push(&mut self, what: impl Into<String>, needle: &'static str, args: &[&str]) {
        self.list.push(Case {
            what: what.into(),
            needle,
            args: args.iter().map(|s| s.to_string()).collect(),
        });
    }

    /// A prepared folder (a copy of the good one) changed by `edit`,
    /// rendered.
    fn prepared(&mut self, what: &str, needle: &'static str, edit: impl Fn(&Path)) {
        let d = self.dir();
        copy_dir(&self.good, &d.join("r"));
        edit(&d.join("r"));
        self.push(
            what,
            needle,
            &[
                "render",
                "--prepared",
                "{d}/r",
                "--size",
                "32,32",
                "--out",
                "{d}/o.png",
            ],
        );
    }

    fn header(&mut self, what: &str, needle: &'static str, edit: fn(&mut RankHeader)) {
        self.prepared(
            &format!("rank file, checksum recomputed: {what}"),
            needle,
            |d| edit_header(d, edit),
        );
    }

    fn manifest(&mut self, what: &str, needle: &'static str, edit: fn(&mut serde_json::Value)) {
        self.prepared(&format!("manifest: {what}"), needle, |d| {
            edit_manifest(d, edit)
        });
    }

    /// Rank 1's file bytes changed by `edit` (no checksum recomputed).
    fn rank_bytes(&mut self, what: &str, needle: &'static str, edit: fn(&mut Vec<u8>)) {
        self.prepared(&format!("rank file bytes: {what}"), needle, |d| {
            let p = d.join("rank00001.ivrb");
            let mut b = std::fs::read(&p).unwrap();
            edit(&mut b);
            std::fs::write(p, b).unwrap();
        });
    }

    /// A file `name` with `bytes` in the case's folder, then `args`
    /// (`{d}` as above).
    fn file(&mut self, what: &str, needle: &'static str, name: &str, bytes: &[u8], args: &[&str]) {
        let d = self.dir();
        std::fs::write(d.join(name), bytes).unwrap();
        self.push(what, needle, args);
    }

    /// `ivr render` with `flags`, and `--dataset hipip`, `--size 32,32`
    /// and `--out {d}/o.png` where `flags` give none.
    fn render(&mut self, what: &str, needle: &'static str, flags: &[&str]) {
        self.dir();
        let given = |f: &[&str]| flags.iter().any(|g| f.contains(g));
        let mut a = vec!["render"];
        a.extend_from_slice(flags);
        if !given(&["--dataset", "--volume", "--prepared"]) {
            a.extend_from_slice(&["--dataset", "hipip"]);
        }
        if !given(&["--size"]) {
            a.extend_from_slice(&["--size", "32,32"]);
        }
        if !given(&["--out", "-o"]) {
            a.extend_from_slice(&["--out", "{d}/o.png"]);
        }
        self.push(what, needle, &a);
    }
}

/// An NRRD detached header for a 4×4×4 u8 `v.raw` beside it, with `extra`
/// lines replacing the defaults they name.
fn nhdr(extra: &[(&str, &str)]) -> Vec<u8> {
    let mut fields = vec![
        ("type", "uint8"),
        ("dimension", "3"),
        ("sizes", "4 4 4"),
        ("encoding", "raw"),
        ("data file", "v.raw"),
    ];
    for (k, v) in extra {
        match fields.iter_mut().find(|f| f.0 == *k) {
            Some(f) => f.1 = v,
            None => fields.push((k, v)),
        }
    }
    let mut s = String::from("NRRD0004\n");
    for (k, v) in fields {
        s += &format!("{k}: {v}\n");
    }
    s.into_bytes()
}

/// Runs one case under the watchdog and the address-space cap: (exit
/// code or what ended it, stderr, seconds).
fn run_case(c: &Case, dir: &Path) -> (String, String, f64) {
    use std::process::{Command, Stdio};
    let args: Vec<String> = c
        .args
        .iter()
        .map(|a| a.replace("{d}", &dir.to_string_lossy()))
        .collect();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {CASE_ADDRESS_SPACE_KIB} && exec \"$0\" \"$@\""
        ))
        .arg(env!("CARGO_BIN_EXE_ivr"))
        .args(&args)
        .env("IVR_PLAN", "/nonexistent/ivr-tests-use-no-plan.json")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            let code = match st.code() {
                Some(c) => c.to_string(),
                None => format!(
                    "signal {:?}",
                    std::os::unix::process::ExitStatusExt::signal(&st)
                ),
            };
            return (code, err, t.elapsed().as_secs_f64());
        }
        if t.elapsed() > CASE_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return ("hang".into(), String::new(), t.elapsed().as_secs_f64());
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// The closing table of #15: every crafted bad input — rank files and
/// manifests that disagree (checksums recomputed, so only the comparison
/// can catch them), corrupt and truncated files, NRRD and NIfTI headers,
/// transfer-function files, flags beyond any machine — ends in exit 2 and
/// one `ivr: error: ...` line naming the field, within `CASE_TIMEOUT`,
/// under `CASE_ADDRESS_SPACE_KIB`, with no output file left behind. With
/// `IVR_CRAFTED_TABLE=FILE` the table (case, exit, first line, seconds)
/// is also written there as Markdown.
#[test]
fn crafted_bad_inputs_each_end_in_one_clean_error() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    prepared(&good, "4");
    let mut cs = Cases {
        base: tmp.path().join("cases"),
        good: good.clone(),
        list: Vec::new(),
    };
    // The untouched folder renders (else every refusal below proves
    // nothing).
    let (code, err) = ivr(&[
        "render",
        "--prepared",
        good.to_str().unwrap(),
        "--size",
        "32,32",
        "--out",
        tmp.path().join("ok.png").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");

    // Rank-file headers that disagree with the manifest: the issue's hangs
    // (lattice step), panics (origin) and silent acceptances.
    let headers: [HeaderEdit; 21] = [
        ("lattice_step", |h| h.lattice_step = 0.0),
        ("lattice_step", |h| h.lattice_step = 1e-9),
        ("lattice_step", |h| h.lattice_step = f64::NAN),
        ("origin", |h| h.origin[2] = -1000),
        ("origin", |h| h.origin[0] = 1 << 40),
        ("spacing", |h| h.spacing = [0.0, 1.0, 1.0]),
        ("spacing", |h| h.spacing[2] = f64::INFINITY),
        ("owned_lo", |h| h.owned_lo[0] = 5),
        ("owned_hi", |h| h.owned_hi = [i64::MAX; 3]),
        ("value range", |h| (h.value_min, h.value_max) = (200, 10)),
        ("volume_dims", |h| h.volume_dims[1] = 67),
        ("header rank is 0", |h| h.rank = 0),
        ("reaches outside the volume", |h| h.dims = [1 << 24; 3]),
        ("stride", |h| h.stride = [0; 3]),
        ("layout", |h| h.layout = 7),
        ("version", |h| h.version = 99),
        ("voxel_bytes 3", |h| h.voxel_bytes = 3),
        // The other width: the lengths then disagree.
        ("data bytes", |h| h.voxel_bytes = 2),
        // Edits each consistent within the file (it opens on its own), so
        // only the comparison with the manifest can refuse them.
        ("header origin is", |h| h.origin[0] += h.stride[0]),
        ("header spacing is", |h| h.spacing = [1.0, 1.0, 2.0]),
        ("header value range 0..254", |h| {
            (h.value_min, h.value_max) = (0, 254)
        }),
    ];
    let header_what = [
        "lattice_step 0 (a hang)",
        "lattice_step 1e-9 (a hang)",
        "lattice_step NaN",
        "origin.z −1000 (a panic)",
        "origin.x 2^40",
        "spacing 0,1,1",
        "spacing z +inf",
        "owned_lo.x 5, not the manifest's",
        "owned_hi i64::MAX",
        "value range 200..10",
        "volume_dims.y 67, not the manifest's 68",
        "rank 0 in rank 1's file",
        "dims 2^24 each (product overflows)",
        "stride 0,0,0",
        "layout 7",
        "version 99",
        "voxel_bytes 3 (no such width)",
        "voxel_bytes 2 on an 8-bit file",
        "origin.x one stride off the manifest's",
        "spacing 1,1,2, not the manifest's",
        "value range 0..254, not its samples'",
    ];
    for ((needle, edit), what) in headers.iter().zip(header_what) {
        cs.header(what, needle, *edit);
    }
    cs.rank_bytes("magic changed", "magic", |b| b[0] ^= 0xff);
    cs.rank_bytes("one header byte flipped", "checksum", |b| b[100] ^= 1);
    cs.rank_bytes("one sample flipped", "checksum", |b| {
        let k = b.len() - 7;
        b[k] ^= 0x40
    });
    cs.rank_bytes("truncated to half", "bytes", |b| b.truncate(b.len() / 2));
    cs.rank_bytes("truncated inside the header", "header", |b| b.truncate(40));
    cs.rank_bytes("empty", "header", |b| b.clear());
    cs.rank_bytes("one byte appended", "bytes", |b| b.push(0));
    cs.prepared("rank file missing", "rank00002.ivrb", |d| {
        std::fs::remove_file(d.join("rank00002.ivrb")).unwrap()
    });
    cs.prepared("manifest missing", "manifest.json", |d| {
        std::fs::remove_file(d.join("manifest.json")).unwrap()
    });
    cs.prepared("manifest not JSON", "manifest.json", |d| {
        std::fs::write(d.join("manifest.json"), b"{ not json").unwrap()
    });
    cs.prepared("manifest empty", "manifest.json", |d| {
        std::fs::write(d.join("manifest.json"), b"").unwrap()
    });

    // Manifests that disagree with themselves or with the volume.
    let manifests: [ManifestEdit; 18] = [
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
        ("dimension x is 1099511627776", |v| {
            v["dims"] = serde_json::json!([1u64 << 40, 68, 68])
        }),
        ("ranks", |v| v["ranks"] = 3.into()),
        ("interleaving factor 9", |v| v["interleave"] = 9.into()),
        ("3 rank files for 4 ranks", |v| {
            v["entries"].as_array_mut().unwrap().pop();
        }),
        ("voxel is 'u32'", |v| v["voxel"] = "u32".into()),
        // The files hold u8 samples: each header's width disagrees.
        ("voxel_bytes", |v| v["voxel"] = "u16".into()),
    ];
    let manifest_what = [
        "spacing 0,1,1 (a hang)",
        "spacing −1,1,1",
        "spacing 1e-300,1,1",
        "filter \"zzz\"",
        "entry 1's box outside the volume",
        "entry 2's voxel count 7",
        "entry 3's stride 1,1,1",
        "dims 68,68,0",
        "balance \"zzz\"",
        "a voxel split's plane moved",
        "a cost split's plane outside its node",
        "a cost split's plane that does not give the boxes",
        "dims 2^40,68,68",
        "ranks 3 for 4 entries",
        "interleave 9 for 4 ranks",
        "an entry removed",
        "voxel \"u32\"",
        "voxel \"u16\" over 8-bit rank files",
    ];
    for ((needle, edit), what) in manifests.iter().zip(manifest_what) {
        cs.manifest(what, needle, *edit);
    }

    // Flags beyond any machine or outside their domain: the issue's aborts
    // (allocations before any check) among them.
    cs.render(
        "--ranks 2^40 (an abort)",
        "at most",
        &["--ranks", "1099511627776"],
    );
    cs.dir();
    cs.push(
        "prepare --ranks 2^40 (an abort)",
        "at most",
        &[
            "prepare",
            "--dataset",
            "hipip",
            "--ranks",
            "1099511627776",
            "--out",
            "{d}/p",
        ],
    );
    cs.render(
        "--synth-size 100000 (an abort)",
        "synth-size",
        &["--dataset", "skull", "--synth-size", "100000"],
    );
    cs.render(
        "--synth-size 0 (a blank image)",
        "synth-size",
        &["--dataset", "skull", "--synth-size", "0"],
    );
    cs.render(
        "--ranks 1024 --size 4096,4096 (an abort)",
        "in-process ranks' frame buffers",
        &["--ranks", "1024", "--size", "4096,4096"],
    );
    cs.render(
        "--ranks 64 --size 16384,16384 (an abort)",
        "frame buffers needs",
        &["--ranks", "64", "--size", "16384,16384"],
    );
    // One image fits under the cap, 64 ranks' buffers do not.
    cs.render(
        "--ranks 64 --size 2048,2048 under the 3 GiB ulimit",
        "64 in-process ranks' frame buffers",
        &["--ranks", "64", "--size", "2048,2048"],
    );
    cs.render(
        "--ranks 4096 (an abort)",
        "at most 1024",
        &["--ranks", "4096"],
    );
    cs.render("--size 0,32", "size", &["--size", "0,32"]);
    cs.render(
        "--size 10^6,10^6",
        "1000000x1000000",
        &["--size", "1000000,1000000"],
    );
    cs.render("--step 0", "step", &["--step", "0"]);
    cs.render("--step -1", "step", &["--step", "-1"]);
    cs.render("--step NaN", "step", &["--step", "NaN"]);
    cs.render("--step 1e-30", "step", &["--step", "1e-30"]);
    cs.render(
        "--ert 1.5",
        "early-termination threshold 1.5",
        &["--ert", "1.5"],
    );
    cs.render("--zoom 0", "zoom", &["--zoom", "0"]);
    cs.render("--zoom inf", "zoom", &["--zoom", "inf"]);
    cs.render("--view NaN,0", "view", &["--view", "NaN,0"]);
    cs.render(
        "--fov 180 (perspective)",
        "field of view 180",
        &["--projection", "persp", "--fov", "180"],
    );
    cs.render("--threads 0", "threads", &["--threads", "0"]);
    cs.render("--threads 10^6", "threads", &["--threads", "1000000"]);
    cs.render(
        "--interleave 3 for 4 ranks",
        "interleaving factor 3",
        &["--ranks", "4", "--interleave", "3"],
    );
    cs.render("--ranks 0", "ranks", &["--ranks", "0"]);
    cs.render(
        "--ranks 4096 --size 4096,4096 (an abort)",
        "at most 1024",
        &["--ranks", "4096", "--size", "4096,4096"],
    );
    cs.render(
        "--size 12000,12000 under the 3 GiB ulimit (an abort)",
        "frame buffers needs",
        &["--size", "12000,12000"],
    );
    cs.render(
        "--repeat 10^12",
        "--repeat 1000000000000",
        &["--repeat", "1000000000000"],
    );
    cs.render(
        "--synth-size with a stored dataset",
        "hipip is a stored volume",
        &["--synth-size", "64"],
    );
    cs.render(
        "--dims with a built-in dataset",
        "--dims applies",
        &["--dims", "4,4,4"],
    );
    cs.render("--up 0,0,0", "view-up (0, 0, 0)", &["--up", "0,0,0"]);
    cs.render(
        "--up along the view",
        "is parallel to the view direction",
        &["--view", "0,0", "--up", "1,0,0"],
    );
    cs.render(
        "--position at the focal point",
        "position",
        &["--position", "34,34,34", "--focal-point", "34,34,34"],
    );
    cs.render(
        "--background 2,0,0",
        "background",
        &["--background", "2,0,0"],
    );
    cs.render("--packet 3", "packet", &["--packet", "3"]);
    cs.render("--brick 7", "brick", &["--brick", "7"]);
    cs.render("--range on 8-bit data", "range", &["--range", "0,100"]);
    cs.render(
        "--spacing with a built-in dataset",
        "spacing",
        &["--spacing", "1,1,2"],
    );
    cs.render("--dataset zzz", "zzz", &["--dataset", "zzz"]);
    cs.render("--out a.jpg", "jpg", &["--out", "{d}/o.jpg"]);
    cs.render(
        "--out in a missing folder",
        "nodir",
        &["--out", "{d}/nodir/o.png"],
    );
    cs.render(
        "--stats in a missing folder",
        "nodir",
        &["--stats", "{d}/nodir/s.json"],
    );
    cs.render("--tf missing file", "nofile.tf", &["--tf", "{d}/nofile.tf"]);
    cs.render(
        "--prepared missing folder",
        "nodir",
        &["--prepared", "{d}/nodir"],
    );
    // Usage errors clap finds: the same one line as every other error.
    cs.render("unknown flag --bogus", "--bogus", &["--bogus"]);
    cs.render(
        "--size given twice",
        "--size",
        &["--size", "8,8", "--size", "9,9"],
    );
    cs.render("--shading maybe", "maybe", &["--shading", "maybe"]);
    cs.render("--step abc", "abc", &["--step", "abc"]);
    cs.dir();
    cs.push(
        "render without --out",
        "--out",
        &["render", "--dataset", "hipip"],
    );
    cs.dir();
    cs.push("unknown subcommand", "frobnicate", &["frobnicate"]);
    cs.render("--plan not JSON", "plan", &["--plan", "/dev/null"]);

    // Transfer-function files.
    let tf_args = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "32,32",
        "--tf",
        "{d}/t.tf",
        "--out",
        "{d}/o.png",
    ];
    cs.file("tf: 3 columns", "line", "t.tf", b"0,0,0\n", &tf_args);
    cs.file(
        "tf: 255 rows of 256",
        "255",
        "t.tf",
        "0,0,0,0\n".repeat(255).as_bytes(),
        &tf_args,
    );
    cs.file(
        "tf: alpha 2",
        "channel a is 2",
        "t.tf",
        "0,0,0,2\n".repeat(256).as_bytes(),
        &tf_args,
    );
    cs.file(
        "tf: NaN",
        "NaN",
        "t.tf",
        "0,0,0,NaN\n".repeat(256).as_bytes(),
        &tf_args,
    );
    cs.file(
        "tf: control points out of order",
        "previous point",
        "t.tf",
        b"100,1,1,1,0.5\n50,0,0,0,0\n",
        &tf_args,
    );
    cs.file(
        "tf: not text",
        "not a text file",
        "t.tf",
        &[0xff, 0xfe, 0, 1],
        &tf_args,
    );
    cs.file(
        "tf: ParaView JSON without RGBPoints",
        "RGBPoints",
        "t.json",
        b"[{\"Name\":\"x\"}]",
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "32,32",
            "--tf",
            "{d}/t.json",
            "--out",
            "{d}/o.png",
        ],
    );

    // Raw, NRRD and NIfTI inputs.
    let raw = vec![7u8; 64];
    cs.file(
        "raw without --dims",
        "dims",
        "v.raw",
        &raw,
        &["render", "--volume", "{d}/v.raw", "--out", "{d}/o.png"],
    );
    cs.file(
        "raw smaller than --dims",
        "bytes",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "8,8,8",
            "--out",
            "{d}/o.png",
        ],
    );
    cs.file(
        "raw --dims 0,4,4",
        "dim",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "0,4,4",
            "--out",
            "{d}/o.png",
        ],
    );
    cs.file(
        "raw --dims 2^32 each",
        "overflow 64 bits",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "4294967296,4294967296,4294967296",
            "--out",
            "{d}/o.png",
        ],
    );
    cs.file(
        "--volume missing file",
        "nofile.raw",
        "x",
        b"",
        &[
            "render",
            "--volume",
            "{d}/nofile.raw",
            "--dims",
            "4,4,4",
            "--out",
            "{d}/o.png",
        ],
    );
    let nhdr_args = [
        "render",
        "--volume",
        "{d}/v.nhdr",
        "--size",
        "32,32",
        "--out",
        "{d}/o.png",
    ];
    let nrrd_cases: [NrrdCase; 9] = [
        (
            "NRRD: type float128",
            "float128",
            vec![("type", "float128")],
        ),
        (
            "NRRD: dimension 4",
            "dimension",
            vec![("dimension", "4"), ("sizes", "4 4 4 1")],
        ),
        ("NRRD: sizes 4 4", "sizes", vec![("sizes", "4 4")]),
        (
            "NRRD: sizes larger than the data",
            "bytes",
            vec![("sizes", "40 40 40")],
        ),
        ("NRRD: encoding bzip2", "bzip2", vec![("encoding", "bzip2")]),
        (
            "NRRD: gzip over raw bytes",
            "gzip",
            vec![("encoding", "gzip")],
        ),
        (
            "NRRD: rotated space directions",
            "space directions",
            vec![("space directions", "(0.7,0.7,0) (-0.7,0.7,0) (0,0,1)")],
        ),
        (
            "NRRD: spacings 0 1 1",
            "spacing",
            vec![("spacings", "0 1 1")],
        ),
        (
            "NRRD: data file missing",
            "nofile.raw",
            vec![("data file", "nofile.raw")],
        ),
    ];
    for (what, needle, extra) in nrrd_cases {
        let d = cs.dir();
        std::fs::write(d.join("v.raw"), &raw).unwrap();
        std::fs::write(d.join("v.nhdr"), nhdr(&extra)).unwrap();
        cs.push(what, needle, &nhdr_args);
    }
    cs.file(
        "NRRD: no magic line",
        "NRRD",
        "v.nhdr",
        b"type: uint8\n",
        &nhdr_args,
    );
    let nii_args = [
        "render",
        "--volume",
        "{d}/v.nii",
        "--size",
        "32,32",
        "--out",
        "{d}/o.png",
    ];
    let good_nii = common::nifti([4, 4, 4], 2, 8, [1.0; 3], 0.0, 0.0, &raw);
    let nifti_edits: [NiftiEdit; 7] = [
        ("NIfTI: sizeof_hdr 349", "sizeof_hdr", |b| b[0] = 93),
        ("NIfTI: magic ni1 (a .hdr/.img pair)", "magic", |b| {
            b[345] = b'i'
        }),
        ("NIfTI: datatype 128 (RGB)", "datatype 128", |b| {
            b[70..72].copy_from_slice(&128i16.to_le_bytes())
        }),
        ("NIfTI: dim[1] −4", "dim", |b| {
            b[42..44].copy_from_slice(&(-4i16).to_le_bytes())
        }),
        ("NIfTI: 4D with 5 time points", "dim", |b| {
            b[40..42].copy_from_slice(&4i16.to_le_bytes());
            b[48..50].copy_from_slice(&5i16.to_le_bytes())
        }),
        ("NIfTI: vox_offset 0", "vox_offset", |b| {
            b[108..112].copy_from_slice(&0f32.to_le_bytes())
        }),
        ("NIfTI: data truncated", "bytes", |b| b.truncate(352 + 10)),
    ];
    for (what, needle, edit) in nifti_edits {
        let mut b = good_nii.clone();
        edit(&mut b);
        cs.file(what, needle, "v.nii", &b, &nii_args);
    }
    cs.file(
        "NIfTI: shorter than its header",
        "348",
        "v.nii",
        &good_nii[..100],
        &nii_args,
    );
    cs.file(
        "gzip NIfTI: corrupt stream",
        "not valid gzip data",
        "v.nii.gz",
        b"\x1f\x8b\x08\x00garbage",
        &[
            "render",
            "--volume",
            "{d}/v.nii.gz",
            "--size",
            "32,32",
            "--out",
            "{d}/o.png",
        ],
    );

    cs.file(
        "raw --spacing 1e-300,1,1 (a hang)",
        "largest / smallest",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "4,4,4",
            "--spacing",
            "1e-300,1,1",
            "--out",
            "{d}/o.png",
        ],
    );
    cs.file(
        "raw --spacing 1,1,5000",
        "largest / smallest",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "4,4,4",
            "--spacing",
            "1,1,5000",
            "--out",
            "{d}/o.png",
        ],
    );
    cs.file(
        "--synth-size with a raw volume",
        "--synth-size applies",
        "v.raw",
        &raw,
        &[
            "render",
            "--volume",
            "{d}/v.raw",
            "--dims",
            "4,4,4",
            "--synth-size",
            "64",
            "--out",
            "{d}/o.png",
        ],
    );
    {
        let d = cs.dir();
        std::fs::write(d.join("v.raw"), &raw).unwrap();
        std::fs::write(d.join("v.nhdr"), nhdr(&[("spacings", "1e-300 1 1")])).unwrap();
        cs.push(
            "NRRD: spacings 1e-300 1 1 (a hang)",
            "largest / smallest",
            &nhdr_args,
        );
        let mut b = good_nii.clone();
        b[80..84].copy_from_slice(&1e-30f32.to_le_bytes());
        cs.file(
            "NIfTI: pixdim 1e-30,1,1 (a hang)",
            "largest / smallest",
            "v.nii",
            &b,
            &nii_args,
        );
    }
    // A bricked rank file whose block min/max table is rewritten (its
    // checksums recomputed): a range too narrow would let empty-space
    // skipping drop visible samples; an empty one used to panic.
    let bricked = tmp.path().join("bricked");
    let (code, err) = ivr(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "2",
        "--brick",
        "16",
        "--out",
        bricked.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    for (what, mm) in [
        ("brick 0's min/max 0..0", [0u16, 0]),
        ("brick 0's min/max 200..10", [200, 10]),
    ] {
        let d = cs.dir();
        copy_dir(&bricked, &d.join("r"));
        // The table: two little-endian u16 per brick (format version 2).
        let bytes = [mm[0].to_le_bytes(), mm[1].to_le_bytes()].concat();
        edit_body(&d.join("r"), |body| body[..4].copy_from_slice(&bytes));
        cs.push(
            format!("bricked rank file, checksums recomputed: {what}"),
            "brick 0's min/max",
            &[
                "render",
                "--prepared",
                "{d}/r",
                "--size",
                "32,32",
                "--out",
                "{d}/o.png",
            ],
        );
    }

    // Run every case; collect every failure before asserting.
    let mut table = String::from(
        "| # | crafted input | exit | first line of output | s |\n|---|---|---|---|---|\n",
    );
    let mut bad = Vec::new();
    for (k, c) in cs.list.iter().enumerate() {
        let dir = cs.base.join(k.to_string());
        let before = listing(&dir);
        let (code, err, secs) = run_case(c, &dir);
        let first = err.lines().next().unwrap_or("").to_string();
        table += &format!(
            "| {} | {} | {} | `{}` | {:.2} |\n",
            k + 1,
            c.what,
            code,
            first
                .replace(&dir.to_string_lossy().into_owned(), "D")
                .replace('|', "\\|"),
            secs
        );
        let left: Vec<_> = listing(&dir).difference(&before).cloned().collect();
        let mut why = Vec::new();
        if code != "2" {
            why.push(format!("exit {code}"));
        }
        if !err.starts_with("ivr: error: ") || err.trim_end().lines().count() != 1 {
            why.push("not one 'ivr: error:' line".into());
        }
        // Rust's Debug text (`Some(4)`, `Rec { a: 1 }`) is not a message.
        if err.contains("Some(") || err.contains(" { ") {
            why.push("Debug text in the message".into());
        }
        if !err.contains(c.needle) {
            why.push(format!("'{}' not named", c.needle));
        }
        if !left.is_empty() {
            why.push(format!("left {left:?}"));
        }
        if !why.is_empty() {
            bad.push(format!(
                "case {} ({}): {}: {}",
                k + 1,
                c.what,
                why.join(", "),
                err.trim_end()
            ));
        }
    }
    if let Ok(p) = std::env::var("IVR_CRAFTED_TABLE") {
        std::fs::write(p, &table).unwrap();
    }
    assert!(
        cs.list.len() >= 60,
        "the table needs at least 60 cases: {}",
        cs.list.len()
    );
    assert!(
        bad.is_empty(),
        "{} of {} cases failed:\n{}",
        bad.len(),
        cs.list.len(),
        bad.join("\n")
    );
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
