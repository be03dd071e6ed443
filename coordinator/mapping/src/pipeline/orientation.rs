//! Step 3, the rows' orientation and spacing without supervision: the periodicity of canopy
//! points projected across candidate directions, tile by tile (so gently curved rows still give
//! sharp spectra), incoherent sum of the tiles' spectra, searched coarse to fine; and the
//! (u along, v across) frame of an orientation.

use rayon::prelude::*;
use serde::Serialize;

use super::MapConfig;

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

#[inline]
pub(super) fn to_uv(o: &Orientation, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = o.sin_cos;
    (x * c + y * s, -x * s + y * c)
}

#[inline]
pub(super) fn from_uv(o: &Orientation, u: f64, v: f64) -> [f64; 2] {
    let (s, c) = o.sin_cos;
    [u * c - v * s, u * s + v * c]
}
