//! Adam, as PyTorch's `torch.optim.Adam` (L2 `weight_decay` added to the gradient, which is what
//! the paper's code used) or, with `decoupled`, as `AdamW`.

use rayon::prelude::*;

use super::Params;
use super::kernels::{AdamStep, adam_update};

/// Optimiser settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator guard.
    pub eps: f32,
    /// Weight decay.
    pub weight_decay: f32,
    /// `false`: L2 penalty in the gradient (PyTorch `Adam`); `true`: decoupled (`AdamW`).
    pub decoupled: bool,
}

impl AdamConfig {
    /// PyTorch's defaults with this learning rate and L2 weight decay.
    pub fn new(lr: f32, weight_decay: f32) -> Self {
        AdamConfig {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
            decoupled: false,
        }
    }
}

/// Adam's state for one network.
#[derive(Debug, Clone)]
pub struct Adam {
    config: AdamConfig,
    step: i32,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl Adam {
    /// Fresh state (zero moments) for `net`'s parameters.
    pub fn new(config: AdamConfig, net: &mut impl Params) -> Self {
        let sizes: Vec<usize> = net
            .params_and_grads()
            .iter()
            .map(|(p, _)| p.len())
            .collect();
        Adam {
            config,
            step: 0,
            m: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            v: sizes.iter().map(|&n| vec![0.0; n]).collect(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// Applies one update from the gradients stored in `net`.
    pub fn step(&mut self, net: &mut impl Params) {
        self.step += 1;
        let c = self.config;
        let bias1 = 1.0 - c.beta1.powi(self.step);
        let bias2 = 1.0 - c.beta2.powi(self.step);
        let step_size = c.lr / bias1;
        let inv_sqrt_bias2 = 1.0 / bias2.sqrt();
        let constants = AdamStep {
            step_size,
            inv_sqrt_bias2,
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
            l2: if c.decoupled { 0.0 } else { c.weight_decay },
            decay: if c.decoupled {
                c.lr * c.weight_decay
            } else {
                0.0
            },
        };
        // Element-wise, so any split gives the same numbers; chunks of 64 Ki over the threads.
        const CHUNK: usize = 1 << 16;
        for ((param, grad), (m, v)) in net
            .params_and_grads()
            .into_iter()
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            if param.len() <= CHUNK {
                adam_update(param, grad, m, v, constants);
                continue;
            }
            param
                .par_chunks_mut(CHUNK)
                .zip(grad.par_chunks(CHUNK))
                .zip(m.par_chunks_mut(CHUNK).zip(v.par_chunks_mut(CHUNK)))
                .for_each(|((p, g), (m, v))| adam_update(p, g, m, v, constants));
        }
    }
}
