//! One vehicle sweeping one band of rows: the side programme and the route it gives.

use super::{Item, RowField, Step, Wants};
use crate::problem::Visit;

/// A row's need seen from the near end: the near dip's metres, and the cheapest split into a
/// near and a far dip `(metres, near depth, far depth)`.
type Need = (f64, (f64, f64, f64));

/// Along-row tolerance when deciding what a dip covers, m.
const TOL: f64 = 1e-9;

impl RowField<'_, '_> {
    /// Vehicle `v` sweeping rows `i..j`, up or down the field (the faster): its route time
    /// (infinite when beyond its endurance or energy) and route. `full[k]`: in row `i + k`,
    /// if it enters at all, everything it may take is needed.
    pub(super) fn band(
        &self,
        v: usize,
        i: usize,
        j: usize,
        wants: Wants<'_>,
        full: &[bool],
    ) -> (f64, Vec<Visit>) {
        let up = self.sweep(v, i, j, wants, full, false);
        let down = self.sweep(v, i, j, wants, full, true);
        if down.0 < up.0 { down } else { up }
    }

    /// What `v` needs in row `r` (everything it may take when `full`), as the row's cover
    /// costs from the `near` end (0 = end A): a dip from the near end to the farthest needed
    /// pass, and the cheapest split into a near dip and a far dip `(cost, near depth, far
    /// depth)`. `None` when nothing is needed.
    fn row_need(&self, v: usize, r: usize, wants: Wants<'_>, full: bool, near: u8) -> Option<Need> {
        let row = &self.rows[r];
        // Along-row intervals measured from the near end.
        let mut iv: Vec<(f64, f64)> = Vec::new();
        for it in &row.items {
            let needed = if full {
                (wants.take)(it)
            } else {
                (wants.need)(it)
            };
            if needed && self.p.can(v, it.t) {
                iv.push(if near == 0 {
                    (it.lo, it.hi)
                } else {
                    (row.len - it.hi, row.len - it.lo)
                });
            }
        }
        if iv.is_empty() {
            return None;
        }
        iv.sort_by(|x, y| x.1.total_cmp(&y.1));
        let k = iv.len();
        let mut suffix_lo = vec![row.len; k + 1];
        for q in (0..k).rev() {
            suffix_lo[q] = suffix_lo[q + 1].min(iv[q].0);
        }
        let near_only = 2.0 * iv[k - 1].1;
        let mut split = (near_only, iv[k - 1].1, 0.0);
        for q in 0..k {
            let nd = if q == 0 { 0.0 } else { iv[q - 1].1 };
            let fd = row.len - suffix_lo[q];
            if 2.0 * (nd + fd) < split.0 {
                split = (2.0 * (nd + fd), nd, fd);
            }
        }
        Some((near_only, split))
    }

