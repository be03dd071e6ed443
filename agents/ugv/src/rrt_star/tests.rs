//! Planner tests (both modes).

use super::*;
use crate::bench::vineyard_uturn_world;
use crate::kinematics::wrap_angle;

#[test]
fn geometric_solves_uturn_and_path_is_valid() {
    let (world, start, goal) = vineyard_uturn_world();
    let cfg = RrtConfig {
        max_iterations: 6000,
        ..RrtConfig::default()
    };
    let p = plan(
        &world,
        PlannerMode::Geometric { radius: 0.5 },
        &cfg,
        start,
        goal,
        7,
    )
    .expect("path");
    let last = p.waypoints.last().expect("last");
    assert!(dist(last.xy(), goal.xy()) <= 0.05);
    // the straight-line distance is 22.5 m; going round the row ends is at least 32 m
    assert!(p.length >= 32.0, "length {}", p.length);
    assert!(p.length < 45.0, "length {}", p.length);
    for w in p.waypoints.windows(2) {
        assert!(world.segment_free(0.5, w[0].xy(), w[1].xy(), 0.05));
    }
}

#[test]
fn rewiring_improves_with_iterations() {
    let (world, start, goal) = vineyard_uturn_world();
    let mode = PlannerMode::Geometric { radius: 0.5 };
    let mut t = RrtStar::new(&world, mode, RrtConfig::default(), start, goal, 3).expect("planner");
    t.run_until(50_000, |t| t.best_cost().is_some());
    let first = t.best_cost().expect("first solution");
    t.run_until(20_000, |_| false);
    let later = t.best_cost().expect("still a solution");
    assert!(later <= first);
    assert!(later < 34.0, "after 20k more iterations: {later}");
}

#[test]
fn quartile_classes_are_tried_nearest_goal_first() {
    let (world, start, goal) = vineyard_uturn_world();
    let cfg = RrtConfig {
        quartile_scope: QuartileScope::Candidates,
        ..RrtConfig::default()
    };
    let mut t = RrtStar::new(
        &world,
        PlannerMode::Geometric { radius: 0.5 },
        cfg,
        start,
        goal,
        1,
    )
    .expect("planner");
    // eight fake nodes with known goal distances; candidates listed by distance to the sample
    let gd = [9.0, 1.0, 8.0, 2.0, 7.0, 3.0, 6.0, 4.0];
    let mut cands = Vec::new();
    for (k, g) in gd.iter().enumerate() {
        let id = t.push_node(Node {
            pose: Pose2::new(50.0 + k as f64, 30.0, 0.0),
            parent: 0,
            cost: 1.0,
            dir: 1,
            pieces: Vec::new(),
            goal_dist: *g,
            retired: false,
        });
        cands.push((k as f64, id));
    }
    let order: Vec<f64> = t.quartile_order(&cands).iter().map(|&i| gd[i]).collect();
    // quartile 1 = {1, 2} (kept in distance-to-sample order), then {3, 4}, {6, 7}, {8, 9}
    assert_eq!(order, vec![1.0, 2.0, 3.0, 4.0, 7.0, 6.0, 9.0, 8.0]);
    let plain = RrtStar::new(
        &world,
        PlannerMode::Geometric { radius: 0.5 },
        RrtConfig {
            quartile_heuristic: false,
            ..RrtConfig::default()
        },
        start,
        goal,
        1,
    )
    .expect("planner");
    assert_eq!(plain.quartile_order(&cands), (0..8).collect::<Vec<_>>());
}

#[test]
fn same_seed_same_path() {
    let (world, start, goal) = vineyard_uturn_world();
    let cfg = RrtConfig {
        max_iterations: 3000,
        ..RrtConfig::default()
    };
    let mode = PlannerMode::Geometric { radius: 0.5 };
    let a = plan(&world, mode, &cfg, start, goal, 17).expect("a");
    let b = plan(&world, mode, &cfg, start, goal, 17).expect("b");
    assert_eq!(a, b);
}

#[test]
fn bad_inputs_fail_cleanly() {
    let (world, start, goal) = vineyard_uturn_world();
    let mode = PlannerMode::Geometric { radius: 0.5 };
    let cfg = RrtConfig::default();
    // inside a row canopy
    let bad = Pose2::new(30.0, 5.0, 0.0);
    assert_eq!(
        plan(&world, mode, &cfg, bad, goal, 1).err(),
        Some(PlanError::StartInvalid)
    );
    assert_eq!(
        plan(&world, mode, &cfg, start, bad, 1).err(),
        Some(PlanError::GoalInvalid)
    );
    let nan = Pose2::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        plan(&world, mode, &cfg, nan, goal, 1),
        Err(PlanError::BadInput(_))
    ));
    let cfg_area = RrtConfig {
        turning_area: Some(3),
        ..RrtConfig::default()
    };
    assert_eq!(
        plan(&world, PlannerMode::Kinematic, &cfg_area, start, goal, 1).err(),
        Some(PlanError::NoTurningArea(3))
    );
}

