//! Print the MPC benchmark figures as JSON: `cargo run --release -p vigna-quadrotor --example bench_mpc`.
fn main() {
    match vigna_quadrotor::bench::bench_mpc(3000, 1) {
        Ok(r) => println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default()),
        Err(e) => {
            eprintln!("bench failed: {e}");
            std::process::exit(1);
        }
    }
}
