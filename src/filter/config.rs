//! Every variant of the method, with the paper's defaults.

use serde::{Deserialize, Serialize};

use crate::dataset::Task;
use crate::filter::fusion::EQUAL_WEIGHT;
use crate::nn::Precision;

/// The highest threshold the adaptive rule may choose (the paper's push theta_conf).
pub const ADAPTIVE_CAP: f64 = 0.96;

/// The weight of the real negatives ([`NegativeMix::low_confidence_transition`]) when they are
/// asked for: as much as each other kind of the winners' mix.
pub const REAL_NEGATIVE_WEIGHT: f64 = 1.0;

/// How the first positives are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SeedRule {
    /// The top fraction of episodes by return (paper: 0.10).
    TopFraction {
        /// Fraction in (0, 1].
        fraction: f64,
    },
    /// The winners' rule: mean reward of the last `last_steps` >= `last_min` and mean of the
    /// first `first_steps` <= `first_max` (push 150 / 0.98 / 5 / 0.33; lift 0.96).
    RewardRule {
        /// Steps at the end.
        last_steps: usize,
        /// Minimum mean reward over them.
        last_min: f64,
        /// Steps at the start.
        first_steps: usize,
        /// Maximum mean reward over them.
        first_max: f64,
    },
    /// The episodes an analyst reviewed as expert (a review file), nothing else: for data
    /// without a usable reward. The run chooses it by itself when every return is the same.
    Reviewed,
}

impl SeedRule {
    /// The winners' reward rule for a task.
    pub fn reward_rule(task: Task) -> Self {
        SeedRule::RewardRule {
            last_steps: 150,
            last_min: match task {
                Task::Push | Task::Generic => 0.98,
                Task::Lift => 0.96,
            },
            first_steps: 5,
            first_max: 0.33,
        }
    }
}

/// Relative weights of the kinds of synthetic negatives (normalised when sampling).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NegativeMix {
    /// Paper: positive state + uniform random action.
    pub positive_state_random_action: f64,
    /// Paper: uniform random state + positive action.
    pub random_state_positive_action: f64,
    /// Paper: uniform random state + uniform random action.
    pub random_state_random_action: f64,
    /// Winners: positive state + the action of a not-positive episode.
    pub positive_state_other_action: f64,
    /// Sift: a real transition (state and action) of one of the lowest-confidence episodes
    /// (lowest return at turn 0), see [`FilterConfig::low_confidence_fraction`].
    #[serde(default)]
    pub low_confidence_transition: f64,
}

/// One kind of negative, in the order [`NegativeKind::ALL`] draws them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NegativeKind {
    /// A positive state with a uniform random action.
    PositiveStateRandomAction,
    /// A uniform random state with a positive action.
    RandomStatePositiveAction,
    /// A uniform random state with a uniform random action.
    RandomStateRandomAction,
    /// A positive state with the action of a not-positive episode.
    PositiveStateOtherAction,
    /// A real transition of one of the least confident episodes.
    LowConfidenceTransition,
}

impl NegativeKind {
    /// Every kind, in the order a draw walks them (the order of [`NegativeMix`]'s fields).
    pub const ALL: [NegativeKind; 5] = [
        NegativeKind::PositiveStateRandomAction,
        NegativeKind::RandomStatePositiveAction,
        NegativeKind::RandomStateRandomAction,
        NegativeKind::PositiveStateOtherAction,
        NegativeKind::LowConfidenceTransition,
    ];

    /// Whether the negative keeps the state of a positive (and only replaces its action).
    pub fn keeps_positive_state(self) -> bool {
        matches!(
            self,
            NegativeKind::PositiveStateRandomAction | NegativeKind::PositiveStateOtherAction
        )
    }
}

impl NegativeMix {
    /// The weight of one kind.
    pub fn weight(&self, kind: NegativeKind) -> f64 {
        match kind {
            NegativeKind::PositiveStateRandomAction => self.positive_state_random_action,
            NegativeKind::RandomStatePositiveAction => self.random_state_positive_action,
            NegativeKind::RandomStateRandomAction => self.random_state_random_action,
            NegativeKind::PositiveStateOtherAction => self.positive_state_other_action,
            NegativeKind::LowConfidenceTransition => self.low_confidence_transition,
        }
    }

