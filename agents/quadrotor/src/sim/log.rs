//! What a flight leaves: the report's metrics, the decimated log and the fallback events.

use serde::Serialize;

use crate::control::ControlMode;
use crate::model::QuadCommand;
use crate::reference::FlightPhase;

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
        best = best.min(vigna_domain::geometry::seg_dist(p, a, b));
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let xi = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < xi {
                inside = !inside;
            }
        }
    }
    if inside && n >= 3 { 0.0 } else { best }
}
