//! Waypoint guidance of the paper's eqs. 1–7 (Capello et al. 2013 with the terrain-following
//! ramp of Mammarella et al. 2019).
//!
//! Phases (paper Fig. 7a):
//! 1. **Approach**: fly towards the waypoint WP_i (reference heading = bearing to it) until the
//!    aircraft enters the circle of radius `R_acc` around it (point A).
//! 2. **Turn** around WP_i towards WP_{i+1}: the reference heading moves towards the heading of
//!    the segment WP_i → WP_{i+1} at the turn-rate limit ψ̇_max = g tan φ_max / V (the "velocity
//!    profile compliant with the turn rate constraint"), and the phase ends when the aircraft's
//!    heading is within 5° of the segment heading (point B).
//! 3. **Straight** flight B → C: the reference heading is the segment heading, corrected (to the
//!    bearing from the aircraft to WP_{i+1}) only while the cross-track error ε_r (eqs. 1–2)
//!    exceeds its bound ε_max (eqs. 3–5). Near the end of the leg (closer than the approach
//!    distance to WP_{i+1}) the guidance is again in the approach phase for WP_{i+1}.
//!
//! Altitude: h_ref = (H_{i+1} − H_i)/‖WP_{i+1} − WP_i‖ · d(t) + H_i with d(t) the horizontal
//! distance of the aircraft from WP_i (eqs. 6–7), measured along the leg (the projection on
//! it: the same on the line, and off it the reference does not run ahead by the offset),
//! clamped to the leg length.
//!
//! Our readings where the paper is not explicit (all configurable):
//! - eq. 1 divides by N_{i+1} − N_i (m of eq. 2 is infinite on east–west legs); we use the
//!   equivalent point-to-line distance |(p − a) × (b − a)| / |b − a|, equal to eq. 1 whenever m
//!   is finite ([`cross_track_error`], tested against the literal formula);
//! - eq. 3 is dimensionless (the distance from the point P_ref of eqs. 4–5 to WP_{i+1} as a
//!   fraction of the leg length) while ε_r is in metres: the bound used is
//!   `max(cte_floor_m, ε_max · cte_scale_m)`, i.e. a tolerance of `cte_scale_m` at the start of
//!   a leg shrinking towards `cte_floor_m` at its end;
//! - R_acc at an inner waypoint is the tangent-arc distance R tan(Δψ/2) for the heading change
//!   Δψ there, R the planned turn radius ([`GuidanceConfig::survey_turn_radius_m`], the bank
//!   limit's V²/(g tan φ_max) with a margin), clamped to [`acceptance_min_m`,
//!   `acceptance_max_m`]; the last waypoint uses `acceptance_min_m`. A waypoint is also reached
//!   when the aircraft passes the perpendicular through it at the end of the leg it flies
//!   (an overshoot), so that a waypoint left inside the turning circle is not circled;
//! - an inner waypoint on a straight line (heading change under 2°: a transect's entry and
//!   exit, densified points) is flown through without approach or turn, and in straight flight
//!   the cross-track error, its bound and the correction refer to the whole line, so that
//!   short legs near a line's end do not make the correction swing;
//! - the reference heading always moves at most at ψ̇_max (also for the straight-flight
//!   corrections), with its rate ramped at the roll-rate limit, so that it is flyable;
//! - the paper's headings are air-relative, so a crosswind makes the ground track drift (with
//!   5 m/s across the legs we measured a mean cross-track error of about 50 m). With
//!   `wind_correction` (default on) the desired *course* of each phase is turned into the
//!   heading that holds it in the estimated wind, ψ = χ − asin(w_cross / V), the wind being
//!   estimated from the position change over `wind_baseline_s` minus the air velocity. Off,
//!   the guidance is the paper's literal one.

use serde::{Deserialize, Serialize};

use crate::GuidanceError;
use crate::model::{AircraftState, wrap_pi};

/// A 3-D waypoint in local ENU metres; `up` is the altitude AMSL to hold there. The survey
/// task's own type ([`vigna_domain::task::Waypoint`]), so a task's waypoints are flown as given.
pub use vigna_domain::task::Waypoint;

/// Margin on the bank-limit turn radius for planned survey turns.
const SURVEY_TURN_MARGIN: f64 = 1.25;
/// Heading change between the waypoints of a planned survey turn, degrees.
const SURVEY_TURN_STEP_DEG: f64 = 30.0;

