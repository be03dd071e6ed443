//! Deployments over several machines, with real processes: the coordinator as a client behind a
//! stand-alone `vigna router`; a field gateway's router chained to the ground station's; the
//! gateway router killed during the in-field work and started again; two fleets on one router
//! with zenoh's access control between them; and the soak bench, CI-sized.
//!
//! The machines are network namespaces joined by veth pairs when the test can make them (root,
//! iproute2), else loopback ports; each test prints which (`topology ...:` on stderr, shown
//! with --nocapture or on failure). Every process is stopped and every namespace deleted when
//! its test ends.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod harness;
#[path = "harness/topology.rs"]
mod topology;

use std::io::{Read, Write};
use std::process::Command;
use std::time::{Duration, Instant};

use harness::{VIGNA, agent, fleet_toml_with_map, run_with_timeout};
use nix::sys::signal::Signal;
use serde_json::Value;
use topology::{Machine, Topology, arg};

/// A UGV and a quadrotor, on a map built from a sparse simulated cloud, at 20 times real time.
const FLEET: [(&str, &str); 2] = [("ugv-1", "ugv4ws"), ("quad-1", "quadrotor")];
const DENSITY: f64 = 30.0;
const LEASE_MS: u64 = 2000;

fn figure(s: &Value, key: &str) -> f64 {
    let phases = s["mission"]["phases"].as_array().unwrap();
    let field = phases.iter().find(|p| p["phase"] == "in-field").unwrap();
    field["figures"][key]
        .as_f64()
        .unwrap_or_else(|| panic!("no in-field figure {key} in {field}"))
}

fn all_online(s: &Value, fleet: &[(&str, &str)]) -> bool {
    fleet
        .iter()
        .all(|(id, _)| agent(s, id).is_some_and(|a| a["online"] == true))
}

