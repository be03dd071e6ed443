//! QGC WPL 110 (`.waypoints`): the header line `QGC WPL 110`, then one item a line with 12
//! fields; row 0 is home. Written with tabs and LF, read with any whitespace, CRLF or LF, blank
//! lines and `#` comments.

use super::{Mission, MissionError, MissionFormat, MissionItem, check_size, is_home_row};

fn fmt_num(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => format!("{:.decimals$}", 0.0),
    }
}

/// Writes the mission's sequence (home first) as QGC WPL 110, LF line endings. A `.plan`
/// without a home position cannot be written (row 0 must be home).
pub fn to_wpl(mission: &Mission) -> Result<String, MissionError> {
    if mission.format == MissionFormat::QgcPlan && mission.home.is_none() {
        return Err(MissionError::Invalid(
            "a WPL file needs a home row and the .plan has no plannedHomePosition".into(),
        ));
    }
    let mut s = String::from("QGC WPL 110\n");
    for it in mission.sequence() {
        let p: Vec<String> = it.params.iter().map(|&v| fmt_num(v, 6)).collect();
        s.push_str(&format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            it.seq,
            u8::from(it.current),
            it.frame,
            it.command,
            p[0],
            p[1],
            p[2],
            p[3],
            fmt_num(it.x, 8),
            fmt_num(it.y, 8),
            fmt_num(it.z, 6),
            u8::from(it.autocontinue),
        ));
    }
    Ok(s)
}

const WPL_FIELDS: [&str; 12] = [
    "index",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x/lat",
    "y/lon",
    "z/alt",
    "autocontinue",
];

fn parse_int(line: usize, field: usize, text: &str, max: u64) -> Result<u64, MissionError> {
    let bad = || MissionError::Field {
        line,
        field: WPL_FIELDS[field],
        kind: "integer",
        text: text.to_string(),
    };
    let v = match text.parse::<u64>() {
        Ok(v) => v,
        // Some writers print integers as floats ("1.000000").
        Err(_) => {
            let f = text.parse::<f64>().map_err(|_| bad())?;
            if f.fract() != 0.0 || !(0.0..=max as f64).contains(&f) {
                return Err(bad());
            }
            f as u64
        }
    };
    if v > max {
        return Err(bad());
    }
    Ok(v)
}

fn parse_float(line: usize, field: usize, text: &str) -> Result<Option<f64>, MissionError> {
    let v = text.parse::<f64>().map_err(|_| MissionError::Field {
        line,
        field: WPL_FIELDS[field],
        kind: "number",
        text: text.to_string(),
    })?;
    if v.is_nan() {
        Ok(None)
    } else if v.is_finite() {
        Ok(Some(v))
    } else {
        Err(MissionError::Field {
            line,
            field: WPL_FIELDS[field],
            kind: "finite number",
            text: text.to_string(),
        })
    }
}

/// Reads a QGC WPL 110 file.
pub fn parse_wpl(text: &str) -> Result<Mission, MissionError> {
    check_size(text)?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (hline, header) = loop {
        match lines.next() {
            None => return Err(MissionError::Empty),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((n, l)) => break (n, l.trim()),
        }
    };
    if header.split_whitespace().collect::<Vec<_>>() != ["QGC", "WPL", "110"] {
        return Err(MissionError::Header {
            line: hline,
            found: header.to_string(),
        });
    }
    let mut items = Vec::new();
    for (n, l) in lines {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 12 {
            return Err(MissionError::FieldCount {
                line: n,
                found: f.len(),
            });
        }
        let flag = |i: usize| parse_int(n, i, f[i], 1).map(|v| v == 1);
        items.push(MissionItem {
            seq: parse_int(n, 0, f[0], u64::from(u32::MAX))? as u32,
            current: flag(1)?,
            frame: parse_int(n, 2, f[2], u64::from(u8::MAX))? as u8,
            command: parse_int(n, 3, f[3], u64::from(u16::MAX))? as u16,
            params: [
                parse_float(n, 4, f[4])?,
                parse_float(n, 5, f[5])?,
                parse_float(n, 6, f[6])?,
                parse_float(n, 7, f[7])?,
            ],
            x: parse_float(n, 8, f[8])?,
            y: parse_float(n, 9, f[9])?,
            z: parse_float(n, 10, f[10])?,
            autocontinue: flag(11)?,
        });
    }
    let home = items.first().filter(|it| is_home_row(it)).map(|it| {
        [
            it.x.unwrap_or(0.0),
            it.y.unwrap_or(0.0),
            it.z.unwrap_or(0.0),
        ]
    });
    Ok(Mission {
        format: MissionFormat::Wpl110,
        items,
        home,
        cruise_speed_mps: None,
        hover_speed_mps: None,
        firmware_type: None,
        vehicle_type: None,
    })
}
