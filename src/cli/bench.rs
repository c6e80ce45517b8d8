//! `sift bench`: benchmarks that write their figures as one JSON line (never timed tests).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use serde::Serialize;

use super::common::PrecisionArg;
use sift::dataset::{RowSource, Tiled};
use sift::formats::{self, ReadOptions, WriteOptions};

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Tile a dataset's episodes to N transitions and write it with Sift's v1 writer.
    Tile(TileArgs),
    /// Load every array of a dataset in full (default clip) and report throughput and peak RSS.
    Load(LoadArgs),
    /// Time the x3 symmetry augmentation of a loaded dataset, excluding IO.
    Augment(LoadArgs),
    /// Training and inference samples/s of the filter's classifier and the BC network.
    Nn(NnArgs),
    /// The app's theta-change path: selection, histograms and summary for N episodes.
    Select(SelectArgs),
    /// Export every (or every other) episode of a dataset and report MB/s written.
    Export(ExportBenchArgs),
    /// A simulated analyst labels the review queue from ground truth, K a round, and the
    /// filter retrains: one JSON line a round (accuracy against labels, queue or random order).
    Review(super::review_bench::ReviewBenchArgs),
    /// Seeded corruption campaign against every reader; counts outcomes, fails on a panic or crash.
    Corrupt(super::corrupt::CorruptArgs),
}

/// Arguments of `sift bench select`.
#[derive(Debug, Args)]
pub struct SelectArgs {
    /// Number of synthetic episodes.
    #[arg(long, default_value_t = 5000)]
    episodes: usize,
    /// theta changes to time.
    #[arg(long, default_value_t = 2000)]
    changes: usize,
}

/// Arguments of `sift bench export`.
#[derive(Debug, Args)]
pub struct ExportBenchArgs {
    /// The source dataset.
    dataset: PathBuf,
    /// The target (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "zarr")]
    format: super::common::FormatArg,
    /// x3 with the rotated copies.
    #[arg(long)]
    augment: bool,
    /// Export every other episode instead of all (a real selection, not a contiguous copy).
    #[arg(long)]
    half: bool,
}

#[derive(Serialize)]
struct SelectReport {
    episodes: usize,
    changes: usize,
    median_us: f64,
    p99_us: f64,
    max_us: f64,
}

#[derive(Serialize)]
struct ExportReport {
    format: &'static str,
    augment: bool,
    episodes: usize,
    transitions: usize,
    raw_bytes: usize,
    seconds: f64,
    raw_mb_per_s: f64,
    out_bytes: u64,
    threads: usize,
}

