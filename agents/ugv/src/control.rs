//! Tracking control: the proportional steering law on a virtual wheel at the CoG (eqs. 24–26)
//! cascaded with the wheel-speed quadratic program (eqs. 27–33), solved with clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::{VehicleParams, wheel_state};

/// Gains of the steering law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SteeringGains {
    /// K_s of eq. 24 (rad per metre of lateral error).
    pub k_s: f64,
    /// K_θ of eq. 25 (curvature, 1/m, per radian of heading error).
    pub k_theta: f64,
    /// Largest virtual-wheel angle γ (rad).
    pub max_gamma: f64,
}

impl Default for SteeringGains {
    fn default() -> Self {
        Self {
            k_s: 1.2,
            k_theta: 1.6,
            max_gamma: 0.3,
        }
    }
}

/// The steering law's output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SteeringCommand {
    /// Virtual-wheel steering γ (rad), eq. 24.
    pub gamma: f64,
    /// Curvature command κ (1/m), eq. 25 plus the reference's feed-forward curvature.
    pub kappa: f64,
    /// Front axle angle (rad), eq. 26, clipped to the steering limit.
    pub delta_f: f64,
    /// Rear axle angle (rad, same sign convention as the front), eq. 26, clipped.
    pub delta_r: f64,
    /// The law asked for more steering than the vehicle has: a curvature beyond its largest,
    /// or an axle angle beyond the steering limit, before the clip.
    pub beyond_limit: bool,
}

/// Proportional steering law of eqs. 24–26.
///
/// `d_e` is the signed lateral error of the CoG (m, positive when the vehicle is left of the
/// path), `theta_e` the heading error θ − θ_ref (rad), `kappa_ff` the reference curvature
/// (1/m; 0 reproduces the paper's law exactly) and `direction` the sign of the travel speed
/// (−1 when reversing: the gains change sign so the error dynamics stay stable).
///
/// γ = −s K_s d_e (24), κ = κ_ff − s K_θ θ_e (25), and eq. 26:
/// δF = atan((a κ + sin γ)/cos γ), δR_paper = atan((b κ − sin γ)/cos γ); this crate's rear angle
/// is δR = −δR_paper (positive to the left, like the front).
pub fn steering_law(
    p: &VehicleParams,
    g: &SteeringGains,
    d_e: f64,
    theta_e: f64,
    kappa_ff: f64,
    direction: f64,
) -> SteeringCommand {
    steering_law_ff(p, g, d_e, theta_e, 0.0, kappa_ff, direction)
}

/// [`steering_law`] with a side-slip feed-forward as well: γ = β_ff − s K_s d_e (for references
/// that crab, e.g. from the DWA; 0 gives eq. 24).
pub fn steering_law_ff(
    p: &VehicleParams,
    g: &SteeringGains,
    d_e: f64,
    theta_e: f64,
    beta_ff: f64,
    kappa_ff: f64,
    direction: f64,
) -> SteeringCommand {
    let s = if direction < 0.0 { -1.0 } else { 1.0 };
    let fin = |x: f64| if x.is_finite() { x } else { 0.0 };
    let (d_e, theta_e, beta_ff, kappa_ff) = (fin(d_e), fin(theta_e), fin(beta_ff), fin(kappa_ff));
    let gamma = (beta_ff - s * g.k_s * d_e).clamp(-g.max_gamma, g.max_gamma);
    let kmax = p.max_curvature();
    let kappa_demand = kappa_ff - s * g.k_theta * theta_e;
    let kappa = kappa_demand.clamp(-kmax, kmax);
    let (sg, cg) = gamma.sin_cos();
    let delta_f = ((p.a * kappa + sg) / cg).atan();
    let delta_r_paper = ((p.b * kappa - sg) / cg).atan();
    let delta_r = -delta_r_paper;
    let tol = 1e-9;
    SteeringCommand {
        gamma,
        kappa,
        beyond_limit: kappa_demand.abs() > kmax * (1.0 + tol)
            || delta_f.abs() > p.max_steer + tol
            || delta_r.abs() > p.max_steer + tol,
        delta_f: delta_f.clamp(-p.max_steer, p.max_steer),
        delta_r: delta_r.clamp(-p.max_steer, p.max_steer),
    }
}

/// Errors of the wheel-speed QP.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WheelQpError {
    /// clarabel refused the problem data.
    #[error("clarabel setup failed: {0}")]
    Setup(String),
    /// The solver did not converge.
    #[error("wheel QP not solved: {0}")]
    NotSolved(String),
    /// A non-finite input.
    #[error("non-finite input to the wheel QP")]
    BadInput,
}

