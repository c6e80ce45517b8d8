//! A sequential network of Linear, BatchNorm1d, ReLU and Tanh layers with hand-written backward
//! passes, trained on mini-batches of row-major `f32` matrices.
//!
//! Buffers for activations and gradients are allocated once for the largest batch seen and reused,
//! so a training step allocates nothing. Conventions follow PyTorch so that weights and results
//! can be compared: `Linear.weight` is (out x in), `y = x W^T + b`; BatchNorm1d uses the biased
//! batch variance to normalise, the unbiased one for the running estimate, momentum 0.1, eps 1e-5.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::Precision;
use super::gemm::{Dims, Operand, Output, matmul};
use super::kernels;

/// Training (batch statistics, caches for backward) or evaluation (running statistics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Use batch statistics and update the running ones.
    Train,
    /// Use the running statistics.
    Eval,
}

/// One layer of the architecture, as saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum LayerSpec {
    /// `y = x W^T + b`.
    Linear {
        /// Input width.
        in_dim: usize,
        /// Output width.
        out_dim: usize,
    },
    /// Batch normalisation over the batch dimension.
    BatchNorm {
        /// Width.
        dim: usize,
    },
    /// `max(x, 0)`.
    Relu,
    /// `scale * tanh(x)`.
    Tanh {
        /// Output scale (for example the torque limit 0.397).
        scale: f32,
    },
}

/// The architecture of a network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// The layers in order.
    pub layers: Vec<LayerSpec>,
}

impl MlpSpec {
    /// `input -> hidden... -> output`, each hidden layer Linear + BatchNorm + ReLU, the output
    /// layer Linear, then an optional `scale * tanh`.
    pub fn mlp(input: usize, hidden: &[usize], output: usize, tanh_scale: Option<f32>) -> Self {
        let mut layers = Vec::new();
        let mut width = input;
        for &h in hidden {
            layers.push(LayerSpec::Linear {
                in_dim: width,
                out_dim: h,
            });
            layers.push(LayerSpec::BatchNorm { dim: h });
            layers.push(LayerSpec::Relu);
            width = h;
        }
        layers.push(LayerSpec::Linear {
            in_dim: width,
            out_dim: output,
        });
        if let Some(scale) = tanh_scale {
            layers.push(LayerSpec::Tanh { scale });
        }
        MlpSpec { layers }
    }

    /// Input width (of the first layer that has one).
    pub fn input_dim(&self) -> usize {
        self.layers
            .iter()
            .find_map(|l| match l {
                LayerSpec::Linear { in_dim, .. } => Some(*in_dim),
                LayerSpec::BatchNorm { dim } => Some(*dim),
                _ => None,
            })
            .unwrap_or(0)
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        let mut width = self.input_dim();
        for l in &self.layers {
            match l {
                LayerSpec::Linear { out_dim, .. } => width = *out_dim,
                LayerSpec::BatchNorm { dim } => width = *dim,
                _ => {}
            }
        }
        width
    }

    /// Multiply-adds of one sample's forward pass.
    pub fn forward_macs(&self) -> usize {
        self.layers
            .iter()
            .map(|l| match l {
                LayerSpec::Linear { in_dim, out_dim } => in_dim * out_dim,
                _ => 0,
            })
            .sum()
    }
}

/// Parameters and state of one layer.
#[derive(Debug, Clone)]
pub(crate) enum Layer {
    Linear {
        in_dim: usize,
        out_dim: usize,
        weight: Vec<f32>,
        bias: Vec<f32>,
        grad_weight: Vec<f32>,
        grad_bias: Vec<f32>,
    },
    BatchNorm {
        dim: usize,
        gamma: Vec<f32>,
        beta: Vec<f32>,
        running_mean: Vec<f32>,
        running_var: Vec<f32>,
        grad_gamma: Vec<f32>,
        grad_beta: Vec<f32>,
        /// Per-feature 1 / sqrt(var + eps) of the last training batch.
        inv_std: Vec<f32>,
        /// The normalised input of the last training batch (batch x dim).
        xhat: Vec<f32>,
    },
    Relu,
    Tanh {
        scale: f32,
    },
}

