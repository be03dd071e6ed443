//! Tube-based robust MPC of the paper's eqs. 8–20 (Mayne, Seron & Raković 2005; outer mRPI
//! approximation of Raković et al. 2005).
//!
//! - Model (eq. 8): x_{k+1} = A x_k + B u_k + w_k, the ZOH discretisation of the MH900 model
//!   linearised about level trim ([`crate::model::linearise`]), w in the box W = {|w| ≤ w̄}
//!   ([`crate::wind::disturbance_box`]).
//! - Feedback (eq. 12): u = v + K(x − z), K from the discrete LQR (Riccati iterated to
//!   convergence); the terminal cost P of eqs. 10/19 is the same Riccati solution.
//! - Error dynamics (eq. 13) e⁺ = A_K e + w, A_K = A + BK Schur stable. The mRPI set (eq. 14)
//!   is never built: with s and α from the Raković test A_K^s W ⊆ α W (for a box,
//!   α(s) = max_i Σ_l |A_K^s|_il w̄_l / w̄_i), (1 − α)^{-1} F_s, F_s = ⊕_{i<s} A_K^i W, is an
//!   outer approximation, used only through its support function
//!   h(c) = (1 − α)^{-1} Σ_{i<s} h_W((A_K^i)ᵀ c), h_W(d) = |d|ᵀ w̄ (eq. 18 with β = α).
//! - Tightening (eqs. 15–17): state rows (airspeed, altitude, heading, each ± the guidance
//!   reference) by h(±e_j), input rows by h(±Kᵀ e_j).
//! - Nominal problem (eqs. 19–20): minimise
//!   Σ_{i<N} [(z_i − x^t_i)ᵀQ(z_i − x^t_i) + (v_i − u^t_i)ᵀR(v_i − u^t_i)] plus the terminal
//!   cost (z_N − x^t_N)ᵀP(z_N − x^t_N), subject to z_{i+1} = A z_i + B v_i, z_i ∈ Z
//!   (i = 1..N) and v_i ∈ V. The target x^t, u^t is the nonlinear trim of the reference (its
//!   climb and turn rates) so that the cost vanishes on a flyable reference.
//! - Terminal set: Z_N = Z (the tightened state constraints also hold at step N) with the LQR
//!   cost-to-go P as terminal cost. This is a simplification: Z_N is not a control-invariant
//!   set, so recursive feasibility is not guaranteed. Adding K(z_N − x^t_N) + u^t_N ∈ V made
//!   the problem infeasible at most turn entries, so we dropped it. Infeasible steps use a
//!   fallback law (LQR on the error to the target, clamped at the band) and are counted.
//! - Solver (default, [`TubeMpcConfig::solver`]): the dual active-set method of
//!   [`vigna_qp::DenseQp`] on the condensed form. The nominal dynamics are eliminated,
//!   `z_i = A^i z_0 + Σ_{j<i} A^{i−1−j} B v_j`, so the QP has the N·NU inputs as variables,
//!   the input band as simple bounds and the tightened tracked-state rows (i = 1..N) as general
//!   rows `Γ_j v` whose bounds move with the references and the free response `A^i z_0`. Its
//!   Hessian `ΓᵀQ̄Γ + R̄` (Q̄ = blkdiag(Q, …, Q, P)) is constant: factored once; each step forms
//!   the linear term `ΓᵀQ̄(Φz_0 − x̄^t) − R̄ū^t` and the row bounds and starts from the last
//!   step's active set. On the iteration cap or numerical trouble the step is solved by clarabel
//!   (below) and counted as a fallback; dual unboundedness is an infeasible step, as before.
//! - Reference and fallback solver: clarabel on the sparse form (states and inputs as
//!   variables, the dynamics as equality rows). The matrices are built once; each step only `q` and `b` change, passed
//!   with `update_q`/`update_b` (presolve off, structural zeros kept, iterative refinement
//!   off: it tripled the solve time without changing v* beyond 1e-8 on our problem;
//!   equilibration off: it cost iterations, see [`TubeMpcConfig::equilibrate`]).
//! - The nominal state z runs alongside the plant (z⁺ = A z + B v*); when the measured error
//!   x − z leaves the tube in a constrained direction (model mismatch larger than W, sensor
//!   noise) z is reset to x and the reset counted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use vigna_qp::{ActiveSet, DenseQp, KktResiduals, QpError, QpSettings, QpSolver, kkt_residuals};

use crate::MpcError;
use crate::model::{LinIdx, LinearModel, NU, NX};

