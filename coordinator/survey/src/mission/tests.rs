use super::*;
use crate::plan::{SurveyRequest, barolo_boundary, barolo_hill, plan_survey};
use proptest::prelude::*;
use serde_json::Value;

const MP_WPL: &str = include_str!("../../data/missions/qgc_MissionPlanner.waypoints.txt");
const SECTION_PLAN: &str = include_str!("../../data/missions/qgc_SectionTest.plan");
const TERRAIN_PLAN: &str = include_str!("../../data/missions/qgc_TerrainTest-ArduPlane.plan");

/// Equirectangular ENU → geodetic about the Barolo origin; altitude passes through (AMSL).
pub(crate) fn barolo_to_geo(e: f64, n: f64, alt: f64) -> (f64, f64, f64) {
    let lat0: f64 = 44.61535;
    let lon0: f64 = 7.9253;
    let m_lat = 111_132.954 - 559.822 * (2.0 * lat0.to_radians()).cos();
    let m_lon = 111_412.84 * lat0.to_radians().cos();
    (lat0 + n / m_lat, lon0 + e / m_lon, alt)
}

pub(crate) fn barolo_mission(frame: AltitudeFrame, end: MissionEnd) -> Mission {
    let b = barolo_boundary();
    let hill = barolo_hill;
    let plan = plan_survey(&SurveyRequest::new(&b, &hill)).expect("plan");
    let home = [-64.0, -30.0];
    let mut opts = MissionOptions::new(home, barolo_hill(home[0], home[1]));
    opts.altitude_frame = frame;
    opts.end = end;
    mission_from_plan(&plan, &opts, &barolo_to_geo).expect("mission")
}

fn close(a: Option<f64>, b: Option<f64>, tol: f64) -> bool {
    match (a, b) {
        (Some(x), Some(y)) => (x - y).abs() <= tol,
        (None, None) => true,
        _ => false,
    }
}

fn assert_items_close(a: &[MissionItem], b: &[MissionItem], latlon_tol: f64, tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(
            (x.seq, x.current, x.frame, x.command, x.autocontinue),
            (y.seq, y.current, y.frame, y.command, y.autocontinue),
            "{x:?} vs {y:?}"
        );
        for k in 0..4 {
            assert!(
                close(x.params[k], y.params[k], tol),
                "param{} {x:?} vs {y:?}",
                k + 1
            );
        }
        assert!(
            close(x.x, y.x, latlon_tol) && close(x.y, y.y, latlon_tol),
            "{x:?} vs {y:?}"
        );
        assert!(close(x.z, y.z, tol), "{x:?} vs {y:?}");
    }
}

#[test]
fn mission_planner_file_imports() {
    assert!(
        MP_WPL.contains("\r\n"),
        "the copy keeps its CRLF line endings"
    );
    let m = parse_wpl(MP_WPL).expect("parse");
    assert_eq!(m.items.len(), 15);
    let h = m.home.expect("home");
    assert!((h[0] - 40.122269).abs() < 1e-9 && (h[1] + 105.170967).abs() < 1e-9);
    assert!((h[2] - 1543.08).abs() < 0.01);
    assert!(m.items[0].current);
    assert_eq!(m.items[7].command, 177);
    assert_eq!(m.items[7].params[1], Some(-1.0));
    assert_eq!(m.items[14].command, 21);
    let s = m.summary();
    assert_eq!(s.items, 15);
    let wp = s.commands.iter().find(|c| c.value == 16).expect("16");
    assert_eq!((wp.name.as_str(), wp.count), ("MAV_CMD_NAV_WAYPOINT", 9));
    let rel = s.frames.iter().find(|c| c.value == 3).expect("frame 3");
    assert_eq!(
        (rel.name.as_str(), rel.count),
        ("MAV_FRAME_GLOBAL_RELATIVE_ALT", 14)
    );
    assert_eq!(s.commands.iter().map(|c| c.count).sum::<usize>(), 15);
    let text = s.to_string();
    assert!(text.contains("MAV_CMD_DO_JUMP"), "{text}");
    let line = m.items[8].to_string();
    assert!(
        line.contains("NAV_LOITER_TURNS") && line.contains("GLOBAL_RELATIVE_ALT"),
        "{line}"
    );
    assert!(
        line.contains("40.1204830") && line.contains("100.00"),
        "{line}"
    );
    // The plan view drops the home row.
    assert_eq!(m.plan_items().len(), 14);
    assert_eq!(m.plan_items()[0].seq, 1);
}

