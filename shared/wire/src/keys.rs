//! The one module that builds vigna's zenoh keys. Nobody else formats a key.
//!
//! | key | who | what |
//! | --- | --- | --- |
//! | `vigna/FLEET/mission` | coordinator: queryable, and put on every change | [`MissionStatus`](crate::messages::MissionStatus) |
//! | `vigna/FLEET/status` | coordinator: queryable | [`FleetStatus`](crate::messages::FleetStatus) |
//! | `vigna/FLEET/map/VERSION`, `vigna/FLEET/map/latest` | coordinator: queryable | [`MapResource`](crate::messages::MapResource) |
//! | `vigna/FLEET/agent/ID/status` | agent: put at a fixed rate, and queryable | [`AgentStatus`](crate::messages::AgentStatus) |
//! | `vigna/FLEET/agent/ID/alive` | agent: liveliness token | presence |
//! | `vigna/FLEET/agent/ID/task` | coordinator → agent: put | [`TaskAssignment`](crate::messages::TaskAssignment) |
//! | `vigna/FLEET/agent/ID/events` | agent → coordinator: put | [`AgentEvent`](crate::messages::AgentEvent) |

use vigna_domain::{AgentId, FleetId};

pub const ROOT: &str = "vigna";

/// The keys of one fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetKeys {
    fleet: FleetId,
    prefix: String,
}

/// Which per-agent key a key expression names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentKey {
    Status,
    Alive,
    Task,
    Events,
    /// Coordinator → agent: how far the agent's events are applied and on disk.
    Ack,
}

impl AgentKey {
    fn suffix(self) -> &'static str {
        match self {
            AgentKey::Status => "status",
            AgentKey::Alive => "alive",
            AgentKey::Task => "task",
            AgentKey::Events => "events",
            AgentKey::Ack => "ack",
        }
    }
}

/// Which map a `map/...` key asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapSelector {
    Latest,
    Version(u64),
}

impl FleetKeys {
    pub fn new(fleet: &FleetId) -> Self {
        Self {
            fleet: fleet.clone(),
            prefix: format!("{ROOT}/{fleet}"),
        }
    }

    pub fn fleet(&self) -> &FleetId {
        &self.fleet
    }

    pub fn mission(&self) -> String {
        format!("{}/mission", self.prefix)
    }

    pub fn status(&self) -> String {
        format!("{}/status", self.prefix)
    }

    pub fn map(&self, version: u64) -> String {
        format!("{}/map/{version}", self.prefix)
    }

    pub fn map_latest(&self) -> String {
        format!("{}/map/latest", self.prefix)
    }

    /// The coordinator's liveliness token: agents hold new work while it is gone.
    pub fn coordinator_alive(&self) -> String {
        format!("{}/coordinator/alive", self.prefix)
    }

    /// The key expression the coordinator's map queryable is declared on.
    pub fn map_any(&self) -> String {
        format!("{}/map/*", self.prefix)
    }

    pub fn agent(&self, id: &AgentId, which: AgentKey) -> String {
        format!("{}/agent/{id}/{}", self.prefix, which.suffix())
    }

    /// The key expression matching one per-agent key of every agent.
    pub fn every_agent(&self, which: AgentKey) -> String {
        format!("{}/agent/*/{}", self.prefix, which.suffix())
    }

    /// Splits a concrete per-agent key of this fleet; `None` for anything else, including a key
    /// whose id segment is not a valid agent id.
    pub fn parse_agent_key(&self, key: &str) -> Option<(AgentId, AgentKey)> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix("/agent/")?;
        let (id, suffix) = rest.split_once('/')?;
        let which = [
            AgentKey::Status,
            AgentKey::Alive,
            AgentKey::Task,
            AgentKey::Events,
            AgentKey::Ack,
        ]
        .into_iter()
        .find(|k| k.suffix() == suffix)?;
        Some((AgentId::new(id).ok()?, which))
    }

    /// Splits a concrete `map/...` key of this fleet.
    pub fn parse_map_key(&self, key: &str) -> Option<MapSelector> {
        let last = key.strip_prefix(&self.prefix)?.strip_prefix("/map/")?;
        match last {
            "latest" => Some(MapSelector::Latest),
            v => v.parse().ok().map(MapSelector::Version),
        }
    }
}

/// True when a query's parameters (the part of the selector after `?`) ask for JSON:
/// `format=json`, among other `;`- or `&`-separated parameters.
pub fn wants_json(parameters: &str) -> bool {
    parameters
        .split([';', '&'])
        .any(|p| p.trim() == "format=json")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_and_parses_the_table() {
        let k = FleetKeys::new(&FleetId::new("demo").unwrap());
        let a = AgentId::new("ugv-1").unwrap();
        assert_eq!(k.mission(), "vigna/demo/mission");
        assert_eq!(k.status(), "vigna/demo/status");
        assert_eq!(k.map(3), "vigna/demo/map/3");
        assert_eq!(k.map_latest(), "vigna/demo/map/latest");
        assert_eq!(
            k.agent(&a, AgentKey::Status),
            "vigna/demo/agent/ugv-1/status"
        );
        assert_eq!(k.agent(&a, AgentKey::Alive), "vigna/demo/agent/ugv-1/alive");
        assert_eq!(k.agent(&a, AgentKey::Task), "vigna/demo/agent/ugv-1/task");
        assert_eq!(
            k.agent(&a, AgentKey::Events),
            "vigna/demo/agent/ugv-1/events"
        );
        assert_eq!(k.agent(&a, AgentKey::Ack), "vigna/demo/agent/ugv-1/ack");
        assert_eq!(k.coordinator_alive(), "vigna/demo/coordinator/alive");
        assert_eq!(k.every_agent(AgentKey::Events), "vigna/demo/agent/*/events");
        assert_eq!(
            k.parse_agent_key("vigna/demo/agent/ugv-1/events"),
            Some((a, AgentKey::Events))
        );
        assert_eq!(k.parse_agent_key("vigna/demo/agent/UGV/events"), None);
        assert_eq!(k.parse_agent_key("vigna/other/agent/ugv-1/events"), None);
        assert_eq!(
            k.parse_map_key("vigna/demo/map/latest"),
            Some(MapSelector::Latest)
        );
        assert_eq!(
            k.parse_map_key("vigna/demo/map/12"),
            Some(MapSelector::Version(12))
        );
        assert_eq!(k.parse_map_key("vigna/demo/map/x"), None);
    }

    #[test]
    fn json_parameter() {
        assert!(wants_json("format=json"));
        assert!(wants_json("a=1;format=json"));
        assert!(!wants_json("format=postcard"));
        assert!(!wants_json(""));
    }
}
