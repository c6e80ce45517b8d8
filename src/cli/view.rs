//! `sift view`: the desktop app on a dataset (the default command opens the built-in sample).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use crate::app::{self, ViewOptions, state::LoadRequest};

/// Arguments of `sift view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// The dataset (default: the built-in sample).
    pub dataset: Option<PathBuf>,
    /// A filter result or selection (default: `<stem>.result.json` beside the dataset).
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// Ground-truth labels (default: `<stem>.labels.csv` beside the dataset).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// The review file the app's labels are kept in (default: `<stem>.review.csv` beside the
    /// dataset, created by the first label).
    #[arg(long)]
    pub review: Option<PathBuf>,
    /// Start in the review mode (the queue's first episode focused and playing).
    #[arg(long)]
    pub review_mode: bool,
    /// Use this observation layout instead of detecting it (TriFinger files).
    #[arg(long, value_enum)]
    pub layout: Option<super::common::LayoutArg>,
    /// LeRobot datasets: the 1-D float features that make up the observation, in this order.
    #[arg(long, value_delimiter = ',', value_name = "FEATURE,...")]
    pub obs_features: Option<Vec<String>>,
    /// Render once loaded, save a PNG here and exit (works under Xvfb).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Window size in points, as WIDTHxHEIGHT.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[f32; 2]>,
    /// Focus this episode (file index) once loaded.
    #[arg(long)]
    pub focus: Option<usize>,
    /// Scrub the focused episode to this step.
    #[arg(long, requires = "focus")]
    pub step: Option<usize>,
    /// Start with the -120 and -240 degree copies shown in the 3D view.
    #[arg(long)]
    pub rotations: bool,
}

fn parse_size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("'{s}' is not WIDTHxHEIGHT"))?;
    let w: f32 = w.parse().map_err(|_| format!("'{w}' is not a width"))?;
    let h: f32 = h.parse().map_err(|_| format!("'{h}' is not a height"))?;
    Ok([w, h])
}

/// Runs `sift view`.
pub fn run(args: &ViewArgs) -> Result<ExitCode> {
    let dataset = args
        .dataset
        .clone()
        .unwrap_or_else(super::common::sample_path);
    // File indices on the command line; the app counts from the loaded range (the whole file).
    let options = ViewOptions {
        open: Some(LoadRequest {
            dataset,
            result: args.result.clone(),
            labels: args.labels.clone(),
            layout: args.layout.map(super::common::LayoutArg::kind),
            review: args.review.clone(),
            obs_features: args.obs_features.clone(),
        }),
        screenshot: args.screenshot.clone(),
        size: args.size,
        focus: args.focus,
        show_rotated: args.rotations,
        step: args.step,
        review_mode: args.review_mode,
    };
    app::run(options)?;
    Ok(ExitCode::SUCCESS)
}
