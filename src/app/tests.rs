//! Click-through tests of the app with egui_kittest (no GPU: egui runs headless and the tests
//! read the accessibility tree and the state).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

use super::state::{Command, LoadRequest};
use super::{SiftApp, ViewOptions};
use sift::export::ExportFormat;
use sift::selection::SelectionView;

fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample.zarr")
}

fn harness(open: Option<LoadRequest>) -> Harness<'static, SiftApp> {
    let app = SiftApp::new(
        &ViewOptions {
            open,
            ..ViewOptions::default()
        },
        None,
    );
    Harness::builder()
        .with_size(egui::vec2(1600.0, 1000.0))
        .build_ui_state(|ui, app: &mut SiftApp| app.show(ui), app)
}

/// Steps frames until `done` holds (background jobs need real time). The bound only turns a
/// hung job into a failure: the default's run with its share check takes a minute or two on
/// the sample beside the other tests on two cores.
fn run_until(h: &mut Harness<'_, SiftApp>, what: &str, done: impl Fn(&SiftApp) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        h.step();
        std::thread::sleep(Duration::from_millis(5));
        assert!(
            start.elapsed() < Duration::from_secs(900),
            "timed out waiting for {what}; log: {:?}",
            h.state().state.log
        );
    }
    // Let the views catch up with the new state.
    h.run_steps(3);
}

fn loaded_sample() -> Harness<'static, SiftApp> {
    let mut h = harness(Some(LoadRequest {
        dataset: sample(),
        ..LoadRequest::default()
    }));
    run_until(&mut h, "the sample to load", |a| a.state.data.is_some());
    h
}

/// The sample with its review labels kept in `review` (never beside the shipped sample).
fn loaded_sample_reviewing(review: &Path) -> Harness<'static, SiftApp> {
    let mut h = harness(Some(LoadRequest {
        dataset: sample(),
        review: Some(review.to_path_buf()),
        ..LoadRequest::default()
    }));
    run_until(&mut h, "the sample to load", |a| a.state.data.is_some());
    h
}

/// A fresh app on the sample with `result` instead of its shipped one, once loaded.
fn reopen_sample_with(result: PathBuf) -> Harness<'static, SiftApp> {
    let mut h = harness(Some(LoadRequest {
        dataset: sample(),
        result: Some(result),
        ..LoadRequest::default()
    }));
    run_until(&mut h, "the reload", |a| a.state.data.is_some());
    h
}

/// The loaded dataset's confidences.
fn confidence(app: &SiftApp) -> &[f64] {
    app.state
        .data
        .as_ref()
        .unwrap()
        .confidence
        .as_deref()
        .unwrap()
}

/// What the core computes for the app's current theta and overrides.
fn core_view(app: &SiftApp) -> SelectionView {
    let data = app.state.data.as_ref().unwrap();
    let mut view = SelectionView::default();
    view.update(&data.columns(), app.state.theta, &app.state.overrides);
    view
}

#[test]
fn the_sample_opens_with_its_result_and_labels() {
    let h = loaded_sample();
    let app = h.state();
    let data = app.state.data.as_ref().unwrap();
    assert_eq!(data.ds.n_episodes(), 40);
    assert!(
        data.confidence.is_some(),
        "the shipped result is opened with the sample"
    );
    assert!(
        data.expert.is_some(),
        "the labels sidecar is opened with the sample"
    );
    assert!(
        data.step_probabilities.is_some(),
        "per-step curves are shipped too"
    );
    assert_eq!(app.state.theta, data.filter.as_ref().unwrap().theta_conf);
    // The summary bar shows the same numbers as the core.
    let core = core_view(app);
    assert_eq!(app.state.selection, core);
    let text = format!("selected {} episodes", core.summary.episodes);
    assert!(
        h.query_by_label_contains(&text).is_some(),
        "summary shows '{text}'"
    );
    let c = core.summary.confusion.unwrap();
    let metrics = format!("precision {:.1}%", 100.0 * c.precision().unwrap());
    assert!(
        h.query_by_label_contains(&metrics).is_some(),
        "summary shows '{metrics}'"
    );
}

