//! Reading a whole input file with a size limit, so that a config, scenario, mission or boundary
//! file that is far bigger than any real one is refused with a clear error instead of being read
//! into memory.

use std::io::Read;
use std::path::Path;

/// Why a file was not read. Displayed on one line, after the caller's `path: `.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FileError {
    #[error("{reason}")]
    Io { reason: String },
    #[error("file of {len} bytes is over the {max}-byte limit for {what}")]
    TooLarge {
        what: &'static str,
        len: u64,
        max: u64,
    },
    #[error("not UTF-8 text (byte {at})")]
    NotText { at: usize },
}

/// The whole file, at most `max` bytes (a file that grows while it is read is cut at `max + 1`
/// bytes and refused all the same). `what` names the kind of file in the error.
pub fn read_limited(path: &Path, max: u64, what: &'static str) -> Result<Vec<u8>, FileError> {
    let io = |e: std::io::Error| FileError::Io {
        reason: e.to_string(),
    };
    let f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    if len > max {
        return Err(FileError::TooLarge { what, len, max });
    }
    let mut out = Vec::with_capacity(len as usize);
    let read = f.take(max + 1).read_to_end(&mut out).map_err(io)? as u64;
    if read > max {
        return Err(FileError::TooLarge {
            what,
            len: read,
            max,
        });
    }
    Ok(out)
}

/// [`read_limited`] for a text file.
pub fn read_text_limited(path: &Path, max: u64, what: &'static str) -> Result<String, FileError> {
    String::from_utf8(read_limited(path, max, what)?).map_err(|e| FileError::NotText {
        at: e.utf8_error().valid_up_to() + 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_over_the_limit_are_refused_naming_it() {
        let dir = std::env::temp_dir().join(format!("vigna-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.toml");
        std::fs::write(&p, "x = 1\n").unwrap();
        assert_eq!(read_text_limited(&p, 6, "a test").unwrap(), "x = 1\n");
        let e = read_text_limited(&p, 5, "a test").unwrap_err();
        assert_eq!(
            e,
            FileError::TooLarge {
                what: "a test",
                len: 6,
                max: 5
            }
        );
        assert_eq!(
            e.to_string(),
            "file of 6 bytes is over the 5-byte limit for a test"
        );
        std::fs::write(&p, b"ok\xff").unwrap();
        assert_eq!(
            read_text_limited(&p, 10, "a test").unwrap_err(),
            FileError::NotText { at: 3 }
        );
        assert!(matches!(
            read_text_limited(&dir.join("missing"), 10, "a test"),
            Err(FileError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
