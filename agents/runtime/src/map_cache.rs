//! The agent's on-disk copy of the map: the last verified version, so the agent can start and
//! work when the coordinator cannot be reached. Written atomically (temp file, then rename).

use std::path::{Path, PathBuf};

use vigna_wire::messages::MapResource;
use vigna_wire::{decode, encode, map_hash};

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("map cache {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("map cache {path}: {reason}")]
    Corrupt { path: String, reason: String },
}

/// A map whose hash does not match its content is refused.
pub fn verify(resource: &MapResource) -> Result<(), String> {
    let actual = map_hash(&resource.map);
    if actual == resource.hash {
        Ok(())
    } else {
        Err(format!(
            "map v{} hash mismatch: announced {}, content {}",
            resource.map.version, resource.hash, actual
        ))
    }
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
        let bytes = match std::fs::read(&self.path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                return Err(CacheError::Io {
                    path: name,
                    reason: e.to_string(),
                });
            }
        };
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
