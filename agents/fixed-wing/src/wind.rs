//! Wind: a configurable mean wind plus fixed-direction random turbulence.
//!
//! The paper's disturbance is "a fixed-direction random wind turbulence of about 1 m/s in
//! amplitude". We model it as a unit direction `d` (ENU) times a scalar Dryden-like process:
//! a first-order shaping filter (the Dryden longitudinal form H(s) = σ √(2L/πV) / (1 + sL/V))
//! on seeded white noise, discretised exactly,
//! `s_{k+1} = a s_k + σ √(1 − a²) ξ_k`, `a = exp(−V Δt / L)`, ξ ~ N(0, 1),
//! so `s` is stationary with standard deviation σ and correlation time L/V. The default length
//! scale follows MIL-F-8785C low-altitude Dryden, L = h / (0.177 + 0.000823 h)^1.2 (h in ft), at
//! 150 m: about 290 m. The process starts at a draw from its stationary law.
//!
//! Optional discrete gusts (off by default): Poisson onsets at `gust_rate_hz`, each a
//! "1 − cos" pulse `w = A/2 (1 − cos(2π τ/T))` of peak `gust_amplitude_mps` and a duration T
//! drawn uniformly in `gust_duration_s`, along a random horizontal direction. They draw from
//! their own random stream, so enabling them leaves the turbulence sequence unchanged.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::model::LinIdx;
use crate::model::NX;

/// Wind configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// mean wind, ENU m/s (the velocity of the air mass, e.g. `[5, 0, 0]` blows towards east)
    pub mean_enu_mps: [f64; 3],
    /// turbulence intensity σ (standard deviation), m/s
    pub turbulence_sigma_mps: f64,
    /// fixed turbulence direction, ENU (normalised internally)
    pub turbulence_direction_enu: [f64; 3],
    /// Dryden length scale, m
    pub length_scale_m: f64,
    /// peak amplitude of the discrete gusts, m/s (0: no gusts)
    pub gust_amplitude_mps: f64,
    /// mean rate of gust onsets, 1/s
    pub gust_rate_hz: f64,
    /// gust duration range `[min, max]`, s
    pub gust_duration_s: [f64; 2],
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            mean_enu_mps: [0.0; 3],
            turbulence_sigma_mps: 1.0,
            turbulence_direction_enu: [0.7, 0.7, 0.14],
            length_scale_m: dryden_length_scale_m(150.0),
            gust_amplitude_mps: 0.0,
            gust_rate_hz: 0.0,
            gust_duration_s: [2.0, 6.0],
        }
    }
}

/// MIL-F-8785C low-altitude longitudinal length scale for an altitude above ground in metres.
pub fn dryden_length_scale_m(agl_m: f64) -> f64 {
    let h_ft = (agl_m.max(3.0)) / 0.3048;
    let l_ft = h_ft / (0.177 + 0.000823 * h_ft).powf(1.2);
    l_ft.min(1000.0) * 0.3048
}

impl WindConfig {
    /// Calm air.
    pub fn calm() -> Self {
        Self {
            turbulence_sigma_mps: 0.0,
            ..Self::default()
        }
    }

    /// Validated unit direction of the turbulence.
    pub fn direction(&self) -> Result<[f64; 3], crate::WindError> {
        let d = self.turbulence_direction_enu;
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(n.is_finite() && n > 1e-9) {
            return Err(crate::WindError::BadDirection);
        }
        Ok([d[0] / n, d[1] / n, d[2] / n])
    }

    /// Check the configuration.
    pub fn validate(&self) -> Result<(), crate::WindError> {
        if self.mean_enu_mps.iter().any(|v| !v.is_finite()) {
            return Err(crate::WindError::BadValue("mean_enu_mps"));
        }
        if !(self.turbulence_sigma_mps.is_finite() && self.turbulence_sigma_mps >= 0.0) {
            return Err(crate::WindError::BadValue("turbulence_sigma_mps"));
        }
        if !(self.length_scale_m.is_finite() && self.length_scale_m > 0.0) {
            return Err(crate::WindError::BadValue("length_scale_m"));
        }
        if !(self.gust_amplitude_mps.is_finite() && self.gust_amplitude_mps >= 0.0) {
            return Err(crate::WindError::BadValue("gust_amplitude_mps"));
        }
        if !(self.gust_rate_hz.is_finite() && self.gust_rate_hz >= 0.0) {
            return Err(crate::WindError::BadValue("gust_rate_hz"));
        }
        let [d0, d1] = self.gust_duration_s;
        if !(d0.is_finite() && d1.is_finite() && d0 > 0.0 && d1 >= d0) {
            return Err(crate::WindError::BadValue("gust_duration_s"));
        }
        self.direction()?;
        Ok(())
    }

