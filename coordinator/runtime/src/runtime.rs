//! The coordinator's zenoh shell: one event loop over the queries it serves, the agents'
//! status and events, their liveliness, finished map builds and a 100 ms tick. Queries are
//! answered from the core's state; everything else is decoded into an [`Input`] of the pure
//! core ([`crate::core::Coordinator`]), whose effects it carries out (the journal first, then
//! acknowledgements, the mission and the routes). It takes its session, clock and shutdown
//! signal as arguments.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use tracing::{debug, info, warn};

use vigna_domain::Scenario;
use vigna_net::{Clock, reply};
use vigna_wire::messages::{FleetStatus, MapResource};
use vigna_wire::{AgentKey, FleetKeys, encode};
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};

use crate::config::FleetConfig;
use crate::core::{Coordinator, Effect, Input};
pub use crate::core::{RESTART_GRACE_MS, initial_status};
use crate::journal::{Journal, Record};
use crate::map_phase::{BuiltMap, build_map_phase};

/// Everything the coordinator needs besides its session, clock and shutdown signal.
pub struct CoordinatorSetup {
    pub fleet: FleetConfig,
    pub scenario: Scenario,
    /// Where the map build's plots go (`map-rows.svg`, `map-grid.svg`), if anywhere.
    pub plot_dir: Option<PathBuf>,
    /// Where the browser dashboard reads the status and the map, if it runs.
    pub dashboard: Option<DashboardFeeds>,
    /// The mission journal on disk, and the records of the mission to resume (empty: a new one).
    pub journal: Journal,
    pub resume: Vec<Record>,
}

