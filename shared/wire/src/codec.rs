//! The one codec: postcard with a leading version byte.
//!
//! `encode` writes `[WIRE_VERSION] ++ postcard(msg)`. `decode` refuses an empty payload, an
//! unknown version, a payload larger than the message type allows, bytes postcard cannot read,
//! and any byte left over after the message. Every message type implements [`WireMessage`].

use serde::{Serialize, de::DeserializeOwned};

/// The format version written in front of every payload.
pub const WIRE_VERSION: u8 = 3;

/// A type that travels on the wire.
pub trait WireMessage: Serialize + DeserializeOwned {
    /// A short name for logs and errors.
    const NAME: &'static str;
    /// The largest encoded payload accepted for this type, version byte included.
    const MAX_BYTES: usize;
}

/// Why a payload was refused.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum CodecError {
    #[error("{what}: empty payload")]
    Empty { what: &'static str },
    #[error("{what}: unknown wire version {found} (this build speaks {WIRE_VERSION})")]
    UnknownVersion { what: &'static str, found: u8 },
    #[error("{what}: payload of {len} bytes is over the {max}-byte limit")]
    TooLarge {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{what}: cannot decode: {reason}")]
    Malformed { what: &'static str, reason: String },
    #[error("{what}: {extra} trailing bytes after the message")]
    TrailingBytes { what: &'static str, extra: usize },
    #[error("{what}: cannot encode: {reason}")]
    Encode { what: &'static str, reason: String },
}

pub fn encode<T: WireMessage>(msg: &T) -> Result<Vec<u8>, CodecError> {
    let mut out = vec![WIRE_VERSION];
    let body = postcard::to_stdvec(msg).map_err(|e| CodecError::Encode {
        what: T::NAME,
        reason: e.to_string(),
    })?;
    out.extend_from_slice(&body);
    if out.len() > T::MAX_BYTES {
        return Err(CodecError::TooLarge {
            what: T::NAME,
            len: out.len(),
            max: T::MAX_BYTES,
        });
    }
    Ok(out)
}

pub fn decode<T: WireMessage>(bytes: &[u8]) -> Result<T, CodecError> {
    let what = T::NAME;
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty { what })?;
    if version != WIRE_VERSION {
        return Err(CodecError::UnknownVersion {
            what,
            found: version,
        });
    }
    if bytes.len() > T::MAX_BYTES {
        return Err(CodecError::TooLarge {
            what,
            len: bytes.len(),
            max: T::MAX_BYTES,
        });
    }
    let (msg, rest) = postcard::take_from_bytes::<T>(body).map_err(|e| CodecError::Malformed {
        what,
        reason: e.to_string(),
    })?;
    if !rest.is_empty() {
        return Err(CodecError::TrailingBytes {
            what,
            extra: rest.len(),
        });
    }
    Ok(msg)
}

/// The same message as JSON, for `?format=json` replies (through [`crate::json`]).
pub fn to_json<T: WireMessage>(msg: &T) -> Result<Vec<u8>, CodecError> {
    crate::json::to_vec(msg).map_err(|e| CodecError::Encode {
        what: T::NAME,
        reason: e.to_string(),
    })
}
