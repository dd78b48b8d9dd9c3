//! `ivr tune`: a measured plan per machine (#16), as FFTW keeps wisdom.
//! The kernel's variants that change no pixel of a frame but its speed —
//! instruction set and gathers, layout (linear or bricks of 16/32/64),
//! gradients (on the fly or precomputed), rays per packet (8 or 16),
//! transparent huge pages, the transparent-cell mask, thread count — are
//! timed on a standard scene (the skull at 30,20) or on the user's own
//! (`--dataset`/`--volume`, `--tf`, `--view`)
//! on this machine, and the fastest (of a playoff, below; or the built-in
//! choice, where it is about as fast) is written to a
//! plan file under this CPU's model name. Every instruction set × layout × gradient is timed
//! (AVX-512 at 16 rays per packet, its register's width, the others at
//! the width of the CPU's built-in choice, `kernel::simd::Packet::builtin`);
//! the other packet width, huge pages, the mask and threads are then
//! tried one at a time on the
//! winner so far (a coordinate search: the full product would take 4× as
//! long for choices that, measured, barely interact), and the fastest
//! few go to a playoff ([`PLAYOFF`]) with the built-in choice, which keeps
//! the plan unless the fastest beats it by [`TIE_MARGIN`]; the cell mask
//! is tried off on the user's own scene only (its worth is the scene's,
//! not the machine's). `ivr render` reads the plan (`--plan
//! FILE`, else [`default_path`]) and takes from the entry of its own CPU
//! whatever its flags leave open, so under MPI every rank follows its own
//! node's plan even when the nodes share the file (a shared home).
//! Without an entry the built-in choice holds: `--isa best`
//! (`kernel::simd::resolve`: vendor and features), its packet width
//! (`kernel::simd::Packet::builtin`: 16 rays on AMD's AVX2 scalar loads,
//! else 8), linear layout, gradients on the fly, huge pages and the cell
//! mask on, one thread per core.
//!
//! Not tuned (said so in `ivr tune`'s output): the tile shape (a
//! compile-time constant of the tile loop).
use crate::{DriverError, Result};
use kernel::camera::{CameraSpec, Projection};
use kernel::paths::{KernelOptions, KernelPath};
use kernel::reference::RenderParams;
use kernel::simd::{Isa, Packet};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What `ivr tune` needs.
#[derive(Clone, Debug)]
pub struct TuneJob {
    /// The plan file to write (merged: other CPUs' entries are kept).
    pub out: PathBuf,
    /// Frames per variant (the median is kept).
    pub repeat: usize,
    /// Edge of the scene's image.
    pub size: u32,
    /// The user's own volume, or None for the standard scene (the skull).
    pub source: Option<crate::scene::VolumeSource>,
    /// Transfer function (None: the volume's own).
    pub tf: Option<String>,
    /// View azimuth, elevation in degrees.
    pub view: [f64; 2],
}

/// One measured variant.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Variant {
    pub isa: String,
    /// What `isa` ran here (`kernel::simd::chosen`).
    pub path: String,
    pub brick: usize,
    pub gradient: String,
    /// Rays per packet (plans written before it was tuned: 8).
    #[serde(default = "eight")]
    pub packet: usize,
    /// Transparent huge pages asked for (older plans: on).
    #[serde(default = "yes")]
    pub huge_pages: bool,
    /// The transparent-cell mask inside kept blocks (`--cells`; older
    /// plans: on, as they never turned it off).
    #[serde(default = "yes")]
    pub cells: bool,
    pub threads: usize,
    /// Median frame seconds.
    pub frame_s: f64,
    /// Cost per evaluated sample per core, in cycles at the clock
    /// /proc/cpuinfo reports (0 where it reports none).
    pub cycles_per_sample: f64,
}

/// The plan of one CPU model: the winner and every variant measured.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PlanEntry {
    pub cpu: String,
    pub vendor: String,
    pub cores: usize,
    pub mhz: f64,
    /// The scene it was measured on (the standard one, or the user's).
    pub scene: String,
    pub ivr_version: String,
    pub best: Variant,
    pub variants: Vec<Variant>,
    /// The [`PLAYOFF`] fastest of `variants` and the built-in choice
    /// timed again in turn, each with the median of its
    /// [`PLAYOFF_ROUNDS`] rounds: `best` is the fastest of these, or the
    /// built-in choice where [`keeps_builtin`] (plans written before the
    /// playoff: none).
    #[serde(default)]
    pub playoff: Vec<Variant>,
}