/// Heading change below which an inner waypoint is on a straight line (densified transect
/// points, a transect's entry and exit): the guidance flies through it.
const THROUGH_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// Guidance parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceConfig {
    /// reference airspeed V_ref, m/s (paper: 12 m/s)
    pub airspeed_mps: f64,
    /// bank-angle limit used for the turn-rate constraint, rad
    pub max_bank_rad: f64,
    /// heading error ending the turn phase, rad (paper: 5°)
    pub heading_tolerance_rad: f64,
    /// smallest and largest waypoint acceptance radius, m
    pub acceptance_min_m: f64,
    pub acceptance_max_m: f64,
    /// scale (m) that turns the dimensionless ε_max of eq. 3 into a cross-track bound
    pub cte_scale_m: f64,
    /// smallest cross-track bound, m
    pub cte_floor_m: f64,
    /// distance to the next waypoint below which the approach phase starts, as a multiple of its
    /// acceptance radius
    pub approach_factor: f64,
    /// time constant of the filter on the altitude-reference rate, s
    pub altitude_rate_filter_s: f64,
    /// roll rate assumed for entering and leaving a turn, rad/s: the reference turn rate
    /// changes at most by (g/V)·this per second
    pub roll_rate_rad_s: f64,
    /// correct the reference heading for the wind (crab angle) so that the *ground track*
    /// follows the desired course; false is the paper's literal heading guidance
    pub wind_correction: bool,
    /// baseline of the wind estimate (ground velocity from positions this far apart), s
    pub wind_baseline_s: f64,
    /// time constant of the filter on the wind estimate, s
    pub wind_filter_s: f64,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        Self {
            airspeed_mps: 12.0,
            max_bank_rad: 20f64.to_radians(),
            heading_tolerance_rad: 5f64.to_radians(),
            acceptance_min_m: 10.0,
            acceptance_max_m: 80.0,
            cte_scale_m: 10.0,
            cte_floor_m: 1.0,
            approach_factor: 2.0,
            altitude_rate_filter_s: 1.0,
            roll_rate_rad_s: 30f64.to_radians(),
            wind_correction: true,
            wind_baseline_s: 1.0,
            wind_filter_s: 2.0,
        }
    }
}

impl GuidanceConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<(), GuidanceError> {
        let pos = [
            ("airspeed_mps", self.airspeed_mps),
            ("max_bank_rad", self.max_bank_rad),
            ("heading_tolerance_rad", self.heading_tolerance_rad),
            ("acceptance_min_m", self.acceptance_min_m),
            ("acceptance_max_m", self.acceptance_max_m),
            ("cte_scale_m", self.cte_scale_m),
            ("cte_floor_m", self.cte_floor_m),
            ("approach_factor", self.approach_factor),
            ("altitude_rate_filter_s", self.altitude_rate_filter_s),
            ("roll_rate_rad_s", self.roll_rate_rad_s),
            ("wind_baseline_s", self.wind_baseline_s),
            ("wind_filter_s", self.wind_filter_s),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(GuidanceError::BadConfig(name));
            }
        }
        if self.max_bank_rad >= 1.2 {
            return Err(GuidanceError::BadConfig("max_bank_rad"));
        }
        if self.acceptance_max_m < self.acceptance_min_m {
            return Err(GuidanceError::BadConfig("acceptance_max_m"));
        }
        Ok(())
    }

    /// Largest reference turn rate ψ̇_max = g tan φ_max / V, rad/s.
    pub fn max_turn_rate(&self) -> f64 {
        9.81 * self.max_bank_rad.tan() / self.airspeed_mps
    }

    /// Largest change of the reference turn rate, rad/s².
    pub fn max_turn_accel(&self) -> f64 {
        9.81 / self.airspeed_mps * self.roll_rate_rad_s
    }

    /// Turn radius at the bank limit, m.
    pub fn turn_radius_m(&self) -> f64 {
        self.airspeed_mps * self.airspeed_mps / (9.81 * self.max_bank_rad.tan())
    }

    /// Radius of the turns a planner should draw between survey transects, m: the bank-limit
    /// radius with a margin for entering and leaving the turn at the roll-rate limit and for
    /// gusts (a tailwind widens the turn over the ground).
    pub fn survey_turn_radius_m(&self) -> f64 {
        SURVEY_TURN_MARGIN * self.turn_radius_m()
    }

    /// Heading change between consecutive turn waypoints of a planned survey turn, rad.
    pub fn survey_turn_step_rad(&self) -> f64 {
        SURVEY_TURN_STEP_DEG.to_radians()
    }
}