/// BatchNorm1d's momentum for the running statistics.
pub const BN_MOMENTUM: f32 = 0.1;
/// BatchNorm1d's epsilon.
pub const BN_EPS: f32 = 1e-5;

/// A sequential network.
#[derive(Debug, Clone)]
pub struct Mlp {
    spec: MlpSpec,
    pub(crate) layers: Vec<Layer>,
    /// Output of each layer; `acts[0]` is the input.
    acts: Vec<Vec<f32>>,
    widths: Vec<usize>,
    /// Ping-pong gradient buffers.
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
    batch: usize,
    /// Whether `backward` computes the gradient with respect to the input (off saves a GEMM).
    input_grad: bool,
    /// The arithmetic of the Linear layers' products.
    precision: Precision,
}

fn uniform(rng: &mut ChaCha8Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

impl Mlp {
    /// A freshly initialised network: PyTorch's default `Linear` initialisation,
    /// U(-1/sqrt(in), 1/sqrt(in)) for weights and biases, drawn from a ChaCha8 stream of `seed`.
    pub fn new(spec: &MlpSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut widths = vec![spec.input_dim()];
        let layers = spec
            .layers
            .iter()
            .map(|l| {
                let width = *widths.last().unwrap_or(&0);
                match *l {
                    LayerSpec::Linear { in_dim, out_dim } => {
                        widths.push(out_dim);
                        let bound = 1.0 / (in_dim.max(1) as f32).sqrt();
                        Layer::Linear {
                            in_dim,
                            out_dim,
                            weight: uniform(&mut rng, in_dim * out_dim, bound),
                            bias: uniform(&mut rng, out_dim, bound),
                            grad_weight: vec![0.0; in_dim * out_dim],
                            grad_bias: vec![0.0; out_dim],
                        }
                    }
                    LayerSpec::BatchNorm { dim } => {
                        widths.push(dim);
                        Layer::BatchNorm {
                            dim,
                            gamma: vec![1.0; dim],
                            beta: vec![0.0; dim],
                            running_mean: vec![0.0; dim],
                            running_var: vec![1.0; dim],
                            grad_gamma: vec![0.0; dim],
                            grad_beta: vec![0.0; dim],
                            inv_std: vec![0.0; dim],
                            xhat: Vec::new(),
                        }
                    }
                    LayerSpec::Relu => {
                        widths.push(width);
                        Layer::Relu
                    }
                    LayerSpec::Tanh { scale } => {
                        widths.push(width);
                        Layer::Tanh { scale }
                    }
                }
            })
            .collect();
        Mlp {
            spec: spec.clone(),
            layers,
            acts: vec![Vec::new(); widths.len()],
            widths,
            grad_a: Vec::new(),
            grad_b: Vec::new(),
            batch: 0,
            input_grad: true,
            precision: Precision::F32,
        }
    }

    /// Whether layer `i` is a BatchNorm and layer `i + 1` a ReLU (run as one fused pass).
    fn relu_follows_batchnorm(&self, i: usize) -> bool {
        matches!(self.layers.get(i), Some(Layer::BatchNorm { .. }))
            && matches!(self.layers.get(i + 1), Some(Layer::Relu))
    }

    /// Sets the arithmetic of the matrix products (f32 by default).
    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision;
    }

    /// The arithmetic of the matrix products.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Skips the gradient with respect to the input in `backward` (a network whose input is
    /// data, not another network's output, does not need it).
    pub fn without_input_grad(mut self) -> Self {
        self.input_grad = false;
        self
    }

    /// The architecture.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.widths[0]
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.widths.last().unwrap_or(&0)
    }

    fn ensure_batch(&mut self, batch: usize) {
        if self.acts[0].len() < batch * self.widths[0] {
            for (a, w) in self.acts.iter_mut().zip(&self.widths) {
                a.resize(batch * w, 0.0);
            }
            let max_w = self.widths.iter().copied().max().unwrap_or(0);
            self.grad_a.resize(batch * max_w, 0.0);
            self.grad_b.resize(batch * max_w, 0.0);
        }
    }

    /// Runs the network on `batch` rows of `x` (batch x input) and returns the output rows.
    pub fn forward(&mut self, x: &[f32], batch: usize, mode: Mode) -> &[f32] {
        self.forward_repeated(x, batch, 1, mode)
    }

    /// [`Mlp::forward`] on a logical batch in which each of the `batch` rows of `x` stands for
    /// `repeats` identical rows. The outputs are the rows' outputs (once each); in training mode
    /// BatchNorm's statistics are those of the logical batch: its mean and biased variance equal
    /// the distinct rows', only the unbiased running variance counts `batch x repeats` rows. The
    /// backward pass then takes, for each row, the sum of its copies' output gradients and gives
    /// exactly the logical batch's parameter gradients (BatchNorm's backward over equal copies
    /// reduces to the distinct rows' with summed gradients), at 1 / `repeats` of the work.
    pub fn forward_repeated(
        &mut self,
        x: &[f32],
        batch: usize,
        repeats: usize,
        mode: Mode,
    ) -> &[f32] {
        let stat_rows = batch * repeats.max(1);
        self.ensure_batch(batch);
        self.batch = batch;
        let n_in = batch * self.widths[0];
        self.acts[0][..n_in].copy_from_slice(&x[..n_in]);
        let mut i = 0;
        while i < self.layers.len() {
            // A BatchNorm followed by a ReLU runs as one pass writing the ReLU's output; the
            // BatchNorm's own output is not kept (its backward pass needs only xhat).
            let fused = self.relu_follows_batchnorm(i);
            let out_at = if fused { i + 2 } else { i + 1 };
            let (before, after) = self.acts.split_at_mut(i + 1);
            let input = &before[i][..batch * self.widths[i]];
            let output = &mut after[out_at - i - 1][..batch * self.widths[out_at]];
            let pass = Pass {
                batch,
                stat_rows,
                mode,
                precision: self.precision,
                relu_after: fused,
            };
            forward_layer(&mut self.layers[i], input, output, &pass);
            i = out_at;
        }
        let last = self.widths.len() - 1;
        &self.acts[last][..batch * self.widths[last]]
    }

    /// Back-propagates `grad_output` (batch x output) of the last training forward pass, setting
    /// every parameter's gradient; returns the gradient with respect to the input (stale when
    /// [`Mlp::without_input_grad`] was asked for).
    pub fn backward(&mut self, grad_output: &[f32]) -> &[f32] {
        let batch = self.batch;
        let out_len = batch * self.output_dim();
        self.grad_a[..out_len].copy_from_slice(&grad_output[..out_len]);
        let mut end = self.layers.len();
        while end > 0 {
            // The fused pair: the BatchNorm's backward pass masks the gradient of the ReLU's
            // output itself (same numbers as two passes, one pass less).
            let fused = end >= 2 && self.relu_follows_batchnorm(end - 2);
            let i = if fused { end - 2 } else { end - 1 };
            let (w_in, w_out) = (self.widths[i], self.widths[end]);
            let g_out = &self.grad_a[..batch * w_out];
            let g_in = &mut self.grad_b[..batch * w_in];
            let pass = BackwardPass {
                batch,
                input_grad: if i == 0 && !self.input_grad {
                    InputGrad::Skip
                } else {
                    InputGrad::Compute
                },
                precision: self.precision,
                relu_after: fused,
            };
            let values = (
                &self.acts[i][..batch * w_in],
                &self.acts[end][..batch * w_out],
            );
            backward_layer(&mut self.layers[i], values, (g_out, g_in), &pass);
            std::mem::swap(&mut self.grad_a, &mut self.grad_b);
            end = i;
        }
        &self.grad_a[..batch * self.widths[0]]
    }

    /// Every trainable parameter with its gradient, in a fixed order.
    pub fn params_and_grads(&mut self) -> Vec<(&mut [f32], &[f32])> {
        let mut out = Vec::new();
        for layer in &mut self.layers {
            match layer {
                Layer::Linear {
                    weight,
                    bias,
                    grad_weight,
                    grad_bias,
                    ..
                } => {
                    out.push((weight.as_mut_slice(), grad_weight.as_slice()));
                    out.push((bias.as_mut_slice(), grad_bias.as_slice()));
                }
                Layer::BatchNorm {
                    gamma,
                    beta,
                    grad_gamma,
                    grad_beta,
                    ..
                } => {
                    out.push((gamma.as_mut_slice(), grad_gamma.as_slice()));
                    out.push((beta.as_mut_slice(), grad_beta.as_slice()));
                }
                Layer::Relu | Layer::Tanh { .. } => {}
            }
        }
        out
    }

    /// The same function as this network in [`Mode::Eval`], with every BatchNorm that directly
    /// follows a Linear folded into that Linear: `W' = diag(s) W`, `b' = s (b - mean) + beta`,
    /// `s = gamma / sqrt(running_var + eps)`. Deployed policies carry no BatchNorm, so any runtime
    /// (NumPy, a robot's C++) needs only matrix products and the activations.
    pub fn fold_batchnorm(&self) -> Mlp {
        let mut spec_layers = Vec::new();
        let mut layers = Vec::new();
        let mut i = 0;
        while i < self.layers.len() {
            match (&self.layers[i], self.layers.get(i + 1)) {
                (
                    Layer::Linear {
                        in_dim,
                        out_dim,
                        weight,
                        bias,
                        ..
                    },
                    Some(Layer::BatchNorm {
                        gamma,
                        beta,
                        running_mean,
                        running_var,
                        ..
                    }),
                ) => {
                    let (in_dim, out_dim) = (*in_dim, *out_dim);
                    let mut w = weight.clone();
                    let mut b = bias.clone();
                    for (o, (row, b_o)) in w.chunks_exact_mut(in_dim).zip(&mut b).enumerate() {
                        // f64 so that the folded weights round once.
                        let s = f64::from(gamma[o])
                            / (f64::from(running_var[o]) + f64::from(BN_EPS)).sqrt();
                        for v in row.iter_mut() {
                            *v = (f64::from(*v) * s) as f32;
                        }
                        *b_o = ((f64::from(*b_o) - f64::from(running_mean[o])) * s
                            + f64::from(beta[o])) as f32;
                    }
                    spec_layers.push(LayerSpec::Linear { in_dim, out_dim });
                    layers.push(Layer::Linear {
                        in_dim,
                        out_dim,
                        weight: w,
                        bias: b,
                        grad_weight: vec![0.0; in_dim * out_dim],
                        grad_bias: vec![0.0; out_dim],
                    });
                    i += 2;
                }
                (layer, _) => {
                    spec_layers.push(self.spec.layers[i].clone());
                    layers.push(layer.clone());
                    i += 1;
                }
            }
        }
        let spec = MlpSpec {
            layers: spec_layers,
        };
        let mut net = Mlp::new(&spec, 0);
        net.layers = layers;
        net.input_grad = self.input_grad;
        net
    }

    /// Every tensor of the network by name (parameters and running statistics), for saving.
    pub fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out = Vec::new();
        for (i, layer) in self.layers.iter().enumerate() {
            match layer {
                Layer::Linear {
                    in_dim,
                    out_dim,
                    weight,
                    bias,
                    ..
                } => {
                    out.push((format!("{i}.weight"), vec![*out_dim, *in_dim], &weight[..]));
                    out.push((format!("{i}.bias"), vec![*out_dim], &bias[..]));
                }
                Layer::BatchNorm {
                    dim,
                    gamma,
                    beta,
                    running_mean,
                    running_var,
                    ..
                } => {
                    out.push((format!("{i}.weight"), vec![*dim], &gamma[..]));
                    out.push((format!("{i}.bias"), vec![*dim], &beta[..]));
                    out.push((format!("{i}.running_mean"), vec![*dim], &running_mean[..]));
                    out.push((format!("{i}.running_var"), vec![*dim], &running_var[..]));
                }
                Layer::Relu | Layer::Tanh { .. } => {}
            }
        }
        out
    }

    /// Mutable access to a named tensor (for loading).
    pub(crate) fn tensor_mut(&mut self, name: &str) -> Option<&mut Vec<f32>> {
        let (index, field) = name.split_once('.')?;
        let index: usize = index.parse().ok()?;
        match (self.layers.get_mut(index)?, field) {
            (Layer::Linear { weight, .. }, "weight") => Some(weight),
            (Layer::Linear { bias, .. }, "bias") => Some(bias),
            (Layer::BatchNorm { gamma, .. }, "weight") => Some(gamma),
            (Layer::BatchNorm { beta, .. }, "bias") => Some(beta),
            (Layer::BatchNorm { running_mean, .. }, "running_mean") => Some(running_mean),
            (Layer::BatchNorm { running_var, .. }, "running_var") => Some(running_var),
            _ => None,
        }
    }
}

