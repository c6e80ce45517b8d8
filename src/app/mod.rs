//! The desktop app (egui/eframe): histograms, a draggable theta_conf, the live expert subset,
//! the episode table and detail, a 3D view with the symmetry copies, and background filter and
//! export jobs.
//!
//! Structure (after egui's demo and rerun's viewer): [`state`] holds plain structs, the
//! `*_ui` functions in [`panels`] and [`view3d`] render them and emit [`Command`]s, and
//! [`SiftApp::apply`] is the one place that changes the state. Work that takes longer than a
//! frame runs on named threads ([`jobs`]) that report through bounded channels.
#![allow(clippy::print_stderr)]

pub mod jobs;
pub mod panels;
pub mod state;
pub mod view3d;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;

use sift::export::{ExportRequest, ExportSummary};
use sift::filter::{self, FilterConfig, FilterOutcome, Progress, Threshold};
use sift::formats::Overwrite;
use sift::formats::result::{SelectionFile, write_result, write_selection};
use sift::selection::SelectionEntry;

use jobs::Job;
use state::{AppState, Command, DatasetView, Level, LoadRequest, Persisted, SortColumn};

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
}

/// Messages of the load job.
pub enum LoadMsg {
    /// What it is doing.
    Stage(String),
    /// Finished.
    Done(Box<DatasetView>),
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
struct ScreenshotPlan {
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

