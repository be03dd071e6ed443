//! The coordinator's decisions, as a pure state machine: [`Coordinator::handle`] takes one
//! decoded input (an agent's status or event, a presence change, a finished map build, a tick)
//! with the time, and returns the effects to carry out (journal records, acknowledgements, the
//! mission and the routes to put, a map build to start, plots to write). No zenoh, no clock, no
//! threads: the zenoh shell (`crate::runtime`) decodes, calls `handle` and carries out the
//! effects, and the unit tests drive it directly.
//!
//! By concern: phase progression ([`phases`]), supervision and reassignment ([`supervision`]),
//! event intake ([`intake`]), restore from the journal ([`restore`]), figures ([`figures`]).
//!
//! **Durability.** The effects of one input come in this order: those that do not wait for the
//! disk ([`Effect::BuildMap`], [`Effect::WritePlots`]), then [`Effect::Journal`] with every record
//! of the turn, then what must not go out before those records are on disk
//! ([`Effect::Ack`], [`Effect::PublishMission`], [`Effect::SendRoute`]). When the journal cannot
//! be written, the shell hands the rest back with [`Coordinator::retry_later`]: they go out
//! after the next successful write.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;

use tracing::{info, warn};
use vigna_domain::task::WorkKind;
use vigna_domain::{AgentId, Scenario, TaskId, VehicleKind, VineyardMap};
use vigna_wire::messages::{
    Alert, AlertLevel, Capture, EventAck, FleetStatus, MapResource, MissionStatus, TaskAssignment,
};
use vigna_wire::{FleetKeys, MapSelector, map_hash};

use crate::config::FleetConfig;
use crate::fleet::FleetBook;
use crate::inbox::Inbox;
use crate::journal::Record;
use crate::ledger::Ledger;
use crate::map_phase::{BuiltMap, CloudSource};
use crate::mission_record::Mission;
use crate::prior_map::prior_map;

mod figures;
mod intake;
mod phases;
mod restore;
mod supervision;
#[cfg(test)]
mod tests;

/// How long a restarted coordinator waits for the agents holding work to reappear before it
/// counts them lost.
pub const RESTART_GRACE_MS: u64 = 6000;

/// How long after a lost vehicle comes back the waiting work is shared out again (ms).
pub(crate) const REBALANCE_AFTER_JOIN_MS: u64 = 3000;
/// How long a survey aircraft lost during its flight may take to come back before the survey
/// fails: a link cut or a lapsed lease is not a lost aircraft, which flies on on board and keeps
/// its captures until they are acknowledged.
pub(crate) const SURVEY_RETURN_GRACE_MS: u64 = 15_000;

/// How long after the mission starts the survey waits for the aircraft's first status, which
/// carries its performance envelope (ms).
pub(crate) const ENVELOPE_WAIT_MS: u64 = 5000;

/// How often every agent heard from is acknowledged again (an acknowledgement may be lost).
pub(crate) const ACK_ROUND_MS: u64 = 1000;

/// What the coordinator reacts to, decoded from zenoh by the shell.
#[derive(Debug)]
pub enum Input {
    /// A payload on an agent's status key.
    Status { key: String, payload: Vec<u8> },
    /// A payload on an agent's events key.
    Event { key: String, payload: Vec<u8> },
    /// An agent's liveliness token appeared (`present`) or went.
    Presence { key: String, present: bool },
    /// A map build the coordinator asked for ([`Effect::BuildMap`]) ended.
    MapBuilt(Result<Box<BuiltMap>, String>),
    /// Time passed (the shell ticks every 100 ms).
    Tick,
}

