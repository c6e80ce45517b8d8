//! `sift bench corrupt`: a seeded corruption campaign against every reader.
//!
//! A small base dataset (by default the first episodes of the built-in sample) is written in
//! each format Sift reads — v1 (Zarr v2 in LMDB), a Zarr v2 directory store, RRC22 HDF5, MCAP
//! and a LeRobot v3.0 folder (read with its generic layout) — and each case applies one seeded
//! mutation to a fresh copy: bit flips, a truncation, a run of bytes, an absurd 64-bit integer
//! over a header, `.zarray` and `meta/info.json` edits (shapes, chunks, dtypes, compressors,
//! totals, features), swapped, dropped or bit-flipped chunks, any file of a LeRobot folder
//! (parquet data and metadata, JSON) damaged. The copy is then read as
//! `sift validate` reads it, and the case's outcome is one of:
//!
//! - `unchanged`: it reads back to exactly the base's arrays (the bytes hit slack or metadata
//!   that does not matter);
//! - `caught by validate`: it reads, but the self-checks fail (bit rot made visible);
//! - `silent`: it reads to different numbers that pass every self-check;
//! - `error: <Kind>`: the reader refused it with a typed error;
//! - `panic` or `crash`: a bug. The campaign exits non-zero if there is any.
//!
//! Cases run in child processes (`--worker`, one per job) that report each outcome as a line;
//! a child killed by a signal (LMDB reading a wild pointer, an abort) marks the case it was on
//! as a crash and a new child continues with the next case, so one crash cannot hide others.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use sift::Dataset;
use sift::dataset::checks::run_checks;
use sift::formats::lmdb::LmdbStore;
use sift::formats::{self, Overwrite, ReadOptions, WriteOptions};

/// Arguments of `sift bench corrupt`.
#[derive(Debug, Args)]
pub struct CorruptArgs {
    /// The dataset the bases are made from (default: the built-in sample).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Episodes of it in the bases, as `START..END`.
    #[arg(long, value_parser = super::common::parse_range, default_value = "0..3")]
    episodes: std::ops::Range<usize>,
    /// Number of cases.
    #[arg(long, default_value_t = 1000)]
    cases: usize,
    /// Seed of the campaign (case i uses the stream of (seed, i)).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Formats to attack, comma-separated: v1, zarr, hdf5, mcap, lerobot.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "v1,zarr,hdf5,mcap,lerobot"
    )]
    formats: Vec<String>,
    /// Child processes running cases side by side (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Write the report as JSON here too.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Instead of a campaign: write the bases and case N (the same bytes the campaign read)
    /// under DIR to look at, and print what was done to it.
    #[arg(long, value_names = ["N", "DIR"], num_args = 2)]
    replay: Option<Vec<String>>,
    /// Internal: run cases FROM..TO in this process against the bases in --workdir.
    #[arg(long, hide = true)]
    worker: bool,
    /// Internal: where the bases are.
    #[arg(long, hide = true)]
    workdir: Option<PathBuf>,
    /// Internal: first case of a worker.
    #[arg(long, hide = true, default_value_t = 0)]
    from: usize,
}

/// The formats under attack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
enum Target {
    V1,
    Zarr,
    Hdf5,
    Mcap,
    #[serde(rename = "lerobot")]
    LeRobot,
}

impl Target {
    fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "v1" => Target::V1,
            "zarr" => Target::Zarr,
            "hdf5" => Target::Hdf5,
            "mcap" => Target::Mcap,
            "lerobot" => Target::LeRobot,
            other => bail!("unknown format '{other}' (v1, zarr, hdf5, mcap, lerobot)"),
        })
    }

    fn name(self) -> &'static str {
        match self {
            Target::V1 => "v1",
            Target::Zarr => "zarr",
            Target::Hdf5 => "hdf5",
            Target::Mcap => "mcap",
            Target::LeRobot => "lerobot",
        }
    }

    fn base_name(self) -> &'static str {
        match self {
            Target::V1 => "base.zarr",
            Target::Zarr => "base-dir.zarr",
            Target::Hdf5 => "base.hdf5",
            Target::Mcap => "base.mcap",
            Target::LeRobot => "base-lerobot",
        }
    }
}

