//! The fault-injection suite: the real binaries as separate processes on localhost, a fault
//! injected during the in-field work, and the mission still complete, with every pass done
//! exactly once in the coordinator's ledger on disk and none credited twice. (The agent killed
//! with SIGKILL in the middle of a pass is in `mission_e2e.rs`.) Every wait has a deadline; every
//! process is stopped when its harness drops.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod harness;

use std::time::Duration;

use harness::{Harness, agent, alert_texts};
use nix::sys::signal::Signal;
use serde_json::Value;

/// Two UGVs and a quadrotor, on a map built from a simulated cloud, at 20 times real time.
const FLEET: [(&str, &str); 3] = [
    ("ugv-1", "ugv4ws"),
    ("ugv-2", "ugv4ws"),
    ("quad-1", "quadrotor"),
];
const DENSITY: f64 = 60.0;
const AGENT_ARGS: [&str; 2] = ["--time-scale", "20"];

fn figure(s: &Value, key: &str) -> f64 {
    let phases = s["mission"]["phases"].as_array().unwrap();
    let field = phases.iter().find(|p| p["phase"] == "in-field").unwrap();
    field["figures"][key]
        .as_f64()
        .unwrap_or_else(|| panic!("no in-field figure {key} in {field}"))
}

fn in_field_running(s: &Value) -> bool {
    s["mission"]["phase"] == "in-field"
}

fn working(s: &Value, id: &str) -> bool {
    in_field_running(s) && agent(s, id).is_some_and(|a| a["last_status"]["state"] == "working")
}

fn passes_done(s: &Value) -> usize {
    s["tasks"]
        .as_array()
        .map_or(0, |t| t.iter().filter(|t| t["state"] == "done").count())
}

