//! LeRobot v3.0 export: a subset of episodes as a LeRobot dataset folder that the official
//! `LeRobotDataset` loads.
//!
//! Two paths, one layout on disk (`meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
//! `meta/episodes/chunk-000/file-000.parquet`, `data/chunk-*/file-*.parquet`, `videos/`):
//! - **from a LeRobot source**: every data file that holds a selected episode is rewritten with
//!   its rows only (every column the source has, loaded or not), `episode_index` and `index`
//!   renumbered; the episodes' metadata rows are kept with their data references renumbered and
//!   their per-episode statistics (those of the two renumbered columns recomputed); the video
//!   files that hold a selected episode are copied as they are, so each episode keeps its
//!   from/to timestamps and nothing is re-encoded; `stats.json` is aggregated from the kept
//!   episodes the way LeRobot aggregates (count-weighted means, pooled variances);
//! - **from the arrays** (TriFinger v1/RRC22/MCAP data, or any TriFinger data with its rotated
//!   copies): `observation.state`, `action`, `next.reward`, `next.done` (true at each episode's
//!   last frame) and the index columns, with per-episode statistics computed here.
//!
//! The whole folder is written under a temporary name and renamed into place.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, LargeStringArray,
    RecordBatch,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{Value, json};

use crate::dataset::lerobot::LeRobotMeta;
use crate::dataset::{Dataset, RowSource, Task};
use crate::error::{Result, SiftError};
use crate::formats::lerobot::reader_options;
use crate::formats::{Overwrite, ProgressFn, atomic};

/// Frames per second of TriFinger data (20 ms steps, TRIFINGER.md section 1).
pub const TRIFINGER_FPS: f64 = 50.0;
/// Data files are cut at episode boundaries past this many bytes of row data (LeRobot's
/// default `data_files_size_in_mb`).
const DATA_FILE_BYTES: usize = 100 << 20;
/// Data files per chunk folder (LeRobot's default `chunks_size`).
const CHUNK_FILES: usize = 1000;
/// The quantiles LeRobot's statistics carry.
const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

fn err(path: &Path, field: impl Into<String>, message: impl Into<String>) -> SiftError {
    SiftError::LeRobot {
        path: path.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}

fn write_error(path: &Path, e: impl std::fmt::Display) -> SiftError {
    SiftError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The relative path of data or metadata file `n` (chunk `n / 1000`, file `n % 1000`).
fn chunk_file(dir: &str, n: usize, ext: &str) -> (PathBuf, i64, i64) {
    let (chunk, file) = (n / CHUNK_FILES, n % CHUNK_FILES);
    (
        PathBuf::from(format!("{dir}/chunk-{chunk:03}/file-{file:03}.{ext}")),
        chunk as i64,
        file as i64,
    )
}

/// Snappy (LeRobot's and pyarrow's default), without dictionary pages: the float columns never
/// repeat, and a dictionary that overflows falls back to plain pages anyway, after costing the
/// writer and the reader a dictionary pass.
fn writer_properties() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_dictionary_enabled(false)
        .build()
}

/// Writes `batches` (one schema) to `root/rel` as one parquet file.
fn write_parquet(
    root: &Path,
    rel: &Path,
    schema: Arc<Schema>,
    batches: &[RecordBatch],
) -> Result<()> {
    let path = root.join(rel);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| SiftError::io(dir, "creating", e))?;
    }
    let file = File::create(&path).map_err(|e| SiftError::io(&path, "creating", e))?;
    let mut writer = ArrowWriter::try_new(file, schema, Some(writer_properties()))
        .map_err(|e| write_error(&path, e))?;
    for b in batches {
        writer.write(b).map_err(|e| write_error(&path, e))?;
    }
    writer.close().map_err(|e| write_error(&path, e))?;
    Ok(())
}

fn write_json_file(root: &Path, rel: &str, value: &Value) -> Result<()> {
    let path = root.join(rel);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| SiftError::io(dir, "creating", e))?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|e| write_error(&path, e))?;
    std::fs::write(&path, text + "\n").map_err(|e| SiftError::io(&path, "writing", e))
}

/// Per-component statistics of one feature over one episode, in LeRobot's keys.
#[derive(Debug, Clone, PartialEq)]
struct Stats {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    count: u64,
    quantiles: Vec<Vec<f64>>,
}

