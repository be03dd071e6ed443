//! Re-allocation of the remaining work when vehicles go offline (or progress changes the
//! picture): done tasks are dropped, partly done tasks are cut to what is left from the last
//! reported progress, tasks in hand by vehicles that are still online stay first in their routes,
//! the surviving routes are kept as a warm start, and the orphaned tasks are inserted and the
//! whole improved by the same search as [`crate::allocate`]. Deterministic for a given seed.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::cost::TravelCost;
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::model::Point;
use crate::model::{Direction, PassDirection, Task, Vehicle, validate};
use crate::plan::Plan;
use crate::problem::{Problem, Visit};
use crate::solve::{
    AllocConfig, Limits, Sol, SolveOptions, TimeBudget, effort_cap, finish, search,
};

/// Last reported progress on a task in hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub task_id: String,
    pub vehicle_id: String,
    /// Metres of the pass already done.
    pub done_m: f64,
    /// Direction being driven; `None` = as in the previous plan.
    #[serde(default)]
    pub direction: Option<Direction>,
}

/// Everything the coordinator knows when it re-plans.
#[derive(Debug, Clone, Copy)]
pub struct ReallocRequest<'a> {
    /// The mission's tasks, as originally allocated.
    pub tasks: &'a [Task],
    /// The whole fleet with current positions (`start`, `start_inter_row`) and remaining
    /// endurance; offline vehicles may be included, they are left out of the new plan.
    pub vehicles: &'a [Vehicle],
    pub previous: &'a Plan,
    /// Ids of completed tasks (a completion wins over a progress report on the same task).
    pub done: &'a BTreeSet<String>,
    pub in_progress: &'a [Progress],
    /// Ids of vehicles gone offline.
    pub offline: &'a BTreeSet<String>,
}

/// The new plan for the remaining work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reallocation {
    /// Routes of the online vehicles only; times count from now.
    pub plan: Plan,
    /// The remaining tasks the plan refers to (partly done ones cut to what is left, same ids).
    pub tasks: Vec<Task>,
    /// Ids of tasks whose vehicle changed from the previous plan (or that it did not assign).
    pub reassigned: Vec<String>,
}

/// What is left of `t` after `done_m` metres driven in direction `dir`.
fn remainder(t: &Task, done_m: f64, dir: Direction) -> Task {
    let len = t.length_m;
    let f = if len > 0.0 {
        (done_m / len).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let mut out = t.clone();
    out.length_m = (len - done_m).max(0.0);
    let [s0, s1] = t.segment.unwrap_or([0.0, len]);
    match dir {
        Direction::Forward => {
            out.entry = t.entry.lerp(t.exit, f);
            out.segment = Some([s0 + f * (s1 - s0), s1]);
        }
        Direction::Reverse => {
            out.exit = t.exit.lerp(t.entry, f);
            out.segment = Some([s0, s1 - f * (s1 - s0)]);
        }
    }
    out
}

/// Re-plan the remaining work among the online vehicles.
pub fn reallocate(
    req: &ReallocRequest<'_>,
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<Reallocation, AllocError> {
    reallocate_inner(req, cost, cfg, &SolveOptions::default()).map(|x| x.0)
}

/// One vehicle as the coordinator knows it at a repair (after a loss, a failure or a rejoin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    pub vehicle_id: String,
    /// Offline vehicles are left out of the new plan (their passes not started are re-planned;
    /// their pass in hand too, from what was done).
    pub online: bool,
    /// Current position, and the inter-row it is in (`None` = in the open).
    pub position: Point,
    #[serde(default)]
    pub inter_row: Option<u32>,
    /// Remaining energy, J; `None` = the vehicle's `endurance_s` read as energy (see
    /// [`EnergyInput::remaining_j`]). Used only when the request has an energy model.
    #[serde(default)]
    pub energy_j: Option<f64>,
    /// The pass it is working on: kept first in its route, in its direction, from the metres
    /// done (so running work is not reshuffled).
    #[serde(default)]
    pub in_hand: Option<Progress>,
}

/// Everything a repair needs.
#[derive(Clone, Copy)]
pub struct RepairRequest<'a> {
    /// The mission's tasks, as originally allocated.
    pub tasks: &'a [Task],
    /// The fleet (kind, capabilities, speed, endurance); positions and energy come from
    /// `states`.
    pub vehicles: &'a [Vehicle],
    /// One per vehicle of `vehicles` that the coordinator knows about (a vehicle without a
    /// state keeps its `start` and counts as online).
    pub states: &'a [VehicleState],
    pub previous: &'a Plan,
    /// Ids of completed tasks.
    pub done: &'a BTreeSet<String>,
    /// The energy model (its `task_grade` in the order of `tasks`, its `remaining_j` ignored:
    /// the states give it).
    pub energy: Option<&'a EnergyInput>,
    /// The search's time budget; when it runs out with passes unplaced, they are placed by the
    /// greedy repair instead ([`Repair::fallback_used`]).
    pub budget: Option<TimeBudget<'a>>,
}

