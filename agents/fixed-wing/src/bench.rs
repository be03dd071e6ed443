//! Benchmarks: the tube-MPC step in closed loop on the synthetic survey (`vigna bench survey
//! --json`), and the offline tube computation time (linearisation, LQR, Raković s/α,
//! tightening). Timing with `std::time::Instant` happens only in this module.
//!
//! Scenario: the controller ([`FlightController::step_with`], i.e. guidance, targets, QP
//! update and solve) flies the synthetic survey on the nonlinear MH900 plant
//! ([`FixedWingSim`]: RK4, actuator lags, sensor noise) in the default 1 m/s Dryden turbulence
//! plus a 2 m/s mean wind and discrete "1 − cos" gusts of 1.5 m/s ([`bench_wind`]). Two times
//! are taken per step inside that loop: the whole controller step, and the nominal QP solve
//! ([`NominalMpc::solve`]: vector update and solve). Both solvers fly their own closed loop in
//! the same benchmark, each `runs` times (deterministic; the per-step minimum over the runs
//! removes pre-emption by other processes), and each flies the whole survey once more for
//! its closed-loop figures ([`crate::sim::fly_mission_with`]). The replay solves every QP of
//! the active-set loop again with clarabel at the controller's settings and at 1e-10, and with
//! a fresh active-set solver for its KKT certificate.

use std::time::Instant;

use serde::Serialize;
use vigna_qp::QpSolver;

use crate::FlightError;
use crate::control::{
    ControllerStats, FixedWingPlant, FixedWingSim, FlightController, FlightControllerConfig,
    design_tube,
};
use crate::guidance::bearing;
use crate::model::{NX, trim};
use crate::sim::{FlightConfig, fly_mission_with, gentle_slope, sim_aircraft, synthetic_survey};
use crate::tube_mpc::{NominalMpc, SolveOutcome, Targets, TubeFigures, TubeMpcConfig};
use crate::wind::SurveyWindConfig;

/// One solver's figures in the closed loop (times in µs).
#[derive(Debug, Clone, Serialize)]
pub struct TubeSolverFigures {
    pub solver: QpSolver,
    /// controller steps timed per run
    pub steps: usize,
    /// whole controller step (guidance, targets, QP), first run: p50/p99/max/mean
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub step_max_us: f64,
    pub step_mean_us: f64,
    /// the same, per-step minimum over the identical runs
    pub step_min_of_runs_p50_us: f64,
    pub step_min_of_runs_p99_us: f64,
    pub step_min_of_runs_max_us: f64,
    /// the nominal QP solve inside the step, first run and per-step minimum over the runs
    pub qp_p50_us: f64,
    pub qp_p99_us: f64,
    pub qp_max_us: f64,
    pub qp_min_of_runs_p50_us: f64,
    pub qp_min_of_runs_p99_us: f64,
    /// solver iterations per solved step
    pub iterations_p50: f64,
    pub iterations_p99: f64,
    pub iterations_max: u32,
    pub iterations_mean: f64,
    /// steps whose nominal solution held a row at a bound (active set: non-empty final
    /// working set; clarabel: a row within 1e-4 of its width from a bound)
    pub steps_with_active_constraint: usize,
    pub max_active_constraints: usize,
    /// steps the active-set solver handed to clarabel, and their fraction
    pub fallbacks: u64,
    pub fallback_fraction: f64,
    /// steps without a nominal solution (fallback law) and tube resets, in the timed run
    pub infeasible_steps: u64,
    pub tube_resets: u64,
    /// closed-loop figures of one whole survey: completed, worst deviation of altitude,
    /// heading and airspeed in % (the paper's bound: 10), steps outside the bound, law
    /// demands outside the actuator band, captures
    pub completed: bool,
    pub max_dev_altitude_pct: f64,
    pub max_dev_heading_pct: f64,
    pub max_dev_airspeed_pct: f64,
    pub state_exceedances: u64,
    pub actuator_band_violations: u64,
    pub captures: usize,
}