/// Statistics of row-major `values` (`width` per row).
fn stats_of(values: &[f64], width: usize) -> Stats {
    let n = values.len() / width.max(1);
    let mut s = Stats {
        min: vec![f64::INFINITY; width],
        max: vec![f64::NEG_INFINITY; width],
        mean: vec![0.0; width],
        std: vec![0.0; width],
        count: n as u64,
        quantiles: vec![vec![0.0; width]; QUANTILES.len()],
    };
    let mut column = Vec::with_capacity(n);
    for j in 0..width {
        column.clear();
        column.extend(values.iter().skip(j).step_by(width).copied());
        let mean = column.iter().sum::<f64>() / n.max(1) as f64;
        let var = column.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n.max(1) as f64;
        s.mean[j] = mean;
        s.std[j] = var.sqrt();
        column.sort_by(f64::total_cmp);
        s.min[j] = column.first().copied().unwrap_or(0.0);
        s.max[j] = column.last().copied().unwrap_or(0.0);
        for (k, &(_, q)) in QUANTILES.iter().enumerate() {
            // Linear interpolation between the order statistics (numpy's default).
            let pos = q * (n.saturating_sub(1)) as f64;
            let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
            let (a, b) = (
                column.get(lo).copied().unwrap_or(0.0),
                column.get(hi).copied().unwrap_or(0.0),
            );
            s.quantiles[k][j] = a + (b - a) * (pos - lo as f64);
        }
    }
    s
}

/// Numbers of a nested JSON array, depth first.
fn flatten(v: &Value, out: &mut Vec<f64>) {
    match v {
        Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
        Value::Number(n) => out.push(n.as_f64().unwrap_or(0.0)),
        _ => {}
    }
}

/// `values` in the nesting of `template`.
fn nest(template: &Value, values: &mut impl Iterator<Item = f64>) -> Value {
    match template {
        Value::Array(a) => Value::Array(a.iter().map(|x| nest(x, values)).collect()),
        Value::Number(_) => json!(values.next().unwrap_or(0.0)),
        other => other.clone(),
    }
}

/// Aggregates per-episode statistics of one feature as LeRobot's `aggregate_feature_stats`
/// does: min of mins, max of maxes, count-weighted mean, pooled variance, count-weighted
/// quantiles.
fn aggregate(episodes: &[&serde_json::Map<String, Value>]) -> Value {
    let Some(first) = episodes.first() else {
        return Value::Null;
    };
    let get = |e: &serde_json::Map<String, Value>, key: &str| {
        let mut v = Vec::new();
        if let Some(x) = e.get(key) {
            flatten(x, &mut v);
        }
        v
    };
    let counts: Vec<f64> = episodes
        .iter()
        .map(|e| get(e, "count").first().copied().unwrap_or(0.0))
        .collect();
    let total: f64 = counts.iter().sum();
    let width = get(first, "mean").len();
    let mut mean = vec![0.0; width];
    for (e, &c) in episodes.iter().zip(&counts) {
        for (m, v) in mean.iter_mut().zip(get(e, "mean")) {
            *m += v * c / total.max(1.0);
        }
    }
    let mut var = vec![0.0; width];
    for (e, &c) in episodes.iter().zip(&counts) {
        let (m, s) = (get(e, "mean"), get(e, "std"));
        for j in 0..width.min(m.len()).min(s.len()) {
            let d = m[j] - mean[j];
            var[j] += (s[j] * s[j] + d * d) * c / total.max(1.0);
        }
    }
    let fold = |key: &str, pick: fn(f64, f64) -> f64, init: f64| {
        let mut acc = vec![init; width];
        for e in episodes {
            for (a, v) in acc.iter_mut().zip(get(e, key)) {
                *a = pick(*a, v);
            }
        }
        acc
    };
    let template = |key: &str| first.get(key).cloned().unwrap_or(Value::Null);
    let mut out = serde_json::Map::new();
    out.insert(
        "min".into(),
        nest(
            &template("min"),
            &mut fold("min", f64::min, f64::INFINITY).into_iter(),
        ),
    );
    out.insert(
        "max".into(),
        nest(
            &template("max"),
            &mut fold("max", f64::max, f64::NEG_INFINITY).into_iter(),
        ),
    );
    out.insert(
        "mean".into(),
        nest(&template("mean"), &mut mean.into_iter()),
    );
    out.insert(
        "std".into(),
        nest(&template("std"), &mut var.into_iter().map(f64::sqrt)),
    );
    out.insert("count".into(), json!([total as u64]));
    for (q, _) in QUANTILES {
        if episodes.iter().all(|e| e.contains_key(q)) {
            let mut acc = vec![0.0; width];
            for (e, &c) in episodes.iter().zip(&counts) {
                for (a, v) in acc.iter_mut().zip(get(e, q)) {
                    *a += v * c / total.max(1.0);
                }
            }
            out.insert(q.into(), nest(&template(q), &mut acc.into_iter()));
        }
    }
    Value::Object(out)
}

/// Row `i` of an arrow array as JSON (lists nest, numbers are numbers).
fn json_at(a: &dyn Array, i: usize) -> Value {
    match a.data_type() {
        DataType::List(_) => {
            let l = a.as_list::<i32>().value(i);
            Value::Array((0..l.len()).map(|j| json_at(l.as_ref(), j)).collect())
        }
        DataType::LargeList(_) => {
            let l = a.as_list::<i64>().value(i);
            Value::Array((0..l.len()).map(|j| json_at(l.as_ref(), j)).collect())
        }
        DataType::FixedSizeList(_, _) => {
            let l = a.as_fixed_size_list().value(i);
            Value::Array((0..l.len()).map(|j| json_at(l.as_ref(), j)).collect())
        }
        DataType::Float64 => json!(a.as_primitive::<Float64Type>().value(i)),
        DataType::Float32 => json!(a.as_primitive::<Float32Type>().value(i) as f64),
        DataType::Int64 => json!(a.as_primitive::<Int64Type>().value(i)),
        DataType::Int32 => json!(a.as_primitive::<Int32Type>().value(i)),
        _ => Value::Null,
    }
}

