//! The step-wise [`Flight`]: the controller flying the plant it is handed, in a
//! [`FlightWorld`], with the running figures measured against the truth.

use serde::Serialize;

use crate::control::{ControlMode, ControlOutput, MpcSolveFn, QuadController, QuadrotorPlant};
use crate::error::QuadError;
use crate::model::{InputLimits, QuadAirframe, QuadCommand, State12, idx};
use crate::reference::{FlightPhase, InterRowPath, TrajectoryReference};

use super::*;

/// A flight in progress, advanced one control period at a time (for the agent runtime).
pub struct Flight<'a> {
    ctrl: QuadController,
    plant: Box<dyn QuadrotorPlant + 'a>,
    world: FlightWorld<'a>,
    cfg: QuadConfig,
    limits: InputLimits,
    home: [f64; 2],
    /// The plant's clock when the flight began.
    t0: f64,
    t: f64,
    log_next: f64,
    // accumulators
    dev_max: f64,
    dev_sq: f64,
    dev_n: u64,
    agl_err_max: f64,
    agl_err_map_max: f64,
    clearance_min: f64,
    clearance_map_min: f64,
    thrust_short: u64,
    thrust_short_max: f64,
    torque_short: u64,
    torque_short_max: f64,
    thrust_at_limit: u64,
    torque_at_limit: u64,
    mpc_fail: u64,
    mpc_steps: u64,
    iters: u64,
    solver_fallbacks: u64,
    pass_ok: Vec<bool>,
    lift_off: Option<f64>,
    touchdown: Option<f64>,
    max_tilt: f64,
    rows: Vec<LogRow>,
    fallbacks: Vec<FallbackEvent>,
    last: Option<ControlOutput>,
}

impl std::fmt::Debug for Flight<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Flight").field("t", &self.t).finish()
    }
}

/// What one [`Flight::step`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// Time after the step, s.
    pub t: f64,
    /// True (simulated) state after the step.
    pub state: [f64; 12],
    /// Controller output of the step.
    pub output: ControlOutput,
    /// Progress through the reference, 0..1.
    pub progress: f64,
    /// True when the flight is over (landed, or timed out).
    pub done: bool,
}

/// What a flight is planned on and what it flies in. The controller and its reference only
/// ever see the map (`map_terrain`); the simulated plant flies over `true_terrain`, and the
/// AGL and clearance figures are measured against the truth, with the map's as a second
/// figure. Where no ground truth is known the map stands in for it ([`FlightWorld::map_only`]).
#[derive(Clone, Copy)]
pub struct FlightWorld<'a> {
    /// The terrain the reference is planned over (the published map's), m AMSL.
    pub map_terrain: &'a dyn Fn(f64, f64) -> f64,
    /// The map's row canopy footprints.
    pub map_rows: &'a [Vec<[f64; 2]>],
    /// The ground the simulated vehicle flies over and lands on, m AMSL.
    pub true_terrain: &'a dyn Fn(f64, f64) -> f64,
    /// The true row canopy footprints.
    pub true_rows: &'a [Vec<[f64; 2]>],
}

impl<'a> FlightWorld<'a> {
    /// The map is all there is: the plant flies over the map's terrain, the figures are
    /// measured against the map's rows.
    pub fn map_only(terrain: &'a dyn Fn(f64, f64) -> f64, rows: &'a [Vec<[f64; 2]>]) -> Self {
        Self {
            map_terrain: terrain,
            map_rows: rows,
            true_terrain: terrain,
            true_rows: rows,
        }
    }
}

impl std::fmt::Debug for FlightWorld<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlightWorld")
            .field("map_rows", &self.map_rows.len())
            .field("true_rows", &self.true_rows.len())
            .finish()
    }
}

impl<'a> Flight<'a> {
    /// Prepare a flight where the map is the truth ([`FlightWorld::map_only`]), on a fresh
    /// simulated plant.
    pub fn new(
        path: &InterRowPath,
        home: [f64; 2],
        cfg: &QuadConfig,
        terrain: &'a dyn Fn(f64, f64) -> f64,
        row_footprints: &'a [Vec<[f64; 2]>],
        seed: u64,
    ) -> Result<Self, QuadError> {
        Self::simulated(
            path,
            home,
            cfg,
            FlightWorld::map_only(terrain, row_footprints),
            seed,
        )
    }

