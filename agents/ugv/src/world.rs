//! Planning world: obstacle polygons (row canopy footprints), obstacle segments (virtual row-end
//! obstacles, fence) and turning-area polygons, with collision queries through parry2d and a
//! uniform-grid broad phase.
//!
//! parry2d 0.25 works in `f32` (`parry2d::math::Real`); this module is the only place where the
//! crate's `f64` geometry is converted.

use parry2d::math::{Isometry, Point, Real, Vector};
use parry2d::query::{self, PointQuery};
use parry2d::shape::{Capsule, ConvexPolygon, Cuboid, Polyline, Segment, Shape};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use vigna_domain::geometry::dist;

/// A planar pose in local ENU metres; `theta` is the heading (rad, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
    /// Heading (rad).
    pub theta: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }
    /// The position as an array.
    pub fn xy(&self) -> [f64; 2] {
        [self.x, self.y]
    }
    /// `true` when all three components are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

/// Errors building a world.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WorldError {
    /// A polygon has fewer than three distinct vertices or a non-finite coordinate.
    #[error("obstacle polygon {0} is degenerate or has non-finite coordinates")]
    BadPolygon(usize),
    /// A segment has a non-finite coordinate or zero length.
    #[error("obstacle segment {0} is degenerate or has non-finite coordinates")]
    BadSegment(usize),
    /// A turning-area polygon is degenerate.
    #[error("turning-area polygon {0} is degenerate or has non-finite coordinates")]
    BadTurningArea(usize),
    /// Nothing to bound the world.
    #[error("the world has no geometry")]
    Empty,
}

/// The vehicle footprint used for collision queries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Footprint {
    /// A disc of this radius (m) centred on the pose (geometric benchmark, DWA safety zone).
    Disc(f64),
    /// A rectangle centred on the pose and aligned with its heading: half length and half width (m).
    Rect {
        /// Half of the body length (m), along the heading.
        half_length: f64,
        /// Half of the body width (m).
        half_width: f64,
    },
}

impl Footprint {
    /// The 1.5 × 1.0 m body of the DiSAFA UGV.
    pub fn ugv_body() -> Self {
        Footprint::Rect {
            half_length: 0.75,
            half_width: 0.5,
        }
    }
    /// Radius of the disc that contains the footprint.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Footprint::Disc(r) => r,
            Footprint::Rect {
                half_length,
                half_width,
            } => half_length.hypot(half_width),
        }
    }
    /// The footprint's corners (a rectangle) or eight points on the disc's rim, in world frame.
    pub fn outline(&self, pose: Pose2) -> Vec<[f64; 2]> {
        let (s, c) = pose.theta.sin_cos();
        match *self {
            Footprint::Disc(r) => (0..8)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::FRAC_PI_4;
                    [pose.x + r * a.cos(), pose.y + r * a.sin()]
                })
                .collect(),
            Footprint::Rect {
                half_length: l,
                half_width: w,
            } => [[l, w], [-l, w], [-l, -w], [l, -w]]
                .iter()
                .map(|p| [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]])
                .collect(),
        }
    }
}

enum ObstacleShape {
    Convex(ConvexPolygon),
    Seg(Segment),
    /// A non-convex polygon: its boundary as a closed polyline, plus the vertices for the
    /// point-in-polygon test that catches a footprint lying wholly inside.
    NonConvex(Polyline, Vec<[f64; 2]>),
}

impl ObstacleShape {
    fn shape(&self) -> &dyn Shape {
        match self {
            ObstacleShape::Convex(p) => p,
            ObstacleShape::Seg(s) => s,
            ObstacleShape::NonConvex(p, _) => p,
        }
    }
}

struct Aabb {
    min: [f64; 2],
    max: [f64; 2],
}

