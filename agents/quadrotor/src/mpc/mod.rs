//! Linear MPC on total thrust and the three body torques (paper eqs. 8–11 without the tube:
//! the classic linear MPC of §4.2), solved with clarabel.
//!
//! Model: the rigid body linearised about hover at yaw ψ0 (ALGORITHM-NOTES "Quadrotor MPC"):
//! `ṗ = v`, `v̇x = g(θ cosψ0 + φ sinψ0)`, `v̇y = g(θ sinψ0 − φ cosψ0)`, `v̇z = δT/m`,
//! `(φ̇, θ̇, ψ̇) = (p, q, r)`, `(ṗ, q̇, ṙ) = τ/J`, discretised with a zero-order hold (eq. 8:
//! `x[k+1] = A x[k] + B u[k] + c`, with `c` a constant acceleration disturbance estimated on
//! line, which makes the tracking offset-free under a steady wind).
//!
//! Cost (eq. 10): `Σ_{i=1}^{N−1} (x_i − r_i)ᵀQ(x_i − r_i) + Σ_{i=0}^{N−1} (u_i − ū_i)ᵀR(u_i − ū_i)
//! + (x_N − r_N)ᵀP(x_N − r_N)`, with the terminal weight `P` the solution of the discrete
//! algebraic Riccati equation (computed by the structure-preserving doubling algorithm), so the
//! tail cost is the infinite-horizon LQR cost (eq. 9). Constraints (eq. 11): input boxes on
//! `[T, τφ, τθ, τψ]` and state boxes on the velocities, roll, pitch and the body rates.
//!
//! Formulations ([`Formulation`]): *sparse* (the default: states kept as variables, the
//! dynamics as equality rows, a block-banded KKT system) or *condensed* (the states eliminated,
//! `X = Φx0 + ΓU + Λc`, so the QP has only `4N` variables). Either is built once with its exact
//! structural zeros dropped and handed to one clarabel solver with presolve and zero dropping
//! disabled; each step only `q` and `b` change, through `update_q`/`update_b`.
//!
//! Solver ([`MpcConfig::solver`]): by default the condensed QP (the 4N inputs as variables,
//! the input boxes as simple bounds and the state boxes as general rows `Γ_j U`, whose bounds
//! move with the free response `Φx0 + Λc`) is solved by the dual active-set method of
//! [`vigna_qp::DenseQp`]: the Hessian `2(ΓᵀQ̄Γ + R̄)` is constant, so its Cholesky factor and
//! `M = C L⁻ᵀ` are computed once, and each step forms only the linear term and the row bounds
//! and starts from the previous step's active set. When it stops on its iteration cap
//! ([`MpcConfig::qp_max_iter`]) or on numerical trouble, the step is solved by clarabel (the
//! formulation below) and counted ([`Mpc::fallbacks`], [`MpcSolution::fallback`]); dual
//! unboundedness is reported as infeasible, like clarabel's verdict. With
//! `solver = "clarabel"` clarabel alone solves every step (the reference).
//!
//! Screening (sparse formulation with state boxes): a second solver holds the same problem
//! without the state boxes, a relaxation with the same cost. It is solved first, and when its
//! predicted states are inside every box its optimum is the full problem's too; otherwise (and
//! while a box was binding at the previous step) the full problem is solved. Most steps thus
//! solve a smaller system in fewer iterations ([`MpcSolution::screened`]).
//!
//! Files: [`model`] (linearisation, ZOH, DARE), `condensed` (the prediction matrices and the
//! active-set path), `clarabel` (the clarabel problem in either formulation, screening).

