//! The snake (boustrophedon) grid over the parcel boundary.
//!
//! The boundary is validated with `geo` (finite vertices, at least 3 distinct, non-zero area,
//! simple ring). For a transect direction (bearing b, degrees clockwise from north) every vertex
//! is projected on the across-track axis; the parcel's width W_b across track gives
//! n = ⌈W_b / s⌉ transects at spacing s, centred on the parcel so that the outer swaths overhang
//! both sides equally. Transect i is responsible for the band of half-width s/2 around its line;
//! its entry and exit are the along-track extent of the parcel clipped to that band (`geo`
//! boolean intersection), so every point of the parcel lies within s/2 across track of a
//! transect that flies over it (a concave gap inside one band is flown over, not skipped).
//! Each transect is extended by the turnaround distance at both ends; those lead-in and lead-out
//! points are outside the boundary. Lines alternate direction (the snake).
//!
//! The grid angle minimises the cost `length + turn_cost · (n − 1)` where length is the whole
//! flown path (transects, turnaround legs and the cross legs). The candidates are the directions
//! of the polygon's edges and of its convex hull (the classic optimum for the number of lines of
//! a convex parcel is parallel to a hull edge) plus a 1° sweep of [0°, 180°); ties go to the
//! earlier candidate (edges first), so the result is deterministic.

use geo::{
    Area, BooleanOps, BoundingRect, ConvexHull, Coord, LineString, Polygon, Rect, Validation,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What is wrong with a parcel boundary.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BoundaryError {
    #[error("boundary is empty")]
    Empty,
    #[error("boundary vertex {index} is not finite ({east}, {north})")]
    NotFinite { index: usize, east: f64, north: f64 },
    #[error("boundary has {distinct} distinct vertices, needs at least 3")]
    TooFewVertices { distinct: usize },
    #[error("boundary has zero area (its vertices are collinear)")]
    ZeroArea,
    #[error(
        "boundary spans {extent_m:.3e} m, more than the {MAX_EXTENT_M:.0e} m allowed for a parcel in local ENU metres"
    )]
    TooLarge { extent_m: f64 },
    #[error("boundary is self-intersecting: {0}")]
    SelfIntersecting(String),
}

/// What stops a grid from being built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GridError {
    #[error(transparent)]
    Boundary(#[from] BoundaryError),
    #[error("grid: {field} must be finite and {rule}, got {value}")]
    Parameter {
        field: &'static str,
        rule: &'static str,
        value: f64,
    },
    #[error("grid: {transects} transects at {spacing_m} m spacing exceed the limit of {limit}")]
    TooManyTransects {
        transects: usize,
        spacing_m: f64,
        limit: usize,
    },
}

/// Largest extent (m) of a boundary in local ENU metres.
pub const MAX_EXTENT_M: f64 = 1e6;

/// Most transects a grid may have (a guard against a spacing far too small for the parcel).
pub const MAX_TRANSECTS: usize = 10_000;

/// Validates a boundary (closed or not) and returns its distinct vertices, open
/// (last ≠ first) and counter-clockwise.
pub fn validate_boundary(points: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, BoundaryError> {
    if points.is_empty() {
        return Err(BoundaryError::Empty);
    }
    for (index, p) in points.iter().enumerate() {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return Err(BoundaryError::NotFinite {
                index,
                east: p[0],
                north: p[1],
            });
        }
    }
    let mut ring: Vec<[f64; 2]> = Vec::with_capacity(points.len());
    for p in points {
        if ring.last() != Some(p) {
            ring.push(*p);
        }
    }
    while ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    let mut distinct = ring.clone();
    distinct.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    distinct.dedup();
    if distinct.len() < 3 {
        return Err(BoundaryError::TooFewVertices {
            distinct: distinct.len(),
        });
    }
    // All vertices on one line: zero area (checked before validity, which would call it a
    // self-intersection).
    let p0 = ring[0];
    let far = ring
        .iter()
        .copied()
        .max_by(|a, b| dist(p0, *a).total_cmp(&dist(p0, *b)))
        .unwrap_or(p0);
    let span = dist(p0, far);
    if span.is_nan() || span > MAX_EXTENT_M {
        return Err(BoundaryError::TooLarge { extent_m: span });
    }
    let collinear = ring.iter().all(|p| {
        let cross = (far[0] - p0[0]) * (p[1] - p0[1]) - (far[1] - p0[1]) * (p[0] - p0[0]);
        cross.abs() <= 1e-12 * span * span
    });
    if collinear {
        return Err(BoundaryError::ZeroArea);
    }
    let poly = to_polygon(&ring);
    let area = poly.signed_area();
    let scale = poly
        .bounding_rect()
        .map(|r| r.width().max(r.height()))
        .unwrap_or(0.0);
    if let Err(e) = poly.check_validation() {
        return Err(BoundaryError::SelfIntersecting(e.to_string()));
    }
    if area.abs() <= 1e-12 * scale * scale || area.abs() == 0.0 {
        return Err(BoundaryError::ZeroArea);
    }
    if area < 0.0 {
        ring.reverse();
    }
    Ok(ring)
}

