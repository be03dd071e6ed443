//! Closed-loop survey flight: [`FlightController`] flying the plant it is handed
//! ([`fly_mission_on`], through the [`FixedWingPlant`] seam; [`fly_mission`]: a fresh
//! [`FixedWingSim`]) over a ground, with camera triggers, a decimated log and the metrics of
//! the report.

use serde::{Deserialize, Serialize};

use crate::FlightError;
use crate::control::{
    FixedWingPlant, FixedWingSensorNoise, FixedWingSim, FlightController, FlightControllerConfig,
};
use crate::guidance::{GuidanceReference, Waypoint, bearing};
use crate::model::{Actuators, AircraftState, Commands, trim, wrap_pi};
use crate::tube_mpc::TubeFigures;
use crate::wind::SurveyWindConfig;

/// Camera trigger and field of view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// trigger rate, Hz (paper: 1 Hz)
    pub rate_hz: f64,
    /// half-angle of the field of view across track, rad
    pub half_angle_across_rad: f64,
    /// half-angle along track, rad
    pub half_angle_along_rad: f64,
}

impl Default for CameraConfig {
    /// MicaSense RedEdge: 4.8 × 3.6 mm sensor, f = 5.4 mm, long side across track.
    fn default() -> Self {
        Self {
            rate_hz: 1.0,
            half_angle_across_rad: (2.4f64 / 5.4).atan(),
            half_angle_along_rad: (1.8f64 / 5.4).atan(),
        }
    }
}

/// Everything a simulated flight needs besides the waypoints, the terrain and the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightConfig {
    pub controller: FlightControllerConfig,
    /// the actual wind of this flight
    pub wind: SurveyWindConfig,
    pub sensor_noise: FixedWingSensorNoise,
    pub camera: CameraConfig,
    /// plant integration step, s
    pub sim_dt_s: f64,
    /// give up after this flight time, s (None: 3 × path length / airspeed + 60 s)
    pub max_time_s: Option<f64>,
    /// keep every n-th control step in the track and control logs
    pub log_every: usize,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            controller: FlightControllerConfig::default(),
            wind: SurveyWindConfig::default(),
            sensor_noise: FixedWingSensorNoise::default(),
            camera: CameraConfig::default(),
            sim_dt_s: 0.01,
            max_time_s: None,
            log_every: 5,
        }
    }
}

/// One camera trigger.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Capture {
    pub time_s: f64,
    /// ENU position of the camera, m
    pub position: [f64; 3],
    /// roll, pitch, yaw (yaw = heading clockwise from north), rad
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    /// ground footprint corners (front-left, front-right, rear-right, rear-left), ENU m, on the
    /// horizontal plane at the terrain height under the aircraft; None if a corner ray does not
    /// reach the ground
    pub footprint: Option<[[f64; 3]; 4]>,
}

/// A decimated track sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightTrackSample {
    pub time_s: f64,
    /// true state
    pub state: AircraftState,
    pub reference: GuidanceReference,
    /// terrain height under the aircraft, m
    pub terrain_m: f64,
    /// wind, ENU m/s
    pub wind: [f64; 3],
}

/// A decimated control sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlSample {
    pub time_s: f64,
    pub commands: Commands,
    /// actuator positions
    pub actuators: Actuators,
    pub feasible: bool,
}

/// Largest deviations from the guidance reference, % (altitude of the reference height above
/// the terrain, heading of π, airspeed of V_ref).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DeviationPct {
    pub altitude: f64,
    pub heading: f64,
    pub airspeed: f64,
    /// the largest of the three
    pub max: f64,
}

/// Control steps (true state) outside the ±bound of the reference.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StateExceedances {
    pub altitude: u64,
    pub heading: u64,
    pub airspeed: u64,
}

/// Control steps where the control law demanded a command outside the actuator band (±20 %
/// about trim; the controller clamps what it sends), and the largest excess beyond the band.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ActuatorViolations {
    pub throttle: u64,
    pub elevator: u64,
    pub aileron: u64,
    pub total: u64,
    /// largest excess (throttle, elevator rad, aileron rad)
    pub max_excess: [f64; 3],
}