/// Every QP of the active-set loop solved again by clarabel.
#[derive(Debug, Clone, Serialize)]
pub struct TubeReplay {
    pub steps: usize,
    /// largest `max_j |v0_active_set,j − v0_clarabel,j| / (2 · band_j)`, clarabel at the
    /// controller's settings
    pub max_v0_deviation_band_fraction: f64,
    /// the same against clarabel at tolerance 1e-10
    pub max_v0_deviation_band_fraction_tight: f64,
    /// largest scaled KKT residual of the active-set solutions
    pub max_kkt_residual: f64,
    /// steps where one solver found a solution and another did not
    pub verdict_disagreements: usize,
}

/// Figures of the tube-MPC benchmark (times in µs).
#[derive(Debug, Clone, Serialize)]
pub struct TubeMpcBench {
    /// what was flown
    pub scenario: &'static str,
    /// controller steps timed per run
    pub steps: usize,
    /// identical (same seed) runs replayed
    pub runs: usize,
    /// wall-clock figures of the whole controller step, default (active-set) solver, first run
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
    /// building the QPs (condensing, Cholesky and `M`, the clarabel solver) once
    pub qp_setup_us: f64,
    pub horizon: usize,
    /// the condensed QP of the active-set solver: variables (with bounds) and general rows
    pub qp_variables: usize,
    pub qp_rows: usize,
    /// clarabel's sparse QP: variables and rows
    pub clarabel_qp_size: (usize, usize),
    pub mean_solver_iterations: f64,
    pub infeasible_steps: u64,
    pub tube_resets: u64,
    pub fallbacks: u64,
    pub tube: TubeFigures,
    pub active_set: TubeSolverFigures,
    pub clarabel: TubeSolverFigures,
    pub replay: TubeReplay,
    /// target for the tube-MPC step p99, µs; fallbacks as a fraction of the steps
    pub target_p99_us: f64,
    pub target_fallback_fraction: f64,
}

/// Percentile `q` of the sorted samples of a run; a run that measured nothing is an error.
fn percentile(sorted: &[f64], q: f64) -> Result<f64, FlightError> {
    vigna_domain::stats::percentile(sorted, q)
        .ok_or(FlightError::BadConfig("the benchmark measured no steps"))
}

/// The benchmark's wind: the default 1 m/s turbulence, a 2 m/s mean wind from the
/// south-west and discrete gusts of 1.5 m/s (one every 20 s on average, 2–6 s long).
pub fn bench_wind() -> SurveyWindConfig {
    SurveyWindConfig {
        mean_enu_mps: [1.4, 1.4, 0.0],
        gust_amplitude_mps: 1.5,
        gust_rate_hz: 0.05,
        gust_duration_s: [2.0, 6.0],
        ..SurveyWindConfig::default()
    }
}

fn bench_config(solver: QpSolver) -> FlightConfig {
    FlightConfig {
        controller: FlightControllerConfig {
            mpc: TubeMpcConfig {
                solver,
                ..TubeMpcConfig::default()
            },
            ..FlightControllerConfig::default()
        },
        wind: bench_wind(),
        ..FlightConfig::default()
    }
}

struct Run {
    step: Vec<f64>,
    qp: Vec<f64>,
    iterations: Vec<u32>,
    active: Vec<usize>,
    problems: Vec<([f64; NX], Targets)>,
    stats: ControllerStats,
    tube: TubeFigures,
}

