//! The controls around the plots: the summary bar, Open, the threshold, the filter and export
//! forms and the log. Like every `*_ui` function, each renders part of [`AppState`] and pushes
//! the user's actions as [`Command`]s; none of them changes the state itself.

use egui::{Color32, RichText, Ui};

use sift::export::ExportFormat;
use sift::filter::Statistic;
use sift::selection::ScoreAxis;
use sift::workspace::short_decimal;

use super::state::{AppState, Colouring, Command, Level};

/// Colours used throughout.
pub mod palette {
    use egui::Color32;
    /// Everything (unselected).
    pub const ALL: Color32 = Color32::from_rgb(110, 116, 128);
    /// The selection.
    pub const SELECTED: Color32 = Color32::from_rgb(66, 150, 250);
    /// Ground-truth expert.
    pub const EXPERT: Color32 = Color32::from_rgb(80, 200, 120);
    /// Ground-truth non-expert.
    pub const OTHER: Color32 = Color32::from_rgb(230, 110, 90);
    /// theta_conf.
    pub const THETA: Color32 = Color32::from_rgb(255, 200, 60);
    /// The raw episode in 3D.
    pub const RAW: Color32 = Color32::from_rgb(230, 230, 230);
    /// The -120 degree copy.
    pub const MINUS_120: Color32 = Color32::from_rgb(240, 120, 200);
    /// The -240 degree copy.
    pub const MINUS_240: Color32 = Color32::from_rgb(90, 220, 230);
}

/// Commands pushed by the views during one frame.
pub type Commands = Vec<Command>;

pub(crate) fn percent(x: f64) -> String {
    format!("{:.1}%", 100.0 * x)
}

/// A rate that may be undefined (the precision of an empty selection): "n/a" then.
pub(crate) fn percent_or_na(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), percent)
}

/// The summary bar: dataset facts, the selection, and live metrics against labels.
pub fn summary_ui(ui: &mut Ui, state: &AppState) {
    let Some(data) = &state.data else {
        ui.label("No dataset loaded.");
        return;
    };
    let ds = &data.ds;
    ui.horizontal_wrapped(|ui| {
        ui.label(RichText::new(data.name()).strong());
        ui.separator();
        ui.label(format!("task {}", ds.layout().task.name()));
        ui.label(format!("layout {}", ds.layout().name()));
        ui.label(format!("{} episodes", ds.n_episodes()));
        ui.label(format!("{} transitions", ds.n_transitions()));
        ui.separator();
        let s = &state.selection.summary;
        ui.label(
            RichText::new(format!(
                "selected {} episodes · {} transitions · mean return {:.1}",
                s.episodes, s.transitions, s.mean_return
            ))
            .color(palette::SELECTED),
        )
        .on_hover_text(
            "Episodes whose confidence reaches theta_conf; a reviewed episode by its label",
        );
        if let Some(c) = &s.confusion {
            ui.separator();
            ui.label(format!(
                "precision {}  recall {}  accuracy {}",
                percent_or_na(c.precision()),
                percent(c.recall()),
                percent(c.accuracy())
            ))
            .on_hover_text(format!(
                "Against the labels: TP {} FP {} TN {} FN {}",
                c.tp, c.fp, c.tn, c.r#fn
            ));
        }
        if let Some(d) = &state.data
            && !d.reviewed.is_empty()
        {
            ui.separator();
            ui.label(format!("{} reviewed", d.reviewed.len()));
        }
    });
}

/// Open a dataset or result by path (drag-and-drop and File > Open do the same).
pub fn open_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    ui.heading("Open");
    ui.horizontal(|ui| {
        let mut path = state.open_path.clone();
        let edit = ui.add(
            egui::TextEdit::singleline(&mut path)
                .hint_text("dataset, or result .json")
                .desired_width(170.0),
        );
        if path != state.open_path {
            out.push(Command::EditOpenPath(path.clone()));
        }
        let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if (ui.button("Open").clicked() || enter) && !path.trim().is_empty() {
            let p = std::path::PathBuf::from(path.trim());
            out.push(if p.extension().is_some_and(|e| e == "json") {
                Command::OpenResult(p)
            } else {
                Command::Open(super::state::LoadRequest {
                    dataset: p,
                    ..super::state::LoadRequest::default()
                })
            });
        }
    });
}

