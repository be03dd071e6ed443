//! Travel-cost models: the [`TravelCost`] trait the allocator asks for the time between two stops,
//! a straight-line model, and a headland model in which ground vehicles move between inter-rows
//! along the headland and pay for the U-turn a minimum turning radius allows.
//!
//! The U-turn between two parallel inter-rows `d` apart for a vehicle of minimum turning radius
//! `R` (a Dubins-like shortest forward path, exit heading out of one row, entry heading into the
//! other):
//! - `d >= 2R`: a Π-turn, two quarter circles joined by a straight: `L = πR + (d − 2R)`;
//! - `d < 2R`: the vehicle cannot turn straight in; an Ω-turn (turn away, a large arc, turn back
//!   in) of length `L = R (π + 4 φ)`, `φ = arccos((R + d/2) / (2R))`.
//!
//! With the paper's 4WS UGV (R ≈ 1.5 / (2 tan 23°) ≈ 1.77 m) and 2.5 m row spacing, the adjacent
//! inter-row costs an Ω-turn of about 9.45 m while skipping one row costs 7.02 m: the model makes
//! the allocator prefer skipping rows, as the paper says the UGV must.

use serde::{Deserialize, Serialize};

use crate::error::AllocError;
use crate::model::{Point, Task, Vehicle, VehicleKind};

/// A place a vehicle travels from or to: a point, and the inter-row it lies in (if any).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub at: Point,
    pub inter_row: Option<u32>,
}

/// Key of a class of vehicles that share every travel time (see [`TravelCost::class_key`]).
pub type CostClass = (VehicleKind, u64);

/// Travel time between stops for a vehicle, provided by the caller (the map knows the headlands
/// and the obstacles). Times are in seconds, finite and non-negative.
pub trait TravelCost {
    /// Time in seconds for `vehicle` to go from `from` to `to` (not counting any work).
    fn travel_time(&self, vehicle: &Vehicle, from: &Stop, to: &Stop) -> f64;

    /// Vehicles with equal keys must get identical travel times from [`Self::travel_time`]: the
    /// allocator caches times per class. The default (kind, speed) is right for both models in
    /// this crate; override it if your times depend on anything else about the vehicle.
    fn class_key(&self, vehicle: &Vehicle) -> CostClass {
        (vehicle.kind, vehicle.speed_mps.to_bits())
    }

    /// A speed `c` such that `travel_time(vehicle, a, b) >= |a − b| / c` for all stops (the model
    /// never beats the straight line at speed `c`), or `None` when unknown. Only the lower bound
    /// uses it, to skip far predecessors; a wrong value makes the bound invalid.
    fn straight_line_speed(&self, _vehicle: &Vehicle) -> Option<f64> {
        None
    }

    /// Check that the model can cost these tasks (for example that their inter-rows exist).
    fn check(&self, _tasks: &[Task]) -> Result<(), AllocError> {
        Ok(())
    }

    /// The inter-rows as corridors, when the model is one in which a vehicle enters and leaves
    /// inter-row `i` (a stop with `inter_row = Some(i)`) only at its two ends and moves along it
    /// at its speed (time = metres along the row / speed). The lower bound then adds the
    /// corridor-cover bound; a model that does not behave so must return `None` (the default).
    fn corridors(&self) -> Option<&[InterRowLine]> {
        None
    }

    /// The model itself when it is exactly [`HeadlandCost`] (its `travel_time` unchanged): the
    /// allocator then locates every stop once and evaluates travel without the trait call.
    fn as_headland(&self) -> Option<&HeadlandCost> {
        None
    }
}

/// Straight-line travel at the vehicle's speed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StraightLine;

impl TravelCost for StraightLine {
    fn travel_time(&self, vehicle: &Vehicle, from: &Stop, to: &Stop) -> f64 {
        from.at.dist(to.at) / vehicle.speed_mps
    }
    fn straight_line_speed(&self, vehicle: &Vehicle) -> Option<f64> {
        Some(vehicle.speed_mps)
    }
}

