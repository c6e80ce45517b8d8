//! The views: each `*_ui` function renders part of [`AppState`] and pushes the user's actions
//! as [`Command`]s; none of them changes the state itself.

use egui::{Color32, RichText, Ui};
use egui_extras::{Column, TableBuilder};
use egui_plot::{Bar, BarChart, Legend, Line, Plot, PlotPoints, Points, VLine};

use sift::export::ExportFormat;
use sift::filter::Statistic;
use sift::selection::ScoreAxis;

use super::state::{AppState, Colouring, Command, Level, SortColumn};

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

fn percent(x: f64) -> String {
    format!("{:.1}%", 100.0 * x)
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
        .on_hover_text("Episodes whose confidence reaches theta_conf, plus manual overrides");
        if let Some(c) = &s.confusion {
            ui.separator();
            ui.label(format!(
                "precision {}  recall {}  accuracy {}",
                percent(c.precision()),
                percent(c.recall()),
                percent(c.accuracy())
            ))
            .on_hover_text(format!(
                "Against the labels: TP {} FP {} TN {} FN {}",
                c.tp, c.fp, c.tn, c.r#fn
            ));
        }
        if !state.overrides.is_empty() {
            ui.separator();
            ui.label(format!("{} overrides", state.overrides.len()));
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
            for st in Statistic::ALL {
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
    if !state.overrides.is_empty() && ui.button("Clear overrides").clicked() {
        out.push(Command::ClearOverrides);
    }
}

/// A threshold as the analyst reads it: three decimals, or three significant digits below 0.1
/// (a min p cut of 0.0123 is not 0.012).
fn theta_text(theta: f64) -> String {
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
                percent(c.precision())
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

/// Bars of a histogram at the bin centres.
fn bars(counts: &[u32], centre: impl Fn(usize) -> f64, width: f64) -> Vec<Bar> {
    counts
        .iter()
        .enumerate()
        .map(|(i, &c)| Bar::new(centre(i), f64::from(c)).width(width))
        .collect()
}

/// The bars of a histogram: all episodes (or experts and others stacked, by label), and the
/// selection overlaid narrower. `counts` = [all, selected, expert].
fn histogram_bars(
    plot_ui: &mut egui_plot::PlotUi<'_>,
    [all, selected, expert]: [&[u32]; 3],
    label_mode: bool,
    centre: impl Fn(usize) -> f64 + Copy,
    width: f64,
) {
    if label_mode {
        let other: Vec<u32> = all.iter().zip(expert).map(|(a, e)| a - e).collect();
        let experts =
            BarChart::new("expert (label)", bars(expert, centre, width)).color(palette::EXPERT);
        let others = BarChart::new("other (label)", bars(&other, centre, width))
            .color(palette::OTHER)
            .stack_on(&[&experts]);
        plot_ui.bar_chart(experts);
        plot_ui.bar_chart(others);
    } else {
        plot_ui.bar_chart(BarChart::new("all", bars(all, centre, width)).color(palette::ALL));
    }
    plot_ui.bar_chart(
        BarChart::new("selected", bars(selected, centre, width * 0.6)).color(palette::SELECTED),
    );
}

/// The return histogram: all episodes, the selection overlaid, or ground truth.
pub fn return_histogram_ui(ui: &mut Ui, state: &AppState) {
    let Some(bins) = state.selection.return_bins else {
        return;
    };
    let s = &state.selection;
    let w = bins.width();
    let centre = |i| bins.centre(i);
    Plot::new("return_histogram")
        .legend(Legend::default())
        .x_axis_label("episode return")
        .y_axis_label("episodes")
        .allow_scroll(false)
        .show(ui, |plot_ui| {
            let label_mode = state.colouring == Colouring::Label && !s.returns_expert.is_empty();
            histogram_bars(
                plot_ui,
                [&s.returns_all, &s.returns_selected, &s.returns_expert],
                label_mode,
                centre,
                w,
            );
        });
}

/// The confidence histogram; theta_conf is a line the user drags (or clicks) on the plot.
pub fn confidence_histogram_ui(ui: &mut Ui, state: &mut AppState, out: &mut Commands) {
    let s = &state.selection;
    let (Some(b), Some(axis)) = (s.confidence_bins, s.confidence_axis) else {
        ui.centered_and_justified(|ui| ui.weak("No confidences: run the filter or open a result."));
        state.theta_handle = None;
        return;
    };
    let (x_lo, x_hi) = axis.range();
    let w = b.width();
    let centre = |i| b.centre(i);
    let theta = state.theta;
    let statistic = state
        .data
        .as_ref()
        .map_or(Statistic::Mean, |d| d.statistic)
        .label();
    let label_mode = state.colouring == Colouring::Label && !s.confidence_expert.is_empty();
    let response = Plot::new("confidence_histogram")
        .legend(Legend::default())
        .x_axis_label(format!(
            "confidence = {statistic}  (drag to set theta_conf)"
        ))
        .x_axis_formatter(move |mark, _| axis_tick(axis, mark.value))
        .x_grid_spacer(axis_grid(axis))
        .y_axis_label("episodes")
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .include_x(x_lo)
        .include_x(x_hi)
        .include_y(0.0)
        .show(ui, |plot_ui| {
            histogram_bars(
                plot_ui,
                [
                    &s.confidence_all,
                    &s.confidence_selected,
                    &s.confidence_expert,
                ],
                label_mode,
                centre,
                w,
            );
            plot_ui.vline(
                VLine::new(
                    format!("theta_conf {}", theta_text(theta)),
                    axis.to_axis(theta),
                )
                .color(palette::THETA)
                .width(2.5),
            );
            let r = plot_ui.response();
            let dragging = r.dragged() || r.clicked() || r.drag_started() || r.drag_stopped();
            let new_theta = if dragging {
                plot_ui.pointer_coordinate().map(|p| axis.from_axis(p.x))
            } else {
                None
            };
            let t = plot_ui.transform();
            let x0 = t.position_from_point_x(x_lo);
            let x1 = t.position_from_point_x(x_hi);
            (new_theta, x0, x1)
        });
    let (new_theta, x0, x1) = response.inner;
    state.theta_handle = Some(super::state::ThetaHandle {
        x_at_lo: x0,
        x_at_hi: x1,
        y_mid: response.response.rect.center().y,
        axis,
    });
    if let Some(t) = new_theta
        && (t - theta).abs() > f64::EPSILON
    {
        out.push(Command::SetTheta(t));
    }
    if response.response.hovered() {
        ui.ctx().set_cursor_icon(egui::CursorIcon::ResizeHorizontal);
    }
}

/// A tick label of a confidence axis: the probability, as a power of ten on the log axis.
fn axis_tick(axis: ScoreAxis, x: f64) -> String {
    match axis {
        ScoreAxis::Linear => {
            let s = format!("{x:.3}");
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        }
        ScoreAxis::Log10 if (x - x.round()).abs() < 1e-9 => match x.round() as i32 {
            0 => "1".to_owned(),
            k => format!("1e{k}"),
        },
        ScoreAxis::Log10 => format!("{:.0e}", 10f64.powf(x)),
    }
}

/// Grid lines of a confidence axis: egui's default, or one a decade on the log axis (its
/// default picks steps of 10 decades on a narrow plot and labels nothing).
fn axis_grid(axis: ScoreAxis) -> Box<dyn Fn(egui_plot::GridInput) -> Vec<egui_plot::GridMark>> {
    match axis {
        ScoreAxis::Linear => egui_plot::log_grid_spacer(10),
        ScoreAxis::Log10 => egui_plot::uniform_grid_spacer(|_| [1.0, 2.0, 6.0]),
    }
}

/// Return against confidence, one point per episode, coloured by selection or label.
pub fn scatter_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    let Some(data) = &state.data else { return };
    let Some(conf) = &data.confidence else {
        ui.centered_and_justified(|ui| ui.weak("No confidences to plot."));
        return;
    };
    let axis = ScoreAxis::of(data.statistic);
    let (x_lo, x_hi) = axis.range();
    let mut groups: [Vec<[f64; 2]>; 2] = [Vec::new(), Vec::new()];
    for (i, (&c, &r)) in conf.iter().zip(&data.returns).enumerate() {
        let hot = match (state.colouring, &data.expert) {
            (Colouring::Label, Some(e)) => e[i],
            _ => state.selection.mask.get(i).copied().unwrap_or(false),
        };
        groups[usize::from(hot)].push([axis.to_axis(c), r]);
    }
    let (names, colours) = match (state.colouring, &data.expert) {
        (Colouring::Label, Some(_)) => (
            ["other (label)", "expert (label)"],
            [palette::OTHER, palette::EXPERT],
        ),
        _ => (
            ["not selected", "selected"],
            [palette::ALL, palette::SELECTED],
        ),
    };
    let focus = state.playback.episode;
    let response = Plot::new("scatter")
        .legend(Legend::default().position(egui_plot::Corner::RightBottom))
        .x_axis_label(data.statistic.label())
        .x_axis_formatter(move |mark, _| axis_tick(axis, mark.value))
        .x_grid_spacer(axis_grid(axis))
        .y_axis_label("return")
        .include_x(x_lo)
        .include_x(x_hi)
        .show(ui, |plot_ui| {
            for k in 0..2 {
                plot_ui.points(
                    Points::new(names[k], PlotPoints::from(std::mem::take(&mut groups[k])))
                        .color(colours[k])
                        .radius(2.5),
                );
            }
            if let Some(e) = focus {
                plot_ui.points(
                    Points::new(
                        "focused",
                        PlotPoints::from(vec![[axis.to_axis(conf[e]), data.returns[e]]]),
                    )
                    .color(Color32::WHITE)
                    .radius(5.0)
                    .filled(false),
                );
            }
            plot_ui.vline(
                VLine::new("theta_conf", axis.to_axis(state.theta))
                    .color(palette::THETA)
                    .width(2.0),
            );
            if plot_ui.response().clicked() {
                plot_ui.pointer_coordinate()
            } else {
                None
            }
        });
    // A click focuses the nearest episode (in plot units scaled to the view).
    if let Some(p) = response.inner {
        let bounds = response.transform.bounds();
        let sx = bounds.width().max(f64::EPSILON);
        let sy = bounds.height().max(f64::EPSILON);
        let nearest = conf
            .iter()
            .zip(&data.returns)
            .enumerate()
            .map(|(i, (&c, &r))| {
                let x = axis.to_axis(c);
                (i, ((x - p.x) / sx).powi(2) + ((r - p.y) / sy).powi(2))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, _)) = nearest {
            out.push(Command::Focus(i));
        }
    }
}

fn sort_header(ui: &mut Ui, state: &AppState, column: SortColumn, title: &str, out: &mut Commands) {
    let arrow = if state.table.sort == column {
        if state.table.ascending { " ^" } else { " v" }
    } else {
        ""
    };
    if ui
        .add(egui::Button::new(RichText::new(format!("{title}{arrow}")).strong()).frame(false))
        .on_hover_text("Sort")
        .clicked()
    {
        out.push(Command::SortBy(column));
    }
}

/// The episode table: virtualised rows, sortable, click to focus, overrides per row.
pub fn table_ui(ui: &mut Ui, state: &mut AppState, out: &mut Commands) {
    let Some(data) = &state.data else { return };
    let has_conf = data.confidence.is_some();
    let has_labels = data.policy.is_some();
    let row_height = 20.0;
    let scroll_to = state.table.scroll_to.take();
    let mut table = TableBuilder::new(ui)
        .id_salt("episodes")
        .striped(true)
        .resizable(true)
        .sense(egui::Sense::click())
        .cell_layout(egui::Layout::left_to_right(egui::Align::Center))
        .column(Column::exact(52.0))
        .column(Column::exact(70.0))
        .column(Column::exact(52.0))
        .column(Column::exact(60.0))
        .column(Column::exact(80.0))
        .column(Column::exact(60.0))
        .column(Column::initial(110.0).at_least(60.0))
        .column(Column::exact(64.0))
        .column(Column::remainder().at_least(120.0))
        .min_scrolled_height(0.0);
    if let Some(e) = scroll_to
        && let Some(row) = state.table.order.iter().position(|&i| i == e)
    {
        table = table.scroll_to_row(row, Some(egui::Align::Center));
    }
    table
        .header(22.0, |mut header| {
            let cols = [
                (SortColumn::Index, "#"),
                (SortColumn::Return, "return"),
                (SortColumn::Length, "steps"),
                (SortColumn::Success, "success"),
                (SortColumn::Confidence, "mean p"),
                (SortColumn::Min, "min p"),
                (SortColumn::Label, "label"),
                (SortColumn::Selected, "selected"),
            ];
            for (c, title) in cols {
                header.col(|ui| sort_header(ui, state, c, title, out));
            }
            header.col(|ui| {
                ui.strong("override");
            });
        })
        .body(|body| {
            body.rows(row_height, state.table.order.len(), |mut row| {
                let e = state.table.order[row.index()];
                let selected = state.selection.mask.get(e).copied().unwrap_or(false);
                row.set_selected(state.playback.episode == Some(e));
                row.col(|ui| {
                    ui.label(data.file_index(e).to_string());
                });
                row.col(|ui| {
                    ui.label(format!("{:.1}", data.returns[e]));
                });
                row.col(|ui| {
                    ui.label(data.lens[e].to_string());
                });
                row.col(|ui| {
                    ui.label(if data.success[e] { "yes" } else { "no" });
                });
                row.col(|ui| {
                    if has_conf {
                        let c = data.confidence_mean.as_ref().map_or(f64::NAN, |c| c[e]);
                        ui.label(format!("{c:.4}"));
                    } else {
                        ui.weak("–");
                    }
                });
                row.col(|ui| {
                    match data.confidence_min.as_ref() {
                        Some(m) => ui.label(format!("{:.3}", m[e])),
                        None => ui.weak("–"),
                    };
                });
                row.col(|ui| {
                    if has_labels {
                        let p = data.policy.as_ref().map_or("", |p| p[e].as_str());
                        let expert = data.expert.as_ref().is_some_and(|x| x[e]);
                        ui.label(RichText::new(p).color(if expert {
                            palette::EXPERT
                        } else {
                            palette::OTHER
                        }));
                    } else {
                        ui.weak("–");
                    }
                });
                row.col(|ui| {
                    if selected {
                        ui.label(RichText::new("yes").color(palette::SELECTED));
                    } else {
                        ui.weak("no");
                    }
                });
                row.col(|ui| {
                    let current = state.overrides.get(&e).copied();
                    for (value, text) in [
                        (None, "auto"),
                        (Some(true), "include"),
                        (Some(false), "exclude"),
                    ] {
                        if ui.selectable_label(current == value, text).clicked() && current != value
                        {
                            out.push(Command::SetOverride(e, value));
                        }
                    }
                });
                if row.response().clicked() {
                    out.push(Command::Focus(e));
                }
            });
        });
}

/// The focused episode over time: reward and per-step p(expert), with a scrub cursor.
pub fn detail_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    let (Some(data), Some(e)) = (&state.data, state.playback.episode) else {
        ui.weak("Click an episode in the table or the scatter plot.");
        return;
    };
    let ds = &data.ds;
    let ep = ds.episodes()[e];
    let rewards = &ds.rewards()[ep.rows()];
    let step = state.playback.step.min(ep.len.saturating_sub(1));
    ui.horizontal(|ui| {
        let play = if state.playback.playing {
            "Pause"
        } else {
            "Play"
        };
        if ui.button(play).on_hover_text("Space").clicked() {
            out.push(Command::TogglePlay);
        }
        if ui
            .button("< Prev")
            .on_hover_text("Previous episode (Up / P)")
            .clicked()
        {
            out.push(Command::StepFocus(-1));
        }
        if ui
            .button("Next >")
            .on_hover_text("Next episode (Down / N)")
            .clicked()
        {
            out.push(Command::StepFocus(1));
        }
        let mut s = step;
        if ui
            .add(egui::Slider::new(&mut s, 0..=ep.len.saturating_sub(1)).text("step"))
            .changed()
        {
            out.push(Command::SetStep(s));
        }
        ui.label(format!(
            "t = {:.2} s",
            step as f32 * sift::trifinger::STEP_DT_S
        ));
        #[cfg(feature = "rerun")]
        if ui
            .button("Open in Rerun")
            .on_hover_text("Spawn the Rerun viewer (or save an .rrd when `rerun` is not on PATH)")
            .clicked()
        {
            out.push(Command::OpenInRerun);
        }
    });
    let mut info = format!(
        "episode {}  return {:.1}  {}",
        data.file_index(e),
        data.returns[e],
        if data.success[e] {
            "success"
        } else {
            "no success"
        }
    );
    if let (Some(mean), Some(min)) = (&data.confidence_mean, &data.confidence_min) {
        info.push_str(&format!("  mean p {:.4}  min p {:.4}", mean[e], min[e]));
    } else if let Some(c) = &data.confidence {
        info.push_str(&format!("  confidence {:.4}", c[e]));
    }
    if let Some(p) = &data.policy {
        info.push_str(&format!("  label {}", p[e]));
    }
    if let Some(&o) = state.overrides.get(&e) {
        info.push_str(if o { "  (forced in)" } else { "  (forced out)" });
    }
    ui.label(info);
    let probabilities = data.episode_probabilities(e);
    let response = Plot::new("episode_detail")
        .legend(Legend::default())
        .x_axis_label("step")
        .include_y(0.0)
        .include_y(1.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .height(ui.available_height().min(180.0))
        .show(ui, |plot_ui| {
            let r: PlotPoints = rewards
                .iter()
                .enumerate()
                .map(|(i, &v)| [i as f64, f64::from(v)])
                .collect();
            plot_ui.line(Line::new("reward", r).color(palette::EXPERT));
            if let Some(p) = probabilities {
                let p: PlotPoints = p
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| [i as f64, f64::from(v)])
                    .collect();
                plot_ui.line(Line::new("p(expert)", p).color(palette::SELECTED));
            }
            plot_ui.vline(VLine::new("cursor", step as f64).color(palette::THETA));
            let r = plot_ui.response();
            if r.dragged() || r.clicked() {
                plot_ui.pointer_coordinate().map(|p| p.x)
            } else {
                None
            }
        });
    if let Some(x) = response.inner {
        out.push(Command::SetStep(
            x.round().clamp(0.0, (ep.len - 1) as f64) as usize
        ));
    }
    if probabilities.is_none() && data.confidence.is_some() {
        ui.weak("Per-step p(expert) is not stored with this result.");
    }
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
                    .add_enabled(task.is_some(), egui::Button::new("paper"))
                    .on_hover_text("Mean p >= 0.96 push / 0.95 lift, synthetic negatives only")
                    .clicked()
                    && let Some(task) = task
                {
                    f = f.paper(task);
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
                    f = f.sift(task);
                }
            });
            ui.horizontal(|ui| {
                let label = ui.label("epochs");
                ui.add(egui::DragValue::new(&mut f.epochs).range(1..=200))
                    .labelled_by(label.id);
                let label = ui.label("turns");
                ui.add(egui::DragValue::new(&mut f.max_turns).range(1..=20))
                    .labelled_by(label.id);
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
            });
            ui.checkbox(&mut f.augment, "x3 with the -120 / -240 copies");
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
