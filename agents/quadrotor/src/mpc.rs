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

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::{DMatrix, DVector, SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use vigna_qp::{ActiveSet, DenseQp, KktResiduals, QpError, QpSettings, QpSolver, kkt_residuals};

use crate::error::{MpcFailure, QuadError};
use crate::model::{Airframe, G, State12, idx};

/// 12 × 12 matrix.
pub type Mat12 = SMatrix<f64, 12, 12>;
/// 12 × 4 matrix.
pub type Mat12x4 = SMatrix<f64, 12, 4>;
/// 4 × 12 matrix.
pub type Mat4x12 = SMatrix<f64, 4, 12>;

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

/// The discrete linear model `x[k+1] = A x[k] + B u[k] + E d` (u: deviation from hover,
/// d: acceleration disturbance on the three velocity states).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// State matrix.
    pub a: Mat12,
    /// Input matrix.
    pub b: Mat12x4,
    /// Disturbance matrix (acceleration in m/s² on vx, vy, vz).
    pub e: SMatrix<f64, 12, 3>,
    /// Sample time, s.
    pub dt_s: f64,
}

/// Continuous-time hover linearisation at yaw `psi0`: returns `(A_c, B_c)`.
pub fn hover_linearisation(af: &Airframe, psi0: f64) -> (Mat12, Mat12x4) {
    let mut a = Mat12::zeros();
    let mut b = Mat12x4::zeros();
    let (s, c) = psi0.sin_cos();
    for i in 0..3 {
        a[(i, 3 + i)] = 1.0;
        a[(6 + i, 9 + i)] = 1.0;
    }
    a[(idx::VX, idx::THETA)] = G * c;
    a[(idx::VX, idx::PHI)] = G * s;
    a[(idx::VY, idx::THETA)] = G * s;
    a[(idx::VY, idx::PHI)] = -G * c;
    // exact zeros stay exact zeros (keeps the block structure at ψ0 = 0)
    a.iter_mut().for_each(|v| {
        if v.abs() < 1e-15 {
            *v = 0.0
        }
    });
    b[(idx::VZ, 0)] = 1.0 / af.mass_kg;
    for i in 0..3 {
        b[(9 + i, 1 + i)] = 1.0 / af.inertia[i];
    }
    (a, b)
}

/// Zero-order-hold discretisation via the exponential of the augmented matrix
/// `[[A, B, E], [0, 0, 0]]·dt` (Taylor series; exact for the nilpotent hover model).
pub fn discretise(a_c: &Mat12, b_c: &Mat12x4, dt: f64) -> LinearModel {
    let n = 12 + 4 + 3;
    let mut m = DMatrix::<f64>::zeros(n, n);
    m.view_mut((0, 0), (12, 12)).copy_from(&(a_c * dt));
    m.view_mut((0, 12), (12, 4)).copy_from(&(b_c * dt));
    for i in 0..3 {
        m[(3 + i, 16 + i)] = dt;
    }
    let mut term = DMatrix::<f64>::identity(n, n);
    let mut sum = DMatrix::<f64>::identity(n, n);
    for k in 1..30 {
        term = &term * &m / k as f64;
        if term.amax() == 0.0 {
            break;
        }
        sum += &term;
    }
    let mut a = Mat12::zeros();
    let mut b = Mat12x4::zeros();
    let mut e = SMatrix::<f64, 12, 3>::zeros();
    a.copy_from(&sum.view((0, 0), (12, 12)));
    b.copy_from(&sum.view((0, 12), (12, 4)));
    e.copy_from(&sum.view((0, 16), (12, 3)));
    LinearModel { a, b, e, dt_s: dt }
}

/// Discrete algebraic Riccati equation `P = Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA` by the
/// structure-preserving doubling algorithm; returns `(P, K)` with the LQR gain
/// `K = (R + BᵀPB)⁻¹BᵀPA` (control `u = −K x`).
pub fn dare(
    a: &Mat12,
    b: &Mat12x4,
    q: &Mat12,
    r: &SMatrix<f64, 4, 4>,
) -> Result<(Mat12, Mat4x12), QuadError> {
    let fail = || QuadError::MpcSetup("Riccati equation did not converge".into());
    let r_inv = r.try_inverse().ok_or_else(fail)?;
    let mut ak = *a;
    let mut gk = b * r_inv * b.transpose();
    let mut hk = *q;
    let id = Mat12::identity();
    for _ in 0..100 {
        let w = (id + gk * hk).try_inverse().ok_or_else(fail)?;
        let a1 = ak * w * ak;
        let g1 = gk + ak * w * gk * ak.transpose();
        let h1 = hk + ak.transpose() * hk * w * ak;
        let diff = (h1 - hk).amax() / h1.amax().max(1e-300);
        ak = a1;
        gk = g1;
        hk = 0.5 * (h1 + h1.transpose());
        if diff < 1e-13 {
            let s = r + b.transpose() * hk * b;
            let k = s.try_inverse().ok_or_else(fail)? * b.transpose() * hk * a;
            if !hk.iter().all(|v| v.is_finite()) {
                return Err(fail());
            }
            return Ok((hk, k));
        }
    }
    Err(fail())
}

