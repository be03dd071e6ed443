//! A simulated photogrammetric cloud of a [`Scenario`]: the visible surfaces only (terrain with
//! grass in the inter-rows, the canopy walls' tops and sides, the end posts of each row), sampled
//! inside the survey's capture footprints, with seeded Gaussian noise.
//!
//! Sampling is stratified (one jittered point per stratum whose centre is covered), so the point
//! count is known before any random number is drawn: the output is allocated once at its exact
//! size and filled in parallel, deterministically for a given seed, whatever the thread count.
//! The ground under a canopy top is hidden from the camera and gets no points; the canopy's
//! underside is never sampled; missing plants leave gaps; a footprint the survey missed leaves a
//! hole.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vigna_domain::scenario::{Scenario, VineRow};
use vigna_domain::terrain::Terrain;

use crate::cloud::PointCloud;
use crate::geom::{Polyline, Raster};

/// Parameters of the simulated cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Points per m² of horizontal surface (the paper's cloud: about 1500).
    pub density_per_m2: f64,
    /// Standard deviation of the Gaussian noise on each coordinate (m).
    pub noise_m: f64,
    /// Grass in the inter-rows: each ground point is raised by up to this much (m).
    pub grass_height_m: f64,
    /// Density on the vertical canopy sides relative to `density_per_m2` (oblique views see less).
    pub side_density_factor: f64,
    /// Cell of the coverage and canopy masks (m).
    pub mask_cell_m: f64,
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            density_per_m2: 1500.0,
            noise_m: 0.015,
            grass_height_m: 0.2,
            side_density_factor: 0.5,
            mask_cell_m: 0.05,
            seed: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("simulate: {0} must be a positive finite number")]
    BadParameter(&'static str),
    #[error("simulate: footprint {0} has a non-finite vertex")]
    BadFootprint(usize),
    #[error("simulate: the cloud would have {0} points, more than the 500 million allowed")]
    TooLarge(u64),
}

/// One unit of parallel work: a band of ground strata, or one row's canopy.
enum Job<'a> {
    Ground { j0: usize, j1: usize },
    Row(&'a VineRow, Polyline),
}

struct Ctx<'a> {
    scn: &'a Scenario,
    cfg: &'a SimConfig,
    cover: Raster,
    canopy: Raster,
    h: f64,
    x0: f64,
    y0: f64,
    nx: usize,
    z0: f64,
}

/// Samples the scenario's visible surfaces inside `footprints` (ENU quads; an empty slice means
/// the whole parcel), clipped to the parcel boundary.
pub fn simulate_cloud(
    scn: &Scenario,
    footprints: &[[[f64; 2]; 4]],
    cfg: &SimConfig,
) -> Result<PointCloud, SimError> {
    check_config(footprints, cfg)?;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &scn.boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let est = (hi[0] - lo[0]) * (hi[1] - lo[1]) * cfg.density_per_m2 * 1.5;
    if est > 5e8 {
        return Err(SimError::TooLarge(est as u64));
    }
    let cover = coverage_mask(scn, footprints, cfg, lo, hi);
    let lines: Vec<Polyline> = scn
        .rows
        .iter()
        .map(|r| Polyline::new(&r.centerline))
        .collect();
    let canopy = canopy_mask(scn, &lines, cfg, lo, hi);
    let h = 1.0 / cfg.density_per_m2.sqrt();
    let nx = ((hi[0] - lo[0]) / h).ceil() as usize;
    let ny = ((hi[1] - lo[1]) / h).ceil() as usize;
    let z0 = scn
        .ground((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0)
        .round();
    let ctx = Ctx {
        scn,
        cfg,
        cover,
        canopy,
        h,
        x0: lo[0],
        y0: lo[1],
        nx,
        z0,
    };
    let mut jobs: Vec<Job> = Vec::new();
    let band = 64;
    let mut j = 0;
    while j < ny {
        jobs.push(Job::Ground {
            j0: j,
            j1: (j + band).min(ny),
        });
        j += band;
    }
    for (row, line) in scn.rows.iter().zip(lines) {
        jobs.push(Job::Row(row, line));
    }
    let counts: Vec<usize> = jobs.par_iter().map(|job| ctx.run(job, 0, None)).collect();
    let total: usize = counts.iter().sum();
    let mut out = vec![[0f32; 3]; total];
    let mut slices: Vec<&mut [[f32; 3]]> = Vec::with_capacity(jobs.len());
    let mut rest: &mut [[f32; 3]] = &mut out;
    for &c in &counts {
        let (a, b) = rest.split_at_mut(c);
        slices.push(a);
        rest = b;
    }
    jobs.par_iter()
        .zip(slices.into_par_iter())
        .enumerate()
        .for_each(|(k, (job, slice))| {
            ctx.run(job, k as u64, Some(slice));
        });
    Ok(PointCloud::from_local([0.0, 0.0, z0], out))
}

/// The configuration's numbers are finite and in range, and the footprints' vertices finite.
fn check_config(footprints: &[[[f64; 2]; 4]], cfg: &SimConfig) -> Result<(), SimError> {
    for (name, v) in [
        ("density_per_m2", cfg.density_per_m2),
        ("mask_cell_m", cfg.mask_cell_m),
        ("side_density_factor", cfg.side_density_factor),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(SimError::BadParameter(name));
        }
    }
    if !(cfg.noise_m.is_finite() && cfg.noise_m >= 0.0) {
        return Err(SimError::BadParameter("noise_m"));
    }
    if !(cfg.grass_height_m.is_finite() && cfg.grass_height_m >= 0.0) {
        return Err(SimError::BadParameter("grass_height_m"));
    }
    if let Some(i) = footprints
        .iter()
        .position(|q| q.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())))
    {
        return Err(SimError::BadFootprint(i));
    }
    Ok(())
}

