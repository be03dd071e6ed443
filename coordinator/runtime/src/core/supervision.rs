//! Supervision: agents coming and going (liveliness), a lost vehicle's work handed on, work
//! shared out again after a return, failed passes offered to another vehicle, routes re-sent
//! until they are held, and agents that do not come back after a restart.

use std::collections::BTreeSet;

use tracing::{debug, info, warn};
use vigna_domain::{AgentId, TaskId, VehicleKind};
use vigna_wire::AgentKey;
use vigna_wire::messages::{AlertLevel, Phase, PhaseState};

use super::{Coordinator, REBALANCE_AFTER_JOIN_MS, SURVEY_RETURN_GRACE_MS};
use crate::fleet::PresenceChange;
use crate::handover::{self, Holder, TaskNeed};
use crate::journal::Record;
use crate::passes;

/// Why a lost vehicle's pass waits: no vehicle online has the kind and the implement for it.
const NO_CAPABLE_VEHICLE: &str = "no_capable_vehicle";

impl Coordinator {
    /// After a restart: agents holding unfinished work that did not come back count as lost.
    pub(super) fn recover_missing_agents(&mut self, now_ms: u64) {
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

    /// An agent's liveliness token appeared (`present`) or went.
    pub(super) fn on_presence(&mut self, key: &str, present: bool, now_ms: u64) {
        let Some((agent, AgentKey::Alive)) = self.keys.parse_agent_key(key) else {
            return debug!(key, "liveliness token outside the agent key space ignored");
        };
        match self.book.set_presence(&agent, present, now_ms) {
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
                    // what waited for it (nobody else could take it) is assignable again
                    self.set_unassignable(&open, None);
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
    pub(super) fn pass_holders(&self, except: Option<&AgentId>) -> Vec<Holder> {
        self.book
            .online_agents()
            .into_iter()
            .filter(|(id, kind, _)| {
                Some(id) != except && matches!(kind, VehicleKind::Ugv4ws | VehicleKind::Quadrotor)
            })
            .map(|(id, kind, status)| Holder {
                route: self.ledger.open_tasks_of(&id),
                capabilities: self.capabilities_of(&id, kind),
                agent: id,
                kind,
                endurance_s: match (status, passes::field_speed_endurance(kind)) {
                    (Some(st), Some((_, full))) => f64::from(st.battery).clamp(0.0, 1.0) * full,
                    _ => f64::INFINITY,
                },
            })
            .collect()
    }

    /// The estimated seconds a task takes a vehicle of a kind (a pass of unknown length counts
    /// as a 100 m row).
    pub(super) fn work_s(&self) -> impl Fn(&TaskId, VehicleKind) -> f64 + '_ {
        |t, kind| passes::pass_work_s(self.ledger.pass_length(t).unwrap_or(100.0), kind)
    }

    /// Alerts for tasks given to a vehicle without the endurance for them.
    pub(super) fn alert_beyond_endurance(&mut self, now_ms: u64, given: &[(TaskId, AgentId)]) {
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
    pub(super) fn give_changed_routes(&mut self, holders: &[Holder]) {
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
    pub(super) fn rebalance(&mut self, now_ms: u64) {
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
        let need = |t: &TaskId| self.ledger.task(t).map(TaskNeed::of);
        // work goes back to a vehicle it was taken from only when nobody else can take it
        let fresh = |t: &TaskId, a: &AgentId| !self.ledger.was_taken_from(t, a);
        let shared = handover::hand_out(&mut holders, &waiting, need, fresh, self.work_s());
        let (left, beyond) = (shared.left, shared.beyond_endurance);
        let not_started = |t: &TaskId| {
            self.ledger
                .entry(t)
                .is_some_and(|e| e.state == TaskState::Assigned && e.progress <= 0.0)
        };
        let moved =
            waiting.len() - left.len() + handover::level(&mut holders, need, not_started, fresh);
        let taken: Vec<TaskId> = waiting
            .iter()
            .filter(|t| !left.contains(t))
            .cloned()
            .collect();
        self.set_unassignable(&taken, None);
        self.set_unassignable(&left, Some(NO_CAPABLE_VEHICLE));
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
    pub(super) fn offer_failed_again(&mut self, now_ms: u64) {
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
            let need = |t: &TaskId| self.ledger.task(t).map(TaskNeed::of);
            let fresh = |t: &TaskId, a: &AgentId| !self.ledger.was_taken_from(t, a);
            let shared = handover::hand_out(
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
    pub(super) fn on_agent_lost(&mut self, lost: &AgentId, now_ms: u64) {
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
            self.set_unassignable(&open, Some(NO_CAPABLE_VEHICLE));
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
        let need = |t: &TaskId| self.ledger.task(t).map(TaskNeed::of);
        let shared = handover::hand_out(&mut takers, &open, need, |_, _| true, self.work_s());
        self.alert_beyond_endurance(now_ms, &shared.beyond_endurance);
        let waiting = shared.left;
        if !waiting.is_empty() {
            self.set_unassignable(&waiting, Some(NO_CAPABLE_VEHICLE));
            self.alert(
                now_ms,
                AlertLevel::Warning,
                Some(lost),
                format!(
                    "{} tasks of {lost} wait, unassignable: no capable vehicle online ({})",
                    waiting.len(),
                    waiting
                        .iter()
                        .map(|t| t.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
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
    pub(super) fn resend_unacknowledged(&mut self, now_ms: u64) {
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
}
