//! The vehicle seam, proved: the UGV's autopilot and closed loop, unchanged, drive a plant
//! written here from the textbook 4WS bicycle model, which is not the plant they were tuned on:
//! first-order steering actuators (no rate limit) with a bias on the front axle, wheels 4 %
//! larger than the autopilot believes, and no ground truth (so the figures come from the
//! plant's measurements, as they would on a real vehicle).

use vigna_ugv::drive::{DriveWorld, Pass, UgvConfig, drive_passes, drive_passes_on};
use vigna_ugv::kinematics::VehicleParams;
use vigna_ugv::plant::{ActuatorCommand, Measurement, PlantTruth, UgvPlant, UgvPlantError};
use vigna_ugv::world::{Pose2, block_world};

/// A 4WS vehicle as a kinematic bicycle: `tan β = (a tan δr + b tan δf) / (a + b)`,
/// `ψ̇ = v cos β (tan δf − tan δr) / (a + b)`, speed from the mean wheel speed.
struct LaggyBicycle {
    p: VehicleParams,
    pose: Pose2,
    delta: [f64; 2],
    omega: [f64; 4],
    speed: f64,
    time_s: f64,
    /// Steering actuator time constant, s.
    tau_s: f64,
    /// True wheel radius over the one the autopilot was given.
    radius_scale: f64,
    /// Front axle angle the actuator holds beyond its command, rad.
    front_bias_rad: f64,
}

impl LaggyBicycle {
    fn new(p: VehicleParams, pose: Pose2) -> Self {
        Self {
            p,
            pose,
            delta: [0.0; 2],
            omega: [0.0; 4],
            speed: 0.0,
            time_s: 0.0,
            tau_s: 0.12,
            radius_scale: 1.04,
            front_bias_rad: 0.4f64.to_radians(),
        }
    }
}

impl UgvPlant for LaggyBicycle {
    fn apply(&mut self, cmd: &ActuatorCommand, dt: f64) -> Result<(), UgvPlantError> {
        if !(dt > 0.0 && cmd.delta_f.is_finite() && cmd.delta_r.is_finite()) {
            return Err(UgvPlantError::BadCommand);
        }
        let lim = self.p.max_steer;
        let k = 1.0 - (-dt / self.tau_s).exp();
        let target = [
            (cmd.delta_f + self.front_bias_rad).clamp(-lim, lim),
            cmd.delta_r.clamp(-lim, lim),
        ];
        for (d, t) in self.delta.iter_mut().zip(target) {
            *d += (t - *d) * k;
        }
        self.omega = cmd.wheel_omega;
        let r = self.p.wheel_radius * self.radius_scale;
        let v = self.omega.iter().sum::<f64>() / 4.0 * r;
        let (a, b) = (self.p.a, self.p.b);
        let (tf, tr) = (self.delta[0].tan(), self.delta[1].tan());
        let beta = ((a * tr + b * tf) / (a + b)).atan();
        let yaw_rate = v * beta.cos() * (tf - tr) / (a + b);
        let mid = self.pose.theta + 0.5 * yaw_rate * dt;
        self.pose = Pose2::new(
            self.pose.x + v * (mid + beta).cos() * dt,
            self.pose.y + v * (mid + beta).sin() * dt,
            self.pose.theta + yaw_rate * dt,
        );
        self.speed = v;
        self.time_s += dt;
        Ok(())
    }

    fn measure(&mut self) -> Measurement {
        Measurement {
            pose: self.pose,
            delta_f: self.delta[0],
            delta_r: self.delta[1],
            wheel_omega: self.omega,
            speed: self.speed,
        }
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn ground_truth(&self) -> Option<PlantTruth> {
        None
    }
}

fn pass(j: usize, reversed: bool) -> Pass {
    let y = 1.25 + 2.5 * j as f64;
    Pass {
        centerline: vec![[0.0, y], [30.0, y]],
        reversed,
    }
}

#[test]
fn the_autopilot_drives_a_plant_it_was_not_tuned_on() {
    // six rows 30 m long along x at y = 2.5 i (canopy 0.6 m), 6 m headlands
    let world = block_world(6, 30.0, 2.5, 0.6, 6.0).expect("block world");
    let passes = [pass(0, false), pass(2, true), pass(4, false)];
    let cfg = UgvConfig::default();
    let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
    let mut plant = LaggyBicycle::new(cfg.vehicle, start);
    let log = drive_passes_on(
        &mut plant,
        DriveWorld::map_only(&world),
        &passes,
        start,
        &cfg,
        7,
        &mut |_| true,
    )
    .expect("drive");
    let sim = drive_passes(&world, &passes, start, &cfg, 7).expect("drive on the simulation");
    eprintln!(
        "second plant: passes {} cte max {:.3} rms {:.3} collisions {} exits {} t {:.0} s; \
         the simulation: cte max {:.3} rms {:.3} t {:.0} s",
        log.passes_done,
        log.cte_max_m,
        log.cte_rms_m,
        log.collisions_map,
        log.turning_area_exits,
        log.sim_time_s,
        sim.cte_max_m,
        sim.cte_rms_m,
        sim.sim_time_s
    );
    assert_eq!(log.failure, None);
    assert_eq!(log.passes_done, 3);
    assert_eq!(log.collisions_map, 0);
    assert_eq!(log.turning_area_exits, 0);
    assert!(log.cte_max_m < 0.15, "{}", log.cte_max_m);
    assert!(log.cte_rms_m < 0.05, "{}", log.cte_rms_m);
    // the figures came from this plant, not from a simulation behind the loop's back: its
    // clock, and a path unlike the simulated one (the bias and the lag show in the error)
    assert!((log.sim_time_s - plant.time_s).abs() < 1e-9);
    assert!((log.cte_rms_m - sim.cte_rms_m).abs() > 1e-4);
    // without ground truth the loop cannot give the wheel QP's residual against the truth
    assert_eq!(log.wheel_qp_residual_max, 0.0);
}
