//! Helpers shared by the integration tests.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::print_stderr
)]

use std::path::{Path, PathBuf};
use std::process::Output;

use sift::formats::lmdb::LmdbStore;

/// The built-in sample shipped with the project.
pub fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.zarr")
}

/// A dataset of `../shared/data`, or `None` (with a message saying the test skips) when absent.
pub fn shared(name: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(name);
    if path.exists() {
        Some(path)
    } else {
        skip_ci(&format!(
            "{} not found (../shared is absent)",
            path.display()
        ));
        None
    }
}

/// Skips a test whose prerequisite CI provides (fails it under CI instead).
pub fn skip_ci(reason: &str) {
    sift::testing::skip(reason, sift::testing::Prerequisite::CiProvides);
}

/// Runs the `sift` binary.
pub fn sift(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_sift"))
        .args(args)
        .output()
        .expect("the sift binary runs")
}

/// Runs the `sift` binary and asserts that it succeeds (its stderr in the message).
pub fn sift_ok(args: &[&str]) -> Output {
    sift_ok_with_env(&[], args)
}

/// Runs the `sift` binary with extra environment variables and asserts that it succeeds.
pub fn sift_ok_with_env(env: &[(&str, &str)], args: &[&str]) -> Output {
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_sift"))
        .envs(env.iter().copied())
        .args(args)
        .output()
        .expect("the sift binary runs");
    assert!(
        run.status.success(),
        "sift {args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

/// Copies an LMDB-backed Zarr store key by key; `edit(key, value)` may change or drop a value.
pub fn copy_lmdb_with(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, Vec<u8>) -> Option<Vec<u8>>,
) {
    let from = LmdbStore::open(src).unwrap();
    std::fs::create_dir(dst).unwrap();
    let to = LmdbStore::create(dst, 64 << 20).unwrap();
    for key in from.keys().unwrap() {
        let value = from.get(&key).unwrap().unwrap();
        if let Some(v) = edit(&key, value) {
            to.put(&key, &v).unwrap();
        }
    }
    to.finish().unwrap();
}

/// Edits one `.zarray` of a store copy with a JSON transformation.
pub fn edit_zarray(src: &Path, dst: &Path, array: &str, f: impl Fn(&mut serde_json::Value)) {
    let target = format!("{array}/.zarray");
    copy_lmdb_with(src, dst, |key, value| {
        if key == target {
            let mut json: serde_json::Value = serde_json::from_slice(&value).unwrap();
            f(&mut json);
            Some(serde_json::to_vec(&json).unwrap())
        } else {
            Some(value)
        }
    });
}

/// Names and sizes of the entries of a directory, sorted (to prove nothing was written).
pub fn listing(dir: &Path) -> Vec<(String, u64)> {
    let mut v: Vec<(String, u64)> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                e.metadata().map(|m| m.len()).unwrap_or(0),
            )
        })
        .collect();
    v.sort();
    v
}

/// The Python that has zarr-python 2 and lmdb: `SIFT_PYTHON`, else the test venv.
pub fn python() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("SIFT_PYTHON").map(PathBuf::from),
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python")),
    ];
    for py in candidates.into_iter().flatten() {
        let ok = std::process::Command::new(&py)
            .args([
                "-c",
                "import zarr, lmdb; assert zarr.__version__.startswith('2')",
            ])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(py);
        }
    }
    skip_ci("no Python with zarr<3 and lmdb (run ./scripts/test to set one up)");
    None
}

/// Writes a minimal selection file selecting episodes `0..n` and returns its path.
pub fn select_all(dir: &Path, n: usize) -> PathBuf {
    let path = dir.join("all.json");
    let episodes: Vec<String> = (0..n)
        .map(|i| format!(r#"{{"index": {i}, "selected": true}}"#))
        .collect();
    std::fs::write(
        &path,
        format!(r#"{{"version": 1, "episodes": [{}]}}"#, episodes.join(",")),
    )
    .unwrap();
    path
}

/// Runs a Python script with one file argument; returns its stdout lines (panics with stderr).
pub fn python_lines(py: &Path, script: &str, arg: &Path) -> Vec<String> {
    let o = std::process::Command::new(py)
        .args(["-c", script])
        .arg(arg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}
