//! One filter run: turns of (train a fresh classifier on the current positives and synthetic
//! negatives, score every transition, threshold the episode confidences).

use std::sync::atomic::{AtomicBool, Ordering};

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::{
    FilterConfig, NegativeKind, NegativeMix, SeedRule, Statistic, Threshold, TrustedClassifier,
};
use super::fusion::{
    Calibration, Fit, ThresholdPrior, ViewSeparation, auc, calibrate_on, label_trust, rank_scores,
    standardise, weighted_fused_quantiles, with_typicality,
};
use super::share::{
    CANDIDATE_SHARES, ShareEstimate, SharePoint, TrustedShare, fit_share, peak_share,
    peak_share_at_most, refined_share,
};
use crate::dataset::Dataset;
use crate::dataset::behaviour::{NEIGHBOURS, behaviour_descriptors, neighbour_distances};
use crate::dataset::stats::episode_stats;
use crate::error::{Result, SiftError};
use crate::nn::{Adam, AdamConfig, ConcatNet, MlpSpec, Mode, loss};

/// What a running filter reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// A turn starts with this many positive episodes.
    Turn {
        /// Turn index from 0.
        turn: usize,
        /// Positive episodes.
        n_positive: usize,
    },
    /// An epoch finished.
    Epoch {
        /// Turn index.
        turn: usize,
        /// Epoch index from 0.
        epoch: usize,
        /// Epochs in the turn.
        epochs: usize,
        /// Mean training loss of the epoch.
        loss: f64,
    },
    /// The expert share is being measured ([`super::share`]): candidate split `candidate` of
    /// `candidates` (from 0) is being trained.
    ShareCheck {
        /// Candidate index from 0.
        candidate: usize,
        /// Candidate splits in all.
        candidates: usize,
    },
    /// A turn finished: its scores and selection.
    TurnDone {
        /// Turn index.
        turn: usize,
        /// Episodes selected.
        n_selected: usize,
        /// Selected episodes that were not positives of this turn.
        entered: usize,
        /// Positives of this turn no longer selected.
        left: usize,
        /// The threshold used in this turn.
        theta: f64,
        /// Each episode's scores after this turn (dataset order; `selected` by this turn's
        /// threshold), so a viewer can update before the run ends.
        episodes: Vec<EpisodeScore>,
    },
}

/// One turn of the history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurnSummary {
    /// Positive episodes the classifier was trained on.
    pub n_positive: usize,
    /// Mean training loss of the last epoch.
    pub loss: f64,
    /// Episodes whose confidence reached the threshold.
    pub n_selected: usize,
    /// Selected episodes that were not among this turn's positives (how the selection moves;
    /// 0 and 0 below mean it settled). Absent in files written before it existed.
    #[serde(default)]
    pub entered: usize,
    /// Positives of this turn that the threshold no longer selects.
    #[serde(default)]
    pub left: usize,
}

/// One episode's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeScore {
    /// Episode index in the file.
    pub index: usize,
    /// Mean over its steps of p(expert).
    pub confidence: f64,
    /// Minimum over its steps.
    pub min: f64,
    /// 10th percentile over its steps.
    pub p10: f64,
    /// The fused rank of its return and the classifier's mean and min p, as a quantile in
    /// (0, 1) ([`Statistic::Fused`]); absent in files written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fused: Option<f64>,
    /// The spread (population standard deviation) of the selection statistic over the
    /// classifiers that scored the episode (the folds' and the ensemble's): 0 with one. Files
    /// written before it existed: 0.
    #[serde(default)]
    pub uncertainty: f64,
    /// Where the fused rank counts behaviour ([`FilterConfig::typicality_weight`]): the mean
    /// distance of the episode's behaviour descriptor, standardised, to its nearest episodes
    /// of the rank's top half (smaller = more typical; ranked as minus it). Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub typical_distance: Option<f64>,
    /// Whether the final turn selected it.
    pub selected: bool,
    /// Whether an analyst reviewed it (then `selected` is their label, whatever the scores).
    /// Absent when not.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub reviewed: bool,
}

impl EpisodeScore {
    /// The value of one statistic.
    pub fn statistic(&self, statistic: Statistic) -> f64 {
        match statistic {
            Statistic::Mean => self.confidence,
            Statistic::Min => self.min,
            Statistic::P10 => self.p10,
            // A result without fused ranks has none to select by (the app does not offer it).
            Statistic::Fused => self.fused.unwrap_or(0.0),
        }
    }
}

/// Return baselines, computed alongside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Baselines {
    /// The top 10 % of episodes by return (file indices, ascending).
    pub top10: Vec<usize>,
    /// The top 50 %.
    pub top50: Vec<usize>,
}

/// The outcome of a run (the body of RESULT.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterResult {
    /// Format version of the result file.
    pub version: u32,
    /// The dataset's path.
    pub dataset: String,
    /// The settings used.
    pub config: FilterConfig,
    /// The seed (also in the config, repeated for readers).
    pub seed: u64,
    /// The threshold of the last turn.
    pub theta_conf: f64,
    /// The per-episode statistic `theta_conf` and `selected` apply to: the config's, unless an
    /// analyst chose another in the app and saved (files written before it existed: the mean).
    #[serde(default)]
    pub statistic: Statistic,
    /// One entry per turn.
    pub turns: Vec<TurnSummary>,
    /// One entry per episode, in file order.
    pub episodes: Vec<EpisodeScore>,
    /// Return baselines.
    pub baselines: Baselines,
    /// What the run says of itself without labels (absent in files written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
    /// The review labels the run honoured (absent without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub review: Option<ReviewRecord>,
    /// Manual include (true) / exclude (false) decisions of an analyst, applied after the
    /// threshold; `selected` above already includes them. Absent when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<SelectionEntry>,
}

impl FilterResult {
    /// The classifier's weight in the fused rank this result selected by: the review's
    /// calibration where labels chose it, else the share check's where it trusted the
    /// classifier ([`FilterConfig::trusted_classifier`]), else the config's; `None` when it
    /// selected by another statistic.
    pub fn fused_classifier_weight(&self) -> Option<f64> {
        (self.statistic == Statistic::Fused).then(|| {
            let trusted = self
                .diagnostics
                .as_ref()
                .and_then(|d| d.share.as_ref())
                .and_then(|s| s.classifier_weight);
            self.review
                .as_ref()
                .and_then(|r| r.calibration)
                .map(|c| c.classifier_weight)
                .or(trusted)
                .unwrap_or(self.config.classifier_weight)
        })
    }

    /// The weight behaviour typicality had in the fused rank this result selected by
    /// ([`FilterConfig::typicality_weight`]): `None` where it was not counted (another
    /// statistic, a trusted classifier, a config without it).
    pub fn fused_typicality_weight(&self) -> Option<f64> {
        let counted = self.statistic == Statistic::Fused
            && self.episodes.iter().any(|e| e.typical_distance.is_some());
        self.config.typicality_weight.filter(|_| counted)
    }

    /// Where labels would start this result's threshold from (what the filter retrained with
    /// them does, and the review queue centres by): the prior its labels had where it has
    /// labels, else the share check's cut where the config starts labels from it
    /// ([`FilterConfig::labels_prior_sd`]) and the check was used; `None` (a Beta(2, 2) on the
    /// top half) otherwise.
    pub fn labels_prior(&self) -> Option<ThresholdPrior> {
        if let Some(c) = self.review.as_ref().and_then(|r| r.calibration) {
            return c.prior;
        }
        let sd = self.config.labels_prior_sd_in_use()?;
        let share = self.diagnostics.as_ref()?.share.as_ref()?;
        share.used.then(|| ThresholdPrior {
            theta: 1.0 - share.cut_share(),
            sd,
        })
    }

    /// [`view_disagreement`] of this result's episodes, for the review queue's disagreement
    /// asks: `None` where it did not select by the fused rank (there is no second view) or
    /// `returns` is not one per episode.
    pub fn view_disagreement(&self, returns: &[f64]) -> Option<Vec<f64>> {
        (self.statistic == Statistic::Fused && returns.len() == self.episodes.len())
            .then(|| view_disagreement(returns, &self.episodes))
    }
}

/// A run's label-free account of itself, from the mixture fit of the last turn
/// ([`super::fusion`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// The estimated fraction of expert episodes: the mean posterior of a two-class mixture
    /// fitted to the rank scores of the return and the classifier ([`super::fusion::Fit`]).
    /// It counts the episodes of weak policies that succeed about as often as the expert (what
    /// the return separates is success): on the labelled sets measured it ran from 0.18 below
    /// the true share to 0.31 above it, mostly above (docs/RESULTS.md); it moves with the
    /// classifier's seed.
    pub expert_fraction: f64,
    /// The accuracy the fitted model expects of `posterior >= 0.5`: the mean of max(posterior,
    /// 1 - posterior). Label-free; only as good as the model (two classes, a Gaussian each on
    /// the rank scores of each view).
    pub estimated_accuracy: f64,
    /// How far apart the fitted classes lie in each view (d'): the return's against the
    /// classifier's says which evidence the ranking rests on.
    pub separation: Vec<ViewSeparation>,
    /// Which evidence separates more: "return" or "classifier" (the larger d' of the return
    /// and of the classifier's best view).
    pub leans_on: String,
    /// The mean over episodes of `uncertainty`.
    pub mean_uncertainty: f64,
    /// The fraction of episodes that every classifier of the last two turns, on its own,
    /// puts on the same side of theta: an empirical bound on how reproducible the selection
    /// is (1 - stability of the episodes could go either way with another seed). Files written
    /// before it existed: 0.
    #[serde(default)]
    pub stability: f64,
    /// Episodes whose selection statistic lies within one `uncertainty` of the threshold:
    /// those whose selection another of the classifiers could have changed.
    pub unstable: usize,
    /// The rank correlation (Pearson's r of the rank scores) of the return and the classifier's
    /// view: evidence that both track one thing. Near 0, the classifier has found a split the
    /// return does not share (on the lift sets, a classifier that drifted from the experts).
    pub agreement: f64,
    /// Whether the classifier loop stayed at its seed (selected fewer than twice its seed
    /// episodes; reviewed experts the seed rule did not pick count as selected, not as seed).
    pub stalled: bool,
    /// Whether the classifier's ranking drifted from the return's (`agreement` below 0.25);
    /// the default then fuses the return with the first turn's classifier.
    #[serde(default)]
    pub drifted: bool,
    /// The expert share measured from the classifier's self-consistency ([`super::share`]),
    /// when the recipe measures it and no labels set the cut; its `used` says whether the cut
    /// stands on it. Absent otherwise (and in files written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub share: Option<ShareEstimate>,
}

/// An analyst's labels for a run: reviewed experts are positives in every turn, reviewed
/// non-experts real negatives in every turn, and each reviewed episode's selection is its
/// label.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReviewLabels {
    /// Where they came from (recorded in the result), if from a file.
    pub source: Option<String>,
    /// By dataset episode (0-based in the dataset as loaded).
    pub labels: std::collections::BTreeMap<usize, bool>,
}

impl ReviewLabels {
    /// Reviewed experts and non-experts.
    pub fn counts(&self) -> (usize, usize) {
        let experts = self.labels.values().filter(|&&v| v).count();
        (experts, self.labels.len() - experts)
    }

    /// The episodes reviewed as `expert` (true) or as not expert (false), ascending.
    fn labelled(&self, expert: bool) -> Vec<usize> {
        self.labels
            .iter()
            .filter(|&(_, &v)| v == expert)
            .map(|(&e, _)| e)
            .collect()
    }
}

/// What RESULT.json records of the review a run honoured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReviewRecord {
    /// The review file, if the labels came from one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Episodes reviewed as expert.
    pub experts: usize,
    /// Episodes reviewed as not expert.
    pub not_experts: usize,
    /// The fused rank's weight the labels chose, and its threshold (the default recipe only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

/// One episode's selection as a file stores it (a file index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SelectionEntry {
    /// Episode index in the dataset file.
    pub index: usize,
    /// Whether it is selected.
    pub selected: bool,
}

/// Version of [`FilterResult`]'s format.
pub const RESULT_VERSION: u32 = 1;

/// The `fraction` of episodes with the highest returns (at least one), ascending indices; ties
/// broken by index. The return baselines (top 10 %, top 50 %) of the filter and of BC.
pub fn top_fraction(returns: &[f64], fraction: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..returns.len()).collect();
    // Ties broken by index so the order is stable.
    order.sort_by(|&a, &b| returns[b].total_cmp(&returns[a]).then(a.cmp(&b)));
    let n = ((returns.len() as f64 * fraction).ceil() as usize).clamp(1, returns.len());
    let mut top = order[..n].to_vec();
    top.sort_unstable();
    top
}

fn seed_episodes(
    ds: &Dataset,
    returns: &[f64],
    rule: &SeedRule,
    review: &ReviewLabels,
    usable_reward: bool,
) -> Vec<usize> {
    // Without a usable reward (every return the same) a return seed would be arbitrary: the
    // reviewed experts are the only evidence of what an expert does.
    if !usable_reward {
        return review.labelled(true);
    }
    match *rule {
        SeedRule::Reviewed => review.labelled(true),
        SeedRule::TopFraction { fraction } => top_fraction(returns, fraction),
        SeedRule::RewardRule {
            last_steps,
            last_min,
            first_steps,
            first_max,
        } => ds
            .episodes()
            .iter()
            .enumerate()
            .filter(|(_, ep)| {
                let r = &ds.rewards()[ep.rows()];
                let mean = |s: &[f32]| {
                    s.iter().map(|&v| f64::from(v)).sum::<f64>() / s.len().max(1) as f64
                };
                let last = &r[r.len().saturating_sub(last_steps)..];
                let first = &r[..first_steps.min(r.len())];
                mean(last) >= last_min && mean(first) <= first_max
            })
            .map(|(i, _)| i)
            .collect(),
    }
}

/// The real negatives of a classifier: `first` (the reviewed non-experts it may learn from),
/// then the `n_neg` lowest-`ranking` episodes that are neither positive nor reviewed (ties by
/// index), in that order (the order their rows are drawn from).
fn real_negatives(
    first: Vec<usize>,
    ranking: &[f64],
    n_neg: usize,
    excluded: impl Fn(usize) -> bool,
) -> Vec<usize> {
    let mut by_rank: Vec<usize> = (0..ranking.len()).collect();
    by_rank.sort_by(|&a, &b| ranking[a].total_cmp(&ranking[b]).then(a.cmp(&b)));
    let mut negatives = first;
    negatives.extend(by_rank.into_iter().filter(|&e| !excluded(e)).take(n_neg));
    negatives
}

