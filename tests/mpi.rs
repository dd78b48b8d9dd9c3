//! The MPI backend under a real `mpirun` (feature `mpi`; `.ci/run`
//! installs OpenMPI and MPICH and runs these tests against each). Each
//! test launches the `ivr` binary and checks its output against the
//! in-process backend. `IVR_TEST_MPIRUN` names the launcher (default
//! `mpirun`; `mpirun.mpich` for MPICH's Hydra): it must be the launcher of
//! the MPI the binary was linked with (`MPICC` at build time).
#![cfg(feature = "mpi")]
use std::process::{Command, Stdio};
mod common;
use std::time::{Duration, Instant};

/// Where the tests' ivr looks for an `ivr tune` plan: nowhere, so a plan a
/// developer tuned on this machine cannot change what the tests compare.
const NO_PLAN: &str = "/nonexistent/ivr-tests-use-no-plan.json";

/// The ivr binary, with no plan.
fn common_cmd() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ivr"));
    c.env("IVR_PLAN", NO_PLAN);
    c
}

/// The launcher under test and whether it is MPICH's Hydra (which takes
/// more ranks than cores without `--oversubscribe`, an OpenMPI flag it
/// refuses, and names a rank in `PMI_RANK` rather than
/// `OMPI_COMM_WORLD_RANK`).
fn launcher() -> &'static (String, bool) {
    static L: std::sync::OnceLock<(String, bool)> = std::sync::OnceLock::new();
    L.get_or_init(|| {
        let exe = std::env::var("IVR_TEST_MPIRUN").unwrap_or_else(|_| "mpirun".into());
        let v = Command::new(&exe)
            .arg("--version")
            .output()
            .unwrap_or_else(|e| panic!("{exe} not found ({e}): install openmpi-bin or mpich"));
        let text =
            String::from_utf8_lossy(&v.stdout).into_owned() + &String::from_utf8_lossy(&v.stderr);
        (exe, text.contains("HYDRA"))
    })
}

/// The launch template for `--mpi-launcher`.
fn launcher_template() -> String {
    let (exe, hydra) = launcher();
    if *hydra {
        format!("{exe} -np {{n}}")
    } else {
        format!("{exe} -np {{n}} --oversubscribe")
    }
}

/// The environment variable in which the launcher gives each process its
/// rank.
fn rank_var() -> &'static str {
    if launcher().1 {
        "PMI_RANK"
    } else {
        "OMPI_COMM_WORLD_RANK"
    }
}

