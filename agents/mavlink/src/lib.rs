//! MAVLink for the vehicle seam (issue 22), the part built so far, each protocol a pure state
//! machine (messages and time in, messages out): the mission upload, ground side ([`upload`]);
//! COMMAND_LONG with its ACK ([`command`]); heartbeat supervision ([`heartbeat`]); telemetry and
//! mission progress folded into one state, flight modes decoded per autopilot ([`telemetry`]);
//! a vehicle's presence, mode changes and failsafes as events ([`monitor`]);
//! vigna's mission items as MISSION_ITEM_INT ([`items`]); and the async link that drives them
//! over a real MAVLink connection, with mission mode (upload, arm, start, follow the items
//! reached: [`link::fly_mission`]) ([`link`]), tested against pymavlink vehicles.
//!
//! Not built yet: the `VehicleSource` that puts a MAVLink vehicle behind an agent, guided-mode
//! setpoint streaming, `vigna sitl`, and the MAVLink demo.
//!
//! The dialect is ardupilotmega, a superset of common: one message type for ArduPilot and PX4.

pub mod command;
pub mod heartbeat;
pub mod items;
pub mod link;
pub mod monitor;
pub mod telemetry;
pub mod upload;

pub use mavlink::dialects::ardupilotmega as dialect;
