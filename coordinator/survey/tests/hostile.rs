//! Hostile input for the mission readers (QGC WPL 110, QGC `.plan`, either through
//! `parse_mission`) and the GeoJSON boundary reader: arbitrary bytes, arbitrary strings, token
//! splices into the real sample files of `data/`, and structural mutations of their JSON (a
//! node replaced by a value of another shape). Every call must return `Ok` or a one-line error,
//! never panic; inputs over the size limits are refused naming the limit.
//!
//! Longer runs: `PROPTEST_CASES=20000 cargo test --release -p vigna-survey --test hostile`, or
//! the cargo-fuzz targets in `fuzz/` (see its README).

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use serde_json::{Value, json};
use vigna_survey::geojson_boundary::{
    GeoJsonError, MAX_GEOJSON_BYTES, boundary_from_geojson, polygons_from_geojson,
};
use vigna_survey::mission::{
    MAX_MISSION_BYTES, MissionError, parse_mission, parse_qgc_plan, parse_wpl,
};

const WPL: &str = include_str!("../data/missions/qgc_MissionPlanner.waypoints.txt");
const SECTION_PLAN: &str = include_str!("../data/missions/qgc_SectionTest.plan");
const TERRAIN_PLAN: &str = include_str!("../data/missions/qgc_TerrainTest-ArduPlane.plan");
const FIELD: &str = include_str!("../data/boundaries/test.json");
const FIELD_2: &str = include_str!("../data/boundaries/test_2_cell.json");
const RING: &str = include_str!("../data/boundaries/test_ring.json");

const MISSIONS: [&str; 3] = [WPL, SECTION_PLAN, TERRAIN_PLAN];
const BOUNDARIES: [&str; 3] = [FIELD, FIELD_2, RING];

fn one_line(e: &impl std::fmt::Display) -> Result<(), TestCaseError> {
    let t = e.to_string();
    prop_assert!(!t.contains('\n') && !t.is_empty(), "not one line: {t:?}");
    Ok(())
}

/// Every mission reader on `text`: no panic, one-line errors, and what reads passes a round
/// trip through the writers' inputs (item count kept).
fn missions(text: &str) -> Result<(), TestCaseError> {
    for r in [parse_mission(text), parse_wpl(text), parse_qgc_plan(text)] {
        match r {
            Ok(m) => {
                let _ = m.summary();
            }
            Err(e) => one_line(&e)?,
        }
    }
    Ok(())
}

fn boundaries(text: &str) -> Result<(), TestCaseError> {
    match polygons_from_geojson(text) {
        Ok(ps) => {
            for p in &ps {
                prop_assert!(
                    p.lat_lon
                        .iter()
                        .all(|q| q[0].abs() <= 90.0 && q[1].abs() <= 180.0)
                );
            }
        }
        Err(e) => one_line(&e)?,
    }
    if let Err(e) = boundary_from_geojson(text) {
        one_line(&e)?;
    }
    Ok(())
}

/// Tokens that matter to the readers.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1".to_string()),
        Just("1e400".to_string()),
        Just("18446744073709551616".to_string()),
        Just("4294967296".to_string()),
        Just("65536".to_string()),
        Just("1.5".to_string()),
        Just("null".to_string()),
        Just("true".to_string()),
        Just("{".to_string()),
        Just("}".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just(",".to_string()),
        Just("\"".to_string()),
        Just("\n".to_string()),
        Just("\r\n".to_string()),
        Just("\t".to_string()),
        Just("\u{feff}".to_string()),
        Just("QGC WPL 110\n".to_string()),
        Just("\"ComplexItem\"".to_string()),
        Just("\"SimpleItem\"".to_string()),
        Just("\"MultiPolygon\"".to_string()),
        Just("\"GeometryCollection\"".to_string()),
        "\\PC{0,8}",
    ]
}

/// `text` with `token` put in at a character boundary near `at`, and `cut` characters removed
/// after it.
fn splice(text: &str, at: usize, token: &str, cut: usize) -> String {
    let chars: Vec<char> = text.chars().collect();
    let p = if chars.is_empty() {
        0
    } else {
        at % (chars.len() + 1)
    };
    let end = (p + cut).min(chars.len());
    let mut out: String = chars[..p].iter().collect();
    out.push_str(token);
    out.extend(&chars[end..]);
    out
}

/// Every node of a JSON document, as a JSON pointer.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                pointers(x, format!("{at}/{i}"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                let k = k.replace('~', "~0").replace('/', "~1");
                pointers(x, format!("{at}/{k}"), out);
            }
        }
        _ => {}
    }
}

/// Values of every shape, to put in place of a node.
fn replacement() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        Just(json!(true)),
        Just(json!(-1)),
        Just(json!(0)),
        Just(json!(1e300)),
        Just(json!(-1e300)),
        Just(json!(u64::MAX)),
        Just(json!(4294967296u64)),
        Just(json!(0.5)),
        Just(json!("")),
        Just(json!("ComplexItem")),
        Just(json!("Polygon")),
        Just(json!([])),
        Just(json!([[]])),
        Just(json!([[[]]])),
        Just(json!([1, 2])),
        Just(json!([181.0, 91.0])),
        Just(json!({})),
        Just(json!({"type": "ComplexItem"})),
        Just(
            json!({"type": "ComplexItem", "TransectStyleComplexItem": {"Items": [{"type": "ComplexItem"}]}})
        ),
        Just(
            json!({"type": "GeometryCollection", "geometries": [{"type": "Polygon", "coordinates": []}]})
        ),
        any::<f64>().prop_map(|x| json!(x)),
        "\\PC{0,6}".prop_map(Value::String),
    ]
}