/// `mpirun -np n` (`--oversubscribe` with OpenMPI), allowed to run as
/// root, no stdin; the caller adds the program and its arguments.
fn mpirun_cmd(n: usize) -> Command {
    let (exe, hydra) = launcher();
    let mut c = Command::new(exe);
    if !hydra {
        c.arg("--oversubscribe");
    }
    c.args(["-np", &n.to_string()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("IVR_PLAN", NO_PLAN)
        .stdin(Stdio::null());
    c
}

fn mpirun(n: usize, args: &[&str], env: &[(&str, &str)]) -> (Option<i32>, String, Duration) {
    let mut c = mpirun_cmd(n);
    c.arg(env!("CARGO_BIN_EXE_ivr"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let t = Instant::now();
    let mut child = c.spawn().expect("the MPI launcher could not be started");
    // Never hang the test suite: kill after two minutes.
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            let text = String::from_utf8_lossy(&out.stderr).into_owned()
                + &String::from_utf8_lossy(&out.stdout);
            return (st.code(), text, t.elapsed());
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("mpirun {args:?} hung for 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn local(args: &[&str]) {
    let o = common_cmd().args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn mpi_and_in_process_give_identical_bytes() {
    let d = tempfile::tempdir().unwrap();
    let mut cases: Vec<(usize, u32, &str, &str, &str)> = [
        (2usize, 0u32),
        (2, 1),
        (4, 0),
        (4, 1),
        (4, 2),
        (8, 0),
        (8, 2),
        (8, 3),
    ]
    .map(|(n, i)| (n, i, "radix-k", "f32", "voxels"))
    .to_vec();
    // Rank counts that are not powers of two, with every strategy, on
    // the wire precisions (u8 is the MPI default).
    for (n, i) in [(6usize, 0u32), (6, 1), (12, 0), (12, 2)] {
        for c in ["binary-swap", "radix-k", "direct-send"] {
            cases.push((n, i, c, if i == 0 { "u8" } else { "f32" }, "voxels"));
        }
    }
    // Cost-balanced splits (#14): every process reads part of the block
    // ranges and all of them agree on the planes.
    for (n, i, c) in [
        (8usize, 0u32, "radix-k"),
        (6, 1, "direct-send"),
        (12, 0, "binary-swap"),
    ] {
        cases.push((n, i, c, "u8", "cost"));
    }
    for (n, i, c, p, bal) in cases {
        let (m, l) = (
            d.path().join(format!("m{n}{i}{c}{bal}.png")),
            d.path().join(format!("l{n}{i}{c}{bal}.png")),
        );
        let common = [
            "render",
            "--dataset",
            "hipip",
            "--size",
            "64,48",
            "--view",
            "35,25",
            "--compositor",
            c,
            "--precision",
            p,
            "--balance",
            bal,
            "--interleave",
        ];
        let is = i.to_string();
        let ns = n.to_string();
        let mut a: Vec<&str> = common.to_vec();
        a.extend([is.as_str(), "--threads", "1", "--out", m.to_str().unwrap()]);
        let (code, text, _) = mpirun(n, &a, &[]);
        assert_eq!(code, Some(0), "mpirun N={n} i={i} {c}: {text}");
        assert!(
            text.contains("[mpi]"),
            "N={n} i={i} did not run on the MPI backend: {text}"
        );
        let mut b: Vec<&str> = common.to_vec();
        b.extend([
            is.as_str(),
            "--ranks",
            ns.as_str(),
            "--out",
            l.to_str().unwrap(),
        ]);
        local(&b);
        assert_eq!(
            std::fs::read(&m).unwrap(),
            std::fs::read(&l).unwrap(),
            "N={n} i={i} {c} {p} {bal}: MPI and in-process PNGs differ"
        );
    }
}

#[test]
fn a_panicking_rank_ends_the_job_quickly() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("p.png");
    let (code, text, took) = mpirun(
        4,
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "32,32",
            "--interleave",
            "1",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[("IVR_TEST_PANIC_RANK", "2")],
    );
    assert_ne!(code, Some(0), "job with a panicking rank exited 0: {text}");
    assert!(took < Duration::from_secs(60), "job took {took:?} to die");
    assert!(text.contains("rank 2"), "{text}");
    assert!(!out.exists());
}

/// A compositing message longer than its receiver expects
/// (injected by `IVR_TEST_LONG_MESSAGE_RANK`) is an error ivr names — the
/// receive is sized by a probe first — not MPI's fatal MPI_ERR_TRUNCATE;
/// the job ends non-zero with no image.
#[test]
fn a_longer_message_than_expected_is_an_error_ivr_names() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("l.png");
    let (code, text, _) = mpirun(
        2,
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "32,32",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[("IVR_TEST_LONG_MESSAGE_RANK", "1")],
    );
    assert_ne!(code, Some(0), "{text}");
    assert!(text.contains("ivr: error: "), "{text}");
    assert!(text.contains("message from rank 1 has"), "{text}");
    assert!(!text.contains("MPI_ERR_TRUNCATE"), "{text}");
    assert!(!out.exists());
}

/// The memory check counts every process of the node: 4 ranks of a
/// 16384² frame need 4 × 9.7 GB, refused before anything is allocated
/// even where one rank's 9.7 GB would fit.
#[test]
fn the_memory_check_counts_every_rank_of_the_node() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("m.png");
    let (code, text, _) = mpirun(
        4,
        &[
            "render",
            "--dataset",
            "hipip",
            "--size",
            "16384,16384",
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_ne!(code, Some(0), "{text}");
    assert!(
        text.contains(
            "ivr: error: 4 processes on this node with image 16384x16384's frame buffers needs"
        ),
        "{text}"
    );
    assert!(!out.exists());
}

/// `ivr --version` names the MPI library the binary is linked with, and it
/// is the launcher's (a binary linked with one MPI and started by the
/// other's launcher runs as N single-rank jobs: every test here would then
/// test the wrong thing).
#[test]
fn the_binary_is_linked_with_the_launchers_mpi() {
    let o = common_cmd().arg("--version").output().unwrap();
    let v = String::from_utf8_lossy(&o.stdout);
    let want = if launcher().1 { "MPICH" } else { "Open MPI" };
    assert!(v.contains(&format!("mpi: {want}")), "{v}");
}

#[test]
fn world_size_must_match_the_manifest() {
    let d = tempfile::tempdir().unwrap();
    let prep = d.path().join("prep");
    local(&[
        "prepare",
        "--dataset",
        "hipip",
        "--ranks",
        "4",
        "--out",
        prep.to_str().unwrap(),
    ]);
    let out = d.path().join("w.png");
    let (code, text, _) = mpirun(
        2,
        &[
            "render",
            "--prepared",
            prep.to_str().unwrap(),
            "--threads",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_ne!(code, Some(0));
    assert!(text.contains("4 ranks but 2 ranks are running"), "{text}");
    assert!(!out.exists());
}

/// `ivr sweep --mpi-launcher`: every frame is a real MPI job; its rows say
/// so and score like the in-process rows (the images are byte-identical,
/// see above, so PSNR must match exactly).
#[test]
fn sweep_through_the_mpi_launcher() {
    let d = tempfile::tempdir().unwrap();
    let run = |out: &str, mpi: bool| {
        let mut c = common_cmd();
        c.args([
            "sweep",
            "--datasets",
            "hipip",
            "--ranks",
            "2,4",
            "--sizes",
            "64",
            "--knob-size",
            "64",
            "--filters",
            "tent",
            "--steps",
            "0.5",
            "--erts",
            "0.99",
            "--precisions",
            "f32",
            "--no-breaks",
            "--out",
            out,
        ])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
        if mpi {
            c.args(["--mpi-launcher", &launcher_template()]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        driver::study::results::read_csv(&std::path::Path::new(out).join("results.csv")).unwrap()
    };
    let m = d.path().join("m");
    let l = d.path().join("l");
    let mpi = run(m.to_str().unwrap(), true);
    let local = run(l.to_str().unwrap(), false);
    assert_eq!(mpi.len(), local.len());
    for (a, b) in mpi.iter().zip(&local) {
        assert_eq!(a.status, "ok", "{a:?}");
        assert_eq!(a.backend, "mpi");
        assert_eq!(b.backend, "local");
        assert_eq!(a.id, b.id);
        assert_eq!(
            a.psnr_db, b.psnr_db,
            "{}: MPI and in-process images differ",
            a.id
        );
    }
}

/// Runs `mpirun -np n` with every rank in its own private scratch folder
/// (TMPDIR = <base>/node<rank>, made by a shell wrapper around ivr), as on
/// separate nodes whose /tmp only they see; the input stays on a path all
/// ranks share.
fn mpirun_private_tmp(n: usize, base: &std::path::Path, args: &[&str]) -> (Option<i32>, String) {
    for r in 0..n {
        std::fs::create_dir_all(base.join(format!("node{r}"))).unwrap();
    }
    let wrapper = format!(
        "TMPDIR={}/node${} exec \"$0\" \"$@\"",
        base.display(),
        rank_var()
    );
    let o = mpirun_cmd(n)
        .args(["sh", "-c", &wrapper])
        .arg(env!("CARGO_BIN_EXE_ivr"))
        .args(args)
        .output()
        .expect("the MPI launcher could not be started");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout),
    )
}

/// A raw u8 volume with structure at every scale, written to `path`.
fn write_raw(path: &std::path::Path, n: usize) {
    let mut data = vec![0u8; n * n * n];
    for (k, plane) in data.chunks_mut(n * n).enumerate() {
        for (j, row) in plane.chunks_mut(n).enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                let (x, y, z) = (
                    i as f64 / n as f64,
                    j as f64 / n as f64,
                    k as f64 / n as f64,
                );
                let r = ((x - 0.5).powi(2) + (y - 0.5).powi(2) + (z - 0.5).powi(2)).sqrt();
                *v = if r < 0.45 {
                    (120.0 + 100.0 * (12.0 * r).sin() * (9.0 * x).cos()) as u8
                } else {
                    0
                };
            }
        }
    }
    std::fs::write(path, data).unwrap();
}

#[test]
fn ranks_with_private_scratch_read_their_share_from_a_shared_input() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("vol.raw");
    write_raw(&raw, 61);
    let raw_s = raw.to_string_lossy().into_owned();
    for (n, i) in [(4usize, 0u32), (4, 2), (8, 1), (8, 3)] {
        let (m, l) = (
            d.path().join(format!("m{n}{i}.png")),
            d.path().join(format!("l{n}{i}.png")),
        );
        let common = [
            "render",
            "--volume",
            &raw_s,
            "--dims",
            "61,61,61",
            "--tf",
            "ct-bone",
            "--size",
            "64,64",
            "--view",
            "30,20",
            "--threads",
            "1",
            "--precision",
            "u8",
            "--interleave",
        ];
        let (is, ns) = (i.to_string(), n.to_string());
        let mut a: Vec<&str> = common.to_vec();
        a.extend([is.as_str(), "--out", m.to_str().unwrap()]);
        let base = d.path().join(format!("scratch{n}{i}"));
        let (code, out) = mpirun_private_tmp(n, &base, &a);
        assert_eq!(code, Some(0), "N={n} i={i}: {out}");
        // Nothing was written to any rank's scratch.
        for r in 0..n {
            let left: Vec<_> = std::fs::read_dir(base.join(format!("node{r}")))
                .unwrap()
                .collect();
            assert!(left.is_empty(), "rank {r} wrote {left:?} to its scratch");
        }
        let mut b: Vec<&str> = common.to_vec();
        b.extend([
            is.as_str(),
            "--ranks",
            ns.as_str(),
            "--out",
            l.to_str().unwrap(),
        ]);
        local(&b);
        assert!(
            std::fs::read(&m).unwrap() == std::fs::read(&l).unwrap(),
            "N={n} i={i}: MPI and in-process PNGs differ"
        );
    }
}

/// 16-bit voxels (#12) under MPI: an int16 NRRD spanning 3000 levels is
/// stored as u16 by every rank, and the PNG equals the in-process one byte
/// for byte, built on the fly (linear and bricked) and from prepared
/// files.
#[test]
fn sixteen_bit_voxels_under_mpirun_equal_the_in_process_bytes() {
    let d = tempfile::tempdir().unwrap();
    let n = 29usize;
    let mut raw = Vec::with_capacity(n * n * n * 2);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let r = ((i as f64 - 14.0).powi(2)
                    + (j as f64 - 13.0).powi(2)
                    + (k as f64 - 15.0).powi(2))
                .sqrt();
                let v = (2000.0 - 150.0 * r + 40.0 * (0.9 * i as f64).sin()).max(-1000.0);
                raw.extend_from_slice(&(v as i16).to_le_bytes());
            }
        }
    }
    std::fs::write(d.path().join("v.raw"), raw).unwrap();
    let h = d.path().join("v.nhdr");
    std::fs::write(
        &h,
        format!("NRRD0004\ntype: short\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\ndata file: v.raw\n"),
    )
    .unwrap();
    std::fs::write(
        d.path().join("t.tf"),
        "900,0,0,0,0\n905,1,0.7,0.4,0.7\n910,0,0,0,0\n",
    )
    .unwrap();
    let (hs, tf) = (
        h.to_string_lossy().into_owned(),
        d.path().join("t.tf").to_string_lossy().into_owned(),
    );
    let prep = d.path().join("prep").to_string_lossy().into_owned();
    local(&[
        "prepare",
        "--volume",
        &hs,
        "--ranks",
        "4",
        "--interleave",
        "1",
        "--out",
        &prep,
    ]);
    for (tag, extra) in [
        ("fly", vec!["--volume", hs.as_str(), "--interleave", "1"]),
        ("brick", vec!["--volume", hs.as_str(), "--brick", "16"]),
        ("prep", vec!["--prepared", prep.as_str()]),
    ] {
        let (m, l, st) = (
            d.path().join(format!("m{tag}.png")),
            d.path().join(format!("l{tag}.png")),
            d.path().join(format!("m{tag}.json")),
        );
        let mut a = vec![
            "render",
            "--tf",
            tf.as_str(),
            "--size",
            "48,40",
            "--precision",
            "u8",
        ];
        a.extend(extra.iter().copied());
        let mut am = a.clone();
        am.extend([
            "--out",
            m.to_str().unwrap(),
            "--stats",
            st.to_str().unwrap(),
        ]);
        let (code, out, _) = mpirun(4, &am, &[]);
        assert_eq!(code, Some(0), "{tag}: {out}");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&st).unwrap()).unwrap();
        assert_eq!(v["voxel"], "u16", "{tag}: {v}");
        let mut al = a.clone();
        al.extend(["--ranks", "4", "--out", l.to_str().unwrap()]);
        local(&al);
        assert!(
            std::fs::read(&m).unwrap() == std::fs::read(&l).unwrap(),
            "{tag}: MPI and in-process PNGs differ"
        );
    }
}

