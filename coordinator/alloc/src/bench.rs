//! The allocation benchmarks behind `vigna bench alloc --json` (the only module that reads the
//! clock):
//! - `small`: the 17 inter-rows of the 16-row Barolo parcel (PAPER-FACTS.md: 2.5 m spacing,
//!   rows of about 118 m), 2 UGVs (1.5 m/s, R = 1.77 m, 8 h) and 2 quadrotors (3 m/s, 20 min),
//!   some passes UGV-only (spraying) and some UAV-only (steep); the heuristic is checked against
//!   the exact optimum (target: within 5 % in ≤ 5 ms);
//! - `large`: 2000 segment tasks on 250 inter-rows and 100 vehicles (60 UGVs, 40 quadrotors),
//!   with the gap to the lower bound, the search given a budget of 0.85 s of process CPU time
//!   (the machine is shared: CPU time is what the search gets; the wall time is reported too),
//!   the classic search's result beside it, and, when asked ([`BenchOptions::ortools`]),
//!   OR-Tools' routing solver on the same instance at 1 s and 10 s, each limit solved from
//!   scratch and from our plan (the hint, [`OrToolsBench::hint`]), with ours beside each run
//!   in [`LargeBench::comparison`];
//! - `repair`: the large plan after 60 s of work with 10 vehicles lost, repaired through
//!   [`crate::repair`] within 0.3 s of CPU.
//!
//! [`run_with`] also writes the large instance as JSON ([`BenchOptions::export`]).

use std::path::PathBuf;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::bound::{LowerBound, lower_bound};
use crate::cost::HeadlandCost;
use crate::error::AllocError;
use crate::exact::solve_exact;
use crate::export::export_instance;
use crate::model::{PassDirection, Point, Requirement, Task, Vehicle, VehicleKind, WorkKind};
use crate::ortools::{OrToolsOptions, OrToolsReport, run_ortools_with};
use crate::plan::Plan;
use crate::realloc::{Progress, RepairRequest, VehicleState, repair};
use crate::solve::{
    AllocConfig, Clock, SearchTrace, SolveOptions, Strategy, TimeBudget, allocate, allocate_traced,
};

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
    /// Solve time (problem set-up, bound, construction and search), wall clock, microseconds.
    pub p50_us: f64,
    pub p99_us: f64,
    /// Mean CPU time per run (process CPU over all runs), microseconds, when available.
    pub cpu_mean_us: Option<f64>,
    /// The search's budget, s of process CPU time (the budget clock).
    pub budget_cpu_s: f64,
    /// Of which the lower bound, microseconds (one run).
    pub bound_us: f64,
    pub makespan_s: f64,
    pub lower_bound_s: f64,
    /// The bound's parts: longest single task, per-class load, corridor cover.
    pub bound: LowerBound,
    /// `(makespan − bound) / bound`.
    pub gap: f64,
    pub unassigned: usize,
    /// Every run's CPU time at most 1 s.
    pub within_1_s: bool,
    pub gap_within_0_15: bool,
    pub total_distance_m: f64,
    /// The large search's figures (construction makespan, iterations) of the last run.
    pub trace: Option<SearchTrace>,
    /// The classic search alone (construction and local search, `Strategy::Classic`, its
    /// default evaluation cap), for comparison.
    pub classic_makespan_s: f64,
    pub classic_cpu_s: Option<f64>,
    /// OR-Tools on the same instance (or why not).
    pub ortools: OrToolsReport,
    /// Ours beside each OR-Tools run (empty without `--ortools`).
    pub comparison: Vec<Comparison>,
    /// Where the instance was written, when asked.
    pub exported_to: Option<String>,
}

/// One OR-Tools run beside our search (the plan of the large bench's last run).
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub time_limit_s: f64,
    /// OR-Tools started from our routes.
    pub hinted: bool,
    pub ortools_status: String,
    /// OR-Tools' routes under our cost model (only when it placed every pass).
    pub ortools_makespan_s: Option<f64>,
    pub ortools_feasible: Option<bool>,
    /// OR-Tools' wall time for the solve (its limit is on the wall clock), s.
    pub ortools_wall_s: Option<f64>,
    pub ours_makespan_s: f64,
    /// Our CPU time per run and our budget, s.
    pub ours_cpu_s: Option<f64>,
    /// `ortools / ours − 1` when both have a makespan.
    pub ortools_excess: Option<f64>,
}