/// The outcome of a repair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repair {
    /// Routes of the online vehicles, times from now; passes nobody can do are in
    /// `plan.unassigned` with the reason (no capable vehicle online, beyond every endurance or
    /// energy, or no room in the fleet).
    pub plan: Plan,
    /// The remaining tasks the plan refers to (partly done ones cut to what is left).
    pub tasks: Vec<Task>,
    /// Tasks whose vehicle changed.
    pub reassigned: Vec<String>,
    /// The plan's makespan, lower bound and gap (also in `plan`), for the report.
    pub makespan_s: f64,
    pub lower_bound_s: Option<f64>,
    pub gap: Option<f64>,
    /// The time budget ran out before the search placed every pass, and the greedy repair did.
    pub fallback_used: bool,
}

/// Re-plan the passes not yet started after a loss, a failure or a rejoin: each online
/// vehicle's pass in hand stays first in its route (position and remaining energy pinned), the
/// rest is searched again within the budget. Deterministic for a seed when no budget is given.
pub fn repair(
    req: &RepairRequest<'_>,
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<Repair, AllocError> {
    validate(req.tasks, req.vehicles)?;
    let mut vehicles = req.vehicles.to_vec();
    let mut offline = BTreeSet::new();
    let mut in_progress = Vec::new();
    let mut remaining_j: Vec<f64> = Vec::new();
    let mut known = BTreeSet::new();
    for st in req.states {
        let Some(v) = vehicles.iter_mut().find(|v| v.id == st.vehicle_id) else {
            return Err(AllocError::UnknownVehicle(st.vehicle_id.clone()));
        };
        if !known.insert(st.vehicle_id.as_str()) {
            return Err(AllocError::InvalidInput(format!(
                "two states for vehicle {}",
                st.vehicle_id
            )));
        }
        if !st.position.is_finite() {
            return Err(AllocError::InvalidVehicle {
                id: st.vehicle_id.clone(),
                reason: "position must be finite".into(),
            });
        }
        v.start = st.position;
        v.start_inter_row = st.inter_row;
        if !st.online {
            offline.insert(st.vehicle_id.clone());
        }
        if let Some(pr) = &st.in_hand {
            if pr.vehicle_id != st.vehicle_id {
                return Err(AllocError::InvalidInput(format!(
                    "vehicle {} reports a pass in hand of {}",
                    st.vehicle_id, pr.vehicle_id
                )));
            }
            in_progress.push(pr.clone());
        }
    }
    let energy = req.energy.map(|e| {
        for (i, v) in vehicles.iter().enumerate() {
            let st = req.states.iter().find(|s| s.vehicle_id == v.id);
            remaining_j.push(
                st.and_then(|s| s.energy_j)
                    .unwrap_or_else(|| e.remaining_of(i, v)),
            );
        }
        EnergyInput {
            model: e.model,
            task_grade: e.task_grade.clone(),
            remaining_j,
        }
    });
    let rq = ReallocRequest {
        tasks: req.tasks,
        vehicles: &vehicles,
        previous: req.previous,
        done: req.done,
        in_progress: &in_progress,
        offline: &offline,
    };
    let opts = SolveOptions {
        energy: energy.as_ref(),
        budget: req.budget,
    };
    let (r, fallback_used) = reallocate_inner(&rq, cost, cfg, &opts)?;
    Ok(Repair {
        makespan_s: r.plan.makespan_s,
        lower_bound_s: r.plan.lower_bound_s,
        gap: r.plan.gap,
        plan: r.plan,
        tasks: r.tasks,
        reassigned: r.reassigned,
        fallback_used,
    })
}

/// [`reallocate`] with options (energy aligned with `req.tasks` and `req.vehicles`); also says
/// whether the greedy fallback placed passes.
fn reallocate_inner(
    req: &ReallocRequest<'_>,
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
    opts: &SolveOptions<'_>,
) -> Result<(Reallocation, bool), AllocError> {
    validate(req.tasks, req.vehicles)?;
    let progress = checked_progress(req)?;
    let (remaining, grades) = remaining_work(req, opts, &progress);
    cost.check(&remaining)?;
    let online: Vec<Vehicle> = req
        .vehicles
        .iter()
        .filter(|v| !req.offline.contains(&v.id))
        .cloned()
        .collect();
    let energy = opts.energy.map(|e| EnergyInput {
        model: e.model,
        task_grade: grades,
        remaining_j: req
            .vehicles
            .iter()
            .enumerate()
            .filter(|(_, v)| !req.offline.contains(&v.id))
            .map(|(i, v)| e.remaining_of(i, v))
            .collect(),
    });
    let all: Vec<usize> = (0..remaining.len()).collect();
    let (p, pre) = Problem::new_with_energy(
        &remaining,
        &online,
        cost,
        cfg.return_to_start,
        &all,
        energy.as_ref(),
    )?;
    let init = warm_start(&p, req, &online, &remaining);
    let limits = Limits::new(&p, effort_cap(&p, cfg), opts.budget);
    let out = search(&p, init, cfg, Some(&remaining), &limits);
    let plan = finish(&p, &remaining, out.sol, pre, cfg, out.bound);
    let mut reassigned = Vec::new();
    for r in &plan.routes {
        for l in &r.legs {
            if previous_leg(req, &l.task_id).map(|x| x.0) != Some(r.vehicle_id.as_str()) {
                reassigned.push(l.task_id.clone());
            }
        }
    }
    reassigned.sort();
    Ok((
        Reallocation {
            plan,
            tasks: remaining,
            reassigned,
        },
        out.fallback_used,
    ))
}

/// The previous plan's vehicle and direction for a task.
fn previous_leg<'r>(req: &'r ReallocRequest<'_>, id: &str) -> Option<(&'r str, Direction)> {
    req.previous.routes.iter().find_map(|r| {
        r.legs
            .iter()
            .find(|l| l.task_id == id)
            .map(|l| (r.vehicle_id.as_str(), l.direction))
    })
}

