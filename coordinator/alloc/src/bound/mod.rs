//! Lower bound on the optimal makespan, used to report the gap on instances too large for the
//! exact solver.
//!
//! Four valid bounds, the largest is reported:
//! 1. the longest single task: for every task, the fastest capable vehicle still has to go from
//!    its start to the task, do it, and (when routes return) come back;
//! 2. a load bound per capability class: for any set `U` of vehicles, the tasks that only vehicles
//!    in `U` can do must be shared among them, and each such task costs at least its work time
//!    plus its cheapest possible inbound travel (from any other task's exit or the vehicle's start),
//!    so `makespan ≥ Σ_{t: E(t) ⊆ U} min_{v ∈ E(t)} (work_v(t) + in_v(t)) / |U|`. Every route's
//!    time is the sum of its inbound legs, its work and its return, so this is a relaxation.
//!    With unequal speeds the same argument in distance units is tighter: with
//!    `a(t) = min_{v ∈ E(t)} s_v c_v(t)`, every vehicle has `s_v · time_v ≥ Σ_{t on v} a(t)`, so
//!    `makespan ≥ Σ_{t: E(t) ⊆ U} a(t) / Σ_{v ∈ U} s_v` (valid for any cost model).
//!    `U` ranges over the distinct capable sets `E(t)` and their unions (all of them when there are
//!    at most 12 distinct sets). This is the notes' `max(longest task, total work / vehicles)` per
//!    class, tightened by the inbound travel;
//! 3. the corridor cover (`corridor`): in a corridor model the passes only a vehicle set can do
//!    must be reached from a row end by that set;
//! 4. the row cover (`rows`): both kinds at once, each row's passes covered by the kinds' dips
//!    and traversals, every entry into a row paying a headland turn, a multiplier trading one
//!    kind's metres against the other's (199.0 s on the 2000 x 100 bench against 182.3 s for 3).

mod corridor;
mod inbound;
mod rows;

use serde::{Deserialize, Serialize};

use crate::config::AllocConfig;
use crate::cost::TravelCost;
use crate::error::AllocError;
use crate::model::{Task, Vehicle, validate};
use crate::problem::Problem;
use corridor::CorridorData;
use inbound::min_inbound;

/// A lower bound on the optimal makespan and its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LowerBound {
    /// The largest of the four bounds.
    pub value_s: f64,
    /// Bound 1: the longest single task (start, work, return) on its best vehicle.
    pub longest_single_s: f64,
    /// Bound 2: the largest per-class load bound.
    pub class_load_s: f64,
    /// The vehicle class that gives bound 2.
    pub binding_vehicles: Vec<String>,
    /// Bound 3, the corridor cover (0 when the cost model has no corridors).
    #[serde(default)]
    pub corridor_s: f64,
    /// The vehicle class that gives bound 3.
    #[serde(default)]
    pub corridor_vehicles: Vec<String>,
    /// Bound 4, the row cover of both kinds with the headland turns (0 when the cost model has
    /// no corridors; see `bound/rows.rs`).
    #[serde(default)]
    pub row_cover_s: f64,
}

/// Lower bound on the makespan for doing every task that some vehicle could do on its own.
pub fn lower_bound(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<LowerBound, AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, _) = Problem::new(tasks, vehicles, cost, cfg.return_to_start, &all)?;
    let idx: Vec<u32> = (0..p.n() as u32).collect();
    Ok(bound_for(&p, &idx))
}

