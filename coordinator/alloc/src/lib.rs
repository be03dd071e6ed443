//! Phase 3 of the vigna mission: heterogeneous task allocation of inter-row passes among UGVs
//! and quadrotors (a pure library: no I/O, no clock, deterministic for a given seed).
//!
//! The paper (Mammarella et al. 2021) describes the allocation phase only as part of its
//! multi-phase scheme and gives it no equation; what is implemented here follows
//! ALGORITHM-NOTES.md "Task allocation". The one paper figure used is the 4WS UGV's minimum
//! turning radius R ≈ 1.5 / (2 tan 23°) ≈ 1.77 m against the 2.5 m row spacing (PAPER-FACTS.md,
//! "Derived numbers"), which the headland model turns into an Ω-turn penalty for adjacent rows.
//!
//! Modules:
//! - [`model`]: tasks (passes, optionally segments, with work kind, direction and requirement),
//!   vehicles, eligibility, and the requirement derived from slope samples;
//! - [`cost`]: the [`TravelCost`] trait, a straight-line model and the headland model with
//!   Π/Ω U-turns for a minimum turning radius;
//! - [`solve`]: makespan-then-distance heuristic (greedy insertion auction; block relocate,
//!   2-opt* tail exchange, swap, or-opt and 2-opt local search with direction choice; seeded
//!   ruin-and-recreate restarts on small instances);
//! - [`exact`]: Held–Karp per vehicle plus a subset-partition programme, exact for ≤ 18 tasks;
//! - [`bound`]: lower bound (longest single task; per-class load with inbound travel; corridor
//!   cover: passes only one class can do must be reached from a row end; row cover: both kinds
//!   at once, every row entry paying a headland turn, a multiplier trading their metres) and gap;
//! - `rows`: above 300 tasks in a corridor model, the construction by rows: bands of inter-rows
//!   per vehicle worked in near sweeps and paired-traversal loops, UGVs first, quadrotors on the
//!   rest;
//! - `lns`: above 300 tasks, ruin and recreate against a makespan target, started from the
//!   construction by rows (the classic search when the model has no corridors or a repair pins
//!   passes). Measured on the 2000 x 100 bench (shared 2-core machine, CPU budget 0.85 s): from
//!   the classic search 280.5 s, from the rows 255.9 s; bound 182.3 -> 200.1 s with the row
//!   cover; gap 0.54 -> 0.28 (target 0.15 not reached: see `bound/rows.rs` for what the bound
//!   cannot see);
//! - [`energy`]: per-kind energy model (quadrotor thrust, UGV traction on the slope, fixed-wing
//!   cruise), used by [`allocate_with`] and [`repair`] through [`EnergyInput`];
//! - [`export`] / [`ortools`]: the instance as JSON, `tools/ortools_alloc.py`, OR-Tools' routes
//!   re-evaluated with our model, and our plan as OR-Tools' hint;
//! - [`realloc`]: re-allocation of the remaining work after progress and vehicles going offline;
//!   [`repair`] pins each vehicle's pass in hand, position and energy, searches within a time
//!   budget and says when the greedy fallback placed passes;
//! - [`plan`]: the result (routes, legs with times and directions, unassigned tasks and why);
//! - [`mod@bench`]: the allocation benchmarks (17 passes / 4 vehicles; 2000 tasks / 100 vehicles).
//!
//! Integration: build one [`Task`] per pass (inter-row index, entry and exit from the map's row
//! ends, requirement from [`requirement_from_slopes`] and the work kind), one [`Vehicle`] per
//! agent (current position, remaining endurance from the battery state), a [`HeadlandCost`] from
//! the inter-row centre lines, then call [`allocate`] once for the allocation phase, and
//! [`reallocate`] whenever an agent goes offline (or comes back: pass it as online with an empty
//! route) with the tasks done and the last progress of the tasks in hand. Both are deterministic
//! for a given [`AllocConfig::seed`]. [`Plan::unassigned`] must be shown in the status and in the
//! report; `lower_bound_s` and `gap` go to `report.json`.

pub mod bench;
pub mod bound;
pub mod config;
pub mod cost;
pub mod energy;
pub mod error;
pub mod exact;
pub mod export;
mod exported_energy;
mod lns;
pub mod model;
pub mod ortools;
pub mod plan;
mod problem;
pub mod realloc;
mod rows;
mod solution;
pub mod solve;

pub use bound::{LowerBound, lower_bound};
pub use cost::{
    CostClass, HeadlandCost, InterRowLine, Stop, StraightLine, TravelCost, u_turn_length,
};
pub use energy::{EnergyInput, FixedWingEnergy, FleetEnergy, QuadrotorEnergy, UgvEnergy};
pub use error::AllocError;
pub use exact::solve_exact;
pub use export::{Evaluation, ExportedInstance, ForeignRoute, evaluate_routes, export_instance};
pub use model::{
    Direction, PassDirection, Point, Requirement, Task, Vehicle, VehicleKind, WorkKind, eligible,
    requirement_from_slopes,
};
pub use plan::{Leg, Plan, Route, UnassignedReason, UnassignedTask};
pub use realloc::{
    Progress, ReallocRequest, Reallocation, Repair, RepairRequest, VehicleState, reallocate, repair,
};
pub use solve::{
    AllocConfig, Clock, Effort, SearchTrace, SolveOptions, Strategy, TimeBudget, allocate,
    allocate_traced, allocate_with,
};
