//! Phases 3 and 4 on the coordinator's side, as pure functions: the passes of the map with the
//! work the mission asks along each inter-row and the vehicles the map's terrain allows there,
//! their allocation among the in-field vehicles by kind and implements, and the estimated work a
//! pass is for a vehicle (what hand-overs are weighed by).

use std::collections::{BTreeMap, BTreeSet};

use vigna_alloc::{AllocConfig, HeadlandCost, InterRowLine, Plan, Point, UnassignedReason};
use vigna_domain::task::{Direction, Requirement, WorkKind};
use vigna_domain::{AgentId, Task, TaskId, TaskKind, VehicleKind, VineyardMap};

/// An in-field vehicle's working speed along the rows (m/s) and its endurance on a full
/// battery (s): DiSAFA about 1 m/s and 8 h, Q4T 3 m/s and 20 min. `None` for the fixed-wing.
pub fn field_speed_endurance(kind: VehicleKind) -> Option<(f64, f64)> {
    match kind {
        VehicleKind::Ugv4ws => Some((1.0, 8.0 * 3600.0)),
        VehicleKind::Quadrotor => Some((3.0, 20.0 * 60.0)),
        VehicleKind::FixedWing => None,
    }
}

/// The steepest terrain a UGV works on, as rise over run (0.35 is a 35 % grade, about 19.3°):
/// a pass along an inter-row steeper than this anywhere is the aircraft's. **Our assumption**:
/// the paper (PAPER-FACTS.md, case-study-vineyard.txt) gives the DiSAFA no slope limit, only that
/// it works "vineyards on sloped terrains" with a no-slip wheel-speed law; 35 % is a common rating
/// for small wheeled vineyard robots, and the built-in Barolo hill (0.13 east, 0.14 north, small
/// bumps: about 0.2 at most) stays under it.
pub const UGV_SLOPE_LIMIT: f64 = 0.35;

/// The work a vehicle of `kind` has the implements for when the fleet file does not say: a UGV
/// scouts and carries the sprayer, a quadrotor scouts, the survey aircraft does no passes.
pub fn default_capabilities(kind: VehicleKind) -> BTreeSet<WorkKind> {
    match kind {
        VehicleKind::Ugv4ws => [WorkKind::Scouting, WorkKind::Spraying].into(),
        VehicleKind::Quadrotor => [WorkKind::Scouting].into(),
        VehicleKind::FixedWing => BTreeSet::new(),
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

/// How far apart the terrain's slope is sampled along an inter-row (m).
const SLOPE_SAMPLE_STEP_M: f64 = 2.0;

/// The terrain's slope (the magnitude of the map terrain's gradient, rise over run: along the
/// row and across it) every [`SLOPE_SAMPLE_STEP_M`] along `line`, by central differences over
/// a terrain cell (at least a metre). Empty when the map has no terrain.
pub fn slopes_along(map: &VineyardMap, line: &[[f64; 2]]) -> Vec<f64> {
    let length = vigna_domain::map::polyline_length(line);
    let n = ((length / SLOPE_SAMPLE_STEP_M).ceil() as usize).clamp(2, 10_000);
    let Some(points) = vigna_domain::map::resample(line, n) else {
        return Vec::new();
    };
    let cell = map.terrain.cell_m;
    let h = if cell.is_finite() && cell > 1.0 {
        cell
    } else {
        1.0
    };
    let t = &map.terrain;
    points
        .iter()
        .filter_map(|&[e, n]| {
            let de = (t.height(e + h, n)? - t.height(e - h, n)?) / (2.0 * h);
            let dn = (t.height(e, n + h)? - t.height(e, n - h)?) / (2.0 * h);
            Some(de.hypot(dn))
        })
        .filter(|s| s.is_finite())
        .collect()
}

/// Which vehicles may do a pass of `work` over terrain with these `slopes`: spraying needs a UGV
/// (the heavy implement), a stretch steeper than [`UGV_SLOPE_LIMIT`] needs an aircraft, and
/// spraying on such a stretch nobody can do.
pub fn pass_requirement(
    work: WorkKind,
    slopes: &[f64],
) -> Result<vigna_alloc::Requirement, String> {
    vigna_alloc::requirement_from_slopes(work == WorkKind::Spraying, slopes, UGV_SLOPE_LIMIT)
        .map_err(|e| e.to_string())
}

/// A pass's requirement as a task carries it; `None` for one nobody may do (it is never handed
/// out).
pub fn task_requirement(r: vigna_alloc::Requirement) -> Option<Requirement> {
    match r {
        vigna_alloc::Requirement::UgvOnly => Some(Requirement::UgvOnly),
        vigna_alloc::Requirement::UavOnly => Some(Requirement::UavOnly),
        vigna_alloc::Requirement::Either => Some(Requirement::Either),
        vigna_alloc::Requirement::Nobody => None,
    }
}

/// The name of a requirement in the status and `report.json`.
pub fn requirement_name(r: vigna_alloc::Requirement) -> &'static str {
    match r {
        vigna_alloc::Requirement::UgvOnly => "ugv_only",
        vigna_alloc::Requirement::UavOnly => "uav_only",
        vigna_alloc::Requirement::Either => "either",
        vigna_alloc::Requirement::Nobody => "nobody",
    }
}

/// The name of a reason a pass is unassignable in the status and `report.json`.
pub fn unassigned_reason_name(r: UnassignedReason) -> &'static str {
    match r {
        UnassignedReason::NoCapableVehicle => "no_capable_vehicle",
        UnassignedReason::BeyondEveryEndurance => "beyond_every_endurance",
        UnassignedReason::FleetCapacityExhausted => "fleet_capacity_exhausted",
    }
}

