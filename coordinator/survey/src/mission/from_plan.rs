//! A survey plan to mission items: home, take-off, speed, camera trigger, the waypoints in the
//! chosen altitude frame, trigger off, then landing or return to launch.

use serde::{Deserialize, Serialize};

use super::{Mission, MissionError, MissionFormat, MissionItem, cmd, frame};
use crate::plan::SurveyPlan;

/// Which altitude the survey waypoints carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeFrame {
    /// MAV_FRAME_GLOBAL_TERRAIN_ALT (10): the plan's AGL; the autopilot follows its own terrain.
    Terrain,
    /// MAV_FRAME_GLOBAL (0): terrain + AGL, AMSL, from our terrain model.
    Amsl,
}

/// How the mission ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionEnd {
    /// NAV_LAND (21) at an ENU point, altitude 0 relative to home.
    Land { east: f64, north: f64 },
    /// NAV_RETURN_TO_LAUNCH (20).
    ReturnToLaunch,
}

/// Options of the plan → mission conversion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MissionOptions {
    /// Home (take-off) point, ENU metres.
    pub home_enu: [f64; 2],
    /// Home altitude AMSL (m), usually the terrain there.
    pub home_alt_amsl_m: f64,
    /// Take-off altitude relative to home (m).
    pub takeoff_alt_m: f64,
    /// Take-off pitch (degrees, fixed wing).
    pub takeoff_pitch_deg: f64,
    pub altitude_frame: AltitudeFrame,
    pub end: MissionEnd,
    /// Ground speed for DO_CHANGE_SPEED; `None` uses the plan's cruise speed.
    pub speed_mps: Option<f64>,
    /// Waypoint acceptance radius (m), 0 for the autopilot's default.
    pub accept_radius_m: f64,
}

impl MissionOptions {
    /// Defaults: take off to 50 m at 15° pitch, terrain frame, return to launch.
    pub fn new(home_enu: [f64; 2], home_alt_amsl_m: f64) -> Self {
        Self {
            home_enu,
            home_alt_amsl_m,
            takeoff_alt_m: 50.0,
            takeoff_pitch_deg: 15.0,
            altitude_frame: AltitudeFrame::Terrain,
            end: MissionEnd::ReturnToLaunch,
            speed_mps: None,
            accept_radius_m: 0.0,
        }
    }
}

fn finite(what: &str, v: f64) -> Result<f64, MissionError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(MissionError::Invalid(format!("{what} is not finite ({v})")))
    }
}

/// Converts a survey plan to a WPL-style mission: home, take-off (22), speed change (178),
/// camera trigger distance (206), the waypoints (16) in the chosen frame, camera trigger off
/// (206 with distance 0), then landing (21) or return (20).
///
/// `to_geo(east, north, alt_amsl)` maps an ENU point to (lat, lon, alt AMSL); the third argument
/// and result are AMSL altitudes (the terrain model's datum), so a caller whose ENU frame has its
/// origin at altitude h0 passes `up = alt_amsl − h0` to its own conversion.
pub fn mission_from_plan(
    plan: &SurveyPlan,
    opts: &MissionOptions,
    to_geo: &dyn Fn(f64, f64, f64) -> (f64, f64, f64),
) -> Result<Mission, MissionError> {
    let speed = check_options(plan, opts)?;
    let geo = |e: f64, n: f64, a: f64| checked_geo(to_geo, e, n, a);
    let (hlat, hlon, halt) = geo(opts.home_enu[0], opts.home_enu[1], opts.home_alt_amsl_m)?;
    let mut items = Vec::with_capacity(plan.waypoints.len() + 7);
    items.extend(start_items(plan, opts, (hlat, hlon, halt), speed));
    for w in &plan.waypoints {
        let (lat, lon, alt) = geo(w.east, w.north, w.alt_amsl_m)?;
        let (f, z) = match opts.altitude_frame {
            AltitudeFrame::Terrain => (frame::GLOBAL_TERRAIN_ALT, w.agl_m),
            AltitudeFrame::Amsl => (frame::GLOBAL, alt),
        };
        items.push(MissionItem::new(
            f,
            cmd::NAV_WAYPOINT,
            [0.0, opts.accept_radius_m, 0.0, 0.0],
            lat,
            lon,
            z,
        ));
    }
    items.push(MissionItem::new(
        frame::MISSION,
        cmd::DO_SET_CAM_TRIGG_DIST,
        [0.0; 4],
        0.0,
        0.0,
        0.0,
    ));
    items.push(end_item(opts, to_geo)?);
    for (i, it) in items.iter_mut().enumerate() {
        it.seq = i as u32;
    }
    Ok(Mission {
        format: MissionFormat::Wpl110,
        items,
        home: Some([hlat, hlon, halt]),
        cruise_speed_mps: Some(speed),
        hover_speed_mps: None,
        firmware_type: Some(3),
        vehicle_type: Some(1),
    })
}

