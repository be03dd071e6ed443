//! Headland turns: kinematic RRT* inside the turning area that holds the next pass's start
//! (eq. 22), then the DWA (eq. 23) on the nominal model through the RRT* path, which gives the
//! reference the tracker follows (or the RRT* path itself when the DWA cannot reach the goal).

use super::DriveError;
use super::autopilot::{TurnInfo, UgvAutopilot};
use super::reference::{RefSample, RefSegment, build_segment, rrt_reference};
use super::tracker::PathTracker;
use crate::dwa::{Dwa, DwaConfig, DwaState};
use crate::kinematics::{curvature, side_slip, wrap_angle};
use crate::plant::Measurement;
use crate::rrt_star::{PlanError, PlannedPath, PlannerMode, RrtConfig, RrtStar};
use crate::world::Pose2;
use vigna_domain::geometry::dist;

impl UgvAutopilot<'_> {
    /// Plans the turn into pass `to` from the measured pose.
    pub(super) fn plan_turn(
        &mut self,
        m: &Measurement,
        to: usize,
    ) -> Result<(PathTracker, TurnInfo), DriveError> {
        let goal = self.refs[to].pts[0].pose;
        let area = self
            .world
            .turning_area_at(goal.xy())
            .ok_or(DriveError::NoTurningArea(to))?;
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
            return Ok((PathTracker::new(segs), info));
        }
        Err(DriveError::Plan {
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
        let dcfg = DwaConfig {
            turning_area: Some(area),
            v_max: self.cfg.turn_speed,
            ..self.cfg.dwa
        };
        let dwa = Dwa::new(dcfg, self.cfg.vehicle);
        let psegs = direction_segments(path);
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
            let leg = DwaLeg {
                index: si,
                dir: *dir,
                pts,
                target_end,
                is_last,
            };
            let rec = self.dwa_rollout(&dwa, dcfg.dt, &mut state, &mut budget, &leg)?;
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

    /// Drives the DWA along one direction segment of the RRT* path until it reaches the
    /// segment's end (or stalls next to it), spending the shared step `budget`; returns the
    /// rollout as reference samples.
    fn dwa_rollout(
        &self,
        dwa: &Dwa,
        dt: f64,
        state: &mut DwaState,
        budget: &mut usize,
        leg: &DwaLeg<'_>,
    ) -> Result<Vec<RefSample>, String> {
        let p = self.cfg.vehicle;
        let DwaLeg {
            index: si,
            dir,
            pts,
            target_end,
            is_last,
        } = *leg;
        let mut rec: Vec<RefSample> = vec![(
            state.pose,
            side_slip(&p, state.delta_f, state.delta_r),
            curvature(&p, state.delta_f, state.delta_r),
        )];
        let mut idx = 0usize;
        let mut stalled = 0usize;
        loop {
            if *budget == 0 {
                return Err(format!(
                    "step budget spent at {:?}, segment {si}, {:.2} m from its end",
                    state.pose,
                    dist(target_end.xy(), state.pose.xy())
                ));
            }
            *budget -= 1;
            // progress along this segment
            let hi = (idx + 60).min(pts.len());
            let mut best = (f64::INFINITY, idx);
            for (k, q) in pts.iter().enumerate().take(hi).skip(idx) {
                let d = dist(q.xy(), state.pose.xy());
                if d < best.0 {
                    best = (d, k);
                }
            }
            idx = best.1;
            let d_end = dist(target_end.xy(), state.pose.xy());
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
            let cmd = match dwa.step_limited(self.world, state, local, dir, v_limit) {
                Ok(c) => c,
                Err(e) => {
                    return Err(format!("{e} at {:?}, segment {si}", state.pose));
                }
            };
            state.pose =
                crate::kinematics::integrate(&p, state.pose, cmd.v, cmd.delta_f, cmd.delta_r, dt);
            state.v = cmd.v;
            state.delta_f = cmd.delta_f;
            state.delta_r = cmd.delta_r;
            rec.push((
                state.pose,
                side_slip(&p, cmd.delta_f, cmd.delta_r),
                curvature(&p, cmd.delta_f, cmd.delta_r),
            ));
        }
        Ok(rec)
    }
}

/// One direction segment of the RRT* path the DWA drives through.
#[derive(Clone, Copy)]
struct DwaLeg<'a> {
    index: usize,
    dir: i8,
    pts: &'a [Pose2],
    target_end: Pose2,
    is_last: bool,
}

/// The RRT* path densified every 5 cm and split into runs of one driving direction.
fn direction_segments(path: &PlannedPath) -> Vec<(i8, Vec<Pose2>)> {
    let dense = path.densify(0.05);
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
    psegs
}
