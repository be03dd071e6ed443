//! The coordinator's decisions without zenoh: inputs in, effects out, time passed by hand.

use std::collections::BTreeMap;

use vigna_domain::{AgentId, Enu, GeoPoint, PerformanceEnvelope, TaskId, VehicleKind};
use vigna_wire::messages::{
    AgentEvent, AgentState, AgentStatus, EventBody, Phase, PhaseState, Pose, TaskAssignment,
    TaskState,
};
use vigna_wire::{AgentKey, encode};

use super::{Coordinator, Effect, Input};
use crate::config::FleetConfig;
use crate::journal::Record;
use crate::map_phase::build_map_phase;

/// A low-density map build keeps the test quick; it still finds the parcel's 16 rows.
const FLEET: &str = r#"
fleet = "t"
wait_for_fleet_s = 30.0
map_density_per_m2 = 20.0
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

fn id(s: &str) -> AgentId {
    AgentId::new(s).unwrap()
}

fn envelope() -> PerformanceEnvelope {
    PerformanceEnvelope {
        turn_radius_m: 50.0,
        turn_step_rad: 30f64.to_radians(),
        climb_gradient_max: 0.0099,
    }
}

/// Drives a [`Coordinator`] and keeps what it asked for.
struct Drive {
    core: Coordinator,
    fleet: FleetConfig,
    now: u64,
    journal: Vec<Record>,
    routes: Vec<TaskAssignment>,
    builds: Vec<Effect>,
    /// The mission's phase at every publication, without repeats.
    phases: Vec<Option<Phase>>,
    finished: bool,
    seq: BTreeMap<AgentId, u64>,
    epoch: BTreeMap<AgentId, u64>,
}

impl Drive {
    fn new(toml: &str) -> Self {
        let fleet = FleetConfig::parse(toml, "test fleet", std::path::Path::new(".")).unwrap();
        let scenario = fleet.scenario().unwrap();
        let now = 1_000_000;
        Drive {
            core: Coordinator::start(&fleet, scenario, None, vec![], now),
            fleet,
            now,
            journal: vec![],
            routes: vec![],
            builds: vec![],
            phases: vec![],
            finished: false,
            seq: BTreeMap::new(),
            epoch: BTreeMap::new(),
        }
    }

    fn keys(&self) -> vigna_wire::FleetKeys {
        vigna_wire::FleetKeys::new(&self.fleet.fleet)
    }

    fn run(&mut self, input: Input) -> Vec<Effect> {
        let effects = self.core.handle(input, self.now);
        let mut kept = vec![];
        for e in effects {
            match e {
                Effect::Journal(r) => self.journal.extend(r),
                Effect::SendRoute(a) => {
                    self.epoch.insert(a.agent.clone(), a.epoch);
                    self.routes.push(a);
                }
                Effect::PublishMission(m) => {
                    if self.phases.last() != Some(&m.phase) {
                        self.phases.push(m.phase);
                    }
                    self.finished = m.finished;
                }
                e @ Effect::BuildMap { .. } => self.builds.push(e),
                other => kept.push(other),
            }
        }
        kept
    }

    fn tick(&mut self, ms: u64) {
        self.now += ms;
        self.run(Input::Tick);
    }

    fn presence(&mut self, agent: &str, present: bool) {
        let key = self.keys().agent(&id(agent), AgentKey::Alive);
        self.run(Input::Presence { key, present });
    }

    fn status(&mut self, agent: &str, kind: VehicleKind) {
        let a = id(agent);
        let s = AgentStatus {
            agent: a.clone(),
            kind,
            incarnation: 1,
            seq: 0,
            sim_time_s: 0.0,
            state: AgentState::Idle,
            task: None,
            task_epoch: self.epoch.get(&a).copied().unwrap_or(0),
            progress: 0.0,
            battery: 1.0,
            pose: Pose {
                enu: Enu::new(0.0, 0.0, 0.0),
                geo: GeoPoint::new(44.6, 7.9, 300.0),
                yaw_deg: 0.0,
            },
            speed_mps: 0.0,
            map_version: None,
            held_events: 0,
            figures: BTreeMap::new(),
            envelope: (kind == VehicleKind::FixedWing).then(envelope),
        };
        let key = self.keys().agent(&a, AgentKey::Status);
        self.run(Input::Status {
            key,
            payload: encode(&s).unwrap(),
        });
    }

    fn join(&mut self, agent: &str, kind: VehicleKind) {
        self.presence(agent, true);
        self.status(agent, kind);
    }

