//! The task ledger: every task of the mission, who has it, and what became of it. Routes go
//! out as [`TaskAssignment`]s with a rising epoch; the agents' task events move the entries on.
//! Pure: the runtime sends what it returns.

use std::collections::BTreeMap;

use vigna_domain::task::{Direction, pass_stretch, remaining_stretch};
use vigna_domain::{AgentId, Task, TaskId, TaskKind, VineyardMap};
use vigna_wire::messages::{EventBody, TaskAssignment, TaskCounts, TaskEntry, TaskState};

/// What an applied event changed, for the log and the alerts.
#[derive(Debug, Clone, PartialEq)]
pub enum LedgerChange {
    Started(TaskId),
    Progress(TaskId),
    Done {
        task: TaskId,
        figures: BTreeMap<String, f64>,
    },
    Failed {
        task: TaskId,
        reason: String,
    },
    /// An event about a task the agent does not hold (any more): ignored.
    Stale(TaskId),
}

#[derive(Debug, Clone)]
pub struct Ledger {
    tasks: BTreeMap<TaskId, Task>,
    entries: Vec<TaskEntry>,
    routes: BTreeMap<AgentId, Vec<TaskId>>,
    /// The epoch of the assignment that gave each task to its current agent: that agent's
    /// events about it must carry this epoch or a later one.
    given_at: BTreeMap<TaskId, u64>,
    /// The vehicles each task was taken from while they held it (lost, or frozen, mid-route).
    taken_from: BTreeMap<TaskId, std::collections::BTreeSet<AgentId>>,
    /// The next epoch to hand out; starts from the coordinator's start time so that a restarted
    /// coordinator's assignments still supersede its predecessor's.
    next_epoch: u64,
    /// The length of each inter-row's forward line (m), for cutting a pass handed on part done.
    pass_lengths: BTreeMap<u32, f64>,
    /// The passes handed on part done, each cut to what was left: task, the stretch left and the
    /// metres not done again.
    resumed: Vec<Resumed>,
    /// The vehicles each task failed on (a failed task is offered to another vehicle).
    failed_on: BTreeMap<TaskId, std::collections::BTreeSet<AgentId>>,
    /// Every completion report received for each task, credited or refused, in order.
    completions: BTreeMap<TaskId, Vec<Completion>>,
}

/// A completion report (`TaskDone`) as the ledger received it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Completion {
    /// Who reported the task done.
    pub agent: AgentId,
    /// The epoch of the assignment the report was made under.
    pub epoch: u64,
    /// Whether the ledger credited it (the first report of the task's holder under its
    /// current assignment); a refused report is work done by a vehicle that did not hold it.
    pub credited: bool,
    /// A refused report from a vehicle the task had been taken from (its work was handed on
    /// while it went on, cut off or frozen): work a fault made redundant, not a double
    /// assignment.
    pub after_handover: bool,
}

/// The length of each inter-row's forward line in `map` (m), by inter-row.
pub fn pass_lengths(map: &VineyardMap) -> BTreeMap<u32, f64> {
    (0..map.inter_row_count())
        .filter_map(|k| {
            let line = map.inter_row_line(k, Direction::Forward).ok()?;
            Some((k, vigna_domain::polygon::polyline_length(&line)))
        })
        .collect()
}

/// A pass handed on part done and cut to the stretch its last holder had not reported worked.
#[derive(Debug, Clone, PartialEq)]
pub struct Resumed {
    pub task: TaskId,
    pub from: AgentId,
    pub to: AgentId,
    /// The stretch left, metres along the inter-row's forward line.
    pub stretch: [f64; 2],
    /// The metres of the pass's previous stretch the new holder does not work again.
    pub skipped_m: f64,
}

impl Ledger {
    pub fn new(first_epoch: u64) -> Self {
        Self {
            tasks: BTreeMap::new(),
            entries: Vec::new(),
            routes: BTreeMap::new(),
            given_at: BTreeMap::new(),
            taken_from: BTreeMap::new(),
            next_epoch: first_epoch.max(1),
            pass_lengths: BTreeMap::new(),
            resumed: Vec::new(),
            failed_on: BTreeMap::new(),
            completions: BTreeMap::new(),
        }
    }

