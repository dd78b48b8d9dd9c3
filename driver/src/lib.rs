//! The `ivr` command line. Every failure becomes one message naming the
//! file, parameter or rank that is wrong, and exit code 2; nothing panics on
//! user input, and no output file is left half-written.
//!
//! Layout, top down: [`cli`] parses and builds plain jobs; [`render`],
//! [`prepare`], [`compare`] and [`study`] run them; [`frame`] is the
//! on-line stage of one frame (load, render, composite, convert, gather,
//! rearrange), [`prepare`] the off-line one; [`scene`] and [`stats`] are
//! the plain data both share.
pub mod bench;
pub mod cli;
pub mod compare;
pub mod frame;
pub mod output;
pub mod prepare;
pub mod render;
pub mod scene;
pub mod stats;
pub mod study;
pub mod tune;

use std::ffi::OsString;

/// Exit code for every user-facing error.
pub const EXIT_USAGE: i32 = 2;
/// Exit code of a run stopped by Ctrl-C (128 + SIGINT, as shells report).
pub const EXIT_INTERRUPTED: i32 = 130;

/// Driver errors: the kernel's, the communicator's, and the driver's own.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    #[error(transparent)]
    Kernel(#[from] kernel::KernelError),
    #[error(transparent)]
    Comm(#[from] comm::CommError),
    #[error("{0}")]
    Usage(String),
    /// Stopped by Ctrl-C between two frames; what was written is whole.
    #[error("{0}")]
    Interrupted(String),
}

/// Result with [`DriverError`].
pub type Result<T> = std::result::Result<T, DriverError>;

/// Writes text to stdout. A closed pipe (`ivr compare ... | head`) ends
/// the output quietly instead of panicking, as Unix tools do.
pub fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(DriverError::Usage(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}

/// Logical cores of this machine.
pub fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// This machine's CPU model ("model name" of /proc/cpuinfo), or "unknown":
/// every figure is reported with the CPU it was measured on.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Peak resident set of this process (VmHWM of /proc/self/status), bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = l.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Builds a rayon pool with the requested thread count (default: all
/// cores).
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let n = threads.unwrap_or_else(cores);
    if n == 0 || n > 1024 {
        return Err(DriverError::Usage(format!(
            "--threads {n} must be between 1 and 1024"
        )));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| DriverError::Usage(format!("cannot start {n} threads: {e}")))
}

/// Parses the arguments, runs the command, returns the process exit code.
/// A clap usage error as the one line every other error is: its message
/// lines joined (the required arguments it lists included), without the
/// "error: " prefix, the usage block and the tips, ending in where to look.
fn one_line(rendered: &str) -> String {
    let msg: Vec<&str> = rendered
        .lines()
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
        .collect();
    let msg = msg.join(" ");
    let msg = msg.strip_prefix("error: ").unwrap_or(&msg);
    format!("{msg} (see --help)")
}

pub fn main_with_args<I: IntoIterator<Item = OsString>>(args: I) -> i32 {
    use clap::Parser;
    let cli = match cli::Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // --help and --version: clap's text on stdout, exit 0.
            let _ = e.print();
            return 0;
        }
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            // `ivr` alone: the help, on stderr, as a usage error.
            let _ = e.print();
            return EXIT_USAGE;
        }
        Err(e) => {
            eprintln!("ivr: error: {}", one_line(&e.render().to_string()));
            return EXIT_USAGE;
        }
    };
    match cli::run(cli) {
        Ok(()) => 0,
        Err(DriverError::Interrupted(m)) => {
            eprintln!("ivr: interrupted: {m}");
            EXIT_INTERRUPTED
        }
        Err(e) => {
            eprintln!("ivr: error: {e}");
            EXIT_USAGE
        }
    }
}
