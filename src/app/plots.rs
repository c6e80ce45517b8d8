//! The plots: the return and confidence histograms (theta_conf is a line dragged on the latter),
//! the return-vs-confidence scatter, and the focused episode's reward and p(expert) over time.
//! Each renders [`AppState`] and pushes [`Command`]s.

use egui::{Color32, Ui};
use egui_plot::{Bar, BarChart, Legend, Line, Plot, PlotPoints, Points, VLine};

use sift::filter::Statistic;
use sift::selection::ScoreAxis;

use super::panels::{Commands, palette, theta_text};
use super::state::{AppState, Colouring, Command};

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
pub fn confidence_histogram_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    let s = &state.selection;
    let (Some(b), Some(axis)) = (s.confidence_bins, s.confidence_axis) else {
        ui.centered_and_justified(|ui| ui.weak("No confidences: run the filter or open a result."));
        if state.theta_handle.is_some() {
            out.push(Command::SetThetaHandle(None));
        }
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
        .name();
    let label_mode = state.colouring == Colouring::Label && !s.confidence_expert.is_empty();
    let response = Plot::new("confidence_histogram")
        .legend(Legend::default())
        .x_axis_label(format!("{statistic} (drag: theta_conf)"))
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
    let handle = Some(super::state::ThetaHandle {
        x_at_lo: x0,
        x_at_hi: x1,
        y_mid: response.response.rect.center().y,
        axis,
    });
    if state.theta_handle != handle {
        out.push(Command::SetThetaHandle(handle));
    }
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
        ScoreAxis::Linear => sift::workspace::short_decimal(x, 3),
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
    // Error bars: the statistic +- its spread over the classifiers, where the plotted statistic
    // is the one the spread was measured on (the result's).
    let bars: Vec<[[f64; 2]; 2]> = match (&data.uncertainty, &data.filter) {
        (Some(u), Some(f)) if f.statistic == data.statistic => conf
            .iter()
            .zip(u)
            .zip(&data.returns)
            .filter(|((c, u), _)| c.is_finite() && **u > 0.0)
            .map(|((&c, &u), &r)| {
                let lo = axis.to_axis((c - u).max(0.0));
                let hi = axis.to_axis((c + u).min(1.0));
                [[lo, r], [hi, r]]
            })
            .collect(),
        _ => Vec::new(),
    };
    let focus = state.playback.episode;
    let response = Plot::new("scatter")
        .legend(Legend::default().position(egui_plot::Corner::RightBottom))
        .x_axis_label(
            if data.statistic == Statistic::Fused && data.typical_distance.is_some() {
                "fused rank (return + classifier, + behaviour)"
            } else {
                data.statistic.label()
            },
        )
        .x_axis_formatter(move |mark, _| axis_tick(axis, mark.value))
        .x_grid_spacer(axis_grid(axis))
        .y_axis_label("return")
        .include_x(x_lo)
        .include_x(x_hi)
        .show(ui, |plot_ui| {
            for bar in bars {
                plot_ui.line(
                    Line::new("± uncertainty", PlotPoints::from(bar.to_vec()))
                        .color(palette::ALL.gamma_multiply(0.6))
                        .width(1.0),
                );
            }
            for k in 0..2 {
                plot_ui.points(
                    Points::new(names[k], PlotPoints::from(std::mem::take(&mut groups[k])))
                        .color(colours[k])
                        .radius(2.5),
                );
            }
            // The reviewed episodes: a ring in the colour of their label.
            for (label, name, colour) in [
                (true, "reviewed: expert", palette::EXPERT),
                (false, "reviewed: not expert", palette::OTHER),
            ] {
                let ring: Vec<[f64; 2]> = data
                    .reviewed
                    .iter()
                    .filter(|&(&e, &v)| v == label && e < conf.len())
                    .map(|(&e, _)| [axis.to_axis(conf[e]), data.returns[e]])
                    .collect();
                if !ring.is_empty() {
                    plot_ui.points(
                        Points::new(name, PlotPoints::from(ring))
                            .color(colour)
                            .shape(egui_plot::MarkerShape::Diamond)
                            .radius(4.5)
                            .filled(false),
                    );
                }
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
        let dt_s = ds
            .lerobot()
            .map_or(sift::trifinger::STEP_DT_S, |m| (1.0 / m.fps) as f32);
        ui.label(format!("t = {:.2} s", step as f32 * dt_s));
        #[cfg(feature = "rerun")]
        if ds.layout().is_trifinger()
            && ui
                .button("Open in Rerun")
                .on_hover_text(
                    "Spawn the Rerun viewer (or save an .rrd when `rerun` is not on PATH)",
                )
                .clicked()
        {
            out.push(Command::OpenInRerun);
        }
    });
    let mut info = format!(
        "episode {}  return {:.1}  {}",
        data.file_index(e),
        data.returns[e],
        if !ds.layout().is_trifinger() {
            ""
        } else if data.success[e] {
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
    if let Some(&o) = data.reviewed.get(&e) {
        info.push_str(if o {
            "  (reviewed: expert)"
        } else {
            "  (reviewed: not expert)"
        });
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

/// The focused episode's features by name (data without a 3D arena): a feature chosen from the
/// observation and action features, one line per component, the step cursor across.
pub fn features_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    let (Some(data), Some(e)) = (&state.data, state.playback.episode) else {
        return;
    };
    let ds = &data.ds;
    let layout = ds.layout();
    let features: Vec<(&sift::dataset::Feature, bool)> = layout
        .features()
        .iter()
        .map(|f| (f, false))
        .chain(layout.action_features().iter().map(|f| (f, true)))
        .collect();
    let Some(&(chosen, is_action)) = features
        .iter()
        .find(|(f, _)| f.name == state.feature_plot)
        .or(features.first())
    else {
        return;
    };
    ui.horizontal(|ui| {
        egui::ComboBox::new("feature_plot", "feature")
            .selected_text(&chosen.name)
            .show_ui(ui, |ui| {
                for (f, _) in &features {
                    if ui
                        .selectable_label(f.name == chosen.name, &f.name)
                        .clicked()
                    {
                        out.push(Command::ChooseFeature(f.name.clone()));
                    }
                }
            });
        ui.weak(format!("{} components", chosen.range.len()));
    });
    let ep = ds.episodes()[e];
    let step = state.playback.step.min(ep.len.saturating_sub(1));
    Plot::new("feature_plot")
        .legend(Legend::default())
        .x_axis_label("step")
        .allow_scroll(false)
        .height(ui.available_height().max(120.0))
        .show(ui, |plot_ui| {
            for (k, col) in chosen.range.clone().enumerate() {
                let name = chosen
                    .component_names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("{}[{k}]", chosen.name));
                let points: PlotPoints = ep
                    .rows()
                    .enumerate()
                    .map(|(i, r)| {
                        let row = if is_action {
                            ds.action_row(r)
                        } else {
                            ds.obs_row(r)
                        };
                        [i as f64, f64::from(row[col])]
                    })
                    .collect();
                plot_ui.line(Line::new(name, points));
            }
            plot_ui.vline(VLine::new("cursor", step as f64).color(palette::THETA));
        });
}
