//! Internal form of an allocation instance: task end nodes, per-class travel times (a dense
//! table for small instances, direct calls to the model for large ones), route evaluation and
//! insertion/removal deltas shared by the heuristic, the exact solver and the bound.

use crate::cost::{CostClass, HeadlandCost, Located, Stop, TravelCost};
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::export::{ExportedEnergy, ExportedEnergyClass};
use crate::model::{Direction, Task, Vehicle, eligible};
use crate::plan::{Leg, Plan, Route, UnassignedReason, UnassignedTask};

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

/// The energy side of an instance, in "energy-seconds" of each vehicle's transit power: a
/// route's energy is `P_transit · (route time + Σ extra)` where a pass's `extra` is its energy
/// over the transit power minus its work time, so the check is
/// `route time + Σ extra ≤ remaining / P_transit` and costs table look-ups only.
#[derive(Debug, Clone)]
pub(crate) struct EnergyData {
    transit_w: Vec<f64>,
    eclass_of: Vec<usize>,
    /// Per energy class, per caller task (orig index), forward and reverse, J.
    work_j: Vec<Vec<[f64; 2]>>,
    /// Per energy class, per internal node `2 t + rev`, extra energy-seconds.
    extra: Vec<Vec<f64>>,
    /// Per vehicle, remaining energy in its energy-seconds.
    cap_es: Vec<f64>,
    remaining_j: Vec<f64>,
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
        // Single-task endurance filter.
        let n = p.tasks.len();
        let mut keep = vec![true; n];
        for (k, keep_k) in keep.iter_mut().enumerate() {
            let elig: Vec<u32> = p.tasks[k]
                .eligible
                .iter()
                .copied()
                .filter(|&v| {
                    let v = v as usize;
                    let t = k as u32;
                    p.dirs(t).any(|r| {
                        let route = [(t, r)];
                        let time = p.route_time(v, &route);
                        time.is_finite() && p.fits(v, &route, time)
                    })
                })
                .collect();
            if elig.is_empty() {
                *keep_k = false;
            }
            p.tasks[k].eligible = elig;
        }
        if keep.iter().any(|k| !k) {
            // Rebuild without the tasks beyond every endurance.
            let mut tasks = Vec::new();
            let mut stops = Vec::new();
            for (k, t) in p.tasks.iter().enumerate() {
                if keep[k] {
                    tasks.push(t.clone());
                    stops.push(p.stops[2 * k]);
                    stops.push(p.stops[2 * k + 1]);
                } else {
                    unassigned.push(UnassignedTask {
                        task_id: all_tasks[t.orig].id.clone(),
                        reason: UnassignedReason::BeyondEveryEndurance,
                    });
                }
            }
            stops.extend_from_slice(&p.stops[2 * n..]);
            p.tasks = tasks;
            p.stops = stops;
            p.nnodes = p.stops.len();
            p.build_dense(classes.len())?;
        }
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

    /// Remaining energy of `v` in its energy-seconds (with tolerance); infinite without an
    /// energy model.
    pub fn ecap(&self, v: usize) -> f64 {
        match &self.energy {
            Some(e) => e.cap_es[v] * (1.0 + EPS) + EPS,
            None => f64::INFINITY,
        }
    }

    /// Extra energy-seconds of task `t` in direction `rev` for `v` (0 without energy).
    #[inline]
    pub fn extra(&self, v: usize, t: u32, rev: bool) -> f64 {
        match &self.energy {
            Some(e) => e.extra[e.eclass_of[v]][2 * t as usize + usize::from(rev)],
            None => 0.0,
        }
    }

    /// Σ extra over a route.
    pub fn route_extra(&self, v: usize, route: &[Visit]) -> f64 {
        match &self.energy {
            Some(e) => {
                let x = &e.extra[e.eclass_of[v]];
                route
                    .iter()
                    .map(|&(t, r)| x[2 * t as usize + usize::from(r)])
                    .sum()
            }
            None => 0.0,
        }
    }

    /// Does `route` (of time `time`) fit `v`'s endurance and energy?
    pub fn fits(&self, v: usize, route: &[Visit], time: f64) -> bool {
        time <= self.endurance(v)
            && (self.energy.is_none() || time + self.route_extra(v, route) <= self.ecap(v))
    }

    /// Energy of a route of time `time`, J (`None` without an energy model).
    pub fn route_energy_j(&self, v: usize, route: &[Visit], time: f64) -> Option<f64> {
        self.energy
            .as_ref()
            .map(|e| e.transit_w[v] * (time + self.route_extra(v, route)))
    }