#[test]
fn the_labels_best_cut_is_shown_and_used_on_click() {
    let mut h = loaded_sample();
    let q = h
        .state()
        .state
        .data
        .as_ref()
        .unwrap()
        .ranking
        .expect("the sample has labels");
    // The sample's shipped result ranks its 19 experts well but not perfectly.
    assert!(q.auc > 0.8 && q.auc < 1.0, "{q:?}");
    assert!(q.best_threshold.is_finite() && q.best_threshold < h.state().state.theta);
    let text = format!("labels' best cut {:.3}", q.rounded_threshold(3));
    assert!(h.query_by_label_contains(&text).is_some(), "shows '{text}'");
    h.get_by_label("Use").click();
    h.run_steps(2);
    let app = h.state();
    assert_eq!(app.state.theta, q.rounded_threshold(3));
    let c = app.state.selection.summary.confusion.unwrap();
    assert_eq!(
        c, q.best,
        "the selection at the best cut is the one the labels chose"
    );
}

#[test]
fn every_widget_has_an_accessible_name() {
    // `run` settles the UI and then runs kittest's accessibility check (it panics on a widget
    // without a name): once empty, once with the sample and a focused episode.
    let mut empty = harness(None);
    empty.run();
    let mut h = loaded_sample();
    h.state_mut().push(Command::Focus(3));
    h.run();
    assert_eq!(h.state().state.playback.episode, Some(3));
}

/// Drags the theta line of the confidence plot from where it is to `target`, in five moves.
fn drag_theta_to(h: &mut Harness<'_, SiftApp>, target: f64) {
    let handle = h
        .state()
        .state
        .theta_handle
        .expect("the confidence plot is drawn");
    let start = egui::pos2(handle.x_of(h.state().state.theta), handle.y_mid);
    let end = egui::pos2(handle.x_of(target), handle.y_mid);
    h.hover_at(start);
    h.step();
    h.drag_at(start);
    h.step();
    for k in 1..=5 {
        h.hover_at(start + (end - start) * (k as f32 / 5.0));
        h.step();
    }
    h.drop_at(end);
    h.step();
}

#[test]
fn dragging_theta_on_the_plot_updates_everything_in_the_same_frame() {
    let mut h = loaded_sample();
    let before = h.state().state.selection.summary.episodes;
    let target_theta = 0.999;
    drag_theta_to(&mut h, target_theta);
    let app = h.state();
    let theta = app.state.theta;
    // One pixel of the plot is about 0.002 of confidence.
    assert!((theta - target_theta).abs() < 0.01, "theta {theta}");
    let core = core_view(app);
    assert_eq!(
        app.state.selection, core,
        "selection, histograms and summary match the core"
    );
    let conf = confidence(app);
    let expected = conf.iter().filter(|&&c| c >= theta).count();
    assert_eq!(core.summary.episodes, expected);
    assert!(
        expected < before,
        "a higher theta selects fewer ({expected} vs {before})"
    );
    let bars: u32 = app.state.selection.confidence_selected.iter().sum();
    assert_eq!(
        bars as usize, expected,
        "the selected bars hold the selected episodes"
    );
    let returns_bars: u32 = app.state.selection.returns_selected.iter().sum();
    assert_eq!(returns_bars as usize, expected);
    // The views drawn in the next frame show the new numbers.
    h.step();
    let text = format!("selected {expected} episodes");
    assert!(
        h.query_by_label_contains(&text).is_some(),
        "summary shows '{text}'"
    );
}

#[test]
fn review_labels_and_table_sorting() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("sample.review.csv");
    let mut h = loaded_sample_reviewing(&review);
    h.state_mut().push(Command::SetTheta(1.0));
    h.run_steps(2);
    assert_eq!(h.state().state.selection.summary.episodes, 0);
    // Include episode 5 by its row's button.
    h.state_mut().push(Command::SetOverride(5, Some(true)));
    h.run_steps(2);
    assert!(h.state().state.selection.mask[5]);
    assert_eq!(h.state().state.selection.summary.episodes, 1);
    // The label is in the review file at once.
    let written = std::fs::read_to_string(&review).unwrap();
    assert_eq!(written, "episode,is_expert\n5,1\n");
    // Sort by the mean confidence, best first.
    h.get_by_label("mean p").click();
    h.run_steps(2);
    let app = h.state();
    let conf = confidence(app);
    let order = &app.state.table.order;
    assert_eq!(order.len(), 40);
    assert!(
        order.windows(2).all(|w| conf[w[0]] >= conf[w[1]]),
        "descending confidence"
    );
    // Keyboard: next episode focuses the first row.
    h.key_press(egui::Key::N);
    h.run_steps(2);
    assert_eq!(
        h.state().state.playback.episode,
        Some(h.state().state.table.order[0])
    );
    assert_eq!(
        h.state().state.cache.episode,
        h.state().state.playback.episode
    );
}