    /// The sum of the weights.
    pub fn total_weight(&self) -> f64 {
        NegativeKind::ALL.iter().map(|&k| self.weight(k)).sum()
    }

    /// The kind a uniform draw `pick` in `0..total_weight()` falls on: the kinds' weights laid
    /// end to end in [`NegativeKind::ALL`] order.
    pub fn kind_at(&self, mut pick: f64) -> NegativeKind {
        // The last kind takes whatever rounding leaves past the others.
        let [walked @ .., last] = NegativeKind::ALL;
        for kind in walked {
            let w = self.weight(kind);
            if pick < w {
                return kind;
            }
            pick -= w;
        }
        last
    }

    /// Whether every kind with weight keeps a positive state: then negative `i` of a batch can
    /// pair with positive `i` (the state encoder runs once per pair).
    pub fn is_paired(&self) -> bool {
        NegativeKind::ALL
            .iter()
            .all(|&k| k.keeps_positive_state() || self.weight(k) == 0.0)
    }

    /// The paper's three kinds in equal parts.
    pub fn paper() -> Self {
        NegativeMix {
            positive_state_random_action: 1.0,
            random_state_positive_action: 1.0,
            random_state_random_action: 1.0,
            positive_state_other_action: 0.0,
            low_confidence_transition: 0.0,
        }
    }

    /// The winners' kinds: a positive state with a far random action or a far other action.
    /// With only these kinds, negative `i` of a batch takes the state of its positive `i` (a
    /// contrastive pair), and the state encoder runs once per pair.
    pub fn winners() -> Self {
        NegativeMix {
            positive_state_random_action: 1.0,
            random_state_positive_action: 0.0,
            random_state_random_action: 0.0,
            positive_state_other_action: 1.0,
            low_confidence_transition: 0.0,
        }
    }
}

/// How many training rows an epoch holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpochSize {
    /// The winners' epoch (their `TorchDatasetHandler`): as many rows as there are positive
    /// transitions, positives and negatives together, so `n_positive / batch` steps. With
    /// paired negatives a step holds `batch / 2` positives and a negative of each one's state;
    /// the positives are drawn from a shuffled stream that passes over every positive transition
    /// once every two epochs, so each state enters a turn's training as often, as a positive
    /// and as a negative, as in their code.
    Winners,
    /// Every positive transition is a positive row once per epoch: `n_positive / (batch / 2)`
    /// steps, twice the winners' training. Sift's first epoch (results written
    /// before the field existed).
    #[default]
    EveryPositive,
}

impl EpochSize {
    /// Training steps of one epoch over `n_positive` positive transitions at `batch` rows.
    pub fn steps(self, n_positive: usize, batch: usize) -> usize {
        let half = (batch / 2).max(1);
        match self {
            EpochSize::Winners => n_positive.div_ceil(2 * half),
            EpochSize::EveryPositive => n_positive.div_ceil(half),
        }
    }

    /// Epochs between two reshuffles of the positives (one pass over every positive).
    pub fn epochs_per_pass(self) -> usize {
        match self {
            EpochSize::Winners => 2,
            EpochSize::EveryPositive => 1,
        }
    }
}

/// Which per-episode summary of the per-step p(expert) the threshold applies to.
///
/// The paper selects by the mean. The minimum asks that *no* step of the episode looks
/// unlike the positives: a weak policy's episode can look expert for most of its steps (the
/// same start, a similar approach) and give itself away in a few, which a mean over 750 steps
/// hides. On the push sets the minimum ranks the labelled experts better than the mean
/// (docs/RESULTS.md); its thresholds live on a different scale (about 0.01, not 0.96).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// The mean over the episode's steps (the paper's confidence).
    #[default]
    Mean,
    /// The minimum over its steps.
    Min,
    /// The 10th percentile over its steps.
    P10,
    /// The fusion of the episode's return with the classifier's mean and min p: the quantile
    /// (0-1) of the sum of their rank scores ([`crate::filter::fusion::fused_quantiles`]);
    /// 0.5 is the median, so theta 0.5 selects the top half.
    Fused,
}

impl Statistic {
    /// Every statistic, in the order menus list them.
    pub const ALL: [Statistic; 4] = [
        Statistic::Fused,
        Statistic::Mean,
        Statistic::Min,
        Statistic::P10,
    ];

