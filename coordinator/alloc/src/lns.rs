//! Large-instance search: ruin and recreate against a makespan target (used above
//! [`crate::solve`]'s `LARGE` tasks).
//!
//! The min-max objective is flat almost everywhere (only the latest route counts), so the search
//! works on a target `τ` instead: it minimises the total excess `Σ_v max(0, T_v − τ)` of the route
//! times over `τ` (then the total time), which every route above the target feels. Each time the
//! excess reaches zero the solution's makespan is below `τ`: it is kept as the best and `τ` drops
//! to 1 % below it (measured against 0.3 % and 3 %: 306 s against 312 s at 0.8 s).
//!
//! - construction: every task, farthest first (its best single round trip), inserted where it
//!   adds the least excess, then the least time, among its candidate vehicles (the owners of its
//!   nearest tasks and the vehicles starting nearest), with `τ` the lower bound plus 5 %;
//! - ruin: strings (runs of consecutive passes) around a seed pass taken from a route above the
//!   target, and around its nearest tasks in up to three other routes (string removal, as in
//!   Christiaens & Vanden Berghe's SISR);
//! - recreate: the removed passes, in a random, farthest-first or most-constrained-first order,
//!   each at its cheapest position (excess, then time) among the candidate routes, near its
//!   neighbours (granular positions) or at either end; then the directions of each changed route
//!   are re-chosen exactly for its order;
//! - acceptance: not worse in `W · excess + total time` (plateaus pass), otherwise reverted.
//!
//! Nearest tasks are ranked by the cost model's own travel time between them (both ways, both
//! directions), among the 40 nearest by midpoint. The effort is bounded by a count of
//! travel-time evaluations and, when the caller passes one, a time budget on its clock.

use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::model::Task;
use crate::problem::{EPS, Problem, Visit};
use crate::solution::{Sol, nearest_bidders};

/// Weight of the excess over the target against the total time.
const W: f64 = 1000.0;
/// The target drops this far below each solution that meets it.
const STEP: f64 = 0.01;
/// Candidates ranked by travel among this many nearest by midpoint.
const PRE_NEIGHBOURS: usize = 40;
/// Nearest tasks kept per task.
const NEIGHBOURS: usize = 12;
/// Nearest-start vehicles per task: the first `NEAR_BIDDERS` always bid, the rest only when
/// none of those has room under the target.
const BIDDERS: usize = 24;
const NEAR_BIDDERS: usize = 8;
/// Longest string removed from one route.
const MAX_STRING: usize = 10;
/// Routes ruined per iteration at most.
const MAX_ROUTES: usize = 4;

/// What stops the search (evaluation count, caller's clock).
pub(crate) trait StopRule {
    fn stop(&self, p: &Problem<'_>) -> bool;
}

pub(crate) struct Lns<'p, 'a> {
    p: &'p Problem<'a>,
    neigh: Vec<Vec<u32>>,
    bidders: Vec<Vec<u32>>,
    /// Round-trip time of each task on its best vehicle (for the far-first order).
    far: Vec<f64>,
    owner: Vec<u32>,
    pos: Vec<u32>,
    xsum: Vec<f64>,
    tau: f64,
    /// Construction mode: an insertion that would end above the target is scored by the
    /// route's resulting time (earliest finish first) rather than by the excess it adds.
    building: bool,
}

/// Outcome figures of a run (for the module docs' measurements and the bench).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct LnsStats {
    pub construct_makespan: f64,
    pub iterations: u64,
    pub accepted: u64,
    pub improvements: u64,
}

const NONE: u32 = u32::MAX;

