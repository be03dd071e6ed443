//! The vehicle seam of the UGV: [`UgvPlant`], actuator commands in, measurements and time
//! out. The autopilot ([`crate::drive::UgvAutopilot`]) and the closed loop
//! ([`crate::drive::drive_passes_on`]) talk to the vehicle through it only and never build
//! one: the caller hands the plant in. [`UgvSim`] is the simulated implementation (a 4WS
//! plant with seeded slip and sensor noise, on the ground's slope when it is given one); a
//! real-vehicle bridge implements the same trait.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::{VehicleParams, integrate_twist, wheel_state};
use crate::world::Pose2;

/// What the controller sends to the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ActuatorCommand {
    /// Front axle steering angle (rad).
    pub delta_f: f64,
    /// Rear axle steering angle (rad, same sign convention as the front).
    pub delta_r: f64,
    /// Wheel angular speeds FL, FR, RL, RR (rad/s).
    pub wheel_omega: [f64; 4],
}

/// What the vehicle reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Measurement {
    /// Estimated CoG pose (GNSS + IMU).
    pub pose: Pose2,
    /// Measured front axle angle (rad).
    pub delta_f: f64,
    /// Measured rear axle angle (rad).
    pub delta_r: f64,
    /// Measured wheel angular speeds (rad/s).
    pub wheel_omega: [f64; 4],
    /// Estimated CoG speed along the heading (m/s).
    pub speed: f64,
}

/// Plant errors.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum UgvPlantError {
    /// A non-finite command or time step.
    #[error("non-finite actuator command or time step")]
    BadCommand,
}

/// A vehicle the controller can drive: the simulated plant or a bridge to a real one.
pub trait UgvPlant {
    /// Applies the command for `dt` seconds (a real vehicle: sends it and waits out `dt`).
    fn apply(&mut self, cmd: &ActuatorCommand, dt: f64) -> Result<(), UgvPlantError>;
    /// The current measurement (the vehicle's own estimate).
    fn measure(&mut self) -> Measurement;
    /// The vehicle's clock, s: it advances by what [`UgvPlant::apply`] waited.
    fn time_s(&self) -> f64;
    /// The true state, known only to a simulation (the figures measured against the truth);
    /// `None` for a real vehicle, whose figures are then taken on its measurements.
    fn ground_truth(&self) -> Option<PlantTruth>;
}

/// The ground's gradient `[dz/dx, dz/dy]` at a position: the slope a simulated plant feels.
pub type GroundSlope = Arc<dyn Fn(f64, f64) -> [f64; 2] + Send + Sync>;

/// The simulated plant's true state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantTruth {
    /// True CoG pose.
    pub pose: Pose2,
    /// Actuated front axle angle (rad).
    pub delta_f: f64,
    /// Actuated rear axle angle (rad).
    pub delta_r: f64,
    /// Actuated wheel angular speeds (rad/s).
    pub wheel_omega: [f64; 4],
    /// Actuated wheel angles (Ackermann, FL, FR, RL, RR) (rad).
    pub wheel_angles: [f64; 4],
    /// Least-squares residual of the wheel velocities against a rigid-body motion (m/s):
    /// the kinematic inconsistency the wheels force on the body, plus the simulated slip.
    pub rigid_residual: f64,
    /// Lateral speed of the body over the last step that the wheels did not make (m/s): the
    /// creep down a cross slope plus the seeded lateral slip; positive to the left.
    pub lateral_slip_mps: f64,
}

/// Noise and slip figures of the simulated plant (1σ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantNoise {
    /// Longitudinal wheel slip, relative (e.g. 0.02 = 2 %), drawn per wheel per step.
    pub wheel_slip: f64,
    /// Mean longitudinal slip (relative), e.g. on a slope.
    pub wheel_slip_mean: f64,
    /// Lateral body slip velocity (m/s), drawn per step.
    pub lateral_slip: f64,
    /// Position noise of the GNSS fix (m).
    pub position: f64,
    /// Heading noise (rad).
    pub heading: f64,
    /// Steering encoder noise (rad).
    pub steering: f64,
}

