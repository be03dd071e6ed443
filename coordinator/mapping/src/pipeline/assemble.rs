//! Step 6, the map's own parts from the steps' results: the parcel boundary (given, or the hull
//! of the cloud's ground cells) and how much of it the survey saw, the rows in world
//! coordinates, the decimated terrain, and the figures of the build.

use vigna_domain::map::{MappedRow, Mesh, TerrainGrid, VineyardMap};

use super::ground::GroundModel;
use super::row_model::RowModel;
use super::{BuildDetail, MapError, MapFigures};
use crate::cloud::PointCloud;
use crate::geom::{self, Raster};
use vigna_domain::stats::percentile_unsorted;

/// The parcel boundary, validated: `boundary` (world ENU), or without one the convex hull of the
/// ground cells that have points.
pub(super) fn parcel_boundary(
    boundary: Option<&[[f64; 2]]>,
    ground: &GroundModel,
    off: [f64; 3],
) -> Result<Vec<[f64; 2]>, MapError> {
    match boundary {
        Some(b) => vigna_domain::polygon::validate_simple_polygon(b)
            .map_err(|e| MapError::BadBoundary(e.to_string())),
        None => {
            let b = boundary_from_cloud(ground, off);
            vigna_domain::polygon::validate_simple_polygon(&b)
                .map_err(|e| MapError::BadBoundary(format!("from the cloud: {e}")))
        }
    }
}

/// The boundary from the cloud alone: the convex hull of the ground cells that have points.
fn boundary_from_cloud(g: &GroundModel, off: [f64; 3]) -> Vec<[f64; 2]> {
    let mut pts = vec![];
    for j in 0..g.ny {
        for i in 0..g.nx {
            if g.count[j * g.nx + i] > 0 {
                for (di, dj) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                    pts.push([
                        off[0] + g.origin[0] + (i as f64 + di) * g.cell,
                        off[1] + g.origin[1] + (j as f64 + dj) * g.cell,
                    ]);
                }
            }
        }
    }
    geom::convex_hull(&pts)
}

/// The fraction of the ground cells inside the boundary (local) that have no point;
/// [`MapError::NoOverlap`] when none has.
pub(super) fn uncovered_fraction(
    ground: &GroundModel,
    local_boundary: &[[f64; 2]],
) -> Result<f64, MapError> {
    // Ground cells inside the boundary, and how many saw points.
    let mut inside_cells = Raster {
        origin: ground.origin,
        cell: ground.cell,
        nx: ground.nx,
        ny: ground.ny,
        data: vec![0; ground.nx * ground.ny],
    };
    inside_cells.fill_polygon(local_boundary, 1);
    let n_inside = inside_cells.data.iter().filter(|&&v| v != 0).count();
    let n_seen = inside_cells
        .data
        .iter()
        .zip(&ground.count)
        .filter(|(v, c)| **v != 0 && **c > 0)
        .count();
    if n_seen == 0 {
        return Err(MapError::NoOverlap);
    }
    Ok(1.0 - n_seen as f64 / n_inside.max(1) as f64)
}

/// The 0.25 m mask of the boundary (local) over the ground model's extent, for the canopy.
pub(super) fn inside_mask(ground: &GroundModel, local_boundary: &[[f64; 2]]) -> Raster {
    let mut inside = Raster::new(
        [ground.origin[0], ground.origin[1]],
        [
            ground.origin[0] + ground.nx as f64 * ground.cell,
            ground.origin[1] + ground.ny as f64 * ground.cell,
        ],
        0.25,
    );
    inside.fill_polygon(local_boundary, 1);
    inside
}