/// The wheel-speed QP's solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Ground speed of each wheel FL, FR, RL, RR (m/s).
    pub speeds: [f64; 4],
    /// Angular speed of each wheel (rad/s) = speed / wheel radius.
    pub omega: [f64; 4],
    /// Largest |row of A v| (eq. 33): the residual of the linearised no-slip constraints.
    pub slip_residual: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The demanded speed needed a wheel beyond its speed limit: the no-slip speeds of the
    /// demand were scaled down to it (the curvature kept, the speed not given).
    pub speed_limited: bool,
    /// `true` when eq. 31 (parallel axles) was used, `false` for eq. 32.
    pub parallel: bool,
}

/// The wheel-speed QP of eqs. 27–33, built once and updated each step.
///
/// Variables v = [vFl, vFr, vRl, vRr] (m/s). Cost (eq. 30) ‖αᵀv − β‖² with α, β from eq. 31
/// (parallel axles: α = 1, β = 4 v_des) or eq. 32 (α_ij = 1/r_ij, β = 4 Ω_des), plus a small
/// regulariser λ‖v − v_ns‖² towards the no-slip speeds of eq. 29 (the paper's cost has rank one;
/// the regulariser makes the minimiser unique without moving it off the constraint set).
/// Constraints: −ε ≤ A v ≤ ε with A from eq. 33 evaluated at the **actuated** wheel angles (the
/// paper writes the upper side only; a one-sided bound would let the slip grow without limit in
/// the other direction), and |v_ij| ≤ ω_max r_w.
pub struct WheelQp {
    params: VehicleParams,
    epsilon: f64,
    lambda: f64,
    solver: DefaultSolver<f64>,
    // per-step data buffers, reused (no allocation per solve)
    p_nz: Vec<f64>,
    q_buf: Vec<f64>,
    a_nz: Vec<f64>,
}

impl std::fmt::Debug for WheelQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WheelQp")
            .field("epsilon", &self.epsilon)
            .field("lambda", &self.lambda)
            .finish()
    }
}

/// eq. 33's A for wheel angles (FL, FR, RL, RR).
pub fn no_slip_matrix(angles: &[f64; 4]) -> [[f64; 4]; 4] {
    let [fl, fr, rl, rr] = *angles;
    [
        [fl.cos(), 0.0, -rl.cos(), 0.0],
        [0.0, fr.cos(), 0.0, -rr.cos()],
        [fl.sin(), -fr.sin(), 0.0, 0.0],
        [0.0, 0.0, rl.sin(), -rr.sin()],
    ]
}

/// max_k |(A v)_k| for eq. 33's A.
pub fn slip_residual(angles: &[f64; 4], v: &[f64; 4]) -> f64 {
    no_slip_matrix(angles)
        .iter()
        .map(|row| (0..4).map(|j| row[j] * v[j]).sum::<f64>().abs())
        .fold(0.0, f64::max)
}

// Column-major pattern of the 16×4 constraint matrix: rows 0..4 = A, 4..8 = −A, 8..12 = I,
// 12..16 = −I. Column j touches A's rows with a structural entry in column j.
const A_ROWS: [[usize; 2]; 4] = [[0, 2], [1, 2], [0, 3], [1, 3]];

