//! The allocation heuristic (makespan first, then total distance):
//! - construction: greedy insertion as a sequential single-item auction: each pass, in
//!   most-constrained-then-longest order, goes to the capable vehicle whose bid (its completion time
//!   after the cheapest feasible insertion, any position and direction) keeps the makespan lowest,
//!   ties broken by the added distance; on large instances only the 20 vehicles nearest to the
//!   pass bid first;
//! - local search on the critical (latest) route: intra-route direction choice (an exact
//!   two-state programme for the order), or-opt and 2-opt (O(1) per candidate); relocation of
//!   blocks of up to 8 consecutive passes to another route; 2-opt* tail exchange; swap; accepted
//!   when the larger of the two routes' times falls below the current makespan;
//! - then relocations that cut the total distance without raising either route above its former
//!   maximum;
//! - small instances: several restarts (different orders) with seeded ruin-and-recreate
//!   perturbations and threshold acceptance;
//! - large instances (above 300 tasks): the construction by rows (`rows.rs`) when the
//!   model has corridors and nothing is pinned, else the classic construction and local search
//!   above, then the target-driven ruin and recreate (`lns.rs`).
//!
//! Deterministic: the only randomness is a ChaCha8 generator seeded from the config, and the
//! effort is bounded by counts of travel-time evaluations, never by the clock (unless the
//! caller passes a [`TimeBudget`] on its own clock).
//!
//! Submodules: `search` (the classic construction, intra-route moves, distance relocations,
//! restarts) and `critical` (moves off the critical route).

mod critical;
mod search;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::bound;
pub use crate::config::{AllocConfig, Effort, Strategy};
use crate::cost::TravelCost;
use crate::energy::EnergyInput;
use crate::error::AllocError;
use crate::lns::{Lns, LnsStats, StopRule};
use crate::model::{Task, Vehicle, validate};
use crate::plan::{Plan, UnassignedReason, UnassignedTask};
use crate::problem::Problem;
use crate::rows::RowField;
pub(crate) use crate::solution::{Sol, better, nearest_bidders};
use search::{Candidates, classic_search, polish};

/// A clock the caller provides (the library never reads the wall clock itself): seconds since
/// any fixed origin, non-decreasing.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// A search time budget, measured on the caller's clock from the call's start.
#[derive(Clone, Copy)]
pub struct TimeBudget<'a> {
    pub clock: &'a dyn Clock,
    pub limit_s: f64,
}

/// Optional inputs of [`allocate_with`] (and [`crate::repair`]).
#[derive(Clone, Copy, Default)]
pub struct SolveOptions<'a> {
    /// Plan with this energy model: each route must fit in its vehicle's remaining energy.
    pub energy: Option<&'a EnergyInput>,
    /// Stop the search when this budget is spent (it also stops at
    /// [`AllocConfig::max_evaluations`]); the result then depends on the machine's speed.
    pub budget: Option<TimeBudget<'a>>,
}

/// What stops a search: an evaluation count and, optionally, a deadline on the caller's clock.
pub(crate) struct Limits<'a> {
    pub max_evals: u64,
    pub deadline: Option<(&'a dyn Clock, f64)>,
}

impl<'a> Limits<'a> {
    pub fn new(p: &Problem<'_>, max_evals: u64, budget: Option<TimeBudget<'a>>) -> Self {
        Self {
            max_evals: p.evals.get().saturating_add(max_evals),
            deadline: budget.map(|b| (b.clock, b.clock.now_s() + b.limit_s.max(0.0))),
        }
    }
    pub fn expired(&self) -> bool {
        self.deadline.is_some_and(|(c, end)| c.now_s() >= end)
    }
}

impl StopRule for Limits<'_> {
    fn stop(&self, p: &Problem<'_>) -> bool {
        p.evals.get() >= self.max_evals || self.expired()
    }
}

/// Allocate `tasks` to `vehicles`, minimising the makespan, then the total distance, under
/// capabilities, requirements and endurance. Tasks that cannot be assigned are listed in
/// [`Plan::unassigned`] with the reason. Deterministic for a given [`AllocConfig::seed`].
pub fn allocate(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
) -> Result<Plan, AllocError> {
    allocate_with(tasks, vehicles, cost, cfg, &SolveOptions::default())
}

/// [`allocate`] with an energy model and/or a time budget.
pub fn allocate_with(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
    opts: &SolveOptions<'_>,
) -> Result<Plan, AllocError> {
    allocate_traced(tasks, vehicles, cost, cfg, opts).map(|x| x.0)
}

/// Figures of the large-instance search (for the benchmarks).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SearchTrace {
    /// Makespan after the construction, s.
    pub construct_makespan_s: f64,
    /// Ruin-and-recreate iterations, accepted ones, and new bests among them.
    pub iterations: u64,
    pub accepted: u64,
    pub improvements: u64,
}

