//! LeRobot v3.0 datasets: a folder with `meta/info.json`, `meta/episodes/`, `meta/tasks.parquet`,
//! `meta/stats.json`, `data/chunk-*/file-*.parquet` and optional `videos/`.
//!
//! The 1-D float features become the observation (by default `observation.state` first, then
//! every other 1-D float `observation.*` by name; [`ReadOptions::obs_features`] chooses), `action`
//! the action and `next.reward` the reward when the data has one. The index columns
//! (`episode_index`, `frame_index`, `timestamp`, `task_index`, `next.done`), the task strings and
//! each episode's video segments travel in [`LeRobotMeta`]; videos are referenced, never decoded.
//!
//! Data written by Sift from TriFinger data (`robot_type` `trifinger…`, one 97- or 139-wide
//! `observation.state`, a 9-wide action) reads back with its TriFinger layout, so symmetry and
//! the 3D arena work on it; every other dataset gets a generic layout of named features.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::schema::types::SchemaDescriptor;

use super::ReadOptions;
use crate::dataset::layout::{ACTION_DIM, LayoutKind};
use crate::dataset::lerobot::{LeRobotEpisode, LeRobotMeta, VideoSegment};
use crate::dataset::{Dataset, Episode, Layout, Origin};
use crate::error::{Result, SiftError};

/// The file whose presence makes a folder a LeRobot dataset.
pub const INFO_FILE: &str = "meta/info.json";
/// The format name in summaries.
pub const FORMAT_NAME: &str = "lerobot-v3";
/// The columns every LeRobot dataset has (LeRobot's `DEFAULT_FEATURES`).
const INDEX_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];
/// Rows per decoded batch: large enough to amortise the decoder, small enough that a batch of
/// a 97-139 wide state (400-570 KB) stays in cache while it is checked, clipped and copied.
const BATCH_ROWS: usize = 1024;

/// How Sift opens LeRobot's parquet files: the schema from the parquet footer alone. The embedded
/// Arrow schema (`ARROW:schema`, a flatbuffer) is not decoded: arrow-ipc 58 panics on a damaged
/// one (the corruption campaign found it), and the parquet schema says all Sift needs.
pub fn reader_options() -> parquet::arrow::arrow_reader::ArrowReaderOptions {
    parquet::arrow::arrow_reader::ArrowReaderOptions::new().with_skip_arrow_metadata(true)
}

/// Whether `path` is a LeRobot dataset folder.
pub fn is_lerobot(path: &Path) -> bool {
    path.join(INFO_FILE).is_file()
}

fn err(path: &Path, field: impl Into<String>, message: impl Into<String>) -> SiftError {
    SiftError::LeRobot {
        path: path.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}

/// One feature of `meta/info.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureInfo {
    /// `dtype`: `float32`, `int64`, `bool`, `video`, `image`, `string`…
    pub dtype: String,
    /// `shape`.
    pub shape: Vec<usize>,
    /// `names`: one per component of a 1-D feature, when given as a list of strings.
    pub names: Vec<String>,
}

impl FeatureInfo {
    /// Whether this is a 1-D float feature (what the observation and the action are made of).
    pub fn is_float_vector(&self) -> bool {
        matches!(self.dtype.as_str(), "float32" | "float64") && self.shape.len() == 1
    }

    /// Number of values per frame of a 1-D feature.
    pub fn width(&self) -> usize {
        self.shape.iter().product()
    }
}

/// `meta/info.json`, the parts Sift reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Info {
    /// The whole document, kept for the writer.
    pub raw: serde_json::Value,
    /// `codebase_version` (`v3.0`).
    pub codebase_version: String,
    /// `fps`.
    pub fps: f64,
    /// `total_episodes`.
    pub total_episodes: usize,
    /// `total_frames`.
    pub total_frames: usize,
    /// `features`, by name.
    pub features: BTreeMap<String, FeatureInfo>,
}

