//! The 120-degree rotational symmetry of the TriFinger arena, as data.
//!
//! Rotating the whole scene by -120 degrees about z carries finger 0 onto finger 120's place
//! (TRIFINGER.md section 6). The group action on an observation is derived from the layout's
//! field roles alone, so push and lift in both releases work with no layout-specific code:
//!
//! | role | under a rotation by theta = -120 k degrees |
//! |---|---|
//! | per-finger 3-vector (joints, torques, actions) | finger blocks permuted: `new[f] = old[f - k mod 3]` |
//! | per-finger scalar (fingertip force) | permuted the same way |
//! | per-finger spatial vector (tip position, velocity) | permuted, then rotated in xy by theta |
//! | spatial point, point set (object, keypoints, goals) | rotated in xy by theta, z kept |
//! | quaternion (x, y, z, w) | `q' = q_z(theta) * q`, with the sign of the original `w` kept |
//! | invariant scalar (robot id, camera delay, confidence) | unchanged |
//!
//! Keeping the sign of `w` makes the action exact on the stored numbers (three -120 degree steps
//! give back the very same components, not `-q`), and a dataset whose quaternions follow some
//! sign convention keeps it. Rewards and timeouts are invariant.

pub mod augment;

use std::ops::Range;

use crate::dataset::layout::{ACTION_DIM, JOINTS_PER_FINGER, Layout, N_FINGERS, Role};

pub use augment::{Augmented, EpisodeProvenance, augment};

pub use crate::trifinger::Rotation;

/// What the rotation does to one field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Keep,
    /// Permute three blocks of `block` values.
    Permute {
        block: usize,
    },
    /// Permute three 3-vectors and rotate each in xy.
    PermuteRotate,
    /// Rotate every 3-D point in xy.
    RotatePoints,
    /// Compose a unit quaternion with the rotation about z.
    Quaternion,
}

fn op_for(role: Role) -> Op {
    match role {
        Role::PerFinger3 => Op::Permute {
            block: JOINTS_PER_FINGER,
        },
        Role::PerFingerScalar => Op::Permute { block: 1 },
        Role::PerFingerSpatial => Op::PermuteRotate,
        Role::SpatialPoint | Role::PointSet => Op::RotatePoints,
        Role::Quaternion => Op::Quaternion,
        Role::InvariantScalar => Op::Keep,
    }
}

/// Precomputed trigonometry of one rotation.
#[derive(Debug, Clone, Copy)]
struct Trig {
    cos: f32,
    sin: f32,
    /// sin and cos of half the angle, for the quaternion.
    half_sin: f32,
    half_cos: f32,
}

impl Trig {
    fn of(rotation: Rotation) -> Self {
        let a = rotation.angle_rad();
        Trig {
            cos: a.cos() as f32,
            sin: a.sin() as f32,
            half_sin: (a / 2.0).sin() as f32,
            half_cos: (a / 2.0).cos() as f32,
        }
    }
}

/// The group action on the observations and actions of one layout.
#[derive(Debug, Clone)]
pub struct Symmetry {
    ops: Vec<(Range<usize>, Op)>,
    obs_dim: usize,
    trig: [Trig; 3],
}

/// The source finger of destination finger `f` under rotation `k`: `new[f] = old[f - k]`.
#[inline]
fn source_finger(f: usize, k: usize) -> usize {
    (f + N_FINGERS - k) % N_FINGERS
}

#[inline]
fn rotate_xy(t: &Trig, x: f32, y: f32) -> (f32, f32) {
    (t.cos * x - t.sin * y, t.sin * x + t.cos * y)
}

impl Symmetry {
    /// Derives the action from the field roles of `layout`.
    pub fn new(layout: &Layout) -> Self {
        let ops = layout
            .fields()
            .iter()
            .map(|f| (f.range.clone(), op_for(f.role)))
            .collect();
        Symmetry {
            ops,
            obs_dim: layout.obs_dim(),
            trig: Rotation::ALL.map(Trig::of),
        }
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Writes the rotated observation `src` into `dst` (both `obs_dim` long). No allocation.
    pub fn apply_obs(&self, rotation: Rotation, src: &[f32], dst: &mut [f32]) {
        let k = rotation.k();
        if k == 0 {
            dst.copy_from_slice(src);
            return;
        }
        let t = &self.trig[k];
        for (range, op) in &self.ops {
            let s = &src[range.clone()];
            let d = &mut dst[range.clone()];
            match *op {
                Op::Keep => d.copy_from_slice(s),
                Op::Permute { block } => {
                    for f in 0..N_FINGERS {
                        let from = source_finger(f, k) * block;
                        d[f * block..(f + 1) * block].copy_from_slice(&s[from..from + block]);
                    }
                }
                Op::PermuteRotate => {
                    for f in 0..N_FINGERS {
                        let from = source_finger(f, k) * 3;
                        let (x, y) = rotate_xy(t, s[from], s[from + 1]);
                        d[f * 3] = x;
                        d[f * 3 + 1] = y;
                        d[f * 3 + 2] = s[from + 2];
                    }
                }
                Op::RotatePoints => {
                    for (dp, sp) in d.chunks_exact_mut(3).zip(s.chunks_exact(3)) {
                        let (x, y) = rotate_xy(t, sp[0], sp[1]);
                        dp[0] = x;
                        dp[1] = y;
                        dp[2] = sp[2];
                    }
                }
                Op::Quaternion => {
                    let (x, y, z, w) = (s[0], s[1], s[2], s[3]);
                    let (hs, hc) = (t.half_sin, t.half_cos);
                    // q_z(theta) * q with q_z = (0, 0, sin(theta/2), cos(theta/2)).
                    let mut q = [
                        hc * x - hs * y,
                        hc * y + hs * x,
                        hc * z + hs * w,
                        hc * w - hs * z,
                    ];
                    if (q[3] < 0.0) != (w < 0.0) {
                        q = q.map(|v| -v);
                    }
                    d.copy_from_slice(&q);
                }
            }
        }
    }

    /// Rotates an observation in place (a stack copy of the row, no heap allocation).
    pub fn apply_obs_in_place(&self, rotation: Rotation, row: &mut [f32]) {
        const MAX_OBS_DIM: usize = 256;
        let mut copy = [0.0f32; MAX_OBS_DIM];
        let n = row.len().min(MAX_OBS_DIM);
        copy[..n].copy_from_slice(&row[..n]);
        self.apply_obs(rotation, &copy[..n], &mut row[..n]);
    }

    /// Writes the rotated action (9 joint torques) `src` into `dst`.
    pub fn apply_action(&self, rotation: Rotation, src: &[f32], dst: &mut [f32]) {
        rotate_action(rotation, src, dst);
    }
}

/// The action label permuted per finger, exactly like the previous-action field.
pub fn rotate_action(rotation: Rotation, src: &[f32], dst: &mut [f32]) {
    let k = rotation.k();
    for f in 0..N_FINGERS {
        let from = source_finger(f, k) * JOINTS_PER_FINGER;
        dst[f * JOINTS_PER_FINGER..(f + 1) * JOINTS_PER_FINGER]
            .copy_from_slice(&src[from..from + JOINTS_PER_FINGER]);
    }
    debug_assert_eq!(src.len(), ACTION_DIM);
}

#[cfg(test)]
mod tests;
