//! Readers and writers of the on-disk formats, the only place besides `export` that touches files.
//!
//! - v1 (trifinger_rl_datasets): Zarr v2 inside LMDB — [`lmdb`] + [`zarr`];
//! - Zarr v2 directory stores — [`zarr`] over zarrs' filesystem store;
//! - RRC22 (rrc_2022_datasets): one HDF5 file — [`hdf5`];
//! - LeRobot v3.0 folders (parquet data, JSON and parquet metadata) — [`lerobot`];
//! - labels sidecars (`<name>.labels.csv`) and review files (`<name>.review.csv`).
//!
//! Every writer goes through [`atomic`]: it writes beside the target under a temporary name and
//! renames, so a reader never sees a half-written dataset.

pub mod atomic;
pub mod hdf5;
pub mod lerobot;
pub mod lmdb;
pub mod mcap;
pub mod mcap_schema;
pub mod policy;
pub mod result;
pub mod zarr;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::dataset::labels::Labels;
use crate::dataset::layout::{ACTION_DIM, LayoutKind};
use crate::dataset::review::Review;
use crate::dataset::{
    Dataset, Layout, Origin, RowSource, checks, episodes_from_ends, first_non_finite,
};
use crate::error::{Result, SiftError};

pub use zarr::WriteOptions;

/// The largest array Sift allocates from a header (bytes): a bound on untrusted shapes.
///
/// 64 GiB is far above the largest real dataset (lift, 3.6 M x 139 f32 = 2.0 GB) and still fails
/// cleanly on a corrupt header that claims petabytes.
pub const MAX_ARRAY_BYTES: u64 = 64 << 30;

/// The on-disk formats Sift recognises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Zarr v2 inside an LMDB environment directory (trifinger_rl_datasets v1).
    ZarrLmdb,
    /// A plain Zarr v2 directory store.
    ZarrDir,
    /// An HDF5 file (rrc_2022_datasets).
    Hdf5,
    /// An MCAP file written by Sift (`/sift/transitions`).
    Mcap,
    /// A LeRobot v3.0 dataset folder (`meta/info.json`, `data/*/*.parquet`).
    LeRobot,
}

impl Format {
    /// Name used in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Format::ZarrLmdb => "zarr-lmdb",
            Format::ZarrDir => "zarr-dir",
            Format::Hdf5 => "hdf5",
            Format::Mcap => "mcap",
            Format::LeRobot => lerobot::FORMAT_NAME,
        }
    }
}

/// How to read a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Clip observations to the observation-space bounds, as the official loader does (default).
    pub clip: bool,
    /// Load only these episodes (indices in the file).
    pub episodes: Option<Range<usize>>,
    /// Use this field order instead of detecting it.
    pub layout: Option<LayoutKind>,
    /// Accept NaN and infinity in observations instead of refusing the file.
    pub allow_non_finite: bool,
    /// The features that make up a LeRobot dataset's observation, in this order (default:
    /// `observation.state`, then every other 1-D float `observation.*` by name).
    pub obs_features: Option<Vec<String>>,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            clip: true,
            episodes: None,
            layout: None,
            allow_non_finite: false,
            obs_features: None,
        }
    }
}

/// A transform of freshly decoded rows: `(first_row, piece)`.
pub type RowHook<'a> = &'a (dyn Fn(usize, &mut [f32]) + Sync);

/// Runs `hook` over `out` in blocks of whole rows, in parallel: for readers that decode a whole
/// range at once (HDF5, MCAP) rather than chunk by chunk.
pub fn hook_in_blocks(out: &mut [f32], width: usize, hook: RowHook<'_>) {
    use rayon::prelude::*;
    const BLOCK_ROWS: usize = 4096;
    out.par_chunks_mut(BLOCK_ROWS * width.max(1))
        .enumerate()
        .for_each(|(i, piece)| hook(i * BLOCK_ROWS, piece));
}

