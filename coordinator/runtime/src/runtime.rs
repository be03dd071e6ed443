//! The coordinator's zenoh runtime: one event loop over the queries it serves, the agents'
//! status and events, their liveliness, and a mission tick. It takes its session, clock and
//! shutdown signal as arguments.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use tracing::{debug, info, warn};

use vigna_domain::{AgentId, Scenario, TaskId, VehicleKind, VineyardMap};
use vigna_net::{Clock, reply};
use vigna_wire::messages::{
    AgentEvent, AgentStatus, Alert, AlertLevel, Capture, EventAck, EventBody, FleetStatus,
    MapResource, MissionStatus, Phase, PhaseState, TaskAssignment,
};
use vigna_wire::{AgentKey, FleetKeys, MapSelector, decode, encode, map_hash};
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};

use crate::config::FleetConfig;
use crate::fleet::{FleetBook, PresenceChange};
use crate::inbox::{Admission, Inbox};
use crate::journal::{Journal, Record};
use crate::ledger::{self, Ledger, LedgerChange};
use crate::map_phase::{BuiltMap, CloudSource, build_map_phase};
use crate::mission::{MAP_BUILD_SKIPPED, Mission};
use crate::prior_map::prior_map;
use crate::share::{self, Holder};
use crate::work;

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

/// The fleet status before the coordinator has heard from anybody.
pub fn initial_status(fleet: &FleetConfig, scenario: &Scenario) -> FleetStatus {
    FleetStatus {
        mission: Mission::new(fleet.fleet.clone(), &scenario.spec.name)
            .status()
            .clone(),
        agents: vec![],
        tasks: vec![],
        alerts: vec![],
        dropped: Default::default(),
        now_ms: 0,
    }
}

/// How long a restarted coordinator waits for the agents holding work to reappear before it
/// counts them lost.
pub const RESTART_GRACE_MS: u64 = 6000;

/// How long after a lost vehicle comes back the waiting work is shared out again (ms).
const REBALANCE_AFTER_JOIN_MS: u64 = 3000;
/// How long a survey aircraft lost during its flight may take to come back before the survey
/// fails: a link cut or a lapsed lease is not a lost aircraft, which flies on on board and keeps
/// its captures until they are acknowledged.
const SURVEY_RETURN_GRACE_MS: u64 = 15_000;

/// How often every agent heard from is acknowledged again (an acknowledgement may be lost).
const ACK_ROUND_MS: u64 = 1000;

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
    /// The user's own cloud (a field given with `--cloud`): the map is built from it.
    field_cloud: Option<PathBuf>,
    /// With a field: fly the survey anyway, for its report.
    fly_survey: bool,
    plot_dir: Option<PathBuf>,
    /// Where a finished map build is sent back to the loop.
    map_built: tokio::sync::mpsc::Sender<Result<BuiltMap, String>>,
    map_build_running: bool,
    keys: FleetKeys,
    book: FleetBook,
    mission: Mission,
    maps: Vec<MapResource>,
    published_revision: Option<u64>,
    /// The agents' events, applied exactly once and in order.
    inbox: Inbox,
    /// Agents owed an acknowledgement once the journal is on disk.
    ack_due: BTreeSet<AgentId>,
    /// Records not yet on disk.
    journal: Vec<Record>,
    /// The mission as last journalled (phase states), to journal each transition once.
    journalled_mission: Option<MissionStatus>,
    ledger: Ledger,
    /// Assignments to put, and the last one sent to each agent with when (for re-sending until
    /// the agent's status shows it holds that epoch).
    outbox: Vec<TaskAssignment>,
    sent: BTreeMap<AgentId, (TaskAssignment, u64)>,
    survey: Option<SurveyRun>,
    captures: Vec<Capture>,
    field_tasks: Vec<TaskId>,
    /// Closed-loop figures per vehicle, from the `TaskDone` that ends each sortie.
    vehicle_figures: BTreeMap<AgentId, BTreeMap<String, f64>>,
    alerts: VecDeque<Alert>,
    reassigned: u64,
    faults: Faults,
    /// After a restart: when agents holding work that have not reappeared count as lost.
    recovery_deadline_ms: Option<u64>,
    /// After a vehicle came back: when the waiting work is shared out again (see
    /// [`State::rebalance`]), late enough for the others coming back with it to be seen.
    rebalance_at_ms: Option<u64>,
    /// When the survey aircraft was lost during its flight (it has until then + the grace to
    /// come back before the survey fails).
    survey_lost_at_ms: Option<u64>,
    phase_started_ms: u64,
    phase_timeout_ms: u64,
    started_ms: u64,
    wait_ms: u64,
}

/// What the supervision saw go wrong, for the status and `report.json`'s `faults` section.
#[derive(Debug, Default)]
struct Faults {
    /// Vehicles lost: who, when it was detected, how long it had been silent by then, and how many
    /// of its tasks went to others.
    lost: Vec<(AgentId, u64, u64, u32)>,
    rejoined: u32,
    coordinator_restarts: u32,
    events_duplicate: u64,
    events_stale: u64,
    /// Reports about tasks the agent no longer holds (reassigned, or under an old epoch).
    reports_refused: u64,
    /// Failed passes given to another vehicle.
    failed_offered_again: u32,
}

