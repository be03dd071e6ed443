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
//!
//! Files: `tube` (LQR, mRPI outer approximation, tightened sets: [`TubeDesign`]), `nominal`
//! (the online nominal problem, [`NominalMpc`]), `condensed` (its condensed form on the
//! active-set solver) and `clarabel` (its sparse form on clarabel).

use serde::{Deserialize, Serialize};

use vigna_qp::QpSolver;

use crate::MpcError;
use crate::model::{LinIdx, NU, NX};

mod clarabel;
mod condensed;
mod nominal;
mod tube;

pub use nominal::{NominalMpc, SolveOutcome, Targets};
pub use tube::{TubeDesign, TubeFigures, dlqr};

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

#[cfg(test)]
mod tests;
