//! OR-Tools comparison for the benchmarks (the only module that starts a process): writes the
//! exported instance, runs `tools/ortools_alloc.py` (embedded, fed to `python3 -` on standard
//! input) at the given time limits, and re-evaluates each solution's routes with our cost model
//! ([`crate::export::evaluate_routes`]), so the makespan reported beside ours is the one our
//! model gives OR-Tools' routes. When python3 or the `ortools` package is missing the report
//! says so; it never carries a made-up number.
//!
//! [`run_ortools_with`] also passes our plan as a hint ([`OrToolsOptions::hint`]): each limit is
//! then solved twice, from scratch and from our routes (`SolveFromAssignmentWithParameters`), so
//! the 1 s comparison does not only measure OR-Tools' first-solution heuristic.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::cost::HeadlandCost;
use crate::export::{ExportedInstance, ForeignLeg, ForeignRoute, evaluate_routes};
use crate::plan::Plan;

/// The solver script (also at `coordinator/alloc/tools/ortools_alloc.py`).
pub const SCRIPT: &str = include_str!("../tools/ortools_alloc.py");

/// How the script models and starts the problem (its command-line options).
#[derive(Debug, Clone, Default)]
pub struct OrToolsOptions<'a> {
    /// Also solve each limit from these routes.
    pub hint: Option<&'a Plan>,
    /// `"pair"` (a node per pass and direction, the two in a disjunction: the exact model) or
    /// `"single"` (a node per pass at its cheaper directions, re-directed exactly per route
    /// afterwards); `None` = the script's default, `"pair"`.
    pub model: Option<String>,
    /// The first-solution strategy (an OR-Tools `FirstSolutionStrategy` name).
    pub first_solution: Option<String>,
    /// A route-time ceiling, s (a restriction: any solution found is one of the instance), so
    /// that the first solution spreads the passes over the vehicles.
    pub horizon_s: Option<f64>,
    /// Make every pass optional at this penalty, s (a first solution then always exists; one
    /// that still drops passes is reported as "incomplete", never as a makespan).
    pub drop_penalty_s: Option<f64>,
}

/// One OR-Tools solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrToolsRun {
    pub time_limit_s: f64,
    /// Started from our plan's routes.
    #[serde(default)]
    pub hinted: bool,
    /// The script's model ("pair" or "single") and first-solution strategy.
    #[serde(default)]
    pub model: Option<String>,
    #[serde(default)]
    pub first_solution: Option<String>,
    /// Time OR-Tools took to close the model before the search, s (outside the limit).
    #[serde(default)]
    pub close_s: Option<f64>,
    /// Passes the solution leaves out (at their penalty), when they are optional.
    #[serde(default)]
    pub dropped: Option<usize>,
    /// "solution", "incomplete" (some passes dropped at their penalty) or why not (for
    /// example "no_solution": none found within the limit).
    pub status: String,
    /// Wall time of the solve, s (as the script measured it).
    pub solve_wall_s: Option<f64>,
    /// OR-Tools' own makespan (its integer milliseconds).
    pub reported_makespan_s: Option<f64>,
    /// The makespan our cost model gives its routes.
    pub makespan_s: Option<f64>,
    /// Whether its routes are a feasible plan under our model (and what is wrong if not).
    pub feasible: Option<bool>,
    #[serde(default)]
    pub problems: Vec<String>,
}

/// The comparison in the bench output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrToolsReport {
    /// "ok", "not_requested", "python3_missing", "ortools_missing", "failed", ...
    pub status: String,
    #[serde(default)]
    pub detail: Option<String>,
    #[serde(default)]
    pub version: Option<String>,
    /// Largest difference between the script's rebuilt travel times and ours, s.
    #[serde(default)]
    pub matrix_max_abs_err_s: Option<f64>,
    /// Time the script took to build its matrices, s (not in the limits).
    #[serde(default)]
    pub build_s: Option<f64>,
    #[serde(default)]
    pub runs: Vec<OrToolsRun>,
}

impl OrToolsReport {
    pub fn not_requested() -> Self {
        Self::status("not_requested", None)
    }
    fn status(s: &str, detail: Option<String>) -> Self {
        Self {
            status: s.into(),
            detail,
            version: None,
            matrix_max_abs_err_s: None,
            build_s: None,
            runs: Vec::new(),
        }
    }
}

#[derive(Deserialize)]
struct ScriptOut {
    status: String,
    #[serde(default)]
    detail: Option<String>,
    #[serde(default)]
    ortools_version: Option<String>,
    #[serde(default)]
    matrix_max_abs_err_s: Option<f64>,
    #[serde(default)]
    build_s: Option<f64>,
    #[serde(default)]
    runs: Vec<ScriptRun>,
}

#[derive(Deserialize)]
struct ScriptRun {
    time_limit_s: f64,
    status: String,
    #[serde(default)]
    hinted: bool,
    #[serde(default)]
    model: Option<String>,
    #[serde(default)]
    first_solution: Option<String>,
    #[serde(default)]
    close_s: Option<f64>,
    #[serde(default)]
    dropped: Option<usize>,
    #[serde(default)]
    solve_wall_s: Option<f64>,
    #[serde(default)]
    reported_makespan_s: Option<f64>,
    #[serde(default)]
    routes: Vec<ForeignRoute>,
}

