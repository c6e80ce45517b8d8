//! The layer both front ends stand on: a dataset opened with everything an analyst looks at
//! beside it, the filter recipes, and the selection as files store it.
//!
//! - [`Workspace`]: the arrays, per-episode statistics, the ground-truth labels (an explicit file
//!   or the `<stem>.labels.csv` sidecar), a filter result or a hand-written selection with its
//!   per-step p(expert), and the per-episode score columns the threshold applies to.
//! - [`recipe`]: a named recipe plus the user's overrides -> [`crate::filter::FilterConfig`],
//!   the only place a recipe is defined.
//! - [`TrainingSelection`]: which episodes behavioural cloning trains on.
//!
//! The command line and the app map their inputs (flags, forms) onto these types and show what
//! comes back; neither builds a domain object of its own. Nothing here prints; file access goes
//! through [`crate::formats`].

pub mod recipe;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::dataset::labels::Labels;
use crate::dataset::review::Review;
use crate::dataset::stats::episode_stats;
use crate::dataset::{Dataset, LayoutKind, Task};
use crate::error::{Result, SiftError};
use crate::filter::{EpisodeScore, FilterResult, ReviewLabels, SelectionEntry, Statistic};
use crate::formats::result::{
    LoadedResult, SelectionFile, read_result, write_result, write_selection,
};
use crate::formats::{self, Overwrite, ReadOptions};
use crate::selection::{EpisodeColumns, Overrides, RankingQuality, ScoreAxis};

pub use recipe::{
    FilterOptions, LIFT_CLASSIFIER_WEIGHT, NegativeKinds, PUSH_MAX_UNTRUSTED_SHARE,
    PUSH_TRUSTED_CLASSIFIER, PUSH_TYPICALITY_WEIGHT, ROBUST_MAX_STEPS_PER_TURN, Recipe, SeedChoice,
    ThresholdChoice,
};

/// Which result file opens with a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ResultChoice {
    /// The `<stem>.result.json` beside the dataset, when there is one.
    #[default]
    Sidecar,
    /// This file.
    File(PathBuf),
    /// None.
    Without,
}

/// Which review file (an analyst's labels) opens with a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ReviewChoice {
    /// The `<stem>.review.csv` beside the dataset (created by the first label).
    #[default]
    Sidecar,
    /// This file (created by the first label when it does not exist).
    File(PathBuf),
    /// None: no labels are read, and none can be set.
    Without,
}

/// What to open.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OpenRequest {
    /// The dataset.
    pub dataset: PathBuf,
    /// How to read it.
    pub read: ReadOptions,
    /// Labels (default: the `<stem>.labels.csv` sidecar, when there is one).
    pub labels: Option<PathBuf>,
    /// The result or selection file.
    pub result: ResultChoice,
    /// The review file.
    pub review: ReviewChoice,
}

/// The labels file to use: `explicit`, else the sidecar beside `dataset` when it exists.
pub fn labels_path(dataset: &Path, explicit: Option<&Path>) -> Option<PathBuf> {
    match explicit {
        Some(p) => Some(p.to_path_buf()),
        None => formats::existing_labels_sidecar(dataset),
    }
}

/// Reads the labels of `dataset` (see [`labels_path`]), checked against `ds` episode for episode.
pub fn labels_for(dataset: &Path, explicit: Option<&Path>, ds: &Dataset) -> Result<Option<Labels>> {
    match labels_path(dataset, explicit) {
        Some(p) => {
            let labels = formats::read_labels(&p)?;
            labels.for_dataset(ds)?;
            Ok(Some(labels))
        }
        None => Ok(None),
    }
}

