//! Prints the planner benchmark figures as JSON.
//! `cargo run -p vigna-ugv --release --example bench_planner -- [runs] [time_limit_ms] [qp_dwa_samples]`
use std::time::Duration;

use vigna_ugv::bench::{BenchConfig, bench_planner};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |i: usize, d: u64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let cfg = BenchConfig {
        runs: get(1, 20) as usize,
        time_limit: Duration::from_millis(get(2, 1000)),
        samples: get(3, 2000) as usize,
    };
    let b = bench_planner(&cfg);
    match serde_json::to_string_pretty(&b) {
        Ok(s) => println!("{s}"),
        Err(e) => eprintln!("serialise: {e}"),
    }
}
