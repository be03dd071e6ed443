//! The MPC step-time benchmark (`vigna bench mpc --json`): 12 states, 4 inputs, horizon 20,
//! box limits on the inputs and on eight states, solved by clarabel with the solver reused
//! between steps (only `q` and `b` updated). The problem sequence is a closed loop of the
//! discrete hover model tracking a 3 m/s circle of 6 m radius with seeded state noise and a
//! kick every 3 s, so every step solves a different QP and some have active bounds. Wall-clock timing
//! (`std::time::Instant`) is used in this module only.

use std::time::Instant;

use nalgebra::{Vector3, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::error::QuadError;
use crate::model::{Airframe, AirframeConfig, G, State12, idx};
use crate::mpc::{Mpc, MpcConfig};

/// Figures of the MPC benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct MpcBenchReport {
    /// Benchmark name.
    pub name: &'static str,
    /// QP formulation used.
    pub formulation: crate::mpc::Formulation,
    /// State dimension.
    pub states: usize,
    /// Input dimension.
    pub inputs: usize,
    /// Horizon.
    pub horizon: usize,
    /// QP variables.
    pub qp_variables: usize,
    /// QP constraint rows.
    pub qp_constraints: usize,
    /// Timed steps.
    pub steps: usize,
    /// Median step time (vector update + solve), µs.
    pub p50_us: f64,
    /// 99th percentile step time, µs.
    pub p99_us: f64,
    /// Worst step time, µs.
    pub max_us: f64,
    /// Mean step time, µs.
    pub mean_us: f64,
    /// One-off setup time (condensing, DARE, clarabel setup), µs.
    pub setup_us: f64,
    /// Mean clarabel iterations per step.
    pub mean_iterations: f64,
    /// Steps that did not solve.
    pub failures: usize,
    /// Steps with at least one input at its bound.
    pub steps_with_active_input_bound: usize,
    /// Steps answered by the problem without the state boxes (its prediction inside them).
    pub steps_screened: usize,
    /// Target for p99, µs.
    pub target_p99_us: f64,
    /// Mean on-CPU time per step of the benchmark thread, µs (Linux `schedstat`; unlike the
    /// wall-clock figures it does not grow when other processes compete for the cores).
    pub cpu_mean_us: Option<f64>,
}

/// On-CPU time of the calling thread, ns (Linux only).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

/// Run the benchmark for `steps` MPC steps (after 50 warm-up steps) with the default airframe
/// and MPC configuration.
pub fn bench_mpc(steps: usize, seed: u64) -> Result<MpcBenchReport, QuadError> {
    bench_mpc_with(&MpcConfig::default(), steps, seed)
}

