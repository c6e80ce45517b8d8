//! `sift convert`: write any readable dataset (or a range of its episodes) in the v1 format.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::formats::WriteOptions;

use super::DatasetArgs;

/// Arguments of `sift convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// Target `.zarr` directory (v1: Zarr v2 in LMDB).
    #[arg(long)]
    out: PathBuf,
    /// Replace the target if it exists (atomically).
    #[arg(long)]
    force: bool,
    /// Labels of the source; a renumbered sidecar is written beside the target. The sidecar
    /// beside the source is used if present.
    #[arg(long)]
    labels: Option<PathBuf>,
}

/// Runs `sift convert`.
pub fn run(args: &ConvertArgs) -> Result<ExitCode> {
    let ds = args.data.load()?;
    let labels = super::labels_for(&args.data.dataset, args.labels.as_deref())?;
    if let Some(l) = &labels {
        l.for_dataset(&ds)?;
    }
    super::write_v1_with_bar(
        &ds,
        &args.out,
        &WriteOptions::like_source(ds.origin()),
        args.force,
        "writing",
    )?;
    if let Some(l) = labels {
        let first = ds.origin().first_episode;
        let episodes: Vec<usize> = (first..first + ds.n_episodes()).collect();
        let lens: Vec<usize> = ds.episodes().iter().map(|e| e.len).collect();
        super::write_labels_beside(&l, &args.out, &episodes, &lens, args.force)?;
    }
    eprintln!(
        "wrote {}: {} episodes, {} transitions",
        args.out.display(),
        ds.n_episodes(),
        ds.n_transitions()
    );
    Ok(ExitCode::SUCCESS)
}
