//! Zarr v2 arrays of a TriFinger dataset, read and written through zarrs over any store
//! (LMDB for the v1 format, a plain directory for Zarr directory stores).
//!
//! Codec, chunking, dtype and order come from each `.zarray`; nothing is assumed. Chunks are
//! decoded in parallel (rayon), each straight into its rows of the final buffer.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use serde::Deserialize;
use zarrs::array::{Array, ArrayBytes, ArrayMetadata};
use zarrs::metadata::v2::ArrayMetadataV2;
use zarrs::storage::{ReadableStorageTraits, StoreKey, WritableStorageTraits};

use super::{ArrayReader, RowHook};
use crate::error::{Result, SiftError};

/// The parts of a `.zarray` document that Sift checks itself before decoding.
#[derive(Debug, Clone, Deserialize)]
pub struct ZarrayHeader {
    /// Array shape.
    pub shape: Vec<u64>,
    /// Chunk shape.
    pub chunks: Vec<u64>,
    /// NumPy dtype string, for example `<f4`.
    pub dtype: String,
    /// `C` or `F`.
    #[serde(default = "default_order")]
    pub order: String,
    /// The compressor block (`id`, codec parameters) or null.
    pub compressor: Option<serde_json::Value>,
}

fn default_order() -> String {
    "C".into()
}

/// Reads the arrays of one Zarr v2 group.
pub struct ZarrReader<S: ?Sized> {
    path: PathBuf,
    storage: Arc<S>,
}

impl<S: ?Sized + ReadableStorageTraits + 'static> ZarrReader<S> {
    /// Wraps a store; `path` is only used in messages.
    pub fn new(path: &Path, storage: Arc<S>) -> Self {
        ZarrReader {
            path: path.to_path_buf(),
            storage,
        }
    }

    fn array_err(&self, array: &str, message: impl std::fmt::Display) -> SiftError {
        SiftError::Array {
            path: self.path.clone(),
            array: array.into(),
            message: message.to_string(),
        }
    }

    /// Parses an array's `.zarray`.
    pub fn header(&self, name: &str) -> Result<ZarrayHeader> {
        let key = StoreKey::new(format!("{name}/.zarray")).map_err(|e| self.array_err(name, e))?;
        let bytes = self
            .storage
            .get(&key)
            .map_err(|e| self.array_err(name, e))?
            .ok_or_else(|| SiftError::MissingArray {
                path: self.path.clone(),
                array: name.into(),
            })?;
        let header: ZarrayHeader = serde_json::from_slice(&bytes)
            .map_err(|e| self.array_err(name, format!("invalid .zarray: {e}")))?;
        if header.shape.len() != header.chunks.len() {
            return Err(self.array_err(
                name,
                format!(
                    "invalid .zarray: shape {:?} and chunks {:?} differ in rank",
                    header.shape, header.chunks
                ),
            ));
        }
        if header.chunks.contains(&0) {
            return Err(self.array_err(name, "invalid .zarray: a chunk dimension is 0"));
        }
        if header.order != "C" && header.shape.len() > 1 && header.shape[1] > 1 {
            return Err(self.array_err(
                name,
                format!("order '{}' is not supported (only C)", header.order),
            ));
        }
        Ok(header)
    }

    fn open(&self, name: &str) -> Result<Array<S>> {
        Array::open(self.storage.clone(), &format!("/{name}")).map_err(|e| self.array_err(name, e))
    }

    /// Decodes the chunks covering `rows` of a 1-D or 2-D array, calling
    /// `copy(chunk_bytes, first_row_in_chunk, dst_rows)` for each, in parallel.
    fn read_rows_bytes<T: Send>(
        &self,
        name: &str,
        rows: Range<usize>,
        width: usize,
        elem_bytes: usize,
        out: &mut [T],
        copy: impl Fn(&[u8], usize, &mut [T]) + Sync,
    ) -> Result<()> {
        let header = self.header(name)?;
        let chunk_rows = usize::try_from(header.chunks[0]).unwrap_or(usize::MAX);
        if header.shape.len() == 2 && header.chunks[1] != header.shape[1] {
            return Err(self.array_err(
                name,
                format!(
                    "chunks {:?} split a row; only whole-row chunks are supported",
                    header.chunks
                ),
            ));
        }
        let array = self.open(name)?;
        let rank = header.shape.len();
        // Split `out` into disjoint pieces, one per chunk, so chunks decode in parallel.
        let mut pieces: Vec<(u64, usize, usize, &mut [T])> = Vec::new();
        let mut rest = out;
        let mut row = rows.start;
        while row < rows.end {
            let chunk = row / chunk_rows;
            let chunk_end = ((chunk + 1) * chunk_rows).min(rows.end);
            let (head, tail) = rest.split_at_mut((chunk_end - row) * width);
            pieces.push((
                chunk as u64,
                row - chunk * chunk_rows,
                row - rows.start,
                head,
            ));
            rest = tail;
            row = chunk_end;
        }
        pieces
            .into_par_iter()
            .try_for_each(|(chunk, offset_rows, dst_row, dst)| -> Result<()> {
                let indices: Vec<u64> = if rank == 1 {
                    vec![chunk]
                } else {
                    vec![chunk, 0]
                };
                let bytes: Option<ArrayBytes<'static>> =
                    array
                        .retrieve_chunk_if_exists(&indices)
                        .map_err(|e| self.array_err(name, format!("chunk {chunk}: {e}")))?;
                let bytes = bytes.ok_or_else(|| {
                    self.array_err(name, format!("chunk {chunk} is missing from the store"))
                })?;
                let bytes = bytes
                    .into_fixed()
                    .map_err(|e| self.array_err(name, format!("chunk {chunk}: {e}")))?;
                let start = offset_rows * width * elem_bytes;
                let end = start + dst.len() * elem_bytes;
                let src = bytes.get(start..end).ok_or_else(|| {
                    self.array_err(
                        name,
                        format!(
                            "chunk {chunk} decodes to {} bytes, fewer than the {end} needed",
                            bytes.len()
                        ),
                    )
                })?;
                copy(src, dst_row, dst);
                Ok(())
            })
    }

    fn check_dtype(&self, name: &str, header: &ZarrayHeader, allowed: &[&str]) -> Result<()> {
        if allowed.contains(&header.dtype.as_str()) {
            Ok(())
        } else {
            Err(SiftError::Dtype {
                path: self.path.clone(),
                array: name.into(),
                found: header.dtype.clone(),
                expected: allowed.join(" or "),
            })
        }
    }
}

