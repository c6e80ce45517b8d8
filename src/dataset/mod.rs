//! The in-memory dataset: contiguous `f32` arrays, the episode table and the observation layout.
//!
//! No file IO happens here (that is `formats/`); this module owns the invariants that every reader
//! and writer relies on: array lengths agree with each other, episodes tile the transitions in
//! order, and `timeouts` is true exactly at each episode's last step.

pub mod behaviour;
pub mod checks;
pub mod labels;
pub mod layout;
pub mod lerobot;
pub mod review;
pub mod source;
pub mod stats;

use std::ops::Range;
use std::path::{Path, PathBuf};

pub use layout::{ACTION_DIM, Bounds, Feature, Field, FieldName, Layout, LayoutKind, Role, Task};
pub use source::{RowSource, Tiled};

use crate::error::{Result, SiftError};

/// One episode: a contiguous run of transitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Episode {
    /// Index of the first transition.
    pub start: usize,
    /// Number of transitions.
    pub len: usize,
}

impl Episode {
    /// The transition indices of the episode.
    pub fn rows(&self) -> Range<usize> {
        self.start..self.start + self.len
    }

    /// Index of the last transition.
    pub fn last(&self) -> usize {
        self.start + self.len.saturating_sub(1)
    }
}

/// Where an episode of an augmented dataset came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeProvenance {
    /// Which copy: the raw data or one of the rotations.
    pub rotation: crate::trifinger::Rotation,
    /// The episode of the raw dataset it was made from.
    pub source_episode: usize,
}

/// Where a dataset came from, for messages and for the JSON summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    /// The path it was read from (empty for generated data).
    pub path: PathBuf,
    /// The format name (`zarr-lmdb`, `zarr-dir`, `hdf5-rrc22`, `generated`).
    pub format: &'static str,
    /// Index, in the file, of this dataset's first episode (non-zero for a partial load).
    pub first_episode: usize,
    /// Index, in the file, of this dataset's first transition.
    pub first_row: usize,
    /// Whether only a range of the file's episodes was loaded.
    pub partial: bool,
    /// Rows per chunk of the source's observations, where the format chunks by rows.
    pub chunk_rows: Option<usize>,
}

impl Origin {
    /// The origin of data made in memory.
    pub fn generated() -> Self {
        Origin {
            path: PathBuf::from("<generated>"),
            format: "generated",
            first_episode: 0,
            first_row: 0,
            partial: false,
            chunk_rows: None,
        }
    }
}

/// A TriFinger offline dataset held in memory.
#[derive(Debug, Clone)]
pub struct Dataset {
    layout: Layout,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    timeouts: Vec<bool>,
    episodes: Vec<Episode>,
    origin: Origin,
    provenance: Option<Vec<EpisodeProvenance>>,
    /// The LeRobot metadata of data read from a LeRobot folder (shared: subsets and clones
    /// keep pointing at the source's).
    lerobot: Option<std::sync::Arc<lerobot::LeRobotMeta>>,
}

/// Builds the episode table from `episode_ends` (index of each episode's last step).
///
/// Fails unless the ends are strictly increasing, start at or after 0 and the last one is the last
/// transition.
pub fn episodes_from_ends(path: &Path, ends: &[i64], n_rows: usize) -> Result<Vec<Episode>> {
    let err = |message: String| SiftError::EpisodeEnds {
        path: path.to_path_buf(),
        message,
    };
    if ends.is_empty() {
        return Err(SiftError::Empty {
            path: path.to_path_buf(),
            what: "no episodes in episode_ends".into(),
        });
    }
    let mut episodes = Vec::with_capacity(ends.len());
    let mut start = 0usize;
    for (i, &end) in ends.iter().enumerate() {
        let end =
            usize::try_from(end).map_err(|_| err(format!("entry {i} is negative ({end})")))?;
        if end < start {
            return Err(err(format!(
                "not increasing: entry {i} is {end}, but episode {i} starts at {start}"
            )));
        }
        if end >= n_rows {
            return Err(err(format!(
                "entry {i} is {end}, past the last transition {}",
                n_rows.saturating_sub(1)
            )));
        }
        episodes.push(Episode {
            start,
            len: end - start + 1,
        });
        start = end + 1;
    }
    if start != n_rows {
        return Err(err(format!(
            "the last episode ends at {}, but there are {n_rows} transitions",
            start - 1
        )));
    }
    Ok(episodes)
}

