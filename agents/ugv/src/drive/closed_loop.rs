//! The closed loop against the simulated plant: [`drive_passes`], [`drive_passes_paced`] and
//! [`drive_passes_against`] run the [`UgvAutopilot`] on the [`UgvSim`] and count the report's
//! metrics at the simulation's true pose, against the true world when one is given (the rows
//! as they stand) and against the planning world (the rows as the map has them).

use super::autopilot::UgvAutopilot;
use super::log::DriveLog;
use super::reference::polyline_offset;
use super::{DriveError, DrivePhase, Pass, UgvConfig};
use crate::control::slip_residual;
use crate::kinematics::VehicleParams;
use crate::plant::{ActuatorCommand, UgvPlant, UgvSim};
use crate::world::{Footprint, PlanningWorld, Pose2};
use vigna_domain::geometry::dist;

/// What [`drive_passes_paced`] tells its caller after each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStep {
    /// Time after the step, s.
    pub t: f64,
    /// True pose after the step.
    pub pose: Pose2,
    /// Speed of the centre of gravity over the step, m/s.
    pub speed_mps: f64,
    pub phase: DrivePhase,
    /// Passes driven end to end so far.
    pub passes_done: usize,
    /// Progress along the current phase's reference, 0..1.
    pub progress: f64,
}

/// Drives `passes` in order from `start` against the simulated plant (seeded) and returns the
/// log with the report's metrics.
pub fn drive_passes(
    world: &PlanningWorld,
    passes: &[Pass],
    start: Pose2,
    cfg: &UgvConfig,
    seed: u64,
) -> Result<DriveLog, DriveError> {
    drive_passes_paced(world, passes, start, cfg, seed, &mut |_| true)
}

/// [`drive_passes`] with a hook called after every control step: an agent runtime paces the
/// drive to its clock there and reports the vehicle. The drive stops early (with a failure in
/// the log) when the hook returns `false`.
pub fn drive_passes_paced(
    world: &PlanningWorld,
    passes: &[Pass],
    start: Pose2,
    cfg: &UgvConfig,
    seed: u64,
    on_step: &mut dyn FnMut(&DriveStep) -> bool,
) -> Result<DriveLog, DriveError> {
    drive_passes_against(world, None, None, passes, start, cfg, seed, on_step)
}

/// The true ground's gradient at a position, `[dz/dx, dz/dy]`.
pub type SlopeFn<'a> = &'a dyn Fn(f64, f64) -> [f64; 2];

/// [`drive_passes_paced`] planned in `world` (the map's) while the collisions that count,
/// `collisions_truth`, are those with `truth`'s obstacles (the rows as they really stand; the
/// planning world's when `None`), and the plant feels the slope of the ground `slope` gives
/// (flat when `None`). The autopilot never sees `truth` nor `slope`.
#[allow(clippy::too_many_arguments)]
pub fn drive_passes_against(
    world: &PlanningWorld,
    truth: Option<&PlanningWorld>,
    slope: Option<SlopeFn<'_>>,
    passes: &[Pass],
    start: Pose2,
    cfg: &UgvConfig,
    seed: u64,
    on_step: &mut dyn FnMut(&DriveStep) -> bool,
) -> Result<DriveLog, DriveError> {
    let mut ap = UgvAutopilot::new(world, passes, start, cfg, seed)?;
    let mut plant = UgvSim::new(cfg.vehicle, cfg.noise, start, seed ^ 0x0005_EED0_F1A7);
    let p = cfg.vehicle;
    let mut log = DriveLog::empty();
    let mut tally = Tally::new(world, truth, p.footprint(), start);
    let mut step = 0usize;
    loop {
        let t = step as f64 * cfg.dt;
        if t > cfg.max_sim_time {
            log.failure = Some(format!(
                "simulation time limit {} s reached",
                cfg.max_sim_time
            ));
            break;
        }
        let m = plant.measure();
        let out = match ap.step(&m) {
            Ok(o) => o,
            Err(e) => {
                log.failure = Some(e.to_string());
                break;
            }
        };
        if out.phase == DrivePhase::Done {
            break;
        }
        let c = out.cmd;
        let lim = out.limited;
        log.steer_angle_limited_steps += usize::from(lim.steer_angle);
        log.steer_rate_limited_steps += usize::from(lim.steer_rate);
        log.wheel_speed_limited_steps += usize::from(lim.wheel_speed);
        log.limit_violations += limit_violations(&p, &c, &tally.prev_cmd, cfg.dt);
        tally.prev_cmd = c;
        // the wheel speeds take effect at the steering the plant has now
        let speeds = c.wheel_omega.map(|w| w * p.wheel_radius);
        if let Some(before) = plant.ground_truth() {
            log.wheel_qp_residual_max = log
                .wheel_qp_residual_max
                .max(slip_residual(&before.wheel_angles, &speeds));
        }
        if let (Some(slope), Some(now)) = (slope, plant.ground_truth()) {
            plant.set_slope(slope(now.pose.x, now.pose.y));
        }
        plant.apply(&c, cfg.dt)?;
        step += 1;
        let Some(truth) = plant.ground_truth() else {
            break;
        };
        let pose = truth.pose;
        log.slip_lateral_max_mps = log.slip_lateral_max_mps.max(truth.lateral_slip_mps.abs());
        let moved = dist(pose.xy(), tally.prev_pose.xy());
        log.distance_m += moved;
        tally.prev_pose = pose;
        let view = DriveStep {
            t: step as f64 * cfg.dt,
            pose,
            speed_mps: moved / cfg.dt,
            phase: out.phase,
            passes_done: out.passes_done,
            progress: out.progress,
        };
        if !on_step(&view) {
            log.failure = Some("stopped by the caller".into());
            break;
        }
        log.slip_end_of_step_max = log
            .slip_end_of_step_max
            .max(slip_residual(&truth.wheel_angles, &speeds));
        tally.count(&mut log, &ap, pose, out.phase);
        if step.is_multiple_of(cfg.log_every.max(1)) {
            log.record(step as f64 * cfg.dt, pose, out.phase, &c, &truth);
        }
    }
    log.passes_done = ap.passes_done();
    log.cte_rms_m = tally.cte_rms();
    log.sim_time_s = step as f64 * cfg.dt;
    log.turns = ap.turns().to_vec();
    Ok(log)
}

