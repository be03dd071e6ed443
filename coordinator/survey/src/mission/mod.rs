//! Mission items and the two QGroundControl file formats (FORMAT_NOTES.md in
//! `../shared/data/spec/`):
//!
//! - **QGC WPL 110** (`.waypoints`): header line `QGC WPL 110`, then one item per line with 12
//!   fields `INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X/LAT Y/LON Z/ALT AUTOCONTINUE`. We write
//!   tabs, LF line endings, integers plainly, lat/lon with 8 decimals (about 1 mm) and every other
//!   float with 6 (pymavlink writes `%f`); a missing (`null`/NaN) value is written as 0 because
//!   Mission Planner cannot parse `nan`. We read any whitespace, CRLF or LF, blank lines and `#`
//!   comments, `nan` as missing, and reject a wrong header or a line without exactly 12 fields,
//!   naming its line number. Row 0 is the home position (frame 0, command 16).
//! - **QGC `.plan`** (JSON): `mission.items` of `SimpleItem`s with 7 `params`
//!   [p1, p2, p3, p4, lat, lon, alt] (any of them `null`), or the older layout with 4 `params` and a
//!   `coordinate` [lat, lon, alt]; `ComplexItem`s are flattened from their
//!   `TransectStyleComplexItem.Items` as MAVSDK does. Home is `plannedHomePosition`, not an item.
//!   We write firmwareType 3 (ArduPilot), vehicleType 1 (fixed wing), `cruiseSpeed`, and empty
//!   `geoFence` and `rallyPoints`.
//!
//! Command and frame names come from the MAV_CMD and MAV_FRAME tables embedded from
//! `data/` (a copy of `../shared/data/spec/`, see `data/SOURCES.md`).
//!
//! One file a concern: `wpl.rs` (QGC WPL 110), `qgc_plan.rs` (QGC `.plan`), `from_plan.rs` (a
//! survey plan to mission items); this file holds the items, the mission, its errors, the
//! MAV_CMD and MAV_FRAME names and the views of a mission.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod from_plan;
mod qgc_plan;
#[cfg(test)]
mod tests;
mod wpl;

pub use from_plan::{AltitudeFrame, MissionEnd, MissionOptions, mission_from_plan};
pub use qgc_plan::{parse_qgc_plan, to_qgc_plan};
pub use wpl::{parse_wpl, to_wpl};

const MAV_CMD_CSV: &str = include_str!("../../data/mavlink_common_MAV_CMD.csv");
const MAV_FRAME_CSV: &str = include_str!("../../data/mavlink_common_MAV_FRAME.csv");

/// MAV_CMD values used here.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const DO_CHANGE_SPEED: u16 = 178;
    pub const DO_SET_CAM_TRIGG_DIST: u16 = 206;
}

/// MAV_FRAME values used here.
pub mod frame {
    pub const GLOBAL: u8 = 0;
    pub const MISSION: u8 = 2;
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    pub const GLOBAL_TERRAIN_ALT: u8 = 10;
}

/// One mission item (MAVLink MISSION_ITEM). Missing values (`null` in a `.plan`, `nan` in a
/// WPL file) are `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionItem {
    pub seq: u32,
    pub current: bool,
    pub frame: u8,
    pub command: u16,
    pub params: [Option<f64>; 4],
    /// Latitude (degrees) or local x.
    pub x: Option<f64>,
    /// Longitude (degrees) or local y.
    pub y: Option<f64>,
    /// Altitude (m, in the item's frame) or local z.
    pub z: Option<f64>,
    pub autocontinue: bool,
}

impl MissionItem {
    /// An item with every value present and `autocontinue` set.
    pub fn new(frame: u8, command: u16, params: [f64; 4], x: f64, y: f64, z: f64) -> Self {
        Self {
            seq: 0,
            current: false,
            frame,
            command,
            params: params.map(Some),
            x: Some(x),
            y: Some(y),
            z: Some(z),
            autocontinue: true,
        }
    }
}

