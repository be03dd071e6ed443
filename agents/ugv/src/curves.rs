//! Exact steering for the kinematic planner: the cheapest Dubins (forward only) and Reeds–Shepp
//! (forward and reverse) curves between two poses at a minimum turning radius ρ.
//!
//! Built from the circle geometry rather than from per-word closed forms. A curve of the
//! sufficient families is a chain of unit circles (radius ρ) and tangent lines:
//! - **CSC**: the start circle, a common tangent line, the goal circle;
//! - **CCC**: three circles, consecutive ones touching (centres 2ρ apart);
//! - **CCCC**: four such circles whose middle two arcs have equal angle u, which puts the centres
//!   on an isosceles trapezoid (the two middle arcs turning the same way round, C Cu | Cu C) or a
//!   parallelogram (opposite ways, C | Cu Cu | C);
//! - **CC(π/2)SC, CSC(π/2)C, CC(π/2)SC(π/2)C**: a quarter arc on a circle touching the start
//!   (goal) circle, which makes the straight line tangent to the start (goal) circle itself on
//!   the far side, and the touching circle 2ρ along the line from it.
//!
//! Every configuration fixes the circles and the tangent points, so the headings at the joints are
//! fixed; what is left is which way round each arc is driven (forward or in reverse: the two
//! choices give arcs of angle α and 2π − α). A small dynamic programme over the pieces picks the
//! cheapest choice under the vehicle's costs (reverse metres weighted by `reverse`, each change of
//! direction charged `cusp`, also against the direction the vehicle arrives with). With unit
//! weights and no cusp charge this is the Reeds–Shepp metric over the 48 words (the families
//! above, all sign patterns, plus their reflections through the L/R choice of each circle); with
//! forward-only pieces and the CSC/CCC families it is the Dubins metric. `testdata/` holds the
//! lengths OMPL 1.5 gives for 1000 random pose pairs, and the tests require agreement to 1e-6.
//!
//! With a reverse weight above 1 or a cusp charge the cheapest curve of these families is a
//! steering function (exact, collision-free when swept) but not proven optimal for the weighted
//! cost, whose optimal family is not the Reeds–Shepp one.

use std::f64::consts::{FRAC_PI_2, TAU};

use crate::dubins::Piece;
use crate::kinematics::{integrate_twist, wrap_angle};
use crate::world::Pose2;

/// Which way the vehicle may drive along a curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Gears {
    /// Forward only: Dubins curves.
    Forward,
    /// Forward and reverse: Reeds–Shepp curves.
    Both,
}

/// Costs of a curve beyond its forward length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveCosts {
    /// Cost per metre of reverse motion (1 = same as forward).
    pub reverse: f64,
    /// Cost of each change of direction (m).
    pub cusp: f64,
}

impl CurveCosts {
    /// Pure length: the classical Dubins and Reeds–Shepp metrics.
    pub const LENGTH: CurveCosts = CurveCosts {
        reverse: 1.0,
        cusp: 0.0,
    };
}

/// The most pieces a curve has (C C S C C).
pub const MAX_PIECES: usize = 5;

/// One steering curve: at most five constant-curvature pieces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curve {
    /// Cost under the [`CurveCosts`] it was computed with (including a cusp against the
    /// arrival direction).
    pub cost: f64,
    /// Length (m).
    pub length: f64,
    n: u8,
    pieces: [Piece; MAX_PIECES],
}