/// Waits for the end of the mission and checks it from the status, then stops the coordinator
/// and checks its ledger: every pass done, each credited exactly once. Returns the last status
/// and the ledger report.
fn mission_completes_exactly_once(h: &mut Harness, limit: Duration) -> (Value, Value) {
    let (s, _) = h.wait_until("the mission ends", limit, |s| {
        s["mission"]["finished"] == true
    });
    // the alerts, to read with --nocapture (or in a failure's output)
    for a in s["alerts"].as_array().into_iter().flatten() {
        eprintln!("alert: {} {}", a["level"], a["text"]);
    }
    let phases = s["mission"]["phases"].as_array().unwrap();
    let field = phases.iter().find(|p| p["phase"] == "in-field").unwrap();
    assert_eq!(field["state"], "done", "{field}");
    let failed: Vec<String> = s["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["state"] != "done")
        .map(|t| {
            format!(
                "{} on {}: {} {}",
                t["task"], t["agent"], t["state"], t["note"]
            )
        })
        .collect();
    assert_eq!(
        figure(&s, "passes_done"),
        figure(&s, "passes"),
        "not done: {failed:?}\nalerts: {:#}",
        s["alerts"]
    );
    h.stop_coordinator();
    let ledger = h.ledger_report();
    let tasks = ledger["tasks"].as_array().unwrap();
    let passes: Vec<&Value> = tasks
        .iter()
        .filter(|t| {
            t["label"]
                .as_str()
                .is_some_and(|l| l.starts_with("inter-row"))
        })
        .collect();
    assert!(passes.len() as f64 == figure(&s, "passes"), "{ledger:#}");
    for t in &passes {
        assert_eq!(t["state"], "done", "{t}");
        assert_eq!(t["credited"], 1, "credited other than once: {t}");
    }
    assert!(
        tasks.iter().all(|t| t["credited"].as_u64() <= Some(1)),
        "{ledger:#}"
    );
    (s, ledger)
}

#[test]
fn passes_that_fail_on_one_vehicle_are_done_by_another() {
    // ugv-1's implement fails a third of the way along any inter-row it works
    let mut h = Harness::coordinator_http("test", &FLEET, DENSITY, None);
    h.start_fleet_agents_each(&FLEET, |id| {
        let mut args: Vec<String> = AGENT_ARGS.iter().map(|a| a.to_string()).collect();
        if id == "ugv-1" {
            for k in 0..20 {
                args.extend(["--fail-in-inter-row".to_string(), k.to_string()]);
            }
        }
        args
    });
    let (s, ledger) = mission_completes_exactly_once(&mut h, Duration::from_secs(400));
    assert!(figure(&s, "faults.failed_offered_again") >= 1.0);
    let alerts = alert_texts(&s);
    assert!(
        alerts
            .iter()
            .any(|t| t.contains("failed on ugv-1: offered to")),
        "{alerts:?}"
    );
    // everything was done by the other two, and the failed pass went on from where it failed
    let tasks = ledger["tasks"].as_array().unwrap();
    assert!(
        tasks
            .iter()
            .filter(|t| t["label"]
                .as_str()
                .is_some_and(|l| l.starts_with("inter-row")))
            .all(|t| t["agent"] != "ugv-1"),
        "{ledger:#}"
    );
    assert!(
        tasks.iter().any(|t| t["segment"].is_array()),
        "no pass was cut to what ugv-1 left: {ledger:#}"
    );
}

#[test]
fn an_agent_frozen_past_its_lease_loses_its_work_and_rejoins_idle() {
    let mut h = Harness::fleet_with(&FLEET, DENSITY, &AGENT_ARGS);
    h.wait_until("ugv-1 works on a pass", Duration::from_secs(120), |s| {
        working(s, "ugv-1")
    });
    let ugv1 = h.group.get_mut("ugv-1").unwrap();
    ugv1.signal(Signal::SIGSTOP).unwrap();
    let (s, _) = h.wait_until(
        "ugv-1 offline and its passes handed on",
        Duration::from_secs(15),
        |s| {
            agent(s, "ugv-1").is_some_and(|a| a["online"] == false)
                && s["alerts"].as_array().is_some_and(|a| {
                    a.iter().any(|x| {
                        x["text"]
                            .as_str()
                            .is_some_and(|t| t.contains("of ugv-1 reassigned"))
                    })
                })
        },
    );
    let taken: Vec<String> = s["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["reassignments"].as_u64() >= Some(1) && t["state"] != "done")
        .map(|t| t["task"].as_str().unwrap().to_owned())
        .collect();
    assert!(!taken.is_empty(), "{:#}", s["tasks"]);
    // frozen well past the lease, then thawed: it comes back and is told its route is empty
    std::thread::sleep(Duration::from_millis(h.lease_ms));
    h.group
        .get_mut("ugv-1")
        .unwrap()
        .signal(Signal::SIGCONT)
        .unwrap();
    // (a few seconds later the coordinator may share other work out to it again)
    h.wait_until(
        "ugv-1 back, on none of its old work",
        Duration::from_secs(20),
        |s| {
            agent(s, "ugv-1").is_some_and(|a| {
                let task = a["last_status"]["task"].as_str();
                a["online"] == true
                    && harness::fresh(a, 1500)
                    && task.is_none_or(|t| !taken.iter().any(|x| x == t))
            })
        },
    );
    let (s, ledger) = mission_completes_exactly_once(&mut h, Duration::from_secs(400));
    // what was taken from ugv-1 was done by another vehicle, whatever ugv-1 said after its thaw
    for t in ledger["tasks"].as_array().unwrap() {
        if taken.iter().any(|id| t["task"] == id.as_str()) {
            assert_ne!(t["agent"], "ugv-1", "{t}");
        }
    }
    assert!(figure(&s, "faults.vehicles_lost") >= 1.0);
    assert!(figure(&s, "faults.vehicles_rejoined") >= 1.0);
}

#[test]
fn a_survey_aircraft_frozen_past_its_lease_comes_back_and_finishes_the_survey() {
    // a lapsed lease is not a lost aircraft: the survey waits for it (SURVEY_RETURN_GRACE_MS)
    let fleet = [("uav-1", "fixed-wing"), ("quad-1", "quadrotor")];
    let mut h = Harness::fleet_with(&fleet, DENSITY, &AGENT_ARGS);
    h.wait_until("uav-1 flies the survey", Duration::from_secs(60), |s| {
        s["mission"]["phase"] == "survey"
            && agent(s, "uav-1").is_some_and(|a| a["last_status"]["state"] == "working")
    });
    h.group
        .get_mut("uav-1")
        .unwrap()
        .signal(Signal::SIGSTOP)
        .unwrap();
    h.wait_until("uav-1 offline", Duration::from_secs(15), |s| {
        agent(s, "uav-1").is_some_and(|a| a["online"] == false)
    });
    h.group
        .get_mut("uav-1")
        .unwrap()
        .signal(Signal::SIGCONT)
        .unwrap();
    let (s, _) = h.wait_until("the survey ends", Duration::from_secs(90), |s| {
        let phases = s["mission"]["phases"].as_array();
        phases
            .and_then(|p| p.iter().find(|p| p["phase"] == "survey"))
            .is_some_and(|p| p["state"] != "running" && p["state"] != "pending")
    });
    let phases = s["mission"]["phases"].as_array().unwrap();
    let survey = phases.iter().find(|p| p["phase"] == "survey").unwrap();
    assert_eq!(survey["state"], "done", "{survey}");
    assert!(
        survey["figures"]["captures"].as_f64() >= Some(50.0),
        "{survey}"
    );
}

#[test]
fn the_coordinator_killed_during_in_field_work_and_restarted_carries_on() {
    let mut h = Harness::fleet_with(&FLEET, DENSITY, &AGENT_ARGS);
    let (before, _) = h.wait_until(
        "in-field work under way with a pass done",
        Duration::from_secs(180),
        |s| in_field_running(s) && passes_done(s) >= 1,
    );
    let done_before = passes_done(&before);
    h.group
        .get_mut("coordinator")
        .unwrap()
        .signal(Signal::SIGKILL)
        .unwrap();
    // the agents carry on without it for a while
    std::thread::sleep(Duration::from_secs(3));
    h.restart_coordinator();
    let (after, _) = h.wait_until(
        "the restarted coordinator answers with the mission resumed",
        Duration::from_secs(20),
        |s| s["mission"]["started_ms"] == before["mission"]["started_ms"],
    );
    // nothing done before the crash is forgotten
    assert!(passes_done(&after) >= done_before, "{:#}", after["tasks"]);
    let (s, ledger) = mission_completes_exactly_once(&mut h, Duration::from_secs(400));
    assert_eq!(ledger["coordinator_restarts"], 1, "{ledger:#}");
    assert_eq!(figure(&s, "faults.coordinator_restarts"), 1.0);
    let log = std::fs::read_to_string(h.logs().join("coordinator.log")).unwrap_or_default();
    assert!(log.contains("mission resumed from the ledger"), "{log}");
}

// The cut moves the UGVs' passes around, so a UGV's next sortie can start mid-row or in the
// other headland: its route then begins with transit legs (agents/runtime/src/field.rs).
#[test]
fn a_link_cut_for_ten_seconds_delays_the_mission_but_loses_nothing() {
    let (mut h, link) = Harness::fleet_via_proxy(&FLEET, DENSITY, &AGENT_ARGS);
    h.wait_until("ugv-1 works on a pass", Duration::from_secs(120), |s| {
        working(s, "ugv-1")
    });
    link.cut();
    h.wait_until(
        "the coordinator sees the agents gone",
        Duration::from_secs(10),
        |s| {
            FLEET
                .iter()
                .all(|(id, _)| agent(s, id).is_some_and(|a| a["online"] == false))
        },
    );
    std::thread::sleep(Duration::from_secs(8));
    link.restore();
    h.wait_until("every agent back", Duration::from_secs(30), |s| {
        FLEET
            .iter()
            .all(|(id, _)| agent(s, id).is_some_and(|a| a["online"] == true))
    });
    let (s, _) = mission_completes_exactly_once(&mut h, Duration::from_secs(400));
    assert!(figure(&s, "faults.vehicles_lost") >= 3.0);
    assert!(figure(&s, "faults.vehicles_rejoined") >= 3.0);
    drop(link);
}

// The surviving UGV is handed the dead one's passes while it is mid-row, in directions that do
// not alternate with its own: it leaves its inter-row, crosses the field where a pass starts in
// the other headland, and finishes them all.
#[test]
fn two_agents_killed_at_once_leave_one_of_each_kind_to_finish() {
    let fleet = [
        ("ugv-1", "ugv4ws"),
        ("ugv-2", "ugv4ws"),
        ("quad-1", "quadrotor"),
        ("quad-2", "quadrotor"),
    ];
    let mut h = Harness::fleet_with(&fleet, DENSITY, &AGENT_ARGS);
    h.wait_until("ugv-1 and quad-1 at work", Duration::from_secs(120), |s| {
        working(s, "ugv-1") && working(s, "quad-1")
    });
    for id in ["ugv-1", "quad-1"] {
        h.group
            .get_mut(id)
            .unwrap()
            .signal(Signal::SIGKILL)
            .unwrap();
    }
    let (s, ledger) = mission_completes_exactly_once(&mut h, Duration::from_secs(500));
    assert_eq!(figure(&s, "faults.vehicles_lost"), 2.0);
    // the killed ones finished nothing after their death: every pass they did not finish went on
    for t in ledger["tasks"].as_array().unwrap() {
        if t["reassignments"].as_u64() >= Some(1) {
            assert!(
                t["agent"] == "ugv-2" || t["agent"] == "quad-2",
                "a pass moved to a dead vehicle: {t}"
            );
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_and_replayed_out_of_order_events_change_nothing() {
    let h = tokio::task::spawn_blocking(|| Harness::fleet_with(&FLEET, DENSITY, &AGENT_ARGS))
        .await
        .unwrap();
    let session = harness::client_session(&h.endpoint).await;
    let events_key = "vigna/test/agent/ugv-1/events";
    // listen to ugv-1's real events until it has finished a pass
    let sub = session.declare_subscriber(events_key).await.unwrap();
    let h = tokio::task::spawn_blocking(move || {
        h.wait_until("ugv-1 finished a pass", Duration::from_secs(180), |s| {
            s["tasks"].as_array().is_some_and(|t| {
                t.iter()
                    .any(|t| t["agent"] == "ugv-1" && t["state"] == "done")
            })
        });
        h
    })
    .await
    .unwrap();
    let mut seen: Vec<Vec<u8>> = Vec::new();
    while let Ok(Some(sample)) = sub.try_recv() {
        seen.push(sample.payload().to_bytes().to_vec());
    }
    assert!(seen.len() >= 2, "only {} events of ugv-1 seen", seen.len());
    let real: Vec<vigna_wire::messages::AgentEvent> = seen
        .iter()
        .filter_map(|b| vigna_wire::decode(b).ok())
        .collect();
    // garbage, then every real event again newest first, then one under another agent's name
    let mut injected: Vec<Vec<u8>> = vec![
        vec![],
        vec![0xde, 0xad],
        vec![vigna_wire::WIRE_VERSION],
        vec![9, 1, 2, 3],
        seen[0][..seen[0].len() / 2].to_vec(),
    ];
    injected.extend(seen.iter().rev().cloned());
    let mut forged = real[0].clone();
    forged.agent = vigna_domain::AgentId::new("ugv-2").unwrap();
    injected.push(vigna_wire::encode(&forged).unwrap());
    for bytes in &injected {
        session
            .put(events_key, bytes.clone())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .unwrap();
    }
    let replayed = seen.len() as f64;
    session.close().await.unwrap();
    tokio::task::spawn_blocking(move || {
        let mut h = h;
        let (s, _) = mission_completes_exactly_once(&mut h, Duration::from_secs(400));
        assert!(
            s["dropped"]["events"].as_u64() >= Some(6),
            "{}",
            s["dropped"]
        );
        assert!(
            figure(&s, "faults.events_duplicate") >= replayed,
            "{replayed} events replayed"
        );
    })
    .await
    .unwrap();
}
