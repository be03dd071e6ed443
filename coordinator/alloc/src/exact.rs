//! Exact minimum-makespan allocation for small instances (used to check the heuristic).
//!
//! Two dynamic programmes:
//! 1. per vehicle, a Held–Karp programme over subsets with direction choice:
//!    `D(S, t, d)` = least time to leave the start, do every pass in `S` and end having done `t` in
//!    direction `d`; `T_v(S) = min_{t,d} D(S, t, d) + return`, `∞` when `S` holds a pass `v`
//!    cannot do or exceeds its endurance. Vehicles with the same class, start, eligibility and
//!    endurance share one table;
//! 2. a partition programme over the vehicles: `G_1 = T_1`,
//!    `G_j(S) = min_{A ⊆ S} max(G_{j−1}(S \ A), T_j(A))`, `O(m 3^n)`.
//!
//! It minimises the makespan only (ties in distance are not broken) and assigns as many tasks as
//! possible first when not all fit.

use crate::config::AllocConfig;
use crate::cost::TravelCost;
use crate::error::AllocError;
use crate::model::{Task, Vehicle, validate};
use crate::plan::{Plan, UnassignedReason, UnassignedTask};
use crate::problem::{Problem, Visit};

/// Largest instance the exact solver accepts.
pub const MAX_EXACT_TASKS: usize = 18;
pub const MAX_EXACT_VEHICLES: usize = 8;

/// Solve to optimality (makespan). Errors with [`AllocError::TooLarge`] beyond
/// [`MAX_EXACT_TASKS`] assignable tasks or [`MAX_EXACT_VEHICLES`] vehicles.
pub fn solve_exact(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<Plan, AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, mut unassigned) = Problem::new(tasks, vehicles, cost, cfg.return_to_start, &all)?;
    let n = p.n();
    let m = p.m();
    if n > MAX_EXACT_TASKS || m > MAX_EXACT_VEHICLES {
        return Err(AllocError::TooLarge {
            tasks: n,
            vehicles: m,
            max_tasks: MAX_EXACT_TASKS,
            max_vehicles: MAX_EXACT_VEHICLES,
        });
    }
    let full = (1usize << n) - 1;
    if m == 0 || n == 0 {
        let routes = vec![Vec::new(); m];
        return Ok(p.to_plan(tasks, &routes, unassigned, p.evals.get()));
    }
    // Per-vehicle subset tables, shared between identical vehicles.
    let mut groups: Vec<(usize, Tsp)> = Vec::new();
    let mut group_of = vec![0usize; m];
    for (v, g) in group_of.iter_mut().enumerate() {
        let twin = groups.iter().position(|(w, _)| same_vehicle(&p, *w, v));
        *g = match twin {
            Some(g) => g,
            None => {
                groups.push((v, Tsp::build(&p, v)));
                groups.len() - 1
            }
        };
    }
    let t_of = |v: usize| &groups[group_of[v]].1.best;
    // Partition programme; the last level is needed only at the chosen set.
    let mut levels: Vec<Vec<f64>> = vec![t_of(0).clone()];
    for v in 1..m {
        let prev = &levels[v - 1];
        let tv = t_of(v);
        let mut g = vec![f64::INFINITY; full + 1];
        for (s, gs) in g.iter_mut().enumerate() {
            // A = s \ rest, iterating over all submasks `rest` of s.
            let mut rest = s;
            loop {
                let a = s & !rest;
                let val = prev[rest].max(tv[a]);
                if val < *gs {
                    *gs = val;
                }
                if rest == 0 {
                    break;
                }
                rest = (rest - 1) & s;
            }
        }
        levels.push(g);
    }
    let last = &levels[m - 1];
    // Most tasks first, then least makespan.
    let mut target = full;
    if !last[full].is_finite() {
        let mut best: Option<(u32, f64, usize)> = None;
        for (s, &val) in last.iter().enumerate() {
            if val.is_finite() {
                let c = s.count_ones();
                if best.is_none_or(|b| c > b.0 || (c == b.0 && val < b.1)) {
                    best = Some((c, val, s));
                }
            }
        }
        target = best.map_or(0, |b| b.2);
        for k in 0..n {
            if target & (1 << k) == 0 {
                unassigned.push(UnassignedTask {
                    task_id: tasks[p.tasks[k].orig].id.clone(),
                    reason: UnassignedReason::FleetCapacityExhausted,
                });
            }
        }
    }
    // Backtrack the partition.
    let mut sets = vec![0usize; m];
    let mut s = target;
    for v in (1..m).rev() {
        let goal = levels[v][s];
        let tv = t_of(v);
        let mut rest = s;
        loop {
            let a = s & !rest;
            if levels[v - 1][rest].max(tv[a]) == goal {
                sets[v] = a;
                s = rest;
                break;
            }
            if rest == 0 {
                break;
            }
            rest = (rest - 1) & s;
        }
    }
    sets[0] = s;
    let routes: Vec<Vec<Visit>> = (0..m)
        .map(|v| groups[group_of[v]].1.route(&p, v, sets[v]))
        .collect();
    Ok(p.to_plan(tasks, &routes, unassigned, p.evals.get()))
}

