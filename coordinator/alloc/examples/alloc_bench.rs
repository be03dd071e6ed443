//! Prints the allocation benchmark figures as JSON:
//! `cargo run -p vigna-alloc --release --example alloc_bench [-- --export FILE] [--ortools]`
//! (what `vigna bench alloc --json [--export FILE] [--ortools]` prints). OR-Tools' options:
//! `--ortools-limits 1,10`, `--ortools-model pair|single`, `--ortools-first-solution NAME`,
//! `--ortools-horizon K` (route-time ceiling K × our bound), `--ortools-drop-penalty S`,
//! `--no-hint` (no runs started from our plan).
fn main() {
    let mut opts = vigna_alloc::bench::BenchOptions::default();
    let mut ort = vigna_alloc::bench::OrToolsBench::default();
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
            "--ortools-model" => ort.model = args.next(),
            "--ortools-first-solution" => ort.first_solution = args.next(),
            "--ortools-horizon" => ort.horizon_bounds = args.next().and_then(|s| s.parse().ok()),
            "--ortools-drop-penalty" => {
                ort.drop_penalty_s = args.next().and_then(|s| s.parse().ok())
            }
            "--no-hint" => ort.hint = false,
            other => {
                eprintln!("unknown argument {other}");
                return;
            }
        }
    }
    match vigna_alloc::bench::run_with_ortools(&opts, &ort) {
        Ok(b) => match serde_json::to_string_pretty(&b) {
            Ok(s) => println!("{s}"),
            Err(e) => eprintln!("error: {e}"),
        },
        Err(e) => eprintln!("error: {e}"),
    }
}