    /// Every completion report received for `id`, credited or refused, in order.
    pub fn completions(&self, id: &TaskId) -> &[Completion] {
        self.completions.get(id).map_or(&[], Vec::as_slice)
    }

    /// The tasks that failed and have not been offered again, with the vehicles they failed on
    /// (the last one included).
    pub fn failed_tasks(&self) -> Vec<(TaskId, Vec<AgentId>)> {
        self.entries
            .iter()
            .filter(|e| e.state == TaskState::Failed)
            .map(|e| {
                let mut on: Vec<AgentId> = self
                    .failed_on
                    .get(&e.task)
                    .map(|s| s.iter().cloned().collect())
                    .unwrap_or_default();
                if let Some(a) = &e.agent
                    && !on.contains(a)
                {
                    on.push(a.clone());
                }
                (e.task.clone(), on)
            })
            .collect()
    }

    /// Reopens failed task `id` to be offered to another vehicle: it stays with the vehicle it
    /// failed on until the next assignment takes it away (which cuts it to what that vehicle's
    /// reports left, as for a lost vehicle's pass). Returns whether it was failed.
    pub fn reopen_failed(&mut self, id: &TaskId) -> bool {
        let Some(e) = self.entries.iter_mut().find(|e| &e.task == id) else {
            return false;
        };
        if e.state != TaskState::Failed {
            return false;
        }
        if let Some(a) = &e.agent {
            self.failed_on
                .entry(id.clone())
                .or_default()
                .insert(a.clone());
        }
        e.state = TaskState::Running;
        e.note = Some(format!(
            "failed on {}, offered again: {}",
            e.agent.as_ref().map_or("?", |a| a.as_str()),
            e.note.as_deref().unwrap_or("no reason given")
        ));
        true
    }

    /// Whether `task` failed on `agent` once.
    pub fn failed_on(&self, task: &TaskId, agent: &AgentId) -> bool {
        self.failed_on.get(task).is_some_and(|s| s.contains(agent))
    }

    /// Learns the inter-rows' lengths (see [`pass_lengths`]) of the map the passes were made
    /// from: a pass handed on part done is then cut to what is left of it. Without them a pass
    /// is handed on whole.
    pub fn set_pass_lengths(&mut self, lengths: BTreeMap<u32, f64>) {
        self.pass_lengths = lengths;
    }

    /// The length of the inter-row of pass `id` (m), when it is a pass and the length is known.
    pub fn pass_length(&self, id: &TaskId) -> Option<f64> {
        match self.tasks.get(id)?.kind {
            TaskKind::Pass { inter_row, .. } => self.pass_lengths.get(&inter_row).copied(),
            TaskKind::Survey { .. } => None,
        }
    }

    /// The passes handed on part done, in the order it happened.
    pub fn resumed(&self) -> &[Resumed] {
        &self.resumed
    }

    /// Cuts pass `id` to what is left after `progress` of it, when its inter-row's length is
    /// known and the progress leaves something behind.
    fn cut_to_remainder(&mut self, id: &TaskId, progress: f32, from: &AgentId, to: &AgentId) {
        let Some(task) = self.tasks.get_mut(id) else {
            return;
        };
        let TaskKind::Pass {
            inter_row,
            direction,
            segment,
            ..
        } = &mut task.kind
        else {
            return;
        };
        let Some(&length) = self.pass_lengths.get(inter_row) else {
            return;
        };
        let before = pass_stretch(*segment, length);
        let left = remaining_stretch(*direction, *segment, length, f64::from(progress));
        let skipped_m = (before[1] - before[0]) - (left[1] - left[0]);
        if skipped_m <= 0.0 {
            return;
        }
        *segment = Some(left);
        if let Some(e) = self.entries.iter_mut().find(|e| &e.task == id) {
            e.note = Some(format!(
                "handed on at {:.0} %: {:.0} to {:.0} m of {:.0} m left",
                progress * 100.0,
                left[0],
                left[1],
                length
            ));
        }
        self.resumed.push(Resumed {
            task: id.clone(),
            from: from.clone(),
            to: to.clone(),
            stretch: left,
            skipped_m,
        });
    }

