//! Tasks (passes along inter-rows) and vehicles, their validation, and the eligibility rule
//! (capability and requirement) that the allocator enforces.

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

use crate::error::AllocError;

/// A planar position in local ENU metres (east, north); the allocation is planar.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub east: f64,
    pub north: f64,
}

impl Point {
    pub const fn new(east: f64, north: f64) -> Self {
        Self { east, north }
    }
    /// Euclidean distance in metres.
    pub fn dist(self, other: Point) -> f64 {
        let (dx, dy) = (self.east - other.east, self.north - other.north);
        (dx * dx + dy * dy).sqrt()
    }
    /// Linear interpolation `self + t (other - self)`.
    pub fn lerp(self, other: Point, t: f64) -> Point {
        Point::new(
            self.east + t * (other.east - self.east),
            self.north + t * (other.north - self.north),
        )
    }
    pub fn is_finite(self) -> bool {
        self.east.is_finite() && self.north.is_finite()
    }
}

/// The kind of in-field work a pass asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WorkKind {
    Scouting,
    Spraying,
}

/// Which vehicle kinds may do a pass. The caller derives it (for example heavy spraying is
/// `UgvOnly`; a stretch steeper than the UGV's slope limit is `UavOnly`, see
/// [`requirement_from_slopes`]). `Nobody` marks a pass that needs a UGV but is too steep for it:
/// it is reported as unassignable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Requirement {
    UgvOnly,
    UavOnly,
    Either,
    Nobody,
}

/// Kinds of in-field vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleKind {
    Ugv,
    Quadrotor,
}

/// The direction in which a pass is driven: `Forward` goes from the task's `entry` to its `exit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Forward,
    Reverse,
}

/// The directions the allocator may choose for a pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassDirection {
    /// Only entry → exit.
    Forward,
    /// Only exit → entry.
    Reverse,
    /// Either; the allocator chooses.
    #[default]
    Either,
}

impl PassDirection {
    pub fn allows(self, d: Direction) -> bool {
        matches!(
            (self, d),
            (PassDirection::Either, _)
                | (PassDirection::Forward, Direction::Forward)
                | (PassDirection::Reverse, Direction::Reverse)
        )
    }
}

/// A pass along one inter-row (or a segment `[s0, s1]` of it, metres along the row from the
/// point the caller calls its start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    pub id: String,
    /// Index of the inter-row (the corridor between two vine rows) the pass runs along.
    pub inter_row: u32,
    /// Optional segment of the inter-row in metres along it; `None` = the whole inter-row.
    #[serde(default)]
    pub segment: Option<[f64; 2]>,
    pub work: WorkKind,
    #[serde(default)]
    pub direction: PassDirection,
    /// Length of the pass in metres (work time = length / vehicle speed).
    pub length_m: f64,
    /// End of the pass where a `Forward` traversal starts.
    pub entry: Point,
    /// End of the pass where a `Forward` traversal ends.
    pub exit: Point,
    pub requirement: Requirement,
}

impl Task {
    /// Where the pass starts and ends when driven in direction `d`.
    pub fn ends(&self, d: Direction) -> (Point, Point) {
        match d {
            Direction::Forward => (self.entry, self.exit),
            Direction::Reverse => (self.exit, self.entry),
        }
    }
}

/// A vehicle available for in-field work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    pub id: String,
    pub kind: VehicleKind,
    /// The work kinds it can do.
    pub capabilities: BTreeSet<WorkKind>,
    /// Speed in m/s used both while working and while travelling.
    pub speed_mps: f64,
    /// Remaining endurance in seconds (battery state); a route must fit in it.
    pub endurance_s: f64,
    /// Current / start position.
    pub start: Point,
    /// The inter-row the vehicle is in when it starts inside one (for example after a
    /// re-allocation mid-pass); `None` = in the open (headland, yard).
    #[serde(default)]
    pub start_inter_row: Option<u32>,
}

/// Can `v` do `t` (capability and requirement; endurance is checked by the allocator)?
pub fn eligible(v: &Vehicle, t: &Task) -> bool {
    let kind_ok = match t.requirement {
        Requirement::Either => true,
        Requirement::UgvOnly => v.kind == VehicleKind::Ugv,
        Requirement::UavOnly => v.kind == VehicleKind::Quadrotor,
        Requirement::Nobody => false,
    };
    kind_ok && v.capabilities.contains(&t.work)
}

/// Derive a pass's requirement from the slope samples along it (same unit as `ugv_slope_limit`,
/// for example radians or rise/run; the sign is ignored) and whether the work itself needs a UGV
/// (heavy spraying). A pass steeper than the limit anywhere is `UavOnly`; one that also needs a UGV
/// is `Nobody` (reported as unassignable by the allocator).
pub fn requirement_from_slopes(
    needs_ugv: bool,
    slopes: &[f64],
    ugv_slope_limit: f64,
) -> Result<Requirement, AllocError> {
    if !ugv_slope_limit.is_finite() || ugv_slope_limit < 0.0 {
        return Err(AllocError::InvalidInput(format!(
            "UGV slope limit must be finite and non-negative, got {ugv_slope_limit}"
        )));
    }
    if let Some(bad) = slopes.iter().find(|s| !s.is_finite()) {
        return Err(AllocError::InvalidInput(format!(
            "non-finite slope sample {bad}"
        )));
    }
    let steep = slopes.iter().any(|s| s.abs() > ugv_slope_limit);
    Ok(match (needs_ugv, steep) {
        (true, true) => Requirement::Nobody,
        (true, false) => Requirement::UgvOnly,
        (false, true) => Requirement::UavOnly,
        (false, false) => Requirement::Either,
    })
}

