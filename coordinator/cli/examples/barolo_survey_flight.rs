//! Flies the demo's Barolo survey (the coordinator's grid with its Dubins turns and climb limit)
//! offline with the fixed-wing's closed loop, over one or more seeds, and prints the report's
//! figures with the overlaps measured as the coordinator does. `--csv FILE` also writes the
//! track (and FILE.wps.json, FILE.caps.json, FILE.boundary.json) for a closer look; `--calm`
//! turns the turbulence off, `--wind E,N` sets a mean wind, `--q NAME=S` / `--r NAME=S` try other
//! MPC weights.
//!
//! `cargo run --release -p vigna-cli --example barolo_survey_flight --
//! [--seed S] [--seeds N] [--wind E,N] [--calm] [--csv F]`

use std::collections::BTreeMap;
use std::io::Write;

use vigna_domain::{Enu, Scenario, Terrain};
use vigna_fixedwing::model::LinIdx;
use vigna_fixedwing::{FlightConfig, SurveyFlightLog, Waypoint, fly_mission};
use vigna_wire::messages::Capture;

/// The value after flag `k` on the command line.
fn flag_value(args: &[String], k: &str) -> Option<String> {
    args.iter()
        .position(|a| a == k)
        .and_then(|i| args.get(i + 1).cloned())
}

/// The coordinator's survey plan for the fixed-wing over `scenario`: its figures and the
/// grid's waypoints. Exits when it cannot be planned.
fn plan_survey(scenario: &Scenario) -> (BTreeMap<String, f64>, Vec<[f64; 3]>) {
    let envelope =
        match vigna_agents::envelope::performance_envelope(vigna_domain::VehicleKind::FixedWing) {
            Ok(Some(e)) => e,
            other => {
                eprintln!("the fixed-wing's performance envelope: {other:?}");
                std::process::exit(1);
            }
        };
    let (_, figures, grid) = match vigna_coordinator::survey_task::survey_task(scenario, &envelope)
    {
        Ok(t) => t,
        Err(e) => {
            eprintln!("survey planning: {e}");
            std::process::exit(1);
        }
    };
    (figures, grid)
}

/// Tuning: `--q NAME=SCALE` sets a state weight to 1/SCALE² (NAME: v gamma alpha q h phi p
/// psi), `--r NAME=SCALE` an input weight (thr ele ail).
fn apply_weights(args: &[String], cfg: &mut FlightConfig) {
    for (k, a) in args.iter().enumerate() {
        let Some((name, scale)) = args.get(k + 1).and_then(|v| v.split_once('=')) else {
            continue;
        };
        let Ok(scale) = scale.parse::<f64>() else {
            continue;
        };
        let w = 1.0 / (scale * scale);
        let idx = |n: &str| match n {
            "v" => Some(LinIdx::V),
            "gamma" => Some(LinIdx::GAMMA),
            "alpha" => Some(LinIdx::ALPHA),
            "q" => Some(LinIdx::Q),
            "h" => Some(LinIdx::H),
            "phi" => Some(LinIdx::PHI),
            "p" => Some(LinIdx::P),
            "psi" => Some(LinIdx::PSI),
            _ => None,
        };
        match (a.as_str(), name) {
            ("--q", n) => {
                if let Some(i) = idx(n) {
                    cfg.controller.mpc.q_diag[i] = w;
                }
            }
            ("--r", "thr") => cfg.controller.mpc.r_diag[0] = w,
            ("--r", "ele") => cfg.controller.mpc.r_diag[1] = w,
            ("--r", "ail") => cfg.controller.mpc.r_diag[2] = w,
            _ => {}
        }
    }
}

/// The flight's configuration from the command line: `--wind E,N`, the weights, `--calm`.
fn flight_config(args: &[String]) -> FlightConfig {
    let mut cfg = FlightConfig::default();
    if let Some(w) = flag_value(args, "--wind") {
        let v: Vec<f64> = w.split(',').filter_map(|s| s.parse().ok()).collect();
        if v.len() == 2 {
            cfg.wind.mean_enu_mps = [v[0], v[1], 0.0];
        }
    }
    apply_weights(args, &mut cfg);
    if args.iter().any(|a| a == "--calm") {
        cfg.wind.turbulence_sigma_mps = 0.0;
    }
    cfg
}

/// The flight's captures as the agent reports them.
fn captures_of(log: &SurveyFlightLog) -> Vec<Capture> {
    log.captures
        .iter()
        .enumerate()
        .map(|(i, c)| Capture {
            index: i as u32,
            time_s: c.time_s,
            position: Enu::new(c.position[0], c.position[1], c.position[2]),
            roll_deg: c.roll.to_degrees(),
            pitch_deg: c.pitch.to_degrees(),
            yaw_deg: c.yaw.to_degrees(),
            footprint: c
                .footprint
                .map_or([[0.0; 2]; 4], |f| f.map(|p| [p[0], p[1]])),
        })
        .collect()
}

