//! Filter recipes: a named set of settings, and the user's overrides on top of it. This is the
//! only place a recipe is defined; `sift filter` maps its flags and the app its form onto
//! [`FilterOptions`], and both get their [`FilterConfig`] from [`FilterOptions::config`].

use serde::{Deserialize, Serialize};

use crate::dataset::Task;
use crate::error::{Result, SiftError};
use crate::filter::config::{ADAPTIVE_CAP, REAL_NEGATIVE_WEIGHT};
use crate::filter::fusion::EQUAL_WEIGHT;
use crate::filter::{
    EpochSize, FilterConfig, NegativeMix, SeedRule, Statistic, Threshold, TrustedClassifier,
};
use crate::nn::Precision;

/// The classifier's weight in the default recipe's fused rank on lift (the return's: 0.75).
/// Chosen on the tuning sets lift-dev-40, lift-sim-mixed-dev and lift-tune-far (docs/RESULTS.md):
/// every weight from 0.2 to 0.3 kept each set's worst seed at or above the top half by return,
/// the equal weight did not; on the earlier held-out lift sets the equal weight lost 3-15
/// points to the return alone.
pub const LIFT_CLASSIFIER_WEIGHT: f64 = 0.25;

/// The default recipe's bound on a classifier's training steps a turn
/// ([`FilterConfig::max_steps_per_turn`]): at 1,024 rows a step, 20 epochs reach it from about
/// 140 positive episodes of 750 steps, so on the 40-240-episode sets it binds late or never,
/// and a full-scale turn (3,734 episodes) trains in about a minute on two cores without AMX
/// instead of growing to several (the whole default there: 441 s, against more than 17 min).
/// Chosen on the tiled full-scale push file (made from the tuning set push-sim-mixed-dev;
/// docs/PERFORMANCE.md); at 480 episodes (push-bc, held out) it saved 8 % of the time and
/// cost 0.02 of accuracy on the seed measured both ways (docs/RESULTS.md).
pub const ROBUST_MAX_STEPS_PER_TURN: usize = 2_000;

/// The default recipe's cap on a push cut whose share check separates too little for the
/// trusted classifier ([`FilterConfig::max_untrusted_share`]): the top half. Chosen on push-hold-9,
/// push-hold-7 and push-tune-few rolled out again (sets already reported on, then tuning sets;
/// docs/RESULTS.md), where every untrusted fit above half lay above the truth (0.40, 0.175
/// and 0.15 expert) and the cap gained 0.05-0.075 on each run it moved; no push fit under the
/// trusted threshold has been seen above half where the share was. Held out on push-hold-11:
/// neutral on the one run it moved.
pub const PUSH_MAX_UNTRUSTED_SHARE: f64 = 0.5;

/// The default recipe's weight of behaviour typicality in a push rank whose classifier is not
/// trusted ([`FilterConfig::typicality_weight`]). Chosen on push-tune-typ (new), push-hold-11
/// and push-tune-cover rolled out again, push-sim-mixed-dev and the built-in sample (tuning
/// sets; docs/RESULTS.md, "Behaviour typicality in the push rank"): 0.2-0.33 moved the same
/// runs the same way, gaining 0.05-0.10 on every push-hold-11 run (where the default was below
/// the top half) and losing 0.05 on one push-tune-typ run; on trusted runs it would have cost
/// 0.017 a run. Held out on push-hold-13 and push-hold-14: one run of four lower by 0.05, the
/// rest unchanged, both sets above both return baselines.
pub const PUSH_TYPICALITY_WEIGHT: f64 = 0.25;

/// How far the default lets review labels move the threshold from the share check's cut
/// ([`FilterConfig::labels_prior_sd`]), in fused quantile: one step of the check's candidate
/// shares, about what five labels at the cut say on their own (docs/RESULTS.md: labels that
/// refine the measured share).
pub const LABELS_PRIOR_SD: f64 = 0.1;

