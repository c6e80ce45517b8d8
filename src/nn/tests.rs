//! Finite-difference gradient checks of every layer and loss, determinism, save/load.

use super::loss::{mse, softmax_cross_entropy};
use super::*;

/// A deterministic pseudo-random vector in [-1, 1).
fn data(n: usize, seed: u32) -> Vec<f32> {
    let mut x = seed.wrapping_mul(2_654_435_761).wrapping_add(12345);
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as f32 / u32::MAX as f32) * 2.0 - 1.0
        })
        .collect()
}

enum Loss {
    Mse(Vec<f32>),
    CrossEntropy(Vec<u8>),
}

fn loss_and_grad(net: &mut Mlp, x: &[f32], batch: usize, loss: &Loss) -> (f64, Vec<f32>) {
    let out = net.forward(x, batch, Mode::Train).to_vec();
    let mut g = vec![0.0; out.len()];
    let l = match loss {
        Loss::Mse(t) => mse(&out, t, &mut g),
        Loss::CrossEntropy(labels) => softmax_cross_entropy(&out, labels, net.output_dim(), &mut g),
    };
    (f64::from(l), g)
}

/// Compares the analytic gradients of every parameter and of the input with central
/// differences of the loss.
fn gradient_check(spec: MlpSpec, batch: usize, loss: Loss) {
    let mut net = Mlp::new(&spec, 7);
    let x = data(batch * spec.input_dim(), 3);
    let (_, g) = loss_and_grad(&mut net, &x, batch, &loss);
    let grad_x = net.backward(&g).to_vec();
    let analytic: Vec<Vec<f32>> = net
        .params_and_grads()
        .iter()
        .map(|(_, g)| g.to_vec())
        .collect();
    let h = 1e-3f32;
    let mut worst = 0.0f64;
    let mut check = |what: String, a: f32, plus: f64, minus: f64| {
        let numeric = (plus - minus) / (2.0 * f64::from(h));
        // The 2e-3 floor is the f32 noise of a central difference with h = 1e-3 on a loss of
        // order 1 (about 3e-5 absolute), so tiny gradients are compared absolutely.
        let err = (f64::from(a) - numeric).abs() / (2e-3 + numeric.abs().max(f64::from(a).abs()));
        if err > 2e-2 {
            eprintln!("{what}: analytic {a}, numeric {numeric}");
        }
        worst = worst.max(err);
    };
    for (p, grads) in analytic.iter().enumerate() {
        for i in (0..grads.len()).step_by((grads.len() / 17).max(1)) {
            let probe = |delta: f32| {
                let mut n = net.clone();
                n.params_and_grads()[p].0[i] += delta;
                loss_and_grad(&mut n, &x, batch, &loss).0
            };
            let (plus, minus) = (probe(h), probe(-h));
            check(format!("param {p}[{i}]"), grads[i], plus, minus);
        }
    }
    for i in (0..x.len()).step_by((x.len() / 23).max(1)) {
        let probe = |delta: f32| {
            let mut xp = x.clone();
            xp[i] += delta;
            loss_and_grad(&mut net.clone(), &xp, batch, &loss).0
        };
        let (plus, minus) = (probe(h), probe(-h));
        check(format!("input[{i}]"), grad_x[i], plus, minus);
    }
    assert!(worst < 2e-2, "worst relative gradient error {worst}");
}

#[test]
fn linear_with_mse() {
    let spec = MlpSpec {
        layers: vec![LayerSpec::Linear {
            in_dim: 5,
            out_dim: 3,
        }],
    };
    gradient_check(spec, 4, Loss::Mse(data(12, 9)));
}

#[test]
fn relu_and_tanh() {
    let spec = MlpSpec {
        layers: vec![
            LayerSpec::Linear {
                in_dim: 6,
                out_dim: 8,
            },
            LayerSpec::Relu,
            LayerSpec::Linear {
                in_dim: 8,
                out_dim: 3,
            },
            LayerSpec::Tanh { scale: 0.397 },
        ],
    };
    gradient_check(
        spec,
        5,
        Loss::Mse(data(15, 4).iter().map(|v| v * 0.3).collect()),
    );
}