/// Checks that `timeouts` is true exactly at the last step of every episode.
pub fn check_timeouts(path: &Path, timeouts: &[bool], episodes: &[Episode]) -> Result<()> {
    for (i, ep) in episodes.iter().enumerate() {
        let rows = ep.rows();
        let last = ep.last();
        if let Some(row) = rows.clone().find(|&r| timeouts[r] != (r == last)) {
            return Err(SiftError::EpisodeEnds {
                path: path.to_path_buf(),
                message: format!(
                    "does not match timeouts: episode {i} ends at {last}, but timeouts[{row}] is {}",
                    timeouts[row]
                ),
            });
        }
    }
    Ok(())
}

impl Dataset {
    /// Assembles a dataset, checking that every array agrees with the layout and the episodes.
    pub fn new(
        layout: Layout,
        obs: Vec<f32>,
        actions: Vec<f32>,
        rewards: Vec<f32>,
        timeouts: Vec<bool>,
        episodes: Vec<Episode>,
        origin: Origin,
    ) -> Result<Self> {
        let path = origin.path.clone();
        let n = rewards.len();
        let shape_err = |array: &str, found: usize, expected: String| SiftError::Shape {
            path: path.clone(),
            array: array.into(),
            found: vec![found as u64],
            expected,
        };
        if n == 0 {
            return Err(SiftError::Empty {
                path,
                what: "no transitions".into(),
            });
        }
        if obs.len() != n * layout.obs_dim() {
            return Err(shape_err(
                "observations",
                obs.len(),
                format!("{n} x {} values", layout.obs_dim()),
            ));
        }
        let action_dim = layout.action_dim();
        if actions.len() != n * action_dim {
            return Err(shape_err(
                "actions",
                actions.len(),
                format!("{n} x {action_dim} values"),
            ));
        }
        if timeouts.len() != n {
            return Err(shape_err("timeouts", timeouts.len(), format!("{n} values")));
        }
        let mut next = 0;
        for (i, ep) in episodes.iter().enumerate() {
            if ep.start != next || ep.len == 0 {
                return Err(SiftError::EpisodeEnds {
                    path,
                    message: format!("episode {i} does not follow the previous one"),
                });
            }
            next = ep.start + ep.len;
        }
        if next != n {
            return Err(SiftError::EpisodeEnds {
                path,
                message: format!("episodes cover {next} of {n} transitions"),
            });
        }
        check_timeouts(&path, &timeouts, &episodes)?;
        Ok(Dataset {
            layout,
            obs,
            actions,
            rewards,
            timeouts,
            episodes,
            origin,
            provenance: None,
            lerobot: None,
        })
    }

    /// Attaches the LeRobot metadata of the folder the data was read from.
    pub fn with_lerobot(mut self, meta: lerobot::LeRobotMeta) -> Self {
        self.lerobot = Some(std::sync::Arc::new(meta));
        self
    }

    /// The LeRobot metadata, for data read from a LeRobot folder.
    pub fn lerobot(&self) -> Option<&lerobot::LeRobotMeta> {
        self.lerobot.as_deref()
    }

    /// Whether the rewards are the source's (false where the source has no reward and every
    /// reward reads as 0: the filter then seeds from review labels).
    pub fn has_reward(&self) -> bool {
        self.lerobot
            .as_ref()
            .is_none_or(|m| m.reward_feature.is_some())
    }

