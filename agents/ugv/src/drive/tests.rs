use super::*;
use crate::plant::{Measurement, UgvPlant, UgvSim};
use crate::world::{PlanningWorld, Pose2};

/// A synthetic block: 6 rows 30 m long along x at y = 2.5 i, canopy 0.6 m wide, 6 m
/// headlands with one turning area each, fenced.
fn block() -> (PlanningWorld, Vec<[f64; 2]>) {
    block_with_headland(6.0)
}

fn block_with_headland(h: f64) -> (PlanningWorld, Vec<[f64; 2]>) {
    let world = crate::world::block_world(6, 30.0, 2.5, 0.6, h).expect("block world");
    let centres = (0..5).map(|j| [0.0, 1.25 + 2.5 * j as f64]).collect();
    (world, centres)
}

fn pass(j: usize, reversed: bool) -> Pass {
    let y = 1.25 + 2.5 * j as f64;
    Pass {
        centerline: vec![[0.0, y], [30.0, y]],
        reversed,
    }
}

#[test]
fn drives_skipping_rows_without_collision() {
    let (world, _) = block();
    // skip a row at every turn: 0 → 2 → 4 → 1 → 3, alternating direction
    let order = [0usize, 2, 4, 1, 3];
    let passes: Vec<Pass> = order
        .iter()
        .enumerate()
        .map(|(k, &j)| pass(j, k % 2 == 1))
        .collect();
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
    let log = drive_passes(&world, &passes, start, &cfg, 42).expect("drive");
    eprintln!(
        "passes {} dist {:.1} cte max {:.4} rms {:.4} coll {} exits {} slip {:.2e} (end of step {:.2e}) viol {} limited {}/{}/{} t {:.1}",
        log.passes_done,
        log.distance_m,
        log.cte_max_m,
        log.cte_rms_m,
        log.collisions_truth,
        log.turning_area_exits,
        log.wheel_qp_residual_max,
        log.slip_end_of_step_max,
        log.limit_violations,
        log.steer_angle_limited_steps,
        log.steer_rate_limited_steps,
        log.wheel_speed_limited_steps,
        log.sim_time_s
    );
    for t in &log.turns {
        eprintln!(
            "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
            t.to_pass,
            t.rrt_length_m,
            t.cusps,
            t.rrt_iterations,
            t.dwa_reference,
            t.reference_length_m
        );
    }
    assert_eq!(log.failure, None);
    assert_eq!(log.passes_done, 5, "turns {:?}", log.turns);
    assert_eq!(log.collisions_truth, 0);
    assert_eq!(log.turning_area_exits, 0);
    assert_eq!(log.limit_violations, 0);
    assert!(
        log.wheel_qp_residual_max <= cfg.epsilon + 1e-6,
        "slip {}",
        log.wheel_qp_residual_max
    );
    assert!(log.cte_max_m <= 0.15, "cte max {}", log.cte_max_m);
    assert!(log.cte_rms_m <= 0.05, "cte rms {}", log.cte_rms_m);
    assert!(log.distance_m > 5.0 * 30.0);
    assert_eq!(log.turns.len(), 4);
    // what the demand asked beyond the vehicle: the turns are planned at its smallest turning
    // radius, so the law's corrections on top of their feed-forward ask for more curvature
    // than it has for a share of the steps (measured 633 of 5052, and 27 steps beyond the
    // steering rate); never more wheel speed than it has
    let steps = (log.sim_time_s / cfg.dt).round() as usize;
    assert!(log.steer_angle_limited_steps < steps / 5, "{steps}");
    assert!(log.steer_rate_limited_steps < steps / 50, "{steps}");
    assert_eq!(log.wheel_speed_limited_steps, 0);
}

