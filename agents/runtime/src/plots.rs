//! A sortie's plots as SVG (plotters' SVG backend, no system libraries): panels of series, the
//! drawing and the shared helpers. Each kind's panels (the track against its reference and the
//! control signals, as in the paper's figures: survey Figs. 9–11, UGV Figs. 18–19, quadrotor
//! Figs. 20–21) are in its module under [`crate::kinds`]; the sortie thread writes them when
//! it ends.

use std::path::Path;

use plotters::prelude::*;

/// One line of a panel.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

/// One line of a 3-D panel: (east, north, up) points.
pub struct Series3 {
    pub name: String,
    pub points: Vec<(f64, f64, f64)>,
    pub color: RGBColor,
}

/// One chart: its lines, axis names, whether x and y share a scale (a map view), and the window
/// to show (all the points when `None`). A panel with `series3` is a 3-D view of those instead.
#[derive(Default)]
pub struct Panel {
    pub title: String,
    pub x_desc: &'static str,
    pub y_desc: &'static str,
    pub series: Vec<Series>,
    pub equal_scale: bool,
    pub window: Option<([f64; 2], [f64; 2])>,
    pub series3: Vec<Series3>,
}

pub(crate) fn series(
    name: &str,
    color: RGBColor,
    points: impl IntoIterator<Item = (f64, f64)>,
) -> Series {
    Series {
        name: name.to_owned(),
        points: points
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect(),
        color,
    }
}

/// The part of a line inside the window `lo`–`hi`, each segment clipped to it (Liang–Barsky),
/// broken by a NaN point wherever the line leaves the window, so an enlarged view shows the
/// pieces that cross it and no false chords.
pub(crate) fn clipped(
    name: &str,
    color: RGBColor,
    points: impl IntoIterator<Item = (f64, f64)>,
    (lo, hi): ([f64; 2], [f64; 2]),
) -> Series {
    let pts: Vec<(f64, f64)> = points
        .into_iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let mut out: Vec<(f64, f64)> = Vec::new();
    let same =
        |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
        let mut visible = true;
        for (p, q) in [
            (-dx, a.0 - lo[0]),
            (dx, hi[0] - a.0),
            (-dy, a.1 - lo[1]),
            (dy, hi[1] - a.1),
        ] {
            if p == 0.0 {
                visible &= q >= 0.0;
            } else if p < 0.0 {
                t0 = t0.max(q / p);
            } else {
                t1 = t1.min(q / p);
            }
        }
        if !visible || t0 > t1 {
            continue;
        }
        let (c, d) = (
            (a.0 + t0 * dx, a.1 + t0 * dy),
            (a.0 + t1 * dx, a.1 + t1 * dy),
        );
        match out.last() {
            Some(&last) if same(last, c) => {}
            Some(_) => out.extend([(f64::NAN, f64::NAN), c]),
            None => out.push(c),
        }
        out.push(d);
    }
    Series {
        name: name.to_owned(),
        points: out,
        color,
    }
}

pub(crate) fn series3(
    name: &str,
    color: RGBColor,
    points: impl IntoIterator<Item = (f64, f64, f64)>,
) -> Series3 {
    Series3 {
        name: name.to_owned(),
        points: points
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
            .collect(),
        color,
    }
}

/// A window around `points` grown by `margin` on every side, or `None` without points.
pub(crate) fn window_around(
    points: impl IntoIterator<Item = (f64, f64)>,
    margin: f64,
) -> Option<([f64; 2], [f64; 2])> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            lo = [lo[0].min(p.0), lo[1].min(p.1)];
            hi = [hi[0].max(p.0), hi[1].max(p.1)];
        }
    }
    (lo[0] <= hi[0]).then(|| {
        (
            [lo[0] - margin, lo[1] - margin],
            [hi[0] + margin, hi[1] + margin],
        )
    })
}

/// Draws a 3-D panel: east and north across, up as the vertical (each axis on its own scale,
/// so heights are exaggerated).
fn draw_3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in panel.series3.iter().flat_map(|s| s.points.iter()) {
        for (k, v) in [p.0, p.1, p.2].into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    if lo[0] > hi[0] {
        return Ok(());
    }
    for k in 0..3 {
        let pad = ((hi[k] - lo[k]) * 0.05).max(1e-3);
        lo[k] -= pad;
        hi[k] += pad;
    }
    // plotters' 3-D y axis is the vertical one
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .build_cartesian_3d(lo[0]..hi[0], lo[2]..hi[2], lo[1]..hi[1])
        .map_err(|e| err(&e))?;
    chart.with_projection(|mut p| {
        p.pitch = 0.45;
        p.yaw = 0.6;
        p.scale = 0.8;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.1))
        .max_light_lines(3)
        .draw()
        .map_err(|e| err(&e))?;
    for s in &panel.series3 {
        let color = s.color;
        chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|&(e, n, u)| (e, u, n)),
                color.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(s.name.clone())
            .legend(legend_mark(color));
    }
    draw_legend(&mut chart)
}

