//! The aerial vehicles' one wind model: a mean wind, Dryden turbulence with the MIL-F-8785C /
//! MIL-HDBK-1797 low-altitude shaping filters, and optional discrete "1 − cos" gusts, seeded.
//!
//! # Turbulence
//!
//! Low altitude (h in feet, held in 10..=1000 ft): `L_w = h`, `L_u = L_v = h / (0.177 +
//! 0.000823 h)^1.2`, `σ_w = 0.1·W20`, `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4`, with `W20` the
//! wind speed at 20 ft ([`low_altitude`]). Each axis is the Dryden first-order shaping filter
//! `H(s) = σ √(2L/πV) / (1 + sL/V)` on white noise, discretised exactly:
//! `g[k+1] = a·g[k] + σ √(1 − a²) ξ[k]`, `a = exp(−V Δt / L)`, ξ ~ N(0, 1), so each axis is
//! stationary with standard deviation σ and correlation length L (V: the airspeed, at least
//! 1 m/s).
//!
//! Two ways to apply it ([`Turbulence`]):
//! - [`Turbulence::LowAltitude`]: the three axes `u` along the mean wind, `v` across it and `w`
//!   vertical, σ and L from the height above ground at each step (the quadrotor, a few metres
//!   above the rows);
//! - [`Turbulence::FixedDirection`]: one axis along a fixed direction with a given σ and L (the
//!   fixed-wing case study's "fixed-direction random wind turbulence of about 1 m/s"; its
//!   default L is [`low_altitude`]'s `L_u` at the survey height), started at a draw from its
//!   stationary law.
//!
//! # Gusts
//!
//! Poisson onsets at `rate_hz`; each gust is `w = A/2 (1 − cos(2π τ / T))` for `τ` in `[0, T]`,
//! horizontal, with T drawn uniformly in `duration_s`, the peak A uniformly in
//! `[min_fraction·amplitude, amplitude]`, and the direction uniform ([`GustDirection::Any`]) or
//! within a spread about the mean wind's ([`GustDirection::AroundMean`]).
//!
//! # Seeding
//!
//! Two ChaCha8 streams of the seed: stream 1 for the turbulence, stream 3 for the gusts, so
//! enabling gusts leaves the turbulence sequence unchanged.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

const FT: f64 = 0.3048;

/// MIL-F-8785C low-altitude turbulence at height `agl_m` above ground for a wind of `w20_mps` at
/// 20 ft: `(σ_u, σ_w, L_u, L_w)` in m/s and m (`σ_v = σ_u`, `L_v = L_u`). The height is held in
/// the model's range, 10..=1000 ft.
pub fn low_altitude(agl_m: f64, w20_mps: f64) -> (f64, f64, f64, f64) {
    let h_ft = (agl_m / FT).clamp(10.0, 1000.0);
    let den = 0.177 + 0.000823 * h_ft;
    let l_u = h_ft / den.powf(1.2) * FT;
    let l_w = h_ft * FT;
    let s_w = 0.1 * w20_mps;
    let s_u = s_w / den.powf(0.4);
    (s_u, s_w, l_u, l_w)
}

/// How the turbulence is applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Turbulence {
    /// No turbulence.
    Off,
    /// Three axes (along, across the mean wind, vertical) with the low-altitude σ and L at the
    /// current height, for `W20 = w20_mps`, the intensities times `scale`.
    LowAltitude {
        /// Wind speed at 20 ft, m/s.
        w20_mps: f64,
        /// Multiplier on the intensities.
        scale: f64,
    },
    /// One axis along `direction_enu` (normalised) with intensity `sigma_mps` and scale length
    /// `length_scale_m`.
    FixedDirection {
        /// Standard deviation, m/s.
        sigma_mps: f64,
        /// Direction, ENU (any non-zero length).
        direction_enu: [f64; 3],
        /// Scale length L, m.
        length_scale_m: f64,
    },
}

/// Where the gusts blow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GustDirection {
    /// Uniformly in all horizontal directions.
    Any,
    /// Within `± half_spread_rad` of the direction of the mean wind.
    AroundMean {
        /// Half the spread, rad.
        half_spread_rad: f64,
    },
}

