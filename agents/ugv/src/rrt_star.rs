//! RRT* (Karaman & Frazzoli 2011) with the paper's goal-distance quartile heuristic (eq. 22).
//!
//! Each iteration draws a sample (goal bias; informed ellipse sampling, Gammell et al. 2014,
//! once a solution exists), collects the k tree nodes nearest to it as the candidate set, splits
//! the candidates by their distance to the goal d_i = ‖x_i − x_goal‖ (eq. 22) into four quartile
//! classes, and tries to grow a branch from the class nearest to the goal first, moving to the next
//! class only when no node of the current class has a collision-free extension. When all four are
//! empty the sample is discarded.
//!
//! Two modes:
//! - **Geometric**: a disc in the plane; straight steering of at most η, choose-parent among the
//!   nodes within the shrinking radius r(n) = min(γ (log n / n)^{1/2}, η), rewiring, cost
//!   propagation to the descendants. Asymptotically optimal.
//! - **Kinematic**: the 4WS vehicle's footprint, extended with steering primitives (curvature
//!   −κmax, 0, +κmax, i.e. the paper's three virtual-wheel primitives mapped to full lock of this
//!   vehicle, R_min ≈ 1.77 m) over a fixed arc, forward and optionally reverse (multi-point turns),
//!   the footprint swept along the arc every `collision_step`. Without an exact two-point steering
//!   function (Reeds–Shepp is not implemented) choose-parent and rewiring are replaced by
//!   cost dominance on a (x, y, θ) lattice: a cheaper node entering a cell retires the cell's
//!   previous node from expansion. It is anytime (the best of all goal-reaching branches is kept)
//!   but **not** asymptotically optimal.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dubins::{Piece, chain_end, dubins_all, piece_pose, reverse_dubins_all};
use crate::kinematics::{VehicleParams, integrate_twist, wrap_angle};
use crate::world::{Footprint, PlanningWorld, Pose2};

/// Which problem the planner solves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PlannerMode {
    /// A disc of this radius (m) moving freely in the plane.
    Geometric {
        /// Disc radius (m).
        radius: f64,
    },
    /// The 4WS vehicle with its footprint and turning limit.
    Kinematic,
}

/// The node set split into goal-distance quartiles (eq. 22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum QuartileScope {
    /// All tree nodes: the quartile thresholds of the tree's goal distances; from each class the
    /// node nearest to the sample is a candidate, class 0 (nearest the goal) tried first.
    Tree,
    /// Only the `candidates` nodes nearest to the sample are split into four classes.
    Candidates,
}

/// Planner settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RrtConfig {
    /// Iteration budget of [`plan`].
    pub max_iterations: usize,
    /// Stop [`plan`] at the first solution.
    pub stop_at_first: bool,
    /// Geometric steering distance η (m).
    pub step: f64,
    /// Probability of sampling the goal.
    pub goal_bias: f64,
    /// Collision check spacing along edges (m).
    pub collision_step: f64,
    /// Goal position tolerance (m). The geometric mode connects to the goal exactly.
    pub goal_tolerance: f64,
    /// Goal heading tolerance (rad, kinematic mode).
    pub heading_tolerance: f64,
    /// Size k of the candidate set split into quartiles.
    pub candidates: usize,
    /// Apply the quartile heuristic (eq. 22); `false` extends from the nearest node (plain RRT*).
    pub quartile_heuristic: bool,
    /// Which nodes the quartiles are taken over.
    pub quartile_scope: QuartileScope,
    /// Informed sampling after the first solution.
    pub informed: bool,
    /// Arc length of each steering primitive (m, kinematic).
    pub arc_length: f64,
    /// Allow reverse primitives (kinematic).
    pub allow_reverse: bool,
    /// Cost multiplier of reverse motion (kinematic).
    pub reverse_cost: f64,
    /// Extra cost of a change of direction (m, kinematic).
    pub cusp_cost: f64,
    /// Kinematic mode: nodes this close to the goal (m) try an exact Dubins connection to it.
    pub goal_connect_radius: f64,
    /// Kinematic mode: shortcut the result of [`plan`] with exact connections.
    pub shortcut: bool,
    /// Geometric mode: when the full extension collides, extend to the farthest free point
    /// (collision-truncated steering) if that is at least `min_extension` long.
    pub truncate_extensions: bool,
    /// Shortest truncated extension (m).
    pub min_extension: f64,
    /// Geometric mode: check each edge exactly by sweeping the disc (a parry capsule query)
    /// instead of sampling it every `collision_step`.
    pub exact_edges: bool,
    /// Sampling and validity bounds (min, max); `None` uses the world's bounds.
    pub bounds: Option<([f64; 2], [f64; 2])>,
    /// Restrict the vehicle footprint to this turning area (kinematic).
    pub turning_area: Option<usize>,
    /// Vehicle (kinematic mode).
    pub vehicle: VehicleParams,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            max_iterations: 20_000,
            stop_at_first: false,
            step: 6.0,
            goal_bias: 0.05,
            collision_step: 0.1,
            goal_tolerance: 0.05,
            heading_tolerance: 0.2,
            candidates: 8,
            quartile_heuristic: true,
            quartile_scope: QuartileScope::Candidates,
            informed: true,
            arc_length: 0.6,
            allow_reverse: true,
            reverse_cost: 1.3,
            cusp_cost: 1.5,
            exact_edges: true,
            goal_connect_radius: 6.0,
            shortcut: true,
            truncate_extensions: false,
            min_extension: 0.3,
            bounds: None,
            turning_area: None,
            vehicle: VehicleParams::default(),
        }
    }
}