    /// Attaches per-episode provenance (one entry per episode).
    pub fn with_provenance(mut self, provenance: Vec<EpisodeProvenance>) -> Result<Self> {
        if provenance.len() != self.episodes.len() {
            return Err(SiftError::EpisodeEnds {
                path: self.origin.path.clone(),
                message: format!(
                    "provenance lists {} episodes, the dataset has {}",
                    provenance.len(),
                    self.episodes.len()
                ),
            });
        }
        self.provenance = Some(provenance);
        Ok(self)
    }

    /// Which copy each episode is, for augmented data.
    pub fn provenance(&self) -> Option<&[EpisodeProvenance]> {
        self.provenance.as_deref()
    }

    /// The observation layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Where the data came from.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.layout.obs_dim()
    }

    /// Number of transitions.
    pub fn n_transitions(&self) -> usize {
        self.rewards.len()
    }

    /// Number of episodes.
    pub fn n_episodes(&self) -> usize {
        self.episodes.len()
    }

    /// All observations, row-major (n x obs_dim).
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// All actions, row-major (n x action_dim).
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// Rewards, one per transition.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// Timeouts, true at each episode's last step.
    pub fn timeouts(&self) -> &[bool] {
        &self.timeouts
    }

    /// The episode table.
    pub fn episodes(&self) -> &[Episode] {
        &self.episodes
    }

    /// One observation row.
    pub fn obs_row(&self, row: usize) -> &[f32] {
        let d = self.obs_dim();
        &self.obs[row * d..(row + 1) * d]
    }

    /// Action dimension (9 for TriFinger).
    pub fn action_dim(&self) -> usize {
        self.layout.action_dim()
    }

    /// One action row.
    pub fn action_row(&self, row: usize) -> &[f32] {
        let a = self.action_dim();
        &self.actions[row * a..(row + 1) * a]
    }

    /// The `episode_ends` array of the v1 format.
    pub fn episode_ends(&self) -> Vec<i64> {
        self.episodes.iter().map(|e| e.last() as i64).collect()
    }

    /// Clips every observation to the layout's bounds, as the official loader does.
    pub fn clip_to_bounds(&mut self) {
        clip_rows(&self.layout, &mut self.obs);
    }

    /// Size of the arrays in memory, in bytes.
    pub fn nbytes(&self) -> usize {
        (self.obs.len() + self.actions.len() + self.rewards.len()) * 4 + self.timeouts.len()
    }
}

/// Clips row-major observations to the layout's bounds in place (parallel over rows).
pub fn clip_rows(layout: &Layout, obs: &mut [f32]) {
    use rayon::prelude::*;
    let (low, high) = layout.obs_bounds();
    let d = layout.obs_dim();
    obs.par_chunks_mut(d * 1024)
        .for_each(|block| clamp_rows(block, &low, &high));
}

/// Clamps each row of `values` (rows `low.len()` wide) to `low..=high` column by column; NaN
/// stays NaN. Written as compare-and-select so that it vectorises (`f32::clamp` checks its
/// bounds on every call).
pub fn clamp_rows(values: &mut [f32], low: &[f32], high: &[f32]) {
    for row in values.chunks_exact_mut(low.len().max(1)) {
        for ((v, &lo), &hi) in row.iter_mut().zip(low).zip(high) {
            let x = *v;
            *v = if x < lo {
                lo
            } else if x > hi {
                hi
            } else {
                x
            };
        }
    }
}

/// Whether `values` holds a NaN or an infinity (no early exit: the whole slice is scanned
/// branch-free, which vectorises; callers pass cache-sized pieces).
pub fn any_non_finite(values: &[f32]) -> bool {
    values
        .chunks(64)
        .any(|c| c.iter().fold(false, |bad, v| bad | !v.is_finite()))
}

