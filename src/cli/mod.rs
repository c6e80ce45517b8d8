//! Command-line front end: one file per subcommand, each a thin layer over the library.
#![allow(clippy::print_stdout, clippy::print_stderr)]

/// `println!` that returns an error instead of panicking when stdout is closed (`sift ... | head`).
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?;
    }};
}

mod act;
mod augment;
mod bench;
mod common;
mod convert;
mod corrupt;
mod export;
mod figure;
mod filter;
mod inspect;
#[cfg(feature = "rerun")]
mod rerun;
mod review_bench;
mod train_bc;
mod validate;
#[cfg(feature = "app")]
mod view;

use std::process::ExitCode;

#[cfg(not(feature = "app"))]
use anyhow::bail;
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

/// Find the expert inside mixed-quality offline TriFinger datasets.
#[derive(Debug, Parser)]
#[command(name = "sift", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Summarise a dataset: task, layout, sizes, per-episode returns and success.
    Inspect(inspect::InspectArgs),
    /// Run every self-check on a dataset; exits non-zero naming each failure.
    Validate(validate::ValidateArgs),
    /// Write (a range of episodes of) any dataset in the v1 format, atomically.
    Convert(convert::ConvertArgs),
    /// Score every episode with the semi-supervised expert classifier; writes RESULT.json.
    Filter(filter::FilterArgs),
    /// Behavioural cloning on a selection: augmented pretraining, raw fine-tuning; writes a policy.
    TrainBc(train_bc::TrainBcArgs),
    /// Run a policy: observations on stdin (raw f32 rows or JSON lines), actions on stdout.
    Act(act::ActArgs),
    /// Write the selected episodes of a result (optionally x3 augmented) as v1, .npz or MCAP.
    Export(export::ExportArgs),
    /// Write the dataset followed by its -120 and -240 degree rotated copies (v1 format).
    Augment(augment::AugmentArgs),
    /// Figures for the documents, generated from data.
    #[command(subcommand)]
    Figure(figure::FigureCommand),
    /// Open the desktop app on a dataset (default: the built-in sample).
    #[cfg(feature = "app")]
    View(view::ViewArgs),
    /// Log episodes (and their rotated copies) to the Rerun viewer or an .rrd file.
    #[cfg(feature = "rerun")]
    Rerun(rerun::RerunArgs),
    /// Benchmarks and campaigns: tiling, loads, the MLP engine, export, corruption.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// The flag that helps with an error of the library, which speaks in its own words: the
/// command line adds how to say it here.
pub fn hint(error: &anyhow::Error) -> Option<&'static str> {
    use sift::SiftError;
    let e = error.chain().find_map(|e| e.downcast_ref::<SiftError>())?;
    Some(match e {
        SiftError::Exists { .. } => "pass --force to replace it",
        SiftError::OutOfMemory { .. } => "load a part with --episodes START..END",
        SiftError::Layout { .. } => "name it with --layout v1|rrc22",
        SiftError::Review { .. } => {
            "fix the review file (sift filter --no-review ignores the one beside the dataset)"
        }
        SiftError::FilterSetting { setting, .. } => match *setting {
            "statistic" | "threshold" => "pass --theta X or --adaptive",
            "seed_rule" => {
                "set with --seed-top or --seed-reward-rule, or label experts with --review FILE"
            }
            "max_growth" => "set with --max-growth",
            "negatives" => "set with --negatives or --real-negatives",
            _ => return None,
        },
        _ => return None,
    })
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Some(Command::Inspect(args)) => inspect::run(&args),
        Some(Command::Validate(args)) => validate::run(&args),
        Some(Command::Convert(args)) => convert::run(&args),
        Some(Command::Augment(args)) => augment::run(&args),
        Some(Command::Export(args)) => export::run(&args),
        Some(Command::Filter(args)) => filter::run(&args),
        Some(Command::TrainBc(args)) => train_bc::run(&args),
        Some(Command::Act(args)) => act::run(&args),
        Some(Command::Bench(cmd)) => bench::run(&cmd),
        Some(Command::Figure(cmd)) => figure::run(&cmd),
        #[cfg(feature = "app")]
        Some(Command::View(args)) => view::run(&args),
        #[cfg(feature = "rerun")]
        Some(Command::Rerun(args)) => rerun::run(&args),
        #[cfg(feature = "app")]
        None => view::run(&view::ViewArgs {
            dataset: None,
            result: None,
            labels: None,
            review: None,
            review_mode: false,
            layout: None,
            obs_features: None,
            screenshot: None,
            size: None,
            focus: None,
            step: None,
            rotations: false,
        })
        .context("opening the app on the built-in sample"),
        #[cfg(not(feature = "app"))]
        None => {
            let sample = common::sample_path();
            if !sample.exists() {
                bail!("the built-in sample {} is missing", sample.display());
            }
            let args = inspect::InspectArgs::for_path(sample);
            inspect::run(&args).context("inspecting the built-in sample")
        }
    }
}
