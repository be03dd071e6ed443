//! Seeded runs of one planner variant on the U-turn problem, traced at fixed time marks.

use std::time::{Duration, Instant};

use serde::Serialize;

use super::{OmplAnchor, Stats, TargetCheck, ms, stats, vineyard_uturn_world};
use crate::rrt_star::{PlannerMode, RrtConfig, RrtStar};

/// The time marks every run is read at (ms).
pub const MARKS_MS: [f64; 3] = [10.0, 100.0, 1000.0];

/// One seeded run.
#[derive(Debug, Clone, Serialize)]
pub struct RunTrace {
    /// Seed.
    pub seed: u64,
    /// Time to the first solution, planner construction included (ms); `None`: unsolved.
    pub first_solution_ms: Option<f64>,
    /// Length of the first solution (m).
    pub first_length_m: Option<f64>,
    /// Best length at each of [`PlannerFigures::marks`] (`None`: unsolved then).
    pub length_at_m: Vec<Option<f64>>,
    /// Best cost at each mark (length plus reverse and cusp charges).
    pub cost_at: Vec<Option<f64>>,
    /// The final best path after the shortcut post-step (m).
    pub shortcut_length_m: Option<f64>,
    /// Time the shortcut post-step took (ms).
    pub shortcut_ms: Option<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Tree nodes at the end.
    pub nodes: usize,
    /// Footprint placements tested.
    pub collision_checks: u64,
    /// Planning time of the run (ms).
    pub run_ms: f64,
}

/// All runs at one time mark.
#[derive(Debug, Clone, Serialize)]
pub struct MarkFigures {
    /// The mark (ms after the run started).
    pub at_ms: f64,
    /// Runs with a solution by then.
    pub solved: usize,
    /// `solved / runs`.
    pub share_solved: f64,
    /// Best length over **all** runs, an unsolved run counting as infinitely long: a percentile
    /// that falls on an unsolved run is null.
    pub length_m: Option<Stats>,
    /// The same for the cost.
    pub cost: Option<Stats>,
}

/// Figures for one planner variant.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerFigures {
    /// Variant.
    pub mode: String,
    /// Seeded runs.
    pub runs: usize,
    /// Runs that found a solution within the time limit.
    pub solved: usize,
    /// `solved / runs`.
    pub share_solved: f64,
    /// Time to the first solution over all runs (unsolved = infinite), construction included.
    pub first_solution_ms: Option<Stats>,
    /// Length of the first solution, solved runs (m).
    pub first_length_m: Option<Stats>,
    /// Every run read at 10, 100 and 1000 ms (marks past the time limit are left out).
    pub marks: Vec<MarkFigures>,
    /// The final best path after the shortcut post-step, all runs (unsolved = infinite) (m).
    pub shortcut_length_m: Option<Stats>,
    /// Time of the shortcut post-step, solved runs (ms).
    pub shortcut_ms: Option<Stats>,
    /// Tree nodes per second of planning (median over runs).
    pub nodes_per_s: f64,
    /// Footprint placements tested per second of planning (median over runs).
    pub collision_checks_per_s: f64,
    /// Iterations per second (median over runs).
    pub iterations_per_s: f64,
    /// Iterations to the first solution, solved runs (machine-independent).
    pub first_solution_iterations: Option<Stats>,
    /// Time limit per run (ms).
    pub time_limit_ms: f64,
    /// Goal tolerance (m); the kinematic mode joins the goal exactly.
    pub goal_tolerance_m: f64,
    /// Every run.
    pub runs_detail: Vec<RunTrace>,
}

impl PlannerFigures {
    /// The figures at mark `at_ms`.
    pub fn mark(&self, at_ms: f64) -> Option<&MarkFigures> {
        self.marks.iter().find(|m| (m.at_ms - at_ms).abs() < 1e-9)
    }
}

fn run_once(
    mode: PlannerMode,
    rrt: &RrtConfig,
    seed: u64,
    limit: Duration,
    marks: &[f64],
) -> RunTrace {
    let (world, start, goal) = vineyard_uturn_world();
    let t0 = Instant::now();
    let mut trace = RunTrace {
        seed,
        first_solution_ms: None,
        first_length_m: None,
        length_at_m: vec![None; marks.len()],
        cost_at: vec![None; marks.len()],
        shortcut_length_m: None,
        shortcut_ms: None,
        iterations: 0,
        nodes: 0,
        collision_checks: 0,
        run_ms: 0.0,
    };
    let Ok(mut t) = RrtStar::new(&world, mode, rrt.clone(), start, goal, seed) else {
        return trace;
    };
    let mut next_mark = 0;
    loop {
        let unsolved = trace.first_solution_ms.is_none();
        t.run_until(4, |t| unsolved && t.best_cost().is_some());
        let el = t0.elapsed();
        if trace.first_solution_ms.is_none()
            && let Some(p) = t.best_path()
        {
            trace.first_solution_ms = Some(ms(el));
            trace.first_length_m = Some(p.length);
        }
        while next_mark < marks.len() && ms(el) >= marks[next_mark] {
            let best = t.best_path();
            trace.length_at_m[next_mark] = best.as_ref().map(|p| p.length);
            trace.cost_at[next_mark] = best.as_ref().map(|p| p.cost);
            next_mark += 1;
        }
        if el >= limit {
            break;
        }
    }
    trace.run_ms = ms(t0.elapsed());
    if let Some(p) = t.best_path() {
        let s0 = Instant::now();
        let s = t.shortcut(&p);
        trace.shortcut_ms = Some(ms(s0.elapsed()));
        trace.shortcut_length_m = Some(s.length);
    }
    trace.iterations = t.iterations();
    trace.nodes = t.node_count();
    trace.collision_checks = t.counters().collision_checks;
    trace
}