/// Where the default trusts the push classifier more ([`FilterConfig::trusted_classifier`]):
/// from a share-check separation of 0.85 the fused rank the cut goes on weighs the classifier
/// 0.9 and the return 0.1. Chosen on the push tuning sets (docs/RESULTS.md): the runs that
/// fitted 0.90-1.0 (push-sim-mixed-dev, push-tune-big, one seed of the built-in sample) ranked
/// better the more the classifier weighed, up to 0.9 (1.0 lost on the sample); the two that
/// fitted 0.78-0.80 (the sample's other seeds) lost up to 0.10 from any weight above 0.6. The
/// separation is measured on the run's own data: the threshold sits between the two groups.
/// There the share is measured again on the trusted rank and cut at its curve's peak
/// (`recheck_share`): the first fit, on the recipe's rank, leant 0.12-0.16 above the share on
/// push-tune-lean, where a weak checkpoint nearly as good as the expert ranks below it
/// (accuracy 0.857 mean to 0.957); on push-sim-mixed-dev and the sample the mean held
/// (0.936 to 0.939, 0.942 unchanged). It costs a second check (7 more classifier pairs).
/// The peak is then refined (`refine_peak`): one more split half a candidate step below it,
/// the cut there where it is learnt better. Below only: on push-tune-mid (a share of 0.45,
/// between two candidates) and push-sim-mixed-dev, a point half a step above the peak won on
/// three of the six runs, each time away from the share (the points above the share lean
/// high); the point below moved the cut to the share on two of push-tune-mid's three seeds
/// (accuracy 0.912 to 0.921 mean, precision 0.863 to 0.898) and no cut on the sets whose shares
/// lie on or next to a candidate (docs/RESULTS.md). It costs one classifier pair more.
/// With review labels the first check still runs (`with_review`) and the labelled rank is made
/// at 0.9 where it trusts, the labels setting the cut: at the recipe's 0.5 a trusted run's
/// first five labels cost it accuracy (the sample's seed 1: 0.975 without labels, 0.875 with
/// five; 0.925 at 0.9; docs/RESULTS.md). A run whose classifier loop stayed at its seed is
/// not trusted (`unless_stalled`): the rank re-made at 0.9 weighs the loop's classifier, which
/// there learnt the seed alone (push-hold-2's seed 1, reported on: trusted at a separation of
/// 0.87, cut at 0.40 where the share is 0.60, 21 experts out); the runs on the tuning sets
/// that trusted grew beyond their seeds, and keep their results.
/// The peak is bounded by the first fit (`max_peak_above_fit`, 0.1: a candidate step above it):
/// the first fit leans above the share where two splits are learnable, not below it, and the
/// peaks that chose the recheck lay 0.16 below their fits to 0.05 above them; a peak further up
/// is the argmax of a flat curve (push-hold-8's seed 1, a tuning set by then: a fit of 0.51, the
/// candidates' curve within 0.10 from 0.2 to 0.8 and its peak at 0.8, 0.600 accuracy; bounded,
/// the refined point 0.55 was learnt best of all, 0.850). The runs that chose the recheck and
/// the refinement, and push-tune-flat's, keep their results (docs/RESULTS.md).
/// Review labels may raise an untrusted run to the trusted weight (`labels_may_raise`): on
/// push-tune-damp, where a weak checkpoint outscores the expert by return and every loop
/// stayed at its seed, ten queue labels were worse than five on the recipe's rank (0.800 to
/// 0.775), and the rank at 0.9 ordered the unreviewed episodes better on three of four
/// labelled rounds (AUC 0.87-0.99 against 0.86-0.96; worse on one, 0.76 against 0.81). Held
/// out on push-hold-15, ten labels went from 0.917 to 0.967 (docs/RESULTS.md).
pub const PUSH_TRUSTED_CLASSIFIER: TrustedClassifier = TrustedClassifier {
    min_separation: 0.85,
    classifier_weight: 0.9,
    recheck_share: true,
    refine_peak: true,
    with_review: true,
    unless_stalled: true,
    max_peak_above_fit: Some(0.1),
    labels_may_raise: true,
};

