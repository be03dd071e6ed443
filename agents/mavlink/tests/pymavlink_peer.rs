//! The mission upload against a vehicle no one here wrote the protocol side of: pymavlink's
//! MAVLink implementation, driven by `tests/peers/mission_vehicle.py`, over UDP on loopback.
//! pymavlink is part of what the tests need (`tests/run.sh` installs it): without it these fail.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use vigna_mavlink::command::{CommandConfig, CommandExchange};
use vigna_mavlink::dialect::MavCmd;
use vigna_mavlink::dialect::MavMissionResult;
use vigna_mavlink::items::to_item_ints;
use vigna_mavlink::link::{Link, LinkError, run_command, run_upload, watch};
use vigna_mavlink::monitor::{VehicleEvent, VehicleMonitor};
use vigna_mavlink::telemetry::FlightMode;
use vigna_mavlink::upload::{MissionUpload, UploadConfig, UploadError};
use vigna_survey::mission::{AltitudeFrame, MissionEnd, MissionOptions, mission_from_plan};
use vigna_survey::plan::{SurveyRequest, barolo_boundary, barolo_hill, plan_survey};

/// The peer process, killed when the test ends however it ends.
struct Peer(Child);
impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("addr").port()
}

/// Starts the pymavlink vehicle on a free loopback port; returns it, its address for us and
/// the file it writes.
fn start_peer(args: &[&str], dir: &std::path::Path) -> (Peer, String, std::path::PathBuf) {
    let out = dir.join("received.json");
    let out_arg = out.to_str().expect("utf-8 path").to_string();
    let mut all = vec!["--out", &out_arg];
    all.extend_from_slice(args);
    let (peer, address) = start_script("mission_vehicle.py", &all);
    (peer, address, out)
}

/// Starts `tests/peers/SCRIPT` on a free loopback port with `args`; returns it and its address.
fn start_script(script: &str, args: &[&str]) -> (Peer, String) {
    let probe = Command::new("python3")
        .args(["-c", "import pymavlink"])
        .output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "pymavlink is not installed: run the tests with tests/run.sh, which installs it \
         (or: python3 -m pip install pymavlink)"
    );
    let port = free_udp_port();
    let script = format!("{}/tests/peers/{script}", env!("CARGO_MANIFEST_DIR"));
    let mut child = Command::new("python3")
        .arg(script)
        .args(["--listen", &format!("udpin:127.0.0.1:{port}")])
        .args(args)
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("peer's first line");
    assert_eq!(line.trim(), "ready", "the peer did not start");
    (Peer(child), format!("udpout:127.0.0.1:{port}"))
}