use nalgebra::{DMatrix, SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use ::clarabel::solver::DefaultSolver;
use vigna_qp::{KktResiduals, QpSolver, kkt_residuals};

use crate::error::{MpcFailure, QuadError};
use crate::model::{QuadAirframe, State12, idx};

mod clarabel;
mod condensed;
pub mod model;

pub use model::{HoverLinearModel, Mat4x12, Mat12, Mat12x4, dare, discretise, hover_linearisation};

use clarabel::ClarabelProblem;
use condensed::{CondensedQp, Prediction, RowSparse};

/// MPC tuning and constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Prediction horizon N (steps).
    pub horizon: usize,
    /// Controller sample time, s.
    pub dt_s: f64,
    /// State weights (diagonal of Q), order `[x y z vx vy vz φ θ ψ p q r]`.
    pub q_diag: [f64; 12],
    /// Input weights (diagonal of R), order `[T τφ τθ τψ]`.
    pub r_diag: [f64; 4],
    /// State boxes `(state index, lower, upper)`.
    pub state_box: Vec<(usize, f64, f64)>,
    /// clarabel gap and feasibility tolerance.
    pub tolerance: f64,
    /// clarabel iteration limit.
    pub max_iter: u32,
    /// QP formulation handed to clarabel.
    pub formulation: Formulation,
    /// clarabel's Ruiz equilibration. Off by default: the problem is already well scaled in
    /// SI units, and without it clarabel needs fewer iterations here (measured: 4.0 vs 6.2).
    pub equilibrate: bool,
    /// clarabel's iterative refinement of the KKT solves. Off by default: it doubled the step
    /// time on this problem without changing the iteration count.
    pub iterative_refinement: bool,
    /// The QP solver: the warm-started dual active-set method on the condensed problem
    /// (default, clarabel as its fallback) or clarabel alone.
    pub solver: QpSolver,
    /// Iteration cap of the active-set solver (additions plus removals of rows); past it the
    /// step falls back to clarabel.
    pub qp_max_iter: usize,
}

/// How the MPC's QP is written for clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// States kept as variables, dynamics as equality rows (block-banded KKT).
    Sparse,
    /// States eliminated: `4N` variables, dense-in-block constraint rows.
    Condensed,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 20,
            dt_s: 0.02,
            q_diag: [
                60.0, 60.0, 80.0, 6.0, 6.0, 8.0, 2.0, 2.0, 4.0, 0.05, 0.05, 0.1,
            ],
            r_diag: [0.02, 6.0, 6.0, 20.0],
            state_box: vec![
                (idx::VX, -8.0, 8.0),
                (idx::VY, -8.0, 8.0),
                (idx::VZ, -4.0, 4.0),
                (idx::PHI, -0.6, 0.6),
                (idx::THETA, -0.6, 0.6),
                (idx::P, -4.0, 4.0),
                (idx::Q, -4.0, 4.0),
                (idx::R, -2.0, 2.0),
            ],
            tolerance: 1e-5,
            max_iter: 50,
            formulation: Formulation::Sparse,
            equilibrate: false,
            iterative_refinement: false,
            solver: QpSolver::ActiveSet,
            qp_max_iter: 100,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MpcSolution {
    /// First input of the optimal sequence, deviation from hover `[δT, τφ, τθ, τψ]`.
    pub u0: [f64; 4],
    /// clarabel iterations.
    pub iterations: u32,
    /// True when clarabel reported reduced accuracy.
    pub almost: bool,
    /// True when the problem without the state boxes gave it, its prediction being inside them
    /// (so it is the full problem's optimum too).
    pub screened: bool,
    /// The solver that produced this solution.
    pub solver: QpSolver,
    /// True when the active-set solver gave up (iteration cap, numerical trouble) and clarabel
    /// solved the step instead.
    pub fallback: bool,
    /// Rows active at the solution (active-set solver; 0 from clarabel, see
    /// [`Mpc::active_rows`]).
    pub active_constraints: usize,
    /// The QP's objective at the solution, without the constant terms: `½UᵀHU + fᵀU` of the
    /// condensed QP (active-set solver, or clarabel on the condensed formulation); clarabel on
    /// the sparse formulation reports its own QP's value, which differs by a constant.
    pub objective: f64,
}

/// Which solver produced the last solution (for [`Mpc::active_rows`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LastAnswer {
    None,
    ActiveSet,
    Clarabel,
    Relaxed,
}

