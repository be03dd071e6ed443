use super::*;
use proptest::prelude::*;

fn ac(e: f64, n: f64, up: f64, heading: f64) -> AircraftState {
    AircraftState {
        east: e,
        north: n,
        up,
        airspeed: 12.0,
        heading,
        ..Default::default()
    }
}

/// the paper's literal guidance (no wind correction): these tests hold the aircraft still
fn literal() -> GuidanceConfig {
    GuidanceConfig {
        wind_correction: false,
        ..GuidanceConfig::default()
    }
}

#[test]
fn crosswind_is_estimated_and_crabbed_into() {
    // flying north over the ground at 12 m/s air speed in a 4 m/s wind towards east: the
    // aircraft holds heading ψ with V sin ψ + 4 = 0, so the ground track is north
    let wps = [
        Waypoint {
            east: 0.0,
            north: 0.0,
            up: 100.0,
        },
        Waypoint {
            east: 0.0,
            north: 2000.0,
            up: 100.0,
        },
    ];
    let mut g = Guidance::new(&wps, &GuidanceConfig::default()).expect("g");
    let psi = -(4.0f64 / 12.0).asin();
    let ground_speed = 12.0 * psi.cos();
    let mut r = None;
    for k in 0..300 {
        let t = k as f64 * 0.1;
        r = Some(g.update(t, &ac(0.0, ground_speed * t, 100.0, psi)));
    }
    let (we, wn) = g.wind_estimate().expect("estimate");
    assert!((we - 4.0).abs() < 1e-6 && wn.abs() < 1e-6, "{we} {wn}");
    let r = r.expect("ref");
    assert!(
        (r.heading_target - psi).abs() < 1e-6,
        "{} vs {psi}",
        r.heading_target
    );
    assert_eq!(
        r.phase,
        GuidancePhase::Straight,
        "the turn ended on the crabbed heading"
    );
}

proptest! {
    #[test]
    fn cte_equals_eq1_where_m_is_finite(
        pe in -500.0..500.0f64, pn in -500.0..500.0f64,
        ae in -500.0..500.0f64, an in -500.0..500.0f64,
        be in -500.0..500.0f64, bn in -500.0..500.0f64,
    ) {
        prop_assume!((bn - an).abs() > 1.0);
        let m = (be - ae) / (bn - an); // eq. 2
        let eq1 = (pe - m * pn - (ae - m * an)).abs() / (m * m + 1.0).sqrt();
        let ours = cross_track_error((pe, pn), (ae, an), (be, bn));
        prop_assert!((eq1 - ours).abs() < 1e-6 * (1.0 + eq1.abs()));
    }
}

#[test]
fn eq3_is_the_remaining_fraction_on_the_line() {
    // on the line (cte = 0) P_ref is the aircraft itself
    let r = cte_bound_eq3((0.0, 25.0), (0.0, 0.0), (0.0, 100.0), 0.0, 0.0);
    assert!((r - 0.75).abs() < 1e-12);
}

#[test]
fn altitude_ramps_linearly_between_waypoints() {
    let wps = [
        Waypoint {
            east: 0.0,
            north: 0.0,
            up: 100.0,
        },
        Waypoint {
            east: 0.0,
            north: 200.0,
            up: 120.0,
        },
        Waypoint {
            east: 100.0,
            north: 200.0,
            up: 120.0,
        },
    ];
    let mut g = Guidance::new(&wps, &literal()).expect("g");
    // start on WP0: enters the turn phase of leg 0 at once
    let r = g.update(0.0, &ac(0.0, 0.0, 100.0, 0.0));
    assert_eq!(r.leg, Some(0));
    assert!((r.altitude - 100.0).abs() < 1e-9);
    let r = g.update(0.1, &ac(0.0, 50.0, 105.0, 0.0));
    assert_eq!(r.phase, GuidancePhase::Straight);
    assert!((r.altitude - 105.0).abs() < 1e-9, "{}", r.altitude);
    let r = g.update(0.2, &ac(3.0, 100.0, 110.0, 0.0));
    // d is the distance flown along the leg: 3 m off it, the reference does not run ahead
    assert!(
        (r.altitude - (100.0 + 0.1 * 100.0)).abs() < 1e-9,
        "{}",
        r.altitude
    );
}