/// A named set of filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recipe {
    /// The default, the most robust measured across push and lift from 40 to 480 episodes
    /// and at full scale (push; docs/RESULTS.md): Sift's classifier loop (min p >= 0.01, real
    /// negatives, growth cap x2), then the fused rank of the episodes' return and the last
    /// classifier's mean and min p ([`Statistic::Fused`]; the first turn's classifier where
    /// the last one drifted from the return), cut at the expert share the share check measures
    /// ([`crate::filter::share`]) where its classifiers separate the classes, at the top half
    /// otherwise. The return carries lift, where the per-step classifier cannot tell the
    /// checkpoints apart: there the classifier weighs [`LIFT_CLASSIFIER_WEIGHT`] and the
    /// return the rest, and the cut goes no higher than the share a two-class mixture of the
    /// return alone puts on the experts ([`FilterConfig::bound_share_by_return`]); the
    /// classifier carries push, where experts fail and weak checkpoints
    /// succeed: there the two weigh the same, and the classifier 0.9 where the share check's
    /// classifiers separate well, the share then measured again on that rank
    /// ([`PUSH_TRUSTED_CLASSIFIER`]), and a share the check fits beyond its candidates is cut
    /// at the nearest one ([`FilterConfig::share_beyond_candidates`]); where they separate too
    /// little to be trusted, the cut goes no higher than the top half
    /// ([`PUSH_MAX_UNTRUSTED_SHARE`]). Each classifier's turn trains at most
    /// [`ROBUST_MAX_STEPS_PER_TURN`] steps.
    #[default]
    Robust,
    /// The paper's: the mean p(expert), theta_conf 0.96 push / 0.95 lift, synthetic negatives
    /// only ([`FilterConfig::for_task`]).
    Paper,
    /// Sift's, the best measured on the push sets (docs/RESULTS.md): an episode is selected when
    /// the minimum over its steps of p(expert) reaches 0.01, the classifier also trains against
    /// real transitions of the least confident episodes, and the positives grow at most x2 a
    /// turn. On very small data (60 episodes or fewer) it stops at its seed.
    Sift,
}

impl Recipe {
    /// Every recipe, in the order menus list them.
    pub const ALL: [Recipe; 3] = [Recipe::Robust, Recipe::Paper, Recipe::Sift];

    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Recipe::Robust => "robust",
            Recipe::Paper => "paper",
            Recipe::Sift => "sift",
        }
    }

    /// The recipe's settings for a task.
    pub fn config(self, task: Task) -> FilterConfig {
        let mut config = FilterConfig::for_task(task);
        match self {
            Recipe::Paper => {}
            Recipe::Robust => {
                config.statistic = Statistic::Min;
                config.threshold = Threshold::Fixed { theta: 0.01 };
                config.negatives.low_confidence_transition = REAL_NEGATIVE_WEIGHT;
                config.max_growth = Some(2.0);
                config.final_fusion = true;
                config.estimate_share = true;
                config.labels_prior_sd = Some(LABELS_PRIOR_SD);
                config.max_steps_per_turn = Some(ROBUST_MAX_STEPS_PER_TURN);
                config.classifier_weight = match task {
                    // Data of another robot: nothing measured says which view is better.
                    Task::Push | Task::Generic => EQUAL_WEIGHT,
                    Task::Lift => LIFT_CLASSIFIER_WEIGHT,
                };
                // Measured on push only: lift's checks fitted at most 0.87, where the return
                // still ranked better than the fused rank (lift-hold-2), and another robot's
                // data has no measurement.
                config.trusted_classifier = (task == Task::Push).then_some(PUSH_TRUSTED_CLASSIFIER);
                // Measured on lift, where the return separates the classes best and the check's
                // curve rises again at the split that takes in a near-expert checkpoint
                // (docs/RESULTS.md); on push the return does not separate them.
                config.bound_share_by_return = task == Task::Lift;
                // Measured on push (a fit below the candidates kept the top half at or below
                // the return's top 10 %); on lift a fit beyond them has not been seen at a
                // separation the guard lets through.
                config.share_beyond_candidates = task == Task::Push;
                // Measured on push, where the trusted classifier's threshold separates the fits
                // the trusted rank corrects from those it does not; on lift untrusted fits above
                // half were right as often as not (lift-share, lift-hold-2) and the return's
                // mixture bounds the cut instead.
                config.max_untrusted_share =
                    (task == Task::Push).then_some(PUSH_MAX_UNTRUSTED_SHARE);
                // Measured on push, where a checkpoint as good as the expert hides from the
                // return; on lift typicality ranked below the return everywhere.
                config.typicality_weight = (task == Task::Push).then_some(PUSH_TYPICALITY_WEIGHT);
            }
            Recipe::Sift => {
                config.statistic = Statistic::Min;
                config.threshold = Threshold::Fixed { theta: 0.01 };
                config.negatives.low_confidence_transition = REAL_NEGATIVE_WEIGHT;
                config.max_growth = Some(2.0);
            }
        }
        config
    }
}

/// How the first positives are chosen, when the user says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeedChoice {
    /// The top fraction of episodes by return.
    TopFraction(f64),
    /// The winners' reward rule for the task.
    RewardRule,
    /// The episodes reviewed as expert (the run needs a review with at least one).
    Reviewed,
}