    /// The short name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Statistic::Mean => "mean",
            Statistic::Min => "min",
            Statistic::P10 => "p10",
            Statistic::Fused => "fused",
        }
    }

    /// What it is, for labels: "mean p(expert)".
    pub fn label(self) -> &'static str {
        match self {
            Statistic::Mean => "mean p(expert)",
            Statistic::Min => "min p(expert)",
            Statistic::P10 => "10th-percentile p(expert)",
            Statistic::Fused => "fused rank (return + classifier)",
        }
    }
}

/// How the selection threshold is chosen each turn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Threshold {
    /// A fixed theta_conf (paper: 0.96 push, 0.95 lift).
    Fixed {
        /// The threshold on the episode confidence.
        theta: f64,
    },
    /// The later paper's rule: the last local minimum of a degree-6 polynomial fitted to the
    /// 20-bin histogram of episode confidences, capped (0.96); the cap when there is none.
    Adaptive {
        /// The largest threshold it may choose.
        cap: f64,
    },
}

/// When the fused rank leans further on the classifier: where the share check
/// ([`crate::filter::share`]) fits a separation of at least `min_separation`, so that
/// classifiers trained on the fused rank's own split tell its two sides apart that well, the
/// rank the cut goes on is re-made with the classifier at `classifier_weight`. The separation
/// is label-free and measured on the run's own data: a small set, or a task whose per-step
/// evidence is weak, fits a low one and keeps the recipe's weight (docs/RESULTS.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrustedClassifier {
    /// The share check's fitted separation (an AUC in [0.5, 1]) from which it applies.
    pub min_separation: f64,
    /// The classifier's weight in the fused rank there, in [0, 1].
    pub classifier_weight: f64,
    /// Whether the share is measured again on the re-made rank and the cut set at the
    /// candidate share whose split its classifiers learn best ([`crate::filter::share::peak_share`]).
    /// The fit of the first check, on the recipe's rank, leans high where a weak policy ranks
    /// just below the expert: the split that includes it is learnable too. Files written before
    /// it existed: no.
    #[serde(default)]
    pub recheck_share: bool,
    /// Whether that check measures one more split, half a candidate step (0.05) below its
    /// peak, and cuts there where that split is learnt better
    /// ([`crate::filter::share::refined_share`]): the candidates lie 0.1 apart, and a share
    /// between two of them is cut up to 0.05 off without. Files written before it existed: no.
    #[serde(default)]
    pub refine_peak: bool,
    /// Whether a run with review labels measures the separation too (the first check alone)
    /// and makes its labelled rank at `classifier_weight` where it is trusted; the labels set
    /// the cut as before. Without, a run's first labels would hand a trusted rank back to the
    /// recipe's weight. Files written before it existed: no.
    #[serde(default)]
    pub with_review: bool,
    /// Whether a run whose classifier loop stayed at its seed
    /// ([`crate::filter::Diagnostics::stalled`]) keeps the recipe's weight whatever the
    /// separation. The check's classifiers learn the
    /// fused rank's splits; the rank re-made at `classifier_weight` weighs the loop's own
    /// classifier, which there learnt the seed alone (push-hold-2, reported on: a stalled run
    /// trusted at 0.87, cut at 0.40 where the share is 0.60). Files written before it existed:
    /// no.
    #[serde(default)]
    pub unless_stalled: bool,
    /// Where the share is measured again (`recheck_share`), the most its peak may lie above the
    /// first check's fit (in share; the fit at the nearest candidate where it lies beyond
    /// them): the cut goes at the peak of the points up to that bound
    /// ([`crate::filter::share::peak_share_at_most`]). The first fit leans above the share,
    /// not below, where a weak policy nearly as good as the expert ranks just below it, so a
    /// peak that sharp curves place well lies below the fit or within a step above it; a peak
    /// further above is the argmax of a flat curve (push-hold-8's seed 1: a fit of 0.51, a
    /// curve within 0.10 from 0.2 to 0.8, its peak at 0.8 and 32 of 40 selected). `None`:
    /// unbounded (files written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_peak_above_fit: Option<f64>,
    /// Whether, in a run with review labels that this check does not trust (the separation
    /// too low, or a loop that stayed at its seed), the labels may raise the weight to
    /// `classifier_weight`: where the rank at that weight orders the reviewed episodes (each
    /// scored by classifiers that did not learn its label) strictly better than the recipe's
    /// rank, with at least two of either class reviewed
    /// ([`crate::filter::fusion::label_trust`]). Labels never lower a trusted weight. Files
    /// written before it existed: no.
    #[serde(default)]
    pub labels_may_raise: bool,
}

