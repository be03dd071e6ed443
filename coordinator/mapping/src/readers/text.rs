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
    let mut columns: Option<Columns> = None;
    let mut cloud: Option<PointCloud> = None;
    let mut count: u64 = 0;
    let mut vals = [0.0f64; 3];
    while let Some(line) = next_line(&mut r, &mut raw, &mut line_no, name, limits.max_line_bytes)? {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || (t.starts_with("//") && columns.is_some()) {
            continue;
        }
        let c = match columns {
            Some(c) => c,
            None => {
                let (c, header) = first_line_columns(t, line_no, name)?;
                columns = Some(c);
                if header {
                    continue;
                }
                c
            }
        };
        parse_record(t, &c, line_no, name, &mut vals)?;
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

/// The next line of the input as text (`None` at its end), `line_no` its number.
fn next_line<'a, R: BufRead>(
    r: &mut R,
    raw: &'a mut Vec<u8>,
    line_no: &mut usize,
    name: &str,
    max: usize,
) -> Result<Option<&'a str>, ReadError> {
    *line_no += 1;
    match read_line_limited(r, raw, max) {
        Ok(Some(_)) => {}
        Ok(None) => return Ok(None),
        Err(Some(e)) => return Err(err(name, ReadProblem::Io(e.to_string()))),
        Err(None) => {
            return Err(err(
                name,
                ReadProblem::LineTooLong {
                    line: *line_no,
                    max,
                },
            ));
        }
    }
    let line = std::str::from_utf8(raw).map_err(|e| {
        err(
            name,
            ReadProblem::Parse {
                line: *line_no,
                msg: format!("not UTF-8 text (byte {})", e.valid_up_to() + 1),
            },
        )
    })?;
    Ok(Some(line))
}

/// How the lines of a text cloud are laid out.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Columns {
    delim: Delim,
    /// The columns of x, y and z.
    cols: [usize; 3],
    /// The columns a data line must have.
    need: usize,
}

/// The layout from the first line that is neither blank nor a comment (`t`, trimmed): the
/// delimiter it uses, and the coordinates' columns from it when it is a header (not all
/// numbers, then also `true`), or the first three.
fn first_line_columns(t: &str, line_no: usize, name: &str) -> Result<(Columns, bool), ReadError> {
    let d = if t.contains(',') {
        Delim::Comma
    } else if t.contains(';') {
        Delim::Semicolon
    } else if t.contains('\t') {
        Delim::Tab
    } else {
        Delim::Space
    };
    let mut cols = [0usize, 1, 2];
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
        let need = cols.iter().max().copied().unwrap_or(2) + 1;
        return Ok((
            Columns {
                delim: d,
                cols,
                need,
            },
            true,
        ));
    }
    Ok((
        Columns {
            delim: d,
            cols,
            need: 3,
        },
        false,
    ))
}

/// Reads a data line's x, y and z into `vals`.
fn parse_record(
    t: &str,
    c: &Columns,
    line_no: usize,
    name: &str,
    vals: &mut [f64; 3],
) -> Result<(), ReadError> {
    let mut got = 0;
    for (k, tokn) in split(t, c.delim).enumerate().take(c.need) {
        for q in 0..3 {
            if c.cols[q] == k {
                vals[q] = tokn.parse::<f64>().map_err(|_| {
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
    if got < c.need {
        return Err(err(
            name,
            ReadProblem::Parse {
                line: line_no,
                msg: format!("expected at least {} columns, got {got}", c.need),
            },
        ));
    }
    Ok(())
}
