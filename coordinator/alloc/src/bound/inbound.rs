//! The cheapest inbound travel of each task (for the per-class load bound).

use crate::problem::Problem;

/// For each task in `tasks` (by position), the cheapest travel for vehicle `v`'s class from the
/// exit of any other task in `tasks` to one of its entries (`inf` if there is none).
pub(super) fn min_inbound(p: &Problem<'_>, v: usize, tasks: &[u32]) -> Vec<f64> {
    // Predecessor exits: (node, owner position).
    let mut preds: Vec<(usize, usize)> = Vec::new();
    for (k, &t) in tasks.iter().enumerate() {
        for rev in p.dirs(t) {
            preds.push((p.ends(t, rev).1, k));
        }
    }
    let speed = p
        .cost
        .straight_line_speed(&p.vehicles[v])
        .filter(|s| *s > 0.0);
    let mut out = vec![f64::INFINITY; tasks.len()];
    // Grid over every predecessor and target point, used only when it is sane (finite, about
    // one cell per two points).
    let pt = |node: usize| p.stops[node].at;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &t in tasks {
        for node in [2 * t as usize, 2 * t as usize + 1] {
            let q = pt(node);
            x0 = x0.min(q.east);
            y0 = y0.min(q.north);
            x1 = x1.max(q.east);
            y1 = y1.max(q.north);
        }
    }
    let area = ((x1 - x0).max(1.0)) * ((y1 - y0).max(1.0));
    let h = (2.0 * area / preds.len().max(1) as f64).sqrt().max(0.5);
    let (fx, fy) = (((x1 - x0) / h).floor() + 1.0, ((y1 - y0) / h).floor() + 1.0);
    let sane = fx.is_finite() && fy.is_finite() && fx * fy <= 4.0 * preds.len() as f64 + 64.0;
    let Some(speed) = speed.filter(|_| tasks.len() > 48 && sane) else {
        for (k, &t) in tasks.iter().enumerate() {
            for rev in p.dirs(t) {
                let entry = p.ends(t, rev).0;
                for &(node, owner) in &preds {
                    if owner != k {
                        out[k] = out[k].min(p.travel(v, node, entry));
                    }
                }
            }
        }
        return out;
    };
    // Search rings of cells outwards until the straight-line bound exceeds the best time found.
    let nx = fx as i64;
    let ny = fy as i64;
    let mut cells: Vec<Vec<(usize, usize)>> = vec![Vec::new(); (nx * ny) as usize];
    let cell_of = |x: f64, y: f64| (((x - x0) / h).floor() as i64, ((y - y0) / h).floor() as i64);
    for &(node, owner) in &preds {
        let q = pt(node);
        let (cx, cy) = cell_of(q.east, q.north);
        let (cx, cy) = (cx.clamp(0, nx - 1), cy.clamp(0, ny - 1));
        cells[(cy * nx + cx) as usize].push((node, owner));
    }
    for (k, &t) in tasks.iter().enumerate() {
        for rev in p.dirs(t) {
            let entry = p.ends(t, rev).0;
            let q = pt(entry);
            let (cx, cy) = cell_of(q.east, q.north);
            let (cx, cy) = (cx.clamp(0, nx - 1), cy.clamp(0, ny - 1));
            let rmax = (cx.abs().max((nx - 1 - cx).abs())).max(cy.abs().max((ny - 1 - cy).abs()));
            let mut best = out[k];
            for r in 0..=rmax {
                if r >= 1 && ((r - 1) as f64) * h / speed >= best {
                    break;
                }
                for gy in (cy - r)..=(cy + r) {
                    if gy < 0 || gy >= ny {
                        continue;
                    }
                    let edge_row = gy == cy - r || gy == cy + r;
                    let step = if edge_row { 1 } else { (2 * r).max(1) };
                    let mut gx = cx - r;
                    while gx <= cx + r {
                        if gx >= 0 && gx < nx {
                            for &(node, owner) in &cells[(gy * nx + gx) as usize] {
                                if owner != k {
                                    best = best.min(p.travel(v, node, entry));
                                }
                            }
                        }
                        gx += step;
                    }
                }
            }
            out[k] = best;
        }
    }
    out
}
