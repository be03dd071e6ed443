//! The row-cover bound: both vehicle kinds at once, with the headland turns.
//!
//! In a corridor model a vehicle moves inside inter-row `i` only along it, entering and leaving
//! at its ends. Split a route into *entries*: maximal runs of consecutive passes in one row. An
//! entry that leaves by the end it came in is a dip (to depth `x` from end A: `2x` metres; from
//! end B to `y`: `2(len − y)`), one that leaves by the other end a traversal (`len`). The union
//! of one kind's entries in row `i` is covered by one *pattern* (a dip from A to the deepest of
//! its A-dips, a dip from B, both, or a traversal) that costs no more metres than the entries
//! themselves. Consecutive entries of a route lie in different rows and are joined through the
//! headland, at least `τ_k` metres apart for kind `k` (the least U-turn plus along-headland offset
//! between two rows' ends on one side). So, with `K_v` entries on route `v` and `a_v` the metres
//! from its start to the nearest row end (and back), `s_v · T_v ≥ in-row metres + (K_v − 1)·τ_k +
//! a_v`, that is `Σ_{v ∈ k} max(0, s_v M − a_v + τ_k) ≥ Σ_i (pattern metres + τ_k per
//! component)` for every kind `k` and makespan `M`.
//!
//! For each row the patterns of the two kinds must together cover its passes (a UGV-only pass
//! by the UGVs' pattern, and so on), which gives a set of `(UGV metres, UAV metres)` options.
//! A makespan `M` is impossible when no choice of one option per row fits both kinds'
//! capacities `F_U(M)`, `F_Q(M)`; relaxing the choice by a multiplier `μ ≥ 0`, it is impossible
//! when `max_μ Σ_i min_o (u_o + μ q_o) − μ F_Q(M) > F_U(M)`. The bound is the least `M` that
//! passes this test, found by bisection; the inner maximum is a sweep over the rows' lower hulls.
//!
//! On the 2000 x 100 bench this is 200.1 s against the corridor cover's 182.3 s: the corridor
//! cover sees each kind alone and no turns, while here the passes either kind may do must still
//! be covered by one of them, and every entry into a row costs a turn. It is the exact value of
//! this relaxation: an LP of the same options solved with GLOP gives 200.137 s.
//!
//! What it cannot see, measured on the bench (prototypes, not in this crate): a vehicle that
//! works on the far side must switch sides at least twice (traversals or trips to the far
//! ends), so far-side work is at most half a vehicle's capacity per switch; added as a
//! constraint of the LP it moves the bound to 200.5 s (the UGV-only part alone: 191.0 ->
//! 197.2 s). Whole routes per vehicle (a column-generation LP whose pricing is the
//! single-vehicle knapsack over rows with that side rule, but no lateral travel) fit the
//! UGV-only passes into 43.4 of the 60 UGVs at 200 s. So neither the turns, the sides nor the
//! packing hold the gap: it is which rows one vehicle can combine across the field (lateral
//! travel along the headland), which no bound here models. The UGV-only part alone, searched
//! for 10 s, ends at 248.2 s against its bound of 191.9 s.

use std::collections::BTreeMap;

use crate::cost::{InterRowLine, u_turn_length};
use crate::model::{Point, VehicleKind};
use crate::problem::Problem;

/// The kinds, in group order.
const KINDS: [VehicleKind; 2] = [VehicleKind::Ugv, VehicleKind::Quadrotor];

/// A pass as the bound sees it: its interval along the row and the groups that may do it
/// (bit `g` for group `g`).
#[derive(Debug, Clone, Copy)]
struct Item {
    lo: f64,
    hi: f64,
    mask: u8,
}

/// The bound's value and the multiplier at which it binds (0 with one kind).
#[derive(Debug, Clone, Copy, Default)]
#[allow(dead_code)]
pub(crate) struct RowCover {
    pub value_s: f64,
    pub mu: f64,
}

