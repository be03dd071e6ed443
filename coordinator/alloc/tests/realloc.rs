//! Re-allocation after progress, completions and vehicles going offline.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::*;
use std::collections::BTreeSet;
use vigna_alloc::*;

fn setup() -> (bench::Instance, Plan, AllocConfig) {
    let inst = bench::small_instance(17);
    let cfg = AllocConfig::default();
    let plan = allocate(&inst.tasks, &inst.vehicles, &inst.cost, &cfg).unwrap();
    (inst, plan, cfg)
}

#[test]
fn offline_vehicle_work_is_cut_and_reassigned() {
    let (inst, plan, cfg) = setup();
    // The UGV with the most passes goes offline 30 m into its first pass.
    let lost = plan
        .routes
        .iter()
        .filter(|r| r.vehicle_id.starts_with("ugv"))
        .max_by_key(|r| r.legs.len())
        .unwrap()
        .clone();
    assert!(lost.legs.len() >= 2, "{lost:?}");
    // Another vehicle finished its first pass and is 10 m into its second.
    let busy = plan
        .routes
        .iter()
        .find(|r| r.vehicle_id != lost.vehicle_id && r.legs.len() >= 2)
        .unwrap()
        .clone();
    let done: BTreeSet<String> = [busy.legs[0].task_id.clone()].into();
    let in_hand = &busy.legs[1];
    let progress = vec![
        Progress {
            task_id: lost.legs[0].task_id.clone(),
            vehicle_id: lost.vehicle_id.clone(),
            done_m: 30.0,
            direction: None,
        },
        Progress {
            task_id: in_hand.task_id.clone(),
            vehicle_id: busy.vehicle_id.clone(),
            done_m: 10.0,
            direction: None,
        },
    ];
    let offline: BTreeSet<String> = [lost.vehicle_id.clone()].into();
    // The busy vehicle is now inside its pass, 10 m from its start.
    let mut vehicles = inst.vehicles.clone();
    let t_hand = inst.tasks.iter().find(|t| t.id == in_hand.task_id).unwrap();
    let (a, b) = t_hand.ends(in_hand.direction);
    let bv = vehicles
        .iter_mut()
        .find(|v| v.id == busy.vehicle_id)
        .unwrap();
    bv.start = a.lerp(b, 10.0 / t_hand.length_m);
    bv.start_inter_row = Some(t_hand.inter_row);
    let req = ReallocRequest {
        tasks: &inst.tasks,
        vehicles: &vehicles,
        previous: &plan,
        done: &done,
        in_progress: &progress,
        offline: &offline,
    };
    let re = reallocate(&req, &inst.cost, &cfg).unwrap();
    let online: Vec<Vehicle> = vehicles
        .iter()
        .filter(|v| !offline.contains(&v.id))
        .cloned()
        .collect();
    check_plan(&re.plan, &re.tasks, &online, &inst.cost, true);
    assert!(re.plan.unassigned.is_empty());
    assert!(re.plan.route(&lost.vehicle_id).is_none());
    assert_eq!(re.tasks.len(), inst.tasks.len() - 1);
    assert!(re.plan.assignment(&busy.legs[0].task_id).is_none());

    // The lost pass continues from 30 m with someone else.
    let orig = inst
        .tasks
        .iter()
        .find(|t| t.id == lost.legs[0].task_id)
        .unwrap();
    let cut = re.tasks.iter().find(|t| t.id == orig.id).unwrap();
    assert!((cut.length_m - (orig.length_m - 30.0)).abs() < 1e-9);
    let (oa, ob) = orig.ends(lost.legs[0].direction);
    let (ca, cb) = cut.ends(lost.legs[0].direction);
    assert!(ca.dist(oa.lerp(ob, 30.0 / orig.length_m)) < 1e-9);
    assert!(cb.dist(ob) < 1e-9);
    let (who, _) = re.plan.assignment(&orig.id).unwrap();
    assert_ne!(who, lost.vehicle_id);
    // Every remaining pass of the lost vehicle is reassigned.
    for l in &lost.legs {
        assert!(
            re.reassigned.contains(&l.task_id),
            "{} not reassigned",
            l.task_id
        );
    }

    // The task in hand stays first with its vehicle, in its direction, shortened by 10 m.
    let r = re.plan.route(&busy.vehicle_id).unwrap();
    assert_eq!(r.legs[0].task_id, in_hand.task_id);
    assert_eq!(r.legs[0].direction, in_hand.direction);
    let hand = re.tasks.iter().find(|t| t.id == in_hand.task_id).unwrap();
    assert!((hand.length_m - (t_hand.length_m - 10.0)).abs() < 1e-9);
    assert!(
        r.legs[0].start_s < 1e-6,
        "the vehicle is already on the pass"
    );

    // Deterministic.
    let again = reallocate(&req, &inst.cost, &cfg).unwrap();
    assert_eq!(
        serde_json::to_string(&re).unwrap(),
        serde_json::to_string(&again).unwrap()
    );
    // No worse than allocating the remaining tasks from scratch by more than a little: the warm
    // start must not trap the search.
    let fresh = allocate(&re.tasks, &online, &inst.cost, &cfg).unwrap();
    assert!(re.plan.makespan_s <= fresh.makespan_s * 1.10);
}