/// Exports every episode of `ds` to `path` in `format`.
fn export_all(ds: &Dataset, format: sift::export::ExportFormat, path: &Path) -> Result<()> {
    let request = sift::export::ExportRequest {
        episodes: (0..ds.n_episodes()).collect(),
        augment: false,
        format,
        overwrite: Overwrite::Refuse,
        labels: None,
    };
    sift::export::export(ds, &request, path, &|_, _| Ok(()))?;
    Ok(())
}

/// Writes the bases into `dir`.
fn write_bases(ds: &Dataset, dir: &Path, targets: &[Target]) -> Result<()> {
    let options = WriteOptions {
        // Several chunks per array, so that chunk swaps and drops have something to work on.
        chunk_rows: 500,
        ..WriteOptions::default()
    };
    let none = |_: usize, _: usize| Ok(());
    for &t in targets {
        let path = dir.join(t.base_name());
        match t {
            Target::V1 => formats::write_v1(ds, &path, &options, Overwrite::Refuse, &none)?,
            Target::Zarr => formats::write_zarr_dir(ds, &path, &options, Overwrite::Refuse, &none)?,
            Target::Hdf5 => formats::hdf5::write_rrc22(ds, &path, Overwrite::Refuse)?,
            Target::Mcap => export_all(ds, sift::export::ExportFormat::Mcap, &path)?,
            Target::LeRobot => {
                export_all(ds, sift::export::ExportFormat::LeRobot, &path)?;
                // Another robot's data: the generic layout, whose checks are LeRobot's own.
                let info = path.join(formats::lerobot::INFO_FILE);
                let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&info)?)?;
                v["robot_type"] = serde_json::json!("corruption_target");
                std::fs::write(&info, v.to_string())?;
            }
        }
    }
    Ok(())
}

/// Every array of a dataset as bytes, to tell "unchanged" from "silent".
fn fingerprint(ds: &Dataset) -> Vec<u8> {
    let mut out = Vec::with_capacity(ds.nbytes());
    for v in ds
        .observations()
        .iter()
        .chain(ds.actions())
        .chain(ds.rewards())
    {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend(ds.timeouts().iter().map(|&t| u8::from(t)));
    for e in ds.episode_ends() {
        out.extend_from_slice(&e.to_le_bytes());
    }
    out
}

/// Where two datasets of the same shape differ: per array, the count and the first value.
fn differences(a: &Dataset, b: &Dataset) -> Vec<String> {
    let mut out = Vec::new();
    if a.n_transitions() != b.n_transitions() || a.episode_ends() != b.episode_ends() {
        out.push(format!(
            "episodes: {} -> {} transitions, ends {:?} -> {:?}",
            a.n_transitions(),
            b.n_transitions(),
            a.episode_ends(),
            b.episode_ends()
        ));
        return out;
    }
    let arrays: [(&str, &[f32], &[f32], usize); 3] = [
        (
            "observations",
            a.observations(),
            b.observations(),
            a.obs_dim(),
        ),
        ("actions", a.actions(), b.actions(), a.action_dim()),
        ("rewards", a.rewards(), b.rewards(), 1),
    ];
    for (name, x, y, w) in arrays {
        let diff: Vec<usize> = (0..x.len())
            .filter(|&i| x[i].to_bits() != y[i].to_bits())
            .collect();
        if let Some(&i) = diff.first() {
            out.push(format!(
                "{name}: {} values differ; first at row {}, column {}: {} -> {}",
                diff.len(),
                i / w,
                i % w,
                x[i],
                y[i]
            ));
        }
    }
    if a.timeouts() != b.timeouts() {
        out.push("timeouts differ".into());
    }
    out
}

/// Reads like `sift validate` (default options, then every self-check).
fn read_and_check(path: &Path, base: &[u8]) -> String {
    match formats::read(path, &ReadOptions::default()) {
        Err(e) => format!("error: {}", e.kind()),
        Ok(ds) => {
            if fingerprint(&ds) == base {
                "unchanged".into()
            } else if !run_checks(&ds).ok() {
                "caught by validate".into()
            } else {
                "silent".into()
            }
        }
    }
}

/// Copies a file or a directory tree.
fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    if from.is_dir() {
        std::fs::create_dir(to)?;
        for entry in std::fs::read_dir(from)? {
            let entry = entry?;
            copy_tree(&entry.path(), &to.join(entry.file_name()))?;
        }
    } else {
        std::fs::copy(from, to)?;
    }
    Ok(())
}

