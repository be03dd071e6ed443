//! Shared instance builders for the integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vigna_alloc::*;

pub fn veh(id: &str, kind: VehicleKind, speed: f64, endurance: f64, start: Point) -> Vehicle {
    Vehicle {
        id: id.into(),
        kind,
        capabilities: [WorkKind::Scouting, WorkKind::Spraying].into(),
        speed_mps: speed,
        endurance_s: endurance,
        start,
        start_inter_row: None,
    }
}

pub fn pass_on(h: &HeadlandCost, i: u32, req: Requirement) -> Task {
    let l = h.inter_rows[i as usize];
    Task {
        id: format!("p{i:02}"),
        inter_row: i,
        segment: None,
        work: if req == Requirement::UgvOnly {
            WorkKind::Spraying
        } else {
            WorkKind::Scouting
        },
        direction: PassDirection::Either,
        length_m: l.end_a.dist(l.end_b),
        entry: l.end_a,
        exit: l.end_b,
        requirement: req,
    }
}

/// A random small vineyard instance: `n` passes on distinct inter-rows (chosen among `rows`),
/// `m` vehicles of both kinds, random requirements, ragged row ends.
pub fn random_instance(seed: u64, n: usize, m: usize) -> (Vec<Task>, Vec<Vehicle>, HeadlandCost) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rows = n + 4;
    let mut h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 40.0, rows, 1.77);
    for l in &mut h.inter_rows {
        l.end_a.east += rng.random_range(-4.0..4.0);
        l.end_b.east += rng.random_range(-4.0..4.0);
    }
    let mut idx: Vec<u32> = (0..rows as u32).collect();
    for i in (1..idx.len()).rev() {
        let j = rng.random_range(0..=i);
        idx.swap(i, j);
    }
    let mut tasks: Vec<Task> = idx[..n]
        .iter()
        .map(|&i| {
            let x: f64 = rng.random();
            let req = if x < 0.2 {
                Requirement::UgvOnly
            } else if x < 0.4 {
                Requirement::UavOnly
            } else {
                Requirement::Either
            };
            let mut t = pass_on(&h, i, req);
            if rng.random::<f64>() < 0.2 {
                t.direction = PassDirection::Forward;
            }
            t
        })
        .collect();
    tasks.sort_by(|a, b| a.id.cmp(&b.id));
    let vehicles = (0..m)
        .map(|k| {
            let kind = if k % 2 == 0 {
                VehicleKind::Ugv
            } else {
                VehicleKind::Quadrotor
            };
            let speed = if kind == VehicleKind::Ugv { 1.5 } else { 3.0 };
            let start = Point::new(rng.random_range(-15.0..-5.0), rng.random_range(-5.0..30.0));
            veh(&format!("v{k}"), kind, speed, f64::INFINITY, start)
        })
        .collect();
    (tasks, vehicles, h)
}

/// Check a plan against its instance; returns the makespan recomputed from scratch with the
/// cost model (independent of the library's internal evaluation).
pub fn check_plan(
    plan: &Plan,
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    ret: bool,
) -> f64 {
    let mut seen = std::collections::BTreeSet::new();
    let mut makespan: f64 = 0.0;
    assert_eq!(plan.routes.len(), vehicles.len());
    for (r, v) in plan.routes.iter().zip(vehicles) {
        assert_eq!(r.vehicle_id, v.id);
        let mut at = Stop {
            at: v.start,
            inter_row: v.start_inter_row,
        };
        let mut time = 0.0;
        for l in &r.legs {
            let t = tasks
                .iter()
                .find(|t| t.id == l.task_id)
                .expect("leg names a task");
            assert!(eligible(v, t), "{} cannot do {}", v.id, t.id);
            assert!(t.direction.allows(l.direction));
            assert!(seen.insert(t.id.clone()), "task {} assigned twice", t.id);
            let (a, b) = t.ends(l.direction);
            time += cost.travel_time(
                v,
                &at,
                &Stop {
                    at: a,
                    inter_row: Some(t.inter_row),
                },
            );
            assert!((time - l.start_s).abs() < 1e-6 * (1.0 + time));
            time += t.length_m / v.speed_mps;
            assert!((time - l.end_s).abs() < 1e-6 * (1.0 + time));
            at = Stop {
                at: b,
                inter_row: Some(t.inter_row),
            };
        }
        if ret && !r.legs.is_empty() {
            time += cost.travel_time(
                v,
                &at,
                &Stop {
                    at: v.start,
                    inter_row: v.start_inter_row,
                },
            );
        }
        assert!((time - r.finish_s).abs() < 1e-6 * (1.0 + time));
        assert!(
            time <= v.endurance_s * (1.0 + 1e-9) + 1e-9,
            "{} beyond endurance",
            v.id
        );
        makespan = makespan.max(time);
    }
    for u in &plan.unassigned {
        assert!(
            seen.insert(u.task_id.clone()),
            "task {} both assigned and unassigned",
            u.task_id
        );
    }
    assert_eq!(seen.len(), tasks.len(), "a task was dropped silently");
    assert!((makespan - plan.makespan_s).abs() < 1e-6 * (1.0 + makespan));
    makespan
}
