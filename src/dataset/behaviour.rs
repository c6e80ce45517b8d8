//! Per-episode behaviour descriptors: how a policy moves, independent of what it achieved.
//!
//! One policy's episodes look alike in how they act (torque levels, their spread, how sharply
//! they change, how fast the joints turn), while a mixed dataset's other policies differ from
//! it and from each other. A checkpoint that succeeds as often as the expert is invisible to
//! the return, but its episodes sit apart from the expert's in this space; the review queue's
//! atypical asks ([`crate::selection::atypicality`]) look for them there.

use rayon::prelude::*;

use super::Dataset;
use super::layout::FieldName;

/// Statistics per action dimension in a descriptor: mean |a|, the standard deviation of a and
/// mean |a(t) - a(t - 1)|.
const PER_ACTION_DIM: usize = 3;

/// Each episode's behaviour descriptor, in episode order (computed in parallel): for every
/// action dimension its mean absolute value, its standard deviation and its mean absolute
/// step-to-step change; on TriFinger layouts then every joint's mean absolute velocity (rad/s).
/// All descriptors have the same length. Unscaled: [`crate::selection::atypicality`]
/// standardises each entry over the episodes it compares.
pub fn behaviour_descriptors(ds: &Dataset) -> Vec<Vec<f64>> {
    let action_dim = ds.action_dim();
    let joint_velocity = ds
        .layout()
        .is_trifinger()
        .then(|| ds.layout().range(FieldName::JointVelocity));
    ds.episodes()
        .par_iter()
        .map(|ep| {
            let n = ep.len.max(1) as f64;
            let mut sum = vec![0.0f64; action_dim];
            let mut sum_abs = vec![0.0f64; action_dim];
            let mut sum_sq = vec![0.0f64; action_dim];
            let mut sum_change = vec![0.0f64; action_dim];
            let mut speed = vec![0.0f64; joint_velocity.as_ref().map_or(0, |r| r.len())];
            let mut previous: Option<&[f32]> = None;
            for row in ep.rows() {
                let action = ds.action_row(row);
                for (d, &a) in action.iter().enumerate() {
                    let a = f64::from(a);
                    sum[d] += a;
                    sum_abs[d] += a.abs();
                    sum_sq[d] += a * a;
                    if let Some(p) = previous {
                        sum_change[d] += (a - f64::from(p[d])).abs();
                    }
                }
                previous = Some(action);
                if let Some(range) = &joint_velocity {
                    for (s, &v) in speed.iter_mut().zip(&ds.obs_row(row)[range.clone()]) {
                        *s += f64::from(v).abs();
                    }
                }
            }
            let changes = (ep.len.saturating_sub(1)).max(1) as f64;
            let mut descriptor = Vec::with_capacity(PER_ACTION_DIM * action_dim + speed.len());
            descriptor.extend(sum_abs.iter().map(|s| s / n));
            descriptor.extend(sum.iter().zip(&sum_sq).map(|(s, sq)| {
                let mean = s / n;
                (sq / n - mean * mean).max(0.0).sqrt()
            }));
            descriptor.extend(sum_change.iter().map(|s| s / changes));
            descriptor.extend(speed.iter().map(|s| s / n));
            descriptor
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    #[test]
    fn descriptors_have_one_row_per_episode_and_the_documented_entries() {
        let ds = synthetic_push(4, 20);
        let d = behaviour_descriptors(&ds);
        assert_eq!(d.len(), 4);
        let width =
            PER_ACTION_DIM * ds.action_dim() + ds.layout().range(FieldName::JointVelocity).len();
        assert!(d.iter().all(|row| row.len() == width));
        assert!(d.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
        // Golden: the first episode's first action dimension, from the rows directly.
        let ep = ds.episodes()[0];
        let a: Vec<f64> = ep.rows().map(|r| f64::from(ds.action_row(r)[0])).collect();
        let mean_abs = a.iter().map(|v| v.abs()).sum::<f64>() / a.len() as f64;
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let sd = (a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        let change = a.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (a.len() - 1) as f64;
        let dim = ds.action_dim();
        assert!((d[0][0] - mean_abs).abs() < 1e-9);
        assert!((d[0][dim] - sd).abs() < 1e-9);
        assert!((d[0][2 * dim] - change).abs() < 1e-9);
    }
}