/// Slack on a rank's peak RSS beyond twice its share: the executable,
/// MPI's libraries and shared-memory transport, frame buffers (measured:
/// peak RSS = share + 19 MB per rank, 704³, N = 4, i = 0 and 2).
const RSS_SLACK_BYTES: u64 = 100 << 20;

#[test]
fn no_rank_holds_more_than_twice_its_share() {
    // 704³ = 349 MB: one rank loading it all would break the bound.
    let n = 704usize;
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("big.raw");
    write_raw(&raw, n);
    let dims = format!("{n},{n},{n}");
    for i in ["0", "2"] {
        let stats = d.path().join(format!("s{i}.json"));
        let out = d.path().join(format!("o{i}.png"));
        let (code, text, _) = mpirun(
            4,
            &[
                "render",
                "--volume",
                raw.to_str().unwrap(),
                "--dims",
                &dims,
                "--size",
                "128,128",
                "--threads",
                "1",
                "--interleave",
                i,
                "--out",
                out.to_str().unwrap(),
                "--stats",
                stats.to_str().unwrap(),
            ],
            &[],
        );
        assert_eq!(code, Some(0), "{text}");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        let rss: Vec<u64> = serde_json::from_value(v["peak_rss_bytes"].clone()).unwrap();
        let share: Vec<u64> = serde_json::from_value(v["resident_bytes"].clone()).unwrap();
        assert_eq!(rss.len(), 4);
        for (r, (&p, &s)) in rss.iter().zip(&share).enumerate() {
            let bound = 2 * s + RSS_SLACK_BYTES;
            assert!(
                bound < (n * n * n) as u64,
                "the volume is too small to tell"
            );
            assert!(p > s, "rank {r}: peak RSS {p} below its share {s}?");
            assert!(
                p <= bound,
                "i={i} rank {r}: peak RSS {p} > 2 × share {s} + slack"
            );
            eprintln!(
                "i={i} rank {r}: peak RSS {:.1} MB, share {:.1} MB",
                p as f64 / 1e6,
                s as f64 / 1e6
            );
        }
    }
}

