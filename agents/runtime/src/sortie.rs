//! A sortie: one run of a vehicle's on-board planning and control through a list of tasks,
//! against the simulated plant of its kind, on a thread of its own.
//!
//! The control loops are the phase crates' own closed loops (`vigna_fixedwing::fly_mission_on`,
//! `vigna_ugv::drive::drive_passes_on`, `vigna_quadrotor::Flight`), each driving the plant the
//! sortie hands it: the one the agent's [`VehicleSource`] gives for the sortie (the vehicle
//! seam, see [`crate::vehicles`]). The runtime only paces the loops to its clock (a loop step
//! may not run ahead of the agent's simulated time) and turns what they do into
//! [`SortieReport`]s. A real vehicle is another source; nothing here changes.
//!
//! Truth and belief apart: planning and control get the published map only; the simulated
//! plant and the figures get the scenario's ground truth ([`crate::truth`]) when there is one
//! in the map's frame (`truth_available` 1), else the map stands in (`truth_available` 0).
//! UGV: `collisions_truth` (the true body against the true canopy and the fence),
//! `collisions_map` (against the planning world), `turning_area_exits` (the true body leaving
//! the map's headland area its turn was planned in), the cross-track error against the map's
//! inter-row line it tracks, the demands beyond its limits (`steer_angle_limited_steps`,
//! `steer_rate_limited_steps`, `wheel_speed_limited_steps`) and `wheel_qp_residual_max`; its
//! plant feels the slope of the true ground (more wheel slip climbing, creep down cross
//! slopes: `slip_lateral_max_mps`).
//! Quadrotor: it flies over the true ground in the case study's turbulence;
//! `agl_err_max_m` against the true ground, `agl_err_map_max_m` against the map's,
//! `row_clearance_min_m` to the true canopy, `row_clearance_map_min_m` to the map's rows, and
//! what it could not give of its controller's demand (`thrust_at_limit_steps` and
//! `torque_at_limit_steps`: airborne steps with the command on a bound of the input box;
//! `rotor_saturation_steps`; `thrust_shortfall_*` and `torque_shortfall_*`: the demand before
//! the clip and the mixer against what the saturated rotors gave).

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex};

use vigna_domain::task::Direction;
use vigna_domain::{Task, TaskId, TaskKind, VehicleKind, VineyardMap};
use vigna_wire::messages::Capture;

use crate::plant::PlantState;
use crate::vehicles::{SortieContext, VehicleSource};
use crate::{field, kinds};

/// What a sortie tells the runtime, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum SortieReport {
    /// The vehicle's state (sent every few tenths of a simulated second).
    Moved {
        state: PlantState,
        progress: f32,
    },
    Started(TaskId),
    Progress {
        task: TaskId,
        progress: f32,
    },
    Done {
        task: TaskId,
        figures: BTreeMap<String, f64>,
    },
    Failed {
        task: TaskId,
        reason: String,
    },
    Capture(Capture),
    /// The sortie's closed-loop figures, sent as its loop ends (completed, failed or stopped),
    /// before the reports of its last tasks: a task's end never reaches the coordinator before
    /// the figures of the sortie that did it.
    Figures {
        figures: BTreeMap<String, f64>,
        /// The loop stopped before every task was done.
        interrupted: bool,
    },
    /// The sortie is over; `figures` are its closed-loop figures (as in [`SortieReport::Figures`]).
    Ended {
        state: PlantState,
        figures: BTreeMap<String, f64>,
    },
}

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

    fn set(&self, f: impl FnOnce(&mut PaceState)) {
        if let Ok(mut g) = self.state.lock() {
            f(&mut g);
        }
        self.wake.notify_all();
    }
}

/// Where a sortie's reports go.
pub type ReportSink = tokio::sync::mpsc::UnboundedSender<SortieReport>;

/// A running sortie. Dropping it stops the thread.
#[derive(Debug)]
pub struct Sortie {
    pace: Arc<Pace>,
    /// Task ids in the order they are done.
    pub tasks: Vec<TaskId>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Sortie {
    /// Lets the sortie simulate up to `t_s` seconds of its own time.
    pub fn allow_until(&self, t_s: f64) {
        self.pace.set(|p| p.until_s = p.until_s.max(t_s));
    }

    /// Whether the sortie's thread has ended.
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }
}

