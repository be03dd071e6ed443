//! Kinematic model of the four-wheel-steering (4WS) vehicle.
//!
//! Body frame: origin at the centre of gravity (CoG), x forward, y left. Front axle at x = a,
//! rear axle at x = −b, wheels at y = ±track/2. Axle ("bicycle") steering angles δF, δR are
//! positive to the left; **δR has the same sign convention as δF** (δR = δF is a crab motion,
//! δR = −δF a counter-phase turn). The paper's eq. 26 measures the rear angle the other way, so
//! its δR is the negative of ours (see `control::steering_law`).
//!
//! - side-slip β = atan((a tan δR + b tan δF) / (a + b)),
//! - yaw rate r = v cos β (tan δF − tan δR) / (a + b),
//! - ICR where the wheel normals meet; each wheel's distance r_ij to it (eq. 28) and the no-slip
//!   speed v_ij = Ω r_ij (eq. 29), each wheel's Ackermann angle pointing normal to the ICR ray.

use serde::{Deserialize, Serialize};

use crate::world::Pose2;

/// Vehicle parameters (DiSAFA figures; `b`, `wheel_radius` and `track` are assumptions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    /// CoG to front axle (m).
    pub a: f64,
    /// CoG to rear axle (m).
    pub b: f64,
    /// Distance between the left and right wheels (m).
    pub track: f64,
    /// Body length (m).
    pub length: f64,
    /// Body width (m).
    pub width: f64,
    /// Axle steering limit, both axles (rad).
    pub max_steer: f64,
    /// Steering rate limit (rad/s).
    pub max_steer_rate: f64,
    /// Wheel angular speed limit (rad/s).
    pub max_wheel_speed: f64,
    /// Wheel radius (m).
    pub wheel_radius: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            a: 0.75,
            b: 0.75,
            track: 0.8,
            length: 1.5,
            width: 1.0,
            max_steer: 23f64.to_radians(),
            max_steer_rate: 2.0,
            max_wheel_speed: 8.0,
            wheel_radius: 0.2,
        }
    }
}

impl VehicleParams {
    /// Largest wheel ground speed (m/s).
    pub fn max_wheel_linear_speed(&self) -> f64 {
        self.max_wheel_speed * self.wheel_radius
    }
    /// Largest curvature, both axles at full lock in counter-phase: 2 tan δmax / (a + b) (1/m).
    pub fn max_curvature(&self) -> f64 {
        2.0 * self.max_steer.tan() / (self.a + self.b)
    }
    /// Minimum turning radius of the CoG (m); ≈ 1.77 m for the DiSAFA figures.
    pub fn min_turning_radius(&self) -> f64 {
        1.0 / self.max_curvature()
    }
    /// Wheel positions in the body frame: front-left, front-right, rear-left, rear-right.
    pub fn wheel_positions(&self) -> [[f64; 2]; 4] {
        let h = self.track / 2.0;
        [[self.a, h], [self.a, -h], [-self.b, h], [-self.b, -h]]
    }
    /// The footprint rectangle of the body.
    pub fn footprint(&self) -> crate::world::Footprint {
        crate::world::Footprint::Rect {
            half_length: self.length / 2.0,
            half_width: self.width / 2.0,
        }
    }
}

/// Side-slip angle β of the CoG velocity for axle angles (δF, δR).
pub fn side_slip(p: &VehicleParams, delta_f: f64, delta_r: f64) -> f64 {
    ((p.a * delta_r.tan() + p.b * delta_f.tan()) / (p.a + p.b)).atan()
}

/// Path curvature of the CoG, yaw rate / speed: cos β (tan δF − tan δR) / (a + b) (1/m).
pub fn curvature(p: &VehicleParams, delta_f: f64, delta_r: f64) -> f64 {
    side_slip(p, delta_f, delta_r).cos() * (delta_f.tan() - delta_r.tan()) / (p.a + p.b)
}

/// Yaw rate (rad/s) at CoG speed `v` (m/s, negative when reversing).
pub fn yaw_rate(p: &VehicleParams, v: f64, delta_f: f64, delta_r: f64) -> f64 {
    v * curvature(p, delta_f, delta_r)
}

