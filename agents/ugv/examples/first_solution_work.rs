//! The work the kinematic planner does up to its first solution on the U-turn problem, over
//! seeded runs: iterations, exact steering calls and footprint checks (machine-independent) and
//! wall time, as p50/p90. Settings from the environment: REV=1 (Reeds-Shepp), Q=0 (no quartile
//! heuristic), FREE=0 (uniform samples instead of free-space ones), GB, K, KRRT, ETA, GCR, RUNS.
use vigna_ugv::bench::{kinematic_config, vineyard_uturn_world};
use vigna_ugv::rrt_star::{PlannerMode, RrtConfig, RrtStar};
fn main() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let rev = env("REV", 0.0) > 0.5;
    let base = kinematic_config(rev, env("Q", 1.0) > 0.5);
    let cfg = RrtConfig {
        goal_bias: env("GB", base.goal_bias),
        candidates: env("K", base.candidates as f64) as usize,
        k_rrt: env("KRRT", base.k_rrt),
        kinematic_step: env("ETA", base.kinematic_step),
        goal_connect_radius: env("GCR", base.goal_connect_radius),
        free_samples: env("FREE", 1.0) > 0.5,
        ..base
    };
    let (world, start, goal) = vineyard_uturn_world();
    let (mut its, mut st, mut ch, mut ms) = (vec![], vec![], vec![], vec![]);
    let runs = env("RUNS", 40.0) as u64;
    for seed in 0..runs {
        let t0 = std::time::Instant::now();
        let mut t = RrtStar::new(
            &world,
            PlannerMode::Kinematic,
            cfg.clone(),
            start,
            goal,
            seed,
        )
        .expect("the U-turn problem is valid");
        t.run_until(200_000, |t| t.best_cost().is_some());
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let c = t.counters();
        its.push(t.iterations() as f64);
        st.push(c.steer_calls as f64);
        ch.push(c.collision_checks as f64);
    }
    let q = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        format!("{:.0}/{:.0}", v[n / 2], v[((n * 9) / 10).saturating_sub(1)])
    };
    println!(
        "it {} steers {} checks {} ms {}",
        q(&mut its),
        q(&mut st),
        q(&mut ch),
        q(&mut ms)
    );
}
