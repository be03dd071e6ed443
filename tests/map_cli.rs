//! `vigna map build`, `vigna map show` and `vigna bench map-fetch` as a user runs them: a
//! photogrammetric cloud of the Barolo parcel written as an XYZ file, with the parcel's boundary
//! as GeoJSON.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may panic on setup failures

mod harness;

use std::io::Write as _;
use std::process::Command;
use std::time::Duration;

use harness::{VIGNA, run_with_timeout};
use serde_json::Value;
use vigna_domain::{Enu, Scenario};

fn vigna(args: &[&str]) -> std::process::Output {
    run_with_timeout(Command::new(VIGNA).args(args), Duration::from_secs(120))
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_cloud_file_becomes_a_map_file_with_the_parcels_rows() {
    let dir = tempfile::tempdir().unwrap();
    let s = Scenario::barolo();
    let sim = vigna_mapping::SimConfig {
        density_per_m2: 40.0,
        seed: 3,
        ..Default::default()
    };
    let cloud = vigna_mapping::simulate_cloud(&s, &[], &sim).unwrap();
    let xyz = dir.path().join("barolo.xyz");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&xyz).unwrap());
    let off = cloud.offset();
    for p in cloud.points() {
        let w = |k: usize| f64::from(p[k]) + off[k];
        writeln!(f, "{:.3} {:.3} {:.3}", w(0), w(1), w(2)).unwrap();
    }
    drop(f);
    let ring: Vec<String> = s
        .boundary
        .iter()
        .chain(s.boundary.first())
        .map(|p| {
            let g = s.frame.to_geo(Enu::new(p[0], p[1], 0.0));
            format!("[{:.9}, {:.9}]", g.lon_deg, g.lat_deg)
        })
        .collect();
    let geojson = dir.path().join("parcel.geojson");
    std::fs::write(
        &geojson,
        format!(
            r#"{{"type": "Feature", "properties": {{}}, "geometry": {{"type": "Polygon", "coordinates": [[{}]]}}}}"#,
            ring.join(", ")
        ),
    )
    .unwrap();
    let o = s.spec.origin;
    let origin = format!("{},{},{}", o.lat_deg, o.lon_deg, o.alt_m);
    let map = dir.path().join("barolo.vmap");
    let svg = dir.path().join("barolo.svg");
    let out = vigna(&[
        "map",
        "build",
        "--cloud",
        xyz.to_str().unwrap(),
        "--boundary",
        geojson.to_str().unwrap(),
        "--origin",
        &origin,
        "--out",
        map.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let fig: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(fig["rows_detected"], 16, "{fig:#}");
    assert_eq!(fig["input_points"].as_u64(), Some(cloud.len() as u64));
    assert!(fig["reduction_pct"].as_f64().unwrap() > 50.0, "{fig:#}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    assert!(svg.with_extension("grid.svg").exists());
    let out = vigna(&["map", "show", map.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["rows"], 16, "{summary:#}");
    let spacing = summary["row_spacing_m"]["mean"].as_f64().unwrap();
    assert!((spacing - 2.5).abs() < 0.1, "{summary:#}");
    assert!(
        summary["turning_areas"].as_u64().unwrap() >= 2,
        "{summary:#}"
    );
    assert!((summary["origin"]["lat"].as_f64().unwrap() - o.lat_deg).abs() < 1e-9);
    // the plain summary is one screen of text
    let out = vigna(&["map", "show", map.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("16 rows"));
}

#[test]
fn bad_map_inputs_get_one_line_and_a_failure() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.vmap");
    std::fs::write(&junk, b"not a map at all").unwrap();
    let out_map = dir.path().join("out.vmap");
    let missing = dir.path().join("missing.las");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["map", "show", junk.to_str().unwrap()],
            "not a vigna map file",
        ),
        (
            vec![
                "map",
                "build",
                "--cloud",
                missing.to_str().unwrap(),
                "--out",
                out_map.to_str().unwrap(),
            ],
            "missing.las",
        ),
        (
            vec![
                "map",
                "build",
                "--cloud",
                junk.to_str().unwrap(),
                "--origin",
                "95,7",
                "--out",
                out_map.to_str().unwrap(),
            ],
            "--origin",
        ),
    ];
    for (args, says) in cases {
        let out = vigna(&args);
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!out_map.exists());
}

/// The distribution benchmark's figures (small: 3 agents, one round, a sparse cloud); no
/// timing bound, only that every agent got the map and checked it.
#[test]
fn the_map_fetch_benchmark_prints_its_figures() {
    let out = vigna(&[
        "bench",
        "map-fetch",
        "--agents",
        "3",
        "--rounds",
        "1",
        "--density",
        "20",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["map_version"], 2, "{v}");
    assert!(v["map_bytes"].as_u64().unwrap() > 10_000, "{v}");
    assert_eq!(v["each_agent_verified_in_a_round"]["n"], 3, "{v}");
    assert_eq!(v["all_agents_verified"]["n"], 1, "{v}");
    assert_eq!(v["one_agent_alone_verified"]["n"], 1, "{v}");
    assert!(
        v["breakdown"]["hash_of_received_bytes_us"]
            .as_f64()
            .unwrap()
            > 0.0,
        "{v}"
    );
}
