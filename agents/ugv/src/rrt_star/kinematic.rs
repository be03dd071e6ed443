//! The kinematic mode: RRT* on SE(2) with exact Dubins / Reeds–Shepp steering.
//!
//! One iteration, for a sample x_rand:
//! 1. **Extend** (eq. 22): the `candidates` nodes nearest to x_rand (k-d tree) are steered to it
//!    exactly; they are split into goal-distance quartile classes and tried class 0 first, within
//!    a class cheapest curve first. The first whose curve (cut at `kinematic_step`) sweeps free
//!    gives x_new. When none does, the first candidate is extended to the last free pose of its
//!    curve (`kinematic_truncate`).
//! 2. **Choose parent**: among the ⌈k_rrt ln n⌉ nodes nearest to x_new, every node whose cost
//!    plus the exact curve cost to x_new beats the extension's is a candidate; candidates are
//!    swept cheapest first and the first free one is the parent (lazy collision checking: the
//!    others are never swept). The Euclidean distance, a lower bound of any curve, prunes first.
//! 3. **Rewire**: every near node that x_new reaches more cheaply by an exact curve (arriving with
//!    the same direction, unless it has no children) is swept and, when free, re-parented; the
//!    cost change is propagated to its subtree.
//! 4. **Goal**: x_new is joined to the goal by the exact curve when that could improve the best
//!    solution (before the first one: when x_new is within `goal_connect_radius`).

use kiddo::SquaredEuclidean;

use super::{NONE, Node, RrtStar, dist};
use crate::curves::{Curve, curve_end, shortest_below};
use crate::world::Pose2;

