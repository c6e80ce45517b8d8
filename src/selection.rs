//! The analyst's selection: the episodes whose confidence reaches theta_conf, corrected by
//! manual include/exclude overrides, and every number the app derives from it (summary,
//! confusion matrix against ground truth, histograms).
//!
//! The app recomputes all of this on every theta change, so it is written to be cheap: no
//! allocation once the buffers exist, one pass over the episodes per quantity.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::dataset::behaviour::neighbour_distances;
pub use crate::filter::SelectionEntry;
use crate::filter::Statistic;
use crate::filter::fusion::ThresholdPrior;

/// Manual overrides: episode index -> forced selection (true = include, false = exclude).
pub type Overrides = BTreeMap<usize, bool>;

/// The indices of the selected episodes of a mask, ascending.
pub fn episodes_of(mask: &[bool]) -> Vec<usize> {
    mask.iter()
        .enumerate()
        .filter_map(|(i, &selected)| selected.then_some(i))
        .collect()
}

/// Writes into `mask` whether each episode is selected: `confidence >= theta`, unless an
/// override says otherwise. Episodes without a confidence (`None`) count as unselected.
pub fn select_into(
    confidence: Option<&[f64]>,
    n_episodes: usize,
    theta: f64,
    overrides: &Overrides,
    mask: &mut Vec<bool>,
) {
    mask.clear();
    if let Some(c) = confidence {
        mask.extend(c.iter().take(n_episodes).map(|&c| c >= theta));
    }
    mask.resize(n_episodes, false);
    for (&index, &selected) in overrides.range(..n_episodes) {
        mask[index] = selected;
    }
}

/// How [`review_queue`] orders the episodes around [`review_centre`], in words the app shows.
pub const REVIEW_QUEUE_RULE: &str = "closest to the cut your labels imply on the fused rank \
     (moved by every answer; theta_conf before the first) in units of its uncertainty: \
     |score - cut| / (uncertainty + 0.01), smallest first; unreviewed episodes only";

/// Every this many asks [`with_disagreement_asks`] asks the episode whose two views disagree
/// most instead of the next one at the cut.
pub const DISAGREEMENT_EVERY: usize = 5;

/// The uncertainty floor of [`review_queue`]: keeps an episode that one classifier scored
/// (uncertainty 0) from ranking by its distance alone at a scale of its own.
const QUEUE_UNCERTAINTY_FLOOR: f64 = 0.01;

/// The episodes whose label would help most, first: the unreviewed ones ordered by how far
/// their score lies from `theta` in units of its uncertainty (ties by index). The episodes
/// the classifiers disagree on and those at the boundary come first; both are where the
/// selection could go either way. Episodes without a finite score come last, by index.
pub fn review_queue(
    confidence: &[f64],
    uncertainty: Option<&[f64]>,
    theta: f64,
    reviewed: &Overrides,
) -> Vec<usize> {
    let margin = |e: usize| {
        let c = confidence[e];
        if !c.is_finite() {
            return f64::INFINITY;
        }
        let u = uncertainty
            .and_then(|u| u.get(e))
            .copied()
            .filter(|u| u.is_finite())
            .unwrap_or(0.0);
        (c - theta).abs() / (u + QUEUE_UNCERTAINTY_FLOOR)
    };
    let mut queue: Vec<(f64, usize)> = (0..confidence.len())
        .filter(|e| !reviewed.contains_key(e))
        .map(|e| (margin(e), e))
        .collect();
    queue.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    queue.into_iter().map(|(_, e)| e).collect()
}

/// `queue` (the episodes [`review_queue`] would ask, in its order) with every
/// [`DISAGREEMENT_EVERY`]-th ask, counted over the whole review (`n_asked` asks were made
/// before this queue's first), taken instead by the queued episode of the largest
/// `disagreement` ([`crate::filter::view_disagreement`]; ties by index; a non-finite value is
/// no evidence, and where none is left the queue's order fills the ask). The cut's
/// neighbourhood is where the threshold is in doubt; an episode far from the cut that the
/// return and the classifier place at opposite ends is where the rank itself may be wrong with
/// confidence, and no answer near the cut ever reaches it. Measured against the
/// queue alone (`sift bench review --order disagree`) and not the app's queue: such a label,
/// seen by a classifier that did not learn it, lands far from the cut on the wrong side and
/// pulls the labels' threshold after it (docs/RESULTS.md).
pub fn with_disagreement_asks(queue: &[usize], disagreement: &[f64], n_asked: usize) -> Vec<usize> {
    interleaved_asks(queue, disagreement, n_asked, DISAGREEMENT_EVERY)
}

/// Every this many asks [`with_atypical_asks`] asks the selected episode least like the rest
/// of the selection instead of the next one at the cut.
pub const ATYPICAL_EVERY: usize = 2;

/// How many nearest selected episodes [`atypicality`] averages the distance to.
pub const ATYPICAL_NEIGHBOURS: usize = crate::dataset::behaviour::NEIGHBOURS;