/// Discrete "1 − cos" gusts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gusts {
    /// Largest peak, m/s (0: no gusts).
    pub amplitude_mps: f64,
    /// Smallest peak as a fraction of `amplitude_mps` (1: every gust has the full peak).
    pub min_fraction: f64,
    /// Mean rate of onsets, 1/s (0: no gusts).
    pub rate_hz: f64,
    /// Duration range `[min, max]`, s.
    pub duration_s: [f64; 2],
    /// Direction of the gusts.
    pub direction: GustDirection,
}

impl Gusts {
    /// No gusts.
    pub fn none() -> Self {
        Self {
            amplitude_mps: 0.0,
            min_fraction: 1.0,
            rate_hz: 0.0,
            duration_s: [1.0, 3.0],
            direction: GustDirection::Any,
        }
    }
}

/// A wind: mean, turbulence and gusts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrydenConfig {
    /// Mean wind, ENU m/s (the velocity of the air mass).
    pub mean_enu_mps: [f64; 3],
    /// Turbulence.
    pub turbulence: Turbulence,
    /// Discrete gusts.
    pub gusts: Gusts,
}

/// A setting of the wind that is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DrydenError {
    /// A direction that is zero or not finite.
    #[error("wind direction `{0}` must be a non-zero finite vector")]
    BadDirection(&'static str),
    /// A value that is not finite, or negative where it is a size.
    #[error("wind setting `{0}` must be finite (and non-negative where it is a size)")]
    BadValue(&'static str),
}

fn unit(d: [f64; 3], what: &'static str) -> Result<[f64; 3], DrydenError> {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if !(n.is_finite() && n > 1e-9) {
        return Err(DrydenError::BadDirection(what));
    }
    Ok([d[0] / n, d[1] / n, d[2] / n])
}

impl DrydenConfig {
    /// Still air.
    pub fn calm() -> Self {
        Self {
            mean_enu_mps: [0.0; 3],
            turbulence: Turbulence::Off,
            gusts: Gusts::none(),
        }
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), DrydenError> {
        let size = |v: f64| v.is_finite() && v >= 0.0;
        if self.mean_enu_mps.iter().any(|v| !v.is_finite()) {
            return Err(DrydenError::BadValue("mean_enu_mps"));
        }
        match &self.turbulence {
            Turbulence::Off => {}
            Turbulence::LowAltitude { w20_mps, scale } => {
                if !size(*w20_mps) {
                    return Err(DrydenError::BadValue("w20_mps"));
                }
                if !size(*scale) {
                    return Err(DrydenError::BadValue("turbulence scale"));
                }
            }
            Turbulence::FixedDirection {
                sigma_mps,
                direction_enu,
                length_scale_m,
            } => {
                if !size(*sigma_mps) {
                    return Err(DrydenError::BadValue("sigma_mps"));
                }
                if !(length_scale_m.is_finite() && *length_scale_m > 0.0) {
                    return Err(DrydenError::BadValue("length_scale_m"));
                }
                unit(*direction_enu, "turbulence direction")?;
            }
        }
        let g = &self.gusts;
        if !size(g.amplitude_mps) {
            return Err(DrydenError::BadValue("gust amplitude"));
        }
        if !(g.min_fraction.is_finite() && (0.0..=1.0).contains(&g.min_fraction)) {
            return Err(DrydenError::BadValue("gust min_fraction"));
        }
        if !size(g.rate_hz) {
            return Err(DrydenError::BadValue("gust rate"));
        }
        let [d0, d1] = g.duration_s;
        if !(d0.is_finite() && d1.is_finite() && d0 > 0.0 && d1 >= d0) {
            return Err(DrydenError::BadValue("gust duration"));
        }
        if let GustDirection::AroundMean { half_spread_rad } = g.direction
            && !size(half_spread_rad)
        {
            return Err(DrydenError::BadValue("gust spread"));
        }
        Ok(())
    }

    /// Mean wind speed, m/s.
    pub fn mean_speed_mps(&self) -> f64 {
        let m = self.mean_enu_mps;
        (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt()
    }
}

/// The gust under way.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gust {
    start: f64,
    dur: f64,
    amp: f64,
    dir: [f64; 2],
}

/// The seeded wind generator of a [`DrydenConfig`].
#[derive(Debug, Clone)]
pub struct DrydenWind {
    cfg: DrydenConfig,
    /// Unit vectors of the turbulence axes (one for a fixed direction; along, across and up
    /// for the low-altitude model).
    axes: [[f64; 3]; 3],
    /// Turbulence state per axis, m/s.
    state: [f64; 3],
    rng: ChaCha8Rng,
    gust_rng: ChaCha8Rng,
    t: f64,
    gust: Option<Gust>,
}

