//! The nominal problem's sparse form on clarabel (the reference, and the active-set path's
//! fallback): variables `[v_0 … v_{N−1}, z_1 … z_N]`, the dynamics as equality rows, the
//! tightened tracked-state rows and the input band as inequalities.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, IPSolver, SolverStatus};

use super::nominal::{NominalMpc, SolveOutcome, Targets};
use super::tube::TubeDesign;
use super::{TRACKED, TubeMpcConfig};
use crate::MpcError;
use crate::model::{NU, NX};

/// Column-compressed matrix from (row, col, value) triplets with unique positions.
fn csc_from_triplets(rows: usize, cols: usize, mut t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    t.sort_by_key(|x| (x.1, x.0));
    let mut colptr = vec![0usize; cols + 1];
    let mut rowval = Vec::with_capacity(t.len());
    let mut nzval = Vec::with_capacity(t.len());
    for &(r, c, v) in &t {
        colptr[c + 1] += 1;
        rowval.push(r);
        nzval.push(v);
    }
    for c in 0..cols {
        colptr[c + 1] += colptr[c];
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// The sparse QP's matrices and constant right-hand side.
pub(super) struct SparseNominal {
    pub(super) n_vars: usize,
    pub(super) n_eq: usize,
    pub(super) n_rows: usize,
    pub(super) p_csc: CscMatrix<f64>,
    pub(super) a_csc: CscMatrix<f64>,
    pub(super) b0: Vec<f64>,
}

impl SparseNominal {
    /// The cost (upper triangle: R, Q, the terminal P) and the constraint rows of the design.
    pub(super) fn new(design: &TubeDesign, cfg: &TubeMpcConfig) -> Self {
        let n = cfg.horizon;
        let a = &design.model.a;
        let b = &design.model.b;
        let nv = NU * n;
        let nz = NX * n;
        let n_vars = nv + nz;
        let vi = |i: usize, m: usize| i * NU + m; // v_i
        let zi = |i: usize, s: usize| nv + (i - 1) * NX + s; // z_i, i = 1..=n
        // cost (upper triangle)
        let mut pt = Vec::new();
        for i in 0..n {
            for m in 0..NU {
                pt.push((vi(i, m), vi(i, m), cfg.r_diag[m]));
            }
        }
        for i in 1..n {
            for s in 0..NX {
                // keep the diagonal even where Q is zero so the pattern never changes
                pt.push((zi(i, s), zi(i, s), cfg.q_diag[s]));
            }
        }
        for r in 0..NX {
            for c in r..NX {
                let v = 0.5 * (design.p[(r, c)] + design.p[(c, r)]);
                if r == c || v.abs() > 1e-12 {
                    pt.push((zi(n, r), zi(n, c), v));
                }
            }
        }
        let p_csc = csc_from_triplets(n_vars, n_vars, pt);
        // constraints
        let n_eq = nz;
        let n_state_rows = 6 * n;
        let n_input_rows = 2 * nv;
        let n_rows = n_eq + n_state_rows + n_input_rows;
        let mut at = Vec::new();
        for i in 1..=n {
            let row0 = (i - 1) * NX;
            for r in 0..NX {
                at.push((row0 + r, zi(i, r), 1.0));
                for c in 0..NU {
                    let v = b[(r, c)];
                    if v.abs() > 1e-12 {
                        at.push((row0 + r, vi(i - 1, c), -v));
                    }
                }
                if i >= 2 {
                    for c in 0..NX {
                        let v = a[(r, c)];
                        if v.abs() > 1e-12 {
                            at.push((row0 + r, zi(i - 1, c), -v));
                        }
                    }
                }
            }
        }
        for i in 1..=n {
            for (j, &idx) in TRACKED.iter().enumerate() {
                let r = n_eq + 6 * (i - 1) + 2 * j;
                at.push((r, zi(i, idx), 1.0));
                at.push((r + 1, zi(i, idx), -1.0));
            }
        }
        for c in 0..nv {
            let r = n_eq + n_state_rows + 2 * c;
            at.push((r, c, 1.0));
            at.push((r + 1, c, -1.0));
        }
        let a_csc = csc_from_triplets(n_rows, n_vars, at);
        let fig = &design.figures;
        let zb = fig.state_bounds_tightened;
        let vb = fig.input_bands_tightened;
        let mut b0 = vec![0.0; n_rows];
        for r in 0..3 * n {
            b0[n_eq + 2 * r] = zb[r % 3];
            b0[n_eq + 2 * r + 1] = zb[r % 3];
        }
        for c in 0..nv {
            b0[n_eq + n_state_rows + 2 * c] = vb[c % NU];
            b0[n_eq + n_state_rows + 2 * c + 1] = vb[c % NU];
        }
        Self {
            n_vars,
            n_eq,
            n_rows,
            p_csc,
            a_csc,
            b0,
        }
    }
}

/// clarabel's settings for the nominal problem (no presolve, no zero dropping: the pattern must
/// stay fixed for the data updates).
pub(super) fn clarabel_settings(cfg: &TubeMpcConfig) -> Result<DefaultSettings<f64>, MpcError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_gap_abs(cfg.tol_gap)
        .tol_gap_rel(cfg.tol_gap)
        .tol_feas(cfg.tol_feas)
        .max_iter(cfg.max_iter)
        .iterative_refinement_max_iter(cfg.refinement_max_iter)
        .iterative_refinement_enable(cfg.refinement_max_iter > 0)
        .equilibrate_enable(cfg.equilibrate)
        .build()
        .map_err(|_| MpcError::BadConfig("clarabel settings"))
}

impl NominalMpc {
    /// The clarabel path (reference, and the active-set solver's fallback): update `q` and `b`
    /// only.
    pub(super) fn solve_clarabel(
        &mut self,
        z0: &[f64; NX],
        t: &Targets,
    ) -> Result<SolveOutcome, MpcError> {
        self.check(z0, t)?;
        let n = self.n;
        let nv = NU * n;
        // q: −R u^t_i, −Q x^t_i (i < N), −P x^t_N
        for i in 0..n {
            for m in 0..NU {
                self.q_buf[i * NU + m] = -self.r_diag[m] * t.u[i][m];
            }
        }
        for i in 1..n {
            for s in 0..NX {
                self.q_buf[nv + (i - 1) * NX + s] = -self.q_diag[s] * t.x[i][s];
            }
        }
        for r in 0..NX {
            let v: f64 = (0..NX).map(|c| self.p[(r, c)] * t.x[n][c]).sum();
            self.q_buf[nv + (n - 1) * NX + r] = -v;
        }
        // b: A z0 in the first equality block, references in the state rows, terminal offset
        for r in 0..NX {
            self.b_buf[r] = (0..NX).map(|c| self.a[(r, c)] * z0[c]).sum();
        }
        let n_eq = NX * n;
        for i in 1..=n {
            for j in 0..3 {
                let row = n_eq + 6 * (i - 1) + 2 * j;
                self.b_buf[row] = self.zb[j] + t.r[i][j];
                self.b_buf[row + 1] = self.zb[j] - t.r[i][j];
            }
        }
        self.solver
            .update_q(&self.q_buf)
            .map_err(|e| MpcError::Solver(e.to_string()))?;
        self.solver
            .update_b(&self.b_buf)
            .map_err(|e| MpcError::Solver(e.to_string()))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let v0 = [sol.x[0], sol.x[1], sol.x[2]];
                if v0.iter().any(|v| !v.is_finite()) {
                    return Ok(SolveOutcome::Failed(SolverStatus::NumericalError));
                }
                Ok(SolveOutcome::Solved {
                    v0,
                    iterations: sol.iterations,
                    fallback: false,
                    active: 0,
                })
            }
            s => Ok(SolveOutcome::Failed(s)),
        }
    }
}
