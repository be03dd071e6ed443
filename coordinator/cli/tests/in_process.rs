//! The in-process tier, between the coordinator core's unit tests (no zenoh) and the
//! multi-process tests in `tests/`: the coordinator's and the agents' runtimes in this one
//! process, each on a zenoh session of its own over loopback, with the clock and the shutdown
//! signal in the test's hands.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use vigna_cli::command::agent::{AgentArgs, prepare};
use vigna_cli::supervisor::free_port;
use vigna_coordinator::config::FleetConfig;
use vigna_coordinator::runtime::CoordinatorSetup;
use vigna_domain::{FleetId, ScenarioSpec};
use vigna_net::{Clock, ManualClock, SessionSpec, SystemClock, build_config, get_one, profiles};
use vigna_wire::FleetKeys;
use vigna_wire::messages::{FleetStatus, Phase, PhaseState};

/// A small parcel: the Barolo boundary and terrain with five 40 m rows, so that the whole
/// mission takes seconds.
fn small_scenario(dir: &Path) -> std::path::PathBuf {
    let mut spec = ScenarioSpec::barolo();
    spec.name = "barolo-small".into();
    spec.rows.count = 5;
    spec.rows.length_m = 40.0;
    let path = dir.join("scenario.toml");
    std::fs::write(&path, spec.to_toml()).unwrap();
    path
}

struct Process {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Process {
    async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let done = tokio::time::timeout(Duration::from_secs(20), self.task).await;
        assert!(
            matches!(done, Ok(Ok(Ok(())))),
            "did not stop cleanly: {done:?}"
        );
    }
}

fn stop_signal() -> (
    tokio::sync::oneshot::Sender<()>,
    impl std::future::Future<Output = ()>,
) {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    (tx, async {
        let _ = rx.await;
    })
}

async fn coordinator(dir: &Path, fleet_toml: &str, clock: Arc<dyn Clock>) -> (String, Process) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port().unwrap());
    let fleet_file = dir.join("fleet.toml");
    std::fs::write(&fleet_file, fleet_toml).unwrap();
    let fleet = FleetConfig::load(&fleet_file).unwrap();
    let scenario = fleet.scenario().unwrap();
    let config = build_config(
        profiles::COORDINATOR,
        &SessionSpec {
            listen: vec![endpoint.clone()],
            ..Default::default()
        },
    )
    .unwrap();
    let session = vigna_net::open(config).await.unwrap();
    let (journal, resume) = match vigna_coordinator::journal::open(
        &dir.join("ledger.redb"),
        &fleet.fleet,
        false,
        clock.now_ms(),
    )
    .unwrap()
    {
        vigna_coordinator::journal::Opened::New { journal, .. } => (journal, vec![]),
        vigna_coordinator::journal::Opened::Resumed { journal, records } => (journal, records),
    };
    let setup = CoordinatorSetup {
        fleet,
        scenario,
        plot_dir: None,
        dashboard: None,
        journal,
        resume,
    };
    let (tx, stop) = stop_signal();
    let task = tokio::spawn(vigna_coordinator::runtime::run(session, setup, clock, stop));
    (
        endpoint,
        Process {
            stop: Some(tx),
            task,
        },
    )
}

fn agent(dir: &Path, endpoint: &str, id: &str, kind: &str, slot: usize) -> Process {
    let scenario = dir.join("scenario.toml");
    let cache = dir.join("cache");
    let args = AgentArgs::try_parse_from([
        "vigna-agent",
        "--kind",
        kind,
        "--id",
        id,
        "--fleet",
        "inproc",
        "--connect",
        endpoint,
        "--slot",
        &slot.to_string(),
        "--time-scale",
        "40",
        "--cache-dir",
        &cache.display().to_string(),
        "--scenario",
        &scenario.display().to_string(),
    ])
    .unwrap();
    let a = prepare(args).unwrap();
    let (tx, stop) = stop_signal();
    let task = tokio::spawn(vigna_agents::runtime::run(
        vigna_net::open(a.config),
        a.setup,
        a.plant,
        Arc::new(SystemClock),
        stop,
    ));
    Process {
        stop: Some(tx),
        task,
    }
}

async fn observer(endpoint: &str) -> zenoh::Session {
    let config = build_config(
        profiles::CLIENT,
        &SessionSpec {
            connect: vec![endpoint.to_string()],
            ..Default::default()
        },
    )
    .unwrap();
    vigna_net::open(config).await.unwrap()
}

