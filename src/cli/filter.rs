//! `sift filter`: score every episode with the semi-supervised classifier and write RESULT.json.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::Result;
use clap::{Args, ValueEnum};

use sift::filter::{self, EpochSize, Progress, Statistic};
use sift::selection::{Confusion, RankingQuality};
use sift::workspace::{
    FilterOptions, NegativeKinds, OpenRequest, Recipe, ResultChoice, ReviewChoice, SeedChoice,
    ThresholdChoice, Workspace,
};

use super::common::DatasetArgs;

/// Which negatives to synthesise.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum NegativesArg {
    /// Positive state + far random action, or + far action of a not-positive episode.
    Winners,
    /// The paper's three kinds (random states included).
    Paper,
}

/// What one epoch holds.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EpochSizeArg {
    /// The winners': as many rows as positive transitions (n_positive / batch steps).
    Winners,
    /// Every positive transition once as a positive (n_positive / (batch / 2) steps).
    EveryPositive,
}

/// The per-episode statistic the threshold applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StatisticArg {
    /// The mean p(expert) over the episode (the paper's confidence).
    Mean,
    /// The minimum p(expert) over the episode.
    Min,
    /// The 10th percentile of p(expert) over the episode.
    P10,
    /// The fused rank of the return and the classifier's mean and min p, a quantile: theta_conf
    /// 0.5 selects the top half.
    Fused,
}

impl From<StatisticArg> for Statistic {
    fn from(s: StatisticArg) -> Self {
        match s {
            StatisticArg::Mean => Statistic::Mean,
            StatisticArg::Min => Statistic::Min,
            StatisticArg::P10 => Statistic::P10,
            StatisticArg::Fused => Statistic::Fused,
        }
    }
}

/// Where the seed positives come from, besides the return rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SeedFromArg {
    /// The episodes the review calls expert.
    Review,
}

/// A named set of settings; the other flags change it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RecipeArg {
    /// The default, the most robust measured across push and lift from 40 to 480 episodes
    /// and at full scale (push): Sift's classifier loop, then the fused rank of the episodes'
    /// return and the last classifier's mean and min p (the first turn's classifier where the
    /// last one drifted from the return), the return weighing 0.75 on lift and 0.5 on push
    /// (0.1 where the share check's classifiers separate at 0.85 or more and the loop grew
    /// beyond its seed, the share then measured again on that rank, its peak, at most a
    /// candidate step above the first fit, refined half a step below), cut at the expert share
    /// its classifiers measure where they separate the classes (on push at the nearest
    /// candidate where the fit lies beyond the 0.2-0.8 they measure, and no higher than the
    /// top half where they separate under 0.85; on lift no higher than the share a two-class
    /// mixture of the return alone puts on the experts), the top half otherwise. On push,
    /// where the classifier is not trusted, the rank that is cut also counts (x 0.25) how
    /// typically each episode acts of the rank's top half (behaviour typicality: torque
    /// levels, spread and changes, joint speeds), which sees a checkpoint the return cannot.
    /// Above both return baselines on most push and lift sets measured, not all: not where a
    /// weak checkpoint returns as much as the expert on 40 episodes (docs/RESULTS.md).
    Robust,
    /// The paper's: the mean p, theta_conf 0.96 push / 0.95 lift, synthetic negatives only.
    Paper,
    /// Sift's, measured best on the push sets (docs/RESULTS.md): the episode's min p >= 0.01,
    /// real negatives beside the winners' kinds, the positives grow at most x2 a turn.
    Sift,
}

impl From<RecipeArg> for Recipe {
    fn from(r: RecipeArg) -> Self {
        match r {
            RecipeArg::Robust => Recipe::Robust,
            RecipeArg::Paper => Recipe::Paper,
            RecipeArg::Sift => Recipe::Sift,
        }
    }
}

