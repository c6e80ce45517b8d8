//! The app's state: plain structs the `*_ui` functions render, and the [`Command`]s that are the
//! only way to change them (applied in one place, `SiftApp::apply`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, Result};

use sift::dataset::labels::Labels;
use sift::dataset::stats::episode_stats;
use sift::dataset::{FieldName, Task};
use sift::export::ExportFormat;
use sift::filter::{EpisodeScore, FilterResult, Statistic};
use sift::formats::result::{LoadedResult, read_result, result_sidecar};
use sift::formats::{self, ReadOptions};
use sift::selection::{EpisodeColumns, Overrides, RankingQuality, ScoreAxis, SelectionView};
use sift::symmetry::{Rotation, Symmetry};
use sift::{Dataset, LayoutKind};

/// A loaded dataset with everything derived from it once.
pub struct DatasetView {
    /// Where it came from.
    pub path: PathBuf,
    /// The layout the user forced, if any.
    pub layout_override: Option<LayoutKind>,
    /// The arrays.
    pub ds: Arc<Dataset>,
    /// Return per episode.
    pub returns: Vec<f64>,
    /// Transitions per episode.
    pub lens: Vec<usize>,
    /// Success at the last step.
    pub success: Vec<bool>,
    /// Ground truth, when labels are known.
    pub expert: Option<Vec<bool>>,
    /// The policy that made each episode (from the labels).
    pub policy: Option<Vec<String>>,
    /// The labels themselves (exports carry them along).
    pub labels: Option<Labels>,
    /// Where the labels came from.
    pub labels_path: Option<PathBuf>,
    /// The score theta_conf applies to, per episode, when a result is loaded or a filter ran:
    /// a copy of the column of [`DatasetView::statistic`].
    pub confidence: Option<Vec<f64>>,
    /// Which statistic of p(expert) `confidence` is (the result's, until the analyst picks
    /// another).
    pub statistic: Statistic,
    /// Mean p(expert) per episode (filter results only).
    pub confidence_mean: Option<Vec<f64>>,
    /// Minimum p(expert) per episode.
    pub confidence_min: Option<Vec<f64>>,
    /// 10th percentile.
    pub confidence_p10: Option<Vec<f64>>,
    /// How well the confidence ranks the labelled experts (when both exist), with the best
    /// threshold in hindsight. Follows `confidence` (see [`DatasetView::refresh_ranking`]).
    pub ranking: Option<RankingQuality>,
    /// Per-step p(expert) of every transition.
    pub step_probabilities: Option<Arc<Vec<f32>>>,
    /// The filter result the confidences came from (kept for saving).
    pub filter: Option<FilterResult>,
    /// Where the result came from.
    pub result_path: Option<PathBuf>,
    /// What the load noticed (shown in the log).
    pub warnings: Vec<String>,
    /// The stored selection of a result without confidences (a minimal selection file).
    pub stored_selection: Option<Vec<bool>>,
}

/// What to load.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadRequest {
    /// The dataset.
    pub dataset: PathBuf,
    /// A result or selection file (default: the `<stem>.result.json` sidecar if present).
    pub result: Option<PathBuf>,
    /// Labels (default: the `<stem>.labels.csv` sidecar if present).
    pub labels: Option<PathBuf>,
    /// Observation layout override (default: detected).
    pub layout: Option<LayoutKind>,
}