fn export_to(h: &mut Harness<'_, SiftApp>, target: &Path, format: ExportFormat, augment: bool) {
    let mut form = h.state().state.export_form.clone();
    form.path = target.display().to_string();
    form.format = format;
    form.augment = augment;
    h.state_mut().push(Command::EditExport(form));
    h.run_steps(2);
}

#[test]
fn export_job_writes_a_dataset_that_loads_back() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("selected.zarr");
    let mut h = loaded_sample();
    export_to(&mut h, &target, ExportFormat::V1, true);
    let n_selected = h.state().state.selection.summary.episodes;
    assert!(n_selected > 0);
    // The export button of the jobs panel.
    h.get_by_label(&format!("Export {} episodes", 3 * n_selected))
        .click();
    h.step();
    run_until(&mut h, "the export to finish", |a| {
        a.export.is_none() && !a.pending.contains(&Command::Export)
    });
    let log = &h.state().state.log;
    assert!(
        log.iter().any(|l| l.text.starts_with("exported")),
        "{log:?}"
    );
    let back = sift::formats::read(&target, &sift::formats::ReadOptions::default()).unwrap();
    assert_eq!(back.n_episodes(), 3 * n_selected);
    let data = h.state().state.data.as_ref().unwrap();
    let selected_rows: usize = (0..40)
        .filter(|&e| h.state().state.selection.mask[e])
        .map(|e| data.lens[e])
        .sum();
    assert_eq!(back.n_transitions(), 3 * selected_rows);
    // The labels came along.
    assert!(sift::formats::labels_sidecar(&target).is_file());
}

#[test]
fn cancelling_an_export_leaves_nothing_at_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("cancelled.npz");
    let mut h = loaded_sample();
    // Select everything so that the export has many chunks to cancel between.
    h.state_mut().push(Command::SetTheta(0.0));
    h.run_steps(2);
    export_to(&mut h, &target, ExportFormat::Npz, true);
    // Start and cancel in the same frame: the job sees the flag at its first chunk.
    h.state_mut().push(Command::Export);
    h.state_mut().push(Command::CancelExport);
    h.step();
    run_until(&mut h, "the export to stop", |a| a.export.is_none());
    let log = &h.state().state.log;
    assert!(
        log.iter().any(|l| l.text.contains("export cancelled")),
        "{log:?}"
    );
    assert!(!target.exists(), "nothing at the target");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(leftovers.is_empty(), "no temporary files: {leftovers:?}");
}

#[test]
fn saving_the_selection_keeps_theta_and_overrides() {
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("mine.json");
    let mut h = loaded_sample_reviewing(&dir.path().join("first.review.csv"));
    h.state_mut().push(Command::SetTheta(0.9));
    h.state_mut().push(Command::SetOverride(2, Some(true)));
    h.state_mut().push(Command::SaveResult(saved.clone()));
    h.run_steps(2);
    let before = h.state().state.selection.mask.clone();
    assert!(sift::formats::result::steps_sidecar(&saved).is_file());
    // Reopen the dataset with the saved result (and another, empty review file): the result's
    // overrides become review labels.
    let mut h2 = harness(Some(LoadRequest {
        dataset: sample(),
        result: Some(saved),
        review: Some(dir.path().join("second.review.csv")),
        ..LoadRequest::default()
    }));
    run_until(&mut h2, "the reload", |a| a.state.data.is_some());
    let app = h2.state();
    assert_eq!(app.state.theta, 0.9);
    assert_eq!(app.state.overrides.get(&2), Some(&true));
    assert_eq!(
        app.state.data.as_ref().unwrap().reviewed.get(&2),
        Some(&true)
    );
    assert_eq!(app.state.selection.mask, before);
    assert!(
        !dir.path().join("second.review.csv").exists(),
        "opening writes nothing"
    );
}

