//! Closed-loop flights over the synthetic 4-row block on a sloped terrain.

use vigna_qp::QpSolver;
use vigna_quadrotor::control::{ControlMode, QuadController, QuadControllerConfig, QuadrotorPlant};
use vigna_quadrotor::error::QuadError;
use vigna_quadrotor::model::{QuadAirframe, QuadAirframeConfig, QuadCommand, State12, idx};
use vigna_quadrotor::mpc::MpcConfig;
use vigna_quadrotor::reference::{FlightPhase, ReferenceConfig, TrajectoryReference};
use vigna_quadrotor::scenario::{synthetic_block, synthetic_terrain};
use vigna_quadrotor::sim::{
    Flight, FlightWorld, QuadConfig, QuadSensorNoise, QuadrotorSim, fly_passes, fly_passes_in,
};
use vigna_quadrotor::wind::QuadWindConfig;

fn check_targets(name: &str, m: &vigna_quadrotor::sim::QuadMetrics) {
    assert_eq!(m.passes_done, m.passes_total, "{name}: passes {m:?}");
    assert!(m.dev_max_pct <= 10.0, "{name}: deviation {m:?}");
    assert!(m.agl_err_max_m <= 0.3, "{name}: agl {m:?}");
    assert!(m.row_clearance_min_m >= 1.0, "{name}: clearance {m:?}");
    assert_eq!(m.thrust_shortfall_steps, 0, "{name}: {m:?}");
    assert_eq!(m.torque_shortfall_steps, 0, "{name}: {m:?}");
    assert_eq!(m.rotor_saturation_steps, 0, "{name}: {m:?}");
    assert_eq!(m.thrust_at_limit_steps, 0, "{name}: {m:?}");
    assert_eq!(m.torque_at_limit_steps, 0, "{name}: {m:?}");
    // the map is the truth here: the map's figures are the true ones
    assert_eq!(m.agl_err_max_m, m.agl_err_map_max_m, "{name}");
    assert_eq!(m.row_clearance_min_m, m.row_clearance_map_min_m, "{name}");
    assert_eq!(m.mpc_failures, 0, "{name}");
    assert!(m.landed && m.landing_error_m < 0.3, "{name}: landing {m:?}");
}

#[test]
fn calm_flight_meets_the_targets() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig::default();
    let log = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 1).expect("flight");
    let m = &log.metrics;
    check_targets("calm", m);
    // flight time is the reference duration plus the touchdown detection
    assert!(
        (m.flight_time_s - log.reference_duration_s).abs() < 3.0,
        "{m:?}"
    );
    // the log shows every phase, and the cruise at 1.5 m above ground
    let phases: Vec<FlightPhase> = log.rows.iter().map(|r| r.phase).collect();
    for p in [
        FlightPhase::TakeOff,
        FlightPhase::Cruise,
        FlightPhase::Climb,
        FlightPhase::Overflight,
        FlightPhase::Landing,
    ] {
        assert!(phases.contains(&p), "missing {p:?}");
    }
    let over: Vec<_> = log
        .rows
        .iter()
        .filter(|r| r.phase == FlightPhase::Overflight)
        .collect();
    assert!(over.iter().all(|r| r.x[idx::Z] - r.ground_z > 2.5));
    // thrust commands stay near hover on average (m g ≈ 44 N at 4.5 kg)
    let mean_t: f64 = log
        .rows
        .iter()
        .filter(|r| r.phase == FlightPhase::Cruise)
        .map(|r| r.cmd.thrust_n)
        .sum::<f64>()
        / log
            .rows
            .iter()
            .filter(|r| r.phase == FlightPhase::Cruise)
            .count() as f64;
    assert!((mean_t - 4.5 * 9.80665).abs() < 2.0, "mean thrust {mean_t}");
}

