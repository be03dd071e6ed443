//! A sortie's plots as SVG (plotters' SVG backend, no system libraries): the track against its
//! reference and the control signals, as in the paper's figures (survey: Figs. 9–11; UGV:
//! Figs. 18–19; quadrotor: Figs. 20–21). Written by the sortie thread when it ends.

use std::path::Path;

use plotters::prelude::*;

/// One line of a panel.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

/// One chart: its lines, axis names, and whether x and y share a scale (a map view).
pub struct Panel {
    pub title: String,
    pub x_desc: &'static str,
    pub y_desc: &'static str,
    pub series: Vec<Series>,
    pub equal_scale: bool,
}

fn series(name: &str, color: RGBColor, points: impl IntoIterator<Item = (f64, f64)>) -> Series {
    Series {
        name: name.to_owned(),
        points: points
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect(),
        color,
    }
}

const FLOWN: RGBColor = RGBColor(200, 40, 40);
const REFERENCE: RGBColor = RGBColor(40, 80, 200);
const THIRD: RGBColor = RGBColor(30, 150, 60);
const FOURTH: RGBColor = RGBColor(140, 90, 20);
const CONTEXT: RGBColor = RGBColor(160, 160, 160);

/// Draws the panels one under the other into `path`.
pub fn write_panels(path: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let height = 60 + 380 * panels.len() as u32;
    let root = SVGBackend::new(path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for s in &panel.series {
            for p in &s.points {
                lo[0] = lo[0].min(p.0);
                hi[0] = hi[0].max(p.0);
                lo[1] = lo[1].min(p.1);
                hi[1] = hi[1].max(p.1);
            }
        }
        if lo[0] > hi[0] {
            continue;
        }
        for k in 0..2 {
            let pad = ((hi[k] - lo[k]) * 0.05).max(1e-3);
            lo[k] -= pad;
            hi[k] += pad;
        }
        if panel.equal_scale {
            // the same metres per pixel on both axes (the panel is about 2.6 : 1)
            let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
            let aspect = 2.6;
            if w / h > aspect {
                let grow = (w / aspect - h) / 2.0;
                lo[1] -= grow;
                hi[1] += grow;
            } else {
                let grow = (h * aspect - w) / 2.0;
                lo[0] -= grow;
                hi[0] += grow;
            }
        }
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(56)
            .build_cartesian_2d(lo[0]..hi[0], lo[1]..hi[1])
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_desc)
            .y_desc(panel.y_desc)
            .draw()
            .map_err(|e| err(&e))?;
        for s in &panel.series {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(|e| err(&e))?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The survey flight: the track over the waypoints, altitude and airspeed against the guidance
/// reference, and the three actuator commands.
pub fn survey_panels(log: &vigna_fixedwing::FlightLog) -> Vec<Panel> {
    let t = &log.track;
    let c = &log.controls;
    vec![
        Panel {
            title: "track (2-D): flown and waypoints".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: vec![
                series(
                    "waypoints",
                    REFERENCE,
                    log.waypoints.iter().map(|w| (w.east, w.north)),
                ),
                series(
                    "flown",
                    FLOWN,
                    t.iter().map(|s| (s.state.east, s.state.north)),
                ),
            ],
            equal_scale: true,
        },
        Panel {
            title: "altitude".into(),
            x_desc: "time (s)",
            y_desc: "m AMSL",
            series: vec![
                series(
                    "reference",
                    REFERENCE,
                    t.iter().map(|s| (s.time_s, s.reference.altitude)),
                ),
                series("flown", FLOWN, t.iter().map(|s| (s.time_s, s.state.up))),
                series(
                    "terrain",
                    CONTEXT,
                    t.iter().map(|s| (s.time_s, s.terrain_m)),
                ),
            ],
            equal_scale: false,
        },
        Panel {
            title: "airspeed".into(),
            x_desc: "time (s)",
            y_desc: "m/s",
            series: vec![
                series(
                    "reference",
                    REFERENCE,
                    t.iter().map(|s| (s.time_s, s.reference.airspeed)),
                ),
                series(
                    "flown",
                    FLOWN,
                    t.iter().map(|s| (s.time_s, s.state.airspeed)),
                ),
            ],
            equal_scale: false,
        },
        Panel {
            title: "commands".into(),
            x_desc: "time (s)",
            y_desc: "throttle (0–1), surfaces (rad)",
            series: vec![
                series(
                    "throttle",
                    FLOWN,
                    c.iter().map(|s| (s.time_s, s.commands.throttle)),
                ),
                series(
                    "elevator",
                    REFERENCE,
                    c.iter().map(|s| (s.time_s, s.commands.elevator)),
                ),
                series(
                    "aileron",
                    THIRD,
                    c.iter().map(|s| (s.time_s, s.commands.aileron)),
                ),
            ],
            equal_scale: false,
        },
    ]
}

/// The UGV's drive: the track among the passes' lines, and steering and wheel-speed commands
/// against what the vehicle actuated.
pub fn drive_panels(log: &vigna_ugv::mission::DriveLog, lines: &[Vec<[f64; 2]>]) -> Vec<Panel> {
    let mut track = vec![];
    for l in lines {
        track.push(series(
            "pass lines",
            CONTEXT,
            l.iter().map(|p| (p[0], p[1])),
        ));
    }
    track.push(series(
        "driven",
        FLOWN,
        log.track.iter().map(|s| (s.pose.x, s.pose.y)),
    ));
    let c = &log.commands;
    vec![
        Panel {
            title: "track over the passes".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: track,
            equal_scale: true,
        },
        Panel {
            title: "steering: commanded and actuated".into(),
            x_desc: "time (s)",
            y_desc: "rad",
            series: vec![
                series(
                    "front, commanded",
                    REFERENCE,
                    c.iter().map(|s| (s.t, s.delta_cmd[0])),
                ),
                series(
                    "front, actuated",
                    FLOWN,
                    c.iter().map(|s| (s.t, s.delta_act[0])),
                ),
                series(
                    "rear, commanded",
                    THIRD,
                    c.iter().map(|s| (s.t, s.delta_cmd[1])),
                ),
                series(
                    "rear, actuated",
                    FOURTH,
                    c.iter().map(|s| (s.t, s.delta_act[1])),
                ),
            ],
            equal_scale: false,
        },
        Panel {
            title: "wheel speeds (front left, rear right): commanded and actuated".into(),
            x_desc: "time (s)",
            y_desc: "rad/s",
            series: vec![
                series(
                    "FL commanded",
                    REFERENCE,
                    c.iter().map(|s| (s.t, s.omega_cmd[0])),
                ),
                series(
                    "FL actuated",
                    FLOWN,
                    c.iter().map(|s| (s.t, s.omega_act[0])),
                ),
                series(
                    "RR commanded",
                    THIRD,
                    c.iter().map(|s| (s.t, s.omega_cmd[3])),
                ),
                series(
                    "RR actuated",
                    FOURTH,
                    c.iter().map(|s| (s.t, s.omega_act[3])),
                ),
            ],
            equal_scale: false,
        },
    ]
}

/// The quadrotor's flight: the track against the reference, altitude over the terrain, and the
/// thrust and torque commands.
pub fn quad_panels(log: &vigna_quadrotor::FlightLog, rows: &[Vec<[f64; 2]>]) -> Vec<Panel> {
    let r = &log.rows;
    let mut top = vec![];
    for fp in rows {
        let mut ring: Vec<(f64, f64)> = fp.iter().map(|p| (p[0], p[1])).collect();
        if let Some(&first) = ring.first() {
            ring.push(first);
        }
        top.push(series("canopy", CONTEXT, ring));
    }
    top.push(series(
        "reference",
        REFERENCE,
        r.iter().map(|s| (s.ref_p[0], s.ref_p[1])),
    ));
    top.push(series("flown", FLOWN, r.iter().map(|s| (s.x[0], s.x[1]))));
    vec![
        Panel {
            title: "track (2-D) inside the rows".into(),
            x_desc: "east (m)",
            y_desc: "north (m)",
            series: top,
            equal_scale: true,
        },
        Panel {
            title: "height: reference, flown and terrain".into(),
            x_desc: "time (s)",
            y_desc: "m AMSL",
            series: vec![
                series("reference", REFERENCE, r.iter().map(|s| (s.t, s.ref_p[2]))),
                series("flown", FLOWN, r.iter().map(|s| (s.t, s.x[2]))),
                series("terrain", CONTEXT, r.iter().map(|s| (s.t, s.ground_z))),
            ],
            equal_scale: false,
        },
        Panel {
            title: "commands: total thrust (N) and body torques (N·m × 10)".into(),
            x_desc: "time (s)",
            y_desc: "N, N·m × 10",
            series: vec![
                series("thrust", FLOWN, r.iter().map(|s| (s.t, s.cmd.thrust_n))),
                series(
                    "roll torque",
                    REFERENCE,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[0])),
                ),
                series(
                    "pitch torque",
                    THIRD,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[1])),
                ),
                series(
                    "yaw torque",
                    FOURTH,
                    r.iter().map(|s| (s.t, 10.0 * s.cmd.torque_nm[2])),
                ),
            ],
            equal_scale: false,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_make_an_svg_with_every_series() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("p.svg");
        let panels = vec![Panel {
            title: "a".into(),
            x_desc: "x",
            y_desc: "y",
            series: vec![
                series("one", FLOWN, [(0.0, 0.0), (1.0, 2.0)]),
                series("two", REFERENCE, [(0.0, 1.0), (1.0, f64::NAN), (2.0, 1.5)]),
            ],
            equal_scale: true,
        }];
        write_panels(&path, "test", &panels).unwrap_or_else(|e| panic!("{e}"));
        let svg = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(svg.contains("one") && svg.contains("two") && svg.contains("<polyline"));
    }
}
