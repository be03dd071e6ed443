//! SVG plots of the demo (plotters, SVG backend: no system libraries needed).

use std::path::Path;

use plotters::prelude::*;
use vigna_domain::{Scenario, Terrain};

fn bounds(s: &Scenario) -> ([f64; 2], [f64; 2]) {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &s.boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The scenario seen from above: terrain height as shading, the boundary, the ground-truth rows
/// (missing plants as gaps are too small to see at this scale) and the vehicles' home.
pub fn scenario_svg(s: &Scenario, path: &Path) -> Result<(), String> {
    let (lo, hi) = bounds(s);
    let pad = 5.0;
    let (w, h) = (hi[0] - lo[0] + 2.0 * pad, hi[1] - lo[1] + 2.0 * pad);
    let px = 1000u32;
    let py = ((px as f64) * h / w) as u32 + 60;
    let root = SVGBackend::new(path, (px, py)).into_drawing_area();
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: terrain, boundary and vine rows (ENU m)", s.spec.name),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(lo[0] - pad..hi[0] + pad, lo[1] - pad..hi[1] + pad)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .draw()
        .map_err(|e| err(&e))?;
    let cell = 2.0;
    let (mut hmin, mut hmax) = (f64::MAX, f64::MIN);
    let mut cells = vec![];
    let mut y = lo[1] - pad;
    while y < hi[1] + pad {
        let mut x = lo[0] - pad;
        while x < hi[0] + pad {
            let z = s.terrain.height(x + cell / 2.0, y + cell / 2.0);
            hmin = hmin.min(z);
            hmax = hmax.max(z);
            cells.push((x, y, z));
            x += cell;
        }
        y += cell;
    }
    let span = (hmax - hmin).max(1e-6);
    chart
        .draw_series(cells.iter().map(|&(x, y, z)| {
            let t = (z - hmin) / span;
            let c = RGBColor(
                (200.0 + 40.0 * t) as u8,
                (230.0 - 60.0 * t) as u8,
                (200.0 - 90.0 * t) as u8,
            );
            Rectangle::new([(x, y), (x + cell, y + cell)], c.filled())
        }))
        .map_err(|e| err(&e))?
        .label(format!(
            "terrain {hmin:.0}–{hmax:.0} m AMSL (darker is higher)"
        ))
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 5), (x + 10, y + 5)],
                RGBColor(240, 170, 110).filled(),
            )
        });
    let mut ring: Vec<(f64, f64)> = s.boundary.iter().map(|p| (p[0], p[1])).collect();
    ring.extend(ring.first().copied());
    chart
        .draw_series(LineSeries::new(ring, BLACK.stroke_width(2)))
        .map_err(|e| err(&e))?
        .label("parcel boundary")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 12, y)], BLACK.stroke_width(2)));
    for (i, row) in s.rows.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(
                row.centerline.iter().map(|p| (p[0], p[1])),
                RGBColor(30, 120, 40).stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
        if i == 0 {
            series
                .label(format!("{} vine rows (ground truth)", s.rows.len()))
                .legend(|(x, y)| {
                    PathElement::new([(x, y), (x + 12, y)], RGBColor(30, 120, 40).stroke_width(2))
                });
        }
    }
    chart
        .draw_series(std::iter::once(Circle::new(
            (s.spec.home[0], s.spec.home[1]),
            5,
            BLUE.filled(),
        )))
        .map_err(|e| err(&e))?
        .label("vehicles' home")
        .legend(|(x, y)| Circle::new((x + 5, y), 4, BLUE.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