#[test]
fn bad_input_is_an_error() {
    let (world, _) = block();
    let cfg = UgvConfig::default();
    let s = Pose2::new(-1.2, 1.25, 0.0);
    assert_eq!(
        drive_passes(&world, &[], s, &cfg, 1).err(),
        Some(DriveError::NoPasses)
    );
    let bad = Pass {
        centerline: vec![[0.0, 1.0], [0.0, 1.0]],
        reversed: false,
    };
    assert_eq!(
        drive_passes(&world, &[bad], s, &cfg, 1).err(),
        Some(DriveError::BadPass(0))
    );
    // a world without a turning area: the turn fails with a clear error in the log
    let plain = PlanningWorld::new(
        &[vec![[0.0, 0.0], [30.0, 0.0], [30.0, 0.6], [0.0, 0.6]]],
        &[],
        &[],
    )
    .expect("w");
    let log = drive_passes(&plain, &[pass(0, false), pass(1, true)], s, &cfg, 1).expect("log");
    assert_eq!(log.passes_done, 1);
    assert!(
        log.failure
            .as_deref()
            .is_some_and(|f| f.contains("turning area")),
        "{:?}",
        log.failure
    );
}

#[test]
fn adjacent_row_needs_a_multi_point_turn() {
    let (world, _) = block();
    // 2.5 m between centres < 2 R_min ≈ 3.53 m: a plain U-turn cannot fit
    let passes = vec![pass(1, false), pass(2, true), pass(3, false)];
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 3.75, 0.0);
    let log = drive_passes(&world, &passes, start, &cfg, 9).expect("drive");
    for t in &log.turns {
        eprintln!(
            "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
            t.to_pass,
            t.rrt_length_m,
            t.cusps,
            t.rrt_iterations,
            t.dwa_reference,
            t.reference_length_m
        );
    }
    eprintln!(
        "{:?} cte {} {} slip {}",
        log.failure, log.cte_max_m, log.cte_rms_m, log.wheel_qp_residual_max
    );
    assert_eq!(log.failure, None);
    assert_eq!(log.passes_done, 3);
    // not a 1.25 m semicircle (3.9 m): an omega turn or a multi-point manoeuvre; the exact
    // planner finds the three-point turn at its physical minimum, π R_min less the measured
    // start's small heading error (5.5503 against 5.5508 m)
    assert!(
        log.turns
            .iter()
            .all(|t| t.rrt_length_m
                >= 0.99 * std::f64::consts::PI * cfg.vehicle.min_turning_radius())
    );
    assert_eq!(log.collisions_truth, 0);
    assert_eq!(log.turning_area_exits, 0);
    assert_eq!(log.limit_violations, 0);
    assert!(log.wheel_qp_residual_max <= cfg.epsilon + 1e-6);
    assert!(
        log.cte_max_m <= 0.15 && log.cte_rms_m <= 0.05,
        "{} {}",
        log.cte_max_m,
        log.cte_rms_m
    );
}

#[test]
fn shallow_headland_forces_reversing() {
    // a 4 m headland leaves no room for an omega turn: the planner must reverse
    let (world, _) = block_with_headland(4.0);
    let passes = vec![pass(1, false), pass(2, true)];
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 3.75, 0.0);
    let log = drive_passes(&world, &passes, start, &cfg, 5).expect("drive");
    for t in &log.turns {
        eprintln!(
            "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
            t.to_pass,
            t.rrt_length_m,
            t.cusps,
            t.rrt_iterations,
            t.dwa_reference,
            t.reference_length_m
        );
    }
    eprintln!(
        "{:?} cte {} {} slip {} coll {} exits {}",
        log.failure,
        log.cte_max_m,
        log.cte_rms_m,
        log.wheel_qp_residual_max,
        log.collisions_truth,
        log.turning_area_exits
    );
    assert_eq!(log.failure, None);
    assert_eq!(log.passes_done, 2);
    assert!(log.turns[0].cusps >= 1);
    assert_eq!(log.collisions_truth, 0);
    assert_eq!(log.turning_area_exits, 0);
    assert_eq!(log.limit_violations, 0);
}