/// One seed's line: deviations, exceedances, the solver's record, cross-track error, the
/// overlaps `o` and the flight time.
fn print_seed(seed: u64, log: &SurveyFlightLog, o: &BTreeMap<String, f64>) {
    let m = &log.metrics;
    println!(
        "seed {seed}: dev alt {:.1} hdg {:.1} spd {:.1} | exceed {} | viol {} | infeas {} resets {} | cte max {:.1} mean {:.1} | front {:.1} side {:.1} | t {:.0} s done {}",
        m.max_dev_pct.altitude,
        m.max_dev_pct.heading,
        m.max_dev_pct.airspeed,
        m.state_exceedances.altitude + m.state_exceedances.heading + m.state_exceedances.airspeed,
        m.constraint_violations.total,
        m.infeasible_steps,
        m.tube_resets,
        m.cross_track_max_m,
        m.cross_track_mean_m,
        o.get("front_overlap_min_pct").copied().unwrap_or(f64::NAN),
        o.get("side_overlap_min_pct").copied().unwrap_or(f64::NAN),
        m.flight_time_s,
        m.completed
    );
}

/// The last flight's track to `path` as CSV, with the waypoints and the boundary beside it.
fn write_track(path: &str, log: &SurveyFlightLog, grid: &[[f64; 3]], scenario: &Scenario) {
    let Ok(mut f) = std::fs::File::create(path) else {
        eprintln!("cannot write {path}");
        std::process::exit(1);
    };
    let _ = std::fs::write(
        format!("{path}.wps.json"),
        serde_json::to_string(grid).unwrap_or_default(),
    );
    let _ = std::fs::write(
        format!("{path}.boundary.json"),
        serde_json::to_string(&scenario.boundary).unwrap_or_default(),
    );
    let _ = writeln!(
        f,
        "t,e,n,up,ref_up,heading,ref_heading,airspeed,ref_airspeed,terrain,thr,elev,ail,feasible,phase,leg,cte,roll"
    );
    for (s, c) in log.track.iter().zip(&log.controls) {
        let _ = writeln!(
            f,
            "{:.2},{:.2},{:.2},{:.2},{:.2},{:.4},{:.4},{:.3},{:.3},{:.2},{:.4},{:.4},{:.4},{},{:?},{},{:.2},{:.2}",
            s.time_s,
            s.state.east,
            s.state.north,
            s.state.up,
            s.reference.altitude,
            s.state.heading,
            s.reference.heading,
            s.state.airspeed,
            s.reference.airspeed,
            s.terrain_m,
            c.commands.throttle,
            c.commands.elevator,
            c.commands.aileron,
            c.feasible as u8,
            s.reference.phase,
            s.reference.leg.map_or(-1, |l| l as i64),
            s.reference.cte_m,
            s.state.roll.to_degrees()
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| flag_value(&args, k);
    let scenario = Scenario::barolo();
    let (figures, grid) = plan_survey(&scenario);
    println!(
        "plan: {}",
        serde_json::to_string(&figures).unwrap_or_default()
    );
    let wps: Vec<Waypoint> = grid
        .iter()
        .map(|w| Waypoint {
            east: w[0],
            north: w[1],
            up: w[2],
        })
        .collect();
    let mut cfg = flight_config(&args);
    let seeds: u64 = get("--seeds").and_then(|s| s.parse().ok()).unwrap_or(1);
    let first: u64 = get("--seed").and_then(|s| s.parse().ok()).unwrap_or(1);
    cfg.log_every = 1;
    let terrain = |e: f64, n: f64| scenario.terrain.height(e, n);
    let spacing = figures.get("spacing_m").copied().unwrap_or(0.0);
    let mut last = None;
    for seed in first..first + seeds {
        let log = match fly_mission(&wps, &cfg, &terrain, seed) {
            Ok(l) => l,
            Err(e) => {
                eprintln!("flight: {e}");
                std::process::exit(1);
            }
        };
        let caps = captures_of(&log);
        if let Some(path) = get("--csv") {
            let _ = std::fs::write(
                format!("{path}.caps.json"),
                serde_json::to_string(&caps).unwrap_or_default(),
            );
        }
        let o =
            vigna_coordinator::survey_task::capture_overlaps(&caps, spacing, &scenario.boundary);
        print_seed(seed, &log, &o);
        last = Some(log);
    }
    let Some(log) = last else { return };
    if let Some(path) = get("--csv") {
        write_track(&path, &log, &grid, &scenario);
    }
}
