//! The MPC step-time benchmark (`vigna bench mpc --json`): 12 states, 4 inputs, horizon 20,
//! box limits on the inputs and on eight states, in the loop the controller really runs in.
//!
//! Scenarios ([`BenchScenario`]): [`crate::sim::Flight`] (the runtime's loop: measure,
//! [`crate::control::QuadController::step`], apply) flies the synthetic 4-row block (30 m rows,
//! 2.8 m apart, 12 % slope; and a 10 m-row block flown hard) at full take-off mass on the
//! nonlinear plant ([`crate::sim::QuadrotorSim`]: rigid body, rotor lags,
//! sensor noise) in a gusty 3 m/s wind ([`crate::wind`]: Dryden turbulence plus discrete
//! gusts). Missions are flown back to back (seeds `seed`, `seed + 1`, …) until `steps` MPC
//! steps have been solved. The MPC solve ([`crate::mpc::Mpc::solve`]: vector update and QP
//! solve) is timed inside that loop through [`crate::control::QuadController::step_with`].
//!
//! Both solvers run in the same benchmark, each driving its own closed loop: the warm-started
//! active-set solver (default) and clarabel alone (`solver = "clarabel"`, the previous
//! default). Each episode is replayed `RUNS` times (the runs are deterministic) and the per-step
//! minimum over the runs is reported beside the first run's figures: it removes pre-emption by
//! other processes on a shared machine. The replay then takes every QP of the active-set
//! episode, in order, and solves it again with clarabel at the controller's tolerance and at
//! 1e-9, and with a fresh active-set solver for its KKT certificate: the largest deviation of
//! the first input (as a fraction of the input's box width) and the largest KKT residual.
//!
//! Wall-clock timing (`std::time::Instant`) is used in this module only.

use std::time::Instant;

use nalgebra::{Vector3, Vector4};
use serde::Serialize;
use vigna_qp::QpSolver;

use crate::error::QuadError;
use crate::model::{QuadAirframe, QuadAirframeConfig, State12};
use crate::mpc::{Formulation, Mpc, MpcConfig};
use crate::scenario::{synthetic_block, synthetic_terrain};
use crate::sim::{Flight, QuadConfig, QuadMetrics};
use crate::wind::QuadWindConfig;

/// Identical replays of each episode (the per-step minimum filters pre-emption).
pub const RUNS: usize = 3;

/// One solver's figures in the closed loop.
#[derive(Debug, Clone, Serialize)]
pub struct SolverFigures {
    /// The solver driving this episode.
    pub solver: QpSolver,
    /// MPC steps solved (timed).
    pub steps: usize,
    /// Missions flown to collect them.
    pub missions: usize,
    /// MPC solve time in the loop, first run: median, 99th percentile, worst, mean (µs).
    pub step_p50_us: f64,
    pub step_p99_us: f64,
    pub step_max_us: f64,
    pub step_mean_us: f64,
    /// The same figures of the per-step minimum over [`RUNS`] identical runs (µs).
    pub step_min_of_runs_p50_us: f64,
    pub step_min_of_runs_p99_us: f64,
    pub step_min_of_runs_max_us: f64,
    /// Solver iterations per step (active set: rows added plus removed; clarabel:
    /// interior-point iterations).
    pub iterations_p50: f64,
    pub iterations_p99: f64,
    pub iterations_max: u32,
    pub iterations_mean: f64,
    /// Steps whose solution holds at least one constraint row at a bound (active set: its
    /// final working set is not empty; clarabel: a row within 1e-4 of its width from a bound).
    pub steps_with_active_constraint: usize,
    /// Largest number of active rows in one step.
    pub max_active_constraints: usize,
    /// Steps the active-set solver handed to clarabel (iteration cap or numerical trouble).
    pub fallbacks: u64,
    /// `fallbacks / steps`.
    pub fallback_fraction: f64,
    /// Steps neither solver solved (the controller's hover-then-land fallback).
    pub mpc_failures: u64,
    /// Closed-loop figures over the missions: worst 3-D deviation from the reference (m),
    /// RMS deviation (m), worst height error in the passes (m), passes flown end to end,
    /// passes flown, all landed, worst landing error (m).
    pub pos_dev_max_m: f64,
    pub pos_dev_rms_m: f64,
    pub agl_err_max_m: f64,
    pub passes_done: usize,
    pub passes_total: usize,
    pub all_landed: bool,
    pub landing_error_max_m: f64,
}

