//! MH900-class flying-wing model for closed-loop simulation.
//!
//! A point-mass model with bank-to-turn (zero sideslip, coordinated flight), short-period pitch
//! dynamics, roll subsidence and first-order actuators. It is the plant the tube MPC of
//! [`crate::tube_mpc`] controls; the paper (section 2) does not give the MH900's aerodynamic
//! data, so the coefficients below are our documented choice for a 1.2 kg, 0.9 m flying wing.
//!
//! Frames and conventions:
//! - position in local ENU metres (`east`, `north`, `up`), `up` is the altitude AMSL;
//! - `airspeed`, `gamma` (air-relative flight-path angle, positive climbing) and `heading`
//!   (direction of the air-relative velocity, radians **clockwise from north**: 0 = north,
//!   π/2 = east, as in the paper's N/E guidance) describe the velocity relative to the air mass;
//!   with zero sideslip the nose points along it, so `heading` is also the yaw angle;
//! - `alpha` angle of attack, `pitch_rate` body pitch rate q, `roll` bank angle φ (positive right
//!   wing down), `roll_rate` p;
//! - actuators: `throttle` in [0, 1], `elevator` and `aileron` in radians (elevon mixing is
//!   implicit: symmetric deflection is "elevator", antisymmetric is "aileron").
//!
//! Equations (S: wing area, c: mean chord, b: span, q̄ = ½ρV²):
//! ```text
//! CL = CL0 + CLα α + CLq q c/(2V) + CLδe δe        CD = CD0 + k CL²
//! Cm = Cm0 + Cmα α + Cmq q c/(2V) + Cmδe δe        Cl = Clp p b/(2V) + Clδa δa
//! T  = δT T0 (1 − V/V0)                            Fn = L + T sin α
//! V̇ = (T cos α − D)/m − g sin γ
//! γ̇ = (Fn cos φ − m g cos γ)/(m V)
//! ψ̇ = Fn sin φ / (m V cos γ)
//! α̇ = q − (Fn − m g cos γ cos φ)/(m V)
//! q̇ = q̄ S c Cm / Iyy          φ̇ = p          ṗ = q̄ S b Cl / Ixx
//! ė = V cos γ sin ψ + w_e      ṅ = V cos γ cos ψ + w_n      u̇ = V sin γ + w_u
//! δ̇ = (δ_cmd − δ)/τ            (commands saturated at the physical travel)
//! ```
//! Wind `w` (ENU) moves the aircraft over the ground; a *change* of wind changes the
//! air-relative velocity (the inertial velocity is continuous), see [`apply_gust`].

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// Number of states of the linearised model ([`LinIdx`]).
pub const NX: usize = 11;
/// Number of inputs of the linearised model (throttle, elevator, aileron commands).
pub const NU: usize = 3;

/// Indices of the linearised state vector (deviations from trim).
#[derive(Debug, Clone, Copy)]
pub struct LinIdx;
impl LinIdx {
    /// airspeed deviation, m/s
    pub const V: usize = 0;
    /// flight-path angle deviation, rad
    pub const GAMMA: usize = 1;
    /// angle-of-attack deviation, rad
    pub const ALPHA: usize = 2;
    /// pitch rate, rad/s
    pub const Q: usize = 3;
    /// altitude deviation, m
    pub const H: usize = 4;
    /// bank angle, rad
    pub const PHI: usize = 5;
    /// roll rate, rad/s
    pub const P: usize = 6;
    /// heading deviation, rad
    pub const PSI: usize = 7;
    /// throttle position deviation
    pub const THR: usize = 8;
    /// elevator position deviation, rad
    pub const ELE: usize = 9;
    /// aileron position deviation, rad
    pub const AIL: usize = 10;
}