/// `positives` with every reviewed expert in and every reviewed non-expert out (ascending).
fn with_review(mut positives: Vec<usize>, review: &ReviewLabels) -> Vec<usize> {
    positives.retain(|e| review.labels.get(e) != Some(&false));
    positives.extend(review.labelled(true));
    positives.sort_unstable();
    positives.dedup();
    positives
}

/// A uniform random action at least `min_distance` from `true_action` (a few tries, then the
/// farthest found).
///
/// The action space is the layout's: the torque limits for TriFinger, the columns' observed
/// ranges for other robots; `candidate` is scratch of the action's length.
fn far_random_action(
    rng: &mut ChaCha8Rng,
    true_action: &[f32],
    (low, high): (&[f32], &[f32]),
    min_distance: f32,
    candidate: &mut [f32],
    out: &mut [f32],
) {
    let mut best = 0.0f32;
    for _ in 0..16 {
        for ((c, lo), hi) in candidate.iter_mut().zip(low).zip(high) {
            *c = if lo < hi {
                rng.random_range(*lo..*hi)
            } else {
                *lo
            };
        }
        let d = crate::trifinger::reward::distance(candidate, true_action);
        if d > best {
            best = d;
            out.copy_from_slice(candidate);
        }
        if d >= min_distance {
            return;
        }
    }
}

/// The action of a random not-positive transition at least `min_distance` from the action of
/// row `pos` (a few tries, then the farthest found).
fn far_other_action(
    rng: &mut ChaCha8Rng,
    ds: &Dataset,
    other_rows: &[u32],
    pos: usize,
    min_distance: f32,
    out: &mut [f32],
) {
    let true_action = ds.action_row(pos);
    let mut best = -1.0f32;
    for _ in 0..16 {
        let o = other_rows[rng.random_range(0..other_rows.len())] as usize;
        let dist = crate::trifinger::reward::distance(ds.action_row(o), true_action);
        if dist > best {
            best = dist;
            out.copy_from_slice(ds.action_row(o));
        }
        if dist >= min_distance {
            return;
        }
    }
}

/// Builds the classifier for this dataset and config.
fn classifier(obs_dim: usize, action_dim: usize, config: &FilterConfig, seed: u64) -> ConcatNet {
    let (hidden, encoding) = match config.encoder.split_last() {
        Some((last, hidden)) => (hidden.to_vec(), *last),
        None => (Vec::new(), 2 * action_dim),
    };
    let encoder = MlpSpec::mlp(obs_dim, &hidden, encoding, None);
    let predictor = MlpSpec::mlp(encoding + action_dim, &config.predictor, 2, None);
    let mut net = ConcatNet::new(&encoder, action_dim, &predictor, seed);
    net.set_precision(config.precision);
    net
}

/// p(expert) of every transition under `net` (eval mode, in batches of 8,192 rows).
///
/// The batches are dealt round-robin to one stream per pool thread (at most four), each with
/// its own copy of the network: a stream's products then run on its own thread without waking
/// the others for every pass (the single-stream version spent a fifth of its time in the
/// scheduler). Every batch holds the same rows as in one stream, so the numbers are the same.
fn score_transitions(net: &ConcatNet, ds: &Dataset) -> Vec<f32> {
    const BATCH: usize = 8192;
    const MAX_STREAMS: usize = 4;
    let n = ds.n_transitions();
    let d = ds.obs_dim();
    let w = ds.action_dim();
    let mut p = vec![0.0f32; n];
    let streams = rayon::current_num_threads().clamp(1, MAX_STREAMS);
    let mut dealt: Vec<Vec<(usize, &mut [f32])>> = (0..streams).map(|_| Vec::new()).collect();
    for (i, chunk) in p.chunks_mut(BATCH).enumerate() {
        dealt[i % streams].push((i * BATCH, chunk));
    }
    rayon::scope(|scope| {
        for batches in dealt {
            let mut net = net.clone();
            scope.spawn(move |_| {
                for (start, out) in batches {
                    let rows = out.len();
                    let logits = net.forward(
                        &ds.observations()[start * d..(start + rows) * d],
                        &ds.actions()[start * w..(start + rows) * w],
                        rows,
                        Mode::Eval,
                    );
                    loss::softmax_probability(logits, 2, 1, out);
                }
            });
        }
    });
    p
}

/// Mean, minimum and 10th percentile of each episode's per-step probabilities (file indices,
/// not yet selected).
fn episode_scores(ds: &Dataset, p: &[f32]) -> Vec<EpisodeScore> {
    let first = ds.origin().first_episode;
    let mut sorted = Vec::new();
    ds.episodes()
        .iter()
        .enumerate()
        .map(|(e, ep)| {
            let steps = &p[ep.rows()];
            let mean = steps.iter().map(|&v| f64::from(v)).sum::<f64>() / steps.len().max(1) as f64;
            sorted.clear();
            sorted.extend_from_slice(steps);
            sorted.sort_by(f32::total_cmp);
            let min = f64::from(sorted.first().copied().unwrap_or(0.0));
            let p10 = f64::from(
                sorted
                    .get(sorted.len().saturating_sub(1) / 10)
                    .copied()
                    .unwrap_or(0.0),
            );
            EpisodeScore {
                index: first + e,
                confidence: mean,
                min,
                p10,
                fused: None,
                uncertainty: 0.0,
                typical_distance: None,
                selected: false,
                reviewed: false,
            }
        })
        .collect()
}

/// The next turn's positives under a growth cap: the selected episodes, or, when they are more
/// than `growth` times the current positives, that many of them with the highest `statistic`
/// (ties by index), in ascending order.
fn next_positives(
    selected: &[usize],
    statistic: &[f64],
    n_positive: usize,
    growth: f64,
) -> Vec<usize> {
    let cap = ((n_positive as f64 * growth).ceil() as usize).max(1);
    if selected.len() <= cap {
        return selected.to_vec();
    }
    let mut best = selected.to_vec();
    best.sort_by(|&a, &b| statistic[b].total_cmp(&statistic[a]).then(a.cmp(&b)));
    best.truncate(cap);
    best.sort_unstable();
    best
}

/// Number of histogram bins of the adaptive threshold.
const ADAPTIVE_BINS: usize = 20;
/// Degree of the polynomial fitted to the histogram.
const ADAPTIVE_DEGREE: usize = 6;

/// The adaptive threshold: the last valley (a local minimum with higher ground on both sides) of
/// a polynomial fitted (least squares) to the histogram of `confidences` on [0, 1], or `cap`
/// when there is none or it lies above `cap`.
pub fn adaptive_threshold(confidences: &[f64], cap: f64) -> f64 {
    let mut counts = [0.0f64; ADAPTIVE_BINS];
    for &c in confidences {
        let bin = ((c.clamp(0.0, 1.0) * ADAPTIVE_BINS as f64) as usize).min(ADAPTIVE_BINS - 1);
        counts[bin] += 1.0;
    }
    let centre = |b: usize| (b as f64 + 0.5) / ADAPTIVE_BINS as f64;
    let design = nalgebra::DMatrix::from_fn(ADAPTIVE_BINS, ADAPTIVE_DEGREE + 1, |b, k| {
        centre(b).powi(k as i32)
    });
    let target = nalgebra::DVector::from_column_slice(&counts);
    let Ok(coef) = design.svd(true, true).solve(&target, 1e-12) else {
        return cap;
    };
    let poly = |x: f64| {
        (0..=ADAPTIVE_DEGREE)
            .map(|k| coef[k] * x.powi(k as i32))
            .sum::<f64>()
    };
    let grid: Vec<f64> = (0..=1000)
        .map(|i| 0.02 + 0.96 * i as f64 / 1000.0)
        .collect();
    let values: Vec<f64> = grid.iter().map(|&x| poly(x)).collect();
    // A valley needs higher ground on both sides (by 5 % of the tallest bin): a fit that merely
    // slopes down towards an edge has a minimum there, but no valley.
    let margin = 0.05 * counts.iter().copied().fold(0.0, f64::max);
    let mut last_valley = None;
    for i in 1..values.len() - 1 {
        let v = values[i];
        if v < values[i - 1] && v <= values[i + 1] {
            let left = values[..i]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            let right = values[i + 1..]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            if left > v + margin && right > v + margin {
                last_valley = Some(grid[i]);
            }
        }
    }
    last_valley.map_or(cap, |x| x.min(cap))
}

/// A finished run: the result file's content and the per-step p(expert) of the last turn.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterOutcome {
    /// What RESULT.json holds.
    pub result: FilterResult,
    /// p(expert) of every transition under the last turn's classifier (ensemble mean), for
    /// per-step curves of an episode.
    pub step_probabilities: Vec<f32>,
}

impl FilterOutcome {
    /// The per-step p(expert) of one episode (dataset-relative index).
    pub fn episode_probabilities<'a>(&'a self, ds: &Dataset, episode: usize) -> &'a [f32] {
        ds.episodes()
            .get(episode)
            .and_then(|e| self.step_probabilities.get(e.rows()))
            .unwrap_or(&[])
    }
}

/// What the negatives are drawn from in one turn.
struct Sampler<'a> {
    pos_rows: &'a [u32],
    other_rows: &'a [u32],
    /// Transitions of the least confident episodes (the reviewed non-experts among them).
    neg_rows: &'a [u32],
    low: &'a [f32],
    high: &'a [f32],
    mix: NegativeMix,
}

/// Trains one fresh classifier on the turn's positives and negatives; returns p(expert) of every
/// transition and the last epoch's mean loss.
fn train_member(
    ds: &Dataset,
    config: &FilterConfig,
    sampler: &Sampler<'_>,
    seed: u64,
    turn: usize,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Vec<f32>, f64)> {
    let (net, loss) = train_classifier(ds, config, sampler, (seed, None), turn, cancel, progress)?;
    Ok((score_transitions(&net, ds), loss))
}

/// The training steps of one classifier's turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Schedule {
    /// Steps between two progress reports (an epoch, or its share of the bound).
    steps_per_epoch: usize,
    /// Steps of the turn.
    steps: usize,
    /// Steps of one full pass over the positives (one epoch or two, unbounded): the positives
    /// are reshuffled once per pass, so a bounded turn still draws each positive at most once
    /// before any repeats.
    steps_per_pass: usize,
}

impl Schedule {
    /// The config's epochs over `n_positive` positive rows at `batch` rows a step, at least
    /// `min_steps_per_turn`, at most `max_steps_per_turn` (then an epoch shrinks to its share
    /// of the bound and the progress still counts `epochs` of them).
    fn of(config: &FilterConfig, n_positive: usize, batch: usize) -> Schedule {
        let epochs = config.epochs.max(1);
        let full_epoch = config
            .epoch_size
            .steps(n_positive, batch)
            .max(config.min_steps_per_turn.div_ceil(epochs));
        let steps_per_epoch = config
            .max_steps_per_turn
            .map_or(full_epoch, |m| full_epoch.min((m / epochs).max(1)));
        Schedule {
            steps_per_epoch,
            steps: epochs * steps_per_epoch,
            steps_per_pass: full_epoch * config.epoch_size.epochs_per_pass(),
        }
    }
}

