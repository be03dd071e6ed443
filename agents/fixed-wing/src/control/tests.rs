use super::*;
use crate::sim::synthetic_survey;
use proptest::prelude::*;

fn controller() -> FlightController {
    FlightController::new(&synthetic_survey(), &FlightControllerConfig::default()).expect("ctl")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_measurement_gives_finite_commands_within_travel(
        e in -2000.0..2000.0f64, n in -2000.0..2000.0f64, up in -100.0..1000.0f64,
        v in 0.0..40.0f64, gamma in -1.0..1.0f64, heading in -10.0..10.0f64,
        alpha in -1.0..1.0f64, q in -5.0..5.0f64, roll in -3.0..3.0f64, p in -5.0..5.0f64,
        t in 0.0..1000.0f64,
    ) {
        let mut ctl = controller();
        let m = AircraftState { east: e, north: n, up, airspeed: v, gamma, heading, alpha,
            pitch_rate: q, roll, roll_rate: p };
        for k in 0..3 {
            let c = ctl.step(t + k as f64 * 0.1, &m);
            let af = FixedWingAirframe::mh900();
            prop_assert!(c.throttle.is_finite() && (0.0..=1.0).contains(&c.throttle));
            prop_assert!(c.elevator.abs() <= af.max_deflection_rad + 1e-12);
            prop_assert!(c.aileron.abs() <= af.max_deflection_rad + 1e-12);
            // commands never leave the ±20 % band (the clamp)
            for (j, (lo, hi)) in ctl.actuator_band().iter().enumerate() {
                let x = c.to_array()[j];
                prop_assert!(x >= lo - 1e-12 && x <= hi + 1e-12);
            }
        }
        prop_assert_eq!(ctl.stats().steps, 3);
    }
}

#[test]
fn sim_plant_is_deterministic_and_holds_trim_in_calm_air() {
    let af = FixedWingAirframe::mh900();
    let t = trim(&af, 12.0).expect("trim");
    let s0 = t.state_at(0.0, 0.0, 200.0, 1.0);
    let mut a = FixedWingSim::new(
        &af,
        s0,
        &SurveyWindConfig::calm(),
        &FixedWingSensorNoise::none(),
        0.01,
        3,
    )
    .expect("plant");
    for _ in 0..50 {
        a.apply(&t.actuators, 0.1).expect("apply");
    }
    assert!((a.time_s() - 5.0).abs() < 1e-9);
    assert!((a.state().aircraft.up - 200.0).abs() < 1e-6);
    let m = a.measure();
    assert_eq!(m, a.state().aircraft, "no noise configured");
    let mut b = FixedWingSim::new(
        &af,
        s0,
        &SurveyWindConfig::default(),
        &FixedWingSensorNoise::default(),
        0.01,
        4,
    )
    .expect("plant");
    let mut c = b.clone();
    for _ in 0..20 {
        b.apply(&t.actuators, 0.1).expect("apply");
        c.apply(&t.actuators, 0.1).expect("apply");
        assert_eq!(b.measure(), c.measure());
    }
    assert!(
        FixedWingSim::new(
            &af,
            s0,
            &SurveyWindConfig::calm(),
            &FixedWingSensorNoise::none(),
            0.5,
            1
        )
        .is_err()
    );
}