/// The row-cover bound for `tasks` (positions in the problem), 0 when nothing is covered.
pub(crate) fn row_cover_bound(p: &Problem<'_>, rows: &[InterRowLine], tasks: &[u32]) -> RowCover {
    let groups: Vec<VehicleKind> = KINDS
        .into_iter()
        .filter(|k| p.vehicles.iter().any(|v| v.kind == *k))
        .collect();
    if groups.is_empty() {
        return RowCover::default();
    }
    let group_of = |v: usize| groups.iter().position(|k| *k == p.vehicles[v].kind);
    let excluded: Vec<u32> = p
        .vehicles
        .iter()
        .filter_map(|v| v.start_inter_row)
        .collect();
    let lens: Vec<f64> = rows.iter().map(|l| l.end_a.dist(l.end_b)).collect();
    // Items per row, and per row the metres the passes' work is shorter than their span.
    let mut by_row: BTreeMap<usize, (Vec<Item>, f64)> = BTreeMap::new();
    for &t in tasks {
        let Some(row) = p.stops[2 * t as usize].inter_row else {
            continue;
        };
        let r = row as usize;
        if r >= rows.len() || excluded.contains(&row) {
            continue;
        }
        let a = along(&rows[r], lens[r], p.stops[2 * t as usize].at);
        let b = along(&rows[r], lens[r], p.stops[2 * t as usize + 1].at);
        let mut mask = 0u8;
        for &v in &p.tasks[t as usize].eligible {
            if let Some(g) = group_of(v as usize) {
                mask |= 1 << g;
            }
        }
        if mask == 0 {
            continue;
        }
        let e = by_row.entry(r).or_default();
        e.0.push(Item {
            lo: a.min(b),
            hi: a.max(b),
            mask,
        });
        e.1 += ((a - b).abs() - p.tasks[t as usize].len).max(0.0);
    }
    if by_row.is_empty() {
        return RowCover::default();
    }
    let turn: Vec<f64> = groups.iter().map(|&k| least_turn(p, rows, k)).collect();
    let options: Vec<Vec<(f64, f64)>> = by_row
        .iter()
        .map(|(&r, (items, slack))| row_options(items, lens[r], *slack, &turn))
        .collect();
    // Rows a route may enter first: those with passes, and those where vehicles start.
    let mut used: Vec<usize> = by_row.keys().copied().collect();
    used.extend(
        excluded
            .iter()
            .map(|&r| r as usize)
            .filter(|&r| r < rows.len()),
    );
    let access: Vec<f64> = (0..p.m()).map(|v| access_m(p, rows, &used, v)).collect();
    // Without the trip home a route's last entry need not leave its row: it may stop at depth
    // `x` (x metres where its pattern is charged min(2x, len)), at most half a row less.
    let last_entry = if p.ret {
        0.0
    } else {
        0.5 * used.iter().map(|&r| lens[r]).fold(0.0, f64::max)
    };
    let capacity = |g: usize, m: f64| -> f64 {
        (0..p.m())
            .filter(|&v| group_of(v) == Some(g))
            .map(|v| {
                let s = p.vehicles[v].speed_mps;
                (s * m.min(p.endurance(v)) - access[v] + turn[g] + last_entry).max(0.0)
            })
            .sum()
    };
    let hulls = Hulls::new(&options);
    let feasible = |m: f64| -> Option<f64> {
        if groups.len() == 1 {
            return (hulls.base_u <= capacity(0, m)).then_some(0.0);
        }
        let (need, mu) = hulls.conjugate(capacity(1, m));
        (need <= capacity(0, m)).then_some(mu)
    };
    bisect(feasible)
}

/// Metres along `line` (of length `len`) of `q`'s projection, clamped to the row.
fn along(line: &InterRowLine, len: f64, q: Point) -> f64 {
    if len <= 0.0 {
        return 0.0;
    }
    let (ux, uy) = (
        (line.end_b.east - line.end_a.east) / len,
        (line.end_b.north - line.end_a.north) / len,
    );
    ((q.east - line.end_a.east) * ux + (q.north - line.end_a.north) * uy).clamp(0.0, len)
}

