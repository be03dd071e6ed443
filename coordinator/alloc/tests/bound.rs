//! The row-cover bound (a known value; never above the exact optimum on random segment instances
//! with both kinds), the construction by rows on the large bench, and the OR-Tools hint routes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vigna_alloc::*;

fn seg(id: &str, row: u32, h: &HeadlandCost, a: f64, b: f64, req: Requirement) -> Task {
    let l = h.inter_rows[row as usize];
    let len = l.end_a.dist(l.end_b);
    Task {
        id: id.into(),
        inter_row: row,
        segment: Some([a, b]),
        work: if req == Requirement::UgvOnly {
            WorkKind::Spraying
        } else {
            WorkKind::Scouting
        },
        direction: PassDirection::Either,
        length_m: b - a,
        entry: l.end_a.lerp(l.end_b, a / len),
        exit: l.end_a.lerp(l.end_b, b / len),
        requirement: req,
    }
}

#[test]
fn row_cover_trades_the_kinds_metres() {
    // One 100 m row: UGV-only [0, 10], UAV-only [90, 100], and [40, 60] for either. The UGV
    // alone needs 20 m, the UAV 20 m; the middle pass makes one of them traverse (100 m).
    // Options (UGV, UAV): (20, 100), (100, 20); at equal speeds and no access the relaxation
    // mixes them half and half, 60 s, where each kind's bound alone sees 20 s.
    let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 1, 1.77);
    let tasks = vec![
        seg("g", 0, &h, 0.0, 10.0, Requirement::UgvOnly),
        seg("q", 0, &h, 90.0, 100.0, Requirement::UavOnly),
        seg("e", 0, &h, 40.0, 60.0, Requirement::Either),
    ];
    let vs = vec![
        veh(
            "u",
            VehicleKind::Ugv,
            1.0,
            f64::INFINITY,
            Point::new(0.0, 0.0),
        ),
        veh(
            "a",
            VehicleKind::Quadrotor,
            1.0,
            f64::INFINITY,
            Point::new(0.0, 0.0),
        ),
    ];
    let cfg = AllocConfig::default();
    let lb = lower_bound(&tasks, &vs, &h, &cfg).unwrap();
    assert!((lb.row_cover_s - 60.0).abs() < 1e-6, "{}", lb.row_cover_s);
    assert!(lb.corridor_s < lb.row_cover_s);
    let opt = solve_exact(&tasks, &vs, &h, &cfg).unwrap();
    assert!(lb.value_s <= opt.makespan_s + 1e-9);
}

/// Up to 9 segment tasks on 3–4 rows of 30–50 m, 2–3 vehicles of both kinds (UGVs slower),
/// starts west of the field or by the east ends.
fn segment_instance(seed: u64) -> (Vec<Task>, Vec<Vehicle>, HeadlandCost) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rows = rng.random_range(3..=4);
    let mut h = HeadlandCost::parallel(
        Point::new(0.0, 0.0),
        0.0,
        2.5,
        rng.random_range(30.0..50.0),
        rows,
        1.77,
    );
    for l in &mut h.inter_rows {
        l.end_a.east += rng.random_range(-3.0..3.0);
        l.end_b.east += rng.random_range(-3.0..3.0);
    }
    let mut tasks = Vec::new();
    while tasks.len() < 9 {
        let row = rng.random_range(0..rows as u32);
        let l = h.inter_rows[row as usize];
        let len = l.end_a.dist(l.end_b);
        let k = rng.random_range(1..=3);
        for j in 0..k {
            if tasks.len() >= 9 || rng.random::<f64>() < 0.3 {
                continue;
            }
            let (a, b) = (len * j as f64 / k as f64, len * (j + 1) as f64 / k as f64);
            let x: f64 = rng.random();
            let req = if x < 0.3 {
                Requirement::UgvOnly
            } else if x < 0.6 {
                Requirement::UavOnly
            } else {
                Requirement::Either
            };
            let id = format!("t{}", tasks.len());
            if tasks.iter().any(|t: &Task| {
                t.inter_row == row && t.segment.is_some_and(|s| (s[0] - a).abs() < 1e-9)
            }) {
                continue;
            }
            tasks.push(seg(&id, row, &h, a, b, req));
        }
    }
    let m = rng.random_range(2..=3);
    let vehicles = (0..m)
        .map(|k| {
            let (kind, speed) = if k % 2 == 0 {
                (VehicleKind::Ugv, 1.5)
            } else {
                (VehicleKind::Quadrotor, 3.0)
            };
            let east = if rng.random::<f64>() < 0.7 {
                -5.0
            } else {
                55.0
            };
            let north = rng.random_range(-2.0..10.0);
            veh(
                &format!("v{k}"),
                kind,
                speed,
                f64::INFINITY,
                Point::new(east, north),
            )
        })
        .collect();
    (tasks, vehicles, h)
}