#[test]
fn batch_norm_in_training_mode() {
    let spec = MlpSpec {
        layers: vec![
            LayerSpec::Linear {
                in_dim: 4,
                out_dim: 6,
            },
            LayerSpec::BatchNorm { dim: 6 },
            LayerSpec::Linear {
                in_dim: 6,
                out_dim: 2,
            },
        ],
    };
    gradient_check(spec, 8, Loss::Mse(data(16, 5)));
}

#[test]
fn the_full_stack_with_cross_entropy() {
    let spec = MlpSpec::mlp(7, &[12, 10], 2, None);
    gradient_check(spec, 9, Loss::CrossEntropy(vec![0, 1, 1, 0, 1, 0, 0, 1, 1]));
}

#[test]
fn cross_entropy_is_stable_for_large_logits() {
    let logits = [1000.0f32, -1000.0, -500.0, 500.0];
    let mut g = [0.0; 4];
    let loss = softmax_cross_entropy(&logits, &[0, 1], 2, &mut g);
    assert!(loss.is_finite() && loss.abs() < 1e-6);
    assert!(g.iter().all(|v| v.is_finite()));
    let loss = softmax_cross_entropy(&logits, &[1, 0], 2, &mut g);
    assert!((loss - 1500.0).abs() < 1e-2, "{loss}");
}

#[test]
fn eval_mode_uses_running_statistics() {
    let spec = MlpSpec {
        layers: vec![LayerSpec::BatchNorm { dim: 3 }],
    };
    let mut net = Mlp::new(&spec, 1);
    let x = [1.0, 2.0, 3.0, 3.0, 4.0, 5.0];
    net.forward(&x, 2, Mode::Train);
    // Running mean moved 10% of the way to the batch mean (2, 3, 4).
    let eval = net.forward(&[2.0, 3.0, 4.0], 1, Mode::Eval).to_vec();
    let rm = [0.2f32, 0.3, 0.4];
    // Unbiased batch variance is 2; running var = 0.9 + 0.2 = 1.1.
    for j in 0..3 {
        let expected = ([2.0f32, 3.0, 4.0][j] - rm[j]) / (1.1f32 + 1e-5).sqrt();
        assert!((eval[j] - expected).abs() < 1e-5);
    }
}

fn train_a_few_steps(seed: u64) -> Vec<u8> {
    train_steps(seed, 11, &[32, 16], 64, 20, Precision::F32)
}

/// The weights after `steps` Adam steps of a classifier `input`-`hidden`-2 on fixed data.
fn train_steps(
    seed: u64,
    input: usize,
    hidden: &[usize],
    batch: usize,
    steps: usize,
    precision: Precision,
) -> Vec<u8> {
    let spec = MlpSpec::mlp(input, hidden, 2, None);
    let mut net = Mlp::new(&spec, seed);
    net.set_precision(precision);
    let mut adam = Adam::new(AdamConfig::new(1e-3, 3e-3), &mut net);
    let x = data(batch * input, 1);
    let labels: Vec<u8> = (0..batch).map(|i| u8::from(x[i * input] > 0.0)).collect();
    let mut g = vec![0.0; batch * 2];
    for _ in 0..steps {
        // As the training loops run a step: with helpers polling the pool (several trainings
        // side by side then also test that their helpers never wait on each other for good).
        step_with_helpers(
            || {
                let out = net.forward(&x, batch, Mode::Train).to_vec();
                softmax_cross_entropy(&out, &labels, 2, &mut g);
                net.backward(&g);
                adam.step(&mut net);
            },
            || {},
        );
    }
    to_safetensors(&net).unwrap()
}

