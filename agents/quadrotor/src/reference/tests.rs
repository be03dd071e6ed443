use super::*;

fn slope(x: f64, y: f64) -> f64 {
    0.1 * x + 0.05 * y
}

fn path() -> InterRowPath {
    InterRowPath {
        points: vec![
            [0.0, 1.0],
            [20.0, 1.0],
            [23.0, 1.0],
            [23.0, 4.0],
            [20.0, 4.0],
            [0.0, 4.0],
        ],
        passes: vec![PassSpan { start: 0, end: 1 }, PassSpan { start: 4, end: 5 }],
        bounds: MapBounds {
            min: [-10.0, -10.0],
            max: [40.0, 20.0],
        },
    }
}

#[test]
fn phases_heights_and_speed_limits() {
    let cfg = ReferenceConfig::default();
    let r = TrajectoryReference::build(&path(), [-3.0, 1.0], &cfg, &slope).expect("reference");
    let dur = r.duration();
    assert!(dur > 30.0 && dur < 120.0, "duration {dur}");
    let mut seen = Vec::new();
    let mut vmax: f64 = 0.0;
    let mut amax_cruise: f64 = 0.0;
    let mut t = 0.0;
    while t <= dur {
        let p = r.at(t);
        if seen.last() != Some(&p.phase) {
            seen.push(p.phase);
        }
        let g = slope(p.p[0], p.p[1]);
        let agl = p.p[2] - g;
        match p.phase {
            FlightPhase::Cruise => {
                assert!((agl - 1.5).abs() < 1e-6, "agl {agl} at {t}");
                vmax = vmax.max((p.v[0].hypot(p.v[1])).hypot(p.v[2]));
                amax_cruise = amax_cruise.max(p.a[0].hypot(p.a[1]));
            }
            FlightPhase::Overflight => assert!((agl - 3.0).abs() < 1e-6),
            _ => assert!(agl > -1e-9 && agl < 3.0 + 1e-9),
        }
        t += 0.01;
    }
    assert_eq!(
        seen,
        vec![
            FlightPhase::TakeOff,
            FlightPhase::Cruise,
            FlightPhase::Climb,
            FlightPhase::Overflight,
            FlightPhase::Landing
        ]
    );
    assert!((vmax - 3.0).abs() < 0.02, "cruise speed {vmax}");
    // fillet radius 1 m, lateral 2 m/s² + longitudinal 1.5 m/s²; allow finite-difference slack
    assert!(amax_cruise < 3.0, "acc {amax_cruise}");
    // ends at rest on the ground at home
    let end = r.at(dur + 5.0);
    assert!((end.p[0] + 3.0).abs() < 1e-9 && (end.p[2] - slope(-3.0, 1.0)).abs() < 1e-9);
    assert_eq!(end.phase, FlightPhase::Landed);
    // pass windows are ordered and inside the cruise
    let w = r.pass_windows();
    assert_eq!(w.len(), 2);
    assert!(w[0].0 < w[0].1 && w[0].1 < w[1].0 && w[1].0 < w[1].1);
    // pass 0 covers ~20 m at up to 3 m/s
    assert!(w[0].1 - w[0].0 > 20.0 / 3.0 - 0.5);
}

#[test]
fn jagged_nearly_straight_path_keeps_cruise_speed_and_stays_close() {
    // a planner-like polyline: 0.5 m steps with a ±5 mm zig-zag (±1.1° kinks)
    let pts: Vec<[f64; 2]> = (0..60)
        .map(|i| [i as f64 * 0.5, if i % 2 == 0 { 0.005 } else { -0.005 }])
        .collect();
    let p = InterRowPath {
        points: pts.clone(),
        passes: vec![PassSpan { start: 0, end: 59 }],
        bounds: MapBounds {
            min: [-10.0, -10.0],
            max: [40.0, 10.0],
        },
    };
    let r = TrajectoryReference::build(&p, [0.0, 0.005], &ReferenceConfig::default(), &slope)
        .expect("reference");
    let (a, b) = r.pass_windows()[0];
    let mut vmin_mid = f64::INFINITY;
    let mut t = a;
    while t < b {
        let q = r.at(t);
        if q.p[0] > 6.0 && q.p[0] < 23.0 {
            vmin_mid = vmin_mid.min(q.v[0].hypot(q.v[1]));
            assert!(q.p[1].abs() <= 0.005 + 1e-9);
        }
        t += 0.01;
    }
    assert!(vmin_mid > 2.8, "speed dropped to {vmin_mid}");
}

