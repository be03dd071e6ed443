//! OR-Tools comparison for the benchmarks (the only module that starts a process): writes the
//! exported instance, runs `tools/ortools_alloc.py` (embedded, fed to `python3 -` on standard
//! input) at the given time limits, and re-evaluates each solution's routes with our cost model
//! ([`crate::export::evaluate_routes`]), so the makespan reported beside ours is the one our
//! model gives OR-Tools' routes. When python3 or the `ortools` package is missing the report
//! says so; it never carries a made-up number.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::cost::HeadlandCost;
use crate::export::{ExportedInstance, ForeignRoute, evaluate_routes};

/// The solver script (also at `coordinator/alloc/tools/ortools_alloc.py`).
pub const SCRIPT: &str = include_str!("../tools/ortools_alloc.py");

/// One OR-Tools solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrToolsRun {
    pub time_limit_s: f64,
    /// "solution" or why not (for example "no_solution": none found within the limit).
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
    solve_wall_s: Option<f64>,
    #[serde(default)]
    reported_makespan_s: Option<f64>,
    #[serde(default)]
    routes: Vec<ForeignRoute>,
}

/// Solve `inst` (already written to `json_path`) with OR-Tools at each of `limits` seconds.
pub fn run_ortools(inst: &ExportedInstance, json_path: &Path, limits: &[f64]) -> OrToolsReport {
    let mut cmd = Command::new("python3");
    cmd.arg("-").arg(json_path).arg("--limits");
    for l in limits {
        cmd.arg(format!("{l}"));
    }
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
                status: r.status,
                solve_wall_s: r.solve_wall_s,
                reported_makespan_s: r.reported_makespan_s,
                makespan_s: None,
                feasible: None,
                problems: Vec::new(),
            };
            if run.status == "solution" {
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
