//! The OMPL anchor, a measuring instrument outside the repository (`vineyard_ompl_kin`, built
//! from /work/shared/anchors/vineyard_ompl_kin.cpp against Debian's libompl-dev): run in the same
//! benchmark after our planners, with the same run count and time limit, and its two tables
//! (Dubins and Reeds–Shepp state spaces) parsed.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use serde::Serialize;

/// One planner row of the anchor's table. OMPL's medians at 0.1 s and at T are over the runs
/// that had a solution then (`n`), as the anchor prints them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OmplRow {
    /// OMPL planner name.
    pub planner: String,
    /// Runs that solved within T in the stop-at-first-solution run.
    pub solved: usize,
    /// Runs.
    pub runs: usize,
    /// First solution time, median / p90 / max (ms; solve() only).
    pub t1_med_ms: Option<f64>,
    /// p90.
    pub t1_p90_ms: Option<f64>,
    /// max.
    pub t1_max_ms: Option<f64>,
    /// First solution length, median (m).
    pub cost1_med_m: Option<f64>,
    /// Best length after 100 ms, median over the `n_100ms` runs solved by then.
    pub cost_100ms_med_m: Option<f64>,
    /// Runs solved at 100 ms.
    pub n_100ms: usize,
    /// Best length after T, median over `n_t`.
    pub cost_t_med_m: Option<f64>,
    /// Runs solved at T.
    pub n_t: usize,
    /// After OMPL's PathSimplifier (0.1 s), median over `n_simplified`.
    pub simplified_med_m: Option<f64>,
    /// Runs simplified.
    pub n_simplified: usize,
}

/// One state space's table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OmplSpace {
    /// "dubins" or "reeds_shepp".
    pub space: String,
    /// Its rows.
    pub planners: Vec<OmplRow>,
}

/// The anchor's run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OmplAnchor {
    /// Command line.
    pub command: String,
    /// Wall time of the anchor run (s).
    pub wall_s: f64,
    /// Why it did not run or could not be read.
    pub error: Option<String>,
    /// The parsed tables.
    pub spaces: Vec<OmplSpace>,
    /// The anchor's own header lines (problem statement, hand-built reference).
    pub header: Vec<String>,
}

fn num(t: &str) -> Option<f64> {
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

fn frac(t: &str) -> Option<(usize, usize)> {
    let (a, b) = t.split_once('/')?;
    Some((a.parse().ok()?, b.parse().ok()?))
}

fn parse_row(line: &str) -> Option<OmplRow> {
    let cleaned: String = line
        .chars()
        .map(|c| if matches!(c, '(' | ')' | '|') { ' ' } else { c })
        .collect();
    let t: Vec<&str> = cleaned.split_whitespace().collect();
    if t.len() < 12 {
        return None;
    }
    let (solved, runs) = frac(t[1])?;
    let count = |s: &str| s.parse::<usize>().ok();
    Some(OmplRow {
        planner: t[0].to_string(),
        solved,
        runs,
        t1_med_ms: num(t[2]),
        t1_p90_ms: num(t[3]),
        t1_max_ms: num(t[4]),
        cost1_med_m: num(t[5]),
        cost_100ms_med_m: num(t[6]),
        n_100ms: count(t[7])?,
        cost_t_med_m: num(t[8]),
        n_t: count(t[9])?,
        simplified_med_m: num(t[10]),
        n_simplified: count(t[11])?,
    })
}

/// Parses the anchor's standard output.
pub fn parse_anchor_output(text: &str) -> (Vec<String>, Vec<OmplSpace>) {
    let mut header = Vec::new();
    let mut spaces: Vec<OmplSpace> = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if let Some(rest) = l.strip_prefix("== ") {
            let space = if rest.starts_with("Dubins") {
                "dubins"
            } else if rest.starts_with("ReedsShepp") {
                "reeds_shepp"
            } else {
                "other"
            };
            spaces.push(OmplSpace {
                space: space.into(),
                planners: Vec::new(),
            });
            continue;
        }
        match spaces.last_mut() {
            None if !l.is_empty() => header.push(l.to_string()),
            Some(s) if !l.starts_with("planner") => {
                if let Some(r) = parse_row(l) {
                    s.planners.push(r);
                }
            }
            _ => {}
        }
    }
    (header, spaces)
}

/// Runs the anchor binary at `path` (`path RUNS T both`) and parses what it prints.
pub fn run_anchor(path: &Path, runs: usize, limit: Duration) -> OmplAnchor {
    let secs = format!("{}", limit.as_secs_f64());
    let command = format!("{} {runs} {secs} both", path.display());
    let t0 = Instant::now();
    let out = Command::new(path)
        .arg(runs.to_string())
        .arg(&secs)
        .arg("both")
        .output();
    let wall_s = t0.elapsed().as_secs_f64();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let (header, spaces) = parse_anchor_output(&text);
            let error = spaces
                .is_empty()
                .then(|| "no table in the anchor's output".to_string());
            OmplAnchor {
                command,
                wall_s,
                error,
                spaces,
                header,
            }
        }
        Ok(o) => OmplAnchor {
            command,
            wall_s,
            error: Some(format!(
                "anchor exited with {}: {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            )),
            spaces: Vec::new(),
            header: Vec::new(),
        },
        Err(e) => OmplAnchor {
            command,
            wall_s,
            error: Some(format!("could not run the anchor: {e}")),
            spaces: Vec::new(),
            header: Vec::new(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_recorded_anchor_output() {
        let text = "\
world 72x32.5 m
start valid 1 goal valid 1; hand L-S-L U-turn (turn at x=65.035) 32.59 m

== DubinsStateSpace (rho 1.7669 m, forward only)
planner          solved  t1_med_ms  t1_p90_ms  t1_max_ms  cost1_med |  cost@0.1s (n)     cost@T (n)     T+simplify bad1/badT
RRTConnect        20/20        10.2       23.3       53.3      51.08 |      nan ( 0)       nan ( 0)       nan ( 0)    0/0
BITstar           18/20        67.1      296.8      796.5      39.05 |    37.12 (15)     33.98 (19)     33.89 (19)    0/0

== ReedsSheppStateSpace (rho 1.7669 m, reverse allowed, no reverse/cusp penalty)
planner          solved  t1_med_ms  t1_p90_ms  t1_max_ms  cost1_med |  cost@0.1s (n)     cost@T (n)     T+simplify bad1/badT
BITstar           14/20        10.4      215.7      728.8      42.56 |    39.42 ( 9)     36.48 (13)     33.38 (13)    0/0
";
        let (header, spaces) = parse_anchor_output(text);
        assert_eq!(header.len(), 2);
        assert_eq!(spaces.len(), 2);
        assert_eq!(spaces[0].space, "dubins");
        let rc = &spaces[0].planners[0];
        assert_eq!(
            (rc.planner.as_str(), rc.solved, rc.runs),
            ("RRTConnect", 20, 20)
        );
        assert_eq!(rc.t1_p90_ms, Some(23.3));
        assert_eq!(rc.cost_100ms_med_m, None);
        let b = &spaces[1].planners[0];
        assert_eq!(spaces[1].space, "reeds_shepp");
        assert_eq!((b.n_100ms, b.n_t, b.simplified_med_m), (9, 13, Some(33.38)));
    }

    #[test]
    fn a_missing_binary_is_reported_not_fatal() {
        let a = run_anchor(
            Path::new("/nonexistent/vineyard_ompl_kin"),
            1,
            Duration::from_millis(10),
        );
        assert!(a.error.is_some() && a.spaces.is_empty());
    }
}