/// A `list<double>` column of per-episode statistics (or `list<int64>` for counts).
fn stats_column(values: &[Vec<f64>], integer: bool) -> ArrayRef {
    if integer {
        let mut b = ListBuilder::new(Int64Builder::new());
        for row in values {
            for &v in row {
                b.values().append_value(v as i64);
            }
            b.append(true);
        }
        Arc::new(b.finish())
    } else {
        let mut b = ListBuilder::new(Float64Builder::new());
        for row in values {
            b.values().append_slice(row);
            b.append(true);
        }
        Arc::new(b.finish())
    }
}

/// The `stats/<feature>/<stat>` columns of one feature over the episodes, in LeRobot's order
/// (min, max, mean, std, count, then the quantiles).
fn stats_columns(feature: &str, per_episode: &[Stats]) -> Vec<(String, ArrayRef)> {
    let col = |f: &dyn Fn(&Stats) -> Vec<f64>| per_episode.iter().map(f).collect::<Vec<_>>();
    let mut out = vec![
        (
            "min".to_string(),
            stats_column(&col(&|s| s.min.clone()), false),
        ),
        (
            "max".to_string(),
            stats_column(&col(&|s| s.max.clone()), false),
        ),
        (
            "mean".to_string(),
            stats_column(&col(&|s| s.mean.clone()), false),
        ),
        (
            "std".to_string(),
            stats_column(&col(&|s| s.std.clone()), false),
        ),
        (
            "count".to_string(),
            stats_column(&col(&|s| vec![s.count as f64]), true),
        ),
    ];
    for (k, (q, _)) in QUANTILES.iter().enumerate() {
        out.push((
            q.to_string(),
            stats_column(&col(&|s| s.quantiles[k].clone()), false),
        ));
    }
    out.into_iter()
        .map(|(stat, c)| (format!("stats/{feature}/{stat}"), c))
        .collect()
}

/// The schema metadata pandas writes for a frame indexed by strings (what `load_tasks` reads
/// back as the index).
fn tasks_pandas_metadata() -> String {
    json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode",
                "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "sift", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    })
    .to_string()
}

fn write_tasks(root: &Path, tasks: &[String]) -> Result<()> {
    let mut metadata = HashMap::new();
    metadata.insert("pandas".to_string(), tasks_pandas_metadata());
    let schema = Arc::new(
        Schema::new(vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("__index_level_0__", DataType::LargeUtf8, true),
        ])
        .with_metadata(metadata),
    );
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
            Arc::new(LargeStringArray::from_iter_values(tasks.iter())),
        ],
    )
    .map_err(|e| write_error(&root.join("meta/tasks.parquet"), e))?;
    write_parquet(root, Path::new("meta/tasks.parquet"), schema, &[batch])
}

/// Writes the selected `episodes` of `ds` (augmented x3 when asked) as a LeRobot v3.0 folder.
pub fn write_lerobot(
    ds: &Dataset,
    source: &dyn RowSource,
    episodes: &[usize],
    augment: bool,
    target: &Path,
    overwrite: Overwrite,
    progress: ProgressFn<'_>,
) -> Result<()> {
    match ds.lerobot() {
        Some(meta) if !augment => atomic::write_dir(target, overwrite, |tmp| {
            // The source's parquet files are read again: a panic of the parquet crate on a
            // file damaged since the load is an error (and the temporary folder is removed).
            crate::formats::lerobot::contain_panics(&meta.root, || {
                from_lerobot(ds, meta, episodes, tmp, progress)
            })
        }),
        Some(meta) if !meta.video_keys().is_empty() => Err(err(
            target,
            "videos",
            "the rotated copies cannot carry the source's videos (a rotation of the arena is \
             not a rotation of the camera images): export without --augment",
        )),
        _ => {
            if augment && !ds.layout().is_trifinger() {
                return Err(SiftError::InvalidArgument(
                    "--augment needs TriFinger data (the rotated copies come from the arena's \
                     120-degree symmetry)"
                        .into(),
                ));
            }
            atomic::write_dir(target, overwrite, |tmp| {
                from_arrays(ds, source, tmp, progress)
            })
        }
    }
}

