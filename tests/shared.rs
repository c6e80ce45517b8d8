//! Tests against the datasets in `../shared/data` (made with the official simulator). Each one
//! skips with a message when `../shared` is absent; CI has it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stderr)]

mod common;

use std::path::Path;

use sift::dataset::FieldName;
use sift::dataset::checks::run_checks;
use sift::dataset::stats::episode_stats;
use sift::formats::{self, Overwrite, ReadOptions, WriteOptions};
use sift::workspace::Recipe;
use sift::{LayoutKind, Task};

fn raw() -> ReadOptions {
    ReadOptions {
        clip: false,
        ..ReadOptions::default()
    }
}

fn agrees_with_labels(name: &str, task: Task, n_episodes: usize) {
    let Some(path) = common::shared(name) else {
        return;
    };
    let ds = formats::read(&path, &ReadOptions::default()).unwrap();
    assert_eq!(ds.layout().task, task);
    assert_eq!(ds.layout().kind, LayoutKind::V1);
    assert_eq!(ds.n_episodes(), n_episodes);
    let labels = formats::read_labels(&formats::labels_sidecar(&path)).unwrap();
    let rows = labels.for_dataset(&ds).unwrap();
    let stats = episode_stats(&ds);
    for (s, l) in stats.iter().zip(rows) {
        assert_eq!(Some(s.start), l.start, "episode {}", l.episode);
        assert_eq!(Some(s.len), l.n_steps, "episode {}", l.episode);
        let r = l.return_.unwrap();
        assert!(
            (s.return_ - r).abs() < 1e-3,
            "episode {}: {} vs {r}",
            l.episode,
            s.return_
        );
        assert_eq!(Some(s.success), l.success, "episode {}", l.episode);
        // The generator counts momentary success on the state after each step: one step apart.
        let mms = l.mean_momentary_success.unwrap();
        assert!(
            (s.mean_momentary_success - mms).abs() <= 2.0 / s.len as f64,
            "episode {}: {} vs {mms}",
            l.episode,
            s.mean_momentary_success
        );
    }
    let report = run_checks(&formats::read(&path, &raw()).unwrap());
    assert!(report.ok(), "{:?}", report.failures().collect::<Vec<_>>());
}

#[test]
fn push_mixed_agrees_with_labels() {
    agrees_with_labels("push-sim-mixed-dev.zarr", Task::Push, 120);
}

#[test]
fn push_expert_agrees_with_labels() {
    agrees_with_labels("push-sim-expert-dev.zarr", Task::Push, 60);
}

#[test]
fn lift_mixed_agrees_with_labels() {
    agrees_with_labels("lift-sim-mixed-dev.zarr", Task::Lift, 60);
}

#[test]
fn rrc22_hdf5_holds_the_same_episodes_field_by_field() {
    let (Some(v1_path), Some(h5_path)) = (
        common::shared("push-sim-mixed-dev.zarr"),
        common::shared("push-sim-mixed-dev.rrc22.hdf5"),
    ) else {
        return;
    };
    let v1 = formats::read(&v1_path, &raw()).unwrap();
    let h5 = formats::read(&h5_path, &raw()).unwrap();
    assert_eq!(h5.layout().kind, LayoutKind::Rrc22);
    assert_eq!(h5.layout().task, Task::Push);
    assert_eq!(v1.n_transitions(), h5.n_transitions());
    assert_eq!(v1.episodes(), h5.episodes());
    assert_eq!(v1.actions(), h5.actions());
    assert_eq!(v1.rewards(), h5.rewards());
    assert_eq!(v1.timeouts(), h5.timeouts());
    for name in FieldName::ALL {
        let (a, b) = (v1.layout().range(name), h5.layout().range(name));
        for row in (0..v1.n_transitions()).step_by(7) {
            assert_eq!(
                &v1.obs_row(row)[a.clone()],
                &h5.obs_row(row)[b.clone()],
                "{} at row {row}",
                name.as_str()
            );
        }
    }
    // And the override refuses nothing but uses the order it is given.
    let forced = formats::read(
        &h5_path,
        &ReadOptions {
            layout: Some(LayoutKind::V1),
            episodes: Some(0..2),
            ..raw()
        },
    )
    .unwrap();
    assert_eq!(forced.layout().kind, LayoutKind::V1);
    assert!(
        !run_checks(&forced).ok(),
        "the wrong order fails its self-checks"
    );
}

