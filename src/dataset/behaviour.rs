//! Per-episode behaviour descriptors: how a policy moves, independent of what it achieved.
//!
//! One policy's episodes look alike in how they act (torque levels, their spread, how sharply
//! they change, how fast the joints turn), while a mixed dataset's other policies differ from
//! it and from each other. A checkpoint that succeeds as often as the expert is invisible to
//! the return, but its episodes sit apart from the expert's in this space. The push filter's
//! fused rank counts how typical an episode is of the rank's top half
//! ([`crate::filter::fusion::with_typicality`]); the review queue's atypical asks
//! ([`crate::selection::atypicality`]) look for the odd ones inside the selection.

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

/// How many nearest episodes [`neighbour_distances`] averages the distance to by default.
pub const NEIGHBOURS: usize = 3;

/// How unlike the episodes of `among` each episode behaves: the mean Euclidean distance from
/// its descriptor ([`behaviour_descriptors`]) to those of its `k` nearest other episodes of
/// `among` (fewer where `among` holds fewer), every entry standardised over all episodes (an
/// entry that does not vary is left out). Every episode gets one, inside `among` or not; NaN
/// everywhere when `among` holds fewer than two episodes or `k` is 0. `descriptors` are one
/// per episode, all of one length; rows are compared in parallel.
pub fn neighbour_distances(descriptors: &[Vec<f64>], among: &[bool], k: usize) -> Vec<f64> {
    let n = descriptors.len();
    let width = descriptors.first().map_or(0, Vec::len);
    let members: Vec<usize> = (0..n)
        .filter(|&e| among.get(e).copied().unwrap_or(false))
        .collect();
    if members.len() < 2 || k == 0 {
        return vec![f64::NAN; n];
    }
    let scale: Vec<Option<(f64, f64)>> = (0..width)
        .map(|j| {
            let mean = descriptors.iter().map(|d| d[j]).sum::<f64>() / n as f64;
            let var = descriptors
                .iter()
                .map(|d| (d[j] - mean).powi(2))
                .sum::<f64>()
                / n as f64;
            // A constant entry's variance is rounding noise, not spread: left out.
            let sd = var.sqrt();
            (sd.is_finite() && sd > 1e-9 * mean.abs()).then_some((mean, sd))
        })
        .collect();
    let z: Vec<Vec<f64>> = descriptors
        .iter()
        .map(|d| {
            scale
                .iter()
                .zip(d)
                .filter_map(|(s, &v)| s.map(|(mean, sd)| (v - mean) / sd))
                .collect()
        })
        .collect();
    (0..n)
        .into_par_iter()
        .map(|e| {
            let mut distances: Vec<f64> = members
                .iter()
                .filter(|&&m| m != e)
                .map(|&m| {
                    z[e].iter()
                        .zip(&z[m])
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect();
            distances.sort_by(f64::total_cmp);
            let k = k.min(distances.len());
            distances[..k].iter().sum::<f64>() / k as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    #[test]
    fn every_episode_gets_its_distance_to_the_nearest_members() {
        // Three alike, one apart, one outside `among` next to the three.
        let d = vec![
            vec![0.0, 0.0],
            vec![0.1, 0.0],
            vec![0.0, 0.1],
            vec![3.0, 3.0],
            vec![0.05, 0.05],
        ];
        let among = [true, true, true, true, false];
        let out = neighbour_distances(&d, &among, 2);
        assert!(out.iter().all(|v| v.is_finite() && *v >= 0.0), "{out:?}");
        // The odd member is far from the others, the outsider close to the three.
        assert!(out[3] > 3.0 * out[0].max(out[1]).max(out[2]), "{out:?}");
        assert!(out[4] < out[3], "{out:?}");
        // Golden, by hand: the entries' sds over all five, then the two nearest of the
        // outsider (episodes 0 and 1 or 2, all at the same standardised distance).
        let sd = |j: usize| {
            let mean = d.iter().map(|r| r[j]).sum::<f64>() / 5.0;
            (d.iter().map(|r| (r[j] - mean).powi(2)).sum::<f64>() / 5.0).sqrt()
        };
        let (s0, s1) = (sd(0), sd(1));
        let dist = |a: &[f64], b: &[f64]| {
            (((a[0] - b[0]) / s0).powi(2) + ((a[1] - b[1]) / s1).powi(2)).sqrt()
        };
        let mut to_members: Vec<f64> = (0..4).map(|m| dist(&d[4], &d[m])).collect();
        to_members.sort_by(f64::total_cmp);
        assert!((out[4] - (to_members[0] + to_members[1]) / 2.0).abs() < 1e-12);
        // Fewer than two members, or no neighbours asked: nothing to compare with.
        assert!(
            neighbour_distances(&d, &[true, false, false, false, false], 2)
                .iter()
                .all(|v| v.is_nan())
        );
        assert!(
            neighbour_distances(&d, &among, 0)
                .iter()
                .all(|v| v.is_nan())
        );
    }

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