/// The export of a LeRobot source: its own rows, columns, metadata and videos.
fn from_lerobot(
    ds: &Dataset,
    meta: &LeRobotMeta,
    episodes: &[usize],
    tmp: &Path,
    progress: ProgressFn<'_>,
) -> Result<()> {
    let mut order: Vec<usize> = episodes.to_vec();
    order.sort_unstable();
    order.dedup();
    // Source episode index -> output episode index.
    let renumber: HashMap<i64, i64> = order
        .iter()
        .enumerate()
        .map(|(new, &e)| (meta.episodes[e].episode_index, new as i64))
        .collect();
    let total_rows: usize = order.iter().map(|&e| ds.episodes()[e].len).sum();
    let mut files: Vec<usize> = order.iter().map(|&e| meta.episodes[e].data_file).collect();
    files.dedup();

    // Data: the selected rows of each file that holds any, renumbered.
    let mut written = 0usize;
    let mut episode_place: HashMap<i64, (i64, i64)> = HashMap::new();
    for (out_n, &f) in files.iter().enumerate() {
        let src = meta.root.join(&meta.data_files[f]);
        let (rel, chunk, file) = chunk_file("data", out_n, "parquet");
        let open = || File::open(&src).map_err(|e| SiftError::io(&src, "opening", e));
        // The footer's schema says "list" where the source wrote fixed-size lists; info.json's
        // shapes restore them, so the rewritten file has the source's types.
        let probe = crate::formats::lerobot::parquet_builder(&src)?;
        // The footer's other key-value metadata (the `huggingface` features) travels along.
        let kept_metadata: HashMap<String, String> = probe
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .map(|kv| {
                kv.iter()
                    .filter(|e| e.key != "ARROW:schema")
                    .filter_map(|e| e.value.clone().map(|v| (e.key.clone(), v)))
                    .collect()
            })
            .unwrap_or_default();
        let inferred = probe.schema().as_ref().clone().with_metadata(kept_metadata);
        let hinted = fixed_size_lists(&inferred, &meta.info);
        let builder = ParquetRecordBatchReaderBuilder::try_new_with_options(
            open()?,
            reader_options().with_schema(hinted),
        )
        .map_err(|e| err(&src, "parquet", e.to_string()))?;
        let schema = builder.schema().clone();
        let ep_col = schema
            .index_of("episode_index")
            .map_err(|_| err(&src, "episode_index", "no such column"))?;
        let index_col = schema.index_of("index").ok();
        let mut batches = Vec::new();
        for batch in builder
            .with_batch_size(64 * 1024)
            .build()
            .map_err(|e| err(&src, "parquet", e.to_string()))?
        {
            let batch = batch.map_err(|e| err(&src, "parquet", e.to_string()))?;
            let ep = batch.column(ep_col);
            let ep: Vec<i64> = match ep.data_type() {
                DataType::Int64 => ep.as_primitive::<Int64Type>().values().to_vec(),
                DataType::Int32 => ep
                    .as_primitive::<Int32Type>()
                    .values()
                    .iter()
                    .map(|&v| v as i64)
                    .collect(),
                other => return Err(err(&src, "episode_index", format!("type {other}"))),
            };
            let mask = BooleanArray::from_iter(ep.iter().map(|e| Some(renumber.contains_key(e))));
            let kept = arrow_select::filter::filter_record_batch(&batch, &mask)
                .map_err(|e| err(&src, "parquet", e.to_string()))?;
            if kept.num_rows() == 0 {
                continue;
            }
            let new_ep: Vec<i64> = ep.iter().filter_map(|e| renumber.get(e).copied()).collect();
            for &e in &new_ep {
                episode_place.entry(e).or_insert((chunk, file));
            }
            let mut columns: Vec<ArrayRef> = kept.columns().to_vec();
            columns[ep_col] = cast_like(Int64Array::from(new_ep), kept.column(ep_col));
            if let Some(i) = index_col {
                let ix = Int64Array::from_iter_values(
                    (written as i64)..(written + kept.num_rows()) as i64,
                );
                columns[i] = cast_like(ix, kept.column(i));
            }
            written += kept.num_rows();
            batches.push(
                RecordBatch::try_new(schema.clone(), columns)
                    .map_err(|e| write_error(&tmp.join(&rel), e))?,
            );
            progress(written, total_rows)?;
        }
        write_parquet(tmp, &rel, schema.clone(), &batches)?;
    }
    if written != total_rows {
        return Err(err(
            &meta.root,
            "data",
            format!("{written} frames of the selected episodes found, {total_rows} expected"),
        ));
    }

    // Episodes metadata: the kept rows, data references and the two renumbered columns' stats
    // recomputed.
    let (episode_rows, stats) = episodes_meta(meta, &order, ds, &episode_place, tmp)?;

    // Videos: every file that holds a kept episode, as it is.
    for &e in &order {
        for seg in &meta.episodes[e].videos {
            let rel = video_path(&meta.info, &seg.key, seg.chunk_index, seg.file_index);
            let dst = tmp.join(&rel);
            if dst.exists() {
                continue;
            }
            let src = meta.root.join(&rel);
            if let Some(dir) = dst.parent() {
                std::fs::create_dir_all(dir).map_err(|e| SiftError::io(dir, "creating", e))?;
            }
            std::fs::copy(&src, &dst).map_err(|e| SiftError::io(&src, "copying", e))?;
        }
    }

    // Tasks as in the source (task_index values are kept).
    let tasks_src = meta.root.join("meta/tasks.parquet");
    if tasks_src.is_file() {
        let dst = tmp.join("meta/tasks.parquet");
        std::fs::copy(&tasks_src, &dst).map_err(|e| SiftError::io(&tasks_src, "copying", e))?;
    } else {
        write_tasks(tmp, &meta.tasks)?;
    }
    let mut info = meta.info.clone();
    set_totals(&mut info, episode_rows, total_rows);
    write_json_file(tmp, "meta/info.json", &info)?;
    write_json_file(tmp, "meta/stats.json", &stats)?;
    Ok(())
}