    fn draw(&mut self, ui: &mut egui::Ui, out: &mut Vec<Command>) {
        let jobs = self.jobs_view();
        let loading = self.load.as_ref().map(|j| j.status.clone());
        egui::Panel::top("menu").show(ui, |ui| {
            egui::MenuBar::new().ui(ui, |ui| {
                ui.menu_button("File", |ui| {
                    if ui.button("Open dataset folder (.zarr)…").clicked() {
                        out.push(Command::BrowseOpen { folder: true });
                    }
                    if ui.button("Open dataset file (.hdf5)…").clicked() {
                        out.push(Command::BrowseOpen { folder: false });
                    }
                    if ui.button("Open result…").clicked() {
                        out.push(Command::BrowseResult);
                    }
                    if ui
                        .add_enabled(
                            self.state.data.is_some(),
                            egui::Button::new("Save selection as…"),
                        )
                        .clicked()
                    {
                        out.push(Command::BrowseSave);
                    }
                });
                ui.separator();
                panels::summary_ui(ui, &self.state);
            });
        });
        egui::Panel::bottom("status").show(ui, |ui| {
            ui.horizontal(|ui| {
                if let Some(status) = &loading {
                    ui.spinner();
                    ui.label(status);
                }
                panels::log_ui(ui, &self.state);
            });
        });
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    panels::open_ui(ui, &self.state, out);
                    ui.separator();
                    panels::threshold_ui(ui, &self.state, out);
                    ui.separator();
                    panels::jobs_ui(ui, &self.state, &jobs, out);
                });
            });
        egui::Panel::right("episode")
            .resizable(true)
            .default_size(ui.available_width() * 0.4)
            .show(ui, |ui| {
                ui.heading("Episode");
                panels::detail_ui(ui, &self.state, out);
                ui.separator();
                view3d::scene_ui(ui, &self.state, out);
            });
        egui::CentralPanel::default().show(ui, |ui| {
            if self.state.data.is_none() {
                ui.centered_and_justified(|ui| {
                    ui.heading(match &loading {
                        Some(s) => format!("Loading: {s}"),
                        None => "Drop a dataset here, or File > Open".to_string(),
                    });
                });
                return;
            }
            let plot_height = (ui.available_height() * 0.42).clamp(150.0, 300.0);
            let width = ui.available_width();
            ui.horizontal(|ui| {
                let w = (width - 16.0) / 3.0;
                ui.allocate_ui(egui::vec2(w, plot_height), |ui| {
                    ui.vertical(|ui| {
                        ui.strong("Return");
                        panels::return_histogram_ui(ui, &self.state);
                    });
                });
                ui.allocate_ui(egui::vec2(w, plot_height), |ui| {
                    ui.vertical(|ui| {
                        ui.strong("Confidence");
                        panels::confidence_histogram_ui(ui, &mut self.state, out);
                    });
                });
                ui.allocate_ui(egui::vec2(w, plot_height), |ui| {
                    ui.vertical(|ui| {
                        ui.strong("Return vs confidence");
                        panels::scatter_ui(ui, &self.state, out);
                    });
                });
            });
            ui.separator();
            panels::table_ui(ui, &mut self.state, out);
        });
    }

    /// Keyboard shortcuts and dropped files.
    fn input(&mut self, ctx: &egui::Context, out: &mut Vec<Command>) {
        let typing = ctx.egui_wants_keyboard_input();
        ctx.input(|i| {
            if !typing {
                if i.key_pressed(egui::Key::Space) {
                    out.push(Command::TogglePlay);
                }
                if i.key_pressed(egui::Key::ArrowDown) || i.key_pressed(egui::Key::N) {
                    out.push(Command::StepFocus(1));
                }
                if i.key_pressed(egui::Key::ArrowUp) || i.key_pressed(egui::Key::P) {
                    out.push(Command::StepFocus(-1));
                }
                let step = self.state.playback.step;
                if i.key_pressed(egui::Key::ArrowRight) {
                    out.push(Command::SetStep(step + 1));
                }
                if i.key_pressed(egui::Key::ArrowLeft) {
                    out.push(Command::SetStep(step.saturating_sub(1)));
                }
            }
            for file in &i.raw.dropped_files {
                out.push(dropped(file.path()));
            }
        });
    }

    fn advance_playback(&mut self, ctx: &egui::Context, out: &mut Vec<Command>) {
        let now = Instant::now();
        let dt_s = self
            .last_frame
            .map_or(0.0, |t| now.duration_since(t).as_secs_f64().min(0.1));
        self.last_frame = Some(now);
        if self.state.playback.playing {
            let len = self.state.focus_len();
            let steps = dt_s / f64::from(sift::trifinger::STEP_DT_S) + self.state.playback.carry;
            let whole = steps.floor();
            self.state.playback.carry = steps - whole;
            let next = self.state.playback.step + whole as usize;
            if next + 1 >= len {
                out.push(Command::SetStep(len.saturating_sub(1)));
                out.push(Command::TogglePlay);
            } else if whole > 0.0 {
                out.push(Command::SetStep(next));
            }
            ctx.request_repaint();
        }
    }

    fn poll_jobs(&mut self, out: &mut Vec<Command>) {
        if let Some(job) = &mut self.load {
            for m in job.drain() {
                match m {
                    LoadMsg::Stage(s) => job.status = s,
                    LoadMsg::Done(view) => {
                        let view = *view;
                        for w in &view.warnings {
                            self.state.log(Level::Warning, w.clone());
                        }
                        self.state.log(
                            Level::Info,
                            format!(
                                "opened {}: {} episodes, {} transitions{}{} in {:.2} s",
                                view.name(),
                                view.ds.n_episodes(),
                                view.ds.n_transitions(),
                                view.labels_path
                                    .as_ref()
                                    .map(|p| format!(", labels {}", state::display_name(p)))
                                    .unwrap_or_default(),
                                view.result_path
                                    .as_ref()
                                    .map(|p| format!(", result {}", state::display_name(p)))
                                    .unwrap_or_default(),
                                job.started.elapsed().as_secs_f64()
                            ),
                        );
                        let path = view.path.clone();
                        set_dataset(&mut self.state, view);
                        if let Some((p, theta)) = self.restore_theta.take()
                            && p == path
                        {
                            out.push(Command::SetTheta(theta));
                        }
                        if let Some(e) = self.initial_focus.take() {
                            out.push(Command::Focus(e));
                            if let Some(step) = self.initial_step.take() {
                                out.push(Command::SetStep(step));
                            }
                        }
                    }
                    LoadMsg::Failed(e) => self.state.log(Level::Error, e),
                }
            }
            if job.finished() {
                self.load = None;
            }
        }
        if let Some(job) = &mut self.filter {
            for m in job.drain() {
                match m {
                    FilterMsg::Progress(p) => match p {
                        Progress::Turn { turn, n_positive } => {
                            job.status =
                                format!("turn {}: {n_positive} positive episodes", turn + 1);
                            job.fraction = Some(0.0);
                        }
                        Progress::Epoch {
                            turn,
                            epoch,
                            epochs,
                            loss,
                        } => {
                            job.status = format!(
                                "turn {} epoch {}/{epochs}: loss {loss:.4}",
                                turn + 1,
                                epoch + 1
                            );
                            job.fraction = Some((epoch + 1) as f32 / epochs.max(1) as f32);
                        }
                        Progress::TurnDone {
                            turn,
                            n_selected,
                            entered,
                            left,
                            theta,
                            episodes,
                        } => {
                            // The views follow each finished turn.
                            if let Some(d) = &mut self.state.data {
                                d.statistic = self.filter_statistic;
                                d.set_scores(&episodes);
                            }
                            self.state.theta = theta;
                            self.state.recompute();
                            self.state.log(
                                Level::Info,
                                format!(
                                    "filter turn {}: {n_selected} episodes selected \
                                     (+{entered} -{left})",
                                    turn + 1
                                ),
                            );
                        }
                    },
                    FilterMsg::Done(outcome) => {
                        let outcome = *outcome;
                        let theta = outcome.result.theta_conf;
                        let turns = outcome.result.turns.len();
                        let elapsed = job.started.elapsed().as_secs_f64();
                        if let Some(d) = &mut self.state.data {
                            d.set_filter(outcome.result, Some(outcome.step_probabilities));
                            d.result_path = None;
                        }
                        self.state.theta = theta;
                        self.state.recompute();
                        self.state.sort_table();
                        self.state.log(
                            Level::Info,
                            format!("filter done: {turns} turns in {elapsed:.1} s, theta_conf {theta:.3} (File > Save selection to keep it)"),
                        );
                    }
                    FilterMsg::Failed(e) => self.state.log(Level::Error, format!("filter: {e}")),
                }
            }
            if job.finished() {
                self.filter = None;
            }
        }
        if let Some(job) = &mut self.rerun {
            for m in job.drain() {
                match m {
                    Ok(line) => self.state.log(Level::Info, line),
                    Err(e) => self.state.log(Level::Error, e),
                }
            }
            if job.finished() {
                self.rerun = None;
            }
        }
        if let Some(job) = &mut self.export {
            for m in job.drain() {
                match m {
                    ExportMsg::Progress(done, total) => {
                        job.fraction = Some(done as f32 / total.max(1) as f32);
                        job.status = format!("exporting: chunk {done} of {total}");
                    }
                    ExportMsg::Done(summary, path, seconds) => self.state.log(
                        Level::Info,
                        format!(
                            "exported {} episodes, {} transitions to {} in {seconds:.1} s",
                            summary.episodes,
                            summary.transitions,
                            path.display()
                        ),
                    ),
                    ExportMsg::Cancelled(path) => self.state.log(
                        Level::Warning,
                        format!(
                            "export cancelled; nothing was written at {}",
                            path.display()
                        ),
                    ),
                    ExportMsg::Failed(e) => {
                        self.state.log(Level::Error, format!("export failed: {e}"))
                    }
                }
            }
            if job.finished() {
                self.export = None;
            }
        }
    }

    /// The one place the state changes.
    pub fn apply(&mut self, ctx: &egui::Context, command: Command) {
        let s = &mut self.state;
        match command {
            Command::Open(request) => {
                if let Some(old) = &self.load {
                    old.cancel();
                }
                let name = state::display_name(&request.dataset);
                match Job::spawn("sift-load", ctx, format!("opening {name}"), move |r| {
                    let stage = |t: &str| r.progress(LoadMsg::Stage(t.to_string()));
                    match DatasetView::load(&request, &stage) {
                        Ok(v) => r.send(LoadMsg::Done(Box::new(v))),
                        Err(e) => r.send(LoadMsg::Failed(format!("{e:#}"))),
                    }
                }) {
                    Ok(job) => self.load = Some(job),
                    Err(e) => s.log(Level::Error, format!("cannot start the load: {e}")),
                }
            }
            Command::OpenResult(path) => {
                if let Some(d) = &mut s.data {
                    match sift::formats::result::read_result(&path, &d.ds) {
                        Ok(loaded) => {
                            let theta = loaded.theta_conf;
                            s.overrides = loaded.overrides.clone();
                            d.set_result(loaded);
                            if let Some(t) = theta {
                                s.theta = sift::selection::clamp_theta(t);
                            }
                            s.log(Level::Info, format!("opened result {}", path.display()));
                            apply_stored_selection(s);
                            s.recompute();
                            s.sort_table();
                        }
                        Err(e) => s.log(Level::Error, e.to_string()),
                    }
                }
            }
            Command::SaveResult(path) => match save_selection(s, &path) {
                Ok(()) => {
                    if let Some(d) = &mut s.data {
                        d.result_path = Some(path.clone());
                    }
                    s.log(
                        Level::Info,
                        format!("saved the selection to {}", path.display()),
                    );
                }
                Err(e) => s.log(Level::Error, format!("saving: {e:#}")),
            },
            Command::SetTheta(theta) => {
                s.theta = sift::selection::clamp_theta(theta);
                s.recompute();
            }
            Command::AdaptiveTheta => {
                if let Some(c) = s.data.as_ref().and_then(|d| d.confidence.as_ref()) {
                    let finite: Vec<f64> = c.iter().copied().filter(|v| v.is_finite()).collect();
                    s.theta = filter::adaptive_threshold(&finite, 0.96);
                    s.recompute();
                }
            }
            Command::SetStatistic(statistic) => {
                if let Some(d) = &mut s.data
                    && d.statistic != statistic
                {
                    // The scales differ (a mean of 0.96 is a min of about 0.01), so the
                    // threshold moves to keep as many episodes selected by it as before.
                    let k = d
                        .confidence
                        .as_ref()
                        .map_or(0, |c| c.iter().filter(|&&v| v >= s.theta).count());
                    d.set_statistic(statistic);
                    if let Some(c) = &d.confidence {
                        s.theta = sift::selection::threshold_selecting(c, k);
                    }
                    s.log(
                        Level::Info,
                        format!(
                            "theta_conf now applies to the {}: {:.4} keeps {k} episodes",
                            statistic.label(),
                            s.theta
                        ),
                    );
                    s.recompute();
                    s.sort_table();
                }
            }
            Command::SetOverride(e, value) => {
                match value {
                    Some(v) => s.overrides.insert(e, v),
                    None => s.overrides.remove(&e),
                };
                s.recompute();
            }
            Command::ClearOverrides => {
                s.overrides.clear();
                s.recompute();
            }
            Command::SortBy(column) => {
                if s.table.sort == column {
                    s.table.ascending = !s.table.ascending;
                } else {
                    s.table.sort = column;
                    // Scores read best first.
                    s.table.ascending = matches!(column, SortColumn::Index | SortColumn::Label);
                }
                s.sort_table();
            }
            Command::Focus(e) => focus(s, e),
            Command::StepFocus(delta) => {
                let order = &s.table.order;
                if !order.is_empty() {
                    let at = s
                        .playback
                        .episode
                        .and_then(|e| order.iter().position(|&i| i == e));
                    let next = match at {
                        Some(k) => {
                            (k as i64 + i64::from(delta)).clamp(0, order.len() as i64 - 1) as usize
                        }
                        None => 0,
                    };
                    let e = order[next];
                    focus(s, e);
                    s.table.scroll_to = Some(e);
                }
            }
            Command::SetStep(step) => {
                s.playback.step = step.min(s.focus_len().saturating_sub(1));
            }
            Command::TogglePlay => {
                if s.playback.episode.is_some() {
                    s.playback.playing = !s.playback.playing;
                    if s.playback.playing && s.playback.step + 1 >= s.focus_len() {
                        s.playback.step = 0;
                    }
                    s.playback.carry = 0.0;
                }
            }
            Command::SetColouring(c) => s.colouring = c,
            Command::EditFilter(f) => s.filter_form = f,
            Command::EditExport(f) => s.export_form = f,
            Command::EditOpenPath(p) => s.open_path = p,
            Command::EditScene(scene) => s.scene = scene,
            Command::ResetCamera => s.scene.camera = state::Camera::default(),
            Command::OpenInRerun => self.open_in_rerun(ctx),
            Command::BrowseExport => {
                let ext = s.export_form.format.extension();
                let name = s
                    .data
                    .as_ref()
                    .map(|d| format!("{}-selected.{ext}", d.name().trim_end_matches(".zarr")))
                    .unwrap_or_default();
                if let Some(p) = rfd::FileDialog::new().set_file_name(name).save_file() {
                    s.export_form.path = p.display().to_string();
                }
            }
            Command::BrowseOpen { folder } => {
                let dialog = rfd::FileDialog::new();
                let picked = if folder {
                    dialog.pick_folder()
                } else {
                    dialog
                        .add_filter("HDF5 / MCAP", &["hdf5", "h5", "mcap"])
                        .pick_file()
                };
                if let Some(dataset) = picked {
                    self.pending.push(Command::Open(LoadRequest {
                        dataset,
                        ..LoadRequest::default()
                    }));
                }
            }
            Command::BrowseResult => {
                if let Some(p) = rfd::FileDialog::new()
                    .add_filter("JSON", &["json"])
                    .pick_file()
                {
                    self.pending.push(Command::OpenResult(p));
                }
            }
            Command::BrowseSave => {
                if let Some(p) = rfd::FileDialog::new()
                    .add_filter("JSON", &["json"])
                    .set_file_name("selection.json")
                    .save_file()
                {
                    self.pending.push(Command::SaveResult(p));
                }
            }
            Command::RunFilter => self.start_filter(ctx),
            Command::CancelFilter => {
                if let Some(j) = &mut self.filter {
                    j.cancel();
                    j.status = "cancelling…".into();
                }
            }
            Command::Export => self.start_export(ctx),
            Command::CancelExport => {
                if let Some(j) = &mut self.export {
                    j.cancel();
                    j.status = "cancelling…".into();
                }
            }
        }
    }

    #[cfg(feature = "rerun")]
    fn open_in_rerun(&mut self, ctx: &egui::Context) {
        use sift::export::rerun::{RerunRequest, RerunSink, log_episodes, viewer_on_path};
        if self.rerun.is_some() {
            return;
        }
        let (Some(data), Some(e)) = (&self.state.data, self.state.playback.episode) else {
            return;
        };
        let ds = data.ds.clone();
        let steps = data.step_probabilities.clone();
        let request = RerunRequest {
            episodes: vec![e],
            rotations: self.state.scene.show_rotated.iter().any(|&r| r),
        };
        let file_index = data.file_index(e);
        let stem = data.name().trim_end_matches(".zarr").to_string();
        let job = Job::spawn("sift-rerun", ctx, "logging to Rerun", move |r| {
            let (sink, done) = if viewer_on_path() {
                (
                    RerunSink::Spawn,
                    format!("sent episode {file_index} to the Rerun viewer"),
                )
            } else {
                let path =
                    std::env::temp_dir().join(format!("sift-{stem}-episode-{file_index}.rrd"));
                let done = format!(
                    "no `rerun` on PATH (pip install rerun-sdk==0.36.3): saved {}; open it with `rerun {}`",
                    path.display(),
                    path.display()
                );
                (RerunSink::Save(path, Overwrite::Replace), done)
            };
            let outcome = log_episodes(&ds, &request, steps.as_deref().map(Vec::as_slice), &sink);
            r.send(outcome.map(|()| done).map_err(|e| e.to_string()));
        });
        match job {
            Ok(job) => self.rerun = Some(job),
            Err(e) => self
                .state
                .log(Level::Error, format!("cannot start Rerun logging: {e}")),
        }
    }

    #[cfg(not(feature = "rerun"))]
    fn open_in_rerun(&mut self, _ctx: &egui::Context) {
        self.state.log(
            Level::Warning,
            "this build of Sift has no Rerun support (feature `rerun`)",
        );
    }

    fn start_filter(&mut self, ctx: &egui::Context) {
        if self.filter.is_some() {
            return;
        }
        let Some(data) = &self.state.data else { return };
        let ds = data.ds.clone();
        let form = self.state.filter_form.clone();
        let mut config = FilterConfig::for_task(ds.layout().task);
        config.epochs = form.epochs;
        config.max_turns = form.max_turns;
        config.seed = form.seed;
        config.statistic = form.statistic;
        config.max_growth = form.max_growth;
        self.filter_statistic = form.statistic;
        config.threshold = if form.adaptive {
            Threshold::Adaptive { cap: 0.96 }
        } else {
            Threshold::Fixed { theta: form.theta }
        };
        if form.real_negatives {
            config.negatives.low_confidence_transition = 1.0;
        }
        match Job::spawn("sift-filter", ctx, "starting the filter", move |r| {
            let outcome = filter::run(&ds, &config, r.cancel_flag(), &mut |p| {
                // Turn results must arrive; epoch ticks may be dropped.
                match p {
                    Progress::Epoch { .. } => r.progress(FilterMsg::Progress(p)),
                    _ => r.send(FilterMsg::Progress(p)),
                }
            });
            match outcome {
                Ok(o) => r.send(FilterMsg::Done(Box::new(o))),
                Err(e) => r.send(FilterMsg::Failed(e.to_string())),
            }
        }) {
            Ok(job) => self.filter = Some(job),
            Err(e) => self
                .state
                .log(Level::Error, format!("cannot start the filter: {e}")),
        }
    }

    fn start_export(&mut self, ctx: &egui::Context) {
        if self.export.is_some() {
            self.state
                .log(Level::Warning, "an export is already running");
            return;
        }
        let Some(data) = &self.state.data else { return };
        let form = self.state.export_form.clone();
        let target = PathBuf::from(form.path.trim());
        if target.as_os_str().is_empty() {
            self.state
                .log(Level::Error, "export: choose a target path first");
            return;
        }
        let episodes: Vec<usize> = (0..data.ds.n_episodes())
            .filter(|&e| self.state.selection.mask.get(e).copied().unwrap_or(false))
            .collect();
        let request = ExportRequest {
            episodes,
            augment: form.augment,
            format: form.format,
            overwrite: if form.overwrite {
                Overwrite::Replace
            } else {
                Overwrite::Refuse
            },
            labels: data.labels.clone(),
        };
        let ds = data.ds.clone();
        match Job::spawn("sift-export", ctx, "exporting", move |r| {
            let started = Instant::now();
            let result = sift::export::export(&ds, &request, &target, &|done, total| {
                if r.cancelled() {
                    return Err(sift::SiftError::Cancelled);
                }
                r.progress(ExportMsg::Progress(done, total));
                Ok(())
            });
            match result {
                Ok(summary) => r.send(ExportMsg::Done(
                    summary,
                    target,
                    started.elapsed().as_secs_f64(),
                )),
                Err(sift::SiftError::Cancelled) => r.send(ExportMsg::Cancelled(target)),
                Err(e) => r.send(ExportMsg::Failed(e.to_string())),
            }
        }) {
            Ok(job) => self.export = Some(job),
            Err(e) => self
                .state
                .log(Level::Error, format!("cannot start the export: {e}")),
        }
    }

    fn screenshot_step(&mut self, ctx: &egui::Context) {
        let Some(plan) = &mut self.screenshot else {
            return;
        };
        let image = plan.image.lock().ok().and_then(|mut g| g.take());
        if let Some(image) = image {
            let path = plan.path.clone();
            self.screenshot_result = Some(
                write_png(&path, &image)
                    .map(|()| path)
                    .map_err(|e| format!("{e:#}")),
            );
            self.screenshot = None;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        let ready = self.load.is_none()
            && self.pending.is_empty()
            && (self.state.data.is_some() || !self.state.log.is_empty());
        if ready && !plan.requested {
            plan.frames_ready += 1;
            // A few frames so that plots settle their bounds before the capture.
            if plan.frames_ready >= 4 {
                plan.requested = true;
                let slot = plan.image.clone();
                let repaint = ctx.clone();
                ctx.request_screenshot(move |image| {
                    if let Ok(mut g) = slot.lock() {
                        *g = Some(image);
                    }
                    repaint.request_repaint();
                });
            }
        }
        ctx.request_repaint();
    }
}

