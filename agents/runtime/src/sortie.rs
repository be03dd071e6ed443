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
use vigna_domain::{Enu, Task, TaskId, TaskKind, VehicleKind, VineyardMap};
use vigna_wire::messages::Capture;

use crate::field;
use crate::plant::PlantState;
use crate::vehicles::{SortieContext, VehicleSource};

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
struct PaceState {
    until_s: f64,
    stop: bool,
}

#[derive(Debug, Default)]
struct Pace {
    state: Mutex<PaceState>,
    wake: Condvar,
}

impl Pace {
    /// Blocks until the sortie may simulate up to `t_s`; `false` when asked to stop.
    fn wait_until(&self, t_s: f64) -> bool {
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
    fn context(&self) -> SortieContext<'_> {
        SortieContext {
            map: &self.map,
            seed: self.seed,
        }
    }

    /// The ground truth when it can be compared with the map (same frame).
    fn truth(&self) -> Option<&crate::truth::GroundTruth> {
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
fn plot(plan: &SortiePlan, title: &str, panels: &[crate::plots::Panel]) {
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
        VehicleKind::FixedWing => survey(&plan, pace, &mut tracker),
        VehicleKind::Ugv4ws => drive(&plan, pace, &mut tracker),
        VehicleKind::Quadrotor => fly_passes(&plan, pace, &mut tracker),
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
struct Outcome {
    /// The vehicle's last state.
    state: PlantState,
    /// The closed-loop figures.
    figures: BTreeMap<String, f64>,
    /// How many of the sortie's tasks (from the first) the loop completed.
    completed: usize,
    /// Why the loop stopped short, if it did.
    failure: Option<String>,
}

/// Turns "task k started / done" into reports, exactly once each.
struct Tracker<'a> {
    sink: &'a ReportSink,
    tasks: Vec<TaskId>,
    started: usize,
    done: usize,
}

impl Tracker<'_> {
    fn start_up_to(&mut self, k: usize) {
        while self.started <= k && self.started < self.tasks.len() {
            let _ = self
                .sink
                .send(SortieReport::Started(self.tasks[self.started].clone()));
            self.started += 1;
        }
    }

    fn progress(&mut self, k: usize, p: f64) {
        self.start_up_to(k);
        if let Some(t) = self.tasks.get(k) {
            let _ = self.sink.send(SortieReport::Progress {
                task: t.clone(),
                progress: p.clamp(0.0, 1.0) as f32,
            });
        }
    }

    /// Tasks `..n` are done (all but the last sortie task, whose `Done` carries the figures).
    fn done_up_to(&mut self, n: usize) {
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
const MOVED_EVERY_S: f64 = 0.2;

fn terrain_of(map: &VineyardMap) -> impl Fn(f64, f64) -> f64 + '_ {
    move |e, n| map.terrain.height(e, n).unwrap_or(map.origin.alt_m)
}

type SortieEnd = Result<Outcome, String>;

/// The fixed-wing's survey: one task, the grid's waypoints, flown by guidance + tube MPC.
fn survey(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    let [task] = plan.tasks.as_slice() else {
        return Err(format!(
            "a fixed-wing sortie flies one survey task, got {}",
            plan.tasks.len()
        ));
    };
    let TaskKind::Survey {
        waypoints,
        trigger_hz,
        ..
    } = &task.kind
    else {
        return Err(format!("{} is not a survey task", task.id));
    };
    if waypoints.len() < 2 {
        return Err("a survey needs at least two waypoints".into());
    }
    let origin_alt = plan.map.origin.alt_m;
    let wps: Vec<vigna_fixedwing::Waypoint> = waypoints
        .iter()
        .map(|w| vigna_fixedwing::Waypoint {
            east: w.east,
            north: w.north,
            up: w.up,
        })
        .collect();
    let mut cfg = vigna_fixedwing::FlightConfig::default();
    cfg.wind.mean_enu_mps = plan.mean_wind_enu_mps;
    if trigger_hz.is_finite() && *trigger_hz > 0.0 {
        cfg.camera.rate_hz = *trigger_hz;
    }
    // the camera footprints and the height figures over the true ground (the map's without one)
    let map_ground = terrain_of(&plan.map);
    let truth = plan.truth();
    let ground = |e: f64, n: f64| match truth {
        Some(t) => t.ground(e, n),
        None => map_ground(e, n),
    };
    let mut plant = plan.vehicles.fixed_wing(plan.context(), &cfg, &wps)?;
    let mut next_report = 0.0;
    let mut last = plan.start;
    let mut index = 0u32;
    let sink = tracker.sink;
    tracker.start_up_to(0);
    let log = vigna_fixedwing::fly_mission_on(&mut *plant, &wps, &cfg, &ground, &mut |s| {
        if !pace.wait_until(s.time_s) {
            return false;
        }
        let a = s.state;
        if let Some(c) = s.capture {
            let corners = c
                .footprint
                .map_or([[0.0; 2]; 4], |f| f.map(|p| [p[0], p[1]]));
            let _ = sink.send(SortieReport::Capture(Capture {
                index,
                time_s: c.time_s,
                position: Enu::new(c.position[0], c.position[1], c.position[2] - origin_alt),
                roll_deg: c.roll.to_degrees(),
                pitch_deg: c.pitch.to_degrees(),
                yaw_deg: c.yaw.to_degrees(),
                footprint: corners,
            }));
            index += 1;
        }
        if s.time_s >= next_report {
            next_report = s.time_s + MOVED_EVERY_S;
            last = PlantState {
                position: Enu::new(a.east, a.north, a.up - origin_alt),
                yaw_rad: std::f64::consts::FRAC_PI_2 - a.heading,
                speed_mps: a.airspeed,
                battery: plan.start.battery,
            };
            let progress = s.leg.map_or(0.0, |l| l as f64 / s.legs.max(1) as f64) as f32;
            let _ = sink.send(SortieReport::Moved {
                state: last,
                progress,
            });
            let _ = sink.send(SortieReport::Progress {
                task: task.id.clone(),
                progress,
            });
        }
        true
    })
    .map_err(|e| format!("survey flight: {e}"))?;
    plot(
        plan,
        "survey flight: guidance + tube MPC (Figs. 9–11)",
        &crate::plots::survey_panels(&log),
    );
    let m = &log.metrics;
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    put("captures", m.captures as f64);
    put("max_dev_pct", m.max_dev_pct.max);
    put("max_dev_altitude_pct", m.max_dev_pct.altitude);
    put("max_dev_heading_pct", m.max_dev_pct.heading);
    put("max_dev_airspeed_pct", m.max_dev_pct.airspeed);
    put("state_bound_pct", m.state_bound_pct);
    put(
        "state_exceedances",
        (m.state_exceedances.altitude + m.state_exceedances.heading + m.state_exceedances.airspeed)
            as f64,
    );
    put(
        "constraint_violations",
        m.constraint_violations.total as f64,
    );
    put("wind_mps", m.wind_mps);
    put("turbulence_sigma_mps", m.turbulence_sigma_mps);
    put("wind_max_mps", m.wind_max_mps);
    put("mpc_steps", m.mpc_steps as f64);
    put("infeasible_steps", m.infeasible_steps as f64);
    put("tube_resets", m.tube_resets as f64);
    put("flight_time_s", m.flight_time_s);
    put("truth_available", f64::from(u8::from(truth.is_some())));
    put("agl_min_m", m.agl_min_m);
    put("cross_track_max_m", m.cross_track_max_m);
    put("cross_track_mean_m", m.cross_track_mean_m);
    put("unheld_constraints", m.unheld.len() as f64);
    Ok(Outcome {
        state: last,
        figures: f,
        completed: usize::from(m.completed),
        failure: (!m.completed).then(|| format!("survey not completed: {}", m.unheld.join("; "))),
    })
}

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
type SortiePasses = (Vec<(u32, Direction)>, Vec<field::PassProgress>);

/// The passes of a sortie: inter-row and direction each, and their progress measures.
fn passes_of(map: &VineyardMap, tasks: &[Task]) -> Result<SortiePasses, String> {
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

/// The UGV's passes: the steering law and wheel QP along the rows, RRT* + DWA in the turns.
fn drive(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    use vigna_ugv::drive::{DrivePhase, DriveWorld, UgvConfig, drive_passes_on};
    use vigna_ugv::world::Pose2;
    let map = &plan.map;
    let here = [plan.start.position.east, plan.start.position.north];
    let mut cfg = UgvConfig::default();
    let (tasks, measures) = passes_of(map, &plan.tasks)?;
    // transit legs where the vehicle starts mid-row or a pass starts in the other headland
    let route = field::ugv_route(
        map,
        here,
        plan.start.yaw_rad,
        &tasks,
        cfg.headland_extension,
    )
    .map_err(|e| e.to_string())?;
    let (world, passes) = (&route.world, &route.passes);
    let truth = plan.truth();
    let true_world = match truth {
        Some(t) => Some(t.ugv_world().map_err(|e| format!("ground truth: {e}"))?),
        None => None,
    };
    // the simulation's time limit (a stop for a vehicle that gets nowhere) grows with the route
    let along: f64 = passes.iter().map(|p| field::length(&p.centerline)).sum();
    cfg.max_sim_time = cfg
        .max_sim_time
        .max(3.0 * along / cfg.row_speed + 300.0 * passes.len() as f64);
    let work = |k: usize| route.work.get(k).copied().flatten();
    let s = plan.start;
    let start = Pose2::new(s.position.east, s.position.north, s.yaw_rad);
    let ground = plan.start.position.up;
    let mut last = plan.start;
    let mut next_report = 0.0;
    let sink = tracker.sink;
    let mut injected: Option<String> = None;
    let mut plant = plan.vehicles.ugv(plan.context(), &cfg, start)?;
    let judged = DriveWorld {
        planning: world,
        truth: true_world.as_ref(),
    };
    let log = drive_passes_on(
        &mut *plant,
        judged,
        passes,
        start,
        &cfg,
        plan.seed,
        &mut |st| {
            if !pace.wait_until(st.t) {
                return false;
            }
            if let DrivePhase::Row { pass } = st.phase
                && let Some(k) = work(pass)
                && plan.fail_in_inter_rows.contains(&tasks[k].0)
                && measures[k].at([st.pose.x, st.pose.y]) >= 1.0 / 3.0
            {
                injected = Some(format!(
                    "injected fault: the implement failed a third of the way along inter-row {}",
                    tasks[k].0
                ));
                return false;
            }
            tracker.done_up_to(route.work_done(st.passes_done));
            if st.t >= next_report {
                next_report = st.t + MOVED_EVERY_S;
                last = PlantState {
                    position: Enu::new(st.pose.x, st.pose.y, ground),
                    yaw_rad: st.pose.theta,
                    speed_mps: st.speed_mps,
                    battery: plan.start.battery,
                };
                let at = [st.pose.x, st.pose.y];
                let in_row = match st.phase {
                    DrivePhase::Row { pass } => work(pass).map_or(0.0, |k| measures[k].at(at)),
                    _ => 0.0,
                };
                let overall =
                    (route.work_done(st.passes_done) as f64 + in_row) / tasks.len() as f64;
                let _ = sink.send(SortieReport::Moved {
                    state: last,
                    progress: overall as f32,
                });
                match st.phase {
                    DrivePhase::Row { pass } => {
                        if let Some(k) = work(pass) {
                            tracker.progress(k, in_row)
                        }
                    }
                    DrivePhase::Turn { to, .. } => {
                        if let Some(k) = work(to) {
                            tracker.progress(k, 0.0)
                        }
                    }
                    _ => {}
                }
            }
            true
        },
    )
    .map_err(|e| format!("drive: {e}"))?;
    let lines: Vec<Vec<[f64; 2]>> = passes.iter().map(|p| p.centerline.clone()).collect();
    plot(
        plan,
        "UGV passes: steering law + wheel QP, RRT* + DWA turns (Figs. 18–19)",
        &crate::plots::drive_panels(&log, &lines, &field::row_obstacles(map)),
    );
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    let done = route.work_done(log.passes_done);
    put("passes_done", done as f64);
    put("passes_total", tasks.len() as f64);
    put(
        "work_m",
        measures.iter().take(done).map(|m| m.work_m()).sum(),
    );
    put("transit_legs", route.transit_legs() as f64);
    put("distance_m", log.distance_m);
    put("cte_max_m", log.cte_max_m);
    put("cte_rms_m", log.cte_rms_m);
    put("truth_available", f64::from(u8::from(truth.is_some())));
    put("collisions_truth", log.collisions_truth as f64);
    put("collisions_map", log.collisions_map as f64);
    put("turning_area_exits", log.turning_area_exits as f64);
    put("wheel_qp_residual_max", log.wheel_qp_residual_max);
    put("slip_lateral_max_mps", log.slip_lateral_max_mps);
    put(
        "steer_angle_limited_steps",
        log.steer_angle_limited_steps as f64,
    );
    put(
        "steer_rate_limited_steps",
        log.steer_rate_limited_steps as f64,
    );
    put(
        "wheel_speed_limited_steps",
        log.wheel_speed_limited_steps as f64,
    );
    put("sim_time_s", log.sim_time_s);
    put("turns", log.turns.len() as f64);
    put(
        "turns_dwa",
        log.turns.iter().filter(|t| t.dwa_reference).count() as f64,
    );
    Ok(Outcome {
        state: last,
        figures: f,
        completed: done,
        failure: injected.or_else(|| log.failure.clone()),
    })
}

/// The quadrotor's passes: take-off, terrain following at 1.5 m through the inter-rows,
/// overflight home and landing, by linear MPC.
fn fly_passes(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    use vigna_quadrotor::model::idx;
    let map = &plan.map;
    let (passes, measures) = passes_of(map, &plan.tasks)?;
    let home = [plan.start.position.east, plan.start.position.north];
    let path = field::quad_path(map, &passes, home).map_err(|e| e.to_string())?;
    let footprints = field::row_footprints(map);
    // the case study's disturbance: turbulence of about 1 m/s with gusts, the mean wind on top
    let cfg = vigna_quadrotor::QuadConfig {
        wind: vigna_quadrotor::QuadWindConfig::paper([
            plan.mean_wind_enu_mps[0],
            plan.mean_wind_enu_mps[1],
        ]),
        ..Default::default()
    };
    let terrain = terrain_of(map);
    let truth = plan.truth();
    let true_rows = truth.map(|t| t.row_footprints());
    let true_ground = |e: f64, n: f64| truth.map_or(f64::NAN, |t| t.ground(e, n));
    let world = match &true_rows {
        Some(rows) => vigna_quadrotor::FlightWorld {
            map_terrain: &terrain,
            map_rows: &footprints,
            true_terrain: &true_ground,
            true_rows: rows,
        },
        None => vigna_quadrotor::FlightWorld::map_only(&terrain, &footprints),
    };
    let origin_alt = map.origin.alt_m;
    let plant = plan.vehicles.quadrotor(plan.context(), &cfg, home)?;
    let mut flight = vigna_quadrotor::Flight::in_world(&path, home, &cfg, world, plant)
        .map_err(|e| format!("quadrotor flight: {e}"))?;
    let windows = flight.controller().reference().pass_windows().to_vec();
    let mut last = plan.start;
    let mut next_report = 0.0;
    let sink = tracker.sink;
    while !flight.is_done() {
        if !pace.wait_until(flight.time()) {
            break;
        }
        let r = flight
            .step()
            .map_err(|e| format!("quadrotor flight: {e}"))?;
        let done_passes = windows.iter().filter(|w| r.t >= w.1).count();
        tracker.done_up_to(done_passes);
        if r.t >= next_report {
            next_report = r.t + MOVED_EVERY_S;
            let x = r.state;
            last = PlantState {
                position: Enu::new(x[idx::X], x[idx::Y], x[idx::Z] - origin_alt),
                yaw_rad: x[idx::PSI],
                speed_mps: (x[idx::VX].powi(2) + x[idx::VY].powi(2) + x[idx::VZ].powi(2)).sqrt(),
                battery: plan.start.battery,
            };
            let _ = sink.send(SortieReport::Moved {
                state: last,
                progress: r.progress as f32,
            });
            if let Some(k) = windows.iter().position(|w| r.t < w.1)
                && r.t >= windows[k].0
            {
                tracker.progress(k, measures[k].at([x[idx::X], x[idx::Y]]));
            }
        }
    }
    let log = flight.finish();
    plot(
        plan,
        "quadrotor passes: terrain following + linear MPC (Figs. 20–21)",
        &crate::plots::quad_panels(&log, &footprints),
    );
    let m = &log.metrics;
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    put("passes_done", m.passes_done as f64);
    put("passes_total", m.passes_total as f64);
    put(
        "work_m",
        measures
            .iter()
            .take(m.passes_done)
            .map(|p| p.work_m())
            .sum(),
    );
    put("pos_dev_max_m", m.pos_dev_max_m);
    put("pos_dev_rms_m", m.pos_dev_rms_m);
    put("dev_max_pct", m.dev_max_pct);
    put("truth_available", f64::from(u8::from(truth.is_some())));
    put("agl_err_max_m", m.agl_err_max_m);
    put("agl_err_map_max_m", m.agl_err_map_max_m);
    put("row_clearance_min_m", m.row_clearance_min_m);
    put("row_clearance_map_min_m", m.row_clearance_map_min_m);
    put("rotor_saturation_steps", m.rotor_saturation_steps as f64);
    put("thrust_at_limit_steps", m.thrust_at_limit_steps as f64);
    put("torque_at_limit_steps", m.torque_at_limit_steps as f64);
    put("thrust_shortfall_steps", m.thrust_shortfall_steps as f64);
    put("thrust_shortfall_max_n", m.thrust_shortfall_max_n);
    put("torque_shortfall_steps", m.torque_shortfall_steps as f64);
    put("torque_shortfall_max_nm", m.torque_shortfall_max_nm);
    put(
        "wind_max_mps",
        log.rows
            .iter()
            .map(|r| r.wind[0].hypot(r.wind[1]))
            .fold(0.0, f64::max),
    );
    put("flight_time_s", m.flight_time_s);
    put("landed", f64::from(u8::from(m.landed)));
    put("landing_error_m", m.landing_error_m);
    put("mpc_failures", m.mpc_failures as f64);
    put("max_tilt_deg", m.max_tilt_deg);
    Ok(Outcome {
        state: last,
        figures: f,
        completed: m.passes_done,
        failure: (!m.landed).then(|| "the quadrotor did not land".to_owned()),
    })
}