/// `schema` with every list column that info.json gives a fixed shape `[n]` (n > 1) read as a
/// fixed-size list of n, as LeRobot's writer stores the 1-D features.
fn fixed_size_lists(schema: &Schema, info: &Value) -> Arc<Schema> {
    let fields: Vec<Field> = schema
        .fields()
        .iter()
        .map(|f| {
            let shape = info["features"][f.name()]["shape"].as_array();
            let n = match shape.map(Vec::as_slice) {
                Some([n]) => n.as_u64().unwrap_or(0),
                _ => 0,
            };
            match f.data_type() {
                DataType::List(child) | DataType::LargeList(child) if n > 1 => Field::new(
                    f.name(),
                    DataType::FixedSizeList(child.clone(), n as i32),
                    f.is_nullable(),
                )
                .with_metadata(f.metadata().clone()),
                _ => f.as_ref().clone(),
            }
        })
        .collect();
    Arc::new(Schema::new_with_metadata(fields, schema.metadata().clone()))
}

/// `values` as an array of `like`'s type (int32 sources stay int32).
fn cast_like(values: Int64Array, like: &ArrayRef) -> ArrayRef {
    match like.data_type() {
        DataType::Int32 => Arc::new(arrow_array::Int32Array::from_iter_values(
            values.values().iter().map(|&v| v as i32),
        )),
        _ => Arc::new(values),
    }
}

