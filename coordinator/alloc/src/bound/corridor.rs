//! The corridor-cover bound (one vehicle set at a time).

use crate::cost::InterRowLine;
use crate::model::Point;
use crate::problem::Problem;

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
pub(super) struct CorridorData {
    /// Per task (position in `tasks`): row and its along-row interval.
    items: Vec<(u32, usize, f64, f64)>,
    lens: Vec<f64>,
    ends: Vec<(Point, Point)>,
}

impl CorridorData {
    pub(super) fn new(p: &Problem<'_>, rows: &[InterRowLine], tasks: &[u32]) -> Self {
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

    pub(super) fn bound(
        &self,
        p: &Problem<'_>,
        members: &[usize],
        inside: impl Fn(u32) -> bool,
    ) -> f64 {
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
        // Outside travel of each member: to the nearest end of these rows (and back). Without
        // the trip home a route's last entry need not leave its row: it may stop at depth `x`
        // where its row is charged min(2x, len), at most half a row less.
        let legs = if p.ret { 2.0 } else { 1.0 };
        let last_entry = if p.ret {
            0.0
        } else {
            0.5 * by_row.keys().map(|&r| self.lens[r]).fold(0.0, f64::max)
        };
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
                (legs * a - last_entry, veh.speed_mps)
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
                return m.max(0.0);
            }
        }
        ((need + sum_a) / sum_s.max(f64::MIN_POSITIVE)).max(0.0)
    }
}