#[test]
fn the_review_keys_label_skip_and_undo_and_write_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("sample.review.csv");
    let mut h = loaded_sample_reviewing(&review);
    h.get_by_label("Start review").click();
    h.run_steps(2);
    let app = h.state();
    assert!(app.state.review.active);
    let queue = app.state.review.queue.clone();
    assert_eq!(queue.len(), 40);
    // The queue's head is focused and playing.
    let first = queue[0];
    assert_eq!(app.state.playback.episode, Some(first));
    assert!(app.state.playback.playing);
    // The queue's order: closest to theta in units of uncertainty.
    let data = app.state.data.as_ref().unwrap();
    let c = data.confidence.as_ref().unwrap();
    let u = data.uncertainty.as_ref().unwrap();
    let margin = |e: usize| (c[e] - app.state.theta).abs() / (u[e] + 0.01);
    assert!(queue.windows(2).all(|w| margin(w[0]) <= margin(w[1])));
    // E: expert, and on to the next.
    h.key_press(egui::Key::E);
    h.run_steps(2);
    let second = h.state().state.playback.episode.unwrap();
    assert_ne!(second, first);
    assert!(
        h.state().state.selection.mask[first],
        "a reviewed expert is selected"
    );
    // N: not expert.
    h.key_press(egui::Key::N);
    h.run_steps(2);
    assert!(
        !h.state().state.selection.mask[second],
        "a reviewed non-expert is not"
    );
    let third = h.state().state.playback.episode.unwrap();
    // S: skipped, no label.
    h.key_press(egui::Key::S);
    h.run_steps(2);
    let data = h.state().state.data.as_ref().unwrap();
    assert_eq!(data.reviewed.len(), 2);
    assert!(!data.reviewed.contains_key(&third));
    assert!(!h.state().state.review.queue.contains(&third));
    // The shipped result's mean p is no quantile: the labels do not move the queue's centre.
    assert_ne!(data.statistic, sift::filter::Statistic::Fused);
    assert_eq!(h.state().state.review.centre, Some(h.state().state.theta));
    let mut lines: Vec<String> = std::fs::read_to_string(&review)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    lines.sort();
    let mut expect = vec![
        "episode,is_expert".to_string(),
        format!("{first},1"),
        format!("{second},0"),
    ];
    expect.sort();
    assert_eq!(lines, expect);
    assert!(
        h.query_by_label_contains("2 reviewed: 1 expert, 1 not")
            .is_some()
    );
    // U undoes the skip (the episode is back, focused), then the N.
    h.key_press(egui::Key::U);
    h.run_steps(2);
    assert_eq!(h.state().state.playback.episode, Some(third));
    assert!(h.state().state.review.queue.contains(&third));
    h.key_press(egui::Key::U);
    h.run_steps(2);
    assert_eq!(h.state().state.playback.episode, Some(second));
    let data = h.state().state.data.as_ref().unwrap();
    assert_eq!(data.reviewed.len(), 1);
    assert_eq!(
        std::fs::read_to_string(&review).unwrap(),
        format!("episode,is_expert\n{first},1\n")
    );
    // Outside the mode N steps through the table again and E does nothing.
    h.get_by_label("Stop review").click();
    h.run_steps(2);
    h.key_press(egui::Key::E);
    h.run_steps(2);
    assert_eq!(h.state().state.data.as_ref().unwrap().reviewed.len(), 1);
}

#[test]
fn retraining_with_the_labels_honours_them() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("sample.review.csv");
    // Label the top episode by return not expert and the bottom one expert: the run must
    // select by the labels whatever the scores say.
    let returns = {
        let h = loaded_sample();
        h.state().state.data.as_ref().unwrap().returns.clone()
    };
    let order = sift::filter::top_fraction(&returns, 1.0 / 40.0);
    let best = order[0];
    let worst = (0..40)
        .min_by(|&a, &b| returns[a].total_cmp(&returns[b]))
        .unwrap();
    std::fs::write(
        &review,
        format!("episode,is_expert,note\n{best},0,odd\n{worst},1,\n"),
    )
    .unwrap();
    let mut h = loaded_sample_reviewing(&review);
    let mut form = h.state().state.filter_form.clone();
    form.max_turns = 2;
    form.epochs = 2;
    h.state_mut().push(Command::EditFilter(form));
    h.run_steps(2);
    h.get_by_label("Retrain with my labels").click();
    h.step();
    run_until(&mut h, "the retrain", |a| {
        a.filter.is_none()
            && a.state
                .data
                .as_ref()
                .unwrap()
                .filter
                .as_ref()
                .is_some_and(|f| f.review.is_some())
    });
    let app = h.state();
    let f = app.state.data.as_ref().unwrap().filter.as_ref().unwrap();
    let r = f.review.as_ref().unwrap();
    assert_eq!((r.experts, r.not_experts), (1, 1));
    assert!(f.episodes[best].reviewed && !f.episodes[best].selected);
    assert!(f.episodes[worst].reviewed && f.episodes[worst].selected);
    assert!(!app.state.selection.mask[best] && app.state.selection.mask[worst]);
    // A run reads the review file and leaves it as it was.
    assert!(std::fs::read_to_string(&review).unwrap().contains("odd"));
}

