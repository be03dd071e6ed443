//! The controller / plant boundary.
//!
//! [`FlightController`] is the on-board software: guidance (eqs. 1–7) plus tube MPC
//! (eqs. 8–20). It takes the time and a measured [`AircraftState`] and returns actuator
//! [`Commands`]; it never sees the plant, the wind or the terrain. [`FixedWingPlant`] is what it flies:
//! [`FixedWingSim`] (model + wind + seeded sensor noise) here, an autopilot bridge later.
//!
//! The agent runtime calls [`FlightController::step`] once per control period
//! ([`FlightControllerConfig::control_dt_s`], 0.1 s by default) with the latest measurement, sends
//! the commands to the plant, and reads [`FlightController::last_step`] for status.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::guidance::{Guidance, GuidanceConfig, GuidanceReference, Waypoint};
use crate::model::{
    Actuators, AircraftState, Commands, FixedWingAirframe, LinIdx, NU, NX, State, Trim, apply_gust,
    linear_state, linearise, rk4_step, trim, trim_general, wrap_pi,
};
use crate::tube_mpc::{
    NominalMpc, SolveOutcome, TRACKED, Targets, TubeDesign, TubeFigures, TubeMpcConfig,
};
use crate::wind::{SurveyWindConfig, disturbance_box};
use crate::{ControlError, FixedWingSimError, MpcError};
use vigna_domain::wind::DrydenWind;

/// Controller configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightControllerConfig {
    pub airframe: FixedWingAirframe,
    pub guidance: GuidanceConfig,
    pub mpc: TubeMpcConfig,
    /// control period, s
    pub control_dt_s: f64,
    /// airspeed of the trim the MPC model is linearised about, m/s
    pub trim_airspeed_mps: f64,
    /// the wind the disturbance set W is sized for
    pub design_wind: SurveyWindConfig,
    /// largest flight-path angle the reference may ask for, rad
    pub max_gamma_rad: f64,
    /// reset the nominal state when the measured error leaves this multiple of the tube
    /// (plus the noise bound)
    pub reset_factor: f64,
    /// the sensor accuracy the tube is designed for: `noise_sigmas` standard deviations of it
    /// bound the measurement error
    pub design_noise: FixedWingSensorNoise,
    pub noise_sigmas: f64,
}

impl Default for FlightControllerConfig {
    fn default() -> Self {
        Self {
            airframe: FixedWingAirframe::mh900(),
            guidance: GuidanceConfig::default(),
            mpc: TubeMpcConfig::default(),
            control_dt_s: 0.1,
            trim_airspeed_mps: 12.0,
            design_wind: SurveyWindConfig::default(),
            max_gamma_rad: 0.06,
            reset_factor: 1.0,
            design_noise: FixedWingSensorNoise::default(),
            noise_sigmas: 3.0,
        }
    }
}

/// What happened in the last controller step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    pub time_s: f64,
    pub reference: GuidanceReference,
    /// the nominal MPC solved (false: fallback law used)
    pub feasible: bool,
    /// the nominal state was reset to the measurement this step
    pub reset: bool,
    /// QP solver iterations (0 on fallback; the warm-started active-set solver may also
    /// need 0)
    pub iterations: u32,
    /// the active-set solver handed this step to clarabel
    #[serde(default)]
    pub solver_fallback: bool,
    /// rows active at the nominal solution (active-set solver)
    #[serde(default)]
    pub active_constraints: usize,
    /// commands the control law demanded, before the clamp at the actuator band
    pub demanded: Commands,
    /// commands sent (clamped at the band and the physical travel)
    pub commands: Commands,
}

/// Running counters of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ControllerStats {
    /// MPC steps run
    pub steps: u64,
    /// steps where the nominal problem had no solution (fallback law used)
    pub infeasible_steps: u64,
    /// nominal-state resets (error outside the tube)
    pub tube_resets: u64,
    /// non-finite measurements ignored (commands held)
    pub rejected_measurements: u64,
    /// total QP solver iterations
    pub solver_iterations: u64,
    /// steps the active-set solver handed to clarabel (iteration cap, numerical trouble)
    #[serde(default)]
    pub solver_fallbacks: u64,
    /// steps whose nominal solution held a constraint row at a bound (active-set solver)
    #[serde(default)]
    pub steps_with_active_constraint: u64,
}