/// Bound for the subset `tasks` of the problem's tasks.
pub(crate) fn bound_for(p: &Problem<'_>, tasks: &[u32]) -> LowerBound {
    let m = p.m();
    if tasks.is_empty() || m == 0 {
        return LowerBound {
            value_s: 0.0,
            longest_single_s: 0.0,
            class_load_s: 0.0,
            binding_vehicles: Vec::new(),
            corridor_s: 0.0,
            corridor_vehicles: Vec::new(),
            row_cover_s: 0.0,
        };
    }
    let (longest, classes) = per_task(p, tasks);
    let words = m.div_ceil(64);
    let sets: Vec<Vec<u64>> = classes.iter().map(|(e, _, _)| bits(words, e)).collect();
    let unions = vehicle_sets(&sets, words);
    let corridor = p
        .cost
        .corridors()
        .map(|rows| CorridorData::new(p, rows, tasks));
    let mut corridor_best: (f64, Vec<u64>) = (0.0, Vec::new());
    let mut class_load: f64 = 0.0;
    let mut binding = Vec::new();
    for u in &unions {
        let member = |v: usize| u[v / 64] & (1 << (v % 64)) != 0;
        if let Some(cd) = &corridor {
            let inside_u = |t: u32| {
                p.tasks[t as usize]
                    .eligible
                    .iter()
                    .all(|&v| member(v as usize))
            };
            let members: Vec<usize> = (0..m).filter(|&v| member(v)).collect();
            let lb = cd.bound(p, &members, inside_u);
            if lb > corridor_best.0 {
                corridor_best = (lb, u.clone());
            }
        }
        let size: u32 = u.iter().map(|w| w.count_ones()).sum();
        if size == 0 {
            continue;
        }
        let speed: f64 = (0..m)
            .filter(|&v| member(v))
            .map(|v| p.vehicles[v].speed_mps)
            .sum();
        let inside = || {
            sets.iter()
                .zip(&classes)
                .filter(|(s, _)| s.iter().zip(u).all(|(a, b)| a & !b == 0))
        };
        let load: f64 = inside().map(|(_, c)| c.1).sum();
        let metres: f64 = inside().map(|(_, c)| c.2).sum();
        let lb = (load / f64::from(size)).max(metres / speed);
        if lb > class_load {
            class_load = lb;
            binding = u.clone();
        }
    }
    let row_cover = p
        .cost
        .corridors()
        .map_or(0.0, |rows| rows::row_cover_bound(p, rows, tasks).value_s);
    let ids_of = |set: &[u64]| -> Vec<String> {
        (0..m)
            .filter(|&v| set.get(v / 64).is_some_and(|w| w & (1 << (v % 64)) != 0))
            .map(|v| p.vehicles[v].id.clone())
            .collect()
    };
    LowerBound {
        value_s: longest.max(class_load).max(corridor_best.0).max(row_cover),
        longest_single_s: longest,
        class_load_s: class_load,
        binding_vehicles: ids_of(&binding),
        corridor_s: corridor_best.0,
        corridor_vehicles: ids_of(&corridor_best.1),
        row_cover_s: row_cover,
    }
}

/// A capable set, its summed cheapest cost (s) and its summed cheapest cost × speed (m).
type Class = (Vec<u32>, f64, f64);

/// The longest single task (bound 1), and per distinct capable set the summed cheapest cost of
/// its tasks (work plus cheapest inbound travel), in seconds and in metres.
fn per_task(p: &Problem<'_>, tasks: &[u32]) -> (f64, Vec<Class>) {
    let m = p.m();
    // Cheapest inbound travel from another task's exit, per class.
    let nclasses = (0..m).map(|v| p.class(v)).max().map_or(0, |c| c + 1);
    let mut from_tasks = vec![Vec::new(); nclasses];
    for (c, slot) in from_tasks.iter_mut().enumerate() {
        if let Some(rep) = (0..m).find(|&v| p.class(v) == c) {
            *slot = min_inbound(p, rep, tasks);
        }
    }
    let mut longest: f64 = 0.0;
    let mut classes: Vec<Class> = Vec::new();
    for (k, &t) in tasks.iter().enumerate() {
        let d = &p.tasks[t as usize];
        let mut single = f64::INFINITY;
        let mut w = f64::INFINITY;
        let mut a = f64::INFINITY;
        for &v in &d.eligible {
            let v = v as usize;
            let s = p.start(v);
            for rev in p.dirs(t) {
                let (i, o) = p.ends(t, rev);
                let go = p.travel(v, s, i);
                let back = if p.ret { p.travel(v, o, s) } else { 0.0 };
                single = single.min(go + p.work(v, t) + back);
                let c = go.min(from_tasks[p.class(v)][k]) + p.work(v, t);
                w = w.min(c);
                a = a.min(c * p.vehicles[v].speed_mps);
            }
        }
        longest = longest.max(single);
        match classes.iter_mut().find(|(e, _, _)| *e == d.eligible) {
            Some(c) => {
                c.1 += w;
                c.2 += a;
            }
            None => classes.push((d.eligible.clone(), w, a)),
        }
    }
    (longest, classes)
}

/// A vehicle set as a bit set of `words` 64-bit words.
fn bits(words: usize, set: &[u32]) -> Vec<u64> {
    let mut b = vec![0u64; words];
    for &v in set {
        b[v as usize / 64] |= 1 << (v % 64);
    }
    b
}