/// A loaded dataset with everything derived from it once.
pub struct Workspace {
    /// Where it came from.
    pub path: PathBuf,
    /// The layout the user forced, if any.
    pub layout_override: Option<LayoutKind>,
    /// The arrays.
    pub ds: Arc<Dataset>,
    /// Return per episode.
    pub returns: Vec<f64>,
    /// Transitions per episode.
    pub lens: Vec<usize>,
    /// Success at the last step.
    pub success: Vec<bool>,
    /// Ground truth, when labels are known.
    pub expert: Option<Vec<bool>>,
    /// The policy that made each episode (from the labels).
    pub policy: Option<Vec<String>>,
    /// The labels themselves (exports carry them along).
    pub labels: Option<Labels>,
    /// Where the labels came from.
    pub labels_path: Option<PathBuf>,
    /// The score theta_conf applies to, per episode, when a result is loaded or a filter ran:
    /// a copy of the column of [`Workspace::statistic`].
    pub confidence: Option<Vec<f64>>,
    /// Which statistic of p(expert) `confidence` is (the result's, until the analyst picks
    /// another).
    pub statistic: Statistic,
    /// Mean p(expert) per episode (filter results only).
    pub confidence_mean: Option<Vec<f64>>,
    /// Minimum p(expert) per episode.
    pub confidence_min: Option<Vec<f64>>,
    /// 10th percentile.
    pub confidence_p10: Option<Vec<f64>>,
    /// p(expert | return, classifier) per episode (results that have it).
    pub confidence_fused: Option<Vec<f64>>,
    /// The spread of the selection statistic over the classifiers that scored each episode
    /// (filter results only; 0 where one classifier did).
    pub uncertainty: Option<Vec<f64>>,
    /// Each episode's distance in behaviour to the fused rank's top half, where the result's
    /// rank counted it ([`crate::filter::EpisodeScore::typical_distance`]; smaller = more
    /// typical).
    pub typical_distance: Option<Vec<f64>>,
    /// How well the confidence ranks the labelled experts (when both exist), with the best
    /// threshold in hindsight. Follows `confidence` (see [`Workspace::refresh_ranking`]).
    pub ranking: Option<RankingQuality>,
    /// Per-step p(expert) of every transition.
    pub step_probabilities: Option<Arc<Vec<f32>>>,
    /// The filter result the confidences came from (kept for saving).
    pub filter: Option<FilterResult>,
    /// Where the result came from.
    pub result_path: Option<PathBuf>,
    /// The selection the result file stores, per dataset episode (any result or selection).
    pub file_selection: Option<Vec<bool>>,
    /// The analyst's overrides the result file stores, by dataset episode.
    pub file_overrides: Overrides,
    /// The analyst's review file (what it holds and where it is written), unless opened
    /// without one.
    pub review: Option<Review>,
    /// The review labels by dataset episode: what the filter honours and the selection pins.
    pub reviewed: Overrides,
    /// What the load noticed (shown to the user).
    pub warnings: Vec<String>,
}

impl Workspace {
    /// Opens a dataset, its labels and its result (blocking: front ends run it off their UI
    /// thread). `stage` hears what it is doing.
    pub fn open(request: &OpenRequest, stage: &dyn Fn(&str)) -> Result<Self> {
        stage("reading the dataset");
        let ds = formats::read(&request.dataset, &request.read)?;
        stage("computing episode statistics");
        let stats = episode_stats(&ds);
        let returns: Vec<f64> = stats.iter().map(|s| s.return_).collect();
        let lens: Vec<usize> = ds.episodes().iter().map(|e| e.len).collect();
        let success: Vec<bool> = stats.iter().map(|s| s.success).collect();
        stage("reading labels");
        let labels_path = labels_path(&request.dataset, request.labels.as_deref());
        let labels = match &labels_path {
            Some(p) => Some(formats::read_labels(p)?),
            None => None,
        };
        let (expert, policy) = match &labels {
            Some(l) => {
                let rows = l.for_dataset(&ds)?;
                (
                    Some(rows.iter().map(|r| r.is_expert).collect()),
                    Some(rows.iter().map(|r| r.policy.clone()).collect()),
                )
            }
            None => (None, None),
        };
        let mut ws = Workspace {
            path: request.dataset.clone(),
            layout_override: request.read.layout,
            ds: Arc::new(ds),
            returns,
            lens,
            success,
            expert,
            policy,
            labels,
            labels_path,
            confidence: None,
            statistic: Statistic::Mean,
            confidence_mean: None,
            confidence_min: None,
            confidence_p10: None,
            confidence_fused: None,
            uncertainty: None,
            typical_distance: None,
            ranking: None,
            step_probabilities: None,
            filter: None,
            result_path: None,
            file_selection: None,
            file_overrides: Overrides::new(),
            review: None,
            reviewed: Overrides::new(),
            warnings: Vec::new(),
        };
        let review_path = match &request.review {
            ReviewChoice::Sidecar => Some(formats::review_sidecar(&request.dataset)),
            ReviewChoice::File(p) => Some(p.clone()),
            ReviewChoice::Without => None,
        };
        if let Some(p) = review_path {
            stage("reading the review");
            let review = formats::read_review(&p)?;
            ws.reviewed = review.for_dataset(&ws.ds)?;
            ws.review = Some(review);
        }
        let result_path = match &request.result {
            ResultChoice::Sidecar => formats::result::existing_result_sidecar(&request.dataset),
            ResultChoice::File(p) => Some(p.clone()),
            ResultChoice::Without => None,
        };
        if let Some(p) = result_path {
            stage("reading the filter result");
            let loaded = read_result(&p, &ws.ds)?;
            ws.set_result(loaded);
        }
        Ok(ws)
    }

