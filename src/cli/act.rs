//! `sift act`: run a policy over observations from stdin, actions to stdout, so any harness in
//! any language can drive it.
//!
//! Binary protocol (default): each observation is `obs_dim` little-endian f32 (no header), each
//! answer 9 little-endian f32. Rows are answered as soon as they arrive (the output is flushed
//! whenever no further input is waiting), so a simulator can step one observation at a time;
//! rows that arrive together are batched through the network. `--json`: one JSON array of
//! numbers per line in, one per line out.

use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;

use sift::dataset::layout::ACTION_DIM;

/// Arguments of `sift act`.
#[derive(Debug, Args)]
pub struct ActArgs {
    /// The policy directory written by `sift train-bc`.
    policy: PathBuf,
    /// JSON lines instead of raw little-endian f32 rows.
    #[arg(long)]
    json: bool,
}

/// Most rows put through the network at once.
const MAX_BATCH_ROWS: usize = 1024;

/// Runs `sift act`.
pub fn run(args: &ActArgs) -> Result<ExitCode> {
    let mut policy = sift::formats::policy::read_policy(&args.policy)?;
    let stdin = std::io::stdin().lock();
    let stdout = std::io::stdout().lock();
    let mut reader = BufReader::with_capacity(1 << 16, stdin);
    let mut writer = BufWriter::with_capacity(1 << 16, stdout);
    if args.json {
        act_json(&mut policy, &mut reader, &mut writer)?;
    } else {
        act_binary(&mut policy, &mut reader, &mut writer)?;
    }
    writer.flush().context("writing actions")?;
    Ok(ExitCode::SUCCESS)
}

/// Reads `buf.len()` bytes unless the input ends first; returns how many were read.
fn read_full(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

fn act_binary(
    policy: &mut sift::bc::Policy,
    reader: &mut BufReader<impl Read>,
    writer: &mut impl Write,
) -> Result<()> {
    let d = policy.obs_dim();
    let row_bytes = d * 4;
    let mut bytes = vec![0u8; row_bytes];
    let mut obs: Vec<f32> = Vec::with_capacity(MAX_BATCH_ROWS * d);
    let mut actions = vec![0.0f32; MAX_BATCH_ROWS * ACTION_DIM];
    let mut row_index = 0usize;
    loop {
        obs.clear();
        // The first row of a batch waits for input; further rows only if already buffered.
        loop {
            let n = read_full(reader, &mut bytes).context("reading observations from stdin")?;
            if n == 0 {
                break;
            }
            if n < row_bytes {
                bail!(
                    "stdin ended inside observation row {}: {n} of {row_bytes} bytes \
                     ({d} little-endian f32 a row)",
                    row_index + obs.len() / d
                );
            }
            obs.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            );
            if obs.len() / d >= MAX_BATCH_ROWS || reader.buffer().len() < row_bytes {
                break;
            }
        }
        let rows = obs.len() / d;
        if rows == 0 {
            return Ok(());
        }
        let out = &mut actions[..rows * ACTION_DIM];
        policy
            .act(&obs, out)
            .with_context(|| format!("observation rows {row_index}..{}", row_index + rows))?;
        for a in out.iter() {
            writer.write_all(&a.to_le_bytes())?;
        }
        row_index += rows;
        if reader.buffer().is_empty() {
            writer.flush().context("writing actions")?;
        }
    }
}

fn act_json(
    policy: &mut sift::bc::Policy,
    reader: &mut impl BufRead,
    writer: &mut impl Write,
) -> Result<()> {
    let d = policy.obs_dim();
    let mut actions = [0.0f32; ACTION_DIM];
    for (i, line) in reader.lines().enumerate() {
        let line = line.context("reading observations from stdin")?;
        if line.trim().is_empty() {
            continue;
        }
        let obs: Vec<f32> = serde_json::from_str(&line)
            .with_context(|| format!("stdin line {}: not a JSON array of numbers", i + 1))?;
        if obs.len() != d {
            bail!(
                "stdin line {}: {} values, the policy expects {d}",
                i + 1,
                obs.len()
            );
        }
        policy
            .act(&obs, &mut actions)
            .with_context(|| format!("stdin line {}", i + 1))?;
        serde_json::to_writer(&mut *writer, &actions[..])?;
        writer.write_all(b"\n")?;
        writer.flush().context("writing actions")?;
    }
    Ok(())
}