/// Trains one fresh classifier (seeded; at most `max_steps` steps when given, the config's
/// schedule otherwise); returns it and the last epoch's mean loss.
fn train_classifier(
    ds: &Dataset,
    config: &FilterConfig,
    sampler: &Sampler<'_>,
    (seed, max_steps): (u64, Option<usize>),
    turn: usize,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(Progress),
) -> Result<(ConcatNet, f64)> {
    let Sampler {
        pos_rows,
        other_rows,
        neg_rows,
        low,
        high,
        mix,
    } = *sampler;
    let total_weight = mix.total_weight();
    let d = ds.obs_dim();
    let half = (config.batch / 2).max(1);
    let batch = 2 * half;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = ds.action_dim();
    let mut net = classifier(d, w, config, seed);
    let mut adam = Adam::new(AdamConfig::new(config.lr, config.weight_decay), &mut net);
    let mut labels = vec![0u8; batch];
    labels[..half].fill(1);
    let mut grad = vec![0.0f32; batch * 2];
    let epochs = config.epochs.max(1);
    let Schedule {
        steps_per_epoch,
        steps: turn_steps,
        steps_per_pass,
    } = Schedule::of(config, pos_rows.len(), batch);
    let total_steps = max_steps.map_or(turn_steps, |m| turn_steps.min(m.max(1)));
    // When every negative keeps a positive state (the winners' kinds, the default), negative
    // `half + i` pairs with positive `i` of the same batch, as in the winners' code, and the
    // state encoder runs on the `half` distinct states only (`ConcatNet::forward_tiled`; the
    // same numbers as encoding all `batch` rows, at about half the work of a step).
    let paired = mix.is_paired();
    let x_rows = if paired { half } else { batch };
    let mut order = pos_rows.to_vec();
    // A negative's action, far from the true action of row `pos`: another episode's or random.
    let (action_low, action_high) = ds.layout().action_bounds();
    let mut scratch = vec![0.0f32; w];
    let mut far_action = |rng: &mut ChaCha8Rng, other: bool, pos: usize, out: &mut [f32]| {
        let min_distance = config.min_action_distance;
        if other {
            far_other_action(rng, ds, other_rows, pos, min_distance, out);
        } else {
            let space = (action_low.as_slice(), action_high.as_slice());
            far_random_action(
                rng,
                ds.action_row(pos),
                space,
                min_distance,
                &mut scratch,
                out,
            );
        }
    };
    // Fills the batch of step `s` (shuffling the positives first at a pass's start). Called for
    // s = 0, 1, 2, ... in order, so the random stream is the same whatever runs beside it.
    let mut assemble = |s: usize, x: &mut [f32], a: &mut [f32]| {
        let step = s % steps_per_pass;
        if step == 0 {
            order.shuffle(&mut rng);
        }
        for i in 0..half {
            let r = order[(step * half + i) % order.len()] as usize;
            x[i * d..(i + 1) * d].copy_from_slice(ds.obs_row(r));
            a[i * w..(i + 1) * w].copy_from_slice(ds.action_row(r));
        }
        for i in half..batch {
            let mut kind = mix.kind_at(rng.random_range(0.0..total_weight));
            if (kind == NegativeKind::PositiveStateOtherAction && other_rows.is_empty())
                || (kind == NegativeKind::LowConfidenceTransition && neg_rows.is_empty())
            {
                kind = NegativeKind::PositiveStateRandomAction;
            }
            let other_action = kind == NegativeKind::PositiveStateOtherAction;
            let ar = &mut a[i * w..(i + 1) * w];
            if paired {
                let pos = order[(step * half + i - half) % order.len()] as usize;
                far_action(&mut rng, other_action, pos, ar);
                continue;
            }
            let pos = pos_rows[rng.random_range(0..pos_rows.len())] as usize;
            let xs = &mut x[i * d..(i + 1) * d];
            if kind.keeps_positive_state() || kind == NegativeKind::LowConfidenceTransition {
                xs.copy_from_slice(ds.obs_row(pos));
            } else {
                for ((v, lo), hi) in xs.iter_mut().zip(low).zip(high) {
                    *v = rng.random_range(*lo..=*hi);
                }
            }
            match kind {
                NegativeKind::RandomStatePositiveAction => ar.copy_from_slice(ds.action_row(pos)),
                NegativeKind::LowConfidenceTransition => {
                    let neg = neg_rows[rng.random_range(0..neg_rows.len())] as usize;
                    xs.copy_from_slice(ds.obs_row(neg));
                    ar.copy_from_slice(ds.action_row(neg));
                }
                _ => far_action(&mut rng, other_action, pos, ar),
            }
        }
    };
    // Two batch buffers: the next batch is assembled (serial work) while the current step trains
    // on the pool, so the second core does not idle through the assembly.
    let (mut x, mut a) = (vec![0.0f32; x_rows * d], vec![0.0f32; batch * w]);
    let (mut next_x, mut next_a) = (x.clone(), a.clone());
    assemble(0, &mut x, &mut a);
    let mut last_loss = 0.0;
    let mut epoch_loss = 0.0;
    for s in 0..total_steps {
        if cancel.load(Ordering::Relaxed) {
            return Err(SiftError::Cancelled);
        }
        let l = crate::nn::step_with_helpers(
            || {
                let out = net.forward_tiled(&x, x_rows, &a, batch, Mode::Train);
                let l = loss::softmax_cross_entropy(out, &labels, 2, &mut grad);
                net.backward(&grad);
                adam.step(&mut net);
                l
            },
            || {
                if s + 1 < total_steps {
                    assemble(s + 1, &mut next_x, &mut next_a);
                }
            },
        );
        std::mem::swap(&mut x, &mut next_x);
        std::mem::swap(&mut a, &mut next_a);
        epoch_loss += f64::from(l);
        if (s + 1) % steps_per_epoch == 0 {
            last_loss = epoch_loss / steps_per_epoch as f64;
            epoch_loss = 0.0;
            progress(Progress::Epoch {
                turn,
                epoch: s / steps_per_epoch,
                epochs,
                loss: last_loss,
            });
        }
    }
    Ok((net, last_loss))
}

/// Runs the filter on `ds`. `cancel` is polled every training step; `progress` hears each turn
/// and epoch. The work runs on a thread of rayon's pool (see [`crate::nn::on_worker_thread`]);
/// the caller waits.
pub fn run(
    ds: &Dataset,
    config: &FilterConfig,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<FilterOutcome> {
    run_reviewed(ds, config, &ReviewLabels::default(), cancel, progress)
}

/// [`run`] honouring an analyst's review labels (see [`ReviewLabels`]): with none, the same
/// run.
pub fn run_reviewed(
    ds: &Dataset,
    config: &FilterConfig,
    review: &ReviewLabels,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<FilterOutcome> {
    if let Some((&e, _)) = review.labels.range(ds.n_episodes()..).next() {
        return Err(SiftError::InvalidArgument(format!(
            "reviewed episode {e} is not in the dataset ({} episodes)",
            ds.n_episodes()
        )));
    }
    crate::nn::on_worker_thread(|| run_on_pool(ds, config, review, cancel, progress))
}

/// The views of the mixture fit, in its order (the return first: it names the expert class).
const VIEWS: [&str; 2] = ["return", "classifier"];

/// The loop stalled when it ends with fewer than this many times its seed episodes selected.
const STALL_FACTOR: usize = 2;

/// Below this agreement (the correlation of the return's and the classifier's rank scores) the
/// classifier is taken to have drifted from what the return tracks. The runs measured: 0.35-0.67
/// where the classifier ranked the experts well, 0.19 and below where it had drifted
/// (docs/RESULTS.md).
const MIN_AGREEMENT: f64 = 0.25;

/// The threshold of the fused quantile: the top half.
const FUSION_THETA: f64 = 0.5;

/// The classifier's view of the episodes for the fit: the mean of the rank scores of the mean
/// p and of the min p (two summaries of one classifier, so one view: as two, the fit would
/// count the classifier's evidence twice).
fn classifier_view(scores: &[EpisodeScore]) -> Vec<f64> {
    let mean: Vec<f64> = scores.iter().map(|s| s.confidence).collect();
    let min: Vec<f64> = scores.iter().map(|s| s.min).collect();
    rank_scores(&mean)
        .iter()
        .zip(rank_scores(&min))
        .map(|(a, b)| (a + b) / 2.0)
        .collect()
}

/// How far apart the return's rank and the classifier's rank put each episode: the absolute
/// difference of the two rank scores the fused rank weighs ([`rank_scores`] of the returns and
/// the classifier's view: the mean of the rank scores of its mean p and min p). Where one view
/// carries the fused rank, an episode the other view places at the opposite end is a confident
/// selection that half the evidence contradicts: an error the cut's neighbourhood never asks
/// about (a failed expert episode at the bottom of the return, a near-expert checkpoint's
/// success at its top). `returns` and `scores` are per episode, in the same order.
pub fn view_disagreement(returns: &[f64], scores: &[EpisodeScore]) -> Vec<f64> {
    rank_scores(returns)
        .iter()
        .zip(classifier_view(scores))
        .map(|(r, c)| (r - c).abs())
        .collect()
}

/// The classifier's view for the diagnostics' mixture fit: the mean of the standardised logits
/// of the mean p and the min p (on their own scales, where the gap between the classes shows:
/// a mixture fitted to rank scores cannot find it, since ranks spread every view evenly).
fn classifier_fit_view(scores: &[EpisodeScore]) -> Vec<f64> {
    let logit = |p: f64| {
        let p = p.clamp(1e-6, 1.0 - 1e-6);
        (p / (1.0 - p)).ln()
    };
    let mean: Vec<f64> = scores.iter().map(|s| logit(s.confidence)).collect();
    let min: Vec<f64> = scores.iter().map(|s| logit(s.min)).collect();
    standardise(&mean)
        .iter()
        .zip(standardise(&min))
        .map(|(a, b)| (a + b) / 2.0)
        .collect()
}

/// Sets each episode's fused rank from the return and its classifier scores.
fn set_fused(scores: &mut [EpisodeScore], returns: &[f64], classifier_weight: f64) {
    let fused = weighted_fused_quantiles(returns, &classifier_view(scores), classifier_weight);
    for (s, q) in scores.iter_mut().zip(fused) {
        s.fused = Some(q);
    }
}

/// Behaviour typicality as the config counts it: its weight and each episode's distance in
/// behaviour to the top half of the fused rank `fused` ([`neighbour_distances`] to the
/// [`NEIGHBOURS`] nearest of its episodes), where the config asks and the run does not trust
/// its classifier (`trusted`: the share check raised its weight). A trusted classifier already
/// tells the near-expert checkpoint apart better than behaviour does; on the push sets
/// measured the third view cost there (docs/RESULTS.md). The descriptors (one pass over the
/// rows) are made only then.
fn typicality(
    ds: &Dataset,
    config: &FilterConfig,
    trusted: bool,
    fused: &[f64],
) -> Option<(f64, Vec<f64>)> {
    let weight = config.typicality_weight.filter(|&w| w > 0.0 && !trusted)?;
    let top_half: Vec<bool> = fused.iter().map(|&q| q >= FUSION_THETA).collect();
    let d = neighbour_distances(&behaviour_descriptors(ds), &top_half, NEIGHBOURS);
    (d.len() == fused.len() && d.iter().all(|v| v.is_finite())).then_some((weight, d))
}

/// The share check of a run's fused rank ([`super::share`]): the expert share its classifiers
/// learn best, and the weight the rank it cuts is at. That is the recipe's, unless `trusted`
/// says the classifier earned more (it separates the rank's splits well enough and, where the
/// rule asks, its loop grew beyond its seed); then `scores`' fused ranks are re-made at the
/// trusted weight and, where asked, the share measured again on them; where the config
/// bounds the cut by the return's own mixture, a cut above its share goes there. The same
/// check with labels and without.
#[allow(clippy::too_many_arguments)]
fn check_share(
    ds: &Dataset,
    config: &FilterConfig,
    trusted: Option<TrustedClassifier>,
    stalled: bool,
    scores: &mut [EpisodeScore],
    returns: &[f64],
    sampling: &Sampling<'_>,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<(ShareEstimate, f64)> {
    let mut weight = config.classifier_weight;
    let mut estimate = fit_share(&share_points(
        ds,
        config,
        scores,
        sampling,
        (&CANDIDATE_SHARES, 0),
        cancel,
        progress,
    )?);
    if config.share_beyond_candidates {
        estimate.use_beyond_candidates();
    }
    // Classifiers that learn the fused rank's own split that well are per-step evidence worth
    // more than the recipe's weight gives it; the share stays the one measured, the ranks it
    // cuts are re-made.
    let separated = trusted.filter(|t| estimate.separation >= t.min_separation);
    // Separated well enough, but the loop's classifier learnt its seed alone.
    estimate.trust_withheld = separated.is_some_and(|t| !t.may_trust(stalled));
    if let Some(trusted) = separated
        && trusted.may_trust(stalled)
        && trusted.classifier_weight != weight
    {
        weight = trusted.classifier_weight;
        set_fused(scores, returns, weight);
        estimate.classifier_weight = Some(weight);
        // The first check labelled its splits by the recipe's rank; on the trusted rank the
        // split at the share is learnt best, and the peak places it.
        if trusted.recheck_share && estimate.used {
            // The first check's classifier seeds: on the same rank it would measure the same
            // points.
            let shares = (&CANDIDATE_SHARES[..], 0);
            let mut curve = share_points(ds, config, scores, sampling, shares, cancel, progress)?;
            // The first fit, on the recipe's rank, bounds the peak where the config asks.
            let bound = trusted
                .max_peak_above_fit
                .map_or(f64::INFINITY, |d| estimate.fit_at_candidates() + d);
            // Recorded where it moved the cut: the candidates peaked above it.
            let peak_bound =
                (peak_share_at_most(&curve, bound) != peak_share(&curve)).then_some(bound);
            // Half a candidate step below the peak: above it the points lean high.
            if trusted.refine_peak
                && let Some(peak) = peak_share_at_most(&curve, bound)
            {
                let below = [refined_share(peak)];
                let salt = CANDIDATE_SHARES.len();
                curve.extend(share_points(
                    ds,
                    config,
                    scores,
                    sampling,
                    (&below, salt),
                    cancel,
                    progress,
                )?);
                curve.sort_by(|a, b| a.share.total_cmp(&b.share));
            }
            if let Some(share) = peak_share_at_most(&curve, bound) {
                estimate.trusted = Some(TrustedShare {
                    share,
                    curve,
                    peak_bound,
                });
            }
        }
    }
    if config.bound_share_by_return {
        estimate.bound_by_return(Fit::new(&[returns]).expert_fraction());
    }
    if let Some(cap) = config.max_untrusted_share {
        // The config's threshold, labels or not: the same check caps the same fits.
        let trusted_from = config
            .trusted_classifier
            .map_or(f64::INFINITY, |t| t.min_separation);
        estimate.cap_untrusted(cap, trusted_from);
    }
    Ok((estimate, weight))
}

/// Each episode's uncertainty: the spread of `statistic` over the classifiers' own scores
/// (for the fused rank: the fusion of the return with each classifier's view); 0 with one
/// classifier. Returns the stability: the fraction of episodes that every classifier puts on
/// the same side of `theta`.
fn set_uncertainty(
    scores: &mut [EpisodeScore],
    member_scores: &[Vec<EpisodeScore>],
    returns: &[f64],
    (statistic, theta): (Statistic, f64),
    (classifier_weight, typicality): (f64, Option<(f64, &[f64])>),
) -> f64 {
    let per_model: Vec<Vec<f64>> = member_scores
        .iter()
        .map(|m| match statistic {
            Statistic::Fused => {
                let q = weighted_fused_quantiles(returns, &classifier_view(m), classifier_weight);
                match typicality {
                    Some((weight, d)) => with_typicality(&q, d, weight),
                    None => q,
                }
            }
            _ => m.iter().map(|s| s.statistic(statistic)).collect(),
        })
        .collect();
    let mut values = Vec::with_capacity(per_model.len());
    let mut stable = 0usize;
    for (e, s) in scores.iter_mut().enumerate() {
        values.clear();
        values.extend(per_model.iter().map(|m| m[e]));
        s.uncertainty = spread(&values);
        let above = values.iter().filter(|&&v| v >= theta).count();
        if above == 0 || above == values.len() {
            stable += 1;
        }
    }
    stable as f64 / scores.len().max(1) as f64
}

/// The negatives and state bounds every classifier of a run draws from.
struct Sampling<'a> {
    mix: NegativeMix,
    low: &'a [f32],
    high: &'a [f32],
}

/// Folds of the reviewed episodes for [`held_out_view`].
const REVIEW_FOLDS: usize = 2;

/// The classifier's view of every episode ([`classifier_view`] of `scores`), except that each
/// reviewed episode's entry comes from a classifier trained without the labels of its fold of
/// the reviewed episodes (the same positives and negatives otherwise, one classifier a fold):
/// what the labels say of the classifier, measured on episodes it did not learn.
#[allow(clippy::too_many_arguments)]
fn held_out_view(
    ds: &Dataset,
    config: &FilterConfig,
    sampling: &Sampling<'_>,
    positives: &[usize],
    scores: &[EpisodeScore],
    review: &ReviewLabels,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<Vec<f64>> {
    let mut view = classifier_view(scores);
    let reviewed: Vec<usize> = review.labels.keys().copied().collect();
    let fold = deal_folds(reviewed.len(), REVIEW_FOLDS, config.seed ^ 0x2E71_E3ED);
    let n_episodes = ds.n_episodes();
    let fused: Vec<f64> = scores
        .iter()
        .map(|s| s.statistic(Statistic::Fused))
        .collect();
    for f in 0..REVIEW_FOLDS.min(reviewed.len()) {
        let held: Vec<usize> = (0..reviewed.len())
            .filter(|&i| fold[i] == f)
            .map(|i| reviewed[i])
            .collect();
        let labelled = |e: usize| review.labels.contains_key(&e) && !held.contains(&e);
        let is_expert_label = |e: usize| labelled(e) && review.labels.get(&e) == Some(&true);
        // The positives without the held-out fold's reviewed experts, unless they were
        // positives the loop found by itself (then they stay, as they would unreviewed).
        let pos: Vec<usize> = positives
            .iter()
            .copied()
            .filter(|e| !held.contains(e) || review.labels.get(e) != Some(&true))
            .chain((0..n_episodes).filter(|&e| is_expert_label(e)))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        if pos.is_empty() {
            continue;
        }
        let is_positive = |e: usize| pos.binary_search(&e).is_ok();
        // The other reviewed non-experts, then the least confident unreviewed episodes.
        let negatives = real_negatives(
            (0..n_episodes)
                .filter(|&e| labelled(e) && review.labels.get(&e) == Some(&false))
                .collect(),
            &fused,
            n_negatives(config, n_episodes),
            |e| is_positive(e) || review.labels.contains_key(&e),
        );
        let pos_rows = rows_of(ds, pos.iter().copied());
        let neg_rows = rows_of(ds, negatives.iter().copied());
        let other_rows = rows_of(ds, (0..n_episodes).filter(|&e| !is_positive(e)));
        let seed = config
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add(0xFE1D_0000 + f as u64);
        let (p, _) = train_member(
            ds,
            config,
            &Sampler {
                pos_rows: &pos_rows,
                other_rows: &other_rows,
                neg_rows: &neg_rows,
                low: sampling.low,
                high: sampling.high,
                mix: sampling.mix,
            },
            seed,
            config.max_turns,
            cancel,
            progress,
        )?;
        let held_view = classifier_view(&episode_scores(ds, &p));
        for &e in &held {
            view[e] = held_view[e];
        }
    }
    Ok(view)
}

/// At most this many episodes take part in the share check (a stratified sample of the fused
/// ranking beyond it): 240 episodes put at least 48 on either side of every candidate split,
/// and keep the check's cost bounded at full scale.
const SHARE_CHECK_EPISODES: usize = 240;
/// Folds of the share check's cross-fitting.
const SHARE_CHECK_FOLDS: usize = 2;
/// Training steps of each share-check classifier at most (the loop's own turns run 200 to a
/// few thousand): 7 candidates x 2 folds of them cost about as much as two of the loop's
/// turns on the 40-120-episode sets, and a bounded time at full scale.
const SHARE_CHECK_MAX_STEPS: usize = 400;

/// The share check ([`super::share`]): for each of `shares`, the top of the fused ranking
/// labelled expert and the rest not, classifiers cross-fitted by episode over
/// [`SHARE_CHECK_FOLDS`] folds (each episode scored by the one that did not train on it), and
/// their ranking AUC against the candidate labels: the measured points (none where the data
/// has too few episodes to split). `salt` offsets the classifiers' seeds, so that a later call
/// on other shares trains other classifiers than the first call's.
fn share_points(
    ds: &Dataset,
    config: &FilterConfig,
    scores: &[EpisodeScore],
    sampling: &Sampling<'_>,
    (shares, salt): (&[f64], usize),
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<Vec<SharePoint>> {
    let fused: Vec<f64> = scores
        .iter()
        .map(|s| s.statistic(Statistic::Fused))
        .collect();
    // The episodes by fused rank, best first; beyond the cap every k-th of them, which keeps
    // the ranking's shares.
    let mut by_rank: Vec<usize> = (0..fused.len()).collect();
    by_rank.sort_by(|&a, &b| fused[b].total_cmp(&fused[a]).then(a.cmp(&b)));
    let stride = by_rank.len().div_ceil(SHARE_CHECK_EPISODES).max(1);
    let sample: Vec<usize> = by_rank.iter().copied().step_by(stride).collect();
    let n = sample.len();
    if n < 2 * CANDIDATE_SHARES.len() {
        return Ok(Vec::new());
    }
    // The same folds for every call on the same data: points of one rank measured in two
    // calls are comparable.
    let fold = deal_folds(n, SHARE_CHECK_FOLDS, config.seed ^ 0x5A4E_C4EC);
    let mut points = Vec::with_capacity(shares.len());
    let mut quiet = |_: Progress| {};
    for (c, &share) in shares.iter().enumerate() {
        progress(Progress::ShareCheck {
            candidate: c,
            candidates: shares.len(),
        });
        // Sample positions 0..k (the best k) are the candidate experts.
        let k = ((share * n as f64).round() as usize).clamp(1, n - 1);
        let is_expert: Vec<bool> = (0..n).map(|i| i < k).collect();
        let mut mean_p = vec![0.0; n];
        let mut min_p = vec![0.0; n];
        for f in 0..SHARE_CHECK_FOLDS {
            let trains_on = |i: usize| fold[i] != f;
            let pos_rows = rows_of(
                ds,
                (0..n)
                    .filter(|&i| is_expert[i] && trains_on(i))
                    .map(|i| sample[i]),
            );
            let neg_rows = rows_of(
                ds,
                (0..n)
                    .filter(|&i| !is_expert[i] && trains_on(i))
                    .map(|i| sample[i]),
            );
            if pos_rows.is_empty() || neg_rows.is_empty() {
                continue;
            }
            let seed = config
                .seed
                .wrapping_mul(1_000_003)
                .wrapping_add(0x5A4E_0000 + ((salt + c) * SHARE_CHECK_FOLDS + f) as u64);
            let (mut net, _) = train_classifier(
                ds,
                config,
                &Sampler {
                    pos_rows: &pos_rows,
                    other_rows: &neg_rows,
                    neg_rows: &neg_rows,
                    low: sampling.low,
                    high: sampling.high,
                    mix: sampling.mix,
                },
                (seed, Some(SHARE_CHECK_MAX_STEPS)),
                config.max_turns,
                cancel,
                &mut quiet,
            )?;
            for i in (0..n).filter(|&i| !trains_on(i)) {
                let (mean, min) = episode_mean_min(&mut net, ds, sample[i]);
                mean_p[i] = mean;
                min_p[i] = min;
            }
        }
        points.push(SharePoint {
            share,
            consistency: (auc(&mean_p, &is_expert) + auc(&min_p, &is_expert)) / 2.0,
        });
    }
    Ok(points)
}

/// The mean and the minimum of p(expert) over one episode's steps under `net` (eval mode).
fn episode_mean_min(net: &mut ConcatNet, ds: &Dataset, episode: usize) -> (f64, f64) {
    let rows = ds.episodes()[episode].rows();
    let (d, w) = (ds.obs_dim(), ds.action_dim());
    let n = rows.len();
    let mut p = vec![0.0f32; n];
    let logits = net.forward(
        &ds.observations()[rows.start * d..rows.end * d],
        &ds.actions()[rows.start * w..rows.end * w],
        n,
        Mode::Eval,
    );
    loss::softmax_probability(logits, 2, 1, &mut p);
    let mean = p.iter().map(|&v| f64::from(v)).sum::<f64>() / n.max(1) as f64;
    let min = p.iter().copied().fold(f32::INFINITY, f32::min);
    (mean, if n == 0 { 0.0 } else { f64::from(min) })
}

/// How many of the least confident episodes serve as real negatives.
fn n_negatives(config: &FilterConfig, n_episodes: usize) -> usize {
    (n_episodes as f64 * config.low_confidence_fraction).floor() as usize
}

/// Marks the reviewed episodes and makes their selection their label.
fn apply_review(scores: &mut [EpisodeScore], review: &ReviewLabels) {
    for (&e, &expert) in &review.labels {
        if let Some(s) = scores.get_mut(e) {
            s.reviewed = true;
            s.selected = expert;
        }
    }
}

/// Deals the episodes into `folds` folds: a seeded shuffle, then round-robin, so the folds
/// differ in size by at most one.
fn deal_folds(n_episodes: usize, folds: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n_episodes).collect();
    // A stream of its own, apart from the classifiers' seeds.
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_F01D));
    let mut fold = vec![0; n_episodes];
    for (i, &e) in order.iter().enumerate() {
        fold[e] = i % folds.max(1);
    }
    fold
}

