//! Print the tube-MPC benchmark figures as JSON, as `vigna bench survey --json` does:
//! `cargo run --release -p vigna-fixedwing --example bench_survey [steps] [runs]`.
fn main() {
    let mut args = std::env::args().skip(1);
    let steps = args.next().and_then(|a| a.parse().ok()).unwrap_or(5000);
    let runs = args.next().and_then(|a| a.parse().ok()).unwrap_or(3);
    match vigna_fixedwing::bench::tube_mpc_bench(steps, runs, 1) {
        Ok(r) => println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default()),
        Err(e) => {
            eprintln!("bench failed: {e}");
            std::process::exit(1);
        }
    }
}