/// The centre line of one inter-row, from its end `a` to its end `b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InterRowLine {
    pub end_a: Point,
    pub end_b: Point,
}

/// Length in metres of the shortest forward U-turn between parallel lanes `d` metres apart for
/// a vehicle with minimum turning radius `r` (Π-turn when `d >= 2r`, Ω-turn otherwise).
pub fn u_turn_length(r: f64, d: f64) -> f64 {
    let d = d.abs();
    if r <= 0.0 {
        return d;
    }
    if d >= 2.0 * r {
        std::f64::consts::PI * r + (d - 2.0 * r)
    } else {
        let phi = ((r + 0.5 * d) / (2.0 * r)).clamp(-1.0, 1.0).acos();
        r * (std::f64::consts::PI + 4.0 * phi)
    }
}

/// Headland travel model. Ground and aerial vehicles both work inside the inter-rows (the
/// quadrotor flies 1.5 m above the terrain, below the canopy top), so moving from one inter-row to
/// another goes out of a row end, along the headland, and into the other row from the same side;
/// the U-turn costs [`u_turn_length`] with the kind's turning radius (0 for a quadrotor, which
/// turns on the spot). Off-field stops (a depot, a take-off point) connect to row ends in a straight
/// line. Inside one inter-row the vehicle drives along it (a 4WS UGV can also reverse).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadlandCost {
    /// Indexed by `Task::inter_row`.
    pub inter_rows: Vec<InterRowLine>,
    /// Minimum turning radius of the UGVs in metres (the paper's 4WS: 1.77 m).
    pub ugv_turn_radius_m: f64,
    /// Minimum turning radius of the quadrotors in metres (0: turns on the spot).
    pub uav_turn_radius_m: f64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Located {
    row: usize,
    /// Distance along the row from `end_a`, clamped to the row.
    s: f64,
    /// Distance off the row's centre line.
    off: f64,
    /// Unit direction from `end_a` to `end_b` and the row's length.
    ux: f64,
    uy: f64,
    len: f64,
}

impl HeadlandCost {
    /// Parallel inter-rows: row `i` runs from `origin + i·spacing·n` along `dir` for `length_m`,
    /// where `n` is `dir` turned 90° left. Handy for tests and benchmarks.
    pub fn parallel(
        origin: Point,
        heading_rad: f64,
        spacing_m: f64,
        length_m: f64,
        count: usize,
        ugv_turn_radius_m: f64,
    ) -> Self {
        let (s, c) = heading_rad.sin_cos();
        let (dx, dy) = (c, s);
        let (nx, ny) = (-s, c);
        let inter_rows = (0..count)
            .map(|i| {
                let o = i as f64 * spacing_m;
                let a = Point::new(origin.east + o * nx, origin.north + o * ny);
                let b = Point::new(a.east + length_m * dx, a.north + length_m * dy);
                InterRowLine { end_a: a, end_b: b }
            })
            .collect();
        Self {
            inter_rows,
            ugv_turn_radius_m,
            uav_turn_radius_m: 0.0,
        }
    }

    fn radius(&self, kind: VehicleKind) -> f64 {
        match kind {
            VehicleKind::Ugv => self.ugv_turn_radius_m,
            VehicleKind::Quadrotor => self.uav_turn_radius_m,
        }
    }

    pub(crate) fn locate(&self, stop: &Stop) -> Option<Located> {
        let row = stop.inter_row? as usize;
        let line = self.inter_rows.get(row)?;
        let (ux, uy, len) = unit(line);
        let (px, py) = (
            stop.at.east - line.end_a.east,
            stop.at.north - line.end_a.north,
        );
        let along = px * ux + py * uy;
        let off = (px * uy - py * ux).abs();
        let s = along.clamp(0.0, len);
        let beyond = (along - s).abs();
        let off = if beyond > 0.0 {
            (off * off + beyond * beyond).sqrt()
        } else {
            off
        };
        Some(Located {
            row,
            s,
            off,
            ux,
            uy,
            len,
        })
    }