fn bench_select(args: &SelectArgs) -> SelectReport {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let n = args.episodes.max(1);
    let expert: Vec<bool> = (0..n).map(|_| rng.random_bool(0.4)).collect();
    let returns: Vec<f64> = expert
        .iter()
        .map(|&e| {
            if e {
                rng.random_range(600.0..750.0)
            } else {
                rng.random_range(0.0..700.0)
            }
        })
        .collect();
    let lens = vec![750; n];
    let confidence: Vec<f64> = expert
        .iter()
        .map(|&e| {
            if e {
                rng.random_range(0.8..1.0)
            } else {
                rng.random_range(0.0..0.9)
            }
        })
        .collect();
    let columns = sift::selection::EpisodeColumns {
        returns: &returns,
        lens: &lens,
        confidence: Some(&confidence),
        axis: sift::selection::ScoreAxis::Linear,
        expert: Some(&expert),
    };
    let mut overrides = sift::selection::Overrides::new();
    for i in (0..n).step_by(97) {
        overrides.insert(i, i % 2 == 0);
    }
    let mut view = sift::selection::SelectionView::default();
    view.update(&columns, 0.5, &overrides);
    let mut times_us: Vec<f64> = (0..args.changes.max(1))
        .map(|k| {
            let theta = (k as f64 * 0.618_033_988_7).fract();
            let t0 = Instant::now();
            view.update(&columns, theta, &overrides);
            std::hint::black_box(&view);
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times_us.sort_by(f64::total_cmp);
    let at = |q: f64| times_us[((times_us.len() - 1) as f64 * q) as usize];
    SelectReport {
        episodes: n,
        changes: times_us.len(),
        median_us: at(0.5),
        p99_us: at(0.99),
        max_us: at(1.0),
    }
}

/// Arguments of `sift bench nn`.
#[derive(Debug, Args)]
pub struct NnArgs {
    /// Mini-batch size.
    #[arg(long, default_value_t = 1024)]
    batch: usize,
    /// Observation width (139 = lift, 97 = push).
    #[arg(long, default_value_t = 139)]
    obs_dim: usize,
    /// Seconds to run each measurement.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Arithmetic of the matrix products: f32, or bf16 operands with f32 sums (AMX).
    #[arg(long, value_enum, default_value_t = PrecisionArg::Bf16)]
    precision: PrecisionArg,
}

#[derive(Serialize)]
struct NnReport {
    net: &'static str,
    /// What the products really used here.
    precision: sift::nn::Precision,
    batch: usize,
    train_steps_per_s: f64,
    train_samples_per_s: f64,
    /// None where inference is another row's (the paired classifier scores unpaired).
    infer_samples_per_s: Option<f64>,
    forward_macs_per_sample: usize,
    threads: usize,
}

/// Repeats `step` for about `seconds` after 3 warm-up calls; returns calls per second.
fn rate(seconds: f64, mut step: impl FnMut()) -> f64 {
    for _ in 0..3 {
        step();
    }
    let t0 = Instant::now();
    let mut n = 0u64;
    while t0.elapsed().as_secs_f64() < seconds {
        step();
        n += 1;
    }
    n as f64 / t0.elapsed().as_secs_f64()
}

/// [`rate`] of a training step, run as the training loops run one (`nn::step_with_helpers`).
fn train_rate(seconds: f64, mut step: impl FnMut() + Send) -> f64 {
    rate(seconds, || sift::nn::step_with_helpers(&mut step, || {}))
}

fn bench_nn(args: &NnArgs) -> Vec<NnReport> {
    use sift::nn::{Adam, AdamConfig, ConcatNet, Mlp, MlpSpec, Mode, loss};
    let b = args.batch;
    let d = args.obs_dim;
    let pseudo = |n: usize, k: u32| -> Vec<f32> {
        (0..n)
            .map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ k) % 2000) as f32 / 1000.0 - 1.0)
            .collect()
    };
    let x = pseudo(b * d, 1);
    let side = pseudo(b * 9, 2);
    let labels: Vec<u8> = (0..b).map(|i| (i % 2) as u8).collect();
    let targets: Vec<f32> = pseudo(b * 9, 3).iter().map(|v| v * 0.3).collect();
    let threads = rayon::current_num_threads();
    let precision = sift::nn::Precision::from(args.precision).effective();
    let mut reports = Vec::new();

    // The filter's classifier: state encoder 512-512-256-128-18, action concatenated,
    // predictor 128-128-2, BatchNorm + ReLU, softmax cross-entropy, Adam(1e-3, wd 3e-3).
    let encoder = MlpSpec::mlp(d, &[512, 512, 256, 128], 18, None);
    let predictor = MlpSpec::mlp(18 + 9, &[128, 128], 2, None);
    let mut net = ConcatNet::new(&encoder, 9, &predictor, 0);
    net.set_precision(precision);
    let mut adam = Adam::new(AdamConfig::new(1e-3, 3e-3), &mut net);
    let mut g = vec![0.0; b * 2];
    let train = train_rate(args.seconds, || {
        let out = net.forward(&x, &side, b, Mode::Train).to_vec();
        loss::softmax_cross_entropy(&out, &labels, 2, &mut g);
        net.backward(&g);
        adam.step(&mut net);
    });
    let infer = rate(args.seconds, || {
        net.forward(&x, &side, b, Mode::Eval);
    });
    reports.push(NnReport {
        net: "classifier",
        precision,
        batch: b,
        train_steps_per_s: train,
        train_samples_per_s: train * b as f64,
        infer_samples_per_s: Some(infer * b as f64),
        forward_macs_per_sample: net.forward_macs(),
        threads,
    });

    // The same classifier as the filter trains it by default: the negatives keep their
    // positive's state, so the encoder runs on the b / 2 distinct states of the batch.
    let mut net = ConcatNet::new(&encoder, 9, &predictor, 0);
    net.set_precision(precision);
    let mut adam = Adam::new(AdamConfig::new(1e-3, 3e-3), &mut net);
    let half = (b / 2).max(1);
    let train = train_rate(args.seconds, || {
        let out = net
            .forward_tiled(&x[..half * d], half, &side, 2 * half, Mode::Train)
            .to_vec();
        let g = &mut g[..4 * half];
        loss::softmax_cross_entropy(&out, &labels[..2 * half], 2, g);
        net.backward(g);
        adam.step(&mut net);
    });
    reports.push(NnReport {
        net: "classifier-paired",
        precision,
        batch: 2 * half,
        train_steps_per_s: train,
        train_samples_per_s: train * (2 * half) as f64,
        infer_samples_per_s: None,
        forward_macs_per_sample: net.forward_macs(),
        threads,
    });

    // The BC network: obs -> 512-512-256-128 -> 9, tanh x 0.397, MSE.
    for (name, spec) in [
        ("bc", MlpSpec::mlp(d, &[512, 512, 256, 128], 9, Some(0.397))),
        ("mlp-139-256-256-1", MlpSpec::mlp(d, &[256, 256], 1, None)),
    ] {
        let out_dim = spec.output_dim();
        let t = &targets[..b * out_dim];
        let mut net = Mlp::new(&spec, 0).without_input_grad();
        net.set_precision(precision);
        let mut adam = Adam::new(AdamConfig::new(1e-3, 0.0), &mut net);
        let mut g = vec![0.0; b * out_dim];
        let train = train_rate(args.seconds, || {
            let out = net.forward(&x, b, Mode::Train).to_vec();
            loss::mse(&out, t, &mut g);
            net.backward(&g);
            adam.step(&mut net);
        });
        let infer = rate(args.seconds, || {
            net.forward(&x, b, Mode::Eval);
        });
        reports.push(NnReport {
            net: name,
            precision,
            batch: b,
            train_steps_per_s: train,
            train_samples_per_s: train * b as f64,
            infer_samples_per_s: Some(infer * b as f64),
            forward_macs_per_sample: spec.forward_macs(),
            threads,
        });
    }
    reports
}