#[test]
fn switching_to_the_min_keeps_the_count_and_the_log_axis_drags_and_saves() {
    use sift::filter::Statistic;
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("by-min.json");
    let mut h = loaded_sample();
    h.state_mut().push(Command::SetTheta(0.5));
    h.run_steps(2);
    let k = h.state().state.selection.summary.episodes;
    assert!(k > 0 && k < 40, "{k}");
    h.state_mut().push(Command::SetStatistic(Statistic::Min));
    // The plot's bounds follow the new axis over a few frames.
    h.run_steps(6);
    let app = h.state();
    let data = app.state.data.as_ref().unwrap();
    assert_eq!(data.statistic, Statistic::Min);
    assert_eq!(
        data.confidence, data.confidence_min,
        "theta applies to the min"
    );
    assert_eq!(app.state.selection.summary.episodes, k, "same count");
    assert_eq!(app.state.selection.confidence_all.len(), 48, "log bins");
    assert_eq!(app.state.selection, core_view(app));
    // The histogram's x is log10 p: drag theta to 0.01 and it lands near it.
    let handle = app
        .state
        .theta_handle
        .expect("the confidence plot is drawn");
    assert_eq!(handle.axis, sift::selection::ScoreAxis::Log10);
    drag_theta_to(&mut h, 0.01);
    let theta = h.state().state.theta;
    assert!((theta.log10() + 2.0).abs() < 0.05, "theta {theta}");
    let expected = confidence(h.state())
        .iter()
        .filter(|&&c| c >= theta)
        .count();
    assert_eq!(h.state().state.selection.summary.episodes, expected);
    // Saved and reopened, the selection is still by the min.
    h.state_mut().push(Command::SaveResult(saved.clone()));
    h.run_steps(2);
    let before = h.state().state.selection.mask.clone();
    let h2 = reopen_sample_with(saved);
    let app = h2.state();
    assert_eq!(app.state.data.as_ref().unwrap().statistic, Statistic::Min);
    assert_eq!(app.state.theta, theta);
    assert_eq!(app.state.selection.mask, before);
}

#[test]
fn a_typed_path_opens_a_dataset() {
    let mut h = harness(None);
    h.run();
    let typed = sample().display().to_string();
    h.state_mut().push(Command::EditOpenPath(typed.clone()));
    h.step();
    h.get_by_role_and_label(egui::accesskit::Role::Button, "Open")
        .click();
    h.step();
    run_until(&mut h, "the typed dataset", |a| a.state.data.is_some());
    assert_eq!(h.state().state.data.as_ref().unwrap().path, sample());
    assert_eq!(h.state().state.open_path, typed);
}

#[test]
fn a_broken_dataset_is_reported_not_fatal() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(Some(LoadRequest {
        dataset: dir.path().join("missing.zarr"),
        ..LoadRequest::default()
    }));
    run_until(&mut h, "the failure", |a| {
        a.load.is_none() && !a.state.log.is_empty()
    });
    let log = &h.state().state.log;
    assert!(log[0].text.contains("missing.zarr"), "{log:?}");
    assert!(h.state().state.data.is_none());
}

#[test]
fn the_form_measures_the_share_by_default_and_the_run_config_carries_unticking_it() {
    let mut h = loaded_sample();
    assert!(h.state().state.filter_form.estimate_share, "on by default");
    h.get_by_label(
        "the loop below, then the fused rank of return and classifier, cut at the expert share \
         its classifiers measure, no higher than the top half where they separate too little \
         to be trusted or the loop stayed at its seed (the top half where they cannot)",
    );
    h.get_by_label("measure the expert share").click();
    h.run_steps(2);
    let form = &h.state().state.filter_form;
    assert!(!form.estimate_share);
    assert_eq!(form.options().estimate_share, Some(false));
    let config = form.options().config(sift::dataset::Task::Push).unwrap();
    assert!(!config.estimate_share && config.final_fusion);
    h.get_by_label("the loop below, then the top half by the fused rank of return and classifier");
}

