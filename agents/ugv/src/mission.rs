//! Closed-loop pass driving: rows tracked with the steering law (eqs. 24–26) and the wheel QP
//! (eqs. 27–33); each headland turn planned with kinematic RRT* (eq. 22) inside the turning
//! area, refined by the DWA (eq. 23) into a reference, and tracked by the same controller.
//!
//! [`UgvAutopilot`] is the step-wise API (measurement in, actuator command out) an agent
//! runtime calls from its own loop; [`drive_passes`] runs it against the [`SimPlant`] and counts
//! the report's metrics from the simulation's ground truth.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::{
    QpError, SteeringCommand, SteeringGains, WheelQp, slip_residual, steering_law_ff,
};
use crate::dwa::{Dwa, DwaConfig, DwaState};
use crate::kinematics::{VehicleParams, curvature, side_slip, wrap_angle};
use crate::plant::{ActuatorCommand, Measurement, Plant, PlantError, PlantNoise, SimPlant};
use crate::rrt_star::{PlanError, PlannedPath, PlannerMode, RrtConfig, RrtStar};
use crate::world::{PlanningWorld, Pose2};

/// One pass: an inter-row centre polyline and the direction to drive it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pass {
    /// Centre line of the inter-row, from one row end to the other (≥ 2 points).
    pub centerline: Vec<[f64; 2]>,
    /// Drive from the last point to the first.
    pub reversed: bool,
}

impl Pass {
    /// The centre line in driving order.
    pub fn driving_line(&self) -> Vec<[f64; 2]> {
        let mut l = self.centerline.clone();
        if self.reversed {
            l.reverse();
        }
        l
    }
}

/// Mission settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UgvConfig {
    /// Vehicle.
    pub vehicle: VehicleParams,
    /// Steering-law gains.
    pub gains: SteeringGains,
    /// Slip tolerance ε of the wheel QP.
    pub epsilon: f64,
    /// Control period (s).
    pub dt: f64,
    /// Speed along the rows (m/s).
    pub row_speed: f64,
    /// Speed in the turns (m/s).
    pub turn_speed: f64,
    /// Acceleration and braking limit of the speed profile (m/s²).
    pub accel: f64,
    /// How far beyond each row end a pass starts and ends (m): the body must be clear of the row.
    pub headland_extension: f64,
    /// Kinematic RRT* settings for the turns (the turning area and bounds are set per turn).
    pub rrt: RrtConfig,
    /// Iterations to keep improving after the first turn solution.
    pub rrt_extra_iterations: usize,
    /// Refine each turn with the DWA (else track the RRT* path directly).
    pub use_dwa: bool,
    /// DWA settings (the turning area is set per turn).
    pub dwa: DwaConfig,
    /// Simulated plant noise.
    pub noise: PlantNoise,
    /// Simulation time limit (s).
    pub max_sim_time: f64,
    /// Keep every n-th step in the decimated logs.
    pub log_every: usize,
    /// Largest start offset from the first pass's reference (its start, or a point along it) that
    /// is driven without an approach turn (m).
    pub start_tolerance: f64,
}

impl Default for UgvConfig {
    fn default() -> Self {
        Self {
            vehicle: VehicleParams::default(),
            gains: SteeringGains::default(),
            epsilon: 1e-3,
            dt: 0.05,
            row_speed: 1.0,
            turn_speed: 0.5,
            accel: 0.5,
            headland_extension: 1.2,
            rrt: RrtConfig {
                max_iterations: 40_000,
                goal_tolerance: 0.2,
                heading_tolerance: 0.15,
                ..RrtConfig::default()
            },
            rrt_extra_iterations: 3000,
            use_dwa: true,
            dwa: DwaConfig {
                v_max: 0.5,
                ..DwaConfig::default()
            },
            noise: PlantNoise::default(),
            max_sim_time: 3600.0,
            log_every: 10,
            start_tolerance: 0.5,
        }
    }
}

/// Mission errors.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MissionError {
    /// No passes, or a pass with fewer than two distinct points.
    #[error("bad pass {0}: needs at least two distinct finite points")]
    BadPass(usize),
    /// No passes at all.
    #[error("no passes to drive")]
    NoPasses,
    /// Configuration out of range.
    #[error("bad configuration: {0}")]
    BadConfig(&'static str),
    /// A turn's start and goal are not in one turning area (or there is none).
    #[error("no turning area holds the turn into pass {0}")]
    NoTurningArea(usize),
    /// The planner failed.
    #[error("turn into pass {pass}: {err}")]
    Plan {
        /// Pass the turn leads into.
        pass: usize,
        /// Planner error.
        err: PlanError,
    },
    /// The QP failed.
    #[error("wheel QP: {0}")]
    Qp(#[from] QpError),
    /// The plant refused a command.
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    /// A non-finite measurement.
    #[error("non-finite measurement")]
    BadMeasurement,
}

/// What the vehicle is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// Driving pass `pass` along its inter-row.
    Row {
        /// Pass index.
        pass: usize,
    },
    /// Turning (or approaching) into pass `to` inside turning area `area`.
    Turn {
        /// Pass the turn leads into.
        to: usize,
        /// Turning area index (`usize::MAX` until planned).
        area: usize,
    },
    /// All passes done.
    Done,
}

/// (pose, side-slip, curvature) of one reference sample.
type RefSample = (Pose2, f64, f64);

