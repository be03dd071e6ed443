//! Lower bound on the optimal makespan, used to report the gap on instances too large for the
//! exact solver.
//!
//! Two valid bounds, the larger is reported:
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
//!    class, tightened by the inbound travel.

use serde::{Deserialize, Serialize};

use crate::cost::{InterRowLine, TravelCost};
use crate::error::AllocError;
use crate::model::{Point, Task, Vehicle, validate};
use crate::problem::Problem;
use crate::solve::AllocConfig;

/// A lower bound on the optimal makespan and its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LowerBound {
    /// `max(longest_single_s, class_load_s)`.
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
        };
    }
    // Cheapest inbound travel from another task's exit, per class.
    let nclasses = (0..m).map(|v| p.class(v)).max().map_or(0, |c| c + 1);
    let mut from_tasks = vec![Vec::new(); nclasses];
    for (c, slot) in from_tasks.iter_mut().enumerate() {
        if let Some(rep) = (0..m).find(|&v| p.class(v) == c) {
            *slot = min_inbound(p, rep, tasks);
        }
    }
    let mut longest: f64 = 0.0;
    // (capable set, summed cheapest cost, summed cheapest cost × speed)
    let mut classes: Vec<(Vec<u32>, f64, f64)> = Vec::new();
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
    // Candidate vehicle sets: unions of the distinct capable sets.
    let words = m.div_ceil(64);
    let bits = |set: &[u32]| {
        let mut b = vec![0u64; words];
        for &v in set {
            b[v as usize / 64] |= 1 << (v % 64);
        }
        b
    };
    let sets: Vec<Vec<u64>> = classes.iter().map(|(e, _, _)| bits(e)).collect();
    let k = sets.len();
    let mut unions: Vec<Vec<u64>> = Vec::new();
    if k <= 12 {
        for mask in 1u32..(1 << k) {
            let mut u = vec![0u64; words];
            for (i, s) in sets.iter().enumerate() {
                if mask & (1 << i) != 0 {
                    for (a, b) in u.iter_mut().zip(s) {
                        *a |= b;
                    }
                }
            }
            unions.push(u);
        }
    } else {
        unions.extend(sets.iter().cloned());
        let mut all = vec![0u64; words];
        for s in &sets {
            for (a, b) in all.iter_mut().zip(s) {
                *a |= b;
            }
        }
        unions.push(all);
    }
    let corridor = p
        .cost
        .corridors()
        .map(|rows| CorridorData::new(p, rows, tasks));
    let mut corridor_best: (f64, Vec<u64>) = (0.0, Vec::new());
    let mut class_load: f64 = 0.0;
    let mut binding = Vec::new();
    for u in &unions {
        if let Some(cd) = &corridor {
            let inside_u = |t: u32| {
                p.tasks[t as usize]
                    .eligible
                    .iter()
                    .all(|&v| u[v as usize / 64] & (1 << (v % 64)) != 0)
            };
            let members: Vec<usize> = (0..m)
                .filter(|&v| u[v / 64] & (1 << (v % 64)) != 0)
                .collect();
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
            .filter(|&v| u[v / 64] & (1 << (v % 64)) != 0)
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
    let binding_vehicles = (0..m)
        .filter(|&v| {
            binding
                .get(v / 64)
                .is_some_and(|w| w & (1 << (v % 64)) != 0)
        })
        .map(|v| p.vehicles[v].id.clone())
        .collect();
    let ids_of = |set: &[u64]| -> Vec<String> {
        (0..m)
            .filter(|&v| set.get(v / 64).is_some_and(|w| w & (1 << (v % 64)) != 0))
            .map(|v| p.vehicles[v].id.clone())
            .collect()
    };
    LowerBound {
        value_s: longest.max(class_load).max(corridor_best.0),
        longest_single_s: longest,
        class_load_s: class_load,
        binding_vehicles,
        corridor_s: corridor_best.0,
        corridor_vehicles: ids_of(&corridor_best.1),
    }
}

/// The corridor-cover bound. In a corridor model a vehicle works on the passes of inter-row `i`
/// only from inside it, entering and leaving at its ends, so the part of row `i` it covers is a
/// dip from end A (to depth `x`, `2x` metres), a dip from end B, or a traversal (the row's
/// length). For a vehicle set `U`, the passes only `U` can do must be covered by `U`'s dips and
/// traversals, so `U`'s metres inside row `i` are at least
/// `c_i = min(len_i, min_split 2·x + 2·(len_i − y))` where every such pass lies in `[0, x]` or
/// `[y, len_i]`. Each vehicle of `U` that works at all also travels `a_v` outside the rows (from
/// its start to the nearest row end of those rows, and back when routes return), so with
/// makespan `M`, `Σ_{v ∈ U} max(0, s_v M − a_v) ≥ Σ_i c_i`: the bound is the least such `M`.
/// Rows in which some vehicle starts are left out (a vehicle there need not enter at an end).
struct CorridorData {
    /// Per task (position in `tasks`): row and its along-row interval.
    items: Vec<(u32, usize, f64, f64)>,
    lens: Vec<f64>,
    ends: Vec<(Point, Point)>,
}

impl CorridorData {
    fn new(p: &Problem<'_>, rows: &[InterRowLine], tasks: &[u32]) -> Self {
        let excluded: Vec<u32> = p
            .vehicles
            .iter()
            .filter_map(|v| v.start_inter_row)
            .collect();
        let mut items = Vec::with_capacity(tasks.len());
        let lens: Vec<f64> = rows.iter().map(|l| l.end_a.dist(l.end_b)).collect();
        for &t in tasks {
            let Some(row) = p.stops[2 * t as usize].inter_row else {
                continue;
            };
            let r = row as usize;
            if r >= rows.len() || excluded.contains(&row) {
                continue;
            }
            let l = &rows[r];
            let len = lens[r];
            let s_of = |q: Point| {
                if len <= 0.0 {
                    return 0.0;
                }
                let (ux, uy) = (
                    (l.end_b.east - l.end_a.east) / len,
                    (l.end_b.north - l.end_a.north) / len,
                );
                ((q.east - l.end_a.east) * ux + (q.north - l.end_a.north) * uy).clamp(0.0, len)
            };
            let a = s_of(p.stops[2 * t as usize].at);
            let b = s_of(p.stops[2 * t as usize + 1].at);
            items.push((t, r, a.min(b), a.max(b)));
        }
        let ends = rows.iter().map(|l| (l.end_a, l.end_b)).collect();
        Self { items, lens, ends }
    }

    fn bound(&self, p: &Problem<'_>, members: &[usize], inside: impl Fn(u32) -> bool) -> f64 {
        if members.is_empty() {
            return 0.0;
        }
        let mut by_row: std::collections::BTreeMap<usize, Vec<(f64, f64)>> = Default::default();
        for &(t, r, lo, hi) in &self.items {
            if inside(t) {
                by_row.entry(r).or_default().push((lo, hi));
            }
        }
        if by_row.is_empty() {
            return 0.0;
        }
        let mut need = 0.0;
        for (&r, iv) in by_row.iter_mut() {
            let len = self.lens[r];
            // Sorted by hi: a west dip to depth x covers a prefix; the rest needs an east dip
            // from the least lo among them.
            iv.sort_by(|a, b| a.1.total_cmp(&b.1));
            let k = iv.len();
            let mut suffix_lo = vec![len; k + 1];
            for i in (0..k).rev() {
                suffix_lo[i] = suffix_lo[i + 1].min(iv[i].0);
            }
            let mut c = len;
            for split in 0..=k {
                let west = if split == 0 { 0.0 } else { iv[split - 1].1 };
                let east = if split == k {
                    0.0
                } else {
                    len - suffix_lo[split]
                };
                c = c.min(2.0 * west + 2.0 * east);
            }
            need += c;
        }
        // Outside travel of each member: to the nearest end of these rows (and back).
        let legs = if p.ret { 2.0 } else { 1.0 };
        let mut pts: Vec<(f64, f64)> = members
            .iter()
            .map(|&v| {
                let veh = &p.vehicles[v];
                let a = if veh.start_inter_row.is_some() {
                    0.0
                } else {
                    by_row
                        .keys()
                        .map(|&r| {
                            let (ea, eb) = self.ends[r];
                            veh.start.dist(ea).min(veh.start.dist(eb))
                        })
                        .fold(f64::INFINITY, f64::min)
                };
                (legs * a, veh.speed_mps)
            })
            .collect();
        // Least M with Σ max(0, s M − a) ≥ need: sweep the break points a / s.
        pts.sort_by(|x, y| (x.0 / x.1).total_cmp(&(y.0 / y.1)));
        let (mut sum_s, mut sum_a) = (0.0, 0.0);
        for i in 0..pts.len() {
            sum_s += pts[i].1;
            sum_a += pts[i].0;
            let m = (need + sum_a) / sum_s;
            let next = pts.get(i + 1).map_or(f64::INFINITY, |q| q.0 / q.1);
            if m <= next {
                return m;
            }
        }
        (need + sum_a) / sum_s.max(f64::MIN_POSITIVE)
    }
}

/// For each task in `tasks` (by position), the cheapest travel for vehicle `v`'s class from the
/// exit of any other task in `tasks` to one of its entries (`inf` if there is none).
fn min_inbound(p: &Problem<'_>, v: usize, tasks: &[u32]) -> Vec<f64> {
    // Predecessor exits: (node, owner position).
    let mut preds: Vec<(usize, usize)> = Vec::new();
    for (k, &t) in tasks.iter().enumerate() {
        for rev in p.dirs(t) {
            preds.push((p.ends(t, rev).1, k));
        }
    }
    let speed = p
        .cost
        .straight_line_speed(&p.vehicles[v])
        .filter(|s| *s > 0.0);
    let mut out = vec![f64::INFINITY; tasks.len()];
    // Grid over every predecessor and target point, used only when it is sane (finite, about
    // one cell per two points).
    let pt = |node: usize| p.stops[node].at;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &t in tasks {
        for node in [2 * t as usize, 2 * t as usize + 1] {
            let q = pt(node);
            x0 = x0.min(q.east);
            y0 = y0.min(q.north);
            x1 = x1.max(q.east);
            y1 = y1.max(q.north);
        }
    }
    let area = ((x1 - x0).max(1.0)) * ((y1 - y0).max(1.0));
    let h = (2.0 * area / preds.len().max(1) as f64).sqrt().max(0.5);
    let (fx, fy) = (((x1 - x0) / h).floor() + 1.0, ((y1 - y0) / h).floor() + 1.0);
    let sane = fx.is_finite() && fy.is_finite() && fx * fy <= 4.0 * preds.len() as f64 + 64.0;
    let Some(speed) = speed.filter(|_| tasks.len() > 48 && sane) else {
        for (k, &t) in tasks.iter().enumerate() {
            for rev in p.dirs(t) {
                let entry = p.ends(t, rev).0;
                for &(node, owner) in &preds {
                    if owner != k {
                        out[k] = out[k].min(p.travel(v, node, entry));
                    }
                }
            }
        }
        return out;
    };
    // Search rings of cells outwards until the straight-line bound exceeds the best time found.
    let nx = fx as i64;
    let ny = fy as i64;
    let mut cells: Vec<Vec<(usize, usize)>> = vec![Vec::new(); (nx * ny) as usize];
    let cell_of = |x: f64, y: f64| (((x - x0) / h).floor() as i64, ((y - y0) / h).floor() as i64);
    for &(node, owner) in &preds {
        let q = pt(node);
        let (cx, cy) = cell_of(q.east, q.north);
        let (cx, cy) = (cx.clamp(0, nx - 1), cy.clamp(0, ny - 1));
        cells[(cy * nx + cx) as usize].push((node, owner));
    }
    for (k, &t) in tasks.iter().enumerate() {
        for rev in p.dirs(t) {
            let entry = p.ends(t, rev).0;
            let q = pt(entry);
            let (cx, cy) = cell_of(q.east, q.north);
            let (cx, cy) = (cx.clamp(0, nx - 1), cy.clamp(0, ny - 1));
            let rmax = (cx.abs().max((nx - 1 - cx).abs())).max(cy.abs().max((ny - 1 - cy).abs()));
            let mut best = out[k];
            for r in 0..=rmax {
                if r >= 1 && ((r - 1) as f64) * h / speed >= best {
                    break;
                }
                for gy in (cy - r)..=(cy + r) {
                    if gy < 0 || gy >= ny {
                        continue;
                    }
                    let edge_row = gy == cy - r || gy == cy + r;
                    let step = if edge_row { 1 } else { (2 * r).max(1) };
                    let mut gx = cx - r;
                    while gx <= cx + r {
                        if gx >= 0 && gx < nx {
                            for &(node, owner) in &cells[(gy * nx + gx) as usize] {
                                if owner != k {
                                    best = best.min(p.travel(v, node, entry));
                                }
                            }
                        }
                        gx += step;
                    }
                }
            }
            out[k] = best;
        }
    }
    out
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
        assert!((fast.value_s - slow.value_s).abs() < 1e-9);
        assert!((fast.class_load_s - slow.class_load_s).abs() < 1e-9);
    }
}
