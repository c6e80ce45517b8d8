//! Losses, each returning the mean loss and writing its gradient with respect to the input.

/// Softmax cross-entropy of `logits` (batch x classes) against class `labels`, mean over the
/// batch. Numerically stable (log-sum-exp with the row maximum subtracted). Writes
/// `d loss / d logits` into `grad` and returns the loss.
pub fn softmax_cross_entropy(
    logits: &[f32],
    labels: &[u8],
    classes: usize,
    grad: &mut [f32],
) -> f32 {
    let batch = labels.len();
    let inv_batch = 1.0 / batch.max(1) as f32;
    let mut total = 0.0f64;
    for ((row, g), &label) in logits
        .chunks_exact(classes)
        .zip(grad.chunks_exact_mut(classes))
        .zip(labels)
    {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut sum = 0.0f32;
        for (gi, &z) in g.iter_mut().zip(row) {
            let e = (z - max).exp();
            *gi = e;
            sum += e;
        }
        let log_sum = sum.ln() + max;
        total += f64::from(log_sum - row[usize::from(label)]);
        for (j, gi) in g.iter_mut().enumerate() {
            let p = *gi / sum;
            *gi = (p - if j == usize::from(label) { 1.0 } else { 0.0 }) * inv_batch;
        }
    }
    (total / batch.max(1) as f64) as f32
}

/// Row-wise softmax probability of class `class` (for inference).
pub fn softmax_probability(logits: &[f32], classes: usize, class: usize, out: &mut [f32]) {
    for (row, o) in logits.chunks_exact(classes).zip(out.iter_mut()) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let sum: f32 = row.iter().map(|z| (z - max).exp()).sum();
        *o = (row[class] - max).exp() / sum;
    }
}

/// Mean squared error over all elements (PyTorch's `MSELoss()`); writes the gradient.
pub fn mse(prediction: &[f32], target: &[f32], grad: &mut [f32]) -> f32 {
    let n = prediction.len().max(1) as f32;
    let mut total = 0.0f64;
    for ((g, p), t) in grad.iter_mut().zip(prediction).zip(target) {
        let e = p - t;
        total += f64::from(e * e);
        *g = 2.0 * e / n;
    }
    (total / f64::from(n)) as f32
}