    fn fill_extra(&mut self) {
        let Some(mut e) = self.energy.take() else {
            return;
        };
        let nclass = e.work_j.len();
        e.extra = (0..nclass)
            .map(|c| {
                let rep = e.eclass_of.iter().position(|&x| x == c).unwrap_or(0);
                let mut x = vec![0.0; 2 * self.tasks.len()];
                for (k, d) in self.tasks.iter().enumerate() {
                    for rev in [false, true] {
                        let wj = e.work_j[c][d.orig][usize::from(rev)];
                        x[2 * k + usize::from(rev)] =
                            wj / e.transit_w[rep] - self.work(rep, k as u32);
                    }
                }
                x
            })
            .collect();
        self.energy = Some(e);
    }

    /// The energy part of an export, tasks in the caller's order.
    pub fn energy_export(&self, _ntasks: usize) -> Option<ExportedEnergy> {
        let e = self.energy.as_ref()?;
        let classes = e
            .work_j
            .iter()
            .enumerate()
            .map(|(c, w)| {
                let rep = e.eclass_of.iter().position(|&x| x == c).unwrap_or(0);
                ExportedEnergyClass {
                    transit_power_w: e.transit_w[rep],
                    work_j: w.clone(),
                }
            })
            .collect();
        Some(ExportedEnergy {
            class_of_vehicle: e.eclass_of.clone(),
            classes,
            remaining_j: e.remaining_j.clone(),
        })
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

    fn prev_node(&self, v: usize, route: &[Visit], pos: usize) -> usize {
        if pos == 0 {
            self.start(v)
        } else {
            let (t, r) = route[pos - 1];
            self.ends(t, r).1
        }
    }
    fn next_node(&self, v: usize, route: &[Visit], pos: usize) -> Option<usize> {
        if pos < route.len() {
            let (t, r) = route[pos];
            Some(self.ends(t, r).0)
        } else if self.ret {
            Some(self.start(v))
        } else {
            None
        }
    }

    /// Best directions for the visits of `route` in their order (the first `pinned` keep
    /// theirs): a two-state dynamic programme, exact for the order. Returns the time and the
    /// re-directed route.
    pub fn best_directions(&self, v: usize, route: &[Visit], pinned: usize) -> (f64, Vec<Visit>) {
        let l = route.len();
        if l == 0 {
            return (self.route_time(v, route), Vec::new());
        }
        let allowed = |k: usize, r: bool| {
            if k < pinned {
                route[k].1 == r
            } else {
                self.dirs(route[k].0).any(|x| x == r)
            }
        };
        let start = self.start(v);
        let mut f = vec![[f64::INFINITY; 2]; l];
        let mut from = vec![[0u8; 2]; l];
        for r in [false, true] {
            if allowed(0, r) {
                let (t, _) = route[0];
                f[0][usize::from(r)] = self.travel(v, start, self.ends(t, r).0) + self.work(v, t);
            }
        }
        for k in 1..l {
            let (t, _) = route[k];
            let (pt, _) = route[k - 1];
            for r in [false, true] {
                if !allowed(k, r) {
                    continue;
                }
                let entry = self.ends(t, r).0;
                for pr in [false, true] {
                    let base = f[k - 1][usize::from(pr)];
                    if !base.is_finite() {
                        continue;
                    }
                    let val = base + self.travel(v, self.ends(pt, pr).1, entry) + self.work(v, t);
                    if val < f[k][usize::from(r)] {
                        f[k][usize::from(r)] = val;
                        from[k][usize::from(r)] = u8::from(pr);
                    }
                }
            }
        }
        let (tl, _) = route[l - 1];
        let mut best = (f64::INFINITY, false);
        for r in [false, true] {
            let base = f[l - 1][usize::from(r)];
            if base.is_finite() {
                let back = if self.ret {
                    self.travel(v, self.ends(tl, r).1, start)
                } else {
                    0.0
                };
                if base + back < best.0 {
                    best = (base + back, r);
                }
            }
        }
        if !best.0.is_finite() {
            return (self.route_time(v, route), route.to_vec());
        }
        let mut out = route.to_vec();
        let mut r = best.1;
        for k in (0..l).rev() {
            out[k].1 = r;
            r = from[k][usize::from(r)] == 1;
        }
        if !self.fits(v, &out, best.0) {
            // The fastest directions break the energy limit: callers see no improvement.
            return (f64::INFINITY, route.to_vec());
        }
        (best.0, out)
    }

    /// Best 2-opt move of `route` (time `time`) at positions `>= first`: reverse `route[i..=j]`,
    /// flipping each pass (`flip`, when all allow it) or keeping their directions. Each candidate
    /// costs O(1) through prefix times, suffix times and the reversed block's time grown one pass
    /// at a time. Returns `(i, j, flip, new_time)` of the best improving move.
    pub fn best_two_opt(
        &self,
        v: usize,
        route: &[Visit],
        time: f64,
        first: usize,
    ) -> Option<(usize, usize, bool, f64)> {
        let l = route.len();
        if l < first + 2 {
            return None;
        }
        let start = self.start(v);
        let ends = |k: usize, flip: bool| {
            let (t, r) = route[k];
            self.ends(t, r ^ flip)
        };
        // pre[k]: time on leaving visit k−1 (at its exit); pre[0] = 0 at the start.
        let mut pre = vec![0.0; l + 1];
        let mut at = start;
        for k in 0..l {
            let (i, o) = ends(k, false);
            pre[k + 1] = pre[k] + self.travel(v, at, i) + self.work(v, route[k].0);
            at = o;
        }
        // tail[k]: time from standing at visit k's entry to the end of the route.
        let mut tail = vec![0.0; l + 1];
        for k in (0..l).rev() {
            let o = ends(k, false).1;
            let after = if k + 1 < l {
                self.travel(v, o, ends(k + 1, false).0) + tail[k + 1]
            } else if self.ret {
                self.travel(v, o, start)
            } else {
                0.0
            };
            tail[k] = self.work(v, route[k].0) + after;
        }
        let cap = self.endurance(v);
        let ecap = self.ecap(v);
        let base_extra = self.route_extra(v, route);
        let flip_extra = |k: usize| {
            let (t, r) = route[k];
            self.extra(v, t, !r) - self.extra(v, t, r)
        };
        let mut best: Option<(usize, usize, bool, f64)> = None;
        for i in first..l {
            let prev = if i == 0 { start } else { ends(i - 1, false).1 };
            for flip in [true, false] {
                let mut internal = self.work(v, route[i].0);
                let mut dextra = if flip { flip_extra(i) } else { 0.0 };
                let reversible = |k: usize| {
                    let d = &self.tasks[route[k].0 as usize];
                    d.fwd && d.rev
                };
                if flip && !reversible(i) {
                    continue;
                }
                for j in i + 1..l {
                    if flip && !reversible(j) {
                        break;
                    }
                    // New block order: j, j−1, …, i.
                    internal += self.work(v, route[j].0)
                        + self.travel(v, ends(j, flip).1, ends(j - 1, flip).0);
                    if flip {
                        dextra += flip_extra(j);
                    }
                    let first_entry = ends(j, flip).0;
                    let last_exit = ends(i, flip).1;
                    let after = if j + 1 < l {
                        self.travel(v, last_exit, ends(j + 1, false).0) + tail[j + 1]
                    } else if self.ret {
                        self.travel(v, last_exit, start)
                    } else {
                        0.0
                    };
                    let nt = pre[i] + self.travel(v, prev, first_entry) + internal + after;
                    if nt < time - EPS * (1.0 + time)
                        && nt <= cap
                        && nt + base_extra + dextra <= ecap
                        && best.is_none_or(|b| nt < b.3 - EPS)
                    {
                        best = Some((i, j, flip, nt));
                    }
                }
            }
        }
        best
    }

    /// Change of route time when removing the visit at `pos`.
    pub fn remove_delta(&self, v: usize, route: &[Visit], pos: usize) -> f64 {
        let prev = self.prev_node(v, route, pos);
        let (t, r) = route[pos];
        let (i, o) = self.ends(t, r);
        let mut d = -(self.travel(v, prev, i) + self.work(v, t));
        if let Some(nx) = self.next_node(v, route, pos + 1) {
            d += self.travel(v, prev, nx) - self.travel(v, o, nx);
        }
        d
    }

    /// Best feasible insertion of `t` into `route` (time `time`) at a position `>= first`:
    /// `(pos, rev, new_time)` minimising the new time.
    pub fn best_insert(
        &self,
        v: usize,
        route: &[Visit],
        time: f64,
        first: usize,
        t: u32,
    ) -> Option<(usize, bool, f64)> {
        if !self.can(v, t) {
            return None;
        }
        let cap = self.endurance(v);
        let ecap = self.ecap(v) - self.route_extra(v, route);
        let mut best: Option<(usize, bool, f64)> = None;
        let work = self.work(v, t);
        for pos in first..=route.len() {
            let prev = self.prev_node(v, route, pos);
            let next = self.next_node(v, route, pos);
            let skip = next.map_or(0.0, |nx| self.travel(v, prev, nx));
            for rev in self.dirs(t) {
                let (i, o) = self.ends(t, rev);
                let mut d = self.travel(v, prev, i) + work - skip;
                if let Some(nx) = next {
                    d += self.travel(v, o, nx);
                }
                let nt = time + d;
                if nt <= cap
                    && nt.is_finite()
                    && nt + self.extra(v, t, rev) <= ecap
                    && best.is_none_or(|b| nt < b.2 - EPS)
                {
                    best = Some((pos, rev, nt));
                }
            }
        }
        best
    }

    /// Entry node, exit node and internal time (work plus travel inside) of `block` driven by
    /// `v` as given or reversed (order reversed, each pass flipped).
    pub fn block_cost(&self, v: usize, block: &[Visit], reversed: bool) -> (usize, usize, f64) {
        let mut internal = 0.0;
        let mut first = None;
        let mut at = 0;
        let mut step = |t: u32, r: bool, internal: &mut f64| {
            let (i, o) = self.ends(t, r);
            match first {
                None => first = Some(i),
                Some(_) => *internal += self.travel(v, at, i),
            }
            *internal += self.work(v, t);
            at = o;
        };
        if reversed {
            for &(t, r) in block.iter().rev() {
                step(t, !r, &mut internal);
            }
        } else {
            for &(t, r) in block {
                step(t, r, &mut internal);
            }
        }
        (first.unwrap_or(at), at, internal)
    }

    /// Change of route time when removing `route[i..j]`.
    pub fn remove_block_delta(&self, v: usize, route: &[Visit], i: usize, j: usize) -> f64 {
        let prev = self.prev_node(v, route, i);
        let (en, ex, internal) = self.block_cost(v, &route[i..j], false);
        let mut d = -(self.travel(v, prev, en) + internal);
        if let Some(nx) = self.next_node(v, route, j) {
            d += self.travel(v, prev, nx) - self.travel(v, ex, nx);
        }
        d
    }

    /// Best feasible insertion of `block` (as is, or reversed when every pass allows it) into
    /// `route` at a position `>= first`: `(pos, reversed, new_time)`.
    pub fn best_block_insert(
        &self,
        v: usize,
        route: &[Visit],
        time: f64,
        first: usize,
        block: &[Visit],
    ) -> Option<(usize, bool, f64)> {
        if block.iter().any(|&(t, _)| !self.can(v, t)) {
            return None;
        }
        let can_flip = block
            .iter()
            .all(|&(t, _)| self.tasks[t as usize].fwd && self.tasks[t as usize].rev);
        let orient: Vec<(bool, (usize, usize, f64), f64)> = [false, true]
            .into_iter()
            .filter(|&r| !r || can_flip)
            .map(|r| {
                let x: f64 = block.iter().map(|&(t, d)| self.extra(v, t, d ^ r)).sum();
                (r, self.block_cost(v, block, r), x)
            })
            .collect();
        let cap = self.endurance(v);
        let ecap = self.ecap(v) - self.route_extra(v, route);
        let mut best: Option<(usize, bool, f64)> = None;
        for pos in first..=route.len() {
            let prev = self.prev_node(v, route, pos);
            let next = self.next_node(v, route, pos);
            let skip = next.map_or(0.0, |nx| self.travel(v, prev, nx));
            for &(r, (en, ex, internal), x) in &orient {
                let mut d = self.travel(v, prev, en) + internal - skip;
                if let Some(nx) = next {
                    d += self.travel(v, ex, nx);
                }
                let nt = time + d;
                if nt <= cap
                    && nt.is_finite()
                    && nt + x <= ecap
                    && best.is_none_or(|b| nt < b.2 - EPS)
                {
                    best = Some((pos, r, nt));
                }
            }
        }
        best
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

/// Per-vehicle transit power, energy classes (kind, speed), pass energies and capacities.
fn energy_data(
    tasks: &[Task],
    vehicles: &[Vehicle],
    e: &EnergyInput,
) -> Result<EnergyData, AllocError> {
    let mut keys: Vec<(crate::model::VehicleKind, u64)> = Vec::new();
    let mut eclass_of = Vec::with_capacity(vehicles.len());
    let mut transit_w = Vec::with_capacity(vehicles.len());
    let mut cap_es = Vec::with_capacity(vehicles.len());
    let mut remaining_j = Vec::with_capacity(vehicles.len());
    for (i, v) in vehicles.iter().enumerate() {
        let key = (v.kind, v.speed_mps.to_bits());
        let c = match keys.iter().position(|k| *k == key) {
            Some(c) => c,
            None => {
                keys.push(key);
                keys.len() - 1
            }
        };
        eclass_of.push(c);
        let w = e.model.transit_power_w(v.kind, v.speed_mps);
        if !(w.is_finite() && w > 0.0) {
            return Err(AllocError::InvalidVehicle {
                id: v.id.clone(),
                reason: format!("the energy model gives a transit power of {w} W"),
            });
        }
        transit_w.push(w);
        let rj = e.remaining_of(i, v);
        remaining_j.push(rj);
        cap_es.push(rj / w);
    }
    let work_j = keys
        .iter()
        .map(|key| {
            let rep = vehicles
                .iter()
                .find(|v| (v.kind, v.speed_mps.to_bits()) == *key)
                .unwrap_or(&vehicles[0]);
            tasks
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    [
                        e.task_energy_j(rep, k, t, Direction::Forward),
                        e.task_energy_j(rep, k, t, Direction::Reverse),
                    ]
                })
                .collect()
        })
        .collect();
    Ok(EnergyData {
        transit_w,
        eclass_of,
        work_j,
        extra: Vec::new(),
        cap_es,
        remaining_j,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::HeadlandCost;
    use crate::model::{PassDirection, Point, Requirement, VehicleKind, WorkKind};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn two_opt_and_direction_times_match_full_evaluation() {
        let h = HeadlandCost::parallel(Point::new(0.0, 0.0), 0.1, 2.5, 30.0, 12, 1.77);
        let tasks: Vec<Task> = (0..12)
            .map(|i| {
                let l = h.inter_rows[i];
                Task {
                    id: format!("t{i}"),
                    inter_row: i as u32,
                    segment: None,
                    work: WorkKind::Scouting,
                    direction: if i % 4 == 3 {
                        PassDirection::Forward
                    } else {
                        PassDirection::Either
                    },
                    length_m: 30.0,
                    entry: l.end_a,
                    exit: l.end_b,
                    requirement: Requirement::Either,
                }
            })
            .collect();
        let vehicles = vec![Vehicle {
            id: "u".into(),
            kind: VehicleKind::Ugv,
            capabilities: [WorkKind::Scouting].into(),
            speed_mps: 1.5,
            endurance_s: f64::INFINITY,
            start: Point::new(-5.0, -3.0),
            start_inter_row: None,
        }];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for ret in [true, false] {
            let all: Vec<usize> = (0..tasks.len()).collect();
            let (p, _) = Problem::new(&tasks, &vehicles, &h, ret, &all).unwrap();
            for _ in 0..50 {
                let mut route: Vec<Visit> = (0..12u32)
                    .map(|t| (t, t % 4 != 3 && rng.random::<bool>()))
                    .collect();
                for i in (1..route.len()).rev() {
                    route.swap(i, rng.random_range(0..=i));
                }
                let time = p.route_time(0, &route);
                let first = rng.random_range(0..3);
                if let Some((i, j, flip, nt)) = p.best_two_opt(0, &route, time, first) {
                    assert!(i >= first && j > i && nt < time);
                    let mut r2 = route.clone();
                    r2[i..=j].reverse();
                    if flip {
                        for e in &mut r2[i..=j] {
                            e.1 = !e.1;
                        }
                    }
                    assert!(
                        (p.route_time(0, &r2) - nt).abs() < 1e-9,
                        "2-opt time mismatch"
                    );
                    // Fixed directions are kept.
                    assert!(r2.iter().all(|&(t, r)| p.dirs(t).any(|x| x == r)));
                }
                let (dt, dr) = p.best_directions(0, &route, first);
                assert!((p.route_time(0, &dr) - dt).abs() < 1e-9);
                assert!(dt <= time + 1e-9);
                assert_eq!(&dr[..first], &route[..first]);
            }
        }
    }
}