/// Files of a tree, sorted (so that a seeded choice is stable).
fn files_of(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if root.is_file() {
        out.push(root.to_path_buf());
        return Ok(out);
    }
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir)? {
            let p = entry?.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// One byte-level mutation of a buffer; returns its description.
fn mutate_bytes(rng: &mut ChaCha8Rng, bytes: &mut Vec<u8>) -> String {
    if bytes.is_empty() {
        bytes.push(rng.random());
        return "grew an empty file".into();
    }
    let len = bytes.len();
    match rng.random_range(0..5) {
        0 => {
            let n = rng.random_range(1..=8);
            for _ in 0..n {
                let at = rng.random_range(0..len);
                bytes[at] ^= 1 << rng.random_range(0..8);
            }
            format!("{n} bit flips")
        }
        1 => {
            let at = rng.random_range(0..len);
            bytes.truncate(at);
            format!("truncated to {at} bytes")
        }
        2 => {
            let at = rng.random_range(0..len);
            let run = rng.random_range(1..=256).min(len - at);
            let kind = rng.random_range(0..3);
            for b in &mut bytes[at..at + run] {
                *b = match kind {
                    0 => 0,
                    1 => 0xff,
                    _ => rng.random(),
                };
            }
            format!("run of {run} bytes at {at}")
        }
        3 => {
            // Header fields live near the start: an absurd size or offset there.
            let window = len.min(4096);
            let at = rng.random_range(0..window) & !7;
            let values = [u64::MAX, 1 << 62, u64::from(u32::MAX), 1 << 40, 0];
            let v = *values.choose(rng).unwrap_or(&u64::MAX);
            let end = (at + 8).min(len);
            bytes[at..end].copy_from_slice(&v.to_le_bytes()[..end - at]);
            format!("u64 {v:#x} at {at}")
        }
        _ => {
            let at = rng.random_range(0..len);
            let n = rng.random_range(1..=64).min(len - at);
            bytes.drain(at..at + n);
            format!("{n} bytes cut at {at}")
        }
    }
}

/// An edit of a `.zarray` document.
fn edit_zarray(rng: &mut ChaCha8Rng, bytes: &[u8]) -> (Vec<u8>, String) {
    let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return (bytes.to_vec(), "unparsable .zarray left alone".into());
    };
    let huge = serde_json::json!(1u64 << 60);
    let what = match rng.random_range(0..10) {
        0 => {
            v["shape"][0] = huge;
            "shape[0] = 2^60"
        }
        1 => {
            v["shape"][0] = serde_json::json!(-5);
            "shape[0] = -5"
        }
        2 => {
            v["chunks"][0] = serde_json::json!(0);
            "chunks[0] = 0"
        }
        3 => {
            v["chunks"][0] = huge;
            "chunks[0] = 2^60"
        }
        4 => {
            let d = ["<f8", "|b1", "<i2", ">f4", "garbage"].choose(rng).copied();
            v["dtype"] = serde_json::json!(d);
            "dtype changed"
        }
        5 => {
            v["compressor"]["id"] = serde_json::json!("nope");
            "unknown compressor"
        }
        6 => {
            v["order"] = serde_json::json!("F");
            "order F"
        }
        7 => {
            if let Some(o) = v.as_object_mut() {
                o.remove("shape");
            }
            "shape removed"
        }
        8 => {
            v["shape"] = serde_json::json!([10, 3, 7]);
            "three-dimensional shape"
        }
        _ => {
            v["zarr_format"] = serde_json::json!(3);
            "zarr_format 3"
        }
    };
    (v.to_string().into_bytes(), format!(".zarray: {what}"))
}

