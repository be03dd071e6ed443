//! The whole mission as real processes: `vigna demo` through its four phases with the figures
//! in `report.json`, and a vehicle lost in the middle of the in-field work.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod harness;

use std::time::Duration;

use harness::{Harness, alert_texts};
use nix::sys::signal::Signal;
use serde_json::Value;

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no figure {key} in {v}"))
}

/// Every `ID.key` figure of a section, by vehicle id prefix.
fn per_vehicle<'a>(section: &'a Value, prefix: &str, key: &str) -> Vec<(&'a str, f64)> {
    section
        .as_object()
        .unwrap()
        .iter()
        .filter_map(|(k, v)| {
            let (id, name) = k.split_once('.')?;
            (id.starts_with(prefix) && name == key).then(|| (id, v.as_f64().unwrap()))
        })
        .collect()
}

#[test]
fn the_demo_runs_every_phase_within_the_targets() {
    let dir = tempfile::tempdir().unwrap();
    let port = vigna_coordinator_free_port();
    harness::run_demo(dir.path(), &format!("tcp/127.0.0.1:{port}"), &[]);
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let survey = &report["survey"];
    assert_eq!(survey["state"], "done", "{survey}");
    assert!(num(survey, "captures") >= 50.0, "{survey}");
    assert!((num(survey, "agl_m") - 150.0).abs() <= 10.0, "{survey}");
    assert!(num(survey, "speed_max_mps") <= 15.0, "{survey}");
    // the paper's ±10 % for every state under 1 m/s turbulence, no actuator demand beyond its
    // band, and the 85 % front overlap (the demo's flight is seeded: it gives the same figures
    // every run; measured 6.5 %, 0 and 85.4 %)
    assert!(num(survey, "max_dev_altitude_pct") <= 10.0, "{survey}");
    assert!(num(survey, "max_dev_heading_pct") <= 10.0, "{survey}");
    assert!(num(survey, "max_dev_pct") <= 10.0, "{survey}");
    assert_eq!(num(survey, "constraint_violations"), 0.0, "{survey}");
    assert!(num(survey, "front_overlap_min_pct") >= 85.0, "{survey}");
    // side overlap as measured between the footprints of neighbouring transects: the 70 %
    // planned less the cross-track error and the roll of a body-fixed camera (measured 60.6 %)
    assert!(num(survey, "side_overlap_min_pct") >= 55.0, "{survey}");
    assert!(num(survey, "cross_track_max_m") <= 25.0, "{survey}");
    let map = &report["map"];
    assert_eq!(map["state"], "done", "{map}");
    assert_eq!(num(map, "rows_detected"), 16.0, "{map}");
    // the quality targets against the scenario's ground truth, on the paper's 1500
    // points per m² sampled inside the survey's image footprints
    assert_eq!(num(map, "rows_truth"), 16.0, "{map}");
    assert!(num(map, "cloud_footprints") >= 50.0, "{map}");
    assert!(num(map, "uncovered_fraction") < 0.01, "{map}");
    assert!(num(map, "centerline_rms_m") <= 0.10, "{map}");
    assert!(num(map, "length_err_max_m") <= 1.0, "{map}");
    assert!(num(map, "volume_err_pct").abs() <= 10.0, "{map}");
    assert!(num(map, "reduction_pct") >= 99.0, "{map}");
    // the paper's Figs. 14-15: the meshes over the cloud, the grid with its virtual obstacles
    for plot in ["map-rows.svg", "map-grid.svg"] {
        let svg = std::fs::read_to_string(dir.path().join("plots").join(plot)).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 10_000, "{plot}");
    }
    let alloc = &report["allocation"];
    assert_eq!(alloc["state"], "done", "{alloc}");
    assert_eq!(num(alloc, "tasks"), 15.0, "{alloc}");
    assert_eq!(num(alloc, "unassigned"), 0.0, "{alloc}");
    assert!(
        num(alloc, "makespan_s") >= num(alloc, "lower_bound_s"),
        "{alloc}"
    );
    // the default mission is heterogeneous: the fleet file's work list sprays some inter-rows
    // (UGV-only) and scouts the rest, and every pass went to a vehicle of a kind its requirement
    // allows that has the implement for its work
    assert_eq!(alloc["unassignable"], serde_json::json!([]), "{alloc}");
    let passes = alloc["passes"].as_array().unwrap();
    assert_eq!(passes.len(), 15, "{alloc}");
    let requirements: std::collections::BTreeSet<&str> = passes
        .iter()
        .map(|p| p["requirement"].as_str().unwrap())
        .collect();
    assert!(requirements.len() > 1, "{requirements:?}");
    let vehicles = report["fleet"]["vehicles"].as_array().unwrap();
    for p in passes {
        let id = p["vehicle"].as_str().unwrap_or_else(|| panic!("{p}"));
        let v = vehicles.iter().find(|v| v["id"] == id).unwrap();
        let kind = v["kind"].as_str().unwrap();
        let kind_ok = match p["requirement"].as_str().unwrap() {
            "ugv_only" => kind == "ugv4ws",
            "uav_only" => kind == "quadrotor",
            "either" => kind == "ugv4ws" || kind == "quadrotor",
            _ => false,
        };
        assert!(kind_ok, "{p} went to {v}");
        let caps = v["capabilities"].as_array().unwrap();
        assert!(caps.contains(&p["work"]), "{p} went to {v}");
    }
    assert!(passes.iter().any(|p| p["work"] == "spraying"), "{alloc}");
    assert!(passes.iter().any(|p| p["work"] == "scouting"), "{alloc}");
    let field = &report["in_field"];
    assert_eq!(field["state"], "done", "{field}");
    assert_eq!(num(field, "passes_done"), 15.0, "{field}");
    // measured against the scenario's ground truth (every sortie had one: the count of
    // sorties measured against it is at least one per vehicle), not the map the agents plan on
    for kind in ["ugv", "quad"] {
        let v = per_vehicle(field, kind, "truth_available");
        assert_eq!(v.len(), 2, "truth_available: {field}");
        assert!(v.iter().all(|(_, x)| *x == 1.0), "truth_available: {v:?}");
    }
    for key in ["collisions_truth", "collisions_map", "turning_area_exits"] {
        let v = per_vehicle(field, "ugv", key);
        assert_eq!(v.len(), 2, "{key}: {field}");
        assert!(v.iter().all(|(_, x)| *x == 0.0), "{key}: {v:?}");
    }
    // the targets, on the true slopes (measured 0.038 m max, 0.029 m RMS)
    for (id, cte) in per_vehicle(field, "ugv", "cte_max_m") {
        assert!(cte <= 0.15, "{id} cross-track {cte}");
    }
    for (id, cte) in per_vehicle(field, "ugv", "cte_rms_m") {
        assert!(cte <= 0.05, "{id} cross-track RMS {cte}");
    }
    // the plant felt Barolo's cross slopes (a creep the steering law holds the rows against)
    for (id, s) in per_vehicle(field, "ugv", "slip_lateral_max_mps") {
        assert!(s > 0.01 && s < 0.2, "{id} lateral slip {s} m/s");
    }
    // the wheels were never asked for more speed than they have (the steering is, in the
    // turns planned at the smallest turning radius: `steer_angle_limited_steps`)
    for (id, n) in per_vehicle(field, "ugv", "wheel_speed_limited_steps") {
        assert_eq!(n, 0.0, "{id}");
    }
    // in the case study's turbulence (about 1 m/s with gusts) the quadrotors never asked for
    // all the thrust or torque they have, and their rotors gave what was asked
    for key in [
        "mpc_failures",
        "thrust_at_limit_steps",
        "torque_at_limit_steps",
        "rotor_saturation_steps",
        "thrust_shortfall_steps",
        "torque_shortfall_steps",
    ] {
        let v = per_vehicle(field, "quad", key);
        assert_eq!(v.len(), 2, "{key}: {field}");
        assert!(v.iter().all(|(_, x)| *x == 0.0), "{key}: {v:?}");
    }
    for (id, landed) in per_vehicle(field, "quad", "landed") {
        assert_eq!(landed, 1.0, "{id} did not land");
    }
    for (id, dev) in per_vehicle(field, "quad", "dev_max_pct") {
        assert!(dev <= 10.0, "{id} deviation {dev} %");
    }
    // height above the true ground in the rows, clearance to the true canopy (measured
    // 0.11 m and 0.93 m; against the map's terrain the height error is 0.014 m)
    for (id, e) in per_vehicle(field, "quad", "agl_err_max_m") {
        assert!(e <= 0.3, "{id} AGL error {e} m over the true ground");
    }
    for (id, c) in per_vehicle(field, "quad", "row_clearance_min_m") {
        assert!(c >= 0.9, "{id} came within {c} m of the true canopy");
    }
    for (id, w) in per_vehicle(field, "quad", "wind_max_mps") {
        assert!(w > 1.0, "{id} flew in still air ({w} m/s)");
    }
    // the same figures by vehicle in the `ugv` and `quadrotor` sections
    for (section, id) in [
        ("ugv", "ugv-1"),
        ("ugv", "ugv-2"),
        ("quadrotor", "quad-1"),
        ("quadrotor", "quad-2"),
    ] {
        let v = &report[section][id];
        assert!(v["passes_done"].as_f64().is_some(), "{section}.{id}: {v}");
    }
    for id in ["quad-1", "quad-2"] {
        let c = num(&report["quadrotor"][id], "row_clearance_min_m");
        assert!(c > 0.3, "{id} came within {c} m of a row");
    }
}

