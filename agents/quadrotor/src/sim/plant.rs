//! The simulated quadrotor: the nonlinear model with seeded Dryden wind, seeded sensor noise
//! and ground contact, behind the [`QuadrotorPlant`] seam.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::control::{QuadTruth, QuadrotorPlant};
use crate::error::QuadError;
use crate::model::{QuadAirframe, QuadCommand, QuadModel, QuadPlantState, State12, idx};
use crate::wind::QuadWindConfig;
use vigna_domain::wind::DrydenWind;

/// Standard deviations of the simulated navigation errors (RTK GNSS + IMU class).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadSensorNoise {
    /// Position, m.
    pub pos_m: f64,
    /// Velocity, m/s.
    pub vel_mps: f64,
    /// Attitude, rad.
    pub att_rad: f64,
    /// Body rates, rad/s.
    pub rate_radps: f64,
}

impl Default for QuadSensorNoise {
    fn default() -> Self {
        Self {
            pos_m: 0.02,
            vel_mps: 0.03,
            att_rad: 0.003,
            rate_radps: 0.01,
        }
    }
}

/// The simulated plant.
pub struct QuadrotorSim<'a> {
    model: QuadModel,
    state: QuadPlantState,
    wind: DrydenWind,
    rng: ChaCha8Rng,
    noise: QuadSensorNoise,
    terrain: Box<dyn Fn(f64, f64) -> f64 + 'a>,
    dt: f64,
    t: f64,
    last_wind: Vector3<f64>,
    delivered: QuadCommand,
    /// Plant steps where a rotor command had to be saturated.
    pub rotor_saturation_steps: u64,
}

impl std::fmt::Debug for QuadrotorSim<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuadrotorSim")
            .field("t", &self.t)
            .field("state", &self.state)
            .finish()
    }
}

impl<'a> QuadrotorSim<'a> {
    /// A vehicle resting on the ground `terrain` (m AMSL) at `(x, y)`, motors at idle.
    pub fn new(
        af: QuadAirframe,
        start: [f64; 2],
        wind: &QuadWindConfig,
        noise: &QuadSensorNoise,
        terrain: impl Fn(f64, f64) -> f64 + 'a,
        plant_dt_s: f64,
        seed: u64,
    ) -> Result<Self, QuadError> {
        if !(plant_dt_s.is_finite() && plant_dt_s > 0.0 && plant_dt_s <= 0.02) {
            return Err(QuadError::InvalidParameter {
                name: "sim.plant_dt_s",
                value: plant_dt_s,
                why: "must be in (0, 0.02]",
            });
        }
        for (name, v) in [
            ("noise.pos_m", noise.pos_m),
            ("noise.vel_mps", noise.vel_mps),
            ("noise.att_rad", noise.att_rad),
            ("noise.rate_radps", noise.rate_radps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite and >= 0",
                });
            }
        }
        let g = terrain(start[0], start[1]);
        if !g.is_finite() {
            return Err(QuadError::BadTerrain {
                x: start[0],
                y: start[1],
            });
        }
        let mut x = State12::zeros();
        x[idx::X] = start[0];
        x[idx::Y] = start[1];
        x[idx::Z] = g;
        let idle = af.cfg.rotor_min_thrust_n;
        Ok(Self {
            model: QuadModel::new(af),
            state: QuadPlantState {
                x,
                rotors: [idle; 4],
            },
            wind: {
                wind.validate()?;
                DrydenWind::new(&wind.dryden(), seed).map_err(|_| QuadError::InvalidParameter {
                    name: "wind",
                    value: f64::NAN,
                    why: "rejected by the wind model",
                })?
            },
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x004e_4f49_5345),
            noise: noise.clone(),
            terrain: Box::new(terrain),
            dt: plant_dt_s,
            t: 0.0,
            last_wind: Vector3::zeros(),
            delivered: QuadCommand {
                thrust_n: 4.0 * idle,
                torque_nm: [0.0; 3],
            },
            rotor_saturation_steps: 0,
        })
    }
    /// The true state.
    pub fn true_state(&self) -> &State12 {
        &self.state.x
    }
    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Wind at the last plant step, m/s.
    pub fn wind(&self) -> [f64; 3] {
        [self.last_wind[0], self.last_wind[1], self.last_wind[2]]
    }
    /// The thrust and torques the rotors were commanded at the last [`QuadrotorPlant::apply`],
    /// after each rotor's thrust was saturated to what it can give: what the plant could do
    /// of the command it was sent (the rotors then reach it with their own lag).
    pub fn delivered(&self) -> QuadCommand {
        self.delivered
    }
    fn ground(&self, x: f64, y: f64) -> f64 {
        let g = (self.terrain)(x, y);
        if g.is_finite() { g } else { f64::NEG_INFINITY }
    }
}

impl QuadrotorPlant for QuadrotorSim<'_> {
    fn measure(&mut self) -> Result<State12, QuadError> {
        let mut m = self.state.x;
        let sig = [
            self.noise.pos_m,
            self.noise.vel_mps,
            self.noise.att_rad,
            self.noise.rate_radps,
        ];
        for i in 0..12 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            m[i] += sig[i / 3] * n;
        }
        Ok(m)
    }

    fn apply(&mut self, cmd: &QuadCommand, dt_s: f64) -> Result<(), QuadError> {
        if !cmd.is_finite() {
            return Err(QuadError::NonFinite("command"));
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(QuadError::InvalidParameter {
                name: "dt_s",
                value: dt_s,
                why: "must be > 0",
            });
        }
        let f = self.model.af.mixer.to_rotors(cmd);
        let (f, sat) = self.model.saturate_rotors(&f);
        self.delivered = self.model.af.mixer.from_rotors(&f);
        let k = (dt_s / self.dt).round().max(1.0) as usize;
        let h = dt_s / k as f64;
        for _ in 0..k {
            let x = &self.state.x;
            let g = self.ground(x[idx::X], x[idx::Y]);
            let v = Vector3::new(x[idx::VX], x[idx::VY], x[idx::VZ]);
            // the turbulence filters run at the airspeed relative to the mean wind
            let m = self.wind.config().mean_enu_mps;
            let air = (v - Vector3::new(m[0], m[1], m[2])).norm();
            self.last_wind = Vector3::from(self.wind.step(h, (x[idx::Z] - g).max(0.0), air));
            // no wind below 0.1 m (sheltered on the ground)
            let w = if x[idx::Z] - g < 0.1 {
                Vector3::zeros()
            } else {
                self.last_wind
            };
            self.state = self.model.step(&self.state, &f, &w, h, g);
            if sat {
                self.rotor_saturation_steps += 1;
            }
            self.t += h;
        }
        if !self.state.x.iter().all(|v| v.is_finite()) {
            return Err(QuadError::NonFinite("plant state"));
        }
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.t
    }

    fn truth(&self) -> Option<QuadTruth> {
        Some(QuadTruth {
            state: self.state.x,
            delivered: self.delivered,
            wind_mps: self.wind(),
            rotor_saturation_steps: self.rotor_saturation_steps,
        })
    }
}