/// An edit of a LeRobot `meta/info.json`.
fn edit_info(rng: &mut ChaCha8Rng, bytes: &[u8]) -> (Vec<u8>, String) {
    let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return (bytes.to_vec(), "unparsable info.json left alone".into());
    };
    let huge = serde_json::json!(1u64 << 60);
    let what = match rng.random_range(0..9) {
        0 => {
            v["total_frames"] = huge;
            "total_frames = 2^60"
        }
        1 => {
            v["total_episodes"] = serde_json::json!(0);
            "total_episodes = 0"
        }
        2 => {
            v["fps"] = serde_json::json!(0);
            "fps = 0"
        }
        3 => {
            v["features"]["observation.state"]["shape"] = serde_json::json!([1u64 << 60]);
            "observation.state shape [2^60]"
        }
        4 => {
            v["features"]["action"]["shape"] = serde_json::json!([3]);
            "action shape [3]"
        }
        5 => {
            v["features"]["observation.state"]["dtype"] = serde_json::json!("int64");
            "observation.state dtype int64"
        }
        6 => {
            if let Some(f) = v["features"].as_object_mut() {
                f.remove("action");
            }
            "action removed"
        }
        7 => {
            v["codebase_version"] = serde_json::json!("v2.1");
            "codebase_version v2.1"
        }
        _ => {
            v["features"] = serde_json::json!([]);
            "features a list"
        }
    };
    (v.to_string().into_bytes(), format!("info.json: {what}"))
}

/// A Zarr-level mutation of a key-value store (LMDB entries or the files of a directory store).
fn mutate_store(rng: &mut ChaCha8Rng, store: &mut BTreeMap<String, Vec<u8>>) -> String {
    let keys: Vec<String> = store.keys().cloned().collect();
    let chunks: Vec<&String> = keys
        .iter()
        .filter(|k| !k.rsplit('/').next().unwrap_or("").starts_with('.'))
        .collect();
    let metas: Vec<&String> = keys.iter().filter(|k| k.ends_with(".zarray")).collect();
    match rng.random_range(0..4) {
        0 if !metas.is_empty() => {
            let k = (*metas.choose(rng).unwrap_or(&metas[0])).clone();
            let (new, what) = edit_zarray(rng, &store[&k]);
            store.insert(k.clone(), new);
            format!("{k}: {what}")
        }
        1 if chunks.len() >= 2 => {
            let a = (*chunks.choose(rng).unwrap_or(&chunks[0])).clone();
            let b = (*chunks.choose(rng).unwrap_or(&chunks[1])).clone();
            let va = store[&a].clone();
            let vb = store[&b].clone();
            store.insert(a.clone(), vb);
            store.insert(b.clone(), va);
            format!("swapped chunks {a} and {b}")
        }
        2 if !chunks.is_empty() => {
            let k = (*chunks.choose(rng).unwrap_or(&chunks[0])).clone();
            store.remove(&k);
            format!("dropped chunk {k}")
        }
        _ => {
            let k = keys.choose(rng).cloned().unwrap_or_default();
            let mut v = store.remove(&k).unwrap_or_default();
            let what = mutate_bytes(rng, &mut v);
            store.insert(k.clone(), v);
            format!("{k}: {what}")
        }
    }
}

/// Makes case `i` at `dir` (which must not exist) and returns (format, description).
fn make_case(
    workdir: &Path,
    targets: &[Target],
    seed: u64,
    i: usize,
    dir: &Path,
) -> Result<(Target, String)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9).wrapping_add(i as u64));
    let target = targets[i % targets.len()];
    let base = workdir.join(target.base_name());
    let case = dir.join(target.base_name());
    std::fs::create_dir_all(dir)?;
    let store_level = matches!(target, Target::V1 | Target::Zarr) && rng.random_bool(0.5);
    let what = if store_level && target == Target::V1 {
        let from = LmdbStore::open(&base)?;
        let mut store = BTreeMap::new();
        for k in from.keys()? {
            if let Some(v) = from.get(&k)? {
                store.insert(k, v);
            }
        }
        drop(from);
        let what = mutate_store(&mut rng, &mut store);
        std::fs::create_dir(&case)?;
        let to = LmdbStore::create(&case, 64 << 20)?;
        for (k, v) in &store {
            to.put(k, v)?;
        }
        to.finish()?;
        what
    } else if store_level {
        let mut store = BTreeMap::new();
        for f in files_of(&base)? {
            let key = f
                .strip_prefix(&base)?
                .to_string_lossy()
                .replace(std::path::MAIN_SEPARATOR, "/");
            store.insert(key, std::fs::read(&f)?);
        }
        let what = mutate_store(&mut rng, &mut store);
        for (k, v) in &store {
            let p = case.join(k);
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent)?;
            }
            std::fs::write(p, v)?;
        }
        what
    } else if target == Target::LeRobot && rng.random_bool(0.25) {
        copy_tree(&base, &case)?;
        let info = case.join(formats::lerobot::INFO_FILE);
        let (new, what) = edit_info(&mut rng, &std::fs::read(&info)?);
        std::fs::write(&info, new)?;
        what
    } else {
        copy_tree(&base, &case)?;
        let files = files_of(&case)?;
        let victim = files
            .choose(&mut rng)
            .cloned()
            .context("the base has no files")?;
        let mut bytes = std::fs::read(&victim)?;
        let what = mutate_bytes(&mut rng, &mut bytes);
        std::fs::write(&victim, &bytes)?;
        let name = victim
            .strip_prefix(dir)
            .unwrap_or(&victim)
            .display()
            .to_string();
        format!("{name}: {what}")
    };
    Ok((target, what))
}

