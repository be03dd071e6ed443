//! A dense dual active-set solver for strictly convex quadratic programs, written for the
//! fleet's model predictive controllers (the quadrotor's condensed MPC and the fixed-wing's
//! tube MPC), where the Hessian and the constraint matrix are constant and only the linear term
//! and the bounds change from one control step to the next.
//!
//! # Problem
//!
//! ```text
//!   minimise   ½ xᵀH x + fᵀx
//!   subject to lᵢ ≤ xᵢ ≤ uᵢ        (i < n, simple bounds)
//!              lₙ₊ⱼ ≤ aⱼᵀx ≤ uₙ₊ⱼ  (j < m, general rows)
//! ```
//!
//! with `H` symmetric positive definite, bounds `±∞` allowed and `l = u` meaning an equality.
//! The rows are numbered `0..n` for the bounds and `n..n+m` for the general rows; `C = [I; A]`
//! stacks them.
//!
//! # Method (DAQP's scheme)
//!
//! Arnström, Bemporad and Axehill (2022), "A dual active-set solver for embedded quadratic
//! programming using recursive LDLᵀ updates", IEEE TAC 67(8). Set-up ([`DenseQp::new`]) factors
//! `H = L Lᵀ` once and forms `M = C L⁻ᵀ` (one dense row per constraint). With `y = Lᵀx + L⁻¹f`
//! the QP becomes the least-distance problem `min ½‖y‖²` s.t. `l − C x_u ≤ M y ≤ u − C x_u`,
//! where `x_u = −H⁻¹f` is the unconstrained minimiser: each step ([`DenseQp::solve`]) only
//! needs two triangular solves for `x_u` and the shifted bounds.
//!
//! The dual of the least-distance problem, `min ½λᵀ M Mᵀ λ + bᵀλ` with sign-constrained
//! multipliers (λ ≥ 0 at an upper bound, λ ≤ 0 at a lower one), is solved by a primal
//! active-set method, so every iterate is dual feasible and the primal `y = −M_Wᵀλ_W` is
//! improved towards feasibility:
//!
//! 1. With the working set `W` (rows held at a bound), solve `M_W M_Wᵀ λ* = −b_W` through an
//!    LDLᵀ factor of `M_W M_Wᵀ` that is updated, never rebuilt: a row is appended with one
//!    forward substitution, a removed row is a rank-one update of the trailing block
//!    (Gill, Golub, Murray and Saunders 1974, method C1).
//! 2. If some multiplier of `λ*` has the wrong sign, step from `λ` towards `λ*` until the first
//!    one reaches zero and drop that row (ties: the most negative).
//! 3. Otherwise `λ = λ*`; form `x`, and add the most violated row (violation over the row's
//!    norm in `y`, i.e. the distance to its hyperplane). No violation beyond the primal
//!    tolerance: optimal.
//! 4. Degenerate and dependent sets: a row whose new pivot of the LDLᵀ factor is zero (relative
//!    to `‖Mⱼ‖²`) is linearly dependent on `W`. DAQP's rule then moves `λ` along the null-space
//!    direction `p` of `M_W M_Wᵀ` (`Lᵀp = e_last`, which leaves `y` unchanged and decreases the
//!    dual objective), until a multiplier of `W` reaches zero, and drops that row, which makes
//!    the set independent again. When no multiplier blocks, the dual is unbounded: the QP is
//!    primal infeasible ([`QpError::Infeasible`]).
//!
//! Warm start: the previous step's active set ([`ActiveSet`]) is loaded into `W` (rows now
//! dependent or without a finite bound on that side are skipped) with `λ = 0`, which is dual
//! feasible; rows that are no longer active are dropped by step 2 one at a time. On an MPC whose
//! active set changes little between steps, most solves take zero or a few iterations.
//!
//! Every add and every removal counts as one iteration; past [`QpSettings::max_iter`] the solve
//! stops with [`QpError::IterationLimit`], and a pivot that lost its sign or a non-finite result
//! gives [`QpError::Numerical`]. The callers (the MPCs) then fall back to their reference
//! solver (clarabel) and count the fallback.
//!
//! No allocation happens in [`DenseQp::solve`]: every workspace is sized at set-up.
//!
//! [`kkt`] checks a solution: stationarity, primal feasibility, multiplier signs and
//! complementarity, each scaled.

