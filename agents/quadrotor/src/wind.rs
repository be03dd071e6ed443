//! Seeded wind: a mean wind, Dryden turbulence (MIL-F-8785C low-altitude intensities and scale
//! lengths, one discrete first-order shaping filter per axis) and discrete "1 − cos" gusts.
//!
//! Low altitude (h in feet, clamped to at least 10 ft): `L_w = h`, `L_u = L_v = h /
//! (0.177 + 0.000823 h)^1.2`, `σ_w = 0.1·W20`, `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4`,
//! with `W20` the wind speed at 20 ft (here: the mean speed). Each axis is the first-order
//! Markov filter `g[k+1] = a·g[k] + σ·sqrt(1 − a²)·n[k]`, `a = exp(−V·dt/L)`, which has the
//! Dryden spectrum's variance and correlation length.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::QuadError;

/// Wind configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind speed, m/s (also used as `W20` for the turbulence intensities).
    pub mean_speed_mps: f64,
    /// Direction the air moves towards, rad, ENU (0 = towards east, counter-clockwise).
    pub toward_rad: f64,
    /// Multiplier on the MIL-F-8785C turbulence intensities (0 disables turbulence).
    pub turbulence_scale: f64,
    /// Peak amplitude of the discrete gusts, m/s (0 disables gusts).
    pub gust_amplitude_mps: f64,
    /// Mean rate of gust onsets, 1/s.
    pub gust_rate_hz: f64,
    /// Gust duration range `[min, max]`, s.
    pub gust_duration_s: [f64; 2],
}

impl Default for WindConfig {
    fn default() -> Self {
        Self::calm()
    }
}