impl DrydenWind {
    /// A generator with its own random streams: the same seed gives the same wind. A
    /// fixed-direction turbulence starts at a draw from its stationary law, the low-altitude
    /// one at zero.
    pub fn new(cfg: &DrydenConfig, seed: u64) -> Result<Self, DrydenError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        let mut gust_rng = ChaCha8Rng::seed_from_u64(seed);
        gust_rng.set_stream(3);
        let m = cfg.mean_enu_mps;
        let mh = m[0].hypot(m[1]);
        let along = if mh > 1e-9 {
            [m[0] / mh, m[1] / mh, 0.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let mut state = [0.0; 3];
        let axes = match &cfg.turbulence {
            Turbulence::FixedDirection {
                sigma_mps,
                direction_enu,
                ..
            } => {
                let xi: f64 = StandardNormal.sample(&mut rng);
                state[0] = sigma_mps * xi;
                [
                    unit(*direction_enu, "turbulence direction")?,
                    [0.0; 3],
                    [0.0; 3],
                ]
            }
            _ => [along, [-along[1], along[0], 0.0], [0.0, 0.0, 1.0]],
        };
        Ok(Self {
            cfg: cfg.clone(),
            axes,
            state,
            rng,
            gust_rng,
            t: 0.0,
            gust: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DrydenConfig {
        &self.cfg
    }

    /// Turbulence state per axis, m/s (for a fixed direction: the first entry, along it).
    pub fn turbulence(&self) -> [f64; 3] {
        self.state
    }

    /// The gust's horizontal wind now, ENU m/s.
    pub fn gust_now(&self) -> [f64; 2] {
        match self.gust {
            Some(g) => {
                let tau = ((self.t - g.start) / g.dur).clamp(0.0, 1.0);
                let w = 0.5 * g.amp * (1.0 - (std::f64::consts::TAU * tau).cos());
                [w * g.dir[0], w * g.dir[1]]
            }
            None => [0.0, 0.0],
        }
    }

    /// The wind now, ENU m/s.
    pub fn current(&self) -> [f64; 3] {
        let m = self.cfg.mean_enu_mps;
        let g = self.gust_now();
        let (a, s) = (&self.axes, &self.state);
        match self.cfg.turbulence {
            Turbulence::FixedDirection { .. } => [
                m[0] + a[0][0] * s[0] + g[0],
                m[1] + a[0][1] * s[0] + g[1],
                m[2] + a[0][2] * s[0],
            ],
            _ => {
                let t: [f64; 3] =
                    std::array::from_fn(|i| a[0][i] * s[0] + a[1][i] * s[1] + a[2][i] * s[2]);
                [m[0] + t[0] + g[0], m[1] + t[1] + g[1], m[2] + t[2]]
            }
        }
    }

    /// Advances by `dt_s` for a vehicle at `agl_m` above ground moving through the air at
    /// `airspeed_mps`, and returns the new wind (ENU m/s). A step that is not positive and
    /// finite changes nothing.
    pub fn step(&mut self, dt_s: f64, agl_m: f64, airspeed_mps: f64) -> [f64; 3] {
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return self.current();
        }
        let v = airspeed_mps.abs().max(1.0);
        match self.cfg.turbulence {
            Turbulence::Off => {}
            Turbulence::FixedDirection {
                sigma_mps,
                length_scale_m,
                ..
            } => {
                if sigma_mps > 0.0 {
                    let a = (-v * dt_s / length_scale_m).exp();
                    let xi: f64 = StandardNormal.sample(&mut self.rng);
                    self.state[0] = a * self.state[0] + sigma_mps * (1.0 - a * a).sqrt() * xi;
                }
            }
            Turbulence::LowAltitude { w20_mps, scale } => {
                if scale > 0.0 && w20_mps > 0.0 {
                    let (s_u, s_w, l_u, l_w) = low_altitude(agl_m.max(0.0), w20_mps);
                    let sig = [s_u, s_u, s_w];
                    let len = [l_u, l_u, l_w];
                    for i in 0..3 {
                        let a = (-v * dt_s / len[i]).exp();
                        let xi: f64 = StandardNormal.sample(&mut self.rng);
                        self.state[i] =
                            a * self.state[i] + scale * sig[i] * (1.0 - a * a).sqrt() * xi;
                    }
                }
            }
        }
        self.t += dt_s;
        self.step_gusts(dt_s);
        self.current()
    }

    /// Ends the gust under way when it is over and starts a new one at a Poisson onset.
    fn step_gusts(&mut self, dt_s: f64) {
        let c = &self.cfg.gusts;
        if self.gust.is_some_and(|g| self.t > g.start + g.dur) {
            self.gust = None;
        }
        if self.gust.is_some() || c.amplitude_mps <= 0.0 || c.rate_hz <= 0.0 {
            return;
        }
        let p = 1.0 - (-c.rate_hz * dt_s).exp();
        if !self.gust_rng.random_bool(p.clamp(0.0, 1.0)) {
            return;
        }
        let [d0, d1] = c.duration_s;
        let dur = if d1 > d0 {
            self.gust_rng.random_range(d0..=d1)
        } else {
            d0
        };
        let ang: f64 = match c.direction {
            GustDirection::Any => self.gust_rng.random_range(0.0..std::f64::consts::TAU),
            GustDirection::AroundMean { half_spread_rad } => {
                let m = self.cfg.mean_enu_mps;
                let toward = m[1].atan2(m[0]);
                if half_spread_rad > 0.0 {
                    toward
                        + self
                            .gust_rng
                            .random_range(-half_spread_rad..=half_spread_rad)
                } else {
                    toward
                }
            }
        };
        let amp = if c.min_fraction < 1.0 {
            c.amplitude_mps * self.gust_rng.random_range(c.min_fraction..=1.0)
        } else {
            c.amplitude_mps
        };
        self.gust = Some(Gust {
            start: self.t,
            dur,
            amp,
            dir: [ang.cos(), ang.sin()],
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed(sigma: f64) -> DrydenConfig {
        DrydenConfig {
            mean_enu_mps: [0.0; 3],
            turbulence: Turbulence::FixedDirection {
                sigma_mps: sigma,
                direction_enu: [0.7, 0.7, 0.14],
                length_scale_m: low_altitude(150.0, 0.0).2,
            },
            gusts: Gusts::none(),
        }
    }

    #[test]
    fn mil_spec_values() {
        // h = 50 ft, W20 = 10 m/s: σ_w = 0.1·W20, L_w = h
        let (s_u, s_w, l_u, l_w) = low_altitude(50.0 * FT, 10.0);
        assert!((s_w - 1.0).abs() < 1e-12);
        assert!((l_w - 50.0 * FT).abs() < 1e-9);
        let den: f64 = 0.177 + 0.000823 * 50.0;
        assert!((s_u - 1.0 / den.powf(0.4)).abs() < 1e-9);
        assert!((l_u - 50.0 / den.powf(1.2) * FT).abs() < 1e-9);
        // the model's range: 10 ft below, 1000 ft above (where L_u = L_w = h)
        assert_eq!(low_altitude(0.0, 5.0), low_altitude(10.0 * FT, 5.0));
        let (_, _, l_u, l_w) = low_altitude(2000.0, 5.0);
        assert!((l_u - 1000.0 * FT).abs() < 1e-6 && (l_w - 1000.0 * FT).abs() < 1e-9);
        // the fixed-wing survey height: about 290 m
        let l = low_altitude(150.0, 0.0).2;
        assert!((l - 287.0).abs() < 5.0, "{l}");
    }

    #[test]
    fn fixed_direction_has_the_configured_intensity_and_is_seeded() {
        let mut a = DrydenWind::new(&fixed(1.0), 9).expect("wind");
        let mut b = DrydenWind::new(&fixed(1.0), 9).expect("wind");
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let wa = a.step(0.1, 150.0, 12.0);
            assert_eq!(wa, b.step(0.1, 150.0, 12.0));
            let s = a.turbulence()[0];
            sum += s;
            sq += s * s;
            // along the fixed direction
            let d = unit([0.7, 0.7, 0.14], "d").expect("unit");
            assert!((wa[0] / d[0] - wa[2] / d[2]).abs() < 1e-9);
        }
        let mean = sum / n as f64;
        let sd = (sq / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert!((sd - 1.0).abs() < 0.1, "sd {sd}");
    }

    #[test]
    fn low_altitude_axes_follow_the_mean_wind() {
        let cfg = DrydenConfig {
            mean_enu_mps: [0.0, 3.0, 0.0],
            turbulence: Turbulence::LowAltitude {
                w20_mps: 3.0,
                scale: 1.0,
            },
            gusts: Gusts::none(),
        };
        let mut w = DrydenWind::new(&cfg, 4).expect("wind");
        let (mut su, mut sv, mut sw) = (0.0, 0.0, 0.0);
        let n = 100_000;
        for _ in 0..n {
            let x = w.step(0.02, 2.0, 3.0);
            let t = w.turbulence();
            // along = north here: u on the north axis, v on −east, w up
            assert!((x[1] - 3.0 - t[0]).abs() < 1e-12);
            assert!((x[0] + t[1]).abs() < 1e-12);
            assert!((x[2] - t[2]).abs() < 1e-12);
            su += t[0] * t[0];
            sv += t[1] * t[1];
            sw += t[2] * t[2];
        }
        let (s_u, s_w, _, _) = low_altitude(2.0, 3.0);
        for (s, want) in [(su, s_u), (sv, s_u), (sw, s_w)] {
            let sd = (s / n as f64).sqrt();
            assert!((sd / want - 1.0).abs() < 0.25, "sd {sd} want {want}");
        }
    }

    #[test]
    fn gusts_are_one_minus_cosine_pulses_and_leave_the_turbulence_alone() {
        let mut cfg = fixed(1.0);
        let plain = DrydenWind::new(&cfg, 3).expect("wind");
        cfg.gusts = Gusts {
            amplitude_mps: 2.0,
            min_fraction: 1.0,
            rate_hz: 0.2,
            duration_s: [2.0, 4.0],
            direction: GustDirection::Any,
        };
        let (mut a, mut b) = (plain, DrydenWind::new(&cfg, 3).expect("wind"));
        let mut peak: f64 = 0.0;
        for _ in 0..20_000 {
            a.step(0.05, 150.0, 12.0);
            b.step(0.05, 150.0, 12.0);
            assert_eq!(a.turbulence(), b.turbulence());
            let g = b.gust_now();
            let m = g[0].hypot(g[1]);
            assert!(m <= 2.0 + 1e-9);
            peak = peak.max(m);
        }
        assert!(peak > 1.9, "peak {peak}");
    }

    #[test]
    fn gusts_around_the_mean_stay_in_their_spread() {
        let cfg = DrydenConfig {
            mean_enu_mps: [3.0, 0.0, 0.0],
            turbulence: Turbulence::Off,
            gusts: Gusts {
                amplitude_mps: 1.5,
                min_fraction: 0.5,
                rate_hz: 0.5,
                duration_s: [1.0, 3.0],
                direction: GustDirection::AroundMean {
                    half_spread_rad: std::f64::consts::FRAC_PI_4,
                },
            },
        };
        let mut w = DrydenWind::new(&cfg, 11).expect("wind");
        let mut seen = 0;
        for _ in 0..50_000 {
            let x = w.step(0.01, 2.0, 3.0);
            let g = w.gust_now();
            if g[0].hypot(g[1]) > 1e-6 {
                seen += 1;
                assert!(g[1].abs() <= g[0] + 1e-9, "{g:?}");
                assert!((x[0] - 3.0 - g[0]).abs() < 1e-12);
            }
        }
        assert!(seen > 1000);
    }

    #[test]
    fn calm_is_still_and_bad_settings_are_errors() {
        let mut w = DrydenWind::new(&DrydenConfig::calm(), 1).expect("wind");
        for _ in 0..100 {
            assert_eq!(w.step(0.1, 10.0, 5.0), [0.0; 3]);
        }
        let mut bad = fixed(1.0);
        bad.turbulence = Turbulence::FixedDirection {
            sigma_mps: 1.0,
            direction_enu: [0.0; 3],
            length_scale_m: 100.0,
        };
        assert!(DrydenWind::new(&bad, 1).is_err());
        let mut bad = fixed(1.0);
        bad.gusts.duration_s = [3.0, 1.0];
        assert!(DrydenWind::new(&bad, 1).is_err());
        let mut bad = fixed(-1.0);
        bad.mean_enu_mps = [0.0; 3];
        assert!(bad.validate().is_err());
    }
}