/// Random access to the named arrays of one dataset file.
pub trait ArrayReader {
    /// The shape of an array, or `None` if it does not exist.
    fn shape(&self, name: &str) -> Result<Option<Vec<u64>>>;
    /// Reads rows `rows` of a float32 array of `width` columns (1 for 1-D) into `out`.
    ///
    /// `hook(first_row, piece)` runs on each decoded piece of whole rows (`first_row` counted
    /// from the start of `out`) while it is still hot in cache: the clip and the finiteness check
    /// cost no extra pass over memory.
    fn read_f32_rows(
        &self,
        name: &str,
        rows: Range<usize>,
        width: usize,
        out: &mut [f32],
        hook: Option<RowHook<'_>>,
    ) -> Result<()>;
    /// Reads rows `rows` of a 1-D bool array into `out`.
    fn read_bool_rows(&self, name: &str, rows: Range<usize>, out: &mut [bool]) -> Result<()>;
    /// Reads a whole 1-D int64 array.
    fn read_i64_all(&self, name: &str) -> Result<Vec<i64>>;
    /// Rows per chunk of an array, if the format chunks by rows.
    fn chunk_rows(&self, _name: &str) -> Result<Option<usize>> {
        Ok(None)
    }
    /// The root group's attributes, if the format has them.
    fn attributes(&self) -> Result<Option<serde_json::Value>> {
        Ok(None)
    }
}

/// The root attribute under which Sift records provenance of augmented data.
pub const PROVENANCE_ATTRIBUTE: &str = "sift_provenance";

#[derive(serde::Serialize, serde::Deserialize)]
struct ProvenanceAttr {
    /// Rotation of each episode: 0 raw, 1 = -120 degrees, 2 = -240 degrees.
    rotation_k: Vec<u8>,
    /// Raw episode each episode was made from.
    source_episode: Vec<usize>,
}

/// The provenance of each episode as stored in files (`{"rotation_k": [..], "source_episode": [..]}`).
pub fn provenance_json(p: &[crate::dataset::EpisodeProvenance]) -> serde_json::Value {
    serde_json::json!({
        "rotation_k": p.iter().map(|e| e.rotation.k() as u8).collect::<Vec<u8>>(),
        "source_episode": p.iter().map(|e| e.source_episode).collect::<Vec<usize>>(),
    })
}

fn provenance_from_attributes(
    path: &Path,
    attrs: Option<serde_json::Value>,
    n_file_episodes: usize,
    range: Range<usize>,
) -> Result<Option<Vec<crate::dataset::EpisodeProvenance>>> {
    let Some(value) = attrs.and_then(|a| a.get(PROVENANCE_ATTRIBUTE).cloned()) else {
        return Ok(None);
    };
    let err = |message: String| SiftError::Array {
        path: path.to_path_buf(),
        array: format!(".zattrs/{PROVENANCE_ATTRIBUTE}"),
        message,
    };
    let attr: ProvenanceAttr = serde_json::from_value(value).map_err(|e| err(e.to_string()))?;
    if attr.rotation_k.len() != n_file_episodes || attr.source_episode.len() != n_file_episodes {
        return Err(err(format!(
            "lists {} episodes, the file has {n_file_episodes}",
            attr.rotation_k.len()
        )));
    }
    Ok(Some(
        range
            .map(|e| crate::dataset::EpisodeProvenance {
                rotation: crate::symmetry::Rotation::new(i64::from(attr.rotation_k[e])),
                source_episode: attr.source_episode[e],
            })
            .collect(),
    ))
}

/// Bytes of memory this process may still use: the smallest of the kernel's `MemAvailable`,
/// the room left under a cgroup v2 `memory.max`, and `SIFT_MEMORY_AVAILABLE_BYTES` when set (a
/// cap for shared machines, and how the tests reach this limit without gigabytes of data).
/// `None` when none of them can be read.
pub fn memory_available_bytes() -> Option<u64> {
    let mut best: Option<u64> = None;
    let mut take = |v: u64| best = Some(best.map_or(v, |b| b.min(v)));
    if let Some(v) = std::env::var("SIFT_MEMORY_AVAILABLE_BYTES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
    {
        take(v);
    }
    if let Ok(info) = std::fs::read_to_string("/proc/meminfo")
        && let Some(kib) = info
            .lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok())
    {
        take(kib.saturating_mul(1024));
    }
    let read = |name: &str| {
        std::fs::read_to_string(Path::new("/sys/fs/cgroup").join(name))
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
    };
    if let (Some(max), Some(current)) = (read("memory.max"), read("memory.current")) {
        take(max.saturating_sub(current));
    }
    best
}

