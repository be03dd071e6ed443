//! The vehicle seam of an agent: where each sortie's vehicle comes from.
//!
//! A sortie runs its kind's autopilot in the phase crate's closed loop
//! (`vigna_ugv::drive::drive_passes_on`, `vigna_quadrotor::Flight::in_world`,
//! `vigna_fixedwing::fly_mission_on`), and each of those loops drives a plant it is handed
//! through one trait per kind (`UgvPlant`, `QuadrotorPlant`, `FixedWingPlant`: commands in,
//! measurements and time out, and the truth only a simulation knows). The sortie asks the
//! agent's [`VehicleSource`] for that plant; neither the sortie nor the planning and control
//! code builds one. [`SimulatedVehicles`] is today's source: each kind's simulated plant in the
//! scenario's ground truth (the true ground's slope under the UGV, the true ground under the
//! quadrotor), or on the published map where there is no truth. A bridge to a real autopilot
//! is another source. Pure code: no async, no clock.

use std::sync::Arc;

use vigna_domain::VineyardMap;
use vigna_fixedwing::{FixedWingPlant, FlightConfig, Waypoint};
use vigna_quadrotor::{QuadConfig, QuadrotorPlant};
use vigna_ugv::drive::UgvConfig;
use vigna_ugv::plant::UgvPlant;
use vigna_ugv::world::Pose2;

use crate::truth::GroundTruth;

/// What a sortie tells the source about itself.
#[derive(Debug, Clone, Copy)]
pub struct SortieContext<'a> {
    /// The map the sortie plans on (a simulation without ground truth lives on it).
    pub map: &'a Arc<VineyardMap>,
    /// The sortie's seed (a simulation seeds its noise and wind from it).
    pub seed: u64,
}

/// Where an agent's sorties get their vehicle: one method per kind, each giving the plant the
/// kind's closed loop drives. A simulated source builds a plant per sortie at the sortie's
/// start; a real-vehicle source hands out its link to the vehicle, which is where it is.
pub trait VehicleSource: Send + Sync + std::fmt::Debug {
    /// In a word, for logs (e.g. "simulated in the scenario's ground truth").
    fn describe(&self) -> String;

    /// A four-wheel-steering UGV, expected at `start` (where the agent believes it is).
    fn ugv<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &UgvConfig,
        start: Pose2,
    ) -> Result<Box<dyn UgvPlant + 's>, String>;

    /// A quadrotor, expected at rest on the ground at `home`.
    fn quadrotor<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &QuadConfig,
        home: [f64; 2],
    ) -> Result<Box<dyn QuadrotorPlant + 's>, String>;

    /// A fixed-wing aircraft, expected in trimmed flight at the first of `waypoints`.
    fn fixed_wing<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &FlightConfig,
        waypoints: &[Waypoint],
    ) -> Result<Box<dyn FixedWingPlant + 's>, String>;
}

/// Each kind's simulated plant, in the scenario's ground truth when there is one in the map's
/// frame, else on the published map (a field of the user's own).
#[derive(Debug, Clone, Default)]
pub struct SimulatedVehicles {
    truth: Option<Arc<GroundTruth>>,
}

impl SimulatedVehicles {
    pub fn new(truth: Option<Arc<GroundTruth>>) -> Self {
        Self { truth }
    }

    /// The truth, when it can stand under a vehicle planned on `map`.
    fn truth_for(&self, map: &VineyardMap) -> Option<Arc<GroundTruth>> {
        self.truth.clone().filter(|t| t.fits(map))
    }

    /// The ground a simulated vehicle stands on, m AMSL: the true one, or the map's.
    fn ground(&self, map: &Arc<VineyardMap>) -> Arc<dyn Fn(f64, f64) -> f64 + Send + Sync> {
        match self.truth_for(map) {
            Some(t) => Arc::new(move |e, n| t.ground(e, n)),
            None => {
                let m = map.clone();
                Arc::new(move |e, n| m.terrain.height(e, n).unwrap_or(m.origin.alt_m))
            }
        }
    }
}

impl VehicleSource for SimulatedVehicles {
    fn describe(&self) -> String {
        match self.truth {
            Some(_) => "simulated in the scenario's ground truth".into(),
            None => "simulated on the published map (no ground truth)".into(),
        }
    }

    fn ugv<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &UgvConfig,
        start: Pose2,
    ) -> Result<Box<dyn UgvPlant + 's>, String> {
        let ground = self.ground(sortie.map);
        let slope = Arc::new(move |e: f64, n: f64| crate::truth::slope_of(&*ground, e, n));
        let plant = vigna_ugv::drive::sim_ugv(cfg, start, sortie.seed).on_slope(slope);
        Ok(Box::new(plant))
    }

    fn quadrotor<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &QuadConfig,
        home: [f64; 2],
    ) -> Result<Box<dyn QuadrotorPlant + 's>, String> {
        let ground = self.ground(sortie.map);
        let plant =
            vigna_quadrotor::sim_quadrotor(cfg, home, move |e, n| ground(e, n), sortie.seed)
                .map_err(|e| format!("simulated quadrotor: {e}"))?;
        Ok(Box::new(plant))
    }

    fn fixed_wing<'s>(
        &'s self,
        sortie: SortieContext<'_>,
        cfg: &FlightConfig,
        waypoints: &[Waypoint],
    ) -> Result<Box<dyn FixedWingPlant + 's>, String> {
        let plant = vigna_fixedwing::sim_aircraft(waypoints, cfg, sortie.seed)
            .map_err(|e| format!("simulated aircraft: {e}"))?;
        Ok(Box::new(plant))
    }
}