/// Planner errors.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanError {
    /// The start state is in collision or outside the bounds or turning area.
    #[error("start state is in collision or outside the allowed region")]
    StartInvalid,
    /// The goal state is in collision or outside the bounds or turning area.
    #[error("goal state is in collision or outside the allowed region")]
    GoalInvalid,
    /// A non-finite or out-of-range input.
    #[error("bad planner input: {0}")]
    BadInput(&'static str),
    /// The turning area named in the config does not exist.
    #[error("turning area {0} does not exist")]
    NoTurningArea(usize),
    /// No solution within the budget.
    #[error("no path found within {iterations} iterations ({nodes} nodes)")]
    NoPath {
        /// Iterations run.
        iterations: usize,
        /// Tree size.
        nodes: usize,
    },
}

/// A planned path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedPath {
    /// The tree nodes from start to goal (the reference nodes).
    pub waypoints: Vec<Pose2>,
    /// Kinematic mode: the motion from `waypoints[0]` as constant-curvature pieces (steering
    /// primitives and Dubins connections). Empty in geometric mode (straight edges between the
    /// waypoints).
    pub pieces: Vec<Piece>,
    /// Path length (m).
    pub length: f64,
    /// Tree cost (length with reverse and cusp penalties).
    pub cost: f64,
    /// Number of changes of direction.
    pub cusps: usize,
}

impl PlannedPath {
    /// The path densely sampled every `ds` m: (pose, direction, curvature) triples. Kinematic
    /// pieces are integrated exactly.
    pub fn densify(&self, ds: f64) -> Vec<(Pose2, i8, f64)> {
        let ds = ds.max(1e-3);
        let mut out = Vec::new();
        let Some(first) = self.waypoints.first() else {
            return out;
        };
        if self.pieces.is_empty() {
            out.push((*first, 1, 0.0));
            for w in self.waypoints.windows(2) {
                let (a, b) = (w[0], w[1]);
                let seg = (b.x - a.x).hypot(b.y - a.y);
                let n = ((seg / ds).ceil() as usize).max(1);
                for j in 1..=n {
                    let t = j as f64 / n as f64;
                    out.push((
                        Pose2::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), b.theta),
                        1,
                        0.0,
                    ));
                }
            }
            return out;
        }
        out.push((*first, self.pieces[0].dir, self.pieces[0].kappa));
        let mut at = *first;
        for pc in &self.pieces {
            let n = ((pc.length / ds).ceil() as usize).max(1);
            for j in 1..=n {
                let s = pc.length * j as f64 / n as f64;
                out.push((piece_pose(at, pc, s), pc.dir, pc.kappa));
            }
            at = piece_pose(at, pc, pc.length);
        }
        out
    }
}

#[derive(Debug, Clone)]
struct Node {
    pose: Pose2,
    parent: u32,
    cost: f64,
    dir: i8,
    pieces: Vec<Piece>,
    goal_dist: f64,
    retired: bool,
}

const NONE: u32 = u32::MAX;

struct NodeGrid {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl NodeGrid {
    fn new(min: [f64; 2], max: [f64; 2], cell: f64) -> Self {
        // at most 1024 × 1024 cells whatever the bounds
        let cell = cell.max((max[0] - min[0]).max(max[1] - min[1]) / 1024.0);
        let nx = (((max[0] - min[0]) / cell).ceil() as usize).clamp(1, 1024);
        let ny = (((max[1] - min[1]) / cell).ceil() as usize).clamp(1, 1024);
        Self {
            origin: min,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        }
    }
    fn idx(&self, p: [f64; 2]) -> (usize, usize) {
        let x = ((p[0] - self.origin[0]) / self.cell).floor().max(0.0) as usize;
        let y = ((p[1] - self.origin[1]) / self.cell).floor().max(0.0) as usize;
        (x.min(self.nx - 1), y.min(self.ny - 1))
    }
    fn insert(&mut self, p: [f64; 2], id: u32) {
        let (x, y) = self.idx(p);
        self.cells[y * self.nx + x].push(id);
    }
    /// Visits the nodes in the cells of ring `r` around `p`'s cell.
    fn ring(&self, p: [f64; 2], r: usize, mut f: impl FnMut(u32)) {
        let (cx, cy) = self.idx(p);
        let (cx, cy, r) = (cx as isize, cy as isize, r as isize);
        for y in (cy - r)..=(cy + r) {
            if y < 0 || y >= self.ny as isize {
                continue;
            }
            for x in (cx - r)..=(cx + r) {
                if x < 0 || x >= self.nx as isize {
                    continue;
                }
                if (y - cy).abs() != r && (x - cx).abs() != r {
                    continue;
                }
                for &id in &self.cells[y as usize * self.nx + x as usize] {
                    f(id);
                }
            }
        }
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// An RRT* planner instance: build it, then call [`RrtStar::iterate`] as often as the budget
/// allows, or use [`plan`].
pub struct RrtStar<'w> {
    world: &'w PlanningWorld,
    mode: PlannerMode,
    cfg: RrtConfig,
    start: Pose2,
    goal: Pose2,
    nodes: Vec<Node>,
    children: Vec<Vec<u32>>,
    grid: NodeGrid,
    lattice: std::collections::HashMap<(i32, i32, i32), u32>,
    bmin: [f64; 2],
    bmax: [f64; 2],
    rng: ChaCha8Rng,
    best_goal: u32,
    iterations: usize,
    first_solution_iteration: Option<usize>,
    gamma: f64,
    footprint: Footprint,
    primitives: Vec<(f64, i8)>,
    scratch: Vec<(f64, u32)>,
    quartiles: [f64; 3],
    quartiles_at: usize,
}

impl std::fmt::Debug for RrtStar<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RrtStar")
            .field("mode", &self.mode)
            .field("nodes", &self.nodes.len())
            .field("iterations", &self.iterations)
            .field("best_cost", &self.best_cost())
            .finish()
    }
}