/// The replay of the active-set episode through clarabel.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayFigures {
    /// QPs replayed (every MPC step of the active-set episode).
    pub steps: usize,
    /// Largest `max_k |u0_active_set,k − u0_clarabel,k| / (hi_k − lo_k)` against clarabel at
    /// the controller's settings.
    pub max_u0_deviation_box_fraction: f64,
    /// The same against clarabel on the condensed QP at tolerance 1e-10.
    pub max_u0_deviation_box_fraction_tight: f64,
    /// Largest KKT residual (scaled, see `vigna_qp::kkt`) of the active-set solutions.
    pub max_kkt_residual: f64,
    /// Steps where one solver found a solution and the other reported infeasibility or
    /// failed.
    pub verdict_disagreements: usize,
}

/// Both solvers and the replay on one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioFigures {
    /// The scenario.
    pub scenario: BenchScenario,
    /// The active-set solver in its own closed loop.
    pub active_set: SolverFigures,
    /// clarabel alone in its own closed loop.
    pub clarabel: SolverFigures,
    /// Every QP of the active-set episode solved again by clarabel.
    pub replay: ReplayFigures,
}

/// Figures of the MPC benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct MpcBenchReport {
    /// Benchmark name.
    pub name: &'static str,
    /// What was flown.
    pub scenario: &'static str,
    /// clarabel's QP formulation (reference and fallback).
    pub formulation: Formulation,
    /// State dimension.
    pub states: usize,
    /// Input dimension.
    pub inputs: usize,
    /// Horizon.
    pub horizon: usize,
    /// Variables of the condensed QP (the active-set solver's).
    pub qp_variables: usize,
    /// Its general rows (state boxes over the horizon); the variables also have bounds.
    pub qp_general_rows: usize,
    /// clarabel's QP size (variables, constraint rows).
    pub clarabel_qp_size: (usize, usize),
    /// Timed MPC steps of the default (active-set) solver over the scenarios.
    pub steps: usize,
    /// The default solver's first-run step time, worst over the scenarios, µs.
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    /// The same from the per-step minimum over the identical runs, µs.
    pub min_of_runs_p50_us: f64,
    pub min_of_runs_p99_us: f64,
    /// Active-set fallbacks to clarabel over the scenarios, and their fraction of the steps.
    pub fallbacks: u64,
    pub fallback_fraction: f64,
    /// One-off MPC set-up (condensing, DARE, Cholesky and `M`, clarabel), µs.
    pub setup_us: f64,
    /// Per scenario: both solvers and the replay.
    pub scenarios: Vec<ScenarioFigures>,
    /// Targets: step p50 and p99 (µs), fallbacks as a fraction of the steps.
    pub target_p50_us: f64,
    pub target_p99_us: f64,
    pub target_fallback_fraction: f64,
}

/// One MPC problem of the episode, as the controller posed it.
#[derive(Debug, Clone)]
struct Problem {
    x0: State12,
    refs: Vec<State12>,
    uff: Vec<Vector4<f64>>,
    dist: Vector3<f64>,
}

struct Episode {
    times: Vec<f64>,
    iterations: Vec<u32>,
    active: Vec<usize>,
    fallbacks: u64,
    metrics: Vec<QuadMetrics>,
    problems: Vec<Problem>,
}

