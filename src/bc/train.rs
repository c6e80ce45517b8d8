//! Two-phase behavioural cloning (the paper's recipe): pretrain on the selected episodes and
//! their two rotated copies, then fine-tune on the raw selected episodes with a fresh optimiser.
//!
//! Rotated copies are never materialised: each mini-batch draws (row, rotation) pairs from a
//! seeded permutation and rotates the rows into the batch buffer, so memory stays at the source
//! plus one batch. Validation uses whole held-out episodes (raw), so its loss says how well the
//! policy imitates episodes it has not seen.

use std::sync::atomic::{AtomicBool, Ordering};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::policy::{POLICY_VERSION, Policy, PolicyMeta, bc_spec, standardise_row};
use crate::dataset::Dataset;
use crate::dataset::layout::{ACTION_DIM, MAX_TORQUE_NM};
use crate::error::{Result, SiftError};
use crate::nn::{Adam, AdamConfig, Mlp, Mode, Precision, loss};
use crate::symmetry::{Rotation, Symmetry};

/// How long a phase trains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseLength {
    /// A number of optimiser steps.
    Steps(usize),
    /// Passes over the phase's training samples (the augmented phase has three per row).
    Epochs(f64),
}

impl PhaseLength {
    /// Optimiser steps for `samples` training samples in batches of `batch`.
    pub fn steps(self, samples: usize, batch: usize) -> usize {
        match self {
            PhaseLength::Steps(n) => n,
            PhaseLength::Epochs(e) => (e * samples as f64 / batch.max(1) as f64).ceil() as usize,
        }
    }
}

/// One training phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhaseConfig {
    /// Its length.
    pub length: PhaseLength,
    /// Adam's learning rate.
    pub lr: f32,
}

/// Everything that decides a BC run. Defaults are the paper's (section 8 of TRIFINGER.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcConfig {
    /// Hidden widths (512-512-256-128).
    pub hidden: Vec<usize>,
    /// Mini-batch size (1024).
    pub batch: usize,
    /// Pretrain on raw + the -120 and -240 degree copies before fine-tuning on raw.
    pub augment: bool,
    /// Phase 1: augmented pretraining (paper: 5e5 steps, lr 1e-3). Without `augment` this is
    /// the only phase and trains on the raw episodes.
    pub pretrain: PhaseConfig,
    /// Phase 2: fine-tuning on the raw episodes with a fresh Adam (paper: 2e5 steps, lr 2e-4).
    pub finetune: PhaseConfig,
    /// Adam's L2 weight decay (the paper names none: 0).
    pub weight_decay: f32,
    /// Fraction of the selected episodes held out for validation (at least one when there are
    /// two or more and the fraction is positive).
    pub val_fraction: f64,
    /// Steps between validation points.
    pub eval_every: usize,
    /// Steps between checkpoints (0: none besides the end of phase 1).
    pub checkpoint_every: usize,
    /// Seed of the initialisation, the split and the sampling.
    pub seed: u64,
    /// Arithmetic of the network's matrix products during training (bf16 operands on AMX, f32
    /// sums); the saved policy always runs in f32.
    #[serde(default)]
    pub precision: Precision,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            hidden: vec![512, 512, 256, 128],
            batch: 1024,
            augment: true,
            pretrain: PhaseConfig {
                length: PhaseLength::Steps(500_000),
                lr: 1e-3,
            },
            finetune: PhaseConfig {
                length: PhaseLength::Steps(200_000),
                lr: 2e-4,
            },
            weight_decay: 0.0,
            val_fraction: 0.1,
            eval_every: 500,
            checkpoint_every: 0,
            seed: 0,
            precision: Precision::Bf16,
        }
    }
}

/// Which phase a step belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Raw + rotated copies.
    Augmented,
    /// Raw episodes only.
    Raw,
}

impl Phase {
    /// Name in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Augmented => "augmented",
            Phase::Raw => "raw",
        }
    }
}

/// One point of the loss curves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Phase of the point.
    pub phase: Phase,
    /// Optimiser steps so far, over all phases.
    pub step: usize,
    /// Mean training loss (MSE) since the previous point.
    pub train_loss: f64,
    /// MSE on the held-out episodes, in evaluation mode (absent without a validation split).
    pub val_loss: Option<f64>,
}