/// Which synthetic negatives, when the user says (the real negatives are a separate choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NegativeKinds {
    /// A positive state with a far random action or a far action of a not-positive episode.
    Winners,
    /// The paper's three kinds, random states included.
    Paper,
}

/// How the threshold is chosen, when the user says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThresholdChoice {
    /// A fixed theta_conf on the statistic.
    Fixed(f64),
    /// The valley of the confidence histogram each turn, capped at [`ADAPTIVE_CAP`].
    Adaptive,
}

/// A recipe and what the user changed of it; `None` keeps the recipe's setting.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FilterOptions {
    /// The named starting point.
    pub recipe: Recipe,
    /// Random seed.
    pub seed: Option<u64>,
    /// First positives.
    pub seed_rule: Option<SeedChoice>,
    /// Synthetic negatives.
    pub negatives: Option<NegativeKinds>,
    /// Real transitions of the least confident episodes as negatives too.
    pub real_negatives: Option<bool>,
    /// Epochs per turn.
    pub epochs: Option<usize>,
    /// What one epoch holds.
    pub epoch_size: Option<EpochSize>,
    /// Maximum number of turns.
    pub max_turns: Option<usize>,
    /// The growth cap of the positives (`Some(None)`: no cap).
    pub max_growth: Option<Option<f64>>,
    /// The bound on a classifier's training steps a turn (`Some(None)`: every epoch in full).
    pub max_steps_per_turn: Option<Option<usize>>,
    /// The per-episode statistic the threshold applies to.
    pub statistic: Option<Statistic>,
    /// The threshold rule.
    pub threshold: Option<ThresholdChoice>,
    /// Classifiers per turn (per fold).
    pub ensemble: Option<usize>,
    /// Cross-fitting folds of episodes (1: none).
    pub folds: Option<usize>,
    /// Arithmetic of the matrix products.
    pub precision: Option<Precision>,
    /// The classifier's weight in the fused rank, in [0, 1].
    pub classifier_weight: Option<f64>,
    /// After the fusion, measure the expert share from the classifier's self-consistency and
    /// cut the fused rank there ([`crate::filter::share`]; only with the fusion, without
    /// review labels).
    pub estimate_share: Option<bool>,
}

fn setting(setting: &'static str, message: String) -> SiftError {
    SiftError::FilterSetting { setting, message }
}

