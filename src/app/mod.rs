//! The desktop app (egui/eframe): histograms, a draggable theta_conf, the live expert subset,
//! the episode table and detail, a 3D view with the symmetry copies, and background filter and
//! export jobs.
//!
//! Structure (after egui's demo and rerun's viewer):
//! - [`state`]: plain structs and the [`Command`] enum, everything a user (or a job) can change;
//! - [`apply`]: [`SiftApp::apply`], the one place that changes the state, and the jobs it starts;
//! - [`poll`]: what the background jobs sent, turned into commands;
//! - [`frame`]: the panels laid out, keys and playback, each frame;
//! - [`panels`], [`plots`], [`table`], [`view3d`]: `*_ui` functions that render the state and
//!   emit commands, never writing it;
//! - [`jobs`]: named threads with bounded channels and repaint requests;
//! - [`shell`]: the eframe window, persistence and the screenshot mode.
//!
//! The app's data is the library's [`sift::workspace::Workspace`]; the app adds only what is
//! about showing it.

pub mod apply;
pub mod frame;
pub mod jobs;
pub mod panels;
pub mod plots;
pub mod poll;
pub mod shell;
pub mod state;
pub mod table;
pub mod view3d;

#[cfg(test)]
mod tests;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use sift::export::ExportSummary;
use sift::filter::{self, FilterOutcome, Progress};
use sift::workspace::Workspace;

use jobs::Job;
use state::{AppState, Command, LoadRequest, Persisted};

pub use shell::run;

/// How `sift view` starts the app.
#[derive(Debug, Clone, Default)]
pub struct ViewOptions {
    /// What to open (None: the last dataset, else nothing).
    pub open: Option<LoadRequest>,
    /// Save a screenshot here once loaded, then exit.
    pub screenshot: Option<PathBuf>,
    /// Window size in points.
    pub size: Option<[f32; 2]>,
    /// Focus this episode (dataset index) once loaded.
    pub focus: Option<usize>,
    /// Show the rotated copies in the 3D view.
    pub show_rotated: bool,
    /// Scrub the focused episode to this step.
    pub step: Option<usize>,
    /// Start in the review mode once loaded.
    pub review_mode: bool,
}

/// Messages of the load job.
pub enum LoadMsg {
    /// What it is doing.
    Stage(String),
    /// Finished.
    Done(Box<Workspace>),
    /// Failed, with the whole error chain.
    Failed(String),
}

/// Messages of the filter job.
pub enum FilterMsg {
    /// Progress of the run.
    Progress(Progress),
    /// Finished.
    Done(Box<FilterOutcome>),
    /// Failed or cancelled.
    Failed(String),
}

/// Messages of the export job.
pub enum ExportMsg {
    /// Chunks done of all.
    Progress(usize, usize),
    /// Finished.
    Done(ExportSummary, PathBuf, f64),
    /// Cancelled: nothing was written.
    Cancelled(PathBuf),
    /// Failed.
    Failed(String),
}

/// What the job views show: (status, fraction done) per running job.
#[derive(Debug, Clone, Default)]
pub struct JobsView {
    /// The filter job.
    pub filter: Option<(String, Option<f32>)>,
    /// The export job.
    pub export: Option<(String, Option<f32>)>,
}

/// Screenshot mode: wait for the load, give the layout a few frames, capture, save, exit.
#[derive(Debug, Clone)]
pub(crate) struct ScreenshotPlan {
    path: PathBuf,
    frames_ready: u32,
    requested: bool,
    /// Filled by the integration's callback once the pixels are read.
    image: Arc<std::sync::Mutex<Option<Arc<egui::ColorImage>>>>,
}

/// The app.
pub struct SiftApp {
    /// Everything the views render.
    pub state: AppState,
    load: Option<Job<LoadMsg>>,
    filter: Option<Job<FilterMsg>>,
    /// The statistic the running filter selects by (its turns' scores are shown by it).
    filter_statistic: filter::Statistic,
    export: Option<Job<ExportMsg>>,
    /// "Open in Rerun": a line for the log when done.
    rerun: Option<Job<std::result::Result<String, String>>>,
    pending: Vec<Command>,
    screenshot: Option<ScreenshotPlan>,
    /// Set when a screenshot was written or failed (the test and `--screenshot` read it).
    pub screenshot_result: Option<Result<PathBuf, String>>,
    last_frame: Option<Instant>,
    initial_focus: Option<usize>,
    initial_step: Option<usize>,
    initial_review: bool,
    /// The remembered theta of the remembered dataset, applied when that dataset opens again.
    restore_theta: Option<(PathBuf, f64)>,
}

impl SiftApp {
    /// A new app; `options.open` starts loading on the first frame.
    pub fn new(options: &ViewOptions, persisted: Option<Persisted>) -> Self {
        let mut state = AppState::default();
        let mut pending = Vec::new();
        let open = options.open.clone().or_else(|| {
            persisted
                .as_ref()
                .and_then(|p| p.last_dataset.clone())
                .filter(|p| p.exists())
                .map(|dataset| LoadRequest {
                    dataset,
                    layout: persisted.as_ref().and_then(|p| p.layout),
                    ..LoadRequest::default()
                })
        });
        if let Some(p) = &persisted {
            if let Some(t) = p.theta {
                state.theta = sift::selection::clamp_theta(t);
            }
            if let Some(s) = p.sort {
                state.table.sort = s;
            }
        }
        state.scene.show_rotated = [options.show_rotated; 2];
        if let Some(req) = open {
            pending.push(Command::Open(req));
        }
        SiftApp {
            state,
            load: None,
            filter: None,
            filter_statistic: filter::Statistic::Mean,
            export: None,
            rerun: None,
            pending,
            screenshot: options.screenshot.clone().map(|path| ScreenshotPlan {
                path,
                frames_ready: 0,
                requested: false,
                image: Arc::default(),
            }),
            screenshot_result: None,
            last_frame: None,
            initial_focus: options.focus,
            initial_step: options.step,
            initial_review: options.review_mode,
            restore_theta: persisted
                .as_ref()
                .and_then(|p| Some((p.last_dataset.clone()?, p.theta?))),
        }
    }

    /// Queues a command for the next frame.
    #[cfg(test)]
    pub fn push(&mut self, command: Command) {
        self.pending.push(command);
    }

    /// The persisted part of the state.
    pub fn persisted(&self) -> Persisted {
        Persisted {
            last_dataset: self.state.data.as_ref().map(|d| d.path.clone()),
            last_result: self.state.data.as_ref().and_then(|d| d.result_path.clone()),
            theta: Some(self.state.theta),
            sort: Some(self.state.table.sort),
            layout: self.state.data.as_ref().and_then(|d| d.layout_override),
        }
    }

    /// One frame: drain the jobs, draw, apply what the user did.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let mut commands = std::mem::take(&mut self.pending);
        self.poll_jobs(&mut commands);
        self.input(&ctx, &mut commands);
        self.advance_playback(&ctx, &mut commands);
        self.draw(ui, &mut commands);
        for command in commands {
            self.apply(&ctx, command);
        }
        self.screenshot_step(&ctx);
    }

    fn jobs_view(&self) -> JobsView {
        JobsView {
            filter: self.filter.as_ref().map(|j| (j.status.clone(), j.fraction)),
            export: self.export.as_ref().map(|j| (j.status.clone(), j.fraction)),
        }
    }
}
