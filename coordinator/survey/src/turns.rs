//! The path a fixed-wing flown by waypoint guidance can follow: turns between transects, an
//! altitude profile no steeper than it can climb, and the grid bearing that keeps its
//! transects level on a slope.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use dubins_paths::SegmentType;
use dubins_paths::f64::{DubinsPath, PosRot};

use crate::grid::PointKind;
use crate::plan::SurveyWaypoint;

/// Replaces each turn between transects (turnaround leg end → next turnaround leg start) by the
/// shortest Dubins path of radius `turn_radius_m` between the two poses (position and transect
/// heading), written as waypoints a waypoint guidance can fly: the vertices of the polygon
/// *circumscribed* about each arc, at most `max_step_rad` of heading change apart. A guidance
/// that turns at radius `turn_radius_m` starting `R tan(Δψ/2)` before each vertex (the
/// tangent-arc acceptance of eqs. 1–7) then flies the arc itself: each side of the polygon is
/// tangent to the arc at its middle. Straight parts of the path need no waypoint. The altitude
/// ramps linearly with the distance along the path from the turn's start to its end, as the
/// guidance's ramp of eqs. 6–7 does along a leg.
///
/// Transects closer than the turn diameter get the loop (RLR / LRL, or a wide LSL / RSR) that
/// an aircraft must fly there; a plain waypoint at the next transect's start would lie inside
/// its turning circle and it would circle it. (The exported mission files keep the plain grid:
/// an autopilot plans its own turns.) Returns `[east, north, up]`.
pub fn with_dubins_turns(
    plan: &[SurveyWaypoint],
    turn_radius_m: f64,
    max_step_rad: f64,
) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(plan.len() + 16);
    let usable = turn_radius_m.is_finite() && turn_radius_m > 0.0;
    let step = if max_step_rad.is_finite() && max_step_rad > 0.05 {
        max_step_rad.min(FRAC_PI_2)
    } else {
        FRAC_PI_4 / 2.0
    };
    for (k, w) in plan.iter().enumerate() {
        if usable
            && k >= 2
            && k + 1 < plan.len()
            && w.kind == PointKind::LeadIn
            && plan[k - 1].kind == PointKind::LeadOut
        {
            let (a, p, c) = (&plan[k - 2], &plan[k - 1], &plan[k + 1]);
            // math angles (anticlockwise from east), as the Dubins crate takes them
            let from =
                PosRot::from_floats(p.east, p.north, (p.north - a.north).atan2(p.east - a.east));
            let to =
                PosRot::from_floats(w.east, w.north, (c.north - w.north).atan2(c.east - w.east));
            if let Ok(path) = DubinsPath::shortest_from(from, to, turn_radius_m) {
                let total = path.length();
                let mut s0 = 0.0;
                for (i, seg) in path.path_type.to_segment_types().iter().enumerate() {
                    let len = path.segment_length(i);
                    if *seg != SegmentType::S && len > 1e-6 {
                        let arc = len / turn_radius_m;
                        let n = (arc / step).ceil().max(1.0) as usize;
                        let delta = arc / n as f64;
                        let reach = turn_radius_m * (delta / 2.0).tan();
                        for j in 0..n {
                            // the vertex: on the tangent at the tick j·δ, where it meets the
                            // tangent at the next tick
                            let q = path.sample(s0 + j as f64 * delta * turn_radius_m);
                            let mid = s0 + (j as f64 + 0.5) * delta * turn_radius_m;
                            let f = (mid / total).clamp(0.0, 1.0);
                            out.push([
                                q.x() + reach * q.rot().cos(),
                                q.y() + reach * q.rot().sin(),
                                p.alt_amsl_m + f * (w.alt_amsl_m - p.alt_amsl_m),
                            ]);
                        }
                    }
                    s0 += len;
                }
            }
        }
        out.push([w.east, w.north, w.alt_amsl_m]);
    }
    out
}