/// The transitions (row indices) of `episodes`.
fn rows_of(ds: &Dataset, episodes: impl Iterator<Item = usize>) -> Vec<u32> {
    episodes
        .flat_map(|e| ds.episodes()[e].rows().map(|r| r as u32))
        .collect()
}

/// The population standard deviation of `values` (0 for fewer than two).
fn spread(values: &[f64]) -> f64 {
    if values.len() < 2 {
        return 0.0;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt()
}

fn run_on_pool(
    ds: &Dataset,
    config: &FilterConfig,
    review: &ReviewLabels,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<FilterOutcome> {
    crate::nn::flush_denormals();
    let stats = episode_stats(ds);
    let returns: Vec<f64> = stats.iter().map(|s| s.return_).collect();
    let usable_reward = returns.iter().any(|&r| r != returns[0]);
    if !usable_reward && review.counts().0 == 0 {
        return Err(SiftError::FilterSetting {
            setting: "seed_rule",
            message: "every episode has the same return, so the return cannot seed the filter: \
                      label a few episodes expert in a review file first"
                .into(),
        });
    }
    let mut positives = seed_episodes(ds, &returns, &config.seed_rule, review, usable_reward);
    if positives.is_empty() {
        return Err(SiftError::FilterSetting {
            setting: "seed_rule",
            message: if config.seed_rule == SeedRule::Reviewed {
                "seeding from the review needs at least one episode reviewed as expert".into()
            } else {
                "the seed rule selects no episode".into()
            },
        });
    }
    // Reviewed experts the seed rule did not pick: the labels put them in, so the stall test
    // below does not count them as seed.
    let added_experts = review
        .labelled(true)
        .into_iter()
        .filter(|e| !positives.contains(e))
        .count();
    positives = with_review(positives, review);
    let mut theta = match config.threshold {
        Threshold::Fixed { theta } => theta,
        Threshold::Adaptive { cap } => cap,
    };
    let (low, high) = ds.layout().obs_bounds();
    let mut mix = config.negatives;
    let reviewed_negatives = review.labelled(false);
    if !reviewed_negatives.is_empty() && mix.low_confidence_transition <= 0.0 {
        // Reviewed non-experts are real negatives in every recipe: one without them draws
        // them as often as each of its other kinds.
        mix.low_confidence_transition = crate::filter::config::REAL_NEGATIVE_WEIGHT;
    }
    if mix.total_weight() <= 0.0 {
        return Err(SiftError::FilterSetting {
            setting: "negatives",
            message: "every kind of negative has weight zero".into(),
        });
    }
    let n_episodes = ds.n_episodes();
    let folds = config.folds.clamp(1, n_episodes.max(1));
    let fold = deal_folds(n_episodes, folds, config.seed);
    let mut turns = Vec::new();
    let mut scores: Vec<EpisodeScore> = Vec::new();
    let mut step_p = Vec::new();
    let mut fit = Fit::new(&[&returns]);
    // Each classifier's own episode scores, of the previous turn and of this one: the spread
    // of an episode's statistic over them is its uncertainty. Two turns, not one: with one
    // classifier a turn there would be no spread, and the last two turns' classifiers (trained
    // on the same positives once the loop settles, with other seeds) are what the verdict
    // rests on.
    let mut previous_models: Vec<Vec<EpisodeScore>> = Vec::new();
    let mut recent_models: Vec<Vec<EpisodeScore>> = Vec::new();
    // The first turn's scores: its classifier learnt the seed and nothing the loop let in.
    let mut first_turn: Option<Vec<EpisodeScore>> = None;
    // Set when the first turn settled and the next one only measures the spread: its scores
    // and per-step p.
    let mut spread_only: Option<(Vec<EpisodeScore>, Vec<f32>)> = None;
    // The last stability (see `set_uncertainty`).
    let mut stability = 1.0;
    for turn in 0..config.max_turns.max(1) {
        progress(Progress::Turn {
            turn,
            n_positive: positives.len(),
        });
        let is_positive: Vec<bool> = {
            let mut v = vec![false; n_episodes];
            for &e in &positives {
                v[e] = true;
            }
            v
        };
        // The least confident episodes of the previous turn (lowest returns at turn 0), never
        // a positive one. Ranked by the mean when the statistic is one of p's: the bottom of a
        // minimum is a crowd of near-zero values whose order is noise. By the fused rank when
        // it selects: it weighs the return too.
        let ranking: Vec<f64> = if scores.is_empty() {
            returns.clone()
        } else if config.statistic == Statistic::Fused {
            scores
                .iter()
                .map(|s| s.statistic(Statistic::Fused))
                .collect()
        } else {
            scores.iter().map(|s| s.confidence).collect()
        };
        let negatives = real_negatives(
            reviewed_negatives.clone(),
            &ranking,
            n_negatives(config, n_episodes),
            |e| is_positive[e] || review.labels.contains_key(&e),
        );
        let members = config.ensemble.max(1);
        // Per fold: the mean p of its members (the confidences of its episodes), and every
        // member's p (the spread).
        let mut fold_p: Vec<Vec<f32>> = Vec::with_capacity(folds);
        let mut member_p: Vec<Vec<f32>> = Vec::with_capacity(folds * members);
        let mut last_loss = 0.0;
        for f in 0..folds {
            let trains_on = |e: usize| folds == 1 || fold[e] != f;
            let mut pos_rows = rows_of(ds, positives.iter().copied().filter(|&e| trains_on(e)));
            if pos_rows.is_empty() {
                // Every positive lies in this fold (a seed of one episode): train on them.
                pos_rows = rows_of(ds, positives.iter().copied());
            }
            let neg_rows = rows_of(ds, negatives.iter().copied().filter(|&e| trains_on(e)));
            let other_rows = rows_of(
                ds,
                (0..n_episodes).filter(|&e| !is_positive[e] && trains_on(e)),
            );
            let mut p_sum = vec![0.0f32; ds.n_transitions()];
            for member in 0..members {
                let member_seed = config
                    .seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(turn as u64)
                    .wrapping_mul(31)
                    .wrapping_add((f * members + member) as u64);
                let (p, loss) = train_member(
                    ds,
                    config,
                    &Sampler {
                        pos_rows: &pos_rows,
                        other_rows: &other_rows,
                        neg_rows: &neg_rows,
                        low: &low,
                        high: &high,
                        mix,
                    },
                    member_seed,
                    turn,
                    cancel,
                    progress,
                )?;
                last_loss = loss;
                for (s, v) in p_sum.iter_mut().zip(&p) {
                    *s += v / members as f32;
                }
                if folds * members > 1 {
                    member_p.push(p);
                }
            }
            fold_p.push(p_sum);
        }
        // Each episode's per-step p from its own fold's classifier (with one fold, the only one).
        step_p = if folds == 1 {
            fold_p.pop().unwrap_or_default()
        } else {
            let mut p = vec![0.0f32; ds.n_transitions()];
            for (e, ep) in ds.episodes().iter().enumerate() {
                p[ep.rows()].copy_from_slice(&fold_p[fold[e]][ep.rows()]);
            }
            p
        };
        scores = episode_scores(ds, &step_p);
        set_fused(&mut scores, &returns, config.classifier_weight);
        fit = Fit::new(&[&returns, &classifier_fit_view(&scores)]);
        let statistic: Vec<f64> = scores
            .iter()
            .map(|s| s.statistic(config.statistic))
            .collect();
        if let Threshold::Adaptive { cap } = config.threshold {
            theta = adaptive_threshold(&statistic, cap);
        }
        let this_turn: Vec<Vec<EpisodeScore>> = if member_p.is_empty() {
            vec![scores.clone()]
        } else {
            member_p.iter().map(|p| episode_scores(ds, p)).collect()
        };
        recent_models = std::mem::take(&mut previous_models);
        recent_models.extend(this_turn.iter().cloned());
        previous_models = this_turn;
        if let Some((first, first_p)) = spread_only.take() {
            // This turn only measured the spread: the verdict stays the settled first turn's.
            scores = first;
            step_p = first_p;
            fit = Fit::new(&[&returns, &classifier_fit_view(&scores)]);
            stability = set_uncertainty(
                &mut scores,
                &recent_models,
                &returns,
                (config.statistic, theta),
                (config.classifier_weight, None),
            );
            if let Some(first) = &mut first_turn {
                first.clone_from(&scores);
            }
            break;
        }
        stability = set_uncertainty(
            &mut scores,
            &recent_models,
            &returns,
            (config.statistic, theta),
            (config.classifier_weight, None),
        );
        if first_turn.is_none() {
            first_turn = Some(scores.clone());
        }
        for (s, &v) in scores.iter_mut().zip(&statistic) {
            s.selected = v >= theta;
        }
        apply_review(&mut scores, review);
        let selected: Vec<usize> = (0..n_episodes).filter(|&e| scores[e].selected).collect();
        let kept = selected.iter().filter(|&&e| is_positive[e]).count();
        let (entered, left) = (selected.len() - kept, positives.len() - kept);
        progress(Progress::TurnDone {
            turn,
            n_selected: selected.len(),
            entered,
            left,
            theta,
            episodes: scores.clone(),
        });
        turns.push(TurnSummary {
            n_positive: positives.len(),
            loss: last_loss,
            n_selected: selected.len(),
            entered,
            left,
        });
        // Membership is recomputed from scratch each turn; stop when it settles. A turn that
        // selects nothing ends the run too.
        let settled = selected == positives;
        let turns_left = turn + 1 < config.max_turns.max(1);
        if settled && turn == 0 && config.final_fusion && recent_models.len() < 2 && turns_left {
            // With the fusion at the end, a run that settles at once trains one more
            // classifier (another seed, the same positives) to measure the first against;
            // the first turn's verdict stands.
            spread_only = Some((scores.clone(), std::mem::take(&mut step_p)));
            continue;
        }
        if settled || selected.is_empty() {
            break;
        }
        positives = match config.max_growth {
            Some(g) => next_positives(&selected, &statistic, positives.len(), g),
            None => selected,
        };
        positives = with_review(positives, review);
    }
    // The loop stayed at its seed when its classifier found nothing like the seed beyond it
    // (the diagnostics say so): then it learnt what the return picked and nothing else. The
    // seed is the seed rule's; reviewed experts it did not pick are positives the return did
    // not choose, so they count as selected, not as seed. Counted as seed, a loop that grew as
    // far as the one without labels looked stalled and lost the trust its classifier earned
    // (push-hold-15 seed 0: 4 to 11 unlabelled; 6 to 11 and 8 to 14 with five and ten labels).
    let n_seed = turns
        .first()
        .map_or(0, |t: &TurnSummary| t.n_positive)
        .saturating_sub(added_experts);
    let n_selected = scores.iter().filter(|s| s.selected).count();
    let mut statistic = config.statistic;
    let stalled = n_selected < STALL_FACTOR * n_seed;
    let agreement = correlation(&rank_scores(&returns), &classifier_view(&scores));
    // The loop drifted: the classifier's ranking shares next to nothing with the return's
    // (on the lift sets, a classifier that self-trained onto weak episodes). Then the first
    // turn's classifier, which learnt the seed alone, is fused with the return instead.
    let drifted = agreement < MIN_AGREEMENT;
    let mut calibration = None;
    let mut share_estimate = None;
    let sampling = Sampling {
        mix,
        low: &low,
        high: &high,
    };
    if config.final_fusion && statistic != Statistic::Fused {
        if drifted && let Some(first) = first_turn.take() {
            recent_models = vec![first.clone()];
            scores = first;
            set_fused(&mut scores, &returns, config.classifier_weight);
            fit = Fit::new(&[&returns, &classifier_fit_view(&scores)]);
        }
        statistic = Statistic::Fused;
        theta = FUSION_THETA;
        let mut weight = config.classifier_weight;
        let mut typical: Option<(f64, Vec<f64>)> = None;
        if !review.labels.is_empty() {
            // The labels choose how much the classifier counts and where the boundary runs.
            let reviewed: Vec<(usize, bool)> =
                review.labels.iter().map(|(&e, &v)| (e, v)).collect();
            // Each reviewed episode as a classifier that did not learn its label sees it:
            // the run's own classifier trained on it and would always agree with it.
            let view = held_out_view(
                ds, config, &sampling, &positives, &scores, review, cancel, progress,
            )?;
            // Whether the classifier is trusted is the data's to say, labels or not: where the
            // config asks, the same check as without them decides the weight (the labels set
            // only the cut), so a first label does not hand the rank back to the recipe's.
            // Where the labels start from the share the check measured, it runs whole, as
            // without labels.
            let trusted = config.trusted_classifier.filter(|t| t.with_review);
            let prior_sd = config.labels_prior_sd_in_use();
            let (recipe_weight, prior) = match (prior_sd, trusted) {
                (Some(sd), _) => {
                    let (estimate, weight) = check_share(
                        ds,
                        config,
                        trusted,
                        stalled,
                        &mut scores,
                        &returns,
                        &sampling,
                        cancel,
                        progress,
                    )?;
                    let prior = estimate.used.then(|| ThresholdPrior {
                        theta: 1.0 - estimate.cut_share(),
                        sd,
                    });
                    (weight, prior)
                }
                // A loop that stayed at its seed is not trusted whatever its separation: the
                // check is not needed to say so.
                (None, Some(trusted)) if config.estimate_share && trusted.may_trust(stalled) => {
                    let shares = (&CANDIDATE_SHARES[..], 0);
                    let estimate = fit_share(&share_points(
                        ds, config, &scores, &sampling, shares, cancel, progress,
                    )?);
                    let weight = if trusted.trusts(estimate.separation, stalled) {
                        trusted.classifier_weight
                    } else {
                        config.classifier_weight
                    };
                    (weight, None)
                }
                _ => (config.classifier_weight, None),
            };
            // The ranks the threshold is chosen on (the reviewed episodes select themselves
            // whatever their rank; the others keep the run's own view), behaviour counted as
            // without labels.
            let labelled = weighted_fused_quantiles(&returns, &view, recipe_weight);
            // The trusted weight is the one way the recipe's changes.
            let trusted = recipe_weight != config.classifier_weight;
            typical = typicality(ds, config, trusted, &labelled);
            let mut labelled = match &typical {
                Some((w, d)) => with_typicality(&labelled, d, *w),
                None => labelled,
            };
            let mut cut_weight = recipe_weight;
            // Where the check did not trust the classifier, the labels may: they are evidence
            // the check did not have.
            let by_labels = config
                .trusted_classifier
                .filter(|t| t.labels_may_raise && !trusted)
                .and_then(|t| {
                    let at_trusted = weighted_fused_quantiles(&returns, &view, t.classifier_weight);
                    let said = label_trust(&labelled, &at_trusted, t.classifier_weight, &reviewed)?;
                    Some((said, at_trusted))
                });
            let said = by_labels.as_ref().map(|(said, _)| *said);
            if let Some((said, at_trusted)) = by_labels
                && said.raised
            {
                labelled = at_trusted;
                cut_weight = said.trusted_weight;
                // A trusted rank counts no behaviour, as without labels.
                typical = None;
            }
            let mut c = calibrate_on(&labelled, &reviewed, cut_weight, prior);
            c.label_trust = said;
            weight = c.classifier_weight;
            theta = c.theta;
            for (s, q) in scores.iter_mut().zip(labelled) {
                s.fused = Some(q);
            }
            calibration = Some(c);
        } else if config.estimate_share {
            // No labels: the classifier's self-consistency says how many are expert, where it
            // separates the classes well enough to say it; otherwise the top half.
            let (estimate, trusted_weight) = check_share(
                ds,
                config,
                config.trusted_classifier,
                stalled,
                &mut scores,
                &returns,
                &sampling,
                cancel,
                progress,
            )?;
            weight = trusted_weight;
            // One cut, from what the estimate records: the trusted rank's peak, else the fit.
            if estimate.used {
                theta = 1.0 - estimate.cut_share();
            }
            share_estimate = Some(estimate);
        }
        if review.labels.is_empty() {
            let fused: Vec<f64> = scores.iter().map(|s| s.fused.unwrap_or(0.0)).collect();
            let trusted = share_estimate
                .as_ref()
                .is_some_and(|e| e.classifier_weight.is_some());
            typical = typicality(ds, config, trusted, &fused);
            if let Some((w, d)) = &typical {
                for (s, q) in scores.iter_mut().zip(with_typicality(&fused, d, *w)) {
                    s.fused = Some(q);
                }
            }
        }
        if let Some((_, d)) = &typical {
            for (s, &d) in scores.iter_mut().zip(d) {
                s.typical_distance = Some(d);
            }
        }
        stability = set_uncertainty(
            &mut scores,
            &recent_models,
            &returns,
            (statistic, theta),
            (weight, typical.as_ref().map(|(w, d)| (*w, d.as_slice()))),
        );
        for s in &mut scores {
            s.selected = s.statistic(statistic) >= theta;
        }
    }
    apply_review(&mut scores, review);
    let first = ds.origin().first_episode;
    let mut diagnostics = diagnostics(&fit, &scores, &returns, theta, statistic);
    diagnostics.stalled = stalled;
    diagnostics.drifted = drifted;
    diagnostics.stability = stability;
    diagnostics.share = share_estimate;
    let episodes = scores;
    let offset = |v: Vec<usize>| v.into_iter().map(|e| e + first).collect();
    let result = FilterResult {
        version: RESULT_VERSION,
        dataset: ds.origin().path.display().to_string(),
        config: config.clone(),
        seed: config.seed,
        theta_conf: theta,
        statistic,
        turns,
        episodes,
        baselines: Baselines {
            top10: offset(top_fraction(&returns, 0.10)),
            top50: offset(top_fraction(&returns, 0.50)),
        },
        diagnostics: Some(diagnostics),
        review: (!review.labels.is_empty()).then(|| {
            let (experts, not_experts) = review.counts();
            ReviewRecord {
                file: review.source.clone(),
                experts,
                not_experts,
                calibration,
            }
        }),
        overrides: Vec::new(),
    };
    Ok(FilterOutcome {
        result,
        step_probabilities: step_p,
    })
}

/// Pearson's correlation of two columns (0 when either is constant).
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb).sqrt()
    } else {
        0.0
    }
}

