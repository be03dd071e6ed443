//! Domain types shared by the coordinator and the agents: validated ids, WGS84 ↔ local ENU,
//! plane polygons, the terrain trait and the synthetic hill, the scenario (boundary, terrain,
//! ground-truth vine rows, TOML format), the map, the tasks and a vehicle's performance envelope;
//! the workspace's one statistics helper ([`stats`]: percentiles, summary) and its plane-geometry
//! vocabulary ([`geometry`]: `Point2`, `dist`; polygons and polylines in [`polygon`]); and the
//! aerial vehicles' one wind model ([`wind`]: mean wind, Dryden turbulence, gusts).
//!
//! No async, no zenoh, no clock: everything here is plain data and pure functions.

pub mod envelope;
pub mod files;
pub mod geodesy;
pub mod geometry;
pub mod ids;
pub mod map;
pub mod polygon;
pub mod scenario;
pub mod stats;
pub mod task;
pub mod terrain;
pub mod wind;

pub use envelope::PerformanceEnvelope;
pub use geodesy::{Enu, GeoPoint, LocalFrame};
pub use ids::{AgentId, FleetId, IdError, TaskId};
pub use map::VineyardMap;
pub use scenario::{Scenario, ScenarioSpec};
pub use task::{Task, TaskKind, VehicleKind};
pub use terrain::Terrain;
