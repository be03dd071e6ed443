//! The demo's fault injector: the `--fault` specs of the command line carried out on schedule
//! against the demo's own processes (signals), its link relay (a cut) and the zenoh session it
//! watches with (garbage), and each fault followed in the fleet status until it is detected and
//! recovered from. What it saw goes into `report.json` → `faults.injected`.
//!
//! | fault | detected when | recovered when |
//! | --- | --- | --- |
//! | `kill:ID` | the coordinator lists ID offline | none of the work ID held is still ID's, open |
//! | `stop:ID` | the coordinator lists ID offline | ID is online again after SIGCONT |
//! | `cut-link` | every agent is offline | every agent that was online is back |
//! | `kill:coordinator` | the status query goes unanswered | the restarted coordinator answers with the same mission |
//! | `garbage:ID` | the coordinator's refused-payload counters grew by what was sent | the same moment |

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use nix::sys::signal::Signal;
use serde_json::json;
use vigna_domain::AgentId;
use vigna_wire::messages::{FleetStatus, PhaseState, TaskState};

use crate::link_relay::LinkRelay;

use super::fault_spec::{FaultAction, FaultSpec};
use super::processes::DemoProcesses;

/// How many of an agent's real events the demo keeps to replay in a garbage fault.
const EVENTS_KEPT: usize = 16;

/// Where one fault stands.
#[derive(Debug, Clone)]
pub struct FaultRun {
    pub spec: FaultSpec,
    /// Demo seconds when it was injected.
    pub injected_s: Option<f64>,
    /// When the fault's duration ran out and it was undone (thawed, link restored, coordinator
    /// restarted).
    pub ended_s: Option<f64>,
    pub detected_s: Option<f64>,
    pub recovered_s: Option<f64>,
    /// What happened, for people.
    pub note: String,
    /// Tasks the victim held, open, when it was hit (a killed agent's recovery is their hand-over).
    held: Vec<String>,
    /// Agents online when the link was cut.
    online_at_cut: Vec<AgentId>,
    /// The coordinator's refused payloads before the garbage, and how many were sent.
    dropped_before: u64,
    garbage_sent: u64,
    /// The mission's start, to know the restarted coordinator resumed it.
    mission_started_ms: Option<u64>,
}

impl FaultRun {
    fn new(spec: FaultSpec) -> Self {
        FaultRun {
            spec,
            injected_s: None,
            ended_s: None,
            detected_s: None,
            recovered_s: None,
            note: String::new(),
            held: vec![],
            online_at_cut: vec![],
            dropped_before: 0,
            garbage_sent: 0,
            mission_started_ms: None,
        }
    }

    fn finished(&self) -> bool {
        self.injected_s.is_some()
            && self.recovered_s.is_some()
            && (self.spec.duration_s.is_none() || self.ended_s.is_some())
    }

    /// Its entry in `report.json` → `faults.injected`.
    pub fn report(&self) -> serde_json::Value {
        let since = |t: Option<f64>| match (self.injected_s, t) {
            (Some(a), Some(b)) => Some(((b - a) * 1000.0).round()),
            _ => None,
        };
        json!({
            "fault": self.spec.text,
            "injected_s": self.injected_s,
            "ended_s": self.ended_s,
            "detected_s": self.detected_s,
            "recovered_s": self.recovered_s,
            "detection_ms": since(self.detected_s),
            "recovery_ms": since(self.recovered_s),
            "note": self.note,
        })
    }
}

/// The faults of one demo and what it needs to inject them.
pub struct Injector {
    pub runs: Vec<FaultRun>,
    /// When the demo first saw each phase running (demo seconds).
    phase_seen: BTreeMap<&'static str, f64>,
    /// The agents' real events, newest last, to replay.
    events_seen: BTreeMap<AgentId, VecDeque<Vec<u8>>>,
    /// The coordinator's arguments for a restart on its ledger.
    coordinator_args: Vec<String>,
    /// The relay the agents connect through, when a cut is scheduled.
    pub relay: Option<LinkRelay>,
    fleet: vigna_domain::FleetId,
}

/// A line of the progress output.
pub type Line = String;

impl Injector {
    pub fn new(
        specs: &[FaultSpec],
        coordinator_args: Vec<String>,
        relay: Option<LinkRelay>,
        fleet: vigna_domain::FleetId,
    ) -> Self {
        Injector {
            runs: specs.iter().cloned().map(FaultRun::new).collect(),
            phase_seen: BTreeMap::new(),
            events_seen: BTreeMap::new(),
            coordinator_args,
            relay,
            fleet,
        }
    }