#[test]
fn straight_flight_corrects_only_beyond_the_bound() {
    let wps = [
        Waypoint {
            east: 0.0,
            north: 0.0,
            up: 100.0,
        },
        Waypoint {
            east: 0.0,
            north: 1000.0,
            up: 100.0,
        },
    ];
    let mut g = Guidance::new(&wps, &literal()).expect("g");
    g.update(0.0, &ac(0.0, 0.0, 100.0, 0.0));
    // small offset: heading reference is the segment's (north)
    let mut t = 0.1;
    let mut r = g.update(t, &ac(0.5, 100.0, 100.0, 0.0));
    assert_eq!(r.phase, GuidancePhase::Straight);
    assert!(r.heading_target.abs() < 1e-12);
    // large offset to the east: the target heading points back at WP1 (west of north)
    for _ in 0..100 {
        t += 0.1;
        r = g.update(t, &ac(30.0, 100.0, 100.0, 0.0));
    }
    assert!(r.cte_m > r.cte_bound_m);
    let expect = bearing((30.0, 100.0), (0.0, 1000.0));
    assert!((r.heading_target - expect).abs() < 1e-12);
    assert!((r.heading - expect).abs() < 1e-9, "rate limiter converged");
}

#[test]
fn turn_is_rate_limited_and_ends_within_5_degrees() {
    let wps = [
        Waypoint {
            east: 0.0,
            north: 0.0,
            up: 100.0,
        },
        Waypoint {
            east: 0.0,
            north: 300.0,
            up: 100.0,
        },
        Waypoint {
            east: 300.0,
            north: 300.0,
            up: 100.0,
        },
    ];
    let cfg = literal();
    let mut g = Guidance::new(&wps, &cfg).expect("g");
    // a 90° turn: R_acc = the planned turn radius
    assert!((g.acceptance_radii()[1] - cfg.survey_turn_radius_m()).abs() < 1e-9);
    g.update(0.0, &ac(0.0, 0.0, 100.0, 0.0));
    let r = g.update(
        0.1,
        &ac(0.0, 300.0 - cfg.survey_turn_radius_m() + 1.0, 100.0, 0.0),
    );
    assert_eq!(r.phase, GuidancePhase::Turn);
    assert_eq!(r.leg, Some(1));
    // the turn rate ramps up at the roll-rate limit: one step of acceleration
    let a = cfg.max_turn_accel();
    assert!((r.heading_rate - a * 0.1).abs() < 1e-12);
    assert!((r.heading - a * 0.1 * 0.1).abs() < 1e-12);
    // aircraft heading 4° off the new segment (east): straight flight
    let r = g.update(0.2, &ac(30.0, 300.0, 100.0, 86f64.to_radians()));
    assert_eq!(r.phase, GuidancePhase::Straight);
    let r = g.update(0.3, &ac(295.0, 300.0, 100.0, 90f64.to_radians()));
    assert!(r.done);
}

#[test]
fn reference_heading_ramps_holds_and_stops_without_overshoot() {
    let wps = [
        Waypoint {
            east: 0.0,
            north: 0.0,
            up: 100.0,
        },
        Waypoint {
            east: 0.0,
            north: 300.0,
            up: 100.0,
        },
        Waypoint {
            east: -300.0,
            north: 300.0,
            up: 100.0,
        },
    ];
    let cfg = literal();
    let mut g = Guidance::new(&wps, &cfg).expect("g");
    g.update(0.0, &ac(0.0, 0.0, 100.0, 0.0));
    // inside the circle of WP1 with the aircraft heading north: a left turn to west
    let p = ac(0.0, 300.0 - cfg.turn_radius_m() + 1.0, 100.0, 0.0);
    let mut prev: f64 = 0.0;
    let mut max_rate: f64 = 0.0;
    let mut t = 0.0;
    for _ in 0..200 {
        t += 0.1;
        let r = g.update(t, &p);
        let step = wrap_pi(r.heading - prev);
        assert!(step <= 1e-12, "turns left only");
        assert!(step.abs() <= cfg.max_turn_rate() * 0.1 + 1e-12);
        max_rate = max_rate.max(r.heading_rate.abs());
        assert!(
            r.heading >= -std::f64::consts::FRAC_PI_2 - 1e-12,
            "no overshoot"
        );
        prev = r.heading;
    }
    assert!((max_rate - cfg.max_turn_rate()).abs() < 1e-9, "holds ψ̇_max");
    assert!(
        (prev + std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "stops on the target"
    );
}

#[test]
fn bad_waypoints_are_errors() {
    let cfg = GuidanceConfig::default();
    let w = Waypoint {
        east: 0.0,
        north: 0.0,
        up: 0.0,
    };
    assert!(matches!(
        Guidance::new(&[w], &cfg),
        Err(GuidanceError::TooFewWaypoints(1))
    ));
    assert!(matches!(
        Guidance::new(&[w, w], &cfg),
        Err(GuidanceError::DuplicateWaypoint(1))
    ));
    let bad = Waypoint {
        east: f64::NAN,
        ..w
    };
    assert!(Guidance::new(&[w, bad], &cfg).is_err());
    let bad_cfg = GuidanceConfig {
        max_bank_rad: -1.0,
        ..GuidanceConfig::default()
    };
    let w2 = Waypoint { east: 10.0, ..w };
    assert!(Guidance::new(&[w, w2], &bad_cfg).is_err());
}
