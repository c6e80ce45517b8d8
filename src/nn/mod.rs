//! A small, fast MLP engine: Linear, BatchNorm1d, ReLU, Tanh; softmax cross-entropy and MSE;
//! Adam. f32, mini-batches of row-major matrices, GEMMs on all cores (the `gemm` crate over
//! rayon), seeded initialisation. Knows nothing of robots.
//!
//! Why not a framework: measured on this machine for a 139-256-256-1 MLP at batch 1024, PyTorch
//! 2.15 CPU ran 260 steps/s, burn 0.22 108-136 (13 minutes to build), candle 0.11 21-62; the
//! networks Sift needs are plain MLPs, and a hand-written engine keeps every step allocation-free
//! and bit-reproducible. See `docs/PERFORMANCE.md` for this engine's figures.
//!
//! Weights are saved as safetensors (PyTorch's tensor names: `<layer>.weight`, `<layer>.bias`,
//! `<layer>.running_mean`, `<layer>.running_var`) with the architecture as JSON in the metadata.

pub mod adam;
#[cfg(target_arch = "x86_64")]
mod amx;
pub mod concat;
pub(crate) mod gemm;
mod kernels;
pub mod loss;
pub mod mlp;

use std::collections::HashMap;

pub use adam::{Adam, AdamConfig};
pub use concat::ConcatNet;
pub use mlp::{LayerSpec, Mlp, MlpSpec, Mode};

use crate::error::{Result, SiftError};

/// The arithmetic of the matrix products (every other pass is f32 either way).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 operands and sums.
    #[default]
    F32,
    /// Mixed precision: operands rounded to bf16 (8 significant bits), products summed in f32, on
    /// Intel AMX tiles; where the CPU has none ([`bf16_available`] false), the same as `F32`.
    Bf16,
}

impl Precision {
    /// What the products will really use on this machine.
    pub fn effective(self) -> Precision {
        if self == Precision::Bf16 && bf16_available() {
            Precision::Bf16
        } else {
            Precision::F32
        }
    }
}

/// Whether this machine runs [`Precision::Bf16`] products (AMX tiles and the kernel's permission).
pub fn bf16_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        amx::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Anything with trainable parameters, for the optimiser.
pub trait Params {
    /// Every trainable parameter with its gradient, in a fixed order.
    fn params_and_grads(&mut self) -> Vec<(&mut [f32], &[f32])>;
}

impl Params for Mlp {
    fn params_and_grads(&mut self) -> Vec<(&mut [f32], &[f32])> {
        Mlp::params_and_grads(self)
    }
}

/// The metadata key holding the architecture JSON inside a safetensors file.
pub const SPEC_METADATA_KEY: &str = "sift_mlp_spec";

fn nn_err(message: impl std::fmt::Display) -> SiftError {
    SiftError::InvalidArgument(format!("network weights: {message}"))
}

/// Serialises a network's tensors and architecture to safetensors bytes.
pub fn to_safetensors(net: &Mlp) -> Result<Vec<u8>> {
    let tensors = net.named_tensors();
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .into_iter()
        .map(|(name, shape, data)| {
            (
                name,
                shape,
                data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(name, shape, data)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), data)
                .map(|view| (name.clone(), view))
                .map_err(nn_err)
        })
        .collect::<Result<Vec<_>>>()?;
    let spec = serde_json::to_string(net.spec()).map_err(nn_err)?;
    let metadata = HashMap::from([(SPEC_METADATA_KEY.to_string(), spec)]);
    safetensors::serialize(views, Some(metadata)).map_err(nn_err)
}

/// Rebuilds a network from safetensors bytes written by [`to_safetensors`].
pub fn from_safetensors(bytes: &[u8]) -> Result<Mlp> {
    let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes).map_err(nn_err)?;
    let spec_json = metadata
        .metadata()
        .as_ref()
        .and_then(|m| m.get(SPEC_METADATA_KEY))
        .ok_or_else(|| nn_err(format!("no '{SPEC_METADATA_KEY}' in the metadata")))?;
    let spec: MlpSpec = serde_json::from_str(spec_json).map_err(nn_err)?;
    let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(nn_err)?;
    let mut net = Mlp::new(&spec, 0);
    let names: Vec<(String, Vec<usize>)> = net
        .named_tensors()
        .into_iter()
        .map(|(n, s, _)| (n, s))
        .collect();
    for (name, shape) in names {
        let view = tensors
            .tensor(&name)
            .map_err(|e| nn_err(format!("{name}: {e}")))?;
        if view.dtype() != safetensors::Dtype::F32 || view.shape() != shape.as_slice() {
            return Err(nn_err(format!(
                "{name}: {:?} {:?}, expected F32 {shape:?}",
                view.dtype(),
                view.shape()
            )));
        }
        let target = net
            .tensor_mut(&name)
            .ok_or_else(|| nn_err(format!("{name}: no such tensor")))?;
        for (t, b) in target.iter_mut().zip(view.data().chunks_exact(4)) {
            *t = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
    }
    Ok(net)
}