/// The worker: runs cases `from..cases`, one line each on stdout.
fn worker(args: &CorruptArgs, targets: &[Target]) -> Result<ExitCode> {
    use std::io::Write;
    let workdir = args.workdir.clone().context("--worker needs --workdir")?;
    let mut bases = BTreeMap::new();
    for &t in targets {
        let ds = formats::read(&workdir.join(t.base_name()), &ReadOptions::default())?;
        bases.insert(t, fingerprint(&ds));
    }
    // Panics become outcomes, not noise on stderr.
    std::panic::set_hook(Box::new(|_| {}));
    let mut out = std::io::stdout().lock();
    for i in args.from..args.cases {
        let dir = workdir.join(format!("case-{}-{i}", std::process::id()));
        let (target, what) = make_case(&workdir, targets, args.seed, i, &dir)?;
        let path = dir.join(target.base_name());
        let base = &bases[&target];
        let outcome = std::panic::catch_unwind(|| read_and_check(&path, base))
            .unwrap_or_else(|_| "panic".into());
        std::fs::remove_dir_all(&dir).ok();
        writeln!(out, "{i}\t{}\t{outcome}\t{what}", target.name())?;
        out.flush()?;
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, Serialize)]
struct Report {
    cases: usize,
    seed: u64,
    seconds: f64,
    by_format: BTreeMap<String, BTreeMap<String, usize>>,
    /// Panics and crashes: bugs.
    bugs: Vec<String>,
    /// Cases that decoded to different numbers passing every self-check (first 100).
    silent: Vec<String>,
}

/// Supervises one child over `range`, restarting it after a crash.
fn supervise(
    args: &CorruptArgs,
    workdir: &Path,
    range: std::ops::Range<usize>,
    targets: &[Target],
) -> Result<Vec<(usize, String, String, String)>> {
    let exe = std::env::current_exe()?;
    let mut results = Vec::new();
    let mut next = range.start;
    while next < range.end {
        let mut child = Command::new(&exe)
            .args(["bench", "corrupt", "--worker"])
            .arg("--workdir")
            .arg(workdir)
            .args(["--from", &next.to_string()])
            .args(["--cases", &range.end.to_string()])
            .args(["--seed", &args.seed.to_string()])
            .args(["--formats", &args.formats.join(",")])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()?;
        let stdout = child.stdout.take().context("child stdout")?;
        for line in BufReader::new(stdout).lines() {
            let line = line?;
            let mut parts = line.splitn(4, '\t');
            let (Some(i), Some(f), Some(o), Some(w)) =
                (parts.next(), parts.next(), parts.next(), parts.next())
            else {
                continue;
            };
            let i: usize = i.parse()?;
            results.push((i, f.to_string(), o.to_string(), w.to_string()));
            next = i + 1;
        }
        let status = child.wait()?;
        if next < range.end {
            use std::os::unix::process::ExitStatusExt;
            let why = match status.signal() {
                Some(sig) => format!("crash (signal {sig})"),
                None => format!("crash (exit {status})"),
            };
            let target = targets[next % targets.len()];
            // Describe the case again for the report.
            let dir = workdir.join(format!("replay-{next}"));
            let what = make_case(workdir, targets, args.seed, next, &dir)
                .map(|(_, w)| w)
                .unwrap_or_default();
            std::fs::remove_dir_all(&dir).ok();
            results.push((next, target.name().into(), why, what));
            next += 1;
        }
    }
    Ok(results)
}

