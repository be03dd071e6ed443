//! `vigna scenario`: the built-in Barolo parcel or a scenario file, described (or printed as
//! TOML, or drawn).

use std::path::PathBuf;

/// `vigna scenario`'s arguments.
#[derive(Debug, clap::Args)]
pub struct ScenarioArgs {
    /// A scenario TOML file.
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Print the scenario as TOML (a starting point for your own vineyard).
    #[arg(long)]
    pub toml: bool,
    /// Also draw it to this SVG file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

pub fn run(args: ScenarioArgs) -> anyhow::Result<()> {
    let ScenarioArgs { file, toml, svg } = args;
    let spec = match &file {
        Some(p) => vigna_coordinator::config::load_scenario_spec(p)?,
        None => vigna_domain::ScenarioSpec::barolo(),
    };
    let name = file
        .as_ref()
        .map_or("built-in scenario".into(), |p| p.display().to_string());
    let s = vigna_domain::Scenario::build(spec).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    if toml {
        print!("{}", s.spec.to_toml());
    } else {
        let lengths: Vec<f64> = s.rows.iter().map(|r| r.length()).collect();
        let plants: usize = s.rows.iter().map(|r| r.plants.len()).sum();
        let missing = s
            .rows
            .iter()
            .flat_map(|r| &r.plants)
            .filter(|p| !p.present)
            .count();
        println!(
            "scenario {} (origin {:.5}° N, {:.5}° E)",
            s.spec.name, s.spec.origin.lat_deg, s.spec.origin.lon_deg
        );
        println!("  boundary: {} vertices", s.boundary.len());
        println!(
            "  home: ({:.1}, {:.1}) m east, north of the origin",
            s.spec.home[0], s.spec.home[1]
        );
        if !s.has_ground_truth() {
            println!("  rows: none known (a field of your own: the map build finds them)");
        } else {
            println!(
                "  rows: {}, {:.1}–{:.1} m long, {} m apart; {} plants, {} missing",
                s.rows.len(),
                lengths.iter().cloned().fold(f64::MAX, f64::min),
                lengths.iter().cloned().fold(f64::MIN, f64::max),
                s.spec.rows.spacing_m,
                plants,
                missing
            );
        }
    }
    if let Some(svg) = svg {
        crate::plots::scenario_svg(&s, &svg).map_err(|e| anyhow::anyhow!(e))?;
    }
    Ok(())
}