/// As [`bench_mpc`] with a given MPC configuration.
pub fn bench_mpc_with(
    cfg: &MpcConfig,
    steps: usize,
    seed: u64,
) -> Result<MpcBenchReport, QuadError> {
    let af = Airframe::new(&AirframeConfig::default())?;
    let t0 = Instant::now();
    let mut mpc = Mpc::new(&af, cfg, 0.0)?;
    let setup_us = t0.elapsed().as_secs_f64() * 1e6;
    let n = mpc.horizon();
    let dt = cfg.dt_s;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 1.0).map_err(|_| QuadError::MpcSetup("normal".into()))?;
    let (rad, speed) = (6.0, 3.0);
    let w = speed / rad;
    let circle = |t: f64| {
        let mut r = State12::zeros();
        let (s, c) = (w * t).sin_cos();
        r[idx::X] = rad * c;
        r[idx::Y] = rad * s;
        r[idx::Z] = 1.5;
        r[idx::VX] = -speed * s;
        r[idx::VY] = speed * c;
        let (ax, ay) = (-speed * w * c, -speed * w * s);
        r[idx::THETA] = ax / G;
        r[idx::PHI] = -ay / G;
        r
    };
    let mut x = circle(0.0);
    x[idx::X] += 1.0; // start off the reference: early steps saturate
    let mut times = Vec::with_capacity(steps);
    let (mut iters, mut fails, mut active, mut screened) = (0u64, 0usize, 0usize, 0usize);
    let (lo, hi) = mpc.input_box();
    let mut refs = vec![State12::zeros(); n];
    let uff = vec![Vector4::zeros(); n];
    let mut cpu_start = None;
    for k in 0..steps + 50 {
        if k == 50 {
            cpu_start = thread_cpu_ns();
        }
        let t = k as f64 * dt;
        for (i, r) in refs.iter_mut().enumerate() {
            *r = circle(t + (i + 1) as f64 * dt);
        }
        let start = Instant::now();
        let res = mpc.solve(&x, &refs, &uff, &Vector3::zeros());
        let el = start.elapsed().as_secs_f64() * 1e6;
        let u = match res {
            Ok(s) => {
                if k >= 50 {
                    iters += u64::from(s.iterations);
                    screened += usize::from(s.screened);
                }
                Vector4::from_row_slice(&s.u0)
            }
            Err(_) => {
                if k >= 50 {
                    fails += 1;
                }
                Vector4::zeros()
            }
        };
        if k >= 50 {
            times.push(el);
            if (0..4).any(|j| {
                u[j] >= hi[j] - 1e-4 * (hi[j] - lo[j]) || u[j] <= lo[j] + 1e-4 * (hi[j] - lo[j])
            }) {
                active += 1;
            }
        }
        // plant: the linear model plus seeded noise on velocity and rates
        x = mpc.model.a * x + mpc.model.b * u;
        // every 3 s a kick (a 1.5 m jump and a 2 m/s velocity error, as after a strong gust),
        // so that the timed steps include QPs with active input and state bounds
        if k % 150 == 149 {
            x[idx::X] += 1.5;
            x[idx::Z] -= 0.8;
            x[idx::VY] += 2.0;
        }
        for j in [idx::VX, idx::VY, idx::VZ] {
            x[j] += 0.02 * noise.sample(&mut rng);
        }
        for j in [idx::P, idx::Q, idx::R] {
            x[j] += 0.02 * noise.sample(&mut rng);
        }
    }
    let cpu_mean_us = match (cpu_start, thread_cpu_ns()) {
        (Some(a), Some(b)) if steps > 0 => Some(b.saturating_sub(a) as f64 / 1e3 / steps as f64),
        _ => None,
    };
    let mut sorted = times.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let (vars, rows) = mpc.qp_size();
    Ok(MpcBenchReport {
        name: "mpc",
        formulation: cfg.formulation,
        states: 12,
        inputs: 4,
        horizon: n,
        qp_variables: vars,
        qp_constraints: rows,
        steps,
        p50_us: percentile(&sorted, 0.5),
        p99_us: percentile(&sorted, 0.99),
        max_us: sorted.last().copied().unwrap_or(f64::NAN),
        mean_us: times.iter().sum::<f64>() / times.len().max(1) as f64,
        setup_us,
        mean_iterations: iters as f64 / steps.max(1) as f64,
        failures: fails,
        steps_with_active_input_bound: active,
        steps_screened: screened,
        target_p99_us: 500.0,
        cpu_mean_us,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::Formulation;

    #[test]
    fn bench_runs_the_named_problem() {
        // sizes and solve health only; no timing assertions
        let r = bench_mpc(200, 1).expect("bench");
        assert_eq!((r.states, r.inputs, r.horizon), (12, 4, 20));
        assert_eq!(r.formulation, Formulation::Sparse);
        // 20 × (4 + 12) variables; 240 dynamics rows + 160 input-box rows + 320 state-box rows
        assert_eq!((r.qp_variables, r.qp_constraints), (320, 720));
        assert_eq!(r.failures, 0);
        assert!(
            r.steps_with_active_input_bound > 0,
            "the kicks must activate bounds"
        );
        assert!(r.p50_us <= r.p99_us && r.p99_us <= r.max_us);
        assert!(r.mean_iterations > 1.0 && r.mean_iterations < 20.0);
        let c = bench_mpc_with(
            &MpcConfig {
                formulation: Formulation::Condensed,
                ..MpcConfig::default()
            },
            50,
            1,
        )
        .expect("condensed");
        assert_eq!((c.qp_variables, c.qp_constraints), (80, 480));
        assert_eq!(c.failures, 0);
    }
}