/// The video file of a segment, from info.json's `video_path` template.
fn video_path(info: &Value, key: &str, chunk: i64, file: i64) -> PathBuf {
    let template = info
        .get("video_path")
        .and_then(|v| v.as_str())
        .unwrap_or("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
    PathBuf::from(
        template
            .replace("{video_key}", key)
            .replace("{chunk_index:03d}", &format!("{chunk:03}"))
            .replace("{file_index:03d}", &format!("{file:03}"))
            .replace("{chunk_index}", &chunk.to_string())
            .replace("{file_index}", &file.to_string()),
    )
}

fn set_totals(info: &mut Value, episodes: usize, frames: usize) {
    if let Some(m) = info.as_object_mut() {
        m.insert("total_episodes".into(), json!(episodes));
        m.insert("total_frames".into(), json!(frames));
        m.insert("splits".into(), json!({ "train": format!("0:{episodes}") }));
    }
}

/// Statistics of a renumbered index column over one episode: `first..first + len`, or the
/// constant `first` when `constant`.
fn index_stats(first: i64, len: usize, constant: bool) -> Stats {
    let values: Vec<f64> = if constant {
        vec![first as f64; len]
    } else {
        (0..len).map(|k| (first + k as i64) as f64).collect()
    };
    stats_of(&values, 1)
}

/// Rewrites the episodes metadata of the kept `order` and aggregates `stats.json`.
fn episodes_meta(
    meta: &LeRobotMeta,
    order: &[usize],
    ds: &Dataset,
    place: &HashMap<i64, (i64, i64)>,
    tmp: &Path,
) -> Result<(usize, Value)> {
    let dir = meta.root.join("meta/episodes");
    let mut files: Vec<PathBuf> = Vec::new();
    for chunk in std::fs::read_dir(&dir).map_err(|e| SiftError::io(&dir, "listing", e))? {
        let chunk = chunk.map_err(|e| SiftError::io(&dir, "listing", e))?.path();
        if let Ok(inner) = std::fs::read_dir(&chunk) {
            files.extend(
                inner
                    .flatten()
                    .map(|f| f.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "parquet")),
            );
        }
    }
    files.sort();
    let wanted: HashMap<i64, usize> = order
        .iter()
        .enumerate()
        .map(|(new, &e)| (meta.episodes[e].episode_index, new))
        .collect();
    let mut kept: Vec<RecordBatch> = Vec::new();
    let mut schema: Option<Arc<Schema>> = None;
    let mut new_index: Vec<i64> = Vec::new();
    for path in &files {
        let reader = crate::formats::lerobot::parquet_builder(path)?
            .build()
            .map_err(|e| err(path, "parquet", e.to_string()))?;
        for batch in reader {
            let batch = batch.map_err(|e| err(path, "parquet", e.to_string()))?;
            let ep = batch
                .column_by_name("episode_index")
                .ok_or_else(|| err(path, "episode_index", "no such column"))?;
            let ep: Vec<i64> = match ep.data_type() {
                DataType::Int64 => ep.as_primitive::<Int64Type>().values().to_vec(),
                _ => return Err(err(path, "episode_index", "expected int64")),
            };
            let mask = BooleanArray::from_iter(ep.iter().map(|e| Some(wanted.contains_key(e))));
            let b = arrow_select::filter::filter_record_batch(&batch, &mask)
                .map_err(|e| err(path, "parquet", e.to_string()))?;
            new_index.extend(ep.iter().filter_map(|e| wanted.get(e).map(|&n| n as i64)));
            if schema.is_none() {
                schema = Some(b.schema());
            }
            if b.num_rows() > 0 {
                kept.push(b);
            }
        }
    }
    let schema = schema.ok_or_else(|| err(&dir, "meta/episodes", "no episodes metadata"))?;
    let all = arrow_select::concat::concat_batches(&schema, &kept)
        .map_err(|e| err(&dir, "meta/episodes", e.to_string()))?;
    // Sort the kept rows by their new index.
    let mut perm: Vec<u32> = (0..new_index.len() as u32).collect();
    perm.sort_by_key(|&i| new_index[i as usize]);
    let take = arrow_array::UInt32Array::from(perm.clone());
    let columns: Vec<ArrayRef> = all
        .columns()
        .iter()
        .map(|c| arrow_select::take::take(c.as_ref(), &take, None))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| err(&dir, "meta/episodes", e.to_string()))?;
    let n = order.len();
    if columns.first().map(|c| c.len()) != Some(n) {
        return Err(err(
            &dir,
            "episode_index",
            format!(
                "{n} episodes selected, {} described",
                columns.first().map_or(0, |c| c.len())
            ),
        ));
    }
    // Replacement columns.
    let lens: Vec<usize> = order.iter().map(|&e| ds.episodes()[e].len).collect();
    let mut from = Vec::with_capacity(n);
    let mut acc = 0i64;
    for &l in &lens {
        from.push(acc);
        acc += l as i64;
    }
    let to: Vec<i64> = from.iter().zip(&lens).map(|(f, &l)| f + l as i64).collect();
    let place_of = |new: usize| place.get(&(new as i64)).copied().unwrap_or((0, 0));
    let mut replace: BTreeMap<String, ArrayRef> = BTreeMap::new();
    replace.insert(
        "episode_index".into(),
        Arc::new(Int64Array::from_iter_values(0..n as i64)),
    );
    replace.insert(
        "dataset_from_index".into(),
        Arc::new(Int64Array::from(from.clone())),
    );
    replace.insert("dataset_to_index".into(), Arc::new(Int64Array::from(to)));
    replace.insert(
        "data/chunk_index".into(),
        Arc::new(Int64Array::from_iter_values((0..n).map(|k| place_of(k).0))),
    );
    replace.insert(
        "data/file_index".into(),
        Arc::new(Int64Array::from_iter_values((0..n).map(|k| place_of(k).1))),
    );
    replace.insert(
        "meta/episodes/chunk_index".into(),
        Arc::new(Int64Array::from(vec![0i64; n])),
    );
    replace.insert(
        "meta/episodes/file_index".into(),
        Arc::new(Int64Array::from(vec![0i64; n])),
    );
    for (feature, constant) in [("episode_index", true), ("index", false)] {
        let stats: Vec<Stats> = (0..n)
            .map(|k| {
                let first = if constant { k as i64 } else { from[k] };
                index_stats(first, lens[k], constant)
            })
            .collect();
        replace.extend(stats_columns(feature, &stats));
    }
    let mut fields: Vec<Field> = Vec::new();
    let mut out: Vec<ArrayRef> = Vec::new();
    for (field, column) in schema.fields().iter().zip(columns) {
        match replace.remove(field.name()) {
            // A replacement keeps the source's column only where the types agree.
            Some(new)
                if new.data_type() == column.data_type() || !field.name().starts_with("stats/") =>
            {
                fields.push(Field::new(field.name(), new.data_type().clone(), true));
                out.push(new);
            }
            _ => {
                fields.push(field.as_ref().clone());
                out.push(column);
            }
        }
    }
    for (name, column) in replace {
        if !name.starts_with("stats/") {
            fields.push(Field::new(&name, column.data_type().clone(), true));
            out.push(column);
        }
    }
    let schema = Arc::new(Schema::new_with_metadata(fields, schema.metadata().clone()));
    let batch = RecordBatch::try_new(schema.clone(), out)
        .map_err(|e| write_error(&tmp.join("meta/episodes"), e))?;
    let (rel, _, _) = chunk_file("meta/episodes", 0, "parquet");
    write_parquet(tmp, &rel, schema.clone(), std::slice::from_ref(&batch))?;
    Ok((n, aggregate_stats(&batch)))
}

