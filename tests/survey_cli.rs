//! `vigna survey plan` and `vigna mission show` as a user runs them.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may panic on setup failures

mod harness;

use std::process::Command;
use std::time::Duration;

use harness::{VIGNA, run_with_timeout};

fn vigna(args: &[&str]) -> std::process::Output {
    run_with_timeout(Command::new(VIGNA).args(args), Duration::from_secs(30))
}

fn shared(path: &str) -> String {
    format!(
        "{}/coordinator/survey/data/{path}",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn barolo_plan_reproduces_the_papers_figures() {
    let dir = tempfile::tempdir().unwrap();
    let wpl = dir.path().join("barolo.waypoints");
    let plan = dir.path().join("barolo.plan");
    let out = vigna(&[
        "survey",
        "plan",
        "--agl",
        "150",
        "--out",
        wpl.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let num = |k: &str| {
        f[k].as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {f}"))
    };
    // 150 m above ground gives a GSD near 0.10 m/px, and 85 % front overlap at 1 Hz allows 15 m/s.
    assert!((num("gsd_m") - 0.104).abs() < 0.002, "{f}");
    assert!((num("speed_max_mps") - 15.0).abs() < 0.01, "{f}");
    assert!(
        num("waypoints") > num("waypoints_before_densify"),
        "densification added nothing: {f}"
    );
    assert!(num("agl_error_max_m") <= num("agl_tolerance_m"), "{f}");
    // And the reverse: GSD 0.10 m/px needs about 144–150 m.
    let out = vigna(&[
        "survey",
        "plan",
        "--gsd",
        "0.10",
        "--out",
        wpl.to_str().unwrap(),
        "--json",
    ]);
    let f: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let agl = f["agl_m"].as_f64().unwrap();
    assert!((140.0..=152.0).contains(&agl), "{agl}");

    // Our own files read back with `mission show`.
    for file in [&wpl, &plan] {
        let out = vigna(&["mission", "show", file.to_str().unwrap(), "--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let commands: Vec<u64> = v["summary"]["commands"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["value"].as_u64().unwrap())
            .collect();
        for needed in [16, 22, 178, 206] {
            assert!(
                commands.contains(&needed),
                "command {needed} missing from {}: {v}",
                file.display()
            );
        }
    }
    let text = std::fs::read_to_string(&wpl).unwrap();
    assert!(
        text.starts_with("QGC WPL 110\n"),
        "{}",
        &text[..40.min(text.len())]
    );
}

#[test]
fn real_mission_files_show() {
    for (file, items) in [
        ("missions/qgc_MissionPlanner.waypoints.txt", 15),
        ("missions/qgc_TerrainTest-ArduPlane.plan", 0),
        ("missions/qgc_SectionTest.plan", 0),
    ] {
        let out = vigna(&["mission", "show", &shared(file), "--json"]);
        assert!(
            out.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let n = v["summary"]["items"].as_u64().unwrap();
        if items > 0 {
            assert_eq!(n, items, "{file}");
        } else {
            assert!(n > 0, "{file}");
        }
    }
}

#[test]
fn bad_survey_input_is_one_line_and_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("x.waypoints");
    let out_s = out_file.to_str().unwrap();
    let bad_header = dir.path().join("bad.waypoints");
    std::fs::write(
        &bad_header,
        "QGC WPL 999\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n",
    )
    .unwrap();
    let short = dir.path().join("short.waypoints");
    std::fs::write(
        &short,
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\t0\n",
    )
    .unwrap();
    let open_ring = dir.path().join("open.geojson");
    std::fs::write(
        &open_ring,
        r#"{"type":"Polygon","coordinates":[[[7.92,44.61],[7.93,44.61],[7.93,44.62]]]}"#,
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["survey", "plan", "--overlap", "100", "--out", out_s],
            "overlap",
        ),
        (
            vec!["survey", "plan", "--gsd", "0.001", "--out", out_s],
            "0.001",
        ),
        (
            vec![
                "survey",
                "plan",
                "--boundary",
                open_ring.to_str().unwrap(),
                "--out",
                out_s,
            ],
            "open.geojson",
        ),
        (vec!["mission", "show", bad_header.to_str().unwrap()], "999"),
        (vec!["mission", "show", short.to_str().unwrap()], "line 3"),
    ];
    for (args, needle) in cases {
        let out = vigna(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert_eq!(
            err.lines().filter(|l| !l.trim().is_empty()).count(),
            1,
            "{args:?}: {err}"
        );
        assert!(
            err.contains(needle) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
}