/// Percentile `q` of the sorted samples of a run; a run that measured nothing is an error.
fn percentile(sorted: &[f64], q: f64) -> Result<f64, QuadError> {
    vigna_domain::stats::percentile(sorted, q).ok_or(QuadError::InvalidParameter {
        name: "steps",
        value: 0.0,
        why: "the benchmark measured no steps",
    })
}

/// The two benchmark flights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchScenario {
    /// The survey as flown: 3 m/s in the rows, full take-off mass, gusty 3 m/s wind. The
    /// constraints are rarely active.
    Survey,
    /// A short block (10 m rows, so most of the flight is braking, turning and accelerating)
    /// flown hard: 7 m/s in the rows and on the overflight, 6 m/s² lateral and 5 m/s²
    /// longitudinal acceleration on the reference, gusty 5 m/s wind, full take-off mass: the
    /// tilt, rate and thrust limits become active in the accelerations and turns.
    Aggressive,
}

/// The benchmark flight's configuration for a scenario.
pub fn bench_flight_config(mpc: &MpcConfig, scenario: BenchScenario) -> QuadConfig {
    let mut cfg = QuadConfig {
        airframe: QuadAirframeConfig {
            payload_kg: 3.0,
            ..Default::default()
        },
        wind: QuadWindConfig::gusty(3.0, 2.0),
        mpc: mpc.clone(),
        ..Default::default()
    };
    if scenario == BenchScenario::Aggressive {
        cfg.wind = QuadWindConfig::gusty(5.0, 2.0);
        let r = &mut cfg.reference;
        r.cruise_speed_mps = 7.0;
        r.overflight_speed_mps = 7.0;
        r.lateral_acc_mps2 = 6.0;
        r.longitudinal_acc_mps2 = 5.0;
        r.vertical_acc_mps2 = 3.0;
        r.climb_rate_mps = 2.0;
    }
    cfg
}

/// Fly missions until `steps` MPC steps are solved, timing each solve; `record` keeps every
/// problem for the replay.
fn episode(
    mpc: &MpcConfig,
    scenario: BenchScenario,
    steps: usize,
    seed: u64,
    record: bool,
) -> Result<Episode, QuadError> {
    let block = match scenario {
        BenchScenario::Survey => synthetic_block(30.0, 2.8, 0.4),
        // short rows: most of the flight is spent braking, turning and accelerating
        BenchScenario::Aggressive => synthetic_block(10.0, 2.8, 0.4),
    };
    let cfg = bench_flight_config(mpc, scenario);
    let mut ep = Episode {
        times: Vec::with_capacity(steps + 4000),
        iterations: Vec::with_capacity(steps + 4000),
        active: Vec::with_capacity(steps + 4000),
        fallbacks: 0,
        metrics: Vec::new(),
        problems: Vec::new(),
    };
    let clarabel = mpc.solver == QpSolver::Clarabel;
    let mut k = 0;
    while ep.times.len() < steps.max(1) {
        let mut flight = Flight::new(
            &block.path,
            block.home,
            &cfg,
            &synthetic_terrain,
            &block.rows,
            seed + k,
        )?;
        k += 1;
        while !flight.is_done() {
            let ep_ref = &mut ep;
            flight.step_with(&mut |m: &mut Mpc, x0, refs, uff, dist| {
                let start = Instant::now();
                let r = m.solve(x0, refs, uff, dist);
                let el = start.elapsed().as_secs_f64() * 1e6;
                // bookkeeping after the clock stopped
                ep_ref.times.push(el);
                if let Ok(s) = &r {
                    ep_ref.iterations.push(s.iterations);
                    ep_ref.fallbacks += u64::from(s.fallback);
                    ep_ref.active.push(if clarabel || s.fallback {
                        m.active_rows(1e-4)
                    } else {
                        s.active_constraints
                    });
                }
                if record {
                    ep_ref.problems.push(Problem {
                        x0: *x0,
                        refs: refs.to_vec(),
                        uff: uff.to_vec(),
                        dist: *dist,
                    });
                }
                r
            })?;
        }
        ep.metrics.push(flight.finish().metrics);
    }
    Ok(ep)
}

