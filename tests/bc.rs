//! `sift train-bc` and `sift act` end to end on the built-in sample: the policy directory, its
//! provenance and curves, actions through the binary and JSON protocols equal to the library's,
//! clear errors for bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use sift::formats::{self, ReadOptions};

const ACTION_DIM: usize = 9;

/// Trains a tiny policy on the sample (x3 pretraining + fine-tuning) into `dir/policy`.
fn train_tiny(dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join("policy");
    let sample = common::sample();
    let mut args = vec![
        "train-bc",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--hidden",
        "32,32",
        "--batch",
        "256",
        "--steps",
        "60",
        "--finetune-steps",
        "30",
        "--eval-every",
        "20",
    ];
    args.extend_from_slice(extra);
    let run = common::sift(&args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

fn sample_obs(rows: usize) -> (usize, Vec<f32>) {
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let d = ds.obs_dim();
    (d, ds.observations()[..rows * d].to_vec())
}

/// What the library's `Policy::act` answers for `obs`, read from the policy directory.
fn library_actions(policy: &Path, obs: &[f32]) -> Vec<f32> {
    let mut policy = formats::policy::read_policy(policy).unwrap();
    let mut actions = vec![0.0f32; obs.len() / policy.obs_dim() * ACTION_DIM];
    policy.act(obs, &mut actions).unwrap();
    actions
}

fn act_process(policy: &Path, json: bool) -> std::process::Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sift"));
    cmd.arg("act").arg(policy);
    if json {
        cmd.arg("--json");
    }
    cmd.stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn train_bc_writes_a_complete_policy_directory() {
    let dir = tempfile::tempdir().unwrap();
    let policy = train_tiny(dir.path(), &["--augment", "--select", "top50"]);
    for f in [
        "policy.json",
        "policy.safetensors",
        "training.json",
        "pretrained/policy.json",
        "pretrained/policy.safetensors",
    ] {
        assert!(policy.join(f).is_file(), "{f} missing");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(policy.join("policy.json")).unwrap()).unwrap();
    assert_eq!(meta["version"], 1);
    assert_eq!(meta["task"], "push");
    assert_eq!(meta["layout"], "v1");
    assert_eq!(meta["obs_dim"], 97);
    assert_eq!(meta["action_dim"], 9);
    assert_eq!(meta["provenance"]["selection"], "top50");
    assert_eq!(meta["provenance"]["episodes"].as_array().unwrap().len(), 20);
    assert_eq!(meta["provenance"]["augment"], true);
    // The push goal height is constant: centred, divided by 1.
    assert_eq!(meta["obs_std"][45 + 2], 1.0);
    let training: serde_json::Value =
        serde_json::from_slice(&std::fs::read(policy.join("training.json")).unwrap()).unwrap();
    let curve = training["curve"].as_array().unwrap();
    assert_eq!(curve.first().unwrap()["phase"], "augmented");
    assert_eq!(curve.last().unwrap()["phase"], "raw");
    assert_eq!(curve.last().unwrap()["step"], 90);
    assert!(curve.iter().all(|p| p["val_loss"].as_f64().unwrap() > 0.0));
    assert_eq!(training["split"]["val"].as_array().unwrap().len(), 2);
    // The weights carry no BatchNorm: Linear + ReLU, Linear + ReLU, Linear + tanh.
    let loaded = formats::policy::read_policy(&policy).unwrap();
    assert_eq!(loaded.net().spec().layers.len(), 6);
    // No checkpoint directory or temporaries are left beside it.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["policy".to_string()]);
    // An existing target is kept without --force.
    let sample = common::sample();
    let again = common::sift(&[
        "train-bc",
        sample.to_str().unwrap(),
        "--out",
        policy.to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));
}

#[test]
fn the_same_seed_gives_the_same_weights_and_another_seed_does_not() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let c = tempfile::tempdir().unwrap();
    let weights = |p: PathBuf| std::fs::read(p.join("policy.safetensors")).unwrap();
    let wa = weights(train_tiny(a.path(), &["--augment", "--seed", "3"]));
    let wb = weights(train_tiny(b.path(), &["--augment", "--seed", "3"]));
    let wc = weights(train_tiny(c.path(), &["--augment", "--seed", "4"]));
    assert_eq!(wa, wb);
    assert_ne!(wa, wc);
}

#[test]
fn act_answers_each_binary_row_as_it_comes_and_matches_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let policy = train_tiny(dir.path(), &[]);
    let rows = 25;
    let (d, obs) = sample_obs(rows);
    let expected = library_actions(&policy, &obs);
    // Interactive, as a simulator drives it: one row out, one answer back, before the next.
    let mut child = act_process(&policy, false);
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut got = Vec::new();
    for row in obs.chunks_exact(d) {
        let bytes: Vec<u8> = row.iter().flat_map(|v| v.to_le_bytes()).collect();
        stdin.write_all(&bytes).unwrap();
        stdin.flush().unwrap();
        let mut answer = [0u8; ACTION_DIM * 4];
        stdout.read_exact(&mut answer).unwrap();
        got.extend(
            answer
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        );
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    for (g, e) in got.iter().zip(&expected) {
        assert!((g - e).abs() < 1e-6, "{g} vs {e}");
    }
    // All rows at once (batched inside) give the same actions.
    let mut child = act_process(&policy, false);
    let bytes: Vec<u8> = obs.iter().flat_map(|v| v.to_le_bytes()).collect();
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(out.stdout.len(), rows * ACTION_DIM * 4);
    let batched: Vec<f32> = out
        .stdout
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    for (g, e) in batched.iter().zip(&expected) {
        assert!((g - e).abs() < 1e-6, "{g} vs {e}");
    }
}

#[test]
fn act_speaks_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let policy = train_tiny(dir.path(), &[]);
    let (d, obs) = sample_obs(3);
    let expected = library_actions(&policy, &obs);
    let input: String = obs
        .chunks_exact(d)
        .map(|r| serde_json::to_string(r).unwrap() + "\n")
        .collect();
    let mut child = act_process(&policy, true);
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let lines: Vec<Vec<f32>> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (line, e) in lines.iter().zip(expected.chunks_exact(ACTION_DIM)) {
        assert_eq!(line.len(), ACTION_DIM);
        for (g, e) in line.iter().zip(e) {
            assert!((g - e).abs() < 1e-6);
        }
    }
}

