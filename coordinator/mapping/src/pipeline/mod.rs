//! The map-build pipeline of section 3, one function per step:
//!
//! 1. [`ground_model`]: per-cell minima, a 3 × 3 median, hole filling, then the mean of the
//!    points in a thin band above that rough surface, corrected to the cell centre by the local
//!    slope (robust to canopy, grass and slope); heights above ground by bilinear interpolation.
//! 2. [`canopy_points`]: the points in a height band above the ground.
//! 3. [`row_orientation`]: unsupervised orientation and spacing from the periodicity of canopy
//!    points projected across candidate directions, tile by tile (so gently curved rows still
//!    give sharp spectra), incoherent sum of the tiles' spectra.
//! 4. [`detect_rows`]: per slice along the rows, peaks of the across-row histogram, linked from
//!    slice to slice into rows (curvature and missing plants tolerated, survey holes bridged);
//!    [`assign_points`]: every canopy point to its nearest row; [`row_model`]: each row's centre
//!    line, ends, and the low-complexity mesh of eq. 21 (cross-sections every Δs, each replaced by
//!    its minimum-area enclosing c-gon, consecutive c-gons joined by 2c triangles).
//! 5. [`occupancy_grid`]: section 3.1's grid: the parcel boundary, the rows' footprints, and at
//!    each row end a virtual obstacle continuing the row line to its nearest crossing with the
//!    boundary; one turning area per headland gap, also as polygons.
//! 6. [`build_map`]: all of it, into a [`VineyardMap`] and its [`MapFigures`].
//!
//! One file a step: `ground.rs`, `canopy.rs`, `orientation.rs`, `rows.rs` (tracks, the points'
//! assignment and grouping), `row_model.rs` (a row's centre line and mesh), `occupancy.rs`,
//! `assemble.rs` (the map's own parts and the figures); this file holds the configuration, the
//! errors, the results and the orchestration.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vigna_domain::GeoPoint;
use vigna_domain::map::{MapSource, VineyardMap};

use crate::cloud::PointCloud;

mod assemble;
mod canopy;
mod ground;
mod occupancy;
mod orientation;
mod row_model;
mod rows;
#[cfg(test)]
mod tests;

pub use canopy::{CanopyPoints, canopy_points};
pub use ground::{GroundModel, ground_model};
pub use occupancy::{GridOutput, occupancy_grid};
pub use orientation::{Orientation, row_orientation};
pub use row_model::{RowModel, row_model};
pub use rows::{RowTrack, assign_points, detect_rows, group_in_place};

/// Every tunable of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapConfig {
    /// The local frame's origin, copied into the map (the cloud and the boundary are ENU in it).
    pub origin: GeoPoint,
    /// Cell of the ground model (m); larger than a canopy's width.
    pub ground_cell_m: f64,
    /// Points up to this much above the rough (minimum) surface count as ground (m).
    pub ground_band_m: f64,
    /// Cell of the decimated terrain grid stored in the map (m).
    pub terrain_cell_m: f64,
    /// Canopy points: height above ground in this band (m).
    pub canopy_band_m: [f64; 2],
    /// Row spacings searched (m).
    pub spacing_range_m: [f64; 2],
    /// Tile side for the orientation search (m).
    pub tile_m: f64,
    /// At most this many canopy points feed the orientation search (an even subsample).
    pub orientation_points: usize,
    /// Slice length along the rows for row tracking (m).
    pub slice_m: f64,
    /// Rows shorter than this are dropped (m).
    pub min_row_length_m: f64,
    /// A row may have no canopy over this length (missing plants) and stay one row (m); longer
    /// gaps are bridged only where the survey has no points (a hole).
    pub max_gap_m: f64,
    /// Δs, the spacing of the cross-sections along a row (m).
    pub section_m: f64,
    /// c, the vertices of each cross-section polygon (≥ 4).
    pub cgon_vertices: usize,
    /// Noise filter of each section before its hull: the surface band (m) in each of 8
    /// directions whose median becomes the section's edge, about 4 σ of the cloud's noise; 0
    /// keeps every point (the noise envelope).
    pub surface_band_m: f64,
    /// Sections with fewer points are treated as empty (a gap).
    pub min_section_points: usize,
    /// Occupancy grid resolution (m).
    pub grid_resolution_m: f64,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            origin: GeoPoint::new(0.0, 0.0, 0.0),
            ground_cell_m: 1.0,
            ground_band_m: 0.3,
            terrain_cell_m: 2.0,
            canopy_band_m: [0.4, 4.0],
            spacing_range_m: [1.4, 5.0],
            tile_m: 20.0,
            orientation_points: 150_000,
            slice_m: 4.0,
            min_row_length_m: 5.0,
            max_gap_m: 12.0,
            section_m: 0.5,
            cgon_vertices: 8,
            surface_band_m: 0.06,
            min_section_points: 8,
            grid_resolution_m: 0.1,
        }
    }
}

