//! MAVLink for the vehicle seam (issue 22), the part built so far: the mission upload protocol
//! (ground side) as a pure state machine ([`upload`]), heartbeat supervision ([`heartbeat`]),
//! vigna's mission items as MISSION_ITEM_INT ([`items`]), and the async link that drives them
//! over a real MAVLink connection ([`link`]), tested against a pymavlink vehicle.
//!
//! Not built yet: the `VehicleSource` that puts a MAVLink vehicle behind an agent, guided-mode
//! setpoint streaming, telemetry into status, `vigna sitl`, and the MAVLink demo.
//!
//! The dialect is ardupilotmega, a superset of common: one message type for ArduPilot and PX4.

pub mod heartbeat;
pub mod items;
pub mod link;
pub mod upload;

pub use mavlink::dialects::ardupilotmega as dialect;
