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

/// The survey as a user flies it: `vigna survey plan` writes the mission, `vigna mission upload`
/// sends it to a vehicle, here pymavlink's MAVLink behind
/// `agents/mavlink/tests/peers/mission_vehicle.py` on a loopback port, which receives every item
/// as the file has it. pymavlink is part of what the tests need (`tests/run.sh` installs it).
#[test]
fn a_planned_survey_uploads_to_a_mavlink_vehicle_item_for_item() {
    let dir = tempfile::tempdir().unwrap();
    let wpl = dir.path().join("barolo.waypoints");
    let out = vigna(&["survey", "plan", "--out", wpl.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (mut peer, to, received) = start_mission_vehicle(dir.path(), &[]);
    let up = vigna(&["mission", "upload", wpl.to_str().unwrap(), "--to", &to]);
    let status = peer.wait().unwrap();
    assert!(
        up.status.success(),
        "{}",
        String::from_utf8_lossy(&up.stderr)
    );
    assert!(status.success());
    let report: serde_json::Value = serde_json::from_slice(&up.stdout).unwrap();
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&received).unwrap()).unwrap();
    let shown = vigna(&["mission", "show", wpl.to_str().unwrap(), "--json"]);
    let file: serde_json::Value = serde_json::from_slice(&shown.stdout).unwrap();
    let items = file["items"].as_array().unwrap();
    let recv = got["items"].as_array().unwrap();
    assert_eq!(report["items"].as_u64(), Some(items.len() as u64));
    assert_eq!(recv.len(), items.len());
    for (k, (a, b)) in items.iter().zip(recv).enumerate() {
        assert_eq!(a["command"], b["command"], "item {k}");
        assert_eq!(a["frame"], b["frame"], "item {k}");
        let lat = b["x"].as_f64().unwrap() / 1e7;
        assert!(
            (lat - a["x"].as_f64().unwrap_or(0.0)).abs() < 1e-7,
            "item {k}"
        );
        let z = b["z"].as_f64().unwrap();
        assert!((z - a["z"].as_f64().unwrap()).abs() < 1e-3, "item {k}");
    }
    // nobody at the address: a one-line error and a non-zero exit
    let port = free_udp_port();
    let to = format!("udpout:127.0.0.1:{port}");
    let args = [
        wpl.to_str().unwrap(),
        "--to",
        &to,
        "--timeout-ms",
        "100",
        "--retries",
        "1",
    ];
    let silent = vigna(&[&["mission", "upload"][..], &args].concat());
    assert!(!silent.status.success());
    let err = String::from_utf8_lossy(&silent.stderr);
    assert!(err.contains("no answer from the vehicle"), "{err}");
}

/// `agents/mavlink/tests/peers/mission_vehicle.py` (pymavlink) on a free loopback port with
/// `extra` arguments: the process, its address for us, the file it writes what it received to.
fn start_mission_vehicle(
    dir: &std::path::Path,
    extra: &[&str],
) -> (std::process::Child, String, std::path::PathBuf) {
    let port = free_udp_port();
    let received = dir.join("received.json");
    let script = format!(
        "{}/agents/mavlink/tests/peers/mission_vehicle.py",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut peer = Command::new("python3")
        .arg(script)
        .args(["--listen", &format!("udpin:127.0.0.1:{port}")])
        .args(["--out", received.to_str().unwrap()])
        .args(extra)
        .env("MAVLINK20", "1")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 with pymavlink (tests/run.sh installs it)");
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(peer.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    assert_eq!(line.trim(), "ready", "the pymavlink vehicle did not start");
    (peer, format!("udpout:127.0.0.1:{port}"), received)
}

/// `vigna mission fly` on the pymavlink vehicle: the planned survey flown to its last item
/// (exit 0), and a return the vehicle starts by itself reported as a failsafe (exit non-zero,
/// one line).
#[test]
fn a_planned_survey_is_flown_in_mission_mode_and_a_failsafe_fails_the_command() {
    let dir = tempfile::tempdir().unwrap();
    let wpl = dir.path().join("barolo.waypoints");
    let out = vigna(&["survey", "plan", "--out", wpl.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (mut peer, to, _) = start_mission_vehicle(dir.path(), &["--fly-step", "0.02"]);
    let flown = vigna(&["mission", "fly", wpl.to_str().unwrap(), "--to", &to]);
    let _ = peer.kill();
    let _ = peer.wait();
    assert!(
        flown.status.success(),
        "{}",
        String::from_utf8_lossy(&flown.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&flown.stdout).unwrap();
    let items = r["items"].as_u64().unwrap();
    assert_eq!(r["completed"], true);
    assert_eq!(
        r["items_reached"].as_array().unwrap().len() as u64,
        items - 1
    );
    let (mut peer, to, _) =
        start_mission_vehicle(dir.path(), &["--fly-step", "0.02", "--rtl-at", "3"]);
    let rtl = vigna(&["mission", "fly", wpl.to_str().unwrap(), "--to", &to]);
    let _ = peer.kill();
    let _ = peer.wait();
    assert!(!rtl.status.success());
    let err = String::from_utf8_lossy(&rtl.stderr);
    assert!(
        err.contains("failsafe: the autopilot entered ReturnToLaunch"),
        "{err}"
    );
}

/// A UDP port on loopback nobody holds now.
fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}
