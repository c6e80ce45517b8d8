//! The MCAP writer: one file with zstd chunks that Foxglove shows as a 3D scene and that Sift
//! reads back as a dataset.
//!
//! Topics (all `protobuf`, one message per transition unless said otherwise; log time =
//! row x 20 ms, so episodes follow each other on one timeline):
//! - `/sift/transitions`, schema `sift.Transition` ([`TRANSITION_SCHEMA`]): the whole transition
//!   (episode, step, observation, action, reward, timeout). Its channel metadata holds the
//!   layout (`task`, `layout`, `obs_dim`) and, for augmented data, the provenance as JSON.
//! - `/tf`, `foxglove.FrameTransforms`: `world -> cube` (the cube's pose) and
//!   `world -> fingertip_{0,1,2}`.
//! - `/scene`, `foxglove.SceneUpdate`: the arena and the cube box (attached to frame `cube`)
//!   once, and the goal at the start of every episode.

use std::collections::BTreeMap;
use std::path::Path;

use foxglove::Encode;
use foxglove::schemas::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, Pose, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};

use crate::dataset::{ACTION_DIM, FieldName, RowSource, Task};
use crate::error::{Result, SiftError};
use crate::formats::{Overwrite, ProgressFn, atomic};
use crate::trifinger::keypoints::pose_from_keypoints;
use crate::trifinger::{ARENA_RADIUS_M, CUBE_HALF_SIDE_M, STEP_DT_S};

pub use crate::formats::mcap_schema::{
    PROVENANCE_KEY, SCENE_TOPIC, TF_TOPIC, TRANSITION_SCHEMA, TRANSITIONS_TOPIC, Transition,
    transition_descriptor,
};

fn mcap_err(target: &Path, e: impl std::fmt::Display) -> SiftError {
    SiftError::Write {
        path: target.to_path_buf(),
        message: format!("MCAP: {e}"),
    }
}

fn v3(v: &[f32]) -> Vector3 {
    Vector3 {
        x: f64::from(v[0]),
        y: f64::from(v[1]),
        z: f64::from(v[2]),
    }
}

/// No rotation.
const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// A stored (x, y, z, w) quaternion.
fn quat(q: &[f32]) -> Quaternion {
    Quaternion {
        x: f64::from(q[0]),
        y: f64::from(q[1]),
        z: f64::from(q[2]),
        w: f64::from(q[3]),
    }
}

