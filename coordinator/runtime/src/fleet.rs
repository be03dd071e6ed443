//! What the coordinator knows of each agent: presence (from liveliness), the last status and
//! when it came, and the payloads it refused. Pure: time comes in as `now_ms`.

use std::collections::BTreeMap;

use vigna_domain::{AgentId, VehicleKind};
use vigna_wire::messages::{AgentEntry, AgentStatus, DropCounters};

#[derive(Debug, Clone)]
struct Agent {
    expected_kind: Option<VehicleKind>,
    online: bool,
    last_status: Option<AgentStatus>,
    last_status_ms: Option<u64>,
    /// When presence last changed.
    since_ms: u64,
}

/// A presence change worth telling the operator about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PresenceChange {
    Joined(AgentId),
    Left(AgentId),
}

/// The fleet as the coordinator sees it.
#[derive(Debug, Clone, Default)]
pub struct FleetBook {
    agents: BTreeMap<AgentId, Agent>,
    pub dropped: DropCounters,
}

impl FleetBook {
    pub fn new(expected: impl IntoIterator<Item = (AgentId, VehicleKind)>) -> Self {
        let agents = expected
            .into_iter()
            .map(|(id, kind)| {
                (
                    id,
                    Agent {
                        expected_kind: Some(kind),
                        online: false,
                        last_status: None,
                        last_status_ms: None,
                        since_ms: 0,
                    },
                )
            })
            .collect();
        Self {
            agents,
            dropped: DropCounters::default(),
        }
    }

    fn entry(&mut self, id: &AgentId) -> &mut Agent {
        self.agents.entry(id.clone()).or_insert(Agent {
            expected_kind: None,
            online: false,
            last_status: None,
            last_status_ms: None,
            since_ms: 0,
        })
    }

    /// The agent's liveliness token appeared (`true`) or went away (`false`).
    pub fn set_presence(
        &mut self,
        id: &AgentId,
        online: bool,
        now_ms: u64,
    ) -> Option<PresenceChange> {
        let a = self.entry(id);
        if a.online == online {
            return None;
        }
        a.online = online;
        a.since_ms = now_ms;
        Some(if online {
            PresenceChange::Joined(id.clone())
        } else {
            PresenceChange::Left(id.clone())
        })
    }

    /// A decoded status from the agent's status key. A status whose agent field disagrees with
    /// the key, or whose kind disagrees with the fleet file, or an older sequence number than
    /// the one held, is refused and counted.
    pub fn record_status(
        &mut self,
        key_agent: &AgentId,
        status: AgentStatus,
        now_ms: u64,
    ) -> Result<(), String> {
        if &status.agent != key_agent {
            self.dropped.status += 1;
            return Err(format!(
                "status for {} published on {key_agent}'s key",
                status.agent
            ));
        }
        let a = self.entry(key_agent);
        if let Some(kind) = a.expected_kind
            && kind != status.kind
        {
            self.dropped.status += 1;
            return Err(format!(
                "{key_agent} reports kind {} but the fleet file says {kind}",
                status.kind
            ));
        }
        if let Some(prev) = &a.last_status {
            // Out of order within one incarnation, or from an older process: keep what we have.
            let older = (status.incarnation, status.seq) <= (prev.incarnation, prev.seq);
            if older {
                return Ok(());
            }
        }
        a.last_status = Some(status);
        a.last_status_ms = Some(now_ms);
        Ok(())
    }

    pub fn is_online(&self, id: &AgentId) -> bool {
        self.agents.get(id).is_some_and(|a| a.online)
    }

    pub fn online_count(&self) -> usize {
        self.agents.values().filter(|a| a.online).count()
    }

    /// Expected agents (from the fleet file) that are online.
    pub fn expected_online(&self) -> (usize, usize) {
        let expected = self.agents.values().filter(|a| a.expected_kind.is_some());
        let (mut on, mut all) = (0, 0);
        for a in expected {
            all += 1;
            on += usize::from(a.online);
        }
        (on, all)
    }

