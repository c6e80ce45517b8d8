//! `sift export`: selected episodes (x3 with rotations) to v1 and `.npz`, read back by Sift and
//! by NumPy; minimal hand-written selections; refusals that leave nothing behind.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;

use sift::formats::{self, ReadOptions};
use sift::symmetry::{Rotation, Symmetry};

fn sample_result() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.result.json")
}

fn export(args: &[&str]) -> std::process::Output {
    let sample = common::sample();
    let mut all = vec!["export", sample.to_str().unwrap()];
    all.extend_from_slice(args);
    common::sift(&all)
}

fn selected_of_shipped_result() -> Vec<usize> {
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sample_result()).unwrap()).unwrap();
    r["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["selected"].as_bool().unwrap())
        .map(|e| e["index"].as_u64().unwrap() as usize)
        .collect()
}

#[test]
fn v1_export_with_augmentation_holds_the_selection_and_its_rotations() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("expert.zarr");
    let run = export(&[
        "--result",
        sample_result().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--augment",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let src = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let back = formats::read(&out, &ReadOptions::default()).unwrap();
    let selected = selected_of_shipped_result();
    assert_eq!(back.n_episodes(), 3 * selected.len());
    // Episode k of the -120 block is the rotation of selected episode k.
    let symmetry = Symmetry::new(src.layout());
    let k = selected.len() / 2;
    let e_src = src.episodes()[selected[k]];
    let e_rot = back.episodes()[selected.len() + k];
    assert_eq!(e_src.len, e_rot.len);
    let mut expected = vec![0.0; src.obs_dim()];
    for step in [0, e_src.len / 2, e_src.len - 1] {
        symmetry.apply_obs(
            Rotation::MINUS_120,
            src.obs_row(e_src.start + step),
            &mut expected,
        );
        assert_eq!(back.obs_row(e_rot.start + step), &expected[..]);
    }
    let p = back
        .provenance()
        .expect("augmented exports record provenance");
    assert_eq!(p[selected.len() + k].rotation, Rotation::MINUS_120);
    assert_eq!(p[selected.len() + k].source_episode, k);
    // Labels follow the episodes, and the export passes its own self-checks.
    assert!(formats::labels_sidecar(&out).is_file());
    let validate = common::sift(&["validate", out.to_str().unwrap()]);
    assert!(
        validate.status.success(),
        "{}",
        String::from_utf8_lossy(&validate.stdout)
    );
}

#[test]
fn a_minimal_selection_exports_exactly_its_episodes_as_npz() {
    let dir = tempfile::tempdir().unwrap();
    let selection = dir.path().join("pick.json");
    std::fs::write(
        &selection,
        r#"{"version": 1, "episodes": [{"index": 7, "selected": true}, {"index": 2, "selected": true}, {"index": 3, "selected": false}]}"#,
    )
    .unwrap();
    let out = dir.path().join("pick.npz");
    let run = export(&[
        "--result",
        selection.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let Some(py) = common::python() else { return };
    let script = r#"
import sys, numpy as np
z = np.load(sys.argv[1])
print(sorted(z.files))
print(z["observations"].shape, z["observations"].dtype, z["actions"].shape, z["rewards"].dtype)
print(int(z["timeouts"].sum()), int(z["terminals"].sum()), z["timeouts"].dtype, list(z["episode_ends"]))
print(repr(float(z["rewards"][:750].sum())), repr(float(z["observations"][750, 0])))
"#;
    let lines = common::python_lines(&py, script, &out);
    assert_eq!(
        lines[0],
        "['actions', 'episode_ends', 'observations', 'rewards', 'terminals', 'timeouts']"
    );
    assert_eq!(lines[1], "(1500, 97) float32 (1500, 9) float32");
    assert_eq!(lines[2], "2 0 bool [np.int64(749), np.int64(1499)]");
    // Episodes in file order (2 then 7), values exactly as in the source.
    let src = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let r2: f64 = src.rewards()[src.episodes()[2].rows()]
        .iter()
        .map(|&r| f64::from(r))
        .sum();
    let got: Vec<f64> = lines[3].split(' ').map(|v| v.parse().unwrap()).collect();
    assert!(
        (got[0] - r2).abs() < 1e-3 * r2.abs().max(1.0),
        "{got:?} vs {r2}"
    );
    assert_eq!(got[1] as f32, src.obs_row(src.episodes()[7].start)[0]);
}

#[test]
fn bad_selections_and_existing_targets_are_refused_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"version": 1, "episodes": [{"index": 400, "selected": true}]}"#,
    )
    .unwrap();
    let out = dir.path().join("o.zarr");
    let run = export(&[
        "--result",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("bad.json") && err.contains("episodes[0].index"),
        "{err}"
    );
    let none = dir.path().join("none.json");
    std::fs::write(&none, r#"{"version": 1, "episodes": []}"#).unwrap();
    let run = export(&[
        "--result",
        none.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("no episodes selected"));
    assert_eq!(
        common::listing(dir.path()).len(),
        2,
        "only the two selections"
    );
    // An existing target is kept as it is.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep"), b"mine").unwrap();
    let run = export(&[
        "--result",
        sample_result().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("already exists"), "{stderr}");
    assert!(
        stderr.contains("(pass --force to replace it)"),
        "the CLI's hint: {stderr}"
    );
    assert_eq!(std::fs::read(out.join("keep")).unwrap(), b"mine");
}

#[test]
fn an_existing_labels_sidecar_is_refused_before_the_target_is_written() {
    // The sample has labels, so an export writes `OUT.labels.csv` beside `OUT`: one already
    // there is refused before `OUT` is written, not after.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("picked.npz");
    let sidecar = dir.path().join("picked.labels.csv");
    std::fs::write(&sidecar, b"mine").unwrap();
    let run = export(&[
        "--result",
        sample_result().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("picked.labels.csv: already exists"),
        "{stderr}"
    );
    assert!(!out.exists(), "the target was not written");
    assert_eq!(std::fs::read(&sidecar).unwrap(), b"mine");
    assert_eq!(
        common::listing(dir.path()).len(),
        1,
        "nothing else was left"
    );
}

#[test]
fn mcap_round_trip_is_identical_and_lists_the_foxglove_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let all = common::select_all(dir.path(), 40);
    let out = dir.path().join("sample.mcap");
    let run = export(&[
        "--result",
        all.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let src = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let back = formats::read(&out, &ReadOptions::default()).unwrap();
    assert_eq!(back.origin().format, "mcap");
    assert_eq!(back.layout(), src.layout());
    assert_eq!(back.episode_ends(), src.episode_ends());
    assert_eq!(back.observations(), src.observations());
    assert_eq!(back.actions(), src.actions());
    assert_eq!(back.rewards(), src.rewards());
    assert_eq!(back.timeouts(), src.timeouts());
    // A range of episodes loads from MCAP like from any format.
    let part = formats::read(
        &out,
        &ReadOptions {
            episodes: Some(3..5),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(part.obs_row(0), src.obs_row(src.episodes()[3].start));
    let Some(py) = common::python() else { return };
    let script = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    summary = make_reader(f).get_summary()
print(sorted(s.name for s in summary.schemas.values()))
counts = summary.statistics.channel_message_counts
print(sorted((c.topic, counts[i]) for i, c in summary.channels.items()))
print(sorted({c.compression for c in summary.chunk_indexes}))
"#;
    let lines = common::python_lines(&py, script, &out);
    assert_eq!(
        lines[0],
        "['foxglove.FrameTransforms', 'foxglove.SceneUpdate', 'sift.Transition']"
    );
    assert_eq!(
        lines[1],
        "[('/scene', 41), ('/sift/transitions', 30000), ('/tf', 30000)]"
    );
    assert_eq!(lines[2], "['zstd']");
}

#[test]
fn a_damaged_mcap_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let run = export(&[
        "--result",
        sample_result().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success());
    let bytes = std::fs::read(&out).unwrap();
    for (name, damaged) in [
        ("truncated.mcap", bytes[..bytes.len() / 2].to_vec()),
        ("flipped.mcap", {
            let mut b = bytes.clone();
            let k = b.len() / 3;
            for x in &mut b[k..k + 64] {
                *x ^= 0x5a;
            }
            b
        }),
        ("magic-only.mcap", bytes[..8].to_vec()),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, damaged).unwrap();
        let o = common::sift(&["inspect", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "{name}: exit 1, not a crash");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(name), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
    }
}