#[test]
fn a_seeded_training_run_is_bit_identical() {
    assert_eq!(train_a_few_steps(42), train_a_few_steps(42));
    assert_ne!(train_a_few_steps(42), train_a_few_steps(43));
}

#[test]
fn training_reduces_the_loss() {
    let spec = MlpSpec::mlp(11, &[32, 16], 2, None);
    let mut net = Mlp::new(&spec, 5);
    let mut adam = Adam::new(AdamConfig::new(1e-2, 0.0), &mut net);
    let batch = 128;
    let x = data(batch * 11, 2);
    let labels: Vec<u8> = (0..batch)
        .map(|i| u8::from(x[i * 11] * x[i * 11 + 1] > 0.0))
        .collect();
    let mut g = vec![0.0; batch * 2];
    let mut first = 0.0;
    let mut last = 0.0;
    for step in 0..300 {
        let out = net.forward(&x, batch, Mode::Train).to_vec();
        last = softmax_cross_entropy(&out, &labels, 2, &mut g);
        if step == 0 {
            first = last;
        }
        net.backward(&g);
        adam.step(&mut net);
    }
    assert!(last < 0.2 * first, "{first} -> {last}");
}

#[test]
fn weights_round_trip_through_safetensors() {
    let spec = MlpSpec::mlp(9, &[16, 8], 4, Some(0.397));
    let mut net = Mlp::new(&spec, 11);
    let x = data(3 * 9, 8);
    net.forward(&x, 3, Mode::Train);
    let bytes = to_safetensors(&net).unwrap();
    let mut back = from_safetensors(&bytes).unwrap();
    assert_eq!(back.spec(), net.spec());
    let a = net.forward(&x, 3, Mode::Eval).to_vec();
    let b = back.forward(&x, 3, Mode::Eval).to_vec();
    assert_eq!(a, b);
    assert!(from_safetensors(&bytes[..bytes.len() / 2]).is_err());
}

#[test]
fn the_concatenated_network_passes_its_gradient_check() {
    let encoder = MlpSpec::mlp(6, &[10], 4, None);
    let predictor = MlpSpec::mlp(4 + 3, &[8], 2, None);
    // Seed chosen so that no pre-activation sits within the finite-difference step of a ReLU kink
    // (seed 21 has one, where a central difference is not a derivative).
    let mut net = ConcatNet::new(&encoder, 3, &predictor, 22);
    let batch = 6;
    let x = data(batch * 6, 1);
    let side = data(batch * 3, 2);
    let labels: Vec<u8> = (0..batch as u8).map(|i| i % 2).collect();
    let loss = |n: &mut ConcatNet, x: &[f32], side: &[f32]| {
        let out = n.forward(x, side, batch, Mode::Train).to_vec();
        let mut g = vec![0.0; out.len()];
        let l = softmax_cross_entropy(&out, &labels, 2, &mut g);
        (f64::from(l), g)
    };
    let (loss0, g) = loss(&mut net, &x, &side);
    net.backward(&g);
    let analytic: Vec<Vec<f32>> = net
        .params_and_grads()
        .iter()
        .map(|(_, g)| g.to_vec())
        .collect();
    let h = 1e-3f32;
    // The loss is an f32: a central difference cannot resolve a derivative below a few of its
    // ulps over 2h (about 1e-4 here), and the last ulp depends on the CPU's summation order
    // (AVX-512 or AVX2 kernels), so a gradient within that of the difference agrees.
    let resolution = 4.0 * f64::from(f32::EPSILON) * loss0.abs() / (2.0 * f64::from(h));
    let mut worst = 0.0f64;
    for (p, grads) in analytic.iter().enumerate() {
        for i in (0..grads.len()).step_by((grads.len() / 7).max(1)) {
            let probe = |delta: f32| {
                let mut n = net.clone();
                n.params_and_grads()[p].0[i] += delta;
                loss(&mut n, &x, &side).0
            };
            let numeric = (probe(h) - probe(-h)) / (2.0 * f64::from(h));
            let a = f64::from(grads[i]);
            if (a - numeric).abs() <= resolution {
                continue;
            }
            let err = (a - numeric).abs() / (2e-3 + numeric.abs().max(a.abs()));
            if err > 2e-2 {
                eprintln!("param {p}[{i}]: analytic {a}, numeric {numeric}");
            }
            worst = worst.max(err);
        }
    }
    assert!(worst < 2e-2, "worst relative gradient error {worst}");
}

