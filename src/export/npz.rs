//! The `.npz` writer: a stored (not deflated) zip of `.npy` arrays with D4RL's keys, streamed
//! block by block from any [`RowSource`].

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use crate::dataset::RowSource;
use crate::error::{Result, SiftError};
use crate::formats::{Overwrite, ProgressFn, atomic};

/// Fills a block of an f32 array from its first row.
type FillFn<'a> = dyn Fn(usize, &mut [f32]) + Sync + 'a;

/// Rows per block when streaming arrays into the `.npz` (one progress tick each).
const NPZ_BLOCK_ROWS: usize = 65_536;
/// Rows each thread fills at a time inside a block (rotating rows is the costly part).
const NPZ_FILL_ROWS: usize = 4096;

/// The `.npy` v1.0 header of a little-endian C-order array (padded to 64 bytes, as NumPy does).
fn npy_header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let shape = match shape {
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // magic (6) + version (2) + header length (2) + dict + newline: a multiple of 64.
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Streams a row source into a `.npz` (stored, not deflated: the arrays are mostly
/// incompressible floats, and NumPy can then memory-map nothing but read it fast).
pub fn write_npz(
    source: &dyn RowSource,
    target: &Path,
    overwrite: Overwrite,
    progress: ProgressFn<'_>,
) -> Result<()> {
    let n = source.n_rows();
    let d = source.layout().obs_dim();
    let ends = crate::formats::nonempty_ends(source, target)?;
    let blocks = n.div_ceil(NPZ_BLOCK_ROWS);
    let total = 5 * blocks + 1;
    let mut done = 0;
    let werr = |e: zip::result::ZipError| SiftError::Write {
        path: target.to_path_buf(),
        message: e.to_string(),
    };
    let ioerr = |e: std::io::Error| SiftError::io(target, "writing", e);
    atomic::write_file(target, overwrite, |file| {
        let mut zip = zip::ZipWriter::new(std::io::BufWriter::with_capacity(1 << 20, file));
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(true);
        let mut bytes: Vec<u8> = Vec::new();
        // f32 arrays: observations, actions, rewards.
        let float_arrays: [(&str, usize, &FillFn<'_>); 3] = [
            ("observations", d, &|s, b| source.fill_obs(s, b)),
            ("actions", source.layout().action_dim(), &|s, b| {
                source.fill_actions(s, b)
            }),
            ("rewards", 1, &|s, b| source.fill_rewards(s, b)),
        ];
        let mut floats: Vec<f32> = Vec::new();
        for (name, width, fill) in float_arrays {
            zip.start_file(format!("{name}.npy"), options)
                .map_err(werr)?;
            let shape: &[usize] = if width == 1 { &[n] } else { &[n, width] };
            zip.write_all(&npy_header("<f4", shape)).map_err(ioerr)?;
            for b in 0..blocks {
                let start = b * NPZ_BLOCK_ROWS;
                let rows = NPZ_BLOCK_ROWS.min(n - start);
                floats.clear();
                floats.resize(rows * width, 0.0);
                bytes.clear();
                bytes.resize(rows * width * 4, 0);
                // Fill and encode in parallel, then write in order.
                floats
                    .par_chunks_mut(NPZ_FILL_ROWS * width)
                    .zip(bytes.par_chunks_mut(NPZ_FILL_ROWS * width * 4))
                    .enumerate()
                    .for_each(|(i, (f, b))| {
                        fill(start + i * NPZ_FILL_ROWS, f);
                        for (v, out) in f.iter().zip(b.chunks_exact_mut(4)) {
                            out.copy_from_slice(&v.to_le_bytes());
                        }
                    });
                zip.write_all(&bytes).map_err(ioerr)?;
                done += 1;
                progress(done, total)?;
            }
        }
        // Booleans: timeouts as stored; terminals all false (a TriFinger episode only ends by
        // its time limit).
        let mut flags = Vec::new();
        for name in ["timeouts", "terminals"] {
            zip.start_file(format!("{name}.npy"), options)
                .map_err(werr)?;
            zip.write_all(&npy_header("|b1", &[n])).map_err(ioerr)?;
            for b in 0..blocks {
                let start = b * NPZ_BLOCK_ROWS;
                let rows = NPZ_BLOCK_ROWS.min(n - start);
                flags.clear();
                flags.resize(rows, false);
                if name == "timeouts" {
                    source.fill_timeouts(start, &mut flags);
                }
                bytes.clear();
                bytes.extend(flags.iter().map(|&f| u8::from(f)));
                zip.write_all(&bytes).map_err(ioerr)?;
                done += 1;
                progress(done, total)?;
            }
        }
        zip.start_file("episode_ends.npy", options).map_err(werr)?;
        zip.write_all(&npy_header("<i8", &[ends.len()]))
            .map_err(ioerr)?;
        bytes.clear();
        bytes.extend(ends.iter().flat_map(|v| v.to_le_bytes()));
        zip.write_all(&bytes).map_err(ioerr)?;
        if let Some(p) = source.provenance() {
            // Which copy each episode is (0 raw, 1 = -120, 2 = -240) and its source episode.
            zip.start_file("episode_rotation_k.npy", options)
                .map_err(werr)?;
            zip.write_all(&npy_header("|u1", &[p.len()]))
                .map_err(ioerr)?;
            let k: Vec<u8> = p.iter().map(|e| e.rotation.k() as u8).collect();
            zip.write_all(&k).map_err(ioerr)?;
            zip.start_file("episode_source.npy", options)
                .map_err(werr)?;
            zip.write_all(&npy_header("<i8", &[p.len()]))
                .map_err(ioerr)?;
            let s: Vec<u8> = p
                .iter()
                .flat_map(|e| (e.source_episode as i64).to_le_bytes())
                .collect();
            zip.write_all(&s).map_err(ioerr)?;
        }
        let writer = zip.finish().map_err(werr)?;
        writer
            .into_inner()
            .map_err(|e| SiftError::io(target, "writing", e.into_error()))?;
        done += 1;
        progress(done, total)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_headers_are_padded_like_numpy() {
        let h = npy_header("<f4", &[3, 97]);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(text.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 97), }"));
        assert!(text.ends_with('\n'));
        let one = npy_header("|b1", &[5]);
        assert!(
            std::str::from_utf8(&one[10..])
                .unwrap()
                .contains("'shape': (5,)")
        );
    }
}