/// The linear MPC: the condensed QP on the active-set solver, and one persistent clarabel
/// solver (the reference and fallback).
pub struct Mpc {
    cfg: MpcConfig,
    /// The discrete model it predicts with.
    pub model: HoverLinearModel,
    /// Terminal weight (DARE solution).
    pub p_term: Mat12,
    /// LQR gain of the same weights (used by the fallback controller).
    pub lqr_k: Mat4x12,
    n: usize,
    phi: DMatrix<f64>,
    lam: DMatrix<f64>,
    hq: RowSparse,
    r_diag: [f64; 4],
    /// rows of the state boxes: (stacked index i*12+j, lo, hi)
    xrows: Vec<(usize, f64, f64)>,
    u_lo: Vector4<f64>,
    u_hi: Vector4<f64>,
    solver: DefaultSolver<f64>,
    q_buf: Vec<f64>,
    b_buf: Vec<f64>,
    e_buf: Vec<f64>,
    n_vars: usize,
    n_rows: usize,
    q_w: Mat12,
    /// The same problem without the state boxes (sparse formulation, when there are boxes):
    /// solved first, and its solution kept when its predicted states are inside the boxes.
    relaxed: Option<Box<Mpc>>,
    /// A state box was binding (or nearly) in the last full solution.
    boxes_binding: bool,
    /// The active-set path (None with `solver = "clarabel"`).
    cond: Option<Box<CondensedQp>>,
    /// Γ restricted to the state-box rows (for [`Mpc::active_rows`]).
    box_rows: DMatrix<f64>,
    /// Free response `Φx0 + Λc` of the last step.
    free: Vec<f64>,
    /// Steps the active-set solver handed to clarabel.
    fallbacks: u64,
    last: LastAnswer,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("horizon", &self.n)
            .field("n_vars", &self.n_vars)
            .field("n_rows", &self.n_rows)
            .finish()
    }
}

