//! The per-step reward of the TriFinger cube tasks.
//!
//! r = 4 * mean_k 1 / (exp(30 d_k) + 2 + exp(-30 d_k)), with d_k in metres: one distance for push
//! (cube to goal position), eight for lift (keypoint pairs). The maximum is 1 at d = 0.

/// Sharpness of the logistic kernel (1/m).
const KERNEL_SCALE_PER_M: f32 = 30.0;

/// The logistic kernel of one distance, scaled so that the maximum is 1.
pub fn kernel(distance_m: f32) -> f32 {
    let x = KERNEL_SCALE_PER_M * distance_m;
    // exp(x) + 2 + exp(-x) = (exp(x/2) + exp(-x/2))^2; the form below cannot overflow to NaN:
    // for large x it gives 4 / inf = 0.
    4.0 / (x.exp() + 2.0 + (-x).exp())
}

/// Euclidean distance of two 3-vectors.
pub fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// Reward of achieved against desired goal: both are `3 * k` values (k points).
pub fn reward(achieved: &[f32], desired: &[f32]) -> f32 {
    let k = achieved.len() / 3;
    if k == 0 {
        return 0.0;
    }
    let sum: f32 = achieved
        .chunks_exact(3)
        .zip(desired.chunks_exact(3))
        .map(|(a, d)| kernel(distance(a, d)))
        .sum();
    sum / k as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maximum_is_one_at_the_goal() {
        assert!((reward(&[0.1, 0.2, 0.03], &[0.1, 0.2, 0.03]) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn golden_values() {
        // 4 / (e^0.6 + 2 + e^-0.6) for d = 2 cm.
        let expected = 4.0 / (0.6f64.exp() + 2.0 + (-0.6f64).exp());
        assert!((kernel(0.02) as f64 - expected).abs() < 1e-6);
        assert!(kernel(10.0) == 0.0 && kernel(10.0).is_finite());
        // Lift: mean over keypoints.
        let a = [0.0; 6];
        let d = [0.0, 0.0, 0.0, 0.02, 0.0, 0.0];
        assert!((reward(&a, &d) as f64 - (1.0 + expected) / 2.0).abs() < 1e-6);
    }
}