/// Airframe parameters. [`FixedWingAirframe::mh900`] gives the documented MH900-class values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedWingAirframe {
    /// mass, kg (paper: about 1.2 kg with 250 g payload)
    pub mass_kg: f64,
    /// wing span, m (paper: 0.9 m)
    pub span_m: f64,
    /// wing area, m²
    pub wing_area_m2: f64,
    /// mean aerodynamic chord, m
    pub chord_m: f64,
    /// roll inertia, kg m²
    pub ixx: f64,
    /// pitch inertia, kg m²
    pub iyy: f64,
    /// air density, kg/m³
    pub rho: f64,
    /// gravity, m/s²
    pub g: f64,
    pub cl0: f64,
    pub cl_alpha: f64,
    pub cl_q: f64,
    pub cl_de: f64,
    pub cd0: f64,
    /// induced-drag factor k = 1/(π e AR)
    pub k_induced: f64,
    pub cm0: f64,
    pub cm_alpha: f64,
    pub cm_q: f64,
    pub cm_de: f64,
    pub cl_roll_p: f64,
    pub cl_roll_da: f64,
    /// static thrust at full throttle, N
    pub thrust_static_n: f64,
    /// airspeed at which the propeller thrust vanishes, m/s
    pub thrust_zero_speed_mps: f64,
    /// actuator time constants, s
    pub tau_throttle_s: f64,
    pub tau_elevator_s: f64,
    pub tau_aileron_s: f64,
    /// largest surface deflection, rad (both elevator and aileron)
    pub max_deflection_rad: f64,
    /// stall angle of attack, rad (trim refuses to go beyond it)
    pub alpha_stall_rad: f64,
}

impl FixedWingAirframe {
    /// MH900-class flying wing (our choice; the paper gives mass, span and speeds only).
    ///
    /// S = 0.25 m², c = 0.28 m (aspect ratio 3.24), CLα = 3.5/rad (finite low-aspect-ratio wing),
    /// CD0 = 0.03, k = 1/(π·0.85·3.24) ≈ 0.116, static margin Cmα/CLα = −0.1, reflexed
    /// profile Cm0 = 0.03. At 12 m/s this trims at α ≈ 6.3°, δe ≈ −1.3°, throttle ≈ 0.45,
    /// L/D ≈ 8.5; stall speed ≈ 8.8 m/s at α = 14°; roll time constant ≈ 0.15 s, short period
    /// ≈ 8.5 rad/s. Full throttle gives about 5 % climb gradient margin at 12 m/s.
    pub fn mh900() -> Self {
        Self {
            mass_kg: 1.2,
            span_m: 0.9,
            wing_area_m2: 0.25,
            chord_m: 0.28,
            ixx: 0.045,
            iyy: 0.03,
            rho: 1.225,
            g: 9.81,
            cl0: 0.15,
            cl_alpha: 3.5,
            cl_q: 2.0,
            cl_de: 0.4,
            cd0: 0.03,
            k_induced: 0.1156,
            cm0: 0.03,
            cm_alpha: -0.35,
            cm_q: -2.5,
            cm_de: -0.4,
            cl_roll_p: -0.4,
            cl_roll_da: 0.18,
            thrust_static_n: 6.0,
            thrust_zero_speed_mps: 25.0,
            tau_throttle_s: 0.15,
            tau_elevator_s: 0.05,
            tau_aileron_s: 0.05,
            max_deflection_rad: 25f64.to_radians(),
            alpha_stall_rad: 14f64.to_radians(),
        }
    }

    /// Check that every parameter is finite and the physical ones positive.
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("span_m", self.span_m),
            ("wing_area_m2", self.wing_area_m2),
            ("chord_m", self.chord_m),
            ("ixx", self.ixx),
            ("iyy", self.iyy),
            ("rho", self.rho),
            ("g", self.g),
            ("thrust_static_n", self.thrust_static_n),
            ("thrust_zero_speed_mps", self.thrust_zero_speed_mps),
            ("tau_throttle_s", self.tau_throttle_s),
            ("tau_elevator_s", self.tau_elevator_s),
            ("tau_aileron_s", self.tau_aileron_s),
            ("max_deflection_rad", self.max_deflection_rad),
            ("alpha_stall_rad", self.alpha_stall_rad),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::BadParameter(name));
            }
        }
        let any = [
            self.cl0,
            self.cl_alpha,
            self.cl_q,
            self.cl_de,
            self.cd0,
            self.k_induced,
            self.cm0,
            self.cm_alpha,
            self.cm_q,
            self.cm_de,
            self.cl_roll_p,
            self.cl_roll_da,
        ];
        if any.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::BadParameter("aerodynamic coefficient"));
        }
        Ok(())
    }
}