#[test]
fn losing_every_ugv_reports_ugv_only_passes() {
    let (inst, plan, cfg) = setup();
    let offline: BTreeSet<String> = ["ugv-1".to_string(), "ugv-2".to_string()].into();
    let req = ReallocRequest {
        tasks: &inst.tasks,
        vehicles: &inst.vehicles,
        previous: &plan,
        done: &BTreeSet::new(),
        in_progress: &[],
        offline: &offline,
    };
    let re = reallocate(&req, &inst.cost, &cfg).unwrap();
    let ugv_only: BTreeSet<&str> = inst
        .tasks
        .iter()
        .filter(|t| t.requirement == Requirement::UgvOnly)
        .map(|t| t.id.as_str())
        .collect();
    assert!(!ugv_only.is_empty());
    for u in &re.plan.unassigned {
        assert!(ugv_only.contains(u.task_id.as_str()));
        assert_eq!(u.reason, UnassignedReason::NoCapableVehicle);
    }
    assert_eq!(re.plan.unassigned.len(), ugv_only.len());
    let online: Vec<Vehicle> = inst
        .vehicles
        .iter()
        .filter(|v| !offline.contains(&v.id))
        .cloned()
        .collect();
    check_plan(&re.plan, &re.tasks, &online, &inst.cost, true);
}

#[test]
fn nothing_changed_keeps_the_plan() {
    let (inst, plan, cfg) = setup();
    let req = ReallocRequest {
        tasks: &inst.tasks,
        vehicles: &inst.vehicles,
        previous: &plan,
        done: &BTreeSet::new(),
        in_progress: &[],
        offline: &BTreeSet::new(),
    };
    let re = reallocate(&req, &inst.cost, &cfg).unwrap();
    assert!(re.plan.makespan_s <= plan.makespan_s + 1e-6);
    check_plan(&re.plan, &re.tasks, &inst.vehicles, &inst.cost, true);
}

#[test]
fn bad_requests_are_errors() {
    let (inst, plan, cfg) = setup();
    let none = BTreeSet::new();
    let base = ReallocRequest {
        tasks: &inst.tasks,
        vehicles: &inst.vehicles,
        previous: &plan,
        done: &none,
        in_progress: &[],
        offline: &none,
    };
    let done: BTreeSet<String> = ["nope".to_string()].into();
    assert!(matches!(
        reallocate(
            &ReallocRequest {
                done: &done,
                ..base
            },
            &inst.cost,
            &cfg
        ),
        Err(AllocError::UnknownTask(_))
    ));
    let off: BTreeSet<String> = ["ghost".to_string()].into();
    assert!(matches!(
        reallocate(
            &ReallocRequest {
                offline: &off,
                ..base
            },
            &inst.cost,
            &cfg
        ),
        Err(AllocError::UnknownVehicle(_))
    ));
    let bad = [Progress {
        task_id: inst.tasks[0].id.clone(),
        vehicle_id: inst.vehicles[0].id.clone(),
        done_m: f64::NAN,
        direction: None,
    }];
    assert!(matches!(
        reallocate(
            &ReallocRequest {
                in_progress: &bad,
                ..base
            },
            &inst.cost,
            &cfg
        ),
        Err(AllocError::InvalidInput(_))
    ));
}
