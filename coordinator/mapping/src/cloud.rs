//! A compact point cloud: `f32` coordinates relative to an `f64` offset, 12 bytes per point
//! (exactly the "raw" 3 × f32 size the quality figures compare the map against).

use serde::Serialize;

/// Axis-aligned bounds in world coordinates (the cloud's own frame: ENU metres for simulated
/// clouds, whatever the file used for real ones).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Bounds {
    pub const EMPTY: Bounds = Bounds {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    pub fn is_empty(&self) -> bool {
        self.min[0]
            .partial_cmp(&self.max[0])
            .is_none_or(|o| o == std::cmp::Ordering::Greater)
    }

    pub fn extend(&mut self, p: [f64; 3]) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    pub fn merge(&mut self, o: &Bounds) {
        if !o.is_empty() {
            self.extend(o.min);
            self.extend(o.max);
        }
    }
}

/// A point cloud as structure-of-points `[f32; 3]` relative to `offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    offset: [f64; 3],
    points: Vec<[f32; 3]>,
    bounds: Bounds,
}

impl PointCloud {
    /// An empty cloud whose local coordinates are relative to `offset`.
    pub fn new(offset: [f64; 3]) -> Self {
        Self {
            offset,
            points: Vec::new(),
            bounds: Bounds::EMPTY,
        }
    }

    pub fn with_capacity(offset: [f64; 3], n: usize) -> Self {
        let mut c = Self::new(offset);
        c.points.reserve_exact(n);
        c
    }

    /// Builds a cloud from local points; the bounds are recomputed.
    pub fn from_local(offset: [f64; 3], points: Vec<[f32; 3]>) -> Self {
        let mut c = Self {
            offset,
            points,
            bounds: Bounds::EMPTY,
        };
        c.recompute_bounds();
        c
    }

    pub fn recompute_bounds(&mut self) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        self.bounds = if self.points.is_empty() {
            Bounds::EMPTY
        } else {
            Bounds {
                min: [0, 1, 2].map(|k| self.offset[k] + lo[k] as f64),
                max: [0, 1, 2].map(|k| self.offset[k] + hi[k] as f64),
            }
        };
    }

    /// Appends a world-coordinate point. The caller checks finiteness (the readers do).
    pub fn push(&mut self, p: [f64; 3]) {
        let l = [
            (p[0] - self.offset[0]) as f32,
            (p[1] - self.offset[1]) as f32,
            (p[2] - self.offset[2]) as f32,
        ];
        self.points.push(l);
        self.bounds.extend(p);
    }

    pub fn offset(&self) -> [f64; 3] {
        self.offset
    }

    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// World coordinates of point `i`, `None` past the end.
    pub fn world(&self, i: usize) -> Option<[f64; 3]> {
        self.points
            .get(i)
            .map(|p| [0, 1, 2].map(|k| self.offset[k] + p[k] as f64))
    }

    /// Size of the cloud as raw 3 × f32 per point, the reference of `reduction_pct`.
    pub fn raw_bytes(&self) -> u64 {
        self.points.len() as u64 * 12
    }

    /// Releases spare capacity when it exceeds an eighth of the points.
    pub fn shrink_to_fit(&mut self) {
        if self.points.capacity() > self.points.len() + self.points.len() / 8 {
            self.points.shrink_to_fit();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_keeps_utm_coordinates_precise() {
        let mut c = PointCloud::new([637000.0, 849000.0, 400.0]);
        c.push([637012.24, 849028.31, 431.66]);
        c.push([636896.33, 849087.70, 446.39]);
        let w = c.world(0).unwrap();
        assert!((w[0] - 637012.24).abs() < 1e-4 && (w[1] - 849028.31).abs() < 1e-4);
        assert_eq!(c.len(), 2);
        assert_eq!(c.raw_bytes(), 24);
        let b = c.bounds();
        assert!((b.min[0] - 636896.33).abs() < 1e-9 && (b.max[2] - 446.39).abs() < 1e-9);
        assert!(c.world(2).is_none());
        assert!(PointCloud::new([0.0; 3]).bounds().is_empty());
    }
}
