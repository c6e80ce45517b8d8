//! The element-wise passes of the layers and of Adam, compiled for AVX-512 and AVX2 as well as
//! the baseline and picked at run time (`multiversion`).
//!
//! Why: the crate is built for baseline x86-64 (SSE2, 4 floats an instruction) so that the binary
//! runs anywhere; these passes are a fifth of a training step there. Every kernel is a plain loop
//! of IEEE operations with sums along rows only (no reordered reductions, no fused multiply-add),
//! so each version gives bit-identical results: a seeded run is the same on any CPU path.

use multiversion::multiversion;

/// `o = max(x, 0)`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn relu(o: &mut [f32], x: &[f32]) {
    for (o, x) in o.iter_mut().zip(x) {
        *o = x.max(0.0);
    }
}

/// `gi = g` where the ReLU's output was positive, else 0.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn relu_backward(gi: &mut [f32], g: &[f32], out: &[f32]) {
    for ((gi, g), o) in gi.iter_mut().zip(g).zip(out) {
        *gi = if *o > 0.0 { *g } else { 0.0 };
    }
}

/// Rows of width `d`: `o = x * scale + shift` per column (BatchNorm in eval mode), then a ReLU
/// with `RELU`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn affine_rows<const RELU: bool>(
    o: &mut [f32],
    x: &[f32],
    scale: &[f32],
    shift: &[f32],
    d: usize,
) {
    for (orow, xrow) in o.chunks_exact_mut(d).zip(x.chunks_exact(d)) {
        for (((o, x), s), t) in orow.iter_mut().zip(xrow).zip(scale).zip(shift) {
            let v = x * s + t;
            *o = if RELU { v.max(0.0) } else { v };
        }
    }
}

/// BatchNorm's per-column values in training mode (each `d` long).
#[derive(Debug, Clone, Copy)]
pub struct BatchNormColumns<'a> {
    /// The batch mean.
    pub mean: &'a [f32],
    /// `1 / sqrt(var + eps)` of the batch.
    pub inv_std: &'a [f32],
    /// Scale.
    pub gamma: &'a [f32],
    /// Shift.
    pub beta: &'a [f32],
}

/// What BatchNorm's input gradient needs per column (each `d` long), and the batch size `n`.
#[derive(Debug, Clone, Copy)]
pub struct BatchNormGradColumns<'a> {
    /// `gamma * inv_std / n`.
    pub k: &'a [f32],
    /// The batch size.
    pub n: f32,
    /// Column sums of the output gradient.
    pub sum_g: &'a [f32],
    /// Column sums of the output gradient times `xhat`.
    pub sum_gh: &'a [f32],
}

/// Rows of width `d`, BatchNorm in training mode: `h = (x - mean) * inv_std`, `o = h * gamma +
/// beta`, then with `RELU` a ReLU on `o` (the fused BatchNorm + ReLU of the networks).
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn batchnorm_rows<const RELU: bool>(
    o: &mut [f32],
    h: &mut [f32],
    x: &[f32],
    columns: &BatchNormColumns<'_>,
    d: usize,
) {
    let &BatchNormColumns {
        mean,
        inv_std,
        gamma,
        beta,
    } = columns;
    for ((orow, hrow), xrow) in o
        .chunks_exact_mut(d)
        .zip(h.chunks_exact_mut(d))
        .zip(x.chunks_exact(d))
    {
        for (((((o, h), x), m), s), (g, b)) in orow
            .iter_mut()
            .zip(hrow.iter_mut())
            .zip(xrow)
            .zip(mean)
            .zip(inv_std)
            .zip(gamma.iter().zip(beta))
        {
            let v = (x - m) * s;
            *h = v;
            let y = v * g + b;
            *o = if RELU { y.max(0.0) } else { y };
        }
    }
}

/// [`add_batchnorm_grad_sums`] of the gradient masked by a following ReLU's output `out`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn add_batchnorm_relu_grad_sums(
    sum_g: &mut [f32],
    sum_gh: &mut [f32],
    g: &[f32],
    h: &[f32],
    out: &[f32],
    d: usize,
) {
    for ((grow, hrow), orow) in g
        .chunks_exact(d)
        .zip(h.chunks_exact(d))
        .zip(out.chunks_exact(d))
    {
        for ((((sg, sgh), g), h), o) in sum_g
            .iter_mut()
            .zip(sum_gh.iter_mut())
            .zip(grow)
            .zip(hrow)
            .zip(orow)
        {
            let g = if *o > 0.0 { *g } else { 0.0 };
            *sg += g;
            *sgh += g * h;
        }
    }
}