impl Curve {
    /// The pieces, first to last.
    pub fn pieces(&self) -> &[Piece] {
        &self.pieces[..self.n as usize]
    }
    /// Direction of the first piece (+1 when empty).
    pub fn first_dir(&self) -> i8 {
        self.pieces().first().map_or(1, |p| p.dir)
    }
    /// Direction of the last piece (+1 when empty).
    pub fn last_dir(&self) -> i8 {
        self.pieces().last().map_or(1, |p| p.dir)
    }
    /// Changes of direction inside the curve.
    pub fn cusps(&self) -> usize {
        self.pieces()
            .windows(2)
            .filter(|w| w[0].dir != w[1].dir)
            .count()
    }
    /// The pose `s` metres along the curve from `from` (clamped to the curve).
    pub fn pose_at(&self, from: Pose2, s: f64) -> Pose2 {
        let mut at = from;
        let mut left = s.max(0.0);
        for pc in self.pieces() {
            if left <= pc.length {
                return integrate_twist(at, pc.dir as f64, 0.0, pc.kappa, left);
            }
            at = integrate_twist(at, pc.dir as f64, 0.0, pc.kappa, pc.length);
            left -= pc.length;
        }
        at
    }
    /// The first `s` metres of the curve (its cost recomputed under `costs` and `entry`).
    pub fn truncated(&self, s: f64, costs: &CurveCosts, entry: Option<i8>) -> Curve {
        let mut out = *self;
        let mut left = s.max(0.0);
        let mut n = 0;
        for pc in self.pieces() {
            if left <= 1e-12 {
                break;
            }
            out.pieces[n] = Piece {
                length: pc.length.min(left),
                ..*pc
            };
            left -= pc.length;
            n += 1;
        }
        out.n = n as u8;
        out.length = out.pieces().iter().map(|p| p.length).sum();
        out.cost = pieces_cost(out.pieces(), costs, entry);
        out
    }
}

/// Cost of a chain of pieces entered with direction `entry`.
pub fn pieces_cost(pieces: &[Piece], costs: &CurveCosts, entry: Option<i8>) -> f64 {
    let mut c = 0.0;
    let mut prev = entry;
    for pc in pieces {
        c += pc.length * if pc.dir < 0 { costs.reverse } else { 1.0 };
        if prev.is_some_and(|d| d != pc.dir) {
            c += costs.cusp;
        }
        prev = Some(pc.dir);
    }
    c
}

const EPS: f64 = 1e-10;

fn m2pi(a: f64) -> f64 {
    // the arguments are heading differences of a few turns at most: a loop beats fmod
    let mut r = a;
    if !r.is_finite() {
        return 0.0;
    }
    while r < 0.0 {
        r += TAU;
    }
    while r >= TAU {
        r -= TAU;
    }
    if r >= TAU - EPS { 0.0 } else { r }
}

