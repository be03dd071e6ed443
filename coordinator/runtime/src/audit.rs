//! The ledger audit: a mission journal replayed through the task ledger, offline, into what an
//! operator (`vigna ledger show`) and the demo's end-of-mission check need: each task's state,
//! who did it, how often it changed hands, and how many completions were credited. Pure: it
//! takes the records, not the file.

use std::collections::BTreeMap;

use serde::Serialize;
use vigna_domain::{AgentId, TaskId};
use vigna_wire::messages::{MissionStatus, TaskState};

use crate::journal::Record;
use crate::ledger::{self, Ledger, LedgerChange};

/// One task as the journal leaves it.
#[derive(Debug, Clone, Serialize)]
pub struct TaskAudit {
    pub task: TaskId,
    pub label: String,
    pub state: TaskState,
    pub agent: Option<AgentId>,
    pub reassignments: u32,
    /// The stretch of the inter-row a handed-on pass was cut to, if it was.
    pub segment: Option<[f64; 2]>,
    pub note: Option<String>,
    /// Completions credited to the task by the ledger.
    pub credited: u32,
}

/// What a journal holds, replayed.
#[derive(Debug, Clone, Serialize)]
pub struct LedgerAudit {
    pub records: usize,
    pub coordinator_restarts: u64,
    pub routes: u64,
    pub events_applied: u64,
    pub reports_refused: u64,
    pub passes_resumed: usize,
    pub finished: bool,
    pub tasks: Vec<TaskAudit>,
}

/// The end-of-mission check: every pass done, each credited exactly once.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExactlyOnce {
    pub passes: usize,
    pub done: usize,
    pub credited_once: usize,
    /// What is wrong, one line each (empty when the check holds).
    pub violations: Vec<String>,
}

impl ExactlyOnce {
    pub fn holds(&self) -> bool {
        self.violations.is_empty()
    }
}

/// Replays `records` (in journal order).
pub fn audit(records: &[Record]) -> LedgerAudit {
    let mut ledger = Ledger::new(1);
    let mut credited: BTreeMap<TaskId, u32> = BTreeMap::new();
    let (mut refused, mut events, mut starts, mut routes) = (0u64, 0u64, 0u64, 0u64);
    let mut mission: Option<&MissionStatus> = None;
    let mut map = None;
    for r in records {
        match r {
            Record::Map(m) => map = Some(&m.map),
            Record::FieldTasks(_) => {
                if let Some(m) = map {
                    ledger.set_pass_lengths(ledger::pass_lengths(m));
                }
            }
            Record::TaskAdded { task, label } => ledger.add(task.clone(), label.clone()),
            Record::Assigned {
                agent,
                epoch,
                tasks,
            } => {
                routes += 1;
                ledger.replay_epoch(*epoch);
                ledger.assign(agent, tasks);
            }
            Record::Event(ev) => {
                events += 1;
                match ledger.apply(&ev.agent, &ev.body) {
                    Some(LedgerChange::Done { task, .. }) => {
                        *credited.entry(task).or_default() += 1
                    }
                    Some(LedgerChange::Stale(_)) => refused += 1,
                    _ => {}
                }
            }
            Record::Started { .. } => starts += 1,
            Record::Reopened { task } => {
                ledger.reopen_failed(task);
            }
            Record::Mission(m) => mission = Some(m),
            Record::Survey { .. } | Record::Lost { .. } => {}
        }
    }
    let tasks = ledger
        .entries()
        .iter()
        .map(|e| TaskAudit {
            task: e.task.clone(),
            label: e.label.clone(),
            state: e.state,
            agent: e.agent.clone(),
            reassignments: e.reassignments,
            segment: ledger.task(&e.task).and_then(|t| match t.kind {
                vigna_domain::TaskKind::Pass { segment, .. } => segment,
                vigna_domain::TaskKind::Survey { .. } => None,
            }),
            note: e.note.clone(),
            credited: credited.get(&e.task).copied().unwrap_or(0),
        })
        .collect();
    LedgerAudit {
        records: records.len(),
        coordinator_restarts: starts.saturating_sub(1),
        routes,
        events_applied: events,
        reports_refused: refused,
        passes_resumed: ledger.resumed().len(),
        finished: mission.is_some_and(|m| m.finished),
        tasks,
    }
}

impl LedgerAudit {
    /// Every inter-row pass done, each credited exactly once, and no task credited twice.
    pub fn exactly_once(&self) -> ExactlyOnce {
        let passes: Vec<&TaskAudit> = self
            .tasks
            .iter()
            .filter(|t| t.label.starts_with("inter-row"))
            .collect();
        let mut violations = Vec::new();
        for t in &passes {
            if t.state != TaskState::Done {
                violations.push(format!(
                    "{} ({}) is {:?}, not done",
                    t.task, t.label, t.state
                ));
            }
        }
        for t in &self.tasks {
            if t.credited > 1 {
                violations.push(format!("{} credited {} times", t.task, t.credited));
            } else if t.state == TaskState::Done && t.credited == 0 {
                violations.push(format!("{} done but never credited", t.task));
            }
        }
        ExactlyOnce {
            passes: passes.len(),
            done: passes.iter().filter(|t| t.state == TaskState::Done).count(),
            credited_once: passes.iter().filter(|t| t.credited == 1).count(),
            violations,
        }
    }
}
