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

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vigna_domain::GeoPoint;
use vigna_domain::map::{MapSource, MappedRow, Mesh, OccupancyGrid, TerrainGrid, VineyardMap};

use crate::cloud::PointCloud;
use crate::geom::{self, Polyline, Raster};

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

// ------------------------------------------------------------------ step 1: ground

/// A regular grid of ground heights in the cloud's local frame (relative to its offset).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundModel {
    /// Local position of cell (0, 0)'s lower-left corner.
    pub origin: [f64; 2],
    pub cell: f64,
    pub nx: usize,
    pub ny: usize,
    /// Local ground height at each cell centre.
    pub z: Vec<f32>,
    /// Points that fell in each cell.
    pub count: Vec<u32>,
}

impl GroundModel {
    /// Bilinear ground height (local) at a local position, clamped to the grid.
    #[inline]
    pub fn height(&self, x: f64, y: f64) -> f64 {
        self.height_at_cell_coords(
            (x - self.origin[0]) / self.cell,
            (y - self.origin[1]) / self.cell,
        )
    }

    /// [`Self::height`] from the position in cell units, `((x, y) - origin) / cell`, so a caller
    /// that also needs the cell ([`CellCoords::locate`]) computes it once.
    #[inline(always)]
    fn height_at_cell_coords(&self, cx: f64, cy: f64) -> f64 {
        let fx = (cx - 0.5).clamp(0.0, (self.nx - 1) as f64);
        let fy = (cy - 0.5).clamp(0.0, (self.ny - 1) as f64);
        let (x0, y0) = (fx as usize, fy as usize);
        let (x1, y1) = ((x0 + 1).min(self.nx - 1), (y0 + 1).min(self.ny - 1));
        let (tx, ty) = (fx - x0 as f64, fy - y0 as f64);
        let at = |i: usize, j: usize| self.z[j * self.nx + i] as f64;
        let s = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
        let n = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
        s * (1.0 - ty) + n * ty
    }

    #[inline]
    fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        CellCoords::new(self).locate(x, y).1
    }

    /// Per cell, the lowest and highest grid height that [`Self::height`] can interpolate from
    /// for a position inside that cell (its 3 × 3 neighbourhood). A point whose z is far enough
    /// from both is classified against the surface without interpolating.
    fn cell_bounds(&self) -> Vec<[f32; 2]> {
        let (nx, ny) = (self.nx, self.ny);
        let mut out = vec![[0f32; 2]; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let mut b = [f32::INFINITY, f32::NEG_INFINITY];
                for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
                    for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
                        let z = self.z[jj * nx + ii];
                        b[0] = b[0].min(z);
                        b[1] = b[1].max(z);
                    }
                }
                out[j * nx + i] = b;
            }
        }
        out
    }
}

/// Positions in a ground model's cell units, `((x, y) - origin) / cell`, for many points. When
/// the cell is a power of two (1 m by default) the division is a multiplication by its inverse,
/// which gives exactly the same value.
#[derive(Debug, Clone, Copy)]
struct CellCoords {
    origin: [f64; 2],
    cell: f64,
    inv: Option<f64>,
    nx: usize,
    ny: usize,
}

impl CellCoords {
    fn new(g: &GroundModel) -> Self {
        let inv = 1.0 / g.cell;
        let pow2 = g.cell.is_normal()
            && g.cell > 0.0
            && g.cell.to_bits() & ((1u64 << 52) - 1) == 0
            && inv.is_normal();
        Self {
            origin: g.origin,
            cell: g.cell,
            inv: pow2.then_some(inv),
            nx: g.nx,
            ny: g.ny,
        }
    }

    /// The position in cell units (for [`GroundModel::height_at_cell_coords`]) and the cell it
    /// falls in.
    #[inline(always)]
    fn locate(&self, x: f64, y: f64) -> ((f64, f64), Option<usize>) {
        let (fx, fy) = match self.inv {
            Some(inv) => ((x - self.origin[0]) * inv, (y - self.origin[1]) * inv),
            None => (
                (x - self.origin[0]) / self.cell,
                (y - self.origin[1]) / self.cell,
            ),
        };
        // Truncation is the floor for non-negative values.
        let k = if fx >= 0.0 && fy >= 0.0 && (fx as usize) < self.nx && (fy as usize) < self.ny {
            Some(fy as usize * self.nx + fx as usize)
        } else {
            None
        };
        ((fx, fy), k)
    }
}

/// Slack for the interpolation-free tests against [`GroundModel::cell_bounds`] (m): far above
/// the rounding of a bilinear interpolation, far below any band of the configuration.
const BOUNDS_SLACK: f64 = 1e-6;

const CHUNK: usize = 1 << 16;

fn median3x3(z: &[f32], nx: usize, ny: usize, known: &[bool]) -> Vec<f32> {
    let mut out = z.to_vec();
    let mut w: Vec<f32> = Vec::with_capacity(9);
    for j in 0..ny {
        for i in 0..nx {
            if !known[j * nx + i] {
                continue;
            }
            w.clear();
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0
                        && b >= 0
                        && (a as usize) < nx
                        && (b as usize) < ny
                        && known[b as usize * nx + a as usize]
                    {
                        w.push(z[b as usize * nx + a as usize]);
                    }
                }
            }
            w.sort_unstable_by(f32::total_cmp);
            out[j * nx + i] = w[w.len() / 2];
        }
    }
    out
}

/// Fills unknown cells from their known neighbours, ring by ring (mean of known 8-neighbours).
fn fill_holes(z: &mut [f32], known: &mut [bool], nx: usize, ny: usize) {
    loop {
        let mut changed = vec![];
        for j in 0..ny {
            for i in 0..nx {
                if known[j * nx + i] {
                    continue;
                }
                let (mut s, mut n) = (0.0f64, 0);
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (a, b) = (i as i64 + di, j as i64 + dj);
                        if a >= 0
                            && b >= 0
                            && (a as usize) < nx
                            && (b as usize) < ny
                            && known[b as usize * nx + a as usize]
                        {
                            s += z[b as usize * nx + a as usize] as f64;
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    changed.push((j * nx + i, (s / n as f64) as f32));
                }
            }
        }
        if changed.is_empty() {
            return;
        }
        for (k, v) in changed {
            z[k] = v;
            known[k] = true;
        }
    }
}

/// Step 1: the ground model over the cloud's extent.
pub fn ground_model(cloud: &PointCloud, cfg: &MapConfig) -> Result<GroundModel, MapError> {
    let pts = cloud.points();
    if pts.is_empty() {
        return Err(MapError::EmptyCloud);
    }
    let b = cloud.bounds();
    let off = cloud.offset();
    // A sparse cloud gets larger cells (at least about four points a cell), and no grid has more
    // than a million cells.
    let area = ((b.max[0] - b.min[0]) * (b.max[1] - b.min[1])).max(1e-6);
    let cell = cfg
        .ground_cell_m
        .max((4.0 * area / pts.len() as f64).sqrt())
        .max((area / 1e6).sqrt());
    let origin = [
        ((b.min[0] - off[0]) / cell).floor() * cell,
        ((b.min[1] - off[1]) / cell).floor() * cell,
    ];
    let nx = (((b.max[0] - off[0] - origin[0]) / cell).floor() as usize) + 1;
    let ny = (((b.max[1] - off[1] - origin[1]) / cell).floor() as usize) + 1;
    let cells = nx as u64 * ny as u64;
    if cells > 5_000_000 {
        return Err(MapError::TooLarge { cell, cells });
    }
    let n = nx * ny;
    let mut g = GroundModel {
        origin,
        cell,
        nx,
        ny,
        z: vec![0.0; n],
        count: vec![0; n],
    };
    let cc = CellCoords::new(&g);
    // Pass 1: per-cell minimum and count.
    let (mins, count) = pts
        .par_chunks(CHUNK)
        .fold(
            || (vec![f32::INFINITY; n], vec![0u32; n]),
            |(mut m, mut c), ch| {
                for p in ch {
                    if let Some(k) = cc.locate(p[0] as f64, p[1] as f64).1 {
                        m[k] = m[k].min(p[2]);
                        c[k] += 1;
                    }
                }
                (m, c)
            },
        )
        .reduce(
            || (vec![f32::INFINITY; n], vec![0u32; n]),
            |(mut m, mut c), (m2, c2)| {
                for k in 0..n {
                    m[k] = m[k].min(m2[k]);
                    c[k] += c2[k];
                }
                (m, c)
            },
        );
    let mut known: Vec<bool> = count.iter().map(|&c| c > 0).collect();
    let mut rough = median3x3(&mins, nx, ny, &known);
    let covered = known.clone();
    fill_holes(&mut rough, &mut known, nx, ny);
    g.z = rough.clone();
    g.count = count;
    // Pass 2: mean of the points in the band above the rough surface. The sums are fixed-point
    // (µm) integers, so the result does not depend on how the threads split the work.
    let band = cfg.ground_band_m;
    let fx = |v: f64| (v * 1e6).round() as i64;
    // The interpolated rough surface lies between the cell's bounds: most points are clearly
    // in or clearly out of the band, and only the others need the interpolation.
    let bounds = g.cell_bounds();
    let sums_i = pts
        .par_chunks(CHUNK)
        .fold(
            || vec![[0i64; 4]; n],
            |mut s, ch| {
                for p in ch {
                    let (x, y) = (p[0] as f64, p[1] as f64);
                    let (c, k) = cc.locate(x, y);
                    if let Some(k) = k {
                        let z = p[2] as f64;
                        let [lo, hi] = bounds[k];
                        let in_band = if z < lo as f64 + band - BOUNDS_SLACK {
                            true
                        } else if z >= hi as f64 + band + BOUNDS_SLACK {
                            false
                        } else {
                            z < g.height_at_cell_coords(c.0, c.1) + band
                        };
                        if in_band {
                            let e = &mut s[k];
                            e[0] += fx(x);
                            e[1] += fx(y);
                            e[2] += fx(p[2] as f64);
                            e[3] += 1;
                        }
                    }
                }
                s
            },
        )
        .reduce(
            || vec![[0i64; 4]; n],
            |mut a, b| {
                for k in 0..n {
                    for q in 0..4 {
                        a[k][q] = a[k][q].wrapping_add(b[k][q]);
                    }
                }
                a
            },
        );
    let sums: Vec<[f64; 4]> = sums_i
        .iter()
        .map(|e| {
            [
                e[0] as f64 * 1e-6,
                e[1] as f64 * 1e-6,
                e[2] as f64 * 1e-6,
                e[3] as f64,
            ]
        })
        .collect();
    drop(sums_i);
    let mut fine = vec![0f32; n];
    let mut known2 = vec![false; n];
    for j in 0..ny {
        for i in 0..nx {
            let k = j * nx + i;
            let s = sums[k];
            if s[3] < 1.0 || !covered[k] {
                continue;
            }
            let (mx, my, mz) = (s[0] / s[3], s[1] / s[3], s[2] / s[3]);
            let cx = origin[0] + (i as f64 + 0.5) * cell;
            let cy = origin[1] + (j as f64 + 0.5) * cell;
            let gx = (g.height(cx + cell, cy) - g.height(cx - cell, cy)) / (2.0 * cell);
            let gy = (g.height(cx, cy + cell) - g.height(cx, cy - cell)) / (2.0 * cell);
            fine[k] = (mz + gx * (cx - mx) + gy * (cy - my)) as f32;
            known2[k] = true;
        }
    }
    let mut z = median3x3(&fine, nx, ny, &known2);
    fill_holes(&mut z, &mut known2, nx, ny);
    g.z = z;
    Ok(g)
}