#[test]
fn the_form_bounds_a_turns_steps_by_default_and_unticking_trains_every_epoch() {
    let mut h = loaded_sample();
    let bound = Some(sift::workspace::ROBUST_MAX_STEPS_PER_TURN);
    assert_eq!(h.state().state.filter_form.max_steps_per_turn, bound);
    let config = |h: &Harness<'_, SiftApp>| {
        let form = &h.state().state.filter_form;
        form.options().config(sift::dataset::Task::Push).unwrap()
    };
    assert_eq!(config(&h).max_steps_per_turn, bound);
    h.get_by_label("bound steps").click();
    h.run_steps(2);
    assert_eq!(h.state().state.filter_form.max_steps_per_turn, None);
    assert_eq!(config(&h).max_steps_per_turn, None);
    h.get_by_label("bound steps").click();
    h.run_steps(2);
    assert_eq!(config(&h).max_steps_per_turn, bound);
    // Sift's recipe trains every epoch, as it always has.
    h.get_by_label("Sift").click();
    h.run_steps(2);
    assert_eq!(config(&h).max_steps_per_turn, None);
}

#[test]
fn the_form_says_what_the_push_default_weighs_where_its_classifier_separates() {
    let mut h = loaded_sample();
    let trusted = "0.9 where separated at 0.85+";
    assert!(
        h.query_by_label(trusted).is_some(),
        "the push default's trusted weight shows"
    );
    let config = h
        .state()
        .state
        .filter_form
        .options()
        .config(sift::dataset::Task::Push)
        .unwrap();
    assert_eq!(
        config.trusted_classifier,
        Some(sift::workspace::PUSH_TRUSTED_CLASSIFIER)
    );
    // Without the share check there is no separation to trust.
    h.get_by_label("measure the expert share").click();
    h.run_steps(2);
    assert!(h.query_by_label(trusted).is_none());
    h.get_by_label("measure the expert share").click();
    h.run_steps(2);
    assert!(h.query_by_label(trusted).is_some());
    // A weight the analyst sets holds throughout.
    let mut form = h.state().state.filter_form.clone();
    form.classifier_weight = Some(0.6);
    h.state_mut().push(Command::EditFilter(form));
    h.run_steps(2);
    assert!(h.query_by_label(trusted).is_none());
    let form = &h.state().state.filter_form;
    let config = form.options().config(sift::dataset::Task::Push).unwrap();
    assert_eq!(
        (config.classifier_weight, config.trusted_classifier),
        (0.6, None)
    );
}

#[test]
fn a_filter_run_from_the_app_updates_the_views_per_turn() {
    let mut h = loaded_sample();
    let mut form = h.state().state.filter_form.clone();
    form.epochs = 1;
    form.max_turns = 2;
    h.state_mut().push(Command::EditFilter(form));
    h.run_steps(2);
    // Sift's recipe by its button: by the min, growth capped; epochs and turns kept.
    h.get_by_label("Sift").click();
    h.run_steps(2);
    let form = &h.state().state.filter_form;
    assert_eq!(form.statistic, sift::filter::Statistic::Min);
    assert_eq!((form.max_growth, form.theta), (Some(2.0), 0.01));
    assert_eq!((form.epochs, form.max_turns), (1, 2));
    let before = h.state().state.data.as_ref().unwrap().confidence.clone();
    h.get_by_label("Run filter").click();
    h.step();
    assert!(h.state().filter.is_some(), "the job runs");
    run_until(&mut h, "the filter run", |a| a.filter.is_none());
    let app = h.state();
    let log: Vec<&str> = app.state.log.iter().map(|l| l.text.as_str()).collect();
    assert!(
        log.iter().any(|l| l.starts_with("filter turn 1:")),
        "{log:?}"
    );
    assert!(log.iter().any(|l| l.starts_with("filter done")), "{log:?}");
    let data = app.state.data.as_ref().unwrap();
    assert_ne!(data.confidence, before, "new confidences");
    assert_eq!(data.statistic, sift::filter::Statistic::Min);
    assert_eq!(
        data.confidence, data.confidence_min,
        "the slider is on the min"
    );
    let result = data.filter.as_ref().unwrap();
    assert_eq!(result.config.max_growth, Some(2.0));
    assert_eq!(result.statistic, sift::filter::Statistic::Min);
    assert_eq!(data.step_probabilities.as_ref().unwrap().len(), 30_000);
    assert_eq!(app.state.selection, core_view(app));
}

