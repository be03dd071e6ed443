//! Step 1, the ground model: per-cell minima, a 3 × 3 median, hole filling, then the mean of the
//! points in a thin band above that rough surface, corrected to the cell centre by the local
//! slope (robust to canopy, grass and slope); heights above ground by bilinear interpolation.

use rayon::prelude::*;

use super::{CHUNK, MapConfig, MapError};
use crate::cloud::PointCloud;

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
    pub(super) fn height_at_cell_coords(&self, cx: f64, cy: f64) -> f64 {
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
    pub(super) fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        CellCoords::new(self).locate(x, y).1
    }

    /// Per cell, the lowest and highest grid height that [`Self::height`] can interpolate from
    /// for a position inside that cell (its 3 × 3 neighbourhood). A point whose z is far enough
    /// from both is classified against the surface without interpolating.
    pub(super) fn cell_bounds(&self) -> Vec<[f32; 2]> {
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
pub(super) struct CellCoords {
    origin: [f64; 2],
    cell: f64,
    inv: Option<f64>,
    nx: usize,
    ny: usize,
}

impl CellCoords {
    pub(super) fn new(g: &GroundModel) -> Self {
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
    pub(super) fn locate(&self, x: f64, y: f64) -> ((f64, f64), Option<usize>) {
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
pub(super) const BOUNDS_SLACK: f64 = 1e-6;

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
    let mut g = empty_grid(cloud, cfg)?;
    let (nx, ny) = (g.nx, g.ny);
    let cc = CellCoords::new(&g);
    // Pass 1: per-cell minimum and count.
    let (mins, count) = cell_minima(pts, &cc, nx * ny);
    let mut known: Vec<bool> = count.iter().map(|&c| c > 0).collect();
    let mut rough = median3x3(&mins, nx, ny, &known);
    let covered = known.clone();
    fill_holes(&mut rough, &mut known, nx, ny);
    g.z = rough;
    g.count = count;
    // Pass 2: mean of the points in the band above the rough surface.
    let sums = band_sums(pts, &g, &cc, cfg.ground_band_m);
    let (fine, mut known2) = slope_corrected_means(&g, &sums, &covered);
    let mut z = median3x3(&fine, nx, ny, &known2);
    fill_holes(&mut z, &mut known2, nx, ny);
    g.z = z;
    Ok(g)
}

/// The grid over the cloud's extent, its heights and counts zero. A sparse cloud gets larger
/// cells than `cfg.ground_cell_m`; more than 5 million cells is an error.
fn empty_grid(cloud: &PointCloud, cfg: &MapConfig) -> Result<GroundModel, MapError> {
    let pts = cloud.points();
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
    Ok(GroundModel {
        origin,
        cell,
        nx,
        ny,
        z: vec![0.0; n],
        count: vec![0; n],
    })
}

/// Pass 1 of the ground model: the lowest point and the number of points in each of the `n`
/// cells.
fn cell_minima(pts: &[[f32; 3]], cc: &CellCoords, n: usize) -> (Vec<f32>, Vec<u32>) {
    pts.par_chunks(CHUNK)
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
        )
}

/// Pass 2 of the ground model: per cell, the sums of x, y and z of the points less than `band`
/// above the rough surface `g`, and their count. The sums are fixed-point (µm) integers, so the
/// result does not depend on how the threads split the work.
fn band_sums(pts: &[[f32; 3]], g: &GroundModel, cc: &CellCoords, band: f64) -> Vec<[f64; 4]> {
    let n = g.nx * g.ny;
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
    sums_i
        .iter()
        .map(|e| {
            [
                e[0] as f64 * 1e-6,
                e[1] as f64 * 1e-6,
                e[2] as f64 * 1e-6,
                e[3] as f64,
            ]
        })
        .collect()
}

/// Per cell that the survey saw and that has band points, the band's mean height moved from the
/// points' mean position to the cell centre along the slope of the rough surface `g`; and which
/// cells got one.
fn slope_corrected_means(
    g: &GroundModel,
    sums: &[[f64; 4]],
    covered: &[bool],
) -> (Vec<f32>, Vec<bool>) {
    let (origin, cell, nx, ny) = (g.origin, g.cell, g.nx, g.ny);
    let n = nx * ny;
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
    (fine, known2)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
