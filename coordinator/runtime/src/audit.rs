//! The ledger audit: a mission journal replayed through the task ledger, offline, into what an
//! operator (`vigna ledger show`) and the demo's end-of-mission check need: each task's state,
//! who did it, how often it changed hands, how many completions were credited, and every
//! completion report received (credited or refused, with sender and epoch). Pure: it takes the
//! records, not the file.
//!
//! The exactly-once check counts the work *reported done*, not only what the ledger credited:
//! the ledger credits a task once by construction (it refuses a second completion), so a check
//! on credits alone could never see a pass worked by two vehicles. A pass reported done by two
//! vehicles was worked twice, and the audit says so. When the refused reporter is a vehicle the
//! pass had been taken from (it was lost, frozen or cut off, its work was handed on, and it went
//! on working), the second working is the price of the fault: counted
//! (`worked_again_after_handover`), not a violation. Any other second report (a vehicle that
//! never held the pass, or held it while another did) is a double assignment: a violation.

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
    /// What the task asks of the vehicle that does it (kind and implement).
    #[serde(skip)]
    pub need: Option<crate::handover::TaskNeed>,
    /// Completions credited to the task by the ledger.
    pub credited: u32,
    /// Every completion report of the task, in the order received.
    pub reported_done: Vec<CompletionReport>,
}

/// One completion report of a task, as the journal holds it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CompletionReport {
    pub agent: AgentId,
    pub epoch: u64,
    pub credited: bool,
    /// Refused, from a vehicle the task had been taken from.
    pub after_handover: bool,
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

/// The end-of-mission check: every pass done, each credited exactly once and reported done by
/// exactly one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExactlyOnce {
    pub passes: usize,
    pub done: usize,
    pub credited_once: usize,
    /// Passes reported done by exactly one vehicle.
    pub worked_once: usize,
    /// Passes also reported done by a vehicle they had been taken from (work handed on after a
    /// fault while the earlier holder went on): worked twice, not a violation.
    pub worked_again_after_handover: usize,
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
            need: ledger.task(&e.task).map(crate::handover::TaskNeed::of),
            credited: credited.get(&e.task).copied().unwrap_or(0),
            reported_done: ledger
                .completions(&e.task)
                .iter()
                .map(|c| CompletionReport {
                    agent: c.agent.clone(),
                    epoch: c.epoch,
                    credited: c.credited,
                    after_handover: c.after_handover,
                })
                .collect(),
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
    /// Credited completions by a vehicle that may not do the task ([`crate::handover::may_do`]:
    /// a spraying pass by a vehicle without the sprayer, a UGV-only pass by an aircraft), one
    /// line each. `vehicle` gives an agent's kind and implements (`None`: unknown, a violation
    /// too, since nobody knows it could).
    pub fn credited_to_incapable(
        &self,
        vehicle: impl Fn(
            &AgentId,
        ) -> Option<(
            vigna_domain::VehicleKind,
            std::collections::BTreeSet<vigna_domain::task::WorkKind>,
        )>,
    ) -> Vec<String> {
        let mut out = Vec::new();
        for t in &self.tasks {
            for c in t.reported_done.iter().filter(|c| c.credited) {
                match vehicle(&c.agent) {
                    Some((kind, caps)) if crate::handover::may_do(kind, &caps, t.need) => {}
                    Some((kind, _)) => out.push(format!(
                        "{} credited to {} ({kind}), which may not do it ({:?})",
                        t.task, c.agent, t.need
                    )),
                    None => out.push(format!(
                        "{} credited to {}, a vehicle the fleet does not know",
                        t.task, c.agent
                    )),
                }
            }
        }
        out
    }

    /// Every inter-row pass done, each credited exactly once, no task credited twice, and no
    /// task reported done by more than one vehicle.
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
            if !double_assignment(t).is_empty() {
                violations.push(format!(
                    "{} worked twice: reported done by {}",
                    t.task,
                    workers(t)
                        .iter()
                        .map(|a| a.as_str())
                        .collect::<Vec<_>>()
                        .join(" and ")
                ));
            }
        }
        ExactlyOnce {
            passes: passes.len(),
            done: passes.iter().filter(|t| t.state == TaskState::Done).count(),
            credited_once: passes.iter().filter(|t| t.credited == 1).count(),
            worked_once: passes.iter().filter(|t| workers(t).len() == 1).count(),
            worked_again_after_handover: passes
                .iter()
                .filter(|t| workers(t).len() > 1 && double_assignment(t).is_empty())
                .count(),
            violations,
        }
    }
}