/// Refuses a load whose arrays would not fit in the memory available, before allocating: past
/// that point Linux would either kill the process or swap it to a standstill.
fn check_memory(path: &Path, n: usize, obs_dim: usize) -> Result<()> {
    let needed = (n as u64).saturating_mul(((obs_dim + ACTION_DIM + 1) * 4 + 1) as u64);
    match memory_available_bytes() {
        Some(available) if needed > available => Err(SiftError::OutOfMemory {
            path: path.to_path_buf(),
            transitions: n,
            needed_bytes: needed,
            available_bytes: available,
        }),
        _ => Ok(()),
    }
}

/// Fails if `n` elements of `elem_bytes` each exceed [`MAX_ARRAY_BYTES`].
pub fn check_alloc(path: &Path, array: &str, n: usize, elem_bytes: usize) -> Result<()> {
    let bytes = (n as u64).saturating_mul(elem_bytes as u64);
    if bytes > MAX_ARRAY_BYTES {
        return Err(SiftError::Array {
            path: path.to_path_buf(),
            array: array.into(),
            message: format!(
                "the header asks for {bytes} bytes, more than the {MAX_ARRAY_BYTES} Sift allocates"
            ),
        });
    }
    Ok(())
}

/// Allocates a zeroed buffer, turning a failed allocation into an error.
fn alloc<T: Clone + Default>(path: &Path, array: &str, n: usize) -> Result<Vec<T>> {
    check_alloc(path, array, n, std::mem::size_of::<T>())?;
    // Probe that the allocation can succeed, so a failure is an error and not an abort.
    let mut probe: Vec<T> = Vec::new();
    probe.try_reserve_exact(n).map_err(|_| SiftError::Array {
        path: path.to_path_buf(),
        array: array.into(),
        message: format!("cannot allocate {n} elements"),
    })?;
    drop(probe);
    Ok(crate::memory::zeroed_vec(n))
}

/// HDF5's format signature, the first 8 bytes of the file.
const HDF5_SIGNATURE: [u8; 8] = [0x89, b'H', b'D', b'F', b'\r', b'\n', 0x1a, b'\n'];

/// Recognises the format of a path.
pub fn detect(path: &Path) -> Result<Format> {
    let meta = std::fs::metadata(path).map_err(|e| SiftError::io(path, "opening", e))?;
    if meta.is_dir() {
        if lerobot::is_lerobot(path) {
            return Ok(Format::LeRobot);
        }
        if path.join(lmdb::DATA_FILE).is_file() {
            return Ok(Format::ZarrLmdb);
        }
        if path.join(".zgroup").is_file() || path.join("observations/.zarray").is_file() {
            return Ok(Format::ZarrDir);
        }
        return Err(SiftError::UnknownFormat {
            path: path.to_path_buf(),
            reason: "a directory with neither data.mdb (LMDB), .zgroup (Zarr) nor meta/info.json \
                     (LeRobot)"
                .into(),
        });
    }
    let mut head = [0u8; 8];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| SiftError::io(path, "opening", e))?;
        f.read(&mut head)
            .map_err(|e| SiftError::io(path, "reading", e))?
    };
    if n == 8 && head == HDF5_SIGNATURE {
        return Ok(Format::Hdf5);
    }
    if n == 8 && head == mcap::MCAP_MAGIC {
        return Ok(Format::Mcap);
    }
    Err(SiftError::UnknownFormat {
        path: path.to_path_buf(),
        reason:
            "a file with neither the HDF5 nor the MCAP signature (v1 datasets are LMDB directories)"
                .into(),
    })
}

/// Reads a dataset in any supported format.
pub fn read(path: &Path, options: &ReadOptions) -> Result<Dataset> {
    let format = detect(path)?;
    match format {
        Format::ZarrLmdb => {
            let store = lmdb::LmdbStore::open(path)?;
            read_with(path, format, &zarr::ZarrReader::new(path, store), options)
        }
        Format::ZarrDir => {
            let store = zarrs::filesystem::FilesystemStore::new(path).map_err(|e| {
                SiftError::UnknownFormat {
                    path: path.to_path_buf(),
                    reason: e.to_string(),
                }
            })?;
            read_with(
                path,
                format,
                &zarr::ZarrReader::new(path, Arc::new(store)),
                options,
            )
        }
        Format::Hdf5 => read_with(path, format, &hdf5::Hdf5Reader::open(path)?, options),
        Format::Mcap => read_with(path, format, &mcap::McapReader::open(path)?, options),
        Format::LeRobot => {
            if options.layout.is_some_and(|l| l != LayoutKind::LeRobot) {
                return Err(SiftError::Layout {
                    path: path.to_path_buf(),
                    message: "a LeRobot dataset's layout follows its features; --layout applies \
                              to TriFinger v1 and RRC22 files"
                        .into(),
                });
            }
            // The reader clips a TriFinger layout's rows itself, as they are decoded.
            lerobot::read(path, options)
        }
    }
}