/// theta_conf: slider, numeric field, adaptive button; colouring; overrides.
pub fn threshold_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    ui.heading("Threshold");
    let has_conf = state.data.as_ref().is_some_and(|d| d.confidence.is_some());
    ui.add_enabled_ui(has_conf, |ui| {
        let current = state.data.as_ref().map_or(Statistic::Mean, |d| d.statistic);
        ui.horizontal(|ui| {
            ui.label("on the episode's");
            let offered = state
                .data
                .as_ref()
                .map_or_else(|| Statistic::ALL.to_vec(), |d| d.statistics());
            for st in offered {
                if ui
                    .selectable_label(current == st, st.name())
                    .on_hover_text(format!(
                        "theta_conf applies to the {} (switching keeps the number selected)",
                        st.label()
                    ))
                    .clicked()
                    && st != current
                {
                    out.push(Command::SetStatistic(st));
                }
            }
            ui.weak("p(expert)");
        });
        let mut theta = state.theta;
        // The min and p10 live near 0.01: a log slider gives them the same travel.
        let slider = if ScoreAxis::of(current) == ScoreAxis::Log10 {
            egui::Slider::new(&mut theta, 1e-6..=1.0)
                .logarithmic(true)
                .custom_formatter(|v, _| theta_text(v))
        } else {
            egui::Slider::new(&mut theta, 0.0..=1.0).fixed_decimals(3)
        };
        let slider = ui.add(slider.text("theta_conf"));
        if slider.changed() {
            out.push(Command::SetTheta(theta));
        }
        ui.horizontal(|ui| {
            let mut t = state.theta;
            let speed = if t < 0.1 { 0.0001 } else { 0.001 };
            let label = ui.label("theta");
            if ui
                .add(
                    egui::DragValue::new(&mut t)
                        .range(0.0..=1.0)
                        .speed(speed)
                        .custom_formatter(|v, _| theta_text(v)),
                )
                .labelled_by(label.id)
                .changed()
            {
                out.push(Command::SetTheta(t));
            }
            if ui
                .button("Adaptive")
                .on_hover_text("The last valley of the confidence histogram, capped at 0.96")
                .clicked()
            {
                out.push(Command::AdaptiveTheta);
            }
        });
    });
    if !has_conf {
        ui.weak("No confidences yet: run the filter or open a result.");
    }
    if let Some(d) = state
        .data
        .as_ref()
        .and_then(|d| d.filter.as_ref())
        .and_then(|f| f.diagnostics.as_ref())
    {
        diagnostics_ui(ui, d);
    }
    if let Some(q) = state.data.as_ref().and_then(|d| d.ranking) {
        hindsight_ui(ui, &q, out);
    }
    ui.horizontal(|ui| {
        ui.label("Colour by");
        let has_labels = state.data.as_ref().is_some_and(|d| d.expert.is_some());
        if ui
            .selectable_label(state.colouring == Colouring::Selection, "selection")
            .clicked()
        {
            out.push(Command::SetColouring(Colouring::Selection));
        }
        if ui
            .add_enabled(
                has_labels,
                egui::Button::selectable(state.colouring == Colouring::Label, "label"),
            )
            .clicked()
        {
            out.push(Command::SetColouring(Colouring::Label));
        }
    });
}

