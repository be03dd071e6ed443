//! The allocation benchmarks behind `vigna bench alloc --json` (the only module that reads the
//! clock):
//! - `small`: the 17 inter-rows of the 16-row Barolo parcel (PAPER-FACTS.md: 2.5 m spacing,
//!   rows of about 118 m), 2 UGVs (1.5 m/s, R = 1.77 m, 8 h) and 2 quadrotors (3 m/s, 20 min),
//!   some passes UGV-only (spraying) and some UAV-only (steep); the heuristic is checked against
//!   the exact optimum (target: within 5 % in ≤ 5 ms);
//! - `large`: 2000 segment tasks on 250 inter-rows and 100 vehicles (60 UGVs, 40 quadrotors),
//!   with the gap to the lower bound (target: ≤ 1 s).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::bound::lower_bound;
use crate::cost::HeadlandCost;
use crate::error::AllocError;
use crate::exact::solve_exact;
use crate::model::{PassDirection, Point, Requirement, Task, Vehicle, VehicleKind, WorkKind};
use crate::solve::{AllocConfig, allocate};

/// The paper's 4WS minimum turning radius, 1.5 / (2 tan 23°).
pub const UGV_TURN_RADIUS_M: f64 = 1.77;
/// Row spacing of the Barolo parcel.
pub const ROW_SPACING_M: f64 = 2.5;

/// A vineyard-like instance.
#[derive(Debug, Clone)]
pub struct Instance {
    pub tasks: Vec<Task>,
    pub vehicles: Vec<Vehicle>,
    pub cost: HeadlandCost,
}

fn vehicle(id: String, kind: VehicleKind, start: Point) -> Vehicle {
    let (speed, endurance) = match kind {
        VehicleKind::Ugv => (1.5, 8.0 * 3600.0),
        VehicleKind::Quadrotor => (3.0, 20.0 * 60.0),
    };
    Vehicle {
        id,
        kind,
        capabilities: [WorkKind::Scouting, WorkKind::Spraying].into(),
        speed_mps: speed,
        endurance_s: endurance,
        start,
        start_inter_row: None,
    }
}

/// Inter-rows running east, stacked north every 2.5 m, with ragged ends (a sloped parcel).
fn field(rng: &mut ChaCha8Rng, count: usize, mean_len: f64) -> HeadlandCost {
    let mut h = HeadlandCost::parallel(
        Point::new(0.0, 0.0),
        0.0,
        ROW_SPACING_M,
        mean_len,
        count,
        UGV_TURN_RADIUS_M,
    );
    for l in &mut h.inter_rows {
        let a = rng.random_range(-6.0..6.0);
        let b = rng.random_range(-6.0..6.0);
        l.end_a.east += a;
        l.end_b.east += b;
    }
    h
}

fn requirement(rng: &mut ChaCha8Rng, ugv_only: f64, uav_only: f64) -> (Requirement, WorkKind) {
    let x: f64 = rng.random();
    if x < ugv_only {
        (Requirement::UgvOnly, WorkKind::Spraying)
    } else if x < ugv_only + uav_only {
        (Requirement::UavOnly, WorkKind::Scouting)
    } else {
        (Requirement::Either, WorkKind::Scouting)
    }
}

/// 17 whole-row passes, 2 UGVs and 2 quadrotors starting west of the parcel.
pub fn small_instance(seed: u64) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cost = field(&mut rng, 17, 118.0);
    let tasks = cost
        .inter_rows
        .iter()
        .enumerate()
        .map(|(i, l)| {
            // Passes 1, 6, 11 need the UGV (spraying); the top of the hill (14..) is too steep.
            let (req, work) = match i {
                1 | 6 | 11 => (Requirement::UgvOnly, WorkKind::Spraying),
                14.. => (Requirement::UavOnly, WorkKind::Scouting),
                _ => requirement(&mut rng, 0.2, 0.0),
            };
            Task {
                id: format!("pass-{i:02}"),
                inter_row: i as u32,
                segment: None,
                work,
                direction: PassDirection::Either,
                length_m: l.end_a.dist(l.end_b),
                entry: l.end_a,
                exit: l.end_b,
                requirement: req,
            }
        })
        .collect();
    let vehicles = vec![
        vehicle("ugv-1".into(), VehicleKind::Ugv, Point::new(-8.0, -4.0)),
        vehicle("ugv-2".into(), VehicleKind::Ugv, Point::new(-8.0, -2.0)),
        vehicle(
            "q4t-1".into(),
            VehicleKind::Quadrotor,
            Point::new(-10.0, -4.0),
        ),
        vehicle(
            "q4t-2".into(),
            VehicleKind::Quadrotor,
            Point::new(-10.0, -2.0),
        ),
    ];
    Instance {
        tasks,
        vehicles,
        cost,
    }
}

/// 2000 segment tasks (250 inter-rows × 8 segments of 15 m) and 100 vehicles spread along the
/// west headland.
pub fn large_instance(seed: u64) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rows = 250;
    let segs = 8;
    let cost = field(&mut rng, rows, 120.0);
    let mut tasks = Vec::with_capacity(rows * segs);
    for (i, l) in cost.inter_rows.iter().enumerate() {
        let len = l.end_a.dist(l.end_b);
        for j in 0..segs {
            let (f0, f1) = (j as f64 / segs as f64, (j + 1) as f64 / segs as f64);
            let (req, work) = requirement(&mut rng, 0.15, 0.15);
            tasks.push(Task {
                id: format!("r{i:03}-s{j}"),
                inter_row: i as u32,
                segment: Some([f0 * len, f1 * len]),
                work,
                direction: PassDirection::Either,
                length_m: (f1 - f0) * len,
                entry: l.end_a.lerp(l.end_b, f0),
                exit: l.end_a.lerp(l.end_b, f1),
                requirement: req,
            });
        }
    }
    let width = rows as f64 * ROW_SPACING_M;
    let mut vehicles = Vec::with_capacity(100);
    for k in 0..100 {
        let kind = if k % 5 < 3 {
            VehicleKind::Ugv
        } else {
            VehicleKind::Quadrotor
        };
        let north = (k as f64 + 0.5) / 100.0 * width;
        vehicles.push(vehicle(format!("v{k:03}"), kind, Point::new(-10.0, north)));
    }
    Instance {
        tasks,
        vehicles,
        cost,
    }
}