fn require_shape(
    path: &Path,
    reader: &dyn ArrayReader,
    name: &str,
    expected: &str,
    ok: impl Fn(&[u64]) -> bool,
) -> Result<Vec<u64>> {
    let shape = reader.shape(name)?.ok_or_else(|| SiftError::MissingArray {
        path: path.to_path_buf(),
        array: name.into(),
    })?;
    if ok(&shape) {
        Ok(shape)
    } else {
        Err(SiftError::Shape {
            path: path.to_path_buf(),
            array: name.into(),
            found: shape,
            expected: expected.into(),
        })
    }
}

/// Reads and checks the arrays through any [`ArrayReader`].
pub fn read_with(
    path: &Path,
    format: Format,
    reader: &dyn ArrayReader,
    options: &ReadOptions,
) -> Result<Dataset> {
    let obs_shape = require_shape(path, reader, "observations", "(n, obs_dim)", |s| {
        s.len() == 2
    })?;
    let n_total = usize::try_from(obs_shape[0]).unwrap_or(usize::MAX);
    let obs_dim = usize::try_from(obs_shape[1]).unwrap_or(usize::MAX);
    if n_total == 0 {
        return Err(SiftError::Empty {
            path: path.to_path_buf(),
            what: "observations has 0 rows".into(),
        });
    }
    let task = Layout::task_for_obs_dim(obs_dim).ok_or_else(|| SiftError::UnknownObsDim {
        path: path.to_path_buf(),
        dim: obs_dim,
    })?;
    let rows_expected = format!("({n_total}, {ACTION_DIM}) like observations");
    require_shape(path, reader, "actions", &rows_expected, |s| {
        s == [n_total as u64, ACTION_DIM as u64]
    })?;
    let n_expected = format!("({n_total},) like observations");
    require_shape(path, reader, "rewards", &n_expected, |s| {
        s == [n_total as u64]
    })?;
    let has_timeouts = reader.shape("timeouts")?.is_some();
    if has_timeouts {
        require_shape(path, reader, "timeouts", &n_expected, |s| {
            s == [n_total as u64]
        })?;
    }
    require_shape(path, reader, "episode_ends", "(n_episodes,)", |s| {
        s.len() == 1
    })?;

    let ends = reader.read_i64_all("episode_ends")?;
    let all_episodes = episodes_from_ends(path, &ends, n_total)?;
    let range = options.episodes.clone().unwrap_or(0..all_episodes.len());
    if range.start >= range.end || range.end > all_episodes.len() {
        return Err(SiftError::InvalidArgument(format!(
            "{}: episode range {}..{} is outside the file's {} episodes",
            path.display(),
            range.start,
            range.end,
            all_episodes.len()
        )));
    }
    let first_row = all_episodes[range.start].start;
    let end_row = all_episodes[range.end - 1].start + all_episodes[range.end - 1].len;
    let rows = first_row..end_row;
    let n = rows.len();
    let episodes: Vec<_> = all_episodes[range.clone()]
        .iter()
        .map(|e| crate::dataset::Episode {
            start: e.start - first_row,
            len: e.len,
        })
        .collect();

    check_memory(path, n, obs_dim)?;
    let mut obs = alloc::<f32>(path, "observations", n.saturating_mul(obs_dim))?;
    // The layout decides the clip bounds, so it is detected first, on a probe of the first rows.
    let probe_rows = n.min(4096);
    reader.read_f32_rows(
        "observations",
        rows.start..rows.start + probe_rows,
        obs_dim,
        &mut obs[..probe_rows * obs_dim],
        None,
    )?;
    let layout = match options.layout {
        Some(kind) => Layout::new(task, kind),
        None => {
            let (layout, best, other) = checks::best_layout(task, &obs[..probe_rows * obs_dim]);
            if best < 0.5 || best - other < 0.25 {
                return Err(SiftError::Layout {
                    path: path.to_path_buf(),
                    message: format!(
                        "cannot tell v1 from rrc22: the achieved goal matches the object in \
                         {:.0}% / {:.0}% of rows; the layout must be named",
                        best * 100.0,
                        other * 100.0
                    ),
                });
            }
            layout
        }
    };
    let (low, high) = layout.obs_bounds();
    let first_bad = AtomicUsize::new(usize::MAX);
    let hook = |first_row: usize, piece: &mut [f32]| {
        // Checked before the clip, which would turn an infinity into a bound.
        if crate::dataset::any_non_finite(piece)
            && let Some(i) = piece.iter().position(|v| !v.is_finite())
        {
            first_bad.fetch_min(first_row * obs_dim + i, Ordering::Relaxed);
        }
        if options.clip {
            crate::dataset::clamp_rows(piece, &low, &high);
        }
    };
    reader.read_f32_rows("observations", rows.clone(), obs_dim, &mut obs, Some(&hook))?;
    let mut actions = alloc::<f32>(path, "actions", n * ACTION_DIM)?;
    reader.read_f32_rows("actions", rows.clone(), ACTION_DIM, &mut actions, None)?;
    let mut rewards = alloc::<f32>(path, "rewards", n)?;
    reader.read_f32_rows("rewards", rows.clone(), 1, &mut rewards, None)?;
    let timeouts = if has_timeouts {
        let mut t = alloc::<bool>(path, "timeouts", n)?;
        reader.read_bool_rows("timeouts", rows.clone(), &mut t)?;
        t
    } else {
        // RRC22 files carry no timeouts: they follow from episode_ends.
        let mut t = vec![false; n];
        for e in &episodes {
            t[e.last()] = true;
        }
        t
    };

    if !options.allow_non_finite {
        let bad = first_bad.into_inner();
        let obs_bad = (bad != usize::MAX).then(|| (bad / obs_dim, bad % obs_dim, obs[bad]));
        let others = [("actions", &actions, ACTION_DIM), ("rewards", &rewards, 1)];
        let found = obs_bad.map(|b| ("observations", b)).or_else(|| {
            others
                .iter()
                .find_map(|(name, data, width)| first_non_finite(data, *width).map(|b| (*name, b)))
        });
        if let Some((name, (row, col, value))) = found {
            let field = if name == "observations" {
                layout
                    .field_at(col)
                    .map(|f| format!(" ({})", f.name.as_str()))
                    .unwrap_or_default()
            } else {
                String::new()
            };
            return Err(SiftError::NonFinite {
                path: path.to_path_buf(),
                array: name.into(),
                row: first_row + row,
                col,
                field,
                value,
            });
        }
    }

    let provenance = provenance_from_attributes(
        path,
        reader.attributes()?,
        all_episodes.len(),
        range.clone(),
    )?;
    let ds = Dataset::new(
        layout,
        obs,
        actions,
        rewards,
        timeouts,
        episodes,
        Origin {
            path: path.to_path_buf(),
            format: format.name(),
            first_episode: range.start,
            first_row,
            partial: range.len() != all_episodes.len(),
            chunk_rows: reader.chunk_rows("observations")?,
        },
    )?;
    match provenance {
        Some(p) => ds.with_provenance(p),
        None => Ok(ds),
    }
}

