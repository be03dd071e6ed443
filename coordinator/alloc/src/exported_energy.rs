//! The energy side of an exported instance (see [`crate::export`]): per-class transit power
//! and task energies and each vehicle's remaining energy, as the routing model outside takes
//! them.

use serde::{Deserialize, Serialize};

/// Energy numbers of one energy class (vehicles of one kind and speed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportedEnergyClass {
    /// Power while travelling, W (transit energy = travel time × this).
    pub transit_power_w: f64,
    /// Energy of each task (same order as the tasks), J, driven forward and in reverse.
    pub work_j: Vec<[f64; 2]>,
}

/// The energy side of the instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportedEnergy {
    /// Energy class of each vehicle.
    pub class_of_vehicle: Vec<usize>,
    pub classes: Vec<ExportedEnergyClass>,
    /// Remaining energy of each vehicle, J (its capacity in the routing model; an unlimited
    /// one is written as f64::MAX).
    pub remaining_j: Vec<f64>,
}
