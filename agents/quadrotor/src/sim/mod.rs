//! Closed-loop simulation: the simulated plant ([`plant`]: nonlinear model + seeded wind +
//! seeded sensor noise + ground contact), the step-wise [`Flight`] for the agent runtime
//! ([`flight`]: the controller on the plant it is handed), [`fly_passes`] for a whole mission on
//! a fresh simulated plant, and the report metrics ([`log`]).

use serde::{Deserialize, Serialize};

use crate::control::QuadControllerConfig;
use crate::error::QuadError;
use crate::model::{QuadAirframe, QuadAirframeConfig};
use crate::mpc::MpcConfig;
use crate::reference::{InterRowPath, ReferenceConfig};
use crate::wind::QuadWindConfig;

pub mod flight;
pub mod log;
pub mod plant;

pub use flight::{Flight, FlightWorld, StepReport};
pub use log::{FallbackEvent, LogRow, QuadFlightLog, QuadMetrics, point_polygon_distance};
pub use plant::{QuadSensorNoise, QuadrotorSim};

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