#[cfg(test)]
mod tests;

/// Runs `work` on a thread of rayon's pool and waits for it.
///
/// Why: a training loop makes dozens of parallel passes a step. Started from a thread outside the
/// pool, each pass is handed to the pool while the caller sleeps, then the caller is woken: two
/// context switches a pass (a fifth of a step on 2 cores). From a pool thread, the thread works on
/// its own pass and the other workers steal from it.
pub fn on_worker_thread<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| work())
}

/// Runs `work` (one training step) on this pool thread while the other pool threads stay awake
/// to help: one first runs `side` (the next batch's assembly), then every other thread polls
/// the pool for `work`'s parallel pieces until `work` returns. Returns `work`'s result.
///
/// Why: a step makes dozens of parallel passes with short serial stretches between them (a
/// loss, a column reduction, the small f32 products). In each stretch an idle rayon worker goes
/// to sleep after about 35 µs of spinning and must be woken by a futex for the next pass:
/// `perf` put 15-18 % of a filter turn in the scheduler and the run used 157 % of 200 % CPU.
/// A helper that keeps polling (`rayon::yield_now`) takes the next pass at once. A helper gives
/// up after [`HELPER_IDLE_LIMIT`] without work, so that helpers of several trainings sharing the
/// pool can never wait on one another for long; the result never depends on who ran what.
pub fn step_with_helpers<R: Send>(
    work: impl FnOnce() -> R + Send,
    side: impl FnOnce() + Send,
) -> R {
    use std::sync::atomic::{AtomicBool, Ordering};
    let done = AtomicBool::new(false);
    let helpers = rayon::current_num_threads().saturating_sub(1).max(1);
    rayon::scope(|s| {
        // The thread that runs the step (a pool thread even when called from outside the pool).
        let owner = rayon::current_thread_index();
        let done = &done;
        s.spawn(move |_| {
            side();
            help_until(done, owner);
        });
        for _ in 1..helpers {
            s.spawn(move |_| help_until(done, owner));
        }
        let r = work();
        done.store(true, Ordering::Release);
        r
    })
}

/// How long a helper of [`step_with_helpers`] polls without finding work before it returns.
pub const HELPER_IDLE_LIMIT: std::time::Duration = std::time::Duration::from_millis(2);

/// Executes pool work until `done` or [`HELPER_IDLE_LIMIT`] without any; returns at once on the
/// thread that runs the step itself (it may pick a helper up while it waits inside the step).
fn help_until(done: &std::sync::atomic::AtomicBool, owner: Option<usize>) {
    use std::sync::atomic::Ordering;
    if rayon::current_thread_index() == owner {
        return;
    }
    let mut idle_since: Option<std::time::Instant> = None;
    let mut idle_polls = 0u32;
    while !done.load(Ordering::Acquire) {
        match rayon::yield_now() {
            Some(rayon::Yield::Executed) => {
                idle_since = None;
                idle_polls = 0;
            }
            Some(rayon::Yield::Idle) => {
                // The clock only every 64 empty polls (reading it costs more than a poll).
                idle_polls = idle_polls.wrapping_add(1);
                if idle_polls.is_multiple_of(64) {
                    let since = *idle_since.get_or_insert_with(std::time::Instant::now);
                    if since.elapsed() > HELPER_IDLE_LIMIT {
                        return;
                    }
                }
                std::hint::spin_loop();
            }
            None => return,
        }
    }
}

/// Makes this thread and every rayon worker flush denormal floats to zero (x86-64 MXCSR FTZ and
/// DAZ bits; a no-op elsewhere).
///
/// Why: once a classifier saturates, softmax gradients become tiny and, multiplied through ten
/// layers, denormal; x86 cores take a microcode assist on each denormal operand, and a filter turn
/// on 2.8 M transitions slowed down several times over (docs/PERFORMANCE.md). Values that small
/// carry no information for training. The setting is per thread and stays for the process.
pub fn flush_denormals() {
    fn set_this_thread() {
        #[cfg(target_arch = "x86_64")]
        {
            const FTZ_DAZ: u32 = 0x8040;
            let mut csr: u32 = 0;
            // SAFETY: stmxcsr / ldmxcsr read and write this thread's SSE control register; setting
            // FTZ (bit 15) and DAZ (bit 6) only changes how denormal floats round, never memory.
            #[allow(unsafe_code)]
            unsafe {
                std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack));
                csr |= FTZ_DAZ;
                std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, readonly));
            }
        }
    }
    set_this_thread();
    rayon::broadcast(|_| set_this_thread());
}