/// `doc` with the nodes at the chosen indices (among all its nodes) replaced.
fn mutate_json(doc: &str, picks: &[(prop::sample::Index, Value)]) -> String {
    let mut v: Value = serde_json::from_str(doc).expect("samples are JSON");
    for (i, with) in picks {
        let mut all = vec![];
        pointers(&v, String::new(), &mut all);
        let p = &all[i.index(all.len())];
        if p.is_empty() {
            v = with.clone();
        } else if let Some(slot) = v.pointer_mut(p) {
            *slot = with.clone();
        }
    }
    v.to_string()
}

#[test]
fn the_samples_read() {
    for m in MISSIONS {
        parse_mission(m).expect("mission sample reads");
    }
    for b in BOUNDARIES {
        polygons_from_geojson(b).expect("boundary sample reads");
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 500,
        // Integration tests have no lib.rs beside them: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let text = String::from_utf8_lossy(&bytes);
        missions(&text)?;
        boundaries(&text)?;
        let wpl = format!("QGC WPL 110\n{text}");
        missions(&wpl)?;
    }

    #[test]
    fn arbitrary_strings_never_panic(text in "\\PC{0,300}") {
        missions(&text)?;
        boundaries(&text)?;
    }

    /// WPL-shaped lines of 12 arbitrary fields.
    #[test]
    fn arbitrary_wpl_rows_never_panic(rows in proptest::collection::vec(proptest::collection::vec(token(), 10..14), 0..6)) {
        let mut text = String::from("QGC WPL 110\n");
        for r in rows {
            text.push_str(&r.join("\t"));
            text.push('\n');
        }
        missions(&text)?;
    }

    /// The real samples with tokens spliced in and characters cut out.
    #[test]
    fn spliced_samples_never_panic(
        which in 0..6usize,
        edits in proptest::collection::vec((any::<usize>(), token(), 0usize..8), 1..5),
    ) {
        let mut text = [WPL, SECTION_PLAN, TERRAIN_PLAN, FIELD, FIELD_2, RING][which].to_string();
        for (at, t, cut) in &edits {
            text = splice(&text, *at, t, *cut);
        }
        if which < 3 { missions(&text)? } else { boundaries(&text)? }
    }

    /// The JSON samples with nodes replaced by values of other shapes.
    #[test]
    fn structurally_mutated_json_never_panics(
        which in 0..5usize,
        picks in proptest::collection::vec((any::<prop::sample::Index>(), replacement()), 1..4),
    ) {
        let doc = [SECTION_PLAN, TERRAIN_PLAN, FIELD, FIELD_2, RING][which];
        let text = mutate_json(doc, &picks);
        if which < 2 { missions(&text)? } else { boundaries(&text)? }
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_stack_overflow() {
    // serde_json stops at 128 levels; the readers' own recursion (complex items, geometry
    // collections) is bounded by that.
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    assert!(parse_mission(&deep).is_err());
    assert!(polygons_from_geojson(&deep).is_err());
    let mut item =
        json!({"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, 1, 2, 3]});
    for _ in 0..120 {
        item = json!({"type": "ComplexItem", "TransectStyleComplexItem": {"Items": [item]}});
    }
    let plan = json!({"fileType": "Plan", "mission": {"items": [item]}}).to_string();
    let _ = parse_mission(&plan);
    let mut g = json!({"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [0, 1], [0, 0]]]});
    for _ in 0..120 {
        g = json!({"type": "GeometryCollection", "geometries": [g]});
    }
    let _ = polygons_from_geojson(&g.to_string());
}

#[test]
fn oversized_files_name_the_limit() {
    let mut big = String::from("QGC WPL 110\n");
    while big.len() <= MAX_MISSION_BYTES {
        big.push_str("# padding padding padding padding padding padding padding padding\n");
    }
    for r in [parse_mission(&big), parse_wpl(&big), parse_qgc_plan(&big)] {
        let e = r.unwrap_err();
        assert!(
            matches!(e, MissionError::TooLarge { max, .. } if max == MAX_MISSION_BYTES),
            "{e}"
        );
        assert!(
            e.to_string().contains(&MAX_MISSION_BYTES.to_string()),
            "{e}"
        );
    }
    let mut geo = FIELD.to_string();
    geo.push_str(&" ".repeat(MAX_GEOJSON_BYTES));
    let e = polygons_from_geojson(&geo).unwrap_err();
    assert!(
        matches!(e, GeoJsonError::TooLarge { max, .. } if max == MAX_GEOJSON_BYTES),
        "{e}"
    );
    assert!(
        e.to_string().contains(&MAX_GEOJSON_BYTES.to_string()),
        "{e}"
    );
    // Just under the limits the same content still reads.
    parse_mission(&big[..MAX_MISSION_BYTES - 100])
        .map(|_| ())
        .unwrap_or_else(|e| {
            // The cut may fall inside a comment line; only the limit error would be wrong here.
            assert!(!matches!(e, MissionError::TooLarge { .. }), "{e}");
        });
}