/// The last turn's label-free account: the fit's expert fraction, its expected accuracy, the
/// views' separations, and how many episodes the classifiers disagree on.
fn diagnostics(
    fit: &Fit,
    scores: &[EpisodeScore],
    returns: &[f64],
    theta: f64,
    statistic: Statistic,
) -> Diagnostics {
    let separation = fit.separations(&VIEWS);
    let d = |view: usize| separation.get(view).map_or(0.0, |s| s.d_prime);
    let leans_on = if d(0) >= d(1) { "return" } else { "classifier" };
    let n = scores.len().max(1) as f64;
    // An episode is unstable when one spread either side of its statistic crosses theta.
    let unstable = scores
        .iter()
        .filter(|s| {
            let v = s.statistic(statistic);
            s.uncertainty > 0.0 && (v - s.uncertainty < theta) && (v + s.uncertainty >= theta)
        })
        .count();
    Diagnostics {
        expert_fraction: fit.expert_fraction(),
        estimated_accuracy: fit.estimated_accuracy(),
        separation,
        leans_on: leans_on.to_string(),
        mean_uncertainty: scores.iter().map(|s| s.uncertainty).sum::<f64>() / n,
        unstable,
        agreement: correlation(&rank_scores(returns), &classifier_view(scores)),
        stalled: false,
        drifted: false,
        stability: 1.0,
        share: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::layout::ACTION_DIM;
    use crate::dataset::{Episode, Layout, LayoutKind, Origin, Task};
    use crate::filter::share::REFINE_STEP;
    use crate::filter::{EpochSize, NegativeMix, SeedRule, TrustedClassifier};

    #[test]
    fn the_views_disagree_most_where_they_rank_an_episode_at_opposite_ends() {
        let score = |index: usize, p: f64| EpisodeScore {
            index,
            confidence: p,
            min: p / 2.0,
            p10: p / 2.0,
            fused: None,
            uncertainty: 0.0,
            typical_distance: None,
            selected: false,
            reviewed: false,
        };
        // Episode 3 has the highest return and the lowest p; 1 is mid-rank in both.
        let returns = [1.0, 5.0, 3.0, 9.0, 7.0];
        let scores: Vec<EpisodeScore> = [0.2, 0.5, 0.4, 0.1, 0.9]
            .iter()
            .enumerate()
            .map(|(i, &p)| score(i, p))
            .collect();
        let d = view_disagreement(&returns, &scores);
        assert_eq!(d.len(), 5);
        let widest = (0..5).max_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
        assert_eq!(widest, 3, "{d:?}");
        assert!(d.iter().all(|v| v.is_finite() && *v >= 0.0));
        // The same rank in both views: no disagreement.
        let agreed = view_disagreement(
            &[0.1, 0.2, 0.3],
            &[score(0, 0.1), score(1, 0.2), score(2, 0.3)],
        );
        assert!(agreed.iter().all(|v| v.abs() < 1e-12), "{agreed:?}");
    }

    /// 40 episodes of 60 steps: experts (every third episode, and high return) act as a fixed
    /// function of the state; the others act at random.
    fn by_construction() -> (Dataset, Vec<bool>) {
        let layout = Layout::new(Task::Push, LayoutKind::V1);
        let d = layout.obs_dim();
        let (low, high) = layout.obs_bounds();
        let (n_eps, len) = (40, 60);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut obs = vec![0.0f32; n_eps * len * d];
        let mut actions = vec![0.0f32; n_eps * len * ACTION_DIM];
        let mut rewards = vec![0.0f32; n_eps * len];
        let mut timeouts = vec![false; n_eps * len];
        let expert: Vec<bool> = (0..n_eps).map(|e| e % 3 == 0).collect();
        for e in 0..n_eps {
            for t in 0..len {
                let r = e * len + t;
                for j in 0..d {
                    obs[r * d + j] = rng.random_range(low[j]..=high[j]);
                }
                for j in 0..ACTION_DIM {
                    actions[r * ACTION_DIM + j] = if expert[e] {
                        0.3 * (4.0 * obs[r * d + 69 + j]).tanh()
                    } else {
                        rng.random_range(-0.397..0.397)
                    };
                }
                rewards[r] = if expert[e] { 0.9 } else { 0.3 } + 0.001 * e as f32;
            }
            timeouts[e * len + len - 1] = true;
        }
        let episodes = (0..n_eps)
            .map(|e| Episode {
                start: e * len,
                len,
            })
            .collect();
        let ds = Dataset::new(
            layout,
            obs,
            actions,
            rewards,
            timeouts,
            episodes,
            Origin::generated(),
        )
        .unwrap();
        (ds, expert)
    }

    /// The default's shape on the small network: the min p loop, then the final fusion.
    fn fusion_config() -> FilterConfig {
        FilterConfig {
            statistic: Statistic::Min,
            threshold: Threshold::Fixed { theta: 0.05 },
            max_growth: Some(2.0),
            final_fusion: true,
            ..small_config()
        }
    }

    fn small_config() -> FilterConfig {
        FilterConfig {
            seed_rule: SeedRule::TopFraction { fraction: 0.1 },
            negatives: NegativeMix::winners(),
            encoder: vec![64, 32, 18],
            predictor: vec![32],
            batch: 256,
            epochs: 6,
            threshold: Threshold::Fixed { theta: 0.5 },
            max_turns: 4,
            ..FilterConfig::for_task(Task::Push)
        }
    }

    #[test]
    fn finds_every_expert_when_they_differ_by_construction() {
        let (ds, expert) = by_construction();
        let mut events = Vec::new();
        let outcome = run(&ds, &small_config(), &AtomicBool::new(false), &mut |p| {
            events.push(p)
        })
        .unwrap();
        assert_eq!(outcome.episode_probabilities(&ds, 3).len(), 60);
        let result = &outcome.result;
        let selected: Vec<bool> = result.episodes.iter().map(|e| e.selected).collect();
        assert_eq!(
            selected,
            expert,
            "confidences: {:?}",
            result
                .episodes
                .iter()
                .map(|e| e.confidence)
                .collect::<Vec<_>>()
        );
        assert!(result.turns.len() >= 2, "the selection grew from the seed");
        for t in &result.turns {
            assert_eq!(t.n_selected + t.left, t.n_positive + t.entered, "{t:?}");
        }
        assert!(result.turns[0].entered > 0, "{:?}", result.turns);
        let last = result.turns.last().unwrap();
        if result.turns.len() < small_config().max_turns {
            assert_eq!((last.entered, last.left), (0, 0), "a settled run: {last:?}");
        }
        assert!(matches!(
            events.first(),
            Some(Progress::Turn { turn: 0, .. })
        ));
        assert_eq!(result.baselines.top10.len(), 4);
    }

    #[test]
    fn selecting_by_the_min_with_a_growth_cap_also_finds_every_expert() {
        let (ds, expert) = by_construction();
        let config = FilterConfig {
            statistic: Statistic::Min,
            threshold: Threshold::Fixed { theta: 0.05 },
            max_growth: Some(1.5),
            max_turns: 8,
            ..small_config()
        };
        let outcome = run(&ds, &config, &AtomicBool::new(false), &mut |_| {}).unwrap();
        let r = &outcome.result;
        assert_eq!(r.statistic, Statistic::Min);
        for e in &r.episodes {
            assert_eq!(e.selected, e.min >= 0.05, "selected by the min: {e:?}");
        }
        let selected: Vec<bool> = r.episodes.iter().map(|e| e.selected).collect();
        assert_eq!(selected, expert, "turns {:?}", r.turns);
        // The first selection is every expert, but the cap lets the positives grow 4, 6, 9,
        // 14: no turn trains on more than 1.5 times the positives of the one before.
        let trained: Vec<usize> = r.turns.iter().map(|t| t.n_positive).collect();
        assert_eq!(trained[..3], [4, 6, 9], "{:?}", r.turns);
        for w in r.turns.windows(2) {
            assert!(
                w[1].n_positive as f64 <= (w[0].n_positive as f64 * 1.5).ceil(),
                "{:?}",
                r.turns
            );
        }
    }

    #[test]
    fn the_growth_cap_keeps_the_most_confident() {
        let statistic = [0.9, 0.2, 0.8, 0.5, 0.7, 0.8];
        let selected = [0, 2, 3, 4, 5];
        // Two positives, growth 2: four of the five, the lowest (episode 3, 0.5) left out;
        // the tie at 0.8 (2 and 5) is kept whole here.
        assert_eq!(next_positives(&selected, &statistic, 2, 2.0), [0, 2, 4, 5]);
        // Growth 1.5 of 2 = 3: 0.9, then the 0.8 tie by index (2 before 5).
        assert_eq!(next_positives(&selected, &statistic, 2, 1.5), [0, 2, 5]);
        // Under the cap nothing changes.
        assert_eq!(next_positives(&selected, &statistic, 4, 2.0), selected);
    }

    #[test]
    fn the_adaptive_threshold_finds_the_valley() {
        // Two clusters of confidences, around 0.1 and 0.8: the valley lies between them.
        let mut c: Vec<f64> = (0..60)
            .map(|i| 0.05 + 0.1 * (i % 10) as f64 / 10.0)
            .collect();
        c.extend((0..40).map(|i| 0.72 + 0.16 * (i % 10) as f64 / 10.0));
        let t = adaptive_threshold(&c, 0.96);
        assert!(t > 0.2 && t < 0.7, "{t}");
        // Capped.
        assert!(adaptive_threshold(&c, 0.3) <= 0.3);
        // One cluster: no valley, the cap.
        let flat: Vec<f64> = (0..50).map(|i| 0.4 + 0.001 * i as f64).collect();
        let t = adaptive_threshold(&flat, 0.96);
        assert!(t >= 0.4, "{t}");
    }

    #[test]
    fn an_ensemble_also_finds_every_expert() {
        let (ds, expert) = by_construction();
        let config = FilterConfig {
            ensemble: 3,
            threshold: Threshold::Adaptive { cap: 0.96 },
            ..small_config()
        };
        let outcome = run(&ds, &config, &AtomicBool::new(false), &mut |_| {}).unwrap();
        let selected: Vec<bool> = outcome.result.episodes.iter().map(|e| e.selected).collect();
        assert_eq!(
            selected,
            expert,
            "theta {} turns {:?} confidences {:?}",
            outcome.result.theta_conf,
            outcome.result.turns,
            outcome
                .result
                .episodes
                .iter()
                .map(|e| (e.confidence * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn the_classifier_weight_moves_the_fusion_between_the_return_and_the_classifier() {
        let (ds, _) = by_construction();
        let returns: Vec<f64> = episode_stats(&ds).iter().map(|s| s.return_).collect();
        let run_with = |w: f64| {
            let config = FilterConfig {
                classifier_weight: w,
                ..fusion_config()
            };
            run(&ds, &config, &AtomicBool::new(false), &mut |_| {})
                .unwrap()
                .result
        };
        // Weight 0: the fused rank is the return's, so the selection is the top half by return.
        let r = run_with(0.0);
        let selected: Vec<usize> = r
            .episodes
            .iter()
            .filter(|e| e.selected)
            .map(|e| e.index)
            .collect();
        assert_eq!(selected, top_fraction(&returns, 0.5));
        assert_eq!(r.config.classifier_weight, 0.0);
        assert_eq!(r.fused_classifier_weight(), Some(0.0));
        // Weight 1: the order of the fused ranks is the classifier view's alone.
        let r = run_with(1.0);
        let view = classifier_view(&r.episodes);
        for a in &r.episodes {
            for b in &r.episodes {
                if view[a.index] < view[b.index] {
                    assert!(a.fused.unwrap() < b.fused.unwrap(), "{a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn the_final_fusion_selects_the_top_half_of_the_fused_ranking_with_its_uncertainty() {
        let (ds, expert) = by_construction();
        let config = fusion_config();
        let r = run(&ds, &config, &AtomicBool::new(false), &mut |_| {})
            .unwrap()
            .result;
        assert_eq!(r.statistic, Statistic::Fused);
        assert_eq!(r.theta_conf, 0.5);
        for e in &r.episodes {
            let p = e.fused.unwrap();
            assert!((0.0..=1.0).contains(&p), "{e:?}");
            assert_eq!(e.selected, p >= 0.5, "{e:?}");
            assert!(e.uncertainty >= 0.0 && e.uncertainty.is_finite(), "{e:?}");
        }
        // At least two classifiers scored every episode (a second turn's, or one trained only
        // for the spread when the first turn settled).
        assert!(
            r.episodes.iter().any(|e| e.uncertainty > 0.0),
            "{:?}",
            r.turns
        );
        // The top half: every expert (14 of 40) and the six weak episodes ranked next.
        let selected: Vec<bool> = r.episodes.iter().map(|e| e.selected).collect();
        assert_eq!(selected.iter().filter(|&&s| s).count(), 20);
        for (e, (&s, &x)) in selected.iter().zip(&expert).enumerate() {
            assert!(s || !x, "expert {e} left out: {selected:?}");
        }
        let d = r.diagnostics.unwrap();
        assert!((d.expert_fraction - 14.0 / 40.0).abs() < 0.15, "{d:?}");
        assert!(
            d.estimated_accuracy >= 0.5 && d.estimated_accuracy <= 1.0,
            "{d:?}"
        );
        assert_eq!(d.separation.len(), 2);
        assert!(!d.stalled, "{d:?}");
        // One turn only: no turn to spare for the spread, and the per-step p stay whole.
        let one = FilterConfig {
            max_turns: 1,
            ..config
        };
        let outcome = run(&ds, &one, &AtomicBool::new(false), &mut |_| {}).unwrap();
        assert_eq!(outcome.step_probabilities.len(), ds.n_transitions());
        assert_eq!(outcome.result.turns.len(), 1);
    }

    #[test]
    fn the_share_check_cuts_at_the_share_its_classifiers_learn_best() {
        // 14 of 40 episodes expert, their actions a function of the state: the split at the
        // top 35 % is the one a classifier learns, and the cut goes there, not at the half.
        let (ds, expert) = by_construction();
        let config = FilterConfig {
            estimate_share: true,
            ..fusion_config()
        };
        let mut checks = 0;
        let r = run(&ds, &config, &AtomicBool::new(false), &mut |p| {
            if let Progress::ShareCheck { candidates, .. } = p {
                assert_eq!(candidates, CANDIDATE_SHARES.len());
                checks += 1;
            }
        })
        .unwrap()
        .result;
        assert_eq!(checks, CANDIDATE_SHARES.len());
        let share = r.diagnostics.as_ref().unwrap().share.clone().unwrap();
        assert_eq!(share.curve.len(), CANDIDATE_SHARES.len());
        assert!(share.used, "{share:?}");
        assert!((share.share - 0.35).abs() <= 0.1, "{share:?}");
        assert!(share.separation >= 0.9, "{share:?}");
        assert!((r.theta_conf - (1.0 - share.share)).abs() < 1e-12);
        let selected: Vec<bool> = r.episodes.iter().map(|e| e.selected).collect();
        let n_selected = selected.iter().filter(|&&s| s).count();
        assert!((10..=18).contains(&n_selected), "{n_selected}");
        let wrong = selected.iter().zip(&expert).filter(|(s, x)| s != x).count();
        assert!(wrong <= 4, "{wrong} wrong: {selected:?}");
        assert_eq!(share.classifier_weight, None);
        assert_eq!(
            share.return_bound, None,
            "the config does not bound the cut"
        );
        assert_eq!(r.fused_classifier_weight(), Some(config.classifier_weight));
        // Bounded by the return's mixture: the same check (the same seeds), the cut at the
        // lower of its share and the return's, and the bound recorded where it bound.
        let bounded = run(
            &ds,
            &FilterConfig {
                bound_share_by_return: true,
                ..config.clone()
            },
            &AtomicBool::new(false),
            &mut |_| {},
        )
        .unwrap()
        .result;
        let d = bounded.diagnostics.as_ref().unwrap();
        let b = d.share.clone().unwrap();
        assert_eq!(
            (b.share, b.curve.clone()),
            (share.share, share.curve.clone())
        );
        let returns: Vec<f64> = episode_stats(&ds).iter().map(|s| s.return_).collect();
        let by_return = Fit::new(&[&returns]).expert_fraction();
        assert_eq!(
            b.return_bound,
            (by_return < share.share).then_some(by_return)
        );
        assert!((bounded.theta_conf - (1.0 - share.share.min(by_return))).abs() < 1e-12);
        for e in &bounded.episodes {
            assert_eq!(e.selected, e.fused.unwrap() >= bounded.theta_conf);
        }
        // Capped where the classifier is not trusted (the config trusts none: every fit): the
        // same check, the cut at the cap below the share, and the cap recorded.
        let capped = run(
            &ds,
            &FilterConfig {
                max_untrusted_share: Some(0.2),
                ..config.clone()
            },
            &AtomicBool::new(false),
            &mut |_| {},
        )
        .unwrap()
        .result;
        let c = capped.diagnostics.as_ref().unwrap().share.clone().unwrap();
        assert_eq!((c.share, &c.curve), (share.share, &share.curve));
        assert_eq!((c.untrusted_cap, c.cut_share()), (Some(0.2), 0.2));
        assert!((capped.theta_conf - 0.8).abs() < 1e-12);
        let n_capped = capped.episodes.iter().filter(|e| e.selected).count();
        assert!(n_capped <= 9 && n_capped < n_selected, "{n_capped}");
        // A classifier that separates that well is trusted where the config says so: the same
        // share, cut on the ranks of the classifier alone.
        let trusting_with = |min_separation: f64, (recheck_share, refine_peak): (bool, bool)| {
            let config = FilterConfig {
                trusted_classifier: trusted(
                    min_separation,
                    (recheck_share, refine_peak),
                    (false, false),
                ),
                ..config.clone()
            };
            let mut checks = 0;
            let r = run(&ds, &config, &AtomicBool::new(false), &mut |p| {
                checks += usize::from(matches!(p, Progress::ShareCheck { .. }));
            })
            .unwrap()
            .result;
            (r, checks)
        };
        let trusting = |min_separation: f64| trusting_with(min_separation, (false, false)).0;
        let t = trusting(share.separation);
        let t_share = t.diagnostics.as_ref().unwrap().share.clone().unwrap();
        assert_eq!((t_share.share, t.theta_conf), (share.share, r.theta_conf));
        assert_eq!(t_share.classifier_weight, Some(1.0));
        assert_eq!(t_share.trusted, None);
        // Measured again on the trusted rank where the config asks: a second check, cut at
        // its curve's peak, the first fit kept beside it; the ranks the same as without.
        let (rt, checks) = trusting_with(share.separation, (true, false));
        assert_eq!(checks, 2 * CANDIDATE_SHARES.len());
        let rt_share = rt.diagnostics.as_ref().unwrap().share.clone().unwrap();
        let again = rt_share.trusted.clone().unwrap();
        assert_eq!(again.curve.len(), CANDIDATE_SHARES.len());
        assert_eq!(peak_share(&again.curve), Some(again.share));
        assert_eq!(rt_share.cut_share(), again.share);
        assert_eq!(rt_share.share, share.share);
        assert!((again.share - 0.35).abs() <= 0.1, "{again:?}");
        assert!((rt.theta_conf - (1.0 - again.share)).abs() < 1e-12);
        for (a, b) in rt.episodes.iter().zip(&t.episodes) {
            assert_eq!(a.fused, b.fused);
        }
        // Cut at the trusted rank's peak, at most 4 of the 40 episodes on the wrong side.
        let wrong = |r: &FilterResult| {
            r.episodes
                .iter()
                .zip(&expert)
                .filter(|(e, x)| e.selected != **x)
                .count()
        };
        assert!(wrong(&rt) <= 4, "{} wrong", wrong(&rt));
        // Bounded by the first fit where the config asks, the bound below that peak: the same
        // points, the cut at the best of those up to the bound, and the bound recorded.
        let bound = again.share - 0.09;
        let bounded_config = FilterConfig {
            trusted_classifier: trusted(share.separation, (true, false), (false, false)).map(|t| {
                TrustedClassifier {
                    max_peak_above_fit: Some(bound - share.share),
                    ..t
                }
            }),
            ..config.clone()
        };
        let rb = run(&ds, &bounded_config, &AtomicBool::new(false), &mut |_| {})
            .unwrap()
            .result;
        let rb_share = rb.diagnostics.as_ref().unwrap().share.clone().unwrap();
        match (peak_share_at_most(&again.curve, bound), rb_share.trusted) {
            (Some(cut), Some(b)) => {
                assert_eq!((b.share, &b.curve), (cut, &again.curve));
                assert!((b.peak_bound.unwrap() - bound).abs() < 1e-12, "{b:?}");
                assert!((rb.theta_conf - (1.0 - cut)).abs() < 1e-12);
            }
            // No candidate up to the bound: no trusted cut, the first fit's instead.
            (None, b) => assert_eq!(b, None),
            (cut, b) => panic!("{cut:?} {b:?}"),
        }
        // Refined where the config asks: one more split half a candidate step below the
        // second curve's peak, the cut at the better of the two; the second curve's own points
        // as they were.
        let (rr, checks) = trusting_with(share.separation, (true, true));
        assert_eq!(checks, 2 * CANDIDATE_SHARES.len() + 1);
        let refined = rr
            .diagnostics
            .clone()
            .unwrap()
            .share
            .unwrap()
            .trusted
            .unwrap();
        let (grid, halves): (Vec<SharePoint>, Vec<SharePoint>) = refined
            .curve
            .iter()
            .partition(|p| CANDIDATE_SHARES.contains(&p.share));
        assert_eq!(grid, again.curve);
        assert_eq!(halves.len(), 1, "{refined:?}");
        assert!((halves[0].share - (again.share - REFINE_STEP)).abs() < 1e-12);
        assert!(refined.curve.is_sorted_by(|a, b| a.share < b.share));
        assert_eq!(peak_share(&refined.curve), Some(refined.share));
        assert!(refined.share == again.share || refined.share == halves[0].share);
        assert!((rr.theta_conf - (1.0 - refined.share)).abs() < 1e-12);
        for (a, b) in rr.episodes.iter().zip(&rt.episodes) {
            assert_eq!(a.fused, b.fused);
        }
        assert!(wrong(&rr) <= 4, "{} wrong", wrong(&rr));
        assert_eq!(t.fused_classifier_weight(), Some(1.0));
        let view = classifier_view(&t.episodes);
        for a in &t.episodes {
            for b in &t.episodes {
                if view[a.index] < view[b.index] {
                    assert!(a.fused.unwrap() < b.fused.unwrap(), "{a:?} {b:?}");
                }
            }
        }
        // Below the config's separation the recipe's weight stays: the same result as without.
        let untrusted = trusting(share.separation + 1e-9);
        assert_eq!(untrusted.episodes, r.episodes);
        assert_eq!(
            untrusted.fused_classifier_weight(),
            Some(config.classifier_weight)
        );
        // Labels set the cut instead: no check.
        let reviewed = run_reviewed(
            &ds,
            &config,
            &review(&[(0, true), (39, false)]),
            &AtomicBool::new(false),
            &mut |_| {},
        )
        .unwrap()
        .result;
        assert!(reviewed.diagnostics.unwrap().share.is_none());
        // Where the config asks, the labels still set the cut but the same check says whether
        // the classifier is trusted: the labelled rank is made at the weight it says.
        let review_trusting = |min_separation: f64| {
            let config = FilterConfig {
                trusted_classifier: trusted(min_separation, (true, true), (true, false)),
                ..config.clone()
            };
            let mut checks = 0;
            let r = run_reviewed(
                &ds,
                &config,
                &review(&[(0, true), (39, false)]),
                &AtomicBool::new(false),
                &mut |p| checks += usize::from(matches!(p, Progress::ShareCheck { .. })),
            )
            .unwrap()
            .result;
            (r, checks)
        };
        // A separation is at least 0.5 (chance) and at most 1.
        for (min_separation, weight) in [(0.5, 1.0), (1.0 + 1e-9, config.classifier_weight)] {
            let (r, checks) = review_trusting(min_separation);
            assert_eq!(checks, CANDIDATE_SHARES.len());
            assert!(r.diagnostics.as_ref().unwrap().share.is_none());
            assert_eq!(r.fused_classifier_weight(), Some(weight));
            assert!(r.episodes[0].selected && !r.episodes[39].selected);
        }
        // Without the setting (`--no-estimate-share`): no check, the top half.
        let plain = run(&ds, &fusion_config(), &AtomicBool::new(false), &mut |_| {})
            .unwrap()
            .result;
        assert!(plain.diagnostics.unwrap().share.is_none());
        assert_eq!(plain.theta_conf, 0.5);
    }

    #[test]
    fn an_untrusted_rank_counts_behaviour_and_keeps_its_cut() {
        let (ds, _) = by_construction();
        let plain_config = FilterConfig {
            estimate_share: true,
            ..fusion_config()
        };
        let config = FilterConfig {
            typicality_weight: Some(0.25),
            ..plain_config.clone()
        };
        let go = |config: &FilterConfig, labels: &[(usize, bool)]| {
            run_reviewed(
                &ds,
                config,
                &review(labels),
                &AtomicBool::new(false),
                &mut |_| {},
            )
            .unwrap()
            .result
        };
        let plain = go(&plain_config, &[]);
        let counted = go(&config, &[]);
        assert_eq!(plain.fused_typicality_weight(), None);
        assert!(plain.episodes.iter().all(|e| e.typical_distance.is_none()));
        assert_eq!(counted.fused_typicality_weight(), Some(0.25));
        for e in &counted.episodes {
            let d = e.typical_distance.unwrap();
            assert!(d.is_finite() && d >= 0.0, "{e:?}");
            assert_eq!(e.selected, e.fused.unwrap() >= counted.theta_conf, "{e:?}");
            assert!(e.uncertainty.is_finite() && e.uncertainty >= 0.0, "{e:?}");
        }
        // The same check, the same cut, as many selected: behaviour reorders, it does not
        // move the share.
        assert_eq!(counted.theta_conf, plain.theta_conf);
        let n = |r: &FilterResult| r.episodes.iter().filter(|e| e.selected).count();
        assert_eq!(n(&counted), n(&plain));
        // A classifier the check trusts is not second-guessed.
        let trusted_config = FilterConfig {
            trusted_classifier: trusted(0.5, (false, false), (true, false)),
            ..config.clone()
        };
        let t = go(&trusted_config, &[]);
        assert_eq!(t.fused_classifier_weight(), Some(1.0));
        assert_eq!(t.fused_typicality_weight(), None);
        // With labels behaviour counts as without, and the labels still decide their own.
        let labelled = go(&config, &[(0, true), (1, false)]);
        assert_eq!(labelled.fused_typicality_weight(), Some(0.25));
        assert!(labelled.episodes[0].selected && !labelled.episodes[1].selected);
    }

    #[test]
    fn labels_start_from_the_share_the_check_measured_where_the_config_asks() {
        let (ds, expert) = by_construction();
        let config = FilterConfig {
            estimate_share: true,
            labels_prior_sd: Some(0.1),
            ..fusion_config()
        };
        let checked =
            |config: &FilterConfig, labels: &[(usize, bool)]| checked_run(&ds, config, labels);
        // Without labels the run is the one without the setting; its labels would start
        // from its cut.
        let (plain, _) = checked(&config, &[]);
        let share = plain.diagnostics.as_ref().unwrap().share.clone().unwrap();
        assert!(share.used, "{share:?}");
        let measured = ThresholdPrior {
            theta: 1.0 - share.cut_share(),
            sd: 0.1,
        };
        assert_eq!(plain.labels_prior(), Some(measured));
        let without = FilterConfig {
            labels_prior_sd: None,
            ..config.clone()
        };
        let (unset, _) = checked(&without, &[]);
        assert_eq!(unset.episodes, plain.episodes);
        assert_eq!(unset.labels_prior(), None);
        // With labels the whole check runs (no trust configured: one curve) and the labels'
        // threshold starts at its cut.
        let labels = [(0, true), (1, false)];
        let (r, checks) = checked(&config, &labels);
        assert_eq!(checks, CANDIDATE_SHARES.len());
        let c = r.review.as_ref().unwrap().calibration.unwrap();
        let prior = c.prior.unwrap();
        assert_eq!(prior.sd, 0.1);
        // 14 of the 40 episodes are expert.
        assert!((1.0 - prior.theta - 0.35).abs() <= 0.1, "{prior:?}");
        assert_eq!(r.labels_prior(), c.prior);
        assert!(r.diagnostics.as_ref().unwrap().share.is_none());
        assert_eq!(r.theta_conf, c.theta);
        assert!(r.episodes[0].selected && !r.episodes[1].selected);
        let wrong = r
            .episodes
            .iter()
            .zip(&expert)
            .filter(|(e, x)| e.selected != **x)
            .count();
        assert!(wrong <= 4, "{wrong} wrong");
        // Without the setting the labels start from the top half, and no check runs.
        let (top_half, checks) = checked(&without, &labels);
        assert_eq!(checks, 0);
        assert_eq!(top_half.review.unwrap().calibration.unwrap().prior, None);
    }

    #[test]
    fn a_loop_that_stayed_at_its_seed_keeps_the_recipes_weight() {
        let (ds, _) = by_construction();
        let config = stalling_config();
        let trusting = |min_separation: f64, unless_stalled: bool| FilterConfig {
            trusted_classifier: trusted(min_separation, (true, true), (true, unless_stalled)),
            ..config.clone()
        };
        let checked =
            |config: &FilterConfig, labels: &[(usize, bool)]| checked_run(&ds, config, labels);
        // Every separation (at least 0.5) passes 0.5: without the rule the stalled run trusts.
        let (trusted, _) = checked(&trusting(0.5, false), &[]);
        assert!(trusted.diagnostics.as_ref().unwrap().stalled);
        assert_eq!(trusted.fused_classifier_weight(), Some(1.0));
        // With it the run is the untrusted one (no separation passes 1 + 1e-9), saying why.
        let (withheld, checks) = checked(&trusting(0.5, true), &[]);
        let (untrusted, _) = checked(&trusting(1.0 + 1e-9, true), &[]);
        assert_eq!(checks, CANDIDATE_SHARES.len());
        assert_eq!(withheld.episodes, untrusted.episodes);
        assert_eq!(withheld.theta_conf, untrusted.theta_conf);
        assert_eq!(
            withheld.fused_classifier_weight(),
            Some(config.classifier_weight)
        );
        let share = withheld.diagnostics.unwrap().share.unwrap();
        assert!(share.trust_withheld && share.trusted.is_none(), "{share:?}");
        assert!(!untrusted.diagnostics.unwrap().share.unwrap().trust_withheld);
        // With labels the check that would only set the weight is not run.
        let labels = [(0, true), (39, false)];
        let (reviewed, checks) = checked(&trusting(0.5, true), &labels);
        assert_eq!(checks, 0);
        assert_eq!(
            reviewed.fused_classifier_weight(),
            Some(config.classifier_weight)
        );
        assert!(reviewed.episodes[0].selected && !reviewed.episodes[39].selected);
    }

    #[test]
    fn the_stall_test_counts_the_loops_own_seed_not_the_reviewed_experts() {
        let (ds, expert) = by_construction();
        let config = fusion_config();
        let (alone, _) = checked_run(&ds, &config, &[]);
        assert!(!alone.diagnostics.unwrap().stalled, "{:?}", alone.turns);
        // Eight reviewed experts below the seed (the top 10 % by return: experts 30, 33, 36
        // and 39): the first turn trains on 12, and a loop that selects the 14 experts and
        // nothing else is under twice that, but its classifier learnt more than the seed of 4.
        let labels: Vec<(usize, bool)> =
            (0..24).filter(|&e| expert[e]).map(|e| (e, true)).collect();
        assert_eq!(labels.len(), 8);
        let (reviewed, _) = checked_run(&ds, &config, &labels);
        let (first, last) = (&reviewed.turns[0], reviewed.turns.last().unwrap());
        assert_eq!(first.n_positive, 12, "{:?}", reviewed.turns);
        assert!(
            last.n_selected < STALL_FACTOR * first.n_positive,
            "counted as seed, the reviewed experts would stall the loop: {:?}",
            reviewed.turns
        );
        assert!(
            !reviewed.diagnostics.unwrap().stalled,
            "{:?}",
            reviewed.turns
        );
        // Reviewed experts the seed rule picked stay seed: the seed of 4 reviewed is the
        // unlabelled run's seed.
        let in_seed = [(30, true), (33, true), (36, true), (39, true)];
        let (seeded, _) = checked_run(&ds, &config, &in_seed);
        assert_eq!(seeded.turns[0].n_positive, 4);
        assert!(!seeded.diagnostics.unwrap().stalled);
    }

    #[test]
    fn labels_may_raise_an_untrusted_runs_weight_and_say_so() {
        let (ds, expert) = by_construction();
        // A stalled loop (as above) whose trust the check withholds.
        let base = stalling_config();
        let config = |labels_may_raise| FilterConfig {
            trusted_classifier: trusted(0.5, (true, true), (true, true)).map(|t| {
                TrustedClassifier {
                    labels_may_raise,
                    ..t
                }
            }),
            ..base.clone()
        };
        let expert = &expert;
        let of = |x: bool| (0..40).filter(move |&e| expert[e] == x).take(2);
        let labels: Vec<(usize, bool)> = of(true)
            .map(|e| (e, true))
            .chain(of(false).map(|e| (e, false)))
            .collect();
        let (raised, _) = checked_run(&ds, &config(true), &labels);
        let c = raised.review.as_ref().unwrap().calibration.unwrap();
        let said = c
            .label_trust
            .expect("two of either class reviewed: the labels have a say");
        assert_eq!(said.trusted_weight, 1.0);
        // The weight the rank was cut at is the one the labels chose, and typicality is not
        // counted on a trusted rank.
        let weight = if said.raised {
            1.0
        } else {
            base.classifier_weight
        };
        assert_eq!(raised.fused_classifier_weight(), Some(weight), "{said:?}");
        assert_eq!(c.classifier_weight, weight);
        for &(e, x) in &labels {
            assert_eq!(raised.episodes[e].selected, x, "reviewed episode {e}");
        }
        // Without the setting, or with one label of a class, the labels have no say.
        let (kept, _) = checked_run(&ds, &config(false), &labels);
        let kept_c = kept.review.as_ref().unwrap().calibration.unwrap();
        assert_eq!(kept_c.label_trust, None);
        assert_eq!(kept.fused_classifier_weight(), Some(base.classifier_weight));
        let (few, _) = checked_run(&ds, &config(true), &labels[1..]);
        assert_eq!(few.review.unwrap().calibration.unwrap().label_trust, None);
    }

    /// The fusion config with the share check and a seed of 60 % of the 40 episodes: the loop
    /// cannot select twice that, so it stalls.
    fn stalling_config() -> FilterConfig {
        FilterConfig {
            seed_rule: SeedRule::TopFraction { fraction: 0.6 },
            estimate_share: true,
            ..fusion_config()
        }
    }

    /// A run with these review labels, and how many share-check candidates it measured.
    fn checked_run(
        ds: &Dataset,
        config: &FilterConfig,
        labels: &[(usize, bool)],
    ) -> (FilterResult, usize) {
        let mut checks = 0;
        let r = run_reviewed(
            ds,
            config,
            &review(labels),
            &AtomicBool::new(false),
            &mut |p| {
                checks += usize::from(matches!(p, Progress::ShareCheck { .. }));
            },
        )
        .unwrap()
        .result;
        (r, checks)
    }

    /// Trust at `classifier_weight` 1.0 from `min_separation`, the trusted check and its
    /// refinement as `(recheck_share, refine_peak)`, `with_review` and `unless_stalled` as given.
    fn trusted(
        min_separation: f64,
        (recheck_share, refine_peak): (bool, bool),
        (with_review, unless_stalled): (bool, bool),
    ) -> Option<TrustedClassifier> {
        Some(TrustedClassifier {
            min_separation,
            classifier_weight: 1.0,
            recheck_share,
            refine_peak,
            with_review,
            unless_stalled,
            max_peak_above_fit: None,
            labels_may_raise: false,
        })
    }

    fn review(labels: &[(usize, bool)]) -> ReviewLabels {
        ReviewLabels {
            source: Some("r.review.csv".into()),
            labels: labels.iter().copied().collect(),
        }
    }

    #[test]
    fn reviewed_episodes_select_themselves_and_teach_the_fusion() {
        let (ds, expert) = by_construction();
        let config = fusion_config();
        let cancel = AtomicBool::new(false);
        let plain = run(&ds, &config, &cancel, &mut |_| {}).unwrap().result;
        // Two weak episodes the top half let in, which the analyst calls not expert, and an
        // expert they confirm.
        let let_in: Vec<usize> = (0..40)
            .filter(|&e| !expert[e] && plain.episodes[e].selected)
            .take(2)
            .collect();
        assert_eq!(let_in.len(), 2, "the top half lets in weak episodes");
        let mut labels = vec![(0, true)];
        labels.extend(let_in.iter().map(|&e| (e, false)));
        let r = run_reviewed(&ds, &config, &review(&labels), &cancel, &mut |_| {})
            .unwrap()
            .result;
        for &e in &let_in {
            assert!(!r.episodes[e].selected, "reviewed non-expert {e} selected");
        }
        assert_eq!(r.episodes.iter().filter(|e| e.reviewed).count(), 3);
        let record = r.review.as_ref().unwrap();
        assert_eq!((record.experts, record.not_experts), (1, 2));
        assert_eq!(record.file.as_deref(), Some("r.review.csv"));
        // Two non-experts above the median and no expert below it: the threshold moves up
        // (14 of the 40 episodes are expert), with a spread, and every expert is still in.
        let c = record.calibration.unwrap();
        assert_eq!(r.theta_conf, c.theta);
        assert!(c.theta > 0.5 && c.errors == 0, "{c:?}");
        assert!(c.theta_sd.is_some_and(|sd| sd > 0.0), "{c:?}");
        for (e, score) in r.episodes.iter().enumerate() {
            if expert[e] {
                assert!(score.selected, "expert {e} left out");
            }
        }
        let n_selected = |r: &FilterResult| r.episodes.iter().filter(|e| e.selected).count();
        assert!(
            n_selected(&r) < n_selected(&plain),
            "the selection shrinks toward 14"
        );
        // An analyst may overrule everything: expert 39, the highest return (a seed), is not
        // expert to them, weak episode 1 is. Neither the seed nor the scores decide then.
        let overruled = review(&[(39, false), (1, true)]);
        let r = run_reviewed(&ds, &config, &overruled, &cancel, &mut |_| {})
            .unwrap()
            .result;
        assert!(!r.episodes[39].selected && r.episodes[39].reviewed);
        assert!(r.episodes[1].selected && r.episodes[1].reviewed);
        assert_eq!(r.turns[0].n_positive, 4, "the seed without 39, with 1");
        // An unknown episode is refused before any work.
        let err =
            run_reviewed(&ds, &config, &review(&[(40, true)]), &cancel, &mut |_| {}).unwrap_err();
        assert!(err.to_string().contains("episode 40"), "{err}");
    }

    #[test]
    fn without_a_usable_reward_the_review_seeds_the_loop() {
        let (ds, expert) = by_construction();
        let flat = Dataset::new(
            ds.layout().clone(),
            ds.observations().to_vec(),
            ds.actions().to_vec(),
            vec![0.5; ds.n_transitions()],
            ds.timeouts().to_vec(),
            ds.episodes().to_vec(),
            Origin::generated(),
        )
        .unwrap();
        let config = small_config();
        let cancel = AtomicBool::new(false);
        let labels = review(&[
            (0, true),
            (3, true),
            (6, true),
            (9, true),
            (1, false),
            (2, false),
        ]);
        let r = run_reviewed(&flat, &config, &labels, &cancel, &mut |_| {})
            .unwrap()
            .result;
        assert_eq!(r.turns[0].n_positive, 4, "seeded by the reviewed experts");
        let selected: Vec<bool> = r.episodes.iter().map(|e| e.selected).collect();
        assert_eq!(selected, expert, "every expert, nothing else");
        // Without labels there is nothing to seed from, and the run says so.
        let err = run(&flat, &config, &cancel, &mut |_| {}).unwrap_err();
        assert!(err.to_string().contains("same return"), "{err}");
        // --seed-from review without a reviewed expert says what is missing.
        let from_review = FilterConfig {
            seed_rule: SeedRule::Reviewed,
            ..small_config()
        };
        let err = run_reviewed(
            &ds,
            &from_review,
            &review(&[(1, false)]),
            &cancel,
            &mut |_| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("reviewed as expert"), "{err}");
    }

    #[test]
    fn a_run_without_the_fusion_keeps_its_statistic_and_still_has_diagnostics() {
        let (ds, _) = by_construction();
        let r = run(&ds, &small_config(), &AtomicBool::new(false), &mut |_| {})
            .unwrap()
            .result;
        assert_eq!(r.statistic, Statistic::Mean);
        assert!(r.diagnostics.is_some());
        // One classifier a turn: its spread is over the last two turns' classifiers.
        if r.turns.len() >= 2 {
            assert!(r.episodes.iter().any(|e| e.uncertainty > 0.0));
        }
        for e in &r.episodes {
            assert_eq!(e.selected, e.confidence >= 0.5, "{e:?}");
        }
    }

    #[test]
    fn a_bound_on_the_steps_shortens_large_turns_only() {
        let unbounded = FilterConfig::for_task(Task::Push);
        let bounded = FilterConfig {
            max_steps_per_turn: Some(2_000),
            ..unbounded.clone()
        };
        // The full-scale seed: 374 episodes of 750 steps, 274 steps a winners' epoch at 1,024
        // rows (half of them positive: two epochs pass over the positives once).
        let full_scale = 374 * 750;
        assert_eq!(
            Schedule::of(&unbounded, full_scale, 1024),
            Schedule {
                steps_per_epoch: 274,
                steps: 5_480,
                steps_per_pass: 548,
            }
        );
        assert_eq!(
            Schedule::of(&bounded, full_scale, 1024),
            Schedule {
                steps_per_epoch: 100,
                steps: 2_000,
                steps_per_pass: 548,
            },
            "the epoch shrinks, the pass over the positives does not"
        );
        // A dev set's 60 positive episodes: 44 steps an epoch, under the bound's 100.
        for n in [9_000, 60 * 750, 136 * 750] {
            assert_eq!(
                Schedule::of(&bounded, n, 1024),
                Schedule::of(&unbounded, n, 1024),
                "{n} positive rows"
            );
        }
        // Every positive once an epoch: the same pass, the bound the same.
        let every = FilterConfig {
            epoch_size: EpochSize::EveryPositive,
            ..bounded
        };
        assert_eq!(
            Schedule::of(&every, full_scale, 1024),
            Schedule {
                steps_per_epoch: 100,
                steps: 2_000,
                steps_per_pass: 548,
            }
        );
    }

    #[test]
    fn folds_score_each_episode_with_a_classifier_that_never_saw_it() {
        let fold = deal_folds(40, 2, 7);
        assert_eq!(fold.iter().filter(|&&f| f == 0).count(), 20);
        assert_eq!(deal_folds(40, 2, 7), fold, "seeded");
        let (ds, _) = by_construction();
        let config = FilterConfig {
            folds: 2,
            max_turns: 2,
            ..small_config()
        };
        let outcome = run(&ds, &config, &AtomicBool::new(false), &mut |_| {}).unwrap();
        assert_eq!(outcome.step_probabilities.len(), ds.n_transitions());
        assert!(outcome.result.episodes.iter().any(|e| e.uncertainty > 0.0));
    }

    #[test]
    fn a_run_is_repeatable_and_cancellable() {
        let (ds, _) = by_construction();
        let config = FilterConfig {
            max_turns: 1,
            epochs: 2,
            ..small_config()
        };
        let a = run(&ds, &config, &AtomicBool::new(false), &mut |_| {}).unwrap();
        let b = run(&ds, &config, &AtomicBool::new(false), &mut |_| {}).unwrap();
        assert_eq!(a, b);
        let cancelled = run(&ds, &config, &AtomicBool::new(true), &mut |_| {});
        assert!(matches!(cancelled, Err(SiftError::Cancelled)));
    }
}