impl MapConfig {
    fn validate(&self) -> Result<(), MapError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(MapError::BadConfig(name))
            }
        };
        pos("ground_cell_m", self.ground_cell_m)?;
        pos("ground_band_m", self.ground_band_m)?;
        pos("terrain_cell_m", self.terrain_cell_m)?;
        pos("tile_m", self.tile_m)?;
        pos("slice_m", self.slice_m)?;
        pos("section_m", self.section_m)?;
        pos("grid_resolution_m", self.grid_resolution_m)?;
        pos("max_gap_m", self.max_gap_m)?;
        if !(self.min_row_length_m.is_finite() && self.min_row_length_m >= 0.0) {
            return Err(MapError::BadConfig("min_row_length_m"));
        }
        if !(self.canopy_band_m[0].is_finite()
            && self.canopy_band_m[1].is_finite()
            && self.canopy_band_m[0] < self.canopy_band_m[1])
        {
            return Err(MapError::BadConfig("canopy_band_m"));
        }
        if !(self.spacing_range_m[0] > 0.0
            && self.spacing_range_m[1] > self.spacing_range_m[0]
            && self.spacing_range_m[1].is_finite())
        {
            return Err(MapError::BadConfig("spacing_range_m"));
        }
        if !(4..=64).contains(&self.cgon_vertices) {
            return Err(MapError::BadConfig("cgon_vertices (4..=64)"));
        }
        if !(self.surface_band_m.is_finite() && self.surface_band_m >= 0.0) {
            return Err(MapError::BadConfig("surface_band_m"));
        }
        if self.orientation_points < 100 {
            return Err(MapError::BadConfig("orientation_points (at least 100)"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("map build: the cloud has no points")]
    EmptyCloud,
    #[error("map build: bad configuration: {0}")]
    BadConfig(&'static str),
    #[error("map build: bad boundary: {0}")]
    BadBoundary(String),
    #[error("map build: the cloud does not overlap the boundary")]
    NoOverlap,
    #[error("map build: the area is too large for a {cell} m grid ({cells} cells)")]
    TooLarge { cell: f64, cells: u64 },
    #[error("map build: cannot encode the map: {0}")]
    Encode(String),
}

/// The figures of one map build (the quality module adds the ground-truth comparisons).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapFigures {
    pub input_points: u64,
    pub canopy_points: u64,
    /// Fraction of the parcel's ground cells with no point at all (survey holes).
    pub uncovered_fraction: f64,
    pub rows_detected: usize,
    /// Orientation of the rows, degrees counter-clockwise from east, in [0, 180).
    pub row_direction_deg: f64,
    /// Median distance between adjacent detected rows (m); the spectral estimate when < 2 rows.
    pub row_spacing_m: f64,
    pub row_lengths_m: Vec<f64>,
    /// Sum of the row meshes' volumes (m³).
    pub canopy_volume_m3: f64,
    /// Per row, the fraction of its length without canopy (missing plants or holes).
    pub row_gap_fraction: Vec<f64>,
    /// Rows whose track crosses a part of the parcel the survey did not cover.
    pub rows_through_holes: Vec<u32>,
    pub virtual_obstacles: usize,
    pub turning_areas: usize,
    pub grid_cols: u32,
    pub grid_rows: u32,
    /// postcard-encoded size of the map (bytes).
    pub map_bytes: u64,
    /// The input cloud as 3 × f32 per point.
    pub raw_bytes: u64,
    /// 100 · (1 − map_bytes / raw_bytes).
    pub reduction_pct: f64,
    pub warnings: Vec<String>,
}

/// Points per unit of parallel work.
const CHUNK: usize = 1 << 16;

// ------------------------------------------------------------------ step 6: the map

/// Everything the pipeline found, beyond the map itself (for plots and tests).
#[derive(Debug, Clone, PartialEq)]
pub struct BuildDetail {
    pub ground: GroundModel,
    pub orientation: Option<Orientation>,
    pub tracks: Vec<RowTrack>,
    pub rows: Vec<RowModel>,
}

/// Step 6: the whole pipeline. `boundary` is ENU in the same frame as the cloud (counter-
/// clockwise or not; it is validated); without one, the convex hull of the cloud's ground cells
/// is used. The map's `version` is 0: the caller sets it (and the codec hashes the map).
pub fn build_map(
    cloud: &PointCloud,
    boundary: Option<&[[f64; 2]]>,
    cfg: &MapConfig,
) -> Result<(VineyardMap, MapFigures), MapError> {
    build_map_detailed(cloud, boundary, cfg).map(|(m, f, _)| (m, f))
}

/// The pipeline's steps, in order, as [`build_map_with_progress`] reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Step 1: the terrain model.
    Ground,
    /// Step 2: the canopy points and the row orientation.
    Canopy,
    /// Steps 3–4: the rows and their points.
    Rows,
    /// Step 5: the row meshes.
    Meshes,
    /// Step 6: the occupancy grid, the turning areas and the map.
    Grid,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 5] = [
        Stage::Ground,
        Stage::Canopy,
        Stage::Rows,
        Stage::Meshes,
        Stage::Grid,
    ];

    /// What the stage does, for a progress display.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Ground => "terrain model",
            Stage::Canopy => "canopy points and row direction",
            Stage::Rows => "rows and their points",
            Stage::Meshes => "row meshes",
            Stage::Grid => "occupancy grid and map",
        }
    }
}

