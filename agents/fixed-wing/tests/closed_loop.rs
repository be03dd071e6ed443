//! Closed-loop targets of issue 3 on the synthetic survey (4 legs of 300 m, 80 m apart, 150 m
//! above a plane rising 1.5 % east and 1 % north): guidance + tube MPC flying the nonlinear
//! MH900 model with turbulence, sensor noise and mean wind.

use vigna_fixedwing::control::{
    FixedWingPlant, FixedWingSensorNoise, FixedWingSim, FlightController, FlightControllerConfig,
};
use vigna_fixedwing::guidance::Waypoint;
use vigna_fixedwing::model::{AircraftState, trim};
use vigna_fixedwing::sim::{
    FlightConfig, SurveyFlightLog, fly_mission, gentle_slope, synthetic_survey,
};
use vigna_fixedwing::wind::SurveyWindConfig;
use vigna_fixedwing::{ControlError, FlightError, GuidanceError};

fn fly(wind: SurveyWindConfig, seed: u64) -> SurveyFlightLog {
    let cfg = FlightConfig {
        wind,
        ..FlightConfig::default()
    };
    fly_mission(&synthetic_survey(), &cfg, &gentle_slope, seed).expect("flight")
}

fn print(name: &str, log: &SurveyFlightLog) {
    let m = &log.metrics;
    println!(
        "{name}: dev % alt {:.2} hdg {:.2} spd {:.2}; violations {}; infeasible {}; resets {}; captures {}; {:.1} s; cte max {:.1} mean {:.1} m",
        m.max_dev_pct.altitude,
        m.max_dev_pct.heading,
        m.max_dev_pct.airspeed,
        m.constraint_violations.total,
        m.infeasible_steps,
        m.tube_resets,
        m.captures,
        m.flight_time_s,
        m.cross_track_max_m,
        m.cross_track_mean_m
    );
}

#[test]
fn calm_air_tracks_within_5_percent() {
    let log = fly(SurveyWindConfig::calm(), 1);
    print("calm", &log);
    let m = &log.metrics;
    assert!(m.completed, "{:?}", m.unheld);
    assert!(m.max_dev_pct.max < 5.0, "{:?}", m.max_dev_pct);
    assert_eq!(m.constraint_violations.total, 0);
    assert_eq!(m.infeasible_steps, 0);
    assert!(m.unheld.is_empty(), "{:?}", m.unheld);
    // the ground track stays near the legs (the overshoot after each turn dominates)
    assert!(
        m.cross_track_mean_m < 6.0 && m.cross_track_max_m < 20.0,
        "{m:?}"
    );
}

#[test]
fn turbulence_1_mps_keeps_every_state_within_10_percent() {
    for seed in [1, 2, 3] {
        let log = fly(SurveyWindConfig::default(), seed);
        print(&format!("turbulence seed {seed}"), &log);
        let m = &log.metrics;
        assert!(m.completed);
        // the paper's bound; we measured 5.0–5.5 % (airspeed is the worst state)
        assert!(m.max_dev_pct.max < 10.0, "{:?}", m.max_dev_pct);
        assert!(
            m.max_dev_pct.altitude < 5.0 && m.max_dev_pct.heading < 5.0,
            "{:?}",
            m.max_dev_pct
        );
        assert_eq!(
            m.state_exceedances.altitude
                + m.state_exceedances.heading
                + m.state_exceedances.airspeed,
            0
        );
        // the actuators never left the band (the log's actuator positions, below); the law's
        // demand may exceed it in rare steps because the throttle band is not tightened by the
        // measurement-noise term (see TubeDesign::new): allow at most 0.5 % of the steps and an
        // excess of at most 5 % of the band, where the clamp acts
        let v = &m.constraint_violations;
        assert!((v.total as f64) <= 0.005 * m.mpc_steps as f64, "{v:?}");
        assert!(
            v.max_excess[0] <= 0.01 && v.max_excess[1] <= 0.005 && v.max_excess[2] <= 0.005,
            "{v:?}"
        );
        // the turbulence really was there
        assert!(m.wind_max_mps > 0.5, "{}", m.wind_max_mps);
        // the controls stayed inside the ±20 % band about trim (the log holds what was sent
        // and the actuator positions)
        let t = trim(&FlightConfig::default().controller.airframe, 12.0).expect("trim");
        for c in &log.controls {
            assert!((c.actuators.throttle - t.actuators.throttle).abs() <= 0.2 + 1e-9);
            assert!((c.actuators.aileron - t.actuators.aileron).abs() <= 5f64.to_radians() + 1e-9);
        }
    }
}