/// The survey phase under way: the task, who flies it, and the plan's figures.
struct SurveyRun {
    task: TaskId,
    agent: AgentId,
    figures: BTreeMap<String, f64>,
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
            tasks: self.ledger.entries().to_vec(),
            alerts: self.alerts.iter().cloned().collect(),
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
        let resource = MapResource { hash, map };
        self.journal.push(Record::Map(resource.clone()));
        self.maps.push(resource);
    }

    fn on_map_built(&mut self, result: Result<BuiltMap, String>, now_ms: u64) {
        self.map_build_running = false;
        match result {
            Ok(built) => {
                let mut map = built.map;
                map.version = self.maps.last().map_or(1, |m| m.map.version + 1);
                info!(rows = map.rows.len(), "map build done");
                for w in &built.warnings {
                    warn!("map build: {w}");
                    self.alert(now_ms, AlertLevel::Warning, None, format!("map build: {w}"));
                }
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

    fn on_event(&mut self, sample: &Sample, now_ms: u64) {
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
        let ready = match self.inbox.admit(event, now_ms) {
            Admission::Apply(ready) => ready,
            Admission::Duplicate => {
                self.faults.events_duplicate += 1;
                debug!(%agent, "duplicate event ignored");
                self.ack_due.insert(agent);
                return;
            }
            Admission::Held => return debug!(%agent, "early event held for the gap before it"),
            Admission::StaleIncarnation => {
                self.faults.events_stale += 1;
                return debug!(%agent, "event of an older incarnation dropped");
            }
        };
        for ev in ready {
            self.apply_event(ev, now_ms);
        }
        self.ack_due.insert(agent);
        self.mission.set_tasks(self.ledger.counts());
        self.tick(now_ms);
    }

    /// Applies one event, admitted in order (live, or replayed from the journal).
    fn apply_event(&mut self, event: AgentEvent, now_ms: u64) {
        let agent = event.agent.clone();
        self.journal.push(Record::Event(event.clone()));
        if let EventBody::SurveyCapture(c) = &event.body {
            if self.survey.as_ref().is_some_and(|s| s.agent == agent) {
                self.captures.push(c.clone());
            }
            return;
        }
        match self.ledger.apply(&agent, &event.body) {
            Some(LedgerChange::Done { task, figures }) => {
                info!(%agent, %task, "task done");
                if !figures.is_empty() {
                    self.vehicle_figures
                        .entry(agent.clone())
                        .or_default()
                        .extend(figures);
                }
                // the in-field figures so far, for the status and the dashboard
                if self.mission.phase_state(Phase::InField) == &PhaseState::Running {
                    let figures = self.in_field_figures();
                    self.mission.set_figures(Phase::InField, figures);
                }
            }
            Some(LedgerChange::Failed { task, reason }) => {
                warn!(%agent, %task, "task failed: {reason}");
                self.alert(
                    now_ms,
                    AlertLevel::Warning,
                    Some(&agent),
                    format!("{task} failed on {agent}: {reason}"),
                );
            }
            Some(LedgerChange::Started(task)) => info!(%agent, %task, "task started"),
            Some(LedgerChange::Stale(task)) => {
                self.faults.reports_refused += 1;
                info!(%agent, %task, "refused a report about a task the agent does not hold (any more)")
            }
            Some(LedgerChange::Progress(_)) | None => {}
        }
    }

    fn add_task(&mut self, task: vigna_domain::Task, label: String) {
        self.journal.push(Record::TaskAdded {
            task: task.clone(),
            label: label.clone(),
        });
        self.ledger.add(task, label);
    }

    /// Gives `agent` the route `ids`: the ledger, the journal and the outbox.
    fn give_route(&mut self, agent: &AgentId, ids: &[TaskId]) {
        let asg = self.ledger.assign(agent, ids);
        self.journal.push(Record::Assigned {
            agent: agent.clone(),
            epoch: asg.epoch,
            tasks: asg.route.iter().map(|t| t.id.clone()).collect(),
        });
        self.outbox.push(asg);
    }

    /// Journals the mission when a phase changed state since it was last journalled.
    fn journal_mission(&mut self) {
        let m = self.mission.status();
        let shape = |m: &MissionStatus| {
            (
                m.phase,
                m.phases.iter().map(|p| p.state.clone()).collect::<Vec<_>>(),
                m.finished,
                m.started_ms,
                m.map_version,
            )
        };
        if self.journalled_mission.as_ref().map(shape) != Some(shape(m)) {
            self.journalled_mission = Some(m.clone());
            self.journal.push(Record::Mission(m.clone()));
        }
    }

    /// Rebuilds the mission from its journal. Events are applied again in their order; a map
    /// build that was under way is run again; agents holding work get their route back when they
    /// reappear, and those that do not within `grace_ms` count as lost.
    fn restore(&mut self, records: Vec<Record>, now_ms: u64, grace_ms: u64) {
        let n = records.len();
        // epochs come back from the journal as they were; new ones follow from `now_ms`
        self.ledger = Ledger::new(1);
        for r in records {
            match r {
                Record::Mission(m) => self.mission = Mission::resume(m),
                Record::Map(m) => {
                    if !self.maps.iter().any(|x| x.map.version == m.map.version) {
                        self.maps.push(m);
                    }
                }
                Record::Survey {
                    task,
                    agent,
                    figures,
                } => {
                    self.survey = Some(SurveyRun {
                        task,
                        agent,
                        figures,
                    })
                }
                Record::TaskAdded { task, label } => self.ledger.add(task, label),
                Record::FieldTasks(ids) => {
                    // the passes were made from the newest map: hand-overs are cut by it
                    if let Some(m) = self.maps.last() {
                        self.ledger.set_pass_lengths(ledger::pass_lengths(&m.map));
                    }
                    self.field_tasks = ids;
                }
                Record::Assigned {
                    agent,
                    epoch,
                    tasks,
                } => {
                    self.ledger.replay_epoch(epoch);
                    self.ledger.assign(&agent, &tasks);
                }
                Record::Event(ev) => {
                    self.inbox.restore(&ev.agent, ev.incarnation, ev.seq);
                    self.apply_event(ev, now_ms);
                }
                Record::Lost {
                    agent,
                    at_ms,
                    reassigned,
                } => {
                    self.reassigned += u64::from(reassigned);
                    self.faults.lost.push((agent, at_ms, 0, reassigned));
                }
                Record::Started { .. } => self.faults.coordinator_restarts += 1,
                Record::Reopened { task } => {
                    self.ledger.reopen_failed(&task);
                    self.faults.failed_offered_again += 1;
                }
            }
        }
        // replaying pushed the records again: they are on disk already
        self.journal.clear();
        self.journalled_mission = Some(self.mission.status().clone());
        if let Some(m) = self.maps.last() {
            self.mission.set_map(m.map.version, m.hash.clone());
        }
        self.ledger.resume_epochs_at(now_ms);
        self.mission.set_tasks(self.ledger.counts());
        self.phase_started_ms = now_ms;
        self.recovery_deadline_ms = Some(now_ms + grace_ms);
        let c = self.ledger.counts();
        info!(
            records = n,
            phase = self.mission.status().phase.map_or("none", |p| p.as_str()),
            done = c.done,
            open = c.pending + c.assigned,
            "mission resumed from the ledger"
        );
        self.alert(
            now_ms,
            AlertLevel::Info,
            None,
            format!(
                "coordinator restarted: mission resumed from the ledger ({} of {} tasks done)",
                c.done, c.total
            ),
        );
    }

    /// After a restart: agents holding unfinished work that did not come back count as lost.
    fn recover_missing_agents(&mut self, now_ms: u64) {
        let Some(deadline) = self.recovery_deadline_ms else {
            return;
        };
        if now_ms < deadline {
            return;
        }
        self.recovery_deadline_ms = None;
        let holders: BTreeSet<AgentId> = self
            .ledger
            .entries()
            .iter()
            .filter(|e| {
                !matches!(
                    e.state,
                    vigna_wire::messages::TaskState::Done | vigna_wire::messages::TaskState::Failed
                )
            })
            .filter_map(|e| e.agent.clone())
            .collect();
        for a in holders {
            if !self.book.is_online(&a) {
                warn!(agent = %a, "did not come back after the restart");
                self.alert(
                    now_ms,
                    AlertLevel::Warning,
                    Some(&a),
                    format!("{a} not back after the coordinator restart"),
                );
                self.on_agent_lost(&a, now_ms);
            }
        }
    }

    fn alert(&mut self, now_ms: u64, level: AlertLevel, agent: Option<&AgentId>, text: String) {
        self.alerts.push_back(Alert {
            at_ms: now_ms,
            level,
            agent: agent.cloned(),
            text,
        });
        while self.alerts.len() > FleetStatus::MAX_ALERTS {
            self.alerts.pop_front();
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
            Some(PresenceChange::Joined(a)) => {
                info!(agent = %a, "agent online");
                if self.survey.as_ref().is_some_and(|s| s.agent == a)
                    && self.survey_lost_at_ms.take().is_some()
                {
                    info!(agent = %a, "the survey aircraft is back: the survey goes on");
                }
                // A restarted agent has forgotten its route: give it back what it still holds.
                // One that was lost and had its work handed on gets an empty route: it stops
                // and rejoins idle, and whatever it still reports about that work is refused.
                if self.ledger.has_route(&a) {
                    let open = self.ledger.open_tasks_of(&a);
                    info!(agent = %a, tasks = open.len(), "re-sending the route of a returning agent");
                    self.give_route(&a, &open);
                }
                if self.faults.lost.iter().any(|(id, ..)| id == &a) {
                    self.faults.rejoined += 1;
                    self.rebalance_at_ms = Some(now_ms + REBALANCE_AFTER_JOIN_MS);
                }
            }
            Some(PresenceChange::Left(a)) => {
                warn!(agent = %a, "agent offline");
                self.alert(now_ms, AlertLevel::Warning, Some(&a), format!("{a} lost"));
                self.on_agent_lost(&a, now_ms);
            }
            None => {}
        }
    }

    /// The vehicles online that can take passes, with their open tasks.
    fn pass_holders(&self, except: Option<&AgentId>) -> Vec<Holder> {
        self.book
            .online_agents()
            .into_iter()
            .filter(|(id, kind, _)| {
                Some(id) != except && matches!(kind, VehicleKind::Ugv4ws | VehicleKind::Quadrotor)
            })
            .map(|(id, kind, status)| Holder {
                route: self.ledger.open_tasks_of(&id),
                agent: id,
                kind,
                endurance_s: match (status, work::field_speed_endurance(kind)) {
                    (Some(st), Some((_, full))) => f64::from(st.battery).clamp(0.0, 1.0) * full,
                    _ => f64::INFINITY,
                },
            })
            .collect()
    }

    /// The estimated seconds a task takes a vehicle of a kind (a pass of unknown length counts
    /// as a 100 m row).
    fn work_s(&self) -> impl Fn(&TaskId, VehicleKind) -> f64 + '_ {
        |t, kind| work::pass_work_s(self.ledger.pass_length(t).unwrap_or(100.0), kind)
    }

    /// Alerts for tasks given to a vehicle without the endurance for them.
    fn alert_beyond_endurance(&mut self, now_ms: u64, given: &[(TaskId, AgentId)]) {
        for (task, agent) in given {
            self.alert(
                now_ms,
                AlertLevel::Warning,
                Some(agent),
                format!(
                    "{task} given to {agent} beyond its endurance left: no vehicle online has enough"
                ),
            );
        }
    }

    /// Gives the holders whose routes changed their new routes.
    fn give_changed_routes(&mut self, holders: &[Holder]) {
        for h in holders {
            if h.route != self.ledger.open_tasks_of(&h.agent) {
                self.give_route(&h.agent, &h.route);
            }
        }
    }

    /// Shares out again the in-field work that waits or piles up after vehicles came back:
    /// the open tasks of vehicles still offline go to the capable vehicles online with the
    /// least work, then the routes are evened out with tasks not yet started ([`share`]). A
    /// task does not go back to a vehicle it was taken from (unless nobody else can do it):
    /// that vehicle was lost with it once.
    fn rebalance(&mut self, now_ms: u64) {
        use vigna_wire::messages::TaskState;
        if self.mission.phase_state(Phase::InField) != &PhaseState::Running {
            return;
        }
        let mut holders = self.pass_holders(None);
        if holders.is_empty() {
            return;
        }
        let waiting: Vec<TaskId> = self
            .ledger
            .entries()
            .iter()
            .filter(|e| !matches!(e.state, TaskState::Done | TaskState::Failed))
            .filter(|e| {
                e.agent
                    .as_ref()
                    .is_some_and(|a| holders.iter().all(|h| &h.agent != a))
            })
            .map(|e| e.task.clone())
            .collect();
        let need = |t: &TaskId| self.ledger.task(t).map(|t| t.requirement);
        // work goes back to a vehicle it was taken from only when nobody else can take it
        let fresh = |t: &TaskId, a: &AgentId| !self.ledger.was_taken_from(t, a);
        let shared = share::hand_out(&mut holders, &waiting, need, fresh, self.work_s());
        let (left, beyond) = (shared.left, shared.beyond_endurance);
        let not_started = |t: &TaskId| {
            self.ledger
                .entry(t)
                .is_some_and(|e| e.state == TaskState::Assigned && e.progress <= 0.0)
        };
        let moved =
            waiting.len() - left.len() + share::level(&mut holders, need, not_started, fresh);
        if moved == 0 {
            return;
        }
        self.alert_beyond_endurance(now_ms, &beyond);
        self.give_changed_routes(&holders);
        self.reassigned += moved as u64;
        let text = format!(
            "{moved} tasks shared out again among the {} vehicles online",
            holders.len()
        );
        info!("{text}");
        self.alert(now_ms, AlertLevel::Info, None, text);
        self.mission.set_tasks(self.ledger.counts());
    }

    /// A pass that failed on a vehicle goes to another capable vehicle online that it has not
    /// failed on (the one with the least work), from where the failed vehicle's reports left
    /// it. With no such vehicle it stays failed (and is tried again if one comes online while
    /// the work lasts).
    fn offer_failed_again(&mut self, now_ms: u64) {
        if self.mission.phase_state(Phase::InField) != &PhaseState::Running {
            return;
        }
        for (task, failed_on) in self.ledger.failed_tasks() {
            if !self.field_tasks.contains(&task) {
                continue;
            }
            let mut takers: Vec<Holder> = self
                .pass_holders(None)
                .into_iter()
                .filter(|h| !failed_on.contains(&h.agent))
                .collect();
            let need = |t: &TaskId| self.ledger.task(t).map(|t| t.requirement);
            let fresh = |t: &TaskId, a: &AgentId| !self.ledger.was_taken_from(t, a);
            let shared = share::hand_out(
                &mut takers,
                std::slice::from_ref(&task),
                need,
                fresh,
                self.work_s(),
            );
            if !shared.left.is_empty() {
                continue;
            }
            self.alert_beyond_endurance(now_ms, &shared.beyond_endurance);
            self.ledger.reopen_failed(&task);
            self.journal.push(Record::Reopened { task: task.clone() });
            self.give_changed_routes(&takers);
            self.faults.failed_offered_again += 1;
            let to = takers
                .iter()
                .find(|h| h.route.contains(&task))
                .map_or("?".to_owned(), |h| h.agent.to_string());
            let text = format!(
                "{task} failed on {}: offered to {to}",
                failed_on
                    .iter()
                    .map(|a| a.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            info!("{text}");
            self.alert(now_ms, AlertLevel::Info, None, text);
            self.mission.set_tasks(self.ledger.counts());
        }
    }

    /// A vehicle was lost: its unfinished passes go to the vehicles still online that can do
    /// them, each to the one with the least work left; a survey aircraft lost during its flight
    /// is waited for ([`SURVEY_RETURN_GRACE_MS`]) before the survey fails.
    fn on_agent_lost(&mut self, lost: &AgentId, now_ms: u64) {
        if self.survey.as_ref().is_some_and(|s| &s.agent == lost)
            && self.mission.phase_state(Phase::Survey) == &PhaseState::Running
        {
            if self.survey_lost_at_ms.is_none() {
                warn!(
                    agent = %lost,
                    "survey aircraft lost during the flight: waiting {} s for it to come back",
                    SURVEY_RETURN_GRACE_MS / 1000
                );
                self.survey_lost_at_ms = Some(now_ms);
            }
            return;
        }
        let open = self.ledger.open_tasks_of(lost);
        let silent_ms = self
            .book
            .last_status_ms(lost)
            .map_or(0, |t| now_ms.saturating_sub(t));
        if open.is_empty() || self.mission.phase_state(Phase::InField) != &PhaseState::Running {
            self.faults.lost.push((lost.clone(), now_ms, silent_ms, 0));
            return;
        }
        let mut takers = self.pass_holders(Some(lost));
        if takers.is_empty() {
            self.faults.lost.push((lost.clone(), now_ms, silent_ms, 0));
            return self.alert(
                now_ms,
                AlertLevel::Warning,
                Some(lost),
                format!(
                    "{} tasks of {lost} wait: no vehicle online to take them",
                    open.len()
                ),
            );
        }
        // each task to the capable vehicle with the least work left
        let need = |t: &TaskId| self.ledger.task(t).map(|t| t.requirement);
        let shared = share::hand_out(&mut takers, &open, need, |_, _| true, self.work_s());
        self.alert_beyond_endurance(now_ms, &shared.beyond_endurance);
        let waiting = shared.left;
        if !waiting.is_empty() {
            self.alert(
                now_ms,
                AlertLevel::Warning,
                Some(lost),
                format!(
                    "{} tasks of {lost} wait: no capable vehicle online",
                    waiting.len()
                ),
            );
        }
        let open: Vec<TaskId> = open.into_iter().filter(|t| !waiting.contains(t)).collect();
        let given: Vec<String> = takers
            .iter()
            .filter_map(|h| {
                let n = h.route.iter().filter(|t| open.contains(t)).count();
                (n > 0).then(|| format!("{n} to {}", h.agent))
            })
            .collect();
        self.give_changed_routes(&takers);
        self.reassigned += open.len() as u64;
        self.faults
            .lost
            .push((lost.clone(), now_ms, silent_ms, open.len() as u32));
        self.journal.push(Record::Lost {
            agent: lost.clone(),
            at_ms: now_ms,
            reassigned: open.len() as u32,
        });
        let text = format!(
            "{} tasks of {lost} reassigned: {}",
            open.len(),
            given.join(", ")
        );
        info!("{text}");
        self.alert(now_ms, AlertLevel::Info, Some(lost), text);
        self.mission.set_tasks(self.ledger.counts());
    }

    /// Re-sends an assignment an agent has not taken up (its status shows an older epoch).
    fn resend_unacknowledged(&mut self, now_ms: u64) {
        let mut again = Vec::new();
        for (id, (asg, at)) in &self.sent {
            let held = self.book.last_status(id).map_or(0, |s| s.task_epoch);
            if held < asg.epoch && now_ms.saturating_sub(*at) > 2000 && self.book.is_online(id) {
                again.push(asg.clone());
            }
        }
        for a in again {
            debug!(agent = %a.agent, epoch = a.epoch, "re-sending an assignment not yet held");
            self.outbox.push(a);
        }
    }

    /// The survey phase: plan the grid, give it to a fixed-wing agent.
    fn start_survey(&mut self, now_ms: u64) -> Result<(), PhaseState> {
        let Some((uav, _, _)) = self
            .book
            .online_agents()
            .into_iter()
            .find(|(_, k, _)| *k == VehicleKind::FixedWing)
        else {
            return Err(PhaseState::NotRun("no fixed-wing vehicle online".into()));
        };
        let (task, figures, grid) =
            work::survey_task(&self.scenario).map_err(PhaseState::Failed)?;
        info!(agent = %uav, waypoints = grid.len(), "survey: grid planned, flight assigned");
        self.mission.set_survey_plan(grid);
        self.add_task(task.clone(), "survey grid".into());
        self.journal.push(Record::Survey {
            task: task.id.clone(),
            agent: uav.clone(),
            figures: figures.clone(),
        });
        self.give_route(&uav, std::slice::from_ref(&task.id));
        self.survey = Some(SurveyRun {
            task: task.id,
            agent: uav,
            figures,
        });
        self.phase_started_ms = now_ms;
        Ok(())
    }

    fn finish_survey(&mut self, now_ms: u64, failure: Option<String>) {
        let Some(run) = &self.survey else { return };
        let mut figures = run.figures.clone();
        if let Some(f) = self.vehicle_figures.get(&run.agent) {
            figures.extend(f.iter().map(|(k, v)| (k.clone(), *v)));
        }
        let spacing = figures.get("spacing_m").copied().unwrap_or(0.0);
        figures.extend(work::capture_overlaps(
            &self.captures,
            spacing,
            &self.scenario.boundary,
        ));
        // the front overlap the plan was made for: say so when the flight did not hold it (a
        // tailwind raises the ground speed beyond the plan's at the camera's fixed rate)
        let target = work::SURVEY_FRONT_OVERLAP_PCT;
        figures.insert("front_overlap_target_pct".into(), target);
        let short = figures
            .get("front_overlap_min_pct")
            .copied()
            .filter(|f| *f < target);
        figures.insert(
            "front_overlap_held".into(),
            f64::from(short.is_none() as u8),
        );
        let agent = run.agent.clone();
        self.mission.set_figures(Phase::Survey, figures);
        if let Some(front) = short {
            let text = format!(
                "survey: the front overlap fell to {front:.1} % (planned ≥ {target:.0} %): the \
                 ground speed rose above the plan's at the camera's trigger rate (tailwind?)"
            );
            warn!("{text}");
            self.alert(now_ms, AlertLevel::Warning, Some(&agent), text);
        }
        let Some(run) = &self.survey else { return };
        let failure = failure.or_else(|| {
            self.ledger
                .entry(&run.task)
                .filter(|e| e.state == vigna_wire::messages::TaskState::Failed)
                .map(|e| e.note.clone().unwrap_or_else(|| "the flight failed".into()))
        });
        match failure {
            None => {
                info!(captures = self.captures.len(), "survey done");
                self.mission.set_phase(Phase::Survey, PhaseState::Done, 1.0);
            }
            Some(why) => {
                warn!("survey failed: {why}");
                self.mission
                    .set_phase(Phase::Survey, PhaseState::Failed(why), 1.0);
            }
        }
    }

    /// The map build's cloud: the field's own file, else a simulated one sampled inside the
    /// footprints of the images of a survey that was flown (the whole parcel without one).
    fn cloud_source(&self) -> CloudSource {
        if let Some(p) = &self.field_cloud {
            return CloudSource::File(p.clone());
        }
        let surveyed = self
            .mission
            .status()
            .phases
            .iter()
            .any(|r| r.phase == Phase::Survey && r.state == PhaseState::Done);
        CloudSource::Simulated {
            density_per_m2: self.map_density,
            footprints: if surveyed {
                self.captures.iter().map(|c| c.footprint).collect()
            } else {
                Vec::new()
            },
            seed: 1,
        }
    }

    /// Allocation: the map's passes shared out among the UGVs and quadrotors online.
    fn run_allocation(&mut self, now_ms: u64) -> PhaseState {
        let Some(map) = self.maps.last() else {
            return PhaseState::NotRun("no map".into());
        };
        if map.map.rows.len() < 2 {
            return PhaseState::NotRun(format!(
                "the map (version {}) has no rows: {}",
                map.map.version,
                if self.map_density > 0.0 || self.field_cloud.is_some() {
                    "the map build found none"
                } else {
                    "the map build was skipped"
                }
            ));
        }
        let vehicles: Vec<work::FieldVehicle> = self
            .book
            .online_agents()
            .into_iter()
            .filter(|(_, k, _)| matches!(k, VehicleKind::Ugv4ws | VehicleKind::Quadrotor))
            .map(|(id, kind, st)| work::FieldVehicle {
                id,
                kind,
                position: st.map_or(self.scenario.spec.home, |s| {
                    [s.pose.enu.east, s.pose.enu.north]
                }),
                battery: st.map_or(1.0, |s| f64::from(s.battery)),
            })
            .collect();
        let lengths = ledger::pass_lengths(&map.map);
        match work::allocate_passes(&map.map, &vehicles, 7) {
            Ok((tasks, plan, figures)) => {
                info!(
                    tasks = tasks.len(),
                    vehicles = vehicles.len(),
                    makespan_s = plan.makespan_s,
                    "allocation done"
                );
                for u in &plan.unassigned {
                    self.alert(
                        now_ms,
                        AlertLevel::Warning,
                        None,
                        format!("{} unassigned: {:?}", u.task_id, u.reason),
                    );
                }
                for t in &tasks {
                    let label = match &t.kind {
                        vigna_domain::TaskKind::Pass {
                            inter_row,
                            direction,
                            work,
                            ..
                        } => {
                            format!("inter-row {inter_row} {direction:?} ({work:?})").to_lowercase()
                        }
                        vigna_domain::TaskKind::Survey { .. } => "survey".into(),
                    };
                    self.add_task(t.clone(), label);
                }
                self.field_tasks = tasks.iter().map(|t| t.id.clone()).collect();
                self.journal
                    .push(Record::FieldTasks(self.field_tasks.clone()));
                self.ledger.set_pass_lengths(lengths);
                for v in &vehicles {
                    let route = work::route_of(&plan, &v.id);
                    if !route.is_empty() {
                        self.give_route(&v.id, &route);
                    }
                }
                self.mission.set_figures(Phase::Allocation, figures);
                self.mission.set_tasks(self.ledger.counts());
                PhaseState::Done
            }
            Err(e) => PhaseState::Failed(e),
        }
    }

    /// The in-field phase's figures: task counts and every vehicle's closed-loop figures.
    fn in_field_figures(&self) -> BTreeMap<String, f64> {
        let mut f = BTreeMap::new();
        let (mut done, mut failed) = (0.0, 0.0);
        for id in &self.field_tasks {
            match self.ledger.entry(id).map(|e| e.state) {
                Some(vigna_wire::messages::TaskState::Done) => done += 1.0,
                Some(vigna_wire::messages::TaskState::Failed) => failed += 1.0,
                _ => {}
            }
        }
        f.insert("passes".into(), self.field_tasks.len() as f64);
        f.insert("passes_done".into(), done);
        f.insert("passes_failed".into(), failed);
        f.insert("reassigned".into(), self.reassigned as f64);
        f.extend(self.fault_figures());
        for (agent, figs) in &self.vehicle_figures {
            if self.survey.as_ref().is_some_and(|s| &s.agent == agent) {
                continue;
            }
            for (k, v) in figs {
                f.insert(format!("{agent}.{k}"), *v);
            }
        }
        f
    }

    /// The `faults.*` figures: what went wrong and how the mission coped.
    /// (An empty f64 sum is -0.0: the sums add 0.0 so that the report says 0.)
    fn fault_figures(&self) -> BTreeMap<String, f64> {
        let l = &self.faults.lost;
        let silent_max = l.iter().map(|x| x.2).max().unwrap_or(0) as f64;
        [
            ("faults.vehicles_lost", l.len() as f64),
            (
                "faults.tasks_reassigned",
                l.iter().map(|x| f64::from(x.3)).sum::<f64>() + 0.0,
            ),
            ("faults.silent_before_detection_ms_max", silent_max),
            ("faults.vehicles_rejoined", f64::from(self.faults.rejoined)),
            (
                "faults.coordinator_restarts",
                f64::from(self.faults.coordinator_restarts),
            ),
            (
                "faults.events_duplicate",
                self.faults.events_duplicate as f64,
            ),
            (
                "faults.events_stale_incarnation",
                self.faults.events_stale as f64,
            ),
            ("faults.events_gap_skipped", self.inbox.skipped as f64),
            ("faults.reports_refused", self.faults.reports_refused as f64),
            (
                "faults.failed_offered_again",
                f64::from(self.faults.failed_offered_again),
            ),
            ("faults.tasks_resumed", self.ledger.resumed().len() as f64),
            (
                "faults.resumed_skipped_m",
                self.ledger
                    .resumed()
                    .iter()
                    .map(|r| r.skipped_m)
                    .sum::<f64>()
                    + 0.0,
            ),
            ("faults.garbage_dropped", {
                let d = &self.book.dropped;
                (d.status + d.events + d.other) as f64
            }),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// Moves the mission on: waits for the fleet (or its deadline), then runs the phases in
    /// order; a running phase is supervised until it ends or times out.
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
        self.resend_unacknowledged(now_ms);
        for ev in self.inbox.expire(now_ms) {
            warn!(agent = %ev.agent, seq = ev.seq, "gave up waiting for earlier events");
            self.ack_due.insert(ev.agent.clone());
            self.apply_event(ev, now_ms);
        }
        self.recover_missing_agents(now_ms);
        if self.rebalance_at_ms.is_some_and(|t| now_ms >= t) {
            self.rebalance_at_ms = None;
            self.rebalance(now_ms);
        }
        self.offer_failed_again(now_ms);
        let timed_out = now_ms.saturating_sub(self.phase_started_ms) > self.phase_timeout_ms;
        match self.mission.status().phase {
            Some(Phase::MapBuild) => return,
            Some(Phase::Survey) => {
                let Some(run) = &self.survey else { return };
                let task = run.task.clone();
                if let Some(e) = self.ledger.entry(&task) {
                    let p = e.progress;
                    self.mission.set_progress(Phase::Survey, p);
                }
                let lost_for = self.survey_lost_at_ms.map(|t| now_ms.saturating_sub(t));
                if self.ledger.is_finished(&task) {
                    self.finish_survey(now_ms, None);
                } else if lost_for.is_some_and(|d| d >= SURVEY_RETURN_GRACE_MS) {
                    let agent = run.agent.clone();
                    self.finish_survey(
                        now_ms,
                        Some(format!(
                            "{agent} was lost during the flight and not back within {} s",
                            SURVEY_RETURN_GRACE_MS / 1000
                        )),
                    );
                } else if timed_out {
                    self.finish_survey(
                        now_ms,
                        Some(format!(
                            "no end of flight after {} s",
                            self.phase_timeout_ms / 1000
                        )),
                    );
                } else {
                    return;
                }
            }
            Some(Phase::InField) => {
                let open = self
                    .field_tasks
                    .iter()
                    .filter(|t| !self.ledger.is_finished(t))
                    .count();
                let n = self.field_tasks.len().max(1);
                let progress: f32 = self
                    .field_tasks
                    .iter()
                    .filter_map(|t| self.ledger.entry(t))
                    .map(|e| e.progress)
                    .sum::<f32>()
                    / n as f32;
                self.mission.set_progress(Phase::InField, progress);
                if open == 0 || timed_out {
                    let figures = self.in_field_figures();
                    self.mission.set_figures(Phase::InField, figures);
                    let state = if open == 0 {
                        info!("in-field work done");
                        PhaseState::Done
                    } else {
                        PhaseState::Failed(format!(
                            "{open} passes not finished after {} s",
                            self.phase_timeout_ms / 1000
                        ))
                    };
                    self.mission.set_phase(Phase::InField, state, 1.0);
                } else {
                    return;
                }
            }
            Some(Phase::Allocation) | None => {}
        }
        while let Some(phase) = self.mission.next_pending() {
            self.phase_started_ms = now_ms;
            match phase {
                Phase::Survey if self.field_cloud.is_some() && !self.fly_survey => {
                    let why = format!(
                        "the map comes from the field's own cloud {}; the survey is flown only \
                         when asked for its report (fly_survey = true, --fly-survey)",
                        self.field_cloud
                            .as_ref()
                            .map_or(String::new(), |p| p.display().to_string())
                    );
                    info!(phase = phase.as_str(), "phase not run: {why}");
                    self.mission.set_phase(phase, PhaseState::NotRun(why), 0.0);
                }
                Phase::Survey => match self.start_survey(now_ms) {
                    Ok(()) => {
                        self.mission.set_phase(phase, PhaseState::Running, 0.0);
                        return;
                    }
                    Err(state) => {
                        info!(phase = phase.as_str(), "phase not run: {state:?}");
                        self.mission.set_phase(phase, state, 0.0);
                    }
                },
                Phase::MapBuild if self.map_density > 0.0 || self.field_cloud.is_some() => {
                    if !self.map_build_running {
                        self.map_build_running = true;
                        let source = self.cloud_source();
                        match &source {
                            CloudSource::File(p) => {
                                info!(cloud = %p.display(), "map build: the field's own cloud");
                            }
                            CloudSource::Simulated { footprints, .. } if footprints.is_empty() => {
                                info!(
                                    density = self.map_density,
                                    "map build: simulated cloud of the whole parcel (no survey images)"
                                );
                            }
                            CloudSource::Simulated { footprints, .. } => info!(
                                density = self.map_density,
                                images = footprints.len(),
                                "map build: simulated cloud inside the survey's image footprints"
                            ),
                        }
                        self.mission.set_phase(phase, PhaseState::Running, 0.0);
                        let (scenario, tx) = (self.scenario.clone(), self.map_built.clone());
                        let plot_dir = self.plot_dir.clone();
                        tokio::task::spawn_blocking(move || {
                            let built = build_map_phase(&scenario, &source, plot_dir.is_some());
                            if let (Ok(b), Some(dir)) = (&built, &plot_dir) {
                                write_plots(dir, &b.plots);
                            }
                            let _ = tx.blocking_send(built);
                        });
                    }
                    return;
                }
                Phase::MapBuild => {
                    info!("phase map-build not run: {MAP_BUILD_SKIPPED}");
                    self.mission.set_phase(
                        phase,
                        PhaseState::NotRun(MAP_BUILD_SKIPPED.into()),
                        0.0,
                    );
                }
                Phase::Allocation => {
                    let state = self.run_allocation(now_ms);
                    if state != PhaseState::Done {
                        info!(phase = phase.as_str(), "phase not run: {state:?}");
                    }
                    self.mission.set_phase(phase, state, 1.0);
                }
                Phase::InField => {
                    if self.field_tasks.is_empty() {
                        let why = "no passes were allocated".to_string();
                        self.mission.set_phase(phase, PhaseState::NotRun(why), 0.0);
                    } else {
                        info!(passes = self.field_tasks.len(), "in-field work starts");
                        self.mission.set_phase(phase, PhaseState::Running, 0.0);
                        return;
                    }
                }
            }
        }
        if self.mission.finish_if_concluded(now_ms)
            && self.published_revision != Some(self.mission.revision())
        {
            info!("mission finished");
        }
    }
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

    let setup_dashboard = setup.dashboard;
    let mut dashboard_map_hash: Option<String> = None;
    let now = clock.now_ms();
    let expected = setup.fleet.vehicles.iter().map(|v| (v.id.clone(), v.kind));
    let (map_built_tx, mut map_built_rx) = tokio::sync::mpsc::channel(1);
    let mut state = State {
        scenario: Arc::new(setup.scenario.clone()),
        map_density: setup.fleet.map_density_per_m2,
        field_cloud: setup
            .fleet
            .field
            .as_ref()
            .map(|f| setup.fleet.base_dir.join(&f.cloud)),
        fly_survey: setup.fleet.field.as_ref().is_some_and(|f| f.fly_survey),
        plot_dir: setup.plot_dir.clone(),
        map_built: map_built_tx,
        map_build_running: false,
        book: FleetBook::new(expected),
        mission: Mission::new(setup.fleet.fleet.clone(), &setup.scenario.spec.name),
        maps: vec![],
        published_revision: None,
        inbox: Inbox::new(),
        ack_due: BTreeSet::new(),
        journal: vec![],
        journalled_mission: None,
        ledger: Ledger::new(now),
        outbox: vec![],
        sent: BTreeMap::new(),
        survey: None,
        captures: vec![],
        field_tasks: vec![],
        vehicle_figures: BTreeMap::new(),
        alerts: VecDeque::new(),
        reassigned: 0,
        faults: Faults::default(),
        recovery_deadline_ms: None,
        rebalance_at_ms: None,
        survey_lost_at_ms: None,
        phase_started_ms: now,
        phase_timeout_ms: (setup.fleet.phase_timeout_s * 1000.0) as u64,
        started_ms: now,
        wait_ms: (setup.fleet.wait_for_fleet_s * 1000.0) as u64,
        keys: keys.clone(),
    };
    let mut journal = setup.journal;
    if setup.resume.is_empty() {
        state.publish_map(prior_map(&setup.scenario, 1, 2.0));
    } else {
        state.restore(setup.resume, now, RESTART_GRACE_MS);
    }
    state.journal.insert(0, Record::Started { at_ms: now });
    let _token = session
        .liveliness()
        .declare_token(keys.coordinator_alive())
        .await
        .map_err(z)?;
    info!(
        fleet = %setup.fleet.fleet,
        vehicles = setup.fleet.vehicles.len(),
        ledger = %journal.path().display(),
        "coordinator ready"
    );
    let mut last_ack_round_ms = now;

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
            Event::AgentReport(s) => state.on_event(&s, now),
            Event::Liveliness(s) => state.on_liveliness(&s, now),
            Event::Tick => {
                state.tick(now);
                if let Some(d) = &setup_dashboard {
                    d.status.send_replace(Arc::new(state.fleet_status(now)));
                    let latest = state.maps.last().map(|m| m.hash.clone());
                    if latest != dashboard_map_hash {
                        d.map.send_replace(state.maps.last().cloned().map(Arc::new));
                        dashboard_map_hash = latest;
                    }
                }
            }
            Event::MapBuilt(r) => state.on_map_built(r, now),
            Event::Shutdown => break,
        }
        // Nothing is acknowledged or sent before it is on disk.
        state.journal_mission();
        if !state.journal.is_empty() {
            match journal.append(&state.journal) {
                Ok(()) => state.journal.clear(),
                Err(e) => {
                    warn!("{e}; acknowledgements and routes wait until the ledger is written");
                    continue;
                }
            }
        }
        if now.saturating_sub(last_ack_round_ms) >= ACK_ROUND_MS {
            last_ack_round_ms = now;
            for (id, ..) in state.book.online_agents() {
                state.ack_due.insert(id);
            }
        }
        for agent in std::mem::take(&mut state.ack_due) {
            let Some((incarnation, seq)) = state.inbox.acked(&agent) else {
                continue;
            };
            let ack = EventAck {
                agent: agent.clone(),
                incarnation,
                seq,
            };
            match encode(&ack) {
                Ok(bytes) => {
                    if let Err(e) = session.put(keys.agent(&agent, AgentKey::Ack), bytes).await {
                        debug!(%agent, "cannot acknowledge: {e}");
                    }
                }
                Err(e) => warn!("cannot encode an acknowledgement: {e}"),
            }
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
        // routes after the mission, so an agent hears of a new map before the work on it
        for asg in std::mem::take(&mut state.outbox) {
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
            state.sent.insert(asg.agent.clone(), (asg, now));
        }
    }
    state.journal_mission();
    if let Err(e) = journal.append(&state.journal) {
        warn!("{e}");
    }
    info!(captures = state.captures.len(), "coordinator stopping");
    session.close().await.map_err(z)?;
    Ok(())
}