#[test]
fn prepare_under_mpirun_writes_the_same_files() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("vol.raw");
    write_raw(&raw, 45);
    let (a, b) = (d.path().join("mpi"), d.path().join("one"));
    let args = |out: &std::path::Path| {
        vec![
            "prepare".to_string(),
            "--volume".into(),
            raw.to_string_lossy().into_owned(),
            "--dims".into(),
            "45,45,45".into(),
            "--ranks".into(),
            "8".into(),
            "--interleave".into(),
            "2".into(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
        ]
    };
    let am = args(&a);
    let (code, out, _) = mpirun(3, &am.iter().map(|s| s.as_str()).collect::<Vec<_>>(), &[]);
    assert_eq!(code, Some(0), "{out}");
    let bm = args(&b);
    local(&bm.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    for r in 0..8 {
        let f = format!("rank{r:05}.ivrb");
        assert!(
            std::fs::read(a.join(&f)).unwrap() == std::fs::read(b.join(&f)).unwrap(),
            "{f} differs between 3 MPI processes and one"
        );
    }
    assert_eq!(
        std::fs::read(a.join("manifest.json")).unwrap(),
        std::fs::read(b.join("manifest.json")).unwrap()
    );
}

/// Ranks of a running job: pid of each process of `exe` whose
/// environment holds `tag` (so ranks of other tests running at the same
/// time are not counted) and says which MPI rank it is.
fn rank_pids(exe: &str, tag: &str) -> Vec<(usize, u32)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        if !String::from_utf8_lossy(&cmd).starts_with(exe) {
            continue;
        }
        let env = std::fs::read(format!("/proc/{pid}/environ")).unwrap_or_default();
        if !env.split(|&b| b == 0).any(|kv| kv == tag.as_bytes()) {
            continue;
        }
        for kv in env.split(|&b| b == 0) {
            if let Some(r) = kv.strip_prefix(format!("{}=", rank_var()).as_bytes()) {
                if let Ok(r) = String::from_utf8_lossy(r).parse::<usize>() {
                    out.push((r, pid));
                }
            }
        }
    }
    out
}