#[derive(Debug, Clone, Copy)]
struct RefPoint {
    pose: Pose2,
    s: f64,
    beta: f64,
    kappa: f64,
}

#[derive(Debug, Clone)]
struct RefSegment {
    pts: Vec<RefPoint>,
    dir: i8,
    length: f64,
}

fn build_segment(poses: &[(Pose2, f64, f64)], dir: i8) -> Option<RefSegment> {
    if poses.len() < 2 {
        return None;
    }
    let mut pts = Vec::with_capacity(poses.len());
    let mut s = 0.0;
    for (k, &(pose, beta, kappa)) in poses.iter().enumerate() {
        if k > 0 {
            let q = poses[k - 1].0;
            s += (pose.x - q.x).hypot(pose.y - q.y);
        }
        pts.push(RefPoint {
            pose,
            s,
            beta,
            kappa,
        });
    }
    (s > 1e-6).then_some(RefSegment {
        pts,
        dir,
        length: s,
    })
}

/// Densifies a polyline (driving order) into forward reference points every `ds` m, extended
/// by `ext` m at both ends.
fn row_reference(line: &[[f64; 2]], ext: f64, ds: f64) -> Option<RefSegment> {
    let n = line.len();
    let d0 = [line[1][0] - line[0][0], line[1][1] - line[0][1]];
    let d1 = [
        line[n - 1][0] - line[n - 2][0],
        line[n - 1][1] - line[n - 2][1],
    ];
    let l0 = d0[0].hypot(d0[1]);
    let l1 = d1[0].hypot(d1[1]);
    if l0 < 1e-9 || l1 < 1e-9 {
        return None;
    }
    let mut pts = vec![[line[0][0] - ext * d0[0] / l0, line[0][1] - ext * d0[1] / l0]];
    pts.extend_from_slice(line);
    pts.push([
        line[n - 1][0] + ext * d1[0] / l1,
        line[n - 1][1] + ext * d1[1] / l1,
    ]);
    let mut poses = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        if len < 1e-9 {
            continue;
        }
        let th = (b[1] - a[1]).atan2(b[0] - a[0]);
        let k = ((len / ds).ceil() as usize).max(1);
        for j in 0..k {
            let t = j as f64 / k as f64;
            poses.push((
                Pose2::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), th),
                0.0,
                0.0,
            ));
        }
    }
    let last = pts[pts.len() - 1];
    let th = poses.last().map_or(0.0, |p: &(Pose2, f64, f64)| p.0.theta);
    poses.push((Pose2::new(last[0], last[1], th), 0.0, 0.0));
    build_segment(&poses, 1)
}