impl<'w> RrtStar<'w> {
    /// Validates the inputs and seeds the tree with the start state.
    pub fn new(
        world: &'w PlanningWorld,
        mode: PlannerMode,
        cfg: RrtConfig,
        start: Pose2,
        goal: Pose2,
        seed: u64,
    ) -> Result<Self, PlanError> {
        if !start.is_finite() || !goal.is_finite() {
            return Err(PlanError::BadInput("non-finite start or goal"));
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let config_ok = positive(cfg.step)
            && cfg.collision_step.is_finite()
            && cfg.collision_step >= 1e-3
            && positive(cfg.goal_tolerance)
            && positive(cfg.arc_length)
            && (0.0..=1.0).contains(&cfg.goal_bias)
            && cfg.candidates > 0;
        if !config_ok {
            return Err(PlanError::BadInput(
                "config: step, goal tolerance, arc length > 0, collision step >= 1 mm, goal bias in [0, 1], candidates > 0",
            ));
        }
        let (footprint, grid_cell) = match mode {
            PlannerMode::Geometric { radius } => {
                if !(radius.is_finite() && radius >= 0.0) {
                    return Err(PlanError::BadInput("disc radius"));
                }
                (Footprint::Disc(radius), cfg.step.max(0.5))
            }
            PlannerMode::Kinematic => (cfg.vehicle.footprint(), 3.0),
        };
        if let Some(a) = cfg.turning_area
            && a >= world.turning_areas().len()
        {
            return Err(PlanError::NoTurningArea(a));
        }
        let (bmin, bmax) = cfg.bounds.unwrap_or_else(|| world.bounds());
        if !(bmin[0] < bmax[0]
            && bmin[1] < bmax[1]
            && bmin.iter().chain(&bmax).all(|v| v.is_finite()))
        {
            return Err(PlanError::BadInput("bounds"));
        }
        let kmax = cfg.vehicle.max_curvature();
        let mut primitives = vec![(-kmax, 1), (0.0, 1), (kmax, 1)];
        if cfg.allow_reverse {
            primitives.extend([(-kmax, -1), (0.0, -1), (kmax, -1)]);
        }
        let area = (bmax[0] - bmin[0]) * (bmax[1] - bmin[1]);
        // γ > γ* = 2 (1 + 1/d)^{1/d} (μ(X_free)/ζ_d)^{1/d}, d = 2; μ(X_free) bounded by the area
        let gamma = 2.0 * (1.5f64).sqrt() * (area / std::f64::consts::PI).sqrt() * 1.1;
        let mut me = Self {
            world,
            mode,
            cfg,
            start,
            goal,
            nodes: Vec::new(),
            children: Vec::new(),
            grid: NodeGrid::new(bmin, bmax, grid_cell),
            lattice: std::collections::HashMap::new(),
            bmin,
            bmax,
            rng: ChaCha8Rng::seed_from_u64(seed),
            best_goal: NONE,
            iterations: 0,
            first_solution_iteration: None,
            gamma,
            footprint,
            primitives,
            scratch: Vec::new(),
            quartiles: [f64::INFINITY; 3],
            quartiles_at: 0,
        };
        if !me.valid(start) {
            return Err(PlanError::StartInvalid);
        }
        if !me.valid(goal) {
            return Err(PlanError::GoalInvalid);
        }
        let gd = me.goal_distance(start);
        me.push_node(Node {
            pose: start,
            parent: NONE,
            cost: 0.0,
            dir: 1,
            pieces: Vec::new(),
            goal_dist: gd,
            retired: false,
        });
        if let PlannerMode::Geometric { .. } = mode {
            if gd <= me.cfg.goal_tolerance {
                me.best_goal = 0;
                me.first_solution_iteration = Some(0);
            }
        } else if me.at_goal(start) {
            me.best_goal = 0;
            me.first_solution_iteration = Some(0);
        }
        Ok(me)
    }

    fn goal_distance(&self, p: Pose2) -> f64 {
        // eq. 22
        dist(p.xy(), self.goal.xy())
    }

    fn in_bounds(&self, p: Pose2) -> bool {
        p.x >= self.bmin[0] && p.x <= self.bmax[0] && p.y >= self.bmin[1] && p.y <= self.bmax[1]
    }

    /// State validity: in bounds, collision-free, inside the turning area when one is set.
    fn valid(&self, p: Pose2) -> bool {
        if !self.in_bounds(p) || self.world.collides(&self.footprint, p) {
            return false;
        }
        match self.cfg.turning_area {
            Some(a) => self.world.footprint_inside_area(&self.footprint, p, a),
            None => true,
        }
    }

    fn at_goal(&self, p: Pose2) -> bool {
        self.goal_distance(p) <= self.cfg.goal_tolerance
            && wrap_angle(p.theta - self.goal.theta).abs() <= self.cfg.heading_tolerance
    }

    fn push_node(&mut self, n: Node) -> u32 {
        let id = self.nodes.len() as u32;
        self.grid.insert(n.pose.xy(), id);
        if n.parent != NONE {
            self.children[n.parent as usize].push(id);
        }
        self.nodes.push(n);
        self.children.push(Vec::new());
        id
    }

    /// Number of tree nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }
    /// Iterations run so far.
    pub fn iterations(&self) -> usize {
        self.iterations
    }
    /// The iteration at which the first solution was found.
    pub fn first_solution_iteration(&self) -> Option<usize> {
        self.first_solution_iteration
    }
    /// Cost of the best solution so far.
    pub fn best_cost(&self) -> Option<f64> {
        (self.best_goal != NONE).then(|| self.nodes[self.best_goal as usize].cost)
    }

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
    fn candidates_for(&mut self, p: [f64; 2]) -> Vec<(f64, u32)> {
        if self.cfg.quartile_heuristic && self.cfg.quartile_scope == QuartileScope::Tree {
            self.tree_quartile_candidates(p);
            return self.scratch.clone();
        }
        self.k_nearest(p, self.cfg.candidates);
        let cands = self.scratch.clone();
        let order = self.quartile_order(&cands);
        order.into_iter().map(|i| cands[i]).collect()
    }

    fn sample(&mut self) -> Pose2 {
        let theta = self
            .rng
            .random_range(-std::f64::consts::PI..std::f64::consts::PI);
        if self.rng.random::<f64>() < self.cfg.goal_bias {
            return self.goal;
        }
        if self.cfg.informed
            && let Some(c_best) = self.best_cost()
            && let PlannerMode::Geometric { .. } = self.mode
        {
            let c_min = dist(self.start.xy(), self.goal.xy());
            if c_best > c_min + 1e-9 {
                for _ in 0..32 {
                    let p = self.sample_ellipse(c_best, c_min);
                    if self.in_bounds(Pose2::new(p[0], p[1], 0.0)) {
                        return Pose2::new(p[0], p[1], theta);
                    }
                }
            }
        }
        let x = self.rng.random_range(self.bmin[0]..self.bmax[0]);
        let y = self.rng.random_range(self.bmin[1]..self.bmax[1]);
        Pose2::new(x, y, theta)
    }

    fn sample_ellipse(&mut self, c_best: f64, c_min: f64) -> [f64; 2] {
        let (s, g) = (self.start.xy(), self.goal.xy());
        let centre = [(s[0] + g[0]) / 2.0, (s[1] + g[1]) / 2.0];
        let ang = (g[1] - s[1]).atan2(g[0] - s[0]);
        let r1 = c_best / 2.0;
        let r2 = (c_best * c_best - c_min * c_min).max(0.0).sqrt() / 2.0;
        let rho = self.rng.random::<f64>().sqrt();
        let phi = self.rng.random_range(0.0..std::f64::consts::TAU);
        let (ux, uy) = (rho * phi.cos() * r1, rho * phi.sin() * r2);
        let (sa, ca) = ang.sin_cos();
        [centre[0] + ca * ux - sa * uy, centre[1] + sa * ux + ca * uy]
    }

    /// Runs one iteration; returns `true` when a node was added.
    pub fn iterate(&mut self) -> bool {
        self.iterations += 1;
        let x_rand = self.sample();
        match self.mode {
            PlannerMode::Geometric { radius } => self.iterate_geometric(x_rand, radius),
            PlannerMode::Kinematic => self.iterate_kinematic(x_rand),
        }
    }

    /// Quartile classes of the candidate set (eq. 22): indices into `cands`, class 0 nearest
    /// the goal.
    fn quartile_order(&self, cands: &[(f64, u32)]) -> Vec<usize> {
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

    fn edge_free(&self, radius: f64, a: [f64; 2], b: [f64; 2]) -> bool {
        if self.cfg.exact_edges {
            self.world.swept_disc_free(radius, a, b)
        } else {
            self.world
                .segment_free(radius, a, b, self.cfg.collision_step)
        }
    }

    fn iterate_geometric(&mut self, x_rand: Pose2, radius: f64) -> bool {
        let cands = self.candidates_for(x_rand.xy());
        let step = self.cfg.step;
        let mut new_pt = None;
        for &(_, cand) in &cands {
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
                new_pt = Some((p, cand));
                break;
            }
            if self.cfg.truncate_extensions {
                // collision-truncated steering: the farthest free point along the edge,
                // one check step short of the first collision
                let len = t * d;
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
                        new_pt = Some((q, cand));
                        break;
                    }
                }
            }
        }
        let Some((p, from_id)) = new_pt else {
            return false;
        };
        // choose parent among the near set, radius r(n)
        let n = self.nodes.len() as f64 + 1.0;
        let r = (self.gamma * (n.ln() / n).sqrt())
            .min(step)
            .max(self.cfg.collision_step);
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
        // rewire
        for &(d, id) in &near {
            if id == best_parent {
                continue;
            }
            let c = best_cost + d;
            if c + 1e-9 < self.nodes[id as usize].cost
                && self.edge_free(radius, p, self.nodes[id as usize].pose.xy())
            {
                self.reparent(id, new_id, c);
            }
        }
        // goal connection
        if gd <= self.cfg.goal_tolerance {
            self.offer_goal(new_id);
        } else if gd <= step {
            let c = best_cost + gd;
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
        true
    }

