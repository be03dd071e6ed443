//! Step 2, the canopy points: the points whose height above the ground model is within a band
//! (and, given a mask, inside the parcel), with their height above ground.

use rayon::prelude::*;

use super::ground::{BOUNDS_SLACK, CellCoords, GroundModel};
use super::{CHUNK, MapConfig};
use crate::cloud::PointCloud;
use crate::geom::Raster;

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
