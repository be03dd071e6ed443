//! The allocation heuristic (makespan first, then total distance):
//! - construction: greedy insertion as a sequential single-item auction: each pass, in
//!   most-constrained-then-longest order, goes to the capable vehicle whose bid (its completion time
//!   after the cheapest feasible insertion, any position and direction) keeps the makespan lowest,
//!   ties broken by the added distance; on large instances only the 20 vehicles nearest to the
//!   pass bid first;
//! - local search on the critical (latest) route: intra-route direction choice (an exact
//!   two-state programme for the order), or-opt and 2-opt (O(1) per candidate); relocation of
//!   blocks of up to 8 consecutive passes to another route; 2-opt* tail exchange; swap; accepted
//!   when the larger of the two routes' times falls below the current makespan;
//! - then relocations that cut the total distance without raising either route above its former
//!   maximum;
//! - small instances: several restarts (different orders) with seeded ruin-and-recreate
//!   perturbations and threshold acceptance.
//!
//! Deterministic: the only randomness is a ChaCha8 generator seeded from the config, and the
//! effort is bounded by counts of travel-time evaluations, never by the clock.

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::bound;
use crate::cost::TravelCost;
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::lns::{Lns, LnsStats, StopRule};
use crate::model::{Task, Vehicle, validate};
use crate::plan::{Plan, UnassignedReason, UnassignedTask};
use crate::problem::{EPS, Problem, Visit};

/// How hard the search tries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effort {
    /// Chosen from the instance size: many restarts and perturbations for tens of tasks, a single
    /// constructive run plus local search for thousands.
    Auto,
    /// `restarts` constructive runs (different orders), each followed by `perturbations`
    /// ruin-and-recreate rounds.
    Fixed { restarts: u32, perturbations: u32 },
}

/// Allocation settings. Time never enters: the search is bounded by counts, so it is
/// deterministic for a given seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AllocConfig {
    pub seed: u64,
    /// Routes end back at the vehicle's start (it must get home within its endurance).
    pub return_to_start: bool,
    pub effort: Effort,
    /// Cap on travel-time evaluations of the whole search.
    pub max_evaluations: u64,
    /// Compute the lower bound and the gap into the plan.
    pub compute_bound: bool,
    /// Which search runs.
    #[serde(default)]
    pub strategy: Strategy,
}

/// The search used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// The classic search up to 300 tasks, the target-driven ruin and recreate
    /// ([`crate::lns`]) above.
    #[default]
    Auto,
    /// Construction plus local search on the critical route (restarts on small instances).
    Classic,
    /// Target-driven ruin and recreate, whatever the size.
    Lns,
}

impl Default for AllocConfig {
    fn default() -> Self {
        Self {
            seed: 0x5EED_0A11,
            return_to_start: true,
            effort: Effort::Auto,
            max_evaluations: 400_000_000,
            compute_bound: true,
            strategy: Strategy::Auto,
        }
    }
}

/// A clock the caller provides (the library never reads the wall clock itself): seconds since
/// any fixed origin, non-decreasing.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// A search time budget, measured on the caller's clock from the call's start.
#[derive(Clone, Copy)]
pub struct TimeBudget<'a> {
    pub clock: &'a dyn Clock,
    pub limit_s: f64,
}

/// Optional inputs of [`allocate_with`] (and [`crate::repair`]).
#[derive(Clone, Copy, Default)]
pub struct SolveOptions<'a> {
    /// Plan with this energy model: each route must fit in its vehicle's remaining energy.
    pub energy: Option<&'a EnergyInput>,
    /// Stop the search when this budget is spent (it also stops at
    /// [`AllocConfig::max_evaluations`]); the result then depends on the machine's speed.
    pub budget: Option<TimeBudget<'a>>,
}

/// What stops a search: an evaluation count and, optionally, a deadline on the caller's clock.
pub(crate) struct Limits<'a> {
    pub max_evals: u64,
    pub deadline: Option<(&'a dyn Clock, f64)>,
}

impl<'a> Limits<'a> {
    pub fn new(p: &Problem<'_>, max_evals: u64, budget: Option<TimeBudget<'a>>) -> Self {
        Self {
            max_evals: p.evals.get().saturating_add(max_evals),
            deadline: budget.map(|b| (b.clock, b.clock.now_s() + b.limit_s.max(0.0))),
        }
    }
    pub fn expired(&self) -> bool {
        self.deadline.is_some_and(|(c, end)| c.now_s() >= end)
    }
}

impl StopRule for Limits<'_> {
    fn stop(&self, p: &Problem<'_>) -> bool {
        p.evals.get() >= self.max_evals || self.expired()
    }
}

/// Allocate `tasks` to `vehicles`, minimising the makespan, then the total distance, under
/// capabilities, requirements and endurance. Tasks that cannot be assigned are listed in
/// [`Plan::unassigned`] with the reason. Deterministic for a given [`AllocConfig::seed`].
pub fn allocate(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<Plan, AllocError> {
    allocate_with(tasks, vehicles, cost, cfg, &SolveOptions::default())
}

/// [`allocate`] with an energy model and/or a time budget.
pub fn allocate_with(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
    opts: &SolveOptions<'_>,
) -> Result<Plan, AllocError> {
    allocate_traced(tasks, vehicles, cost, cfg, opts).map(|x| x.0)
}

/// Figures of the large-instance search (for the benchmarks).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SearchTrace {
    /// Makespan after the construction, s.
    pub construct_makespan_s: f64,
    /// Ruin-and-recreate iterations, accepted ones, and new bests among them.
    pub iterations: u64,
    pub accepted: u64,
    pub improvements: u64,
}