impl Mpc {
    /// Build the MPC for an airframe (linearised about hover at yaw `psi0`), computing the
    /// condensed matrices and setting up the clarabel solver once.
    pub fn new(af: &QuadAirframe, cfg: &MpcConfig, psi0: f64) -> Result<Self, QuadError> {
        validate(cfg)?;
        let n = cfg.horizon;
        let (ac, bc) = hover_linearisation(af, psi0);
        let model = discretise(&ac, &bc, cfg.dt_s);
        let q = Mat12::from_diagonal(&SMatrix::<f64, 12, 1>::from_row_slice(&cfg.q_diag));
        let r = SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::from_row_slice(&cfg.r_diag));
        let (p_term, lqr_k) = dare(&model.a, &model.b, &q, &r)?;
        let pred = Prediction::new(&model, &q, &p_term, &cfg.r_diag, n);
        let (u_lo, u_hi) = input_deviation_box(af);
        let nx = 12;
        let mut xrows = Vec::new();
        for i in 0..n {
            for &(j, lo, hi) in &cfg.state_box {
                xrows.push((i * nx + j, lo, hi));
            }
        }
        let relaxed = if cfg.formulation == Formulation::Sparse && !cfg.state_box.is_empty() {
            let without_boxes = MpcConfig {
                state_box: Vec::new(),
                solver: QpSolver::Clarabel,
                ..cfg.clone()
            };
            Some(Box::new(Mpc::new(af, &without_boxes, psi0)?))
        } else {
            None
        };
        let ClarabelProblem {
            n_vars,
            n_rows,
            b,
            solver,
        } = ClarabelProblem::new(cfg, &model, &q, &p_term, &pred, &xrows, &u_lo, &u_hi)?;
        let box_rows = pred.box_rows(&xrows);
        let cond = CondensedQp::for_config(cfg, &pred.hess, &box_rows, &u_lo, &u_hi)?;
        let Prediction { phi, lam, hq, .. } = pred;
        Ok(Self {
            cfg: cfg.clone(),
            model,
            p_term,
            lqr_k,
            n,
            phi,
            lam,
            hq,
            r_diag: cfg.r_diag,
            xrows,
            u_lo,
            u_hi,
            solver,
            q_buf: vec![0.0; n_vars],
            b_buf: b,
            e_buf: vec![0.0; nx * n],
            n_vars,
            n_rows,
            q_w: q,
            relaxed,
            boxes_binding: false,
            cond,
            box_rows,
            free: vec![0.0; nx * n],
            fallbacks: 0,
            last: LastAnswer::None,
        })
    }

    /// Steps the active-set solver handed to clarabel so far (iteration cap or numerical
    /// trouble).
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Size of the condensed QP the active-set solver works on: `(variables, general rows)`.
    pub fn condensed_size(&self) -> (usize, usize) {
        (self.box_rows.ncols(), self.box_rows.nrows())
    }

    /// The KKT certificate of the last active-set solution (None when the last step was not
    /// solved by the active-set solver).
    pub fn certificate(&self) -> Option<KktResiduals> {
        let c = self.cond.as_ref()?;
        if self.last != LastAnswer::ActiveSet {
            return None;
        }
        Some(kkt_residuals(
            &c.hess,
            &c.f,
            &c.rows,
            &c.lower,
            &c.upper,
            c.qp.x(),
            c.qp.multipliers(),
        ))
    }

    /// The last solution's optimal input sequence `[u_0 … u_{N−1}]` (4N values, deviations
    /// from hover), from whichever solver produced it.
    pub fn input_sequence(&self, out: &mut Vec<f64>) {
        out.clear();
        let (n, nu, nx) = (self.n, 4, 12);
        match self.last {
            LastAnswer::None => {}
            LastAnswer::ActiveSet => {
                if let Some(c) = &self.cond {
                    out.extend_from_slice(c.qp.x());
                }
            }
            LastAnswer::Relaxed | LastAnswer::Clarabel => {
                let src = match (self.last, &self.relaxed) {
                    (LastAnswer::Relaxed, Some(r)) => &r.solver.solution.x,
                    _ => &self.solver.solution.x,
                };
                let blk = match self.cfg.formulation {
                    Formulation::Sparse => nu + nx,
                    Formulation::Condensed => nu,
                };
                for i in 0..n {
                    for k in 0..nu {
                        out.push(src.get(i * blk + k).copied().unwrap_or(f64::NAN));
                    }
                }
            }
        }
    }

    /// Constraint rows (input bounds and state-box rows over the horizon) that the last
    /// solution holds within `rel_tol` of their width from a bound. Works for either solver
    /// (clarabel's interior-point solutions sit a little inside the bounds, hence the
    /// tolerance). Allocates; not for the control loop.
    pub fn active_rows(&self, rel_tol: f64) -> usize {
        let mut u = Vec::new();
        self.input_sequence(&mut u);
        if u.len() != self.box_rows.ncols() {
            return 0;
        }
        let near = |v: f64, lo: f64, hi: f64| {
            let tol = rel_tol * (hi - lo);
            v >= hi - tol || v <= lo + tol
        };
        let inputs = u
            .iter()
            .enumerate()
            .filter(|&(v, &x)| near(x, self.u_lo[v % 4], self.u_hi[v % 4]))
            .count();
        let states = self
            .xrows
            .iter()
            .enumerate()
            .filter(|&(k, &(row, lo, hi))| {
                let gu: f64 = (0..u.len()).map(|v| self.box_rows[(k, v)] * u[v]).sum();
                near(self.free[row] + gu, lo, hi)
            })
            .count();
        inputs + states
    }

    /// The configuration.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }
    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.n
    }
    /// QP size `(variables, constraint rows)`.
    pub fn qp_size(&self) -> (usize, usize) {
        (self.n_vars, self.n_rows)
    }
    /// Input deviation box `(lo, hi)`.
    pub fn input_box(&self) -> (Vector4<f64>, Vector4<f64>) {
        (self.u_lo, self.u_hi)
    }

    /// Solve one step. `x0`: measured state; `refs[i]`: reference state at step `i+1`
    /// (`i = 0..N`); `u_ff[i]`: input reference (deviation from hover) at step `i`;
    /// `dist`: estimated acceleration disturbance (m/s²). Never panics; a QP that neither
    /// solver can solve is an [`MpcFailure`].
    pub fn solve(
        &mut self,
        x0: &State12,
        refs: &[State12],
        u_ff: &[Vector4<f64>],
        dist: &Vector3<f64>,
    ) -> Result<MpcSolution, MpcFailure> {
        self.check_inputs(x0, refs, u_ff, dist)?;
        if self.cond.is_none() {
            return self.solve_clarabel(x0, refs, u_ff, dist);
        }
        self.solve_active_set(x0, refs, u_ff, dist)
    }

    fn check_inputs(
        &self,
        x0: &State12,
        refs: &[State12],
        u_ff: &[Vector4<f64>],
        dist: &Vector3<f64>,
    ) -> Result<(), MpcFailure> {
        let n = self.n;
        if refs.len() < n || u_ff.len() < n {
            return Err(MpcFailure::NonFiniteInput);
        }
        if !x0.iter().all(|v| v.is_finite())
            || !dist.iter().all(|v| v.is_finite())
            || refs[..n].iter().any(|r| !r.iter().all(|v| v.is_finite()))
            || u_ff[..n].iter().any(|u| !u.iter().all(|v| v.is_finite()))
        {
            return Err(MpcFailure::NonFiniteInput);
        }
        Ok(())
    }

    /// `free = Φ x0 + Λ c` without allocating.
    fn free_response(&mut self, x0: &State12, c: &SMatrix<f64, 12, 1>) {
        for (r, out) in self.free.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..12 {
                s += self.phi[(r, k)] * x0[k] + self.lam[(r, k)] * c[k];
            }
            *out = s;
        }
    }

    /// The saturated LQR fallback law `u = ū − K·sat(x − r)`, clipped to the input box
    /// (deviation from hover). The error is saturated (position ±1 m, velocity ±2 m/s, angles
    /// ±0.3 rad, rates ±1 rad/s) so that a large error cannot demand a large tilt.
    pub fn lqr_fallback(&self, x0: &State12, r: &State12, u_ff: &Vector4<f64>) -> Vector4<f64> {
        let mut e = x0 - r;
        for (i, v) in e.iter_mut().enumerate() {
            let lim = [1.0, 2.0, 0.3, 1.0][i / 3];
            *v = if v.is_finite() {
                v.clamp(-lim, lim)
            } else {
                0.0
            };
        }
        let u = u_ff - self.lqr_k * e;
        Vector4::from_fn(|k, _| {
            let v = if u[k].is_finite() { u[k] } else { 0.0 };
            v.clamp(self.u_lo[k], self.u_hi[k])
        })
    }
}

