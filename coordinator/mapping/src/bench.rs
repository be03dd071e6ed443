//! The map-build benchmark: the whole pipeline on a simulated cloud of the Barolo parcel (about
//! 1.07 ha; at the paper's 1500 points/m² about 16 million points). Wall time with
//! `std::time::Instant` (this module only); peak memory from `/proc/self/status` (VmHWM).

use std::time::Instant;

use serde::Serialize;
use vigna_domain::scenario::Scenario;

use crate::pipeline::{MapConfig, MapError, build_map};
use crate::quality::{QualityFigures, quality};
use crate::simulate::{SimConfig, SimError, simulate_cloud};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Map(#[from] MapError),
}

/// The figures of one benchmark run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapBenchFigures {
    pub points: u64,
    /// The cloud as 3 × f32 per point (bytes).
    pub raw_bytes: u64,
    pub density_per_m2: f64,
    pub threads: usize,
    pub simulate_s: f64,
    /// The whole `build_map` (ground, canopy, rows, meshes, grid, encoding for its size).
    pub build_s: f64,
    pub points_per_s: f64,
    /// CPU time of the build, all threads (s): on a loaded machine, points / (build_cpu_s / 2)
    /// is what two free cores would do.
    pub build_cpu_s: Option<f64>,
    pub points_per_cpu_s: Option<f64>,
    /// VmRSS after the simulation, before the build (bytes); `None` without /proc.
    pub rss_before_build_bytes: Option<u64>,
    /// VmHWM, the process's peak resident memory, after the build (bytes).
    pub peak_rss_bytes: Option<u64>,
    /// peak_rss_bytes / raw_bytes (target < 2).
    pub peak_over_raw: Option<f64>,
    pub quality: QualityFigures,
}

/// User + system CPU time of the whole process (s), from /proc/self/stat (USER_HZ = 100).
fn cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ut: f64 = f.get(11)?.parse().ok()?;
    let st: f64 = f.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

fn proc_status_kb(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs the benchmark on the built-in Barolo scenario at `density_per_m2`.
pub fn run_map_bench(density_per_m2: f64, seed: u64) -> Result<MapBenchFigures, BenchError> {
    let scn = Scenario::barolo();
    let sim = SimConfig {
        density_per_m2,
        seed,
        ..SimConfig::default()
    };
    let t0 = Instant::now();
    let cloud = simulate_cloud(&scn, &[], &sim)?;
    let simulate_s = t0.elapsed().as_secs_f64();
    let rss_before = proc_status_kb("VmRSS:").map(|k| k * 1024);
    let cfg = MapConfig {
        origin: scn.spec.origin,
        ..MapConfig::default()
    };
    let c1 = cpu_s();
    let t1 = Instant::now();
    let (map, fig) = build_map(&cloud, Some(&scn.boundary), &cfg)?;
    let build_s = t1.elapsed().as_secs_f64();
    let build_cpu_s = match (c1, cpu_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let peak = proc_status_kb("VmHWM:").map(|k| k * 1024);
    let raw = cloud.raw_bytes();
    Ok(MapBenchFigures {
        points: cloud.len() as u64,
        raw_bytes: raw,
        density_per_m2,
        threads: rayon::current_num_threads(),
        simulate_s,
        build_s,
        points_per_s: cloud.len() as f64 / build_s.max(1e-9),
        build_cpu_s,
        points_per_cpu_s: build_cpu_s.map(|c| cloud.len() as f64 / c.max(1e-9)),
        rss_before_build_bytes: rss_before,
        peak_rss_bytes: peak,
        peak_over_raw: peak.map(|p| p as f64 / raw.max(1) as f64),
        quality: quality(&map, &fig, &scn, build_s),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_benchmark_runs_at_a_low_density() {
        let f = run_map_bench(20.0, 3).unwrap();
        assert!(f.points > 150_000, "{}", f.points);
        assert_eq!(f.raw_bytes, f.points * 12);
        assert!(f.points_per_s > 0.0);
        assert_eq!(f.quality.rows_truth, 16);
    }
}
