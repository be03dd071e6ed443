//! Drives a synthetic 6-row block (rows 30 m, 6 m headlands) and prints the report metrics.
//! `cargo run -p vigna-ugv --release --example drive_block -- [seed]`
use serde_json::json;
use vigna_ugv::drive::{Pass, UgvConfig, drive_passes};
use vigna_ugv::world::{Pose2, block_world};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(42);
    let world = match block_world(6, 30.0, 2.5, 0.6, 6.0) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("world: {e}");
            return;
        }
    };
    // all five inter-rows; 0 → 2 → 4 skip a row, 4 → 3 → 1 include an adjacent-row turn
    let order = [0usize, 2, 4, 3, 1];
    let passes: Vec<Pass> = order
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            let y = 1.25 + 2.5 * j as f64;
            Pass {
                centerline: vec![[0.0, y], [30.0, y]],
                reversed: k % 2 == 1,
            }
        })
        .collect();
    let cfg = UgvConfig::default();
    let t0 = std::time::Instant::now();
    match drive_passes(
        &world,
        &passes,
        Pose2::new(-cfg.headland_extension, 1.25, 0.0),
        &cfg,
        seed,
    ) {
        Ok(log) => {
            let turns: Vec<_> = log
                .turns
                .iter()
                .map(|t| json!({"to_pass": t.to_pass, "rrt_length_m": t.rrt_length_m, "cusps": t.cusps,
                    "rrt_iterations": t.rrt_iterations, "dwa_reference": t.dwa_reference, "dwa_failure": t.dwa_failure}))
                .collect();
            let out = json!({
                "passes_done": log.passes_done, "passes": passes.len(), "distance_m": log.distance_m,
                "cte_max_m": log.cte_max_m, "cte_rms_m": log.cte_rms_m, "collisions": log.collisions_truth,
                "turning_area_exits": log.turning_area_exits, "wheel_qp_residual_max": log.wheel_qp_residual_max,
                "slip_end_of_step_max": log.slip_end_of_step_max, "limit_violations": log.limit_violations,
                "sim_time_s": log.sim_time_s, "wall_time_s": t0.elapsed().as_secs_f64(),
                "failure": log.failure, "turns": turns,
            });
            println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
        }
        Err(e) => eprintln!("drive: {e}"),
    }
}
