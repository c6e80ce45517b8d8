//! `sift validate`: every self-check, with a non-zero exit naming each failure.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::dataset::checks::{Severity, run_checks};

use super::common::DatasetArgs;

/// Arguments of `sift validate`.
#[derive(Debug, Args)]
pub struct ValidateArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// Also check this labels file against the dataset (the sidecar is used if present).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `sift validate`.
pub fn run(args: &ValidateArgs) -> Result<ExitCode> {
    // Checks see the data as stored: the clip would hide out-of-range corruption.
    let ds = args.data.load_clipped(false)?;
    if let Some(labels) = super::common::labels_for(&args.data.dataset, args.labels.as_deref())? {
        labels.for_dataset(&ds)?;
    }
    let report = run_checks(&ds);
    if args.json {
        outln!("{}", serde_json::to_string(&report)?);
    } else {
        outln!(
            "{}: {} {} ({} episodes, {} transitions)",
            ds.origin().path.display(),
            ds.layout().name(),
            ds.origin().format,
            ds.n_episodes(),
            ds.n_transitions()
        );
        for c in &report.checks {
            let status = match (c.passed(), c.severity) {
                (true, _) => "ok  ",
                (false, Severity::Error) => "FAIL",
                (false, Severity::Info) => "note",
            };
            let detail = match c.first_row {
                Some(row) => format!(
                    " — {} of {} rows, first at row {}",
                    c.violations,
                    c.checked,
                    ds.origin().first_row + row
                ),
                None => String::new(),
            };
            outln!("  {status} {:<20} {}{detail}", c.name, c.description);
        }
    }
    let failures: Vec<&str> = report.failures().map(|c| c.name).collect();
    if failures.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "error: {}: failed checks: {}",
            ds.origin().path.display(),
            failures.join(", ")
        );
        Ok(ExitCode::FAILURE)
    }
}