#[test]
fn row_cover_never_exceeds_the_optimum() {
    let mut above_corridor = 0;
    for seed in 0..150 {
        let (tasks, vehicles, h) = segment_instance(seed);
        for ret in [true, false] {
            let cfg = AllocConfig {
                return_to_start: ret,
                ..Default::default()
            };
            let lb = lower_bound(&tasks, &vehicles, &h, &cfg).unwrap();
            let opt = solve_exact(&tasks, &vehicles, &h, &cfg).unwrap();
            if !opt.unassigned.is_empty() {
                continue;
            }
            assert!(
                lb.row_cover_s <= opt.makespan_s * (1.0 + 1e-9),
                "seed {seed} ret {ret}: row cover {} > optimum {}",
                lb.row_cover_s,
                opt.makespan_s
            );
            assert!(
                lb.value_s <= opt.makespan_s * (1.0 + 1e-9),
                "seed {seed} ret {ret}: bound {:?} > optimum {}",
                lb,
                opt.makespan_s
            );
            if lb.row_cover_s > lb.corridor_s + 1e-6 {
                above_corridor += 1;
            }
        }
    }
    // The bound is not vacuous: it is above the corridor cover on a good share of them.
    assert!(above_corridor >= 75, "{above_corridor}");
}

#[test]
fn rows_start_beats_the_classic_search_on_the_large_bench() {
    // Deterministic (no clock): the construction by rows alone against the classic
    // construction and local search, on the 2000 x 100 bench instance.
    let inst = bench::large_instance(2000);
    let cfg = AllocConfig {
        max_evaluations: 1,
        ..AllocConfig::default()
    };
    let (plan, trace) = allocate_traced(
        &inst.tasks,
        &inst.vehicles,
        &inst.cost,
        &cfg,
        &SolveOptions::default(),
    )
    .unwrap();
    let rows = trace.unwrap().construct_makespan_s;
    assert!(plan.unassigned.is_empty());
    assert!(plan.makespan_s <= rows + 1e-9);
    let classic = allocate(
        &inst.tasks,
        &inst.vehicles,
        &inst.cost,
        &AllocConfig {
            strategy: Strategy::Classic,
            ..AllocConfig::default()
        },
    )
    .unwrap();
    assert!(
        rows < classic.makespan_s,
        "rows {rows} vs classic {}",
        classic.makespan_s
    );
    // And the row cover is the binding bound there, above the corridor cover.
    let lb = plan.lower_bound_s.unwrap();
    let parts = lower_bound(
        &inst.tasks,
        &inst.vehicles,
        &inst.cost,
        &AllocConfig::default(),
    )
    .unwrap();
    assert!((lb - parts.row_cover_s).abs() < 1e-9 && parts.row_cover_s > parts.corridor_s);
}

#[test]
fn hint_routes_re_evaluate_to_the_plan() {
    // The routes handed to OR-Tools as a hint are the plan: our re-evaluation of them gives
    // its makespan and finds them feasible.
    let inst = bench::small_instance(17);
    let cfg = AllocConfig::default();
    let plan = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg).unwrap();
    let routes = ortools::plan_routes(&plan);
    let ev = evaluate_routes(
        &inst.tasks,
        &inst.vehicles,
        &inst.cost,
        cfg.return_to_start,
        None,
        &routes,
    )
    .unwrap();
    assert!(ev.feasible, "{:?}", ev.problems);
    assert!((ev.makespan_s - plan.makespan_s).abs() < 1e-9);
    // A leg moved to a vehicle that may not do it is caught.
    let mut bad = routes.clone();
    if let Some(r) = bad.iter_mut().find(|r| {
        r.legs
            .iter()
            .any(|l| l.task_id == "pass-01" || l.task_id == "pass-06")
    }) {
        r.vehicle_id = "q4t-1".into();
    }
    let ev = evaluate_routes(
        &inst.tasks,
        &inst.vehicles,
        &inst.cost,
        cfg.return_to_start,
        None,
        &bad,
    )
    .unwrap();
    assert!(!ev.feasible);
}
