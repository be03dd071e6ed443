//! The goal-distance quartile heuristic (eq. 22) and the geometric mode's candidate sets.

use super::{NONE, QuartileScope, RrtStar, dist};

impl RrtStar<'_> {
    /// Collects the (approximately) k nearest nodes to `p` into `self.scratch`, sorted by distance.
    fn k_nearest(&mut self, p: [f64; 2], k: usize) {
        let mut found = std::mem::take(&mut self.scratch);
        found.clear();
        let max_ring = self.grid.nx.max(self.grid.ny);
        let mut r = 0;
        let mut extra = None;
        while r <= max_ring {
            self.grid.ring(p, r, |id| {
                let n = &self.nodes[id as usize];
                if !n.retired {
                    found.push((dist(n.pose.xy(), p), id));
                }
            });
            if extra.is_none() && found.len() >= k {
                extra = Some(r + 1);
            }
            if extra == Some(r) {
                break;
            }
            r += 1;
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        found.truncate(k);
        self.scratch = found;
    }

    fn update_quartiles(&mut self) {
        let n = self.nodes.len();
        // recompute when the tree has grown by an eighth (amortised O(1) per node)
        if n < 8 || n >= self.quartiles_at + (self.quartiles_at / 8).max(4) {
            let mut d: Vec<f64> = self
                .nodes
                .iter()
                .filter(|n| !n.retired)
                .map(|n| n.goal_dist)
                .collect();
            if d.is_empty() {
                return;
            }
            d.sort_by(|a, b| a.total_cmp(b));
            let q = |f: f64| d[((f * d.len() as f64) as usize).min(d.len() - 1)];
            self.quartiles = [q(0.25), q(0.5), q(0.75)];
            self.quartiles_at = n;
        }
    }

    fn class_of(&self, goal_dist: f64) -> usize {
        self.quartiles
            .iter()
            .take_while(|&&q| goal_dist > q)
            .count()
    }

    /// The node nearest to `p` in each goal-distance class (eq. 22), class 0 first; classes
    /// without nodes are skipped. Result in `self.scratch`.
    fn tree_quartile_candidates(&mut self, p: [f64; 2]) {
        self.update_quartiles();
        let mut best: [(f64, u32); 4] = [(f64::INFINITY, NONE); 4];
        let max_ring = self.grid.nx.max(self.grid.ny);
        for r in 0..=max_ring {
            // every node in ring r is at least (r - 1) cells away
            let bound = (r as f64 - 1.0).max(0.0) * self.grid.cell;
            if best.iter().all(|b| b.1 != NONE && b.0 <= bound) {
                break;
            }
            self.grid.ring(p, r, |id| {
                let n = &self.nodes[id as usize];
                if n.retired {
                    return;
                }
                let c = self.class_of(n.goal_dist);
                let d = dist(n.pose.xy(), p);
                if d < best[c].0 {
                    best[c] = (d, id);
                }
            });
        }
        self.scratch.clear();
        self.scratch.extend(best.iter().filter(|b| b.1 != NONE));
    }

    /// Candidate nodes for extending towards `p`, in the order they are tried.
    pub(super) fn candidates_for(&mut self, p: [f64; 2]) -> Vec<(f64, u32)> {
        if self.cfg.quartile_heuristic && self.cfg.quartile_scope == QuartileScope::Tree {
            self.tree_quartile_candidates(p);
            return self.scratch.clone();
        }
        self.k_nearest(p, self.cfg.candidates);
        let cands = self.scratch.clone();
        let order = self.quartile_order(&cands);
        order.into_iter().map(|i| cands[i]).collect()
    }

    /// the goal.
    pub(super) fn quartile_order(&self, cands: &[(f64, u32)]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..cands.len()).collect();
        if !self.cfg.quartile_heuristic {
            return order; // nearest first
        }
        // rank by goal distance, split into four classes of (nearly) equal size; within each
        // class keep the order of distance to the sample.
        let mut by_goal = order.clone();
        by_goal.sort_by(|&a, &b| {
            self.nodes[cands[a].1 as usize]
                .goal_dist
                .total_cmp(&self.nodes[cands[b].1 as usize].goal_dist)
        });
        let n = cands.len();
        let mut class = vec![0usize; n];
        for (rank, &i) in by_goal.iter().enumerate() {
            class[i] = (4 * rank) / n.max(1);
        }
        order.sort_by_key(|&i| class[i]); // stable: ties keep the distance-to-sample order
        order
    }
}