impl TrustedClassifier {
    /// Whether a run whose loop did (`stalled`) or did not stay at its seed may trust its
    /// classifier at all, whatever the separation: always, unless the config asks otherwise.
    pub fn may_trust(&self, stalled: bool) -> bool {
        !(self.unless_stalled && stalled)
    }

    /// Whether a run trusts its classifier: the share check's classifiers separate the fused
    /// rank's split at `separation` (at least `min_separation`), and it may
    /// ([`Self::may_trust`]).
    pub fn trusts(&self, separation: f64, stalled: bool) -> bool {
        separation >= self.min_separation && self.may_trust(stalled)
    }
}

/// The filter's settings. Defaults: the winners' negatives and network, the paper's seed
/// (top 10 %) and thresholds, 20 of the winners' epochs a turn, at most 5 turns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterConfig {
    /// First positives.
    pub seed_rule: SeedRule,
    /// Kinds of negatives.
    pub negatives: NegativeMix,
    /// Fraction of episodes, the least confident of the previous turn (the lowest returns at
    /// turn 0), whose transitions are the real negatives of `low_confidence_transition`.
    #[serde(default = "default_low_confidence_fraction")]
    pub low_confidence_fraction: f64,
    /// Minimum L2 distance between a negative action and the true one.
    pub min_action_distance: f32,
    /// Encoder widths (the last is the encoding, 2 x action_dim).
    pub encoder: Vec<usize>,
    /// Predictor hidden widths.
    pub predictor: Vec<usize>,
    /// Adam learning rate.
    pub lr: f32,
    /// Adam L2 weight decay.
    pub weight_decay: f32,
    /// Mini-batch size (half positives, half negatives).
    pub batch: usize,
    /// Epochs per turn; an epoch is one pass over the positive transitions, sized by
    /// [`FilterConfig::epoch_size`].
    pub epochs: usize,
    /// What one epoch holds (the winners' epoch; files written before the field existed used
    /// [`EpochSize::EveryPositive`]).
    #[serde(default)]
    pub epoch_size: EpochSize,
    /// At least this many training steps per turn, whatever the epochs give: with few positive
    /// transitions (a small dataset, an early turn) 20 epochs can be a dozen steps, too few for
    /// the classifier and for BatchNorm's running statistics (momentum 0.1) to settle.
    pub min_steps_per_turn: usize,
    /// At most this many training steps per classifier a turn, whatever the epochs give
    /// (`None`: every epoch in full). The epochs' steps grow with the positives (20 winners'
    /// epochs are 5.5 k steps at 374 positive episodes of 750 steps, 16 k at 1,100), so
    /// without a bound a turn's time grows with the data. The bound trades some of the
    /// ranking for that time where it binds (docs/RESULTS.md: large data). With the bound an
    /// epoch holds `max / epochs` steps and the positives are still
    /// reshuffled once per full pass over them. Files written before it existed: `None`.
    #[serde(default)]
    pub max_steps_per_turn: Option<usize>,
    /// Threshold rule.
    pub threshold: Threshold,
    /// The per-episode statistic the threshold applies to (files written before it existed
    /// selected by the mean).
    #[serde(default)]
    pub statistic: Statistic,
    /// At most this factor more positives from one turn to the next (the most confident of
    /// the selection); `None`: every selected episode. A guard against self-training running
    /// away: an episode let in too early teaches the next classifier its kind. The selection
    /// a turn reports is the threshold's either way.
    #[serde(default)]
    pub max_growth: Option<f64>,
    /// Maximum number of turns.
    pub max_turns: usize,
    /// Classifiers per turn; the episode confidence averages their p(expert) (paper: 1; the
    /// positive-unlabelled follow-up: 3). With `folds` > 1, classifiers per fold.
    pub ensemble: usize,
    /// Cross-fitting by episode: the episodes are dealt (seeded) into this many folds, each
    /// fold's classifier trains on the positives and negatives of the other folds, and an
    /// episode's confidence comes from the classifier of its own fold, which never saw it.
    /// 1: one classifier trains on everything and scores everything (the paper; files written
    /// before it existed).
    #[serde(default = "default_folds")]
    pub folds: usize,
    /// After the loop, select by the fusion of the return with the last classifier
    /// ([`Statistic::Fused`] >= 0.5: the top half of the fused ranking; with the first turn's
    /// classifier where the last one drifted from the return). Files written before it
    /// existed: no.
    #[serde(default)]
    pub final_fusion: bool,
    /// The classifier's weight in the fused rank, in [0, 1] (the return's is 1 minus it;
    /// [`crate::filter::fusion::weighted_fused_quantiles`]). Files written before it existed:
    /// 0.5, the equal sum.
    #[serde(default = "default_classifier_weight")]
    pub classifier_weight: f64,
    /// A larger classifier weight for a run whose classifier proved itself without labels
    /// (`None`: `classifier_weight` throughout). Files written before it existed: `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trusted_classifier: Option<TrustedClassifier>,
    /// After the fusion and without review labels, measure the expert share from the
    /// classifier's self-consistency ([`crate::filter::share`]) and cut the fused ranking
    /// there where the classifier separates well enough; the top half otherwise. Files
    /// written before it existed: no (the top half).
    #[serde(default)]
    pub estimate_share: bool,
    /// Where the share check is used, cut at no more than the expert share of a two-class
    /// mixture fitted to the return alone ([`crate::filter::fusion::Fit`] on one view): where
    /// the return separates the classes (lift), that share follows the truth, while the check
    /// leans above it where a weak policy nearly as good as the expert ranks just below it
    /// ([`crate::filter::share::ShareEstimate::return_bound`]). Files written before it
    /// existed: no.
    #[serde(default)]
    pub bound_share_by_return: bool,
    /// Where the share check's fit separates well enough but lies beyond its candidates' range,
    /// use it with the cut at the nearest candidate instead of keeping the top half
    /// ([`crate::filter::share::ShareEstimate::use_beyond_candidates`]). Files written before
    /// it existed: no.
    #[serde(default)]
    pub share_beyond_candidates: bool,
    /// Where the share check is used but the run does not trust its classifier (its fit
    /// separates less than the trusted classifier's threshold,
    /// [`TrustedClassifier::min_separation`], or trust was withheld from a loop that stayed at
    /// its seed; every fit where the config trusts no classifier), cut at no more than this share
    /// ([`crate::filter::share::ShareEstimate::cap_untrusted`]): without the trusted rank's
    /// peak to correct it, a fit that leans above the share cuts weak episodes in. Files
    /// written before it existed: `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_untrusted_share: Option<f64>,
    /// With review labels and `estimate_share`, run the same share check as without them and
    /// start the labels' threshold from its cut: a normal prior of this sd (in fused quantile)
    /// around it ([`crate::filter::fusion::ThresholdPrior`]), so a few labels refine the
    /// measured share instead of starting again from the top half. `None`, or a check that did
    /// not separate well enough to be used: a Beta(2, 2) on the top half. Files written before
    /// it existed: `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels_prior_sd: Option<f64>,
    /// With `final_fusion`, where the run does not trust its classifier (the share check did
    /// not raise its weight: [`TrustedClassifier`]), the weight in [0, 1] of how typically
    /// each episode behaves of the fused rank's top half, counted beside the rank itself
    /// ([`crate::filter::fusion::with_typicality`]) in the rank the cut goes on, labels or not;
    /// the cut's quantile is where it would be without. `None` (or 0): return and classifier
    /// alone. Files written before it existed: `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub typicality_weight: Option<f64>,
    /// Random seed of everything (initialisation, sampling).
    pub seed: u64,
    /// Arithmetic of the classifier's matrix products (bf16 operands on AMX, f32 sums; results
    /// written before it existed were f32).
    #[serde(default)]
    pub precision: Precision,
}