    /// Whether a garbage fault needs the agents' events recorded.
    pub fn wants_events(&self) -> bool {
        self.runs
            .iter()
            .any(|r| matches!(r.spec.action, FaultAction::Garbage(_)))
    }

    /// Records one of an agent's real events (bytes as sent), for a later replay.
    pub fn saw_event(&mut self, agent: AgentId, bytes: Vec<u8>) {
        let q = self.events_seen.entry(agent).or_default();
        q.push_back(bytes);
        while q.len() > EVENTS_KEPT {
            q.pop_front();
        }
    }

    /// Whether the process `name` was killed by a fault (its exit is no surprise).
    pub fn killed(&self, name: &str) -> bool {
        self.runs.iter().any(|r| {
            r.injected_s.is_some()
                && match &r.spec.action {
                    FaultAction::KillAgent(id) => id.as_str() == name,
                    FaultAction::KillCoordinator => name == "coordinator",
                    _ => false,
                }
        })
    }

    /// Whether every fault was injected and is over (detected, recovered, undone).
    pub fn all_over(&self) -> bool {
        self.runs.iter().all(FaultRun::finished)
    }

    /// Faults still waiting for a phase that is over or never ran, for the end of the demo.
    pub fn never_injected(&self) -> Vec<&FaultRun> {
        self.runs
            .iter()
            .filter(|r| r.injected_s.is_none())
            .collect()
    }

    /// Notes the phases running in `status`, for the schedule.
    fn note_phases(&mut self, t: f64, status: &FleetStatus) {
        for r in &status.mission.phases {
            if matches!(
                r.state,
                PhaseState::Running | PhaseState::Done | PhaseState::Failed(_)
            ) && r.state != PhaseState::Pending
            {
                // a phase seen only once done (it ran between two polls) counts from then
                self.phase_seen.entry(r.phase.as_str()).or_insert(t);
            }
        }
    }

    fn due(&self, run: &FaultRun, t: f64) -> bool {
        let start = match run.spec.at.phase {
            None => Some(0.0),
            Some(p) => self.phase_seen.get(p.as_str()).copied(),
        };
        start.is_some_and(|s| t >= s + run.spec.at.offset_s)
    }

    /// One turn of the demo loop: injects what is due, undoes what has lasted its time, and
    /// follows every injected fault in `status` (`None`: the coordinator did not answer).
    /// Returns the progress lines to print.
    pub async fn step(
        &mut self,
        t: f64,
        status: Option<&FleetStatus>,
        procs: &mut DemoProcesses,
        session: &zenoh::Session,
    ) -> Vec<Line> {
        if let Some(s) = status {
            self.note_phases(t, s);
        }
        let mut lines = vec![];
        for i in 0..self.runs.len() {
            if self.runs[i].injected_s.is_none() && self.due(&self.runs[i], t) {
                let line = self.inject(i, t, status, procs, session).await;
                lines.push(line);
            }
            if let Some(line) = self.undo_if_over(i, t, procs) {
                lines.push(line);
            }
            lines.extend(self.follow(i, t, status));
        }
        lines
    }