fn act_with_input(policy: &Path, json: bool, input: &[u8]) -> (bool, String) {
    let mut child = act_process(policy, json);
    child.stdin.take().unwrap().write_all(input).unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn act_names_what_is_wrong_with_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let policy = train_tiny(dir.path(), &[]);
    let (d, obs) = sample_obs(2);
    let bytes: Vec<u8> = obs.iter().flat_map(|v| v.to_le_bytes()).collect();
    // A truncated second row.
    let (ok, err) = act_with_input(&policy, false, &bytes[..d * 4 + 10]);
    assert!(!ok);
    assert!(err.contains("inside observation row 1"), "{err}");
    // A NaN.
    let mut nan = obs.clone();
    nan[d + 7] = f32::NAN;
    let bytes: Vec<u8> = nan.iter().flat_map(|v| v.to_le_bytes()).collect();
    let (ok, err) = act_with_input(&policy, false, &bytes);
    assert!(!ok);
    assert!(err.contains("row 1, column 7"), "{err}");
    // JSON of the wrong width, and not JSON.
    let (ok, err) = act_with_input(&policy, true, b"[1, 2, 3]\n");
    assert!(!ok);
    assert!(
        err.contains("line 1: 3 values, the policy expects 97"),
        "{err}"
    );
    let (ok, err) = act_with_input(&policy, true, b"hello\n");
    assert!(!ok);
    assert!(err.contains("line 1: not a JSON array"), "{err}");
    // Empty input is fine: no rows, no answers.
    assert!(act_with_input(&policy, false, b"").0);
    // A missing or damaged policy directory.
    let run = common::sift(&["act", dir.path().join("nope").to_str().unwrap()]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("no such file or directory"));
    std::fs::write(policy.join("policy.safetensors"), b"garbage").unwrap();
    let run = common::sift(&["act", policy.to_str().unwrap()]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("policy.safetensors"), "{err}");
}

#[test]
fn the_weights_do_not_depend_on_the_thread_count() {
    let sample = common::sample();
    let train = |threads: &str| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("p");
        let out_arg = out.display().to_string();
        common::sift_ok_with_env(
            &[("RAYON_NUM_THREADS", threads)],
            &[
                "train-bc",
                sample.to_str().unwrap(),
                "--out",
                &out_arg,
                "--hidden",
                "64,64",
                "--batch",
                "512",
                "--steps",
                "40",
                "--finetune-steps",
                "20",
                "--augment",
                "--select",
                "top50",
            ],
        );
        (
            std::fs::read(out.join("policy.safetensors")).unwrap(),
            std::fs::read(out.join("policy.json")).unwrap(),
            std::fs::read(out.join("training.json")).unwrap(),
        )
    };
    assert_eq!(train("1"), train("2"));
}

#[test]
fn the_simulator_harness_speaks_the_act_protocol() {
    // tools/eval_sim.py's SiftActor (the part that needs no simulator) against the library.
    let Some(py) = common::python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let policy = train_tiny(dir.path(), &[]);
    let (d, obs) = sample_obs(3);
    let expected = library_actions(&policy, &obs);
    let obs_file = dir.path().join("obs.f32");
    std::fs::write(
        &obs_file,
        obs.iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let tools = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools");
    let script = format!(
        r#"
import sys
import numpy as np
sys.path.insert(0, {tools:?})
import eval_sim
obs = np.fromfile(sys.argv[1], dtype="<f4").reshape(-1, {d})
actor = eval_sim.SiftActor({sift:?}, {policy:?}, {d})
for row in obs:
    print(" ".join(repr(float(a)) for a in actor(row.astype(np.float64))))
actor.close()
"#,
        tools = tools.display().to_string(),
        sift = env!("CARGO_BIN_EXE_sift"),
        policy = policy.display().to_string(),
    );
    let lines = common::python_lines(&py, &script, &obs_file);
    assert_eq!(lines.len(), 3);
    for (line, e) in lines.iter().zip(expected.chunks_exact(ACTION_DIM)) {
        let got: Vec<f32> = line.split(' ').map(|v| v.parse().unwrap()).collect();
        assert_eq!(got.len(), ACTION_DIM);
        for (g, e) in got.iter().zip(e) {
            assert!((g - e).abs() < 1e-6, "{g} vs {e}");
        }
    }
}