impl FilterConfig {
    /// The sd labels start from the share check's cut with ([`FilterConfig::labels_prior_sd`]):
    /// `None` where the config does not ask, does not run the check, or gives no usable sd.
    pub fn labels_prior_sd_in_use(&self) -> Option<f64> {
        self.labels_prior_sd
            .filter(|sd| sd.is_finite() && *sd > 0.0 && self.estimate_share)
    }

    /// The defaults for a task.
    pub fn for_task(task: Task) -> Self {
        FilterConfig {
            seed_rule: SeedRule::TopFraction { fraction: 0.10 },
            negatives: NegativeMix::winners(),
            low_confidence_fraction: default_low_confidence_fraction(),
            min_action_distance: 0.4,
            encoder: vec![512, 512, 256, 128, 18],
            predictor: vec![128, 128],
            lr: 1e-3,
            weight_decay: 3e-3,
            batch: 1024,
            epochs: 20,
            epoch_size: EpochSize::Winners,
            min_steps_per_turn: 200,
            max_steps_per_turn: None,
            threshold: Threshold::Fixed {
                theta: match task {
                    Task::Push | Task::Generic => 0.96,
                    Task::Lift => 0.95,
                },
            },
            statistic: Statistic::Mean,
            max_growth: None,
            max_turns: 5,
            ensemble: 1,
            folds: 1,
            final_fusion: false,
            classifier_weight: EQUAL_WEIGHT,
            trusted_classifier: None,
            estimate_share: false,
            bound_share_by_return: false,
            share_beyond_candidates: false,
            max_untrusted_share: None,
            labels_prior_sd: None,
            typicality_weight: None,
            seed: 0,
            precision: Precision::Bf16,
        }
    }
}