    async fn inject(
        &mut self,
        i: usize,
        t: f64,
        status: Option<&FleetStatus>,
        procs: &mut DemoProcesses,
        session: &zenoh::Session,
    ) -> Line {
        let spec = self.runs[i].spec.clone();
        let open_of = |id: &AgentId| -> Vec<String> {
            status.map_or(vec![], |s| {
                s.tasks
                    .iter()
                    .filter(|e| e.agent.as_ref() == Some(id) && !finished(e.state))
                    .map(|e| e.task.to_string())
                    .collect()
            })
        };
        let run = &mut self.runs[i];
        run.injected_s = Some(t);
        run.mission_started_ms = status.and_then(|s| s.mission.started_ms);
        let outcome: Result<String, String> = match &spec.action {
            FaultAction::KillAgent(id) => {
                run.held = open_of(id);
                procs.signal(id.as_str(), Signal::SIGKILL).map(|()| {
                    format!(
                        "{id} killed (SIGKILL), holding {} open task(s)",
                        run.held.len()
                    )
                })
            }
            FaultAction::Freeze(id) => {
                run.held = open_of(id);
                procs
                    .signal(id.as_str(), Signal::SIGSTOP)
                    .map(|()| format!("{id} frozen (SIGSTOP)"))
            }
            FaultAction::KillCoordinator => procs
                .signal("coordinator", Signal::SIGKILL)
                .map(|()| "coordinator killed (SIGKILL)".to_string()),
            FaultAction::CutLink => match &self.relay {
                Some(relay) => {
                    run.online_at_cut = status.map_or(vec![], |s| {
                        s.agents
                            .iter()
                            .filter(|a| a.online)
                            .map(|a| a.agent.clone())
                            .collect()
                    });
                    relay.cut();
                    Ok(format!(
                        "link cut ({} agents online)",
                        run.online_at_cut.len()
                    ))
                }
                None => Err("no link relay (internal error)".into()),
            },
            FaultAction::Garbage(id) => {
                run.dropped_before = status.map_or(0, dropped_total);
                let replays: Vec<Vec<u8>> = self
                    .events_seen
                    .get(id)
                    .map(|q| q.iter().rev().cloned().collect())
                    .unwrap_or_default();
                let (sent, line) = put_garbage(session, &self.fleet, id, &replays).await;
                let run = &mut self.runs[i];
                run.garbage_sent = sent;
                line
            }
        };
        let run = &mut self.runs[i];
        match outcome {
            Ok(what) => {
                run.note = what.clone();
                format!("fault {}: {what}", spec.text)
            }
            Err(e) => {
                // counted as over: nothing more will happen
                run.note = format!("not injected: {e}");
                run.detected_s = Some(t);
                run.recovered_s = Some(t);
                run.ended_s = Some(t);
                format!("fault {}: could not be injected: {e}", spec.text)
            }
        }
    }

    /// Ends a fault whose duration is over: thaws, restores the link, restarts the coordinator.
    fn undo_if_over(&mut self, i: usize, t: f64, procs: &mut DemoProcesses) -> Option<Line> {
        let run = &self.runs[i];
        let (Some(at), Some(d), None) = (run.injected_s, run.spec.duration_s, run.ended_s) else {
            return None;
        };
        if t < at + d || run.note.starts_with("not injected") {
            return None;
        }
        let text = run.spec.text.clone();
        let outcome = match &run.spec.action {
            FaultAction::Freeze(id) => procs
                .signal(id.as_str(), Signal::SIGCONT)
                .map(|()| format!("{id} thawed (SIGCONT)")),
            FaultAction::CutLink => {
                if let Some(r) = &self.relay {
                    r.restore();
                }
                Ok("link restored".to_string())
            }
            FaultAction::KillCoordinator => procs
                .respawn("coordinator", self.coordinator_args.clone())
                .map(|()| "coordinator started again on its ledger".to_string()),
            FaultAction::KillAgent(_) | FaultAction::Garbage(_) => return None,
        };
        self.runs[i].ended_s = Some(t);
        Some(match outcome {
            Ok(what) => format!("fault {text}: {what}"),
            Err(e) => format!("fault {text}: could not be undone: {e}"),
        })
    }