fn wait_for_exit(peer: &mut Peer) {
    let t0 = Instant::now();
    loop {
        if let Some(st) = peer.0.try_wait().expect("wait") {
            assert!(st.success(), "the peer failed: {st}");
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the peer did not finish"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// vigna's own survey of the Barolo parcel as a mission: take-off, the terrain-following
/// grid, return.
fn barolo_survey_items() -> Vec<vigna_survey::mission::MissionItem> {
    let b = barolo_boundary();
    let plan = plan_survey(&SurveyRequest::new(&b, &barolo_hill)).expect("plan");
    let home = [-64.0, -30.0];
    let mut opts = MissionOptions::new(home, barolo_hill(home[0], home[1]));
    opts.altitude_frame = AltitudeFrame::Terrain;
    opts.end = MissionEnd::ReturnToLaunch;
    let to_geo = |e: f64, n: f64, a: f64| {
        let lat0: f64 = 44.61535;
        let m_lat = 111_132.954 - 559.822 * (2.0 * lat0.to_radians()).cos();
        let m_lon = 111_412.84 * lat0.to_radians().cos();
        (lat0 + n / m_lat, 7.9253 + e / m_lon, a)
    };
    mission_from_plan(&plan, &opts, &to_geo)
        .expect("mission")
        .sequence()
}

async fn upload_to(
    address: &str,
    items: &[vigna_survey::mission::MissionItem],
    cfg: UploadConfig,
) -> (
    Result<vigna_mavlink::upload::UploadReport, LinkError>,
    MissionUpload,
) {
    let link = Link::connect(address, (255, 190)).await.expect("connect");
    let mut rx = link.spawn_reader();
    let ints = to_item_ints(items, (1, 1)).expect("items");
    let mut upload = MissionUpload::new(ints, (1, 1), cfg);
    let t0 = Instant::now();
    let now = move || t0.elapsed().as_millis() as u64;
    let r = run_upload(&link, &mut rx, &mut upload, (1, 1), &now).await;
    (r, upload)
}

fn f(v: &serde_json::Value) -> Option<f64> {
    v.as_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymavlink_receives_the_survey_item_for_item() {
    let dir = tempfile::tempdir().expect("tmp");
    let (mut peer, address, out) = start_peer(&[], dir.path());
    let items = barolo_survey_items();
    assert!(items.len() > 15, "the survey has {} items", items.len());
    let (r, upload) = upload_to(&address, &items, UploadConfig::default()).await;
    let report = r.expect("accepted");
    wait_for_exit(&mut peer);
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("peer's file")).expect("json");
    assert_eq!(got["from"], serde_json::json!([255, 190]));
    let received = got["items"].as_array().expect("items");
    assert_eq!(received.len(), items.len());
    assert_eq!(report.items, items.len());
    for (k, (sent, r)) in upload.items().iter().zip(received).enumerate() {
        let mine = vigna_mavlink::items::from_item_int(sent);
        assert_eq!(r["seq"].as_u64(), Some(k as u64));
        assert_eq!(r["frame"].as_u64(), Some(u64::from(mine.frame)), "item {k}");
        assert_eq!(
            r["command"].as_u64(),
            Some(u64::from(mine.command)),
            "item {k}"
        );
        assert_eq!(r["x"].as_i64(), Some(i64::from(sent.x)), "item {k}");
        assert_eq!(r["y"].as_i64(), Some(i64::from(sent.y)), "item {k}");
        assert_eq!(
            f(&r["z"]).map(|z| z as f32),
            mine.z.map(|z| z as f32),
            "item {k}"
        );
        for j in 0..4 {
            let p = f(&r["params"][j]).map(|v| v as f32);
            assert_eq!(p, mine.params[j].map(|v| v as f32), "item {k} param {j}");
        }
        // and against what the planner wrote, within MISSION_ITEM_INT's 1e-7 degree
        let orig = &items[k];
        let lat = r["x"].as_f64().expect("x") / 1e7;
        assert!(
            (lat - orig.x.unwrap_or(0.0)).abs() <= 0.6e-7,
            "item {k}: {lat}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_ignored_count_is_sent_again_after_the_timeout() {
    let dir = tempfile::tempdir().expect("tmp");
    let (mut peer, address, out) = start_peer(&["--ignore-counts", "2"], dir.path());
    let items = barolo_survey_items();
    let cfg = UploadConfig {
        timeout_ms: 300,
        retries: 5,
    };
    let (r, _) = upload_to(&address, &items[..5], cfg).await;
    let report = r.expect("accepted at the third COUNT");
    assert!(report.resends >= 2, "{report:?}");
    wait_for_exit(&mut peer);
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("file")).expect("json");
    assert_eq!(got["counts_seen"].as_u64(), Some(3));
    assert_eq!(got["items"].as_array().map(Vec::len), Some(5));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refusal_comes_back_with_its_reason_and_silence_times_out() {
    let dir = tempfile::tempdir().expect("tmp");
    let (mut peer, address, _) = start_peer(&["--refuse", "MAV_MISSION_NO_SPACE"], dir.path());
    let items = barolo_survey_items();
    let (r, _) = upload_to(&address, &items, UploadConfig::default()).await;
    match r {
        Err(LinkError::Upload(UploadError::Refused(MavMissionResult::MAV_MISSION_NO_SPACE))) => {}
        other => panic!("expected a refusal, got {other:?}"),
    }
    wait_for_exit(&mut peer);
    // nobody listening on the port: the COUNT goes unanswered, is resent, and the upload fails
    let port = free_udp_port();
    let cfg = UploadConfig {
        timeout_ms: 100,
        retries: 3,
    };
    let (r, u) = upload_to(&format!("udpout:127.0.0.1:{port}"), &items, cfg).await;
    assert!(
        matches!(
            r,
            Err(LinkError::Upload(UploadError::TimedOut { retries: 3, .. }))
        ),
        "{r:?}"
    );
    assert!(u.outcome().is_some());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_armed_vehicle_s_failsafe_and_its_lost_link_are_events() {
    let (_peer, address) = start_script(
        "telemetry_vehicle.py",
        &["--rtl-after", "1.0", "--cut-after", "2.0"],
    );
    let link = Link::connect(&address, (255, 190)).await.expect("connect");
    let mut rx = link.spawn_reader();
    let t0 = Instant::now();
    let now = move || t0.elapsed().as_millis() as u64;
    let mut monitor = VehicleMonitor::new(3000);
    let mut arm = CommandExchange::new(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 1),
        CommandConfig::default(),
    );
    run_command(&link, &mut rx, &mut arm, &mut monitor, (1, 1), &now)
        .await
        .expect("the vehicle armed");
    let events = watch(&mut rx, &link, &mut monitor, (1, 1), &now, 10_000, |e| {
        matches!(e, VehicleEvent::Lost { .. })
    })
    .await;
    let t = &monitor.telemetry;
    assert_eq!(t.armed, Some(true), "{t:?}");
    assert_eq!(t.battery, Some(0.76));
    let p = t.position.expect("position");
    assert!((p.lat_deg - 44.61535).abs() < 1e-7 && (p.alt_rel_m - 30.0).abs() < 1e-9);
    assert_eq!(p.heading_deg, Some(90.0));
    let kinds: Vec<&VehicleEvent> = events.iter().map(|(_, e)| e).collect();
    assert!(
        kinds.contains(&&VehicleEvent::Failsafe {
            mode: FlightMode::ReturnToLaunch
        }),
        "{kinds:?}"
    );
    let lost = events
        .iter()
        .find_map(|(_, e)| match e {
            VehicleEvent::Lost { silent_ms } => Some(*silent_ms),
            _ => None,
        })
        .expect("the cut link was seen");
    // declared lost past the 3 s timeout, within one 50 ms watch period (slack for a loaded CI)
    assert!(
        (3000..3600).contains(&lost),
        "lost after {lost} ms of silence"
    );
    assert!(!monitor.is_present());
}

/// Mission mode against the pymavlink vehicle: upload, arm, start, and the items reached to the
/// last; a failsafe return and a cut link end the flight with their reason.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mission_is_flown_to_its_last_item_or_ended_by_a_failsafe_or_a_lost_link() {
    use vigna_mavlink::link::{FlyConfig, fly_mission};
    let items = barolo_survey_items();
    let n = items.len() as u16;
    let fly = |extra: &'static [&'static str]| {
        let items = items.clone();
        async move {
            let dir = tempfile::tempdir().expect("tmp");
            let mut args = vec!["--fly-step", "0.02"];
            args.extend_from_slice(extra);
            let (_peer, address, _) = start_peer(&args, dir.path());
            let link = Link::connect(&address, (255, 190)).await.expect("connect");
            let mut rx = link.spawn_reader();
            let t0 = Instant::now();
            let now = move || t0.elapsed().as_millis() as u64;
            let cfg = FlyConfig {
                heartbeat_timeout_ms: 600,
                max_flight_ms: 15_000,
                ..FlyConfig::default()
            };
            let ints = to_item_ints(&items, (1, 1)).expect("items");
            fly_mission(&link, &mut rx, (1, 1), ints, cfg, &now)
                .await
                .expect("uploaded, armed and started")
        }
    };
    let done = fly(&[]).await;
    assert!(done.completed, "{done:?}");
    assert_eq!(done.items_reached, (1..n).collect::<Vec<_>>());
    assert_eq!(done.upload.items, usize::from(n));
    let rtl = fly(&["--rtl-at", "5"]).await;
    assert!(!rtl.completed);
    assert_eq!(rtl.items_reached, vec![1, 2, 3, 4, 5]);
    assert!(
        rtl.ended_by
            .as_deref()
            .is_some_and(|e| e.contains("ReturnToLaunch")),
        "{rtl:?}"
    );
    let cut = fly(&["--cut-at", "4"]).await;
    assert!(!cut.completed);
    assert_eq!(cut.items_reached, vec![1, 2, 3, 4]);
    assert!(
        cut.ended_by
            .as_deref()
            .is_some_and(|e| e.starts_with("vehicle lost")),
        "{cut:?}"
    );
}