/// The vehicles whose report of `t` done was refused though the pass had not been taken from
/// them, other than a vehicle credited with it: each a second assignment of the same work.
fn double_assignment(t: &TaskAudit) -> Vec<&AgentId> {
    let credited: Vec<&AgentId> = t
        .reported_done
        .iter()
        .filter(|c| c.credited)
        .map(|c| &c.agent)
        .collect();
    let mut by: Vec<&AgentId> = t
        .reported_done
        .iter()
        .filter(|c| !c.credited && !c.after_handover && !credited.contains(&&c.agent))
        .map(|c| &c.agent)
        .collect();
    by.sort();
    by.dedup();
    by
}

/// The vehicles that reported `t` done, each once.
fn workers(t: &TaskAudit) -> Vec<&AgentId> {
    let mut by: Vec<&AgentId> = t.reported_done.iter().map(|c| &c.agent).collect();
    by.sort();
    by.dedup();
    by
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use vigna_domain::task::{Direction, Requirement, WorkKind};
    use vigna_domain::{Task, TaskKind};
    use vigna_wire::messages::{AgentEvent, EventBody};

    use super::*;

    fn id(s: &str) -> AgentId {
        AgentId::new(s).unwrap()
    }

    fn pass(n: u32) -> Task {
        Task {
            id: TaskId::new(format!("pass-{n:02}")).unwrap(),
            kind: TaskKind::Pass {
                inter_row: n,
                direction: Direction::Forward,
                work: WorkKind::Scouting,
                segment: None,
            },
            requirement: Requirement::Either,
        }
    }

    fn done(agent: &str, seq: u64, task: &TaskId, epoch: u64) -> Record {
        Record::Event(AgentEvent {
            agent: id(agent),
            incarnation: 1,
            seq,
            sim_time_s: 0.0,
            body: EventBody::TaskDone {
                task: task.clone(),
                epoch,
                figures: BTreeMap::new(),
            },
        })
    }

    /// What else reports pass-01 done in [`journal`].
    #[derive(Clone, Copy, PartialEq)]
    enum Second {
        Nobody,
        /// ugv-1, under its old route: it went on working after its work was handed on.
        FormerHolder,
        /// ugv-2, which never held pass-01 (the same work given to two vehicles at once).
        NeverHeld,
    }

    /// Two passes: pass-00 done by ugv-1; pass-01 given to ugv-1, handed to quad-1 (ugv-1 was
    /// lost), done by quad-1 — and a second report of pass-01 done, by `second`.
    fn journal(second: Second) -> Vec<Record> {
        let (p0, p1) = (pass(0), pass(1));
        let mut r = vec![
            Record::Started { at_ms: 0 },
            Record::TaskAdded {
                task: p0.clone(),
                label: "inter-row 0 forward (scouting)".into(),
            },
            Record::TaskAdded {
                task: p1.clone(),
                label: "inter-row 1 forward (scouting)".into(),
            },
            Record::Assigned {
                agent: id("ugv-1"),
                epoch: 10,
                tasks: vec![p0.id.clone(), p1.id.clone()],
            },
            done("ugv-1", 1, &p0.id, 10),
            Record::Assigned {
                agent: id("quad-1"),
                epoch: 11,
                tasks: vec![p1.id.clone()],
            },
            done("quad-1", 1, &p1.id, 11),
        ];
        match second {
            Second::Nobody => {}
            Second::FormerHolder => r.push(done("ugv-1", 2, &p1.id, 10)),
            Second::NeverHeld => r.push(done("ugv-2", 1, &p1.id, 10)),
        }
        r
    }

    #[test]
    fn a_pass_worked_by_two_vehicles_fails_the_check_that_credits_alone_would_pass() {
        let clean = audit(&journal(Second::Nobody)).exactly_once();
        assert!(clean.holds(), "{clean:?}");
        assert_eq!((clean.passes, clean.done, clean.worked_once), (2, 2, 2));
        assert_eq!(clean.worked_again_after_handover, 0);

        let a = audit(&journal(Second::NeverHeld));
        // the ledger credits pass-01 once either way: the old check would pass
        assert!(a.tasks.iter().all(|t| t.credited == 1), "{:?}", a.tasks);
        assert_eq!(a.reports_refused, 1);
        let check = a.exactly_once();
        assert!(!check.holds());
        assert_eq!(check.credited_once, 2);
        assert_eq!(check.worked_once, 1);
        assert!(
            check.violations[0].contains("pass-01 worked twice: reported done by quad-1 and ugv-2"),
            "{:?}",
            check.violations
        );
        let p1 = &a.tasks[1];
        assert_eq!(p1.reported_done.len(), 2);
        assert!(p1.reported_done[0].credited && !p1.reported_done[1].credited);
        assert!(!p1.reported_done[1].after_handover);
        assert_eq!(p1.reported_done[1].epoch, 10);
    }

    #[test]
    fn a_pass_its_former_holder_went_on_working_is_counted_not_a_violation() {
        let a = audit(&journal(Second::FormerHolder));
        let check = a.exactly_once();
        assert!(check.holds(), "{check:?}");
        assert_eq!(check.worked_once, 1);
        assert_eq!(check.worked_again_after_handover, 1);
        let p1 = &a.tasks[1];
        assert!(!p1.reported_done[1].credited && p1.reported_done[1].after_handover);
    }

    #[test]
    fn a_spraying_pass_credited_to_a_quadrotor_is_a_violation_the_credit_count_would_miss() {
        let fleet = |a: &AgentId| match a.as_str() {
            "ugv-1" | "ugv-2" => Some((
                vigna_domain::VehicleKind::Ugv4ws,
                [WorkKind::Scouting, WorkKind::Spraying].into(),
            )),
            "quad-1" => Some((
                vigna_domain::VehicleKind::Quadrotor,
                [WorkKind::Scouting].into(),
            )),
            _ => None,
        };
        // scouting: quad-1 may do pass-01
        let scouted = audit(&journal(Second::Nobody));
        assert_eq!(scouted.credited_to_incapable(fleet), Vec::<String>::new());
        // the same journal with pass-01 a spraying pass (UGV-only): credited once, worked
        // once, and still wrong
        let mut records = journal(Second::Nobody);
        for r in &mut records {
            if let Record::TaskAdded { task, .. } = r
                && task.id.as_str() == "pass-01"
            {
                task.requirement = Requirement::UgvOnly;
                if let TaskKind::Pass { work, .. } = &mut task.kind {
                    *work = WorkKind::Spraying;
                }
            }
        }
        let sprayed = audit(&records);
        assert!(sprayed.exactly_once().holds());
        let wrong = sprayed.credited_to_incapable(fleet);
        assert_eq!(wrong.len(), 1, "{wrong:?}");
        assert!(
            wrong[0].starts_with("pass-01 credited to quad-1 (quadrotor)"),
            "{wrong:?}"
        );
        // a vehicle nobody knows is no proof of capability either
        let unknown = scouted.credited_to_incapable(|_| None);
        assert_eq!(unknown.len(), 2, "{unknown:?}");
    }
}
