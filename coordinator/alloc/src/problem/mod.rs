//! Internal form of an allocation instance: task end nodes, per-class travel times (a dense
//! table for small instances, direct calls to the model for large ones), route evaluation and
//! insertion/removal deltas shared by the heuristic, the exact solver and the bound.
//!
//! - this module: the instance (tasks, stops, classes, travel times) and route evaluation;
//! - `energy`: the energy side (pass energies, capacities, export);
//! - `moves`: directions, 2-opt, insertion and removal deltas.

mod energy;
mod moves;

use crate::cost::{CostClass, HeadlandCost, Located, Stop, TravelCost};
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::model::{Direction, Task, Vehicle, eligible};
use crate::plan::{Leg, Plan, Route, UnassignedReason, UnassignedTask};
use energy::{EnergyData, energy_data};

/// Dense tables are built when `classes × nodes²` stays under this many entries.
const DENSE_LIMIT: usize = 2_000_000;
/// Relative tolerance of time comparisons.
pub(crate) const EPS: f64 = 1e-9;

/// One leg of an internal route: task index and whether it is driven in reverse.
pub(crate) type Visit = (u32, bool);

#[derive(Debug, Clone)]
pub(crate) struct TaskData {
    /// Index in the caller's task slice.
    pub orig: usize,
    pub len: f64,
    pub fwd: bool,
    pub rev: bool,
    /// Eligible vehicles (capability, requirement and single-task endurance).
    pub eligible: Vec<u32>,
}

pub(crate) struct Problem<'a> {
    pub tasks: Vec<TaskData>,
    pub vehicles: &'a [Vehicle],
    pub(crate) cost: &'a dyn TravelCost,
    pub(crate) stops: Vec<Stop>,
    pub ret: bool,
    class_of: Vec<usize>,
    /// `can[v][t]`.
    can: Vec<Vec<bool>>,
    dense: Option<Vec<f64>>,
    nnodes: usize,
    /// Travel-time calls / lookups performed (for the evaluation budget).
    pub evals: std::cell::Cell<u64>,
    pub(crate) energy: Option<EnergyData>,
    /// The headland model with every stop located once (when the model is one and no dense
    /// table is built).
    fast: Option<(&'a HeadlandCost, Vec<Option<Located>>)>,
}

impl<'a> Problem<'a> {
    /// Build the instance; tasks no vehicle can do, or that exceed every capable vehicle's
    /// endurance on their own, are returned separately.
    pub fn new(
        all_tasks: &'a [Task],
        vehicles: &'a [Vehicle],
        cost: &'a dyn TravelCost,
        ret: bool,
        candidates: &[usize],
    ) -> Result<(Self, Vec<UnassignedTask>), AllocError> {
        Self::new_with_energy(all_tasks, vehicles, cost, ret, candidates, None)
    }

    /// [`Problem::new`] with an energy model: routes must fit in each vehicle's remaining
    /// energy (and time is then not limited separately).
    pub fn new_with_energy(
        all_tasks: &'a [Task],
        vehicles: &'a [Vehicle],
        cost: &'a dyn TravelCost,
        ret: bool,
        candidates: &[usize],
        energy: Option<&EnergyInput>,
    ) -> Result<(Self, Vec<UnassignedTask>), AllocError> {
        let mut classes: Vec<CostClass> = Vec::new();
        let class_of = vehicles
            .iter()
            .map(|v| {
                let k = cost.class_key(v);
                match classes.iter().position(|c| *c == k) {
                    Some(i) => i,
                    None => {
                        classes.push(k);
                        classes.len() - 1
                    }
                }
            })
            .collect();
        let mut p = Problem {
            tasks: Vec::new(),
            vehicles,
            cost,
            stops: Vec::new(),
            ret,
            class_of,
            can: Vec::new(),
            dense: None,
            nnodes: 0,
            evals: std::cell::Cell::new(0),
            energy: None,
            fast: None,
        };
        if let Some(e) = energy {
            e.check()?;
            p.energy = Some(energy_data(all_tasks, vehicles, e)?);
        }
        // Provisional node list: all candidates, so that single-task checks can use `travel`.
        let mut unassigned = Vec::new();
        let mut kept = Vec::new();
        for &i in candidates {
            let t = &all_tasks[i];
            let fwd = t.direction.allows(Direction::Forward);
            let rev = t.direction.allows(Direction::Reverse);
            let capable: Vec<u32> = (0..vehicles.len() as u32)
                .filter(|&v| eligible(&vehicles[v as usize], t))
                .collect();
            if capable.is_empty() {
                unassigned.push(UnassignedTask {
                    task_id: t.id.clone(),
                    reason: UnassignedReason::NoCapableVehicle,
                });
                continue;
            }
            kept.push((i, fwd, rev, capable));
        }
        for (i, fwd, rev, capable) in kept {
            let t = &all_tasks[i];
            p.tasks.push(TaskData {
                orig: i,
                len: t.length_m,
                fwd,
                rev,
                eligible: capable,
            });
            p.stops.push(Stop {
                at: t.entry,
                inter_row: Some(t.inter_row),
            });
            p.stops.push(Stop {
                at: t.exit,
                inter_row: Some(t.inter_row),
            });
        }
        for v in vehicles {
            p.stops.push(Stop {
                at: v.start,
                inter_row: v.start_inter_row,
            });
        }
        p.nnodes = p.stops.len();
        p.build_dense(classes.len())?;
        p.fill_extra();
        p.drop_beyond_endurance(all_tasks, classes.len(), &mut unassigned)?;
        p.fill_extra();
        let nt = p.tasks.len();
        p.can = vec![vec![false; nt]; vehicles.len()];
        for (k, t) in p.tasks.iter().enumerate() {
            for &v in &t.eligible {
                p.can[v as usize][k] = true;
            }
        }
        Ok((p, unassigned))
    }

