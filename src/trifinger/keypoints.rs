//! Cube keypoints: the 8 corners, keypoint i = R * (sx, sy, sz) * 0.0325 + position, with
//! sx = -1 if bit 0 of i is set (else +1), sy from bit 1, sz from bit 2 (TRIFINGER.md section 5).
//!
//! Quaternions are (x, y, z, w). `q` and `-q` are the same orientation; [`pose_from_keypoints`]
//! returns the one with `w >= 0`, and code that must keep a stored quaternion's sign (the
//! symmetry) says so.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use super::CUBE_HALF_SIDE_M;

/// The corner signs of keypoint `i`.
pub fn corner_signs(i: usize) -> [f32; 3] {
    let sign = |bit: usize| if i & (1 << bit) != 0 { -1.0 } else { 1.0 };
    [sign(0), sign(1), sign(2)]
}

/// The unit quaternion of stored (x, y, z, w) components (normalised).
pub fn unit_quaternion(q: &[f32]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(
        f64::from(q[3]),
        f64::from(q[0]),
        f64::from(q[1]),
        f64::from(q[2]),
    ))
}

/// The 8 keypoints (24 values) of a cube at `position` with orientation `q` (x, y, z, w).
pub fn keypoints_from_pose(position: &[f32], q: &[f32]) -> [f32; 24] {
    let rotation = unit_quaternion(q).to_rotation_matrix();
    let p = Vector3::new(
        f64::from(position[0]),
        f64::from(position[1]),
        f64::from(position[2]),
    );
    let mut out = [0.0f32; 24];
    for (i, point) in out.chunks_exact_mut(3).enumerate() {
        let s = corner_signs(i).map(|v| f64::from(v * CUBE_HALF_SIDE_M));
        let world = rotation * Vector3::new(s[0], s[1], s[2]) + p;
        for (o, w) in point.iter_mut().zip(world.iter()) {
            *o = *w as f32;
        }
    }
    out
}

/// Position (the mean of the corners) and orientation (x, y, z, w with w >= 0) of 8 keypoints.
pub fn pose_from_keypoints(keypoints: &[f32]) -> ([f32; 3], [f32; 4]) {
    let mut position = [0.0f32; 3];
    for point in keypoints.chunks_exact(3).take(8) {
        for (p, v) in position.iter_mut().zip(point) {
            *p += v / 8.0;
        }
    }
    let r = rotation_from_keypoints(keypoints);
    let m = Matrix3::from_fn(|i, j| f64::from(r[i][j]));
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m));
    let c = q.quaternion().coords; // (x, y, z, w)
    let sign = if c[3] < 0.0 { -1.0 } else { 1.0 };
    (position, [0, 1, 2, 3].map(|i| (sign * c[i]) as f32))
}

/// The rotation matrix (rows) encoded by 8 keypoints, read from corner differences.
///
/// Corner 0 is (+,+,+) and corners 1, 2, 4 flip x, y, z, so `kp0 - kp1 = 2h R e_x` and so on.
pub fn rotation_from_keypoints(keypoints: &[f32]) -> [[f32; 3]; 3] {
    let corner = |i: usize| &keypoints[3 * i..3 * i + 3];
    let mut r = [[0.0f32; 3]; 3];
    for (col, other) in [1usize, 2, 4].into_iter().enumerate() {
        for (row, r_row) in r.iter_mut().enumerate() {
            r_row[col] = (corner(0)[row] - corner(other)[row]) / (2.0 * CUBE_HALF_SIDE_M);
        }
    }
    r
}

/// The angle (rad) of the rotation between two cube orientations given by their keypoints.
pub fn orientation_error_rad(keypoints_a: &[f32], keypoints_b: &[f32]) -> f32 {
    let a = rotation_from_keypoints(keypoints_a);
    let b = rotation_from_keypoints(keypoints_b);
    // trace(A^T B) = sum of elementwise products.
    let trace: f32 = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| a[i][j] * b[i][j])
        .sum();
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keypoints(yaw_rad: f32, position: [f32; 3]) -> Vec<f32> {
        let (s, c) = yaw_rad.sin_cos();
        let mut kp = Vec::new();
        for i in 0..8 {
            let local = corner_signs(i).map(|v| v * CUBE_HALF_SIDE_M);
            kp.push(c * local[0] - s * local[1] + position[0]);
            kp.push(s * local[0] + c * local[1] + position[1]);
            kp.push(local[2] + position[2]);
        }
        kp
    }

    #[test]
    fn pose_and_keypoints_round_trip() {
        let q = unit_quaternion(&[0.3, -0.2, 0.5, 0.78]);
        let c = q.quaternion().coords;
        let stored = [c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32];
        let kp = keypoints_from_pose(&[0.05, -0.02, 0.1], &stored);
        let (p, q2) = pose_from_keypoints(&kp);
        assert!((p[0] - 0.05).abs() < 1e-6 && (p[2] - 0.1).abs() < 1e-6);
        for i in 0..4 {
            assert!((q2[i] - stored[i]).abs() < 1e-5, "{q2:?} vs {stored:?}");
        }
        // Same cube at yaw 0.5: agrees with the hand-built keypoints.
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5);
        let c = yaw.quaternion().coords;
        let kp = keypoints_from_pose(
            &[0.1, -0.05, 0.1],
            &[c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32],
        );
        let hand = keypoints(0.5, [0.1, -0.05, 0.1]);
        for (a, b) in kp.iter().zip(&hand) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    #[test]
    fn identity_and_yaw() {
        let a = keypoints(0.0, [0.0, 0.0, 0.0325]);
        let r = rotation_from_keypoints(&a);
        for (i, row) in r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
        let b = keypoints(0.5, [0.1, -0.05, 0.1]);
        assert!((orientation_error_rad(&a, &b) - 0.5).abs() < 1e-4);
        assert!(orientation_error_rad(&b, &b) < 1e-3);
    }
}
