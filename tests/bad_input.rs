//! Bad input: each case gives a one-line error naming the file and what is wrong, exit code 1,
//! no panic, and nothing written.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use sift::dataset::{Dataset, Layout, RowSource};
use sift::formats::{self, Overwrite, ReadOptions, WriteOptions};

/// Runs `sift inspect` and `sift convert` on `bad` and checks the failure and that the directory
/// holding it is unchanged; returns the error line.
fn fails(bad: &Path, needles: &[&str]) -> String {
    let dir = bad.parent().unwrap();
    let before = common::listing(dir);
    let out = common::sift(&["inspect", bad.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "inspect should fail on {}",
        bad.display()
    );
    let stderr = String::from_utf8(out.stderr).unwrap();
    let line = stderr.trim().to_string();
    assert_eq!(line.lines().count(), 1, "one line, got: {stderr}");
    assert!(!line.contains("panicked"), "{line}");
    assert!(
        line.contains(&bad.display().to_string()),
        "names the file: {line}"
    );
    for needle in needles {
        assert!(line.contains(needle), "'{needle}' missing from: {line}");
    }
    // A write from the bad input fails the same way and leaves nothing behind.
    let target = dir.join("converted.zarr");
    let out = common::sift(&[
        "convert",
        bad.to_str().unwrap(),
        "--out",
        target.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(
        common::listing(dir),
        before,
        "nothing written beside {}",
        bad.display()
    );
    line
}

fn workdir() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.zarr");
    (dir, bad)
}

#[test]
fn missing_path() {
    let (_dir, bad) = workdir();
    fails(&bad, &["no such file or directory"]);
}

#[test]
fn not_a_dataset() {
    let (_dir, bad) = workdir();
    std::fs::create_dir(&bad).unwrap();
    fails(&bad, &["neither data.mdb"]);
    let (_dir, text) = workdir();
    std::fs::write(&text, "hello").unwrap();
    fails(&text, &["HDF5 nor the MCAP signature"]);
    let (_dir, garbage) = workdir();
    std::fs::create_dir(&garbage).unwrap();
    std::fs::write(garbage.join("data.mdb"), vec![7u8; 20000]).unwrap();
    fails(&garbage, &["not an LMDB data file"]);
}

#[test]
fn truncated_data_mdb() {
    let (_dir, bad) = workdir();
    std::fs::create_dir(&bad).unwrap();
    let data = std::fs::read(common::sample().join("data.mdb")).unwrap();
    std::fs::write(bad.join("data.mdb"), &data[..data.len() / 2]).unwrap();
    fails(&bad, &["truncated"]);
}

#[test]
fn corrupt_chunks() {
    let (_dir, bad) = workdir();
    common::copy_lmdb_with(&common::sample(), &bad, |key, mut v| {
        if key == "observations/0.0" {
            v.truncate(v.len() / 2);
        }
        Some(v)
    });
    fails(&bad, &["observations", "chunk 0"]);

    let (_dir, bad) = workdir();
    common::copy_lmdb_with(&common::sample(), &bad, |key, mut v| {
        if key == "actions/1.0" {
            for b in v.iter_mut().take(16) {
                *b = 0xff;
            }
        }
        Some(v)
    });
    fails(&bad, &["actions", "chunk 1"]);

    let (_dir, bad) = workdir();
    common::copy_lmdb_with(&common::sample(), &bad, |key, v| {
        (key != "observations/1.0").then_some(v)
    });
    fails(&bad, &["observations", "chunk 1 is missing"]);
}

#[test]
fn unknown_compressor() {
    let (_dir, bad) = workdir();
    common::edit_zarray(&common::sample(), &bad, "observations", |j| {
        j["compressor"]["id"] = "snappy-x".into();
    });
    fails(&bad, &["observations", "snappy-x"]);
}

#[test]
fn wrong_dtype_and_shape() {
    let (_dir, bad) = workdir();
    common::edit_zarray(&common::sample(), &bad, "actions", |j| {
        j["dtype"] = "<f8".into();
    });
    fails(&bad, &["actions", "<f8"]);

    let (_dir, bad) = workdir();
    common::edit_zarray(&common::sample(), &bad, "actions", |j| {
        j["shape"][1] = 8.into();
        j["chunks"][1] = 8.into();
    });
    fails(&bad, &["actions", "shape [30000, 8]"]);

    let (_dir, bad) = workdir();
    common::copy_lmdb_with(&common::sample(), &bad, |key, v| {
        (!key.starts_with("rewards")).then_some(v)
    });
    fails(&bad, &["missing array 'rewards'"]);
}

#[test]
fn unknown_obs_dim() {
    let (_dir, bad) = workdir();
    common::edit_zarray(&common::sample(), &bad, "observations", |j| {
        j["shape"][1] = 100.into();
        j["chunks"][1] = 100.into();
    });
    fails(&bad, &["observation dimension 100"]);
}

#[test]
fn empty_dataset() {
    let (_dir, bad) = workdir();
    common::copy_lmdb_with(&common::sample(), &bad, |key, v| {
        if key.ends_with(".zarray") {
            let mut j: serde_json::Value = serde_json::from_slice(&v).unwrap();
            j["shape"][0] = 0.into();
            Some(serde_json::to_vec(&j).unwrap())
        } else {
            Some(v)
        }
    });
    fails(&bad, &["empty dataset"]);
}

/// The sample with one defect injected into what a writer sees.
struct Defect<'a> {
    ds: &'a Dataset,
    kind: &'static str,
}

impl RowSource for Defect<'_> {
    fn layout(&self) -> &Layout {
        self.ds.layout()
    }
    fn n_rows(&self) -> usize {
        self.ds.n_transitions()
    }
    fn episode_ends(&self) -> Vec<i64> {
        let mut ends = self.ds.episode_ends();
        if self.kind == "ends" {
            ends.swap(3, 4);
        }
        ends
    }
    fn fill_obs(&self, start: usize, out: &mut [f32]) {
        self.ds.fill_obs(start, out);
        if self.kind == "nan" && start == 0 {
            out[1234 * self.ds.obs_dim() + 70] = f32::NAN;
        }
    }
    fn fill_actions(&self, start: usize, out: &mut [f32]) {
        self.ds.fill_actions(start, out);
    }
    fn fill_rewards(&self, start: usize, out: &mut [f32]) {
        self.ds.fill_rewards(start, out);
    }
    fn fill_timeouts(&self, start: usize, out: &mut [bool]) {
        self.ds.fill_timeouts(start, out);
        if self.kind == "timeouts" && start == 0 {
            out[100] = true;
        }
    }
}

