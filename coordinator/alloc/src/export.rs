//! An allocation instance as JSON, for other solvers (`vigna bench alloc --export FILE`, and
//! `tools/ortools_alloc.py`, which solves it with OR-Tools' routing solver).
//!
//! The file holds the tasks and vehicles as the allocator takes them (ids, kinds, capabilities,
//! speeds, endurance, starts), the headland model's geometry (enough to rebuild every travel time
//! exactly: the script re-implements [`HeadlandCost::path_length`]), the vehicles the allocator
//! allows for each task (capability, requirement and single-task endurance, so both solvers see
//! the same eligibility), the energy model's per-class numbers when one is used, and a sample of
//! travel times computed here, which the reader checks its rebuild against (the script refuses to
//! solve when they differ by more than 1 µs). Pure: building the value does no I/O; the caller
//! writes [`ExportedInstance::to_json`] where it likes.

pub use crate::exported_energy::{ExportedEnergy, ExportedEnergyClass};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cost::{HeadlandCost, Stop, TravelCost};
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::model::{Direction, Task, Vehicle, validate};
use crate::problem::Problem;

/// The format tag written into (and expected from) the file.
pub const FORMAT: &str = "vigna-alloc-instance/1";

/// One travel time computed by the Rust model, for the reader to check its rebuild.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TravelSample {
    /// Index into [`ExportedInstance::vehicles`].
    pub vehicle: usize,
    pub from: Stop,
    pub to: Stop,
    pub time_s: f64,
}

/// Cost-model tag plus the headland geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportedCost {
    /// Always `"headland"`.
    pub model: String,
    #[serde(flatten)]
    pub headland: HeadlandCost,
}

/// A whole instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportedInstance {
    pub format: String,
    /// Routes end back at each vehicle's start.
    pub return_to_start: bool,
    pub tasks: Vec<Task>,
    pub vehicles: Vec<Vehicle>,
    pub cost: ExportedCost,
    /// For each task (same order), the indices of the vehicles the allocator allows for it;
    /// empty = unassignable (no capable vehicle, or beyond every endurance on its own).
    pub allowed_vehicles: Vec<Vec<usize>>,
    pub travel_samples: Vec<TravelSample>,
    #[serde(default)]
    pub energy: Option<ExportedEnergy>,
}

impl ExportedInstance {
    /// The instance as pretty JSON.
    pub fn to_json(&self) -> Result<String, AllocError> {
        serde_json::to_string(self).map_err(|e| AllocError::InvalidInput(format!("json: {e}")))
    }
    /// Read an instance back (checks the format tag).
    pub fn from_json(s: &str) -> Result<Self, AllocError> {
        let inst: Self =
            serde_json::from_str(s).map_err(|e| AllocError::InvalidInput(format!("json: {e}")))?;
        if inst.format != FORMAT {
            return Err(AllocError::InvalidInput(format!(
                "unknown instance format {:?}",
                inst.format
            )));
        }
        Ok(inst)
    }
}

