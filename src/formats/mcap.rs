//! MCAP files written by Sift (`sift export --format mcap`) read back as datasets: the
//! `/sift/transitions` channel holds every transition in full (see `formats::mcap_schema`); the other
//! channels (Foxglove transforms and scene) are ignored.
//!
//! The file is decoded once into in-memory arrays, which then serve the common reader
//! ([`super::read_with`]) like any other format, so episode ranges, layout detection, the clip and
//! the finiteness check behave the same.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use prost::Message as _;

use super::mcap_schema::{PROVENANCE_KEY, TRANSITIONS_TOPIC, Transition};
use super::{ArrayReader, RowHook};
use crate::dataset::ACTION_DIM;
use crate::error::{Result, SiftError};

/// MCAP's magic, the first 8 bytes of the file.
pub const MCAP_MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];

/// The arrays of a Sift MCAP file.
#[derive(Debug)]
pub struct McapReader {
    path: PathBuf,
    obs_dim: usize,
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    timeouts: Vec<bool>,
    episode_ends: Vec<i64>,
    provenance: Option<serde_json::Value>,
}

fn bad(path: &Path, message: impl Into<String>) -> SiftError {
    SiftError::Array {
        path: path.to_path_buf(),
        array: TRANSITIONS_TOPIC.into(),
        message: message.into(),
    }
}

/// Largest believable ratio of a chunk's uncompressed to compressed size (zstd and lz4 reach a
/// few hundred only on long runs of one byte).
const MAX_CHUNK_RATIO: u64 = 1024;

/// Calls `on_message(topic, channel metadata, data)` for every message of the file, in file
/// order.
///
/// Chunks are decompressed here rather than by the mcap crate's `MessageStream`: its chunk
/// reader sizes its buffers from lengths inside the chunk without a bound, so one flipped bit
/// is an abort (found by `sift bench corrupt`). Here a chunk's claimed size is bounded by its
/// compressed size and by Sift's allocation limit, its CRC is checked (the writer stores it),
/// and its records are parsed with the crate's bounded linear reader over the decompressed bytes.
fn for_each_message(
    path: &Path,
    bytes: &[u8],
    mut on_message: impl FnMut(&str, &std::collections::BTreeMap<String, String>, &[u8]) -> Result<()>,
) -> Result<()> {
    use mcap::records::Record;
    let mut channels: HashMap<u16, (String, std::collections::BTreeMap<String, String>)> =
        HashMap::new();
    let mut handle = |record: Record<'_>, k: usize| -> Result<()> {
        match record {
            Record::Channel(c) => {
                channels.insert(c.id, (c.topic, c.metadata));
            }
            Record::Message { header, data } => {
                let (topic, meta) = channels.get(&header.channel_id).ok_or_else(|| {
                    bad(
                        path,
                        format!(
                            "record {k}: message on unknown channel {}",
                            header.channel_id
                        ),
                    )
                })?;
                on_message(topic, meta, &data)?;
            }
            _ => {}
        }
        Ok(())
    };
    let records = mcap::read::LinearReader::new(bytes)
        .map_err(|e| bad(path, format!("not a readable MCAP file: {e}")))?;
    for (k, record) in records.enumerate() {
        let record = record.map_err(|e| bad(path, format!("record {k}: {e}")))?;
        let Record::Chunk { header, data } = record else {
            handle(record, k)?;
            continue;
        };
        let limit = header
            .compressed_size
            .saturating_mul(MAX_CHUNK_RATIO)
            .max(1 << 20);
        if header.uncompressed_size > limit {
            return Err(bad(
                path,
                format!(
                    "record {k}: a chunk of {} compressed bytes claims {} uncompressed",
                    header.compressed_size, header.uncompressed_size
                ),
            ));
        }
        let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
        super::check_alloc(path, "mcap chunk", size, 1)?;
        let content: Vec<u8> = match header.compression.as_str() {
            "" => data.into_owned(),
            "zstd" => zstd::bulk::decompress(&data, size)
                .map_err(|e| bad(path, format!("record {k}: zstd chunk: {e}")))?,
            other => {
                return Err(bad(
                    path,
                    format!("record {k}: unsupported chunk compression '{other}'"),
                ));
            }
        };
        if content.len() != size {
            return Err(bad(
                path,
                format!(
                    "record {k}: chunk holds {} bytes, its header says {size}",
                    content.len()
                ),
            ));
        }
        if header.uncompressed_crc != 0 && crc32fast::hash(&content) != header.uncompressed_crc {
            return Err(bad(
                path,
                format!("record {k}: chunk CRC mismatch (the chunk is corrupt)"),
            ));
        }
        for (j, inner) in mcap::read::LinearReader::sans_magic(&content).enumerate() {
            let inner =
                inner.map_err(|e| bad(path, format!("record {k}, inner record {j}: {e}")))?;
            handle(inner, k)?;
        }
    }
    Ok(())
}

