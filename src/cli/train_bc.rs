//! `sift train-bc`: behavioural cloning on a selection (or a baseline selection) of a dataset,
//! writing a policy directory that `sift act` runs.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context as _, Result};
use clap::{Args, ValueEnum};

use sift::bc::{self, BcConfig, BcProgress, PhaseConfig, PhaseLength, Provenance, TrainingRecord};
use sift::formats::{self, Overwrite};
use sift::workspace::{OpenRequest, ResultChoice, ReviewChoice, TrainingSelection, Workspace};

use super::common::DatasetArgs;

/// Which episodes to clone when no result is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SelectArg {
    /// Every episode (plain BC).
    All,
    /// The top 10 % of episodes by return.
    Top10,
    /// The top 50 % of episodes by return.
    Top50,
    /// The episodes the labels call expert (an oracle, for comparisons; needs labels).
    Expert,
}

/// Arguments of `sift train-bc`.
#[derive(Debug, Args)]
pub struct TrainBcArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// A filter result or minimal selection: clone its selected episodes.
    #[arg(long, conflicts_with = "select")]
    result: Option<PathBuf>,
    /// Without --result: which episodes to clone.
    #[arg(long, value_enum, default_value = "all")]
    select: SelectArg,
    /// Labels (for --select expert and the report; the sidecar is used if present).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Pretrain on the episodes and their -120 / -240 degree copies, then fine-tune on raw.
    /// Without it one phase trains on raw episodes.
    #[arg(long)]
    augment: bool,
    /// The policy directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Replace the policy directory if it exists (atomically).
    #[arg(long)]
    force: bool,
    /// Seed of initialisation, split and sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Arithmetic of the network's matrix products: bf16 operands with f32 sums on Intel AMX
    /// (f32 where the CPU has none), or f32 throughout.
    #[arg(long, value_enum, default_value_t = super::common::PrecisionArg::Bf16)]
    precision: super::common::PrecisionArg,
    /// Optimiser steps of the first phase (augmented, or the only raw phase) [paper: 500000].
    #[arg(long, conflicts_with = "epochs")]
    steps: Option<usize>,
    /// Optimiser steps of the fine-tuning phase [paper: 200000].
    #[arg(long, conflicts_with = "epochs")]
    finetune_steps: Option<usize>,
    /// Length of every phase in passes over its training samples, instead of steps.
    #[arg(long)]
    epochs: Option<f64>,
    /// Learning rate of the first phase.
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    /// Learning rate of the fine-tuning phase (fresh Adam).
    #[arg(long, default_value_t = 2e-4)]
    finetune_lr: f32,
    /// Mini-batch size.
    #[arg(long, default_value_t = 1024)]
    batch: usize,
    /// Hidden widths, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "512,512,256,128")]
    hidden: Vec<usize>,
    /// Fraction of the episodes held out for the validation loss.
    #[arg(long, default_value_t = 0.1)]
    val_fraction: f64,
    /// Steps between validation points.
    #[arg(long, default_value_t = 500)]
    eval_every: usize,
    /// Steps between checkpoints, written to `<out>.checkpoint/` (0: only at the end of
    /// pretraining); removed once the policy is written.
    #[arg(long, default_value_t = 0)]
    checkpoint_every: usize,
}

/// The checkpoint directory of a policy target.
fn checkpoint_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".checkpoint");
    out.with_file_name(name)
}