fn figures(solver: QpSolver, runs: &[Episode]) -> Result<SolverFigures, QuadError> {
    let first = &runs[0];
    let n = first.times.len();
    let mut t = first.times.clone();
    t.sort_by(f64::total_cmp);
    let mut best = first.times.clone();
    for r in &runs[1..] {
        // identical runs: the same steps in the same order
        for (b, v) in best.iter_mut().zip(&r.times) {
            *b = b.min(*v);
        }
    }
    best.sort_by(f64::total_cmp);
    let mut it: Vec<f64> = first.iterations.iter().map(|&v| f64::from(v)).collect();
    it.sort_by(f64::total_cmp);
    let m = &first.metrics;
    let fails: u64 = m.iter().map(|x| x.mpc_failures).sum();
    let (dev_sq, dev_n) = m.iter().fold((0.0, 0.0), |(s, c), x| {
        (
            s + x.pos_dev_rms_m.powi(2) * x.flight_time_s,
            c + x.flight_time_s,
        )
    });
    Ok(SolverFigures {
        solver,
        steps: n,
        missions: m.len(),
        step_p50_us: percentile(&t, 0.5)?,
        step_p99_us: percentile(&t, 0.99)?,
        step_max_us: t.last().copied().unwrap_or(f64::NAN),
        step_mean_us: t.iter().sum::<f64>() / n.max(1) as f64,
        step_min_of_runs_p50_us: percentile(&best, 0.5)?,
        step_min_of_runs_p99_us: percentile(&best, 0.99)?,
        step_min_of_runs_max_us: best.last().copied().unwrap_or(f64::NAN),
        iterations_p50: percentile(&it, 0.5)?,
        iterations_p99: percentile(&it, 0.99)?,
        iterations_max: first.iterations.iter().copied().max().unwrap_or(0),
        iterations_mean: it.iter().sum::<f64>() / it.len().max(1) as f64,
        steps_with_active_constraint: first.active.iter().filter(|&&a| a > 0).count(),
        max_active_constraints: first.active.iter().copied().max().unwrap_or(0),
        fallbacks: first.fallbacks,
        fallback_fraction: first.fallbacks as f64 / n.max(1) as f64,
        mpc_failures: fails,
        pos_dev_max_m: m.iter().map(|x| x.pos_dev_max_m).fold(0.0, f64::max),
        pos_dev_rms_m: if dev_n > 0.0 {
            (dev_sq / dev_n).sqrt()
        } else {
            0.0
        },
        agl_err_max_m: m.iter().map(|x| x.agl_err_max_m).fold(0.0, f64::max),
        passes_done: m.iter().map(|x| x.passes_done).sum(),
        passes_total: m.iter().map(|x| x.passes_total).sum(),
        all_landed: m.iter().all(|x| x.landed),
        landing_error_max_m: m.iter().map(|x| x.landing_error_m).fold(0.0, f64::max),
    })
}