/// What a running BC training reports.
#[derive(Debug)]
pub enum BcProgress<'a> {
    /// A phase starts.
    Phase {
        /// Which.
        phase: Phase,
        /// Its optimiser steps.
        steps: usize,
        /// Training samples it draws from (rows x copies).
        samples: usize,
    },
    /// An optimiser step finished (`step` counts within the phase, from 1).
    Step {
        /// Phase.
        phase: Phase,
        /// Step within the phase.
        step: usize,
        /// Its mini-batch loss.
        loss: f64,
    },
    /// A validation point.
    Curve(CurvePoint),
    /// A checkpoint of the current network, as a deployable policy.
    Checkpoint {
        /// Phase.
        phase: Phase,
        /// Steps so far over all phases.
        step: usize,
        /// The policy.
        policy: &'a Policy,
    },
}

/// The episode split of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Episodes trained on (dataset indices, ascending).
    pub train: Vec<usize>,
    /// Held-out episodes (dataset indices, ascending).
    pub val: Vec<usize>,
}

/// What a BC run produces.
#[derive(Debug, Clone)]
pub struct BcOutcome {
    /// The final policy (after fine-tuning).
    pub policy: Policy,
    /// The policy at the end of augmented pretraining, when there was one.
    pub pretrained: Option<Policy>,
    /// The final training network (with BatchNorm), for comparisons with the folded policy.
    pub net: Mlp,
    /// Loss curves.
    pub curve: Vec<CurvePoint>,
    /// Episode split.
    pub split: Split,
    /// Per-dimension indices whose standard deviation was zero (divided by 1 instead).
    pub constant_dims: Vec<usize>,
}

/// Smallest standard deviation that is divided by; below it (a constant dimension such as the
/// push goal height or the simulated robot id) the dimension is only centred.
pub const MIN_STD: f64 = 1e-6;

/// Splits `episodes` into training and validation episodes with a seeded shuffle.
pub fn split_episodes(episodes: &[usize], val_fraction: f64, seed: u64) -> Split {
    let mut shuffled = episodes.to_vec();
    shuffled.sort_unstable();
    shuffled.dedup();
    let n = shuffled.len();
    let mut n_val = (val_fraction.clamp(0.0, 1.0) * n as f64).round() as usize;
    if val_fraction > 0.0 && n >= 2 {
        n_val = n_val.clamp(1, n - 1);
    } else {
        n_val = 0;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ SPLIT_SALT);
    shuffled.shuffle(&mut rng);
    let mut val = shuffled[..n_val].to_vec();
    let mut train = shuffled[n_val..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    Split { train, val }
}

/// A fixed salt so that the split's stream differs from the initialisation's.
const SPLIT_SALT: u64 = 0x5eed_0f5b_1175_0000;

/// Per-dimension mean and standard deviation of the rows and their rotated copies, in f64 over
/// fixed blocks summed in order (the same bits whatever the thread count).
fn obs_moments(ds: &Dataset, rows: &[u32], copies: &[Rotation]) -> (Vec<f64>, Vec<f64>) {
    const BLOCK: usize = 4096;
    let d = ds.obs_dim();
    let sym = Symmetry::new(ds.layout());
    let partial: Vec<(Vec<f64>, Vec<f64>)> = rows
        .par_chunks(BLOCK)
        .map(|block| {
            let mut sum = vec![0.0f64; d];
            let mut sq = vec![0.0f64; d];
            let mut buf = vec![0.0f32; d];
            for &r in block {
                let src = ds.obs_row(r as usize);
                for &rot in copies {
                    sym.apply_obs(rot, src, &mut buf);
                    for ((s, q), &v) in sum.iter_mut().zip(&mut sq).zip(&buf) {
                        let v = f64::from(v);
                        *s += v;
                        *q += v * v;
                    }
                }
            }
            (sum, sq)
        })
        .collect();
    let mut sum = vec![0.0f64; d];
    let mut sq = vec![0.0f64; d];
    for (s, q) in &partial {
        for i in 0..d {
            sum[i] += s[i];
            sq[i] += q[i];
        }
    }
    let n = (rows.len() * copies.len()).max(1) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(q, m)| (q / n - m * m).max(0.0).sqrt())
        .collect();
    (mean, std)
}

/// Rows of the given episodes, in episode order.
fn rows_of(ds: &Dataset, episodes: &[usize]) -> Vec<u32> {
    episodes
        .iter()
        .flat_map(|&e| ds.episodes()[e].rows().map(|r| r as u32))
        .collect()
}