/// [`allocate_with`], also returning the large-instance search's figures (`None` for the
/// classic search).
pub fn allocate_traced(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
    opts: &SolveOptions<'_>,
) -> Result<(Plan, Option<SearchTrace>), AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, pre) = Problem::new_with_energy(
        tasks,
        vehicles,
        cost,
        cfg.return_to_start,
        &all,
        opts.energy,
    )?;
    let init = Sol::empty(&p);
    let limits = Limits::new(&p, effort_cap(&p, cfg), opts.budget);
    let out = search(&p, init, cfg, Some(tasks), &limits);
    let trace = out.stats.map(|s| SearchTrace {
        construct_makespan_s: s.construct_makespan,
        iterations: s.iterations,
        accepted: s.accepted,
        improvements: s.improvements,
    });
    Ok((finish(&p, tasks, out.sol, pre, cfg, out.bound), trace))
}

/// The evaluation cap of a search.
pub(crate) fn effort_cap(p: &Problem<'_>, cfg: &AllocConfig) -> u64 {
    match cfg.effort {
        Effort::Auto if p.n() > LARGE => cfg.max_evaluations.min(AUTO_LARGE_EVALS),
        _ => cfg.max_evaluations,
    }
}

pub(crate) fn finish(
    p: &Problem<'_>,
    tasks: &[Task],
    sol: Sol,
    mut unassigned: Vec<UnassignedTask>,
    cfg: &AllocConfig,
    known_bound: Option<f64>,
) -> Plan {
    for &t in &sol.unassigned {
        unassigned.push(UnassignedTask {
            task_id: tasks[p.tasks[t as usize].orig].id.clone(),
            reason: UnassignedReason::FleetCapacityExhausted,
        });
    }
    let evals = p.evals.get();
    let mut plan = p.to_plan(tasks, &sol.routes, unassigned, evals);
    if cfg.compute_bound {
        let lb = match known_bound {
            Some(lb) if sol.unassigned.is_empty() => lb,
            _ => {
                let assigned: Vec<u32> = sol.routes.iter().flatten().map(|&(t, _)| t).collect();
                bound::bound_for(p, &assigned).value_s
            }
        };
        plan.lower_bound_s = Some(lb);
        plan.gap = (lb > 0.0).then(|| (plan.makespan_s - lb) / lb);
    }
    plan
}

/// An internal solution.
#[derive(Debug, Clone)]
pub(crate) struct Sol {
    pub routes: Vec<Vec<Visit>>,
    pub time: Vec<f64>,
    /// Leading visits of each route that the search must not move (tasks in hand).
    pub pinned: Vec<usize>,
    /// Tasks the search could not fit (capacity).
    pub unassigned: Vec<u32>,
}

impl Sol {
    pub fn empty(p: &Problem<'_>) -> Self {
        Self {
            routes: vec![Vec::new(); p.m()],
            time: vec![0.0; p.m()],
            pinned: vec![0; p.m()],
            unassigned: (0..p.n() as u32).collect(),
        }
    }
    fn makespan(&self) -> f64 {
        self.time.iter().copied().fold(0.0, f64::max)
    }
    fn dist(&self, p: &Problem<'_>) -> f64 {
        self.time
            .iter()
            .zip(p.vehicles)
            .map(|(t, v)| t * v.speed_mps)
            .sum()
    }
    fn key(&self, p: &Problem<'_>) -> (usize, f64, f64) {
        (self.unassigned.len(), self.makespan(), self.dist(p))
    }
    fn refresh(&mut self, p: &Problem<'_>, v: usize) {
        self.time[v] = p.route_time(v, &self.routes[v]);
    }
}

fn better(a: (usize, f64, f64), b: (usize, f64, f64)) -> bool {
    if a.0 != b.0 {
        return a.0 < b.0;
    }
    let tol = EPS * (1.0 + a.1.abs().max(b.1.abs()));
    if a.1 < b.1 - tol {
        return true;
    }
    if a.1 > b.1 + tol {
        return false;
    }
    a.2 < b.2 - EPS * (1.0 + b.2.abs())
}

struct Search<'p, 'a, 'l> {
    p: &'p Problem<'a>,
    budget: u64,
    limits: &'l Limits<'l>,
    /// Candidate vehicles for distance relocations of each task (all eligible ones for small
    /// instances; the owners of its nearest tasks for large ones), refreshed per pass.
    near: Option<Vec<Vec<u32>>>,
    /// For large instances: per task, the capable vehicles whose starts are nearest (the
    /// construction bids only among them first).
    bidders: Option<Vec<Vec<u32>>>,
}