/// How the benchmarks run OR-Tools (beyond [`BenchOptions`]): the script's options, with our
/// plan as the hint of the hinted runs.
#[derive(Debug, Clone)]
pub struct OrToolsBench {
    /// Also solve each limit from our plan's routes.
    pub hint: bool,
    /// See [`OrToolsOptions`].
    pub model: Option<String>,
    pub first_solution: Option<String>,
    /// Route-time ceiling as a multiple of our lower bound.
    pub horizon_bounds: Option<f64>,
    pub drop_penalty_s: Option<f64>,
}

impl Default for OrToolsBench {
    fn default() -> Self {
        Self {
            hint: true,
            model: None,
            first_solution: None,
            horizon_bounds: None,
            drop_penalty_s: None,
        }
    }
}

/// A repair on the large instance: the plan after 60 s, 10 vehicles lost.
#[derive(Debug, Clone, Serialize)]
pub struct RepairBench {
    pub lost_vehicles: usize,
    pub remaining_tasks: usize,
    pub wall_us: f64,
    pub cpu_s: Option<f64>,
    pub budget_cpu_s: f64,
    pub makespan_s: f64,
    pub lower_bound_s: Option<f64>,
    pub gap: Option<f64>,
    pub unassigned: usize,
    pub reassigned: usize,
    pub fallback_used: bool,
}

/// All benchmarks.
#[derive(Debug, Clone, Serialize)]
pub struct AllocBench {
    pub small: SmallBench,
    pub large: LargeBench,
    pub repair: RepairBench,
}

/// What [`run_with`] does beyond the default benchmarks (the CLI's `--export FILE` and
/// `--ortools`).
#[derive(Debug, Clone, Default)]
pub struct BenchOptions {
    /// Write the large instance as JSON here.
    pub export: Option<PathBuf>,
    /// Also solve it with OR-Tools (python3 and the `ortools` package) at `ortools_limits_s`.
    pub ortools: bool,
    /// Time limits of the OR-Tools runs, s (default 1 and 10).
    pub ortools_limits_s: Vec<f64>,
}

/// Process CPU time as a [`Clock`] (10 ms resolution), for budgets on a shared machine.
pub struct CpuClock;

impl Clock for CpuClock {
    fn now_s(&self) -> f64 {
        process_cpu_s().unwrap_or(0.0)
    }
}

/// The search budget of the large benchmark, s of CPU.
pub const LARGE_BUDGET_CPU_S: f64 = 0.85;
/// The search budget of the repair benchmark, s of CPU.
pub const REPAIR_BUDGET_CPU_S: f64 = 0.3;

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

/// Run the 2000-task benchmark `runs` times (at least 1), without OR-Tools.
pub fn bench_large(runs: usize) -> Result<LargeBench, AllocError> {
    bench_large_with(runs, &BenchOptions::default())
}

/// The 2000-task benchmark with the export and the OR-Tools comparison when asked.
pub fn bench_large_with(runs: usize, opts: &BenchOptions) -> Result<LargeBench, AllocError> {
    bench_large_ortools(runs, opts, &OrToolsBench::default())
}

