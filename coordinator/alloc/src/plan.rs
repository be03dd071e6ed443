//! The allocation result handed to the coordinator.

use serde::{Deserialize, Serialize};

use crate::model::Direction;

/// One pass in a vehicle's route, with its planned times (seconds from the plan's start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    pub task_id: String,
    pub direction: Direction,
    /// Arrival at the pass's start and start of the work.
    pub start_s: f64,
    /// End of the work on the pass.
    pub end_s: f64,
}

/// The ordered passes of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    pub vehicle_id: String,
    pub legs: Vec<Leg>,
    /// When the vehicle is done (back at its start if the plan returns vehicles home).
    pub finish_s: f64,
    /// Distance driven or flown in metres (time × speed: work plus travel).
    pub distance_m: f64,
    /// Energy the route takes, J, when planned with an energy model.
    #[serde(default)]
    pub energy_j: Option<f64>,
    /// The vehicle's energy before the route, J, when planned with an energy model.
    #[serde(default)]
    pub remaining_energy_j: Option<f64>,
}

/// Why a task is not in any route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnassignedReason {
    /// No vehicle has the capability and kind the task requires.
    NoCapableVehicle,
    /// Every capable vehicle would exceed its endurance doing this task alone (or cannot reach
    /// it: the cost model gives an infinite travel time).
    BeyondEveryEndurance,
    /// Each capable vehicle could do it alone, but not together with the rest of the plan.
    FleetCapacityExhausted,
}

/// A task left out of the plan, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnassignedTask {
    pub task_id: String,
    pub reason: UnassignedReason,
}

/// An allocation: one route per vehicle (input order, possibly empty), the tasks left out with
/// their reasons, and the figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub routes: Vec<Route>,
    pub unassigned: Vec<UnassignedTask>,
    /// Latest vehicle finish time in seconds.
    pub makespan_s: f64,
    /// Sum of the vehicles' finish times in seconds.
    pub total_time_s: f64,
    /// Sum of the route distances in metres (the secondary objective).
    pub total_distance_m: f64,
    /// Lower bound on the optimal makespan of the assigned tasks, when computed.
    pub lower_bound_s: Option<f64>,
    /// `(makespan − bound) / bound`, when the bound is computed and positive.
    pub gap: Option<f64>,
    /// Travel-time evaluations spent by the search (a measure of effort; deterministic).
    pub evaluations: u64,
}

impl Plan {
    /// The route of a vehicle by id.
    pub fn route(&self, vehicle_id: &str) -> Option<&Route> {
        self.routes.iter().find(|r| r.vehicle_id == vehicle_id)
    }
    /// The vehicle a task is assigned to, and its position in that route.
    pub fn assignment(&self, task_id: &str) -> Option<(&str, usize)> {
        self.routes.iter().find_map(|r| {
            r.legs
                .iter()
                .position(|l| l.task_id == task_id)
                .map(|i| (r.vehicle_id.as_str(), i))
        })
    }
    /// Number of assigned tasks.
    pub fn assigned_count(&self) -> usize {
        self.routes.iter().map(|r| r.legs.len()).sum()
    }
}
