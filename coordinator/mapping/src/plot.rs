//! Plain SVG plots of a built map, in the manner of the paper's Figs. 14–15: the rows' meshes
//! over a subsample of the cloud (top view), and the occupancy grid with its virtual obstacles
//! and turning areas. Hand-written SVG text: no dependency, deterministic output.

use std::fmt::Write;

use vigna_domain::map::{OccupancyGrid, VineyardMap};

use crate::cloud::PointCloud;

struct Frame {
    lo: [f64; 2],
    hi: [f64; 2],
    scale: f64,
}

impl Frame {
    fn new(map: &VineyardMap, width_px: f64) -> Self {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &map.boundary {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if map.boundary.is_empty() {
            (lo, hi) = ([0.0; 2], [1.0; 2]);
        }
        let scale = width_px / (hi[0] - lo[0]).max(1e-9);
        Self { lo, hi, scale }
    }

    fn x(&self, e: f64) -> f64 {
        (e - self.lo[0]) * self.scale
    }

    fn y(&self, n: f64) -> f64 {
        (self.hi[1] - n) * self.scale
    }

    fn header(&self, out: &mut String) {
        let (w, h) = (
            (self.hi[0] - self.lo[0]) * self.scale,
            (self.hi[1] - self.lo[1]) * self.scale,
        );
        let _ = writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.1} {h:.1}">"#
        );
        let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    }

    fn polygon(&self, out: &mut String, ring: &[[f64; 2]], style: &str) {
        let pts: Vec<String> = ring
            .iter()
            .map(|p| format!("{:.2},{:.2}", self.x(p[0]), self.y(p[1])))
            .collect();
        let _ = writeln!(out, r#"<polygon points="{}" {style}/>"#, pts.join(" "));
    }

    fn polyline(&self, out: &mut String, line: &[[f64; 2]], style: &str) {
        let pts: Vec<String> = line
            .iter()
            .map(|p| format!("{:.2},{:.2}", self.x(p[0]), self.y(p[1])))
            .collect();
        let _ = writeln!(
            out,
            r#"<polyline points="{}" fill="none" {style}/>"#,
            pts.join(" ")
        );
    }
}

/// Top view: at most `max_points` cloud points (grey, an even subsample), each row's mesh
/// triangles (green outlines) and centre line (dark), the boundary (black).
pub fn rows_svg(
    map: &VineyardMap,
    cloud: Option<&PointCloud>,
    max_points: usize,
    width_px: f64,
) -> String {
    let f = Frame::new(map, width_px);
    let mut out = String::new();
    f.header(&mut out);
    if let Some(c) = cloud {
        let stride = c.len().div_ceil(max_points.max(1)).max(1);
        let off = c.offset();
        let _ = writeln!(out, r##"<g fill="#999">"##);
        for p in c.points().iter().step_by(stride) {
            let _ = writeln!(
                out,
                r#"<circle cx="{:.1}" cy="{:.1}" r="0.6"/>"#,
                f.x(p[0] as f64 + off[0]),
                f.y(p[1] as f64 + off[1])
            );
        }
        let _ = writeln!(out, "</g>");
    }
    for r in &map.rows {
        let _ = writeln!(
            out,
            r##"<g fill="#4a4" fill-opacity="0.25" stroke="#262" stroke-width="0.2">"##
        );
        for t in &r.mesh.triangles {
            let v: Vec<[f64; 2]> = t
                .iter()
                .filter_map(|&i| r.mesh.vertices.get(i as usize))
                .map(|v| [v[0] as f64, v[1] as f64])
                .collect();
            if v.len() == 3 {
                f.polygon(&mut out, &v, "");
            }
        }
        let _ = writeln!(out, "</g>");
        f.polyline(
            &mut out,
            &r.centerline,
            r##"stroke="#030" stroke-width="1""##,
        );
    }
    f.polygon(
        &mut out,
        &map.boundary,
        r#"fill="none" stroke="black" stroke-width="1.5""#,
    );
    out.push_str("</svg>\n");
    out
}

/// The occupancy grid (runs of equal cells as rectangles: canopy green, virtual obstacles blue,
/// outside grey), the turning areas (yellow) and the virtual obstacle segments.
pub fn grid_svg(map: &VineyardMap, width_px: f64) -> String {
    let f = Frame::new(map, width_px);
    let mut out = String::new();
    f.header(&mut out);
    for ta in &map.turning_areas {
        f.polygon(
            &mut out,
            ta,
            r##"fill="#fd4" fill-opacity="0.6" stroke="#c90" stroke-width="0.5""##,
        );
    }
    if let Some(g) = &map.grid {
        let (cols, rows) = (g.cols as usize, g.rows as usize);
        for j in 0..rows {
            let row = &g.cells[j * cols..((j + 1) * cols).min(g.cells.len())];
            let mut i = 0;
            while i < row.len() {
                let v = row[i];
                let mut k = i + 1;
                while k < row.len() && row[k] == v {
                    k += 1;
                }
                let color = match v {
                    OccupancyGrid::CANOPY => Some("#2a2"),
                    OccupancyGrid::VIRTUAL => Some("#22c"),
                    OccupancyGrid::OUTSIDE => Some("#ccc"),
                    _ => None,
                };
                if let Some(c) = color {
                    let (e0, n1) = (
                        g.origin[0] + i as f64 * g.resolution_m,
                        g.origin[1] + (j + 1) as f64 * g.resolution_m,
                    );
                    let _ = writeln!(
                        out,
                        r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="{c}"/>"#,
                        f.x(e0),
                        f.y(n1),
                        (k - i) as f64 * g.resolution_m * f.scale,
                        g.resolution_m * f.scale
                    );
                }
                i = k;
            }
        }
    }
    for [a, b] in &map.virtual_obstacles {
        f.polyline(&mut out, &[*a, *b], r##"stroke="#00f" stroke-width="0.8""##);
    }
    f.polygon(
        &mut out,
        &map.boundary,
        r#"fill="none" stroke="black" stroke-width="1.5""#,
    );
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{MapConfig, build_map};
    use crate::simulate::{SimConfig, simulate_cloud};
    use vigna_domain::scenario::Scenario;

    #[test]
    fn plots_hold_every_row_and_polygon() {
        let scn = Scenario::barolo();
        let cloud = simulate_cloud(
            &scn,
            &[],
            &SimConfig {
                density_per_m2: 15.0,
                ..SimConfig::default()
            },
        )
        .unwrap();
        let (map, _) = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
        let a = rows_svg(&map, Some(&cloud), 2000, 800.0);
        assert!(a.starts_with("<svg") && a.trim_end().ends_with("</svg>"));
        assert_eq!(a.matches("<polyline").count(), map.rows.len());
        assert!(a.matches("<circle").count() <= 2000);
        let b = grid_svg(&map, 800.0);
        assert_eq!(b.matches("fill=\"#fd4\"").count(), map.turning_areas.len());
        assert!(b.contains("#22c") && b.contains("#2a2"));
    }
}