    /// Detection and recovery of fault `i`, as the status shows them.
    fn follow(&mut self, i: usize, t: f64, status: Option<&FleetStatus>) -> Vec<Line> {
        let run = &mut self.runs[i];
        let Some(at) = run.injected_s else {
            return vec![];
        };
        if run.recovered_s.is_some() {
            return vec![];
        }
        let online =
            |s: &FleetStatus, id: &AgentId| s.agents.iter().any(|a| &a.agent == id && a.online);
        let mut lines = vec![];
        let mut detect = |run: &mut FaultRun, what: String| {
            if run.detected_s.is_none() {
                run.detected_s = Some(t);
                lines.push(format!(
                    "fault {}: {what} after {:.1} s",
                    run.spec.text,
                    t - at
                ));
            }
        };
        let (detected, recovered) = match (&run.spec.action, status) {
            (FaultAction::KillCoordinator, None) => (true, false),
            (FaultAction::KillCoordinator, Some(s)) => (
                run.detected_s.is_some(),
                run.ended_s.is_some()
                    && run.detected_s.is_some()
                    && s.mission.started_ms == run.mission_started_ms,
            ),
            (_, None) => (false, false),
            (FaultAction::KillAgent(id), Some(s)) => {
                let gone = !online(s, id);
                let handed_on = run.held.iter().all(|task| {
                    s.tasks.iter().any(|e| {
                        e.task.as_str() == task
                            && (e.agent.as_ref() != Some(id) || finished(e.state))
                    })
                });
                (gone, gone && handed_on)
            }
            (FaultAction::Freeze(id), Some(s)) => {
                let gone = !online(s, id);
                (
                    gone || run.detected_s.is_some(),
                    run.detected_s.is_some() && run.ended_s.is_some() && online(s, id),
                )
            }
            (FaultAction::CutLink, Some(s)) => {
                let all_gone = run.online_at_cut.iter().all(|id| !online(s, id));
                (
                    all_gone || run.detected_s.is_some(),
                    run.detected_s.is_some()
                        && run.ended_s.is_some()
                        && run.online_at_cut.iter().all(|id| online(s, id)),
                )
            }
            (FaultAction::Garbage(_), Some(s)) => {
                let seen = dropped_total(s).saturating_sub(run.dropped_before) >= run.garbage_sent;
                (seen, seen)
            }
        };
        if detected {
            let what = match &run.spec.action {
                FaultAction::KillCoordinator => "the coordinator stopped answering".to_string(),
                FaultAction::Garbage(_) => {
                    format!(
                        "the coordinator refused all {} bad payloads",
                        run.garbage_sent
                    )
                }
                FaultAction::CutLink => "every agent seen offline".to_string(),
                FaultAction::KillAgent(id) | FaultAction::Freeze(id) => {
                    format!("{id} seen offline")
                }
            };
            detect(run, what);
        }
        if recovered && run.recovered_s.is_none() {
            run.recovered_s = Some(t);
            let what = match &run.spec.action {
                FaultAction::KillAgent(id) if run.held.is_empty() => {
                    format!("{id} held no open work")
                }
                FaultAction::KillAgent(id) => {
                    format!("the {} open task(s) of {id} handed on", run.held.len())
                }
                FaultAction::Freeze(id) => format!("{id} back online"),
                FaultAction::CutLink => "every agent back online".to_string(),
                FaultAction::KillCoordinator => {
                    "the restarted coordinator resumed the mission".to_string()
                }
                FaultAction::Garbage(_) => "nothing else changed".to_string(),
            };
            lines.push(format!(
                "fault {}: {what} after {:.1} s",
                run.spec.text,
                t - at
            ));
        }
        lines
    }
}

fn finished(state: TaskState) -> bool {
    matches!(state, TaskState::Done | TaskState::Failed)
}

fn dropped_total(s: &FleetStatus) -> u64 {
    s.dropped.status + s.dropped.events + s.dropped.other
}

/// Puts malformed payloads on `id`'s status and events keys, then its real events again newest
/// first (duplicates), then one of them under another agent's name (forged). Returns how many
/// of them the coordinator must refuse outright (the malformed and the forged), and the line.
async fn put_garbage(
    session: &zenoh::Session,
    fleet: &vigna_domain::FleetId,
    id: &AgentId,
    replays: &[Vec<u8>],
) -> (u64, Result<String, String>) {
    use vigna_wire::{AgentKey, FleetKeys};
    let keys = FleetKeys::new(fleet);
    let mut malformed: Vec<(String, Vec<u8>)> = vec![];
    for key in [
        keys.agent(id, AgentKey::Status),
        keys.agent(id, AgentKey::Events),
    ] {
        for bytes in [
            vec![],
            vec![0xde, 0xad],
            vec![vigna_wire::WIRE_VERSION],
            vec![vigna_wire::WIRE_VERSION + 7, 1, 2, 3],
        ] {
            malformed.push((key.clone(), bytes));
        }
    }
    let events_key = keys.agent(id, AgentKey::Events);
    let mut refused = malformed.len() as u64;
    let mut puts = malformed;
    puts.extend(replays.iter().map(|b| (events_key.clone(), b.clone())));
    // one real event under another agent's name, on this agent's key: refused as forged
    if let Some(first) = replays.last()
        && let Ok(mut ev) = vigna_wire::decode::<vigna_wire::messages::AgentEvent>(first)
        && let Ok(other) = AgentId::new(format!("{}-forged", id.as_str()))
    {
        ev.agent = other;
        if let Ok(bytes) = vigna_wire::encode(&ev) {
            puts.push((events_key.clone(), bytes));
            refused += 1;
        }
    }
    let total = puts.len();
    for (key, bytes) in puts {
        if let Err(e) = session
            .put(&key, bytes)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
        {
            return (0, Err(format!("cannot put on {key}: {e}")));
        }
    }
    // give the coordinator a moment before the first look at its counters
    tokio::time::sleep(Duration::from_millis(50)).await;
    (
        refused,
        Ok(format!(
            "{total} payloads put on {id}'s keys ({refused} malformed or forged, {} replayed)",
            replays.len()
        )),
    )
}
