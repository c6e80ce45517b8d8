//! BC on a dataset whose actions are a known, rotation-equivariant function of the state.

use std::sync::atomic::AtomicBool;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::dataset::layout::{ACTION_DIM, FieldName};
use crate::dataset::{Dataset, Episode, Layout, LayoutKind, Origin, Task};
use crate::error::SiftError;
use crate::nn::Mode;

/// Push/v1 episodes with random joint positions and the action
/// `a[f, j] = 0.3 tanh(2 q[f, j] + 0.5 q[f, (j + 1) % 3])`: the same function for every finger,
/// so the rotated copies obey it too (the symmetry permutes fingers in both).
pub(crate) fn teacher_dataset(n_episodes: usize, len: usize, seed: u64) -> Dataset {
    let layout = Layout::new(Task::Push, LayoutKind::V1);
    let d = layout.obs_dim();
    let n = n_episodes * len;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let jp = layout.range(FieldName::JointPosition);
    let dg = layout.range(FieldName::DesiredGoal);
    let (low, high) = layout.obs_bounds();
    let mut obs = vec![0.0f32; n * d];
    let mut actions = vec![0.0f32; n * ACTION_DIM];
    for r in 0..n {
        let row = &mut obs[r * d..(r + 1) * d];
        for (i, v) in row.iter_mut().enumerate() {
            // Small values elsewhere, within bounds; the goal height stays constant.
            *v = (rng.random_range(-0.05f32..0.05)).clamp(low[i], high[i]);
        }
        for i in jp.clone() {
            row[i] = rng.random_range(low[i]..high[i]);
        }
        row[dg.start + 2] = 0.0325;
        for f in 0..3 {
            for j in 0..3 {
                let q = row[jp.start + 3 * f + j];
                let q_next = row[jp.start + 3 * f + (j + 1) % 3];
                actions[r * ACTION_DIM + 3 * f + j] = 0.3 * (2.0 * q + 0.5 * q_next).tanh();
            }
        }
    }
    let mut timeouts = vec![false; n];
    for e in 0..n_episodes {
        timeouts[e * len + len - 1] = true;
    }
    let episodes = (0..n_episodes)
        .map(|e| Episode {
            start: e * len,
            len,
        })
        .collect();
    Dataset::new(
        layout,
        obs,
        actions,
        vec![0.0; n],
        timeouts,
        episodes,
        Origin::generated(),
    )
    .unwrap()
}

pub(crate) fn small_config(steps: usize, augment: bool) -> BcConfig {
    BcConfig {
        hidden: vec![64, 64],
        batch: 256,
        augment,
        pretrain: PhaseConfig {
            length: PhaseLength::Steps(steps),
            lr: 3e-3,
        },
        finetune: PhaseConfig {
            length: PhaseLength::Steps(steps / 2),
            lr: 1e-3,
        },
        val_fraction: 0.2,
        eval_every: 100,
        seed: 7,
        ..BcConfig::default()
    }
}

pub(crate) fn run(ds: &Dataset, config: &BcConfig) -> BcOutcome {
    let episodes: Vec<usize> = (0..ds.n_episodes()).collect();
    train(
        ds,
        &episodes,
        config,
        serde_json::json!({"test": true}),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .unwrap()
}

/// Mean squared deviation of the validation actions from their mean (the loss of the best
/// constant policy).
fn constant_policy_loss(ds: &Dataset, episodes: &[usize]) -> f64 {
    let rows: Vec<usize> = episodes
        .iter()
        .flat_map(|&e| ds.episodes()[e].rows())
        .collect();
    let mut mean = [0.0f64; ACTION_DIM];
    for &r in &rows {
        for (m, &a) in mean.iter_mut().zip(ds.action_row(r)) {
            *m += f64::from(a) / rows.len() as f64;
        }
    }
    let mut total = 0.0;
    for &r in &rows {
        for (m, &a) in mean.iter().zip(ds.action_row(r)) {
            total += (f64::from(a) - m).powi(2);
        }
    }
    total / (rows.len() * ACTION_DIM) as f64
}

#[test]
fn bc_learns_the_teacher_below_a_tenth_of_the_constant_policy_loss() {
    let ds = teacher_dataset(20, 200, 1);
    let out = run(&ds, &small_config(800, true));
    let baseline = constant_policy_loss(&ds, &out.split.val);
    let first = out.curve.first().unwrap().val_loss.unwrap();
    let last = out.curve.last().unwrap().val_loss.unwrap();
    assert!(
        last < 0.1 * baseline,
        "validation MSE {last} vs constant policy {baseline}"
    );
    assert!(last < first, "{first} -> {last}");
    // Both phases ran and were recorded, and the pretrained policy was kept.
    assert!(out.curve.iter().any(|p| p.phase == Phase::Augmented));
    assert_eq!(out.curve.last().unwrap().phase, Phase::Raw);
    assert_eq!(out.curve.last().unwrap().step, 800 + 400);
    assert!(out.pretrained.is_some());
    // Four of twenty episodes held out, disjoint from the training ones.
    assert_eq!(out.split.val.len(), 4);
    assert!(out.split.val.iter().all(|e| !out.split.train.contains(e)));
}

#[test]
fn the_folded_policy_acts_like_the_training_network() {
    let ds = teacher_dataset(6, 100, 2);
    let mut out = run(&ds, &small_config(150, false));
    let rows = 37;
    let obs = &ds.observations()[..rows * ds.obs_dim()];
    let mut actions = vec![0.0f32; rows * ACTION_DIM];
    out.policy.act(obs, &mut actions).unwrap();
    // The training network on the same standardised input.
    let meta = out.policy.meta().clone();
    let (low, high) = ds.layout().obs_bounds();
    let mut x = obs.to_vec();
    for row in x.chunks_exact_mut(ds.obs_dim()) {
        super::policy::standardise_row(row, &meta, &low, &high);
    }
    // The policy runs in f32 whatever the training used; compare with the f32 function.
    out.net.set_precision(crate::nn::Precision::F32);
    let reference = out.net.forward(&x, rows, Mode::Eval).to_vec();
    let worst = actions
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "policy and network differ by {worst}");
    assert!(actions.iter().all(|a| a.abs() <= 0.397));
}

