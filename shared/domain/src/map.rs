//! The low-complexity vineyard map that the map-build phase produces and every agent caches.
//!
//! Coordinates are local ENU metres in the scenario's [`crate::geodesy::LocalFrame`]. A map version
//! is immutable once published; its content hash covers everything but the version itself.

use serde::{Deserialize, Serialize};

use crate::geodesy::GeoPoint;
pub use crate::polygon::polyline_length;
use crate::task::Direction;

/// Where a map's content came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapSource {
    /// Only what is known before any survey: the parcel boundary and the terrain prior. No rows.
    Prior,
    /// Built from a photogrammetric point cloud by the map-build phase.
    PointCloud,
}

/// A regular grid of terrain heights (m AMSL), row-major from the south-west corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TerrainGrid {
    /// ENU position of cell (0, 0)'s centre.
    pub origin: [f64; 2],
    pub cell_m: f64,
    pub cols: u32,
    pub rows: u32,
    pub heights: Vec<f32>,
}

impl TerrainGrid {
    /// Bilinear height at an ENU position, clamped to the grid's edge; `None` for an empty grid.
    pub fn height(&self, east: f64, north: f64) -> Option<f64> {
        // In usize: a map off the wire may say 65536 × 65536, whose u32 product wraps to 0.
        let (cols, rows) = (self.cols as usize, self.rows as usize);
        if cols == 0 || rows == 0 || cols.checked_mul(rows) != Some(self.heights.len()) {
            return None;
        }
        let fx = ((east - self.origin[0]) / self.cell_m).clamp(0.0, (cols - 1) as f64);
        let fy = ((north - self.origin[1]) / self.cell_m).clamp(0.0, (rows - 1) as f64);
        // A NaN position or cell size clamps to NaN, which casts to 0: cell (0, 0).
        let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(cols - 1), (y0 + 1).min(rows - 1));
        let (tx, ty) = (fx - x0 as f64, fy - y0 as f64);
        let at = |x: usize, y: usize| self.heights.get(y * cols + x).map_or(0.0, |h| *h as f64);
        let south = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
        let north_h = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
        Some(south * (1.0 - ty) + north_h * ty)
    }
}

/// A light triangulated surface: vertices (ENU, up in m AMSL) and triangles as vertex indices.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// One detected vine row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MappedRow {
    pub index: u32,
    /// Centre line from the row's first end to its last, ENU metres.
    pub centerline: Vec<[f64; 2]>,
    pub ends: [[f64; 2]; 2],
    pub width_m: f64,
    pub height_m: f64,
    pub mesh: Mesh,
}

/// Occupancy grid for planning: one byte per cell, 0 free, 1 row canopy, 2 virtual obstacle,
/// 3 outside the parcel. Row-major from the south-west corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub origin: [f64; 2],
    pub resolution_m: f64,
    pub cols: u32,
    pub rows: u32,
    /// Serialised as bytes: the same postcard encoding as a sequence of `u8` (a varint length,
    /// then the bytes) and the same JSON (an array of numbers), copied in one go instead of one
    /// element at a time (most of the map's bytes: `vigna bench map-fetch`'s `breakdown`).
    #[serde(with = "cell_bytes")]
    pub cells: Vec<u8>,
}

/// `Vec<u8>` through `serialize_bytes` / `deserialize_bytes` (a sequence is accepted too).
mod cell_bytes {
    use serde::{Deserializer, Serializer, de};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct Bytes;
        impl<'de> de::Visitor<'de> for Bytes {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("the grid's cells as bytes")
            }
            fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
                while let Some(b) = seq.next_element::<u8>()? {
                    out.push(b);
                }
                Ok(out)
            }
        }
        d.deserialize_bytes(Bytes)
    }
}

impl OccupancyGrid {
    pub const FREE: u8 = 0;
    pub const CANOPY: u8 = 1;
    pub const VIRTUAL: u8 = 2;
    pub const OUTSIDE: u8 = 3;