/// `queue` with every [`ATYPICAL_EVERY`]-th ask (counted over the whole review, `n_asked`
/// before this queue's first) taken instead by the queued episode of the largest finite
/// `atypicality` ([`atypicality`] over the selection; ties by index). The expert is one
/// policy and its episodes act alike; a checkpoint that succeeds as often sits inside the
/// selection, far from the cut the queue asks at, but apart from the expert's episodes in how
/// it acts. Once the atypical episodes are asked (the rest are not finite) the queue goes on.
pub fn with_atypical_asks(queue: &[usize], atypicality: &[f64], n_asked: usize) -> Vec<usize> {
    interleaved_asks(queue, atypicality, n_asked, ATYPICAL_EVERY)
}

/// `queue` with every `every`-th ask (counting from `n_asked + 1`) taken instead by the queued
/// episode of the largest finite `priority` not yet taken (ties by index); when no finite one
/// is left the queue's order fills the ask.
fn interleaved_asks(queue: &[usize], priority: &[f64], n_asked: usize, every: usize) -> Vec<usize> {
    let mut ranked: Vec<(f64, usize)> = queue
        .iter()
        .filter_map(|&e| priority.get(e).filter(|p| p.is_finite()).map(|&p| (p, e)))
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let by_priority: Vec<usize> = ranked.into_iter().map(|(_, e)| e).collect();
    let mut taken = vec![false; queue.iter().max().map_or(0, |&m| m + 1)];
    let (mut at_cut, mut apart) = (queue.iter(), by_priority.iter());
    let mut out = Vec::with_capacity(queue.len());
    for ask in n_asked + 1..=n_asked + queue.len() {
        let next = if every > 0 && ask % every == 0 {
            apart
                .find(|&&e| !taken[e])
                .or_else(|| at_cut.find(|&&e| !taken[e]))
        } else {
            at_cut.find(|&&e| !taken[e])
        };
        if let Some(&e) = next {
            taken[e] = true;
            out.push(e);
        }
    }
    out
}

/// How unlike the rest of `among` each episode of `among` behaves: the mean Euclidean distance
/// from its descriptor ([`crate::dataset::behaviour::behaviour_descriptors`]) to those of its
/// [`ATYPICAL_NEIGHBOURS`] nearest other episodes of `among`, every entry standardised over all
/// episodes (an entry that does not vary is left out). NaN outside `among`, and everywhere
/// when `among` holds fewer than two episodes. `descriptors` are one per episode, all of one
/// length.
pub fn atypicality(descriptors: &[Vec<f64>], among: &[bool]) -> Vec<f64> {
    let mut out = neighbour_distances(descriptors, among, ATYPICAL_NEIGHBOURS);
    for (e, d) in out.iter_mut().enumerate() {
        if !among.get(e).copied().unwrap_or(false) {
            *d = f64::NAN;
        }
    }
    out
}

/// Where the review queue centres: on a fused rank with labels, the threshold they imply
/// ([`labels_threshold`], from `prior`: [`crate::filter::FilterResult::labels_prior`]), where
/// the filter puts its cut once it retrains; each answer moves it, so the next question splits
/// what the last ones left open instead of asking at one cut again. Otherwise (no labels yet,
/// or another statistic, whose scores are not quantiles) `theta`. `reviewed` holds labels only
/// (no skips).
pub fn review_centre(
    confidence: &[f64],
    statistic: Statistic,
    reviewed: &Overrides,
    theta: f64,
    prior: Option<ThresholdPrior>,
) -> f64 {
    match statistic {
        Statistic::Fused => labels_threshold(confidence, reviewed, prior).unwrap_or(theta),
        _ => theta,
    }
}

/// The threshold that the reviewed episodes' labels imply on these scores (fused quantiles):
/// the posterior mean of [`crate::filter::fusion::posterior_threshold`] from `prior` over the
/// reviewed episodes with a finite score; `None` when there are none. The filter sets its
/// threshold the same way once it retrains; between retrains this is where the labels put it.
pub fn labels_threshold(
    confidence: &[f64],
    reviewed: &Overrides,
    prior: Option<ThresholdPrior>,
) -> Option<f64> {
    let ranks: Vec<(f64, bool)> = reviewed
        .iter()
        .filter_map(|(&e, &expert)| {
            let c = *confidence.get(e)?;
            c.is_finite().then_some((c, expert))
        })
        .collect();
    (!ranks.is_empty()).then(|| crate::filter::fusion::posterior_threshold(&ranks, prior).0)
}

/// An episode-level confusion matrix of a selection against ground-truth expert labels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// Selected experts.
    pub tp: usize,
    /// Selected non-experts.
    pub fp: usize,
    /// Unselected non-experts.
    pub tn: usize,
    /// Unselected experts.
    pub r#fn: usize,
}

impl Confusion {
    /// Counts `selected` against `expert` (pairs beyond the shorter slice are ignored).
    pub fn of(selected: &[bool], expert: &[bool]) -> Self {
        let mut c = Confusion::default();
        for (&s, &e) in selected.iter().zip(expert) {
            match (s, e) {
                (true, true) => c.tp += 1,
                (true, false) => c.fp += 1,
                (false, false) => c.tn += 1,
                (false, true) => c.r#fn += 1,
            }
        }
        c
    }

