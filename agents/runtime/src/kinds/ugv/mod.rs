//! The UGV's sortie: its passes driven by the steering law and the wheel QP along the rows and
//! RRT* + DWA in the turns (`vigna_ugv::drive::drive_passes_on`), on the plant the agent's
//! vehicle source gives; the route with its transit legs ([`route`]) and the plots ([`plots`]).

use std::collections::BTreeMap;

use vigna_domain::Enu;
use vigna_domain::task::Direction;
use vigna_ugv::drive::{DriveLog, DrivePhase, DriveStep, DriveWorld, UgvConfig, drive_passes_on};
use vigna_ugv::world::Pose2;

use crate::field::{self, PassProgress};
use crate::plant::PlantState;
use crate::sortie::plan::{SortiePlan, SortieReport, passes_of, plot};
use crate::sortie::tracking::{MOVED_EVERY_S, Outcome, Pace, SortieEnd, Tracker};

pub mod plots;
pub mod route;

pub use route::{UgvRoute, ugv_route, ugv_world};

/// What the drive's hook does at each control step: pace to the agent's clock, inject the
/// implement fault, report passes done, progress and the vehicle every [`MOVED_EVERY_S`].
struct DriveReporter<'a, 't> {
    plan: &'a SortiePlan,
    pace: &'a Pace,
    tracker: &'a mut Tracker<'t>,
    route: &'a UgvRoute,
    tasks: &'a [(u32, Direction)],
    measures: &'a [PassProgress],
    next_report: f64,
    last: PlantState,
    injected: Option<String>,
}

impl DriveReporter<'_, '_> {
    /// The task a driven pass works, if it is not a transit leg.
    fn work(&self, pass: usize) -> Option<usize> {
        self.route.work.get(pass).copied().flatten()
    }

    fn on_step(&mut self, st: &DriveStep) -> bool {
        if !self.pace.wait_until(st.t) {
            return false;
        }
        let at = [st.pose.x, st.pose.y];
        if let DrivePhase::Row { pass } = st.phase
            && let Some(k) = self.work(pass)
            && self.plan.fail_in_inter_rows.contains(&self.tasks[k].0)
            && self.measures[k].at(at) >= 1.0 / 3.0
        {
            self.injected = Some(format!(
                "injected fault: the implement failed a third of the way along inter-row {}",
                self.tasks[k].0
            ));
            return false;
        }
        self.tracker
            .done_up_to(self.route.work_done(st.passes_done));
        if st.t >= self.next_report {
            self.next_report = st.t + MOVED_EVERY_S;
            self.report(st, at);
        }
        true
    }

    fn report(&mut self, st: &DriveStep, at: [f64; 2]) {
        self.last = PlantState {
            position: Enu::new(st.pose.x, st.pose.y, self.plan.start.position.up),
            yaw_rad: st.pose.theta,
            speed_mps: st.speed_mps,
            battery: self.plan.start.battery,
        };
        let in_row = match st.phase {
            DrivePhase::Row { pass } => self.work(pass).map_or(0.0, |k| self.measures[k].at(at)),
            _ => 0.0,
        };
        let overall =
            (self.route.work_done(st.passes_done) as f64 + in_row) / self.tasks.len() as f64;
        let _ = self.tracker.sink.send(SortieReport::Moved {
            state: self.last,
            progress: overall as f32,
        });
        match st.phase {
            DrivePhase::Row { pass } => {
                if let Some(k) = self.work(pass) {
                    self.tracker.progress(k, in_row)
                }
            }
            DrivePhase::Turn { to, .. } => {
                if let Some(k) = self.work(to) {
                    self.tracker.progress(k, 0.0)
                }
            }
            _ => {}
        }
    }
}

/// The UGV's passes: the steering law and wheel QP along the rows, RRT* + DWA in the turns.
pub(crate) fn drive(plan: &SortiePlan, pace: &Pace, tracker: &mut Tracker<'_>) -> SortieEnd {
    let map = &plan.map;
    let s = plan.start;
    let mut cfg = UgvConfig::default();
    let (tasks, measures) = passes_of(map, &plan.tasks)?;
    // transit legs where the vehicle starts mid-row or a pass starts in the other headland
    let here = [s.position.east, s.position.north];
    let route = ugv_route(map, here, s.yaw_rad, &tasks, cfg.headland_extension)
        .map_err(|e| e.to_string())?;
    let truth = plan.truth();
    let true_world = match truth {
        Some(t) => Some(t.ugv_world().map_err(|e| format!("ground truth: {e}"))?),
        None => None,
    };
    // the simulation's time limit (a stop for a vehicle that gets nowhere) grows with the route
    let along: f64 = route
        .passes
        .iter()
        .map(|p| field::length(&p.centerline))
        .sum();
    cfg.max_sim_time = cfg
        .max_sim_time
        .max(3.0 * along / cfg.row_speed + 300.0 * route.passes.len() as f64);
    let start = Pose2::new(s.position.east, s.position.north, s.yaw_rad);
    let mut plant = plan.vehicles.ugv(plan.context(), &cfg, start)?;
    let judged = DriveWorld {
        planning: &route.world,
        truth: true_world.as_ref(),
    };
    let mut reporter = DriveReporter {
        plan,
        pace,
        tracker,
        route: &route,
        tasks: &tasks,
        measures: &measures,
        next_report: 0.0,
        last: plan.start,
        injected: None,
    };
    let log = drive_passes_on(
        &mut *plant,
        judged,
        &route.passes,
        start,
        &cfg,
        plan.seed,
        &mut |st| reporter.on_step(st),
    )
    .map_err(|e| format!("drive: {e}"))?;
    let lines: Vec<Vec<[f64; 2]>> = route.passes.iter().map(|p| p.centerline.clone()).collect();
    plot(
        plan,
        "UGV passes: steering law + wheel QP, RRT* + DWA turns (Figs. 18–19)",
        &plots::drive_panels(&log, &lines, &field::row_obstacles(map)),
    );
    let done = route.work_done(log.passes_done);
    let mut figures = drive_figures(&log, truth.is_some());
    figures.insert("passes_done".into(), done as f64);
    figures.insert("passes_total".into(), tasks.len() as f64);
    figures.insert(
        "work_m".into(),
        measures.iter().take(done).map(|m| m.work_m()).sum(),
    );
    figures.insert("transit_legs".into(), route.transit_legs() as f64);
    Ok(Outcome {
        state: reporter.last,
        figures,
        completed: done,
        failure: reporter.injected.or_else(|| log.failure.clone()),
    })
}

/// The drive's closed-loop figures for the report.
fn drive_figures(log: &DriveLog, truth_available: bool) -> BTreeMap<String, f64> {
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: f64| {
        f.insert(k.to_owned(), v);
    };
    put("distance_m", log.distance_m);
    put("cte_max_m", log.cte_max_m);
    put("cte_rms_m", log.cte_rms_m);
    put("truth_available", f64::from(u8::from(truth_available)));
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
    f
}
