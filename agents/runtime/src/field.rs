//! From the published map to what the vehicles' planners share: inter-row centre lines, row
//! canopy footprints and mesh shadows, the headland turning areas and pass progress. What one
//! kind alone needs (the UGV's planning world and route, the quadrotor's path) is in
//! [`crate::kinds`]. Pure code.

use vigna_domain::VineyardMap;
use vigna_domain::map::MappedRow;
use vigna_domain::task::Direction;

pub use vigna_domain::map::{FieldError, polyline_length as length, resample};

/// The canopy footprint of a row: its centre line widened by half the row width each side.
pub fn row_footprint(row: &MappedRow) -> Option<Vec<[f64; 2]>> {
    line_footprint(&row.centerline, row.width_m)
}

/// A centre line widened by half of `width_m` each side, as one ring.
pub fn line_footprint(line: &[[f64; 2]], width_m: f64) -> Option<Vec<[f64; 2]>> {
    if line.len() < 2 || length(line) <= 0.0 {
        return None;
    }
    let half = width_m.max(0.05) / 2.0;
    let n = line.len();
    let normal = |k: usize| {
        let (a, b) = (line[k.saturating_sub(1)], line[(k + 1).min(n - 1)]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy).max(1e-12);
        [-dy / l, dx / l]
    };
    let mut left = Vec::with_capacity(n);
    let mut right = Vec::with_capacity(n);
    for (k, p) in line.iter().enumerate() {
        let m = normal(k);
        left.push([p[0] + half * m[0], p[1] + half * m[1]]);
        right.push([p[0] - half * m[0], p[1] - half * m[1]]);
    }
    right.reverse();
    right.extend(left);
    Some(right)
}

/// Every row's canopy footprint.
pub fn row_footprints(map: &VineyardMap) -> Vec<Vec<[f64; 2]>> {
    map.rows.iter().filter_map(row_footprint).collect()
}

/// Length of the slices a row mesh's ground shadow is cut into, m.
pub const MESH_SLICE_M: f64 = 1.0;

/// The ground shadow of a row's triangulated mesh as convex pieces: the triangles are binned by
/// where their centroid falls along the row (every `slice_m` from the row's first end), and
/// each bin's vertices, projected on the ground, are hulled. The mesh is a closed surface made
/// of strips between convex cross-sections, so its shadow is the union of its triangles'
/// shadows, and each piece holds the triangles of its bin: the pieces cover the shadow, and
/// are only slightly larger than it (by the hull of a few neighbouring sections). Gaps in the
/// row (no strip) stay free. Empty when the row has no mesh.
pub fn row_mesh_shadow(row: &MappedRow, slice_m: f64) -> Vec<Vec<[f64; 2]>> {
    let mesh = &row.mesh;
    let [a, b] = row.ends;
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    if mesh.triangles.is_empty() || !(len > 0.0 && slice_m > 0.0) {
        return Vec::new();
    }
    let (ux, uy) = (dx / len, dy / len);
    let vertex = |i: u32| {
        mesh.vertices
            .get(i as usize)
            .map(|v| [v[0] as f64, v[1] as f64])
    };
    let mut bins: std::collections::BTreeMap<i64, Vec<[f64; 2]>> = Default::default();
    for t in &mesh.triangles {
        let (Some(p), Some(q), Some(r)) = (vertex(t[0]), vertex(t[1]), vertex(t[2])) else {
            continue;
        };
        let c = [(p[0] + q[0] + r[0]) / 3.0, (p[1] + q[1] + r[1]) / 3.0];
        if !(c[0].is_finite() && c[1].is_finite()) {
            continue;
        }
        let along = (c[0] - a[0]) * ux + (c[1] - a[1]) * uy;
        bins.entry((along / slice_m).floor() as i64)
            .or_default()
            .extend([p, q, r]);
    }
    bins.values()
        .map(|pts| vigna_domain::polygon::convex_hull(pts))
        .filter(|h| h.len() >= 3 && ring_area(h) > 1e-4)
        .collect()
}