    /// Adds a task, pending. A task id already in the ledger is left as it is.
    pub fn add(&mut self, task: Task, label: String) {
        if self.tasks.contains_key(&task.id) {
            return;
        }
        self.entries.push(TaskEntry {
            task: task.id.clone(),
            label,
            agent: None,
            state: TaskState::Pending,
            progress: 0.0,
            reassignments: 0,
            note: None,
        });
        self.tasks.insert(task.id.clone(), task);
    }

    pub fn entries(&self) -> &[TaskEntry] {
        &self.entries
    }

    pub fn entry(&self, id: &TaskId) -> Option<&TaskEntry> {
        self.entries.iter().find(|e| &e.task == id)
    }

    fn entry_mut(&mut self, id: &TaskId) -> Option<&mut TaskEntry> {
        self.entries.iter_mut().find(|e| &e.task == id)
    }

    pub fn task(&self, id: &TaskId) -> Option<&Task> {
        self.tasks.get(id)
    }

    pub fn is_finished(&self, id: &TaskId) -> bool {
        self.entry(id)
            .is_some_and(|e| matches!(e.state, TaskState::Done | TaskState::Failed))
    }

    /// Gives `agent` the route `ids` (in order; unknown ids are skipped), replacing its previous
    /// one. Tasks taken from another agent count a reassignment. Returns the assignment to put.
    pub fn assign(&mut self, agent: &AgentId, ids: &[TaskId]) -> TaskAssignment {
        let epoch = self.next_epoch;
        self.next_epoch += 1;
        let mut route = Vec::new();
        let mut kept = Vec::new();
        for id in ids {
            if !self.tasks.contains_key(id) {
                continue;
            }
            let mut handed_on = None;
            if let Some(e) = self.entries.iter_mut().find(|e| &e.task == id) {
                if matches!(e.state, TaskState::Done | TaskState::Failed) {
                    continue;
                }
                if let Some(from) = e.agent.as_ref().filter(|a| *a != agent) {
                    self.taken_from
                        .entry(id.clone())
                        .or_default()
                        .insert(from.clone());
                    handed_on = Some((from.clone(), e.progress));
                    e.reassignments += 1;
                    e.progress = 0.0;
                    e.state = TaskState::Pending;
                }
                if e.agent.as_ref() != Some(agent) {
                    e.agent = Some(agent.clone());
                    e.state = TaskState::Assigned;
                    self.given_at.insert(id.clone(), epoch);
                }
            }
            // a pass handed on part done: the new holder works what its last report left
            if let Some((from, progress)) = handed_on
                && progress > 0.0
            {
                self.cut_to_remainder(id, progress, &from, agent);
            }
            kept.push(id.clone());
            if let Some(task) = self.tasks.get(id) {
                route.push(task.clone());
            }
        }
        // tasks this agent had and no longer has go back to pending
        let before = self
            .routes
            .insert(agent.clone(), kept.clone())
            .unwrap_or_default();
        for id in before.iter().filter(|id| !kept.contains(id)) {
            if let Some(e) = self.entry_mut(id)
                && e.agent.as_ref() == Some(agent)
                && !matches!(e.state, TaskState::Done | TaskState::Failed)
            {
                e.agent = None;
                e.state = TaskState::Pending;
                e.progress = 0.0;
            }
        }
        TaskAssignment {
            agent: agent.clone(),
            epoch,
            route,
        }
    }

    /// Whether `agent` was ever given a route.
    pub fn has_route(&self, agent: &AgentId) -> bool {
        self.routes.contains_key(agent)
    }

    /// The epoch the next assignment gets.
    pub fn next_epoch(&self) -> u64 {
        self.next_epoch
    }

    /// Makes the next assignment get exactly `epoch`: replaying a journal gives each route the
    /// epoch it had.
    pub fn replay_epoch(&mut self, epoch: u64) {
        self.next_epoch = epoch;
    }

    /// Makes the next assignment get `epoch` or later, never going back.
    pub fn resume_epochs_at(&mut self, epoch: u64) {
        self.next_epoch = self.next_epoch.max(epoch);
    }