/// Replay every recorded problem through clarabel (controller settings, and condensed at
/// 1e-10) and a fresh
/// active-set solver (same order, so the same warm starts).
fn replay(cfg: &MpcConfig, problems: &[Problem]) -> Result<ReplayFigures, QuadError> {
    let af = QuadAirframe::new(&bench_flight_config(cfg, BenchScenario::Survey).airframe)?;
    let mut asq = Mpc::new(
        &af,
        &MpcConfig {
            solver: QpSolver::ActiveSet,
            ..cfg.clone()
        },
        0.0,
    )?;
    let mut cl = Mpc::new(
        &af,
        &MpcConfig {
            solver: QpSolver::Clarabel,
            ..cfg.clone()
        },
        0.0,
    )?;
    // the tight reference: clarabel on the condensed QP at 1e-10 (the sparse form at 1e-9
    // still leaves the weakly weighted thrust a few tenths of a newton off: its direction in
    // the cost is flat)
    let mut tight = Mpc::new(
        &af,
        &MpcConfig {
            solver: QpSolver::Clarabel,
            formulation: Formulation::Condensed,
            tolerance: 1e-10,
            max_iter: 400,
            ..cfg.clone()
        },
        0.0,
    )?;
    let (lo, hi) = asq.input_box();
    let dev = |a: &[f64; 4], b: &[f64; 4]| {
        (0..4)
            .map(|k| (a[k] - b[k]).abs() / (hi[k] - lo[k]))
            .fold(0.0, f64::max)
    };
    let mut out = ReplayFigures {
        steps: problems.len(),
        max_u0_deviation_box_fraction: 0.0,
        max_u0_deviation_box_fraction_tight: 0.0,
        max_kkt_residual: 0.0,
        verdict_disagreements: 0,
    };
    for p in problems {
        let a = asq.solve(&p.x0, &p.refs, &p.uff, &p.dist);
        let b = cl.solve(&p.x0, &p.refs, &p.uff, &p.dist);
        let c = tight.solve(&p.x0, &p.refs, &p.uff, &p.dist);
        if let Some(k) = asq.certificate() {
            out.max_kkt_residual = out.max_kkt_residual.max(k.max());
        }
        match (&a, &b, &c) {
            (Ok(a), Ok(b), Ok(c)) => {
                out.max_u0_deviation_box_fraction =
                    out.max_u0_deviation_box_fraction.max(dev(&a.u0, &b.u0));
                out.max_u0_deviation_box_fraction_tight = out
                    .max_u0_deviation_box_fraction_tight
                    .max(dev(&a.u0, &c.u0));
            }
            (Err(_), Err(_), Err(_)) => {}
            _ => out.verdict_disagreements += 1,
        }
    }
    Ok(out)
}

/// Run the benchmark for (at least) `steps` MPC steps per solver and scenario with the
/// default MPC configuration.
pub fn bench_mpc(steps: usize, seed: u64) -> Result<MpcBenchReport, QuadError> {
    bench_mpc_with(&MpcConfig::default(), steps, seed)
}

/// Both solvers and the replay on one scenario.
pub fn bench_scenario(
    cfg: &MpcConfig,
    scenario: BenchScenario,
    steps: usize,
    seed: u64,
) -> Result<ScenarioFigures, QuadError> {
    let as_cfg = MpcConfig {
        solver: QpSolver::ActiveSet,
        ..cfg.clone()
    };
    let cl_cfg = MpcConfig {
        solver: QpSolver::Clarabel,
        ..cfg.clone()
    };
    let mut as_runs = vec![episode(&as_cfg, scenario, steps, seed, true)?];
    for _ in 1..RUNS {
        as_runs.push(episode(&as_cfg, scenario, steps, seed, false)?);
    }
    let mut cl_runs = Vec::new();
    for _ in 0..RUNS {
        cl_runs.push(episode(&cl_cfg, scenario, steps, seed, false)?);
    }
    Ok(ScenarioFigures {
        scenario,
        replay: replay(cfg, &as_runs[0].problems)?,
        active_set: figures(QpSolver::ActiveSet, &as_runs)?,
        clarabel: figures(QpSolver::Clarabel, &cl_runs)?,
    })
}