/// What to do when the target of a write exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overwrite {
    /// Refuse with [`SiftError::Exists`].
    Refuse,
    /// Replace it atomically.
    Replace,
}

/// The episode ends of a source about to be written, or [`SiftError::Empty`] naming the target
/// when there is nothing to write (every writer refuses to create an empty dataset).
pub fn nonempty_ends(source: &dyn RowSource, target: &Path) -> Result<Vec<i64>> {
    let ends = source.episode_ends();
    if source.n_rows() == 0 || ends.is_empty() {
        return Err(SiftError::Empty {
            path: target.to_path_buf(),
            what: "nothing to write".into(),
        });
    }
    Ok(ends)
}

/// Progress and cancellation hook of a long write: called after each chunk with
/// (chunks done, chunks in all); an `Err` (for example [`SiftError::Cancelled`]) stops the write.
pub type ProgressFn<'a> = &'a (dyn Fn(usize, usize) -> Result<()> + Sync);

/// The TriFinger formats hold TriFinger observations: a generic layout written there could not be
/// read back (its width matches no task).
fn refuse_generic(layout: &Layout, target: &Path) -> Result<()> {
    if layout.is_trifinger() {
        return Ok(());
    }
    Err(SiftError::Layout {
        path: target.to_path_buf(),
        message: format!(
            "the v1, Zarr and RRC22 formats hold TriFinger observations; this data's layout is \
             {} ({} columns): write it with `sift export --format lerobot` or npz",
            layout.name(),
            layout.obs_dim()
        ),
    })
}