#[test]
fn a_rank_killed_mid_frame_ends_the_job_quickly_with_no_output() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("k.png");
    let exe = env!("CARGO_BIN_EXE_ivr");
    let job = format!("kill-test-{}", std::process::id());
    let tag = format!("IVR_TEST_JOB={job}");
    // A long job: 40 frames of the skull at 1024² on 4 ranks.
    let mut child = mpirun_cmd(4)
        .arg(exe)
        .args([
            "render",
            "--dataset",
            "skull",
            "--size",
            "1024,1024",
            "--threads",
            "1",
        ])
        .args([
            "--repeat",
            "40",
            "--skip",
            "off",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("IVR_TEST_JOB", &job)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the MPI launcher could not be started");
    // Wait until the ranks are up and rendering, then SIGKILL rank 1.
    let t = Instant::now();
    let victim = loop {
        let pids = rank_pids(exe, &tag);
        if pids.len() == 4 && t.elapsed() > Duration::from_millis(1500) {
            break pids.iter().find(|p| p.0 == 1).unwrap().1;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "ranks never started");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        child.try_wait().unwrap().is_none(),
        "the job ended before the kill"
    );
    let st = Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let killed = Instant::now();
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if killed.elapsed() > Duration::from_secs(KILL_END_SECONDS) {
            let _ = child.kill();
            panic!("the job still runs {KILL_END_SECONDS} s after a rank was killed");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    eprintln!(
        "job ended {:.2} s after SIGKILL of rank 1, exit {code:?}",
        killed.elapsed().as_secs_f64()
    );
    assert_ne!(code, Some(0), "a job that lost a rank must not succeed");
    assert!(!out.exists(), "a partial image was left behind");
    let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().flatten().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
    // And no rank process outlives the job.
    std::thread::sleep(Duration::from_millis(300));
    assert!(rank_pids(exe, &tag).is_empty(), "ranks outlived the job");
}

/// How soon a job must end after one of its ranks is killed.
const KILL_END_SECONDS: u64 = 5;

/// `--precision auto` (the default): u8 under MPI, f32 in process, as the
/// stats file says; and every MPI rank's render reaches rank 0's stats
/// on both clocks (`render_s`, `render_cpu_s`).
#[test]
fn the_wire_precision_defaults_per_backend() {
    let d = tempfile::tempdir().unwrap();
    let (ms, ls) = (d.path().join("m.json"), d.path().join("l.json"));
    let out = d.path().join("o.png");
    let base = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "32,32",
        "--out",
        out.to_str().unwrap(),
    ];
    let mut a = base.to_vec();
    a.extend(["--threads", "1", "--stats", ms.to_str().unwrap()]);
    let (code, text, _) = mpirun(2, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let mut b = base.to_vec();
    b.extend(["--ranks", "2", "--stats", ls.to_str().unwrap()]);
    local(&b);
    let m = std::fs::read_to_string(&ms).unwrap();
    let l = std::fs::read_to_string(&ls).unwrap();
    assert!(m.contains("\"precision\": \"u8\""), "{m}");
    assert!(l.contains("\"precision\": \"f32\""), "{l}");
    let v: serde_json::Value = serde_json::from_str(&m).unwrap();
    for k in ["render_s", "render_cpu_s"] {
        let t: Vec<f64> = serde_json::from_value(v[k].clone()).unwrap();
        assert_eq!(t.len(), 2, "{k}: {m}");
        if k == "render_s" || kernel::cpu_clock::available() {
            assert!(t.iter().all(|&s| s > 0.0), "{k}: {m}");
        }
    }
}

/// `ivr bench composite` under mpirun: the MPI backend, u8 by default,
/// the same bytes sent as in process at the same precision (the same
/// messages travel), and a mismatched `--ranks` is an error.
#[test]
fn bench_composite_runs_under_mpirun() {
    let args = [
        "bench",
        "composite",
        "--size",
        "96,64",
        "--frames",
        "2",
        "--compositor",
        "binary-swap",
    ];
    let (code, text, _) = mpirun(6, &args, &[]);
    assert_eq!(code, Some(0), "{text}");
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("6,binary-swap,"))
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert!(rows.iter().all(|r| r.contains(",mpi,u8,")), "{text}");
    let mut a = args.to_vec();
    a.extend(["--precision", "f32"]);
    let (code, text, _) = mpirun(6, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let bytes_mpi: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("6,"))
        .map(|l| l.split(',').nth(6).unwrap())
        .collect();
    let o = common_cmd()
        .args(&a)
        .args(["--ranks", "6"])
        .output()
        .unwrap();
    let local = String::from_utf8(o.stdout).unwrap();
    let bytes_local: Vec<&str> = local
        .lines()
        .filter(|l| l.starts_with("6,"))
        .map(|l| l.split(',').nth(6).unwrap())
        .collect();
    assert_eq!(bytes_mpi, bytes_local);
    let mut b = args.to_vec();
    b.extend(["--ranks", "4"]);
    let (code, text, _) = mpirun(6, &b, &[]);
    assert_ne!(code, Some(0));
    assert!(
        text.contains("--ranks 4 does not match the 6 MPI ranks"),
        "{text}"
    );
}

/// An orbit under mpirun (#10) writes the same frames and as many stats
/// lines as in process.
#[test]
fn an_orbit_under_mpirun_equals_the_in_process_orbit() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let common = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "40,32",
        "--orbit",
        "3",
        // A background colour goes through convert and rearrange alike.
        "--background",
        "0.2,0.3,0.4",
    ];
    let (mp, ms) = (p("m%d.png"), p("m.jsonl"));
    let mut a = common.to_vec();
    a.extend(["--threads", "1", "--out", &mp, "--stats", &ms]);
    let (code, text, _) = mpirun(4, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let lp = p("l%d.png");
    let mut b = common.to_vec();
    b.extend(["--ranks", "4", "--precision", "u8", "--out", &lp]);
    local(&b);
    for f in 0..3 {
        assert_eq!(
            std::fs::read(d.path().join(format!("m{f}.png"))).unwrap(),
            std::fs::read(d.path().join(format!("l{f}.png"))).unwrap(),
            "frame {f}"
        );
    }
    // The background itself arrived (a corner sees no volume).
    let (_, _, m0) = kernel::image::read_png(&d.path().join("m0.png")).unwrap();
    assert_eq!(&m0[..3], &[51, 77, 102]);
    let lines = std::fs::read_to_string(&ms).unwrap();
    assert_eq!(lines.lines().count(), 3);
    assert!(lines.lines().all(|l| l.contains("\"backend\":\"mpi\"")));
    // A transparent background: 4 bytes a pixel through the gather, the
    // in-process RGBA bytes.
    let one = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "40,32",
        "--background",
        "transparent",
    ];
    let (mt, lt) = (p("mt.png"), p("lt.png"));
    let mut a = one.to_vec();
    a.extend(["--threads", "1", "--out", &mt]);
    let (code, text, _) = mpirun(4, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let mut b = one.to_vec();
    b.extend(["--ranks", "4", "--precision", "u8", "--out", &lt]);
    local(&b);
    let (m, l) = (std::fs::read(&mt).unwrap(), std::fs::read(&lt).unwrap());
    assert_eq!(m, l, "transparent frame");
    // Colour type 6 (RGBA) in the IHDR chunk.
    assert_eq!(m[25], 6);
}