    /// Reads a result or selection file for this dataset and takes it; returns the threshold it
    /// stores.
    pub fn open_result(&mut self, path: &Path) -> Result<Option<f64>> {
        let loaded = read_result(path, &self.ds)?;
        let theta = loaded.theta_conf;
        self.set_result(loaded);
        Ok(theta)
    }

    /// Takes the confidences of a result file.
    pub fn set_result(&mut self, loaded: LoadedResult) {
        self.warnings.extend(loaded.warnings.iter().cloned());
        self.file_selection = Some(loaded.selected.clone());
        self.file_overrides = loaded.overrides.clone();
        match loaded.filter {
            Some(f) => self.set_filter(f, loaded.step_probabilities),
            None => {
                // A minimal selection: no scores, only what it selects.
                self.confidence = None;
                self.confidence_mean = None;
                self.confidence_min = None;
                self.confidence_p10 = None;
                self.confidence_fused = None;
                self.uncertainty = None;
                self.typical_distance = None;
                self.step_probabilities = None;
                self.filter = None;
            }
        }
        self.refresh_ranking();
        self.result_path = Some(loaded.path);
    }

    /// Takes a filter result (from a file or a run): the per-episode columns are derived from
    /// its episode scores, in one place.
    pub fn set_filter(&mut self, result: FilterResult, step_probabilities: Option<Vec<f32>>) {
        self.statistic = result.statistic;
        self.set_scores(&result.episodes);
        self.step_probabilities = step_probabilities.map(Arc::new);
        self.filter = Some(result);
    }

    /// The selection a minimal selection file stores (a file without scores, whose selection
    /// is all there is): the file's selection while no filter result is loaded.
    pub fn stored_selection(&self) -> Option<&[bool]> {
        match self.filter {
            Some(_) => None,
            None => self.file_selection.as_deref(),
        }
    }

    /// Takes the episode scores (a result, or a finished filter turn) and what follows.
    pub fn set_scores(&mut self, episodes: &[EpisodeScore]) {
        let first = self.ds.origin().first_episode;
        let column = |get: fn(&EpisodeScore) -> f64| {
            let mut v = vec![f64::NAN; self.ds.n_episodes()];
            for e in episodes {
                if let Some(i) = e.index.checked_sub(first).filter(|&i| i < v.len()) {
                    v[i] = get(e);
                }
            }
            v
        };
        self.confidence_mean = Some(column(|e| e.confidence));
        self.confidence_min = Some(column(|e| e.min));
        self.confidence_p10 = Some(column(|e| e.p10));
        self.confidence_fused = episodes
            .iter()
            .all(|e| e.fused.is_some())
            .then(|| column(|e| e.fused.unwrap_or(f64::NAN)));
        self.uncertainty = Some(column(|e| e.uncertainty));
        self.typical_distance = episodes
            .iter()
            .all(|e| e.typical_distance.is_some())
            .then(|| column(|e| e.typical_distance.unwrap_or(f64::NAN)));
        self.set_statistic(self.statistic);
    }

