//! The outline view of a map: what the page draws, without the bulk it does not.
//!
//! A published map carries row meshes, the occupancy grid's cells and the terrain heights, which
//! can run to many megabytes. The page only draws the boundary, the row centre lines and widths,
//! the turning areas and the virtual obstacles, so `/api/map?view=outline` serves the same
//! [`MapResource`] shape with those three bulky arrays emptied (their dimensions kept).

use vigna_domain::VineyardMap;
use vigna_domain::map::{MappedRow, Mesh, OccupancyGrid, TerrainGrid};
use vigna_wire::messages::MapResource;

/// The map with every row mesh, the occupancy cells and the terrain heights left out.
///
/// Everything else is kept as it is, including `hash`, which stays the hash of the *full* map
/// (so a client can tell which map the outline belongs to, not check the outline against it).
pub fn outline(full: &MapResource) -> MapResource {
    let map = &full.map;
    MapResource {
        hash: full.hash.clone(),
        map: VineyardMap {
            version: map.version,
            source: map.source,
            origin: map.origin,
            boundary: map.boundary.clone(),
            terrain: TerrainGrid {
                origin: map.terrain.origin,
                cell_m: map.terrain.cell_m,
                cols: map.terrain.cols,
                rows: map.terrain.rows,
                heights: Vec::new(),
            },
            rows: map
                .rows
                .iter()
                .map(|row| MappedRow {
                    index: row.index,
                    centerline: row.centerline.clone(),
                    ends: row.ends,
                    width_m: row.width_m,
                    height_m: row.height_m,
                    mesh: Mesh::default(),
                })
                .collect(),
            virtual_obstacles: map.virtual_obstacles.clone(),
            turning_areas: map.turning_areas.clone(),
            grid: map.grid.as_ref().map(|grid| OccupancyGrid {
                origin: grid.origin,
                resolution_m: grid.resolution_m,
                cols: grid.cols,
                rows: grid.rows,
                cells: Vec::new(),
            }),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::GeoPoint;
    use vigna_domain::map::MapSource;

    fn full_map() -> MapResource {
        let rows = (0..3)
            .map(|i| MappedRow {
                index: i,
                centerline: vec![[0.0, i as f64 * 2.5], [50.0, i as f64 * 2.5]],
                ends: [[0.0, i as f64 * 2.5], [50.0, i as f64 * 2.5]],
                width_m: 0.8,
                height_m: 1.6,
                mesh: Mesh {
                    vertices: vec![[0.0, 0.0, 1.0]; 300],
                    triangles: vec![[0, 1, 2]; 100],
                },
            })
            .collect();
        MapResource {
            hash: "ab".repeat(32),
            map: VineyardMap {
                version: 2,
                source: MapSource::PointCloud,
                origin: GeoPoint::new(44.6, 7.9, 300.0),
                boundary: vec![[-5.0, -5.0], [55.0, -5.0], [55.0, 10.0], [-5.0, 10.0]],
                terrain: TerrainGrid {
                    origin: [-5.0, -5.0],
                    cell_m: 1.0,
                    cols: 60,
                    rows: 15,
                    heights: vec![300.0; 900],
                },
                rows,
                virtual_obstacles: vec![[[0.0, 0.0], [-5.0, 0.0]]],
                turning_areas: vec![vec![[-5.0, -5.0], [0.0, -5.0], [0.0, 10.0], [-5.0, 10.0]]],
                grid: Some(OccupancyGrid {
                    origin: [-5.0, -5.0],
                    resolution_m: 0.5,
                    cols: 120,
                    rows: 30,
                    cells: vec![0; 3600],
                }),
            },
        }
    }

    #[test]
    fn outline_drops_only_the_bulk() {
        let full = full_map();
        let out = outline(&full);
        assert_eq!(out.hash, full.hash);
        assert_eq!(out.map.version, 2);
        assert_eq!(out.map.boundary, full.map.boundary);
        assert_eq!(out.map.virtual_obstacles, full.map.virtual_obstacles);
        assert_eq!(out.map.turning_areas, full.map.turning_areas);
        assert!(out.map.terrain.heights.is_empty());
        assert_eq!(
            (out.map.terrain.cols, out.map.terrain.rows),
            (full.map.terrain.cols, full.map.terrain.rows)
        );
        let grid = out.map.grid.as_ref().expect("grid kept");
        assert!(grid.cells.is_empty());
        assert_eq!((grid.cols, grid.rows, grid.resolution_m), (120, 30, 0.5));
        assert_eq!(out.map.rows.len(), 3);
        for (o, f) in out.map.rows.iter().zip(&full.map.rows) {
            assert_eq!(o.centerline, f.centerline);
            assert_eq!(o.ends, f.ends);
            assert_eq!(o.width_m, f.width_m);
            assert!(o.mesh.vertices.is_empty() && o.mesh.triangles.is_empty());
        }
    }

    #[test]
    fn outline_json_is_much_smaller_and_same_shape() {
        let full = full_map();
        let full_json = vigna_wire::to_json(&full).expect("full json");
        let out_json = vigna_wire::to_json(&outline(&full)).expect("outline json");
        assert!(out_json.len() * 4 < full_json.len());
        // The same type: a client reads both with the same code.
        let back: MapResource = serde_json::from_slice(&out_json).expect("parses as MapResource");
        assert_eq!(back.map.rows.len(), 3);
    }

    #[test]
    fn outline_of_a_prior_map_without_grid() {
        let mut full = full_map();
        full.map.grid = None;
        full.map.rows.clear();
        let out = outline(&full);
        assert!(out.map.grid.is_none());
        assert!(out.map.rows.is_empty());
    }
}
