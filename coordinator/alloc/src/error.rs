//! Errors of the allocation library.

use thiserror::Error;

/// Everything that can go wrong with the input; the library never panics on bad input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AllocError {
    #[error("task {id}: {reason}")]
    InvalidTask { id: String, reason: String },
    #[error("vehicle {id}: {reason}")]
    InvalidVehicle { id: String, reason: String },
    #[error("duplicate task id {0}")]
    DuplicateTaskId(String),
    #[error("duplicate vehicle id {0}")]
    DuplicateVehicleId(String),
    #[error("unknown task id {0}")]
    UnknownTask(String),
    #[error("unknown vehicle id {0}")]
    UnknownVehicle(String),
    #[error("invalid input: {0}")]
    InvalidInput(String),
    #[error(
        "instance too large for the exact solver: {tasks} tasks, {vehicles} vehicles (max {max_tasks} tasks, {max_vehicles} vehicles)"
    )]
    TooLarge {
        tasks: usize,
        vehicles: usize,
        max_tasks: usize,
        max_vehicles: usize,
    },
    #[error("the travel-cost model returned a negative or NaN time ({0})")]
    BadCost(f64),
}
