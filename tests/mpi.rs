//! The MPI backend under a real `mpirun` (feature `mpi`; `.ci/run`
//! installs OpenMPI). Each test launches the `ivr` binary and checks its
//! output against the in-process backend.
#![cfg(feature = "mpi")]
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn mpirun(n: usize, args: &[&str], env: &[(&str, &str)]) -> (Option<i32>, String, Duration) {
    let mut c = Command::new("mpirun");
    c.args([
        "--oversubscribe",
        "-np",
        &n.to_string(),
        env!("CARGO_BIN_EXE_ivr"),
    ])
    .args(args)
    .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
    .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    .stdin(Stdio::null())
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    let t = Instant::now();
    let mut child = c.spawn().expect("mpirun not found: install openmpi-bin");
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
    let o = Command::new(env!("CARGO_BIN_EXE_ivr"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn mpi_and_in_process_give_identical_bytes() {
    let d = tempfile::tempdir().unwrap();
    for (n, i) in [
        (2usize, 0u32),
        (2, 1),
        (4, 0),
        (4, 1),
        (4, 2),
        (8, 0),
        (8, 2),
        (8, 3),
    ] {
        let (m, l) = (
            d.path().join(format!("m{n}{i}.png")),
            d.path().join(format!("l{n}{i}.png")),
        );
        let common = [
            "render",
            "--dataset",
            "hipip",
            "--size",
            "64,48",
            "--view",
            "35,25",
            "--interleave",
        ];
        let is = i.to_string();
        let ns = n.to_string();
        let mut a: Vec<&str> = common.to_vec();
        a.extend([is.as_str(), "--threads", "1", "--out", m.to_str().unwrap()]);
        let (code, text, _) = mpirun(n, &a, &[]);
        assert_eq!(code, Some(0), "mpirun N={n} i={i}: {text}");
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
            "N={n} i={i}: MPI and in-process PNGs differ"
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
        let mut c = Command::new(env!("CARGO_BIN_EXE_ivr"));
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
            c.args(["--mpi-launcher", "mpirun -np {n} --oversubscribe"]);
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