impl RrtStar<'_> {
    fn embed(&self, p: Pose2) -> [f64; 4] {
        let (s, c) = p.theta.sin_cos();
        [p.x, p.y, self.rho * c, self.rho * s]
    }

    pub(super) fn kd_add(&mut self, id: u32) {
        let q = self.embed(self.nodes[id as usize].pose);
        // kiddo keeps at most a bucket's worth of points on one coordinate value; an exact
        // duplicate state adds nothing as a neighbour, so it stays out of the index
        if self.nodes.len() > 1 {
            let nn = self.kd.nearest_one::<SquaredEuclidean>(&q);
            if nn.distance <= 1e-18 {
                return;
            }
        }
        self.kd.add(&q, id as u64);
    }

    fn kd_nearest(&self, p: Pose2, k: usize) -> Vec<u32> {
        self.kd
            .nearest_n::<SquaredEuclidean>(&self.embed(p), k)
            .into_iter()
            .map(|n| n.item as u32)
            .filter(|&i| !self.nodes[i as usize].retired)
            .collect()
    }

    fn entry_of(&self, id: u32) -> Option<i8> {
        (self.nodes[id as usize].parent != NONE).then_some(self.nodes[id as usize].dir)
    }

    fn steer(&self, from: Pose2, entry: Option<i8>, to: Pose2) -> Option<Curve> {
        self.steer_below(from, entry, to, f64::INFINITY)
    }

    /// The exact curve when it costs less than `cap` (the search stops at the cap).
    fn steer_below(&self, from: Pose2, entry: Option<i8>, to: Pose2, cap: f64) -> Option<Curve> {
        self.steers.set(self.steers.get() + 1);
        shortest_below(from, to, self.rho, self.gears, &self.costs, entry, cap)
    }

    /// `true` when every pose along `c` from `from` at most `collision_step` apart is valid (the
    /// end first, then coarse to fine so that a collision shows up early; `from` is not checked).
    pub(super) fn curve_free(&self, from: Pose2, c: &Curve) -> bool {
        self.edges.set(self.edges.get() + 1);
        let n = ((c.length / self.cfg.collision_step).ceil() as usize).max(1);
        let at = |k: usize| c.pose_at(from, c.length * k as f64 / n as f64);
        if !self.valid(at(n)) {
            return false;
        }
        let mut s = n.next_power_of_two();
        while s >= 1 {
            let mut k = s;
            while k < n {
                if (k / s) % 2 == 1 && !self.valid(at(k)) {
                    return false;
                }
                k += s;
            }
            s /= 2;
        }
        true
    }

    /// Length of the free prefix of `c`: up to the last valid pose before the first invalid one.
    fn free_prefix(&self, from: Pose2, c: &Curve) -> f64 {
        let n = ((c.length / self.cfg.collision_step).ceil() as usize).max(1);
        for k in 1..=n {
            let s = c.length * k as f64 / n as f64;
            if !self.valid(c.pose_at(from, s)) {
                return c.length * (k - 1) as f64 / n as f64;
            }
        }
        c.length
    }

    fn cut(&self, c: Curve, len: f64, entry: Option<i8>) -> Curve {
        if c.length > len {
            c.truncated(len, &self.costs, entry)
        } else {
            c
        }
    }

    /// Step 1: the node to extend, the (free) curve from it and whether it reaches `x_rand`.
    fn extend_towards(&mut self, x_rand: Pose2) -> Option<(u32, Curve, bool)> {
        let cands = self.kd_nearest(x_rand, self.cfg.candidates);
        let mut steered: Vec<(usize, f64, u32, Curve)> = cands
            .iter()
            .filter_map(|&id| {
                let n = &self.nodes[id as usize];
                self.steer(n.pose, self.entry_of(id), x_rand)
                    .map(|c| (0usize, c.cost, id, c))
            })
            .collect();
        if self.cfg.quartile_heuristic && !steered.is_empty() {
            // eq. 22: rank by goal distance, four classes of (nearly) equal size
            let mut by_goal: Vec<usize> = (0..steered.len()).collect();
            by_goal.sort_by(|&a, &b| {
                let ga = self.nodes[steered[a].2 as usize].goal_dist;
                let gb = self.nodes[steered[b].2 as usize].goal_dist;
                ga.total_cmp(&gb)
            });
            let m = steered.len();
            for (rank, &i) in by_goal.iter().enumerate() {
                steered[i].0 = 4 * rank / m;
            }
        }
        steered.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let eta = self.cfg.kinematic_step;
        for &(_, _, id, c) in &steered {
            let entry = self.entry_of(id);
            let whole = c.length <= eta;
            let c = self.cut(c, eta, entry);
            if self.curve_free(self.nodes[id as usize].pose, &c) {
                return Some((id, c, whole));
            }
        }
        if !self.cfg.kinematic_truncate {
            return None;
        }
        let &(_, _, id, c) = steered.first()?;
        let entry = self.entry_of(id);
        let from = self.nodes[id as usize].pose;
        let c = self.cut(c, eta, entry);
        let s = self.free_prefix(from, &c);
        if s < self.cfg.min_extension {
            return None;
        }
        let t = c.truncated(s, &self.costs, entry);
        // the prefix's own sampling differs from the full curve's: sweep it as it will be stored
        self.curve_free(from, &t).then_some((id, t, false))
    }

    pub(super) fn iterate_kinematic(&mut self, x_rand: Pose2) -> bool {
        let Some((from_id, curve, whole)) = self.extend_towards(x_rand) else {
            return false;
        };
        let from = self.nodes[from_id as usize].pose;
        let end = curve_end(from, &curve);
        if whole && x_rand == self.goal {
            self.set_goal_parent(from_id, curve);
            return true;
        }
        let new_pose = Pose2::new(end.x, end.y, end.theta);
        let k = ((self.cfg.k_rrt * ((self.nodes.len() + 1) as f64).ln()).ceil() as usize).max(1);
        let near = self.kd_nearest(new_pose, k);
        let (parent, pcurve) = self.choose_parent(new_pose, from_id, curve, &near);
        let cost = self.nodes[parent as usize].cost + pcurve.cost;
        let id = self.push_node(Node {
            pose: new_pose,
            parent,
            cost,
            dir: pcurve.last_dir(),
            pieces: pcurve.pieces().to_vec(),
            goal_dist: self.goal_distance(new_pose),
            retired: false,
        });
        self.kd_add(id);
        self.rewire(id, &near);
        self.try_goal(id);
        true
    }

    /// Step 2: the cheapest free parent for `new_pose`, starting from the extension's.
    fn choose_parent(
        &self,
        new_pose: Pose2,
        from_id: u32,
        curve: Curve,
        near: &[u32],
    ) -> (u32, Curve) {
        let best_total = self.nodes[from_id as usize].cost + curve.cost;
        let mut opts: Vec<(f64, u32, Curve)> = Vec::new();
        for &nb in near {
            if nb == from_id {
                continue;
            }
            let n = &self.nodes[nb as usize];
            if n.cost + dist(n.pose.xy(), new_pose.xy()) >= best_total - 1e-9 {
                continue;
            }
            let cap = best_total - 1e-9 - n.cost;
            let Some(c) = self.steer_below(n.pose, self.entry_of(nb), new_pose, cap) else {
                continue;
            };
            let total = n.cost + c.cost;
            if total < best_total - 1e-9 {
                opts.push((total, nb, c));
            }
        }
        opts.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, nb, c) in opts {
            if self.curve_free(self.nodes[nb as usize].pose, &c) {
                return (nb, c);
            }
        }
        (from_id, curve)
    }

    /// Step 3: re-parent near nodes through `id` where that is cheaper.
    fn rewire(&mut self, id: u32, near: &[u32]) {
        let (pose, cost, dir, parent) = {
            let n = &self.nodes[id as usize];
            (n.pose, n.cost, n.dir, n.parent)
        };
        for &nb in near {
            if nb == parent || nb == 0 || nb == id {
                continue;
            }
            let (nb_pose, nb_cost, nb_dir) = {
                let n = &self.nodes[nb as usize];
                (n.pose, n.cost, n.dir)
            };
            let slack = nb_cost - cost;
            if dist(pose.xy(), nb_pose.xy()) >= slack - 1e-9 {
                continue;
            }
            let Some(c) = self.steer_below(pose, Some(dir), nb_pose, slack - 1e-9) else {
                continue;
            };
            if c.cost >= slack - 1e-9 {
                continue;
            }
            if c.last_dir() != nb_dir && !self.children[nb as usize].is_empty() {
                continue;
            }
            if self.curve_free(pose, &c) {
                self.reparent_curve(nb, id, c);
            }
        }
    }

    /// Makes `new_parent` the parent of `id` along `c` and propagates the cost change.
    fn reparent_curve(&mut self, id: u32, new_parent: u32, c: Curve) {
        let old = self.nodes[id as usize].parent;
        if old != NONE {
            self.children[old as usize].retain(|&k| k != id);
        }
        self.children[new_parent as usize].push(id);
        let new_cost = self.nodes[new_parent as usize].cost + c.cost;
        let n = &mut self.nodes[id as usize];
        n.parent = new_parent;
        n.dir = c.last_dir();
        n.pieces = c.pieces().to_vec();
        let delta = new_cost - n.cost;
        n.cost = new_cost;
        let mut stack: Vec<u32> = self.children[id as usize].clone();
        while let Some(k) = stack.pop() {
            self.nodes[k as usize].cost += delta;
            stack.extend_from_slice(&self.children[k as usize]);
        }
    }

    /// Step 4: join `id` to the goal when that could improve the solution.
    fn try_goal(&mut self, id: u32) {
        let best = self.best_cost().unwrap_or(f64::INFINITY);
        let n = &self.nodes[id as usize];
        let gd = n.goal_dist;
        if n.cost + gd >= best - 1e-9 || (best.is_infinite() && gd > self.cfg.goal_connect_radius) {
            return;
        }
        let pose = n.pose;
        let cost = n.cost;
        let Some(c) = self.steer_below(pose, self.entry_of(id), self.goal, best - 1e-9 - cost)
        else {
            return;
        };
        if cost + c.cost >= best - 1e-9 || !self.curve_free(pose, &c) {
            return;
        }
        self.set_goal_parent(id, c);
    }

    /// The goal node (created on the first solution) hangs from `id` along `c`.
    fn set_goal_parent(&mut self, id: u32, c: Curve) {
        let total = self.nodes[id as usize].cost + c.cost;
        if self.best_cost().is_some_and(|b| total >= b - 1e-9) {
            return;
        }
        if self.best_goal != NONE && self.best_goal != 0 {
            let g = self.best_goal;
            self.reparent_curve(g, id, c);
        } else {
            let gid = self.push_node(Node {
                pose: self.goal,
                parent: id,
                cost: total,
                dir: c.last_dir(),
                pieces: c.pieces().to_vec(),
                goal_dist: 0.0,
                retired: true,
            });
            self.offer_goal(gid);
        }
    }
}
