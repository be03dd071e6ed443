//! QGC `.plan` (JSON): `mission.items` of `SimpleItem`s (7 `params`, or the older 4 `params` and
//! a `coordinate`), `ComplexItem`s flattened from their `TransectStyleComplexItem.Items`, home in
//! `plannedHomePosition`.

use serde_json::{Value, json};

use super::{Mission, MissionError, MissionFormat, MissionItem, check_size, frame};

fn plan_err(path: impl Into<String>, message: impl Into<String>) -> MissionError {
    MissionError::Plan {
        path: path.into(),
        message: message.into(),
    }
}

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
        // QGroundControl's `MissionItem::load` requires it
        None => return Err(plan_err(format!("{path}.autoContinue"), "missing")),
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

/// The `.plan` version QGroundControl writes and reads (`PlanMasterController`: min = max = 1).
pub const PLAN_FILE_VERSION: u64 = 1;
/// The mission object's version QGroundControl writes (`MissionController::_missionFileVersion`).
pub const PLAN_MISSION_VERSION: u64 = 2;

/// An integer field of `o` that must equal `want`.
fn version_field(o: &Value, key: &str, path: &str, want: u64) -> Result<(), MissionError> {
    match o.get(key) {
        None => Err(plan_err(
            path,
            format!("missing (QGroundControl writes {want})"),
        )),
        Some(v) => match v.as_f64() {
            Some(x) if x == want as f64 => Ok(()),
            Some(x) => Err(plan_err(
                path,
                format!("version {x} is not supported (expected {want}, as QGroundControl writes)"),
            )),
            None => Err(plan_err(path, format!("expected a number, found {v}"))),
        },
    }
}

/// The plan's own keys, as QGroundControl checks them when it opens a file
/// (`JsonHelper::validateExternalQGCJsonFile` and `PlanMasterController::loadFromFile`):
/// `fileType` "Plan", `groundStation` a string, `version` 1, and `mission`, `geoFence` and
/// `rallyPoints` objects.
fn check_plan_header(doc: &Value) -> Result<(), MissionError> {
    if !doc.is_object() {
        return Err(plan_err("(top level)", "expected a JSON object"));
    }
    match doc.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        other => {
            return Err(plan_err(
                "fileType",
                format!("expected \"Plan\", found {other:?}"),
            ));
        }
    }
    if !doc.get("groundStation").is_some_and(Value::is_string) {
        return Err(plan_err("groundStation", "missing or not a string"));
    }
    version_field(doc, "version", "version", PLAN_FILE_VERSION)?;
    for key in ["mission", "geoFence", "rallyPoints"] {
        if !doc.get(key).is_some_and(Value::is_object) {
            return Err(plan_err(key, "missing or not an object"));
        }
    }
    Ok(())
}

/// The mission object's keys (`MissionController::_loadJsonMissionFileV2`): `version` 2,
/// `plannedHomePosition` an array, `items` an array, `firmwareType` a number; `vehicleType`,
/// `cruiseSpeed`, `hoverSpeed` and `globalPlanAltitudeMode` numbers when present.
fn check_mission_header(mission: &Value) -> Result<(), MissionError> {
    version_field(mission, "version", "mission.version", PLAN_MISSION_VERSION)?;
    if !mission
        .get("plannedHomePosition")
        .is_some_and(Value::is_array)
    {
        return Err(plan_err(
            "mission.plannedHomePosition",
            "missing or not an array [lat, lon, alt]",
        ));
    }
    if !mission.get("firmwareType").is_some_and(Value::is_number) {
        return Err(plan_err(
            "mission.firmwareType",
            "missing or not a number (MAV_AUTOPILOT: 3 ArduPilot, 12 PX4)",
        ));
    }
    for key in [
        "vehicleType",
        "cruiseSpeed",
        "hoverSpeed",
        "globalPlanAltitudeMode",
    ] {
        if mission.get(key).is_some_and(|v| !v.is_number()) {
            return Err(plan_err(format!("mission.{key}"), "not a number"));
        }
    }
    Ok(())
}

/// Reads a QGC `.plan` (current and older `coordinate` item layouts), refusing with the field
/// named what QGroundControl would refuse.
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
    check_plan_header(&doc)?;
    let mission = doc
        .get("mission")
        .filter(|m| m.is_object())
        .ok_or_else(|| plan_err("mission", "missing or not an object"))?;
    check_mission_header(mission)?;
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