/// Variants of the first pass that go to the playoff.
pub const PLAYOFF: usize = 4;
/// Rounds of the playoff. One pass times each variant once: on a VM
/// whose frames vary 5–45 % from run to run, variants within a few
/// percent of each other come out in any order (the AMD EPYC's tune
/// picked bricks of 32 with hardware gathers one run and bricks of 16
/// with scalar loads the next, 0.0456 and 0.0482 s); timed in turn, the
/// drift of the host falls on all of them alike.
pub const PLAYOFF_ROUNDS: usize = 5;

/// How much faster than the built-in choice (what `ivr render` runs
/// without a plan) the playoff's fastest must be for the plan to take it.
/// A choice worth less on the tuned scene is as likely to cost as much
/// on the next: on one AMD EPYC (family 25 model 1), `--packet 16`
/// against 8 in one 7-round run of `scripts/compare_variants.py` was
/// 1.011, 0.937 and 1.092 of the frame on the skull, hipip and the
/// shockwave, and bricks of 16 against linear 0.876, 0.993 and 1.077.
pub const TIE_MARGIN: f64 = 0.05;

/// Whether a plan keeps the built-in choice, whose playoff median was
/// `builtin_s`, over the playoff's fastest at `fastest_s`: unless the
/// fastest is faster by [`TIE_MARGIN`] or more.
pub fn keeps_builtin(fastest_s: f64, builtin_s: f64) -> bool {
    fastest_s > builtin_s * (1.0 - TIE_MARGIN)
}

/// A plan file: one entry per CPU model.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Plan {
    pub format: String,
    pub entries: Vec<PlanEntry>,
}

fn eight() -> usize {
    8
}

fn yes() -> bool {
    true
}

/// The format tag of plan files.
pub const FORMAT: &str = "ivr-plan-1";

/// Where `ivr render` looks for a plan without `--plan`: `$IVR_PLAN`, else
/// `$XDG_CONFIG_HOME/ivr/plan.json`, else `~/.config/ivr/plan.json`.
pub fn default_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("IVR_PLAN") {
        return Some(PathBuf::from(p));
    }
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("ivr").join("plan.json"))
}

/// Reads a plan file.
pub fn read(path: &Path) -> Result<Plan> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| DriverError::Usage(format!("plan {}: {e}", path.display())))?;
    let plan: Plan = serde_json::from_str(&text).map_err(|e| {
        DriverError::Usage(format!("plan {}: not an ivr plan: {e}", path.display()))
    })?;
    if plan.format != FORMAT {
        return Err(DriverError::Usage(format!(
            "plan {}: format '{}', this ivr reads '{FORMAT}' (run ivr tune again)",
            path.display(),
            plan.format
        )));
    }
    Ok(plan)
}

/// This CPU's entry of the plan `--plan` names (an error if it cannot be
/// read), or of the default plan (None if there is none or it has no
/// entry for this CPU).
pub fn for_this_cpu(explicit: Option<&Path>) -> Result<Option<(PathBuf, Variant)>> {
    let path = match explicit {
        Some(p) => p.to_path_buf(),
        None => match default_path() {
            Some(p) if p.exists() => p,
            _ => return Ok(None),
        },
    };
    let plan = read(&path)?;
    let cpu = crate::cpu_model();
    let Some(e) = plan.entries.into_iter().find(|e| e.cpu == cpu) else {
        if explicit.is_some() {
            eprintln!(
                "ivr: plan {} has no entry for this CPU ({cpu}); using the built-in choice",
                path.display()
            );
        }
        return Ok(None);
    };
    // A plan from a machine that had AVX2 must not break one without it
    // (same model name, different virtualisation): fall back quietly.
    let mut v = e.best;
    let isa = Isa::parse(&v.isa).unwrap_or(Isa::Best);
    if kernel::simd::resolve(isa).is_err() {
        v.isa = Isa::Best.name().into();
    }
    Ok(Some((path, v)))
}