/// The review mode: the analyst's labels, the queue's current episode and its keys, and the
/// retrain button.
pub fn review_ui(ui: &mut Ui, state: &AppState, filter_running: bool, out: &mut Commands) {
    ui.heading("Review");
    let Some(data) = &state.data else {
        ui.weak("Open a dataset first.");
        return;
    };
    let experts = data.reviewed.values().filter(|&&v| v).count();
    let not_experts = data.reviewed.len() - experts;
    let file = data.review.as_ref().map_or_else(
        || "opened without a review file: labels are not kept".to_string(),
        |r| format!("kept in {}", r.path.display()),
    );
    ui.label(format!(
        "{} reviewed: {experts} expert, {not_experts} not",
        data.reviewed.len()
    ))
    .on_hover_text(file);
    if let Some(r) = data.filter.as_ref().and_then(|f| f.review.as_ref()) {
        let chose = r.calibration.map_or(String::new(), |c| {
            let sure = match (c.theta_sd, c.expert_share()) {
                (Some(sd), Some(share)) => {
                    format!(" ± {sd:.3}: about {:.0} % expert", 100.0 * share)
                }
                _ => String::new(),
            };
            let trust = c.label_trust.map_or(String::new(), |t| {
                format!("; {}", sift::workspace::label_trust_sentence(&t))
            });
            format!(
                " (they set theta {:.3}{sure}, {}, on the classifier weight {}{trust})",
                c.theta,
                sift::workspace::labels_start(&c),
                short_decimal(c.classifier_weight, 2)
            )
        });
        ui.weak(format!(
            "the result honours {} label(s){chose}",
            r.experts + r.not_experts
        ));
    }
    if state.review.active {
        match state.playback.episode {
            Some(e) => {
                let score = data.confidence.as_ref().map(|c| c[e]);
                let u = data.uncertainty.as_ref().map(|u| u[e]);
                let mut text = format!("episode {}", data.file_index(e));
                if let Some(c) = score {
                    text.push_str(&format!(" · score {c:.3}"));
                }
                if let Some(u) = u.filter(|&u| u > 0.0) {
                    text.push_str(&format!(" ± {u:.3}"));
                }
                match data.reviewed.get(&e) {
                    Some(true) => text.push_str(" · labelled expert"),
                    Some(false) => text.push_str(" · labelled not expert"),
                    None => {}
                }
                ui.label(RichText::new(text).strong());
            }
            None => {
                ui.weak("the queue is empty");
            }
        }
        ui.horizontal_wrapped(|ui| {
            let answers = [
                ("Expert (E)", super::state::ReviewAnswer::Expert),
                ("Not expert (N)", super::state::ReviewAnswer::NotExpert),
                ("Skip (S)", super::state::ReviewAnswer::Skip),
            ];
            for (text, answer) in answers {
                if ui
                    .add_enabled(state.playback.episode.is_some(), egui::Button::new(text))
                    .clicked()
                {
                    out.push(Command::Review(answer));
                }
            }
            if ui
                .add_enabled(
                    !state.review.history.is_empty(),
                    egui::Button::new("Undo (U)"),
                )
                .clicked()
            {
                out.push(Command::UndoReview);
            }
        });
        let around = state
            .review
            .centre
            .map(|c| format!(" around {}", short_decimal(c, 3)))
            .unwrap_or_default();
        ui.weak(format!(
            "{} in the queue{around}, asked {}",
            state.review.queue.len(),
            state.review_rule()
        ));
        if ui.button("Stop review").clicked() {
            out.push(Command::StopReview);
        }
    } else if ui
        .button("Start review")
        .on_hover_text("Ask the episodes whose label would help most, one at a time, playing")
        .clicked()
    {
        out.push(Command::StartReview);
    }
    if !data.reviewed.is_empty() {
        ui.horizontal(|ui| {
            if ui
                .add_enabled(!filter_running, egui::Button::new("Retrain with my labels"))
                .on_hover_text(
                    "Run the filter form's recipe with the review labels: reviewed experts are \
                     positives and reviewed non-experts negatives in every turn, each reviewed \
                     episode selects itself, and they set the fused rank's threshold (the \
                     share of experts they imply)",
                )
                .clicked()
            {
                out.push(Command::RunFilter);
            }
            if ui
                .small_button("Clear labels")
                .on_hover_text("Remove every review label (U undoes one at a time)")
                .clicked()
            {
                out.push(Command::ClearOverrides);
            }
        });
    }
}