impl DatasetView {
    /// Loads a dataset, its labels and its result (blocking; run on a job thread).
    pub fn load(request: &LoadRequest, stage: &dyn Fn(&str)) -> Result<Self> {
        stage("reading the dataset");
        let options = ReadOptions {
            layout: request.layout,
            ..ReadOptions::default()
        };
        let ds = formats::read(&request.dataset, &options)?;
        stage("computing episode statistics");
        let stats = episode_stats(&ds);
        let returns: Vec<f64> = stats.iter().map(|s| s.return_).collect();
        let lens: Vec<usize> = ds.episodes().iter().map(|e| e.len).collect();
        let success: Vec<bool> = stats.iter().map(|s| s.success).collect();
        stage("reading labels");
        let labels_path = request.labels.clone().or_else(|| {
            let sidecar = formats::labels_sidecar(&request.dataset);
            sidecar.is_file().then_some(sidecar)
        });
        let labels = match &labels_path {
            Some(p) => Some(formats::read_labels(p)?),
            None => None,
        };
        let (expert, policy) = match &labels {
            Some(l) => {
                let rows = l.for_dataset(&ds)?;
                (
                    Some(rows.iter().map(|r| r.is_expert).collect()),
                    Some(rows.iter().map(|r| r.policy.clone()).collect()),
                )
            }
            None => (None, None),
        };
        let mut view = DatasetView {
            path: request.dataset.clone(),
            layout_override: request.layout,
            ds: Arc::new(ds),
            returns,
            lens,
            success,
            expert,
            policy,
            labels,
            labels_path,
            confidence: None,
            statistic: Statistic::Mean,
            confidence_mean: None,
            confidence_min: None,
            confidence_p10: None,
            ranking: None,
            step_probabilities: None,
            filter: None,
            result_path: None,
            warnings: Vec::new(),
            stored_selection: None,
        };
        let result_path = request.result.clone().or_else(|| {
            let sidecar = result_sidecar(&request.dataset);
            sidecar.is_file().then_some(sidecar)
        });
        if let Some(p) = result_path {
            stage("reading the filter result");
            let loaded = read_result(&p, &view.ds)
                .with_context(|| format!("opening the result {}", p.display()))?;
            view.set_result(loaded);
        }
        Ok(view)
    }

    /// Takes the confidences of a result file.
    pub fn set_result(&mut self, loaded: LoadedResult) {
        self.warnings.extend(loaded.warnings.iter().cloned());
        match loaded.filter {
            Some(f) => self.set_filter(f, loaded.step_probabilities),
            None => {
                // A minimal selection: no scores, only what it selects.
                self.confidence = None;
                self.confidence_mean = None;
                self.confidence_min = None;
                self.confidence_p10 = None;
                self.step_probabilities = None;
                self.filter = None;
                self.stored_selection = Some(loaded.selected);
            }
        }
        self.refresh_ranking();
        self.result_path = Some(loaded.path);
    }

    /// Takes a filter result (from a file or a run in the app): the per-episode columns are
    /// derived from its episode scores, in one place.
    pub fn set_filter(&mut self, result: FilterResult, step_probabilities: Option<Vec<f32>>) {
        self.statistic = result.statistic;
        self.set_scores(&result.episodes);
        self.step_probabilities = step_probabilities.map(Arc::new);
        self.stored_selection = None;
        self.filter = Some(result);
    }

    /// Takes the episode scores (a result, or a filter turn in the app) and what follows.
    pub fn set_scores(&mut self, episodes: &[EpisodeScore]) {
        let first = self.ds.origin().first_episode;
        let column = |get: fn(&EpisodeScore) -> f64| {
            let mut v = vec![f64::NAN; self.ds.n_episodes()];
            for e in episodes {
                if let Some(i) = e.index.checked_sub(first).filter(|&i| i < v.len()) {
                    v[i] = get(e);
                }
            }
            v
        };
        self.confidence_mean = Some(column(|e| e.confidence));
        self.confidence_min = Some(column(|e| e.min));
        self.confidence_p10 = Some(column(|e| e.p10));
        self.set_statistic(self.statistic);
    }

    /// Makes `statistic` the score theta_conf applies to (when the result has scores).
    pub fn set_statistic(&mut self, statistic: Statistic) {
        self.statistic = statistic;
        let column = match statistic {
            Statistic::Mean => &self.confidence_mean,
            Statistic::Min => &self.confidence_min,
            Statistic::P10 => &self.confidence_p10,
        };
        if column.is_some() {
            self.confidence = column.clone();
        }
        self.refresh_ranking();
    }

    /// Recomputes [`DatasetView::ranking`] after the confidence changed (once, not per frame).
    pub fn refresh_ranking(&mut self) {
        self.ranking = match (&self.confidence, &self.expert) {
            (Some(c), Some(e)) => RankingQuality::of(c, e),
            _ => None,
        };
    }