pub mod kkt;
mod solver;

pub use kkt::{KktResiduals, kkt_residuals};
pub use solver::{DenseQp, SolveInfo};

use serde::{Deserialize, Serialize};

/// Which bound of a row is held active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// `cᵢᵀx = lᵢ` (multiplier ≤ 0 in this crate's sign convention).
    Lower,
    /// `cᵢᵀx = uᵢ` (multiplier ≥ 0); also used for equality rows.
    Upper,
}

impl Side {
    /// +1 for the upper bound, −1 for the lower one.
    pub fn sign(self) -> f64 {
        match self {
            Side::Upper => 1.0,
            Side::Lower => -1.0,
        }
    }
}

/// A set of active rows (row index in `0..n+m`, side), used to warm-start the next solve.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActiveSet {
    rows: Vec<(usize, Side)>,
}

impl ActiveSet {
    /// The empty set (a cold start).
    pub fn new() -> Self {
        Self::default()
    }
    /// An empty set with room for `cap` rows.
    pub fn with_capacity(cap: usize) -> Self {
        Self {
            rows: Vec::with_capacity(cap),
        }
    }
    /// Remove every row (keeps the allocation).
    pub fn clear(&mut self) {
        self.rows.clear();
    }
    /// Add a row.
    pub fn push(&mut self, row: usize, side: Side) {
        self.rows.push((row, side));
    }
    /// The rows in the order they were added.
    pub fn rows(&self) -> &[(usize, Side)] {
        &self.rows
    }
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// True when no row is active.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// True when `row` is in the set (either side).
    pub fn contains(&self, row: usize) -> bool {
        self.rows.iter().any(|&(r, _)| r == row)
    }
    /// Copy another set into this one, reusing the allocation.
    pub fn copy_from(&mut self, other: &ActiveSet) {
        self.rows.clear();
        self.rows.extend_from_slice(&other.rows);
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QpSettings {
    /// Iteration cap (additions plus removals of rows).
    pub max_iter: usize,
    /// A row counts as violated when it exceeds its bound by more than
    /// `primal_tol · max(1, |bound|)`.
    pub primal_tol: f64,
    /// A multiplier of the wrong sign smaller than `dual_tol · max(1, ‖λ‖∞)` is taken as zero.
    pub dual_tol: f64,
    /// A new pivot of the LDLᵀ factor below `pivot_tol · ‖Mⱼ‖²` marks row j as linearly
    /// dependent on the working set.
    pub pivot_tol: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            primal_tol: 1e-10,
            dual_tol: 1e-12,
            pivot_tol: 1e-10,
        }
    }
}

/// Why a solve gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
pub enum QpError {
    /// The dual is unbounded along a direction no multiplier blocks: no `x` satisfies the
    /// constraints (or two bounds of a row are crossed).
    #[error("QP infeasible")]
    Infeasible,
    /// The iteration cap was reached.
    #[error("iteration limit ({0}) reached")]
    IterationLimit(usize),
    /// A pivot lost its sign, or the result was not finite.
    #[error("numerical trouble: {0}")]
    Numerical(&'static str),
    /// A vector or matrix had the wrong size.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// NaN in the data (or an infinite linear term).
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// The Hessian is not symmetric positive definite.
    #[error("the Hessian is not positive definite")]
    NotPositiveDefinite,
}

/// Which QP solver an MPC uses: a configuration switch shared by the controllers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpSolver {
    /// [`DenseQp`] on the condensed problem, warm-started, with clarabel as the fallback.
    #[default]
    ActiveSet,
    /// clarabel only (the reference).
    Clarabel,
}