#[test]
fn gusty_wind_full_payload_meets_the_targets() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig {
        airframe: QuadAirframeConfig {
            payload_kg: 3.0,
            ..Default::default()
        },
        wind: QuadWindConfig::gusty(3.0, 2.0),
        ..Default::default()
    };
    let log = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 7).expect("flight");
    check_targets("gusty", &log.metrics);
    // the wind really blew: mean speed near 3 m/s, gusts above it
    let airborne: Vec<_> = log
        .rows
        .iter()
        .filter(|r| r.x[idx::Z] - r.ground_z > 0.5)
        .collect();
    let speeds: Vec<f64> = airborne
        .iter()
        .map(|r| r.wind[0].hypot(r.wind[1]))
        .collect();
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    let max = speeds.iter().cloned().fold(0.0, f64::max);
    assert!(
        mean > 2.5 && mean < 4.5 && max > 3.8,
        "wind mean {mean} max {max}"
    );
}

#[test]
fn same_seed_same_flight_and_stepwise_api_matches() {
    let b = synthetic_block(12.0, 2.8, 0.4);
    let cfg = QuadConfig {
        wind: QuadWindConfig::gusty(3.0, 1.0),
        ..Default::default()
    };
    let a = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 3).expect("a");
    let mut f = Flight::new(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 3).expect("f");
    let mut steps = 0;
    let mut last_progress = 0.0;
    while !f.is_done() {
        let rep = f.step().expect("step");
        assert!(rep.progress >= last_progress);
        last_progress = rep.progress;
        steps += 1;
    }
    assert!(steps > 100);
    let b2 = f.finish();
    assert_eq!(a.metrics, b2.metrics);
    let c = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 4).expect("c");
    assert_ne!(a.metrics.pos_dev_rms_m, c.metrics.pos_dev_rms_m);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let b = synthetic_block(12.0, 2.8, 0.4);
    let heavy = QuadConfig {
        airframe: QuadAirframeConfig {
            payload_kg: 3.5,
            ..Default::default()
        },
        ..Default::default()
    };
    assert!(matches!(
        fly_passes(&b.path, b.home, &heavy, &synthetic_terrain, &b.rows, 1),
        Err(QuadError::Overweight { .. })
    ));
    let mut small = b.path.clone();
    small.bounds.max[0] = 10.0;
    assert!(matches!(
        fly_passes(
            &small,
            b.home,
            &QuadConfig::default(),
            &synthetic_terrain,
            &b.rows,
            1
        ),
        Err(QuadError::ReferenceOutOfMap { .. })
    ));
    let bad_mpc = QuadConfig {
        mpc: MpcConfig {
            horizon: 0,
            ..Default::default()
        },
        ..Default::default()
    };
    assert!(fly_passes(&b.path, b.home, &bad_mpc, &synthetic_terrain, &b.rows, 1).is_err());
}

/// A plant wrapper that corrupts one measurement (a glitching attitude estimate), through the
/// same `QuadrotorPlant` trait an autopilot bridge would implement.
struct Glitch<'a> {
    inner: QuadrotorSim<'a>,
    k: usize,
    at: usize,
}

impl QuadrotorPlant for Glitch<'_> {
    fn measure(&mut self) -> Result<State12, QuadError> {
        let mut m = self.inner.measure()?;
        self.k += 1;
        if self.k == self.at {
            m[idx::PHI] = 1.4; // 80° roll, far outside the state box: the QP is infeasible
            m[idx::P] = 3.9;
        }
        Ok(m)
    }
    fn apply(&mut self, cmd: &QuadCommand, dt_s: f64) -> Result<(), QuadError> {
        self.inner.apply(cmd, dt_s)
    }
    fn time_s(&self) -> f64 {
        self.inner.time_s()
    }
}

#[test]
fn infeasible_step_falls_back_to_hover_then_lands() {
    // the same with either QP solver: the fallback does not depend on which one found the QP
    // infeasible
    for solver in [QpSolver::ActiveSet, QpSolver::Clarabel] {
        glitch_then_land(solver);
    }
}