#[test]
fn section_test_plan_imports_the_older_layout() {
    let m = parse_qgc_plan(SECTION_PLAN).expect("parse");
    assert_eq!(m.format, MissionFormat::QgcPlan);
    assert_eq!(m.items.len(), 5);
    assert_eq!(m.firmware_type, Some(12));
    assert_eq!(m.vehicle_type, Some(2));
    let h = m.home.expect("home");
    assert!((h[0] - 47.633389756176875).abs() < 1e-12);
    let first = &m.items[0];
    assert_eq!((first.command, first.frame), (22, 3));
    assert_eq!(first.x, Some(47.63311996));
    assert_eq!(first.z, Some(20.0));
    assert_eq!(first.params[3], None);
    assert_eq!(m.items[3].command, 205);
    // The sequence has the home first: 6 items.
    let seq = m.sequence();
    assert_eq!(seq.len(), 6);
    assert_eq!((seq[0].command, seq[0].frame, seq[1].seq), (16, 0, 1));
}

#[test]
fn terrain_test_plan_imports_with_nulls() {
    let m = parse_qgc_plan(TERRAIN_PLAN).expect("parse");
    assert_eq!(m.items.len(), 10);
    assert_eq!(m.firmware_type, Some(3));
    assert_eq!(m.vehicle_type, Some(1));
    assert_eq!(m.cruise_speed_mps, Some(15.0));
    let frames: Vec<u8> = m.items.iter().map(|i| i.frame).collect();
    assert_eq!(frames, vec![3, 3, 0, 0, 10, 3, 2, 3, 3, 3]);
    // Item 4 (loiter turns) has a null altitude.
    assert_eq!(m.items[3].command, 18);
    assert_eq!(m.items[3].z, None);
    assert_eq!(
        m.items[3].params,
        [Some(2.0), Some(0.0), Some(250.0), Some(1.0)]
    );
    let s = m.summary();
    let terrain = s.frames.iter().find(|f| f.value == 10).expect("frame 10");
    assert_eq!(terrain.name, "MAV_FRAME_GLOBAL_TERRAIN_ALT");
    assert_eq!(
        s.commands
            .iter()
            .find(|c| c.value == 31)
            .map(|c| c.name.as_str()),
        Some("MAV_CMD_NAV_LOITER_TO_ALT")
    );
}

#[test]
fn real_files_survive_our_writers() {
    // WPL → WPL: same items at the printed precision.
    let m = parse_wpl(MP_WPL).expect("parse");
    let again = parse_wpl(&to_wpl(&m).expect("wpl")).expect("reparse");
    assert_items_close(&m.items, &again.items, 1e-8, 1e-6);
    // .plan → .plan keeps the nulls exactly.
    let t = parse_qgc_plan(TERRAIN_PLAN).expect("parse");
    let t2 = parse_qgc_plan(&to_qgc_plan(&t).expect("write")).expect("reparse");
    assert_items_close(&t.items, &t2.items, 1e-12, 1e-12);
    assert_eq!(t.items[3].z, None);
    assert_eq!(t2.items[3].z, None);
    assert_eq!(t.home, t2.home);
    // .plan → WPL gives home + items; nulls become 0.
    let w = parse_wpl(&to_wpl(&t).expect("wpl")).expect("wpl");
    assert_eq!(w.items.len(), 11);
    assert_eq!(w.items[4].z, Some(0.0));
    assert_eq!(w.home, t.home);
}