#[test]
fn zarr_python_reads_what_sift_writes() {
    let Some(py) = common::python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let ds = formats::read(&common::sample(), &raw()).unwrap();
    let out = dir.path().join("written.zarr");
    formats::write_v1(
        &ds,
        &out,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &|_, _| Ok(()),
    )
    .unwrap();
    let dump = dir.path().join("dump");
    std::fs::create_dir(&dump).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/dump_v1.py");
    let status = std::process::Command::new(&py)
        .arg(&script)
        .arg(&out)
        .arg(&dump)
        .status()
        .unwrap();
    assert!(status.success());
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dump.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["observations"]["dtype"], "<f4");
    assert_eq!(meta["observations"]["shape"][1], 97);
    assert_eq!(meta["timeouts"]["dtype"], "|b1");
    assert_eq!(meta["episode_ends"]["dtype"], "<i8");
    assert_eq!(meta["observations"]["compressor"]["id"], "blosc");
    assert_eq!(meta["observations"]["compressor"]["cname"], "lz4");
    assert_eq!(meta["observations"]["compressor"]["shuffle"], 1);
    let f32_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let read = |name: &str| std::fs::read(dump.join(format!("{name}.bin"))).unwrap();
    assert!(read("observations") == f32_bytes(ds.observations()));
    assert!(read("actions") == f32_bytes(ds.actions()));
    assert!(read("rewards") == f32_bytes(ds.rewards()));
    let timeouts: Vec<u8> = ds.timeouts().iter().map(|&t| u8::from(t)).collect();
    assert!(read("timeouts") == timeouts);
    let ends: Vec<u8> = ds
        .episode_ends()
        .iter()
        .flat_map(|e| e.to_le_bytes())
        .collect();
    assert!(read("episode_ends") == ends);
}

#[test]
fn forward_kinematics_matches_the_official_fixture() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/fixtures/trifingerpro_kinematics_data.json");
    let Ok(bytes) = std::fs::read(&path) else {
        common::skip_ci(&format!(
            "{} not found (../shared is absent)",
            path.display()
        ));
        return;
    };
    let fixture: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    let joints = fixture["joint_positions"].as_array().unwrap();
    let tips = fixture["tip_positions"].as_array().unwrap();
    assert_eq!(joints.len(), 217);
    let mut worst = 0.0f64;
    for (q, t) in joints.iter().zip(tips) {
        let q: Vec<f64> = q
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for f in 0..3 {
            let got = sift::trifinger::kinematics::fingertip_position(
                f,
                [q[3 * f], q[3 * f + 1], q[3 * f + 2]],
            );
            for axis in 0..3 {
                let expected = t[f][axis].as_f64().unwrap();
                worst = worst.max((got[axis] - expected).abs());
            }
        }
    }
    assert!(worst < 1e-6, "worst error {worst} m");
}

#[test]
fn augmented_shared_datasets_pass_every_check() {
    for name in [
        "push-sim-mixed-dev.zarr",
        "lift-sim-mixed-dev.zarr",
        "push-sim-mixed-dev.rrc22.hdf5",
    ] {
        let Some(path) = common::shared(name) else {
            return;
        };
        let ds = formats::read(&path, &raw()).unwrap();
        let aug = sift::symmetry::augment(&ds).unwrap();
        assert_eq!(aug.n_episodes(), 3 * ds.n_episodes());
        assert_eq!(aug.n_transitions(), 3 * ds.n_transitions());
        let report = run_checks(&aug);
        assert!(
            report.ok(),
            "{name}: {:?}",
            report.failures().collect::<Vec<_>>()
        );
        // The raw part is the input, bit for bit, and the provenance says which copy is which.
        assert_eq!(
            &aug.observations()[..ds.observations().len()],
            ds.observations()
        );
        let p = aug.provenance().unwrap();
        assert_eq!(
            p[ds.n_episodes()].rotation,
            sift::symmetry::Rotation::MINUS_120
        );
        assert_eq!(p[2 * ds.n_episodes() + 7].source_episode, 7);
        // Returns are invariant.
        let (a, b) = (episode_stats(&ds), episode_stats(&aug));
        for (i, s) in a.iter().enumerate() {
            assert!((b[i + 2 * ds.n_episodes()].return_ - s.return_).abs() < 1e-9);
        }
    }
}

