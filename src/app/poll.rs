//! Job polling: drains what the background jobs sent since the last frame and turns it into
//! [`Command`]s, so that [`SiftApp::apply`] stays the one place the state changes.

use super::state::{self, Command, Handoff, JobKind, Level};
use super::{ExportMsg, FilterMsg, LoadMsg, SiftApp};
use sift::filter::Progress;

impl SiftApp {
    /// Every message of every running job, as commands for this frame.
    pub(super) fn poll_jobs(&mut self, out: &mut Vec<Command>) {
        if let Some(job) = &mut self.load {
            let elapsed_s = job.started.elapsed().as_secs_f64();
            for m in job.drain() {
                match m {
                    LoadMsg::Stage(s) => out.push(Command::JobStatus(JobKind::Load, s, None)),
                    LoadMsg::Done(ws) => {
                        for w in &ws.warnings {
                            out.push(Command::Log(Level::Warning, w.clone()));
                        }
                        out.push(Command::Log(
                            Level::Info,
                            format!(
                                "opened {}: {} episodes, {} transitions{}{} in {elapsed_s:.2} s",
                                ws.name(),
                                ws.ds.n_episodes(),
                                ws.ds.n_transitions(),
                                ws.labels_path
                                    .as_ref()
                                    .map(|p| format!(", labels {}", state::display_name(p)))
                                    .unwrap_or_default(),
                                ws.result_path
                                    .as_ref()
                                    .map(|p| format!(", result {}", state::display_name(p)))
                                    .unwrap_or_default(),
                            ),
                        ));
                        out.push(Command::Loaded(Handoff::new(*ws)));
                    }
                    LoadMsg::Failed(e) => out.push(Command::Log(Level::Error, e)),
                }
            }
            if job.finished() {
                out.push(Command::JobEnded(JobKind::Load));
            }
        }
        if let Some(job) = &mut self.filter {
            let elapsed_s = job.started.elapsed().as_secs_f64();
            for m in job.drain() {
                match m {
                    FilterMsg::Progress(p) => out.push(filter_progress(p, self.filter_statistic)),
                    FilterMsg::Done(outcome) => {
                        out.push(Command::Log(
                            Level::Info,
                            format!(
                                "filter done: {} turns in {elapsed_s:.1} s, theta_conf {:.3} \
                                 (File > Save selection to keep it)",
                                outcome.result.turns.len(),
                                outcome.result.theta_conf
                            ),
                        ));
                        out.push(Command::FilterDone(outcome));
                    }
                    FilterMsg::Failed(e) => {
                        out.push(Command::Log(Level::Error, format!("filter: {e}")));
                    }
                }
            }
            if job.finished() {
                out.push(Command::JobEnded(JobKind::Filter));
            }
        }
        if let Some(job) = &mut self.rerun {
            for m in job.drain() {
                out.push(match m {
                    Ok(line) => Command::Log(Level::Info, line),
                    Err(e) => Command::Log(Level::Error, e),
                });
            }
            if job.finished() {
                out.push(Command::JobEnded(JobKind::Rerun));
            }
        }
        if let Some(job) = &mut self.export {
            for m in job.drain() {
                out.push(match m {
                    ExportMsg::Progress(done, total) => Command::JobStatus(
                        JobKind::Export,
                        format!("exporting: chunk {done} of {total}"),
                        Some(done as f32 / total.max(1) as f32),
                    ),
                    ExportMsg::Done(summary, path, seconds) => Command::Log(
                        Level::Info,
                        format!(
                            "exported {} episodes, {} transitions to {} in {seconds:.1} s",
                            summary.episodes,
                            summary.transitions,
                            path.display()
                        ),
                    ),
                    ExportMsg::Cancelled(path) => Command::Log(
                        Level::Warning,
                        format!(
                            "export cancelled; nothing was written at {}",
                            path.display()
                        ),
                    ),
                    ExportMsg::Failed(e) => {
                        Command::Log(Level::Error, format!("export failed: {e}"))
                    }
                });
            }
            if job.finished() {
                out.push(Command::JobEnded(JobKind::Export));
            }
        }
    }
}

/// What a progress message of the filter changes.
fn filter_progress(p: Progress, statistic: sift::filter::Statistic) -> Command {
    match p {
        Progress::Turn { turn, n_positive } => Command::JobStatus(
            JobKind::Filter,
            format!("turn {}: {n_positive} positive episodes", turn + 1),
            Some(0.0),
        ),
        Progress::Epoch {
            turn,
            epoch,
            epochs,
            loss,
        } => Command::JobStatus(
            JobKind::Filter,
            format!(
                "turn {} epoch {}/{epochs}: loss {loss:.4}",
                turn + 1,
                epoch + 1
            ),
            Some((epoch + 1) as f32 / epochs.max(1) as f32),
        ),
        Progress::ShareCheck {
            candidate,
            candidates,
        } => Command::JobStatus(
            JobKind::Filter,
            format!(
                "measuring the expert share: split {}/{candidates}",
                candidate + 1
            ),
            Some(candidate as f32 / candidates.max(1) as f32),
        ),
        Progress::TurnDone {
            turn,
            n_selected,
            entered,
            left,
            theta,
            episodes,
        } => Command::FilterTurn {
            statistic,
            theta,
            episodes,
            summary: format!(
                "filter turn {}: {n_selected} episodes selected (+{entered} -{left})",
                turn + 1
            ),
        },
    }
}
