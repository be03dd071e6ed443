//! Step 4c, one row's model: its centre line and ends, and the low-complexity mesh of eq. 21
//! (cross-sections every Δs, each trimmed of its noise and replaced by its minimum-area enclosing
//! c-gon, consecutive c-gons joined by 2c triangles), with its width, height, volume and gaps.

use rayon::prelude::*;
use serde::Serialize;

use super::MapConfig;
use super::ground::GroundModel;
use super::orientation::{Orientation, from_uv, to_uv};
use super::rows::{RowTrack, TrackEval};
use crate::geom;
use vigna_domain::stats::percentile_unsorted;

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
        // no projection in the band (only NaN points): a NaN limit, which drops every point
        *lim = percentile_unsorted(&mut proj[..n], 0.5).unwrap_or(f64::NAN);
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
    let (uvh, umin0, umax0) = row_frame(points, track, o);
    // 1 m bins along the row: counts and mean across-row position.
    let bins = along_bins(&uvh, umin0, umax0);
    let (first, last, umin, umax) = row_extent(&uvh, &bins, umin0)?;
    let corr = CentreOffset::new(&bins, first, last, umin0)?;
    let center_v = |u: f64| -> f64 { track.v_at(u) + corr.at(u) };
    // Centre line every ≤ 2 m.
    let npieces = ((umax - umin) / 2.0).ceil().max(1.0) as usize;
    let centerline: Vec<[f64; 2]> = (0..=npieces)
        .map(|k| {
            let u = umin + (umax - umin) * k as f64 / npieces as f64;
            from_uv(o, u, center_v(u))
        })
        .collect();
    let length_m = vigna_domain::polygon::polyline_length(&centerline);
    let ends = [centerline[0], centerline[centerline.len() - 1]];
    // Cross-sections.
    let ds = cfg.section_m;
    let nsec = ((umax - umin) / ds).ceil().max(1.0) as usize;
    let Sections { buf, start, su } = section_points(uvh, &corr, umin, umax, ds, nsec);
    let polys = section_polygons(buf, &start, cfg);
    let vertex = |u: f64, q: [f64; 2]| -> [f64; 3] {
        let xy = from_uv(o, u, center_v(u) + q[0]);
        [xy[0], xy[1], ground.height(xy[0], xy[1]) + q[1]]
    };
    let mesh = RowMesh::build(&polys, &su, umin, ds, cfg.cgon_vertices, &vertex);
    let RowMesh {
        sections,
        vertices: mesh_vertices,
        triangles: mesh_triangles,
        volume,
        empty,
    } = mesh;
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
        // (one width and one top per section, and there are sections)
        width_m: percentile_unsorted(&mut widths, 0.5)?,
        height_m: percentile_unsorted(&mut tops, 0.5)?,
        volume_m3: volume,
        gap_fraction: empty as f64 / nsec as f64,
        mesh_vertices,
        mesh_triangles,
        sections,
    })
}

/// The row's points as (u, v, height, the track's v at u), and their extent in u.
fn row_frame(points: &[[f32; 3]], track: &RowTrack, o: &Orientation) -> (Vec<[f64; 4]>, f64, f64) {
    let tv = TrackEval::new(track);
    let mut uvh: Vec<[f64; 4]> = Vec::with_capacity(points.len());
    let (mut umin0, mut umax0) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        let (u, v) = to_uv(o, p[0] as f64, p[1] as f64);
        uvh.push([u, v, p[2] as f64, tv.v_at(u)]);
        umin0 = umin0.min(u);
        umax0 = umax0.max(u);
    }
    (uvh, umin0, umax0)
}

/// 1 m bins along the row from `umin0`: each bin's point count and sum of offsets from the track.
fn along_bins(uvh: &[[f64; 4]], umin0: f64, umax0: f64) -> Vec<(usize, f64)> {
    let nbins = ((umax0 - umin0).floor() as usize) + 1;
    let mut bins = vec![(0usize, 0.0f64); nbins];
    for p in uvh {
        let b = ((p[0] - umin0) as usize).min(nbins - 1);
        bins[b].0 += 1;
        bins[b].1 += p[1] - p[3];
    }
    bins
}

