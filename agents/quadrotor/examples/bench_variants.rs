//! Compare MPC settings on the benchmark flight (timings depend on machine load):
//! `cargo run --release -p vigna-quadrotor --example bench_variants`.
use vigna_quadrotor::bench::bench_mpc_with;
use vigna_quadrotor::mpc::{Formulation, MpcConfig};
fn main() {
    let base = MpcConfig::default();
    let variants = vec![
        ("default", base.clone()),
        (
            "clarabel-condensed",
            MpcConfig {
                formulation: Formulation::Condensed,
                ..base.clone()
            },
        ),
        (
            "qp-cap-25",
            MpcConfig {
                qp_max_iter: 25,
                ..base.clone()
            },
        ),
    ];
    for (name, cfg) in &variants {
        match bench_mpc_with(cfg, 1000, 1) {
            Ok(r) => {
                for sc in &r.scenarios {
                    for f in [&sc.active_set, &sc.clarabel] {
                        println!(
                            "{name:20} {:?} {:?}: p50 {:7.1} p99 {:7.1} max {:7.1} µs (min of runs p99 {:7.1}); it p50 {} p99 {} max {}; active {} fallbacks {} failures {}",
                            sc.scenario,
                            f.solver,
                            f.step_p50_us,
                            f.step_p99_us,
                            f.step_max_us,
                            f.step_min_of_runs_p99_us,
                            f.iterations_p50,
                            f.iterations_p99,
                            f.iterations_max,
                            f.steps_with_active_constraint,
                            f.fallbacks,
                            f.mpc_failures
                        );
                    }
                    println!("{name:20} replay {:?}", sc.replay);
                }
            }
            Err(e) => println!("{name}: {e}"),
        }
    }
}