fn timed_run(
    cfg: &FlightConfig,
    max_steps: usize,
    seed: u64,
    record: bool,
) -> Result<Run, FlightError> {
    let ccfg = &cfg.controller;
    let wps = synthetic_survey();
    let t0 = trim(&ccfg.airframe, ccfg.trim_airspeed_mps)?;
    let mut ctl = FlightController::new(&wps, ccfg)?;
    let heading0 = bearing((wps[0].east, wps[0].north), (wps[1].east, wps[1].north));
    let initial = t0.state_at(wps[0].east, wps[0].north, wps[0].up, heading0);
    let mut plant = FixedWingSim::new(
        &ccfg.airframe,
        initial,
        &cfg.wind,
        &cfg.sensor_noise,
        cfg.sim_dt_s,
        seed,
    )?;
    let clarabel = ccfg.mpc.solver == QpSolver::Clarabel;
    let dt = ccfg.control_dt_s;
    let mut run = Run {
        step: Vec::with_capacity(max_steps),
        qp: Vec::with_capacity(max_steps),
        iterations: Vec::with_capacity(max_steps),
        active: Vec::with_capacity(max_steps),
        problems: Vec::new(),
        stats: ControllerStats::default(),
        tube: ctl.tube_figures().clone(),
    };
    for k in 0..max_steps {
        let meas = plant.measure();
        let (qp, iterations, active, problems) = (
            &mut run.qp,
            &mut run.iterations,
            &mut run.active,
            &mut run.problems,
        );
        let start = Instant::now();
        let cmd = ctl.step_with(k as f64 * dt, &meas, &mut |mpc: &mut NominalMpc, z0, t| {
            let s = Instant::now();
            let out = mpc.solve(z0, t);
            qp.push(s.elapsed().as_secs_f64() * 1e6);
            if let Ok(SolveOutcome::Solved {
                iterations: it,
                active: a,
                fallback,
                ..
            }) = &out
            {
                iterations.push(*it);
                active.push(if clarabel || *fallback {
                    mpc.active_rows(t, 1e-4)
                } else {
                    *a
                });
            }
            if record {
                problems.push((*z0, t.clone()));
            }
            out
        });
        run.step.push(start.elapsed().as_secs_f64() * 1e6);
        if ctl.mission_done() {
            break;
        }
        plant.apply(&cmd, dt)?;
    }
    run.stats = ctl.stats();
    Ok(run)
}

fn figures(
    solver: QpSolver,
    runs: &[Run],
    cfg: &FlightConfig,
    seed: u64,
) -> Result<TubeSolverFigures, FlightError> {
    let first = &runs[0];
    let sorted = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s
    };
    let min_of = |pick: fn(&Run) -> &Vec<f64>| {
        let mut best = pick(first).clone();
        for r in &runs[1..] {
            for (b, v) in best.iter_mut().zip(pick(r)) {
                *b = b.min(*v);
            }
        }
        best.sort_by(f64::total_cmp);
        best
    };
    let step = sorted(&first.step);
    let qp = sorted(&first.qp);
    let step_best = min_of(|r| &r.step);
    let qp_best = min_of(|r| &r.qp);
    let mut it: Vec<f64> = first.iterations.iter().map(|&v| f64::from(v)).collect();
    it.sort_by(f64::total_cmp);
    let stats = first.stats;
    let survey = synthetic_survey();
    let mut plant = sim_aircraft(&survey, cfg, seed)?;
    let log = fly_mission_with(
        &mut plant,
        &survey,
        cfg,
        &gentle_slope,
        &mut |_| true,
        &mut |mpc, z0, t| mpc.solve(z0, t),
    )?;
    let m = &log.metrics;
    let n = step.len();
    Ok(TubeSolverFigures {
        solver,
        steps: n,
        step_p50_us: percentile(&step, 0.5)?,
        step_p99_us: percentile(&step, 0.99)?,
        step_max_us: step.last().copied().unwrap_or(0.0),
        step_mean_us: step.iter().sum::<f64>() / n.max(1) as f64,
        step_min_of_runs_p50_us: percentile(&step_best, 0.5)?,
        step_min_of_runs_p99_us: percentile(&step_best, 0.99)?,
        step_min_of_runs_max_us: step_best.last().copied().unwrap_or(0.0),
        qp_p50_us: percentile(&qp, 0.5)?,
        qp_p99_us: percentile(&qp, 0.99)?,
        qp_max_us: qp.last().copied().unwrap_or(0.0),
        qp_min_of_runs_p50_us: percentile(&qp_best, 0.5)?,
        qp_min_of_runs_p99_us: percentile(&qp_best, 0.99)?,
        iterations_p50: percentile(&it, 0.5)?,
        iterations_p99: percentile(&it, 0.99)?,
        iterations_max: first.iterations.iter().copied().max().unwrap_or(0),
        iterations_mean: it.iter().sum::<f64>() / it.len().max(1) as f64,
        steps_with_active_constraint: first.active.iter().filter(|&&a| a > 0).count(),
        max_active_constraints: first.active.iter().copied().max().unwrap_or(0),
        fallbacks: stats.solver_fallbacks,
        fallback_fraction: stats.solver_fallbacks as f64 / stats.steps.max(1) as f64,
        infeasible_steps: stats.infeasible_steps,
        tube_resets: stats.tube_resets,
        completed: m.completed,
        max_dev_altitude_pct: m.max_dev_pct.altitude,
        max_dev_heading_pct: m.max_dev_pct.heading,
        max_dev_airspeed_pct: m.max_dev_pct.airspeed,
        state_exceedances: m.state_exceedances.altitude
            + m.state_exceedances.heading
            + m.state_exceedances.airspeed,
        actuator_band_violations: m.constraint_violations.total,
        captures: m.captures,
    })
}

