//! Cube keypoints: the 8 corners, keypoint i = R * (sx, sy, sz) * 0.0325 + position, with
//! sx = -1 if bit 0 of i is set (else +1), sy from bit 1, sz from bit 2 (TRIFINGER.md section 5).

use super::CUBE_HALF_SIDE_M;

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
            let sign = |bit: usize| if i & (1 << bit) != 0 { -1.0 } else { 1.0 };
            let local = [sign(0), sign(1), sign(2)].map(|v| v * CUBE_HALF_SIDE_M);
            kp.push(c * local[0] - s * local[1] + position[0]);
            kp.push(s * local[0] + c * local[1] + position[1]);
            kp.push(local[2] + position[2]);
        }
        kp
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
