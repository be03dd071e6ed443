//! Route moves of a [`Problem`]: exact directions for an order, 2-opt, insertion and removal
//! deltas of single passes and blocks (shared by the heuristic, the LNS and the exact solver).

use super::{EPS, Problem, Visit};

impl Problem<'_> {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::HeadlandCost;
    use crate::model::{PassDirection, Point, Requirement, Task, Vehicle, VehicleKind, WorkKind};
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