    fn event(&mut self, agent: &str, body: EventBody) {
        let a = id(agent);
        let seq = self.seq.entry(a.clone()).or_insert(0);
        *seq += 1;
        let ev = AgentEvent {
            agent: a.clone(),
            incarnation: 1,
            seq: *seq,
            sim_time_s: 0.0,
            body,
        };
        let key = self.keys().agent(&a, AgentKey::Events);
        self.run(Input::Event {
            key,
            payload: encode(&ev).unwrap(),
        });
    }

    /// `agent` accepts and finishes `task` under its latest route's epoch.
    fn work(&mut self, agent: &str, task: &TaskId) {
        let epoch = self.epoch[&id(agent)];
        self.event(
            agent,
            EventBody::TaskAccepted {
                task: task.clone(),
                epoch,
            },
        );
        self.event(
            agent,
            EventBody::TaskDone {
                task: task.clone(),
                epoch,
                figures: BTreeMap::new(),
            },
        );
    }

    fn last_route(&self, agent: &str) -> Option<&TaskAssignment> {
        self.routes.iter().rev().find(|r| r.agent.as_str() == agent)
    }

    fn task_state(&self, task: &TaskId) -> Option<(TaskState, Option<AgentId>)> {
        let s = self.core.fleet_status(self.now);
        s.tasks
            .iter()
            .find(|t| &t.task == task)
            .map(|t| (t.state, t.agent.clone()))
    }

    fn phase_state(&self, p: Phase) -> PhaseState {
        self.core.mission.phase_state(p).clone()
    }

    /// Joins the fleet, flies the survey, builds the map: in-field work starts.
    fn reach_in_field(&mut self) {
        self.join("uav-1", VehicleKind::FixedWing);
        self.join("ugv-1", VehicleKind::Ugv4ws);
        self.join("quad-1", VehicleKind::Quadrotor);
        self.tick(100);
        assert_eq!(self.phase_state(Phase::Survey), PhaseState::Running);
        let survey = self.last_route("uav-1").expect("the survey is sent").route[0]
            .id
            .clone();
        self.work("uav-1", &survey);
        self.tick(100);
        assert_eq!(self.phase_state(Phase::Survey), PhaseState::Done);
        assert_eq!(self.phase_state(Phase::MapBuild), PhaseState::Running);
        let Some(Effect::BuildMap {
            scenario,
            source,
            plots,
        }) = self.builds.pop()
        else {
            panic!("no map build asked for");
        };
        let built = build_map_phase(&scenario, &source, plots);
        self.run(Input::MapBuilt(built.map(Box::new)));
        assert_eq!(self.phase_state(Phase::Allocation), PhaseState::Done);
        assert_eq!(self.phase_state(Phase::InField), PhaseState::Running);
    }
}

#[test]
fn the_phases_run_in_order_and_the_mission_finishes() {
    let mut d = Drive::new(FLEET);
    // nobody online yet: nothing starts before the fleet or its deadline
    d.tick(100);
    assert!(!d.core.mission.started());
    d.reach_in_field();
    for agent in ["ugv-1", "quad-1"] {
        let route: Vec<TaskId> = d
            .last_route(agent)
            .map(|r| r.route.iter().map(|t| t.id.clone()).collect())
            .unwrap_or_default();
        for t in &route {
            d.work(agent, t);
        }
    }
    d.tick(100);
    assert_eq!(d.phase_state(Phase::InField), PhaseState::Done);
    assert!(d.finished);
    // the mission as published, turn by turn: the allocation is synchronous, it runs and ends
    // within the turn the map arrives, so the mission goes from map build to in-field work
    let order: Vec<Phase> = d.phases.iter().flatten().copied().collect();
    assert_eq!(order, [Phase::Survey, Phase::MapBuild, Phase::InField]);
    assert_eq!(d.phase_state(Phase::Allocation), PhaseState::Done);
    // the survey sent no images: the map build says it sampled the whole parcel, and warns
    let map = &d.core.mission_status().phases[1];
    assert_eq!(
        map.notes["cloud_source"],
        crate::map_phase::WHOLE_PARCEL_NO_SURVEY
    );
    assert!(
        d.core
            .alerts
            .iter()
            .any(|a| a.text.contains("no survey images")),
        "{:?}",
        d.core.alerts
    );
    let passes = d.core.field_tasks.len();
    assert!(passes >= 15, "{passes} passes");
    let c = d.core.ledger.counts();
    assert_eq!(
        c.done as usize,
        passes + 1,
        "every pass and the survey done"
    );
}

