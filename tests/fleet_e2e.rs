//! End-to-end tests of the runtime with real processes: the fleet comes up, failures are seen
//! within their bounds, garbage on the wire is counted and survived, bad configs fail cleanly.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may panic on setup failures

mod harness;

use std::process::Command;
use std::time::{Duration, Instant};

use harness::{AGENT, DEFAULT_FLEET, Harness, VIGNA, agent, fresh, run_with_timeout};
use nix::sys::signal::Signal;

#[test]
fn five_agents_come_up_and_status_lists_them_fresh() {
    let h = Harness::fleet(&DEFAULT_FLEET);
    let (s, _) = h.wait_until("all five hold the map", Duration::from_secs(20), |s| {
        DEFAULT_FLEET
            .iter()
            .all(|(id, _)| agent(s, id).is_some_and(|a| a["last_status"]["map_version"] == 1))
    });
    assert_eq!(s["agents"].as_array().unwrap().len(), 5);
    for (id, kind) in DEFAULT_FLEET {
        let a = agent(&s, id).unwrap();
        assert_eq!(a["online"], true, "{id}");
        assert_eq!(a["last_status"]["kind"], kind, "{id}");
        assert!(fresh(a, 1500), "{id} status is stale: {a}");
        // the fixed-wing may already be flying its survey (150 m up, turns outside the parcel)
        let (lats, alts) = if kind == "fixed-wing" {
            (44.6130..44.6177, 240.0..480.0)
        } else {
            (44.6150..44.6157, 240.0..320.0)
        };
        let lat = a["last_status"]["pose"]["geo"]["lat_deg"].as_f64().unwrap();
        assert!(lats.contains(&lat), "{id} reports latitude {lat}");
        let alt = a["last_status"]["pose"]["geo"]["alt_m"].as_f64().unwrap();
        assert!(alts.contains(&alt), "{id} reports altitude {alt} m");
    }
    assert_eq!(s["mission"]["map_version"], 1);
    // The table form works too and names every agent.
    let out = run_with_timeout(
        Command::new(VIGNA).args(["status", "--connect", &h.endpoint, "--fleet", "test"]),
        Duration::from_secs(10),
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    for (id, _) in DEFAULT_FLEET {
        assert!(table.contains(id), "{table}");
    }
}

#[test]
fn sigkill_is_offline_within_3s_and_others_stay_online() {
    let mut h = Harness::fleet(&DEFAULT_FLEET);
    let victim = h.group.get_mut("ugv-2").unwrap();
    let t0 = Instant::now();
    victim.signal(Signal::SIGKILL).unwrap();
    let (s, _) = h.wait_until("ugv-2 offline", Duration::from_secs(10), |s| {
        agent(s, "ugv-2").is_some_and(|a| a["online"] == false)
    });
    let seen = t0.elapsed();
    assert!(seen < Duration::from_secs(3), "SIGKILL seen after {seen:?}");
    for (id, _) in DEFAULT_FLEET.iter().filter(|(id, _)| *id != "ugv-2") {
        let a = agent(&s, id).unwrap();
        assert_eq!(a["online"], true, "{id} went offline too");
        assert!(fresh(a, 1500), "{id}: {a}");
    }
}

#[test]
fn sigstop_is_offline_within_lease_plus_1s_and_back_after_sigcont() {
    let mut h = Harness::fleet(&[("quad-1", "quadrotor"), ("ugv-1", "ugv4ws")]);
    let lease = Duration::from_millis(h.lease_ms);
    let victim = h.group.get_mut("quad-1").unwrap();
    let t0 = Instant::now();
    victim.signal(Signal::SIGSTOP).unwrap();
    h.wait_until("quad-1 offline", lease + Duration::from_secs(10), |s| {
        agent(s, "quad-1").is_some_and(|a| a["online"] == false)
    });
    let seen = t0.elapsed();
    assert!(
        seen <= lease + Duration::from_secs(1),
        "SIGSTOP seen after {seen:?} (lease {lease:?})"
    );
    let (s, _) = h.wait_until(
        "status shows ugv-1 still online",
        Duration::from_secs(5),
        |_| true,
    );
    assert_eq!(agent(&s, "ugv-1").unwrap()["online"], true);
    h.group
        .get_mut("quad-1")
        .unwrap()
        .signal(Signal::SIGCONT)
        .unwrap();
    h.wait_until(
        "quad-1 back online with a fresh status",
        Duration::from_secs(20),
        |s| agent(s, "quad-1").is_some_and(|a| a["online"] == true && fresh(a, 1500)),
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_status_and_events_is_counted_and_survived() {
    let h = tokio::task::spawn_blocking(|| Harness::fleet(&[("ugv-1", "ugv4ws")]))
        .await
        .unwrap();
    let session = harness::client_session(&h.endpoint).await;
    let status_key = "vigna/test/agent/ugv-1/status";
    let events_key = "vigna/test/agent/ugv-1/events";
    let mut oversized = vec![vigna_wire::WIRE_VERSION];
    oversized.resize(1 << 20, 0xff);
    let garbage: Vec<Vec<u8>> = vec![
        vec![],
        vec![0xde, 0xad, 0xbe, 0xef],
        vec![vigna_wire::WIRE_VERSION],
        vec![9, 1, 2, 3],
        oversized,
    ];
    // Blocking congestion control: on a loaded machine the default (drop) may lose a sample,
    // and the counts below must be exact.
    for g in &garbage {
        for key in [status_key, events_key] {
            session
                .put(key, g.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .await
                .unwrap();
        }
    }
    let (s, _, h) = tokio::task::spawn_blocking(move || {
        let r = h.wait_until("the garbage is counted", Duration::from_secs(10), |s| {
            s["dropped"]["status"].as_u64() >= Some(5) && s["dropped"]["events"].as_u64() >= Some(5)
        });
        // The coordinator keeps serving and the real agent's status keeps arriving.
        let ok = h.wait_until("ugv-1 still fresh", Duration::from_secs(5), |s| {
            agent(s, "ugv-1").is_some_and(|a| fresh(a, 1500))
        });
        let log = std::fs::read_to_string(h.logs().join("coordinator.log")).unwrap_or_default();
        assert!(
            log.contains("dropped status") && log.contains("dropped event"),
            "{log}"
        );
        (r.0, ok, h)
    })
    .await
    .unwrap();
    assert_eq!(s["dropped"]["status"], 5);
    assert_eq!(s["dropped"]["events"], 5);

    // A plain zenoh client reads the fleet and an agent as JSON, without our types.
    for (selector, check) in [
        ("vigna/test/status?format=json", "agents"),
        ("vigna/test/agent/ugv-1/status?format=json", "pose"),
    ] {
        let replies = session
            .get(selector)
            .timeout(Duration::from_secs(3))
            .await
            .unwrap();
        let reply = replies
            .recv_async()
            .await
            .unwrap_or_else(|_| panic!("no reply to {selector}"));
        let bytes = reply.result().unwrap().payload().to_bytes();
        let v: serde_json::Value =
            serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("{selector}: not JSON ({e})"));
        assert!(v.get(check).is_some(), "{selector}: {v}");
    }
    session.close().await.unwrap();
    drop(h);
}

async fn agent_status_via(endpoint: &str, key: &str) -> Option<serde_json::Value> {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", r#""client""#).unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config
        .insert_json5("connect/endpoints", &format!(r#"["{endpoint}"]"#))
        .unwrap();
    let session = zenoh::open(config).await.unwrap();
    let mut found = None;
    for _ in 0..100 {
        let replies = session
            .get(format!("{key}?format=json"))
            .timeout(Duration::from_secs(1))
            .await
            .unwrap();
        if let Ok(reply) = replies.recv_async().await
            && let Ok(sample) = reply.result()
        {
            found = serde_json::from_slice(&sample.payload().to_bytes()).ok();
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    session.close().await.unwrap();
    found
}

/// An agent restarted while its coordinator is gone starts from its cached map.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn agent_starts_from_its_cached_map_without_a_coordinator() {
    let first = tokio::task::spawn_blocking(|| {
        let h = Harness::fleet(&[("ugv-1", "ugv4ws")]);
        h.wait_until("ugv-1 holds map v1", Duration::from_secs(15), |s| {
            agent(s, "ugv-1").is_some_and(|a| a["last_status"]["map_version"] == 1)
        });
        h
    })
    .await
    .unwrap();
    // A router that is not this fleet's coordinator: the agent reaches the network, not its map's source.
    let mut other = tokio::task::spawn_blocking(|| Harness::coordinator_for("other", &[]))
        .await
        .unwrap();
    // The first fleet's processes and directory go away; its agent's cache file is kept.
    let cache = other.dir.path().join("kept-cache");
    std::fs::create_dir_all(&cache).unwrap();
    std::fs::copy(
        first.dir.path().join("cache").join("ugv-1.vmap"),
        cache.join("ugv-1.vmap"),
    )
    .unwrap();
    drop(first);
    let args: Vec<String> = [
        "--kind",
        "ugv4ws",
        "--id",
        "ugv-1",
        "--fleet",
        "test",
        "--connect",
        &other.endpoint,
        "--cache-dir",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([cache.display().to_string()])
    .collect();
    let logs = other.logs();
    other
        .group
        .spawn("ugv-1", std::path::Path::new(AGENT), &args, &logs)
        .unwrap();
    let status = agent_status_via(&other.endpoint, "vigna/test/agent/ugv-1/status")
        .await
        .expect("the restarted agent answers");
    assert_eq!(status["map_version"], 1, "{status}");
    assert_eq!(status["state"], "idle", "{status}");
}

fn one_line_failure(out: &std::process::Output, must_contain: &[&str]) {
    assert!(!out.status.success(), "exit status {:?}", out.status);
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for m in must_contain {
        assert!(err.contains(m), "{m:?} not in {err}");
    }
}

#[test]
fn bad_configs_give_one_line_and_a_non_zero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "fleet = \"demo\"\nrate = 5\n").unwrap();
    let out = run_with_timeout(
        Command::new(VIGNA).args(["coordinator", "--fleet-file", unknown.to_str().unwrap()]),
        Duration::from_secs(10),
    );
    one_line_failure(&out, &["unknown.toml", "line 2", "rate"]);

    let missing = dir.path().join("nope.toml");
    let out = run_with_timeout(
        Command::new(VIGNA).args(["coordinator", "--fleet-file", missing.to_str().unwrap()]),
        Duration::from_secs(10),
    );
    one_line_failure(&out, &["nope.toml"]);

    let out = run_with_timeout(
        Command::new(VIGNA).args(["coordinator", "--listen", "tcp/127.0.0.1"]),
        Duration::from_secs(10),
    );
    one_line_failure(&out, &["tcp/127.0.0.1", "PORT"]);

    let out = run_with_timeout(
        Command::new(AGENT).args([
            "--kind",
            "ugv4ws",
            "--id",
            "ugv-1",
            "--connect",
            "udp:127.0.0.1:7447",
        ]),
        Duration::from_secs(10),
    );
    one_line_failure(&out, &["udp:127.0.0.1:7447"]);

    let zenoh_bad = dir.path().join("zenoh.json5");
    std::fs::write(&zenoh_bad, "{ mode: \"router\", listen: { endpoints: [ }").unwrap();
    let out = run_with_timeout(
        Command::new(VIGNA).args(["coordinator", "--zenoh-config", zenoh_bad.to_str().unwrap()]),
        Duration::from_secs(10),
    );
    one_line_failure(&out, &["zenoh.json5"]);
}

#[test]
fn status_without_a_coordinator_says_so_and_fails() {
    let port = vigna_cli::supervisor::free_port().unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let out = run_with_timeout(
        Command::new(VIGNA).args(["status", "--connect", &ep, "--timeout-ms", "1000"]),
        Duration::from_secs(15),
    );
    one_line_failure(&out, &[&ep]);
}

/// The map-build phase runs the pipeline on a simulated cloud, publishes map v2 with the rows, and
/// every agent fetches, checks and holds it.
#[test]
fn map_build_publishes_the_rows_and_agents_take_them() {
    let vehicles = [("ugv-1", "ugv4ws"), ("quad-1", "quadrotor")];
    let mut h = Harness::coordinator_with("test", &vehicles, 100.0);
    for (slot, (id, kind)) in vehicles.iter().enumerate() {
        h.start_agent(id, kind, slot);
    }
    let (s, _) = h.wait_until("both agents hold map v2", Duration::from_secs(60), |s| {
        s["mission"]["map_version"] == 2
            && vehicles
                .iter()
                .all(|(id, _)| agent(s, id).is_some_and(|a| a["last_status"]["map_version"] == 2))
    });
    let phases = s["mission"]["phases"].as_array().unwrap();
    let phase = phases.iter().find(|p| p["phase"] == "map-build").unwrap();
    assert_eq!(phase["state"], "done", "{phase}");
    let f = &phase["figures"];
    assert_eq!(f["rows_detected"], 16.0, "{phase}");
    assert_eq!(f["rows_truth"], 16.0, "{phase}");
    assert!(f["centerline_rms_m"].as_f64().unwrap() <= 0.10, "{phase}");
    assert!(f["length_err_max_m"].as_f64().unwrap() <= 1.0, "{phase}");
    let cache = std::fs::metadata(h.dir.path().join("cache").join("ugv-1.vmap"))
        .unwrap()
        .len();
    assert!(cache > 100_000, "the cached map is only {cache} bytes");
}