    /// The statistics this workspace's scores offer (the posterior only where the result has
    /// it), in menu order.
    pub fn statistics(&self) -> Vec<Statistic> {
        Statistic::ALL
            .into_iter()
            .filter(|&s| s != Statistic::Fused || self.confidence_fused.is_some())
            .collect()
    }

    /// Makes `statistic` the score theta_conf applies to (when the result has scores).
    pub fn set_statistic(&mut self, statistic: Statistic) {
        self.statistic = statistic;
        let column = match statistic {
            Statistic::Mean => &self.confidence_mean,
            Statistic::Min => &self.confidence_min,
            Statistic::P10 => &self.confidence_p10,
            Statistic::Fused => &self.confidence_fused,
        };
        if column.is_some() {
            self.confidence = column.clone();
        }
        self.refresh_ranking();
    }

    /// Recomputes [`Workspace::ranking`] after the confidence changed (once, not per frame).
    pub fn refresh_ranking(&mut self) {
        self.ranking = match (&self.confidence, &self.expert) {
            (Some(c), Some(e)) => RankingQuality::of(c, e),
            _ => None,
        };
    }

    /// The columns the selection is computed from.
    pub fn columns(&self) -> EpisodeColumns<'_> {
        EpisodeColumns {
            returns: &self.returns,
            lens: &self.lens,
            confidence: self.confidence.as_deref(),
            axis: ScoreAxis::of(self.statistic),
            expert: self.expert.as_deref(),
        }
    }

    /// The dataset's task.
    pub fn task(&self) -> Task {
        self.ds.layout().task
    }

    /// The file index of dataset episode `e`.
    pub fn file_index(&self, e: usize) -> usize {
        self.ds.origin().first_episode + e
    }

    /// Per-step p(expert) of one episode.
    pub fn episode_probabilities(&self, e: usize) -> Option<&[f32]> {
        let rows = self.ds.episodes().get(e)?.rows();
        self.step_probabilities.as_ref()?.get(rows)
    }

    /// The file name, for titles.
    pub fn name(&self) -> String {
        display_name(&self.path)
    }

    /// The name without its `.zarr` (or other) extension, for the names of derived files.
    pub fn stem(&self) -> String {
        let name = self.name();
        match name.rsplit_once('.') {
            Some((stem, _)) if !stem.is_empty() => stem.to_string(),
            _ => name,
        }
    }

    /// The review labels as the filter takes them.
    pub fn review_labels(&self) -> ReviewLabels {
        ReviewLabels {
            source: self
                .review
                .as_ref()
                .filter(|_| !self.reviewed.is_empty())
                .map(|r| r.path.display().to_string()),
            labels: self.reviewed.clone(),
        }
    }

    /// Labels dataset episode `e` expert (`Some(true)`), not expert (`Some(false)`) or
    /// unreviewed (`None`), and writes the review file at once (atomically: a crash leaves the
    /// old file or the new one). Without a review file nothing changes.
    pub fn set_review_label(&mut self, e: usize, label: Option<bool>) -> Result<()> {
        let file_index = self.file_index(e);
        let Some(review) = &mut self.review else {
            return Err(SiftError::InvalidArgument(
                "opened without a review file: labels cannot be kept".into(),
            ));
        };
        let mut next = review.clone();
        next.set(file_index, label);
        formats::write_review(&next)?;
        *review = next;
        match label {
            Some(v) => self.reviewed.insert(e, v),
            None => self.reviewed.remove(&e),
        };
        Ok(())
    }

    /// Takes labels into the review in memory (overrides of an older result file): they are
    /// written with the next [`Workspace::set_review_label`]. Labels the review has win.
    pub fn adopt_review_labels(&mut self, labels: &Overrides) {
        let Some(review) = &mut self.review else {
            return;
        };
        for (&e, &v) in labels {
            if !self.reviewed.contains_key(&e) {
                review.set(self.ds.origin().first_episode + e, Some(v));
                self.reviewed.insert(e, v);
            }
        }
    }

    /// Overrides (by dataset episode) as a file stores them (by file index).
    pub fn override_entries(&self, overrides: &Overrides) -> Vec<SelectionEntry> {
        overrides
            .iter()
            .map(|(&i, &v)| SelectionEntry {
                index: self.file_index(i),
                selected: v,
            })
            .collect()
    }

    /// Writes a selection: the whole filter result when there is one (its theta, statistic,
    /// selection and overrides updated), else a minimal selection file. `mask` is per dataset
    /// episode.
    pub fn save_selection(
        &self,
        path: &Path,
        theta: f64,
        mask: &[bool],
        overrides: &Overrides,
        overwrite: Overwrite,
    ) -> Result<()> {
        let first = self.ds.origin().first_episode;
        let selected = |i: usize| mask.get(i).copied().unwrap_or(false);
        match &self.filter {
            Some(f) => {
                let mut f = f.clone();
                f.theta_conf = theta;
                f.statistic = self.statistic;
                for e in &mut f.episodes {
                    e.selected = e.index.checked_sub(first).is_some_and(selected);
                }
                f.overrides = self.override_entries(overrides);
                write_result(
                    path,
                    &f,
                    self.step_probabilities.as_deref().map(Vec::as_slice),
                    overwrite,
                )
            }
            None => {
                let file = SelectionFile {
                    version: crate::filter::run::RESULT_VERSION,
                    theta_conf: None,
                    episodes: (0..self.ds.n_episodes())
                        .map(|i| SelectionEntry {
                            index: first + i,
                            selected: selected(i),
                        })
                        .collect(),
                    overrides: Vec::new(),
                };
                write_selection(path, &file, overwrite)
            }
        }
    }

    /// The episodes behavioural cloning trains on, with a description for records.
    pub fn training_episodes(&self, selection: &TrainingSelection) -> Result<(String, Vec<usize>)> {
        let n = self.ds.n_episodes();
        let (mode, episodes) = match selection {
            TrainingSelection::Result => match &self.file_selection {
                Some(mask) => (
                    format!(
                        "result {}",
                        self.result_path
                            .as_deref()
                            .map(|p| p.display().to_string())
                            .unwrap_or_default()
                    ),
                    crate::selection::episodes_of(mask),
                ),
                None => {
                    return Err(SiftError::InvalidArgument(
                        "training on a result needs a result file".into(),
                    ));
                }
            },
            TrainingSelection::All => ("all".into(), (0..n).collect()),
            TrainingSelection::TopFraction(f) => (
                format!("top{}", (f * 100.0).round()),
                crate::filter::top_fraction(&self.returns, *f),
            ),
            TrainingSelection::Expert => match &self.expert {
                Some(e) => ("expert (labels)".into(), crate::selection::episodes_of(e)),
                None => {
                    return Err(SiftError::InvalidArgument(
                        "training on the expert episodes needs labels".into(),
                    ));
                }
            },
        };
        if episodes.is_empty() {
            return Err(SiftError::InvalidArgument(format!(
                "the selection ({mode}) has no episodes"
            )));
        }
        Ok((mode, episodes))
    }
}

