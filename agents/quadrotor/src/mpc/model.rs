//! The prediction model: the hover linearisation, its zero-order-hold discretisation (eq. 8)
//! and the terminal weight from the discrete algebraic Riccati equation (eq. 9).

use nalgebra::{DMatrix, SMatrix};

use crate::error::QuadError;
use crate::model::{G, QuadAirframe, idx};

/// 12 × 12 matrix.
pub type Mat12 = SMatrix<f64, 12, 12>;
/// 12 × 4 matrix.
pub type Mat12x4 = SMatrix<f64, 12, 4>;
/// 4 × 12 matrix.
pub type Mat4x12 = SMatrix<f64, 4, 12>;

/// d: acceleration disturbance on the three velocity states).
#[derive(Debug, Clone, PartialEq)]
pub struct HoverLinearModel {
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
pub fn hover_linearisation(af: &QuadAirframe, psi0: f64) -> (Mat12, Mat12x4) {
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
pub fn discretise(a_c: &Mat12, b_c: &Mat12x4, dt: f64) -> HoverLinearModel {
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
    HoverLinearModel { a, b, e, dt_s: dt }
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