/// The figures of the survey report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightMetrics {
    pub max_dev_pct: DeviationPct,
    /// the state bound as a percentage (10)
    pub state_bound_pct: f64,
    pub state_exceedances: StateExceedances,
    pub constraint_violations: ActuatorViolations,
    pub captures: usize,
    /// mean wind speed, m/s
    pub wind_mps: f64,
    /// turbulence intensity σ, m/s
    pub turbulence_sigma_mps: f64,
    /// largest wind speed met, m/s
    pub wind_max_mps: f64,
    pub mpc_steps: u64,
    pub infeasible_steps: u64,
    pub tube_resets: u64,
    pub mean_solver_iterations: f64,
    /// MPC steps the active-set solver handed to clarabel (iteration cap, numerical trouble)
    #[serde(default)]
    pub solver_fallbacks: u64,
    pub completed: bool,
    pub flight_time_s: f64,
    /// lowest height above the ground the flight was judged over (the true ground in the
    /// agent's simulation), m
    #[serde(default)]
    pub agl_min_m: f64,
    /// cross-track error ε_r during straight flight (eq. 1): largest and mean, m
    pub cross_track_max_m: f64,
    pub cross_track_mean_m: f64,
    /// plain-language list of the constraints that could not be held (empty when all held)
    pub unheld: Vec<String>,
}

/// The result of a flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurveyFlightLog {
    pub waypoints: Vec<Waypoint>,
    pub track: Vec<FlightTrackSample>,
    pub controls: Vec<ControlSample>,
    pub captures: Vec<Capture>,
    pub metrics: FlightMetrics,
    pub tube: TubeFigures,
}

/// Footprint of a nadir camera fixed to the body, on the horizontal plane at `ground_m`.
/// Attitude: roll φ, pitch θ, yaw ψ (clockwise from north); body axes forward-right-down.
pub fn footprint(
    position: [f64; 3],
    roll: f64,
    pitch: f64,
    yaw: f64,
    half_across: f64,
    half_along: f64,
    ground_m: f64,
) -> Option<[[f64; 3]; 4]> {
    let height = position[2] - ground_m;
    if !(height.is_finite() && height > 0.0) {
        return None;
    }
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    // body -> NED: Rz(ψ) Ry(θ) Rx(φ)
    let r = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ];
    let (ta, tx) = (half_along.tan(), half_across.tan());
    let corners = [(ta, -tx), (ta, tx), (-ta, tx), (-ta, -tx)];
    let mut out = [[0.0; 3]; 4];
    for (k, (fx, fy)) in corners.iter().enumerate() {
        let d = [*fx, *fy, 1.0];
        let ned = [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ];
        let (de, dn, du) = (ned[1], ned[0], -ned[2]);
        if du > -1e-6 {
            return None;
        }
        let t = -height / du;
        out[k] = [position[0] + t * de, position[1] + t * dn, ground_m];
    }
    Some(out)
}

/// A boustrophedon test grid: `legs` parallel transects of `leg_m` along east, `spacing_m`
/// apart northwards, each waypoint `agl_m` above `terrain`.
pub fn snake_grid(
    legs: usize,
    leg_m: f64,
    spacing_m: f64,
    agl_m: f64,
    terrain: &dyn Fn(f64, f64) -> f64,
) -> Vec<Waypoint> {
    let mut w = Vec::with_capacity(2 * legs);
    for i in 0..legs {
        let n = i as f64 * spacing_m;
        let (e0, e1) = if i % 2 == 0 {
            (0.0, leg_m)
        } else {
            (leg_m, 0.0)
        };
        for e in [e0, e1] {
            w.push(Waypoint {
                east: e,
                north: n,
                up: terrain(e, n) + agl_m,
            });
        }
    }
    w
}

/// The terrain of the synthetic test survey: a gentle plane rising 1.5 % towards east and 1 %
/// towards north from 250 m AMSL.
pub fn gentle_slope(east: f64, north: f64) -> f64 {
    250.0 + 0.015 * east + 0.01 * north
}

/// The synthetic test survey: a snake grid of 4 legs of 300 m, 80 m apart, 150 m above
/// [`gentle_slope`].
pub fn synthetic_survey() -> Vec<Waypoint> {
    snake_grid(4, 300.0, 80.0, 150.0, &gentle_slope)
}

/// What [`fly_mission_on`] tells its caller after each control step.
#[derive(Debug, Clone, Copy)]
pub struct FlightStep<'a> {
    /// Flight time at the start of the step, s.
    pub time_s: f64,
    /// The true aircraft state.
    pub state: &'a AircraftState,
    /// The guidance reference of the step.
    pub reference: &'a GuidanceReference,
    /// The camera trigger of this step, if any.
    pub capture: Option<&'a Capture>,
    /// The leg being flown (index of its first waypoint) and the number of legs.
    pub leg: Option<usize>,
    pub legs: usize,
}

