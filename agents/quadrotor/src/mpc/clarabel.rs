//! The clarabel problem (the reference solver and the active-set path's fallback) in either
//! formulation, set up once with its structural zeros dropped and updated each step with
//! `update_q`/`update_b`; the screening by the problem without the state boxes.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::{DMatrix, DVector, Vector3, Vector4};
use vigna_qp::QpSolver;

use super::condensed::Prediction;
use super::model::{HoverLinearModel, Mat12};
use super::{Formulation, LastAnswer, Mpc, MpcConfig, MpcSolution};
use crate::error::{MpcFailure, QuadError};
use crate::model::State12;

/// A CSC copy of `m` without its exact zeros (the upper triangle only with `upper_only`).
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

/// The clarabel solver set up for one formulation, with its sizes and the constant part of `b`.
pub(super) struct ClarabelProblem {
    pub(super) n_vars: usize,
    pub(super) n_rows: usize,
    pub(super) b: Vec<f64>,
    pub(super) solver: DefaultSolver<f64>,
}

impl ClarabelProblem {
    /// Writes the QP in `cfg.formulation` and sets up clarabel on it.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        cfg: &MpcConfig,
        model: &HoverLinearModel,
        q: &Mat12,
        p_term: &Mat12,
        pred: &Prediction,
        xrows: &[(usize, f64, f64)],
        u_lo: &Vector4<f64>,
        u_hi: &Vector4<f64>,
    ) -> Result<Self, QuadError> {
        let n = cfg.horizon;
        let (n_vars, n_rows, p_csc, a_csc, b, cones) = match cfg.formulation {
            Formulation::Condensed => condensed_form(n, &pred.gamma, &pred.hess, xrows, u_lo, u_hi),
            Formulation::Sparse => sparse_form(cfg, model, q, p_term, xrows, u_lo, u_hi),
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
        Ok(Self {
            n_vars,
            n_rows,
            b,
            solver,
        })
    }
}

/// The sizes, matrices, constant `b` and cones of one formulation of the QP.
type QpForm = (
    usize,
    usize,
    CscMatrix<f64>,
    CscMatrix<f64>,
    Vec<f64>,
    Vec<SupportedConeT<f64>>,
);

/// The condensed form: the 4N inputs as variables, the input boxes and the state-box rows
/// `±Γ_j U` as inequalities (their right-hand sides move with the free response each step).
fn condensed_form(
    n: usize,
    gamma: &DMatrix<f64>,
    hess: &DMatrix<f64>,
    xrows: &[(usize, f64, f64)],
    u_lo: &Vector4<f64>,
    u_hi: &Vector4<f64>,
) -> QpForm {
    let nu = 4;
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
        csc_from_dense(hess, true),
        csc_from_dense(&amat, false),
        b,
        cones,
    )
}

/// The sparse form: `z = [u_0, x_1, u_1, x_2, …, u_{N-1}, x_N]`, the dynamics as equality rows
/// (block-banded KKT), the input and state boxes as inequalities.
fn sparse_form(
    cfg: &MpcConfig,
    model: &HoverLinearModel,
    q: &Mat12,
    p_term: &Mat12,
    xrows: &[(usize, f64, f64)],
    u_lo: &Vector4<f64>,
    u_hi: &Vector4<f64>,
) -> QpForm {
    let (q, p_term) = (*q, *p_term);
    let (n, nx, nu) = (cfg.horizon, 12, 4);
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
    let cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(n_eq), NonnegativeConeT(n_ineq)];
    (
        n_vars,
        n_rows,
        csc_from_dense(&pm, true),
        csc_from_dense(&am, false),
        b,
        cones,
    )
}

impl Mpc {
    /// The clarabel path (the reference, and the active-set solver's fallback).
    pub(super) fn solve_clarabel(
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
    pub(super) fn solve_with_every_row(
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
}
