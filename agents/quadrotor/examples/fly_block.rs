//! Fly the synthetic 4-row block (30 m rows, 2.8 m apart, 0.4 m canopy, 12 % slope) calm and
//! with a 3 m/s gusty wind at full take-off mass, and print the report metrics:
//! `cargo run --release -p vigna-quadrotor --example fly_block`.
use vigna_quadrotor::model::QuadAirframeConfig;
use vigna_quadrotor::scenario::{synthetic_block, synthetic_terrain};
use vigna_quadrotor::sim::{QuadConfig, fly_passes};
use vigna_quadrotor::wind::QuadWindConfig;

fn main() {
    let block = synthetic_block(30.0, 2.8, 0.4);
    let runs = [
        ("calm, 4.5 kg", QuadWindConfig::calm(), 2.5),
        ("gusty 3 m/s, 4.5 kg", QuadWindConfig::gusty(3.0, 2.0), 2.5),
        ("gusty 3 m/s, 5.0 kg", QuadWindConfig::gusty(3.0, 2.0), 3.0),
    ];
    for (name, wind, payload) in runs {
        let cfg = QuadConfig {
            wind,
            airframe: QuadAirframeConfig {
                payload_kg: payload,
                ..Default::default()
            },
            ..Default::default()
        };
        match fly_passes(
            &block.path,
            block.home,
            &cfg,
            &synthetic_terrain,
            &block.rows,
            42,
        ) {
            Ok(log) => {
                println!(
                    "{name}: {}",
                    serde_json::to_string_pretty(&log.metrics).unwrap_or_default()
                );
                if !log.fallbacks.is_empty() {
                    println!("fallbacks: {:?}", log.fallbacks);
                }
            }
            Err(e) => println!("{name}: error {e}"),
        }
    }
}
