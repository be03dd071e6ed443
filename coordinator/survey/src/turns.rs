//! Turns between transects for a fixed-wing flown by waypoint guidance, and the grid bearing
//! that keeps its transects level on a slope.

use crate::grid::PointKind;
use crate::plan::SurveyWaypoint;

/// Adds a bulb turn between transects closer than the aircraft's turn diameter: one waypoint
/// half way across, two turn radii beyond the turnaround leg's end. The waypoint guidance turns
/// at its bank limit until it points at the next waypoint; without the bulb the next transect's
/// start lies inside that turning circle and the aircraft circles it. (The exported mission
/// files keep the plain grid: an autopilot plans its own turns.) Returns `[east, north, up]`.
pub fn with_bulb_turns(plan: &[SurveyWaypoint], turn_radius_m: f64) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(plan.len() + 8);
    for (k, w) in plan.iter().enumerate() {
        if k >= 2 && w.kind == PointKind::LeadIn && plan[k - 1].kind == PointKind::LeadOut {
            let (a, p) = (&plan[k - 2], &plan[k - 1]);
            let (ox, oy) = (p.east - a.east, p.north - a.north);
            let lo = ox.hypot(oy);
            let cross = (w.east - p.east).hypot(w.north - p.north);
            if lo > 0.0 && cross < 2.0 * turn_radius_m {
                out.push([
                    (p.east + w.east) / 2.0 + 2.0 * turn_radius_m * ox / lo,
                    (p.north + w.north) / 2.0 + 2.0 * turn_radius_m * oy / lo,
                    p.alt_amsl_m.max(w.alt_amsl_m),
                ]);
            }
        }
        out.push([w.east, w.north, w.alt_amsl_m]);
    }
    out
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

    #[test]
    fn a_bulb_only_where_the_transects_are_too_close() {
        // east 200 m, cross 38 m north, west 200 m
        let g = [
            wp(0.0, 0.0, PointKind::Entry),
            wp(200.0, 0.0, PointKind::LeadOut),
            wp(200.0, 38.0, PointKind::LeadIn),
            wp(0.0, 38.0, PointKind::Exit),
        ];
        let b = with_bulb_turns(&g, 40.0);
        assert_eq!(b.len(), 5);
        assert_eq!(b[2], [280.0, 19.0, 100.0]);
        assert_eq!(with_bulb_turns(&g, 15.0).len(), 4);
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
