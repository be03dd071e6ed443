//! Every message vigna puts on the wire, one module per direction.
//!
//! Field order is the wire layout (postcard is positional): append new fields at the end of a
//! struct only together with a `WIRE_VERSION` bump. The golden-bytes tests pin the layout.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use vigna_domain::{
    AgentId, Enu, FleetId, GeoPoint, PerformanceEnvelope, Task, TaskId, VehicleKind, VineyardMap,
};

use crate::codec::WireMessage;

/// Where a vehicle is and which way it points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub enu: Enu,
    pub geo: GeoPoint,
    /// Heading, degrees counter-clockwise from east.
    pub yaw_deg: f64,
}

/// Messages an agent sends.
pub mod agent_to_coordinator {
    use super::*;

    /// What an agent is doing.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum AgentState {
        /// Started, has no map yet.
        Starting,
        /// Ready for a task.
        Idle,
        /// Executing its task.
        Working,
        /// Finished its task without a coordinator to report to: waiting.
        Holding,
        /// Going back to its home position.
        Returning,
        /// Cannot work: see the controller figures and the logs.
        Fault,
    }

    /// Published at a fixed rate on `vigna/FLEET/agent/ID/status`, and answered on `get`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct AgentStatus {
        pub agent: AgentId,
        pub kind: VehicleKind,
        /// When this agent process started (Unix ms): a restarted agent has a new incarnation
        /// and counts `seq` from zero again.
        pub incarnation: u64,
        /// Increases by one with every status the agent publishes.
        pub seq: u64,
        /// The agent's simulated (or vehicle) time, seconds since it started.
        pub sim_time_s: f64,
        pub state: AgentState,
        pub task: Option<TaskId>,
        pub task_epoch: u64,
        /// Progress through the task, 0 to 1.
        pub progress: f32,
        /// Remaining battery, 0 to 1.
        pub battery: f32,
        pub pose: Pose,
        pub speed_mps: f64,
        /// The map version the agent holds, if any.
        pub map_version: Option<u64>,
        /// Events not yet acknowledged by a coordinator.
        pub held_events: u32,
        /// Controller figures (cross-track error, solve time, ...), by name.
        pub figures: BTreeMap<String, f64>,
        /// How the vehicle can fly, for the coordinator's planning (the survey aircraft's turn
        /// radius and climb limit); `None` for the kinds that need none.
        pub envelope: Option<PerformanceEnvelope>,
    }

    /// A survey camera trigger.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct Capture {
        pub index: u32,
        pub time_s: f64,
        pub position: Enu,
        pub roll_deg: f64,
        pub pitch_deg: f64,
        pub yaw_deg: f64,
        /// The image footprint on the ground, ENU metres, four corners.
        pub footprint: [[f64; 2]; 4],
    }

    /// What happened, as reported on `vigna/FLEET/agent/ID/events`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub enum EventBody {
        TaskAccepted {
            task: TaskId,
            epoch: u64,
        },
        TaskProgress {
            task: TaskId,
            epoch: u64,
            progress: f32,
        },
        TaskDone {
            task: TaskId,
            epoch: u64,
            figures: BTreeMap<String, f64>,
        },
        TaskFailed {
            task: TaskId,
            epoch: u64,
            reason: String,
        },
        SurveyCapture(Capture),
        /// A sortie ended (completed, failed, or stopped because the route changed): the
        /// closed-loop figures of everything the vehicle did in it. Sent before the `TaskDone`
        /// of its last task, so that a task's end never arrives before its figures.
        SortieEnded {
            /// The agent's sortie number, from 1.
            sortie: u32,
            /// The sortie's tasks, in order.
            tasks: Vec<TaskId>,
            /// Stopped before its tasks were done (a new route, a failure, a shutdown).
            interrupted: bool,
            figures: BTreeMap<String, f64>,
        },
    }

    /// One event. `seq` is per agent and strictly increasing, so the coordinator applies each
    /// event at most once however often it is delivered.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct AgentEvent {
        pub agent: AgentId,
        /// The sending process's incarnation (see [`AgentStatus::incarnation`]).
        pub incarnation: u64,
        pub seq: u64,
        pub sim_time_s: f64,
        pub body: EventBody,
    }
}

/// Messages the coordinator sends or serves.
pub mod coordinator_to_agent {
    use super::*;