/// [`bench_large_with`] with OR-Tools' options.
pub fn bench_large_ortools(
    runs: usize,
    opts: &BenchOptions,
    ort: &OrToolsBench,
) -> Result<LargeBench, AllocError> {
    let inst = large_instance(2000);
    let cfg = AllocConfig {
        max_evaluations: u64::MAX,
        ..AllocConfig::default()
    };
    let clock = CpuClock;
    let budget = SolveOptions {
        energy: None,
        budget: Some(TimeBudget {
            clock: &clock,
            limit_s: LARGE_BUDGET_CPU_S,
        }),
    };
    let mut times = Vec::with_capacity(runs.max(1));
    let mut cpus = Vec::with_capacity(runs.max(1));
    let mut last: Option<(Plan, Option<SearchTrace>)> = None;
    for _ in 0..runs.max(1) {
        let c0 = process_cpu_s();
        let t0 = Instant::now();
        let r = allocate_traced(&inst.tasks, &inst.vehicles, &inst.cost, &cfg, &budget)?;
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        if let Some(c) = c0.zip(process_cpu_s()).map(|(a, b)| b - a) {
            cpus.push(c);
        }
        last = Some(r);
    }
    let cpu_mean_us =
        (!cpus.is_empty()).then(|| cpus.iter().sum::<f64>() * 1e6 / cpus.len() as f64);
    let within_1_s = !cpus.is_empty() && cpus.iter().all(|&c| c <= 1.0);
    let (plan, trace) = last.ok_or_else(|| AllocError::InvalidInput("no run".into()))?;
    times.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let lb = lower_bound(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
    let bound_us = t0.elapsed().as_secs_f64() * 1e6;
    let p99 = percentile(&times, 0.99);
    let lbv = plan.lower_bound_s.unwrap_or(lb.value_s);
    // The classic search alone, at its own default cap.
    let classic_cfg = AllocConfig {
        strategy: Strategy::Classic,
        ..AllocConfig::default()
    };
    let c0 = process_cpu_s();
    let classic = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &classic_cfg)?;
    let classic_cpu_s = c0.zip(process_cpu_s()).map(|(a, b)| b - a);
    let (exported_to, ortools) = export_and_ortools(&inst, &cfg, &plan, lbv, opts, ort)?;
    let gap = plan.gap.unwrap_or(f64::NAN);
    let comparison = comparisons(&ortools, &plan, cpu_mean_us.map(|u| u * 1e-6));
    Ok(LargeBench {
        tasks: inst.tasks.len(),
        vehicles: inst.vehicles.len(),
        runs: times.len(),
        p50_us: percentile(&times, 0.5),
        p99_us: p99,
        cpu_mean_us,
        budget_cpu_s: LARGE_BUDGET_CPU_S,
        bound_us,
        makespan_s: plan.makespan_s,
        lower_bound_s: lbv,
        bound: lb,
        gap,
        unassigned: plan.unassigned.len(),
        within_1_s,
        gap_within_0_15: gap <= 0.15,
        total_distance_m: plan.total_distance_m,
        trace,
        classic_makespan_s: classic.makespan_s,
        classic_cpu_s,
        ortools,
        comparison,
        exported_to,
    })
}

/// Write the large instance when asked and run OR-Tools on it when asked (our `plan` as the
/// hint of the hinted runs, `bound` for the route-time ceiling): where it was written and
/// OR-Tools' report.
fn export_and_ortools(
    inst: &Instance,
    cfg: &AllocConfig,
    plan: &Plan,
    bound: f64,
    opts: &BenchOptions,
    ort: &OrToolsBench,
) -> Result<(Option<String>, OrToolsReport), AllocError> {
    let mut exported_to = None;
    let mut ortools = OrToolsReport::not_requested();
    if opts.export.is_some() || opts.ortools {
        let ex = export_instance(
            &inst.tasks,
            &inst.vehicles,
            &inst.cost,
            cfg.return_to_start,
            None,
            3000,
        )?;
        let path = opts
            .export
            .clone()
            .unwrap_or_else(|| std::env::temp_dir().join("vigna-alloc-large.json"));
        std::fs::write(&path, ex.to_json()?)
            .map_err(|e| AllocError::InvalidInput(format!("writing {}: {e}", path.display())))?;
        if opts.export.is_some() {
            exported_to = Some(path.display().to_string());
        }
        if opts.ortools {
            let limits = if opts.ortools_limits_s.is_empty() {
                vec![1.0, 10.0]
            } else {
                opts.ortools_limits_s.clone()
            };
            let oo = OrToolsOptions {
                hint: ort.hint.then_some(plan),
                model: ort.model.clone(),
                first_solution: ort.first_solution.clone(),
                horizon_s: ort.horizon_bounds.map(|k| k * bound),
                drop_penalty_s: ort.drop_penalty_s,
            };
            ortools = run_ortools_with(&ex, &path, &limits, &oo);
        }
        if opts.export.is_none() {
            let _ = std::fs::remove_file(&path);
        }
    }
    Ok((exported_to, ortools))
}