/// Everything one run shares between its phases.
struct Trainer<'a> {
    ds: &'a Dataset,
    sym: Symmetry,
    meta: PolicyMeta,
    low: Vec<f32>,
    high: Vec<f32>,
    net: Mlp,
    batch_obs: Vec<f32>,
    batch_act: Vec<f32>,
    grad: Vec<f32>,
}

impl Trainer<'_> {
    /// Writes sample `s` (row `rows[s % n]`, rotation `s / n`) into batch slot `j`.
    fn fill(&mut self, j: usize, rows: &[u32], copies: &[Rotation], s: usize) {
        let d = self.ds.obs_dim();
        let n = rows.len();
        let row = rows[s % n] as usize;
        let rot = copies[s / n];
        let obs = &mut self.batch_obs[j * d..(j + 1) * d];
        self.sym.apply_obs(rot, self.ds.obs_row(row), obs);
        standardise_row(obs, &self.meta, &self.low, &self.high);
        self.sym.apply_action(
            rot,
            self.ds.action_row(row),
            &mut self.batch_act[j * ACTION_DIM..(j + 1) * ACTION_DIM],
        );
    }

    /// Mean MSE over the raw `rows` in evaluation mode.
    fn validate(&mut self, rows: &[u32], batch: usize) -> Option<f64> {
        if rows.is_empty() {
            return None;
        }
        let mut total = 0.0f64;
        for chunk in rows.chunks(batch) {
            for (j, &r) in chunk.iter().enumerate() {
                self.fill(j, std::slice::from_ref(&r), &[Rotation::IDENTITY], 0);
            }
            let b = chunk.len();
            let d = self.ds.obs_dim();
            let out = self.net.forward(&self.batch_obs[..b * d], b, Mode::Eval);
            let l = loss::mse(
                out,
                &self.batch_act[..b * ACTION_DIM],
                &mut self.grad[..b * ACTION_DIM],
            );
            total += f64::from(l) * b as f64;
        }
        Some(total / rows.len() as f64)
    }

    fn policy(&self) -> Result<Policy> {
        Policy::new(self.meta.clone(), self.net.fold_batchnorm())
    }
}

