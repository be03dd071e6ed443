//! Quadrotor (Q4T class) for the in-field phase (paper §4.2, Figs. 20–21; PAPER-FACTS.md
//! "Phase 4b"): a nonlinear rigid-body model with rotor dynamics and seeded wind, the
//! terrain-following inter-row reference with take-off, landing and the return overflight, a
//! linear MPC on thrust and body torques (solved by the warm-started dual active-set solver of
//! `vigna-qp` on its condensed form, clarabel as reference and fallback), the controller/plant
//! split, the closed-loop simulation with the report metrics, and the MPC step-time benchmark.
//!
//! Pure library: no async, no I/O, no wall clock (time and seeds are arguments; only
//! [`bench`] reads a clock), deterministic for a given seed.
//!
//! Modules and the equations they implement:
//! - [`model`]: rigid-body dynamics (Newton–Euler, ZYX Euler-angle kinematics, first-order
//!   rotors, X mixer), airframe limits and the documented inertia;
//! - [`wind`]: the wind settings (mean wind + MIL-F-8785C low-altitude Dryden turbulence +
//!   discrete gusts) for the workspace's wind model, `vigna_domain::wind`;
//! - [`mpc`]: hover linearisation, ZOH discretisation (paper eq. 8), the finite-horizon cost
//!   (eq. 10) with the DARE terminal weight (the infinite-horizon cost, eq. 9), input and state
//!   boxes (eq. 11); the condensed QP on `vigna_qp::DenseQp` (Cholesky factor and
//!   `M = C L⁻ᵀ` computed once, warm-started from the last active set), and one persistent
//!   clarabel solver updated with `update_q`/`update_b` (reference, fallback);
//! - [`reference`]: the 3-D time-parameterised reference (`h_ref = h_terrain + 1.5 m` in the
//!   rows at 3 m/s; climb to 3 m above the terrain; diagonal overflight home; landing);
//! - [`control`]: [`control::QuadController`] (reference + MPC + disturbance observer +
//!   hover-then-land fallback) and the [`control::QuadrotorPlant`] trait;
//! - [`sim`]: [`sim::QuadrotorSim`], the step-wise [`sim::Flight`], [`sim::fly_passes`] and
//!   [`sim::QuadMetrics`];
//! - [`scenario`]: a synthetic 4-row block on a sloped terrain (tests, examples);
//! - [`bench`]: the MPC step-time benchmark (12 states, 4 inputs, N = 20) in the closed loop
//!   on the nonlinear plant in gusty wind, both solvers, with a replay through clarabel.

pub mod bench;
pub mod control;
pub mod error;
pub mod model;
pub mod mpc;
pub mod reference;
pub mod scenario;
pub mod sim;
pub mod wind;

pub use control::{
    ControlMode, ControlOutput, QuadController, QuadControllerConfig, QuadTruth, QuadrotorPlant,
};
pub use error::{MpcFailure, QuadError};
pub use model::{InputLimits, QuadAirframe, QuadAirframeConfig, QuadCommand, State12};
pub use mpc::{Formulation, Mpc, MpcConfig};
pub use reference::{
    FlightPhase, InterRowPath, MapBounds, PassSpan, RefPoint, ReferenceConfig, TrajectoryReference,
};
pub use sim::{
    Flight, FlightWorld, QuadConfig, QuadFlightLog, QuadMetrics, QuadrotorSim, fly_passes,
    fly_passes_in, sim_quadrotor,
};
pub use wind::QuadWindConfig;
