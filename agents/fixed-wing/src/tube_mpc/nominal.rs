//! The online nominal MPC (eqs. 19–20): the sparse QP set up once on clarabel, and the condensed
//! form on the active-set solver; each step only the targets and the references change.

use clarabel::solver::{DefaultSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use vigna_qp::{KktResiduals, QpError, QpSolver, kkt_residuals};

use super::clarabel::{SparseNominal, clarabel_settings};
use super::condensed::CondensedTube;
use super::tube::TubeDesign;
use super::{TRACKED, TubeMpcConfig};
use crate::MpcError;
use crate::model::{NU, NX};

/// The per-step targets and references of the nominal problem, in linear coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// state targets x^t_i for i = 0..=N (each NX)
    pub x: Vec<[f64; NX]>,
    /// input targets u^t_i for i = 0..=N (each NU); entry N is used by the terminal constraint
    pub u: Vec<[f64; NU]>,
    /// references of the tracked outputs r_i for i = 0..=N (airspeed, altitude, heading)
    pub r: Vec<[f64; 3]>,
}

/// Outcome of one nominal solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolveOutcome {
    /// the optimal first input v*_0, the solver's iterations, whether the active-set solver
    /// handed this step to clarabel, and the rows active at the solution (active-set solver;
    /// 0 from clarabel, see [`NominalMpc::active_rows`])
    Solved {
        v0: [f64; NU],
        iterations: u32,
        fallback: bool,
        active: usize,
    },
    /// no solution (infeasible, iteration limit or numerical failure)
    Failed(SolverStatus),
}

/// The online nominal MPC: sparse QP built once, clarabel solver reused.
///
/// Variables `[v_0 … v_{N−1}, z_1 … z_N]`; equality rows z_1 − B v_0 = A z_0 and
/// z_{i+1} − A z_i − B v_i = 0; inequality rows ±z_i[j] ≤ zb_j ± r_{i,j} for the tracked outputs
/// j (i = 1..=N, so the terminal set is Z_N = Z) and ±v_i ≤ vb. Only `q` (the targets) and `b`
/// (z_0 and the references) change from step to step.
pub struct NominalMpc {
    pub(super) cond: Option<Box<CondensedTube>>,
    /// Steps the active-set solver handed to clarabel.
    pub(super) fallbacks: u64,
    /// The last solution came from the active-set solver.
    pub(super) last_active_set: bool,
    pub(super) n: usize,
    pub(super) a: DMatrix<f64>,
    pub(super) q_diag: [f64; NX],
    pub(super) r_diag: [f64; NU],
    pub(super) p: DMatrix<f64>,
    pub(super) zb: [f64; 3],
    pub(super) solver: DefaultSolver<f64>,
    pub(super) q_buf: Vec<f64>,
    pub(super) b_buf: Vec<f64>,
    /// number of variables and constraint rows, for the report
    pub n_vars: usize,
    pub n_rows: usize,
}

impl std::fmt::Debug for NominalMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NominalMpc")
            .field("horizon", &self.n)
            .field("n_vars", &self.n_vars)
            .field("n_rows", &self.n_rows)
            .finish()
    }
}