impl Search<'_, '_, '_> {
    fn out_of_budget(&self) -> bool {
        self.p.evals.get() >= self.budget || self.limits.expired()
    }

    /// Insert `t` where the makespan stays lowest, then where it adds the least distance.
    fn insert_greedy(&self, s: &mut Sol, t: u32) -> bool {
        if let Some(b) = &self.bidders
            && self.insert_among(s, t, &b[t as usize])
        {
            return true;
        }
        self.insert_among(s, t, &self.p.tasks[t as usize].eligible)
    }

    fn insert_among(&self, s: &mut Sol, t: u32, bidders: &[u32]) -> bool {
        let p = self.p;
        let mcur = s.makespan();
        let mut best: Option<(f64, f64, usize, usize, bool, f64)> = None;
        for &v in bidders {
            let v = v as usize;
            if let Some((pos, rev, nt)) = p.best_insert(v, &s.routes[v], s.time[v], s.pinned[v], t)
            {
                let k1 = mcur.max(nt);
                let k2 = (nt - s.time[v]) * p.vehicles[v].speed_mps;
                let tol = EPS * (1.0 + k1);
                let take = match best {
                    None => true,
                    Some((b1, b2, ..)) => k1 < b1 - tol || (k1 <= b1 + tol && k2 < b2 - EPS),
                };
                if take {
                    best = Some((k1, k2, v, pos, rev, nt));
                }
            }
        }
        match best {
            Some((_, _, v, pos, rev, _)) => {
                s.routes[v].insert(pos, (t, rev));
                s.refresh(p, v);
                true
            }
            None => false,
        }
    }

    fn construct(&self, s: &mut Sol, order: &[u32]) {
        let mut left = Vec::new();
        for &t in order {
            // Past the time budget the rest is left to the greedy completion.
            if self.limits.expired() || !self.insert_greedy(s, t) {
                left.push(t);
            }
        }
        s.unassigned = left;
    }

    /// Or-opt (single visit, any position, either direction) and 2-opt inside route `v`.
    fn intra(&self, s: &mut Sol, v: usize) -> bool {
        let p = self.p;
        let mut any = false;
        loop {
            if self.out_of_budget() {
                return any;
            }
            let mut improved = false;
            let first = s.pinned[v];
            // Directions for the current order.
            let (dt, dr) = p.best_directions(v, &s.routes[v], first);
            if dt < s.time[v] - EPS * (1.0 + s.time[v]) && dt <= p.endurance(v) {
                s.routes[v] = dr;
                s.time[v] = dt;
                any = true;
            }
            // Or-opt.
            let mut pos = first;
            while pos < s.routes[v].len() {
                let (t, r) = s.routes[v][pos];
                let base = s.time[v];
                let removed = base + p.remove_delta(v, &s.routes[v], pos);
                let mut rest = s.routes[v].clone();
                rest.remove(pos);
                if let Some((ip, rev, nt)) = p.best_insert(v, &rest, removed, first, t)
                    && nt < base - EPS * (1.0 + base)
                    && (ip != pos || rev != r)
                {
                    rest.insert(ip, (t, rev));
                    s.routes[v] = rest;
                    s.refresh(p, v);
                    improved = true;
                }
                pos += 1;
            }
            // 2-opt: reverse a block, flipping each pass (or keeping directions when some pass
            // has a fixed direction).
            if let Some((i, j, flip, nt)) = p.best_two_opt(v, &s.routes[v], s.time[v], first) {
                s.routes[v][i..=j].reverse();
                if flip {
                    for e in &mut s.routes[v][i..=j] {
                        e.1 = !e.1;
                    }
                }
                s.refresh(p, v);
                debug_assert!((s.time[v] - nt).abs() <= 1e-6 * (1.0 + nt));
                improved = true;
            }
            if !improved {
                return any;
            }
            any = true;
        }
    }

    /// Move or swap passes out of the latest route while that lowers the pair's maximum.
    fn reduce_makespan(&self, s: &mut Sol) -> bool {
        let p = self.p;
        let mut any = false;
        loop {
            if self.out_of_budget() {
                return any;
            }
            let Some(c) = argmax(&s.time) else {
                return any;
            };
            if self.intra(s, c) {
                any = true;
                continue;
            }
            let tc = s.time[c];
            let goal = tc - EPS * (1.0 + tc);
            // Relocate a block of consecutive passes (1..=MAX_BLOCK) of c to another route:
            // best over blocks and receivers.
            let mut best: Option<(f64, f64, usize, usize, usize, usize, bool)> = None;
            let lc = s.routes[c].len();
            let small = p.n() <= LARGE;
            'scan: for i in s.pinned[c]..lc {
                for j in (i + 1)..=(i + MAX_BLOCK).min(lc) {
                    // Large instances take the first improving block (with its best receiver).
                    if !small && best.is_some() {
                        break 'scan;
                    }
                    let block = &s.routes[c][i..j];
                    let mut nc = tc + p.remove_block_delta(c, &s.routes[c], i, j);
                    let redirect = small && j == i + 1;
                    if nc >= goal && redirect {
                        // Re-choose the donor's directions once the pass is out.
                        let mut r = s.routes[c].clone();
                        r.drain(i..j);
                        nc = nc.min(p.best_directions(c, &r, s.pinned[c]).0);
                    }
                    if nc >= goal {
                        continue;
                    }
                    let receivers: Vec<u32> = match (&self.near, &self.bidders) {
                        (Some(n), Some(b)) => {
                            let t0 = block[0].0 as usize;
                            let mut r: Vec<u32> = n[t0].iter().chain(&b[t0]).copied().collect();
                            r.sort_unstable();
                            r.dedup();
                            r
                        }
                        _ => (0..p.m() as u32).collect(),
                    };
                    for v in receivers {
                        let v = v as usize;
                        if v == c {
                            continue;
                        }
                        // Filter (not a proof): the receiver must have room for the work itself.
                        let work: f64 = block.iter().map(|&(t, _)| p.work(v, t)).sum();
                        if (!small && s.time[v] + work >= goal)
                            || !block.iter().all(|&(t, _)| p.can(v, t))
                        {
                            continue;
                        }
                        if let Some((ip, rev, mut nv)) =
                            p.best_block_insert(v, &s.routes[v], s.time[v], s.pinned[v], block)
                        {
                            let mut ip = ip;
                            let mut rev = rev;
                            if nc.max(nv) >= goal && redirect {
                                // Re-choose the receiver's directions for every insertion point.
                                for (pos, r2, dt) in self.insert_redirected(s, v, block) {
                                    if dt < nv {
                                        (ip, rev, nv) = (pos, r2, dt);
                                    }
                                }
                            }
                            let mx = nc.max(nv);
                            let dd = (nc - tc) * p.vehicles[c].speed_mps
                                + (nv - s.time[v]) * p.vehicles[v].speed_mps;
                            if mx < goal
                                && best
                                    .is_none_or(|b| mx < b.0 - EPS || (mx <= b.0 + EPS && dd < b.1))
                            {
                                best = Some((mx, dd, i, j, v, ip, rev));
                            }
                        }
                    }
                }
            }
            if let Some((_, _, i, j, v, ip, rev)) = best {
                let mut block: Vec<Visit> = s.routes[c].drain(i..j).collect();
                if rev {
                    block.reverse();
                    for e in &mut block {
                        e.1 = !e.1;
                    }
                }
                s.routes[v].splice(ip..ip, block);
                s.refresh(p, c);
                s.refresh(p, v);
                let (dt, dr) = p.best_directions(v, &s.routes[v], s.pinned[v]);
                if dt < s.time[v] && dt <= p.endurance(v) {
                    s.routes[v] = dr;
                    s.time[v] = dt;
                }
                self.intra(s, c);
                self.intra(s, v);
                any = true;
                continue;
            }
            if self.exchange_tails(s, c, goal) {
                any = true;
                continue;
            }
            if self.swap_out(s, c, goal) {
                any = true;
                continue;
            }
            return any;
        }
    }

    /// 2-opt* between the critical route `c` and another: `c[..i] + b[j..]` and
    /// `b[..j] + c[i..]`, best pair bringing both under `goal`. O(1) per candidate from prefix
    /// times and per-vehicle tail times.
    fn exchange_tails(&self, s: &mut Sol, c: usize, goal: f64) -> bool {
        let p = self.p;
        let lc = s.routes[c].len();
        let ends = |v: usize, k: usize| {
            let (t, r) = s.routes[v][k];
            p.ends(t, r)
        };
        // Time on leaving position k−1 of route v (0 at the start), and the node.
        let prefix = |v: usize| {
            let mut pre = Vec::with_capacity(s.routes[v].len() + 1);
            let mut nodes = Vec::with_capacity(s.routes[v].len() + 1);
            let mut at = p.start(v);
            let mut time = 0.0;
            pre.push(0.0);
            nodes.push(at);
            for k in 0..s.routes[v].len() {
                let (i, o) = ends(v, k);
                time += p.travel(v, at, i) + p.work(v, s.routes[v][k].0);
                at = o;
                pre.push(time);
                nodes.push(at);
            }
            (pre, nodes)
        };
        // Time for vehicle `w` to do route `v` from position k on (from its entry), without the
        // return, and whether `w` can do all of it.
        let tails = |v: usize, w: usize| {
            let l = s.routes[v].len();
            let mut inner = vec![0.0; l + 1];
            let mut ok = vec![true; l + 1];
            let mut extra = vec![0.0; l + 1];
            for k in (0..l).rev() {
                let (t, r) = s.routes[v][k];
                let link = if k + 1 < l {
                    p.travel(w, ends(v, k).1, ends(v, k + 1).0)
                } else {
                    0.0
                };
                inner[k] = p.work(w, t) + link + inner[k + 1];
                ok[k] = ok[k + 1] && p.can(w, t);
                extra[k] = extra[k + 1] + if ok[k] { p.extra(w, t, r) } else { 0.0 };
            }
            (inner, ok, extra)
        };
        // Σ extra of route v's first k visits, for v itself.
        let head_extra = |v: usize| {
            let mut out = Vec::with_capacity(s.routes[v].len() + 1);
            out.push(0.0);
            for &(t, r) in &s.routes[v] {
                let last = out.last().copied().unwrap_or(0.0);
                out.push(last + p.extra(v, t, r));
            }
            out
        };
        // Time for `w`, standing at `from` at time `t0`, to do route `v` from k and finish.
        let finish = |w: usize, t0: f64, from: usize, v: usize, k: usize, inner: &[f64]| {
            let l = s.routes[v].len();
            if k == l {
                return t0
                    + if p.ret {
                        p.travel(w, from, p.start(w))
                    } else {
                        0.0
                    };
            }
            let back = if p.ret {
                p.travel(w, ends(v, l - 1).1, p.start(w))
            } else {
                0.0
            };
            t0 + p.travel(w, from, ends(v, k).0) + inner[k] + back
        };
        let (pre_c, nodes_c) = prefix(c);
        let hx_c = head_extra(c);
        let mut best: Option<(f64, usize, usize, usize)> = None;
        for b in 0..p.m() {
            if b == c || self.out_of_budget() {
                continue;
            }
            let lb = s.routes[b].len();
            let (pre_b, nodes_b) = prefix(b);
            let hx_b = head_extra(b);
            let (c_for_b, c_ok_b, cx_b) = tails(c, b);
            let (b_for_c, b_ok_c, bx_c) = tails(b, c);
            for i in s.pinned[c]..=lc {
                if !c_ok_b[i] {
                    continue;
                }
                for j in s.pinned[b]..=lb {
                    if (i == lc && j == lb) || !b_ok_c[j] {
                        continue;
                    }
                    let nc = finish(c, pre_c[i], nodes_c[i], b, j, &b_for_c);
                    if nc >= goal || nc > p.endurance(c) || nc + hx_c[i] + bx_c[j] > p.ecap(c) {
                        continue;
                    }
                    let nb = finish(b, pre_b[j], nodes_b[j], c, i, &c_for_b);
                    let mx = nc.max(nb);
                    if mx < goal
                        && nb <= p.endurance(b)
                        && nb + hx_b[j] + cx_b[i] <= p.ecap(b)
                        && best.is_none_or(|x| mx < x.0)
                    {
                        best = Some((mx, b, i, j));
                    }
                }
            }
        }
        let Some((_, b, i, j)) = best else {
            return false;
        };
        let tail_c: Vec<Visit> = s.routes[c].drain(i..).collect();
        let tail_b: Vec<Visit> = s.routes[b].drain(j..).collect();
        s.routes[c].extend(tail_b);
        s.routes[b].extend(tail_c);
        s.refresh(p, c);
        s.refresh(p, b);
        self.intra(s, c);
        self.intra(s, b);
        true
    }

    /// For each insertion point and orientation of `block` in route `v`, the route time with
    /// the directions re-chosen by [`Problem::best_directions`] (feasible ones only).
    fn insert_redirected(&self, s: &Sol, v: usize, block: &[Visit]) -> Vec<(usize, bool, f64)> {
        let p = self.p;
        let can_flip = block
            .iter()
            .all(|&(t, _)| p.tasks[t as usize].fwd && p.tasks[t as usize].rev);
        let mut out = Vec::new();
        for pos in s.pinned[v]..=s.routes[v].len() {
            for rev in [false, true] {
                if rev && !can_flip {
                    continue;
                }
                let mut b = block.to_vec();
                if rev {
                    b.reverse();
                    for e in &mut b {
                        e.1 = !e.1;
                    }
                }
                let mut r = s.routes[v].clone();
                r.splice(pos..pos, b);
                let (dt, _) = p.best_directions(v, &r, s.pinned[v]);
                if dt.is_finite() && dt <= p.endurance(v) {
                    out.push((pos, rev, dt));
                }
            }
        }
        out
    }

    /// First swap between route `c` and another that brings both under `goal`.
    fn swap_out(&self, s: &mut Sol, c: usize, goal: f64) -> bool {
        let p = self.p;
        for pos_i in s.pinned[c]..s.routes[c].len() {
            let ti = s.routes[c][pos_i].0;
            let c_time = s.time[c] + p.remove_delta(c, &s.routes[c], pos_i);
            let mut c_rest = s.routes[c].clone();
            c_rest.remove(pos_i);
            let partners: Vec<u32> = match &self.near {
                Some(n) => n[ti as usize].clone(),
                None => (0..p.m() as u32).collect(),
            };
            for v in partners {
                let v = v as usize;
                if v == c || !p.can(v, ti) {
                    continue;
                }
                if self.out_of_budget() {
                    return false;
                }
                for pos_j in s.pinned[v]..s.routes[v].len() {
                    let tj = s.routes[v][pos_j].0;
                    // Filters (not proofs): both sides must have room for the exchanged work.
                    if !p.can(c, tj)
                        || s.time[v] - p.work(v, tj) + p.work(v, ti) >= goal
                        || s.time[c] - p.work(c, ti) + p.work(c, tj) >= goal
                    {
                        continue;
                    }
                    let v_time = s.time[v] + p.remove_delta(v, &s.routes[v], pos_j);
                    if v_time >= goal {
                        continue;
                    }
                    let Some((ci, cr, nc)) = p.best_insert(c, &c_rest, c_time, s.pinned[c], tj)
                    else {
                        continue;
                    };
                    if nc >= goal {
                        continue;
                    }
                    let mut v_rest = s.routes[v].clone();
                    v_rest.remove(pos_j);
                    let Some((vi, vr, nv)) = p.best_insert(v, &v_rest, v_time, s.pinned[v], ti)
                    else {
                        continue;
                    };
                    if nv < goal {
                        c_rest.insert(ci, (tj, cr));
                        v_rest.insert(vi, (ti, vr));
                        s.routes[c] = c_rest;
                        s.routes[v] = v_rest;
                        s.refresh(p, c);
                        s.refresh(p, v);
                        self.intra(s, c);
                        self.intra(s, v);
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Relocations that cut the total distance without raising the pair's maximum time.
    fn reduce_distance(&self, s: &mut Sol) -> bool {
        let p = self.p;
        let mut any = false;
        for a in 0..p.m() {
            let mut pos = s.pinned[a];
            while pos < s.routes[a].len() {
                if self.out_of_budget() {
                    return any;
                }
                let t = s.routes[a][pos].0;
                let ta = s.time[a];
                let na = ta + p.remove_delta(a, &s.routes[a], pos);
                let sa = p.vehicles[a].speed_mps;
                let (_, r0) = s.routes[a][pos];
                if na > p.endurance(a)
                    || na + p.route_extra(a, &s.routes[a]) - p.extra(a, t, r0) > p.ecap(a)
                {
                    // Only possible with a cost model that breaks the triangle inequality.
                    pos += 1;
                    continue;
                }
                let mut best: Option<(f64, usize, usize, bool)> = None;
                let cands: &[u32] = match &self.near {
                    Some(n) => &n[t as usize],
                    None => &p.tasks[t as usize].eligible,
                };
                for &v in cands {
                    let v = v as usize;
                    if v == a || !p.can(v, t) {
                        continue;
                    }
                    let tv = s.time[v];
                    if let Some((ip, rev, nv)) = p.best_insert(v, &s.routes[v], tv, s.pinned[v], t)
                    {
                        let dd = (na - ta) * sa + (nv - tv) * p.vehicles[v].speed_mps;
                        let lim = ta.max(tv);
                        if na.max(nv) <= lim + EPS * (1.0 + lim)
                            && dd < -1e-7
                            && best.is_none_or(|b| dd < b.0)
                        {
                            best = Some((dd, v, ip, rev));
                        }
                    }
                }
                if let Some((_, v, ip, rev)) = best {
                    let (t, _) = s.routes[a].remove(pos);
                    s.routes[v].insert(ip, (t, rev));
                    s.refresh(p, a);
                    s.refresh(p, v);
                    any = true;
                } else {
                    pos += 1;
                }
            }
        }
        any
    }

    fn refresh_near(&mut self, s: &Sol, neighbours: &Option<Vec<Vec<u32>>>) {
        let Some(nb) = neighbours else {
            self.near = None;
            return;
        };
        let mut owner = vec![u32::MAX; self.p.n()];
        for (v, r) in s.routes.iter().enumerate() {
            for &(t, _) in r {
                owner[t as usize] = v as u32;
            }
        }
        self.near = Some(
            nb.iter()
                .map(|list| {
                    let mut vs: Vec<u32> = list
                        .iter()
                        .map(|&u| owner[u as usize])
                        .filter(|&o| o != u32::MAX)
                        .collect();
                    vs.sort_unstable();
                    vs.dedup();
                    vs
                })
                .collect(),
        );
    }

    fn local_search(&mut self, s: &mut Sol, neighbours: &Option<Vec<Vec<u32>>>) {
        if self.out_of_budget() {
            return;
        }
        for v in 0..self.p.m() {
            self.intra(s, v);
        }
        for _round in 0..50 {
            let before = (s.makespan(), s.dist(self.p));
            self.refresh_near(s, neighbours);
            let a = self.reduce_makespan(s);
            self.refresh_near(s, neighbours);
            let b = self.reduce_distance(s);
            if b {
                for v in 0..self.p.m() {
                    self.intra(s, v);
                }
            }
            // Fit left-over tasks if room appeared.
            let mut c = false;
            if !s.unassigned.is_empty() && !self.out_of_budget() {
                let left = std::mem::take(&mut s.unassigned);
                for t in left {
                    if self.insert_greedy(s, t) {
                        c = true;
                    } else {
                        s.unassigned.push(t);
                    }
                }
            }
            if !(a || b || c) || self.out_of_budget() {
                break;
            }
            // Stop on a round that gains less than 0.1 % in makespan and 0.5 % in distance.
            let (m1, d1) = (s.makespan(), s.dist(self.p));
            if !c && m1 > before.0 * (1.0 - 1e-5) && d1 > before.1 * (1.0 - 1e-5) {
                break;
            }
        }
    }

    /// Remove `k` random movable passes and put them back greedily.
    fn perturb(&self, s: &mut Sol, rng: &mut ChaCha8Rng) {
        let p = self.p;
        let movable: Vec<(usize, usize)> = (0..p.m())
            .flat_map(|v| (s.pinned[v]..s.routes[v].len()).map(move |i| (v, i)))
            .collect();
        if movable.is_empty() {
            return;
        }
        let hi = (movable.len() / 3).max(2).min(movable.len());
        let k = rng.random_range(1..=hi);
        let mut picked: Vec<(usize, usize)> =
            movable.choose_multiple(rng, k).copied().collect::<Vec<_>>();
        // Remove from the back of each route first so indices stay valid.
        picked.sort_unstable_by(|a, b| b.cmp(a));
        let mut removed = Vec::with_capacity(k);
        for (v, i) in picked {
            removed.push(s.routes[v].remove(i).0);
        }
        for v in 0..p.m() {
            s.refresh(p, v);
            // Removing passes can lengthen a route only under a cost model that breaks the
            // triangle inequality; keep every route within its endurance regardless.
            while !p.fits(v, &s.routes[v], s.time[v]) && s.routes[v].len() > s.pinned[v] {
                if let Some((t, _)) = s.routes[v].pop() {
                    removed.push(t);
                }
                s.refresh(p, v);
            }
        }
        removed.append(&mut s.unassigned);
        removed.shuffle(rng);
        let mut left = Vec::new();
        for t in removed {
            if !self.insert_greedy(s, t) {
                left.push(t);
            }
        }
        s.unassigned = left;
    }
}

fn argmax(x: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in x.iter().enumerate() {
        if best.is_none_or(|b| v > x[b]) {
            best = Some(i);
        }
    }
    best
}

/// Evaluation budget of `Effort::Auto` on large instances: the classic start, then ruin and
/// recreate (about 0.7 s of one free core in all on the 2000 x 100 bench).
const AUTO_LARGE_EVALS: u64 = 24_000_000;
/// Of which the classic construction and local search that start the large search.
const CLASSIC_START_EVALS: u64 = 12_000_000;

/// Longest block of consecutive passes moved between routes at once.
const MAX_BLOCK: usize = 8;

/// Above this many tasks the search uses candidate lists (nearest bidders, neighbour owners).
const LARGE: usize = 300;

/// For each task, the `k` capable vehicles with the cheapest trip from their start to it.
fn nearest_bidders(p: &Problem<'_>, k: usize) -> Vec<Vec<u32>> {
    (0..p.n() as u32)
        .map(|t| {
            let mut c: Vec<(f64, u32)> = p.tasks[t as usize]
                .eligible
                .iter()
                .map(|&v| {
                    let go = p
                        .dirs(t)
                        .map(|r| p.travel(v as usize, p.start(v as usize), p.ends(t, r).0))
                        .fold(f64::INFINITY, f64::min);
                    (go, v)
                })
                .collect();
            c.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            c.truncate(k);
            c.into_iter().map(|x| x.1).collect()
        })
        .collect()
}

/// For each task, its `k` nearest tasks by midpoint distance (candidate filter only).
fn neighbour_lists(p: &Problem<'_>, tasks: &[Task], k: usize) -> Vec<Vec<u32>> {
    let mids: Vec<(f64, f64)> = p
        .tasks
        .iter()
        .map(|d| {
            let t = &tasks[d.orig];
            let m = t.entry.lerp(t.exit, 0.5);
            (m.east, m.north)
        })
        .collect();
    let n = mids.len();
    let mut out = Vec::with_capacity(n);
    let mut buf: Vec<(f64, u32)> = Vec::with_capacity(n);
    for i in 0..n {
        buf.clear();
        for j in 0..n {
            if i != j {
                let d = (mids[i].0 - mids[j].0).powi(2) + (mids[i].1 - mids[j].1).powi(2);
                buf.push((d, j as u32));
            }
        }
        let kk = k.min(buf.len());
        if kk > 0 && kk < buf.len() {
            buf.select_nth_unstable_by(kk - 1, |a, b| a.0.total_cmp(&b.0));
        }
        out.push(buf[..kk].iter().map(|x| x.1).collect());
    }
    out
}

/// A search's result: the solution, the lower bound when the search computed it (for all the
/// tasks), and the large-instance search's figures.
pub(crate) struct SearchOut {
    pub sol: Sol,
    pub bound: Option<f64>,
    pub stats: Option<LnsStats>,
    /// The time budget ran out with tasks unplaced, and the greedy completion placed them.
    pub fallback_used: bool,
}

/// The greedy repair: each unplaced task appended to the capable vehicle that would finish it
/// earliest within its endurance and energy (no search, `O(tasks × vehicles)`). Returns whether
/// it placed any.
pub(crate) fn greedy_complete(p: &Problem<'_>, s: &mut Sol) -> bool {
    let mut left = Vec::new();
    let mut any = false;
    for t in std::mem::take(&mut s.unassigned) {
        let mut best: Option<(f64, usize, bool)> = None;
        for &v in &p.tasks[t as usize].eligible {
            let v = v as usize;
            let end = s.routes[v].len().max(s.pinned[v]);
            if let Some((_, r, nt)) = p.best_insert(v, &s.routes[v], s.time[v], end, t)
                && best.is_none_or(|b| nt < b.0)
            {
                best = Some((nt, v, r));
            }
        }
        match best {
            Some((_, v, r)) => {
                s.routes[v].push((t, r));
                s.refresh(p, v);
                any = true;
            }
            None => left.push(t),
        }
    }
    s.unassigned = left;
    any
}

/// Run the whole search from `init` (which may already hold pinned visits and a warm start:
/// its `unassigned` tasks are inserted first). `tasks` (the caller's slice) enables the
/// neighbour lists on large instances.
pub(crate) fn search(
    p: &Problem<'_>,
    init: Sol,
    cfg: &AllocConfig,
    tasks: Option<&[Task]>,
    limits: &Limits<'_>,
) -> SearchOut {
    let large = match cfg.strategy {
        Strategy::Auto => p.n() > LARGE,
        Strategy::Classic => false,
        Strategy::Lns => true,
    };
    match tasks {
        Some(ts) if large => {
            let all: Vec<u32> = (0..p.n() as u32).collect();
            let lb = bound::bound_for(p, &all).value_s;
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            let mut lns = Lns::new(p, ts);
            let mut s = init;
            for v in 0..p.m() {
                s.refresh(p, v);
            }
            // Start from the classic construction and local search (measured: 299 s after it
            // on the 2000 x 100 bench, against 413 s from the LNS's own far-first
            // construction), then ruin and recreate with what is left.
            let lim = Limits {
                max_evals: p
                    .evals
                    .get()
                    .saturating_add(CLASSIC_START_EVALS)
                    .min(limits.max_evals),
                deadline: limits.deadline,
            };
            s = classic_search(p, s, cfg, tasks, &lim);
            // Whatever the classic search could not place is inserted by the LNS construction
            // (cheap insertion, no search: the greedy repair when the budget cut the start).
            let cut = limits.expired() && !s.unassigned.is_empty();
            lns.construct(&mut s, lb * 1.05, &mut rng);
            let mut stats = LnsStats {
                construct_makespan: s.makespan(),
                ..Default::default()
            };
            let mut sol = lns.improve(s, lb, &mut rng, limits, &mut stats);
            let fallback_used = cut || (limits.expired() && greedy_complete(p, &mut sol));
            SearchOut {
                sol,
                bound: Some(lb),
                stats: Some(stats),
                fallback_used,
            }
        }
        _ => {
            let mut sol = classic_search(p, init, cfg, tasks, limits);
            let fallback_used = limits.expired() && greedy_complete(p, &mut sol);
            SearchOut {
                sol,
                bound: None,
                stats: None,
                fallback_used,
            }
        }
    }
}

/// The construction, local search and (small instances) restarts with ruin-and-recreate.
fn classic_search(
    p: &Problem<'_>,
    init: Sol,
    cfg: &AllocConfig,
    tasks: Option<&[Task]>,
    limits: &Limits<'_>,
) -> Sol {
    let n = p.n();
    let (restarts, perturbations) = match cfg.effort {
        Effort::Fixed {
            restarts,
            perturbations,
        } => (restarts.max(1), perturbations),
        Effort::Auto => {
            if n <= 12 {
                (3, 30)
            } else if n <= 40 {
                (2, 3)
            } else if n <= LARGE {
                (2, 4)
            } else {
                (1, 0)
            }
        }
    };
    let start_evals = p.evals.get();
    let neighbours = match tasks {
        Some(ts) if n > LARGE => Some(neighbour_lists(p, ts, 12)),
        _ => None,
    };
    let bidders = (n > LARGE).then(|| nearest_bidders(p, 20));
    let _ = start_evals;
    let mut se = Search {
        p,
        budget: limits.max_evals,
        limits,
        near: None,
        bidders,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut best: Option<Sol> = None;
    let base_order = init.unassigned.clone();
    for r in 0..restarts {
        let mut order = base_order.clone();
        match r {
            // Most constrained first (fewest capable vehicles), then longest work first (LPT).
            0 => order.sort_by(|&a, &b| {
                let (da, db) = (&p.tasks[a as usize], &p.tasks[b as usize]);
                da.eligible
                    .len()
                    .cmp(&db.eligible.len())
                    .then(db.len.total_cmp(&da.len))
                    .then(a.cmp(&b))
            }),
            // Longest first regardless of class.
            1 => order.sort_by(|&a, &b| {
                let (da, db) = (&p.tasks[a as usize], &p.tasks[b as usize]);
                db.len.total_cmp(&da.len).then(a.cmp(&b))
            }),
            _ => order.shuffle(&mut rng),
        }
        let mut s = init.clone();
        for v in 0..p.m() {
            s.refresh(p, v);
        }
        se.construct(&mut s, &order);
        se.local_search(&mut s, &neighbours);
        // Iterated local search with threshold acceptance: a perturbed solution replaces the
        // current one when it is at most 2 % worse in makespan; the best is kept aside.
        let mut run_best = s.clone();
        let mut cur = s;
        for _ in 0..perturbations {
            if se.out_of_budget() {
                break;
            }
            let mut cand = cur.clone();
            se.perturb(&mut cand, &mut rng);
            se.local_search(&mut cand, &neighbours);
            let (ck, rk) = (cand.key(p), run_best.key(p));
            if better(ck, rk) {
                run_best = cand.clone();
            }
            if ck.0 <= rk.0 && ck.1 <= rk.1 * 1.02 {
                cur = cand;
            } else {
                cur = run_best.clone();
            }
        }
        if best
            .as_ref()
            .is_none_or(|b| better(run_best.key(p), b.key(p)))
        {
            best = Some(run_best);
        }
        if se.out_of_budget() {
            break;
        }
    }
    best.unwrap_or(init)
}