#[test]
fn a_lost_vehicles_work_goes_to_the_other_and_its_late_reports_are_refused() {
    let mut d = Drive::new(FLEET);
    d.reach_in_field();
    let ugv: Vec<TaskId> = d
        .last_route("ugv-1")
        .unwrap()
        .route
        .iter()
        .map(|t| t.id.clone())
        .collect();
    assert!(!ugv.is_empty());
    let old_epoch = d.epoch[&id("ugv-1")];
    d.presence("ugv-1", false);
    // every open pass of ugv-1 now on quad-1's route
    let quad = d.last_route("quad-1").unwrap();
    for t in &ugv {
        assert!(quad.route.iter().any(|x| &x.id == t), "{t} not handed on");
        assert_eq!(d.task_state(t).unwrap().1, Some(id("quad-1")));
    }
    // ugv-1 comes back and reports one of them done under its old route: refused
    d.join("ugv-1", VehicleKind::Ugv4ws);
    d.event(
        "ugv-1",
        EventBody::TaskDone {
            task: ugv[0].clone(),
            epoch: old_epoch,
            figures: BTreeMap::new(),
        },
    );
    assert_ne!(d.task_state(&ugv[0]).unwrap().0, TaskState::Done);
    assert_eq!(d.core.faults.reports_refused, 1);
    assert_eq!(d.core.faults.lost.len(), 1);
    assert!(d.core.fault_figures()["faults.tasks_reassigned"] >= ugv.len() as f64);
}

#[test]
fn a_lost_ugv_s_spraying_passes_wait_unassignable_and_never_go_to_the_quadrotor() {
    let fleet = format!("{FLEET}[[work]]\nkind = \"spraying\"\ninter_rows = [0, 1]\n");
    let mut d = Drive::new(&fleet);
    d.reach_in_field();
    let spraying = [
        TaskId::new("pass-00").unwrap(),
        TaskId::new("pass-01").unwrap(),
    ];
    let notes = |d: &Drive| d.core.mission.status().phases[2].notes.clone();
    // the plan: the sprayed inter-rows are UGV-only and the UGV's, the rest either kind's
    let planned = notes(&d);
    for t in &spraying {
        assert_eq!(
            planned[&format!("pass.{t}")],
            "work=spraying requirement=ugv_only vehicle=ugv-1"
        );
        assert_eq!(d.task_state(t).unwrap().1, Some(id("ugv-1")));
    }
    assert!(
        planned
            .iter()
            .filter(|(k, _)| k.starts_with("pass."))
            .all(|(k, v)| spraying.iter().any(|t| k.ends_with(t.as_str()))
                || v.starts_with("work=scouting requirement=either")),
        "{planned:?}"
    );
    assert!(!planned.keys().any(|k| k.starts_with("unassignable.")));
    // ugv-1 lost: its scouting goes to quad-1, its spraying waits and is noted unassignable
    d.presence("ugv-1", false);
    let quad = d.last_route("quad-1").unwrap();
    assert!(
        quad.route.iter().all(|t| !matches!(
            t.kind,
            vigna_domain::TaskKind::Pass {
                work: vigna_domain::task::WorkKind::Spraying,
                ..
            }
        )),
        "{quad:?}"
    );
    let waiting = notes(&d);
    for t in &spraying {
        assert_eq!(waiting[&format!("unassignable.{t}")], "no_capable_vehicle");
        assert_ne!(d.task_state(t).unwrap().1, Some(id("quad-1")));
    }
    assert!(
        d.core
            .alerts
            .iter()
            .any(|a| a.text.contains("unassignable") && a.text.contains("pass-00")),
        "{:?}",
        d.core.alerts
    );
    // the rebalance after a join does not give them to the quadrotor either
    d.tick(super::REBALANCE_AFTER_JOIN_MS + 100);
    for t in &spraying {
        assert_ne!(d.task_state(t).unwrap().1, Some(id("quad-1")));
    }
    // ugv-1 back: it gets them again and they are no longer unassignable
    d.join("ugv-1", VehicleKind::Ugv4ws);
    let back = d.last_route("ugv-1").unwrap();
    for t in &spraying {
        assert!(back.route.iter().any(|x| &x.id == t), "{t} not given back");
    }
    assert!(!notes(&d).keys().any(|k| k.starts_with("unassignable.")));
}