// ------------------------------------------------------------------ step 2: canopy

/// Canopy points: local x, y and the height above ground.
pub type CanopyPoints = Vec<[f32; 3]>;

/// Step 2: the points whose height above ground is within `cfg.canopy_band_m`, and (when a
/// `inside` raster in local coordinates is given) inside the parcel. Counted, then written into
/// an exactly sized vector.
pub fn canopy_points(
    cloud: &PointCloud,
    ground: &GroundModel,
    inside: Option<&Raster>,
    cfg: &MapConfig,
) -> CanopyPoints {
    let [lo, hi] = cfg.canopy_band_m;
    // The interpolated ground lies between the cell's bounds, so most points (the ground itself,
    // mostly) are rejected without interpolating.
    let bounds = ground.cell_bounds();
    let cc = CellCoords::new(ground);
    let height = |p: &[f32; 3]| -> Option<f32> {
        let (x, y) = (p[0] as f64, p[1] as f64);
        let (c, k) = cc.locate(x, y);
        let z = p[2] as f64;
        if let Some(k) = k {
            let [zlo, zhi] = bounds[k].map(f64::from);
            if z - zlo < lo - BOUNDS_SLACK || z - zhi > hi + BOUNDS_SLACK {
                return None;
            }
        }
        let h = z - ground.height_at_cell_coords(c.0, c.1);
        if h >= lo && h <= hi && inside.is_none_or(|r| r.get([x, y]) != 0) {
            Some(h as f32)
        } else {
            None
        }
    };
    let chunks: Vec<&[[f32; 3]]> = cloud.points().chunks(CHUNK).collect();
    // Pass 1 keeps one bit per point and the kept points' heights (4 bytes each, about a third
    // of the cloud), so pass 2 only copies.
    let kept: Vec<(Vec<u64>, Vec<f32>)> = chunks
        .par_iter()
        .map(|ch| {
            let mut m = vec![0u64; ch.len().div_ceil(64)];
            let mut hs = Vec::with_capacity(ch.len());
            for (i, p) in ch.iter().enumerate() {
                if let Some(h) = height(p) {
                    m[i / 64] |= 1 << (i % 64);
                    hs.push(h);
                }
            }
            hs.shrink_to_fit();
            (m, hs)
        })
        .collect();
    let total = kept.iter().map(|k| k.1.len()).sum();
    let mut out = vec![[0f32; 3]; total];
    let mut slices = Vec::with_capacity(chunks.len());
    let mut rest: &mut [[f32; 3]] = &mut out;
    for k in &kept {
        let (a, b) = rest.split_at_mut(k.1.len());
        slices.push(a);
        rest = b;
    }
    chunks
        .par_iter()
        .zip(kept.into_par_iter())
        .zip(slices.into_par_iter())
        .for_each(|((ch, (m, hs)), dst)| {
            let mut dst = dst.iter_mut().zip(hs);
            for (w, &bits) in m.iter().enumerate() {
                let mut b = bits;
                while b != 0 {
                    let i = w * 64 + b.trailing_zeros() as usize;
                    b &= b - 1;
                    if let Some(p) = ch.get(i)
                        && let Some((d, h)) = dst.next()
                    {
                        *d = [p[0], p[1], h];
                    }
                }
            }
        });
    out
}

// ------------------------------------------------------------------ step 3: orientation

/// The rows' orientation and spacing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Orientation {
    /// Radians counter-clockwise from east (local x), in [0, π).
    pub direction: f64,
    pub spacing_m: f64,
    /// Mean spectral coherence at the optimum, in [0, 1] (1: perfectly periodic).
    pub score: f64,
    #[serde(skip)]
    sin_cos: (f64, f64),
}

impl Orientation {
    pub fn new(direction: f64, spacing_m: f64, score: f64) -> Self {
        Self {
            direction,
            spacing_m,
            score,
            sin_cos: direction.sin_cos(),
        }
    }
}

struct Tile {
    pts: Vec<[f32; 2]>,
}

fn tile_points(canopy: &[[f32; 3]], cfg: &MapConfig) -> Vec<Tile> {
    let stride = canopy.len().div_ceil(cfg.orientation_points).max(1);
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in canopy.iter().step_by(stride) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let t = cfg.tile_m as f32;
    let nx = (((hi[0] - lo[0]) / t).floor() as usize) + 1;
    let ny = (((hi[1] - lo[1]) / t).floor() as usize) + 1;
    let mut tiles: Vec<Tile> = (0..nx * ny).map(|_| Tile { pts: vec![] }).collect();
    for p in canopy.iter().step_by(stride) {
        let i = (((p[0] - lo[0]) / t) as usize).min(nx - 1);
        let j = (((p[1] - lo[1]) / t) as usize).min(ny - 1);
        tiles[j * nx + i].pts.push([p[0], p[1]]);
    }
    tiles.retain(|t| t.pts.len() >= 30);
    tiles
}

/// Mean over tiles of the normalised power |Σ e^{2πi v/P}|² / n² of the points' projections v on
/// the normal of direction `theta`, for each period in `periods`.
fn spectrum(tiles: &[Tile], theta: f64, periods: &[f64]) -> Vec<f64> {
    let (s, c) = theta.sin_cos();
    let bw = 0.1f64;
    let mut acc = vec![0.0f64; periods.len()];
    let mut hist: Vec<f32> = Vec::new();
    for t in tiles {
        let vs: Vec<f64> = t
            .pts
            .iter()
            .map(|p| -(p[0] as f64) * s + p[1] as f64 * c)
            .collect();
        let vmin = vs.iter().copied().fold(f64::INFINITY, f64::min);
        let vmax = vs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let nb = ((vmax - vmin) / bw) as usize + 1;
        hist.clear();
        hist.resize(nb, 0.0);
        for v in &vs {
            hist[((v - vmin) / bw) as usize] += 1.0;
        }
        let n = vs.len() as f64;
        for (j, &per) in periods.iter().enumerate() {
            let w = std::f64::consts::TAU * bw / per;
            // Rotating phasor: e^{iwb} by complex multiplication (no trig in the inner loop).
            let (ws, wc) = w.sin_cos();
            let (mut re, mut im) = (0.0f64, 0.0f64);
            let (mut pr, mut pi) = (1.0f64, 0.0f64);
            for &h in &hist {
                if h != 0.0 {
                    re += h as f64 * pr;
                    im += h as f64 * pi;
                }
                let npr = pr * wc - pi * ws;
                pi = pr * ws + pi * wc;
                pr = npr;
            }
            acc[j] += (re * re + im * im) / (n * n);
        }
    }
    let nt = tiles.len().max(1) as f64;
    acc.iter().map(|a| a / nt).collect()
}

