//! The episode table: every column sorts, rows are virtualised, a click focuses the episode,
//! and each row's review column labels it expert (E) or not (N).

use egui::{RichText, Ui};
use egui_extras::{Column, TableBuilder};

use super::panels::{Commands, palette};
use super::state::{AppState, Command, SortColumn};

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
pub fn table_ui(ui: &mut Ui, state: &AppState, out: &mut Commands) {
    let Some(data) = &state.data else { return };
    let has_conf = data.confidence.is_some();
    let has_labels = data.policy.is_some();
    let row_height = 20.0;
    let scroll_to = state.table.scroll_to;
    if scroll_to.is_some() {
        // Scrolled there this frame; the request is done.
        out.push(Command::ScrolledTo);
    }
    let mut table = TableBuilder::new(ui)
        .id_salt("episodes")
        .striped(true)
        .resizable(true)
        .sense(egui::Sense::click())
        .cell_layout(egui::Layout::left_to_right(egui::Align::Center))
        .column(Column::exact(52.0))
        .column(Column::exact(84.0))
        .column(Column::exact(70.0))
        .column(Column::exact(52.0))
        .column(Column::exact(60.0))
        .column(Column::exact(80.0))
        .column(Column::exact(60.0))
        .column(Column::exact(70.0))
        .column(Column::exact(84.0))
        .column(Column::exact(66.0))
        .column(Column::initial(100.0).at_least(60.0))
        .column(Column::remainder().at_least(64.0))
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
                (SortColumn::Reviewed, "review"),
                (SortColumn::Return, "return"),
                (SortColumn::Length, "steps"),
                (SortColumn::Success, "success"),
                (SortColumn::Confidence, "mean p"),
                (SortColumn::Min, "min p"),
                (SortColumn::Fused, "fused"),
                (SortColumn::Uncertainty, "uncertainty"),
                (SortColumn::Typical, "behaviour"),
                (SortColumn::Label, "label"),
                (SortColumn::Selected, "selected"),
            ];
            for (c, title) in cols {
                header.col(|ui| sort_header(ui, state, c, title, out));
            }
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
                    let current = data.reviewed.get(&e).copied();
                    for (value, text, hover) in [
                        (None, "–", "Not reviewed: the score decides"),
                        (Some(true), "E", "Reviewed expert: always selected"),
                        (Some(false), "N", "Reviewed not expert: never selected"),
                    ] {
                        let mut label = RichText::new(text);
                        if current == value {
                            label = label.strong().color(match value {
                                Some(true) => palette::EXPERT,
                                Some(false) => palette::OTHER,
                                None => palette::ALL,
                            });
                        }
                        // Only a label is highlighted: most rows have none.
                        if ui
                            .selectable_label(current == value && value.is_some(), label)
                            .on_hover_text(hover)
                            .clicked()
                            && current != value
                        {
                            out.push(Command::SetOverride(e, value));
                        }
                    }
                });
                row.col(|ui| {
                    ui.label(format!("{:.1}", data.returns[e]));
                });
                row.col(|ui| {
                    ui.label(data.lens[e].to_string());
                });
                row.col(|ui| {
                    // Success is the cube at its goal: TriFinger data only.
                    ui.label(if !data.ds.layout().is_trifinger() {
                        "–"
                    } else if data.success[e] {
                        "yes"
                    } else {
                        "no"
                    });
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
                    match data.confidence_fused.as_ref() {
                        Some(p) => ui.label(format!("{:.3}", p[e])),
                        None => ui.weak("–"),
                    };
                });
                row.col(|ui| {
                    match data.uncertainty.as_ref() {
                        Some(u) => ui
                            .label(format!("{:.3}", u[e]))
                            .on_hover_text("The spread of the selection statistic over the classifiers that scored the episode"),
                        None => ui.weak("–"),
                    };
                });
                row.col(|ui| {
                    match data.typical_distance.as_ref() {
                        Some(d) => ui.label(format!("{:.2}", d[e])).on_hover_text(
                            "How far the episode acts from its nearest episodes of the fused \
                             rank's top half (standardised torques, their spread and changes, \
                             joint speeds; smaller = more typical): the push rank counts it \
                             where the classifier is not trusted",
                        ),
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
                if row.response().clicked() {
                    out.push(Command::Focus(e));
                }
            });
        });
}