fn glitch_then_land(solver: QpSolver) {
    let b = synthetic_block(12.0, 2.8, 0.4);
    let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("af");
    let reference = TrajectoryReference::build(
        &b.path,
        b.home,
        &ReferenceConfig::default(),
        &synthetic_terrain,
    )
    .expect("ref");
    let mut ctrl = QuadController::new(
        &af,
        &MpcConfig {
            solver,
            ..MpcConfig::default()
        },
        &QuadControllerConfig::default(),
        reference,
    )
    .expect("ctrl");
    let inner = QuadrotorSim::new(
        af.clone(),
        b.home,
        &QuadWindConfig::calm(),
        &QuadSensorNoise::default(),
        synthetic_terrain,
        0.005,
        9,
    )
    .expect("plant");
    let glitch_step = 400; // 8 s: cruising in the first row
    let mut plant = Glitch {
        inner,
        k: 0,
        at: glitch_step,
    };
    let dt = ctrl.dt_s();
    let mut t = 0.0;
    let mut fallback_seen = None;
    let mut hold = None;
    let mut max_hold_dev: f64 = 0.0;
    for _ in 0..3000 {
        let x = plant.measure().expect("measure");
        let out = ctrl.step(t, &x);
        assert!(af.limits.thrust_ok(&out.cmd, 1e-9) && af.limits.torque_ok(&out.cmd, 1e-9));
        if let ControlMode::Fallback { reason, since_s } = &out.mode {
            if fallback_seen.is_none() {
                assert!(reason.contains("infeasible"), "{reason}");
                assert!(out.failure.is_some());
                fallback_seen = Some(*since_s);
                hold = Some(out.reference.p);
            }
            // during the hover part, the vehicle stays near the hold point
            let tx = plant.inner.true_state();
            if let Some(h) = hold
                && t - since_s < 2.0
                && t - since_s > 1.5
            {
                max_hold_dev = max_hold_dev.max((tx[0] - h[0]).hypot(tx[1] - h[1]));
            }
        }
        if ctrl.is_landed() {
            break;
        }
        plant.apply(&out.cmd, dt).expect("apply");
        t += dt;
    }
    let since = fallback_seen.expect("fallback must be reported");
    assert!((since - (glitch_step - 1) as f64 * dt).abs() < 1e-6);
    assert!(ctrl.is_landed(), "must land after the fallback");
    assert_eq!(ctrl.mode(), ControlMode::Landed);
    // it stopped from 3 m/s within a couple of metres and landed near the hold point
    assert!(max_hold_dev < 2.5, "drift while holding {max_hold_dev}");
    let tx = plant.inner.true_state();
    let h = hold.expect("hold");
    assert!(
        (tx[0] - h[0]).hypot(tx[1] - h[1]) < 2.5,
        "landed at {:?}, hold {h:?}, t {t}, max_hold_dev {max_hold_dev}",
        tx
    );
    // touchdown is declared when the descent has stopped (on the ground, or above a
    // reference that went below the sloped ground); after this glitch the vehicle tumbles
    // (the LQR law's saturated error cannot damp the rates the glitch step caused, and the
    // MPC stays infeasible for many steps) and comes to rest up to 0.16 m above the terrain,
    // with either solver (measured over glitch times 300–500 and seeds 9–13)
    let agl = tx[idx::Z] - synthetic_terrain(tx[0], tx[1]);
    assert!(agl.abs() < 0.2, "{solver:?}: {agl}");
}

/// The plan is made on the map, the plant flies over the truth: a true ground 0.2 m higher
/// than the map's and the rows 0.5 m off show in the truth's figures and not in the map's.
#[test]
fn the_figures_measure_the_truth_the_controller_never_saw() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig::default();
    let higher = |x: f64, y: f64| synthetic_terrain(x, y) + 0.2;
    let shifted: Vec<Vec<[f64; 2]>> = b
        .rows
        .iter()
        .map(|r| r.iter().map(|p| [p[0], p[1] + 0.5]).collect())
        .collect();
    let world = FlightWorld {
        map_terrain: &synthetic_terrain,
        map_rows: &b.rows,
        true_terrain: &higher,
        true_rows: &shifted,
    };
    let m = fly_passes_in(&b.path, b.home, &cfg, world, 1)
        .expect("flight")
        .metrics;
    let map = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 1)
        .expect("flight")
        .metrics;
    eprintln!("truth {m:?}\nmap {map:?}");
    // the controller follows its plan over the map's terrain as well as before ...
    assert!(m.agl_err_map_max_m < 0.15, "{m:?}");
    // ... which is 0.2 m too low over the true ground
    assert!(m.agl_err_max_m > 0.15 && m.agl_err_max_m < 0.4, "{m:?}");
    // the inter-rows the vehicle flies are 0.5 m closer to the true rows on one side
    assert!(
        m.row_clearance_min_m < m.row_clearance_map_min_m - 0.3,
        "{m:?}"
    );
    assert!((m.row_clearance_map_min_m - map.row_clearance_map_min_m).abs() < 0.1);
    assert!(m.landed, "{m:?}");
}