/// Guidance phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GuidancePhase {
    Approach,
    Turn,
    Straight,
    Done,
}

/// The guidance output: the references the controller tracks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuidanceReference {
    /// V_ref, m/s
    pub airspeed: f64,
    /// ψ_ref (rate limited), rad clockwise from north
    pub heading: f64,
    /// the rate at which ψ_ref is moving, rad/s
    pub heading_rate: f64,
    /// where ψ_ref is heading to (the unlimited reference heading), rad
    pub heading_target: f64,
    /// h_ref (eq. 6), m AMSL
    pub altitude: f64,
    /// filtered rate of h_ref, m/s
    pub altitude_rate: f64,
    pub phase: GuidancePhase,
    /// active leg: from waypoint `leg` to `leg + 1` (None before the first waypoint)
    pub leg: Option<usize>,
    /// waypoint being approached
    pub target: usize,
    /// cross-track error ε_r, m (eq. 1; 0 outside straight flight)
    pub cte_m: f64,
    /// cross-track bound in use, m (eq. 3 scaled)
    pub cte_bound_m: f64,
    /// true once the last waypoint has been reached
    pub done: bool,
}

/// Cross-track error of point `p` from the line through `a` and `b` (eq. 1 in a form that is
/// finite for every leg direction).
pub fn cross_track_error(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    // (east, north) pairs
    let (de, dn) = (b.0 - a.0, b.1 - a.1);
    let len = (de * de + dn * dn).sqrt();
    if len < 1e-9 {
        return ((p.0 - a.0).powi(2) + (p.1 - a.1).powi(2)).sqrt();
    }
    ((p.0 - a.0) * dn - (p.1 - a.1) * de).abs() / len
}

/// The bound ε_max of eqs. 3–5 (dimensionless, as printed in the paper).
pub fn cte_bound_eq3(
    p: (f64, f64),
    a: (f64, f64),
    b: (f64, f64),
    cte: f64,
    heading_ref: f64,
) -> f64 {
    let e_ref = p.0 + cte * heading_ref; // eq. 4
    let n_ref = p.1 - cte * heading_ref; // eq. 5
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt().max(1e-9);
    ((b.0 - e_ref).powi(2) + (b.1 - n_ref).powi(2)).sqrt() / len
}

/// Bearing from `a` to `b`, rad clockwise from north.
pub fn bearing(a: (f64, f64), b: (f64, f64)) -> f64 {
    (b.0 - a.0).atan2(b.1 - a.1)
}

/// Distance between `(east, north)` pairs as √(Δe² + Δn²). Not
/// [`vigna_domain::geometry::dist`] (`hypot`): on legs that are not along an axis the two differ
/// in the last bit, and the survey flights (the demo's survey figures) are kept bit-identical.
fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt()
}

/// The guidance state machine.
#[derive(Debug, Clone)]
pub struct Guidance {
    cfg: GuidanceConfig,
    wps: Vec<Waypoint>,
    acceptance: Vec<f64>,
    // inner waypoints on a straight line (heading change under THROUGH_RAD): flown through
    // without an approach or a turn
    through: Vec<bool>,
    // for each leg, the waypoint that ends its straight line
    line_end: Vec<usize>,
    phase: GuidancePhase,
    leg: Option<usize>,
    target: usize,
    heading_ref: Option<f64>,
    heading_rate: f64,
    last_time: Option<f64>,
    last_alt: Option<f64>,
    alt_rate: f64,
    // (time, east, north, air-velocity east, air-velocity north) over the wind baseline
    history: std::collections::VecDeque<(f64, f64, f64, f64, f64)>,
    wind: Option<(f64, f64)>,
}

