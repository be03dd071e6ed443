//! XYZ and CSV text, line by line: an optional header naming the columns, the delimiter detected
//! from the first line.

use std::io::BufRead;

use super::{
    CloudFormat, ReadError, ReadLimits, ReadOutcome, ReadProblem, err, push_checked,
    read_line_limited,
};
use crate::cloud::PointCloud;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Delim {
    Comma,
    Semicolon,
    Tab,
    Space,
}

fn split<'a>(line: &'a str, d: Delim) -> Box<dyn Iterator<Item = &'a str> + 'a> {
    match d {
        Delim::Comma => Box::new(line.split(',').map(str::trim)),
        Delim::Semicolon => Box::new(line.split(';').map(str::trim)),
        Delim::Tab => Box::new(line.split('\t').map(str::trim)),
        Delim::Space => Box::new(line.split_ascii_whitespace()),
    }
}

/// Reads XYZ / CSV text: an optional header naming `x`, `y`, `z` (case-insensitive, `//X` as
/// CloudCompare writes it is accepted), the delimiter detected from the first line (comma,
/// semicolon, tab or whitespace), `#` and `//` comment lines and blank lines skipped.
/// Within the default [`ReadLimits`].
pub fn read_text<R: BufRead>(r: R, name: &str) -> Result<ReadOutcome, ReadError> {
    read_text_with(r, name, &ReadLimits::DEFAULT)
}

/// [`read_text`] within `limits`.
pub fn read_text_with<R: BufRead>(
    mut r: R,
    name: &str,
    limits: &ReadLimits,
) -> Result<ReadOutcome, ReadError> {
    let mut raw = Vec::new();
    let mut line_no = 0usize;
    let mut delim = None;
    let mut cols = [0usize, 1, 2];
    let mut need = 3;
    let mut cloud: Option<PointCloud> = None;
    let mut count: u64 = 0;
    let mut vals = [0.0f64; 3];
    loop {
        line_no += 1;
        match read_line_limited(&mut r, &mut raw, limits.max_line_bytes) {
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(Some(e)) => return Err(err(name, ReadProblem::Io(e.to_string()))),
            Err(None) => {
                return Err(err(
                    name,
                    ReadProblem::LineTooLong {
                        line: line_no,
                        max: limits.max_line_bytes,
                    },
                ));
            }
        }
        let line = std::str::from_utf8(&raw).map_err(|e| {
            err(
                name,
                ReadProblem::Parse {
                    line: line_no,
                    msg: format!("not UTF-8 text (byte {})", e.valid_up_to() + 1),
                },
            )
        })?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || (t.starts_with("//") && delim.is_some()) {
            continue;
        }
        let d = match delim {
            Some(d) => d,
            None => {
                let d = if t.contains(',') {
                    Delim::Comma
                } else if t.contains(';') {
                    Delim::Semicolon
                } else if t.contains('\t') {
                    Delim::Tab
                } else {
                    Delim::Space
                };
                delim = Some(d);
                let toks: Vec<&str> = split(t, d).collect();
                let numeric = toks.iter().all(|s| s.parse::<f64>().is_ok());
                if numeric && toks.len() < 3 {
                    return Err(err(
                        name,
                        ReadProblem::Parse {
                            line: line_no,
                            msg: format!("expected at least 3 columns, got {}", toks.len()),
                        },
                    ));
                }
                if !numeric {
                    let names: Vec<String> = toks
                        .iter()
                        .map(|s| {
                            s.trim_matches(|c| c == '/' || c == '"' || c == '\'')
                                .to_ascii_lowercase()
                        })
                        .collect();
                    for (k, want) in ["x", "y", "z"].iter().enumerate() {
                        cols[k] = names
                            .iter()
                            .position(|n| n == want)
                            .ok_or_else(|| err(name, ReadProblem::NoCoordinate(want)))?;
                    }
                    need = cols.iter().max().copied().unwrap_or(2) + 1;
                    continue;
                }
                d
            }
        };
        let mut got = 0;
        for (k, tokn) in split(t, d).enumerate().take(need) {
            for c in 0..3 {
                if cols[c] == k {
                    vals[c] = tokn.parse::<f64>().map_err(|_| {
                        err(
                            name,
                            ReadProblem::Parse {
                                line: line_no,
                                msg: format!("cannot parse {tokn:?} as a number"),
                            },
                        )
                    })?;
                }
            }
            got = k + 1;
        }
        if got < need {
            return Err(err(
                name,
                ReadProblem::Parse {
                    line: line_no,
                    msg: format!("expected at least {need} columns, got {got}"),
                },
            ));
        }
        if count >= limits.max_points {
            return Err(err(
                name,
                ReadProblem::TooManyPoints {
                    count: count + 1,
                    max: limits.max_points,
                },
            ));
        }
        push_checked(&mut cloud, vals, count, name, 0)?;
        count += 1;
    }
    let mut cloud = cloud.ok_or_else(|| err(name, ReadProblem::Empty))?;
    cloud.shrink_to_fit();
    Ok(ReadOutcome {
        cloud,
        format: CloudFormat::Text,
        declared_points: None,
        warnings: vec![],
    })
}