#[test]
fn the_default_recipe_shows_its_fused_rank_uncertainty_and_diagnostics() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = loaded_sample_reviewing(&dir.path().join("sample.review.csv"));
    let mut form = h.state().state.filter_form.clone();
    assert_eq!(
        form.recipe,
        sift::workspace::Recipe::Robust,
        "the app's default"
    );
    form.epochs = 1;
    form.max_turns = 2;
    h.state_mut().push(Command::EditFilter(form));
    h.run_steps(2);
    h.get_by_label("Run filter").click();
    h.step();
    run_until(&mut h, "the filter run", |a| a.filter.is_none());
    h.run_steps(2);
    let data = h.state().state.data.as_ref().unwrap();
    assert_eq!(data.statistic, sift::filter::Statistic::Fused);
    assert_eq!(
        data.confidence, data.confidence_fused,
        "the slider is on the fused rank"
    );
    assert!(data.statistics().contains(&sift::filter::Statistic::Fused));
    let u = data.uncertainty.as_ref().unwrap();
    assert!(
        u.iter().all(|&v| v >= 0.0) && u.iter().any(|&v| v > 0.0),
        "{u:?}"
    );
    assert!(data.filter.as_ref().unwrap().diagnostics.is_some());
    // The diagnostics under the threshold, the columns in the table: the behaviour column
    // holds the distances where the push rank counted them (a run that trusted its classifier
    // did not). Clicked before the uncertainty column, whose hover text would cover it.
    h.get_by_label("Without labels");
    let data = h.state().state.data.as_ref().unwrap();
    let counted = data
        .filter
        .as_ref()
        .unwrap()
        .fused_typicality_weight()
        .is_some();
    assert_eq!(data.typical_distance.is_some(), counted);
    if let Some(d) = &data.typical_distance {
        assert!(d.iter().all(|v| v.is_finite() && *v >= 0.0), "{d:?}");
    }
    h.get_by_label("behaviour").click();
    h.run_steps(2);
    assert_eq!(
        h.state().state.table.sort,
        super::state::SortColumn::Typical
    );
    h.get_by_label("uncertainty").click();
    h.run_steps(2);
    let app = h.state();
    assert_eq!(app.state.table.sort, super::state::SortColumn::Uncertainty);
    // Review on the fused rank: a label moves the queue's centre to the cut the labels imply
    // (where the retrained filter will put it), and the queue orders around it.
    h.get_by_label("Start review").click();
    h.run_steps(2);
    assert_eq!(h.state().state.review.centre, Some(h.state().state.theta));
    h.key_press(egui::Key::N);
    h.run_steps(2);
    let state = &h.state().state;
    let data = state.data.as_ref().unwrap();
    let c = data.confidence.as_ref().unwrap();
    let u = data.uncertainty.as_ref().unwrap();
    let prior = data.filter.as_ref().and_then(|f| f.labels_prior());
    let centre = sift::selection::labels_threshold(c, &data.reviewed, prior).unwrap();
    assert!(
        centre > state.theta,
        "a non-expert near the cut moves it up"
    );
    assert_eq!(state.review.centre, Some(centre));
    let margin = |e: usize| (c[e] - centre).abs() / (u[e] + 0.01);
    assert!(
        state
            .review
            .queue
            .windows(2)
            .all(|w| margin(w[0]) <= margin(w[1]))
    );
    assert!(
        h.query_by_label_contains(&format!(
            "in the queue around {}",
            sift::workspace::short_decimal(centre, 3)
        ))
        .is_some()
    );
}

#[cfg(feature = "rerun")]
#[test]
fn open_in_rerun_saves_an_rrd_when_no_viewer_is_installed() {
    if sift::export::rerun::viewer_on_path() {
        sift::testing::skip(
            "a `rerun` viewer is on PATH; this test covers the no-viewer fallback",
            sift::testing::Prerequisite::Optional,
        );
        return;
    }
    let mut h = loaded_sample();
    h.state_mut().push(Command::Focus(3));
    h.run_steps(2);
    h.get_by_label("Open in Rerun").click();
    h.step();
    run_until(&mut h, "the rrd", |a| a.rerun.is_none());
    let line = h.state().state.log.last().unwrap().text.clone();
    assert!(line.starts_with("no `rerun` on PATH"), "{line}");
    let path = std::env::temp_dir().join("sift-sample-episode-3.rrd");
    assert!(line.contains(&path.display().to_string()), "{line}");
    assert!(std::fs::metadata(&path).unwrap().len() > 100_000);
    std::fs::remove_file(path).unwrap();
}