/// A vector with three equal components (a cube's or sphere's size).
fn cube3(side: f64) -> Vector3 {
    Vector3 {
        x: side,
        y: side,
        z: side,
    }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// Rows per block pulled from the source.
const BLOCK_ROWS: usize = 8192;

/// Streams a row source into an MCAP file, atomically.
pub fn write_mcap(
    source: &dyn RowSource,
    target: &Path,
    overwrite: Overwrite,
    progress: ProgressFn<'_>,
) -> Result<()> {
    let layout = source.layout().clone();
    let n = source.n_rows();
    let d = layout.obs_dim();
    let ends = crate::formats::nonempty_ends(source, target)?;
    let position = layout.range(FieldName::ObjectPosition);
    let orientation = layout.range(FieldName::ObjectOrientation);
    let tips = layout.range(FieldName::FingertipPosition);
    let goal = layout.range(FieldName::DesiredGoal);
    let step_ns = (f64::from(STEP_DT_S) * 1e9).round() as u64;
    let blocks = n.div_ceil(BLOCK_ROWS);
    atomic::write_file(target, overwrite, |file| {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .chunk_size(Some(16 << 20))
            .compression_threads(rayon::current_num_threads() as u32)
            .library(format!("sift {}", env!("CARGO_PKG_VERSION")))
            .profile("");
        let mut w = options
            .create(std::io::BufWriter::with_capacity(1 << 20, &mut *file))
            .map_err(|e| mcap_err(target, e))?;
        let transition_schema = w
            .add_schema(TRANSITION_SCHEMA, "protobuf", &transition_descriptor())
            .map_err(|e| mcap_err(target, e))?;
        let mut meta = BTreeMap::from([
            ("task".to_string(), layout.task.name().to_string()),
            ("layout".to_string(), layout.kind.name().to_string()),
            ("obs_dim".to_string(), d.to_string()),
        ]);
        if let Some(p) = source.provenance() {
            let attr = crate::formats::provenance_json(&p);
            meta.insert(PROVENANCE_KEY.into(), attr.to_string());
        }
        let transitions = w
            .add_channel(transition_schema, TRANSITIONS_TOPIC, "protobuf", &meta)
            .map_err(|e| mcap_err(target, e))?;
        let add_foxglove = |w: &mut mcap::Writer<_>,
                            topic: &str,
                            schema: Option<foxglove::Schema>| {
            let schema = schema.ok_or_else(|| mcap_err(target, "a Foxglove schema is missing"))?;
            let id = w
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .map_err(|e| mcap_err(target, e))?;
            w.add_channel(id, topic, "protobuf", &BTreeMap::new())
                .map_err(|e| mcap_err(target, e))
        };
        let tf = add_foxglove(&mut w, TF_TOPIC, <FrameTransforms as Encode>::get_schema())?;
        let scene = add_foxglove(&mut w, SCENE_TOPIC, <SceneUpdate as Encode>::get_schema())?;

        // Reused messages and buffers: nothing is allocated per row.
        let mut transition = Transition {
            observation: Vec::with_capacity(d),
            action: Vec::with_capacity(ACTION_DIM),
            ..Transition::default()
        };
        let frames = ["cube", "fingertip_0", "fingertip_1", "fingertip_2"];
        let mut transforms = FrameTransforms {
            transforms: frames
                .iter()
                .map(|f| FrameTransform {
                    parent_frame_id: "world".into(),
                    child_frame_id: (*f).into(),
                    ..FrameTransform::default()
                })
                .collect(),
        };
        let mut buf: Vec<u8> = Vec::with_capacity(4 * d + 256);
        let mut obs = vec![0f32; BLOCK_ROWS * d];
        let mut act = vec![0f32; BLOCK_ROWS * ACTION_DIM];
        let mut rew = vec![0f32; BLOCK_ROWS];
        let mut tmo = vec![false; BLOCK_ROWS];
        let mut sequence = 0u32;
        let mut write = |w: &mut mcap::Writer<_>, channel_id: u16, time_ns: u64, data: &[u8]| {
            sequence = sequence.wrapping_add(1);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                data,
            )
            .map_err(|e| mcap_err(target, e))
        };
        // The arena and the cube box, once; the box rides on frame `cube`.
        let arena = SceneUpdate {
            entities: vec![
                SceneEntity {
                    frame_id: "world".into(),
                    id: "arena".into(),
                    cylinders: vec![CylinderPrimitive {
                        pose: Some(Pose {
                            position: Some(Vector3 {
                                x: 0.0,
                                y: 0.0,
                                z: -0.005,
                            }),
                            orientation: Some(IDENTITY),
                        }),
                        size: Some(Vector3 {
                            x: 2.0 * f64::from(ARENA_RADIUS_M),
                            y: 2.0 * f64::from(ARENA_RADIUS_M),
                            z: 0.01,
                        }),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color: Some(colour(0.25, 0.27, 0.32, 1.0)),
                    }],
                    ..SceneEntity::default()
                },
                SceneEntity {
                    frame_id: "cube".into(),
                    id: "cube".into(),
                    frame_locked: true,
                    cubes: vec![CubePrimitive {
                        pose: Some(Pose {
                            position: Some(cube3(0.0)),
                            orientation: Some(IDENTITY),
                        }),
                        size: Some(cube3(2.0 * f64::from(CUBE_HALF_SIDE_M))),
                        color: Some(colour(0.9, 0.9, 0.9, 1.0)),
                    }],
                    ..SceneEntity::default()
                },
            ],
            ..SceneUpdate::default()
        };
        buf.clear();
        prost::Message::encode(&arena, &mut buf).map_err(|e| mcap_err(target, e))?;
        write(&mut w, scene, 0, &buf)?;

        let mut episode = 0usize;
        let mut step = 0u32;
        for b in 0..blocks {
            let start = b * BLOCK_ROWS;
            let rows = BLOCK_ROWS.min(n - start);
            source.fill_obs(start, &mut obs[..rows * d]);
            source.fill_actions(start, &mut act[..rows * ACTION_DIM]);
            source.fill_rewards(start, &mut rew[..rows]);
            source.fill_timeouts(start, &mut tmo[..rows]);
            for r in 0..rows {
                let row = start + r;
                let time_ns = row as u64 * step_ns;
                let o = &obs[r * d..(r + 1) * d];
                if step == 0 {
                    // The goal of this episode: a sphere (push) or a ghost cube (lift).
                    let g = &o[goal.clone()];
                    let mut entity = SceneEntity {
                        frame_id: "world".into(),
                        id: "goal".into(),
                        timestamp: Some(timestamp(time_ns)),
                        ..SceneEntity::default()
                    };
                    let gold = colour(1.0, 0.8, 0.2, 0.5);
                    match layout.task {
                        Task::Push | Task::Generic => entity.spheres.push(SpherePrimitive {
                            pose: Some(Pose {
                                position: Some(v3(g)),
                                orientation: Some(IDENTITY),
                            }),
                            size: Some(cube3(0.04)),
                            color: Some(gold),
                        }),
                        Task::Lift => {
                            let (p, q) = pose_from_keypoints(g);
                            let side = 2.0 * f64::from(CUBE_HALF_SIDE_M);
                            entity.cubes.push(CubePrimitive {
                                pose: Some(Pose {
                                    position: Some(v3(&p)),
                                    orientation: Some(quat(&q)),
                                }),
                                size: Some(cube3(side)),
                                color: Some(gold),
                            });
                        }
                    }
                    let update = SceneUpdate {
                        entities: vec![entity],
                        ..SceneUpdate::default()
                    };
                    buf.clear();
                    prost::Message::encode(&update, &mut buf).map_err(|e| mcap_err(target, e))?;
                    write(&mut w, scene, time_ns, &buf)?;
                }
                transition.episode = episode as u32;
                transition.step = step;
                transition.observation.clear();
                transition.observation.extend_from_slice(o);
                transition.action.clear();
                transition
                    .action
                    .extend_from_slice(&act[r * ACTION_DIM..(r + 1) * ACTION_DIM]);
                transition.reward = rew[r];
                transition.timeout = tmo[r];
                buf.clear();
                prost::Message::encode(&transition, &mut buf).map_err(|e| mcap_err(target, e))?;
                write(&mut w, transitions, time_ns, &buf)?;
                let q = &o[orientation.clone()];
                for (k, t) in transforms.transforms.iter_mut().enumerate() {
                    t.timestamp = Some(timestamp(time_ns));
                    if k == 0 {
                        t.translation = Some(v3(&o[position.clone()]));
                        t.rotation = Some(quat(q));
                    } else {
                        let tip = tips.start + 3 * (k - 1);
                        t.translation = Some(v3(&o[tip..tip + 3]));
                        t.rotation = Some(IDENTITY);
                    }
                }
                buf.clear();
                prost::Message::encode(&transforms, &mut buf).map_err(|e| mcap_err(target, e))?;
                write(&mut w, tf, time_ns, &buf)?;
                if ends.get(episode).is_some_and(|&e| e as usize == row) {
                    episode += 1;
                    step = 0;
                } else {
                    step += 1;
                }
            }
            progress(b + 1, blocks + 1)?;
        }
        w.finish().map_err(|e| mcap_err(target, e))?;
        let writer = w.into_inner();
        writer
            .into_inner()
            .map_err(|e| SiftError::io(target, "writing", e.into_error()))?;
        progress(blocks + 1, blocks + 1)
    })
}