/// Finds the first NaN or infinity in row-major data, as (row, column, value).
pub fn first_non_finite(data: &[f32], width: usize) -> Option<(usize, usize, f32)> {
    use rayon::prelude::*;
    const BLOCK: usize = 1 << 16;
    let width = width.max(1);
    if data.len() <= BLOCK {
        // One block: scanning is cheaper than handing it to the pool (`Policy::act` checks a
        // single observation per simulator step).
        let i = data.iter().position(|v| !v.is_finite())?;
        return Some((i / width, i % width, data[i]));
    }
    let block = data
        .par_chunks(BLOCK)
        .position_first(|c| c.iter().any(|v| !v.is_finite()))?;
    let offset = data[block * BLOCK..].iter().position(|v| !v.is_finite())?;
    let i = block * BLOCK + offset;
    Some((i / width, i % width, data[i]))
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Small synthetic datasets for unit tests.
    use super::*;

    /// A push/v1 dataset with `n_episodes` episodes of `len` steps whose previous-action field
    /// and goals satisfy the self-checks.
    pub fn synthetic_push(n_episodes: usize, len: usize) -> Dataset {
        let layout = Layout::new(Task::Push, LayoutKind::V1);
        let d = layout.obs_dim();
        let n = n_episodes * len;
        let mut obs = vec![0.0f32; n * d];
        let mut actions = vec![0.0f32; n * ACTION_DIM];
        let mut rewards = vec![0.0f32; n];
        let mut timeouts = vec![false; n];
        let pa = layout.range(FieldName::PreviousAction);
        let ag = layout.range(FieldName::AchievedGoal);
        let op = layout.range(FieldName::ObjectPosition);
        let dg = layout.range(FieldName::DesiredGoal);
        let q = layout.range(FieldName::ObjectOrientation);
        let kp = layout.range(FieldName::ObjectKeypoints);
        let jp = layout.range(FieldName::JointPosition);
        let tp = layout.range(FieldName::FingertipPosition);
        for e in 0..n_episodes {
            for t in 0..len {
                let row = e * len + t;
                for j in 0..ACTION_DIM {
                    actions[row * ACTION_DIM + j] = ((row * 7 + j) % 11) as f32 * 0.01 - 0.05;
                }
                if t > 0 {
                    for j in 0..ACTION_DIM {
                        obs[row * d + pa.start + j] = actions[(row - 1) * ACTION_DIM + j];
                    }
                }
                let pos = [0.01 * e as f32, 0.002 * t as f32, 0.0325];
                for k in 0..3 {
                    obs[row * d + op.start + k] = pos[k];
                    obs[row * d + ag.start + k] = pos[k];
                }
                let quat = [0.0, 0.0, 0.0, 1.0];
                obs[row * d + q.start..row * d + q.end].copy_from_slice(&quat);
                let kps = crate::trifinger::keypoints::keypoints_from_pose(&pos, &quat);
                obs[row * d + kp.start..row * d + kp.end].copy_from_slice(&kps);
                let joints = [0.0, 0.9, -1.7, 0.0, 0.9, -1.7, 0.0, 0.9, -1.7];
                obs[row * d + jp.start..row * d + jp.end].copy_from_slice(&joints);
                for (f, tip) in crate::trifinger::kinematics::fingertip_positions(&joints)
                    .iter()
                    .enumerate()
                {
                    for axis in 0..3 {
                        obs[row * d + tp.start + 3 * f + axis] = tip[axis] as f32;
                    }
                }
                obs[row * d + dg.start] = 0.05;
                obs[row * d + dg.start + 2] = 0.0325;
                rewards[row] = 0.5 + 0.1 * e as f32;
            }
            timeouts[e * len + len - 1] = true;
        }
        let episodes = (0..n_episodes)
            .map(|e| Episode {
                start: e * len,
                len,
            })
            .collect();
        let origin = Origin::generated();
        match Dataset::new(layout, obs, actions, rewards, timeouts, episodes, origin) {
            Ok(ds) => ds,
            Err(e) => panic!("synthetic dataset is inconsistent: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The vectorisable clamp is `f32::clamp`, NaN included, column by column.
        #[test]
        fn clamp_rows_is_f32_clamp(
            values in proptest::collection::vec(
                prop_oneof![
                    8 => -10.0f32..10.0,
                    1 => Just(f32::NAN),
                    1 => Just(f32::INFINITY),
                    1 => Just(f32::NEG_INFINITY),
                ],
                0..60,
            ),
            bounds in proptest::collection::vec((-5.0f32..0.0, 0.0f32..5.0), 1..7),
        ) {
            let (low, high): (Vec<f32>, Vec<f32>) = bounds.into_iter().unzip();
            let mut clamped = values.clone();
            clamp_rows(&mut clamped, &low, &high);
            let width = low.len();
            for (i, (&v, &c)) in values.iter().zip(&clamped).enumerate() {
                if i >= values.len() / width * width {
                    // A partial last row is left alone.
                    prop_assert!(v.to_bits() == c.to_bits());
                } else {
                    let expected = v.clamp(low[i % width], high[i % width]);
                    prop_assert!(expected.to_bits() == c.to_bits() || (expected.is_nan() && c.is_nan()));
                }
            }
            prop_assert_eq!(any_non_finite(&values), values.iter().any(|v| !v.is_finite()));
        }
    }

    #[test]
    fn episode_ends_build_the_table() {
        let p = Path::new("x");
        let eps = episodes_from_ends(p, &[2, 5, 9], 10).unwrap();
        assert_eq!(
            eps,
            vec![
                Episode { start: 0, len: 3 },
                Episode { start: 3, len: 3 },
                Episode { start: 6, len: 4 }
            ]
        );
        assert!(matches!(
            episodes_from_ends(p, &[2, 2, 9], 10),
            Err(SiftError::EpisodeEnds { .. })
        ));
        assert!(matches!(
            episodes_from_ends(p, &[2, 5, 8], 10),
            Err(SiftError::EpisodeEnds { .. })
        ));
        assert!(matches!(
            episodes_from_ends(p, &[2, 5, 10], 10),
            Err(SiftError::EpisodeEnds { .. })
        ));
        assert!(matches!(
            episodes_from_ends(p, &[-1, 9], 10),
            Err(SiftError::EpisodeEnds { .. })
        ));
        assert!(matches!(
            episodes_from_ends(p, &[], 10),
            Err(SiftError::Empty { .. })
        ));
    }

    #[test]
    fn timeouts_must_match_the_ends() {
        let p = Path::new("x");
        let eps = episodes_from_ends(p, &[1, 3], 4).unwrap();
        assert!(check_timeouts(p, &[false, true, false, true], &eps).is_ok());
        let err = check_timeouts(p, &[true, false, false, true], &eps).unwrap_err();
        assert!(err.to_string().contains("timeouts[0]"), "{err}");
    }

    #[test]
    fn clip_applies_the_official_bounds() {
        let mut ds = testutil::synthetic_push(1, 3);
        let jp = ds.layout().range(FieldName::JointPosition);
        let d = ds.obs_dim();
        ds.obs[jp.start] = 5.0;
        ds.obs[d + jp.start + 2] = -9.0;
        ds.clip_to_bounds();
        assert_eq!(ds.obs_row(0)[jp.start], 1.0);
        assert_eq!(ds.obs_row(1)[jp.start + 2], -2.7);
    }

    #[test]
    fn non_finite_is_located() {
        let data = [0.0, 1.0, 2.0, f32::NAN, 4.0, 5.0];
        assert_eq!(
            first_non_finite(&data, 3).map(|(r, c, _)| (r, c)),
            Some((1, 0))
        );
        assert_eq!(first_non_finite(&data[..3], 3), None);
    }
}