/// Step 3: orientation and spacing, without supervision. `None` when the canopy shows no
/// periodic structure (fewer than 30 points in every tile, or no spectral peak).
pub fn row_orientation(canopy: &[[f32; 3]], cfg: &MapConfig) -> Option<Orientation> {
    let tiles = tile_points(canopy, cfg);
    if tiles.is_empty() {
        return None;
    }
    let [pmin, pmax] = cfg.spacing_range_m;
    let mut periods = vec![];
    let mut p = pmin;
    while p <= pmax {
        periods.push(p);
        p *= 1.015;
    }
    let eval = |thetas: &[f64], periods: &[f64]| -> (f64, f64, f64) {
        thetas
            .par_iter()
            .map(|&th| {
                let sp = spectrum(&tiles, th, periods);
                let (j, v) = sp
                    .iter()
                    .enumerate()
                    .fold((0, -1.0), |b, (j, &v)| if v > b.1 { (j, v) } else { b });
                (th, periods[j], v)
            })
            .reduce(
                || (0.0, 0.0, -1.0),
                |a, b| {
                    if b.2 > a.2 || (b.2 == a.2 && b.0 < a.0) {
                        b
                    } else {
                        a
                    }
                },
            )
    };
    let coarse_p: Vec<f64> = periods.iter().copied().step_by(3).collect();
    let coarse: Vec<f64> = (0..60).map(|k| (k as f64 * 3.0).to_radians()).collect();
    let (th, _, _) = eval(&coarse, &coarse_p);
    let (_, per0, _) = eval(&[th], &periods);
    let near_p: Vec<f64> = (-10..=10).map(|k| per0 * (1.0 + k as f64 * 0.01)).collect();
    let fine: Vec<f64> = (-12..=12)
        .map(|k| (th + (k as f64 * 0.25).to_radians()).rem_euclid(std::f64::consts::PI))
        .collect();
    let (th, per, _) = eval(&fine, &near_p);
    let fine_p: Vec<f64> = (-10..=10).map(|k| per * (1.0 + k as f64 * 0.002)).collect();
    let finer: Vec<f64> = (-5..=5)
        .map(|k| (th + (k as f64 * 0.05).to_radians()).rem_euclid(std::f64::consts::PI))
        .collect();
    let (th, mut per, score) = eval(&finer, &fine_p);
    // A strong harmonic can beat the fundamental; prefer the longest period whose multiple is
    // nearly as coherent.
    for m in [3.0, 2.0] {
        let q = per * m;
        if q <= pmax * 1.01 {
            let sp = spectrum(&tiles, th, &[q * 0.99, q, q * 1.01]);
            if sp.iter().copied().fold(0.0, f64::max) >= 0.5 * score {
                per = q;
                break;
            }
        }
    }
    if score < 0.02 {
        return None;
    }
    Some(Orientation::new(th, per, score))
}

// ------------------------------------------------------------------ step 4: rows

/// A detected row as a track in the (u along, v across) frame of the orientation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowTrack {
    /// (u, v) nodes at slice centres, increasing u.
    pub nodes: Vec<[f64; 2]>,
    /// True when the track was bridged across a part the survey did not cover.
    pub through_hole: bool,
}

impl RowTrack {
    /// The track's v at `u`, linear between nodes, constant beyond.
    pub fn v_at(&self, u: f64) -> f64 {
        let n = &self.nodes;
        if n.len() == 1 || u <= n[0][0] {
            return n[0][1];
        }
        if u >= n[n.len() - 1][0] {
            return n[n.len() - 1][1];
        }
        // Nodes are usually at every slice centre: index directly, search otherwise.
        let step = n[1][0] - n[0][0];
        let guess = if step > 0.0 {
            (((u - n[0][0]) / step) as usize).min(n.len() - 2)
        } else {
            0
        };
        let k = if n[guess][0] <= u && u <= n[guess + 1][0] {
            guess + 1
        } else {
            n.partition_point(|q| q[0] < u).max(1)
        };
        let (a, b) = (n[k - 1], n[k]);
        let t = (u - a[0]) / (b[0] - a[0]).max(1e-9);
        a[1] + t * (b[1] - a[1])
    }

    pub fn mean_v(&self) -> f64 {
        self.nodes.iter().map(|n| n[1]).sum::<f64>() / self.nodes.len() as f64
    }
}

/// [`RowTrack::v_at`] for many positions, the same value with one division instead of two:
/// where `u` lies strictly inside a segment of increasing nodes that segment is the only one
/// `v_at` can interpolate on, so it is found by a multiplication and checked; anything else
/// (ends, a position on a node, nodes out of order) goes to `v_at` itself.
struct TrackEval<'a> {
    track: &'a RowTrack,
    /// 1 / the first node step; `None` disables the fast path.
    inv_step: Option<f64>,
}

impl<'a> TrackEval<'a> {
    fn new(track: &'a RowTrack) -> Self {
        let n = &track.nodes;
        let sorted = n.windows(2).all(|w| w[0][0] < w[1][0]);
        let inv_step = (n.len() >= 2 && sorted)
            .then(|| 1.0 / (n[1][0] - n[0][0]))
            .filter(|i| i.is_finite() && *i > 0.0);
        Self { track, inv_step }
    }

    #[inline(always)]
    fn v_at(&self, u: f64) -> f64 {
        let n = &self.track.nodes;
        if let Some(inv) = self.inv_step
            && u > n[0][0]
            && u < n[n.len() - 1][0]
        {
            let g = (((u - n[0][0]) * inv) as usize).min(n.len() - 2);
            let (a, b) = (n[g], n[g + 1]);
            if a[0] < u && u < b[0] {
                let t = (u - a[0]) / (b[0] - a[0]).max(1e-9);
                return a[1] + t * (b[1] - a[1]);
            }
        }
        self.track.v_at(u)
    }
}

#[inline]
fn to_uv(o: &Orientation, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = o.sin_cos;
    (x * c + y * s, -x * s + y * c)
}

#[inline]
fn from_uv(o: &Orientation, u: f64, v: f64) -> [f64; 2] {
    let (s, c) = o.sin_cos;
    [u * c - v * s, u * s + v * c]
}