/// Raises the altitudes of `path` (`[east, north, up]`) where needed so that no leg climbs or
/// descends more steeply than `gradient` (rise over horizontal distance): the smallest profile
/// above the planned one with that slope limit (its upper envelope under cones of slope
/// `gradient`, in a forward and a backward pass). Altitudes are never lowered, so the height
/// above ground is never less than planned; where it is raised the images are a little
/// coarser. Returns the largest raise, m. A gradient that is not positive and finite leaves
/// the path as it is.
pub fn limit_climb(path: &mut [[f64; 3]], gradient: f64) -> f64 {
    if !(gradient.is_finite() && gradient > 0.0) || path.len() < 2 {
        return 0.0;
    }
    let planned: Vec<f64> = path.iter().map(|p| p[2]).collect();
    let run = |a: &[f64; 3], b: &[f64; 3]| (b[0] - a[0]).hypot(b[1] - a[1]);
    for k in 1..path.len() {
        let floor = path[k - 1][2] - gradient * run(&path[k - 1], &path[k]);
        path[k][2] = path[k][2].max(floor);
    }
    for k in (0..path.len() - 1).rev() {
        let floor = path[k + 1][2] - gradient * run(&path[k], &path[k + 1]);
        path[k][2] = path[k][2].max(floor);
    }
    path.iter()
        .zip(&planned)
        .map(|(p, h)| p[2] - h)
        .fold(0.0, f64::max)
}