#[test]
fn unreachable_goal_reports_failure_within_budget() {
    // goal enclosed by a box of segments
    let segs = vec![
        [[10.0, 10.0], [12.0, 10.0]],
        [[12.0, 10.0], [12.0, 12.0]],
        [[12.0, 12.0], [10.0, 12.0]],
        [[10.0, 12.0], [10.0, 10.0]],
        [[0.0, 0.0], [20.0, 0.0]],
        [[20.0, 0.0], [20.0, 20.0]],
    ];
    let world = PlanningWorld::new(&[], &segs, &[]).expect("world");
    let cfg = RrtConfig {
        max_iterations: 2000,
        ..RrtConfig::default()
    };
    let r = plan(
        &world,
        PlannerMode::Geometric { radius: 0.2 },
        &cfg,
        Pose2::new(2.0, 2.0, 0.0),
        Pose2::new(11.0, 11.0, 0.0),
        5,
    );
    assert!(matches!(
        r,
        Err(PlanError::NoPath {
            iterations: 2000,
            ..
        })
    ));
}

#[test]
fn kinematic_uturn_in_headland() {
    let (world, _, _) = vineyard_uturn_world();
    let start = Pose2::new(61.0, 3.75, 0.0);
    let goal = Pose2::new(61.0, 11.25, std::f64::consts::PI);
    let cfg = RrtConfig::default();
    let mut t = RrtStar::new(&world, PlannerMode::Kinematic, cfg.clone(), start, goal, 11)
        .expect("planner");
    t.run_until(30_000, |t| t.best_cost().is_some());
    let raw = t.best_path().expect("kinematic path");
    let p = t.shortcut(&raw);
    assert!(
        p.cost <= raw.cost + 1e-9,
        "shortcut {} raw {}",
        p.cost,
        raw.cost
    );
    let kmax = cfg.vehicle.max_curvature();
    let fp = cfg.vehicle.footprint();
    for path in [&raw, &p] {
        for pc in &path.pieces {
            assert!(pc.kappa.abs() <= kmax + 1e-9);
        }
        let dense = path.densify(0.05);
        for (pose, _, _) in &dense {
            assert!(!world.collides(&fp, *pose));
        }
        // the goal is joined exactly (within the 0.05 m of the benchmark)
        let (end, _, _) = dense.last().copied().expect("end");
        assert!(dist(end.xy(), goal.xy()) <= 0.05, "{end:?}");
        assert!(wrap_angle(end.theta - goal.theta).abs() <= 1e-6);
    }
    // no tighter than the vehicle allows: longer than a half circle of the minimum radius
    assert!(p.length >= std::f64::consts::PI * 1.7);
}

#[test]
fn free_samples_are_valid_states_where_uniform_ones_mostly_are_not() {
    let (world, start, goal) = vineyard_uturn_world();
    let mut t = RrtStar::new(
        &world,
        PlannerMode::Kinematic,
        RrtConfig::default(),
        start,
        goal,
        5,
    )
    .expect("planner");
    let n = 2000;
    let uniform = (0..n).filter(|_| {
        let x = t.sample();
        t.valid(x)
    });
    let uniform = uniform.count();
    let free = (0..n).filter(|_| {
        let x = t.sample_free();
        t.valid(x)
    });
    let free = free.count();
    // between the rows a random heading across a 1.9 m gap collides: most uniform draws are
    // invalid, and the rejection keeps (nearly) none of them
    assert!(uniform < n / 2, "uniform draws valid: {uniform} of {n}");
    assert!(free >= n * 995 / 1000, "free draws valid: {free} of {n}");
}

#[test]
fn free_sampling_reaches_the_u_turn_in_fewer_iterations() {
    let (world, start, goal) = vineyard_uturn_world();
    let iterations = |free_samples: bool| -> usize {
        (0..10u64)
            .map(|seed| {
                let cfg = RrtConfig {
                    free_samples,
                    ..RrtConfig::default()
                };
                let mut t = RrtStar::new(&world, PlannerMode::Kinematic, cfg, start, goal, seed)
                    .expect("planner");
                t.run_until(100_000, |t| t.best_cost().is_some());
                t.first_solution_iteration().expect("solved")
            })
            .sum()
    };
    let (free, uniform) = (iterations(true), iterations(false));
    assert!(
        free < uniform,
        "free {free} vs uniform {uniform} iterations over 10 seeds"
    );
}
