//! `sift rerun --save`: an episode of the sample (with its rotated copies and p(expert)) to an
//! `.rrd`, decoded again with Rerun's own decoder.
#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

/// Rows per (entity, timeline) of the data chunks of an `.rrd` file.
fn rows_per_entity(path: &Path) -> BTreeMap<(String, String), usize> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut rows = BTreeMap::new();
    for msg in re_log_encoding::DecoderApp::decode_lazy(file) {
        if let re_log_types::LogMsg::ArrowMsg(_, arrow) = msg.unwrap() {
            let chunk = re_chunk::Chunk::from_arrow_msg(&arrow).unwrap();
            let entity = chunk.entity_path().to_string();
            if chunk.timelines().is_empty() {
                *rows
                    .entry((entity.clone(), "static".to_string()))
                    .or_default() += chunk.num_rows();
            }
            for timeline in chunk.timelines().keys() {
                *rows
                    .entry((entity.clone(), timeline.as_str().to_string()))
                    .or_default() += chunk.num_rows();
            }
        }
    }
    rows
}

#[test]
fn an_episode_and_its_copies_round_trip_through_an_rrd() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("ep3.rrd");
    let result = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.result.json");
    let o = common::sift(&[
        "rerun",
        common::sample().to_str().unwrap(),
        "--episodes",
        "3,7",
        "--rotations",
        "--result",
        result.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = rows_per_entity(&rrd);
    let entities: std::collections::BTreeSet<&str> = rows
        .keys()
        .map(|(e, _)| e.as_str())
        .filter(|e| *e != "/__properties") // the SDK's own recording properties
        .collect();
    // 2 episodes x 3 copies x 6 entities + reward + p_expert per episode + the arena.
    assert_eq!(entities.len(), 2 * 3 * 6 + 2 * 2 + 1, "{entities:?}");
    for copy in ["raw", "minus_120", "minus_240"] {
        for timeline in ["step", "time"] {
            let key = (format!("/episodes/3/{copy}/cube"), timeline.to_string());
            assert_eq!(rows.get(&key), Some(&750), "{key:?} in {rows:?}");
        }
        let goal = (format!("/episodes/7/{copy}/goal"), "step".to_string());
        assert_eq!(rows.get(&goal), Some(&1));
        let trails = (format!("/episodes/7/{copy}/trails"), "step".to_string());
        assert_eq!(rows.get(&trails), Some(&76), "every 10 steps and the last");
    }
    assert_eq!(
        rows.get(&("/episodes/3/p_expert".into(), "time".into())),
        Some(&750)
    );
    assert_eq!(
        rows.get(&("/episodes/7/reward".into(), "step".into())),
        Some(&750)
    );
    assert_eq!(
        rows.get(&("/world/arena".into(), "static".into())),
        Some(&1)
    );
    // Nothing but the file in the directory (written through a temporary and renamed).
    assert_eq!(common::listing(dir.path()).len(), 1);
}

#[test]
fn a_bad_episode_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("x.rrd");
    let o = common::sift(&[
        "rerun",
        common::sample().to_str().unwrap(),
        "--episodes",
        "99",
        "--save",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("episode 99"));
    assert!(common::listing(dir.path()).is_empty());
}
