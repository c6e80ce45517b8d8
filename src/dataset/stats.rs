//! Per-episode statistics: return, length, final cube-goal distance and success.

use rayon::prelude::*;
use serde::Serialize;

use super::Dataset;
use super::layout::{FieldName, Task};
use crate::trifinger::keypoints::orientation_error_rad;
use crate::trifinger::{SUCCESS_DISTANCE_M, SUCCESS_ORIENTATION_RAD, reward::distance};

/// Statistics of one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeStats {
    /// Index of the episode in its file.
    pub index: usize,
    /// First transition, in the file's numbering.
    pub start: usize,
    /// Number of transitions.
    pub len: usize,
    /// Sum of the rewards.
    #[serde(rename = "return")]
    pub return_: f64,
    /// Success at the last step: cube within 2 cm of the goal position (lift: and within 22
    /// degrees of the goal orientation, read from the keypoints).
    pub success: bool,
    /// Cube-to-goal position distance at the last step (m).
    pub final_distance_m: f64,
    /// Fraction of steps at which the cube is within 2 cm of the goal.
    pub mean_momentary_success: f64,
}

/// Cube-to-goal position distance of one observation row (m).
///
/// Lift goals are keypoints; their mean is the goal position. NaN for data without a cube and a
/// goal (a generic layout).
pub fn goal_distance_m(ds: &Dataset, row: &[f32]) -> f32 {
    let layout = ds.layout();
    if !layout.is_trifinger() {
        return f32::NAN;
    }
    let position = &row[layout.range(FieldName::ObjectPosition)];
    let goal = &row[layout.range(FieldName::DesiredGoal)];
    match layout.task {
        Task::Push => distance(position, goal),
        Task::Lift => {
            let mut centre = [0.0f32; 3];
            for point in goal.chunks_exact(3) {
                for (c, v) in centre.iter_mut().zip(point) {
                    *c += v / 8.0;
                }
            }
            distance(position, &centre)
        }
        Task::Generic => f32::NAN,
    }
}

/// Whether one observation row is a momentary success.
pub fn is_success(ds: &Dataset, row: &[f32]) -> bool {
    let layout = ds.layout();
    // NaN (no goal) is no success either.
    let distance = goal_distance_m(ds, row);
    if distance.is_nan() || distance >= SUCCESS_DISTANCE_M {
        return false;
    }
    match layout.task {
        Task::Push => true,
        Task::Lift => {
            let achieved = &row[layout.range(FieldName::ObjectKeypoints)];
            let desired = &row[layout.range(FieldName::DesiredGoal)];
            orientation_error_rad(achieved, desired) < SUCCESS_ORIENTATION_RAD
        }
        Task::Generic => false,
    }
}

/// Statistics of every episode, in episode order (computed in parallel).
pub fn episode_stats(ds: &Dataset) -> Vec<EpisodeStats> {
    let origin = ds.origin();
    ds.episodes()
        .par_iter()
        .enumerate()
        .map(|(i, ep)| {
            let return_: f64 = ds.rewards()[ep.rows()].iter().map(|&r| f64::from(r)).sum();
            let mut successes = 0usize;
            for row in ep.rows() {
                if is_success(ds, ds.obs_row(row)) {
                    successes += 1;
                }
            }
            let final_distance = goal_distance_m(ds, ds.obs_row(ep.last()));
            EpisodeStats {
                index: origin.first_episode + i,
                start: origin.first_row + ep.start,
                len: ep.len,
                return_,
                success: is_success(ds, ds.obs_row(ep.last())),
                final_distance_m: f64::from(final_distance),
                mean_momentary_success: successes as f64 / ep.len.max(1) as f64,
            }
        })
        .collect()
}

/// A histogram of values with `n_bins` equal bins over `[min, max]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram {
    /// Lower edge of the first bin.
    pub min: f64,
    /// Upper edge of the last bin.
    pub max: f64,
    /// Count per bin.
    pub counts: Vec<usize>,
}

impl Histogram {
    /// Bins `values` (the maximum falls into the last bin).
    pub fn new(values: impl Iterator<Item = f64> + Clone, n_bins: usize) -> Self {
        let n_bins = n_bins.max(1);
        let (min, max) = values
            .clone()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        let (min, max) = if min.is_finite() {
            (min, max)
        } else {
            (0.0, 0.0)
        };
        let mut counts = vec![0; n_bins];
        let width = (max - min) / n_bins as f64;
        for v in values {
            let bin = if width > 0.0 {
                (((v - min) / width) as usize).min(n_bins - 1)
            } else {
                0
            };
            counts[bin] += 1;
        }
        Histogram { min, max, counts }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    #[test]
    fn returns_and_distances() {
        let ds = synthetic_push(6, 4);
        let stats = episode_stats(&ds);
        assert_eq!(stats.len(), 6);
        assert!((stats[1].return_ - 4.0 * 0.6).abs() < 1e-5);
        // Episode 0 ends at (0, 0.006, z) against the goal (0.05, 0, z).
        let expected = (0.05f64.powi(2) + 0.006f64.powi(2)).sqrt();
        assert!((stats[0].final_distance_m - expected).abs() < 1e-6);
        assert!(!stats[0].success);
        // Episode 2 starts at x = 0.02: distance 0.03 then growing, never a success.
        assert_eq!(stats[2].mean_momentary_success, 0.0);
        // Episode 5 runs along y from the goal: 0, 2, 4, 6 mm away, a success throughout.
        assert_eq!(stats[5].mean_momentary_success, 1.0);
        assert!(stats[5].success);
        assert!((stats[5].final_distance_m - 0.006).abs() < 1e-6);
    }

    #[test]
    fn histogram_bins_include_the_maximum() {
        let h = Histogram::new([0.0, 1.0, 2.0, 3.0, 4.0].into_iter(), 2);
        assert_eq!(h.counts, vec![2, 3]);
        let flat = Histogram::new([5.0, 5.0].into_iter(), 3);
        assert_eq!(flat.counts, vec![2, 0, 0]);
    }
}