/// Candidate vehicle sets: every union of the distinct capable sets when there are at most 12,
/// else each set and the union of all.
fn vehicle_sets(sets: &[Vec<u64>], words: usize) -> Vec<Vec<u64>> {
    let k = sets.len();
    let union_of = |pick: &dyn Fn(usize) -> bool| {
        let mut u = vec![0u64; words];
        for (i, s) in sets.iter().enumerate() {
            if pick(i) {
                for (a, b) in u.iter_mut().zip(s) {
                    *a |= b;
                }
            }
        }
        u
    };
    if k <= 12 {
        (1u32..(1 << k))
            .map(|mask| union_of(&|i| mask & (1 << i) != 0))
            .collect()
    } else {
        let mut out = sets.to_vec();
        out.push(union_of(&|_| true));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::{HeadlandCost, StraightLine};
    use crate::model::{PassDirection, Point, Requirement, VehicleKind, WorkKind};

    fn veh(id: &str, kind: VehicleKind, x: f64) -> Vehicle {
        Vehicle {
            id: id.into(),
            kind,
            capabilities: [WorkKind::Scouting, WorkKind::Spraying].into(),
            speed_mps: 1.0,
            endurance_s: f64::INFINITY,
            start: Point::new(x, -5.0),
            start_inter_row: None,
        }
    }

    fn pass(i: u32, req: Requirement) -> Task {
        let x = 2.5 * f64::from(i);
        Task {
            id: format!("p{i}"),
            inter_row: i,
            segment: None,
            work: WorkKind::Scouting,
            direction: PassDirection::Either,
            length_m: 100.0,
            entry: Point::new(x, 0.0),
            exit: Point::new(x, 100.0),
            requirement: req,
        }
    }

    #[test]
    fn work_bound_on_known_instance() {
        // Four 100 m passes, two vehicles at 1 m/s: the load bound is at least 200 s of work.
        let tasks: Vec<Task> = (0..4).map(|i| pass(i, Requirement::Either)).collect();
        let vs = vec![
            veh("a", VehicleKind::Ugv, 0.0),
            veh("b", VehicleKind::Ugv, 5.0),
        ];
        let cfg = AllocConfig {
            return_to_start: false,
            ..Default::default()
        };
        let lb = lower_bound(&tasks, &vs, &StraightLine, &cfg).unwrap();
        assert!(lb.class_load_s >= 200.0);
        // Inbound travel: each pass needs at least 2.5 m from a neighbour's exit (straight
        // line), or 5 m from a start; so 4·(100 + 2.5)/2 = 205 is still valid.
        assert!(lb.class_load_s >= 205.0 - 1e-9, "{}", lb.class_load_s);
        // Longest single: passes 1 and 3 are 2.5 m across and 5 m ahead of the nearest start,
        // so 100 + √31.25 m.
        assert!((lb.longest_single_s - (100.0 + 31.25f64.sqrt())).abs() < 1e-9);
    }

    #[test]
    fn class_bound_sees_uav_only_tasks() {
        // Three UAV-only passes and one quadrotor among four vehicles: they all fall on it.
        let mut tasks: Vec<Task> = (0..3).map(|i| pass(i, Requirement::UavOnly)).collect();
        tasks.push(pass(3, Requirement::Either));
        let vs = vec![
            veh("u1", VehicleKind::Ugv, 0.0),
            veh("u2", VehicleKind::Ugv, 0.0),
            veh("u3", VehicleKind::Ugv, 0.0),
            veh("q", VehicleKind::Quadrotor, 0.0),
        ];
        let cfg = AllocConfig {
            return_to_start: false,
            ..Default::default()
        };
        let lb = lower_bound(&tasks, &vs, &StraightLine, &cfg).unwrap();
        assert!(lb.class_load_s >= 300.0);
        assert_eq!(lb.binding_vehicles, vec!["q".to_string()]);
    }

    #[test]
    fn grid_search_matches_brute_force() {
        // Large enough for the grid path; compare with brute force through a model that hides
        // its straight-line speed.
        struct Hidden(HeadlandCost);
        impl TravelCost for Hidden {
            fn travel_time(
                &self,
                v: &Vehicle,
                a: &crate::cost::Stop,
                b: &crate::cost::Stop,
            ) -> f64 {
                self.0.travel_time(v, a, b)
            }
        }
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.3, 2.5, 80.0, 60, 1.77);
        let tasks: Vec<Task> = (0..60)
            .map(|i| {
                let l = h.inter_rows[i as usize];
                Task {
                    entry: l.end_a,
                    exit: l.end_b,
                    length_m: 80.0,
                    ..pass(i, Requirement::Either)
                }
            })
            .collect();
        let vs = vec![
            veh("a", VehicleKind::Ugv, 0.0),
            veh("b", VehicleKind::Quadrotor, 30.0),
        ];
        let cfg = AllocConfig::default();
        let fast = lower_bound(&tasks, &vs, &h, &cfg).unwrap();
        let slow = lower_bound(&tasks, &vs, &Hidden(h.clone()), &cfg).unwrap();
        // The hidden model has no corridors: compare the bounds both compute.
        assert!((fast.longest_single_s - slow.longest_single_s).abs() < 1e-9);
        assert!((fast.class_load_s - slow.class_load_s).abs() < 1e-9);
        assert!(fast.value_s >= slow.value_s);
    }
}