/// The fleet file and the coordinator's arguments: a client of `connect`, no dashboard.
fn coordinator_args(
    t: &Topology,
    fleet: &str,
    vehicles: &[(&str, &str)],
    connect: &str,
) -> Vec<String> {
    let file = t.path(&format!("fleet-{fleet}.toml"));
    std::fs::write(
        &file,
        fleet_toml_with_map(fleet, vehicles, LEASE_MS, DENSITY),
    )
    .unwrap();
    [
        "coordinator",
        "--mode",
        "client",
        "--connect",
        connect,
        "--zenoh-set",
        "listen/endpoints=[]",
        "--fleet-file",
        &arg(&file),
        "--http",
        "off",
        "--ledger",
        &arg(&t.path(&format!("ledger-{fleet}.redb"))),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn agent_args(
    t: &Topology,
    fleet: &str,
    id: &str,
    kind: &str,
    slot: usize,
    connect: &str,
) -> Vec<String> {
    [
        "agent",
        "--kind",
        kind,
        "--id",
        id,
        "--fleet",
        fleet,
        "--connect",
        connect,
        "--rate",
        "5",
        "--lease-ms",
        &LEASE_MS.to_string(),
        "--time-scale",
        "20",
        "--cache-dir",
        &arg(&t.path(&format!("cache-{fleet}"))),
        "--slot",
        &slot.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// SIGTERM to `name` and waits for it to exit (SIGKILL after 10 s).
fn stop(t: &mut Topology, name: &str) {
    let p = t.group.get_mut(name).expect("started");
    let _ = p.signal(Signal::SIGTERM);
    let t0 = Instant::now();
    while p.exited().is_none() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = p.signal(Signal::SIGKILL);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The end of the mission, seen through `via`: every pass done; then the coordinator stopped
/// and its ledger read: every pass credited exactly once. Returns the last status.
fn mission_completes_exactly_once(
    t: &mut Topology,
    via: (Machine, &str),
    fleet: &str,
    limit: Duration,
) -> Value {
    let (s, took) = t.wait_status("the mission ends", (via.0, via.1, fleet, &[]), limit, |s| {
        s["mission"]["finished"] == true
    });
    eprintln!("mission of fleet {fleet} finished {took:?} after the last check");
    for a in s["alerts"].as_array().into_iter().flatten() {
        eprintln!("alert: {} {}", a["level"], a["text"]);
    }
    assert_eq!(
        figure(&s, "passes_done"),
        figure(&s, "passes"),
        "{:#}",
        s["tasks"]
    );
    stop(t, &format!("coordinator-{fleet}"));
    let out = run_with_timeout(
        Command::new(VIGNA).args([
            "ledger",
            "show",
            "--json",
            &arg(&t.path(&format!("ledger-{fleet}.redb"))),
        ]),
        Duration::from_secs(30),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ledger: Value = serde_json::from_slice(&out.stdout).unwrap();
    let passes: Vec<&Value> = ledger["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| {
            t["label"]
                .as_str()
                .is_some_and(|l| l.starts_with("inter-row"))
        })
        .collect();
    assert_eq!(passes.len() as f64, figure(&s, "passes"), "{ledger:#}");
    for p in &passes {
        assert_eq!(p["state"], "done", "{p}");
        assert_eq!(p["credited"], 1, "credited other than once: {p}");
    }
    s
}

/// Every agent of the fleet holds the mission's map (fetched through the routers).
fn agents_hold_the_map(s: &Value, vehicles: &[(&str, &str)]) {
    let v = s["mission"]["map_version"].as_u64().expect("a map version");
    assert!(v >= 2, "the built map: {}", s["mission"]);
    for (id, _) in vehicles {
        let a = agent(s, id).unwrap();
        assert!(
            a["last_status"]["map_version"].as_u64() >= Some(2),
            "{id} has no built map: {a}"
        );
    }
}

/// (1) The coordinator is a client of a stand-alone router on its own machine; the agents are
/// clients of the same router from theirs.
#[test]
fn a_coordinator_behind_a_stand_alone_router_runs_the_mission() {
    let mut t = Topology::new("behind");
    let port = t.port();
    t.router("router", Machine::Gateway, port, &[], &[]);
    let via = format!("tcp/{}:{port}", t.addr(Machine::Gateway, Machine::Ground));
    let from_vehicles = format!("tcp/{}:{port}", t.addr(Machine::Gateway, Machine::Vehicles));
    let args = coordinator_args(&t, "one", &FLEET, &via);
    t.spawn("coordinator-one", Machine::Ground, &args);
    for (slot, (id, kind)) in FLEET.iter().enumerate() {
        let args = agent_args(&t, "one", id, kind, slot, &from_vehicles);
        t.spawn(id, Machine::Vehicles, &args);
    }
    t.wait_status(
        "both agents online through the router",
        (Machine::Ground, &via, "one", &[]),
        Duration::from_secs(60),
        |s| all_online(s, &FLEET),
    );
    let (s, _) = t.wait_status(
        "in-field work, every agent holding the built map",
        (Machine::Ground, &via, "one", &[]),
        Duration::from_secs(180),
        |s| {
            s["mission"]["phase"] == "in-field"
                && FLEET.iter().all(|(id, _)| {
                    agent(s, id)
                        .is_some_and(|a| a["last_status"]["map_version"].as_u64() >= Some(2))
                })
        },
    );
    agents_hold_the_map(&s, &FLEET);
    mission_completes_exactly_once(
        &mut t,
        (Machine::Ground, &via),
        "one",
        Duration::from_secs(400),
    );
}

/// Starts (2)'s deployment: the ground station's router and the coordinator on the ground, the
/// field gateway's router chained to it, the agents on the gateway. Returns the ground
/// router's endpoint on the ground and the gateway router's arguments (to start it again).
fn chained(t: &mut Topology) -> (String, u16) {
    let (ground_port, gw_port) = (t.port(), t.port());
    t.router("ground-router", Machine::Ground, ground_port, &[], &[]);
    let ground = format!(
        "tcp/{}:{ground_port}",
        t.addr(Machine::Ground, Machine::Gateway)
    );
    t.router("gateway-router", Machine::Gateway, gw_port, &[ground], &[]);
    let local = format!("tcp/127.0.0.1:{ground_port}");
    let args = coordinator_args(t, "two", &FLEET, &local);
    t.spawn("coordinator-two", Machine::Ground, &args);
    let gw = format!(
        "tcp/{}:{gw_port}",
        t.addr(Machine::Gateway, Machine::Vehicles)
    );
    for (slot, (id, kind)) in FLEET.iter().enumerate() {
        let args = agent_args(t, "two", id, kind, slot, &gw);
        t.spawn(id, Machine::Vehicles, &args);
    }
    t.wait_status(
        "both agents online through the two routers",
        (Machine::Ground, &local, "two", &[]),
        Duration::from_secs(60),
        |s| all_online(s, &FLEET),
    );
    (local, gw_port)
}

/// (2) Two routers chained: the field gateway's and the ground station's; the coordinator on
/// the ground, the agents reach it only through the gateway.
#[test]
fn two_chained_routers_carry_the_mission_from_the_field_to_the_ground() {
    let mut t = Topology::new("chained");
    let (ground, _) = chained(&mut t);
    let (s, _) = t.wait_status(
        "in-field work, every agent holding the built map",
        (Machine::Ground, &ground, "two", &[]),
        Duration::from_secs(180),
        |s| {
            s["mission"]["phase"] == "in-field"
                && FLEET.iter().all(|(id, _)| {
                    agent(s, id)
                        .is_some_and(|a| a["last_status"]["map_version"].as_u64() >= Some(2))
                })
        },
    );
    agents_hold_the_map(&s, &FLEET);
    mission_completes_exactly_once(
        &mut t,
        (Machine::Ground, &ground),
        "two",
        Duration::from_secs(400),
    );
}

/// (3) The gateway router killed during the in-field work: the coordinator sees both agents
/// offline within the lease and holds their work (nobody is left to hand it to); the agents
/// finish the sortie in hand and hold its events; the router started again, they rejoin and
/// deliver the held events once (the ledger credits every pass exactly once).
#[test]
fn the_gateway_router_killed_in_field_and_restarted_loses_nothing() {
    let mut t = Topology::new("gwkill");
    let (ground, gw_port) = chained(&mut t);
    let via = (Machine::Ground, ground.as_str(), "two", &[][..]);
    t.wait_status(
        "ugv-1 works on a pass",
        via,
        Duration::from_secs(180),
        |s| {
            s["mission"]["phase"] == "in-field"
                && agent(s, "ugv-1").is_some_and(|a| a["last_status"]["state"] == "working")
        },
    );
    let killed = Instant::now();
    t.group
        .get_mut("gateway-router")
        .unwrap()
        .signal(Signal::SIGKILL)
        .unwrap();
    let (s, _) = t.wait_status(
        "the coordinator sees both agents offline",
        via,
        Duration::from_millis(3 * LEASE_MS),
        |s| {
            FLEET
                .iter()
                .all(|(id, _)| agent(s, id).is_some_and(|a| a["online"] == false))
        },
    );
    let seen = killed.elapsed();
    eprintln!("gateway killed: both agents seen offline after {seen:?} (lease {LEASE_MS} ms)");
    assert!(seen <= Duration::from_millis(LEASE_MS + 1000), "{seen:?}");
    // held: no pass goes to anybody while nobody is online
    let done_at_cut = s["mission"]["tasks"]["done"].as_u64().unwrap();
    std::thread::sleep(Duration::from_secs(6));
    let s = t.status(Machine::Ground, &ground, "two", &[]).unwrap();
    assert_eq!(
        s["mission"]["tasks"]["done"].as_u64().unwrap(),
        done_at_cut,
        "{:#}",
        s["tasks"]
    );
    assert!(!s["mission"]["finished"].as_bool().unwrap());
    // the gateway again, as it was
    let ground_ep = format!(
        "tcp/{}:{}",
        t.addr(Machine::Ground, Machine::Gateway),
        ground.rsplit(':').next().unwrap()
    );
    let logs = t.logs();
    let _ = std::fs::rename(
        logs.join("gateway-router.log"),
        logs.join("gateway-router-1.log"),
    );
    t.router(
        "gateway-router",
        Machine::Gateway,
        gw_port,
        &[ground_ep],
        &[],
    );
    let restarted = Instant::now();
    let (_, took) = t.wait_status("both agents back", via, Duration::from_secs(30), |s| {
        all_online(s, &FLEET)
    });
    eprintln!(
        "gateway restarted: both agents back after {took:?} ({:?} since the restart)",
        restarted.elapsed()
    );
    let s = mission_completes_exactly_once(
        &mut t,
        (Machine::Ground, &ground),
        "two",
        Duration::from_secs(400),
    );
    assert!(
        figure(&s, "faults.vehicles_lost") >= 2.0,
        "{:#}",
        s["mission"]
    );
    assert!(
        figure(&s, "faults.vehicles_rejoined") >= 2.0,
        "{:#}",
        s["mission"]
    );
    // an agent that held events across the outage said so when the coordinator came back
    let held: Vec<String> = FLEET
        .iter()
        .flat_map(|(id, _)| {
            t.log(id)
                .lines()
                .filter(|l| l.contains("coordinator present") && !l.contains("held=0"))
                .map(|l| format!("{id}: {l}"))
                .collect::<Vec<_>>()
        })
        .collect();
    eprintln!("held events delivered on rejoining: {held:#?}");
    assert!(!held.is_empty(), "no agent held events across the outage");
}

fn http_get(port: u16, path: &str) -> String {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out
}

async fn session_with(config: &std::path::Path, endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::from_file(config).unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    zenoh::open(c).await.unwrap()
}

/// Two fleets (two parcels, each with its coordinator and agent) on one router, each in its own
/// key space, both with an agent called `ugv-1`; zenoh's access list (deploy/secure/
/// make-fleets.sh) keeps north's agent from writing south's keys, and north's observer from
/// reading south's status. Loopback ports: the attacker and the witnesses are sessions of this
/// test process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_fleets_on_one_router_keep_to_their_own_keys() {
    let mut t = Topology::new_loopback("fleets");
    let port = t.port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let secure = t.path("secure");
    let out = Command::new("sh")
        .args([
            concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/secure/make-fleets.sh"),
            "--endpoint",
            &ep,
            &arg(&secure),
            "north:ugv-1",
            "south:ugv-1",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cfg = |name: &str| secure.join(format!("{name}.json5"));
    t.router(
        "router",
        Machine::Gateway,
        port,
        &[],
        &["--config", &arg(&cfg("router"))],
    );
    let one: [(&str, &str); 1] = [("ugv-1", "ugv4ws")];
    let http = vigna_cli::supervisor::free_port().unwrap();
    for fleet in ["north", "south"] {
        let mut args = coordinator_args(&t, fleet, &one, &ep);
        args.extend([
            "--zenoh-config".into(),
            arg(&cfg(&format!("coordinator-{fleet}"))),
        ]);
        if fleet == "north" {
            let i = args.iter().position(|a| a == "--http").unwrap();
            args[i + 1] = format!("127.0.0.1:{http}");
        }
        t.spawn(&format!("coordinator-{fleet}"), Machine::Ground, &args);
        let mut args = agent_args(&t, fleet, "ugv-1", "ugv4ws", 0, &ep);
        args.extend([
            "--zenoh-config".into(),
            arg(&cfg(&format!("agent-{fleet}-ugv-1"))),
        ]);
        t.spawn(&format!("ugv-1-{fleet}"), Machine::Vehicles, &args);
    }
    let observer = |fleet: &str| cfg(&format!("observer-{fleet}"));
    let (north_obs, south_obs) = (arg(&observer("north")), arg(&observer("south")));
    for (fleet, obs) in [("north", &north_obs), ("south", &south_obs)] {
        let (s, _) = t.wait_status(
            &format!("fleet {fleet}'s agent online"),
            (Machine::Ground, &ep, fleet, &["--zenoh-config", obs]),
            Duration::from_secs(60),
            |s| all_online(s, &one),
        );
        assert_eq!(s["mission"]["fleet"], fleet);
        assert_eq!(
            s["agents"].as_array().unwrap().len(),
            1,
            "{:#}",
            s["agents"]
        );
    }
    // the dashboard of a coordinator is its own fleet's
    let api = http_get(http, "/api/status");
    assert!(
        api.contains("\"fleet\":\"north\"") || api.contains("\"fleet\": \"north\""),
        "{api}"
    );
    // north's observer gets nothing of south, and nobody without a password gets anything
    assert!(
        t.status(
            Machine::Ground,
            &ep,
            "south",
            &["--zenoh-config", &north_obs]
        )
        .is_none()
    );
    assert!(t.status(Machine::Ground, &ep, "north", &[]).is_none());

    // the witnesses hold each coordinator's user: they may read all of their fleet
    let south_witness = session_with(&cfg("coordinator-south"), &ep).await;
    let north_witness = session_with(&cfg("coordinator-north"), &ep).await;
    let south_seen = south_witness
        .declare_subscriber("vigna/south/**")
        .await
        .unwrap();
    let south_tokens = south_witness
        .liveliness()
        .declare_subscriber("vigna/south/agent/*/alive")
        .await
        .unwrap();
    let north_seen = north_witness
        .declare_subscriber("vigna/north/agent/ugv-1/status")
        .await
        .unwrap();
    let before = t
        .status(
            Machine::Ground,
            &ep,
            "south",
            &["--zenoh-config", &south_obs],
        )
        .unwrap();
    // north's ugv-1 attacks south's keys
    let attacker = session_with(&cfg("agent-north-ugv-1"), &ep).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let forged = b"forged-by-north".to_vec();
    for key in [
        "vigna/south/agent/ugv-1/status",
        "vigna/south/agent/ugv-1/events",
        "vigna/south/agent/ugv-1/task",
        "vigna/south/agent/ugv-1/ack",
        "vigna/south/mission",
        "vigna/south/map/latest",
    ] {
        attacker.put(key, forged.clone()).await.unwrap();
    }
    let _token = attacker
        .liveliness()
        .declare_token("vigna/south/agent/ugv-9/alive")
        .await
        .unwrap();
    // the control: the same session's put on its own key does get through
    attacker
        .put("vigna/north/agent/ugv-1/status", forged.clone())
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let mut leaked = vec![];
    while let Ok(Some(s)) = south_seen.try_recv() {
        if s.payload().to_bytes().as_ref() == forged.as_slice() {
            leaked.push(s.key_expr().to_string());
        }
    }
    while let Ok(Some(s)) = south_tokens.try_recv() {
        if s.key_expr().as_str().contains("ugv-9") {
            leaked.push(s.key_expr().to_string());
        }
    }
    assert!(
        leaked.is_empty(),
        "north's agent reached south's keys: {leaked:?}"
    );
    let mut control = false;
    while let Ok(Some(s)) = north_seen.try_recv() {
        control |= s.payload().to_bytes().as_ref() == forged.as_slice();
    }
    assert!(control, "the control put on north's own key did not arrive");
    let after = t
        .status(
            Machine::Ground,
            &ep,
            "south",
            &["--zenoh-config", &south_obs],
        )
        .unwrap();
    assert_eq!(
        before["dropped"], after["dropped"],
        "south counted a forged payload"
    );
    assert!(agent(&after, "ugv-9").is_none(), "{:#}", after["agents"]);
    assert!(agent(&after, "ugv-1").is_some_and(|a| a["online"] == true));
    for s in [attacker, south_witness, north_witness] {
        let _ = s.close().await;
    }
}

/// `vigna bench soak`, CI-sized: a few seconds, a dozen light agents in three processes.
#[test]
fn a_short_soak_prints_its_figures() {
    let out = run_with_timeout(
        Command::new(VIGNA).args([
            "bench",
            "soak",
            "--json",
            "--agents",
            "12",
            "--processes",
            "3",
            "--minutes",
            "0.25",
            "--samples",
            "5",
        ]),
        Duration::from_secs(180),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_str(&text).unwrap();
    eprintln!("{r:#}");
    assert_eq!(r["light_agents"], 12);
    assert!(
        r["coordinator"]["series"].as_array().unwrap().len() >= 4,
        "{r:#}"
    );
    assert!(
        r["status_query_under_load"]["n"].as_u64() > Some(10),
        "{r:#}"
    );
    assert!(
        r["messages"]["witness_expected"].as_u64() > Some(0),
        "{r:#}"
    );
    assert_eq!(r["messages"]["agents_never_heard"], 0, "{r:#}");
    let faults = r["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 2, "{r:#}");
    for f in faults {
        assert!(
            f["detected_offline_ms"].as_f64().is_some(),
            "not detected: {f}"
        );
    }
    assert!(
        faults[1]["rejoined_after_sigcont_ms"].as_f64().is_some(),
        "{r:#}"
    );
}
