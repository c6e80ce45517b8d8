//! One frame's layout and input: the panels placed around the central plots and table, the
//! keyboard shortcuts, dropped files and real-time playback, all as [`Command`]s.

use std::path::Path;
use std::time::Instant;

use super::state::{Command, LoadRequest, ReviewAnswer};
use super::{SiftApp, panels, plots, table, view3d};

impl SiftApp {
    pub(super) fn draw(&mut self, ui: &mut egui::Ui, out: &mut Vec<Command>) {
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
                    panels::review_ui(ui, &self.state, jobs.filter.is_some(), out);
                    ui.separator();
                    panels::jobs_ui(ui, &self.state, &jobs, out);
                });
            });
        egui::Panel::right("episode")
            .resizable(true)
            .default_size(ui.available_width() * 0.4)
            .show(ui, |ui| {
                ui.heading("Episode");
                plots::detail_ui(ui, &self.state, out);
                ui.separator();
                let arena = self
                    .state
                    .data
                    .as_ref()
                    .is_none_or(|d| d.ds.layout().is_trifinger());
                if arena {
                    view3d::scene_ui(ui, &self.state, out);
                } else {
                    plots::features_ui(ui, &self.state, out);
                }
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
                        plots::return_histogram_ui(ui, &self.state);
                    });
                });
                ui.allocate_ui(egui::vec2(w, plot_height), |ui| {
                    ui.vertical(|ui| {
                        ui.strong("Confidence");
                        plots::confidence_histogram_ui(ui, &self.state, out);
                    });
                });
                ui.allocate_ui(egui::vec2(w, plot_height), |ui| {
                    ui.vertical(|ui| {
                        ui.strong("Return vs confidence");
                        plots::scatter_ui(ui, &self.state, out);
                    });
                });
            });
            ui.separator();
            table::table_ui(ui, &self.state, out);
        });
    }

    /// Keyboard shortcuts and dropped files.
    pub(super) fn input(&mut self, ctx: &egui::Context, out: &mut Vec<Command>) {
        let typing = ctx.egui_wants_keyboard_input();
        ctx.input(|i| {
            if !typing {
                if i.key_pressed(egui::Key::Space) {
                    out.push(Command::TogglePlay);
                }
                let reviewing = self.state.review.active;
                if reviewing {
                    for (key, answer) in [
                        (egui::Key::E, ReviewAnswer::Expert),
                        (egui::Key::N, ReviewAnswer::NotExpert),
                        (egui::Key::S, ReviewAnswer::Skip),
                    ] {
                        if i.key_pressed(key) {
                            out.push(Command::Review(answer));
                        }
                    }
                    if i.key_pressed(egui::Key::U) {
                        out.push(Command::UndoReview);
                    }
                }
                // N steps through the table outside the review mode, where it means "not".
                if i.key_pressed(egui::Key::ArrowDown)
                    || (!reviewing && i.key_pressed(egui::Key::N))
                {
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

    pub(super) fn advance_playback(&mut self, ctx: &egui::Context, out: &mut Vec<Command>) {
        let now = Instant::now();
        let dt_s = self
            .last_frame
            .map_or(0.0, |t| now.duration_since(t).as_secs_f64().min(0.1));
        self.last_frame = Some(now);
        if self.state.playback.playing {
            let len = self.state.focus_len();
            let steps = dt_s / f64::from(sift::trifinger::STEP_DT_S) + self.state.playback.carry;
            let whole = steps.floor();
            out.push(Command::SetPlaybackCarry(steps - whole));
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
