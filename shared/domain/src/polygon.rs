//! Plane polygons and polylines in local ENU metres, with validity and containment from the
//! `geo` crate (OGC validity rules) rather than hand-written intersection tests.

use geo::{
    Contains, ConvexHull, Coord, LineString, MultiPoint, Orient, Polygon, Validation,
    orient::Direction,
};

/// Why a polygon was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PolygonError {
    #[error("empty polygon")]
    Empty,
    #[error("needs at least 3 distinct vertices, got {0}")]
    TooFewVertices(usize),
    #[error("vertex {0} is not a finite number")]
    NonFinite(usize),
    #[error("has zero area")]
    ZeroArea,
    #[error("is not simple: {0}")]
    Invalid(String),
}

fn to_geo(ring: &[[f64; 2]]) -> Polygon<f64> {
    let coords: Vec<Coord<f64>> = ring.iter().map(|p| Coord { x: p[0], y: p[1] }).collect();
    Polygon::new(LineString::new(coords), vec![])
}

/// Checks a ring (closed or not) and returns it counter-clockwise, not closed, without repeated
/// consecutive vertices.
pub fn validate_simple_polygon(ring: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, PolygonError> {
    if ring.is_empty() {
        return Err(PolygonError::Empty);
    }
    if let Some(i) = ring
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return Err(PolygonError::NonFinite(i));
    }
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(ring.len());
    for &p in ring {
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    if pts.len() > 1 && pts.first() == pts.last() {
        pts.pop();
    }
    if pts.len() < 3 {
        return Err(PolygonError::TooFewVertices(pts.len()));
    }
    if signed_area(&pts).abs() < 1e-9 {
        return Err(PolygonError::ZeroArea);
    }
    let poly = to_geo(&pts);
    if let Err(e) = poly.check_validation() {
        return Err(PolygonError::Invalid(e.to_string()));
    }
    let ccw = poly.orient(Direction::Default);
    let mut out: Vec<[f64; 2]> = ccw.exterior().coords().map(|c| [c.x, c.y]).collect();
    out.pop();
    Ok(out)
}

/// Shoelace area, positive for counter-clockwise rings.
pub fn signed_area(ring: &[[f64; 2]]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// True when `p` lies strictly inside the ring.
pub fn contains(ring: &[[f64; 2]], p: [f64; 2]) -> bool {
    to_geo(ring).contains(&Coord { x: p[0], y: p[1] })
}

/// The convex hull of `points`, counter-clockwise, not closed (empty for no points).
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mp: MultiPoint<f64> = points.iter().map(|p| geo::Point::new(p[0], p[1])).collect();
    let mut ring: Vec<[f64; 2]> = mp
        .convex_hull()
        .exterior()
        .coords()
        .map(|c| [c.x, c.y])
        .collect();
    if ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    ring
}

pub fn polyline_length(line: &[[f64; 2]]) -> f64 {
    line.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// The point at arc length `s` along a polyline, clamped to its ends.
pub fn point_at(line: &[[f64; 2]], s: f64) -> [f64; 2] {
    let mut left = s.max(0.0);
    for w in line.windows(2) {
        let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        if left <= d && d > 0.0 {
            let t = left / d;
            return [
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ];
        }
        left -= d;
    }
    line.last().copied().unwrap_or_default()
}

/// The point of a polyline nearest to `p`: its arc length along the line and its distance from
/// `p`. `None` for a line with no points.
pub fn project(line: &[[f64; 2]], p: [f64; 2]) -> Option<(f64, f64)> {
    let first = line.first()?;
    let mut best = (0.0, (first[0] - p[0]).hypot(first[1] - p[1]));
    let mut s0 = 0.0;
    for w in line.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let len2 = dx * dx + dy * dy;
        let len = len2.sqrt();
        let t = if len2 > 0.0 {
            (((p[0] - w[0][0]) * dx + (p[1] - w[0][1]) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = [w[0][0] + t * dx, w[0][1] + t * dy];
        let d = (q[0] - p[0]).hypot(q[1] - p[1]);
        if d < best.1 {
            best = (s0 + t * len, d);
        }
        s0 += len;
    }
    Some(best)
}

/// The stretch of a polyline between arc lengths `s0 < s1` (clamped to the line), with its
/// interior vertices kept.
pub fn sub_line(line: &[[f64; 2]], s0: f64, s1: f64) -> Vec<[f64; 2]> {
    let total = polyline_length(line);
    let (s0, s1) = (s0.clamp(0.0, total), s1.clamp(0.0, total));
    if line.len() < 2 || s1 <= s0 {
        return Vec::new();
    }
    let mut out = vec![point_at(line, s0)];
    let mut s = 0.0;
    for w in line.windows(2) {
        s += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        if s > s0 && s < s1 {
            out.push(w[1]);
        }
    }
    out.push(point_at(line, s1));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_stretches_of_a_polyline() {
        let l = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
        let (s, d) = project(&l, [4.0, 1.0]).unwrap();
        assert!((s - 4.0).abs() < 1e-12 && (d - 1.0).abs() < 1e-12);
        let (s, d) = project(&l, [12.0, 5.0]).unwrap();
        assert!((s - 15.0).abs() < 1e-12 && (d - 2.0).abs() < 1e-12);
        assert_eq!(project(&[], [0.0, 0.0]), None);
        assert_eq!(
            sub_line(&l, 5.0, 15.0),
            vec![[5.0, 0.0], [10.0, 0.0], [10.0, 5.0]]
        );
        assert_eq!(sub_line(&l, 2.0, 3.0), vec![[2.0, 0.0], [3.0, 0.0]]);
        assert!(sub_line(&l, 3.0, 3.0).is_empty());
        assert_eq!(sub_line(&l, -5.0, 99.0), l.to_vec());
    }

    #[test]
    fn refuses_bad_rings_and_orients_good_ones() {
        assert_eq!(validate_simple_polygon(&[]), Err(PolygonError::Empty));
        assert_eq!(
            validate_simple_polygon(&[[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]),
            Err(PolygonError::TooFewVertices(2))
        );
        assert_eq!(
            validate_simple_polygon(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]),
            Err(PolygonError::ZeroArea)
        );
        assert_eq!(
            validate_simple_polygon(&[[0.0, 0.0], [f64::NAN, 0.0], [2.0, 1.0]]),
            Err(PolygonError::NonFinite(1))
        );
        // (A symmetric bow-tie has zero signed area and is refused as such; this one is lopsided.)
        let bowtie = [[0.0, 0.0], [3.0, 3.0], [3.0, 0.0], [0.0, 1.0]];
        assert!(matches!(
            validate_simple_polygon(&bowtie),
            Err(PolygonError::Invalid(_))
        ));
        let cw = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        let ok = validate_simple_polygon(&cw).unwrap();
        assert_eq!(ok.len(), 4);
        assert!(signed_area(&ok) > 0.0);
        assert!(contains(&ok, [0.5, 0.5]) && !contains(&ok, [1.5, 0.5]));
    }

    #[test]
    fn point_at_walks_the_polyline() {
        let l = [[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]];
        assert_eq!(polyline_length(&l), 7.0);
        assert_eq!(point_at(&l, 5.0), [3.0, 2.0]);
        assert_eq!(point_at(&l, 99.0), [3.0, 4.0]);
    }
}