/// How the controller solves its nominal MPC: `(mpc, z0, targets)` to the outcome.
/// [`FlightController::step`] calls [`NominalMpc::solve`]; the benchmark passes a closure that
/// times that same call inside the real control loop.
pub type NominalSolveFn<'a> =
    dyn FnMut(&mut NominalMpc, &[f64; NX], &Targets) -> Result<SolveOutcome, MpcError> + 'a;

/// Guidance + tube MPC: measured state and time in, actuator commands out.
#[derive(Debug)]
pub struct FlightController {
    cfg: FlightControllerConfig,
    guidance: Guidance,
    design: TubeDesign,
    mpc: NominalMpc,
    trim: Trim,
    z: Option<[f64; NX]>,
    last_ref: Option<(f64, f64)>,
    act_est: Actuators,
    last_cmd: Commands,
    last_time: Option<f64>,
    stats: ControllerStats,
    last: Option<StepInfo>,
}

fn lin_of(trim: &Trim, base: &Trim) -> ([f64; NX], [f64; NU]) {
    let mut x = [0.0; NX];
    x[LinIdx::V] = trim.airspeed - base.airspeed;
    x[LinIdx::GAMMA] = trim.gamma - base.gamma;
    x[LinIdx::ALPHA] = trim.alpha - base.alpha;
    x[LinIdx::Q] = trim.pitch_rate - base.pitch_rate;
    x[LinIdx::PHI] = trim.roll - base.roll;
    x[LinIdx::THR] = trim.actuators.throttle - base.actuators.throttle;
    x[LinIdx::ELE] = trim.actuators.elevator - base.actuators.elevator;
    x[LinIdx::AIL] = trim.actuators.aileron - base.actuators.aileron;
    let u = [x[LinIdx::THR], x[LinIdx::ELE], x[LinIdx::AIL]];
    (x, u)
}

impl FlightController {
    /// Offline design (trim, linearisation, LQR, tube, QP set-up) for a mission.
    pub fn new(waypoints: &[Waypoint], cfg: &FlightControllerConfig) -> Result<Self, ControlError> {
        if !(cfg.control_dt_s.is_finite() && cfg.control_dt_s > 0.0 && cfg.control_dt_s <= 1.0) {
            return Err(ControlError::BadConfig("control_dt_s must be in (0, 1]"));
        }
        if !(cfg.max_gamma_rad.is_finite() && cfg.max_gamma_rad > 0.0 && cfg.max_gamma_rad < 0.4) {
            return Err(ControlError::BadConfig("max_gamma_rad must be in (0, 0.4)"));
        }
        if !(cfg.reset_factor.is_finite() && cfg.reset_factor > 0.0) {
            return Err(ControlError::BadConfig("reset_factor must be positive"));
        }
        if !(cfg.noise_sigmas.is_finite() && cfg.noise_sigmas >= 0.0) {
            return Err(ControlError::BadConfig(
                "noise_sigmas must be finite and non-negative",
            ));
        }
        cfg.design_noise
            .validate()
            .map_err(|_| ControlError::BadConfig("design_noise"))?;
        let guidance = Guidance::new(waypoints, &cfg.guidance)?;
        let trim0 = trim(&cfg.airframe, cfg.trim_airspeed_mps)?;
        let design = design_tube(cfg, &trim0)?;
        let mpc = NominalMpc::new(&design, &cfg.mpc)?;
        Ok(Self {
            cfg: cfg.clone(),
            guidance,
            design,
            mpc,
            trim: trim0,
            z: None,
            last_ref: None,
            act_est: trim0.actuators,
            last_cmd: trim0.actuators,
            last_time: None,
            stats: ControllerStats::default(),
            last: None,
        })
    }

    /// Offline tube figures (s, α, tightened bounds).
    pub fn tube_figures(&self) -> &TubeFigures {
        &self.design.figures
    }

    /// The offline design (K, P, A_K, linear model).
    pub fn design(&self) -> &TubeDesign {
        &self.design
    }

    /// The trim the model is linearised about.
    pub fn trim(&self) -> &Trim {
        &self.trim
    }

