//! The energy side of a [`Problem`]: per-class pass energies in the vehicles' transit
//! energy-seconds, capacities, and the checks and export built on them.

use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::exported_energy::{ExportedEnergy, ExportedEnergyClass};
use crate::model::{Direction, Task, Vehicle};

use super::{EPS, Problem, Visit};

/// The energy side of an instance, in "energy-seconds" of each vehicle's transit power: a
/// route's energy is `P_transit · (route time + Σ extra)` where a pass's `extra` is its energy
/// over the transit power minus its work time, so the check is
/// `route time + Σ extra ≤ remaining / P_transit` and costs table look-ups only.
#[derive(Debug, Clone)]
pub(crate) struct EnergyData {
    pub(super) transit_w: Vec<f64>,
    pub(super) eclass_of: Vec<usize>,
    /// Per energy class, per caller task (orig index), forward and reverse, J.
    pub(super) work_j: Vec<Vec<[f64; 2]>>,
    /// Per energy class, per internal node `2 t + rev`, extra energy-seconds.
    pub(super) extra: Vec<Vec<f64>>,
    /// Per vehicle, remaining energy in its energy-seconds.
    pub(super) cap_es: Vec<f64>,
    pub(super) remaining_j: Vec<f64>,
}

impl Problem<'_> {
    /// Remaining energy of `v` in its energy-seconds (with tolerance); infinite without an
    /// energy model.
    pub fn ecap(&self, v: usize) -> f64 {
        match &self.energy {
            Some(e) => e.cap_es[v] * (1.0 + EPS) + EPS,
            None => f64::INFINITY,
        }
    }

    /// Extra energy-seconds of task `t` in direction `rev` for `v` (0 without energy).
    #[inline]
    pub fn extra(&self, v: usize, t: u32, rev: bool) -> f64 {
        match &self.energy {
            Some(e) => e.extra[e.eclass_of[v]][2 * t as usize + usize::from(rev)],
            None => 0.0,
        }
    }

    /// Σ extra over a route.
    pub fn route_extra(&self, v: usize, route: &[Visit]) -> f64 {
        match &self.energy {
            Some(e) => {
                let x = &e.extra[e.eclass_of[v]];
                route
                    .iter()
                    .map(|&(t, r)| x[2 * t as usize + usize::from(r)])
                    .sum()
            }
            None => 0.0,
        }
    }

    /// Does `route` (of time `time`) fit `v`'s endurance and energy?
    pub fn fits(&self, v: usize, route: &[Visit], time: f64) -> bool {
        time <= self.endurance(v)
            && (self.energy.is_none() || time + self.route_extra(v, route) <= self.ecap(v))
    }

    /// Energy of a route of time `time`, J (`None` without an energy model).
    pub fn route_energy_j(&self, v: usize, route: &[Visit], time: f64) -> Option<f64> {
        self.energy
            .as_ref()
            .map(|e| e.transit_w[v] * (time + self.route_extra(v, route)))
    }

    pub(super) fn fill_extra(&mut self) {
        let Some(mut e) = self.energy.take() else {
            return;
        };
        let nclass = e.work_j.len();
        e.extra = (0..nclass)
            .map(|c| {
                let rep = e.eclass_of.iter().position(|&x| x == c).unwrap_or(0);
                let mut x = vec![0.0; 2 * self.tasks.len()];
                for (k, d) in self.tasks.iter().enumerate() {
                    for rev in [false, true] {
                        let wj = e.work_j[c][d.orig][usize::from(rev)];
                        x[2 * k + usize::from(rev)] =
                            wj / e.transit_w[rep] - self.work(rep, k as u32);
                    }
                }
                x
            })
            .collect();
        self.energy = Some(e);
    }

    /// The energy part of an export, tasks in the caller's order.
    pub fn energy_export(&self, _ntasks: usize) -> Option<ExportedEnergy> {
        let e = self.energy.as_ref()?;
        let classes = e
            .work_j
            .iter()
            .enumerate()
            .map(|(c, w)| {
                let rep = e.eclass_of.iter().position(|&x| x == c).unwrap_or(0);
                ExportedEnergyClass {
                    transit_power_w: e.transit_w[rep],
                    work_j: w.clone(),
                }
            })
            .collect();
        Some(ExportedEnergy {
            class_of_vehicle: e.eclass_of.clone(),
            classes,
            remaining_j: e.remaining_j.clone(),
        })
    }
}

/// Per-vehicle transit power, energy classes (kind, speed), pass energies and capacities.
pub(super) fn energy_data(
    tasks: &[Task],
    vehicles: &[Vehicle],
    e: &EnergyInput,
) -> Result<EnergyData, AllocError> {
    let mut keys: Vec<(crate::model::VehicleKind, u64)> = Vec::new();
    let mut eclass_of = Vec::with_capacity(vehicles.len());
    let mut transit_w = Vec::with_capacity(vehicles.len());
    let mut cap_es = Vec::with_capacity(vehicles.len());
    let mut remaining_j = Vec::with_capacity(vehicles.len());
    for (i, v) in vehicles.iter().enumerate() {
        let key = (v.kind, v.speed_mps.to_bits());
        let c = match keys.iter().position(|k| *k == key) {
            Some(c) => c,
            None => {
                keys.push(key);
                keys.len() - 1
            }
        };
        eclass_of.push(c);
        let w = e.model.transit_power_w(v.kind, v.speed_mps);
        if !(w.is_finite() && w > 0.0) {
            return Err(AllocError::InvalidVehicle {
                id: v.id.clone(),
                reason: format!("the energy model gives a transit power of {w} W"),
            });
        }
        transit_w.push(w);
        let rj = e.remaining_of(i, v);
        remaining_j.push(rj);
        cap_es.push(rj / w);
    }
    let work_j = keys
        .iter()
        .map(|key| {
            let rep = vehicles
                .iter()
                .find(|v| (v.kind, v.speed_mps.to_bits()) == *key)
                .unwrap_or(&vehicles[0]);
            tasks
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    [
                        e.task_energy_j(rep, k, t, Direction::Forward),
                        e.task_energy_j(rep, k, t, Direction::Reverse),
                    ]
                })
                .collect()
        })
        .collect();
    Ok(EnergyData {
        transit_w,
        eclass_of,
        work_j,
        extra: Vec::new(),
        cap_es,
        remaining_j,
    })
}