    /// [`Flight::in_world`] on a fresh simulated plant ([`sim_quadrotor`]) over `world`'s true
    /// terrain.
    pub fn simulated(
        path: &InterRowPath,
        home: [f64; 2],
        cfg: &QuadConfig,
        world: FlightWorld<'a>,
        seed: u64,
    ) -> Result<Self, QuadError> {
        let plant = sim_quadrotor(cfg, home, world.true_terrain, seed)?;
        Self::in_world(path, home, cfg, world, Box::new(plant))
    }

    /// Prepare a flight on `plant` (the vehicle seam: the flight never builds one): validates
    /// the configuration and builds the reference (over the map's terrain) and the MPC. The
    /// vehicle is expected at rest at `home`.
    pub fn in_world(
        path: &InterRowPath,
        home: [f64; 2],
        cfg: &QuadConfig,
        world: FlightWorld<'a>,
        plant: Box<dyn QuadrotorPlant + 'a>,
    ) -> Result<Self, QuadError> {
        let af = QuadAirframe::new(&cfg.airframe)?;
        let reference = TrajectoryReference::build(path, home, &cfg.reference, world.map_terrain)?;
        let o = &cfg.sim;
        for (name, v) in [
            ("sim.log_every_s", o.log_every_s),
            ("sim.dev_scale_m", o.dev_scale_m),
            ("sim.pass_tolerance_m", o.pass_tolerance_m),
            ("sim.timeout_margin_s", o.timeout_margin_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite and > 0",
                });
            }
        }
        let n_pass = path.passes.len();
        let ctrl = QuadController::new(&af, &cfg.mpc, &cfg.controller, reference)?;
        let t0 = plant.time_s();
        Ok(Self {
            ctrl,
            plant,
            world,
            cfg: cfg.clone(),
            limits: af.limits,
            home,
            t0,
            t: 0.0,
            log_next: 0.0,
            dev_max: 0.0,
            dev_sq: 0.0,
            dev_n: 0,
            agl_err_max: 0.0,
            agl_err_map_max: 0.0,
            clearance_min: f64::INFINITY,
            clearance_map_min: f64::INFINITY,
            thrust_short: 0,
            thrust_short_max: 0.0,
            torque_short: 0,
            torque_short_max: 0.0,
            thrust_at_limit: 0,
            torque_at_limit: 0,
            mpc_fail: 0,
            mpc_steps: 0,
            iters: 0,
            solver_fallbacks: 0,
            pass_ok: vec![true; n_pass],
            lift_off: None,
            touchdown: None,
            max_tilt: 0.0,
            rows: Vec::new(),
            fallbacks: Vec::new(),
            last: None,
        })
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// The controller.
    pub fn controller(&self) -> &QuadController {
        &self.ctrl
    }
    /// The true state (the measured state on a plant without ground truth).
    pub fn state(&mut self) -> Result<State12, QuadError> {
        match self.plant.truth() {
            Some(t) => Ok(t.state),
            None => self.plant.measure(),
        }
    }
    /// The last controller output.
    pub fn last_output(&self) -> Option<&ControlOutput> {
        self.last.as_ref()
    }
    /// True when landed or timed out.
    pub fn is_done(&self) -> bool {
        self.ctrl.is_landed()
            || self.t > self.ctrl.reference().duration() + self.cfg.sim.timeout_margin_s
    }

    /// Advance one control period: measure, control, apply, account.
    pub fn step(&mut self) -> Result<StepReport, QuadError> {
        self.step_with(&mut |mpc, x0, refs, uff, dist| mpc.solve(x0, refs, uff, dist))
    }

    /// [`Self::step`] with the controller's MPC solve done by `solve` (see
    /// [`QuadController::step_with`]): the benchmark times the solve in this loop.
    pub fn step_with(&mut self, solve: &mut MpcSolveFn<'_>) -> Result<StepReport, QuadError> {
        let x_meas = self.plant.measure()?;
        let out = self.ctrl.step_with(self.t, &x_meas, solve);
        let dt = self.ctrl.dt_s();
        self.count_solver(&out);
        let before = match self.plant.truth() {
            Some(t) => t.state,
            None => x_meas,
        };
        self.count_at_limit(&out, &before);
        self.plant.apply(&out.cmd, dt)?;
        let truth = self.plant.truth();
        if let Some(tr) = &truth {
            self.count_shortfall(&out.raw_cmd, &tr.delivered);
        }
        self.t = self.plant.time_s() - self.t0;
        // metrics on the true state (the measured one on a plant without ground truth)
        // against the reference of this step's end
        let x = match &truth {
            Some(tr) => tr.state,
            None => self.plant.measure()?,
        };
        let g = self.tally_after_step(&out, &x, dt);
        if self.t + 1e-9 >= self.log_next {
            self.log_next += self.cfg.sim.log_every_s;
            let r = match out.mode {
                ControlMode::Fallback { .. } => out.reference,
                _ => self.ctrl.reference().at(self.t),
            };
            let mut xs = [0.0; 12];
            xs.copy_from_slice(x.as_slice());
            self.rows.push(LogRow {
                t: self.t,
                phase: r.phase,
                ref_p: r.p,
                ref_v: r.v,
                x: xs,
                cmd: out.cmd,
                ground_z: g,
                wind: truth.map_or([0.0; 3], |t| t.wind_mps),
                mode: out.mode.clone(),
            });
        }
        let dur = self.ctrl.reference().duration();
        let mut xs = [0.0; 12];
        xs.copy_from_slice(x.as_slice());
        let rep = StepReport {
            t: self.t,
            state: xs,
            output: out.clone(),
            progress: (self.t / dur.max(1e-9)).min(1.0),
            done: self.is_done(),
        };
        self.last = Some(out);
        Ok(rep)
    }

    /// Counts the MPC's steps, iterations, solver fallbacks and failures.
    fn count_solver(&mut self, out: &ControlOutput) {
        if let Some(sol) = &out.mpc {
            self.mpc_steps += 1;
            self.iters += u64::from(sol.iterations);
            self.solver_fallbacks += u64::from(sol.fallback);
        }
        if let Some(f) = &out.failure {
            self.mpc_fail += 1;
            self.fallbacks.push(FallbackEvent {
                t: self.t,
                reason: f.to_string(),
            });
        }
    }

    /// Counts an airborne step whose command sits on a bound of the input box.
    fn count_at_limit(&mut self, out: &ControlOutput, x: &State12) {
        let g = (self.world.true_terrain)(x[idx::X], x[idx::Y]);
        let flying = !g.is_finite() || x[idx::Z] - g > 0.3;
        if flying && out.mode != ControlMode::Landed {
            let (c, l) = (&out.cmd, &self.limits);
            let r = 1e-3 * (l.thrust_max_n - l.thrust_min_n);
            if c.thrust_n >= l.thrust_max_n - r || c.thrust_n <= l.thrust_min_n + r {
                self.thrust_at_limit += 1;
            }
            if (0..3).any(|i| c.torque_nm[i].abs() >= l.torque_max_nm[i] * (1.0 - 1e-3)) {
                self.torque_at_limit += 1;
            }
        }
    }

    /// The flight's figures after a step, on the state `x` (true, or measured without a ground
    /// truth) against the reference of the step's end: lift-off and touchdown, deviation and
    /// tilt, height above the true and the map's ground in the passes, passes flown, clearance
    /// to the true and the map's rows. Returns the true ground's height under the vehicle.
    fn tally_after_step(&mut self, out: &ControlOutput, x: &State12, dt: f64) -> f64 {
        let finite_or = |g: f64| {
            if g.is_finite() {
                g
            } else {
                out.reference.ground_z
            }
        };
        let g = finite_or((self.world.true_terrain)(x[idx::X], x[idx::Y]));
        let g_map = finite_or((self.world.map_terrain)(x[idx::X], x[idx::Y]));
        let agl = x[idx::Z] - g;
        let airborne = agl > 0.05;
        if airborne && self.lift_off.is_none() {
            self.lift_off = Some(self.t);
        }
        if self.ctrl.is_landed() && self.touchdown.is_none() {
            self.touchdown = Some(self.t);
        }
        let in_fallback = matches!(out.mode, ControlMode::Fallback { .. });
        let r = match in_fallback {
            true => out.reference,
            false => self.ctrl.reference().at(self.t),
        };
        if !self.ctrl.is_landed() && self.lift_off.is_some() {
            let d = ((x[0] - r.p[0]).powi(2) + (x[1] - r.p[1]).powi(2) + (x[2] - r.p[2]).powi(2))
                .sqrt();
            self.dev_max = self.dev_max.max(d);
            self.dev_sq += d * d;
            self.dev_n += 1;
            let tilt = (x[idx::PHI].cos() * x[idx::THETA].cos())
                .clamp(-1.0, 1.0)
                .acos();
            self.max_tilt = self.max_tilt.max(tilt.to_degrees());
        }
        if let Some(k) = r.pass
            && !in_fallback
        {
            let cruise = self.cfg.reference.cruise_agl_m;
            self.agl_err_max = self.agl_err_max.max((agl - cruise).abs());
            let e_map = (x[idx::Z] - g_map - cruise).abs();
            self.agl_err_map_max = self.agl_err_map_max.max(e_map);
            let dh = (x[0] - r.p[0]).hypot(x[1] - r.p[1]);
            if dh > self.cfg.sim.pass_tolerance_m {
                self.pass_ok[k] = false;
            }
        }
        if in_fallback {
            // a pass interrupted by the fallback is not flown end to end
            for (k, w) in self.ctrl.reference().pass_windows().iter().enumerate() {
                if self.t <= w.1 + dt {
                    self.pass_ok[k] = false;
                }
            }
        }
        if r.phase == FlightPhase::Cruise && airborne {
            for fp in self.world.true_rows {
                let d = point_polygon_distance([x[0], x[1]], fp);
                self.clearance_min = self.clearance_min.min(d);
            }
            for fp in self.world.map_rows {
                let d = point_polygon_distance([x[0], x[1]], fp);
                self.clearance_map_min = self.clearance_map_min.min(d);
            }
        }
        g
    }

    /// Compares the controller's demand (before the box clip and the mixer) with what the
    /// rotors could give of it.
    fn count_shortfall(&mut self, demand: &QuadCommand, got: &QuadCommand) {
        let l = &self.limits;
        let dt = (demand.thrust_n - got.thrust_n).abs();
        if dt > 0.01 * (l.thrust_max_n - l.thrust_min_n) {
            self.thrust_short += 1;
        }
        self.thrust_short_max = self.thrust_short_max.max(dt);
        let mut short = false;
        for i in 0..3 {
            let d = (demand.torque_nm[i] - got.torque_nm[i]).abs();
            short |= d > 0.01 * l.torque_max_nm[i];
            self.torque_short_max = self.torque_short_max.max(d);
        }
        if short {
            self.torque_short += 1;
        }
    }

    /// Finish and compute the metrics.
    pub fn finish(mut self) -> QuadFlightLog {
        let windows = self.ctrl.reference().pass_windows().to_vec();
        let passes_done = windows
            .iter()
            .zip(&self.pass_ok)
            .filter(|(w, ok)| **ok && self.t >= w.1)
            .count();
        let truth = self.plant.truth();
        let x = match truth {
            Some(t) => t.state,
            None => self
                .plant
                .measure()
                .unwrap_or(State12::from_element(f64::NAN)),
        };
        let landed = self.ctrl.is_landed();
        let flight_time = match (self.lift_off, self.touchdown) {
            (Some(a), Some(b)) => b - a,
            (Some(a), None) => self.t - a,
            _ => 0.0,
        };
        let metrics = QuadMetrics {
            passes_done,
            passes_total: windows.len(),
            pos_dev_max_m: self.dev_max,
            pos_dev_rms_m: if self.dev_n > 0 {
                (self.dev_sq / self.dev_n as f64).sqrt()
            } else {
                0.0
            },
            dev_max_pct: 100.0 * self.dev_max / self.cfg.sim.dev_scale_m,
            agl_err_max_m: self.agl_err_max,
            agl_err_map_max_m: self.agl_err_map_max,
            row_clearance_min_m: self.clearance_min,
            row_clearance_map_min_m: self.clearance_map_min,
            thrust_shortfall_steps: self.thrust_short,
            thrust_shortfall_max_n: self.thrust_short_max,
            torque_shortfall_steps: self.torque_short,
            torque_shortfall_max_nm: self.torque_short_max,
            thrust_at_limit_steps: self.thrust_at_limit,
            torque_at_limit_steps: self.torque_at_limit,
            flight_time_s: flight_time,
            landed,
            landing_error_m: (x[0] - self.home[0]).hypot(x[1] - self.home[1]),
            mpc_failures: self.mpc_fail,
            mpc_steps: self.mpc_steps,
            mpc_mean_iterations: if self.mpc_steps > 0 {
                self.iters as f64 / self.mpc_steps as f64
            } else {
                0.0
            },
            mpc_solver_fallbacks: self.solver_fallbacks,
            rotor_saturation_steps: truth.map_or(0, |t| t.rotor_saturation_steps),
            max_tilt_deg: self.max_tilt,
        };
        QuadFlightLog {
            metrics,
            rows: self.rows,
            fallbacks: self.fallbacks,
            reference_duration_s: self.ctrl.reference().duration(),
            pass_windows: windows,
        }
    }
}
