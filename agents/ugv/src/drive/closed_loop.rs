//! The closed loop: [`drive_passes_on`] runs the [`UgvAutopilot`] on a plant it is handed (the
//! vehicle seam, [`UgvPlant`]) and counts the report's metrics at the plant's true pose when
//! it knows one (a simulation), else at its measured pose: against the true world when one is
//! given (the rows as they stand) and against the planning world (the rows as the map has
//! them). [`drive_passes`] does the same against a fresh seeded [`UgvSim`] on flat ground, for
//! tests, benchmarks and examples; nothing in the autopilot builds a plant.

use super::autopilot::UgvAutopilot;
use super::log::DriveLog;
use super::reference::polyline_offset;
use super::{DriveError, DrivePhase, Pass, UgvConfig};
use crate::control::slip_residual;
use crate::kinematics::VehicleParams;
use crate::plant::{ActuatorCommand, UgvPlant, UgvSim};
use crate::world::{Footprint, PlanningWorld, Pose2};
use vigna_domain::geometry::dist;

/// What [`drive_passes_on`] tells its caller after each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStep {
    /// Time after the step, s (the plant's clock, from the drive's start).
    pub t: f64,
    /// True pose after the step (the measured pose on a plant without ground truth).
    pub pose: Pose2,
    /// Speed of the centre of gravity over the step, m/s.
    pub speed_mps: f64,
    pub phase: DrivePhase,
    /// Passes driven end to end so far.
    pub passes_done: usize,
    /// Progress along the current phase's reference, 0..1.
    pub progress: f64,
}

/// The worlds a drive is planned in and judged against.
#[derive(Debug, Clone, Copy)]
pub struct DriveWorld<'w> {
    /// The planning world, built from the published map: the autopilot plans in it, and
    /// `collisions_map` and the turning-area exits are counted against it.
    pub planning: &'w PlanningWorld,
    /// The rows as they really stand, for `collisions_truth` (the planning world's when
    /// `None`). The autopilot never sees it.
    pub truth: Option<&'w PlanningWorld>,
}

impl<'w> DriveWorld<'w> {
    /// The map is all there is.
    pub fn map_only(planning: &'w PlanningWorld) -> Self {
        Self {
            planning,
            truth: None,
        }
    }
}

/// The simulated plant a drive from `start` with `seed` runs against in [`drive_passes`]: the
/// vehicle of `cfg` with its noise, seeded apart from the autopilot.
pub fn sim_ugv(cfg: &UgvConfig, start: Pose2, seed: u64) -> UgvSim {
    UgvSim::new(cfg.vehicle, cfg.noise, start, seed ^ 0x0005_EED0_F1A7)
}

/// Drives `passes` in order from `start` against a fresh simulated plant ([`sim_ugv`], flat
/// ground) and returns the log with the report's metrics.
pub fn drive_passes(
    world: &PlanningWorld,
    passes: &[Pass],
    start: Pose2,
    cfg: &UgvConfig,
    seed: u64,
) -> Result<DriveLog, DriveError> {
    let mut plant = sim_ugv(cfg, start, seed);
    drive_passes_on(
        &mut plant,
        DriveWorld::map_only(world),
        passes,
        start,
        cfg,
        seed,
        &mut |_| true,
    )
}

/// Drives `passes` in order from `start` (where the caller believes the vehicle is) on
/// `plant`, planned in `world.planning` with the autopilot seeded by `seed`. `on_step` is
/// called after every control step: an agent runtime paces the drive to its clock there and
/// reports the vehicle; the drive stops early (with a failure in the log) when it returns
/// `false`.
pub fn drive_passes_on(
    plant: &mut dyn UgvPlant,
    world: DriveWorld<'_>,
    passes: &[Pass],
    start: Pose2,
    cfg: &UgvConfig,
    seed: u64,
    on_step: &mut dyn FnMut(&DriveStep) -> bool,
) -> Result<DriveLog, DriveError> {
    let mut ap = UgvAutopilot::new(world.planning, passes, start, cfg, seed)?;
    let p = cfg.vehicle;
    let mut log = DriveLog::empty();
    let mut tally = Tally::new(world, p.footprint(), start);
    let t0 = plant.time_s();
    let mut step = 0usize;
    loop {
        let t = plant.time_s() - t0;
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
        plant.apply(&c, cfg.dt)?;
        step += 1;
        let t = plant.time_s() - t0;
        let truth = plant.ground_truth();
        // without a ground truth (a real vehicle) the figures are taken on its own estimate
        let (pose, delta_act, omega_act) = match &truth {
            Some(tr) => (tr.pose, [tr.delta_f, tr.delta_r], tr.wheel_omega),
            None => {
                let m = plant.measure();
                (m.pose, [m.delta_f, m.delta_r], m.wheel_omega)
            }
        };
        if let Some(tr) = &truth {
            log.slip_lateral_max_mps = log.slip_lateral_max_mps.max(tr.lateral_slip_mps.abs());
            log.slip_end_of_step_max = log
                .slip_end_of_step_max
                .max(slip_residual(&tr.wheel_angles, &speeds));
        }
        let moved = dist(pose.xy(), tally.prev_pose.xy());
        log.distance_m += moved;
        tally.prev_pose = pose;
        let view = DriveStep {
            t,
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
        tally.count(&mut log, &ap, pose, out.phase);
        if step.is_multiple_of(cfg.log_every.max(1)) {
            log.record(t, pose, out.phase, &c, delta_act, omega_act);
        }
    }
    log.passes_done = ap.passes_done();
    log.cte_rms_m = tally.cte_rms();
    log.sim_time_s = plant.time_s() - t0;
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
    fn new(world: DriveWorld<'w>, body: Footprint, start: Pose2) -> Self {
        Self {
            world: world.planning,
            truth: world.truth,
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
