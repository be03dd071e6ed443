//! The on-board controller (reference + MPC: measured state and time in, thrust and torques
//! out) and the vehicle seam it drives, [`QuadrotorPlant`]. The controller never sees the
//! simulator and never builds a plant: the step-wise [`crate::sim::Flight`] is handed one, and
//! an autopilot bridge implementing the trait replaces [`crate::sim::QuadrotorSim`].
//!
//! Per step: the reference is sampled over the horizon (positions, velocities, and the
//! hover-model-consistent attitude feed-forward `θ_ref = a_x/g`, `φ_ref = −a_y/g`,
//! `δT_ref = m·a_z`), the acceleration disturbance estimate is updated from the last
//! prediction's velocity residual (`d ← d + L·(v_meas − v_pred)/Ts`, offset-free MPC), and the
//! QP is solved. A failed QP switches to the fallback, reported in the mode: that step uses the
//! saturated LQR law of the same weights (clipped to the input box); from then on the MPC
//! tracks a hover at the position where the failure happened for `fallback_hover_s`, then a
//! vertical descent to the ground (any further failed step again uses the LQR law).

use nalgebra::{Vector3, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::{MpcFailure, QuadError};
use crate::model::{G, QuadAirframe, QuadCommand, State12, idx};
use crate::mpc::{Mpc, MpcConfig, MpcSolution};
use crate::reference::{FlightPhase, RefPoint, TrajectoryReference};

/// The vehicle seam: thrust and torque commands in, the measured state and time out. The
/// simulated plant ([`crate::sim::QuadrotorSim`]) is one implementation; a bridge to a real
/// autopilot is another.
pub trait QuadrotorPlant {
    /// The current measured (estimated) state `[x y z vx vy vz φ θ ψ p q r]`.
    fn measure(&mut self) -> Result<State12, QuadError>;
    /// Apply a thrust/torque command for `dt_s` seconds.
    fn apply(&mut self, cmd: &QuadCommand, dt_s: f64) -> Result<(), QuadError>;
    /// The vehicle's clock, s: it advances by what [`QuadrotorPlant::apply`] waited.
    fn time_s(&self) -> f64;
    /// What only a simulation knows; `None` for a real vehicle, whose figures are then taken
    /// on its measured state.
    fn truth(&self) -> Option<QuadTruth> {
        None
    }
}

/// The simulated plant's truth, for the figures only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadTruth {
    /// The true state.
    pub state: State12,
    /// The thrust and torques the rotors were commanded at the last apply, after each rotor's
    /// thrust was saturated to what it can give.
    pub delivered: QuadCommand,
    /// The wind at the last plant step, ENU m/s.
    pub wind_mps: [f64; 3],
    /// Plant steps so far where a rotor command had to be saturated.
    pub rotor_saturation_steps: u64,
}

/// Controller tuning beyond the MPC itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadControllerConfig {
    /// Gain of the acceleration-disturbance observer per step (0 disables it).
    pub observer_gain: f64,
    /// Bound on the disturbance estimate, m/s².
    pub observer_limit_mps2: f64,
    /// Fallback: hover time before the vertical descent, s.
    pub fallback_hover_s: f64,
    /// Fallback descent rate, m/s.
    pub fallback_descent_mps: f64,
    /// Height above ground under which the vehicle counts as touched down, m.
    pub touchdown_agl_m: f64,
}

impl Default for QuadControllerConfig {
    fn default() -> Self {
        Self {
            observer_gain: 0.06,
            observer_limit_mps2: 4.0,
            fallback_hover_s: 2.0,
            fallback_descent_mps: 0.5,
            touchdown_agl_m: 0.08,
        }
    }
}

/// What the controller is doing.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum ControlMode {
    /// Tracking the reference with the MPC.
    Nominal,
    /// A QP failed: hovering, then landing, with the LQR law.
    Fallback {
        /// Why the MPC was abandoned.
        reason: String,
        /// When, s.
        since_s: f64,
    },
    /// On the ground, motors at idle.
    Landed,
}