/// A `geo` polygon from an open ring.
pub fn to_polygon(ring: &[[f64; 2]]) -> Polygon<f64> {
    let coords: Vec<Coord<f64>> = ring.iter().map(|p| Coord { x: p[0], y: p[1] }).collect();
    Polygon::new(LineString::new(coords), vec![])
}

/// What a point of the grid path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointKind {
    /// Start of the turnaround leg before a transect (outside the boundary).
    LeadIn,
    /// Start of the transect over the parcel.
    Entry,
    /// End of the transect over the parcel.
    Exit,
    /// End of the turnaround leg after a transect (outside the boundary).
    LeadOut,
    /// Added by terrain densification.
    Densified,
}

/// One point of the grid path, ENU metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    pub east: f64,
    pub north: f64,
    pub kind: PointKind,
    /// Index of the transect the point belongs to, in flight order.
    pub transect: usize,
}

/// One transect, in flight direction, ENU metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transect {
    pub entry: [f64; 2],
    pub exit: [f64; 2],
}

impl Transect {
    pub fn length(&self) -> f64 {
        dist(self.entry, self.exit)
    }
}

/// Parameters of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridParams {
    /// Distance between transects (m), > 0.
    pub spacing_m: f64,
    /// Length of the turnaround leg beyond each end of a transect (m), ≥ 0.
    pub turnaround_m: f64,
    /// Cost of one turn in metres of path (e.g. π · turn radius), ≥ 0.
    pub turn_cost_m: f64,
    /// A fixed transect bearing (degrees clockwise from north) instead of the search.
    pub angle_deg: Option<f64>,
    /// Start the snake at the corner nearest to this point (ENU), e.g. the take-off point.
    pub start_near: Option<[f64; 2]>,
}

/// The snake grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Transect bearing, degrees clockwise from north, in [0, 180).
    pub angle_deg: f64,
    pub transects: Vec<Transect>,
    /// The flown sequence: lead-in, entry, exit, lead-out for each transect.
    pub path: Vec<GridPoint>,
    /// Horizontal length of the path (m).
    pub length_m: f64,
    /// The cost the angle search minimised (m).
    pub cost_m: f64,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn check(field: &'static str, value: f64, positive: bool) -> Result<f64, GridError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(value)
    } else {
        Err(GridError::Parameter {
            field,
            rule: if positive { "> 0" } else { ">= 0" },
            value,
        })
    }
}

