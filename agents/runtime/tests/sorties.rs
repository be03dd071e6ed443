//! Each kind's sortie on the Barolo map, run at full speed: the closed loops complete their
//! tasks and the reports come in the promised order.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;

use vigna_agents::plant::PlantState;
use vigna_agents::sortie::{self, SortiePlan, SortieReport};
use vigna_agents::truth::GroundTruth;
use vigna_agents::vehicles::SimulatedVehicles;
use vigna_domain::task::Waypoint;
use vigna_domain::task::{Direction, Requirement, WorkKind};
use vigna_domain::terrain::Terrain;
use vigna_domain::{Enu, Scenario, Task, TaskId, TaskKind, VehicleKind, VineyardMap};

fn barolo_map() -> (Scenario, VineyardMap) {
    let s = Scenario::barolo();
    let sim = vigna_mapping::SimConfig {
        density_per_m2: 60.0,
        seed: 1,
        ..Default::default()
    };
    let cloud = vigna_mapping::simulate_cloud(&s, &[], &sim).unwrap();
    let cfg = vigna_mapping::MapConfig {
        origin: s.spec.origin,
        ..Default::default()
    };
    let (mut map, _) = vigna_mapping::build_map(&cloud, Some(&s.boundary), &cfg).unwrap();
    map.version = 2;
    (s, map)
}

fn truth(s: &Scenario) -> Option<Arc<GroundTruth>> {
    Some(Arc::new(GroundTruth::of(s).unwrap()))
}

fn pass(i: u32, direction: Direction) -> Task {
    Task {
        id: TaskId::new(format!("pass-{i:02}")).unwrap(),
        kind: TaskKind::Pass {
            inter_row: i,
            direction,
            work: WorkKind::Scouting,
            segment: None,
        },
        requirement: Requirement::Either,
    }
}

/// Runs a sortie to its end and returns every report.
fn run(plan: SortiePlan) -> Vec<SortieReport> {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let s = sortie::start(plan, tx).unwrap();
    s.allow_until(f64::INFINITY);
    let mut out = Vec::new();
    while let Some(r) = rx.blocking_recv() {
        let end = matches!(r, SortieReport::Ended { .. });
        out.push(r);
        if end {
            break;
        }
    }
    out
}

fn ended(reports: &[SortieReport]) -> &std::collections::BTreeMap<String, f64> {
    match reports.last() {
        Some(SortieReport::Ended { figures, .. }) => figures,
        other => panic!("no end report: {other:?}"),
    }
}

fn done(reports: &[SortieReport]) -> Vec<String> {
    reports
        .iter()
        .filter_map(|r| match r {
            SortieReport::Done { task, .. } => Some(task.to_string()),
            _ => None,
        })
        .collect()
}

fn failed(reports: &[SortieReport]) -> Vec<String> {
    reports
        .iter()
        .filter_map(|r| match r {
            SortieReport::Failed { task, reason } => Some(format!("{task}: {reason}")),
            _ => None,
        })
        .collect()
}

/// A UGV standing in the headland 2.5 m before inter-row 0, facing along it.
fn before_inter_row_0(map: &VineyardMap) -> PlantState {
    let line = map.inter_row_line(0, Direction::Forward).unwrap();
    let (a, b) = (line[0], line[1]);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l = dx.hypot(dy);
    let ground = map.terrain.height(a[0], a[1]).unwrap() - map.origin.alt_m;
    PlantState {
        position: Enu::new(a[0] - 2.5 * dx / l, a[1] - 2.5 * dy / l, ground),
        yaw_rad: dy.atan2(dx),
        speed_mps: 0.0,
        battery: 1.0,
    }
}

