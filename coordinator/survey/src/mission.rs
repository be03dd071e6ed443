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

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use thiserror::Error;

use crate::plan::SurveyPlan;

const MAV_CMD_CSV: &str = include_str!("../data/mavlink_common_MAV_CMD.csv");
const MAV_FRAME_CSV: &str = include_str!("../data/mavlink_common_MAV_FRAME.csv");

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

fn plan_err(path: impl Into<String>, message: impl Into<String>) -> MissionError {
    MissionError::Plan {
        path: path.into(),
        message: message.into(),
    }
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

// ---------------------------------------------------------------------------------------------
// QGC WPL 110

fn fmt_num(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => format!("{:.decimals$}", 0.0),
    }
}

/// Writes the mission's sequence (home first) as QGC WPL 110, LF line endings. A `.plan`
/// without a home position cannot be written (row 0 must be home).
pub fn to_wpl(mission: &Mission) -> Result<String, MissionError> {
    if mission.format == MissionFormat::QgcPlan && mission.home.is_none() {
        return Err(MissionError::Invalid(
            "a WPL file needs a home row and the .plan has no plannedHomePosition".into(),
        ));
    }
    let mut s = String::from("QGC WPL 110\n");
    for it in mission.sequence() {
        let p: Vec<String> = it.params.iter().map(|&v| fmt_num(v, 6)).collect();
        s.push_str(&format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            it.seq,
            u8::from(it.current),
            it.frame,
            it.command,
            p[0],
            p[1],
            p[2],
            p[3],
            fmt_num(it.x, 8),
            fmt_num(it.y, 8),
            fmt_num(it.z, 6),
            u8::from(it.autocontinue),
        ));
    }
    Ok(s)
}

const WPL_FIELDS: [&str; 12] = [
    "index",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x/lat",
    "y/lon",
    "z/alt",
    "autocontinue",
];

fn parse_int(line: usize, field: usize, text: &str, max: u64) -> Result<u64, MissionError> {
    let bad = || MissionError::Field {
        line,
        field: WPL_FIELDS[field],
        kind: "integer",
        text: text.to_string(),
    };
    let v = match text.parse::<u64>() {
        Ok(v) => v,
        // Some writers print integers as floats ("1.000000").
        Err(_) => {
            let f = text.parse::<f64>().map_err(|_| bad())?;
            if f.fract() != 0.0 || !(0.0..=max as f64).contains(&f) {
                return Err(bad());
            }
            f as u64
        }
    };
    if v > max {
        return Err(bad());
    }
    Ok(v)
}

fn parse_float(line: usize, field: usize, text: &str) -> Result<Option<f64>, MissionError> {
    let v = text.parse::<f64>().map_err(|_| MissionError::Field {
        line,
        field: WPL_FIELDS[field],
        kind: "number",
        text: text.to_string(),
    })?;
    if v.is_nan() {
        Ok(None)
    } else if v.is_finite() {
        Ok(Some(v))
    } else {
        Err(MissionError::Field {
            line,
            field: WPL_FIELDS[field],
            kind: "finite number",
            text: text.to_string(),
        })
    }
}

