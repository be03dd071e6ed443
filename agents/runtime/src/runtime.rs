//! The agent's zenoh runtime: it steps its vehicle plant, publishes and serves its status,
//! declares its liveliness token, follows the mission for new map versions, fetches, verifies and
//! caches them, and works through the route it is assigned: each stretch of its tasks is a
//! [`crate::sortie`] on a thread of its own, paced to the agent's simulated time, whose reports
//! become task events and the status's pose. It takes its session (as a future: the router may
//! not be up yet), its clock and its shutdown signal as arguments.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use tracing::{debug, info, warn};
use vigna_domain::{AgentId, Enu, FleetId, LocalFrame, Task, TaskId, TaskKind, VehicleKind};
use vigna_net::{Clock, NetError, get_one, reply};
use vigna_wire::messages::{
    AgentEvent, AgentState, AgentStatus, EventAck, EventBody, MapResource, MissionStatus, Pose,
    TaskAssignment,
};
use vigna_wire::{AgentKey, FleetKeys, decode, encode};
use zenoh::query::Query;
use zenoh::sample::Sample;

use crate::map_cache::{MapCache, verify};
use crate::plant::{PlantState, VehiclePlant, endurance_s};
use crate::sortie::{Sortie, SortiePlan, SortieReport};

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
    /// Mean wind the aerial vehicles' simulations fly in, ENU m/s.
    pub mean_wind_enu_mps: [f64; 3],
    /// Where each sortie's plots go (`ID-sortie-N.svg`), if anywhere.
    pub plot_dir: Option<std::path::PathBuf>,
    /// Fault injection: inter-rows where this UGV's implement fails (see [`SortiePlan`]).
    pub fail_in_inter_rows: Vec<u32>,
    /// The scenario's ground truth, when it has one: the simulated plants live in it and the
    /// sorties' figures are measured against it; planning and control never see it.
    pub truth: Option<Arc<crate::truth::GroundTruth>>,
    /// Where each sortie's vehicle comes from (the vehicle seam, [`crate::vehicles`]).
    pub vehicles: Arc<dyn crate::vehicles::VehicleSource>,
    /// The vehicle's performance envelope, advertised in every status (see
    /// [`crate::envelope::performance_envelope`]).
    pub envelope: Option<vigna_domain::PerformanceEnvelope>,
}

enum Event {
    Tick,
    StatusQuery(Query),
    Mission(Sample),
    Task(Sample),
    Ack(Sample),
    Coordinator(Sample),
    MapFetched(Result<MapResource, String>),
    MissionReply(MissionStatus),
    Sortie(SortieReport),
    Shutdown,
}

/// The sortie under way: its thread, when (agent time) it started, and what it last said.
struct Running {
    sortie: Sortie,
    /// This sortie's reports only: when it is stopped they go with it, so a stopped sortie's
    /// "not completed" never reaches the coordinator as a failure.
    reports: tokio::sync::mpsc::UnboundedReceiver<SortieReport>,
    started_s: f64,
    state: PlantState,
    task: Option<TaskId>,
    progress: f32,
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
    /// The assigned route and what became of its tasks.
    route: Vec<Task>,
    finished: BTreeMap<TaskId, bool>,
    /// The last progress sent per task, so progress events stay few.
    progress_sent: BTreeMap<TaskId, f32>,
    running: Option<Running>,
    /// Battery drawn by the running sortie beyond the parked plant's idle draw.
    work_drain: f64,
    sorties: u64,
    /// Events sent and not yet acknowledged, oldest first: re-sent until the coordinator says
    /// they are in its ledger.
    outbox: VecDeque<AgentEvent>,
    /// Whether the coordinator's liveliness token is seen. While it is not, the agent finishes
    /// the sortie in hand and starts no other.
    coordinator_present: bool,
}

/// Events kept for a coordinator that is away; past this the oldest are dropped (with a warning).
const MAX_OUTBOX: usize = 100_000;

