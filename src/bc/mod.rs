//! Behavioural cloning: the paper's BC network trained in two phases (augmented pretraining,
//! raw fine-tuning) and the deployable [`Policy`] it produces.
//!
//! Files (the policy directory) are read and written by `formats::policy`; this module only
//! computes.

pub mod policy;
pub mod record;
pub mod train;

pub use policy::{POLICY_VERSION, Policy, PolicyMeta, bc_spec};
pub use record::{Provenance, SplitRecord, TrainingRecord};
pub use train::{
    BcConfig, BcOutcome, BcProgress, CurvePoint, Phase, PhaseConfig, PhaseLength, Split,
    split_episodes, train,
};

#[cfg(test)]
pub(crate) mod tests;