impl<'p, 'a> Lns<'p, 'a> {
    pub fn new(p: &'p Problem<'a>, tasks: &[Task]) -> Self {
        let n = p.n();
        let far: Vec<f64> = (0..n as u32)
            .map(|t| {
                p.tasks[t as usize]
                    .eligible
                    .iter()
                    .flat_map(|&v| p.dirs(t).map(move |r| (v as usize, r)))
                    .map(|(v, r)| p.route_time(v, &[(t, r)]))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let bidders = nearest_bidders(p, BIDDERS);
        let neigh = neighbours(p, tasks);
        Self {
            p,
            neigh,
            bidders,
            far,
            owner: vec![NONE; n],
            pos: vec![0; n],
            xsum: vec![0.0; p.m()],
            tau: 0.0,
            building: false,
        }
    }

    fn excess(&self, t: f64) -> f64 {
        (t - self.tau).max(0.0)
    }

    fn objective(&self, s: &Sol) -> f64 {
        let ex: f64 = s.time.iter().map(|&t| self.excess(t)).sum();
        let total: f64 = s.time.iter().sum();
        W * ex + total + W * W * s.unassigned.len() as f64
    }

    fn reindex(&mut self, s: &Sol, v: usize) {
        for (i, &(t, _)) in s.routes[v].iter().enumerate() {
            self.owner[t as usize] = v as u32;
            self.pos[t as usize] = i as u32;
        }
        self.xsum[v] = self.p.route_extra(v, &s.routes[v]);
    }

    /// Best position for `t`: among the owners of its neighbours and its nearest bidders, then
    /// (when those add excess) the farther bidders, then (when none can take it at all) every
    /// capable vehicle: `(score, v, pos, rev, new_time)`.
    fn place(
        &self,
        s: &Sol,
        t: u32,
        rng: &mut ChaCha8Rng,
    ) -> Option<(f64, usize, usize, bool, f64)> {
        let p = self.p;
        let mut cands: Vec<u32> = Vec::with_capacity(NEIGHBOURS + BIDDERS);
        for &u in &self.neigh[t as usize] {
            let o = self.owner[u as usize];
            if o != NONE {
                cands.push(o);
            }
        }
        let b = &self.bidders[t as usize];
        cands.extend_from_slice(&b[..b.len().min(NEAR_BIDDERS)]);
        cands.sort_unstable();
        cands.dedup();
        let mut best = self.best_insertion(s, t, &cands, rng);
        if best.is_none_or(|x| x.0 >= W * EPS) && b.len() > NEAR_BIDDERS {
            let far: Vec<u32> = b[NEAR_BIDDERS..]
                .iter()
                .copied()
                .filter(|v| !cands.contains(v))
                .collect();
            if let Some(x) = self.best_insertion(s, t, &far, rng)
                && best.is_none_or(|y| x.0 < y.0)
            {
                best = Some(x);
            }
        }
        if best.is_none() {
            best = self.best_insertion(s, t, &p.tasks[t as usize].eligible, rng);
        }
        best
    }

    /// Best position for `t` among the vehicles `cands`: `(score, v, pos, rev, new_time)`.
    fn best_insertion(
        &self,
        s: &Sol,
        t: u32,
        cands: &[u32],
        rng: &mut ChaCha8Rng,
    ) -> Option<(f64, usize, usize, bool, f64)> {
        let p = self.p;
        let work_of = |v: usize| p.work(v, t);
        let mut best: Option<(f64, usize, usize, bool, f64)> = None;
        let mut positions: Vec<usize> = Vec::with_capacity(2 * NEIGHBOURS + 2);
        for &v in cands {
            let v = v as usize;
            if !p.can(v, t) {
                continue;
            }
            let route = &s.routes[v];
            let first = s.pinned[v];
            positions.clear();
            if route.len() <= 2 * NEIGHBOURS {
                positions.extend(first..=route.len());
            } else {
                positions.push(first);
                positions.push(route.len());
                for &u in &self.neigh[t as usize] {
                    if self.owner[u as usize] == v as u32 {
                        let i = self.pos[u as usize] as usize;
                        positions.push(i.max(first));
                        positions.push((i + 1).max(first));
                    }
                }
                positions.sort_unstable();
                positions.dedup();
            }
            let time = s.time[v];
            let cap = p.endurance(v);
            let ecap = p.ecap(v) - self.xsum[v];
            let ex0 = self.excess(time);
            let work = work_of(v);
            for &pos in &positions {
                let prev = if pos == 0 {
                    p.start(v)
                } else {
                    let (u, r) = route[pos - 1];
                    p.ends(u, r).1
                };
                let next = if pos < route.len() {
                    let (u, r) = route[pos];
                    Some(p.ends(u, r).0)
                } else if p.ret {
                    Some(p.start(v))
                } else {
                    None
                };
                let skip = next.map_or(0.0, |nx| p.travel(v, prev, nx));
                for rev in p.dirs(t) {
                    let (i, o) = p.ends(t, rev);
                    let mut d = p.travel(v, prev, i) + work - skip;
                    if let Some(nx) = next {
                        d += p.travel(v, o, nx);
                    }
                    let nt = time + d;
                    if !(nt.is_finite() && nt <= cap && nt + p.extra(v, t, rev) <= ecap) {
                        continue;
                    }
                    // Small noise breaks ties between equivalent positions.
                    let noise = 1.0 + 0.02 * rng.random::<f64>();
                    let score = if self.building && nt > self.tau {
                        W * W + nt * noise
                    } else {
                        W * (self.excess(nt) - ex0) + d * noise
                    };
                    if best.is_none_or(|b| score < b.0) {
                        best = Some((score, v, pos, rev, nt));
                    }
                }
            }
        }
        best
    }

    fn insert(&mut self, s: &mut Sol, t: u32, rng: &mut ChaCha8Rng) -> bool {
        let Some((_, v, pos, rev, nt)) = self.place(s, t, rng) else {
            return false;
        };
        s.routes[v].insert(pos, (t, rev));
        s.time[v] = nt;
        self.reindex(s, v);
        true
    }

    /// Re-choose the directions of route `v` (exact for its order).
    fn redirect(&mut self, s: &mut Sol, v: usize) {
        let (dt, dr) = self.p.best_directions(v, &s.routes[v], s.pinned[v]);
        if dt < s.time[v] - EPS * (1.0 + s.time[v]) {
            s.routes[v] = dr;
            s.time[v] = dt;
            self.xsum[v] = self.p.route_extra(v, &s.routes[v]);
        }
    }

    /// Construction from `init` (pinned visits and a warm start kept), target `tau`.
    pub fn construct(&mut self, s: &mut Sol, tau: f64, rng: &mut ChaCha8Rng) {
        self.tau = tau;
        for v in 0..self.p.m() {
            self.reindex(s, v);
        }
        let mut order = std::mem::take(&mut s.unassigned);
        order.sort_by(|&a, &b| {
            let (da, db) = (&self.p.tasks[a as usize], &self.p.tasks[b as usize]);
            self.far[b as usize]
                .total_cmp(&self.far[a as usize])
                .then(da.eligible.len().cmp(&db.eligible.len()))
                .then(a.cmp(&b))
        });
        let mut left = Vec::new();
        self.building = true;
        for t in order {
            if !self.insert(s, t, rng) {
                left.push(t);
            }
        }
        self.building = false;
        for v in 0..self.p.m() {
            self.redirect(s, v);
            self.reindex(s, v);
        }
        s.unassigned = left;
    }

    /// Remove a string of up to `len` movable visits of route `v` that contains position `at`.
    fn remove_string(
        &mut self,
        s: &mut Sol,
        v: usize,
        at: usize,
        len: usize,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<u32>,
    ) {
        let first = s.pinned[v];
        let l = s.routes[v].len();
        if at < first || at >= l {
            return;
        }
        let len = len.min(l - first).max(1);
        // Start so that the string holds `at`.
        let lo = at.saturating_sub(len - 1).max(first);
        let hi = at.min(l - len);
        let start = if hi >= lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
        let end = (start + len).min(l);
        for (t, _) in s.routes[v].drain(start..end) {
            self.owner[t as usize] = NONE;
            out.push(t);
        }
        s.time[v] = self.p.route_time(v, &s.routes[v]);
        self.reindex(s, v);
    }

    /// Run from `s` (already constructed) until `stop`; returns the best solution found.
    pub fn improve(
        &mut self,
        mut s: Sol,
        lb: f64,
        rng: &mut ChaCha8Rng,
        stop: &dyn StopRule,
        stats: &mut LnsStats,
    ) -> Sol {
        let p = self.p;
        // The solution may come from elsewhere (the classic search between rounds).
        self.owner.iter_mut().for_each(|o| *o = NONE);
        for v in 0..p.m() {
            self.reindex(&s, v);
        }
        let key = |s: &Sol| {
            (
                s.unassigned.len(),
                s.time.iter().copied().fold(0.0, f64::max),
                s.time.iter().sum::<f64>(),
            )
        };
        let mut best = s.clone();
        let mut best_key = key(&best);
        self.tau = (best_key.1 * (1.0 - STEP)).max(lb);
        let mut cur_obj = self.objective(&s);
        let mut backup: Vec<(usize, Vec<Visit>, f64)> = Vec::new();
        let mut removed: Vec<u32> = Vec::new();
        let mut touched: Vec<usize> = Vec::new();
        while !stop.stop(p) {
            stats.iterations += 1;
            if !self.ruin(&mut s, rng, &mut backup, &mut removed, &mut touched) {
                break;
            }
            let un_before = s.unassigned.len();
            let mut order: Vec<u32> = removed.clone();
            order.append(&mut s.unassigned);
            match rng.random_range(0..3) {
                0 => order.shuffle(rng),
                1 => order.sort_by(|&a, &b| self.far[b as usize].total_cmp(&self.far[a as usize])),
                _ => order.sort_by_key(|&t| p.tasks[t as usize].eligible.len()),
            }
            let mut left = Vec::new();
            for t in order {
                // Remember the routes this iteration changes, to revert them.
                match self.place(&s, t, rng) {
                    Some((_, v, pos, rev, nt)) => {
                        if !touched.contains(&v) {
                            backup.push((v, s.routes[v].clone(), s.time[v]));
                            touched.push(v);
                        }
                        s.routes[v].insert(pos, (t, rev));
                        s.time[v] = nt;
                        self.reindex(&s, v);
                    }
                    None => left.push(t),
                }
            }
            s.unassigned = left;
            for &v in &touched {
                self.redirect(&mut s, v);
                self.reindex(&s, v);
            }
            let obj = self.objective(&s);
            if obj <= cur_obj + 1e-9 * (1.0 + cur_obj.abs()) && s.unassigned.len() <= un_before {
                cur_obj = obj;
                stats.accepted += 1;
                let k = key(&s);
                if k.0 < best_key.0
                    || (k.0 == best_key.0
                        && (k.1 < best_key.1 - EPS * (1.0 + k.1)
                            || (k.1 <= best_key.1 + EPS * (1.0 + k.1) && k.2 < best_key.2)))
                {
                    best = s.clone();
                    best_key = k;
                    stats.improvements += 1;
                }
                if s.time.iter().all(|&t| t <= self.tau) {
                    // Target met: aim 0.3 % lower.
                    self.tau = (k.1 * (1.0 - STEP)).max(lb * (1.0 - 1e-9));
                    cur_obj = self.objective(&s);
                }
            } else {
                self.revert(&mut s, &mut backup, &touched);
            }
        }
        best
    }

    /// Remove strings around a seed pass (from a route above the target most of the time) and
    /// around its nearest tasks in up to [`MAX_ROUTES`] routes, backing up each route touched.
    /// `false` when no route has a movable pass.
    fn ruin(
        &mut self,
        s: &mut Sol,
        rng: &mut ChaCha8Rng,
        backup: &mut Vec<(usize, Vec<Visit>, f64)>,
        removed: &mut Vec<u32>,
        touched: &mut Vec<usize>,
    ) -> bool {
        let p = self.p;
        // Seed: a route above the target (most of the time), else any non-empty one.
        let over: Vec<usize> = (0..p.m())
            .filter(|&v| s.time[v] > self.tau && s.routes[v].len() > s.pinned[v])
            .collect();
        let seed_route = if !over.is_empty() && rng.random::<f64>() < 0.9 {
            over[rng.random_range(0..over.len())]
        } else {
            let movable: Vec<usize> = (0..p.m())
                .filter(|&v| s.routes[v].len() > s.pinned[v])
                .collect();
            if movable.is_empty() {
                return false;
            }
            movable[rng.random_range(0..movable.len())]
        };
        let at = rng.random_range(s.pinned[seed_route]..s.routes[seed_route].len());
        let seed = s.routes[seed_route][at].0;
        backup.clear();
        removed.clear();
        touched.clear();
        let nroutes = rng.random_range(1..=MAX_ROUTES);
        let mut targets: Vec<(usize, u32)> = vec![(seed_route, seed)];
        for &u in &self.neigh[seed as usize] {
            if targets.len() >= nroutes {
                break;
            }
            let o = self.owner[u as usize];
            if o != NONE && targets.iter().all(|x| x.0 != o as usize) {
                targets.push((o as usize, u));
            }
        }
        for &(v, u) in &targets {
            backup.push((v, s.routes[v].clone(), s.time[v]));
            touched.push(v);
            let len = rng.random_range(1..=MAX_STRING);
            let at = self.pos[u as usize] as usize;
            self.remove_string(s, v, at, len, rng, removed);
        }
        true
    }

    /// Put back every touched route; whatever is then in no route is unassigned.
    fn revert(
        &mut self,
        s: &mut Sol,
        backup: &mut Vec<(usize, Vec<Visit>, f64)>,
        touched: &[usize],
    ) {
        let p = self.p;
        // Revert every touched route (in reverse so the first backup of each wins).
        for (v, r, t) in backup.drain(..).rev() {
            s.routes[v] = r;
            s.time[v] = t;
        }
        for &v in touched {
            self.reindex(s, v);
        }
        // Whatever is in no route is unassigned (the pool before this iteration).
        let mut inroute = vec![false; p.n()];
        for r in &s.routes {
            for &(t, _) in r {
                inroute[t as usize] = true;
            }
        }
        for (t, &inr) in inroute.iter().enumerate() {
            if !inr {
                self.owner[t] = NONE;
            }
        }
        s.unassigned = (0..p.n() as u32)
            .filter(|&t| !inroute[t as usize])
            .collect();
    }
}

/// For each task, its nearest tasks by the cost model's travel time (either way, any
/// direction, on the first capable vehicle of each), among the nearest by midpoint.
fn neighbours(p: &Problem<'_>, tasks: &[Task]) -> Vec<Vec<u32>> {
    let n = p.n();
    let mids: Vec<(f64, f64)> = p
        .tasks
        .iter()
        .map(|d| {
            let t = &tasks[d.orig];
            let m = t.entry.lerp(t.exit, 0.5);
            (m.east, m.north)
        })
        .collect();
    // Uniform grid on the midpoints for the pre-selection.
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &(x, y) in &mids {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let area = (x1 - x0).max(1.0) * (y1 - y0).max(1.0);
    let h = (area * PRE_NEIGHBOURS as f64 / (n.max(1) as f64))
        .sqrt()
        .max(1e-3)
        / 2.0;
    let nx = (((x1 - x0) / h).floor() as i64 + 1).clamp(1, 4096);
    let ny = (((y1 - y0) / h).floor() as i64 + 1).clamp(1, 4096);
    let cell = |x: f64, y: f64| {
        (
            (((x - x0) / h).floor() as i64).clamp(0, nx - 1),
            (((y - y0) / h).floor() as i64).clamp(0, ny - 1),
        )
    };
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); (nx * ny) as usize];
    for (k, &(x, y)) in mids.iter().enumerate() {
        let (cx, cy) = cell(x, y);
        grid[(cy * nx + cx) as usize].push(k as u32);
    }
    let mut out = Vec::with_capacity(n);
    let mut buf: Vec<(f64, u32)> = Vec::new();
    for k in 0..n {
        let (x, y) = mids[k];
        let (cx, cy) = cell(x, y);
        buf.clear();
        let mut r = 1i64;
        loop {
            buf.clear();
            for gy in (cy - r).max(0)..=(cy + r).min(ny - 1) {
                for gx in (cx - r).max(0)..=(cx + r).min(nx - 1) {
                    for &u in &grid[(gy * nx + gx) as usize] {
                        if u as usize != k {
                            let (ux, uy) = mids[u as usize];
                            buf.push(((ux - x).powi(2) + (uy - y).powi(2), u));
                        }
                    }
                }
            }
            if buf.len() >= PRE_NEIGHBOURS || (r >= nx && r >= ny) {
                break;
            }
            r += 1;
        }
        let kk = PRE_NEIGHBOURS.min(buf.len());
        if kk > 0 && kk < buf.len() {
            buf.select_nth_unstable_by(kk - 1, |a, b| a.0.total_cmp(&b.0));
        }
        buf.truncate(kk);
        // Rank by travel time, on the first capable vehicle of task k.
        let v = p.tasks[k].eligible.first().map_or(0, |&v| v as usize);
        let t = k as u32;
        for e in buf.iter_mut() {
            let u = e.1;
            let mut best = f64::INFINITY;
            for r1 in p.dirs(t) {
                for r2 in p.dirs(u) {
                    let (ti, to) = p.ends(t, r1);
                    let (ui, uo) = p.ends(u, r2);
                    best = best.min(p.travel(v, to, ui)).min(p.travel(v, uo, ti));
                }
            }
            e.0 = best;
        }
        buf.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        out.push(buf.iter().take(NEIGHBOURS).map(|e| e.1).collect());
    }
    out
}
