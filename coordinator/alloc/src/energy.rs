//! The vehicles' energy model, per kind, shared by the planner and (through the same functions
//! and constants) the agents' simulation, so a plan the allocator makes is one the vehicles'
//! batteries can fly:
//!
//! - **quadrotor** ([`QuadrotorEnergy`]): electrical power from the rotor thrusts by momentum
//!   theory, `P_rotor(f) = f^{3/2} / (FM · sqrt(2 ρ A))` per rotor (`A` its disc area, `FM` the
//!   figure of merit), plus the avionics; in the planner each rotor carries `m g / n` (steady
//!   flight at 3 m/s is close to hover), and a climb along the terrain (the Q4T flies 1.5 m above
//!   it) adds `m g v_z / η_climb` (nothing is recovered descending). The simulation calls
//!   [`QuadrotorEnergy::power_w`] with its actual rotor thrusts each step;
//! - **UGV** ([`UgvEnergy`]): traction on the slope, `F = m g (c_rr cos θ + sin θ)` at constant
//!   speed `v`, electrical power `F v / η` when `F > 0` and `F v · η_regen` (negative, recovered)
//!   downhill, plus the base load (electronics, steering) and the spraying pump while spraying.
//!   The simulation calls [`UgvEnergy::power_w`] with its speed and the local grade;
//! - **fixed-wing** ([`FixedWingEnergy`], survey only, not allocated here): cruise power
//!   `m g v / (L/D · η_prop)` plus the climb `m g ḣ / η_prop` and the avionics
//!   ([`FixedWingEnergy::power_w`]).
//!
//! Battery capacities are chosen so the kinds' nominal endurance comes out as the project's
//! figures (PAPER-FACTS.md: the Q4T's 20 min *assumed* at hover, the DiSAFA's 8 h at 1 m/s on
//! the flat, the MH900's 30 min at its 12 m/s cruise); the masses are the paper's (Q4T 2 kg net +
//! 2.5 kg payload, as in agents/quadrotor; MH900 1.2 kg) and the DiSAFA's 250 kg, rotor size,
//! rolling resistance and efficiencies are *assumed*. A simulation drains its battery fraction by
//! `power_w · dt / battery_j`.
//!
//! In the allocator ([`EnergyInput`], passed to [`crate::allocate_with`] and
//! [`crate::repair`]) a route's energy is `Σ travel time × transit power + Σ pass energy`, where a
//! pass's energy depends on its direction through its grade; each route must fit in the
//! vehicle's remaining energy.

use serde::{Deserialize, Serialize};

use crate::error::AllocError;
use crate::model::{Direction, Task, Vehicle, VehicleKind, WorkKind};

/// Standard gravity, m/s².
pub const G: f64 = 9.80665;
/// Air density at sea level, kg/m³.
pub const AIR_DENSITY: f64 = 1.225;

/// Quadrotor (Q4T) power from rotor thrust.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuadrotorEnergy {
    /// Take-off mass, kg (paper: 2 kg net plus the 2.5 kg payload agents/quadrotor flies).
    pub mass_kg: f64,
    pub rotor_count: u32,
    /// Propeller radius, m (*assumed*: 12-inch propellers on the 620 mm frame).
    pub rotor_radius_m: f64,
    /// Figure of merit of the rotors (*assumed* 0.6: motor, ESC and profile losses included).
    pub figure_of_merit: f64,
    /// Avionics and payload electronics, W (*assumed*).
    pub avionics_w: f64,
    /// Efficiency of the climb power (*assumed*).
    pub climb_efficiency: f64,
    /// Battery energy, J (gives 20 min at hover with the defaults).
    pub battery_j: f64,
}

impl Default for QuadrotorEnergy {
    fn default() -> Self {
        Self {
            mass_kg: 4.5,
            rotor_count: 4,
            rotor_radius_m: 0.1524,
            figure_of_merit: 0.6,
            avionics_w: 20.0,
            climb_efficiency: 0.7,
            battery_j: 717_000.0,
        }
    }
}

impl QuadrotorEnergy {
    /// Electrical power of one rotor producing `thrust_n` (momentum theory over the figure of
    /// merit); negative thrust is taken as zero.
    pub fn rotor_power_w(&self, thrust_n: f64) -> f64 {
        let area = std::f64::consts::PI * self.rotor_radius_m * self.rotor_radius_m;
        let f = thrust_n.max(0.0);
        f * f.sqrt() / (self.figure_of_merit * (2.0 * AIR_DENSITY * area).sqrt())
    }
    /// Electrical power for the given rotor thrusts (the simulation's call), W.
    pub fn power_w(&self, rotor_thrusts_n: &[f64]) -> f64 {
        rotor_thrusts_n
            .iter()
            .map(|&f| self.rotor_power_w(f))
            .sum::<f64>()
            + self.avionics_w
    }
    /// Power at hover (each rotor `m g / n`), W.
    pub fn hover_power_w(&self) -> f64 {
        let n = f64::from(self.rotor_count.max(1));
        n * self.rotor_power_w(self.mass_kg * G / n) + self.avionics_w
    }
    /// Power following the terrain at `speed_mps` along a grade (rise over run), W.
    pub fn terrain_power_w(&self, speed_mps: f64, grade: f64) -> f64 {
        let vz = speed_mps * grade.atan().sin();
        self.hover_power_w() + (self.mass_kg * G * vz).max(0.0) / self.climb_efficiency
    }
}