impl Guidance {
    /// Guidance over `waypoints` (at least two, finite, consecutive ones distinct).
    pub fn new(waypoints: &[Waypoint], cfg: &GuidanceConfig) -> Result<Self, GuidanceError> {
        cfg.validate()?;
        if waypoints.len() < 2 {
            return Err(GuidanceError::TooFewWaypoints(waypoints.len()));
        }
        for (i, w) in waypoints.iter().enumerate() {
            if !(w.east.is_finite() && w.north.is_finite() && w.up.is_finite()) {
                return Err(GuidanceError::NonFiniteWaypoint(i));
            }
            if i > 0 {
                let p = &waypoints[i - 1];
                if dist((p.east, p.north), (w.east, w.north)) < 1.0 {
                    return Err(GuidanceError::DuplicateWaypoint(i));
                }
            }
        }
        let r_turn = cfg.survey_turn_radius_m();
        let n = waypoints.len();
        let mut acceptance = vec![cfg.acceptance_min_m; n];
        let mut through = vec![false; n];
        for i in 1..n - 1 {
            let a = &waypoints[i - 1];
            let b = &waypoints[i];
            let c = &waypoints[i + 1];
            let h_in = bearing((a.east, a.north), (b.east, b.north));
            let h_out = bearing((b.east, b.north), (c.east, c.north));
            let dpsi = wrap_pi(h_out - h_in).abs();
            let r = r_turn * (dpsi / 2.0).min(1.4).tan();
            acceptance[i] = r.clamp(cfg.acceptance_min_m, cfg.acceptance_max_m);
            through[i] = dpsi < THROUGH_RAD;
        }
        // the end of the straight line each leg is part of: the waypoint after the run of
        // pass-through waypoints that follows it
        let mut line_end = vec![0; n];
        for i in (0..n - 1).rev() {
            line_end[i] = if through[i + 1] && i + 2 < n {
                line_end[i + 1]
            } else {
                i + 1
            };
        }
        Ok(Self {
            cfg: cfg.clone(),
            wps: waypoints.to_vec(),
            acceptance,
            through,
            line_end,
            phase: GuidancePhase::Approach,
            leg: None,
            target: 0,
            heading_ref: None,
            heading_rate: 0.0,
            last_time: None,
            last_alt: None,
            alt_rate: 0.0,
            history: std::collections::VecDeque::new(),
            wind: None,
        })
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.wps
    }

    /// Acceptance radius of each waypoint, m.
    pub fn acceptance_radii(&self) -> &[f64] {
        &self.acceptance
    }

    /// The configuration.
    pub fn config(&self) -> &GuidanceConfig {
        &self.cfg
    }

    /// Current horizontal wind estimate (east, north), m/s, once the baseline is filled.
    pub fn wind_estimate(&self) -> Option<(f64, f64)> {
        self.wind
    }

    /// Wind estimate: ground velocity over the baseline (position difference) minus the mean
    /// air velocity over it, low-pass filtered.
    fn update_wind(&mut self, now_s: f64, ac: &AircraftState, dt: f64) {
        let (sh, ch) = ac.heading.sin_cos();
        let va = ac.airspeed * ac.gamma.cos();
        self.history
            .push_back((now_s, ac.east, ac.north, va * sh, va * ch));
        while let Some(front) = self.history.front() {
            if now_s - front.0 > self.cfg.wind_baseline_s + 1e-9 {
                self.history.pop_front();
            } else {
                break;
            }
        }
        let (Some(first), Some(last)) = (self.history.front(), self.history.back()) else {
            return;
        };
        let span = last.0 - first.0;
        if span < 0.5 * self.cfg.wind_baseline_s || dt <= 0.0 {
            return;
        }
        let n = self.history.len() as f64;
        // trapezoid-free mean of the air velocity over the window (the positions integrate it)
        let (mut ae, mut an) = (0.0, 0.0);
        for h in self.history.iter().take(self.history.len() - 1) {
            ae += h.3;
            an += h.4;
        }
        let m = (n - 1.0).max(1.0);
        let we = (last.1 - first.1) / span - ae / m;
        let wn = (last.2 - first.2) / span - an / m;
        if !(we.is_finite() && wn.is_finite()) {
            return;
        }
        let k = dt / (self.cfg.wind_filter_s + dt);
        self.wind = Some(match self.wind {
            None => (we, wn),
            Some((e, n)) => (e + k * (we - e), n + k * (wn - n)),
        });
    }

    /// Heading that makes the ground track follow `course` in the estimated wind.
    fn crab(&self, course: f64, airspeed: f64) -> f64 {
        match (self.cfg.wind_correction, self.wind) {
            (true, Some((we, wn))) => {
                // wind component to the right of the course
                let cross = we * course.cos() - wn * course.sin();
                let s = (cross / airspeed.max(1.0)).clamp(-0.7, 0.7);
                wrap_pi(course - s.asin())
            }
            _ => course,
        }
    }

