//! What a LeRobot v3.0 dataset carries beside the arrays Sift computes on: its metadata, the
//! per-frame index columns, the task strings and each episode's video segments.
//!
//! The reader (`formats::lerobot`) fills it; the LeRobot writer (`export::lerobot`) uses it to
//! rewrite a subset with every column and video the source had. Nothing here touches files.

use std::path::PathBuf;

/// One episode's segment of one video file: LeRobot v3.0 packs many episodes per file and finds
/// an episode by its timestamps, so a subset keeps the files and the timestamps as they are.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoSegment {
    /// The video feature (`observation.images.top`).
    pub key: String,
    /// The chunk of the video file.
    pub chunk_index: i64,
    /// The file within the chunk.
    pub file_index: i64,
    /// Where the episode starts in the file (s).
    pub from_timestamp_s: f64,
    /// Where it ends (s).
    pub to_timestamp_s: f64,
}

/// One episode of the source as its metadata describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotEpisode {
    /// Its `episode_index` in the source.
    pub episode_index: i64,
    /// Its task strings.
    pub tasks: Vec<String>,
    /// Its number of frames.
    pub length: usize,
    /// Which data file holds it (index into [`LeRobotMeta::data_files`]).
    pub data_file: usize,
    /// Its video segments, one per video feature.
    pub videos: Vec<VideoSegment>,
}

/// The LeRobot side of a dataset read from a LeRobot v3.0 folder.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotMeta {
    /// The dataset folder.
    pub root: PathBuf,
    /// `meta/info.json` as read (features, fps, paths, robot type).
    pub info: serde_json::Value,
    /// Frames per second.
    pub fps: f64,
    /// The features that make up the observation, in column order.
    pub obs_features: Vec<String>,
    /// The feature that is the action.
    pub action_feature: String,
    /// The reward feature, when the data has one (`next.reward`).
    pub reward_feature: Option<String>,
    /// Task strings by `task_index`.
    pub tasks: Vec<String>,
    /// The loaded episodes, in order.
    pub episodes: Vec<LeRobotEpisode>,
    /// The data files, relative to the root, in the order they were read.
    pub data_files: Vec<PathBuf>,
    /// `timestamp` of every loaded frame (s).
    pub timestamps_s: Vec<f32>,
    /// `frame_index` of every loaded frame.
    pub frame_index: Vec<i64>,
    /// `task_index` of every loaded frame.
    pub task_index: Vec<i64>,
    /// `next.done` of every loaded frame, where the data has it.
    pub done: Option<Vec<bool>>,
    /// `meta/stats.json` as read, where the dataset has one.
    pub stats: Option<serde_json::Value>,
}

impl LeRobotMeta {
    /// The video features of the source (dtype `video`), in a stable order.
    pub fn video_keys(&self) -> Vec<String> {
        let mut keys: Vec<String> = self
            .info
            .get("features")
            .and_then(|f| f.as_object())
            .map(|features| {
                features
                    .iter()
                    .filter(|(_, f)| f.get("dtype").and_then(|d| d.as_str()) == Some("video"))
                    .map(|(k, _)| k.clone())
                    .collect()
            })
            .unwrap_or_default();
        keys.sort();
        keys
    }

    /// The robot type the source names (`robot_type`), if any.
    pub fn robot_type(&self) -> Option<&str> {
        self.info.get("robot_type").and_then(|r| r.as_str())
    }
}