/// Arguments of `sift filter`.
#[derive(Debug, Args)]
pub struct FilterArgs {
    #[command(flatten)]
    data: DatasetArgs,
    #[command(flatten)]
    output: super::common::OutputArgs,
    /// Ground-truth labels, to print confusion matrices (the sidecar is used if present).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Start from a named recipe (the flags below change it). The default, robust, fuses the
    /// classifier with the return (see docs/RESULTS.md for what each recipe measured); paper is
    /// the paper's exact recipe.
    #[arg(long, value_enum, default_value = "robust")]
    recipe: RecipeArg,
    /// The classifier's weight in the fused rank the default selects by, in [0, 1]; the
    /// return's is 1 minus it (default: 0.5 on push, raised to 0.9 where the share check's
    /// classifiers separate at 0.85 or more and the loop grew beyond its seed; 0.25 on lift,
    /// where the return separates better than the per-step classifier). A weight given here holds throughout. Review labels keep
    /// it (on push the share check still says whether 0.9 applies) and set the threshold.
    #[arg(long)]
    classifier_weight: Option<f64>,
    /// Cut the fused rank at the top half instead of measuring the expert share (the
    /// default's share check: classifiers trained on candidate splits of the fused rank, top
    /// 20 % ... 80 %, cross-fitted by episode; the split they learn best is the share, and the
    /// cut goes there where they separate the classes well enough; on lift the per-step
    /// classifier often separates too little and the top half stays). The check is 14 more
    /// classifiers: 3-6 times the run's time on 40-120 episodes (docs/RESULTS.md,
    /// docs/PERFORMANCE.md).
    #[arg(long, conflicts_with = "estimate_share")]
    no_estimate_share: bool,
    /// Measure the expert share (the default's setting; kept so that older command lines run
    /// unchanged).
    #[arg(long, hide = true)]
    estimate_share: bool,
    /// theta_conf of the loop (default: the recipe's: robust and sift 0.01 on the min p, paper
    /// 0.96 push / 0.95 lift on the mean p). robust then cuts its fused rank (at the measured
    /// share or the top half) whatever the loop's theta.
    #[arg(long)]
    theta: Option<f64>,
    /// Seed positives: the top fraction of episodes by return.
    #[arg(long, default_value_t = 0.10)]
    seed_top: f64,
    /// Seed positives by the winners' reward rule instead of the top fraction.
    #[arg(long, conflicts_with = "seed_from")]
    seed_reward_rule: bool,
    /// Seed positives from the review's experts alone (chosen by itself when every return is
    /// the same: data without a usable reward).
    #[arg(long, value_enum)]
    seed_from: Option<SeedFromArg>,
    /// The analyst's review labels (`episode,is_expert`; a subset of a labels file will do):
    /// reviewed experts are positives and reviewed non-experts real negatives in every turn,
    /// each reviewed episode's selection is its label, and with the default recipe the labels
    /// set the fused rank's threshold (from the share check's cut, moved by what they imply);
    /// on push, where the check did not trust the classifier, two or more of either class
    /// raise its weight to 0.9 where that rank orders them better.
    /// Default: `<stem>.review.csv` beside the dataset, when it exists.
    #[arg(long, conflicts_with = "no_review")]
    review: Option<PathBuf>,
    /// Ignore the review file beside the dataset.
    #[arg(long)]
    no_review: bool,
    /// Kinds of synthetic negatives.
    #[arg(long, value_enum, default_value = "winners")]
    negatives: NegativesArg,
    /// Epochs per turn.
    #[arg(long)]
    epochs: Option<usize>,
    /// What one epoch holds.
    #[arg(long, value_enum, default_value = "winners")]
    epoch_size: EpochSizeArg,
    /// Maximum number of turns.
    #[arg(long)]
    max_turns: Option<usize>,
    /// At most this many training steps per classifier a turn, whatever the epochs give (the
    /// default recipe's: 2000; the others train every epoch); 0 trains every epoch in full.
    /// Bounds a turn's time on large data.
    #[arg(long)]
    max_steps_per_turn: Option<usize>,
    /// Let the positives grow by at most this factor a turn (the most confident selected
    /// episodes); the reported selection is the threshold's.
    #[arg(long)]
    max_growth: Option<f64>,
    /// The per-episode statistic of p(expert) that theta_conf applies to (default: the
    /// recipe's). Its thresholds live on their own scale, so choosing min or p10 here needs
    /// --theta (or --adaptive).
    #[arg(long, value_enum)]
    statistic: Option<StatisticArg>,
    /// Choose theta_conf each turn from the valley of the confidence histogram (capped at 0.96).
    #[arg(long, conflicts_with = "theta")]
    adaptive: bool,
    /// Also train against real transitions of the least confident episodes (weight 1 beside
    /// the other kinds).
    #[arg(long)]
    real_negatives: bool,
    /// Classifiers per turn, per fold (their mean p(expert) is the confidence; default 1).
    #[arg(long)]
    ensemble: Option<usize>,
    /// Cross-fitting folds of episodes: each fold's episodes are scored by a classifier
    /// trained on the other folds (default 1: none).
    #[arg(long)]
    folds: Option<usize>,
    /// Arithmetic of the network's matrix products: bf16 operands with f32 sums on Intel AMX
    /// (f32 where the CPU has none), or f32 throughout.
    #[arg(long, value_enum, default_value_t = super::common::PrecisionArg::Bf16)]
    precision: super::common::PrecisionArg,
}

