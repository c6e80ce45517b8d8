//! Reliability: the seeded corruption campaign (quick version), full and read-only targets.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stderr)]

mod common;

use std::path::{Path, PathBuf};

#[test]
fn a_quick_corruption_campaign_finds_no_panic_and_no_crash() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let run = common::sift(&[
        "bench",
        "corrupt",
        "--cases",
        "500",
        "--seed",
        "7",
        "--json",
        json.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(report["cases"], 500);
    assert_eq!(report["bugs"].as_array().unwrap().len(), 0, "{stdout}");
    for format in ["v1", "zarr", "hdf5", "mcap", "lerobot"] {
        let outcomes = report["by_format"][format].as_object().unwrap();
        let total: u64 = outcomes.values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(total, 100, "{format}");
        // Most corruptions are refused with a typed error.
        let errors: u64 = outcomes
            .iter()
            .filter(|(k, _)| k.starts_with("error: "))
            .map(|(_, v)| v.as_u64().unwrap())
            .sum();
        assert!(errors >= 50, "{format}: {outcomes:?}");
    }
    // The same seed gives the same report (timings aside).
    let again = common::sift(&["bench", "corrupt", "--cases", "500", "--seed", "7"]);
    let line = String::from_utf8_lossy(&again.stdout)
        .lines()
        .last()
        .unwrap()
        .to_string();
    let second: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(second["by_format"], report["by_format"]);
}

/// A tmpfs mounted for one test (root only), unmounted on drop.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, size: &str) -> Option<Mount> {
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            common::skip_ci(&format!(
                "cannot mount a tmpfs at {} (not root?)",
                at.display()
            ));
            return None;
        }
        Some(Mount(at.to_path_buf()))
    }

    fn read_only(&self) {
        let ok = std::process::Command::new("mount")
            .args(["-o", "remount,ro"])
            .arg(&self.0)
            .status()
            .unwrap();
        assert!(ok.success());
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `sift export SAMPLE --result SAMPLE_RESULT --out OUT EXTRA...` as arguments.
fn export_args(sample: &Path, result: &Path, out: &Path, extra: &[&'static str]) -> Vec<String> {
    let mut args: Vec<String> = ["export", "--result"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.insert(1, sample.display().to_string());
    args.push(result.display().to_string());
    args.push("--out".into());
    args.push(out.display().to_string());
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

fn sample_result() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.result.json")
}

#[test]
fn a_full_disk_is_a_clear_error_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let Some(_mount) = Mount::tmpfs(&mnt, "1m") else {
        return;
    };
    let sample = common::sample();
    let result = sample_result();
    for (name, extra) in [
        ("out.zarr", vec![]),
        ("out.npz", vec![]),
        ("out.mcap", vec![]),
        ("x3.zarr", vec!["--augment"]),
    ] {
        let args = export_args(&sample, &result, &mnt.join(name), &extra);
        let run = common::sift(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{name}: export into 1 MiB succeeded");
        assert!(
            stderr.contains("No space left on device")
                || stderr.contains("MDB_MAP_FULL")
                || stderr.contains("space"),
            "{name}: {stderr}"
        );
        assert!(
            stderr.contains("small"),
            "{name}: the error names no path: {stderr}"
        );
        assert_eq!(entries(&mnt), Vec::<String>::new(), "{name}: left behind");
    }
    // A convert of the whole sample, too.
    let out = mnt.join("copy.zarr");
    let run = common::sift(&[
        "convert",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert_eq!(entries(&mnt), Vec::<String>::new());
}

#[test]
fn a_read_only_target_is_a_clear_error_and_keeps_what_is_there() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("ro");
    std::fs::create_dir(&mnt).unwrap();
    let Some(mount) = Mount::tmpfs(&mnt, "64m") else {
        return;
    };
    std::fs::write(mnt.join("keep.npz"), b"the user's file").unwrap();
    mount.read_only();
    let sample = common::sample();
    let result = sample_result();
    for name in ["keep.npz", "new.zarr", "new.mcap"] {
        let args = export_args(&sample, &result, &mnt.join(name), &["--force"]);
        let run = common::sift(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{name}");
        assert!(stderr.contains("Read-only file system"), "{name}: {stderr}");
        assert!(stderr.contains(&*mnt.to_string_lossy()), "{name}: {stderr}");
    }
    assert_eq!(entries(&mnt), vec!["keep.npz".to_string()]);
    assert_eq!(
        std::fs::read(mnt.join("keep.npz")).unwrap(),
        b"the user's file"
    );
}

/// Every file under `dir` (relative path, bytes), sorted.
fn tree_bytes(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(p) = stack.pop() {
        if p.is_dir() {
            for e in std::fs::read_dir(&p).unwrap() {
                stack.push(e.unwrap().path());
            }
        } else {
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            out.push((rel, std::fs::read(&p).unwrap()));
        }
    }
    out.sort();
    out
}

fn sift_with_threads(threads: &str, args: &[&str]) {
    common::sift_ok_with_env(&[("RAYON_NUM_THREADS", threads)], args);
}

#[test]
fn exports_and_filter_results_are_byte_identical_whatever_the_thread_count() {
    let sample = common::sample();
    let result = sample_result();
    let dirs: Vec<tempfile::TempDir> = (0..2).map(|_| tempfile::tempdir().unwrap()).collect();
    for (dir, threads) in dirs.iter().zip(["1", "2"]) {
        for (name, extra) in [
            ("x3.zarr", vec!["--augment"]),
            ("n.npz", vec![]),
            ("m.mcap", vec![]),
        ] {
            let args = export_args(&sample, &result, &dir.path().join(name), &extra);
            sift_with_threads(
                threads,
                &args.iter().map(String::as_str).collect::<Vec<_>>(),
            );
        }
        let out = dir.path().join("filter.json");
        sift_with_threads(
            threads,
            &[
                "filter",
                sample.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--epochs",
                "2",
                "--max-turns",
                "2",
                "--real-negatives",
            ],
        );
    }
    let a = tree_bytes(dirs[0].path());
    let b = tree_bytes(dirs[1].path());
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (fa, fb) in a.iter().zip(&b) {
        assert!(fa.1 == fb.1, "{} differs between 1 and 2 threads", fa.0);
    }
    // The v1 export, the result and its per-step sidecar are all there.
    assert!(a.iter().any(|f| f.0 == "x3.zarr/data.mdb"));
    assert!(a.iter().any(|f| f.0 == "filter.steps.safetensors"));
}

#[test]
fn a_dataset_larger_than_the_memory_available_is_refused_before_allocating() {
    let sample = common::sample();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_sift"))
        .env("SIFT_MEMORY_AVAILABLE_BYTES", "5000000")
        .args(["inspect", sample.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains(
            "loading 30000 transitions needs 12870000 bytes of memory, 5000000 are available"
        ),
        "{stderr}"
    );
    assert!(stderr.contains("--episodes"), "{stderr}");
    // A part that fits loads.
    let part = std::process::Command::new(env!("CARGO_BIN_EXE_sift"))
        .env("SIFT_MEMORY_AVAILABLE_BYTES", "5000000")
        .args(["inspect", sample.to_str().unwrap(), "--episodes", "0..10"])
        .output()
        .unwrap();
    assert!(
        part.status.success(),
        "{}",
        String::from_utf8_lossy(&part.stderr)
    );
}