/// Rows per parallel task of the element-wise passes (1024 x 512 floats split in 8).
const ROWS_PER_TASK: usize = 128;

/// Copies `bias` into every row of `out` (the GEMM then accumulates onto it).
fn fill_bias(out: &mut [f32], bias: &[f32]) {
    for row in out.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// `sums` = column sums of `g` (rows of width `d`): each half of the rows on its own thread, then
/// added (a fixed order whatever the number of threads).
fn column_sums_in_halves(g: &[f32], d: usize, sums: &mut [f32]) {
    let half = g.len() / d.max(1) / 2 * d;
    let mut second = vec![0.0f32; d];
    sums.fill(0.0);
    rayon::join(
        || kernels::add_column_sums(sums, &g[..half], d),
        || kernels::add_column_sums(&mut second, &g[half..], d),
    );
    for (s, t) in sums.iter_mut().zip(&second) {
        *s += t;
    }
}

/// BatchNorm's `sum_g` and `sum_gh` over the batch, in halves as [`column_sums_in_halves`];
/// with `relu_out`, `g` counts only where that ReLU output is positive.
fn batchnorm_grad_sums_in_halves(
    g: &[f32],
    h: &[f32],
    relu_out: Option<&[f32]>,
    d: usize,
    sum_g: &mut [f32],
    sum_gh: &mut [f32],
) {
    let half = g.len() / d.max(1) / 2 * d;
    let (mut second_g, mut second_gh) = (vec![0.0f32; d], vec![0.0f32; d]);
    sum_g.fill(0.0);
    sum_gh.fill(0.0);
    let part = |sg: &mut [f32], sgh: &mut [f32], range: std::ops::Range<usize>| match relu_out {
        Some(o) => kernels::add_batchnorm_relu_grad_sums(
            sg,
            sgh,
            &g[range.clone()],
            &h[range.clone()],
            &o[range],
            d,
        ),
        None => kernels::add_batchnorm_grad_sums(sg, sgh, &g[range.clone()], &h[range], d),
    };
    rayon::join(
        || part(sum_g, sum_gh, 0..half),
        || part(&mut second_g, &mut second_gh, half..g.len()),
    );
    for (s, t) in sum_g.iter_mut().zip(&second_g) {
        *s += t;
    }
    for (s, t) in sum_gh.iter_mut().zip(&second_gh) {
        *s += t;
    }
}

/// Per-column mean and biased variance of a (rows x d) matrix, two-pass in f32 per half and
/// combined (Chan's formula), in parallel over the halves.
fn column_moments(x: &[f32], d: usize) -> (Vec<f32>, Vec<f32>) {
    let rows = x.len() / d.max(1);
    let moments = |part: &[f32]| -> (f32, Vec<f32>, Vec<f32>) {
        let n = (part.len() / d.max(1)) as f32;
        let mut mean = vec![0.0f32; d];
        kernels::add_column_sums(&mut mean, part, d);
        for m in &mut mean {
            *m /= n.max(1.0);
        }
        let mut m2 = vec![0.0f32; d];
        kernels::add_column_squares(&mut m2, part, &mean, d);
        (n, mean, m2)
    };
    let half = rows / 2 * d;
    let ((na, ma, sa), (nb, mb, sb)) = rayon::join(|| moments(&x[..half]), || moments(&x[half..]));
    let n = na + nb;
    let mut mean = vec![0.0f32; d];
    let mut var = vec![0.0f32; d];
    for j in 0..d {
        let delta = mb[j] - ma[j];
        mean[j] = ma[j] + delta * nb / n;
        var[j] = (sa[j] + sb[j] + delta * delta * na * nb / n) / n;
    }
    (mean, var)
}

/// What one layer's forward pass needs besides its input and output.
struct Pass {
    /// Rows of the batch.
    batch: usize,
    /// Rows BatchNorm takes its statistics over (the first `stat_rows`; see `forward_repeated`).
    stat_rows: usize,
    mode: Mode,
    precision: Precision,
    /// A ReLU follows this layer and is fused into it.
    relu_after: bool,
}

/// Whether the backward pass of the first layer computes the gradient of the network's input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum InputGrad {
    /// Compute it (a caller wants it, or the layer is not the first).
    Compute,
    /// Skip it: nobody reads it.
    Skip,
}

