//! Prints the planner benchmark figures as JSON.
//! `cargo run -p vigna-ugv --release --example bench_planner -- [runs] [time_limit_ms] [qp_dwa_samples] [--ompl PATH] [--no-ablation]`
//! `--ompl PATH` runs the OMPL anchor binary (`vineyard_ompl_kin`) in the same run.
use std::path::PathBuf;
use std::time::Duration;

use vigna_ugv::bench::{BenchConfig, bench_planner};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut ompl = None;
    let mut ablation = true;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--ompl" => {
                ompl = args.get(i + 1).map(PathBuf::from);
                i += 1;
            }
            "--no-ablation" => ablation = false,
            a => pos.push(a.to_string()),
        }
        i += 1;
    }
    let get = |i: usize, d: u64| pos.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let cfg = BenchConfig {
        runs: get(0, 20) as usize,
        time_limit: Duration::from_millis(get(1, 1000)),
        samples: get(2, 2000) as usize,
        quartile_ablation: ablation,
        ompl_anchor: ompl,
    };
    let b = bench_planner(&cfg);
    match serde_json::to_string_pretty(&b) {
        Ok(s) => println!("{s}"),
        Err(e) => eprintln!("serialise: {e}"),
    }
}