    /// The single-task endurance filter: each task keeps the vehicles that can do it alone
    /// within endurance and energy; tasks left with none are dropped (and reported).
    fn drop_beyond_endurance(
        &mut self,
        all_tasks: &[Task],
        nclasses: usize,
        unassigned: &mut Vec<UnassignedTask>,
    ) -> Result<(), AllocError> {
        let n = self.tasks.len();
        let mut keep = vec![true; n];
        for (k, keep_k) in keep.iter_mut().enumerate() {
            let elig: Vec<u32> = self.tasks[k]
                .eligible
                .iter()
                .copied()
                .filter(|&v| {
                    let v = v as usize;
                    let t = k as u32;
                    self.dirs(t).any(|r| {
                        let route = [(t, r)];
                        let time = self.route_time(v, &route);
                        time.is_finite() && self.fits(v, &route, time)
                    })
                })
                .collect();
            if elig.is_empty() {
                *keep_k = false;
            }
            self.tasks[k].eligible = elig;
        }
        if keep.iter().any(|k| !k) {
            // Rebuild without the tasks beyond every endurance.
            let mut tasks = Vec::new();
            let mut stops = Vec::new();
            for (k, t) in self.tasks.iter().enumerate() {
                if keep[k] {
                    tasks.push(t.clone());
                    stops.push(self.stops[2 * k]);
                    stops.push(self.stops[2 * k + 1]);
                } else {
                    unassigned.push(UnassignedTask {
                        task_id: all_tasks[t.orig].id.clone(),
                        reason: UnassignedReason::BeyondEveryEndurance,
                    });
                }
            }
            stops.extend_from_slice(&self.stops[2 * n..]);
            self.tasks = tasks;
            self.stops = stops;
            self.nnodes = self.stops.len();
            self.build_dense(nclasses)?;
        }
        Ok(())
    }

    fn build_dense(&mut self, nclasses: usize) -> Result<(), AllocError> {
        let nn = self.nnodes;
        self.dense = None;
        self.fast = None;
        if nclasses.saturating_mul(nn).saturating_mul(nn) > DENSE_LIMIT {
            if let Some(h) = self.cost.as_headland() {
                let loc = self.stops.iter().map(|s| h.locate(s)).collect();
                self.fast = Some((h, loc));
            }
            return Ok(());
        }
        let mut reps = vec![usize::MAX; nclasses];
        for (v, &c) in self.class_of.iter().enumerate() {
            if reps[c] == usize::MAX {
                reps[c] = v;
            }
        }
        let mut table = vec![0.0; nclasses * nn * nn];
        for (c, &rep) in reps.iter().enumerate() {
            let veh = &self.vehicles[rep];
            for a in 0..nn {
                for b in 0..nn {
                    let t = if a == b {
                        0.0
                    } else {
                        self.cost.travel_time(veh, &self.stops[a], &self.stops[b])
                    };
                    if t.is_nan() || t < 0.0 {
                        return Err(AllocError::BadCost(t));
                    }
                    table[(c * nn + a) * nn + b] = t;
                }
            }
        }
        self.dense = Some(table);
        Ok(())
    }