fn dropped(path: &Path) -> Command {
    if path.extension().is_some_and(|e| e == "json") {
        Command::OpenResult(path.to_path_buf())
    } else {
        Command::Open(LoadRequest {
            dataset: path.to_path_buf(),
            ..LoadRequest::default()
        })
    }
}

fn focus(s: &mut AppState, e: usize) {
    let Some(data) = &s.data else { return };
    if e >= data.ds.n_episodes() {
        return;
    }
    if s.playback.episode != Some(e) {
        s.playback = state::Playback {
            episode: Some(e),
            ..state::Playback::default()
        };
    }
    s.cache.ensure(data, e);
}

/// A minimal selection file carries its own selection; show it as overrides of an empty
/// threshold so that exports and the summary use exactly what the file says.
fn apply_stored_selection(s: &mut AppState) {
    if let Some(d) = &s.data
        && let Some(sel) = &d.stored_selection
    {
        for (i, &v) in sel.iter().enumerate() {
            s.overrides.entry(i).or_insert(v);
        }
    }
}

fn set_dataset(s: &mut AppState, view: DatasetView) {
    let theta = view.filter.as_ref().map(|f| f.theta_conf);
    s.overrides.clear();
    s.open_path = view.path.display().to_string();
    s.playback = state::Playback::default();
    s.cache = state::EpisodeCache::default();
    if s.export_form.path.is_empty() {
        s.export_form.path = view
            .path
            .with_file_name(format!(
                "{}-selected.zarr",
                view.name().trim_end_matches(".zarr")
            ))
            .display()
            .to_string();
    }
    if let Some(f) = &view.filter {
        let first = view.ds.origin().first_episode;
        for o in &f.overrides {
            if let Some(i) = o.index.checked_sub(first) {
                s.overrides.insert(i, o.selected);
            }
        }
    }
    s.data = Some(view);
    apply_stored_selection(s);
    if let Some(t) = theta {
        s.theta = sift::selection::clamp_theta(t);
    }
    s.recompute();
    s.sort_table();
}

