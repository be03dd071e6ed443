//! Construction by rows, for large instances in a corridor model (the headland model).
//!
//! Inserting passes one at a time makes both kinds enter most rows and leaves the slow UGVs
//! with lone traversals they must drive back from. Here each vehicle gets a *band* of
//! consecutive inter-rows (in the order they are stacked across the field, vehicles in the order
//! of their starts) and works it in *pieces* of consecutive rows: a near sweep (a dip from the
//! end nearer its start into every row that needs one) or a loop (up the near side with near
//! dips, across the piece's last row, down the far side with far dips, back across its first
//! row), so traversals always come in pairs; a programme over the cut points picks the pieces
//! (`band.rs`). It does the passes it must (those only its kind may do) and every pass either
//! kind may do that lies on its way (a traversal does the whole row). Bands are cut greedily
//! against a makespan target, which a bisection lowers to the least the greedy meets.
//!
//! The kinds go one after the other: the UGVs first, with the passes only a UGV may do as their
//! need, then the quadrotors with everything left. When the quadrotors' makespan is the larger,
//! each UGV also needs, row by row, the passes either kind may do in the rows it enters while
//! it stays under a target between the two makespans (four targets tried, the best kept).
//!
//! Every route is re-directed exactly for its order ([`Problem::best_directions`]). Passes a
//! vehicle may not do (capabilities) are left unassigned for the caller's insertion.
//!
//! Measured on the 2000 x 100 bench: the UGVs' bands 274.9 s (the quadrotors' 256.1 s), the
//! classic critical-route search on top 269.3 s, then the LNS 255.9 s at 0.85 s of CPU;
//! from the classic construction and local search instead, 287.8 s and 280.5 s. The LNS then
//! stalls on the quadrotors' serpentines (a whole row moves between routes only pass by pass).

use std::collections::HashMap;

use crate::cost::InterRowLine;
use crate::model::{Point, VehicleKind};
use crate::problem::{Problem, Visit};
use crate::solution::Sol;

/// A pass as the construction sees it.
#[derive(Debug, Clone, Copy)]
struct Item {
    t: u32,
    lo: f64,
    hi: f64,
    /// Its entry is at `lo` (driving it forward goes away from end A).
    entry_at_lo: bool,
    /// Bit 0: a UGV may do it; bit 1: a quadrotor may.
    mask: u8,
}

/// One inter-row with passes.
#[derive(Debug, Clone)]
struct Row {
    len: f64,
    a: Point,
    b: Point,
    items: Vec<Item>,
}

/// What a vehicle does in one row of its band.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// In from the side (0 = end A, 1 = end B) and back out, to this depth from that end.
    Dip(u8, f64),
    /// In from the side and out by the other.
    Cross(u8),
}

/// Rows in field order and the two kinds' vehicles in start order.
pub(crate) struct RowField<'p, 'a> {
    p: &'p Problem<'a>,
    rows: Vec<Row>,
    groups: [Vec<usize>; 2],
}

/// What one kind's passes must include and may include, per item.
#[derive(Clone, Copy)]
struct Wants<'w> {
    need: &'w dyn Fn(&Item) -> bool,
    take: &'w dyn Fn(&Item) -> bool,
}

impl<'p, 'a> RowField<'p, 'a> {
    /// The field of `p`'s tasks on `lines` (the model's corridors); `None` when some task is
    /// not in a corridor.
    pub fn new(p: &'p Problem<'a>, lines: &[InterRowLine]) -> Option<Self> {
        let (ux, uy) = mean_direction(lines);
        let (nx, ny) = (-uy, ux);
        let mut by_row: HashMap<usize, Vec<Item>> = HashMap::new();
        for t in 0..p.n() as u32 {
            let r = p.stops[2 * t as usize].inter_row? as usize;
            let line = lines.get(r)?;
            let len = line.end_a.dist(line.end_b);
            let a = along(line, len, p.stops[2 * t as usize].at);
            let b = along(line, len, p.stops[2 * t as usize + 1].at);
            let mut mask = 0u8;
            for &v in &p.tasks[t as usize].eligible {
                mask |= match p.vehicles[v as usize].kind {
                    VehicleKind::Ugv => 1,
                    VehicleKind::Quadrotor => 2,
                };
            }
            by_row.entry(r).or_default().push(Item {
                t,
                lo: a.min(b),
                hi: a.max(b),
                entry_at_lo: a <= b,
                mask,
            });
        }
        let mut keyed: Vec<(f64, usize)> = by_row
            .keys()
            .map(|&r| {
                let m = lines[r].end_a.lerp(lines[r].end_b, 0.5);
                (m.east * nx + m.north * ny, r)
            })
            .collect();
        keyed.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let rows = keyed
            .into_iter()
            .map(|(_, r)| {
                let mut items = by_row.remove(&r).unwrap_or_default();
                items.sort_by(|x, y| x.lo.total_cmp(&y.lo).then(x.t.cmp(&y.t)));
                Row {
                    len: lines[r].end_a.dist(lines[r].end_b),
                    a: lines[r].end_a,
                    b: lines[r].end_b,
                    items,
                }
            })
            .collect();
        let mut groups: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for (v, veh) in p.vehicles.iter().enumerate() {
            let g = usize::from(veh.kind == VehicleKind::Quadrotor);
            groups[g].push(v);
        }
        for g in &mut groups {
            let key = |v: usize| p.vehicles[v].start.east * nx + p.vehicles[v].start.north * ny;
            g.sort_by(|&x, &y| key(x).total_cmp(&key(y)).then(x.cmp(&y)));
        }
        Some(Self { p, rows, groups })
    }