/// UGV (DiSAFA 4WS) power from traction on the slope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UgvEnergy {
    /// Mass with its load, kg (*assumed*).
    pub mass_kg: f64,
    /// Rolling resistance coefficient on the inter-row soil (*assumed*).
    pub rolling_coeff: f64,
    /// Battery to wheel efficiency (*assumed*).
    pub drivetrain_efficiency: f64,
    /// Share of the downhill traction power recovered (*assumed*).
    pub regen_efficiency: f64,
    /// Electronics, sensors and steering, W (*assumed*).
    pub base_power_w: f64,
    /// The sprayer's pump and fan while spraying, W (*assumed*).
    pub spraying_power_w: f64,
    /// Battery energy, J (gives 8 h at 1 m/s on the flat with the defaults).
    pub battery_j: f64,
}

impl Default for UgvEnergy {
    fn default() -> Self {
        Self {
            mass_kg: 250.0,
            rolling_coeff: 0.08,
            drivetrain_efficiency: 0.75,
            regen_efficiency: 0.3,
            base_power_w: 150.0,
            spraying_power_w: 120.0,
            battery_j: 11_850_000.0,
        }
    }
}

impl UgvEnergy {
    /// Traction force at constant speed on a grade (rise over run, positive uphill), N.
    pub fn traction_force_n(&self, grade: f64) -> f64 {
        let th = grade.atan();
        self.mass_kg * G * (self.rolling_coeff * th.cos() + th.sin())
    }
    /// Electrical power at `speed_mps` on `grade`, spraying or not, W (the simulation's call).
    pub fn power_w(&self, speed_mps: f64, grade: f64, spraying: bool) -> f64 {
        let wheel = self.traction_force_n(grade) * speed_mps.abs();
        let drive = if wheel > 0.0 {
            wheel / self.drivetrain_efficiency
        } else {
            wheel * self.regen_efficiency
        };
        let pump = if spraying { self.spraying_power_w } else { 0.0 };
        (self.base_power_w + drive + pump).max(0.0)
    }
}

/// Fixed-wing (MH900) cruise power.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedWingEnergy {
    pub mass_kg: f64,
    /// Cruise lift-to-drag ratio (*assumed*).
    pub lift_to_drag: f64,
    /// Propeller and motor efficiency (*assumed*).
    pub propulsive_efficiency: f64,
    /// Avionics and camera, W (*assumed*).
    pub avionics_w: f64,
    /// Battery energy, J (gives 30 min at 12 m/s level cruise with the defaults).
    pub battery_j: f64,
}

impl Default for FixedWingEnergy {
    fn default() -> Self {
        Self {
            mass_kg: 1.2,
            lift_to_drag: 8.0,
            propulsive_efficiency: 0.5,
            avionics_w: 8.0,
            battery_j: 78_000.0,
        }
    }
}

impl FixedWingEnergy {
    /// Electrical power at `airspeed_mps` climbing at `climb_mps` (negative: descending, no
    /// recovery below the avionics), W (the simulation's call).
    pub fn power_w(&self, airspeed_mps: f64, climb_mps: f64) -> f64 {
        let w = self.mass_kg * G;
        let shaft = w * airspeed_mps.abs() / self.lift_to_drag + w * climb_mps;
        self.avionics_w + (shaft / self.propulsive_efficiency).max(0.0)
    }
}

/// The energy model of the whole fleet (one set of constants per kind).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FleetEnergy {
    pub ugv: UgvEnergy,
    pub quadrotor: QuadrotorEnergy,
    pub fixed_wing: FixedWingEnergy,
}

