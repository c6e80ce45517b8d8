//! The episode-level second stage: the fusion of several per-episode scores ("views": the
//! return, the classifier's mean and min p), without labels.
//!
//! - [`fused_quantiles`] is what the default recipe selects by: the sum of each view's rank
//!   scores (`ln(q / (1 - q))` of the mid-rank quantile `q`, so every view has the same scale
//!   whatever its units, and one outlier cannot stretch it), as a quantile; the top half is
//!   selected. Equal weights: measured more stable on 40-120 episodes than any fitted weighting
//!   (docs/RESULTS.md).
//! - [`Fit`] is what the run says of itself (RESULT.json's `diagnostics`): a two-class mixture
//!   with one Gaussian per view and class (naive Bayes: the views taken as independent given
//!   the class), fitted by EM to the standardised views. The component with the higher mean
//!   return is the expert one. It gives each episode's posterior p(expert | views), the
//!   estimated expert fraction (the mean posterior), each view's separation d' =
//!   (mean_expert - mean_other) / pooled sd, and the accuracy the model expects of
//!   `posterior >= 0.5` (the mean of max(posterior, 1 - posterior)): label-free, and only as
//!   good as the model (two classes, one Gaussian each per view).
//!
//! - [`calibrate`]: with an analyst's review labels, the classifier's weight that puts the
//!   fewest reviewed episodes on the wrong side of the top half, changing the unreviewed
//!   fusion least, and the threshold the labels imply ([`posterior_threshold`]: the share of
//!   experts is not assumed to be half once an analyst has said otherwise).
//!
//! Every step is deterministic (no randomness; ties by index).

use serde::{Deserialize, Serialize};

/// EM iterations (the fit settles in a few dozen on the data measured; a fixed count keeps the
/// result deterministic and cheap: each is O(episodes x views)).
const EM_ITERATIONS: usize = 200;
/// Smallest variance of a component in a view (the standardised views have variance 1): keeps
/// a component from collapsing onto a few equal values.
const MIN_VARIANCE: f64 = 0.01;
/// The mixture weight of either class stays inside [FLOOR, 1 - FLOOR].
const WEIGHT_FLOOR: f64 = 0.02;

/// The fitted mixture.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// p(expert | views) of each episode, in the order of the views' values.
    pub posterior: Vec<f64>,
    /// The mixture weight of the expert class.
    pub weight: f64,
    /// Per view: the expert class's mean and variance, then the other class's, on the
    /// standardised view.
    params: Vec<[f64; 4]>,
}

/// One view's separation, for the diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewSeparation {
    /// What the view is ("return", "mean p", "min p").
    pub view: String,
    /// (mean_expert - mean_other) / sqrt((var_expert + var_other) / 2) on the standardised view.
    pub d_prime: f64,
}

/// `ln(q / (1 - q))` of each value's mid-rank quantile `q = (rank + 0.5) / n` (equal values
/// share their mean rank): a monotone map of the ranks onto the real line.
pub fn rank_scores(values: &[f64]) -> Vec<f64> {
    let n = values.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
    let mut out = vec![0.0; n];
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && values[order[j]].total_cmp(&values[order[i]]).is_eq() {
            j += 1;
        }
        // Ranks i..j share their mean, (i + j - 1) / 2.
        let q = ((i + j - 1) as f64 / 2.0 + 0.5) / n as f64;
        let score = (q / (1.0 - q)).ln();
        for &e in &order[i..j] {
            out[e] = score;
        }
        i = j;
    }
    out
}

