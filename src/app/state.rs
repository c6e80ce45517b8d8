//! The app's state: plain structs the `*_ui` functions render, and the [`Command`]s that are the
//! only way to change them (applied in one place, `SiftApp::apply`).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use sift::dataset::{FieldName, Task};
use sift::export::ExportFormat;
use sift::filter::{EpisodeScore, FilterOutcome, Statistic, Threshold};
use sift::formats::ReadOptions;
use sift::selection::{Overrides, ScoreAxis, SelectionView};
use sift::symmetry::{Rotation, Symmetry};
use sift::workspace::{
    FilterOptions, OpenRequest, Recipe, ResultChoice, ReviewChoice, ThresholdChoice, Workspace,
};
use sift::{Dataset, LayoutKind};

pub use sift::workspace::display_name;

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
    /// The review file (default: the `<stem>.review.csv` sidecar, created by the first label).
    pub review: Option<PathBuf>,
    /// A LeRobot dataset's observation features, in order (default: `observation.state`, then
    /// every other 1-D float `observation.*`).
    pub obs_features: Option<Vec<String>>,
}

impl LoadRequest {
    /// The library's open request (the sidecars by default).
    pub fn open_request(&self) -> OpenRequest {
        OpenRequest {
            dataset: self.dataset.clone(),
            read: ReadOptions {
                layout: self.layout,
                obs_features: self.obs_features.clone(),
                ..ReadOptions::default()
            },
            labels: self.labels.clone(),
            result: self
                .result
                .clone()
                .map_or(ResultChoice::Sidecar, ResultChoice::File),
            review: self
                .review
                .clone()
                .map_or(ReviewChoice::Sidecar, ReviewChoice::File),
        }
    }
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
    /// The fused rank of return and classifier.
    Fused,
    /// The spread of the selection statistic over the classifiers.
    Uncertainty,
    /// The distance in behaviour to the fused rank's top half.
    Typical,
    /// Policy label.
    Label,
    /// Selected.
    Selected,
    /// The review label (expert, not expert, none).
    Reviewed,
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
    pub fn ensure(&mut self, view: &Workspace, episode: usize) {
        if self.episode == Some(episode) {
            return;
        }
        let Some(ep) = view.ds.episodes().get(episode) else {
            return;
        };
        if !view.ds.layout().is_trifinger() {
            // No arena, no rotations: the feature plots read the dataset directly.
            self.rows = Default::default();
            self.episode = Some(episode);
            return;
        }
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

/// Settings of a filter run started from the app: a recipe and the settings the form shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterForm {
    /// The recipe the settings below change (its other settings stay).
    pub recipe: Recipe,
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
    /// At most this many training steps per classifier a turn (`None`: every epoch in full).
    pub max_steps_per_turn: Option<usize>,
    /// The classifier's weight in the fused rank (`None`: the recipe's for the data's task).
    pub classifier_weight: Option<f64>,
    /// Measure the expert share and cut there instead of the top half (the fused recipe; on by
    /// default).
    pub estimate_share: bool,
    /// Seed.
    pub seed: u64,
}

impl Default for FilterForm {
    /// The default recipe, as `sift filter` runs it.
    fn default() -> Self {
        FilterForm::of_recipe(Recipe::Robust, Task::Push)
    }
}

impl FilterForm {
    /// The form filled with a recipe's settings for a task.
    pub fn of_recipe(recipe: Recipe, task: Task) -> Self {
        let config = recipe.config(task);
        let (adaptive, theta) = match config.threshold {
            Threshold::Fixed { theta } => (false, theta),
            Threshold::Adaptive { cap } => (true, cap),
        };
        FilterForm {
            recipe,
            epochs: config.epochs,
            max_turns: config.max_turns,
            adaptive,
            real_negatives: config.negatives.low_confidence_transition > 0.0,
            theta,
            statistic: config.statistic,
            max_growth: config.max_growth,
            max_steps_per_turn: config.max_steps_per_turn,
            classifier_weight: None,
            estimate_share: config.estimate_share,
            seed: config.seed,
        }
    }

