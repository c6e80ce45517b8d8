//! Two networks joined by a concatenation: `predictor([encoder(x), side])`.
//!
//! The shape of the paper's classifier (a state encoder, then the action concatenated to the
//! encoding, then a predictor), kept generic: the engine knows nothing of states or actions.

use super::mlp::{Mlp, MlpSpec, Mode};
use super::{Params, Precision};

/// `predictor([encoder(x), side])`.
#[derive(Debug, Clone)]
pub struct ConcatNet {
    encoder: Mlp,
    predictor: Mlp,
    side_dim: usize,
    joined: Vec<f32>,
    grad_encoding: Vec<f32>,
    /// Distinct encoder rows of the last forward pass (the batch unless tiled).
    encoded_rows: usize,
}

impl ConcatNet {
    /// The predictor's input must be the encoder's output plus `side_dim`.
    pub fn new(encoder: &MlpSpec, side_dim: usize, predictor: &MlpSpec, seed: u64) -> Self {
        ConcatNet {
            encoder: Mlp::new(encoder, seed).without_input_grad(),
            predictor: Mlp::new(predictor, seed.wrapping_add(0x9e37_79b9_7f4a_7c15)),
            side_dim,
            joined: Vec::new(),
            grad_encoding: Vec::new(),
            encoded_rows: 0,
        }
    }

    /// Sets the arithmetic of both parts' matrix products.
    pub fn set_precision(&mut self, precision: Precision) {
        self.encoder.set_precision(precision);
        self.predictor.set_precision(precision);
    }

    /// The two parts.
    pub fn parts(&self) -> (&Mlp, &Mlp) {
        (&self.encoder, &self.predictor)
    }

    /// Width of `x`.
    pub fn input_dim(&self) -> usize {
        self.encoder.input_dim()
    }

    /// Width of the side input.
    pub fn side_dim(&self) -> usize {
        self.side_dim
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.predictor.output_dim()
    }

    /// Multiply-adds of one sample's forward pass.
    pub fn forward_macs(&self) -> usize {
        self.encoder.spec().forward_macs() + self.predictor.spec().forward_macs()
    }

    /// Runs the network on `batch` rows of `x` (batch x input) and `side` (batch x side_dim).
    pub fn forward(&mut self, x: &[f32], side: &[f32], batch: usize, mode: Mode) -> &[f32] {
        self.forward_tiled(x, batch, side, batch, mode)
    }

    /// Runs the network on `batch` rows whose inputs repeat: row `r` is
    /// `[encoder(x[r % x_rows]), side[r]]`, `batch` a multiple of `x_rows`. The same numbers
    /// as [`ConcatNet::forward`] on `x` tiled to `batch` rows (BatchNorm statistics included,
    /// see [`Mlp::forward_repeated`]), with the encoder run once per distinct row: the
    /// classifier's negatives that keep their positive's state cost only the predictor.
    ///
    /// # Panics
    /// If `batch` is not a positive multiple of `x_rows`.
    pub fn forward_tiled(
        &mut self,
        x: &[f32],
        x_rows: usize,
        side: &[f32],
        batch: usize,
        mode: Mode,
    ) -> &[f32] {
        assert!(
            x_rows > 0 && batch.is_multiple_of(x_rows),
            "batch {batch} is not a multiple of the {x_rows} encoder rows"
        );
        let e = self.encoder.output_dim();
        let s = self.side_dim;
        let encoding = self
            .encoder
            .forward_repeated(x, x_rows, batch / x_rows, mode);
        self.joined.resize(batch * (e + s), 0.0);
        for ((j, enc), sd) in self
            .joined
            .chunks_exact_mut(e + s)
            .zip(encoding.chunks_exact(e).cycle())
            .zip(side.chunks_exact(s))
        {
            j[..e].copy_from_slice(enc);
            j[e..].copy_from_slice(sd);
        }
        self.encoded_rows = x_rows;
        self.predictor.forward(&self.joined, batch, mode)
    }

    /// Back-propagates the gradient of the output of the last training forward pass. After
    /// [`ConcatNet::forward_tiled`] each distinct encoder row gets the sum of its copies'
    /// gradients (added in row order).
    pub fn backward(&mut self, grad_output: &[f32]) {
        let e = self.encoder.output_dim();
        let s = self.side_dim;
        let g = self.predictor.backward(grad_output);
        let rows = self.encoded_rows;
        self.grad_encoding.resize(rows * e, 0.0);
        for (k, gj) in g.chunks_exact(e + s).enumerate() {
            let ge = &mut self.grad_encoding[(k % rows) * e..(k % rows + 1) * e];
            if k < rows {
                ge.copy_from_slice(&gj[..e]);
            } else {
                for (a, b) in ge.iter_mut().zip(&gj[..e]) {
                    *a += b;
                }
            }
        }
        self.encoder.backward(&self.grad_encoding);
    }
}

impl Params for ConcatNet {
    fn params_and_grads(&mut self) -> Vec<(&mut [f32], &[f32])> {
        let mut out = self.encoder.params_and_grads();
        out.extend(self.predictor.params_and_grads());
        out
    }
}