    /// The columns the selection is computed from.
    pub fn columns(&self) -> EpisodeColumns<'_> {
        EpisodeColumns {
            returns: &self.returns,
            lens: &self.lens,
            confidence: self.confidence.as_deref(),
            axis: ScoreAxis::of(self.statistic),
            expert: self.expert.as_deref(),
        }
    }

    /// The dataset's task.
    pub fn task(&self) -> Task {
        self.ds.layout().task
    }

    /// The file index of dataset episode `e`.
    pub fn file_index(&self, e: usize) -> usize {
        self.ds.origin().first_episode + e
    }

    /// Per-step p(expert) of one episode.
    pub fn episode_probabilities(&self, e: usize) -> Option<&[f32]> {
        let rows = self.ds.episodes().get(e)?.rows();
        self.step_probabilities.as_ref()?.get(rows)
    }

    /// The file name, for titles.
    pub fn name(&self) -> String {
        display_name(&self.path)
    }
}

/// The last component of a path.
pub fn display_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Columns of the episode table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SortColumn {
    /// File index.
    Index,
    /// Return.
    Return,
    /// Length.
    Length,
    /// Success.
    Success,
    /// Confidence.
    Confidence,
    /// Minimum p(expert).
    Min,
    /// Policy label.
    Label,
    /// Selected.
    Selected,
}

/// The episode table's sort.
#[derive(Debug, Clone, PartialEq)]
pub struct TableState {
    /// Sorted by this column.
    pub sort: SortColumn,
    /// Ascending or descending.
    pub ascending: bool,
    /// Row order (dataset episodes), recomputed when the sort or its keys change.
    pub order: Vec<usize>,
    /// Scroll so this row is visible on the next frame.
    pub scroll_to: Option<usize>,
}

impl Default for TableState {
    fn default() -> Self {
        TableState {
            sort: SortColumn::Index,
            ascending: true,
            order: Vec::new(),
            scroll_to: None,
        }
    }
}

/// Orbit camera of the 3D view (world frame: z up, arena centre at the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Azimuth around z.
    pub yaw_rad: f32,
    /// Elevation above the floor.
    pub pitch_rad: f32,
    /// Distance from the target.
    pub distance_m: f32,
    /// The point looked at.
    pub target_m: [f32; 3],
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            yaw_rad: -0.6,
            pitch_rad: 0.75,
            distance_m: 0.75,
            target_m: [0.0, 0.0, 0.08],
        }
    }
}

/// The 3D view's toggles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneState {
    /// The camera.
    pub camera: Camera,
    /// Overlay the -120 / -240 degree copies.
    pub show_rotated: [bool; 2],
    /// Draw the cube and fingertip trajectories.
    pub show_trails: bool,
    /// Draw the fingers.
    pub show_fingers: bool,
}

impl Default for SceneState {
    fn default() -> Self {
        SceneState {
            camera: Camera::default(),
            show_rotated: [false, false],
            show_trails: true,
            show_fingers: true,
        }
    }
}

/// The focused episode and its playback.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Playback {
    /// The episode (dataset index).
    pub episode: Option<usize>,
    /// Step within it.
    pub step: usize,
    /// Playing in real time.
    pub playing: bool,
    /// Fractional step carried between frames while playing.
    pub carry: f64,
}

/// The episode's observation rows under each rotation (raw, -120, -240), computed when the
/// focus changes, so the 3D view does no maths per frame beyond projection.
#[derive(Debug, Clone, Default)]
pub struct EpisodeCache {
    /// The cached episode.
    pub episode: Option<usize>,
    /// Rows (len x obs_dim) per rotation.
    pub rows: [Vec<f32>; 3],
}