#[test]
fn survey_mission_round_trips_through_both_formats() {
    for (frame, end) in [
        (AltitudeFrame::Terrain, MissionEnd::ReturnToLaunch),
        (
            AltitudeFrame::Amsl,
            MissionEnd::Land {
                east: -60.0,
                north: -35.0,
            },
        ),
    ] {
        let m = barolo_mission(frame, end);
        let wpl = to_wpl(&m).expect("wpl");
        assert!(wpl.starts_with("QGC WPL 110\n"));
        assert!(!wpl.contains('\r'));
        for line in wpl.lines().skip(1) {
            let f: Vec<&str> = line.split('\t').collect();
            assert_eq!(f.len(), 12, "{line}");
            // At least 7 decimals on lat/lon.
            assert!(
                f[8].split('.').nth(1).is_some_and(|d| d.len() >= 7),
                "{line}"
            );
        }
        let back = parse_wpl(&wpl).expect("wpl");
        assert_items_close(&m.items, &back.items, 1e-8, 1e-6);
        let (bh, mh) = (back.home.expect("home"), m.home.expect("home"));
        assert!(
            (bh[0] - mh[0]).abs() < 1e-8
                && (bh[1] - mh[1]).abs() < 1e-8
                && (bh[2] - mh[2]).abs() < 1e-6
        );

        let plan = to_qgc_plan(&m).expect("plan");
        let v: Value = serde_json::from_str(&plan).expect("json");
        assert_eq!(v["mission"]["firmwareType"], 3);
        assert_eq!(v["mission"]["vehicleType"], 1);
        assert!(
            v["mission"]["cruiseSpeed"]
                .as_f64()
                .is_some_and(|s| s > 0.0 && s <= 15.0)
        );
        assert_eq!(v["geoFence"]["polygons"].as_array().map(Vec::len), Some(0));
        assert_eq!(v["geoFence"]["circles"].as_array().map(Vec::len), Some(0));
        assert_eq!(v["rallyPoints"]["points"].as_array().map(Vec::len), Some(0));
        assert_eq!(v["mission"]["items"][0]["doJumpId"], 1);
        let p = parse_qgc_plan(&plan).expect("reparse");
        assert_eq!(p.items.len(), m.items.len() - 1);
        // Same upload sequence (JSON prints the shortest round-trip digits; serde_json's
        // default parser may be off by one unit in the last place).
        assert_items_close(&p.sequence(), &m.sequence(), 1e-12, 1e-12);
    }
}

#[test]
fn survey_mission_has_the_expected_structure() {
    let m = barolo_mission(AltitudeFrame::Terrain, MissionEnd::ReturnToLaunch);
    let cmds: Vec<u16> = m.items.iter().map(|i| i.command).collect();
    assert_eq!(&cmds[..4], &[16, 22, 178, 206]);
    assert_eq!(&cmds[cmds.len() - 2..], &[206, 20]);
    let n_wp = cmds.iter().filter(|&&c| c == 16).count() - 1;
    let b = barolo_boundary();
    let hill = barolo_hill;
    let plan = plan_survey(&SurveyRequest::new(&b, &hill)).expect("plan");
    assert_eq!(n_wp, plan.figures.waypoints);
    assert_eq!(m.items[0].frame, 0);
    assert!(
        m.items[4..4 + n_wp]
            .iter()
            .all(|i| i.frame == 10 && i.z == Some(plan.figures.agl_m))
    );
    assert_eq!(m.items[3].params[0], Some(plan.figures.trigger_distance_m));
    assert_eq!(m.items[2].params[1], Some(plan.cruise_speed_mps));
    let amsl = barolo_mission(
        AltitudeFrame::Amsl,
        MissionEnd::Land {
            east: 0.0,
            north: 0.0,
        },
    );
    let w = &amsl.items[4];
    assert_eq!(w.frame, 0);
    assert!((w.z.unwrap_or(0.0) - plan.waypoints[0].alt_amsl_m).abs() < 1e-9);
    assert_eq!(
        amsl.items.last().map(|i| (i.command, i.frame)),
        Some((21, 3))
    );
}