impl FleetEnergy {
    /// Power of an in-field vehicle at `speed_mps` on `grade`, working (`Some(kind)`) or in
    /// transit (`None`), W.
    pub fn power_w(
        &self,
        kind: VehicleKind,
        speed_mps: f64,
        grade: f64,
        work: Option<WorkKind>,
    ) -> f64 {
        match kind {
            VehicleKind::Ugv => {
                self.ugv
                    .power_w(speed_mps, grade, work == Some(WorkKind::Spraying))
            }
            VehicleKind::Quadrotor => self.quadrotor.terrain_power_w(speed_mps, grade),
        }
    }
    /// Power in transit (headlands taken as flat), W.
    pub fn transit_power_w(&self, kind: VehicleKind, speed_mps: f64) -> f64 {
        self.power_w(kind, speed_mps, 0.0, None)
    }
    /// Full battery of a kind, J.
    pub fn battery_j(&self, kind: VehicleKind) -> f64 {
        match kind {
            VehicleKind::Ugv => self.ugv.battery_j,
            VehicleKind::Quadrotor => self.quadrotor.battery_j,
        }
    }
    /// Energy of a pass of `length_m` at `speed_mps` on its mean `grade` (in the direction
    /// driven), J.
    pub fn pass_energy_j(
        &self,
        kind: VehicleKind,
        speed_mps: f64,
        length_m: f64,
        grade: f64,
        work: WorkKind,
    ) -> f64 {
        self.power_w(kind, speed_mps, grade, Some(work)) * length_m / speed_mps
    }
}

/// What the allocator needs to plan with energy.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EnergyInput {
    pub model: FleetEnergy,
    /// Mean grade (rise over run) of each task driven forward (entry → exit; reverse is the
    /// opposite), same order as the tasks; empty or short = flat for the missing ones.
    pub task_grade: Vec<f64>,
    /// Remaining energy of each vehicle, J, same order as the vehicles; a missing entry is
    /// `endurance_s × transit power` (the endurance read as energy at the transit power).
    /// With an energy model the route limit is energy only: time is not limited separately.
    pub remaining_j: Vec<f64>,
}

impl EnergyInput {
    /// The default model, flat ground, every vehicle's energy from its endurance.
    pub fn flat() -> Self {
        Self::default()
    }
    /// Energy of task `k` driven in direction `d` by `v`, J.
    pub fn task_energy_j(&self, v: &Vehicle, k: usize, t: &Task, d: Direction) -> f64 {
        let g = self.task_grade.get(k).copied().unwrap_or(0.0);
        let g = match d {
            Direction::Forward => g,
            Direction::Reverse => -g,
        };
        self.model
            .pass_energy_j(v.kind, v.speed_mps, t.length_m, g, t.work)
    }
    /// Remaining energy of vehicle `i`, J.
    pub fn remaining_of(&self, i: usize, v: &Vehicle) -> f64 {
        self.remaining_j
            .get(i)
            .copied()
            .unwrap_or(v.endurance_s * self.model.transit_power_w(v.kind, v.speed_mps))
    }
    pub(crate) fn check(&self) -> Result<(), AllocError> {
        if let Some(g) = self.task_grade.iter().find(|g| !g.is_finite()) {
            return Err(AllocError::InvalidInput(format!("non-finite grade {g}")));
        }
        if let Some(e) = self.remaining_j.iter().find(|e| e.is_nan() || **e < 0.0) {
            return Err(AllocError::InvalidInput(format!(
                "remaining energy must be non-negative, got {e}"
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_endurances_match_the_project_figures() {
        let f = FleetEnergy::default();
        let q = f.quadrotor.battery_j / f.quadrotor.hover_power_w();
        assert!((q / 60.0 - 20.0).abs() < 0.5, "quadrotor {q} s");
        let u = f.ugv.battery_j / f.ugv.power_w(1.0, 0.0, false);
        assert!((u / 3600.0 - 8.0).abs() < 0.1, "ugv {u} s");
        let w = f.fixed_wing.battery_j / f.fixed_wing.power_w(12.0, 0.0);
        assert!((w / 60.0 - 30.0).abs() < 1.0, "fixed-wing {w} s");
    }

    #[test]
    fn slope_and_thrust_behave() {
        let f = FleetEnergy::default();
        let flat = f.ugv.power_w(1.5, 0.0, false);
        let up = f.ugv.power_w(1.5, 0.15, false);
        let down = f.ugv.power_w(1.5, -0.15, false);
        assert!(up > 2.0 * flat && down < flat, "{up} {flat} {down}");
        assert!(f.ugv.power_w(1.5, 0.0, true) > flat);
        // Thrust: power grows as thrust^1.5; hover is the sum over the rotors.
        let q = f.quadrotor;
        let r = q.rotor_power_w(10.0);
        assert!((q.rotor_power_w(40.0) / r - 8.0).abs() < 1e-9);
        let each = q.mass_kg * G / 4.0;
        assert!((q.power_w(&[each; 4]) - q.hover_power_w()).abs() < 1e-9);
        assert!(q.terrain_power_w(3.0, 0.2) > q.terrain_power_w(3.0, -0.2));
        assert_eq!(q.terrain_power_w(3.0, -0.2), q.hover_power_w());
    }
}
