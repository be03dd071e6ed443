//! The allocation's settings: how hard the search tries and which search runs. Time never
//! enters: the search is bounded by counts, so it is deterministic for a given seed.

use serde::{Deserialize, Serialize};

/// How hard the search tries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effort {
    /// Chosen from the instance size: many restarts and perturbations for tens of tasks, a single
    /// constructive run plus local search for thousands.
    Auto,
    /// `restarts` constructive runs (different orders), each followed by `perturbations`
    /// ruin-and-recreate rounds.
    Fixed { restarts: u32, perturbations: u32 },
}

/// Allocation settings. Time never enters: the search is bounded by counts, so it is
/// deterministic for a given seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AllocConfig {
    pub seed: u64,
    /// Routes end back at the vehicle's start (it must get home within its endurance).
    pub return_to_start: bool,
    pub effort: Effort,
    /// Cap on travel-time evaluations of the whole search.
    pub max_evaluations: u64,
    /// Compute the lower bound and the gap into the plan.
    pub compute_bound: bool,
    /// Which search runs.
    #[serde(default)]
    pub strategy: Strategy,
}

/// The search used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// The classic search up to 300 tasks, the target-driven ruin and recreate
    /// ([`crate::lns`]) above.
    #[default]
    Auto,
    /// Construction plus local search on the critical route (restarts on small instances).
    Classic,
    /// Target-driven ruin and recreate, whatever the size.
    Lns,
}

impl Default for AllocConfig {
    fn default() -> Self {
        Self {
            seed: 0x5EED_0A11,
            return_to_start: true,
            effort: Effort::Auto,
            max_evaluations: 400_000_000,
            compute_bound: true,
            strategy: Strategy::Auto,
        }
    }
}