impl EpisodeCache {
    /// Makes sure the cache holds `episode` of `view`.
    pub fn ensure(&mut self, view: &DatasetView, episode: usize) {
        if self.episode == Some(episode) {
            return;
        }
        let Some(ep) = view.ds.episodes().get(episode) else {
            return;
        };
        let d = view.ds.obs_dim();
        let raw = &view.ds.observations()[ep.start * d..(ep.start + ep.len) * d];
        let symmetry = Symmetry::new(view.ds.layout());
        for (k, rotation) in Rotation::ALL.iter().enumerate() {
            let out = &mut self.rows[k];
            out.clear();
            out.resize(raw.len(), 0.0);
            for (s, o) in raw.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
                symmetry.apply_obs(*rotation, s, o);
            }
        }
        self.episode = Some(episode);
    }
}

/// Settings of a filter run started from the app.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterForm {
    /// Epochs per turn.
    pub epochs: usize,
    /// Maximum turns.
    pub max_turns: usize,
    /// Adaptive threshold.
    pub adaptive: bool,
    /// Train against real transitions of the least confident episodes too.
    pub real_negatives: bool,
    /// theta_conf of the run (when not adaptive).
    pub theta: f64,
    /// The statistic of p(expert) the run's threshold applies to.
    pub statistic: Statistic,
    /// The positives may grow by at most this factor a turn (`None`: no cap).
    pub max_growth: Option<f64>,
    /// Seed.
    pub seed: u64,
}

impl Default for FilterForm {
    fn default() -> Self {
        FilterForm {
            epochs: 20,
            max_turns: 5,
            adaptive: false,
            real_negatives: true,
            // Suits the 40-episode sample (the recipes below stop at its seed there).
            theta: 0.5,
            statistic: Statistic::Mean,
            max_growth: None,
            seed: 0,
        }
    }
}

impl FilterForm {
    /// The paper's recipe for a task (the mean p, theta_conf 0.96 push / 0.95 lift, synthetic
    /// negatives only), keeping the form's epochs, turns and seed.
    pub fn paper(&self, task: Task) -> Self {
        FilterForm {
            adaptive: false,
            real_negatives: false,
            theta: match task {
                Task::Push => 0.96,
                Task::Lift => 0.95,
            },
            statistic: Statistic::Mean,
            max_growth: None,
            ..self.clone()
        }
    }

    /// Sift's recipe, as `sift filter --recipe sift`: the min p >= 0.01, real negatives, the
    /// positives grow at most x2 a turn (the best measured on the push sets, docs/RESULTS.md).
    pub fn sift(&self, task: Task) -> Self {
        let recipe = sift::filter::FilterConfig::sift_recipe(task);
        FilterForm {
            adaptive: false,
            real_negatives: recipe.negatives.low_confidence_transition > 0.0,
            theta: match recipe.threshold {
                sift::filter::Threshold::Fixed { theta } => theta,
                sift::filter::Threshold::Adaptive { cap } => cap,
            },
            statistic: recipe.statistic,
            max_growth: recipe.max_growth,
            ..self.clone()
        }
    }
}

/// Settings of the next export.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportForm {
    /// Output format.
    pub format: ExportFormat,
    /// x3 with the rotated copies.
    pub augment: bool,
    /// Target path.
    pub path: String,
    /// Replace an existing target.
    pub overwrite: bool,
}

impl Default for ExportForm {
    fn default() -> Self {
        ExportForm {
            format: ExportFormat::V1,
            augment: false,
            path: String::new(),
            overwrite: false,
        }
    }
}

/// How bad a log line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// News.
    Info,
    /// Something worked but not fully.
    Warning,
    /// Something failed.
    Error,
}

/// A line of the status log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// Severity.
    pub level: Level,
    /// Text.
    pub text: String,
}

/// What scatter points are coloured by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colouring {
    /// Selected or not.
    Selection,
    /// Ground-truth label.
    Label,
}

/// Everything the views render.
pub struct AppState {
    /// The dataset, once loaded.
    pub data: Option<DatasetView>,
    /// theta_conf.
    pub theta: f64,
    /// Manual overrides (dataset episodes).
    pub overrides: Overrides,
    /// Derived from data, theta and overrides.
    pub selection: SelectionView,
    /// The table.
    pub table: TableState,
    /// The focused episode.
    pub playback: Playback,
    /// The 3D view.
    pub scene: SceneState,
    /// Rotated rows of the focused episode.
    pub cache: EpisodeCache,
    /// Colour the plots by ground truth.
    pub colouring: Colouring,
    /// Next filter run.
    pub filter_form: FilterForm,
    /// Next export.
    pub export_form: ExportForm,
    /// The path typed into the Open field (a fallback where no file dialog is available).
    pub open_path: String,
    /// Status lines, newest last.
    pub log: Vec<LogLine>,
    /// Screen position of theta on the confidence plot, updated each frame (tests drag it).
    pub theta_handle: Option<ThetaHandle>,
}