/// [`build_map`], also returning the intermediate results.
pub fn build_map_detailed(
    cloud: &PointCloud,
    boundary: Option<&[[f64; 2]]>,
    cfg: &MapConfig,
) -> Result<(VineyardMap, MapFigures, BuildDetail), MapError> {
    build_map_with_progress(cloud, boundary, cfg, &mut |_| {})
}

/// [`build_map_detailed`], calling `progress` as each stage begins.
pub fn build_map_with_progress(
    cloud: &PointCloud,
    boundary: Option<&[[f64; 2]]>,
    cfg: &MapConfig,
    progress: &mut dyn FnMut(Stage),
) -> Result<(VineyardMap, MapFigures, BuildDetail), MapError> {
    cfg.validate()?;
    if cloud.is_empty() {
        return Err(MapError::EmptyCloud);
    }
    let off = cloud.offset();
    progress(Stage::Ground);
    let ground = ground_model(cloud, cfg)?;
    let boundary = assemble::parcel_boundary(boundary, &ground, off)?;
    let local_boundary: Vec<[f64; 2]> = boundary
        .iter()
        .map(|p| [p[0] - off[0], p[1] - off[1]])
        .collect();
    let uncovered_fraction = assemble::uncovered_fraction(&ground, &local_boundary)?;
    let mut warnings = vec![];
    if uncovered_fraction > 0.01 {
        warnings.push(format!(
            "{:.1} % of the parcel has no points (survey holes); rows are bridged across them",
            100.0 * uncovered_fraction
        ));
    }
    // A finer inside-mask for the canopy (0.25 m).
    let inside = assemble::inside_mask(&ground, &local_boundary);
    progress(Stage::Canopy);
    let mut canopy = canopy_points(cloud, &ground, Some(&inside), cfg);
    let orientation = row_orientation(&canopy, cfg);
    let (tracks, row_models) = match orientation {
        Some(o) => rows_and_models(&mut canopy, &o, &ground, cfg, progress),
        None => (vec![], vec![]),
    };
    let canopy_count = canopy.len() as u64;
    drop(canopy);
    progress(Stage::Grid);
    if row_models.is_empty() {
        warnings.push("no vine rows found".to_string());
    }
    // World coordinates for the map.
    let w2 = |p: [f64; 2]| [p[0] + off[0], p[1] + off[1]];
    let grid_rows: Vec<(Vec<[f64; 2]>, f64)> = row_models
        .iter()
        .map(|m| (m.centerline.iter().map(|p| w2(*p)).collect(), m.width_m))
        .collect();
    let grid = occupancy_grid(&boundary, &grid_rows, cfg.grid_resolution_m)?;
    warnings.extend(grid.warnings.iter().cloned());
    let rows = assemble::mapped_rows(&row_models, off);
    // Decimated terrain.
    let terrain = assemble::terrain_grid(&boundary, &ground, off, cfg.terrain_cell_m);
    let map = VineyardMap {
        version: 0,
        source: MapSource::PointCloud,
        origin: cfg.origin,
        boundary: boundary.clone(),
        terrain,
        rows,
        virtual_obstacles: grid.virtual_obstacles.clone(),
        turning_areas: grid.turning_areas.clone(),
        grid: Some(grid.grid.clone()),
    };
    let detail = BuildDetail {
        ground,
        orientation,
        tracks,
        rows: row_models,
    };
    let counts = assemble::Counts {
        canopy_points: canopy_count,
        uncovered_fraction,
        grid_cols: grid.grid.cols,
        grid_rows: grid.grid.rows,
    };
    let figures = assemble::map_figures(cloud, &map, &detail, counts, warnings)?;
    Ok((map, figures, detail))
}