/// Step 4a: rows as tracks of across-row histogram peaks from slice to slice. `covered(x, y)`
/// says whether the survey saw a local position (bridging holes); empty when no rows are found.
pub fn detect_rows(
    canopy: &[[f32; 3]],
    o: &Orientation,
    covered: &dyn Fn(f64, f64) -> bool,
    cfg: &MapConfig,
) -> Vec<RowTrack> {
    if canopy.is_empty() {
        return vec![];
    }
    let (mut ulo, mut uhi, mut vlo, mut vhi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in canopy {
        let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
        ulo = ulo.min(u);
        uhi = uhi.max(u);
        vlo = vlo.min(v);
        vhi = vhi.max(v);
    }
    let bw = 0.05;
    let ns = ((uhi - ulo) / cfg.slice_m).floor() as usize + 1;
    let nb = ((vhi - vlo) / bw).floor() as usize + 1;
    if (ns as u64) * (nb as u64) > 200_000_000 {
        return vec![];
    }
    let hist = canopy
        .par_chunks(CHUNK)
        .fold(
            || vec![0u32; ns * nb],
            |mut h, ch| {
                for p in ch {
                    let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
                    let si = (((u - ulo) / cfg.slice_m) as usize).min(ns - 1);
                    let bi = (((v - vlo) / bw) as usize).min(nb - 1);
                    h[si * nb + bi] += 1;
                }
                h
            },
        )
        .reduce(
            || vec![0u32; ns * nb],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        );
    // Gaussian smoothing across with σ = 0.12 P (merges a canopy's two side walls into one peak
    // at its centre), then local maxima within ±0.3 P.
    let sig = (0.12 * o.spacing_m / bw).max(1.0);
    let half = (3.0 * sig).ceil() as i64;
    let kern: Vec<f64> = (-half..=half)
        .map(|k| (-(k as f64).powi(2) / (2.0 * sig * sig)).exp())
        .collect();
    let win = ((0.3 * o.spacing_m / bw) as usize).max(1);
    let mut peaks: Vec<Vec<(f64, f64)>> = vec![vec![]; ns];
    let mut all_vals = vec![];
    for (si, slot) in peaks.iter_mut().enumerate() {
        let row = &hist[si * nb..(si + 1) * nb];
        let sm: Vec<f64> = (0..nb)
            .map(|b| {
                let mut s = 0.0;
                for (k, w) in kern.iter().enumerate() {
                    let q = b as i64 + k as i64 - half;
                    if q >= 0 && (q as usize) < nb {
                        s += w * row[q as usize] as f64;
                    }
                }
                s
            })
            .collect();
        for b in 0..nb {
            let v = sm[b];
            if v <= 0.0 {
                continue;
            }
            let a0 = b.saturating_sub(win);
            let a1 = (b + win).min(nb - 1);
            // Strict maximum to the left, non-strict to the right: one peak per plateau.
            if (a0..b).all(|q| sm[q] < v) && (b + 1..=a1).all(|q| sm[q] <= v) {
                let (l, r) = (
                    if b > 0 { sm[b - 1] } else { v },
                    if b + 1 < nb { sm[b + 1] } else { v },
                );
                let den = l - 2.0 * v + r;
                let off = if den < 0.0 {
                    (0.5 * (l - r) / den).clamp(-0.5, 0.5)
                } else {
                    0.0
                };
                slot.push((vlo + (b as f64 + 0.5 + off) * bw, v));
                all_vals.push(v);
            }
        }
    }
    if all_vals.is_empty() {
        return vec![];
    }
    all_vals.sort_by(f64::total_cmp);
    let ref_val = all_vals[(all_vals.len() as f64 * 0.9) as usize];
    let thr = 0.2 * ref_val;
    // Link peaks into tracks.
    struct Chain {
        nodes: Vec<[f64; 2]>,
        last_slice: usize,
    }
    let tol = 0.3 * o.spacing_m;
    let max_gap_slices = (cfg.max_gap_m / cfg.slice_m).ceil() as usize + 1;
    let mut active: Vec<Chain> = vec![];
    let mut done: Vec<Chain> = vec![];
    for (si, slot) in peaks.iter().enumerate() {
        let uc = ulo + (si as f64 + 0.5) * cfg.slice_m;
        let mut cands: Vec<(f64, usize, usize)> = vec![];
        let strong: Vec<(f64, f64)> = slot.iter().copied().filter(|p| p.1 >= thr).collect();
        for (pi, &(v, _)) in strong.iter().enumerate() {
            for (ci, ch) in active.iter().enumerate() {
                let last = ch.nodes[ch.nodes.len() - 1];
                let pred = if ch.nodes.len() >= 2 {
                    let prev = ch.nodes[ch.nodes.len() - 2];
                    let slope =
                        ((last[1] - prev[1]) / (last[0] - prev[0]).max(1e-9)).clamp(-0.1, 0.1);
                    last[1] + slope * (uc - last[0])
                } else {
                    last[1]
                };
                let d = (v - pred).abs();
                if d < tol {
                    cands.push((d, pi, ci));
                }
            }
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut used_p = vec![false; strong.len()];
        let mut used_c = vec![false; active.len()];
        for (_, pi, ci) in cands {
            if used_p[pi] || used_c[ci] {
                continue;
            }
            used_p[pi] = true;
            used_c[ci] = true;
            active[ci].nodes.push([uc, strong[pi].0]);
            active[ci].last_slice = si;
        }
        for (pi, &(v, _)) in strong.iter().enumerate() {
            if !used_p[pi] {
                active.push(Chain {
                    nodes: vec![[uc, v]],
                    last_slice: si,
                });
            }
        }
        let (keep, old): (Vec<Chain>, Vec<Chain>) = active
            .into_iter()
            .partition(|c| si - c.last_slice <= max_gap_slices);
        active = keep;
        done.extend(old);
    }
    done.extend(active);
    let mut tracks: Vec<RowTrack> = done
        .into_iter()
        .map(|c| RowTrack {
            nodes: c.nodes,
            through_hole: false,
        })
        .collect();
    // Bridge tracks across survey holes: a track that ends where the next collinear one starts,
    // with the stretch between them mostly unobserved.
    tracks.sort_by(|a, b| a.nodes[0][0].total_cmp(&b.nodes[0][0]));
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for i in 0..tracks.len() {
            for j in 0..tracks.len() {
                if i == j {
                    continue;
                }
                let (a_end, b_start) = (
                    tracks[i].nodes[tracks[i].nodes.len() - 1],
                    tracks[j].nodes[0],
                );
                if b_start[0] <= a_end[0] || (b_start[1] - a_end[1]).abs() > tol {
                    continue;
                }
                let gap = b_start[0] - a_end[0];
                let steps = (gap / 1.0).ceil() as usize;
                let unseen = (1..steps)
                    .filter(|&k| {
                        let t = k as f64 / steps as f64;
                        let (u, v) = (a_end[0] + t * gap, a_end[1] + t * (b_start[1] - a_end[1]));
                        let xy = from_uv(o, u, v);
                        !covered(xy[0], xy[1])
                    })
                    .count();
                if steps > 1 && unseen as f64 >= 0.5 * (steps - 1) as f64 {
                    let b = tracks.remove(j);
                    let i = if j < i { i - 1 } else { i };
                    tracks[i].nodes.extend(b.nodes);
                    tracks[i].through_hole = true;
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    tracks.retain(|t| {
        t.nodes.len() >= 2
            && t.nodes[t.nodes.len() - 1][0] - t.nodes[0][0] + cfg.slice_m >= cfg.min_row_length_m
    });
    // Nodes at every slice centre (gaps interpolated), for direct indexing in `v_at`.
    for t in &mut tracks {
        let mut dense = vec![t.nodes[0]];
        for w in t.nodes.windows(2) {
            let k = ((w[1][0] - w[0][0]) / cfg.slice_m).round() as usize;
            for q in 1..k {
                let f = q as f64 / k as f64;
                dense.push([
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                ]);
            }
            dense.push(w[1]);
        }
        t.nodes = dense;
    }
    // Flag the tracks that cross ground the survey did not see.
    for t in &mut tracks {
        let (u0, u1) = (t.nodes[0][0], t.nodes[t.nodes.len() - 1][0]);
        let steps = (u1 - u0).ceil() as usize;
        let hole = (0..=steps).any(|k| {
            let u = u0 + k as f64;
            let xy = from_uv(o, u, t.v_at(u));
            !covered(xy[0], xy[1])
        });
        t.through_hole |= hole;
    }
    tracks.sort_by(|a, b| a.mean_v().total_cmp(&b.mean_v()));
    tracks
}

/// Step 4b: each canopy point's row (index into `tracks`), `u32::MAX` when none is within 0.45
/// spacing across or the point lies beyond a row's ends by more than a slice.
pub fn assign_points(
    canopy: &[[f32; 3]],
    o: &Orientation,
    tracks: &[RowTrack],
    cfg: &MapConfig,
) -> Vec<u32> {
    let lim = 0.45 * o.spacing_m;
    let ext: Vec<(f64, f64)> = tracks
        .iter()
        .map(|t| {
            (
                t.nodes[0][0] - cfg.slice_m,
                t.nodes[t.nodes.len() - 1][0] + cfg.slice_m,
            )
        })
        .collect();
    let mean_v: Vec<f64> = tracks.iter().map(|t| t.mean_v()).collect();
    let evals: Vec<TrackEval> = tracks.iter().map(TrackEval::new).collect();
    // How far any track strays from its mean across (curvature), to bound the candidates.
    let stray = tracks
        .iter()
        .zip(&mean_v)
        .map(|(t, m)| t.nodes.iter().map(|n| (n[1] - m).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    let window = lim + stray;
    // Tracks are sorted by mean v; only those near v can match. The first candidate,
    // `mean_v.partition_point(|&m| m < w)` for w = v − window, from a table over w (a hint)
    // corrected by a short scan, instead of a binary search per point.
    let (w0, bw) = (mean_v.first().copied().unwrap_or(0.0), 0.25);
    let nt = mean_v
        .last()
        .map_or(0.0, |&l| ((l - w0) / bw).floor() + 2.0)
        .clamp(1.0, 1e6) as usize;
    let first_table: Vec<usize> = (0..nt)
        .map(|b| mean_v.partition_point(|&m| m < w0 + b as f64 * bw))
        .collect();
    let all_finite = mean_v.iter().all(|m| m.is_finite());
    let first_candidate = |w: f64| -> usize {
        if !(all_finite && w.is_finite()) {
            return mean_v.partition_point(|&m| m < w);
        }
        let b = (((w - w0) / bw).max(0.0) as usize).min(nt - 1);
        let mut lo = first_table[b];
        while lo > 0 && mean_v[lo - 1] >= w {
            lo -= 1;
        }
        while lo < mean_v.len() && mean_v[lo] < w {
            lo += 1;
        }
        lo
    };
    canopy
        .par_iter()
        .map(|p| {
            let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
            let lo = first_candidate(v - window);
            let mut best = (lim, u32::MAX);
            for (k, t) in evals.iter().enumerate().skip(lo) {
                if mean_v[k] > v + window {
                    break;
                }
                if u < ext[k].0 || u > ext[k].1 {
                    continue;
                }
                let d = (v - t.v_at(u)).abs();
                if d < best.0 {
                    best = (d, k as u32);
                }
            }
            best.1
        })
        .collect()
}

/// Groups `points` by `keys` in place (American flag sort: one counting pass, then cycles of
/// swaps), so no second copy of the canopy is needed. Keys ≥ `n` (unassigned) go last. Returns
/// each key's range.
pub fn group_in_place(
    points: &mut [[f32; 3]],
    keys: &mut [u32],
    n: usize,
) -> Vec<std::ops::Range<usize>> {
    let b = |k: u32| (k as usize).min(n);
    let mut count = vec![0usize; n + 1];
    for &k in keys.iter() {
        count[b(k)] += 1;
    }
    let mut start = vec![0usize; n + 2];
    for i in 0..=n {
        start[i + 1] = start[i] + count[i];
    }
    let mut next = start.clone();
    for bucket in 0..=n {
        while next[bucket] < start[bucket + 1] {
            let i = next[bucket];
            let kb = b(keys[i]);
            if kb == bucket {
                next[bucket] += 1;
            } else {
                let j = next[kb];
                keys.swap(i, j);
                points.swap(i, j);
                next[kb] += 1;
            }
        }
    }
    (0..n).map(|i| start[i]..start[i + 1]).collect()
}

/// One row's model before it goes into the map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowModel {
    /// Centre line from the low-u end to the high-u end, local x, y.
    pub centerline: Vec<[f64; 2]>,
    pub ends: [[f64; 2]; 2],
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub volume_m3: f64,
    /// Fraction of the row's length in sections without canopy.
    pub gap_fraction: f64,
    /// Mesh with local x, y and z (the caller adds the offset).
    pub mesh_vertices: Vec<[f64; 3]>,
    pub mesh_triangles: Vec<[u32; 3]>,
    /// The cross-section polygons as (u, [(d across, h above ground)]), for plots and tests.
    pub sections: Vec<(f64, Vec<[f64; 2]>)>,
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f64::total_cmp);
    *x
}

/// Noise filter before the hull: in each of 8 directions, the points within `band` of the
/// outermost projection are taken as that side's surface, and everything beyond their median is
/// dropped. A flat face (canopy top, side wall) ends at its mean surface instead of at its noise
/// envelope, whatever the density; a corner is cut by about `band` / 2. The kept points are
/// moved to the front of `pts`, in their order; returns how many.
fn trim_section(pts: &mut [[f64; 2]], band: f64) -> usize {
    if band <= 0.0 || pts.len() < 20 {
        return pts.len();
    }
    let dirs: [(f64, f64); 8] =
        std::array::from_fn(|k| (k as f64 * std::f64::consts::FRAC_PI_4).sin_cos());
    // All 8 maxima in one pass (each folded over the points in order, as before).
    // (Branch-free; NaN projections are skipped as `f64::max` skips them, and which zero a zero
    // maximum is does not matter: only `max - band` is used.)
    let mut max = [f64::NEG_INFINITY; 8];
    for p in pts.iter() {
        for (m, &(s, c)) in max.iter_mut().zip(&dirs) {
            let v = p[0] * c + p[1] * s;
            *m = if v > *m { v } else { *m };
        }
    }
    let mut lims = [0.0f64; 8];
    let mut proj: Vec<f64> = vec![0.0; pts.len()];
    for (k, lim) in lims.iter_mut().enumerate() {
        let (s, c) = dirs[k];
        let lo = max[k] - band;
        // The projections within the band, in the points' order, without a branch per point.
        let mut n = 0;
        for p in pts.iter() {
            let v = p[0] * c + p[1] * s;
            proj[n] = v;
            n += (v >= lo) as usize;
        }
        *lim = quantile(&mut proj[..n], 0.5);
    }
    let mut n = 0;
    for i in 0..pts.len() {
        let p = pts[i];
        if lims.iter().zip(&dirs).fold(true, |ok, (&lim, &(s, c))| {
            ok & (p[0] * c + p[1] * s <= lim + 1e-12)
        }) {
            pts[n] = p;
            n += 1;
        }
    }
    n
}

/// Sorts points in the order [`geom::convex_hull`] sorts them (x, then y, both by
/// `f64::total_cmp`; a total order, so the result is unique), so the hull's own sort finds them
/// sorted: a counting sort into buckets by x (the bucket is monotone in x, so the buckets come
/// in order), then each bucket sorted on its own.
fn sort_like_hull(pts: &mut [[f64; 2]], scratch: &mut Vec<[f64; 2]>, count: &mut Vec<usize>) {
    let cmp = |a: &[f64; 2], b: &[f64; 2]| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1]));
    let n = pts.len();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut finite = true;
    for p in pts.iter() {
        finite &= p[0].is_finite() && p[1].is_finite();
        lo = lo.min(p[0]);
        hi = hi.max(p[0]);
    }
    let scale = n as f64 / (hi - lo);
    if !(n >= 32 && finite && scale.is_finite() && scale > 0.0) {
        pts.sort_unstable_by(cmp);
        return;
    }
    let bucket = |x: f64| (((x - lo) * scale) as usize).min(n - 1);
    count.clear();
    count.resize(n + 1, 0);
    for p in pts.iter() {
        count[bucket(p[0]) + 1] += 1;
    }
    for k in 0..n {
        count[k + 1] += count[k];
    }
    scratch.clear();
    scratch.resize(n, [0.0; 2]);
    for p in pts.iter() {
        let b = bucket(p[0]);
        scratch[count[b]] = *p;
        count[b] += 1;
    }
    pts.copy_from_slice(scratch);
    // Now count[b] is the end of bucket b.
    let mut start = 0;
    for &end in &count[..n] {
        let run = &mut pts[start..end];
        if run.len() > 16 {
            run.sort_unstable_by(cmp);
        } else {
            for i in 1..run.len() {
                let x = run[i];
                let mut j = i;
                while j > 0 && cmp(&x, &run[j - 1]).is_lt() {
                    run[j] = run[j - 1];
                    j -= 1;
                }
                run[j] = x;
            }
        }
        start = end;
    }
}

/// Step 4c: a row's centre line, ends and eq.-21 mesh from its points (local x, y, height above
/// ground). `None` when it has too few points.
pub fn row_model(
    points: &[[f32; 3]],
    track: &RowTrack,
    o: &Orientation,
    ground: &GroundModel,
    cfg: &MapConfig,
) -> Option<RowModel> {
    if points.len() < 3 * cfg.min_section_points {
        return None;
    }
    // u, v, height, and the track's v at u (used twice below), and the extent in u.
    let tv = TrackEval::new(track);
    let mut uvh: Vec<[f64; 4]> = Vec::with_capacity(points.len());
    let (mut umin0, mut umax0) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
        uvh.push([u, v, p[2] as f64, tv.v_at(u)]);
        umin0 = umin0.min(u);
        umax0 = umax0.max(u);
    }
    // 1 m bins along the row: counts and mean across-row position.
    let nbins = ((umax0 - umin0).floor() as usize) + 1;
    let mut bins = vec![(0usize, 0.0f64); nbins];
    for p in &uvh {
        let b = ((p[0] - umin0) as usize).min(nbins - 1);
        bins[b].0 += 1;
        bins[b].1 += p[1] - p[3];
    }
    let mut nonzero: Vec<f64> = bins
        .iter()
        .filter(|b| b.0 > 0)
        .map(|b| b.0 as f64)
        .collect();
    let med = quantile(&mut nonzero, 0.5);
    let strong = |b: &(usize, f64)| b.0 as f64 >= 0.05 * med && b.0 >= 3;
    let first = bins.iter().position(strong)?;
    let last = bins.iter().rposition(strong)?;
    let (ua, ub) = (umin0 + first as f64, umin0 + last as f64 + 1.0);
    let (mut umin, mut umax) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &uvh {
        if p[0] >= ua {
            umin = umin.min(p[0]);
        }
        if p[0] <= ub {
            umax = umax.max(p[0]);
        }
    }
    if umax.partial_cmp(&umin) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Centre offset per bin, smoothed over ±2 bins (missing bins skipped).
    let off: Vec<Option<f64>> = bins
        .iter()
        .map(|b| {
            if b.0 >= 3 {
                Some(b.1 / b.0 as f64)
            } else {
                None
            }
        })
        .collect();
    let mut sm: Vec<Option<f64>> = (first..=last)
        .map(|i| {
            let (mut s, mut n) = (0.0, 0);
            for x in off[i.saturating_sub(2)..=(i + 2).min(nbins - 1)]
                .iter()
                .flatten()
            {
                s += x;
                n += 1;
            }
            if off[i].is_some() && n > 0 {
                Some(s / n as f64)
            } else {
                None
            }
        })
        .collect();
    // Bins without points take the nearest known offsets (linearly between them).
    let known: Vec<usize> = (0..sm.len()).filter(|&i| sm[i].is_some()).collect();
    if known.is_empty() {
        return None;
    }
    for i in 0..sm.len() {
        if sm[i].is_none() {
            let k = known.partition_point(|&j| j < i);
            let v = match (k.checked_sub(1).map(|a| known[a]), known.get(k)) {
                (Some(a), Some(&b)) => {
                    let (va, vb) = (sm[a].unwrap_or(0.0), sm[b].unwrap_or(0.0));
                    va + (i - a) as f64 / (b - a) as f64 * (vb - va)
                }
                (Some(a), None) => sm[a].unwrap_or(0.0),
                (None, Some(&b)) => sm[b].unwrap_or(0.0),
                (None, None) => 0.0,
            };
            sm[i] = Some(v);
        }
    }
    let sm: Vec<f64> = sm.into_iter().map(|v| v.unwrap_or(0.0)).collect();
    let sm0 = umin0 + first as f64 + 0.5;
    // The centre's offset from the track at u.
    let center_corr = |u: f64| -> f64 {
        let f = (u - sm0).clamp(0.0, (sm.len() - 1) as f64);
        let k = (f as usize).min(sm.len().saturating_sub(2));
        if sm.len() == 1 {
            sm[0]
        } else {
            sm[k] + (f - k as f64) * (sm[k + 1] - sm[k])
        }
    };
    let center_v = |u: f64| -> f64 { track.v_at(u) + center_corr(u) };
    // Centre line every ≤ 2 m.
    let npieces = ((umax - umin) / 2.0).ceil().max(1.0) as usize;
    let centerline: Vec<[f64; 2]> = (0..=npieces)
        .map(|k| {
            let u = umin + (umax - umin) * k as f64 / npieces as f64;
            from_uv(o, u, center_v(u))
        })
        .collect();
    let length_m = geom::polyline_len(&centerline);
    let ends = [centerline[0], centerline[centerline.len() - 1]];
    // Cross-sections.
    let ds = cfg.section_m;
    let nsec = ((umax - umin) / ds).ceil().max(1.0) as usize;
    // The sections' points in one buffer, counted first (no reallocation), each section's in
    // the points' order.
    let mut sec_start = vec![0usize; nsec + 1];
    let mut su: Vec<(f64, f64)> = vec![(f64::INFINITY, f64::NEG_INFINITY); nsec];
    // Each point's section (u32::MAX outside [umin, umax]), computed once.
    let sec_of: Vec<u32> = uvh
        .iter()
        .map(|p| {
            if p[0] < umin || p[0] > umax {
                return u32::MAX;
            }
            let k = (((p[0] - umin) / ds) as usize).min(nsec - 1);
            sec_start[k + 1] += 1;
            su[k].0 = su[k].0.min(p[0]);
            su[k].1 = su[k].1.max(p[0]);
            k as u32
        })
        .collect();
    for k in 0..nsec {
        sec_start[k + 1] += sec_start[k];
    }
    let mut buf: Vec<[f64; 2]> = vec![[0.0; 2]; sec_start[nsec]];
    let mut next = sec_start[..nsec].to_vec();
    for (p, &k) in uvh.iter().zip(&sec_of) {
        if k == u32::MAX {
            continue;
        }
        let k = k as usize;
        buf[next[k]] = [p[1] - (p[3] + center_corr(p[0])), p[2]];
        next[k] += 1;
    }
    drop(next);
    drop(sec_of);
    drop(uvh);
    let mut secs: Vec<&mut [[f64; 2]]> = Vec::with_capacity(nsec);
    let mut rest: &mut [[f64; 2]] = &mut buf;
    for k in 0..nsec {
        let (a, b) = std::mem::take(&mut rest).split_at_mut(sec_start[k + 1] - sec_start[k]);
        secs.push(a);
        rest = b;
    }
    let c = cfg.cgon_vertices;
    let polys: Vec<Vec<[f64; 2]>> = secs
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(scratch, count), pts| {
                if pts.len() < cfg.min_section_points {
                    return vec![];
                }
                let n = trim_section(pts, cfg.surface_band_m);
                let pts = &mut pts[..n];
                sort_like_hull(pts, scratch, count);
                geom::enclosing_cgon(pts, c)
            },
        )
        .collect();
    drop(buf);
    let mut sections: Vec<(f64, Vec<[f64; 2]>)> = vec![];
    let mut mesh_vertices: Vec<[f64; 3]> = vec![];
    let mut mesh_triangles: Vec<[u32; 3]> = vec![];
    let mut volume = 0.0;
    let mut empty = 0usize;
    let mut k = 0;
    let vertex = |u: f64, q: [f64; 2]| -> [f64; 3] {
        let xy = from_uv(o, u, center_v(u) + q[0]);
        [xy[0], xy[1], ground.height(xy[0], xy[1]) + q[1]]
    };
    while k < nsec {
        if polys[k].is_empty() {
            empty += 1;
            k += 1;
            continue;
        }
        let start = k;
        while k < nsec && !polys[k].is_empty() {
            k += 1;
        }
        let end = k; // exclusive
        let us: Vec<f64> = (start..end)
            .map(|i| {
                if i == start {
                    su[i].0
                } else if i + 1 == end {
                    su[i].1
                } else {
                    umin + (i as f64 + 0.5) * ds
                }
            })
            .collect();
        let areas: Vec<f64> = (start..end).map(|i| geom::area(&polys[i])).collect();
        if end - start == 1 {
            volume += areas[0] * (su[start].1 - su[start].0).max(ds * 0.5);
        } else {
            for i in 0..end - start - 1 {
                volume += (us[i + 1] - us[i]) * (areas[i] + areas[i + 1]) / 2.0;
            }
        }
        let base = mesh_vertices.len() as u32;
        for (i, sec) in (start..end).enumerate() {
            for q in &polys[sec] {
                mesh_vertices.push(vertex(us[i], *q));
            }
            sections.push((us[i], polys[sec].clone()));
        }
        let cc = c as u32;
        let nstrip = (end - start) as u32;
        // End caps (fans), the start one facing backwards.
        for t in 1..cc - 1 {
            mesh_triangles.push([base, base + t + 1, base + t]);
            let l = base + (nstrip - 1) * cc;
            mesh_triangles.push([l, l + t, l + t + 1]);
        }
        for s in 0..nstrip - 1 {
            let a = base + s * cc;
            let b = a + cc;
            for i in 0..cc {
                let j = (i + 1) % cc;
                mesh_triangles.push([a + i, a + j, b + j]);
                mesh_triangles.push([a + i, b + j, b + i]);
            }
        }
    }
    if sections.is_empty() {
        return None;
    }
    let mut widths: Vec<f64> = sections
        .iter()
        .map(|(_, p)| {
            p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max)
                - p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut tops: Vec<f64> = sections
        .iter()
        .map(|(_, p)| p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max))
        .collect();
    Some(RowModel {
        centerline,
        ends,
        length_m,
        width_m: quantile(&mut widths, 0.5),
        height_m: quantile(&mut tops, 0.5),
        volume_m3: volume,
        gap_fraction: empty as f64 / nsec as f64,
        mesh_vertices,
        mesh_triangles,
        sections,
    })
}