fn vigna_coordinator_free_port() -> u16 {
    vigna_cli::supervisor::free_port().expect("free port")
}

#[test]
fn a_lost_ugv_s_passes_go_to_the_others_and_the_mission_ends() {
    let fleet = [
        ("ugv-1", "ugv4ws"),
        ("ugv-2", "ugv4ws"),
        ("quad-1", "quadrotor"),
    ];
    let mut h = Harness::fleet_with(&fleet, 60.0, &["--time-scale", "20"]);
    // wait until ugv-1 has reported part of a pass, then kill it
    let ugv1_midway = |s: &Value| -> Option<String> {
        s["tasks"].as_array()?.iter().find_map(|t| {
            let p = t["progress"].as_f64()?;
            (t["agent"] == "ugv-1" && t["state"] == "running" && (0.2..0.8).contains(&p))
                .then(|| t["task"].as_str().map(str::to_owned))?
        })
    };
    let (s, _) = h.wait_until(
        "ugv-1 is midway along a pass",
        Duration::from_secs(120),
        |s| ugv1_midway(s).is_some(),
    );
    let midway = ugv1_midway(&s).unwrap();
    h.group
        .get_mut("ugv-1")
        .unwrap()
        .signal(Signal::SIGKILL)
        .unwrap();
    let (s, _) = h.wait_until("the mission ends", Duration::from_secs(400), |s| {
        s["mission"]["finished"] == true
    });
    let phases = s["mission"]["phases"].as_array().unwrap();
    let field = phases.iter().find(|p| p["phase"] == "in-field").unwrap();
    assert_eq!(field["state"], "done", "{field}");
    let f = &field["figures"];
    assert!(num(f, "reassigned") >= 1.0, "{f}");
    assert_eq!(num(f, "passes_done"), num(f, "passes"), "{f}");
    let alerts = alert_texts(&s);
    assert!(
        alerts.iter().any(|t| t.contains("ugv-1 lost")),
        "{alerts:?}"
    );
    assert!(
        alerts.iter().any(|t| t.contains("of ugv-1 reassigned")),
        "{alerts:?}"
    );
    let tasks = s["tasks"].as_array().unwrap();
    assert!(
        tasks.iter().any(|t| t["reassignments"].as_u64() >= Some(1)),
        "{tasks:?}"
    );
    assert!(tasks.iter().all(|t| t["state"] == "done"), "{tasks:?}");
    // the pass it was killed on went on from its last reported progress, not from the row end
    let cut = tasks.iter().find(|t| t["task"] == midway.as_str()).unwrap();
    assert!(
        cut["note"]
            .as_str()
            .is_some_and(|n| n.starts_with("handed on at")),
        "{cut}"
    );
    assert!(num(f, "faults.tasks_resumed") >= 1.0, "{f}");
    assert!(num(f, "faults.resumed_skipped_m") > 0.0, "{f}");
}
