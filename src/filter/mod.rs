//! The expert filter (TRIFINGER.md section 7): seed positives, synthetic negatives, a
//! state-action classifier, per-episode confidence = mean p(expert) (or, as a variant, its
//! minimum or 10th percentile), a threshold, repeated until the selection settles.
//!
//! The paper's and the winners' recipe with a fixed or adaptive threshold, and Sift's
//! (`workspace::Recipe::Sift`: the episode's min p, real negatives, a growth cap). The run
//! is pure, seeded and cancellable, and reports progress through a callback.

pub mod config;
pub mod run;

pub use config::{
    EpochSize, FilterConfig, NegativeKind, NegativeMix, SeedRule, Statistic, Threshold,
};
pub use run::{
    EpisodeScore, FilterOutcome, FilterResult, Progress, SelectionEntry, TurnSummary,
    adaptive_threshold, run, top_fraction,
};