    /// This form's epochs, turns and seed on another form.
    pub fn with_schedule(self, epochs: usize, max_turns: usize, seed: u64) -> Self {
        FilterForm {
            epochs,
            max_turns,
            seed,
            ..self
        }
    }

    /// `recipe` for `task`, keeping this form's epochs, turns and seed.
    pub fn switch_to(&self, recipe: Recipe, task: Task) -> Self {
        FilterForm::of_recipe(recipe, task).with_schedule(self.epochs, self.max_turns, self.seed)
    }

    /// The form as overrides of its recipe (what the run's config is built from).
    pub fn options(&self) -> FilterOptions {
        FilterOptions {
            recipe: self.recipe,
            seed: Some(self.seed),
            epochs: Some(self.epochs),
            max_turns: Some(self.max_turns),
            real_negatives: Some(self.real_negatives),
            statistic: Some(self.statistic),
            threshold: Some(if self.adaptive {
                ThresholdChoice::Adaptive
            } else {
                ThresholdChoice::Fixed(self.theta)
            }),
            max_growth: Some(self.max_growth),
            max_steps_per_turn: Some(self.max_steps_per_turn),
            classifier_weight: self.classifier_weight,
            estimate_share: Some(self.estimate_share),
            ..FilterOptions::default()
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

/// An answer of the review mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReviewAnswer {
    /// The focused episode is expert (key E).
    Expert,
    /// It is not (key N).
    NotExpert,
    /// No answer; the next (key S).
    Skip,
}

/// One step of the review history, for undo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReviewStep {
    /// The episode (dataset index).
    pub episode: usize,
    /// Its label before the step (a skip changes none).
    pub before: Option<bool>,
    /// Whether the step was a skip.
    pub skip: bool,
}

/// The review mode: the queue of episodes whose label would help most, and what was answered.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReviewState {
    /// Whether the mode is on (its keys active, the queue's head focused and playing).
    pub active: bool,
    /// Unreviewed, unskipped episodes, most useful first ([`sift::selection::review_queue`]).
    pub queue: Vec<usize>,
    /// Episodes skipped in this session (back in the queue after an undo).
    pub skipped: std::collections::BTreeSet<usize>,
    /// Label changes and skips, oldest first (U undoes the last).
    pub history: Vec<ReviewStep>,
    /// The score the queue is ordered around ([`sift::selection::review_centre`]); `None`
    /// without scores.
    pub centre: Option<f64>,
}

/// Everything the views render.
pub struct AppState {
    /// The dataset, once loaded.
    pub data: Option<Workspace>,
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
    /// The review mode.
    pub review: ReviewState,
    /// The feature whose components the episode panel plots for data without a 3D arena (empty:
    /// the first feature).
    pub feature_plot: String,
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
            feature_plot: String::new(),
            colouring: Colouring::Selection,
            filter_form: FilterForm::default(),
            export_form: ExportForm::default(),
            open_path: String::new(),
            log: Vec::new(),
            theta_handle: None,
            review: ReviewState::default(),
        }
    }
}

impl AppState {
    /// Recomputes the review queue from the scores, theta and labels (when the mode is on).
    /// Without scores the episodes are asked from the median return outwards.
    pub fn refresh_review_queue(&mut self) {
        let Some(data) = &self.data else {
            self.review.queue.clear();
            self.review.centre = None;
            return;
        };
        let mut asked = data.reviewed.clone();
        asked.extend(self.review.skipped.iter().map(|&e| (e, false)));
        self.review.queue = match &data.confidence {
            Some(c) => {
                // The spread was measured on the result's statistic only.
                let uncertainty = data
                    .uncertainty
                    .as_deref()
                    .filter(|_| data.filter.as_ref().map(|f| f.statistic) == Some(data.statistic));
                let prior = data.filter.as_ref().and_then(|f| f.labels_prior());
                let centre = sift::selection::review_centre(
                    c,
                    data.statistic,
                    &data.reviewed,
                    self.theta,
                    prior,
                );
                self.review.centre = Some(centre);
                sift::selection::review_queue(c, uncertainty, centre, &asked)
            }
            None => {
                self.review.centre = None;
                let q = sift::filter::fusion::quantiles(&data.returns);
                sift::selection::review_queue(&q, None, 0.5, &asked)
            }
        };
    }

