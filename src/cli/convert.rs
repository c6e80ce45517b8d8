//! `sift convert`: write any readable dataset (or a range of its episodes) in the v1 format.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::formats::WriteOptions;

use super::common::DatasetArgs;

/// Arguments of `sift convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    #[command(flatten)]
    data: DatasetArgs,
    #[command(flatten)]
    output: super::common::OutputArgs,
    /// Labels of the source; a renumbered sidecar is written beside the target. The sidecar
    /// beside the source is used if present.
    #[arg(long)]
    labels: Option<PathBuf>,
}

/// Runs `sift convert`.
pub fn run(args: &ConvertArgs) -> Result<ExitCode> {
    let ds = args.data.load()?;
    let labels =
        super::common::labels_for_output(&args.data, args.labels.as_deref(), &ds, &args.output)?;
    super::common::write_v1_with_bar(
        &ds,
        &args.output.out,
        &WriteOptions::like_source(ds.origin()),
        args.output.force,
        "writing",
    )?;
    if let Some(l) = labels {
        let first = ds.origin().first_episode;
        let episodes: Vec<usize> = (first..first + ds.n_episodes()).collect();
        let lens: Vec<usize> = ds.episodes().iter().map(|e| e.len).collect();
        super::common::write_labels_beside(
            &l,
            &args.output.out,
            &episodes,
            &lens,
            args.output.force,
        )?;
    }
    eprintln!(
        "wrote {}: {} episodes, {} transitions",
        args.output.out.display(),
        ds.n_episodes(),
        ds.n_transitions()
    );
    Ok(ExitCode::SUCCESS)
}