/// `--trace` under mpirun (#10): rank 0 writes one timeline with every
/// rank's track (clocks aligned at a barrier), every stage of every frame
/// present and nested; overlap on and off give the in-process bytes.
#[test]
fn a_trace_under_mpirun_has_every_rank() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let common_args = [
        "render",
        "--dataset",
        "hipip",
        "--size",
        "40,32",
        "--orbit",
        "3",
        "--interleave",
        "1",
        "--threads",
        "1",
    ];
    for ov in ["on", "off"] {
        let (pat, tr) = (p(&format!("m{ov}%d.png")), p(&format!("{ov}.json")));
        let mut a = common_args.to_vec();
        a.extend(["--overlap", ov, "--out", &pat, "--trace", &tr]);
        let (code, text, _) = mpirun(4, &a, &[]);
        assert_eq!(code, Some(0), "{text}");
        common::check_trace(std::path::Path::new(&tr), 4, 3);
    }
    let lp = p("l%d.png");
    let mut b = common_args.to_vec();
    b.extend(["--ranks", "4", "--precision", "u8", "--out", &lp]);
    local(&b);
    for f in 0..3 {
        let l = std::fs::read(d.path().join(format!("l{f}.png"))).unwrap();
        for ov in ["on", "off"] {
            assert_eq!(
                std::fs::read(d.path().join(format!("m{ov}{f}.png"))).unwrap(),
                l,
                "frame {f}, overlap {ov}"
            );
        }
    }
}

