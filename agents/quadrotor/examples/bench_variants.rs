//! Compare MPC settings on the benchmark problem (timings depend on machine load).
use vigna_quadrotor::bench::bench_mpc_with;
use vigna_quadrotor::mpc::{Formulation, MpcConfig};
fn main() {
    let base = MpcConfig::default();
    let cond = MpcConfig {
        formulation: Formulation::Condensed,
        ..base.clone()
    };
    let mut variants = vec![("sparse", base.clone()), ("condensed", cond.clone())];
    variants.push((
        "sp-tol1e-4",
        MpcConfig {
            tolerance: 1e-4,
            ..base.clone()
        },
    ));
    variants.push((
        "cond-nobox",
        MpcConfig {
            state_box: vec![],
            ..cond.clone()
        },
    ));
    variants.push((
        "sp-tol1e-6",
        MpcConfig {
            tolerance: 1e-6,
            ..base.clone()
        },
    ));
    variants.push((
        "sp-equil+ref",
        MpcConfig {
            equilibrate: true,
            iterative_refinement: true,
            ..base.clone()
        },
    ));
    variants.push((
        "sp-nobox",
        MpcConfig {
            state_box: vec![],
            ..base.clone()
        },
    ));
    variants.push((
        "sp-angles",
        MpcConfig {
            state_box: base.state_box[3..5].to_vec(),
            ..base.clone()
        },
    ));
    variants.push((
        "sp-ang+rates",
        MpcConfig {
            state_box: base.state_box[3..].to_vec(),
            ..base.clone()
        },
    ));
    for _round in 0..1 {
        for (name, cfg) in &variants {
            match bench_mpc_with(cfg, 1000, 1) {
                Ok(r) => println!(
                    "{name:12} p50 {:8.1} p99 {:8.1} cpu {:8.1} it {:5.2} rows {} fail {}",
                    r.p50_us,
                    r.p99_us,
                    r.cpu_mean_us.unwrap_or(f64::NAN),
                    r.mean_iterations,
                    r.qp_constraints,
                    r.failures
                ),
                Err(e) => println!("{name}: {e}"),
            }
        }
    }
}
