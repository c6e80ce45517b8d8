//! Every variant of the method, with the paper's defaults.

use serde::{Deserialize, Serialize};

use crate::dataset::Task;
use crate::nn::Precision;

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
}

impl SeedRule {
    /// The winners' reward rule for a task.
    pub fn reward_rule(task: Task) -> Self {
        SeedRule::RewardRule {
            last_steps: 150,
            last_min: match task {
                Task::Push => 0.98,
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

impl NegativeMix {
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

/// The filter's settings. Defaults: the winners' negatives and network, the paper's seed
/// (top 10 %) and thresholds, 20 epochs a turn, at most 5 turns.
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
    /// Epochs per turn; an epoch is one pass over the positive transitions.
    pub epochs: usize,
    /// At least this many training steps per turn, whatever the epochs give: with few positive
    /// transitions (a small dataset, an early turn) 20 epochs can be a dozen steps, too few for
    /// the classifier and for BatchNorm's running statistics (momentum 0.1) to settle.
    pub min_steps_per_turn: usize,
    /// Threshold rule.
    pub threshold: Threshold,
    /// Maximum number of turns.
    pub max_turns: usize,
    /// Classifiers per turn; the episode confidence averages their p(expert) (paper: 1; the
    /// positive-unlabelled follow-up: 3).
    pub ensemble: usize,
    /// Random seed of everything (initialisation, sampling).
    pub seed: u64,
    /// Arithmetic of the classifier's matrix products (bf16 operands on AMX, f32 sums; results
    /// written before it existed were f32).
    #[serde(default)]
    pub precision: Precision,
}

impl FilterConfig {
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
            min_steps_per_turn: 200,
            threshold: Threshold::Fixed {
                theta: match task {
                    Task::Push => 0.96,
                    Task::Lift => 0.95,
                },
            },
            max_turns: 5,
            ensemble: 1,
            seed: 0,
            precision: Precision::Bf16,
        }
    }
}

fn default_low_confidence_fraction() -> f64 {
    0.3
}
