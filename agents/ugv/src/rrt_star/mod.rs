//! RRT* (Karaman & Frazzoli 2011) with the paper's goal-distance quartile heuristic (eq. 22).
//!
//! Each iteration draws a sample (goal bias; informed sampling, Gammell et al. 2014, once a
//! solution exists; in kinematic mode from the free space only, by rejection), collects the k tree nodes nearest to it as the candidate set, splits the
//! candidates by their distance to the goal d_i = ‖x_i − x_goal‖ (eq. 22) into four quartile
//! classes, and tries to grow a branch from the class nearest to the goal first, moving to the
//! next class only when no node of the current class has a collision-free extension.
//!
//! Two modes:
//! - **Geometric** ([`geometric`]): a disc in the plane; straight steering of at most η,
//!   choose-parent among the nodes within the shrinking radius r(n) = min(γ (log n / n)^{1/2}, η),
//!   rewiring, cost propagation to the descendants.
//! - **Kinematic** ([`kinematic`]): the 4WS vehicle's footprint on SE(2) with exact steering:
//!   the cheapest Dubins curve (forward only) or Reeds–Shepp curve (with reverse, at the config's
//!   reverse weight and cusp charge) from [`crate::curves`], swept with the footprint every
//!   `collision_step` of arc. Extension, choose-parent and rewiring all use that curve, the near
//!   set is the ⌈k_rrt ln n⌉ nearest nodes from a k-d tree (kiddo) over (x, y, ρ cos θ, ρ sin θ),
//!   candidate edges are checked lazily (cheapest first, only until one is free), the curve
//!   searches of choose-parent, rewiring and the goal join stop at the cost that would still
//!   help ([`crate::curves::shortest_below`]), and the goal is joined exactly. This is k-nearest RRT* on this state space. The direction the vehicle
//!   arrives at a node with is part of the node's state (a cusp is charged against it), so a
//!   rewire that would change it under existing children is not made.
//!
//! Both modes are anytime: [`RrtStar::best_path`] is the best solution so far;
//! [`RrtStar::shortcut`] is a separate post-step (greedy exact reconnection of the path's nodes).

mod config;
mod geometric;
mod grid;
mod kinematic;
mod quartile;
mod sampling;
mod shortcut;
#[cfg(test)]
mod tests;

use std::cell::Cell;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use config::{PlanError, PlannedPath, PlannerMode, QuartileScope, RrtConfig};

use crate::curves::{CurveCosts, Gears};
use crate::dubins::Piece;
use crate::kinematics::wrap_angle;
use crate::world::{Footprint, PlanningWorld, Pose2};
use grid::NodeGrid;

#[derive(Debug, Clone)]
struct Node {
    pose: Pose2,
    parent: u32,
    cost: f64,
    /// Direction of the last piece into this node (+1 at the start).
    dir: i8,
    /// The edge from the parent (kinematic mode).
    pieces: Vec<Piece>,
    goal_dist: f64,
    retired: bool,
}

const NONE: u32 = u32::MAX;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// A tree node as the plots draw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeNode {
    /// The node's pose.
    pub pose: Pose2,
    /// Index of the parent node (`None` for the root).
    pub parent: Option<usize>,
    /// Cost from the start.
    pub cost: f64,
}

/// Work counters of a planner instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Footprint placements tested against the world.
    pub collision_checks: u64,
    /// Exact steering curves computed.
    pub steer_calls: u64,
    /// Edges swept (lazy checking sweeps only the ones that could be used).
    pub edges_checked: u64,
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
    kd: kiddo::KdTree<f64, 4>,
    bmin: [f64; 2],
    bmax: [f64; 2],
    rng: ChaCha8Rng,
    best_goal: u32,
    iterations: usize,
    first_solution_iteration: Option<usize>,
    gamma: f64,
    footprint: Footprint,
    scratch: Vec<(f64, u32)>,
    quartiles: [f64; 3],
    quartiles_at: usize,
    gears: Gears,
    costs: CurveCosts,
    rho: f64,
    checks: Cell<u64>,
    steers: Cell<u64>,
    edges: Cell<u64>,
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

/// A finite, strictly positive number.
fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Checks the planner's configuration: steps, tolerances and costs in range.
fn check_config(cfg: &RrtConfig) -> Result<(), PlanError> {
    let config_ok = positive(cfg.step)
        && cfg.collision_step.is_finite()
        && cfg.collision_step >= 1e-3
        && positive(cfg.goal_tolerance)
        && positive(cfg.kinematic_step)
        && positive(cfg.k_rrt)
        && cfg.reverse_cost.is_finite()
        && cfg.reverse_cost >= 1.0
        && cfg.cusp_cost.is_finite()
        && cfg.cusp_cost >= 0.0
        && (0.0..=1.0).contains(&cfg.goal_bias)
        && cfg.candidates > 0;
    if !config_ok {
        return Err(PlanError::BadInput(
            "config: step, goal tolerance, kinematic step, k_rrt > 0, collision step >= 1 mm, reverse cost >= 1, cusp cost >= 0, goal bias in [0, 1], candidates > 0",
        ));
    }
    Ok(())
}