/// Writes the current selection: a whole filter result when there is one (theta, selected and
/// overrides updated), else a minimal selection file.
fn save_selection(s: &AppState, path: &Path) -> Result<()> {
    let Some(d) = &s.data else {
        anyhow::bail!("no dataset loaded")
    };
    let first = d.ds.origin().first_episode;
    let overrides: Vec<SelectionEntry> = s
        .overrides
        .iter()
        .map(|(&i, &v)| SelectionEntry {
            index: first + i,
            selected: v,
        })
        .collect();
    match &d.filter {
        Some(f) => {
            let mut f = f.clone();
            f.theta_conf = s.theta;
            f.statistic = d.statistic;
            for e in &mut f.episodes {
                e.selected = s
                    .selection
                    .mask
                    .get(e.index - first)
                    .copied()
                    .unwrap_or(false);
            }
            f.overrides = overrides;
            write_result(
                path,
                &f,
                d.step_probabilities.as_deref().map(Vec::as_slice),
                Overwrite::Replace,
            )?;
        }
        None => {
            let file = SelectionFile {
                version: sift::filter::run::RESULT_VERSION,
                theta_conf: None,
                episodes: (0..d.ds.n_episodes())
                    .map(|i| SelectionEntry {
                        index: first + i,
                        selected: s.selection.mask[i],
                    })
                    .collect(),
                overrides: Vec::new(),
            };
            write_selection(path, &file, Overwrite::Replace)?;
        }
    }
    Ok(())
}

