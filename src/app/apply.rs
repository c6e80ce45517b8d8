//! [`SiftApp::apply`], the one place the app's state changes, and the background jobs the
//! commands start (load, filter, export, Rerun).

use std::path::{Path, PathBuf};
use std::time::Instant;

use sift::export::ExportRequest;
use sift::filter::config::ADAPTIVE_CAP;
use sift::filter::{self, Progress};
use sift::formats::Overwrite;
use sift::workspace::Workspace;

use super::jobs::Job;
use super::state::{self, AppState, Command, JobKind, Level, LoadRequest, SortColumn};
use super::{ExportMsg, FilterMsg, LoadMsg, SiftApp};

impl SiftApp {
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
                    let open = request.open_request();
                    let opened = match Workspace::open(&open, &stage) {
                        // A review file that cannot be read must not keep the data closed,
                        // nor be overwritten by the next label: open without one, and say so.
                        Err(e @ sift::SiftError::Review { .. }) => {
                            let without = sift::workspace::OpenRequest {
                                review: sift::workspace::ReviewChoice::Without,
                                ..open
                            };
                            Workspace::open(&without, &stage).map(|mut ws| {
                                ws.warnings.push(format!(
                                    "{e}; labels are not kept until the file is fixed"
                                ));
                                ws
                            })
                        }
                        other => other,
                    };
                    match opened {
                        Ok(v) => r.send(LoadMsg::Done(Box::new(v))),
                        Err(e) => r.send(LoadMsg::Failed(e.to_string())),
                    }
                }) {
                    Ok(job) => self.load = Some(job),
                    Err(e) => s.log(Level::Error, format!("cannot start the load: {e}")),
                }
            }
            Command::OpenResult(path) => {
                if let Some(d) = &mut s.data {
                    match d.open_result(&path) {
                        Ok(theta) => {
                            s.overrides = d.reviewed.clone();
                            adopt_file_overrides(s);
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
                    s.theta = filter::adaptive_threshold(&finite, ADAPTIVE_CAP);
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
                if let Some(before) = set_label(s, e, value) {
                    s.review.history.push(state::ReviewStep {
                        episode: e,
                        before,
                        skip: false,
                    });
                }
                s.recompute();
                s.refresh_review_queue();
            }
            Command::ClearOverrides => {
                let labelled: Vec<usize> = s
                    .data
                    .as_ref()
                    .map(|d| d.reviewed.keys().copied().collect())
                    .unwrap_or_default();
                for e in labelled {
                    if let Some(before) = set_label(s, e, None) {
                        s.review.history.push(state::ReviewStep {
                            episode: e,
                            before,
                            skip: false,
                        });
                    }
                }
                // Pins of a minimal selection file that are no review labels go too.
                s.overrides.clear();
                s.recompute();
                s.refresh_review_queue();
            }
            Command::StartReview => {
                s.review.active = true;
                s.review.skipped.clear();
                s.refresh_review_queue();
                match s.review.queue.first().copied() {
                    Some(e) => focus_playing(s, e),
                    None => s.log(Level::Info, "review: every episode is reviewed"),
                }
            }
            Command::StopReview => {
                s.review.active = false;
                s.playback.playing = false;
            }
            Command::Review(answer) => {
                let Some(e) = s.playback.episode else { return };
                let label = match answer {
                    state::ReviewAnswer::Expert => Some(true),
                    state::ReviewAnswer::NotExpert => Some(false),
                    state::ReviewAnswer::Skip => None,
                };
                match label {
                    Some(v) => {
                        if let Some(before) = set_label(s, e, Some(v)) {
                            s.review.history.push(state::ReviewStep {
                                episode: e,
                                before,
                                skip: false,
                            });
                        }
                        s.recompute();
                    }
                    None => {
                        s.review.skipped.insert(e);
                        s.review.history.push(state::ReviewStep {
                            episode: e,
                            before: None,
                            skip: true,
                        });
                    }
                }
                s.refresh_review_queue();
                match s.review.queue.first().copied() {
                    Some(next) => focus_playing(s, next),
                    None => s.log(Level::Info, "review: the queue is empty"),
                }
            }
            Command::UndoReview => {
                let Some(step) = s.review.history.pop() else {
                    s.log(Level::Info, "review: nothing to undo");
                    return;
                };
                if step.skip {
                    s.review.skipped.remove(&step.episode);
                } else {
                    set_label(s, step.episode, step.before);
                    s.recompute();
                }
                s.refresh_review_queue();
                focus_playing(s, step.episode);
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
            Command::ChooseFeature(name) => s.feature_plot = name,
            Command::ResetCamera => s.scene.camera = state::Camera::default(),
            Command::OpenInRerun => self.open_in_rerun(ctx),
            Command::BrowseExport => {
                let ext = s.export_form.format.extension();
                let name = s
                    .data
                    .as_ref()
                    .map(|d| format!("{}-selected.{ext}", d.stem()))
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
            Command::SetThetaHandle(handle) => s.theta_handle = handle,
            Command::ScrolledTo => s.table.scroll_to = None,
            Command::SetPlaybackCarry(carry) => s.playback.carry = carry,
            Command::Log(level, text) => s.log(level, text),
            Command::JobStatus(kind, status, fraction) => {
                let (status_slot, fraction_slot) = match kind {
                    JobKind::Load => match &mut self.load {
                        Some(j) => (&mut j.status, &mut j.fraction),
                        None => return,
                    },
                    JobKind::Filter => match &mut self.filter {
                        Some(j) => (&mut j.status, &mut j.fraction),
                        None => return,
                    },
                    JobKind::Export => match &mut self.export {
                        Some(j) => (&mut j.status, &mut j.fraction),
                        None => return,
                    },
                    JobKind::Rerun => match &mut self.rerun {
                        Some(j) => (&mut j.status, &mut j.fraction),
                        None => return,
                    },
                };
                *status_slot = status;
                if fraction.is_some() {
                    *fraction_slot = fraction;
                }
            }
            Command::JobEnded(kind) => match kind {
                JobKind::Load => self.load = None,
                JobKind::Filter => self.filter = None,
                JobKind::Export => self.export = None,
                JobKind::Rerun => self.rerun = None,
            },
            Command::Loaded(handoff) => {
                let Some(ws) = handoff.take() else { return };
                let path = ws.path.clone();
                set_dataset(s, ws);
                if let Some((p, theta)) = self.restore_theta.take()
                    && p == path
                {
                    self.pending.push(Command::SetTheta(theta));
                }
                if std::mem::take(&mut self.initial_review) {
                    self.pending.push(Command::StartReview);
                }
                if let Some(e) = self.initial_focus.take() {
                    self.pending.push(Command::Focus(e));
                    if let Some(step) = self.initial_step.take() {
                        self.pending.push(Command::SetStep(step));
                    }
                }
            }
            Command::FilterTurn {
                statistic,
                theta,
                episodes,
                summary,
            } => {
                // The views follow each finished turn.
                if let Some(d) = &mut s.data {
                    d.statistic = statistic;
                    d.set_scores(&episodes);
                }
                s.theta = theta;
                s.recompute();
                s.log(Level::Info, summary);
            }
            Command::FilterDone(outcome) => {
                let outcome = *outcome;
                let theta = outcome.result.theta_conf;
                if let Some(d) = &mut s.data {
                    d.set_filter(outcome.result, Some(outcome.step_probabilities));
                    d.result_path = None;
                }
                s.theta = theta;
                s.recompute();
                s.sort_table();
                s.refresh_review_queue();
                if s.review.active
                    && let Some(e) = s.review.queue.first().copied()
                {
                    focus_playing(s, e);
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
        let stem = data.stem();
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
        let review = data.review_labels();
        let form = self.state.filter_form.clone();
        let config = match form.options().config(ds.layout().task) {
            Ok(c) => c,
            Err(e) => {
                self.state.log(Level::Error, format!("filter: {e}"));
                return;
            }
        };
        self.filter_statistic = config.statistic;
        match Job::spawn("sift-filter", ctx, "starting the filter", move |r| {
            let outcome = filter::run_reviewed(&ds, &config, &review, r.cancel_flag(), &mut |p| {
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
        let episodes = sift::selection::episodes_of(&self.state.selection.mask);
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
}

/// Sets dataset episode `e`'s review label and the selection's pin, writing the review file;
/// returns the label it had, or `None` (logged) when the file could not be written (then
/// nothing changed).
fn set_label(s: &mut AppState, e: usize, label: Option<bool>) -> Option<Option<bool>> {
    let d = s.data.as_mut()?;
    let before = d.reviewed.get(&e).copied();
    if let Err(err) = d.set_review_label(e, label) {
        s.log(Level::Error, format!("review: {err}"));
        return None;
    }
    match label {
        Some(v) => s.overrides.insert(e, v),
        None => s.overrides.remove(&e),
    };
    Some(before)
}

/// The include/exclude overrides a result file stores (written before review labels existed,
/// or by another tool) become review labels where the review has none (one concept).
fn adopt_file_overrides(s: &mut AppState) {
    let Some(d) = &mut s.data else { return };
    let legacy: sift::selection::Overrides = d
        .file_overrides
        .iter()
        .filter(|(i, _)| !d.reviewed.contains_key(i))
        .map(|(&i, &v)| (i, v))
        .collect();
    s.overrides.extend(legacy.iter().map(|(&i, &v)| (i, v)));
    if legacy.is_empty() || d.review.is_none() {
        return;
    }
    d.adopt_review_labels(&legacy);
    s.log(
        Level::Info,
        format!(
            "the result file's {} overrides are review labels now (written with your next label)",
            legacy.len()
        ),
    );
}

/// Focuses `e` from its first step and plays it (the review mode shows each episode moving).
fn focus_playing(s: &mut AppState, e: usize) {
    focus(s, e);
    s.playback.step = 0;
    s.playback.playing = true;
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
        && let Some(sel) = d.stored_selection()
    {
        for (i, &v) in sel.iter().enumerate() {
            s.overrides.entry(i).or_insert(v);
        }
    }
}

fn set_dataset(s: &mut AppState, view: Workspace) {
    let theta = view.filter.as_ref().map(|f| f.theta_conf);
    s.overrides.clear();
    s.open_path = view.path.display().to_string();
    s.playback = state::Playback::default();
    s.cache = state::EpisodeCache::default();
    if s.export_form.path.is_empty() {
        // A LeRobot source exports as LeRobot by default (a folder, no extension).
        let lerobot = view.ds.lerobot().is_some();
        if lerobot {
            s.export_form.format = sift::export::ExportFormat::LeRobot;
        }
        let suffix = if lerobot { "" } else { ".zarr" };
        s.export_form.path = view
            .path
            .with_file_name(format!("{}-selected{suffix}", view.stem()))
            .display()
            .to_string();
    }
    // The review labels pin the selection; overrides of an older result file become labels.
    s.overrides
        .extend(view.reviewed.iter().map(|(&i, &v)| (i, v)));
    s.review = state::ReviewState::default();
    s.data = Some(view);
    adopt_file_overrides(s);
    apply_stored_selection(s);
    if let Some(t) = theta {
        s.theta = sift::selection::clamp_theta(t);
    }
    s.recompute();
    s.sort_table();
}

/// Writes the current selection (see [`Workspace::save_selection`]).
fn save_selection(s: &AppState, path: &Path) -> sift::Result<()> {
    match &s.data {
        Some(d) => d.save_selection(
            path,
            s.theta,
            &s.selection.mask,
            &s.overrides,
            Overwrite::Replace,
        ),
        None => Err(sift::SiftError::InvalidArgument("no dataset loaded".into())),
    }
}