/// The least headland metres between two entries of different rows for kind `k`: the
/// headland model's U-turn plus along-headland offset between two same-side row ends,
/// minimised over every pair of rows (the pairs are only scanned up to 1000 rows; beyond,
/// `π R` and the least end-to-end distance, which both bound it from below). 0 for other
/// models.
fn least_turn(p: &Problem<'_>, rows: &[InterRowLine], k: VehicleKind) -> f64 {
    let Some(h) = p.cost.as_headland() else {
        return 0.0;
    };
    let r = match k {
        VehicleKind::Ugv => h.ugv_turn_radius_m,
        VehicleKind::Quadrotor => h.uav_turn_radius_m,
    };
    let n = rows.len();
    if n < 2 {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    if n <= 1000 {
        for (i, li) in rows.iter().enumerate() {
            let len = li.end_a.dist(li.end_b);
            let (ux, uy) = if len > 0.0 {
                (
                    (li.end_b.east - li.end_a.east) / len,
                    (li.end_b.north - li.end_a.north) / len,
                )
            } else {
                (1.0, 0.0)
            };
            for (j, lj) in rows.iter().enumerate() {
                if i == j {
                    continue;
                }
                for (ei, ej) in [(li.end_a, lj.end_a), (li.end_b, lj.end_b)] {
                    let (wx, wy) = (ej.east - ei.east, ej.north - ei.north);
                    let lateral = (wx * uy - wy * ux).abs();
                    let off = (wx * ux + wy * uy).abs();
                    best = best.min(u_turn_length(r, lateral) + off);
                }
            }
        }
        return best;
    }
    // Large fields: π R (the least U-turn) and the closest pair of same-side ends, found on a
    // sort by east (a U-turn plus offset is never shorter than the straight line).
    for side in [0, 1] {
        let mut pts: Vec<Point> = rows
            .iter()
            .map(|l| if side == 0 { l.end_a } else { l.end_b })
            .collect();
        pts.sort_by(|a, b| a.east.total_cmp(&b.east));
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                if pts[j].east - pts[i].east >= best {
                    break;
                }
                best = best.min(pts[i].dist(pts[j]));
            }
        }
    }
    best.max(std::f64::consts::PI * r)
}

/// Metres a vehicle travels outside the rows at least: from its start to the nearest end of the
/// rows with passes, and back when routes return (0 for a vehicle starting inside a row, or
/// when the model gives no straight-line speed).
fn access_m(p: &Problem<'_>, rows: &[InterRowLine], used: &[usize], v: usize) -> f64 {
    let veh = &p.vehicles[v];
    if veh.start_inter_row.is_some() {
        return 0.0;
    }
    let Some(c) = p.cost.straight_line_speed(veh).filter(|c| *c > 0.0) else {
        return 0.0;
    };
    let d = used
        .iter()
        .map(|&r| {
            veh.start
                .dist(rows[r].end_a)
                .min(veh.start.dist(rows[r].end_b))
        })
        .fold(f64::INFINITY, f64::min);
    if !d.is_finite() {
        return 0.0;
    }
    let legs = if p.ret { 2.0 } else { 1.0 };
    legs * d * veh.speed_mps / c
}

/// Cheapest pattern covering `items` for a kind with turn `tau`: a dip from each end (a split of
/// the items sorted by their far end), or a traversal; 0 for no items.
fn cover(items: &mut [Item], len: f64, tau: f64) -> f64 {
    if items.is_empty() {
        return 0.0;
    }
    items.sort_by(|a, b| a.hi.total_cmp(&b.hi));
    let k = items.len();
    let mut suffix_lo = vec![len; k + 1];
    for i in (0..k).rev() {
        suffix_lo[i] = suffix_lo[i + 1].min(items[i].lo);
    }
    let mut best = len + tau;
    for split in 0..=k {
        let west = if split == 0 {
            0.0
        } else {
            2.0 * items[split - 1].hi + tau
        };
        let east = if split == k {
            0.0
        } else {
            2.0 * (len - suffix_lo[split]) + tau
        };
        best = best.min(west + east);
    }
    best
}