/// [`allocate_with`], also returning the large-instance search's figures (`None` for the
/// classic search).
pub fn allocate_traced(
    tasks: &[Task],
    vehicles: &[Vehicle],
    cost: &dyn TravelCost,
    cfg: &AllocConfig,
    opts: &SolveOptions<'_>,
) -> Result<(Plan, Option<SearchTrace>), AllocError> {
    validate(tasks, vehicles)?;
    cost.check(tasks)?;
    let all: Vec<usize> = (0..tasks.len()).collect();
    let (p, pre) = Problem::new_with_energy(
        tasks,
        vehicles,
        cost,
        cfg.return_to_start,
        &all,
        opts.energy,
    )?;
    let init = Sol::empty(&p);
    let limits = Limits::new(&p, effort_cap(&p, cfg), opts.budget);
    let out = search(&p, init, cfg, Some(tasks), &limits);
    let trace = out.stats.map(|s| SearchTrace {
        construct_makespan_s: s.construct_makespan,
        iterations: s.iterations,
        accepted: s.accepted,
        improvements: s.improvements,
    });
    Ok((finish(&p, tasks, out.sol, pre, cfg, out.bound), trace))
}

/// The evaluation cap of a search.
pub(crate) fn effort_cap(p: &Problem<'_>, cfg: &AllocConfig) -> u64 {
    match cfg.effort {
        Effort::Auto if p.n() > LARGE => cfg.max_evaluations.min(AUTO_LARGE_EVALS),
        _ => cfg.max_evaluations,
    }
}

pub(crate) fn finish(
    p: &Problem<'_>,
    tasks: &[Task],
    sol: Sol,
    mut unassigned: Vec<UnassignedTask>,
    cfg: &AllocConfig,
    known_bound: Option<f64>,
) -> Plan {
    for &t in &sol.unassigned {
        unassigned.push(UnassignedTask {
            task_id: tasks[p.tasks[t as usize].orig].id.clone(),
            reason: UnassignedReason::FleetCapacityExhausted,
        });
    }
    let evals = p.evals.get();
    let mut plan = p.to_plan(tasks, &sol.routes, unassigned, evals);
    if cfg.compute_bound {
        let lb = match known_bound {
            Some(lb) if sol.unassigned.is_empty() => lb,
            _ => {
                let assigned: Vec<u32> = sol.routes.iter().flatten().map(|&(t, _)| t).collect();
                bound::bound_for(p, &assigned).value_s
            }
        };
        plan.lower_bound_s = Some(lb);
        plan.gap = (lb > 0.0).then(|| (plan.makespan_s - lb) / lb);
    }
    plan
}

/// Evaluation budget of `Effort::Auto` on large instances: the start (by rows, or the classic
/// search), then ruin and recreate (about 1 s of one free core in all on the 2000 x 100 bench,
/// so that the bench's 0.85 s CPU budget, not this cap, ends its search: 262.6 s at 24 M).
const AUTO_LARGE_EVALS: u64 = 48_000_000;
/// Of each round of the large search, the share of the time budget left to the classic local
/// search.
const FINAL_POLISH_SHARE: f64 = 0.15;
/// Rounds of LNS then classic search (measured over 4 seeds at 0.85 s: one round 254.2 s,
/// two 255.2 s, none 255.9 s).
const POLISH_ROUNDS: usize = 1;
/// Of the large search, the classic local search that polishes the construction by rows.
const POLISH_EVALS: u64 = 8_000_000;
/// Of which the classic construction and local search, when they start the large search.
const CLASSIC_START_EVALS: u64 = 12_000_000;

/// Longest block of consecutive passes moved between routes at once.
const MAX_BLOCK: usize = 8;

/// Above this many tasks the search uses candidate lists (nearest bidders, neighbour owners).
const LARGE: usize = 300;

/// A search's result: the solution, the lower bound when the search computed it (for all the
/// tasks), and the large-instance search's figures.
pub(crate) struct SearchOut {
    pub sol: Sol,
    pub bound: Option<f64>,
    pub stats: Option<LnsStats>,
    /// The time budget ran out with tasks unplaced, and the greedy completion placed them.
    pub fallback_used: bool,
}

/// The greedy repair: each unplaced task appended to the capable vehicle that would finish it
/// earliest within its endurance and energy (no search, `O(tasks × vehicles)`). Returns whether
/// it placed any.
pub(crate) fn greedy_complete(p: &Problem<'_>, s: &mut Sol) -> bool {
    let mut left = Vec::new();
    let mut any = false;
    for t in std::mem::take(&mut s.unassigned) {
        let mut best: Option<(f64, usize, bool)> = None;
        for &v in &p.tasks[t as usize].eligible {
            let v = v as usize;
            let end = s.routes[v].len().max(s.pinned[v]);
            if let Some((_, r, nt)) = p.best_insert(v, &s.routes[v], s.time[v], end, t)
                && best.is_none_or(|b| nt < b.0)
            {
                best = Some((nt, v, r));
            }
        }
        match best {
            Some((_, v, r)) => {
                s.routes[v].push((t, r));
                s.refresh(p, v);
                any = true;
            }
            None => left.push(t),
        }
    }
    s.unassigned = left;
    any
}

