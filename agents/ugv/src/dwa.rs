//! Dynamic window approach (Fox, Burgard & Thrun 1997; Ögren & Leonard 2005), eq. 23.
//!
//! The window holds the commands reachable within one control period: CoG speed within
//! ±a_max·dt of the current one and both axle angles within ±(steering rate)·dt, clipped to the
//! limits. A command (v, δF, δR) is the paper's (v_F, v_R, δF, δR): the axle speeds follow from the
//! no-slip relation v_F cos δF = v_R cos δR = v cos β and are reported with the choice. Each
//! command is rolled out (exact arcs) over the horizon; a rollout is admissible when a circular
//! safety zone around the CoG stays clear of every obstacle at every step (and, if a turning area
//! is set, the footprint stays inside it). The end node is scored by
//! J = α·d_O + β·d_goal (eq. 23, with α < 0 so clearance is rewarded, implemented as
//! −α·min(d_O, cap) + β·d_goal) plus a heading term towards the goal heading and a smoothness term
//! on the change of command; the cheapest admissible command is applied for one period
//! (receding horizon).

use serde::{Deserialize, Serialize};
use thiserror::Error;
use vigna_domain::geometry::dist;

#[cfg(test)]
use crate::kinematics::integrate;
use crate::kinematics::{VehicleParams, curvature, integrate_twist, side_slip, wrap_angle};
use crate::world::{Footprint, PlanningWorld, Pose2};

/// DWA settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DwaConfig {
    /// Control period (s): the window's extent.
    pub dt: f64,
    /// Rollout horizon (s).
    pub horizon: f64,
    /// Rollout integration step (s).
    pub rollout_dt: f64,
    /// Speed samples in the window.
    pub n_speed: usize,
    /// Samples of each axle angle in the window.
    pub n_steer: usize,
    /// Acceleration limit (m/s²).
    pub accel_max: f64,
    /// Speed limit (m/s).
    pub v_max: f64,
    /// Weight of the obstacle clearance (α, rewarded).
    pub alpha: f64,
    /// Weight of the goal distance (β).
    pub beta: f64,
    /// Weight of the heading error to the goal heading (per rad).
    pub heading_weight: f64,
    /// Weight of the change of command (smoothness).
    pub smooth_weight: f64,
    /// Radius of the circular safety zone (m); at least the footprint's bounding radius.
    pub safety_radius: f64,
    /// Clearance above this counts as this (m).
    pub clearance_cap: f64,
    /// Keep the footprint inside this turning area.
    pub turning_area: Option<usize>,
}

impl Default for DwaConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            horizon: 1.2,
            rollout_dt: 0.1,
            n_speed: 5,
            n_steer: 7,
            accel_max: 1.0,
            v_max: 1.0,
            alpha: 0.3,
            beta: 1.0,
            heading_weight: 0.6,
            smooth_weight: 0.05,
            safety_radius: 0.95,
            clearance_cap: 1.5,
            turning_area: None,
        }
    }
}

/// The vehicle state the DWA starts from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DwaState {
    /// Pose of the CoG.
    pub pose: Pose2,
    /// CoG speed (m/s, signed).
    pub v: f64,
    /// Front axle angle (rad).
    pub delta_f: f64,
    /// Rear axle angle (rad).
    pub delta_r: f64,
}

/// The chosen command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DwaCommand {
    /// CoG speed (m/s).
    pub v: f64,
    /// Front axle angle (rad).
    pub delta_f: f64,
    /// Rear axle angle (rad).
    pub delta_r: f64,
    /// Front axle speed v_F (m/s).
    pub v_front: f64,
    /// Rear axle speed v_R (m/s).
    pub v_rear: f64,
    /// Cost of the chosen rollout.
    pub cost: f64,
    /// End node of the chosen rollout.
    pub end: Pose2,
    /// Commands evaluated.
    pub evaluated: usize,
    /// Commands admissible.
    pub admissible: usize,
}

/// DWA errors.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DwaError {
    /// Every command in the window collides (the vehicle should stop).
    #[error("no admissible command in the dynamic window")]
    NoAdmissible,
    /// Non-finite state or goal.
    #[error("non-finite DWA input or non-positive period, horizon or speed limit")]
    BadInput,
}

/// The dynamic window planner.
#[derive(Debug, Clone)]
pub struct Dwa {
    cfg: DwaConfig,
    params: VehicleParams,
}

fn linspace(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
    let n = n.max(1);
    (0..n).map(move |k| {
        if n == 1 {
            0.5 * (lo + hi)
        } else {
            lo + (hi - lo) * k as f64 / (n - 1) as f64
        }
    })
}

impl Dwa {
    /// A planner for this vehicle.
    pub fn new(cfg: DwaConfig, params: VehicleParams) -> Self {
        Self { cfg, params }
    }

    /// The configuration.
    pub fn config(&self) -> &DwaConfig {
        &self.cfg
    }

