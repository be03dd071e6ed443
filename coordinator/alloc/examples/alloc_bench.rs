//! Prints the allocation benchmark figures as JSON:
//! `cargo run -p vigna-alloc --release --example alloc_bench [-- --export FILE] [--ortools]`
//! (what `vigna bench alloc --json [--export FILE] [--ortools]` prints).
fn main() {
    let mut opts = vigna_alloc::bench::BenchOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--export" => opts.export = args.next().map(Into::into),
            "--ortools" => opts.ortools = true,
            "--ortools-limits" => {
                opts.ortools_limits_s = args
                    .next()
                    .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
                    .unwrap_or_default()
            }
            other => {
                eprintln!("unknown argument {other}");
                return;
            }
        }
    }
    match vigna_alloc::bench::run_with(&opts) {
        Ok(b) => match serde_json::to_string_pretty(&b) {
            Ok(s) => println!("{s}"),
            Err(e) => eprintln!("error: {e}"),
        },
        Err(e) => eprintln!("error: {e}"),
    }
}