    /// The cell value at an ENU position, `None` outside the grid.
    pub fn at(&self, east: f64, north: f64) -> Option<u8> {
        let cx = ((east - self.origin[0]) / self.resolution_m).floor();
        let cy = ((north - self.origin[1]) / self.resolution_m).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.cols as f64 || cy >= self.rows as f64 {
            return None;
        }
        self.cells
            .get(cy as usize * self.cols as usize + cx as usize)
            .copied()
    }
}

/// The whole map, as published at `vigna/FLEET/map/VERSION`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VineyardMap {
    pub version: u64,
    pub source: MapSource,
    /// The local frame's origin; every ENU coordinate below is relative to it.
    pub origin: GeoPoint,
    /// Parcel boundary, ENU metres, counter-clockwise, not closed (last ≠ first).
    pub boundary: Vec<[f64; 2]>,
    pub terrain: TerrainGrid,
    pub rows: Vec<MappedRow>,
    /// Virtual obstacle segments continuing each row end to the boundary (section 3.1).
    pub virtual_obstacles: Vec<[[f64; 2]; 2]>,
    /// One polygon per headland turning area.
    pub turning_areas: Vec<Vec<[f64; 2]>>,
    pub grid: Option<OccupancyGrid>,
}

/// Why the map cannot give a vehicle what it asked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    #[error("the map (version {version}) has no rows {a} and {b} around inter-row {inter_row}")]
    NoSuchInterRow {
        version: u64,
        inter_row: u32,
        a: u32,
        b: u32,
    },
    #[error("row {0} of the map has a degenerate centre line")]
    BadRow(u32),
    #[error("cannot build the planning world from the map: {0}")]
    World(String),
}

/// `n ≥ 2` points evenly spaced by arc length along `line` (≥ 2 points, positive length).
pub fn resample(line: &[[f64; 2]], n: usize) -> Option<Vec<[f64; 2]>> {
    let total = polyline_length(line);
    if line.len() < 2 || !(total.is_finite() && total > 0.0) || n < 2 {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    let mut seg_start = 0.0;
    for k in 0..n {
        let s = total * k as f64 / (n - 1) as f64;
        loop {
            let (a, b) = (line[seg], line[seg + 1]);
            let l = (b[0] - a[0]).hypot(b[1] - a[1]);
            if s <= seg_start + l || seg + 2 == line.len() {
                let t = if l > 0.0 {
                    ((s - seg_start) / l).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
                break;
            }
            seg_start += l;
            seg += 1;
        }
    }
    Some(out)
}

impl VineyardMap {
    /// The row with this index.
    pub fn row(&self, index: u32) -> Option<&MappedRow> {
        self.rows.iter().find(|r| r.index == index)
    }

    /// How many inter-rows the map has (corridors between consecutive rows).
    pub fn inter_row_count(&self) -> u32 {
        self.rows.len().saturating_sub(1) as u32
    }

    /// The centre line of inter-row `i` (between rows `i` and `i + 1`), half way between
    /// them, oriented like row `i` (from its first end to its last) and reversed for
    /// [`Direction::Reverse`].
    pub fn inter_row_line(
        &self,
        inter_row: u32,
        direction: Direction,
    ) -> Result<Vec<[f64; 2]>, FieldError> {
        let map = self;
        let missing = || FieldError::NoSuchInterRow {
            version: map.version,
            inter_row,
            a: inter_row,
            b: inter_row + 1,
        };
        let ra = map.row(inter_row).ok_or_else(missing)?;
        let rb = map.row(inter_row + 1).ok_or_else(missing)?;
        let n = ra.centerline.len().max(rb.centerline.len()).clamp(2, 200) * 2;
        let a = resample(&ra.centerline, n).ok_or(FieldError::BadRow(ra.index))?;
        let mut b = resample(&rb.centerline, n).ok_or(FieldError::BadRow(rb.index))?;
        let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
        if d(a[0], b[n - 1]) + d(a[n - 1], b[0]) < d(a[0], b[0]) + d(a[n - 1], b[n - 1]) {
            b.reverse();
        }
        let mut mid: Vec<[f64; 2]> = a
            .iter()
            .zip(&b)
            .map(|(p, q)| [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0])
            .collect();
        if direction == Direction::Reverse {
            mid.reverse();
        }
        Ok(mid)
    }
}