/// The clock /proc/cpuinfo reports, MHz (0 if none).
fn mhz() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/cpuinfo") else {
        return 0.0;
    };
    let v: Vec<f64> = s
        .lines()
        .filter(|l| l.starts_with("cpu MHz"))
        .filter_map(|l| l.split(':').nth(1)?.trim().parse().ok())
        .collect();
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Runs `ivr tune`.
pub fn run(job: &TuneJob) -> Result<()> {
    if !(1..=50).contains(&job.repeat) {
        return Err(DriverError::Usage(
            "--repeat must be between 1 and 50".into(),
        ));
    }
    if !(64..=4096).contains(&job.size) {
        return Err(DriverError::Usage(
            "--size must be between 64 and 4096".into(),
        ));
    }
    if let Some(dir) = job.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| DriverError::Usage(format!("--out {}: {e}", job.out.display())))?;
    }
    // An existing plan must be readable before anything is measured: its
    // other CPUs' entries are kept.
    let mut plan = if job.out.exists() {
        read(&job.out)?
    } else {
        Plan {
            format: FORMAT.into(),
            entries: vec![],
        }
    };
    // The standard scene is the skull at 30,20; the user's own scene is
    // loaded as `ivr render` loads a whole volume.
    let (vol, units) = match &job.source {
        Some(src) => crate::scene::load_volume_in_units(src)?,
        None => (kernel::datasets::load("skull", None)?, None),
    };
    let tf = crate::scene::load_tf(job.tf.as_deref(), &vol.name, units)?;
    let eight_bit = vol.voxel == kernel::volume::Voxel::U8;
    let spec = CameraSpec {
        az_deg: job.view[0],
        el_deg: job.view[1],
        projection: Projection::Ortho,
        width: job.size,
        height: job.size,
        zoom: 1.0,
        // A built-in dataset's own up, as `ivr render` takes it.
        up: match &job.source {
            Some(crate::scene::VolumeSource::Dataset { name, .. }) => {
                kernel::datasets::default_up(name)
            }
            _ => kernel::camera::DEFAULT_UP,
        },
        roll_deg: 0.0,
        focal: None,
        position: None,
    };
    let params = RenderParams {
        step: 0.5,
        shading: true,
        ert: 0.99,
        ..RenderParams::default()
    };
    let scene = format!(
        "{} {}x{}x{} at {}², tf {}, view {},{}, step 0.5, shading on, ert 0.99",
        vol.name,
        vol.dims[0],
        vol.dims[1],
        vol.dims[2],
        job.size,
        crate::scene::tf_name(job.tf.as_deref(), &vol.name),
        job.view[0],
        job.view[1]
    );
    let cores = crate::cores();
    let mhz = mhz();
    let t0 = std::time::Instant::now();
    // A variant's options: every one of them is skipping on, SIMD.
    let options = |v: &Variant| KernelOptions {
        path: KernelPath::Simd,
        skip: true,
        cells: v.cells,
        brick: v.brick,
        isa: Isa::parse(&v.isa).unwrap_or(Isa::Best),
        precomputed_gradients: v.gradient == "precomputed",
        packet: Packet::parse(&v.packet.to_string()).unwrap_or_default(),
        huge_pages: v.huge_pages,
    };
    // Times the variant `v` names (its figures are filled in).
    let measure = |mut v: Variant| -> Result<Variant> {
        let pool = crate::pool(Some(v.threads))?;
        let k = options(&v);
        // The lattice render_volume builds is made after this.
        k.apply();
        let f = crate::frame::raycast::render_volume(
            &vol, &tf, spec, params, &k, true, job.repeat, &pool,
        )?;
        let mut s = f.seconds.clone();
        s.sort_by(f64::total_cmp);
        let med = s[s.len() / 2];
        v.path = kernel::simd::chosen(k.isa).into();
        v.frame_s = med;
        v.cycles_per_sample = med * v.threads as f64 * mhz * 1e6 / f.counts.evaluated.max(1) as f64;
        Ok(v)
    };
    let variant = |isa: Isa, brick: usize, pre: bool| Variant {
        isa: isa.name().into(),
        path: String::new(),
        brick,
        gradient: if pre { "precomputed" } else { "on-the-fly" }.into(),
        // AVX-512 at its register's width (16 rays), the others at the
        // width this CPU's built-in choice has (`Packet::builtin` of
        // `--isa best`: the built-in choice is among them, and the other
        // instruction sets and layouts are timed at its width); the other
        // width is tried on the winner below.
        packet: if matches!(isa, Isa::Avx512Gathers | Isa::Avx512Loads) {
            16
        } else {
            Packet::builtin(Isa::Best).lanes()
        },
        huge_pages: true,
        cells: true,
        threads: cores,
        frame_s: 0.0,
        cycles_per_sample: 0.0,
    };
    eprintln!(
        "ivr tune: {} ({}, {cores} cores, {mhz:.0} MHz) on {scene}",
        crate::cpu_model(),
        kernel::isa::vendor()
    );
    println!("isa,path,brick,gradient,packet,huge pages,cells,threads,frame s,cycles per evaluated sample per core");
    let on_off = |b: bool| if b { "on" } else { "off" };
    let show = |v: &Variant| {
        println!(
            "{},{},{},{},{},{},{},{},{:.4},{:.1}",
            v.isa,
            v.path,
            v.brick,
            v.gradient,
            v.packet,
            on_off(v.huge_pages),
            on_off(v.cells),
            v.threads,
            v.frame_s,
            v.cycles_per_sample
        )
    };
    let mut variants = Vec::new();
    for isa in [
        Isa::Portable,
        Isa::Avx2Gathers,
        Isa::Avx2Loads,
        Isa::Avx512Gathers,
        Isa::Avx512Loads,
    ] {
        if kernel::simd::resolve(isa).is_err() {
            continue;
        }
        for brick in [0, 16, 32, 64] {
            // Precomputed gradients hold 8-bit samples only.
            for pre in [false, true]
                .into_iter()
                .take(if eight_bit { 2 } else { 1 })
            {
                let v = measure(variant(isa, brick, pre))?;
                show(&v);
                variants.push(v);
            }
        }
    }
    let pick = |vs: &[Variant]| {
        vs.iter()
            .min_by(|a, b| a.frame_s.total_cmp(&b.frame_s))
            .cloned()
            .expect("the portable path is always measured")
    };
    let mut best = pick(&variants);
    // What `ivr render` runs without a plan (measured in the pass above).
    let builtin = variant(kernel::simd::resolve(Isa::Best)?, 0, false);
    // Then one choice at a time on the winner so far: the other packet
    // width, huge pages off, the cell mask off (on the user's own scene
    // only, below), and every thread count below the cores (a VM's
    // "cores" may be hyperthreads that do not pay).
    let tries: [fn(&mut Variant); 3] = [
        |v| v.packet = if v.packet == 16 { 8 } else { 16 },
        |v| v.huge_pages = false,
        |v| v.cells = false,
    ];
    for change in tries {
        let mut v = best.clone();
        change(&mut v);
        // Precomputed gradients and 16-bit samples have no mask: off is
        // the same variant. What the mask saves depends on the scene (the
        // share of transparent cells in kept blocks), not on the machine,
        // so a plan of the standard scene, which every scene follows,
        // keeps it on: one whose skull at 512² ran 6 % faster without it
        // (hardware gathers, bricks of 16, mask off) rendered hipip 512²
        // in 1.53 of the built-in choice's time and in 1.12 with the mask
        // on, the shockwave in 1.20 and 1.00 (AMD EPYC, family 25 model
        // 1, 7 rounds in turn).
        if v.cells != best.cells
            && (v.gradient == "precomputed" || !eight_bit || job.source.is_none())
        {
            continue;
        }
        let v = measure(v)?;
        show(&v);
        variants.push(v);
        best = pick(&variants);
    }
    // What a variant is, apart from its figures.
    let key = |v: &Variant| {
        (
            v.isa.clone(),
            v.brick,
            v.gradient.clone(),
            v.packet,
            v.huge_pages,
            v.cells,
            v.threads,
        )
    };
    // The first pass timed AVX-512 at 16 rays and AVX2 at the built-in
    // width: where AVX-512 won, its AVX2 counterpart at 16 rays too,
    // unless that very variant was timed already (the built-in width is
    // 16 on AMD).
    let counterpart = match best.isa.as_str() {
        "avx512-gathers" => Some(Isa::Avx2Gathers),
        "avx512-loads" => Some(Isa::Avx2Loads),
        _ => None,
    };
    if let Some(isa) = counterpart {
        let v = Variant {
            isa: isa.name().into(),
            packet: 16,
            ..best.clone()
        };
        if !variants.iter().any(|m| key(m) == key(&v)) {
            let v = measure(v)?;
            show(&v);
            variants.push(v);
            best = pick(&variants);
        }
    }
    for t in 1..cores {
        let v = measure(Variant {
            threads: t,
            ..best.clone()
        })?;
        show(&v);
        variants.push(v);
    }
    // -- the playoff: the fastest distinct variants again, in turn.
    let mut ranked = variants.clone();
    ranked.sort_by(|a, b| a.frame_s.total_cmp(&b.frame_s));
    let mut playoff: Vec<Variant> = Vec::new();
    for v in &ranked {
        if playoff.len() < PLAYOFF && !playoff.iter().any(|p| key(p) == key(v)) {
            playoff.push(v.clone());
        }
    }
    // The built-in choice too, which the fastest must beat by TIE_MARGIN.
    if !playoff.iter().any(|p| key(p) == key(&builtin)) {
        if let Some(v) = ranked.iter().find(|v| key(v) == key(&builtin)) {
            playoff.push(v.clone());
        }
    }
    let mut rounds = vec![Vec::with_capacity(PLAYOFF_ROUNDS); playoff.len()];
    for _ in 0..PLAYOFF_ROUNDS {
        for (i, v) in playoff.iter().enumerate() {
            rounds[i].push(measure(v.clone())?);
        }
    }
    println!(
        "# playoff: the {} fastest and the built-in choice again, in turn, median of {PLAYOFF_ROUNDS} rounds",
        playoff.len()
    );
    for (v, mut r) in playoff.iter_mut().zip(rounds) {
        r.sort_by(|a, b| a.frame_s.total_cmp(&b.frame_s));
        *v = r[r.len() / 2].clone();
        show(v);
    }
    best = pick(&playoff);
    if let Some(b) = playoff.iter().find(|v| key(v) == key(&builtin)) {
        if key(&best) != key(b) && keeps_builtin(best.frame_s, b.frame_s) {
            eprintln!(
                "ivr tune: the fastest ({:.4} s) is within {:.0} % of the built-in choice ({:.4} s): the plan keeps the built-in choice",
                best.frame_s,
                TIE_MARGIN * 100.0,
                b.frame_s
            );
            best = b.clone();
        }
    }
    eprintln!(
        "ivr tune: best {} (--isa {}), brick {}, gradients {}, packet {}, huge pages {}, cells {}, {} threads: {:.4} s, {:.1} cycles per evaluated sample per core; {:.1} s of measuring. Not tuned: the tile shape (compile-time)",
        best.path,
        best.isa,
        best.brick,
        best.gradient,
        best.packet,
        on_off(best.huge_pages),
        on_off(best.cells),
        best.threads,
        best.frame_s,
        best.cycles_per_sample,
        t0.elapsed().as_secs_f64()
    );
    // The process default again (the last variant may have turned it off).
    kernel::huge::set(true);
    let cpu = crate::cpu_model();
    plan.entries.retain(|e| e.cpu != cpu);
    plan.entries.push(PlanEntry {
        cpu,
        vendor: kernel::isa::vendor().into(),
        cores,
        mhz,
        scene,
        ivr_version: env!("CARGO_PKG_VERSION").into(),
        best,
        variants,
        playoff,
    });
    crate::output::write_json(&job.out, &plan)?;
    eprintln!("ivr tune: plan -> {}", job.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{keeps_builtin, TIE_MARGIN};

    /// The built-in choice stays unless beaten by the margin: at 5 % or
    /// more faster the fastest is taken, just under it the built-in
    /// choice, and of course when the built-in choice is the faster.
    #[test]
    fn the_builtin_choice_keeps_the_plan_within_the_margin() {
        let b = 0.100;
        assert!(!keeps_builtin(b * (1.0 - TIE_MARGIN) - 1e-9, b));
        assert!(!keeps_builtin(0.080, b));
        assert!(keeps_builtin(b * (1.0 - TIE_MARGIN) + 1e-9, b));
        assert!(keeps_builtin(0.099, b));
        assert!(keeps_builtin(0.120, b));
    }
}
