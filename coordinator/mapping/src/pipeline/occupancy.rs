//! Step 5, section 3.1's occupancy grid: the parcel boundary, the rows' footprints, and at each
//! row end a virtual obstacle continuing the row line to its nearest crossing with the boundary;
//! one turning area per headland gap, also as polygons.

use vigna_domain::map::OccupancyGrid;

use super::MapError;
use crate::geom::{self, Polyline, Raster};

/// The occupancy grid and the polygons of section 3.1.
#[derive(Debug, Clone, PartialEq)]
pub struct GridOutput {
    pub grid: OccupancyGrid,
    pub virtual_obstacles: Vec<[[f64; 2]; 2]>,
    pub turning_areas: Vec<Vec<[f64; 2]>>,
    pub warnings: Vec<String>,
}

/// A row end, its crossing with the boundary, and the boundary edge crossed.
type EndHit = ([f64; 2], [f64; 2], usize);

fn mark_capsule(
    r: &mut Raster,
    a: [f64; 2],
    b: [f64; 2],
    rad: f64,
    v: u8,
    keep: impl Fn(u8) -> bool,
) {
    let lo = [a[0].min(b[0]) - rad, a[1].min(b[1]) - rad];
    let hi = [a[0].max(b[0]) + rad, a[1].max(b[1]) + rad];
    let i0 = ((lo[0] - r.origin[0]) / r.cell).floor().max(0.0) as usize;
    let j0 = ((lo[1] - r.origin[1]) / r.cell).floor().max(0.0) as usize;
    let i1 = (((hi[0] - r.origin[0]) / r.cell).ceil().max(0.0) as usize).min(r.nx);
    let j1 = (((hi[1] - r.origin[1]) / r.cell).ceil().max(0.0) as usize).min(r.ny);
    for j in j0..j1 {
        for i in i0..i1 {
            let k = j * r.nx + i;
            if !keep(r.data[k]) && vigna_domain::geometry::seg_dist(r.center(i, j), a, b) <= rad {
                r.data[k] = v;
            }
        }
    }
}

/// Step 5: the occupancy grid of section 3.1 over the boundary's bounding box. `rows` are the
/// rows' centre lines (first end to last) and widths, ordered across the field.
pub fn occupancy_grid(
    boundary: &[[f64; 2]],
    rows: &[(Vec<[f64; 2]>, f64)],
    resolution: f64,
) -> Result<GridOutput, MapError> {
    let mut r = boundary_and_rows(boundary, rows, resolution)?;
    let mut warnings = vec![];
    let mut virtual_obstacles = vec![];
    // Per end side, per row: (end point, crossing, boundary edge).
    let mut hits: [Vec<Option<EndHit>>; 2] = [vec![], vec![]];
    for (ri, (line, _)) in rows.iter().enumerate() {
        for (side, hit) in row_end_hits(line, boundary).into_iter().enumerate() {
            match hit {
                Some((e, g, edge)) => {
                    mark_capsule(
                        &mut r,
                        e,
                        g,
                        0.75 * resolution,
                        OccupancyGrid::VIRTUAL,
                        |c| c == OccupancyGrid::CANOPY,
                    );
                    virtual_obstacles.push([e, g]);
                    hits[side].push(Some((e, g, edge)));
                }
                None => {
                    warnings.push(format!(
                        "row {ri}: end {side} does not reach the boundary along the row line"
                    ));
                    hits[side].push(None);
                }
            }
        }
    }
    let turning_areas = turning_areas(boundary, &hits);
    let grid = OccupancyGrid {
        origin: r.origin,
        resolution_m: resolution,
        cols: r.nx as u32,
        rows: r.ny as u32,
        cells: r.data,
    };
    Ok(GridOutput {
        grid,
        virtual_obstacles,
        turning_areas,
        warnings,
    })
}

/// The raster over the boundary's bounding box: outside, free inside the boundary, canopy under
/// the rows' footprints (capsules of their widths along their centre lines).
fn boundary_and_rows(
    boundary: &[[f64; 2]],
    rows: &[(Vec<[f64; 2]>, f64)],
    resolution: f64,
) -> Result<Raster, MapError> {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let cells = ((hi[0] - lo[0]) / resolution).ceil() * ((hi[1] - lo[1]) / resolution).ceil();
    if cells.is_nan() || cells >= 4e8 {
        return Err(MapError::TooLarge {
            cell: resolution,
            cells: cells as u64,
        });
    }
    let mut r = Raster::new(lo, hi, resolution);
    r.data.fill(OccupancyGrid::OUTSIDE);
    r.fill_polygon(boundary, OccupancyGrid::FREE);
    for (line, width) in rows {
        for w in line.windows(2) {
            mark_capsule(
                &mut r,
                w[0],
                w[1],
                width / 2.0,
                OccupancyGrid::CANOPY,
                |c| c == OccupancyGrid::OUTSIDE,
            );
        }
    }
    Ok(r)
}