#[test]
fn a_tiled_forward_equals_the_forward_of_the_tiled_rows() {
    // The filter's paired negatives: encoder rows repeat, so the encoder runs on the distinct
    // rows only. Outputs, every gradient and BatchNorm's running statistics must be those of
    // the explicitly tiled batch (up to the order of f32 sums).
    let encoder = MlpSpec::mlp(6, &[10], 4, None);
    let predictor = MlpSpec::mlp(4 + 3, &[8], 2, None);
    for (x_rows, batch) in [(6, 12), (4, 12), (5, 5)] {
        let mut tiled = ConcatNet::new(&encoder, 3, &predictor, 5);
        let mut full = tiled.clone();
        let x = data(x_rows * 6, 1);
        let side = data(batch * 3, 2);
        let labels: Vec<u8> = (0..batch).map(|i| u8::from(i % 3 == 0)).collect();
        let x_full: Vec<f32> = x.iter().copied().cycle().take(batch * 6).collect();
        let mut grads = Vec::new();
        let mut outputs = Vec::new();
        for (net, tile) in [(&mut tiled, true), (&mut full, false)] {
            let out = if tile {
                net.forward_tiled(&x, x_rows, &side, batch, Mode::Train)
            } else {
                net.forward(&x_full, &side, batch, Mode::Train)
            }
            .to_vec();
            let mut g = vec![0.0; out.len()];
            softmax_cross_entropy(&out, &labels, 2, &mut g);
            net.backward(&g);
            outputs.push(out);
            let mut all: Vec<f32> = net
                .params_and_grads()
                .iter()
                .flat_map(|(_, g)| g.to_vec())
                .collect();
            for (name, _, t) in net.parts().0.named_tensors() {
                if name.contains("running") {
                    all.extend_from_slice(t);
                }
            }
            grads.push(all);
        }
        assert!(
            relative_l2(&outputs[0], &outputs[1]) < 1e-6,
            "outputs {x_rows}/{batch}"
        );
        assert_eq!(grads[0].len(), grads[1].len());
        let err = relative_l2(&grads[0], &grads[1]);
        assert!(
            err < 1e-5,
            "gradients and running statistics {x_rows}/{batch}: {err}"
        );
        assert!(grads[0].iter().any(|g| *g != 0.0));
    }
}

#[test]
#[cfg(target_arch = "x86_64")]
fn denormals_are_flushed_once_asked() {
    flush_denormals();
    let tiny = std::hint::black_box(f32::MIN_POSITIVE);
    let half = std::hint::black_box(0.5f32);
    // Without flush-to-zero this is the denormal 5.9e-39.
    assert_eq!(tiny * half, 0.0);
    // On a rayon worker too.
    let on_worker = rayon::broadcast(|_| std::hint::black_box(f32::MIN_POSITIVE) * half);
    assert!(on_worker.iter().all(|&v| v == 0.0));
}