/// Arguments of `sift bench tile`.
#[derive(Debug, Args)]
pub struct TileArgs {
    /// The dataset whose episodes are repeated.
    src: PathBuf,
    /// At least this many transitions (whole episodes): push 2800000, lift 3600000.
    #[arg(long)]
    transitions: usize,
    /// Target `.zarr`.
    #[arg(long)]
    out: PathBuf,
    /// Replace the target if it exists.
    #[arg(long)]
    force: bool,
}

/// Arguments of `sift bench load`.
#[derive(Debug, Args)]
pub struct LoadArgs {
    /// The dataset.
    dataset: PathBuf,
}

fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

#[derive(Serialize)]
struct TileReport {
    seconds: f64,
    n_transitions: usize,
    n_episodes: usize,
    raw_bytes: usize,
    gb_per_s: f64,
    out_bytes: u64,
}

#[derive(Serialize)]
struct AugmentReport {
    n_transitions_in: usize,
    out_bytes: usize,
    /// Rotating every output row into reused chunk buffers, as the streaming writer does.
    streaming_seconds: f64,
    streaming_gb_per_s: f64,
    /// Materialising the whole x3 dataset in memory (`symmetry::augment`), allocation included.
    in_memory_seconds: f64,
    in_memory_gb_per_s: f64,
    threads: usize,
}

#[derive(Serialize)]
struct LoadReport {
    seconds: f64,
    bytes: usize,
    gb_per_s: f64,
    obs_bytes: usize,
    obs_gb_per_s: f64,
    peak_rss_bytes: Option<u64>,
    in_memory_bytes: usize,
    rss_ratio: Option<f64>,
    n_transitions: usize,
    obs_dim: usize,
    threads: usize,
}