pub(crate) fn validate_task(t: &Task) -> Result<(), AllocError> {
    let bad = |reason: &str| {
        Err(AllocError::InvalidTask {
            id: t.id.clone(),
            reason: reason.to_string(),
        })
    };
    if t.id.is_empty() {
        return bad("empty id");
    }
    if !t.length_m.is_finite() || t.length_m < 0.0 {
        return bad("length must be finite and non-negative");
    }
    if !t.entry.is_finite() || !t.exit.is_finite() {
        return bad("entry and exit must be finite");
    }
    if let Some([s0, s1]) = t.segment
        && (!s0.is_finite() || !s1.is_finite() || s1 < s0)
    {
        return bad("segment must be finite with s0 <= s1");
    }
    Ok(())
}

pub(crate) fn validate_vehicle(v: &Vehicle) -> Result<(), AllocError> {
    let bad = |reason: &str| {
        Err(AllocError::InvalidVehicle {
            id: v.id.clone(),
            reason: reason.to_string(),
        })
    };
    if v.id.is_empty() {
        return bad("empty id");
    }
    if !v.speed_mps.is_finite() || v.speed_mps <= 0.0 {
        return bad("speed must be finite and positive");
    }
    if v.endurance_s.is_nan() || v.endurance_s < 0.0 {
        return bad("endurance must be non-negative (may be +inf)");
    }
    if !v.start.is_finite() {
        return bad("start must be finite");
    }
    Ok(())
}

/// Validate ids (non-empty, unique) and values of the whole input.
pub(crate) fn validate(tasks: &[Task], vehicles: &[Vehicle]) -> Result<(), AllocError> {
    let mut ids = BTreeSet::new();
    for t in tasks {
        validate_task(t)?;
        if !ids.insert(t.id.as_str()) {
            return Err(AllocError::DuplicateTaskId(t.id.clone()));
        }
    }
    let mut vids = BTreeSet::new();
    for v in vehicles {
        validate_vehicle(v)?;
        if !vids.insert(v.id.as_str()) {
            return Err(AllocError::DuplicateVehicleId(v.id.clone()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ugv() -> Vehicle {
        Vehicle {
            id: "u".into(),
            kind: VehicleKind::Ugv,
            capabilities: [WorkKind::Spraying, WorkKind::Scouting].into(),
            speed_mps: 1.5,
            endurance_s: 8.0 * 3600.0,
            start: Point::default(),
            start_inter_row: None,
        }
    }

    fn task(req: Requirement, work: WorkKind) -> Task {
        Task {
            id: "t".into(),
            inter_row: 0,
            segment: None,
            work,
            direction: PassDirection::Either,
            length_m: 10.0,
            entry: Point::new(0.0, 0.0),
            exit: Point::new(10.0, 0.0),
            requirement: req,
        }
    }

    #[test]
    fn slope_rule() {
        let r = requirement_from_slopes(false, &[0.1, -0.35, 0.2], 0.3).unwrap();
        assert_eq!(r, Requirement::UavOnly);
        let r = requirement_from_slopes(false, &[0.1, -0.25], 0.3).unwrap();
        assert_eq!(r, Requirement::Either);
        let r = requirement_from_slopes(true, &[0.1, 0.25], 0.3).unwrap();
        assert_eq!(r, Requirement::UgvOnly);
        let r = requirement_from_slopes(true, &[0.4], 0.3).unwrap();
        assert_eq!(r, Requirement::Nobody);
        assert!(requirement_from_slopes(false, &[f64::NAN], 0.3).is_err());
        assert!(requirement_from_slopes(false, &[0.1], -1.0).is_err());
    }

    #[test]
    fn eligibility() {
        let mut u = ugv();
        assert!(eligible(
            &u,
            &task(Requirement::UgvOnly, WorkKind::Spraying)
        ));
        assert!(!eligible(
            &u,
            &task(Requirement::UavOnly, WorkKind::Spraying)
        ));
        assert!(!eligible(
            &u,
            &task(Requirement::Nobody, WorkKind::Spraying)
        ));
        u.capabilities = [WorkKind::Scouting].into();
        assert!(!eligible(
            &u,
            &task(Requirement::Either, WorkKind::Spraying)
        ));
        u.kind = VehicleKind::Quadrotor;
        assert!(eligible(
            &u,
            &task(Requirement::UavOnly, WorkKind::Scouting)
        ));
    }

    #[test]
    fn validation_rejects_bad_values() {
        let mut t = task(Requirement::Either, WorkKind::Scouting);
        t.length_m = f64::NAN;
        assert!(validate(&[t], &[]).is_err());
        let t = task(Requirement::Either, WorkKind::Scouting);
        assert!(matches!(
            validate(&[t.clone(), t], &[]),
            Err(AllocError::DuplicateTaskId(_))
        ));
        let mut v = ugv();
        v.speed_mps = 0.0;
        assert!(validate(&[], &[v]).is_err());
        let mut t = task(Requirement::Either, WorkKind::Scouting);
        t.segment = Some([5.0, 1.0]);
        assert!(validate(&[t], &[]).is_err());
    }

    #[test]
    fn serde_round_trip() {
        let t = task(Requirement::UavOnly, WorkKind::Scouting);
        let s = serde_json::to_string(&t).unwrap();
        assert!(s.contains("\"uav_only\""));
        let back: Task = serde_json::from_str(&s).unwrap();
        assert_eq!(back, t);
        let v = ugv();
        let back: Vehicle = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
        assert_eq!(back, v);
    }
}
