//! Energy-aware planning, the corridor bound, the export round trip, and repairs through the
//! allocator (pinned pass in hand, greedy fallback past the budget, unassignable reasons).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeSet;

use common::*;
use vigna_alloc::*;

/// A clock that is always past any deadline.
struct Expired(std::cell::Cell<f64>);
impl Clock for Expired {
    fn now_s(&self) -> f64 {
        let t = self.0.get() + 1e6;
        self.0.set(t);
        t
    }
}

#[test]
fn corridor_bound_never_exceeds_the_optimum() {
    for seed in 0..12 {
        let (tasks, vehicles, h) = random_instance(seed, 9, 3);
        let cfg = AllocConfig::default();
        let lb = lower_bound(&tasks, &vehicles, &h, &cfg).unwrap();
        let opt = solve_exact(&tasks, &vehicles, &h, &cfg).unwrap();
        if opt.unassigned.is_empty() {
            assert!(
                lb.corridor_s <= opt.makespan_s * (1.0 + 1e-9),
                "seed {seed}: corridor {} > optimum {}",
                lb.corridor_s,
                opt.makespan_s
            );
            assert!(lb.value_s <= opt.makespan_s * (1.0 + 1e-9));
        }
    }
}

#[test]
fn corridor_bound_sees_a_far_ugv_only_pass() {
    // One UGV, two half-row passes of one 100 m row, both UGV-only at the far half: it must
    // dip 100 m in and out (200 m) or traverse; the per-task bounds see less.
    let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 1, 1.77);
    let mk = |id: &str, a: f64, b: f64| Task {
        id: id.into(),
        inter_row: 0,
        segment: Some([a, b]),
        work: WorkKind::Spraying,
        direction: PassDirection::Either,
        length_m: b - a,
        entry: Point::new(a, 0.0),
        exit: Point::new(b, 0.0),
        requirement: Requirement::UgvOnly,
    };
    let tasks = vec![mk("a", 60.0, 70.0), mk("b", 20.0, 30.0)];
    let v = veh(
        "u",
        VehicleKind::Ugv,
        1.0,
        f64::INFINITY,
        Point::new(0.0, 0.0),
    );
    let cfg = AllocConfig::default();
    let lb = lower_bound(&tasks, std::slice::from_ref(&v), &h, &cfg).unwrap();
    // Cover: west dip to 70 m (140 m) vs traversal 100 m; the traversal leaves it at the far
    // end, but the bound only counts inside the row: 100 m at 1 m/s.
    assert!((lb.corridor_s - 100.0).abs() < 1e-9, "{}", lb.corridor_s);
    let plan = allocate(&tasks, &[v], &h, &cfg).unwrap();
    assert!(plan.makespan_s >= lb.value_s - 1e-9);
}

fn slope_instance() -> (Vec<Task>, Vec<Vehicle>, HeadlandCost, EnergyInput) {
    let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.0, 2.5, 100.0, 4, 1.77);
    let tasks: Vec<Task> = (0..4)
        .map(|i| pass_on(&h, i, Requirement::UgvOnly))
        .collect();
    let model = FleetEnergy::default();
    // Steep rows: 20 % up from end A to end B.
    let grades = vec![0.2; tasks.len()];
    let v = veh(
        "u",
        VehicleKind::Ugv,
        1.0,
        f64::INFINITY,
        Point::new(-5.0, 0.0),
    );
    let e = EnergyInput {
        model,
        task_grade: grades,
        remaining_j: vec![f64::INFINITY],
    };
    (tasks, vec![v], h, e)
}

#[test]
fn energy_limits_routes_and_picks_the_downhill_direction() {
    let (tasks, vehicles, h, mut e) = slope_instance();
    let cfg = AllocConfig::default();
    let v = &vehicles[0];
    let up = e
        .model
        .pass_energy_j(v.kind, 1.0, 100.0, 0.2, WorkKind::Spraying);
    let down = e
        .model
        .pass_energy_j(v.kind, 1.0, 100.0, -0.2, WorkKind::Spraying);
    assert!(up > 2.0 * down);
    // Energy for one pass downhill plus the trips (about 110 s), not for one uphill.
    let transit = e.model.transit_power_w(v.kind, 1.0) * 130.0;
    e.remaining_j = vec![down + transit];
    let opts = SolveOptions {
        energy: Some(&e),
        budget: None,
    };
    let plan = allocate_with(&tasks[..1], &vehicles, &h, &cfg, &opts).unwrap();
    assert_eq!(plan.assigned_count(), 1, "{plan:?}");
    let leg = &plan.routes[0].legs[0];
    assert_eq!(
        leg.direction,
        Direction::Reverse,
        "downhill is end B to end A"
    );
    let used = plan.routes[0].energy_j.unwrap();
    assert!(used <= e.remaining_j[0] * (1.0 + 1e-9), "{used}");
    // Too little for even that: beyond every endurance.
    e.remaining_j = vec![down * 0.5];
    let opts = SolveOptions {
        energy: Some(&e),
        budget: None,
    };
    let plan = allocate_with(&tasks[..1], &vehicles, &h, &cfg, &opts).unwrap();
    assert_eq!(plan.unassigned.len(), 1);
    assert_eq!(
        plan.unassigned[0].reason,
        UnassignedReason::BeyondEveryEndurance
    );
    // With plenty, all four and the reported energy equals our own sum.
    e.remaining_j = vec![1e9];
    let opts = SolveOptions {
        energy: Some(&e),
        budget: None,
    };
    let plan = allocate_with(&tasks, &vehicles, &h, &cfg, &opts).unwrap();
    assert_eq!(plan.assigned_count(), 4);
    let r = &plan.routes[0];
    let work_j: f64 = r
        .legs
        .iter()
        .map(|l| {
            let k = tasks.iter().position(|t| t.id == l.task_id).unwrap();
            e.task_energy_j(v, k, &tasks[k], l.direction)
        })
        .sum();
    let work_s: f64 = r.legs.iter().map(|l| l.end_s - l.start_s).sum();
    let expect = work_j + e.model.transit_power_w(v.kind, 1.0) * (r.finish_s - work_s);
    assert!((r.energy_j.unwrap() - expect).abs() < 1e-6 * expect);
}