/// The bearing (degrees clockwise from north, in [0, 180)) of the terrain's contour lines over
/// the boundary's bounding box: transects flown along it keep the aircraft near one altitude,
/// and the climbing happens in the short cross-overs. `None` on flat ground.
pub fn contour_bearing_deg(
    boundary: &[[f64; 2]],
    terrain: &dyn Fn(f64, f64) -> f64,
) -> Option<f64> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !(lo[0].is_finite() && hi[0] > lo[0] && hi[1] > lo[1]) {
        return None;
    }
    // mean gradient by central differences on a 10 × 10 lattice
    let (mut ge, mut gn) = (0.0, 0.0);
    let h = 1.0;
    for i in 0..10 {
        for j in 0..10 {
            let e = lo[0] + (hi[0] - lo[0]) * (i as f64 + 0.5) / 10.0;
            let n = lo[1] + (hi[1] - lo[1]) * (j as f64 + 0.5) / 10.0;
            ge += (terrain(e + h, n) - terrain(e - h, n)) / (2.0 * h);
            gn += (terrain(e, n + h) - terrain(e, n - h)) / (2.0 * h);
        }
    }
    if !(ge.is_finite() && gn.is_finite()) || ge.hypot(gn) < 1e-4 * 100.0 {
        return None;
    }
    // contours run perpendicular to the gradient: (gn, -ge) in (east, north)
    let bearing = gn.atan2(-ge).to_degrees();
    Some(bearing.rem_euclid(180.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(east: f64, north: f64, kind: PointKind) -> SurveyWaypoint {
        SurveyWaypoint {
            east,
            north,
            terrain_m: 0.0,
            alt_amsl_m: 100.0,
            agl_m: 100.0,
            kind,
            transect: 0,
        }
    }

    fn heading(a: [f64; 3], b: [f64; 3]) -> f64 {
        (b[1] - a[1]).atan2(b[0] - a[0])
    }

    fn wrap(a: f64) -> f64 {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    }

    /// Every vertex's tangent arc of radius `r` (starting `r tan(Δψ/2)` before it and ending as
    /// far after it) fits on its two sides without overlapping its neighbours' arcs.
    fn flyable_at(path: &[[f64; 3]], r: f64) -> bool {
        let reach = |k: usize| {
            if k == 0 || k + 1 == path.len() {
                return 0.0;
            }
            let d = wrap(heading(path[k], path[k + 1]) - heading(path[k - 1], path[k])).abs();
            r * (d / 2.0).tan()
        };
        (0..path.len() - 1).all(|k| {
            let side = (path[k + 1][0] - path[k][0]).hypot(path[k + 1][1] - path[k][1]);
            reach(k) + reach(k + 1) <= side + 1e-6
        })
    }

    #[test]
    fn a_turn_between_close_transects_is_a_flyable_loop() {
        // east 200 m, cross 38 m north, west 200 m, climbing 10 m in the turn
        let mut g = [
            wp(0.0, 0.0, PointKind::Entry),
            wp(200.0, 0.0, PointKind::LeadOut),
            wp(200.0, 38.0, PointKind::LeadIn),
            wp(0.0, 38.0, PointKind::Exit),
        ];
        g[2].alt_amsl_m = 110.0;
        g[3].alt_amsl_m = 110.0;
        let r = 50.0;
        let step = 30f64.to_radians();
        let path = with_dubins_turns(&g, r, step);
        // the plan's points are all there, in order, with the turn between the two transects
        assert_eq!(path[0], [0.0, 0.0, 100.0]);
        assert_eq!(path[1], [200.0, 0.0, 100.0]);
        assert_eq!(path[path.len() - 2], [200.0, 38.0, 110.0]);
        assert_eq!(path[path.len() - 1], [0.0, 38.0, 110.0]);
        let turn = &path[2..path.len() - 2];
        // the loop needed: a full reversal over at least 180° of arcs, in steps of ≤ 30°
        assert!(turn.len() >= 6, "{} turn waypoints", turn.len());
        for k in 1..path.len() - 1 {
            let d = wrap(heading(path[k], path[k + 1]) - heading(path[k - 1], path[k])).abs();
            assert!(d <= step + 1e-6, "{}° at {k}", d.to_degrees());
        }
        assert!(flyable_at(&path, r), "{path:?}");
        // it goes beyond the transects' end, as a loop must when they are 38 m apart
        assert!(turn.iter().any(|p| p[0] > 200.0 + r), "{turn:?}");
        // altitude ramps from one end to the other
        assert!(turn.windows(2).all(|w| w[1][2] >= w[0][2]));
        assert!(turn.iter().all(|p| p[2] > 100.0 && p[2] < 110.0));
        // and a radius that is not finite leaves the grid as it is
        assert_eq!(with_dubins_turns(&g, f64::NAN, step).len(), 4);
    }

    #[test]
    fn far_apart_transects_turn_with_two_arcs() {
        // 200 m apart: a half circle each end of a straight cross-over
        let g = [
            wp(0.0, 0.0, PointKind::Entry),
            wp(200.0, 0.0, PointKind::LeadOut),
            wp(200.0, 200.0, PointKind::LeadIn),
            wp(0.0, 200.0, PointKind::Exit),
        ];
        let path = with_dubins_turns(&g, 50.0, 30f64.to_radians());
        // two 90° arcs of three 30° steps each, joined by a straight
        assert_eq!(path.len(), 4 + 6, "{path:?}");
        assert!(flyable_at(&path, 50.0));
    }

    #[test]
    fn the_climb_limit_raises_the_low_side_of_a_steep_step() {
        // a 20 m step over 100 m (20 %) between two level stretches, limited to 5 %
        let mut path = vec![
            [0.0, 0.0, 100.0],
            [100.0, 0.0, 100.0],
            [200.0, 0.0, 120.0],
            [300.0, 0.0, 120.0],
            [600.0, 0.0, 120.0],
        ];
        let planned = path.clone();
        let raised = limit_climb(&mut path, 0.05);
        for (p, q) in path.iter().zip(&planned) {
            assert!(p[2] >= q[2], "lowered: {p:?}");
        }
        for w in path.windows(2) {
            let run = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            assert!((w[1][2] - w[0][2]).abs() <= 0.05 * run + 1e-9, "{w:?}");
        }
        // 120 - 0.05 × 100 at the step's foot, 120 - 0.05 × 200 at the start
        assert!((path[1][2] - 115.0).abs() < 1e-9 && (path[0][2] - 110.0).abs() < 1e-9);
        assert!((raised - 15.0).abs() < 1e-9);
        // a gentle profile is left as it is
        let mut flat = planned.clone();
        assert_eq!(limit_climb(&mut flat, 0.5), 0.0);
        assert_eq!(flat, planned);
    }

    #[test]
    fn contours_are_perpendicular_to_the_slope() {
        let sq = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]];
        // rising towards east: contours run north-south
        let b = contour_bearing_deg(&sq, &|e, _| 0.1 * e).unwrap();
        assert!(b.abs() < 1e-6 || (b - 180.0).abs() < 1e-6, "{b}");
        let b = contour_bearing_deg(&sq, &|_, n| 0.1 * n).unwrap();
        assert!((b - 90.0).abs() < 1e-6, "{b}");
        assert!(contour_bearing_deg(&sq, &|_, _| 5.0).is_none());
    }
}