/// A threshold as the analyst reads it: three decimals, or three significant digits below 0.1
/// (a min p cut of 0.0123 is not 0.012).
pub(crate) fn theta_text(theta: f64) -> String {
    if theta >= 0.1 || theta == 0.0 {
        format!("{theta:.3}")
    } else {
        let decimals = (2.0 - theta.log10().floor()).clamp(3.0, 8.0) as usize;
        format!("{theta:.decimals$}")
    }
}

/// With labels: how well the confidence ranks the experts and where the labels would cut.
fn hindsight_ui(ui: &mut Ui, q: &sift::selection::RankingQuality, out: &mut Commands) {
    ui.horizontal_wrapped(|ui| {
        let c = &q.best;
        let text = if q.best_threshold.is_finite() {
            format!(
                "labels' best cut {:.3}: accuracy {}, precision {}",
                q.rounded_threshold(3),
                percent(c.accuracy()),
                percent_or_na(c.precision())
            )
        } else {
            format!(
                "labels' best cut: none selected, accuracy {}",
                percent(c.accuracy())
            )
        };
        ui.weak(text).on_hover_text(format!(
            "With hindsight: the threshold the labels would choose for the highest accuracy \
             (TP {} FP {} TN {} FN {}), and the ROC AUC of the confidence, {:.3}: what a \
             better threshold could gain, and what only a better ranking could",
            c.tp, c.fp, c.tn, c.r#fn, q.auc
        ));
        ui.weak(format!("AUC {:.3}", q.auc));
        if q.best_threshold.is_finite()
            && ui
                .small_button("Use")
                .on_hover_text("Set theta_conf to the labels' best cut")
                .clicked()
        {
            out.push(Command::SetTheta(q.rounded_threshold(3)));
        }
    });
}

