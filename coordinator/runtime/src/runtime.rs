//! The coordinator's zenoh runtime: one event loop over the queries it serves, the agents'
//! status and events, their liveliness, and a mission tick. It takes its session, clock and
//! shutdown signal as arguments.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use tracing::{debug, info, warn};
use vigna_domain::{AgentId, Scenario, VineyardMap};
use vigna_net::{Clock, reply};
use vigna_wire::messages::{
    AgentEvent, AgentStatus, EventBody, FleetStatus, MapResource, Phase, PhaseState,
};
use vigna_wire::{AgentKey, FleetKeys, MapSelector, decode, encode, map_hash};
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};

use crate::config::FleetConfig;
use crate::fleet::{FleetBook, PresenceChange};
use crate::map_phase::{BuiltMap, build_from_simulated_cloud};
use crate::mission::{Mission, unavailable_reason};
use crate::prior_map::prior_map;

/// Everything the coordinator needs besides its session, clock and shutdown signal.
pub struct CoordinatorSetup {
    pub fleet: FleetConfig,
    pub scenario: Scenario,
}

/// What the loop reacts to.
enum Event {
    MapBuilt(Result<BuiltMap, String>),
    MissionQuery(Query),
    StatusQuery(Query),
    MapQuery(Query),
    Status(Sample),
    AgentReport(Sample),
    Liveliness(Sample),
    Tick,
    Shutdown,
}

struct State {
    scenario: Arc<Scenario>,
    map_density: f64,
    /// Where a finished map build is sent back to the loop.
    map_built: tokio::sync::mpsc::Sender<Result<BuiltMap, String>>,
    map_build_running: bool,
    keys: FleetKeys,
    book: FleetBook,
    mission: Mission,
    maps: Vec<MapResource>,
    published_revision: Option<u64>,
    /// Highest (incarnation, seq) applied per agent: events are applied at most once.
    applied: std::collections::BTreeMap<AgentId, (u64, u64)>,
    captures: u64,
    started_ms: u64,
    wait_ms: u64,
}

fn log_drop(count: u64, what: &str, key: &str, why: &str) {
    // The first few and then every hundredth, so a flood cannot drown the log.
    if count <= 5 || count.is_multiple_of(100) {
        warn!(key, total = count, "dropped {what}: {why}");
    }
}

impl State {
    fn fleet_status(&self, now_ms: u64) -> FleetStatus {
        FleetStatus {
            mission: self.mission.status().clone(),
            agents: self.book.entries(now_ms),
            tasks: vec![],
            alerts: vec![],
            dropped: self.book.dropped,
            now_ms,
        }
    }

    fn map(&self, sel: MapSelector) -> Option<&MapResource> {
        match sel {
            MapSelector::Latest => self.maps.last(),
            MapSelector::Version(v) => self.maps.iter().find(|m| m.map.version == v),
        }
    }

    fn publish_map(&mut self, map: VineyardMap) {
        let hash = map_hash(&map);
        info!(
            version = map.version,
            rows = map.rows.len(),
            hash = &hash[..12],
            "map published"
        );
        self.mission.set_map(map.version, hash.clone());
        self.maps.push(MapResource { hash, map });
    }

    fn on_map_built(&mut self, result: Result<BuiltMap, String>, now_ms: u64) {
        self.map_build_running = false;
        match result {
            Ok(built) => {
                let mut map = built.map;
                map.version = self.maps.last().map_or(1, |m| m.map.version + 1);
                info!(rows = map.rows.len(), "map build done");
                self.publish_map(map);
                self.mission.set_figures(Phase::MapBuild, built.figures);
                self.mission
                    .set_phase(Phase::MapBuild, PhaseState::Done, 1.0);
            }
            Err(e) => {
                warn!("map build failed: {e}");
                self.mission
                    .set_phase(Phase::MapBuild, PhaseState::Failed(e), 0.0);
            }
        }
        self.tick(now_ms);
    }

    fn on_status(&mut self, sample: &Sample, now_ms: u64) {
        let key = sample.key_expr().as_str();
        let Some((agent, AgentKey::Status)) = self.keys.parse_agent_key(key) else {
            self.book.dropped.other += 1;
            return log_drop(
                self.book.dropped.other,
                "sample",
                key,
                "not an agent status key",
            );
        };
        if sample.kind() == SampleKind::Delete {
            return;
        }
        match decode::<AgentStatus>(&sample.payload().to_bytes()) {
            Ok(status) => {
                if let Err(why) = self.book.record_status(&agent, status, now_ms) {
                    log_drop(self.book.dropped.status, "status", key, &why);
                }
            }
            Err(e) => {
                self.book.dropped.status += 1;
                log_drop(self.book.dropped.status, "status", key, &e.to_string());
            }
        }
    }

