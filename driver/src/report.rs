//! `ivr report`: regenerates the charts and writes the study's Markdown.
use crate::cli::ReportArgs;
use crate::Result;

/// Runs `ivr report`.
pub fn run(a: &ReportArgs) -> Result<()> {
    let csv = a.dir.join("results.csv");
    let made = crate::charts::all(&csv, &a.dir)?;
    eprintln!("ivr report: {} charts -> {}", made.len(), a.dir.display());
    Ok(())
}
