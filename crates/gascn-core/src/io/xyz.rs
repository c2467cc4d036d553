//! Plain text, one point per line: `x y z` or `x y z nx ny nz`, separated by whitespace or
//! commas. `#` starts a comment; blank lines are skipped. Every data line must have the same
//! number of columns as the first.

use std::io::Write;
use std::path::Path;

use super::{clip, show_line, split_line};
use crate::cloud::{Point3, PointCloud};
use crate::error::{Error, Result};

const FORMAT: &str = "XYZ";

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// Reads an XYZ text file.
pub(crate) fn read(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let mut rest = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
    let mut points: Vec<Point3> = Vec::new();
    let mut normals: Vec<Point3> = Vec::new();
    // Column count and line number of the first data line.
    let mut columns: Option<(usize, usize)> = None;
    let mut line_no = 0usize;
    let mut vals = [0f32; 6];
    while !rest.is_empty() {
        let (line, next) = split_line(rest);
        rest = next;
        line_no += 1;
        let bad =
            |what: String| format_err(path, format!("line {line_no}: {what}: {}", show_line(line)));
        let text = std::str::from_utf8(line).map_err(|_| bad("not valid UTF-8 text".to_owned()))?;
        let text = text.split_once('#').map_or(text, |(data, _)| data).trim();
        if text.is_empty() {
            continue;
        }
        let n = if text.contains(',') {
            parse_columns(text.split(',').map(str::trim), &mut vals)
        } else {
            parse_columns(text.split_ascii_whitespace(), &mut vals)
        }
        .map_err(bad)?;
        match columns {
            None if n == 3 || n == 6 => columns = Some((n, line_no)),
            None => {
                return Err(bad(format!(
                    "{n} columns; expected 3 (x y z) or 6 (x y z nx ny nz)"
                )))
            }
            Some((c, first)) if c != n => {
                return Err(bad(format!("{n} columns, but line {first} has {c}")));
            }
            Some(_) => {}
        }
        points.push([vals[0], vals[1], vals[2]]);
        if n == 6 {
            normals.push([vals[3], vals[4], vals[5]]);
        }
    }
    let has_normals = matches!(columns, Some((6, _)));
    Ok(PointCloud {
        points,
        normals: has_normals.then_some(normals),
        colors: None,
    })
}

/// Parses the columns of one line into `vals` (the first six); returns how many there are.
fn parse_columns<'a>(
    tokens: impl Iterator<Item = &'a str>,
    vals: &mut [f32; 6],
) -> Result<usize, String> {
    let mut n = 0usize;
    for tok in tokens {
        if tok.is_empty() {
            return Err("an empty column".to_owned());
        }
        if n < 6 {
            vals[n] = tok
                .parse::<f32>()
                .map_err(|_| format!("`{}` is not a number", clip(tok, 30)))?;
        }
        n += 1;
    }
    Ok(n)
}

/// Writes `cloud` (already validated by the caller): 3 columns, or 6 with normals.
pub(crate) fn write(w: &mut impl Write, cloud: &PointCloud, path: &Path) -> Result<()> {
    let io = |e| Error::io(path, e);
    // `{}` prints the shortest text that parses back to the same f32.
    match &cloud.normals {
        Some(normals) => {
            for (p, n) in cloud.points.iter().zip(normals) {
                writeln!(w, "{} {} {} {} {} {}", p[0], p[1], p[2], n[0], n[1], n[2]).map_err(io)?;
            }
        }
        None => {
            for p in &cloud.points {
                writeln!(w, "{} {} {}", p[0], p[1], p[2]).map_err(io)?;
            }
        }
    }
    Ok(())
}