/// How often unacknowledged events are sent again (seconds of wall clock).
const RESEND_PERIOD_S: f64 = 1.0;

/// At most this many events per re-send round, so a long outage does not flood the link at once.
const RESEND_BATCH: usize = 500;

impl Agent {
    /// A route assigned by the coordinator: taken unless it is stale or not ours.
    fn on_assignment(&mut self, a: TaskAssignment) {
        if a.agent != self.setup.id {
            warn!("dropped an assignment addressed to {}", a.agent);
        } else if a.epoch < self.task_epoch {
            info!(
                epoch = a.epoch,
                held = self.task_epoch,
                "ignored a stale assignment"
            );
        } else {
            info!(epoch = a.epoch, tasks = a.route.len(), "route assigned");
            self.task_epoch = a.epoch;
            self.on_route(a.route);
        }
    }

    fn status(&self) -> AgentStatus {
        let s = self.vehicle_state();
        let state = if self.running.is_some() {
            AgentState::Working
        } else if self.map.is_none() {
            AgentState::Starting
        } else {
            AgentState::Idle
        };
        let (task, progress) = self
            .running
            .as_ref()
            .map_or((None, 0.0), |r| (r.task.clone(), r.progress));
        AgentStatus {
            agent: self.setup.id.clone(),
            kind: self.setup.kind,
            incarnation: self.incarnation,
            seq: self.seq,
            sim_time_s: self.sim_time_s,
            state,
            task,
            task_epoch: self.task_epoch,
            progress,
            battery: s.battery as f32,
            pose: Pose {
                enu: s.position,
                geo: self.setup.frame.to_geo(s.position),
                yaw_deg: s.yaw_rad.to_degrees(),
            },
            speed_mps: s.speed_mps,
            map_version: self.map.as_ref().map(|m| m.map.version),
            held_events: self.outbox.len().min(u32::MAX as usize) as u32,
            figures: self.figures.clone(),
            envelope: self.setup.envelope,
        }
    }

    /// Where the vehicle is: the running sortie's last report, else the parked plant.
    fn vehicle_state(&self) -> PlantState {
        let parked = self.plant.state();
        match &self.running {
            Some(r) => PlantState {
                battery: (parked.battery - self.work_drain).max(0.0),
                ..r.state
            },
            None => parked,
        }
    }

    /// The route's tasks not yet reported done or failed, in order.
    fn open_tasks(&self) -> Vec<Task> {
        self.route
            .iter()
            .filter(|t| !self.finished.contains_key(&t.id))
            .cloned()
            .collect()
    }

    /// Takes a new route. A running sortie goes on if the route still holds every task it has
    /// not finished; otherwise it is stopped where it is.
    fn on_route(&mut self, route: Vec<Task>) {
        self.route = route;
        // A task this agent finished whose report the coordinator has acknowledged, and which
        // it now lists again, was not credited (the report came after the task had been taken
        // away, as after a cut link): the coordinator wants it done, so it is open again. One
        // whose report is still on its way stays finished.
        let in_flight: BTreeSet<&TaskId> = self
            .outbox
            .iter()
            .filter_map(|e| match &e.body {
                EventBody::TaskDone { task, .. } | EventBody::TaskFailed { task, .. } => Some(task),
                _ => None,
            })
            .collect();
        let reopened: Vec<TaskId> = self
            .route
            .iter()
            .map(|t| t.id.clone())
            .filter(|t| self.finished.contains_key(t) && !in_flight.contains(t))
            .collect();
        for t in &reopened {
            info!(task = %t, "a task finished here is listed again: doing it again");
            self.finished.remove(t);
            self.progress_sent.remove(t);
        }
        let keep = self.running.as_ref().is_some_and(|r| {
            r.sortie
                .tasks
                .iter()
                .filter(|t| !self.finished.contains_key(*t))
                .all(|t| self.route.iter().any(|x| &x.id == t))
        });
        if !keep && self.running.is_some() {
            let state = self.vehicle_state();
            if let Some(r) = self.running.take() {
                info!(
                    tasks = r.sortie.tasks.len(),
                    "route changed: stopping the sortie"
                );
                let tasks = r.sortie.tasks.clone();
                // what the stopped sortie did still counts: its thread ends with its figures,
                // while its task reports go with it (its tasks are no longer this vehicle's)
                let Running {
                    sortie,
                    mut reports,
                    ..
                } = r;
                drop(sortie);
                while let Ok(report) = reports.try_recv() {
                    if let SortieReport::Figures { figures, .. } = report {
                        let body = self.sortie_ended_of(tasks.clone(), figures, true);
                        self.event(body);
                    }
                }
            }
            self.end_sortie(state);
        }
        self.start_sortie();
    }

