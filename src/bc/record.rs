//! The records a policy directory keeps beside the weights: where the policy came from
//! ([`Provenance`], inside `policy.json`) and how it was trained ([`TrainingRecord`],
//! `training.json`). Indices are file episode indices.

use serde::{Deserialize, Serialize};

use super::train::{BcConfig, BcOutcome, CurvePoint};
use crate::dataset::Dataset;

/// Where a policy came from (field order is the file's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The Sift that trained it.
    pub sift_version: String,
    /// The dataset's path.
    pub dataset: String,
    /// How the episodes were chosen ("all", "top10", "result R.json", ...).
    pub selection: String,
    /// The episodes trained on (train and validation), file indices.
    pub episodes: Vec<usize>,
    /// Their transitions.
    pub n_transitions: usize,
    /// Pretrained on the rotated copies too.
    pub augment: bool,
    /// The training seed.
    pub seed: u64,
}

impl Provenance {
    /// The provenance of a training on `episodes` (dataset indices) of `ds`.
    pub fn new(ds: &Dataset, selection: &str, episodes: &[usize], config: &BcConfig) -> Self {
        let first = ds.origin().first_episode;
        Provenance {
            sift_version: env!("CARGO_PKG_VERSION").to_string(),
            dataset: ds.origin().path.display().to_string(),
            selection: selection.to_string(),
            episodes: episodes.iter().map(|e| e + first).collect(),
            n_transitions: episodes.iter().map(|&e| ds.episodes()[e].len).sum(),
            augment: config.augment,
            seed: config.seed,
        }
    }
}

/// The train / validation split, file indices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitRecord {
    /// Episodes trained on.
    pub train: Vec<usize>,
    /// Held-out episodes.
    pub val: Vec<usize>,
}

/// `training.json`: the configuration, the split, the constant dimensions and the loss curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    /// The settings.
    pub config: BcConfig,
    /// The episode split.
    pub split: SplitRecord,
    /// Observation dimensions without variance in the training data.
    pub constant_dims: Vec<usize>,
    /// Loss curves.
    pub curve: Vec<CurvePoint>,
}

impl TrainingRecord {
    /// The record of a finished training on `ds`.
    pub fn new(ds: &Dataset, config: &BcConfig, outcome: &BcOutcome) -> Self {
        let first = ds.origin().first_episode;
        let files = |v: &[usize]| v.iter().map(|e| e + first).collect();
        TrainingRecord {
            config: config.clone(),
            split: SplitRecord {
                train: files(&outcome.split.train),
                val: files(&outcome.split.val),
            },
            constant_dims: outcome.constant_dims.clone(),
            curve: outcome.curve.clone(),
        }
    }
}