fn ring_area(ring: &[[f64; 2]]) -> f64 {
    vigna_domain::polygon::signed_area(ring).abs()
}

/// The rows as the UGV must not touch them: each row's mesh shadow ([`row_mesh_shadow`]), or
/// its canopy footprint ([`row_footprint`]) where the map has no mesh for it.
pub fn row_obstacles(map: &VineyardMap) -> Vec<Vec<[f64; 2]>> {
    map.rows
        .iter()
        .flat_map(|row| {
            let shadow = row_mesh_shadow(row, MESH_SLICE_M);
            if shadow.is_empty() {
                row_footprint(row).into_iter().collect()
            } else {
                shadow
            }
        })
        .collect()
}

/// The headland turning areas for the UGV: the map's per-gap areas (each closed by the
/// virtual row-end obstacles) merged per headland into one area, the convex hull of that end's
/// gaps. The map keeps one area per gap, as the paper describes; but a vehicle turning from one
/// inter-row into another has to cross the row-end lines, so its planner is given the whole
/// headland, with the canopy and the parcel fence as the obstacles.
pub fn headland_areas(map: &VineyardMap) -> Vec<Vec<[f64; 2]>> {
    let Some(first) = map.rows.first() else {
        return map.turning_areas.clone();
    };
    let [a, b] = first.ends;
    let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
    let l = ux.hypot(uy);
    if l <= 0.0 {
        return map.turning_areas.clone();
    }
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let (mut low, mut high) = (Vec::new(), Vec::new());
    for area in &map.turning_areas {
        let n = area.len().max(1) as f64;
        let c = area
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0] / n, s[1] + p[1] / n]);
        let along = ((c[0] - mid[0]) * ux + (c[1] - mid[1]) * uy) / l;
        if along < 0.0 {
            low.extend_from_slice(area);
        } else {
            high.extend_from_slice(area);
        }
    }
    [low, high]
        .iter()
        .filter(|pts| pts.len() >= 3)
        .map(|pts| vigna_domain::polygon::convex_hull(pts))
        .collect()
}

/// How much of a pass's stretch (its segment, or the whole inter-row) a vehicle has worked,
/// from where it is: a pass handed on part done is driven from its row end like any other, but
/// only the stretch left counts as its work.
#[derive(Debug, Clone)]
pub struct PassProgress {
    line: Vec<[f64; 2]>,
    length_m: f64,
    direction: Direction,
    segment: Option<[f64; 2]>,
}

impl PassProgress {
    pub fn new(
        map: &VineyardMap,
        inter_row: u32,
        direction: Direction,
        segment: Option<[f64; 2]>,
    ) -> Result<Self, FieldError> {
        let line = map.inter_row_line(inter_row, Direction::Forward)?;
        Ok(Self {
            length_m: length(&line),
            line,
            direction,
            segment,
        })
    }

    /// The fraction of the stretch worked with the vehicle at `here` (0 to 1).
    pub fn at(&self, here: [f64; 2]) -> f64 {
        let s = vigna_domain::polygon::project(&self.line, here).map_or(0.0, |(s, _)| s);
        vigna_domain::task::stretch_progress(self.direction, self.segment, self.length_m, s)
    }

    /// The metres of work in the stretch.
    pub fn work_m(&self) -> f64 {
        let [s0, s1] = vigna_domain::task::pass_stretch(self.segment, self.length_m);
        s1 - s0
    }
}