impl Default for PlantNoise {
    fn default() -> Self {
        Self {
            wheel_slip: 0.02,
            wheel_slip_mean: 0.01,
            lateral_slip: 0.01,
            position: 0.01,
            heading: 0.003,
            steering: 0.0002,
        }
    }
}

impl PlantNoise {
    /// No noise and no slip.
    pub fn none() -> Self {
        Self {
            wheel_slip: 0.0,
            wheel_slip_mean: 0.0,
            lateral_slip: 0.0,
            position: 0.0,
            heading: 0.0,
            steering: 0.0,
        }
    }
}

/// The simulated 4WS plant: rate-limited steering actuators with mechanical stops, wheel motors
/// saturating at their speed limit, seeded wheel and lateral slip, body motion from the
/// least-squares rigid-body fit of the four wheel velocities, noisy measurements; the ground's
/// slope when it is given one ([`UgvSim::on_slope`]), else flat.
#[derive(Clone)]
pub struct UgvSim {
    params: VehicleParams,
    noise: PlantNoise,
    pose: Pose2,
    delta_f: f64,
    delta_r: f64,
    omega: [f64; 4],
    speed: f64,
    residual: f64,
    slope: [f64; 2],
    ground_slope: Option<GroundSlope>,
    lateral_slip: f64,
    rng: ChaCha8Rng,
    time_s: f64,
}

impl std::fmt::Debug for UgvSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UgvSim")
            .field("pose", &self.pose)
            .field("time_s", &self.time_s)
            .field("on_slope", &self.ground_slope.is_some())
            .finish()
    }
}

/// Extra longitudinal wheel slip per unit of grade along the heading (uphill the wheels slip
/// back, downhill gravity pushes the vehicle ahead of them): 0.1 = 1 % more slip on a 10 %
/// climb.
pub const SLOPE_LONGITUDINAL_SLIP: f64 = 0.1;
/// Lateral creep down a cross slope, m/s per m/s of travel per unit of cross grade: on
/// Barolo's 13 % the vehicle slides about 0.03 m/s sideways at 1 m/s (the tyres' side force
/// holding the gravity component with a slip angle that grows with it); none at rest.
pub const SLOPE_LATERAL_CREEP: f64 = 0.25;

fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if sigma > 0.0 && sigma.is_finite() {
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}

impl UgvSim {
    /// A plant at `pose`, wheels straight and at rest.
    pub fn new(params: VehicleParams, noise: PlantNoise, pose: Pose2, seed: u64) -> Self {
        Self {
            params,
            noise,
            pose,
            delta_f: 0.0,
            delta_r: 0.0,
            omega: [0.0; 4],
            speed: 0.0,
            residual: 0.0,
            slope: [0.0; 2],
            ground_slope: None,
            lateral_slip: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            time_s: 0.0,
        }
    }

    /// The plant on a sloped ground: before each step it feels `slope` at its true position
    /// (see [`UgvSim::set_slope`]).
    pub fn on_slope(mut self, slope: GroundSlope) -> Self {
        self.ground_slope = Some(slope);
        self
    }

    /// The ground's gradient under the vehicle (dz/dx, dz/dy, from the true terrain), felt
    /// from the next step on: the wheels slip more climbing ([`SLOPE_LONGITUDINAL_SLIP`]) and
    /// the body creeps down a cross slope ([`SLOPE_LATERAL_CREEP`]).
    pub fn set_slope(&mut self, gradient: [f64; 2]) {
        if gradient.iter().all(|g| g.is_finite()) {
            self.slope = gradient;
        }
    }
}

