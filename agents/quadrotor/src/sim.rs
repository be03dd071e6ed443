//! Closed-loop simulation: the simulated plant (nonlinear model + seeded wind + seeded sensor
//! noise + ground contact), the step-wise [`Flight`] for the agent runtime, [`fly_passes`] for
//! a whole mission, and the report metrics.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::control::{
    ControlMode, ControlOutput, MpcSolveFn, QuadController, QuadControllerConfig, QuadTruth,
    QuadrotorPlant,
};
use crate::error::QuadError;
use crate::model::{
    InputLimits, QuadAirframe, QuadAirframeConfig, QuadCommand, QuadModel, QuadPlantState, State12,
    idx,
};
use crate::mpc::MpcConfig;
use crate::reference::{FlightPhase, InterRowPath, ReferenceConfig, TrajectoryReference};
use crate::wind::QuadWindConfig;
use vigna_domain::wind::DrydenWind;

/// Standard deviations of the simulated navigation errors (RTK GNSS + IMU class).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadSensorNoise {
    /// Position, m.
    pub pos_m: f64,
    /// Velocity, m/s.
    pub vel_mps: f64,
    /// Attitude, rad.
    pub att_rad: f64,
    /// Body rates, rad/s.
    pub rate_radps: f64,
}

impl Default for QuadSensorNoise {
    fn default() -> Self {
        Self {
            pos_m: 0.02,
            vel_mps: 0.03,
            att_rad: 0.003,
            rate_radps: 0.01,
        }
    }
}

/// Everything that configures one quadrotor flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct QuadConfig {
    /// Airframe and payload.
    pub airframe: QuadAirframeConfig,
    /// MPC tuning.
    pub mpc: MpcConfig,
    /// Controller (observer, fallback).
    pub controller: QuadControllerConfig,
    /// Reference generation.
    pub reference: ReferenceConfig,
    /// Wind (simulation).
    pub wind: QuadWindConfig,
    /// Sensor noise (simulation).
    pub noise: QuadSensorNoise,
    /// Simulation options.
    pub sim: SimOptions,
}

/// Simulation and metric options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimOptions {
    /// Plant integration step, s (the control step must be a multiple of it).
    pub plant_dt_s: f64,
    /// Log decimation: one log row every this many seconds.
    pub log_every_s: f64,
    /// The length the deviation percentage refers to, m (default: the 1.5 m cruise height,
    /// the tightest dimension of the task; 10 % = 0.15 m).
    pub dev_scale_m: f64,
    /// A pass counts as flown end to end when the horizontal deviation stayed below this, m.
    pub pass_tolerance_m: f64,
    /// Extra time after the reference's end before the simulation gives up, s.
    pub timeout_margin_s: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            plant_dt_s: 0.005,
            log_every_s: 0.1,
            dev_scale_m: 1.5,
            pass_tolerance_m: 0.5,
            timeout_margin_s: 60.0,
        }
    }
}

/// The simulated plant.
pub struct QuadrotorSim<'a> {
    model: QuadModel,
    state: QuadPlantState,
    wind: DrydenWind,
    rng: ChaCha8Rng,
    noise: QuadSensorNoise,
    terrain: Box<dyn Fn(f64, f64) -> f64 + 'a>,
    dt: f64,
    t: f64,
    last_wind: Vector3<f64>,
    delivered: QuadCommand,
    /// Plant steps where a rotor command had to be saturated.
    pub rotor_saturation_steps: u64,
}

impl std::fmt::Debug for QuadrotorSim<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuadrotorSim")
            .field("t", &self.t)
            .field("state", &self.state)
            .finish()
    }
}