/// The rows in world coordinates, `off` the cloud's offset.
pub(super) fn mapped_rows(row_models: &[RowModel], off: [f64; 3]) -> Vec<MappedRow> {
    let w2 = |p: [f64; 2]| [p[0] + off[0], p[1] + off[1]];
    row_models
        .iter()
        .enumerate()
        .map(|(i, m)| MappedRow {
            index: i as u32,
            centerline: m.centerline.iter().map(|p| w2(*p)).collect(),
            ends: [w2(m.ends[0]), w2(m.ends[1])],
            width_m: m.width_m,
            height_m: m.height_m,
            mesh: Mesh {
                vertices: m
                    .mesh_vertices
                    .iter()
                    .map(|v| {
                        [
                            (v[0] + off[0]) as f32,
                            (v[1] + off[1]) as f32,
                            (v[2] + off[2]) as f32,
                        ]
                    })
                    .collect(),
                triangles: m.mesh_triangles.clone(),
            },
        })
        .collect()
}

/// The terrain stored in the map: the ground model sampled every `tc` over the boundary's
/// (world) bounding box.
pub(super) fn terrain_grid(
    boundary: &[[f64; 2]],
    ground: &GroundModel,
    off: [f64; 3],
    tc: f64,
) -> TerrainGrid {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let tcols = ((hi[0] - lo[0]) / tc).ceil() as u32 + 1;
    let trows = ((hi[1] - lo[1]) / tc).ceil() as u32 + 1;
    let mut heights = Vec::with_capacity((tcols * trows) as usize);
    for j in 0..trows {
        for i in 0..tcols {
            let (x, y) = (
                lo[0] + i as f64 * tc - off[0],
                lo[1] + j as f64 * tc - off[1],
            );
            heights.push((ground.height(x, y) + off[2]) as f32);
        }
    }
    TerrainGrid {
        origin: lo,
        cell_m: tc,
        cols: tcols,
        rows: trows,
        heights,
    }
}

/// What [`map_figures`] takes from the build beyond the map and its detail.
pub(super) struct Counts {
    pub(super) canopy_points: u64,
    pub(super) uncovered_fraction: f64,
    pub(super) grid_cols: u32,
    pub(super) grid_rows: u32,
}

/// The figures of a build; encodes the map for its size.
pub(super) fn map_figures(
    cloud: &PointCloud,
    map: &VineyardMap,
    detail: &BuildDetail,
    counts: Counts,
    warnings: Vec<String>,
) -> Result<MapFigures, MapError> {
    let Counts {
        canopy_points: canopy_count,
        uncovered_fraction,
        grid_cols,
        grid_rows,
    } = counts;
    let map_bytes = postcard::to_stdvec(map)
        .map_err(|e| MapError::Encode(e.to_string()))?
        .len() as u64;
    let raw_bytes = cloud.raw_bytes();
    let mut sp: Vec<f64> = detail
        .tracks
        .windows(2)
        .map(|w| w[1].mean_v() - w[0].mean_v())
        .collect();
    // the median spacing of the tracks, else (fewer than two tracks) the orientation's
    let row_spacing_m = match percentile_unsorted(&mut sp, 0.5) {
        Some(m) => m,
        None => detail.orientation.map_or(f64::NAN, |o| o.spacing_m),
    };
    Ok(MapFigures {
        input_points: cloud.len() as u64,
        canopy_points: canopy_count,
        uncovered_fraction,
        rows_detected: detail.rows.len(),
        row_direction_deg: detail
            .orientation
            .map_or(f64::NAN, |o| o.direction.to_degrees()),
        row_spacing_m,
        row_lengths_m: detail.rows.iter().map(|m| m.length_m).collect(),
        canopy_volume_m3: detail.rows.iter().map(|m| m.volume_m3).sum(),
        row_gap_fraction: detail.rows.iter().map(|m| m.gap_fraction).collect(),
        rows_through_holes: detail
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.through_hole)
            .map(|(i, _)| i as u32)
            .collect(),
        virtual_obstacles: map.virtual_obstacles.len(),
        turning_areas: map.turning_areas.len(),
        grid_cols,
        grid_rows,
        map_bytes,
        raw_bytes,
        reduction_pct: 100.0 * (1.0 - map_bytes as f64 / raw_bytes.max(1) as f64),
        warnings,
    })
}
