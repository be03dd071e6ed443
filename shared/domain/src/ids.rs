//! Validated identifiers for fleets, agents and tasks.
//!
//! An id is 1–63 characters of lowercase ASCII letters, digits and `-`, starting with a letter
//! or digit, so it can never carry a zenoh key-expression metacharacter (`/ * $ @ ? #`) into a key.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Why an id was refused.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum IdError {
    #[error("{kind} id is empty")]
    Empty { kind: &'static str },
    #[error("{kind} id {id:?} is longer than 63 characters")]
    TooLong { kind: &'static str, id: String },
    #[error(
        "{kind} id {id:?} has {bad:?} at position {at}: only lowercase letters, digits and '-' are allowed"
    )]
    BadChar {
        kind: &'static str,
        id: String,
        bad: char,
        at: usize,
    },
    #[error("{kind} id {id:?} must start with a letter or a digit")]
    LeadingDash { kind: &'static str, id: String },
}

fn check(kind: &'static str, id: &str) -> Result<(), IdError> {
    if id.is_empty() {
        return Err(IdError::Empty { kind });
    }
    if id.len() > 63 {
        return Err(IdError::TooLong {
            kind,
            id: id.to_owned(),
        });
    }
    if let Some((at, bad)) = id
        .chars()
        .enumerate()
        .find(|(_, c)| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-'))
    {
        return Err(IdError::BadChar {
            kind,
            id: id.to_owned(),
            bad,
            at,
        });
    }
    if id.starts_with('-') {
        return Err(IdError::LeadingDash {
            kind,
            id: id.to_owned(),
        });
    }
    Ok(())
}

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(String);

        impl $name {
            pub fn new(id: impl Into<String>) -> Result<Self, IdError> {
                let id = id.into();
                check($kind, &id)?;
                Ok(Self(id))
            }

            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl FromStr for $name {
            type Err = IdError;
            fn from_str(s: &str) -> Result<Self, IdError> {
                Self::new(s)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl fmt::Debug for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{}({:?})", stringify!($name), self.0)
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(&self.0)
            }
        }

        /// Deserialising validates too: an id off the wire or from a file is checked like any other.
        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                Self::new(s).map_err(serde::de::Error::custom)
            }
        }
    };
}

id_type!(
    /// The name of a fleet: the second segment of every key (`vigna/FLEET/...`).
    FleetId, "fleet"
);
id_type!(
    /// The name of one vehicle's agent process.
    AgentId, "agent"
);
id_type!(
    /// The id of a task (a survey grid, an inter-row pass).
    TaskId, "task"
);

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn accepts_plain_ids_and_refuses_metacharacters() {
        assert!(AgentId::new("ugv-1").is_ok());
        assert!(FleetId::new("demo").is_ok());
        for bad in [
            "", "UGV", "a/b", "a*", "$x", "a@b", "q?", "a b", "-x", "é", "a#b",
        ] {
            assert!(AgentId::new(bad).is_err(), "{bad:?} accepted");
        }
        let e = AgentId::new("ugv/1").unwrap_err().to_string();
        assert!(e.contains("'/'") && e.contains("position 3"), "{e}");
    }

    #[test]
    fn deserialising_validates() {
        let ok: AgentId = serde_json::from_str("\"quad-2\"").unwrap();
        assert_eq!(ok.as_str(), "quad-2");
        assert!(serde_json::from_str::<AgentId>("\"quad/*\"").is_err());
    }

    proptest! {
        #[test]
        fn valid_ids_never_contain_key_metacharacters(s in "\\PC{0,70}") {
            if let Ok(id) = TaskId::new(s) {
                prop_assert!(!id.as_str().contains(['/', '*', '$', '@', '?', '#', ' ']));
                prop_assert!(!id.as_str().is_empty() && id.as_str().len() <= 63);
            }
        }
    }
}