impl<'a> QuadrotorSim<'a> {
    /// A vehicle resting on the ground `terrain` (m AMSL) at `(x, y)`, motors at idle.
    pub fn new(
        af: QuadAirframe,
        start: [f64; 2],
        wind: &QuadWindConfig,
        noise: &QuadSensorNoise,
        terrain: impl Fn(f64, f64) -> f64 + 'a,
        plant_dt_s: f64,
        seed: u64,
    ) -> Result<Self, QuadError> {
        if !(plant_dt_s.is_finite() && plant_dt_s > 0.0 && plant_dt_s <= 0.02) {
            return Err(QuadError::InvalidParameter {
                name: "sim.plant_dt_s",
                value: plant_dt_s,
                why: "must be in (0, 0.02]",
            });
        }
        for (name, v) in [
            ("noise.pos_m", noise.pos_m),
            ("noise.vel_mps", noise.vel_mps),
            ("noise.att_rad", noise.att_rad),
            ("noise.rate_radps", noise.rate_radps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite and >= 0",
                });
            }
        }
        let g = terrain(start[0], start[1]);
        if !g.is_finite() {
            return Err(QuadError::BadTerrain {
                x: start[0],
                y: start[1],
            });
        }
        let mut x = State12::zeros();
        x[idx::X] = start[0];
        x[idx::Y] = start[1];
        x[idx::Z] = g;
        let idle = af.cfg.rotor_min_thrust_n;
        Ok(Self {
            model: QuadModel::new(af),
            state: QuadPlantState {
                x,
                rotors: [idle; 4],
            },
            wind: {
                wind.validate()?;
                DrydenWind::new(&wind.dryden(), seed).map_err(|_| QuadError::InvalidParameter {
                    name: "wind",
                    value: f64::NAN,
                    why: "rejected by the wind model",
                })?
            },
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x004e_4f49_5345),
            noise: noise.clone(),
            terrain: Box::new(terrain),
            dt: plant_dt_s,
            t: 0.0,
            last_wind: Vector3::zeros(),
            delivered: QuadCommand {
                thrust_n: 4.0 * idle,
                torque_nm: [0.0; 3],
            },
            rotor_saturation_steps: 0,
        })
    }
    /// The true state.
    pub fn true_state(&self) -> &State12 {
        &self.state.x
    }
    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Wind at the last plant step, m/s.
    pub fn wind(&self) -> [f64; 3] {
        [self.last_wind[0], self.last_wind[1], self.last_wind[2]]
    }
    /// The thrust and torques the rotors were commanded at the last [`QuadrotorPlant::apply`],
    /// after each rotor's thrust was saturated to what it can give: what the plant could do
    /// of the command it was sent (the rotors then reach it with their own lag).
    pub fn delivered(&self) -> QuadCommand {
        self.delivered
    }
    fn ground(&self, x: f64, y: f64) -> f64 {
        let g = (self.terrain)(x, y);
        if g.is_finite() { g } else { f64::NEG_INFINITY }
    }
}

impl QuadrotorPlant for QuadrotorSim<'_> {
    fn measure(&mut self) -> Result<State12, QuadError> {
        let mut m = self.state.x;
        let sig = [
            self.noise.pos_m,
            self.noise.vel_mps,
            self.noise.att_rad,
            self.noise.rate_radps,
        ];
        for i in 0..12 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            m[i] += sig[i / 3] * n;
        }
        Ok(m)
    }

    fn apply(&mut self, cmd: &QuadCommand, dt_s: f64) -> Result<(), QuadError> {
        if !cmd.is_finite() {
            return Err(QuadError::NonFinite("command"));
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(QuadError::InvalidParameter {
                name: "dt_s",
                value: dt_s,
                why: "must be > 0",
            });
        }
        let f = self.model.af.mixer.to_rotors(cmd);
        let (f, sat) = self.model.saturate_rotors(&f);
        self.delivered = self.model.af.mixer.from_rotors(&f);
        let k = (dt_s / self.dt).round().max(1.0) as usize;
        let h = dt_s / k as f64;
        for _ in 0..k {
            let x = &self.state.x;
            let g = self.ground(x[idx::X], x[idx::Y]);
            let v = Vector3::new(x[idx::VX], x[idx::VY], x[idx::VZ]);
            // the turbulence filters run at the airspeed relative to the mean wind
            let m = self.wind.config().mean_enu_mps;
            let air = (v - Vector3::new(m[0], m[1], m[2])).norm();
            self.last_wind = Vector3::from(self.wind.step(h, (x[idx::Z] - g).max(0.0), air));
            // no wind below 0.1 m (sheltered on the ground)
            let w = if x[idx::Z] - g < 0.1 {
                Vector3::zeros()
            } else {
                self.last_wind
            };
            self.state = self.model.step(&self.state, &f, &w, h, g);
            if sat {
                self.rotor_saturation_steps += 1;
            }
            self.t += h;
        }
        if !self.state.x.iter().all(|v| v.is_finite()) {
            return Err(QuadError::NonFinite("plant state"));
        }
        Ok(())
    }

    fn time_s(&self) -> f64 {
        self.t
    }

    fn truth(&self) -> Option<QuadTruth> {
        Some(QuadTruth {
            state: self.state.x,
            delivered: self.delivered,
            wind_mps: self.wind(),
            rotor_saturation_steps: self.rotor_saturation_steps,
        })
    }
}