    /// The `SortieEnded` event of the running sortie.
    fn sortie_ended(&self, figures: BTreeMap<String, f64>, interrupted: bool) -> EventBody {
        let tasks = self
            .running
            .as_ref()
            .map(|r| r.sortie.tasks.clone())
            .unwrap_or_default();
        self.sortie_ended_of(tasks, figures, interrupted)
    }

    fn sortie_ended_of(
        &self,
        tasks: Vec<TaskId>,
        figures: BTreeMap<String, f64>,
        interrupted: bool,
    ) -> EventBody {
        EventBody::SortieEnded {
            sortie: self.sorties.min(u64::from(u32::MAX)) as u32,
            tasks,
            interrupted,
            figures,
        }
    }

    /// Hands the vehicle back to the parked plant in `state` (the sortie is gone).
    fn end_sortie(&mut self, state: PlantState) {
        self.work_drain = 0.0;
        self.plant.sortie_ended(state);
    }

    /// Starts a sortie on the next open tasks, if there are any and none is running. Returns the
    /// events to send for tasks that cannot start.
    fn start_sortie(&mut self) {
        if self.running.is_some() {
            return;
        }
        let mut tasks = self.open_tasks();
        if tasks.is_empty() {
            return;
        }
        if !self.coordinator_present {
            return info!(
                tasks = tasks.len(),
                "holding: no coordinator; work resumes when it is back"
            );
        }
        let Some(map) = self.map.as_ref() else {
            return info!("tasks wait for a map");
        };
        if let Some((v, _)) = &self.announced
            && *v > map.map.version
        {
            return info!(
                held = map.map.version,
                announced = v,
                "tasks wait for the announced map"
            );
        }
        if self.setup.kind == VehicleKind::FixedWing {
            tasks.truncate(1);
        } else {
            // one sortie runs consecutive passes; a survey task is not for this vehicle
            tasks.retain(|t| matches!(t.kind, TaskKind::Pass { .. }));
        }
        if tasks.is_empty() {
            return;
        }
        let passes = tasks
            .iter()
            .any(|t| matches!(t.kind, TaskKind::Pass { .. }));
        if passes && map.map.rows.len() < 2 {
            // the coordinator allocates passes from a map with rows: it is on its way
            return info!(held = map.map.version, "passes wait for a map with rows");
        }
        self.sorties += 1;
        let plan = SortiePlan {
            kind: self.setup.kind,
            tasks: tasks.clone(),
            map: Arc::new(map.map.clone()),
            start: self.plant.state(),
            seed: seed_for(&self.setup.id, self.sorties),
            mean_wind_enu_mps: self.setup.mean_wind_enu_mps,
            plot: self
                .setup
                .plot_dir
                .as_ref()
                .map(|d| d.join(format!("{}-sortie-{}.svg", self.setup.id, self.sorties))),
            fail_in_inter_rows: self.setup.fail_in_inter_rows.clone(),
            truth: self.setup.truth.clone(),
            vehicles: self.setup.vehicles.clone(),
        };
        let (sink, reports) = tokio::sync::mpsc::unbounded_channel();
        match crate::sortie::start(plan, sink) {
            Ok(sortie) => {
                info!(tasks = tasks.len(), first = %tasks[0].id, "sortie started");
                self.running = Some(Running {
                    sortie,
                    reports,
                    started_s: self.sim_time_s,
                    state: self.plant.state(),
                    task: None,
                    progress: 0.0,
                });
            }
            Err(e) => warn!("cannot start a sortie thread: {e}"),
        }
    }