impl McapReader {
    /// Reads and decodes every transition of the file.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| SiftError::io(path, "reading", e))?;
        Self::from_bytes(path, &bytes)
    }

    /// Decodes the transitions of an MCAP file's bytes.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let mut reader = McapReader {
            path: path.to_path_buf(),
            obs_dim: 0,
            observations: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            timeouts: Vec::new(),
            episode_ends: Vec::new(),
            provenance: None,
        };
        let mut t = Transition::default();
        let mut last: Option<(u32, u32)> = None;
        let mut seen_channel = false;
        for_each_message(path, bytes, |topic, meta, data| {
            if topic != TRANSITIONS_TOPIC {
                return Ok(());
            }
            if !seen_channel {
                seen_channel = true;
                reader.obs_dim = meta
                    .get("obs_dim")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| bad(path, "channel metadata lacks obs_dim"))?;
                if let Some(p) = meta.get(PROVENANCE_KEY) {
                    let value: serde_json::Value = serde_json::from_str(p)
                        .map_err(|e| bad(path, format!("provenance metadata: {e}")))?;
                    reader.provenance =
                        Some(serde_json::json!({ super::PROVENANCE_ATTRIBUTE: value }));
                }
            }
            t.clear();
            t.merge(data)
                .map_err(|e| bad(path, format!("transition {}: {e}", reader.rewards.len())))?;
            let row = reader.rewards.len();
            if t.observation.len() != reader.obs_dim || t.action.len() != ACTION_DIM {
                return Err(bad(
                    path,
                    format!(
                        "transition {row}: {} observation and {} action values, expected {} and {ACTION_DIM}",
                        t.observation.len(),
                        t.action.len(),
                        reader.obs_dim
                    ),
                ));
            }
            // Episodes whole and in order: the step restarts at 0 exactly when the episode
            // index moves on by one.
            let in_order = match last {
                None => t.episode == 0 && t.step == 0,
                Some((e, s)) => {
                    (t.episode == e && t.step == s + 1) || (t.episode == e + 1 && t.step == 0)
                }
            };
            if !in_order {
                return Err(bad(
                    path,
                    format!(
                        "transition {row}: episode {} step {} does not follow {:?}",
                        t.episode, t.step, last
                    ),
                ));
            }
            if let Some((e, _)) = last
                && t.episode != e
            {
                reader.episode_ends.push(row as i64 - 1);
            }
            last = Some((t.episode, t.step));
            super::check_alloc(path, "observations", (row + 1) * reader.obs_dim, 4)?;
            reader.observations.extend_from_slice(&t.observation);
            reader.actions.extend_from_slice(&t.action);
            reader.rewards.push(t.reward);
            reader.timeouts.push(t.timeout);
            Ok(())
        })?;
        if !seen_channel {
            return Err(SiftError::MissingArray {
                path: path.to_path_buf(),
                array: TRANSITIONS_TOPIC.into(),
            });
        }
        if !reader.rewards.is_empty() {
            reader.episode_ends.push(reader.rewards.len() as i64 - 1);
        }
        Ok(reader)
    }
}

impl ArrayReader for McapReader {
    fn shape(&self, name: &str) -> Result<Option<Vec<u64>>> {
        let n = self.rewards.len() as u64;
        Ok(match name {
            "observations" => Some(vec![n, self.obs_dim as u64]),
            "actions" => Some(vec![n, ACTION_DIM as u64]),
            "rewards" | "timeouts" => Some(vec![n]),
            "episode_ends" => Some(vec![self.episode_ends.len() as u64]),
            _ => None,
        })
    }

    fn read_f32_rows(
        &self,
        name: &str,
        rows: Range<usize>,
        width: usize,
        out: &mut [f32],
        hook: Option<RowHook<'_>>,
    ) -> Result<()> {
        let src = match name {
            "observations" => &self.observations,
            "actions" => &self.actions,
            "rewards" => &self.rewards,
            _ => {
                return Err(SiftError::MissingArray {
                    path: self.path.clone(),
                    array: name.into(),
                });
            }
        };
        let w = width.max(1);
        let piece = src
            .get(rows.start * w..rows.end * w)
            .ok_or_else(|| bad(&self.path, format!("{name}: rows {rows:?} out of range")))?;
        out.copy_from_slice(piece);
        if let Some(hook) = hook {
            super::hook_in_blocks(out, width, hook);
        }
        Ok(())
    }

    fn read_bool_rows(&self, name: &str, rows: Range<usize>, out: &mut [bool]) -> Result<()> {
        if name != "timeouts" {
            return Err(SiftError::MissingArray {
                path: self.path.clone(),
                array: name.into(),
            });
        }
        let piece = self
            .timeouts
            .get(rows.clone())
            .ok_or_else(|| bad(&self.path, format!("timeouts: rows {rows:?} out of range")))?;
        out.copy_from_slice(piece);
        Ok(())
    }

    fn read_i64_all(&self, name: &str) -> Result<Vec<i64>> {
        if name != "episode_ends" {
            return Err(SiftError::MissingArray {
                path: self.path.clone(),
                array: name.into(),
            });
        }
        Ok(self.episode_ends.clone())
    }

    fn attributes(&self) -> Result<Option<serde_json::Value>> {
        Ok(self.provenance.clone())
    }
}