/// The report metrics of one flight (`report.json`, section `quadrotor`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuadMetrics {
    /// Passes flown end to end (reference finished the pass, nominal control, horizontal
    /// deviation within `pass_tolerance_m`).
    pub passes_done: usize,
    /// Passes in the path.
    pub passes_total: usize,
    /// Maximum 3-D distance between the vehicle and the reference, m (airborne).
    pub pos_dev_max_m: f64,
    /// RMS of that distance, m.
    pub pos_dev_rms_m: f64,
    /// `100 · pos_dev_max_m / dev_scale_m`.
    pub dev_max_pct: f64,
    /// Maximum |height above the true ground − cruise height| inside the passes, m: the
    /// ground the plant flies over ([`FlightWorld::true_terrain`]), not the one the reference
    /// was planned on.
    pub agl_err_max_m: f64,
    /// The same against the terrain the reference was planned on (the map's): how well the
    /// controller followed its own plan.
    pub agl_err_map_max_m: f64,
    /// Minimum horizontal distance from the vehicle to a true row canopy footprint
    /// ([`FlightWorld::true_rows`]) while flying the inter-row path at cruise height, m
    /// (infinite without footprints).
    pub row_clearance_min_m: f64,
    /// The same against the map's row footprints.
    pub row_clearance_map_min_m: f64,
    /// Control steps where the rotors gave less thrust than the controller demanded (its
    /// command before the input box clip and the rotor saturation, against the thrust of the
    /// saturated rotor commands), by more than 1 % of the thrust range.
    pub thrust_shortfall_steps: u64,
    /// Largest such thrust shortfall, N.
    pub thrust_shortfall_max_n: f64,
    /// Control steps where a body torque the rotors gave missed the demanded one by more than
    /// 1 % of its limit.
    pub torque_shortfall_steps: u64,
    /// Largest such torque shortfall, N·m.
    pub torque_shortfall_max_nm: f64,
    /// Airborne control steps whose thrust command is on a bound of the input box (within
    /// 0.1 % of the range): the controller asked for all the thrust, or as little, as the
    /// vehicle gives (the MPC keeps its demand inside the box, so this is where it wanted more).
    pub thrust_at_limit_steps: u64,
    /// Airborne control steps with a body torque command on its bound (within 0.1 %).
    pub torque_at_limit_steps: u64,
    /// Time from lift-off to touchdown, s.
    pub flight_time_s: f64,
    /// True when the vehicle landed (nominally or after a fallback).
    pub landed: bool,
    /// Horizontal distance from home at touchdown, m.
    pub landing_error_m: f64,
    /// Number of MPC failures (each switches to the fallback).
    pub mpc_failures: u64,
    /// Control steps solved by the MPC.
    pub mpc_steps: u64,
    /// Mean QP solver iterations per MPC step.
    pub mpc_mean_iterations: f64,
    /// MPC steps the active-set solver handed to clarabel (iteration cap, numerical trouble).
    pub mpc_solver_fallbacks: u64,
    /// Plant steps (of `sim.plant_dt_s`) with a rotor command saturated.
    pub rotor_saturation_steps: u64,
    /// Maximum tilt angle, deg.
    pub max_tilt_deg: f64,
}

