//! Self-checks of TRIFINGER.md section 3: they tell the layouts apart and catch corrupt files.
//! Data of other robots (a LeRobot dataset) gets the checks that apply to it: finite values,
//! timestamps at 1/fps, statistics that agree with the data.
//!
//! Each check counts the rows that violate it and remembers the first one, so a report can say
//! what is wrong and where. Checks run in parallel over episodes.

use rayon::prelude::*;
use serde::Serialize;

use super::layout::{ACTION_DIM, FieldName, Layout, LayoutKind, Task};
use super::{Dataset, Episode};
use crate::trifinger::{CUBE_HALF_SIDE_M, keypoints, kinematics, reward};

/// Tolerance for values that are copies of each other in the file: none. Every official and
/// simulated file holds them as exact copies of one f32, so a difference of one ulp is
/// corruption (the corruption campaign found bit flips of 1e-7 that a 1e-6 tolerance let through).
const COPY_TOL: f32 = 0.0;
/// Tolerance of the achieved-goal match when telling the layouts apart (detection should not
/// fail on a file whose copies are merely close).
const LAYOUT_TOL: f32 = 1e-6;
/// Tolerance for derived values (a mean of keypoints, a recomputed reward).
const DERIVED_TOL: f32 = 1e-4;
/// Relative tolerance of a recomputed reward (about 10 x the largest difference measured). Rewards
/// far from the goal are small (1e-3), so an
/// absolute tolerance would let a corrupted reward through; on the shared simulated datasets the
/// largest relative difference is 1.7e-6 (the f32 rounding of the stored values).
const REWARD_REL_TOL: f32 = 2e-5;
/// Absolute floor of the reward tolerance.
const REWARD_ABS_TOL: f32 = 1e-7;
/// Tolerance of forward kinematics against the stored tips (m). On the simulated datasets the
/// median error is 1e-8 m and the 99th percentile 1.6e-5 m, but about 1 row in 2,500 (joints at a
/// limit, fingers in contact) is off by up to 6.2e-4 m; a corrupted joint angle moves a tip by
/// centimetres.
const KINEMATICS_TOL: f32 = 1e-3;

/// How much a failed check matters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The data is wrong or corrupt: `sift validate` fails.
    Error,
    /// Worth knowing, not a defect (for example values outside the clip bounds).
    Info,
}

/// The outcome of one check.
#[derive(Debug, Clone, Serialize)]
pub struct CheckResult {
    /// Short identifier, for example `previous_action`.
    pub name: &'static str,
    /// What the check asserts.
    pub description: &'static str,
    /// Whether a violation fails validation.
    pub severity: Severity,
    /// Rows examined.
    pub checked: usize,
    /// Rows that violate the check.
    pub violations: usize,
    /// The first violating row, if any.
    pub first_row: Option<usize>,
}

impl CheckResult {
    /// True when no row violates the check.
    pub fn passed(&self) -> bool {
        self.violations == 0
    }
}

/// All checks run on a dataset.
#[derive(Debug, Clone, Serialize)]
pub struct CheckReport {
    /// One entry per check, in a fixed order.
    pub checks: Vec<CheckResult>,
}

impl CheckReport {
    /// The error-level checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &CheckResult> {
        self.checks
            .iter()
            .filter(|c| c.severity == Severity::Error && !c.passed())
    }

    /// True when no error-level check failed.
    pub fn ok(&self) -> bool {
        self.failures().next().is_none()
    }
}

/// Counts, in parallel over episodes, the rows for which `violates(row, step)` holds.
fn count_rows(
    episodes: &[Episode],
    violates: impl Fn(usize, usize, usize) -> bool + Sync,
) -> (usize, usize, Option<usize>) {
    episodes
        .par_iter()
        .map(|ep| {
            let mut n = 0;
            let mut first = None;
            for (t, row) in ep.rows().enumerate() {
                if violates(row, t, ep.len) {
                    n += 1;
                    first = first.or(Some(row));
                }
            }
            (ep.len, n, first)
        })
        .reduce(
            || (0, 0, None),
            |a, b| (a.0 + b.0, a.1 + b.1, min_opt(a.2, b.2)),
        )
}

