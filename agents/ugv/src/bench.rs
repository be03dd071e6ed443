//! Benchmarks: the vineyard U-turn problem for RRT* (geometric and kinematic modes), the DWA step
//! and the wheel-speed QP solve. The only module that reads the wall clock.

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::control::WheelQp;
use crate::dwa::{Dwa, DwaConfig, DwaState};
use crate::kinematics::VehicleParams;
use crate::rrt_star::{PlannerMode, RrtConfig, RrtStar};
use crate::world::{PlanningWorld, Pose2};

/// The vineyard U-turn problem: 12 rows 60 m long along x, 2.5 m apart (row i at y = 2.5 i),
/// canopy 0.6 m wide, 6 m headlands at both ends, world 72 × 32.5 m fenced. Returns the world,
/// the start (61.0, 3.75) heading +x and the goal (61.0, 26.25) heading −x.
pub fn vineyard_uturn_world() -> (PlanningWorld, Pose2, Pose2) {
    let rows: Vec<Vec<[f64; 2]>> = (0..12)
        .map(|i| {
            let y = 2.5 * i as f64;
            vec![
                [6.0, y - 0.3],
                [66.0, y - 0.3],
                [66.0, y + 0.3],
                [6.0, y + 0.3],
            ]
        })
        .collect();
    let (w, h) = (72.0, 32.5);
    let fence = vec![
        [[0.0, 0.0], [w, 0.0]],
        [[w, 0.0], [w, h]],
        [[w, h], [0.0, h]],
        [[0.0, h], [0.0, 0.0]],
    ];
    let world = match PlanningWorld::new(&rows, &fence, &[]) {
        Ok(w) => w,
        // the geometry above is fixed and valid; an error here is a bug in `world`
        Err(e) => unreachable!("vineyard U-turn world: {e}"),
    };
    (
        world,
        Pose2::new(61.0, 3.75, 0.0),
        Pose2::new(61.0, 26.25, std::f64::consts::PI),
    )
}

/// Distribution summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stats {
    /// Number of samples.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: f64,
}

/// Summary of `v` (nearest-rank percentiles); `None` when empty.
pub fn stats(v: &[f64]) -> Option<Stats> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| s[(((p * s.len() as f64).ceil() as usize).max(1) - 1).min(s.len() - 1)];
    Some(Stats {
        n: s.len(),
        p50: q(0.5),
        p90: q(0.9),
        p99: q(0.99),
        mean: s.iter().sum::<f64>() / s.len() as f64,
        max: s[s.len() - 1],
    })
}

/// Figures for one planner mode.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerFigures {
    /// "geometric" or "kinematic".
    pub mode: String,
    /// Seeded runs.
    pub runs: usize,
    /// Runs that found a solution within the time limit.
    pub solved: usize,
    /// Time to the first solution (ms).
    pub first_solution_ms: Option<Stats>,
    /// Length of the first solution (m).
    pub first_length_m: Option<Stats>,
    /// Best length after 100 ms (m), runs that had a solution by then.
    pub best_length_100ms_m: Option<Stats>,
    /// Best length after the full time limit (m).
    pub best_length_final_m: Option<Stats>,
    /// Kinematic mode: the final best path after shortcutting with exact connections (m).
    pub best_length_final_shortcut_m: Option<Stats>,
    /// Time limit per run (ms).
    pub time_limit_ms: f64,
    /// Goal tolerance used (m).
    pub goal_tolerance_m: f64,
    /// Iterations per run at the time limit (median).
    pub iterations_p50: f64,
    /// Iterations to the first solution (machine-independent).
    pub first_solution_iterations: Option<Stats>,
    /// Tree nodes at the first solution.
    pub first_solution_nodes: Option<Stats>,
}

/// All figures.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerBench {
    /// Geometric mode (disc r = 0.5 m), each edge checked exactly (swept disc).
    pub geometric: PlannerFigures,
    /// Geometric mode with the problem's discrete checks every 0.1 m.
    pub geometric_sampled: PlannerFigures,
    /// Kinematic mode (4WS footprint and turning limit).
    pub kinematic: PlannerFigures,
    /// DWA step time (µs).
    pub dwa_step_us: Option<Stats>,
    /// Wheel-speed QP solve time (µs).
    pub wheel_qp_us: Option<Stats>,
    /// Reference: the 100 ms / 1 s targets are for the geometric mode: p90 first solution
    /// ≤ 20 ms, best length within 3 % of 32.5 m after 100 ms.
    pub target_note: String,
}

/// Benchmark settings.
#[derive(Debug, Clone, Copy)]
pub struct BenchConfig {
    /// Seeded runs per mode (≥ 20 for the report).
    pub runs: usize,
    /// Time limit per run.
    pub time_limit: Duration,
    /// Samples of the DWA and QP timings.
    pub samples: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            runs: 20,
            time_limit: Duration::from_secs(1),
            samples: 2000,
        }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Runs one mode of the U-turn benchmark.
