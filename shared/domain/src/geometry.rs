//! The workspace's plane-geometry vocabulary: a point is a [`Point2`] (`[east, north]` or
//! `[x, y]` in metres), and distances are computed one way, with [`f64::hypot`] of the
//! difference. Polygon and polyline helpers (area, containment, hull, arc length) are in
//! [`crate::polygon`].

/// A point (or a vector) of the plane, `[x, y]`.
pub type Point2 = [f64; 2];

/// `a − b`.
pub fn sub(a: Point2, b: Point2) -> Point2 {
    [a[0] - b[0], a[1] - b[1]]
}

/// Euclidean length of a vector.
pub fn norm(v: Point2) -> f64 {
    v[0].hypot(v[1])
}

/// Euclidean distance between two points: `norm(b − a)` (symmetric, bit for bit).
pub fn dist(a: Point2, b: Point2) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}

/// Distance from `p` to the segment `ab` (to `a` when the segment has no length).
pub fn seg_dist(p: Point2, a: Point2, b: Point2) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        assert_eq!(dist([0.0, 0.0], [3.0, 4.0]), 5.0);
        let (a, b) = ([0.1, -7.3], [12.7, 0.3]);
        assert_eq!(dist(a, b).to_bits(), dist(b, a).to_bits());
        assert_eq!(dist(a, b).to_bits(), norm(sub(b, a)).to_bits());
        assert_eq!(seg_dist([5.0, 2.0], [0.0, 0.0], [10.0, 0.0]), 2.0);
        assert_eq!(seg_dist([-3.0, 4.0], [0.0, 0.0], [10.0, 0.0]), 5.0);
        assert_eq!(seg_dist([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]), 5.0);
    }
}