/// Which episodes behavioural cloning trains on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrainingSelection {
    /// What the workspace's result file selects.
    Result,
    /// Every episode (plain BC).
    All,
    /// The top fraction by return (the return baselines).
    TopFraction(f64),
    /// The episodes the labels call expert (an oracle for comparisons).
    Expert,
}

/// The last component of a path.
pub fn display_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// `x` with at most `places` decimals, trailing zeros (and a bare point) dropped: how both
/// front ends print a threshold or an axis tick (`0.5`, `0.4171`, `1`).
pub fn short_decimal(x: f64, places: usize) -> String {
    let s = format!("{x:.places$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// What the label-free default's cut stands on, one sentence for both front ends: the share
/// the classifier's self-consistency measured, or the top half and why.
pub fn share_sentence(share: &crate::filter::share::ShareEstimate) -> String {
    // Set only where the check was used (`ShareEstimate::bound_by_return`).
    let bounded = share.return_bound;
    let (lo, hi) = crate::filter::share::candidate_range();
    // Where the fit lay beyond the candidates and the run cut at the nearest one.
    let beyond = share.beyond_candidates.then(|| {
        format!(
            ", {} the {}-{} the check measures",
            if share.share < lo { "below" } else { "above" },
            short_decimal(lo, 2),
            short_decimal(hi, 2),
        )
    });
    // Set only where it moved the cut (`ShareEstimate::cap_untrusted`).
    let capped = share.untrusted_cap;
    let mut sentence = if share.used
        && (share.trusted.is_some() || bounded.is_some() || capped.is_some())
    {
        format!(
            "classifiers trained on splits of the fused rank fit the expert share {} \
             (separation {}){}",
            short_decimal(share.share, 2),
            short_decimal(share.separation, 2),
            beyond.unwrap_or_default(),
        )
    } else if let Some(beyond) = beyond.filter(|_| share.used) {
        format!(
            "cut at the expert share {}, the nearest candidate: classifiers trained on splits of \
             the fused rank fit {} (separation {}){beyond}; labels from a review start there \
             and move it",
            // The cut the run made: the fit at the nearest candidate.
            short_decimal(share.measured_share(), 2),
            short_decimal(share.share, 2),
            short_decimal(share.separation, 2),
        )
    } else if share.used {
        format!(
            "cut at the expert share {}, where classifiers trained on splits of the fused rank \
             agree best with their split (separation {}); labels from a review start there and move it",
            short_decimal(share.share, 2),
            short_decimal(share.separation, 2),
        )
    } else if share.separation >= crate::filter::share::MIN_SEPARATION
        && !crate::filter::share::within_candidates(share.share)
    {
        // Separated well enough, but the fit put the share beyond the candidates and the
        // config keeps the top half there.
        format!(
            "the top half: classifiers trained on splits of the fused rank fit the expert share \
             {} (separation {}), outside the {}-{} the check measures; review a few near the \
             cut and the labels set it",
            short_decimal(share.share, 2),
            short_decimal(share.separation, 2),
            short_decimal(lo, 2),
            short_decimal(hi, 2),
        )
    } else {
        format!(
            "the top half: classifiers trained on splits of the fused rank separate too little \
             (separation {}, at least {} needed) to measure the share; review a few near the \
             cut and the labels set it",
            short_decimal(share.separation, 2),
            short_decimal(crate::filter::share::MIN_SEPARATION, 2),
        )
    };
    if let Some(w) = share.classifier_weight {
        sentence.push_str(&format!(
            "; separated that well, the classifier weighs {} in the rank that is cut",
            short_decimal(w, 2)
        ));
    }
    if share.trust_withheld {
        sentence.push_str(
            "; separated that well, but the classifier loop stayed at its seed: the classifier \
             keeps the recipe's weight",
        );
    }
    if let Some(t) = &share.trusted {
        // Where the curve peaked more than the bound above the first fit, the cut is the
        // best split up to the bound.
        let within = t.peak_bound.map_or(String::new(), |b| {
            format!(
                " up to {} (a step above the first fit; the candidates peaked higher)",
                short_decimal(b, 2)
            )
        });
        sentence.push_str(&format!(
            "; measured again on that rank, the split learnt best{within} is the top {}: the \
             cut is there (labels from a review start there and move it)",
            short_decimal(t.share, 2)
        ));
    }
    if let Some(bound) = bounded {
        sentence.push_str(&format!(
            "; a two-class mixture of the return alone puts the share lower, at {}: the cut is \
             there instead (labels from a review start there and move it)",
            short_decimal(bound, 2)
        ));
    }
    if let Some(cap) = capped {
        // Untrusted for one of two reasons; the withheld trust was said above.
        let why = if share.trust_withheld {
            "not trusted, so the fit stands uncorrected, and it leans high"
        } else {
            "separated too little to trust the classifier, whose fit leans high"
        };
        sentence.push_str(&format!(
            "; {why} where a weak policy ranks just below the expert: the cut goes no higher \
             than the top {} (labels from a review start there and move it)",
            short_decimal(cap, 2)
        ));
    }
    sentence
}

/// Where review labels started the threshold they set, for both front ends: the share check's
/// cut (as a share of experts, with the prior's sd) or the top half.
pub fn labels_start(c: &crate::filter::fusion::Calibration) -> String {
    match c.prior {
        Some(p) => format!(
            "from the share check's {:.0} % expert ± {:.0}",
            100.0 * (1.0 - p.theta),
            100.0 * p.sd
        ),
        None => "from the top half".to_string(),
    }
}

/// What the labels said of trusting the classifier ([`crate::filter::fusion::label_trust`]),
/// for both front ends.
pub fn label_trust_sentence(t: &crate::filter::fusion::LabelTrust) -> String {
    format!(
        "the reviewed episodes rank at AUC {} on the recipe's rank and {} at classifier weight \
         {}: {}",
        short_decimal(t.recipe_auc, 2),
        short_decimal(t.trusted_auc, 2),
        short_decimal(t.trusted_weight, 2),
        if t.raised {
            "the labels trust the classifier"
        } else {
            "the recipe's rank stays"
        }
    )
}

#[cfg(test)]
mod short_decimal_tests {
    use super::short_decimal;

    #[test]
    fn trailing_zeros_and_the_bare_point_go_and_integers_stay() {
        assert_eq!(short_decimal(0.5, 4), "0.5");
        assert_eq!(short_decimal(0.41712, 4), "0.4171");
        assert_eq!(short_decimal(1.0, 3), "1");
        assert_eq!(short_decimal(0.0, 3), "0");
        assert_eq!(short_decimal(10.0, 0), "10");
        assert_eq!(short_decimal(-0.25, 3), "-0.25");
    }

    #[test]
    fn the_share_sentence_says_the_cut_or_why_the_top_half() {
        use crate::filter::share::{ShareEstimate, TrustedShare};
        let trusted_at = |share| {
            Some(TrustedShare {
                share,
                curve: Vec::new(),
                peak_bound: None,
            })
        };
        let mut share = ShareEstimate {
            share: 0.37,
            separation: 0.88,
            used: true,
            classifier_weight: None,
            trust_withheld: false,
            beyond_candidates: false,
            curve: Vec::new(),
            trusted: None,
            return_bound: None,
            untrusted_cap: None,
        };
        // Where the cut moved from the fit: the fit named first, the reason last.
        let fit_then = |sentence: &str, end: &str| {
            sentence.starts_with(
                "classifiers trained on splits of the fused rank fit the expert share 0.37",
            ) && sentence.ends_with(end)
        };
        let used = super::share_sentence(&share);
        assert!(used.starts_with("cut at the expert share 0.37"), "{used}");
        assert!(used.contains("separation 0.88"), "{used}");
        assert!(!used.contains("weighs"), "{used}");
        share.return_bound = Some(0.31);
        let bounded = super::share_sentence(&share);
        assert!(
            fit_then(
                &bounded,
                "alone puts the share lower, at 0.31: the cut is there instead (labels from a review \
                 start there and move it)"
            ),
            "{bounded}"
        );
        share.return_bound = None;
        share.untrusted_cap = Some(0.3);
        let capped = super::share_sentence(&share);
        assert!(
            fit_then(
                &capped,
                "the cut goes no higher than the top 0.3 (labels from a review start there and \
                 move it)"
            ),
            "{capped}"
        );
        share.untrusted_cap = None;
        share.trust_withheld = true;
        let withheld = super::share_sentence(&share);
        assert!(
            withheld.ends_with("stayed at its seed: the classifier keeps the recipe's weight"),
            "{withheld}"
        );
        // Withheld and capped: the cap says why without calling the separation too little.
        share.untrusted_cap = Some(0.5);
        let withheld_capped = super::share_sentence(&share);
        assert!(
            withheld_capped.contains("keeps the recipe's weight; not trusted, so the fit")
                && withheld_capped.contains("the cut goes no higher than the top 0.5")
                && !withheld_capped.contains("too little"),
            "{withheld_capped}"
        );
        share.untrusted_cap = None;
        share.trust_withheld = false;
        share.classifier_weight = Some(0.75);
        let trusted = super::share_sentence(&share);
        assert!(
            trusted.ends_with("the classifier weighs 0.75 in the rank that is cut"),
            "{trusted}"
        );
        share.trusted = trusted_at(0.3);
        let again = super::share_sentence(&share);
        assert!(
            again.starts_with(
                "classifiers trained on splits of the fused rank fit the expert share 0.37"
            ),
            "{again}"
        );
        assert!(again.contains("weighs 0.75"), "{again}");
        assert!(
            again.contains("the split learnt best is the top 0.3: the cut is there"),
            "{again}"
        );
        // Bounded by the first fit: the sentence says up to where, and that the curve peaked
        // higher.
        share.trusted = Some(TrustedShare {
            share: 0.4,
            curve: Vec::new(),
            peak_bound: Some(0.47),
        });
        let bounded = super::share_sentence(&share);
        assert!(
            bounded.contains(
                "the split learnt best up to 0.47 (a step above the first fit; the candidates \
                 peaked higher) is the top 0.4: the cut is there"
            ),
            "{bounded}"
        );
        share.trusted = None;
        share.classifier_weight = None;
        share.used = false;
        share.separation = 0.62;
        let half = super::share_sentence(&share);
        assert!(half.starts_with("the top half"), "{half}");
        assert!(
            half.contains("separation 0.62, at least 0.7 needed"),
            "{half}"
        );
        // Separated well, but the fit lies outside the candidates (a push set two fifths
        // expert, one seed, fitted 0.19 at 0.97): the sentence says that, not "too little".
        share.separation = 0.97;
        share.share = 0.19;
        let outside = super::share_sentence(&share);
        assert!(outside.starts_with("the top half"), "{outside}");
        assert!(
            outside.contains("fit the expert share 0.19 (separation 0.97), outside the 0.2-0.8"),
            "{outside}"
        );
        assert!(!outside.contains("too little"), "{outside}");
        // Where the config uses such a fit: the cut at the nearest candidate, and the fit.
        share.used = true;
        share.beyond_candidates = true;
        share.share = 0.14;
        let nearest = super::share_sentence(&share);
        assert!(
            nearest.starts_with(
                "cut at the expert share 0.2, the nearest candidate: classifiers trained on \
                 splits of the fused rank fit 0.14 (separation 0.97), below the 0.2-0.8 the \
                 check measures"
            ),
            "{nearest}"
        );
        share.trusted = trusted_at(0.3);
        let again = super::share_sentence(&share);
        assert!(
            again.starts_with(
                "classifiers trained on splits of the fused rank fit the expert share 0.14 \
                 (separation 0.97), below the 0.2-0.8 the check measures; measured again"
            ),
            "{again}"
        );
    }

    #[test]
    fn the_labels_start_from_the_share_check_or_the_top_half() {
        use crate::filter::fusion::{Calibration, ThresholdPrior};
        let mut c = Calibration {
            classifier_weight: 0.5,
            theta: 0.6,
            errors: 0,
            theta_sd: Some(0.05),
            prior: None,
            label_trust: None,
        };
        assert_eq!(super::labels_start(&c), "from the top half");
        let said = crate::filter::fusion::LabelTrust {
            recipe_auc: 0.5,
            trusted_auc: 0.875,
            trusted_weight: 0.9,
            raised: true,
        };
        assert_eq!(
            super::label_trust_sentence(&said),
            "the reviewed episodes rank at AUC 0.5 on the recipe's rank and 0.88 at classifier \
             weight 0.9: the labels trust the classifier"
        );
        c.prior = Some(ThresholdPrior {
            theta: 0.65,
            sd: 0.1,
        });
        assert_eq!(
            super::labels_start(&c),
            "from the share check's 35 % expert ± 10"
        );
    }
}