/// Where the survey saw the parcel: inside the boundary and, when there are footprints, inside
/// one of them.
fn coverage_mask(
    scn: &Scenario,
    footprints: &[[[f64; 2]; 4]],
    cfg: &SimConfig,
    lo: [f64; 2],
    hi: [f64; 2],
) -> Raster {
    let mut cover = Raster::new(lo, hi, cfg.mask_cell_m);
    cover.fill_polygon(&scn.boundary, 1);
    if !footprints.is_empty() {
        let mut fp = Raster::new(lo, hi, cfg.mask_cell_m);
        for q in footprints {
            fp.fill_polygon(q, 1);
        }
        cover.and(&fp);
    }
    cover
}

/// Where a present plant's canopy top hides the ground (each row's `lines` its centre line).
fn canopy_mask(
    scn: &Scenario,
    lines: &[Polyline],
    cfg: &SimConfig,
    lo: [f64; 2],
    hi: [f64; 2],
) -> Raster {
    let mut canopy = Raster::new(lo, hi, cfg.mask_cell_m);
    for (row, line) in scn.rows.iter().zip(lines) {
        for (a, b) in plant_intervals(row, line.length()) {
            let step = cfg.mask_cell_m / 2.0;
            let w = row.canopy.width_m / 2.0;
            let mut s = a;
            while s <= b {
                let (p, d) = line.at(s);
                let mut t = -w;
                while t <= w {
                    canopy.set([p[0] - d[1] * t, p[1] + d[0] * t], 1);
                    t += step;
                }
                s += step;
            }
        }
    }
    canopy
}

/// The along-row intervals covered by present plants (each plant owns plant_spacing around it),
/// clipped to the centre line, merged when contiguous.
pub(crate) fn plant_intervals(row: &VineRow, length: f64) -> Vec<(f64, f64)> {
    let ps = if row.plants.len() >= 2 {
        (row.plants[1].s_m - row.plants[0].s_m).abs()
    } else {
        length
    };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for p in row.plants.iter().filter(|p| p.present) {
        let a = (p.s_m - ps / 2.0).max(0.0);
        let b = (p.s_m + ps / 2.0).min(length);
        match out.last_mut() {
            Some(last) if a <= last.1 + 1e-9 => last.1 = b,
            _ => out.push((a, b)),
        }
    }
    out
}

/// Where a job's points go: counted only (`out` is `None`), or written with their noise.
struct Emitter<'o> {
    out: Option<&'o mut [[f32; 3]]>,
    /// Points so far.
    n: usize,
    noise: f64,
    z0: f64,
}

impl Emitter<'_> {
    fn writing(&self) -> bool {
        self.out.is_some()
    }

    /// Writes the point (x, y, z) plus noise (three normal draws, for x, y and z in turn).
    fn emit(&mut self, rng: &mut ChaCha8Rng, x: f64, y: f64, z: f64) {
        if let Some(o) = self.out.as_deref_mut() {
            let (ex, ey, ez): (f64, f64, f64) = if self.noise > 0.0 {
                (
                    rng.sample::<f64, _>(StandardNormal) * self.noise,
                    rng.sample::<f64, _>(StandardNormal) * self.noise,
                    rng.sample::<f64, _>(StandardNormal) * self.noise,
                )
            } else {
                (0.0, 0.0, 0.0)
            };
            if let Some(slot) = o.get_mut(self.n) {
                *slot = [(x + ex) as f32, (y + ey) as f32, (z + ez - self.z0) as f32];
            }
        }
        self.n += 1;
    }

    /// Counts a point without drawing or writing it.
    fn count(&mut self) {
        self.n += 1;
    }
}