struct Grid {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    fn cell_range(&self, min: [f64; 2], max: [f64; 2]) -> Option<(usize, usize, usize, usize)> {
        let fx0 = ((min[0] - self.origin[0]) / self.cell).floor();
        let fy0 = ((min[1] - self.origin[1]) / self.cell).floor();
        let fx1 = ((max[0] - self.origin[0]) / self.cell).floor();
        let fy1 = ((max[1] - self.origin[1]) / self.cell).floor();
        if !(fx0.is_finite() && fy0.is_finite() && fx1.is_finite() && fy1.is_finite()) {
            return None;
        }
        if fx1 < 0.0 || fy1 < 0.0 || fx0 >= self.nx as f64 || fy0 >= self.ny as f64 {
            return None;
        }
        let x0 = fx0.max(0.0) as usize;
        let y0 = fy0.max(0.0) as usize;
        let x1 = (fx1 as usize).min(self.nx - 1);
        let y1 = (fy1 as usize).min(self.ny - 1);
        Some((x0, y0, x1, y1))
    }
}

/// A convex obstacle (polygon or segment) in `f64` for the separating-axis pre-test of
/// [`PlanningWorld::collides`]: its vertices and unit edge normals.
struct ConvexF64 {
    verts: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
}

impl ConvexF64 {
    fn new(verts: &[[f64; 2]]) -> Self {
        let n = verts.len();
        let edges = if n == 2 { 1 } else { n };
        let normals = (0..edges)
            .filter_map(|i| {
                let (a, b) = (verts[i], verts[(i + 1) % n]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l = dx.hypot(dy);
                (l > 1e-12).then(|| [dy / l, -dx / l])
            })
            .collect();
        Self {
            verts: verts.to_vec(),
            normals,
        }
    }

    /// Separating-axis test against the rectangle (centre `c`, unit axes `u`, `v`, half extents
    /// `hl`, `hw`): `Some(false)` when an axis separates them by more than `tol`, `Some(true)`
    /// when they overlap by more than `tol` on every axis, `None` in between (left to parry).
    fn rect_test(
        &self,
        c: [f64; 2],
        u: [f64; 2],
        v: [f64; 2],
        hl: f64,
        hw: f64,
        tol: f64,
    ) -> Option<bool> {
        let mut all_deep = true;
        // `false` when axis `a` separates the shapes by more than `tol`
        let mut overlaps = |a: [f64; 2]| -> bool {
            let cc = c[0] * a[0] + c[1] * a[1];
            let r = hl * (u[0] * a[0] + u[1] * a[1]).abs() + hw * (v[0] * a[0] + v[1] * a[1]).abs();
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for p in &self.verts {
                let d = p[0] * a[0] + p[1] * a[1];
                lo = lo.min(d);
                hi = hi.max(d);
            }
            let gap = (lo - (cc + r)).max((cc - r) - hi);
            if gap > -tol {
                all_deep = false;
            }
            gap <= tol
        };
        if !overlaps(u) || !overlaps(v) || !self.normals.iter().all(|&n| overlaps(n)) {
            return Some(false);
        }
        all_deep.then_some(true)
    }
}

/// Beyond this distance from contact the `f64` pre-test decides alone; closer, parry does (m).
const SAT_TOL: f64 = 2e-3;

/// The planning world: obstacles, turning areas and a broad-phase grid.
pub struct PlanningWorld {
    shapes: Vec<ObstacleShape>,
    convex: Vec<Option<ConvexF64>>,
    grid: Grid,
    turning_areas: Vec<Vec<[f64; 2]>>,
    bounds: Aabb,
}

impl std::fmt::Debug for PlanningWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanningWorld")
            .field("obstacles", &self.shapes.len())
            .field("turning_areas", &self.turning_areas.len())
            .field("bounds_min", &self.bounds.min)
            .field("bounds_max", &self.bounds.max)
            .finish()
    }
}

fn pt(p: [f64; 2]) -> Point<Real> {
    Point::new(p[0] as Real, p[1] as Real)
}

fn iso(pose: Pose2) -> Isometry<Real> {
    Isometry::new(
        Vector::new(pose.x as Real, pose.y as Real),
        pose.theta as Real,
    )
}