fn dir_size(path: &std::path::Path) -> u64 {
    std::fs::read_dir(path)
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// Runs a benchmark.
pub fn run(cmd: &BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Corrupt(args) => return super::corrupt::run(args),
        BenchCommand::Review(args) => return super::review_bench::run(args),
        BenchCommand::Tile(args) => {
            let src = formats::read(&args.src, &ReadOptions::default())?;
            let tiled = Tiled::to_transitions(&src, args.transitions);
            let labels = super::common::labels_for(&args.src, None)?;
            if labels.is_some() {
                super::common::refuse_labels_beside(&args.out, args.force)?;
            }
            let t0 = Instant::now();
            super::common::write_v1_with_bar(
                &tiled,
                &args.out,
                &WriteOptions::default(),
                args.force,
                "tiling",
            )
            .with_context(|| format!("tiling {} to {}", args.src.display(), args.out.display()))?;
            let seconds = t0.elapsed().as_secs_f64();
            // The source's labels, repeated like its episodes, so that `sift filter` on the
            // tiled file prints its confusion matrices.
            if let Some(labels) = labels {
                let sources = tiled.source_episodes();
                let lens: Vec<usize> = sources.iter().map(|&e| src.episodes()[e].len).collect();
                super::common::write_labels_beside(&labels, &args.out, sources, &lens, args.force)?;
            }
            let n = tiled.n_rows();
            let raw_bytes = n * (src.obs_dim() + 9 + 1) * 4 + n;
            let report = TileReport {
                seconds,
                n_transitions: n,
                n_episodes: tiled.source_episodes().len(),
                raw_bytes,
                gb_per_s: raw_bytes as f64 / seconds / 1e9,
                out_bytes: dir_size(&args.out),
            };
            outln!("{}", serde_json::to_string(&report)?);
        }
        BenchCommand::Load(args) => {
            let t0 = Instant::now();
            let ds = formats::read(&args.dataset, &ReadOptions::default())?;
            let seconds = t0.elapsed().as_secs_f64();
            let obs_bytes = ds.observations().len() * 4;
            let bytes = ds.nbytes();
            let peak = peak_rss_bytes();
            let report = LoadReport {
                seconds,
                bytes,
                gb_per_s: bytes as f64 / seconds / 1e9,
                obs_bytes,
                obs_gb_per_s: obs_bytes as f64 / seconds / 1e9,
                peak_rss_bytes: peak,
                in_memory_bytes: bytes,
                rss_ratio: peak.map(|p| p as f64 / bytes as f64),
                n_transitions: ds.n_transitions(),
                obs_dim: ds.obs_dim(),
                threads: rayon::current_num_threads(),
            };
            outln!("{}", serde_json::to_string(&report)?);
        }
        BenchCommand::Select(args) => {
            outln!("{}", serde_json::to_string(&bench_select(args))?);
        }
        BenchCommand::Export(args) => {
            let ds = formats::read(&args.dataset, &ReadOptions::default())?;
            let episodes: Vec<usize> = (0..ds.n_episodes())
                .filter(|e| !args.half || e % 2 == 0)
                .collect();
            let format = args.format.format();
            let request = sift::export::ExportRequest {
                episodes,
                augment: args.augment,
                format,
                overwrite: formats::Overwrite::Replace,
                labels: None,
            };
            let t0 = Instant::now();
            let summary = sift::export::export(&ds, &request, &args.out, &|_, _| Ok(()))?;
            let seconds = t0.elapsed().as_secs_f64();
            let raw_bytes = summary.transitions * (ds.obs_dim() + 9 + 1) * 4 + summary.transitions;
            let out_bytes = if args.out.is_dir() {
                dir_size(&args.out)
            } else {
                std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0)
            };
            let report = ExportReport {
                format: format.name(),
                augment: args.augment,
                episodes: summary.episodes,
                transitions: summary.transitions,
                raw_bytes,
                seconds,
                raw_mb_per_s: raw_bytes as f64 / seconds / 1e6,
                out_bytes,
                threads: rayon::current_num_threads(),
            };
            outln!("{}", serde_json::to_string(&report)?);
        }
        BenchCommand::Nn(args) => {
            for report in sift::nn::on_worker_thread(|| bench_nn(args)) {
                outln!("{}", serde_json::to_string(&report)?);
            }
        }
        BenchCommand::Augment(args) => {
            use rayon::prelude::*;
            let ds = formats::read(&args.dataset, &ReadOptions::default())?;
            let augmented = sift::symmetry::Augmented::new(&ds);
            let n = augmented.n_rows();
            let d = ds.obs_dim();
            let out_bytes = n * (d + 9 + 1) * 4 + n;
            let chunk_rows = 16384;
            let t0 = Instant::now();
            (0..n.div_ceil(chunk_rows)).into_par_iter().for_each_init(
                || (vec![0f32; chunk_rows * d], vec![0f32; chunk_rows * 9]),
                |(obs, act), c| {
                    let start = c * chunk_rows;
                    let rows = (start + chunk_rows).min(n) - start;
                    augmented.fill_obs(start, &mut obs[..rows * d]);
                    augmented.fill_actions(start, &mut act[..rows * 9]);
                },
            );
            let streaming_seconds = t0.elapsed().as_secs_f64();
            let t0 = Instant::now();
            let full = augmented.to_dataset()?;
            let in_memory_seconds = t0.elapsed().as_secs_f64();
            drop(full);
            let report = AugmentReport {
                n_transitions_in: ds.n_transitions(),
                out_bytes,
                streaming_seconds,
                streaming_gb_per_s: out_bytes as f64 / streaming_seconds / 1e9,
                in_memory_seconds,
                in_memory_gb_per_s: out_bytes as f64 / in_memory_seconds / 1e9,
                threads: rayon::current_num_threads(),
            };
            outln!("{}", serde_json::to_string(&report)?);
        }
    }
    Ok(ExitCode::SUCCESS)
}