/// The simulated aircraft a flight of `waypoints` starts with in [`fly_mission`]: trimmed at
/// the guidance airspeed on the first waypoint, heading for the second, with `cfg`'s wind and
/// sensor noise seeded by `seed`.
pub fn sim_aircraft(
    waypoints: &[Waypoint],
    cfg: &FlightConfig,
    seed: u64,
) -> Result<FixedWingSim, FlightError> {
    let ccfg = &cfg.controller;
    let [w0, w1, ..] = waypoints else {
        let few = crate::GuidanceError::TooFewWaypoints(waypoints.len());
        return Err(FlightError::Control(crate::ControlError::Guidance(few)));
    };
    let t0 = trim(&ccfg.airframe, ccfg.guidance.airspeed_mps)?;
    let heading0 = bearing((w0.east, w0.north), (w1.east, w1.north));
    let initial = t0.state_at(w0.east, w0.north, w0.up, heading0);
    Ok(FixedWingSim::new(
        &ccfg.airframe,
        initial,
        &cfg.wind,
        &cfg.sensor_noise,
        cfg.sim_dt_s,
        seed,
    )?)
}

/// Fly `waypoints` in closed loop (controller at `controller.control_dt_s`, plant at
/// `sim_dt_s`) on a fresh simulated aircraft ([`sim_aircraft`]) over `terrain`.
pub fn fly_mission(
    waypoints: &[Waypoint],
    cfg: &FlightConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
    seed: u64,
) -> Result<SurveyFlightLog, FlightError> {
    let mut plant = sim_aircraft(waypoints, cfg, seed)?;
    fly_mission_on(&mut plant, waypoints, cfg, terrain, &mut |_| true)
}