/// Instantaneous centre of rotation in the body frame, or `None` when the axles are parallel
/// (pure translation).
pub fn icr(p: &VehicleParams, delta_f: f64, delta_r: f64) -> Option<[f64; 2]> {
    let (tf, tr) = (delta_f.tan(), delta_r.tan());
    let d = tf - tr;
    if d.abs() < 1e-9 {
        return None;
    }
    Some([-(p.a * tr + p.b * tf) / d, (p.a + p.b) / d])
}

/// The kinematic state of each wheel for a given axle steering and CoG speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelState {
    /// Ackermann steering angle of each wheel (FL, FR, RL, RR) (rad).
    pub angles: [f64; 4],
    /// Distance of each wheel from the ICR (m), eq. 28; `f64::INFINITY` when translating.
    pub icr_dist: [f64; 4],
    /// Distance of the CoG from the ICR (m); `f64::INFINITY` when translating.
    pub cog_icr_dist: f64,
    /// No-slip ground speed of each wheel (m/s, signed), eq. 29: v_ij = Ω r_ij.
    pub speeds: [f64; 4],
    /// `true` when δF and δR are parallel (ICR at infinity): eq. 31 applies, otherwise eq. 32.
    pub parallel: bool,
}

/// Each wheel's Ackermann angle, ICR distance and no-slip speed for CoG speed `v`.
pub fn wheel_state(p: &VehicleParams, v: f64, delta_f: f64, delta_r: f64) -> WheelState {
    let pos = p.wheel_positions();
    match icr(p, delta_f, delta_r) {
        None => {
            // crab motion (or straight): all wheels at the common angle, speed v
            WheelState {
                angles: [delta_f; 4],
                icr_dist: [f64::INFINITY; 4],
                cog_icr_dist: f64::INFINITY,
                speeds: [v; 4],
                parallel: true,
            }
        }
        Some(c) => {
            let beta = side_slip(p, delta_f, delta_r);
            let omega = v * beta.cos() * (delta_f.tan() - delta_r.tan()) / (p.a + p.b);
            let mut angles = [0.0; 4];
            let mut dist = [0.0; 4];
            let mut speeds = [0.0; 4];
            for k in 0..4 {
                let (x, y) = (pos[k][0], pos[k][1]);
                let dy = c[1] - y;
                angles[k] = ((x - c[0]) / dy).atan();
                dist[k] = (x - c[0]).hypot(dy);
                // forward component ω (y_icr − y), along the wheel heading divide by cos δ
                speeds[k] = omega * dy / angles[k].cos();
            }
            WheelState {
                angles,
                icr_dist: dist,
                cog_icr_dist: c[0].hypot(c[1]),
                speeds,
                parallel: false,
            }
        }
    }
}

/// Integrates the body kinematics over `dt` s with constant CoG speed and steering:
/// ẋ = v cos(θ + β), ẏ = v sin(θ + β), θ̇ = v κ. Exact for constant inputs (arc).
pub fn integrate(
    p: &VehicleParams,
    pose: Pose2,
    v: f64,
    delta_f: f64,
    delta_r: f64,
    dt: f64,
) -> Pose2 {
    let beta = side_slip(p, delta_f, delta_r);
    let k = curvature(p, delta_f, delta_r);
    integrate_twist(pose, v, beta, k, dt)
}

/// Arc integration of a CoG moving at speed `v`, with side-slip `beta` and curvature `kappa`.
pub fn integrate_twist(pose: Pose2, v: f64, beta: f64, kappa: f64, dt: f64) -> Pose2 {
    let s = v * dt;
    let dth = kappa * s;
    let phi = pose.theta + beta;
    let (dx, dy) = if dth.abs() < 1e-9 {
        (s * (phi + 0.5 * dth).cos(), s * (phi + 0.5 * dth).sin())
    } else {
        (
            ((phi + dth).sin() - phi.sin()) / kappa,
            (phi.cos() - (phi + dth).cos()) / kappa,
        )
    };
    Pose2::new(pose.x + dx, pose.y + dy, wrap_angle(pose.theta + dth))
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    } else if x <= -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    }
    x
}