    /// Turns a sortie report into the agent's state and, for task changes, an event to send.
    fn on_sortie(&mut self, report: SortieReport) -> Option<EventBody> {
        let epoch = self.task_epoch;
        match report {
            SortieReport::Moved { state, progress } => {
                if let Some(r) = &mut self.running {
                    r.state = state;
                    r.progress = progress;
                }
                None
            }
            SortieReport::Started(task) => {
                if let Some(r) = &mut self.running {
                    r.task = Some(task.clone());
                }
                self.progress_sent.insert(task.clone(), 0.0);
                Some(EventBody::TaskAccepted { task, epoch })
            }
            SortieReport::Progress { task, progress } => {
                let last = self.progress_sent.get(&task).copied().unwrap_or(0.0);
                if progress >= last + 0.1 {
                    self.progress_sent.insert(task.clone(), progress);
                    Some(EventBody::TaskProgress {
                        task,
                        epoch,
                        progress,
                    })
                } else {
                    None
                }
            }
            SortieReport::Capture(c) => Some(EventBody::SurveyCapture(c)),
            SortieReport::Figures {
                figures,
                interrupted,
            } => Some(self.sortie_ended(figures, interrupted)),
            SortieReport::Done { task, figures } => {
                info!(%task, "task done");
                self.finished.insert(task.clone(), true);
                Some(EventBody::TaskDone {
                    task,
                    epoch,
                    figures,
                })
            }
            SortieReport::Failed { task, reason } => {
                warn!(%task, "task failed: {reason}");
                self.finished.insert(task.clone(), false);
                Some(EventBody::TaskFailed {
                    task,
                    epoch,
                    reason,
                })
            }
            SortieReport::Ended { state, figures } => {
                self.figures.extend(figures);
                let battery = self.vehicle_state().battery;
                if let Some(r) = self.running.take() {
                    debug!(tasks = r.sortie.tasks.len(), "sortie ended");
                }
                self.end_sortie(PlantState { battery, ..state });
                self.start_sortie();
                None
            }
        }
    }

    /// Moves the agent's time on by `dt_s`: the parked plant steps, a running sortie may
    /// simulate that far, and the battery drains at cruise power while it does.
    fn advance(&mut self, dt_s: f64) {
        self.plant.step(dt_s);
        self.sim_time_s += dt_s;
        if let Some(r) = &self.running {
            r.sortie.allow_until(self.sim_time_s - r.started_s);
            // the parked plant drew a tenth of cruise power over dt: the sortie draws the rest
            self.work_drain += 0.9 * dt_s / endurance_s(self.setup.kind);
        }
    }

    /// Numbers an event and keeps it until the coordinator acknowledges it.
    fn event(&mut self, body: EventBody) -> AgentEvent {
        self.event_seq += 1;
        let ev = AgentEvent {
            agent: self.setup.id.clone(),
            incarnation: self.incarnation,
            seq: self.event_seq,
            sim_time_s: self.sim_time_s,
            body,
        };
        if self.outbox.len() >= MAX_OUTBOX
            && let Some(old) = self.outbox.pop_front()
        {
            warn!(
                seq = old.seq,
                "event outbox full: the oldest event is dropped"
            );
        }
        self.outbox.push_back(ev.clone());
        ev
    }

