//! Export: the selected episodes of a dataset, optionally with their -120 and -240 degree
//! copies, written for BC training in the official v1 format, as a D4RL-style `.npz`, or as an
//! MCAP recording for Foxglove that Sift reads back, or as a LeRobot v3.0 dataset folder.
//!
//! Every export streams from the loaded dataset (the subset and its rotations are computed one
//! chunk at a time, never materialised), reports progress after each chunk, stops when the
//! progress callback returns an error (cancel), and writes to a temporary sibling that is
//! renamed into place only when complete: the target holds nothing or a whole dataset.

use std::path::Path;

use crate::dataset::labels::Labels;
use crate::dataset::{Dataset, RowSource, Tiled};
use crate::error::{Result, SiftError};
use crate::formats::{self, Overwrite, ProgressFn, WriteOptions};

pub mod lerobot;
pub mod mcap;
pub mod npz;
#[cfg(feature = "rerun")]
pub mod rerun;

pub use npz::write_npz;

use crate::symmetry::Augmented;

/// The file format of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ExportFormat {
    /// The official on-disk format (Zarr v2 inside LMDB), readable by `trifinger_rl_datasets`.
    V1,
    /// A NumPy `.npz` with D4RL keys (`observations, actions, rewards, timeouts, terminals`) and
    /// `episode_ends`.
    Npz,
    /// One MCAP file: Foxglove transforms and scene plus every transition in full
    /// ([`mcap`]); Sift reads it back as a dataset.
    Mcap,
    /// A LeRobot v3.0 dataset folder ([`lerobot`]): the official `LeRobotDataset` loads it,
    /// and a LeRobot source keeps every column and video.
    #[serde(rename = "lerobot")]
    LeRobot,
}

impl ExportFormat {
    /// Short name (`zarr`, `npz`).
    pub fn name(self) -> &'static str {
        match self {
            ExportFormat::V1 => "zarr",
            ExportFormat::Npz => "npz",
            ExportFormat::Mcap => "mcap",
            ExportFormat::LeRobot => "lerobot",
        }
    }

    /// The usual file extension (none for a LeRobot folder).
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::LeRobot => "",
            other => other.name(),
        }
    }

    /// The format a target's extension implies (`.npz`, `.mcap`; anything else: v1).
    pub fn for_path(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some("npz") => ExportFormat::Npz,
            Some("mcap") => ExportFormat::Mcap,
            _ => ExportFormat::V1,
        }
    }
}

/// What to export.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportRequest {
    /// Dataset episodes to write, in output order.
    pub episodes: Vec<usize>,
    /// Also write the two rotated copies (x3 the data).
    pub augment: bool,
    /// The output format.
    pub format: ExportFormat,
    /// What to do if the target exists.
    pub overwrite: Overwrite,
    /// Labels of the source: when given, the exported episodes' labels are written to the
    /// target's sidecar (`<stem>.labels.csv`) after the dataset.
    pub labels: Option<Labels>,
}

/// What an export wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExportSummary {
    /// Episodes written (x3 when augmented).
    pub episodes: usize,
    /// Transitions written.
    pub transitions: usize,
}

/// Writes the requested episodes of `ds` to `target`.
pub fn export(
    ds: &Dataset,
    request: &ExportRequest,
    target: &Path,
    progress: ProgressFn<'_>,
) -> Result<ExportSummary> {
    if let Some(&bad) = request.episodes.iter().find(|&&e| e >= ds.n_episodes()) {
        return Err(SiftError::InvalidArgument(format!(
            "episode {bad} is past the dataset's {} episodes",
            ds.n_episodes()
        )));
    }
    if request.episodes.is_empty() {
        return Err(SiftError::Empty {
            path: target.to_path_buf(),
            what: "no episodes selected".into(),
        });
    }
    if !ds.layout().is_trifinger() {
        if request.augment {
            return Err(SiftError::InvalidArgument(
                "the rotated copies come from the TriFinger arena's 120-degree symmetry; this \
                 data has a generic layout"
                    .into(),
            ));
        }
        if matches!(request.format, ExportFormat::V1 | ExportFormat::Mcap) {
            return Err(SiftError::InvalidArgument(format!(
                "the {} format holds TriFinger data; write data of other robots with --format \
                 lerobot or npz",
                request.format.name()
            )));
        }
    }
    if request.labels.is_some() {
        // The labels go beside the target: refuse before the target is written, not after.
        formats::refuse_existing(&formats::labels_sidecar(target), request.overwrite)?;
    }
    let subset = Tiled::new(ds, request.episodes.clone());
    let augmented;
    let source: &dyn RowSource = if request.augment {
        augmented = Augmented::new(&subset);
        &augmented
    } else {
        &subset
    };
    match request.format {
        ExportFormat::V1 => formats::write_v1(
            source,
            target,
            &WriteOptions::like_source(ds.origin()),
            request.overwrite,
            progress,
        )?,
        ExportFormat::Npz => write_npz(source, target, request.overwrite, progress)?,
        ExportFormat::Mcap => mcap::write_mcap(source, target, request.overwrite, progress)?,
        ExportFormat::LeRobot => lerobot::write_lerobot(
            ds,
            source,
            &request.episodes,
            request.augment,
            target,
            request.overwrite,
            progress,
        )?,
    }
    if let Some(labels) = &request.labels {
        // Output episode order: the selection, repeated once per copy.
        let copies = if request.augment { 3 } else { 1 };
        let first = ds.origin().first_episode;
        let order = (0..copies).flat_map(|_| request.episodes.iter().copied());
        let (files, lens): (Vec<usize>, Vec<usize>) =
            order.map(|e| (first + e, ds.episodes()[e].len)).unzip();
        formats::write_text(
            &formats::labels_sidecar(target),
            &labels.to_csv_subset(&files, &lens),
            request.overwrite,
        )?;
    }
    Ok(ExportSummary {
        episodes: source.episode_ends().len(),
        transitions: source.n_rows(),
    })
}