    /// Episodes selected.
    pub fn selected(&self) -> usize {
        self.tp + self.fp
    }

    /// TP / (TP + FP); undefined (`None`) for an empty selection, which holds no episode to be
    /// right or wrong about.
    pub fn precision(&self) -> Option<f64> {
        (self.selected() > 0).then(|| self.tp as f64 / self.selected() as f64)
    }

    /// TP / (TP + FN); 1 when there are no experts.
    pub fn recall(&self) -> f64 {
        let experts = self.tp + self.r#fn;
        if experts == 0 {
            1.0
        } else {
            self.tp as f64 / experts as f64
        }
    }

    /// (TP + TN) / all.
    pub fn accuracy(&self) -> f64 {
        let n = self.tp + self.fp + self.tn + self.r#fn;
        if n == 0 {
            1.0
        } else {
            (self.tp + self.tn) as f64 / n as f64
        }
    }
}

/// How well a score ranks expert episodes above the others, judged with the labels: the ROC
/// AUC and the best threshold in hindsight. It says how much of a selection's error a better
/// threshold could remove and how much is in the ranking itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RankingQuality {
    /// Probability that a random expert scores above a random non-expert (ties count half).
    pub auc: f64,
    /// The threshold (`score >= threshold` selects) with the highest accuracy; the highest such
    /// threshold when several tie.
    pub best_threshold: f64,
    /// The highest score below `best_threshold` (minus infinity when none): every threshold in
    /// (`below_best`, `best_threshold`] makes the same selection.
    pub below_best: f64,
    /// The confusion matrix at `best_threshold`.
    pub best: Confusion,
}

impl RankingQuality {
    /// Ranks `score` against `expert` (pairs beyond the shorter slice are ignored); `None`
    /// when either class is empty or a score is NaN.
    pub fn of(score: &[f64], expert: &[bool]) -> Option<Self> {
        let n = score.len().min(expert.len());
        if score[..n].iter().any(|v| v.is_nan()) {
            return None;
        }
        let mut order: Vec<usize> = (0..n).collect();
        // Descending score; equal scores form one group (a threshold cannot split them).
        order.sort_by(|&a, &b| score[b].total_cmp(&score[a]));
        let experts = expert[..n].iter().filter(|&&e| e).count();
        let others = n - experts;
        if experts == 0 || others == 0 {
            return None;
        }
        let mut best = Confusion {
            tp: 0,
            fp: 0,
            tn: others,
            r#fn: experts,
        };
        let mut best_threshold = f64::INFINITY;
        let mut below_best = score[order[0]];
        let (mut tp, mut fp) = (0usize, 0usize);
        let mut i = 0;
        while i < n {
            let value = score[order[i]];
            let (mut group_tp, mut group_fp) = (0usize, 0usize);
            while i < n && score[order[i]] == value {
                if expert[order[i]] {
                    group_tp += 1;
                } else {
                    group_fp += 1;
                }
                i += 1;
            }
            tp += group_tp;
            fp += group_fp;
            let c = Confusion {
                tp,
                fp,
                tn: others - fp,
                r#fn: experts - tp,
            };
            if c.accuracy() > best.accuracy() {
                best = c;
                best_threshold = value;
                below_best = if i < n {
                    score[order[i]]
                } else {
                    f64::NEG_INFINITY
                };
            }
        }
        Some(RankingQuality {
            auc: crate::filter::fusion::auc(&score[..n], &expert[..n]),
            best_threshold,
            below_best,
            best,
        })
    }

    /// The best cut with `decimals` decimals where one makes the same selection (a slider
    /// shows and keeps three), else `best_threshold` itself.
    pub fn rounded_threshold(&self, decimals: i32) -> f64 {
        let scale = 10f64.powi(decimals);
        let rounded = (self.best_threshold * scale).floor() / scale;
        if rounded > self.below_best && rounded <= self.best_threshold {
            rounded
        } else {
            self.best_threshold
        }
    }
}

/// What the summary bar shows of a selection.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Episodes selected.
    pub episodes: usize,
    /// Transitions in the selected episodes.
    pub transitions: usize,
    /// Mean return of the selected episodes (0 when none).
    pub mean_return: f64,
    /// Against ground truth, when labels are known.
    pub confusion: Option<Confusion>,
}

/// Summarises `mask` over episodes with the given returns and lengths.
pub fn summarise(
    mask: &[bool],
    returns: &[f64],
    lens: &[usize],
    expert: Option<&[bool]>,
) -> Summary {
    let mut episodes = 0;
    let mut transitions = 0;
    let mut sum_return = 0.0;
    for ((&s, &r), &len) in mask.iter().zip(returns).zip(lens) {
        if s {
            episodes += 1;
            transitions += len;
            sum_return += r;
        }
    }
    Summary {
        episodes,
        transitions,
        mean_return: if episodes > 0 {
            sum_return / episodes as f64
        } else {
            0.0
        },
        confusion: expert.map(|e| Confusion::of(mask, e)),
    }
}