#[test]
fn dwa_refines_a_uturn() {
    let (world, _) = block();
    let passes = vec![pass(0, false), pass(2, true)];
    let cfg = UgvConfig::default();
    let start = Pose2::new(-1.2, 1.25, 0.0);
    let mut ap = UgvAutopilot::new(&world, &passes, start, &cfg, 3).expect("ap");
    let m = Measurement {
        pose: Pose2::new(31.2, 1.25, 0.0),
        ..Default::default()
    };
    let (tr, info) = ap.plan_turn(&m, 1).expect("turn");
    eprintln!("{info:?}");
    assert!(info.dwa_reference);
    assert!(tr.total_length() > 6.0);
}

#[test]
fn step_wise_api_reports_progress_and_pass_done() {
    let (world, _) = block();
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
    let passes = vec![pass(0, false)];
    let mut ap = UgvAutopilot::new(&world, &passes, start, &cfg, 1).expect("ap");
    let mut plant = UgvSim::new(cfg.vehicle, cfg.noise, start, 2);
    let mut last_progress = 0.0;
    let mut done_at = None;
    for k in 0..2000 {
        let out = ap.step(&plant.measure()).expect("step");
        if out.events.contains(&AutopilotEvent::PassDone(0)) {
            done_at = Some(k);
        }
        if out.phase == DrivePhase::Done {
            break;
        }
        assert!(out.progress + 1e-9 >= last_progress, "progress went back");
        last_progress = out.progress;
        plant.apply(&out.cmd, cfg.dt).expect("apply");
    }
    assert!(done_at.is_some());
    let end = plant.ground_truth().expect("truth").pose;
    // stopped at the pass end, 1.2 m beyond the row end
    assert!(
        (end.x - 31.2).abs() < 0.1 && (end.y - 1.25).abs() < 0.05,
        "{end:?}"
    );
    assert_eq!(ap.passes_done(), 1);
    assert!(matches!(
        ap.step(&Measurement {
            pose: Pose2::new(f64::NAN, 0.0, 0.0),
            ..Default::default()
        }),
        Err(DriveError::BadMeasurement)
    ));
}

#[test]
fn polyline_offset_signs() {
    let l = [[0.0, 0.0], [10.0, 0.0]];
    assert_eq!(polyline_offset(&l, [5.0, 1.0]), Some((1.0, true)));
    assert_eq!(polyline_offset(&l, [5.0, -2.0]), Some((-2.0, true)));
    assert_eq!(polyline_offset(&l, [11.0, 0.0]).map(|x| x.1), Some(false));
}

/// The rows of [`block`] with row 1 standing 0.5 m south of where the planning world has it.
fn block_with_row_1_shifted() -> PlanningWorld {
    let rows: Vec<Vec<[f64; 2]>> = (0..6)
        .map(|i| {
            let y = 2.5 * i as f64 - if i == 1 { 0.5 } else { 0.0 };
            vec![
                [0.0, y - 0.3],
                [30.0, y - 0.3],
                [30.0, y + 0.3],
                [0.0, y + 0.3],
            ]
        })
        .collect();
    PlanningWorld::new(&rows, &[], &[]).expect("true world")
}

#[test]
fn collisions_count_against_the_truth_the_planner_never_saw() {
    let (world, _) = block();
    let truth = block_with_row_1_shifted();
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
    let passes = [pass(0, false)];
    let against = |truth: &PlanningWorld| {
        let w = DriveWorld {
            planning: &world,
            truth: Some(truth),
        };
        let mut plant = sim_ugv(&cfg, start, 3);
        drive_passes_on(&mut plant, w, &passes, start, &cfg, 3, &mut |_| true).expect("drive")
    };
    let log = against(&truth);
    // the vehicle drove the map's inter-row as well as ever, into the true row 1
    assert_eq!(log.failure, None);
    assert_eq!(log.passes_done, 1);
    assert_eq!(log.collisions_map, 0);
    assert!(log.collisions_truth >= 1, "{}", log.collisions_truth);
    // with the truth as the map has it, nothing is hit
    let same = against(&world);
    assert_eq!((same.collisions_truth, same.collisions_map), (0, 0));
}