/// Reads a QGC WPL 110 file.
pub fn parse_wpl(text: &str) -> Result<Mission, MissionError> {
    check_size(text)?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (hline, header) = loop {
        match lines.next() {
            None => return Err(MissionError::Empty),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((n, l)) => break (n, l.trim()),
        }
    };
    if header.split_whitespace().collect::<Vec<_>>() != ["QGC", "WPL", "110"] {
        return Err(MissionError::Header {
            line: hline,
            found: header.to_string(),
        });
    }
    let mut items = Vec::new();
    for (n, l) in lines {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 12 {
            return Err(MissionError::FieldCount {
                line: n,
                found: f.len(),
            });
        }
        let flag = |i: usize| parse_int(n, i, f[i], 1).map(|v| v == 1);
        items.push(MissionItem {
            seq: parse_int(n, 0, f[0], u64::from(u32::MAX))? as u32,
            current: flag(1)?,
            frame: parse_int(n, 2, f[2], u64::from(u8::MAX))? as u8,
            command: parse_int(n, 3, f[3], u64::from(u16::MAX))? as u16,
            params: [
                parse_float(n, 4, f[4])?,
                parse_float(n, 5, f[5])?,
                parse_float(n, 6, f[6])?,
                parse_float(n, 7, f[7])?,
            ],
            x: parse_float(n, 8, f[8])?,
            y: parse_float(n, 9, f[9])?,
            z: parse_float(n, 10, f[10])?,
            autocontinue: flag(11)?,
        });
    }
    let home = items.first().filter(|it| is_home_row(it)).map(|it| {
        [
            it.x.unwrap_or(0.0),
            it.y.unwrap_or(0.0),
            it.z.unwrap_or(0.0),
        ]
    });
    Ok(Mission {
        format: MissionFormat::Wpl110,
        items,
        home,
        cruise_speed_mps: None,
        hover_speed_mps: None,
        firmware_type: None,
        vehicle_type: None,
    })
}

// ---------------------------------------------------------------------------------------------
// QGC .plan

fn num_or_null(v: Option<f64>) -> Value {
    match v {
        Some(x) if x.is_finite() => json!(x),
        _ => Value::Null,
    }
}

/// Writes the mission as a QGC `.plan` (JSON, pretty, LF). Needs a home position.
pub fn to_qgc_plan(mission: &Mission) -> Result<String, MissionError> {
    let home = mission
        .home
        .ok_or_else(|| MissionError::Invalid("a QGC .plan needs a home position".into()))?;
    let items: Vec<Value> = mission
        .plan_items()
        .iter()
        .map(|it| {
            let mut o = json!({
                "type": "SimpleItem",
                "autoContinue": it.autocontinue,
                "command": it.command,
                "doJumpId": it.seq,
                "frame": it.frame,
                "params": [
                    num_or_null(it.params[0]), num_or_null(it.params[1]),
                    num_or_null(it.params[2]), num_or_null(it.params[3]),
                    num_or_null(it.x), num_or_null(it.y), num_or_null(it.z),
                ],
            });
            // QGC's altitude mode for items with a position: 1 relative, 2 AMSL, 4 terrain frame.
            let mode = match it.frame {
                frame::GLOBAL_RELATIVE_ALT => Some(1),
                frame::GLOBAL => Some(2),
                frame::GLOBAL_TERRAIN_ALT => Some(4),
                _ => None,
            };
            if let (Some(m), Some(z), Some(obj)) = (mode, it.z, o.as_object_mut()) {
                obj.insert("AltitudeMode".into(), json!(m));
                obj.insert("Altitude".into(), json!(z));
                obj.insert("AMSLAltAboveTerrain".into(), Value::Null);
            }
            o
        })
        .collect();
    let doc = json!({
        "fileType": "Plan",
        "version": 1,
        "groundStation": "vigna",
        "mission": {
            "version": 2,
            "firmwareType": mission.firmware_type.unwrap_or(3),
            "vehicleType": mission.vehicle_type.unwrap_or(1),
            "cruiseSpeed": mission.cruise_speed_mps.unwrap_or(12.0),
            "hoverSpeed": mission.hover_speed_mps.unwrap_or(5.0),
            "plannedHomePosition": [home[0], home[1], home[2]],
            "items": items,
        },
        "geoFence": { "circles": [], "polygons": [], "version": 2 },
        "rallyPoints": { "points": [], "version": 2 },
    });
    serde_json::to_string_pretty(&doc)
        .map(|mut s| {
            s.push('\n');
            s
        })
        .map_err(|e| MissionError::Invalid(e.to_string()))
}

fn opt_num(v: &Value, path: &str) -> Result<Option<f64>, MissionError> {
    match v {
        Value::Null => Ok(None),
        Value::Number(n) => n
            .as_f64()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| plan_err(path, "not a finite number")),
        other => Err(plan_err(
            path,
            format!("expected a number or null, found {other}"),
        )),
    }
}