fn min_opt(a: Option<usize>, b: Option<usize>) -> Option<usize> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Whether the achieved goal is a copy of the object position (push) or keypoints (lift).
fn achieved_goal_matches(layout: &Layout, row: &[f32], tol: f32) -> bool {
    let ag = &row[layout.range(FieldName::AchievedGoal)];
    let object = match layout.task {
        Task::Push | Task::Generic => &row[layout.range(FieldName::ObjectPosition)],
        Task::Lift => &row[layout.range(FieldName::ObjectKeypoints)],
    };
    max_abs_diff(ag, object) <= tol
}

/// Fraction of sampled rows of row-major `obs` that pass the layout-distinguishing check.
///
/// Used to tell v1 from RRC22: both have the same dimension, but only the right layout finds the
/// achieved goal equal to the object position.
pub fn layout_score(layout: &Layout, obs: &[f32]) -> f64 {
    let d = layout.obs_dim();
    let n = obs.len() / d.max(1);
    if n == 0 {
        return 0.0;
    }
    let step = (n / 4096).max(1);
    let rows: Vec<usize> = (0..n).step_by(step).collect();
    let hits = rows
        .iter()
        .filter(|&&r| achieved_goal_matches(layout, &obs[r * d..(r + 1) * d], LAYOUT_TOL))
        .count();
    hits as f64 / rows.len() as f64
}

/// The layout of `task` whose field order fits the data best, with its score.
pub fn best_layout(task: Task, obs: &[f32]) -> (Layout, f64, f64) {
    let v1 = Layout::new(task, LayoutKind::V1);
    let rrc = Layout::new(task, LayoutKind::Rrc22);
    let (s1, s2) = (layout_score(&v1, obs), layout_score(&rrc, obs));
    if s1 >= s2 {
        (v1, s1, s2)
    } else {
        (rrc, s2, s1)
    }
}

/// LeRobot's tolerance on timestamps (`tolerance_s` of `LeRobotDataset`).
const TIMESTAMP_TOL_S: f64 = 1e-4;
/// Relative tolerance of a statistic in `meta/stats.json` against the data (f32 data, f64
/// statistics: a sum over millions of frames in f32 drifts by about 1e-4).
const STATS_REL_TOL: f64 = 1e-3;

/// A loaded column of a LeRobot feature: the feature, the component, the value at a row.
type StatColumn<'a> = (String, usize, Box<dyn Fn(usize) -> f32 + Sync + 'a>);

type Push<'a> = dyn FnMut(&'static str, &'static str, Severity, (usize, usize, Option<usize>)) + 'a;

/// The checks of a LeRobot dataset: timestamps, `next.done`, and `meta/stats.json`.
fn lerobot_checks(ds: &Dataset, meta: &super::lerobot::LeRobotMeta, push: &mut Push<'_>) {
    let eps = ds.episodes();
    let ts = &meta.timestamps_s;
    let dt_s = 1.0 / meta.fps;
    push(
        "timestamps",
        "within each episode, timestamp steps by 1/fps from the first frame (LeRobot's 1e-4 s \
         tolerance)",
        Severity::Error,
        count_rows(eps, |r, t, _| {
            let first = f64::from(ts[r - t]);
            (f64::from(ts[r]) - first - t as f64 * dt_s).abs() > TIMESTAMP_TOL_S
        }),
    );
    if let Some(done) = &meta.done {
        push(
            "done",
            "next.done is true at each episode's last frame and only there",
            Severity::Info,
            count_rows(eps, |r, t, len| done[r] != (t + 1 == len)),
        );
    }
    // Statistics: min, max and mean of every loaded feature against meta/stats.json; one
    // "row" per column. A partial load cannot check statistics of the whole dataset.
    let Some(stats) = meta.stats.as_ref().filter(|_| !ds.origin().partial) else {
        return;
    };
    let n = ds.n_transitions();
    let mut columns: Vec<StatColumn<'_>> = Vec::new();
    let layout = ds.layout();
    for f in layout.features() {
        for (i, col) in f.range.clone().enumerate() {
            columns.push((f.name.clone(), i, Box::new(move |r| ds.obs_row(r)[col])));
        }
    }
    for f in layout.action_features() {
        for (i, col) in f.range.clone().enumerate() {
            columns.push((f.name.clone(), i, Box::new(move |r| ds.action_row(r)[col])));
        }
    }
    if let Some(reward) = &meta.reward_feature {
        columns.push((reward.clone(), 0, Box::new(|r| ds.rewards()[r])));
    }
    let mut checked = 0;
    let mut violations = 0;
    let mut first = None;
    for (k, (name, i, value)) in columns.iter().enumerate() {
        let Some(s) = stats.get(name) else { continue };
        let stat = |key: &str| {
            s.get(key)
                .and_then(|v| v.as_array())
                .and_then(|a| a.get(*i))
                .and_then(|v| v.as_f64())
        };
        checked += 1;
        let (lo, hi, sum) = (0..n)
            .into_par_iter()
            .map(|r| f64::from(value(r)))
            .fold(
                || (f64::INFINITY, f64::NEG_INFINITY, 0.0),
                |(lo, hi, sum), v| (lo.min(v), hi.max(v), sum + v),
            )
            .reduce(
                || (f64::INFINITY, f64::NEG_INFINITY, 0.0),
                |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 + b.2),
            );
        let mean = sum / n.max(1) as f64;
        let scale = lo.abs().max(hi.abs()).max(1e-6);
        let off = |expected: Option<f64>, found: f64| {
            expected.is_none_or(|e| (e - found).abs() > STATS_REL_TOL * scale)
        };
        if off(stat("min"), lo) || off(stat("max"), hi) || off(stat("mean"), mean) {
            violations += 1;
            first.get_or_insert(k);
        }
    }
    push(
        "stats",
        "meta/stats.json's min, max and mean of each loaded column agree with the data (the \
         first violation is a column index)",
        Severity::Error,
        (checked, violations, first),
    );
}

