//! A KKT certificate for a claimed solution `(x, λ)` of the QP
//! `min ½xᵀHx + fᵀx` s.t. `l ≤ Cx ≤ u`, `C = [I; A]`, in this crate's sign convention
//! (λᵢ ≥ 0 pushes against the upper bound, λᵢ ≤ 0 against the lower one).
//!
//! Each residual is scaled so that 1e-9 means "correct to about nine digits":
//! - stationarity: `‖Hx + f + Cᵀλ‖∞ / max(1, ‖Hx‖∞, ‖f‖∞, ‖Cᵀλ‖∞)`;
//! - primal feasibility: `maxᵢ max(Cxᵢ − uᵢ, lᵢ − Cxᵢ, 0) / max(1, |bound|)`;
//! - dual signs: the largest multiplier pushing against an infinite bound, over
//!   `max(1, ‖λ‖∞)`;
//! - complementarity: `maxᵢ λᵢ⁺ (uᵢ − Cxᵢ) + λᵢ⁻ (Cxᵢ − lᵢ)` (in absolute value), over
//!   `max(1, ‖λ‖∞) · max(1, |bound|)`.

use nalgebra::DMatrix;
use serde::Serialize;

/// The four scaled residuals of a KKT check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KktResiduals {
    /// Stationarity of the Lagrangian.
    pub stationarity: f64,
    /// Bound violation.
    pub primal: f64,
    /// Multipliers of the wrong sign (pushing against an infinite bound).
    pub dual_sign: f64,
    /// Complementary slackness.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the four.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual_sign)
            .max(self.complementarity)
    }
}

/// Check `(x, λ)` against the QP `(h, f, a, lower, upper)` (bounds: n variable bounds, then
/// the m rows of `a`). Mismatched sizes or non-finite values give infinite residuals.
pub fn kkt_residuals(
    h: &DMatrix<f64>,
    f: &[f64],
    a: &DMatrix<f64>,
    lower: &[f64],
    upper: &[f64],
    x: &[f64],
    lambda: &[f64],
) -> KktResiduals {
    let n = h.nrows();
    let m = a.nrows();
    let nr = n + m;
    let bad = KktResiduals {
        stationarity: f64::INFINITY,
        primal: f64::INFINITY,
        dual_sign: f64::INFINITY,
        complementarity: f64::INFINITY,
    };
    if h.ncols() != n
        || (m > 0 && a.ncols() != n)
        || f.len() != n
        || x.len() != n
        || lower.len() != nr
        || upper.len() != nr
        || lambda.len() != nr
        || !x.iter().chain(lambda).all(|v| v.is_finite())
    {
        return bad;
    }
    let cx: Vec<f64> = (0..nr)
        .map(|i| {
            if i < n {
                x[i]
            } else {
                (0..n).map(|c| a[(i - n, c)] * x[c]).sum()
            }
        })
        .collect();
    let mut hx_max: f64 = 0.0;
    let mut ctl_max: f64 = 0.0;
    let mut st: f64 = 0.0;
    for r in 0..n {
        let hx: f64 = (0..n).map(|c| h[(r, c)] * x[c]).sum();
        let ctl: f64 = lambda[r] + (0..m).map(|j| a[(j, r)] * lambda[n + j]).sum::<f64>();
        hx_max = hx_max.max(hx.abs());
        ctl_max = ctl_max.max(ctl.abs());
        st = st.max((hx + f[r] + ctl).abs());
    }
    let f_max = f.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let lam_scale = lambda.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let (mut pr, mut ds, mut cs): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for i in 0..nr {
        let (l, u, v, lam) = (lower[i], upper[i], cx[i], lambda[i]);
        if u.is_finite() {
            pr = pr.max((v - u) / u.abs().max(1.0));
        }
        if l.is_finite() {
            pr = pr.max((l - v) / l.abs().max(1.0));
        }
        if lam > 0.0 {
            if u.is_finite() {
                cs = cs.max(lam * (u - v).abs() / (lam_scale * u.abs().max(1.0)));
            } else {
                ds = ds.max(lam / lam_scale);
            }
        } else if lam < 0.0 {
            if l.is_finite() {
                cs = cs.max(-lam * (v - l).abs() / (lam_scale * l.abs().max(1.0)));
            } else {
                ds = ds.max(-lam / lam_scale);
            }
        }
    }
    KktResiduals {
        stationarity: st / hx_max.max(f_max).max(ctl_max).max(1.0),
        primal: pr.max(0.0),
        dual_sign: ds,
        complementarity: cs,
    }
}