fn int_field(
    o: &serde_json::Map<String, Value>,
    key: &str,
    path: &str,
    max: u64,
) -> Result<u64, MissionError> {
    let p = format!("{path}.{key}");
    let v = o.get(key).ok_or_else(|| plan_err(&p, "missing"))?;
    let n = v
        .as_u64()
        .or_else(|| {
            v.as_f64()
                .filter(|f| f.fract() == 0.0 && *f >= 0.0)
                .map(|f| f as u64)
        })
        .ok_or_else(|| plan_err(&p, format!("expected a non-negative integer, found {v}")))?;
    if n > max {
        return Err(plan_err(&p, format!("{n} is out of range (max {max})")));
    }
    Ok(n)
}

fn simple_item(v: &Value, path: &str) -> Result<MissionItem, MissionError> {
    let o = v
        .as_object()
        .ok_or_else(|| plan_err(path, "expected an object"))?;
    let command = int_field(o, "command", path, u64::from(u16::MAX))? as u16;
    let frame = int_field(o, "frame", path, u64::from(u8::MAX))? as u8;
    let autocontinue = match o.get("autoContinue") {
        None => true,
        Some(Value::Bool(b)) => *b,
        Some(other) => {
            return Err(plan_err(
                format!("{path}.autoContinue"),
                format!("expected true or false, found {other}"),
            ));
        }
    };
    let ppath = format!("{path}.params");
    let params = o
        .get("params")
        .and_then(Value::as_array)
        .ok_or_else(|| plan_err(&ppath, "missing or not an array"))?;
    let mut vals: Vec<Option<f64>> = Vec::with_capacity(7);
    for (i, p) in params.iter().enumerate() {
        vals.push(opt_num(p, &format!("{ppath}[{i}]"))?);
    }
    match (vals.len(), o.get("coordinate")) {
        (7, _) => {}
        (4, Some(c)) => {
            let cpath = format!("{path}.coordinate");
            let c = c
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| plan_err(&cpath, "expected [lat, lon, alt]"))?;
            for (i, x) in c.iter().enumerate() {
                vals.push(opt_num(x, &format!("{cpath}[{i}]"))?);
            }
        }
        (n, _) => {
            return Err(plan_err(
                &ppath,
                format!("expected 7 params, or 4 params and a coordinate, found {n}"),
            ));
        }
    }
    Ok(MissionItem {
        seq: 0,
        current: false,
        frame,
        command,
        params: [vals[0], vals[1], vals[2], vals[3]],
        x: vals[4],
        y: vals[5],
        z: vals[6],
        autocontinue,
    })
}

fn collect_items(
    list: &[Value],
    path: &str,
    out: &mut Vec<MissionItem>,
) -> Result<(), MissionError> {
    for (i, v) in list.iter().enumerate() {
        let p = format!("{path}[{i}]");
        match v.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => out.push(simple_item(v, &p)?),
            Some("ComplexItem") => {
                let inner = v
                    .get("TransectStyleComplexItem")
                    .and_then(|t| t.get("Items"))
                    .and_then(Value::as_array)
                    .ok_or_else(|| {
                        let kind = v
                            .get("complexItemType")
                            .and_then(Value::as_str)
                            .unwrap_or("?");
                        plan_err(
                            &p,
                            format!("complex item {kind:?} has no TransectStyleComplexItem.Items"),
                        )
                    })?;
                collect_items(inner, &format!("{p}.TransectStyleComplexItem.Items"), out)?;
            }
            Some(other) => return Err(plan_err(&p, format!("unknown item type {other:?}"))),
            None => return Err(plan_err(&p, "missing \"type\"")),
        }
    }
    Ok(())
}

