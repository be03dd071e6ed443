//! One planner variant on the U-turn problem, summarised on one line, with settings from the
//! environment: KIN=1 (kinematic, default), REV=1 (Reeds-Shepp), Q=0 (no quartile heuristic),
//! GB, K, KRRT, ETA, GCR, TR, INF, FREE=0 (uniform samples), RUNS, MS (time limit, ms).
use std::time::Duration;

use vigna_ugv::bench::{BenchConfig, bench_variant, kinematic_config};
use vigna_ugv::rrt_star::{PlannerMode, RrtConfig};

fn main() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let base = kinematic_config(env("REV", 0.0) > 0.5, env("Q", 1.0) > 0.5);
    let cfg = RrtConfig {
        goal_bias: env("GB", base.goal_bias),
        candidates: env("K", base.candidates as f64) as usize,
        k_rrt: env("KRRT", base.k_rrt),
        kinematic_step: env("ETA", base.kinematic_step),
        goal_connect_radius: env("GCR", base.goal_connect_radius),
        kinematic_truncate: env("TR", 1.0) > 0.5,
        informed: env("INF", 1.0) > 0.5,
        free_samples: env("FREE", 1.0) > 0.5,
        ..base
    };
    let mode = if env("KIN", 1.0) > 0.5 {
        PlannerMode::Kinematic
    } else {
        PlannerMode::Geometric { radius: 0.5 }
    };
    let bc = BenchConfig {
        runs: env("RUNS", 20.0) as usize,
        time_limit: Duration::from_millis(env("MS", 1000.0) as u64),
        ..BenchConfig::default()
    };
    let f = bench_variant("tune", mode, &cfg, &bc);
    let p = |s: &Option<vigna_ugv::bench::Stats>| {
        s.as_ref()
            .map_or("-".to_string(), |s| format!("{:.1}/{:.1}", s.p50, s.p90))
    };
    print!(
        "solved {}/{} t1 p50/p90 {} ms; first len {};",
        f.solved,
        f.runs,
        p(&f.first_solution_ms),
        p(&f.first_length_m)
    );
    for m in &f.marks {
        print!(
            " @{}ms {}/{} len {};",
            m.at_ms,
            m.solved,
            f.runs,
            p(&m.length_m)
        );
    }
    println!(
        " shortcut {} ({} ms); nodes/s {:.0} checks/s {:.0} it/s {:.0}",
        p(&f.shortcut_length_m),
        p(&f.shortcut_ms),
        f.nodes_per_s,
        f.collision_checks_per_s,
        f.iterations_per_s
    );
}