/// `--frames` under mpirun (#10): each rank reads its share of each time
/// step; the frames equal the in-process ones.
#[test]
fn a_time_series_under_mpirun_equals_the_in_process_one() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    for t in 0..3usize {
        let f = d.path().join(format!("s{t}.raw"));
        write_raw(&f, 20);
        // The steps differ: the data shifted by 21·t voxels.
        let mut v = std::fs::read(&f).unwrap();
        v.rotate_right(t * 21);
        std::fs::write(&f, v).unwrap();
    }
    let vol = p("s%d.raw");
    let common_args = [
        "render", "--volume", &vol, "--dims", "20,20,20", "--tf", "hipip", "--size", "32,32",
        "--frames", "0..2",
    ];
    let (mp, lp) = (p("m%d.png"), p("l%d.png"));
    let mut a = common_args.to_vec();
    a.extend(["--threads", "1", "--out", &mp]);
    let (code, text, _) = mpirun(2, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let mut b = common_args.to_vec();
    b.extend(["--ranks", "2", "--precision", "u8", "--out", &lp]);
    local(&b);
    for t in 0..3 {
        assert_eq!(
            std::fs::read(d.path().join(format!("m{t}.png"))).unwrap(),
            std::fs::read(d.path().join(format!("l{t}.png"))).unwrap(),
            "step {t}"
        );
    }
    assert_ne!(
        std::fs::read(d.path().join("m0.png")).unwrap(),
        std::fs::read(d.path().join("m2.png")).unwrap()
    );
}