/// The three tracked (constrained) outputs, in this order.
pub const TRACKED: [usize; 3] = [LinIdx::V, LinIdx::H, LinIdx::PSI];

/// Tube-MPC design parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TubeMpcConfig {
    /// prediction horizon N (steps of the control period)
    pub horizon: usize,
    /// state weights Q (diagonal, linear state order of [`LinIdx`])
    pub q_diag: [f64; NX],
    /// input weights R (diagonal: throttle, elevator, aileron)
    pub r_diag: [f64; NU],
    /// state limits as a fraction of the reference scale (paper: ±10 %)
    pub state_bound_frac: f64,
    /// the scale the altitude limit refers to: the survey height above ground, m
    pub altitude_scale_m: f64,
    /// the scale the heading limit refers to, rad (π: ±10 % is ±18°)
    pub heading_scale_rad: f64,
    /// actuator limits as a fraction of each actuator's span about trim (paper: ±20 %)
    pub actuator_band_frac: f64,
    /// span the throttle band refers to (full travel 0..1)
    pub throttle_span: f64,
    /// span the surface bands refer to, rad (their trim is near zero, so we use the maximum
    /// deflection)
    pub surface_span_rad: f64,
    /// Raković test threshold: smallest s with A_K^s W ⊆ α W for α ≤ this
    pub alpha_max: f64,
    /// largest s tried
    pub max_s: usize,
    /// W from the turbulence: bound on the per-step change of the turbulence, in standard
    /// deviations of that change. The tube is a worst case: w̄ every step in the worst direction
    /// adds up linearly over M steps, while the real independent increments grow like √M, so a
    /// box of 3/√M standard deviations covers the 3σ envelope of the real turbulence over any
    /// window of M steps or more. The default 0.25 corresponds to M ≈ 144 steps (14 s, the
    /// time scale of the slowest closed-loop mode, spectral radius 0.986 per 0.1 s) and is the
    /// largest round value for which the throttle tube fits the ±20 % band. It is an
    /// equivalent bound, not a hard bound on the Gaussian turbulence: the closed-loop tests
    /// measure what actually happens.
    pub w_n_sigma: f64,
    /// W: linearisation margin (multiples of a nominal per-state scale)
    pub w_model_margin: f64,
    /// clarabel gap tolerances (absolute and relative)
    pub tol_gap: f64,
    /// clarabel feasibility tolerance
    pub tol_feas: f64,
    /// clarabel iteration limit
    pub max_iter: u32,
    /// clarabel iterative-refinement steps per KKT solve (0: off; clarabel's default is 10)
    pub refinement_max_iter: u32,
    /// clarabel's Ruiz equilibration of the QP data. Off by default: the sparse QP is already
    /// scaled by the weights, and without it clarabel needs fewer interior-point iterations
    /// on the benchmark survey (measured: 5.4 instead of 5.8 per step, with `tol_feas` 1e-7;
    /// unequilibrated, clarabel's residual test is on the raw data, so `tol_feas` went from
    /// 1e-6 to 1e-7 to keep the solutions at least as feasible as before).
    pub equilibrate: bool,
    /// The QP solver: the warm-started active-set method on the condensed problem (default,
    /// clarabel as its fallback) or clarabel alone.
    pub solver: QpSolver,
    /// Iteration cap of the active-set solver; past it the step falls back to clarabel.
    pub qp_max_iter: usize,
}

impl Default for TubeMpcConfig {
    fn default() -> Self {
        let mut q = [0.0; NX];
        q[LinIdx::V] = 1.0 / 0.2f64.powi(2);
        q[LinIdx::GAMMA] = 1.0 / 0.05f64.powi(2);
        q[LinIdx::ALPHA] = 1.0 / 0.1f64.powi(2);
        q[LinIdx::Q] = 1.0 / 0.5f64.powi(2);
        q[LinIdx::H] = 1.0 / 2.0f64.powi(2);
        q[LinIdx::PHI] = 1.0 / 0.06f64.powi(2);
        q[LinIdx::P] = 1.0 / 1.0f64.powi(2);
        q[LinIdx::PSI] = 1.0 / 0.06f64.powi(2);
        q[LinIdx::THR] = 1e-3;
        q[LinIdx::ELE] = 1e-3;
        q[LinIdx::AIL] = 1e-3;
        Self {
            horizon: 10,
            q_diag: q,
            r_diag: [
                1.0 / 0.1f64.powi(2),
                1.0 / 0.05f64.powi(2),
                1.0 / 0.05f64.powi(2),
            ],
            state_bound_frac: 0.1,
            altitude_scale_m: 150.0,
            heading_scale_rad: std::f64::consts::PI,
            actuator_band_frac: 0.2,
            throttle_span: 1.0,
            surface_span_rad: 25f64.to_radians(),
            alpha_max: 0.05,
            max_s: 2000,
            w_n_sigma: 0.25,
            w_model_margin: 0.02,
            tol_gap: 1e-4,
            tol_feas: 1e-7,
            max_iter: 60,
            refinement_max_iter: 0,
            equilibrate: false,
            solver: QpSolver::ActiveSet,
            qp_max_iter: 100,
        }
    }
}

