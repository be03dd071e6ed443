//! Mission items as MAVLink carries them: `vigna_survey::mission::MissionItem` (the items our
//! planners write and the QGC files hold) to MISSION_ITEM_INT and back.
//!
//! MISSION_ITEM_INT carries positions as integers: degrees × 10⁷ in the global frames, metres ×
//! 10⁴ in the local ones (MAVLink's `MISSION_ITEM_INT` field notes), the raw value in
//! `MAV_FRAME_MISSION` (where x and y are the command's parameters 5 and 6). A missing parameter
//! (`null` in a `.plan`) is sent as NaN, which MAVLink reads as "use the default"; a missing x/y
//! as 0.

use mavlink::dialects::ardupilotmega::{MISSION_ITEM_INT_DATA, MavCmd, MavFrame};
use num_traits::{FromPrimitive, ToPrimitive};
use thiserror::Error;
use vigna_survey::mission::MissionItem;

/// What makes an item impossible to send.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ItemError {
    #[error("item {seq}: frame {frame} is not a MAVLink MAV_FRAME")]
    UnknownFrame { seq: usize, frame: u8 },
    #[error("item {seq}: command {command} is not a MAVLink MAV_CMD")]
    UnknownCommand { seq: usize, command: u16 },
    #[error("item {seq}: {what} = {value} is outside what MISSION_ITEM_INT can carry")]
    OutOfRange {
        seq: usize,
        what: &'static str,
        value: f64,
    },
    #[error("a mission of {0} items is longer than MAVLink's 65535")]
    TooLong(usize),
}

/// How a frame scales x and y into MISSION_ITEM_INT's integers.
fn xy_scale(frame: u8) -> Option<f64> {
    match frame {
        // GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT,
        // GLOBAL_TERRAIN_ALT_INT
        0 | 3 | 5 | 6 | 10 | 11 => Some(1e7),
        // LOCAL_NED, LOCAL_ENU, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED, BODY_FRD, LOCAL_FRD,
        // LOCAL_FLU
        1 | 4 | 7 | 8 | 9 | 12 | 20 | 21 => Some(1e4),
        // MISSION: x and y are plain parameters
        2 => Some(1.0),
        _ => None,
    }
}

/// Whether `frame` holds latitude and longitude.
fn is_global(frame: u8) -> bool {
    matches!(frame, 0 | 3 | 5 | 6 | 10 | 11)
}

/// `items` as MISSION_ITEM_INT messages to `target` (system, component), numbered from 0 in
/// the order given; the first is marked current when none is.
pub fn to_item_ints(
    items: &[MissionItem],
    target: (u8, u8),
) -> Result<Vec<MISSION_ITEM_INT_DATA>, ItemError> {
    if items.len() > usize::from(u16::MAX) {
        return Err(ItemError::TooLong(items.len()));
    }
    let any_current = items.iter().any(|i| i.current);
    items
        .iter()
        .enumerate()
        .map(|(seq, it)| {
            let mut m = to_item_int(it, seq, target)?;
            if !any_current && seq == 0 {
                m.current = 1;
            }
            Ok(m)
        })
        .collect()
}

fn to_item_int(
    it: &MissionItem,
    seq: usize,
    target: (u8, u8),
) -> Result<MISSION_ITEM_INT_DATA, ItemError> {
    let frame = MavFrame::from_u8(it.frame).ok_or(ItemError::UnknownFrame {
        seq,
        frame: it.frame,
    })?;
    let command = MavCmd::from_u16(it.command).ok_or(ItemError::UnknownCommand {
        seq,
        command: it.command,
    })?;
    let scale = xy_scale(it.frame).ok_or(ItemError::UnknownFrame {
        seq,
        frame: it.frame,
    })?;
    let global = is_global(it.frame);
    let int = |what: &'static str, v: Option<f64>, limit: f64| -> Result<i32, ItemError> {
        let v = v.unwrap_or(0.0);
        let scaled = (v * scale).round();
        if !v.is_finite()
            || v.abs() > limit
            || !(f64::from(i32::MIN)..=f64::from(i32::MAX)).contains(&scaled)
        {
            return Err(ItemError::OutOfRange {
                seq,
                what,
                value: v,
            });
        }
        Ok(scaled as i32)
    };
    let (lx, ly) = if global {
        (90.0, 180.0)
    } else {
        (f64::MAX, f64::MAX)
    };
    let p = |k: usize| it.params[k].map_or(f32::NAN, |v| v as f32);
    Ok(MISSION_ITEM_INT_DATA {
        param1: p(0),
        param2: p(1),
        param3: p(2),
        param4: p(3),
        x: int("x", it.x, lx)?,
        y: int("y", it.y, ly)?,
        z: it.z.map_or(f32::NAN, |v| v as f32),
        seq: seq as u16,
        command,
        target_system: target.0,
        target_component: target.1,
        frame,
        current: u8::from(it.current),
        autocontinue: u8::from(it.autocontinue),
    })
}

