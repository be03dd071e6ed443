//! A vineyard of the user's own: `vigna demo --cloud FILE --boundary FILE.geojson --origin ...`
//! runs the mission on a point cloud and a boundary it has never seen (not the built-in parcel):
//! the map is built from the file, the survey is not flown, and the vehicles work the rows found.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod harness;

use std::io::Write;
use std::path::Path;

use serde_json::Value;
use vigna_domain::geodesy::{Enu, GeoPoint, LocalFrame};
use vigna_domain::scenario::{RowLayout, Scenario, ScenarioSpec};
use vigna_domain::terrain::SyntheticTerrainSpec;

/// A vineyard somewhere else: 8 rows of 90 m at 30° from east on a gentle slope, in a
/// 120 m × 80 m parcel (long enough rows that the allocation gives the slow UGV some). Its cloud is written as XYZ text (east, north of the origin; heights above
/// sea level) and its boundary as GeoJSON; returns the origin as `LAT,LON,ALT`.
fn write_field(dir: &Path) -> String {
    let origin = GeoPoint::new(45.2, 8.1, 250.0);
    let frame = LocalFrame::new(origin);
    let corners = [[-60.0, -40.0], [60.0, -40.0], [60.0, 40.0], [-60.0, 40.0]];
    let lat_lon: Vec<[f64; 2]> = corners
        .iter()
        .map(|&[e, n]| {
            let g = frame.to_geo(Enu::new(e, n, 0.0));
            [g.lat_deg, g.lon_deg]
        })
        .collect();
    let spec = ScenarioSpec {
        name: "somewhere-else".into(),
        origin,
        boundary: lat_lon.clone(),
        terrain: SyntheticTerrainSpec {
            base_m: 250.0,
            slope_east: 0.06,
            slope_north: -0.04,
            bumps: 0,
            ..SyntheticTerrainSpec::default()
        },
        rows: RowLayout {
            count: 8,
            length_m: 90.0,
            direction_deg: 30.0,
            center: [0.0, 0.0],
            ..RowLayout::default()
        },
        home: [-55.0, -35.0],
    };
    let truth = Scenario::build(spec).unwrap();
    let sim = vigna_mapping::SimConfig {
        density_per_m2: 60.0,
        seed: 5,
        ..Default::default()
    };
    let cloud = vigna_mapping::simulate_cloud(&truth, &[], &sim).unwrap();
    let mut f = std::io::BufWriter::new(std::fs::File::create(dir.join("mine.xyz")).unwrap());
    for w in (0..cloud.len()).filter_map(|i| cloud.world(i)) {
        writeln!(f, "{:.3} {:.3} {:.3}", w[0], w[1], w[2]).unwrap();
    }
    drop(f);
    let ring: Vec<String> = lat_lon
        .iter()
        .chain(lat_lon.first())
        .map(|[lat, lon]| format!("[{lon:.9}, {lat:.9}]"))
        .collect();
    std::fs::write(
        dir.join("mine.geojson"),
        format!(
            r#"{{"type": "Feature", "properties": {{"name": "mine"}}, "geometry": {{"type": "Polygon", "coordinates": [[{}]]}}}}"#,
            ring.join(", ")
        ),
    )
    .unwrap();
    format!("{},{},{}", origin.lat_deg, origin.lon_deg, origin.alt_m)
}

#[test]
fn the_demo_runs_the_mission_on_a_cloud_and_boundary_of_the_users_own() {
    let dir = tempfile::tempdir().unwrap();
    let origin = write_field(dir.path());
    // a fixed-wing is in the fleet but the survey is not flown: the cloud is its product
    let fleet = dir.path().join("fleet.toml");
    std::fs::write(
        &fleet,
        harness::fleet_toml_with_map(
            "mine",
            &[
                ("uav-1", "fixed-wing"),
                ("ugv-1", "ugv4ws"),
                ("quad-1", "quadrotor"),
            ],
            2000,
            150.0,
        ),
    )
    .unwrap();
    let port = vigna_cli::supervisor::free_port().unwrap();
    let cloud = dir.path().join("mine.xyz");
    let boundary = dir.path().join("mine.geojson");
    let out = dir.path().join("out");
    harness::run_demo(
        &out,
        &format!("tcp/127.0.0.1:{port}"),
        &[
            "--fleet-file",
            fleet.to_str().unwrap(),
            "--cloud",
            cloud.to_str().unwrap(),
            "--boundary",
            boundary.to_str().unwrap(),
            "--origin",
            &origin,
        ],
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["scenario"]["name"], "mine", "{}", report["scenario"]);
    assert!(
        report["scenario"]["cloud"]
            .as_str()
            .unwrap()
            .ends_with("mine.xyz")
    );
    let survey = &report["survey"];
    assert_eq!(survey["state"], "not-run", "{survey}");
    assert!(survey["reason"].as_str().unwrap().contains("mine.xyz"));
    let map = &report["map"];
    assert_eq!(map["state"], "done", "{map}");
    assert_eq!(map["rows_detected"], 8.0, "{map}");
    assert!(
        (map["row_spacing_m"].as_f64().unwrap() - 2.5).abs() < 0.1,
        "{map}"
    );
    assert!(
        (map["row_direction_deg"].as_f64().unwrap() - 30.0).abs() < 1.0,
        "{map}"
    );
    // no ground truth to compare with: no such figures rather than made-up ones
    assert!(map.get("rows_truth").is_none() && map.get("centerline_rms_m").is_none());
    let in_field = &report["in_field"];
    assert_eq!(in_field["state"], "done", "{in_field}");
    // 8 rows: at least their 7 inter-rows shared out, none left over
    let alloc = &report["allocation"];
    assert!(alloc["tasks"].as_f64().unwrap() >= 7.0, "{alloc}");
    assert_eq!(alloc["unassigned"], 0.0, "{alloc}");
    for (section, id) in [("ugv", "ugv-1"), ("quadrotor", "quad-1")] {
        let v = &report[section][id];
        assert!(
            v["passes_done"].as_f64().is_some_and(|p| p >= 1.0),
            "{section} {id}: {v}; allocation {}",
            report["allocation"]
        );
    }
    let quad = &report["quadrotor"]["quad-1"];
    assert!(quad["agl_err_max_m"].as_f64().unwrap() < 0.3, "{quad}");
    // the agents worked in the field's frame: its scenario was handed to them
    let handed = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(handed.contains("count = 0"), "{handed}");
}

#[test]
fn a_field_with_a_missing_cloud_or_a_bad_origin_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let origin = write_field(dir.path());
    let boundary = dir.path().join("mine.geojson");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(harness::VIGNA)
            .args(["demo", "--http", "off", "--out"])
            .arg(dir.path().join("out"))
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).trim().to_string()
    };
    let gone = dir.path().join("gone.laz");
    let e = run(&[
        "--cloud",
        gone.to_str().unwrap(),
        "--boundary",
        boundary.to_str().unwrap(),
        "--origin",
        &origin,
    ]);
    assert!(e.contains("gone.laz") && e.lines().count() == 1, "{e}");
    let cloud = dir.path().join("mine.xyz");
    let e = run(&[
        "--cloud",
        cloud.to_str().unwrap(),
        "--boundary",
        boundary.to_str().unwrap(),
        "--origin",
        "95,8",
    ]);
    assert!(e.contains("--origin") && e.lines().count() == 1, "{e}");
    // --cloud alone: clap names what is missing
    let e = run(&["--cloud", cloud.to_str().unwrap()]);
    assert!(e.contains("--boundary"), "{e}");
}
