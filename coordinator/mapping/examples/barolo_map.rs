//! Builds the Barolo map from a simulated cloud and prints the quality figures as JSON.
//! `cargo run -p vigna-mapping --release --example barolo_map -- [DENSITY] [bench | SVG_DIR]`
//! With `bench`, runs the benchmark (peak memory, points per second) instead; with a directory,
//! also writes rows.svg and grid.svg there.

use std::io::Write;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let density: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1500.0);
    if args.iter().any(|a| a == "bench") {
        match vigna_mapping::bench::run_map_bench(density, 1) {
            Ok(f) => {
                let _ = writeln!(
                    std::io::stdout(),
                    "{}",
                    serde_json::to_string_pretty(&f).unwrap_or_default()
                );
            }
            Err(e) => eprintln!("{e}"),
        }
        return;
    }
    let scn = vigna_domain::Scenario::barolo();
    let sim = vigna_mapping::SimConfig {
        density_per_m2: density,
        ..Default::default()
    };
    let cloud = match vigna_mapping::simulate_cloud(&scn, &[], &sim) {
        Ok(c) => c,
        Err(e) => return eprintln!("{e}"),
    };
    let cfg = vigna_mapping::MapConfig {
        origin: scn.spec.origin,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    match vigna_mapping::build_map(&cloud, Some(&scn.boundary), &cfg) {
        Ok((map, fig)) => {
            let q = vigna_mapping::quality(&map, &fig, &scn, t.elapsed().as_secs_f64());
            let _ = writeln!(
                std::io::stdout(),
                "{}",
                serde_json::to_string_pretty(&q).unwrap_or_default()
            );
            let _ = writeln!(
                std::io::stdout(),
                "{}",
                serde_json::to_string_pretty(&fig).unwrap_or_default()
            );
            if let Some(dir) = std::env::args().nth(2).filter(|a| a != "bench") {
                let _ = std::fs::write(
                    format!("{dir}/rows.svg"),
                    vigna_mapping::plot::rows_svg(&map, Some(&cloud), 20_000, 1400.0),
                );
                let _ = std::fs::write(
                    format!("{dir}/grid.svg"),
                    vigna_mapping::plot::grid_svg(&map, 1400.0),
                );
            }
        }
        Err(e) => eprintln!("{e}"),
    }
}