fn alloc_work(w: WorkKind) -> vigna_alloc::WorkKind {
    match w {
        WorkKind::Scouting => vigna_alloc::WorkKind::Scouting,
        WorkKind::Spraying => vigna_alloc::WorkKind::Spraying,
    }
}

/// The allocation phase's notes (in the mission status) that carry one pass each:
/// `pass.TASK` = `work=W requirement=R vehicle=V` (`vehicle=-` when unassigned).
pub const PASS_NOTE_PREFIX: &str = "pass.";
/// The notes that carry an unassignable pass each: `unassignable.TASK` = its reason.
pub const UNASSIGNABLE_NOTE_PREFIX: &str = "unassignable.";

/// The `key=value` fields of a [`PASS_NOTE_PREFIX`] note.
pub fn pass_note_fields(note: &str) -> Vec<(&str, &str)> {
    note.split_whitespace()
        .filter_map(|f| f.split_once('='))
        .collect()
}

/// One in-field vehicle as the allocator sees it.
#[derive(Debug, Clone)]
pub struct FieldVehicle {
    pub id: AgentId,
    pub kind: VehicleKind,
    /// The work it has the implements for.
    pub capabilities: BTreeSet<WorkKind>,
    pub position: [f64; 2],
    /// Remaining battery, 0 to 1.
    pub battery: f64,
}

/// One pass of the map as planned: its work, who may do it and who got it.
#[derive(Debug, Clone, PartialEq)]
pub struct PassPlan {
    pub task: TaskId,
    pub inter_row: u32,
    pub work: WorkKind,
    pub requirement: vigna_alloc::Requirement,
    /// The steepest terrain slope along it (rise over run; 0 without terrain).
    pub slope_max: f64,
    /// The vehicle the plan gives it to; `None` when it is unassignable.
    pub vehicle: Option<AgentId>,
    /// Why it is in no route.
    pub unassignable: Option<UnassignedReason>,
}

impl PassPlan {
    /// Its note in the allocation phase (see [`PASS_NOTE_PREFIX`]).
    pub fn note(&self) -> (String, String) {
        (
            format!("{PASS_NOTE_PREFIX}{}", self.task),
            format!(
                "work={} requirement={} vehicle={}",
                self.work,
                requirement_name(self.requirement),
                self.vehicle.as_ref().map_or("-", |v| v.as_str())
            ),
        )
    }
}

/// What [`allocate_passes`] planned.
#[derive(Debug, Clone)]
pub struct Allocation {
    /// The passes to hand out (those in a route), in inter-row order.
    pub tasks: Vec<Task>,
    /// Every pass of the map, in inter-row order, with its assignment or why it has none.
    pub passes: Vec<PassPlan>,
    pub plan: Plan,
    pub figures: BTreeMap<String, f64>,
    /// The work list's inter-rows the map does not have (ignored).
    pub warnings: Vec<String>,
}