    /// The configuration.
    pub fn config(&self) -> &FlightControllerConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> ControllerStats {
        self.stats
    }

    /// The last step's details (None before the first step).
    pub fn last_step(&self) -> Option<&StepInfo> {
        self.last.as_ref()
    }

    /// The guidance state machine.
    pub fn guidance(&self) -> &Guidance {
        &self.guidance
    }

    /// True once the last waypoint has been reached.
    pub fn mission_done(&self) -> bool {
        self.last.map(|s| s.reference.done).unwrap_or(false)
    }

    /// Actuator band about trim: (lower, upper) per actuator (throttle, elevator, aileron).
    pub fn actuator_band(&self) -> [(f64, f64); 3] {
        let b = self.design.figures.input_bands;
        let t = self.trim.actuators.to_array();
        [
            (t[0] - b[0], t[0] + b[0]),
            (t[1] - b[1], t[1] + b[1]),
            (t[2] - b[2], t[2] + b[2]),
        ]
    }

    fn targets(&self, r: &GuidanceReference) -> Targets {
        let n = self.mpc.horizon();
        let dt = self.cfg.control_dt_s;
        let af = &self.cfg.airframe;
        let v_ref = r.airspeed;
        let gamma = (r.altitude_rate / v_ref.max(1.0))
            .clamp(-self.cfg.max_gamma_rad.sin(), self.cfg.max_gamma_rad.sin())
            .asin();
        let straight = trim_general(af, v_ref, gamma, 0.0).unwrap_or(self.trim);
        let turning = if r.heading_rate != 0.0 {
            trim_general(af, v_ref, gamma, r.heading_rate).unwrap_or(straight)
        } else {
            straight
        };
        let (xs, mut us) = lin_of(&straight, &self.trim);
        let (xt_turn, mut ut_turn) = lin_of(&turning, &self.trim);
        // a target input outside the tightened band would make the terminal constraint
        // infeasible: project it into 90 % of the band (the state target then is not exactly
        // an equilibrium, which the cost tolerates)
        let vb = self.design.figures.input_bands_tightened;
        for j in 0..NU {
            us[j] = us[j].clamp(-0.9 * vb[j], 0.9 * vb[j]);
            ut_turn[j] = ut_turn[j].clamp(-0.9 * vb[j], 0.9 * vb[j]);
        }
        let remaining = wrap_pi(r.heading_target - r.heading);
        let mut t = Targets {
            x: Vec::with_capacity(n + 1),
            u: Vec::with_capacity(n + 1),
            r: Vec::with_capacity(n + 1),
        };
        for i in 0..=n {
            let ti = i as f64 * dt;
            let (psi, is_turning) = if r.heading_rate != 0.0 {
                let swept = r.heading_rate.abs() * ti;
                if swept < remaining.abs() {
                    (r.heading_rate.signum() * swept, true)
                } else {
                    (remaining, false)
                }
            } else {
                (0.0, false)
            };
            let h = r.altitude_rate * ti;
            let (mut x, u) = if is_turning {
                (xt_turn, ut_turn)
            } else {
                (xs, us)
            };
            x[LinIdx::H] = h;
            x[LinIdx::PSI] = psi;
            t.x.push(x);
            t.u.push(u);
            t.r.push([v_ref - self.trim.airspeed, h, psi]);
        }
        t
    }

    /// One control step at time `now_s` (s) with the measured aircraft state. Call it once per
    /// control period. Never panics: a non-finite measurement holds the previous commands, an
    /// infeasible nominal problem falls back to the LQR law saturated at the actuator band.
    pub fn step(&mut self, now_s: f64, measured: &AircraftState) -> Commands {
        self.step_with(now_s, measured, &mut |mpc, z0, t| mpc.solve(z0, t))
    }

