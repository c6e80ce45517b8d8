//! Background jobs: named threads that report through a bounded channel, can be cancelled,
//! and ask the UI for a repaint whenever they have news.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::time::Instant;

/// Capacity of a job's channel: progress beyond it is dropped (the next tick carries the same
/// news), final messages wait for room.
const CHANNEL_CAPACITY: usize = 64;

/// The worker's end of a job.
pub struct Reporter<M> {
    tx: SyncSender<M>,
    ctx: egui::Context,
    cancel: Arc<AtomicBool>,
}

impl<M> Reporter<M> {
    /// Sends a message that must arrive (waits for room), then asks for a repaint.
    pub fn send(&self, message: M) {
        // A closed channel means the UI dropped the job: nobody is left to tell.
        let _ = self.tx.send(message);
        self.ctx.request_repaint();
    }

    /// Sends a progress message if there is room; drops it otherwise.
    pub fn progress(&self, message: M) {
        match self.tx.try_send(message) {
            Ok(()) | Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {}
        }
        self.ctx.request_repaint();
    }

    /// The flag the UI raises to cancel.
    pub fn cancel_flag(&self) -> &AtomicBool {
        &self.cancel
    }

    /// Whether the UI asked the job to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// The UI's end of a job.
pub struct Job<M> {
    rx: Receiver<M>,
    cancel: Arc<AtomicBool>,
    /// When it started.
    pub started: Instant,
    /// What it last said it is doing.
    pub status: String,
    /// Fraction done, when known.
    pub fraction: Option<f32>,
    finished: bool,
}

impl<M: Send + 'static> Job<M> {
    /// Starts `work` on a thread named `name`.
    pub fn spawn(
        name: &str,
        ctx: &egui::Context,
        status: impl Into<String>,
        work: impl FnOnce(Reporter<M>) + Send + 'static,
    ) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel(CHANNEL_CAPACITY);
        let cancel = Arc::new(AtomicBool::new(false));
        let reporter = Reporter {
            tx,
            ctx: ctx.clone(),
            cancel: cancel.clone(),
        };
        std::thread::Builder::new()
            .name(name.to_string())
            .spawn(move || work(reporter))?;
        Ok(Job {
            rx,
            cancel,
            started: Instant::now(),
            status: status.into(),
            fraction: None,
            finished: false,
        })
    }
}

impl<M> Job<M> {
    /// Asks the worker to stop at its next check.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Messages that arrived since the last call; after the worker is gone, `finished` is set.
    pub fn drain(&mut self) -> Vec<M> {
        let mut out = Vec::new();
        loop {
            match self.rx.try_recv() {
                Ok(m) => out.push(m),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    self.finished = true;
                    break;
                }
            }
        }
        out
    }

    /// Whether the worker has ended and every message was drained.
    pub fn finished(&self) -> bool {
        self.finished
    }
}