    /// The agents online now, with their kind (from their status, else the fleet file).
    pub fn online_agents(&self) -> Vec<(AgentId, VehicleKind, Option<&AgentStatus>)> {
        self.agents
            .iter()
            .filter(|(_, a)| a.online)
            .filter_map(|(id, a)| {
                let kind = a.last_status.as_ref().map(|s| s.kind).or(a.expected_kind)?;
                Some((id.clone(), kind, a.last_status.as_ref()))
            })
            .collect()
    }

    /// When the last status of `id` arrived.
    pub fn last_status_ms(&self, id: &AgentId) -> Option<u64> {
        self.agents.get(id).and_then(|a| a.last_status_ms)
    }

    pub fn last_status(&self, id: &AgentId) -> Option<&AgentStatus> {
        self.agents.get(id).and_then(|a| a.last_status.as_ref())
    }

    pub fn entries(&self, now_ms: u64) -> Vec<AgentEntry> {
        self.agents
            .iter()
            .map(|(id, a)| AgentEntry {
                agent: id.clone(),
                online: a.online,
                last_status: a.last_status.clone(),
                age_ms: a.last_status_ms.map(|t| now_ms.saturating_sub(t)),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::{Enu, GeoPoint};
    use vigna_wire::messages::{AgentState, Pose};

    fn status(id: &str, seq: u64) -> AgentStatus {
        AgentStatus {
            agent: AgentId::new(id).unwrap(),
            kind: VehicleKind::Ugv4ws,
            incarnation: 1,
            seq,
            sim_time_s: seq as f64,
            state: AgentState::Idle,
            task: None,
            task_epoch: 0,
            progress: 0.0,
            battery: 1.0,
            pose: Pose {
                enu: Enu::default(),
                geo: GeoPoint::new(0.0, 0.0, 0.0),
                yaw_deg: 0.0,
            },
            speed_mps: 0.0,
            map_version: None,
            held_events: 0,
            figures: Default::default(),
            envelope: None,
        }
    }

    #[test]
    fn presence_and_status_ages() {
        let a = AgentId::new("ugv-1").unwrap();
        let mut book = FleetBook::new([(a.clone(), VehicleKind::Ugv4ws)]);
        assert_eq!(book.expected_online(), (0, 1));
        assert_eq!(
            book.set_presence(&a, true, 10),
            Some(PresenceChange::Joined(a.clone()))
        );
        assert_eq!(book.set_presence(&a, true, 11), None);
        book.record_status(&a, status("ugv-1", 1), 100).unwrap();
        let e = book.entries(350);
        assert_eq!(e[0].age_ms, Some(250));
        assert!(e[0].online);
        assert_eq!(
            book.set_presence(&a, false, 400),
            Some(PresenceChange::Left(a.clone()))
        );
        assert!(!book.is_online(&a));
    }

    #[test]
    fn refuses_mismatched_and_stale_status() {
        let a = AgentId::new("ugv-1").unwrap();
        let mut book = FleetBook::new([(a.clone(), VehicleKind::Ugv4ws)]);
        assert!(book.record_status(&a, status("ugv-2", 1), 0).is_err());
        let mut wrong_kind = status("ugv-1", 1);
        wrong_kind.kind = VehicleKind::Quadrotor;
        assert!(book.record_status(&a, wrong_kind, 0).is_err());
        assert_eq!(book.dropped.status, 2);
        book.record_status(&a, status("ugv-1", 5), 0).unwrap();
        book.record_status(&a, status("ugv-1", 4), 1).unwrap();
        assert_eq!(book.last_status(&a).unwrap().seq, 5);
        // A restarted agent (a later incarnation) counts from zero again.
        let mut restarted = status("ugv-1", 0);
        restarted.incarnation = 2;
        book.record_status(&a, restarted, 2).unwrap();
        assert_eq!(book.last_status(&a).unwrap().seq, 0);
    }
}