/// Run the whole search from `init` (which may already hold pinned visits and a warm start:
/// its `unassigned` tasks are inserted first). `tasks` (the caller's slice) enables the
/// neighbour lists on large instances.
pub(crate) fn search(
    p: &Problem<'_>,
    init: Sol,
    cfg: &AllocConfig,
    tasks: Option<&[Task]>,
    limits: &Limits<'_>,
) -> SearchOut {
    let large = match cfg.strategy {
        Strategy::Auto => p.n() > LARGE,
        Strategy::Classic => false,
        Strategy::Lns => true,
    };
    match tasks {
        Some(ts) if large => large_search(p, init, cfg, ts, limits),
        _ => {
            let mut sol = classic_search(p, init, cfg, tasks, limits);
            let fallback_used = limits.expired() && greedy_complete(p, &mut sol);
            SearchOut {
                sol,
                bound: None,
                stats: None,
                fallback_used,
            }
        }
    }
}

/// The large-instance search: the start (by rows, else the classic search), ruin and recreate
/// for most of the budget, then the classic critical-route search.
fn large_search(
    p: &Problem<'_>,
    init: Sol,
    cfg: &AllocConfig,
    ts: &[Task],
    limits: &Limits<'_>,
) -> SearchOut {
    let tasks = Some(ts);
    let all: Vec<u32> = (0..p.n() as u32).collect();
    let lb = bound::bound_for(p, &all).value_s;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut lns = Lns::new(p, ts);
    let cands = Candidates::new(p, ts);
    let mut s = init;
    for v in 0..p.m() {
        s.refresh(p, v);
    }
    // Start from the construction by rows when the model has corridors and nothing is
    // pinned (measured on the 2000 x 100 bench: see `crate::rows`), else from the
    // classic construction and local search (299 s after it on the bench, against
    // 413 s from the LNS's own far-first construction); then ruin and recreate with
    // what is left.
    let fresh = s.routes.iter().all(Vec::is_empty);
    let field = p
        .cost
        .corridors()
        .filter(|_| fresh)
        .and_then(|lines| RowField::new(p, lines));
    s = match field {
        Some(f) => {
            let mut s = f.construct();
            let lim = Limits {
                max_evals: p
                    .evals
                    .get()
                    .saturating_add(POLISH_EVALS)
                    .min(limits.max_evals),
                deadline: limits.deadline,
            };
            polish(p, &mut s, &cands, &lim);
            s
        }
        None => {
            let lim = Limits {
                max_evals: p
                    .evals
                    .get()
                    .saturating_add(CLASSIC_START_EVALS)
                    .min(limits.max_evals),
                deadline: limits.deadline,
            };
            classic_search(p, s, cfg, tasks, &lim)
        }
    };
    // Whatever the classic search could not place is inserted by the LNS construction
    // (cheap insertion, no search: the greedy repair when the budget cut the start).
    let cut = limits.expired() && !s.unassigned.is_empty();
    lns.construct(&mut s, lb * 1.05, &mut rng);
    let mut stats = LnsStats {
        construct_makespan: s.makespan(),
        ..Default::default()
    };
    // The LNS and the classic critical-route search take turns: the latter's block
    // relocation moves a whole row between routes, which the LNS can only do pass by
    // pass. Each round leaves a share of what is left to the classic search.
    let mut sol = s;
    for round in 0..POLISH_ROUNDS {
        let left = POLISH_ROUNDS - round;
        let lns_limits = Limits {
            max_evals: p
                .evals
                .get()
                .saturating_add(limits.max_evals.saturating_sub(p.evals.get()) / left as u64),
            deadline: limits.deadline.map(|(c, end)| {
                let now = c.now_s();
                (
                    c,
                    now + (end - now) / left as f64 * (1.0 - FINAL_POLISH_SHARE),
                )
            }),
        };
        sol = lns.improve(sol, lb, &mut rng, &lns_limits, &mut stats);
        let polish_limits = Limits {
            max_evals: p
                .evals
                .get()
                .saturating_add(limits.max_evals.saturating_sub(p.evals.get()) / left as u64),
            deadline: limits.deadline.map(|(c, end)| {
                let now = c.now_s();
                (c, now + (end - now) / left as f64)
            }),
        };
        polish(p, &mut sol, &cands, &polish_limits);
        if limits.expired() {
            break;
        }
    }
    let fallback_used = cut || (limits.expired() && greedy_complete(p, &mut sol));
    SearchOut {
        sol,
        bound: Some(lb),
        stats: Some(stats),
        fallback_used,
    }
}