    /// Path length in metres between two stops for a vehicle kind.
    pub fn path_length(&self, kind: VehicleKind, from: &Stop, to: &Stop) -> f64 {
        self.length_located(kind, from, self.locate(from), to, self.locate(to))
    }

    /// [`Self::path_length`] with both stops already located by [`Self::locate`].
    #[inline]
    pub(crate) fn length_located(
        &self,
        kind: VehicleKind,
        from: &Stop,
        fl: Option<Located>,
        to: &Stop,
        tl: Option<Located>,
    ) -> f64 {
        let r = self.radius(kind);
        match (fl, tl) {
            (None, None) => from.at.dist(to.at),
            (Some(p), None) => {
                let line = &self.inter_rows[p.row];
                let len = p.len;
                let via_a = p.s + line.end_a.dist(to.at);
                let via_b = (len - p.s) + line.end_b.dist(to.at);
                p.off + via_a.min(via_b)
            }
            (None, Some(q)) => {
                let line = &self.inter_rows[q.row];
                let len = q.len;
                let via_a = from.at.dist(line.end_a) + q.s;
                let via_b = from.at.dist(line.end_b) + (len - q.s);
                q.off + via_a.min(via_b)
            }
            (Some(p), Some(q)) if p.row == q.row => p.off + (p.s - q.s).abs() + q.off,
            (Some(p), Some(q)) => {
                let li = &self.inter_rows[p.row];
                let lj = &self.inter_rows[q.row];
                let (ux, uy, len_i) = (p.ux, p.uy, p.len);
                let len_j = q.len;
                let side = |ei: Point, ej: Point, out_sign: f64| {
                    let (wx, wy) = (ej.east - ei.east, ej.north - ei.north);
                    let lateral = (wx * uy - wy * ux).abs();
                    let along = (wx * ux + wy * uy) * out_sign;
                    u_turn_length(r, lateral) + along.abs()
                };
                let via_a = p.s + side(li.end_a, lj.end_a, -1.0) + q.s;
                let via_b = (len_i - p.s) + side(li.end_b, lj.end_b, 1.0) + (len_j - q.s);
                p.off + via_a.min(via_b) + q.off
            }
        }
    }
}

fn unit(line: &InterRowLine) -> (f64, f64, f64) {
    let (dx, dy) = (
        line.end_b.east - line.end_a.east,
        line.end_b.north - line.end_a.north,
    );
    let len = (dx * dx + dy * dy).sqrt();
    if len > 0.0 {
        (dx / len, dy / len, len)
    } else {
        (1.0, 0.0, 0.0)
    }
}

impl TravelCost for HeadlandCost {
    fn travel_time(&self, vehicle: &Vehicle, from: &Stop, to: &Stop) -> f64 {
        self.path_length(vehicle.kind, from, to) / vehicle.speed_mps
    }

    fn straight_line_speed(&self, vehicle: &Vehicle) -> Option<f64> {
        Some(vehicle.speed_mps)
    }

    fn corridors(&self) -> Option<&[InterRowLine]> {
        Some(&self.inter_rows)
    }

    fn as_headland(&self) -> Option<&HeadlandCost> {
        Some(self)
    }

