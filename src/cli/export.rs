//! `sift export`: the selected episodes of a result (optionally x3 augmented) as a v1 dataset
//! or a D4RL-style `.npz`, atomically; the headless twin of the app's export.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::export::{ExportFormat, ExportRequest};
use sift::workspace::{OpenRequest, ResultChoice, ReviewChoice, Workspace};

use super::common::{DatasetArgs, FormatArg};

/// Arguments of `sift export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// The filter result or a minimal selection `{"version": 1, "episodes": [{"index", "selected"}]}`.
    #[arg(long)]
    result: PathBuf,
    #[command(flatten)]
    output: super::common::OutputArgs,
    /// Also write each episode's -120 and -240 degree copies (x3 the data).
    #[arg(long)]
    augment: bool,
    /// Output format (default: from the extension of --out, else zarr).
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Labels of the source, written for the exported episodes beside the target (the sidecar
    /// beside the source is used if present).
    #[arg(long)]
    labels: Option<PathBuf>,
}

/// Runs `sift export`.
pub fn run(args: &ExportArgs) -> Result<ExitCode> {
    let request = OpenRequest {
        dataset: args.data.dataset.clone(),
        read: args.data.read_options(),
        labels: args.labels.clone(),
        result: ResultChoice::File(args.result.clone()),
        // The result's selection already holds the review's labels.
        review: ReviewChoice::Without,
    };
    let ws = Workspace::open(&request, &|_| {})?;
    for w in &ws.warnings {
        eprintln!("warning: {w}");
    }
    let wrote_labels = ws.labels.is_some();
    let format = args.format.map_or_else(
        || ExportFormat::for_path(&args.output.out),
        FormatArg::format,
    );
    let episodes = ws
        .file_selection
        .as_deref()
        .map(sift::selection::episodes_of)
        .unwrap_or_default();
    let request = ExportRequest {
        episodes,
        augment: args.augment,
        format,
        overwrite: super::common::overwrite(args.output.force),
        labels: ws.labels.clone(),
    };
    let bar = super::common::progress_bar("exporting");
    let summary = sift::export::export(&ws.ds, &request, &args.output.out, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        Ok(())
    })?;
    bar.finish_and_clear();
    if wrote_labels {
        eprintln!(
            "wrote {}",
            sift::formats::labels_sidecar(&args.output.out).display()
        );
    }
    eprintln!(
        "wrote {} ({}): {} episodes{}, {} transitions",
        args.output.out.display(),
        format.name(),
        summary.episodes,
        if args.augment {
            format!(
                " ({} selected x 3: raw, -120, -240)",
                request.episodes.len()
            )
        } else {
            String::new()
        },
        summary.transitions
    );
    Ok(ExitCode::SUCCESS)
}
