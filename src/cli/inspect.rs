//! `sift inspect`: a summary of a dataset, for people (text) or scripts (`--json`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use sift::dataset::Dataset;
use sift::dataset::labels::EpisodeLabel;
use sift::dataset::stats::{EpisodeStats, Histogram, episode_stats};

use super::common::DatasetArgs;

/// Arguments of `sift inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    #[command(flatten)]
    data: DatasetArgs,
    /// Ground-truth labels (`<name>.labels.csv`); the sidecar beside the dataset is used if present.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Print exactly one JSON object instead of the text summary.
    #[arg(long)]
    json: bool,
    /// Number of bins of the text histogram of returns.
    #[arg(long, default_value_t = 20)]
    bins: usize,
}

impl InspectArgs {
    /// Default arguments for one path (used for the built-in sample).
    #[cfg(not(feature = "app"))]
    pub fn for_path(dataset: PathBuf) -> Self {
        InspectArgs {
            data: DatasetArgs {
                dataset,
                episodes: None,
                layout: None,
                no_clip: false,
                allow_nan: false,
                obs_features: None,
            },
            labels: None,
            json: false,
            bins: 20,
        }
    }
}

#[derive(Serialize)]
struct EpisodeJson<'a> {
    #[serde(flatten)]
    stats: &'a EpisodeStats,
    #[serde(skip_serializing_if = "Option::is_none")]
    policy: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    is_expert: Option<bool>,
    /// For augmented data: `raw`, `-120` or `-240`.
    #[serde(skip_serializing_if = "Option::is_none")]
    copy: Option<&'static str>,
    /// For augmented data: the raw episode this one was made from.
    #[serde(skip_serializing_if = "Option::is_none")]
    source_episode: Option<usize>,
}

#[derive(Serialize)]
struct FeatureJson {
    name: String,
    start: usize,
    width: usize,
}

#[derive(Serialize)]
struct Summary<'a> {
    path: String,
    format: &'a str,
    task: &'a str,
    layout: &'a str,
    n_episodes: usize,
    n_transitions: usize,
    obs_dim: usize,
    action_dim: usize,
    /// The observation's features: name, first column, width.
    features: Vec<FeatureJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fps: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    robot_type: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tasks: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    videos: Vec<String>,
    has_reward: bool,
    clipped: bool,
    mean_return: f64,
    success_rate: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    labels: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    n_expert: Option<usize>,
    episodes: Vec<EpisodeJson<'a>>,
}

