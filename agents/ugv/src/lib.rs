//! Four-wheel-steering UGV (the DiSAFA robot) of the vineyard case study, section 4.1: the pure
//! algorithm library. No async, no wall clock in the algorithms (time steps and seeds are
//! arguments), deterministic seeded randomness (ChaCha8), errors as `thiserror` enums.
//!
//! Modules and the paper's equations they implement:
//! - [`world`]: the planning world (row canopy polygons, virtual row-end and fence segments,
//!   turning areas) with parry2d collision queries for the vehicle footprint (1.5 × 1.0 m
//!   rectangle or a disc) and a uniform-grid broad phase.
//! - [`kinematics`]: the 4WS kinematic model: side-slip β, yaw rate, ICR, each wheel's Ackermann
//!   angle, ICR distance (eq. 28) and no-slip speed v_ij = Ω r_ij (eq. 29); R_min ≈ 1.77 m.
//! - [`rrt_star`]: RRT* (Karaman & Frazzoli 2011) with the goal-distance quartile heuristic
//!   (eq. 22), geometric (disc) and kinematic modes; the kinematic mode is RRT* on SE(2) with
//!   exact steering from [`curves`] (Dubins forward, Reeds–Shepp with reverse at the config's
//!   reverse and cusp costs), a k-d tree near set, lazy edge checks and informed sampling.
//! - [`curves`]: the exact Dubins and Reeds–Shepp curves from the circle geometry, checked
//!   against OMPL's lengths; [`dubins`] keeps the closed-form Dubins words (an independent check)
//!   and the `Piece` type.
//! - [`dwa`]: the dynamic window approach with the cost J = α·d_O + β·d_goal (eq. 23), circular
//!   safety zone and receding horizon.
//! - [`control`]: the proportional steering law on a virtual wheel at the CoG (eqs. 24–26) and
//!   the wheel-speed QP min ‖αᵀv − β‖² s.t. the linearised no-slip constraints |A v| ≤ ε and the
//!   wheel limits (eqs. 27, 30–33), solved with clarabel.
//! - [`plant`]: the vehicle behind the [`plant::UgvPlant`] trait; [`plant::UgvSim`] simulates it
//!   with seeded wheel/lateral slip and sensor noise.
//! - [`drive`]: driving passes: the [`drive::Pass`]es, their reference segments and the path
//!   tracker, turn planning (RRT* then DWA), the step-wise [`drive::UgvAutopilot`] and the
//!   closed-loop [`drive::drive_passes`] with the report's metrics (passes, distance,
//!   cross-track error, collisions, turning-area exits, slip, limit violations, decimated track
//!   and commands).
//! - [`bench`]: the vineyard U-turn benchmark (both planner modes) and the DWA and wheel-QP
//!   timings; the only module that reads the clock.
pub mod bench;
pub mod control;
pub mod curves;
pub mod drive;
pub mod dubins;
pub mod dwa;
pub mod kinematics;
pub mod plant;
pub mod rrt_star;
pub mod world;