/// The options' numbers are finite and in range and the plan has waypoints; the speed to fly
/// (the options', or the plan's cruise speed).
fn check_options(plan: &SurveyPlan, opts: &MissionOptions) -> Result<f64, MissionError> {
    finite("home east", opts.home_enu[0])?;
    finite("home north", opts.home_enu[1])?;
    finite("home altitude", opts.home_alt_amsl_m)?;
    finite("take-off altitude", opts.takeoff_alt_m)?;
    finite("take-off pitch", opts.takeoff_pitch_deg)?;
    if !(opts.accept_radius_m.is_finite() && opts.accept_radius_m >= 0.0) {
        return Err(MissionError::Invalid(format!(
            "acceptance radius must be finite and >= 0, got {}",
            opts.accept_radius_m
        )));
    }
    let speed = opts.speed_mps.unwrap_or(plan.cruise_speed_mps);
    if !(speed.is_finite() && speed > 0.0) {
        return Err(MissionError::Invalid(format!(
            "speed must be finite and > 0, got {speed}"
        )));
    }
    if plan.waypoints.is_empty() {
        return Err(MissionError::Invalid("the plan has no waypoints".into()));
    }
    Ok(speed)
}

/// `to_geo(e, n, a)`, checked to be a valid position.
fn checked_geo(
    to_geo: &dyn Fn(f64, f64, f64) -> (f64, f64, f64),
    e: f64,
    n: f64,
    a: f64,
) -> Result<(f64, f64, f64), MissionError> {
    let (lat, lon, alt) = to_geo(e, n, a);
    if lat.is_finite()
        && lon.is_finite()
        && alt.is_finite()
        && lat.abs() <= 90.0
        && lon.abs() <= 180.0
    {
        Ok((lat, lon, alt))
    } else {
        Err(MissionError::Invalid(format!(
            "ENU ({e:.2}, {n:.2}, {a:.2}) maps to an invalid position ({lat}, {lon}, {alt})"
        )))
    }
}

/// The items before the waypoints: home (current), take-off, speed change and camera trigger
/// distance.
fn start_items(
    plan: &SurveyPlan,
    opts: &MissionOptions,
    (hlat, hlon, halt): (f64, f64, f64),
    speed: f64,
) -> Vec<MissionItem> {
    let mut home = MissionItem::new(frame::GLOBAL, cmd::NAV_WAYPOINT, [0.0; 4], hlat, hlon, halt);
    home.current = true;
    vec![
        home,
        MissionItem::new(
            frame::GLOBAL_RELATIVE_ALT,
            cmd::NAV_TAKEOFF,
            [opts.takeoff_pitch_deg, 0.0, 0.0, 0.0],
            hlat,
            hlon,
            opts.takeoff_alt_m,
        ),
        // p1 = 1: ground speed; p3 = −1: throttle unchanged.
        MissionItem::new(
            frame::MISSION,
            cmd::DO_CHANGE_SPEED,
            [1.0, speed, -1.0, 0.0],
            0.0,
            0.0,
            0.0,
        ),
        // p3 = 1: trigger once immediately.
        MissionItem::new(
            frame::MISSION,
            cmd::DO_SET_CAM_TRIGG_DIST,
            [plan.figures.trigger_distance_m, 0.0, 1.0, 0.0],
            0.0,
            0.0,
            0.0,
        ),
    ]
}

/// The last item: landing at the options' point, or return to launch.
fn end_item(
    opts: &MissionOptions,
    to_geo: &dyn Fn(f64, f64, f64) -> (f64, f64, f64),
) -> Result<MissionItem, MissionError> {
    match opts.end {
        MissionEnd::Land { east, north } => {
            let (lat, lon, _) = checked_geo(
                to_geo,
                finite("landing east", east)?,
                finite("landing north", north)?,
                opts.home_alt_amsl_m,
            )?;
            Ok(MissionItem::new(
                frame::GLOBAL_RELATIVE_ALT,
                cmd::NAV_LAND,
                [0.0; 4],
                lat,
                lon,
                0.0,
            ))
        }
        MissionEnd::ReturnToLaunch => Ok(MissionItem::new(
            frame::MISSION,
            cmd::NAV_RETURN_TO_LAUNCH,
            [0.0; 4],
            0.0,
            0.0,
            0.0,
        )),
    }
}
