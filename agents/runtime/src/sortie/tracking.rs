//! How a sortie keeps in step with the agent: its pacing ([`Pace`]: it may not run ahead of the
//! agent's simulated time), its task reports made exactly once ([`Tracker`]) and how its loop
//! ended ([`Outcome`]).

use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex};

use vigna_domain::TaskId;

use super::plan::{ReportSink, SortieReport};
use crate::plant::PlantState;

/// The runtime's side of the pacing: the simulated time the sortie may run up to.
#[derive(Debug, Default)]
pub(crate) struct PaceState {
    until_s: f64,
    stop: bool,
}

#[derive(Debug, Default)]
pub(crate) struct Pace {
    state: Mutex<PaceState>,
    wake: Condvar,
}

impl Pace {
    /// Blocks until the sortie may simulate up to `t_s`; `false` when asked to stop.
    pub(crate) fn wait_until(&self, t_s: f64) -> bool {
        let Ok(mut g) = self.state.lock() else {
            return false;
        };
        loop {
            if g.stop {
                return false;
            }
            if g.until_s >= t_s {
                return true;
            }
            g = match self.wake.wait(g) {
                Ok(g) => g,
                Err(_) => return false,
            };
        }
    }

    /// Lets the sortie simulate up to `t_s`.
    pub(crate) fn allow_until(&self, t_s: f64) {
        self.set(|p| p.until_s = p.until_s.max(t_s));
    }

    /// Asks the sortie to stop at its next wait.
    pub(crate) fn stop(&self) {
        self.set(|p| p.stop = true);
    }

    fn set(&self, f: impl FnOnce(&mut PaceState)) {
        if let Ok(mut g) = self.state.lock() {
            f(&mut g);
        }
        self.wake.notify_all();
    }
}

/// How a sortie's loop ended.
pub(crate) struct Outcome {
    /// The vehicle's last state.
    pub(crate) state: PlantState,
    /// The closed-loop figures.
    pub(crate) figures: BTreeMap<String, f64>,
    /// How many of the sortie's tasks (from the first) the loop completed.
    pub(crate) completed: usize,
    /// Why the loop stopped short, if it did.
    pub(crate) failure: Option<String>,
}

/// Turns "task k started / done" into reports, exactly once each.
pub(crate) struct Tracker<'a> {
    pub(crate) sink: &'a ReportSink,
    tasks: Vec<TaskId>,
    started: usize,
    done: usize,
}

impl<'a> Tracker<'a> {
    pub(crate) fn new(sink: &'a ReportSink, tasks: Vec<TaskId>) -> Self {
        Self {
            sink,
            tasks,
            started: 0,
            done: 0,
        }
    }

    pub(crate) fn start_up_to(&mut self, k: usize) {
        while self.started <= k && self.started < self.tasks.len() {
            let _ = self
                .sink
                .send(SortieReport::Started(self.tasks[self.started].clone()));
            self.started += 1;
        }
    }

    pub(crate) fn progress(&mut self, k: usize, p: f64) {
        self.start_up_to(k);
        if let Some(t) = self.tasks.get(k) {
            let _ = self.sink.send(SortieReport::Progress {
                task: t.clone(),
                progress: p.clamp(0.0, 1.0) as f32,
            });
        }
    }

    /// Tasks `..n` are done (all but the last sortie task, whose `Done` carries the figures).
    pub(crate) fn done_up_to(&mut self, n: usize) {
        while self.done < n.min(self.tasks.len().saturating_sub(1)) {
            self.start_up_to(self.done);
            let _ = self.sink.send(SortieReport::Done {
                task: self.tasks[self.done].clone(),
                figures: BTreeMap::new(),
            });
            self.done += 1;
        }
    }

    /// At the end: the tasks the loop completed are done, the others failed.
    pub(crate) fn finish(&mut self, out: &Outcome) {
        self.done_up_to(out.completed);
        while self.done < self.tasks.len() {
            let task = self.tasks[self.done].clone();
            if self.done < out.completed {
                self.start_up_to(self.done);
                let _ = self.sink.send(SortieReport::Done {
                    task,
                    figures: BTreeMap::new(),
                });
            } else {
                let why = out
                    .failure
                    .clone()
                    .unwrap_or_else(|| "not completed by the sortie".into());
                // the task the loop stopped in failed; the ones after it were never begun
                let reason = if self.done == out.completed {
                    why
                } else {
                    format!("not begun: the sortie stopped before it ({why})")
                };
                let _ = self.sink.send(SortieReport::Failed { task, reason });
            }
            self.done += 1;
        }
    }
}

/// How often (simulated seconds) the vehicle's state is reported.
pub(crate) const MOVED_EVERY_S: f64 = 0.2;

pub(crate) type SortieEnd = Result<Outcome, String>;