impl Drop for Sortie {
    fn drop(&mut self) {
        self.pace.set(|p| p.stop = true);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Everything a sortie needs.
#[derive(Debug, Clone)]
pub struct SortiePlan {
    pub kind: VehicleKind,
    pub tasks: Vec<Task>,
    pub map: Arc<VineyardMap>,
    /// Where the vehicle is when the sortie starts (ENU, up AMSL relative to the origin).
    pub start: PlantState,
    pub seed: u64,
    /// Mean wind for the aerial vehicles, ENU m/s.
    pub mean_wind_enu_mps: [f64; 3],
    /// Where to write the sortie's plots (SVG), if anywhere.
    pub plot: Option<std::path::PathBuf>,
    /// Fault injection (UGV): the inter-rows where the vehicle's implement fails a third of
    /// the way along a pass, which ends the sortie there with that pass failed.
    pub fail_in_inter_rows: Vec<u32>,
    /// The scenario's ground truth (see [`crate::truth`]), for the simulated plant and the
    /// figures only; `None` (or a truth in another frame than the map's) lets the map stand in.
    pub truth: Option<Arc<crate::truth::GroundTruth>>,
    /// Where the sortie's vehicle comes from.
    pub vehicles: Arc<dyn VehicleSource>,
}

impl SortiePlan {
    pub(crate) fn context(&self) -> SortieContext<'_> {
        SortieContext {
            map: &self.map,
            seed: self.seed,
        }
    }

    /// The ground truth when it can be compared with the map (same frame).
    pub(crate) fn truth(&self) -> Option<&crate::truth::GroundTruth> {
        let t = self.truth.as_deref()?;
        if t.fits(&self.map) {
            Some(t)
        } else {
            tracing::warn!(
                "the scenario's ground truth is not in the map's frame: the figures are measured against the map"
            );
            None
        }
    }
}

/// Writes a sortie's plots; a failure is logged (plots are not worth stopping the vehicle).
pub(crate) fn plot(plan: &SortiePlan, title: &str, panels: &[crate::plots::Panel]) {
    if let Some(path) = &plan.plot {
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        match crate::plots::write_panels(path, title, panels) {
            Ok(()) => tracing::info!(path = %path.display(), "sortie plots written"),
            Err(e) => tracing::warn!("sortie plots: {e}"),
        }
    }
}

/// Starts a sortie on its own thread. Its first report comes once the runtime allows time.
pub fn start(plan: SortiePlan, sink: ReportSink) -> std::io::Result<Sortie> {
    let pace = Arc::new(Pace::default());
    let tasks = plan.tasks.iter().map(|t| t.id.clone()).collect();
    let p = pace.clone();
    let thread = std::thread::Builder::new()
        .name(format!("sortie-{}", plan.kind))
        .spawn(move || run(plan, &p, &sink))?;
    Ok(Sortie {
        pace,
        tasks,
        thread: Some(thread),
    })
}

/// Reports through `sink` while pacing on `pace`; every task ends `Done` or `Failed`.
fn run(plan: SortiePlan, pace: &Pace, sink: &ReportSink) {
    let mut tracker = Tracker {
        sink,
        tasks: plan.tasks.iter().map(|t| t.id.clone()).collect(),
        started: 0,
        done: 0,
    };
    let result = match plan.kind {
        VehicleKind::FixedWing => kinds::fixed_wing::survey(&plan, pace, &mut tracker),
        VehicleKind::Ugv4ws => kinds::ugv::drive(&plan, pace, &mut tracker),
        VehicleKind::Quadrotor => kinds::quadrotor::fly_passes(&plan, pace, &mut tracker),
    };
    let out = result.unwrap_or_else(|reason| Outcome {
        state: plan.start,
        figures: BTreeMap::new(),
        completed: 0,
        failure: Some(reason),
    });
    if let Some(why) = &out.failure {
        tracing::warn!("sortie of {} tasks ended early: {why}", plan.tasks.len());
    }
    let _ = sink.send(SortieReport::Figures {
        figures: out.figures.clone(),
        interrupted: out.failure.is_some() || out.completed < plan.tasks.len(),
    });
    tracker.finish(&out);
    let _ = sink.send(SortieReport::Ended {
        state: out.state,
        figures: out.figures,
    });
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

impl Tracker<'_> {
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
    fn finish(&mut self, out: &Outcome) {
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

pub(crate) fn terrain_of(map: &VineyardMap) -> impl Fn(f64, f64) -> f64 + '_ {
    move |e, n| map.terrain.height(e, n).unwrap_or(map.origin.alt_m)
}

pub(crate) type SortieEnd = Result<Outcome, String>;

/// A pass task's inter-row and direction, and how to measure its progress on `map`.
fn pass_of(
    map: &VineyardMap,
    task: &Task,
) -> Result<((u32, Direction), field::PassProgress), String> {
    match task.kind {
        TaskKind::Pass {
            inter_row,
            direction,
            segment,
            ..
        } => {
            let progress = field::PassProgress::new(map, inter_row, direction, segment)
                .map_err(|e| format!("{}: {e}", task.id))?;
            Ok(((inter_row, direction), progress))
        }
        TaskKind::Survey { .. } => Err(format!("{} is a survey task, not a pass", task.id)),
    }
}

/// A sortie's passes (inter-row and direction each) and their progress measures, in order.
pub(crate) type SortiePasses = (Vec<(u32, Direction)>, Vec<field::PassProgress>);

/// The passes of a sortie: inter-row and direction each, and their progress measures.
pub(crate) fn passes_of(map: &VineyardMap, tasks: &[Task]) -> Result<SortiePasses, String> {
    let mut out = (
        Vec::with_capacity(tasks.len()),
        Vec::with_capacity(tasks.len()),
    );
    for t in tasks {
        let (pass, progress) = pass_of(map, t)?;
        out.0.push(pass);
        out.1.push(progress);
    }
    Ok(out)
}
