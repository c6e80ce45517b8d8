//! The deployable policy: standardise the observation, run a BatchNorm-free MLP, output torques.
//!
//! A policy is what `sift train-bc` writes and `sift act` runs: the network with every BatchNorm
//! folded into its Linear layers ([`Mlp::fold_batchnorm`]) plus the observation layout and the
//! standardisation, so that any runtime can reproduce it with matrix products, ReLU and tanh.

use serde::{Deserialize, Serialize};

use crate::dataset::Layout;
use crate::dataset::layout::{ACTION_DIM, LayoutKind, MAX_TORQUE_NM, Task};
use crate::error::{Result, SiftError};
use crate::nn::{Mlp, Mode};

/// Version of `policy.json`.
pub const POLICY_VERSION: u32 = 1;

/// Everything of a policy except its weights: what `policy.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// Format version ([`POLICY_VERSION`]).
    pub version: u32,
    /// Task the policy was trained on.
    pub task: Task,
    /// Observation layout of the training data (and of the observations `act` expects).
    pub layout: LayoutKind,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width (9 joint torques).
    pub action_dim: usize,
    /// The network's output bound (N m): actions are `action_scale * tanh(.)`.
    pub action_scale: f32,
    /// Whether observations are clipped to the observation-space bounds before standardising
    /// (as the official loader clips the training data).
    pub clip_obs: bool,
    /// Per-dimension mean subtracted from the observation.
    pub obs_mean: Vec<f32>,
    /// Per-dimension divisor (1 where the training data had no variance).
    pub obs_std: Vec<f32>,
    /// Where the policy came from and how it was trained (free-form, stable field order).
    pub provenance: serde_json::Value,
}

/// A trained policy ready to act.
#[derive(Debug, Clone)]
pub struct Policy {
    meta: PolicyMeta,
    net: Mlp,
    low: Vec<f32>,
    high: Vec<f32>,
    scratch: Vec<f32>,
}

impl Policy {
    /// Checks that `meta` and `net` fit together and builds the policy.
    pub fn new(meta: PolicyMeta, net: Mlp) -> Result<Self> {
        let bad = |m: String| SiftError::InvalidArgument(format!("policy: {m}"));
        if meta.version != POLICY_VERSION {
            return Err(bad(format!(
                "version {}, expected {POLICY_VERSION}",
                meta.version
            )));
        }
        let layout = Layout::new(meta.task, meta.layout);
        if meta.obs_dim != layout.obs_dim() {
            return Err(bad(format!(
                "obs_dim {} does not match the {} layout ({})",
                meta.obs_dim,
                layout.name(),
                layout.obs_dim()
            )));
        }
        if net.input_dim() != meta.obs_dim || net.output_dim() != meta.action_dim {
            return Err(bad(format!(
                "network maps {} -> {}, expected {} -> {}",
                net.input_dim(),
                net.output_dim(),
                meta.obs_dim,
                meta.action_dim
            )));
        }
        if meta.obs_mean.len() != meta.obs_dim || meta.obs_std.len() != meta.obs_dim {
            return Err(bad(format!(
                "obs_mean has {} values and obs_std {}, expected {}",
                meta.obs_mean.len(),
                meta.obs_std.len(),
                meta.obs_dim
            )));
        }
        if let Some(i) = meta
            .obs_std
            .iter()
            .position(|s| !s.is_finite() || *s <= 0.0)
        {
            return Err(bad(format!(
                "obs_std[{i}] = {} is not a positive number",
                meta.obs_std[i]
            )));
        }
        if let Some(i) = meta.obs_mean.iter().position(|m| !m.is_finite()) {
            return Err(bad(format!("obs_mean[{i}] is not finite")));
        }
        let (low, high) = layout.obs_bounds();
        Ok(Policy {
            meta,
            net,
            low,
            high,
            scratch: Vec::new(),
        })
    }

    /// What `policy.json` holds.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }

    /// The (folded) network.
    pub fn net(&self) -> &Mlp {
        &self.net
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.meta.obs_dim
    }

    /// Writes the actions for `obs` (rows of `obs_dim`) into `actions` (rows of 9).
    /// A non-finite observation value is an error naming its row and column; nothing is
    /// written then.
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) -> Result<()> {
        let d = self.meta.obs_dim;
        let rows = obs.len() / d.max(1);
        if obs.len() != rows * d || actions.len() != rows * self.meta.action_dim {
            return Err(SiftError::InvalidArgument(format!(
                "policy: {} observation values and {} action slots for obs_dim {d}",
                obs.len(),
                actions.len()
            )));
        }
        if let Some((row, col, value)) = crate::dataset::first_non_finite(obs, d) {
            return Err(SiftError::InvalidArgument(format!(
                "policy: observation row {row}, column {col} is {value}"
            )));
        }
        if rows == 0 {
            return Ok(());
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(obs);
        for row in self.scratch.chunks_exact_mut(d) {
            standardise_row(row, &self.meta, &self.low, &self.high);
        }
        let out = self.net.forward(&self.scratch, rows, Mode::Eval);
        actions.copy_from_slice(out);
        Ok(())
    }
}

/// Clips (when the policy asks for it) and standardises one observation in place.
pub(crate) fn standardise_row(row: &mut [f32], meta: &PolicyMeta, low: &[f32], high: &[f32]) {
    for (i, v) in row.iter_mut().enumerate() {
        let x = if meta.clip_obs {
            v.clamp(low[i], high[i])
        } else {
            *v
        };
        *v = (x - meta.obs_mean[i]) / meta.obs_std[i];
    }
}

/// The training network's architecture for an observation width: the paper's
/// obs -> 512-512-256-128 -> 9 with BatchNorm + ReLU and `0.397 tanh`.
pub fn bc_spec(obs_dim: usize, hidden: &[usize]) -> crate::nn::MlpSpec {
    crate::nn::MlpSpec::mlp(obs_dim, hidden, ACTION_DIM, Some(MAX_TORQUE_NM))
}