/// Equal-width bins over a fixed range `[lo, hi]` (values outside are clamped into the end
/// bins), so that the bars of a subset line up with the bars of the whole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Binning {
    /// Lower edge of the first bin.
    pub lo: f64,
    /// Upper edge of the last bin.
    pub hi: f64,
    /// Number of bins (at least 1).
    pub n_bins: usize,
}

impl Binning {
    /// Bins spanning the finite values of `values` (a unit range around a single value).
    pub fn spanning(values: &[f64], n_bins: usize) -> Self {
        let (lo, hi) = values
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (lo, hi) = if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo <= f64::EPSILON * lo.abs().max(1.0) {
            (lo - 0.5, hi + 0.5)
        } else {
            (lo, hi)
        };
        Binning {
            lo,
            hi,
            n_bins: n_bins.max(1),
        }
    }

    /// Width of one bin.
    pub fn width(&self) -> f64 {
        (self.hi - self.lo) / self.n_bins as f64
    }

    /// The bin of `v`.
    pub fn bin(&self, v: f64) -> usize {
        let x = (v - self.lo) / self.width();
        if x.is_nan() || x < 0.0 {
            0
        } else {
            (x as usize).min(self.n_bins - 1)
        }
    }

    /// Centre of bin `i`.
    pub fn centre(&self, i: usize) -> f64 {
        self.lo + (i as f64 + 0.5) * self.width()
    }

    /// Counts the values where `keep` holds into `counts` (resized to the bin count).
    pub fn count_into(&self, values: &[f64], keep: impl Fn(usize) -> bool, counts: &mut Vec<u32>) {
        self.count_mapped_into(values, |v| v, keep, counts);
    }

    /// As [`Binning::count_into`], binning `map(v)` (a value's place on a plot axis).
    pub fn count_mapped_into(
        &self,
        values: &[f64],
        map: impl Fn(f64) -> f64,
        keep: impl Fn(usize) -> bool,
        counts: &mut Vec<u32>,
    ) {
        counts.clear();
        counts.resize(self.n_bins, 0);
        for (i, &v) in values.iter().enumerate() {
            if keep(i) {
                counts[self.bin(map(v))] += 1;
            }
        }
    }
}

/// The per-episode columns a selection is computed from.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeColumns<'a> {
    /// Return of each episode.
    pub returns: &'a [f64],
    /// Transitions of each episode.
    pub lens: &'a [usize],
    /// Classifier confidence (the statistic theta applies to), when a result is loaded.
    pub confidence: Option<&'a [f64]>,
    /// Where the confidence histogram puts it.
    pub axis: ScoreAxis,
    /// Ground truth, when labels are loaded.
    pub expert: Option<&'a [bool]>,
}

/// Bins of the confidence histogram of the mean: 40 over [0, 1].
pub const CONFIDENCE_BINS: Binning = Binning {
    lo: 0.0,
    hi: 1.0,
    n_bins: 40,
};

/// Where a confidence sits on the plots' x axis: the mean on [0, 1] as it is; the min and the
/// 10th percentile by log10, since an expert's min p is about 0.01-0.1 and a weak episode's
/// 1e-4 or less, all in the first bin of a linear axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScoreAxis {
    /// x = p on [0, 1].
    Linear,
    /// x = log10 p on [-6, 0] (smaller p at -6).
    Log10,
}

/// The lowest log10 p the log axis shows; smaller values are drawn there.
const LOG10_FLOOR: f64 = -6.0;

impl ScoreAxis {
    /// The axis of a statistic's plots.
    pub fn of(statistic: crate::filter::Statistic) -> Self {
        match statistic {
            crate::filter::Statistic::Mean | crate::filter::Statistic::Fused => ScoreAxis::Linear,
            crate::filter::Statistic::Min | crate::filter::Statistic::P10 => ScoreAxis::Log10,
        }
    }

    /// The x of a confidence (NaN stays NaN).
    pub fn to_axis(self, p: f64) -> f64 {
        match self {
            ScoreAxis::Linear => p,
            ScoreAxis::Log10 if p.is_nan() => p,
            ScoreAxis::Log10 => p.max(0.0).log10().max(LOG10_FLOOR),
        }
    }

    /// The confidence at `x` (clamped to the axis).
    pub fn from_axis(self, x: f64) -> f64 {
        let (lo, hi) = self.range();
        let x = x.clamp(lo, hi);
        match self {
            ScoreAxis::Linear => x,
            ScoreAxis::Log10 => 10f64.powf(x),
        }
    }

    /// The axis' extent in x.
    pub fn range(self) -> (f64, f64) {
        match self {
            ScoreAxis::Linear => (0.0, 1.0),
            ScoreAxis::Log10 => (LOG10_FLOOR, 0.0),
        }
    }