/// Fly `waypoints` on `plant` (the vehicle seam; the flight never builds one) over `terrain`
/// (the ground the camera footprints and the height figures are taken on: the true ground in
/// a simulation that has one), with a hook called after every control step, before the
/// commands are applied: an agent runtime paces the flight to its clock there and forwards
/// captures. The flight stops early (not completed) when the hook returns `false`.
pub fn fly_mission_on(
    plant: &mut dyn FixedWingPlant,
    waypoints: &[Waypoint],
    cfg: &FlightConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
    on_step: &mut dyn FnMut(&FlightStep<'_>) -> bool,
) -> Result<SurveyFlightLog, FlightError> {
    fly_mission_with(
        plant,
        waypoints,
        cfg,
        terrain,
        on_step,
        &mut |mpc, z0, t| mpc.solve(z0, t),
    )
}

/// [`fly_mission_on`] with the controller's nominal solve done by `solve` (see
/// [`FlightController::step_with`]): the benchmark times the solve in this loop.
pub fn fly_mission_with(
    plant: &mut dyn FixedWingPlant,
    waypoints: &[Waypoint],
    cfg: &FlightConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
    on_step: &mut dyn FnMut(&FlightStep<'_>) -> bool,
    solve: &mut crate::control::NominalSolveFn<'_>,
) -> Result<SurveyFlightLog, FlightError> {
    validate_flight(cfg)?;
    let mut ctl = FlightController::new(waypoints, &cfg.controller)?;
    let dt = cfg.controller.control_dt_s;
    let max_time = max_flight_time(waypoints, cfg)?;
    let band = ctl.actuator_band();
    let bound_pct = cfg.controller.mpc.state_bound_frac * 100.0;
    let mut tally = FlightTally::default();
    let mut track = Vec::new();
    let mut controls = Vec::new();
    let mut captures = Vec::new();
    let mut next_capture = 0.0;
    let mut k: u64 = 0;
    let mut completed = false;
    let t0 = plant.time_s();
    loop {
        let now = plant.time_s() - t0;
        if now > max_time {
            break;
        }
        let meas = plant.measure();
        let cmd = ctl.step_with(now, &meas, solve);
        let Some(info) = ctl.last_step().copied() else {
            return Err(FlightError::BadConfig("controller produced no step"));
        };
        let r = info.reference;
        if r.done {
            completed = true;
            break;
        }
        // the figures on the true state, or on the measured one without ground truth
        let (truth, act, wind) = match plant.truth() {
            Some(t) => (t.state.aircraft, t.state.actuators, t.wind_mps),
            None => (meas, cmd, [0.0; 3]),
        };
        let ground = terrain(truth.east, truth.north);
        if !ground.is_finite() {
            return Err(FlightError::Terrain {
                east: truth.east,
                north: truth.north,
            });
        }
        tally.cross_track(waypoints, &r, &truth);
        tally.deviations(&r, &truth, ground, bound_pct);
        tally.actuator_band(&info.demanded.to_array(), &band);
        tally.agl_min = tally.agl_min.min(truth.up - ground);
        tally.wind_max = tally
            .wind_max
            .max((wind[0] * wind[0] + wind[1] * wind[1] + wind[2] * wind[2]).sqrt());
        let captures_before = captures.len();
        trigger_camera(
            &cfg.camera,
            now,
            &truth,
            ground,
            &mut next_capture,
            &mut captures,
        );
        if k.is_multiple_of(cfg.log_every as u64) {
            track.push(FlightTrackSample {
                time_s: now,
                state: truth,
                reference: r,
                terrain_m: ground,
                wind,
            });
            controls.push(ControlSample {
                time_s: now,
                commands: cmd,
                actuators: act,
                feasible: info.feasible,
            });
        }
        let step = FlightStep {
            time_s: now,
            state: &truth,
            reference: &r,
            capture: captures[captures_before..].last(),
            leg: r.leg,
            legs: waypoints.len().saturating_sub(1),
        };
        if !on_step(&step) {
            break;
        }
        plant.apply(&cmd, dt)?;
        k += 1;
    }
    let metrics = flight_metrics(
        tally,
        &ctl,
        cfg,
        captures.len(),
        completed,
        plant.time_s() - t0,
        max_time,
    );
    Ok(SurveyFlightLog {
        waypoints: waypoints.to_vec(),
        track,
        controls,
        captures,
        metrics,
        tube: ctl.tube_figures().clone(),
    })
}

/// The camera triggers due by `now` (at the camera rate), with their ground footprints.
fn trigger_camera(
    camera: &CameraConfig,
    now: f64,
    truth: &AircraftState,
    ground: f64,
    next_capture: &mut f64,
    captures: &mut Vec<Capture>,
) {
    let ha = camera.half_angle_across_rad;
    let hl = camera.half_angle_along_rad;
    while now + 1e-9 >= *next_capture {
        let pitch = truth.pitch();
        let pos = [truth.east, truth.north, truth.up];
        captures.push(Capture {
            time_s: now,
            position: pos,
            roll: truth.roll,
            pitch,
            yaw: truth.heading,
            footprint: footprint(pos, truth.roll, pitch, truth.heading, ha, hl, ground),
        });
        *next_capture += 1.0 / camera.rate_hz;
    }
}

/// The report's metrics from the running figures and the controller's counters.
fn flight_metrics(
    tally: FlightTally,
    ctl: &FlightController,
    cfg: &FlightConfig,
    captures: usize,
    completed: bool,
    flight_time_s: f64,
    max_time: f64,
) -> FlightMetrics {
    let FlightTally {
        mut dev,
        exc,
        viol,
        wind_max,
        agl_min,
        cte_max,
        cte_sum,
        cte_n,
    } = tally;
    dev.max = dev.altitude.max(dev.heading).max(dev.airspeed);
    let stats = ctl.stats();
    let bound_pct = cfg.controller.mpc.state_bound_frac * 100.0;
    let mut unheld = unheld_limits(
        &dev,
        &exc,
        &viol,
        bound_pct,
        cfg.controller.mpc.actuator_band_frac,
    );
    if !completed {
        unheld.push(format!("mission not completed within {max_time:.0} s"));
    }
    FlightMetrics {
        max_dev_pct: dev,
        state_bound_pct: bound_pct,
        state_exceedances: exc,
        constraint_violations: viol,
        captures,
        wind_mps: cfg.wind.mean_speed_mps(),
        turbulence_sigma_mps: cfg.wind.turbulence_sigma_mps,
        wind_max_mps: wind_max,
        mpc_steps: stats.steps,
        infeasible_steps: stats.infeasible_steps,
        tube_resets: stats.tube_resets,
        solver_fallbacks: stats.solver_fallbacks,
        mean_solver_iterations: if stats.steps > stats.infeasible_steps {
            stats.solver_iterations as f64 / (stats.steps - stats.infeasible_steps) as f64
        } else {
            0.0
        },
        completed,
        flight_time_s,
        agl_min_m: if agl_min.is_finite() { agl_min } else { 0.0 },
        cross_track_max_m: cte_max,
        cross_track_mean_m: if cte_n > 0 {
            cte_sum / cte_n as f64
        } else {
            0.0
        },
        unheld,
    }
}

/// Checks the flight settings: the log decimation and the camera.
fn validate_flight(cfg: &FlightConfig) -> Result<(), FlightError> {
    if cfg.log_every == 0 {
        return Err(FlightError::BadConfig("log_every must be at least 1"));
    }
    if !(cfg.camera.rate_hz.is_finite() && cfg.camera.rate_hz > 0.0) {
        return Err(FlightError::BadConfig("camera rate must be positive"));
    }
    let ha = cfg.camera.half_angle_across_rad;
    let hl = cfg.camera.half_angle_along_rad;
    if !(ha.is_finite() && hl.is_finite() && ha > 0.0 && hl > 0.0 && ha < 1.4 && hl < 1.4) {
        return Err(FlightError::BadConfig(
            "camera half-angles must be in (0, 1.4) rad",
        ));
    }
    Ok(())
}

/// The configured time limit, or three times the path's flight time plus a minute.
fn max_flight_time(waypoints: &[Waypoint], cfg: &FlightConfig) -> Result<f64, FlightError> {
    let path: f64 = waypoints
        .windows(2)
        .map(|p| ((p[1].east - p[0].east).powi(2) + (p[1].north - p[0].north).powi(2)).sqrt())
        .sum();
    match cfg.max_time_s {
        Some(t) if t.is_finite() && t > 0.0 => Ok(t),
        Some(_) => Err(FlightError::BadConfig("max_time_s must be positive")),
        None => Ok(3.0 * path / cfg.controller.guidance.airspeed_mps + 60.0),
    }
}

/// The running figures of the metrics: deviations, exceedances, actuator-band violations, the
/// strongest wind, the lowest height above ground and the cross-track error on straight legs.
struct FlightTally {
    dev: DeviationPct,
    exc: StateExceedances,
    viol: ActuatorViolations,
    wind_max: f64,
    agl_min: f64,
    cte_max: f64,
    cte_sum: f64,
    cte_n: u64,
}

impl Default for FlightTally {
    fn default() -> Self {
        Self {
            dev: DeviationPct::default(),
            exc: StateExceedances::default(),
            viol: ActuatorViolations::default(),
            wind_max: 0.0,
            agl_min: f64::INFINITY,
            cte_max: 0.0,
            cte_sum: 0.0,
            cte_n: 0,
        }
    }
}

impl FlightTally {
    /// The cross-track error of the true position on a straight leg.
    fn cross_track(
        &mut self,
        waypoints: &[Waypoint],
        r: &GuidanceReference,
        truth: &AircraftState,
    ) {
        if r.phase == crate::guidance::GuidancePhase::Straight
            && let Some(i) = r.leg
        {
            let (a, b) = (waypoints[i], waypoints[i + 1]);
            let c = crate::guidance::cross_track_error(
                (truth.east, truth.north),
                (a.east, a.north),
                (b.east, b.north),
            );
            self.cte_max = self.cte_max.max(c);
            self.cte_sum += c;
            self.cte_n += 1;
        }
    }

    /// Deviations of the true state from the reference, in % of the reference's scale.
    fn deviations(
        &mut self,
        r: &GuidanceReference,
        truth: &AircraftState,
        ground: f64,
        bound_pct: f64,
    ) {
        let (dev, exc) = (&mut self.dev, &mut self.exc);
        let agl_ref = (r.altitude - ground).max(1.0);
        let d_alt = (truth.up - r.altitude).abs() / agl_ref * 100.0;
        let d_hdg = wrap_pi(truth.heading - r.heading).abs() / std::f64::consts::PI * 100.0;
        let d_spd = (truth.airspeed - r.airspeed).abs() / r.airspeed * 100.0;
        dev.altitude = dev.altitude.max(d_alt);
        dev.heading = dev.heading.max(d_hdg);
        dev.airspeed = dev.airspeed.max(d_spd);
        exc.altitude += u64::from(d_alt > bound_pct);
        exc.heading += u64::from(d_hdg > bound_pct);
        exc.airspeed += u64::from(d_spd > bound_pct);
    }

    /// The actuator band against the law's demand (the commands sent are clamped at the band).
    fn actuator_band(&mut self, c: &[f64; 3], band: &[(f64, f64); 3]) {
        let viol = &mut self.viol;
        let mut any = false;
        for j in 0..3 {
            let excess = (band[j].0 - c[j]).max(c[j] - band[j].1);
            if excess > 1e-9 {
                any = true;
                viol.max_excess[j] = viol.max_excess[j].max(excess);
                match j {
                    0 => viol.throttle += 1,
                    1 => viol.elevator += 1,
                    _ => viol.aileron += 1,
                }
            }
        }
        viol.total += u64::from(any);
    }
}

/// The limits the flight did not hold, in words.
fn unheld_limits(
    dev: &DeviationPct,
    exc: &StateExceedances,
    viol: &ActuatorViolations,
    bound_pct: f64,
    actuator_band_frac: f64,
) -> Vec<String> {
    let mut unheld = Vec::new();
    let names = [
        ("altitude", dev.altitude, exc.altitude),
        ("heading", dev.heading, exc.heading),
        ("airspeed", dev.airspeed, exc.airspeed),
    ];
    for (name, d, n) in names {
        if n > 0 {
            unheld.push(format!(
                "{name} outside ±{bound_pct:.0} % of the reference in {n} control steps (largest {d:.1} %)"
            ));
        }
    }
    let act_names = [
        ("throttle", viol.throttle, viol.max_excess[0], ""),
        (
            "elevator",
            viol.elevator,
            viol.max_excess[1].to_degrees(),
            "°",
        ),
        (
            "aileron",
            viol.aileron,
            viol.max_excess[2].to_degrees(),
            "°",
        ),
    ];
    for (name, n, e, unit) in act_names {
        if n > 0 {
            unheld.push(format!(
                "{name} command outside its ±{:.0} % band in {n} control steps (largest excess {e:.3}{unit})",
                actuator_band_frac * 100.0
            ));
        }
    }
    unheld
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_footprint_matches_the_paper_figures() {
        let c = CameraConfig::default();
        let f = footprint(
            [0.0, 0.0, 150.0],
            0.0,
            0.0,
            0.0,
            c.half_angle_across_rad,
            c.half_angle_along_rad,
            0.0,
        )
        .expect("footprint");
        // heading north: across track is east-west, 133 m; along track north-south, 100 m
        let across = (f[1][0] - f[0][0]).abs();
        let along = (f[0][1] - f[3][1]).abs();
        assert!((across - 133.3).abs() < 0.1, "{across}");
        assert!((along - 100.0).abs() < 0.1, "{along}");
        // front-left is north-west of the aircraft
        assert!(f[0][0] < 0.0 && f[0][1] > 0.0);
    }

    #[test]
    fn footprint_follows_yaw_and_roll() {
        let c = CameraConfig::default();
        let (ha, hl) = (c.half_angle_across_rad, c.half_angle_along_rad);
        // heading east: across track becomes north-south
        let f = footprint(
            [0.0, 0.0, 150.0],
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            ha,
            hl,
            0.0,
        )
        .expect("fp");
        assert!(((f[1][1] - f[0][1]).abs() - 133.3).abs() < 0.1);
        // banked right (right wing down), heading north: the belly and the camera face west
        let f = footprint([0.0, 0.0, 150.0], 0.1, 0.0, 0.0, ha, hl, 0.0).expect("fp");
        let centre_e: f64 = f.iter().map(|p| p[0]).sum::<f64>() / 4.0;
        assert!(centre_e < -10.0, "{centre_e}");
        // below the ground: none
        assert!(footprint([0.0, 0.0, -1.0], 0.0, 0.0, 0.0, ha, hl, 0.0).is_none());
    }

    #[test]
    fn snake_grid_alternates_direction() {
        let t = |e: f64, n: f64| 100.0 + 0.01 * e + 0.02 * n;
        let w = snake_grid(4, 300.0, 60.0, 150.0, &t);
        assert_eq!(w.len(), 8);
        assert_eq!((w[1].east, w[2].east, w[3].east), (300.0, 300.0, 0.0));
        assert!((w[7].up - (100.0 + 0.02 * 180.0 + 150.0)).abs() < 1e-9);
    }
}
