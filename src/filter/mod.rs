//! The expert filter (TRIFINGER.md section 7): seed positives, synthetic negatives, a
//! state-action classifier, per-episode confidence = mean p(expert) (or, as a variant, its
//! minimum or 10th percentile), a threshold, repeated until the selection settles.
//!
//! The paper's and the winners' recipe with a fixed or adaptive threshold, Sift's
//! (`workspace::Recipe::Sift`: the episode's min p, real negatives, a growth cap), and the
//! default (`workspace::Recipe::Robust`: Sift's loop, then the rank of the return fused with
//! the classifier's, [`fusion`], cut at the expert share [`share`] measures; where that check's
//! classifiers separate well, the rank leans on the classifier and the share is measured again
//! on it, [`TrustedClassifier`]). Every
//! run reports per-episode uncertainty and label-free diagnostics. An analyst's review labels
//! ([`ReviewLabels`]) are positives and negatives in every turn, select themselves, and set
//! the fusion's threshold. The run is pure, seeded and cancellable, and reports progress
//! through a callback.

pub mod config;
pub mod fusion;
pub mod run;
pub mod share;

pub use config::{
    EpochSize, FilterConfig, NegativeKind, NegativeMix, SeedRule, Statistic, Threshold,
    TrustedClassifier,
};
pub use run::{
    Diagnostics, EpisodeScore, FilterOutcome, FilterResult, Progress, ReviewLabels, ReviewRecord,
    SelectionEntry, TurnSummary, adaptive_threshold, run, run_reviewed, top_fraction,
    view_disagreement,
};
