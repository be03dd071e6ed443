//! One vehicle watched over its link, pure: its telemetry, its heartbeat, and the changes an
//! agent must report as events rather than let pass silently: the vehicle seen or lost, its
//! mode changed, and a return or landing it entered on its own (an autopilot failsafe).

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::heartbeat::{HeartbeatWatch, Presence};
use crate::telemetry::{FlightMode, Telemetry};

/// Something that happened to the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleEvent {
    /// Heartbeats (again).
    Seen,
    /// No heartbeat for longer than the timeout.
    Lost { silent_ms: u64 },
    /// The autopilot changed mode.
    ModeChanged {
        from: Option<FlightMode>,
        to: FlightMode,
    },
    /// A return or landing the agent did not command: the autopilot's failsafe.
    Failsafe { mode: FlightMode },
    /// The vehicle reported a mission item reached (once per item).
    ItemReached { seq: u16 },
}

/// Telemetry and presence of one vehicle.
#[derive(Debug, Clone)]
pub struct VehicleMonitor {
    pub telemetry: Telemetry,
    heartbeat: HeartbeatWatch,
    commanded: Option<FlightMode>,
}

impl VehicleMonitor {
    /// A monitor that declares the vehicle lost after `heartbeat_timeout_ms` of silence.
    pub fn new(heartbeat_timeout_ms: u64) -> Self {
        Self {
            telemetry: Telemetry::default(),
            heartbeat: HeartbeatWatch::new(heartbeat_timeout_ms),
            commanded: None,
        }
    }

    /// The agent asked for `mode` (a return it commands is no failsafe).
    pub fn commanded(&mut self, mode: FlightMode) {
        self.commanded = Some(mode);
    }

    /// Whether heartbeats are coming.
    pub fn is_present(&self) -> bool {
        self.heartbeat.is_present()
    }

    /// A message from the vehicle (the caller filters by sender).
    pub fn on_message(&mut self, msg: &MavMessage, now_ms: u64) -> Vec<VehicleEvent> {
        let mut out = Vec::new();
        let before = self.telemetry.mode.clone();
        let reached = self.telemetry.items_reached.len();
        self.telemetry.update(msg);
        if let Some(&seq) = self.telemetry.items_reached.get(reached) {
            out.push(VehicleEvent::ItemReached { seq });
        }
        if let MavMessage::HEARTBEAT(_) = msg {
            if let Some(Presence::Seen) = self.heartbeat.on_heartbeat(now_ms) {
                out.push(VehicleEvent::Seen);
            }
            if let Some(to) = self.telemetry.mode.clone()
                && before.as_ref() != Some(&to)
            {
                if to.is_return_or_land() && self.commanded.as_ref() != Some(&to) {
                    out.push(VehicleEvent::Failsafe { mode: to.clone() });
                }
                out.push(VehicleEvent::ModeChanged { from: before, to });
            }
        }
        out
    }

    /// Time passes.
    pub fn on_tick(&mut self, now_ms: u64) -> Vec<VehicleEvent> {
        match self.heartbeat.on_tick(now_ms) {
            Some(Presence::Lost { silent_ms }) => vec![VehicleEvent::Lost { silent_ms }],
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType,
    };

    fn hb(custom_mode: u32) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn an_uncommanded_return_is_a_failsafe_and_a_commanded_one_is_not() {
        let mut m = VehicleMonitor::new(3000);
        let first = m.on_message(&hb(3), 0);
        assert_eq!(first[0], VehicleEvent::Seen);
        assert!(matches!(
            &first[1],
            VehicleEvent::ModeChanged {
                from: None,
                to: FlightMode::Mission
            }
        ));
        assert!(m.on_message(&hb(3), 1000).is_empty(), "no change, no event");
        let rtl = m.on_message(&hb(6), 2000);
        assert_eq!(
            rtl[0],
            VehicleEvent::Failsafe {
                mode: FlightMode::ReturnToLaunch
            }
        );
        let mut m = VehicleMonitor::new(3000);
        m.on_message(&hb(3), 0);
        m.commanded(FlightMode::ReturnToLaunch);
        let rtl = m.on_message(&hb(6), 1000);
        assert!(
            matches!(&rtl[..], [VehicleEvent::ModeChanged { .. }]),
            "{rtl:?}"
        );
        assert_eq!(
            m.on_tick(4001),
            vec![VehicleEvent::Lost { silent_ms: 3001 }]
        );
        assert!(!m.is_present());
    }
}