/// What [`RrtStar::new`] derives from its inputs once they are checked.
struct Checked {
    footprint: Footprint,
    grid_cell: f64,
    bmin: [f64; 2],
    bmax: [f64; 2],
    rho: f64,
}

impl Checked {
    /// Checks the inputs in order: start and goal, the configuration, the disc, the turning
    /// area, the bounds, the vehicle's turning radius.
    fn new(
        world: &PlanningWorld,
        mode: PlannerMode,
        cfg: &RrtConfig,
        start: Pose2,
        goal: Pose2,
    ) -> Result<Self, PlanError> {
        if !start.is_finite() || !goal.is_finite() {
            return Err(PlanError::BadInput("non-finite start or goal"));
        }
        check_config(cfg)?;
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
        let rho = cfg.vehicle.min_turning_radius();
        if !positive(rho) {
            return Err(PlanError::BadInput("vehicle turning radius"));
        }
        Ok(Self {
            footprint,
            grid_cell,
            bmin,
            bmax,
            rho,
        })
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
        let Checked {
            footprint,
            grid_cell,
            bmin,
            bmax,
            rho,
        } = Checked::new(world, mode, &cfg, start, goal)?;
        let area = (bmax[0] - bmin[0]) * (bmax[1] - bmin[1]);
        // γ > γ* = 2 (1 + 1/d)^{1/d} (μ(X_free)/ζ_d)^{1/d}, d = 2; μ(X_free) bounded by the area
        let gamma = 2.0 * (1.5f64).sqrt() * (area / std::f64::consts::PI).sqrt() * 1.1;
        let gears = if cfg.allow_reverse {
            Gears::Both
        } else {
            Gears::Forward
        };
        let costs = CurveCosts {
            reverse: cfg.reverse_cost,
            cusp: cfg.cusp_cost,
        };
        let mut me = Self {
            world,
            mode,
            cfg,
            start,
            goal,
            nodes: Vec::new(),
            children: Vec::new(),
            grid: NodeGrid::new(bmin, bmax, grid_cell),
            kd: kiddo::KdTree::new(),
            bmin,
            bmax,
            rng: ChaCha8Rng::seed_from_u64(seed),
            best_goal: NONE,
            iterations: 0,
            first_solution_iteration: None,
            gamma,
            footprint,
            scratch: Vec::new(),
            quartiles: [f64::INFINITY; 3],
            quartiles_at: 0,
            gears,
            costs,
            rho,
            checks: Cell::new(0),
            steers: Cell::new(0),
            edges: Cell::new(0),
        };
        if !me.valid(start) {
            return Err(PlanError::StartInvalid);
        }
        if !me.valid(goal) {
            return Err(PlanError::GoalInvalid);
        }
        me.seed_root();
        Ok(me)
    }

    /// The root of the tree at the start; a solution already when the start is at the goal.
    fn seed_root(&mut self) {
        let start = self.start;
        let gd = self.goal_distance(start);
        let root = self.push_node(Node {
            pose: start,
            parent: NONE,
            cost: 0.0,
            dir: 1,
            pieces: Vec::new(),
            goal_dist: gd,
            retired: false,
        });
        match self.mode {
            PlannerMode::Geometric { .. } => {
                if gd <= self.cfg.goal_tolerance {
                    self.best_goal = 0;
                    self.first_solution_iteration = Some(0);
                }
            }
            PlannerMode::Kinematic => {
                self.kd_add(root);
                if self.at_goal(start) {
                    self.best_goal = 0;
                    self.first_solution_iteration = Some(0);
                }
            }
        }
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
        self.checks.set(self.checks.get() + 1);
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
        if let PlannerMode::Geometric { .. } = self.mode {
            self.grid.insert(n.pose.xy(), id);
        }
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
    /// The work done so far.
    pub fn counters(&self) -> Counters {
        Counters {
            collision_checks: self.checks.get(),
            steer_calls: self.steers.get(),
            edges_checked: self.edges.get(),
        }
    }
    /// The tree: every node with its parent's index (node 0 is the start).
    pub fn tree(&self) -> Vec<TreeNode> {
        self.nodes
            .iter()
            .map(|n| TreeNode {
                pose: n.pose,
                parent: (n.parent != NONE).then_some(n.parent as usize),
                cost: n.cost,
            })
            .collect()
    }

    /// Runs one iteration; returns `true` when a node was added.
    pub fn iterate(&mut self) -> bool {
        self.iterations += 1;
        let x_rand = match self.mode {
            PlannerMode::Kinematic if self.cfg.free_samples => self.sample_free(),
            _ => self.sample(),
        };
        match self.mode {
            PlannerMode::Geometric { radius } => self.iterate_geometric(x_rand, radius),
            PlannerMode::Kinematic => self.iterate_kinematic(x_rand),
        }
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