/// One line of a confusion matrix report.
fn confusion_line(c: &Confusion, name: &str) -> String {
    format!(
        "  {name:<8} selected {:>4}  TP {:>4} FP {:>4} TN {:>4} FN {:>4}  precision {} recall {:.3} accuracy {:.3}",
        c.selected(),
        c.tp,
        c.fp,
        c.tn,
        c.r#fn,
        c.precision()
            .map_or("n/a".to_string(), |p| format!("{p:.3}")),
        c.recall(),
        c.accuracy()
    )
}

/// The run's label-free account of itself, one line.
pub fn diagnostics_line(d: &filter::Diagnostics) -> String {
    let separations: Vec<String> = d
        .separation
        .iter()
        .map(|s| format!("{} {:.2}", s.view, s.d_prime))
        .collect();
    format!(
        "diagnostics (no labels): expert fraction {:.2} (a two-class mixture of return and classifier: weak episodes that succeed as often count with the experts), estimated accuracy {:.3}, stability {:.3}; separation d' {}: leans on the {}; agreement of return and classifier {:.2}{}; mean uncertainty {:.3}, {} episode(s) within one uncertainty of theta",
        d.expert_fraction,
        d.estimated_accuracy,
        d.stability,
        separations.join(", "),
        d.leans_on,
        d.agreement,
        match (d.stalled, d.drifted) {
            (true, _) => "; the classifier loop stayed at its seed",
            (false, true) => "; the classifier drifted from the return",
            (false, false) => "",
        },
        d.mean_uncertainty,
        d.unstable
    )
}

impl FilterArgs {
    /// The flags as overrides of the recipe.
    fn options(&self) -> FilterOptions {
        FilterOptions {
            recipe: self.recipe.into(),
            seed: Some(self.seed),
            seed_rule: Some(match (self.seed_from, self.seed_reward_rule) {
                (Some(SeedFromArg::Review), _) => SeedChoice::Reviewed,
                (None, true) => SeedChoice::RewardRule,
                (None, false) => SeedChoice::TopFraction(self.seed_top),
            }),
            negatives: Some(match self.negatives {
                NegativesArg::Winners => NegativeKinds::Winners,
                NegativesArg::Paper => NegativeKinds::Paper,
            }),
            // The flag adds real negatives; without it the recipe decides.
            real_negatives: self.real_negatives.then_some(true),
            epochs: self.epochs,
            epoch_size: Some(match self.epoch_size {
                EpochSizeArg::Winners => EpochSize::Winners,
                EpochSizeArg::EveryPositive => EpochSize::EveryPositive,
            }),
            max_turns: self.max_turns,
            max_growth: self.max_growth.map(Some),
            // 0 on the command line: no bound.
            max_steps_per_turn: self.max_steps_per_turn.map(|n| (n > 0).then_some(n)),
            statistic: self.statistic.map(Statistic::from),
            threshold: match (self.theta, self.adaptive) {
                (_, true) => Some(ThresholdChoice::Adaptive),
                (Some(theta), false) => Some(ThresholdChoice::Fixed(theta)),
                (None, false) => None,
            },
            ensemble: self.ensemble,
            folds: self.folds,
            precision: Some(self.precision.into()),
            classifier_weight: self.classifier_weight,
            estimate_share: match (self.estimate_share, self.no_estimate_share) {
                (true, _) => Some(true),
                (false, true) => Some(false),
                (false, false) => None,
            },
        }
    }
}

