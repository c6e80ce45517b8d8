//! The RRC22 release (rrc_2022_datasets): one HDF5 file with `observations`, `actions`, `rewards`
//! and `episode_ends`, gzip-compressed, in the older observation layout.
//!
//! Read with `rust-hdf5`, a pure-Rust implementation, so a fresh machine needs no libhdf5 and no
//! CMake to build Sift.

use std::ops::Range;
use std::path::{Path, PathBuf};

use rust_hdf5::{DatatypeMessage, H5Dataset, H5File};

use super::{ArrayReader, RowHook};
use crate::error::{Result, SiftError};

/// An open RRC22 file.
pub struct Hdf5Reader {
    path: PathBuf,
    file: H5File,
}

impl Hdf5Reader {
    /// Opens the file.
    pub fn open(path: &Path) -> Result<Self> {
        let file = H5File::open(path).map_err(|e| SiftError::UnknownFormat {
            path: path.to_path_buf(),
            reason: format!("HDF5: {e}"),
        })?;
        Ok(Hdf5Reader {
            path: path.to_path_buf(),
            file,
        })
    }

    fn err(&self, array: &str, message: impl std::fmt::Display) -> SiftError {
        SiftError::Array {
            path: self.path.clone(),
            array: array.into(),
            message: message.to_string(),
        }
    }

    fn dataset(&self, name: &str) -> Result<H5Dataset> {
        if !self.file.dataset_names().iter().any(|n| n == name) {
            return Err(SiftError::MissingArray {
                path: self.path.clone(),
                array: name.into(),
            });
        }
        self.file.dataset(name).map_err(|e| self.err(name, e))
    }

    fn check_type(&self, name: &str, ds: &H5Dataset, float: bool, size: u32) -> Result<()> {
        let dtype = ds.datatype().map_err(|e| self.err(name, e))?;
        let ok = match dtype {
            DatatypeMessage::FloatingPoint { size: s, .. } => float && s == size,
            DatatypeMessage::FixedPoint {
                size: s, signed, ..
            } => !float && signed && s == size,
            _ => false,
        };
        if ok {
            Ok(())
        } else {
            Err(SiftError::Dtype {
                path: self.path.clone(),
                array: name.into(),
                found: format!("{dtype:?}").chars().take(60).collect(),
                expected: if float { "float32" } else { "int64" }.into(),
            })
        }
    }

    fn read_rows<T: rust_hdf5::types::H5Type>(
        &self,
        name: &str,
        ds: &H5Dataset,
        rows: Range<usize>,
        out: &mut [T],
    ) -> Result<()> {
        let shape = ds.shape();
        let mut starts = vec![0usize; shape.len()];
        let mut counts = shape.clone();
        if let (Some(s), Some(c)) = (starts.first_mut(), counts.first_mut()) {
            *s = rows.start;
            *c = rows.len();
        }
        ds.read_slice_into(out, &starts, &counts)
            .map_err(|e| self.err(name, e))
    }
}

impl ArrayReader for Hdf5Reader {
    fn shape(&self, name: &str) -> Result<Option<Vec<u64>>> {
        match self.dataset(name) {
            Ok(ds) => Ok(Some(ds.shape().into_iter().map(|d| d as u64).collect())),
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
        let ds = self.dataset(name)?;
        self.check_type(name, &ds, true, 4)?;
        self.read_rows(name, &ds, rows, out)?;
        if let Some(hook) = hook {
            super::hook_in_blocks(out, width, hook);
        }
        Ok(())
    }

    fn read_bool_rows(&self, name: &str, rows: Range<usize>, out: &mut [bool]) -> Result<()> {
        let ds = self.dataset(name)?;
        let mut bytes = vec![0u8; out.len()];
        self.read_rows(name, &ds, rows, &mut bytes)?;
        for (o, b) in out.iter_mut().zip(bytes) {
            *o = b != 0;
        }
        Ok(())
    }

    fn read_i64_all(&self, name: &str) -> Result<Vec<i64>> {
        let ds = self.dataset(name)?;
        self.check_type(name, &ds, false, 8)?;
        let n = ds.total_elements();
        super::check_alloc(&self.path, name, n, 8)?;
        let mut out = vec![0i64; n];
        ds.read_raw_into(&mut out).map_err(|e| self.err(name, e))?;
        Ok(out)
    }
}

/// Rows per HDF5 chunk of the files [`write_rrc22`] writes.
const RRC22_CHUNK_ROWS: usize = 4096;

/// Writes `ds` as an RRC22 HDF5 file (observations permuted into the RRC22 field order,
/// deflate-compressed chunks), atomically. Used to make test and campaign inputs in the
/// challenge-era format from any dataset.
pub fn write_rrc22(ds: &crate::Dataset, target: &Path, overwrite: super::Overwrite) -> Result<()> {
    use crate::dataset::{Layout, LayoutKind};
    let from = ds.layout();
    if !from.is_trifinger() {
        return Err(crate::error::SiftError::Layout {
            path: target.to_path_buf(),
            message: "RRC22 files hold TriFinger observations; write data of other robots with \
                      `sift export --format lerobot`"
                .into(),
        });
    }
    let to = Layout::new(from.task, LayoutKind::Rrc22);
    let d = to.obs_dim();
    let n = ds.n_transitions();
    let mut obs = vec![0.0f32; n * d];
    for (dst, src) in obs
        .chunks_exact_mut(d)
        .zip(ds.observations().chunks_exact(d))
    {
        for f in from.fields() {
            dst[to.range(f.name)].copy_from_slice(&src[f.range.clone()]);
        }
    }
    let err = |array: &str, e: rust_hdf5::Hdf5Error| SiftError::Write {
        path: target.to_path_buf(),
        message: format!("{array}: {e}"),
    };
    super::atomic::write_path(target, overwrite, |tmp| {
        let file = H5File::create(tmp).map_err(|e| err("file", e))?;
        let rows = RRC22_CHUNK_ROWS.min(n).max(1);
        file.new_dataset::<f32>()
            .shape([n, d])
            .chunk(&[rows, d])
            .deflate(4)
            .create("observations")
            .and_then(|a| a.write_raw(&obs))
            .map_err(|e| err("observations", e))?;
        file.new_dataset::<f32>()
            .shape([n, crate::dataset::layout::ACTION_DIM])
            .chunk(&[rows, crate::dataset::layout::ACTION_DIM])
            .deflate(4)
            .create("actions")
            .and_then(|a| a.write_raw(ds.actions()))
            .map_err(|e| err("actions", e))?;
        file.new_dataset::<f32>()
            .shape([n])
            .chunk(&[rows])
            .deflate(4)
            .create("rewards")
            .and_then(|a| a.write_raw(ds.rewards()))
            .map_err(|e| err("rewards", e))?;
        let ends = ds.episode_ends();
        file.new_dataset::<i64>()
            .shape([ends.len()])
            .create("episode_ends")
            .and_then(|a| a.write_raw(&ends))
            .map_err(|e| err("episode_ends", e))?;
        file.close().map_err(|e| err("file", e))
    })
}