/// [`batchnorm_backward_rows`] of the gradient masked by a following ReLU's output `out`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn batchnorm_relu_backward_rows(
    gi: &mut [f32],
    g: &[f32],
    h: &[f32],
    out: &[f32],
    columns: &BatchNormGradColumns<'_>,
    d: usize,
) {
    let &BatchNormGradColumns {
        k,
        n,
        sum_g,
        sum_gh,
    } = columns;
    for (((girow, grow), hrow), orow) in gi
        .chunks_exact_mut(d)
        .zip(g.chunks_exact(d))
        .zip(h.chunks_exact(d))
        .zip(out.chunks_exact(d))
    {
        for ((((((gi, g), h), o), k), sg), sgh) in girow
            .iter_mut()
            .zip(grow)
            .zip(hrow)
            .zip(orow)
            .zip(k)
            .zip(sum_g)
            .zip(sum_gh)
        {
            let g = if *o > 0.0 { *g } else { 0.0 };
            *gi = k * (n * g - sg - h * sgh);
        }
    }
}

/// Column sums of rows of width `d`, added to `sum` (in row order).
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn add_column_sums(sum: &mut [f32], x: &[f32], d: usize) {
    for row in x.chunks_exact(d) {
        for (s, v) in sum.iter_mut().zip(row) {
            *s += v;
        }
    }
}

/// Column sums of squared deviations from `mean`, added to `m2` (in row order).
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn add_column_squares(m2: &mut [f32], x: &[f32], mean: &[f32], d: usize) {
    for row in x.chunks_exact(d) {
        for ((s, v), m) in m2.iter_mut().zip(row).zip(mean) {
            let e = v - m;
            *s += e * e;
        }
    }
}

/// BatchNorm's parameter gradients: `sum_g += g`, `sum_gh += g * h` per column, in row order.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn add_batchnorm_grad_sums(
    sum_g: &mut [f32],
    sum_gh: &mut [f32],
    g: &[f32],
    h: &[f32],
    d: usize,
) {
    for (grow, hrow) in g.chunks_exact(d).zip(h.chunks_exact(d)) {
        for (((sg, sgh), g), h) in sum_g.iter_mut().zip(sum_gh.iter_mut()).zip(grow).zip(hrow) {
            *sg += g;
            *sgh += g * h;
        }
    }
}

/// BatchNorm's input gradient, rows of width `d`: `gi = k * (n * g - sum_g - h * sum_gh)`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn batchnorm_backward_rows(
    gi: &mut [f32],
    g: &[f32],
    h: &[f32],
    columns: &BatchNormGradColumns<'_>,
    d: usize,
) {
    let &BatchNormGradColumns {
        k,
        n,
        sum_g,
        sum_gh,
    } = columns;
    for ((girow, grow), hrow) in gi
        .chunks_exact_mut(d)
        .zip(g.chunks_exact(d))
        .zip(h.chunks_exact(d))
    {
        for (((((gi, g), h), k), sg), sgh) in girow
            .iter_mut()
            .zip(grow)
            .zip(hrow)
            .zip(k)
            .zip(sum_g)
            .zip(sum_gh)
        {
            *gi = k * (n * g - sg - h * sgh);
        }
    }
}

/// Adam's constants for one step.
#[derive(Debug, Clone, Copy)]
pub struct AdamStep {
    /// lr / (1 - beta1^t).
    pub step_size: f32,
    /// 1 / sqrt(1 - beta2^t).
    pub inv_sqrt_bias2: f32,
    /// beta1, beta2, eps.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Added to the denominator.
    pub eps: f32,
    /// L2 weight decay (added to the gradient), or 0.
    pub l2: f32,
    /// lr x decoupled weight decay (AdamW), or 0.
    pub decay: f32,
}

/// One Adam update of a parameter slice.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
pub fn adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: AdamStep) {
    for (((p, &g), mi), vi) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *p -= c.decay * *p;
        let g = g + c.l2 * *p;
        *mi = c.beta1 * *mi + (1.0 - c.beta1) * g;
        *vi = c.beta2 * *vi + (1.0 - c.beta2) * g * g;
        *p -= c.step_size * *mi / (vi.sqrt() * c.inv_sqrt_bias2 + c.eps);
    }
}