/// Writes any row source in the v1 format (Zarr v2 in LMDB), atomically.
///
/// The arrays, dtypes and chunking follow the official files: `observations` (n, d) and
/// `actions` (n, 9) as `<f4`, `rewards` `<f4`, `timeouts` `|b1`, `episode_ends` `<i8`, Blosc lz4 with
/// byte shuffle by default.
pub fn write_v1(
    source: &dyn RowSource,
    target: &Path,
    options: &WriteOptions,
    overwrite: Overwrite,
    progress: ProgressFn<'_>,
) -> Result<()> {
    refuse_generic(source.layout(), target)?;
    let n = source.n_rows();
    let d = source.layout().obs_dim();
    let ends = source.episode_ends();
    // Raw size plus Blosc's worst-case overhead and LMDB's page slack.
    let raw_bytes = n * (d + ACTION_DIM + 1) * 4 + n + ends.len() * 8;
    let map_size = raw_bytes + raw_bytes / 4 + (64 << 20);
    atomic::write_dir(target, overwrite, |tmp| {
        let store = Arc::new(lmdb::LmdbStore::create(tmp, map_size)?);
        let flush = store.clone();
        let hook: zarr::WindowHook = Box::new(move || flush.flush_staged());
        write_arrays(source, target, store.clone(), options, progress, Some(hook))?;
        let store = Arc::try_unwrap(store).map_err(|_| SiftError::Write {
            path: target.to_path_buf(),
            message: "the LMDB store is still in use".into(),
        })?;
        store.finish()
    })
}

/// Writes any row source as a plain Zarr v2 directory store, atomically.
pub fn write_zarr_dir(
    source: &dyn RowSource,
    target: &Path,
    options: &WriteOptions,
    overwrite: Overwrite,
    progress: ProgressFn<'_>,
) -> Result<()> {
    refuse_generic(source.layout(), target)?;
    atomic::write_dir(target, overwrite, |tmp| {
        let store = zarrs::filesystem::FilesystemStore::new(tmp).map_err(|e| SiftError::Write {
            path: target.to_path_buf(),
            message: e.to_string(),
        })?;
        write_arrays(source, target, Arc::new(store), options, progress, None)
    })
}

/// Writes the five arrays of a dataset into a Zarr v2 store, chunk by chunk from the source.
fn write_arrays<S>(
    source: &dyn RowSource,
    target: &Path,
    store: Arc<S>,
    options: &WriteOptions,
    progress: ProgressFn<'_>,
    window_hook: Option<zarr::WindowHook>,
) -> Result<()>
where
    S: ?Sized
        + zarrs::storage::ReadableStorageTraits
        + zarrs::storage::WritableStorageTraits
        + 'static,
{
    let n = source.n_rows();
    let d = source.layout().obs_dim();
    let ends = nonempty_ends(source, target)?;
    let chunk_rows = options.chunk_rows.max(1);
    let total_chunks = 4 * n.div_ceil(chunk_rows) + 1;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let tick = || -> Result<()> {
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(k, total_chunks)
    };
    let mut writer = zarr::ZarrWriter::new(target, store, options.clone());
    if let Some(hook) = window_hook {
        writer = writer.with_window_hook(hook);
    }
    writer.write_group()?;
    if let Some(p) = source.provenance() {
        let attrs = serde_json::json!({ PROVENANCE_ATTRIBUTE: provenance_json(&p) });
        writer.write_group_attributes(&attrs)?;
    }
    use zarr::Dtype;
    let obs = writer.create_array("observations", n, d, Dtype::F32, chunk_rows)?;
    writer.write_chunks::<f32>(&obs, |start, buf| source.fill_obs(start, buf), &tick)?;
    let actions = writer.create_array("actions", n, ACTION_DIM, Dtype::F32, chunk_rows)?;
    writer.write_chunks::<f32>(
        &actions,
        |start, buf| source.fill_actions(start, buf),
        &tick,
    )?;
    let rewards = writer.create_array("rewards", n, 0, Dtype::F32, chunk_rows)?;
    writer.write_chunks::<f32>(
        &rewards,
        |start, buf| source.fill_rewards(start, buf),
        &tick,
    )?;
    let timeouts = writer.create_array("timeouts", n, 0, Dtype::Bool, chunk_rows)?;
    writer.write_chunks::<bool>(
        &timeouts,
        |start, buf| source.fill_timeouts(start, buf),
        &tick,
    )?;
    // One chunk holding every episode end, as the official files do.
    let n_eps = ends.len();
    let episode_ends = writer.create_array("episode_ends", n_eps, 0, Dtype::I64, n_eps)?;
    writer.write_chunks::<i64>(&episode_ends, |_, buf| buf.copy_from_slice(&ends), &tick)
}

