//! Fetching a map as an agent does (`get`, decode, check its SHA-256), with the hash taken over
//! the bytes that came off the wire instead of a clone of the decoded map encoded again.
//!
//! The map's content hash ([`vigna_wire::map_hash`]) is the SHA-256 of `postcard(map)` with the
//! version set to 0. A `MapResource` payload is `[WIRE_VERSION] ++ postcard(hash) ++
//! postcard(map)`, and postcard writes `map.version` first as a varint: so the hashed bytes are
//! `[0] ++` the payload's map bytes after that varint. Hashing those is the same digest without
//! the clone and the second encoding (measured in `vigna bench map-fetch`: `breakdown`). A
//! payload that is not in postcard's canonical form (an over-long varint) gives another digest
//! and is refused: never accepted wrongly, since equal digests mean equal canonical bytes.

use std::time::Duration;

use sha2::{Digest, Sha256};
use vigna_wire::messages::MapResource;

/// Bytes of an unsigned LEB128 varint (postcard's integer encoding) of `v`.
fn varint_len(mut v: u64) -> usize {
    let mut n = 1;
    while v >= 0x80 {
        v >>= 7;
        n += 1;
    }
    n
}

/// Decodes a `MapResource` payload and checks its hash against the bytes. One line on failure.
pub fn decode_verified(payload: &[u8]) -> Result<MapResource, String> {
    let m: MapResource = vigna_wire::decode(payload).map_err(|e| e.to_string())?;
    let actual = content_hash(payload, &m)?;
    if actual != m.hash {
        return Err(format!(
            "map v{} hash mismatch: announced {}, content {}",
            m.map.version, m.hash, actual
        ));
    }
    Ok(m)
}

/// The content hash of the map in `payload`, already decoded as `m`, from the payload's bytes.
pub fn content_hash(payload: &[u8], m: &MapResource) -> Result<String, String> {
    let start = 1 + varint_len(m.hash.len() as u64) + m.hash.len() + varint_len(m.map.version);
    let rest = payload
        .get(start..)
        .ok_or_else(|| format!("map v{}: payload too short for its header", m.map.version))?;
    let mut h = Sha256::new();
    h.update([0u8]);
    h.update(rest);
    Ok(hex::encode(h.finalize()))
}