#[test]
fn mean_wind_5_mps_stays_within_10_percent() {
    for (e, n) in [(5.0, 0.0), (0.0, 5.0), (-3.5355, 3.5355)] {
        let log = fly(
            SurveyWindConfig {
                mean_enu_mps: [e, n, 0.0],
                ..SurveyWindConfig::default()
            },
            4,
        );
        print(&format!("wind ({e}, {n})"), &log);
        let m = &log.metrics;
        assert!((m.wind_mps - 5.0).abs() < 1e-3);
        assert!(m.completed);
        assert!(m.max_dev_pct.max < 10.0, "{:?}", m.max_dev_pct);
        let v = &m.constraint_violations;
        assert!((v.total as f64) <= 0.005 * m.mpc_steps as f64, "{v:?}");
        assert_eq!(
            m.state_exceedances.altitude
                + m.state_exceedances.heading
                + m.state_exceedances.airspeed,
            0
        );
    }
}

#[test]
fn a_storm_is_reported_as_unheld_constraints() {
    // 11 m/s across the legs plus 3 m/s turbulence: beyond what the ±20 % throttle band and the
    // ±10 % airspeed band can absorb; the log must say which constraint was not held
    let cfg = FlightConfig {
        wind: SurveyWindConfig {
            mean_enu_mps: [0.0, 11.0, 0.0],
            turbulence_sigma_mps: 3.0,
            ..SurveyWindConfig::default()
        },
        max_time_s: Some(150.0),
        ..FlightConfig::default()
    };
    match fly_mission(&synthetic_survey(), &cfg, &gentle_slope, 5) {
        Ok(log) => {
            print("storm", &log);
            let m = &log.metrics;
            let exceeded = m.state_exceedances.altitude
                + m.state_exceedances.heading
                + m.state_exceedances.airspeed
                + m.constraint_violations.total;
            assert!(exceeded > 0 || !m.completed, "{m:?}");
            assert_eq!(
                m.completed,
                !m.unheld
                    .iter()
                    .any(|s| s.starts_with("mission not completed"))
            );
            assert!(!m.unheld.is_empty());
            if m.state_exceedances.airspeed > 0 {
                assert!(
                    m.unheld.iter().any(|s| s.starts_with("airspeed")),
                    "{:?}",
                    m.unheld
                );
                assert!(m.max_dev_pct.airspeed > 10.0);
            }
        }
        // leaving the flight envelope is an error, not a panic
        Err(e) => assert!(matches!(e, FlightError::FixedWingPlant(_)), "{e}"),
    }
}

#[test]
fn same_seed_same_log_other_seed_other_log() {
    let a = fly(SurveyWindConfig::default(), 11);
    let b = fly(SurveyWindConfig::default(), 11);
    assert_eq!(a, b);
    let c = fly(SurveyWindConfig::default(), 12);
    assert_ne!(a.track, c.track);
}

#[test]
fn captures_cover_the_flight_with_front_overlap() {
    let log = fly(SurveyWindConfig::default(), 1);
    let m = &log.metrics;
    // 1 Hz from t = 0 until the last waypoint is reached
    let expected = m.flight_time_s.floor() as usize + 1;
    assert!(
        m.captures.abs_diff(expected) <= 1,
        "{} vs {expected}",
        m.captures
    );
    assert_eq!(m.captures, log.captures.len());
    for w in log.captures.windows(2) {
        assert!((w[1].time_s - w[0].time_s - 1.0).abs() < 1e-6);
    }
    // every footprint reaches the ground; in level flight it is about 133 m × 100 m, and
    // consecutive images on a straight leg are < 15 m apart, so the along-track overlap
    // exceeds 85 %
    let mut straight_pairs = 0;
    for w in log.captures.windows(2) {
        let f = w[0].footprint.expect("footprint");
        if w[0].roll.abs() < 3f64.to_radians() && w[1].roll.abs() < 3f64.to_radians() {
            let across = ((f[1][0] - f[0][0]).powi(2) + (f[1][1] - f[0][1]).powi(2)).sqrt();
            assert!((across - 133.3).abs() < 12.0, "{across}");
            straight_pairs += 1;
            let d = ((w[1].position[0] - w[0].position[0]).powi(2)
                + (w[1].position[1] - w[0].position[1]).powi(2))
            .sqrt();
            assert!(d < 15.0, "{d}");
            let along = ((f[0][0] - f[3][0]).powi(2) + (f[0][1] - f[3][1]).powi(2)).sqrt();
            assert!(1.0 - d / along > 0.85, "overlap {}", 1.0 - d / along);
        }
    }
    assert!(straight_pairs > 50, "{straight_pairs}");
}

