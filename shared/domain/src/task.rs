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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum WorkKind {
    Scouting,
    /// With a heavy implement (the sprayer): a UGV's work.
    Spraying,
}

impl WorkKind {
    pub const ALL: [WorkKind; 2] = [WorkKind::Scouting, WorkKind::Spraying];

    /// The name the fleet file uses.
    pub fn as_str(self) -> &'static str {
        match self {
            WorkKind::Scouting => "scouting",
            WorkKind::Spraying => "spraying",
        }
    }
}

impl fmt::Display for WorkKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for WorkKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        WorkKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| format!("unknown work kind {s:?}: expected scouting or spraying"))
    }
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

/// The stretch `[s0, s1]` (metres along the inter-row's forward line, of length `length_m`)
/// that a pass covers: its segment, or the whole inter-row.
pub fn pass_stretch(segment: Option<[f64; 2]>, length_m: f64) -> [f64; 2] {
    let [s0, s1] = segment.unwrap_or([0.0, length_m]);
    let (s0, s1) = (s0.clamp(0.0, length_m), s1.clamp(0.0, length_m));
    [s0.min(s1), s1.max(s0)]
}

/// What is left of a pass's stretch once a fraction `progress` of it has been worked in
/// `direction`: the tail towards the end the pass drives to. A vehicle reports progress as it
/// goes, so the remainder starts where its last report left off (the work between that report
/// and the loss is done again, never skipped).
pub fn remaining_stretch(
    direction: Direction,
    segment: Option<[f64; 2]>,
    length_m: f64,
    progress: f64,
) -> [f64; 2] {
    let [s0, s1] = pass_stretch(segment, length_m);
    let f = if progress.is_finite() {
        progress.clamp(0.0, 1.0)
    } else {
        0.0
    };
    match direction {
        Direction::Forward => [s0 + f * (s1 - s0), s1],
        Direction::Reverse => [s0, s1 - f * (s1 - s0)],
    }
}

/// The fraction of a pass's stretch worked when the vehicle is at arc length `s` along the
/// inter-row's forward line (0 before the stretch, 1 past it), driving in `direction`.
pub fn stretch_progress(
    direction: Direction,
    segment: Option<[f64; 2]>,
    length_m: f64,
    s: f64,
) -> f64 {
    let [s0, s1] = pass_stretch(segment, length_m);
    let worked = match direction {
        Direction::Forward => s - s0,
        Direction::Reverse => s1 - s,
    };
    if s1 - s0 <= 1e-9 {
        return if worked >= 0.0 { 1.0 } else { 0.0 };
    }
    (worked / (s1 - s0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_remainder_of_a_pass_starts_at_its_last_progress() {
        // a whole 100 m inter-row, 30 % done
        assert_eq!(
            remaining_stretch(Direction::Forward, None, 100.0, 0.3),
            [30.0, 100.0]
        );
        assert_eq!(
            remaining_stretch(Direction::Reverse, None, 100.0, 0.3),
            [0.0, 70.0]
        );
        // a remainder cut again: half of [30, 100] driven forward
        assert_eq!(
            remaining_stretch(Direction::Forward, Some([30.0, 100.0]), 100.0, 0.5),
            [65.0, 100.0]
        );
        // nonsense progress leaves the stretch whole; a segment beyond the line is clamped
        assert_eq!(
            remaining_stretch(Direction::Forward, Some([-5.0, 120.0]), 100.0, f64::NAN),
            [0.0, 100.0]
        );
        assert_eq!(
            remaining_stretch(Direction::Reverse, None, 100.0, 2.0),
            [0.0, 0.0]
        );
    }

    #[test]
    fn progress_counts_only_the_stretch_to_work() {
        let seg = Some([40.0, 100.0]);
        assert_eq!(stretch_progress(Direction::Forward, seg, 100.0, 10.0), 0.0);
        assert!((stretch_progress(Direction::Forward, seg, 100.0, 70.0) - 0.5).abs() < 1e-12);
        assert_eq!(stretch_progress(Direction::Forward, seg, 100.0, 100.0), 1.0);
        // reverse: worked from 100 down to 40
        assert!((stretch_progress(Direction::Reverse, seg, 100.0, 85.0) - 0.25).abs() < 1e-12);
        assert_eq!(stretch_progress(Direction::Reverse, seg, 100.0, 20.0), 1.0);
        // the whole line, and an empty stretch
        assert!((stretch_progress(Direction::Reverse, None, 100.0, 25.0) - 0.75).abs() < 1e-12);
        let empty = Some([100.0, 100.0]);
        assert_eq!(
            stretch_progress(Direction::Forward, empty, 100.0, 99.0),
            0.0
        );
        assert_eq!(
            stretch_progress(Direction::Forward, empty, 100.0, 100.0),
            1.0
        );
    }
}
