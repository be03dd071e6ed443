//! Allocation: heuristic against the exact solver and brute force, the bound, plan validity,
//! unassignable tasks, determinism and bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use proptest::prelude::*;
use vigna_alloc::*;

/// Brute force over assignments, orders and directions (tiny instances only), computed with
/// the cost model directly.
fn brute_force(tasks: &[Task], vehicles: &[Vehicle], cost: &dyn TravelCost, ret: bool) -> f64 {
    #[allow(clippy::too_many_arguments)]
    fn route_best(
        v: &Vehicle,
        ts: &[&Task],
        cost: &dyn TravelCost,
        ret: bool,
        at: Stop,
        used: &mut Vec<bool>,
        time: f64,
        left: usize,
    ) -> f64 {
        if left == 0 {
            let home = Stop {
                at: v.start,
                inter_row: v.start_inter_row,
            };
            return time
                + if ret {
                    cost.travel_time(v, &at, &home)
                } else {
                    0.0
                };
        }
        let mut best = f64::INFINITY;
        for i in 0..ts.len() {
            if used[i] {
                continue;
            }
            used[i] = true;
            for d in [Direction::Forward, Direction::Reverse] {
                if !ts[i].direction.allows(d) {
                    continue;
                }
                let (a, b) = ts[i].ends(d);
                let row = Some(ts[i].inter_row);
                let t =
                    time + cost.travel_time(
                        v,
                        &at,
                        &Stop {
                            at: a,
                            inter_row: row,
                        },
                    ) + ts[i].length_m / v.speed_mps;
                let r = route_best(
                    v,
                    ts,
                    cost,
                    ret,
                    Stop {
                        at: b,
                        inter_row: row,
                    },
                    used,
                    t,
                    left - 1,
                );
                best = best.min(r);
            }
            used[i] = false;
        }
        best
    }
    let m = vehicles.len();
    let n = tasks.len();
    let mut best = f64::INFINITY;
    let total = m.pow(n as u32);
    for code in 0..total {
        let mut c = code;
        let mut groups: Vec<Vec<&Task>> = vec![Vec::new(); m];
        for t in tasks {
            groups[c % m].push(t);
            c /= m;
        }
        let mut mk: f64 = 0.0;
        for (v, g) in vehicles.iter().zip(&groups) {
            if g.iter().any(|t| !eligible(v, t)) {
                mk = f64::INFINITY;
                break;
            }
            if g.is_empty() {
                continue;
            }
            let start = Stop {
                at: v.start,
                inter_row: v.start_inter_row,
            };
            let rt = route_best(
                v,
                g,
                cost,
                ret,
                start,
                &mut vec![false; g.len()],
                0.0,
                g.len(),
            );
            if rt > v.endurance_s {
                mk = f64::INFINITY;
                break;
            }
            mk = mk.max(rt);
        }
        best = best.min(mk);
    }
    best
}

#[test]
fn exact_matches_brute_force() {
    for seed in 0..12 {
        let (tasks, vehicles, h) = random_instance(seed, 4, 2);
        for ret in [true, false] {
            let cfg = AllocConfig {
                return_to_start: ret,
                ..Default::default()
            };
            let exact = solve_exact(&tasks, &vehicles, &h, &cfg).unwrap();
            let bf = brute_force(&tasks, &vehicles, &h, ret);
            if bf.is_finite() {
                assert!(exact.unassigned.is_empty());
                assert!(
                    (exact.makespan_s - bf).abs() < 1e-6,
                    "seed {seed}: exact {} brute force {bf}",
                    exact.makespan_s
                );
                check_plan(&exact, &tasks, &vehicles, &h, ret);
            }
        }
    }
}

