//! A vehicle's telemetry as the agent's status needs it, folded from MAVLink messages (pure):
//! HEARTBEAT (mode, armed, system status), GLOBAL_POSITION_INT, ATTITUDE, SYS_STATUS and
//! BATTERY_STATUS, GPS_RAW_INT, and the mission's progress (MISSION_CURRENT,
//! MISSION_ITEM_REACHED). MAVLink's "unknown" sentinels (-1 battery, `u16::MAX` heading, voltage
//! or accuracy) become `None`, never a number.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavModeFlag, MavState, MavType};

/// The flight mode, decoded from HEARTBEAT's `custom_mode` per autopilot and vehicle type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FlightMode {
    /// Flying the uploaded mission (ArduPilot AUTO, PX4 AUTO.MISSION).
    Mission,
    /// Following setpoints (ArduPilot GUIDED, PX4 OFFBOARD).
    Guided,
    /// Returning home (RTL, SMART_RTL, QRTL; PX4 AUTO.RTL).
    ReturnToLaunch,
    /// Landing (LAND, QLAND; PX4 AUTO.LAND and PRECLAND).
    Land,
    /// Anything else, by its name when known (`custom_mode` otherwise).
    Other(String),
}

impl FlightMode {
    /// A mode an autopilot enters on its own in a failsafe (and an agent must report).
    pub fn is_return_or_land(&self) -> bool {
        matches!(self, Self::ReturnToLaunch | Self::Land)
    }
}

/// `custom_mode` of a HEARTBEAT from `autopilot` on a vehicle of `mavtype`.
pub fn flight_mode(autopilot: MavAutopilot, mavtype: MavType, custom_mode: u32) -> FlightMode {
    use FlightMode::*;
    if autopilot == MavAutopilot::MAV_AUTOPILOT_PX4 {
        let main = (custom_mode >> 16) & 0xff;
        let sub = (custom_mode >> 24) & 0xff;
        return match (main, sub) {
            (4, 4) => Mission,
            (4, 5) => ReturnToLaunch,
            (4, 6) | (4, 9) => Land,
            (6, _) => Guided,
            _ => Other(format!("PX4 {main}.{sub}")),
        };
    }
    let name = |n: &str| Other(n.to_string());
    match mavtype {
        MavType::MAV_TYPE_FIXED_WING => match custom_mode {
            10 => Mission,
            11 | 21 => ReturnToLaunch,
            15 => Guided,
            20 => Land,
            0 => name("MANUAL"),
            5 => name("FBWA"),
            12 => name("LOITER"),
            m => Other(format!("plane {m}")),
        },
        MavType::MAV_TYPE_GROUND_ROVER | MavType::MAV_TYPE_SURFACE_BOAT => match custom_mode {
            10 => Mission,
            11 | 12 => ReturnToLaunch,
            15 => Guided,
            0 => name("MANUAL"),
            4 => name("HOLD"),
            m => Other(format!("rover {m}")),
        },
        _ => match custom_mode {
            3 => Mission,
            4 => Guided,
            6 | 21 => ReturnToLaunch,
            9 => Land,
            0 => name("STABILIZE"),
            2 => name("ALT_HOLD"),
            5 => name("LOITER"),
            16 => name("POSHOLD"),
            17 => name("BRAKE"),
            m => Other(format!("copter {m}")),
        },
    }
}

/// Where the vehicle is (WGS84).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalPosition {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Above mean sea level (m).
    pub alt_amsl_m: f64,
    /// Above home (m).
    pub alt_rel_m: f64,
    /// North, east, down (m/s).
    pub velocity_ned_mps: [f64; 3],
    /// Heading (degrees), when the vehicle knows it.
    pub heading_deg: Option<f64>,
    /// The vehicle's clock (ms since boot).
    pub time_boot_ms: u32,
}

/// The GNSS receiver's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// GPS_FIX_TYPE (0 none, 3 3D, 5 RTK float, 6 RTK fixed, ...).
    pub fix_type: u8,
    pub satellites: Option<u8>,
    /// Horizontal dilution of precision, when known.
    pub hdop: Option<f64>,
}

/// Everything known of one vehicle, each part `None` until its message has come.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Telemetry {
    pub autopilot: Option<MavAutopilot>,
    pub vehicle_type: Option<MavType>,
    pub mode: Option<FlightMode>,
    pub armed: Option<bool>,
    pub system_status: Option<MavState>,
    pub position: Option<GlobalPosition>,
    /// Roll, pitch, yaw (rad).
    pub attitude_rad: Option<[f64; 3]>,
    /// Remaining charge, 0 to 1.
    pub battery: Option<f64>,
    pub battery_voltage_v: Option<f64>,
    pub gnss: Option<GnssFix>,
    /// The mission item being flown (MISSION_CURRENT).
    pub mission_current: Option<u16>,
    /// Items reached so far, in the order reported (MISSION_ITEM_REACHED).
    pub items_reached: Vec<u16>,
}

fn battery_fraction(remaining: i8) -> Option<f64> {
    (0..=100)
        .contains(&remaining)
        .then(|| f64::from(remaining) / 100.0)
}