impl<S: ?Sized + ReadableStorageTraits + 'static> ArrayReader for ZarrReader<S> {
    fn shape(&self, name: &str) -> Result<Option<Vec<u64>>> {
        match self.header(name) {
            Ok(h) => Ok(Some(h.shape)),
            Err(SiftError::MissingArray { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn read_f32_rows(
        &self,
        name: &str,
        rows: Range<usize>,
        width: usize,
        out: &mut [f32],
        hook: Option<RowHook<'_>>,
    ) -> Result<()> {
        let header = self.header(name)?;
        self.check_dtype(name, &header, &["<f4", "float32"])?;
        self.read_rows_bytes(name, rows, width, 4, out, |src, dst_row, dst| {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
                *d = f32::from_ne_bytes([s[0], s[1], s[2], s[3]]);
            }
            if let Some(hook) = hook {
                hook(dst_row, dst);
            }
        })
    }

    fn read_bool_rows(&self, name: &str, rows: Range<usize>, out: &mut [bool]) -> Result<()> {
        let header = self.header(name)?;
        self.check_dtype(name, &header, &["|b1", "bool"])?;
        self.read_rows_bytes(name, rows, 1, 1, out, |src, _, dst| {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = *s != 0;
            }
        })
    }

    fn chunk_rows(&self, name: &str) -> Result<Option<usize>> {
        Ok(self
            .header(name)?
            .chunks
            .first()
            .and_then(|&c| usize::try_from(c).ok()))
    }

    fn attributes(&self) -> Result<Option<serde_json::Value>> {
        let key = StoreKey::new(".zattrs").map_err(|e| self.array_err(".zattrs", e))?;
        match self
            .storage
            .get(&key)
            .map_err(|e| self.array_err(".zattrs", e))?
        {
            None => Ok(None),
            Some(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|e| self.array_err(".zattrs", format!("invalid JSON: {e}"))),
        }
    }

    fn read_i64_all(&self, name: &str) -> Result<Vec<i64>> {
        let header = self.header(name)?;
        self.check_dtype(name, &header, &["<i8", "int64"])?;
        let n = usize::try_from(header.shape.first().copied().unwrap_or(0)).unwrap_or(0);
        super::check_alloc(&self.path, name, n, 8)?;
        let mut out = vec![0i64; n];
        self.read_rows_bytes(name, 0..n, 1, 8, &mut out, |src, _, dst| {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(8)) {
                let mut b = [0u8; 8];
                b.copy_from_slice(s);
                *d = i64::from_ne_bytes(b);
            }
        })?;
        Ok(out)
    }
}