/// What one layer's backward pass needs besides its values and gradients.
struct BackwardPass {
    batch: usize,
    input_grad: InputGrad,
    precision: Precision,
    /// A ReLU follows this layer and is fused into it.
    relu_after: bool,
}

fn forward_layer(layer: &mut Layer, input: &[f32], output: &mut [f32], pass: &Pass) {
    let &Pass {
        batch,
        stat_rows,
        mode,
        precision,
        relu_after,
    } = pass;
    use rayon::prelude::*;
    match layer {
        Layer::Linear {
            in_dim,
            out_dim,
            weight,
            bias,
            ..
        } => {
            fill_bias(output, bias);
            let dims = Dims {
                m: batch,
                n: *out_dim,
                k: *in_dim,
            };
            // y (batch x out) += x (batch x in) * W' (W stored out x in).
            matmul(
                output,
                Operand::plain(input),
                Operand::transposed(weight),
                dims,
                Output::Accumulate,
                precision,
            );
        }
        Layer::BatchNorm {
            dim,
            gamma,
            beta,
            running_mean,
            running_var,
            inv_std,
            xhat,
            ..
        } => {
            let d = *dim;
            match mode {
                Mode::Eval => {
                    let scale: Vec<f32> = gamma
                        .iter()
                        .zip(running_var.iter())
                        .map(|(g, v)| g / (v + BN_EPS).sqrt())
                        .collect();
                    let shift: Vec<f32> = beta
                        .iter()
                        .zip(running_mean.iter().zip(&scale))
                        .map(|(b, (m, s))| b - m * s)
                        .collect();
                    output
                        .par_chunks_mut(ROWS_PER_TASK * d)
                        .zip(input.par_chunks(ROWS_PER_TASK * d))
                        .for_each(|(o, x)| {
                            if relu_after {
                                kernels::affine_rows::<true>(o, x, &scale, &shift, d)
                            } else {
                                kernels::affine_rows::<false>(o, x, &scale, &shift, d)
                            }
                        });
                }
                Mode::Train => {
                    let (mean, var) = column_moments(input, d);
                    let n = stat_rows as f32;
                    for j in 0..d {
                        inv_std[j] = 1.0 / (var[j] + BN_EPS).sqrt();
                        let unbiased = if stat_rows > 1 {
                            var[j] * n / (n - 1.0)
                        } else {
                            var[j]
                        };
                        running_mean[j] =
                            (1.0 - BN_MOMENTUM) * running_mean[j] + BN_MOMENTUM * mean[j];
                        running_var[j] =
                            (1.0 - BN_MOMENTUM) * running_var[j] + BN_MOMENTUM * unbiased;
                    }
                    xhat.resize(batch * d, 0.0);
                    let columns = kernels::BatchNormColumns {
                        mean: &mean,
                        inv_std,
                        gamma,
                        beta,
                    };
                    output
                        .par_chunks_mut(ROWS_PER_TASK * d)
                        .zip(xhat.par_chunks_mut(ROWS_PER_TASK * d))
                        .zip(input.par_chunks(ROWS_PER_TASK * d))
                        .for_each(|((o, h), x)| {
                            if relu_after {
                                kernels::batchnorm_rows::<true>(o, h, x, &columns, d)
                            } else {
                                kernels::batchnorm_rows::<false>(o, h, x, &columns, d)
                            }
                        });
                }
            }
        }
        Layer::Relu => {
            output
                .par_chunks_mut(1 << 16)
                .zip(input.par_chunks(1 << 16))
                .for_each(|(o, x)| kernels::relu(o, x));
        }
        Layer::Tanh { scale } => {
            let scale = *scale;
            for (o, x) in output.iter_mut().zip(input) {
                *o = scale * x.tanh();
            }
        }
    }
}

