//! `sift export`: the selected episodes of a result (optionally x3 augmented) as a v1 dataset
//! or a D4RL-style `.npz`, atomically; the headless twin of the app's export.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, ValueEnum};

use sift::export::{ExportFormat, ExportRequest};

use super::DatasetArgs;

/// Output formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FormatArg {
    /// The official v1 format (Zarr v2 in LMDB).
    Zarr,
    /// NumPy `.npz` with D4RL keys plus `episode_ends`.
    Npz,
    /// MCAP: Foxglove transforms and scene plus every transition (readable by Sift again).
    Mcap,
}

impl FormatArg {
    /// The library's format.
    pub fn format(self) -> ExportFormat {
        match self {
            FormatArg::Zarr => ExportFormat::V1,
            FormatArg::Npz => ExportFormat::Npz,
            FormatArg::Mcap => ExportFormat::Mcap,
        }
    }
}

/// Arguments of `sift export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// The filter result or a minimal selection `{"version": 1, "episodes": [{"index", "selected"}]}`.
    #[arg(long)]
    result: PathBuf,
    #[command(flatten)]
    output: super::OutputArgs,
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
    let ds = args.data.load()?;
    let loaded = sift::formats::result::read_result(&args.result, &ds)?;
    for w in &loaded.warnings {
        eprintln!("warning: {w}");
    }
    let labels = super::labels_for(&args.data.dataset, args.labels.as_deref())?;
    if let Some(l) = &labels {
        l.for_dataset(&ds)?;
    }
    let wrote_labels = labels.is_some();
    let format = args.format.map_or_else(
        || ExportFormat::for_path(&args.output.out),
        FormatArg::format,
    );
    let episodes: Vec<usize> = (0..ds.n_episodes())
        .filter(|&i| loaded.selected[i])
        .collect();
    let request = ExportRequest {
        episodes,
        augment: args.augment,
        format,
        overwrite: super::overwrite(args.output.force),
        labels,
    };
    let bar = super::bench::progress_bar("exporting");
    let summary = sift::export::export(&ds, &request, &args.output.out, &|done, total| {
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