/// The ranking AUC of `values` against `positive` (the Mann-Whitney U over mid-ranks: ties count
/// half); 0.5 when either class is empty. The one AUC of the crate: the share check's and the
/// hindsight report's ([`crate::selection::RankingQuality`]).
pub fn auc(values: &[f64], positive: &[bool]) -> f64 {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    // Mid-ranks (1-based) over ties, then the Mann-Whitney U of the positives.
    let mut rank = vec![0.0; values.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && values[order[j + 1]] == values[order[i]] {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        for &e in &order[i..=j] {
            rank[e] = mid;
        }
        i = j + 1;
    }
    let n_pos = positive.iter().filter(|&&p| p).count() as f64;
    let n_neg = positive.len() as f64 - n_pos;
    if n_pos == 0.0 || n_neg == 0.0 {
        return 0.5;
    }
    let rank_sum: f64 = rank
        .iter()
        .zip(positive)
        .filter(|(_, p)| **p)
        .map(|(r, _)| r)
        .sum();
    (rank_sum - n_pos * (n_pos + 1.0) / 2.0) / (n_pos * n_neg)
}

/// The fusion the default selects by: each episode's quantile in (0, 1) (mid-rank, ties
/// shared) of the sum of the return's rank scores and `classifier` (already on the rank-score
/// scale), so 0.5 is the median and theta 0.5 keeps the top half. The two views weigh the
/// same: a fitted weighting (the mixture's) measured less stable on 40-120 episodes
/// (docs/RESULTS.md).
pub fn fused_quantiles(returns: &[f64], classifier: &[f64]) -> Vec<f64> {
    let sum: Vec<f64> = rank_scores(returns)
        .iter()
        .zip(classifier)
        .map(|(a, b)| a + b)
        .collect();
    quantiles(&sum)
}

/// Each value's mid-rank quantile `(rank + 0.5) / n` in (0, 1) (ties shared).
pub fn quantiles(values: &[f64]) -> Vec<f64> {
    let n = values.len().max(1) as f64;
    // The rank scores are ln(q / (1 - q)) of the quantiles: invert.
    rank_scores(values)
        .into_iter()
        .map(|z| {
            let q = 1.0 / (1.0 + (-z).exp());
            // Exactly the mid-rank quantile, without the rounding of the round trip.
            ((q * n - 0.5).round() + 0.5) / n
        })
        .collect()
}

/// [`fused_quantiles`] with the classifier weighted `classifier_weight` in [0, 1] and the
/// return `1 - classifier_weight` (0.5: the same ranks as the equal sum).
pub fn weighted_fused_quantiles(
    returns: &[f64],
    classifier: &[f64],
    classifier_weight: f64,
) -> Vec<f64> {
    if classifier_weight == EQUAL_WEIGHT {
        return fused_quantiles(returns, classifier);
    }
    let sum: Vec<f64> = rank_scores(returns)
        .iter()
        .zip(classifier)
        .map(|(a, b)| (1.0 - classifier_weight) * a + classifier_weight * b)
        .collect();
    quantiles(&sum)
}

/// `fused` (quantiles, higher = more expert-like) with how typically each episode behaves
/// counted `weight` in [0, 1] and the rank itself `1 - weight`, as a quantile again: the sum
/// of the two rank scores ([`rank_scores`]), `typical_distance` entering negated (a smaller
/// distance to the rank's top half ranks higher; the caller measures it:
/// [`crate::dataset::behaviour::neighbour_distances`]). Why a third view: on push a weak
/// checkpoint as good as the expert by return and success is invisible to the return, and
/// on 40-120 episodes the classifier tells it apart only weakly, but its episodes act alike
/// and unlike the expert's (docs/RESULTS.md, "Behaviour typicality in the push rank").
/// `fused` unchanged where `weight` is 0 or a distance is not finite.
pub fn with_typicality(fused: &[f64], typical_distance: &[f64], weight: f64) -> Vec<f64> {
    if weight <= 0.0
        || typical_distance.len() != fused.len()
        || typical_distance.iter().any(|d| !d.is_finite())
    {
        return fused.to_vec();
    }
    let typical: Vec<f64> = typical_distance.iter().map(|d| -d).collect();
    let sum: Vec<f64> = rank_scores(fused)
        .iter()
        .zip(rank_scores(&typical))
        .map(|(f, t)| (1.0 - weight) * f + weight * t)
        .collect();
    quantiles(&sum)
}

/// The classifier's weight of the unreviewed fusion.
pub const EQUAL_WEIGHT: f64 = 0.5;

/// The classifier weights [`ReviewThreshold::TopHalf`] and [`ReviewThreshold::FromLabels`]
/// choose among: 0 (the return alone) to 1 (the classifier alone) in steps of 0.1.
pub const CLASSIFIER_WEIGHTS: [f64; 11] = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

/// The fusion an analyst's labels imply: the threshold, and the weight it is on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The classifier's weight in the fused rank (the return's is 1 minus it).
    pub classifier_weight: f64,
    /// The threshold on the weighted fused quantile.
    pub theta: f64,
    /// Reviewed episodes that this weight and threshold put on the wrong side.
    pub errors: usize,
    /// The posterior sd of `theta` ([`ReviewThreshold::Posterior`]): how sure the labels are of
    /// where the cut runs (1 - theta is the share of experts they imply). Absent for the other
    /// rules and in files written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_sd: Option<f64>,
    /// Where the threshold stood before the labels ([`ThresholdPrior`]: the share check's cut);
    /// absent where they started from the top half's Beta(2, 2), and in older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<ThresholdPrior>,
    /// How the reviewed episodes ranked on the recipe's rank and on the trusted one, where the
    /// config lets labels raise an untrusted run's weight ([`label_trust`]); absent otherwise
    /// and in older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_trust: Option<LabelTrust>,
}

/// What an analyst's labels say of trusting the classifier in a run the label-free check did
/// not trust ([`label_trust`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LabelTrust {
    /// The ranking AUC of the reviewed episodes (experts against the others) on the rank the
    /// run would cut without the labels' say: the recipe's weight (behaviour counted where
    /// the recipe counts it).
    pub recipe_auc: f64,
    /// The same on the rank at the trusted classifier's weight.
    pub trusted_auc: f64,
    /// That weight.
    pub trusted_weight: f64,
    /// Whether the trusted rank ordered the reviewed episodes strictly better, so the run cut
    /// it instead.
    pub raised: bool,
}

/// Reviewed experts and reviewed non-experts each needed before [`label_trust`] compares:
/// with one of either, one pair decides, and a single episode near the cut moves the weight.
pub const LABEL_TRUST_MIN_EACH: usize = 2;

/// Whether the reviewed episodes (`(index, is_expert)`) rank better on `trusted` than on
/// `recipe` (two fused ranks of the same episodes; the reviewed entries scored by classifiers
/// that did not learn their labels, so the comparison is of episodes neither rank learnt):
/// `None` with fewer than [`LABEL_TRUST_MIN_EACH`] of either class reviewed. Why: the share
/// check trusts the classifier from label-free evidence, and withholds trust where the loop
/// stayed at its seed; a loop that learnt reviewed non-experts as real negatives is no longer
/// the seed alone, and where a weak checkpoint is as good as the expert by return the labels
/// near the cut show the return ordering them wrongly (push-tune-damp, docs/RESULTS.md).
/// Ties keep the recipe: labels only raise the weight, never lower a trusted one.
pub fn label_trust(
    recipe: &[f64],
    trusted: &[f64],
    trusted_weight: f64,
    reviewed: &[(usize, bool)],
) -> Option<LabelTrust> {
    let pairs: Vec<(f64, f64, bool)> = reviewed
        .iter()
        .filter_map(|&(e, x)| Some((*recipe.get(e)?, *trusted.get(e)?, x)))
        .collect();
    let experts = pairs.iter().filter(|p| p.2).count();
    if experts < LABEL_TRUST_MIN_EACH || pairs.len() - experts < LABEL_TRUST_MIN_EACH {
        return None;
    }
    let labels: Vec<bool> = pairs.iter().map(|p| p.2).collect();
    let recipe_auc = auc(&pairs.iter().map(|p| p.0).collect::<Vec<_>>(), &labels);
    let trusted_auc = auc(&pairs.iter().map(|p| p.1).collect::<Vec<_>>(), &labels);
    Some(LabelTrust {
        recipe_auc,
        trusted_auc,
        trusted_weight,
        raised: trusted_auc > recipe_auc,
    })
}