#[test]
fn malformed_wpl_gives_line_numbers() {
    assert_eq!(parse_wpl(""), Err(MissionError::Empty));
    let e = parse_wpl("QGC WPL 100\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n").expect_err("header");
    assert_eq!(
        e.to_string(),
        "line 1: wrong header \"QGC WPL 100\", expected \"QGC WPL 110\""
    );
    let text = "QGC WPL 110\r\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\r\n\r\n# comment\r\n1\t0\t3\t16\t0\t0\t0\t1\t2\t3\t1\r\n";
    assert_eq!(
        parse_wpl(text),
        Err(MissionError::FieldCount { line: 5, found: 11 })
    );
    let text =
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\t0\t0\t0\tabc\t2\t3\t1\n";
    let e = parse_wpl(text).expect_err("number");
    assert!(
        matches!(
            e,
            MissionError::Field {
                line: 3,
                field: "x/lat",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().starts_with("line 3:"), "{e}");
    let text = "QGC WPL 110\n0\t2\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n";
    assert!(matches!(
        parse_wpl(text),
        Err(MissionError::Field {
            line: 2,
            field: "current",
            ..
        })
    ));
    let text = "QGC WPL 110\n0\t0\t0\t70000\t0\t0\t0\t0\t1\t2\t3\t1\n";
    assert!(matches!(
        parse_wpl(text),
        Err(MissionError::Field {
            line: 2,
            field: "command",
            ..
        })
    ));
    // nan reads as a missing value; comments, blank lines, spaces are fine.
    let text = "QGC WPL 110\n# a comment\n\n0 1 0 16 0 0 0 nan 1.5 2.5 3.5 1\n";
    let m = parse_wpl(text).expect("ok");
    assert_eq!(m.items[0].params[3], None);
    assert_eq!(m.home, Some([1.5, 2.5, 3.5]));
}

#[test]
fn malformed_plan_is_named() {
    let e = parse_qgc_plan("{\n \"fileType\": \"Plan\",\n \"mission\": [1,\n}").expect_err("json");
    assert!(matches!(e, MissionError::Json { line: 4, .. }), "{e}");
    assert!(e.to_string().starts_with("line 4"), "{e}");
    let e = parse_qgc_plan("{\"fileType\": \"Mission\"}").expect_err("type");
    assert!(e.to_string().contains("fileType"), "{e}");
    let e = parse_qgc_plan("{\"fileType\": \"Plan\", \"groundStation\": \"t\", \"version\": 1, \"geoFence\": {}, \"rallyPoints\": {}, \"mission\": {\"version\": 2, \"firmwareType\": 3, \"plannedHomePosition\": [1, 2, 3], \"items\": [{\"type\": \"SimpleItem\", \"command\": 16, \"frame\": 3, \"autoContinue\": true, \"params\": [0, 0, 0]}]}}")
        .expect_err("params");
    assert!(e.to_string().contains("mission.items[0].params"), "{e}");
    let e = parse_qgc_plan("{\"fileType\": \"Plan\", \"groundStation\": \"t\", \"version\": 1, \"geoFence\": {}, \"rallyPoints\": {}, \"mission\": {\"version\": 2, \"firmwareType\": 3, \"plannedHomePosition\": [1, 2, 3], \"items\": [{\"type\": \"SimpleItem\", \"frame\": 3, \"params\": []}]}}")
        .expect_err("command");
    assert!(
        e.to_string().contains("mission.items[0].command: missing"),
        "{e}"
    );
    let e = parse_qgc_plan("{\"fileType\": \"Plan\", \"groundStation\": \"t\", \"version\": 1, \"geoFence\": {}, \"rallyPoints\": {}, \"mission\": {\"version\": 2, \"firmwareType\": 3, \"plannedHomePosition\": [1, 2, 3], \"items\": [{\"type\": \"ComplexItem\", \"complexItemType\": \"StructureScan\"}]}}")
        .expect_err("complex");
    assert!(e.to_string().contains("StructureScan"), "{e}");
    assert_eq!(parse_qgc_plan("  "), Err(MissionError::Empty));
}

/// What QGroundControl refuses when it opens a `.plan` (`JsonHelper::validateExternalQGCJsonFile`,
/// `PlanMasterController::loadFromFile`, `MissionController::_loadJsonMissionFileV2`,
/// `MissionItem::load`) is refused here too, with the field named; one field at a time is
/// broken in a real QGroundControl file.
#[test]
fn a_plan_qgroundcontrol_would_refuse_is_refused_with_its_field() {
    let good: Value = serde_json::from_str(TERRAIN_PLAN).expect("json");
    assert!(parse_qgc_plan(TERRAIN_PLAN).is_ok());
    let broken = |edit: &dyn Fn(&mut Value)| {
        let mut v = good.clone();
        edit(&mut v);
        parse_qgc_plan(&v.to_string())
            .expect_err("refused")
            .to_string()
    };
    type Edit<'a> = &'a dyn Fn(&mut Value);
    let cases: [(&str, Edit); 12] = [
        ("fileType", &|v| v["fileType"] = "Mission".into()),
        ("groundStation", &|v| {
            v.as_object_mut().map(|o| o.remove("groundStation"));
        }),
        ("version", &|v| v["version"] = 2.into()),
        ("version", &|v| v["version"] = "1".into()),
        ("mission.version", &|v| v["mission"]["version"] = 1.into()),
        ("mission.version", &|v| {
            v["mission"].as_object_mut().map(|o| o.remove("version"));
        }),
        ("geoFence", &|v| {
            v.as_object_mut().map(|o| o.remove("geoFence"));
        }),
        ("rallyPoints", &|v| v["rallyPoints"] = Value::Null),
        ("mission.firmwareType", &|v| {
            v["mission"]
                .as_object_mut()
                .map(|o| o.remove("firmwareType"));
        }),
        ("mission.plannedHomePosition", &|v| {
            v["mission"]
                .as_object_mut()
                .map(|o| o.remove("plannedHomePosition"));
        }),
        ("mission.cruiseSpeed", &|v| {
            v["mission"]["cruiseSpeed"] = "fast".into()
        }),
        ("mission.items[0].autoContinue", &|v| {
            v["mission"]["items"][0]
                .as_object_mut()
                .map(|o| o.remove("autoContinue"));
        }),
    ];
    for (field, edit) in cases {
        let e = broken(edit);
        assert!(e.contains(field), "{field}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn complex_survey_items_are_flattened() {
    let text = r#"{"fileType": "Plan", "groundStation": "t", "version": 1, "geoFence": {}, "rallyPoints": {},
      "mission": {"version": 2, "firmwareType": 3, "plannedHomePosition": [1, 2, 3], "items": [
        {"type": "ComplexItem", "complexItemType": "survey", "version": 5,
         "TransectStyleComplexItem": {"Items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true,
             "params": [0, 0, 0, null, 10.5, 20.5, 50]},
            {"type": "SimpleItem", "command": 206, "frame": 2, "autoContinue": true,
             "params": [25, 0, 1, 0, 0, 0, 0]}]}},
        {"type": "SimpleItem", "command": 20, "frame": 2, "autoContinue": true,
         "params": [0, 0, 0, 0, 0, 0, 0]}]}}"#;
    let m = parse_mission(text).expect("parse");
    let cmds: Vec<u16> = m.items.iter().map(|i| i.command).collect();
    assert_eq!(cmds, vec![16, 206, 20]);
    assert_eq!(m.items[2].seq, 3);
}

#[test]
fn names_come_from_the_embedded_tables() {
    assert_eq!(command_table_len(), 171);
    assert_eq!(command_name(16), Some("MAV_CMD_NAV_WAYPOINT"));
    assert_eq!(command_name(206), Some("MAV_CMD_DO_SET_CAM_TRIGG_DIST"));
    assert_eq!(command_name(178), Some("MAV_CMD_DO_CHANGE_SPEED"));
    assert_eq!(command_name(9999), None);
    assert_eq!(frame_name(0), Some("MAV_FRAME_GLOBAL"));
    assert_eq!(frame_name(10), Some("MAV_FRAME_GLOBAL_TERRAIN_ALT"));
}

#[test]
fn conversion_rejects_bad_geodesy_and_options() {
    let b = barolo_boundary();
    let hill = barolo_hill;
    let plan = plan_survey(&SurveyRequest::new(&b, &hill)).expect("plan");
    let opts = MissionOptions::new([0.0, 0.0], 250.0);
    let bad = |_e: f64, _n: f64, _a: f64| (f64::NAN, 0.0, 0.0);
    assert!(matches!(
        mission_from_plan(&plan, &opts, &bad),
        Err(MissionError::Invalid(_))
    ));
    let mut o2 = opts;
    o2.speed_mps = Some(0.0);
    assert!(mission_from_plan(&plan, &o2, &barolo_to_geo).is_err());
    let no_home = Mission {
        home: None,
        ..parse_wpl("QGC WPL 110\n").expect("empty mission")
    };
    assert!(to_qgc_plan(&no_home).is_err());
    let plan_no_home = Mission {
        format: MissionFormat::QgcPlan,
        ..no_home
    };
    assert!(to_wpl(&plan_no_home).is_err());
}

/// Reads a WPL file with pymavlink's `mavwp.MAVWPLoader`: one row of 12 numbers per item.
/// pymavlink is part of what the tests need (`tests/run.sh` installs it): without it this fails.
fn pymavlink_rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import pymavlink"])
        .output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "pymavlink is not installed: run the tests with tests/run.sh, which installs it \
         (or: python3 -m pip install pymavlink)"
    );
    let script = "import sys\nfrom pymavlink import mavwp\nw = mavwp.MAVWPLoader()\nn = w.load(sys.argv[1])\nprint(n)\nfor i in range(w.count()):\n    p = w.wp(i)\n    print(p.seq, p.current, p.frame, p.command, repr(p.param1), repr(p.param2), repr(p.param3), repr(p.param4), repr(p.x), repr(p.y), repr(p.z), p.autocontinue)\n";
    let out = std::process::Command::new("python3")
        .args(["-c", script, path.to_str().unwrap_or_default()])
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "pymavlink failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let n: usize = lines
        .next()
        .and_then(|l| l.trim().parse().ok())
        .expect("count");
    let rows: Vec<Vec<f64>> = lines
        .map(|line| {
            line.split_whitespace()
                .map(|t| t.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), n);
    rows
}