    /// [`Self::step`] with the nominal solve done by `solve` (which must call
    /// [`NominalMpc::solve`] on the arguments it is given; the benchmark wraps it in a timer).
    pub fn step_with(
        &mut self,
        now_s: f64,
        measured: &AircraftState,
        solve: &mut NominalSolveFn<'_>,
    ) -> Commands {
        if !measured.is_finite() || !now_s.is_finite() {
            self.stats.rejected_measurements += 1;
            return self.last_cmd;
        }
        self.estimate_actuators(now_s);
        self.last_time = Some(now_s);
        let r = self.guidance.update(now_s, measured);
        let state = State {
            aircraft: *measured,
            actuators: self.act_est,
        };
        let x = linear_state(&state, &self.trim, r.heading, r.altitude);
        // move the nominal state into this step's reference frame (heading and altitude are
        // measured from the current reference)
        if let (Some(z), Some((h0, a0))) = (self.z.as_mut(), self.last_ref) {
            z[LinIdx::H] -= r.altitude - a0;
            z[LinIdx::PSI] = wrap_pi(z[LinIdx::PSI] - wrap_pi(r.heading - h0));
        }
        self.last_ref = Some((r.heading, r.altitude));
        let (z, reset) = self.nominal_state(&x);
        if reset && self.z.is_some() {
            self.stats.tube_resets += 1;
        }
        let targets = self.targets(&r);
        self.stats.steps += 1;
        let outcome = solve(&mut self.mpc, &z, &targets);
        let (mut solver_fallback, mut active_constraints) = (false, 0);
        let (u_lin, feasible, iterations) = match outcome {
            Ok(SolveOutcome::Solved {
                v0,
                iterations,
                fallback,
                active,
            }) => {
                solver_fallback = fallback;
                active_constraints = active;
                self.stats.solver_fallbacks += u64::from(fallback);
                self.stats.steps_with_active_constraint += u64::from(active > 0);
                let u_lin = self.tube_input(&x, &z, &v0);
                self.z = Some(self.nominal_successor(&z, &v0));
                self.stats.solver_iterations += u64::from(iterations);
                (u_lin, true, iterations)
            }
            _ => {
                let u_lin = self.lqr_fallback_input(&x, &targets);
                self.z = None;
                self.stats.infeasible_steps += 1;
                (u_lin, false, 0)
            }
        };
        let fig = &self.design.figures;
        let af = &self.cfg.airframe;
        let t = self.trim.actuators;
        let demanded = Commands {
            throttle: t.throttle + u_lin[0],
            elevator: t.elevator + u_lin[1],
            aileron: t.aileron + u_lin[2],
        };
        // safety layer: clamp at the actuator band (and the physical travel); the demand is
        // kept in `StepInfo::demanded` so that exceedances are counted, not hidden
        let band = fig.input_bands;
        let commands = Commands {
            throttle: t.throttle + u_lin[0].clamp(-band[0], band[0]),
            elevator: t.elevator + u_lin[1].clamp(-band[1], band[1]),
            aileron: t.aileron + u_lin[2].clamp(-band[2], band[2]),
        }
        .saturate(af);
        self.last_cmd = commands;
        self.last = Some(StepInfo {
            time_s: now_s,
            reference: r,
            feasible,
            reset,
            iterations,
            solver_fallback,
            active_constraints,
            demanded,
            commands,
        });
        commands
    }

    /// Advances the actuator estimate to `now_s`: the first-order lags driven by the last
    /// command.
    fn estimate_actuators(&mut self, now_s: f64) {
        let af = &self.cfg.airframe;
        if let Some(t0) = self.last_time {
            let dt = (now_s - t0).max(0.0);
            let c = self.last_cmd.saturate(af);
            let lag = |x: f64, u: f64, tau: f64| x + (u - x) * (1.0 - (-dt / tau).exp());
            self.act_est = Actuators {
                throttle: lag(self.act_est.throttle, c.throttle, af.tau_throttle_s),
                elevator: lag(self.act_est.elevator, c.elevator, af.tau_elevator_s),
                aileron: lag(self.act_est.aileron, c.aileron, af.tau_aileron_s),
            };
        }
    }