/// Encodes an RGBA screenshot as PNG, atomically.
fn write_png(path: &Path, image: &egui::ColorImage) -> Result<()> {
    let [w, h] = image.size;
    let mut bytes = Vec::with_capacity(w * h * 4);
    for c in &image.pixels {
        bytes.extend_from_slice(&c.to_srgba_unmultiplied());
    }
    let mut encoded = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut encoded, w as u32, h as u32);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&bytes)?;
    }
    sift::formats::atomic::write_file(path, Overwrite::Replace, |f| {
        use std::io::Write;
        f.write_all(&encoded)
            .map_err(|e| sift::SiftError::io(path, "writing", e))
    })?;
    Ok(())
}

impl eframe::App for SiftApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_none() && self.screenshot_result.is_none() {
            eframe::set_value(storage, eframe::APP_KEY, &self.persisted());
        }
    }
}

/// Opens the app window and runs until it is closed.
pub fn run(options: ViewOptions) -> Result<()> {
    let size = options.size.unwrap_or([1600.0, 1000.0]);
    let screenshot = options.screenshot.is_some();
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("Sift")
            .with_inner_size(size)
            .with_drag_and_drop(true),
        persist_window: !screenshot,
        ..Default::default()
    };
    let result: std::rc::Rc<std::cell::RefCell<Option<Result<PathBuf, String>>>> =
        Default::default();
    let out = result.clone();
    eframe::run_native(
        "Sift",
        native,
        Box::new(move |cc| {
            let persisted = if screenshot {
                None
            } else {
                cc.storage
                    .and_then(|s| eframe::get_value::<Persisted>(s, eframe::APP_KEY))
            };
            cc.egui_ctx.set_visuals(egui::Visuals::dark());
            Ok(Box::new(Recorder {
                app: SiftApp::new(&options, persisted),
                out,
            }))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window could not be opened: {e}"))?;
    match result.borrow_mut().take() {
        Some(Ok(path)) => {
            eprintln!("wrote {}", path.display());
            Ok(())
        }
        Some(Err(e)) => anyhow::bail!("screenshot: {e}"),
        None if screenshot => anyhow::bail!("screenshot: the window closed before one was taken"),
        None => Ok(()),
    }
}

/// Passes the screenshot outcome out of eframe's closure.
struct Recorder {
    app: SiftApp,
    out: std::rc::Rc<std::cell::RefCell<Option<Result<PathBuf, String>>>>,
}

impl eframe::App for Recorder {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.app.ui(ui, frame);
        if let Some(r) = self.app.screenshot_result.clone() {
            *self.out.borrow_mut() = Some(r);
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.app.save(storage);
    }
}