impl Calibration {
    /// The share of experts the threshold implies (1 - theta: theta is a quantile), where the
    /// labels set it ([`ReviewThreshold::Posterior`]).
    pub fn expert_share(&self) -> Option<f64> {
        self.theta_sd.map(|_| 1.0 - self.theta)
    }
}

/// Where a review may put the fused rank's threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReviewThreshold {
    /// The top half, whatever the labels (the threshold without labels). With labels it
    /// cannot follow a share of experts other than half (docs/RESULTS.md: 0.10 below
    /// [`ReviewThreshold::Posterior`] at 10 labels on sets a quarter or three quarters expert).
    TopHalf,
    /// Wherever the fewest reviewed episodes fall on the wrong side.
    FromLabels,
    /// The posterior mean of the threshold given the reviewed episodes' labels and fused
    /// quantiles ([`posterior_threshold`]) under the recipe's weight: labels near the cut that
    /// are all on one side move it well past them, mixed labels keep it where they mix.
    Posterior,
}

/// How far, in fused quantile, the ranking's mistakes reach around the cut: the width of the
/// logistic step of [`posterior_threshold`]'s likelihood (an episode 0.1 above the threshold
/// is expert with probability 0.73, 0.3 above with 0.95). The fused ranking's AUC on the
/// tuning sets, 0.93-0.96, puts its misordered episodes within about that of the cut.
pub const THRESHOLD_SOFTNESS: f64 = 0.1;

/// Points of the grid [`posterior_threshold`] integrates over.
const THRESHOLD_GRID: usize = 400;

/// What the fused rank's threshold is believed to be before any label: where the share check
/// cut without labels (`theta`, a quantile: 1 minus the share it measured) and how far that may
/// be off (`sd`, in quantile). Without one, [`posterior_threshold`] starts from a Beta(2, 2) on
/// the top half.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThresholdPrior {
    /// The prior's centre, a fused quantile.
    pub theta: f64,
    /// Its sd, in fused quantile.
    pub sd: f64,
}

/// The posterior mean of the fused rank's threshold `theta` (the share of episodes that are
/// not expert) given reviewed episodes `(quantile, is_expert)` and a logistic likelihood,
/// `p(expert | q) = 1 / (1 + exp(-(q - theta) / THRESHOLD_SOFTNESS))`, one factor per reviewed
/// episode; integrated on a grid of [`THRESHOLD_GRID`] midpoints. Also the posterior sd. The
/// prior is a normal at `prior` (truncated to (0, 1)) where one is given, else a Beta(2, 2)
/// (centred on the top half, the unreviewed default without a share check, and vanishing at 0
/// and 1). With no labels: the prior's mean and sd.
pub fn posterior_threshold(reviewed: &[(f64, bool)], prior: Option<ThresholdPrior>) -> (f64, f64) {
    let grid = |k: usize| (k as f64 + 0.5) / THRESHOLD_GRID as f64;
    let log_prior = |theta: f64| match prior {
        Some(p) => -0.5 * ((theta - p.theta) / p.sd).powi(2),
        None => theta.ln() + (1.0 - theta).ln(),
    };
    let log_posterior: Vec<f64> = (0..THRESHOLD_GRID)
        .map(|k| {
            let theta = grid(k);
            let likelihood: f64 = reviewed
                .iter()
                .map(|&(q, expert)| {
                    let z = (q - theta) / THRESHOLD_SOFTNESS;
                    // ln sigmoid(+-z), stable for large |z|.
                    let t = if expert { z } else { -z };
                    -(1.0 + (-t.abs()).exp()).ln() + t.min(0.0)
                })
                .sum();
            log_prior(theta) + likelihood
        })
        .collect();
    let peak = log_posterior
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let weights: Vec<f64> = log_posterior.iter().map(|l| (l - peak).exp()).collect();
    let total: f64 = weights.iter().sum();
    let mean = (0..THRESHOLD_GRID)
        .map(|k| weights[k] * grid(k))
        .sum::<f64>()
        / total;
    let var = (0..THRESHOLD_GRID)
        .map(|k| weights[k] * (grid(k) - mean).powi(2))
        .sum::<f64>()
        / total;
    if reviewed.is_empty() && prior.is_none() {
        return (0.5, var.sqrt());
    }
    (mean, var.sqrt())
}