#[test]
fn the_last_dataset_theta_layout_and_sort_are_remembered() {
    let mut h = loaded_sample();
    h.state_mut().push(Command::SetTheta(0.8));
    h.state_mut()
        .push(Command::SortBy(super::state::SortColumn::Return));
    h.run_steps(2);
    let saved = h.state().persisted();
    assert_eq!(saved.last_dataset.as_deref(), Some(sample().as_path()));
    assert_eq!(saved.theta, Some(0.8));
    // What eframe stores is what the next start reads (RON through serde in eframe; JSON here).
    let text = serde_json::to_string(&saved).unwrap();
    let back: super::state::Persisted = serde_json::from_str(&text).unwrap();
    let next = SiftApp::new(&ViewOptions::default(), Some(back));
    assert_eq!(next.state.theta, 0.8);
    assert_eq!(next.state.table.sort, super::state::SortColumn::Return);
    assert_eq!(
        next.pending,
        [Command::Open(LoadRequest {
            dataset: sample(),
            layout: None,
            ..LoadRequest::default()
        })]
    );
    // Once the dataset is open again, the remembered theta wins over the result's own.
    let mut h = Harness::builder()
        .with_size(egui::vec2(1600.0, 1000.0))
        .build_ui_state(|ui, app: &mut SiftApp| app.show(ui), next);
    run_until(&mut h, "the reload", |a| a.state.data.is_some());
    assert_eq!(h.state().state.theta, 0.8);
}

#[test]
fn a_broken_review_file_opens_the_data_without_it_and_is_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let review = dir.path().join("sample.review.csv");
    let broken = "episode,is_expert\n3,yes\n";
    std::fs::write(&review, broken).unwrap();
    let mut h = loaded_sample_reviewing(&review);
    let app = h.state();
    assert!(app.state.data.as_ref().unwrap().review.is_none());
    assert!(
        app.state
            .log
            .iter()
            .any(|l| l.text.contains("line 2") && l.text.contains("not kept")),
        "{:?}",
        app.state.log
    );
    h.state_mut().push(Command::SetOverride(4, Some(true)));
    h.run_steps(2);
    assert!(
        h.state()
            .state
            .log
            .iter()
            .any(|l| l.text.starts_with("review:"))
    );
    assert!(
        !h.state().state.overrides.contains_key(&4),
        "nothing pinned"
    );
    assert_eq!(std::fs::read_to_string(&review).unwrap(), broken);
}

#[test]
fn a_lerobot_dataset_opens_with_feature_plots_instead_of_the_arena_and_exports_as_lerobot() {
    let lerobot =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lerobot/sample-generic");
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(Some(LoadRequest {
        dataset: lerobot,
        // Never beside the shipped fixture.
        review: Some(dir.path().join("generic.review.csv")),
        ..LoadRequest::default()
    }));
    run_until(&mut h, "the LeRobot dataset to load", |a| {
        a.state.data.is_some()
    });
    assert_eq!(h.state().state.export_form.format, ExportFormat::LeRobot);
    h.state_mut().push(Command::Focus(2));
    h.run_steps(3);
    // The episode panel plots features by name; the arena's toggles are not there.
    assert!(h.query_by_label("-120°").is_none());
    assert!(h.query_by_label("x3 with the -120 / -240 copies").is_none());
    assert_eq!(h.state().state.feature_plot, "");
    h.get_by_label("feature").click();
    h.run_steps(2);
    h.get_by_label("action").click();
    h.run_steps(2);
    assert_eq!(h.state().state.feature_plot, "action");
    // Export two reviewed experts as LeRobot.
    let target = dir.path().join("subset");
    export_to(&mut h, &target, ExportFormat::LeRobot, false);
    for e in [0, 4] {
        h.state_mut().push(Command::SetOverride(e, Some(true)));
    }
    h.run_steps(2);
    let n = h.state().state.selection.summary.episodes;
    assert!(n > 0);
    h.get_by_label(&format!("Export {n} episodes")).click();
    h.step();
    run_until(&mut h, "the export to finish", |a| {
        a.export.is_none() && !a.pending.contains(&Command::Export)
    });
    let back = sift::formats::read(&target, &sift::formats::ReadOptions::default()).unwrap();
    assert_eq!(back.n_episodes(), n);
    assert!(back.lerobot().is_some());
}