    /// The row-by-row solution, from the empty one.
    pub fn construct(&self) -> Sol {
        let p = self.p;
        let mut done = vec![false; p.n()];
        // The UGVs' cut: only what they alone may do is needed.
        let Some((m_ugv, bands)) = self.cut_group(0, &done) else {
            return self.with_uavs(Vec::new(), &mut done);
        };
        let plain: Vec<Cut> = self.routes_of(&bands, 0, &done, None);
        let mut best = self.with_uavs(plain, &mut done.clone());
        // The quadrotors the later: the UGVs absorb passes either may do in their rows.
        let mk = |s: &Sol| s.time.iter().copied().fold(0.0, f64::max);
        let m_best = mk(&best);
        if m_best > m_ugv * (1.0 + 1e-9) {
            for f in [0.25, 0.5, 0.75, 1.0] {
                let target = m_ugv + f * (m_best - m_ugv);
                let mut d = done.clone();
                let routes = self.routes_of(&bands, 0, &d, Some(target));
                for (_, r, _) in &routes {
                    for &(t, _) in r {
                        d[t as usize] = true;
                    }
                }
                let s = self.with_uavs(routes, &mut d);
                if (s.unassigned.len(), mk(&s)) < (best.unassigned.len(), mk(&best)) {
                    best = s;
                }
            }
        }
        done.iter_mut().for_each(|d| *d = false);
        best
    }

    /// The quadrotors' cut on what `ugv` routes leave, assembled with them.
    fn with_uavs(&self, ugv: Vec<Cut>, done: &mut [bool]) -> Sol {
        for (_, r, _) in &ugv {
            for &(t, _) in r {
                done[t as usize] = true;
            }
        }
        let uav = self
            .cut_group(1, done)
            .map(|(_, bands)| self.routes_of(&bands, 1, done, None))
            .unwrap_or_default();
        self.assemble(ugv.iter().chain(uav.iter()))
    }

