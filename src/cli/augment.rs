//! `sift augment`: the dataset plus its -120 and -240 degree copies, in the v1 format.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::dataset::RowSource;
use sift::formats::WriteOptions;
use sift::symmetry::Augmented;

use super::common::DatasetArgs;

/// Arguments of `sift augment`.
#[derive(Debug, Args)]
pub struct AugmentArgs {
    #[command(flatten)]
    data: DatasetArgs,
    #[command(flatten)]
    output: super::common::OutputArgs,
    /// Labels of the source; each copy inherits its episode's label in a sidecar beside the
    /// target. The sidecar beside the source is used if present.
    #[arg(long)]
    labels: Option<PathBuf>,
}

/// Runs `sift augment`.
pub fn run(args: &AugmentArgs) -> Result<ExitCode> {
    let ds = args.data.load()?;
    let labels =
        super::common::labels_for_output(&args.data, args.labels.as_deref(), &ds, &args.output)?;
    // Streams: each chunk is rotated as the writer asks for it, never the whole x3 in memory.
    let augmented = Augmented::new(&ds);
    super::common::write_v1_with_bar(
        &augmented,
        &args.output.out,
        &WriteOptions::like_source(ds.origin()),
        args.output.force,
        "augmenting",
    )?;
    if let (Some(l), Some(provenance)) = (labels, augmented.provenance()) {
        let first = ds.origin().first_episode;
        let episodes: Vec<usize> = provenance
            .iter()
            .map(|p| first + p.source_episode)
            .collect();
        let lens: Vec<usize> = provenance
            .iter()
            .map(|p| ds.episodes()[p.source_episode].len)
            .collect();
        super::common::write_labels_beside(
            &l,
            &args.output.out,
            &episodes,
            &lens,
            args.output.force,
        )?;
    }
    eprintln!(
        "wrote {}: {} episodes ({} raw x 3: raw, -120, -240), {} transitions",
        args.output.out.display(),
        3 * ds.n_episodes(),
        ds.n_episodes(),
        augmented.n_rows()
    );
    Ok(ExitCode::SUCCESS)
}
