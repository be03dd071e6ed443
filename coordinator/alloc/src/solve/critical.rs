//! Moves off the critical (latest) route: block relocation, 2-opt* tail exchange and swap,
//! each accepted when the larger of the two routes' times falls below the makespan.

use super::search::{Search, argmax};
use super::{LARGE, MAX_BLOCK, Sol};
use crate::problem::{EPS, Problem, Visit};

/// The block `c[i..j]` taken out of the critical route `c`, and what is left of `c`'s time.
struct Donor<'s> {
    c: usize,
    /// `c`'s time with the block in, and the time to get under.
    tc: f64,
    goal: f64,
    /// A small instance: every receiver is scanned, and single passes are redirected.
    small: bool,
    block: &'s [Visit],
    /// `c`'s time without the block.
    nc: f64,
    /// Directions are chosen again around a single pass (small instances).
    redirect: bool,
}

/// The best block relocation found: the pair's larger time, the change in distance, the
/// block `c[i..j]`, the receiver `v`, where it goes in and whether it is reversed.
#[derive(Clone, Copy)]
struct BlockMove {
    mx: f64,
    dd: f64,
    i: usize,
    j: usize,
    v: usize,
    ip: usize,
    rev: bool,
}

impl Search<'_, '_, '_> {
    /// Move or swap passes out of the latest route while that lowers the pair's maximum.
    pub(super) fn reduce_makespan(&self, s: &mut Sol) -> bool {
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
            if let Some(m) = self.best_block_relocation(s, c, goal) {
                self.relocate_block(s, c, m);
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

    /// Relocate a block of consecutive passes (1..=MAX_BLOCK) of `c` to another route: best
    /// over blocks and receivers, bringing both under `goal`.
    fn best_block_relocation(&self, s: &Sol, c: usize, goal: f64) -> Option<BlockMove> {
        let p = self.p;
        let tc = s.time[c];
        let mut best: Option<BlockMove> = None;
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
                let d = Donor {
                    c,
                    tc,
                    goal,
                    small,
                    block,
                    nc,
                    redirect,
                };
                for v in self.receivers(block) {
                    let v = v as usize;
                    if v == c {
                        continue;
                    }
                    if let Some((mx, dd, ip, rev)) = self.insert_block(s, &d, v)
                        && mx < goal
                        && best.is_none_or(|b| mx < b.mx - EPS || (mx <= b.mx + EPS && dd < b.dd))
                    {
                        best = Some(BlockMove {
                            mx,
                            dd,
                            i,
                            j,
                            v,
                            ip,
                            rev,
                        });
                    }
                }
            }
        }
        best
    }

    /// The routes a block may go to: on large instances the nearest vehicles and the bidders
    /// of its first pass, else every vehicle.
    fn receivers(&self, block: &[Visit]) -> Vec<u32> {
        match (&self.near, &self.bidders) {
            (Some(n), Some(b)) => {
                let t0 = block[0].0 as usize;
                let mut r: Vec<u32> = n[t0].iter().chain(&b[t0]).copied().collect();
                r.sort_unstable();
                r.dedup();
                r
            }
            _ => (0..self.p.m() as u32).collect(),
        }
    }

    /// The donor's block inserted at its best place in route `v`: the pair's larger time, the
    /// change in distance, the insertion point and whether the block is reversed. `None` when
    /// `v` cannot take it.
    fn insert_block(&self, s: &Sol, d: &Donor, v: usize) -> Option<(f64, f64, usize, bool)> {
        let p = self.p;
        let (block, goal, nc) = (d.block, d.goal, d.nc);
        // Filter (not a proof): the receiver must have room for the work itself.
        let work: f64 = block.iter().map(|&(t, _)| p.work(v, t)).sum();
        if (!d.small && s.time[v] + work >= goal) || !block.iter().all(|&(t, _)| p.can(v, t)) {
            return None;
        }
        let (mut ip, mut rev, mut nv) =
            p.best_block_insert(v, &s.routes[v], s.time[v], s.pinned[v], block)?;
        if nc.max(nv) >= goal && d.redirect {
            // Re-choose the receiver's directions for every insertion point.
            for (pos, r2, dt) in self.insert_redirected(s, v, block) {
                if dt < nv {
                    (ip, rev, nv) = (pos, r2, dt);
                }
            }
        }
        let mx = nc.max(nv);
        let dd =
            (nc - d.tc) * p.vehicles[d.c].speed_mps + (nv - s.time[v]) * p.vehicles[v].speed_mps;
        Some((mx, dd, ip, rev))
    }

    /// Carries out the relocation `m` of a block of `c`, then tidies both routes.
    fn relocate_block(&self, s: &mut Sol, c: usize, m: BlockMove) {
        let p = self.p;
        let BlockMove {
            i, j, v, ip, rev, ..
        } = m;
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
        let prefix = |v: usize| route_prefix(p, &s.routes[v], v);
        let tails = |v: usize, w: usize| route_tails(p, &s.routes[v], w);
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
}

/// Time on leaving position k−1 of `route` for vehicle `v` (0 at the start), and the node.
fn route_prefix(p: &Problem<'_>, route: &[Visit], v: usize) -> (Vec<f64>, Vec<usize>) {
    let mut pre = Vec::with_capacity(route.len() + 1);
    let mut nodes = Vec::with_capacity(route.len() + 1);
    let mut at = p.start(v);
    let mut time = 0.0;
    pre.push(0.0);
    nodes.push(at);
    for &(t, r) in route {
        let (i, o) = p.ends(t, r);
        time += p.travel(v, at, i) + p.work(v, t);
        at = o;
        pre.push(time);
        nodes.push(at);
    }
    (pre, nodes)
}

/// For vehicle `w` doing `route` from position k on (from its entry, without the return): the
/// time, whether `w` may do all of it, and its extra energy-seconds.
fn route_tails(p: &Problem<'_>, route: &[Visit], w: usize) -> (Vec<f64>, Vec<bool>, Vec<f64>) {
    let l = route.len();
    let mut inner = vec![0.0; l + 1];
    let mut ok = vec![true; l + 1];
    let mut extra = vec![0.0; l + 1];
    for k in (0..l).rev() {
        let (t, r) = route[k];
        let link = if k + 1 < l {
            let (_, o) = p.ends(t, r);
            let (nt, nr) = route[k + 1];
            p.travel(w, o, p.ends(nt, nr).0)
        } else {
            0.0
        };
        inner[k] = p.work(w, t) + link + inner[k + 1];
        ok[k] = ok[k + 1] && p.can(w, t);
        extra[k] = extra[k + 1] + if ok[k] { p.extra(w, t, r) } else { 0.0 };
    }
    (inner, ok, extra)
}