/// Reads and checks `meta/info.json`.
pub fn read_info(root: &Path) -> Result<Info> {
    let path = root.join(INFO_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| SiftError::io(&path, "reading", e))?;
    let raw: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| err(&path, "info.json", format!("not valid JSON: {e}")))?;
    let get = |key: &str| {
        raw.get(key)
            .ok_or_else(|| err(&path, key, "missing from info.json"))
    };
    let codebase_version = get("codebase_version")?
        .as_str()
        .ok_or_else(|| err(&path, "codebase_version", "not a string"))?
        .to_string();
    if !codebase_version.starts_with("v3.") {
        return Err(err(
            &path,
            "codebase_version",
            format!(
                "{codebase_version}: Sift reads LeRobot v3.x (convert older datasets with \
                 lerobot's convert_dataset_v21_to_v30)"
            ),
        ));
    }
    let fps = get("fps")?
        .as_f64()
        .filter(|f| f.is_finite() && *f > 0.0)
        .ok_or_else(|| err(&path, "fps", "not a positive number"))?;
    let count = |key: &str| -> Result<usize> {
        get(key)?
            .as_u64()
            .map(|n| n as usize)
            .ok_or_else(|| err(&path, key, "not a non-negative integer"))
    };
    let total_episodes = count("total_episodes")?;
    let total_frames = count("total_frames")?;
    let mut features = BTreeMap::new();
    let listed = get("features")?
        .as_object()
        .ok_or_else(|| err(&path, "features", "not an object"))?;
    for (name, f) in listed {
        let field = format!("features.{name}");
        let dtype = f
            .get("dtype")
            .and_then(|d| d.as_str())
            .ok_or_else(|| err(&path, format!("{field}.dtype"), "missing or not a string"))?
            .to_string();
        let shape = f
            .get("shape")
            .and_then(|s| s.as_array())
            .ok_or_else(|| err(&path, format!("{field}.shape"), "missing or not a list"))?
            .iter()
            .map(|d| d.as_u64().map(|d| d as usize))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| err(&path, format!("{field}.shape"), "not a list of sizes"))?;
        let names = f
            .get("names")
            .and_then(|n| n.as_array())
            .map(|n| {
                n.iter()
                    .filter_map(|s| s.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        features.insert(
            name.clone(),
            FeatureInfo {
                dtype,
                shape,
                names,
            },
        );
    }
    Ok(Info {
        raw,
        codebase_version,
        fps,
        total_episodes,
        total_frames,
        features,
    })
}

/// The observation features to load: `wanted` as given (each a 1-D float feature), or
/// `observation.state` first and then every other 1-D float `observation.*` by name.
pub fn observation_features(
    path: &Path,
    info: &Info,
    wanted: Option<&[String]>,
) -> Result<Vec<String>> {
    let info_path = path.join(INFO_FILE);
    if let Some(wanted) = wanted {
        if wanted.is_empty() {
            return Err(err(&info_path, "obs-features", "no feature named"));
        }
        for name in wanted {
            let f = info.features.get(name).ok_or_else(|| {
                let known: Vec<&str> = info.features.keys().map(String::as_str).collect();
                err(
                    &info_path,
                    format!("features.{name}"),
                    format!("no such feature (the dataset has {})", known.join(", ")),
                )
            })?;
            if INDEX_COLUMNS.contains(&name.as_str()) {
                return Err(err(
                    &info_path,
                    format!("features.{name}"),
                    "an index column of every LeRobot dataset, not an observation",
                ));
            }
            if !f.is_float_vector() {
                return Err(err(
                    &info_path,
                    format!("features.{name}"),
                    format!(
                        "dtype {} with shape {:?}: the observation is made of 1-D float features",
                        f.dtype, f.shape
                    ),
                ));
            }
        }
        return Ok(wanted.to_vec());
    }
    let mut names: Vec<String> = info
        .features
        .iter()
        .filter(|(k, f)| k.starts_with("observation.") && f.is_float_vector())
        .map(|(k, _)| k.clone())
        .collect();
    if let Some(state) = info.features.get("observation.state")
        && !state.is_float_vector()
    {
        return Err(err(
            &info_path,
            "features.observation.state",
            format!(
                "dtype {} with shape {:?}: expected a 1-D float feature",
                state.dtype, state.shape
            ),
        ));
    }
    names.sort_by_key(|k| (k != "observation.state", k.clone()));
    if names.is_empty() {
        return Err(err(
            &info_path,
            "features",
            "no 1-D float observation.* feature to make the observation of",
        ));
    }
    Ok(names)
}

/// The data files, `data/*/*.parquet` in name order (the order of the official loader).
fn data_files(root: &Path) -> Result<Vec<PathBuf>> {
    let data = root.join("data");
    let mut files = Vec::new();
    let chunks = std::fs::read_dir(&data).map_err(|e| SiftError::io(&data, "listing", e))?;
    for chunk in chunks {
        let chunk = chunk
            .map_err(|e| SiftError::io(&data, "listing", e))?
            .path();
        if !chunk.is_dir() {
            continue;
        }
        let inner = std::fs::read_dir(&chunk).map_err(|e| SiftError::io(&chunk, "listing", e))?;
        for f in inner {
            let f = f.map_err(|e| SiftError::io(&chunk, "listing", e))?.path();
            if f.extension().is_some_and(|x| x == "parquet") {
                files.push(f);
            }
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(err(root, "data", "no data/chunk-*/file-*.parquet files"));
    }
    Ok(files)
}

/// Checks that every column chunk the footer describes lies inside the file: the parquet crate
/// asserts (panics) on a negative offset or length, and a chunk past the end is truncation.
fn check_column_chunks(
    path: &Path,
    metadata: &parquet::file::metadata::ParquetMetaData,
    file_len: u64,
) -> Result<()> {
    for (g, group) in metadata.row_groups().iter().enumerate() {
        for column in group.columns() {
            let start = column
                .dictionary_page_offset()
                .unwrap_or(column.data_page_offset());
            let len = column.compressed_size();
            let end = u64::try_from(start)
                .ok()
                .zip(u64::try_from(len).ok())
                .and_then(|(start, len)| start.checked_add(len));
            if end.is_none_or(|end| end > file_len) {
                return Err(err(
                    path,
                    column.column_path().string(),
                    format!(
                        "row group {g}: the column chunk at offset {start}, {len} bytes, lies \
                         outside the file's {file_len} bytes (truncated or corrupt footer)"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Opens a parquet file through the Arrow reader with [`reader_options`], its footer checked
/// ([`check_column_chunks`]) before anything reads a page.
pub fn parquet_builder(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>> {
    let file = File::open(path).map_err(|e| SiftError::io(path, "opening", e))?;
    let file_len = file
        .metadata()
        .map_err(|e| SiftError::io(path, "reading the size of", e))?
        .len();
    let builder = contain_panics(path, || {
        ParquetRecordBatchReaderBuilder::try_new_with_options(file, reader_options())
            .map_err(|e| err(path, "parquet", format!("not a readable parquet file: {e}")))
    })?;
    check_column_chunks(path, builder.metadata(), file_len)?;
    Ok(builder)
}

/// Opens a parquet file for reading the named top-level columns (all of them must exist).
fn open_parquet(
    path: &Path,
    columns: &[&str],
) -> Result<parquet::arrow::arrow_reader::ParquetRecordBatchReader> {
    let builder = parquet_builder(path)?;
    let schema = builder.schema().clone();
    let mut roots = Vec::with_capacity(columns.len());
    for name in columns {
        let i = schema
            .index_of(name)
            .map_err(|_| err(path, *name, "no such column"))?;
        roots.push(i);
    }
    let mask = ProjectionMask::roots(builder.parquet_schema(), roots);
    builder
        .with_projection(mask)
        .with_batch_size(BATCH_ROWS)
        .build()
        .map_err(|e| err(path, "parquet", e.to_string()))
}

/// The values of a 1-D float column (`width` per row), row-major: borrowed from the decoded
/// buffer for float32, converted for float64.
fn float_values<'a>(
    path: &Path,
    name: &str,
    col: &'a ArrayRef,
    width: usize,
) -> Result<std::borrow::Cow<'a, [f32]>> {
    use std::borrow::Cow;
    let bad = |message: String| err(path, name, message);
    if col.null_count() > 0 {
        return Err(bad(format!("{} null values", col.null_count())));
    }
    let n = col.len();
    let (values, start): (&ArrayRef, usize) = match col.data_type() {
        DataType::Float32 | DataType::Float64 if width == 1 => (col, 0),
        DataType::FixedSizeList(_, size) => {
            if *size as usize != width {
                return Err(bad(format!(
                    "{size} values per row, info.json says {width}"
                )));
            }
            let list = col.as_fixed_size_list();
            (list.values(), list.value_offset(0).max(0) as usize)
        }
        DataType::List(_) => {
            let list = col.as_list::<i32>();
            let offsets = list.value_offsets();
            if let Some(row) = offsets
                .windows(2)
                .position(|w| (w[1] - w[0]) as usize != width)
            {
                return Err(bad(format!(
                    "row {row} has {} values, info.json says {width}",
                    offsets[row + 1] - offsets[row]
                )));
            }
            (list.values(), offsets[0].max(0) as usize)
        }
        DataType::LargeList(_) => {
            let list = col.as_list::<i64>();
            let offsets = list.value_offsets();
            if let Some(row) = offsets
                .windows(2)
                .position(|w| (w[1] - w[0]) as usize != width)
            {
                return Err(bad(format!(
                    "row {row} has {} values, info.json says {width}",
                    offsets[row + 1] - offsets[row]
                )));
            }
            (list.values(), offsets[0].max(0) as usize)
        }
        other => {
            return Err(bad(format!(
                "column type {other}: expected float values ({width} per row)"
            )));
        }
    };
    if values.null_count() > 0 {
        return Err(bad(format!("{} null values", values.null_count())));
    }
    let end = start + n * width;
    if values.len() < end {
        return Err(bad(format!(
            "{} values for {n} rows of {width}",
            values.len()
        )));
    }
    match values.data_type() {
        DataType::Float32 => Ok(Cow::Borrowed(
            &values.as_primitive::<Float32Type>().values()[start..end],
        )),
        DataType::Float64 => Ok(Cow::Owned(
            values.as_primitive::<Float64Type>().values()[start..end]
                .iter()
                .map(|&v| v as f32)
                .collect(),
        )),
        other => Err(bad(format!(
            "values of type {other}: the observation and action must be float32 or float64"
        ))),
    }
}

/// Appends an integer column (int64 or int32) to `out`.
fn append_ints(path: &Path, name: &str, col: &ArrayRef, out: &mut Vec<i64>) -> Result<()> {
    if col.null_count() > 0 {
        return Err(err(path, name, format!("{} null values", col.null_count())));
    }
    match col.data_type() {
        DataType::Int64 => out.extend_from_slice(col.as_primitive::<Int64Type>().values()),
        DataType::Int32 => out.extend(
            col.as_primitive::<Int32Type>()
                .values()
                .iter()
                .map(|&v| v as i64),
        ),
        other => {
            return Err(err(
                path,
                name,
                format!("column type {other}: expected integers"),
            ));
        }
    }
    Ok(())
}

/// `batch`'s column `name` (the projection asked for it, so it is there).
fn column<'a>(path: &Path, batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef> {
    batch
        .column_by_name(name)
        .ok_or_else(|| err(path, name, "no such column"))
}

/// String values of a column of strings or lists of strings, per row.
fn strings(path: &Path, name: &str, col: &ArrayRef) -> Result<Vec<Vec<String>>> {
    let one = |a: &ArrayRef, i: usize| -> Option<String> {
        match a.data_type() {
            DataType::Utf8 => Some(a.as_string::<i32>().value(i).to_string()),
            DataType::LargeUtf8 => Some(a.as_string::<i64>().value(i).to_string()),
            DataType::Utf8View => Some(a.as_string_view().value(i).to_string()),
            _ => None,
        }
    };
    let mut rows = Vec::with_capacity(col.len());
    match col.data_type() {
        DataType::List(_) | DataType::LargeList(_) => {
            for i in 0..col.len() {
                let value = if let DataType::List(_) = col.data_type() {
                    col.as_list::<i32>().value(i)
                } else {
                    col.as_list::<i64>().value(i)
                };
                let row = (0..value.len())
                    .map(|j| one(&value, j))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| err(path, name, "expected lists of strings"))?;
                rows.push(row);
            }
        }
        _ => {
            for i in 0..col.len() {
                let s = one(col, i).ok_or_else(|| {
                    err(
                        path,
                        name,
                        format!("column type {}: expected strings", col.data_type()),
                    )
                })?;
                rows.push(vec![s]);
            }
        }
    }
    Ok(rows)
}

/// The task strings by `task_index`, from `meta/tasks.parquet` (pandas writes the strings as the
/// index column beside `task_index`).
fn read_tasks(root: &Path) -> Result<Vec<String>> {
    let path = root.join("meta/tasks.parquet");
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let reader = parquet_builder(&path)?.build().map_err(|e| {
        err(
            &path,
            "parquet",
            format!("not a readable parquet file: {e}"),
        )
    })?;
    let mut by_index: BTreeMap<i64, String> = BTreeMap::new();
    for batch in reader {
        let batch = batch.map_err(|e| err(&path, "parquet", e.to_string()))?;
        let mut index = Vec::new();
        append_ints(
            &path,
            "task_index",
            column(&path, &batch, "task_index")?,
            &mut index,
        )?;
        let schema = batch.schema();
        let text = schema
            .fields()
            .iter()
            .position(|f| {
                matches!(
                    f.data_type(),
                    DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View
                )
            })
            .ok_or_else(|| err(&path, "task", "no column of task strings"))?;
        let names = strings(&path, "task", batch.column(text))?;
        for (i, name) in index.into_iter().zip(names) {
            by_index.insert(i, name.into_iter().next().unwrap_or_default());
        }
    }
    let mut tasks = Vec::with_capacity(by_index.len());
    for (expected, (i, name)) in by_index.into_iter().enumerate() {
        if i != expected as i64 {
            return Err(err(
                &path,
                "task_index",
                format!("task indices are not 0..n: {i} where {expected} was next"),
            ));
        }
        tasks.push(name);
    }
    Ok(tasks)
}

/// One row of `meta/episodes/`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// `episode_index`.
    pub episode_index: i64,
    /// `length` (frames).
    pub length: usize,
    /// `tasks`.
    pub tasks: Vec<String>,
    /// Video segments (`videos/<key>/…` columns).
    pub videos: Vec<VideoSegment>,
}

/// Reads `meta/episodes/*/*.parquet` (without the per-episode stats columns).
pub fn read_episode_rows(root: &Path, video_keys: &[String]) -> Result<Vec<EpisodeRow>> {
    let dir = root.join("meta/episodes");
    let mut files = Vec::new();
    let chunks = std::fs::read_dir(&dir).map_err(|e| SiftError::io(&dir, "listing", e))?;
    for chunk in chunks {
        let chunk = chunk.map_err(|e| SiftError::io(&dir, "listing", e))?.path();
        if let Ok(inner) = std::fs::read_dir(&chunk) {
            for f in inner.flatten() {
                if f.path().extension().is_some_and(|x| x == "parquet") {
                    files.push(f.path());
                }
            }
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(err(&dir, "meta/episodes", "no episodes metadata files"));
    }
    let mut rows = Vec::new();
    for path in &files {
        contain_panics(path, || read_episode_file(path, video_keys, &mut rows))?;
    }
    rows.sort_by_key(|r| r.episode_index);
    Ok(rows)
}

/// Appends the episodes described by one `meta/episodes` file.
fn read_episode_file(path: &Path, video_keys: &[String], rows: &mut Vec<EpisodeRow>) -> Result<()> {
    {
        let mut columns = vec!["episode_index".to_string(), "length".to_string()];
        let has_tasks = parquet_builder(path)?.schema().index_of("tasks").is_ok();
        if has_tasks {
            columns.push("tasks".into());
        }
        for key in video_keys {
            for part in [
                "chunk_index",
                "file_index",
                "from_timestamp",
                "to_timestamp",
            ] {
                columns.push(format!("videos/{key}/{part}"));
            }
        }
        let names: Vec<&str> = columns.iter().map(String::as_str).collect();
        for batch in open_parquet(path, &names)? {
            let batch = batch.map_err(|e| err(path, "parquet", e.to_string()))?;
            let (mut index, mut length) = (Vec::new(), Vec::new());
            append_ints(
                path,
                "episode_index",
                column(path, &batch, "episode_index")?,
                &mut index,
            )?;
            append_ints(path, "length", column(path, &batch, "length")?, &mut length)?;
            let tasks = if has_tasks {
                strings(path, "tasks", column(path, &batch, "tasks")?)?
            } else {
                vec![Vec::new(); batch.num_rows()]
            };
            let mut videos: Vec<Vec<VideoSegment>> = vec![Vec::new(); batch.num_rows()];
            for key in video_keys {
                let (mut chunk, mut file) = (Vec::new(), Vec::new());
                let (mut from, mut to) = (Vec::new(), Vec::new());
                let c = |part: &str| format!("videos/{key}/{part}");
                append_ints(
                    path,
                    &c("chunk_index"),
                    column(path, &batch, &c("chunk_index"))?,
                    &mut chunk,
                )?;
                append_ints(
                    path,
                    &c("file_index"),
                    column(path, &batch, &c("file_index"))?,
                    &mut file,
                )?;
                for (part, out) in [("from_timestamp", &mut from), ("to_timestamp", &mut to)] {
                    // LeRobot stores the segment times as f64: kept exact, not through f32.
                    let col = column(path, &batch, &c(part))?;
                    match col.data_type() {
                        DataType::Float64 if col.null_count() == 0 => {
                            out.extend_from_slice(col.as_primitive::<Float64Type>().values());
                        }
                        _ => out.extend(
                            float_values(path, &c(part), col, 1)?
                                .iter()
                                .map(|&x| f64::from(x)),
                        ),
                    }
                }
                for (i, segs) in videos.iter_mut().enumerate() {
                    segs.push(VideoSegment {
                        key: key.clone(),
                        chunk_index: chunk[i],
                        file_index: file[i],
                        from_timestamp_s: from[i],
                        to_timestamp_s: to[i],
                    });
                }
            }
            for (i, ((episode_index, length), (tasks, videos))) in index
                .into_iter()
                .zip(length)
                .zip(tasks.into_iter().zip(videos))
                .enumerate()
            {
                let length = usize::try_from(length).map_err(|_| {
                    err(path, "length", format!("row {i}: negative length {length}"))
                })?;
                rows.push(EpisodeRow {
                    episode_index,
                    length,
                    tasks,
                    videos,
                });
            }
        }
    }
    Ok(())
}

/// Whether a LeRobot dataset is TriFinger data written by Sift (or shaped like it): then it
/// reads with the TriFinger layout of its observation width.
fn trifinger_layout(info: &Info, obs: &[String]) -> Option<Layout> {
    let robot = info.raw.get("robot_type").and_then(|r| r.as_str())?;
    if !robot.starts_with("trifinger") || obs != ["observation.state"] {
        return None;
    }
    let state = info.features.get("observation.state")?;
    let action = info.features.get("action")?;
    if action.width() != ACTION_DIM {
        return None;
    }
    let task = Layout::task_for_obs_dim(state.width())?;
    // The field order follows the names Sift wrote (an RRC22 source keeps its order); without
    // names, the v1 order.
    let rrc22 = Layout::new(task, LayoutKind::Rrc22);
    if state.names == crate::dataset::layout::component_names(rrc22.features()) {
        return Some(rrc22);
    }
    Some(Layout::new(task, LayoutKind::V1))
}

/// The columns the data pass decodes.
struct Columns<'a> {
    obs: &'a [String],
    widths: &'a [usize],
    obs_dim: usize,
    action_dim: usize,
    reward: Option<&'a str>,
    has_done: bool,
    has_task_index: bool,
    /// The observation bounds to clip to as the rows land (TriFinger layouts), low then high.
    clip: Option<(&'a [f32], &'a [f32])>,
    /// Whether to gather each column's minimum and maximum (a generic layout's bounds).
    bounds: bool,
}

/// What the data pass learns of one file's observations and actions on the way, so that no
/// later pass over memory is needed for the finiteness check and a generic layout's bounds.
struct FileSummary {
    /// The first non-finite observation value (before any clip) and its flat index
    /// (`row * obs_dim + column`) counted from the file's first row.
    first_non_finite: Option<(usize, f32)>,
    obs_bounds: ColumnBounds,
    action_bounds: ColumnBounds,
}

/// Per-column minimum and maximum, NaN ignored (empty where not gathered).
#[derive(Clone)]
struct ColumnBounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

impl ColumnBounds {
    fn new(width: usize) -> Self {
        ColumnBounds {
            low: vec![f32::INFINITY; width],
            high: vec![f32::NEG_INFINITY; width],
        }
    }

    /// Takes in rows of `values`, `width` wide, that are columns `offset..offset + width`.
    fn update(&mut self, values: &[f32], width: usize, offset: usize) {
        let (low, high) = (
            &mut self.low[offset..offset + width],
            &mut self.high[offset..offset + width],
        );
        for row in values.chunks_exact(width) {
            for ((l, h), &v) in low.iter_mut().zip(high.iter_mut()).zip(row) {
                *l = l.min(v);
                *h = h.max(v);
            }
        }
    }

    fn merge(&mut self, other: &ColumnBounds) {
        for (a, &b) in self.low.iter_mut().zip(&other.low) {
            *a = a.min(b);
        }
        for (a, &b) in self.high.iter_mut().zip(&other.high) {
            *a = a.max(b);
        }
    }

    /// The bounds, 0 for a column without a finite value.
    fn finish(mut self) -> (Vec<f32>, Vec<f32>) {
        for (l, h) in self.low.iter_mut().zip(self.high.iter_mut()) {
            if !l.is_finite() || !h.is_finite() {
                *l = 0.0;
                *h = 0.0;
            }
        }
        (self.low, self.high)
    }
}

/// One data file's rows of every array.
struct FileOut<'a> {
    obs: &'a mut [f32],
    actions: &'a mut [f32],
    rewards: &'a mut [f32],
    episode_index: &'a mut [i64],
    frame_index: &'a mut [i64],
    timestamps: &'a mut [f32],
    task_index: &'a mut [i64],
    done: &'a mut [bool],
}

/// Reusable buffers of the column decoder (one set per file: no allocation per batch).
#[derive(Default)]
struct Scratch {
    def: Vec<i16>,
    rep: Vec<i16>,
    f32s: Vec<f32>,
    f64s: Vec<f64>,
    i64s: Vec<i64>,
    i32s: Vec<i32>,
    bools: Vec<bool>,
}

/// The leaf column of top-level field `name` (LeRobot's features have one leaf each).
fn leaf_index(path: &Path, schema: &SchemaDescriptor, name: &str) -> Result<usize> {
    let hits: Vec<usize> = (0..schema.num_columns())
        .filter(|&i| schema.column(i).path().parts().first().map(String::as_str) == Some(name))
        .collect();
    match hits.as_slice() {
        [i] => Ok(*i),
        [] => Err(err(path, name, "no such column")),
        _ => Err(err(path, name, "a nested column with several leaves")),
    }
}

/// Reads `rows` records of `width` values each (`repeated`: stored as lists) from a column
/// reader of any type, through `read` (which appends one batch of records to the scratch
/// buffers and returns how many records, values and levels it read), checking that every record
/// has exactly `width` non-null values.
fn read_leaf(
    path: &Path,
    name: &str,
    (rows, width, repeated): (usize, usize, bool),
    scratch: &mut Scratch,
    mut read: impl FnMut(usize, &mut Scratch) -> parquet::errors::Result<(usize, usize, usize)>,
    mut store: impl FnMut(usize, usize, &mut Scratch) -> Result<()>,
) -> Result<()> {
    let mut done = 0;
    while done < rows {
        scratch.def.clear();
        scratch.rep.clear();
        let want = (rows - done).min(BATCH_ROWS);
        let (records, values, levels) = read(want, scratch).map_err(|e| {
            err(
                path,
                name,
                format!("cannot decode (truncated or corrupt?): {e}"),
            )
        })?;
        if records == 0 {
            return Err(err(
                path,
                name,
                format!("{done} of the row group's {rows} rows decoded (truncated?)"),
            ));
        }
        if values != records * width {
            return Err(err(
                path,
                name,
                format!(
                    "{values} values in {records} rows, expected {width} per row (nulls or \
                     rows of another length)"
                ),
            ));
        }
        if repeated {
            // Each record starts a list (repetition level 0) every `width` values, and no other
            // value does: as many zeros as records, one at each start (the count vectorises).
            let rep = &scratch.rep;
            let starts_ok = levels == values
                && rep.len() == values
                && rep.iter().filter(|&&r| r == 0).count() == records
                && rep.iter().step_by(width).all(|&r| r == 0);
            if !starts_ok {
                return Err(err(
                    path,
                    name,
                    format!("rows of other lengths than {width} values"),
                ));
            }
        } else if width != 1 {
            return Err(err(
                path,
                name,
                format!("one value per row, info.json says {width}"),
            ));
        }
        store(done, records, scratch)?;
        done += records;
    }
    Ok(())
}

/// Decodes one data file into its slices of the arrays, from the column chunks directly (no
/// Arrow arrays in between: the values land in reused buffers and are copied once). The
/// finiteness check, the clip and the bounds run on each batch while it is in cache.
/// `metadata` is the footer the row count came from (parsed and checked once, in
/// [`parquet_builder`]).
fn decode_file(
    path: &Path,
    metadata: &parquet::file::metadata::ParquetMetaData,
    spec: &Columns<'_>,
    out: FileOut<'_>,
) -> Result<FileSummary> {
    use parquet::column::reader::ColumnReader;
    use parquet::file::reader::RowGroupReader;
    use parquet::file::serialized_reader::SerializedRowGroupReader;
    let (d, w) = (spec.obs_dim, spec.action_dim);
    let file = File::open(path).map_err(|e| SiftError::io(path, "opening", e))?;
    // The file is mapped, not read: parquet then slices each column chunk out of the map
    // instead of reading it into a fresh buffer (tens of thousands of them in a file that
    // LeRobot's writer cut into one row group per episode), and `populate` maps the pages in
    // one call instead of one fault each (docs/PERFORMANCE.md "LeRobot v3.0").
    // SAFETY: a read-only private map of a file Sift never writes in place (its writers write a
    // temporary and rename it, so a dataset replaced while mapped keeps its old inode). The
    // bytes are only read through `Bytes`, which keeps the map alive as long as any slice of
    // it; the one hazard left is another program truncating the file while it is read (a
    // SIGBUS, as for any mapped reader, LMDB's included).
    #[allow(unsafe_code)]
    let map = unsafe { memmap2::MmapOptions::new().populate().map(&file) }
        .map_err(|e| SiftError::io(path, "mapping", e))?;
    // Row groups are read against the footer already parsed; a file changed since then fails
    // as a chunk past the end of the map (an error) or inside `contain_panics`.
    let data = std::sync::Arc::new(bytes::Bytes::from_owner(map));
    let properties =
        std::sync::Arc::new(parquet::file::properties::ReaderProperties::builder().build());
    let schema = metadata.file_metadata().schema_descr_ptr();
    let leaf = |name: &str| leaf_index(path, &schema, name);
    let mut scratch = Scratch::default();
    let mut row = 0usize;
    let mut first_non_finite: Option<(usize, f32)> = None;
    let bounds_width = |w: usize| if spec.bounds { w } else { 0 };
    let mut obs_bounds = ColumnBounds::new(bounds_width(d));
    let mut action_bounds = ColumnBounds::new(bounds_width(w));
    for g in 0..metadata.num_row_groups() {
        let group = SerializedRowGroupReader::new(
            data.clone(),
            metadata.row_group(g),
            None,
            properties.clone(),
        )
        .map_err(|e| err(path, "parquet", format!("row group {g}: {e}")))?;
        let rows = usize::try_from(group.metadata().num_rows())
            .map_err(|_| err(path, "parquet", "a negative row count"))?;
        if row + rows > out.rewards.len() {
            return Err(err(
                path,
                "parquet",
                "more rows than the file's footer announces",
            ));
        }
        let column = |name: &str| -> Result<(ColumnReader, bool)> {
            let i = leaf(name)?;
            let repeated = schema.column(i).max_rep_level() > 0;
            let r = group
                .get_column_reader(i)
                .map_err(|e| err(path, name, format!("cannot open the column: {e}")))?;
            Ok((r, repeated))
        };
        // Floats of one feature: (row offset within the group, records) -> the destination.
        let floats = |name: &str,
                      width: usize,
                      scratch: &mut Scratch,
                      store: &mut dyn FnMut(usize, usize, &mut [f32])|
         -> Result<()> {
            match column(name)? {
                (ColumnReader::FloatColumnReader(mut r), repeated) => read_leaf(
                    path,
                    name,
                    (rows, width, repeated),
                    scratch,
                    |n, s| {
                        s.f32s.clear();
                        r.read_records(
                            n,
                            Some(&mut s.def),
                            repeated.then_some(&mut s.rep),
                            &mut s.f32s,
                        )
                    },
                    |at, n, s| {
                        store(at, n, &mut s.f32s);
                        Ok(())
                    },
                ),
                (ColumnReader::DoubleColumnReader(mut r), repeated) => {
                    let mut converted = Vec::new();
                    read_leaf(
                        path,
                        name,
                        (rows, width, repeated),
                        scratch,
                        |n, s| {
                            s.f64s.clear();
                            r.read_records(
                                n,
                                Some(&mut s.def),
                                repeated.then_some(&mut s.rep),
                                &mut s.f64s,
                            )
                        },
                        |at, n, s| {
                            converted.clear();
                            converted.extend(s.f64s.iter().map(|&v| v as f32));
                            store(at, n, &mut converted);
                            Ok(())
                        },
                    )
                }
                _ => Err(err(
                    path,
                    name,
                    "not a float column: the observation, action, reward and timestamp are \
                     float32 or float64",
                )),
            }
        };
        // The observation: each feature's values go to its columns of every row.
        let mut offset = 0;
        for (name, &fw) in spec.obs.iter().zip(spec.widths) {
            let block = &mut out.obs[row * d..(row + rows) * d];
            floats(name, fw, &mut scratch, &mut |at, n, values| {
                if first_non_finite.is_none()
                    && crate::dataset::any_non_finite(values)
                    && let Some(i) = values.iter().position(|v| !v.is_finite())
                {
                    first_non_finite = Some(((row + at + i / fw) * d + offset + i % fw, values[i]));
                }
                if spec.bounds {
                    obs_bounds.update(values, fw, offset);
                }
                if let Some((low, high)) = spec.clip {
                    crate::dataset::clamp_rows(
                        values,
                        &low[offset..offset + fw],
                        &high[offset..offset + fw],
                    );
                }
                let dst = &mut block[at * d..(at + n) * d];
                if fw == d {
                    dst.copy_from_slice(values);
                } else {
                    for (dst, src) in dst.chunks_exact_mut(d).zip(values.chunks_exact(fw)) {
                        dst[offset..offset + fw].copy_from_slice(src);
                    }
                }
            })?;
            offset += fw;
        }
        let actions = &mut out.actions[row * w..(row + rows) * w];
        floats("action", w, &mut scratch, &mut |at, n, v| {
            if spec.bounds {
                action_bounds.update(v, w, 0);
            }
            actions[at * w..(at + n) * w].copy_from_slice(v);
        })?;
        if let Some(name) = spec.reward {
            let rewards = &mut out.rewards[row..row + rows];
            floats(name, 1, &mut scratch, &mut |at, n, v| {
                rewards[at..at + n].copy_from_slice(v);
            })?;
        }
        let timestamps = &mut out.timestamps[row..row + rows];
        floats("timestamp", 1, &mut scratch, &mut |at, n, v| {
            timestamps[at..at + n].copy_from_slice(v);
        })?;
        let ints = |name: &str, dst: &mut [i64], scratch: &mut Scratch| -> Result<()> {
            match column(name)? {
                (ColumnReader::Int64ColumnReader(mut r), false) => read_leaf(
                    path,
                    name,
                    (rows, 1, false),
                    scratch,
                    |n, s| {
                        s.i64s.clear();
                        r.read_records(n, Some(&mut s.def), None, &mut s.i64s)
                    },
                    |at, n, s| {
                        dst[at..at + n].copy_from_slice(&s.i64s);
                        Ok(())
                    },
                ),
                (ColumnReader::Int32ColumnReader(mut r), false) => read_leaf(
                    path,
                    name,
                    (rows, 1, false),
                    scratch,
                    |n, s| {
                        s.i32s.clear();
                        r.read_records(n, Some(&mut s.def), None, &mut s.i32s)
                    },
                    |at, n, s| {
                        for (d, &v) in dst[at..at + n].iter_mut().zip(&s.i32s) {
                            *d = i64::from(v);
                        }
                        Ok(())
                    },
                ),
                _ => Err(err(path, name, "not a column of integers")),
            }
        };
        ints(
            "episode_index",
            &mut out.episode_index[row..row + rows],
            &mut scratch,
        )?;
        ints(
            "frame_index",
            &mut out.frame_index[row..row + rows],
            &mut scratch,
        )?;
        if spec.has_task_index {
            ints(
                "task_index",
                &mut out.task_index[row..row + rows],
                &mut scratch,
            )?;
        }
        if spec.has_done {
            let dst = &mut out.done[row..row + rows];
            match column("next.done")? {
                (ColumnReader::BoolColumnReader(mut r), repeated) => read_leaf(
                    path,
                    "next.done",
                    (rows, 1, repeated),
                    &mut scratch,
                    |n, s| {
                        s.bools.clear();
                        r.read_records(
                            n,
                            Some(&mut s.def),
                            repeated.then_some(&mut s.rep),
                            &mut s.bools,
                        )
                    },
                    |at, n, s| {
                        dst[at..at + n].copy_from_slice(&s.bools);
                        Ok(())
                    },
                )?,
                _ => return Err(err(path, "next.done", "not a column of booleans")),
            }
        }
        row += rows;
    }
    if row != out.rewards.len() {
        return Err(err(
            path,
            "parquet",
            format!(
                "{row} rows in the row groups, the footer announces {}",
                out.rewards.len()
            ),
        ));
    }
    Ok(FileSummary {
        first_non_finite,
        obs_bounds,
        action_bounds,
    })
}

/// Reads a LeRobot v3.0 dataset folder.
pub fn read(root: &Path, options: &ReadOptions) -> Result<Dataset> {
    contain_panics(root, || read_unguarded(root, options))
}

thread_local! {
    /// How many [`contain_panics`] calls are running on this thread.
    static CONTAINING: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Whether a panic on this thread now would be caught by [`contain_panics`] and reported as an
/// error: a panic hook at the program's edge can then stay quiet instead of printing a message
/// that looks like a crash before the clean error.
pub fn panic_is_contained() -> bool {
    CONTAINING.with(|c| c.get() > 0)
}

/// Runs `f`, turning a panic inside it into an error that names `path`. The parquet crate
/// (58) still asserts on some damaged files (a data page that claims dictionary encoding in a
/// column chunk without a dictionary; an Arrow buffer shorter than its page says): a damaged
/// file must be refused, never bring the program down. Only reads go through here, so nothing
/// half-done outlives the panic (the arrays it filled are dropped with it).
pub fn contain_panics<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    /// Counts this call in `CONTAINING` until dropped, unwinding included.
    struct Containing;
    impl Drop for Containing {
        fn drop(&mut self) {
            CONTAINING.with(|c| c.set(c.get().saturating_sub(1)));
        }
    }
    CONTAINING.with(|c| c.set(c.get() + 1));
    let guard = Containing;
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    drop(guard);
    outcome.unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        Err(err(
            path,
            "parquet",
            format!("the parquet decoder failed on a damaged file: {message}"),
        ))
    })
}

fn read_unguarded(root: &Path, options: &ReadOptions) -> Result<Dataset> {
    let info = read_info(root)?;
    let info_path = root.join(INFO_FILE);
    let obs_names = observation_features(root, &info, options.obs_features.as_deref())?;
    let action = info.features.get("action").ok_or_else(|| {
        err(
            &info_path,
            "features.action",
            "missing: Sift needs an action",
        )
    })?;
    if !action.is_float_vector() {
        return Err(err(
            &info_path,
            "features.action",
            format!(
                "dtype {} with shape {:?}: expected a 1-D float feature",
                action.dtype, action.shape
            ),
        ));
    }
    let reward = info
        .features
        .get("next.reward")
        .map(|r| {
            if matches!(r.dtype.as_str(), "float32" | "float64") && r.width() == 1 {
                Ok("next.reward".to_string())
            } else {
                Err(err(
                    &info_path,
                    "features.next.reward",
                    format!(
                        "dtype {} with shape {:?}: expected one float per frame",
                        r.dtype, r.shape
                    ),
                ))
            }
        })
        .transpose()?;
    for required in ["episode_index", "frame_index", "timestamp"] {
        if !info.features.contains_key(required) {
            return Err(err(
                &info_path,
                format!("features.{required}"),
                "missing (every LeRobot dataset has it)",
            ));
        }
    }
    let has_done = info.features.contains_key("next.done");
    let has_task_index = info.features.contains_key("task_index");
    let widths: Vec<usize> = obs_names.iter().map(|n| info.features[n].width()).collect();
    let obs_dim: usize = widths.iter().sum();
    let action_dim = action.width();
    if obs_dim == 0 || action_dim == 0 {
        return Err(err(
            &info_path,
            "features",
            "an observation or action of width 0",
        ));
    }

    let files = data_files(root)?;
    // Rows per file from the footers, so that every file decodes straight into its own slice
    // of the arrays, the files side by side on the pool.
    let mut file_rows = Vec::with_capacity(files.len());
    let mut footers = Vec::with_capacity(files.len());
    for path in &files {
        let builder = parquet_builder(path)?;
        footers.push(builder.metadata().clone());
        let rows = usize::try_from(builder.metadata().file_metadata().num_rows())
            .map_err(|_| err(path, "parquet", "a negative row count"))?;
        file_rows.push(rows);
    }
    let n: usize = file_rows.iter().sum();
    if n != info.total_frames {
        return Err(err(
            &info_path,
            "total_frames",
            format!("{} but data/ holds {n} frames", info.total_frames),
        ));
    }
    super::check_memory(root, n, obs_dim)?;
    let mut obs = super::alloc::<f32>(root, "observations", n * obs_dim)?;
    let mut actions = super::alloc::<f32>(root, "actions", n * action_dim)?;
    let mut rewards = super::alloc::<f32>(root, "rewards", n)?;
    let mut episode_index = super::alloc::<i64>(root, "episode_index", n)?;
    let mut frame_index = super::alloc::<i64>(root, "frame_index", n)?;
    let mut timestamps = super::alloc::<f32>(root, "timestamp", n)?;
    let mut task_index = super::alloc::<i64>(root, "task_index", n)?;
    let mut done = vec![false; if has_done { n } else { 0 }];

    // A full load checks, clips and bounds the rows as they are decoded; a partial load does
    // it on the rows it keeps (values outside the range must neither fail nor bound the load).
    let trifinger = trifinger_layout(&info, &obs_names);
    let fused = options
        .episodes
        .as_ref()
        .is_none_or(|range| *range == (0..info.total_episodes));
    let clip_bounds = trifinger
        .as_ref()
        .filter(|_| options.clip)
        .map(Layout::obs_bounds);
    let spec = Columns {
        obs: &obs_names,
        widths: &widths,
        obs_dim,
        action_dim,
        reward: reward.as_deref(),
        has_done,
        has_task_index,
        clip: clip_bounds
            .as_ref()
            .filter(|_| fused)
            .map(|(low, high)| (low.as_slice(), high.as_slice())),
        bounds: fused && trifinger.is_none(),
    };
    let summaries = {
        let mut outs = Vec::with_capacity(files.len());
        let (mut o, mut a, mut r) = (&mut obs[..], &mut actions[..], &mut rewards[..]);
        let (mut e, mut f, mut t) = (
            &mut episode_index[..],
            &mut frame_index[..],
            &mut timestamps[..],
        );
        let (mut k, mut dn) = (&mut task_index[..], &mut done[..]);
        for &rows in &file_rows {
            let take_done = if has_done { rows } else { 0 };
            let (o1, o2) = o.split_at_mut(rows * obs_dim);
            let (a1, a2) = a.split_at_mut(rows * action_dim);
            let (r1, r2) = r.split_at_mut(rows);
            let (e1, e2) = e.split_at_mut(rows);
            let (f1, f2) = f.split_at_mut(rows);
            let (t1, t2) = t.split_at_mut(rows);
            let (k1, k2) = k.split_at_mut(rows);
            let (d1, d2) = dn.split_at_mut(take_done);
            outs.push(FileOut {
                obs: o1,
                actions: a1,
                rewards: r1,
                episode_index: e1,
                frame_index: f1,
                timestamps: t1,
                task_index: k1,
                done: d1,
            });
            (o, a, r, e, f, t, k, dn) = (o2, a2, r2, e2, f2, t2, k2, d2);
        }
        use rayon::prelude::*;
        outs.into_par_iter()
            .zip(files.par_iter())
            .zip(footers.par_iter())
            .map(|((out, path), footer)| {
                contain_panics(path, || decode_file(path, footer, &spec, out))
            })
            .collect::<Result<Vec<FileSummary>>>()?
    };
    // Which file each row came from: the files tile the rows in order.
    let mut file_of_row_start: Vec<(usize, usize)> = Vec::with_capacity(files.len());
    let mut row = 0;
    for (fi, &rows) in file_rows.iter().enumerate() {
        file_of_row_start.push((row, fi));
        row += rows;
    }

    if n == 0 {
        return Err(SiftError::Empty {
            path: root.to_path_buf(),
            what: "no frames in data/".into(),
        });
    }

    // Episodes: contiguous runs of episode_index, 0, 1, 2… in order, frame_index 0..len.
    let mut episodes = Vec::new();
    let mut episode_file = Vec::new();
    let mut start = 0;
    let mut next_file = 0;
    while start < n {
        let e = episode_index[start];
        if e != episodes.len() as i64 {
            let message = if e < episodes.len() as i64 {
                format!(
                    "episode {e} appears again at frame {start} (rows must be in episode order)"
                )
            } else {
                format!(
                    "episode {} is missing: frame {start} belongs to episode {e}",
                    episodes.len()
                )
            };
            return Err(err(root, "episode_index", message));
        }
        let mut end = start;
        while end < n && episode_index[end] == e {
            if frame_index[end] != (end - start) as i64 {
                return Err(err(
                    root,
                    "frame_index",
                    format!(
                        "episode {e}: frame {} has frame_index {}, expected {} (frames must be \
                         contiguous from 0)",
                        end,
                        frame_index[end],
                        end - start
                    ),
                ));
            }
            end += 1;
        }
        while next_file + 1 < file_of_row_start.len() && file_of_row_start[next_file + 1].0 <= start
        {
            next_file += 1;
        }
        episodes.push(Episode {
            start,
            len: end - start,
        });
        episode_file.push(file_of_row_start[next_file].1);
        start = end;
    }
    if episodes.len() != info.total_episodes {
        return Err(err(
            &info_path,
            "total_episodes",
            format!(
                "{} but data/ holds {} episodes",
                info.total_episodes,
                episodes.len()
            ),
        ));
    }

    let video_keys: Vec<String> = info
        .features
        .iter()
        .filter(|(_, f)| f.dtype == "video")
        .map(|(k, _)| k.clone())
        .collect();
    let rows = read_episode_rows(root, &video_keys)?;
    if rows.len() != episodes.len() {
        return Err(err(
            &root.join("meta/episodes"),
            "episode_index",
            format!(
                "{} episodes described, data/ holds {}",
                rows.len(),
                episodes.len()
            ),
        ));
    }
    let tasks = contain_panics(&root.join("meta/tasks.parquet"), || read_tasks(root))?;
    let mut meta_episodes = Vec::with_capacity(episodes.len());
    for (i, (row, ep)) in rows.into_iter().zip(&episodes).enumerate() {
        if row.episode_index != i as i64 || row.length != ep.len {
            return Err(err(
                &root.join("meta/episodes"),
                "length",
                format!(
                    "episode {} is described with {} frames, data/ holds episode {i} with {}",
                    row.episode_index, row.length, ep.len
                ),
            ));
        }
        meta_episodes.push(LeRobotEpisode {
            episode_index: row.episode_index,
            tasks: row.tasks,
            length: ep.len,
            data_file: episode_file[i],
            videos: row.videos,
        });
    }

    // A partial load keeps whole episodes of the range.
    let (first_episode, first_row, partial) = match &options.episodes {
        Some(range) if *range != (0..episodes.len()) => {
            if range.start >= range.end || range.end > episodes.len() {
                return Err(SiftError::InvalidArgument(format!(
                    "episodes {}..{} are not within the dataset's 0..{}",
                    range.start,
                    range.end,
                    episodes.len()
                )));
            }
            let lo = episodes[range.start].start;
            let hi = episodes[range.end - 1].start + episodes[range.end - 1].len;
            obs.truncate(hi * obs_dim);
            obs.drain(..lo * obs_dim);
            actions.truncate(hi * action_dim);
            actions.drain(..lo * action_dim);
            for v in [&mut rewards, &mut timestamps] {
                v.truncate(hi);
                v.drain(..lo);
            }
            for v in [&mut frame_index, &mut task_index] {
                v.truncate(hi);
                v.drain(..lo);
            }
            if has_done {
                done.truncate(hi);
                done.drain(..lo);
            }
            episodes = episodes[range.clone()]
                .iter()
                .map(|e| Episode {
                    start: e.start - lo,
                    len: e.len,
                })
                .collect();
            meta_episodes = meta_episodes[range.clone()].to_vec();
            (range.start, lo, true)
        }
        _ => (0, 0, false),
    };

    let layout = match trifinger {
        Some(layout) => layout,
        None => {
            let named = |name: &String| {
                let f = &info.features[name];
                (name.clone(), f.width(), f.names.clone())
            };
            let (obs_bounds, action_bounds) = if fused {
                let mut obs_bounds = ColumnBounds::new(obs_dim);
                let mut action_bounds = ColumnBounds::new(action_dim);
                for s in &summaries {
                    obs_bounds.merge(&s.obs_bounds);
                    action_bounds.merge(&s.action_bounds);
                }
                (obs_bounds.finish(), action_bounds.finish())
            } else {
                (
                    column_bounds(&obs, obs_dim),
                    column_bounds(&actions, action_dim),
                )
            };
            Layout::generic(
                obs_names.iter().map(named).collect(),
                vec![named(&"action".to_string())],
                obs_bounds,
                action_bounds,
            )
        }
    };
    let non_finite = if fused {
        // The files tile the rows in order: the first file with one holds the first.
        summaries
            .iter()
            .zip(&file_of_row_start)
            .find_map(|(s, &(start, _))| {
                s.first_non_finite
                    .map(|(i, value)| (start + i / obs_dim, i % obs_dim, value))
            })
    } else {
        crate::dataset::first_non_finite(&obs, obs_dim)
    };
    if !options.allow_non_finite
        && let Some((row, col, value)) = non_finite
    {
        return Err(SiftError::NonFinite {
            path: root.to_path_buf(),
            array: "observation".into(),
            row: row + first_row,
            col,
            value,
            field: layout
                .features()
                .iter()
                .find(|f| f.range.contains(&col))
                .map(|f| format!(" ({})", f.name))
                .unwrap_or_default(),
        });
    }
    if !fused && clip_bounds.is_some() {
        crate::dataset::clip_rows(&layout, &mut obs);
    }
    let n = rewards.len();
    let mut timeouts = vec![false; n];
    for ep in &episodes {
        timeouts[ep.last()] = true;
    }
    let origin = Origin {
        path: root.to_path_buf(),
        format: FORMAT_NAME,
        first_episode,
        first_row,
        partial,
        chunk_rows: None,
    };
    let meta = LeRobotMeta {
        root: root.to_path_buf(),
        info: info.raw.clone(),
        fps: info.fps,
        obs_features: obs_names,
        action_feature: "action".into(),
        reward_feature: reward,
        tasks,
        episodes: meta_episodes,
        data_files: files
            .iter()
            .map(|f| f.strip_prefix(root).unwrap_or(f).to_path_buf())
            .collect(),
        timestamps_s: timestamps,
        frame_index,
        task_index,
        done: has_done.then_some(done),
        stats: read_stats(root)?,
    };
    Ok(Dataset::new(layout, obs, actions, rewards, timeouts, episodes, origin)?.with_lerobot(meta))
}

/// `meta/stats.json`, where there is one.
fn read_stats(root: &Path) -> Result<Option<serde_json::Value>> {
    let path = root.join("meta/stats.json");
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| SiftError::io(&path, "reading", e))?;
    let stats = serde_json::from_str(&text)
        .map_err(|e| err(&path, "stats.json", format!("not valid JSON: {e}")))?;
    Ok(Some(stats))
}

/// Per-column minimum and maximum of row-major values (NaN ignored; 0 for a column of NaN).
fn column_bounds(values: &[f32], width: usize) -> (Vec<f32>, Vec<f32>) {
    use rayon::prelude::*;
    let init = || (vec![f32::INFINITY; width], vec![f32::NEG_INFINITY; width]);
    let (mut low, mut high) = values
        .par_chunks(width * 4096)
        .fold(init, |(mut lo, mut hi), block| {
            for row in block.chunks_exact(width) {
                for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                    *l = l.min(v);
                    *h = h.max(v);
                }
            }
            (lo, hi)
        })
        .reduce(init, |(mut a, mut b), (c, d)| {
            for (x, y) in a.iter_mut().zip(c) {
                *x = x.min(y);
            }
            for (x, y) in b.iter_mut().zip(d) {
                *x = x.max(y);
            }
            (a, b)
        });
    for (l, h) in low.iter_mut().zip(high.iter_mut()) {
        if !l.is_finite() || !h.is_finite() {
            *l = 0.0;
            *h = 0.0;
        }
    }
    (low, high)
}