/// Ours beside each OR-Tools run.
fn comparisons(ortools: &OrToolsReport, plan: &Plan, ours_cpu_s: Option<f64>) -> Vec<Comparison> {
    ortools
        .runs
        .iter()
        .map(|r| {
            let mk = r.makespan_s.filter(|_| r.status == "solution");
            Comparison {
                time_limit_s: r.time_limit_s,
                hinted: r.hinted,
                ortools_status: r.status.clone(),
                ortools_makespan_s: mk,
                ortools_feasible: r.feasible,
                ortools_wall_s: r.solve_wall_s,
                ours_makespan_s: plan.makespan_s,
                ours_cpu_s,
                ortools_excess: mk.map(|m| m / plan.makespan_s - 1.0),
            }
        })
        .collect()
}

/// The repair benchmark: the large instance's plan, 60 s later, with every tenth vehicle lost.
pub fn bench_repair() -> Result<RepairBench, AllocError> {
    let inst = large_instance(2000);
    let cfg = AllocConfig::default();
    let plan = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg)?;
    let now = 60.0;
    let mut done = std::collections::BTreeSet::new();
    let mut states = Vec::new();
    for (r, v) in plan.routes.iter().zip(&inst.vehicles) {
        let mut st = VehicleState {
            vehicle_id: v.id.clone(),
            online: !v.id.ends_with('0'),
            position: v.start,
            inter_row: None,
            energy_j: None,
            in_hand: None,
        };
        for l in &r.legs {
            let t = inst
                .tasks
                .iter()
                .find(|t| t.id == l.task_id)
                .ok_or_else(|| AllocError::UnknownTask(l.task_id.clone()))?;
            let (a, b) = t.ends(l.direction);
            if l.end_s <= now {
                done.insert(l.task_id.clone());
                st.position = b;
                st.inter_row = Some(t.inter_row);
            } else if l.start_s <= now {
                let f = ((now - l.start_s) / (l.end_s - l.start_s)).clamp(0.0, 1.0);
                st.position = a.lerp(b, f);
                st.inter_row = Some(t.inter_row);
                st.in_hand = Some(Progress {
                    task_id: l.task_id.clone(),
                    vehicle_id: v.id.clone(),
                    done_m: f * t.length_m,
                    direction: Some(l.direction),
                });
            }
        }
        states.push(st);
    }
    // Endurance left after 60 s.
    let vehicles: Vec<Vehicle> = inst
        .vehicles
        .iter()
        .map(|v| Vehicle {
            endurance_s: v.endurance_s - now,
            ..v.clone()
        })
        .collect();
    let clock = CpuClock;
    let req = RepairRequest {
        tasks: &inst.tasks,
        vehicles: &vehicles,
        states: &states,
        previous: &plan,
        done: &done,
        energy: None,
        budget: Some(TimeBudget {
            clock: &clock,
            limit_s: REPAIR_BUDGET_CPU_S,
        }),
    };
    let c0 = process_cpu_s();
    let t0 = Instant::now();
    let r = repair(&req, &inst.cost, &cfg)?;
    let wall_us = t0.elapsed().as_secs_f64() * 1e6;
    let cpu_s = c0.zip(process_cpu_s()).map(|(a, b)| b - a);
    Ok(RepairBench {
        lost_vehicles: states.iter().filter(|s| !s.online).count(),
        remaining_tasks: r.tasks.len(),
        wall_us,
        cpu_s,
        budget_cpu_s: REPAIR_BUDGET_CPU_S,
        makespan_s: r.makespan_s,
        lower_bound_s: r.lower_bound_s,
        gap: r.gap,
        unassigned: r.plan.unassigned.len(),
        reassigned: r.reassigned.len(),
        fallback_used: r.fallback_used,
    })
}

/// All benchmarks with the default run counts (500 small, 3 large), no export, no OR-Tools.
pub fn run() -> Result<AllocBench, AllocError> {
    run_with(&BenchOptions::default())
}

/// All benchmarks, with the export and the OR-Tools comparison when `opts` asks.
pub fn run_with(opts: &BenchOptions) -> Result<AllocBench, AllocError> {
    run_with_ortools(opts, &OrToolsBench::default())
}

/// [`run_with`] with OR-Tools' options.
pub fn run_with_ortools(opts: &BenchOptions, ort: &OrToolsBench) -> Result<AllocBench, AllocError> {
    Ok(AllocBench {
        small: bench_small(500)?,
        large: bench_large_ortools(3, opts, ort)?,
        repair: bench_repair()?,
    })
}
