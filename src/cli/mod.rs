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
mod convert;
mod corrupt;
mod export;
mod figure;
mod filter;
mod inspect;
#[cfg(feature = "rerun")]
mod rerun;
mod train_bc;
mod validate;
#[cfg(feature = "app")]
mod view;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[cfg(not(feature = "app"))]
use anyhow::bail;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use sift::formats::{self, ReadOptions};
use sift::{Dataset, LayoutKind};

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

/// The field order of the observation, for `--layout`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    /// trifinger_rl_datasets v1.
    V1,
    /// rrc_2022_datasets.
    Rrc22,
}

impl LayoutArg {
    /// The library's layout kind.
    pub fn kind(self) -> LayoutKind {
        match self {
            LayoutArg::V1 => LayoutKind::V1,
            LayoutArg::Rrc22 => LayoutKind::Rrc22,
        }
    }
}

/// How to open a dataset; shared by every subcommand that reads one.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// The dataset: a v1 `.zarr` (LMDB) directory, a Zarr directory store or an RRC22 `.hdf5`.
    pub dataset: PathBuf,
    /// Load only these episodes, as `START..END` (end exclusive).
    #[arg(long, value_parser = parse_range)]
    pub episodes: Option<Range<usize>>,
    /// Use this observation layout instead of detecting it.
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    /// Keep observations as stored instead of clipping them to the observation-space bounds.
    #[arg(long)]
    pub no_clip: bool,
    /// Accept NaN and infinity in the arrays instead of refusing the file.
    #[arg(long)]
    pub allow_nan: bool,
}

fn parse_range(s: &str) -> Result<Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("'{s}' is not START..END"))?;
    let a: usize = a.parse().map_err(|_| format!("'{a}' is not an index"))?;
    let b: usize = b.parse().map_err(|_| format!("'{b}' is not an index"))?;
    if a >= b {
        return Err(format!("empty range {a}..{b}"));
    }
    Ok(a..b)
}

impl DatasetArgs {
    /// Reads the dataset with these options.
    pub fn load(&self) -> Result<Dataset> {
        self.load_clipped(!self.no_clip)
    }

    /// Reads the dataset, clipping or not regardless of `--no-clip`.
    pub fn load_clipped(&self, clip: bool) -> Result<Dataset> {
        let options = ReadOptions {
            clip,
            episodes: self.episodes.clone(),
            layout: self.layout.map(LayoutArg::kind),
            allow_non_finite: self.allow_nan,
        };
        Ok(formats::read(&self.dataset, &options)?)
    }
}

/// Labels to use: the explicit `--labels`, else the sidecar beside the dataset if it exists.
pub fn labels_for(
    dataset: &Path,
    explicit: Option<&Path>,
) -> Result<Option<sift::dataset::labels::Labels>> {
    let path = match explicit {
        Some(p) => p.to_path_buf(),
        None => {
            let sidecar = formats::labels_sidecar(dataset);
            if !sidecar.is_file() {
                return Ok(None);
            }
            sidecar
        }
    };
    Ok(Some(formats::read_labels(&path)?))
}

/// Refuses an existing target before minutes of work, not after (unless `--force`).
pub fn refuse_existing(out: &Path, force: bool) -> Result<()> {
    if !force && std::fs::symlink_metadata(out).is_ok() {
        return Err(sift::SiftError::Exists {
            path: out.to_path_buf(),
        }
        .into());
    }
    Ok(())
}

/// Which episodes of `ds` the labels call expert, when there are labels (`--labels` or the
/// sidecar).
pub fn expert_mask(
    dataset: &Path,
    labels: Option<&Path>,
    ds: &Dataset,
) -> Result<Option<Vec<bool>>> {
    Ok(match labels_for(dataset, labels)? {
        Some(l) => Some(l.for_dataset(ds)?.iter().map(|r| r.is_expert).collect()),
        None => None,
    })
}

/// Where a command writes, shared by every subcommand that writes one target.
#[derive(Debug, Args)]
pub struct OutputArgs {
    /// The target: a `.zarr` directory (v1: Zarr v2 in LMDB) or, for `filter`, the result JSON.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the target if it exists (atomically).
    #[arg(long)]
    pub force: bool,
}

/// `--force` as a write policy.
pub fn overwrite(force: bool) -> formats::Overwrite {
    if force {
        formats::Overwrite::Replace
    } else {
        formats::Overwrite::Refuse
    }
}

/// Writes a row source in the v1 format with a progress bar on stderr.
pub fn write_v1_with_bar(
    source: &dyn sift::dataset::RowSource,
    out: &Path,
    options: &formats::WriteOptions,
    force: bool,
    message: &'static str,
) -> Result<()> {
    let bar = bench::progress_bar(message);
    formats::write_v1(source, out, options, overwrite(force), &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok(())
}

/// Writes the labels of `episodes` (file indices, with their lengths) beside `out`.
pub fn write_labels_beside(
    labels: &sift::dataset::labels::Labels,
    out: &Path,
    episodes: &[usize],
    lens: &[usize],
    force: bool,
) -> Result<()> {
    let sidecar = formats::labels_sidecar(out);
    formats::write_text(
        &sidecar,
        &labels.to_csv_subset(episodes, lens),
        overwrite(force),
    )?;
    eprintln!("wrote {}", sidecar.display());
    Ok(())
}

/// The built-in sample shipped in `assets/`.
pub fn sample_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.zarr")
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
            layout: None,
            screenshot: None,
            size: None,
            focus: None,
            step: None,
            rotations: false,
        })
        .context("opening the app on the built-in sample"),
        #[cfg(not(feature = "app"))]
        None => {
            let sample = sample_path();
            if !sample.exists() {
                bail!("the built-in sample {} is missing", sample.display());
            }
            let args = inspect::InspectArgs::for_path(sample);
            inspect::run(&args).context("inspecting the built-in sample")
        }
    }
}