/// Runs `sift inspect`.
pub fn run(args: &InspectArgs) -> Result<ExitCode> {
    let ds = args.data.load()?;
    let labels = super::common::labels_for(&args.data.dataset, args.labels.as_deref())?;
    let rows = match &labels {
        Some(l) => Some(l.for_dataset(&ds)?),
        None => None,
    };
    let stats = episode_stats(&ds);
    let n_eps = stats.len().max(1) as f64;
    let mean_return = stats.iter().map(|s| s.return_).sum::<f64>() / n_eps;
    let success_rate = stats.iter().filter(|s| s.success).count() as f64 / n_eps;
    let summary = Summary {
        path: ds.origin().path.display().to_string(),
        format: ds.origin().format,
        task: ds.layout().task.name(),
        layout: ds.layout().kind.name(),
        n_episodes: ds.n_episodes(),
        n_transitions: ds.n_transitions(),
        obs_dim: ds.obs_dim(),
        action_dim: ds.action_dim(),
        features: ds
            .layout()
            .features()
            .iter()
            .map(|f| FeatureJson {
                name: f.name.clone(),
                start: f.range.start,
                width: f.range.len(),
            })
            .collect(),
        fps: ds.lerobot().map(|m| m.fps),
        robot_type: ds
            .lerobot()
            .and_then(|m| m.robot_type().map(str::to_string)),
        tasks: ds.lerobot().map(|m| m.tasks.clone()).unwrap_or_default(),
        videos: ds.lerobot().map(|m| m.video_keys()).unwrap_or_default(),
        has_reward: ds.has_reward(),
        clipped: !args.data.no_clip && ds.layout().is_trifinger(),
        mean_return,
        success_rate,
        labels: labels.as_ref().map(|l| l.path.display().to_string()),
        n_expert: rows.map(|r| r.iter().filter(|l| l.is_expert).count()),
        episodes: stats
            .iter()
            .enumerate()
            .map(|(i, s)| EpisodeJson {
                stats: s,
                policy: rows.map(|r| r[i].policy.as_str()),
                is_expert: rows.map(|r| r[i].is_expert),
                copy: ds.provenance().map(|p| p[i].rotation.label()),
                source_episode: ds.provenance().map(|p| p[i].source_episode),
            })
            .collect(),
    };
    if args.json {
        outln!("{}", serde_json::to_string(&summary)?);
    } else {
        print_text(&ds, &summary, &stats, rows, args.bins)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn print_text(
    ds: &Dataset,
    s: &Summary<'_>,
    stats: &[EpisodeStats],
    labels: Option<&[EpisodeLabel]>,
    bins: usize,
) -> Result<()> {
    outln!("{}", s.path);
    outln!(
        "  format {}  task {}  layout {}  obs_dim {}  action_dim {}",
        s.format,
        s.task,
        s.layout,
        s.obs_dim,
        s.action_dim
    );
    let lens: Vec<usize> = ds.episodes().iter().map(|e| e.len).collect();
    let (min_len, max_len) = (
        lens.iter().min().copied().unwrap_or(0),
        lens.iter().max().copied().unwrap_or(0),
    );
    outln!(
        "  {} episodes, {} transitions (episode length {}{}), observations {}",
        s.n_episodes,
        s.n_transitions,
        min_len,
        if max_len != min_len {
            format!("..{max_len}")
        } else {
            String::new()
        },
        if s.clipped {
            "clipped to the official bounds"
        } else {
            "as stored"
        }
    );
    if let Some(meta) = ds.lerobot() {
        outln!(
            "  LeRobot v3.0: robot {}, {} fps, {} task{}, videos: {}",
            meta.robot_type().unwrap_or("unknown"),
            meta.fps,
            meta.tasks.len(),
            if meta.tasks.len() == 1 { "" } else { "s" },
            if s.videos.is_empty() {
                "none".to_string()
            } else {
                s.videos.join(", ")
            }
        );
        if !ds.layout().is_trifinger() {
            for f in &s.features {
                outln!(
                    "    observation {:<32} columns {}..{}",
                    f.name,
                    f.start,
                    f.start + f.width
                );
            }
            outln!(
                "    action {:<37} {} columns",
                meta.action_feature,
                ds.action_dim()
            );
        }
        if !s.has_reward {
            outln!("  no reward: `sift filter` seeds from review labels (--review)");
        }
    }
    if let Some(p) = ds.provenance() {
        let per_copy: Vec<String> = sift::symmetry::Rotation::ALL
            .iter()
            .map(|r| {
                let n = p.iter().filter(|e| e.rotation == *r).count();
                format!("{n} {}", r.label())
            })
            .collect();
        outln!("  augmented: {} episodes", per_copy.join(", "));
    }
    if ds.layout().is_trifinger() {
        outln!(
            "  mean return {:.1}, success at the last step {:.0}%",
            s.mean_return,
            s.success_rate * 100.0
        );
    } else {
        outln!("  mean return {:.3}", s.mean_return);
    }
    if let (Some(path), Some(rows)) = (&s.labels, labels) {
        outln!(
            "  labels {path}: {} expert of {} episodes",
            s.n_expert.unwrap_or(0),
            rows.len()
        );
        let mut policies: Vec<&str> = rows.iter().map(|r| r.policy.as_str()).collect();
        policies.sort_unstable();
        policies.dedup();
        for p in policies {
            let idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].policy == p).collect();
            let mean = idx.iter().map(|&i| stats[i].return_).sum::<f64>() / idx.len() as f64;
            let succ = idx.iter().filter(|&&i| stats[i].success).count();
            outln!(
                "    {p:<14} {:>5} episodes  mean return {mean:>7.1}  success {:>3.0}%",
                idx.len(),
                100.0 * succ as f64 / idx.len() as f64
            );
        }
    }
    let hist = Histogram::new(stats.iter().map(|e| e.return_), bins);
    let expert_hist = labels.map(|rows| {
        let mut counts = vec![0usize; hist.counts.len()];
        let width = (hist.max - hist.min) / hist.counts.len() as f64;
        for (st, l) in stats.iter().zip(rows) {
            if l.is_expert {
                let b = if width > 0.0 {
                    (((st.return_ - hist.min) / width) as usize).min(counts.len() - 1)
                } else {
                    0
                };
                counts[b] += 1;
            }
        }
        counts
    });
    outln!(
        "\n  returns{}",
        if expert_hist.is_some() {
            "  (# expert, . other)"
        } else {
            ""
        }
    );
    let peak = hist.counts.iter().max().copied().unwrap_or(1).max(1);
    let width = (hist.max - hist.min) / hist.counts.len() as f64;
    for (b, &count) in hist.counts.iter().enumerate() {
        let lo = hist.min + b as f64 * width;
        let bar_len = (count * 50).div_ceil(peak);
        let bar = match &expert_hist {
            Some(e) => {
                let ex = (e[b] * 50).div_ceil(peak).min(bar_len);
                format!("{}{}", "#".repeat(ex), ".".repeat(bar_len - ex))
            }
            None => "#".repeat(bar_len),
        };
        outln!("  {lo:>8.1} | {bar:<50} {count}");
    }
    Ok(())
}