#[test]
fn export_round_trip_and_re_evaluation_match_the_plan() {
    let (tasks, vehicles, h) = random_instance(3, 14, 4);
    let cfg = AllocConfig::default();
    let plan = allocate(&tasks, &vehicles, &h, &cfg).unwrap();
    let ex = export_instance(&tasks, &vehicles, &h, true, None, 50).unwrap();
    // serde_json's float parsing may differ in the last bit: compare the structure.
    let back = ExportedInstance::from_json(&ex.to_json().unwrap()).unwrap();
    assert_eq!(back.tasks.len(), ex.tasks.len());
    assert_eq!(back.allowed_vehicles, ex.allowed_vehicles);
    assert_eq!(back.travel_samples.len(), 50);
    for s in &ex.travel_samples {
        let t = if s.from == s.to {
            0.0
        } else {
            h.travel_time(&vehicles[s.vehicle], &s.from, &s.to)
        };
        assert_eq!(t, s.time_s);
    }
    let routes: Vec<ForeignRoute> = plan
        .routes
        .iter()
        .map(|r| ForeignRoute {
            vehicle_id: r.vehicle_id.clone(),
            legs: r
                .legs
                .iter()
                .map(|l| export::ForeignLeg {
                    task_id: l.task_id.clone(),
                    direction: l.direction,
                })
                .collect(),
        })
        .collect();
    let ev = evaluate_routes(&tasks, &vehicles, &h, true, None, &routes).unwrap();
    assert!(ev.feasible, "{:?}", ev.problems);
    assert!((ev.makespan_s - plan.makespan_s).abs() < 1e-9);
    // A route that drops a task and repeats another is caught.
    let mut bad = routes.clone();
    if let Some(r) = bad.iter_mut().find(|r| r.legs.len() >= 2) {
        r.legs[1] = r.legs[0].clone();
    }
    let ev = evaluate_routes(&tasks, &vehicles, &h, true, None, &bad).unwrap();
    assert!(!ev.feasible && ev.missing == 1);
}

fn repair_setup() -> (Vec<Task>, Vec<Vehicle>, HeadlandCost, Plan) {
    let (tasks, vehicles, h) = random_instance(11, 16, 4);
    let plan = allocate(&tasks, &vehicles, &h, &AllocConfig::default()).unwrap();
    (tasks, vehicles, h, plan)
}

/// States after `now` seconds of the plan, vehicle `lost` offline.
fn states_at(
    tasks: &[Task],
    vehicles: &[Vehicle],
    plan: &Plan,
    now: f64,
    lost: usize,
) -> (Vec<VehicleState>, BTreeSet<String>) {
    let mut done = BTreeSet::new();
    let mut states = Vec::new();
    for (i, (r, v)) in plan.routes.iter().zip(vehicles).enumerate() {
        let mut st = VehicleState {
            vehicle_id: v.id.clone(),
            online: i != lost,
            position: v.start,
            inter_row: None,
            energy_j: None,
            in_hand: None,
        };
        for l in &r.legs {
            let t = tasks.iter().find(|t| t.id == l.task_id).unwrap();
            let (a, b) = t.ends(l.direction);
            if l.end_s <= now {
                done.insert(l.task_id.clone());
                st.position = b;
                st.inter_row = Some(t.inter_row);
            } else if l.start_s <= now {
                let f = (now - l.start_s) / (l.end_s - l.start_s);
                st.position = a.lerp(b, f);
                st.inter_row = Some(t.inter_row);
                st.in_hand = Some(Progress {
                    task_id: l.task_id.clone(),
                    vehicle_id: v.id.clone(),
                    done_m: f * t.length_m,
                    direction: Some(l.direction),
                });
            }
        }
        states.push(st);
    }
    (states, done)
}

