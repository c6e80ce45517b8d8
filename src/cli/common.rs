//! What the subcommands share: how a dataset is opened and a target written, the flags that
//! several commands take, and the progress bars on stderr.

use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use sift::export::ExportFormat;
use sift::formats::{self, ReadOptions};
use sift::{Dataset, LayoutKind};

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
    /// The dataset: a v1 `.zarr` (LMDB) directory, a Zarr directory store, an RRC22 `.hdf5`, a
    /// Sift `.mcap` or a LeRobot v3.0 folder (recognised by its `meta/info.json`).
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
    /// LeRobot datasets: the 1-D float features that make up the observation, in this order
    /// (default: `observation.state`, then every other 1-D float `observation.*` by name).
    #[arg(long, value_delimiter = ',', value_name = "FEATURE,...")]
    pub obs_features: Option<Vec<String>>,
}

pub fn parse_range(s: &str) -> Result<Range<usize>, String> {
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
            ..self.read_options()
        };
        Ok(formats::read(&self.dataset, &options)?)
    }

    /// The flags as the library's read options.
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            clip: !self.no_clip,
            episodes: self.episodes.clone(),
            layout: self.layout.map(LayoutArg::kind),
            allow_non_finite: self.allow_nan,
            obs_features: self.obs_features.clone(),
        }
    }
}

/// Labels to use: the explicit `--labels`, else the sidecar beside the dataset if it exists.
pub fn labels_for(
    dataset: &Path,
    explicit: Option<&Path>,
) -> Result<Option<sift::dataset::labels::Labels>> {
    match sift::workspace::labels_path(dataset, explicit) {
        Some(path) => Ok(Some(formats::read_labels(&path)?)),
        None => Ok(None),
    }
}

/// Refuses an existing target before minutes of work, not after (unless `--force`).
pub fn refuse_existing(out: &Path, force: bool) -> Result<()> {
    Ok(formats::refuse_existing(out, overwrite(force))?)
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
    let bar = progress_bar(message);
    formats::write_v1(source, out, options, overwrite(force), &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok(())
}

/// The labels of the dataset to carry to `output`, checked against `ds`; an existing sidecar at
/// the target is refused (unless `--force`) before anything is written.
pub fn labels_for_output(
    data: &DatasetArgs,
    explicit: Option<&Path>,
    ds: &Dataset,
    output: &OutputArgs,
) -> Result<Option<sift::dataset::labels::Labels>> {
    let labels = sift::workspace::labels_for(&data.dataset, explicit, ds)?;
    if labels.is_some() {
        refuse_labels_beside(&output.out, output.force)?;
    }
    Ok(labels)
}

/// Refuses an existing labels sidecar beside `out` (unless `--force`) before `out` is written.
pub fn refuse_labels_beside(out: &Path, force: bool) -> Result<()> {
    refuse_existing(&formats::labels_sidecar(out), force)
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

/// `--precision` of the commands that train networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionArg {
    /// f32 operands and sums.
    F32,
    /// bf16 operands, f32 sums, on Intel AMX (f32 where the CPU has none).
    Bf16,
}

impl From<PrecisionArg> for sift::nn::Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F32 => sift::nn::Precision::F32,
            PrecisionArg::Bf16 => sift::nn::Precision::Bf16,
        }
    }
}

/// Output formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FormatArg {
    /// The official v1 format (Zarr v2 in LMDB).
    Zarr,
    /// NumPy `.npz` with D4RL keys plus `episode_ends`.
    Npz,
    /// MCAP: Foxglove transforms and scene plus every transition (readable by Sift again).
    Mcap,
    /// A LeRobot v3.0 dataset folder (a LeRobot source keeps its columns and videos).
    Lerobot,
}

impl FormatArg {
    /// The library's format.
    pub fn format(self) -> ExportFormat {
        match self {
            FormatArg::Zarr => ExportFormat::V1,
            FormatArg::Npz => ExportFormat::Npz,
            FormatArg::Mcap => ExportFormat::Mcap,
            FormatArg::Lerobot => ExportFormat::LeRobot,
        }
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(message: &'static str) -> ProgressBar {
    let bar = ProgressBar::new(0);
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} chunks ({elapsed})")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(message);
    bar
}

/// Prints a line above the bar, or plainly on stderr when the bar is hidden (not a terminal),
/// so logs of a non-interactive run keep the phase and turn lines.
pub fn bar_line(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}
