//! `vigna map build` and `vigna map show`: the phase-2 pipeline on a point-cloud file of your
//! own, written as a map file (the wire codec's `MapResource`: the map and its hash), and the
//! summary of such a file.

use std::path::{Path, PathBuf};

use serde_json::json;
use vigna_domain::{GeoPoint, LocalFrame, VineyardMap};
use vigna_mapping::{MapConfig, Stage, build_map_with_progress, read_cloud};
use vigna_wire::messages::MapResource;
use vigna_wire::{decode, encode, map_hash};

#[derive(Debug, clap::Subcommand)]
pub enum MapCommand {
    /// Build the map from a PLY, LAS, LAZ or XYZ/CSV cloud and write it as a map file.
    Build(MapBuildArgs),
    /// Summarise a map file: rows, their spacing, lengths and orientation, the grid.
    Show {
        file: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(which: MapCommand) -> anyhow::Result<()> {
    match which {
        MapCommand::Build(args) => build(args),
        MapCommand::Show { file, json } => show(&file, json),
    }
}

#[derive(Debug, clap::Args)]
pub struct MapBuildArgs {
    /// Point cloud: PLY (ASCII or binary), LAS, LAZ, or XYZ/CSV text, in metres of a local
    /// frame (east, north, up), as photogrammetry software exports it.
    #[arg(long)]
    pub cloud: PathBuf,
    /// Parcel boundary (GeoJSON, WGS84), placed in the cloud's frame by --origin. Without it
    /// the outline of the cloud's ground is the boundary.
    #[arg(long, requires = "origin")]
    pub boundary: Option<PathBuf>,
    /// Where the cloud frame's origin is on the Earth: LAT,LON[,ALT_M] (degrees, metres above
    /// mean sea level). Copied into the map; needed with --boundary.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub origin: Option<Vec<f64>>,
    /// The map file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Occupancy grid cell size (m).
    #[arg(long, default_value_t = MapConfig::default().grid_resolution_m)]
    pub grid_m: f64,
    /// Cross-section spacing Δs along each row for its mesh (m).
    #[arg(long, default_value_t = MapConfig::default().section_m)]
    pub section_m: f64,
    /// Vertices c of each cross-section's minimum-area polygon.
    #[arg(long, default_value_t = MapConfig::default().cgon_vertices)]
    pub cgon_vertices: usize,
    /// Print the figures as JSON (the names of report.json's `map` section where they match).
    #[arg(long)]
    pub json: bool,
    /// Draw the rows' meshes over the cloud to this SVG file, and the occupancy grid with its
    /// virtual obstacles and turning areas next to it (`NAME.grid.svg`).
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

/// The build's progress on stderr: reading the file, then the pipeline's stages, with the time
/// elapsed. indicatif draws it only when stderr is a terminal (nothing in a pipe or a log).
fn build_progress() -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(1 + Stage::ALL.len() as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:24} {pos}/{len} {msg}",
    ) {
        bar.set_style(style);
    }
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// The largest map file `vigna map show` reads (a map is a few MB).
const MAX_MAP_FILE_BYTES: u64 = 256 << 20;

pub fn origin_of(values: &[f64]) -> anyhow::Result<GeoPoint> {
    let ok = |v: f64| v.is_finite();
    match values {
        [lat, lon] | [lat, lon, _]
            if ok(*lat) && ok(*lon) && lat.abs() <= 90.0 && lon.abs() <= 180.0 =>
        {
            let alt = values.get(2).copied().unwrap_or(0.0);
            if !ok(alt) {
                anyhow::bail!("--origin: the altitude must be a number, got {alt}");
            }
            Ok(GeoPoint::new(*lat, *lon, alt))
        }
        _ => anyhow::bail!(
            "--origin takes LAT,LON[,ALT_M] with |LAT| <= 90 and |LON| <= 180, got {values:?}"
        ),
    }
}

/// The `--boundary` file's polygon in the cloud's frame (placed by `origin`), if both are given.
fn boundary_in_frame(
    boundary: Option<&Path>,
    origin: Option<GeoPoint>,
) -> anyhow::Result<Option<Vec<[f64; 2]>>> {
    let (Some(p), Some(origin)) = (boundary, origin) else {
        return Ok(None);
    };
    let text = vigna_domain::files::read_text_limited(
        p,
        vigna_survey::geojson_boundary::MAX_GEOJSON_BYTES as u64,
        "a GeoJSON boundary",
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    let b = vigna_survey::geojson_boundary::boundary_from_geojson(&text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    let frame = LocalFrame::new(origin);
    Ok(Some(
        b.lat_lon
            .iter()
            .map(|&[lat, lon]| {
                let e = frame.to_enu(GeoPoint::new(lat, lon, origin.alt_m));
                [e.east, e.north]
            })
            .collect::<Vec<_>>(),
    ))
}

/// Reads the cloud as the progress bar's first step, its warnings on stderr.
fn read_with_progress(
    progress: &indicatif::ProgressBar,
    cloud: &Path,
) -> anyhow::Result<vigna_mapping::readers::ReadOutcome> {
    progress.set_message(format!("reading {}", cloud.display()));
    let read = read_cloud(cloud);
    let read = match read {
        Ok(r) => r,
        Err(e) => {
            progress.finish_and_clear();
            return Err(e.into());
        }
    };
    progress.inc(1);
    progress.suspend(|| {
        for w in &read.warnings {
            eprintln!("warning: {}: {w}", cloud.display());
        }
    });
    Ok(read)
}

/// The rows' meshes over the cloud to `svg`, the occupancy grid to `NAME.grid.svg`.
fn write_svgs(
    svg: &Path,
    map: &VineyardMap,
    cloud: &vigna_mapping::PointCloud,
) -> anyhow::Result<()> {
    let rows = vigna_mapping::plot::rows_svg(map, Some(cloud), 20_000, 1200.0);
    std::fs::write(svg, rows).map_err(|e| anyhow::anyhow!("{}: {e}", svg.display()))?;
    let grid_path = svg.with_extension("grid.svg");
    std::fs::write(&grid_path, vigna_mapping::plot::grid_svg(map, 1200.0))
        .map_err(|e| anyhow::anyhow!("{}: {e}", grid_path.display()))?;
    Ok(())
}

/// What a build did, for the terminal: `file_bytes` written in `build_s` from a cloud of
/// `format`.
fn print_build(
    args: &MapBuildArgs,
    fig: &vigna_mapping::MapFigures,
    format: vigna_mapping::readers::CloudFormat,
    build_s: f64,
    file_bytes: usize,
) {
    let size = if fig.reduction_pct >= 0.0 {
        format!("{:.1} % smaller than the raw cloud", fig.reduction_pct)
    } else {
        format!(
            "{:.1} times the raw cloud: the terrain and grid outweigh so few points",
            file_bytes as f64 / fig.raw_bytes.max(1) as f64
        )
    };
    println!(
        "{}: {} points ({:?}) in {:.2} s -> {} ({} bytes, {size})",
        args.cloud.display(),
        fig.input_points,
        format,
        build_s,
        args.out.display(),
        file_bytes,
    );
    if fig.rows_detected == 0 {
        println!("no vine rows found (the map holds the terrain and the boundary only)");
    } else {
        println!(
            "{} rows at {:.0}° from east, {:.2} m apart; {} turning areas, {} virtual obstacles, grid {} x {}",
            fig.rows_detected,
            fig.row_direction_deg,
            fig.row_spacing_m,
            fig.turning_areas,
            fig.virtual_obstacles,
            fig.grid_cols,
            fig.grid_rows
        );
    }
    for w in &fig.warnings {
        println!("warning: {w}");
    }
}

pub fn build(args: MapBuildArgs) -> anyhow::Result<()> {
    let origin = args.origin.as_deref().map(origin_of).transpose()?;
    let boundary = boundary_in_frame(args.boundary.as_deref(), origin)?;
    let progress = build_progress();
    let read = read_with_progress(&progress, &args.cloud)?;
    let cfg = MapConfig {
        origin: origin.unwrap_or(MapConfig::default().origin),
        grid_resolution_m: args.grid_m,
        section_m: args.section_m,
        cgon_vertices: args.cgon_vertices,
        ..MapConfig::default()
    };
    let t0 = std::time::Instant::now();
    let built = build_map_with_progress(&read.cloud, boundary.as_deref(), &cfg, &mut |stage| {
        let k = Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0);
        progress.set_position(1 + k as u64);
        progress.set_message(stage.label());
    });
    progress.finish_and_clear();
    let (mut map, fig, _) = built.map_err(|e| anyhow::anyhow!("{}: {e}", args.cloud.display()))?;
    let build_s = t0.elapsed().as_secs_f64();
    map.version = 1;
    let resource = MapResource {
        hash: map_hash(&map),
        map,
    };
    let bytes = encode(&resource).map_err(|e| anyhow::anyhow!("encoding the map: {e}"))?;
    std::fs::write(&args.out, &bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.out.display()))?;
    if let Some(svg) = &args.svg {
        write_svgs(svg, &resource.map, &read.cloud)?;
    }
    let mut figures = serde_json::to_value(&fig)?;
    if let Some(f) = figures.as_object_mut() {
        f.insert("build_s".into(), json!(build_s));
        f.insert("format".into(), json!(format!("{:?}", read.format)));
        f.insert("file_bytes".into(), json!(bytes.len()));
    }
    if args.json {
        println!("{}", vigna_wire::json::to_string_pretty(&figures)?);
        return Ok(());
    }
    print_build(&args, &fig, read.format, build_s, bytes.len());
    Ok(())
}

/// The summary of a map: what `vigna map show` prints.
pub fn summary(map: &VineyardMap, hash: &str, file_bytes: usize) -> serde_json::Value {
    let lengths: Vec<f64> = map
        .rows
        .iter()
        .map(|r| vigna_domain::polygon::polyline_length(&r.centerline))
        .collect();
    // spacing: between the middles of consecutive rows' centre lines
    let middle = |k: usize| {
        let c = &map.rows[k].centerline;
        vigna_domain::polygon::point_at(c, vigna_domain::polygon::polyline_length(c) / 2.0)
    };
    let spacings: Vec<f64> = (1..map.rows.len())
        .filter_map(|k| {
            vigna_domain::polygon::project(&map.rows[k].centerline, middle(k - 1)).map(|(_, d)| d)
        })
        .collect();
    let direction_deg = map.rows.first().map(|r| {
        let [a, b] = r.ends;
        (b[1] - a[1])
            .atan2(b[0] - a[0])
            .to_degrees()
            .rem_euclid(180.0)
    });
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let min = |v: &[f64]| v.iter().copied().reduce(f64::min);
    let max = |v: &[f64]| v.iter().copied().reduce(f64::max);
    json!({
        "version": map.version,
        "hash": hash,
        "file_bytes": file_bytes,
        "origin": {"lat": map.origin.lat_deg, "lon": map.origin.lon_deg, "alt_m": map.origin.alt_m},
        "rows": map.rows.len(),
        "row_direction_deg": direction_deg,
        "row_spacing_m": {"mean": mean(&spacings), "min": min(&spacings), "max": max(&spacings)},
        "row_length_m": {"mean": mean(&lengths), "min": min(&lengths), "max": max(&lengths)},
        "mesh_triangles": map.rows.iter().map(|r| r.mesh.triangles.len()).sum::<usize>(),
        "turning_areas": map.turning_areas.len(),
        "virtual_obstacles": map.virtual_obstacles.len(),
        "grid": map.grid.as_ref().map(|g| json!({
            "cols": g.cols, "rows": g.rows, "resolution_m": g.resolution_m,
        })),
        "boundary_vertices": map.boundary.len(),
    })
}

pub fn show(path: &Path, as_json: bool) -> anyhow::Result<()> {
    let bytes = vigna_domain::files::read_limited(path, MAX_MAP_FILE_BYTES, "a map file")
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let resource: MapResource = decode(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: not a vigna map file: {e}", path.display()))?;
    let actual = map_hash(&resource.map);
    if actual != resource.hash {
        anyhow::bail!(
            "{}: the map's hash does not match its content (file damaged?)",
            path.display()
        );
    }
    let s = summary(&resource.map, &resource.hash, bytes.len());
    if as_json {
        println!("{}", vigna_wire::json::to_string_pretty(&s)?);
        return Ok(());
    }
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.2}"));
    println!(
        "map v{} in {} ({} bytes, hash {}…)",
        s["version"],
        path.display(),
        bytes.len(),
        &resource.hash[..12.min(resource.hash.len())]
    );
    println!(
        "{} rows at {}° from east; spacing {} m (min {}, max {}); length {} m (min {}, max {}); {} mesh triangles",
        s["rows"],
        f(&s["row_direction_deg"]),
        f(&s["row_spacing_m"]["mean"]),
        f(&s["row_spacing_m"]["min"]),
        f(&s["row_spacing_m"]["max"]),
        f(&s["row_length_m"]["mean"]),
        f(&s["row_length_m"]["min"]),
        f(&s["row_length_m"]["max"]),
        s["mesh_triangles"]
    );
    println!(
        "{} turning areas, {} virtual obstacles, grid {}",
        s["turning_areas"],
        s["virtual_obstacles"],
        match &s["grid"] {
            serde_json::Value::Null => "none".to_owned(),
            g => format!("{} x {} at {} m", g["cols"], g["rows"], g["resolution_m"]),
        }
    );
    Ok(())
}