#[test]
fn a_too_tight_corner_asks_for_more_steering_than_the_vehicle_has() {
    // an open world: a pass with a right-angle corner, far tighter than the turning radius
    let open =
        PlanningWorld::new(&[], &[[[-50.0, -50.0], [60.0, -50.0]]], &[]).expect("open world");
    let cfg = UgvConfig {
        max_sim_time: 120.0,
        ..UgvConfig::default()
    };
    let corner = Pass {
        centerline: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
        reversed: false,
    };
    let log = drive_passes(&open, &[corner], Pose2::new(0.0, 0.0, 0.0), &cfg, 1).expect("drive");
    eprintln!(
        "limited {} {} {} viol {}",
        log.steer_angle_limited_steps,
        log.steer_rate_limited_steps,
        log.wheel_speed_limited_steps,
        log.limit_violations
    );
    assert!(log.steer_angle_limited_steps > 0, "{log:?}");
    assert!(log.steer_rate_limited_steps > 0);
    // the commands sent stayed within the limits all the same
    assert_eq!(log.limit_violations, 0);
    // a straight pass asks for nothing the vehicle cannot do
    let straight = Pass {
        centerline: vec![[0.0, 0.0], [20.0, 0.0]],
        reversed: false,
    };
    let log = drive_passes(&open, &[straight], Pose2::new(0.0, 0.0, 0.0), &cfg, 1).expect("drive");
    assert_eq!(
        (
            log.steer_angle_limited_steps,
            log.steer_rate_limited_steps,
            log.wheel_speed_limited_steps
        ),
        (0, 0, 0)
    );
}

#[test]
fn a_demand_beyond_the_wheel_speed_limit_is_counted() {
    let open =
        PlanningWorld::new(&[], &[[[-50.0, -50.0], [60.0, -50.0]]], &[]).expect("open world");
    let mut cfg = UgvConfig::default();
    // faster along the row than the wheels can turn
    cfg.row_speed = 2.0 * cfg.vehicle.max_wheel_linear_speed();
    let straight = Pass {
        centerline: vec![[0.0, 0.0], [40.0, 0.0]],
        reversed: false,
    };
    let log = drive_passes(&open, &[straight], Pose2::new(0.0, 0.0, 0.0), &cfg, 1).expect("drive");
    assert!(log.wheel_speed_limited_steps > 0, "{log:?}");
    assert_eq!(log.limit_violations, 0);
}

#[test]
fn the_plant_creeps_down_a_cross_slope_and_the_figure_grows_with_it() {
    let open =
        PlanningWorld::new(&[], &[[[-50.0, -50.0], [60.0, -50.0]]], &[]).expect("open world");
    let cfg = UgvConfig {
        noise: crate::plant::PlantNoise::none(),
        ..UgvConfig::default()
    };
    let straight = [Pass {
        centerline: vec![[0.0, 0.0], [30.0, 0.0]],
        reversed: false,
    }];
    let drive = |cross: f64| {
        let start = Pose2::new(0.0, 0.0, 0.0);
        let mut plant =
            sim_ugv(&cfg, start, 1).on_slope(std::sync::Arc::new(move |_, _| [0.0, cross]));
        let w = DriveWorld::map_only(&open);
        drive_passes_on(&mut plant, w, &straight, start, &cfg, 1, &mut |_| true).expect("drive")
    };
    let (flat, gentle, steep) = (drive(0.0), drive(0.05), drive(0.15));
    eprintln!(
        "lateral slip {} {} {} cte {} {} {}",
        flat.slip_lateral_max_mps,
        gentle.slip_lateral_max_mps,
        steep.slip_lateral_max_mps,
        flat.cte_max_m,
        gentle.cte_max_m,
        steep.cte_max_m
    );
    assert_eq!(flat.slip_lateral_max_mps, 0.0);
    assert!(
        gentle.slip_lateral_max_mps > 0.005,
        "{}",
        gentle.slip_lateral_max_mps
    );
    assert!(steep.slip_lateral_max_mps > 2.5 * gentle.slip_lateral_max_mps);
    // the steering law holds the row against the creep, with an offset that grows with it
    assert!(steep.cte_max_m > flat.cte_max_m);
    assert!(steep.cte_max_m < 0.15, "{}", steep.cte_max_m);
    assert_eq!(steep.passes_done, 1);
}