    /// Put on `vigna/FLEET/agent/ID/task`: the agent's whole route, in the order to do it. A
    /// higher epoch replaces the route; an agent ignores an epoch lower than the one it holds.
    /// Tasks the agent already reported done may be left out; an empty route withdraws
    /// everything (the agent stops and holds where it is).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct TaskAssignment {
        pub agent: AgentId,
        pub epoch: u64,
        pub route: Vec<Task>,
    }

    /// Put on `vigna/FLEET/agent/ID/ack` once the coordinator has applied every event of the
    /// agent's `incarnation` up to `seq`, in order, and written it to its ledger on disk. The
    /// agent forgets those events and keeps re-sending the ones after `seq`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct EventAck {
        pub agent: AgentId,
        pub incarnation: u64,
        pub seq: u64,
    }

    /// The mission's phases, in order.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum Phase {
        Survey,
        MapBuild,
        Allocation,
        InField,
    }

    impl Phase {
        pub const ALL: [Phase; 4] = [
            Phase::Survey,
            Phase::MapBuild,
            Phase::Allocation,
            Phase::InField,
        ];

        pub fn as_str(self) -> &'static str {
            match self {
                Phase::Survey => "survey",
                Phase::MapBuild => "map-build",
                Phase::Allocation => "allocation",
                Phase::InField => "in-field",
            }
        }
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum PhaseState {
        Pending,
        Running,
        Done,
        /// The phase was not run, and why (for example: not implemented in this build).
        NotRun(String),
        Failed(String),
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct PhaseReport {
        pub phase: Phase,
        pub state: PhaseState,
        pub progress: f32,
        /// The phase's result figures by name (for the map build: rows found, errors, sizes).
        pub figures: BTreeMap<String, f64>,
        /// What the phase worked from and how, in words, by name (the map build's
        /// `cloud_source`).
        pub notes: BTreeMap<String, String>,
    }

    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct TaskCounts {
        pub total: u32,
        pub pending: u32,
        pub assigned: u32,
        pub done: u32,
        pub failed: u32,
    }

    /// Served on `vigna/FLEET/mission` and put there on every change.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct MissionStatus {
        pub fleet: FleetId,
        pub scenario: String,
        /// The phase running now; `None` before the start and after the end.
        pub phase: Option<Phase>,
        pub phases: Vec<PhaseReport>,
        pub finished: bool,
        pub map_version: Option<u64>,
        /// Hex SHA-256 of the map's content, to check a fetched copy against.
        pub map_hash: Option<String>,
        pub tasks: TaskCounts,
        /// The planned survey grid (ENU metres east, north, up AMSL), empty until planned.
        pub survey_plan: Vec<[f64; 3]>,
        /// Unix milliseconds.
        pub started_ms: Option<u64>,
        pub finished_ms: Option<u64>,
    }

    /// One agent as the coordinator sees it.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct AgentEntry {
        pub agent: AgentId,
        pub online: bool,
        pub last_status: Option<super::agent_to_coordinator::AgentStatus>,
        /// Milliseconds since the last status arrived.
        pub age_ms: Option<u64>,
    }

    /// Payloads the coordinator refused, by key kind.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct DropCounters {
        pub status: u64,
        pub events: u64,
        pub other: u64,
    }

    /// Where a task stands in the coordinator's ledger.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum TaskState {
        /// Not given to any vehicle yet (or taken back from one that was lost).
        Pending,
        /// Sent to a vehicle that has not confirmed it yet.
        Assigned,
        /// The vehicle accepted it and is working on it.
        Running,
        Done,
        Failed,
    }

    /// One task of the mission, as the coordinator's ledger holds it.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct TaskEntry {
        pub task: TaskId,
        /// What it is, for people: `survey grid`, `pass 3 forward (scouting)`.
        pub label: String,
        pub agent: Option<AgentId>,
        pub state: TaskState,
        pub progress: f32,
        /// How many times it was taken from one vehicle and given to another.
        pub reassignments: u32,
        /// Why it failed, or the last thing worth knowing about it.
        pub note: Option<String>,
    }

    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum AlertLevel {
        Info,
        Warning,
    }

    /// Something an operator should see as it happens: a vehicle lost, a task reassigned, a
    /// constraint violated.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct Alert {
        /// Unix milliseconds.
        pub at_ms: u64,
        pub level: AlertLevel,
        pub agent: Option<AgentId>,
        pub text: String,
    }

    /// Served on `vigna/FLEET/status`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct FleetStatus {
        pub mission: MissionStatus,
        pub agents: Vec<AgentEntry>,
        /// The task ledger, in task order.
        pub tasks: Vec<TaskEntry>,
        /// The most recent alerts, oldest first (at most [`FleetStatus::MAX_ALERTS`]).
        pub alerts: Vec<Alert>,
        pub dropped: DropCounters,
        /// Unix milliseconds when the reply was made.
        pub now_ms: u64,
    }

    /// Served on `vigna/FLEET/map/VERSION` and `map/latest`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct MapResource {
        /// Hex SHA-256 of the encoded map (see [`crate::map_hash`]).
        pub hash: String,
        pub map: VineyardMap,
    }
}

pub use agent_to_coordinator::{AgentEvent, AgentState, AgentStatus, Capture, EventBody};
pub use coordinator_to_agent::{
    AgentEntry, Alert, AlertLevel, DropCounters, EventAck, FleetStatus, MapResource, MissionStatus,
    Phase, PhaseReport, PhaseState, TaskAssignment, TaskCounts, TaskEntry, TaskState,
};

impl FleetStatus {
    /// How many alerts the status carries.
    pub const MAX_ALERTS: usize = 50;
}

const KIB: usize = 1024;

impl WireMessage for AgentStatus {
    const NAME: &'static str = "agent status";
    const MAX_BYTES: usize = 16 * KIB;
}
impl WireMessage for AgentEvent {
    const NAME: &'static str = "agent event";
    const MAX_BYTES: usize = 64 * KIB;
}
impl WireMessage for EventAck {
    const NAME: &'static str = "event acknowledgement";
    const MAX_BYTES: usize = KIB;
}
impl WireMessage for TaskAssignment {
    const NAME: &'static str = "task assignment";
    const MAX_BYTES: usize = 1024 * KIB;
}
impl WireMessage for MissionStatus {
    const NAME: &'static str = "mission status";
    const MAX_BYTES: usize = 64 * KIB;
}
impl WireMessage for FleetStatus {
    const NAME: &'static str = "fleet status";
    const MAX_BYTES: usize = 8 * 1024 * KIB;
}
impl WireMessage for MapResource {
    const NAME: &'static str = "map";
    const MAX_BYTES: usize = 256 * 1024 * KIB;
}