/// The fusion the reviewed episodes (`(index, is_expert)`, indices into `returns`) imply.
/// With [`ReviewThreshold::Posterior`] (the default recipe's) the weight stays
/// `default_weight` and the threshold is [`posterior_threshold`] of the reviewed episodes'
/// quantiles under it. With the other rules the labels choose the weight (and, with
/// [`ReviewThreshold::FromLabels`], the threshold) that agree best with them: the fewest
/// reviewed episodes on the wrong side, then the fewest (reviewed expert, reviewed non-expert)
/// pairs in the wrong order, then the least change from the unreviewed fusion
/// (`default_weight`, the top half), so labels that the default already gets right change
/// nothing; the weights tried are [`CLASSIFIER_WEIGHTS`] and `default_weight`.
/// Reviewed episodes are few and near the threshold (the review queue asks those); they select
/// themselves anyway.
pub fn calibrate(
    returns: &[f64],
    classifier: &[f64],
    reviewed: &[(usize, bool)],
    threshold: ReviewThreshold,
    default_weight: f64,
) -> Calibration {
    let mut best = Calibration {
        classifier_weight: default_weight,
        theta: 0.5,
        errors: 0,
        theta_sd: None,
        prior: None,
        label_trust: None,
    };
    let reviewed: Vec<(usize, bool)> = reviewed
        .iter()
        .copied()
        .filter(|&(e, _)| e < returns.len())
        .collect();
    if threshold == ReviewThreshold::Posterior {
        // Where the labels set the threshold they do not choose the weight: ten labels near
        // the cut pick a weight that separates them, not one that ranks the rest better
        // (docs/RESULTS.md, "The recipe's weight and a queue that follows the labels").
        if reviewed.is_empty() {
            return best;
        }
        return calibrate_posterior(returns, classifier, &reviewed, default_weight, None);
    }
    let mut best_key = (usize::MAX, usize::MAX, f64::INFINITY);
    let mut weights = CLASSIFIER_WEIGHTS.to_vec();
    if !weights.contains(&default_weight) {
        weights.push(default_weight);
        weights.sort_by(f64::total_cmp);
    }
    for &w in &weights {
        let q = weighted_fused_quantiles(returns, classifier, w);
        // Pairs of a reviewed expert and a reviewed non-expert that this weight orders wrong.
        let discordant = reviewed
            .iter()
            .filter(|&&(_, x)| x)
            .map(|&(a, _)| {
                reviewed
                    .iter()
                    .filter(|&&(b, x)| !x && q[b] >= q[a])
                    .count()
            })
            .sum::<usize>();
        // A threshold at 0.5 or at any episode's quantile (the ones that change a selection).
        let mut thetas: Vec<f64> = match threshold {
            ReviewThreshold::FromLabels => q.iter().copied().chain([0.5]).collect(),
            ReviewThreshold::TopHalf | ReviewThreshold::Posterior => vec![0.5],
        };
        thetas.sort_by(f64::total_cmp);
        thetas.dedup();
        for &theta in &thetas {
            let errors = reviewed
                .iter()
                .filter(|&&(e, expert)| (q[e] >= theta) != expert)
                .count();
            let change = (w - default_weight).abs() + (theta - 0.5).abs();
            let key = (errors, discordant, change);
            let better = key.0 < best_key.0
                || (key.0 == best_key.0 && key.1 < best_key.1)
                || (key.0 == best_key.0 && key.1 == best_key.1 && key.2 < best_key.2 - 1e-12);
            if better {
                best = Calibration {
                    classifier_weight: w,
                    theta,
                    errors,
                    theta_sd: None,
                    prior: None,
                    label_trust: None,
                };
                best_key = key;
            }
        }
    }
    best
}

/// [`calibrate`] under [`ReviewThreshold::Posterior`] with the threshold's prior given: the
/// weight stays `weight`, the threshold is [`posterior_threshold`] of the reviewed episodes'
/// quantiles under it, and the calibration records the prior it started from.
pub fn calibrate_posterior(
    returns: &[f64],
    classifier: &[f64],
    reviewed: &[(usize, bool)],
    weight: f64,
    prior: Option<ThresholdPrior>,
) -> Calibration {
    let q = weighted_fused_quantiles(returns, classifier, weight);
    calibrate_on(&q, reviewed, weight, prior)
}

/// [`calibrate_posterior`] on fused quantiles `q` made already (at `weight`, which the
/// calibration records): where the rank counts more than the return and the classifier
/// ([`with_typicality`]).
pub fn calibrate_on(
    q: &[f64],
    reviewed: &[(usize, bool)],
    weight: f64,
    prior: Option<ThresholdPrior>,
) -> Calibration {
    let ranks: Vec<(f64, bool)> = reviewed
        .iter()
        .filter_map(|&(e, x)| Some((*q.get(e)?, x)))
        .collect();
    let (theta, sd) = posterior_threshold(&ranks, prior);
    let errors = ranks
        .iter()
        .filter(|&&(q, expert)| (q >= theta) != expert)
        .count();
    Calibration {
        classifier_weight: weight,
        theta,
        errors,
        theta_sd: Some(sd),
        prior,
        label_trust: None,
    }
}

/// `(x - mean) / sd` of each value (all 0 for a constant view): the mixture is fitted on the
/// views' own scales, so the gaps between the classes stay (ranks would spread them evenly).
pub fn standardise(values: &[f64]) -> Vec<f64> {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    values
        .iter()
        .map(|v| if sd > 0.0 { (v - mean) / sd } else { 0.0 })
        .collect()
}

fn log_density(x: f64, mean: f64, var: f64) -> f64 {
    -0.5 * (var.ln() + (x - mean) * (x - mean) / var)
}

