//! Episodes out to the Rerun viewer (`.rrd` or a spawned viewer), with the Rerun SDK.
//!
//! Entity paths (documented in `docs/RERUN_MCAP.md`):
//! - `world/arena` (static): the floor circle and the top of the wall.
//! - `episodes/<e>/<copy>/cube`: the cube as a box from its pose, each step.
//! - `episodes/<e>/<copy>/keypoints`: its 8 keypoints, each step.
//! - `episodes/<e>/<copy>/goal`: the goal point (push) or goal box and keypoints (lift).
//! - `episodes/<e>/<copy>/fingertips`: the three fingertips, each step.
//! - `episodes/<e>/<copy>/fingers`: the three fingers' links from forward kinematics, each step.
//! - `episodes/<e>/<copy>/trails`: the cube's and fingertips' paths so far, each step.
//! - `episodes/<e>/reward`, `episodes/<e>/p_expert`: scalars, each step.
//!
//! `<e>` is the episode's index in the file; `<copy>` is `raw`, `minus_120` or `minus_240`.
//! Two timelines: `step` (sequence) and `time` (20 ms a step).

use std::path::Path;

use crate::dataset::{Dataset, FieldName, Task};
use crate::error::{Result, SiftError};
use crate::formats::{Overwrite, atomic};
use crate::symmetry::{Rotation, Symmetry};
use crate::trifinger::keypoints::pose_from_keypoints;
use crate::trifinger::kinematics::{FingerChain, world_from_finger};
use crate::trifinger::{ARENA_RADIUS_M, CUBE_HALF_SIDE_M, STEP_DT_S};

/// The application id of Sift's recordings.
pub const APPLICATION_ID: &str = "sift";

/// What to log.
#[derive(Debug, Clone, PartialEq)]
pub struct RerunRequest {
    /// Dataset episodes to log.
    pub episodes: Vec<usize>,
    /// Also log the -120 and -240 degree copies.
    pub rotations: bool,
}

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum RerunSink {
    /// An `.rrd` file, written atomically.
    Save(std::path::PathBuf, Overwrite),
    /// A viewer spawned from `rerun` on PATH.
    Spawn,
}

fn rr_err(e: impl std::fmt::Display) -> SiftError {
    SiftError::InvalidArgument(format!("rerun: {e}"))
}

/// The copy's entity name.
pub fn copy_name(rotation: Rotation) -> &'static str {
    match rotation.k() {
        0 => "raw",
        1 => "minus_120",
        _ => "minus_240",
    }
}

fn colour(rotation: Rotation) -> rerun::Color {
    match rotation.k() {
        0 => rerun::Color::from_rgb(230, 230, 230),
        1 => rerun::Color::from_rgb(240, 120, 200),
        _ => rerun::Color::from_rgb(90, 220, 230),
    }
}

fn p3(s: &[f32]) -> [f32; 3] {
    [s[0], s[1], s[2]]
}

fn circle(radius_m: f32, z_m: f32, n: usize) -> Vec<[f32; 3]> {
    (0..=n)
        .map(|i| {
            let a = i as f32 / n as f32 * std::f32::consts::TAU;
            [radius_m * a.cos(), radius_m * a.sin(), z_m]
        })
        .collect()
}

/// Logs the requested episodes of `ds` (with per-step p(expert) when given) to `sink`.
pub fn log_episodes(
    ds: &Dataset,
    request: &RerunRequest,
    step_probabilities: Option<&[f32]>,
    sink: &RerunSink,
) -> Result<()> {
    if !ds.layout().is_trifinger() {
        return Err(SiftError::InvalidArgument(
            "the Rerun view is the TriFinger arena: data of other robots has no 3D scene".into(),
        ));
    }
    if let Some(&bad) = request.episodes.iter().find(|&&e| e >= ds.n_episodes()) {
        return Err(SiftError::InvalidArgument(format!(
            "episode {bad} is past the dataset's {} episodes",
            ds.n_episodes()
        )));
    }
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID);
    match sink {
        RerunSink::Spawn => {
            let rec = builder.spawn().map_err(|e| {
                rr_err(format!(
                    "could not spawn the viewer ({e}); install it with `pip install rerun-sdk==0.36.3` or save an .rrd instead"
                ))
            })?;
            log_into(&rec, ds, request, step_probabilities)?;
            rec.flush_blocking().map_err(rr_err)?;
            Ok(())
        }
        RerunSink::Save(target, overwrite) => atomic::write_path(target, *overwrite, |tmp| {
            let rec = builder.save(tmp).map_err(rr_err)?;
            log_into(&rec, ds, request, step_probabilities)?;
            rec.flush_blocking().map_err(rr_err)?;
            drop(rec);
            Ok(())
        }),
    }
}