/// `stats.json` from the `stats/<feature>/<stat>` columns of an episodes table.
fn aggregate_stats(batch: &RecordBatch) -> Value {
    let mut by_feature: BTreeMap<String, Vec<serde_json::Map<String, Value>>> = BTreeMap::new();
    let schema = batch.schema();
    for (i, field) in schema.fields().iter().enumerate() {
        let Some(rest) = field.name().strip_prefix("stats/") else {
            continue;
        };
        let Some((feature, stat)) = rest.rsplit_once('/') else {
            continue;
        };
        let episodes = by_feature
            .entry(feature.to_string())
            .or_insert_with(|| vec![serde_json::Map::new(); batch.num_rows()]);
        for (row, e) in episodes.iter_mut().enumerate() {
            e.insert(stat.to_string(), json_at(batch.column(i).as_ref(), row));
        }
    }
    let mut out = serde_json::Map::new();
    for (feature, episodes) in by_feature {
        let refs: Vec<&serde_json::Map<String, Value>> = episodes.iter().collect();
        out.insert(feature, aggregate(&refs));
    }
    Value::Object(out)
}

/// The task string of TriFinger data.
fn trifinger_task(task: Task) -> &'static str {
    match task {
        Task::Push => "Push the cube to the goal position",
        Task::Lift => "Lift the cube to the goal pose",
        Task::Generic => "",
    }
}