    /// One receding-horizon step: the best admissible command towards `goal`. `direction` +1
    /// restricts to forward speeds, −1 to reverse, 0 allows both.
    pub fn step(
        &self,
        world: &PlanningWorld,
        state: &DwaState,
        goal: Pose2,
        direction: i8,
    ) -> Result<DwaCommand, DwaError> {
        self.step_limited(world, state, goal, direction, f64::INFINITY)
    }

    /// [`Dwa::step`] with an extra cap on |v| (a braking profile towards a stop); when the
    /// window lies above the cap the slowest reachable speed is used.
    pub fn step_limited(
        &self,
        world: &PlanningWorld,
        state: &DwaState,
        goal: Pose2,
        direction: i8,
        v_limit: f64,
    ) -> Result<DwaCommand, DwaError> {
        self.check(state, goal)?;
        let c = &self.cfg;
        let p = &self.params;
        let (vlo, vhi) = match direction {
            d if d > 0 => (0.0, c.v_max),
            d if d < 0 => (-c.v_max, 0.0),
            _ => (-c.v_max, c.v_max),
        };
        let cap = if v_limit.is_nan() {
            0.0
        } else {
            v_limit.max(0.0)
        };
        let (vlo, vhi) = (vlo.max(-cap), vhi.min(cap));
        let dv = c.accel_max * c.dt;
        let (mut v0, mut v1) = (
            (state.v - dv).clamp(vlo, vhi),
            (state.v + dv).clamp(vlo, vhi),
        );
        if state.v - dv > vhi {
            // brake as hard as allowed
            v0 = state.v - dv;
            v1 = v0;
        } else if state.v + dv < vlo {
            v0 = state.v + dv;
            v1 = v0;
        }
        let ds = p.max_steer_rate * c.dt;
        let lim = p.max_steer;
        let f0 = (state.delta_f - ds).clamp(-lim, lim);
        let f1 = (state.delta_f + ds).clamp(-lim, lim);
        let r0 = (state.delta_r - ds).clamp(-lim, lim);
        let r1 = (state.delta_r + ds).clamp(-lim, lim);
        let steps = ((c.horizon / c.rollout_dt).ceil() as usize).clamp(1, 1000);
        let safety = Footprint::Disc(c.safety_radius.max(0.0));
        let body = p.footprint();
        let mut best: Option<DwaCommand> = None;
        let mut evaluated = 0;
        let mut admissible = 0;
        for v in linspace(v0, v1, c.n_speed) {
            for df in linspace(f0, f1, c.n_steer) {
                for dr in linspace(r0, r1, c.n_steer) {
                    evaluated += 1;
                    let (beta, kappa) = (side_slip(p, df, dr), curvature(p, df, dr));
                    let Some(pose) =
                        self.rollout(world, &safety, &body, state.pose, v, beta, kappa, steps)
                    else {
                        continue;
                    };
                    admissible += 1;
                    let d_o = world.clearance(pose.xy(), c.clearance_cap);
                    let d_goal = dist(pose.xy(), goal.xy());
                    let head = wrap_angle(pose.theta - goal.theta).abs();
                    // the heading term matters near the goal only
                    let near = (1.0 - d_goal / 2.0).clamp(0.0, 1.0);
                    let smooth = (df - state.delta_f).abs()
                        + (dr - state.delta_r).abs()
                        + (v - state.v).abs();
                    let cost = -c.alpha * d_o.min(c.clearance_cap)
                        + c.beta * d_goal
                        + c.heading_weight * near * head
                        + c.smooth_weight * smooth;
                    if best.is_none_or(|b| cost < b.cost) {
                        best = Some(DwaCommand {
                            v,
                            delta_f: df,
                            delta_r: dr,
                            v_front: v * beta.cos() / df.cos(),
                            v_rear: v * beta.cos() / dr.cos(),
                            cost,
                            end: pose,
                            evaluated: 0,
                            admissible: 0,
                        });
                    }
                }
            }
        }
        match best {
            Some(mut b) => {
                b.evaluated = evaluated;
                b.admissible = admissible;
                Ok(b)
            }
            None => Err(DwaError::NoAdmissible),
        }
    }

    /// Rejects a non-finite state or goal and settings out of range.
    fn check(&self, state: &DwaState, goal: Pose2) -> Result<(), DwaError> {
        if !state.pose.is_finite()
            || !goal.is_finite()
            || !state.v.is_finite()
            || !state.delta_f.is_finite()
            || !state.delta_r.is_finite()
        {
            return Err(DwaError::BadInput);
        }
        let c = &self.cfg;
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !pos(c.dt)
            || !pos(c.horizon)
            || !pos(c.rollout_dt)
            || !pos(c.v_max)
            || !c.accel_max.is_finite()
        {
            return Err(DwaError::BadInput);
        }
        Ok(())
    }