/// The parcel's bounding box grown by `margin_m`.
pub fn map_bounds(map: &VineyardMap, margin_m: f64) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in map
        .boundary
        .iter()
        .chain(map.rows.iter().flat_map(|r| r.centerline.iter()))
    {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (
        [lo[0] - margin_m, lo[1] - margin_m],
        [hi[0] + margin_m, hi[1] + margin_m],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinds::quadrotor::quad_path;
    use crate::kinds::ugv::{ugv_route, ugv_world};
    use vigna_domain::GeoPoint;
    use vigna_domain::map::{MapSource, Mesh, TerrainGrid};

    fn map() -> VineyardMap {
        map_of(3)
    }

    /// `n` rows 30 m long, 2.5 m apart, slightly bowed, in an open parcel with no turning areas.
    fn map_of(n: u32) -> VineyardMap {
        let rows = (0..n)
            .map(|i| MappedRow {
                index: i,
                centerline: vec![
                    [0.0, 2.5 * i as f64],
                    [15.0, 2.5 * i as f64 + 0.2],
                    [30.0, 2.5 * i as f64],
                ],
                ends: [[0.0, 2.5 * i as f64], [30.0, 2.5 * i as f64]],
                width_m: 0.6,
                height_m: 1.8,
                mesh: Mesh::default(),
            })
            .collect();
        VineyardMap {
            version: 2,
            source: MapSource::PointCloud,
            origin: GeoPoint::new(44.6, 7.9, 280.0),
            boundary: vec![[-8.0, -3.0], [38.0, -3.0], [38.0, 8.0], [-8.0, 8.0]],
            terrain: TerrainGrid {
                origin: [0.0, 0.0],
                cell_m: 5.0,
                cols: 1,
                rows: 1,
                heights: vec![280.0],
            },
            rows,
            virtual_obstacles: vec![],
            turning_areas: vec![],
            grid: None,
        }
    }

    /// A row along x from 0 to 30 m as the mapping pipeline meshes it: strips of square
    /// sections (c = 4, half width `half`) every 0.5 m, with end caps, and a gap from 12 to
    /// 15 m.
    fn meshed_row(half: f32) -> MappedRow {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for (u0, u1) in [(0.0f32, 12.0f32), (15.0, 30.0)] {
            let base = vertices.len() as u32;
            let n = ((u1 - u0) / 0.5) as u32 + 1;
            for k in 0..n {
                let u = u0 + 0.5 * k as f32;
                for (y, z) in [(-half, 0.0), (half, 0.0), (half, 1.8), (-half, 1.8)] {
                    vertices.push([u, y, z]);
                }
            }
            for t in 1..3 {
                triangles.push([base, base + t + 1, base + t]);
                let l = base + (n - 1) * 4;
                triangles.push([l, l + t, l + t + 1]);
            }
            for s in 0..n - 1 {
                let (a, b) = (base + 4 * s, base + 4 * s + 4);
                for i in 0..4 {
                    let j = (i + 1) % 4;
                    triangles.push([a + i, a + j, b + j]);
                    triangles.push([a + i, b + j, b + i]);
                }
            }
        }
        MappedRow {
            index: 0,
            centerline: vec![[0.0, 0.0], [30.0, 0.0]],
            ends: [[0.0, 0.0], [30.0, 0.0]],
            width_m: 0.6,
            height_m: 1.8,
            mesh: Mesh {
                vertices,
                triangles,
            },
        }
    }

    #[test]
    fn the_mesh_shadow_covers_the_row_and_leaves_its_gaps_free() {
        // the mesh is wider (0.9 m) than the row's nominal canopy width (0.6 m)
        let row = meshed_row(0.45);
        let pieces = row_mesh_shadow(&row, MESH_SLICE_M);
        let covered = |p: [f64; 2]| pieces.iter().any(|h| vigna_domain::polygon::contains(h, p));
        // inside the mesh's shadow, including beyond the nominal width
        for x in [0.2, 5.3, 11.8, 15.2, 22.3, 29.8] {
            for y in [-0.4, 0.0, 0.4] {
                assert!(covered([x, y]), "({x}, {y}) not covered");
            }
        }
        // outside it: beside the row and in the gap
        for p in [
            [5.3, 0.5],
            [5.3, -0.5],
            [13.5, 0.0],
            [12.2, 0.0],
            [14.8, 0.0],
            [30.3, 0.0],
        ] {
            assert!(!covered(p), "{p:?} covered");
        }
        // tight: the pieces' area is the shadow's (27 m × 0.9 m) within a few per cent
        let area: f64 = pieces.iter().map(|h| ring_area(h)).sum();
        assert!((area - 27.0 * 0.9).abs() < 0.05 * 27.0 * 0.9, "{area}");
        // a row without a mesh is its canopy footprint in the UGV's obstacles
        let mut m = map_of(1);
        assert_eq!(row_obstacles(&m).len(), 1);
        m.rows[0] = row;
        assert_eq!(row_obstacles(&m).len(), pieces.len());
    }

    #[test]
    fn resampling_keeps_the_ends_and_spacing() {
        let r = resample(&[[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]], 8).unwrap();
        assert_eq!(r.len(), 8);
        assert_eq!(r[0], [0.0, 0.0]);
        assert!((r[7][0] - 3.0).abs() < 1e-12 && (r[7][1] - 4.0).abs() < 1e-12);
        assert!((length(&r) - 7.0).abs() < 1e-9);
        assert!(resample(&[[1.0, 1.0], [1.0, 1.0]], 4).is_none());
    }

    #[test]
    fn inter_rows_lie_half_way_and_follow_the_direction() {
        let m = map();
        let f = m.inter_row_line(1, Direction::Forward).unwrap();
        assert!((f[0][0]).abs() < 1e-9 && (f[0][1] - 3.75).abs() < 1e-9);
        let r = m.inter_row_line(1, Direction::Reverse).unwrap();
        assert!((r[0][0] - 30.0).abs() < 1e-9);
        assert!(matches!(
            m.inter_row_line(2, Direction::Forward),
            Err(FieldError::NoSuchInterRow { inter_row: 2, .. })
        ));
        let fp = row_footprint(&m.rows[0]).unwrap();
        assert_eq!(fp.len(), 6);
        assert!(fp.iter().all(|p| p[1].abs() <= 0.5));
        let path = quad_path(
            &m,
            &[(0, Direction::Forward), (1, Direction::Reverse)],
            [-5.0, 0.0],
        )
        .unwrap();
        assert_eq!(path.passes.len(), 2);
        // two passes the same way: the second is reached back along the first inter-row
        let same = quad_path(
            &m,
            &[(0, Direction::Forward), (1, Direction::Forward)],
            [-5.0, 0.0],
        )
        .unwrap();
        // starting from the far end: first along the inter-row from the near one
        let far = quad_path(&m, &[(0, Direction::Reverse)], [-5.0, 0.0]).unwrap();
        assert_eq!(far.points.len(), 1 + 6 + 1 + 6 + 1);
        // (the inter-row's 6 vertices back, then out into the headland beyond its end)
        assert_eq!(same.points.len(), path.points.len() + 6 + 1);
        assert!(path.bounds.contains(-20.0, 0.0) && !path.bounds.contains(60.0, 0.0));
        ugv_world(&m, Some([-5.0, 0.0])).unwrap();
    }

    fn map_with_headlands() -> VineyardMap {
        let mut m = map_of(5);
        m.boundary = vec![[-8.0, -3.0], [38.0, -3.0], [38.0, 13.0], [-8.0, 13.0]];
        let area =
            |x0: f64, x1: f64, y0: f64, y1: f64| vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
        m.turning_areas = vec![
            area(-6.0, 0.0, -2.0, 5.0),
            area(-6.0, 0.0, 5.0, 12.0),
            area(30.0, 36.0, -2.0, 5.0),
            area(30.0, 36.0, 5.0, 12.0),
        ];
        m
    }

    fn starts_at(p: &vigna_ugv::drive::Pass) -> [f64; 2] {
        p.driving_line()[0]
    }

    fn ends_at(p: &vigna_ugv::drive::Pass) -> [f64; 2] {
        *p.driving_line().last().unwrap()
    }

    #[test]
    fn a_ugv_route_resumes_or_leaves_an_inter_row_and_crosses_to_the_right_headland() {
        use std::f64::consts::PI;
        let m = map_with_headlands();
        let (fwd, rev) = (Direction::Forward, Direction::Reverse);
        let near = |p: [f64; 2], x: f64, y: f64| (p[0] - x).abs() < 0.05 && (p[1] - y).abs() < 0.05;
        // mid-row on its own pass, facing its way: it carries on from where it is
        let r = ugv_route(&m, [10.0, 1.25], 0.0, &[(0, fwd)], 1.2).unwrap();
        assert_eq!(r.work, vec![Some(0)]);
        assert!((starts_at(&r.passes[0])[0] - 10.0).abs() < 0.05);
        // mid-row, the next pass starts at the end it faces: out of this inter-row, then the turn
        let r = ugv_route(&m, [10.0, 1.25], 0.0, &[(1, rev)], 1.2).unwrap();
        assert_eq!(r.work, vec![None, Some(0)]);
        assert!((starts_at(&r.passes[0])[0] - 10.0).abs() < 0.05);
        assert!(near(ends_at(&r.passes[0]), 30.0, 1.25));
        // facing the other way: out at the near end, then across the field along an inter-row
        // near the pass (not back along the one it has left) and into the pass
        let r = ugv_route(&m, [10.0, 1.25], PI, &[(1, rev)], 1.2).unwrap();
        assert_eq!(r.work, vec![None, None, Some(0)]);
        assert!(near(ends_at(&r.passes[0]), 0.0, 1.25));
        assert!(near(starts_at(&r.passes[1]), 0.0, 6.25));
        assert!(near(starts_at(&r.passes[2]), 30.0, 3.75));
        assert_eq!(
            (r.transit_legs(), r.work_done(2), r.work_done(3)),
            (2, 0, 1)
        );
        // in a headland: straight into a pass that starts there, across for one that does not
        let r = ugv_route(&m, [-3.0, 2.0], 0.0, &[(0, fwd), (1, rev)], 1.2).unwrap();
        assert_eq!(r.work, vec![Some(0), Some(1)]);
        let r = ugv_route(&m, [-3.0, 2.0], 0.0, &[(0, rev)], 1.2).unwrap();
        assert_eq!(r.work, vec![None, Some(0)]);
        assert!(near(starts_at(&r.passes[0]), 0.0, 3.75));
        // two passes the same way (handed on from a lost vehicle): a crossing between them
        let r = ugv_route(&m, [-3.0, 2.0], 0.0, &[(0, fwd), (1, fwd)], 1.2).unwrap();
        assert_eq!(r.work, vec![Some(0), None, Some(1)]);
        assert!(near(starts_at(&r.passes[1]), 30.0, 6.25));
        assert!(near(ends_at(&r.passes[1]), 0.0, 6.25));
        assert_eq!((r.work_done(1), r.work_done(2), r.work_done(3)), (1, 1, 2));
        assert!(ugv_route(&m, [-3.0, 2.0], 0.0, &[(7, fwd)], 1.2).is_err());
    }

    #[test]
    fn a_pass_handed_on_counts_only_the_stretch_left() {
        let m = map();
        // inter-row 0 runs along y ≈ 1.25 from x = 0 to 30; the first 12 m were worked
        let left = PassProgress::new(&m, 0, Direction::Forward, Some([12.0, 30.0])).unwrap();
        assert!((left.work_m() - 18.0).abs() < 0.1);
        assert_eq!(left.at([5.0, 1.25]), 0.0);
        assert!((left.at([21.0, 1.3]) - 0.5).abs() < 0.02);
        assert_eq!(left.at([30.0, 1.25]), 1.0);
        // the same stretch driven the other way, and a whole pass
        let back = PassProgress::new(&m, 0, Direction::Reverse, Some([0.0, 18.0])).unwrap();
        assert_eq!(back.at([25.0, 1.25]), 0.0);
        assert!((back.at([9.0, 1.25]) - 0.5).abs() < 0.02);
        let whole = PassProgress::new(&m, 1, Direction::Reverse, None).unwrap();
        assert!((whole.at([7.5, 3.75]) - 0.75).abs() < 0.02);
        assert!(PassProgress::new(&m, 9, Direction::Forward, None).is_err());
    }
}