impl Telemetry {
    /// Folds in one message from the vehicle; `true` when it was one of the above.
    pub fn update(&mut self, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::HEARTBEAT(h) => {
                self.autopilot = Some(h.autopilot);
                self.vehicle_type = Some(h.mavtype);
                self.mode = Some(flight_mode(h.autopilot, h.mavtype, h.custom_mode));
                self.armed = Some(
                    h.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                );
                self.system_status = Some(h.system_status);
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                self.position = Some(GlobalPosition {
                    lat_deg: f64::from(p.lat) * 1e-7,
                    lon_deg: f64::from(p.lon) * 1e-7,
                    alt_amsl_m: f64::from(p.alt) / 1000.0,
                    alt_rel_m: f64::from(p.relative_alt) / 1000.0,
                    velocity_ned_mps: [p.vx, p.vy, p.vz].map(|v| f64::from(v) / 100.0),
                    heading_deg: (p.hdg != u16::MAX).then(|| f64::from(p.hdg) / 100.0),
                    time_boot_ms: p.time_boot_ms,
                });
            }
            MavMessage::ATTITUDE(a) => {
                self.attitude_rad = Some([a.roll, a.pitch, a.yaw].map(f64::from));
            }
            MavMessage::SYS_STATUS(s) => {
                if let Some(b) = battery_fraction(s.battery_remaining) {
                    self.battery = Some(b);
                }
                if s.voltage_battery != u16::MAX {
                    self.battery_voltage_v = Some(f64::from(s.voltage_battery) / 1000.0);
                }
            }
            MavMessage::BATTERY_STATUS(b) => {
                if let Some(f) = battery_fraction(b.battery_remaining) {
                    self.battery = Some(f);
                }
            }
            MavMessage::GPS_RAW_INT(g) => {
                self.gnss = Some(GnssFix {
                    fix_type: g.fix_type as u8,
                    satellites: (g.satellites_visible != u8::MAX).then_some(g.satellites_visible),
                    hdop: (g.eph != u16::MAX).then(|| f64::from(g.eph) / 100.0),
                });
            }
            MavMessage::MISSION_CURRENT(c) => self.mission_current = Some(c.seq),
            MavMessage::MISSION_ITEM_REACHED(r) => {
                if self.items_reached.last() != Some(&r.seq) {
                    self.items_reached.push(r.seq);
                }
            }
            _ => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, MISSION_ITEM_REACHED_DATA, SYS_STATUS_DATA,
    };

    fn heartbeat(
        autopilot: MavAutopilot,
        mavtype: MavType,
        custom_mode: u32,
        armed: bool,
    ) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype,
            autopilot,
            base_mode,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn modes_are_decoded_per_autopilot_and_vehicle_type() {
        let ap = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_QUADROTOR, 3),
            FlightMode::Mission
        );
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_QUADROTOR, 6),
            FlightMode::ReturnToLaunch
        );
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_QUADROTOR, 9),
            FlightMode::Land
        );
        // the same number means something else on a plane and a rover
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_FIXED_WING, 10),
            FlightMode::Mission
        );
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_FIXED_WING, 11),
            FlightMode::ReturnToLaunch
        );
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_GROUND_ROVER, 15),
            FlightMode::Guided
        );
        assert_eq!(
            flight_mode(ap, MavType::MAV_TYPE_QUADROTOR, 10),
            FlightMode::Other("copter 10".into())
        );
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        let px4_mode = |main: u32, sub: u32| (main << 16) | (sub << 24);
        assert_eq!(
            flight_mode(px4, MavType::MAV_TYPE_QUADROTOR, px4_mode(4, 4)),
            FlightMode::Mission
        );
        assert_eq!(
            flight_mode(px4, MavType::MAV_TYPE_QUADROTOR, px4_mode(4, 5)),
            FlightMode::ReturnToLaunch
        );
        assert_eq!(
            flight_mode(px4, MavType::MAV_TYPE_QUADROTOR, px4_mode(6, 0)),
            FlightMode::Guided
        );
        assert!(FlightMode::Land.is_return_or_land());
        assert!(!FlightMode::Mission.is_return_or_land());
    }

    #[test]
    fn messages_fold_into_telemetry_and_unknowns_stay_unknown() {
        let mut t = Telemetry::default();
        assert!(t.update(&heartbeat(
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            MavType::MAV_TYPE_QUADROTOR,
            3,
            true
        )));
        assert_eq!(
            (t.mode.clone(), t.armed),
            (Some(FlightMode::Mission), Some(true))
        );
        t.update(&MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 1234,
            lat: 446_153_500,
            lon: 79_253_000,
            alt: 281_500,
            relative_alt: 30_000,
            vx: 150,
            vy: -20,
            vz: 5,
            hdg: u16::MAX,
        }));
        let p = t.position.expect("position");
        assert!((p.lat_deg - 44.61535).abs() < 1e-9 && (p.lon_deg - 7.9253).abs() < 1e-9);
        assert!((p.alt_amsl_m - 281.5).abs() < 1e-9 && (p.alt_rel_m - 30.0).abs() < 1e-9);
        assert_eq!(p.velocity_ned_mps, [1.5, -0.2, 0.05]);
        assert_eq!(p.heading_deg, None);
        let status = |remaining: i8, mv: u16| {
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                battery_remaining: remaining,
                voltage_battery: mv,
                ..SYS_STATUS_DATA::DEFAULT
            })
        };
        t.update(&status(76, 15_200));
        assert_eq!((t.battery, t.battery_voltage_v), (Some(0.76), Some(15.2)));
        t.update(&status(-1, u16::MAX));
        assert_eq!(
            (t.battery, t.battery_voltage_v),
            (Some(0.76), Some(15.2)),
            "unknown keeps the last"
        );
        for seq in [1, 2, 2, 3] {
            t.update(&MavMessage::MISSION_ITEM_REACHED(
                MISSION_ITEM_REACHED_DATA { seq },
            ));
        }
        assert_eq!(t.items_reached, vec![1, 2, 3]);
        // a repeated report of the same item is one reach
        let again = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: 3 });
        assert!(t.update(&again));
        assert_eq!(t.items_reached, vec![1, 2, 3]);
    }
}
