//! `sift bench review`: a simulated analyst answers the review queue from the ground-truth
//! labels, a few episodes a round, and the filter retrains with their labels; one JSON line a
//! round on stdout (what the labels are worth, and whether the queue's order beats chance).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use sift::dataset::review::Review;
use sift::filter::{self, ReviewLabels};
use sift::selection::{
    Confusion, Overrides, atypicality, review_centre, review_queue, with_atypical_asks,
    with_disagreement_asks,
};
use sift::workspace::{FilterOptions, OpenRequest, ResultChoice, ReviewChoice, Workspace};

use super::common::DatasetArgs;
use super::filter::RecipeArg;

/// Which episodes the simulated analyst is asked about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OrderArg {
    /// The review queue (the app's): closest to the cut the labels so far imply, moved by every
    /// answer, in units of uncertainty.
    Queue,
    /// The queue with every fifth ask instead the episode whose return and classifier ranks
    /// disagree most (`sift::selection::with_disagreement_asks`; measured, not the app's).
    Disagree,
    /// The queue with every second ask instead the selected episode that acts least like its
    /// nearest selected episodes (`sift::selection::with_atypical_asks`; measured, not the
    /// app's).
    Atypical,
    /// A seeded random order of the unreviewed episodes (the control).
    Random,
}

/// Arguments of `sift bench review`.
#[derive(Debug, Args)]
pub struct ReviewBenchArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// The ground truth the simulated analyst answers from (default: the labels sidecar).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Labels in all.
    #[arg(long, default_value_t = 10)]
    budget: usize,
    /// Labels a round (the filter retrains after each round).
    #[arg(long, default_value_t = 5)]
    per_round: usize,
    /// The filter's seed (every round) and the random order's.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Which episodes are asked.
    #[arg(long, value_enum, default_value = "queue")]
    order: OrderArg,
    /// The recipe the filter runs.
    #[arg(long, value_enum, default_value = "robust")]
    recipe: RecipeArg,
    /// Epochs per turn of every round's filter (default: the recipe's): a cheaper schedule,
    /// to try the bench itself; the measurements in docs/RESULTS.md use the recipe's.
    #[arg(long)]
    epochs: Option<usize>,
    /// Maximum number of turns of every round's filter (default: the recipe's).
    #[arg(long)]
    max_turns: Option<usize>,
    /// Also write each round's result to `DIR/round-N.json` (with its per-step sidecar) and
    /// the labels it was filtered with to `DIR/round-N.review.csv`, to open a round in the app
    /// (`sift view DATASET --result DIR/round-1.json --review DIR/round-1.review.csv`) or look
    /// at its ranks and calibration afterwards. Existing files there are replaced.
    #[arg(long, value_name = "DIR")]
    results: Option<PathBuf>,
}

/// One round's line.
#[derive(Debug, Serialize)]
struct Round {
    round: usize,
    labels: usize,
    accuracy: f64,
    /// Absent (null) when nothing is selected.
    precision: Option<f64>,
    recall: f64,
    accuracy_unreviewed: f64,
}

