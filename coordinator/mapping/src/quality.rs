//! Quality of a built map against a scenario's ground truth, with the names of `report.json`'s
//! `map` section.

use serde::Serialize;
use vigna_domain::map::VineyardMap;
use vigna_domain::scenario::Scenario;

use crate::geom::Polyline;
use crate::pipeline::MapFigures;
use crate::simulate::plant_intervals;

/// The `map` section of `report.json`, plus a few figures that explain it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QualityFigures {
    pub input_points: u64,
    pub rows_detected: usize,
    pub rows_truth: usize,
    pub row_spacing_m: f64,
    /// RMS distance from the detected centre lines (sampled every 0.5 m) to the matched true ones.
    pub centerline_rms_m: f64,
    /// Largest |detected − true| row length; a true row without a match counts its full length.
    pub length_err_max_m: f64,
    /// 100 · (mesh volume − true canopy volume) / true canopy volume, signed.
    pub volume_err_pct: f64,
    /// 100 · (1 − map_bytes / raw_bytes), the raw cloud counted as 3 × f32 = 12 bytes per point.
    pub reduction_pct: f64,
    /// postcard size of the whole map (grid, meshes, terrain, polygons).
    pub map_bytes: u64,
    /// Wall time of the build, measured by the caller.
    pub build_s: f64,
    pub rows_matched: usize,
    pub truth_volume_m3: f64,
    pub map_volume_m3: f64,
    pub raw_bytes: u64,
}

/// The true canopy volume: present plants' stretches × width × (top − bottom).
pub fn truth_volume(scn: &Scenario) -> f64 {
    scn.rows
        .iter()
        .map(|r| {
            let len = vigna_domain::polygon::polyline_length(&r.centerline);
            let along: f64 = plant_intervals(r, len).iter().map(|(a, b)| b - a).sum();
            along * r.canopy.width_m * (r.canopy.top_m - r.canopy.bottom_m)
        })
        .sum()
}

/// Compares `map` (built from a cloud of `scn`) with the scenario's rows. Detected rows are
/// matched one to one to the nearest true row (distance of the true row's middle to the
/// detected centre line, below half the spacing).
pub fn quality(
    map: &VineyardMap,
    fig: &MapFigures,
    scn: &Scenario,
    build_s: f64,
) -> QualityFigures {
    let det: Vec<Polyline> = map
        .rows
        .iter()
        .map(|r| Polyline::new(&r.centerline))
        .collect();
    let mut used = vec![false; det.len()];
    let spacing = scn.spec.rows.spacing_m;
    let (mut sq, mut n) = (0.0, 0usize);
    let mut len_err: f64 = 0.0;
    let mut matched = 0;
    for t in &scn.rows {
        let tl = Polyline::new(&t.centerline);
        let mid = tl.at(tl.length() / 2.0).0;
        let best = det
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(i, d)| (i, d.distance(mid)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, d)) if d < spacing / 2.0 => {
                used[i] = true;
                matched += 1;
                let dl = &det[i];
                let steps = (dl.length() / 0.5).ceil() as usize;
                for k in 0..=steps {
                    let p = dl.at(k as f64 * dl.length() / steps.max(1) as f64).0;
                    sq += tl.distance(p).powi(2);
                    n += 1;
                }
                len_err = len_err.max((dl.length() - tl.length()).abs());
            }
            _ => len_err = len_err.max(tl.length()),
        }
    }
    let tv = truth_volume(scn);
    QualityFigures {
        input_points: fig.input_points,
        rows_detected: fig.rows_detected,
        rows_truth: scn.rows.len(),
        row_spacing_m: fig.row_spacing_m,
        centerline_rms_m: if n > 0 {
            (sq / n as f64).sqrt()
        } else {
            f64::NAN
        },
        length_err_max_m: len_err,
        volume_err_pct: 100.0 * (fig.canopy_volume_m3 - tv) / tv,
        reduction_pct: fig.reduction_pct,
        map_bytes: fig.map_bytes,
        build_s,
        rows_matched: matched,
        truth_volume_m3: tv,
        map_volume_m3: fig.canopy_volume_m3,
        raw_bytes: fig.raw_bytes,
    }
}
