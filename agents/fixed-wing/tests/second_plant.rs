//! The vehicle seam, proved: the fixed-wing's guidance and tube MPC, unchanged, fly an aircraft
//! that is not the one they were tuned on: 10 % heavier than the airframe they were given,
//! with every command reaching the surfaces one control period late (a transport delay the
//! controller does not model), in a 2.5 m/s crosswind, and without ground truth (the figures
//! come from the aircraft's own state estimate, as on a real autopilot).

use vigna_fixedwing::control::{FixedWingPlant, FixedWingSim};
use vigna_fixedwing::model::{AircraftState, Commands};
use vigna_fixedwing::sim::{
    FlightConfig, fly_mission, fly_mission_on, gentle_slope, sim_aircraft, synthetic_survey,
};
use vigna_fixedwing::{FixedWingSimError, FixedWingTruth};

/// The simulated aircraft of a heavier airframe, behind a one-period command delay, showing
/// only its measurements.
struct LateHeavyAircraft {
    inner: FixedWingSim,
    pending: Option<Commands>,
}

impl FixedWingPlant for LateHeavyAircraft {
    fn measure(&mut self) -> AircraftState {
        self.inner.measure()
    }

    fn apply(&mut self, commands: &Commands, dt_s: f64) -> Result<(), FixedWingSimError> {
        let late = self.pending.replace(*commands).unwrap_or(*commands);
        self.inner.apply(&late, dt_s)
    }

    fn time_s(&self) -> f64 {
        self.inner.time_s()
    }

    fn truth(&self) -> Option<FixedWingTruth> {
        None
    }
}

#[test]
fn the_controller_flies_an_aircraft_it_was_not_tuned_on() {
    let wps = synthetic_survey();
    let cfg = FlightConfig::default();
    let mut other = cfg.clone();
    other.controller.airframe.mass_kg *= 1.1;
    other.wind.mean_enu_mps = [2.5, 0.0, 0.0];
    let mut plant = LateHeavyAircraft {
        inner: sim_aircraft(&wps, &other, 11).expect("aircraft"),
        pending: None,
    };
    let log = fly_mission_on(&mut plant, &wps, &cfg, &gentle_slope, &mut |_| true).expect("flight");
    let sim = fly_mission(&wps, &cfg, &gentle_slope, 11).expect("flight on the simulation");
    let (m, s) = (&log.metrics, &sim.metrics);
    eprintln!("second plant {m:?}\nthe simulation {s:?}");
    assert!(m.completed, "{m:?}");
    // an MPC step or two may find no feasible plan for a state its model did not foresee (the
    // step falls back to the LQR law saturated at the actuator band); measured: 1 of 1201
    assert!(m.infeasible_steps <= 5, "{m:?}");
    assert!(m.max_dev_pct.max <= 10.0, "{m:?}");
    // the same bound as on the simulation (the overshoot after each turn dominates the
    // largest cross-track error); measured: mean 4.5 m, max 8.9 m
    assert!(
        m.cross_track_mean_m < 6.0 && m.cross_track_max_m < 20.0,
        "{m:?}"
    );
    assert!(m.agl_min_m > 100.0, "{m:?}");
    // the flight was this aircraft's: its clock, and deviations unlike the simulated one's
    assert!((m.flight_time_s - plant.time_s()).abs() < 1e-6);
    assert!(
        (m.max_dev_pct.max - s.max_dev_pct.max).abs() > 1e-3,
        "{m:?}"
    );
    // without ground truth the flight saw no wind to report
    assert_eq!(m.wind_max_mps, 0.0);
}