fn write_defect(kind: &'static str) -> (tempfile::TempDir, PathBuf) {
    let (dir, bad) = workdir();
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    let src = Defect { ds: &ds, kind };
    formats::write_v1(
        &src,
        &bad,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &|_, _| Ok(()),
    )
    .unwrap();
    (dir, bad)
}

#[test]
fn episode_ends_not_increasing() {
    let (_dir, bad) = write_defect("ends");
    fails(&bad, &["episode_ends", "not increasing"]);
}

#[test]
fn episode_ends_not_matching_timeouts() {
    let (_dir, bad) = write_defect("timeouts");
    fails(
        &bad,
        &["episode_ends", "does not match timeouts", "timeouts[100]"],
    );
}

#[test]
fn nan_in_observations_names_the_row_and_field() {
    let (_dir, bad) = write_defect("nan");
    fails(&bad, &["NaN", "row 1234", "column 70", "joint_position"]);
    // --allow-nan reads it anyway, and validate then names the failed check.
    let out = common::sift(&["inspect", bad.to_str().unwrap(), "--allow-nan", "--json"]);
    assert!(out.status.success());
    let out = common::sift(&["validate", bad.to_str().unwrap(), "--allow-nan"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr).unwrap().contains("finite"));
}

#[test]
fn labels_that_do_not_match() {
    let dir = tempfile::tempdir().unwrap();
    let labels = dir.path().join("l.csv");
    let text = std::fs::read_to_string(formats::labels_sidecar(&common::sample())).unwrap();
    let short: Vec<&str> = text.lines().take(40).collect();
    std::fs::write(&labels, short.join("\n")).unwrap();
    let out = common::sift(&[
        "inspect",
        common::sample().to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("l.csv") && err.contains("39 labelled episodes"),
        "{err}"
    );
}

#[test]
fn bit_rot_that_decodes_is_caught_by_validate() {
    // A reward silently changed: the file decodes, the reward self-check sees it.
    let (_dir, bad) = workdir();
    let ds = formats::read(&common::sample(), &ReadOptions::default()).unwrap();
    struct Rot<'a>(&'a Dataset);
    impl RowSource for Rot<'_> {
        fn layout(&self) -> &Layout {
            self.0.layout()
        }
        fn n_rows(&self) -> usize {
            self.0.n_transitions()
        }
        fn episode_ends(&self) -> Vec<i64> {
            self.0.episode_ends()
        }
        fn fill_obs(&self, s: usize, o: &mut [f32]) {
            self.0.fill_obs(s, o);
        }
        fn fill_actions(&self, s: usize, o: &mut [f32]) {
            self.0.fill_actions(s, o);
        }
        fn fill_rewards(&self, s: usize, o: &mut [f32]) {
            self.0.fill_rewards(s, o);
            if s == 0 {
                o[500] += 0.25;
            }
        }
        fn fill_timeouts(&self, s: usize, o: &mut [bool]) {
            self.0.fill_timeouts(s, o);
        }
    }
    formats::write_v1(
        &Rot(&ds),
        &bad,
        &WriteOptions::default(),
        Overwrite::Refuse,
        &|_, _| Ok(()),
    )
    .unwrap();
    let out = common::sift(&["validate", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("FAIL reward"), "{stdout}");
    assert!(stdout.contains("first at row 500"), "{stdout}");
}

