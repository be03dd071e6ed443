//! The wire: every message vigna sends ([`messages`], one module per direction), the one codec
//! that turns them into bytes ([`codec`]: postcard behind a version byte), and the one module
//! that builds zenoh keys ([`keys`]), and the JSON writer every JSON output goes through
//! ([`json`]: no `-0.0`). No zenoh and no async here: the runtimes hand bytes in and
//! out.

pub mod codec;
pub mod json;
pub mod keys;
pub mod messages;

pub use codec::{CodecError, WIRE_VERSION, WireMessage, decode, encode, to_json};
pub use keys::{AgentKey, FleetKeys, MapSelector, wants_json};

use sha2::{Digest, Sha256};
use vigna_domain::VineyardMap;

/// Hex SHA-256 of a map's content: its postcard encoding with the version number set to 0, so
/// the same content published under two versions has the same hash.
pub fn map_hash(map: &VineyardMap) -> String {
    let mut unversioned = map.clone();
    unversioned.version = 0;
    let bytes = postcard::to_stdvec(&unversioned).unwrap_or_default();
    hex::encode(Sha256::digest(&bytes))
}

#[cfg(test)]
mod golden;