/// Commands beyond the steering angle, the steering rate and the wheel speed limits (one count
/// for each kind a command breaks).
fn limit_violations(
    p: &VehicleParams,
    c: &ActuatorCommand,
    prev: &ActuatorCommand,
    dt: f64,
) -> usize {
    let tol = 1e-9;
    let mut n = 0;
    let rate_lim = p.max_steer_rate * dt + tol;
    if c.delta_f.abs() > p.max_steer + tol || c.delta_r.abs() > p.max_steer + tol {
        n += 1;
    }
    if (c.delta_f - prev.delta_f).abs() > rate_lim || (c.delta_r - prev.delta_r).abs() > rate_lim {
        n += 1;
    }
    if c.wheel_omega
        .iter()
        .any(|w| w.abs() > p.max_wheel_speed + tol)
    {
        n += 1;
    }
    n
}

/// The state the metrics need between steps: contact and exit edges, the cross-track sums, the
/// previous command and pose.
struct Tally<'w> {
    world: &'w PlanningWorld,
    truth: Option<&'w PlanningWorld>,
    body: Footprint,
    cte_sq: f64,
    cte_n: usize,
    in_collision: bool,
    in_true_collision: bool,
    outside: bool,
    prev_cmd: ActuatorCommand,
    prev_pose: Pose2,
}

impl<'w> Tally<'w> {
    fn new(
        world: &'w PlanningWorld,
        truth: Option<&'w PlanningWorld>,
        body: Footprint,
        start: Pose2,
    ) -> Self {
        Self {
            world,
            truth,
            body,
            cte_sq: 0.0,
            cte_n: 0,
            in_collision: false,
            in_true_collision: false,
            outside: false,
            prev_cmd: ActuatorCommand::default(),
            prev_pose: start,
        }
    }

    /// Counts collision onsets, turning-area exits in turns and the cross-track error inside the
    /// rows at the true pose after a step.
    fn count(&mut self, log: &mut DriveLog, ap: &UgvAutopilot<'_>, pose: Pose2, phase: DrivePhase) {
        let coll = self.world.collides(&self.body, pose);
        if coll && !self.in_collision {
            log.collisions_map += 1;
        }
        self.in_collision = coll;
        let true_coll = match self.truth {
            Some(t) => t.collides(&self.body, pose),
            None => coll,
        };
        if true_coll && !self.in_true_collision {
            log.collisions_truth += 1;
        }
        self.in_true_collision = true_coll;
        match phase {
            DrivePhase::Turn { area, .. } if area != usize::MAX => {
                let inside = self.world.footprint_inside_area(&self.body, pose, area);
                if !inside && !self.outside {
                    log.turning_area_exits += 1;
                }
                self.outside = !inside;
            }
            DrivePhase::Row { pass } => {
                self.outside = false;
                if let Some((d, inside)) = ap
                    .pass_line(pass)
                    .and_then(|l| polyline_offset(l, pose.xy()))
                    && inside
                {
                    log.cte_max_m = log.cte_max_m.max(d.abs());
                    self.cte_sq += d * d;
                    self.cte_n += 1;
                }
            }
            _ => self.outside = false,
        }
    }

    fn cte_rms(&self) -> f64 {
        if self.cte_n > 0 {
            (self.cte_sq / self.cte_n as f64).sqrt()
        } else {
            0.0
        }
    }
}