/// One controller step's output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControlOutput {
    /// The command to apply (always inside the input box).
    pub cmd: QuadCommand,
    /// The command the law produced before the final clip to the box.
    pub raw_cmd: QuadCommand,
    /// The reference at this instant (in fallback: the fallback target).
    pub reference: RefPoint,
    /// Mode after this step.
    pub mode: ControlMode,
    /// QP solver iterations (0 when the QP was not solved this step; the warm-started
    /// active-set solver may also need 0).
    pub iterations: u32,
    /// The MPC solution of this step (None when the QP was not solved).
    pub mpc: Option<MpcSolution>,
    /// The MPC failure of this step, if any.
    pub failure: Option<MpcFailure>,
    /// Current disturbance estimate, m/s².
    pub disturbance_mps2: [f64; 3],
}

#[derive(Debug, Clone)]
struct FallbackState {
    reason: String,
    since: f64,
    hold: [f64; 3],
    ground: f64,
}

/// How the controller solves its MPC step: `(mpc, x0, refs, u_ff, dist)` to the solution.
/// [`QuadController::step`] calls [`Mpc::solve`]; the benchmark passes a closure that times
/// that same call inside the real control loop.
pub type MpcSolveFn<'a> = dyn FnMut(
        &mut Mpc,
        &State12,
        &[State12],
        &[Vector4<f64>],
        &Vector3<f64>,
    ) -> Result<MpcSolution, MpcFailure>
    + 'a;

/// Reference + MPC controller.
#[derive(Debug)]
pub struct QuadController {
    af: QuadAirframe,
    mpc: Mpc,
    reference: TrajectoryReference,
    cfg: QuadControllerConfig,
    dist: Vector3<f64>,
    last: Option<(State12, Vector4<f64>)>,
    fallback: Option<FallbackState>,
    landed: bool,
    stall_s: f64,
    vz_filt: f64,
    refs: Vec<State12>,
    uff: Vec<Vector4<f64>>,
}

fn ref_state(r: &RefPoint) -> State12 {
    let mut x = State12::zeros();
    for k in 0..3 {
        x[k] = r.p[k];
        x[3 + k] = r.v[k];
    }
    x[idx::THETA] = (r.a[0] / G).clamp(-0.5, 0.5);
    x[idx::PHI] = (-r.a[1] / G).clamp(-0.5, 0.5);
    x
}