/// Aircraft state without the actuators: what a navigation system measures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AircraftState {
    /// ENU position, m
    pub east: f64,
    pub north: f64,
    /// altitude AMSL, m
    pub up: f64,
    /// airspeed, m/s
    pub airspeed: f64,
    /// air-relative flight-path angle, rad
    pub gamma: f64,
    /// heading (yaw), rad clockwise from north, in (−π, π]
    pub heading: f64,
    /// angle of attack, rad
    pub alpha: f64,
    /// body pitch rate, rad/s
    pub pitch_rate: f64,
    /// bank (roll) angle, rad
    pub roll: f64,
    /// roll rate, rad/s
    pub roll_rate: f64,
}

impl AircraftState {
    /// Pitch attitude θ ≈ γ + α cos φ (zero sideslip).
    pub fn pitch(&self) -> f64 {
        self.gamma + self.alpha * self.roll.cos()
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.east,
            self.north,
            self.up,
            self.airspeed,
            self.gamma,
            self.heading,
            self.alpha,
            self.pitch_rate,
            self.roll,
            self.roll_rate,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// Actuator positions or commands: throttle in [0, 1], elevator and aileron in rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Actuators {
    pub throttle: f64,
    pub elevator: f64,
    pub aileron: f64,
}

/// Actuator commands (same layout as [`Actuators`]).
pub type Commands = Actuators;

impl Actuators {
    /// As an array `[throttle, elevator, aileron]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.throttle, self.elevator, self.aileron]
    }
    /// From an array `[throttle, elevator, aileron]`.
    pub fn from_array(a: [f64; 3]) -> Self {
        Self {
            throttle: a[0],
            elevator: a[1],
            aileron: a[2],
        }
    }
    /// Saturate at the physical travel of the airframe.
    pub fn saturate(self, af: &FixedWingAirframe) -> Self {
        let d = af.max_deflection_rad;
        Self {
            throttle: finite_or(self.throttle, 0.0).clamp(0.0, 1.0),
            elevator: finite_or(self.elevator, 0.0).clamp(-d, d),
            aileron: finite_or(self.aileron, 0.0).clamp(-d, d),
        }
    }
}

fn finite_or(v: f64, default: f64) -> f64 {
    if v.is_finite() { v } else { default }
}

/// Full plant state: aircraft plus actuator positions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    pub aircraft: AircraftState,
    pub actuators: Actuators,
}

/// A trimmed flight condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trim {
    /// airspeed, m/s
    pub airspeed: f64,
    /// flight-path angle, rad
    pub gamma: f64,
    /// turn rate ψ̇, rad/s
    pub turn_rate: f64,
    pub alpha: f64,
    pub pitch_rate: f64,
    pub roll: f64,
    /// actuator positions (= commands) holding the condition
    pub actuators: Actuators,
}