impl WindConfig {
    /// No wind at all.
    pub fn calm() -> Self {
        Self {
            mean_speed_mps: 0.0,
            toward_rad: 0.0,
            turbulence_scale: 0.0,
            gust_amplitude_mps: 0.0,
            gust_rate_hz: 0.0,
            gust_duration_s: [1.0, 3.0],
        }
    }
    /// A gusty wind: mean `speed`, MIL-F-8785C turbulence for `W20 = speed`, and discrete gusts
    /// of up to half the mean speed, on average one every 5 s.
    pub fn gusty(speed_mps: f64, toward_rad: f64) -> Self {
        Self {
            mean_speed_mps: speed_mps,
            toward_rad,
            turbulence_scale: 1.0,
            gust_amplitude_mps: 0.5 * speed_mps,
            gust_rate_hz: 0.2,
            gust_duration_s: [1.0, 3.0],
        }
    }
    fn validate(&self) -> Result<(), QuadError> {
        let checks: [(&'static str, f64); 6] = [
            ("wind.mean_speed_mps", self.mean_speed_mps),
            ("wind.turbulence_scale", self.turbulence_scale),
            ("wind.gust_amplitude_mps", self.gust_amplitude_mps),
            ("wind.gust_rate_hz", self.gust_rate_hz),
            ("wind.gust_duration_s[0]", self.gust_duration_s[0]),
            ("wind.gust_duration_s[1]", self.gust_duration_s[1]),
        ];
        for (name, v) in checks {
            if !(v.is_finite() && v >= 0.0) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite and >= 0",
                });
            }
        }
        if !self.toward_rad.is_finite() {
            return Err(QuadError::InvalidParameter {
                name: "wind.toward_rad",
                value: self.toward_rad,
                why: "must be finite",
            });
        }
        if self.gust_duration_s[0] <= 0.0 || self.gust_duration_s[1] < self.gust_duration_s[0] {
            return Err(QuadError::InvalidParameter {
                name: "wind.gust_duration_s",
                value: self.gust_duration_s[0],
                why: "need 0 < min <= max",
            });
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Gust {
    start: f64,
    dur: f64,
    dir: Vector3<f64>,
    amp: f64,
}

/// The seeded wind generator.
#[derive(Debug, Clone)]
pub struct WindModel {
    cfg: WindConfig,
    rng: ChaCha8Rng,
    turb: Vector3<f64>, // along-wind u, cross-wind v, vertical w
    gust: Option<Gust>,
    t: f64,
}

/// MIL-F-8785C low-altitude intensities `(σ_u, σ_w)` and scale lengths `(L_u, L_w)` in SI
/// units, for altitude `h_m` above ground and wind at 20 ft `w20`.
pub fn dryden_low_altitude(h_m: f64, w20: f64) -> (f64, f64, f64, f64) {
    let h_ft = (h_m / 0.3048).max(10.0);
    let den = 0.177 + 0.000823 * h_ft;
    let l_u = h_ft / den.powf(1.2) * 0.3048;
    let l_w = h_ft * 0.3048;
    let s_w = 0.1 * w20;
    let s_u = s_w / den.powf(0.4);
    (s_u, s_w, l_u, l_w)
}

impl WindModel {
    /// New generator; the same seed gives the same wind.
    pub fn new(cfg: &WindConfig, seed: u64) -> Result<Self, QuadError> {
        cfg.validate()?;
        Ok(Self {
            cfg: cfg.clone(),
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5749_4e44),
            turb: Vector3::zeros(),
            gust: None,
            t: 0.0,
        })
    }

    /// Advance by `dt` at height `agl_m` above ground and vehicle velocity `v` and return the
    /// wind vector (ENU, m/s).
    pub fn step(&mut self, dt: f64, agl_m: f64, v: &Vector3<f64>) -> Vector3<f64> {
        self.t += dt;
        let c = &self.cfg;
        let (sd, cd) = c.toward_rad.sin_cos();
        let along = Vector3::new(cd, sd, 0.0);
        let cross = Vector3::new(-sd, cd, 0.0);
        let mean = along * c.mean_speed_mps;
        if c.turbulence_scale > 0.0 && c.mean_speed_mps > 0.0 {
            let (s_u, s_w, l_u, l_w) = dryden_low_altitude(agl_m.max(0.0), c.mean_speed_mps);
            let airspeed = (v - mean).norm().max(1.0);
            let sig = [s_u, s_u, s_w];
            let len = [l_u, l_u, l_w];
            for i in 0..3 {
                let a = (-airspeed * dt / len[i]).exp();
                let n: f64 = StandardNormal.sample(&mut self.rng);
                self.turb[i] =
                    a * self.turb[i] + c.turbulence_scale * sig[i] * (1.0 - a * a).sqrt() * n;
            }
        }
        // discrete gusts (Poisson onsets)
        if self.gust.as_ref().is_some_and(|g| self.t > g.start + g.dur) {
            self.gust = None;
        }
        if self.gust.is_none() && c.gust_amplitude_mps > 0.0 && c.gust_rate_hz > 0.0 {
            let p = 1.0 - (-c.gust_rate_hz * dt).exp();
            if self.rng.random::<f64>() < p {
                let dev = (self.rng.random::<f64>() - 0.5) * std::f64::consts::FRAC_PI_2;
                let (s, co) = (c.toward_rad + dev).sin_cos();
                let span = c.gust_duration_s[1] - c.gust_duration_s[0];
                self.gust = Some(Gust {
                    start: self.t,
                    dur: c.gust_duration_s[0] + span * self.rng.random::<f64>(),
                    dir: Vector3::new(co, s, 0.0),
                    amp: c.gust_amplitude_mps * (0.5 + 0.5 * self.rng.random::<f64>()),
                });
            }
        }
        let gust = match &self.gust {
            Some(g) => {
                let ph = ((self.t - g.start) / g.dur).clamp(0.0, 1.0);
                g.dir * (g.amp * 0.5 * (1.0 - (2.0 * std::f64::consts::PI * ph).cos()))
            }
            None => Vector3::zeros(),
        };
        mean + along * self.turb[0]
            + cross * self.turb[1]
            + Vector3::new(0.0, 0.0, self.turb[2])
            + gust
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mil_spec_known_values() {
        // h = 50 ft, W20 = 30 kt example shape: σ_w = 0.1·W20, L_w = h
        let (s_u, s_w, l_u, l_w) = dryden_low_altitude(50.0 * 0.3048, 10.0);
        assert!((s_w - 1.0).abs() < 1e-12);
        assert!((l_w - 50.0 * 0.3048).abs() < 1e-9);
        let den: f64 = 0.177 + 0.000823 * 50.0;
        assert!((s_u - 1.0 / den.powf(0.4)).abs() < 1e-9);
        assert!((l_u - 50.0 / den.powf(1.2) * 0.3048).abs() < 1e-9);
        assert!(s_u > s_w && l_u > l_w);
    }

    #[test]
    fn seeded_and_statistically_sane() {
        let cfg = WindConfig::gusty(3.0, 0.5);
        let mut a = WindModel::new(&cfg, 7).expect("wind");
        let mut b = WindModel::new(&cfg, 7).expect("wind");
        let v = Vector3::new(3.0, 0.0, 0.0);
        let mut sum = Vector3::zeros();
        let n = 60_000;
        let mut max_dev: f64 = 0.0;
        for _ in 0..n {
            let wa = a.step(0.01, 1.5, &v);
            let wb = b.step(0.01, 1.5, &v);
            assert_eq!(wa, wb);
            sum += wa;
            max_dev = max_dev
                .max((wa - Vector3::new(3.0 * 0.5f64.cos(), 3.0 * 0.5f64.sin(), 0.0)).norm());
        }
        let mean = sum / n as f64;
        // mean near the mean wind plus the (positive) mean gust contribution along the wind
        assert!((mean.norm() - 3.0).abs() < 0.8, "mean {mean:?}");
        assert!(max_dev > 0.5 && max_dev < 6.0, "max_dev {max_dev}");
        let mut c = WindModel::new(&cfg, 8).expect("wind");
        assert_ne!(
            c.step(0.01, 1.5, &v),
            WindModel::new(&cfg, 7).expect("w").step(0.01, 1.5, &v)
        );
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = WindConfig {
            mean_speed_mps: -1.0,
            ..WindConfig::calm()
        };
        assert!(WindModel::new(&cfg, 1).is_err());
    }
}