    /// The histogram's bins in x: 40 on the linear axis, 48 (8 a decade) on the log axis.
    pub fn bins(self) -> Binning {
        match self {
            ScoreAxis::Linear => CONFIDENCE_BINS,
            ScoreAxis::Log10 => Binning {
                lo: LOG10_FLOOR,
                hi: 0.0,
                n_bins: 48,
            },
        }
    }
}

/// Number of bins of the return histogram.
pub const RETURN_BINS: usize = 40;

/// Everything the views show that depends on theta and the overrides, recomputed in one call
/// (buffers are reused, so a theta drag allocates nothing).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SelectionView {
    /// Selected per episode.
    pub mask: Vec<bool>,
    /// The summary bar's numbers.
    pub summary: Summary,
    /// Bins of the return histogram (spanning all returns).
    pub return_bins: Option<Binning>,
    /// Return histogram: all episodes.
    pub returns_all: Vec<u32>,
    /// Return histogram: the selection.
    pub returns_selected: Vec<u32>,
    /// Return histogram: the ground-truth experts (empty without labels).
    pub returns_expert: Vec<u32>,
    /// Bins of the confidence histogram, in x of [`EpisodeColumns::axis`].
    pub confidence_bins: Option<Binning>,
    /// The axis they are on.
    pub confidence_axis: Option<ScoreAxis>,
    /// Confidence histogram: all episodes (empty without a result).
    pub confidence_all: Vec<u32>,
    /// Confidence histogram: the selection.
    pub confidence_selected: Vec<u32>,
    /// Confidence histogram: the ground-truth experts.
    pub confidence_expert: Vec<u32>,
}

impl SelectionView {
    /// Recomputes every field for `theta` and `overrides`.
    pub fn update(&mut self, columns: &EpisodeColumns<'_>, theta: f64, overrides: &Overrides) {
        let n = columns.returns.len();
        select_into(columns.confidence, n, theta, overrides, &mut self.mask);
        self.summary = summarise(&self.mask, columns.returns, columns.lens, columns.expert);
        let bins = Binning::spanning(columns.returns, RETURN_BINS);
        self.return_bins = Some(bins);
        let mask = &self.mask;
        bins.count_into(columns.returns, |_| true, &mut self.returns_all);
        bins.count_into(columns.returns, |i| mask[i], &mut self.returns_selected);
        match columns.expert {
            Some(e) => bins.count_into(columns.returns, |i| e[i], &mut self.returns_expert),
            None => self.returns_expert.clear(),
        }
        match columns.confidence {
            Some(c) => {
                let axis = columns.axis;
                let b = axis.bins();
                self.confidence_bins = Some(b);
                self.confidence_axis = Some(axis);
                let x = |v| axis.to_axis(v);
                b.count_mapped_into(c, x, |_| true, &mut self.confidence_all);
                b.count_mapped_into(c, x, |i| mask[i], &mut self.confidence_selected);
                match columns.expert {
                    Some(e) => b.count_mapped_into(c, x, |i| e[i], &mut self.confidence_expert),
                    None => self.confidence_expert.clear(),
                }
            }
            None => {
                self.confidence_bins = None;
                self.confidence_axis = None;
                self.confidence_all.clear();
                self.confidence_selected.clear();
                self.confidence_expert.clear();
            }
        }
    }
}

/// The theta_conf the app starts from: the result's own threshold, else the task default.
pub fn clamp_theta(theta: f64) -> f64 {
    if theta.is_finite() {
        theta.clamp(0.0, 1.0)
    } else {
        0.5
    }
}