#[test]
fn a_stale_epoch_is_refused_even_from_the_vehicle_that_holds_the_task() {
    let mut d = Drive::new(FLEET);
    d.reach_in_field();
    let task = d.last_route("quad-1").unwrap().route[0].id.clone();
    let epoch = d.epoch[&id("quad-1")];
    // ugv-1 lost: quad-1 gets a new route (a higher epoch) that still holds `task`
    d.presence("ugv-1", false);
    assert!(d.epoch[&id("quad-1")] > epoch);
    d.event(
        "quad-1",
        EventBody::TaskDone {
            task: task.clone(),
            epoch: epoch - 1,
            figures: BTreeMap::new(),
        },
    );
    assert_ne!(d.task_state(&task).unwrap().0, TaskState::Done);
    assert_eq!(d.core.faults.reports_refused, 1);
    // under the route it holds, the same report counts
    d.work("quad-1", &task);
    assert_eq!(d.task_state(&task).unwrap().0, TaskState::Done);
}

#[test]
fn a_restart_on_the_journal_restores_the_same_mission() {
    let mut d = Drive::new(FLEET);
    d.reach_in_field();
    let first = d.last_route("ugv-1").unwrap().route[0].id.clone();
    d.work("ugv-1", &first);
    d.tick(100);
    let before = d.core.fleet_status(d.now);
    let records = std::mem::take(&mut d.journal);
    let scenario = d.fleet.scenario().unwrap();
    let restarted = Coordinator::start(&d.fleet, scenario, None, records, d.now + 5000);
    let after = restarted.fleet_status(d.now + 5000);
    assert_eq!(after.mission.phase, before.mission.phase);
    assert_eq!(after.mission.started_ms, before.mission.started_ms);
    assert_eq!(after.mission.map_version, before.mission.map_version);
    let shape = |s: &vigna_wire::messages::FleetStatus| {
        s.tasks
            .iter()
            .map(|t| (t.task.clone(), t.state, t.agent.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(shape(&after), shape(&before));
    assert_eq!(restarted.faults.coordinator_restarts, 1);
}

#[test]
fn what_waits_for_a_failed_journal_write_goes_out_after_the_next() {
    let mut d = Drive::new(FLEET);
    d.join("uav-1", VehicleKind::FixedWing);
    d.join("ugv-1", VehicleKind::Ugv4ws);
    d.join("quad-1", VehicleKind::Quadrotor);
    d.now += 100;
    let effects = d.core.handle(Input::Tick, d.now);
    let at = effects
        .iter()
        .position(|e| matches!(e, Effect::Journal(_)))
        .expect("the survey's records");
    assert!(
        effects[at..]
            .iter()
            .any(|e| matches!(e, Effect::SendRoute(_))),
        "the survey route follows the journal"
    );
    // the write failed: the records, the mission and the route come back next turn, in order
    let rest: Vec<Effect> = effects.into_iter().skip(at).collect();
    d.core.retry_later(rest);
    d.now += 100;
    let again = d.core.handle(Input::Tick, d.now);
    let j = again
        .iter()
        .position(|e| matches!(e, Effect::Journal(r) if r.iter().any(|r| matches!(r, Record::Survey { .. }))))
        .expect("the survey's records again");
    let r = again
        .iter()
        .position(|e| matches!(e, Effect::SendRoute(a) if a.agent.as_str() == "uav-1"))
        .expect("the survey route again");
    assert!(j < r);
    assert!(again.iter().any(|e| matches!(e, Effect::PublishMission(_))));
}

#[test]
fn garbage_on_the_keys_is_counted_and_changes_nothing() {
    let mut d = Drive::new(FLEET);
    d.join("ugv-1", VehicleKind::Ugv4ws);
    let keys = d.keys();
    let before = d.core.fleet_status(d.now);
    for payload in [vec![], vec![0xde, 0xad], vec![vigna_wire::WIRE_VERSION]] {
        d.run(Input::Status {
            key: keys.agent(&id("ugv-1"), AgentKey::Status),
            payload: payload.clone(),
        });
        d.run(Input::Event {
            key: keys.agent(&id("ugv-1"), AgentKey::Events),
            payload,
        });
    }
    d.run(Input::Status {
        key: "vigna/t/agent/UPPER/status".into(),
        payload: vec![1],
    });
    let after = d.core.fleet_status(d.now);
    assert_eq!(after.dropped.status, 3);
    assert_eq!(after.dropped.events, 3);
    assert_eq!(after.dropped.other, 1);
    assert_eq!(after.tasks, before.tasks);
    assert_eq!(after.mission, before.mission);
}