/// A legend entry: a short line in the series' colour.
fn legend_mark(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color)
}

/// The series' legend, top right, for 2-D and 3-D charts alike.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| e.to_string())
}

pub(crate) const FLOWN: RGBColor = RGBColor(200, 40, 40);
pub(crate) const REFERENCE: RGBColor = RGBColor(40, 80, 200);
pub(crate) const THIRD: RGBColor = RGBColor(30, 150, 60);
pub(crate) const FOURTH: RGBColor = RGBColor(140, 90, 20);
pub(crate) const CONTEXT: RGBColor = RGBColor(160, 160, 160);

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
        if !panel.series3.is_empty() {
            draw_3d(area, panel).map_err(|e| err(&e))?;
            continue;
        }
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        if let Some((wlo, whi)) = panel.window {
            (lo, hi) = (wlo, whi);
        } else {
            for p in panel.series.iter().flat_map(|s| s.points.iter()) {
                if p.0.is_finite() && p.1.is_finite() {
                    lo = [lo[0].min(p.0), lo[1].min(p.1)];
                    hi = [hi[0].max(p.0), hi[1].max(p.1)];
                }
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
        let mut named = std::collections::BTreeSet::new();
        for s in &panel.series {
            let color = s.color;
            // a line broken by NaN points is drawn piece by piece, labelled once per name
            for piece in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())) {
                if piece.is_empty() {
                    continue;
                }
                let drawn = chart
                    .draw_series(LineSeries::new(
                        piece.iter().copied(),
                        color.stroke_width(2),
                    ))
                    .map_err(|e| err(&e))?;
                if named.insert(s.name.clone()) {
                    drawn.label(s.name.clone()).legend(legend_mark(color));
                }
            }
        }
        draw_legend(&mut chart).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// A closed ring of a polygon's points.
pub(crate) fn ring(polygon: &[[f64; 2]]) -> Vec<(f64, f64)> {
    let mut ring: Vec<(f64, f64)> = polygon.iter().map(|p| (p[0], p[1])).collect();
    if let Some(&first) = ring.first() {
        ring.push(first);
    }
    ring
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
            ..Panel::default()
        }];
        write_panels(&path, "test", &panels).unwrap_or_else(|e| panic!("{e}"));
        let svg = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(svg.contains("one") && svg.contains("two") && svg.contains("<polyline"));
    }

    #[test]
    fn an_enlarged_view_breaks_lines_where_they_leave_it_and_a_3d_panel_draws() {
        let window = ([0.0, 0.0], [10.0, 10.0]);
        // in from the left, out to the right, a stretch outside, back in from the right
        let s = clipped(
            "l",
            FLOWN,
            [
                (-5.0, 5.0),
                (1.0, 1.0),
                (2.0, 2.0),
                (20.0, 2.0),
                (30.0, 2.0),
                (5.0, 3.0),
            ],
            window,
        );
        let shown: Vec<String> = s
            .points
            .iter()
            .map(|p| format!("{:.1},{:.1}", p.0, p.1))
            .collect();
        assert_eq!(
            shown,
            [
                "0.0,1.7", "1.0,1.0", "2.0,2.0", "10.0,2.0", "NaN,NaN", "10.0,2.8", "5.0,3.0"
            ]
        );
        // a long edge across the window with both ends outside is kept as its middle
        let s = clipped("e", FLOWN, [(-50.0, 5.0), (50.0, 5.0)], window);
        assert_eq!(s.points, [(0.0, 5.0), (10.0, 5.0)]);
        assert_eq!(
            window_around([(1.0, 2.0), (3.0, -1.0)], 1.0),
            Some(([0.0, -2.0], [4.0, 3.0]))
        );
        assert_eq!(window_around([], 1.0), None);
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("p.svg");
        let panels = vec![
            Panel {
                title: "3-D".into(),
                series3: vec![series3("up", FLOWN, [(0.0, 0.0, 0.0), (1.0, 2.0, 3.0)])],
                ..Panel::default()
            },
            Panel {
                title: "enlarged".into(),
                series: vec![s],
                window: Some(window),
                ..Panel::default()
            },
        ];
        write_panels(&path, "test", &panels).unwrap_or_else(|e| panic!("{e}"));
        let svg = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(svg.contains("3-D") && svg.contains("enlarged"));
        // the broken line is two polylines, the 3-D one a third
        assert!(svg.matches("<polyline").count() >= 3, "{svg}");
    }
}