fn finite(p: &[f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Twice the signed area of a polygon (positive when counter-clockwise).
fn signed_area2(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let a = poly[i];
            let b = poly[(i + 1) % n];
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

fn is_convex(poly: &[[f64; 2]]) -> bool {
    let n = poly.len();
    let mut sign = 0.0f64;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let c = poly[(i + 2) % n];
        let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
        if cross.abs() < 1e-12 {
            continue;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    true
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (pi, pj) = (poly[i], poly[j]);
        if (pi[1] > p[1]) != (pj[1] > p[1]) {
            let x = pj[0] + (p[1] - pj[1]) * (pi[0] - pj[0]) / (pi[1] - pj[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

fn clean_polygon(poly: &[[f64; 2]]) -> Option<Vec<[f64; 2]>> {
    if !poly.iter().all(finite) {
        return None;
    }
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(poly.len());
    for p in poly {
        if out.last().is_none_or(|q: &[f64; 2]| dist(*q, *p) > 1e-9) {
            out.push(*p);
        }
    }
    while out.len() > 1 {
        let (f, l) = (out[0], out[out.len() - 1]);
        if dist(f, l) <= 1e-9 {
            out.pop();
        } else {
            break;
        }
    }
    if out.len() < 3 || signed_area2(&out).abs() < 1e-12 {
        return None;
    }
    if signed_area2(&out) < 0.0 {
        out.reverse();
    }
    Some(out)
}

impl PlanningWorld {
    /// Builds a world from obstacle polygons, obstacle segments and turning-area polygons
    /// (all in local ENU metres). The broad-phase grid uses 1 m cells.
    pub fn new(
        obstacle_polygons: &[Vec<[f64; 2]>],
        obstacle_segments: &[[[f64; 2]; 2]],
        turning_areas: &[Vec<[f64; 2]>],
    ) -> Result<Self, WorldError> {
        let mut shapes = Vec::new();
        let mut convex_f64 = Vec::new();
        let mut aabbs = Vec::new();
        let mut bmin = [f64::INFINITY; 2];
        let mut bmax = [f64::NEG_INFINITY; 2];
        let grow = |pts: &[[f64; 2]], bmin: &mut [f64; 2], bmax: &mut [f64; 2]| -> Aabb {
            let mut a = Aabb {
                min: [f64::INFINITY; 2],
                max: [f64::NEG_INFINITY; 2],
            };
            for p in pts {
                for k in 0..2 {
                    a.min[k] = a.min[k].min(p[k]);
                    a.max[k] = a.max[k].max(p[k]);
                    bmin[k] = bmin[k].min(p[k]);
                    bmax[k] = bmax[k].max(p[k]);
                }
            }
            a
        };
        for (i, poly) in obstacle_polygons.iter().enumerate() {
            let poly = clean_polygon(poly).ok_or(WorldError::BadPolygon(i))?;
            // parry refuses a convex polygon it finds almost flat (a sliver of a row's mesh
            // shadow, say); it is still an obstacle, kept as its outline
            let convex = is_convex(&poly)
                .then(|| ConvexPolygon::from_convex_polyline(poly.iter().map(|p| pt(*p)).collect()))
                .flatten();
            let shape = if let Some(c) = convex {
                ObstacleShape::Convex(c)
            } else {
                let n = poly.len() as u32;
                let idx: Vec<[u32; 2]> = (0..n).map(|k| [k, (k + 1) % n]).collect();
                ObstacleShape::NonConvex(
                    Polyline::new(poly.iter().map(|p| pt(*p)).collect(), Some(idx)),
                    poly.clone(),
                )
            };
            aabbs.push(grow(&poly, &mut bmin, &mut bmax));
            convex_f64
                .push(matches!(shape, ObstacleShape::Convex(_)).then(|| ConvexF64::new(&poly)));
            shapes.push(shape);
        }
        for (i, s) in obstacle_segments.iter().enumerate() {
            if !finite(&s[0])
                || !finite(&s[1])
                || (s[0][0] - s[1][0]).hypot(s[0][1] - s[1][1]) < 1e-9
            {
                return Err(WorldError::BadSegment(i));
            }
            aabbs.push(grow(&s[..], &mut bmin, &mut bmax));
            shapes.push(ObstacleShape::Seg(Segment::new(pt(s[0]), pt(s[1]))));
            convex_f64.push(Some(ConvexF64::new(&s[..])));
        }
        let mut areas = Vec::new();
        for (i, a) in turning_areas.iter().enumerate() {
            let a = clean_polygon(a).ok_or(WorldError::BadTurningArea(i))?;
            grow(&a, &mut bmin, &mut bmax);
            areas.push(a);
        }
        if !bmin[0].is_finite() {
            return Err(WorldError::Empty);
        }
        let origin = [bmin[0] - 2.0, bmin[1] - 2.0];
        // 1 m cells, coarser for very large worlds so the grid stays within 2048 × 2048
        let extent = (bmax[0] + 2.0 - origin[0]).max(bmax[1] + 2.0 - origin[1]);
        let cell = (extent / 2048.0).max(1.0);
        let nx = (((bmax[0] + 2.0 - origin[0]) / cell).ceil() as usize).clamp(1, 2048);
        let ny = (((bmax[1] + 2.0 - origin[1]) / cell).ceil() as usize).clamp(1, 2048);
        let mut grid = Grid {
            origin,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        };
        for (k, a) in aabbs.iter().enumerate() {
            if let Some((x0, y0, x1, y1)) = grid.cell_range(a.min, a.max) {
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        grid.cells[y * nx + x].push(k as u32);
                    }
                }
            }
        }
        Ok(Self {
            shapes,
            convex: convex_f64,
            grid,
            turning_areas: areas,
            bounds: Aabb {
                min: bmin,
                max: bmax,
            },
        })
    }

    /// The axis-aligned bounds of all geometry: `(min, max)`.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        (self.bounds.min, self.bounds.max)
    }

    /// Number of obstacle shapes (polygons and segments).
    pub fn obstacle_count(&self) -> usize {
        self.shapes.len()
    }

    /// The turning-area polygons (counter-clockwise).
    pub fn turning_areas(&self) -> &[Vec<[f64; 2]>] {
        &self.turning_areas
    }

    fn for_candidates(
        &self,
        min: [f64; 2],
        max: [f64; 2],
        mut f: impl FnMut(&ObstacleShape) -> bool,
    ) {
        if let Some((x0, y0, x1, y1)) = self.grid.cell_range(min, max) {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    for &k in &self.grid.cells[y * self.grid.nx + x] {
                        if f(&self.shapes[k as usize]) {
                            return;
                        }
                    }
                }
            }
        }
    }

    fn for_candidate_ids(&self, min: [f64; 2], max: [f64; 2], mut f: impl FnMut(u32) -> bool) {
        if let Some((x0, y0, x1, y1)) = self.grid.cell_range(min, max) {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    for &k in &self.grid.cells[y * self.grid.nx + x] {
                        if f(k) {
                            return;
                        }
                    }
                }
            }
        }
    }

    /// `true` when the footprint at `pose` touches any obstacle. Non-finite poses collide.
    pub fn collides(&self, fp: &Footprint, pose: Pose2) -> bool {
        if !pose.is_finite() {
            return true;
        }
        let r = fp.bounding_radius();
        let min = [pose.x - r, pose.y - r];
        let max = [pose.x + r, pose.y + r];
        let mut hit = false;
        match *fp {
            Footprint::Disc(radius) => {
                let p = pt(pose.xy());
                let ident = Isometry::identity();
                self.for_candidates(min, max, |s| {
                    let d = match s {
                        ObstacleShape::Convex(c) => c.distance_to_point(&ident, &p, true),
                        ObstacleShape::Seg(g) => g.distance_to_point(&ident, &p, true),
                        ObstacleShape::NonConvex(pl, verts) => {
                            if point_in_polygon(pose.xy(), verts) {
                                0.0
                            } else {
                                pl.distance_to_point(&ident, &p, true)
                            }
                        }
                    };
                    hit = (d as f64) <= radius;
                    hit
                });
            }
            Footprint::Rect {
                half_length,
                half_width,
            } => {
                let cub = Cuboid::new(Vector::new(half_length as Real, half_width as Real));
                let m = iso(pose);
                let ident = Isometry::identity();
                let (sn, cs) = pose.theta.sin_cos();
                let (u, v) = ([cs, sn], [-sn, cs]);
                let mut seen = [u32::MAX; 16];
                let mut n_seen = 0usize;
                self.for_candidate_ids(min, max, |k| {
                    // a shape spanning several cells is tested once
                    if seen[..n_seen].contains(&k) {
                        return false;
                    }
                    if n_seen < seen.len() {
                        seen[n_seen] = k;
                        n_seen += 1;
                    }
                    let s = &self.shapes[k as usize];
                    if let ObstacleShape::NonConvex(_, verts) = s
                        && point_in_polygon(pose.xy(), verts)
                    {
                        hit = true;
                        return true;
                    }
                    // the f64 separating-axis test decides unless the shapes are within
                    // SAT_TOL of touching, where parry's own (f32) answer is kept
                    let quick = self.convex[k as usize].as_ref().and_then(|c| {
                        c.rect_test(pose.xy(), u, v, half_length, half_width, SAT_TOL)
                    });
                    hit = quick.unwrap_or_else(|| {
                        query::intersection_test(&m, &cub, &ident, s.shape()).unwrap_or(true)
                    });
                    hit
                });
            }
        }
        hit
    }

    /// Distance from point `p` to the nearest obstacle, capped at `max_dist`.
    pub fn clearance(&self, p: [f64; 2], max_dist: f64) -> f64 {
        if !finite(&p) {
            return 0.0;
        }
        let mut best = max_dist.max(0.0);
        let q = pt(p);
        let ident = Isometry::identity();
        let min = [p[0] - best, p[1] - best];
        let max = [p[0] + best, p[1] + best];
        self.for_candidates(min, max, |s| {
            let d = match s {
                ObstacleShape::Convex(c) => c.distance_to_point(&ident, &q, true),
                ObstacleShape::Seg(g) => g.distance_to_point(&ident, &q, true),
                ObstacleShape::NonConvex(pl, verts) => {
                    if point_in_polygon(p, verts) {
                        0.0
                    } else {
                        pl.distance_to_point(&ident, &q, true)
                    }
                }
            } as f64;
            best = best.min(d);
            best <= 0.0
        });
        best
    }

    /// `true` when the disc of radius `r` can move straight from `a` to `b`, checked at samples
    /// every `step` m (both ends included); a disc may graze a corner between two samples.
    pub fn segment_free(&self, r: f64, a: [f64; 2], b: [f64; 2], step: f64) -> bool {
        let len = dist(b, a);
        if !len.is_finite() {
            return false;
        }
        // the exact sweep is stricter than any sampling: when it passes, every sample does, so
        // only a blocked sweep needs the samples (same answer, far fewer queries)
        if self.swept_disc_free(r, a, b) {
            return true;
        }
        let n = ((len / step.max(1e-3)).ceil() as usize).max(1);
        let fp = Footprint::Disc(r);
        let free = |k: usize| {
            let t = k as f64 / n as f64;
            !self.collides(
                &fp,
                Pose2::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0),
            )
        };
        if !free(0) || !free(n) {
            return false;
        }
        // the same samples in bisection order (midpoints first) so collisions show up early
        let mut s = n.next_power_of_two();
        while s >= 1 {
            let mut k = s;
            while k < n {
                if (k / s) % 2 == 1 && !free(k) {
                    return false;
                }
                k += s;
            }
            s /= 2;
        }
        true
    }

    /// `true` when the disc of radius `r` sweeping the straight segment from `a` to `b` touches
    /// no obstacle: one exact parry query per candidate shape (a capsule), no sampling gaps.
    pub fn swept_disc_free(&self, r: f64, a: [f64; 2], b: [f64; 2]) -> bool {
        if !finite(&a) || !finite(&b) || !r.is_finite() {
            return false;
        }
        let min = [a[0].min(b[0]) - r, a[1].min(b[1]) - r];
        let max = [a[0].max(b[0]) + r, a[1].max(b[1]) + r];
        let cap = Capsule::new(pt(a), pt(b), r.max(0.0) as Real);
        let ident = Isometry::identity();
        let mut seen = [u32::MAX; 32];
        let mut n_seen = 0usize;
        let mut hit = false;
        if let Some((x0, y0, x1, y1)) = self.grid.cell_range(min, max) {
            'outer: for y in y0..=y1 {
                for x in x0..=x1 {
                    for &k in &self.grid.cells[y * self.grid.nx + x] {
                        if seen[..n_seen].contains(&k) {
                            continue;
                        }
                        if n_seen < seen.len() {
                            seen[n_seen] = k;
                            n_seen += 1;
                        }
                        let s = &self.shapes[k as usize];
                        if let ObstacleShape::NonConvex(_, verts) = s
                            && (point_in_polygon(a, verts) || point_in_polygon(b, verts))
                        {
                            hit = true;
                            break 'outer;
                        }
                        if query::intersection_test(&ident, &cap, &ident, s.shape()).unwrap_or(true)
                        {
                            hit = true;
                            break 'outer;
                        }
                    }
                }
            }
        }
        !hit
    }

    /// `true` when there is at least one turning area.
    pub fn has_turning_area(&self) -> bool {
        !self.turning_areas.is_empty()
    }

    /// Index of the turning area that contains point `p`, if any.
    pub fn turning_area_at(&self, p: [f64; 2]) -> Option<usize> {
        self.turning_areas
            .iter()
            .position(|a| point_in_polygon(p, a))
    }

    /// `true` when every outline point of the footprint lies inside turning area `area`.
    pub fn footprint_inside_area(&self, fp: &Footprint, pose: Pose2, area: usize) -> bool {
        match self.turning_areas.get(area) {
            Some(poly) => fp.outline(pose).iter().all(|p| point_in_polygon(*p, poly)),
            None => false,
        }
    }
}