    /// Forgets the events the coordinator has in its ledger.
    fn on_ack(&mut self, ack: &EventAck) {
        if ack.agent != self.setup.id || ack.incarnation != self.incarnation {
            return;
        }
        while self.outbox.front().is_some_and(|e| e.seq <= ack.seq) {
            self.outbox.pop_front();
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

type Queries = zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<Query>>;
type Samples = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>;

/// What the agent declares on its session: its liveliness token, its status publisher and
/// queryable, and the subscribers it listens on.
struct Endpoints {
    _token: zenoh::liveliness::LivelinessToken,
    status_pub: zenoh::pubsub::Publisher<'static>,
    status_q: Queries,
    mission_sub: Samples,
    task_sub: Samples,
    ack_sub: Samples,
    coordinator_sub: Samples,
}

impl Endpoints {
    async fn declare(
        session: &zenoh::Session,
        keys: &FleetKeys,
        id: &AgentId,
    ) -> anyhow::Result<Self> {
        let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
        let status_key = keys.agent(id, AgentKey::Status);
        Ok(Self {
            _token: session
                .liveliness()
                .declare_token(keys.agent(id, AgentKey::Alive))
                .await
                .map_err(z)?,
            status_pub: session
                .declare_publisher(status_key.clone())
                .await
                .map_err(z)?,
            status_q: session.declare_queryable(status_key).await.map_err(z)?,
            mission_sub: session
                .declare_subscriber(keys.mission())
                .await
                .map_err(z)?,
            task_sub: session
                .declare_subscriber(keys.agent(id, AgentKey::Task))
                .await
                .map_err(z)?,
            ack_sub: session
                .declare_subscriber(keys.agent(id, AgentKey::Ack))
                .await
                .map_err(z)?,
            coordinator_sub: session
                .liveliness()
                .declare_subscriber(keys.coordinator_alive())
                .history(true)
                .await
                .map_err(z)?,
        })
    }
}

/// The agent on its session: the zenoh side of the loop (publishing, re-sending, fetching).
struct Shell {
    session: zenoh::Session,
    keys: FleetKeys,
    status_key: String,
    events_key: String,
    ends: Endpoints,
    fetched_tx: tokio::sync::mpsc::Sender<Result<MapResource, String>>,
    mission_tx: tokio::sync::mpsc::Sender<MissionStatus>,
    /// Status ticks between two re-sends of the unacknowledged events.
    resend_every: u64,
    ticks: u64,
    dt_sim: f64,
}

impl Agent {
    /// An agent starting from its cached map, if it has one.
    fn new(setup: AgentSetup, plant: Box<dyn VehiclePlant>, clock: &dyn Clock) -> Self {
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
        Agent {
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
            route: vec![],
            finished: BTreeMap::new(),
            progress_sent: BTreeMap::new(),
            running: None,
            work_drain: 0.0,
            sorties: 0,
            outbox: VecDeque::new(),
            coordinator_present: false,
            setup,
        }
    }
}

impl Shell {
    /// A status tick: advance the vehicle, publish the status, re-send what is unacknowledged
    /// now and then, and ask for the mission while it has not announced a map we hold.
    async fn on_tick(&mut self, agent: &mut Agent) {
        agent.advance(self.dt_sim);
        agent.seq += 1;
        match encode(&agent.status()) {
            Ok(bytes) => {
                if let Err(e) = self.ends.status_pub.put(bytes).await {
                    debug!("status not published: {e}");
                }
            }
            Err(e) => warn!("cannot encode status: {e}"),
        }
        self.ticks += 1;
        if self.ticks.is_multiple_of(self.resend_every) && agent.coordinator_present {
            resend(&self.session, &self.events_key, &agent.outbox).await;
        }
        // in case the mission's last announcement came before we connected
        let needs_mission = agent.announced.is_none() || agent.wants_map().is_some();
        if needs_mission && (self.ticks == 1 || self.ticks.is_multiple_of(10)) && !agent.fetching {
            let (session, key) = (self.session.clone(), self.keys.mission());
            let tx = self.mission_tx.clone();
            tokio::spawn(async move {
                match get_one::<MissionStatus>(&session, &key, Duration::from_secs(2)).await {
                    Ok(Some(m)) => {
                        let _ = tx.send(m).await;
                    }
                    Ok(None) => debug!("no coordinator answered the mission query"),
                    Err(e) => warn!("bad mission reply: {e}"),
                }
            });
        }
    }

    /// The coordinator's liveliness token came or went.
    async fn on_coordinator(&self, agent: &mut Agent, s: &Sample) {
        let present = s.kind() == zenoh::sample::SampleKind::Put;
        if present == agent.coordinator_present {
            return;
        }
        agent.coordinator_present = present;
        if present {
            info!(held = agent.outbox.len(), "coordinator present");
            resend(&self.session, &self.events_key, &agent.outbox).await;
            agent.start_sortie();
        } else {
            warn!("coordinator gone: finishing the sortie in hand, then holding");
        }
    }

    /// Carries out one event; `false` to stop.
    async fn handle(&mut self, agent: &mut Agent, event: Event) -> bool {
        match event {
            Event::Tick => self.on_tick(agent).await,
            Event::StatusQuery(q) => reply(&q, &self.status_key, &agent.status()).await,
            Event::Mission(s) => match decode::<MissionStatus>(&s.payload().to_bytes()) {
                Ok(m) => agent.on_mission(&m),
                Err(e) => warn!("dropped mission sample: {e}"),
            },
            Event::Task(s) => match decode::<TaskAssignment>(&s.payload().to_bytes()) {
                Ok(a) => agent.on_assignment(a),
                Err(e) => warn!("dropped task sample: {e}"),
            },
            Event::Ack(s) => match decode::<EventAck>(&s.payload().to_bytes()) {
                Ok(ack) => agent.on_ack(&ack),
                Err(e) => warn!("dropped acknowledgement sample: {e}"),
            },
            Event::Coordinator(s) => self.on_coordinator(agent, &s).await,
            Event::MissionReply(m) => agent.on_mission(&m),
            Event::Sortie(r) => {
                if let Some(body) = agent.on_sortie(r) {
                    let ev = agent.event(body);
                    // sent at once when the coordinator is there, else held for it
                    if agent.coordinator_present {
                        send_event(&self.session, &self.events_key, &ev).await;
                    }
                }
            }
            Event::MapFetched(r) => {
                agent.fetching = false;
                match r {
                    Ok(m) => {
                        agent.on_map(m);
                        agent.start_sortie();
                    }
                    Err(e) => warn!("map fetch failed: {e}"),
                }
            }
            Event::Shutdown => return false,
        }
        true
    }

    /// Fetches the map version the agent wants, in the background.
    fn fetch_wanted_map(&self, agent: &mut Agent) {
        if let Some(v) = agent.wants_map() {
            agent.fetching = true;
            let (session, key, tx) = (
                self.session.clone(),
                self.keys.map(v),
                self.fetched_tx.clone(),
            );
            tokio::spawn(async move {
                // get, decode, and check the hash over the received bytes (vigna_net::map_fetch)
                let r = vigna_net::fetch_map(&session, &key, Duration::from_secs(10)).await;
                let _ = tx.send(r).await;
            });
        }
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
    let mut agent = Agent::new(setup, plant, clock.as_ref());
    let rate_hz = agent.setup.status_rate_hz.clamp(0.1, 100.0);
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let dt_sim = period.as_secs_f64() * agent.setup.time_scale;
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    tokio::pin!(session);

    // Until the router answers, the vehicle keeps running on its own.
    let session = loop {
        tokio::select! {
            s = &mut session => break s?,
            _ = ticker.tick() => agent.advance(dt_sim),
            () = &mut shutdown => return Ok(()),
        }
    };
    let id = agent.setup.id.clone();
    let (fetched_tx, mut fetched_rx) = tokio::sync::mpsc::channel::<Result<MapResource, String>>(2);
    let (mission_tx, mut mission_rx) = tokio::sync::mpsc::channel::<MissionStatus>(2);
    let mut shell = Shell {
        ends: Endpoints::declare(&session, &keys, &id).await?,
        status_key: keys.agent(&id, AgentKey::Status),
        events_key: keys.agent(&id, AgentKey::Events),
        session,
        keys,
        fetched_tx,
        mission_tx,
        resend_every: (RESEND_PERIOD_S * rate_hz).ceil().max(1.0) as u64,
        ticks: 0,
        dt_sim,
    };
    info!(agent = %id, kind = %agent.setup.kind, "agent online");
    loop {
        let ends = &shell.ends;
        let event = tokio::select! {
            _ = ticker.tick() => Event::Tick,
            q = ends.status_q.recv_async() => q.map(Event::StatusQuery).unwrap_or(Event::Shutdown),
            s = ends.mission_sub.recv_async() => s.map(Event::Mission).unwrap_or(Event::Shutdown),
            s = ends.task_sub.recv_async() => s.map(Event::Task).unwrap_or(Event::Shutdown),
            s = ends.ack_sub.recv_async() => s.map(Event::Ack).unwrap_or(Event::Shutdown),
            s = ends.coordinator_sub.recv_async() => s.map(Event::Coordinator).unwrap_or(Event::Shutdown),
            Some(r) = fetched_rx.recv() => Event::MapFetched(r),
            Some(m) = mission_rx.recv() => Event::MissionReply(m),
            Some(r) = next_report(&mut agent.running) => Event::Sortie(r),
            () = &mut shutdown => Event::Shutdown,
        };
        if !shell.handle(&mut agent, event).await {
            break;
        }
        shell.fetch_wanted_map(&mut agent);
    }
    info!(agent = %id, "agent stopping");
    agent.running = None;
    let Shell { session, ends, .. } = shell;
    drop(ends);
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// The running sortie's next report; pending while none runs.
async fn next_report(running: &mut Option<Running>) -> Option<SortieReport> {
    match running {
        Some(r) => r.reports.recv().await,
        None => std::future::pending().await,
    }
}

/// Sends one event on the agent's events key. A failure is logged; the event stays in the outbox
/// and goes again with the next re-send.
async fn send_event(session: &zenoh::Session, key: &str, ev: &AgentEvent) {
    match encode(ev) {
        Ok(bytes) => {
            // dropped under congestion rather than stalling the loop: the re-send covers it
            if let Err(e) = session.put(key, bytes).await {
                debug!("event not sent: {e}");
            }
        }
        Err(e) => warn!("cannot encode event: {e}"),
    }
}

/// Sends the oldest unacknowledged events again, in order.
async fn resend(session: &zenoh::Session, key: &str, outbox: &VecDeque<AgentEvent>) {
    if outbox.is_empty() {
        return;
    }
    debug!(
        held = outbox.len(),
        first = outbox.front().map_or(0, |e| e.seq),
        "re-sending unacknowledged events"
    );
    for ev in outbox.iter().take(RESEND_BATCH) {
        send_event(session, key, ev).await;
    }
}

/// A sortie's seed: the same agent and sortie number give the same simulation.
fn seed_for(id: &AgentId, sortie: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.as_str().bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    h ^ sortie.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Where a vehicle parks: `home` plus 3 m north per slot. The Barolo home is in the south-west
/// corner, west of the row ends, so the parked vehicles line up in the west headland and reach
/// their first pass without crossing a row.
pub fn parking_spot(home: [f64; 2], slot: usize, ground: f64) -> Enu {
    Enu::new(home[0], home[1] + 3.0 * slot as f64, ground)
}