impl FilterOptions {
    /// The recipe's settings for `task` with every override applied, checked.
    pub fn config(&self, task: Task) -> Result<FilterConfig> {
        let mut config = self.recipe.config(task);
        let recipe_statistic = config.statistic;
        if let Some(seed) = self.seed {
            config.seed = seed;
        }
        match self.seed_rule {
            Some(SeedChoice::TopFraction(fraction)) => {
                if !(fraction > 0.0 && fraction <= 1.0) {
                    return Err(setting(
                        "seed_rule",
                        format!("top fraction {fraction}: a fraction in (0, 1]"),
                    ));
                }
                config.seed_rule = SeedRule::TopFraction { fraction };
            }
            Some(SeedChoice::RewardRule) => config.seed_rule = SeedRule::reward_rule(task),
            Some(SeedChoice::Reviewed) => config.seed_rule = SeedRule::Reviewed,
            None => {}
        }
        if let Some(kinds) = self.negatives {
            // The real negatives are their own choice: keep the recipe's weight of them.
            let real = config.negatives.low_confidence_transition;
            config.negatives = match kinds {
                NegativeKinds::Winners => NegativeMix::winners(),
                NegativeKinds::Paper => NegativeMix::paper(),
            };
            config.negatives.low_confidence_transition = real;
        }
        if let Some(real) = self.real_negatives {
            config.negatives.low_confidence_transition =
                if real { REAL_NEGATIVE_WEIGHT } else { 0.0 };
        }
        if let Some(statistic) = self.statistic {
            config.statistic = statistic;
        }
        match self.threshold {
            Some(ThresholdChoice::Fixed(theta)) => {
                if !theta.is_finite() {
                    return Err(setting(
                        "threshold",
                        format!("theta_conf {theta} is not a number"),
                    ));
                }
                config.threshold = Threshold::Fixed { theta };
            }
            Some(ThresholdChoice::Adaptive) => {
                config.threshold = Threshold::Adaptive { cap: ADAPTIVE_CAP };
            }
            None if config.statistic != recipe_statistic => {
                return Err(setting(
                    "statistic",
                    format!(
                        "selecting by the {} needs its own threshold: the recipe's theta_conf \
                         is a threshold on the {}, and the two live on different scales",
                        config.statistic.label(),
                        recipe_statistic.label()
                    ),
                ));
            }
            None => {}
        }
        if let Some(epochs) = self.epochs {
            config.epochs = epochs;
        }
        if let Some(size) = self.epoch_size {
            config.epoch_size = size;
        }
        if let Some(turns) = self.max_turns {
            config.max_turns = turns;
        }
        if let Some(growth) = self.max_growth {
            if let Some(g) = growth
                && (g.is_nan() || g < 1.0)
            {
                return Err(setting(
                    "max_growth",
                    format!("{g}: a factor of at least 1"),
                ));
            }
            config.max_growth = growth;
        }
        if let Some(bound) = self.max_steps_per_turn {
            if bound == Some(0) {
                return Err(setting(
                    "max_steps_per_turn",
                    "0 steps a turn: at least 1, or no bound".into(),
                ));
            }
            config.max_steps_per_turn = bound;
        }
        if let Some(n) = self.ensemble {
            config.ensemble = n;
        }
        if let Some(folds) = self.folds {
            if folds == 0 {
                return Err(setting("folds", "0 folds: at least 1".into()));
            }
            config.folds = folds;
        }
        if let Some(p) = self.precision {
            config.precision = p;
        }
        if let Some(w) = self.classifier_weight {
            if !(0.0..=1.0).contains(&w) {
                return Err(setting(
                    "classifier_weight",
                    format!(
                        "{w}: a weight in [0, 1] (0: the return alone, 1: the classifier alone)"
                    ),
                ));
            }
            // A weight the user sets is the weight used.
            config.classifier_weight = w;
            config.trusted_classifier = None;
        }
        if let Some(estimate) = self.estimate_share {
            config.estimate_share = estimate;
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_overrides_give_the_recipe() {
        for recipe in Recipe::ALL {
            for task in [Task::Push, Task::Lift] {
                let options = FilterOptions {
                    recipe,
                    ..FilterOptions::default()
                };
                assert_eq!(options.config(task).unwrap(), recipe.config(task));
            }
        }
        assert_eq!(
            Recipe::Paper.config(Task::Lift),
            FilterConfig::for_task(Task::Lift)
        );
    }

    #[test]
    fn the_default_leans_on_the_return_on_lift_and_a_weight_outside_0_1_is_refused() {
        assert_eq!(Recipe::Robust.config(Task::Push).classifier_weight, 0.5);
        assert_eq!(
            Recipe::Robust.config(Task::Lift).classifier_weight,
            LIFT_CLASSIFIER_WEIGHT
        );
        assert_eq!(Recipe::Sift.config(Task::Lift).classifier_weight, 0.5);
        let options = |w| FilterOptions {
            classifier_weight: Some(w),
            ..FilterOptions::default()
        };
        assert_eq!(
            options(0.8).config(Task::Lift).unwrap().classifier_weight,
            0.8
        );
        // The push default trusts a classifier that separates well; a weight set by hand
        // holds throughout.
        assert_eq!(
            Recipe::Robust.config(Task::Push).trusted_classifier,
            Some(PUSH_TRUSTED_CLASSIFIER)
        );
        for task in [Task::Lift, Task::Generic] {
            assert_eq!(Recipe::Robust.config(task).trusted_classifier, None);
        }
        assert_eq!(Recipe::Sift.config(Task::Push).trusted_classifier, None);
        let fixed = options(0.5).config(Task::Push).unwrap();
        assert_eq!(
            (fixed.classifier_weight, fixed.trusted_classifier),
            (0.5, None)
        );
        for bad in [-0.1, 1.5, f64::NAN] {
            let err = options(bad).config(Task::Push).unwrap_err().to_string();
            assert!(err.contains("classifier_weight"), "{err}");
        }
    }

    #[test]
    fn the_default_measures_the_share_and_the_top_half_is_a_choice() {
        assert!(Recipe::Robust.config(Task::Push).estimate_share);
        assert!(Recipe::Robust.config(Task::Lift).estimate_share);
        assert!(Recipe::Robust.config(Task::Lift).bound_share_by_return);
        for config in [
            Recipe::Robust.config(Task::Push),
            Recipe::Robust.config(Task::Generic),
            Recipe::Sift.config(Task::Lift),
            Recipe::Paper.config(Task::Lift),
        ] {
            assert!(!config.bound_share_by_return);
        }
        // A fit beyond the check's candidates is cut at the nearest on push, where it was
        // measured, and keeps the top half elsewhere.
        assert!(Recipe::Robust.config(Task::Push).share_beyond_candidates);
        for task in [Task::Lift, Task::Generic] {
            assert!(!Recipe::Robust.config(task).share_beyond_candidates);
        }
        // An untrusted fit is capped at the top half on push only.
        assert_eq!(
            Recipe::Robust.config(Task::Push).max_untrusted_share,
            Some(PUSH_MAX_UNTRUSTED_SHARE)
        );
        for config in [
            Recipe::Robust.config(Task::Lift),
            Recipe::Robust.config(Task::Generic),
            Recipe::Sift.config(Task::Push),
            Recipe::Paper.config(Task::Push),
        ] {
            assert_eq!(config.max_untrusted_share, None);
            // Behaviour typicality, like the cap, on the push default only.
            assert_eq!(config.typicality_weight, None);
        }
        assert_eq!(
            Recipe::Robust.config(Task::Push).typicality_weight,
            Some(PUSH_TYPICALITY_WEIGHT)
        );
        assert!(!Recipe::Sift.config(Task::Push).estimate_share);
        // Labels start from the measured share in the default only.
        for task in [Task::Push, Task::Lift, Task::Generic] {
            let sd = Recipe::Robust.config(task).labels_prior_sd;
            assert_eq!(sd, Some(LABELS_PRIOR_SD));
            assert_eq!(Recipe::Paper.config(task).labels_prior_sd, None);
            assert_eq!(Recipe::Sift.config(task).labels_prior_sd, None);
        }
        let half = FilterOptions {
            estimate_share: Some(false),
            ..FilterOptions::default()
        };
        let config = half.config(Task::Lift).unwrap();
        assert!(!config.estimate_share && config.final_fusion);
    }

    #[test]
    fn the_negative_kinds_keep_the_recipes_real_negatives() {
        let options = FilterOptions {
            recipe: Recipe::Sift,
            negatives: Some(NegativeKinds::Paper),
            ..FilterOptions::default()
        };
        let config = options.config(Task::Push).unwrap();
        assert_eq!(config.negatives.random_state_random_action, 1.0);
        assert_eq!(
            config.negatives.low_confidence_transition,
            REAL_NEGATIVE_WEIGHT
        );
        let off = FilterOptions {
            real_negatives: Some(false),
            ..options
        };
        assert_eq!(
            off.config(Task::Push)
                .unwrap()
                .negatives
                .low_confidence_transition,
            0.0
        );
    }

    #[test]
    fn another_statistic_needs_its_own_threshold() {
        let options = FilterOptions {
            statistic: Some(Statistic::Mean),
            ..FilterOptions::default()
        };
        let err = options.config(Task::Push).unwrap_err();
        assert!(
            matches!(
                err,
                SiftError::FilterSetting {
                    setting: "statistic",
                    ..
                }
            ),
            "{err}"
        );
        assert!(
            !err.to_string().contains("--"),
            "no flags in the library's words: {err}"
        );
        let with_theta = FilterOptions {
            threshold: Some(ThresholdChoice::Fixed(0.01)),
            ..options
        };
        assert_eq!(
            with_theta.config(Task::Push).unwrap().statistic,
            Statistic::Mean
        );
    }

    /// The setting a refused config names, `None` when the options are accepted.
    fn refused_setting(options: FilterOptions) -> Option<&'static str> {
        match options.config(Task::Push) {
            Err(SiftError::FilterSetting { setting, .. }) => Some(setting),
            _ => None,
        }
    }

    #[test]
    fn bad_values_name_their_setting() {
        let growth = FilterOptions {
            max_growth: Some(Some(0.5)),
            ..FilterOptions::default()
        };
        assert_eq!(refused_setting(growth), Some("max_growth"));
        let steps = FilterOptions {
            max_steps_per_turn: Some(Some(0)),
            ..FilterOptions::default()
        };
        assert_eq!(refused_setting(steps), Some("max_steps_per_turn"));
        let seed = FilterOptions {
            seed_rule: Some(SeedChoice::TopFraction(0.0)),
            ..FilterOptions::default()
        };
        assert_eq!(refused_setting(seed), Some("seed_rule"));
    }
}