/// Polls the fleet status until `pred` holds; panics with the last status after `limit`.
async fn wait_for(
    session: &zenoh::Session,
    limit: Duration,
    what: &str,
    pred: impl Fn(&FleetStatus) -> bool,
) -> FleetStatus {
    let key = FleetKeys::new(&FleetId::new("inproc").unwrap()).status();
    let t0 = Instant::now();
    let mut last = None;
    while t0.elapsed() < limit {
        if let Ok(Some(s)) = get_one::<FleetStatus>(session, &key, Duration::from_secs(1)).await {
            if pred(&s) {
                return s;
            }
            last = Some(s);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!(
        "not {what} within {limit:?}; last status: {:#?}",
        last.map(|s| (s.mission, s.tasks))
    );
}

const FLEET: &str = r#"
fleet = "inproc"
scenario = "scenario.toml"
wait_for_fleet_s = 30.0
map_density_per_m2 = 30.0
[[vehicle]]
id = "uav-1"
kind = "fixed-wing"
[[vehicle]]
id = "ugv-1"
kind = "ugv4ws"
[[vehicle]]
id = "quad-1"
kind = "quadrotor"
"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_whole_mission_runs_in_one_process() {
    let dir = tempfile::tempdir().unwrap();
    small_scenario(dir.path());
    let (endpoint, coord) = coordinator(dir.path(), FLEET, Arc::new(SystemClock)).await;
    let agents = [
        agent(dir.path(), &endpoint, "uav-1", "fixed-wing", 0),
        agent(dir.path(), &endpoint, "ugv-1", "ugv4ws", 1),
        agent(dir.path(), &endpoint, "quad-1", "quadrotor", 2),
    ];
    let watch = observer(&endpoint).await;
    let s = wait_for(&watch, Duration::from_secs(240), "finished", |s| {
        s.mission.finished
    })
    .await;
    let state = |p: Phase| {
        s.mission
            .phases
            .iter()
            .find(|r| r.phase == p)
            .map(|r| r.state.clone())
    };
    for p in Phase::ALL {
        assert_eq!(state(p), Some(PhaseState::Done), "{p:?}: {:#?}", s.mission);
    }
    let passes: Vec<_> = s
        .tasks
        .iter()
        .filter(|t| t.label.starts_with("inter-row"))
        .collect();
    assert_eq!(passes.len(), 4, "five rows make four inter-rows");
    assert!(
        passes
            .iter()
            .all(|t| t.state == vigna_wire::messages::TaskState::Done)
    );
    // by the in-field vehicles (on four short passes the quadrotor alone may be quickest)
    assert!(
        passes
            .iter()
            .all(|t| t.agent.as_ref().is_some_and(|a| a.as_str() != "uav-1")),
        "{passes:#?}"
    );
    watch.close().await.unwrap();
    for a in agents {
        a.stop().await;
    }
    coord.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_minutes_of_waiting_for_the_fleet_pass_in_a_moment_on_a_manual_clock() {
    let dir = tempfile::tempdir().unwrap();
    small_scenario(dir.path());
    let fleet = r#"
fleet = "inproc"
scenario = "scenario.toml"
wait_for_fleet_s = 600.0
map_density_per_m2 = 0.0
[[vehicle]]
id = "ugv-1"
kind = "ugv4ws"
[[vehicle]]
id = "quad-1"
kind = "quadrotor"
"#;
    let clock = Arc::new(ManualClock::new(1_700_000_000_000));
    let (endpoint, coord) = coordinator(dir.path(), fleet, clock.clone()).await;
    // only one of the two vehicles comes
    let ugv = agent(dir.path(), &endpoint, "ugv-1", "ugv4ws", 0);
    let watch = observer(&endpoint).await;
    let s = wait_for(&watch, Duration::from_secs(30), "ugv-1 online", |s| {
        s.agents
            .iter()
            .any(|a| a.agent.as_str() == "ugv-1" && a.online)
    })
    .await;
    assert!(
        s.mission.started_ms.is_none(),
        "started before its deadline"
    );
    // a second of real time later the mission still waits: its clock has not moved
    tokio::time::sleep(Duration::from_secs(1)).await;
    let s = wait_for(&watch, Duration::from_secs(5), "answering", |_| true).await;
    assert!(s.mission.started_ms.is_none());
    clock.advance(Duration::from_secs(601));
    let t0 = Instant::now();
    let s = wait_for(&watch, Duration::from_secs(5), "started", |s| {
        s.mission.started_ms.is_some()
    })
    .await;
    assert!(t0.elapsed() < Duration::from_secs(5));
    assert!(s.mission.started_ms >= Some(1_700_000_600_000));
    watch.close().await.unwrap();
    ugv.stop().await;
    coord.stop().await;
}