/// A received MISSION_ITEM_INT as a mission item (NaN parameters and z read as missing).
pub fn from_item_int(m: &MISSION_ITEM_INT_DATA) -> MissionItem {
    let frame = m.frame.to_u8().unwrap_or(u8::MAX);
    let scale = xy_scale(frame).unwrap_or(1.0);
    let opt = |v: f32| (!v.is_nan()).then_some(f64::from(v));
    MissionItem {
        seq: u32::from(m.seq),
        current: m.current != 0,
        frame,
        command: m.command.to_u16().unwrap_or(u16::MAX),
        params: [opt(m.param1), opt(m.param2), opt(m.param3), opt(m.param4)],
        x: Some(f64::from(m.x) / scale),
        y: Some(f64::from(m.y) / scale),
        z: opt(m.z),
        autocontinue: m.autocontinue != 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_survey::mission::{parse_qgc_plan, parse_wpl};

    const MP_WPL: &str =
        include_str!("../../../coordinator/survey/data/missions/qgc_MissionPlanner.waypoints.txt");
    const TERRAIN_PLAN: &str =
        include_str!("../../../coordinator/survey/data/missions/qgc_TerrainTest-ArduPlane.plan");

    fn same(a: Option<f64>, b: Option<f64>, tol: f64) -> bool {
        match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() <= tol,
            (None, None) => true,
            _ => false,
        }
    }

    /// Every item of QGC's own test missions survives the integer message within the
    /// quantisation (1e-7 degree, f32 parameters).
    #[test]
    fn qgc_missions_survive_mission_item_int() {
        for m in [
            parse_wpl(MP_WPL).expect("wpl"),
            parse_qgc_plan(TERRAIN_PLAN).expect("plan"),
        ] {
            let seq = m.sequence();
            let ints = to_item_ints(&seq, (1, 1)).expect("ints");
            assert_eq!(ints.len(), seq.len());
            for (k, (a, m)) in seq.iter().zip(&ints).enumerate() {
                let b = from_item_int(m);
                assert_eq!(usize::from(m.seq), k);
                assert_eq!((a.frame, a.command), (b.frame, b.command), "item {k}");
                assert!(same(a.x.or(Some(0.0)), b.x, 1e-7), "item {k}: {a:?} {b:?}");
                assert!(same(a.y.or(Some(0.0)), b.y, 1e-7), "item {k}");
                assert!(
                    same(a.z, b.z, 1e-3 * (1.0 + a.z.unwrap_or(0.0).abs())),
                    "item {k}"
                );
                for j in 0..4 {
                    let tol = 1e-6 * (1.0 + a.params[j].unwrap_or(0.0).abs());
                    assert!(same(a.params[j], b.params[j], tol), "item {k} param {j}");
                }
            }
        }
    }

    #[test]
    fn what_cannot_be_sent_is_an_error_naming_the_item() {
        let ok = MissionItem::new(3, 16, [0.0; 4], 44.6, 7.9, 30.0);
        let mut bad_frame = ok.clone();
        bad_frame.frame = 200;
        let mut bad_cmd = ok.clone();
        bad_cmd.command = 65000;
        let mut bad_lat = ok.clone();
        bad_lat.x = Some(95.0);
        let mut nan = ok.clone();
        nan.y = Some(f64::NAN);
        let e = |items: Vec<MissionItem>| to_item_ints(&items, (1, 1)).expect_err("refused");
        assert_eq!(
            e(vec![ok.clone(), bad_frame]),
            ItemError::UnknownFrame { seq: 1, frame: 200 }
        );
        assert!(matches!(
            e(vec![bad_cmd]),
            ItemError::UnknownCommand { seq: 0, .. }
        ));
        assert!(matches!(
            e(vec![ok.clone(), ok.clone(), bad_lat]),
            ItemError::OutOfRange {
                seq: 2,
                what: "x",
                ..
            }
        ));
        assert!(matches!(
            e(vec![nan]),
            ItemError::OutOfRange { what: "y", .. }
        ));
        // a local frame carries metres × 1e4: 300 km is out of an i32's reach
        let far = MissionItem::new(1, 16, [0.0; 4], 300_000.0, 0.0, 0.0);
        assert!(matches!(e(vec![far]), ItemError::OutOfRange { .. }));
    }
}