/// The export of arrays (TriFinger data, possibly with rotated copies): the standard features.
fn from_arrays(
    ds: &Dataset,
    source: &dyn RowSource,
    tmp: &Path,
    progress: ProgressFn<'_>,
) -> Result<()> {
    let layout = source.layout();
    let (d, w) = (layout.obs_dim(), layout.action_dim());
    let n = source.n_rows();
    let ends = source.episode_ends();
    let fps = ds.lerobot().map_or(TRIFINGER_FPS, |m| m.fps);
    let obs_names = crate::dataset::layout::component_names(layout.features());
    let action_names = crate::dataset::layout::component_names(layout.action_features());
    let list_field = |name: &str, width: usize| {
        Field::new(
            name,
            DataType::FixedSizeList(
                Arc::new(Field::new("element", DataType::Float32, true)),
                width as i32,
            ),
            true,
        )
    };
    let schema = Arc::new(Schema::new(vec![
        list_field("observation.state", d),
        list_field("action", w),
        Field::new("next.reward", DataType::Float32, true),
        Field::new("next.done", DataType::Boolean, true),
        Field::new("timestamp", DataType::Float32, true),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("index", DataType::Int64, true),
        Field::new("task_index", DataType::Int64, true),
    ]));
    let row_bytes = (d + w + 2) * 4 + 1 + 4 * 8;
    let mut starts = Vec::with_capacity(ends.len());
    let mut s = 0usize;
    for &e in &ends {
        starts.push(s);
        s = e as usize + 1;
    }
    // Per-episode statistics of every feature, computed as each episode is written.
    let names = [
        "observation.state",
        "action",
        "next.reward",
        "next.done",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ];
    let mut stats: Vec<Vec<Stats>> = vec![Vec::with_capacity(ends.len()); names.len()];
    let mut place = Vec::with_capacity(ends.len());
    let mut batches: Vec<RecordBatch> = Vec::new();
    let mut file_bytes = 0usize;
    let mut file_n = 0usize;
    let mut done_rows = 0usize;
    let list = |values: Vec<f32>, width: usize| -> Result<ArrayRef> {
        let field = Arc::new(Field::new("element", DataType::Float32, true));
        let values = Arc::new(Float32Array::from(values));
        Ok(Arc::new(
            FixedSizeListArray::try_new(field, width as i32, values, None)
                .map_err(|e| write_error(tmp, e))?,
        ))
    };
    let f64s = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    for (e, (&start, &end)) in starts.iter().zip(&ends).enumerate() {
        let len = end as usize + 1 - start;
        if file_bytes > 0 && file_bytes + len * row_bytes > DATA_FILE_BYTES {
            let (rel, _, _) = chunk_file("data", file_n, "parquet");
            write_parquet(tmp, &rel, schema.clone(), &batches)?;
            batches.clear();
            file_bytes = 0;
            file_n += 1;
        }
        // One episode's buffers, moved into its batch once its statistics are taken.
        let (mut obs, mut act, mut rew) = (vec![0.0; len * d], vec![0.0; len * w], vec![0.0; len]);
        source.fill_obs(start, &mut obs);
        source.fill_actions(start, &mut act);
        source.fill_rewards(start, &mut rew);
        let timestamps: Vec<f32> = (0..len).map(|k| (k as f64 / fps) as f32).collect();
        let done: Vec<bool> = (0..len).map(|k| k + 1 == len).collect();
        stats[0].push(stats_of(&f64s(&obs), d));
        stats[1].push(stats_of(&f64s(&act), w));
        stats[2].push(stats_of(&f64s(&rew), 1));
        let done_f64: Vec<f64> = done.iter().map(|&b| f64::from(u8::from(b))).collect();
        stats[3].push(stats_of(&done_f64, 1));
        stats[4].push(stats_of(&f64s(&timestamps), 1));
        stats[5].push(index_stats(0, len, false));
        stats[6].push(index_stats(e as i64, len, true));
        stats[7].push(index_stats(start as i64, len, false));
        stats[8].push(index_stats(0, len, true));
        let columns: Vec<ArrayRef> = vec![
            list(obs, d)?,
            list(act, w)?,
            Arc::new(Float32Array::from(rew)),
            Arc::new(BooleanArray::from(done)),
            Arc::new(Float32Array::from(timestamps)),
            Arc::new(Int64Array::from_iter_values(0..len as i64)),
            Arc::new(Int64Array::from(vec![e as i64; len])),
            Arc::new(Int64Array::from_iter_values(
                start as i64..(start + len) as i64,
            )),
            Arc::new(Int64Array::from(vec![0i64; len])),
        ];
        batches
            .push(RecordBatch::try_new(schema.clone(), columns).map_err(|e| write_error(tmp, e))?);
        file_bytes += len * row_bytes;
        let (_, chunk, file) = chunk_file("data", file_n, "parquet");
        place.push((chunk, file));
        done_rows += len;
        progress(done_rows, n)?;
    }
    if !batches.is_empty() {
        let (rel, _, _) = chunk_file("data", file_n, "parquet");
        write_parquet(tmp, &rel, schema.clone(), &batches)?;
    }

    // meta/episodes.
    let task = trifinger_task(layout.task);
    let n_eps = ends.len();
    let lens: Vec<usize> = starts
        .iter()
        .zip(&ends)
        .map(|(&s, &e)| e as usize + 1 - s)
        .collect();
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new(
            "tasks",
            DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
            true,
        ),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
    ];
    let mut tasks = ListBuilder::new(arrow_array::builder::StringBuilder::new());
    for _ in 0..n_eps {
        tasks.values().append_value(task);
        tasks.append(true);
    }
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(0..n_eps as i64)),
        Arc::new(tasks.finish()),
        Arc::new(Int64Array::from_iter_values(lens.iter().map(|&l| l as i64))),
        Arc::new(Int64Array::from_iter_values(place.iter().map(|p| p.0))),
        Arc::new(Int64Array::from_iter_values(place.iter().map(|p| p.1))),
        Arc::new(Int64Array::from_iter_values(
            starts.iter().map(|&s| s as i64),
        )),
        Arc::new(Int64Array::from_iter_values(ends.iter().map(|&e| e + 1))),
    ];
    for (name, per_episode) in names.iter().zip(&stats) {
        for (name, c) in stats_columns(name, per_episode) {
            fields.push(Field::new(name, c.data_type().clone(), true));
            columns.push(c);
        }
    }
    fields.push(Field::new(
        "meta/episodes/chunk_index",
        DataType::Int64,
        true,
    ));
    fields.push(Field::new(
        "meta/episodes/file_index",
        DataType::Int64,
        true,
    ));
    columns.push(Arc::new(Int64Array::from(vec![0i64; n_eps])));
    columns.push(Arc::new(Int64Array::from(vec![0i64; n_eps])));
    let episodes_schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(episodes_schema.clone(), columns)
        .map_err(|e| write_error(&tmp.join("meta/episodes"), e))?;
    let (rel, _, _) = chunk_file("meta/episodes", 0, "parquet");
    write_parquet(tmp, &rel, episodes_schema, std::slice::from_ref(&batch))?;
    write_json_file(tmp, "meta/stats.json", &aggregate_stats(&batch))?;
    write_tasks(tmp, &[task.to_string()])?;

    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let mut features = serde_json::Map::new();
    features.insert(
        "observation.state".into(),
        json!({"dtype": "float32", "shape": [d], "names": obs_names}),
    );
    features.insert(
        "action".into(),
        json!({"dtype": "float32", "shape": [w], "names": action_names}),
    );
    features.insert("next.reward".into(), scalar("float32"));
    features.insert("next.done".into(), scalar("bool"));
    features.insert("timestamp".into(), scalar("float32"));
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(k.into(), scalar("int64"));
    }
    let robot_type = match layout.task {
        Task::Generic => ds
            .lerobot()
            .and_then(|m| m.robot_type())
            .unwrap_or("unknown")
            .to_string(),
        task => format!("trifinger_{}", task.name()),
    };
    let mut info = json!({
        "codebase_version": "v3.0",
        "robot_type": robot_type,
        "total_episodes": n_eps,
        "total_frames": n,
        "total_tasks": 1,
        "chunks_size": CHUNK_FILES,
        "data_files_size_in_mb": DATA_FILE_BYTES >> 20,
        "video_files_size_in_mb": 200,
        // LeRobot writes an integer frame rate.
        "fps": if fps.fract() == 0.0 { json!(fps as i64) } else { json!(fps) },
        "splits": {},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": Value::Object(features),
    });
    set_totals(&mut info, n_eps, n);
    write_json_file(tmp, "meta/info.json", &info)?;
    Ok(())
}
