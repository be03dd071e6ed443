//! Iterations to the first solution on the U-turn problem (machine-independent), with settings
//! from the environment: KIN=1 (kinematic mode), Q=0 (no quartile heuristic), SCOPE=1 (quartiles
//! over the candidate set, the default; 0 = whole tree), GB, K, STEP, TR, GCR, RUNS, MAXIT.
use vigna_ugv::bench::{stats, vineyard_uturn_world};
use vigna_ugv::rrt_star::{PlannerMode, QuartileScope, RrtConfig, RrtStar};

fn main() {
    let (world, start, goal) = vineyard_uturn_world();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let cfg = RrtConfig {
        goal_bias: env("GB", 0.05),
        step: env("STEP", 6.0),
        quartile_heuristic: env("Q", 1.0) > 0.5,
        quartile_scope: if env("SCOPE", 1.0) > 0.5 {
            QuartileScope::Candidates
        } else {
            QuartileScope::Tree
        },
        truncate_extensions: env("TR", 0.0) > 0.5,
        goal_connect_radius: env("GCR", 6.0),
        candidates: env("K", 8.0) as usize,
        ..RrtConfig::default()
    };
    let mode = if env("KIN", 0.0) > 0.5 {
        PlannerMode::Kinematic
    } else {
        PlannerMode::Geometric { radius: 0.5 }
    };
    let mut it = Vec::new();
    let mut ln = Vec::new();
    let t0 = std::time::Instant::now();
    let mut total_it = 0usize;
    for seed in 0..env("RUNS", 20.0) as u64 {
        let mut t = RrtStar::new(&world, mode, cfg.clone(), start, goal, seed).expect("planner");
        t.run_until(env("MAXIT", 50_000.0) as usize, |t| t.best_cost().is_some());
        it.push(
            t.first_solution_iteration()
                .unwrap_or(env("MAXIT", 50_000.0) as usize) as f64,
        );
        ln.push(t.best_cost().unwrap_or(f64::NAN));
        total_it += t.iterations();
    }
    let s = stats(&it).expect("stats");
    println!(
        "iterations to first solution p50 {} p90 {} max {}; cost p50 {:.2}; {} iterations in {:?}",
        s.p50,
        s.p90,
        s.max,
        stats(&ln).map_or(0.0, |s| s.p50),
        total_it,
        t0.elapsed()
    );
}