/// What the shell carries out for the coordinator, in the order given.
#[derive(Debug)]
pub enum Effect {
    /// Run the map build on a blocking thread and hand its result back as [`Input::MapBuilt`].
    BuildMap {
        scenario: Arc<Scenario>,
        source: CloudSource,
        /// Draw the map's plots too.
        plots: bool,
    },
    /// Write the map build's plots (name, SVG text) into `dir`.
    WritePlots {
        dir: PathBuf,
        plots: Vec<(&'static str, String)>,
    },
    /// Append these records to the journal, as one transaction synced to disk. What follows
    /// waits for it.
    Journal(Vec<Record>),
    /// Acknowledge an agent's events up to `seq` (put on `agent/ID/ack`).
    Ack(EventAck),
    /// Put the mission on `mission` (it changed).
    PublishMission(MissionStatus),
    /// Put a route on `agent/ID/task`.
    SendRoute(TaskAssignment),
}

pub struct Coordinator {
    scenario: Arc<Scenario>,
    map_density: f64,
    /// The user's own cloud (a field given with `--cloud`): the map is built from it.
    field_cloud: Option<PathBuf>,
    /// With a field: fly the survey anyway, for its report.
    fly_survey: bool,
    plot_dir: Option<PathBuf>,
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
    /// Closed-loop figures per vehicle over the whole mission: its sorties' figures merged
    /// (`crate::sortie_figures`).
    vehicle_figures: BTreeMap<AgentId, BTreeMap<String, f64>>,
    /// Each vehicle's figures sortie by sortie, in the order they ended.
    sortie_figures: BTreeMap<AgentId, Vec<BTreeMap<String, f64>>>,
    alerts: VecDeque<Alert>,
    reassigned: u64,
    faults: Faults,
    /// After a restart: when agents holding work that have not reappeared count as lost.
    recovery_deadline_ms: Option<u64>,
    /// After a vehicle came back: when the waiting work is shared out again (see
    /// [`Coordinator::rebalance`]), late enough for the others coming back with it to be seen.
    rebalance_at_ms: Option<u64>,
    /// When the survey aircraft was lost during its flight (it has until then + the grace to
    /// come back before the survey fails).
    survey_lost_at_ms: Option<u64>,
    /// Performance envelopes the fleet file gives, in place of those the agents advertise.
    envelopes: BTreeMap<AgentId, vigna_domain::PerformanceEnvelope>,
    /// The work each vehicle of the fleet file has the implements for (others: their kind's).
    capabilities: BTreeMap<AgentId, BTreeSet<WorkKind>>,
    /// The work the fleet file's work list asks along each inter-row (scouting when absent).
    work_plan: BTreeMap<u32, WorkKind>,
    phase_started_ms: u64,
    phase_timeout_ms: u64,
    started_ms: u64,
    wait_ms: u64,
    /// When every agent heard from was last acknowledged (acknowledgements may be lost).
    last_ack_round_ms: u64,
    /// Effects of the input being handled that do not wait for the journal (map builds, plots).
    effects: Vec<Effect>,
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

impl Coordinator {
    /// A coordinator for `fleet` in `scenario` at `now_ms`: a new mission (it publishes the
    /// prior map), or, with the records of an unfinished one, that mission resumed. The records
    /// of its first turn (among them [`Record::Started`]) come out with the first input.
    pub fn start(
        fleet: &FleetConfig,
        scenario: Scenario,
        plot_dir: Option<PathBuf>,
        resume: Vec<Record>,
        now_ms: u64,
    ) -> Self {
        let expected = fleet.vehicles.iter().map(|v| (v.id.clone(), v.kind));
        let mut c = Coordinator {
            map_density: fleet.map_density_per_m2,
            field_cloud: fleet.field.as_ref().map(|f| fleet.base_dir.join(&f.cloud)),
            fly_survey: fleet.field.as_ref().is_some_and(|f| f.fly_survey),
            plot_dir,
            map_build_running: false,
            book: FleetBook::new(expected),
            mission: Mission::new(fleet.fleet.clone(), &scenario.spec.name),
            maps: vec![],
            published_revision: None,
            inbox: Inbox::new(),
            ack_due: BTreeSet::new(),
            journal: vec![],
            journalled_mission: None,
            ledger: Ledger::new(now_ms),
            outbox: vec![],
            sent: BTreeMap::new(),
            survey: None,
            captures: vec![],
            field_tasks: vec![],
            vehicle_figures: BTreeMap::new(),
            sortie_figures: BTreeMap::new(),
            alerts: VecDeque::new(),
            reassigned: 0,
            faults: Faults::default(),
            recovery_deadline_ms: None,
            rebalance_at_ms: None,
            survey_lost_at_ms: None,
            envelopes: fleet
                .vehicles
                .iter()
                .filter_map(|v| Some((v.id.clone(), v.envelope?)))
                .collect(),
            // the fleet file was checked when it was read: a bad list cannot come here
            capabilities: fleet
                .vehicles
                .iter()
                .map(|v| {
                    let caps = v
                        .capability_set()
                        .unwrap_or_else(|_| crate::passes::default_capabilities(v.kind));
                    (v.id.clone(), caps)
                })
                .collect(),
            work_plan: fleet.work_plan().unwrap_or_default(),
            phase_started_ms: now_ms,
            phase_timeout_ms: (fleet.phase_timeout_s * 1000.0) as u64,
            started_ms: now_ms,
            wait_ms: (fleet.wait_for_fleet_s * 1000.0) as u64,
            keys: FleetKeys::new(&fleet.fleet),
            last_ack_round_ms: now_ms,
            effects: vec![],
            scenario: Arc::new(scenario),
        };
        if resume.is_empty() {
            let prior = prior_map(&c.scenario, 1, 2.0);
            c.publish_map(prior);
        } else {
            c.restore(resume, now_ms, RESTART_GRACE_MS);
        }
        c.journal.insert(0, Record::Started { at_ms: now_ms });
        c
    }