/// What the run says of itself without labels (RESULT.json's `diagnostics`).
fn diagnostics_ui(ui: &mut Ui, d: &sift::filter::Diagnostics) {
    ui.label(RichText::new("Without labels").strong())
        .on_hover_text(
            "From the run's two-class mixture fit of the return and the classifier: no labels used",
        );
    ui.label(format!(
        "expert fraction {:.0} %  ·  estimated accuracy {:.0} %",
        100.0 * d.expert_fraction,
        100.0 * d.estimated_accuracy
    ))
    .on_hover_text(
        "The fit's mean posterior, and the accuracy it expects of posterior >= 0.5 (the mean of \
         max(posterior, 1 - posterior)): only as good as the model. The fraction counts the \
         episodes of weak policies that succeed as often as the expert: on the labelled sets \
         measured it ran from 0.18 below the true share to 0.31 above it, mostly above, so \
         review a few episodes near the cut to set it",
    );
    let separations: Vec<String> = d
        .separation
        .iter()
        .map(|s| format!("{} {:.2}", s.view, s.d_prime))
        .collect();
    ui.label(format!(
        "leans on the {} (d' {}) · agreement {:.2}",
        d.leans_on,
        separations.join(", "),
        d.agreement
    ))
    .on_hover_text(
        "d': how far apart the fitted classes lie in each view. Agreement: the rank correlation \
         of the return and the classifier; near 0 the classifier has drifted from the return",
    );
    ui.label(format!(
        "stability {:.0} %: episodes every classifier puts on the same side",
        100.0 * d.stability
    ))
    .on_hover_text(
        "Of the episodes, the fraction that each classifier of the last two turns, on its own, \
         selects or leaves out alike: the selection's reproducibility with another seed",
    );
    if let Some(share) = &d.share {
        let curve = |points: &[sift::filter::share::SharePoint]| {
            points
                .iter()
                .map(|p| format!("{:.0} %: {:.2}", 100.0 * p.share, p.consistency))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let again = share.trusted.as_ref().map_or(String::new(), |t| {
            format!(
                ". Again on the rank that trusts the classifier ({}): the cut is at its peak{}",
                curve(&t.curve),
                t.peak_bound.map_or(String::new(), |b| format!(
                    " among the splits up to {:.0} %, a candidate step above the first fit",
                    100.0 * b
                ))
            )
        });
        ui.label(sift::workspace::share_sentence(share))
            .on_hover_text(format!(
                "For each candidate share, the top of the fused ranking labelled expert and the \
                 rest not, and classifiers cross-fitted by episode measured by their AUC against \
                 that split ({}). The split at the true share is the one learnt best where the \
                 classifier tells the classes apart; the fit of that curve gives the share and \
                 the separation{again}",
                curve(&share.curve)
            ));
    }
    let mut notes = vec![format!(
        "{} episode(s) within one uncertainty of theta",
        d.unstable
    )];
    if d.stalled {
        notes.push("the classifier loop stayed at its seed".into());
    }
    if d.drifted {
        notes.push("the classifier drifted: its first turn was used".into());
    }
    ui.weak(notes.join(" · "));
}

/// The background jobs: filter (with its settings) and export (with its settings).
pub fn jobs_ui(ui: &mut Ui, state: &AppState, jobs: &super::JobsView, out: &mut Commands) {
    ui.heading("Filter");
    let form = &state.filter_form;
    match &jobs.filter {
        Some((status, fraction)) => {
            ui.label(status);
            ui.add(egui::ProgressBar::new(fraction.unwrap_or(0.0)).show_percentage());
            if ui.button("Cancel filter").clicked() {
                out.push(Command::CancelFilter);
            }
        }
        None => {
            let mut f = form.clone();
            ui.horizontal(|ui| {
                ui.label("recipe");
                let task = state.data.as_ref().map(|d| d.task());
                if ui
                    .add_enabled(task.is_some(), egui::Button::new("robust"))
                    .on_hover_text(
                        "The default: Sift's loop, then the fused rank of the return and the \
                         classifier, cut at the expert share its classifiers measure",
                    )
                    .clicked()
                    && let Some(task) = task
                {
                    f = f.switch_to(sift::workspace::Recipe::Robust, task);
                }
                if ui
                    .add_enabled(task.is_some(), egui::Button::new("paper"))
                    .on_hover_text("Mean p >= 0.96 push / 0.95 lift, synthetic negatives only")
                    .clicked()
                    && let Some(task) = task
                {
                    f = f.switch_to(sift::workspace::Recipe::Paper, task);
                }
                if ui
                    .add_enabled(task.is_some(), egui::Button::new("Sift"))
                    .on_hover_text(
                        "Min p >= 0.01, real negatives, the positives grow at most x2 a turn \
                         (best measured on the 120- and 240-episode push sets)",
                    )
                    .clicked()
                    && let Some(task) = task
                {
                    f = f.switch_to(sift::workspace::Recipe::Sift, task);
                }
            });
            if f.recipe == sift::workspace::Recipe::Robust {
                // The default recipe for this data, built once a frame: whether the return
                // bounds its cut (the sentence follows the recipe, not a list of tasks), its
                // weight and the trusted weight it may switch to.
                let recipe = state
                    .data
                    .as_ref()
                    .map(|d| sift::workspace::Recipe::Robust.config(d.task()));
                let bounded = recipe.as_ref().is_some_and(|c| c.bound_share_by_return);
                let capped = recipe
                    .as_ref()
                    .is_some_and(|c| c.max_untrusted_share.is_some());
                ui.weak(match (f.estimate_share, bounded) {
                    (true, false) if capped => {
                        "the loop below, then the fused rank of return and classifier, cut at the \
                         expert share its classifiers measure, no higher than the top half where \
                         they separate too little to be trusted or the loop stayed at its seed \
                         (the top half where they cannot)"
                    }
                    (true, false) => {
                        "the loop below, then the fused rank of return and classifier, cut at the \
                         expert share its classifiers measure (the top half where they cannot)"
                    }
                    (true, true) => {
                        "the loop below, then the fused rank of return and classifier, cut at the \
                         expert share its classifiers measure, no higher than a two-class \
                         mixture of the return puts it (the top half where they cannot)"
                    }
                    (false, _) => {
                        "the loop below, then the top half by the fused rank of return and \
                         classifier"
                    }
                });
                ui.horizontal(|ui| {
                    let recipe_weight = recipe
                        .as_ref()
                        .map_or(sift::filter::fusion::EQUAL_WEIGHT, |c| c.classifier_weight);
                    let mut w = f.classifier_weight.unwrap_or(recipe_weight);
                    let label = ui.label("classifier weight");
                    let trusted = sift::workspace::PUSH_TRUSTED_CLASSIFIER;
                    ui.add(
                        egui::DragValue::new(&mut w)
                            .range(0.0..=1.0)
                            .speed(0.01)
                            .fixed_decimals(2),
                    )
                    .labelled_by(label.id)
                    .on_hover_text(format!(
                        "The classifier's weight in the fused rank; the return's is 1 minus it. \
                         The default leans on the return on lift ({}) and weighs both the \
                         same on push ({}), where it raises the classifier to {} when the \
                         share check's classifiers separate at {} or more and its loop grew \
                         beyond its seed. A weight set here holds throughout",
                        short_decimal(sift::workspace::LIFT_CLASSIFIER_WEIGHT, 2),
                        short_decimal(sift::filter::fusion::EQUAL_WEIGHT, 2),
                        short_decimal(trusted.classifier_weight, 2),
                        short_decimal(trusted.min_separation, 2),
                    ));
                    if w != f.classifier_weight.unwrap_or(recipe_weight) {
                        f.classifier_weight = Some(w);
                    }
                    // The recipe's weight is not the whole story where it trusts a classifier
                    // that separates well: say what the run may weigh instead.
                    if let Some(t) = recipe.and_then(|c| c.trusted_classifier)
                        && f.classifier_weight.is_none()
                        && f.estimate_share
                    {
                        ui.weak(format!(
                            "{} where separated at {}+",
                            short_decimal(t.classifier_weight, 2),
                            short_decimal(t.min_separation, 2)
                        ));
                    }
                });
                ui.checkbox(&mut f.estimate_share, "measure the expert share")
                    .on_hover_text(
                        "The default: classifiers trained on splits of the fused rank (top 20 % \
                         to 80 %); the split they learn best is the share, and the cut goes \
                         there where they separate the classes well enough. 14 more \
                         classifiers, 3-6 times the run's time on 40-120 episodes: untick for \
                         the top half, faster",
                    );
            }
            ui.horizontal(|ui| {
                let label = ui.label("epochs");
                ui.add(egui::DragValue::new(&mut f.epochs).range(1..=200))
                    .labelled_by(label.id);
                let label = ui.label("turns");
                ui.add(egui::DragValue::new(&mut f.max_turns).range(1..=20))
                    .labelled_by(label.id);
            });
            ui.horizontal(|ui| {
                let mut bounded = f.max_steps_per_turn.is_some();
                ui.checkbox(&mut bounded, "bound steps").on_hover_text(
                    "At most this many training steps per classifier a turn, whatever the \
                         epochs give: on large data the epochs' steps grow with the positives, \
                         and the bound keeps a turn to about a minute",
                );
                let mut n = f
                    .max_steps_per_turn
                    .unwrap_or(sift::workspace::ROBUST_MAX_STEPS_PER_TURN);
                ui.add_enabled(
                    bounded,
                    egui::DragValue::new(&mut n)
                        .range(100..=100_000)
                        .speed(50)
                        .suffix(" steps a turn"),
                );
                f.max_steps_per_turn = bounded.then_some(n);
            });
            ui.horizontal(|ui| {
                ui.label("select by");
                for st in Statistic::ALL {
                    ui.radio_value(&mut f.statistic, st, st.name())
                        .on_hover_text(st.label());
                }
            });
            ui.horizontal(|ui| {
                ui.checkbox(&mut f.adaptive, "adaptive");
                let speed = if f.theta < 0.1 { 0.0005 } else { 0.01 };
                ui.add_enabled(
                    !f.adaptive,
                    egui::DragValue::new(&mut f.theta)
                        .range(0.0..=1.0)
                        .speed(speed)
                        .custom_formatter(|v, _| theta_text(v))
                        .prefix("theta "),
                );
            });
            ui.horizontal(|ui| {
                let mut capped = f.max_growth.is_some();
                ui.checkbox(&mut capped, "cap growth").on_hover_text(
                    "The positives may grow by at most this factor a turn (the most \
                         confident of the selection): a guard against self-training running away",
                );
                let mut g = f.max_growth.unwrap_or(2.0);
                ui.add_enabled(
                    capped,
                    egui::DragValue::new(&mut g)
                        .range(1.0..=10.0)
                        .speed(0.05)
                        .fixed_decimals(2)
                        .prefix("x "),
                );
                f.max_growth = capped.then_some(g);
            });
            ui.checkbox(
                &mut f.real_negatives,
                "real negatives (least confident episodes)",
            );
            if &f != form {
                out.push(Command::EditFilter(f));
            }
            if ui
                .add_enabled(state.data.is_some(), egui::Button::new("Run filter"))
                .on_hover_text("Train the classifier in the background; views update each turn")
                .clicked()
            {
                out.push(Command::RunFilter);
            }
        }
    }
    ui.separator();
    ui.heading("Export");
    let n = state.selection.summary.episodes;
    match &jobs.export {
        Some((status, fraction)) => {
            ui.label(status);
            ui.add(egui::ProgressBar::new(fraction.unwrap_or(0.0)).show_percentage());
            if ui.button("Cancel export").clicked() {
                out.push(Command::CancelExport);
            }
        }
        None => {
            let mut f = state.export_form.clone();
            ui.horizontal(|ui| {
                ui.radio_value(&mut f.format, ExportFormat::V1, "v1 .zarr");
                ui.radio_value(&mut f.format, ExportFormat::Npz, ".npz");
                ui.radio_value(&mut f.format, ExportFormat::Mcap, ".mcap");
                ui.radio_value(&mut f.format, ExportFormat::LeRobot, "LeRobot");
            });
            // The rotated copies come from the arena's symmetry: TriFinger data only.
            let trifinger = state
                .data
                .as_ref()
                .is_none_or(|d| d.ds.layout().is_trifinger());
            if trifinger {
                ui.checkbox(&mut f.augment, "x3 with the -120 / -240 copies");
            } else {
                f.augment = false;
            }
            ui.checkbox(&mut f.overwrite, "replace an existing target");
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut f.path)
                        .hint_text("target path")
                        .desired_width(170.0),
                );
                if ui.button("…").on_hover_text("Choose the target").clicked() {
                    out.push(Command::BrowseExport);
                }
            });
            if f != state.export_form {
                out.push(Command::EditExport(f.clone()));
            }
            let x = if f.augment { 3 } else { 1 };
            let ready = state.data.is_some() && n > 0 && !f.path.trim().is_empty();
            if ui
                .add_enabled(
                    ready,
                    egui::Button::new(format!("Export {} episodes", n * x)),
                )
                .clicked()
            {
                out.push(Command::Export);
            }
        }
    }
}

/// The newest status lines.
pub fn log_ui(ui: &mut Ui, state: &AppState) {
    for line in state.log.iter().rev().take(3) {
        let colour = match line.level {
            Level::Info => ui.visuals().text_color(),
            Level::Warning => Color32::from_rgb(240, 190, 60),
            Level::Error => Color32::from_rgb(240, 90, 80),
        };
        ui.label(RichText::new(&line.text).color(colour));
    }
}