impl TubeMpcConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.horizon == 0 || self.horizon > 200 {
            return Err(MpcError::BadConfig("horizon must be in 1..=200"));
        }
        if self.q_diag.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(MpcError::BadConfig(
                "q_diag must be finite and non-negative",
            ));
        }
        if self.r_diag.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(MpcError::BadConfig("r_diag must be finite and positive"));
        }
        let pos = [
            self.state_bound_frac,
            self.altitude_scale_m,
            self.heading_scale_rad,
            self.actuator_band_frac,
            self.throttle_span,
            self.surface_span_rad,
            self.tol_gap,
            self.tol_feas,
        ];
        if pos.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(MpcError::BadConfig(
                "bounds, scales and tolerances must be positive",
            ));
        }
        if !(self.alpha_max > 0.0 && self.alpha_max < 1.0) {
            return Err(MpcError::BadConfig("alpha_max must be in (0, 1)"));
        }
        if !(self.w_n_sigma.is_finite() && self.w_n_sigma >= 0.0) {
            return Err(MpcError::BadConfig("w_n_sigma"));
        }
        if !(self.w_model_margin.is_finite() && self.w_model_margin >= 0.0) {
            return Err(MpcError::BadConfig("w_model_margin"));
        }
        if self.qp_max_iter == 0 {
            return Err(MpcError::BadConfig("qp_max_iter must be positive"));
        }
        Ok(())
    }

    /// Half-widths of the state constraints of the tracked outputs (airspeed, altitude,
    /// heading) about the guidance reference, for a reference airspeed.
    pub fn state_bounds(&self, airspeed_ref: f64) -> [f64; 3] {
        [
            self.state_bound_frac * airspeed_ref,
            self.state_bound_frac * self.altitude_scale_m,
            self.state_bound_frac * self.heading_scale_rad,
        ]
    }

    /// Half-widths of the actuator bands about trim (throttle, elevator, aileron).
    pub fn input_bands(&self) -> [f64; 3] {
        [
            self.actuator_band_frac * self.throttle_span,
            self.actuator_band_frac * self.surface_span_rad,
            self.actuator_band_frac * self.surface_span_rad,
        ]
    }
}

/// Offline tube figures, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TubeFigures {
    /// s of the Raković test
    pub s: usize,
    /// α of the Raković test (A_K^s W ⊆ α W)
    pub alpha: f64,
    /// spectral radius of A_K
    pub spectral_radius: f64,
    /// disturbance box w̄ (linear state order)
    pub w_box: Vec<f64>,
    /// original state half-widths (airspeed m/s, altitude m, heading rad)
    pub state_bounds: [f64; 3],
    /// tube support plus measurement-noise bound in those directions (the tightening)
    pub state_tightening: [f64; 3],
    /// tightened half-widths used by the nominal MPC
    pub state_bounds_tightened: [f64; 3],
    /// actuator half-bands (throttle, elevator rad, aileron rad)
    pub input_bands: [f64; 3],
    /// tightening: K times the tube
    pub input_tightening: [f64; 3],
    /// |K| times the noise box
    pub input_noise_allowance: [f64; 3],
    /// whether that allowance is part of `input_tightening` (see [`TubeDesign::new`])
    pub input_noise_tightened: [bool; 3],
    pub input_bands_tightened: [f64; 3],
    /// support of the outer mRPI approximation along every state axis (its bounding box)
    pub tube_box: Vec<f64>,
    /// measurement-noise box n̄ (linear state order)
    pub noise_box: Vec<f64>,
    /// Riccati iterations to convergence
    pub riccati_iterations: usize,
}

/// The offline part: K, P, and the tube.
#[derive(Debug, Clone)]
pub struct TubeDesign {
    pub model: LinearModel,
    pub k: DMatrix<f64>,
    pub p: DMatrix<f64>,
    pub a_k: DMatrix<f64>,
    pub figures: TubeFigures,
}