#[test]
fn a_filter_setting_that_does_not_fit_is_named_with_the_flag_that_helps() {
    // The library names the setting in its own words; the command line adds the flag.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.json");
    let sample = common::sample();
    let run = common::sift(&[
        "filter",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        // The default recipe's threshold is on the min: the mean needs its own.
        "--statistic",
        "mean",
    ]);
    assert_eq!(run.status.code(), Some(1));
    let stderr = String::from_utf8(run.stderr).unwrap();
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("filter setting 'statistic'") && stderr.contains("needs its own threshold"),
        "{stderr}"
    );
    assert!(
        stderr.contains("(pass --theta X or --adaptive)"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn bad_review_files_name_the_file_and_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("R.json");
    for (name, text, needles) in [
        (
            "dup",
            "episode,is_expert\n3,1\n3,0\n",
            &["line 3", "reviewed twice"][..],
        ),
        (
            "value",
            "episode,is_expert,note\n3,yes,hm\n",
            &["line 2", "0 or 1"][..],
        ),
        (
            "unknown",
            "episode,is_expert\n1,1\n40,0\n",
            &["line 3", "episode 40"][..],
        ),
        (
            "header",
            "ep,is_expert\n1,1\n",
            &["line 1", "'episode'"][..],
        ),
    ] {
        let review = dir.path().join(format!("{name}.review.csv"));
        std::fs::write(&review, text).unwrap();
        let run = common::sift(&[
            "filter",
            common::sample().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--review",
            review.to_str().unwrap(),
        ]);
        assert!(!run.status.success(), "{name}");
        let stderr = String::from_utf8(run.stderr).unwrap();
        assert!(stderr.contains(&format!("{name}.review.csv")), "{stderr}");
        for n in needles {
            assert!(stderr.contains(n), "{name}: no '{n}' in {stderr}");
        }
        assert!(!out.exists(), "{name}: nothing written");
    }
    // A review file that does not exist is an error too (a typo must not run unreviewed).
    let run = common::sift(&[
        "filter",
        common::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--review",
        dir.path().join("typo.csv").to_str().unwrap(),
    ]);
    assert!(!run.status.success());
    assert!(String::from_utf8(run.stderr).unwrap().contains("typo.csv"));
}
