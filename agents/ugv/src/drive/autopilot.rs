//! The step-wise autopilot: validates the passes, keeps the phase (row, turn, done), plans each
//! turn when it begins, tracks the phase's reference with the steering law (eqs. 24–26), limits
//! the speed slew and steering rate, and distributes the speed to the wheels with the QP.

use serde::{Deserialize, Serialize};
use vigna_domain::geometry::dist;

use super::reference::{RefSegment, row_reference};
use super::tracker::PathTracker;
use super::{DriveError, DrivePhase, Pass, UgvConfig};
use crate::control::{SteeringCommand, WheelQp, steering_law_ff};
use crate::kinematics::wrap_angle;
use crate::plant::{ActuatorCommand, Measurement};
use crate::world::{PlanningWorld, Pose2};

/// An event of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AutopilotEvent {
    /// A pass was driven end to end.
    PassDone(usize),
    /// A turn was planned.
    TurnPlanned(TurnInfo),
}

/// How a turn was planned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TurnInfo {
    /// Pass the turn leads into.
    pub to_pass: usize,
    /// Turning area.
    pub area: usize,
    /// RRT* path length (m).
    pub rrt_length_m: f64,
    /// Changes of direction in the RRT* path (multi-point manoeuvre when > 0).
    pub cusps: usize,
    /// RRT* iterations used.
    pub rrt_iterations: usize,
    /// Reference nodes from the RRT* (the paper's yellow diamonds).
    pub waypoints: Vec<Pose2>,
    /// `true` when the DWA produced the reference, `false` when it fell back to the RRT* path.
    pub dwa_reference: bool,
    /// Why the DWA reference was not used.
    pub dwa_failure: Option<String>,
    /// Reference length (m).
    pub reference_length_m: f64,
}

/// One step's output of the autopilot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AutopilotOutput {
    /// Command to send to the vehicle.
    pub cmd: ActuatorCommand,
    /// Phase after this step.
    pub phase: DrivePhase,
    /// Passes driven end to end so far.
    pub passes_done: usize,
    /// Progress along the current phase's reference, 0..1.
    pub progress: f64,
    /// Steering law output (before rate limiting).
    pub steering: SteeringCommand,
    /// Desired CoG speed (m/s).
    pub v_des: f64,
    /// No-slip residual of the commanded wheel speeds at the measured steering (eq. 33).
    pub slip_residual: f64,
    /// Lateral error to the reference (m).
    pub lateral_error: f64,
    /// Which of the vehicle's limits the demand of this step was beyond, before the command
    /// was held to them.
    pub limited: LimitedDemand,
    /// Events of this step.
    pub events: Vec<AutopilotEvent>,
}

/// Which actuator limits a step's demand was beyond: the steering law's demand beyond the
/// vehicle's steering (a curvature beyond its largest, an axle angle beyond the limit), their change from the last command beyond the steering rate
/// limit, the no-slip wheel speeds of the demanded speed beyond the wheel speed limit. The
/// command sent is held to the limits; these say what the vehicle could not do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LimitedDemand {
    pub steer_angle: bool,
    pub steer_rate: bool,
    pub wheel_speed: bool,
}

/// The step-wise UGV autopilot: call [`UgvAutopilot::step`] once per control period with the
/// latest measurement and send the returned command.
pub struct UgvAutopilot<'w> {
    pub(super) world: &'w PlanningWorld,
    pub(super) passes: Vec<Pass>,
    pub(super) lines: Vec<Vec<[f64; 2]>>,
    pub(super) refs: Vec<RefSegment>,
    pub(super) cfg: UgvConfig,
    pub(super) seed: u64,
    pub(super) phase: DrivePhase,
    pub(super) tracker: Option<PathTracker>,
    pub(super) qp: WheelQp,
    pub(super) last_cmd: ActuatorCommand,
    pub(super) v_cmd: f64,
    pub(super) passes_done: usize,
    pub(super) turns: Vec<TurnInfo>,
}

impl std::fmt::Debug for UgvAutopilot<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UgvAutopilot")
            .field("phase", &self.phase)
            .field("passes_done", &self.passes_done)
            .finish()
    }
}