/// Checks the configuration's ranges (the horizon, sample time, weights, boxes and tolerance).
fn validate(cfg: &MpcConfig) -> Result<(), QuadError> {
    let n = cfg.horizon;
    if !(1..=200).contains(&n) {
        return Err(QuadError::InvalidParameter {
            name: "mpc.horizon",
            value: n as f64,
            why: "must be in 1..=200",
        });
    }
    if !(cfg.dt_s.is_finite() && cfg.dt_s > 0.0 && cfg.dt_s <= 0.5) {
        return Err(QuadError::InvalidParameter {
            name: "mpc.dt_s",
            value: cfg.dt_s,
            why: "must be in (0, 0.5]",
        });
    }
    if cfg.q_diag.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(QuadError::InvalidParameter {
            name: "mpc.q_diag",
            value: f64::NAN,
            why: "weights must be finite and >= 0",
        });
    }
    if cfg.r_diag.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(QuadError::InvalidParameter {
            name: "mpc.r_diag",
            value: f64::NAN,
            why: "weights must be finite and > 0",
        });
    }
    for &(j, lo, hi) in &cfg.state_box {
        if j >= 12 || !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(QuadError::InvalidParameter {
                name: "mpc.state_box",
                value: j as f64,
                why: "need a state index < 12 and finite lo < hi",
            });
        }
    }
    if !(cfg.tolerance.is_finite() && cfg.tolerance > 0.0 && cfg.tolerance < 1e-2) {
        return Err(QuadError::InvalidParameter {
            name: "mpc.tolerance",
            value: cfg.tolerance,
            why: "must be in (0, 1e-2)",
        });
    }
    Ok(())
}

/// The input box as deviations from hover: thrust between its limits, torques symmetric.
fn input_deviation_box(af: &QuadAirframe) -> (Vector4<f64>, Vector4<f64>) {
    let hover = af.hover_thrust_n();
    let l = af.limits;
    let u_lo = Vector4::new(
        l.thrust_min_n - hover,
        -l.torque_max_nm[0],
        -l.torque_max_nm[1],
        -l.torque_max_nm[2],
    );
    let u_hi = Vector4::new(
        l.thrust_max_n - hover,
        l.torque_max_nm[0],
        l.torque_max_nm[1],
        l.torque_max_nm[2],
    );
    (u_lo, u_hi)
}

#[cfg(test)]
mod tests;