impl std::fmt::Display for MissionItem {
    /// One line: seq, command (name), frame (name), position and the four params (`-` for a
    /// missing value).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v =
            |x: Option<f64>, d: usize| x.map_or_else(|| "-".to_string(), |x| format!("{x:.d$}"));
        let strip = |n: Option<&'static str>, prefix: &str| {
            n.map_or("UNKNOWN", |n| n.strip_prefix(prefix).unwrap_or(n))
        };
        write!(
            f,
            "{:>4} {:>5} {:<24} {:>2} {:<22} {} {} {} [{}, {}, {}, {}]",
            self.seq,
            self.command,
            strip(command_name(self.command), "MAV_CMD_"),
            self.frame,
            strip(frame_name(self.frame), "MAV_FRAME_"),
            v(self.x, 7),
            v(self.y, 7),
            v(self.z, 2),
            v(self.params[0], 2),
            v(self.params[1], 2),
            v(self.params[2], 2),
            v(self.params[3], 2),
        )
    }
}

/// The file format a mission came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionFormat {
    /// QGC WPL 110: `items[0]` is the home row.
    Wpl110,
    /// QGC `.plan`: home is `plannedHomePosition`, not an item.
    QgcPlan,
}

/// A mission as a file holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    pub format: MissionFormat,
    /// The items as the file lists them (for WPL the home row is `items[0]`).
    pub items: Vec<MissionItem>,
    /// Home [lat, lon, alt AMSL]: the WPL row 0 when it is a command 16, or `plannedHomePosition`.
    pub home: Option<[f64; 3]>,
    pub cruise_speed_mps: Option<f64>,
    pub hover_speed_mps: Option<f64>,
    /// MAV_AUTOPILOT (3 ArduPilot, 12 PX4).
    pub firmware_type: Option<u32>,
    /// MAV_TYPE (1 fixed wing, 2 quadrotor).
    pub vehicle_type: Option<u32>,
}

/// What is wrong with a mission file or a conversion.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MissionError {
    #[error("mission file is empty")]
    Empty,
    #[error("line {line}: wrong header {found:?}, expected \"QGC WPL 110\"")]
    Header { line: usize, found: String },
    #[error("line {line}: expected 12 fields, found {found}")]
    FieldCount { line: usize, found: usize },
    #[error("line {line}: field {field} is not a valid {kind}: {text:?}")]
    Field {
        line: usize,
        field: &'static str,
        kind: &'static str,
        text: String,
    },
    #[error("line {line}, column {column}: invalid JSON: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("plan: {path}: {message}")]
    Plan { path: String, message: String },
    #[error("mission: {0}")]
    Invalid(String),
    #[error("mission file of {len} bytes is over the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
}

/// The largest mission file read (either format): a full MAVLink mission of 65 535 items is
/// about 7 MB of WPL; a `.plan` of the few thousand items an autopilot holds about 2 MB.
pub const MAX_MISSION_BYTES: usize = 16 << 20;

