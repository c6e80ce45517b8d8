//! The built-in sample: it loads, agrees with its labels, passes every check and round-trips.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::os::unix::process::CommandExt as _;

use sift::dataset::checks::run_checks;
use sift::dataset::stats::episode_stats;
use sift::formats::{self, Overwrite, ReadOptions, WriteOptions};
use sift::{LayoutKind, Task};

fn no_progress(_: usize, _: usize) -> sift::Result<()> {
    Ok(())
}

#[test]
fn sample_agrees_with_its_labels() {
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    assert_eq!(ds.layout().task, Task::Push);
    assert_eq!(ds.layout().kind, LayoutKind::V1);
    assert_eq!(ds.n_episodes(), 40);
    assert_eq!(ds.n_transitions(), 30_000);
    let labels = formats::read_labels(&formats::labels_sidecar(&common::sample())).unwrap();
    let rows = labels.for_dataset(&ds).unwrap();
    let stats = episode_stats(&ds);
    for (s, l) in stats.iter().zip(rows) {
        assert_eq!(Some(s.start), l.start);
        assert_eq!(Some(s.len), l.n_steps);
        let r = l.return_.unwrap();
        assert!(
            (s.return_ - r).abs() < 1e-3,
            "episode {}: {} vs {r}",
            l.episode,
            s.return_
        );
    }
    assert!(rows.iter().any(|l| l.is_expert) && rows.iter().any(|l| !l.is_expert));
}

#[test]
fn sample_passes_every_check() {
    let options = ReadOptions {
        clip: false,
        ..ReadOptions::default()
    };
    let ds = formats::read(&common::sample(), &options).unwrap();
    let report = run_checks(&ds);
    for c in &report.checks {
        assert!(c.passed(), "{} fails at {:?}", c.name, c.first_row);
    }
}

#[test]
fn read_write_read_is_identical() {
    let dir = tempfile::tempdir().unwrap();
    let options = ReadOptions {
        clip: false,
        ..ReadOptions::default()
    };
    let a = formats::read(&common::sample(), &options).unwrap();
    let out = dir.path().join("copy.zarr");
    formats::write_v1(
        &a,
        &out,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &no_progress,
    )
    .unwrap();
    let b = formats::read(&out, &options).unwrap();
    assert_eq!(a.observations(), b.observations());
    assert_eq!(a.actions(), b.actions());
    assert_eq!(a.rewards(), b.rewards());
    assert_eq!(a.timeouts(), b.timeouts());
    assert_eq!(a.episodes(), b.episodes());

    // The same through a plain Zarr directory store, with other chunking and codec.
    let dir_out = dir.path().join("copy-dir.zarr");
    let other = WriteOptions {
        chunk_rows: 1000,
        cname: "zstd".into(),
        clevel: 3,
        shuffle: false,
    };
    formats::write_zarr_dir(&a, &dir_out, &other, Overwrite::Refuse, &no_progress).unwrap();
    assert_eq!(formats::detect(&dir_out).unwrap(), formats::Format::ZarrDir);
    let c = formats::read(&dir_out, &options).unwrap();
    assert_eq!(a.observations(), c.observations());
    assert_eq!(a.episodes(), c.episodes());
    // Nothing but the two targets is left in the directory.
    assert_eq!(common::listing(dir.path()).len(), 2);
}

#[test]
fn an_existing_target_is_refused_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let out = dir.path().join("x.zarr");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep"), b"user data").unwrap();
    let err = formats::write_v1(
        &ds,
        &out,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &no_progress,
    )
    .unwrap_err();
    assert!(matches!(err, sift::SiftError::Exists { .. }), "{err}");
    assert_eq!(std::fs::read(out.join("keep")).unwrap(), b"user data");
    formats::write_v1(
        &ds,
        &out,
        &WriteOptions::default(),
        Overwrite::Replace,
        &no_progress,
    )
    .unwrap();
    assert!(!out.join("keep").exists());
    assert_eq!(
        formats::read(&out, &ReadOptions::default())
            .unwrap()
            .n_episodes(),
        40
    );
}