/// Along-track and across-track unit vectors for a bearing (degrees clockwise from north).
fn axes(bearing_deg: f64) -> ([f64; 2], [f64; 2]) {
    let b = bearing_deg.to_radians();
    let d = [b.sin(), b.cos()];
    let n = [-d[1], d[0]];
    (d, n)
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Bearing of a segment folded to [0, 180).
fn edge_bearing(a: [f64; 2], b: [f64; 2]) -> f64 {
    let deg = (b[0] - a[0]).atan2(b[1] - a[1]).to_degrees();
    fold(deg)
}

fn fold(deg: f64) -> f64 {
    let r = deg.rem_euclid(180.0);
    if r >= 180.0 - 1e-9 { 0.0 } else { r }
}

/// The transects (as along-track intervals at across-track offsets) for one bearing, in the
/// rotated frame (u along, v across). Returns (v, u_min, u_max) per line, sorted by v.
fn lines_for(
    ring: &[[f64; 2]],
    bearing: f64,
    spacing: f64,
) -> Result<Vec<(f64, f64, f64)>, GridError> {
    let (d, n) = axes(bearing);
    let rotated: Vec<[f64; 2]> = ring.iter().map(|&p| [dot(p, d), dot(p, n)]).collect();
    let (vmin, vmax) = rotated
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[1]), hi.max(p[1]))
        });
    let (umin, umax) = rotated
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[0]), hi.max(p[0]))
        });
    let width = vmax - vmin;
    let count_f = (width / spacing - 1e-9).ceil().max(1.0);
    if !count_f.is_finite() || count_f > MAX_TRANSECTS as f64 {
        return Err(GridError::TooManyTransects {
            transects: if count_f.is_finite() {
                count_f as usize
            } else {
                usize::MAX
            },
            spacing_m: spacing,
            limit: MAX_TRANSECTS,
        });
    }
    let count = count_f as usize;
    let first = vmin + (width - (count as f64 - 1.0) * spacing) / 2.0;
    let poly = to_polygon(&rotated);
    let margin = 1.0 + (umax - umin);
    let mut lines = Vec::with_capacity(count);
    for i in 0..count {
        let v = first + i as f64 * spacing;
        let lo = (v - spacing / 2.0).max(vmin);
        let hi = (v + spacing / 2.0).min(vmax);
        let band = Rect::new(
            Coord {
                x: umin - margin,
                y: lo,
            },
            Coord {
                x: umax + margin,
                y: hi,
            },
        )
        .to_polygon();
        let part = poly.intersection(&band);
        // A band of zero height (a parcel exactly one line wide) clips to nothing: fall back to
        // the vertices on the line.
        let extent = part
            .bounding_rect()
            .map(|r| (r.min().x, r.max().x))
            .or_else(|| {
                let on: Vec<f64> = rotated
                    .iter()
                    .filter(|p| (p[1] - v).abs() <= 1e-9 * (1.0 + v.abs()))
                    .map(|p| p[0])
                    .collect();
                if on.is_empty() {
                    None
                } else {
                    Some(
                        on.iter()
                            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &u| {
                                (a.min(u), b.max(u))
                            }),
                    )
                }
            });
        if let Some((a, b)) = extent {
            lines.push((v, a, b));
        }
    }
    Ok(lines)
}

/// Builds the snake path for one bearing; the start corner is the one nearest `start_near`
/// (or the first line, flown in the +along direction).
fn snake(ring: &[[f64; 2]], bearing: f64, params: &GridParams) -> Result<Grid, GridError> {
    let (d, n) = axes(bearing);
    let lines = lines_for(ring, bearing, params.spacing_m)?;
    let to_enu = |u: f64, v: f64| [u * d[0] + v * n[0], u * d[1] + v * n[1]];
    let t = params.turnaround_m;
    let build = |reverse_order: bool, first_backward: bool| -> (Vec<GridPoint>, Vec<Transect>) {
        let mut order: Vec<&(f64, f64, f64)> = lines.iter().collect();
        if reverse_order {
            order.reverse();
        }
        let mut path = Vec::with_capacity(order.len() * 4);
        let mut transects = Vec::with_capacity(order.len());
        for (i, &&(v, a, b)) in order.iter().enumerate() {
            let backward = (i % 2 == 1) != first_backward;
            let (s, e, sign) = if backward { (b, a, -1.0) } else { (a, b, 1.0) };
            let pts = [
                (s - sign * t, PointKind::LeadIn),
                (s, PointKind::Entry),
                (e, PointKind::Exit),
                (e + sign * t, PointKind::LeadOut),
            ];
            for (u, kind) in pts {
                let p = to_enu(u, v);
                path.push(GridPoint {
                    east: p[0],
                    north: p[1],
                    kind,
                    transect: i,
                });
            }
            transects.push(Transect {
                entry: to_enu(s, v),
                exit: to_enu(e, v),
            });
        }
        (path, transects)
    };
    let mut best = build(false, false);
    if let Some(home) = params.start_near {
        let mut best_d = f64::INFINITY;
        for (ro, fb) in [(false, false), (false, true), (true, false), (true, true)] {
            let cand = build(ro, fb);
            if let Some(p) = cand.0.first() {
                let dd = dist(home, [p.east, p.north]);
                if dd < best_d - 1e-9 {
                    best_d = dd;
                    best = cand;
                }
            }
        }
    }
    let (path, transects) = best;
    let length_m = path
        .windows(2)
        .map(|w| dist([w[0].east, w[0].north], [w[1].east, w[1].north]))
        .sum::<f64>();
    let turns = transects.len().saturating_sub(1) as f64;
    Ok(Grid {
        angle_deg: bearing,
        transects,
        path,
        length_m,
        cost_m: length_m + params.turn_cost_m * turns,
    })
}