fn replay(
    problems: &[([f64; NX], Targets)],
    cfg: &FlightConfig,
) -> Result<TubeReplay, FlightError> {
    let ccfg = &cfg.controller;
    let t0 = trim(&ccfg.airframe, ccfg.trim_airspeed_mps)?;
    let design = design_tube(ccfg, &t0)?;
    let mk = |solver: QpSolver, tol: Option<f64>| {
        let mut m = TubeMpcConfig {
            solver,
            ..ccfg.mpc.clone()
        };
        if let Some(t) = tol {
            m.tol_gap = t;
            m.tol_feas = t;
            m.max_iter = 400;
        }
        NominalMpc::new(&design, &m)
    };
    let map = |e: crate::MpcError| FlightError::Control(e.into());
    let mut asq = mk(QpSolver::ActiveSet, None).map_err(map)?;
    let mut cl = mk(QpSolver::Clarabel, None).map_err(map)?;
    let mut tight = mk(QpSolver::Clarabel, Some(1e-10)).map_err(map)?;
    let band = design.figures.input_bands_tightened;
    let dev = |a: &[f64; 3], b: &[f64; 3]| {
        (0..3)
            .map(|j| (a[j] - b[j]).abs() / (2.0 * band[j]))
            .fold(0.0, f64::max)
    };
    let mut out = TubeReplay {
        steps: problems.len(),
        max_v0_deviation_band_fraction: 0.0,
        max_v0_deviation_band_fraction_tight: 0.0,
        max_kkt_residual: 0.0,
        verdict_disagreements: 0,
    };
    for (z0, t) in problems {
        let a = asq.solve(z0, t).map_err(map)?;
        let b = cl.solve(z0, t).map_err(map)?;
        let c = tight.solve(z0, t).map_err(map)?;
        if let Some(k) = asq.certificate() {
            out.max_kkt_residual = out.max_kkt_residual.max(k.max());
        }
        match (a, b, c) {
            (
                SolveOutcome::Solved { v0: a, .. },
                SolveOutcome::Solved { v0: b, .. },
                SolveOutcome::Solved { v0: c, .. },
            ) => {
                out.max_v0_deviation_band_fraction =
                    out.max_v0_deviation_band_fraction.max(dev(&a, &b));
                out.max_v0_deviation_band_fraction_tight =
                    out.max_v0_deviation_band_fraction_tight.max(dev(&a, &c));
            }
            (SolveOutcome::Failed(_), SolveOutcome::Failed(_), SolveOutcome::Failed(_)) => {}
            _ => out.verdict_disagreements += 1,
        }
    }
    Ok(out)
}