    fn wp(&self, i: usize) -> (f64, f64) {
        (self.wps[i].east, self.wps[i].north)
    }

    /// Distance flown along leg `i` (the projection of `p` on it), m.
    fn along_leg(&self, i: usize, p: (f64, f64)) -> f64 {
        let (a, b) = (self.wp(i), self.wp(i + 1));
        let len = dist(a, b);
        if len > 0.0 {
            ((p.0 - a.0) * (b.0 - a.0) + (p.1 - a.1) * (b.1 - a.1)) / len
        } else {
            0.0
        }
    }

    /// True once `p` is past the perpendicular through the end of leg `i`.
    fn past_leg_end(&self, i: usize, p: (f64, f64)) -> bool {
        self.along_leg(i, p) > dist(self.wp(i), self.wp(i + 1))
    }

    /// Update with the current time and aircraft state and return the reference.
    pub fn update(&mut self, now_s: f64, ac: &AircraftState) -> GuidanceReference {
        let p = (ac.east, ac.north);
        let last = self.wps.len() - 1;
        let dt = match self.last_time {
            Some(t) if now_s > t => now_s - t,
            _ => 0.0,
        };
        self.last_time = Some(now_s);
        self.update_wind(now_s, ac, dt);
        self.advance_phase(p, ac, last);
        let (course, cte, bound) = self.course(p, last);
        let desired = self.crab(course, ac.airspeed);
        let (heading, heading_rate) = self.limit_heading(desired, ac, dt);
        let altitude = self.altitude_ramp(p, last);
        if let Some(prev_alt) = self.last_alt
            && dt > 0.0
        {
            let raw = (altitude - prev_alt) / dt;
            let k = dt / (self.cfg.altitude_rate_filter_s + dt);
            self.alt_rate += k * (raw - self.alt_rate);
        }
        self.last_alt = Some(altitude);
        GuidanceReference {
            airspeed: self.cfg.airspeed_mps,
            heading,
            heading_rate,
            heading_target: wrap_pi(desired),
            altitude,
            altitude_rate: self.alt_rate,
            phase: self.phase,
            leg: self.leg,
            target: self.target,
            cte_m: cte,
            cte_bound_m: bound,
            done: self.phase == GuidancePhase::Done,
        }
    }

    /// The phase transitions at position `p` (at most a few per call): approach → turn at a
    /// waypoint, turn → straight on the leg's heading, on to the next leg or the next approach.
    fn advance_phase(&mut self, p: (f64, f64), ac: &AircraftState, last: usize) {
        for _ in 0..4 {
            match self.phase {
                GuidancePhase::Approach => {
                    let i = self.target;
                    // inside the acceptance circle, or past the perpendicular through the
                    // waypoint at the end of the leg flown (an overshoot: a waypoint left
                    // behind inside the turning circle would otherwise be circled for ever)
                    let passed = self
                        .leg
                        .is_some_and(|l| l + 1 == i && self.past_leg_end(l, p));
                    if passed || dist(p, self.wp(i)) < self.acceptance[i] {
                        if i == last {
                            self.phase = GuidancePhase::Done;
                        } else {
                            self.phase = GuidancePhase::Turn;
                            self.leg = Some(i);
                            self.target = i + 1;
                        }
                    } else {
                        break;
                    }
                }
                GuidancePhase::Turn | GuidancePhase::Straight => {
                    let Some(i) = self.leg else { break };
                    let seg = self.crab(bearing(self.wp(i), self.wp(i + 1)), ac.airspeed);
                    if self.phase == GuidancePhase::Turn
                        && wrap_pi(ac.heading - seg).abs() < self.cfg.heading_tolerance_rad
                    {
                        self.phase = GuidancePhase::Straight;
                        continue;
                    }
                    let dn = dist(p, self.wp(i + 1));
                    if self.phase == GuidancePhase::Straight && self.through[i + 1] {
                        // on a straight line: the next leg begins where this one ends
                        if self.past_leg_end(i, p) {
                            self.leg = Some(i + 1);
                            self.target = i + 2;
                            continue;
                        }
                        break;
                    }
                    if dn < self.acceptance[i + 1] {
                        // reached the end of the leg (also from a turn on a short leg)
                        self.phase = GuidancePhase::Approach;
                        continue;
                    }
                    // flown past the end of the leg (its perpendicular through the next
                    // waypoint) without coming within the acceptance radius, as after a wide
                    // turn onto a short leg: take the next leg rather than fly on for ever
                    if self.phase == GuidancePhase::Straight && self.past_leg_end(i, p) {
                        if i + 1 == last {
                            self.phase = GuidancePhase::Done;
                        } else {
                            self.phase = GuidancePhase::Turn;
                            self.leg = Some(i + 1);
                            self.target = i + 2;
                        }
                        continue;
                    }
                    if self.phase == GuidancePhase::Straight
                        && dn < self.cfg.approach_factor * self.acceptance[i + 1]
                    {
                        self.phase = GuidancePhase::Approach;
                    }
                    break;
                }
                GuidancePhase::Done => break,
            }
        }
    }