#[test]
fn a_ugv_drives_two_passes_with_a_turn_between() {
    let (s, map) = barolo_map();
    let start = before_inter_row_0(&map);
    let reports = run(SortiePlan {
        kind: VehicleKind::Ugv4ws,
        tasks: vec![pass(0, Direction::Forward), pass(1, Direction::Reverse)],
        map: Arc::new(map),
        start,
        seed: 3,
        mean_wind_enu_mps: [0.0; 3],
        plot: None,
        fail_in_inter_rows: vec![],
        vehicles: Arc::new(SimulatedVehicles::new(truth(&s))),
        truth: truth(&s),
    });
    let f = ended(&reports);
    assert_eq!(failed(&reports), Vec::<String>::new(), "{f:?}");
    assert_eq!(done(&reports), ["pass-00", "pass-01"]);
    assert_eq!(f["passes_done"], 2.0);
    // measured against the scenario's true rows: none touched
    assert_eq!(f["truth_available"], 1.0, "{f:?}");
    assert_eq!(f["collisions_truth"], 0.0, "{f:?}");
    assert_eq!(f["collisions_map"], 0.0, "{f:?}");
    assert!(f["cte_max_m"] < 0.3, "{f:?}");
}

#[test]
fn a_ugv_works_only_what_is_left_of_a_pass_and_stops_at_an_injected_fault() {
    let (s, map) = barolo_map();
    let start = before_inter_row_0(&map);
    let length =
        vigna_domain::polygon::polyline_length(&map.inter_row_line(0, Direction::Forward).unwrap());
    // the first half of inter-row 0 was worked by a vehicle since lost
    let mut rest = pass(0, Direction::Forward);
    if let TaskKind::Pass { segment, .. } = &mut rest.kind {
        *segment = Some([length / 2.0, length]);
    }
    let reports = run(SortiePlan {
        kind: VehicleKind::Ugv4ws,
        tasks: vec![
            rest,
            pass(1, Direction::Reverse),
            pass(2, Direction::Forward),
        ],
        map: Arc::new(map),
        start,
        seed: 3,
        mean_wind_enu_mps: [0.0; 3],
        plot: None,
        fail_in_inter_rows: vec![1],
        vehicles: Arc::new(SimulatedVehicles::new(truth(&s))),
        truth: truth(&s),
    });
    let f = ended(&reports);
    assert_eq!(done(&reports), ["pass-00"]);
    // the half already worked is driven through with no progress; the rest counts
    let progress: Vec<f32> = reports
        .iter()
        .filter_map(|r| match r {
            SortieReport::Progress { task, progress } if task.as_str() == "pass-00" => {
                Some(*progress)
            }
            _ => None,
        })
        .collect();
    let zero = progress.iter().take_while(|&&p| p == 0.0).count();
    assert!(zero > progress.len() / 3, "{zero} of {}", progress.len());
    assert!(progress.iter().any(|&p| p > 0.9), "{progress:?}");
    assert!((f["work_m"] - length / 2.0).abs() < 0.5, "{f:?}");
    // the implement fault in inter-row 1 fails that pass; the next one was never begun
    let failed = failed(&reports);
    assert_eq!(failed.len(), 2, "{failed:?}");
    assert!(
        failed[0].starts_with("pass-01: injected fault"),
        "{failed:?}"
    );
    assert!(failed[1].starts_with("pass-02: not begun"), "{failed:?}");
    assert_eq!(f["collisions_truth"], 0.0, "{f:?}");
}

#[test]
fn a_ugv_leaves_its_parking_spot_for_its_first_pass() {
    let (s, map) = barolo_map();
    let home = s.spec.home;
    let ground = map.terrain.height(home[0], home[1]).unwrap() - map.origin.alt_m;
    let reports = run(SortiePlan {
        kind: VehicleKind::Ugv4ws,
        tasks: vec![pass(0, Direction::Forward)],
        map: Arc::new(map),
        start: PlantState {
            position: Enu::new(home[0] + 3.0, home[1], ground),
            yaw_rad: 0.0,
            speed_mps: 0.0,
            battery: 1.0,
        },
        seed: 6,
        mean_wind_enu_mps: [0.0; 3],
        plot: None,
        fail_in_inter_rows: vec![],
        vehicles: Arc::new(SimulatedVehicles::new(truth(&s))),
        truth: truth(&s),
    });
    let f = ended(&reports);
    assert_eq!(failed(&reports), Vec::<String>::new(), "{f:?}");
    assert_eq!(done(&reports), ["pass-00"]);
    assert_eq!(f["collisions_truth"], 0.0, "{f:?}");
}