/// The passes of the map (one per inter-row, doing the work `work` names for it, scouting when
/// it names none, with the requirement that work and the terrain's slope along it give) and their
/// allocation among `vehicles` by kind and capabilities. Passes nobody online can do, or nobody's
/// endurance covers, are in [`Allocation::passes`] as unassignable and not in its tasks.
pub fn allocate_passes(
    map: &VineyardMap,
    vehicles: &[FieldVehicle],
    work: &BTreeMap<u32, WorkKind>,
    seed: u64,
) -> Result<Allocation, String> {
    let n = map.inter_row_count();
    if n == 0 {
        return Err(format!(
            "the map (version {}) has fewer than two rows: nothing to allocate",
            map.version
        ));
    }
    let warnings: Vec<String> = work
        .iter()
        .filter(|&(&i, _)| i >= n)
        .map(|(i, w)| {
            format!(
                "the work list's {w} of inter-row {i} ignored: the map (version {}) has \
                 inter-rows 0 to {}",
                map.version,
                n - 1
            )
        })
        .collect();
    let mut tasks = Vec::new();
    let mut passes = Vec::new();
    let mut alloc_tasks = Vec::new();
    let mut lines = Vec::new();
    for i in 0..n {
        let line = map
            .inter_row_line(i, Direction::Forward)
            .map_err(|e| e.to_string())?;
        let (a, b) = (line[0], line[line.len() - 1]);
        let id = TaskId::new(format!("pass-{i:02}")).map_err(|e| e.to_string())?;
        let work = work.get(&i).copied().unwrap_or(WorkKind::Scouting);
        let slopes = slopes_along(map, &line);
        let requirement = pass_requirement(work, &slopes)?;
        if let Some(req) = task_requirement(requirement) {
            tasks.push(Task {
                id: id.clone(),
                kind: TaskKind::Pass {
                    inter_row: i,
                    direction: Direction::Forward,
                    work,
                    segment: None,
                },
                requirement: req,
            });
        }
        passes.push(PassPlan {
            task: id.clone(),
            inter_row: i,
            work,
            requirement,
            slope_max: slopes.iter().copied().fold(0.0, f64::max),
            vehicle: None,
            unassignable: None,
        });
        alloc_tasks.push(vigna_alloc::Task {
            id: id.as_str().to_owned(),
            inter_row: i,
            segment: None,
            work: alloc_work(work),
            direction: vigna_alloc::PassDirection::Either,
            length_m: vigna_domain::map::polyline_length(&line),
            entry: Point::new(a[0], a[1]),
            exit: Point::new(b[0], b[1]),
            requirement,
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
                capabilities: v.capabilities.iter().copied().map(alloc_work).collect(),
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
    // the chosen direction and vehicle of every pass; the unassignable ones are not handed out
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
            if let Some(p) = passes.iter_mut().find(|p| p.task.as_str() == leg.task_id) {
                p.vehicle = AgentId::new(&route.vehicle_id).ok();
            }
        }
    }
    for u in &plan.unassigned {
        if let Some(p) = passes.iter_mut().find(|p| p.task.as_str() == u.task_id) {
            p.unassignable = Some(u.reason);
        }
    }
    tasks.retain(|t| plan.assignment(t.id.as_str()).is_some());
    let mut figures = BTreeMap::new();
    figures.insert("tasks".into(), passes.len() as f64);
    figures.insert("vehicles".into(), alloc_vehicles.len() as f64);
    figures.insert("makespan_s".into(), plan.makespan_s);
    figures.insert("total_distance_m".into(), plan.total_distance_m);
    figures.insert("unassigned".into(), plan.unassigned.len() as f64);
    figures.insert(
        "slope_max".into(),
        passes.iter().map(|p| p.slope_max).fold(0.0, f64::max),
    );
    figures.insert("ugv_slope_limit".into(), UGV_SLOPE_LIMIT);
    for w in WorkKind::ALL {
        let count = passes.iter().filter(|p| p.work == w).count();
        figures.insert(format!("{w}_passes"), count as f64);
    }
    for r in [
        vigna_alloc::Requirement::UgvOnly,
        vigna_alloc::Requirement::UavOnly,
        vigna_alloc::Requirement::Either,
        vigna_alloc::Requirement::Nobody,
    ] {
        let count = passes.iter().filter(|p| p.requirement == r).count();
        figures.insert(format!("{}_passes", requirement_name(r)), count as f64);
    }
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
    Ok(Allocation {
        tasks,
        passes,
        plan,
        figures,
        warnings,
    })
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
    use vigna_domain::GeoPoint;
    use vigna_domain::map::{MapSource, MappedRow, Mesh, TerrainGrid};

    /// Five rows 60 m long running east, 2.5 m apart (four inter-rows, centred 1.25 m, 3.75 m,
    /// 6.25 m and 8.75 m north), on a 10 % slope to the north, with a 60 % ramp to the east
    /// 20 to 30 m along inter-row 2 only (the grid's nodes 6 m north).
    fn map_with_one_steep_inter_row() -> VineyardMap {
        let (cols, rows) = (71u32, 21u32);
        let origin = [-5.0, -5.0];
        let mut heights = Vec::new();
        for j in 0..rows {
            for i in 0..cols {
                let (e, n) = (origin[0] + f64::from(i), origin[1] + f64::from(j));
                let ramp = if (5.5..=6.9).contains(&n) {
                    0.6 * (e - 20.0).clamp(0.0, 10.0)
                } else {
                    0.0
                };
                heights.push((100.0 + 0.1 * n + ramp) as f32);
            }
        }
        let row = |k: u32| {
            let n = 2.5 * f64::from(k);
            MappedRow {
                index: k,
                centerline: vec![[0.0, n], [60.0, n]],
                ends: [[0.0, n], [60.0, n]],
                width_m: 0.6,
                height_m: 1.8,
                mesh: Mesh::default(),
            }
        };
        VineyardMap {
            version: 2,
            source: MapSource::PointCloud,
            origin: GeoPoint::new(44.6, 7.9, 100.0),
            boundary: vec![[-5.0, -5.0], [65.0, -5.0], [65.0, 15.0], [-5.0, 15.0]],
            terrain: TerrainGrid {
                origin,
                cell_m: 1.0,
                cols,
                rows,
                heights,
            },
            rows: (0..5).map(row).collect(),
            virtual_obstacles: vec![],
            turning_areas: vec![],
            grid: None,
        }
    }

    fn vehicle(id: &str, kind: VehicleKind, north: f64) -> FieldVehicle {
        FieldVehicle {
            id: AgentId::new(id).unwrap(),
            kind,
            capabilities: default_capabilities(kind),
            position: [-3.0, north],
            battery: 1.0,
        }
    }

    fn pass<'a>(a: &'a Allocation, task: &str) -> &'a PassPlan {
        a.passes.iter().find(|p| p.task.as_str() == task).unwrap()
    }

    #[test]
    fn the_requirement_comes_from_the_work_and_the_slope() {
        use vigna_alloc::Requirement as R;
        let gentle = [0.1, 0.2, UGV_SLOPE_LIMIT];
        let steep = [0.1, UGV_SLOPE_LIMIT + 0.01];
        assert_eq!(pass_requirement(WorkKind::Scouting, &gentle), Ok(R::Either));
        assert_eq!(
            pass_requirement(WorkKind::Spraying, &gentle),
            Ok(R::UgvOnly)
        );
        assert_eq!(pass_requirement(WorkKind::Scouting, &steep), Ok(R::UavOnly));
        assert_eq!(pass_requirement(WorkKind::Spraying, &steep), Ok(R::Nobody));
        // no terrain known: nothing is steep
        assert_eq!(pass_requirement(WorkKind::Spraying, &[]), Ok(R::UgvOnly));
        assert_eq!(task_requirement(R::Nobody), None);
        assert_eq!(task_requirement(R::UgvOnly), Some(Requirement::UgvOnly));
        // the per-kind implements: a UGV scouts and sprays, a quadrotor only scouts
        assert!(default_capabilities(VehicleKind::Ugv4ws).contains(&WorkKind::Spraying));
        assert_eq!(
            default_capabilities(VehicleKind::Quadrotor),
            [WorkKind::Scouting].into()
        );
        assert!(default_capabilities(VehicleKind::FixedWing).is_empty());
    }

    #[test]
    fn the_slope_is_read_from_the_map_terrain_along_each_inter_row() {
        let map = map_with_one_steep_inter_row();
        let line = |i| map.inter_row_line(i, Direction::Forward).unwrap();
        for i in [0, 1, 3] {
            let max = slopes_along(&map, &line(i)).into_iter().fold(0.0, f64::max);
            assert!((max - 0.1).abs() < 0.01, "inter-row {i}: {max}");
        }
        let s = slopes_along(&map, &line(2));
        assert!(s.len() >= 30, "{} samples", s.len());
        assert!(s.iter().any(|&x| x > UGV_SLOPE_LIMIT), "{s:?}");
        // a map without terrain has no slope samples
        let mut flat = map.clone();
        flat.terrain.heights.clear();
        assert!(slopes_along(&flat, &line(2)).is_empty());
    }

    #[test]
    fn a_steep_inter_row_is_the_aircraft_s_and_spraying_there_is_unassignable() {
        let map = map_with_one_steep_inter_row();
        let fleet = [
            vehicle("ugv-1", VehicleKind::Ugv4ws, 0.0),
            vehicle("quad-1", VehicleKind::Quadrotor, 3.0),
        ];
        use vigna_alloc::Requirement as R;
        // scouting everywhere: the steep inter-row goes to the quadrotor
        let a = allocate_passes(&map, &fleet, &BTreeMap::new(), 7).unwrap();
        assert_eq!(pass(&a, "pass-02").requirement, R::UavOnly);
        assert_eq!(
            pass(&a, "pass-02").vehicle.as_ref().unwrap().as_str(),
            "quad-1"
        );
        assert_eq!(pass(&a, "pass-00").requirement, R::Either);
        assert_eq!(a.tasks.len(), 4);
        assert!(a.figures["slope_max"] > UGV_SLOPE_LIMIT);
        // spraying on 1 and 2: 1 is the UGV's, 2 nobody's (reported, not handed out)
        let work = [(1, WorkKind::Spraying), (2, WorkKind::Spraying)].into();
        let a = allocate_passes(&map, &fleet, &work, 7).unwrap();
        assert_eq!(pass(&a, "pass-01").requirement, R::UgvOnly);
        assert_eq!(
            pass(&a, "pass-01").vehicle.as_ref().unwrap().as_str(),
            "ugv-1"
        );
        let steep = pass(&a, "pass-02");
        assert_eq!(
            (steep.work, steep.requirement, steep.vehicle.as_ref()),
            (WorkKind::Spraying, R::Nobody, None)
        );
        assert_eq!(steep.unassignable, Some(UnassignedReason::NoCapableVehicle));
        assert!(a.tasks.iter().all(|t| t.id.as_str() != "pass-02"));
        assert_eq!(a.tasks.len(), 3);
        assert_eq!(a.figures["unassigned"], 1.0);
        assert_eq!(a.figures["nobody_passes"], 1.0);
        assert_eq!(a.figures["tasks"], 4.0);
        let (key, note) = steep.note();
        assert_eq!(key, "pass.pass-02");
        assert_eq!(
            pass_note_fields(&note),
            [
                ("work", "spraying"),
                ("requirement", "nobody"),
                ("vehicle", "-")
            ]
        );
        // every pass handed out went to a vehicle of a kind and with the implement for it
        for t in &a.tasks {
            let p = pass(&a, t.id.as_str());
            let v = fleet
                .iter()
                .find(|v| Some(&v.id) == p.vehicle.as_ref())
                .unwrap();
            assert!(v.capabilities.contains(&p.work), "{p:?}");
            assert!(
                crate::handover::capable(Some(t.requirement), v.kind),
                "{p:?} to {v:?}"
            );
        }
    }

    #[test]
    fn spraying_with_no_ugv_online_is_unassignable_and_the_rest_is_flown() {
        let map = map_with_one_steep_inter_row();
        let quads = [
            vehicle("quad-1", VehicleKind::Quadrotor, 0.0),
            vehicle("quad-2", VehicleKind::Quadrotor, 3.0),
        ];
        let work = [(0, WorkKind::Spraying), (9, WorkKind::Spraying)].into();
        let a = allocate_passes(&map, &quads, &work, 7).unwrap();
        let p = pass(&a, "pass-00");
        assert_eq!(
            (p.requirement, p.unassignable),
            (
                vigna_alloc::Requirement::UgvOnly,
                Some(UnassignedReason::NoCapableVehicle)
            )
        );
        assert_eq!(a.tasks.len(), 3);
        // the work list's inter-row 9 is beyond the map's four: a warning naming both
        assert_eq!(a.warnings.len(), 1);
        assert!(
            a.warnings[0].contains("inter-row 9") && a.warnings[0].contains("0 to 3"),
            "{:?}",
            a.warnings
        );
        // a UGV whose fleet file lists no sprayer cannot take it either
        let mut ugv = vehicle("ugv-1", VehicleKind::Ugv4ws, 0.0);
        ugv.capabilities = [WorkKind::Scouting].into();
        let a = allocate_passes(&map, &[ugv], &work, 7).unwrap();
        assert_eq!(
            pass(&a, "pass-00").unassignable,
            Some(UnassignedReason::NoCapableVehicle)
        );
    }
}
