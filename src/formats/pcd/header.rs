//! The PCD header: keywords, fields, size and layout checks.

use super::{DataKind, PcdError, PcdField, PcdHeader};

/// Parse only the header. Returns it, the byte offset where the data starts and the (1-based)
/// line number of the `DATA` line.
pub fn parse_header(bytes: &[u8], name: &str) -> Result<(PcdHeader, usize, usize), PcdError> {
    let herr = |line: usize, msg: String| PcdError::Header {
        file: name.to_string(),
        line,
        msg,
    };
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut version = String::from("0.7");
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<char>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let mut width: Option<u32> = None;
    let mut height: Option<u32> = None;
    let mut viewpoint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut points: Option<usize> = None;
    loop {
        if pos >= bytes.len() {
            return Err(herr(
                line_no.max(1),
                "end of file before the DATA line".into(),
            ));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(bytes.len());
        line_no += 1;
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let line = std::str::from_utf8(raw)
            .map_err(|_| herr(line_no, "header line is not text".into()))?
            .trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut toks = line.split_whitespace();
        let key = toks.next().unwrap_or_default();
        let rest: Vec<&str> = toks.collect();
        let one = |what: &str| -> Result<&str, PcdError> {
            match rest.as_slice() {
                [v] => Ok(v),
                _ => Err(herr(
                    line_no,
                    format!("{what} needs exactly one value, got '{}'", rest.join(" ")),
                )),
            }
        };
        let uint = |what: &str, v: &str| -> Result<usize, PcdError> {
            v.parse::<usize>().map_err(|_| {
                herr(
                    line_no,
                    format!("{what}: '{v}' is not a non-negative integer"),
                )
            })
        };
        // WIDTH and HEIGHT: one integer that fits a u32.
        let dim = |what: &str| -> Result<u32, PcdError> {
            let v = one(what)?;
            uint(what, v)?
                .try_into()
                .map_err(|_| herr(line_no, format!("{what} {v} too large")))
        };
        match key.to_ascii_uppercase().as_str() {
            "VERSION" => version = one("VERSION")?.to_string(),
            "FIELDS" | "COLUMNS" => {
                if rest.is_empty() {
                    return Err(herr(line_no, "FIELDS lists no fields".into()));
                }
                names = Some(rest.iter().map(|s| s.to_string()).collect());
            }
            "SIZE" => {
                let v = rest
                    .iter()
                    .map(|s| {
                        let n = uint("SIZE", s)?;
                        if matches!(n, 1 | 2 | 4 | 8) {
                            Ok(n)
                        } else {
                            Err(herr(line_no, format!("SIZE {n} is not 1, 2, 4 or 8")))
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                sizes = Some(v);
            }
            "TYPE" => {
                let v = rest
                    .iter()
                    .map(|s| match *s {
                        "I" | "U" | "F" => Ok(s.chars().next().unwrap_or('F')),
                        _ => Err(herr(line_no, format!("TYPE '{s}' is not I, U or F"))),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                types = Some(v);
            }
            "COUNT" => {
                let v = rest
                    .iter()
                    .map(|s| {
                        let n = uint("COUNT", s)?;
                        if n == 0 || n > 1 << 20 {
                            Err(herr(line_no, format!("COUNT {n} out of range")))
                        } else {
                            Ok(n)
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                counts = Some(v);
            }
            "WIDTH" => width = Some(dim("WIDTH")?),
            "HEIGHT" => height = Some(dim("HEIGHT")?),
            "VIEWPOINT" => {
                if rest.len() != 7 {
                    return Err(herr(line_no, "VIEWPOINT needs 7 numbers".into()));
                }
                for (k, s) in rest.iter().enumerate() {
                    viewpoint[k] = s
                        .parse::<f64>()
                        .map_err(|_| herr(line_no, format!("VIEWPOINT: '{s}' is not a number")))?;
                }
            }
            "POINTS" => points = Some(uint("POINTS", one("POINTS")?)?),
            "DATA" => {
                let kind = match one("DATA")?.to_ascii_lowercase().as_str() {
                    "ascii" => DataKind::Ascii,
                    "binary" => DataKind::Binary,
                    "binary_compressed" => DataKind::BinaryCompressed,
                    other => {
                        return Err(herr(line_no, format!("unknown DATA kind '{other}'")));
                    }
                };
                let names = names.ok_or_else(|| herr(line_no, "no FIELDS line".into()))?;
                let n = names.len();
                let sizes = sizes.ok_or_else(|| herr(line_no, "no SIZE line".into()))?;
                let types = types.ok_or_else(|| herr(line_no, "no TYPE line".into()))?;
                let counts = counts.unwrap_or_else(|| vec![1; n]);
                if sizes.len() != n || types.len() != n || counts.len() != n {
                    return Err(herr(
                        line_no,
                        format!(
                            "{n} FIELDS but {} SIZE, {} TYPE and {} COUNT entries",
                            sizes.len(),
                            types.len(),
                            counts.len()
                        ),
                    ));
                }
                let fields: Vec<PcdField> = (0..n)
                    .map(|i| PcdField {
                        name: names[i].clone(),
                        size: sizes[i],
                        kind: types[i],
                        count: counts[i],
                    })
                    .collect();
                for f in &fields {
                    if f.kind == 'F' && !matches!(f.size, 4 | 8) {
                        return Err(herr(
                            line_no,
                            format!("field '{}': float of size {}", f.name, f.size),
                        ));
                    }
                }
                let width = width.ok_or_else(|| herr(line_no, "no WIDTH line".into()))?;
                let height = height.unwrap_or(1);
                let wh = width as usize * height as usize;
                let points = points.unwrap_or(wh);
                if points != wh {
                    return Err(herr(
                        line_no,
                        format!("POINTS {points} != WIDTH {width} x HEIGHT {height}"),
                    ));
                }
                let header = PcdHeader {
                    version,
                    fields,
                    width,
                    height,
                    viewpoint,
                    points,
                    data: kind,
                };
                return Ok((header, pos, line_no));
            }
            other => return Err(herr(line_no, format!("unknown header keyword '{other}'"))),
        }
    }
}