/// Time derivatives of the full state for the given commands and a constant wind.
pub fn derivatives(af: &FixedWingAirframe, s: &State, cmd: &Commands, wind_enu: [f64; 3]) -> State {
    let a = &s.aircraft;
    let act = &s.actuators;
    let v = a.airspeed.max(1.0);
    let qbar = 0.5 * af.rho * v * v;
    let cl = af.cl0
        + af.cl_alpha * a.alpha
        + af.cl_q * a.pitch_rate * af.chord_m / (2.0 * v)
        + af.cl_de * act.elevator;
    let cd = af.cd0 + af.k_induced * cl * cl;
    let cm = af.cm0
        + af.cm_alpha * a.alpha
        + af.cm_q * a.pitch_rate * af.chord_m / (2.0 * v)
        + af.cm_de * act.elevator;
    let croll = af.cl_roll_p * a.roll_rate * af.span_m / (2.0 * v) + af.cl_roll_da * act.aileron;
    let lift = qbar * af.wing_area_m2 * cl;
    let drag = qbar * af.wing_area_m2 * cd;
    let thrust =
        (act.throttle * af.thrust_static_n * (1.0 - v / af.thrust_zero_speed_mps)).max(0.0);
    let m = af.mass_kg;
    let g = af.g;
    let fn_ = lift + thrust * a.alpha.sin();
    let (sg, cg) = a.gamma.sin_cos();
    let (sp, cp) = a.roll.sin_cos();
    let (sh, ch) = a.heading.sin_cos();
    let cmd = cmd.saturate(af);
    let aircraft = AircraftState {
        east: v * cg * sh + wind_enu[0],
        north: v * cg * ch + wind_enu[1],
        up: v * sg + wind_enu[2],
        airspeed: (thrust * a.alpha.cos() - drag) / m - g * sg,
        gamma: (fn_ * cp - m * g * cg) / (m * v),
        heading: fn_ * sp / (m * v * cg.max(0.1)),
        alpha: a.pitch_rate - (fn_ - m * g * cg * cp) / (m * v),
        pitch_rate: qbar * af.wing_area_m2 * af.chord_m * cm / af.iyy,
        roll: a.roll_rate,
        roll_rate: qbar * af.wing_area_m2 * af.span_m * croll / af.ixx,
    };
    let actuators = Actuators {
        throttle: (cmd.throttle - act.throttle) / af.tau_throttle_s,
        elevator: (cmd.elevator - act.elevator) / af.tau_elevator_s,
        aileron: (cmd.aileron - act.aileron) / af.tau_aileron_s,
    };
    State {
        aircraft,
        actuators,
    }
}

fn to_vec(s: &State) -> [f64; 13] {
    let a = &s.aircraft;
    let u = &s.actuators;
    [
        a.east,
        a.north,
        a.up,
        a.airspeed,
        a.gamma,
        a.heading,
        a.alpha,
        a.pitch_rate,
        a.roll,
        a.roll_rate,
        u.throttle,
        u.elevator,
        u.aileron,
    ]
}

fn from_vec(v: &[f64; 13]) -> State {
    State {
        aircraft: AircraftState {
            east: v[0],
            north: v[1],
            up: v[2],
            airspeed: v[3],
            gamma: v[4],
            heading: v[5],
            alpha: v[6],
            pitch_rate: v[7],
            roll: v[8],
            roll_rate: v[9],
        },
        actuators: Actuators {
            throttle: v[10],
            elevator: v[11],
            aileron: v[12],
        },
    }
}