/// Runs `sift train-bc`.
pub fn run(args: &TrainBcArgs) -> Result<ExitCode> {
    super::common::refuse_existing(&args.out, args.force)?;
    let request = OpenRequest {
        dataset: args.data.dataset.clone(),
        read: args.data.read_options(),
        labels: args.labels.clone(),
        result: args
            .result
            .clone()
            .map_or(ResultChoice::Without, ResultChoice::File),
        // The result's selection already holds the review's labels.
        review: ReviewChoice::Without,
    };
    let ws = Workspace::open(&request, &|_| {})?;
    for w in &ws.warnings {
        eprintln!("warning: {w}");
    }
    let ds = &*ws.ds;
    let selection = match (&args.result, args.select) {
        (Some(_), _) => TrainingSelection::Result,
        (None, SelectArg::All) => TrainingSelection::All,
        (None, SelectArg::Top10) => TrainingSelection::TopFraction(0.1),
        (None, SelectArg::Top50) => TrainingSelection::TopFraction(0.5),
        (None, SelectArg::Expert) => TrainingSelection::Expert,
    };
    let (mode, episodes) = ws
        .training_episodes(&selection)
        .with_context(|| match selection {
            TrainingSelection::Expert => "--select expert needs --labels or a sidecar",
            _ => "choosing the episodes to train on",
        })?;
    let length = |steps: Option<usize>, default: usize| match args.epochs {
        Some(e) => PhaseLength::Epochs(e),
        None => PhaseLength::Steps(steps.unwrap_or(default)),
    };
    let config = BcConfig {
        hidden: args.hidden.clone(),
        batch: args.batch,
        augment: args.augment,
        pretrain: PhaseConfig {
            length: length(args.steps, 500_000),
            lr: args.lr,
        },
        finetune: PhaseConfig {
            length: length(args.finetune_steps, 200_000),
            lr: args.finetune_lr,
        },
        val_fraction: args.val_fraction,
        eval_every: args.eval_every,
        checkpoint_every: args.checkpoint_every,
        seed: args.seed,
        precision: args.precision.into(),
        ..BcConfig::default()
    };
    let provenance = Provenance::new(ds, &mode, &episodes, &config);
    let n_transitions = provenance.n_transitions;
    let n_expert = ws
        .expert
        .as_ref()
        .map(|x| episodes.iter().filter(|&&e| x[e]).count());
    eprintln!(
        "training BC on {} episodes ({} transitions{}) of {}, selection {mode}{}",
        episodes.len(),
        n_transitions,
        if args.augment {
            ", x3 in pretraining"
        } else {
            ""
        },
        ds.origin().path.display(),
        n_expert.map_or(String::new(), |n| format!(
            ", {n} of them expert by the labels"
        )),
    );
    let checkpoint = checkpoint_path(&args.out);
    let started = std::time::Instant::now();
    let bar = super::common::progress_bar("bc");
    let cancel = AtomicBool::new(false);
    let mut checkpoint_error = None;
    let outcome = bc::train(
        ds,
        &episodes,
        &config,
        serde_json::to_value(&provenance)?,
        &cancel,
        &mut |p| match p {
            BcProgress::Phase {
                phase,
                steps,
                samples,
            } => {
                super::common::bar_line(
                    &bar,
                    format!(
                        "phase {}: {steps} steps over {samples} samples",
                        phase.name()
                    ),
                );
                bar.set_length(steps as u64);
                bar.set_position(0);
            }
            BcProgress::Step { step, loss, .. } => {
                bar.set_position(step as u64);
                if step % 50 == 0 {
                    bar.set_message(format!("loss {loss:.5}"));
                }
            }
            BcProgress::Curve(point) => super::common::bar_line(
                &bar,
                format!(
                    "  {} step {:>7}: train {:.5}{}",
                    point.phase.name(),
                    point.step,
                    point.train_loss,
                    point
                        .val_loss
                        .map_or(String::new(), |v| format!("  val {v:.5}"))
                ),
            ),
            BcProgress::Checkpoint { policy, .. } => {
                if let Err(e) = formats::policy::write_policy(
                    &checkpoint,
                    policy,
                    None,
                    None,
                    Overwrite::Replace,
                ) {
                    checkpoint_error.get_or_insert(e);
                }
            }
        },
    )?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let steps = outcome.curve.last().map_or(0, |p| p.step);
    eprintln!(
        "{steps} steps in {seconds:.1} s: {:.1} steps/s, {:.0} samples/s (batch {})",
        steps as f64 / seconds.max(1e-9),
        (steps * config.batch) as f64 / seconds.max(1e-9),
        config.batch
    );
    if let Some(e) = checkpoint_error {
        eprintln!("warning: a checkpoint could not be written: {e}");
    }
    let training = TrainingRecord::new(ds, &config, &outcome);
    formats::policy::write_policy(
        &args.out,
        &outcome.policy,
        outcome.pretrained.as_ref(),
        Some(&training),
        super::common::overwrite(args.force),
    )?;
    if checkpoint.exists() {
        std::fs::remove_dir_all(&checkpoint).ok();
    }
    let last = outcome.curve.last();
    outln!(
        "wrote {}: final train MSE {:.5}{}; {} training / {} validation episodes",
        args.out.display(),
        last.map_or(f64::NAN, |p| p.train_loss),
        last.and_then(|p| p.val_loss)
            .map_or(String::new(), |v| format!(", validation MSE {v:.5}")),
        outcome.split.train.len(),
        outcome.split.val.len()
    );
    Ok(ExitCode::SUCCESS)
}