/// One solved MPC step.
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

/// Row-sparse dense matrix (list of `(col, value)` per row), for `2ΓᵀQ̄`.
#[derive(Debug, Clone)]
struct RowSparse {
    rows: Vec<Vec<(usize, f64)>>,
}

impl RowSparse {
    fn from_dense(m: &DMatrix<f64>) -> Self {
        let rows = (0..m.nrows())
            .map(|i| {
                (0..m.ncols())
                    .filter_map(|j| {
                        let v = m[(i, j)];
                        (v != 0.0).then_some((j, v))
                    })
                    .collect()
            })
            .collect();
        Self { rows }
    }
    fn mul_into(&self, x: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(&self.rows) {
            *o = row.iter().map(|&(j, v)| v * x[j]).sum();
        }
    }
}

fn csc_from_dense(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let (nr, nc) = m.shape();
    let mut colptr = Vec::with_capacity(nc + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..nc {
        let last = if upper_only { (j + 1).min(nr) } else { nr };
        for i in 0..last {
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(nr, nc, colptr, rowval, nzval)
}

/// The condensed QP of the active-set path: the solver, the data it was set up with (for the
/// KKT certificate) and the per-step vectors.
#[derive(Debug, Clone)]
struct CondensedQp {
    qp: DenseQp,
    hess: DMatrix<f64>,
    rows: DMatrix<f64>,
    f: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    warm: ActiveSet,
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
    pub model: LinearModel,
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
    pub fn new(af: &Airframe, cfg: &MpcConfig, psi0: f64) -> Result<Self, QuadError> {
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
        let (ac, bc) = hover_linearisation(af, psi0);
        let model = discretise(&ac, &bc, cfg.dt_s);
        let q = Mat12::from_diagonal(&SMatrix::<f64, 12, 1>::from_row_slice(&cfg.q_diag));
        let r = SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::from_row_slice(&cfg.r_diag));
        let (p_term, lqr_k) = dare(&model.a, &model.b, &q, &r)?;

        let (nx, nu) = (12, 4);
        // powers of A
        let mut apow = vec![Mat12::identity()];
        for k in 1..=n {
            apow.push(model.a * apow[k - 1]);
        }
        let mut phi = DMatrix::<f64>::zeros(nx * n, nx);
        let mut lam = DMatrix::<f64>::zeros(nx * n, nx);
        let mut gamma = DMatrix::<f64>::zeros(nx * n, nu * n);
        let mut acc = Mat12::zeros();
        for i in 1..=n {
            phi.view_mut(((i - 1) * nx, 0), (nx, nx))
                .copy_from(&apow[i]);
            acc += apow[i - 1];
            lam.view_mut(((i - 1) * nx, 0), (nx, nx)).copy_from(&acc);
            for j in 0..i {
                let blk = apow[i - 1 - j] * model.b;
                gamma
                    .view_mut(((i - 1) * nx, j * nu), (nx, nu))
                    .copy_from(&blk);
            }
        }
        // Q̄ diagonal-block weights
        let mut qbar = DMatrix::<f64>::zeros(nx * n, nx * n);
        for i in 0..n {
            let w = if i + 1 == n { p_term } else { q };
            qbar.view_mut((i * nx, i * nx), (nx, nx)).copy_from(&w);
        }
        let gtq = gamma.transpose() * &qbar; // Γ'Q̄
        let mut hess = &gtq * &gamma;
        for i in 0..n {
            for k in 0..nu {
                hess[(i * nu + k, i * nu + k)] += cfg.r_diag[k];
            }
        }
        hess *= 2.0;
        // symmetrise exactly and drop round-off-free zeros only
        let hess = 0.5 * (&hess + hess.transpose());
        let hq = RowSparse::from_dense(&(gtq * 2.0));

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
        let (n_vars, n_rows, p_csc, a_csc, b, cones) = match cfg.formulation {
            Formulation::Condensed => {
                let n_vars = nu * n;
                let n_rows = 2 * n_vars + 2 * xrows.len();
                let mut amat = DMatrix::<f64>::zeros(n_rows, n_vars);
                let mut b = vec![0.0; n_rows];
                for v in 0..n_vars {
                    amat[(2 * v, v)] = 1.0;
                    amat[(2 * v + 1, v)] = -1.0;
                    b[2 * v] = u_hi[v % nu];
                    b[2 * v + 1] = -u_lo[v % nu];
                }
                for (k, &(row, lo, hi)) in xrows.iter().enumerate() {
                    let r0 = 2 * n_vars + 2 * k;
                    for v in 0..n_vars {
                        let g = gamma[(row, v)];
                        if g != 0.0 {
                            amat[(r0, v)] = g;
                            amat[(r0 + 1, v)] = -g;
                        }
                    }
                    b[r0] = hi;
                    b[r0 + 1] = -lo;
                }
                let cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(n_rows)];
                (
                    n_vars,
                    n_rows,
                    csc_from_dense(&hess, true),
                    csc_from_dense(&amat, false),
                    b,
                    cones,
                )
            }
            Formulation::Sparse => {
                // z = [u_0, x_1, u_1, x_2, …, u_{N-1}, x_N]
                let blk = nu + nx;
                let n_vars = blk * n;
                let n_eq = nx * n;
                let n_ineq = 2 * nu * n + 2 * xrows.len();
                let n_rows = n_eq + n_ineq;
                let mut pm = DMatrix::<f64>::zeros(n_vars, n_vars);
                let mut am = DMatrix::<f64>::zeros(n_rows, n_vars);
                let mut b = vec![0.0; n_rows];
                for i in 0..n {
                    let (ou, ox) = (i * blk, i * blk + nu);
                    for k in 0..nu {
                        pm[(ou + k, ou + k)] = 2.0 * cfg.r_diag[k];
                    }
                    let w = if i + 1 == n { p_term } else { q };
                    pm.view_mut((ox, ox), (nx, nx)).copy_from(&(w * 2.0));
                    // dynamics rows: x_{i+1} − A x_i − B u_i = c (+ A x0 for i = 0)
                    let r0 = i * nx;
                    for a in 0..nx {
                        am[(r0 + a, ox + a)] = 1.0;
                        for k in 0..nu {
                            am[(r0 + a, ou + k)] = -model.b[(a, k)];
                        }
                        if i > 0 {
                            let oxp = (i - 1) * blk + nu;
                            for c in 0..nx {
                                am[(r0 + a, oxp + c)] = -model.a[(a, c)];
                            }
                        }
                    }
                    // input box rows
                    for k in 0..nu {
                        let r = n_eq + 2 * (i * nu + k);
                        am[(r, ou + k)] = 1.0;
                        am[(r + 1, ou + k)] = -1.0;
                        b[r] = u_hi[k];
                        b[r + 1] = -u_lo[k];
                    }
                }
                let base = n_eq + 2 * nu * n;
                for (k, &(row, lo, hi)) in xrows.iter().enumerate() {
                    let (i, j) = (row / nx, row % nx);
                    let col = i * blk + nu + j;
                    am[(base + 2 * k, col)] = 1.0;
                    am[(base + 2 * k + 1, col)] = -1.0;
                    b[base + 2 * k] = hi;
                    b[base + 2 * k + 1] = -lo;
                }
                let cones: Vec<SupportedConeT<f64>> =
                    vec![ZeroConeT(n_eq), NonnegativeConeT(n_ineq)];
                (
                    n_vars,
                    n_rows,
                    csc_from_dense(&pm, true),
                    csc_from_dense(&am, false),
                    b,
                    cones,
                )
            }
        };
        let q0 = vec![0.0; n_vars];
        let settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            tol_gap_abs: cfg.tolerance,
            tol_gap_rel: cfg.tolerance,
            tol_feas: cfg.tolerance,
            tol_ktratio: cfg.tolerance.max(1e-6),
            max_iter: cfg.max_iter,
            iterative_refinement_enable: cfg.iterative_refinement,
            equilibrate_enable: cfg.equilibrate,
            ..DefaultSettings::default()
        };
        let solver = DefaultSolver::new(&p_csc, &q0, &a_csc, &b, &cones, settings)
            .map_err(|e| QuadError::MpcSetup(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(QuadError::MpcSetup("clarabel refuses data updates".into()));
        }
        // the condensed QP for the active-set solver: inputs as variables, the input box as
        // simple bounds, the state boxes as the rows Γ_j of the prediction
        let nu_vars = nu * n;
        let mut box_rows = DMatrix::<f64>::zeros(xrows.len(), nu_vars);
        for (k, &(row, _, _)) in xrows.iter().enumerate() {
            for v in 0..nu_vars {
                box_rows[(k, v)] = gamma[(row, v)];
            }
        }
        let cond = match cfg.solver {
            QpSolver::Clarabel => None,
            QpSolver::ActiveSet => {
                if cfg.qp_max_iter == 0 {
                    return Err(QuadError::InvalidParameter {
                        name: "mpc.qp_max_iter",
                        value: 0.0,
                        why: "must be > 0",
                    });
                }
                let settings = QpSettings {
                    max_iter: cfg.qp_max_iter,
                    ..QpSettings::default()
                };
                let qp = DenseQp::new(&hess, &box_rows, settings)
                    .map_err(|e| QuadError::MpcSetup(format!("active-set QP: {e}")))?;
                let nr = nu_vars + xrows.len();
                let mut lower = vec![f64::NEG_INFINITY; nr];
                let mut upper = vec![f64::INFINITY; nr];
                for v in 0..nu_vars {
                    lower[v] = u_lo[v % nu];
                    upper[v] = u_hi[v % nu];
                }
                Some(Box::new(CondensedQp {
                    qp,
                    hess: hess.clone(),
                    rows: box_rows.clone(),
                    f: vec![0.0; nu_vars],
                    lower,
                    upper,
                    warm: ActiveSet::with_capacity(nu_vars + 1),
                }))
            }
        };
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
    #[allow(clippy::needless_range_loop)] // index-heavy stacking of the QP vectors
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
        let c = self.model.e * dist;
        self.free_response(x0, &c);
        let (n, nx, nu) = (self.n, 12, 4);
        let Some(cq) = self.cond.as_mut() else {
            return Err(MpcFailure::NotSolved("no active-set QP".into()));
        };
        // linear term 2ΓᵀQ̄(Φx0 + Λc − r̄) − 2R̄ū, and the state rows' bounds
        for i in 0..n {
            for j in 0..nx {
                self.e_buf[i * nx + j] = self.free[i * nx + j] - refs[i][j];
            }
        }
        self.hq.mul_into(&self.e_buf, &mut cq.f);
        for i in 0..n {
            for k in 0..nu {
                cq.f[i * nu + k] -= 2.0 * self.r_diag[k] * u_ff[i][k];
            }
        }
        let base = nu * n;
        for (k, &(row, lo, hi)) in self.xrows.iter().enumerate() {
            cq.lower[base + k] = lo - self.free[row];
            cq.upper[base + k] = hi - self.free[row];
        }
        match cq.qp.solve(&cq.f, &cq.lower, &cq.upper, &cq.warm) {
            Ok(info) => {
                cq.warm.copy_from(cq.qp.active_set());
                let x = cq.qp.x();
                self.last = LastAnswer::ActiveSet;
                Ok(MpcSolution {
                    u0: [x[0], x[1], x[2], x[3]],
                    iterations: u32::try_from(info.iterations).unwrap_or(u32::MAX),
                    almost: false,
                    screened: false,
                    solver: QpSolver::ActiveSet,
                    fallback: false,
                    active_constraints: info.active,
                    objective: info.objective,
                })
            }
            Err(QpError::Infeasible) => {
                cq.warm.clear();
                self.last = LastAnswer::None;
                Err(MpcFailure::Infeasible(
                    "dual unbounded (active-set solver)".into(),
                ))
            }
            Err(_) => {
                // iteration cap or numerical trouble: this step goes to clarabel, counted
                cq.warm.clear();
                self.fallbacks += 1;
                let sol = self.solve_clarabel(x0, refs, u_ff, dist)?;
                Ok(MpcSolution {
                    fallback: true,
                    ..sol
                })
            }
        }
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

    /// The clarabel path (the reference, and the active-set solver's fallback).
    fn solve_clarabel(
        &mut self,
        x0: &State12,
        refs: &[State12],
        u_ff: &[Vector4<f64>],
        dist: &Vector3<f64>,
    ) -> Result<MpcSolution, MpcFailure> {
        let c = self.model.e * dist;
        self.free_response(x0, &c);
        // Screening: the problem without the state boxes is a relaxation with the same cost; when
        // its optimum keeps every predicted state inside the boxes it is the full problem's
        // optimum as well, found on a smaller KKT system (400 rows instead of 720 here) and
        // with fewer interior-point iterations. Otherwise the full problem is solved.
        // While a box was binding at the last step, go straight to the full problem rather than
        // solve twice.
        if !self.boxes_binding
            && let Some(relaxed) = self.relaxed.as_mut()
            && let Ok(sol) = relaxed.solve(x0, refs, u_ff, dist)
            && relaxed.prediction_within(&self.xrows)
        {
            self.last = LastAnswer::Relaxed;
            return Ok(MpcSolution {
                screened: true,
                ..sol
            });
        }
        let out = self.solve_with_every_row(x0, refs, u_ff, dist);
        self.last = if out.is_ok() {
            LastAnswer::Clarabel
        } else {
            LastAnswer::None
        };
        self.boxes_binding = self.relaxed.is_some()
            && out.is_ok()
            && !self.prediction_within_margin(&self.xrows, 1e-3);
        out
    }

    /// [`Self::prediction_within`] with every box shrunk by `margin` of its width.
    fn prediction_within_margin(&self, rows: &[(usize, f64, f64)], margin: f64) -> bool {
        let shrunk: Vec<(usize, f64, f64)> = rows
            .iter()
            .map(|&(r, lo, hi)| (r, lo + margin * (hi - lo), hi - margin * (hi - lo)))
            .collect();
        self.prediction_within(&shrunk)
    }

    /// True when the last solution's predicted states (sparse formulation) are inside the
    /// boxes `rows` (stacked index, lower, upper), to within 1e-6.
    fn prediction_within(&self, rows: &[(usize, f64, f64)]) -> bool {
        let (nx, nu) = (12, 4);
        let z = &self.solver.solution.x;
        rows.iter().all(|&(row, lo, hi)| {
            let col = (row / nx) * (nu + nx) + nu + row % nx;
            z.get(col)
                .is_some_and(|v| v.is_finite() && *v >= lo - 1e-6 && *v <= hi + 1e-6)
        })
    }

    #[allow(clippy::needless_range_loop)] // index-heavy stacking of the QP vectors
    fn solve_with_every_row(
        &mut self,
        x0: &State12,
        refs: &[State12],
        u_ff: &[Vector4<f64>],
        dist: &Vector3<f64>,
    ) -> Result<MpcSolution, MpcFailure> {
        let (n, nx, nu) = (self.n, 12, 4);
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
        let c = self.model.e * dist;
        match self.cfg.formulation {
            Formulation::Condensed => {
                // free response f = Φ x0 + Λ c ; e = f − r̄
                let x0d = DVector::from_column_slice(x0.as_slice());
                let cd = DVector::from_column_slice(c.as_slice());
                let f = &self.phi * x0d + &self.lam * cd;
                for i in 0..n {
                    for j in 0..nx {
                        self.e_buf[i * nx + j] = f[i * nx + j] - refs[i][j];
                    }
                }
                self.hq.mul_into(&self.e_buf, &mut self.q_buf);
                for i in 0..n {
                    for k in 0..nu {
                        self.q_buf[i * nu + k] -= 2.0 * self.r_diag[k] * u_ff[i][k];
                    }
                }
                let base = 2 * self.n_vars;
                for (k, &(row, lo, hi)) in self.xrows.iter().enumerate() {
                    self.b_buf[base + 2 * k] = hi - f[row];
                    self.b_buf[base + 2 * k + 1] = -lo + f[row];
                }
            }
            Formulation::Sparse => {
                let blk = nu + nx;
                for i in 0..n {
                    let (ou, ox) = (i * blk, i * blk + nu);
                    for k in 0..nu {
                        self.q_buf[ou + k] = -2.0 * self.r_diag[k] * u_ff[i][k];
                    }
                    let w = if i + 1 == n { &self.p_term } else { &self.q_w };
                    let wr = w * refs[i];
                    for j in 0..nx {
                        self.q_buf[ox + j] = -2.0 * wr[j];
                    }
                    let rhs = if i == 0 { self.model.a * x0 + c } else { c };
                    for j in 0..nx {
                        self.b_buf[i * nx + j] = rhs[j];
                    }
                }
            }
        }
        self.solver
            .update_q(&self.q_buf)
            .map_err(|e| MpcFailure::Update(e.to_string()))?;
        self.solver
            .update_b(&self.b_buf)
            .map_err(|e| MpcFailure::Update(e.to_string()))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = sol.status;
        match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let x = &sol.x;
                if x.len() < nu || !x.iter().all(|v| v.is_finite()) {
                    return Err(MpcFailure::NotSolved("non-finite solution".into()));
                }
                Ok(MpcSolution {
                    u0: [x[0], x[1], x[2], x[3]],
                    iterations: sol.iterations,
                    almost: status == SolverStatus::AlmostSolved,
                    screened: false,
                    solver: QpSolver::Clarabel,
                    fallback: false,
                    active_constraints: 0,
                    objective: sol.obj_val,
                })
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Err(MpcFailure::Infeasible(format!("{status:?}")))
            }
            other => Err(MpcFailure::NotSolved(format!("{other:?}"))),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::AirframeConfig;

    fn af() -> Airframe {
        Airframe::new(&AirframeConfig::default()).expect("airframe")
    }

    #[test]
    fn zoh_matches_double_integrator_closed_form() {
        let a = af();
        let (ac, bc) = hover_linearisation(&a, 0.0);
        let dt = 0.05;
        let m = discretise(&ac, &bc, dt);
        // z chain: z+ = z + dt vz + dt²/2 δT/m
        assert!((m.a[(idx::Z, idx::VZ)] - dt).abs() < 1e-15);
        assert!((m.b[(idx::Z, 0)] - dt * dt / 2.0 / a.mass_kg).abs() < 1e-15);
        // x chain: x from pitch torque is a 4th-order integrator: g dt⁴/24 / Jyy
        let expect = G * dt.powi(4) / 24.0 / a.inertia[1];
        assert!(
            (m.b[(idx::X, 2)] - expect).abs() < 1e-15,
            "{}",
            m.b[(idx::X, 2)]
        );
        // disturbance: vx gains dt·d
        assert!((m.e[(idx::VX, 0)] - dt).abs() < 1e-15);
        // no coupling from yaw torque into x at ψ0 = 0
        assert_eq!(m.b[(idx::X, 3)], 0.0);
    }

    #[test]
    fn dare_solution_satisfies_riccati_and_stabilises() {
        let a = af();
        let (ac, bc) = hover_linearisation(&a, 0.3);
        let m = discretise(&ac, &bc, 0.02);
        let cfg = MpcConfig::default();
        let q = Mat12::from_diagonal(&SMatrix::<f64, 12, 1>::from_row_slice(&cfg.q_diag));
        let r = SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::from_row_slice(&cfg.r_diag));
        let (p, k) = dare(&m.a, &m.b, &q, &r).expect("dare");
        let s = r + m.b.transpose() * p * m.b;
        let res = q + m.a.transpose() * p * m.a
            - m.a.transpose() * p * m.b * s.try_inverse().expect("inv") * m.b.transpose() * p * m.a
            - p;
        assert!(res.amax() < 1e-6 * p.amax(), "residual {}", res.amax());
        // closed loop spectral radius < 1 (power iteration on A - BK)
        let acl = m.a - m.b * k;
        let mut x = State12::from_element(1.0);
        for _ in 0..3000 {
            x = acl * x;
        }
        assert!(x.norm() < 1e-3, "closed loop not stable: {}", x.norm());
    }

    #[test]
    fn unconstrained_step_matches_lqr_when_horizon_long_and_inactive() {
        // with terminal cost P from the DARE and inactive constraints, the MPC's first move
        // equals the LQR law u = -K x (principle of optimality)
        let a = af();
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let mut x0 = State12::zeros();
        x0[idx::X] = 0.05;
        x0[idx::Y] = -0.03;
        x0[idx::Z] = 0.02;
        x0[idx::PSI] = 0.01;
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        let sol = mpc
            .solve(&x0, &refs, &uff, &Vector3::zeros())
            .expect("solve");
        let lqr = -mpc.lqr_k * x0;
        for k in 0..4 {
            assert!(
                (sol.u0[k] - lqr[k]).abs() < 1e-3 * (1.0 + lqr[k].abs()),
                "k {k}: mpc {} lqr {}",
                sol.u0[k],
                lqr[k]
            );
        }
    }

    #[test]
    fn sparse_and_condensed_formulations_agree() {
        // the same QP written two ways: the first move must match, also with active bounds
        let a = af();
        let sp = MpcConfig {
            solver: QpSolver::Clarabel,
            ..MpcConfig::default()
        };
        let co = MpcConfig {
            formulation: Formulation::Condensed,
            solver: QpSolver::Clarabel,
            ..MpcConfig::default()
        };
        let mut m1 = Mpc::new(&a, &sp, 0.0).expect("sparse");
        let mut m2 = Mpc::new(&a, &co, 0.0).expect("condensed");
        let (lo, hi) = m1.input_box();
        for (k, scale) in [0.05, 1.0, 6.0].into_iter().enumerate() {
            let mut x0 = State12::zeros();
            x0[idx::X] = scale;
            x0[idx::Y] = -0.5 * scale;
            x0[idx::Z] = 0.3 * scale;
            x0[idx::VX] = 0.2 * scale;
            x0[idx::PSI] = 0.05 * scale;
            let mut refs = vec![State12::zeros(); sp.horizon];
            for (i, r) in refs.iter_mut().enumerate() {
                r[idx::X] = 0.1 * i as f64;
            }
            let uff = vec![Vector4::new(1.0, 0.0, 0.0, 0.0); sp.horizon];
            let d = Vector3::new(0.2, -0.1, 0.05 * k as f64);
            let s1 = m1.solve(&x0, &refs, &uff, &d).expect("s1");
            let s2 = m2.solve(&x0, &refs, &uff, &d).expect("s2");
            for j in 0..4 {
                let tol = 2e-3 * (hi[j] - lo[j]);
                assert!(
                    (s1.u0[j] - s2.u0[j]).abs() < tol,
                    "case {k} input {j}: {} vs {}",
                    s1.u0[j],
                    s2.u0[j]
                );
            }
        }
    }

    #[test]
    fn screening_keeps_the_full_problem_s_optimum() {
        let a = af();
        let cfg = MpcConfig {
            solver: QpSolver::Clarabel,
            ..MpcConfig::default()
        };
        let mut screened = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let mut full = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let (lo, hi) = screened.input_box();
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        // a small error: no box binds, the problem without boxes gives the answer
        let mut x0 = State12::zeros();
        x0[idx::X] = 0.5;
        x0[idx::VY] = 0.3;
        let s = screened
            .solve(&x0, &refs, &uff, &Vector3::zeros())
            .expect("solve");
        let f = full
            .solve_with_every_row(&x0, &refs, &uff, &Vector3::zeros())
            .expect("solve");
        assert!(s.screened && !f.screened);
        for j in 0..4 {
            assert!(
                (s.u0[j] - f.u0[j]).abs() < 1e-3 * (hi[j] - lo[j]),
                "input {j}: {} vs {}",
                s.u0[j],
                f.u0[j]
            );
        }
        // chasing a reference that runs away at 15 m/s from 7.5 m/s: the prediction without
        // boxes leaves the 8 m/s box on vx, so the full problem is solved
        let mut x0 = State12::zeros();
        x0[idx::VX] = 7.5;
        let fast: Vec<State12> = (0..cfg.horizon)
            .map(|i| {
                let mut r = State12::zeros();
                r[idx::X] = 15.0 * cfg.dt_s * (i + 1) as f64;
                r[idx::VX] = 15.0;
                r
            })
            .collect();
        let s = screened
            .solve(&x0, &fast, &uff, &Vector3::zeros())
            .expect("solve");
        assert!(!s.screened);
    }

    #[test]
    fn constraints_hold_for_large_errors() {
        let a = af();
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let (lo, hi) = mpc.input_box();
        let mut x0 = State12::zeros();
        x0[idx::X] = 20.0;
        x0[idx::Z] = -10.0;
        x0[idx::PSI] = 1.0;
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        let sol = mpc
            .solve(&x0, &refs, &uff, &Vector3::zeros())
            .expect("solve");
        for k in 0..4 {
            assert!(sol.u0[k] <= hi[k] + 1e-5 * (hi[k] - lo[k]));
            assert!(sol.u0[k] >= lo[k] - 1e-5 * (hi[k] - lo[k]));
        }
        // saturated thrust (big climb needed), torques saturated
        assert!(
            (sol.u0[0] - hi[0]).abs() < 1e-3 * hi[0],
            "thrust {}",
            sol.u0[0]
        );
    }

    /// A random MPC problem: state, a reference running off at a random velocity, feed-forward
    /// and disturbance (seeded).
    fn random_problem(
        rng: &mut rand_chacha::ChaCha8Rng,
        n: usize,
        dt: f64,
    ) -> (State12, Vec<State12>, Vec<Vector4<f64>>, Vector3<f64>) {
        use rand::Rng;
        let mut x0 = State12::zeros();
        // from gentle to violent: a random scale of the widest errors
        let scale: f64 = rng.random_range(0.02..1.0f64).powi(2);
        let lim = [3.0, 3.0, 2.0, 7.0, 7.0, 3.5, 0.5, 0.5, 1.0, 3.0, 3.0, 1.5];
        for (i, l) in lim.iter().enumerate() {
            let l = l * scale;
            x0[i] = rng.random_range(-l..l);
        }
        let v = Vector3::new(
            rng.random_range(-10.0..10.0) * scale,
            rng.random_range(-10.0..10.0) * scale,
            rng.random_range(-3.0..3.0) * scale,
        );
        let refs = (0..n)
            .map(|i| {
                let mut r = State12::zeros();
                for k in 0..3 {
                    r[k] = v[k] * dt * (i + 1) as f64;
                    r[3 + k] = v[k];
                }
                r
            })
            .collect();
        let uff = vec![Vector4::new(rng.random_range(-5.0..5.0), 0.0, 0.0, 0.0); n];
        let d = Vector3::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-1.0..1.0),
        );
        (x0, refs, uff, d)
    }

    #[test]
    fn active_set_matches_clarabel_at_tight_tolerance() {
        // random states from gentle to saturating: the same verdict, the same optimum (objective
        // within 1e-7 relative, first input within 1e-4 of its box width) as clarabel on the
        // same condensed QP at 1e-10, and a KKT certificate ≤ 1e-9 on every active-set solve
        use rand::SeedableRng;
        let a = af();
        let cfg = MpcConfig::default();
        let mut fast = Mpc::new(&a, &cfg, 0.0).expect("active set");
        let mut reference = Mpc::new(
            &a,
            &MpcConfig {
                solver: QpSolver::Clarabel,
                formulation: Formulation::Condensed,
                tolerance: 1e-10,
                max_iter: 400,
                ..cfg.clone()
            },
            0.0,
        )
        .expect("clarabel");
        let (lo, hi) = fast.input_box();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        let (mut solved, mut active, mut infeasible, mut fallbacks, mut max_it) = (0, 0, 0, 0, 0);
        for case in 0..300 {
            let (x0, refs, uff, d) = random_problem(&mut rng, cfg.horizon, cfg.dt_s);
            let s = fast.solve(&x0, &refs, &uff, &d);
            let r = reference.solve(&x0, &refs, &uff, &d);
            match (s, r) {
                (Ok(s), Ok(r)) => {
                    if s.fallback {
                        // past the iteration cap: clarabel (sparse form) answered this step
                        fallbacks += 1;
                        continue;
                    }
                    let k = fast.certificate().expect("certificate");
                    assert!(k.max() <= 1e-9, "case {case}: {k:?}");
                    max_it = max_it.max(s.iterations);
                    let tol = 1e-7;
                    assert!(
                        (s.objective - r.objective).abs() <= tol * r.objective.abs().max(1.0),
                        "case {case}: objective {} vs {}",
                        s.objective,
                        r.objective
                    );
                    let tol = 1e-4;
                    for j in 0..4 {
                        assert!(
                            (s.u0[j] - r.u0[j]).abs() <= tol * (hi[j] - lo[j]),
                            "case {case} input {j}: {} vs {}",
                            s.u0[j],
                            r.u0[j]
                        );
                    }
                    solved += 1;
                    active += usize::from(s.active_constraints > 0);
                }
                (Err(MpcFailure::Infeasible(_)), Err(MpcFailure::Infeasible(_))) => infeasible += 1,
                (s, r) => panic!("case {case}: active set {s:?}, clarabel {r:?}"),
            }
        }
        // the sample covers inactive and active problems (and some infeasible ones); these
        // unrelated problems in a row are a poor warm start, yet few reach the iteration cap
        println!(
            "solved {solved} active {active} infeasible {infeasible} fallbacks {fallbacks} \
             max iterations {max_it}"
        );
        assert!(
            solved > 200 && active > 50 && active < solved,
            "{solved} {active} {infeasible}"
        );
        assert!(
            fallbacks * 50 <= solved,
            "{fallbacks} fallbacks in {solved}"
        );
    }

    #[test]
    fn warm_start_is_used_and_changes_nothing() {
        // the same problem twice: the second solve starts from the first's active set and needs
        // no iteration; a cold solver gives the same answer
        let a = af();
        let cfg = MpcConfig::default();
        let mut warm = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let mut x0 = State12::zeros();
        x0[idx::X] = 20.0;
        x0[idx::VY] = 5.0;
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        let d = Vector3::zeros();
        let first = warm.solve(&x0, &refs, &uff, &d).expect("first");
        assert!(first.active_constraints > 0 && first.iterations > 0);
        let second = warm.solve(&x0, &refs, &uff, &d).expect("second");
        assert_eq!(second.iterations, 0);
        for k in 0..4 {
            assert!((first.u0[k] - second.u0[k]).abs() < 1e-12);
        }
        assert_eq!(warm.fallbacks(), 0);
    }

    #[test]
    fn iteration_cap_falls_back_to_clarabel_and_counts() {
        let a = af();
        let cfg = MpcConfig {
            qp_max_iter: 1,
            ..MpcConfig::default()
        };
        let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let mut x0 = State12::zeros();
        x0[idx::X] = 20.0;
        x0[idx::Z] = -10.0;
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        let s = mpc
            .solve(&x0, &refs, &uff, &Vector3::zeros())
            .expect("solve");
        assert!(s.fallback && s.solver == QpSolver::Clarabel, "{s:?}");
        assert_eq!(mpc.fallbacks(), 1);
        assert!(mpc.certificate().is_none());
        // clarabel's answer respects the input box
        let (lo, hi) = mpc.input_box();
        for k in 0..4 {
            assert!(s.u0[k] <= hi[k] + 1e-4 && s.u0[k] >= lo[k] - 1e-4);
        }
    }

    #[test]
    fn infeasible_start_is_reported_not_panicking() {
        let a = af();
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(&a, &cfg, 0.0).expect("mpc");
        let mut x0 = State12::zeros();
        x0[idx::PHI] = 1.4; // far outside the roll box, cannot be brought back in one step
        x0[idx::P] = 3.9;
        let refs = vec![State12::zeros(); cfg.horizon];
        let uff = vec![Vector4::zeros(); cfg.horizon];
        let r = mpc.solve(&x0, &refs, &uff, &Vector3::zeros());
        assert!(matches!(r, Err(MpcFailure::Infeasible(_))), "{r:?}");
        // NaN input
        x0[0] = f64::NAN;
        assert!(matches!(
            mpc.solve(&x0, &refs, &uff, &Vector3::zeros()),
            Err(MpcFailure::NonFiniteInput)
        ));
        // and the solver still works afterwards
        let ok = mpc.solve(&State12::zeros(), &refs, &uff, &Vector3::zeros());
        assert!(ok.is_ok());
    }
}