    /// The band's plan in one direction, then the route's exact time. The band is cut into
    /// consecutive pieces, each either swept on the near side (a near dip in every row that
    /// needs one) or a loop: up the near side (near dips), across the piece's last row, down
    /// the far side (far dips), back across its first row; a programme over the cut points
    /// picks the cheapest (serpentines are loops of two rows).
    fn sweep(
        &self,
        v: usize,
        i: usize,
        j: usize,
        wants: Wants<'_>,
        full: &[bool],
        reverse: bool,
    ) -> (f64, Vec<Visit>) {
        let order: Vec<usize> = if reverse {
            (i..j).rev().collect()
        } else {
            (i..j).collect()
        };
        let Some(&first) = order.first() else {
            return (0.0, Vec::new());
        };
        let start = self.p.vehicles[v].start;
        let near = u8::from(start.dist(self.rows[first].b) < start.dist(self.rows[first].a));
        let k = order.len();
        let need: Vec<Option<Need>> = order
            .iter()
            .map(|&r| self.row_need(v, r, wants, full.get(r - i).copied().unwrap_or(false), near))
            .collect();
        let one_side = |q: usize| need[q].map_or(0.0, |n| n.0);
        let middle = |q: usize| need[q].map_or(0.0, |n| n.1.0);
        // f[b]: cheapest plan of the first b rows; from[b]: where its last piece starts and
        // whether it is a loop.
        let mut f = vec![0.0; k + 1];
        let mut from = vec![(0usize, false); k + 1];
        for b in 1..=k {
            f[b] = f[b - 1] + one_side(b - 1);
            from[b] = (b - 1, false);
            let mut inner = 0.0;
            for a in (0..b.saturating_sub(1)).rev() {
                // Loop over rows a..b: across a and b − 1, split dips in between.
                if a + 1 < b - 1 {
                    inner += middle(a + 1);
                }
                let c = f[a] + self.rows[order[a]].len + self.rows[order[b - 1]].len + inner;
                if c < f[b] {
                    f[b] = c;
                    from[b] = (a, true);
                }
            }
        }
        let mut pieces = Vec::new();
        let mut b = k;
        while b > 0 {
            let (a, looped) = from[b];
            pieces.push((a, b, looped));
            b = a;
        }
        pieces.reverse();
        let mut route = Vec::new();
        for (a, b, looped) in pieces {
            self.piece(
                v,
                &order[a..b],
                &need[a..b],
                looped,
                near,
                wants,
                &mut route,
            );
        }
        if route.is_empty() {
            return (0.0, route);
        }
        let (time, route) = self.p.best_directions(v, &route, 0);
        if time.is_finite() && time <= self.p.endurance(v) {
            (time, route)
        } else {
            (f64::INFINITY, route)
        }
    }

    /// The visits of one piece of a band (rows in sweep order with their needs).
    #[allow(clippy::too_many_arguments)]
    fn piece(
        &self,
        v: usize,
        rows: &[usize],
        need: &[Option<Need>],
        looped: bool,
        near: u8,
        wants: Wants<'_>,
        route: &mut Vec<Visit>,
    ) {
        let far = 1 - near;
        if !looped {
            for (&r, n) in rows.iter().zip(need) {
                if let Some((cost, _)) = n {
                    self.visits(v, r, Step::Dip(near, 0.5 * cost), wants, route);
                }
            }
            return;
        }
        let last = rows.len() - 1;
        for q in 1..last {
            if let Some((_, (_, nd, _))) = need[q]
                && nd > 0.0
            {
                self.visits(v, rows[q], Step::Dip(near, nd), wants, route);
            }
        }
        self.visits(v, rows[last], Step::Cross(near), wants, route);
        for q in (1..last).rev() {
            if let Some((_, (_, _, fd))) = need[q]
                && fd > 0.0
            {
                self.visits(v, rows[q], Step::Dip(far, fd), wants, route);
            }
        }
        self.visits(v, rows[0], Step::Cross(far), wants, route);
    }

    /// The passes `v` does in row `r` on `step`, in driving order, appended to `route`.
    fn visits(&self, v: usize, r: usize, step: Step, wants: Wants<'_>, route: &mut Vec<Visit>) {
        let row = &self.rows[r];
        let ok = |it: &Item| (wants.take)(it) && self.p.can(v, it.t);
        let mut push = |it: &Item, away_from_a: bool| {
            // Forward drives from the entry: away from end A when the entry is the near end.
            let rev = it.entry_at_lo != away_from_a;
            let rev = if self.p.dirs(it.t).any(|x| x == rev) {
                rev
            } else {
                !rev
            };
            route.push((it.t, rev));
        };
        match step {
            Step::Dip(0, depth) => {
                for it in row.items.iter().filter(|it| ok(it) && it.hi <= depth + TOL) {
                    push(it, true);
                }
            }
            Step::Dip(_, depth) => {
                let from = row.len - depth;
                for it in row
                    .items
                    .iter()
                    .rev()
                    .filter(|it| ok(it) && it.lo >= from - TOL)
                {
                    push(it, false);
                }
            }
            Step::Cross(0) => {
                for it in row.items.iter().filter(|it| ok(it)) {
                    push(it, true);
                }
            }
            Step::Cross(_) => {
                for it in row.items.iter().rev().filter(|it| ok(it)) {
                    push(it, false);
                }
            }
        }
    }
}