/// Discrete LQR: iterate the Riccati equation to convergence. Returns (K, P, iterations) with
/// u = K x (so A + BK is the closed loop).
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>, usize), MpcError> {
    let mut p = q.clone();
    for it in 1..=100_000 {
        let bt_p = b.transpose() * &p;
        let s = r + &bt_p * b;
        let Some(s_inv) = s.clone().try_inverse() else {
            return Err(MpcError::Riccati("R + BᵀPB is singular"));
        };
        let k = -(&s_inv * &bt_p * a);
        let a_k = a + b * &k;
        // Joseph-like stabilised form: P = Q + KᵀRK + A_Kᵀ P A_K
        let p_next = q + k.transpose() * r * &k + a_k.transpose() * &p * &a_k;
        let p_next = (&p_next + p_next.transpose()) * 0.5;
        let diff = (&p_next - &p).abs().max();
        let scale = p_next.abs().max().max(1.0);
        if !diff.is_finite() {
            return Err(MpcError::Riccati("Riccati iteration diverged"));
        }
        p = p_next;
        if diff < 1e-11 * scale {
            let bt_p = b.transpose() * &p;
            let s = r + &bt_p * b;
            let s_inv = s
                .try_inverse()
                .ok_or(MpcError::Riccati("R + BᵀPB is singular"))?;
            let k = -(s_inv * bt_p * a);
            return Ok((k, p, it));
        }
    }
    Err(MpcError::Riccati("Riccati iteration did not converge"))
}

fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max)
}