/// Steps 4a–c for an orientation: the tracks, the canopy grouped by track in place, each
/// track's row model; the rows shorter than `cfg.min_row_length_m` and their tracks left out.
fn rows_and_models(
    canopy: &mut [[f32; 3]],
    o: &Orientation,
    ground: &GroundModel,
    cfg: &MapConfig,
    progress: &mut dyn FnMut(Stage),
) -> (Vec<RowTrack>, Vec<RowModel>) {
    let covered = |x: f64, y: f64| ground.cell_of(x, y).is_some_and(|k| ground.count[k] > 0);
    progress(Stage::Rows);
    let tracks = detect_rows(canopy, o, &covered, cfg);
    let mut assign = assign_points(canopy, o, &tracks, cfg);
    let ranges = group_in_place(canopy, &mut assign, tracks.len());
    drop(assign);
    progress(Stage::Meshes);
    let models: Vec<(usize, RowModel)> = ranges
        .par_iter()
        .enumerate()
        .filter_map(|(i, r)| {
            row_model(&canopy[r.clone()], &tracks[i], o, ground, cfg).map(|m| (i, m))
        })
        .collect();
    let models: Vec<(usize, RowModel)> = models
        .into_iter()
        .filter(|(_, m)| m.length_m >= cfg.min_row_length_m)
        .collect();
    let tracks: Vec<RowTrack> = models.iter().map(|(i, _)| tracks[*i].clone()).collect();
    (
        tracks,
        models.into_iter().map(|(_, m)| m).collect::<Vec<_>>(),
    )
}
