//! The agent's on-disk copy of the map: the last verified version, so the agent can start and
//! work when the coordinator cannot be reached. Written atomically (temp file, then rename).

use std::path::{Path, PathBuf};

use vigna_domain::VineyardMap;
use vigna_wire::WireMessage;
use vigna_wire::messages::MapResource;
use vigna_wire::{decode, encode, map_hash};

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("map cache {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("map cache {path}: {reason}")]
    Corrupt { path: String, reason: String },
}

/// A map whose hash does not match its content is refused, and so is one whose content is not
/// usable (see [`check_content`]): the hash proves the bytes were not damaged on the way, not that
/// whoever computed it was careful.
pub fn verify(resource: &MapResource) -> Result<(), String> {
    let actual = map_hash(&resource.map);
    if actual != resource.hash {
        return Err(format!(
            "map v{} hash mismatch: announced {}, content {}",
            resource.map.version, resource.hash, actual
        ));
    }
    check_content(&resource.map).map_err(|why| format!("map v{}: {why}", resource.map.version))
}

/// How far from the local origin (m) a map coordinate may be: a parcel is a few hundred metres
/// across, the planners size their grids from these coordinates.
pub const MAX_MAP_EXTENT_M: f64 = 100_000.0;

/// The map's numbers are finite and within [`MAX_MAP_EXTENT_M`], its grids have as many cells as
/// their sizes say, and its mesh triangles name existing vertices. One line naming the first
/// thing wrong.
pub fn check_content(map: &VineyardMap) -> Result<(), String> {
    let coord = |what: &str, p: &[f64]| {
        if p.iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_MAP_EXTENT_M)
        {
            Ok(())
        } else {
            Err(format!(
                "{what} {p:?} is not finite or is more than {MAX_MAP_EXTENT_M} m from the origin"
            ))
        }
    };
    let cells = |what: &str, cols: u32, rows: u32, len: usize| {
        if (cols as usize).checked_mul(rows as usize) == Some(len) {
            Ok(())
        } else {
            Err(format!("{what} is {cols} x {rows} but has {len} cells"))
        }
    };
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(format!("{what} {v} is not a positive number"))
        }
    };
    for p in &map.boundary {
        coord("boundary vertex", &p[..])?;
    }
    let t = &map.terrain;
    coord("terrain origin", &t.origin[..])?;
    positive("terrain cell size", t.cell_m)?;
    cells("the terrain grid", t.cols, t.rows, t.heights.len())?;
    if let Some(h) = t.heights.iter().find(|h| !h.is_finite()) {
        return Err(format!("terrain height {h} is not finite"));
    }
    for r in &map.rows {
        let row = format!("row {}", r.index);
        for p in r.centerline.iter().chain(&r.ends) {
            coord(&format!("{row} point"), &p[..])?;
        }
        for v in [r.width_m, r.height_m] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{row}: width or height {v} is not a size"));
            }
        }
        for v in &r.mesh.vertices {
            let p = v.map(f64::from);
            coord(&format!("{row} mesh vertex"), &p[..2])?;
            if !p[2].is_finite() {
                return Err(format!("{row} mesh vertex {p:?} is not finite"));
            }
        }
        let n = r.mesh.vertices.len();
        if let Some(t) = r
            .mesh
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "{row}: mesh triangle {t:?} names a vertex past its {n}"
            ));
        }
    }
    for seg in &map.virtual_obstacles {
        for p in seg {
            coord("virtual obstacle point", &p[..])?;
        }
    }
    for area in &map.turning_areas {
        for p in area {
            coord("turning area vertex", &p[..])?;
        }
    }
    if let Some(g) = &map.grid {
        coord("occupancy grid origin", &g.origin[..])?;
        positive("occupancy grid resolution", g.resolution_m)?;
        cells("the occupancy grid", g.cols, g.rows, g.cells.len())?;
    }
    Ok(())
}

#[derive(Debug, Clone)]
pub struct MapCache {
    path: PathBuf,
}

impl MapCache {
    /// The cache file of agent `id` under `dir`.
    pub fn new(dir: &Path, id: &str) -> Self {
        Self {
            path: dir.join(format!("{id}.vmap")),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The cached map, `Ok(None)` when there is none yet. A corrupt file is an error the caller
    /// logs; it is not deleted, so nothing is lost.
    pub fn load(&self) -> Result<Option<MapResource>, CacheError> {
        let name = self.path.display().to_string();
        if !self.path.exists() {
            return Ok(None);
        }
        // No bigger than the codec accepts for a map: a larger file is refused unread.
        let bytes = vigna_domain::files::read_limited(
            &self.path,
            MapResource::MAX_BYTES as u64,
            "a map cache file",
        )
        .map_err(|e| match e {
            vigna_domain::files::FileError::Io { reason } => CacheError::Io {
                path: name.clone(),
                reason,
            },
            other => CacheError::Corrupt {
                path: name.clone(),
                reason: other.to_string(),
            },
        })?;
        let resource = decode::<MapResource>(&bytes).map_err(|e| CacheError::Corrupt {
            path: name.clone(),
            reason: e.to_string(),
        })?;
        verify(&resource).map_err(|reason| CacheError::Corrupt { path: name, reason })?;
        Ok(Some(resource))
    }

    pub fn store(&self, resource: &MapResource) -> Result<(), CacheError> {
        let name = self.path.display().to_string();
        let io = |e: std::io::Error| CacheError::Io {
            path: name.clone(),
            reason: e.to_string(),
        };
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let bytes = encode(resource).map_err(|e| CacheError::Corrupt {
            path: name.clone(),
            reason: e.to_string(),
        })?;
        let tmp = self.path.with_extension("vmap.tmp");
        std::fs::write(&tmp, &bytes).map_err(io)?;
        std::fs::rename(&tmp, &self.path).map_err(io)?;
        Ok(())
    }
}