    /// Handles one input at `now_ms` and returns what to carry out, in order (see the module's
    /// *Durability*).
    pub fn handle(&mut self, input: Input, now_ms: u64) -> Vec<Effect> {
        match input {
            Input::Status { key, payload } => self.on_status(&key, &payload, now_ms),
            Input::Event { key, payload } => self.on_event(&key, &payload, now_ms),
            Input::Presence { key, present } => self.on_presence(&key, present, now_ms),
            Input::MapBuilt(result) => self.on_map_built(result, now_ms),
            Input::Tick => self.tick(now_ms),
        }
        self.turn_effects(now_ms)
    }

    /// The effects of the turn: the immediate ones, the journal, then acknowledgements, the
    /// mission and the routes.
    fn turn_effects(&mut self, now_ms: u64) -> Vec<Effect> {
        let mut out = std::mem::take(&mut self.effects);
        self.journal_mission();
        if !self.journal.is_empty() {
            out.push(Effect::Journal(std::mem::take(&mut self.journal)));
        }
        if now_ms.saturating_sub(self.last_ack_round_ms) >= ACK_ROUND_MS {
            self.last_ack_round_ms = now_ms;
            for (id, ..) in self.book.online_agents() {
                self.ack_due.insert(id);
            }
        }
        for agent in std::mem::take(&mut self.ack_due) {
            if let Some((incarnation, seq)) = self.inbox.acked(&agent) {
                out.push(Effect::Ack(EventAck {
                    agent,
                    incarnation,
                    seq,
                }));
            }
        }
        if self.published_revision != Some(self.mission.revision()) {
            self.published_revision = Some(self.mission.revision());
            out.push(Effect::PublishMission(self.mission.status().clone()));
        }
        // routes after the mission, so an agent hears of a new map before the work on it
        for asg in std::mem::take(&mut self.outbox) {
            self.sent.insert(asg.agent.clone(), (asg.clone(), now_ms));
            out.push(Effect::SendRoute(asg));
        }
        out
    }

