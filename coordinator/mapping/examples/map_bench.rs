//! The map-build benchmark: the whole pipeline on a simulated Barolo cloud at 1500 points/m²,
//! figures as JSON (points per second by wall and by CPU time, peak memory over the raw cloud,
//! quality). `cargo run --release -p vigna-mapping --example map_bench`

use std::io::Write;

fn main() {
    match vigna_mapping::bench::run_map_bench(1500.0, 1) {
        Ok(f) => {
            let _ = writeln!(
                std::io::stdout(),
                "{}",
                serde_json::to_string_pretty(&f).unwrap_or_default()
            );
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