    /// Whether `task` was once taken from `agent` while it held it.
    pub fn was_taken_from(&self, task: &TaskId, agent: &AgentId) -> bool {
        self.taken_from.get(task).is_some_and(|s| s.contains(agent))
    }

    /// The tasks `agent` holds that are not finished, in route order.
    pub fn open_tasks_of(&self, agent: &AgentId) -> Vec<TaskId> {
        self.routes
            .get(agent)
            .map(|r| {
                r.iter()
                    .filter(|id| {
                        !self.is_finished(id)
                            && self
                                .entry(id)
                                .is_some_and(|e| e.agent.as_ref() == Some(agent))
                    })
                    .cloned()
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Applies one of `agent`'s events.
    pub fn apply(&mut self, agent: &AgentId, body: &EventBody) -> Option<LedgerChange> {
        let (id, epoch, change) = match body {
            EventBody::TaskAccepted { task, epoch } => {
                (task, *epoch, LedgerChange::Started(task.clone()))
            }
            EventBody::TaskProgress { task, epoch, .. } => {
                (task, *epoch, LedgerChange::Progress(task.clone()))
            }
            EventBody::TaskDone {
                task,
                epoch,
                figures,
            } => (
                task,
                *epoch,
                LedgerChange::Done {
                    task: task.clone(),
                    figures: figures.clone(),
                },
            ),
            EventBody::TaskFailed {
                task,
                epoch,
                reason,
            } => (
                task,
                *epoch,
                LedgerChange::Failed {
                    task: task.clone(),
                    reason: reason.clone(),
                },
            ),
            EventBody::SurveyCapture(_) | EventBody::SortieEnded { .. } => return None,
        };
        // from an agent that held the task before it was taken away and given back, about
        // work under the old assignment: refused
        let stale_epoch = self.given_at.get(id).is_some_and(|&given| epoch < given);
        let refused = match self.entry_mut(id) {
            None => true,
            Some(e) => {
                stale_epoch
                    || e.agent.as_ref() != Some(agent)
                    || matches!(e.state, TaskState::Done | TaskState::Failed)
            }
        };
        if matches!(body, EventBody::TaskDone { .. }) {
            let after_handover = refused && self.was_taken_from(id, agent);
            self.completions
                .entry(id.clone())
                .or_default()
                .push(Completion {
                    agent: agent.clone(),
                    epoch,
                    credited: !refused,
                    after_handover,
                });
        }
        if refused {
            return Some(LedgerChange::Stale(id.clone()));
        }
        let Some(e) = self.entry_mut(id) else {
            return Some(LedgerChange::Stale(id.clone()));
        };
        match body {
            EventBody::TaskAccepted { .. } => e.state = TaskState::Running,
            EventBody::TaskProgress { progress, .. } => {
                e.state = TaskState::Running;
                e.progress = progress.clamp(0.0, 1.0);
            }
            EventBody::TaskDone { .. } => {
                e.state = TaskState::Done;
                e.progress = 1.0;
            }
            EventBody::TaskFailed { reason, .. } => {
                e.state = TaskState::Failed;
                e.note = Some(reason.clone());
            }
            EventBody::SurveyCapture(_) | EventBody::SortieEnded { .. } => {}
        }
        Some(change)
    }

    /// Counts over the tasks whose ids `filter` accepts.
    pub fn counts(&self) -> TaskCounts {
        let mut c = TaskCounts::default();
        for e in &self.entries {
            c.total += 1;
            match e.state {
                TaskState::Pending => c.pending += 1,
                TaskState::Assigned | TaskState::Running => c.assigned += 1,
                TaskState::Done => c.done += 1,
                TaskState::Failed => c.failed += 1,
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::task::{Requirement, WorkKind};

    fn pass(i: u32) -> Task {
        Task {
            id: TaskId::new(format!("pass-{i}")).unwrap(),
            kind: TaskKind::Pass {
                inter_row: i,
                direction: Direction::Forward,
                work: WorkKind::Scouting,
                segment: None,
            },
            requirement: Requirement::Either,
        }
    }

    fn id(s: &str) -> AgentId {
        AgentId::new(s).unwrap()
    }

    #[test]
    fn routes_events_and_reassignment() {
        let mut l = Ledger::new(100);
        for i in 0..3 {
            l.add(pass(i), format!("pass {i}"));
        }
        let ids: Vec<TaskId> = (0..3).map(|i| pass(i).id).collect();
        let a = l.assign(&id("ugv-1"), &ids);
        assert_eq!((a.epoch, a.route.len()), (100, 3));
        assert_eq!(l.counts().assigned, 3);
        let done = EventBody::TaskDone {
            task: ids[0].clone(),
            epoch: 100,
            figures: BTreeMap::new(),
        };
        assert!(matches!(
            l.apply(&id("ugv-1"), &done),
            Some(LedgerChange::Done { .. })
        ));
        // a duplicate or another agent's claim changes nothing
        assert!(matches!(
            l.apply(&id("ugv-1"), &done),
            Some(LedgerChange::Stale(_))
        ));
        assert!(matches!(
            l.apply(&id("quad-1"), &done),
            Some(LedgerChange::Stale(_))
        ));
        assert_eq!(l.open_tasks_of(&id("ugv-1")), ids[1..].to_vec());
        // ugv-1 is lost: its open tasks go to quad-1, with a higher epoch
        let open = l.open_tasks_of(&id("ugv-1"));
        let b = l.assign(&id("quad-1"), &open);
        assert_eq!((b.epoch, b.route.len()), (101, 2));
        assert_eq!(l.entry(&ids[1]).unwrap().reassignments, 1);
        assert!(l.open_tasks_of(&id("ugv-1")).is_empty());
        assert!(l.was_taken_from(&ids[1], &id("ugv-1")));
        assert!(
            !l.was_taken_from(&ids[1], &id("quad-1")) && !l.was_taken_from(&ids[0], &id("ugv-1"))
        );
        let late = EventBody::TaskProgress {
            task: ids[1].clone(),
            epoch: 100,
            progress: 0.5,
        };
        assert!(matches!(
            l.apply(&id("ugv-1"), &late),
            Some(LedgerChange::Stale(_))
        ));
        let c = l.counts();
        assert_eq!((c.total, c.done, c.assigned, c.pending), (3, 1, 2, 0));
        // a route without a task hands it back to pending
        l.assign(&id("quad-1"), &ids[2..]);
        assert_eq!(l.entry(&ids[1]).unwrap().state, TaskState::Pending);
        // given back to ugv-1 at epoch 103: its report under the old epoch 100 is refused,
        // one under the new epoch (or a later re-send of the route) is taken
        let c = l.assign(&id("ugv-1"), &ids[1..2]);
        assert_eq!(c.epoch, 103);
        let old = EventBody::TaskDone {
            task: ids[1].clone(),
            epoch: 100,
            figures: BTreeMap::new(),
        };
        assert!(matches!(
            l.apply(&id("ugv-1"), &old),
            Some(LedgerChange::Stale(_))
        ));
        let resent = l.assign(&id("ugv-1"), &ids[1..2]);
        let new = EventBody::TaskDone {
            task: ids[1].clone(),
            epoch: resent.epoch,
            figures: BTreeMap::new(),
        };
        assert!(matches!(
            l.apply(&id("ugv-1"), &new),
            Some(LedgerChange::Done { .. })
        ));
    }

    #[test]
    fn a_pass_handed_on_part_done_is_cut_to_what_its_last_report_left() {
        let mut l = Ledger::new(1);
        l.set_pass_lengths([(0, 100.0), (1, 80.0)].into_iter().collect());
        let mut reverse = pass(1);
        if let TaskKind::Pass { direction, .. } = &mut reverse.kind {
            *direction = Direction::Reverse;
        }
        l.add(pass(0), "pass 0".into());
        l.add(reverse, "pass 1".into());
        l.add(pass(2), "pass 2 (no length known)".into());
        let ids: Vec<TaskId> = (0..3).map(|i| pass(i).id).collect();
        let a = l.assign(&id("ugv-1"), &ids);
        for (k, p) in [(0, 0.4), (1, 0.25), (2, 0.5)] {
            l.apply(
                &id("ugv-1"),
                &EventBody::TaskProgress {
                    task: ids[k].clone(),
                    epoch: a.epoch,
                    progress: p,
                },
            );
        }
        let b = l.assign(&id("ugv-2"), &ids);
        let segment = |t: &Task| match t.kind {
            TaskKind::Pass { segment, .. } => segment,
            TaskKind::Survey { .. } => None,
        };
        // progress comes as f32 on the wire
        let near = |got: Option<[f64; 2]>, want: [f64; 2]| {
            got.is_some_and(|g| (g[0] - want[0]).abs() < 1e-4 && (g[1] - want[1]).abs() < 1e-4)
        };
        let cut: Vec<Option<[f64; 2]>> = b.route.iter().map(segment).collect();
        assert!(near(cut[0], [40.0, 100.0]), "{cut:?}");
        assert!(near(cut[1], [0.0, 60.0]), "{cut:?}");
        assert_eq!(cut[2], None, "a pass of unknown length goes whole");
        assert_eq!(l.resumed().len(), 2);
        assert!((l.resumed()[0].skipped_m - 40.0).abs() < 1e-4);
        assert!(
            l.entry(&ids[0])
                .unwrap()
                .note
                .as_deref()
                .unwrap()
                .contains("40 %")
        );
        // handed on again, from the new holder's progress on what it was given
        l.apply(
            &id("ugv-2"),
            &EventBody::TaskProgress {
                task: ids[0].clone(),
                epoch: b.epoch,
                progress: 0.5,
            },
        );
        let c = l.assign(&id("quad-1"), &ids[..1]);
        assert!(near(segment(&c.route[0]), [70.0, 100.0]));
        // a task given back without progress stays as it is
        let d = l.assign(&id("ugv-1"), &ids[..1]);
        assert!(near(segment(&d.route[0]), [70.0, 100.0]));
        assert_eq!(l.resumed().len(), 3);
    }

    #[test]
    fn a_failed_pass_is_reopened_for_another_vehicle_from_where_it_failed() {
        let mut l = Ledger::new(1);
        l.set_pass_lengths([(0, 100.0)].into_iter().collect());
        l.add(pass(0), "pass 0".into());
        let t = pass(0).id;
        let a = l.assign(&id("ugv-1"), std::slice::from_ref(&t));
        for body in [
            EventBody::TaskProgress {
                task: t.clone(),
                epoch: a.epoch,
                progress: 0.3,
            },
            EventBody::TaskFailed {
                task: t.clone(),
                epoch: a.epoch,
                reason: "implement failed".into(),
            },
        ] {
            l.apply(&id("ugv-1"), &body);
        }
        assert_eq!(l.failed_tasks(), vec![(t.clone(), vec![id("ugv-1")])]);
        // nothing to reopen but a failed task
        assert!(!l.reopen_failed(&pass(7).id));
        assert!(l.reopen_failed(&t));
        assert!(!l.reopen_failed(&t), "reopened once");
        assert!(l.failed_tasks().is_empty() && l.failed_on(&t, &id("ugv-1")));
        assert!(
            l.entry(&t)
                .unwrap()
                .note
                .as_deref()
                .unwrap()
                .contains("implement failed")
        );
        let b = l.assign(&id("ugv-2"), std::slice::from_ref(&t));
        match b.route[0].kind {
            TaskKind::Pass { segment, .. } => {
                let [s0, s1] = segment.unwrap();
                assert!((s0 - 30.0).abs() < 1e-4 && s1 == 100.0);
            }
            TaskKind::Survey { .. } => unreachable!(),
        }
        assert!(l.was_taken_from(&t, &id("ugv-1")));
        // a late report of ugv-1's is refused; ugv-2's completion is taken
        let late = EventBody::TaskDone {
            task: t.clone(),
            epoch: a.epoch,
            figures: BTreeMap::new(),
        };
        assert!(matches!(
            l.apply(&id("ugv-1"), &late),
            Some(LedgerChange::Stale(_))
        ));
        let done = EventBody::TaskDone {
            task: t.clone(),
            epoch: b.epoch,
            figures: BTreeMap::new(),
        };
        assert!(matches!(
            l.apply(&id("ugv-2"), &done),
            Some(LedgerChange::Done { .. })
        ));
        assert_eq!(l.counts().done, 1);
    }
}