#[test]
fn heuristic_close_to_exact_and_bound_below() {
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    let mut count = 0.0;
    for seed in 0..30 {
        let n = 5 + (seed as usize % 5); // 5..9 tasks
        let m = 2 + (seed as usize % 3); // 2..4 vehicles
        let (tasks, vehicles, h) = random_instance(1000 + seed, n, m);
        let cfg = AllocConfig {
            seed,
            ..Default::default()
        };
        let heur = allocate(&tasks, &vehicles, &h, &cfg).unwrap();
        let exact = solve_exact(&tasks, &vehicles, &h, &cfg).unwrap();
        let mk = check_plan(&heur, &tasks, &vehicles, &h, true);
        check_plan(&exact, &tasks, &vehicles, &h, true);
        assert_eq!(heur.unassigned.len(), exact.unassigned.len());
        // The exact optimum is a floor for the heuristic, the bound a floor for both.
        assert!(
            mk >= exact.makespan_s - 1e-6,
            "seed {seed}: heuristic below the optimum"
        );
        let lb = heur.lower_bound_s.unwrap();
        assert!(
            lb <= exact.makespan_s + 1e-6,
            "seed {seed}: bound {lb} above optimum"
        );
        assert!(lb > 0.0);
        let excess = mk / exact.makespan_s - 1.0;
        worst = worst.max(excess);
        sum += excess;
        count += 1.0;
    }
    assert!(worst <= 0.05, "worst excess over the optimum {worst}");
    assert!(
        sum / count <= 0.01,
        "mean excess over the optimum {}",
        sum / count
    );
}

#[test]
fn seventeen_pass_benchmark_within_five_percent() {
    let inst = bench::small_instance(17);
    let cfg = AllocConfig::default();
    let heur = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg).unwrap();
    let exact = solve_exact(&inst.tasks, &inst.vehicles, &inst.cost, &cfg).unwrap();
    check_plan(&heur, &inst.tasks, &inst.vehicles, &inst.cost, true);
    check_plan(&exact, &inst.tasks, &inst.vehicles, &inst.cost, true);
    assert!(heur.unassigned.is_empty());
    let excess = heur.makespan_s / exact.makespan_s - 1.0;
    assert!((-1e-9..=0.05).contains(&excess), "excess {excess}");
    assert!(heur.lower_bound_s.unwrap() <= exact.makespan_s + 1e-6);
}

#[test]
fn large_instance_assigns_everything_with_a_gap() {
    let inst = bench::large_instance(3);
    let cfg = AllocConfig::default();
    let plan = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg).unwrap();
    check_plan(&plan, &inst.tasks, &inst.vehicles, &inst.cost, true);
    assert!(plan.unassigned.is_empty());
    let lb = plan.lower_bound_s.unwrap();
    let gap = plan.gap.unwrap();
    assert!(lb > 0.0 && lb <= plan.makespan_s);
    assert!(gap.is_finite() && gap >= 0.0);
    // The work alone needs 2000 × 15 m over 210 m/s of fleet speed.
    assert!(lb >= 30_000.0 / 210.0 - 1e-6);
}

#[test]
fn headland_model_makes_the_ugv_skip_rows() {
    // One UGV, six adjacent whole-row passes: with R = 0 the optimum is the boustrophedon
    // (every transition to the adjacent row); with the paper's R = 1.77 m adjacent transitions
    // cost an Ω-turn (9.45 m) against 7.02 m for skipping a row, so the optimum skips rows.
    let adjacent = |r: f64| {
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 50.0, 6, r);
        let tasks: Vec<Task> = (0..6)
            .map(|i| pass_on(&h, i, Requirement::Either))
            .collect();
        let v = vec![veh(
            "u",
            VehicleKind::Ugv,
            1.5,
            f64::INFINITY,
            Point::new(-5.0, 0.0),
        )];
        let cfg = AllocConfig {
            return_to_start: false,
            ..Default::default()
        };
        let exact = solve_exact(&tasks, &v, &h, &cfg).unwrap();
        let heur = allocate(&tasks, &v, &h, &cfg).unwrap();
        assert!(heur.makespan_s <= exact.makespan_s * 1.05);
        let rows: Vec<i64> = exact.routes[0]
            .legs
            .iter()
            .map(|l| l.task_id[1..].parse::<i64>().unwrap())
            .collect();
        rows.windows(2).filter(|w| (w[0] - w[1]).abs() == 1).count()
    };
    assert_eq!(adjacent(0.0), 5);
    assert!(adjacent(1.77) < 5);
}

