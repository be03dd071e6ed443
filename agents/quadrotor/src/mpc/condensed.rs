//! The condensed prediction `X = Φx0 + ΓU + Λc` and the active-set path: the QP in the 4N
//! inputs with the input box as simple bounds and the state boxes as the rows `Γ_j U`, solved by
//! the warm-started dual active-set method of `vigna_qp`.

use nalgebra::{DMatrix, Vector3, Vector4};
use vigna_qp::{ActiveSet, DenseQp, QpError, QpSettings, QpSolver};

use super::model::{HoverLinearModel, Mat12};
use super::{LastAnswer, Mpc, MpcConfig, MpcSolution};
use crate::error::{MpcFailure, QuadError};
use crate::model::State12;

/// Row-sparse dense matrix (list of `(col, value)` per row), for `2ΓᵀQ̄`.
#[derive(Debug, Clone)]
pub(super) struct RowSparse {
    rows: Vec<Vec<(usize, f64)>>,
}

impl RowSparse {
    pub(super) fn from_dense(m: &DMatrix<f64>) -> Self {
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
    pub(super) fn mul_into(&self, x: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(&self.rows) {
            *o = row.iter().map(|&(j, v)| v * x[j]).sum();
        }
    }
}

/// The condensed prediction matrices over the horizon and the condensed QP's Hessian.
pub(super) struct Prediction {
    /// `Φ`: the free response to the initial state.
    pub(super) phi: DMatrix<f64>,
    /// `Λ`: the response to the constant disturbance `c`.
    pub(super) lam: DMatrix<f64>,
    /// `Γ`: the response to the inputs.
    pub(super) gamma: DMatrix<f64>,
    /// `2(ΓᵀQ̄Γ + R̄)`, symmetrised.
    pub(super) hess: DMatrix<f64>,
    /// `2ΓᵀQ̄`, row-sparse.
    pub(super) hq: RowSparse,
}

impl Prediction {
    /// Stacks the powers of `A` over `n` steps, with `Q` on the stages and `P` at the end.
    pub(super) fn new(
        model: &HoverLinearModel,
        q: &Mat12,
        p_term: &Mat12,
        r_diag: &[f64; 4],
        n: usize,
    ) -> Self {
        let (q, p_term) = (*q, *p_term);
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
                hess[(i * nu + k, i * nu + k)] += r_diag[k];
            }
        }
        hess *= 2.0;
        // symmetrise exactly and drop round-off-free zeros only
        let hess = 0.5 * (&hess + hess.transpose());
        let hq = RowSparse::from_dense(&(gtq * 2.0));
        Self {
            phi,
            lam,
            gamma,
            hess,
            hq,
        }
    }

    /// `Γ` restricted to the state-box rows `xrows` (stacked index, lower, upper).
    pub(super) fn box_rows(&self, xrows: &[(usize, f64, f64)]) -> DMatrix<f64> {
        let nu_vars = self.gamma.ncols();
        let mut box_rows = DMatrix::<f64>::zeros(xrows.len(), nu_vars);
        for (k, &(row, _, _)) in xrows.iter().enumerate() {
            for v in 0..nu_vars {
                box_rows[(k, v)] = self.gamma[(row, v)];
            }
        }
        box_rows
    }
}

/// The condensed QP of the active-set path: the solver, the data it was set up with (for the
/// KKT certificate) and the per-step vectors.
#[derive(Debug, Clone)]
pub(super) struct CondensedQp {
    pub(super) qp: DenseQp,
    pub(super) hess: DMatrix<f64>,
    pub(super) rows: DMatrix<f64>,
    pub(super) f: Vec<f64>,
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    pub(super) warm: ActiveSet,
}

impl CondensedQp {
    /// The active-set QP for `cfg` (None with `solver = "clarabel"`).
    pub(super) fn for_config(
        cfg: &MpcConfig,
        hess: &DMatrix<f64>,
        box_rows: &DMatrix<f64>,
        u_lo: &Vector4<f64>,
        u_hi: &Vector4<f64>,
    ) -> Result<Option<Box<Self>>, QuadError> {
        let nu = 4;
        let nu_vars = nu * cfg.horizon;
        let xrows_len = box_rows.nrows();
        Ok(match cfg.solver {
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
                let qp = DenseQp::new(hess, box_rows, settings)
                    .map_err(|e| QuadError::MpcSetup(format!("active-set QP: {e}")))?;
                let nr = nu_vars + xrows_len;
                let mut lower = vec![f64::NEG_INFINITY; nr];
                let mut upper = vec![f64::INFINITY; nr];
                for v in 0..nu_vars {
                    lower[v] = u_lo[v % nu];
                    upper[v] = u_hi[v % nu];
                }
                Some(Box::new(Self {
                    qp,
                    hess: hess.clone(),
                    rows: box_rows.clone(),
                    f: vec![0.0; nu_vars],
                    lower,
                    upper,
                    warm: ActiveSet::with_capacity(nu_vars + 1),
                }))
            }
        })
    }
}

impl Mpc {
    /// The active-set path of [`Mpc::solve`] (inputs already checked).
    #[allow(clippy::needless_range_loop)] // index-heavy stacking of the QP vectors
    pub(super) fn solve_active_set(
        &mut self,
        x0: &State12,
        refs: &[State12],
        u_ff: &[Vector4<f64>],
        dist: &Vector3<f64>,
    ) -> Result<MpcSolution, MpcFailure> {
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
}