/// One classical Runge–Kutta step of `dt` seconds with constant commands and wind.
pub fn rk4_step(
    af: &FixedWingAirframe,
    s: &State,
    cmd: &Commands,
    wind_enu: [f64; 3],
    dt: f64,
) -> State {
    let x0 = to_vec(s);
    let f = |x: &[f64; 13]| to_vec(&derivatives(af, &from_vec(x), cmd, wind_enu));
    let add = |x: &[f64; 13], k: &[f64; 13], h: f64| {
        let mut r = [0.0; 13];
        for i in 0..13 {
            r[i] = x[i] + h * k[i];
        }
        r
    };
    let k1 = f(&x0);
    let k2 = f(&add(&x0, &k1, dt / 2.0));
    let k3 = f(&add(&x0, &k2, dt / 2.0));
    let k4 = f(&add(&x0, &k3, dt));
    let mut x = [0.0; 13];
    for i in 0..13 {
        x[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    let mut out = from_vec(&x);
    out.aircraft.heading = wrap_pi(out.aircraft.heading);
    out
}

/// Apply a change of wind `dw` (ENU, m/s) to the air-relative velocity: the inertial velocity is
/// continuous, so the air-relative velocity vector changes by −dw. The body attitude does not
/// jump: the angle of attack takes the change of the velocity direction in the body's
/// symmetry plane, Δα = −(Δγ cos φ + Δψ cos γ sin φ); the sideslip part is assumed to
/// weathercock away at once (coordinated-flight model).
pub fn apply_gust(s: &mut State, dw: [f64; 3]) {
    let a = &mut s.aircraft;
    let (sg, cg) = a.gamma.sin_cos();
    let (sh, ch) = a.heading.sin_cos();
    let va = [
        a.airspeed * cg * sh - dw[0],
        a.airspeed * cg * ch - dw[1],
        a.airspeed * sg - dw[2],
    ];
    let horiz = (va[0] * va[0] + va[1] * va[1]).sqrt();
    let speed = (horiz * horiz + va[2] * va[2]).sqrt();
    if !(speed.is_finite() && speed > 1.0) {
        return;
    }
    let gamma = va[2].atan2(horiz);
    let heading = va[0].atan2(va[1]);
    let dgamma = gamma - a.gamma;
    let dheading = wrap_pi(heading - a.heading);
    a.alpha -= dgamma * a.roll.cos() + dheading * a.gamma.cos() * a.roll.sin();
    a.airspeed = speed;
    a.gamma = gamma;
    a.heading = heading;
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r <= -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

/// Straight and level trim at `airspeed` (m/s).
pub fn trim(af: &FixedWingAirframe, airspeed: f64) -> Result<Trim, ModelError> {
    trim_general(af, airspeed, 0.0, 0.0)
}

/// The trim's inputs in range: airspeed above 1 m/s, |γ| under 0.5 rad, |ψ̇| under 2 rad/s.
fn check_trim_inputs(airspeed: f64, gamma: f64, turn_rate: f64) -> Result<(), ModelError> {
    if !(airspeed.is_finite() && airspeed > 1.0) {
        return Err(ModelError::BadInput(
            "airspeed must be finite and above 1 m/s",
        ));
    }
    if !(gamma.is_finite() && gamma.abs() < 0.5) {
        return Err(ModelError::BadInput(
            "flight-path angle must be finite and under 0.5 rad",
        ));
    }
    if !(turn_rate.is_finite() && turn_rate.abs() < 2.0) {
        return Err(ModelError::BadInput(
            "turn rate must be finite and under 2 rad/s",
        ));
    }
    Ok(())
}

/// The trim conditions' residual at `u` = (α, q, φ, δe, δT): the rates of airspeed, γ, α and
/// q, and the heading rate's distance from `turn_rate`.
fn trim_residual(
    af: &FixedWingAirframe,
    airspeed: f64,
    gamma: f64,
    turn_rate: f64,
    u: &[f64; 5],
) -> [f64; 5] {
    let s = State {
        aircraft: AircraftState {
            airspeed,
            gamma,
            alpha: u[0],
            pitch_rate: u[1],
            roll: u[2],
            ..Default::default()
        },
        actuators: Actuators {
            throttle: u[4],
            elevator: u[3],
            aileron: 0.0,
        },
    };
    let d = derivatives(af, &s, &s.actuators, [0.0; 3]);
    let a = d.aircraft;
    [
        a.airspeed,
        a.gamma,
        a.heading - turn_rate,
        a.alpha,
        a.pitch_rate,
    ]
}

/// Newton's method on `residual` from `u` with a central finite-difference Jacobian, each
/// step clamped to ±0.2: the root, or `None` when 50 iterations do not bring the residual
/// under 1e-10 (or it is not finite, or the Jacobian is singular).
fn newton_root(residual: impl Fn(&[f64; 5]) -> [f64; 5], mut u: [f64; 5]) -> Option<[f64; 5]> {
    for _ in 0..50 {
        let r = residual(&u);
        let norm: f64 = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !norm.is_finite() {
            return None;
        }
        if norm < 1e-10 {
            return Some(u);
        }
        let mut jac = DMatrix::<f64>::zeros(5, 5);
        for j in 0..5 {
            let h = 1e-7 * (1.0 + u[j].abs());
            let mut up = u;
            up[j] += h;
            let mut um = u;
            um[j] -= h;
            let rp = residual(&up);
            let rm = residual(&um);
            for i in 0..5 {
                jac[(i, j)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let rhs = DVector::from_iterator(5, r.iter().map(|v| -v));
        let step = jac.lu().solve(&rhs)?;
        for j in 0..5 {
            u[j] += step[j].clamp(-0.2, 0.2);
        }
    }
    None
}

/// The trim found is flyable: α within stall, throttle in [0, 1], elevator within its travel.
fn check_trim_solution(
    af: &FixedWingAirframe,
    airspeed: f64,
    u: &[f64; 5],
) -> Result<(), ModelError> {
    if u[0].abs() > af.alpha_stall_rad {
        return Err(ModelError::TrimFailed {
            airspeed,
            reason: "angle of attack beyond stall",
        });
    }
    if !(0.0..=1.0).contains(&u[4]) {
        return Err(ModelError::TrimFailed {
            airspeed,
            reason: "throttle outside [0, 1]",
        });
    }
    if u[3].abs() > af.max_deflection_rad {
        return Err(ModelError::TrimFailed {
            airspeed,
            reason: "elevator beyond its travel",
        });
    }
    Ok(())
}

/// Trim for a steady climbing turn: airspeed (m/s), flight-path angle γ (rad), turn rate ψ̇
/// (rad/s). Newton's method on (α, q, φ, δe, δT) with a finite-difference Jacobian.
pub fn trim_general(
    af: &FixedWingAirframe,
    airspeed: f64,
    gamma: f64,
    turn_rate: f64,
) -> Result<Trim, ModelError> {
    af.validate()?;
    check_trim_inputs(airspeed, gamma, turn_rate)?;
    let u0 = [0.1, 0.0, (airspeed * turn_rate / af.g).atan(), 0.0, 0.5];
    let Some(u) = newton_root(|u| trim_residual(af, airspeed, gamma, turn_rate, u), u0) else {
        return Err(ModelError::TrimFailed {
            airspeed,
            reason: "Newton iteration did not converge",
        });
    };
    check_trim_solution(af, airspeed, &u)?;
    Ok(Trim {
        airspeed,
        gamma,
        turn_rate,
        alpha: u[0],
        pitch_rate: u[1],
        roll: u[2],
        actuators: Actuators {
            throttle: u[4],
            elevator: u[3],
            aileron: 0.0,
        },
    })
}

impl Trim {
    /// The full state of this trim at the given position and heading.
    pub fn state_at(&self, east: f64, north: f64, up: f64, heading: f64) -> State {
        State {
            aircraft: AircraftState {
                east,
                north,
                up,
                airspeed: self.airspeed,
                gamma: self.gamma,
                heading: wrap_pi(heading),
                alpha: self.alpha,
                pitch_rate: self.pitch_rate,
                roll: self.roll,
                roll_rate: 0.0,
            },
            actuators: self.actuators,
        }
    }
}

/// Linearised model about a trim: continuous (`a_c`, `b_c`) and discretised with a zero-order
/// hold at `dt_s` (`a`, `b`). State order [`LinIdx`], inputs the three commands.
#[derive(Debug, Clone, PartialEq)]
pub struct TrimLinearModel {
    pub trim: Trim,
    pub dt_s: f64,
    pub a_c: DMatrix<f64>,
    pub b_c: DMatrix<f64>,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
}

/// The linear state (deviations from `trim`, heading and altitude relative to the given
/// references) of a full plant state.
pub fn linear_state(s: &State, trim: &Trim, heading_ref: f64, altitude_ref: f64) -> [f64; NX] {
    let a = &s.aircraft;
    let u = &s.actuators;
    [
        a.airspeed - trim.airspeed,
        a.gamma - trim.gamma,
        a.alpha - trim.alpha,
        a.pitch_rate - trim.pitch_rate,
        a.up - altitude_ref,
        a.roll - trim.roll,
        a.roll_rate,
        wrap_pi(a.heading - heading_ref),
        u.throttle - trim.actuators.throttle,
        u.elevator - trim.actuators.elevator,
        u.aileron - trim.actuators.aileron,
    ]
}

fn lin_to_state(x: &[f64; NX], trim: &Trim) -> State {
    State {
        aircraft: AircraftState {
            east: 0.0,
            north: 0.0,
            up: x[LinIdx::H],
            airspeed: trim.airspeed + x[LinIdx::V],
            gamma: trim.gamma + x[LinIdx::GAMMA],
            heading: x[LinIdx::PSI],
            alpha: trim.alpha + x[LinIdx::ALPHA],
            pitch_rate: trim.pitch_rate + x[LinIdx::Q],
            roll: trim.roll + x[LinIdx::PHI],
            roll_rate: x[LinIdx::P],
        },
        actuators: Actuators {
            throttle: trim.actuators.throttle + x[LinIdx::THR],
            elevator: trim.actuators.elevator + x[LinIdx::ELE],
            aileron: trim.actuators.aileron + x[LinIdx::AIL],
        },
    }
}

fn lin_derivative(af: &FixedWingAirframe, trim: &Trim, x: &[f64; NX], u: &[f64; NU]) -> [f64; NX] {
    let s = lin_to_state(x, trim);
    let cmd = Actuators {
        throttle: trim.actuators.throttle + u[0],
        elevator: trim.actuators.elevator + u[1],
        aileron: trim.actuators.aileron + u[2],
    };
    let d = derivatives(af, &s, &cmd, [0.0; 3]);
    let a = d.aircraft;
    let t = d.actuators;
    [
        a.airspeed,
        a.gamma,
        a.alpha,
        a.pitch_rate,
        a.up,
        a.roll,
        a.roll_rate,
        a.heading,
        t.throttle,
        t.elevator,
        t.aileron,
    ]
}

/// Linearise about `trim` by central finite differences and discretise at `dt_s` with a
/// zero-order hold (matrix exponential of the augmented matrix).
pub fn linearise(
    af: &FixedWingAirframe,
    trim: &Trim,
    dt_s: f64,
) -> Result<TrimLinearModel, ModelError> {
    af.validate()?;
    if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 1.0) {
        return Err(ModelError::BadInput("control step must be in (0, 1] s"));
    }
    let mut a_c = DMatrix::<f64>::zeros(NX, NX);
    let mut b_c = DMatrix::<f64>::zeros(NX, NU);
    let x0 = [0.0; NX];
    let u0 = [0.0; NU];
    for j in 0..NX {
        let h = 1e-6;
        let mut xp = x0;
        xp[j] += h;
        let mut xm = x0;
        xm[j] -= h;
        let fp = lin_derivative(af, trim, &xp, &u0);
        let fm = lin_derivative(af, trim, &xm, &u0);
        for i in 0..NX {
            a_c[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    for j in 0..NU {
        let h = 1e-6;
        let mut up = u0;
        up[j] += h;
        let mut um = u0;
        um[j] -= h;
        let fp = lin_derivative(af, trim, &x0, &up);
        let fm = lin_derivative(af, trim, &x0, &um);
        for i in 0..NX {
            b_c[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    // finite-difference noise (~1e-10) would hide the exact decoupling of the longitudinal and
    // lateral motions about level trim; clear it so the MPC matrices keep their sparsity
    for v in a_c.iter_mut().chain(b_c.iter_mut()) {
        if v.abs() < 1e-7 {
            *v = 0.0;
        }
    }
    if a_c.iter().chain(b_c.iter()).any(|v| !v.is_finite()) {
        return Err(ModelError::BadInput(
            "linearisation produced non-finite entries",
        ));
    }
    let mut m = DMatrix::<f64>::zeros(NX + NU, NX + NU);
    m.view_mut((0, 0), (NX, NX)).copy_from(&(&a_c * dt_s));
    m.view_mut((0, NX), (NX, NU)).copy_from(&(&b_c * dt_s));
    let e = m.exp();
    let a = e.view((0, 0), (NX, NX)).into_owned();
    let b = e.view((0, NX), (NX, NU)).into_owned();
    Ok(TrimLinearModel {
        trim: *trim,
        dt_s,
        a_c,
        b_c,
        a,
        b,
    })
}

#[cfg(test)]
mod tests;