#[test]
fn a_quadrotor_flies_two_passes_and_lands() {
    let plots = tempfile::tempdir().unwrap();
    let (s, map) = barolo_map();
    let home = s.spec.home;
    let ground = map.terrain.height(home[0], home[1]).unwrap() - map.origin.alt_m;
    let reports = run(SortiePlan {
        kind: VehicleKind::Quadrotor,
        tasks: vec![pass(4, Direction::Forward), pass(5, Direction::Reverse)],
        map: Arc::new(map),
        start: PlantState {
            position: Enu::new(home[0], home[1], ground),
            yaw_rad: 0.0,
            speed_mps: 0.0,
            battery: 1.0,
        },
        seed: 4,
        mean_wind_enu_mps: [0.0; 3],
        plot: Some(plots.path().join("quad.svg")),
        fail_in_inter_rows: vec![],
        vehicles: Arc::new(SimulatedVehicles::new(truth(&s))),
        truth: truth(&s),
    });
    let f = ended(&reports);
    assert_eq!(failed(&reports), Vec::<String>::new(), "{f:?}");
    assert_eq!(done(&reports), ["pass-04", "pass-05"]);
    assert_eq!(f["landed"], 1.0, "{f:?}");
    assert_eq!(f["truth_available"], 1.0, "{f:?}");
    // in the case study's turbulence, against the true canopy and the true ground
    assert!(f["wind_max_mps"] > 1.0, "{f:?}");
    assert!(f["row_clearance_min_m"] > 0.3, "{f:?}");
    assert!(f["agl_err_max_m"] < 0.5, "{f:?}");
    assert!(f["thrust_shortfall_max_n"].is_finite(), "{f:?}");
    let svg = std::fs::read_to_string(plots.path().join("quad.svg")).unwrap();
    assert!(svg.contains("thrust") && svg.contains("canopy"));
}

#[test]
fn the_fixed_wing_flies_the_barolo_survey_and_captures() {
    let plots = tempfile::tempdir().unwrap();
    let (s, map) = barolo_map();
    let terrain = |e: f64, n: f64| s.terrain.height(e, n);
    let mut req = vigna_survey::SurveyRequest::new(&s.boundary, &terrain);
    req.start_near = Some(s.spec.home);
    req.grid_angle_deg = vigna_survey::contour_bearing_deg(&s.boundary, &terrain);
    let plan = vigna_survey::plan_survey(&req).unwrap();
    let g = vigna_fixedwing::GuidanceConfig::default();
    let waypoints = vigna_survey::with_dubins_turns(
        &plan.waypoints,
        g.survey_turn_radius_m(),
        g.survey_turn_step_rad(),
    )
    .iter()
    .map(|w| Waypoint {
        east: w[0],
        north: w[1],
        up: w[2],
    })
    .collect();
    let task = Task {
        id: TaskId::new("survey-1").unwrap(),
        kind: TaskKind::Survey {
            waypoints,
            speed_mps: plan.cruise_speed_mps,
            trigger_hz: 1.0,
        },
        requirement: Requirement::UavOnly,
    };
    let reports = run(SortiePlan {
        kind: VehicleKind::FixedWing,
        tasks: vec![task],
        map: Arc::new(map),
        start: PlantState {
            position: Enu::new(s.spec.home[0], s.spec.home[1], 0.0),
            yaw_rad: 0.0,
            speed_mps: 0.0,
            battery: 1.0,
        },
        seed: 5,
        mean_wind_enu_mps: [0.0; 3],
        plot: Some(plots.path().join("survey.svg")),
        fail_in_inter_rows: vec![],
        vehicles: Arc::new(SimulatedVehicles::new(None)),
        truth: None,
    });
    let f = ended(&reports);
    assert_eq!(failed(&reports), Vec::<String>::new(), "{f:?}");
    assert_eq!(done(&reports), ["survey-1"]);
    let captures = reports
        .iter()
        .filter(|r| matches!(r, SortieReport::Capture(_)))
        .count();
    assert!(captures > 10 && captures as f64 == f["captures"], "{f:?}");
    // Barolo's 13 % slopes: the paper's ±10 % holds for altitude and heading here, airspeed
    // peaks a little above it in the climbing cross-overs (issue 3's note has the figures)
    assert!(f["max_dev_altitude_pct"] <= 10.0, "{f:?}");
    assert!(f["max_dev_heading_pct"] <= 10.0, "{f:?}");
    assert!(f["max_dev_pct"] <= 15.0, "{f:?}");
    let svg = std::fs::read_to_string(plots.path().join("survey.svg")).unwrap();
    assert!(svg.contains("flown") && svg.contains("aileron"));
}