/// The row's ends: the first and last bin with at least 5 % of the median bin's points (and 3),
/// and the extent in u of the points from the first to the last. `None` when none is strong or
/// the extent is empty.
fn row_extent(
    uvh: &[[f64; 4]],
    bins: &[(usize, f64)],
    umin0: f64,
) -> Option<(usize, usize, f64, f64)> {
    let mut nonzero: Vec<f64> = bins
        .iter()
        .filter(|b| b.0 > 0)
        .map(|b| b.0 as f64)
        .collect();
    // no non-empty bin: no extent (as no bin would be strong)
    let med = percentile_unsorted(&mut nonzero, 0.5)?;
    let strong = |b: &(usize, f64)| b.0 as f64 >= 0.05 * med && b.0 >= 3;
    let first = bins.iter().position(strong)?;
    let last = bins.iter().rposition(strong)?;
    let (ua, ub) = (umin0 + first as f64, umin0 + last as f64 + 1.0);
    let (mut umin, mut umax) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in uvh {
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
    Some((first, last, umin, umax))
}

/// The centre line's offset from the track along the row: per 1 m bin from `first` to `last`,
/// the mean offset of its points smoothed over ±2 bins, interpolated across bins without points.
struct CentreOffset {
    sm: Vec<f64>,
    /// u of the first bin's centre.
    sm0: f64,
}

impl CentreOffset {
    fn new(bins: &[(usize, f64)], first: usize, last: usize, umin0: f64) -> Option<Self> {
        let nbins = bins.len();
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
        Some(Self {
            sm,
            sm0: umin0 + first as f64 + 0.5,
        })
    }

    /// The centre's offset from the track at u.
    #[inline]
    fn at(&self, u: f64) -> f64 {
        let (sm, sm0) = (&self.sm, self.sm0);
        let f = (u - sm0).clamp(0.0, (sm.len() - 1) as f64);
        let k = (f as usize).min(sm.len().saturating_sub(2));
        if sm.len() == 1 {
            sm[0]
        } else {
            sm[k] + (f - k as f64) * (sm[k + 1] - sm[k])
        }
    }
}

/// The points of a row's `nsec` cross-sections, in one buffer.
struct Sections {
    /// (across the centre line, height above ground), section after section, each section's
    /// in the points' order.
    buf: Vec<[f64; 2]>,
    /// Section k's points are `buf[start[k]..start[k + 1]]`.
    start: Vec<usize>,
    /// Each section's extent in u (its points' lowest and highest u).
    su: Vec<(f64, f64)>,
}

/// Sorts the points of [umin, umax] into sections of `ds` from `umin`; the others are left out.
fn section_points(
    uvh: Vec<[f64; 4]>,
    corr: &CentreOffset,
    umin: f64,
    umax: f64,
    ds: f64,
    nsec: usize,
) -> Sections {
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
        buf[next[k]] = [p[1] - (p[3] + corr.at(p[0])), p[2]];
        next[k] += 1;
    }
    Sections {
        buf,
        start: sec_start,
        su,
    }
}

/// Each section's c-gon (eq. 21) after the noise trim; empty for a section with fewer than
/// `cfg.min_section_points` points. The sections are trimmed and sorted in place in `buf`.
fn section_polygons(
    mut buf: Vec<[f64; 2]>,
    sec_start: &[usize],
    cfg: &MapConfig,
) -> Vec<Vec<[f64; 2]>> {
    let nsec = sec_start.len() - 1;
    let mut secs: Vec<&mut [[f64; 2]]> = Vec::with_capacity(nsec);
    let mut rest: &mut [[f64; 2]] = &mut buf;
    for k in 0..nsec {
        let (a, b) = std::mem::take(&mut rest).split_at_mut(sec_start[k + 1] - sec_start[k]);
        secs.push(a);
        rest = b;
    }
    secs.into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(scratch, count), pts| {
                if pts.len() < cfg.min_section_points {
                    return vec![];
                }
                let n = trim_section(pts, cfg.surface_band_m);
                let pts = &mut pts[..n];
                sort_like_hull(pts, scratch, count);
                geom::enclosing_cgon(pts, cfg.cgon_vertices)
            },
        )
        .collect()
}