impl NominalMpc {
    /// Build the sparse QP (eqs. 19–20) and its clarabel solver.
    pub fn new(design: &TubeDesign, cfg: &TubeMpcConfig) -> Result<Self, MpcError> {
        let n = cfg.horizon;
        let a = &design.model.a;
        let SparseNominal {
            n_vars,
            n_eq,
            n_rows,
            p_csc,
            a_csc,
            b0,
        } = SparseNominal::new(design, cfg);
        let zb = design.figures.state_bounds_tightened;
        let q0 = vec![0.0; n_vars];
        let settings = clarabel_settings(cfg)?;
        let cones = [
            SupportedConeT::ZeroConeT(n_eq),
            SupportedConeT::NonnegativeConeT(n_rows - n_eq),
        ];
        let solver = DefaultSolver::new(&p_csc, &q0, &a_csc, &b0, &cones, settings)
            .map_err(|e| MpcError::Solver(e.to_string()))?;
        let cond = match cfg.solver {
            QpSolver::ActiveSet => Some(Box::new(CondensedTube::new(design, cfg)?)),
            QpSolver::Clarabel => None,
        };
        Ok(Self {
            cond,
            fallbacks: 0,
            last_active_set: false,
            n,
            a: a.clone(),
            q_diag: cfg.q_diag,
            r_diag: cfg.r_diag,
            p: design.p.clone(),
            zb,
            solver,
            q_buf: q0,
            b_buf: b0,
            n_vars,
            n_rows,
        })
    }
    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.n
    }

    /// Steps the active-set solver handed to clarabel so far.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Size of the condensed QP of the active-set solver: (variables, general rows).
    pub fn condensed_size(&self) -> (usize, usize) {
        (NU * self.n, 3 * self.n)
    }

    /// The KKT certificate of the last active-set solution (None when the last step was not
    /// solved by the active-set solver).
    pub fn certificate(&self) -> Option<KktResiduals> {
        let c = self.cond.as_ref()?;
        if !self.last_active_set {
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

    /// Rows (input band and tightened tracked-state rows over the horizon) that the last
    /// clarabel solution holds within `rel_tol` of their width from a bound, read from its
    /// sparse solution (inputs and predicted states). Not for the control loop.
    pub fn active_rows(&self, t: &Targets, rel_tol: f64) -> usize {
        let n = self.n;
        let nv = NU * n;
        let x = &self.solver.solution.x;
        if x.len() < nv + NX * n || t.r.len() != n + 1 {
            return 0;
        }
        let vb: Vec<f64> = (0..NU)
            .map(|m| self.b_buf[NX * n + 6 * n + 2 * m])
            .collect();
        let mut count = 0;
        for c in 0..nv {
            let b = vb[c % NU];
            if (x[c].abs() - b).abs() <= rel_tol * 2.0 * b || x[c].abs() > b {
                count += 1;
            }
        }
        for i in 1..=n {
            for (j, &idx) in TRACKED.iter().enumerate() {
                let z = x[nv + (i - 1) * NX + idx] - t.r[i][j];
                let b = self.zb[j];
                if z.abs() >= b - rel_tol * 2.0 * b {
                    count += 1;
                }
            }
        }
        count
    }

    /// Solve from nominal state `z0` for the given targets. Never panics.
    pub fn solve(&mut self, z0: &[f64; NX], t: &Targets) -> Result<SolveOutcome, MpcError> {
        self.check(z0, t)?;
        self.last_active_set = false;
        let Some(c) = self.cond.as_mut() else {
            return self.solve_clarabel(z0, t);
        };
        let n = self.n;
        let nv = NU * n;
        // free response Φ z0 and its error to the targets
        for r in 0..NX * n {
            let mut s = 0.0;
            for k in 0..NX {
                s += c.phi[(r, k)] * z0[k];
            }
            c.free[r] = s;
            c.err[r] = s - t.x[r / NX + 1][r % NX];
        }
        for v in 0..nv {
            let mut s = 0.0;
            for r in 0..NX * n {
                s += c.gtq[(v, r)] * c.err[r];
            }
            c.f[v] = s - self.r_diag[v % NU] * t.u[v / NU][v % NU];
        }
        for i in 1..=n {
            for (j, &idx) in TRACKED.iter().enumerate() {
                let row = nv + 3 * (i - 1) + j;
                let fr = c.free[(i - 1) * NX + idx];
                c.lower[row] = t.r[i][j] - self.zb[j] - fr;
                c.upper[row] = t.r[i][j] + self.zb[j] - fr;
            }
        }
        match c.qp.solve(&c.f, &c.lower, &c.upper, &c.warm) {
            Ok(info) => {
                c.warm.copy_from(c.qp.active_set());
                let x = c.qp.x();
                self.last_active_set = true;
                Ok(SolveOutcome::Solved {
                    v0: [x[0], x[1], x[2]],
                    iterations: u32::try_from(info.iterations).unwrap_or(u32::MAX),
                    fallback: false,
                    active: info.active,
                })
            }
            Err(QpError::Infeasible) => {
                c.warm.clear();
                Ok(SolveOutcome::Failed(SolverStatus::PrimalInfeasible))
            }
            Err(_) => {
                c.warm.clear();
                self.fallbacks += 1;
                Ok(match self.solve_clarabel(z0, t)? {
                    SolveOutcome::Solved {
                        v0,
                        iterations,
                        active,
                        ..
                    } => SolveOutcome::Solved {
                        v0,
                        iterations,
                        fallback: true,
                        active,
                    },
                    failed => failed,
                })
            }
        }
    }

    /// The targets' lengths and every input finite, for either solver path.
    pub(super) fn check(&self, z0: &[f64; NX], t: &Targets) -> Result<(), MpcError> {
        let n = self.n;
        if t.x.len() != n + 1 || t.u.len() != n + 1 || t.r.len() != n + 1 {
            return Err(MpcError::BadTargets);
        }
        if z0.iter().any(|v| !v.is_finite())
            || t.x
                .iter()
                .flatten()
                .chain(t.u.iter().flatten())
                .chain(t.r.iter().flatten())
                .any(|v| !v.is_finite())
        {
            return Err(MpcError::NonFinite);
        }
        Ok(())
    }
}
