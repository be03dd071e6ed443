//! The drive's log: the report's metrics and the decimated track and commands.

use serde::{Deserialize, Serialize};

use super::DrivePhase;
use super::autopilot::TurnInfo;
use crate::plant::ActuatorCommand;
use crate::world::Pose2;

/// A decimated track sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveTrackSample {
    /// Simulation time (s).
    pub t: f64,
    /// True CoG pose.
    pub pose: Pose2,
    /// Phase.
    pub phase: DrivePhase,
}

/// A decimated command sample: commanded vs actuated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandSample {
    /// Simulation time (s).
    pub t: f64,
    /// Commanded front / rear axle angles (rad).
    pub delta_cmd: [f64; 2],
    /// Actuated front / rear axle angles (rad).
    pub delta_act: [f64; 2],
    /// Commanded wheel speeds (rad/s).
    pub omega_cmd: [f64; 4],
    /// Actuated wheel speeds (rad/s).
    pub omega_act: [f64; 4],
}

/// The drive's log and the report metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveLog {
    /// Passes driven end to end.
    pub passes_done: usize,
    /// Distance driven (m).
    pub distance_m: f64,
    /// Largest cross-track error inside the rows (m).
    pub cte_max_m: f64,
    /// RMS cross-track error inside the rows (m).
    pub cte_rms_m: f64,
    /// Collision onsets of the true body footprint with the true world's obstacles (the rows as
    /// they stand, the fence), or the planning world's when no truth was given.
    pub collisions_truth: usize,
    /// Collision onsets of the true body footprint with the planning world's obstacles (the
    /// rows as the map has them).
    pub collisions_map: usize,
    /// Turning-area exit events during turns: the true body footprint leaving the headland
    /// area the turn was planned in (the map's areas: where the vehicle may turn).
    pub turning_area_exits: usize,
    /// Largest residual of the no-slip constraints (eq. 33) of the commanded wheel speeds at the
    /// true wheel angles at the moment they are commanded: how well the wheel QP held its
    /// slip tolerance (not a measured slip).
    pub wheel_qp_residual_max: f64,
    /// The same residual at the wheel angles reached at the end of each control period (the
    /// steering moves within a period while the wheel speeds are held): a discretisation figure.
    pub slip_end_of_step_max: f64,
    /// Control steps whose steering demand (the steering law's, before it is clipped) was
    /// beyond the vehicle's steering: a curvature beyond its largest, or an axle angle beyond
    /// the steering angle limit.
    pub steer_angle_limited_steps: usize,
    /// Control steps whose steering demand changed faster than the steering rate limit.
    pub steer_rate_limited_steps: usize,
    /// Control steps whose demanded speed needed a wheel beyond its speed limit.
    pub wheel_speed_limited_steps: usize,
    /// Commands sent beyond the steering angle, steering rate or wheel speed limits (one count
    /// for each kind a command breaks): the autopilot holds them, so this checks it does.
    pub limit_violations: usize,
    /// Largest lateral speed of the body the wheels did not make (m/s): the creep down the
    /// cross slopes of the true ground plus the seeded lateral slip.
    pub slip_lateral_max_mps: f64,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Turns planned.
    pub turns: Vec<TurnInfo>,
    /// Decimated track.
    pub track: Vec<DriveTrackSample>,
    /// Decimated commands vs actuation.
    pub commands: Vec<CommandSample>,
    /// Why the drive stopped early, if it did.
    pub failure: Option<String>,
}

impl DriveLog {
    /// A log before the first step: no distance, no events.
    pub(super) fn empty() -> Self {
        Self {
            passes_done: 0,
            distance_m: 0.0,
            cte_max_m: 0.0,
            cte_rms_m: 0.0,
            collisions_truth: 0,
            collisions_map: 0,
            turning_area_exits: 0,
            wheel_qp_residual_max: 0.0,
            slip_end_of_step_max: 0.0,
            steer_angle_limited_steps: 0,
            steer_rate_limited_steps: 0,
            wheel_speed_limited_steps: 0,
            limit_violations: 0,
            slip_lateral_max_mps: 0.0,
            sim_time_s: 0.0,
            turns: Vec::new(),
            track: Vec::new(),
            commands: Vec::new(),
            failure: None,
        }
    }

    /// Keeps one decimated track and command sample at time `t`.
    pub(super) fn record(
        &mut self,
        t: f64,
        pose: Pose2,
        phase: DrivePhase,
        c: &ActuatorCommand,
        delta_act: [f64; 2],
        omega_act: [f64; 4],
    ) {
        self.track.push(DriveTrackSample { t, pose, phase });
        self.commands.push(CommandSample {
            t,
            delta_cmd: [c.delta_f, c.delta_r],
            delta_act,
            omega_cmd: c.wheel_omega,
            omega_act,
        });
    }
}
