//! The classic search: greedy insertion auction, intra-route moves, distance relocations,
//! ruin-and-recreate restarts on small instances, and the candidate lists of large ones.

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{AllocConfig, Effort, LARGE, Limits, Sol, better, nearest_bidders};
use crate::model::Task;
use crate::problem::{EPS, Problem};

pub(super) struct Search<'p, 'a, 'l> {
    pub(super) p: &'p Problem<'a>,
    pub(super) budget: u64,
    pub(super) limits: &'l Limits<'l>,
    /// Candidate vehicles for distance relocations of each task (all eligible ones for small
    /// instances; the owners of its nearest tasks for large ones), refreshed per pass.
    pub(super) near: Option<Vec<Vec<u32>>>,
    /// For large instances: per task, the capable vehicles whose starts are nearest (the
    /// construction bids only among them first).
    pub(super) bidders: Option<Vec<Vec<u32>>>,
}

impl Search<'_, '_, '_> {
    pub(super) fn out_of_budget(&self) -> bool {
        self.p.evals.get() >= self.budget || self.limits.expired()
    }

    /// Insert `t` where the makespan stays lowest, then where it adds the least distance.
    pub(super) fn insert_greedy(&self, s: &mut Sol, t: u32) -> bool {
        if let Some(b) = &self.bidders
            && self.insert_among(s, t, &b[t as usize])
        {
            return true;
        }
        self.insert_among(s, t, &self.p.tasks[t as usize].eligible)
    }

    pub(super) fn insert_among(&self, s: &mut Sol, t: u32, bidders: &[u32]) -> bool {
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

    pub(super) fn construct(&self, s: &mut Sol, order: &[u32]) {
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
    pub(super) fn intra(&self, s: &mut Sol, v: usize) -> bool {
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

    /// Relocations that cut the total distance without raising the pair's maximum time.
    pub(super) fn reduce_distance(&self, s: &mut Sol) -> bool {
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

    pub(super) fn refresh_near(&mut self, s: &Sol, neighbours: &Option<Vec<Vec<u32>>>) {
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

    pub(super) fn local_search(&mut self, s: &mut Sol, neighbours: &Option<Vec<Vec<u32>>>) {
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
    pub(super) fn perturb(&self, s: &mut Sol, rng: &mut ChaCha8Rng) {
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

pub(super) fn argmax(x: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in x.iter().enumerate() {
        if best.is_none_or(|b| v > x[b]) {
            best = Some(i);
        }
    }
    best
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

/// The construction, local search and (small instances) restarts with ruin-and-recreate.
pub(super) fn classic_search(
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

/// The candidate lists of the classic search on a large instance (nearest tasks by midpoint,
/// nearest-start bidders), built once for every polish of one search.
pub(super) struct Candidates {
    neighbours: Option<Vec<Vec<u32>>>,
    bidders: Option<Vec<Vec<u32>>>,
}

impl Candidates {
    pub(super) fn new(p: &Problem<'_>, tasks: &[Task]) -> Self {
        let large = p.n() > LARGE;
        Self {
            neighbours: large.then(|| neighbour_lists(p, tasks, 12)),
            bidders: large.then(|| nearest_bidders(p, 20)),
        }
    }
}

/// The classic local search (critical-route moves, distance relocations) from a given
/// solution, without construction or restarts.
pub(super) fn polish(p: &Problem<'_>, s: &mut Sol, cands: &Candidates, limits: &Limits<'_>) {
    let mut se = Search {
        p,
        budget: limits.max_evals,
        limits,
        near: None,
        bidders: cands.bidders.clone(),
    };
    se.local_search(s, &cands.neighbours);
}