fn same_vehicle(p: &Problem<'_>, a: usize, b: usize) -> bool {
    let (va, vb) = (&p.vehicles[a], &p.vehicles[b]);
    p.class(a) == p.class(b)
        && va.start == vb.start
        && va.start_inter_row == vb.start_inter_row
        && va.endurance_s == vb.endurance_s
        && va.speed_mps == vb.speed_mps
        && (0..p.n() as u32).all(|t| p.can(a, t) == p.can(b, t))
}

/// Held–Karp table of one vehicle.
struct Tsp {
    /// `D(S, k)` with `k = 2 t + rev`, flattened `S * 2n + k`.
    dp: Vec<f64>,
    /// `T(S)`.
    best: Vec<f64>,
}

impl Tsp {
    fn build(p: &Problem<'_>, v: usize) -> Self {
        let n = p.n();
        let k2 = 2 * n;
        let size = 1usize << n;
        let mut dp = vec![f64::INFINITY; size * k2];
        let start = p.start(v);
        // Travel between exit of (t, r) and entry of (u, e): cache per vehicle.
        let mut tt = vec![f64::INFINITY; k2 * k2];
        let state = |t: u32, r: bool| 2 * t as usize + usize::from(r);
        let allowed: Vec<Vec<bool>> = (0..n as u32)
            .map(|t| {
                let ds: Vec<bool> = p.dirs(t).collect();
                ds
            })
            .collect();
        for t in 0..n as u32 {
            for &r in &allowed[t as usize] {
                let o = p.ends(t, r).1;
                for u in 0..n as u32 {
                    for &e in &allowed[u as usize] {
                        tt[state(t, r) * k2 + state(u, e)] = p.travel(v, o, p.ends(u, e).0);
                    }
                }
            }
        }
        let work: Vec<f64> = (0..n as u32).map(|t| p.work(v, t)).collect();
        for t in 0..n as u32 {
            if !p.can(v, t) {
                continue;
            }
            for &r in &allowed[t as usize] {
                let s = 1usize << t;
                dp[s * k2 + state(t, r)] = p.travel(v, start, p.ends(t, r).0) + work[t as usize];
            }
        }
        let cap = p.endurance(v);
        for s in 1..size {
            for k in 0..k2 {
                let cur = dp[s * k2 + k];
                if !cur.is_finite() || cur > cap {
                    continue;
                }
                for u in 0..n {
                    if s & (1 << u) != 0 || !p.can(v, u as u32) {
                        continue;
                    }
                    let ns = s | (1 << u);
                    for &e in &allowed[u] {
                        let ku = 2 * u + usize::from(e);
                        let val = cur + tt[k * k2 + ku] + work[u];
                        let slot = &mut dp[ns * k2 + ku];
                        if val < *slot {
                            *slot = val;
                        }
                    }
                }
            }
        }
        let mut best = vec![f64::INFINITY; size];
        best[0] = 0.0;
        for (s, b) in best.iter_mut().enumerate().skip(1) {
            let mut m = f64::INFINITY;
            for k in 0..k2 {
                let cur = dp[s * k2 + k];
                if cur.is_finite() {
                    let o = p.ends((k / 2) as u32, k % 2 == 1).1;
                    let back = if p.ret { p.travel(v, o, start) } else { 0.0 };
                    m = m.min(cur + back);
                }
            }
            *b = if m <= cap { m } else { f64::INFINITY };
        }
        Tsp { dp, best }
    }

    /// Optimal route over the set `s` (backtracking through the table).
    fn route(&self, p: &Problem<'_>, v: usize, s: usize) -> Vec<Visit> {
        let n = p.n();
        let k2 = 2 * n;
        if s == 0 {
            return Vec::new();
        }
        let start = p.start(v);
        let mut last = None;
        let mut bestv = f64::INFINITY;
        for k in 0..k2 {
            let cur = self.dp[s * k2 + k];
            if cur.is_finite() {
                let o = p.ends((k / 2) as u32, k % 2 == 1).1;
                let back = if p.ret { p.travel(v, o, start) } else { 0.0 };
                if cur + back < bestv {
                    bestv = cur + back;
                    last = Some(k);
                }
            }
        }
        let mut out = Vec::new();
        let mut s = s;
        let mut k = match last {
            Some(k) => k,
            None => return out,
        };
        loop {
            let t = (k / 2) as u32;
            let r = k % 2 == 1;
            out.push((t, r));
            let prev_s = s & !(1 << t);
            if prev_s == 0 {
                break;
            }
            let cur = self.dp[s * k2 + k];
            let entry = p.ends(t, r).0;
            let w = p.work(v, t);
            let mut found = None;
            for pk in 0..k2 {
                let pv = self.dp[prev_s * k2 + pk];
                if !pv.is_finite() {
                    continue;
                }
                let o = p.ends((pk / 2) as u32, pk % 2 == 1).1;
                let val = pv + p.travel(v, o, entry) + w;
                if (val - cur).abs() <= 1e-9 * (1.0 + cur.abs()) {
                    found = Some(pk);
                    break;
                }
            }
            match found {
                Some(pk) => {
                    k = pk;
                    s = prev_s;
                }
                None => break,
            }
        }
        out.reverse();
        out
    }
}