/// The sending ends of the dashboard's feed (see `vigna_dashboard::DashboardFeed`).
pub struct DashboardFeeds {
    pub status: tokio::sync::watch::Sender<Arc<FleetStatus>>,
    pub map: tokio::sync::watch::Sender<Option<Arc<MapResource>>>,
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

/// Writes the map build's plots into `dir` (made if missing); a failure is logged, not fatal.
fn write_plots(dir: &std::path::Path, plots: &[(&'static str, String)]) {
    if let Err(e) = std::fs::create_dir_all(dir) {
        warn!(dir = %dir.display(), "cannot make the plot folder: {e}");
        return;
    }
    for (name, svg) in plots {
        let path = dir.join(name);
        match std::fs::write(&path, svg) {
            Ok(()) => info!(plot = %path.display(), "map plot written"),
            Err(e) => warn!(plot = %path.display(), "cannot write the map plot: {e}"),
        }
    }
}

/// A zenoh error as an [`anyhow::Error`].
fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

type Queries = zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<Query>>;
type Samples = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>;

/// The queryables the coordinator serves and the subscribers it listens on (the fields in the
/// reverse order of their declaration, so that they are dropped last declared first).
struct Endpoints {
    alive_sub: Samples,
    events_sub: Samples,
    status_sub: Samples,
    map_q: Queries,
    status_q: Queries,
    mission_q: Queries,
}

impl Endpoints {
    /// Declares them on `session`, in this order.
    async fn declare(session: &zenoh::Session, keys: &FleetKeys) -> anyhow::Result<Self> {
        let mission_q = session
            .declare_queryable(keys.mission())
            .await
            .map_err(zerr)
            .context("declaring the mission queryable")?;
        let status_q = session
            .declare_queryable(keys.status())
            .await
            .map_err(zerr)
            .context("declaring the status queryable")?;
        let map_q = session
            .declare_queryable(keys.map_any())
            .complete(true)
            .await
            .map_err(zerr)
            .context("declaring the map queryable")?;
        let status_sub = session
            .declare_subscriber(keys.every_agent(AgentKey::Status))
            .await
            .map_err(zerr)?;
        let events_sub = session
            .declare_subscriber(keys.every_agent(AgentKey::Events))
            .await
            .map_err(zerr)?;
        let alive_sub = session
            .liveliness()
            .declare_subscriber(keys.every_agent(AgentKey::Alive))
            .history(true)
            .await
            .map_err(zerr)?;
        Ok(Self {
            mission_q,
            status_q,
            map_q,
            status_sub,
            events_sub,
            alive_sub,
        })
    }

    /// The next thing the loop reacts to.
    async fn next_event<F: Future<Output = ()>>(
        &self,
        map_built: &mut tokio::sync::mpsc::Receiver<Result<BuiltMap, String>>,
        ticker: &mut tokio::time::Interval,
        shutdown: &mut std::pin::Pin<&mut F>,
    ) -> Event {
        tokio::select! {
            q = self.mission_q.recv_async() => q.map(Event::MissionQuery).unwrap_or(Event::Shutdown),
            q = self.status_q.recv_async() => q.map(Event::StatusQuery).unwrap_or(Event::Shutdown),
            q = self.map_q.recv_async() => q.map(Event::MapQuery).unwrap_or(Event::Shutdown),
            s = self.status_sub.recv_async() => s.map(Event::Status).unwrap_or(Event::Shutdown),
            s = self.events_sub.recv_async() => s.map(Event::AgentReport).unwrap_or(Event::Shutdown),
            s = self.alive_sub.recv_async() => s.map(Event::Liveliness).unwrap_or(Event::Shutdown),
            Some(r) = map_built.recv() => Event::MapBuilt(r),
            _ = ticker.tick() => Event::Tick,
            () = shutdown.as_mut() => Event::Shutdown,
        }
    }
}

/// What became of one event.
enum Triaged {
    /// A query, answered from the state.
    Answered,
    /// An input of the core.
    Input(Input),
    /// The loop ends.
    Shutdown,
}

/// Answers a query from the core's state; turns everything else into an input of the core.
async fn triage(
    event: Event,
    keys: &FleetKeys,
    core: &Coordinator,
    map_replies: &mut vigna_net::ReplyCache,
    now: u64,
) -> Triaged {
    let input = match event {
        Event::MissionQuery(q) => {
            reply(&q, &keys.mission(), core.mission_status()).await;
            return Triaged::Answered;
        }
        Event::StatusQuery(q) => {
            reply(&q, &keys.status(), &core.fleet_status(now)).await;
            return Triaged::Answered;
        }
        Event::MapQuery(q) => {
            let key = q.key_expr().as_str().to_owned();
            match keys.parse_map_key(&key).and_then(|sel| core.map(sel)) {
                // Reply on the key asked for: `map/latest` is answered on `map/latest`.
                // Versions are immutable: each is encoded once, and the replies go out
                // from their own tasks while the loop goes on.
                Some(map) => {
                    let id = format!("{}:{}", map.map.version, map.hash);
                    map_replies.reply_in_background(q, key, &id, map);
                }
                None => debug!(key, "no such map"),
            }
            return Triaged::Answered;
        }
        // a deleted status (an agent's session closing) carries nothing
        Event::Status(s) if s.kind() == SampleKind::Delete => return Triaged::Answered,
        Event::Status(s) => Input::Status {
            key: s.key_expr().as_str().to_owned(),
            payload: s.payload().to_bytes().to_vec(),
        },
        Event::AgentReport(s) => Input::Event {
            key: s.key_expr().as_str().to_owned(),
            payload: s.payload().to_bytes().to_vec(),
        },
        Event::Liveliness(s) => Input::Presence {
            key: s.key_expr().as_str().to_owned(),
            present: s.kind() == SampleKind::Put,
        },
        Event::MapBuilt(r) => Input::MapBuilt(r.map(Box::new)),
        Event::Tick => Input::Tick,
        Event::Shutdown => return Triaged::Shutdown,
    };
    Triaged::Input(input)
}

/// Sends the dashboard the fleet's status, and the latest map when its hash changed since
/// `sent_map_hash`.
fn feed_dashboard(
    d: &DashboardFeeds,
    core: &Coordinator,
    now: u64,
    sent_map_hash: &mut Option<String>,
) {
    d.status.send_replace(Arc::new(core.fleet_status(now)));
    let latest = core.latest_map().map(|m| m.hash.clone());
    if latest != *sent_map_hash {
        d.map.send_replace(core.latest_map().cloned().map(Arc::new));
        *sent_map_hash = latest;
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
    let endpoints = Endpoints::declare(&session, &keys).await?;

    let setup_dashboard = setup.dashboard;
    let mut dashboard_map_hash: Option<String> = None;
    let now = clock.now_ms();
    let (map_built_tx, mut map_built_rx) = tokio::sync::mpsc::channel(1);
    let mut core = Coordinator::start(
        &setup.fleet,
        setup.scenario.clone(),
        setup.plot_dir.clone(),
        setup.resume,
        now,
    );
    let mut journal = setup.journal;
    let _token = session
        .liveliness()
        .declare_token(keys.coordinator_alive())
        .await
        .map_err(zerr)?;
    info!(
        fleet = %setup.fleet.fleet,
        vehicles = setup.fleet.vehicles.len(),
        ledger = %journal.path().display(),
        "coordinator ready"
    );

    let mut map_replies = vigna_net::ReplyCache::new(4);
    let mut ticker = tokio::time::interval(Duration::from_millis(100));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    loop {
        let event = endpoints
            .next_event(&mut map_built_rx, &mut ticker, &mut shutdown)
            .await;
        let now = clock.now_ms();
        // queries are answered from the state; everything else is an input of the core
        let input = match triage(event, &keys, &core, &mut map_replies, now).await {
            Triaged::Answered => continue,
            Triaged::Input(input) => input,
            Triaged::Shutdown => break,
        };
        let tick = matches!(input, Input::Tick);
        let effects = core.handle(input, now);
        carry_out(
            &session,
            &keys,
            &mut core,
            &mut journal,
            effects,
            &map_built_tx,
        )
        .await;
        if tick && let Some(d) = &setup_dashboard {
            feed_dashboard(d, &core, now, &mut dashboard_map_hash);
        }
    }
    if let Err(e) = journal.append(&core.closing_records()) {
        warn!("{e}");
    }
    info!(captures = core.captures(), "coordinator stopping");
    session.close().await.map_err(zerr)?;
    Ok(())
}

/// Carries out the core's effects in order; when the journal cannot be written, what follows
/// it goes back to the core, to go out after the next write.
async fn carry_out(
    session: &zenoh::Session,
    keys: &FleetKeys,
    core: &mut Coordinator,
    journal: &mut Journal,
    effects: Vec<Effect>,
    map_built: &tokio::sync::mpsc::Sender<Result<BuiltMap, String>>,
) {
    let mut effects = effects.into_iter();
    while let Some(effect) = effects.next() {
        match effect {
            Effect::BuildMap {
                scenario,
                source,
                plots,
            } => {
                let tx = map_built.clone();
                tokio::task::spawn_blocking(move || {
                    let _ = tx.blocking_send(build_map_phase(&scenario, &source, plots));
                });
            }
            Effect::WritePlots { dir, plots } => {
                tokio::task::spawn_blocking(move || write_plots(&dir, &plots));
            }
            Effect::Journal(records) => {
                if let Err(e) = journal.append(&records) {
                    warn!("{e}; acknowledgements and routes wait until the ledger is written");
                    let mut rest = vec![Effect::Journal(records)];
                    rest.extend(effects);
                    core.retry_later(rest);
                    return;
                }
            }
            Effect::Ack(ack) => match encode(&ack) {
                Ok(bytes) => {
                    if let Err(e) = session
                        .put(keys.agent(&ack.agent, AgentKey::Ack), bytes)
                        .await
                    {
                        debug!(agent = %ack.agent, "cannot acknowledge: {e}");
                    }
                }
                Err(e) => warn!("cannot encode an acknowledgement: {e}"),
            },
            Effect::PublishMission(m) => match encode(&m) {
                Ok(bytes) => {
                    if let Err(e) = session.put(keys.mission(), bytes).await {
                        warn!("cannot publish the mission: {e}");
                    }
                }
                Err(e) => warn!("cannot encode the mission: {e}"),
            },
            Effect::SendRoute(asg) => {
                let key = keys.agent(&asg.agent, AgentKey::Task);
                match encode(&asg) {
                    Ok(bytes) => {
                        info!(agent = %asg.agent, epoch = asg.epoch, tasks = asg.route.len(), "route sent");
                        if let Err(e) = session
                            .put(&key, bytes)
                            .congestion_control(zenoh::qos::CongestionControl::Block)
                            .await
                        {
                            warn!(key, "cannot send the route: {e}");
                        }
                    }
                    Err(e) => warn!("cannot encode a route: {e}"),
                }
            }
        }
    }
}