/// Check that every id in the request is known and every progress report sane; the progress
/// reports by task id.
fn checked_progress<'r>(
    req: &'r ReallocRequest<'_>,
) -> Result<BTreeMap<&'r str, &'r Progress>, AllocError> {
    let task_ix: BTreeSet<&str> = req.tasks.iter().map(|t| t.id.as_str()).collect();
    let veh_ids: BTreeSet<&str> = req.vehicles.iter().map(|v| v.id.as_str()).collect();
    if let Some(id) = req.done.iter().find(|id| !task_ix.contains(id.as_str())) {
        return Err(AllocError::UnknownTask(id.clone()));
    }
    if let Some(id) = req.offline.iter().find(|id| !veh_ids.contains(id.as_str())) {
        return Err(AllocError::UnknownVehicle(id.clone()));
    }
    let mut progress: BTreeMap<&str, &Progress> = BTreeMap::new();
    for pr in req.in_progress {
        if !task_ix.contains(pr.task_id.as_str()) {
            return Err(AllocError::UnknownTask(pr.task_id.clone()));
        }
        if !veh_ids.contains(pr.vehicle_id.as_str()) {
            return Err(AllocError::UnknownVehicle(pr.vehicle_id.clone()));
        }
        if !pr.done_m.is_finite() || pr.done_m < 0.0 {
            return Err(AllocError::InvalidInput(format!(
                "progress of task {} must be finite and non-negative, got {}",
                pr.task_id, pr.done_m
            )));
        }
        if progress.insert(pr.task_id.as_str(), pr).is_some() {
            return Err(AllocError::InvalidInput(format!(
                "two progress reports for task {}",
                pr.task_id
            )));
        }
    }
    for r in &req.previous.routes {
        if !veh_ids.contains(r.vehicle_id.as_str()) {
            return Err(AllocError::UnknownVehicle(r.vehicle_id.clone()));
        }
        if let Some(l) = r
            .legs
            .iter()
            .find(|l| !task_ix.contains(l.task_id.as_str()))
        {
            return Err(AllocError::UnknownTask(l.task_id.clone()));
        }
    }
    Ok(progress)
}