    fn offer_goal(&mut self, id: u32) {
        let c = self.nodes[id as usize].cost;
        if self.best_cost().is_none_or(|b| c < b) {
            self.best_goal = id;
        }
        if self.first_solution_iteration.is_none() {
            self.first_solution_iteration = Some(self.iterations);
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

    fn lattice_key(&self, p: Pose2) -> (i32, i32, i32) {
        let cell = (self.cfg.arc_length / 3.0).max(0.05);
        let tb = std::f64::consts::TAU / 72.0;
        (
            (p.x / cell).floor() as i32,
            (p.y / cell).floor() as i32,
            ((wrap_angle(p.theta) + std::f64::consts::PI) / tb).floor() as i32,
        )
    }

    /// Sweeps the footprint along a primitive; returns the end pose when valid.
    fn sweep(&self, from: Pose2, kappa: f64, dir: i8) -> Option<Pose2> {
        let len = self.cfg.arc_length;
        let n = ((len / self.cfg.collision_step).ceil() as usize).max(1);
        let mut end = from;
        for j in 1..=n {
            let s = len * j as f64 / n as f64;
            end = integrate_twist(from, dir as f64, 0.0, kappa, s);
            if !self.valid(end) {
                return None;
            }
        }
        Some(end)
    }

    /// Sweeps the footprint along a chain of pieces every `collision_step`.
    fn sweep_pieces(&self, from: Pose2, pieces: &[Piece]) -> bool {
        let mut at = from;
        for pc in pieces {
            let n = ((pc.length / self.cfg.collision_step).ceil() as usize).max(1);
            for j in 1..=n {
                if !self.valid(piece_pose(at, pc, pc.length * j as f64 / n as f64)) {
                    return false;
                }
            }
            at = piece_pose(at, pc, pc.length);
        }
        true
    }

    fn pieces_cost(&self, pieces: &[Piece], entry_dir: Option<i8>) -> f64 {
        let mut c = 0.0;
        let mut prev = entry_dir;
        for pc in pieces {
            c += pc.length
                * if pc.dir < 0 {
                    self.cfg.reverse_cost
                } else {
                    1.0
                };
            if prev.is_some_and(|d| d != pc.dir) {
                c += self.cfg.cusp_cost;
            }
            prev = Some(pc.dir);
        }
        c
    }

    /// Exact connections (forward or reverse Dubins) from `a` to `b`, cheapest first, with
    /// their cost given the direction the vehicle arrives at `a` with.
    fn connections(&self, a: Pose2, b: Pose2, entry_dir: Option<i8>) -> Vec<(f64, Vec<Piece>)> {
        let rho = self.cfg.vehicle.min_turning_radius();
        let mut all: Vec<(f64, Vec<Piece>)> = dubins_all(a, b, rho)
            .into_iter()
            .take(2)
            .chain(if self.cfg.allow_reverse {
                reverse_dubins_all(a, b, rho).into_iter().take(2).collect()
            } else {
                Vec::new()
            })
            .map(|(_, p)| (self.pieces_cost(&p, entry_dir), p))
            .collect();
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        all
    }

    /// Tries to join node `id` to the goal with an exact connection.
    fn connect_goal(&mut self, id: u32) {
        let n = &self.nodes[id as usize];
        let entry = (n.parent != NONE).then_some(n.dir);
        for (c, pieces) in self.connections(n.pose, self.goal, entry) {
            let total = self.nodes[id as usize].cost + c;
            if self.best_cost().is_some_and(|b| total >= b) {
                return;
            }
            if self.sweep_pieces(self.nodes[id as usize].pose, &pieces) {
                let dir = pieces.last().map_or(1, |p| p.dir);
                let gid = self.push_node(Node {
                    pose: self.goal,
                    parent: id,
                    cost: total,
                    dir,
                    pieces,
                    goal_dist: 0.0,
                    retired: true,
                });
                self.offer_goal(gid);
                return;
            }
        }
    }

    /// Shortcuts a kinematic path: greedily replaces runs of tree edges by a single exact
    /// connection when it is cheaper and valid.
    pub fn shortcut(&self, path: &PlannedPath) -> PlannedPath {
        if path.pieces.is_empty() || path.waypoints.len() < 3 {
            return path.clone();
        }
        // split the pieces back into edges between consecutive waypoints
        let mut edges: Vec<Vec<Piece>> = Vec::new();
        let mut at = path.waypoints[0];
        let mut cur = Vec::new();
        let mut wi = 1;
        for pc in &path.pieces {
            cur.push(*pc);
            at = piece_pose(at, pc, pc.length);
            if wi < path.waypoints.len() {
                let w = path.waypoints[wi];
                if (at.x - w.x).hypot(at.y - w.y) < 1e-6
                    && wrap_angle(at.theta - w.theta).abs() < 1e-6
                {
                    edges.push(std::mem::take(&mut cur));
                    wi += 1;
                }
            }
        }
        if !cur.is_empty() || edges.len() + 1 != path.waypoints.len() {
            return path.clone();
        }
        let wps = &path.waypoints;
        let mut out_w = vec![wps[0]];
        let mut out_p: Vec<Piece> = Vec::new();
        let mut i = 0;
        while i + 1 < wps.len() {
            let entry = out_p.last().map(|p| p.dir);
            let mut advanced = false;
            let mut j = wps.len() - 1;
            while j > i + 1 {
                let sub: Vec<Piece> = edges[i..j].iter().flatten().copied().collect();
                let exit = edges.get(j).and_then(|e| e.first()).map(|p| p.dir);
                let mut sub_c = self.pieces_cost(&sub, entry);
                if let (Some(x), Some(l)) = (exit, sub.last())
                    && x != l.dir
                {
                    sub_c += self.cfg.cusp_cost;
                }
                let found = self
                    .connections(wps[i], wps[j], entry)
                    .into_iter()
                    .find(|(c, p)| {
                        let mut c = *c;
                        if let (Some(x), Some(l)) = (exit, p.last())
                            && x != l.dir
                        {
                            c += self.cfg.cusp_cost;
                        }
                        c + 1e-9 < sub_c && self.sweep_pieces(wps[i], p)
                    });
                if let Some((_, p)) = found {
                    out_p.extend(p);
                    out_w.push(wps[j]);
                    i = j;
                    advanced = true;
                    break;
                }
                j -= 1;
            }
            if !advanced {
                out_p.extend(edges[i].iter().copied());
                out_w.push(wps[i + 1]);
                i += 1;
            }
        }
        let length = out_p.iter().map(|p| p.length).sum();
        let cost = self.pieces_cost(&out_p, None);
        let cusps = out_p.windows(2).filter(|w| w[0].dir != w[1].dir).count();
        let end = chain_end(out_w[0], &out_p);
        let last = out_w[out_w.len() - 1];
        if (end.x - last.x).hypot(end.y - last.y) > 1e-6 {
            return path.clone();
        }
        PlannedPath {
            waypoints: out_w,
            pieces: out_p,
            length,
            cost,
            cusps,
        }
    }

    fn iterate_kinematic(&mut self, x_rand: Pose2) -> bool {
        let cands = self.candidates_for(x_rand.xy());
        let w_theta = 0.5;
        for &(_, from_id) in &cands {
            let from = self.nodes[from_id as usize].clone();
            // primitives ranked by how close their end comes to the sample
            let mut ranked: Vec<(f64, f64, i8, Pose2)> = self
                .primitives
                .iter()
                .map(|&(kap, dir)| {
                    let e = integrate_twist(from.pose, dir as f64, 0.0, kap, self.cfg.arc_length);
                    let m = dist(e.xy(), x_rand.xy())
                        + w_theta * wrap_angle(e.theta - x_rand.theta).abs();
                    (m, kap, dir, e)
                })
                .collect();
            ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, kap, dir, _) in ranked.into_iter().take(2) {
                let mut c = from.cost
                    + self.cfg.arc_length * if dir < 0 { self.cfg.reverse_cost } else { 1.0 };
                if from.parent != NONE && from.dir != dir {
                    c += self.cfg.cusp_cost;
                }
                let end_guess =
                    integrate_twist(from.pose, dir as f64, 0.0, kap, self.cfg.arc_length);
                let key = self.lattice_key(end_guess);
                let prev = self.lattice.get(&key).copied();
                if let Some(pid) = prev
                    && self.nodes[pid as usize].cost <= c + 1e-9
                {
                    continue;
                }
                let Some(end) = self.sweep(from.pose, kap, dir) else {
                    continue;
                };
                if let Some(pid) = prev {
                    self.nodes[pid as usize].retired = true;
                }
                let gd = self.goal_distance(end);
                let id = self.push_node(Node {
                    pose: end,
                    parent: from_id,
                    cost: c,
                    dir,
                    pieces: vec![Piece {
                        kappa: kap,
                        length: self.cfg.arc_length,
                        dir,
                    }],
                    goal_dist: gd,
                    retired: false,
                });
                self.lattice.insert(key, id);
                if self.at_goal(end) {
                    self.offer_goal(id);
                } else if gd <= self.cfg.goal_connect_radius {
                    self.connect_goal(id);
                }
                return true;
            }
        }
        false
    }

    /// Runs until `max_iterations` more iterations have run or `stop` returns `true`
    /// (checked after every iteration).
    pub fn run_until(&mut self, max_iterations: usize, mut stop: impl FnMut(&Self) -> bool) {
        for _ in 0..max_iterations {
            self.iterate();
            if stop(self) {
                break;
            }
        }
    }

    /// The best path found so far.
    pub fn best_path(&self) -> Option<PlannedPath> {
        if self.best_goal == NONE {
            return None;
        }
        let mut ids = Vec::new();
        let mut c = self.best_goal;
        while c != NONE {
            ids.push(c);
            c = self.nodes[c as usize].parent;
            if ids.len() > self.nodes.len() {
                return None; // a cycle would be a bug; never loop forever
            }
        }
        ids.reverse();
        let waypoints: Vec<Pose2> = ids.iter().map(|&i| self.nodes[i as usize].pose).collect();
        let pieces: Vec<Piece> = ids
            .iter()
            .flat_map(|&i| self.nodes[i as usize].pieces.iter().copied())
            .collect();
        let length = match self.mode {
            PlannerMode::Geometric { .. } => waypoints
                .windows(2)
                .map(|w| dist(w[0].xy(), w[1].xy()))
                .sum(),
            PlannerMode::Kinematic => pieces.iter().map(|p| p.length).sum(),
        };
        let cusps = pieces.windows(2).filter(|w| w[0].dir != w[1].dir).count();
        Some(PlannedPath {
            waypoints,
            pieces,
            length,
            cost: self.nodes[self.best_goal as usize].cost,
            cusps,
        })
    }

    /// The best path, shortcut in kinematic mode (see [`RrtStar::shortcut`]).
    pub fn best_path_shortcut(&self) -> Option<PlannedPath> {
        self.best_path().map(|p| self.shortcut(&p))
    }
}

/// Plans from `start` to `goal` within `cfg.max_iterations` iterations.
pub fn plan(
    world: &PlanningWorld,
    mode: PlannerMode,
    cfg: &RrtConfig,
    start: Pose2,
    goal: Pose2,
    seed: u64,
) -> Result<PlannedPath, PlanError> {
    let mut t = RrtStar::new(world, mode, cfg.clone(), start, goal, seed)?;
    let stop_first = cfg.stop_at_first;
    t.run_until(cfg.max_iterations, |t| {
        stop_first && t.best_cost().is_some()
    });
    let best = if cfg.shortcut {
        t.best_path_shortcut()
    } else {
        t.best_path()
    };
    best.ok_or(PlanError::NoPath {
        iterations: t.iterations(),
        nodes: t.node_count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::vineyard_uturn_world;

    #[test]
    fn geometric_solves_uturn_and_path_is_valid() {
        let (world, start, goal) = vineyard_uturn_world();
        let cfg = RrtConfig {
            max_iterations: 6000,
            ..RrtConfig::default()
        };
        let p = plan(
            &world,
            PlannerMode::Geometric { radius: 0.5 },
            &cfg,
            start,
            goal,
            7,
        )
        .expect("path");
        let last = p.waypoints.last().expect("last");
        assert!(dist(last.xy(), goal.xy()) <= 0.05);
        // the straight-line distance is 22.5 m; going round the row ends is at least 32 m
        assert!(p.length >= 32.0, "length {}", p.length);
        assert!(p.length < 45.0, "length {}", p.length);
        for w in p.waypoints.windows(2) {
            assert!(world.segment_free(0.5, w[0].xy(), w[1].xy(), 0.05));
        }
    }

    #[test]
    fn rewiring_improves_with_iterations() {
        let (world, start, goal) = vineyard_uturn_world();
        let mode = PlannerMode::Geometric { radius: 0.5 };
        let mut t =
            RrtStar::new(&world, mode, RrtConfig::default(), start, goal, 3).expect("planner");
        t.run_until(50_000, |t| t.best_cost().is_some());
        let first = t.best_cost().expect("first solution");
        t.run_until(20_000, |_| false);
        let later = t.best_cost().expect("still a solution");
        assert!(later <= first);
        assert!(later < 34.0, "after 20k more iterations: {later}");
    }

    #[test]
    fn quartile_classes_are_tried_nearest_goal_first() {
        let (world, start, goal) = vineyard_uturn_world();
        let cfg = RrtConfig {
            quartile_scope: QuartileScope::Candidates,
            ..RrtConfig::default()
        };
        let mut t = RrtStar::new(
            &world,
            PlannerMode::Geometric { radius: 0.5 },
            cfg,
            start,
            goal,
            1,
        )
        .expect("planner");
        // eight fake nodes with known goal distances; candidates listed by distance to the sample
        let gd = [9.0, 1.0, 8.0, 2.0, 7.0, 3.0, 6.0, 4.0];
        let mut cands = Vec::new();
        for (k, g) in gd.iter().enumerate() {
            let id = t.push_node(Node {
                pose: Pose2::new(50.0 + k as f64, 30.0, 0.0),
                parent: 0,
                cost: 1.0,
                dir: 1,
                pieces: Vec::new(),
                goal_dist: *g,
                retired: false,
            });
            cands.push((k as f64, id));
        }
        let order: Vec<f64> = t.quartile_order(&cands).iter().map(|&i| gd[i]).collect();
        // quartile 1 = {1, 2} (kept in distance-to-sample order), then {3, 4}, {6, 7}, {8, 9}
        assert_eq!(order, vec![1.0, 2.0, 3.0, 4.0, 7.0, 6.0, 9.0, 8.0]);
        let plain = RrtStar::new(
            &world,
            PlannerMode::Geometric { radius: 0.5 },
            RrtConfig {
                quartile_heuristic: false,
                ..RrtConfig::default()
            },
            start,
            goal,
            1,
        )
        .expect("planner");
        assert_eq!(plain.quartile_order(&cands), (0..8).collect::<Vec<_>>());
    }

    #[test]
    fn same_seed_same_path() {
        let (world, start, goal) = vineyard_uturn_world();
        let cfg = RrtConfig {
            max_iterations: 3000,
            ..RrtConfig::default()
        };
        let mode = PlannerMode::Geometric { radius: 0.5 };
        let a = plan(&world, mode, &cfg, start, goal, 17).expect("a");
        let b = plan(&world, mode, &cfg, start, goal, 17).expect("b");
        assert_eq!(a, b);
    }

    #[test]
    fn bad_inputs_fail_cleanly() {
        let (world, start, goal) = vineyard_uturn_world();
        let mode = PlannerMode::Geometric { radius: 0.5 };
        let cfg = RrtConfig::default();
        // inside a row canopy
        let bad = Pose2::new(30.0, 5.0, 0.0);
        assert_eq!(
            plan(&world, mode, &cfg, bad, goal, 1).err(),
            Some(PlanError::StartInvalid)
        );
        assert_eq!(
            plan(&world, mode, &cfg, start, bad, 1).err(),
            Some(PlanError::GoalInvalid)
        );
        let nan = Pose2::new(f64::NAN, 0.0, 0.0);
        assert!(matches!(
            plan(&world, mode, &cfg, nan, goal, 1),
            Err(PlanError::BadInput(_))
        ));
        let cfg_area = RrtConfig {
            turning_area: Some(3),
            ..RrtConfig::default()
        };
        assert_eq!(
            plan(&world, PlannerMode::Kinematic, &cfg_area, start, goal, 1).err(),
            Some(PlanError::NoTurningArea(3))
        );
    }

    #[test]
    fn unreachable_goal_reports_failure_within_budget() {
        // goal enclosed by a box of segments
        let segs = vec![
            [[10.0, 10.0], [12.0, 10.0]],
            [[12.0, 10.0], [12.0, 12.0]],
            [[12.0, 12.0], [10.0, 12.0]],
            [[10.0, 12.0], [10.0, 10.0]],
            [[0.0, 0.0], [20.0, 0.0]],
            [[20.0, 0.0], [20.0, 20.0]],
        ];
        let world = PlanningWorld::new(&[], &segs, &[]).expect("world");
        let cfg = RrtConfig {
            max_iterations: 2000,
            ..RrtConfig::default()
        };
        let r = plan(
            &world,
            PlannerMode::Geometric { radius: 0.2 },
            &cfg,
            Pose2::new(2.0, 2.0, 0.0),
            Pose2::new(11.0, 11.0, 0.0),
            5,
        );
        assert!(matches!(
            r,
            Err(PlanError::NoPath {
                iterations: 2000,
                ..
            })
        ));
    }

    #[test]
    fn kinematic_uturn_in_headland() {
        let (world, _, _) = vineyard_uturn_world();
        let start = Pose2::new(61.0, 3.75, 0.0);
        let goal = Pose2::new(61.0, 11.25, std::f64::consts::PI);
        let cfg = RrtConfig::default();
        let mut t = RrtStar::new(&world, PlannerMode::Kinematic, cfg.clone(), start, goal, 11)
            .expect("planner");
        t.run_until(30_000, |t| t.best_cost().is_some());
        let raw = t.best_path().expect("kinematic path");
        let p = t.shortcut(&raw);
        assert!(
            p.cost <= raw.cost + 1e-9,
            "shortcut {} raw {}",
            p.cost,
            raw.cost
        );
        let kmax = cfg.vehicle.max_curvature();
        let fp = cfg.vehicle.footprint();
        for path in [&raw, &p] {
            for pc in &path.pieces {
                assert!(pc.kappa.abs() <= kmax + 1e-9);
            }
            let dense = path.densify(0.05);
            for (pose, _, _) in &dense {
                assert!(!world.collides(&fp, *pose));
            }
            // the goal is joined exactly (within the 0.05 m of the benchmark)
            let (end, _, _) = dense.last().copied().expect("end");
            assert!(dist(end.xy(), goal.xy()) <= 0.05, "{end:?}");
            assert!(wrap_angle(end.theta - goal.theta).abs() <= 1e-6);
        }
        // no tighter than the vehicle allows: longer than a half circle of the minimum radius
        assert!(p.length >= std::f64::consts::PI * 1.7);
    }
}
