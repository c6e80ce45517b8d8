//! Forward kinematics and Jacobian of the TriFingerPro (TRIFINGER.md section 5).
//!
//! Finger 0 lies along +y; finger 120 is finger 0 rotated by -120 degrees about z, finger 240 by
//! -240 degrees. In the frame of finger 0 (which is the world frame):
//! `tip = (0, 0, 0.29) + Ry(q0) [ u + Rx(q1) ( m + Rx(q2) l ) ]` with the link offsets below.
//! Computed in f64: the official values agree to better than 1e-9 m.

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{JOINTS_PER_FINGER, N_FINGERS};

/// Height of the finger base above the table (m).
pub const BASE_HEIGHT_M: f64 = 0.29;
/// From the base joint to the middle joint, in the finger frame (m).
pub const UPPER_OFFSET_M: [f64; 3] = [0.01685, 0.0505, 0.0];
/// From the middle joint to the lower joint (m).
pub const MIDDLE_LINK_M: [f64; 3] = [0.05015, 0.0, -0.16];
/// From the lower joint to the fingertip (m).
pub const LOWER_LINK_M: [f64; 3] = [0.019, 0.0, -0.16];

/// Rotation of finger `finger` (0, 1, 2 for finger 0, 120, 240) about z: -120 degrees per finger.
pub fn finger_yaw_rad(finger: usize) -> f64 {
    -2.0 * std::f64::consts::PI / 3.0 * finger as f64
}

/// The rotation that takes finger-0 coordinates to the world pose of finger `finger`.
pub fn world_from_finger(finger: usize) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), finger_yaw_rad(finger))
}

fn v(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// The joint frames of one finger, in finger-0 coordinates: the points the links run through.
#[derive(Debug, Clone, Copy)]
pub struct FingerChain {
    /// Base joint (rotates about y).
    pub base: Vector3<f64>,
    /// Middle joint.
    pub middle: Vector3<f64>,
    /// Lower joint.
    pub lower: Vector3<f64>,
    /// Fingertip.
    pub tip: Vector3<f64>,
    rot_base: Rotation3<f64>,
    rot_middle: Rotation3<f64>,
}

impl FingerChain {
    /// The chain at joint angles `q` (upper, middle, lower; rad), in finger-0 coordinates.
    pub fn new(q: [f64; 3]) -> Self {
        let rot_base = Rotation3::from_axis_angle(&Vector3::y_axis(), q[0]);
        let rot_middle = rot_base * Rotation3::from_axis_angle(&Vector3::x_axis(), q[1]);
        let rot_lower = rot_middle * Rotation3::from_axis_angle(&Vector3::x_axis(), q[2]);
        let base = Vector3::new(0.0, 0.0, BASE_HEIGHT_M);
        let middle = base + rot_base * v(UPPER_OFFSET_M);
        let lower = middle + rot_middle * v(MIDDLE_LINK_M);
        let tip = lower + rot_lower * v(LOWER_LINK_M);
        FingerChain {
            base,
            middle,
            lower,
            tip,
            rot_base,
            rot_middle,
        }
    }

    /// d tip / d q as columns, in finger-0 coordinates: `axis_j x (tip - joint_j)`.
    pub fn jacobian(&self) -> Matrix3<f64> {
        let y = Vector3::y();
        let x_middle = self.rot_base * Vector3::x();
        let x_lower = self.rot_middle * Vector3::x();
        Matrix3::from_columns(&[
            y.cross(&(self.tip - self.base)),
            x_middle.cross(&(self.tip - self.middle)),
            x_lower.cross(&(self.tip - self.lower)),
        ])
    }
}

fn finger_joints(joints: &[f32], finger: usize) -> [f64; 3] {
    let j = finger * JOINTS_PER_FINGER;
    [
        f64::from(joints[j]),
        f64::from(joints[j + 1]),
        f64::from(joints[j + 2]),
    ]
}

/// World position of the tip of `finger` at its joint angles `q` (m).
pub fn fingertip_position(finger: usize, q: [f64; 3]) -> Vector3<f64> {
    world_from_finger(finger) * FingerChain::new(q).tip
}

/// World positions of all three tips from the 9 joint angles (finger 0, 120, 240).
pub fn fingertip_positions(joints: &[f32]) -> [Vector3<f64>; N_FINGERS] {
    std::array::from_fn(|f| fingertip_position(f, finger_joints(joints, f)))
}

/// World velocity of each tip (m/s) from joint angles and joint velocities: `J(q) qdot`.
pub fn fingertip_velocities(joints: &[f32], joint_velocities: &[f32]) -> [Vector3<f64>; N_FINGERS] {
    std::array::from_fn(|f| {
        let chain = FingerChain::new(finger_joints(joints, f));
        let qd = v(finger_joints(joint_velocities, f));
        world_from_finger(f) * (chain.jacobian() * qd)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A handful of configurations of `shared/fixtures/trifingerpro_kinematics_data.json`
    /// (official implementation), carried here so the test stands alone.
    const FIXTURE: [([f64; 3], [f64; 3]); 2] = [
        (
            [0.1988521312508383, 0.8897835312111577, -2.019488080167178],
            [
                0.05091218020801411,
                0.03012390215059141,
                0.10730117080405478,
            ],
        ),
        ([0.0, 0.9, -1.7], [0.08600, 0.06103, 0.07890]),
    ];

    #[test]
    fn fixture_vectors() {
        let (q, tip) = FIXTURE[0];
        let got = fingertip_position(0, q);
        for i in 0..3 {
            assert!((got[i] - tip[i]).abs() < 1e-9, "{got:?} vs {tip:?}");
        }
        let finger120 = [
            0.0006319744195217858,
            -0.05915319249748725,
            0.10730117080405478,
        ];
        let got = fingertip_position(1, q);
        for i in 0..3 {
            assert!((got[i] - finger120[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn default_pose_matches_the_documented_tips() {
        let (q, tip) = FIXTURE[1];
        let expected = [tip, [0.0099, -0.105, 0.0789], [-0.0959, 0.0440, 0.0789]];
        for (f, e) in expected.iter().enumerate() {
            let got = fingertip_position(f, q);
            for i in 0..3 {
                assert!((got[i] - e[i]).abs() < 1e-3, "finger {f}: {got:?} vs {e:?}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = [0.3, 0.7, -1.4];
        let j = FingerChain::new(q).jacobian();
        let h = 1e-6;
        for col in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[col] += h;
            qm[col] -= h;
            let d = (FingerChain::new(qp).tip - FingerChain::new(qm).tip) / (2.0 * h);
            for row in 0..3 {
                assert!((d[row] - j[(row, col)]).abs() < 1e-8, "J[{row},{col}]");
            }
        }
    }
}