    pub fn n(&self) -> usize {
        self.tasks.len()
    }
    pub fn m(&self) -> usize {
        self.vehicles.len()
    }
    pub fn can(&self, v: usize, t: u32) -> bool {
        self.can[v][t as usize]
    }
    pub fn start(&self, v: usize) -> usize {
        2 * self.tasks.len() + v
    }
    /// Entry and exit nodes of task `t` driven forward (`rev = false`) or in reverse.
    pub fn ends(&self, t: u32, rev: bool) -> (usize, usize) {
        let a = 2 * t as usize;
        if rev { (a + 1, a) } else { (a, a + 1) }
    }
    pub fn dirs(&self, t: u32) -> impl Iterator<Item = bool> + '_ {
        let d = &self.tasks[t as usize];
        [false, true]
            .into_iter()
            .filter(move |&r| if r { d.rev } else { d.fwd })
    }
    pub fn work(&self, v: usize, t: u32) -> f64 {
        self.tasks[t as usize].len / self.vehicles[v].speed_mps
    }
    /// Endurance with a relative tolerance; infinite endurance stays infinite, but an infinite
    /// route time is never feasible (callers check `is_finite`).
    pub fn endurance(&self, v: usize) -> f64 {
        if self.energy.is_some() {
            return f64::INFINITY;
        }
        self.vehicles[v].endurance_s * (1.0 + EPS) + EPS
    }

    #[inline]
    pub fn travel(&self, v: usize, a: usize, b: usize) -> f64 {
        self.evals.set(self.evals.get() + 1);
        match &self.dense {
            Some(t) => t[(self.class_of[v] * self.nnodes + a) * self.nnodes + b],
            None => {
                if a == b {
                    return 0.0;
                }
                let veh = &self.vehicles[v];
                let t = match &self.fast {
                    Some((h, loc)) => {
                        h.length_located(veh.kind, &self.stops[a], loc[a], &self.stops[b], loc[b])
                            / veh.speed_mps
                    }
                    None => self.cost.travel_time(veh, &self.stops[a], &self.stops[b]),
                };
                if t.is_nan() {
                    f64::INFINITY
                } else {
                    t.max(0.0)
                }
            }
        }
    }

    /// Class index of vehicle `v` (vehicles of one class share travel times).
    pub fn class(&self, v: usize) -> usize {
        self.class_of[v]
    }

    /// Completion time of a route (including the return to the start when configured).
    pub fn route_time(&self, v: usize, route: &[Visit]) -> f64 {
        let mut at = self.start(v);
        let mut time = 0.0;
        for &(t, r) in route {
            let (i, o) = self.ends(t, r);
            time += self.travel(v, at, i) + self.work(v, t);
            at = o;
        }
        if self.ret {
            time += self.travel(v, at, self.start(v));
        }
        time
    }

    pub(crate) fn prev_node(&self, v: usize, route: &[Visit], pos: usize) -> usize {
        if pos == 0 {
            self.start(v)
        } else {
            let (t, r) = route[pos - 1];
            self.ends(t, r).1
        }
    }
    pub(crate) fn next_node(&self, v: usize, route: &[Visit], pos: usize) -> Option<usize> {
        if pos < route.len() {
            let (t, r) = route[pos];
            Some(self.ends(t, r).0)
        } else if self.ret {
            Some(self.start(v))
        } else {
            None
        }
    }

    /// Turn internal routes into the caller's plan.
    pub fn to_plan(
        &self,
        all_tasks: &[Task],
        routes: &[Vec<Visit>],
        mut unassigned: Vec<UnassignedTask>,
        evaluations: u64,
    ) -> Plan {
        let mut out = Vec::with_capacity(routes.len());
        let mut makespan: f64 = 0.0;
        let mut total_time = 0.0;
        let mut total_dist = 0.0;
        for (v, route) in routes.iter().enumerate() {
            let mut at = self.start(v);
            let mut time = 0.0;
            let mut legs = Vec::with_capacity(route.len());
            for &(t, r) in route {
                let (i, o) = self.ends(t, r);
                time += self.travel(v, at, i);
                let start_s = time;
                time += self.work(v, t);
                legs.push(Leg {
                    task_id: all_tasks[self.tasks[t as usize].orig].id.clone(),
                    direction: if r {
                        Direction::Reverse
                    } else {
                        Direction::Forward
                    },
                    start_s,
                    end_s: time,
                });
                at = o;
            }
            if self.ret && !route.is_empty() {
                time += self.travel(v, at, self.start(v));
            }
            makespan = makespan.max(time);
            total_time += time;
            let dist = time * self.vehicles[v].speed_mps;
            total_dist += dist;
            out.push(Route {
                vehicle_id: self.vehicles[v].id.clone(),
                legs,
                finish_s: time,
                distance_m: dist,
                energy_j: self.route_energy_j(v, route, time),
                remaining_energy_j: self.energy.as_ref().map(|e| e.remaining_j[v]),
            });
        }
        unassigned.sort_by(|a, b| a.task_id.cmp(&b.task_id));
        Plan {
            routes: out,
            unassigned,
            makespan_s: makespan,
            total_time_s: total_time,
            total_distance_m: total_dist,
            lower_bound_s: None,
            gap: None,
            evaluations,
        }
    }
}