/// What the vehicle could not do: a heavy vehicle in a 20 m/s gusty wind asks for all the
/// thrust and torque it has, while the nominal flights above do not (`check_targets`).
#[test]
fn a_heavy_vehicle_in_a_strong_wind_asks_more_than_its_rotors_give() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig {
        airframe: QuadAirframeConfig {
            payload_kg: 3.0,
            ..Default::default()
        },
        wind: QuadWindConfig::gusty(20.0, 2.0),
        ..Default::default()
    };
    let m = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 5)
        .expect("flight")
        .metrics;
    eprintln!("{m:?}");
    // the MPC keeps its demand inside the input box, and the box maps inside the rotors'
    // range: what shows is the controller asking for all the box gives (measured 13 steps
    // of thrust and 11 of torque on a bound before the MPC gives up: the vehicle cannot fly
    // in this)
    assert!(m.thrust_at_limit_steps > 0, "{m:?}");
    assert!(m.torque_at_limit_steps > 0, "{m:?}");
    assert!(m.mpc_failures > 0, "{m:?}");
    assert_eq!(m.passes_done, 0, "{m:?}");
}

/// The case study's disturbance (turbulence of about 1 m/s with gusts): the targets hold and
/// nothing is asked of the rotors that they cannot give.
#[test]
fn the_paper_s_turbulence_meets_the_targets() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig {
        wind: QuadWindConfig::paper([0.0, 0.0]),
        ..Default::default()
    };
    let log = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 2).expect("flight");
    eprintln!("{:?}", log.metrics);
    check_targets("paper", &log.metrics);
    assert_eq!(log.metrics.rotor_saturation_steps, 0);
    let peak = log
        .rows
        .iter()
        .map(|r| r.wind[0].hypot(r.wind[1]))
        .fold(0.0, f64::max);
    assert!(peak > 1.0, "the air was still: {peak}");
}

/// Rotors weaker than the controller believes (worn motors: half the thrust its airframe
/// says): the controller's demand stays inside its input box, but the plant's rotors cannot
/// give it, and the figures that measure the plant against the demand see it. With the rotors
/// the controller was told of, they stay at zero.
#[test]
fn rotors_weaker_than_the_controller_believes_saturate_and_fall_short() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig {
        wind: QuadWindConfig::paper([0.0, 0.0]),
        ..Default::default()
    };
    let mut worn = cfg.clone();
    worn.airframe.rotor_max_thrust_n *= 0.5;
    let world = FlightWorld::map_only(&synthetic_terrain, &b.rows);
    let fly = |plant_cfg: &QuadConfig| {
        let plant =
            vigna_quadrotor::sim_quadrotor(plant_cfg, b.home, synthetic_terrain, 3).expect("plant");
        let mut f = Flight::in_world(&b.path, b.home, &cfg, world, Box::new(plant)).expect("f");
        while !f.is_done() {
            f.step().expect("step");
        }
        f.finish().metrics
    };
    let (weak, nominal) = (fly(&worn), fly(&cfg));
    eprintln!("worn rotors {weak:?}\nas believed {nominal:?}");
    assert!(weak.rotor_saturation_steps > 0, "{weak:?}");
    assert!(
        weak.thrust_shortfall_steps + weak.torque_shortfall_steps > 0,
        "{weak:?}"
    );
    assert!(weak.thrust_shortfall_max_n > 1.0, "{weak:?}");
    assert_eq!(nominal.rotor_saturation_steps, 0);
    assert_eq!(
        (
            nominal.thrust_shortfall_steps,
            nominal.torque_shortfall_steps
        ),
        (0, 0)
    );
}
