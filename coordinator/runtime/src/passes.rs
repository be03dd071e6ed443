//! Phases 3 and 4 on the coordinator's side, as pure functions: the passes of the map, their
//! allocation among the in-field vehicles, and the estimated work a pass is for a vehicle (what
//! hand-overs are weighed by).

use std::collections::BTreeMap;

use vigna_alloc::{AllocConfig, HeadlandCost, InterRowLine, Plan, Point};
use vigna_domain::task::{Direction, Requirement, WorkKind};
use vigna_domain::{AgentId, Task, TaskId, TaskKind, VehicleKind, VineyardMap};

/// The pass tasks in inter-row order, the allocation and its figures.
pub type Allocation = (Vec<Task>, Plan, BTreeMap<String, f64>);

/// An in-field vehicle's working speed along the rows (m/s) and its endurance on a full
/// battery (s): DiSAFA about 1 m/s and 8 h, Q4T 3 m/s and 20 min. `None` for the fixed-wing.
pub fn field_speed_endurance(kind: VehicleKind) -> Option<(f64, f64)> {
    match kind {
        VehicleKind::Ugv4ws => Some((1.0, 8.0 * 3600.0)),
        VehicleKind::Quadrotor => Some((3.0, 20.0 * 60.0)),
        VehicleKind::FixedWing => None,
    }
}

/// The estimated seconds a pass of `length_m` takes a vehicle of `kind`: the row at its working
/// speed and the turn into it (a minute for the UGV's planned manoeuvre, 15 s for the
/// quadrotor's headland leg). Infinite for a vehicle that does no passes.
pub fn pass_work_s(length_m: f64, kind: VehicleKind) -> f64 {
    match (field_speed_endurance(kind), kind) {
        (Some((speed, _)), VehicleKind::Ugv4ws) => length_m / speed + 60.0,
        (Some((speed, _)), _) => length_m / speed + 15.0,
        (None, _) => f64::INFINITY,
    }
}

/// One in-field vehicle as the allocator sees it.
#[derive(Debug, Clone)]
pub struct FieldVehicle {
    pub id: AgentId,
    pub kind: VehicleKind,
    pub position: [f64; 2],
    /// Remaining battery, 0 to 1.
    pub battery: f64,
}

/// The passes of the map (one per inter-row, scouting, either kind) and their allocation
/// among `vehicles`. Returns the tasks (in inter-row order), the plan and its figures.
pub fn allocate_passes(
    map: &VineyardMap,
    vehicles: &[FieldVehicle],
    seed: u64,
) -> Result<Allocation, String> {
    let n = map.inter_row_count();
    if n == 0 {
        return Err(format!(
            "the map (version {}) has fewer than two rows: nothing to allocate",
            map.version
        ));
    }
    let mut tasks = Vec::new();
    let mut alloc_tasks = Vec::new();
    let mut lines = Vec::new();
    for i in 0..n {
        let line = map
            .inter_row_line(i, Direction::Forward)
            .map_err(|e| e.to_string())?;
        let (a, b) = (line[0], line[line.len() - 1]);
        let id = TaskId::new(format!("pass-{i:02}")).map_err(|e| e.to_string())?;
        tasks.push(Task {
            id: id.clone(),
            kind: TaskKind::Pass {
                inter_row: i,
                direction: Direction::Forward,
                work: WorkKind::Scouting,
                segment: None,
            },
            requirement: Requirement::Either,
        });
        alloc_tasks.push(vigna_alloc::Task {
            id: id.as_str().to_owned(),
            inter_row: i,
            segment: None,
            work: vigna_alloc::WorkKind::Scouting,
            direction: vigna_alloc::PassDirection::Either,
            length_m: vigna_domain::map::polyline_length(&line),
            entry: Point::new(a[0], a[1]),
            exit: Point::new(b[0], b[1]),
            requirement: vigna_alloc::Requirement::Either,
        });
        lines.push(InterRowLine {
            end_a: Point::new(a[0], a[1]),
            end_b: Point::new(b[0], b[1]),
        });
    }
    let alloc_vehicles: Vec<vigna_alloc::Vehicle> = vehicles
        .iter()
        .filter_map(|v| {
            let (speed, endurance) = field_speed_endurance(v.kind)?;
            let kind = match v.kind {
                VehicleKind::Ugv4ws => vigna_alloc::VehicleKind::Ugv,
                _ => vigna_alloc::VehicleKind::Quadrotor,
            };
            Some(vigna_alloc::Vehicle {
                id: v.id.as_str().to_owned(),
                kind,
                capabilities: [vigna_alloc::WorkKind::Scouting].into_iter().collect(),
                speed_mps: speed,
                endurance_s: endurance * v.battery.clamp(0.0, 1.0),
                start: Point::new(v.position[0], v.position[1]),
                start_inter_row: None,
            })
        })
        .collect();
    if alloc_vehicles.is_empty() {
        return Err("no UGV or quadrotor online to allocate the passes to".into());
    }
    let cost = HeadlandCost {
        inter_rows: lines,
        ugv_turn_radius_m: 1.77,
        uav_turn_radius_m: 0.0,
    };
    let cfg = AllocConfig {
        seed,
        ..AllocConfig::default()
    };
    let plan = vigna_alloc::allocate(&alloc_tasks, &alloc_vehicles, &cost, &cfg)
        .map_err(|e| format!("allocation: {e}"))?;
    // the chosen direction of every pass
    for route in &plan.routes {
        for leg in &route.legs {
            if let Some(t) = tasks.iter_mut().find(|t| t.id.as_str() == leg.task_id)
                && let TaskKind::Pass { direction, .. } = &mut t.kind
            {
                *direction = match leg.direction {
                    vigna_alloc::Direction::Forward => Direction::Forward,
                    vigna_alloc::Direction::Reverse => Direction::Reverse,
                };
            }
        }
    }
    let mut figures = BTreeMap::new();
    figures.insert("tasks".into(), tasks.len() as f64);
    figures.insert("vehicles".into(), alloc_vehicles.len() as f64);
    figures.insert("makespan_s".into(), plan.makespan_s);
    figures.insert("total_distance_m".into(), plan.total_distance_m);
    figures.insert("unassigned".into(), plan.unassigned.len() as f64);
    if let Some(lb) = plan.lower_bound_s {
        figures.insert("lower_bound_s".into(), lb);
    }
    if let Some(g) = plan.gap {
        figures.insert("gap".into(), g);
    }
    for r in &plan.routes {
        figures.insert(format!("{}.passes", r.vehicle_id), r.legs.len() as f64);
        figures.insert(format!("{}.finish_s", r.vehicle_id), r.finish_s);
    }
    Ok((tasks, plan, figures))
}

/// The route of `vehicle` in `plan`, as task ids in order.
pub fn route_of(plan: &Plan, vehicle: &AgentId) -> Vec<TaskId> {
    plan.route(vehicle.as_str())
        .map(|r| {
            r.legs
                .iter()
                .filter_map(|l| TaskId::new(&l.task_id).ok())
                .collect()
        })
        .unwrap_or_default()
}
