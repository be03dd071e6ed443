//! The prior map: what is known of the parcel before any survey, the boundary and a terrain
//! model sampled from the scenario's DEM. It has no rows; the map-build phase (issue 4) publishes
//! a later version built from the point cloud.

use vigna_domain::map::{MapSource, TerrainGrid};
use vigna_domain::{Scenario, Terrain, VineyardMap};

/// Samples the scenario's terrain every `cell_m` metres over the boundary's bounding box.
pub fn prior_map(scenario: &Scenario, version: u64, cell_m: f64) -> VineyardMap {
    let cell_m = if cell_m.is_finite() && cell_m > 0.0 {
        cell_m
    } else {
        2.0
    };
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &scenario.boundary {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let cols = (((hi[0] - lo[0]) / cell_m).ceil() as u32 + 1).max(1);
    let rows = (((hi[1] - lo[1]) / cell_m).ceil() as u32 + 1).max(1);
    let mut heights = Vec::with_capacity((cols * rows) as usize);
    for j in 0..rows {
        for i in 0..cols {
            heights.push(
                scenario
                    .terrain
                    .height(lo[0] + i as f64 * cell_m, lo[1] + j as f64 * cell_m)
                    as f32,
            );
        }
    }
    VineyardMap {
        version,
        source: MapSource::Prior,
        origin: scenario.frame.origin(),
        boundary: scenario.boundary.clone(),
        terrain: TerrainGrid {
            origin: lo,
            cell_m,
            cols,
            rows,
            heights,
        },
        rows: vec![],
        virtual_obstacles: vec![],
        turning_areas: vec![],
        grid: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prior_map_follows_the_terrain() {
        let s = Scenario::barolo();
        let m = prior_map(&s, 1, 2.0);
        assert!(m.rows.is_empty());
        for &(e, n) in &[(0.0, 0.0), (40.0, 20.0), (-50.0, -25.0)] {
            let err = (m.terrain.height(e, n).unwrap() - s.terrain.height(e, n)).abs();
            assert!(err < 0.05, "{err} m at ({e}, {n})");
        }
    }
}
