//! The condensed nominal problem on the warm-started dual active-set solver of `vigna_qp`: the
//! NU·N inputs as variables with the input band as simple bounds, the tightened tracked-state
//! rows `Γ_j v` as general rows whose bounds move with the free response `Φ z0`.

use nalgebra::DMatrix;
use vigna_qp::{ActiveSet, DenseQp, QpSettings};

use super::tube::TubeDesign;
use super::{TRACKED, TubeMpcConfig};
use crate::MpcError;
use crate::model::{NU, NX};

/// The condensed nominal problem of the active-set path.
#[derive(Debug, Clone)]
pub(super) struct CondensedTube {
    pub(super) qp: DenseQp,
    pub(super) hess: DMatrix<f64>,
    pub(super) rows: DMatrix<f64>,
    /// Φ: stacked A^i (i = 1..N), (N·NX) × NX
    pub(super) phi: DMatrix<f64>,
    /// ΓᵀQ̄, (N·NU) × (N·NX)
    pub(super) gtq: DMatrix<f64>,
    pub(super) free: Vec<f64>,
    pub(super) err: Vec<f64>,
    pub(super) f: Vec<f64>,
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    pub(super) warm: ActiveSet,
}

impl CondensedTube {
    pub(super) fn new(design: &TubeDesign, cfg: &TubeMpcConfig) -> Result<Self, MpcError> {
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