impl TubeDesign {
    /// Offline design: LQR gain and terminal cost, Raković s and α, tightened bounds.
    ///
    /// `noise_box` n̄ bounds the measurement error of each linear state: the controller sees
    /// x + n, so the tracked states are tightened by n̄ as well. The feedback also acts on the
    /// noise (|K| n̄ in the input directions, `input_noise_allowance`); that part is taken out
    /// of an actuator band only where at least a third of the band remains afterwards
    /// (`input_noise_tightened`). With the ±20 % throttle band it would leave no room for the
    /// nominal throttle, so there the controller relies on its clamp at the band and counts
    /// every step where the law demanded more.
    pub fn new(
        model: &LinearModel,
        w_box: &[f64; NX],
        noise_box: &[f64; NX],
        cfg: &TubeMpcConfig,
    ) -> Result<Self, MpcError> {
        cfg.validate()?;
        if w_box.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(MpcError::BadConfig(
                "every entry of the disturbance box must be positive",
            ));
        }
        if noise_box.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(MpcError::BadConfig(
                "the noise box must be finite and non-negative",
            ));
        }
        let q = DMatrix::from_diagonal(&DVector::from_row_slice(&cfg.q_diag));
        let r = DMatrix::from_diagonal(&DVector::from_row_slice(&cfg.r_diag));
        let (k, p, iters) = dlqr(&model.a, &model.b, &q, &r)?;
        let a_k = &model.a + &model.b * &k;
        let rho = spectral_radius(&a_k);
        if rho.is_nan() || rho >= 1.0 {
            return Err(MpcError::NotStabilising(rho));
        }
        let w = DVector::from_row_slice(w_box);
        // support sums along every state axis and along the rows of K
        let mut box_sum = [0.0; NX];
        let mut in_sum = [0.0; NU];
        let mut m = DMatrix::<f64>::identity(NX, NX);
        let mut found = None;
        for s in 0..=cfg.max_s {
            if s >= 1 {
                // α(s) = max_i h_W((A_K^s)ᵀ e_i) / w̄_i
                let mut alpha: f64 = 0.0;
                for i in 0..NX {
                    let h: f64 = (0..NX).map(|l| m[(i, l)].abs() * w[l]).sum();
                    alpha = alpha.max(h / w[i]);
                }
                if alpha <= cfg.alpha_max {
                    found = Some((s, alpha));
                    break;
                }
            }
            for (i, bs) in box_sum.iter_mut().enumerate() {
                *bs += (0..NX).map(|l| m[(i, l)].abs() * w[l]).sum::<f64>();
            }
            let km = &k * &m;
            for (j, is) in in_sum.iter_mut().enumerate() {
                *is += (0..NX).map(|l| km[(j, l)].abs() * w[l]).sum::<f64>();
            }
            m = &a_k * m;
        }
        let Some((s, alpha)) = found else {
            return Err(MpcError::RakovicNotFound(cfg.max_s));
        };
        let inv = 1.0 / (1.0 - alpha);
        let tube_box: Vec<f64> = box_sum.iter().map(|v| v * inv).collect();
        let state_bounds = cfg.state_bounds(model.trim.airspeed);
        let mut state_tightening = [0.0; 3];
        let mut state_bounds_tightened = [0.0; 3];
        for (j, &idx) in TRACKED.iter().enumerate() {
            state_tightening[j] = tube_box[idx] + noise_box[idx];
            state_bounds_tightened[j] = state_bounds[j] - state_tightening[j];
            if state_bounds_tightened[j] <= 0.0 {
                return Err(MpcError::TubeTooLarge {
                    what: ["airspeed", "altitude", "heading"][j],
                    bound: state_bounds[j],
                    tube: state_tightening[j],
                });
            }
        }
        let input_bands = cfg.input_bands();
        let mut input_tightening = [0.0; 3];
        let mut input_bands_tightened = [0.0; 3];
        let mut input_noise_allowance = [0.0; 3];
        let mut input_noise_tightened = [false; 3];
        for j in 0..NU {
            input_noise_allowance[j] = (0..NX).map(|l| k[(j, l)].abs() * noise_box[l]).sum();
            input_tightening[j] = in_sum[j] * inv;
            if input_bands[j] - input_tightening[j] - input_noise_allowance[j]
                >= input_bands[j] / 3.0
            {
                input_tightening[j] += input_noise_allowance[j];
                input_noise_tightened[j] = true;
            }
            input_bands_tightened[j] = input_bands[j] - input_tightening[j];
            if input_bands_tightened[j] <= 0.0 {
                return Err(MpcError::TubeTooLarge {
                    what: ["throttle", "elevator", "aileron"][j],
                    bound: input_bands[j],
                    tube: input_tightening[j],
                });
            }
        }
        Ok(Self {
            model: model.clone(),
            k,
            p,
            a_k,
            figures: TubeFigures {
                s,
                alpha,
                spectral_radius: rho,
                w_box: w_box.to_vec(),
                state_bounds,
                state_tightening,
                state_bounds_tightened,
                input_bands,
                input_tightening,
                input_noise_allowance,
                input_noise_tightened,
                input_bands_tightened,
                tube_box,
                noise_box: noise_box.to_vec(),
                riccati_iterations: iters,
            },
        })
    }
}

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
    cond: Option<Box<CondensedTube>>,
    /// Steps the active-set solver handed to clarabel.
    fallbacks: u64,
    /// The last solution came from the active-set solver.
    last_active_set: bool,
    n: usize,
    a: DMatrix<f64>,
    q_diag: [f64; NX],
    r_diag: [f64; NU],
    p: DMatrix<f64>,
    zb: [f64; 3],
    solver: DefaultSolver<f64>,
    q_buf: Vec<f64>,
    b_buf: Vec<f64>,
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

/// The condensed nominal problem of the active-set path.
#[derive(Debug, Clone)]
struct CondensedTube {
    qp: DenseQp,
    hess: DMatrix<f64>,
    rows: DMatrix<f64>,
    /// Φ: stacked A^i (i = 1..N), (N·NX) × NX
    phi: DMatrix<f64>,
    /// ΓᵀQ̄, (N·NU) × (N·NX)
    gtq: DMatrix<f64>,
    free: Vec<f64>,
    err: Vec<f64>,
    f: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    warm: ActiveSet,
}