/// Runs `sift bench corrupt`.
pub fn run(args: &CorruptArgs) -> Result<ExitCode> {
    let targets = args
        .formats
        .iter()
        .map(|s| Target::parse(s))
        .collect::<Result<Vec<_>>>()?;
    if targets.is_empty() {
        bail!("no formats");
    }
    if args.worker {
        return worker(args, &targets);
    }
    let source = args
        .dataset
        .clone()
        .unwrap_or_else(super::common::sample_path);
    let ds = formats::read(
        &source,
        &ReadOptions {
            episodes: Some(args.episodes.clone()),
            ..ReadOptions::default()
        },
    )?;
    if let Some(replay) = &args.replay {
        let (Some(i), Some(dir)) = (replay.first(), replay.get(1)) else {
            bail!("--replay N DIR");
        };
        let i: usize = i.parse().context("--replay N: not a case number")?;
        let dir = PathBuf::from(dir);
        std::fs::create_dir(&dir).with_context(|| format!("creating {}", dir.display()))?;
        write_bases(&ds, &dir, &targets)?;
        let case_dir = dir.join(format!("case-{i}"));
        let (target, what) = make_case(&dir, &targets, args.seed, i, &case_dir)?;
        let path = case_dir.join(target.base_name());
        let orig = formats::read(&dir.join(target.base_name()), &ReadOptions::default())?;
        outln!("case {i} ({}): {what}", target.name());
        outln!(
            "{}: {}",
            path.display(),
            read_and_check(&path, &fingerprint(&orig))
        );
        if let Ok(case) = formats::read(&path, &ReadOptions::default()) {
            for line in differences(&orig, &case) {
                outln!("  {line}");
            }
        }
        return Ok(ExitCode::SUCCESS);
    }
    let workdir = std::env::temp_dir().join(format!("sift-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(&workdir)?;
    let result = (|| -> Result<Report> {
        write_bases(&ds, &workdir, &targets)?;
        let jobs = args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .clamp(1, args.cases.max(1));
        let t0 = Instant::now();
        let per = args.cases.div_ceil(jobs);
        let mut results = std::thread::scope(|s| {
            let handles: Vec<_> = (0..jobs)
                .map(|j| {
                    let range = (j * per).min(args.cases)..((j + 1) * per).min(args.cases);
                    let (workdir, targets) = (&workdir, &targets);
                    s.spawn(move || supervise(args, workdir, range, targets))
                })
                .collect();
            let mut all = Vec::new();
            for h in handles {
                match h.join() {
                    Ok(r) => all.extend(r?),
                    Err(_) => bail!("a supervisor thread panicked"),
                }
            }
            Ok(all)
        })?;
        results.sort_by_key(|r| r.0);
        let mut by_format: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
        let mut bugs = Vec::new();
        let mut silent = Vec::new();
        for (i, f, o, w) in &results {
            *by_format
                .entry(f.clone())
                .or_default()
                .entry(o.clone())
                .or_default() += 1;
            if o == "panic" || o.starts_with("crash") {
                bugs.push(format!("case {i} ({f}): {o}: {w}"));
            } else if o == "silent" && silent.len() < 100 {
                silent.push(format!("case {i} ({f}): {w}"));
            }
        }
        Ok(Report {
            cases: results.len(),
            seed: args.seed,
            seconds: t0.elapsed().as_secs_f64(),
            by_format,
            bugs,
            silent,
        })
    })();
    std::fs::remove_dir_all(&workdir).ok();
    let report = result?;
    outln!(
        "{} cases (seed {}) in {:.1} s",
        report.cases,
        report.seed,
        report.seconds
    );
    for (f, outcomes) in &report.by_format {
        let total: usize = outcomes.values().sum();
        outln!("{f} ({total} cases):");
        for (o, n) in outcomes {
            outln!("  {n:>7}  {o}");
        }
    }
    for b in report.bugs.iter().take(20) {
        outln!("BUG: {b}");
    }
    for b in report.silent.iter().take(10) {
        outln!("silent: {b}");
    }
    let json = serde_json::to_string(&report)?;
    if let Some(p) = &args.json {
        formats::write_text(p, &json, Overwrite::Replace)?;
    }
    outln!("{json}");
    Ok(if !report.bugs.is_empty() {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