#[test]
fn folding_batchnorm_keeps_the_eval_function() {
    let spec = MlpSpec::mlp(7, &[16, 8], 3, Some(0.397));
    let mut net = Mlp::new(&spec, 3);
    let mut adam = Adam::new(AdamConfig::new(1e-2, 0.0), &mut net);
    // Train a little so that gamma, beta and the running statistics are not the identity.
    let x = data(64 * 7, 4);
    let t: Vec<f32> = data(64 * 3, 5).iter().map(|v| v * 0.3).collect();
    let mut g = vec![0.0; 64 * 3];
    for _ in 0..20 {
        let out = net.forward(&x, 64, Mode::Train).to_vec();
        mse(&out, &t, &mut g);
        net.backward(&g);
        adam.step(&mut net);
    }
    let mut folded = net.fold_batchnorm();
    assert!(
        !folded
            .spec()
            .layers
            .iter()
            .any(|l| matches!(l, LayerSpec::BatchNorm { .. }))
    );
    assert_eq!(folded.spec().layers.len(), spec.layers.len() - 2);
    let probe = data(5 * 7, 6);
    let a = net.forward(&probe, 5, Mode::Eval).to_vec();
    let b = folded.forward(&probe, 5, Mode::Eval).to_vec();
    let worst = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "folded differs by {worst}");
    // And the folded net survives a save/load.
    let mut back = from_safetensors(&to_safetensors(&folded).unwrap()).unwrap();
    assert_eq!(back.forward(&probe, 5, Mode::Eval), &b[..]);
}

/// Parameter gradients of one training step of a network wide enough for the bf16 products
/// (every product of its hidden layers has all dimensions >= 32).
fn wide_gradients(precision: Precision) -> (Vec<f32>, Vec<f32>) {
    let spec = MlpSpec::mlp(64, &[96, 64], 40, None);
    let mut net = Mlp::new(&spec, 11);
    net.set_precision(precision);
    let batch = 128;
    let x = data(batch * 64, 5);
    let target = data(batch * 40, 6);
    let (_, g) = loss_and_grad(&mut net, &x, batch, &Loss::Mse(target));
    let out = net.forward(&x, batch, Mode::Train).to_vec();
    net.backward(&g);
    let grads = net
        .params_and_grads()
        .into_iter()
        .flat_map(|(_, g)| g.to_vec())
        .collect();
    (out, grads)
}

fn relative_l2(a: &[f32], b: &[f32]) -> f64 {
    let diff: f64 = a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum();
    let norm: f64 = b.iter().map(|y| f64::from(*y).powi(2)).sum();
    (diff / norm.max(1e-30)).sqrt()
}

#[test]
fn bf16_products_give_the_f32_outputs_and_gradients_to_bf16_accuracy() {
    let (out32, grad32) = wide_gradients(Precision::F32);
    let (out16, grad16) = wide_gradients(Precision::Bf16);
    if !bf16_available() {
        #[cfg(target_arch = "x86_64")]
        crate::testing::skip(
            "no AMX here, Bf16 runs as F32",
            crate::nn::amx::tests::amx_prerequisite(),
        );
        assert_eq!(grad16, grad32);
        return;
    }
    // Operands rounded to 8 significant bits (relative 2^-9 = 0.2 %) through three layers.
    let (e_out, e_grad) = (relative_l2(&out16, &out32), relative_l2(&grad16, &grad32));
    assert!(e_out < 1e-2, "outputs differ by {e_out}");
    assert!(e_grad < 3e-2, "gradients differ by {e_grad}");
    // ...and they do differ: the products really ran in bf16.
    assert!(e_grad > 1e-5, "gradients identical: bf16 path not taken");
}

/// A run wide enough for the bf16 products (all dimensions >= 32).
fn bf16_run() -> Vec<u8> {
    train_steps(3, 64, &[96, 64], 128, 10, Precision::Bf16)
}

#[test]
fn a_seeded_bf16_training_run_is_bit_identical() {
    assert_eq!(bf16_run(), bf16_run());
}

#[test]
fn trainings_side_by_side_on_the_pool_give_the_same_weights() {
    // Pool workers waiting in one network's product steal another's (the app trains a filter
    // while a BC job runs): each must still get its own packing buffers and the same numbers.
    let alone = on_worker_thread(bf16_run);
    let together: Vec<Vec<u8>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|_| {
                s.spawn(|| {
                    (0..3)
                        .map(|_| on_worker_thread(bf16_run))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    assert_eq!(together.len(), 24);
    assert!(together.iter().all(|w| *w == alone));
}