#[test]
fn repair_keeps_the_pass_in_hand_and_reports_the_gap() {
    let (tasks, vehicles, h, plan) = repair_setup();
    let now = plan.makespan_s * 0.3;
    let (states, done) = states_at(&tasks, &vehicles, &plan, now, 1);
    let req = RepairRequest {
        tasks: &tasks,
        vehicles: &vehicles,
        states: &states,
        previous: &plan,
        done: &done,
        energy: None,
        budget: None,
    };
    let cfg = AllocConfig::default();
    let r = repair(&req, &h, &cfg).unwrap();
    assert!(!r.fallback_used);
    assert!(r.lower_bound_s.is_some() && r.gap.is_some());
    assert!(r.makespan_s >= r.lower_bound_s.unwrap() - 1e-9);
    // Every online vehicle's pass in hand is first in its new route, same direction.
    for st in states.iter().filter(|s| s.online) {
        if let Some(pr) = &st.in_hand {
            let route = r.plan.route(&st.vehicle_id).unwrap();
            assert_eq!(route.legs[0].task_id, pr.task_id);
            assert_eq!(Some(route.legs[0].direction), pr.direction);
        }
    }
    // Nothing of the lost vehicle's stays with it, and nothing is dropped.
    assert!(r.plan.route(&vehicles[1].id).is_none());
    assert_eq!(
        r.plan.assigned_count() + r.plan.unassigned.len(),
        r.tasks.len()
    );
    // Deterministic.
    let again = repair(&req, &h, &cfg).unwrap();
    assert_eq!(again.plan, r.plan);
}

#[test]
fn repair_past_its_budget_uses_the_greedy_fallback() {
    let (tasks, vehicles, h, plan) = repair_setup();
    let (states, done) = states_at(&tasks, &vehicles, &plan, plan.makespan_s * 0.2, 0);
    let clock = Expired(std::cell::Cell::new(0.0));
    let req = RepairRequest {
        tasks: &tasks,
        vehicles: &vehicles,
        states: &states,
        previous: &plan,
        done: &done,
        energy: None,
        budget: Some(TimeBudget {
            clock: &clock,
            limit_s: 0.0,
        }),
    };
    let r = repair(&req, &h, &AllocConfig::default()).unwrap();
    assert!(r.fallback_used, "the lost vehicle's passes need placing");
    assert!(r.plan.unassigned.is_empty(), "{:?}", r.plan.unassigned);
    let online: Vec<Vehicle> = vehicles
        .iter()
        .zip(&states)
        .filter(|(_, s)| s.online)
        .map(|(v, s)| Vehicle {
            start: s.position,
            start_inter_row: s.inter_row,
            ..v.clone()
        })
        .collect();
    check_plan(&r.plan, &r.tasks, &online, &h, true);
}

#[test]
fn repair_without_a_capable_vehicle_says_so() {
    let (tasks, vehicles, h, plan) = repair_setup();
    // Every UGV lost: UGV-only passes not done have nobody.
    let states: Vec<VehicleState> = vehicles
        .iter()
        .map(|v| VehicleState {
            vehicle_id: v.id.clone(),
            online: v.kind != VehicleKind::Ugv,
            position: v.start,
            inter_row: None,
            energy_j: None,
            in_hand: None,
        })
        .collect();
    let done = BTreeSet::new();
    let req = RepairRequest {
        tasks: &tasks,
        vehicles: &vehicles,
        states: &states,
        previous: &plan,
        done: &done,
        energy: None,
        budget: None,
    };
    let r = repair(&req, &h, &AllocConfig::default()).unwrap();
    let ugv_only: BTreeSet<&str> = tasks
        .iter()
        .filter(|t| t.requirement == Requirement::UgvOnly)
        .map(|t| t.id.as_str())
        .collect();
    assert!(!ugv_only.is_empty());
    for u in &r.plan.unassigned {
        assert_eq!(u.reason, UnassignedReason::NoCapableVehicle);
        assert!(ugv_only.contains(u.task_id.as_str()));
    }
    assert_eq!(r.plan.unassigned.len(), ugv_only.len());
}

#[test]
fn large_search_is_deterministic_and_valid() {
    // A 400-task instance through the large search (evaluation-bounded, no clock).
    let inst = bench::large_instance(7);
    let tasks: Vec<Task> = inst.tasks[..400].to_vec();
    let vehicles: Vec<Vehicle> = inst.vehicles[..20].to_vec();
    let cfg = AllocConfig {
        max_evaluations: 3_000_000,
        ..AllocConfig::default()
    };
    let a = allocate(&tasks, &vehicles, &inst.cost, &cfg).unwrap();
    let b = allocate(&tasks, &vehicles, &inst.cost, &cfg).unwrap();
    assert_eq!(a, b);
    check_plan(&a, &tasks, &vehicles, &inst.cost, true);
    assert!(a.makespan_s >= a.lower_bound_s.unwrap() - 1e-9);
}