    /// The rule the queue follows, in words.
    pub fn review_rule(&self) -> &'static str {
        match self.data.as_ref().and_then(|d| d.confidence.as_ref()) {
            Some(_) => sift::selection::REVIEW_QUEUE_RULE,
            None => {
                "no scores yet: from the median return outwards (run the filter for a better queue)"
            }
        }
    }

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
                SortColumn::Fused => (f64_key(data.confidence_fused.as_ref(), i), String::new()),
                SortColumn::Uncertainty => (f64_key(data.uncertainty.as_ref(), i), String::new()),
                SortColumn::Typical => (f64_key(data.typical_distance.as_ref(), i), String::new()),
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
                SortColumn::Reviewed => (
                    match data.reviewed.get(&i) {
                        Some(true) => 2.0,
                        Some(false) => 1.0,
                        None => 0.0,
                    },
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
    /// Plot this feature's components in the episode panel (data without a 3D arena).
    ChooseFeature(String),
    /// Set theta_conf to the valley of the confidence histogram.
    AdaptiveTheta,
    /// Apply theta_conf to another statistic of p(expert), keeping the number selected.
    SetStatistic(Statistic),
    /// Label an episode expert (`Some(true)`: selected whatever its score), not expert
    /// (`Some(false)`: never selected) or unreviewed (`None`), and write the review file.
    SetOverride(usize, Option<bool>),
    /// Drop every review label (undoable one by one).
    ClearOverrides,
    /// Start the review mode: focus and play the queue's first episode.
    StartReview,
    /// Leave the review mode (the labels stay).
    StopReview,
    /// Answer for the focused episode and go on to the next in the queue.
    Review(ReviewAnswer),
    /// Undo the last review step and focus its episode.
    UndoReview,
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
    /// Where the confidence plot draws theta this frame (`None`: no plot).
    SetThetaHandle(Option<ThetaHandle>),
    /// The table scrolled to the requested row.
    ScrolledTo,
    /// A background job's status line and fraction done.
    JobStatus(JobKind, String, Option<f32>),
    /// A background job's thread has ended.
    JobEnded(JobKind),
    /// A line for the status log.
    Log(Level, String),
    /// The load job finished: show this dataset.
    Loaded(Handoff<Workspace>),
    /// A filter turn finished: show its scores at its threshold.
    FilterTurn {
        /// The statistic the run selects by.
        statistic: Statistic,
        /// The turn's threshold.
        theta: f64,
        /// Every episode's scores.
        episodes: Vec<EpisodeScore>,
        /// The turn in a line, for the log.
        summary: String,
    },
    /// The filter run finished.
    FilterDone(Box<FilterOutcome>),
    /// Playback's fractional step carried to the next frame.
    SetPlaybackCarry(f64),
}

/// The background jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// Opening a dataset.
    Load,
    /// A filter run.
    Filter,
    /// An export.
    Export,
    /// Logging to Rerun.
    Rerun,
}

/// A value moved out of a job into [`SiftApp::apply`](super::SiftApp::apply) by a command; it
/// can be taken once. Commands compare by identity for it.
pub struct Handoff<T>(Arc<Mutex<Option<T>>>);

impl<T> Clone for Handoff<T> {
    fn clone(&self) -> Self {
        Handoff(Arc::clone(&self.0))
    }
}

impl<T> Handoff<T> {
    /// Wraps a value.
    pub fn new(value: T) -> Self {
        Handoff(Arc::new(Mutex::new(Some(value))))
    }

    /// The value, the first time.
    pub fn take(&self) -> Option<T> {
        self.0.lock().ok().and_then(|mut v| v.take())
    }
}

impl<T> PartialEq for Handoff<T> {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl<T> std::fmt::Debug for Handoff<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Handoff(..)")
    }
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