#[test]
fn unassignable_tasks_are_reported() {
    let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 8, 1.77);
    let mut tasks: Vec<Task> = (0..6)
        .map(|i| pass_on(&h, i, Requirement::Either))
        .collect();
    // No quadrotor in the fleet.
    tasks.push(pass_on(&h, 6, Requirement::UavOnly));
    // Needs a UGV but too steep for it.
    let mut steep = pass_on(&h, 7, Requirement::Either);
    steep.requirement = requirement_from_slopes(true, &[0.1, 0.45], 0.3).unwrap();
    steep.id = "steep".into();
    tasks.push(steep);
    let v = vec![
        veh("u1", VehicleKind::Ugv, 1.5, 150.0, Point::new(-5.0, 0.0)),
        veh("u2", VehicleKind::Ugv, 1.5, 150.0, Point::new(-5.0, 5.0)),
    ];
    // Two 100 m passes and the way home are about 146 s at 1.5 m/s; a third needs 100 m more.
    // So each UGV fits two passes in 150 s and two of the six are left for lack of capacity.
    let cfg = AllocConfig::default();
    let plan = allocate(&tasks, &v, &h, &cfg).unwrap();
    check_plan(&plan, &tasks, &v, &h, true);
    let reason = |id: &str| {
        plan.unassigned
            .iter()
            .find(|u| u.task_id == id)
            .map(|u| u.reason)
    };
    assert_eq!(reason("p06"), Some(UnassignedReason::NoCapableVehicle));
    assert_eq!(reason("steep"), Some(UnassignedReason::NoCapableVehicle));
    let capacity = plan
        .unassigned
        .iter()
        .filter(|u| u.reason == UnassignedReason::FleetCapacityExhausted)
        .count();
    assert_eq!(capacity, 2, "{:?}", plan.unassigned);
    assert_eq!(plan.assigned_count() + plan.unassigned.len(), tasks.len());

    // Beyond every endurance on its own.
    let short = vec![veh(
        "u1",
        VehicleKind::Ugv,
        1.5,
        30.0,
        Point::new(-5.0, 0.0),
    )];
    let plan = allocate(&tasks[..1], &short, &h, &cfg).unwrap();
    assert_eq!(
        plan.unassigned[0].reason,
        UnassignedReason::BeyondEveryEndurance
    );
    assert_eq!(plan.makespan_s, 0.0);
    // The exact solver reports the same.
    let ex = solve_exact(&tasks[..1], &short, &h, &cfg).unwrap();
    assert_eq!(
        ex.unassigned[0].reason,
        UnassignedReason::BeyondEveryEndurance
    );
}

