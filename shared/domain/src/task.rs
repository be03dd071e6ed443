//! Vehicles and the tasks the coordinator hands out to them.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::ids::TaskId;

/// The three kinds of vehicle in the case study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleKind {
    /// The MH900-class flying wing that flies the survey.
    FixedWing,
    /// The DiSAFA-class four-wheel-steering ground vehicle.
    Ugv4ws,
    /// The Q4T-class quadrotor.
    Quadrotor,
}

impl VehicleKind {
    pub const ALL: [VehicleKind; 3] = [
        VehicleKind::FixedWing,
        VehicleKind::Ugv4ws,
        VehicleKind::Quadrotor,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            VehicleKind::FixedWing => "fixed-wing",
            VehicleKind::Ugv4ws => "ugv4ws",
            VehicleKind::Quadrotor => "quadrotor",
        }
    }

    pub fn is_aerial(self) -> bool {
        !matches!(self, VehicleKind::Ugv4ws)
    }
}

impl fmt::Display for VehicleKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for VehicleKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        VehicleKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown vehicle kind {s:?}: expected fixed-wing, ugv4ws or quadrotor")
            })
    }
}

/// Which way a pass runs along its inter-row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// From the rows' first end to their last.
    Forward,
    Reverse,
}

/// What a pass does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum WorkKind {
    Scouting,
    Spraying,
}

/// Which vehicles may take a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Requirement {
    UgvOnly,
    UavOnly,
    Either,
}

/// A 3-D waypoint of a survey flight: ENU metres, `up` in metres above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    pub east: f64,
    pub north: f64,
    pub up: f64,
}

/// What a task asks a vehicle to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TaskKind {
    /// Fly a survey grid, triggering the camera at `trigger_hz`.
    Survey {
        waypoints: Vec<Waypoint>,
        speed_mps: f64,
        trigger_hz: f64,
    },
    /// Drive or fly one inter-row (between rows `inter_row` and `inter_row + 1` of the map),
    /// optionally only the stretch `[s0, s1]` metres along it.
    Pass {
        inter_row: u32,
        direction: Direction,
        work: WorkKind,
        segment: Option<[f64; 2]>,
    },
}

/// A unit of work with its id and the vehicles allowed to do it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    pub id: TaskId,
    pub kind: TaskKind,
    pub requirement: Requirement,
}