/// Signed lateral offset of `p` from a polyline (positive to the left) and whether its projection
/// falls inside the polyline (not beyond either end).
pub fn polyline_offset(line: &[[f64; 2]], p: [f64; 2]) -> Option<(f64, bool)> {
    let mut best: Option<(f64, f64, bool)> = None;
    for (i, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l2 = d[0] * d[0] + d[1] * d[1];
        if l2 < 1e-18 {
            continue;
        }
        let t = ((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2;
        let inside = (t >= 0.0 || i > 0) && (t <= 1.0 || i + 2 < line.len());
        let tc = t.clamp(0.0, 1.0);
        let q = [a[0] + tc * d[0], a[1] + tc * d[1]];
        let dist = (p[0] - q[0]).hypot(p[1] - q[1]);
        let side = d[0] * (p[1] - a[1]) - d[1] * (p[0] - a[0]);
        let signed = if side >= 0.0 { dist } else { -dist };
        if best.is_none_or(|b| dist < b.0) {
            best = Some((dist, signed, inside && (0.0..=1.0).contains(&t)));
        }
    }
    best.map(|b| (b.1, b.2))
}

/// Path tracker over a sequence of direction segments.
#[derive(Debug, Clone)]
struct Tracker {
    segs: Vec<RefSegment>,
    seg: usize,
    idx: usize,
    stop_at_end: bool,
}

struct TrackOut {
    d_e: f64,
    theta_e: f64,
    beta_ff: f64,
    kappa_ff: f64,
    v_target: f64,
    dir: i8,
    finished: bool,
    progress: f64,
}

impl Tracker {
    fn new(segs: Vec<RefSegment>) -> Self {
        Self {
            segs,
            seg: 0,
            idx: 0,
            stop_at_end: true,
        }
    }

    fn total_length(&self) -> f64 {
        self.segs.iter().map(|s| s.length).sum()
    }

    fn end_pose(&self) -> Option<Pose2> {
        self.segs.last().and_then(|s| s.pts.last()).map(|p| p.pose)
    }

    fn step(&mut self, pose: Pose2, v_max: f64, accel: f64, v_now: f64) -> TrackOut {
        loop {
            let Some(seg) = self.segs.get(self.seg) else {
                return TrackOut {
                    d_e: 0.0,
                    theta_e: 0.0,
                    beta_ff: 0.0,
                    kappa_ff: 0.0,
                    v_target: 0.0,
                    dir: 1,
                    finished: true,
                    progress: 1.0,
                };
            };
            // nearest point, searching forward from the last one
            let hi = (self.idx + 200).min(seg.pts.len());
            let mut best = (f64::INFINITY, self.idx);
            for k in self.idx..hi {
                let q = seg.pts[k].pose;
                let d = (q.x - pose.x).hypot(q.y - pose.y);
                if d < best.0 {
                    best = (d, k);
                }
            }
            self.idx = best.1;
            let r = seg.pts[self.idx];
            let last = seg.pts[seg.pts.len() - 1];
            let remaining = seg.length - r.s;
            // has the vehicle reached or passed the segment end?
            let (s, c) = last.pose.theta.sin_cos();
            let mdir = seg.dir as f64;
            let along = ((pose.x - last.pose.x) * c + (pose.y - last.pose.y) * s) * mdir;
            let is_last = self.seg + 1 == self.segs.len();
            let tol = if is_last && !self.stop_at_end {
                0.0
            } else {
                -0.02
            };
            if (self.idx + 1 >= seg.pts.len() && along >= tol || along >= 0.0 && remaining < 0.3)
                && (v_now.abs() < 0.08 || !is_last || !self.stop_at_end)
            {
                self.seg += 1;
                self.idx = 0;
                continue;
            }
            let (sr, cr) = r.pose.theta.sin_cos();
            let d_e = -(pose.x - r.pose.x) * sr + (pose.y - r.pose.y) * cr;
            let theta_e = wrap_angle(pose.theta - r.pose.theta);
            // feed-forward from a point a little ahead (steering lag)
            let ahead_s = r.s + v_max.abs() * 0.3;
            let ahead = seg.pts[self.idx..]
                .iter()
                .find(|p| p.s >= ahead_s)
                .copied()
                .unwrap_or(last);
            let stop_needed = !is_last || self.stop_at_end;
            let v_profile = if stop_needed {
                (2.0 * accel * remaining.max(0.0)).sqrt() + 0.04
            } else {
                f64::INFINITY
            };
            let done_before: f64 = self.segs[..self.seg].iter().map(|s| s.length).sum();
            let total = self.total_length().max(1e-9);
            return TrackOut {
                d_e,
                theta_e,
                beta_ff: ahead.beta,
                kappa_ff: ahead.kappa,
                v_target: mdir * v_max.min(v_profile),
                dir: seg.dir,
                finished: false,
                progress: ((done_before + r.s) / total).clamp(0.0, 1.0),
            };
        }
    }
}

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
    pub phase: Phase,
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
    /// Events of this step.
    pub events: Vec<AutopilotEvent>,
}

/// The step-wise UGV autopilot: call [`UgvAutopilot::step`] once per control period with the
/// latest measurement and send the returned command.
pub struct UgvAutopilot<'w> {
    world: &'w PlanningWorld,
    passes: Vec<Pass>,
    lines: Vec<Vec<[f64; 2]>>,
    refs: Vec<RefSegment>,
    cfg: UgvConfig,
    seed: u64,
    phase: Phase,
    tracker: Option<Tracker>,
    qp: WheelQp,
    last_cmd: ActuatorCommand,
    v_cmd: f64,
    passes_done: usize,
    turns: Vec<TurnInfo>,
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
    ) -> Result<Self, MissionError> {
        if passes.is_empty() {
            return Err(MissionError::NoPasses);
        }
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(cfg.dt)
            || !ok(cfg.row_speed)
            || !ok(cfg.turn_speed)
            || !ok(cfg.accel)
            || !ok(cfg.max_sim_time)
        {
            return Err(MissionError::BadConfig(
                "dt, speeds, accel and max_sim_time must be positive",
            ));
        }
        if !(cfg.headland_extension.is_finite() && cfg.headland_extension >= 0.0) {
            return Err(MissionError::BadConfig("headland_extension"));
        }
        if !start.is_finite() {
            return Err(MissionError::BadMeasurement);
        }
        let mut lines = Vec::new();
        let mut refs = Vec::new();
        for (i, p) in passes.iter().enumerate() {
            let mut line: Vec<[f64; 2]> = Vec::new();
            for q in p.driving_line() {
                if !(q[0].is_finite() && q[1].is_finite()) {
                    return Err(MissionError::BadPass(i));
                }
                if line
                    .last()
                    .is_none_or(|l| (l[0] - q[0]).hypot(l[1] - q[1]) > 1e-6)
                {
                    line.push(q);
                }
            }
            if line.len() < 2 {
                return Err(MissionError::BadPass(i));
            }
            let r = row_reference(&line, cfg.headland_extension, 0.05)
                .ok_or(MissionError::BadPass(i))?;
            lines.push(line);
            refs.push(r);
        }
        // A start on the first pass's reference (at its beginning, or anywhere along it, as when
        // a sortie resumes mid-row) enters that pass directly, tracking from the nearest point.
        let on_first = refs[0]
            .pts
            .iter()
            .enumerate()
            .map(|(k, r)| {
                (
                    k,
                    (r.pose.x - start.x).hypot(r.pose.y - start.y),
                    r.pose.theta,
                )
            })
            .filter(|&(_, d, th)| {
                d <= cfg.start_tolerance && wrap_angle(th - start.theta).abs() <= 0.3
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _, _)| k);
        let (phase, tracker) = if let Some(k) = on_first {
            let mut t = Tracker::new(vec![refs[0].clone()]);
            t.idx = k;
            (Phase::Row { pass: 0 }, Some(t))
        } else {
            (
                Phase::Turn {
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
    pub fn phase(&self) -> Phase {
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

    fn plan_turn(
        &mut self,
        m: &Measurement,
        to: usize,
    ) -> Result<(Tracker, TurnInfo), MissionError> {
        let goal = self.refs[to].pts[0].pose;
        let area = self
            .world
            .turning_area_at(goal.xy())
            .ok_or(MissionError::NoTurningArea(to))?;
        let poly = &self.world.turning_areas()[area];
        let mut bmin = [f64::INFINITY; 2];
        let mut bmax = [f64::NEG_INFINITY; 2];
        for p in poly {
            for k in 0..2 {
                bmin[k] = bmin[k].min(p[k]);
                bmax[k] = bmax[k].max(p[k]);
            }
        }
        let rcfg = RrtConfig {
            turning_area: Some(area),
            bounds: Some((bmin, bmax)),
            vehicle: self.cfg.vehicle,
            ..self.cfg.rrt.clone()
        };
        let seed = self
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(to as u64);
        // plan from the measured pose; if tracking left it just outside the area, from the
        // nominal end of the previous reference
        let mut starts = vec![m.pose];
        if let Some(e) = self.tracker.as_ref().and_then(|t| t.end_pose()) {
            starts.push(e);
        }
        let mut last_err = PlanError::StartInvalid;
        for start in starts {
            let mut t = match RrtStar::new(
                self.world,
                PlannerMode::Kinematic,
                rcfg.clone(),
                start,
                goal,
                seed,
            ) {
                Ok(t) => t,
                Err(e) => {
                    last_err = e;
                    continue;
                }
            };
            t.run_until(rcfg.max_iterations, |t| t.best_cost().is_some());
            if t.best_cost().is_some() {
                t.run_until(self.cfg.rrt_extra_iterations, |_| false);
            }
            let Some(path) = t.best_path_shortcut() else {
                last_err = PlanError::NoPath {
                    iterations: t.iterations(),
                    nodes: t.node_count(),
                };
                continue;
            };
            let (segs, dwa_failure) = if self.cfg.use_dwa {
                match self.dwa_reference(m, &path, area, goal) {
                    Ok(s) => (s, None),
                    Err(e) => (rrt_reference(&path), Some(e)),
                }
            } else {
                (rrt_reference(&path), Some("DWA disabled".into()))
            };
            let dwa_ok = dwa_failure.is_none();
            let info = TurnInfo {
                to_pass: to,
                area,
                rrt_length_m: path.length,
                cusps: path.cusps,
                rrt_iterations: t.iterations(),
                waypoints: path.waypoints.clone(),
                dwa_reference: dwa_ok,
                dwa_failure,
                reference_length_m: segs.iter().map(|s| s.length).sum(),
            };
            return Ok((Tracker::new(segs), info));
        }
        Err(MissionError::Plan {
            pass: to,
            err: last_err,
        })
    }

    /// Runs the DWA on the nominal model from the current state through the RRT* path; an error
    /// says why it could not reach the goal.
    fn dwa_reference(
        &self,
        m: &Measurement,
        path: &PlannedPath,
        area: usize,
        goal: Pose2,
    ) -> Result<Vec<RefSegment>, String> {
        let p = self.cfg.vehicle;
        let dcfg = DwaConfig {
            turning_area: Some(area),
            v_max: self.cfg.turn_speed,
            ..self.cfg.dwa
        };
        let dwa = Dwa::new(dcfg, p);
        let dense = path.densify(0.05);
        // split the RRT* path into direction segments
        let mut psegs: Vec<(i8, Vec<Pose2>)> = Vec::new();
        for (k, &(pose, dir, _)) in dense.iter().enumerate() {
            if k == 0 {
                continue;
            }
            match psegs.last_mut() {
                Some((d, v)) if *d == dir => v.push(pose),
                _ => psegs.push((dir, vec![dense[k - 1].0, pose])),
            }
        }
        let mut state = DwaState {
            pose: m.pose,
            v: 0.0,
            delta_f: m.delta_f,
            delta_r: m.delta_r,
        };
        let mut out: Vec<RefSegment> = Vec::new();
        let mut budget =
            ((path.length * 3.0 / (self.cfg.turn_speed * dcfg.dt)) as usize).max(200) + 400;
        let nseg = psegs.len();
        for (si, (dir, pts)) in psegs.iter().enumerate() {
            let Some(&last) = pts.last() else {
                return Err("empty path segment".into());
            };
            let is_last = si + 1 == nseg;
            let target_end = if is_last { goal } else { last };
            let mut rec: Vec<(Pose2, f64, f64)> = vec![(
                state.pose,
                side_slip(&p, state.delta_f, state.delta_r),
                curvature(&p, state.delta_f, state.delta_r),
            )];
            let mut idx = 0usize;
            let mut stalled = 0usize;
            loop {
                if budget == 0 {
                    return Err(format!(
                        "step budget spent at {:?}, segment {si}, {:.2} m from its end",
                        state.pose,
                        (target_end.x - state.pose.x).hypot(target_end.y - state.pose.y)
                    ));
                }
                budget -= 1;
                // progress along this segment
                let hi = (idx + 60).min(pts.len());
                let mut best = (f64::INFINITY, idx);
                for (k, q) in pts.iter().enumerate().take(hi).skip(idx) {
                    let d = (q.x - state.pose.x).hypot(q.y - state.pose.y);
                    if d < best.0 {
                        best = (d, k);
                    }
                }
                idx = best.1;
                let d_end = (target_end.x - state.pose.x).hypot(target_end.y - state.pose.y);
                let head_err = wrap_angle(target_end.theta - state.pose.theta).abs();
                let reached = if is_last {
                    d_end < 0.1 && head_err < 0.15
                } else {
                    d_end < 0.06 && head_err < 0.1
                };
                if reached && state.v.abs() < 0.1 {
                    break;
                }
                // stalled next to the end: accept, the tracker of the next phase absorbs the rest
                stalled = if state.v.abs() < 0.02 { stalled + 1 } else { 0 };
                if stalled > 20 && d_end < 0.25 && head_err < 0.25 {
                    break;
                }
                let look = (idx + 10).min(pts.len() - 1);
                let local = if look + 1 >= pts.len() {
                    target_end
                } else {
                    pts[look]
                };
                let remaining = 0.05 * (pts.len() - 1 - idx) as f64;
                let v_limit = (2.0 * self.cfg.accel * remaining.max(d_end)).sqrt() + 0.03;
                let cmd = match dwa.step_limited(self.world, &state, local, *dir, v_limit) {
                    Ok(c) => c,
                    Err(e) => {
                        return Err(format!("{e} at {:?}, segment {si}", state.pose));
                    }
                };
                state.pose = crate::kinematics::integrate(
                    &p,
                    state.pose,
                    cmd.v,
                    cmd.delta_f,
                    cmd.delta_r,
                    dcfg.dt,
                );
                state.v = cmd.v;
                state.delta_f = cmd.delta_f;
                state.delta_r = cmd.delta_r;
                rec.push((
                    state.pose,
                    side_slip(&p, cmd.delta_f, cmd.delta_r),
                    curvature(&p, cmd.delta_f, cmd.delta_r),
                ));
            }
            if let Some(seg) = build_segment(&rec, *dir) {
                out.push(seg);
            }
        }
        if out.is_empty() {
            Err("no reference produced".into())
        } else {
            Ok(out)
        }
    }

    /// One control step: measurement in, command out.
    pub fn step(&mut self, m: &Measurement) -> Result<AutopilotOutput, MissionError> {
        if !m.pose.is_finite() || !m.delta_f.is_finite() || !m.delta_r.is_finite() {
            return Err(MissionError::BadMeasurement);
        }
        let mut events = Vec::new();
        let p = self.cfg.vehicle;
        let dt = self.cfg.dt;
        let mut out_track = None;
        for _ in 0..4 {
            match self.phase {
                Phase::Done => break,
                Phase::Turn { to, area } if self.tracker.is_none() || area == usize::MAX => {
                    let (tr, info) = self.plan_turn(m, to)?;
                    self.phase = Phase::Turn {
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
                (Phase::Row { .. }, Some(t)) => (self.cfg.row_speed, t),
                (Phase::Turn { .. }, Some(t)) => (self.cfg.turn_speed, t),
                _ => break,
            };
            let o = tracker.step(m.pose, vmax, self.cfg.accel, self.v_cmd);
            if !o.finished {
                out_track = Some(o);
                break;
            }
            // phase transition
            match self.phase {
                Phase::Row { pass } => {
                    self.passes_done += 1;
                    events.push(AutopilotEvent::PassDone(pass));
                    if pass + 1 < self.refs.len() {
                        self.phase = Phase::Turn {
                            to: pass + 1,
                            area: usize::MAX,
                        };
                    } else {
                        self.phase = Phase::Done;
                        self.tracker = None;
                    }
                }
                Phase::Turn { to, .. } => {
                    self.phase = Phase::Row { pass: to };
                    self.tracker = Some(Tracker::new(vec![self.refs[to].clone()]));
                }
                Phase::Done => {}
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
        let df = (self.last_cmd.delta_f + (steer.delta_f - self.last_cmd.delta_f).clamp(-ds, ds))
            .clamp(-p.max_steer, p.max_steer);
        let dr = (self.last_cmd.delta_r + (steer.delta_r - self.last_cmd.delta_r).clamp(-ds, ds))
            .clamp(-p.max_steer, p.max_steer);
        // slow down while the actuated steering lags the command
        let lag = (df - m.delta_f).abs().max((dr - m.delta_r).abs());
        let v_q = self.v_cmd * (1.0 - (lag / 0.3).min(0.7));
        let ws = self.qp.solve(v_q, m.delta_f, m.delta_r)?;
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
            events,
        })
    }
}

fn rrt_reference(path: &PlannedPath) -> Vec<RefSegment> {
    let dense = path.densify(0.05);
    let mut segs: Vec<(i8, Vec<RefSample>)> = Vec::new();
    for (k, &(pose, dir, kap)) in dense.iter().enumerate() {
        if k == 0 {
            continue;
        }
        match segs.last_mut() {
            Some((d, v)) if *d == dir => v.push((pose, 0.0, kap)),
            _ => segs.push((dir, vec![(dense[k - 1].0, 0.0, kap), (pose, 0.0, kap)])),
        }
    }
    segs.into_iter()
        .filter_map(|(d, v)| build_segment(&v, d))
        .collect()
}

/// A decimated track sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackSample {
    /// Simulation time (s).
    pub t: f64,
    /// True CoG pose.
    pub pose: Pose2,
    /// Phase.
    pub phase: Phase,
}

/// A decimated command sample: commanded vs actuated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandSample {
    /// Simulation time (s).
    pub t: f64,
    /// Commanded front / rear axle angles (rad).
    pub delta_cmd: [f64; 2],
    /// Actuated front / rear axle angles (rad).
    pub delta_act: [f64; 2],
    /// Commanded wheel speeds (rad/s).
    pub omega_cmd: [f64; 4],
    /// Actuated wheel speeds (rad/s).
    pub omega_act: [f64; 4],
}

/// The drive's log and the report metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveLog {
    /// Passes driven end to end.
    pub passes_done: usize,
    /// Distance driven (m).
    pub distance_m: f64,
    /// Largest cross-track error inside the rows (m).
    pub cte_max_m: f64,
    /// RMS cross-track error inside the rows (m).
    pub cte_rms_m: f64,
    /// Collision events of the body footprint with any obstacle (from the simulation).
    pub collisions: usize,
    /// Turning-area exit events during turns (from the simulation).
    pub turning_area_exits: usize,
    /// Largest residual of the no-slip constraints (eq. 33) of the commanded wheel speeds at the
    /// true wheel angles at the moment they are commanded.
    pub slip_max: f64,
    /// The same residual at the wheel angles reached at the end of each control period (the
    /// steering moves within a period while the wheel speeds are held): a discretisation figure.
    pub slip_end_of_step_max: f64,
    /// Commands beyond the steering angle, steering rate or wheel speed limits.
    pub limit_violations: usize,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Turns planned.
    pub turns: Vec<TurnInfo>,
    /// Decimated track.
    pub track: Vec<TrackSample>,
    /// Decimated commands vs actuation.
    pub commands: Vec<CommandSample>,
    /// Why the drive stopped early, if it did.
    pub failure: Option<String>,
}

/// What [`drive_passes_paced`] tells its caller after each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStep {
    /// Time after the step, s.
    pub t: f64,
    /// True pose after the step.
    pub pose: Pose2,
    /// Speed of the centre of gravity over the step, m/s.
    pub speed_mps: f64,
    pub phase: Phase,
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
) -> Result<DriveLog, MissionError> {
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
) -> Result<DriveLog, MissionError> {
    let mut ap = UgvAutopilot::new(world, passes, start, cfg, seed)?;
    let mut plant = SimPlant::new(cfg.vehicle, cfg.noise, start, seed ^ 0x0005_EED0_F1A7);
    let p = cfg.vehicle;
    let body = p.footprint();
    let mut log = DriveLog {
        passes_done: 0,
        distance_m: 0.0,
        cte_max_m: 0.0,
        cte_rms_m: 0.0,
        collisions: 0,
        turning_area_exits: 0,
        slip_max: 0.0,
        slip_end_of_step_max: 0.0,
        limit_violations: 0,
        sim_time_s: 0.0,
        turns: Vec::new(),
        track: Vec::new(),
        commands: Vec::new(),
        failure: None,
    };
    let mut cte_sq = 0.0;
    let mut cte_n = 0usize;
    let mut in_collision = false;
    let mut outside = false;
    let mut prev_cmd = ActuatorCommand::default();
    let mut prev_pose = start;
    let mut step = 0usize;
    let tol = 1e-9;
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
        if out.phase == Phase::Done {
            break;
        }
        let c = out.cmd;
        // limits on the commands
        let rate_lim = p.max_steer_rate * cfg.dt + tol;
        if c.delta_f.abs() > p.max_steer + tol || c.delta_r.abs() > p.max_steer + tol {
            log.limit_violations += 1;
        }
        if (c.delta_f - prev_cmd.delta_f).abs() > rate_lim
            || (c.delta_r - prev_cmd.delta_r).abs() > rate_lim
        {
            log.limit_violations += 1;
        }
        if c.wheel_omega
            .iter()
            .any(|w| w.abs() > p.max_wheel_speed + tol)
        {
            log.limit_violations += 1;
        }
        prev_cmd = c;
        // the wheel speeds take effect at the steering the plant has now
        let speeds = c.wheel_omega.map(|w| w * p.wheel_radius);
        if let Some(before) = plant.ground_truth() {
            log.slip_max = log
                .slip_max
                .max(slip_residual(&before.wheel_angles, &speeds));
        }
        plant.apply(&c, cfg.dt)?;
        step += 1;
        let Some(truth) = plant.ground_truth() else {
            break;
        };
        let pose = truth.pose;
        let moved = (pose.x - prev_pose.x).hypot(pose.y - prev_pose.y);
        log.distance_m += moved;
        prev_pose = pose;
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
        let coll = world.collides(&body, pose);
        if coll && !in_collision {
            log.collisions += 1;
        }
        in_collision = coll;
        match out.phase {
            Phase::Turn { area, .. } if area != usize::MAX => {
                let inside = world.footprint_inside_area(&body, pose, area);
                if !inside && !outside {
                    log.turning_area_exits += 1;
                }
                outside = !inside;
            }
            Phase::Row { pass } => {
                outside = false;
                if let Some((d, inside)) = ap
                    .pass_line(pass)
                    .and_then(|l| polyline_offset(l, pose.xy()))
                    && inside
                {
                    log.cte_max_m = log.cte_max_m.max(d.abs());
                    cte_sq += d * d;
                    cte_n += 1;
                }
            }
            _ => outside = false,
        }
        if step.is_multiple_of(cfg.log_every.max(1)) {
            log.track.push(TrackSample {
                t: step as f64 * cfg.dt,
                pose,
                phase: out.phase,
            });
            log.commands.push(CommandSample {
                t: step as f64 * cfg.dt,
                delta_cmd: [c.delta_f, c.delta_r],
                delta_act: [truth.delta_f, truth.delta_r],
                omega_cmd: c.wheel_omega,
                omega_act: truth.wheel_omega,
            });
        }
    }
    log.passes_done = ap.passes_done();
    log.cte_rms_m = if cte_n > 0 {
        (cte_sq / cte_n as f64).sqrt()
    } else {
        0.0
    };
    log.sim_time_s = step as f64 * cfg.dt;
    log.turns = ap.turns().to_vec();
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic block: 6 rows 30 m long along x at y = 2.5 i, canopy 0.6 m wide, 6 m
    /// headlands with one turning area each, fenced.
    fn block() -> (PlanningWorld, Vec<[f64; 2]>) {
        block_with_headland(6.0)
    }

    fn block_with_headland(h: f64) -> (PlanningWorld, Vec<[f64; 2]>) {
        let rows: Vec<Vec<[f64; 2]>> = (0..6)
            .map(|i| {
                let y = 2.5 * i as f64;
                vec![
                    [0.0, y - 0.3],
                    [30.0, y - 0.3],
                    [30.0, y + 0.3],
                    [0.0, y + 0.3],
                ]
            })
            .collect();
        let (x0, x1, y0, y1) = (-h, 30.0 + h, -1.5, 14.0);
        let fence = vec![
            [[x0, y0], [x1, y0]],
            [[x1, y0], [x1, y1]],
            [[x1, y1], [x0, y1]],
            [[x0, y1], [x0, y0]],
        ];
        let areas = vec![
            vec![[30.0, y0], [x1, y0], [x1, y1], [30.0, y1]],
            vec![[x0, y0], [0.0, y0], [0.0, y1], [x0, y1]],
        ];
        let world = PlanningWorld::new(&rows, &fence, &areas).expect("block world");
        let centres = (0..5).map(|j| [0.0, 1.25 + 2.5 * j as f64]).collect();
        (world, centres)
    }

    fn pass(j: usize, reversed: bool) -> Pass {
        let y = 1.25 + 2.5 * j as f64;
        Pass {
            centerline: vec![[0.0, y], [30.0, y]],
            reversed,
        }
    }

    #[test]
    fn drives_skipping_rows_without_collision() {
        let (world, _) = block();
        // skip a row at every turn: 0 → 2 → 4 → 1 → 3, alternating direction
        let order = [0usize, 2, 4, 1, 3];
        let passes: Vec<Pass> = order
            .iter()
            .enumerate()
            .map(|(k, &j)| pass(j, k % 2 == 1))
            .collect();
        let cfg = UgvConfig::default();
        let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
        let log = drive_passes(&world, &passes, start, &cfg, 42).expect("drive");
        eprintln!(
            "passes {} dist {:.1} cte max {:.4} rms {:.4} coll {} exits {} slip {:.2e} (end of step {:.2e}) viol {} t {:.1}",
            log.passes_done,
            log.distance_m,
            log.cte_max_m,
            log.cte_rms_m,
            log.collisions,
            log.turning_area_exits,
            log.slip_max,
            log.slip_end_of_step_max,
            log.limit_violations,
            log.sim_time_s
        );
        for t in &log.turns {
            eprintln!(
                "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
                t.to_pass,
                t.rrt_length_m,
                t.cusps,
                t.rrt_iterations,
                t.dwa_reference,
                t.reference_length_m
            );
        }
        assert_eq!(log.failure, None);
        assert_eq!(log.passes_done, 5, "turns {:?}", log.turns);
        assert_eq!(log.collisions, 0);
        assert_eq!(log.turning_area_exits, 0);
        assert_eq!(log.limit_violations, 0);
        assert!(log.slip_max <= cfg.epsilon + 1e-6, "slip {}", log.slip_max);
        assert!(log.cte_max_m <= 0.15, "cte max {}", log.cte_max_m);
        assert!(log.cte_rms_m <= 0.05, "cte rms {}", log.cte_rms_m);
        assert!(log.distance_m > 5.0 * 30.0);
        assert_eq!(log.turns.len(), 4);
    }

    #[test]
    fn bad_input_is_an_error() {
        let (world, _) = block();
        let cfg = UgvConfig::default();
        let s = Pose2::new(-1.2, 1.25, 0.0);
        assert_eq!(
            drive_passes(&world, &[], s, &cfg, 1).err(),
            Some(MissionError::NoPasses)
        );
        let bad = Pass {
            centerline: vec![[0.0, 1.0], [0.0, 1.0]],
            reversed: false,
        };
        assert_eq!(
            drive_passes(&world, &[bad], s, &cfg, 1).err(),
            Some(MissionError::BadPass(0))
        );
        // a world without a turning area: the turn fails with a clear error in the log
        let plain = PlanningWorld::new(
            &[vec![[0.0, 0.0], [30.0, 0.0], [30.0, 0.6], [0.0, 0.6]]],
            &[],
            &[],
        )
        .expect("w");
        let log = drive_passes(&plain, &[pass(0, false), pass(1, true)], s, &cfg, 1).expect("log");
        assert_eq!(log.passes_done, 1);
        assert!(
            log.failure
                .as_deref()
                .is_some_and(|f| f.contains("turning area")),
            "{:?}",
            log.failure
        );
    }

    #[test]
    fn adjacent_row_needs_a_multi_point_turn() {
        let (world, _) = block();
        // 2.5 m between centres < 2 R_min ≈ 3.53 m: a plain U-turn cannot fit
        let passes = vec![pass(1, false), pass(2, true), pass(3, false)];
        let cfg = UgvConfig::default();
        let start = Pose2::new(-cfg.headland_extension, 3.75, 0.0);
        let log = drive_passes(&world, &passes, start, &cfg, 9).expect("drive");
        for t in &log.turns {
            eprintln!(
                "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
                t.to_pass,
                t.rrt_length_m,
                t.cusps,
                t.rrt_iterations,
                t.dwa_reference,
                t.reference_length_m
            );
        }
        eprintln!(
            "{:?} cte {} {} slip {}",
            log.failure, log.cte_max_m, log.cte_rms_m, log.slip_max
        );
        assert_eq!(log.failure, None);
        assert_eq!(log.passes_done, 3);
        // not a 1.25 m semicircle (3.9 m): an omega turn or a multi-point manoeuvre; the exact
        // planner finds the three-point turn at its physical minimum, π R_min less the measured
        // start's small heading error (5.5503 against 5.5508 m)
        assert!(
            log.turns.iter().all(|t| t.rrt_length_m
                >= 0.99 * std::f64::consts::PI * cfg.vehicle.min_turning_radius())
        );
        assert_eq!(log.collisions, 0);
        assert_eq!(log.turning_area_exits, 0);
        assert_eq!(log.limit_violations, 0);
        assert!(log.slip_max <= cfg.epsilon + 1e-6);
        assert!(
            log.cte_max_m <= 0.15 && log.cte_rms_m <= 0.05,
            "{} {}",
            log.cte_max_m,
            log.cte_rms_m
        );
    }

    #[test]
    fn shallow_headland_forces_reversing() {
        // a 4 m headland leaves no room for an omega turn: the planner must reverse
        let (world, _) = block_with_headland(4.0);
        let passes = vec![pass(1, false), pass(2, true)];
        let cfg = UgvConfig::default();
        let start = Pose2::new(-cfg.headland_extension, 3.75, 0.0);
        let log = drive_passes(&world, &passes, start, &cfg, 5).expect("drive");
        for t in &log.turns {
            eprintln!(
                "turn -> {} rrt {:.1} m cusps {} iters {} dwa {} ref {:.1} m",
                t.to_pass,
                t.rrt_length_m,
                t.cusps,
                t.rrt_iterations,
                t.dwa_reference,
                t.reference_length_m
            );
        }
        eprintln!(
            "{:?} cte {} {} slip {} coll {} exits {}",
            log.failure,
            log.cte_max_m,
            log.cte_rms_m,
            log.slip_max,
            log.collisions,
            log.turning_area_exits
        );
        assert_eq!(log.failure, None);
        assert_eq!(log.passes_done, 2);
        assert!(log.turns[0].cusps >= 1);
        assert_eq!(log.collisions, 0);
        assert_eq!(log.turning_area_exits, 0);
        assert_eq!(log.limit_violations, 0);
    }

    #[test]
    fn dwa_refines_a_uturn() {
        let (world, _) = block();
        let passes = vec![pass(0, false), pass(2, true)];
        let cfg = UgvConfig::default();
        let start = Pose2::new(-1.2, 1.25, 0.0);
        let mut ap = UgvAutopilot::new(&world, &passes, start, &cfg, 3).expect("ap");
        let m = Measurement {
            pose: Pose2::new(31.2, 1.25, 0.0),
            ..Default::default()
        };
        let (tr, info) = ap.plan_turn(&m, 1).expect("turn");
        eprintln!("{info:?}");
        assert!(info.dwa_reference);
        assert!(tr.total_length() > 6.0);
    }

    #[test]
    fn step_wise_api_reports_progress_and_pass_done() {
        let (world, _) = block();
        let cfg = UgvConfig::default();
        let start = Pose2::new(-cfg.headland_extension, 1.25, 0.0);
        let passes = vec![pass(0, false)];
        let mut ap = UgvAutopilot::new(&world, &passes, start, &cfg, 1).expect("ap");
        let mut plant = SimPlant::new(cfg.vehicle, cfg.noise, start, 2);
        let mut last_progress = 0.0;
        let mut done_at = None;
        for k in 0..2000 {
            let out = ap.step(&plant.measure()).expect("step");
            if out.events.contains(&AutopilotEvent::PassDone(0)) {
                done_at = Some(k);
            }
            if out.phase == Phase::Done {
                break;
            }
            assert!(out.progress + 1e-9 >= last_progress, "progress went back");
            last_progress = out.progress;
            plant.apply(&out.cmd, cfg.dt).expect("apply");
        }
        assert!(done_at.is_some());
        let end = plant.ground_truth().expect("truth").pose;
        // stopped at the pass end, 1.2 m beyond the row end
        assert!(
            (end.x - 31.2).abs() < 0.1 && (end.y - 1.25).abs() < 0.05,
            "{end:?}"
        );
        assert_eq!(ap.passes_done(), 1);
        assert!(matches!(
            ap.step(&Measurement {
                pose: Pose2::new(f64::NAN, 0.0, 0.0),
                ..Default::default()
            }),
            Err(MissionError::BadMeasurement)
        ));
    }

    #[test]
    fn polyline_offset_signs() {
        let l = [[0.0, 0.0], [10.0, 0.0]];
        assert_eq!(polyline_offset(&l, [5.0, 1.0]), Some((1.0, true)));
        assert_eq!(polyline_offset(&l, [5.0, -2.0]), Some((-2.0, true)));
        assert_eq!(polyline_offset(&l, [11.0, 0.0]).map(|x| x.1), Some(false));
    }
}
