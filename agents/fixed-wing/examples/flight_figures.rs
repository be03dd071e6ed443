//! Prints the key figures of the fixed-wing crate: trim, tube design, closed-loop flights of
//! the synthetic survey (calm, 1 m/s turbulence, 5 m/s mean wind) and the tube-MPC benchmark.
//!
//! `CARGO_TARGET_DIR=/work/tgt/fw cargo run -p vigna-fixedwing --release --example flight_figures`
//! (add `-- --json` for JSON only).

use vigna_fixedwing::bench::tube_mpc_bench;
use vigna_fixedwing::control::{FlightControllerConfig, design_tube};
use vigna_fixedwing::model::trim;
use vigna_fixedwing::sim::{FlightConfig, fly_mission, gentle_slope, synthetic_survey};
use vigna_fixedwing::wind::SurveyWindConfig;

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let ccfg = FlightControllerConfig::default();
    let t = match trim(&ccfg.airframe, ccfg.trim_airspeed_mps) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("trim: {e}");
            std::process::exit(1);
        }
    };
    if !json {
        println!(
            "trim at {} m/s: alpha {:.2} deg, throttle {:.3}, elevator {:.2} deg",
            t.airspeed,
            t.alpha.to_degrees(),
            t.actuators.throttle,
            t.actuators.elevator.to_degrees()
        );
        match design_tube(&ccfg, &t) {
            Ok(d) => println!(
                "tube: {}",
                serde_json::to_string(&d.figures).unwrap_or_default()
            ),
            Err(e) => println!("tube design failed: {e}"),
        }
    }
    let wps = synthetic_survey();
    let cases = [
        ("calm", SurveyWindConfig::calm()),
        ("turbulence_1mps", SurveyWindConfig::default()),
        (
            "mean_5mps_plus_turbulence",
            SurveyWindConfig {
                mean_enu_mps: [3.5355, 3.5355, 0.0],
                ..SurveyWindConfig::default()
            },
        ),
    ];
    let mut out = serde_json::Map::new();
    for (name, wind) in cases {
        let cfg = FlightConfig {
            wind,
            ..FlightConfig::default()
        };
        match fly_mission(&wps, &cfg, &gentle_slope, 1) {
            Ok(log) => {
                if !json {
                    println!(
                        "{name}: {}",
                        serde_json::to_string(&log.metrics).unwrap_or_default()
                    );
                }
                out.insert(
                    name.into(),
                    serde_json::to_value(&log.metrics).unwrap_or_default(),
                );
            }
            Err(e) => {
                println!("{name}: flight failed: {e}");
            }
        }
    }
    // a Barolo-like relief (20 % towards north, across the legs): beyond the climb margin of
    // the ±20 % throttle band; the metrics say which constraint could not be held
    let steep = |e: f64, n: f64| 250.0 + 0.015 * e + 0.2 * n;
    let steep_wps = vigna_fixedwing::sim::snake_grid(4, 300.0, 80.0, 150.0, &steep);
    match fly_mission(&steep_wps, &FlightConfig::default(), &steep, 1) {
        Ok(log) => {
            if !json {
                println!(
                    "steep_20pct: {}",
                    serde_json::to_string(&log.metrics).unwrap_or_default()
                );
            }
            out.insert(
                "steep_20pct".into(),
                serde_json::to_value(&log.metrics).unwrap_or_default(),
            );
        }
        Err(e) => println!("steep_20pct: flight failed: {e}"),
    }
    match tube_mpc_bench(5000, 3, 1) {
        Ok(b) => {
            if !json {
                println!(
                    "bench: steps {} wall p50 {:.0} us p99 {:.0} us max {:.0} us; min of {} runs p50 {:.0} us p99 {:.0} us max {:.0} us; offline tube {:.0} us, qp setup {:.0} us, {} vars {} rows, {:.1} iterations",
                    b.steps,
                    b.step_p50_us,
                    b.step_p99_us,
                    b.step_max_us,
                    b.runs,
                    b.step_min_of_runs_p50_us,
                    b.step_min_of_runs_p99_us,
                    b.step_min_of_runs_max_us,
                    b.offline_tube_us,
                    b.qp_setup_us,
                    b.qp_variables,
                    b.qp_rows,
                    b.mean_solver_iterations
                );
            }
            out.insert("bench".into(), serde_json::to_value(&b).unwrap_or_default());
        }
        Err(e) => println!("bench failed: {e}"),
    }
    if json {
        println!("{}", serde_json::Value::Object(out));
    }
}
