//! The offline tube: the LQR gain K and terminal cost P, the Raković outer approximation of the
//! mRPI set (eq. 14) through its support function, and the tightened sets (eqs. 15–18).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::{TRACKED, TubeMpcConfig};
use crate::MpcError;
use crate::model::{NU, NX, TrimLinearModel};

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
    pub model: TrimLinearModel,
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

/// The disturbance box must be positive, the noise box finite and non-negative.
fn check_boxes(w_box: &[f64; NX], noise_box: &[f64; NX]) -> Result<(), MpcError> {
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
    Ok(())
}

/// The Raković test's outcome: s and α, and the support sums of Σ_{i<s} A_K^i W along every
/// state axis and along the rows of K.
struct Rakovic {
    s: usize,
    alpha: f64,
    box_sum: [f64; NX],
    in_sum: [f64; NU],
}

/// The smallest s ≤ `cfg.max_s` with A_K^s W ⊆ α W for α ≤ `cfg.alpha_max`, and the support
/// sums up to it.
fn rakovic(
    a_k: &DMatrix<f64>,
    k: &DMatrix<f64>,
    w_box: &[f64; NX],
    cfg: &TubeMpcConfig,
) -> Result<Rakovic, MpcError> {
    let w = DVector::from_row_slice(w_box);
    // support sums along every state axis and along the rows of K
    let mut box_sum = [0.0; NX];
    let mut in_sum = [0.0; NU];
    let mut m = DMatrix::<f64>::identity(NX, NX);
    for s in 0..=cfg.max_s {
        if s >= 1 {
            // α(s) = max_i h_W((A_K^s)ᵀ e_i) / w̄_i
            let mut alpha: f64 = 0.0;
            for i in 0..NX {
                let h: f64 = (0..NX).map(|l| m[(i, l)].abs() * w[l]).sum();
                alpha = alpha.max(h / w[i]);
            }
            if alpha <= cfg.alpha_max {
                return Ok(Rakovic {
                    s,
                    alpha,
                    box_sum,
                    in_sum,
                });
            }
        }
        for (i, bs) in box_sum.iter_mut().enumerate() {
            *bs += (0..NX).map(|l| m[(i, l)].abs() * w[l]).sum::<f64>();
        }
        let km = k * &m;
        for (j, is) in in_sum.iter_mut().enumerate() {
            *is += (0..NX).map(|l| km[(j, l)].abs() * w[l]).sum::<f64>();
        }
        m = a_k * m;
    }
    Err(MpcError::RakovicNotFound(cfg.max_s))
}

/// The tracked states' tightening (tube plus noise) and tightened half-widths.
fn tighten_states(
    tube_box: &[f64],
    noise_box: &[f64; NX],
    state_bounds: [f64; 3],
) -> Result<([f64; 3], [f64; 3]), MpcError> {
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
    Ok((state_tightening, state_bounds_tightened))
}

/// The actuator bands' tightening: K times the tube (`in_sum` scaled by `inv` = 1/(1 − α)),
/// plus |K| n̄ where a third of the band remains.
struct InputTightening {
    tightening: [f64; 3],
    bands_tightened: [f64; 3],
    noise_allowance: [f64; 3],
    noise_tightened: [bool; 3],
}

fn tighten_inputs(
    k: &DMatrix<f64>,
    in_sum: &[f64; NU],
    inv: f64,
    noise_box: &[f64; NX],
    input_bands: [f64; 3],
) -> Result<InputTightening, MpcError> {
    let mut input_tightening = [0.0; 3];
    let mut input_bands_tightened = [0.0; 3];
    let mut input_noise_allowance = [0.0; 3];
    let mut input_noise_tightened = [false; 3];
    for j in 0..NU {
        input_noise_allowance[j] = (0..NX).map(|l| k[(j, l)].abs() * noise_box[l]).sum();
        input_tightening[j] = in_sum[j] * inv;
        if input_bands[j] - input_tightening[j] - input_noise_allowance[j] >= input_bands[j] / 3.0 {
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
    Ok(InputTightening {
        tightening: input_tightening,
        bands_tightened: input_bands_tightened,
        noise_allowance: input_noise_allowance,
        noise_tightened: input_noise_tightened,
    })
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
        model: &TrimLinearModel,
        w_box: &[f64; NX],
        noise_box: &[f64; NX],
        cfg: &TubeMpcConfig,
    ) -> Result<Self, MpcError> {
        cfg.validate()?;
        check_boxes(w_box, noise_box)?;
        let q = DMatrix::from_diagonal(&DVector::from_row_slice(&cfg.q_diag));
        let r = DMatrix::from_diagonal(&DVector::from_row_slice(&cfg.r_diag));
        let (k, p, iters) = dlqr(&model.a, &model.b, &q, &r)?;
        let a_k = &model.a + &model.b * &k;
        let rho = spectral_radius(&a_k);
        if rho.is_nan() || rho >= 1.0 {
            return Err(MpcError::NotStabilising(rho));
        }
        let Rakovic {
            s,
            alpha,
            box_sum,
            in_sum,
        } = rakovic(&a_k, &k, w_box, cfg)?;
        let inv = 1.0 / (1.0 - alpha);
        let tube_box: Vec<f64> = box_sum.iter().map(|v| v * inv).collect();
        let state_bounds = cfg.state_bounds(model.trim.airspeed);
        let (state_tightening, state_bounds_tightened) =
            tighten_states(&tube_box, noise_box, state_bounds)?;
        let input_bands = cfg.input_bands();
        let inputs = tighten_inputs(&k, &in_sum, inv, noise_box, input_bands)?;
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
                input_tightening: inputs.tightening,
                input_noise_allowance: inputs.noise_allowance,
                input_noise_tightened: inputs.noise_tightened,
                input_bands_tightened: inputs.bands_tightened,
                tube_box,
                noise_box: noise_box.to_vec(),
                riccati_iterations: iters,
            },
        })
    }
}
