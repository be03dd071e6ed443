//! Prints the Barolo survey figures (JSON), the waypoints and the mission summary.
//!
//! `cargo run -p vigna-survey --release --example survey_figures [-- --wpl]`
//! (`--wpl` also prints the QGC WPL 110 file).

use vigna_survey::mission::{self, AltitudeFrame, MissionEnd, MissionOptions};
use vigna_survey::plan::{SurveyRequest, barolo_boundary, barolo_hill, plan_survey};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let boundary = barolo_boundary();
    let hill = barolo_hill;
    let plan = plan_survey(&SurveyRequest::new(&boundary, &hill))?;
    println!("{}", serde_json::to_string_pretty(&plan.figures)?);
    println!(
        "cruise {:.1} m/s, front overlap at cruise {:.1} %",
        plan.cruise_speed_mps, plan.front_overlap_pct_at_cruise
    );
    for (i, w) in plan.waypoints.iter().enumerate() {
        println!(
            "{i:3} {:>9?} t{} E {:8.2} N {:8.2} terrain {:7.2} AMSL {:7.2}",
            w.kind, w.transect, w.east, w.north, w.terrain_m, w.alt_amsl_m
        );
    }
    // The same parcel with 85 % side overlap as well (the paper's 20 grid waypoints).
    let mut dense = SurveyRequest::new(&boundary, &hill);
    dense.side_overlap_pct = 85.0;
    let d = plan_survey(&dense)?.figures;
    println!(
        "side overlap 85 %: {} transects, {} waypoints before densify, {} after",
        d.transects, d.waypoints_before_densify, d.waypoints
    );
    // A larger parcel (1 km square) to see the planning time.
    let square = [[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]];
    let t0 = std::time::Instant::now();
    let big = plan_survey(&SurveyRequest::new(&square, &hill))?.figures;
    println!(
        "1 km square: {} transects, {} waypoints, planned in {:.1} ms",
        big.transects,
        big.waypoints,
        t0.elapsed().as_secs_f64() * 1e3
    );
    let to_geo = |e: f64, n: f64, a: f64| {
        let lat0: f64 = 44.61535;
        let m_lat = 111_132.954 - 559.822 * (2.0 * lat0.to_radians()).cos();
        let m_lon = 111_412.84 * lat0.to_radians().cos();
        (lat0 + n / m_lat, 7.9253 + e / m_lon, a)
    };
    let home = [-64.0, -30.0];
    let mut opts = MissionOptions::new(home, barolo_hill(home[0], home[1]));
    opts.altitude_frame = AltitudeFrame::Terrain;
    opts.end = MissionEnd::ReturnToLaunch;
    let m = mission::mission_from_plan(&plan, &opts, &to_geo)?;
    print!("{}", m.summary());
    for it in &m.items {
        println!("{it}");
    }
    if std::env::args().any(|a| a == "--wpl") {
        print!("{}", mission::to_wpl(&m)?);
    }
    Ok(())
}