fn log_into(
    rec: &rerun::RecordingStream,
    ds: &Dataset,
    request: &RerunRequest,
    step_probabilities: Option<&[f32]>,
) -> Result<()> {
    let layout = ds.layout();
    let symmetry = Symmetry::new(layout);
    let position = layout.range(FieldName::ObjectPosition);
    let orientation = layout.range(FieldName::ObjectOrientation);
    let keypoints = layout.range(FieldName::ObjectKeypoints);
    let goal = layout.range(FieldName::DesiredGoal);
    let joints = layout.range(FieldName::JointPosition);
    let tips = layout.range(FieldName::FingertipPosition);
    let wall = rerun::Color::from_rgb(110, 116, 128);
    rec.log_static(
        "world/arena",
        &rerun::LineStrips3D::new([
            circle(ARENA_RADIUS_M, 0.0, 96),
            circle(ARENA_RADIUS_M, 0.05, 96),
        ])
        .with_colors([wall, wall]),
    )
    .map_err(rr_err)?;
    let copies: &[Rotation] = if request.rotations {
        &Rotation::ALL
    } else {
        &[Rotation::IDENTITY]
    };
    let d = ds.obs_dim();
    let mut row = vec![0f32; d];
    for &e in &request.episodes {
        let ep = ds.episodes()[e];
        let file_index = ds.origin().first_episode + e;
        let base = format!("episodes/{file_index}");
        for &rotation in copies {
            let path = format!("{base}/{}", copy_name(rotation));
            let c = colour(rotation);
            let mut cube_trail: Vec<[f32; 3]> = Vec::with_capacity(ep.len);
            let mut tip_trails: [Vec<[f32; 3]>; 3] = Default::default();
            for step in 0..ep.len {
                symmetry.apply_obs(rotation, ds.obs_row(ep.start + step), &mut row);
                rec.set_time_sequence("step", step as i64);
                rec.set_duration_secs("time", f64::from(STEP_DT_S) * step as f64);
                let q = &row[orientation.clone()];
                rec.log(
                    format!("{path}/cube"),
                    &rerun::Boxes3D::from_centers_and_half_sizes(
                        [p3(&row[position.clone()])],
                        [[CUBE_HALF_SIDE_M; 3]],
                    )
                    .with_quaternions([rerun::Quaternion::from_xyzw([q[0], q[1], q[2], q[3]])])
                    .with_colors([c]),
                )
                .map_err(rr_err)?;
                let kp: Vec<[f32; 3]> = row[keypoints.clone()].chunks_exact(3).map(p3).collect();
                rec.log(
                    format!("{path}/keypoints"),
                    &rerun::Points3D::new(kp)
                        .with_colors([c])
                        .with_radii([0.004]),
                )
                .map_err(rr_err)?;
                let tips_now: Vec<[f32; 3]> = row[tips.clone()].chunks_exact(3).map(p3).collect();
                rec.log(
                    format!("{path}/fingertips"),
                    &rerun::Points3D::new(tips_now.clone())
                        .with_colors([c])
                        .with_radii([0.006]),
                )
                .map_err(rr_err)?;
                let q = &row[joints.clone()];
                let fingers: Vec<Vec<[f32; 3]>> = (0..3)
                    .map(|f| {
                        let chain = FingerChain::new([
                            f64::from(q[3 * f]),
                            f64::from(q[3 * f + 1]),
                            f64::from(q[3 * f + 2]),
                        ]);
                        let world = world_from_finger(f);
                        [chain.base, chain.middle, chain.lower, chain.tip]
                            .iter()
                            .map(|p| {
                                let w = (world * p).cast::<f32>();
                                [w.x, w.y, w.z]
                            })
                            .collect()
                    })
                    .collect();
                rec.log(
                    format!("{path}/fingers"),
                    &rerun::LineStrips3D::new(fingers)
                        .with_colors([c])
                        .with_radii([0.004]),
                )
                .map_err(rr_err)?;
                cube_trail.push(p3(&row[position.clone()]));
                for (trail, tip) in tip_trails.iter_mut().zip(&tips_now) {
                    trail.push(*tip);
                }
                if step % 10 == 0 || step + 1 == ep.len {
                    // Trails every 10 steps: the paths so far, without logging 750 x 750 points.
                    let mut strips = vec![cube_trail.clone()];
                    strips.extend(tip_trails.iter().cloned());
                    rec.log(
                        format!("{path}/trails"),
                        &rerun::LineStrips3D::new(strips)
                            .with_colors([c])
                            .with_radii([0.001]),
                    )
                    .map_err(rr_err)?;
                }
                if step == 0 {
                    let g = &row[goal.clone()];
                    let gold = rerun::Color::from_unmultiplied_rgba(255, 200, 60, 200);
                    match layout.task {
                        Task::Push | Task::Generic => rec.log(
                            format!("{path}/goal"),
                            &rerun::Points3D::new([p3(g)])
                                .with_colors([gold])
                                .with_radii([0.02]),
                        ),
                        Task::Lift => {
                            let (p, q) = pose_from_keypoints(g);
                            rec.log(
                                format!("{path}/goal"),
                                &rerun::Boxes3D::from_centers_and_half_sizes(
                                    [p],
                                    [[CUBE_HALF_SIDE_M; 3]],
                                )
                                .with_quaternions([rerun::Quaternion::from_xyzw(q)])
                                .with_colors([gold]),
                            )
                        }
                    }
                    .map_err(rr_err)?;
                }
                if rotation == Rotation::IDENTITY {
                    let r = ds.rewards()[ep.start + step];
                    rec.log(
                        format!("{base}/reward"),
                        &rerun::Scalars::single(f64::from(r)),
                    )
                    .map_err(rr_err)?;
                    if let Some(p) = step_probabilities.and_then(|p| p.get(ep.start + step)) {
                        rec.log(
                            format!("{base}/p_expert"),
                            &rerun::Scalars::single(f64::from(*p)),
                        )
                        .map_err(rr_err)?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Whether a `rerun` executable is on PATH (the viewer `--spawn` starts).
pub fn viewer_on_path() -> bool {
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|dir| is_executable(&dir.join("rerun")))
    })
}

fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}