impl<'w> UgvAutopilot<'w> {
    /// Validates the passes and configuration. `start` decides whether the first pass is entered
    /// directly or through an approach manoeuvre planned at the first step.
    pub fn new(
        world: &'w PlanningWorld,
        passes: &[Pass],
        start: Pose2,
        cfg: &UgvConfig,
        seed: u64,
    ) -> Result<Self, DriveError> {
        if passes.is_empty() {
            return Err(DriveError::NoPasses);
        }
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(cfg.dt)
            || !ok(cfg.row_speed)
            || !ok(cfg.turn_speed)
            || !ok(cfg.accel)
            || !ok(cfg.max_sim_time)
        {
            return Err(DriveError::BadConfig(
                "dt, speeds, accel and max_sim_time must be positive",
            ));
        }
        if !(cfg.headland_extension.is_finite() && cfg.headland_extension >= 0.0) {
            return Err(DriveError::BadConfig("headland_extension"));
        }
        if !start.is_finite() {
            return Err(DriveError::BadMeasurement);
        }
        let mut lines = Vec::new();
        let mut refs = Vec::new();
        for (i, p) in passes.iter().enumerate() {
            let mut line: Vec<[f64; 2]> = Vec::new();
            for q in p.driving_line() {
                if !(q[0].is_finite() && q[1].is_finite()) {
                    return Err(DriveError::BadPass(i));
                }
                if line.last().is_none_or(|l| dist(*l, q) > 1e-6) {
                    line.push(q);
                }
            }
            if line.len() < 2 {
                return Err(DriveError::BadPass(i));
            }
            let r =
                row_reference(&line, cfg.headland_extension, 0.05).ok_or(DriveError::BadPass(i))?;
            lines.push(line);
            refs.push(r);
        }
        // A start on the first pass's reference (at its beginning, or anywhere along it, as when
        // a sortie resumes mid-row) enters that pass directly, tracking from the nearest point.
        let on_first = refs[0]
            .pts
            .iter()
            .enumerate()
            .map(|(k, r)| (k, dist(r.pose.xy(), start.xy()), r.pose.theta))
            .filter(|&(_, d, th)| {
                d <= cfg.start_tolerance && wrap_angle(th - start.theta).abs() <= 0.3
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _, _)| k);
        let (phase, tracker) = if let Some(k) = on_first {
            let mut t = PathTracker::new(vec![refs[0].clone()]);
            t.idx = k;
            (DrivePhase::Row { pass: 0 }, Some(t))
        } else {
            (
                DrivePhase::Turn {
                    to: 0,
                    area: usize::MAX,
                },
                None,
            )
        };
        Ok(Self {
            world,
            passes: passes.to_vec(),
            lines,
            refs,
            cfg: cfg.clone(),
            seed,
            phase,
            tracker,
            qp: WheelQp::new(cfg.vehicle, cfg.epsilon)?,
            last_cmd: ActuatorCommand::default(),
            v_cmd: 0.0,
            passes_done: 0,
            turns: Vec::new(),
        })
    }

    /// The current phase.
    pub fn phase(&self) -> DrivePhase {
        self.phase
    }
    /// Passes driven end to end.
    pub fn passes_done(&self) -> usize {
        self.passes_done
    }
    /// The turns planned so far.
    pub fn turns(&self) -> &[TurnInfo] {
        &self.turns
    }
    /// The passes (as given).
    pub fn passes(&self) -> &[Pass] {
        &self.passes
    }
    /// Centre line of pass `i` in driving order.
    pub fn pass_line(&self, i: usize) -> Option<&[[f64; 2]]> {
        self.lines.get(i).map(|l| l.as_slice())
    }