/// Build the exported form of an instance. `samples` travel times are drawn (seeded) among
/// the task ends and vehicle starts, covering same-row, other-row and off-field pairs.
pub fn export_instance(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &HeadlandCost,
    return_to_start: bool,
    energy: Option<&EnergyInput>,
    samples: usize,
) -> Result<ExportedInstance, AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, _) = Problem::new_with_energy(tasks, vehicles, cost, return_to_start, &all, energy)?;
    let mut allowed = vec![Vec::new(); tasks.len()];
    for d in &p.tasks {
        allowed[d.orig] = d.eligible.iter().map(|&v| v as usize).collect();
    }
    let mut stops: Vec<Stop> = Vec::with_capacity(2 * tasks.len() + vehicles.len());
    for t in tasks {
        for at in [t.entry, t.exit] {
            stops.push(Stop {
                at,
                inter_row: Some(t.inter_row),
            });
        }
    }
    for v in vehicles {
        stops.push(Stop {
            at: v.start,
            inter_row: v.start_inter_row,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0xE4_0A7);
    let mut travel_samples = Vec::with_capacity(samples);
    if !stops.is_empty() && !vehicles.is_empty() {
        for k in 0..samples {
            let vehicle = rng.random_range(0..vehicles.len());
            let a = rng.random_range(0..stops.len());
            // A third of the pairs inside one row (neighbouring ends), the rest anywhere.
            let b = if k % 3 == 0 && a + 1 < 2 * tasks.len() {
                a + 1
            } else {
                rng.random_range(0..stops.len())
            };
            let (from, to) = (stops[a], stops[b]);
            let time_s = if from == to {
                0.0
            } else {
                cost.travel_time(&vehicles[vehicle], &from, &to)
            };
            travel_samples.push(TravelSample {
                vehicle,
                from,
                to,
                time_s,
            });
        }
    }
    let mut energy = p.energy_export(tasks.len());
    if let Some(e) = &mut energy {
        for r in &mut e.remaining_j {
            *r = r.min(f64::MAX);
        }
    }
    // JSON has no infinity: an unlimited endurance is written as f64::MAX.
    let vehicles: Vec<Vehicle> = vehicles
        .iter()
        .map(|v| Vehicle {
            endurance_s: v.endurance_s.min(f64::MAX),
            ..v.clone()
        })
        .collect();
    Ok(ExportedInstance {
        format: FORMAT.to_string(),
        return_to_start,
        tasks: tasks.to_vec(),
        vehicles,
        cost: ExportedCost {
            model: "headland".into(),
            headland: cost.clone(),
        },
        allowed_vehicles: allowed,
        travel_samples,
        energy,
    })
}

/// One route of another solver: vehicle id and `(task id, direction)` in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForeignRoute {
    pub vehicle_id: String,
    pub legs: Vec<ForeignLeg>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForeignLeg {
    pub task_id: String,
    pub direction: Direction,
}

/// Another solver's routes re-evaluated with this crate's cost model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Latest finish, s (our cost model, including the trip home when routes return).
    pub makespan_s: f64,
    pub total_time_s: f64,
    /// Every assignable task exactly once, on a capable vehicle, in an allowed direction,
    /// within endurance and energy.
    pub feasible: bool,
    /// What is wrong, when not feasible.
    pub problems: Vec<String>,
    /// Assignable tasks in no route.
    pub missing: usize,
}

/// Re-evaluate `routes` on the instance with our cost model (the check that another solver's
/// makespan is the one our model gives its routes).
pub fn evaluate_routes(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    return_to_start: bool,
    energy: Option<&EnergyInput>,
    routes: &[ForeignRoute],
) -> Result<Evaluation, AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, _) = Problem::new_with_energy(tasks, vehicles, cost, return_to_start, &all, energy)?;
    let internal: std::collections::HashMap<&str, u32> = p
        .tasks
        .iter()
        .enumerate()
        .map(|(k, d)| (tasks[d.orig].id.as_str(), k as u32))
        .collect();
    let mut problems = Vec::new();
    let mut seen = vec![false; p.n()];
    let (mut makespan, mut total) = (0.0f64, 0.0);
    for r in routes {
        let Some(v) = vehicles.iter().position(|v| v.id == r.vehicle_id) else {
            problems.push(format!("unknown vehicle {}", r.vehicle_id));
            continue;
        };
        let mut route = Vec::with_capacity(r.legs.len());
        for l in &r.legs {
            let Some(&k) = internal.get(l.task_id.as_str()) else {
                problems.push(format!("unknown or unassignable task {}", l.task_id));
                continue;
            };
            if std::mem::replace(&mut seen[k as usize], true) {
                problems.push(format!("task {} visited twice", l.task_id));
            }
            if !p.can(v, k) {
                problems.push(format!("{} may not do {}", r.vehicle_id, l.task_id));
            }
            let rev = l.direction == Direction::Reverse;
            if !p.dirs(k).any(|x| x == rev) {
                problems.push(format!("{} driven in a forbidden direction", l.task_id));
            }
            route.push((k, rev));
        }
        let time = p.route_time(v, &route);
        if !p.fits(v, &route, time) {
            problems.push(format!("{} beyond its endurance or energy", r.vehicle_id));
        }
        makespan = makespan.max(time);
        total += time;
    }
    let missing = seen.iter().filter(|s| !**s).count();
    if missing > 0 {
        problems.push(format!("{missing} tasks in no route"));
    }
    Ok(Evaluation {
        makespan_s: makespan,
        total_time_s: total,
        feasible: problems.is_empty(),
        problems,
        missing,
    })
}
