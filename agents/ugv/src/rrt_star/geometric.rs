//! The geometric mode: a disc in the plane, straight edges.

use super::{NONE, Node, RrtStar, dist};
use crate::world::{Footprint, Pose2};

impl RrtStar<'_> {
    fn edge_free(&self, radius: f64, a: [f64; 2], b: [f64; 2]) -> bool {
        if self.cfg.exact_edges {
            self.world.swept_disc_free(radius, a, b)
        } else {
            self.world
                .segment_free(radius, a, b, self.cfg.collision_step)
        }
    }

    pub(super) fn iterate_geometric(&mut self, x_rand: Pose2, radius: f64) -> bool {
        let cands = self.candidates_for(x_rand.xy());
        let step = self.cfg.step;
        let Some((p, from_id)) = self.extend_geometric(&cands, x_rand, radius) else {
            return false;
        };
        // choose parent among the near set, radius r(n)
        let n = self.nodes.len() as f64 + 1.0;
        let r = (self.gamma * (n.ln() / n).sqrt())
            .min(step)
            .max(self.cfg.collision_step);
        let near = self.near_geometric(p, r);
        let (best_parent, best_cost) = self.choose_parent_geometric(&near, from_id, p, radius);
        let pp = self.nodes[best_parent as usize].pose.xy();
        let heading = (p[1] - pp[1]).atan2(p[0] - pp[0]);
        let pose = Pose2::new(p[0], p[1], heading);
        let gd = self.goal_distance(pose);
        let new_id = self.push_node(Node {
            pose,
            parent: best_parent,
            cost: best_cost,
            dir: 1,
            pieces: Vec::new(),
            goal_dist: gd,
            retired: false,
        });
        self.rewire_geometric(&near, best_parent, best_cost, new_id, radius);
        self.connect_goal_geometric(new_id, best_cost, gd, radius);
        true
    }

    /// The new point: one step from the first candidate towards `x_rand` whose straight edge
    /// is free (or, with truncated extensions, the farthest free point short of it), and that
    /// candidate.
    fn extend_geometric(
        &self,
        cands: &[(f64, u32)],
        x_rand: Pose2,
        radius: f64,
    ) -> Option<([f64; 2], u32)> {
        let step = self.cfg.step;
        for &(_, cand) in cands {
            let from = self.nodes[cand as usize].pose.xy();
            let d = dist(from, x_rand.xy());
            if d < 1e-9 {
                continue;
            }
            let t = (step / d).min(1.0);
            let p = [
                from[0] + t * (x_rand.x - from[0]),
                from[1] + t * (x_rand.y - from[1]),
            ];
            if self.in_bounds(Pose2::new(p[0], p[1], 0.0)) && self.edge_free(radius, from, p) {
                return Some((p, cand));
            }
            if self.cfg.truncate_extensions
                && let Some(q) = self.truncated_geometric(from, x_rand, t * d, d, radius)
            {
                return Some((q, cand));
            }
        }
        None
    }

    /// Collision-truncated steering from `from` towards `x_rand` (at distance `d`) over `len`:
    /// the farthest free point along the edge, one check step short of the first collision, if
    /// it is at least the minimum extension away and its edge is free.
    fn truncated_geometric(
        &self,
        from: [f64; 2],
        x_rand: Pose2,
        len: f64,
        d: f64,
        radius: f64,
    ) -> Option<[f64; 2]> {
        let cs = self.cfg.collision_step;
        let n = (len / cs).floor() as usize;
        let fp = Footprint::Disc(radius);
        let mut last_free = 0usize;
        for j in 1..=n {
            let s = j as f64 * cs / d;
            let q = Pose2::new(
                from[0] + s * (x_rand.x - from[0]),
                from[1] + s * (x_rand.y - from[1]),
                0.0,
            );
            if !self.in_bounds(q) || self.world.collides(&fp, q) {
                break;
            }
            last_free = j;
        }
        let keep = last_free.saturating_sub(1);
        if keep as f64 * cs >= self.cfg.min_extension {
            let s = keep as f64 * cs / d;
            let q = [
                from[0] + s * (x_rand.x - from[0]),
                from[1] + s * (x_rand.y - from[1]),
            ];
            if self.edge_free(radius, from, q) {
                return Some(q);
            }
        }
        None
    }

    /// The nodes within `r` of `p`, with their distances, ring by ring of the grid.
    fn near_geometric(&self, p: [f64; 2], r: f64) -> Vec<(f64, u32)> {
        let mut near: Vec<(f64, u32)> = Vec::new();
        let rings = (r / self.grid.cell).ceil() as usize;
        for ring in 0..=rings {
            self.grid.ring(p, ring, |id| {
                let d = dist(self.nodes[id as usize].pose.xy(), p);
                if d <= r {
                    near.push((d, id));
                }
            });
        }
        near
    }

    /// The cheapest parent of `p` among `near` with a free edge (else `from_id`), and the cost
    /// through it.
    fn choose_parent_geometric(
        &self,
        near: &[(f64, u32)],
        from_id: u32,
        p: [f64; 2],
        radius: f64,
    ) -> (u32, f64) {
        let mut best_parent = from_id;
        let mut best_cost =
            self.nodes[from_id as usize].cost + dist(self.nodes[from_id as usize].pose.xy(), p);
        let mut by_cost: Vec<(f64, u32, f64)> = near
            .iter()
            .map(|&(d, id)| (self.nodes[id as usize].cost + d, id, d))
            .filter(|&(c, id, _)| c < best_cost && id != from_id)
            .collect();
        by_cost.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (c, id, _) in by_cost {
            if self.edge_free(radius, self.nodes[id as usize].pose.xy(), p) {
                best_parent = id;
                best_cost = c;
                break;
            }
        }
        (best_parent, best_cost)
    }

    /// Rewire: the near nodes cheaper through the new node `new_id` (at cost `cost`) get it as
    /// their parent.
    fn rewire_geometric(
        &mut self,
        near: &[(f64, u32)],
        parent: u32,
        cost: f64,
        new_id: u32,
        radius: f64,
    ) {
        let p = self.nodes[new_id as usize].pose.xy();
        for &(d, id) in near {
            if id == parent {
                continue;
            }
            let c = cost + d;
            if c + 1e-9 < self.nodes[id as usize].cost
                && self.edge_free(radius, p, self.nodes[id as usize].pose.xy())
            {
                self.reparent(id, new_id, c);
            }
        }
    }

    /// Goal connection from the new node `new_id` (at cost `cost`, `gd` from the goal): offered
    /// if within tolerance, else joined by a straight edge if within a step and better.
    fn connect_goal_geometric(&mut self, new_id: u32, cost: f64, gd: f64, radius: f64) {
        let p = self.nodes[new_id as usize].pose.xy();
        if gd <= self.cfg.goal_tolerance {
            self.offer_goal(new_id);
        } else if gd <= self.cfg.step {
            let c = cost + gd;
            let better = self.best_cost().is_none_or(|b| c + 1e-9 < b);
            if better && self.edge_free(radius, p, self.goal.xy()) {
                if self.best_goal != NONE
                    && self.nodes[self.best_goal as usize].pose.xy() == self.goal.xy()
                {
                    let g = self.best_goal;
                    self.reparent(g, new_id, c);
                } else {
                    let gpose = Pose2::new(
                        self.goal.x,
                        self.goal.y,
                        (self.goal.y - p[1]).atan2(self.goal.x - p[0]),
                    );
                    let gid = self.push_node(Node {
                        pose: gpose,
                        parent: new_id,
                        cost: c,
                        dir: 1,
                        pieces: Vec::new(),
                        goal_dist: 0.0,
                        retired: false,
                    });
                    self.offer_goal(gid);
                }
            }
        }
    }

    fn reparent(&mut self, id: u32, new_parent: u32, new_cost: f64) {
        let old = self.nodes[id as usize].parent;
        if old != NONE {
            self.children[old as usize].retain(|&c| c != id);
        }
        self.children[new_parent as usize].push(id);
        let pp = self.nodes[new_parent as usize].pose.xy();
        let n = &mut self.nodes[id as usize];
        n.parent = new_parent;
        n.pose.theta = (n.pose.y - pp[1]).atan2(n.pose.x - pp[0]);
        let delta = new_cost - n.cost;
        n.cost = new_cost;
        let mut stack: Vec<u32> = self.children[id as usize].clone();
        while let Some(c) = stack.pop() {
            self.nodes[c as usize].cost += delta;
            stack.extend_from_slice(&self.children[c as usize]);
        }
    }
}