#[test]
fn a_range_of_episodes_loads_alone() {
    let all = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let part = formats::read(
        &common::sample(),
        &ReadOptions {
            episodes: Some(5..9),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(part.n_episodes(), 4);
    assert_eq!(part.origin().first_episode, 5);
    let rows = all.episodes()[5].start..all.episodes()[8].start + all.episodes()[8].len;
    assert_eq!(part.n_transitions(), rows.len());
    let d = all.obs_dim();
    assert_eq!(
        part.observations(),
        &all.observations()[rows.start * d..rows.end * d]
    );
    let stats = episode_stats(&part);
    assert_eq!(stats[0].index, 5);
    assert_eq!(stats[0].start, all.episodes()[5].start);
    // Labels still match a partial load.
    let labels = formats::read_labels(&formats::labels_sidecar(&common::sample())).unwrap();
    assert_eq!(labels.for_dataset(&part).unwrap()[0].episode, 5);
}

#[test]
fn clip_is_on_by_default_and_bounds_hold() {
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let (low, high) = ds.layout().obs_bounds();
    for row in ds.observations().chunks_exact(ds.obs_dim()) {
        for ((v, lo), hi) in row.iter().zip(&low).zip(&high) {
            assert!(v >= lo && v <= hi);
        }
    }
}

#[test]
fn inspect_json_is_one_object_with_the_documented_fields() {
    let out = common::sift_ok(&["inspect", common::sample().to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in [
        "path",
        "task",
        "layout",
        "n_episodes",
        "n_transitions",
        "obs_dim",
        "action_dim",
        "episodes",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["task"], "push");
    assert_eq!(v["layout"], "v1");
    assert_eq!(v["obs_dim"], 97);
    assert_eq!(v["action_dim"], 9);
    let ep = &v["episodes"][3];
    for key in [
        "index",
        "start",
        "len",
        "return",
        "success",
        "final_distance_m",
    ] {
        assert!(ep.get(key).is_some(), "episode lacks {key}");
    }
    assert_eq!(ep["index"], 3);
    assert_eq!(ep["start"], 2250);
}

/// `sift` under a virtual display (scripts/test installs Xvfb when it can), or `None` (the test
/// skips, or fails under CI) when there is none.
fn sift_under_xvfb() -> Option<std::process::Command> {
    let has_xvfb = std::process::Command::new("xvfb-run")
        .arg("--help")
        .output()
        .is_ok();
    if !has_xvfb {
        common::skip_ci("xvfb-run is not installed (apt-get install xvfb libgl1-mesa-dri)");
        return None;
    }
    let mut command = std::process::Command::new("xvfb-run");
    command
        .args(["-a", "-s", "-screen 0 1920x1200x24"])
        .arg(env!("CARGO_BIN_EXE_sift"));
    Some(command)
}

#[test]
fn sift_without_arguments_opens_the_app_on_the_sample() {
    let Some(mut sift) = sift_under_xvfb() else {
        return;
    };
    // The README's first command, `cargo run --release`, is `sift` with no arguments: the app
    // on the built-in sample. It must open and keep running (a window drawing frames) until
    // closed; here it is closed after a few seconds. Its remembered state goes to a temporary
    // home, not the user's.
    let home = tempfile::tempdir().unwrap();
    let mut child = sift
        .env("HOME", home.path())
        .env("XDG_DATA_HOME", home.path().join("data"))
        .env("XDG_CONFIG_HOME", home.path().join("config"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let mut exited = None;
    while started.elapsed() < std::time::Duration::from_secs(8) {
        if let Some(status) = child.try_wait().unwrap() {
            exited = Some(status);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // The whole group: xvfb-run, its Xvfb and the app.
    let group = format!("-{}", child.id());
    let _ = std::process::Command::new("kill")
        .args(["-TERM", "--", &group])
        .status();
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        exited.is_none(),
        "`sift` exited by itself ({exited:?}) instead of showing the app: {stderr}"
    );
    assert!(!stderr.contains("error"), "{stderr}");
}

#[test]
fn the_app_opens_the_sample_and_takes_a_screenshot() {
    let Some(mut sift) = sift_under_xvfb() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("app.png");
    let out = sift
        .args([
            "view",
            "--size",
            "1280x800",
            "--focus",
            "3",
            "--rotations",
            "--screenshot",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height in pixels (the window at 1 point = 1 pixel under Xvfb).
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), (1280, 800));
    // A rendered frame, not a blank one: many distinct colours.
    assert!(bytes.len() > 50_000, "{} bytes", bytes.len());
}

#[test]
fn validate_accepts_the_sample() {
    let out = common::sift(&["validate", common::sample().to_str().unwrap()]);
    assert!(!String::from_utf8(out.stdout).unwrap().contains("FAIL"));
}

#[test]
fn provenance_survives_writing_and_partial_loads() {
    let dir = tempfile::tempdir().unwrap();
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let augmented = sift::symmetry::Augmented::new(&ds);
    let out = dir.path().join("aug.zarr");
    formats::write_v1(
        &augmented,
        &out,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &no_progress,
    )
    .unwrap();
    let all = formats::read(&out, &ReadOptions::default()).unwrap();
    let p = all.provenance().unwrap();
    assert_eq!(p.len(), 120);
    assert_eq!(p[41].rotation, sift::symmetry::Rotation::MINUS_120);
    assert_eq!(p[41].source_episode, 1);
    let part = formats::read(
        &out,
        &ReadOptions {
            episodes: Some(78..82),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    let q = part.provenance().unwrap();
    assert_eq!(q[1].rotation, sift::symmetry::Rotation::MINUS_120);
    assert_eq!(q[2].rotation, sift::symmetry::Rotation::MINUS_240);
    assert_eq!(q[2].source_episode, 0);
    // Streaming and in-memory augmentation agree bit for bit.
    let in_memory = sift::symmetry::augment(&ds).unwrap();
    assert_eq!(in_memory.observations(), all.observations());
    assert_eq!(in_memory.actions(), all.actions());
}

#[test]
fn the_symmetry_figure_is_drawn_from_data() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fig.svg");
    common::sift_ok(&[
        "figure",
        "symmetry",
        common::sample().to_str().unwrap(),
        "--episode",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // One cube path and three fingertip paths per copy.
    assert_eq!(svg.matches("<polyline").count(), 12);
    for label in ["raw copy", "-120 copy", "-240 copy"] {
        assert!(svg.contains(label));
    }
}

#[test]
fn filter_writes_a_result_file_with_the_documented_fields() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("R.json");
    let run = common::sift_ok(&[
        "filter",
        common::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--epochs",
        "1",
        "--max-turns",
        "1",
        "--theta",
        "0.5",
    ]);
    let stdout = String::from_utf8(run.stdout).unwrap();
    // The sidecar labels are picked up: confusion matrices for Sift and both baselines.
    for name in ["sift", "top10", "top50"] {
        assert!(stdout.contains(&format!("  {name} ")), "{stdout}");
    }
    // And how well the confidence and the return rank the episodes, with the best cut.
    for name in ["fused", "mean p", "min p", "p10 p", "return"] {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(&format!("  {name} ")) && l.contains(" ranking AUC ")),
            "{stdout}"
        );
    }
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    for key in [
        "version",
        "dataset",
        "config",
        "seed",
        "theta_conf",
        "turns",
        "episodes",
        "baselines",
    ] {
        assert!(r.get(key).is_some(), "missing {key}");
    }
    assert_eq!(r["episodes"].as_array().unwrap().len(), 40);
    let ep = &r["episodes"][0];
    for key in ["index", "confidence", "fused", "uncertainty", "selected"] {
        assert!(ep.get(key).is_some(), "episode lacks {key}");
    }
    // The default selects by the fused rank, cut where its share check says (or at the top
    // half, saying why), and says how sure it is.
    assert_eq!(r["statistic"], "fused");
    let share = &r["diagnostics"]["share"];
    assert_eq!(share["curve"].as_array().unwrap().len(), 7, "{share}");
    let used = share["used"].as_bool().unwrap();
    let theta = r["theta_conf"].as_f64().unwrap();
    if used {
        // Where the push default trusts its classifier, the check runs again on the trusted
        // rank and the cut is that check's (`diagnostics.share.trusted`); the first fit stays.
        let trusted = share.get("trusted");
        let cut = trusted.map_or(&share["share"], |t| &t["share"]);
        assert!(
            (theta - (1.0 - cut.as_f64().unwrap())).abs() < 1e-12,
            "{share}"
        );
        let says = if trusted.is_some() {
            "measured again on that rank, the split learnt best is the top"
        } else {
            "cut at the expert share"
        };
        assert!(stdout.contains(says), "{stdout}");
    } else {
        assert_eq!(theta, 0.5);
        assert!(
            stdout.contains("the top half: classifiers trained on splits"),
            "{stdout}"
        );
    }
    for key in [
        "expert_fraction",
        "estimated_accuracy",
        "separation",
        "leans_on",
    ] {
        assert!(
            r["diagnostics"].get(key).is_some(),
            "diagnostics lack {key}"
        );
    }
    assert!(
        stdout.contains("diagnostics (no labels): expert fraction"),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "(a two-class mixture of return and classifier: weak episodes that succeed as \
             often count with the experts)"
        ),
        "the expert fraction says what it is: {stdout}"
    );
    let turn = &r["turns"][0];
    assert_eq!(
        turn["n_selected"].as_u64().unwrap() + turn["left"].as_u64().unwrap(),
        turn["n_positive"].as_u64().unwrap() + turn["entered"].as_u64().unwrap(),
        "{turn}"
    );
    assert_eq!(r["baselines"]["top10"].as_array().unwrap().len(), 4);
    assert_eq!(r["baselines"]["top50"].as_array().unwrap().len(), 20);
    // Written atomically: the result and its per-step sidecar, nothing else; a second run refuses
    // to overwrite.
    let names: Vec<String> = common::listing(dir.path())
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    assert_eq!(names, ["R.json", "R.steps.safetensors"]);
    let again = common::sift(&[
        "filter",
        common::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--epochs",
        "1",
        "--max-turns",
        "1",
    ]);
    assert_eq!(again.status.code(), Some(1));
    // Without the share check, the top half and the one assumption it does not test.
    let half = common::sift_ok(&[
        "filter",
        common::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
        "--epochs",
        "1",
        "--max-turns",
        "1",
        "--no-estimate-share",
    ]);
    let stdout = String::from_utf8(half.stdout).unwrap();
    assert!(
        stdout.contains("the top half assumes about half the episodes are expert"),
        "the top half says what it assumes: {stdout}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(r["theta_conf"], 0.5);
    assert!(r["diagnostics"].get("share").is_none());
    assert_eq!(r["config"]["estimate_share"], false);
}

#[test]
fn tiling_the_sample_repeats_its_labels() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tiled.zarr");
    // 40 episodes of 750 steps: 70,000 transitions take 94 episodes (two rounds and 14 more).
    common::sift_ok(&[
        "bench",
        "tile",
        common::sample().to_str().unwrap(),
        "--transitions",
        "70000",
        "--out",
        out.to_str().unwrap(),
    ]);
    let source = formats::read_labels(&formats::labels_sidecar(&common::sample())).unwrap();
    let tiled = formats::read_labels(&dir.path().join("tiled.labels.csv")).unwrap();
    let ds = formats::read(&out, &ReadOptions::default()).unwrap();
    assert_eq!(ds.n_episodes(), 94);
    let rows = tiled.for_dataset(&ds).unwrap();
    let src_ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let src_rows = source.for_dataset(&src_ds).unwrap();
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.is_expert, src_rows[i % 40].is_expert, "episode {i}");
    }
}

#[test]
fn the_sift_recipe_selects_by_the_min_and_a_lone_statistic_needs_a_theta() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("R.json");
    let sample = common::sample();
    let run = common::sift_ok(&[
        "filter",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--recipe",
        "sift",
        "--epochs",
        "1",
        "--max-turns",
        "1",
    ]);
    let stdout = String::from_utf8(run.stdout).unwrap();
    assert!(stdout.contains("(min p(expert))"), "{stdout}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(r["statistic"], "min");
    assert_eq!(r["theta_conf"], 0.01);
    assert_eq!(r["config"]["statistic"], "min");
    assert_eq!(r["config"]["max_growth"], 2.0);
    assert_eq!(r["config"]["negatives"]["low_confidence_transition"], 1.0);
    for e in r["episodes"].as_array().unwrap() {
        let by_min = e["min"].as_f64().unwrap() >= 0.01;
        assert_eq!(e["selected"].as_bool().unwrap(), by_min, "{e}");
    }
    // A statistic without its own threshold would cut the mean at the default's 0.01 on the
    // min: refused.
    let refused = common::sift(&[
        "filter",
        sample.to_str().unwrap(),
        "--out",
        dir.path().join("S.json").to_str().unwrap(),
        "--statistic",
        "mean",
    ]);
    assert!(!refused.status.success());
    let stderr = String::from_utf8(refused.stderr).unwrap();
    assert!(
        stderr.contains("needs its own threshold") && stderr.contains("--theta"),
        "{stderr}"
    );
    assert!(!dir.path().join("S.json").exists());
}

#[test]
fn the_filter_suite_prints_one_row_per_labelled_dataset() {
    // bench/filter_suite.sh on a folder holding the sample (and its labels) and one dataset
    // without labels, which it must leave out; one seed, one turn, to keep it short.
    let dir = tempfile::tempdir().unwrap();
    let sample = common::sample();
    std::os::unix::fs::symlink(&sample, dir.path().join("sample.zarr")).unwrap();
    std::fs::copy(
        sample.with_file_name("sample.labels.csv"),
        dir.path().join("sample.labels.csv"),
    )
    .unwrap();
    std::os::unix::fs::symlink(&sample, dir.path().join("unlabelled.zarr")).unwrap();
    let keep = dir.path().join("runs");
    let (stdout, stderr) = bench_script(
        "filter_suite.sh",
        &[dir.path().as_os_str()],
        &[
            ("SEEDS", "0".as_ref()),
            ("KEEP", keep.as_os_str()),
            // The top half, without the share check: the suite's format is what is tested here.
            (
                "SIFT_FILTER_FLAGS",
                "--epochs 1 --max-turns 1 --no-estimate-share".as_ref(),
            ),
        ],
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "header, rule, one row: {stdout}");
    assert!(
        lines[0].starts_with("| dataset | episodes | accuracy mean / worst |"),
        "{stdout}"
    );
    let row: Vec<&str> = lines[2].split('|').map(str::trim).collect();
    assert_eq!(&row[1..3], ["sample", "40"], "{stdout}");
    // The baselines of the sample: top 10 % 0.625, top 50 % 0.825 (docs/RESULTS.md).
    assert_eq!(&row[6..8], ["0.625", "0.825"], "{stdout}");
    assert!(stderr.contains("sample seed 0: accuracy"), "{stderr}");
    // KEEP holds each run's result and report.
    for kept in ["sample.0.json", "sample.0.txt"] {
        assert!(dir.path().join("runs").join(kept).is_file(), "{kept}");
    }
}

#[test]
fn a_review_file_is_honoured_and_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("R.json");
    let review = dir.path().join("mine.review.csv");
    // A subset of the labels file is a review file: its other columns come along.
    let labels =
        std::fs::read_to_string(common::sample().with_file_name("sample.labels.csv")).unwrap();
    let mut lines = labels.lines();
    let mut text = format!("{}\n", lines.next().unwrap());
    let rows: Vec<&str> = lines.collect();
    let expert_col = text
        .trim()
        .split(',')
        .position(|c| c == "is_expert")
        .unwrap();
    let pick = |want: &str| {
        rows.iter()
            .copied()
            .find(|r| r.split(',').nth(expert_col) == Some(want))
            .unwrap()
    };
    let (expert_row, weak_row) = (pick("1"), pick("0"));
    text.push_str(&format!("{expert_row}\n{weak_row}\n"));
    std::fs::write(&review, &text).unwrap();
    let index = |row: &str| row.split(',').next().unwrap().parse::<usize>().unwrap();
    let run = common::sift_ok(&[
        "filter",
        common::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--review",
        review.to_str().unwrap(),
        "--epochs",
        "1",
        "--max-turns",
        "2",
    ]);
    let stdout = String::from_utf8(run.stdout).unwrap();
    assert!(stdout.contains(": 1 expert, 1 not expert"), "{stdout}");
    assert!(
        stdout.contains("  unreviewed "),
        "metrics on the unreviewed: {stdout}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(r["review"]["experts"], 1);
    assert_eq!(r["review"]["not_experts"], 1);
    assert!(
        r["review"]["file"]
            .as_str()
            .unwrap()
            .ends_with("mine.review.csv")
    );
    assert!(r["review"]["calibration"]["classifier_weight"].is_number());
    // The labels set the threshold too, and say how sure they are of it.
    let c = &r["review"]["calibration"];
    assert_eq!(c["theta"], r["theta_conf"], "{c}");
    assert!(c["theta_sd"].as_f64().is_some_and(|sd| sd > 0.0), "{c}");
    assert!(
        stdout.contains("review labels: theta ")
            && stdout.contains("on the fused rank with classifier weight 0.5"),
        "{stdout}"
    );
    // They start from the share check's cut where it measured one, else from the top half.
    match c.get("prior") {
        Some(prior) => {
            assert_eq!(prior["sd"], 0.1, "{c}");
            assert!(
                stdout.contains("% of the episodes expert) from the share check's "),
                "{stdout}"
            );
        }
        None => assert!(
            stdout.contains("% of the episodes expert) from the top half, "),
            "{stdout}"
        ),
    }
    let ep = |e: usize| &r["episodes"][e];
    assert_eq!(ep(index(expert_row))["reviewed"], true);
    assert_eq!(ep(index(expert_row))["selected"], true);
    assert_eq!(ep(index(weak_row))["reviewed"], true);
    assert_eq!(ep(index(weak_row))["selected"], false);
    let reviewed = r["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e.get("reviewed").is_some())
        .count();
    assert_eq!(reviewed, 2, "only reviewed episodes carry the flag");
    // The review file is read, never written.
    assert_eq!(std::fs::read_to_string(&review).unwrap(), text);
}

#[test]
fn bench_review_prints_one_json_object_per_round_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("rounds");
    let run = common::sift_ok(&[
        "bench",
        "review",
        common::sample().to_str().unwrap(),
        "--budget",
        "3",
        "--per-round",
        "2",
        "--order",
        "random",
        "--results",
        results.to_str().unwrap(),
        // The output's format is what is tested: a short schedule keeps the three runs cheap.
        "--epochs",
        "1",
        "--max-turns",
        "2",
    ]);
    let stdout = String::from_utf8(run.stdout).unwrap();
    let rounds: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    // 0 labels, 2, then the last 1 of the budget.
    let labels: Vec<u64> = rounds
        .iter()
        .map(|r| r["labels"].as_u64().unwrap())
        .collect();
    assert_eq!(labels, [0, 2, 3]);
    for (i, r) in rounds.iter().enumerate() {
        assert_eq!(r["round"], i as u64);
        for key in ["accuracy", "recall", "accuracy_unreviewed"] {
            let v = r[key].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{key} {v}");
        }
        assert!(r["precision"].is_number() || r["precision"].is_null());
        assert_eq!(r.as_object().unwrap().len(), 6, "{r}");
    }
    // Labels known: the first round's accuracy on all episodes is the plain run's.
    assert_eq!(rounds[0]["accuracy"], rounds[0]["accuracy_unreviewed"]);
    // `--results`: each round's result, reviewed as the round's line says, with its per-step
    // sidecar and its review file beside it.
    for (i, r) in rounds.iter().enumerate() {
        let path = results.join(format!("round-{i}.json"));
        let text = std::fs::read_to_string(&path).unwrap();
        let result: serde_json::Value = serde_json::from_str(&text).unwrap();
        let reviewed = result["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["reviewed"] == true)
            .count();
        assert_eq!(
            reviewed as u64,
            r["labels"].as_u64().unwrap(),
            "{}",
            path.display()
        );
        assert!(
            results
                .join(format!("round-{i}.steps.safetensors"))
                .is_file()
        );
    }
    // The labels of the last round, as a review file the app opens.
    let last = rounds.len() - 1;
    let review = std::fs::read_to_string(results.join(format!("round-{last}.review.csv"))).unwrap();
    assert!(review.starts_with("episode,is_expert\n"), "{review}");
    assert_eq!(
        review.lines().count() as u64,
        1 + rounds[last]["labels"].as_u64().unwrap()
    );
    let files = std::fs::read_dir(&results).unwrap().count();
    assert_eq!(
        files,
        3 * rounds.len(),
        "one result, its sidecar and its labels a round"
    );
}

#[test]
fn the_review_curves_print_one_row_per_dataset_order_and_label_count() {
    // bench/review_curves.sh on a folder holding the sample and its labels: two seeds side by
    // side (JOBS=2), the queue only, two labels in two rounds.
    let dir = tempfile::tempdir().unwrap();
    let sample = common::sample();
    std::os::unix::fs::symlink(&sample, dir.path().join("sample.zarr")).unwrap();
    std::fs::copy(
        sample.with_file_name("sample.labels.csv"),
        dir.path().join("sample.labels.csv"),
    )
    .unwrap();
    let (stdout, _) = bench_script(
        "review_curves.sh",
        &[dir.path().as_os_str()],
        &[
            ("SEEDS", "0 1".as_ref()),
            ("JOBS", "2".as_ref()),
            ("ORDERS", "queue".as_ref()),
            ("BUDGET", "2".as_ref()),
            ("PER_ROUND", "1".as_ref()),
            ("SIFT_REVIEW_FLAGS", "--epochs 1 --max-turns 2".as_ref()),
        ],
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(
        lines.len(),
        5,
        "header, rule, rows for 0, 1, 2 labels: {stdout}"
    );
    for (line, labels) in lines[2..].iter().zip(["0", "1", "2"]) {
        let row: Vec<&str> = line.split('|').map(str::trim).collect();
        assert_eq!(&row[1..4], ["sample", "queue", labels], "{stdout}");
    }
    // Without labels the unreviewed accuracy is the accuracy.
    let row: Vec<&str> = lines[2].split('|').map(str::trim).collect();
    assert_eq!(row[4], row[5], "{stdout}");
}

#[test]
fn the_nested_check_prints_one_row_per_result_scored_on_the_whole_set() {
    // bench/nested_check.sh on the sample with its shipped result (12 of 40 selected, every
    // one expert): the run's columns are that selection's score on all 40 episodes, whatever
    // the subset's check finds; a cheap schedule for the subset's filter.
    let sample = common::sample();
    let result = sample.with_file_name("sample.result.json");
    let tmp = tempfile::tempdir().unwrap();
    let (stdout, _) = bench_script(
        "nested_check.sh",
        &[sample.as_os_str(), result.as_os_str()],
        &[
            ("SIFT_FILTER_FLAGS", "--epochs 1 --max-turns 2".as_ref()),
            ("TMPDIR", tmp.path().as_os_str()),
        ],
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "header, rule, one row: {stdout}");
    let row: Vec<&str> = lines[2].split('|').map(str::trim).collect();
    assert_eq!(row[1], "sample.result.json (seed 0)", "{stdout}");
    assert_eq!(row[2], "12, 0.825 / 1.000", "{stdout}");
    assert_eq!(row[3], "expert 12", "{stdout}");
    // The nested selection lies inside the run's: never more episodes, never a non-expert.
    let nested: usize = row[5].split(',').next().unwrap().parse().unwrap();
    assert!((1..=12).contains(&nested), "{stdout}");
    assert!(row[5].ends_with("/ 1.000"), "{stdout}");
    // Its work folder is removed.
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "{stdout}"
    );
}

/// Runs `bench/NAME` with bash on `args`, with the tests' `sift` as `SIFT` and `env` beside it;
/// asserts that it succeeded and returns its stdout and stderr.
fn bench_script(
    name: &str,
    args: &[&std::ffi::OsStr],
    env: &[(&str, &std::ffi::OsStr)],
) -> (String, String) {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench")
        .join(name);
    let run = std::process::Command::new("bash")
        .arg(&script)
        .args(args)
        .env("SIFT", env!("CARGO_BIN_EXE_sift"))
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let stdout = String::from_utf8(run.stdout).unwrap();
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert!(run.status.success(), "bench/{name}: {stdout}\n{stderr}");
    (stdout, stderr)
}
