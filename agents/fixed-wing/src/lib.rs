//! Fixed-wing UAV (MH900 class) for the survey phase: vehicle model, wind, waypoint guidance
//! and tube-based robust MPC, with a closed-loop simulator. Pure library: no async, no clock
//! (time and seeds are arguments), deterministic for a given seed.
//!
//! Modules and the paper's equations (Mammarella et al. 2021, section 2):
//! - [`model`]: flying-wing point-mass model with bank-to-turn, short-period and roll
//!   dynamics, first-order actuators, trim and linearisation/ZOH discretisation (the plant of
//!   eq. 8; the paper gives no aerodynamic data, the coefficients are ours and documented);
//! - [`wind`]: the survey's wind settings (mean wind, fixed-direction Dryden turbulence,
//!   optional discrete gusts) for the workspace's wind model, `vigna_domain::wind`, and the
//!   disturbance box W of eq. 8;
//! - [`guidance`]: waypoint approach, turn, straight flight with cross-track correction
//!   (eqs. 1–5) and the altitude ramp (eqs. 6–7);
//! - [`tube_mpc`]: LQR gain K and terminal cost P, the Raković outer approximation of the mRPI
//!   set (eq. 14) through its support function, the tightened sets (eqs. 15–18) and the nominal
//!   MPC (eqs. 19–20), condensed and solved by the warm-started dual active-set solver of
//!   `vigna-qp` (clarabel on the sparse form as reference and fallback); u = v* + K(x − z)
//!   (eq. 12);
//! - [`control`]: the controller (guidance + tube MPC) behind a small boundary from the plant
//!   ([`control::FixedWingPlant`], [`control::FixedWingSim`]);
//! - [`sim`]: closed-loop survey flight with camera triggers and footprints, log and metrics;
//! - [`bench`]: tube-MPC step time in the closed loop (both solvers, with a replay through
//!   clarabel) and offline tube computation time.
//!
//! Using it from an agent runtime: build a [`FlightController`] once per mission
//! (`FlightController::new(&waypoints, &FlightControllerConfig::default())`, which does the offline
//! design), then every `control_dt_s` (0.1 s) call `step(now_s, &measured_state)` and send the
//! returned [`Commands`] to the plant; [`FlightController::last_step`] gives the reference,
//! feasibility and the commands, [`FlightController::stats`] the counters,
//! [`FlightController::mission_done`] the end. [`sim::fly_mission`] does all of this against
//! [`FixedWingSim`] and also logs camera captures and the report metrics.
//!
//! Readings of the paper that are ours (documented where they are used): the aerodynamic
//! coefficients; "±20 % of trim" for the actuators read as ±20 % of each actuator's span about
//! trim (full throttle travel, maximum surface deflection), because the surfaces trim near
//! zero; the ±10 % state band refers to V_ref for airspeed, to the 150 m survey height for
//! altitude and to π for heading; the dimensionless ε_max of eq. 3 is scaled to metres; the
//! disturbance set W is an equivalent bound on the per-step turbulence change (see
//! [`wind::disturbance_box`] and [`tube_mpc::TubeMpcConfig::w_n_sigma`]).

// index loops mirror the matrix notation of the equations
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod control;
pub mod guidance;
pub mod model;
pub mod sim;
pub mod tube_mpc;
pub mod wind;

pub use control::{
    ControllerStats, FixedWingPlant, FixedWingSensorNoise, FixedWingSim, FixedWingTruth,
    FlightController, FlightControllerConfig, StepInfo,
};
pub use guidance::{Guidance, GuidanceConfig, GuidancePhase, GuidanceReference, Waypoint};
pub use model::{Actuators, AircraftState, Commands, FixedWingAirframe, State, Trim};
pub use sim::{
    CameraConfig, Capture, FlightConfig, FlightMetrics, FlightStep, SurveyFlightLog, fly_mission,
    fly_mission_on, sim_aircraft,
};
pub use tube_mpc::{TubeFigures, TubeMpcConfig};
pub use wind::SurveyWindConfig;

/// Errors of the vehicle model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("airframe parameter `{0}` must be finite and positive")]
    BadParameter(&'static str),
    #[error("bad model input: {0}")]
    BadInput(&'static str),
    #[error("no trim at {airspeed} m/s: {reason}")]
    TrimFailed { airspeed: f64, reason: &'static str },
}

/// Errors of the wind configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindError {
    #[error("turbulence direction must be a non-zero finite vector")]
    BadDirection,
    #[error("wind setting `{0}` must be finite (and non-negative where it is a size)")]
    BadValue(&'static str),
}

/// Errors of the guidance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GuidanceError {
    #[error("guidance setting `{0}` is out of range")]
    BadConfig(&'static str),
    #[error("a mission needs at least 2 waypoints, got {0}")]
    TooFewWaypoints(usize),
    #[error("waypoint {0} has a non-finite coordinate")]
    NonFiniteWaypoint(usize),
    #[error("waypoint {0} is within 1 m of the previous one")]
    DuplicateWaypoint(usize),
}

/// Errors of the tube-MPC design and solve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    #[error("tube-MPC setting: {0}")]
    BadConfig(&'static str),
    #[error("LQR: {0}")]
    Riccati(&'static str),
    #[error("A + BK is not Schur stable (spectral radius {0})")]
    NotStabilising(f64),
    #[error("no s ≤ {0} satisfies A_K^s W ⊆ α W for the configured α")]
    RakovicNotFound(usize),
    #[error(
        "the tube ({tube}) is wider than the {what} limit ({bound}): constraints cannot be tightened"
    )]
    TubeTooLarge {
        what: &'static str,
        bound: f64,
        tube: f64,
    },
    #[error("clarabel: {0}")]
    Solver(String),
    #[error("targets must have horizon + 1 entries")]
    BadTargets,
    #[error("non-finite nominal state or targets")]
    NonFinite,
}

/// Errors building the controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("controller setting: {0}")]
    BadConfig(&'static str),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Guidance(#[from] GuidanceError),
    #[error(transparent)]
    Mpc(#[from] MpcError),
    #[error(transparent)]
    Wind(#[from] WindError),
}

/// Errors of the simulated plant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FixedWingSimError {
    #[error("plant setting: {0}")]
    BadConfig(&'static str),
    #[error("the simulated aircraft left its flight envelope at t = {time_s:.2} s")]
    Diverged { time_s: f64 },
}

/// Errors of a simulated flight.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error("flight setting: {0}")]
    BadConfig(&'static str),
    #[error(transparent)]
    Control(#[from] ControlError),
    #[error(transparent)]
    FixedWingPlant(#[from] FixedWingSimError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("terrain height is not finite at east {east:.1} m, north {north:.1} m")]
    Terrain { east: f64, north: f64 },
}
