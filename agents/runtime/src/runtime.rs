//! The agent's zenoh runtime: it steps its vehicle plant, publishes and serves its status,
//! declares its liveliness token, follows the mission for new map versions, fetches, verifies and
//! caches them, and answers task assignments. It takes its session (as a future: the router may
//! not be up yet), its clock and its shutdown signal as arguments.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use tracing::{debug, info, warn};
use vigna_domain::{AgentId, Enu, FleetId, LocalFrame, VehicleKind};
use vigna_net::{Clock, NetError, get_one, reply};
use vigna_wire::messages::{
    AgentEvent, AgentState, AgentStatus, EventBody, MapResource, MissionStatus, Pose,
    TaskAssignment,
};
use vigna_wire::{AgentKey, FleetKeys, decode, encode};
use zenoh::query::Query;
use zenoh::sample::Sample;

use crate::map_cache::{MapCache, verify};
use crate::plant::VehiclePlant;

/// Everything an agent needs besides its session, clock and shutdown signal.
pub struct AgentSetup {
    pub id: AgentId,
    pub kind: VehicleKind,
    pub fleet: FleetId,
    pub status_rate_hz: f64,
    /// Simulated seconds per wall-clock second.
    pub time_scale: f64,
    pub cache: MapCache,
    /// The local frame positions are reported in (WGS84 alongside ENU).
    pub frame: LocalFrame,
}

enum Event {
    Tick,
    StatusQuery(Query),
    Mission(Sample),
    Task(Sample),
    MapFetched(Result<MapResource, String>),
    MissionReply(MissionStatus),
    Shutdown,
}

struct Agent {
    setup: AgentSetup,
    plant: Box<dyn VehiclePlant>,
    incarnation: u64,
    seq: u64,
    event_seq: u64,
    sim_time_s: f64,
    map: Option<MapResource>,
    /// The newest map version the mission announced, and whether a fetch is under way.
    announced: Option<(u64, String)>,
    fetching: bool,
    task_epoch: u64,
    figures: BTreeMap<String, f64>,
}

impl Agent {
    fn status(&self) -> AgentStatus {
        let s = self.plant.state();
        let state = if self.map.is_none() {
            AgentState::Starting
        } else {
            AgentState::Idle
        };
        AgentStatus {
            agent: self.setup.id.clone(),
            kind: self.setup.kind,
            incarnation: self.incarnation,
            seq: self.seq,
            sim_time_s: self.sim_time_s,
            state,
            task: None,
            task_epoch: self.task_epoch,
            progress: 0.0,
            battery: s.battery as f32,
            pose: Pose {
                enu: s.position,
                geo: self.setup.frame.to_geo(s.position),
                yaw_deg: s.yaw_rad.to_degrees(),
            },
            speed_mps: s.speed_mps,
            map_version: self.map.as_ref().map(|m| m.map.version),
            held_events: 0,
            figures: self.figures.clone(),
        }
    }

    fn event(&mut self, body: EventBody) -> AgentEvent {
        self.event_seq += 1;
        AgentEvent {
            agent: self.setup.id.clone(),
            incarnation: self.incarnation,
            seq: self.event_seq,
            sim_time_s: self.sim_time_s,
            body,
        }
    }

    /// Whether the announced map is newer than the one held.
    fn wants_map(&self) -> Option<u64> {
        let (v, _) = self.announced.as_ref()?;
        let held = self.map.as_ref().map(|m| m.map.version);
        (held != Some(*v) && !self.fetching).then_some(*v)
    }

    fn on_mission(&mut self, mission: &MissionStatus) {
        if let (Some(v), Some(h)) = (mission.map_version, &mission.map_hash) {
            self.announced = Some((v, h.clone()));
        }
    }

    fn on_map(&mut self, resource: MapResource) {
        if let Err(why) = verify(&resource) {
            return warn!("refused map: {why}");
        }
        if let Some((v, h)) = &self.announced
            && *v == resource.map.version
            && h != &resource.hash
        {
            return warn!(
                version = v,
                "refused map: hash differs from the mission's announcement"
            );
        }
        info!(
            version = resource.map.version,
            rows = resource.map.rows.len(),
            "map received"
        );
        if let Err(e) = self.setup.cache.store(&resource) {
            warn!("{e}");
        }
        self.map = Some(resource);
    }
}