/// A synthetic block for tests, benchmarks and examples: `rows` rows `length_m` long along x at
/// y = `spacing_m` · i, canopy `canopy_m` wide, headlands of `headland_m` at both ends with one
/// turning area each, the whole fenced 0.6 row spacings beyond the outer rows.
pub fn block_world(
    rows: usize,
    length_m: f64,
    spacing_m: f64,
    canopy_m: f64,
    headland_m: f64,
) -> Result<PlanningWorld, WorldError> {
    let half = canopy_m / 2.0;
    let footprints: Vec<Vec<[f64; 2]>> = (0..rows)
        .map(|i| {
            let y = spacing_m * i as f64;
            vec![
                [0.0, y - half],
                [length_m, y - half],
                [length_m, y + half],
                [0.0, y + half],
            ]
        })
        .collect();
    let margin = 0.6 * spacing_m;
    let (x0, x1) = (-headland_m, length_m + headland_m);
    let (y0, y1) = (-margin, spacing_m * rows.saturating_sub(1) as f64 + margin);
    let fence = [
        [[x0, y0], [x1, y0]],
        [[x1, y0], [x1, y1]],
        [[x1, y1], [x0, y1]],
        [[x0, y1], [x0, y0]],
    ];
    let areas = [
        vec![[length_m, y0], [x1, y0], [x1, y1], [length_m, y1]],
        vec![[x0, y0], [0.0, y0], [0.0, y1], [x0, y1]],
    ];
    PlanningWorld::new(&footprints, &fence, &areas)
}

#[cfg(test)]
mod tests;