/// The candidate bearings: polygon edges, convex hull edges, then a 1° sweep.
pub fn candidate_angles(ring: &[[f64; 2]]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    let mut push = |a: f64| {
        if !out.iter().any(|&b| (a - b).abs() < 1e-9) {
            out.push(a);
        }
    };
    for i in 0..ring.len() {
        push(edge_bearing(ring[i], ring[(i + 1) % ring.len()]));
    }
    let hull = to_polygon(ring).convex_hull();
    let hc: Vec<[f64; 2]> = hull.exterior().coords().map(|c| [c.x, c.y]).collect();
    for w in hc.windows(2) {
        if w[0] != w[1] {
            push(edge_bearing(w[0], w[1]));
        }
    }
    for deg in 0..180 {
        push(f64::from(deg));
    }
    out
}

/// Plans the snake grid over a boundary (validated here).
pub fn plan_grid(boundary: &[[f64; 2]], params: &GridParams) -> Result<Grid, GridError> {
    let ring = validate_boundary(boundary)?;
    check("spacing (m)", params.spacing_m, true)?;
    check("turnaround (m)", params.turnaround_m, false)?;
    check("turn cost (m)", params.turn_cost_m, false)?;
    if let Some(a) = params.angle_deg {
        check("grid angle (deg)", a.abs(), false)?;
        return snake(&ring, fold(a), params);
    }
    let mut best: Option<Grid> = None;
    for a in candidate_angles(&ring) {
        let g = snake(&ring, a, params)?;
        let better = match &best {
            None => true,
            Some(b) => g.cost_m < b.cost_m - 1e-6,
        };
        if better {
            best = Some(g);
        }
    }
    // candidate_angles always yields the 180 sweep angles.
    best.ok_or(GridError::Parameter {
        field: "grid angle candidates",
        rule: "non-empty",
        value: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use geo::{Contains, Point};
    use proptest::prelude::*;

    fn params(spacing: f64) -> GridParams {
        GridParams {
            spacing_m: spacing,
            turnaround_m: 20.0,
            turn_cost_m: 80.0,
            angle_deg: None,
            start_near: None,
        }
    }

    fn rect(w: f64, h: f64) -> Vec<[f64; 2]> {
        vec![[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]
    }

    /// Every sample point of the parcel is within s/2 across track of a transect that flies
    /// over it.
    fn assert_covers(ring: &[[f64; 2]], g: &Grid, spacing: f64) {
        let poly = to_polygon(ring);
        let r = poly.bounding_rect().expect("bbox");
        let (d, n) = axes(g.angle_deg);
        let steps = 60;
        for i in 0..=steps {
            for j in 0..=steps {
                let p = [
                    r.min().x + r.width() * i as f64 / steps as f64,
                    r.min().y + r.height() * j as f64 / steps as f64,
                ];
                if !poly.contains(&Point::new(p[0], p[1])) {
                    continue;
                }
                let (u, v) = (dot(p, d), dot(p, n));
                let covered = g.transects.iter().any(|t| {
                    let tv = dot(t.entry, n);
                    let (a, b) = (dot(t.entry, d), dot(t.exit, d));
                    let (a, b) = (a.min(b), a.max(b));
                    (v - tv).abs() <= spacing / 2.0 + 1e-6 && u >= a - 1e-6 && u <= b + 1e-6
                });
                assert!(covered, "point {p:?} not covered by {:?}", g.transects);
            }
        }
    }

    #[test]
    fn rectangle_gets_lines_along_its_long_side() {
        let ring = rect(143.0, 78.0);
        let g = plan_grid(&ring, &params(40.0)).expect("grid");
        assert!((g.angle_deg - 90.0).abs() < 1e-9, "angle {}", g.angle_deg);
        assert_eq!(g.transects.len(), 2);
        assert_eq!(g.path.len(), 8);
        // Lines at 19 m and 59 m north, centred on the 78 m width.
        assert!((g.transects[0].entry[1] - 19.0).abs() < 1e-6);
        assert!((g.transects[1].entry[1] - 59.0).abs() < 1e-6);
        // The snake alternates direction and spans the whole parcel.
        assert!((g.transects[0].entry[0] - 0.0).abs() < 1e-6);
        assert!((g.transects[0].exit[0] - 143.0).abs() < 1e-6);
        assert!((g.transects[1].entry[0] - 143.0).abs() < 1e-6);
        assert!((g.transects[1].exit[0] - 0.0).abs() < 1e-6);
        // Path: 2 × (143 + 40) + 40 between lines.
        assert!(
            (g.length_m - (2.0 * 183.0 + 40.0)).abs() < 1e-6,
            "{}",
            g.length_m
        );
        assert_covers(&ring, &g, 40.0);
    }

    #[test]
    fn turnaround_points_are_outside_the_boundary() {
        let ring = vec![
            [0.0, 0.0],
            [120.0, -10.0],
            [150.0, 60.0],
            [60.0, 90.0],
            [-10.0, 50.0],
        ];
        let g = plan_grid(&ring, &params(25.0)).expect("grid");
        let poly = to_polygon(&ring);
        for p in &g.path {
            let inside = poly.contains(&Point::new(p.east, p.north));
            match p.kind {
                PointKind::LeadIn | PointKind::LeadOut => assert!(!inside, "{p:?} inside"),
                _ => {}
            }
        }
        assert_covers(&ring, &g, 25.0);
    }

    #[test]
    fn angle_is_an_edge_direction_for_a_rotated_rectangle() {
        let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
        let ring: Vec<[f64; 2]> = rect(200.0, 50.0)
            .iter()
            .map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1]])
            .collect();
        let g = plan_grid(&ring, &params(20.0)).expect("grid");
        // The long side points 30° north of east: bearing 60°.
        assert!((g.angle_deg - 60.0).abs() < 1e-6, "angle {}", g.angle_deg);
        assert_eq!(g.transects.len(), 3);
        assert_covers(&ring, &g, 20.0);
    }

    #[test]
    fn start_near_picks_the_nearest_corner() {
        let ring = rect(100.0, 60.0);
        let mut p = params(20.0);
        p.start_near = Some([120.0, 70.0]);
        let g = plan_grid(&ring, &p).expect("grid");
        let first = g.path[0];
        assert!(first.east > 100.0 && first.north > 40.0, "{first:?}");
    }

    #[test]
    fn fixed_angle_is_used() {
        let ring = rect(100.0, 60.0);
        let mut p = params(20.0);
        p.angle_deg = Some(180.0);
        let g = plan_grid(&ring, &p).expect("grid");
        assert_eq!(g.angle_deg, 0.0);
        assert_eq!(g.transects.len(), 5);
    }

    #[test]
    fn bad_boundaries_are_named() {
        assert_eq!(validate_boundary(&[]), Err(BoundaryError::Empty));
        assert!(matches!(
            validate_boundary(&[[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]),
            Err(BoundaryError::TooFewVertices { distinct: 2 })
        ));
        assert_eq!(
            validate_boundary(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]),
            Err(BoundaryError::ZeroArea)
        );
        assert!(matches!(
            validate_boundary(&[[0.0, 0.0], [1.0, f64::NAN], [2.0, 2.0]]),
            Err(BoundaryError::NotFinite { index: 1, .. })
        ));
        let bowtie = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
        let e = validate_boundary(&bowtie).expect_err("bowtie");
        assert!(matches!(e, BoundaryError::SelfIntersecting(_)), "{e}");
        assert!(e.to_string().contains("self-intersect"), "{e}");
        // Closed or not, clockwise or not: the same ring comes back.
        let cw = [[0.0, 0.0], [0.0, 5.0], [5.0, 5.0], [5.0, 0.0], [0.0, 0.0]];
        let ring = validate_boundary(&cw).expect("valid");
        assert_eq!(ring.len(), 4);
        assert!(to_polygon(&ring).signed_area() > 0.0);
    }

    #[test]
    fn bad_parameters_are_errors() {
        let ring = rect(10.0, 10.0);
        assert!(plan_grid(&ring, &params(0.0)).is_err());
        assert!(plan_grid(&ring, &params(f64::NAN)).is_err());
        assert!(matches!(
            plan_grid(&ring, &params(1e-6)),
            Err(GridError::TooManyTransects { .. })
        ));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Star-shaped random parcels (possibly concave) are covered whatever the angle.
        #[test]
        fn random_parcels_are_covered(
            radii in proptest::collection::vec(30.0f64..120.0, 5..10),
            spacing in 8.0f64..60.0,
        ) {
            let k = radii.len();
            let ring: Vec<[f64; 2]> = radii.iter().enumerate().map(|(i, r)| {
                let a = std::f64::consts::TAU * i as f64 / k as f64;
                [r * a.cos(), r * a.sin()]
            }).collect();
            let g = plan_grid(&ring, &params(spacing)).expect("grid");
            prop_assert!(!g.transects.is_empty());
            prop_assert_eq!(g.path.len(), 4 * g.transects.len());
            assert_covers(&ring, &g, spacing);
        }
    }
}