// ------------------------------------------------------------------ step 5: occupancy grid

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
            if !keep(r.data[k]) && geom::seg_dist(r.center(i, j), a, b) <= rad {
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
    let mut warnings = vec![];
    let mut virtual_obstacles = vec![];
    // Per end side, per row: (end point, crossing, boundary edge, parameter along the edge).
    let mut hits: [Vec<Option<EndHit>>; 2] = [vec![], vec![]];
    for (ri, (line, _)) in rows.iter().enumerate() {
        let pl = Polyline::new(line);
        let len = pl.length();
        for side in 0..2 {
            let (e, inner) = if side == 0 {
                (line[0], pl.at(len.min(2.0)).0)
            } else {
                (line[line.len() - 1], pl.at((len - 2.0).max(0.0)).0)
            };
            let d = [e[0] - inner[0], e[1] - inner[1]];
            let n = d[0].hypot(d[1]);
            let hit = if n > 1e-9 {
                let d = [d[0] / n, d[1] / n];
                geom::ray_polygon(e, d, boundary)
                    .map(|(t, edge)| (e, [e[0] + t * d[0], e[1] + t * d[1]], edge))
            } else {
                None
            };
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
    let mut turning_areas = vec![];
    let nb = boundary.len();
    for side_hits in &hits {
        for w in side_hits.windows(2) {
            let (Some((e1, g1, a)), Some((e2, g2, b))) = (w[0], w[1]) else {
                continue;
            };
            // Walk the boundary from g1 to g2 both ways, keep the shorter.
            let walk = |forward: bool| -> (Vec<[f64; 2]>, f64) {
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
                (v, geom::polyline_len(&pts))
            };
            let (f, lf) = walk(true);
            let (bw, lb) = walk(false);
            let mid = if lf <= lb { f } else { bw };
            let mut poly = vec![e1, g1];
            poly.extend(mid);
            poly.push(g2);
            poly.push(e2);
            poly.dedup();
            let ar = geom::area(&poly);
            if ar.abs() < 1e-6 {
                continue;
            }
            if ar < 0.0 {
                poly.reverse();
            }
            turning_areas.push(poly);
        }
    }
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

// ------------------------------------------------------------------ step 6: the map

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
    let boundary: Vec<[f64; 2]> = match boundary {
        Some(b) => vigna_domain::polygon::validate_simple_polygon(b)
            .map_err(|e| MapError::BadBoundary(e.to_string()))?,
        None => {
            let b = boundary_from_cloud(&ground, off);
            vigna_domain::polygon::validate_simple_polygon(&b)
                .map_err(|e| MapError::BadBoundary(format!("from the cloud: {e}")))?
        }
    };
    let local_boundary: Vec<[f64; 2]> = boundary
        .iter()
        .map(|p| [p[0] - off[0], p[1] - off[1]])
        .collect();
    // Ground cells inside the boundary, and how many saw points.
    let mut inside_cells = Raster {
        origin: ground.origin,
        cell: ground.cell,
        nx: ground.nx,
        ny: ground.ny,
        data: vec![0; ground.nx * ground.ny],
    };
    inside_cells.fill_polygon(&local_boundary, 1);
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
    let uncovered_fraction = 1.0 - n_seen as f64 / n_inside.max(1) as f64;
    let mut warnings = vec![];
    if uncovered_fraction > 0.01 {
        warnings.push(format!(
            "{:.1} % of the parcel has no points (survey holes); rows are bridged across them",
            100.0 * uncovered_fraction
        ));
    }
    // A finer inside-mask for the canopy (0.25 m).
    let mut inside = Raster::new(
        [ground.origin[0], ground.origin[1]],
        [
            ground.origin[0] + ground.nx as f64 * ground.cell,
            ground.origin[1] + ground.ny as f64 * ground.cell,
        ],
        0.25,
    );
    inside.fill_polygon(&local_boundary, 1);
    progress(Stage::Canopy);
    let mut canopy = canopy_points(cloud, &ground, Some(&inside), cfg);
    let orientation = row_orientation(&canopy, cfg);
    let covered = |x: f64, y: f64| ground.cell_of(x, y).is_some_and(|k| ground.count[k] > 0);
    let (tracks, row_models) = match orientation {
        Some(o) => {
            progress(Stage::Rows);
            let tracks = detect_rows(&canopy, &o, &covered, cfg);
            let assign = assign_points(&canopy, &o, &tracks, cfg);
            let mut assign = assign;
            let ranges = group_in_place(&mut canopy, &mut assign, tracks.len());
            drop(assign);
            progress(Stage::Meshes);
            let models: Vec<(usize, RowModel)> = ranges
                .par_iter()
                .enumerate()
                .filter_map(|(i, r)| {
                    row_model(&canopy[r.clone()], &tracks[i], &o, &ground, cfg).map(|m| (i, m))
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
    let rows: Vec<MappedRow> = row_models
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
        .collect();
    // Decimated terrain.
    let tc = cfg.terrain_cell_m;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &boundary {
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
    let terrain = TerrainGrid {
        origin: lo,
        cell_m: tc,
        cols: tcols,
        rows: trows,
        heights,
    };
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
    let map_bytes = postcard::to_stdvec(&map)
        .map_err(|e| MapError::Encode(e.to_string()))?
        .len() as u64;
    let raw_bytes = cloud.raw_bytes();
    let mut sp: Vec<f64> = tracks
        .windows(2)
        .map(|w| w[1].mean_v() - w[0].mean_v())
        .collect();
    let row_spacing_m = if sp.is_empty() {
        orientation.map_or(f64::NAN, |o| o.spacing_m)
    } else {
        quantile(&mut sp, 0.5)
    };
    let figures = MapFigures {
        input_points: cloud.len() as u64,
        canopy_points: canopy_count,
        uncovered_fraction,
        rows_detected: row_models.len(),
        row_direction_deg: orientation.map_or(f64::NAN, |o| o.direction.to_degrees()),
        row_spacing_m,
        row_lengths_m: row_models.iter().map(|m| m.length_m).collect(),
        canopy_volume_m3: row_models.iter().map(|m| m.volume_m3).sum(),
        row_gap_fraction: row_models.iter().map(|m| m.gap_fraction).collect(),
        rows_through_holes: tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.through_hole)
            .map(|(i, _)| i as u32)
            .collect(),
        virtual_obstacles: map.virtual_obstacles.len(),
        turning_areas: map.turning_areas.len(),
        grid_cols: grid.grid.cols,
        grid_rows: grid.grid.rows,
        map_bytes,
        raw_bytes,
        reduction_pct: 100.0 * (1.0 - map_bytes as f64 / raw_bytes.max(1) as f64),
        warnings,
    };
    Ok((
        map,
        figures,
        BuildDetail {
            ground,
            orientation,
            tracks,
            rows: row_models,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::quality;
    use crate::simulate::{SimConfig, simulate_cloud};
    use vigna_domain::scenario::{Scenario, ScenarioSpec};

    fn run(
        scn: &Scenario,
        density: f64,
        footprints: &[[[f64; 2]; 4]],
    ) -> (VineyardMap, MapFigures, BuildDetail) {
        let cloud = simulate_cloud(
            scn,
            footprints,
            &SimConfig {
                density_per_m2: density,
                ..SimConfig::default()
            },
        )
        .unwrap();
        build_map_detailed(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap()
    }

    #[test]
    fn barolo_meets_the_quality_targets_and_the_grid_is_consistent() {
        let scn = Scenario::barolo();
        let (map, fig, detail) = run(&scn, 120.0, &[]);
        let q = quality(&map, &fig, &scn, 0.0);
        assert_eq!(q.rows_detected, 16, "{q:?}");
        assert_eq!(q.rows_matched, 16);
        assert!(q.centerline_rms_m <= 0.10, "{q:?}");
        assert!(q.length_err_max_m <= 1.0, "{q:?}");
        assert!(q.volume_err_pct.abs() <= 10.0, "{q:?}");
        assert!((q.row_spacing_m - 2.5).abs() < 0.05, "{q:?}");
        assert!((fig.row_direction_deg - 4.0).abs() < 0.3, "{fig:?}");
        let o = detail.orientation.unwrap();
        assert!((o.spacing_m - 2.5).abs() < 0.05);
        // Meshes: c vertices per section, indices in range, closed strips (every edge used twice).
        let c = MapConfig::default().cgon_vertices;
        for r in &map.rows {
            assert_eq!(r.mesh.vertices.len() % c, 0);
            assert!(
                r.mesh
                    .triangles
                    .iter()
                    .flatten()
                    .all(|&i| (i as usize) < r.mesh.vertices.len())
            );
            let mut edges = std::collections::HashMap::new();
            for t in &r.mesh.triangles {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                }
            }
            assert!(
                edges.values().all(|&n| n == 2),
                "mesh of row {} is not closed",
                r.index
            );
            assert!(
                (r.width_m - 0.6).abs() < 0.12 && (r.height_m - 2.0).abs() < 0.15,
                "{} {}",
                r.width_m,
                r.height_m
            );
        }
        // Grid: canopy on the rows, free between them, outside beyond the boundary.
        let g = map.grid.as_ref().unwrap();
        assert_eq!(g.cells.len(), (g.cols * g.rows) as usize);
        for (r, t) in map.rows.iter().zip(&scn.rows) {
            let mid = Polyline::new(&t.centerline).at(59.0);
            assert_eq!(g.at(mid.0[0], mid.0[1]), Some(OccupancyGrid::CANOPY));
            let free = [mid.0[0] - mid.1[1] * 1.25, mid.0[1] + mid.1[0] * 1.25];
            if r.index < 15 {
                assert_eq!(g.at(free[0], free[1]), Some(OccupancyGrid::FREE));
            }
        }
        let lo = scn
            .boundary
            .iter()
            .fold([f64::MAX; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
        assert_eq!(
            g.at(lo[0] + 0.05, lo[1] + 0.05),
            Some(OccupancyGrid::OUTSIDE)
        );
        // Section 3.1: a virtual obstacle at each of the 32 row ends, ending on the boundary, and
        // a turning area for each of the 15 headland gaps at both ends.
        assert_eq!(map.virtual_obstacles.len(), 32);
        assert_eq!(map.turning_areas.len(), 30);
        let bl = Polyline::new(&[scn.boundary.clone(), vec![scn.boundary[0]]].concat());
        for [e, gp] in &map.virtual_obstacles {
            assert!(bl.distance(*gp) < 1e-6);
            let mid = [(e[0] + gp[0]) / 2.0, (e[1] + gp[1]) / 2.0];
            if geom::dist(*e, *gp) > 0.5 {
                assert_eq!(g.at(mid[0], mid[1]), Some(OccupancyGrid::VIRTUAL));
            }
        }
        for ta in &map.turning_areas {
            assert!(geom::area(ta) > 0.5, "{ta:?}");
            assert!(
                vigna_domain::polygon::validate_simple_polygon(ta).is_ok(),
                "{ta:?}"
            );
        }
        assert!(fig.warnings.is_empty(), "{:?}", fig.warnings);
        assert_eq!(map.source, MapSource::PointCloud);
        let th = map.terrain.height(10.0, 5.0).unwrap();
        assert!((th - scn.ground(10.0, 5.0)).abs() < 0.2, "{th}");
    }

    #[test]
    fn curved_rows_missing_plants_and_another_direction() {
        let mut spec = ScenarioSpec::barolo();
        spec.rows.bow_m = 1.5;
        spec.rows.missing_fraction = 0.10;
        let scn = Scenario::build(spec).unwrap();
        let (map, fig, _) = run(&scn, 100.0, &[]);
        let q = quality(&map, &fig, &scn, 0.0);
        assert_eq!((q.rows_detected, q.rows_matched), (16, 16), "{q:?}");
        assert!(
            q.centerline_rms_m <= 0.10
                && q.length_err_max_m <= 1.0
                && q.volume_err_pct.abs() <= 10.0,
            "{q:?}"
        );
        let mut spec = ScenarioSpec::barolo();
        spec.rows.direction_deg = 37.0;
        spec.rows.length_m = 50.0;
        spec.rows.count = 12;
        spec.rows.spacing_m = 3.0;
        spec.rows.center = [0.0, 0.0];
        spec.terrain.slope_east = 0.3;
        let scn = Scenario::build(spec).unwrap();
        let (map, fig, _) = run(&scn, 50.0, &[]);
        let q = quality(&map, &fig, &scn, 0.0);
        assert_eq!((q.rows_detected, q.rows_matched), (12, 12), "{q:?}");
        assert!(
            (q.row_spacing_m - 3.0).abs() < 0.06
                && q.centerline_rms_m <= 0.10
                && q.length_err_max_m <= 1.0,
            "{q:?}"
        );
        assert!((fig.row_direction_deg - 37.0).abs() < 0.3, "{fig:?}");
    }

    #[test]
    fn a_survey_hole_is_bridged_and_reported() {
        let scn = Scenario::barolo();
        let fps = [
            [[-90.0, -60.0], [-5.0, -60.0], [-5.0, 60.0], [-90.0, 60.0]],
            [[5.0, -60.0], [90.0, -60.0], [90.0, 60.0], [5.0, 60.0]],
        ];
        let (map, fig, _) = run(&scn, 80.0, &fps);
        let q = quality(&map, &fig, &scn, 0.0);
        assert_eq!(q.rows_detected, 16, "{q:?}");
        assert!(fig.uncovered_fraction > 0.03, "{}", fig.uncovered_fraction);
        assert_eq!(fig.rows_through_holes.len(), 16);
        assert!(
            fig.warnings.iter().any(|w| w.contains("no points")),
            "{:?}",
            fig.warnings
        );
        assert!(
            q.centerline_rms_m <= 0.10 && q.length_err_max_m <= 1.0,
            "{q:?}"
        );
        // The volume misses what the survey did not see (about 10 m of 118).
        assert!(q.volume_err_pct < -3.0 && q.volume_err_pct > -20.0, "{q:?}");
    }

    #[test]
    fn no_rows_is_a_result_and_bad_input_is_an_error() {
        // A bare tilted field with noise.
        let mut c = PointCloud::new([0.0, 0.0, 100.0]);
        let mut k = 0u64;
        for i in 0..400 {
            for j in 0..300 {
                k = k
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let n = ((k >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.05;
                let (x, y) = (i as f64 * 0.25, j as f64 * 0.25);
                c.push([x, y, 100.0 + 0.1 * x + n]);
            }
        }
        let b = [[0.0, 0.0], [100.0, 0.0], [100.0, 75.0], [0.0, 75.0]];
        let mut stages = vec![];
        let (map, fig, _) =
            build_map_with_progress(&c, Some(&b), &MapConfig::default(), &mut |s| stages.push(s))
                .unwrap();
        // the stages come in order; without a row direction there are no rows to mesh
        assert_eq!(stages, [Stage::Ground, Stage::Canopy, Stage::Grid]);
        assert_eq!(fig.rows_detected, 0);
        assert!(map.rows.is_empty() && map.virtual_obstacles.is_empty());
        assert!(fig.warnings.iter().any(|w| w.contains("no vine rows")));
        assert!(map.grid.is_some());
        // Without a boundary: the cloud's own hull.
        let (map2, _) = build_map(&c, None, &MapConfig::default()).unwrap();
        assert!((geom::area(&map2.boundary) - 100.0 * 75.0).abs() < 300.0);
        let far = [[1000.0, 1000.0], [1100.0, 1000.0], [1100.0, 1100.0]];
        assert_eq!(
            build_map(&c, Some(&far), &MapConfig::default()).unwrap_err(),
            MapError::NoOverlap
        );
        assert_eq!(
            build_map(&PointCloud::new([0.0; 3]), Some(&b), &MapConfig::default()).unwrap_err(),
            MapError::EmptyCloud
        );
        let bad = MapConfig {
            cgon_vertices: 3,
            ..MapConfig::default()
        };
        assert!(matches!(
            build_map(&c, Some(&b), &bad),
            Err(MapError::BadConfig(_))
        ));
        let bad = MapConfig {
            section_m: f64::NAN,
            ..MapConfig::default()
        };
        assert!(matches!(
            build_map(&c, Some(&b), &bad),
            Err(MapError::BadConfig(_))
        ));
        let bowtie = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
        assert!(matches!(
            build_map(&c, Some(&bowtie), &MapConfig::default()),
            Err(MapError::BadBoundary(_))
        ));
    }

    #[test]
    fn a_real_lidar_file_and_determinism() {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("data/pointclouds/simple.las");
        let c = crate::readers::read_cloud(&path).unwrap().cloud;
        let b = c.bounds();
        let ring = [
            [b.min[0], b.min[1]],
            [b.max[0], b.min[1]],
            [b.max[0], b.max[1]],
            [b.min[0], b.max[1]],
        ];
        let cfg = MapConfig {
            grid_resolution_m: 10.0,
            ..MapConfig::default()
        };
        // 1065 points over about 15 km²: no rows, a coarse ground model, no panic.
        let (map, fig, detail) = build_map_detailed(&c, Some(&ring), &cfg).unwrap();
        assert_eq!(fig.rows_detected, 0);
        assert!(detail.ground.cell > 50.0, "{}", detail.ground.cell);
        assert!(
            map.terrain
                .heights
                .iter()
                .all(|h| (400.0..600.0).contains(h))
        );
        // At 0.1 m the grid would have 1.6 billion cells: an error, not an allocation.
        assert!(matches!(
            build_map(&c, Some(&ring), &MapConfig::default()),
            Err(MapError::TooLarge { .. })
        ));
        // The same cloud gives the same map, byte for byte.
        let scn = Scenario::barolo();
        let cloud = simulate_cloud(
            &scn,
            &[],
            &SimConfig {
                density_per_m2: 15.0,
                ..SimConfig::default()
            },
        )
        .unwrap();
        let a = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
        let b = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
        assert_eq!(
            postcard::to_stdvec(&a.0).unwrap(),
            postcard::to_stdvec(&b.0).unwrap()
        );
    }

    #[test]
    fn cell_coordinates_by_the_inverse_are_the_divided_ones() {
        // Cell coordinates by the inverse of a power-of-two cell are the divided ones.
        for cell in [1.0, 0.5, 2.0, 0.25, 3.0] {
            let g = GroundModel {
                origin: [-3.7, 12.1],
                cell,
                nx: 50,
                ny: 40,
                z: vec![0.0; 2000],
                count: vec![0; 2000],
            };
            let cc = CellCoords::new(&g);
            assert_eq!(cc.inv.is_some(), cell != 3.0);
            for i in 0..10_000 {
                let (x, y) = (i as f64 * 0.0137 - 5.0, i as f64 * 0.0071 + 11.0);
                let ((fx, fy), _) = cc.locate(x, y);
                assert_eq!(fx, (x - g.origin[0]) / cell);
                assert_eq!(fy, (y - g.origin[1]) / cell);
            }
        }
    }

    #[test]
    fn sections_sort_like_the_hull_and_tracks_evaluate_like_v_at() {
        let mut k = 7u64;
        let mut rnd = || {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (k >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut scratch, mut count) = (vec![], vec![]);
        for n in [0usize, 1, 5, 31, 32, 33, 100, 2000] {
            for case in 0..4 {
                let mut pts: Vec<[f64; 2]> = (0..n)
                    .map(|i| match case {
                        0 => [rnd() - 0.5, rnd() * 2.0],
                        // duplicates and signed zeros
                        1 => [[0.0, -0.0, 0.25][i % 3], [-0.0, 0.0, 1.0][(i / 3) % 3]],
                        // one far outlier: nearly every point in one bucket
                        2 if i == 0 => [1e6, 0.0],
                        2 => [rnd() * 1e-3, rnd()],
                        _ => [(rnd() * 8.0).floor() * 0.1, rnd()],
                    })
                    .collect();
                let mut want = pts.clone();
                want.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
                sort_like_hull(&mut pts, &mut scratch, &mut count);
                let bits = |v: &[[f64; 2]]| -> Vec<[u64; 2]> {
                    v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
                };
                assert_eq!(bits(&pts), bits(&want), "n {n} case {case}");
            }
        }
        let t = RowTrack {
            nodes: (0..30)
                .map(|i| [-7.0 + i as f64 * 4.0, (i as f64 * 0.37).sin()])
                .collect(),
            through_hole: false,
        };
        let e = TrackEval::new(&t);
        assert!(e.inv_step.is_some());
        for i in 0..20_000 {
            let u = -12.0 + i as f64 * 0.00631;
            assert_eq!(e.v_at(u).to_bits(), t.v_at(u).to_bits(), "{u}");
        }
        for n in &t.nodes {
            assert_eq!(e.v_at(n[0]).to_bits(), t.v_at(n[0]).to_bits());
        }
    }

    #[test]
    fn grouping_in_place_keeps_every_point() {
        let mut pts: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32, 0.0, 0.0]).collect();
        let mut keys: Vec<u32> = (0..1000u32)
            .map(|i| (i * 7919) % 5)
            .map(|k| if k == 4 { u32::MAX } else { k })
            .collect();
        let orig: Vec<(u32, f32)> = keys.iter().zip(&pts).map(|(k, p)| (*k, p[0])).collect();
        let ranges = group_in_place(&mut pts, &mut keys, 4);
        assert_eq!(ranges.len(), 4);
        for (k, r) in ranges.iter().enumerate() {
            let mut got: Vec<f32> = pts[r.clone()].iter().map(|p| p[0]).collect();
            let mut want: Vec<f32> = orig
                .iter()
                .filter(|(q, _)| *q == k as u32)
                .map(|(_, x)| *x)
                .collect();
            got.sort_by(f32::total_cmp);
            want.sort_by(f32::total_cmp);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn box_row_volume_and_turning_area_geometry() {
        // A straight 20 m row of a 0.6 × 1.4 box section on flat ground, points on its walls.
        let o = Orientation::new(0.0, 2.5, 1.0);
        let mut pts = vec![];
        for i in 0..2000 {
            let u = i as f64 * 0.01;
            for k in 0..12 {
                let t = -0.3 + k as f64 * 0.6 / 11.0;
                pts.push([u as f32, t as f32, 2.0]);
                let h = 0.6 + k as f64 * 1.4 / 11.0;
                pts.push([u as f32, -0.3, h as f32]);
                pts.push([u as f32, 0.3, h as f32]);
            }
        }
        let track = RowTrack {
            nodes: vec![[0.0, 0.0], [20.0, 0.0]],
            through_hole: false,
        };
        let ground = GroundModel {
            origin: [-5.0, -5.0],
            cell: 1.0,
            nx: 30,
            ny: 10,
            z: vec![0.0; 300],
            count: vec![1; 300],
        };
        let cfg = MapConfig {
            surface_band_m: 0.0,
            ..MapConfig::default()
        };
        let m = row_model(&pts, &track, &o, &ground, &cfg).unwrap();
        assert!(
            (m.volume_m3 - 0.6 * 1.4 * 19.99).abs() < 0.01 * 0.6 * 1.4 * 20.0,
            "{}",
            m.volume_m3
        );
        assert!(
            (m.length_m - 19.99).abs() < 1e-6
                && (m.width_m - 0.6).abs() < 1e-6
                && (m.height_m - 2.0).abs() < 1e-6
        );
        assert!(m.sections.iter().all(|(_, p)| p.len() == 8));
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
            assert!((geom::area(ta) - 15.0).abs() < 1e-9, "{ta:?}");
        }
        assert_eq!(out.grid.at(2.5, 8.0), Some(OccupancyGrid::VIRTUAL));
        assert_eq!(out.grid.at(15.0, 8.0), Some(OccupancyGrid::CANOPY));
        assert_eq!(out.grid.at(15.0, 9.5), Some(OccupancyGrid::FREE));
    }
}