    /// The nominal state for this step and whether it was reset to the measured `x`: at the
    /// first step, or when the error `x − z` leaves the tube (times the reset factor, plus the
    /// noise allowance) in a tracked state or in the feedback input `K(x − z)`.
    fn nominal_state(&self, x: &[f64; NX]) -> ([f64; NX], bool) {
        let fig = &self.design.figures;
        match self.z {
            None => (*x, true),
            Some(z) => {
                let e = self.error(x, &z);
                let f = self.cfg.reset_factor;
                let out_state = TRACKED
                    .iter()
                    .any(|&i| e[i].abs() > f * fig.tube_box[i] + fig.noise_box[i]);
                let out_input = (0..NU).any(|j| {
                    let ke: f64 = (0..NX).map(|l| self.design.k[(j, l)] * e[l]).sum();
                    let noise = fig.input_noise_allowance[j];
                    let tube = if fig.input_noise_tightened[j] {
                        fig.input_tightening[j] - noise
                    } else {
                        fig.input_tightening[j]
                    };
                    ke.abs() > f * tube + noise
                });
                if out_state || out_input {
                    (*x, true)
                } else {
                    (z, false)
                }
            }
        }
    }

    /// `x − z` with the heading error wrapped to (−π, π].
    fn error(&self, x: &[f64; NX], z: &[f64; NX]) -> [f64; NX] {
        let mut e = [0.0; NX];
        for i in 0..NX {
            e[i] = x[i] - z[i];
        }
        e[LinIdx::PSI] = wrap_pi(e[LinIdx::PSI]);
        e
    }

    /// The tube law u = v* + K (x − z) (eq. 12).
    fn tube_input(&self, x: &[f64; NX], z: &[f64; NX], v0: &[f64; NU]) -> [f64; NU] {
        let e = self.error(x, z);
        let mut u_lin = [0.0; NU];
        for j in 0..NU {
            u_lin[j] = v0[j] + (0..NX).map(|l| self.design.k[(j, l)] * e[l]).sum::<f64>();
        }
        u_lin
    }

    /// The nominal dynamics z+ = A z + B v* (eq. 13).
    fn nominal_successor(&self, z: &[f64; NX], v0: &[f64; NU]) -> [f64; NX] {
        let a = &self.design.model.a;
        let b = &self.design.model.b;
        let mut zn = [0.0; NX];
        for i in 0..NX {
            zn[i] = (0..NX).map(|l| a[(i, l)] * z[l]).sum::<f64>()
                + (0..NU).map(|l| b[(i, l)] * v0[l]).sum::<f64>();
        }
        zn
    }

    /// The fallback without a nominal solution: LQR on the error to the target, saturated at
    /// the actuator band.
    fn lqr_fallback_input(&self, x: &[f64; NX], targets: &Targets) -> [f64; NU] {
        let xt = targets.x[0];
        let ut = targets.u[0];
        let e = self.error(x, &xt);
        let band = self.design.figures.input_bands;
        let mut u_lin = [0.0; NU];
        for j in 0..NU {
            let v = ut[j] + (0..NX).map(|l| self.design.k[(j, l)] * e[l]).sum::<f64>();
            u_lin[j] = v.clamp(-band[j], band[j]);
        }
        u_lin
    }
}