    /// The course to fly in the current phase, with the cross-track error and its bound on a
    /// straight leg (eqs. 1–5; zero elsewhere).
    fn course(&self, p: (f64, f64), last: usize) -> (f64, f64, f64) {
        let mut cte = 0.0;
        let mut bound = 0.0;
        let course = match self.phase {
            GuidancePhase::Approach => bearing(p, self.wp(self.target)),
            GuidancePhase::Turn => {
                let i = self.leg.unwrap_or(0);
                bearing(self.wp(i), self.wp(i + 1))
            }
            GuidancePhase::Straight => {
                // the straight line this leg is part of, from the leg's start to the line's
                // end: the cross-track error, its bound and the correction refer to it
                let i = self.leg.unwrap_or(0);
                let (a, b) = (self.wp(i), self.wp(self.line_end[i]));
                let seg = bearing(a, b);
                cte = cross_track_error(p, a, b);
                let psi_ref = self.heading_ref.unwrap_or(seg);
                let eps_max = cte_bound_eq3(p, a, b, cte, psi_ref);
                bound = (eps_max * self.cfg.cte_scale_m).max(self.cfg.cte_floor_m);
                if cte > bound { bearing(p, b) } else { seg }
            }
            GuidancePhase::Done => {
                let i = last - 1;
                bearing(self.wp(i), self.wp(last))
            }
        };
        (course, cte, bound)
    }

    /// The reference heading towards `desired`, limited in rate (bank limit) and in rate change
    /// (roll rate): the turn rate ramps up, holds ψ̇_max and ramps down to stop on the target
    /// heading. Returns the heading and its rate.
    fn limit_heading(&mut self, desired: f64, ac: &AircraftState, dt: f64) -> (f64, f64) {
        let prev = self.heading_ref.unwrap_or(ac.heading);
        let err = wrap_pi(desired - prev);
        let rmax = self.cfg.max_turn_rate();
        let amax = self.cfg.max_turn_accel();
        let rate_des = err.signum() * rmax.min((2.0 * amax * err.abs()).sqrt());
        let mut rate =
            self.heading_rate + (rate_des - self.heading_rate).clamp(-amax * dt, amax * dt);
        let mut step = rate * dt;
        if (err >= 0.0 && step > err) || (err <= 0.0 && step < err) || err.abs() < 1e-6 {
            step = err;
            rate = 0.0;
        }
        let heading = wrap_pi(prev + step);
        self.heading_ref = Some(heading);
        self.heading_rate = rate;
        (heading, rate)
    }

    /// The altitude ramp along the leg (eqs. 6–7).
    fn altitude_ramp(&self, p: (f64, f64), last: usize) -> f64 {
        match (self.phase, self.leg) {
            (GuidancePhase::Done, _) => self.wps[last].up,
            (_, None) => self.wps[0].up,
            (_, Some(i)) => {
                let (a, b) = (self.wp(i), self.wp(i + 1));
                let len = dist(a, b);
                // d(t) of eq. 7 as the distance flown along the leg (the projection on it),
                // which is eq. 7's distance from WP_i on the line and, off it, does not run
                // ahead of the leg by the cross-track offset
                let d = self.along_leg(i, p).clamp(0.0, len);
                (self.wps[i + 1].up - self.wps[i].up) / len * d + self.wps[i].up
            }
        }
    }
}

#[cfg(test)]
mod tests;