/// Runs `sift filter`.
pub fn run(args: &FilterArgs) -> Result<ExitCode> {
    super::common::refuse_existing(&args.output.out, args.output.force)?;
    let request = OpenRequest {
        dataset: args.data.dataset.clone(),
        read: args.data.read_options(),
        labels: args.labels.clone(),
        result: ResultChoice::Without,
        review: match (&args.review, args.no_review) {
            (Some(p), _) => ReviewChoice::File(p.clone()),
            (None, true) => ReviewChoice::Without,
            (None, false) => ReviewChoice::Sidecar,
        },
    };
    if let Some(p) = &args.review
        && !p.is_file()
    {
        return Err(sift::SiftError::NotFound { path: p.clone() }.into());
    }
    let ws = Workspace::open(&request, &|_| {})?;
    let ds = &*ws.ds;
    let config = args.options().config(ds.layout().task)?;
    let review = ws.review_labels();
    if let Some(source) = &review.source {
        let (experts, not_experts) = review.counts();
        outln!("review {source}: {experts} expert, {not_experts} not expert");
    }
    let bar = super::common::progress_bar("filter");
    let cancel = AtomicBool::new(false);
    let outcome = filter::run_reviewed(ds, &config, &review, &cancel, &mut |p| match p {
        Progress::Turn { turn, n_positive } => {
            bar.set_message(format!("turn {turn}: {n_positive} positives"));
            bar.set_position(0);
        }
        Progress::Epoch {
            epoch,
            epochs,
            loss,
            ..
        } => {
            bar.set_length(epochs as u64);
            bar.set_position(epoch as u64 + 1);
            bar.set_message(format!("loss {loss:.4}"));
        }
        Progress::ShareCheck {
            candidate,
            candidates,
        } => {
            bar.set_length(candidates as u64);
            bar.set_position(candidate as u64);
            bar.set_message("measuring the expert share".to_string());
        }
        Progress::TurnDone {
            turn,
            n_selected,
            entered,
            left,
            ..
        } => {
            super::common::bar_line(
                &bar,
                format!("turn {turn}: {n_selected} episodes selected (+{entered} -{left})"),
            );
        }
    })?;
    bar.finish_and_clear();
    let result = &outcome.result;
    // The per-step p(expert) goes beside the result, for the app's episode curves.
    sift::formats::result::write_result(
        &args.output.out,
        result,
        Some(&outcome.step_probabilities),
        super::common::overwrite(args.output.force),
    )?;
    let n_selected = result.episodes.iter().filter(|e| e.selected).count();
    let statistic = match (
        result.fused_classifier_weight(),
        result.fused_typicality_weight(),
    ) {
        (Some(w), Some(t)) => format!(
            "fused rank: (return x {:.2} + classifier x {w:.2}) x {:.2} + behaviour typicality x {t:.2}",
            1.0 - w,
            1.0 - t
        ),
        (Some(w), None) => format!("fused rank: return x {:.2} + classifier x {w:.2}", 1.0 - w),
        (None, _) => result.statistic.label().to_string(),
    };
    outln!(
        "{}: {} of {} episodes selected at theta_conf {} ({}) after {} turns; wrote {}",
        ds.origin().path.display(),
        n_selected,
        ds.n_episodes(),
        // Four decimals, trailing zeros dropped: a threshold the labels set is a posterior
        // mean, not a round number.
        sift::workspace::short_decimal(result.theta_conf, 4),
        statistic,
        result.turns.len(),
        args.output.out.display()
    );
    if let Some(d) = &result.diagnostics {
        outln!("{}", diagnostics_line(d));
    }
    match result.review.as_ref().and_then(|r| r.calibration) {
        Some(c) => outln!("{}", calibration_line(&c)),
        // Without labels: the cut the share check measured (or why it kept the top half);
        // without the check, the one assumption the default does not test.
        None if let Some(share) = result.diagnostics.as_ref().and_then(|d| d.share.as_ref()) => {
            outln!("{}", sift::workspace::share_sentence(share));
        }
        None if result.fused_classifier_weight().is_some() && result.theta_conf == 0.5 => outln!(
            "the top half assumes about half the episodes are expert: review a few near the cut \
             (the app's Review mode, or --review FILE) and the labels set it"
        ),
        None => {}
    }
    if let Some(expert) = &ws.expert {
        let first = ds.origin().first_episode;
        let as_mask = |indices: &[usize]| {
            let mut m = vec![false; ds.n_episodes()];
            for &i in indices {
                m[i - first] = true;
            }
            m
        };
        let selected: Vec<bool> = result.episodes.iter().map(|e| e.selected).collect();
        outln!(
            "{}",
            confusion_line(&Confusion::of(&selected, expert), "sift")
        );
        if !review.labels.is_empty() {
            // The reviewed episodes are right by construction: what the labels taught shows
            // on the others.
            let (sel, exp): (Vec<bool>, Vec<bool>) = selected
                .iter()
                .zip(expert)
                .enumerate()
                .filter(|(e, _)| !review.labels.contains_key(e))
                .map(|(_, (&s, &x))| (s, x))
                .unzip();
            outln!(
                "{}",
                confusion_line(&Confusion::of(&sel, &exp), "unreviewed")
            );
        }
        outln!(
            "{}",
            confusion_line(
                &Confusion::of(&as_mask(&result.baselines.top10), expert),
                "top10"
            )
        );
        outln!(
            "{}",
            confusion_line(
                &Confusion::of(&as_mask(&result.baselines.top50), expert),
                "top50"
            )
        );
        // How much of the error is the threshold's and how much the ranking's.
        let column = |get: fn(&filter::EpisodeScore) -> f64| -> Vec<f64> {
            result.episodes.iter().map(get).collect()
        };
        let (mean, min, p10, fused) = (
            column(|e| e.confidence),
            column(|e| e.min),
            column(|e| e.p10),
            column(|e| e.statistic(Statistic::Fused)),
        );
        outln!("with hindsight (the labels choosing the threshold):");
        // The confidence (mean p), the other episode statistics of p, and the return.
        for (name, score) in [
            ("fused", &fused[..]),
            ("mean p", &mean[..]),
            ("min p", &min[..]),
            ("p10 p", &p10[..]),
            ("return", &ws.returns[..]),
        ] {
            if let Some(q) = RankingQuality::of(score, expert) {
                outln!(
                    "  {name:<8} ranking AUC {:.3}; best cut {:.4}: {}",
                    q.auc,
                    q.best_threshold,
                    confusion_line(&q.best, "").trim_start()
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// What the review labels chose, in words: the threshold and, where the labels set it, how
/// sure they are and the share of experts it implies; the weight of the rank it is on.
pub(crate) fn calibration_line(c: &sift::filter::fusion::Calibration) -> String {
    let mut line = format!("review labels: theta {:.3}", c.theta);
    if let (Some(sd), Some(share)) = (c.theta_sd, c.expert_share()) {
        line.push_str(&format!(
            " +- {sd:.3} (about {:.0} % of the episodes expert)",
            100.0 * share
        ));
    }
    line.push_str(&format!(
        " {}, on the fused rank with classifier weight {}, {} reviewed on the wrong side",
        sift::workspace::labels_start(c),
        sift::workspace::short_decimal(c.classifier_weight, 2),
        c.errors
    ));
    if let Some(t) = &c.label_trust {
        line.push_str(&format!("; {}", sift::workspace::label_trust_sentence(t)));
    }
    line
}