impl Ctx<'_> {
    /// Counts (`out == None`) or writes the points of one job; both walk the same strata.
    fn run(&self, job: &Job, k: u64, out: Option<&mut [[f32; 3]]>) -> usize {
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.cfg.seed ^ (k.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        let mut em = Emitter {
            out,
            n: 0,
            noise: self.cfg.noise_m,
            z0: self.z0,
        };
        match job {
            Job::Ground { j0, j1 } => self.ground(*j0, *j1, &mut rng, &mut em),
            Job::Row(row, line) => {
                self.canopy_walls(row, line, &mut rng, &mut em);
                self.end_posts(row, line, &mut rng, &mut em);
            }
        }
        em.n
    }

    /// The ground strata of rows `j0..j1` that are covered and not under a canopy top, with
    /// grass.
    fn ground(&self, j0: usize, j1: usize, rng: &mut ChaCha8Rng, em: &mut Emitter) {
        for j in j0..j1 {
            let yc = self.y0 + (j as f64 + 0.5) * self.h;
            for i in 0..self.nx {
                let xc = self.x0 + (i as f64 + 0.5) * self.h;
                if self.cover.get([xc, yc]) == 0 || self.canopy.get([xc, yc]) != 0 {
                    continue;
                }
                if em.writing() {
                    let x = xc + (rng.random::<f64>() - 0.5) * self.h;
                    let y = yc + (rng.random::<f64>() - 0.5) * self.h;
                    let z = self.scn.terrain.height(x, y)
                        + rng.random::<f64>() * self.cfg.grass_height_m;
                    em.emit(rng, x, y, z);
                } else {
                    em.count();
                }
            }
        }
    }

    /// A row's canopy where plants are present: per stratum along the row, its top surface, then
    /// its two sides from the canopy's bottom to its top.
    fn canopy_walls(&self, row: &VineRow, line: &Polyline, rng: &mut ChaCha8Rng, em: &mut Emitter) {
        let c = row.canopy;
        let w = c.width_m / 2.0;
        let h = self.h;
        let hv = self.h / self.cfg.side_density_factor.sqrt();
        let len = line.length();
        for (a, b) in plant_intervals(row, len) {
            let ns = ((b - a) / h).round().max(1.0) as usize;
            let ds = (b - a) / ns as f64;
            let nt = (2.0 * w / h).round().max(1.0) as usize;
            let dt = 2.0 * w / nt as f64;
            let nz = ((c.top_m - c.bottom_m) / hv).round().max(1.0) as usize;
            let dz = (c.top_m - c.bottom_m) / nz as f64;
            for is in 0..ns {
                let sc = a + (is as f64 + 0.5) * ds;
                // Top surface.
                for it in 0..nt {
                    let tc = -w + (it as f64 + 0.5) * dt;
                    let (p, d) = line.at(sc);
                    if self.cover.get([p[0] - d[1] * tc, p[1] + d[0] * tc]) == 0 {
                        continue;
                    }
                    if em.writing() {
                        let s = sc + (rng.random::<f64>() - 0.5) * ds;
                        let t = tc + (rng.random::<f64>() - 0.5) * dt;
                        let (p, d) = line.at(s);
                        let (x, y) = (p[0] - d[1] * t, p[1] + d[0] * t);
                        let z = self.scn.terrain.height(x, y) + c.top_m;
                        em.emit(rng, x, y, z);
                    } else {
                        em.count();
                    }
                }
                // The two sides, from the canopy's bottom to its top.
                for side in [-w, w] {
                    let (p, d) = line.at(sc);
                    if self.cover.get([p[0] - d[1] * side, p[1] + d[0] * side]) == 0 {
                        continue;
                    }
                    for iz in 0..nz {
                        if em.writing() {
                            let s = sc + (rng.random::<f64>() - 0.5) * ds;
                            let zc = c.bottom_m + (iz as f64 + rng.random::<f64>()) * dz;
                            let (p, d) = line.at(s);
                            let (x, y) = (p[0] - d[1] * side, p[1] + d[0] * side);
                            let z = self.scn.terrain.height(x, y) + zc;
                            em.emit(rng, x, y, z);
                        } else {
                            em.count();
                        }
                    }
                }
            }
        }
    }

    /// End posts: 0.1 m square, from the ground to the canopy's top, at both ends of a row.
    fn end_posts(&self, row: &VineRow, line: &Polyline, rng: &mut ChaCha8Rng, em: &mut Emitter) {
        let c = row.canopy;
        let hv = self.h / self.cfg.side_density_factor.sqrt();
        let len = line.length();
        let post = 0.05;
        for s_end in [0.0, len] {
            let (p, d) = line.at(s_end);
            if self.cover.get(p) == 0 {
                continue;
            }
            let g = self.scn.terrain.height(p[0], p[1]);
            let nzp = (c.top_m / hv).round().max(1.0) as usize;
            let nq = ((2.0 * post) / hv).ceil().max(1.0) as usize;
            for face in 0..4 {
                for iq in 0..nq {
                    for iz in 0..nzp {
                        if em.writing() {
                            let q = -post
                                + (iq as f64 + rng.random::<f64>()) * (2.0 * post / nq as f64);
                            let (a, t) = match face {
                                0 => (q, -post),
                                1 => (q, post),
                                2 => (-post, q),
                                _ => (post, q),
                            };
                            let x = p[0] + d[0] * a - d[1] * t;
                            let y = p[1] + d[1] * a + d[0] * t;
                            let z = g + (iz as f64 + rng.random::<f64>()) * c.top_m / nzp as f64;
                            em.emit(rng, x, y, z);
                        } else {
                            em.count();
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SimConfig {
        SimConfig {
            density_per_m2: 30.0,
            ..SimConfig::default()
        }
    }

    #[test]
    fn density_heights_and_determinism() {
        let scn = Scenario::barolo();
        let cfg = small();
        let a = simulate_cloud(&scn, &[], &cfg).unwrap();
        let b = simulate_cloud(&scn, &[], &cfg).unwrap();
        assert_eq!(a, b);
        let area = vigna_domain::polygon::signed_area(&scn.boundary);
        // Ground plus canopy tops cover the parcel once; sides and posts add to it.
        let per_m2 = a.len() as f64 / area;
        assert!(
            per_m2 > 0.97 * cfg.density_per_m2 && per_m2 < 1.6 * cfg.density_per_m2,
            "{per_m2}"
        );
        // Heights above the true ground: nothing below the noise, nothing above the canopy top.
        let off = a.offset();
        let (mut low, mut canopy) = (0usize, 0usize);
        for p in a.points() {
            let (x, y, z) = (
                p[0] as f64 + off[0],
                p[1] as f64 + off[1],
                p[2] as f64 + off[2],
            );
            let hag = z - scn.ground(x, y);
            assert!(hag > -0.1 && hag < 2.1, "{hag}");
            if hag < 0.3 {
                low += 1;
            }
            if hag > 0.5 {
                canopy += 1;
            }
        }
        assert!(low > canopy && canopy > a.len() / 10, "{low} {canopy}");
        let c = simulate_cloud(&scn, &[], &SimConfig { seed: 2, ..cfg }).unwrap();
        assert_eq!(c.len(), a.len());
        assert_ne!(c, a);
    }

    #[test]
    fn a_missed_footprint_leaves_a_hole() {
        let scn = Scenario::barolo();
        // Two captures covering the west and east thirds; the middle is missed.
        let fps = [
            [[-90.0, -60.0], [-20.0, -60.0], [-20.0, 60.0], [-90.0, 60.0]],
            [[20.0, -60.0], [90.0, -60.0], [90.0, 60.0], [20.0, 60.0]],
        ];
        let c = simulate_cloud(&scn, &fps, &small()).unwrap();
        let off = c.offset();
        assert!(
            c.points()
                .iter()
                .all(|p| (p[0] as f64 + off[0]).abs() > 19.8)
        );
        let full = simulate_cloud(&scn, &[], &small()).unwrap();
        assert!(c.len() < full.len() * 3 / 4);
        assert!(matches!(
            simulate_cloud(
                &scn,
                &[],
                &SimConfig {
                    density_per_m2: f64::NAN,
                    ..small()
                }
            ),
            Err(SimError::BadParameter(_))
        ));
        let bad = [[[f64::INFINITY, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]];
        assert_eq!(
            simulate_cloud(&scn, &bad, &small()),
            Err(SimError::BadFootprint(0))
        );
    }
}