/// The Pareto options `(group 0 metres, group 1 metres)` of one row (group 1's are 0 with one
/// group), each less the row's `slack`.
fn row_options(items: &[Item], len: f64, slack: f64, turn: &[f64]) -> Vec<(f64, f64)> {
    let net = |x: f64| (x - slack).max(0.0);
    if turn.len() == 1 {
        let mut all = items.to_vec();
        return vec![(net(cover(&mut all, len, turn[0])), 0.0)];
    }
    // Group 0's patterns: a dip from A to some pass's far end (or none), a dip from B to some
    // pass's near end (or none), or a traversal.
    let mut wests: Vec<Option<f64>> = vec![None];
    wests.extend(items.iter().map(|i| Some(i.hi)));
    let mut easts: Vec<Option<f64>> = vec![None];
    easts.extend(items.iter().map(|i| Some(i.lo)));
    let mut pats: Vec<(f64, Option<f64>, Option<f64>, bool)> =
        vec![(len + turn[0], None, None, true)];
    for &w in &wests {
        for &e in &easts {
            let c =
                w.map_or(0.0, |x| 2.0 * x + turn[0]) + e.map_or(0.0, |y| 2.0 * (len - y) + turn[0]);
            pats.push((c, w, e, false));
        }
    }
    let mut out = Vec::new();
    let mut rest = Vec::with_capacity(items.len());
    for (u, w, e, trav) in pats {
        rest.clear();
        let mut ok = true;
        for it in items {
            let covered = trav
                || w.is_some_and(|x| it.hi <= x + 1e-9)
                || e.is_some_and(|y| it.lo >= y - 1e-9);
            if covered && it.mask & 1 != 0 {
                continue;
            }
            if it.mask & 2 == 0 {
                ok = false;
                break;
            }
            rest.push(*it);
        }
        if ok {
            out.push((net(u), net(cover(&mut rest, len, turn[1]))));
        }
    }
    pareto(out)
}

/// The points not dominated in both coordinates, by increasing first coordinate.
fn pareto(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut out: Vec<(f64, f64)> = Vec::new();
    for q in pts {
        if out.last().is_none_or(|l| q.1 < l.1 - 1e-12) {
            out.push(q);
        }
    }
    out
}

/// The rows' lower hulls of `min_o (u_o + μ q_o)` as one sweep over `μ`.
struct Hulls {
    /// Σ u and Σ q of every row's option at `μ = 0`.
    base_u: f64,
    base_q: f64,
    /// Where a row's option changes: `(μ, Δu, Δq)`, by increasing `μ`.
    breaks: Vec<(f64, f64, f64)>,
}

impl Hulls {
    fn new(options: &[Vec<(f64, f64)>]) -> Self {
        let (mut base_u, mut base_q) = (0.0, 0.0);
        let mut breaks = Vec::new();
        for pts in options {
            // Pareto order: u increasing, q decreasing; the μ = 0 option is the first.
            let Some(&first) = pts.first() else {
                continue;
            };
            base_u += first.0;
            base_q += first.1;
            let mut cur = 0;
            while cur + 1 < pts.len() {
                let (uc, qc) = pts[cur];
                let mut next: Option<(f64, usize)> = None;
                for (j, &(uj, qj)) in pts.iter().enumerate().skip(cur + 1) {
                    let mu = (uj - uc) / (qc - qj);
                    if next.is_none_or(|(m, _)| mu <= m) {
                        next = Some((mu, j));
                    }
                }
                let Some((mu, j)) = next else { break };
                breaks.push((mu, pts[j].0 - uc, pts[j].1 - qc));
                cur = j;
            }
        }
        breaks.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            base_u,
            base_q,
            breaks,
        }
    }

    /// `max_μ≥0 Σ_i min_o (u_o + μ q_o) − μ f1` and the maximising `μ` (infinite when group 1
    /// cannot fit even its least metres).
    fn conjugate(&self, f1: f64) -> (f64, f64) {
        let (mut su, mut sq) = (self.base_u, self.base_q);
        if sq <= f1 {
            return (su, 0.0);
        }
        for &(mu, du, dq) in &self.breaks {
            su += du;
            sq += dq;
            if sq <= f1 {
                return (su + mu * (sq - f1), mu);
            }
        }
        (f64::INFINITY, f64::INFINITY)
    }
}

/// The least `M` at which `feasible` holds (monotone), by doubling then bisection; 0 when it
/// never holds below 1e9 s.
fn bisect(feasible: impl Fn(f64) -> Option<f64>) -> RowCover {
    let mut hi = 1.0;
    let mut mu = loop {
        if let Some(mu) = feasible(hi) {
            break mu;
        }
        hi *= 2.0;
        if hi > 1e9 {
            return RowCover::default();
        }
    };
    let mut lo = 0.0;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        match feasible(mid) {
            Some(m) => {
                hi = mid;
                mu = m;
            }
            None => lo = mid,
        }
        if hi - lo <= 1e-9 * hi {
            break;
        }
    }
    // `lo` is infeasible: every makespan below it is impossible.
    RowCover { value_s: lo, mu }
}