/// The threshold that selects the `k` highest of `score` (NaN never counts): the k-th largest
/// value, so ties at it come in too; 1.0 when `k` is 0, 0.0 when `k` reaches every finite
/// score. The app keeps the selection's size with it when the analyst switches statistic.
pub fn threshold_selecting(score: &[f64], k: usize) -> f64 {
    if k == 0 {
        return 1.0;
    }
    let mut finite: Vec<f64> = score.iter().copied().filter(|v| v.is_finite()).collect();
    if k >= finite.len() {
        return 0.0;
    }
    finite.sort_by(|a, b| b.total_cmp(a));
    finite[k - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_review_queue_asks_the_least_certain_first() {
        let score = [0.9, 0.52, 0.45, f64::NAN, 0.6, 0.5];
        let spread = [0.0, 0.0, 0.2, 0.0, 0.3, 0.0];
        let mut reviewed = Overrides::new();
        reviewed.insert(5, true);
        // Margins: 40, 2, 0.24, inf, 0.32, (reviewed).
        let queue = review_queue(&score, Some(&spread), 0.5, &reviewed);
        assert_eq!(queue, [2, 4, 1, 0, 3]);
        // Without spreads, by the distance alone.
        assert_eq!(review_queue(&score, None, 0.5, &reviewed), [1, 2, 4, 0, 3]);
    }

    #[test]
    fn every_fifth_ask_goes_to_the_views_widest_disagreement() {
        let queue: Vec<usize> = (0..12).collect();
        // Episode 11 disagrees most, then 10, then 0; 7 has no finite value.
        let mut apart = vec![0.1; 12];
        apart[11] = 3.0;
        apart[10] = 2.0;
        apart[0] = 1.0;
        apart[7] = f64::NAN;
        let mixed = with_disagreement_asks(&queue, &apart, 0);
        assert_eq!(mixed, [0, 1, 2, 3, 11, 4, 5, 6, 7, 10, 8, 9]);
        // The count runs over the whole review: after three asks the second is a disagreement
        // ask; one taken already at the cut is not asked twice.
        let later = with_disagreement_asks(&queue, &apart, 3);
        assert_eq!(later, [0, 11, 1, 2, 3, 4, 10, 5, 6, 7, 8, 9]);
        let top = with_disagreement_asks(&[11, 3, 10, 4, 5], &apart, 0);
        assert_eq!(top, [11, 3, 10, 4, 5]);
        // Nothing queued, nothing asked; a short disagreement slice counts as no evidence.
        assert!(with_disagreement_asks(&[], &apart, 4).is_empty());
        assert_eq!(with_disagreement_asks(&[2, 1], &[], 4), [2, 1]);
    }

    #[test]
    fn every_second_ask_goes_to_the_most_atypical_selected_episode() {
        let queue = [4, 0, 1, 2, 3, 5];
        // Episodes 3 and 5 are the selection's odd ones out; 4 and 0 are not selected (NaN).
        let atypical = [f64::NAN, 0.2, 0.1, 2.0, f64::NAN, 1.0];
        assert_eq!(with_atypical_asks(&queue, &atypical, 0), [4, 3, 0, 5, 1, 2]);
        // After one ask the first is atypical; once none is left the queue fills the asks.
        assert_eq!(with_atypical_asks(&queue, &atypical, 1), [3, 4, 5, 0, 1, 2]);
        assert_eq!(with_atypical_asks(&queue, &[f64::NAN; 6], 0), queue);
    }

    /// Descriptors of two tight groups: `a` episodes near the origin, `b` near (10, 10).
    fn two_groups(a: usize, b: usize) -> Vec<Vec<f64>> {
        (0..a + b)
            .map(|i| {
                let jitter = (i % 3) as f64 * 0.1;
                let centre = if i < a { 0.0 } else { 10.0 };
                vec![centre + jitter, centre - jitter, 7.0]
            })
            .collect()
    }

    #[test]
    fn atypicality_marks_the_selections_minority() {
        // Six alike and two apart, all selected: the two are the most atypical; the constant
        // third entry is left out (it would divide by zero).
        let d = two_groups(6, 2);
        let all = vec![true; 8];
        let a = atypicality(&d, &all);
        assert!(a.iter().all(|v| v.is_finite()));
        let least_typical_of_the_six = a[..6].iter().copied().fold(f64::MIN, f64::max);
        assert!(
            a[6] > least_typical_of_the_six && a[7] > least_typical_of_the_six,
            "{a:?}"
        );
        // Only the selection counts: unselected episodes get NaN and are nobody's neighbour.
        let mut some = all.clone();
        some[0] = false;
        some[7] = false;
        let b = atypicality(&d, &some);
        assert!(b[0].is_nan() && b[7].is_nan());
        assert!(b[6] > b[1..6].iter().copied().fold(f64::MIN, f64::max));
        // Fewer than two to compare: no evidence.
        let one: Vec<bool> = (0..8).map(|i| i == 3).collect();
        assert!(atypicality(&d, &one).iter().all(|v| v.is_nan()));
        assert!(atypicality(&[], &[]).is_empty());
    }

    proptest::proptest! {
        /// Atypicality is a distance: finite and >= 0 inside the selection, NaN outside, and
        /// the same whatever the units of an entry (each is standardised).
        #[test]
        fn atypicality_is_a_scale_free_distance(
            rows in proptest::collection::vec(proptest::collection::vec(-5.0f64..5.0, 3), 2..12),
            scale in 0.01f64..100.0,
        ) {
            let among: Vec<bool> = (0..rows.len()).map(|i| i % 4 != 3).collect();
            let a = atypicality(&rows, &among);
            let scaled: Vec<Vec<f64>> =
                rows.iter().map(|r| vec![r[0] * scale, r[1], r[2]]).collect();
            let b = atypicality(&scaled, &among);
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                if among[i] && among.iter().filter(|&&m| m).count() >= 2 {
                    proptest::prop_assert!(x.is_finite() && *x >= 0.0);
                    proptest::prop_assert!((x - y).abs() <= 1e-6 * (1.0 + x.abs()));
                } else {
                    proptest::prop_assert!(x.is_nan() && y.is_nan());
                }
            }
        }
    }

    #[test]
    fn the_labels_threshold_lies_between_the_reviewed_classes() {
        let score = [0.1, 0.3, 0.45, 0.62, 0.8, f64::NAN];
        let mut reviewed = Overrides::new();
        assert_eq!(labels_threshold(&score, &reviewed, None), None);
        // An unscored reviewed episode says nothing about the threshold.
        reviewed.insert(5, true);
        assert_eq!(labels_threshold(&score, &reviewed, None), None);
        reviewed.insert(2, false);
        reviewed.insert(3, true);
        let theta = labels_threshold(&score, &reviewed, None).unwrap();
        assert!(theta > 0.45 && theta < 0.62, "{theta}");
        // A non-expert high up pulls it up.
        reviewed.insert(4, false);
        let higher = labels_threshold(&score, &reviewed, None).unwrap();
        assert!(higher > theta, "{higher} vs {theta}");
        // The queue centres there on a fused rank only, and on theta_conf before any label.
        assert_eq!(
            review_centre(&score, Statistic::Fused, &reviewed, 0.5, None),
            higher
        );
        assert_eq!(
            review_centre(&score, Statistic::Min, &reviewed, 0.01, None),
            0.01
        );
        let none = Overrides::new();
        assert_eq!(
            review_centre(&score, Statistic::Fused, &none, 0.5, None),
            0.5
        );
    }

    #[test]
    fn the_threshold_selecting_k_keeps_k_episodes() {
        let score = [0.3, f64::NAN, 0.9, 0.01, 0.5, 0.5];
        let count = |t: f64| score.iter().filter(|&&v| v >= t).count();
        assert_eq!(threshold_selecting(&score, 1), 0.9);
        assert_eq!(
            count(threshold_selecting(&score, 2)),
            3,
            "a tie at the cut comes in"
        );
        assert_eq!(threshold_selecting(&score, 4), 0.3);
        assert_eq!(count(threshold_selecting(&score, 4)), 4);
        assert_eq!(threshold_selecting(&score, 5), 0.0);
        assert_eq!(threshold_selecting(&score, 99), 0.0);
        assert_eq!(threshold_selecting(&score, 0), 1.0);
        assert_eq!(threshold_selecting(&[], 3), 0.0);
    }

    #[test]
    fn threshold_and_overrides() {
        let c = [0.1, 0.5, 0.96, 0.99];
        let mut overrides = Overrides::new();
        let mut mask = Vec::new();
        select_into(Some(&c), 4, 0.96, &overrides, &mut mask);
        assert_eq!(mask, [false, false, true, true]);
        overrides.insert(0, true);
        overrides.insert(3, false);
        overrides.insert(99, true); // out of range: ignored
        select_into(Some(&c), 4, 0.96, &overrides, &mut mask);
        assert_eq!(mask, [true, false, true, false]);
        select_into(None, 3, 0.5, &Overrides::new(), &mut mask);
        assert_eq!(mask, [false; 3]);
    }

    #[test]
    fn ranking_quality_counts_pairs_and_finds_the_best_cut() {
        // Scores 0.9 (expert), 0.8 (other), 0.7 (expert), 0.7 (other), 0.1 (other).
        let score = [0.9, 0.8, 0.7, 0.7, 0.1];
        let expert = [true, false, true, false, false];
        let q = RankingQuality::of(&score, &expert).unwrap();
        // Expert 0.9 beats all 3 others; expert 0.7 beats 0.1, ties 0.7: 3 + 1.5 of 6 pairs.
        assert!((q.auc - 4.5 / 6.0).abs() < 1e-12, "{q:?}");
        // Cutting at 0.9 selects one expert: 4 of 5 right, the best (0.7 gives 3 of 5).
        assert_eq!(q.best_threshold, 0.9);
        assert_eq!((q.best.tp, q.best.fp, q.best.tn, q.best.r#fn), (1, 0, 3, 1));
        assert_eq!(q.below_best, 0.8);
        assert_eq!(
            q.rounded_threshold(0),
            0.9,
            "no whole number lies in (0.8, 0.9]"
        );
        let q = RankingQuality::of(&[0.43217, 0.2], &[true, false]).unwrap();
        assert_eq!(q.rounded_threshold(3), 0.432);
        assert_eq!(q.below_best, 0.2);
        // The best cut selects everything: nothing below it.
        let q = RankingQuality::of(&[0.5, 0.4], &[true, true]);
        assert!(q.is_none(), "one class only");
        let q = RankingQuality::of(&[0.9, 0.8, 0.1], &[true, true, false]).unwrap();
        assert_eq!((q.best_threshold, q.below_best), (0.8, 0.1));
        // A perfect ranking.
        let q = RankingQuality::of(&[0.2, 0.9, 0.1], &[false, true, false]).unwrap();
        assert_eq!(q.auc, 1.0);
        assert_eq!(q.best.accuracy(), 1.0);
        // Reversed: AUC 0, and selecting nothing is the best cut.
        let q = RankingQuality::of(&[0.9, 0.1], &[false, true]).unwrap();
        assert_eq!(q.auc, 0.0);
        assert_eq!(q.best.selected(), 0);
        assert_eq!(q.best_threshold, f64::INFINITY);
        // No experts, or a NaN: nothing to say.
        assert!(RankingQuality::of(&[0.5, 0.4], &[false, false]).is_none());
        assert!(RankingQuality::of(&[f64::NAN, 0.4], &[true, false]).is_none());
    }

    #[test]
    fn summary_and_confusion() {
        let mask = [true, true, false, false];
        let returns = [10.0, 20.0, 1.0, 2.0];
        let lens = [100, 50, 10, 10];
        let expert = [true, false, true, false];
        let s = summarise(&mask, &returns, &lens, Some(&expert));
        assert_eq!((s.episodes, s.transitions), (2, 150));
        assert!((s.mean_return - 15.0).abs() < 1e-12);
        let c = s.confusion.unwrap();
        assert_eq!((c.tp, c.fp, c.tn, c.r#fn), (1, 1, 1, 1));
        assert!((c.precision().unwrap() - 0.5).abs() < 1e-12);
        assert!((c.recall() - 0.5).abs() < 1e-12);
        assert!((c.accuracy() - 0.5).abs() < 1e-12);
        let none = summarise(&[false; 4], &returns, &lens, None);
        assert_eq!(none.mean_return, 0.0);
        assert_eq!(Confusion::default().precision(), None);
    }

    #[test]
    fn view_counts_add_up() {
        let returns = [1.0, 2.0, 3.0, 4.0, 5.0];
        let lens = [10, 10, 10, 10, 20];
        let confidence = [0.1, 0.2, 0.97, 0.99, 0.5];
        let expert = [false, false, true, true, true];
        let columns = EpisodeColumns {
            returns: &returns,
            lens: &lens,
            confidence: Some(&confidence),
            axis: ScoreAxis::Linear,
            expert: Some(&expert),
        };
        let mut view = SelectionView::default();
        let mut overrides = Overrides::new();
        overrides.insert(4, true);
        view.update(&columns, 0.96, &overrides);
        assert_eq!(view.mask, [false, false, true, true, true]);
        assert_eq!(view.summary.transitions, 40);
        let total = |v: &[u32]| v.iter().sum::<u32>();
        assert_eq!(total(&view.returns_all), 5);
        assert_eq!(total(&view.returns_selected), 3);
        assert_eq!(total(&view.confidence_selected), 3);
        assert_eq!(total(&view.confidence_expert), 3);
        assert_eq!(view.confidence_all[CONFIDENCE_BINS.bin(0.97)], 1);
        assert_eq!(view.summary.confusion.unwrap().accuracy(), 1.0);
    }

    #[test]
    fn bins_line_up_and_clamp() {
        let values = [0.0, 0.25, 0.5, 1.0, 2.0];
        let b = Binning {
            lo: 0.0,
            hi: 1.0,
            n_bins: 4,
        };
        let mut counts = Vec::new();
        b.count_into(&values, |_| true, &mut counts);
        assert_eq!(
            counts,
            [1, 1, 1, 2],
            "1.0 and the clamped 2.0 fall in the last bin"
        );
        b.count_into(&values, |i| i % 2 == 0, &mut counts);
        assert_eq!(counts, [1, 0, 1, 1]);
        assert_eq!(b.bin(f64::NAN), 0);
        assert!((b.centre(0) - 0.125).abs() < 1e-12);
        let single = Binning::spanning(&[3.0, 3.0], 10);
        assert!(single.lo < 3.0 && single.hi > 3.0);
        let empty = Binning::spanning(&[], 10);
        assert_eq!((empty.lo, empty.hi), (0.0, 1.0));
    }

    #[test]
    fn the_log_axis_spreads_small_probabilities_and_maps_back() {
        let axis = ScoreAxis::Log10;
        assert_eq!(axis.to_axis(1.0), 0.0);
        assert!((axis.to_axis(0.01) + 2.0).abs() < 1e-12);
        // Below the floor (and exactly 0) lands on the floor; NaN stays NaN.
        assert_eq!(axis.to_axis(1e-9), -6.0);
        assert_eq!(axis.to_axis(0.0), -6.0);
        assert!(axis.to_axis(f64::NAN).is_nan());
        for p in [1e-5, 3e-3, 0.01, 0.2, 0.97] {
            assert!((axis.from_axis(axis.to_axis(p)) - p).abs() < 1e-12 * p.max(1e-3));
        }
        assert_eq!(axis.from_axis(5.0), 1.0, "clamped to the axis");
        // 0.005 and 0.02 share a linear bin; the log bins tell them apart (8 a decade).
        let (lin, log) = (ScoreAxis::Linear.bins(), axis.bins());
        assert_eq!(lin.bin(0.005), lin.bin(0.02));
        assert_ne!(log.bin(axis.to_axis(0.005)), log.bin(axis.to_axis(0.02)));
        let mut counts = Vec::new();
        log.count_mapped_into(
            &[1e-8, 0.01, 0.5, 1.0],
            |v| axis.to_axis(v),
            |_| true,
            &mut counts,
        );
        assert_eq!(counts.len(), 48);
        assert_eq!(
            (counts[0], counts[32], counts[45], counts[47]),
            (1, 1, 1, 1)
        );
        assert_eq!(
            ScoreAxis::of(crate::filter::Statistic::Min),
            ScoreAxis::Log10
        );
        assert_eq!(
            ScoreAxis::of(crate::filter::Statistic::Mean),
            ScoreAxis::Linear
        );
    }
}