    fn on_event(&mut self, sample: &Sample) {
        let key = sample.key_expr().as_str();
        let agent = match self.keys.parse_agent_key(key) {
            Some((agent, AgentKey::Events)) => agent,
            _ => {
                self.book.dropped.other += 1;
                return log_drop(
                    self.book.dropped.other,
                    "sample",
                    key,
                    "not an agent events key",
                );
            }
        };
        let event = match decode::<AgentEvent>(&sample.payload().to_bytes()) {
            Ok(e) if e.agent == agent => e,
            Ok(e) => {
                self.book.dropped.events += 1;
                return log_drop(
                    self.book.dropped.events,
                    "event",
                    key,
                    &format!("event from {} on {agent}'s key", e.agent),
                );
            }
            Err(e) => {
                self.book.dropped.events += 1;
                return log_drop(self.book.dropped.events, "event", key, &e.to_string());
            }
        };
        let stamp = (event.incarnation, event.seq);
        if self.applied.get(&agent).is_some_and(|&last| stamp <= last) {
            debug!(%agent, seq = event.seq, "duplicate event ignored");
            return;
        }
        self.applied.insert(agent.clone(), stamp);
        match &event.body {
            EventBody::SurveyCapture(_) => self.captures += 1,
            other => info!(%agent, seq = event.seq, "event: {other:?}"),
        }
    }

    fn on_liveliness(&mut self, sample: &Sample, now_ms: u64) {
        let key = sample.key_expr().as_str();
        let Some((agent, AgentKey::Alive)) = self.keys.parse_agent_key(key) else {
            return debug!(key, "liveliness token outside the agent key space ignored");
        };
        match self
            .book
            .set_presence(&agent, sample.kind() == SampleKind::Put, now_ms)
        {
            Some(PresenceChange::Joined(a)) => info!(agent = %a, "agent online"),
            Some(PresenceChange::Left(a)) => warn!(agent = %a, "agent offline"),
            None => {}
        }
    }

    /// Moves the mission on: waits for the fleet (or its deadline), then runs each phase this
    /// build has and reports the others as not run.
    fn tick(&mut self, now_ms: u64) {
        if !self.mission.started() {
            let (on, all) = self.book.expected_online();
            let waited = now_ms.saturating_sub(self.started_ms);
            if on < all && waited < self.wait_ms {
                return;
            }
            if on < all {
                warn!("starting the mission with {on} of {all} vehicles online after {waited} ms");
            } else {
                info!("all {all} vehicles online: mission starts");
            }
            self.mission.start(now_ms);
        }
        while let Some(phase) = self.mission.next_pending() {
            if phase == Phase::MapBuild && self.map_density > 0.0 {
                if !self.map_build_running {
                    self.map_build_running = true;
                    info!(
                        density = self.map_density,
                        "map build: simulated cloud of the whole parcel (no survey captures)"
                    );
                    self.mission.set_phase(phase, PhaseState::Running, 0.0);
                    let (scenario, density, tx) = (
                        self.scenario.clone(),
                        self.map_density,
                        self.map_built.clone(),
                    );
                    tokio::task::spawn_blocking(move || {
                        let _ = tx.blocking_send(build_from_simulated_cloud(&scenario, density, 1));
                    });
                }
                return;
            }
            info!(
                phase = phase.as_str(),
                "phase not run: {}",
                unavailable_reason(phase)
            );
            self.mission.set_phase(
                phase,
                PhaseState::NotRun(unavailable_reason(phase).into()),
                0.0,
            );
        }
        if self.map_build_running {
            return;
        }
        if self.mission.finish_if_concluded(now_ms)
            && self.published_revision != Some(self.mission.revision())
        {
            info!("mission finished");
        }
    }
}

