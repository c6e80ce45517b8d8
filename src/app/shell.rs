//! The eframe shell: the window, what persists between sessions, and the screenshot mode
//! (`sift view --screenshot`: render once loaded, save a PNG, exit).
#![allow(clippy::print_stderr)]

use std::path::{Path, PathBuf};

use anyhow::Result;

use sift::formats::Overwrite;

use super::state::Persisted;
use super::{SiftApp, ViewOptions};

impl SiftApp {
    pub(super) fn screenshot_step(&mut self, ctx: &egui::Context) {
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