/// Runs the agent until `shutdown` resolves.
pub async fn run(
    session: impl Future<Output = Result<zenoh::Session, NetError>>,
    setup: AgentSetup,
    plant: Box<dyn VehiclePlant>,
    clock: Arc<dyn Clock>,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<()> {
    let keys = FleetKeys::new(&setup.fleet);
    let map = match setup.cache.load() {
        Ok(Some(m)) => {
            info!(version = m.map.version, path = %setup.cache.path().display(), "starting from the cached map");
            Some(m)
        }
        Ok(None) => None,
        Err(e) => {
            warn!("{e}; starting without a map");
            None
        }
    };
    let mut agent = Agent {
        plant,
        incarnation: clock.now_ms(),
        seq: 0,
        event_seq: 0,
        sim_time_s: 0.0,
        map,
        announced: None,
        fetching: false,
        task_epoch: 0,
        figures: BTreeMap::new(),
        setup,
    };
    let period = Duration::from_secs_f64(1.0 / agent.setup.status_rate_hz.clamp(0.1, 100.0));
    let dt_sim = period.as_secs_f64() * agent.setup.time_scale;
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    tokio::pin!(session);

    // Until the router answers, the vehicle keeps running on its own.
    let session = loop {
        tokio::select! {
            s = &mut session => break s?,
            _ = ticker.tick() => {
                agent.plant.step(dt_sim);
                agent.sim_time_s += dt_sim;
            }
            () = &mut shutdown => return Ok(()),
        }
    };
    let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let id = agent.setup.id.clone();
    let status_key = keys.agent(&id, AgentKey::Status);
    let events_key = keys.agent(&id, AgentKey::Events);
    let _token = session
        .liveliness()
        .declare_token(keys.agent(&id, AgentKey::Alive))
        .await
        .map_err(z)?;
    let status_pub = session
        .declare_publisher(status_key.clone())
        .await
        .map_err(z)?;
    let status_q = session
        .declare_queryable(status_key.clone())
        .await
        .map_err(z)?;
    let mission_sub = session
        .declare_subscriber(keys.mission())
        .await
        .map_err(z)?;
    let task_sub = session
        .declare_subscriber(keys.agent(&id, AgentKey::Task))
        .await
        .map_err(z)?;
    let (fetched_tx, mut fetched_rx) = tokio::sync::mpsc::channel::<Result<MapResource, String>>(2);
    let (mission_tx, mut mission_rx) = tokio::sync::mpsc::channel::<MissionStatus>(2);
    info!(agent = %id, kind = %agent.setup.kind, "agent online");

    let mut ticks: u64 = 0;
    loop {
        let event = tokio::select! {
            _ = ticker.tick() => Event::Tick,
            q = status_q.recv_async() => q.map(Event::StatusQuery).unwrap_or(Event::Shutdown),
            s = mission_sub.recv_async() => s.map(Event::Mission).unwrap_or(Event::Shutdown),
            s = task_sub.recv_async() => s.map(Event::Task).unwrap_or(Event::Shutdown),
            Some(r) = fetched_rx.recv() => Event::MapFetched(r),
            Some(m) = mission_rx.recv() => Event::MissionReply(m),
            () = &mut shutdown => Event::Shutdown,
        };
        match event {
            Event::Tick => {
                agent.plant.step(dt_sim);
                agent.sim_time_s += dt_sim;
                agent.seq += 1;
                match encode(&agent.status()) {
                    Ok(bytes) => {
                        if let Err(e) = status_pub.put(bytes).await {
                            debug!("status not published: {e}");
                        }
                    }
                    Err(e) => warn!("cannot encode status: {e}"),
                }
                ticks += 1;
                // Ask for the mission now and then while it has not announced a map we hold,
                // in case its last announcement came before we connected.
                let needs_mission = agent.announced.is_none() || agent.wants_map().is_some();
                if needs_mission && (ticks == 1 || ticks.is_multiple_of(10)) && !agent.fetching {
                    let (session, key, tx) = (session.clone(), keys.mission(), mission_tx.clone());
                    tokio::spawn(async move {
                        match get_one::<MissionStatus>(&session, &key, Duration::from_secs(2)).await
                        {
                            Ok(Some(m)) => {
                                let _ = tx.send(m).await;
                            }
                            Ok(None) => debug!("no coordinator answered the mission query"),
                            Err(e) => warn!("bad mission reply: {e}"),
                        }
                    });
                }
            }
            Event::StatusQuery(q) => reply(&q, &status_key, &agent.status()).await,
            Event::Mission(s) => match decode::<MissionStatus>(&s.payload().to_bytes()) {
                Ok(m) => agent.on_mission(&m),
                Err(e) => warn!("dropped mission sample: {e}"),
            },
            Event::Task(s) => match decode::<TaskAssignment>(&s.payload().to_bytes()) {
                Ok(a) if a.agent != id => warn!("dropped an assignment addressed to {}", a.agent),
                Ok(a) if a.epoch < agent.task_epoch => info!(
                    epoch = a.epoch,
                    held = agent.task_epoch,
                    "ignored a stale assignment"
                ),
                Ok(a) => {
                    agent.task_epoch = a.epoch;
                    if let Some(task) = a.task {
                        // No task executor is in this build yet (issues 3, 5, 6): refuse plainly.
                        let reason =
                            format!("this build has no executor for {} tasks", agent.setup.kind);
                        warn!(task = %task.id, "{reason}");
                        let ev = agent.event(EventBody::TaskFailed {
                            task: task.id,
                            epoch: a.epoch,
                            reason,
                        });
                        match encode(&ev) {
                            Ok(bytes) => {
                                if let Err(e) = session.put(&events_key, bytes).await {
                                    warn!("event not sent: {e}");
                                }
                            }
                            Err(e) => warn!("cannot encode event: {e}"),
                        }
                    }
                }
                Err(e) => warn!("dropped task sample: {e}"),
            },
            Event::MissionReply(m) => agent.on_mission(&m),
            Event::MapFetched(r) => {
                agent.fetching = false;
                match r {
                    Ok(m) => agent.on_map(m),
                    Err(e) => warn!("map fetch failed: {e}"),
                }
            }
            Event::Shutdown => break,
        }
        if let Some(v) = agent.wants_map() {
            agent.fetching = true;
            let (session, key, tx) = (session.clone(), keys.map(v), fetched_tx.clone());
            tokio::spawn(async move {
                let r = match get_one::<MapResource>(&session, &key, Duration::from_secs(10)).await
                {
                    Ok(Some(m)) => Ok(m),
                    Ok(None) => Err(format!("nobody answered {key}")),
                    Err(e) => Err(e),
                };
                let _ = tx.send(r).await;
            });
        }
    }
    info!(agent = %id, "agent stopping");
    drop(_token);
    session.close().await.map_err(z)?;
    Ok(())
}

/// Where a vehicle parks: `home` plus a few metres per vehicle so the fleet does not overlap.
pub fn parking_spot(home: [f64; 2], slot: usize, ground: f64) -> Enu {
    Enu::new(home[0] + 3.0 * slot as f64, home[1], ground)
}
