//! Closed-loop pass driving: rows tracked with the steering law (eqs. 24–26) and the wheel QP
//! (eqs. 27–33); each headland turn planned with kinematic RRT* (eq. 22) inside the turning
//! area, refined by the DWA (eq. 23) into a reference, and tracked by the same controller.
//!
//! [`UgvAutopilot`] is the step-wise API (measurement in, actuator command out) an agent
//! runtime calls from its own loop; [`drive_passes_on`] runs it against the plant it is handed
//! (the vehicle seam, [`crate::plant::UgvPlant`]) and counts the report's metrics from the
//! plant's ground truth when it has one.
//!
//! The module's files follow its concepts:
//! - [`pass`]: a [`Pass`] (an inter-row centre line and its direction);
//! - [`reference`]: the densified reference segments a tracker follows (rows, RRT* paths,
//!   DWA rollouts) and [`polyline_offset`], the cross-track figure;
//! - [`tracker`]: the path tracker over direction segments (nearest point, feed-forward, speed
//!   profile, segment switching);
//! - [`turn`]: headland turn planning (kinematic RRT*, then the DWA through its path);
//! - [`autopilot`]: the step-wise [`UgvAutopilot`] (phases, steering law, rate limits, wheel QP);
//! - [`log`]: the drive's log and the report's metrics ([`DriveLog`]);
//! - [`closed_loop`]: [`drive_passes_on`] on a plant it is handed ([`drive_passes`]: on a
//!   fresh [`UgvSim`]).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::{SteeringGains, WheelQpError};
use crate::dwa::DwaConfig;
use crate::kinematics::VehicleParams;
use crate::plant::{PlantNoise, UgvPlantError};
use crate::rrt_star::{PlanError, RrtConfig};

pub mod autopilot;
pub mod closed_loop;
pub mod log;
pub mod pass;
pub mod reference;
mod tracker;
mod turn;

pub use autopilot::{AutopilotEvent, AutopilotOutput, LimitedDemand, TurnInfo, UgvAutopilot};
pub use closed_loop::{DriveStep, DriveWorld, drive_passes, drive_passes_on, sim_ugv};
pub use log::{CommandSample, DriveLog, DriveTrackSample};
pub use pass::Pass;
pub use reference::polyline_offset;

#[cfg(doc)]
use crate::plant::UgvSim;

/// Mission settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UgvConfig {
    /// Vehicle.
    pub vehicle: VehicleParams,
    /// Steering-law gains.
    pub gains: SteeringGains,
    /// Slip tolerance ε of the wheel QP.
    pub epsilon: f64,
    /// Control period (s).
    pub dt: f64,
    /// Speed along the rows (m/s).
    pub row_speed: f64,
    /// Speed in the turns (m/s).
    pub turn_speed: f64,
    /// Acceleration and braking limit of the speed profile (m/s²).
    pub accel: f64,
    /// How far beyond each row end a pass starts and ends (m): the body must be clear of the row.
    pub headland_extension: f64,
    /// Kinematic RRT* settings for the turns (the turning area and bounds are set per turn).
    pub rrt: RrtConfig,
    /// Iterations to keep improving after the first turn solution.
    pub rrt_extra_iterations: usize,
    /// Refine each turn with the DWA (else track the RRT* path directly).
    pub use_dwa: bool,
    /// DWA settings (the turning area is set per turn).
    pub dwa: DwaConfig,
    /// Simulated plant noise.
    pub noise: PlantNoise,
    /// Simulation time limit (s).
    pub max_sim_time: f64,
    /// Keep every n-th step in the decimated logs.
    pub log_every: usize,
    /// Largest start offset from the first pass's reference (its start, or a point along it) that
    /// is driven without an approach turn (m).
    pub start_tolerance: f64,
}

impl Default for UgvConfig {
    fn default() -> Self {
        Self {
            vehicle: VehicleParams::default(),
            gains: SteeringGains::default(),
            epsilon: 1e-3,
            dt: 0.05,
            row_speed: 1.0,
            turn_speed: 0.5,
            accel: 0.5,
            headland_extension: 1.2,
            rrt: RrtConfig {
                max_iterations: 40_000,
                goal_tolerance: 0.2,
                heading_tolerance: 0.15,
                ..RrtConfig::default()
            },
            rrt_extra_iterations: 3000,
            use_dwa: true,
            dwa: DwaConfig {
                v_max: 0.5,
                ..DwaConfig::default()
            },
            noise: PlantNoise::default(),
            max_sim_time: 3600.0,
            log_every: 10,
            start_tolerance: 0.5,
        }
    }
}

/// Mission errors.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DriveError {
    /// No passes, or a pass with fewer than two distinct points.
    #[error("bad pass {0}: needs at least two distinct finite points")]
    BadPass(usize),
    /// No passes at all.
    #[error("no passes to drive")]
    NoPasses,
    /// Configuration out of range.
    #[error("bad configuration: {0}")]
    BadConfig(&'static str),
    /// A turn's start and goal are not in one turning area (or there is none).
    #[error("no turning area holds the turn into pass {0}")]
    NoTurningArea(usize),
    /// The planner failed.
    #[error("turn into pass {pass}: {err}")]
    Plan {
        /// Pass the turn leads into.
        pass: usize,
        /// Planner error.
        err: PlanError,
    },
    /// The QP failed.
    #[error("wheel QP: {0}")]
    Qp(#[from] WheelQpError),
    /// The plant refused a command.
    #[error("plant: {0}")]
    UgvPlant(#[from] UgvPlantError),
    /// A non-finite measurement.
    #[error("non-finite measurement")]
    BadMeasurement,
}

/// What the vehicle is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DrivePhase {
    /// Driving pass `pass` along its inter-row.
    Row {
        /// Pass index.
        pass: usize,
    },
    /// Turning (or approaching) into pass `to` inside turning area `area`.
    Turn {
        /// Pass the turn leads into.
        to: usize,
        /// Turning area index (`usize::MAX` until planned).
        area: usize,
    },
    /// All passes done.
    Done,
}

#[cfg(test)]
mod tests;
