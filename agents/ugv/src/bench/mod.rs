//! Benchmarks: the vineyard U-turn problem for RRT* (geometric mode, and the kinematic mode with
//! Dubins and with Reeds–Shepp steering, with and without the quartile heuristic), optionally
//! beside the OMPL anchor in the same run ([`ompl`]), and the DWA step and wheel-speed QP
//! timings. The only module that reads the wall clock.

mod ompl;
mod planner;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::control::WheelQp;
use crate::dwa::{Dwa, DwaConfig, DwaState};
use crate::kinematics::VehicleParams;
use crate::rrt_star::{PlannerMode, RrtConfig};
use crate::world::{PlanningWorld, Pose2};

pub use ompl::{OmplAnchor, OmplRow, OmplSpace, parse_anchor_output, run_anchor};
pub use planner::{MarkFigures, PlannerFigures, RunTrace, bench_variant};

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

/// A target of issue 23 and whether this run met it.
#[derive(Debug, Clone, Serialize)]
pub struct TargetCheck {
    /// What is measured.
    pub name: String,
    /// The measured value (null when not measured, e.g. a percentile on unsolved runs).
    pub value: Option<f64>,
    /// The bound (or the OMPL figure it is compared with).
    pub bound: Option<f64>,
    /// Met.
    pub met: bool,
}

/// All figures.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerBench {
    /// Geometric mode (disc r = 0.5 m), each edge checked exactly (swept disc).
    pub geometric: PlannerFigures,
    /// Geometric mode with the problem's discrete checks every 0.1 m.
    pub geometric_sampled: PlannerFigures,
    /// Kinematic mode, Dubins steering (forward only): the 1.5 × 1.0 m footprint swept every
    /// 0.1 m of arc, turning radius 1.767 m.
    pub kinematic: PlannerFigures,
    /// Kinematic mode, Reeds–Shepp steering (reverse at 1.3× cost, 1.5 m a cusp).
    pub kinematic_reeds_shepp: PlannerFigures,
    /// The same two without the quartile heuristic (extension from the nearest candidate).
    pub kinematic_no_quartiles: Option<PlannerFigures>,
    /// Reeds–Shepp without the quartile heuristic.
    pub kinematic_reeds_shepp_no_quartiles: Option<PlannerFigures>,
    /// Dubins with uniform samples over the bounds instead of free-space ones.
    pub kinematic_uniform_samples: Option<PlannerFigures>,
    /// The OMPL anchor's figures from the same run (`BenchConfig::ompl_anchor`).
    pub ompl: Option<OmplAnchor>,
    /// The targets, checked on this run.
    pub targets: Vec<TargetCheck>,
    /// DWA step time (µs).
    pub dwa_step_us: Option<Stats>,
    /// Wheel-speed QP solve time (µs).
    pub wheel_qp_us: Option<Stats>,
    /// What the figures mean.
    pub target_note: String,
}

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Seeded runs per variant (≥ 20 for the report).
    pub runs: usize,
    /// Time limit per run.
    pub time_limit: Duration,
    /// Samples of the DWA and QP timings.
    pub samples: usize,
    /// Run the kinematic variants a second time without the quartile heuristic, and Dubins
    /// once more with uniform samples.
    pub quartile_ablation: bool,
    /// The OMPL anchor binary (`vineyard_ompl_kin`, built from /work/shared/anchors); when set it
    /// runs after our planners with the same run count and time limit and its tables are parsed
    /// into [`PlannerBench::ompl`].
    pub ompl_anchor: Option<PathBuf>,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            runs: 20,
            time_limit: Duration::from_secs(1),
            samples: 2000,
            quartile_ablation: true,
            ompl_anchor: None,
        }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Runs one mode of the U-turn benchmark with the default planner settings of that mode.
pub fn bench_planner_mode(
    mode: PlannerMode,
    exact_edges: bool,
    cfg: &BenchConfig,
) -> PlannerFigures {
    let rrt = RrtConfig {
        exact_edges,
        ..RrtConfig::default()
    };
    let name = match (mode, exact_edges) {
        (PlannerMode::Kinematic, _) => "kinematic",
        (_, true) => "geometric (edges swept exactly)",
        (_, false) => "geometric (edges sampled every 0.1 m)",
    };
    bench_variant(name, mode, &rrt, cfg)
}

/// The kinematic planner settings of the benchmark: Dubins (`reverse` false) or Reeds–Shepp.
pub fn kinematic_config(reverse: bool, quartiles: bool) -> RrtConfig {
    RrtConfig {
        allow_reverse: reverse,
        quartile_heuristic: quartiles,
        ..RrtConfig::default()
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

/// Runs the whole planner benchmark: both modes, both steering variants (with and without the
/// quartile heuristic), the OMPL anchor when configured, the DWA and QP timings.
pub fn bench_planner(cfg: &BenchConfig) -> PlannerBench {
    let kin = |name: &str, reverse: bool, q: bool| {
        bench_variant(
            name,
            PlannerMode::Kinematic,
            &kinematic_config(reverse, q),
            cfg,
        )
    };
    let geometric = bench_planner_mode(PlannerMode::Geometric { radius: 0.5 }, true, cfg);
    let geometric_sampled = bench_planner_mode(PlannerMode::Geometric { radius: 0.5 }, false, cfg);
    let kinematic = kin("kinematic, Dubins (forward only)", false, true);
    let kinematic_reeds_shepp = kin(
        "kinematic, Reeds-Shepp (reverse 1.3x, cusp 1.5 m)",
        true,
        true,
    );
    let (kinematic_no_quartiles, kinematic_reeds_shepp_no_quartiles) = if cfg.quartile_ablation {
        (
            Some(kin(
                "kinematic, Dubins, no quartile heuristic",
                false,
                false,
            )),
            Some(kin(
                "kinematic, Reeds-Shepp, no quartile heuristic",
                true,
                false,
            )),
        )
    } else {
        (None, None)
    };
    let kinematic_uniform_samples = cfg.quartile_ablation.then(|| {
        let rrt = RrtConfig {
            free_samples: false,
            ..kinematic_config(false, true)
        };
        let name = "kinematic, Dubins, uniform samples (not only free ones)";
        bench_variant(name, PlannerMode::Kinematic, &rrt, cfg)
    });
    let ompl = cfg
        .ompl_anchor
        .as_ref()
        .map(|p| run_anchor(p, cfg.runs, cfg.time_limit));
    let targets = planner::targets(&kinematic, &kinematic_reeds_shepp, ompl.as_ref());
    PlannerBench {
        geometric,
        geometric_sampled,
        kinematic,
        kinematic_reeds_shepp,
        kinematic_no_quartiles,
        kinematic_reeds_shepp_no_quartiles,
        kinematic_uniform_samples,
        ompl,
        targets,
        dwa_step_us: bench_dwa(cfg.samples),
        wheel_qp_us: bench_wheel_qp(cfg.samples),
        target_note: "every run counts at every mark: an unsolved run is an infinite length and time (null in a percentile that falls on one); first_solution_ms includes building the planner (OMPL's t1 excludes its setup and is taken over its solved runs only, so the comparison leans towards OMPL). Kinematic targets (issue 23, Dubins): first solution p90 <= 20 ms, all runs solved by 100 ms, length p50 <= 34.0 m after 100 ms and <= 33.3 m after 1 s (hand-built U-turn 32.59 m); Reeds-Shepp no slower than OMPL BIT*. Geometric: p90 <= 20 ms, <= 33.475 m after 100 ms. DWA step <= 2000 us; wheel QP <= 50 us".into(),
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