/// Whatever the directions, the quadrotor's path from home through its passes never crosses a
/// row's canopy at cruise height: legs run in the headlands or along inter-rows.
#[test]
fn quadrotor_paths_stay_clear_of_the_canopy() {
    let (s, map) = barolo_map();
    let home = s.spec.home;
    let (f, r) = (Direction::Forward, Direction::Reverse);
    let alternating = |dirs: [Direction; 2]| -> Vec<(u32, Direction)> {
        [14u32, 11, 10, 9, 8, 7]
            .iter()
            .enumerate()
            .map(|(k, &i)| (i, dirs[k % 2]))
            .collect()
    };
    // the snake an allocation makes, and passes taken over from a failed vehicle: not
    // adjacent, and two in a row in the same direction
    for passes in [
        alternating([f, r]),
        alternating([r, f]),
        vec![(1, f), (4, f)],
        vec![(1, r), (4, r)],
        vec![(4, f), (1, f), (6, r)],
        vec![(6, r), (6, f)],
    ] {
        let dirs = passes.clone();
        let path = vigna_agents::kinds::quadrotor::quad_path(&map, &passes, home).unwrap();
        let fp = vigna_agents::field::row_footprints(&map);
        let mut worst = (f64::INFINITY, [0.0, 0.0]);
        let pts: Vec<[f64; 2]> = std::iter::once(home)
            .chain(path.points.iter().copied())
            .collect();
        for w in pts.windows(2) {
            for k in 0..=100 {
                let t = k as f64 / 100.0;
                let p = [
                    w[0][0] + t * (w[1][0] - w[0][0]),
                    w[0][1] + t * (w[1][1] - w[0][1]),
                ];
                for f in &fp {
                    let d = vigna_quadrotor::sim::point_polygon_distance(p, f);
                    if d < worst.0 {
                        worst = (d, p);
                    }
                }
            }
        }
        assert!(
            worst.0 > 0.5,
            "{dirs:?}: {:.2} m from a row at {:?}",
            worst.0,
            worst.1
        );
    }
}

/// The truth with one row 0.5 m off where the map has it, towards inter-row 3.
fn truth_with_row_3_shifted(s: &Scenario) -> Arc<GroundTruth> {
    let mut t = GroundTruth::of(s).unwrap();
    let mid = |k: usize| {
        let c = &t.rows[k].centerline;
        c[c.len() / 2]
    };
    let [a, b] = t.rows[3].ends();
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let (m3, m4) = (mid(3), mid(4));
    let left = (m4[0] - m3[0]) * -dy + (m4[1] - m3[1]) * dx > 0.0;
    t.shift_row(3, if left { 0.5 } else { -0.5 });
    Arc::new(t)
}