#[test]
fn sharp_corner_cut_is_bounded() {
    let p = InterRowPath {
        points: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
        passes: vec![],
        bounds: MapBounds {
            min: [-10.0, -10.0],
            max: [40.0, 20.0],
        },
    };
    let cfg = ReferenceConfig::default();
    let r = TrajectoryReference::build(&p, [0.0, 0.0], &cfg, &slope).expect("reference");
    let mut dmin = f64::INFINITY;
    let mut t = 0.0;
    while t < r.duration() {
        let q = r.at(t);
        if q.phase == FlightPhase::Cruise {
            dmin = dmin.min((q.p[0] - 10.0).hypot(q.p[1]));
        }
        t += 0.005;
    }
    assert!(
        dmin <= cfg.corner_cut_max_m + 0.01 && dmin > 0.5 * cfg.corner_cut_max_m,
        "cut {dmin}"
    );
}

#[test]
fn leaving_the_map_is_an_error() {
    let mut p = path();
    p.bounds.max = [21.0, 20.0];
    let r = TrajectoryReference::build(&p, [-3.0, 1.0], &ReferenceConfig::default(), &slope);
    assert!(
        matches!(r, Err(QuadError::ReferenceOutOfMap { .. })),
        "{r:?}"
    );
}

#[test]
fn bad_inputs_are_errors() {
    let cfg = ReferenceConfig::default();
    let mut p = path();
    p.passes = vec![PassSpan { start: 3, end: 9 }];
    assert!(matches!(
        TrajectoryReference::build(&p, [0.0, 1.0], &cfg, &slope),
        Err(QuadError::BadPath(_))
    ));
    let nan_terrain = |_x: f64, _y: f64| f64::NAN;
    assert!(matches!(
        TrajectoryReference::build(&path(), [0.0, 1.0], &cfg, &nan_terrain),
        Err(QuadError::BadTerrain { .. })
    ));
    let mut p = path();
    p.points.clear();
    assert!(TrajectoryReference::build(&p, [0.0, 1.0], &cfg, &slope).is_err());
}

proptest::proptest! {
    #[test]
    fn reference_is_continuous_and_bounded(
        pts in proptest::collection::vec((0.0f64..30.0, 0.0f64..30.0), 2..8),
        seed_home in (0.0f64..30.0, 0.0f64..30.0),
    ) {
        let path = InterRowPath {
            points: pts.iter().map(|&(x, y)| [x, y]).collect(),
            passes: vec![],
            bounds: MapBounds { min: [-1.0, -1.0], max: [31.0, 31.0] },
        };
        let cfg = ReferenceConfig { sample_spacing_m: 0.1, ..Default::default() };
        let r = TrajectoryReference::build(&path, [seed_home.0, seed_home.1], &cfg, &slope)
            .expect("reference");
        let mut prev = r.at(0.0);
        let mut t = 0.0;
        while t < r.duration() {
            t += 0.02;
            let p = r.at(t);
            let jump = ((p.p[0] - prev.p[0]).powi(2) + (p.p[1] - prev.p[1]).powi(2)
                + (p.p[2] - prev.p[2]).powi(2)).sqrt();
            // never faster than the cruise speed (plus interpolation slack)
            proptest::prop_assert!(jump <= 3.0 * 0.02 + 1e-6, "jump {} at {}", jump, t);
            let sp = (p.v[0].powi(2) + p.v[1].powi(2) + p.v[2].powi(2)).sqrt();
            proptest::prop_assert!(sp <= 3.0 + 1e-6);
            prev = p;
        }
    }
}