/// Run the benchmark: fly the synthetic survey in the benchmark wind for at most `max_steps`
/// control steps, `runs` times with the same seed for each solver, timing every controller
/// step and QP solve; fly each solver's whole survey for its closed-loop figures; replay the
/// active-set QPs through clarabel; and time the offline tube design.
pub fn tube_mpc_bench(
    max_steps: usize,
    runs: usize,
    seed: u64,
) -> Result<TubeMpcBench, FlightError> {
    let as_cfg = bench_config(QpSolver::ActiveSet);
    let cl_cfg = bench_config(QpSolver::Clarabel);
    let ccfg = &as_cfg.controller;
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
    let mut as_runs = vec![timed_run(&as_cfg, max_steps, seed, true)?];
    let mut cl_runs = vec![timed_run(&cl_cfg, max_steps, seed, false)?];
    for _ in 1..runs {
        as_runs.push(timed_run(&as_cfg, max_steps, seed, false)?);
        cl_runs.push(timed_run(&cl_cfg, max_steps, seed, false)?);
    }
    let replay = replay(&as_runs[0].problems, &as_cfg)?;
    let active_set = figures(QpSolver::ActiveSet, &as_runs, &as_cfg, seed)?;
    let clarabel = figures(QpSolver::Clarabel, &cl_runs, &cl_cfg, seed)?;
    let stats = as_runs[0].stats;
    let solved = stats.steps.saturating_sub(stats.infeasible_steps).max(1);
    let (vars, rows) = qp.condensed_size();
    Ok(TubeMpcBench {
        scenario: "synthetic survey (4 legs of 300 m, 150 m above a gentle slope), nonlinear \
                   MH900 plant with sensor noise, 1 m/s Dryden turbulence, 2 m/s mean wind, \
                   1.5 m/s discrete gusts",
        steps: active_set.steps,
        runs,
        step_p50_us: active_set.step_p50_us,
        step_p99_us: active_set.step_p99_us,
        step_max_us: active_set.step_max_us,
        step_mean_us: active_set.step_mean_us,
        step_min_of_runs_p50_us: active_set.step_min_of_runs_p50_us,
        step_min_of_runs_p99_us: active_set.step_min_of_runs_p99_us,
        step_min_of_runs_max_us: active_set.step_min_of_runs_max_us,
        offline_tube_us: percentile(&offline, 0.5)?,
        offline_runs,
        qp_setup_us,
        horizon: qp.horizon(),
        qp_variables: vars,
        qp_rows: rows,
        clarabel_qp_size: (qp.n_vars, qp.n_rows),
        mean_solver_iterations: stats.solver_iterations as f64 / solved as f64,
        infeasible_steps: stats.infeasible_steps,
        tube_resets: stats.tube_resets,
        fallbacks: stats.solver_fallbacks,
        tube: as_runs[0].tube.clone(),
        active_set,
        clarabel,
        replay,
        target_p99_us: 100.0,
        target_fallback_fraction: 0.001,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_both_solvers_and_they_agree() {
        // sizes, health and the replay's agreement; no timing assertions
        let r = tube_mpc_bench(800, 1, 1).expect("bench");
        assert_eq!((r.qp_variables, r.qp_rows), (30, 30));
        assert_eq!(r.steps, 800);
        for f in [&r.active_set, &r.clarabel] {
            assert!(f.step_p50_us <= f.step_p99_us && f.step_p99_us <= f.step_max_us);
            assert!(f.qp_p50_us <= f.step_p50_us);
            assert!(f.completed, "{f:?}");
            assert!(f.steps_with_active_constraint > 0, "{f:?}");
        }
        assert_eq!(r.clarabel.fallbacks, 0);
        assert_eq!(r.replay.steps, 800);
        assert_eq!(r.replay.verdict_disagreements, 0, "{:?}", r.replay);
        assert!(r.replay.max_kkt_residual <= 1e-9, "{:?}", r.replay);
        assert!(
            r.replay.max_v0_deviation_band_fraction_tight <= 1e-4,
            "{:?}",
            r.replay
        );
    }
}