/// Where the ray from each end of a row's centre line (first, last), in the direction from the
/// point 2 m inside to the end, first crosses the boundary, and which edge it crosses; `None`
/// when it does not.
fn row_end_hits(line: &[[f64; 2]], boundary: &[[f64; 2]]) -> [Option<EndHit>; 2] {
    let pl = Polyline::new(line);
    let len = pl.length();
    [0, 1].map(|side| {
        let (e, inner) = if side == 0 {
            (line[0], pl.at(len.min(2.0)).0)
        } else {
            (line[line.len() - 1], pl.at((len - 2.0).max(0.0)).0)
        };
        let d = [e[0] - inner[0], e[1] - inner[1]];
        let n = d[0].hypot(d[1]);
        if n > 1e-9 {
            let d = [d[0] / n, d[1] / n];
            geom::ray_polygon(e, d, boundary)
                .map(|(t, edge)| (e, [e[0] + t * d[0], e[1] + t * d[1]], edge))
        } else {
            None
        }
    })
}

/// The turning areas: between neighbouring row ends on the same side that both reach the
/// boundary, the polygon of the two ends, their crossings and the shorter way along the boundary
/// between the crossings (counter-clockwise; degenerate ones left out).
fn turning_areas(boundary: &[[f64; 2]], hits: &[Vec<Option<EndHit>>; 2]) -> Vec<Vec<[f64; 2]>> {
    let mut turning_areas = vec![];
    for side_hits in hits {
        for w in side_hits.windows(2) {
            let (Some(h1), Some(h2)) = (w[0], w[1]) else {
                continue;
            };
            if let Some(poly) = turning_area(boundary, h1, h2) {
                turning_areas.push(poly);
            }
        }
    }
    turning_areas
}

/// The turning area between two row ends' hits, `None` when it has no area.
fn turning_area(
    boundary: &[[f64; 2]],
    (e1, g1, a): EndHit,
    (e2, g2, b): EndHit,
) -> Option<Vec<[f64; 2]>> {
    // Walk the boundary from g1 to g2 both ways, keep the shorter.
    let (f, lf) = boundary_walk(boundary, a, b, [g1, g2], true);
    let (bw, lb) = boundary_walk(boundary, a, b, [g1, g2], false);
    let mid = if lf <= lb { f } else { bw };
    let mut poly = vec![e1, g1];
    poly.extend(mid);
    poly.push(g2);
    poly.push(e2);
    poly.dedup();
    let ar = vigna_domain::polygon::signed_area(&poly);
    if ar.abs() < 1e-6 {
        return None;
    }
    if ar < 0.0 {
        poly.reverse();
    }
    Some(poly)
}

/// The boundary's vertices from the end of edge `a` to edge `b` (forward) or from the start of
/// edge `a` backwards, and the length of the path `g1`, those vertices, `g2`.
fn boundary_walk(
    boundary: &[[f64; 2]],
    a: usize,
    b: usize,
    [g1, g2]: [[f64; 2]; 2],
    forward: bool,
) -> (Vec<[f64; 2]>, f64) {
    let nb = boundary.len();
    let mut v = vec![];
    let mut k = a;
    let mut guard = 0;
    while k != b && guard <= nb {
        if forward {
            k = (k + 1) % nb;
            v.push(boundary[k]);
        } else {
            v.push(boundary[k]);
            k = (k + nb - 1) % nb;
        }
        guard += 1;
    }
    let mut pts = vec![g1];
    pts.extend(&v);
    pts.push(g2);
    (v, vigna_domain::polygon::polyline_length(&pts))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turning_area_geometry() {
        // Two rows in a square field: virtual segments to the boundary, one turning area per side.
        let b = [[0.0, 0.0], [30.0, 0.0], [30.0, 20.0], [0.0, 20.0]];
        let rows = vec![
            (vec![[5.0, 8.0], [25.0, 8.0]], 0.6),
            (vec![[5.0, 11.0], [25.0, 11.0]], 0.6),
        ];
        let out = occupancy_grid(&b, &rows, 0.1).unwrap();
        assert_eq!(out.virtual_obstacles.len(), 4);
        assert_eq!(out.virtual_obstacles[0], [[5.0, 8.0], [0.0, 8.0]]);
        assert_eq!(out.turning_areas.len(), 2);
        for ta in &out.turning_areas {
            assert!(
                (vigna_domain::polygon::signed_area(ta) - 15.0).abs() < 1e-9,
                "{ta:?}"
            );
        }
        assert_eq!(out.grid.at(2.5, 8.0), Some(OccupancyGrid::VIRTUAL));
        assert_eq!(out.grid.at(15.0, 8.0), Some(OccupancyGrid::CANOPY));
        assert_eq!(out.grid.at(15.0, 9.5), Some(OccupancyGrid::FREE));
    }
}