/// How a writer encodes arrays.
#[derive(Debug, Clone)]
pub struct WriteOptions {
    /// Rows per chunk of the 2-D and 1-D per-transition arrays.
    pub chunk_rows: usize,
    /// The Blosc compressor name (`lz4`, `zstd`, `blosclz`, `zlib`).
    pub cname: String,
    /// Compression level 0..9.
    pub clevel: u8,
    /// Blosc byte shuffle.
    pub shuffle: bool,
}

impl WriteOptions {
    /// The defaults, with the row chunking of the dataset's source file where it had one
    /// (HDF5 chunks are not rows, so RRC22 sources get the v1 default).
    pub fn like_source(origin: &crate::dataset::Origin) -> Self {
        let mut options = WriteOptions::default();
        if let Some(rows) = origin.chunk_rows.filter(|&r| r > 0) {
            options.chunk_rows = rows;
        }
        options
    }
}

impl Default for WriteOptions {
    /// The official format's choice: Blosc lz4, level 5, byte shuffle, 16384-row chunks.
    fn default() -> Self {
        WriteOptions {
            chunk_rows: 16384,
            cname: "lz4".into(),
            clevel: 5,
            shuffle: true,
        }
    }
}

/// Writes the arrays of one Zarr v2 group.
pub struct ZarrWriter<S: ?Sized> {
    path: PathBuf,
    storage: Arc<S>,
    options: WriteOptions,
    /// Runs after each window of chunks (an LMDB store writes its staged chunks in order there).
    window_hook: Option<WindowHook>,
}

/// What [`ZarrWriter`] calls after each window of encoded chunks.
pub type WindowHook = Box<dyn Fn() -> Result<()> + Send + Sync>;

/// Chunks encoded in parallel per window, per worker thread: enough to keep every core busy to
/// the window's end, few enough that a window's compressed chunks are a few MiB.
const WINDOW_CHUNKS_PER_THREAD: usize = 8;

/// An array being written: its zarrs handle and geometry.
pub struct ArrayOut<S: ?Sized> {
    array: Array<S>,
    name: String,
    n_rows: usize,
    /// Columns; 0 for a 1-D array.
    width: usize,
    chunk_rows: usize,
}

impl<S: ?Sized> ArrayOut<S> {
    /// Number of chunks along the rows.
    pub fn n_chunks(&self) -> usize {
        self.n_rows.div_ceil(self.chunk_rows)
    }
}

/// What an array holds, for its `.zarray`.
#[derive(Debug, Clone, Copy)]
pub enum Dtype {
    /// Little-endian float32 (`<f4`).
    F32,
    /// Bool (`|b1`).
    Bool,
    /// Little-endian int64 (`<i8`).
    I64,
}

impl Dtype {
    fn numpy(self) -> &'static str {
        match self {
            Dtype::F32 => "<f4",
            Dtype::Bool => "|b1",
            Dtype::I64 => "<i8",
        }
    }
    fn fill(self) -> serde_json::Value {
        match self {
            Dtype::F32 => serde_json::json!(0.0),
            Dtype::Bool => serde_json::json!(false),
            Dtype::I64 => serde_json::json!(0),
        }
    }
}