fn check_size(text: &str) -> Result<(), MissionError> {
    if text.len() > MAX_MISSION_BYTES {
        return Err(MissionError::TooLarge {
            len: text.len(),
            max: MAX_MISSION_BYTES,
        });
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Names

fn table_name(csv: &'static str, value: u32) -> Option<&'static str> {
    csv.lines().skip(1).find_map(|l| {
        let mut f = l.splitn(3, ',');
        let v = f.next()?.trim().parse::<u32>().ok()?;
        let name = f.next()?.trim();
        (v == value).then_some(name)
    })
}

/// The MAV_CMD name of a command (e.g. 16 → `MAV_CMD_NAV_WAYPOINT`), from the embedded table.
pub fn command_name(command: u16) -> Option<&'static str> {
    table_name(MAV_CMD_CSV, u32::from(command))
}

/// The MAV_FRAME name of a frame (e.g. 10 → `MAV_FRAME_GLOBAL_TERRAIN_ALT`).
pub fn frame_name(frame: u8) -> Option<&'static str> {
    table_name(MAV_FRAME_CSV, u32::from(frame))
}

/// Number of entries of the embedded MAV_CMD table.
pub fn command_table_len() -> usize {
    MAV_CMD_CSV
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count()
}

// ---------------------------------------------------------------------------------------------
// Mission views

fn is_home_row(item: &MissionItem) -> bool {
    item.seq == 0 && item.command == cmd::NAV_WAYPOINT
}

impl Mission {
    /// The upload sequence as ArduPilot sees it: home at seq 0 (prepended for a `.plan` that
    /// has a `plannedHomePosition`), then the items, numbered from 0.
    pub fn sequence(&self) -> Vec<MissionItem> {
        let mut out = Vec::with_capacity(self.items.len() + 1);
        if let (MissionFormat::QgcPlan, Some(h)) = (self.format, self.home) {
            let mut home =
                MissionItem::new(frame::GLOBAL, cmd::NAV_WAYPOINT, [0.0; 4], h[0], h[1], h[2]);
            home.current = true;
            out.push(home);
        }
        out.extend(self.items.iter().cloned());
        for (i, it) in out.iter_mut().enumerate() {
            it.seq = i as u32;
        }
        out
    }

    /// The items without the home row, numbered from 1 (a `.plan`'s `doJumpId`).
    pub fn plan_items(&self) -> Vec<MissionItem> {
        let skip = usize::from(
            self.format == MissionFormat::Wpl110 && self.items.first().is_some_and(is_home_row),
        );
        let mut out: Vec<MissionItem> = self.items.iter().skip(skip).cloned().collect();
        for (i, it) in out.iter_mut().enumerate() {
            it.seq = i as u32 + 1;
        }
        out
    }

    /// Item count, counts per command and per frame, with their names.
    pub fn summary(&self) -> MissionSummary {
        let mut commands: Vec<NamedCount> = Vec::new();
        let mut frames: Vec<NamedCount> = Vec::new();
        for it in &self.items {
            bump(
                &mut commands,
                u32::from(it.command),
                command_name(it.command),
            );
            bump(&mut frames, u32::from(it.frame), frame_name(it.frame));
        }
        commands.sort_by_key(|c| c.value);
        frames.sort_by_key(|c| c.value);
        MissionSummary {
            format: self.format,
            items: self.items.len(),
            home: self.home,
            commands,
            frames,
        }
    }
}

fn bump(list: &mut Vec<NamedCount>, value: u32, name: Option<&'static str>) {
    if let Some(c) = list.iter_mut().find(|c| c.value == value) {
        c.count += 1;
    } else {
        list.push(NamedCount {
            value,
            name: name.unwrap_or("UNKNOWN").to_string(),
            count: 1,
        });
    }
}

/// One line of a summary: a command or frame value, its name, how many items use it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NamedCount {
    pub value: u32,
    pub name: String,
    pub count: usize,
}

/// What `vigna mission show` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionSummary {
    pub format: MissionFormat,
    /// Items as the file lists them (a WPL home row counts; a `.plan` home does not).
    pub items: usize,
    pub home: Option<[f64; 3]>,
    pub commands: Vec<NamedCount>,
    pub frames: Vec<NamedCount>,
}

impl std::fmt::Display for MissionSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fmt = match self.format {
            MissionFormat::Wpl110 => "QGC WPL 110",
            MissionFormat::QgcPlan => "QGC plan",
        };
        writeln!(f, "{fmt}: {} items", self.items)?;
        if let Some(h) = self.home {
            writeln!(f, "home: {:.7}, {:.7}, {:.2} m", h[0], h[1], h[2])?;
        }
        for c in &self.commands {
            writeln!(f, "command {:>5} {:<36} {}", c.value, c.name, c.count)?;
        }
        for c in &self.frames {
            writeln!(f, "frame   {:>5} {:<36} {}", c.value, c.name, c.count)?;
        }
        Ok(())
    }
}

/// Reads either format: JSON if the first non-blank character is `{`, WPL otherwise.
pub fn parse_mission(text: &str) -> Result<Mission, MissionError> {
    check_size(text)?;
    let t = text.strip_prefix('\u{feff}').unwrap_or(text);
    if t.trim_start().starts_with('{') {
        parse_qgc_plan(t)
    } else {
        parse_wpl(t)
    }
}
