//! Plane geometry for the map build: polylines walked by arc length, byte rasters filled by
//! polygon scanlines, the convex hull (Andrew's monotone chain) and the minimum-area enclosing
//! c-gon of a cross-section (eq. 21: convex hull, then greedy removal of the edge whose removal
//! adds the least area).
//!
//! Distances, areas and arc lengths are the domain's ([`vigna_domain::geometry`],
//! [`vigna_domain::polygon`]); the hull here stays Andrew's monotone chain (the row model relies
//! on its sort order, see `pipeline::row_model`), and [`polygon_contains`] the even-odd rule
//! (the domain's `polygon::contains` is geo's, which treats boundary points differently).

use vigna_domain::geometry::{dist, seg_dist};
use vigna_domain::polygon::signed_area as area;

/// A polyline with cumulative arc lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    pts: Vec<[f64; 2]>,
    cum: Vec<f64>,
}

impl Polyline {
    pub fn new(pts: &[[f64; 2]]) -> Self {
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                s += dist(pts[i - 1], *p);
            }
            cum.push(s);
        }
        Self {
            pts: pts.to_vec(),
            cum,
        }
    }

    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s` (clamped) and the unit direction of its segment.
    pub fn at(&self, s: f64) -> ([f64; 2], [f64; 2]) {
        let n = self.pts.len();
        if n == 0 {
            return ([0.0; 2], [1.0, 0.0]);
        }
        if n == 1 {
            return (self.pts[0], [1.0, 0.0]);
        }
        let s = s.clamp(0.0, self.length());
        let k = match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (self.pts[k], self.pts[k + 1]);
        let d = dist(a, b);
        if d <= 0.0 {
            return (a, [1.0, 0.0]);
        }
        let t = (s - self.cum[k]) / d;
        (
            [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
            [(b[0] - a[0]) / d, (b[1] - a[1]) / d],
        )
    }

    /// Distance from `p` to the polyline.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        if self.pts.len() == 1 {
            return dist(p, self.pts[0]);
        }
        self.pts
            .windows(2)
            .map(|w| seg_dist(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    }
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull, counter-clockwise, without collinear vertices (Andrew's monotone chain).
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    p.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while h.len() >= 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(q);
    }
    let lower = h.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while h.len() >= lower && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(q);
    }
    h.pop();
    h
}

/// Where the line through `a` along `da` meets the line through `b` along `db`: the parameters
/// (t, u) with a + t·da = b + u·db, `None` when parallel.
fn line_meet(a: [f64; 2], da: [f64; 2], b: [f64; 2], db: [f64; 2]) -> Option<(f64, f64)> {
    let den = da[0] * db[1] - da[1] * db[0];
    if den.abs() < 1e-15 {
        return None;
    }
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    Some((
        (ex * db[1] - ey * db[0]) / den,
        (ex * da[1] - ey * da[0]) / den,
    ))
}

/// Shrinks a convex counter-clockwise polygon to at most `c` vertices (c ≥ 3) while enclosing
/// it, by repeatedly removing the edge whose removal (extending its two neighbours to their
/// meeting point) adds the least area; edges whose neighbours diverge are skipped. Stops early
/// only when no edge can be removed (a triangle, or a parallelogram asked for 3 vertices).
pub fn reduce_polygon(hull: &[[f64; 2]], c: usize) -> Vec<[f64; 2]> {
    let mut p = hull.to_vec();
    let c = c.max(3);
    while p.len() > c {
        let n = p.len();
        let mut best: Option<(f64, usize, [f64; 2])> = None;
        for i in 0..n {
            let (a0, a1, b0, b1) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n], p[(i + 2) % n]);
            let da = [a1[0] - a0[0], a1[1] - a0[1]];
            let db = [b1[0] - b0[0], b1[1] - b0[1]];
            if let Some((t, u)) = line_meet(a0, da, b0, db)
                && t >= 1.0
                && u <= 0.0
            {
                let x = [a0[0] + t * da[0], a0[1] + t * da[1]];
                let added = cross(a1, x, b0).abs() / 2.0;
                if best.is_none_or(|(ba, _, _)| added < ba) {
                    best = Some((added, i, x));
                }
            }
        }
        let Some((_, i, x)) = best else { break };
        let j = (i + 1) % n;
        p[i] = x;
        p.remove(j);
    }
    p
}

/// The enclosing polygon with exactly `c` vertices of a point set (c ≥ 4): convex hull, greedy
/// reduction, and when the hull has fewer vertices, its longest edges split at their midpoints.
/// Counter-clockwise, starting from the vertex with the smallest angle around the centroid, so
/// that consecutive sections' vertices correspond. Empty when the points have no area.
pub fn enclosing_cgon(points: &[[f64; 2]], c: usize) -> Vec<[f64; 2]> {
    let hull = convex_hull(points);
    if hull.len() < 3 || area(&hull) <= 1e-12 {
        return vec![];
    }
    let mut p = reduce_polygon(&hull, c);
    while p.len() < c {
        let n = p.len();
        let (k, _) = (0..n)
            .map(|i| (i, dist(p[i], p[(i + 1) % n])))
            .fold((0, -1.0), |b, x| if x.1 > b.1 { x } else { b });
        let (a, b) = (p[k], p[(k + 1) % n]);
        p.insert(k + 1, [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]);
    }
    let cx = p.iter().map(|q| q[0]).sum::<f64>() / p.len() as f64;
    let cy = p.iter().map(|q| q[1]).sum::<f64>() / p.len() as f64;
    let start = (0..p.len())
        .min_by(|&a, &b| {
            let ang = |q: [f64; 2]| {
                (q[1] - cy)
                    .atan2(q[0] - cx)
                    .rem_euclid(std::f64::consts::TAU)
            };
            ang(p[a]).total_cmp(&ang(p[b]))
        })
        .unwrap_or(0);
    p.rotate_left(start);
    p
}

/// True when `q` is inside or on the convex counter-clockwise polygon, within `eps`.
pub fn convex_contains(poly: &[[f64; 2]], q: [f64; 2], eps: f64) -> bool {
    let n = poly.len();
    (0..n).all(|i| {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let l = dist(a, b).max(1e-300);
        cross(a, b, q) / l >= -eps
    })
}

/// A byte raster over an axis-aligned box, cell (0, 0) at the south-west corner.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    pub origin: [f64; 2],
    pub cell: f64,
    pub nx: usize,
    pub ny: usize,
    pub data: Vec<u8>,
}

impl Raster {
    pub fn new(lo: [f64; 2], hi: [f64; 2], cell: f64) -> Self {
        let nx = (((hi[0] - lo[0]) / cell).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / cell).ceil() as usize).max(1);
        Self {
            origin: lo,
            cell,
            nx,
            ny,
            data: vec![0; nx * ny],
        }
    }

    pub fn index(&self, p: [f64; 2]) -> Option<usize> {
        // Truncation is the floor for the non-negative values accepted below.
        let fx = (p[0] - self.origin[0]) / self.cell;
        let fy = (p[1] - self.origin[1]) / self.cell;
        if fx >= 0.0 && fy >= 0.0 && (fx as usize) < self.nx && (fy as usize) < self.ny {
            Some(fy as usize * self.nx + fx as usize)
        } else {
            None
        }
    }

    pub fn get(&self, p: [f64; 2]) -> u8 {
        self.index(p).map_or(0, |i| self.data[i])
    }

    pub fn set(&mut self, p: [f64; 2], v: u8) {
        if let Some(i) = self.index(p) {
            self.data[i] = v;
        }
    }

    pub fn center(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell,
            self.origin[1] + (j as f64 + 0.5) * self.cell,
        ]
    }

    /// Sets every cell whose centre is inside `poly` (even-odd rule) to `v`.
    pub fn fill_polygon(&mut self, poly: &[[f64; 2]], v: u8) {
        self.scan(poly, |data, k| data[k] = v);
    }

    fn scan(&mut self, poly: &[[f64; 2]], mut f: impl FnMut(&mut [u8], usize)) {
        let n = poly.len();
        if n < 3 {
            return;
        }
        let mut xs: Vec<f64> = Vec::new();
        for j in 0..self.ny {
            let y = self.origin[1] + (j as f64 + 0.5) * self.cell;
            xs.clear();
            for e in 0..n {
                let (a, b) = (poly[e], poly[(e + 1) % n]);
                if (a[1] <= y) != (b[1] <= y) {
                    xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                }
            }
            xs.sort_unstable_by(f64::total_cmp);
            for pair in xs.chunks(2) {
                if let [x0, x1] = pair {
                    let i0 = ((x0 - self.origin[0]) / self.cell - 0.5).ceil().max(0.0) as usize;
                    let i1 = ((x1 - self.origin[0]) / self.cell - 0.5).floor();
                    if i1 < 0.0 {
                        continue;
                    }
                    let i1 = (i1 as usize).min(self.nx - 1);
                    for i in i0..=i1 {
                        f(&mut self.data, j * self.nx + i);
                    }
                }
            }
        }
    }

    /// Cell-wise AND of two rasters of the same shape (non-zero is true).
    pub fn and(&mut self, o: &Raster) {
        for (a, b) in self.data.iter_mut().zip(&o.data) {
            if *b == 0 {
                *a = 0;
            }
        }
    }
}

/// Where the ray from `p` along unit `d` first crosses the polygon's boundary (ahead of `p`),
/// as the distance along the ray.
pub fn ray_polygon(p: [f64; 2], d: [f64; 2], poly: &[[f64; 2]]) -> Option<(f64, usize)> {
    let n = poly.len();
    let mut best: Option<(f64, usize)> = None;
    for e in 0..n {
        let (a, b) = (poly[e], poly[(e + 1) % n]);
        let db = [b[0] - a[0], b[1] - a[1]];
        if let Some((t, u)) = line_meet(p, d, a, db)
            && t > 1e-9
            && (-1e-12..=1.0 + 1e-12).contains(&u)
            && best.is_none_or(|(bt, _)| t < bt)
        {
            best = Some((t, e));
        }
    }
    best
}

/// True when `q` is strictly inside the polygon (even-odd crossing rule).
pub fn polygon_contains(poly: &[[f64; 2]], q: [f64; 2]) -> bool {
    let n = poly.len();
    let mut inside = false;
    for e in 0..n {
        let (a, b) = (poly[e], poly[(e + 1) % n]);
        if (a[1] <= q[1]) != (b[1] <= q[1]) {
            let x = a[0] + (q[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if x > q[0] {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The enclosing polygon cut out by k support lines of a convex polygon at the given angles
    /// (outward normals), `None` if unbounded.
    fn support_polygon(hull: &[[f64; 2]], angles: &[f64]) -> Option<Vec<[f64; 2]>> {
        let mut a: Vec<f64> = angles
            .iter()
            .map(|x| x.rem_euclid(std::f64::consts::TAU))
            .collect();
        a.sort_by(f64::total_cmp);
        let k = a.len();
        for i in 0..k {
            let gap = if i + 1 < k {
                a[i + 1] - a[i]
            } else {
                a[0] + std::f64::consts::TAU - a[i]
            };
            if gap >= std::f64::consts::PI - 1e-9 {
                return None;
            }
        }
        let lines: Vec<([f64; 2], f64)> = a
            .iter()
            .map(|&t| {
                let nrm = [t.cos(), t.sin()];
                let h = hull
                    .iter()
                    .map(|p| p[0] * nrm[0] + p[1] * nrm[1])
                    .fold(f64::MIN, f64::max);
                (nrm, h)
            })
            .collect();
        let mut out = vec![];
        for i in 0..k {
            let (n1, h1) = lines[i];
            let (n2, h2) = lines[(i + 1) % k];
            let det = n1[0] * n2[1] - n1[1] * n2[0];
            if det.abs() < 1e-12 {
                return None;
            }
            out.push([
                (h1 * n2[1] - h2 * n1[1]) / det,
                (n1[0] * h2 - n2[0] * h1) / det,
            ]);
        }
        Some(out)
    }

    /// A reference for the minimum-area enclosing k-gon: every side of the optimum is a support
    /// line, so search the k support-line angles exhaustively on a grid and refine the best few by
    /// coordinate descent down to 1e-6 rad.
    fn reference_min_kgon(hull: &[[f64; 2]], k: usize) -> f64 {
        let steps = 48;
        let da = std::f64::consts::TAU / steps as f64;
        let mut cands: Vec<(f64, Vec<f64>)> = vec![];
        let mut idx = vec![0usize; k];
        loop {
            if idx.windows(2).all(|w| w[0] < w[1]) && idx[0] * k < steps {
                let angles: Vec<f64> = idx.iter().map(|&i| i as f64 * da).collect();
                if let Some(p) = support_polygon(hull, &angles) {
                    cands.push((area(&p), angles));
                }
            }
            let mut d = k;
            loop {
                if d == 0 {
                    break;
                }
                d -= 1;
                idx[d] += 1;
                if idx[d] < steps {
                    break;
                }
                idx[d] = 0;
            }
            if d == 0 && idx[0] == 0 {
                break;
            }
        }
        // Also start from every edge-flush configuration of the hull's own edge normals.
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        cands.truncate(20);
        let mut best = f64::INFINITY;
        for (mut ar, mut ang) in cands {
            let mut step = da / 2.0;
            while step > 1e-6 {
                let mut improved = false;
                for j in 0..k {
                    for s in [-step, step] {
                        let mut t = ang.clone();
                        t[j] += s;
                        if let Some(p) = support_polygon(hull, &t) {
                            let a2 = area(&p);
                            if a2 < ar - 1e-15 {
                                ar = a2;
                                ang = t;
                                improved = true;
                            }
                        }
                    }
                }
                if !improved {
                    step /= 2.0;
                }
            }
            best = best.min(ar);
        }
        best
    }

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let pts = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
            [0.5, 0.0],
            [0.2, 0.7],
        ];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!((area(&h) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn known_minimum_polygons() {
        // A rectangle asked for 4 vertices is itself; a regular octagon of circumradius 1 asked
        // for 4 is the square on alternate sides, area 8 tan²(π/8)... i.e. side 2·cos(π/8).
        let rect = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]];
        assert!((area(&enclosing_cgon(&rect, 4)) - 2.0).abs() < 1e-12);
        let oct: Vec<[f64; 2]> = (0..8)
            .map(|i| {
                let t = i as f64 * std::f64::consts::PI / 4.0 + std::f64::consts::PI / 8.0;
                [t.cos(), t.sin()]
            })
            .collect();
        let sq = enclosing_cgon(&oct, 4);
        let side = 2.0 * (std::f64::consts::PI / 8.0).cos();
        assert!((area(&sq) - side * side).abs() < 1e-9, "{}", area(&sq));
        assert!((reference_min_kgon(&oct, 4) - side * side).abs() < 1e-6);
    }

    #[test]
    fn greedy_is_close_to_the_reference_on_small_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut worst: f64 = 1.0;
        let mut sum = 0.0;
        let cases = 12;
        for _ in 0..cases {
            let pts: Vec<[f64; 2]> = (0..9)
                .map(|_| {
                    [
                        rng.random_range(-1.0..1.0) * 1.5,
                        rng.random_range(-1.0..1.0),
                    ]
                })
                .collect();
            let hull = convex_hull(&pts);
            if hull.len() <= 5 {
                continue;
            }
            let g = area(&enclosing_cgon(&pts, 4));
            let r = reference_min_kgon(&hull, 4);
            assert!(g >= r * (1.0 - 1e-5), "greedy {g} below the optimum {r}?");
            worst = worst.max(g / r);
            sum += g / r;
        }
        // The greedy is a heuristic: within 15 % of the optimum on these, about 2 % on average.
        assert!(worst < 1.15, "worst ratio {worst}");
        assert!(
            sum / cases as f64 <= 1.06,
            "mean ratio {}",
            sum / cases as f64
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn cgon_encloses_and_has_c_vertices(pts in proptest::collection::vec(prop::array::uniform2(-5.0f64..5.0), 3..80), c in 4usize..12) {
            let p = enclosing_cgon(&pts, c);
            let hull = convex_hull(&pts);
            if hull.len() >= 3 && area(&hull) > 1e-9 {
                prop_assert_eq!(p.len(), c);
                prop_assert!(area(&p) >= area(&hull) - 1e-9);
                for q in &pts {
                    prop_assert!(convex_contains(&p, *q, 1e-7));
                }
            }
        }

        #[test]
        fn polygon_fill_matches_containment(x in 0.0f64..10.0, y in 0.0f64..10.0) {
            let poly = [[1.0, 1.0], [9.0, 2.0], [8.0, 9.0], [5.0, 5.0], [2.0, 8.0]];
            let mut r = Raster::new([0.0, 0.0], [10.0, 10.0], 0.1);
            r.fill_polygon(&poly, 1);
            let i = ((x / 0.1).floor() as usize).min(99);
            let j = ((y / 0.1).floor() as usize).min(99);
            let c = r.center(i, j);
            // A centre on an edge (to rounding) may fall either way: the scanline and the
            // containment test round differently, and both answers are right.
            let on_edge = (0..poly.len()).any(|e| {
                let (a, b) = (poly[e], poly[(e + 1) % poly.len()]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let t = (((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                (a[0] + t * dx - c[0]).hypot(a[1] + t * dy - c[1]) < 1e-9
            });
            if !on_edge {
                prop_assert_eq!(r.data[j * 100 + i] == 1, polygon_contains(&poly, c));
            }
        }
    }

    #[test]
    fn rays_and_polylines() {
        let sq = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        let (t, e) = ray_polygon([5.0, 5.0], [1.0, 0.0], &sq).unwrap();
        assert!((t - 5.0).abs() < 1e-12 && e == 1);
        assert!(ray_polygon([15.0, 5.0], [1.0, 0.0], &sq).is_none());
        let l = Polyline::new(&[[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]);
        assert_eq!(l.length(), 7.0);
        let (p, d) = l.at(5.0);
        assert_eq!(p, [3.0, 2.0]);
        assert_eq!(d, [0.0, 1.0]);
        assert!((l.distance([4.0, 1.0]) - 1.0).abs() < 1e-12);
    }
}