/// Gets `key` (one queryable answers it), decodes the map and checks its hash. `Err` with one
/// line when nobody answered within `timeout`, the reply is an error, or the map is refused.
pub async fn fetch_map(
    session: &zenoh::Session,
    key: &str,
    timeout: Duration,
) -> Result<MapResource, String> {
    let replies = session
        .get(key)
        .timeout(timeout)
        .await
        .map_err(|e| e.to_string())?;
    let Ok(reply) = replies.recv_async().await else {
        return Err(format!("nobody answered {key} within {timeout:?}"));
    };
    match reply.result() {
        // one contiguous buffer when zenoh reassembled the fragments into one, else one copy
        Ok(sample) => decode_verified(&sample.payload().to_bytes()),
        Err(e) => Err(format!(
            "{key}: error reply: {}",
            String::from_utf8_lossy(&e.payload().to_bytes())
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::GeoPoint;
    use vigna_domain::map::{MapSource, MappedRow, Mesh, OccupancyGrid, TerrainGrid, VineyardMap};

    fn map(version: u64, n: usize) -> VineyardMap {
        VineyardMap {
            version,
            source: MapSource::PointCloud,
            origin: GeoPoint::new(44.6, 7.9, 280.0),
            boundary: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]],
            terrain: TerrainGrid {
                origin: [-1.0, -1.0],
                cell_m: 1.0,
                cols: n as u32,
                rows: 2,
                heights: (0..2 * n).map(|i| i as f32 * 0.5).collect(),
            },
            rows: vec![MappedRow {
                index: 0,
                centerline: vec![[0.0, 0.0], [0.0, 9.0]],
                ends: [[0.0, 0.0], [0.0, 9.0]],
                width_m: 0.6,
                height_m: 1.8,
                mesh: Mesh {
                    vertices: vec![[0.0, 0.0, 1.0]; n],
                    triangles: vec![[0, 1, 2]],
                },
            }],
            virtual_obstacles: vec![[[0.0, 0.0], [1.0, 1.0]]],
            turning_areas: vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]],
            grid: Some(OccupancyGrid {
                origin: [0.0, 0.0],
                resolution_m: 0.5,
                cols: 4,
                rows: n as u32,
                cells: vec![1; 4 * n],
            }),
        }
    }

    #[test]
    fn the_hash_over_the_wire_bytes_is_the_content_hash() {
        // versions around the varint boundaries, sizes small and large
        for version in [0, 1, 127, 128, 300, 16_384, u64::MAX] {
            for n in [1, 1000, 70_000] {
                let m = map(version, n);
                let r = MapResource {
                    hash: vigna_wire::map_hash(&m),
                    map: m,
                };
                let bytes = vigna_wire::encode(&r).unwrap();
                assert_eq!(content_hash(&bytes, &r).unwrap(), r.hash, "v{version} n{n}");
                assert_eq!(decode_verified(&bytes).unwrap(), r);
            }
        }
    }

    /// The grid's cells go through `serialize_bytes`: the same bytes as a plain `Vec<u8>` in
    /// postcard, and the same JSON, so the wire format and every map's hash are unchanged.
    #[test]
    fn grid_cells_as_bytes_keep_the_encoding() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct Plain {
            origin: [f64; 2],
            resolution_m: f64,
            cols: u32,
            rows: u32,
            cells: Vec<u8>,
        }
        let g = map(1, 300).grid.unwrap();
        let plain = Plain {
            origin: g.origin,
            resolution_m: g.resolution_m,
            cols: g.cols,
            rows: g.rows,
            cells: (0..g.cells.len()).map(|i| (i % 251) as u8).collect(),
        };
        let g = OccupancyGrid {
            cells: plain.cells.clone(),
            ..g
        };
        let bytes = postcard::to_stdvec(&g).unwrap();
        assert_eq!(bytes, postcard::to_stdvec(&plain).unwrap());
        assert_eq!(postcard::from_bytes::<OccupancyGrid>(&bytes).unwrap(), g);
        let json = serde_json::to_string(&g).unwrap();
        assert_eq!(json, serde_json::to_string(&plain).unwrap());
        assert_eq!(serde_json::from_str::<OccupancyGrid>(&json).unwrap(), g);
    }

    #[test]
    fn damaged_or_lying_payloads_are_refused_in_one_line() {
        let m = map(2, 100);
        let good = MapResource {
            hash: vigna_wire::map_hash(&m),
            map: m.clone(),
        };
        let bytes = vigna_wire::encode(&good).unwrap();
        // a flipped byte inside the terrain heights: decodes, hash differs
        let mut flipped = bytes.clone();
        let at = flipped.len() - 600;
        flipped[at] ^= 0x40;
        let e = decode_verified(&flipped).unwrap_err();
        assert!(e.contains("hash mismatch") && !e.contains('\n'), "{e}");
        // a wrong announced hash
        let lying = MapResource {
            hash: "00".repeat(32),
            map: m.clone(),
        };
        let e = decode_verified(&vigna_wire::encode(&lying).unwrap()).unwrap_err();
        assert!(e.contains("hash mismatch"), "{e}");
        // a hash string of another length is still checked over the right bytes
        let short = MapResource {
            hash: "abc".into(),
            map: m,
        };
        assert!(decode_verified(&vigna_wire::encode(&short).unwrap()).is_err());
        // truncated, empty, garbage
        for bad in [
            &bytes[..bytes.len() / 2],
            &[][..],
            &[2, 0xff, 0xff, 0xff][..],
        ] {
            let e = decode_verified(bad).unwrap_err();
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