    /// One control step: measurement in, command out.
    pub fn step(&mut self, m: &Measurement) -> Result<AutopilotOutput, DriveError> {
        if !m.pose.is_finite() || !m.delta_f.is_finite() || !m.delta_r.is_finite() {
            return Err(DriveError::BadMeasurement);
        }
        let mut events = Vec::new();
        let p = self.cfg.vehicle;
        let dt = self.cfg.dt;
        let mut out_track = None;
        for _ in 0..4 {
            match self.phase {
                DrivePhase::Done => break,
                DrivePhase::Turn { to, area } if self.tracker.is_none() || area == usize::MAX => {
                    let (tr, info) = self.plan_turn(m, to)?;
                    self.phase = DrivePhase::Turn {
                        to,
                        area: info.area,
                    };
                    self.tracker = Some(tr);
                    events.push(AutopilotEvent::TurnPlanned(info.clone()));
                    self.turns.push(info);
                }
                _ => {}
            }
            let (vmax, tracker) = match (self.phase, self.tracker.as_mut()) {
                (DrivePhase::Row { .. }, Some(t)) => (self.cfg.row_speed, t),
                (DrivePhase::Turn { .. }, Some(t)) => (self.cfg.turn_speed, t),
                _ => break,
            };
            let o = tracker.step(m.pose, vmax, self.cfg.accel, self.v_cmd);
            if !o.finished {
                out_track = Some(o);
                break;
            }
            // phase transition
            match self.phase {
                DrivePhase::Row { pass } => {
                    self.passes_done += 1;
                    events.push(AutopilotEvent::PassDone(pass));
                    if pass + 1 < self.refs.len() {
                        self.phase = DrivePhase::Turn {
                            to: pass + 1,
                            area: usize::MAX,
                        };
                    } else {
                        self.phase = DrivePhase::Done;
                        self.tracker = None;
                    }
                }
                DrivePhase::Turn { to, .. } => {
                    self.phase = DrivePhase::Row { pass: to };
                    self.tracker = Some(PathTracker::new(vec![self.refs[to].clone()]));
                }
                DrivePhase::Done => {}
            }
        }
        let (steer, v_target, lat, progress) = match out_track {
            Some(o) => {
                let sc = steering_law_ff(
                    &p,
                    &self.cfg.gains,
                    o.d_e,
                    o.theta_e,
                    o.beta_ff,
                    o.kappa_ff,
                    o.dir as f64,
                );
                (sc, o.v_target, o.d_e, o.progress)
            }
            None => (
                SteeringCommand {
                    gamma: 0.0,
                    kappa: 0.0,
                    delta_f: self.last_cmd.delta_f,
                    delta_r: self.last_cmd.delta_r,
                    beyond_limit: false,
                },
                0.0,
                0.0,
                1.0,
            ),
        };
        // speed slew and steering rate limits on the commands
        let dv = self.cfg.accel * dt;
        self.v_cmd += (v_target - self.v_cmd).clamp(-dv, dv);
        let ds = p.max_steer_rate * dt * (1.0 - 1e-9);
        let tol = 1e-9;
        let mut limited = LimitedDemand {
            steer_angle: steer.beyond_limit,
            steer_rate: (steer.delta_f - self.last_cmd.delta_f).abs() > ds + tol
                || (steer.delta_r - self.last_cmd.delta_r).abs() > ds + tol,
            wheel_speed: false,
        };
        let df = (self.last_cmd.delta_f + (steer.delta_f - self.last_cmd.delta_f).clamp(-ds, ds))
            .clamp(-p.max_steer, p.max_steer);
        let dr = (self.last_cmd.delta_r + (steer.delta_r - self.last_cmd.delta_r).clamp(-ds, ds))
            .clamp(-p.max_steer, p.max_steer);
        // slow down while the actuated steering lags the command
        let lag = (df - m.delta_f).abs().max((dr - m.delta_r).abs());
        let v_q = self.v_cmd * (1.0 - (lag / 0.3).min(0.7));
        let ws = self.qp.solve(v_q, m.delta_f, m.delta_r)?;
        limited.wheel_speed = ws.speed_limited;
        let cmd = ActuatorCommand {
            delta_f: df,
            delta_r: dr,
            wheel_omega: ws.omega,
        };
        self.last_cmd = cmd;
        Ok(AutopilotOutput {
            cmd,
            phase: self.phase,
            passes_done: self.passes_done,
            progress,
            steering: steer,
            v_des: v_q,
            slip_residual: ws.slip_residual,
            lateral_error: lat,
            limited,
            events,
        })
    }
}