/// As [`bench_mpc`] with a given MPC configuration (its `solver` is overridden: both run).
pub fn bench_mpc_with(
    cfg: &MpcConfig,
    steps: usize,
    seed: u64,
) -> Result<MpcBenchReport, QuadError> {
    let af = QuadAirframe::new(&bench_flight_config(cfg, BenchScenario::Survey).airframe)?;
    let t0 = Instant::now();
    let probe = Mpc::new(
        &af,
        &MpcConfig {
            solver: QpSolver::ActiveSet,
            ..cfg.clone()
        },
        0.0,
    )?;
    let setup_us = t0.elapsed().as_secs_f64() * 1e6;
    let scenarios = vec![
        bench_scenario(cfg, BenchScenario::Survey, steps, seed)?,
        bench_scenario(cfg, BenchScenario::Aggressive, steps, seed)?,
    ];
    let worst = |f: fn(&SolverFigures) -> f64| {
        scenarios
            .iter()
            .map(|s| f(&s.active_set))
            .fold(f64::NAN, f64::max)
    };
    let steps_total: usize = scenarios.iter().map(|s| s.active_set.steps).sum();
    let fallbacks: u64 = scenarios.iter().map(|s| s.active_set.fallbacks).sum();
    let (vars, rows) = probe.condensed_size();
    Ok(MpcBenchReport {
        name: "mpc",
        scenario: "synthetic 4-row block (30 m rows, 12 % slope) at 4.5 + 3.0 kg on the nonlinear \
                   plant with sensor noise and gusty wind (Dryden turbulence + discrete gusts), \
                   missions back to back: the survey (3 m/s, 3 m/s wind) and a 10 m-row block \
                   flown hard (7 m/s, 6 m/s² turns, 5 m/s wind)",
        formulation: cfg.formulation,
        states: 12,
        inputs: 4,
        horizon: probe.horizon(),
        qp_variables: vars,
        qp_general_rows: rows,
        clarabel_qp_size: probe.qp_size(),
        steps: steps_total,
        p50_us: worst(|f| f.step_p50_us),
        p99_us: worst(|f| f.step_p99_us),
        max_us: worst(|f| f.step_max_us),
        min_of_runs_p50_us: worst(|f| f.step_min_of_runs_p50_us),
        min_of_runs_p99_us: worst(|f| f.step_min_of_runs_p99_us),
        fallbacks,
        fallback_fraction: fallbacks as f64 / steps_total.max(1) as f64,
        setup_us,
        scenarios,
        target_p50_us: 30.0,
        target_p99_us: 150.0,
        target_fallback_fraction: 0.001,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_both_solvers_on_the_closed_loop() {
        // sizes, solve health and the replay's agreement; no timing assertions
        let r = bench_mpc(300, 1).expect("bench");
        assert_eq!((r.states, r.inputs, r.horizon), (12, 4, 20));
        assert_eq!((r.qp_variables, r.qp_general_rows), (80, 160));
        assert_eq!(r.clarabel_qp_size, (320, 720));
        assert_eq!(r.scenarios.len(), 2);
        for s in &r.scenarios {
            for f in [&s.active_set, &s.clarabel] {
                assert!(f.steps >= 300 && f.missions >= 1);
                assert_eq!(f.mpc_failures, 0, "{f:?}");
                assert!(f.step_p50_us <= f.step_p99_us && f.step_p99_us <= f.step_max_us);
                assert!(f.all_landed, "{f:?}");
            }
            assert_eq!(s.clarabel.solver, QpSolver::Clarabel);
            assert_eq!(s.clarabel.fallbacks, 0);
            assert_eq!(s.replay.steps, s.active_set.steps);
            assert_eq!(s.replay.verdict_disagreements, 0);
            assert!(s.replay.max_kkt_residual <= 1e-9, "{:?}", s.replay);
            assert!(
                s.replay.max_u0_deviation_box_fraction_tight <= 1e-4,
                "{:?}",
                s.replay
            );
        }
        // the survey is flown end to end by both; the hard flight really activates constraints
        let survey = &r.scenarios[0].active_set;
        assert!(survey.passes_done == survey.passes_total, "{survey:?}");
        let hard = &r.scenarios[1];
        assert!(hard.active_set.steps_with_active_constraint > 0, "{hard:?}");
        assert!(hard.clarabel.steps_with_active_constraint > 0, "{hard:?}");
    }
}