    /// Takes back effects the shell could not carry out because the journal could not be
    /// written: the records are written before the next turn's, and the acknowledgements, the
    /// mission and the routes go out after that write.
    pub fn retry_later(&mut self, effects: Vec<Effect>) {
        for e in effects {
            match e {
                Effect::Journal(mut records) => {
                    records.append(&mut self.journal);
                    self.journal = records;
                }
                Effect::Ack(ack) => {
                    self.ack_due.insert(ack.agent);
                }
                Effect::PublishMission(_) => self.published_revision = None,
                Effect::SendRoute(asg) => self.outbox.push(asg),
                // carried out before the journal: never handed back
                Effect::BuildMap { .. } | Effect::WritePlots { .. } => {}
            }
        }
    }

    /// The records still to journal when the coordinator stops.
    pub fn closing_records(&mut self) -> Vec<Record> {
        self.journal_mission();
        std::mem::take(&mut self.journal)
    }

    /// The mission as a `get` on `vigna/FLEET/mission` is answered.
    pub fn mission_status(&self) -> &MissionStatus {
        self.mission.status()
    }

    /// The newest published map.
    pub fn latest_map(&self) -> Option<&MapResource> {
        self.maps.last()
    }

    /// Survey captures received so far.
    pub fn captures(&self) -> usize {
        self.captures.len()
    }

    /// The fleet status a `get` on `vigna/FLEET/status` is answered with.
    pub fn fleet_status(&self, now_ms: u64) -> FleetStatus {
        FleetStatus {
            mission: self.mission.status().clone(),
            agents: self.book.entries(now_ms),
            tasks: self.ledger.entries().to_vec(),
            alerts: self.alerts.iter().cloned().collect(),
            dropped: self.book.dropped,
            now_ms,
        }
    }

    /// A published map, by version or the latest.
    pub fn map(&self, sel: MapSelector) -> Option<&MapResource> {
        match sel {
            MapSelector::Latest => self.maps.last(),
            MapSelector::Version(v) => self.maps.iter().find(|m| m.map.version == v),
        }
    }

    pub(super) fn publish_map(&mut self, map: VineyardMap) {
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

    pub(super) fn add_task(&mut self, task: vigna_domain::Task, label: String) {
        self.journal.push(Record::TaskAdded {
            task: task.clone(),
            label: label.clone(),
        });
        self.ledger.add(task, label);
    }

    /// The work `agent` has the implements for: the fleet file's list, else its kind's.
    pub(super) fn capabilities_of(&self, agent: &AgentId, kind: VehicleKind) -> BTreeSet<WorkKind> {
        self.capabilities
            .get(agent)
            .cloned()
            .unwrap_or_else(|| crate::passes::default_capabilities(kind))
    }

    /// Records the passes no vehicle online can take (`why`), or that are taken again (`why`
    /// `None`), in the allocation phase's notes ([`crate::passes::UNASSIGNABLE_NOTE_PREFIX`]):
    /// the status and `report.json` show them.
    pub(super) fn set_unassignable(&mut self, tasks: &[TaskId], why: Option<&str>) {
        use vigna_wire::messages::Phase;
        let mut notes = self.mission.notes(Phase::Allocation).clone();
        let before = notes.clone();
        for t in tasks {
            let key = format!("{}{t}", crate::passes::UNASSIGNABLE_NOTE_PREFIX);
            match why {
                Some(w) => notes.insert(key, w.to_owned()),
                None => notes.remove(&key),
            };
        }
        if notes != before {
            self.mission.set_notes(Phase::Allocation, notes);
        }
    }

    /// Gives `agent` the route `ids`: the ledger, the journal and the outbox.
    pub(super) fn give_route(&mut self, agent: &AgentId, ids: &[TaskId]) {
        let asg = self.ledger.assign(agent, ids);
        self.journal.push(Record::Assigned {
            agent: agent.clone(),
            epoch: asg.epoch,
            tasks: asg.route.iter().map(|t| t.id.clone()).collect(),
        });
        self.outbox.push(asg);
    }

    /// Journals the mission when a phase changed state since it was last journalled.
    pub(super) fn journal_mission(&mut self) {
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

    pub(super) fn alert(
        &mut self,
        now_ms: u64,
        level: AlertLevel,
        agent: Option<&AgentId>,
        text: String,
    ) {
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
}