impl CondensedTube {
    fn new(design: &TubeDesign, cfg: &TubeMpcConfig) -> Result<Self, MpcError> {
        let n = cfg.horizon;
        let a = &design.model.a;
        let b = &design.model.b;
        let (nv, nz) = (NU * n, NX * n);
        let mut apow = vec![DMatrix::<f64>::identity(NX, NX)];
        for k in 1..=n {
            apow.push(a * &apow[k - 1]);
        }
        let mut phi = DMatrix::<f64>::zeros(nz, NX);
        let mut gamma = DMatrix::<f64>::zeros(nz, nv);
        for i in 1..=n {
            phi.view_mut(((i - 1) * NX, 0), (NX, NX))
                .copy_from(&apow[i]);
            for j in 0..i {
                let blk = &apow[i - 1 - j] * b;
                gamma
                    .view_mut(((i - 1) * NX, j * NU), (NX, NU))
                    .copy_from(&blk);
            }
        }
        let mut qbar = DMatrix::<f64>::zeros(nz, nz);
        for i in 0..n {
            if i + 1 == n {
                let p = 0.5 * (&design.p + design.p.transpose());
                qbar.view_mut((i * NX, i * NX), (NX, NX)).copy_from(&p);
            } else {
                for s in 0..NX {
                    qbar[(i * NX + s, i * NX + s)] = cfg.q_diag[s];
                }
            }
        }
        let gtq = gamma.transpose() * &qbar;
        let mut hess = &gtq * &gamma;
        for i in 0..n {
            for m in 0..NU {
                hess[(i * NU + m, i * NU + m)] += cfg.r_diag[m];
            }
        }
        let hess = 0.5 * (&hess + hess.transpose());
        let mut rows = DMatrix::<f64>::zeros(3 * n, nv);
        for i in 1..=n {
            for (j, &idx) in TRACKED.iter().enumerate() {
                let r = 3 * (i - 1) + j;
                for c in 0..nv {
                    rows[(r, c)] = gamma[((i - 1) * NX + idx, c)];
                }
            }
        }
        let settings = QpSettings {
            max_iter: cfg.qp_max_iter,
            ..QpSettings::default()
        };
        let qp = DenseQp::new(&hess, &rows, settings)
            .map_err(|e| MpcError::Solver(format!("active-set QP: {e}")))?;
        let vb = design.figures.input_bands_tightened;
        let nr = nv + 3 * n;
        let mut lower = vec![f64::NEG_INFINITY; nr];
        let mut upper = vec![f64::INFINITY; nr];
        for c in 0..nv {
            lower[c] = -vb[c % NU];
            upper[c] = vb[c % NU];
        }
        Ok(Self {
            qp,
            hess,
            rows,
            phi,
            gtq,
            free: vec![0.0; nz],
            err: vec![0.0; nz],
            f: vec![0.0; nv],
            lower,
            upper,
            warm: ActiveSet::with_capacity(nv + 1),
        })
    }
}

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