fn default_classifier_weight() -> f64 {
    EQUAL_WEIGHT
}

fn default_folds() -> usize {
    1
}

fn default_low_confidence_fraction() -> f64 {
    0.3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trusted_classifier_needs_the_separation_and_where_asked_a_loop_that_grew() {
        let trusted = |unless_stalled| TrustedClassifier {
            min_separation: 0.85,
            classifier_weight: 0.9,
            recheck_share: true,
            refine_peak: true,
            with_review: true,
            unless_stalled,
            max_peak_above_fit: Some(0.1),
            labels_may_raise: true,
        };
        assert!(trusted(true).trusts(0.85, false));
        assert!(!trusted(true).trusts(0.849, false));
        assert!(!trusted(true).trusts(0.99, true));
        assert!(trusted(false).trusts(0.99, true));
        assert!(!trusted(true).may_trust(true) && trusted(true).may_trust(false));
        // Older configs read without the field: the rule off.
        let old: TrustedClassifier = serde_json::from_str(
            r#"{"min_separation":0.85,"classifier_weight":0.9,"recheck_share":true}"#,
        )
        .unwrap();
        assert!(!old.unless_stalled && !old.with_review && !old.refine_peak);
        assert_eq!(old.max_peak_above_fit, None);
    }

    #[test]
    fn the_winners_epoch_is_half_of_every_positive_once() {
        // 9,000 positives (the dev set's 12 seed episodes) at batch 1024: the winners' epoch is
        // 9,000 rows = 9 steps; every positive once as a positive takes 18.
        assert_eq!(EpochSize::Winners.steps(9_000, 1024), 9);
        assert_eq!(EpochSize::EveryPositive.steps(9_000, 1024), 18);
        assert_eq!(EpochSize::Winners.steps(1, 1024), 1);
        // A pass over the positives spans the same steps either way: one positive row each.
        for n in [1, 511, 512, 513, 9_000, 280_500] {
            let pass = |e: EpochSize| e.steps(n, 1024) * e.epochs_per_pass();
            assert!(pass(EpochSize::Winners) * 512 >= n, "{n}");
            assert!(
                pass(EpochSize::Winners) <= pass(EpochSize::EveryPositive) + 1,
                "{n}"
            );
        }
    }

    #[test]
    fn a_config_written_before_the_epoch_size_existed_reads_as_every_positive() {
        let mut json = serde_json::to_value(FilterConfig::for_task(Task::Push)).unwrap();
        assert_eq!(json["epoch_size"], "winners");
        json.as_object_mut().unwrap().remove("epoch_size");
        let old: FilterConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.epoch_size, EpochSize::EveryPositive);
    }
}