impl Fit {
    /// Fits the mixture to `views` (each one value per episode, higher = more expert-like; at
    /// least one view, all of the same length). The first view names the expert class: the
    /// component with its higher mean. Starts from the top half by the first view.
    pub fn new(views: &[&[f64]]) -> Fit {
        let n = views.first().map_or(0, |v| v.len());
        let scores: Vec<Vec<f64>> = views.iter().map(|v| standardise(v)).collect();
        let mut posterior: Vec<f64> = (0..n)
            .map(|e| {
                if scores.first().is_some_and(|s| s[e] > 0.0) {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let mut fit = Fit {
            posterior: Vec::new(),
            weight: 0.5,
            params: vec![[0.0, 1.0, 0.0, 1.0]; scores.len()],
        };
        if n < 2 {
            fit.posterior = vec![1.0; n];
            fit.weight = 1.0;
            return fit;
        }
        for _ in 0..EM_ITERATIONS {
            fit.maximise(&scores, &posterior);
            posterior = (0..n)
                .map(|e| fit.posterior_of(scores.iter().map(|s| s[e])))
                .collect();
        }
        // The expert class is the one with the higher return.
        if fit.params[0][0] < fit.params[0][2] {
            for p in &mut fit.params {
                *p = [p[2], p[3], p[0], p[1]];
            }
            fit.weight = 1.0 - fit.weight;
            for w in &mut posterior {
                *w = 1.0 - *w;
            }
        }
        fit.posterior = posterior;
        fit
    }

    /// The M step: weight, means and variances from the current posteriors.
    fn maximise(&mut self, scores: &[Vec<f64>], posterior: &[f64]) {
        let n = posterior.len() as f64;
        let w1: f64 = posterior.iter().sum();
        self.weight = (w1 / n).clamp(WEIGHT_FLOOR, 1.0 - WEIGHT_FLOOR);
        for (p, s) in self.params.iter_mut().zip(scores) {
            let moments = |weight: &dyn Fn(f64) -> f64| {
                let total = posterior.iter().map(|&w| weight(w)).sum::<f64>().max(1e-9);
                let mean = s
                    .iter()
                    .zip(posterior)
                    .map(|(&x, &w)| weight(w) * x)
                    .sum::<f64>()
                    / total;
                let var = s
                    .iter()
                    .zip(posterior)
                    .map(|(&x, &w)| weight(w) * (x - mean) * (x - mean))
                    .sum::<f64>()
                    / total;
                (mean, var.max(MIN_VARIANCE))
            };
            let (m1, v1) = moments(&|w| w);
            let (m0, v0) = moments(&|w| 1.0 - w);
            *p = [m1, v1, m0, v0];
        }
    }

    /// p(expert) of one episode given its rank scores in each view.
    fn posterior_of(&self, scores: impl Iterator<Item = f64>) -> f64 {
        let mut log_ratio = (self.weight / (1.0 - self.weight)).ln();
        for (x, p) in scores.zip(&self.params) {
            log_ratio += log_density(x, p[0], p[1]) - log_density(x, p[2], p[3]);
        }
        // A logistic of the log-odds, safe at both ends.
        if log_ratio >= 0.0 {
            1.0 / (1.0 + (-log_ratio).exp())
        } else {
            let e = log_ratio.exp();
            e / (1.0 + e)
        }
    }

    /// Each view's d', named by `names` (in the views' order).
    pub fn separations(&self, names: &[&str]) -> Vec<ViewSeparation> {
        self.params
            .iter()
            .zip(names)
            .map(|(p, name)| ViewSeparation {
                view: (*name).to_string(),
                d_prime: (p[0] - p[2]) / ((p[1] + p[3]) / 2.0).sqrt(),
            })
            .collect()
    }

    /// What the model expects the accuracy of `posterior >= 0.5` to be: the mean of
    /// max(posterior, 1 - posterior).
    pub fn estimated_accuracy(&self) -> f64 {
        let n = self.posterior.len().max(1) as f64;
        self.posterior.iter().map(|&w| w.max(1.0 - w)).sum::<f64>() / n
    }

    /// The estimated expert fraction: the mean posterior.
    pub fn expert_fraction(&self) -> f64 {
        let n = self.posterior.len().max(1) as f64;
        self.posterior.iter().sum::<f64>() / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn typicality_lifts_the_typical_and_keeps_the_quantiles() {
        // Eight episodes in rank order; the two at the top behave unlike the rest.
        let fused = quantiles(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        let distance = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 5.0, 5.0];
        let q = with_typicality(&fused, &distance, 0.25);
        // The same quantiles, so a cut keeps its count; only the order changes.
        let mut sorted = q.clone();
        sorted.sort_by(f64::total_cmp);
        let mut expected = fused.clone();
        expected.sort_by(f64::total_cmp);
        assert_eq!(sorted, expected);
        // The typical sixth episode now outranks the atypical seventh; the top one stays first
        // (the rank counts three times as much).
        assert!(q[5] > q[6], "{q:?}");
        assert_eq!(q[7], fused[7]);
        // Weight 0, a missing or a non-finite distance: the rank as it was.
        assert_eq!(with_typicality(&fused, &distance, 0.0), fused);
        assert_eq!(with_typicality(&fused, &distance[..4], 0.25), fused);
        let mut broken = distance;
        broken[2] = f64::NAN;
        assert_eq!(with_typicality(&fused, &broken, 0.25), fused);
        // The calibration on ranks made already is the one that makes them.
        let returns = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        let classifier = [0.1, 0.3, 0.2, 0.5, 0.4, 0.7, 0.6, 0.9];
        let reviewed = [(1, false), (6, true)];
        let made = weighted_fused_quantiles(&returns, &classifier, 0.7);
        assert_eq!(
            calibrate_posterior(&returns, &classifier, &reviewed, 0.7, None),
            calibrate_on(&made, &reviewed, 0.7, None)
        );
    }

    #[test]
    fn labels_raise_the_weight_only_where_the_trusted_rank_orders_them_strictly_better() {
        // Episodes 0-5 reviewed: 0, 1, 2 expert; 3, 4, 5 not. The recipe's rank puts two
        // reviewed non-experts (a checkpoint as good as the expert by return) above two experts.
        let recipe = [0.9, 0.3, 0.2, 0.8, 0.7, 0.1, 0.5];
        let trusted = [0.9, 0.8, 0.7, 0.3, 0.2, 0.1, 0.5];
        let reviewed = [
            (0, true),
            (1, true),
            (2, true),
            (3, false),
            (4, false),
            (5, false),
        ];
        let said = label_trust(&recipe, &trusted, 0.9, &reviewed).unwrap();
        assert!(
            (said.recipe_auc - auc(&recipe[..6], &[true, true, true, false, false, false])).abs()
                < 1e-12
        );
        assert_eq!(said.trusted_auc, 1.0);
        assert!(said.raised && said.trusted_weight == 0.9, "{said:?}");
        // The same ranks both ways: a tie keeps the recipe.
        let tie = label_trust(&recipe, &recipe, 0.9, &reviewed).unwrap();
        assert!(!tie.raised && tie.recipe_auc == tie.trusted_auc);
        // The trusted rank worse: kept, and recorded.
        let worse = label_trust(&trusted, &recipe, 0.9, &reviewed).unwrap();
        assert!(!worse.raised && worse.trusted_auc < worse.recipe_auc);
        // Fewer than two of either class, or an episode outside the ranks: no say.
        assert_eq!(label_trust(&recipe, &trusted, 0.9, &reviewed[..4]), None);
        assert_eq!(
            label_trust(
                &recipe,
                &trusted,
                0.9,
                &[(0, true), (1, true), (3, false), (9, false)]
            ),
            None
        );
    }

    #[test]
    fn auc_counts_ties_half_and_handles_one_class() {
        assert_eq!(auc(&[0.1, 0.9], &[false, true]), 1.0);
        assert_eq!(auc(&[0.9, 0.1], &[false, true]), 0.0);
        assert_eq!(auc(&[0.5, 0.5], &[false, true]), 0.5);
        assert_eq!(auc(&[0.2, 0.3], &[true, true]), 0.5);
        assert!((auc(&[0.1, 0.4, 0.35, 0.8], &[false, true, false, true]) - 1.0).abs() < 1e-12);
        assert!((auc(&[0.1, 0.4, 0.5, 0.3], &[false, true, false, true]) - 0.5).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn auc_is_one_minus_the_auc_of_the_flipped_labels(
            values in proptest::collection::vec(-1.0f64..1.0, 2..40),
            seed in 0u64..1000,
        ) {
            let positive: Vec<bool> =
                (0..values.len()).map(|i| (i as u64 * 7 + seed).is_multiple_of(3)).collect();
            let flipped: Vec<bool> = positive.iter().map(|p| !p).collect();
            let (a, b) = (auc(&values, &positive), auc(&values, &flipped));
            if positive.iter().any(|&p| p) && flipped.iter().any(|&p| p) {
                prop_assert!((a + b - 1.0).abs() < 1e-9);
            }
        }
    }

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        // Box-Muller.
        let u: f64 = rng.random_range(1e-12..1.0);
        let v: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// `n` episodes, the first `n_expert` expert; view 0 separates by `d0`, view 1 by `d1`.
    fn two_views(n: usize, n_expert: usize, d0: f64, d1: f64, seed: u64) -> [Vec<f64>; 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut a = Vec::new();
        let mut b = Vec::new();
        for e in 0..n {
            let expert = if e < n_expert { 1.0 } else { 0.0 };
            a.push(500.0 + 100.0 * (d0 * expert + normal(&mut rng)));
            b.push(d1 * expert + normal(&mut rng));
        }
        [a, b]
    }

    fn accuracy(posterior: &[f64], n_expert: usize) -> f64 {
        posterior
            .iter()
            .enumerate()
            .filter(|&(e, &w)| (w >= 0.5) == (e < n_expert))
            .count() as f64
            / posterior.len() as f64
    }

    #[test]
    fn rank_scores_are_monotone_symmetric_and_share_ties() {
        let s = rank_scores(&[3.0, 1.0, 2.0, 2.0, 10.0]);
        assert!(
            s[1] < s[2] && s[2] == s[3] && s[3] < s[0] && s[0] < s[4],
            "{s:?}"
        );
        // The extremes mirror each other; the median maps to 0.
        assert!((s[1] + s[4]).abs() < 1e-12);
        assert!(rank_scores(&[5.0, 1.0, 3.0])[2].abs() < 1e-12);
    }

    #[test]
    fn a_view_that_separates_carries_the_fit_and_a_noise_view_gets_no_weight() {
        let [strong, noise] = two_views(200, 80, 4.0, 0.0, 1);
        let fit = Fit::new(&[&strong, &noise]);
        let acc = accuracy(&fit.posterior, 80);
        assert!(acc >= 0.9, "{acc}");
        assert!((fit.expert_fraction() - 0.4).abs() < 0.05, "{}", fit.weight);
        let d = fit.separations(&["return", "classifier"]);
        assert!(d[0].d_prime > 2.0 && d[1].d_prime.abs() < 0.5, "{d:?}");
        assert!(fit.estimated_accuracy() > 0.95);
    }

    #[test]
    fn two_weak_views_together_beat_either_alone() {
        let [a, b] = two_views(400, 200, 2.0, 2.0, 2);
        let both = accuracy(&Fit::new(&[&a, &b]).posterior, 200);
        let first = accuracy(&Fit::new(&[&a]).posterior, 200);
        let second = accuracy(&Fit::new(&[&b]).posterior, 200);
        assert!(both > first && both > second, "{both} {first} {second}");
    }

    #[test]
    fn the_expert_class_is_the_one_with_the_higher_first_view() {
        // The second view points the other way (higher for the weak class): the fit must still
        // call the high-return class expert.
        let [a, b] = two_views(100, 50, 3.0, -3.0, 3);
        let fit = Fit::new(&[&a, &b]);
        assert!(accuracy(&fit.posterior, 50) > 0.9);
        let d = fit.separations(&["return", "other"]);
        assert!(d[0].d_prime > 0.0 && d[1].d_prime < 0.0, "{d:?}");
    }

    #[test]
    fn calibration_changes_nothing_the_labels_agree_with() {
        let returns: Vec<f64> = (0..20).map(f64::from).collect();
        let classifier = rank_scores(&returns);
        // Labels on the right side of the top half: weight 0.5, theta 0.5, no error.
        let agreed = [(19, true), (12, true), (3, false), (8, false)];
        for rule in [ReviewThreshold::TopHalf, ReviewThreshold::FromLabels] {
            let c = calibrate(&returns, &classifier, &agreed, rule, EQUAL_WEIGHT);
            assert_eq!((c.classifier_weight, c.theta, c.errors), (0.5, 0.5, 0));
            // A default weight outside the grid stays when the labels agree with it.
            let c = calibrate(&returns, &classifier, &agreed, rule, 0.25);
            assert_eq!((c.classifier_weight, c.theta, c.errors), (0.25, 0.5, 0));
        }
        assert_eq!(
            calibrate(
                &returns,
                &classifier,
                &[],
                ReviewThreshold::FromLabels,
                EQUAL_WEIGHT
            )
            .theta,
            0.5
        );
    }

    #[test]
    fn calibration_follows_the_view_the_labels_back() {
        // The return ranks 0..20; the classifier ranks the other way round for the episodes
        // 8..12 (where the labels are).
        let returns: Vec<f64> = (0..20).map(f64::from).collect();
        let mut c_view: Vec<f64> = returns.clone();
        c_view.swap(8, 11);
        c_view.swap(9, 10);
        let classifier = rank_scores(&c_view);
        // The labels side with the return: 11 and 10 expert, 9 and 8 not.
        let top_half = |labels: &[(usize, bool)]| {
            calibrate(
                &returns,
                &classifier,
                labels,
                ReviewThreshold::TopHalf,
                EQUAL_WEIGHT,
            )
        };
        let c = top_half(&[(11, true), (10, true), (9, false), (8, false)]);
        assert!(c.classifier_weight < 0.5, "{c:?}");
        // With the classifier instead: 8 and 9 expert.
        let c = top_half(&[(8, true), (9, true), (10, false), (11, false)]);
        assert!(c.classifier_weight > 0.5, "{c:?}");
        // More experts below the median than above it: the threshold comes down to them.
        let labels = [(7, true), (6, true), (12, true)];
        let c = calibrate(
            &returns,
            &rank_scores(&returns),
            &labels,
            ReviewThreshold::FromLabels,
            EQUAL_WEIGHT,
        );
        assert_eq!(c.errors, 0);
        let fixed = calibrate(
            &returns,
            &rank_scores(&returns),
            &labels,
            ReviewThreshold::TopHalf,
            EQUAL_WEIGHT,
        );
        assert_eq!((fixed.theta, fixed.errors), (0.5, 2));
        assert_eq!(c.errors, 0);
        assert!(c.theta <= 0.325 + 1e-9 && c.theta > 0.275, "{c:?}");
    }

    #[test]
    fn the_posterior_threshold_moves_past_one_sided_labels_and_stays_between_mixed_ones() {
        // No labels: the prior's mean, the top half.
        let (theta, sd) = posterior_threshold(&[], None);
        assert_eq!(theta, 0.5);
        // Beta(2, 2): sd sqrt(1 / 20).
        assert!((sd - 0.05f64.sqrt()).abs() < 1e-3, "{sd}");
        // Five non-experts around the median: the cut moves well above them (a quarter set).
        let below: Vec<(f64, bool)> = [0.44, 0.47, 0.5, 0.53, 0.56].map(|q| (q, false)).to_vec();
        let (up, up_sd) = posterior_threshold(&below, None);
        assert!(up > 0.68 && up < 0.85, "{up}");
        assert!(up_sd < sd, "{up_sd}");
        // Mirrored (experts below the median): mirrored threshold.
        let above: Vec<(f64, bool)> = below.iter().map(|&(q, _)| (1.0 - q, true)).collect();
        let (down, _) = posterior_threshold(&above, None);
        assert!((down - (1.0 - up)).abs() < 1e-9, "{down} {up}");
        // Mixed labels at the median keep the cut there, surer than the prior.
        let mixed = [(0.45, false), (0.48, false), (0.52, true), (0.55, true)];
        let (mid, mid_sd) = posterior_threshold(&mixed, None);
        assert!((mid - 0.5).abs() < 1e-9, "{mid}");
        assert!(mid_sd < sd, "{mid_sd}");
    }

    #[test]
    fn a_prior_at_the_measured_cut_holds_the_threshold_against_a_few_labels() {
        // No labels: the prior's centre and (nearly: truncated at 4 sd) its sd.
        let measured = ThresholdPrior {
            theta: 0.4,
            sd: 0.1,
        };
        let (theta, sd) = posterior_threshold(&[], Some(measured));
        assert!((theta - 0.4).abs() < 1e-3, "{theta}");
        assert!((sd - 0.1).abs() < 5e-3, "{sd}");
        // Five non-experts at the cut move it up, less than from the top half's Beta(2, 2)
        // (sd 0.22); ten move it further than five.
        let half = ThresholdPrior {
            theta: 0.5,
            sd: 0.1,
        };
        let five: Vec<(f64, bool)> = [0.44, 0.47, 0.5, 0.53, 0.56].map(|q| (q, false)).to_vec();
        let (held, held_sd) = posterior_threshold(&five, Some(half));
        let (free, _) = posterior_threshold(&five, None);
        assert!(held > 0.55 && held < free - 0.05, "{held} {free}");
        assert!(held_sd < 0.1, "{held_sd}");
        let ten: Vec<(f64, bool)> = five.iter().chain(&five).copied().collect();
        assert!(posterior_threshold(&ten, Some(half)).0 > held + 0.02);
        // Mixed labels at the measured cut keep it there, surer.
        let mixed = [(0.35, false), (0.38, false), (0.42, true), (0.45, true)];
        let (mid, mid_sd) = posterior_threshold(&mixed, Some(measured));
        assert!((mid - 0.4).abs() < 1e-3, "{mid}");
        assert!(mid_sd < sd, "{mid_sd}");
        // The calibration records where it started.
        let returns: Vec<f64> = (0..40).map(f64::from).collect();
        let classifier = rank_scores(&returns);
        let c = calibrate_posterior(&returns, &classifier, &[(20, false)], 0.5, Some(measured));
        assert_eq!(c.prior, Some(measured));
        assert_eq!(c.classifier_weight, 0.5);
        assert!(c.theta > 0.4 && c.theta_sd.is_some(), "{c:?}");
    }

    #[test]
    fn posterior_calibration_keeps_the_recipes_weight_and_moves_the_threshold() {
        let returns: Vec<f64> = (0..40).map(f64::from).collect();
        let classifier = rank_scores(&returns);
        // Non-experts reviewed just above the median: the cut goes above them.
        let labels = [
            (20, false),
            (21, false),
            (22, false),
            (23, false),
            (24, false),
        ];
        let c = calibrate(
            &returns,
            &classifier,
            &labels,
            ReviewThreshold::Posterior,
            EQUAL_WEIGHT,
        );
        let fixed = calibrate(
            &returns,
            &classifier,
            &labels,
            ReviewThreshold::TopHalf,
            EQUAL_WEIGHT,
        );
        assert_eq!(c.classifier_weight, fixed.classifier_weight);
        assert_eq!((fixed.theta, fixed.errors, fixed.theta_sd), (0.5, 5, None));
        assert!(c.theta > 0.7, "{c:?}");
        assert_eq!(c.errors, 0);
        assert!(c.theta_sd.is_some_and(|sd| sd > 0.0 && sd < 0.2), "{c:?}");
        assert_eq!(c.expert_share(), Some(1.0 - c.theta));
        // A classifier that ranks backwards: the top half's search drops it to fit the labels,
        // the posterior keeps the recipe's weight and sets the threshold on its ranks.
        let backwards: Vec<f64> = classifier.iter().map(|p| 1.0 - p).collect();
        let labels = [(5, false), (10, false), (30, true), (35, true)];
        let searched = calibrate(&returns, &backwards, &labels, ReviewThreshold::TopHalf, 0.6);
        let kept = calibrate(
            &returns,
            &backwards,
            &labels,
            ReviewThreshold::Posterior,
            0.6,
        );
        assert!(searched.classifier_weight < 0.5, "{searched:?}");
        assert_eq!(kept.classifier_weight, 0.6);
        let q = weighted_fused_quantiles(&returns, &backwards, 0.6);
        let ranks: Vec<(f64, bool)> = labels.iter().map(|&(e, x)| (q[e], x)).collect();
        assert_eq!(kept.theta, posterior_threshold(&ranks, None).0);
        assert_eq!(fixed.expert_share(), None, "the top half implies no share");
    }

    proptest::proptest! {
        #[test]
        fn the_posterior_threshold_rises_with_each_non_expert_label(
            labels in proptest::collection::vec((0.0f64..1.0, proptest::bool::ANY), 0..12),
            extra in 0.0f64..1.0,
            centred in proptest::option::of((0.05f64..0.95, 0.03f64..0.3)),
        ) {
            let prior = centred.map(|(theta, sd)| ThresholdPrior { theta, sd });
            let (theta, sd) = posterior_threshold(&labels, prior);
            proptest::prop_assert!(theta > 0.0 && theta < 1.0 && sd > 0.0);
            let mut more = labels.clone();
            more.push((extra, false));
            proptest::prop_assert!(posterior_threshold(&more, prior).0 >= theta - 1e-12);
            let mut more = labels.clone();
            more.push((extra, true));
            proptest::prop_assert!(posterior_threshold(&more, prior).0 <= theta + 1e-12);
        }

        #[test]
        fn calibration_never_does_worse_on_the_labels_than_the_default(
            returns in proptest::collection::vec(-100.0f64..100.0, 4..40),
            noise in proptest::collection::vec(-1.0f64..1.0, 40),
            picks in proptest::collection::vec((0usize..40, proptest::bool::ANY), 0..10),
        ) {
            let n = returns.len();
            let classifier: Vec<f64> = rank_scores(&returns)
                .iter()
                .zip(&noise)
                .map(|(a, b)| a + 3.0 * b)
                .collect();
            let mut seen = std::collections::BTreeSet::new();
            let labels: Vec<(usize, bool)> = picks
                .into_iter()
                .map(|(e, x)| (e % n, x))
                .filter(|(e, _)| seen.insert(*e))
                .collect();
            let q = fused_quantiles(&returns, &classifier);
            let default_errors = labels.iter().filter(|&&(e, x)| (q[e] >= 0.5) != x).count();
            let fixed = calibrate(&returns, &classifier, &labels, ReviewThreshold::TopHalf, EQUAL_WEIGHT);
            let moved = calibrate(&returns, &classifier, &labels, ReviewThreshold::FromLabels, EQUAL_WEIGHT);
            proptest::prop_assert!(moved.errors <= fixed.errors);
            proptest::prop_assert!(fixed.errors <= default_errors);
            proptest::prop_assert_eq!(fixed.theta, 0.5);
            for c in [fixed, moved] {
                proptest::prop_assert!((0.0..=1.0).contains(&c.classifier_weight));
                proptest::prop_assert!(c.theta > 0.0 && c.theta <= 1.0);
            }
        }
    }

    #[test]
    fn the_fused_quantiles_keep_the_top_half_and_weigh_both_views() {
        let returns = [10.0, 20.0, 30.0, 40.0];
        // A classifier that reverses the return's order still leaves the top half half.
        let against = fused_quantiles(&returns, &rank_scores(&[4.0, 3.0, 2.0, 1.0]));
        assert_eq!(
            against.iter().filter(|&&q| q >= 0.5).count(),
            2,
            "{against:?}"
        );
        // One strong view outweighs a mild one.
        let strong = fused_quantiles(&returns, &[0.0, 0.1, -0.1, 0.0]);
        assert_eq!(strong, [0.125, 0.375, 0.625, 0.875]);
        let agree = fused_quantiles(&returns, &rank_scores(&returns));
        assert_eq!(agree, [0.125, 0.375, 0.625, 0.875]);
        assert_eq!(agree.iter().filter(|&&q| q >= 0.5).count(), 2);
    }

    #[test]
    fn tiny_and_constant_inputs_give_finite_posteriors() {
        assert_eq!(Fit::new(&[&[5.0]]).posterior, [1.0]);
        let fit = Fit::new(&[&[1.0; 10], &[2.0; 10]]);
        assert!(fit.posterior.iter().all(|w| w.is_finite()), "{fit:?}");
    }

    proptest! {
        #[test]
        fn posteriors_are_probabilities_and_the_fit_is_repeatable(
            values in prop::collection::vec((-1e3f64..1e3, -5f64..5.0), 3..60)
        ) {
            let (a, b): (Vec<f64>, Vec<f64>) = values.into_iter().unzip();
            let fit = Fit::new(&[&a, &b]);
            prop_assert!(fit.posterior.iter().all(|&w| (0.0..=1.0).contains(&w)));
            prop_assert!((0.0..=1.0).contains(&fit.expert_fraction()));
            prop_assert!(fit.estimated_accuracy() >= 0.5 - 1e-12);
            prop_assert_eq!(&Fit::new(&[&a, &b]), &fit);
            // The views are standardised: a change of units changes nothing.
            let a3: Vec<f64> = a.iter().map(|x| x * 3.0 + 7.0).collect();
            let rescaled = Fit::new(&[&a3, &b]).posterior;
            for (x, y) in rescaled.iter().zip(&fit.posterior) {
                prop_assert!((x - y).abs() < 1e-6, "{} {}", x, y);
            }
        }
    }
}
