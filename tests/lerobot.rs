//! LeRobot v3.0: a dataset written by the official library (`tests/fixtures/lerobot/`, made by
//! `tools/lerobot_official.py`) reads with the values it was written from; Sift's exports read
//! back equal and match what the official `LeRobotDataset` read from the same exports (shipped
//! as JSON, since the official library needs torch); bad inputs give errors that name the file
//! and the field; the CLI inspects, validates, filters and exports a LeRobot folder.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use serde_json::Value;
use sift::dataset::Dataset;
use sift::formats::{self, ReadOptions};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/lerobot")
        .join(name)
}

fn generic() -> PathBuf {
    fixture("sample-generic")
}

fn read(path: &Path) -> Dataset {
    formats::read(path, &ReadOptions::default()).unwrap()
}

/// Copies a directory tree.
fn copy_tree(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for entry in std::fs::read_dir(src).unwrap() {
        let entry = entry.unwrap();
        let to = dst.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &to);
        } else {
            std::fs::copy(entry.path(), &to).unwrap();
        }
    }
}

/// The fixture's source values: its episodes are the sample's first five, cut to 40 frames.
#[test]
fn the_official_writers_dataset_reads_with_the_values_it_was_written_from() {
    let ds = read(&generic());
    let sample = read(&common::sample());
    let layout = ds.layout();
    assert!(!layout.is_trifinger());
    assert_eq!(layout.name(), "generic/lerobot");
    let names: Vec<&str> = layout.features().iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        ["observation.state", "observation.environment_state"]
    );
    assert_eq!((ds.obs_dim(), ds.action_dim()), (24, 9));
    assert_eq!(layout.features()[0].component_names[9], "joint_velocity_0");
    assert_eq!(ds.n_episodes(), 5);
    assert!(ds.episodes().iter().all(|e| e.len == 40));
    assert!(ds.has_reward());
    let sample_layout = sample.layout();
    use sift::dataset::FieldName as F;
    for (e, ep) in ds.episodes().iter().enumerate() {
        let src_start = sample.episodes()[e].start;
        for k in 0..ep.len {
            let (row, src) = (ds.obs_row(ep.start + k), sample.obs_row(src_start + k));
            let mut expected = Vec::new();
            for f in [
                F::JointPosition,
                F::JointVelocity,
                F::ObjectPosition,
                F::DesiredGoal,
            ] {
                expected.extend_from_slice(&src[sample_layout.range(f)]);
            }
            assert_eq!(row, expected.as_slice(), "episode {e} frame {k}");
            assert_eq!(
                ds.action_row(ep.start + k),
                sample.action_row(src_start + k)
            );
            assert_eq!(ds.rewards()[ep.start + k], sample.rewards()[src_start + k]);
        }
    }
    let meta = ds.lerobot().unwrap();
    assert_eq!(meta.fps, 50.0);
    assert_eq!(
        meta.tasks,
        ["push the cube to the goal", "push the cube, weak policy"]
    );
    assert_eq!(meta.episodes[1].tasks, ["push the cube, weak policy"]);
    assert_eq!(meta.video_keys(), ["observation.images.top"]);
    let seg = &meta.episodes[2].videos[0];
    assert_eq!((seg.chunk_index, seg.file_index), (0, 0));
    assert!((seg.from_timestamp_s - 1.6).abs() < 1e-9, "{seg:?}");
    assert!((seg.to_timestamp_s - 2.4).abs() < 1e-9, "{seg:?}");
    assert!(meta.done.as_ref().unwrap()[39]);
    assert_eq!(meta.timestamps_s[39], 39.0 / 50.0);
}