/// Where the confidence plot maps theta on screen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThetaHandle {
    /// Screen x of the axis' low end (confidence 0, or 1e-6 on the log axis).
    pub x_at_lo: f32,
    /// Screen x of its high end (confidence 1).
    pub x_at_hi: f32,
    /// A screen y inside the plot.
    pub y_mid: f32,
    /// How confidences map onto the plot's x.
    pub axis: ScoreAxis,
}

impl ThetaHandle {
    /// Screen x of a confidence.
    #[cfg(test)]
    pub fn x_of(&self, confidence: f64) -> f32 {
        let (lo, hi) = self.axis.range();
        let t = (self.axis.to_axis(confidence) - lo) / (hi - lo);
        self.x_at_lo + (self.x_at_hi - self.x_at_lo) * t as f32
    }
}

impl Default for AppState {
    fn default() -> Self {
        AppState {
            data: None,
            theta: 0.5,
            overrides: Overrides::new(),
            selection: SelectionView::default(),
            table: TableState::default(),
            playback: Playback::default(),
            scene: SceneState::default(),
            cache: EpisodeCache::default(),
            colouring: Colouring::Selection,
            filter_form: FilterForm::default(),
            export_form: ExportForm::default(),
            open_path: String::new(),
            log: Vec::new(),
            theta_handle: None,
        }
    }
}

impl AppState {
    /// Recomputes the selection and everything derived from it (the theta-drag hot path).
    pub fn recompute(&mut self) {
        if let Some(data) = &self.data {
            self.selection
                .update(&data.columns(), self.theta, &self.overrides);
            if self.table.sort == SortColumn::Selected {
                self.sort_table();
            }
        } else {
            self.selection = SelectionView::default();
        }
    }

    /// Sorts the table by its column (ties by index, so the order is stable).
    pub fn sort_table(&mut self) {
        let Some(data) = &self.data else {
            self.table.order.clear();
            return;
        };
        let n = data.ds.n_episodes();
        let mut order: Vec<usize> = (0..n).collect();
        let f64_key = |v: Option<&Vec<f64>>, i: usize| v.map_or(f64::NAN, |v| v[i]);
        let mask = &self.selection.mask;
        let key = |i: usize| -> (f64, String) {
            match self.table.sort {
                SortColumn::Index => (i as f64, String::new()),
                SortColumn::Return => (data.returns[i], String::new()),
                SortColumn::Length => (data.lens[i] as f64, String::new()),
                SortColumn::Success => (f64::from(u8::from(data.success[i])), String::new()),
                SortColumn::Confidence => {
                    (f64_key(data.confidence_mean.as_ref(), i), String::new())
                }
                SortColumn::Min => (f64_key(data.confidence_min.as_ref(), i), String::new()),
                SortColumn::Label => (
                    0.0,
                    data.policy
                        .as_ref()
                        .map(|p| p[i].clone())
                        .unwrap_or_default(),
                ),
                SortColumn::Selected => (
                    f64::from(u8::from(mask.get(i).copied().unwrap_or(false))),
                    String::new(),
                ),
            }
        };
        let keys: Vec<(f64, String)> = (0..n).map(key).collect();
        order.sort_by(|&a, &b| {
            let o = keys[a]
                .0
                .total_cmp(&keys[b].0)
                .then_with(|| keys[a].1.cmp(&keys[b].1));
            let o = if self.table.ascending { o } else { o.reverse() };
            o.then(a.cmp(&b))
        });
        self.table.order = order;
    }

    /// Adds a status line.
    pub fn log(&mut self, level: Level, text: impl Into<String>) {
        self.log.push(LogLine {
            level,
            text: text.into(),
        });
        if self.log.len() > 200 {
            self.log.remove(0);
        }
    }

