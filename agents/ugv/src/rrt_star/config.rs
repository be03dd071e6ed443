//! The planner's settings, errors and result.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dubins::{Piece, piece_pose};
use crate::kinematics::VehicleParams;
use crate::world::Pose2;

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
    /// Kinematic mode: draw samples from the free space only (rejection of invalid draws).
    pub free_samples: bool,
    /// Kinematic mode: longest extension towards a sample along the exact curve (m), the
    /// steering distance η of Karaman and Frazzoli.
    pub kinematic_step: f64,
    /// Kinematic mode: the near set holds the ⌈k_rrt · ln n⌉ nodes nearest to a new node
    /// (k-nearest RRT*; asymptotic optimality needs k_rrt > e (1 + 1/d), d = 3).
    pub k_rrt: f64,
    /// Allow reverse motion (kinematic): Reeds–Shepp curves, else Dubins curves.
    pub allow_reverse: bool,
    /// Cost multiplier of reverse motion (kinematic).
    pub reverse_cost: f64,
    /// Extra cost of a change of direction (m, kinematic).
    pub cusp_cost: f64,
    /// Kinematic mode: before the first solution, new nodes this close to the goal (m) try an
    /// exact connection to it (afterwards every node that could improve the solution does).
    pub goal_connect_radius: f64,
    /// Kinematic mode: shortcut the result of [`plan`] with exact connections.
    pub shortcut: bool,
    /// Kinematic mode: when no candidate of any quartile class has a collision-free extension,
    /// extend the first candidate to the last free pose of its curve (a prefix of an exact curve
    /// is itself exact) if that is at least `min_extension` long.
    pub kinematic_truncate: bool,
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
            free_samples: true,
            kinematic_step: 2.5,
            k_rrt: 2.0 * std::f64::consts::E,
            allow_reverse: true,
            reverse_cost: 1.3,
            cusp_cost: 1.5,
            exact_edges: true,
            goal_connect_radius: 12.0,
            shortcut: true,
            truncate_extensions: false,
            kinematic_truncate: true,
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