/// Solve `inst` (already written to `json_path`) with OR-Tools at each of `limits` seconds.
pub fn run_ortools(inst: &ExportedInstance, json_path: &Path, limits: &[f64]) -> OrToolsReport {
    run_ortools_with(inst, json_path, limits, &OrToolsOptions::default())
}

/// A plan's routes in the exported form (task ids and directions per vehicle).
pub fn plan_routes(plan: &Plan) -> Vec<ForeignRoute> {
    plan.routes
        .iter()
        .map(|r| ForeignRoute {
            vehicle_id: r.vehicle_id.clone(),
            legs: r
                .legs
                .iter()
                .map(|l| ForeignLeg {
                    task_id: l.task_id.clone(),
                    direction: l.direction,
                })
                .collect(),
        })
        .collect()
}

#[derive(Serialize)]
struct HintFile {
    routes: Vec<ForeignRoute>,
}

/// [`run_ortools`] with the script's options; the hint is written beside `json_path`.
pub fn run_ortools_with(
    inst: &ExportedInstance,
    json_path: &Path,
    limits: &[f64],
    opts: &OrToolsOptions<'_>,
) -> OrToolsReport {
    let mut cmd = Command::new("python3");
    cmd.arg("-").arg(json_path).arg("--limits");
    for l in limits {
        cmd.arg(format!("{l}"));
    }
    let hint_path = json_path.with_extension("hint.json");
    if let Some(plan) = opts.hint {
        let text = match serde_json::to_string(&HintFile {
            routes: plan_routes(plan),
        }) {
            Ok(t) => t,
            Err(e) => return OrToolsReport::status("failed", Some(format!("hint: {e}"))),
        };
        if let Err(e) = std::fs::write(&hint_path, text) {
            return OrToolsReport::status("failed", Some(format!("writing the hint: {e}")));
        }
        cmd.arg("--hint").arg(&hint_path);
    }
    if let Some(m) = &opts.model {
        cmd.arg("--model").arg(m);
    }
    if let Some(f) = &opts.first_solution {
        cmd.arg("--first-solution").arg(f);
    }
    if let Some(h) = opts.horizon_s {
        cmd.arg("--horizon").arg(format!("{h}"));
    }
    if let Some(d) = opts.drop_penalty_s {
        cmd.arg("--drop-penalty").arg(format!("{d}"));
    }
    let report = run_script(cmd, inst);
    if opts.hint.is_some() {
        let _ = std::fs::remove_file(&hint_path);
    }
    report
}

/// Run the script and re-evaluate its routes.
fn run_script(mut cmd: Command, inst: &ExportedInstance) -> OrToolsReport {
    let child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return OrToolsReport::status("python3_missing", Some(e.to_string())),
    };
    if let Some(mut stdin) = child.stdin.take()
        && let Err(e) = stdin.write_all(SCRIPT.as_bytes())
    {
        return OrToolsReport::status("failed", Some(format!("writing the script: {e}")));
    }
    let out = match child.wait_with_output() {
        Ok(o) => o,
        Err(e) => return OrToolsReport::status("failed", Some(e.to_string())),
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let parsed: ScriptOut = match text.lines().last().map(serde_json::from_str) {
        Some(Ok(p)) => p,
        _ => {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: String = err.lines().rev().take(3).collect::<Vec<_>>().join(" | ");
            return OrToolsReport::status("failed", Some(format!("{}: {tail}", out.status)));
        }
    };
    if parsed.status != "ok" {
        return OrToolsReport::status(&parsed.status, parsed.detail);
    }
    // Energy, when the instance has it, is checked by the script's energy dimension; our
    // re-evaluation checks time, capability and directions.
    let cost: &HeadlandCost = &inst.cost.headland;
    let runs = parsed
        .runs
        .into_iter()
        .map(|r| {
            let mut run = OrToolsRun {
                time_limit_s: r.time_limit_s,
                hinted: r.hinted,
                model: r.model,
                first_solution: r.first_solution,
                close_s: r.close_s,
                dropped: r.dropped,
                status: r.status,
                solve_wall_s: r.solve_wall_s,
                reported_makespan_s: r.reported_makespan_s,
                makespan_s: None,
                feasible: None,
                problems: Vec::new(),
            };
            if run.status == "solution" || run.status == "incomplete" {
                match evaluate_routes(
                    &inst.tasks,
                    &inst.vehicles,
                    cost,
                    inst.return_to_start,
                    None,
                    &r.routes,
                ) {
                    Ok(ev) => {
                        run.makespan_s = Some(ev.makespan_s);
                        run.feasible = Some(ev.feasible);
                        run.problems = ev.problems;
                    }
                    Err(e) => run.problems = vec![e.to_string()],
                }
            }
            run
        })
        .collect();
    OrToolsReport {
        status: "ok".into(),
        detail: None,
        version: parsed.ortools_version,
        matrix_max_abs_err_s: parsed.matrix_max_abs_err_s,
        build_s: parsed.build_s,
        runs,
    }
}