/// The steepest climb (and descent) gradient, rise over horizontal distance, that the nominal
/// MPC can follow at V_ref, straight or in a planned survey turn
/// ([`GuidanceConfig::survey_turn_radius_m`]): the flight-path angle whose trim throttle stays
/// inside 90 % of the tightened throttle band, where [`FlightController`] projects its targets.
/// A survey plan whose altitude profile is no steeper than this is flown without the altitude
/// lagging behind a climb the band cannot power.
pub fn climb_gradient_limit(cfg: &FlightControllerConfig) -> Result<f64, ControlError> {
    let trim0 = trim(&cfg.airframe, cfg.trim_airspeed_mps)?;
    let design = design_tube(cfg, &trim0)?;
    let band = 0.9 * design.figures.input_bands_tightened[0];
    let v_ref = cfg.guidance.airspeed_mps;
    // the climbs of a survey happen in its turns: hold the gradient in straight flight and in
    // a planned survey turn
    let turn_rate = v_ref / cfg.guidance.survey_turn_radius_m();
    let holds = |gamma: f64| {
        [gamma, -gamma].iter().all(|&g| {
            [0.0, turn_rate].iter().all(|&r| {
                trim_general(&cfg.airframe, v_ref, g, r)
                    .is_ok_and(|t| (t.actuators.throttle - trim0.actuators.throttle).abs() <= band)
            })
        })
    };
    let (mut lo, mut hi) = (0.0, cfg.max_gamma_rad);
    if holds(hi) {
        return Ok(hi.tan());
    }
    if !holds(lo) {
        return Err(ControlError::BadConfig(
            "level flight at V_ref needs a throttle outside the tightened band",
        ));
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if holds(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo.tan())
}

/// The offline tube design for a controller configuration (exposed for the benchmark).
pub fn design_tube(cfg: &FlightControllerConfig, trim0: &Trim) -> Result<TubeDesign, ControlError> {
    let lm = linearise(&cfg.airframe, trim0, cfg.control_dt_s)?;
    let w = disturbance_box(
        &cfg.design_wind,
        cfg.trim_airspeed_mps,
        cfg.control_dt_s,
        cfg.mpc.w_n_sigma,
        cfg.mpc.w_model_margin,
    )?;
    let n = &cfg.design_noise;
    let k = cfg.noise_sigmas;
    let mut noise = [0.0; NX];
    noise[LinIdx::V] = k * n.airspeed_mps;
    noise[LinIdx::GAMMA] = k * n.angle_rad;
    noise[LinIdx::ALPHA] = k * n.angle_rad;
    noise[LinIdx::Q] = k * n.rate_radps;
    noise[LinIdx::H] = k * n.altitude_m;
    noise[LinIdx::PHI] = k * n.angle_rad;
    noise[LinIdx::P] = k * n.rate_radps;
    noise[LinIdx::PSI] = k * n.angle_rad;
    Ok(TubeDesign::new(&lm, &w, &noise, &cfg.mpc)?)
}

/// The vehicle seam: actuator commands in, the measured state and time out. The controller
/// and the closed loop ([`crate::sim::fly_mission_on`]) fly whatever implements it and never
/// build one: the simulated plant ([`FixedWingSim`]) or an autopilot bridge.
pub trait FixedWingPlant {
    /// The current measurement (the autopilot's state estimate).
    fn measure(&mut self) -> AircraftState;
    /// Apply commands for `dt_s` seconds.
    fn apply(&mut self, commands: &Commands, dt_s: f64) -> Result<(), FixedWingSimError>;
    /// Plant time, s: it advances by what [`FixedWingPlant::apply`] waited.
    fn time_s(&self) -> f64;
    /// What only a simulation knows; `None` for a real aircraft, whose figures are then taken
    /// on its measurements.
    fn truth(&self) -> Option<FixedWingTruth> {
        None
    }
}

/// The simulated plant's truth, for the figures only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedWingTruth {
    /// The true aircraft and actuator state.
    pub state: State,
    /// The wind at the last step, ENU m/s.
    pub wind_mps: [f64; 3],
}

/// Standard deviations of the measurement noise. The measurement stands for the output of the
/// autopilot's state estimator (GNSS/IMU/airspeed fusion), so the defaults are those of a
/// filtered estimate: 0.3 m horizontal, 0.2 m vertical, 0.05 m/s airspeed, 0.2° on angles,
/// 0.003 rad/s on rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixedWingSensorNoise {
    /// horizontal position, m
    pub position_m: f64,
    /// altitude, m
    pub altitude_m: f64,
    /// airspeed, m/s
    pub airspeed_mps: f64,
    /// angles (γ, heading, α, roll), rad
    pub angle_rad: f64,
    /// body rates, rad/s
    pub rate_radps: f64,
}

impl Default for FixedWingSensorNoise {
    fn default() -> Self {
        Self {
            position_m: 0.3,
            altitude_m: 0.2,
            airspeed_mps: 0.05,
            angle_rad: 0.2f64.to_radians(),
            rate_radps: 0.003,
        }
    }
}

impl FixedWingSensorNoise {
    /// No noise.
    pub fn none() -> Self {
        Self {
            position_m: 0.0,
            altitude_m: 0.0,
            airspeed_mps: 0.0,
            angle_rad: 0.0,
            rate_radps: 0.0,
        }
    }
    /// Check that every deviation is finite and non-negative.
    pub fn validate(&self) -> Result<(), FixedWingSimError> {
        let v = [
            self.position_m,
            self.altitude_m,
            self.airspeed_mps,
            self.angle_rad,
            self.rate_radps,
        ];
        if v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(FixedWingSimError::BadConfig(
                "sensor noise must be finite and non-negative",
            ));
        }
        Ok(())
    }
}