/// Backward through one layer: `(input, output)` are its forward values, `(g_out, g_in)` the
/// gradient arriving at its output and the one it passes to its input.
fn backward_layer(
    layer: &mut Layer,
    (input, output): (&[f32], &[f32]),
    (g_out, g_in): (&[f32], &mut [f32]),
    pass: &BackwardPass,
) {
    let &BackwardPass {
        batch,
        input_grad,
        precision,
        relu_after,
    } = pass;
    match layer {
        Layer::Linear {
            in_dim,
            out_dim,
            weight,
            grad_weight,
            grad_bias,
            ..
        } => {
            // dW (out x in) = g^T (out x batch) * x (batch x in)
            let dims = Dims {
                m: *out_dim,
                n: *in_dim,
                k: batch,
            };
            matmul(
                grad_weight,
                Operand::transposed(g_out),
                Operand::plain(input),
                dims,
                Output::Overwrite,
                precision,
            );
            column_sums_in_halves(g_out, *out_dim, grad_bias);
            if input_grad == InputGrad::Skip {
                return;
            }
            // dx (batch x in) = g (batch x out) * W (out x in)
            let dims = Dims {
                m: batch,
                n: *in_dim,
                k: *out_dim,
            };
            matmul(
                g_in,
                Operand::plain(g_out),
                Operand::plain(weight),
                dims,
                Output::Overwrite,
                precision,
            );
        }
        Layer::BatchNorm {
            dim,
            gamma,
            grad_gamma,
            grad_beta,
            inv_std,
            xhat,
            ..
        } => {
            use rayon::prelude::*;
            let d = *dim;
            // With a ReLU after it, `g_out` is the gradient of the ReLU's output and `output`
            // that output: the gradient is masked where the ReLU was off.
            let relu_out = relu_after.then_some(output);
            batchnorm_grad_sums_in_halves(g_out, xhat, relu_out, d, grad_beta, grad_gamma);
            // dx = gamma * inv_std / N * (N g - sum(g) - xhat * sum(g * xhat))
            let n = batch as f32;
            let k: Vec<f32> = gamma
                .iter()
                .zip(inv_std.iter())
                .map(|(g, s)| g * s / n)
                .collect();
            let columns = kernels::BatchNormGradColumns {
                k: &k,
                n,
                sum_g: grad_beta,
                sum_gh: grad_gamma,
            };
            let rows = ROWS_PER_TASK * d;
            match relu_out {
                Some(o) => g_in
                    .par_chunks_mut(rows)
                    .zip(g_out.par_chunks(rows))
                    .zip(xhat.par_chunks(rows).zip(o.par_chunks(rows)))
                    .for_each(|((gi, g), (h, o))| {
                        kernels::batchnorm_relu_backward_rows(gi, g, h, o, &columns, d)
                    }),
                None => g_in
                    .par_chunks_mut(rows)
                    .zip(g_out.par_chunks(rows))
                    .zip(xhat.par_chunks(rows))
                    .for_each(|((gi, g), h)| {
                        kernels::batchnorm_backward_rows(gi, g, h, &columns, d)
                    }),
            }
        }
        Layer::Relu => {
            use rayon::prelude::*;
            g_in.par_chunks_mut(1 << 16)
                .zip(g_out.par_chunks(1 << 16))
                .zip(output.par_chunks(1 << 16))
                .for_each(|((gi, g), o)| kernels::relu_backward(gi, g, o));
        }
        Layer::Tanh { scale } => {
            for ((gi, g), o) in g_in.iter_mut().zip(g_out).zip(output) {
                let t = o / *scale;
                *gi = g * *scale * (1.0 - t * t);
            }
        }
    }
}