fn assert_rows_match(rows: &[Vec<f64>], items: &[MissionItem]) {
    assert_eq!(rows.len(), items.len());
    for (f, it) in rows.iter().zip(items) {
        assert_eq!(f.len(), 12, "{f:?}");
        assert_eq!(f[0] as u32, it.seq);
        assert_eq!(f[1] != 0.0, it.current);
        assert_eq!(f[2] as u8, it.frame);
        assert_eq!(f[3] as u16, it.command);
        for k in 0..4 {
            assert!(
                (f[4 + k] - it.params[k].unwrap_or(0.0)).abs() < 1e-6,
                "{f:?}"
            );
        }
        assert!((f[8] - it.x.unwrap_or(0.0)).abs() < 1e-8, "{f:?}");
        assert!((f[9] - it.y.unwrap_or(0.0)).abs() < 1e-8, "{f:?}");
        assert!((f[10] - it.z.unwrap_or(0.0)).abs() < 1e-6, "{f:?}");
        assert_eq!(f[11] != 0.0, it.autocontinue);
    }
}

/// An independent reader: pymavlink's `mavwp.MAVWPLoader` re-reads the file we write and agrees
/// with our reader on the real Mission Planner file.
#[test]
fn pymavlink_reads_our_wpl() {
    let m = barolo_mission(
        AltitudeFrame::Amsl,
        MissionEnd::Land {
            east: -60.0,
            north: -35.0,
        },
    );
    let path = std::env::temp_dir().join(format!(
        "vigna-survey-pymavlink-{}.waypoints",
        std::process::id()
    ));
    std::fs::write(&path, to_wpl(&m).expect("wpl")).expect("write temp file");
    let rows = pymavlink_rows(&path);
    let _ = std::fs::remove_file(&path);
    assert_rows_match(&rows, &m.items);
    println!("pymavlink re-read our {} items", rows.len());

    let real = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/missions/qgc_MissionPlanner.waypoints.txt");
    let rows = pymavlink_rows(&real);
    let ours = parse_wpl(MP_WPL).expect("parse");
    assert_rows_match(&rows, &ours.items);
    println!(
        "pymavlink and our reader agree on {} items of the real file",
        rows.len()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Random items survive WPL at the printed precision and `.plan` exactly.
    #[test]
    fn random_items_round_trip(
        rows in proptest::collection::vec(
            (any::<bool>(), 0u8..12, 16u16..300, proptest::array::uniform4(proptest::option::of(-1e4f64..1e4)),
             -90.0f64..90.0, -180.0f64..180.0, proptest::option::of(-500.0f64..5000.0), any::<bool>()),
            1..20),
    ) {
        let mut items: Vec<MissionItem> = rows.iter().enumerate().map(|(i, r)| MissionItem {
            seq: i as u32, current: r.0, frame: r.1, command: r.2, params: r.3,
            x: Some(r.4), y: Some(r.5), z: r.6, autocontinue: r.7,
        }).collect();
        // Row 0 is home.
        items[0].command = 16;
        let m = Mission { format: MissionFormat::Wpl110, home: Some([items[0].x.unwrap_or(0.0), items[0].y.unwrap_or(0.0), items[0].z.unwrap_or(0.0)]), items, cruise_speed_mps: Some(12.0), hover_speed_mps: None, firmware_type: None, vehicle_type: None };
        let back = parse_wpl(&to_wpl(&m).expect("wpl")).expect("wpl");
        let zeroed: Vec<MissionItem> = m.items.iter().map(|it| MissionItem {
            params: it.params.map(|p| Some(p.unwrap_or(0.0))), z: Some(it.z.unwrap_or(0.0)), ..it.clone()
        }).collect();
        assert_items_close(&zeroed, &back.items, 5e-9, 5e-7);
        let p = parse_qgc_plan(&to_qgc_plan(&m).expect("plan")).expect("reparse");
        // A .plan has no `current` flag.
        let want: Vec<MissionItem> = m.plan_items().into_iter().map(|it| MissionItem { current: false, ..it }).collect();
        assert_items_close(&p.items, &want, 1e-12, 1e-9);
    }

    /// Arbitrary text never panics the readers.
    #[test]
    fn readers_never_panic(text in "(QGC WPL 110\n)?[0-9a-z \t.\n\r{}\\[\\]\":,-]{0,200}") {
        let _ = parse_mission(&text);
        let _ = parse_wpl(&text);
        let _ = parse_qgc_plan(&text);
    }
}