/// The row's mesh from its sections' c-gons: each run of non-empty sections becomes a closed
/// tube (2c triangles between consecutive c-gons, a fan at each end); the volume by the
/// trapezoid rule along each run; empty sections counted.
struct RowMesh {
    /// (u, c-gon) of every non-empty section.
    sections: Vec<(f64, Vec<[f64; 2]>)>,
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    volume: f64,
    empty: usize,
}

impl RowMesh {
    /// `vertex(u, (across, height))` places a c-gon's vertex in local x, y, z.
    fn build(
        polys: &[Vec<[f64; 2]>],
        su: &[(f64, f64)],
        umin: f64,
        ds: f64,
        c: usize,
        vertex: &impl Fn(f64, [f64; 2]) -> [f64; 3],
    ) -> Self {
        let mut mesh = RowMesh {
            sections: vec![],
            vertices: vec![],
            triangles: vec![],
            volume: 0.0,
            empty: 0,
        };
        let nsec = polys.len();
        let mut k = 0;
        while k < nsec {
            if polys[k].is_empty() {
                mesh.empty += 1;
                k += 1;
                continue;
            }
            let start = k;
            while k < nsec && !polys[k].is_empty() {
                k += 1;
            }
            let end = k; // exclusive
            // The u of each section of the run: its points' first and last u at the ends.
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
            mesh.add_volume(&polys[start..end], &us, su[start], ds);
            let base = mesh.add_sections(&polys[start..end], &us, vertex);
            mesh.add_tube_triangles(base, c as u32, (end - start) as u32);
        }
        mesh
    }

    /// Adds the volume of a run of non-empty sections at `us`: the trapezoid rule between them,
    /// or for a single section its area over its points' extent `su0` (at least Δs / 2).
    fn add_volume(&mut self, polys: &[Vec<[f64; 2]>], us: &[f64], su0: (f64, f64), ds: f64) {
        let areas: Vec<f64> = polys
            .iter()
            .map(|p| vigna_domain::polygon::signed_area(p))
            .collect();
        if polys.len() == 1 {
            self.volume += areas[0] * (su0.1 - su0.0).max(ds * 0.5);
        } else {
            for i in 0..polys.len() - 1 {
                self.volume += (us[i + 1] - us[i]) * (areas[i] + areas[i + 1]) / 2.0;
            }
        }
    }

    /// Adds the sections of a run and their vertices; returns the index of the run's first
    /// vertex.
    fn add_sections(
        &mut self,
        polys: &[Vec<[f64; 2]>],
        us: &[f64],
        vertex: &impl Fn(f64, [f64; 2]) -> [f64; 3],
    ) -> u32 {
        let base = self.vertices.len() as u32;
        for (i, poly) in polys.iter().enumerate() {
            for q in poly {
                self.vertices.push(vertex(us[i], *q));
            }
            self.sections.push((us[i], poly.clone()));
        }
        base
    }

    /// The triangles of a tube of `nstrip` c-gons of `cc` vertices from vertex `base`: end caps
    /// (fans, the start one facing backwards), then 2c triangles between consecutive c-gons.
    fn add_tube_triangles(&mut self, base: u32, cc: u32, nstrip: u32) {
        for t in 1..cc - 1 {
            self.triangles.push([base, base + t + 1, base + t]);
            let l = base + (nstrip - 1) * cc;
            self.triangles.push([l, l + t, l + t + 1]);
        }
        for s in 0..nstrip - 1 {
            let a = base + s * cc;
            let b = a + cc;
            for i in 0..cc {
                let j = (i + 1) % cc;
                self.triangles.push([a + i, a + j, b + j]);
                self.triangles.push([a + i, b + j, b + i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_sort_like_the_hull() {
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
    }

    #[test]
    fn box_row_volume() {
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
    }
}