/// The conventional labels sidecar of a dataset: `<dir>/<stem>.labels.csv` beside
/// `<dir>/<stem>.zarr` (or `.hdf5`, `.rrc22.hdf5`, `.npz`).
pub fn labels_sidecar(dataset: &Path) -> PathBuf {
    sidecar(dataset, "labels.csv")
}

/// Refuses an existing `path` unless `overwrite` replaces it: the check a command makes before
/// minutes of work (or before its first file of several), not after.
pub fn refuse_existing(path: &Path, overwrite: Overwrite) -> Result<()> {
    if overwrite == Overwrite::Refuse && std::fs::symlink_metadata(path).is_ok() {
        return Err(SiftError::Exists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// [`labels_sidecar`] when that file exists.
pub fn existing_labels_sidecar(dataset: &Path) -> Option<PathBuf> {
    let path = labels_sidecar(dataset);
    path.is_file().then_some(path)
}

/// `<dir>/<stem>.<suffix>` beside a dataset `<dir>/<stem>.zarr` (or `.hdf5`, `.npz`, ...).
pub fn sidecar(dataset: &Path, suffix: &str) -> PathBuf {
    let name = dataset
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name
        .strip_suffix(".zarr")
        .or_else(|| name.strip_suffix(".rrc22.hdf5"))
        .or_else(|| name.strip_suffix(".hdf5"))
        .or_else(|| name.strip_suffix(".h5"))
        .or_else(|| name.strip_suffix(".npz"))
        .or_else(|| name.strip_suffix(".mcap"))
        .unwrap_or(&name);
    dataset.with_file_name(format!("{stem}.{suffix}"))
}

/// Reads a labels file.
pub fn read_labels(path: &Path) -> Result<Labels> {
    let bytes = std::fs::read(path).map_err(|e| SiftError::io(path, "reading", e))?;
    Labels::parse(path, &bytes)
}

/// The conventional review file of a dataset: `<dir>/<stem>.review.csv`.
pub fn review_sidecar(dataset: &Path) -> PathBuf {
    sidecar(dataset, "review.csv")
}

/// Reads a review file; a file that does not exist yet is an empty review to be written
/// there (the first label creates it).
pub fn read_review(path: &Path) -> Result<Review> {
    match std::fs::read(path) {
        Ok(bytes) => Review::parse(path, &bytes),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Review::empty(path)),
        Err(e) => Err(SiftError::io(path, "reading", e)),
    }
}

/// Writes a review file atomically (a temporary sibling, then a rename over the old one).
pub fn write_review(review: &Review) -> Result<()> {
    write_text(&review.path, &review.to_csv(), Overwrite::Replace)
}

/// Writes a text file atomically (labels sidecars, JSON results).
pub fn write_text(path: &Path, text: &str, overwrite: Overwrite) -> Result<()> {
    atomic::write_file(path, overwrite, |file| {
        use std::io::Write;
        file.write_all(text.as_bytes())
            .map_err(|e| SiftError::io(path, "writing", e))
    })
}