impl UgvPlant for UgvSim {
    fn apply(&mut self, cmd: &ActuatorCommand, dt: f64) -> Result<(), UgvPlantError> {
        let finite = cmd.delta_f.is_finite()
            && cmd.delta_r.is_finite()
            && cmd.wheel_omega.iter().all(|w| w.is_finite())
            && dt.is_finite()
            && dt > 0.0;
        if !finite {
            return Err(UgvPlantError::BadCommand);
        }
        if let Some(slope) = &self.ground_slope {
            let g = slope(self.pose.x, self.pose.y);
            self.set_slope(g);
        }
        let p = self.params;
        let step = p.max_steer_rate * dt;
        let mv = |cur: f64, target: f64| {
            (cur + (target - cur).clamp(-step, step)).clamp(-p.max_steer, p.max_steer)
        };
        self.delta_f = mv(self.delta_f, cmd.delta_f);
        self.delta_r = mv(self.delta_r, cmd.delta_r);
        for k in 0..4 {
            self.omega[k] = cmd.wheel_omega[k].clamp(-p.max_wheel_speed, p.max_wheel_speed);
        }
        let ws = wheel_state(&p, 1.0, self.delta_f, self.delta_r);
        let pos = p.wheel_positions();
        // the grade along the heading and across it (positive: the ground rises to the left)
        let (st, ct) = self.pose.theta.sin_cos();
        let grade = self.slope[0] * ct + self.slope[1] * st;
        let cross = -self.slope[0] * st + self.slope[1] * ct;
        // least squares: [1 0 -y; 0 1 x] [vx vy w]^T = u [cos; sin]
        let mut ata = Matrix3::<f64>::zeros();
        let mut atb = Vector3::<f64>::zeros();
        let mut rows: Vec<([f64; 3], f64)> = Vec::with_capacity(8);
        for (k, w) in pos.iter().enumerate() {
            let slip = self.noise.wheel_slip_mean + normal(&mut self.rng, self.noise.wheel_slip);
            let u = self.omega[k] * p.wheel_radius * (1.0 - slip - SLOPE_LONGITUDINAL_SLIP * grade);
            let (s, c) = ws.angles[k].sin_cos();
            rows.push(([1.0, 0.0, -w[1]], u * c));
            rows.push(([0.0, 1.0, w[0]], u * s));
        }
        for (a, b) in &rows {
            let av = Vector3::new(a[0], a[1], a[2]);
            ata += av * av.transpose();
            atb += av * *b;
        }
        let x = ata.try_inverse().map_or(Vector3::zeros(), |inv| inv * atb);
        self.residual = rows
            .iter()
            .map(|(a, b)| (a[0] * x[0] + a[1] * x[1] + a[2] * x[2] - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let vx = x[0];
        let creep = -SLOPE_LATERAL_CREEP * cross * x[0].abs();
        let vy = x[1] + normal(&mut self.rng, self.noise.lateral_slip) + creep;
        self.lateral_slip = vy - x[1];
        let w = x[2];
        let v = vx.hypot(vy) * if vx < 0.0 { -1.0 } else { 1.0 };
        let (beta, kappa) = if v.abs() < 1e-9 {
            (0.0, 0.0)
        } else {
            ((vy / vx).atan(), w / v)
        };
        if v.abs() < 1e-9 {
            self.pose.theta = crate::kinematics::wrap_angle(self.pose.theta + w * dt);
        } else {
            self.pose = integrate_twist(self.pose, v, beta, kappa, dt);
        }
        self.speed = vx;
        self.time_s += dt;
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn measure(&mut self) -> Measurement {
        let n = self.noise;
        Measurement {
            pose: Pose2::new(
                self.pose.x + normal(&mut self.rng, n.position),
                self.pose.y + normal(&mut self.rng, n.position),
                crate::kinematics::wrap_angle(self.pose.theta + normal(&mut self.rng, n.heading)),
            ),
            delta_f: self.delta_f + normal(&mut self.rng, n.steering),
            delta_r: self.delta_r + normal(&mut self.rng, n.steering),
            wheel_omega: self.omega,
            speed: self.speed,
        }
    }

    fn ground_truth(&self) -> Option<PlantTruth> {
        let ws = wheel_state(&self.params, 1.0, self.delta_f, self.delta_r);
        Some(PlantTruth {
            pose: self.pose,
            delta_f: self.delta_f,
            delta_r: self.delta_r,
            wheel_omega: self.omega,
            wheel_angles: ws.angles,
            rigid_residual: self.residual,
            lateral_slip_mps: self.lateral_slip,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{curvature, integrate};

    #[test]
    fn noiseless_plant_follows_kinematics() {
        let p = VehicleParams::default();
        let mut plant = UgvSim::new(p, PlantNoise::none(), Pose2::new(0.0, 0.0, 0.0), 1);
        let (df, dr) = (0.2, -0.1);
        // settle the steering first (rate limit 2 rad/s)
        for _ in 0..10 {
            plant
                .apply(
                    &ActuatorCommand {
                        delta_f: df,
                        delta_r: dr,
                        wheel_omega: [0.0; 4],
                    },
                    0.05,
                )
                .expect("apply");
        }
        let t = plant.ground_truth().expect("truth");
        assert!((t.delta_f - df).abs() < 1e-12 && (t.delta_r - dr).abs() < 1e-12);
        let ws = wheel_state(&p, 1.0, df, dr);
        let cmd = ActuatorCommand {
            delta_f: df,
            delta_r: dr,
            wheel_omega: ws.speeds.map(|s| s / p.wheel_radius),
        };
        let start = t.pose;
        for _ in 0..20 {
            plant.apply(&cmd, 0.05).expect("apply");
        }
        let want = integrate(&p, start, 1.0, df, dr, 1.0);
        let got = plant.ground_truth().expect("truth");
        assert!((got.pose.x - want.x).abs() < 1e-9 && (got.pose.y - want.y).abs() < 1e-9);
        assert!(got.rigid_residual < 1e-9);
        assert!(curvature(&p, df, dr) != 0.0);
    }

    #[test]
    fn steering_is_rate_limited_and_wheels_saturate() {
        let p = VehicleParams::default();
        let mut plant = UgvSim::new(p, PlantNoise::none(), Pose2::default(), 1);
        plant
            .apply(
                &ActuatorCommand {
                    delta_f: 1.0,
                    delta_r: -1.0,
                    wheel_omega: [20.0; 4],
                },
                0.1,
            )
            .expect("apply");
        let t = plant.ground_truth().expect("truth");
        assert!((t.delta_f - 0.2).abs() < 1e-12 && (t.delta_r + 0.2).abs() < 1e-12);
        assert_eq!(t.wheel_omega, [8.0; 4]);
        for _ in 0..10 {
            plant
                .apply(
                    &ActuatorCommand {
                        delta_f: 1.0,
                        delta_r: -1.0,
                        wheel_omega: [0.0; 4],
                    },
                    0.1,
                )
                .expect("apply");
        }
        assert!((plant.ground_truth().expect("truth").delta_f - p.max_steer).abs() < 1e-12);
        assert!(
            plant
                .apply(
                    &ActuatorCommand {
                        delta_f: f64::NAN,
                        ..Default::default()
                    },
                    0.1
                )
                .is_err()
        );
    }

    #[test]
    fn noise_is_seeded() {
        let p = VehicleParams::default();
        let run = |seed| {
            let mut pl = UgvSim::new(p, PlantNoise::default(), Pose2::default(), seed);
            let cmd = ActuatorCommand {
                wheel_omega: [5.0; 4],
                ..Default::default()
            };
            for _ in 0..50 {
                pl.apply(&cmd, 0.05).expect("apply");
            }
            pl.measure().pose
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        // 2.5 s at 1 m/s less ~1 % slip
        let x = run(3).x;
        assert!(x > 2.35 && x < 2.55, "{x}");
    }
}