impl QuadController {
    /// Build the controller (sets up the MPC solver once).
    pub fn new(
        af: &QuadAirframe,
        mpc_cfg: &MpcConfig,
        cfg: &QuadControllerConfig,
        reference: TrajectoryReference,
    ) -> Result<Self, QuadError> {
        let checks: [(&'static str, f64, bool); 5] = [
            (
                "controller.observer_gain",
                cfg.observer_gain,
                (0.0..=1.0).contains(&cfg.observer_gain),
            ),
            (
                "controller.observer_limit_mps2",
                cfg.observer_limit_mps2,
                cfg.observer_limit_mps2 >= 0.0,
            ),
            (
                "controller.fallback_hover_s",
                cfg.fallback_hover_s,
                cfg.fallback_hover_s >= 0.0,
            ),
            (
                "controller.fallback_descent_mps",
                cfg.fallback_descent_mps,
                cfg.fallback_descent_mps > 0.0,
            ),
            (
                "controller.touchdown_agl_m",
                cfg.touchdown_agl_m,
                cfg.touchdown_agl_m > 0.0,
            ),
        ];
        for (name, v, ok) in checks {
            if !(v.is_finite() && ok) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "out of range",
                });
            }
        }
        let mpc = Mpc::new(af, mpc_cfg, 0.0)?;
        let n = mpc.horizon();
        Ok(Self {
            af: af.clone(),
            mpc,
            reference,
            cfg: cfg.clone(),
            dist: Vector3::zeros(),
            last: None,
            fallback: None,
            landed: false,
            stall_s: 0.0,
            vz_filt: 0.0,
            refs: vec![State12::zeros(); n],
            uff: vec![Vector4::zeros(); n],
        })
    }

    /// The reference being tracked.
    pub fn reference(&self) -> &TrajectoryReference {
        &self.reference
    }
    /// Controller sample time, s.
    pub fn dt_s(&self) -> f64 {
        self.mpc.model.dt_s
    }
    /// The MPC (for its model and sizes).
    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }
    /// True once the vehicle has touched down at the end (or after a fallback).
    pub fn is_landed(&self) -> bool {
        self.landed
    }
    /// Mode right now.
    pub fn mode(&self) -> ControlMode {
        if self.landed {
            ControlMode::Landed
        } else if let Some(f) = &self.fallback {
            ControlMode::Fallback {
                reason: f.reason.clone(),
                since_s: f.since,
            }
        } else {
            ControlMode::Nominal
        }
    }

    fn fallback_ref(&self, f: &FallbackState, t: f64) -> RefPoint {
        let dt = (t - f.since - self.cfg.fallback_hover_s).max(0.0);
        let z = (f.hold[2] - self.cfg.fallback_descent_mps * dt).max(f.ground);
        let descending = dt > 0.0 && z > f.ground;
        RefPoint {
            t,
            p: [f.hold[0], f.hold[1], z],
            v: [
                0.0,
                0.0,
                if descending {
                    -self.cfg.fallback_descent_mps
                } else {
                    0.0
                },
            ],
            a: [0.0; 3],
            phase: if dt > 0.0 {
                FlightPhase::Landing
            } else {
                FlightPhase::Cruise
            },
            ground_z: f.ground,
            pass: None,
        }
    }

    fn idle(&self) -> QuadCommand {
        QuadCommand {
            thrust_n: self.af.limits.thrust_min_n,
            torque_nm: [0.0; 3],
        }
    }

    /// One control step at time `t` with the measured state `x`. Never panics: bad input or a
    /// failed QP gives the fallback command and a mode that says so.
    pub fn step(&mut self, t: f64, x: &State12) -> ControlOutput {
        self.step_with(t, x, &mut |mpc, x0, refs, uff, dist| {
            mpc.solve(x0, refs, uff, dist)
        })
    }

    /// [`Self::step`] with the MPC solve done by `solve` (which must call [`Mpc::solve`] on
    /// the arguments it is given; the benchmark wraps it in a timer).
    pub fn step_with(&mut self, t: f64, x: &State12, solve: &mut MpcSolveFn<'_>) -> ControlOutput {
        let hover = self.af.hover_thrust_n();
        let dt = self.dt_s();
        let finite = t.is_finite() && x.iter().all(|v| v.is_finite());
        let t = if t.is_finite() { t } else { 0.0 };
        let r_now = match &self.fallback {
            Some(f) => self.fallback_ref(f, t),
            None => self.reference.at(t),
        };
        let agl = x[idx::Z] - r_now.ground_z;
        self.detect_touchdown(x, &r_now, agl, finite);
        if self.landed {
            let c = self.idle();
            return ControlOutput {
                cmd: c,
                raw_cmd: c,
                reference: r_now,
                mode: ControlMode::Landed,
                iterations: 0,
                mpc: None,
                failure: None,
                disturbance_mps2: [self.dist[0], self.dist[1], self.dist[2]],
            };
        }
        if !finite {
            return self.hold_without_state(t, r_now);
        }
        self.observe_disturbance(x, agl, dt);
        let mut failure = None;
        let mut iterations = 0;
        let u_dev: Vector4<f64>;
        self.fill_horizon(t, dt);
        let mut solution = None;
        match solve(&mut self.mpc, x, &self.refs, &self.uff, &self.dist) {
            Ok(sol) => {
                iterations = sol.iterations;
                u_dev = Vector4::from_row_slice(&sol.u0);
                solution = Some(sol);
            }
            Err(e) => {
                // this step: the saturated LQR law towards a hover at the current position;
                // from the next step on, the MPC tracks the fallback reference
                if self.fallback.is_none() {
                    self.fallback = Some(FallbackState {
                        reason: e.to_string(),
                        since: t,
                        hold: [x[idx::X], x[idx::Y], x[idx::Z]],
                        ground: r_now.ground_z,
                    });
                }
                let f = self.fallback.clone();
                let rp = match &f {
                    Some(f) => self.fallback_ref(f, t),
                    None => r_now,
                };
                failure = Some(e);
                u_dev = self.mpc.lqr_fallback(x, &ref_state(&rp), &Vector4::zeros());
            }
        }
        let raw = QuadCommand {
            thrust_n: hover + u_dev[0],
            torque_nm: [u_dev[1], u_dev[2], u_dev[3]],
        };
        let cmd = self.af.limits.clip(&raw);
        let applied = Vector4::new(
            cmd.thrust_n - hover,
            cmd.torque_nm[0],
            cmd.torque_nm[1],
            cmd.torque_nm[2],
        );
        self.last = Some((*x, applied));
        let reference = match &self.fallback {
            Some(f) => self.fallback_ref(f, t),
            None => r_now,
        };
        ControlOutput {
            cmd,
            raw_cmd: raw,
            reference,
            mode: self.mode(),
            iterations,
            mpc: solution,
            failure,
            disturbance_mps2: [self.dist[0], self.dist[1], self.dist[2]],
        }
    }

    /// Touchdown at the end of the landing (or of a fallback descent): low and slow, or a
    /// descent that has stopped above the reference.
    fn detect_touchdown(&mut self, x: &State12, r_now: &RefPoint, agl: f64, finite: bool) {
        let final_descent = matches!(r_now.phase, FlightPhase::Landing | FlightPhase::Landed)
            && r_now.p[2] - r_now.ground_z < self.cfg.touchdown_agl_m + 0.05;
        if !self.landed && finite && final_descent {
            if agl < self.cfg.touchdown_agl_m && x[idx::VZ].abs() < 0.3 {
                self.landed = true;
            }
            // the ground under the vehicle may be higher than the reference's: a descent that
            // has stopped while the reference is below the vehicle is a touchdown too
            let a = (self.dt_s() / 0.3).min(1.0);
            self.vz_filt += a * (x[idx::VZ] - self.vz_filt);
            if self.vz_filt.abs() < 0.08 && x[idx::Z] > r_now.p[2] + 0.02 {
                self.stall_s += self.dt_s();
            } else {
                self.stall_s = 0.0;
            }
            if self.stall_s >= 1.0 {
                self.landed = true;
            }
        }
    }

    /// No trustworthy state: enter the fallback and hold hover thrust, level.
    fn hold_without_state(&mut self, t: f64, r_now: RefPoint) -> ControlOutput {
        let hover = self.af.hover_thrust_n();
        let failure = MpcFailure::NonFiniteInput;
        if self.fallback.is_none() {
            self.fallback = Some(FallbackState {
                reason: failure.to_string(),
                since: t,
                hold: r_now.p,
                ground: r_now.ground_z,
            });
        }
        // no trustworthy state: hold hover thrust, level
        let c = QuadCommand {
            thrust_n: hover,
            torque_nm: [0.0; 3],
        };
        let c = self.af.limits.clip(&c);
        ControlOutput {
            cmd: c,
            raw_cmd: c,
            reference: r_now,
            mode: self.mode(),
            iterations: 0,
            mpc: None,
            failure: Some(failure),
            disturbance_mps2: [self.dist[0], self.dist[1], self.dist[2]],
        }
    }

    /// The disturbance observer on the velocity residual of the model's prediction (frozen
    /// near the ground, where contact forces act).
    fn observe_disturbance(&mut self, x: &State12, agl: f64, dt: f64) {
        if let Some((xp, up)) = &self.last
            && agl > 0.3
            && self.cfg.observer_gain > 0.0
        {
            let pred = self.mpc.model.a * xp + self.mpc.model.b * up + self.mpc.model.e * self.dist;
            let res = Vector3::new(x[3] - pred[3], x[4] - pred[4], x[5] - pred[5]) / dt;
            // a residual no disturbance explains (a measurement glitch) is ignored
            if res.norm() < 10.0 * self.cfg.observer_limit_mps2.max(1.0) {
                self.dist += self.cfg.observer_gain * res;
            }
            let lim = self.cfg.observer_limit_mps2;
            self.dist.iter_mut().for_each(|d| *d = d.clamp(-lim, lim));
        }
    }

    /// The horizon reference: the mission's, or the fallback's (hover, then descend), with the
    /// angular-rate and thrust feed-forward.
    fn fill_horizon(&mut self, t: f64, dt: f64) {
        let n = self.mpc.horizon();
        let m = self.af.mass_kg;
        // the horizon reference: the mission's, or the fallback's (hover, then descend)
        let fb = self.fallback.clone();
        let sample = |this: &Self, tt: f64| match &fb {
            Some(f) => this.fallback_ref(f, tt),
            None => this.reference.at(tt),
        };
        let r0 = ref_state(&sample(self, t));
        let mut prev = r0;
        for i in 0..n {
            let ri = sample(self, t + (i + 1) as f64 * dt);
            let mut s = ref_state(&ri);
            // angular-rate feed-forward from the attitude feed-forward
            s[idx::P] = (s[idx::PHI] - prev[idx::PHI]) / dt;
            s[idx::Q] = (s[idx::THETA] - prev[idx::THETA]) / dt;
            prev = s;
            self.refs[i] = s;
            let ra = sample(self, t + i as f64 * dt);
            self.uff[i] = Vector4::new(m * ra.a[2], 0.0, 0.0, 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::QuadAirframeConfig;
    use crate::reference::{InterRowPath, MapBounds, ReferenceConfig};
    use crate::sim::{QuadSensorNoise, QuadrotorSim};
    use crate::wind::QuadWindConfig;

    fn flat(_x: f64, _y: f64) -> f64 {
        0.0
    }

    #[test]
    fn steady_wind_is_rejected_without_offset() {
        // hover over one point (a one-point path) in a steady 3 m/s wind, no turbulence
        let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("af");
        let path = InterRowPath {
            points: vec![[0.0, 0.0]],
            passes: vec![],
            bounds: MapBounds {
                min: [-20.0, -20.0],
                max: [20.0, 20.0],
            },
        };
        let rcfg = ReferenceConfig {
            hover_pause_s: 20.0,
            ..Default::default()
        };
        let reference = TrajectoryReference::build(&path, [0.0, 0.0], &rcfg, &flat).expect("ref");
        let mut ctrl = QuadController::new(
            &af,
            &MpcConfig::default(),
            &QuadControllerConfig::default(),
            reference,
        )
        .expect("ctrl");
        let wind = QuadWindConfig {
            mean_speed_mps: 3.0,
            toward_rad: 0.0,
            ..QuadWindConfig::calm()
        };
        let noise = QuadSensorNoise {
            pos_m: 0.0,
            vel_mps: 0.0,
            att_rad: 0.0,
            rate_radps: 0.0,
        };
        let mut plant = QuadrotorSim::new(af.clone(), [0.0, 0.0], &wind, &noise, flat, 0.005, 1)
            .expect("plant");
        let dt = ctrl.dt_s();
        let mut t = 0.0;
        let mut out = None;
        // take-off (1.5 s) + 15 s of hover in the wind
        while t < 16.5 {
            let x = plant.measure().expect("m");
            let o = ctrl.step(t, &x);
            plant.apply(&o.cmd, dt).expect("apply");
            t += dt;
            out = Some(o);
        }
        let o = out.expect("output");
        let x = plant.true_state();
        // drag at hover in a 3 m/s wind: (0.25·3 + ½·1.19·0.06·9)/4.5 ≈ 0.21 m/s² towards east
        let expect = (0.25 * 3.0 + 0.5 * 1.19 * 0.06 * 9.0) / af.mass_kg;
        assert!(
            (o.disturbance_mps2[0] - expect).abs() < 0.03,
            "estimate {:?} expected {expect}",
            o.disturbance_mps2
        );
        assert!(
            x[idx::X].abs() < 0.02 && x[idx::Y].abs() < 0.02,
            "offset {x:?}"
        );
        assert!((x[idx::Z] - 1.5).abs() < 0.02);
        // the vehicle leans into the wind (nose-up pitch, i.e. θ < 0, pushes west)
        assert!(x[idx::THETA] < -0.01);
        assert_eq!(o.mode, ControlMode::Nominal);
    }

    #[test]
    fn nan_measurement_gives_fallback_not_panic() {
        let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("af");
        let path = InterRowPath {
            points: vec![[0.0, 0.0], [5.0, 0.0]],
            passes: vec![],
            bounds: MapBounds {
                min: [-20.0, -20.0],
                max: [20.0, 20.0],
            },
        };
        let reference =
            TrajectoryReference::build(&path, [0.0, 0.0], &ReferenceConfig::default(), &flat)
                .expect("ref");
        let mut ctrl = QuadController::new(
            &af,
            &MpcConfig::default(),
            &QuadControllerConfig::default(),
            reference,
        )
        .expect("ctrl");
        let mut x = State12::zeros();
        x[idx::Z] = f64::NAN;
        let o = ctrl.step(3.0, &x);
        assert!(matches!(o.mode, ControlMode::Fallback { .. }));
        assert!(o.cmd.is_finite() && af.limits.thrust_ok(&o.cmd, 0.0));
    }
}