/// Trains a BC policy on `episodes` of `ds` (dataset indices). `cancel` is polled every step.
/// The work runs on a thread of rayon's pool (see [`crate::nn::on_worker_thread`]).
pub fn train(
    ds: &Dataset,
    episodes: &[usize],
    config: &BcConfig,
    provenance: serde_json::Value,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(BcProgress<'_>) + Send),
) -> Result<BcOutcome> {
    if !ds.layout().is_trifinger() {
        // The policy file and `sift act` speak the TriFinger observation and torques.
        return Err(SiftError::InvalidArgument(
            "BC training is for TriFinger data; train on data of other robots with LeRobot \
             (export it with --format lerobot)"
                .into(),
        ));
    }
    crate::nn::on_worker_thread(|| {
        train_on_pool(ds, episodes, config, provenance, cancel, progress)
    })
}

fn train_on_pool(
    ds: &Dataset,
    episodes: &[usize],
    config: &BcConfig,
    provenance: serde_json::Value,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(BcProgress<'_>) + Send),
) -> Result<BcOutcome> {
    crate::nn::flush_denormals();
    if let Some(&e) = episodes.iter().find(|&&e| e >= ds.n_episodes()) {
        return Err(SiftError::InvalidArgument(format!(
            "episode {e} is past the dataset's {} episodes",
            ds.n_episodes()
        )));
    }
    let split = split_episodes(episodes, config.val_fraction, config.seed);
    if split.train.is_empty() {
        return Err(SiftError::InvalidArgument(
            "no episodes to train on (the selection is empty)".into(),
        ));
    }
    let train_rows = rows_of(ds, &split.train);
    let val_rows = rows_of(ds, &split.val);
    if train_rows.len() < 2 {
        return Err(SiftError::InvalidArgument(format!(
            "{} training transition(s); BatchNorm needs at least 2",
            train_rows.len()
        )));
    }
    let raw: &[Rotation] = &[Rotation::IDENTITY];
    let all: &[Rotation] = &Rotation::ALL;
    let stats_copies = if config.augment { all } else { raw };
    let (mean, std) = obs_moments(ds, &train_rows, stats_copies);
    let constant_dims: Vec<usize> = (0..std.len()).filter(|&i| std[i] < MIN_STD).collect();
    let meta = PolicyMeta {
        version: POLICY_VERSION,
        task: ds.layout().task,
        layout: ds.layout().kind,
        obs_dim: ds.obs_dim(),
        action_dim: ACTION_DIM,
        action_scale: MAX_TORQUE_NM,
        clip_obs: true,
        obs_mean: mean.iter().map(|&m| m as f32).collect(),
        obs_std: std
            .iter()
            .map(|&s| if s < MIN_STD { 1.0 } else { s as f32 })
            .collect(),
        provenance,
    };
    let (low, high) = ds.layout().obs_bounds();
    let batch = config.batch.max(2);
    let spec = bc_spec(ds.obs_dim(), &config.hidden);
    let mut t = Trainer {
        ds,
        sym: Symmetry::new(ds.layout()),
        meta,
        low,
        high,
        net: {
            let mut net = Mlp::new(&spec, config.seed).without_input_grad();
            net.set_precision(config.precision);
            net
        },
        batch_obs: vec![0.0; batch * ds.obs_dim()],
        batch_act: vec![0.0; batch * ACTION_DIM],
        grad: vec![0.0; batch * ACTION_DIM],
    };
    let mut phases = Vec::new();
    if config.augment {
        phases.push((Phase::Augmented, config.pretrain, all));
        phases.push((Phase::Raw, config.finetune, raw));
    } else {
        phases.push((Phase::Raw, config.pretrain, raw));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed.wrapping_add(0x9e37_79b9_7f4a_7c15));
    let mut curve = Vec::new();
    let mut pretrained = None;
    let mut global_step = 0usize;
    for (phase, phase_config, copies) in phases {
        let samples = train_rows.len() * copies.len();
        let b = batch.min(samples);
        let steps = phase_config.length.steps(samples, b);
        progress(BcProgress::Phase {
            phase,
            steps,
            samples,
        });
        let mut adam = Adam::new(
            AdamConfig::new(phase_config.lr, config.weight_decay),
            &mut t.net,
        );
        let mut order: Vec<u32> = (0..samples as u32).collect();
        order.shuffle(&mut rng);
        let mut pos = 0usize;
        let mut loss_sum = 0.0f64;
        let mut loss_n = 0usize;
        for step in 1..=steps {
            if cancel.load(Ordering::Relaxed) {
                return Err(SiftError::Cancelled);
            }
            if pos + b > order.len() {
                order.shuffle(&mut rng);
                pos = 0;
            }
            for j in 0..b {
                let s = order[pos + j] as usize;
                t.fill(j, &train_rows, copies, s);
            }
            pos += b;
            let d = ds.obs_dim();
            let (net, obs, act, grad) = (&mut t.net, &t.batch_obs, &t.batch_act, &mut t.grad);
            let l = crate::nn::step_with_helpers(
                || {
                    let out = net.forward(&obs[..b * d], b, Mode::Train);
                    let l = loss::mse(out, &act[..b * ACTION_DIM], &mut grad[..b * ACTION_DIM]);
                    if l.is_finite() {
                        net.backward(&grad[..b * ACTION_DIM]);
                        adam.step(net);
                    }
                    l
                },
                || {},
            );
            if !l.is_finite() {
                return Err(SiftError::InvalidArgument(format!(
                    "BC training diverged: loss {l} at {} step {step}",
                    phase.name()
                )));
            }
            global_step += 1;
            loss_sum += f64::from(l);
            loss_n += 1;
            progress(BcProgress::Step {
                phase,
                step,
                loss: f64::from(l),
            });
            let last = step == steps;
            if last || (config.eval_every > 0 && step % config.eval_every == 0) {
                let point = CurvePoint {
                    phase,
                    step: global_step,
                    train_loss: loss_sum / loss_n.max(1) as f64,
                    val_loss: t.validate(&val_rows, batch),
                };
                loss_sum = 0.0;
                loss_n = 0;
                curve.push(point);
                progress(BcProgress::Curve(point));
            }
            if config.checkpoint_every > 0 && step % config.checkpoint_every == 0 && !last {
                let policy = t.policy()?;
                progress(BcProgress::Checkpoint {
                    phase,
                    step: global_step,
                    policy: &policy,
                });
            }
        }
        if phase == Phase::Augmented {
            let policy = t.policy()?;
            progress(BcProgress::Checkpoint {
                phase,
                step: global_step,
                policy: &policy,
            });
            pretrained = Some(policy);
        }
    }
    let policy = t.policy()?;
    Ok(BcOutcome {
        policy,
        pretrained,
        net: t.net,
        curve,
        split,
        constant_dims,
    })
}