/// Runs `sift bench review`.
pub fn run(args: &ReviewBenchArgs) -> Result<ExitCode> {
    if args.per_round == 0 {
        bail!("--per-round 0: at least one label a round");
    }
    let request = OpenRequest {
        dataset: args.data.dataset.clone(),
        read: args.data.read_options(),
        labels: args.labels.clone(),
        result: ResultChoice::Without,
        // The simulated analyst's labels live in memory; nothing is written.
        review: ReviewChoice::Without,
    };
    let ws = Workspace::open(&request, &|_| {})?;
    let Some(expert) = ws.expert.clone() else {
        bail!(
            "{}: no labels to answer from (--labels FILE, or a <stem>.labels.csv beside it)",
            args.data.dataset.display()
        );
    };
    let options = FilterOptions {
        recipe: args.recipe.into(),
        seed: Some(args.seed),
        epochs: args.epochs,
        max_turns: args.max_turns,
        ..FilterOptions::default()
    };
    let config = options.config(ws.task())?;
    let n = ws.ds.n_episodes();
    let mut random_order: Vec<usize> = (0..n).collect();
    random_order.shuffle(&mut ChaCha8Rng::seed_from_u64(args.seed ^ 0x0EE1_AB31));
    let descriptors = (args.order == OrderArg::Atypical)
        .then(|| sift::dataset::behaviour::behaviour_descriptors(&ws.ds));
    let mut reviewed = Overrides::new();
    let cancel = AtomicBool::new(false);
    let budget = args.budget.min(n);
    for round in 0.. {
        let review = ReviewLabels {
            source: None,
            labels: reviewed.clone(),
        };
        eprintln!("round {round}: {} labels, filtering", reviewed.len());
        let outcome = filter::run_reviewed(&ws.ds, &config, &review, &cancel, &mut |_| {})?;
        let result = &outcome.result;
        if let Some(dir) = &args.results {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating the results folder {}", dir.display()))?;
            sift::formats::result::write_result(
                &dir.join(format!("round-{round}.json")),
                result,
                Some(&outcome.step_probabilities),
                sift::formats::Overwrite::Replace,
            )?;
            // The review file names the file's episodes (a partial load starts later).
            let mut labels = Review::empty(&dir.join(format!("round-{round}.review.csv")));
            for (&e, &is_expert) in &reviewed {
                labels.set(ws.file_index(e), Some(is_expert));
            }
            sift::formats::write_review(&labels)?;
        }
        let selected: Vec<bool> = result.episodes.iter().map(|e| e.selected).collect();
        let all = Confusion::of(&selected, &expert);
        let (sel, exp): (Vec<bool>, Vec<bool>) = (0..n)
            .filter(|e| !reviewed.contains_key(e))
            .map(|e| (selected[e], expert[e]))
            .unzip();
        let round_line = Round {
            round,
            labels: reviewed.len(),
            accuracy: all.accuracy(),
            precision: all.precision(),
            recall: all.recall(),
            accuracy_unreviewed: Confusion::of(&sel, &exp).accuracy(),
        };
        outln!("{}", serde_json::to_string(&round_line)?);
        if let Some(c) = result.review.as_ref().and_then(|r| r.calibration) {
            eprintln!("round {round}: {}", super::filter::calibration_line(&c));
        }
        if reviewed.len() >= budget {
            break;
        }
        let ask = (budget - reviewed.len()).min(args.per_round);
        let score: Vec<f64> = result
            .episodes
            .iter()
            .map(|e| e.statistic(result.statistic))
            .collect();
        let uncertainty: Vec<f64> = result.episodes.iter().map(|e| e.uncertainty).collect();
        // Only the atypical order asks by it, against this round's selection.
        let atypical = descriptors.as_ref().map(|d| atypicality(d, &selected));
        // Only the disagreement order asks by it; without a fused rank there is no second view
        // to disagree with, and the order falls back to the queue alone (said once a round).
        let disagreement = (args.order == OrderArg::Disagree)
            .then(|| result.view_disagreement(&ws.returns))
            .flatten();
        if args.order == OrderArg::Disagree && disagreement.is_none() {
            eprintln!(
                "round {round}: no fused rank to measure disagreement on; asking by the queue alone"
            );
        }
        for _ in 0..ask {
            let next = match args.order {
                OrderArg::Queue | OrderArg::Disagree | OrderArg::Atypical => {
                    // The analyst answers one at a time: the queue's centre moves with each.
                    let centre = review_centre(
                        &score,
                        result.statistic,
                        &reviewed,
                        result.theta_conf,
                        result.labels_prior(),
                    );
                    let queue = review_queue(&score, Some(&uncertainty), centre, &reviewed);
                    match (&disagreement, &atypical) {
                        (Some(apart), _) => with_disagreement_asks(&queue, apart, reviewed.len())
                            .first()
                            .copied(),
                        (None, Some(odd)) => with_atypical_asks(&queue, odd, reviewed.len())
                            .first()
                            .copied(),
                        (None, None) => queue.first().copied(),
                    }
                }
                OrderArg::Random => random_order
                    .iter()
                    .copied()
                    .find(|e| !reviewed.contains_key(e)),
            };
            let Some(e) = next else { break };
            let score = &result.episodes[e];
            eprintln!(
                "  asks episode {e}: score {:.3} +- {:.3}, selected {}, expert {}",
                score.statistic(result.statistic),
                score.uncertainty,
                score.selected,
                expert[e]
            );
            reviewed.insert(e, expert[e]);
        }
    }
    Ok(ExitCode::SUCCESS)
}