    /// The focused episode's length.
    pub fn focus_len(&self) -> usize {
        match (&self.data, self.playback.episode) {
            (Some(d), Some(e)) => d.lens.get(e).copied().unwrap_or(0),
            _ => 0,
        }
    }
}

/// Everything a user can do; the UI functions only ever emit these.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Load a dataset (and its result and labels) in the background.
    Open(LoadRequest),
    /// Load a result or selection file for the current dataset.
    OpenResult(PathBuf),
    /// Save the current selection (theta, overrides) as a result file.
    SaveResult(PathBuf),
    /// Set theta_conf.
    SetTheta(f64),
    /// Set theta_conf to the valley of the confidence histogram.
    AdaptiveTheta,
    /// Apply theta_conf to another statistic of p(expert), keeping the number selected.
    SetStatistic(Statistic),
    /// Force an episode in (`Some(true)`), out (`Some(false)`) or back to the threshold (`None`).
    SetOverride(usize, Option<bool>),
    /// Drop every override.
    ClearOverrides,
    /// Sort the table by a column (a second click flips the direction).
    SortBy(SortColumn),
    /// Focus an episode.
    Focus(usize),
    /// Focus the next (+1) or previous (-1) episode in table order.
    StepFocus(i32),
    /// Move the scrub cursor to a step.
    SetStep(usize),
    /// Play or pause.
    TogglePlay,
    /// Colour plots by selection or label.
    SetColouring(Colouring),
    /// Run the filter in the background with the form's settings.
    RunFilter,
    /// Cancel the running filter.
    CancelFilter,
    /// Change the filter form.
    EditFilter(FilterForm),
    /// Change the export form.
    EditExport(ExportForm),
    /// Change the typed dataset path.
    EditOpenPath(String),
    /// Choose the export target in a file dialog.
    BrowseExport,
    /// Choose a dataset in a file dialog (`folder`: a `.zarr` directory; else a file).
    BrowseOpen {
        /// Pick a directory.
        folder: bool,
    },
    /// Choose a result file in a file dialog.
    BrowseResult,
    /// Choose where to save the selection.
    BrowseSave,
    /// Reset the 3D camera.
    ResetCamera,
    /// Send the focused episode (and its rotated copies when shown) to the Rerun viewer, or
    /// save an `.rrd` when no viewer is installed.
    OpenInRerun,
    /// Change the 3D view's toggles or camera.
    EditScene(SceneState),
    /// Export the selection with the form's settings.
    Export,
    /// Cancel the running export.
    CancelExport,
}

/// The persisted part of the state.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Persisted {
    /// Last dataset opened.
    pub last_dataset: Option<PathBuf>,
    /// Last result opened.
    pub last_result: Option<PathBuf>,
    /// theta_conf.
    pub theta: Option<f64>,
    /// Table sort.
    pub sort: Option<SortColumn>,
    /// Layout override of the last dataset (None: detected).
    pub layout: Option<LayoutKind>,
}

/// The fields the 3D view reads from an observation row.
#[derive(Debug, Clone)]
pub struct SceneFields {
    /// Cube orientation quaternion (x, y, z, w).
    pub orientation: std::ops::Range<usize>,
    /// Cube centre.
    pub position: std::ops::Range<usize>,
    /// Goal: a point (push) or 8 corners (lift).
    pub goal: std::ops::Range<usize>,
    /// 9 joint angles.
    pub joints: std::ops::Range<usize>,
    /// Fingertips (3 x 3).
    pub tips: std::ops::Range<usize>,
}

impl SceneFields {
    /// The ranges in a dataset's layout.
    pub fn of(ds: &Dataset) -> Self {
        let l = ds.layout();
        SceneFields {
            orientation: l.range(FieldName::ObjectOrientation),
            position: l.range(FieldName::ObjectPosition),
            goal: l.range(FieldName::DesiredGoal),
            joints: l.range(FieldName::JointPosition),
            tips: l.range(FieldName::FingertipPosition),
        }
    }
}
