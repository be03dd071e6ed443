//! Restore: a coordinator started on a ledger holding an unfinished mission rebuilds it from
//! the journal's records, in order, through the same calls that made them.

use tracing::info;
use vigna_wire::messages::AlertLevel;

use super::{Coordinator, SurveyRun};
use crate::journal::Record;
use crate::ledger::{self, Ledger};
use crate::mission_record::Mission;

impl Coordinator {
    /// Rebuilds the mission from its journal. Events are applied again in their order; a map
    /// build that was under way is run again; agents holding work get their route back when they
    /// reappear, and those that do not within `grace_ms` count as lost.
    pub(super) fn restore(&mut self, records: Vec<Record>, now_ms: u64, grace_ms: u64) {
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
}
