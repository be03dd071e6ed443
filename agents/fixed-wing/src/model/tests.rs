use super::*;

#[test]
fn level_trim_is_plausible_and_steady() {
    let af = FixedWingAirframe::mh900();
    let t = trim(&af, 12.0).expect("trim");
    assert!(
        t.alpha > 2f64.to_radians() && t.alpha < 10f64.to_radians(),
        "{t:?}"
    );
    assert!(
        t.actuators.throttle > 0.3 && t.actuators.throttle < 0.7,
        "{t:?}"
    );
    assert!(t.actuators.elevator.abs() < 5f64.to_radians(), "{t:?}");
    assert!(t.roll.abs() < 1e-9);
    // the nonlinear model stays put for 10 s from trim
    let mut s = t.state_at(0.0, 0.0, 100.0, 0.3);
    for _ in 0..1000 {
        s = rk4_step(&af, &s, &t.actuators, [0.0; 3], 0.01);
    }
    assert!((s.aircraft.airspeed - 12.0).abs() < 1e-6);
    assert!((s.aircraft.up - 100.0).abs() < 1e-5);
    assert!((s.aircraft.heading - 0.3).abs() < 1e-9);
    // it flew 120 m on a heading of 0.3 rad clockwise from north
    assert!((s.aircraft.east - 120.0 * 0.3f64.sin()).abs() < 1e-3);
    assert!((s.aircraft.north - 120.0 * 0.3f64.cos()).abs() < 1e-3);
}

#[test]
fn turn_trim_matches_coordinated_turn_kinematics() {
    let af = FixedWingAirframe::mh900();
    let rate = 0.3;
    let t = trim_general(&af, 12.0, 0.0, rate).expect("trim");
    // coordinated turn: tan φ = V ψ̇ / g (thrust tilts the lift vector only slightly)
    let expect = (12.0 * rate / af.g).atan();
    assert!((t.roll - expect).abs() < 0.01, "{} vs {}", t.roll, expect);
    // more lift and more drag than level flight
    let l = trim(&af, 12.0).expect("trim");
    assert!(t.alpha > l.alpha);
    assert!(t.actuators.throttle > l.actuators.throttle);
    // the nonlinear model turns at the trimmed rate
    let mut s = t.state_at(0.0, 0.0, 100.0, 0.0);
    for _ in 0..100 {
        s = rk4_step(&af, &s, &t.actuators, [0.0; 3], 0.01);
    }
    assert!(
        (s.aircraft.heading - rate).abs() < 1e-4,
        "{}",
        s.aircraft.heading
    );
}

#[test]
fn climb_needs_more_throttle() {
    let af = FixedWingAirframe::mh900();
    let l = trim(&af, 12.0).expect("trim");
    let c = trim_general(&af, 12.0, 0.03, 0.0).expect("trim");
    assert!(c.actuators.throttle > l.actuators.throttle);
}

#[test]
fn bad_trim_inputs_are_errors() {
    let af = FixedWingAirframe::mh900();
    assert!(trim(&af, f64::NAN).is_err());
    assert!(trim(&af, 0.5).is_err());
    // far beyond stall speed: no trim within the stall angle
    assert!(trim(&af, 5.0).is_err());
    let mut bad = FixedWingAirframe::mh900();
    bad.mass_kg = -1.0;
    assert!(trim(&bad, 12.0).is_err());
}

#[test]
fn linearisation_matches_known_structure() {
    let af = FixedWingAirframe::mh900();
    let t = trim(&af, 12.0).expect("trim");
    let lm = linearise(&af, &t, 0.1).expect("lin");
    // ψ̇ = (g/V) φ in level flight (Fn = mg)
    let g_over_v = af.g / 12.0;
    assert!((lm.a_c[(LinIdx::PSI, LinIdx::PHI)] - g_over_v).abs() < 1e-3);
    // ḣ = V γ
    assert!((lm.a_c[(LinIdx::H, LinIdx::GAMMA)] - 12.0).abs() < 1e-4);
    // actuator lag
    assert!((lm.a_c[(LinIdx::THR, LinIdx::THR)] + 1.0 / af.tau_throttle_s).abs() < 1e-4);
    assert!((lm.b_c[(LinIdx::ELE, 1)] - 1.0 / af.tau_elevator_s).abs() < 1e-4);
    // the discrete model reproduces the nonlinear response to a small aileron pulse
    let mut s = t.state_at(0.0, 0.0, 0.0, 0.0);
    let cmd = Actuators {
        aileron: 0.005,
        ..t.actuators
    };
    for _ in 0..10 {
        s = rk4_step(&af, &s, &cmd, [0.0; 3], 0.01);
    }
    let mut x = DVector::<f64>::zeros(NX);
    let u = DVector::from_vec(vec![0.0, 0.0, 0.005]);
    x = &lm.a * x + &lm.b * u;
    let xn = linear_state(&s, &t, 0.0, 0.0);
    for i in 0..NX {
        assert!(
            (x[i] - xn[i]).abs() < 1e-4 + 0.02 * xn[i].abs(),
            "state {i}: {} vs {}",
            x[i],
            xn[i]
        );
    }
}

#[test]
fn gust_changes_airspeed_not_ground_velocity() {
    let af = FixedWingAirframe::mh900();
    let t = trim(&af, 12.0).expect("trim");
    let mut s = t.state_at(0.0, 0.0, 0.0, 0.0);
    // a 1 m/s head-wind increase (wind blowing towards south, the aircraft flies north)
    apply_gust(&mut s, [0.0, -1.0, 0.0]);
    assert!((s.aircraft.airspeed - 13.0).abs() < 0.01);
    // an updraft raises the angle of attack
    let mut s2 = t.state_at(0.0, 0.0, 0.0, 0.0);
    apply_gust(&mut s2, [0.0, 0.0, 1.0]);
    assert!(s2.aircraft.alpha > t.alpha + 0.05);
}

#[test]
fn wrap_is_in_range() {
    for k in -20..20 {
        let a = wrap_pi(k as f64 * 0.7);
        assert!(a > -std::f64::consts::PI - 1e-12 && a <= std::f64::consts::PI + 1e-12);
    }
}