/// `--rebalance work` under mpirun (#14): every rank learns every rank's
/// work and moves the same planes, and each rank reads its moved box
/// from the input itself: the frames are the in-process bytes.
#[test]
fn rebalancing_under_mpirun_equals_the_in_process_run() {
    let d = tempfile::tempdir().unwrap();
    let p = |n: &str| d.path().join(n).to_str().unwrap().to_string();
    let views = p("views.txt");
    std::fs::write(&views, "0,0\n".repeat(6)).unwrap();
    let common = [
        "render",
        "--dataset",
        "shockwave",
        "--synth-size",
        "64",
        "--size",
        "48,40",
        "--ert",
        "1",
        "--views",
        &views,
        "--rebalance",
        "work",
    ];
    let (mp, ms) = (p("m%d.png"), p("m.jsonl"));
    let mut a = common.to_vec();
    a.extend(["--threads", "1", "--out", &mp, "--stats", &ms]);
    let (code, text, _) = mpirun(8, &a, &[]);
    assert_eq!(code, Some(0), "{text}");
    let lp = p("l%d.png");
    let mut b = common.to_vec();
    b.extend(["--ranks", "8", "--precision", "u8", "--out", &lp]);
    local(&b);
    for f in 0..6 {
        assert_eq!(
            std::fs::read(d.path().join(format!("m{f}.png"))).unwrap(),
            std::fs::read(d.path().join(format!("l{f}.png"))).unwrap(),
            "frame {f}"
        );
    }
    let last: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(&ms)
            .unwrap()
            .lines()
            .last()
            .unwrap(),
    )
    .unwrap();
    assert!(last["rebalances"].as_u64().unwrap() >= 1, "{last}");
}

/// `--summary` under mpirun (#14): every process reads the summary and
/// builds every table of the cost probe itself, and the image is the
/// in-process one without a summary, byte for byte; processes that read
/// different summaries (a node's copy not the others') stop with one
/// error instead of placing different planes.
#[test]
fn a_summary_under_mpirun_places_the_in_process_planes() {
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("vol.raw");
    // 260 voxels an axis: the probe's lattice takes every second one.
    write_raw(&raw, 260);
    let (raw_s, sum) = (
        raw.to_string_lossy().into_owned(),
        d.path().join("v.sum").to_string_lossy().into_owned(),
    );
    local(&[
        "summarize",
        "--volume",
        &raw_s,
        "--dims",
        "260,260,260",
        "--out",
        &sum,
    ]);
    let common = [
        "render",
        "--volume",
        &raw_s,
        "--dims",
        "260,260,260",
        "--tf",
        "ct-bone",
        "--size",
        "64,48",
        "--balance",
        "cost",
        "--precision",
        "u8",
    ];
    for n in [3usize, 4] {
        let (m, l) = (
            d.path().join(format!("m{n}.png")),
            d.path().join(format!("l{n}.png")),
        );
        let mut a: Vec<&str> = common.to_vec();
        a.extend([
            "--summary",
            &sum,
            "--threads",
            "1",
            "--out",
            m.to_str().unwrap(),
        ]);
        let (code, text, _) = mpirun(n, &a, &[]);
        assert_eq!(code, Some(0), "N={n}: {text}");
        let ns = n.to_string();
        let mut b: Vec<&str> = common.to_vec();
        b.extend(["--ranks", &ns, "--out", l.to_str().unwrap()]);
        local(&b);
        assert!(
            std::fs::read(&m).unwrap() == std::fs::read(&l).unwrap(),
            "N={n}: MPI with a summary and in-process without differ"
        );
    }
    // Process 1 reads a copy with one lattice voxel changed (and its
    // checksum made right, so that only the comparison can catch it).
    let mut other = std::fs::read(&sum).unwrap();
    let at = other.len() - 100;
    other[at] ^= 1;
    let crc = crc32fast::hash(&other[..other.len() - 4]);
    let end = other.len() - 4;
    other[end..].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(d.path().join("s1.sum"), &other).unwrap();
    std::fs::copy(&sum, d.path().join("s0.sum")).unwrap();
    let wrapper = format!(
        "exec \"$0\" \"$@\" --summary {}/s${}.sum",
        d.path().display(),
        rank_var()
    );
    let out = d.path().join("x.png");
    let o = mpirun_cmd(2)
        .args(["sh", "-c", &wrapper])
        .arg(env!("CARGO_BIN_EXE_ivr"))
        .args(common)
        .args(["--threads", "1", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{text}");
    assert!(
        text.contains("the processes read different summaries"),
        "{text}"
    );
    assert!(!text.contains("panicked"), "{text}");
    assert!(!out.exists());
}