    /// Mean wind speed, m/s.
    pub fn mean_speed_mps(&self) -> f64 {
        let m = self.mean_enu_mps;
        (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt()
    }
}

/// A seeded wind field sampled along the flight.
#[derive(Debug, Clone)]
pub struct Wind {
    cfg: WindConfig,
    dir: [f64; 3],
    state: f64,
    rng: ChaCha8Rng,
    gust_rng: ChaCha8Rng,
    t: f64,
    /// the gust under way: start, duration, horizontal unit direction
    gust: Option<(f64, f64, [f64; 2])>,
}

impl Wind {
    /// A wind field with its own seeded random stream.
    pub fn new(cfg: &WindConfig, seed: u64) -> Result<Self, crate::WindError> {
        cfg.validate()?;
        let dir = cfg.direction()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        let xi: f64 = StandardNormal.sample(&mut rng);
        let mut gust_rng = ChaCha8Rng::seed_from_u64(seed);
        gust_rng.set_stream(3);
        Ok(Self {
            cfg: cfg.clone(),
            dir,
            state: cfg.turbulence_sigma_mps * xi,
            rng,
            gust_rng,
            t: 0.0,
            gust: None,
        })
    }

    /// Current wind vector, ENU m/s.
    pub fn current(&self) -> [f64; 3] {
        let m = self.cfg.mean_enu_mps;
        let g = self.gust_now();
        [
            m[0] + self.dir[0] * self.state + g[0],
            m[1] + self.dir[1] * self.state + g[1],
            m[2] + self.dir[2] * self.state,
        ]
    }

    /// The discrete gust's horizontal wind now, ENU m/s.
    pub fn gust_now(&self) -> [f64; 2] {
        match self.gust {
            Some((t0, dur, d)) => {
                let tau = ((self.t - t0) / dur).clamp(0.0, 1.0);
                let w =
                    0.5 * self.cfg.gust_amplitude_mps * (1.0 - (std::f64::consts::TAU * tau).cos());
                [w * d[0], w * d[1]]
            }
            None => [0.0, 0.0],
        }
    }

    /// Current turbulence magnitude along the fixed direction, m/s.
    pub fn turbulence(&self) -> f64 {
        self.state
    }

