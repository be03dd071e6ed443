//! `vigna survey plan`: the phase-1 planner, from the command line, writing mission files.

use std::path::{Path, PathBuf};

use vigna_domain::{GeoPoint, LocalFrame, Scenario, Terrain};
use vigna_survey::mission::{self, AltitudeFrame, MissionOptions};
use vigna_survey::{AltitudeSpec, SurveyRequest, plan_survey};

#[derive(Debug, clap::Subcommand)]
pub enum SurveyCommand {
    /// Plan the snake grid over the parcel from the camera, the overlaps and the terrain, and
    /// write it as a mission file.
    Plan(SurveyPlanArgs),
}

pub fn run(which: SurveyCommand) -> anyhow::Result<()> {
    match which {
        SurveyCommand::Plan(args) => plan(args),
    }
}

/// `vigna survey plan`'s arguments.
#[derive(Debug, clap::Args)]
pub struct SurveyPlanArgs {
    /// Scenario TOML file (boundary and terrain); the built-in Barolo parcel when absent.
    #[arg(long, conflicts_with = "boundary")]
    pub scenario: Option<PathBuf>,
    /// A GeoJSON parcel boundary instead of a scenario (terrain then taken as flat).
    #[arg(long)]
    pub boundary: Option<PathBuf>,
    /// Target ground sample distance (m/px); default 0.10.
    #[arg(long, conflicts_with = "agl")]
    pub gsd: Option<f64>,
    /// Height above ground (m) instead of a GSD.
    #[arg(long)]
    pub agl: Option<f64>,
    /// Front overlap (%).
    #[arg(long, default_value_t = 85.0)]
    pub overlap: f64,
    /// Side overlap (%).
    #[arg(long, default_value_t = 70.0)]
    pub sidelap: f64,
    /// Write waypoint altitudes AMSL (frame 0) instead of above terrain (frame 10).
    #[arg(long)]
    pub amsl: bool,
    /// The QGC WPL 110 file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a QGC `.plan` file.
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Print the plan's figures as JSON (the names of report.json's `survey` section).
    #[arg(long)]
    pub json: bool,
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn plan(args: SurveyPlanArgs) -> anyhow::Result<()> {
    let scenario = match &args.scenario {
        Some(p) => {
            let spec = vigna_coordinator::config::load_scenario_spec(p)?;
            Scenario::build(spec).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        }
        None => Scenario::barolo(),
    };
    // A GeoJSON boundary replaces the scenario's; without a terrain model for that place the
    // ground is taken as flat at the boundary's first vertex (said in the output).
    let (frame, boundary, flat) = match &args.boundary {
        Some(p) => {
            let b = vigna_survey::geojson_boundary::boundary_from_geojson(&super::read_text(
                p,
                vigna_survey::geojson_boundary::MAX_GEOJSON_BYTES,
                "a GeoJSON boundary",
            )?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            let first = b
                .lat_lon
                .first()
                .copied()
                .ok_or_else(|| anyhow::anyhow!("{}: empty boundary", p.display()))?;
            let frame = LocalFrame::new(GeoPoint::new(first[0], first[1], 0.0));
            let ring = b.lat_lon.iter().map(|&[lat, lon]| {
                let e = frame.to_enu(GeoPoint::new(lat, lon, 0.0));
                [e.east, e.north]
            });
            (frame, ring.collect::<Vec<_>>(), true)
        }
        None => (scenario.frame, scenario.boundary.clone(), false),
    };
    let terrain = |e: f64, n: f64| {
        if flat {
            0.0
        } else {
            scenario.terrain.height(e, n)
        }
    };
    let mut req = SurveyRequest::new(&boundary, &terrain);
    req.altitude = match (args.gsd, args.agl) {
        (Some(_), Some(_)) => anyhow::bail!("give --gsd or --agl, not both"),
        (Some(g), None) => AltitudeSpec::Gsd(g),
        (None, Some(h)) => AltitudeSpec::Agl(h),
        (None, None) => AltitudeSpec::Gsd(0.10),
    };
    req.front_overlap_pct = args.overlap;
    req.side_overlap_pct = args.sidelap;
    let home = if flat {
        boundary.first().copied().unwrap_or_default()
    } else {
        scenario.spec.home
    };
    req.start_near = Some(home);
    let plan = plan_survey(&req)?;
    let origin_alt = frame.origin().alt_m;
    let to_geo = |e: f64, n: f64, a: f64| {
        let g = frame.to_geo(vigna_domain::Enu::new(e, n, a - origin_alt));
        (g.lat_deg, g.lon_deg, a)
    };
    let mut opts = MissionOptions::new(home, terrain(home[0], home[1]));
    opts.altitude_frame = if args.amsl {
        AltitudeFrame::Amsl
    } else {
        AltitudeFrame::Terrain
    };
    let m = mission::mission_from_plan(&plan, &opts, &to_geo)?;
    write(&args.out, &mission::to_wpl(&m)?)?;
    if let Some(p) = &args.plan {
        write(p, &mission::to_qgc_plan(&m)?)?;
    }
    if args.json {
        println!("{}", vigna_wire::json::to_string_pretty(&plan.figures)?);
    } else {
        let f = &plan.figures;
        println!(
            "survey plan: {} waypoints ({} before densifying), {} transects at {:.1}°, {:.0} m of path",
            f.waypoints, f.waypoints_before_densify, f.transects, f.grid_angle_deg, f.length_m
        );
        println!(
            "  {:.1} m above ground for {:.3} m/px; footprint {:.0} × {:.0} m; spacing {:.1} m; trigger every {:.1} m",
            f.agl_m,
            f.gsd_m,
            f.footprint_across_m,
            f.footprint_along_m,
            f.spacing_m,
            f.trigger_distance_m
        );
        println!(
            "  speed ≤ {:.1} m/s for {:.0} % front overlap; cruise {:.1} m/s gives {:.1} %; AGL error ≤ {:.2} m (tolerance {:.1})",
            f.speed_max_mps,
            args.overlap,
            plan.cruise_speed_mps,
            plan.front_overlap_pct_at_cruise,
            f.agl_error_max_m,
            f.agl_tolerance_m
        );
        if flat {
            println!(
                "  note: no terrain model for a GeoJSON boundary: the ground is taken as flat"
            );
        }
        println!(
            "  wrote {} ({} items){}",
            args.out.display(),
            m.items.len(),
            args.plan
                .as_ref()
                .map_or(String::new(), |p| format!(" and {}", p.display()))
        );
    }
    Ok(())
}