/// A map wrong on purpose: row 3 stands 0.5 m into inter-row 3 in the truth only. The UGV,
/// planning on the map, drives the inter-row as ever and touches the true row; the quadrotor
/// loses clearance to the true canopy; neither sees it in the map's figures.
#[test]
fn a_row_the_map_has_wrong_shows_in_the_truth_s_figures() {
    let (s, map) = barolo_map();
    let line = map.inter_row_line(3, Direction::Forward).unwrap();
    let (a, b) = (line[0], line[1]);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l = dx.hypot(dy);
    let ground = map.terrain.height(a[0], a[1]).unwrap() - map.origin.alt_m;
    let map = Arc::new(map);
    let ugv = |truth: Option<Arc<GroundTruth>>| {
        run(SortiePlan {
            kind: VehicleKind::Ugv4ws,
            tasks: vec![pass(3, Direction::Forward)],
            map: map.clone(),
            start: PlantState {
                position: Enu::new(a[0] - 2.5 * dx / l, a[1] - 2.5 * dy / l, ground),
                yaw_rad: dy.atan2(dx),
                speed_mps: 0.0,
                battery: 1.0,
            },
            seed: 8,
            mean_wind_enu_mps: [0.0; 3],
            plot: None,
            fail_in_inter_rows: vec![],
            vehicles: Arc::new(SimulatedVehicles::new(truth.clone())),
            truth,
        })
    };
    let shifted = truth_with_row_3_shifted(&s);
    let wrong = ugv(Some(shifted.clone()));
    let f = ended(&wrong);
    eprintln!("ugv, row 3 shifted: {f:?}");
    assert_eq!(f["truth_available"], 1.0);
    assert_eq!(f["collisions_map"], 0.0, "{f:?}");
    assert!(f["collisions_truth"] >= 1.0, "{f:?}");
    let right = ugv(truth(&s));
    let f = ended(&right);
    eprintln!("ugv, true rows: {f:?}");
    assert_eq!(f["collisions_truth"], 0.0, "{f:?}");
    // without a ground truth the map stands in, and the figures say so
    let none = ugv(None);
    let f = ended(&none);
    assert_eq!(f["truth_available"], 0.0);
    assert_eq!(f["collisions_truth"], f["collisions_map"]);

    let home = s.spec.home;
    let ground = map.terrain.height(home[0], home[1]).unwrap() - map.origin.alt_m;
    let quad = |truth: Option<Arc<GroundTruth>>| {
        run(SortiePlan {
            kind: VehicleKind::Quadrotor,
            tasks: vec![pass(3, Direction::Forward)],
            map: map.clone(),
            start: PlantState {
                position: Enu::new(home[0], home[1], ground),
                yaw_rad: 0.0,
                speed_mps: 0.0,
                battery: 1.0,
            },
            seed: 9,
            mean_wind_enu_mps: [0.0; 3],
            plot: None,
            fail_in_inter_rows: vec![],
            vehicles: Arc::new(SimulatedVehicles::new(truth.clone())),
            truth,
        })
    };
    let right = quad(truth(&s));
    let f_right = ended(&right).clone();
    let wrong = quad(Some(shifted));
    let f = ended(&wrong);
    eprintln!("quad, true rows: {f_right:?}\nquad, row 3 shifted: {f:?}");
    assert_eq!(f["landed"], 1.0, "{f:?}");
    // the same flight (same seed, same plan): the map's clearance is what it was, the true
    // canopy is 0.5 m closer
    assert!(
        (f["row_clearance_map_min_m"] - f_right["row_clearance_map_min_m"]).abs() < 1e-9,
        "{f:?}"
    );
    assert!(
        f["row_clearance_min_m"] < f_right["row_clearance_min_m"] - 0.3,
        "{f:?}"
    );
}