#[test]
fn a_constant_dimension_is_centred_not_divided_by_zero() {
    let ds = teacher_dataset(4, 50, 3);
    let out = run(&ds, &small_config(20, true));
    let goal_z = ds.layout().range(FieldName::DesiredGoal).start + 2;
    assert!(out.constant_dims.contains(&goal_z));
    assert_eq!(out.policy.meta().obs_std[goal_z], 1.0);
    assert!((out.policy.meta().obs_mean[goal_z] - 0.0325).abs() < 1e-6);
    assert!(out.policy.meta().obs_std.iter().all(|s| *s > 0.0));
}

#[test]
fn a_seeded_run_is_bit_identical_and_the_seed_matters() {
    let ds = teacher_dataset(6, 60, 4);
    let weights = |seed: u64| {
        let mut c = small_config(40, true);
        c.seed = seed;
        let out = run(&ds, &c);
        (
            crate::nn::to_safetensors(out.policy.net()).unwrap(),
            out.curve,
        )
    };
    let a = weights(1);
    assert_eq!(a, weights(1));
    assert_ne!(a.0, weights(2).0);
}

#[test]
fn bad_requests_are_errors() {
    let ds = teacher_dataset(3, 20, 5);
    let c = small_config(10, false);
    let call = |episodes: &[usize], cancel: bool| {
        train(
            &ds,
            episodes,
            &c,
            serde_json::Value::Null,
            &AtomicBool::new(cancel),
            &mut |_| {},
        )
    };
    assert!(matches!(
        call(&[], false),
        Err(SiftError::InvalidArgument(_))
    ));
    assert!(matches!(
        call(&[9], false),
        Err(SiftError::InvalidArgument(_))
    ));
    assert!(matches!(call(&[0, 1, 2], true), Err(SiftError::Cancelled)));
}

#[test]
fn non_finite_observations_are_refused_by_act() {
    let ds = teacher_dataset(3, 20, 6);
    let mut out = run(&ds, &small_config(5, false));
    let mut obs = ds.obs_row(0).to_vec();
    obs[5] = f32::NAN;
    let mut a = [0.0f32; ACTION_DIM];
    let err = out.policy.act(&obs, &mut a).unwrap_err().to_string();
    assert!(err.contains("row 0, column 5"), "{err}");
    assert!(out.policy.act(&obs[..10], &mut a).is_err());
}

#[test]
fn the_split_is_seeded_sorted_and_disjoint() {
    let eps: Vec<usize> = (10..30).collect();
    let s = split_episodes(&eps, 0.25, 3);
    assert_eq!(s, split_episodes(&eps, 0.25, 3));
    assert_ne!(s.val, split_episodes(&eps, 0.25, 4).val);
    assert_eq!(s.val.len(), 5);
    assert_eq!(s.train.len(), 15);
    assert!(s.val.windows(2).all(|w| w[0] < w[1]));
    let mut all = [s.val.clone(), s.train.clone()].concat();
    all.sort_unstable();
    assert_eq!(all, eps);
    assert!(split_episodes(&[4], 0.5, 0).val.is_empty());
    assert_eq!(split_episodes(&[4, 5], 0.01, 0).val.len(), 1);
    assert!(split_episodes(&eps, 0.0, 0).val.is_empty());
}
