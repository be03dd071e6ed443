//! Hostile maps: what an agent takes from the wire or from its cache file. A map built by the
//! real pipeline passes `verify`; its encoding, mutated, never panics `decode`, `verify` or the
//! cache's `load`; a map whose hash is right but whose content is not usable is refused with a
//! one-line reason; a cache file over the codec's map limit is refused unread.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use vigna_agents::map_cache::{MAX_MAP_EXTENT_M, MapCache, verify};
use vigna_domain::{Scenario, VineyardMap};
use vigna_wire::messages::MapResource;
use vigna_wire::{WireMessage, decode, encode, map_hash};

/// The Barolo map built from a thin simulated cloud, once for the whole test binary.
fn barolo() -> &'static MapResource {
    static MAP: OnceLock<MapResource> = OnceLock::new();
    MAP.get_or_init(|| {
        let s = Scenario::barolo();
        let sim = vigna_mapping::SimConfig {
            density_per_m2: 20.0,
            seed: 3,
            ..Default::default()
        };
        let cloud = vigna_mapping::simulate_cloud(&s, &[], &sim).unwrap();
        let cfg = vigna_mapping::MapConfig {
            origin: s.spec.origin,
            ..Default::default()
        };
        let (mut map, _) = vigna_mapping::build_map(&cloud, Some(&s.boundary), &cfg).unwrap();
        map.version = 1;
        sealed(map)
    })
}

fn sealed(map: VineyardMap) -> MapResource {
    MapResource {
        hash: map_hash(&map),
        map,
    }
}

#[test]
fn a_pipeline_map_passes() {
    let m = barolo();
    assert!(!m.map.rows.is_empty());
    verify(m).unwrap();
}

#[test]
fn well_sealed_but_unusable_maps_are_refused_on_one_line() {
    let base = &barolo().map;
    let mut cases: Vec<(&str, VineyardMap)> = vec![];
    let mut m = base.clone();
    // 65536 × 65536 wraps to 0 in u32: was an index panic in TerrainGrid::height.
    m.terrain.cols = 65_536;
    m.terrain.rows = 65_536;
    m.terrain.heights.clear();
    assert_eq!(m.terrain.height(1.0, 1.0), None);
    cases.push(("terrain grid", m));
    let mut m = base.clone();
    m.boundary[0][0] = f64::NAN;
    cases.push(("boundary", m));
    let mut m = base.clone();
    m.boundary[1][1] = 1e12;
    cases.push(("boundary", m));
    let mut m = base.clone();
    m.rows[0].mesh.triangles.push([0, 1, u32::MAX]);
    cases.push(("mesh triangle", m));
    let mut m = base.clone();
    m.rows[0].centerline.push([f64::INFINITY, 0.0]);
    cases.push(("row", m));
    let mut m = base.clone();
    m.terrain.cell_m = 0.0;
    cases.push(("terrain cell size", m));
    if let Some(g) = base.grid.clone() {
        let mut m = base.clone();
        m.grid = Some(vigna_domain::map::OccupancyGrid {
            cols: g.cols + 1,
            ..g
        });
        cases.push(("occupancy grid", m));
    }
    for (what, m) in cases {
        let e = verify(&sealed(m)).unwrap_err();
        assert!(e.contains(what) && !e.contains('\n'), "{what}: {e}");
    }
    const { assert!(MAX_MAP_EXTENT_M >= 10_000.0) };
}

#[test]
fn a_cache_file_over_the_map_limit_is_refused_unread() {
    let dir = tempfile::tempdir().unwrap();
    let cache = MapCache::new(dir.path(), "ugv-1");
    // Sparse: no disk is used for the 256 MiB.
    let f = std::fs::File::create(cache.path()).unwrap();
    f.set_len(MapResource::MAX_BYTES as u64 + 1).unwrap();
    let e = cache.load().unwrap_err().to_string();
    assert!(
        e.contains(&MapResource::MAX_BYTES.to_string()) && e.contains("limit"),
        "{e}"
    );
    // A good map round-trips through the cache.
    cache.store(barolo()).unwrap();
    assert_eq!(cache.load().unwrap().as_ref(), Some(barolo()));
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        // Integration tests have no lib.rs beside them: keep failures next to this file.
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    /// The real map's encoding with bytes changed, cut or added: decoding, verifying and loading
    /// it from the cache return an answer.
    #[test]
    fn mutated_map_bytes_never_panic(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..4), 1..6),
    ) {
        let mut bytes = encode(barolo()).unwrap();
        for (at, value, how) in &edits {
            let i = at.index(bytes.len());
            match how {
                0 => bytes[i] = *value,
                1 => bytes[i] ^= 1 << (value % 8),
                2 => bytes.truncate(i.max(1)),
                _ => bytes.insert(i, *value),
            }
        }
        if let Ok(m) = decode::<MapResource>(&bytes) {
            if let Err(e) = verify(&m) {
                prop_assert!(!e.contains('\n'));
            }
            // Whatever the content, resealing it never makes verify panic either.
            let _ = verify(&sealed(m.map.clone()));
            let _ = m.map.terrain.height(0.0, 0.0);
        }
        let dir = tempfile::tempdir().unwrap();
        let cache = MapCache::new(dir.path(), "quad-1");
        std::fs::write(cache.path(), &bytes).unwrap();
        if let Err(e) = cache.load() {
            prop_assert!(!e.to_string().contains('\n'));
        }
    }

    /// Terrain grids of any size and any query point: a height or `None`, never a panic.
    #[test]
    fn terrain_height_never_panics(
        cols in prop_oneof![Just(0u32), Just(1), Just(65_536), Just(u32::MAX), 0u32..8],
        rows in prop_oneof![Just(0u32), Just(1), Just(65_536), Just(u32::MAX), 0u32..8],
        len in 0usize..64,
        cell in prop_oneof![Just(0.0f64), Just(f64::NAN), Just(-1.0), 0.1f64..10.0],
        at in proptest::array::uniform2(prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -1e6f64..1e6]),
    ) {
        let t = vigna_domain::map::TerrainGrid {
            origin: [0.0, 0.0],
            cell_m: cell,
            cols,
            rows,
            heights: vec![1.0; len],
        };
        let _ = t.height(at[0], at[1]);
    }
}

#[test]
fn the_codec_limit_is_what_the_cache_allows() {
    // The cache reads at most what `decode` would accept.
    assert_eq!(MapResource::MAX_BYTES, 256 * 1024 * 1024);
}
