//! `sift rerun`: episodes (and their rotated copies) to the Rerun viewer or an `.rrd` file.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use sift::export::rerun::{RerunRequest, RerunSink, log_episodes};
use sift::formats::{self, ReadOptions};

/// Arguments of `sift rerun`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("sink").required(true).args(["save", "spawn"])))]
pub struct RerunArgs {
    /// The dataset.
    dataset: PathBuf,
    /// Episodes to log (file indices), as a comma-separated list.
    #[arg(long, value_delimiter = ',', required = true)]
    episodes: Vec<usize>,
    /// Also log each episode's -120 and -240 degree copies.
    #[arg(long)]
    rotations: bool,
    /// A filter result: its per-step p(expert) is logged as a scalar.
    #[arg(long)]
    result: Option<PathBuf>,
    /// Use this observation layout instead of detecting it.
    #[arg(long, value_enum)]
    layout: Option<super::common::LayoutArg>,
    /// Write an `.rrd` file (atomically).
    #[arg(long)]
    save: Option<PathBuf>,
    /// Spawn the viewer (`rerun` on PATH: `pip install rerun-sdk==0.36.3`).
    #[arg(long)]
    spawn: bool,
    /// Replace the `.rrd` if it exists.
    #[arg(long)]
    force: bool,
}

/// Runs `sift rerun`.
pub fn run(args: &RerunArgs) -> Result<ExitCode> {
    let ds = formats::read(
        &args.dataset,
        &ReadOptions {
            layout: args.layout.map(super::common::LayoutArg::kind),
            ..ReadOptions::default()
        },
    )?;
    let steps = match &args.result {
        Some(r) => {
            let loaded = formats::result::read_result(r, &ds)?;
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            if loaded.step_probabilities.is_none() {
                eprintln!(
                    "warning: {} has no per-step sidecar; p_expert is not logged",
                    r.display()
                );
            }
            loaded.step_probabilities
        }
        None => None,
    };
    let sink = match &args.save {
        Some(path) => RerunSink::Save(path.clone(), super::common::overwrite(args.force)),
        None => RerunSink::Spawn,
    };
    let request = RerunRequest {
        episodes: args.episodes.clone(),
        rotations: args.rotations,
    };
    log_episodes(&ds, &request, steps.as_deref(), &sink)?;
    match &args.save {
        Some(path) => eprintln!(
            "wrote {}: {} episodes{}; open it with `rerun {}`",
            path.display(),
            args.episodes.len(),
            if args.rotations { " x 3 copies" } else { "" },
            path.display()
        ),
        None => eprintln!("sent {} episodes to the Rerun viewer", args.episodes.len()),
    }
    Ok(ExitCode::SUCCESS)
}