#[test]
fn deterministic_for_a_seed() {
    let (tasks, vehicles, h) = random_instance(77, 12, 4);
    let cfg = AllocConfig {
        seed: 9,
        ..Default::default()
    };
    let a = allocate(&tasks, &vehicles, &h, &cfg).unwrap();
    let b = allocate(&tasks, &vehicles, &h, &cfg).unwrap();
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 3, 1.77);
    let t = pass_on(&h, 0, Requirement::Either);
    let v = veh("u", VehicleKind::Ugv, 1.5, 100.0, Point::default());
    let cfg = AllocConfig::default();
    let mut bad = t.clone();
    bad.length_m = -1.0;
    assert!(allocate(&[bad], std::slice::from_ref(&v), &h, &cfg).is_err());
    let mut far = t.clone();
    far.inter_row = 9;
    assert!(allocate(&[far], std::slice::from_ref(&v), &h, &cfg).is_err());
    let mut slow = v.clone();
    slow.speed_mps = f64::NAN;
    assert!(allocate(std::slice::from_ref(&t), &[slow], &h, &cfg).is_err());
    assert!(matches!(
        allocate(std::slice::from_ref(&t), &[v.clone(), v.clone()], &h, &cfg),
        Err(AllocError::DuplicateVehicleId(_))
    ));
    // A cost model that returns NaN is reported.
    struct Nan;
    impl TravelCost for Nan {
        fn travel_time(&self, _: &Vehicle, _: &Stop, _: &Stop) -> f64 {
            f64::NAN
        }
    }
    assert!(matches!(
        allocate(
            std::slice::from_ref(&t),
            std::slice::from_ref(&v),
            &Nan,
            &cfg
        ),
        Err(AllocError::BadCost(_))
    ));
    // A pass the model says cannot be reached is reported, with infinite endurance too.
    struct Walled;
    impl TravelCost for Walled {
        fn travel_time(&self, v: &Vehicle, a: &Stop, b: &Stop) -> f64 {
            if a.inter_row == Some(1) || b.inter_row == Some(1) {
                f64::INFINITY
            } else {
                a.at.dist(b.at) / v.speed_mps
            }
        }
    }
    let two = [t.clone(), pass_on(&h, 1, Requirement::Either)];
    let mut tireless = v.clone();
    tireless.endurance_s = f64::INFINITY;
    let p = allocate(&two, std::slice::from_ref(&tireless), &Walled, &cfg).unwrap();
    assert_eq!(p.assigned_count(), 1);
    assert_eq!(p.unassigned[0].task_id, "p01");
    assert_eq!(
        p.unassigned[0].reason,
        UnassignedReason::BeyondEveryEndurance
    );
    assert!(p.makespan_s.is_finite());
    // Too large for the exact solver.
    let (tasks, vehicles, h) = random_instance(1, 19, 2);
    assert!(matches!(
        solve_exact(&tasks, &vehicles, &h, &cfg),
        Err(AllocError::TooLarge { .. })
    ));
    // Empty inputs are fine.
    let p = allocate(&[], &[], &h, &cfg).unwrap();
    assert_eq!(p.makespan_s, 0.0);
    let p = allocate(std::slice::from_ref(&t), &[], &h, &cfg).unwrap();
    assert_eq!(p.unassigned[0].reason, UnassignedReason::NoCapableVehicle);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn plans_are_valid(seed in 0u64..10_000, n in 0usize..25, m in 1usize..6, ret: bool,
                       endurance in 100.0f64..2000.0) {
        let (tasks, mut vehicles, h) = random_instance(seed, n, m);
        for v in &mut vehicles {
            v.endurance_s = endurance;
        }
        let cfg = AllocConfig { seed, return_to_start: ret, ..Default::default() };
        let plan = allocate(&tasks, &vehicles, &h, &cfg).unwrap();
        let mk = check_plan(&plan, &tasks, &vehicles, &h, ret);
        if let Some(lb) = plan.lower_bound_s {
            prop_assert!(lb <= mk + 1e-6);
        }
        // Straight-line model too.
        let plan = allocate(&tasks, &vehicles, &StraightLine, &cfg).unwrap();
        check_plan(&plan, &tasks, &vehicles, &StraightLine, ret);
    }

    #[test]
    fn plans_are_valid_under_a_non_metric_cost(seed in 0u64..10_000, n in 0usize..14,
                                               m in 1usize..4, endurance in 60.0f64..600.0) {
        // Asymmetric pseudo-random times that break the triangle inequality.
        struct Scrambled(u64);
        impl TravelCost for Scrambled {
            fn travel_time(&self, _: &Vehicle, a: &Stop, b: &Stop) -> f64 {
                let mut h = self.0 ^ a.at.east.to_bits().rotate_left(7) ^ b.at.north.to_bits();
                h ^= a.at.north.to_bits().rotate_left(29) ^ b.at.east.to_bits().rotate_left(43);
                h = h.wrapping_mul(0x9E37_79B9_7F4A_7C15);
                (h >> 40) as f64 / f64::from(1u32 << 24) * 60.0
            }
        }
        let (tasks, mut vehicles, _) = random_instance(seed, n, m);
        for v in &mut vehicles {
            v.endurance_s = endurance;
        }
        let cost = Scrambled(seed);
        let cfg = AllocConfig { seed, ..Default::default() };
        let plan = allocate(&tasks, &vehicles, &cost, &cfg).unwrap();
        check_plan(&plan, &tasks, &vehicles, &cost, true);
        if n <= 8 {
            let exact = solve_exact(&tasks, &vehicles, &cost, &cfg).unwrap();
            check_plan(&exact, &tasks, &vehicles, &cost, true);
            if exact.unassigned.len() == plan.unassigned.len() {
                prop_assert!(plan.makespan_s >= exact.makespan_s - 1e-6);
            }
        }
    }

    #[test]
    fn headland_never_beats_the_straight_line(ax in -50.0f64..150.0, ay in -10.0f64..30.0,
            bx in -50.0f64..150.0, by in -10.0f64..30.0, ra in 0u32..8, rb in 0u32..8,
            ina: bool, inb: bool) {
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.2, 2.5, 100.0, 8, 1.77);
        let a = Stop { at: Point::new(ax, ay), inter_row: ina.then_some(ra) };
        let b = Stop { at: Point::new(bx, by), inter_row: inb.then_some(rb) };
        for kind in [VehicleKind::Ugv, VehicleKind::Quadrotor] {
            let l = h.path_length(kind, &a, &b);
            prop_assert!(l + 1e-9 >= a.at.dist(b.at));
            prop_assert!(l.is_finite() && l >= 0.0);
        }
    }
}