/// Runs the coordinator until `shutdown` resolves.
pub async fn run(
    session: zenoh::Session,
    setup: CoordinatorSetup,
    clock: Arc<dyn Clock>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<()> {
    let keys = FleetKeys::new(&setup.fleet.fleet);
    let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let mission_q = session
        .declare_queryable(keys.mission())
        .await
        .map_err(z)
        .context("declaring the mission queryable")?;
    let status_q = session
        .declare_queryable(keys.status())
        .await
        .map_err(z)
        .context("declaring the status queryable")?;
    let map_q = session
        .declare_queryable(keys.map_any())
        .complete(true)
        .await
        .map_err(z)
        .context("declaring the map queryable")?;
    let status_sub = session
        .declare_subscriber(keys.every_agent(AgentKey::Status))
        .await
        .map_err(z)?;
    let events_sub = session
        .declare_subscriber(keys.every_agent(AgentKey::Events))
        .await
        .map_err(z)?;
    let alive_sub = session
        .liveliness()
        .declare_subscriber(keys.every_agent(AgentKey::Alive))
        .history(true)
        .await
        .map_err(z)?;

    let now = clock.now_ms();
    let expected = setup.fleet.vehicles.iter().map(|v| (v.id.clone(), v.kind));
    let (map_built_tx, mut map_built_rx) = tokio::sync::mpsc::channel(1);
    let mut state = State {
        scenario: Arc::new(setup.scenario.clone()),
        map_density: setup.fleet.map_density_per_m2,
        map_built: map_built_tx,
        map_build_running: false,
        book: FleetBook::new(expected),
        mission: Mission::new(setup.fleet.fleet.clone(), &setup.scenario.spec.name),
        maps: vec![],
        published_revision: None,
        applied: Default::default(),
        captures: 0,
        started_ms: now,
        wait_ms: (setup.fleet.wait_for_fleet_s * 1000.0) as u64,
        keys: keys.clone(),
    };
    state.publish_map(prior_map(&setup.scenario, 1, 2.0));
    info!(fleet = %setup.fleet.fleet, vehicles = setup.fleet.vehicles.len(), "coordinator ready");

    let mut ticker = tokio::time::interval(Duration::from_millis(100));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    loop {
        let event = tokio::select! {
            q = mission_q.recv_async() => q.map(Event::MissionQuery).unwrap_or(Event::Shutdown),
            q = status_q.recv_async() => q.map(Event::StatusQuery).unwrap_or(Event::Shutdown),
            q = map_q.recv_async() => q.map(Event::MapQuery).unwrap_or(Event::Shutdown),
            s = status_sub.recv_async() => s.map(Event::Status).unwrap_or(Event::Shutdown),
            s = events_sub.recv_async() => s.map(Event::AgentReport).unwrap_or(Event::Shutdown),
            s = alive_sub.recv_async() => s.map(Event::Liveliness).unwrap_or(Event::Shutdown),
            Some(r) = map_built_rx.recv() => Event::MapBuilt(r),
            _ = ticker.tick() => Event::Tick,
            () = &mut shutdown => Event::Shutdown,
        };
        let now = clock.now_ms();
        match event {
            Event::MissionQuery(q) => reply(&q, &keys.mission(), state.mission.status()).await,
            Event::StatusQuery(q) => reply(&q, &keys.status(), &state.fleet_status(now)).await,
            Event::MapQuery(q) => {
                let key = q.key_expr().as_str().to_owned();
                match keys.parse_map_key(&key).and_then(|sel| state.map(sel)) {
                    // Reply on the key asked for: `map/latest` is answered on `map/latest`.
                    Some(map) => reply(&q, &key, map).await,
                    None => debug!(key, "no such map"),
                }
            }
            Event::Status(s) => state.on_status(&s, now),
            Event::AgentReport(s) => state.on_event(&s),
            Event::Liveliness(s) => state.on_liveliness(&s, now),
            Event::Tick => state.tick(now),
            Event::MapBuilt(r) => state.on_map_built(r, now),
            Event::Shutdown => break,
        }
        if state.published_revision != Some(state.mission.revision()) {
            match encode(state.mission.status()) {
                Ok(bytes) => {
                    if let Err(e) = session.put(keys.mission(), bytes).await {
                        warn!("cannot publish the mission: {e}");
                    }
                }
                Err(e) => warn!("cannot encode the mission: {e}"),
            }
            state.published_revision = Some(state.mission.revision());
        }
    }
    info!(captures = state.captures, "coordinator stopping");
    session.close().await.map_err(z)?;
    Ok(())
}