impl<S: ?Sized + ReadableStorageTraits + WritableStorageTraits + 'static> ZarrWriter<S> {
    /// Wraps a store; `path` is only used in messages.
    pub fn new(path: &Path, storage: Arc<S>, options: WriteOptions) -> Self {
        ZarrWriter {
            path: path.to_path_buf(),
            storage,
            options,
            window_hook: None,
        }
    }

    /// Calls `hook` after each window of chunks and after the last.
    pub fn with_window_hook(mut self, hook: WindowHook) -> Self {
        self.window_hook = Some(hook);
        self
    }

    fn err(&self, message: impl std::fmt::Display) -> SiftError {
        SiftError::Write {
            path: self.path.clone(),
            message: message.to_string(),
        }
    }

    /// Writes the root `.zgroup`.
    pub fn write_group(&self) -> Result<()> {
        let key = StoreKey::new(".zgroup").map_err(|e| self.err(e))?;
        self.storage
            .set(&key, b"{\n    \"zarr_format\": 2\n}".to_vec().into())
            .map_err(|e| self.err(e))
    }

    /// Writes the root `.zattrs`.
    pub fn write_group_attributes(&self, attrs: &serde_json::Value) -> Result<()> {
        let key = StoreKey::new(".zattrs").map_err(|e| self.err(e))?;
        let bytes = serde_json::to_vec(attrs).map_err(|e| self.err(e))?;
        self.storage
            .set(&key, bytes.into())
            .map_err(|e| self.err(e))
    }

    /// Creates an array and writes its metadata; `width` is 0 for a 1-D array.
    pub fn create_array(
        &self,
        name: &str,
        n_rows: usize,
        width: usize,
        dtype: Dtype,
        chunk_rows: usize,
    ) -> Result<ArrayOut<S>> {
        let (shape, chunks) = if width == 0 {
            (vec![n_rows as u64], vec![chunk_rows as u64])
        } else {
            (
                vec![n_rows as u64, width as u64],
                vec![chunk_rows as u64, width as u64],
            )
        };
        let metadata = serde_json::json!({
            "zarr_format": 2,
            "shape": shape,
            "chunks": chunks,
            "dtype": dtype.numpy(),
            "compressor": {
                "id": "blosc",
                "cname": self.options.cname,
                "clevel": self.options.clevel,
                "shuffle": u8::from(self.options.shuffle),
                "blocksize": 0
            },
            "fill_value": dtype.fill(),
            "filters": null,
            "order": "C"
        });
        let metadata: ArrayMetadataV2 =
            serde_json::from_value(metadata).map_err(|e| self.err(format!("{name}: {e}")))?;
        let array = Array::new_with_metadata(
            self.storage.clone(),
            &format!("/{name}"),
            ArrayMetadata::V2(metadata),
        )
        .map_err(|e| self.err(format!("{name}: {e}")))?;
        array
            .store_metadata()
            .map_err(|e| self.err(format!("{name}: {e}")))?;
        Ok(ArrayOut {
            array,
            name: name.to_string(),
            n_rows,
            width,
            chunk_rows: chunk_rows.max(1),
        })
    }

    /// Encodes and stores every chunk of an array in parallel.
    ///
    /// `fill(start_row, buf)` fills `buf`, already sized to the chunk's rows, from row
    /// `start_row`; a last, partial chunk is padded with the fill value before encoding, as Zarr v2
    /// stores edge chunks whole. `on_chunk` runs after each stored chunk and may stop the write.
    pub fn write_chunks<T: zarrs::array::Element + Default + Clone + Send>(
        &self,
        out: &ArrayOut<S>,
        fill: impl Fn(usize, &mut [T]) + Sync,
        on_chunk: &(dyn Fn() -> Result<()> + Sync),
    ) -> Result<()> {
        let options = zarrs::array::CodecOptions::default().with_store_empty_chunks(true);
        let cols = out.width.max(1);
        let chunk_len = out.chunk_rows * cols;
        let window = WINDOW_CHUNKS_PER_THREAD * rayon::current_num_threads().max(1);
        let n_chunks = out.n_chunks();
        for first in (0..n_chunks.max(1)).step_by(window) {
            (first..(first + window).min(n_chunks))
                .into_par_iter()
                .try_for_each_init(
                    || Vec::<T>::with_capacity(chunk_len),
                    |buf, chunk| -> Result<()> {
                        let start = chunk * out.chunk_rows;
                        let rows = (start + out.chunk_rows).min(out.n_rows) - start;
                        buf.clear();
                        buf.resize(chunk_len, T::default());
                        fill(start, &mut buf[..rows * cols]);
                        let indices: Vec<u64> = if out.width == 0 {
                            vec![chunk as u64]
                        } else {
                            vec![chunk as u64, 0]
                        };
                        out.array
                            .store_chunk_opt(&indices, buf.as_slice(), &options)
                            .map_err(|e| self.err(format!("{}: chunk {chunk}: {e}", out.name)))?;
                        on_chunk()
                    },
                )?;
            if let Some(hook) = &self.window_hook {
                hook()?;
            }
        }
        Ok(())
    }

    /// The options in use.
    pub fn options(&self) -> &WriteOptions {
        &self.options
    }
}