/// Axle steering (δF, δR) for a CoG side-slip `beta` and curvature `kappa` (the inverse of
/// [`side_slip`] / [`curvature`]): tan δF = tan β + a κ / cos β, tan δR = tan β − b κ / cos β.
pub fn steering_for(p: &VehicleParams, beta: f64, kappa: f64) -> (f64, f64) {
    let (s, c) = beta.sin_cos();
    (
        ((p.a * kappa + s) / c).atan(),
        ((s - p.b * kappa) / c).atan(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn min_turning_radius_matches_paper() {
        let p = VehicleParams::default();
        // PAPER-FACTS: R ≈ 1.5 / (2 tan 23°) ≈ 1.77 m
        assert!((p.min_turning_radius() - 1.767).abs() < 0.005);
        let d = p.max_steer;
        assert!((1.0 / curvature(&p, d, -d) - p.min_turning_radius()).abs() < 1e-9);
        assert!(side_slip(&p, d, -d).abs() < 1e-12);
        assert!((p.max_wheel_linear_speed() - 1.6).abs() < 1e-12);
    }

    #[test]
    fn crab_and_straight() {
        let p = VehicleParams::default();
        let ws = wheel_state(&p, 1.0, 0.2, 0.2);
        assert!(ws.parallel);
        assert!((side_slip(&p, 0.2, 0.2) - 0.2).abs() < 1e-12);
        assert_eq!(curvature(&p, 0.2, 0.2), 0.0);
        assert_eq!(ws.speeds, [1.0; 4]);
    }

    #[test]
    fn counter_phase_turn_wheels() {
        let p = VehicleParams::default();
        let d = 0.3;
        let ws = wheel_state(&p, 1.0, d, -d);
        let c = icr(&p, d, -d).expect("icr");
        assert!(c[0].abs() < 1e-12);
        assert!((c[1] - 0.75 / d.tan()).abs() < 1e-9);
        // inner (left) wheels steer more than the axle angle, outer less
        assert!(ws.angles[0] > d && ws.angles[1] < d);
        assert!(ws.angles[2] < -d && ws.angles[3] > -d);
        // outer wheels faster
        assert!(ws.speeds[1] > ws.speeds[0]);
        // each wheel at Ω r_ij
        let omega = yaw_rate(&p, 1.0, d, -d);
        for k in 0..4 {
            assert!((ws.speeds[k] - omega * ws.icr_dist[k]).abs() < 1e-9);
        }
        assert!((omega * ws.cog_icr_dist - 1.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn wheel_velocities_are_rigid_body(df in -0.4f64..0.4, dr in -0.4f64..0.4, v in -1.5f64..1.5) {
            let p = VehicleParams::default();
            let ws = wheel_state(&p, v, df, dr);
            let beta = side_slip(&p, df, dr);
            let om = yaw_rate(&p, v, df, dr);
            let (vx, vy) = (v * beta.cos(), v * beta.sin());
            for (k, w) in p.wheel_positions().iter().enumerate() {
                let ex = vx - om * w[1];
                let ey = vy + om * w[0];
                prop_assert!((ws.speeds[k] * ws.angles[k].cos() - ex).abs() < 1e-7);
                prop_assert!((ws.speeds[k] * ws.angles[k].sin() - ey).abs() < 1e-7);
            }
        }

        #[test]
        fn steering_for_inverts(beta in -0.35f64..0.35, kappa in -0.5f64..0.5) {
            let p = VehicleParams::default();
            let (df, dr) = steering_for(&p, beta, kappa);
            prop_assert!((side_slip(&p, df, dr) - beta).abs() < 1e-9);
            prop_assert!((curvature(&p, df, dr) - kappa).abs() < 1e-9);
        }

        #[test]
        fn arc_integration_composes(v in -1.5f64..1.5, df in -0.4f64..0.4, dr in -0.4f64..0.4) {
            let p = VehicleParams::default();
            let start = Pose2::new(1.0, 2.0, 0.3);
            let one = integrate(&p, start, v, df, dr, 1.0);
            let mut two = start;
            for _ in 0..10 { two = integrate(&p, two, v, df, dr, 0.1); }
            prop_assert!((one.x - two.x).abs() < 1e-9 && (one.y - two.y).abs() < 1e-9);
            prop_assert!(wrap_angle(one.theta - two.theta).abs() < 1e-9);
        }
    }
}
