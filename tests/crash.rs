//! Crash safety of `sift export`: SIGKILL at seeded random moments leaves the target either
//! absent or complete, the next run removes the dead run's temporaries, and the source is
//! untouched.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::time::Instant;

/// Every file under `dir` with its bytes, sorted (the source must not change).
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// A seeded stream of uniform numbers in [0, 1) for kill moments (xorshift; no dependency
/// needed for a few dozen numbers).
fn kill_moments(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Names of the hidden entries of `dir` (the atomic writers' temporaries start with a dot).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

fn export_cmd(result: &Path, out: &Path, format: &str) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_sift"));
    c.args(["export", common::sample().to_str().unwrap(), "--result"])
        .arg(result)
        .arg("--out")
        .arg(out)
        .args(["--augment", "--force", "--format", format])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    c
}

#[test]
fn sigkill_during_export_leaves_nothing_or_a_complete_dataset() {
    let source_before = snapshot(&common::sample());
    let dir = tempfile::tempdir().unwrap();
    // Every episode, x3: the longest export the sample allows.
    let all = common::select_all(dir.path(), 40);
    let mut uniform = kill_moments(0x5eed_5eed_1234_5678);
    let mut outcomes = [0usize; 2]; // [nothing, complete]
    for format in ["zarr", "npz", "mcap"] {
        let reference = dir.path().join(format!("reference.{format}"));
        let t0 = Instant::now();
        assert!(
            export_cmd(&all, &reference, format)
                .status()
                .unwrap()
                .success()
        );
        let full = t0.elapsed();
        let target = dir.path().join(format!("target.{format}"));
        for _ in 0..8 {
            if target.exists() {
                if target.is_dir() {
                    std::fs::remove_dir_all(&target).unwrap();
                } else {
                    std::fs::remove_file(&target).unwrap();
                }
            }
            let delay = full.mul_f64(1.2 * uniform());
            let mut child = export_cmd(&all, &target, format).spawn().unwrap();
            std::thread::sleep(delay);
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            if target.exists() {
                outcomes[1] += 1;
                // Complete: it reads back whole and equals an uninterrupted export.
                let back = sift::formats::read(&target, &sift::formats::ReadOptions::default());
                match format {
                    "npz" => assert_eq!(
                        std::fs::read(&target).unwrap(),
                        std::fs::read(&reference).unwrap()
                    ),
                    _ => assert_eq!(back.unwrap().n_episodes(), 120, "{format} after {delay:?}"),
                }
            } else {
                outcomes[0] += 1;
            }
            // The next run to the same target removes what the killed one left.
            assert!(
                export_cmd(&all, &target, format)
                    .status()
                    .unwrap()
                    .success()
            );
            let leftovers = temporaries(dir.path());
            assert!(
                leftovers.is_empty(),
                "{format}: temporaries left: {leftovers:?}"
            );
        }
    }
    eprintln!(
        "24 kills: {} left nothing, {} left a complete dataset",
        outcomes[0], outcomes[1]
    );
    assert!(
        outcomes[0] > 0,
        "some kills must land mid-write for the test to mean anything"
    );
    assert_eq!(
        snapshot(&common::sample()),
        source_before,
        "the source is byte-identical"
    );
}

/// `sift augment` and `sift train-bc`, killed at seeded moments: the target is absent or
/// complete, and the next run leaves no temporaries.
#[test]
fn augment_and_train_bc_leave_nothing_or_something_whole_under_sigkill() {
    let dir = tempfile::tempdir().unwrap();
    let sample = common::sample();
    let cmd = |which: &str, out: &Path| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_sift"));
        match which {
            "augment" => c.args(["augment", sample.to_str().unwrap(), "--force", "--out"]),
            _ => c.args([
                "train-bc",
                sample.to_str().unwrap(),
                "--augment",
                "--hidden",
                "64,64",
                "--steps",
                "150",
                "--finetune-steps",
                "50",
                "--force",
                "--out",
            ]),
        };
        c.arg(out)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        c
    };
    let mut uniform = kill_moments(0x0bad_5eed_4321_8765);
    let mut nothing = 0;
    for which in ["augment", "train-bc"] {
        let target = dir.path().join(format!("{which}.out"));
        let t0 = Instant::now();
        assert!(cmd(which, &target).status().unwrap().success());
        let full = t0.elapsed();
        std::fs::remove_dir_all(&target).unwrap();
        for _ in 0..5 {
            let delay = full.mul_f64(1.2 * uniform());
            let mut child = cmd(which, &target).spawn().unwrap();
            std::thread::sleep(delay);
            child.kill().unwrap();
            child.wait().unwrap();
            if target.exists() {
                match which {
                    "augment" => {
                        let ds = sift::formats::read(&target, &Default::default()).unwrap();
                        assert_eq!(ds.n_episodes(), 120);
                    }
                    _ => {
                        sift::formats::policy::read_policy(&target).unwrap();
                    }
                }
                std::fs::remove_dir_all(&target).unwrap();
            } else {
                nothing += 1;
            }
            assert!(cmd(which, &target).status().unwrap().success());
            std::fs::remove_dir_all(&target).unwrap();
            let leftovers = temporaries(dir.path());
            assert!(
                leftovers.is_empty(),
                "{which}: temporaries left: {leftovers:?}"
            );
        }
    }
    assert!(nothing > 0, "some kills must land mid-write");
}