/// Reads a QGC `.plan` (current and older `coordinate` item layouts).
pub fn parse_qgc_plan(text: &str) -> Result<Mission, MissionError> {
    check_size(text)?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.trim().is_empty() {
        return Err(MissionError::Empty);
    }
    let doc: Value = serde_json::from_str(text).map_err(|e| MissionError::Json {
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    match doc.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        other => {
            return Err(plan_err(
                "fileType",
                format!("expected \"Plan\", found {other:?}"),
            ));
        }
    }
    let mission = doc
        .get("mission")
        .filter(|m| m.is_object())
        .ok_or_else(|| plan_err("mission", "missing"))?;
    let list = mission
        .get("items")
        .and_then(Value::as_array)
        .ok_or_else(|| plan_err("mission.items", "missing or not an array"))?;
    let mut items = Vec::with_capacity(list.len());
    collect_items(list, "mission.items", &mut items)?;
    for (i, it) in items.iter_mut().enumerate() {
        it.seq = i as u32 + 1;
    }
    let home = match mission.get("plannedHomePosition") {
        None | Some(Value::Null) => None,
        Some(v) => {
            let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(|| {
                plan_err("mission.plannedHomePosition", "expected [lat, lon, alt]")
            })?;
            let mut h = [0.0; 3];
            for (i, x) in a.iter().enumerate() {
                h[i] = opt_num(x, &format!("mission.plannedHomePosition[{i}]"))?.unwrap_or(0.0);
            }
            Some(h)
        }
    };
    let get_f = |k: &str| mission.get(k).and_then(Value::as_f64);
    let get_u = |k: &str| {
        mission
            .get(k)
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok())
    };
    Ok(Mission {
        format: MissionFormat::QgcPlan,
        items,
        home,
        cruise_speed_mps: get_f("cruiseSpeed"),
        hover_speed_mps: get_f("hoverSpeed"),
        firmware_type: get_u("firmwareType"),
        vehicle_type: get_u("vehicleType"),
    })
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

// ---------------------------------------------------------------------------------------------
// From a survey plan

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
    let geo = |e: f64, n: f64, a: f64| -> Result<(f64, f64, f64), MissionError> {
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
    };
    let (hlat, hlon, halt) = geo(opts.home_enu[0], opts.home_enu[1], opts.home_alt_amsl_m)?;
    let mut items = Vec::with_capacity(plan.waypoints.len() + 7);
    let mut home = MissionItem::new(frame::GLOBAL, cmd::NAV_WAYPOINT, [0.0; 4], hlat, hlon, halt);
    home.current = true;
    items.push(home);
    items.push(MissionItem::new(
        frame::GLOBAL_RELATIVE_ALT,
        cmd::NAV_TAKEOFF,
        [opts.takeoff_pitch_deg, 0.0, 0.0, 0.0],
        hlat,
        hlon,
        opts.takeoff_alt_m,
    ));
    // p1 = 1: ground speed; p3 = −1: throttle unchanged.
    items.push(MissionItem::new(
        frame::MISSION,
        cmd::DO_CHANGE_SPEED,
        [1.0, speed, -1.0, 0.0],
        0.0,
        0.0,
        0.0,
    ));
    // p3 = 1: trigger once immediately.
    items.push(MissionItem::new(
        frame::MISSION,
        cmd::DO_SET_CAM_TRIGG_DIST,
        [plan.figures.trigger_distance_m, 0.0, 1.0, 0.0],
        0.0,
        0.0,
        0.0,
    ));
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
    match opts.end {
        MissionEnd::Land { east, north } => {
            let (lat, lon, _) = geo(
                finite("landing east", east)?,
                finite("landing north", north)?,
                opts.home_alt_amsl_m,
            )?;
            items.push(MissionItem::new(
                frame::GLOBAL_RELATIVE_ALT,
                cmd::NAV_LAND,
                [0.0; 4],
                lat,
                lon,
                0.0,
            ));
        }
        MissionEnd::ReturnToLaunch => {
            items.push(MissionItem::new(
                frame::MISSION,
                cmd::NAV_RETURN_TO_LAUNCH,
                [0.0; 4],
                0.0,
                0.0,
                0.0,
            ));
        }
    }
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

#[cfg(test)]
mod tests;
