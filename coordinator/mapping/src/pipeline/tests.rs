//! The pipeline end to end: simulated scenarios against their ground truth, bad input, a real
//! LiDAR file and determinism.

use super::*;
use crate::geom::Polyline;
use crate::quality::quality;
use crate::simulate::{SimConfig, simulate_cloud};
use vigna_domain::map::OccupancyGrid;
use vigna_domain::scenario::{Scenario, ScenarioSpec};

fn run(
    scn: &Scenario,
    density: f64,
    footprints: &[[[f64; 2]; 4]],
) -> (VineyardMap, MapFigures, BuildDetail) {
    let cloud = simulate_cloud(
        scn,
        footprints,
        &SimConfig {
            density_per_m2: density,
            ..SimConfig::default()
        },
    )
    .unwrap();
    build_map_detailed(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap()
}

#[test]
fn barolo_meets_the_quality_targets_and_the_grid_is_consistent() {
    let scn = Scenario::barolo();
    let (map, fig, detail) = run(&scn, 120.0, &[]);
    let q = quality(&map, &fig, &scn, 0.0);
    assert_eq!(q.rows_detected, 16, "{q:?}");
    assert_eq!(q.rows_matched, 16);
    assert!(q.centerline_rms_m <= 0.10, "{q:?}");
    assert!(q.length_err_max_m <= 1.0, "{q:?}");
    assert!(q.volume_err_pct.abs() <= 10.0, "{q:?}");
    assert!((q.row_spacing_m - 2.5).abs() < 0.05, "{q:?}");
    assert!((fig.row_direction_deg - 4.0).abs() < 0.3, "{fig:?}");
    let o = detail.orientation.unwrap();
    assert!((o.spacing_m - 2.5).abs() < 0.05);
    // Meshes: c vertices per section, indices in range, closed strips (every edge used twice).
    let c = MapConfig::default().cgon_vertices;
    for r in &map.rows {
        assert_eq!(r.mesh.vertices.len() % c, 0);
        assert!(
            r.mesh
                .triangles
                .iter()
                .flatten()
                .all(|&i| (i as usize) < r.mesh.vertices.len())
        );
        let mut edges = std::collections::HashMap::new();
        for t in &r.mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(
            edges.values().all(|&n| n == 2),
            "mesh of row {} is not closed",
            r.index
        );
        assert!(
            (r.width_m - 0.6).abs() < 0.12 && (r.height_m - 2.0).abs() < 0.15,
            "{} {}",
            r.width_m,
            r.height_m
        );
    }
    // Grid: canopy on the rows, free between them, outside beyond the boundary.
    let g = map.grid.as_ref().unwrap();
    assert_eq!(g.cells.len(), (g.cols * g.rows) as usize);
    for (r, t) in map.rows.iter().zip(&scn.rows) {
        let mid = Polyline::new(&t.centerline).at(59.0);
        assert_eq!(g.at(mid.0[0], mid.0[1]), Some(OccupancyGrid::CANOPY));
        let free = [mid.0[0] - mid.1[1] * 1.25, mid.0[1] + mid.1[0] * 1.25];
        if r.index < 15 {
            assert_eq!(g.at(free[0], free[1]), Some(OccupancyGrid::FREE));
        }
    }
    let lo = scn
        .boundary
        .iter()
        .fold([f64::MAX; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    assert_eq!(
        g.at(lo[0] + 0.05, lo[1] + 0.05),
        Some(OccupancyGrid::OUTSIDE)
    );
    // Section 3.1: a virtual obstacle at each of the 32 row ends, ending on the boundary, and
    // a turning area for each of the 15 headland gaps at both ends.
    assert_eq!(map.virtual_obstacles.len(), 32);
    assert_eq!(map.turning_areas.len(), 30);
    let bl = Polyline::new(&[scn.boundary.clone(), vec![scn.boundary[0]]].concat());
    for [e, gp] in &map.virtual_obstacles {
        assert!(bl.distance(*gp) < 1e-6);
        let mid = [(e[0] + gp[0]) / 2.0, (e[1] + gp[1]) / 2.0];
        if vigna_domain::geometry::dist(*e, *gp) > 0.5 {
            assert_eq!(g.at(mid[0], mid[1]), Some(OccupancyGrid::VIRTUAL));
        }
    }
    for ta in &map.turning_areas {
        assert!(vigna_domain::polygon::signed_area(ta) > 0.5, "{ta:?}");
        assert!(
            vigna_domain::polygon::validate_simple_polygon(ta).is_ok(),
            "{ta:?}"
        );
    }
    assert!(fig.warnings.is_empty(), "{:?}", fig.warnings);
    assert_eq!(map.source, MapSource::PointCloud);
    let th = map.terrain.height(10.0, 5.0).unwrap();
    assert!((th - scn.ground(10.0, 5.0)).abs() < 0.2, "{th}");
}

#[test]
fn curved_rows_missing_plants_and_another_direction() {
    let mut spec = ScenarioSpec::barolo();
    spec.rows.bow_m = 1.5;
    spec.rows.missing_fraction = 0.10;
    let scn = Scenario::build(spec).unwrap();
    let (map, fig, _) = run(&scn, 100.0, &[]);
    let q = quality(&map, &fig, &scn, 0.0);
    assert_eq!((q.rows_detected, q.rows_matched), (16, 16), "{q:?}");
    assert!(
        q.centerline_rms_m <= 0.10 && q.length_err_max_m <= 1.0 && q.volume_err_pct.abs() <= 10.0,
        "{q:?}"
    );
    let mut spec = ScenarioSpec::barolo();
    spec.rows.direction_deg = 37.0;
    spec.rows.length_m = 50.0;
    spec.rows.count = 12;
    spec.rows.spacing_m = 3.0;
    spec.rows.center = [0.0, 0.0];
    spec.terrain.slope_east = 0.3;
    let scn = Scenario::build(spec).unwrap();
    let (map, fig, _) = run(&scn, 50.0, &[]);
    let q = quality(&map, &fig, &scn, 0.0);
    assert_eq!((q.rows_detected, q.rows_matched), (12, 12), "{q:?}");
    assert!(
        (q.row_spacing_m - 3.0).abs() < 0.06
            && q.centerline_rms_m <= 0.10
            && q.length_err_max_m <= 1.0,
        "{q:?}"
    );
    assert!((fig.row_direction_deg - 37.0).abs() < 0.3, "{fig:?}");
}

#[test]
fn a_survey_hole_is_bridged_and_reported() {
    let scn = Scenario::barolo();
    let fps = [
        [[-90.0, -60.0], [-5.0, -60.0], [-5.0, 60.0], [-90.0, 60.0]],
        [[5.0, -60.0], [90.0, -60.0], [90.0, 60.0], [5.0, 60.0]],
    ];
    let (map, fig, _) = run(&scn, 80.0, &fps);
    let q = quality(&map, &fig, &scn, 0.0);
    assert_eq!(q.rows_detected, 16, "{q:?}");
    assert!(fig.uncovered_fraction > 0.03, "{}", fig.uncovered_fraction);
    assert_eq!(fig.rows_through_holes.len(), 16);
    assert!(
        fig.warnings.iter().any(|w| w.contains("no points")),
        "{:?}",
        fig.warnings
    );
    assert!(
        q.centerline_rms_m <= 0.10 && q.length_err_max_m <= 1.0,
        "{q:?}"
    );
    // The volume misses what the survey did not see (about 10 m of 118).
    assert!(q.volume_err_pct < -3.0 && q.volume_err_pct > -20.0, "{q:?}");
}

#[test]
fn no_rows_is_a_result_and_bad_input_is_an_error() {
    // A bare tilted field with noise.
    let mut c = PointCloud::new([0.0, 0.0, 100.0]);
    let mut k = 0u64;
    for i in 0..400 {
        for j in 0..300 {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let n = ((k >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.05;
            let (x, y) = (i as f64 * 0.25, j as f64 * 0.25);
            c.push([x, y, 100.0 + 0.1 * x + n]);
        }
    }
    let b = [[0.0, 0.0], [100.0, 0.0], [100.0, 75.0], [0.0, 75.0]];
    let mut stages = vec![];
    let (map, fig, _) =
        build_map_with_progress(&c, Some(&b), &MapConfig::default(), &mut |s| stages.push(s))
            .unwrap();
    // the stages come in order; without a row direction there are no rows to mesh
    assert_eq!(stages, [Stage::Ground, Stage::Canopy, Stage::Grid]);
    assert_eq!(fig.rows_detected, 0);
    assert!(map.rows.is_empty() && map.virtual_obstacles.is_empty());
    assert!(fig.warnings.iter().any(|w| w.contains("no vine rows")));
    assert!(map.grid.is_some());
    // Without a boundary: the cloud's own hull.
    let (map2, _) = build_map(&c, None, &MapConfig::default()).unwrap();
    assert!((vigna_domain::polygon::signed_area(&map2.boundary) - 100.0 * 75.0).abs() < 300.0);
    let far = [[1000.0, 1000.0], [1100.0, 1000.0], [1100.0, 1100.0]];
    assert_eq!(
        build_map(&c, Some(&far), &MapConfig::default()).unwrap_err(),
        MapError::NoOverlap
    );
    assert_eq!(
        build_map(&PointCloud::new([0.0; 3]), Some(&b), &MapConfig::default()).unwrap_err(),
        MapError::EmptyCloud
    );
    let bad = MapConfig {
        cgon_vertices: 3,
        ..MapConfig::default()
    };
    assert!(matches!(
        build_map(&c, Some(&b), &bad),
        Err(MapError::BadConfig(_))
    ));
    let bad = MapConfig {
        section_m: f64::NAN,
        ..MapConfig::default()
    };
    assert!(matches!(
        build_map(&c, Some(&b), &bad),
        Err(MapError::BadConfig(_))
    ));
    let bowtie = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
    assert!(matches!(
        build_map(&c, Some(&bowtie), &MapConfig::default()),
        Err(MapError::BadBoundary(_))
    ));
}

#[test]
fn a_real_lidar_file_and_determinism() {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/pointclouds/simple.las");
    let c = crate::readers::read_cloud(&path).unwrap().cloud;
    let b = c.bounds();
    let ring = [
        [b.min[0], b.min[1]],
        [b.max[0], b.min[1]],
        [b.max[0], b.max[1]],
        [b.min[0], b.max[1]],
    ];
    let cfg = MapConfig {
        grid_resolution_m: 10.0,
        ..MapConfig::default()
    };
    // 1065 points over about 15 km²: no rows, a coarse ground model, no panic.
    let (map, fig, detail) = build_map_detailed(&c, Some(&ring), &cfg).unwrap();
    assert_eq!(fig.rows_detected, 0);
    assert!(detail.ground.cell > 50.0, "{}", detail.ground.cell);
    assert!(
        map.terrain
            .heights
            .iter()
            .all(|h| (400.0..600.0).contains(h))
    );
    // At 0.1 m the grid would have 1.6 billion cells: an error, not an allocation.
    assert!(matches!(
        build_map(&c, Some(&ring), &MapConfig::default()),
        Err(MapError::TooLarge { .. })
    ));
    // The same cloud gives the same map, byte for byte.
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
    let a = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
    let b = build_map(&cloud, Some(&scn.boundary), &MapConfig::default()).unwrap();
    assert_eq!(
        postcard::to_stdvec(&a.0).unwrap(),
        postcard::to_stdvec(&b.0).unwrap()
    );
}
