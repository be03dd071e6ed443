//! Step 4a–b, the rows: per slice along the rows, peaks of the across-row histogram, linked from
//! slice to slice into tracks (curvature and missing plants tolerated, survey holes bridged);
//! every canopy point assigned to its nearest track; the points grouped by row in place.

use rayon::prelude::*;
use serde::Serialize;

use super::orientation::{Orientation, from_uv, to_uv};
use super::{CHUNK, MapConfig};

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
pub(super) struct TrackEval<'a> {
    track: &'a RowTrack,
    /// 1 / the first node step; `None` disables the fast path.
    inv_step: Option<f64>,
}

impl<'a> TrackEval<'a> {
    pub(super) fn new(track: &'a RowTrack) -> Self {
        let n = &track.nodes;
        let sorted = n.windows(2).all(|w| w[0][0] < w[1][0]);
        let inv_step = (n.len() >= 2 && sorted)
            .then(|| 1.0 / (n[1][0] - n[0][0]))
            .filter(|i| i.is_finite() && *i > 0.0);
        Self { track, inv_step }
    }

    #[inline(always)]
    pub(super) fn v_at(&self, u: f64) -> f64 {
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
    let [ulo, uhi, vlo, vhi] = uv_extent(canopy, o);
    let bw = 0.05;
    let ns = ((uhi - ulo) / cfg.slice_m).floor() as usize + 1;
    let nb = ((vhi - vlo) / bw).floor() as usize + 1;
    if (ns as u64) * (nb as u64) > 200_000_000 {
        return vec![];
    }
    let grid = SliceGrid {
        ulo,
        vlo,
        slice: cfg.slice_m,
        bw,
        ns,
        nb,
    };
    let hist = slice_histogram(canopy, o, &grid);
    let (peaks, mut all_vals) = slice_peaks(&hist, &grid, o.spacing_m);
    if all_vals.is_empty() {
        return vec![];
    }
    all_vals.sort_by(f64::total_cmp);
    let ref_val = all_vals[(all_vals.len() as f64 * 0.9) as usize];
    let thr = 0.2 * ref_val;
    let tol = 0.3 * o.spacing_m;
    // Link peaks into tracks.
    let mut tracks = link_peaks(&peaks, thr, tol, &grid, cfg);
    // Bridge tracks across survey holes: a track that ends where the next collinear one starts,
    // with the stretch between them mostly unobserved.
    bridge_holes(&mut tracks, tol, o, covered);
    tracks.retain(|t| {
        t.nodes.len() >= 2
            && t.nodes[t.nodes.len() - 1][0] - t.nodes[0][0] + cfg.slice_m >= cfg.min_row_length_m
    });
    // Nodes at every slice centre (gaps interpolated), for direct indexing in `v_at`.
    fill_slice_nodes(&mut tracks, cfg.slice_m);
    // Flag the tracks that cross ground the survey did not see.
    flag_holes(&mut tracks, o, covered);
    tracks.sort_by(|a, b| a.mean_v().total_cmp(&b.mean_v()));
    tracks
}

/// The slices along the rows (length `slice`, `ns` of them from u = `ulo`) and the across-row
/// bins of each (width `bw`, `nb` of them from v = `vlo`).
struct SliceGrid {
    ulo: f64,
    vlo: f64,
    slice: f64,
    bw: f64,
    ns: usize,
    nb: usize,
}

/// The canopy's extent in the orientation's frame: [u min, u max, v min, v max].
fn uv_extent(canopy: &[[f32; 3]], o: &Orientation) -> [f64; 4] {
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
    [ulo, uhi, vlo, vhi]
}

/// Points per (slice, across-row bin), slice-major.
fn slice_histogram(canopy: &[[f32; 3]], o: &Orientation, grid: &SliceGrid) -> Vec<u32> {
    let SliceGrid {
        ulo,
        vlo,
        slice,
        bw,
        ns,
        nb,
    } = *grid;
    canopy
        .par_chunks(CHUNK)
        .fold(
            || vec![0u32; ns * nb],
            |mut h, ch| {
                for p in ch {
                    let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
                    let si = (((u - ulo) / slice) as usize).min(ns - 1);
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
        )
}

/// Per slice, the peaks of its across-row histogram as (v, smoothed count); and every peak's
/// smoothed count.
fn slice_peaks(hist: &[u32], grid: &SliceGrid, spacing_m: f64) -> (Vec<Vec<(f64, f64)>>, Vec<f64>) {
    let (vlo, bw, ns, nb) = (grid.vlo, grid.bw, grid.ns, grid.nb);
    // Gaussian smoothing across with σ = 0.12 P (merges a canopy's two side walls into one peak
    // at its centre), then local maxima within ±0.3 P.
    let sig = (0.12 * spacing_m / bw).max(1.0);
    let half = (3.0 * sig).ceil() as i64;
    let kern: Vec<f64> = (-half..=half)
        .map(|k| (-(k as f64).powi(2) / (2.0 * sig * sig)).exp())
        .collect();
    let win = ((0.3 * spacing_m / bw) as usize).max(1);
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
    (peaks, all_vals)
}

/// Links the peaks of at least `thr` from slice to slice into tracks: each peak continues the
/// nearest active track predicted within `tol` across, or starts one; a track with no peak for
/// more than `cfg.max_gap_m` ends.
fn link_peaks(
    peaks: &[Vec<(f64, f64)>],
    thr: f64,
    tol: f64,
    grid: &SliceGrid,
    cfg: &MapConfig,
) -> Vec<RowTrack> {
    struct Chain {
        nodes: Vec<[f64; 2]>,
        last_slice: usize,
    }
    let ulo = grid.ulo;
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
    done.into_iter()
        .map(|c| RowTrack {
            nodes: c.nodes,
            through_hole: false,
        })
        .collect()
}

/// Joins a track to the next collinear one that starts after it ends (within `tol` across) when
/// at least half of the stretch between them is unobserved, until no more join.
fn bridge_holes(
    tracks: &mut Vec<RowTrack>,
    tol: f64,
    o: &Orientation,
    covered: &dyn Fn(f64, f64) -> bool,
) {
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
}

/// Adds nodes at every slice centre between a track's nodes (linear), so that `v_at` can index
/// them directly.
fn fill_slice_nodes(tracks: &mut [RowTrack], slice_m: f64) {
    for t in tracks.iter_mut() {
        let mut dense = vec![t.nodes[0]];
        for w in t.nodes.windows(2) {
            let k = ((w[1][0] - w[0][0]) / slice_m).round() as usize;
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
}

/// Sets `through_hole` on the tracks that pass over ground the survey did not see (sampled every
/// metre along u).
fn flag_holes(tracks: &mut [RowTrack], o: &Orientation, covered: &dyn Fn(f64, f64) -> bool) {
    for t in tracks.iter_mut() {
        let (u0, u1) = (t.nodes[0][0], t.nodes[t.nodes.len() - 1][0]);
        let steps = (u1 - u0).ceil() as usize;
        let hole = (0..=steps).any(|k| {
            let u = u0 + k as f64;
            let xy = from_uv(o, u, t.v_at(u));
            !covered(xy[0], xy[1])
        });
        t.through_hole |= hole;
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_evaluate_like_v_at() {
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
}