pub fn bench_planner_mode(
    mode: PlannerMode,
    exact_edges: bool,
    cfg: &BenchConfig,
) -> PlannerFigures {
    let (world, start, goal) = vineyard_uturn_world();
    let kinematic = matches!(mode, PlannerMode::Kinematic);
    let rrt_cfg = if kinematic {
        // the goal is joined exactly by a Dubins connection, so the 0.05 m tolerance holds
        RrtConfig::default()
    } else {
        RrtConfig {
            exact_edges,
            ..RrtConfig::default()
        }
    };
    let mut first_t = Vec::new();
    let mut first_len = Vec::new();
    let mut len_100 = Vec::new();
    let mut len_final = Vec::new();
    let mut len_short = Vec::new();
    let mut iters = Vec::new();
    let mut first_iters = Vec::new();
    let mut first_nodes = Vec::new();
    let mut solved = 0;
    for seed in 0..cfg.runs as u64 {
        let Ok(mut t) = RrtStar::new(&world, mode, rrt_cfg.clone(), start, goal, seed) else {
            continue;
        };
        let t0 = Instant::now();
        let mut first: Option<(Duration, f64)> = None;
        let mut at100: Option<f64> = None;
        let limit = cfg.time_limit;
        loop {
            t.run_until(64, |t| first.is_none() && t.best_cost().is_some());
            let el = t0.elapsed();
            if first.is_none()
                && let Some(p) = t.best_path()
            {
                first = Some((el, p.length));
                first_iters.push(t.first_solution_iteration().unwrap_or(0) as f64);
                first_nodes.push(t.node_count() as f64);
            }
            if at100.is_none() && el >= Duration::from_millis(100) {
                at100 = Some(t.best_path().map_or(f64::NAN, |p| p.length));
            }
            if el >= limit {
                break;
            }
        }
        iters.push(t.iterations() as f64);
        if let Some((d, l)) = first {
            solved += 1;
            first_t.push(ms(d));
            first_len.push(l);
        }
        if let Some(l) = at100.filter(|l| l.is_finite()) {
            len_100.push(l);
        }
        if let Some(p) = t.best_path() {
            len_final.push(p.length);
            if kinematic {
                len_short.push(t.shortcut(&p).length);
            }
        }
    }
    PlannerFigures {
        mode: match (kinematic, exact_edges) {
            (true, _) => "kinematic (footprint swept every 0.1 m)",
            (false, true) => "geometric (edges swept exactly)",
            (false, false) => "geometric (edges sampled every 0.1 m)",
        }
        .into(),
        runs: cfg.runs,
        solved,
        first_solution_ms: stats(&first_t),
        first_length_m: stats(&first_len),
        best_length_100ms_m: stats(&len_100),
        best_length_final_m: stats(&len_final),
        best_length_final_shortcut_m: stats(&len_short),
        time_limit_ms: ms(cfg.time_limit),
        goal_tolerance_m: rrt_cfg.goal_tolerance,
        iterations_p50: stats(&iters).map_or(0.0, |s| s.p50),
        first_solution_iterations: stats(&first_iters),
        first_solution_nodes: stats(&first_nodes),
    }
}

/// DWA step time on a headland turn situation (µs per step).
pub fn bench_dwa(samples: usize) -> Option<Stats> {
    let (world, _, _) = vineyard_uturn_world();
    let dwa = Dwa::new(DwaConfig::default(), VehicleParams::default());
    let mut state = DwaState {
        pose: Pose2::new(67.5, 3.75, 0.5),
        v: 0.8,
        delta_f: 0.0,
        delta_r: 0.0,
    };
    let goal = Pose2::new(69.0, 6.0, 1.57);
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        state.pose.theta = 0.5 + 0.001 * (k % 100) as f64;
        let t0 = Instant::now();
        let r = dwa.step(&world, &state, goal, 1);
        out.push(t0.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(r.ok());
    }
    stats(&out)
}

/// Wheel-QP solve time over a sweep of steering configurations (µs per solve).
pub fn bench_wheel_qp(samples: usize) -> Option<Stats> {
    let p = VehicleParams::default();
    let mut qp = WheelQp::new(p, 1e-3).ok()?;
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        let s = (k % 97) as f64 / 96.0 * 2.0 - 1.0;
        let df = s * p.max_steer;
        let dr = -0.5 * s * p.max_steer;
        let t0 = Instant::now();
        let r = qp.solve(1.0, df, dr);
        out.push(t0.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(r.ok());
    }
    stats(&out)
}

/// Runs the whole planner benchmark (both modes, DWA and QP timings).
pub fn bench_planner(cfg: &BenchConfig) -> PlannerBench {
    PlannerBench {
        geometric: bench_planner_mode(PlannerMode::Geometric { radius: 0.5 }, true, cfg),
        geometric_sampled: bench_planner_mode(PlannerMode::Geometric { radius: 0.5 }, false, cfg),
        kinematic: bench_planner_mode(PlannerMode::Kinematic, true, cfg),
        dwa_step_us: bench_dwa(cfg.samples),
        wheel_qp_us: bench_wheel_qp(cfg.samples),
        target_note: "geometric: first solution p90 <= 20 ms, best length <= 33.475 m (32.5 m + 3 %) after 100 ms; DWA step <= 2000 us; wheel QP <= 50 us".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uturn_world_geometry() {
        let (w, s, g) = vineyard_uturn_world();
        assert_eq!(w.obstacle_count(), 16);
        let d = crate::world::Footprint::Disc(0.5);
        assert!(!w.collides(&d, s));
        assert!(!w.collides(&d, g));
        // inter-row corridor: free width for the disc centre is y in [3.3, 4.2]
        assert!(!w.collides(&d, Pose2::new(30.0, 4.19, 0.0)));
        assert!(w.collides(&d, Pose2::new(30.0, 4.21, 0.0)));
    }

    #[test]
    fn stats_percentiles() {
        let v: Vec<f64> = (1..=100).map(|x| x as f64).collect();
        let s = stats(&v).expect("stats");
        assert_eq!(s.p50, 50.0);
        assert_eq!(s.p90, 90.0);
        assert_eq!(s.max, 100.0);
        assert!(stats(&[]).is_none());
    }
}
