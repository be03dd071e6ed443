//! The coordinator's side of phases 1, 3 and 4, as pure functions: the survey task from the
//! scenario, the passes and the allocation from the map, and the figures of what came back.

use std::collections::BTreeMap;

use vigna_alloc::{AllocConfig, HeadlandCost, InterRowLine, Plan, Point};
use vigna_domain::task::Waypoint;
use vigna_domain::task::{Direction, Requirement, WorkKind};
use vigna_domain::{AgentId, Scenario, Task, TaskId, TaskKind, Terrain, VehicleKind, VineyardMap};
use vigna_survey::{AltitudeSpec, SurveyRequest, plan_survey};
use vigna_wire::messages::Capture;

/// The survey task, the plan's figures and the grid to fly (`[east, north, up AMSL]`).
pub type SurveyTask = (Task, BTreeMap<String, f64>, Vec<[f64; 3]>);

/// The pass tasks in inter-row order, the allocation and its figures.
pub type Allocation = (Vec<Task>, Plan, BTreeMap<String, f64>);

/// The survey grid for the scenario with the paper's defaults (GSD 0.10 m/px, 85 % front and
/// 70 % side overlap: the planner's defaults), and its figures.
pub fn survey_task(scenario: &Scenario) -> Result<SurveyTask, String> {
    let terrain = |e: f64, n: f64| scenario.terrain.height(e, n);
    let mut req = SurveyRequest::new(&scenario.boundary, &terrain);
    req.altitude = AltitudeSpec::Gsd(0.10);
    req.start_near = Some(scenario.spec.home);
    // transects along the contours: terrain following then climbs in the cross-overs only
    req.grid_angle_deg = vigna_survey::contour_bearing_deg(&scenario.boundary, &terrain);
    let plan = plan_survey(&req).map_err(|e| format!("survey planning: {e}"))?;
    let f = &plan.figures;
    let mut figures = BTreeMap::new();
    for (k, v) in [
        ("waypoints", f.waypoints as f64),
        (
            "waypoints_before_densify",
            f.waypoints_before_densify as f64,
        ),
        ("agl_m", f.agl_m),
        ("gsd_m", f.gsd_m),
        ("speed_max_mps", f.speed_max_mps),
        ("spacing_m", f.spacing_m),
        ("footprint_across_m", f.footprint_across_m),
        ("footprint_along_m", f.footprint_along_m),
        ("trigger_distance_m", f.trigger_distance_m),
        ("length_m", f.length_m),
        ("transects", f.transects as f64),
        (
            "front_overlap_planned_pct",
            plan.front_overlap_pct_at_cruise,
        ),
        ("side_overlap_planned_pct", req.side_overlap_pct),
    ] {
        figures.insert(k.to_owned(), v);
    }
    let grid = vigna_survey::with_bulb_turns(
        &plan.waypoints,
        vigna_fixedwing::GuidanceConfig::default().turn_radius_m(),
    );
    figures.insert("waypoints_flown".into(), grid.len() as f64);
    let task = Task {
        id: TaskId::new("survey-1").map_err(|e| e.to_string())?,
        kind: TaskKind::Survey {
            waypoints: grid
                .iter()
                .map(|w| Waypoint {
                    east: w[0],
                    north: w[1],
                    up: w[2],
                })
                .collect(),
            speed_mps: plan.cruise_speed_mps,
            trigger_hz: 1.0,
        },
        requirement: Requirement::UavOnly,
    };
    Ok((task, figures, grid))
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Overlaps between the images taken over the parcel (`boundary`): front (consecutive images of
/// one transect) and side (neighbouring transects), the smallest of each in %, from the
/// footprints' centres and sizes. Images taken in turns (bank over 10°, or heading changed by
/// more than 20° since the previous image) are left out.
pub fn capture_overlaps(
    captures: &[Capture],
    spacing_m: f64,
    boundary: &[[f64; 2]],
) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    // level images with a footprint on the ground (a corner ray that misses the ground gives
    // no footprint: the agent sends zeros)
    let level: Vec<&Capture> = captures
        .iter()
        .filter(|c| {
            c.roll_deg.abs() < 10.0
                && dist(c.footprint[0], c.footprint[2]) > 1.0
                && vigna_domain::polygon::contains(boundary, [c.position.east, c.position.north])
        })
        .collect();
    let centre = |c: &Capture| {
        let f = c.footprint;
        [
            (f[0][0] + f[1][0] + f[2][0] + f[3][0]) / 4.0,
            (f[0][1] + f[1][1] + f[2][1] + f[3][1]) / 4.0,
        ]
    };
    let along = |c: &Capture| dist(c.footprint[0], c.footprint[3]);
    let across = |c: &Capture| dist(c.footprint[0], c.footprint[1]);
    let mut front_min = f64::INFINITY;
    for w in level.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = dist(centre(a), centre(b));
        let turn = (a.yaw_deg - b.yaw_deg).rem_euclid(360.0);
        if d <= 0.0 || turn.min(360.0 - turn) > 20.0 {
            continue;
        }
        let l = along(a).min(along(b));
        if l > 0.0 {
            front_min = front_min.min((1.0 - d / l) * 100.0);
        }
    }
    let across_min = level
        .iter()
        .map(|c| across(c))
        .fold(f64::INFINITY, f64::min);
    if front_min.is_finite() {
        out.insert("front_overlap_min_pct".into(), front_min);
    }
    if across_min.is_finite() && spacing_m > 0.0 {
        out.insert(
            "side_overlap_min_pct".into(),
            (1.0 - spacing_m / across_min) * 100.0,
        );
    }
    out.insert("captures".into(), captures.len() as f64);
    out
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::Enu;

    #[test]
    fn the_barolo_survey_reproduces_the_paper_figures() {
        let s = Scenario::barolo();
        let (task, f, grid) = survey_task(&s).unwrap();
        assert!((f["agl_m"] - 150.0).abs() < 10.0, "{}", f["agl_m"]);
        assert!(f["speed_max_mps"] <= 15.0 + 1e-9);
        assert!(f["waypoints"] >= f["waypoints_before_densify"]);
        assert_eq!(grid.len(), f["waypoints_flown"] as usize);
        assert!(grid.len() >= f["waypoints"] as usize);
        assert!(matches!(task.kind, TaskKind::Survey { .. }));
    }

    fn capture(i: u32, east: f64, north: f64) -> Capture {
        // 100 m along (north), 133 m across (east)
        let (a, b) = (66.5, 50.0);
        Capture {
            index: i,
            time_s: i as f64,
            position: Enu::new(east, north, 150.0),
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
            footprint: [
                [east - a, north + b],
                [east + a, north + b],
                [east + a, north - b],
                [east - a, north - b],
            ],
        }
    }

    #[test]
    fn overlaps_from_footprints() {
        let caps: Vec<Capture> = (0..5).map(|i| capture(i, 0.0, 15.0 * i as f64)).collect();
        let field = [
            [-100.0, -100.0],
            [100.0, -100.0],
            [100.0, 100.0],
            [-100.0, 100.0],
        ];
        let o = capture_overlaps(&caps, 40.0, &field);
        assert!((o["front_overlap_min_pct"] - 85.0).abs() < 1e-9);
        assert!((o["side_overlap_min_pct"] - (1.0 - 40.0 / 133.0) * 100.0).abs() < 1e-9);
        assert_eq!(o["captures"], 5.0);
    }
}