/// CPU time of this process in seconds (user + system, from `/proc/self/stat`, in Linux's
/// fixed 100 Hz USER_HZ ticks); `None` where unavailable. The machine may be shared, so the
/// benchmarks report it beside the wall-clock percentiles.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Figures of the 17-pass benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct SmallBench {
    pub tasks: usize,
    pub vehicles: usize,
    pub runs: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    /// Mean CPU time per run (process CPU over all runs), microseconds, when available.
    pub cpu_mean_us: Option<f64>,
    pub makespan_s: f64,
    pub optimal_makespan_s: f64,
    /// `makespan / optimal − 1`.
    pub excess_over_optimal: f64,
    pub within_5_percent: bool,
    pub within_5_ms: bool,
    pub exact_solve_ms: f64,
    pub lower_bound_s: f64,
    pub total_distance_m: f64,
}

/// Figures of the 2000-task benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct LargeBench {
    pub tasks: usize,
    pub vehicles: usize,
    pub runs: usize,
    /// Solve time (construction + local search + bound), microseconds.
    pub p50_us: f64,
    pub p99_us: f64,
    /// Mean CPU time per run (process CPU over all runs), microseconds, when available.
    pub cpu_mean_us: Option<f64>,
    /// Of which the lower bound, microseconds (one run).
    pub bound_us: f64,
    pub makespan_s: f64,
    pub lower_bound_s: f64,
    /// `(makespan − bound) / bound`.
    pub gap: f64,
    pub unassigned: usize,
    pub within_1_s: bool,
    pub total_distance_m: f64,
}

/// Both benchmarks.
#[derive(Debug, Clone, Serialize)]
pub struct AllocBench {
    pub small: SmallBench,
    pub large: LargeBench,
}

/// Run the 17-pass benchmark `runs` times (at least 1).
pub fn bench_small(runs: usize) -> Result<SmallBench, AllocError> {
    let inst = small_instance(17);
    let cfg = AllocConfig::default();
    let mut times = Vec::with_capacity(runs.max(1));
    let mut plan = None;
    let cpu0 = process_cpu_s();
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        let p = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        plan = Some(p);
    }
    let cpu_mean_us = cpu0
        .zip(process_cpu_s())
        .map(|(a, b)| (b - a) * 1e6 / times.len() as f64);
    let plan = plan.ok_or_else(|| AllocError::InvalidInput("no run".into()))?;
    times.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let exact = solve_exact(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
    let exact_ms = t0.elapsed().as_secs_f64() * 1e3;
    let excess = plan.makespan_s / exact.makespan_s - 1.0;
    let p99 = percentile(&times, 0.99);
    Ok(SmallBench {
        tasks: inst.tasks.len(),
        vehicles: inst.vehicles.len(),
        runs: times.len(),
        p50_us: percentile(&times, 0.5),
        p99_us: p99,
        cpu_mean_us,
        makespan_s: plan.makespan_s,
        optimal_makespan_s: exact.makespan_s,
        excess_over_optimal: excess,
        within_5_percent: excess <= 0.05,
        within_5_ms: p99 <= 5000.0,
        exact_solve_ms: exact_ms,
        lower_bound_s: plan.lower_bound_s.unwrap_or(0.0),
        total_distance_m: plan.total_distance_m,
    })
}

/// Run the 2000-task benchmark `runs` times (at least 1).
pub fn bench_large(runs: usize) -> Result<LargeBench, AllocError> {
    let inst = large_instance(2000);
    let cfg = AllocConfig::default();
    let mut times = Vec::with_capacity(runs.max(1));
    let mut plan = None;
    let cpu0 = process_cpu_s();
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        let p = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        plan = Some(p);
    }
    let cpu_mean_us = cpu0
        .zip(process_cpu_s())
        .map(|(a, b)| (b - a) * 1e6 / times.len() as f64);
    let plan = plan.ok_or_else(|| AllocError::InvalidInput("no run".into()))?;
    times.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let lb = lower_bound(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
    let bound_us = t0.elapsed().as_secs_f64() * 1e6;
    let p99 = percentile(&times, 0.99);
    let lbv = plan.lower_bound_s.unwrap_or(lb.value_s);
    Ok(LargeBench {
        tasks: inst.tasks.len(),
        vehicles: inst.vehicles.len(),
        runs: times.len(),
        p50_us: percentile(&times, 0.5),
        p99_us: p99,
        cpu_mean_us,
        bound_us,
        makespan_s: plan.makespan_s,
        lower_bound_s: lbv,
        gap: plan.gap.unwrap_or(f64::NAN),
        unassigned: plan.unassigned.len(),
        within_1_s: p99 <= 1e6,
        total_distance_m: plan.total_distance_m,
    })
}

/// Both benchmarks with the default run counts (500 small, 3 large).
pub fn run() -> Result<AllocBench, AllocError> {
    Ok(AllocBench {
        small: bench_small(500)?,
        large: bench_large(3)?,
    })
}
