//! Intake: the agents' status and events, checked against their keys and the fleet, events
//! admitted exactly once and in order (`crate::inbox`) and applied to the task ledger.

use tracing::{debug, info, warn};
use vigna_wire::messages::{AgentEvent, AgentStatus, AlertLevel, EventBody, Phase, PhaseState};
use vigna_wire::{AgentKey, decode};

use super::{Coordinator, log_drop};
use crate::inbox::Admission;
use crate::journal::Record;
use crate::ledger::LedgerChange;

impl Coordinator {
    pub(super) fn on_status(&mut self, key: &str, payload: &[u8], now_ms: u64) {
        let Some((agent, AgentKey::Status)) = self.keys.parse_agent_key(key) else {
            self.book.dropped.other += 1;
            return log_drop(
                self.book.dropped.other,
                "sample",
                key,
                "not an agent status key",
            );
        };
        match decode::<AgentStatus>(payload) {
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

    pub(super) fn on_event(&mut self, key: &str, payload: &[u8], now_ms: u64) {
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
        let event = match decode::<AgentEvent>(payload) {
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
    pub(super) fn apply_event(&mut self, event: AgentEvent, now_ms: u64) {
        let agent = event.agent.clone();
        self.journal.push(Record::Event(event.clone()));
        match &event.body {
            EventBody::SurveyCapture(c) => {
                if self.survey.as_ref().is_some_and(|s| s.agent == agent) {
                    self.captures.push(c.clone());
                }
                return;
            }
            // what the vehicle did, whatever became of its tasks: a sortie whose reports were
            // refused still counts its collisions
            EventBody::SortieEnded {
                sortie,
                interrupted,
                figures,
                ..
            } => {
                debug!(%agent, sortie, interrupted, "sortie figures");
                let all = self.sortie_figures.entry(agent.clone()).or_default();
                all.push(figures.clone());
                let merged = crate::sortie_figures::merge_sorties(all);
                self.vehicle_figures.insert(agent.clone(), merged);
                if self.mission.phase_state(Phase::InField) == &PhaseState::Running {
                    let figures = self.in_field_figures();
                    self.mission.set_figures(Phase::InField, figures);
                }
                return;
            }
            _ => {}
        }
        match self.ledger.apply(&agent, &event.body) {
            Some(LedgerChange::Done { task, .. }) => {
                info!(%agent, %task, "task done");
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
}
