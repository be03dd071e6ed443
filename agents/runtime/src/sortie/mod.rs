//! A sortie: one run of a vehicle's on-board planning and control through a list of tasks,
//! against the simulated plant of its kind, on a thread of its own.
//!
//! The control loops are the phase crates' own closed loops (`vigna_fixedwing::fly_mission_on`,
//! `vigna_ugv::drive::drive_passes_on`, `vigna_quadrotor::Flight`), each driving the plant the
//! sortie hands it: the one the agent's [`crate::vehicles::VehicleSource`] gives (the vehicle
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
use std::sync::Arc;

use vigna_domain::{TaskId, VehicleKind};

use crate::kinds;

pub mod plan;
pub mod tracking;

pub use plan::{ReportSink, SortiePlan, SortieReport};
use tracking::{Outcome, Pace, Tracker};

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
        self.pace.allow_until(t_s);
    }

    /// Whether the sortie's thread has ended.
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }
}

impl Drop for Sortie {
    fn drop(&mut self) {
        self.pace.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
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
    let mut tracker = Tracker::new(sink, plan.tasks.iter().map(|t| t.id.clone()).collect());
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