/// Runs every self-check on a dataset.
pub fn run_checks(ds: &Dataset) -> CheckReport {
    let layout = ds.layout();
    let d = ds.obs_dim();
    let obs = ds.observations();
    let row = |r: usize| &obs[r * d..(r + 1) * d];
    let eps = ds.episodes();
    let mut checks = Vec::new();
    let mut push = |name, description, severity, (checked, violations, first_row)| {
        checks.push(CheckResult {
            name,
            description,
            severity,
            checked,
            violations,
            first_row,
        });
    };

    push(
        "finite",
        "observations, actions and rewards hold no NaN or infinity",
        Severity::Error,
        count_rows(eps, |r, _, _| {
            !(row(r).iter().all(|v| v.is_finite())
                && ds.action_row(r).iter().all(|v| v.is_finite())
                && ds.rewards()[r].is_finite())
        }),
    );
    if !layout.is_trifinger() {
        if let Some(meta) = ds.lerobot() {
            lerobot_checks(ds, meta, &mut push);
        }
        return CheckReport { checks };
    }

    let pa = layout.range(FieldName::PreviousAction);
    push(
        "previous_action",
        "the observation's action field equals the previous step's action (zeros at the first step)",
        Severity::Error,
        count_rows(eps, |r, t, _| {
            let field = &row(r)[pa.clone()];
            if t == 0 {
                field.iter().any(|v| v.abs() > COPY_TOL)
            } else {
                max_abs_diff(field, ds.action_row(r - 1)) > COPY_TOL
            }
        }),
    );

    push(
        "achieved_goal",
        "achieved_goal equals the object position (push) or keypoints (lift)",
        Severity::Error,
        count_rows(eps, |r, _, _| {
            !achieved_goal_matches(layout, row(r), COPY_TOL)
        }),
    );

    let dg = layout.range(FieldName::DesiredGoal);
    let op = layout.range(FieldName::ObjectPosition);
    let kp = layout.range(FieldName::ObjectKeypoints);
    match layout.task {
        Task::Push => push(
            "goal_height",
            "the push goal lies on the table: desired_goal z = 0.0325 m",
            Severity::Error,
            count_rows(eps, |r, _, _| {
                (row(r)[dg.start + 2] - CUBE_HALF_SIDE_M).abs() > COPY_TOL
            }),
        ),
        Task::Lift => push(
            "keypoint_centroid",
            "the object position equals the mean of the 8 keypoints",
            Severity::Error,
            count_rows(eps, |r, _, _| {
                let k = &row(r)[kp.clone()];
                let p = &row(r)[op.clone()];
                (0..3).any(|axis| {
                    let mean = k.iter().skip(axis).step_by(3).sum::<f32>() / 8.0;
                    (mean - p[axis]).abs() > DERIVED_TOL
                })
            }),
        ),
        // Returned above: a generic layout has none of these fields.
        Task::Generic => {}
    }

    let rid = layout.range(FieldName::RobotId).start;
    push(
        "robot_id",
        "robot_id is an integer in [0, 20]",
        Severity::Error,
        count_rows(eps, |r, _, _| {
            let v = row(r)[rid];
            v.fract() != 0.0 || !(0.0..=20.0).contains(&v)
        }),
    );

    let ag = layout.range(FieldName::AchievedGoal);
    push(
        "reward",
        "each reward equals the reward of the next step's achieved and desired goal",
        Severity::Error,
        count_rows(eps, |r, t, len| {
            if t + 1 == len {
                // The last reward depends on a state the file does not hold.
                return false;
            }
            let next = row(r + 1);
            let expected = reward::reward(&next[ag.clone()], &next[dg.clone()]);
            (expected - ds.rewards()[r]).abs() > REWARD_REL_TOL * expected.abs() + REWARD_ABS_TOL
        }),
    );

    let q = layout.range(FieldName::ObjectOrientation);
    let (low, high) = layout.obs_bounds();
    let (kp_low, kp_high) = (&low[kp.clone()], &high[kp.clone()]);
    push(
        "keypoints_pose",
        "the 8 keypoints are the corners of the cube at the stored position and orientation",
        Severity::Error,
        count_rows(eps, |r, _, _| {
            let row = row(r);
            let mut expected = keypoints::keypoints_from_pose(&row[op.clone()], &row[q.clone()]);
            // The official loader clips observations to the observation space: a corner of a
            // tilted cube that sinks a few micrometres into the floor in the simulator is
            // stored at z = 0 (seen in datagen output: 5 rows in 180,000). The stored corner
            // is the clipped one, so the expected corner is clipped too.
            for (e, (&lo, &hi)) in expected.iter_mut().zip(kp_low.iter().zip(kp_high)) {
                *e = e.clamp(lo, hi);
            }
            max_abs_diff(&expected, &row[kp.clone()]) > DERIVED_TOL
        }),
    );

    let jp = layout.range(FieldName::JointPosition);
    let tp = layout.range(FieldName::FingertipPosition);
    let (jp_low, jp_high) = (&low[jp.clone()], &high[jp.clone()]);
    push(
        "fingertip_kinematics",
        "fingertip positions equal the forward kinematics of the joint positions (rows with a \
         joint clipped to its bound excepted)",
        Severity::Error,
        count_rows(eps, |r, _, _| {
            let row = row(r);
            // The official loader clips observations to the observation space: a joint held at
            // its bound was past it in the simulator, while the fingertip was not clipped, so
            // the two no longer agree (seen in datagen output: 1 row in 180,000).
            let clipped = row[jp.clone()]
                .iter()
                .zip(jp_low.iter().zip(jp_high))
                .any(|(&v, (&lo, &hi))| v == lo || v == hi);
            if clipped {
                return false;
            }
            let tips = kinematics::fingertip_positions(&row[jp.clone()]);
            let stored = &row[tp.clone()];
            tips.iter().enumerate().any(|(f, t)| {
                (0..3).any(|a| (t[a] as f32 - stored[3 * f + a]).abs() > KINEMATICS_TOL)
            })
        }),
    );

    push(
        "within_bounds",
        "observations lie within the official observation-space bounds (the loader clips them)",
        Severity::Info,
        count_rows(eps, |r, _, _| {
            row(r)
                .iter()
                .zip(low.iter().zip(&high))
                .any(|(v, (lo, hi))| v < lo || v > hi)
        }),
    );

    let (checked, violations, first_row) = count_rows(eps, |r, _, _| {
        ds.action_row(r)
            .iter()
            .any(|v| v.abs() > crate::dataset::layout::MAX_TORQUE_NM + COPY_TOL)
    });
    checks.push(CheckResult {
        name: "action_bounds",
        description: "actions lie within the torque limit of 0.397 N m",
        severity: Severity::Info,
        checked,
        violations,
        first_row,
    });
    debug_assert_eq!(ACTION_DIM, 9);
    CheckReport { checks }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testutil::synthetic_push;

    /// `ds` with its observations replaced (the tests corrupt a copy).
    fn with_observations(ds: &Dataset, obs: Vec<f32>) -> Dataset {
        Dataset::new(
            ds.layout().clone(),
            obs,
            ds.actions().to_vec(),
            ds.rewards().to_vec(),
            ds.timeouts().to_vec(),
            ds.episodes().to_vec(),
            ds.origin().clone(),
        )
        .unwrap()
    }

    fn named<'a>(report: &'a CheckReport, name: &str) -> &'a CheckResult {
        report.checks.iter().find(|c| c.name == name).unwrap()
    }

    #[test]
    fn synthetic_data_passes_the_structural_checks() {
        let ds = synthetic_push(3, 5);
        let report = run_checks(&ds);
        for c in &report.checks {
            if c.name != "reward" {
                assert!(c.passed(), "{} failed at {:?}", c.name, c.first_row);
            }
        }
        let (layout, best, other) = best_layout(Task::Push, ds.observations());
        assert_eq!(layout.kind, LayoutKind::V1);
        assert_eq!(best, 1.0);
        assert!(other < 0.5);
    }

    #[test]
    fn a_corrupted_value_is_located() {
        let ds = synthetic_push(2, 5);
        let layout = ds.layout().clone();
        let mut obs = ds.observations().to_vec();
        let d = layout.obs_dim();
        let pa = layout.range(FieldName::PreviousAction);
        obs[7 * d + pa.start + 4] += 0.25;
        let report = run_checks(&with_observations(&ds, obs));
        let pa = named(&report, "previous_action");
        assert_eq!((pa.violations, pa.first_row), (1, Some(7)));
        assert!(!report.ok());
    }

    #[test]
    fn a_joint_clipped_to_its_bound_is_not_a_kinematics_error() {
        let ds = synthetic_push(2, 5);
        let layout = ds.layout().clone();
        let d = layout.obs_dim();
        let jp = layout.range(FieldName::JointPosition);
        let (low, _) = layout.obs_bounds();
        let mut obs = ds.observations().to_vec();
        // Row 3: finger 240's middle joint clipped to its lower bound (0 rad), as the loader
        // does; its fingertip still says where the finger was. Row 6: the same joint moved by
        // 0.2 rad inside its range, a real mismatch.
        let middle_240 = jp.start + 7;
        assert!(
            (obs[3 * d + middle_240] - low[middle_240]).abs() > 0.05,
            "the clip moves it"
        );
        obs[3 * d + middle_240] = low[middle_240];
        obs[6 * d + middle_240] += 0.2;
        let report = run_checks(&with_observations(&ds, obs));
        let fk = named(&report, "fingertip_kinematics");
        assert_eq!((fk.violations, fk.first_row), (1, Some(6)));
    }

    #[test]
    fn a_corner_clipped_to_the_floor_is_not_a_keypoint_error() {
        let ds = synthetic_push(2, 5);
        let layout = ds.layout().clone();
        let d = layout.obs_dim();
        let (op, q) = (
            layout.range(FieldName::ObjectPosition),
            layout.range(FieldName::ObjectOrientation),
        );
        let kp = layout.range(FieldName::ObjectKeypoints);
        let mut obs = ds.observations().to_vec();
        // Row 2: the cube sunk 0.5 mm into the floor, its corners below it stored at z = 0 as
        // the loader clips them. Row 5: one corner moved by 1 mm, a real mismatch.
        obs[2 * d + op.start + 2] = CUBE_HALF_SIDE_M - 5e-4;
        let row = &obs[2 * d..3 * d];
        let corners = keypoints::keypoints_from_pose(&row[op.clone()], &row[q.clone()]);
        let below = corners
            .iter()
            .skip(2)
            .step_by(3)
            .filter(|&&z| z < -1e-4)
            .count();
        assert!(below >= 1, "some corner sinks below the floor: {corners:?}");
        for (i, c) in corners.iter().enumerate() {
            obs[2 * d + kp.start + i] = if i % 3 == 2 { c.max(0.0) } else { *c };
        }
        obs[5 * d + kp.start + 3] += 1e-3;
        let report = run_checks(&with_observations(&ds, obs));
        let k = named(&report, "keypoints_pose");
        assert_eq!((k.violations, k.first_row), (1, Some(5)));
    }
}
