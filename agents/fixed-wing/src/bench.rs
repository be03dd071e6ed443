//! Benchmarks: the tube-MPC step time (one [`FlightController::step`], i.e. guidance, targets,
//! QP update and clarabel solve) in closed loop on the synthetic survey, and the offline tube
//! computation time (linearisation, LQR, Raković s/α, tightening). Timing with
//! `std::time::Instant` happens only in this module.

use std::time::Instant;

use serde::Serialize;

use crate::FlightError;
use crate::control::{FlightController, Plant, SimPlant, design_tube};
use crate::guidance::bearing;
use crate::model::trim;
use crate::sim::{FlightConfig, synthetic_survey};
use crate::tube_mpc::{NominalMpc, TubeFigures};

/// Figures of the tube-MPC benchmark (times in µs).
#[derive(Debug, Clone, Serialize)]
pub struct TubeMpcBench {
    /// controller steps timed per run
    pub steps: usize,
    /// identical (same seed) runs replayed
    pub runs: usize,
    /// wall-clock figures of the first run
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub step_max_us: f64,
    pub step_mean_us: f64,
    /// per-step minimum over the replayed runs (the runs are deterministic, so this removes
    /// pre-emption by other processes on a shared machine), then p50/p99/max
    pub step_min_of_runs_p50_us: f64,
    pub step_min_of_runs_p99_us: f64,
    pub step_min_of_runs_max_us: f64,
    /// offline tube design (median of `offline_runs`)
    pub offline_tube_us: f64,
    pub offline_runs: usize,
    /// building the sparse QP and the clarabel solver once
    pub qp_setup_us: f64,
    pub horizon: usize,
    pub qp_variables: usize,
    pub qp_rows: usize,
    pub mean_solver_iterations: f64,
    pub infeasible_steps: u64,
    pub tube_resets: u64,
    pub tube: TubeFigures,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let idx = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

fn timed_run(
    cfg: &FlightConfig,
    max_steps: usize,
    seed: u64,
) -> Result<(Vec<f64>, FlightController), FlightError> {
    let ccfg = &cfg.controller;
    let wps = synthetic_survey();
    let t0 = trim(&ccfg.airframe, ccfg.trim_airspeed_mps)?;
    let mut ctl = FlightController::new(&wps, ccfg)?;
    let heading0 = bearing((wps[0].east, wps[0].north), (wps[1].east, wps[1].north));
    let initial = t0.state_at(wps[0].east, wps[0].north, wps[0].up, heading0);
    let mut plant = SimPlant::new(
        &ccfg.airframe,
        initial,
        &cfg.wind,
        &cfg.sensor_noise,
        cfg.sim_dt_s,
        seed,
    )?;
    let dt = ccfg.control_dt_s;
    let mut times = Vec::with_capacity(max_steps);
    for k in 0..max_steps {
        let meas = plant.measure();
        let start = Instant::now();
        let cmd = ctl.step(k as f64 * dt, &meas);
        times.push(start.elapsed().as_secs_f64() * 1e6);
        if ctl.mission_done() {
            break;
        }
        plant.apply(&cmd, dt)?;
    }
    Ok((times, ctl))
}

/// Run the benchmark: fly the synthetic survey (default flight configuration, 1 m/s
/// turbulence) for at most `max_steps` control steps, `runs` times with the same seed, timing
/// every controller step; and time the offline tube design.
pub fn tube_mpc_bench(
    max_steps: usize,
    runs: usize,
    seed: u64,
) -> Result<TubeMpcBench, FlightError> {
    let cfg = FlightConfig::default();
    let ccfg = &cfg.controller;
    let t0 = trim(&ccfg.airframe, ccfg.trim_airspeed_mps)?;
    let offline_runs = 7;
    let mut offline = Vec::with_capacity(offline_runs);
    let mut design = None;
    for _ in 0..offline_runs {
        let start = Instant::now();
        let d = design_tube(ccfg, &t0)?;
        offline.push(start.elapsed().as_secs_f64() * 1e6);
        design = Some(d);
    }
    offline.sort_by(f64::total_cmp);
    let Some(design) = design else {
        return Err(FlightError::BadConfig("no design"));
    };
    let start = Instant::now();
    let qp = NominalMpc::new(&design, &ccfg.mpc).map_err(crate::ControlError::from)?;
    let qp_setup_us = start.elapsed().as_secs_f64() * 1e6;
    let runs = runs.max(1);
    let (mut times, ctl) = timed_run(&cfg, max_steps, seed)?;
    let mut best = times.clone();
    for _ in 1..runs {
        let (t, _) = timed_run(&cfg, max_steps, seed)?;
        for (b, v) in best.iter_mut().zip(t) {
            *b = b.min(v);
        }
    }
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    times.sort_by(f64::total_cmp);
    best.sort_by(f64::total_cmp);
    let stats = ctl.stats();
    let solved = stats.steps.saturating_sub(stats.infeasible_steps).max(1);
    Ok(TubeMpcBench {
        steps: times.len(),
        runs,
        step_p50_us: percentile(&times, 0.5),
        step_p99_us: percentile(&times, 0.99),
        step_max_us: times.last().copied().unwrap_or(0.0),
        step_mean_us: mean,
        step_min_of_runs_p50_us: percentile(&best, 0.5),
        step_min_of_runs_p99_us: percentile(&best, 0.99),
        step_min_of_runs_max_us: best.last().copied().unwrap_or(0.0),
        offline_tube_us: percentile(&offline, 0.5),
        offline_runs,
        qp_setup_us,
        horizon: qp.horizon(),
        qp_variables: qp.n_vars,
        qp_rows: qp.n_rows,
        mean_solver_iterations: stats.solver_iterations as f64 / solved as f64,
        infeasible_steps: stats.infeasible_steps,
        tube_resets: stats.tube_resets,
        tube: ctl.tube_figures().clone(),
    })
}