fn constraint_matrix(a: &[[f64; 4]; 4]) -> CscMatrix<f64> {
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..4 {
        for &r in &A_ROWS[j] {
            rowval.push(r);
            nzval.push(a[r][j]);
        }
        for &r in &A_ROWS[j] {
            rowval.push(r + 4);
            nzval.push(-a[r][j]);
        }
        rowval.push(8 + j);
        nzval.push(1.0);
        rowval.push(12 + j);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    CscMatrix::new(16, 4, colptr, rowval, nzval)
}

/// The 24 non-zeros of [`constraint_matrix`], in its column-major order (no allocation).
fn constraint_values(a: &[[f64; 4]; 4], nz: &mut [f64]) {
    let mut k = 0;
    for (j, rows) in A_ROWS.iter().enumerate() {
        for &r in rows {
            nz[k] = a[r][j];
            k += 1;
        }
        for &r in rows {
            nz[k] = -a[r][j];
            k += 1;
        }
        nz[k] = 1.0;
        nz[k + 1] = -1.0;
        k += 2;
    }
}

/// The 10 non-zeros of the upper triangle of `2(ααᵀ + λI)`, column-major.
fn hessian_values(alpha: &[f64; 4], lambda: f64, nz: &mut [f64]) {
    let mut k = 0;
    for j in 0..4 {
        for i in 0..=j {
            let mut v = 2.0 * alpha[i] * alpha[j];
            if i == j {
                v += 2.0 * lambda;
            }
            nz[k] = v;
            k += 1;
        }
    }
}

fn hessian(alpha: &[f64; 4], lambda: f64) -> CscMatrix<f64> {
    // upper triangle, column-major: column j has rows 0..=j
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    for j in 0..4 {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    let mut nz = [0.0; 10];
    hessian_values(alpha, lambda, &mut nz);
    CscMatrix::new(4, 4, colptr, rowval, nz.to_vec())
}

fn settings() -> Result<DefaultSettings<f64>, WheelQpError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(50)
        // the constraint slack is ε = 1e-3, so 1e-7 accuracy is ample
        .tol_gap_abs(1e-7)
        .tol_gap_rel(1e-7)
        .tol_feas(1e-7)
        // clarabel's iterative refinement (on by default) re-solves every KKT system up to 10
        // times; on this 4-variable problem it took about a third of the solve time. Without
        // it the iteration count is unchanged and the speeds move by a median 5e-9 m/s (at
        // most 2e-3 m/s, in saturated cases where the cost is nearly flat along the wheel
        // limit), measured over a 400-point sweep of speeds and axle angles.
        .iterative_refinement_enable(false)
        .build()
        .map_err(|e| WheelQpError::Setup(e.to_string()))
}

impl WheelQp {
    /// Builds the solver once (slip tolerance ε, e.g. 1e-3).
    pub fn new(params: VehicleParams, epsilon: f64) -> Result<Self, WheelQpError> {
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(WheelQpError::BadInput);
        }
        let lambda = 1e-3;
        let a = no_slip_matrix(&[0.0; 4]);
        let p = hessian(&[1.0; 4], lambda);
        let q = vec![0.0; 4];
        let amat = constraint_matrix(&a);
        let vmax = params.max_wheel_linear_speed();
        let mut b = vec![epsilon; 8];
        b.extend([vmax; 8]);
        let cones = [NonnegativeConeT(16)];
        let solver = DefaultSolver::new(&p, &q, &amat, &b, &cones, settings()?)
            .map_err(|e| WheelQpError::Setup(format!("{e:?}")))?;
        Ok(Self {
            params,
            epsilon,
            lambda,
            solver,
            p_nz: vec![0.0; 10],
            q_buf: vec![0.0; 4],
            a_nz: vec![0.0; 24],
        })
    }

    /// The slip tolerance ε.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// Solves for the wheel speeds that realise CoG speed `v_des` (m/s) given the actuated axle
    /// angles `delta_f_act`, `delta_r_act` (rad).
    pub fn solve(
        &mut self,
        v_des: f64,
        delta_f_act: f64,
        delta_r_act: f64,
    ) -> Result<WheelSpeeds, WheelQpError> {
        if !(v_des.is_finite() && delta_f_act.is_finite() && delta_r_act.is_finite()) {
            return Err(WheelQpError::BadInput);
        }
        let p = &self.params;
        let vmax = p.max_wheel_linear_speed();
        let ws = wheel_state(p, v_des, delta_f_act, delta_r_act);
        let (alpha, beta) = if ws.parallel {
            ([1.0; 4], 4.0 * v_des) // eq. 31
        } else {
            let a = [
                1.0 / ws.icr_dist[0],
                1.0 / ws.icr_dist[1],
                1.0 / ws.icr_dist[2],
                1.0 / ws.icr_dist[3],
            ];
            // eq. 32 with Ω_des signed by the direction of travel
            (a, 4.0 * v_des / ws.cog_icr_dist)
        };
        // scale the no-slip target so no wheel exceeds its limit (keeps the curvature)
        let peak = ws.speeds.iter().fold(0.0f64, |m, s| m.max(s.abs()));
        let scale = if peak > vmax { vmax / peak } else { 1.0 };
        let beta = beta * scale;
        let target = ws.speeds.map(|s| s * scale);
        hessian_values(&alpha, self.lambda, &mut self.p_nz);
        for (i, q) in self.q_buf.iter_mut().enumerate() {
            *q = -2.0 * beta * alpha[i] - 2.0 * self.lambda * target[i];
        }
        constraint_values(&no_slip_matrix(&ws.angles), &mut self.a_nz);
        self.solver
            .update_P(&self.p_nz)
            .map_err(|e| WheelQpError::Setup(format!("{e:?}")))?;
        self.solver
            .update_q(&self.q_buf)
            .map_err(|e| WheelQpError::Setup(format!("{e:?}")))?;
        self.solver
            .update_A(&self.a_nz)
            .map_err(|e| WheelQpError::Setup(format!("{e:?}")))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            s => return Err(WheelQpError::NotSolved(format!("{s:?}"))),
        }
        let mut v = [0.0; 4];
        for (k, x) in sol.x.iter().take(4).enumerate() {
            v[k] = x.clamp(-vmax, vmax);
        }
        Ok(WheelSpeeds {
            speeds: v,
            omega: v.map(|s| s / p.wheel_radius),
            slip_residual: slip_residual(&ws.angles, &v),
            iterations: sol.iterations,
            parallel: ws.parallel,
            speed_limited: scale < 1.0 - 1e-9,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{curvature, side_slip};
    use proptest::prelude::*;

    #[test]
    fn steering_law_reproduces_gamma_and_kappa() {
        let p = VehicleParams::default();
        let g = SteeringGains::default();
        // pure lateral error: crab towards the path, no curvature
        let c = steering_law(&p, &g, 0.1, 0.0, 0.0, 1.0);
        assert!((c.gamma + 0.12).abs() < 1e-12);
        assert!((c.delta_f - c.delta_r).abs() < 1e-12);
        assert!((side_slip(&p, c.delta_f, c.delta_r) - c.gamma).abs() < 1e-12);
        // pure heading error: counter-phase, curvature −K_θ θ_e
        let c = steering_law(&p, &g, 0.0, 0.1, 0.0, 1.0);
        assert!((c.delta_f + c.delta_r).abs() < 1e-12);
        assert!((curvature(&p, c.delta_f, c.delta_r) + 0.16).abs() < 1e-9);
        // reversing flips the sign of the corrections
        let r = steering_law(&p, &g, 0.1, 0.0, 0.0, -1.0);
        assert!((r.gamma - 0.12).abs() < 1e-12);
    }

    #[test]
    fn steering_law_respects_limits() {
        let p = VehicleParams::default();
        let c = steering_law(&p, &SteeringGains::default(), 5.0, 3.0, 2.0, 1.0);
        assert!(c.delta_f.abs() <= p.max_steer + 1e-12);
        assert!(c.delta_r.abs() <= p.max_steer + 1e-12);
        let n = steering_law(&p, &SteeringGains::default(), f64::NAN, 0.0, 0.0, 1.0);
        assert_eq!(n.delta_f, 0.0);
    }

    #[test]
    fn qp_straight_gives_equal_speeds() {
        let p = VehicleParams::default();
        let mut qp = WheelQp::new(p, 1e-3).expect("qp");
        let s = qp.solve(1.0, 0.0, 0.0).expect("solve");
        assert!(s.parallel);
        for v in s.speeds {
            assert!((v - 1.0).abs() < 1e-3, "{:?}", s.speeds);
        }
        assert!(s.slip_residual <= 1e-3 + 1e-7);
    }

    #[test]
    fn qp_saturates_at_wheel_limit() {
        let p = VehicleParams::default();
        let mut qp = WheelQp::new(p, 1e-3).expect("qp");
        let d = p.max_steer;
        let s = qp.solve(3.0, d, -d).expect("solve");
        for o in s.omega {
            assert!(o.abs() <= p.max_wheel_speed + 1e-9);
        }
        // still turning: outer wheels faster than inner
        assert!(s.speeds[1] > s.speeds[0] + 0.1);
        assert!(s.slip_residual <= 1e-3 + 1e-7);
        assert!(qp.solve(f64::NAN, 0.0, 0.0).is_err());
        assert!(WheelQp::new(p, 0.0).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn qp_matches_no_slip_speeds(v in -1.2f64..1.2, df in -0.4f64..0.4, dr in -0.4f64..0.4) {
            let p = VehicleParams::default();
            let mut qp = WheelQp::new(p, 1e-3).expect("qp");
            let s = qp.solve(v, df, dr).expect("solve");
            let ws = wheel_state(&p, v, df, dr);
            prop_assert!(s.slip_residual <= 1e-3 + 1e-6);
            let peak = ws.speeds.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if peak <= p.max_wheel_linear_speed() {
                for k in 0..4 {
                    prop_assert!((s.speeds[k] - ws.speeds[k]).abs() < 5e-3,
                        "k {} qp {:?} ns {:?}", k, s.speeds, ws.speeds);
                }
            }
        }
    }
}