impl NominalMpc {
    /// Build the sparse QP (eqs. 19–20) and its clarabel solver.
    pub fn new(design: &TubeDesign, cfg: &TubeMpcConfig) -> Result<Self, MpcError> {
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
        let q0 = vec![0.0; n_vars];
        let mut b0 = vec![0.0; n_rows];
        for r in 0..3 * n {
            b0[n_eq + 2 * r] = zb[r % 3];
            b0[n_eq + 2 * r + 1] = zb[r % 3];
        }
        for c in 0..nv {
            b0[n_eq + n_state_rows + 2 * c] = vb[c % NU];
            b0[n_eq + n_state_rows + 2 * c + 1] = vb[c % NU];
        }
        let settings: DefaultSettings<f64> = DefaultSettingsBuilder::default()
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
            .map_err(|_| MpcError::BadConfig("clarabel settings"))?;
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

    fn check(&self, z0: &[f64; NX], t: &Targets) -> Result<(), MpcError> {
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

    /// The clarabel path (reference, and the active-set solver's fallback): update `q` and `b`
    /// only.
    fn solve_clarabel(&mut self, z0: &[f64; NX], t: &Targets) -> Result<SolveOutcome, MpcError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Airframe, linearise, trim};
    use crate::wind::{WindConfig, disturbance_box};

    fn design() -> TubeDesign {
        let af = Airframe::mh900();
        let t = trim(&af, 12.0).expect("trim");
        let lm = linearise(&af, &t, 0.1).expect("lin");
        let cfg = TubeMpcConfig::default();
        let w = disturbance_box(
            &WindConfig::default(),
            12.0,
            0.1,
            cfg.w_n_sigma,
            cfg.w_model_margin,
        )
        .expect("w");
        TubeDesign::new(&lm, &w, &[0.0; NX], &cfg).expect("design")
    }

    #[test]
    fn lqr_matches_scalar_riccati() {
        // x+ = a x + b u, cost q x² + r u²: P solves P = q + a²P − a²b²P²/(r + b²P)
        let (a, b, q, r) = (1.2, 0.5, 1.0, 2.0);
        let (k, p, _) = dlqr(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .expect("lqr");
        let p = p[(0, 0)];
        // closed form of the scalar DARE: b²P² + (r − a²r − q b²)P − q r = 0
        let (aa, bb, cc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let p_exact = (-bb + (bb * bb - 4.0 * aa * cc).sqrt()) / (2.0 * aa);
        assert!((p - p_exact).abs() < 1e-8, "{p} vs {p_exact}");
        assert!((k[(0, 0)] + a * b * p / (r + b * b * p)).abs() < 1e-9);
    }

    #[test]
    fn tube_design_is_consistent() {
        let d = design();
        let f = &d.figures;
        assert!(f.spectral_radius < 1.0);
        assert!(f.alpha <= 0.05 && f.s >= 1);
        // the Raković condition really holds: A_K^s W ⊆ α W, checked on every vertex direction
        let mut m = DMatrix::<f64>::identity(NX, NX);
        for _ in 0..f.s {
            m = &d.a_k * m;
        }
        for i in 0..NX {
            let h: f64 = (0..NX).map(|l| m[(i, l)].abs() * f.w_box[l]).sum();
            assert!(h <= f.alpha * f.w_box[i] * (1.0 + 1e-12));
        }
        // tightening is positive and leaves room
        for j in 0..3 {
            assert!(f.state_tightening[j] > 0.0);
            assert!(
                f.state_bounds_tightened[j] > 0.2 * f.state_bounds[j],
                "{f:?}"
            );
            assert!(f.input_tightening[j] > 0.0);
            assert!(f.input_bands_tightened[j] > 0.0);
        }
    }

    #[test]
    fn tube_contains_simulated_error_trajectories() {
        // e+ = A_K e + w with w on the vertices of W (the worst case for a box): every
        // component stays inside the tube's bounding box
        let d = design();
        let f = &d.figures;
        let w = DVector::from_row_slice(&f.w_box);
        let mut rng_state: u64 = 12345;
        let mut e = DVector::<f64>::zeros(NX);
        let mut max_ratio: f64 = 0.0;
        for _ in 0..5000 {
            let mut wk = w.clone();
            for i in 0..NX {
                rng_state = rng_state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                if (rng_state >> 33) & 1 == 1 {
                    wk[i] = -wk[i];
                }
            }
            e = &d.a_k * e + wk;
            for i in 0..NX {
                max_ratio = max_ratio.max(e[i].abs() / f.tube_box[i]);
            }
        }
        assert!(max_ratio <= 1.0, "{max_ratio}");
        // and the support is not absurdly loose: random vertices reach a good part of it
        assert!(max_ratio > 0.2, "{max_ratio}");
    }

    #[test]
    fn nominal_mpc_tracks_a_heading_step_within_bounds() {
        let d = design();
        let cfg = TubeMpcConfig::default();
        let mut mpc = NominalMpc::new(&d, &cfg).expect("mpc");
        let n = mpc.horizon();
        // the nominal system starts 0.2 rad right of the reference heading
        let mut z = [0.0; NX];
        z[LinIdx::PSI] = 0.2;
        let targets = Targets {
            x: vec![[0.0; NX]; n + 1],
            u: vec![[0.0; NU]; n + 1],
            r: vec![[0.0; 3]; n + 1],
        };
        for _ in 0..100 {
            let out = mpc.solve(&z, &targets).expect("solve");
            let SolveOutcome::Solved { v0, .. } = out else {
                panic!("{out:?}");
            };
            for j in 0..NU {
                assert!(v0[j].abs() <= d.figures.input_bands_tightened[j] + 1e-6);
            }
            let zn = &d.model.a * DVector::from_row_slice(&z)
                + &d.model.b * DVector::from_row_slice(&v0);
            for i in 0..NX {
                z[i] = zn[i];
            }
            assert!(z[LinIdx::PSI].abs() <= d.figures.state_bounds_tightened[2] + 1e-6);
        }
        assert!(z[LinIdx::PSI].abs() < 0.01, "{}", z[LinIdx::PSI]);
        // bad targets are errors, not panics
        let bad = Targets {
            x: vec![],
            u: vec![],
            r: vec![],
        };
        assert!(mpc.solve(&z, &bad).is_err());
        let mut zz = z;
        zz[0] = f64::NAN;
        assert!(mpc.solve(&zz, &targets).is_err());
    }

    #[test]
    fn active_set_matches_clarabel_on_random_nominal_problems() {
        // random nominal states and targets, from gentle to saturating: the same verdict and
        // the same optimum as clarabel at 1e-10 (objective of the condensed QP within 1e-7
        // relative, first input within 1e-4 of its band's width), and a KKT certificate
        // ≤ 1e-9 on every active-set solve
        use rand::{Rng, SeedableRng};
        let d = design();
        let cfg = TubeMpcConfig::default();
        let mut fast = NominalMpc::new(&d, &cfg).expect("active set");
        let mut reference = NominalMpc::new(
            &d,
            &TubeMpcConfig {
                solver: QpSolver::Clarabel,
                tol_gap: 1e-10,
                tol_feas: 1e-10,
                max_iter: 400,
                ..cfg.clone()
            },
        )
        .expect("clarabel");
        let n = fast.horizon();
        let vb = d.figures.input_bands_tightened;
        let zb = d.figures.state_bounds_tightened;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut solved, mut active, mut infeasible) = (0, 0, 0);
        for case in 0..300 {
            let scale: f64 = rng.random_range(0.05..1.5);
            let mut z = [0.0; NX];
            z[LinIdx::V] = scale * rng.random_range(-1.0..1.0) * zb[0];
            z[LinIdx::H] = scale * rng.random_range(-1.0..1.0) * zb[1];
            z[LinIdx::PSI] = scale * rng.random_range(-1.0..1.0) * zb[2];
            z[LinIdx::GAMMA] = scale * rng.random_range(-0.05..0.05);
            z[LinIdx::PHI] = scale * rng.random_range(-0.3..0.3);
            z[LinIdx::Q] = scale * rng.random_range(-0.2..0.2);
            let rate = rng.random_range(-0.2..0.2);
            let climb = rng.random_range(-1.0..1.0);
            let mut t = Targets {
                x: vec![[0.0; NX]; n + 1],
                u: vec![[0.0; NU]; n + 1],
                r: vec![[0.0; 3]; n + 1],
            };
            for i in 0..=n {
                let ti = i as f64 * 0.1;
                t.x[i][LinIdx::PSI] = rate * ti;
                t.x[i][LinIdx::H] = climb * ti;
                t.r[i] = [0.0, climb * ti, rate * ti];
                for j in 0..NU {
                    t.u[i][j] = 0.5 * vb[j] * (rate / 0.2);
                }
            }
            let a = fast.solve(&z, &t).expect("solve");
            let b = reference.solve(&z, &t).expect("solve");
            match (a, b) {
                (
                    SolveOutcome::Solved {
                        v0,
                        fallback,
                        active: na,
                        ..
                    },
                    SolveOutcome::Solved { v0: w0, .. },
                ) => {
                    assert!(!fallback, "case {case}");
                    let c = fast.cond.as_ref().expect("condensed");
                    let k = fast.certificate().expect("certificate");
                    assert!(k.max() <= 1e-9, "case {case}: {k:?}");
                    // the condensed objective at clarabel's inputs
                    let x = &reference.solver.solution.x;
                    let obj = |v: &[f64]| -> f64 {
                        let hv = &c.hess * DVector::from_row_slice(v);
                        (0..v.len())
                            .map(|i| 0.5 * v[i] * hv[i] + c.f[i] * v[i])
                            .sum()
                    };
                    let (oa, ob) = (obj(c.qp.x()), obj(&x[..NU * n]));
                    assert!(
                        (oa - ob).abs() <= 1e-7 * oa.abs().max(1.0),
                        "case {case}: objective {oa} vs {ob}"
                    );
                    for j in 0..NU {
                        assert!(
                            (v0[j] - w0[j]).abs() <= 1e-4 * 2.0 * vb[j],
                            "case {case} input {j}: {} vs {}",
                            v0[j],
                            w0[j]
                        );
                    }
                    solved += 1;
                    active += usize::from(na > 0);
                }
                (SolveOutcome::Failed(_), SolveOutcome::Failed(_)) => infeasible += 1,
                (a, b) => panic!("case {case}: active set {a:?}, clarabel {b:?}"),
            }
        }
        println!("solved {solved} active {active} infeasible {infeasible}");
        assert!(
            solved > 150 && active > 30 && active < solved && infeasible > 0,
            "{solved} {active} {infeasible}"
        );
    }

    #[test]
    fn infeasible_start_is_reported_not_panicking() {
        let d = design();
        let cfg = TubeMpcConfig::default();
        let mut mpc = NominalMpc::new(&d, &cfg).expect("mpc");
        let n = mpc.horizon();
        let mut z = [0.0; NX];
        z[LinIdx::H] = 100.0; // far outside the ±15 m altitude band
        let targets = Targets {
            x: vec![[0.0; NX]; n + 1],
            u: vec![[0.0; NU]; n + 1],
            r: vec![[0.0; 3]; n + 1],
        };
        let out = mpc.solve(&z, &targets).expect("solve");
        assert!(matches!(out, SolveOutcome::Failed(_)), "{out:?}");
    }
}