#[test]
fn track_follows_the_terrain_at_150_m() {
    let log = fly(SurveyWindConfig::default(), 2);
    for s in &log.track {
        let agl = s.state.up - s.terrain_m;
        // the waypoints are 150 m above the plane, the ramp between them is linear (eq. 6), so
        // the height above ground stays near 150 m; the bound adds the ±10 % state band
        assert!((agl - 150.0).abs() < 15.0, "{agl} at t = {}", s.time_s);
    }
}

#[test]
fn step_api_drives_any_plant_and_rejects_garbage() {
    let wps = synthetic_survey();
    let cfg = FlightControllerConfig::default();
    let mut ctl = FlightController::new(&wps, &cfg).expect("controller");
    let t = trim(&cfg.airframe, 12.0).expect("trim");
    let initial = t.state_at(
        wps[0].east,
        wps[0].north,
        wps[0].up,
        std::f64::consts::FRAC_PI_2,
    );
    let mut plant = FixedWingSim::new(
        &cfg.airframe,
        initial,
        &SurveyWindConfig::default(),
        &FixedWingSensorNoise::default(),
        0.01,
        9,
    )
    .expect("plant");
    let mut last = None;
    for k in 0..300 {
        let m = plant.measure();
        let c = ctl.step(k as f64 * 0.1, &m);
        plant.apply(&c, 0.1).expect("apply");
        last = Some(c);
    }
    assert_eq!(ctl.stats().steps, 300);
    // a NaN measurement holds the last commands and is counted
    let bad = AircraftState {
        airspeed: f64::NAN,
        ..plant.measure()
    };
    let c = ctl.step(30.0, &bad);
    assert_eq!(Some(c), last);
    assert_eq!(ctl.stats().rejected_measurements, 1);
    assert!(ctl.last_step().is_some());
    // the tube figures are available for the report
    let f = ctl.tube_figures();
    assert!(f.s > 0 && f.alpha > 0.0 && f.alpha <= 0.05);
}

#[test]
fn bad_missions_are_errors() {
    let cfg = FlightConfig::default();
    let one = [Waypoint {
        east: 0.0,
        north: 0.0,
        up: 100.0,
    }];
    assert!(matches!(
        fly_mission(&one, &cfg, &gentle_slope, 1),
        Err(FlightError::Control(ControlError::Guidance(
            GuidanceError::TooFewWaypoints(1)
        )))
    ));
    assert!(fly_mission(&[], &cfg, &gentle_slope, 1).is_err());
    let nan_terrain = |_: f64, _: f64| f64::NAN;
    assert!(matches!(
        fly_mission(&synthetic_survey(), &cfg, &nan_terrain, 1),
        Err(FlightError::Terrain { .. })
    ));
    let bad = FlightConfig {
        log_every: 0,
        ..FlightConfig::default()
    };
    assert!(fly_mission(&synthetic_survey(), &bad, &gentle_slope, 1).is_err());
    let mut bad = FlightConfig::default();
    bad.controller.mpc.horizon = 0;
    assert!(fly_mission(&synthetic_survey(), &bad, &gentle_slope, 1).is_err());
    let mut bad = FlightConfig::default();
    bad.wind.turbulence_direction_enu = [0.0; 3];
    assert!(fly_mission(&synthetic_survey(), &bad, &gentle_slope, 1).is_err());
    // a disturbance far beyond the actuator bands: the tube cannot be built, which is an error
    let mut bad = FlightConfig::default();
    bad.controller.design_wind.turbulence_sigma_mps = 20.0;
    assert!(matches!(
        fly_mission(&synthetic_survey(), &bad, &gentle_slope, 1),
        Err(FlightError::Control(ControlError::Mpc(_)))
    ));
}

/// `agl_min_m` is measured over the ground the flight is judged on, not over the waypoints'
/// plan: a true ground 100 m higher than the one the grid was planned over takes 100 m off it,
/// while the flight itself (which only sees its waypoints) is the same.
#[test]
fn the_height_above_ground_is_taken_over_the_ground_it_is_given() {
    let cfg = FlightConfig::default();
    let higher = |e: f64, n: f64| gentle_slope(e, n) + 100.0;
    let planned = fly_mission(&synthetic_survey(), &cfg, &gentle_slope, 1).expect("flight");
    let true_ground = fly_mission(&synthetic_survey(), &cfg, &higher, 1).expect("flight");
    let (a, b) = (planned.metrics.agl_min_m, true_ground.metrics.agl_min_m);
    eprintln!("agl_min planned {a:.1} m, over the higher ground {b:.1} m");
    assert!(a > 140.0, "{a}");
    assert!((a - b - 100.0).abs() < 1e-6, "{a} {b}");
    assert_eq!(
        planned.metrics.max_dev_pct.heading,
        true_ground.metrics.max_dev_pct.heading
    );
}