type V = [f64; 2];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1]]
}
fn mul(a: V, k: f64) -> V {
    [a[0] * k, a[1] * k]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn norm(a: V) -> f64 {
    (a[0] * a[0] + a[1] * a[1]).sqrt()
}
/// Unit heading vector.
fn dir_of(h: f64) -> V {
    let (s, c) = h.sin_cos();
    [c, s]
}
/// Unit normal to the left of heading `h`.
fn left_of(h: f64) -> V {
    let (s, c) = h.sin_cos();
    [-s, c]
}
fn perp(a: V) -> V {
    [-a[1], a[0]]
}

/// The heading at point `p` of a circle of centre `c` driven with letter `sigma` (+1 = L: the
/// centre on the vehicle's left, −1 = R): p = c − σ·left(h).
fn heading_at(c: V, sigma: f64, p: V) -> f64 {
    let v = mul(sub(c, p), sigma);
    v[1].atan2(v[0]) - FRAC_PI_2
}

/// A piece of a configuration before its direction is chosen.
#[derive(Debug, Clone, Copy)]
enum Seg {
    /// An arc of letter `sigma` from heading `h0` to heading `h1`.
    Arc { sigma: f64, h0: f64, h1: f64 },
    /// A straight of signed length `s` (negative: in reverse).
    Line { s: f64 },
}

/// The normalised problem: start at the origin heading 0, goal (x, y, φ), radius 1.
struct Problem {
    phi: f64,
    /// The goal's L and R circle centres.
    goal_circles: [V; 2],
    gears: Gears,
    costs: CurveCosts,
    entry: Option<i8>,
    best: Option<(f64, [Seg; MAX_PIECES], usize, [i8; MAX_PIECES])>,
    /// Lengths are in units of ρ; the reverse weight applies to lengths, the cusp charge is in
    /// metres, so it is divided by ρ here.
    cusp_units: f64,
    /// Only curves cheaper than this are wanted (units of ρ; infinite: any).
    cap: f64,
}

impl Problem {
    fn start_circle(sigma: f64) -> V {
        [0.0, sigma]
    }
    fn goal_circle(&self, sigma: f64) -> V {
        self.goal_circles[usize::from(sigma < 0.0)]
    }

    /// Cheapest choice of directions for `segs`; keeps it when it beats the best so far.
    /// The best cost so far (in units of ρ), infinite before the first configuration.
    fn bound(&self) -> f64 {
        self.best.as_ref().map_or(self.cap, |b| b.0)
    }

    fn offer(&mut self, segs: &[Seg]) {
        // every piece costs at least its shorter way round: skip the DP when that is no better
        let lower: f64 = segs
            .iter()
            .map(|seg| match *seg {
                Seg::Arc { sigma, h0, h1 } => {
                    let f = m2pi(sigma * (h1 - h0));
                    if self.gears == Gears::Both {
                        f.min(TAU - f)
                    } else {
                        f
                    }
                }
                Seg::Line { s } => s.abs(),
            })
            .sum();
        if lower >= self.bound() {
            return;
        }
        // dp state: index 0 = last piece forward, 1 = reverse, 2 = nothing driven yet
        let mut best = [f64::INFINITY; 3];
        match self.entry {
            Some(d) => best[if d < 0 { 1 } else { 0 }] = 0.0,
            None => best[2] = 0.0,
        }
        let mut back = [[0u8; 3]; MAX_PIECES];
        let mut took = [[0u8; 3]; MAX_PIECES]; // 0 skip, 1 fwd, 2 rev
        let both = self.gears == Gears::Both;
        for (i, seg) in segs.iter().enumerate() {
            let (lf, lr) = match *seg {
                Seg::Arc { sigma, h0, h1 } => {
                    let f = m2pi(sigma * (h1 - h0));
                    if f <= EPS { (0.0, 0.0) } else { (f, TAU - f) }
                }
                Seg::Line { s } => {
                    if s.abs() <= EPS {
                        (0.0, 0.0)
                    } else if s > 0.0 {
                        (s, f64::INFINITY)
                    } else {
                        (f64::INFINITY, -s)
                    }
                }
            };
            let mut next = [f64::INFINITY; 3];
            if lf == 0.0 && lr == 0.0 {
                for k in 0..3 {
                    next[k] = best[k];
                    back[i][k] = k as u8;
                    took[i][k] = 0;
                }
            } else {
                for (d, len) in [(0usize, lf), (1usize, lr)] {
                    if !len.is_finite() || (d == 1 && !both) {
                        continue;
                    }
                    let w = if d == 1 { self.costs.reverse } else { 1.0 };
                    for (p, &bp) in best.iter().enumerate() {
                        let cusp = if p != 2 && p != d {
                            self.cusp_units
                        } else {
                            0.0
                        };
                        let c = bp + len * w + cusp;
                        if c < next[d] {
                            next[d] = c;
                            back[i][d] = p as u8;
                            took[i][d] = d as u8 + 1;
                        }
                    }
                }
            }
            best = next;
        }
        let (mut state, cost) =
            best.iter()
                .enumerate()
                .fold((0usize, f64::INFINITY), |acc, (k, &c)| {
                    if c < acc.1 { (k, c) } else { acc }
                });
        if !cost.is_finite() || cost >= self.bound() {
            return;
        }
        let mut dirs = [0i8; MAX_PIECES];
        for i in (0..segs.len()).rev() {
            dirs[i] = match took[i][state] {
                1 => 1,
                2 => -1,
                _ => 0,
            };
            state = back[i][state] as usize;
        }
        let mut arr = [Seg::Line { s: 0.0 }; MAX_PIECES];
        arr[..segs.len()].copy_from_slice(segs);
        self.best = Some((cost, arr, segs.len(), dirs));
    }

    /// Common tangent lines of circle `c1` (on side `s1` of the line's heading) and `c3` (side
    /// `s3`): (heading, signed length from the tangent point on c1 to the one on c3, the two
    /// tangent points).
    fn tangents(
        &self,
        c1: V,
        s1: f64,
        c3: V,
        s3: f64,
    ) -> impl Iterator<Item = (f64, f64, V, V)> + use<> {
        let d = sub(c3, c1);
        let k = s3 - s1;
        let d2 = dot(d, d);
        let ok = d2 >= k * k && d2 > EPS;
        let r = if ok {
            (d2 - k * k).max(0.0).sqrt()
        } else {
            0.0
        };
        let alpha = if ok { d[1].atan2(d[0]) } else { 0.0 };
        // forward only: a straight driven in reverse is never used
        let n = match (ok, r > EPS, self.gears) {
            (false, _, _) => 0,
            (true, false, _) | (true, true, Gears::Forward) => 1,
            (true, true, Gears::Both) => 2,
        };
        [r, -r].into_iter().take(n).map(move |s| {
            let h = if k == 0.0 {
                if s >= 0.0 {
                    alpha
                } else {
                    alpha - std::f64::consts::PI
                }
            } else {
                alpha - k.atan2(s)
            };
            let n = left_of(h);
            (h, s, sub(c1, mul(n, s1)), sub(c3, mul(n, s3)))
        })
    }

    fn csc(&mut self) {
        for s1 in [1.0, -1.0] {
            for s3 in [1.0, -1.0] {
                let (c1, c3) = (Self::start_circle(s1), self.goal_circle(s3));
                // the straight alone is at least the tangent's length: no headings needed
                let (d, k) = (sub(c3, c1), s3 - s1);
                if dot(d, d) - k * k >= self.bound() * self.bound() {
                    continue;
                }
                for (h, s, _, _) in self.tangents(c1, s1, c3, s3) {
                    if self.gears == Gears::Forward && s < 0.0 {
                        continue;
                    }
                    self.offer(&[
                        Seg::Arc {
                            sigma: s1,
                            h0: 0.0,
                            h1: h,
                        },
                        Seg::Line { s },
                        Seg::Arc {
                            sigma: s3,
                            h0: h,
                            h1: self.phi,
                        },
                    ]);
                }
            }
        }
    }

    /// Arcs through a chain of touching circles with alternating letters, the first letter
    /// `sigma`, from the start to the goal.
    fn chain(&mut self, sigma: f64, centres: &[V]) {
        let mut segs = [Seg::Line { s: 0.0 }; MAX_PIECES];
        let mut h = 0.0;
        let mut sg = sigma;
        for i in 0..centres.len() {
            let h1 = if i + 1 < centres.len() {
                let k = mul(add(centres[i], centres[i + 1]), 0.5);
                heading_at(centres[i], sg, k)
            } else {
                self.phi
            };
            segs[i] = Seg::Arc {
                sigma: sg,
                h0: h,
                h1,
            };
            h = h1;
            sg = -sg;
        }
        self.offer(&segs[..centres.len()]);
    }

    fn ccc(&mut self) {
        for s in [1.0, -1.0] {
            let (c1, c3) = (Self::start_circle(s), self.goal_circle(s));
            let d = sub(c3, c1);
            let dl = norm(d);
            if !(EPS..=4.0).contains(&dl) {
                continue;
            }
            let mid = mul(add(c1, c3), 0.5);
            let hh = (4.0 - dl * dl / 4.0).max(0.0).sqrt();
            let n = mul(perp(d), 1.0 / dl);
            for side in [1.0, -1.0] {
                let c2 = add(mid, mul(n, side * hh));
                self.chain(s, &[c1, c2, c3]);
            }
        }
    }

    fn cccc(&mut self) {
        for s in [1.0, -1.0] {
            let (c1, c4) = (Self::start_circle(s), self.goal_circle(-s));
            let d = sub(c4, c1);
            let dl = norm(d);
            if dl < EPS {
                continue;
            }
            let e = mul(d, 1.0 / dl);
            let n = perp(e);
            // trapezoids: c2c3 parallel to c1c4, the same way (a) or the opposite way (b)
            for (along, step) in [((dl - 2.0) / 2.0, 2.0), ((dl + 2.0) / 2.0, -2.0)] {
                let h2 = 4.0 - along * along;
                if h2 < 0.0 {
                    continue;
                }
                for side in [1.0, -1.0] {
                    let c2 = add(c1, add(mul(e, along), mul(n, side * h2.sqrt())));
                    let c3 = add(c2, mul(e, step));
                    self.chain(s, &[c1, c2, c3, c4]);
                }
            }
            // parallelogram: c2 − c1 = c4 − c3 = a, |a| = 2, |d − 2a| = 2
            let q = dl / 2.0;
            if (1.0..=3.0).contains(&q) {
                let along = (3.0 + q * q) / (2.0 * q);
                let h2 = (4.0 - along * along).max(0.0);
                for side in [1.0, -1.0] {
                    let a = add(mul(e, along), mul(n, side * h2.sqrt()));
                    let c2 = add(c1, a);
                    let c3 = add(c2, sub(d, mul(a, 2.0)));
                    self.chain(s, &[c1, c2, c3, c4]);
                }
            }
        }
    }

    /// The families with quarter arcs: `at_start` / `at_goal` say which end has one.
    fn quarter(&mut self, at_start: bool, at_goal: bool) {
        for a in [1.0, -1.0] {
            for b in [1.0, -1.0] {
                let c1 = Self::start_circle(a);
                let cg = self.goal_circle(b);
                let side1 = if at_start { -a } else { a };
                let sideg = if at_goal { -b } else { b };
                let quarters = f64::from(u8::from(at_start) + u8::from(at_goal));
                let r = {
                    let d = sub(cg, c1);
                    let k = sideg - side1;
                    (dot(d, d) - k * k).max(0.0).sqrt()
                };
                // at least the quarter arcs and what of the straight they cannot take up
                if quarters * FRAC_PI_2 + (r - 2.0 * quarters).max(0.0) >= self.bound() {
                    continue;
                }
                for (h, s, _, _) in self.tangents(c1, side1, cg, sideg) {
                    let e = dir_of(h);
                    let e1s: &[f64] = if at_start { &[1.0, -1.0] } else { &[0.0] };
                    let e2s: &[f64] = if at_goal { &[1.0, -1.0] } else { &[0.0] };
                    for &e1 in e1s {
                        for &e2 in e2s {
                            let mut segs = [Seg::Line { s: 0.0 }; MAX_PIECES];
                            let mut n = 0;
                            if at_start {
                                let k = add(c1, mul(e, e1));
                                let hk = heading_at(c1, a, k);
                                segs[0] = Seg::Arc {
                                    sigma: a,
                                    h0: 0.0,
                                    h1: hk,
                                };
                                segs[1] = Seg::Arc {
                                    sigma: -a,
                                    h0: hk,
                                    h1: h,
                                };
                                n = 2;
                            } else {
                                segs[0] = Seg::Arc {
                                    sigma: a,
                                    h0: 0.0,
                                    h1: h,
                                };
                                n += 1;
                            }
                            let line = s + 2.0 * e2 - 2.0 * e1;
                            if quarters * FRAC_PI_2 + line.abs() >= self.bound() {
                                continue;
                            }
                            segs[n] = Seg::Line { s: line };
                            n += 1;
                            if at_goal {
                                let k = add(cg, mul(e, e2));
                                let hk = heading_at(cg, b, k);
                                segs[n] = Seg::Arc {
                                    sigma: -b,
                                    h0: h,
                                    h1: hk,
                                };
                                segs[n + 1] = Seg::Arc {
                                    sigma: b,
                                    h0: hk,
                                    h1: self.phi,
                                };
                                n += 2;
                            } else {
                                segs[n] = Seg::Arc {
                                    sigma: b,
                                    h0: h,
                                    h1: self.phi,
                                };
                                n += 1;
                            }
                            self.offer(&segs[..n]);
                        }
                    }
                }
            }
        }
    }
}

/// The cheapest curve from `a` to `b` at turning radius `rho` (Dubins with [`Gears::Forward`],
/// Reeds–Shepp with [`Gears::Both`]) under `costs`, the vehicle arriving at `a` driving in
/// direction `entry` (a cusp is charged when the curve starts the other way). `None` for
/// non-finite input.
pub fn shortest(
    a: Pose2,
    b: Pose2,
    rho: f64,
    gears: Gears,
    costs: &CurveCosts,
    entry: Option<i8>,
) -> Option<Curve> {
    shortest_below(a, b, rho, gears, costs, entry, f64::INFINITY)
}

/// [`shortest`] when only a curve cheaper than `cap` is of use: the same curve when its cost is
/// below `cap`, `None` otherwise. The cap prunes whole families of curves whose lower bound
/// already reaches it, which is most of them in RRT*'s choose-parent and rewiring.
pub fn shortest_below(
    a: Pose2,
    b: Pose2,
    rho: f64,
    gears: Gears,
    costs: &CurveCosts,
    entry: Option<i8>,
    cap: f64,
) -> Option<Curve> {
    if !(a.is_finite() && b.is_finite() && rho.is_finite() && rho > 0.0) || cap.is_nan() {
        return None;
    }
    let (s, c) = a.theta.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let goal = [(c * dx + s * dy) / rho, (-s * dx + c * dy) / rho];
    let phi = wrap_angle(b.theta - a.theta);
    let lg = left_of(phi);
    let mut p = Problem {
        phi,
        goal_circles: [add(goal, lg), sub(goal, lg)],
        gears,
        costs: *costs,
        entry,
        best: None,
        cusp_units: costs.cusp / rho,
        cap: cap / rho,
    };
    p.csc();
    p.ccc();
    if gears == Gears::Both {
        p.cccc();
        p.quarter(true, false);
        p.quarter(false, true);
        p.quarter(true, true);
    }
    let (cost, segs, n, dirs) = p.best?;
    let mut out = Curve {
        cost: cost * rho,
        length: 0.0,
        n: 0,
        pieces: [Piece {
            kappa: 0.0,
            length: 0.0,
            dir: 1,
        }; MAX_PIECES],
    };
    let mut k = 0;
    for i in 0..n {
        if dirs[i] == 0 {
            continue;
        }
        let d = dirs[i];
        let (kappa, len) = match segs[i] {
            Seg::Arc { sigma, h0, h1 } => {
                let f = m2pi(sigma * (h1 - h0));
                (sigma / rho, if d > 0 { f } else { TAU - f })
            }
            Seg::Line { s } => (0.0, s.abs()),
        };
        out.pieces[k] = Piece {
            kappa,
            length: len * rho,
            dir: d,
        };
        k += 1;
    }
    out.n = k as u8;
    out.length = out.pieces().iter().map(|p| p.length).sum();
    Some(out)
}

/// The end pose of `curve` driven from `from`.
pub fn curve_end(from: Pose2, curve: &Curve) -> Pose2 {
    crate::dubins::chain_end(from, curve.pieces())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dubins::dubins_all;
    use std::f64::consts::PI;

    fn lands(a: Pose2, b: Pose2, c: &Curve) -> bool {
        let e = curve_end(a, c);
        (e.x - b.x).hypot(e.y - b.y) < 1e-6 * (1.0 + c.length)
            && wrap_angle(e.theta - b.theta).abs() < 1e-6
    }

    /// (start, goal, OMPL's Dubins length, OMPL's Reeds–Shepp length), all at ρ = 1.
    fn ompl_pairs() -> Vec<(Pose2, Pose2, f64, f64)> {
        include_str!("../testdata/ompl_dubins_rs_pairs.txt")
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| {
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(|t| t.parse().expect("number"))
                    .collect();
                (
                    Pose2::new(v[0], v[1], v[2]),
                    Pose2::new(v[3], v[4], v[5]),
                    v[6],
                    v[7],
                )
            })
            .collect()
    }

    #[test]
    fn dubins_lengths_agree_with_ompl() {
        let pairs = ompl_pairs();
        assert!(pairs.len() >= 1000);
        for (a, b, d, _) in pairs {
            let c = shortest(a, b, 1.0, Gears::Forward, &CurveCosts::LENGTH, None).expect("c");
            assert!(lands(a, b, &c), "{a:?} -> {b:?}: {c:?}");
            assert!(
                (c.length - d).abs() < 1e-6,
                "{a:?} -> {b:?}: ours {} ompl {d}",
                c.length
            );
            assert!(c.pieces().iter().all(|p| p.dir == 1));
        }
    }

    #[test]
    fn reeds_shepp_lengths_agree_with_ompl() {
        for (a, b, _, r) in ompl_pairs() {
            let c = shortest(a, b, 1.0, Gears::Both, &CurveCosts::LENGTH, None).expect("c");
            assert!(lands(a, b, &c), "{a:?} -> {b:?}: {c:?}");
            assert!(
                (c.length - r).abs() < 1e-6,
                "{a:?} -> {b:?}: ours {} ompl {r}",
                c.length
            );
        }
    }

    #[test]
    fn dubins_agrees_with_the_word_formulas() {
        // dubins.rs solves the six words in closed form (Shkel & Lumelsky): an independent check
        for k in 0..400 {
            let f = k as f64;
            let a = Pose2::new(0.3 * f.sin(), -0.2 * f.cos(), (1.7 * f).sin() * 3.0);
            let b = Pose2::new(
                6.0 * (0.37 * f).sin(),
                5.0 * (0.91 * f).cos(),
                (0.53 * f).cos() * 3.1,
            );
            let ours = shortest(a, b, 1.77, Gears::Forward, &CurveCosts::LENGTH, None).expect("c");
            let words = dubins_all(a, b, 1.77);
            let (l, _) = words.first().expect("word");
            assert!(
                (ours.length - l).abs() < 1e-6,
                "{a:?} {b:?}: {} vs {l}",
                ours.length
            );
        }
    }

    #[test]
    fn weighted_costs_prefer_forward_and_charge_cusps() {
        // a pure 2 m back-up: with reverse weight 1.3 the cost is 2.6; arriving forward adds a cusp
        let a = Pose2::new(0.0, 0.0, 0.0);
        let b = Pose2::new(-2.0, 0.0, 0.0);
        let w = CurveCosts {
            reverse: 1.3,
            cusp: 1.5,
        };
        let c = shortest(a, b, 1.77, Gears::Both, &w, None).expect("c");
        assert!(
            (c.cost - 2.6).abs() < 1e-9 && c.pieces().len() == 1,
            "{c:?}"
        );
        let c = shortest(a, b, 1.77, Gears::Both, &w, Some(1)).expect("c");
        assert!((c.cost - 4.1).abs() < 1e-9, "{c:?}");
        // the weighted curve is never cheaper than its length, nor dearer than the forward one
        for k in 0..200 {
            let f = k as f64;
            let b = Pose2::new(
                4.0 * (0.7 * f).sin(),
                4.0 * (1.3 * f).cos(),
                3.0 * (0.29 * f).sin(),
            );
            let rs = shortest(a, b, 1.77, Gears::Both, &w, Some(1)).expect("rs");
            let du = shortest(a, b, 1.77, Gears::Forward, &w, Some(1)).expect("d");
            assert!(lands(a, b, &rs));
            assert!(rs.cost >= rs.length - 1e-9);
            assert!(rs.cost <= du.cost + 1e-9);
            let plain = shortest(a, b, 1.77, Gears::Both, &CurveCosts::LENGTH, None).expect("p");
            assert!(plain.length <= rs.length + 1e-9);
            let recomputed = pieces_cost(rs.pieces(), &w, Some(1));
            assert!((recomputed - rs.cost).abs() < 1e-9);
        }
    }

    #[test]
    fn a_cap_returns_the_same_curve_below_it_and_nothing_above_it() {
        // the OMPL pairs, both gears, with and without the weighted costs and an entry direction
        let weighted = CurveCosts {
            reverse: 1.3,
            cusp: 1.5,
        };
        let mut capped_away = 0;
        for (a, b, _, _) in ompl_pairs() {
            for gears in [Gears::Forward, Gears::Both] {
                for (costs, entry) in [(CurveCosts::LENGTH, None), (weighted, Some(-1))] {
                    let full = shortest(a, b, 1.77, gears, &costs, entry).expect("curve");
                    let above = shortest_below(a, b, 1.77, gears, &costs, entry, full.cost + 1e-6);
                    assert_eq!(above, Some(full), "{a:?} -> {b:?}");
                    let below = shortest_below(a, b, 1.77, gears, &costs, entry, full.cost - 1e-6);
                    assert_eq!(below, None, "{a:?} -> {b:?}: a curve dearer than the cap");
                    capped_away += 1;
                }
            }
        }
        assert!(capped_away >= 4000);
        let (a, b) = (Pose2::new(0.0, 0.0, 0.0), Pose2::new(3.0, 1.0, 1.0));
        let nan = shortest_below(a, b, 1.0, Gears::Both, &CurveCosts::LENGTH, None, f64::NAN);
        assert_eq!(nan, None);
    }

    #[test]
    fn reeds_shepp_is_symmetric_and_bounded_by_dubins() {
        for k in 0..300 {
            let f = k as f64;
            let a = Pose2::new(0.0, 0.0, (0.77 * f).sin() * 3.0);
            let b = Pose2::new(
                3.0 * (0.41 * f).sin(),
                3.0 * (1.1 * f).cos(),
                (0.2 * f).cos() * PI,
            );
            let l = CurveCosts::LENGTH;
            let ab = shortest(a, b, 1.0, Gears::Both, &l, None).expect("ab");
            let ba = shortest(b, a, 1.0, Gears::Both, &l, None).expect("ba");
            let du = shortest(a, b, 1.0, Gears::Forward, &l, None).expect("du");
            assert!((ab.length - ba.length).abs() < 1e-9);
            assert!(ab.length <= du.length + 1e-9);
            assert!(ab.length + 1e-9 >= b.x.hypot(b.y));
        }
    }

    #[test]
    fn truncation_and_pose_at() {
        let a = Pose2::new(1.0, 2.0, 0.5);
        let b = Pose2::new(-3.0, 4.0, -2.0);
        let c = shortest(a, b, 1.77, Gears::Both, &CurveCosts::LENGTH, None).expect("c");
        let end = c.pose_at(a, c.length);
        assert!((end.x - b.x).hypot(end.y - b.y) < 1e-6);
        let t = c.truncated(c.length * 0.4, &CurveCosts::LENGTH, None);
        assert!((t.length - c.length * 0.4).abs() < 1e-9);
        let e = curve_end(a, &t);
        let p = c.pose_at(a, c.length * 0.4);
        assert!((e.x - p.x).hypot(e.y - p.y) < 1e-9);
    }
}