/// The remaining work (tasks in progress cut to what is left), and the grade of each remaining
/// task for the energy model.
fn remaining_work(
    req: &ReallocRequest<'_>,
    opts: &SolveOptions<'_>,
    progress: &BTreeMap<&str, &Progress>,
) -> (Vec<Task>, Vec<f64>) {
    let mut remaining: Vec<Task> = Vec::new();
    let mut grades: Vec<f64> = Vec::new();
    for (k, t) in req.tasks.iter().enumerate() {
        if req.done.contains(&t.id) {
            continue;
        }
        grades.push(
            opts.energy
                .and_then(|e| e.task_grade.get(k).copied())
                .unwrap_or(0.0),
        );
        match progress.get(t.id.as_str()) {
            Some(pr) => {
                let dir = pr
                    .direction
                    .or_else(|| previous_leg(req, &t.id).map(|x| x.1))
                    .unwrap_or(if t.direction.allows(Direction::Forward) {
                        Direction::Forward
                    } else {
                        Direction::Reverse
                    });
                // Progress at or past the end leaves a zero-length task: its completion is
                // still allocated and reported, never dropped.
                let mut cut = remainder(t, pr.done_m.min(t.length_m), dir);
                if !req.offline.contains(&pr.vehicle_id) {
                    // The vehicle carries on in the direction it is driving.
                    cut.direction = match dir {
                        Direction::Forward => PassDirection::Forward,
                        Direction::Reverse => PassDirection::Reverse,
                    };
                }
                remaining.push(cut);
            }
            None => remaining.push(t.clone()),
        }
    }
    (remaining, grades)
}

/// The warm start: each online vehicle's task in hand pinned first, then its previous route's
/// remaining tasks, trimmed to its endurance; everything else unassigned.
fn warm_start(
    p: &Problem<'_>,
    req: &ReallocRequest<'_>,
    online: &[Vehicle],
    remaining: &[Task],
) -> Sol {
    let internal: BTreeMap<&str, u32> = p
        .tasks
        .iter()
        .enumerate()
        .map(|(k, d)| (remaining[d.orig].id.as_str(), k as u32))
        .collect();
    let mut init = Sol::empty(p);
    let mut claimed = vec![false; p.n()];
    let visit = |k: u32, d: Direction| -> Visit {
        let rev = d == Direction::Reverse;
        let ok = p.dirs(k).any(|r| r == rev);
        (k, if ok { rev } else { !rev })
    };
    for (v, veh) in online.iter().enumerate() {
        for pr in req.in_progress.iter().filter(|pr| pr.vehicle_id == veh.id) {
            if let Some(&k) = internal.get(pr.task_id.as_str())
                && p.can(v, k)
                && !claimed[k as usize]
            {
                let d = pr
                    .direction
                    .or_else(|| previous_leg(req, &pr.task_id).map(|x| x.1))
                    .unwrap_or(Direction::Forward);
                init.routes[v].push(visit(k, d));
                init.pinned[v] = init.routes[v].len();
                claimed[k as usize] = true;
            }
        }
    }
    for (v, veh) in online.iter().enumerate() {
        if let Some(r) = req.previous.route(&veh.id) {
            for l in &r.legs {
                if let Some(&k) = internal.get(l.task_id.as_str())
                    && p.can(v, k)
                    && !claimed[k as usize]
                {
                    init.routes[v].push(visit(k, l.direction));
                    claimed[k as usize] = true;
                }
            }
        }
        // Trim to the remaining endurance (unpinning the task in hand if even that does not fit).
        while !init.routes[v].is_empty()
            && !p.fits(v, &init.routes[v], p.route_time(v, &init.routes[v]))
        {
            if let Some((k, _)) = init.routes[v].pop() {
                claimed[k as usize] = false;
            }
            init.pinned[v] = init.pinned[v].min(init.routes[v].len());
        }
        init.time[v] = p.route_time(v, &init.routes[v]);
    }
    init.unassigned = (0..p.n() as u32)
        .filter(|&k| !claimed[k as usize])
        .collect();
    init
}
