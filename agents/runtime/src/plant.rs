//! The vehicle plant interface: what the agent runtime needs from a vehicle, whether simulated
//! in the loop (today) or a bridge to a real autopilot or vehicle controller (later). Planning
//! and control code talks to this trait only, so replacing the plant touches neither.

use vigna_domain::{Enu, VehicleKind};

/// The vehicle's state as the agent sees it (from the simulation or from the vehicle's own
/// navigation solution).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    pub position: Enu,
    /// Heading, radians counter-clockwise from east.
    pub yaw_rad: f64,
    pub speed_mps: f64,
    /// Remaining energy, 0 to 1.
    pub battery: f64,
}

/// A vehicle the agent can read and advance.
pub trait VehiclePlant: Send {
    fn kind(&self) -> VehicleKind;
    /// Advances the vehicle by `dt_s` seconds of its own time. A simulated plant integrates its
    /// model; a real-vehicle bridge reads the latest navigation solution.
    fn step(&mut self, dt_s: f64);
    fn state(&self) -> PlantState;
    /// A sortie (see [`crate::sortie`]) has ended with the vehicle in `state`. A simulated
    /// plant takes that state over; a real-vehicle bridge ignores it, since its navigation
    /// solution already says where the vehicle is.
    fn sortie_ended(&mut self, state: PlantState);
}

/// Endurance of each kind (s), from PAPER-FACTS.md: MH900 30 min, DiSAFA 8 h; the Q4T's is
/// assumed at 20 min.
pub fn endurance_s(kind: VehicleKind) -> f64 {
    match kind {
        VehicleKind::FixedWing => 30.0 * 60.0,
        VehicleKind::Ugv4ws => 8.0 * 3600.0,
        VehicleKind::Quadrotor => 20.0 * 60.0,
    }
}

/// A simulated vehicle standing still with its systems on, between sorties: it draws a tenth
/// of its cruise power. While a sortie runs, the kind's own simulated plant (inside the phase
/// crate's closed loop) moves the vehicle; when it ends, the parked vehicle takes its state.
#[derive(Debug, Clone)]
pub struct ParkedVehicle {
    kind: VehicleKind,
    state: PlantState,
}

impl ParkedVehicle {
    pub fn new(kind: VehicleKind, home: Enu, yaw_rad: f64) -> Self {
        Self {
            kind,
            state: PlantState {
                position: home,
                yaw_rad,
                speed_mps: 0.0,
                battery: 1.0,
            },
        }
    }
}

impl VehiclePlant for ParkedVehicle {
    fn kind(&self) -> VehicleKind {
        self.kind
    }

    fn step(&mut self, dt_s: f64) {
        let idle_draw = 0.1 / endurance_s(self.kind);
        self.state.battery = (self.state.battery - idle_draw * dt_s.max(0.0)).max(0.0);
    }

    fn state(&self) -> PlantState {
        self.state
    }

    fn sortie_ended(&mut self, state: PlantState) {
        self.state = PlantState {
            speed_mps: 0.0,
            ..state
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parked_vehicle_drains_slowly_and_stays_put() {
        let mut v = ParkedVehicle::new(VehicleKind::Quadrotor, Enu::new(1.0, 2.0, 3.0), 0.0);
        for _ in 0..600 {
            v.step(1.0);
        }
        let s = v.state();
        assert_eq!(s.position, Enu::new(1.0, 2.0, 3.0));
        assert!((s.battery - 0.95).abs() < 1e-9, "{}", s.battery);
    }
}