    fn check(&self, tasks: &[Task]) -> Result<(), AllocError> {
        if !self.ugv_turn_radius_m.is_finite()
            || self.ugv_turn_radius_m < 0.0
            || !self.uav_turn_radius_m.is_finite()
            || self.uav_turn_radius_m < 0.0
        {
            return Err(AllocError::InvalidInput(
                "turning radii must be finite and non-negative".into(),
            ));
        }
        if self
            .inter_rows
            .iter()
            .any(|l| !l.end_a.is_finite() || !l.end_b.is_finite())
        {
            return Err(AllocError::InvalidInput(
                "inter-row end points must be finite".into(),
            ));
        }
        for t in tasks {
            if t.inter_row as usize >= self.inter_rows.len() {
                return Err(AllocError::InvalidTask {
                    id: t.id.clone(),
                    reason: format!(
                        "inter-row {} is not in the headland model ({} inter-rows)",
                        t.inter_row,
                        self.inter_rows.len()
                    ),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WorkKind;
    use std::f64::consts::PI;

    const R: f64 = 1.77;

    #[test]
    fn u_turn_known_values() {
        // d = 2R: a half circle.
        assert!((u_turn_length(R, 2.0 * R) - PI * R).abs() < 1e-12);
        // d = 0: the Ω-turn back into the same lane is 7πR/3 (φ = π/3).
        assert!((u_turn_length(R, 0.0) - 7.0 * PI * R / 3.0).abs() < 1e-12);
        // Continuous at d = 2R from below.
        assert!((u_turn_length(R, 2.0 * R - 1e-9) - PI * R).abs() < 1e-3);
        // Adjacent inter-row (2.5 m) vs skipping one (5 m) for the 4WS UGV.
        let adj = u_turn_length(R, 2.5);
        let skip = u_turn_length(R, 5.0);
        assert!((adj - 9.4467).abs() < 1e-3, "{adj}");
        assert!((skip - (PI * R + 5.0 - 2.0 * R)).abs() < 1e-12);
        assert!(adj > skip);
        // Zero radius: lateral distance.
        assert_eq!(u_turn_length(0.0, 2.5), 2.5);
    }

    fn veh(kind: VehicleKind) -> Vehicle {
        Vehicle {
            id: "v".into(),
            kind,
            capabilities: [WorkKind::Scouting].into(),
            speed_mps: 2.0,
            endurance_s: f64::INFINITY,
            start: Point::default(),
            start_inter_row: None,
        }
    }

    #[test]
    fn headland_paths() {
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 5, R);
        // Row 0 end B (100, 0) to row 1 end B (100, 2.5): an Ω-turn.
        let p = Stop {
            at: Point::new(100.0, 0.0),
            inter_row: Some(0),
        };
        let q = Stop {
            at: Point::new(100.0, 2.5),
            inter_row: Some(1),
        };
        let l = h.path_length(VehicleKind::Ugv, &p, &q);
        assert!((l - u_turn_length(R, 2.5)).abs() < 1e-9);
        // Quadrotor: on-the-spot turns.
        assert!((h.path_length(VehicleKind::Quadrotor, &p, &q) - 2.5).abs() < 1e-9);
        // Row 0 end B to row 2 end A: through either headland, a full row length at least.
        let q2 = Stop {
            at: Point::new(0.0, 5.0),
            inter_row: Some(2),
        };
        let l2 = h.path_length(VehicleKind::Ugv, &p, &q2);
        assert!((l2 - (100.0 + u_turn_length(R, 5.0))).abs() < 1e-9);
        // Same row: along it.
        let mid = Stop {
            at: Point::new(40.0, 0.0),
            inter_row: Some(0),
        };
        assert!((h.path_length(VehicleKind::Ugv, &p, &mid) - 60.0).abs() < 1e-9);
        // Off-field to a row end and back.
        let depot = Stop {
            at: Point::new(-10.0, 0.0),
            inter_row: None,
        };
        assert!((h.path_length(VehicleKind::Ugv, &depot, &mid) - 50.0).abs() < 1e-9);
        assert!((h.path_length(VehicleKind::Ugv, &mid, &depot) - 50.0).abs() < 1e-9);
        // Time = length / speed.
        let t = h.travel_time(&veh(VehicleKind::Ugv), &p, &q);
        assert!((t - l / 2.0).abs() < 1e-12);
        // Headland path is never shorter than the straight line.
        for (a, b) in [(&p, &q), (&p, &q2), (&depot, &mid), (&mid, &q2)] {
            assert!(h.path_length(VehicleKind::Ugv, a, b) + 1e-9 >= a.at.dist(b.at));
        }
    }

    #[test]
    fn check_rejects_unknown_row() {
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 2, R);
        let t = Task {
            id: "x".into(),
            inter_row: 7,
            segment: None,
            work: WorkKind::Scouting,
            direction: Default::default(),
            length_m: 1.0,
            entry: Point::default(),
            exit: Point::default(),
            requirement: crate::model::Requirement::Either,
        };
        assert!(h.check(&[t]).is_err());
    }
}