/// The simulated plant: nonlinear model + wind + seeded sensor noise, RK4 at a fixed step.
#[derive(Debug, Clone)]
pub struct FixedWingSim {
    airframe: FixedWingAirframe,
    state: State,
    wind: DrydenWind,
    wind_now: [f64; 3],
    noise: FixedWingSensorNoise,
    rng: ChaCha8Rng,
    sim_dt_s: f64,
    time_s: f64,
}

impl FixedWingSim {
    /// A plant starting at `initial`, with its own seeded wind and noise streams.
    pub fn new(
        airframe: &FixedWingAirframe,
        initial: State,
        wind: &SurveyWindConfig,
        noise: &FixedWingSensorNoise,
        sim_dt_s: f64,
        seed: u64,
    ) -> Result<Self, FixedWingSimError> {
        airframe
            .validate()
            .map_err(|_| FixedWingSimError::BadConfig("airframe"))?;
        noise.validate()?;
        if !(sim_dt_s.is_finite() && sim_dt_s > 0.0 && sim_dt_s <= 0.05) {
            return Err(FixedWingSimError::BadConfig(
                "sim_dt_s must be in (0, 0.05]",
            ));
        }
        wind.validate()
            .map_err(|_| FixedWingSimError::BadConfig("wind"))?;
        let wind = DrydenWind::new(&wind.dryden(), seed)
            .map_err(|_| FixedWingSimError::BadConfig("wind"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        Ok(Self {
            airframe: airframe.clone(),
            state: initial,
            wind_now: wind.current(),
            wind,
            noise: noise.clone(),
            rng,
            sim_dt_s,
            time_s: 0.0,
        })
    }

    /// True state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Current wind vector, ENU m/s.
    pub fn wind(&self) -> [f64; 3] {
        self.wind_now
    }

    fn n(&mut self, sd: f64) -> f64 {
        if sd == 0.0 {
            return 0.0;
        }
        let x: f64 = StandardNormal.sample(&mut self.rng);
        sd * x
    }
}

impl FixedWingPlant for FixedWingSim {
    fn measure(&mut self) -> AircraftState {
        let a = self.state.aircraft;
        let nz = self.noise.clone();
        AircraftState {
            east: a.east + self.n(nz.position_m),
            north: a.north + self.n(nz.position_m),
            up: a.up + self.n(nz.altitude_m),
            airspeed: a.airspeed + self.n(nz.airspeed_mps),
            gamma: a.gamma + self.n(nz.angle_rad),
            heading: wrap_pi(a.heading + self.n(nz.angle_rad)),
            alpha: a.alpha + self.n(nz.angle_rad),
            pitch_rate: a.pitch_rate + self.n(nz.rate_radps),
            roll: a.roll + self.n(nz.angle_rad),
            roll_rate: a.roll_rate + self.n(nz.rate_radps),
        }
    }

    fn apply(&mut self, commands: &Commands, dt_s: f64) -> Result<(), FixedWingSimError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(FixedWingSimError::BadConfig("step must be positive"));
        }
        let steps = (dt_s / self.sim_dt_s).round().max(1.0) as usize;
        let h = dt_s / steps as f64;
        for _ in 0..steps {
            let v = self.state.aircraft.airspeed;
            // (the fixed-direction turbulence does not depend on the height above ground)
            let w = self.wind.step(h, 0.0, v);
            let dw = [
                w[0] - self.wind_now[0],
                w[1] - self.wind_now[1],
                w[2] - self.wind_now[2],
            ];
            self.wind_now = w;
            apply_gust(&mut self.state, dw);
            self.state = rk4_step(&self.airframe, &self.state, commands, w, h);
            self.time_s += h;
            let a = &self.state.aircraft;
            if !a.is_finite()
                || a.airspeed < 3.0
                || a.airspeed > 60.0
                || a.alpha.abs() > 0.6
                || a.roll.abs() > 1.4
            {
                return Err(FixedWingSimError::Diverged {
                    time_s: self.time_s,
                });
            }
        }
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn truth(&self) -> Option<FixedWingTruth> {
        Some(FixedWingTruth {
            state: self.state,
            wind_mps: self.wind_now,
        })
    }
}

#[cfg(test)]
mod tests;