#[test]
fn obs_features_choose_the_observation_and_refuse_what_is_not_a_float_vector() {
    let options = ReadOptions {
        obs_features: Some(vec!["observation.environment_state".into()]),
        ..ReadOptions::default()
    };
    let ds = formats::read(&generic(), &options).unwrap();
    assert_eq!(ds.obs_dim(), 6);
    for (bad, says) in [
        ("observation.images.top", "dtype video"),
        ("observation.nothing", "no such feature"),
        ("timestamp", "index column"),
    ] {
        let options = ReadOptions {
            obs_features: Some(vec![bad.into()]),
            ..ReadOptions::default()
        };
        let e = formats::read(&generic(), &options).unwrap_err().to_string();
        assert!(e.contains(bad) && e.contains(says), "{bad}: {e}");
    }
}

#[test]
fn a_partial_load_keeps_whole_episodes_and_their_metadata() {
    let options = ReadOptions {
        episodes: Some(1..3),
        ..ReadOptions::default()
    };
    let part = formats::read(&generic(), &options).unwrap();
    let all = read(&generic());
    assert_eq!(part.n_episodes(), 2);
    assert_eq!(part.obs_row(0), all.obs_row(40));
    assert_eq!(part.origin().first_episode, 1);
    let meta = part.lerobot().unwrap();
    assert_eq!(meta.episodes[0].episode_index, 1);
    assert_eq!(meta.timestamps_s.len(), 80);
}

/// Writes a minimal selection of `selected` out of `n` episodes.
fn selection(dir: &Path, n: usize, selected: &[usize]) -> PathBuf {
    let episodes: Vec<Value> = (0..n)
        .map(|i| serde_json::json!({"index": i, "selected": selected.contains(&i)}))
        .collect();
    let path = dir.join("selection.json");
    std::fs::write(
        &path,
        serde_json::json!({"version": 1, "episodes": episodes}).to_string(),
    )
    .unwrap();
    path
}

/// `sift export SRC --result SEL --format lerobot [--augment] --out OUT`.
fn export_lerobot(src: &Path, sel: &Path, out: &Path, augment: bool) -> std::process::Output {
    let mut args = vec![
        "export",
        src.to_str().unwrap(),
        "--result",
        sel.to_str().unwrap(),
        "--format",
        "lerobot",
        "--out",
        out.to_str().unwrap(),
    ];
    if augment {
        args.push("--augment");
    }
    common::sift(&args)
}