fn or_inf(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::INFINITY)
}

/// Runs `cfg.runs` seeded runs of one variant.
pub fn bench_variant(
    name: &str,
    mode: PlannerMode,
    rrt: &RrtConfig,
    cfg: &super::BenchConfig,
) -> PlannerFigures {
    let limit_ms = ms(cfg.time_limit);
    let mut marks: Vec<f64> = MARKS_MS
        .iter()
        .copied()
        .filter(|&m| m <= limit_ms + 1e-9)
        .collect();
    if marks.is_empty() {
        marks.push(limit_ms);
    }
    let runs: Vec<RunTrace> = (0..cfg.runs as u64)
        .map(|seed| run_once(mode, rrt, seed, cfg.time_limit, &marks))
        .collect();
    let n = runs.len().max(1) as f64;
    let solved = runs
        .iter()
        .filter(|r| r.first_solution_ms.is_some())
        .count();
    let col =
        |f: &dyn Fn(&RunTrace) -> Option<f64>| -> Vec<f64> { runs.iter().filter_map(f).collect() };
    let all = |f: &dyn Fn(&RunTrace) -> Option<f64>| -> Vec<f64> {
        runs.iter().map(|r| or_inf(f(r))).collect()
    };
    let per_s = |f: &dyn Fn(&RunTrace) -> f64| {
        stats(
            &runs
                .iter()
                .map(|r| f(r) / (r.run_ms.max(1e-3) / 1e3))
                .collect::<Vec<_>>(),
        )
        .map_or(0.0, |s| s.p50)
    };
    let mark_figs = marks
        .iter()
        .enumerate()
        .map(|(k, &at)| {
            let ok = runs.iter().filter(|r| r.length_at_m[k].is_some()).count();
            MarkFigures {
                at_ms: at,
                solved: ok,
                share_solved: ok as f64 / n,
                length_m: stats(&all(&|r| r.length_at_m[k])),
                cost: stats(&all(&|r| r.cost_at[k])),
            }
        })
        .collect();
    PlannerFigures {
        mode: name.into(),
        runs: runs.len(),
        solved,
        share_solved: solved as f64 / n,
        first_solution_ms: stats(&all(&|r| r.first_solution_ms)),
        first_length_m: stats(&col(&|r| r.first_length_m)),
        marks: mark_figs,
        shortcut_length_m: stats(&all(&|r| r.shortcut_length_m)),
        shortcut_ms: stats(&col(&|r| r.shortcut_ms)),
        nodes_per_s: per_s(&|r| r.nodes as f64),
        collision_checks_per_s: per_s(&|r| r.collision_checks as f64),
        iterations_per_s: per_s(&|r| r.iterations as f64),
        first_solution_iterations: None,
        time_limit_ms: limit_ms,
        goal_tolerance_m: rrt.goal_tolerance,
        runs_detail: runs,
    }
}

fn check(name: &str, value: Option<f64>, bound: Option<f64>) -> TargetCheck {
    let met = matches!((value, bound), (Some(v), Some(b)) if v <= b);
    TargetCheck {
        name: name.into(),
        value,
        bound,
        met,
    }
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// The targets on this run's figures (the OMPL comparisons only with the anchor).
pub fn targets(
    dubins: &PlannerFigures,
    rs: &PlannerFigures,
    ompl: Option<&OmplAnchor>,
) -> Vec<TargetCheck> {
    let p90 = finite(dubins.first_solution_ms.as_ref().map(|s| s.p90));
    let at = |f: &PlannerFigures, m: f64| {
        f.mark(m)
            .and_then(|m| finite(m.length_m.as_ref().map(|s| s.p50)))
    };
    let mut out = vec![
        check("Dubins: first solution p90 (ms)", p90, Some(20.0)),
        check(
            "Dubins: runs unsolved at 100 ms",
            dubins.mark(100.0).map(|m| (dubins.runs - m.solved) as f64),
            Some(0.0),
        ),
        check(
            "Dubins: length p50 after 100 ms (m)",
            at(dubins, 100.0),
            Some(34.0),
        ),
        check(
            "Dubins: length p50 after 1 s (m)",
            at(dubins, 1000.0),
            Some(33.3),
        ),
    ];
    if let Some(o) = ompl {
        let row = |space: &str, planner: &str| {
            o.spaces
                .iter()
                .find(|s| s.space == space)
                .and_then(|s| s.planners.iter().find(|r| r.planner == planner))
        };
        if let Some(r) = row("dubins", "RRTConnect") {
            out.push(check(
                "Dubins: first solution p90 vs OMPL RRTConnect p90 (ms)",
                p90,
                r.t1_p90_ms,
            ));
        }
        if let Some(b) = row("reeds_shepp", "BITstar") {
            let rs_t = rs.first_solution_ms.as_ref();
            out.push(check(
                "Reeds-Shepp: first solution p50 vs OMPL BIT* (ms)",
                finite(rs_t.map(|s| s.p50)),
                b.t1_med_ms,
            ));
            out.push(check(
                "Reeds-Shepp: first solution p90 vs OMPL BIT* (ms)",
                finite(rs_t.map(|s| s.p90)),
                b.t1_p90_ms,
            ));
            out.push(check(
                "Reeds-Shepp: runs unsolved vs OMPL BIT* unsolved",
                Some((rs.runs - rs.solved) as f64),
                Some((b.runs - b.solved) as f64),
            ));
        }
    }
    out
}