    /// Routes into a solution; whatever no route holds is unassigned.
    fn assemble<'r>(&self, cuts: impl Iterator<Item = &'r Cut>) -> Sol {
        let p = self.p;
        let mut s = Sol::empty(p);
        let mut placed = vec![false; p.n()];
        for (v, r, time) in cuts {
            for &(t, _) in r {
                placed[t as usize] = true;
            }
            s.routes[*v] = r.clone();
            s.time[*v] = *time;
        }
        s.unassigned = (0..p.n() as u32).filter(|&t| !placed[t as usize]).collect();
        s
    }

    /// What kind `g` needs and takes, given the passes already `done`: the UGVs need what only
    /// they may do, the quadrotors everything left they may do; both take what they may do.
    fn wants<'w>(
        g: usize,
        done: &'w [bool],
    ) -> (impl Fn(&Item) -> bool + 'w, impl Fn(&Item) -> bool + 'w) {
        let bit = 1u8 << g;
        let other = 1u8 << (1 - g);
        let need = move |it: &Item| {
            !done[it.t as usize] && it.mask & bit != 0 && (g == 1 || it.mask & other == 0)
        };
        let take = move |it: &Item| !done[it.t as usize] && it.mask & bit != 0;
        (need, take)
    }

    /// Kind `g`'s bands at the least target the greedy meets (bisection): the makespan and the
    /// `(vehicle, first row, end row)` of each band.
    fn cut_group(&self, g: usize, done: &[bool]) -> Option<(f64, Vec<Band>)> {
        let vs = &self.groups[g];
        if vs.is_empty() {
            return None;
        }
        let (need, take) = Self::wants(g, done);
        let wants = Wants {
            need: &need,
            take: &take,
        };
        let mut cache: HashMap<(usize, usize, usize), f64> = HashMap::new();
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut found = None;
        for _ in 0..40 {
            match self.greedy(vs, wants, hi, &mut cache) {
                Some(c) => {
                    found = Some(c);
                    break;
                }
                None => {
                    lo = hi;
                    hi *= 2.0;
                }
            }
        }
        let mut found = found?;
        for _ in 0..14 {
            let mid = 0.5 * (lo + hi);
            match self.greedy(vs, wants, mid, &mut cache) {
                Some(c) => {
                    found = c;
                    hi = mid;
                }
                None => lo = mid,
            }
        }
        let mk = found
            .iter()
            .filter_map(|k| cache.get(k).copied())
            .fold(0.0, f64::max);
        Some((mk, found))
    }

    /// The routes of kind `g`'s bands. With `absorb`, each vehicle also needs, row by row, the
    /// passes either kind may do in the rows it enters, as long as its time stays within it.
    fn routes_of(&self, bands: &[Band], g: usize, done: &[bool], absorb: Option<f64>) -> Vec<Cut> {
        let (need, take) = Self::wants(g, done);
        let wants = Wants {
            need: &need,
            take: &take,
        };
        bands
            .iter()
            .map(|&(v, i, j)| {
                let mut full = vec![false; j - i];
                if let Some(target) = absorb {
                    for k in 0..j - i {
                        full[k] = true;
                        if self.band(v, i, j, wants, &full).0 > target {
                            full[k] = false;
                        }
                    }
                }
                let (time, route) = self.band(v, i, j, wants, &full);
                (v, route, time)
            })
            .collect()
    }

    /// Greedy bands against `target`: each vehicle in turn takes the next rows while its time
    /// stays within it (at least one row). `None` when rows are left over or a single row is
    /// already over the target.
    fn greedy(
        &self,
        vs: &[usize],
        wants: Wants<'_>,
        target: f64,
        cache: &mut HashMap<(usize, usize, usize), f64>,
    ) -> Option<Vec<Band>> {
        let n = self.rows.len();
        let needed = |i: usize| self.rows[i].items.iter().any(|it| (wants.need)(it));
        let mut time = |v: usize, i: usize, j: usize| -> f64 {
            *cache
                .entry((v, i, j))
                .or_insert_with(|| self.band(v, i, j, wants, &[]).0)
        };
        let mut i = 0;
        let mut out = Vec::with_capacity(vs.len());
        for &v in vs {
            // Rows with nothing needed at the start of a band are passed by.
            while i < n && !needed(i) {
                i += 1;
            }
            if i >= n {
                break;
            }
            if time(v, i, i + 1) > target {
                return None;
            }
            let mut j = i + 1;
            while j < n && time(v, i, j + 1) <= target {
                j += 1;
            }
            out.push((v, i, j));
            i = j;
        }
        while i < n && !needed(i) {
            i += 1;
        }
        (i >= n).then_some(out)
    }
}

/// A band: the vehicle, its first row and its end row (in field order).
type Band = (usize, usize, usize);

/// A vehicle's route from a cut: the vehicle, its visits and its time.
type Cut = (usize, Vec<Visit>, f64);

/// Unit direction of the rows (end A to end B), signs aligned with the first row.
fn mean_direction(lines: &[InterRowLine]) -> (f64, f64) {
    let mut sum = (0.0, 0.0);
    let mut first: Option<(f64, f64)> = None;
    for l in lines {
        let (dx, dy) = (l.end_b.east - l.end_a.east, l.end_b.north - l.end_a.north);
        let len = (dx * dx + dy * dy).sqrt();
        if len <= 0.0 {
            continue;
        }
        let u = (dx / len, dy / len);
        let f = *first.get_or_insert(u);
        let s = if u.0 * f.0 + u.1 * f.1 < 0.0 {
            -1.0
        } else {
            1.0
        };
        sum = (sum.0 + s * u.0, sum.1 + s * u.1);
    }
    let n = (sum.0 * sum.0 + sum.1 * sum.1).sqrt();
    if n > 0.0 {
        (sum.0 / n, sum.1 / n)
    } else {
        (1.0, 0.0)
    }
}

/// Metres along `line` of `q`'s projection, clamped to the row.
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

mod band;