/// One decimated log row (reference vs state, commands): the paper's Figs. 20–21.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogRow {
    /// Time, s.
    pub t: f64,
    /// Reference phase.
    pub phase: FlightPhase,
    /// Reference position, m.
    pub ref_p: [f64; 3],
    /// Reference velocity, m/s.
    pub ref_v: [f64; 3],
    /// True state `[x y z vx vy vz φ θ ψ p q r]`.
    pub x: [f64; 12],
    /// Applied command.
    pub cmd: QuadCommand,
    /// Terrain height under the vehicle, m.
    pub ground_z: f64,
    /// Wind, m/s.
    pub wind: [f64; 3],
    /// Controller mode.
    pub mode: ControlMode,
}

/// A fallback event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FallbackEvent {
    /// Time, s.
    pub t: f64,
    /// Reason.
    pub reason: String,
}

/// The result of a flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuadFlightLog {
    /// Metrics.
    pub metrics: QuadMetrics,
    /// Decimated log.
    pub rows: Vec<LogRow>,
    /// Fallback events.
    pub fallbacks: Vec<FallbackEvent>,
    /// Pass time windows of the reference.
    pub pass_windows: Vec<(f64, f64)>,
    /// Reference duration, s.
    pub reference_duration_s: f64,
}

/// Horizontal distance from a point to a polygon (0 inside).
pub fn point_polygon_distance(p: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n == 0 {
        return f64::INFINITY;
    }
    if n == 1 {
        return (p[0] - poly[0][0]).hypot(p[1] - poly[0][1]);
    }
    let mut inside = false;
    let mut best = f64::INFINITY;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy);
        best = best.min(d);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let xi = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * dx;
            if p[0] < xi {
                inside = !inside;
            }
        }
    }
    if inside && n >= 3 { 0.0 } else { best }
}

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

/// The simulated plant of `cfg` (its airframe, wind, noise and plant step) resting on
/// `terrain` at `home`, seeded by `seed`: what [`Flight::simulated`] flies.
pub fn sim_quadrotor<'a>(
    cfg: &QuadConfig,
    home: [f64; 2],
    terrain: impl Fn(f64, f64) -> f64 + 'a,
    seed: u64,
) -> Result<QuadrotorSim<'a>, QuadError> {
    let af = QuadAirframe::new(&cfg.airframe)?;
    QuadrotorSim::new(
        af,
        home,
        &cfg.wind,
        &cfg.noise,
        terrain,
        cfg.sim.plant_dt_s,
        seed,
    )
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
        let flying = {
            let x = match self.plant.truth() {
                Some(t) => t.state,
                None => x_meas,
            };
            let g = (self.world.true_terrain)(x[idx::X], x[idx::Y]);
            !g.is_finite() || x[idx::Z] - g > 0.3
        };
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
        if self.t + 1e-9 >= self.log_next {
            self.log_next += self.cfg.sim.log_every_s;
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

/// [`fly_passes`] planned on the map and flown in `world`'s truth ([`Flight::simulated`]).
pub fn fly_passes_in(
    path: &InterRowPath,
    home: [f64; 2],
    cfg: &QuadConfig,
    world: FlightWorld<'_>,
    seed: u64,
) -> Result<QuadFlightLog, QuadError> {
    let mut f = Flight::simulated(path, home, cfg, world, seed)?;
    while !f.is_done() {
        f.step()?;
    }
    Ok(f.finish())
}

/// Fly a whole mission in closed loop: take-off at `home`, the passes of `path`, the climb,
/// the diagonal overflight home and the landing, with wind and sensor noise seeded by `seed`.
pub fn fly_passes(
    path: &InterRowPath,
    home: [f64; 2],
    cfg: &QuadConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
    row_footprints: &[Vec<[f64; 2]>],
    seed: u64,
) -> Result<QuadFlightLog, QuadError> {
    let mut f = Flight::new(path, home, cfg, terrain, row_footprints, seed)?;
    while !f.is_done() {
        f.step()?;
    }
    Ok(f.finish())
}