/// Sums, first and last rows of every loaded column of each episode, as the official dump
/// writes them, compared with the official library's reading.
fn assert_matches_official(ds: &Dataset, official: &Value) {
    let meta = ds.lerobot().unwrap();
    assert_eq!(official["codebase_version"], "v3.0");
    assert_eq!(
        official["total_episodes"].as_u64().unwrap() as usize,
        ds.n_episodes()
    );
    assert_eq!(
        official["total_frames"].as_u64().unwrap() as usize,
        ds.n_transitions()
    );
    assert_eq!(
        official["num_frames"].as_u64().unwrap() as usize,
        ds.n_transitions()
    );
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-4 * (1.0 + a.abs().max(b.abs())),
            "{what}: Sift {a}, official {b}"
        );
    };
    let episodes = official["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), ds.n_episodes());
    let layout = ds.layout();
    for (e, (ep, off)) in ds.episodes().iter().zip(episodes).enumerate() {
        assert_eq!(off["episode_index"].as_u64().unwrap() as usize, e);
        assert_eq!(off["length"].as_u64().unwrap() as usize, ep.len);
        assert_eq!(off["from"].as_u64().unwrap() as usize, ep.start);
        assert_eq!(off["to"].as_u64().unwrap() as usize, ep.start + ep.len);
        let tasks: Vec<String> = off["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap().to_string())
            .collect();
        assert_eq!(tasks, meta.episodes[e].tasks, "episode {e}");
        let features = layout
            .features()
            .iter()
            .map(|f| (f, false))
            .chain(layout.action_features().iter().map(|f| (f, true)));
        let name_of = |f: &sift::dataset::Feature, action: bool| -> String {
            if action {
                "action".into()
            } else if layout.is_trifinger() {
                "observation.state".into()
            } else {
                f.name.clone()
            }
        };
        for (f, action) in features {
            let name = name_of(f, action);
            let row = |r: usize| -> &[f32] {
                if action {
                    ds.action_row(r)
                } else {
                    ds.obs_row(r)
                }
            };
            // A TriFinger layout's features are the fields of one observation.state.
            for (k, col) in f.range.clone().enumerate() {
                let j = if layout.is_trifinger() && !action {
                    col
                } else {
                    k
                };
                let sum: f64 = ep.rows().map(|r| f64::from(row(r)[col])).sum();
                close(
                    sum,
                    off["sums"][&name][j].as_f64().unwrap(),
                    &format!("{name}[{j}] sum, episode {e}"),
                );
                close(
                    f64::from(row(ep.start)[col]),
                    off["first"][&name][j].as_f64().unwrap(),
                    &format!("{name}[{j}] first"),
                );
                close(
                    f64::from(row(ep.last())[col]),
                    off["last"][&name][j].as_f64().unwrap(),
                    &format!("{name}[{j}] last"),
                );
            }
        }
        let reward: f64 = ep.rows().map(|r| f64::from(ds.rewards()[r])).sum();
        close(
            reward,
            off["sums"]["next.reward"][0].as_f64().unwrap(),
            "reward sum",
        );
        let ts: f64 = ep.rows().map(|r| f64::from(meta.timestamps_s[r])).sum();
        close(
            ts,
            off["sums"]["timestamp"][0].as_f64().unwrap(),
            "timestamp sum",
        );
        let index_sum: f64 = ep.rows().map(|r| r as f64).sum();
        if let Some(ix) = off["sums"].get("index") {
            close(index_sum, ix[0].as_f64().unwrap(), "index sum");
        }
        close(
            (e * ep.len) as f64,
            off["sums"]["episode_index"][0].as_f64().unwrap(),
            "episode_index sum",
        );
        for seg in &meta.episodes[e].videos {
            let v = &off["videos"][&seg.key];
            close(
                seg.from_timestamp_s,
                v["from_timestamp"].as_f64().unwrap(),
                "video from",
            );
            close(
                seg.to_timestamp_s,
                v["to_timestamp"].as_f64().unwrap(),
                "video to",
            );
            assert_eq!(v["file_index"].as_i64().unwrap(), seg.file_index);
        }
    }
}

#[test]
fn an_export_of_a_lerobot_subset_reads_back_equal_and_as_the_official_library_read_it() {
    let dir = tempfile::tempdir().unwrap();
    let sel = selection(dir.path(), 5, &[1, 3]);
    let out = dir.path().join("subset");
    let run = export_lerobot(&generic(), &sel, &out, false);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let src = read(&generic());
    let ds = read(&out);
    assert_eq!(ds.n_episodes(), 2);
    for (k, e) in [1usize, 3].into_iter().enumerate() {
        let (a, b) = (src.episodes()[e], ds.episodes()[k]);
        assert_eq!(a.len, b.len);
        let w = src.obs_dim();
        assert_eq!(
            &src.observations()[a.start * w..(a.start + a.len) * w],
            &ds.observations()[b.start * w..(b.start + b.len) * w]
        );
        assert_eq!(
            src.lerobot().unwrap().episodes[e].videos,
            ds.lerobot().unwrap().episodes[k].videos,
            "the video segments keep their files and timestamps"
        );
        assert_eq!(
            src.lerobot().unwrap().episodes[e].tasks,
            ds.lerobot().unwrap().episodes[k].tasks
        );
    }
    // The rewritten data file has the source's column types (fixed-size lists stay fixed-size).
    let types = |root: &Path| {
        let file = std::fs::File::open(root.join("data/chunk-000/file-000.parquet")).unwrap();
        let b =
            parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
        let schema = b.schema().clone();
        schema
            .fields()
            .iter()
            .map(|f| (f.name().clone(), f.data_type().clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(types(&generic()), types(&out));
    // The video file is copied byte for byte, not re-encoded.
    let video = "videos/observation.images.top/chunk-000/file-000.mp4";
    assert_eq!(
        std::fs::read(generic().join(video)).unwrap(),
        std::fs::read(out.join(video)).unwrap()
    );
    // What the official library read from this same export.
    let official: Value =
        serde_json::from_slice(&std::fs::read(fixture("sift-export.official.json")).unwrap())
            .unwrap();
    assert_matches_official(&ds, &official);
    // The official reading decodes the copied video at each episode's timestamps: the fixture's
    // frames have brightness (5 frame + 40 source episode) mod 256 (H.264 is lossy: +-3).
    for (k, e) in [1usize, 3].into_iter().enumerate() {
        let v = &official["episodes"][k]["videos"]["observation.images.top"];
        let expect = |frame: usize| ((frame * 5 + e * 40) % 256) as f64;
        let (first, last) = (
            v["first_frame_mean"].as_f64().unwrap(),
            v["last_frame_mean"].as_f64().unwrap(),
        );
        assert!(
            (first - expect(0)).abs() <= 3.0,
            "episode {k}: first frame {first}"
        );
        assert!(
            (last - expect(39)).abs() <= 3.0,
            "episode {k}: last frame {last}"
        );
    }
    // The statistics agree with the data (the validate check), for the subset.
    let report = sift::dataset::checks::run_checks(&ds);
    assert!(report.ok(), "{report:?}");
    assert!(
        report
            .checks
            .iter()
            .any(|c| c.name == "stats" && c.checked > 0)
    );
}

#[test]
fn trifinger_data_exports_as_lerobot_and_reads_back_with_its_trifinger_layout() {
    let dir = tempfile::tempdir().unwrap();
    let sel = selection(dir.path(), 40, &[0, 5, 9]);
    let out = dir.path().join("push-lerobot");
    let run = export_lerobot(&common::sample(), &sel, &out, false);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let src = read(&common::sample());
    let ds = read(&out);
    assert_eq!(ds.layout().name(), "push/v1");
    assert_eq!(ds.n_episodes(), 3);
    for (k, e) in [0usize, 5, 9].into_iter().enumerate() {
        let (a, b) = (src.episodes()[e], ds.episodes()[k]);
        assert_eq!(a.len, b.len);
        for t in 0..a.len {
            assert_eq!(src.obs_row(a.start + t), ds.obs_row(b.start + t));
            assert_eq!(src.action_row(a.start + t), ds.action_row(b.start + t));
            assert_eq!(src.rewards()[a.start + t], ds.rewards()[b.start + t]);
        }
    }
    let official: Value =
        serde_json::from_slice(&std::fs::read(fixture("sample-trifinger.official.json")).unwrap())
            .unwrap();
    assert_matches_official(&ds, &official);
    // The official __getitem__ gave each episode's first and last frame with the same values.
    assert_eq!(official["getitem_checked"], 6);
    let report = sift::dataset::checks::run_checks(&ds);
    assert!(report.ok(), "{report:?}");
}

#[test]
fn augmented_trifinger_data_exports_as_lerobot_x3() {
    let dir = tempfile::tempdir().unwrap();
    let sel = selection(dir.path(), 40, &[2, 3]);
    let out = dir.path().join("x3");
    let run = export_lerobot(&common::sample(), &sel, &out, true);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let ds = read(&out);
    assert_eq!(ds.n_episodes(), 6);
    assert!(sift::dataset::checks::run_checks(&ds).ok());
    // Augmenting a generic dataset is refused, and leaves nothing behind.
    let sel = selection(dir.path(), 5, &[0]);
    let refused = dir.path().join("refused");
    let run = export_lerobot(&generic(), &sel, &refused, true);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("symmetry"), "{stderr}");
    assert!(!refused.exists());
}

/// Copies the fixture, lets `edit` break it, and returns the error of reading it.
fn broken(edit: impl FnOnce(&Path)) -> String {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_tree(&generic(), &root);
    edit(&root);
    formats::read(&root, &ReadOptions::default())
        .map(|_| "read without error".to_string())
        .unwrap_or_else(|e| e.to_string())
}

fn edit_info(root: &Path, f: impl FnOnce(&mut Value)) {
    let path = root.join("meta/info.json");
    let mut info: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    f(&mut info);
    std::fs::write(&path, info.to_string()).unwrap();
}

/// Rewrites the data file with `episode_index` changed by `f`.
fn edit_episode_index(root: &Path, f: impl Fn(i64) -> i64) {
    use arrow_array::cast::AsArray;
    use arrow_array::types::Int64Type;
    use std::sync::Arc;
    let path = root.join("data/chunk-000/file-000.parquet");
    let file = std::fs::File::open(&path).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let batches: Vec<_> = reader.map(|b| b.unwrap()).collect();
    let schema = batches[0].schema();
    let i = schema.index_of("episode_index").unwrap();
    let edited: Vec<_> = batches
        .iter()
        .map(|b| {
            let mut cols = b.columns().to_vec();
            let e = cols[i].as_primitive::<Int64Type>();
            cols[i] = Arc::new(arrow_array::Int64Array::from_iter_values(
                e.values().iter().map(|&v| f(v)),
            ));
            arrow_array::RecordBatch::try_new(schema.clone(), cols).unwrap()
        })
        .collect();
    let out = std::fs::File::create(&path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(out, schema.clone(), None).unwrap();
    for b in &edited {
        w.write(b).unwrap();
    }
    w.close().unwrap();
}

#[test]
fn bad_lerobot_inputs_give_errors_that_name_the_file_and_the_field() {
    let e = broken(|root| std::fs::remove_dir_all(root.join("meta/episodes")).unwrap());
    assert!(e.contains("meta/episodes"), "{e}");
    let e = broken(|root| {
        edit_info(root, |i| {
            i["features"]["observation.state"]["dtype"] = "int64".into()
        })
    });
    assert!(
        e.contains("info.json") && e.contains("observation.state") && e.contains("int64"),
        "{e}"
    );
    let e = broken(|root| edit_info(root, |i| i["codebase_version"] = "v2.1".into()));
    assert!(e.contains("codebase_version") && e.contains("v2.1"), "{e}");
    let e = broken(|root| std::fs::write(root.join("meta/info.json"), "{ not json").unwrap());
    assert!(e.contains("info.json") && e.contains("JSON"), "{e}");
    let e = broken(|root| edit_episode_index(root, |v| if v >= 2 { v + 1 } else { v }));
    assert!(
        e.contains("episode_index") && e.contains("episode 2 is missing"),
        "{e}"
    );
    let e = broken(|root| {
        let path = root.join("data/chunk-000/file-000.parquet");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    });
    assert!(
        e.contains("file-000.parquet") && e.contains("parquet"),
        "{e}"
    );
    let e = broken(|root| edit_info(root, |i| i["total_frames"] = 201.into()));
    assert!(e.contains("total_frames") && e.contains("200"), "{e}");
    // Without meta/info.json the folder is not a LeRobot dataset at all.
    let e = broken(|root| std::fs::remove_file(root.join("meta/info.json")).unwrap());
    assert!(e.contains("meta/info.json"), "{e}");
}

#[test]
fn validate_checks_timestamps_and_statistics_of_a_lerobot_dataset() {
    let ds = read(&generic());
    let report = sift::dataset::checks::run_checks(&ds);
    let names: Vec<&str> = report.checks.iter().map(|c| c.name).collect();
    assert_eq!(names, ["finite", "timestamps", "done", "stats"]);
    assert!(report.ok(), "{report:?}");
    // Stale statistics are caught.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_tree(&generic(), &root);
    let path = root.join("meta/stats.json");
    let mut stats: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    stats["action"]["max"][3] = 5.0.into();
    std::fs::write(&path, stats.to_string()).unwrap();
    let run = common::sift(&["validate", root.to_str().unwrap()]);
    assert!(!run.status.success());
    let out =
        String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
    assert!(out.contains("stats"), "{out}");
}

#[test]
fn the_cli_inspects_validates_and_filters_a_lerobot_folder() {
    let path = generic();
    let inspect = common::sift_ok(&["inspect", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&inspect.stdout);
    assert!(
        text.contains("lerobot") && text.contains("observation.environment_state"),
        "{text}"
    );
    common::sift_ok(&["validate", path.to_str().unwrap()]);
    // The filter on data of another robot: a larger generic set, the sample as LeRobot with a
    // robot type that is not TriFinger's.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("generic");
    let sel = selection(dir.path(), 40, &(0..40).collect::<Vec<_>>());
    let run = export_lerobot(&common::sample(), &sel, &out, false);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    edit_info(&out, |i| i["robot_type"] = "other_arm".into());
    assert_eq!(read(&out).layout().name(), "generic/lerobot");
    let result = dir.path().join("r.json");
    common::sift_ok(&[
        "filter",
        out.to_str().unwrap(),
        "--out",
        result.to_str().unwrap(),
        "--epochs",
        "2",
        "--max-turns",
        "2",
    ]);
    let r: Value = serde_json::from_slice(&std::fs::read(&result).unwrap()).unwrap();
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 40);
    let selected = episodes.iter().filter(|e| e["selected"] == true).count();
    assert!(selected > 0 && selected < 40, "{selected}");
}

#[test]
fn without_a_reward_the_filter_seeds_from_review_labels() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("no-reward");
    copy_tree(&generic(), &root);
    edit_info(&root, |i| {
        i["features"].as_object_mut().unwrap().remove("next.reward");
    });
    let ds = read(&root);
    assert!(!ds.has_reward());
    assert!(ds.rewards().iter().all(|&r| r == 0.0));
    let result = dir.path().join("r.json");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "filter",
            root.to_str().unwrap(),
            "--out",
            result.to_str().unwrap(),
            "--epochs",
            "2",
            "--max-turns",
            "2",
        ];
        a.extend_from_slice(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    // No reward and no review: a clear refusal, nothing written.
    let a = args(&["--no-review"]);
    let run = common::sift(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("review"), "{stderr}");
    assert!(!result.exists());
    // Two reviewed experts and one non-expert seed it; their labels are their selection.
    let review = dir.path().join("review.csv");
    std::fs::write(&review, "episode,is_expert\n0,1\n2,1\n1,0\n").unwrap();
    let a = args(&["--review", review.to_str().unwrap()]);
    common::sift_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let r: Value = serde_json::from_slice(&std::fs::read(&result).unwrap()).unwrap();
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 5);
    assert_eq!(episodes[0]["selected"], true);
    assert_eq!(episodes[2]["selected"], true);
    assert_eq!(episodes[1]["selected"], false);
}

#[test]
fn generic_data_is_never_written_in_a_trifinger_format() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.zarr");
    let run = common::sift(&[
        "convert",
        generic().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("generic/lerobot") && stderr.contains("lerobot"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn rrc22_data_exported_as_lerobot_reads_back_in_its_field_order() {
    let dir = tempfile::tempdir().unwrap();
    let hdf5 = dir.path().join("sample.hdf5");
    let sample = read(&common::sample());
    sift::formats::hdf5::write_rrc22(&sample, &hdf5, sift::formats::Overwrite::Refuse).unwrap();
    let sel = selection(dir.path(), 40, &[0, 1]);
    let out = dir.path().join("rrc22-lerobot");
    let run = export_lerobot(&hdf5, &sel, &out, false);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let ds = read(&out);
    assert_eq!(ds.layout().name(), "push/rrc22");
    let report = sift::dataset::checks::run_checks(&ds);
    assert!(report.ok(), "{report:?}");
    let src = read(&hdf5);
    assert_eq!(ds.obs_row(0), src.obs_row(0));
}

/// The sample's first ten episodes as LeRobot, with an out-of-bounds value in episode 1, an
/// infinity in episode 3 and a NaN in episode 7 of the observations; returns the folder, the
/// rows and columns of the three values.
fn trifinger_with_bad_values(dir: &Path) -> (PathBuf, [(usize, usize); 3]) {
    let src = read(&common::sample());
    let (_, high) = src.layout().obs_bounds();
    let d = src.obs_dim();
    let at = |episode: usize, t: usize| src.episodes()[episode].start + t;
    let bad = [(at(1, 4), 30), (at(3, 2), 5), (at(7, 0), 60)];
    let mut obs = src.observations().to_vec();
    obs[bad[0].0 * d + bad[0].1] = high[bad[0].1] + 1000.0;
    obs[bad[1].0 * d + bad[1].1] = f32::INFINITY;
    obs[bad[2].0 * d + bad[2].1] = f32::NAN;
    let ds = Dataset::new(
        src.layout().clone(),
        obs,
        src.actions().to_vec(),
        src.rewards().to_vec(),
        src.timeouts().to_vec(),
        src.episodes().to_vec(),
        src.origin().clone(),
    )
    .unwrap();
    let out = dir.join("bad-values");
    let episodes: Vec<usize> = (0..10).collect();
    sift::export::lerobot::write_lerobot(
        &ds,
        &ds,
        &episodes,
        false,
        &out,
        formats::Overwrite::Refuse,
        &|_, _| Ok(()),
    )
    .unwrap();
    (out, bad)
}

/// The finiteness check and the clip run as the rows are decoded (a full load) or on the rows
/// kept (a partial load): either way the first bad value is named with its row, column and
/// unclipped value, values outside the range never fail a partial load, and the clip moves
/// exactly the out-of-bounds values.
#[test]
fn non_finite_values_are_named_and_out_of_bounds_values_clipped_in_full_and_partial_loads() {
    let dir = tempfile::tempdir().unwrap();
    let (path, bad) = trifinger_with_bad_values(dir.path());
    let layout = read(&common::sample()).layout().clone();
    let (low, high) = layout.obs_bounds();
    let options = |episodes: Option<std::ops::Range<usize>>| ReadOptions {
        episodes,
        ..ReadOptions::default()
    };
    let expect_non_finite = |result: sift::error::Result<Dataset>, (row, col): (usize, usize)| {
        match result {
            Err(sift::error::SiftError::NonFinite {
                row: r,
                col: c,
                value,
                field,
                ..
            }) => {
                assert_eq!((r, c), (row, col));
                // The TriFinger layout's field that holds the column.
                let name = &layout
                    .features()
                    .iter()
                    .find(|f| f.range.contains(&col))
                    .unwrap()
                    .name;
                assert_eq!(field, format!(" ({name})"));
                value
            }
            other => panic!("expected a NonFinite error, got {:?}", other.map(|_| ())),
        }
    };
    // Full load: the infinity comes first and is reported as infinity, not as its bound.
    let value = expect_non_finite(formats::read(&path, &options(None)), bad[1]);
    assert_eq!(value, f32::INFINITY);
    // A partial load fails only on the values it keeps, counting rows in the whole dataset.
    let value = expect_non_finite(formats::read(&path, &options(Some(5..9))), bad[2]);
    assert!(value.is_nan());
    let src = read(&common::sample());
    let d = src.obs_dim();
    for episodes in [None, Some(0..3)] {
        let ds = formats::read(
            &path,
            &ReadOptions {
                episodes: episodes.clone(),
                allow_non_finite: episodes.is_none(),
                ..ReadOptions::default()
            },
        )
        .unwrap();
        let first = ds.origin().first_row;
        let (row, col) = bad[0];
        assert_eq!(ds.obs_row(row - first)[col], high[col], "{episodes:?}");
        // Every other value is the source's, which lies within the bounds.
        for (i, (&a, &b)) in ds
            .observations()
            .iter()
            .zip(&src.observations()[first * d..])
            .enumerate()
        {
            let (r, c) = (first + i / d, i % d);
            if bad.contains(&(r, c)) {
                continue;
            }
            assert_eq!(a, b, "row {r} col {c}");
        }
        if episodes.is_none() {
            let (row, col) = bad[1];
            assert_eq!(
                ds.obs_row(row)[col],
                high[col],
                "the clip bounds an infinity"
            );
            assert!(ds.obs_row(bad[2].0)[bad[2].1].is_nan(), "a NaN stays NaN");
        }
        assert!(
            ds.observations()
                .iter()
                .zip(low.iter().cycle())
                .all(|(v, lo)| v.is_nan() || v >= lo)
        );
    }
    // Without the clip the out-of-bounds value is kept.
    let ds = formats::read(
        &path,
        &ReadOptions {
            clip: false,
            episodes: Some(0..3),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(ds.obs_row(bad[0].0)[bad[0].1], high[bad[0].1] + 1000.0);
}

/// A generic layout's bounds are each column's minimum and maximum over the rows loaded.
#[test]
fn a_generic_layouts_bounds_are_the_loaded_rows_minimum_and_maximum() {
    for episodes in [None, Some(1..3)] {
        let ds = formats::read(
            &generic(),
            &ReadOptions {
                episodes: episodes.clone(),
                ..ReadOptions::default()
            },
        )
        .unwrap();
        let bounds = |values: &[f32], width: usize| {
            let mut low = vec![f32::INFINITY; width];
            let mut high = vec![f32::NEG_INFINITY; width];
            for row in values.chunks_exact(width) {
                for (c, &v) in row.iter().enumerate() {
                    low[c] = low[c].min(v);
                    high[c] = high[c].max(v);
                }
            }
            (low, high)
        };
        assert_eq!(
            ds.layout().obs_bounds(),
            bounds(ds.observations(), ds.obs_dim()),
            "{episodes:?}"
        );
        assert_eq!(
            ds.layout().action_bounds(),
            bounds(ds.actions(), ds.action_dim()),
            "{episodes:?}"
        );
    }
}

/// Rebuilds case `case` of the LeRobot corruption campaign with `seed` under `dir` and returns
/// the damaged dataset's folder.
fn replay_corruption(dir: &Path, seed: u64, case: u64) -> PathBuf {
    let out = dir.join("case");
    let run = common::sift(&[
        "bench",
        "corrupt",
        "--seed",
        &seed.to_string(),
        "--formats",
        "lerobot",
        "--replay",
        &case.to_string(),
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out.join(format!("case-{case}/base-lerobot"))
}

/// A footer whose column chunk has a negative length (case 8476 of the corruption campaign's
/// seed 2: bit flips in `meta/tasks.parquet`) is refused by name; the parquet crate asserts on
/// it, so it once panicked.
#[test]
fn a_footer_with_a_column_chunk_outside_the_file_is_refused_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let root = replay_corruption(dir.path(), 2, 8476);
    match formats::read(&root, &ReadOptions::default()) {
        Err(e) => {
            let e = e.to_string();
            assert!(
                e.contains("meta/tasks.parquet") && e.contains("outside the file"),
                "{e}"
            );
        }
        Ok(_) => panic!("the damaged tasks table read"),
    }
}

/// A page header the parquet crate panics on (campaign seed 3, case 43459: a data page of
/// `meta/tasks.parquet` that claims dictionary encoding without a dictionary) is refused with
/// one error line naming the file, and no panic message before it.
#[test]
fn a_parquet_decoder_panic_on_a_damaged_file_is_one_clean_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = replay_corruption(dir.path(), 3, 43459);
    let run = common::sift(&["inspect", root.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("meta/tasks.parquet") && stderr.contains("the parquet decoder failed"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}