    /// The end pose of a constant-command rollout over `steps`, or None when the safety disc
    /// collides or the body leaves the turning area on the way.
    #[allow(clippy::too_many_arguments)]
    fn rollout(
        &self,
        world: &PlanningWorld,
        safety: &Footprint,
        body: &Footprint,
        start: Pose2,
        v: f64,
        beta: f64,
        kappa: f64,
        steps: usize,
    ) -> Option<Pose2> {
        let c = &self.cfg;
        let mut pose = start;
        for _ in 0..steps {
            pose = integrate_twist(pose, v, beta, kappa, c.rollout_dt);
            if world.collides(safety, pose) {
                return None;
            }
            if let Some(a) = c.turning_area
                && !world.footprint_inside_area(body, pose, a)
            {
                return None;
            }
        }
        Some(pose)
    }

    /// Curvature of a command (1/m).
    pub fn command_curvature(&self, cmd: &DwaCommand) -> f64 {
        curvature(&self.params, cmd.delta_f, cmd.delta_r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_world() -> PlanningWorld {
        let wall = vec![[5.0, -1.0], [6.0, -1.0], [6.0, 1.0], [5.0, 1.0]];
        PlanningWorld::new(&[wall], &[[[-10.0, -10.0], [30.0, -10.0]]], &[]).expect("world")
    }

    #[test]
    fn window_respects_rate_limits_and_reaches_goal() {
        let w = PlanningWorld::new(&[], &[[[-10.0, -10.0], [30.0, -10.0]]], &[]).expect("world");
        let p = VehicleParams::default();
        let dwa = Dwa::new(DwaConfig::default(), p);
        let mut s = DwaState {
            pose: Pose2::new(0.0, 0.0, 0.0),
            v: 0.0,
            delta_f: 0.0,
            delta_r: 0.0,
        };
        let goal = Pose2::new(6.0, 2.0, 0.0);
        for _ in 0..200 {
            let cmd = dwa.step(&w, &s, goal, 1).expect("cmd");
            assert!((cmd.delta_f - s.delta_f).abs() <= p.max_steer_rate * 0.1 + 1e-12);
            assert!((cmd.delta_r - s.delta_r).abs() <= p.max_steer_rate * 0.1 + 1e-12);
            assert!(cmd.delta_f.abs() <= p.max_steer + 1e-12);
            assert!((cmd.v - s.v).abs() <= 0.1 + 1e-12);
            assert!(cmd.v >= 0.0);
            s.pose = integrate(&p, s.pose, cmd.v, cmd.delta_f, cmd.delta_r, 0.1);
            s.v = cmd.v;
            s.delta_f = cmd.delta_f;
            s.delta_r = cmd.delta_r;
        }
        assert!(dist(s.pose.xy(), goal.xy()) < 0.3, "{:?}", s.pose);
    }

    #[test]
    fn avoids_an_obstacle_on_the_way() {
        let w = open_world();
        let p = VehicleParams::default();
        let dwa = Dwa::new(DwaConfig::default(), p);
        let mut s = DwaState {
            pose: Pose2::new(0.0, 0.0, 0.0),
            v: 0.5,
            delta_f: 0.0,
            delta_r: 0.0,
        };
        // DWA is local: the global planner hands it a waypoint beside the wall, then the goal
        let waypoints = [Pose2::new(5.5, 2.4, 0.0), Pose2::new(11.0, 0.0, 0.0)];
        let mut wi = 0;
        let mut min_clear = f64::INFINITY;
        for _ in 0..300 {
            let goal = waypoints[wi];
            if wi == 0 && dist(s.pose.xy(), goal.xy()) < 0.6 {
                wi = 1;
            }
            let Ok(cmd) = dwa.step(&w, &s, goal, 1) else {
                break;
            };
            s.pose = integrate(&p, s.pose, cmd.v, cmd.delta_f, cmd.delta_r, 0.1);
            s.v = cmd.v;
            s.delta_f = cmd.delta_f;
            s.delta_r = cmd.delta_r;
            min_clear = min_clear.min(w.clearance(s.pose.xy(), 5.0));
        }
        assert!(min_clear >= 0.95 - 0.05, "came within {min_clear} m");
        assert!(!w.collides(&p.footprint(), s.pose));
        assert!(s.pose.x > 10.0, "did not pass the wall: {:?}", s.pose);
    }

    #[test]
    fn boxed_in_reports_no_admissible() {
        let segs = vec![
            [[-0.5, -0.5], [0.5, -0.5]],
            [[0.5, -0.5], [0.5, 0.5]],
            [[0.5, 0.5], [-0.5, 0.5]],
            [[-0.5, 0.5], [-0.5, -0.5]],
        ];
        let w = PlanningWorld::new(&[], &segs, &[]).expect("world");
        let dwa = Dwa::new(DwaConfig::default(), VehicleParams::default());
        let s = DwaState {
            pose: Pose2::new(0.0, 0.0, 0.0),
            v: 0.0,
            delta_f: 0.0,
            delta_r: 0.0,
        };
        assert_eq!(
            dwa.step(&w, &s, Pose2::new(5.0, 0.0, 0.0), 0),
            Err(DwaError::NoAdmissible)
        );
        let bad = DwaState { v: f64::NAN, ..s };
        assert_eq!(
            dwa.step(&w, &bad, Pose2::new(5.0, 0.0, 0.0), 0),
            Err(DwaError::BadInput)
        );
    }
}
