//! The library's one error type.
//!
//! Every variant that concerns a file names the offending path, and where it makes sense the
//! array or field and the row, so that a one-line message tells the user what is wrong and where.

use std::path::PathBuf;

/// Convenience alias used across the library.
pub type Result<T, E = SiftError> = std::result::Result<T, E>;

/// Everything that can go wrong in the Sift core.
#[derive(Debug, thiserror::Error)]
pub enum SiftError {
    /// An operating-system I/O error on a path.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// What Sift was doing (for example "reading", "renaming").
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The path does not exist.
    #[error("{path}: no such file or directory")]
    NotFound {
        /// The missing path.
        path: PathBuf,
    },
    /// The path exists but is not a dataset in any format Sift reads.
    #[error("{path}: not a dataset Sift can read: {reason}")]
    UnknownFormat {
        /// The path.
        path: PathBuf,
        /// Why each format was rejected.
        reason: String,
    },
    /// The LMDB environment could not be opened or read.
    #[error("{path}: LMDB: {message}")]
    Lmdb {
        /// The LMDB directory.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A Zarr array could not be opened or decoded.
    #[error("{path}: array '{array}': {message}")]
    Array {
        /// The store.
        path: PathBuf,
        /// The array name inside the store (for example `observations`).
        array: String,
        /// What went wrong.
        message: String,
    },
    /// A required array is missing from the store.
    #[error("{path}: missing array '{array}'")]
    MissingArray {
        /// The store.
        path: PathBuf,
        /// The array name.
        array: String,
    },
    /// An array has the wrong data type.
    #[error("{path}: array '{array}': data type {found}, expected {expected}")]
    Dtype {
        /// The store.
        path: PathBuf,
        /// The array name.
        array: String,
        /// What the file says.
        found: String,
        /// What Sift needs.
        expected: String,
    },
    /// An array has the wrong shape.
    #[error("{path}: array '{array}': shape {found:?}, expected {expected}")]
    Shape {
        /// The store.
        path: PathBuf,
        /// The array name.
        array: String,
        /// The shape found.
        found: Vec<u64>,
        /// A description of the expected shape.
        expected: String,
    },
    /// The episode boundaries are inconsistent.
    #[error("{path}: episode_ends: {message}")]
    EpisodeEnds {
        /// The store.
        path: PathBuf,
        /// What is wrong (which index, which value).
        message: String,
    },
    /// The dataset has no transitions or no episodes.
    #[error("{path}: empty dataset ({what})")]
    Empty {
        /// The store.
        path: PathBuf,
        /// What is empty.
        what: String,
    },
    /// A NaN or infinity in a float array.
    #[error("{path}: array '{array}': non-finite value {value} at row {row}, column {col}{field}")]
    NonFinite {
        /// The store.
        path: PathBuf,
        /// The array name.
        array: String,
        /// Transition index.
        row: usize,
        /// Column within the row.
        col: usize,
        /// The observation field name, if known, as " (field name)".
        field: String,
        /// The offending value.
        value: f32,
    },
    /// The observation dimension matches no known layout.
    #[error(
        "{path}: observation dimension {dim} matches no known layout (push has 97, lift has 139)"
    )]
    UnknownObsDim {
        /// The store.
        path: PathBuf,
        /// The dimension found.
        dim: usize,
    },
    /// The layout could not be decided, or an explicit override contradicts the data.
    #[error("{path}: layout: {message}")]
    Layout {
        /// The store.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A LeRobot dataset's metadata or data does not follow the v3.0 format.
    #[error("{path}: LeRobot dataset: {field}: {message}")]
    LeRobot {
        /// The file (info.json, a parquet file) or the dataset folder.
        path: PathBuf,
        /// The part of the format: a JSON key, a column, a feature.
        field: String,
        /// What is wrong, in the format's words.
        message: String,
    },
    /// The labels sidecar does not match the dataset or cannot be parsed.
    #[error("{path}: labels: {message}")]
    Labels {
        /// The labels file.
        path: PathBuf,
        /// What is wrong (line, column, value).
        message: String,
    },
    /// A review file (an analyst's labels) is malformed or does not fit the dataset.
    #[error("{path}{}: review file: {message}", line.map(|l| format!(", line {l}")).unwrap_or_default())]
    Review {
        /// The review file.
        path: PathBuf,
        /// The line (1 is the header), where one is at fault.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A result or selection file is malformed or does not fit the dataset.
    #[error("{path}: result file: {field}: {message}")]
    ResultFile {
        /// The result or selection file.
        path: PathBuf,
        /// The offending field (`episodes[3].index`, `version`, ...).
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A policy directory is incomplete or malformed.
    #[error("{path}: policy: {message}")]
    PolicyFile {
        /// The offending file inside the policy directory.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Loading the dataset would need more memory than the machine has available.
    #[error(
        "{path}: loading {transitions} transitions needs {needed_bytes} bytes of memory, {available_bytes} are available; load a part of its episodes"
    )]
    OutOfMemory {
        /// The dataset.
        path: PathBuf,
        /// Transitions asked for.
        transitions: usize,
        /// Bytes the arrays need.
        needed_bytes: u64,
        /// Bytes available (MemAvailable, the cgroup limit, or SIFT_MEMORY_AVAILABLE_BYTES).
        available_bytes: u64,
    },
    /// The target of a write exists and replacing it was not asked for.
    #[error("{path}: already exists")]
    Exists {
        /// The target.
        path: PathBuf,
    },
    /// Writing a dataset failed.
    #[error("{path}: writing: {message}")]
    Write {
        /// The target.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An argument is out of range (for example an episode range past the end).
    #[error("{0}")]
    InvalidArgument(String),
    /// A filter setting is invalid or does not fit the others or the data.
    #[error("filter setting '{setting}': {message}")]
    FilterSetting {
        /// The setting: a field of the filter configuration (`statistic`, `threshold`, ...).
        setting: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The operation was cancelled by the caller.
    #[error("cancelled")]
    Cancelled,
}

impl SiftError {
    /// The variant's name, for tallies of outcomes (the corruption campaign) and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            SiftError::Io { .. } => "Io",
            SiftError::NotFound { .. } => "NotFound",
            SiftError::UnknownFormat { .. } => "UnknownFormat",
            SiftError::Lmdb { .. } => "Lmdb",
            SiftError::Array { .. } => "Array",
            SiftError::MissingArray { .. } => "MissingArray",
            SiftError::Dtype { .. } => "Dtype",
            SiftError::Shape { .. } => "Shape",
            SiftError::EpisodeEnds { .. } => "EpisodeEnds",
            SiftError::Empty { .. } => "Empty",
            SiftError::NonFinite { .. } => "NonFinite",
            SiftError::UnknownObsDim { .. } => "UnknownObsDim",
            SiftError::Layout { .. } => "Layout",
            SiftError::LeRobot { .. } => "LeRobot",
            SiftError::Labels { .. } => "Labels",
            SiftError::Review { .. } => "Review",
            SiftError::ResultFile { .. } => "ResultFile",
            SiftError::PolicyFile { .. } => "PolicyFile",
            SiftError::Exists { .. } => "Exists",
            SiftError::OutOfMemory { .. } => "OutOfMemory",
            SiftError::Write { .. } => "Write",
            SiftError::InvalidArgument(_) => "InvalidArgument",
            SiftError::FilterSetting { .. } => "FilterSetting",
            SiftError::Cancelled => "Cancelled",
        }
    }

    /// Builds an [`SiftError::Io`], mapping "not found" to [`SiftError::NotFound`].
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        let path = path.into();
        if source.kind() == std::io::ErrorKind::NotFound {
            SiftError::NotFound { path }
        } else {
            SiftError::Io {
                path,
                action,
                source,
            }
        }
    }
}