#[test]
fn validate_accepts_what_augment_writes() {
    let Some(path) = common::shared("push-sim-mixed-dev.zarr") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("aug.zarr");
    common::sift_ok(&[
        "augment",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let check = common::sift(&["validate", out.to_str().unwrap()]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
    let back = formats::read(&out, &raw()).unwrap();
    assert_eq!(back.n_episodes(), 360);
    assert_eq!(
        back.provenance().unwrap()[359].rotation,
        sift::symmetry::Rotation::MINUS_240
    );
    // The labels came along: every copy keeps its source episode's label.
    let labels = formats::read_labels(&formats::labels_sidecar(&out)).unwrap();
    let src = formats::read_labels(&formats::labels_sidecar(&path)).unwrap();
    assert_eq!(labels.rows[240 + 17].policy, src.rows[17].policy);
}

#[test]
fn the_sift_recipe_beats_both_return_baselines_on_push_dev() {
    // The measure on the shared dev set, with the full config of Sift's recipe (about
    // a minute in release). Recorded runs: docs/RESULTS.md (seed 0: precision 0.892,
    // accuracy 0.925; top 10 % 0.833 / 0.567, top 50 % 0.733 / 0.733).
    let Some((sift, top10, top50, _)) =
        recipe_on("push-sim-mixed-dev.zarr", Task::Push, Recipe::Sift)
    else {
        return;
    };
    // Well above both: ten points of accuracy over the better baseline, and more precise.
    let best_accuracy = top10.accuracy().max(top50.accuracy());
    assert!(
        sift.accuracy() >= best_accuracy + 0.10,
        "accuracy {} vs baselines {best_accuracy}",
        sift.accuracy()
    );
    assert!(
        sift.precision().unwrap_or(0.0)
            > top10
                .precision()
                .unwrap_or(0.0)
                .max(top50.precision().unwrap_or(0.0)),
        "precision {:?} vs {:?} / {:?}",
        sift.precision(),
        top10.precision(),
        top50.precision()
    );
}

/// A recipe's run on a shared dev set (seed 0), its confusion matrix and the return
/// baselines' against the labels, and the result.
fn recipe_on(
    name: &str,
    task: Task,
    recipe: sift::workspace::Recipe,
) -> Option<(
    sift::selection::Confusion,
    sift::selection::Confusion,
    sift::selection::Confusion,
    sift::filter::FilterResult,
)> {
    use sift::selection::Confusion;
    let path = common::shared(name)?;
    let ds = formats::read(&path, &ReadOptions::default()).unwrap();
    let labels = formats::read_labels(&formats::labels_sidecar(&path)).unwrap();
    let expert: Vec<bool> = labels
        .for_dataset(&ds)
        .unwrap()
        .iter()
        .map(|r| r.is_expert)
        .collect();
    let config = recipe.config(task);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let r = sift::filter::run(&ds, &config, &cancel, &mut |_| {})
        .unwrap()
        .result;
    let selected: Vec<bool> = r.episodes.iter().map(|e| e.selected).collect();
    let mask = |indices: &[usize]| {
        let mut m = vec![false; ds.n_episodes()];
        for &i in indices {
            m[i] = true;
        }
        m
    };
    let ours = Confusion::of(&selected, &expert);
    let top10 = Confusion::of(&mask(&r.baselines.top10), &expert);
    let top50 = Confusion::of(&mask(&r.baselines.top50), &expert);
    eprintln!(
        "{name}: {} {ours:?}\ntop10 {top10:?}\ntop50 {top50:?}",
        recipe.name()
    );
    Some((ours, top10, top50, r))
}

/// Every episode has an uncertainty >= 0 and the diagnostics are probabilities.
fn assert_reports_its_uncertainty(r: &sift::filter::FilterResult) {
    assert!(
        r.episodes
            .iter()
            .all(|e| e.uncertainty >= 0.0 && e.uncertainty.is_finite())
    );
    assert!(
        r.episodes.iter().any(|e| e.uncertainty > 0.0),
        "some episode is uncertain"
    );
    let d = r.diagnostics.as_ref().unwrap();
    assert!((0.0..=1.0).contains(&d.expert_fraction), "{d:?}");
    assert!((0.5..=1.0).contains(&d.estimated_accuracy), "{d:?}");
}

#[test]
fn the_default_beats_both_return_baselines_on_push_dev() {
    // Recorded runs: docs/RESULTS.md (the default on the tuning sets).
    let Some((ours, top10, top50, r)) =
        recipe_on("push-sim-mixed-dev.zarr", Task::Push, Recipe::default())
    else {
        return;
    };
    let best = top10.accuracy().max(top50.accuracy());
    assert!(
        ours.accuracy() >= best + 0.10,
        "accuracy {} vs baselines {best}",
        ours.accuracy()
    );
    assert_reports_its_uncertainty(&r);
}

#[test]
fn the_default_beats_the_top_half_by_return_on_lift_dev() {
    // Lift is where the return is the better evidence: the default must use it, not lose to it.
    let Some((ours, top10, top50, r)) =
        recipe_on("lift-sim-mixed-dev.zarr", Task::Lift, Recipe::default())
    else {
        return;
    };
    assert!(
        ours.accuracy() > top50.accuracy() && ours.accuracy() > top10.accuracy(),
        "accuracy {} vs top 50 % {} / top 10 % {}",
        ours.accuracy(),
        top50.accuracy(),
        top10.accuracy()
    );
    // Not stuck at its seed.
    assert!(ours.selected() > 2 * top10.selected(), "{ours:?}");
    assert_reports_its_uncertainty(&r);
}