    /// Advance by `dt_s` for an aircraft at `airspeed` and return the new wind vector.
    pub fn step(&mut self, dt_s: f64, airspeed: f64) -> [f64; 3] {
        let sigma = self.cfg.turbulence_sigma_mps;
        if sigma > 0.0 && dt_s > 0.0 && dt_s.is_finite() {
            let a = (-airspeed.abs().max(1.0) * dt_s / self.cfg.length_scale_m).exp();
            let xi: f64 = StandardNormal.sample(&mut self.rng);
            self.state = a * self.state + sigma * (1.0 - a * a).sqrt() * xi;
        }
        if dt_s > 0.0 && dt_s.is_finite() {
            self.t += dt_s;
            let c = &self.cfg;
            if self.gust.is_some_and(|(t0, dur, _)| self.t > t0 + dur) {
                self.gust = None;
            }
            if self.gust.is_none() && c.gust_amplitude_mps > 0.0 && c.gust_rate_hz > 0.0 {
                use rand::Rng;
                let p = 1.0 - (-c.gust_rate_hz * dt_s).exp();
                if self.gust_rng.random_bool(p.clamp(0.0, 1.0)) {
                    let [d0, d1] = c.gust_duration_s;
                    let dur = if d1 > d0 {
                        self.gust_rng.random_range(d0..=d1)
                    } else {
                        d0
                    };
                    let ang: f64 = self.gust_rng.random_range(0.0..std::f64::consts::TAU);
                    self.gust = Some((self.t, dur, [ang.cos(), ang.sin()]));
                }
            }
        }
        self.current()
    }
}

/// Box bound w̄ on the per-control-step disturbance of the linearised model caused by the
/// turbulence, for the tube of [`crate::tube_mpc`].
///
/// Over one control step Δt the turbulence changes by Δs with standard deviation
/// σ √(2(1 − a)), a = exp(−V Δt/L); `n_sigma` of it bounds |Δs|. A change Δw of wind changes
/// the air-relative velocity by −Δw: airspeed by at most |Δs|, flight-path angle, heading and
/// angle of attack by at most |Δs|/V. The vertical part of the wind, |d_u| (n_sigma σ) +
/// |mean_u|, moves the altitude by that times Δt. `model_margin` adds a fraction of a nominal
/// scale per state to cover linearisation error, and every entry gets a small floor so that
/// W is full-dimensional (needed by the Raković test A_K^s W ⊆ α W).
pub fn disturbance_box(
    cfg: &WindConfig,
    airspeed: f64,
    dt_s: f64,
    n_sigma: f64,
    model_margin: f64,
) -> Result<[f64; NX], crate::WindError> {
    cfg.validate()?;
    if !(airspeed.is_finite() && airspeed > 1.0 && dt_s.is_finite() && dt_s > 0.0) {
        return Err(crate::WindError::BadValue("airspeed or control step"));
    }
    if !(n_sigma.is_finite() && n_sigma >= 0.0 && model_margin.is_finite() && model_margin >= 0.0) {
        return Err(crate::WindError::BadValue("n_sigma or model_margin"));
    }
    let dir = cfg.direction()?;
    let sigma = cfg.turbulence_sigma_mps;
    let a = (-airspeed * dt_s / cfg.length_scale_m).exp();
    let ds = n_sigma * sigma * (2.0 * (1.0 - a)).sqrt();
    let horiz = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
    let vert = dir[2].abs();
    let w_up = vert * n_sigma * sigma + cfg.mean_enu_mps[2].abs();
    // nominal scales per state for the model margin and the floors
    let mut scale = [0.0; NX];
    scale[LinIdx::V] = 0.1;
    scale[LinIdx::GAMMA] = 0.01;
    scale[LinIdx::ALPHA] = 0.01;
    scale[LinIdx::Q] = 0.02;
    scale[LinIdx::H] = 0.05;
    scale[LinIdx::PHI] = 0.01;
    scale[LinIdx::P] = 0.02;
    scale[LinIdx::PSI] = 0.005;
    scale[LinIdx::THR] = 0.002;
    scale[LinIdx::ELE] = 0.001;
    scale[LinIdx::AIL] = 0.001;
    let mut w = [0.0; NX];
    w[LinIdx::V] = ds;
    w[LinIdx::GAMMA] = ds / airspeed;
    w[LinIdx::ALPHA] = ds / airspeed;
    w[LinIdx::PSI] = ds * horiz / airspeed;
    w[LinIdx::H] = w_up * dt_s;
    for i in 0..NX {
        w[i] += model_margin * scale[i] + 1e-3 * scale[i];
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbulence_has_the_configured_intensity_and_is_seeded() {
        let cfg = WindConfig::default();
        let mut w = Wind::new(&cfg, 7).expect("wind");
        let n = 200_000;
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for _ in 0..n {
            w.step(0.1, 12.0);
            let s = w.turbulence();
            sum += s;
            sum2 += s * s;
        }
        let mean = sum / n as f64;
        let sd = (sum2 / n as f64 - mean * mean).sqrt();
        // 200 000 steps of 0.1 s are about 830 correlation times: the estimate is within ±10 %
        assert!((sd - 1.0).abs() < 0.1, "sd {sd}");
        assert!(mean.abs() < 0.15, "mean {mean}");
        let mut a = Wind::new(&cfg, 3).expect("wind");
        let mut b = Wind::new(&cfg, 3).expect("wind");
        for _ in 0..100 {
            assert_eq!(a.step(0.01, 12.0), b.step(0.01, 12.0));
        }
    }

    #[test]
    fn direction_is_fixed_and_mean_added() {
        let cfg = WindConfig {
            mean_enu_mps: [5.0, 0.0, 0.0],
            turbulence_direction_enu: [0.0, 2.0, 0.0],
            ..WindConfig::default()
        };
        let mut w = Wind::new(&cfg, 1).expect("wind");
        for _ in 0..50 {
            let v = w.step(0.1, 12.0);
            assert_eq!(v[0], 5.0);
            assert_eq!(v[2], 0.0);
        }
    }

    #[test]
    fn length_scale_at_150_m_is_about_290_m() {
        let l = dryden_length_scale_m(150.0);
        assert!((l - 287.0).abs() < 10.0, "{l}");
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = WindConfig {
            turbulence_direction_enu: [0.0; 3],
            ..WindConfig::default()
        };
        assert!(Wind::new(&cfg, 1).is_err());
        let cfg = WindConfig {
            turbulence_sigma_mps: f64::NAN,
            ..WindConfig::default()
        };
        assert!(Wind::new(&cfg, 1).is_err());
    }

    #[test]
    fn disturbance_box_scales_with_sigma() {
        let a = disturbance_box(&WindConfig::default(), 12.0, 0.1, 3.0, 0.0).expect("w");
        let cfg2 = WindConfig {
            turbulence_sigma_mps: 2.0,
            ..WindConfig::default()
        };
        let b = disturbance_box(&cfg2, 12.0, 0.1, 3.0, 0.0).expect("w");
        assert!(b[LinIdx::V] > 1.9 * a[LinIdx::V]);
        assert!(a.iter().all(|v| *v > 0.0));
    }
}
