//! OFF (Object File Format, Geomview), ASCII.
//!
//! Hand-written: the OFF crates on crates.io are small, unmaintained, and either panic on
//! malformed counts or allocate what the counts line claims; the format is a few lines of
//! grammar, and writing it here lets every error carry a line number.
//!
//! Grammar read: an optional header keyword (`OFF`, with any of the `ST`, `C`, `N` prefixes;
//! the counts may follow on the same line), a counts line `V F [E]`, `V` vertex lines
//! `x y z [extra values...]` and `F` face lines `n i0 ... i(n-1) [colour values...]`.
//! `#` starts a comment anywhere; blank lines are skipped. `4OFF`, `nOFF` and `OFF BINARY` are
//! refused as unsupported.

use std::io::Write;
use std::path::Path;

use super::{fan_triangulate, RawMesh, TriMesh};
use crate::error::{Error, Result};
use crate::io::{clip, show_line};

const FORMAT: &str = "OFF";

fn format_err(path: &Path, problem: impl Into<String>) -> Error {
    Error::format(path, FORMAT, problem)
}

/// The non-empty lines of the file after removing comments, with their 1-based line numbers.
struct Lines<'a> {
    rest: &'a [u8],
    line_no: usize,
    path: &'a Path,
}

impl<'a> Lines<'a> {
    /// The next line with content, as text without its comment; `None` at the end.
    fn next_line(&mut self) -> Result<Option<(usize, &'a str)>> {
        while !self.rest.is_empty() {
            let (line, rest) = crate::io::split_line(self.rest);
            self.rest = rest;
            self.line_no += 1;
            let line = match line.iter().position(|&b| b == b'#') {
                Some(i) => &line[..i],
                None => line,
            };
            let text = std::str::from_utf8(line).map_err(|_| {
                format_err(
                    self.path,
                    format!("line {}: not text: {}", self.line_no, show_line(line)),
                )
            })?;
            if !text.trim().is_empty() {
                return Ok(Some((self.line_no, text)));
            }
        }
        Ok(None)
    }

    /// How many lines with content remain (an upper bound on the records still to come),
    /// counted without allocating.
    fn remaining(&self) -> usize {
        self.rest
            .split(|&b| b == b'\n')
            .filter(|l| {
                let l = match l.iter().position(|&b| b == b'#') {
                    Some(i) => &l[..i],
                    None => l,
                };
                !l.trim_ascii().is_empty()
            })
            .count()
    }
}

/// Whether `word` is an OFF header keyword we read, or one we know and refuse.
enum Keyword {
    Off,
    Unsupported(String),
    Other,
}

fn keyword(word: &str) -> Keyword {
    let Some(prefix) = word.strip_suffix("OFF") else {
        return Keyword::Other;
    };
    // Any combination of the texture, colour and normal prefixes, in the usual order.
    let rest = prefix.strip_prefix("ST").unwrap_or(prefix);
    let rest = rest.strip_prefix('C').unwrap_or(rest);
    let rest = rest.strip_prefix('N').unwrap_or(rest);
    match rest {
        "" => Keyword::Off,
        "4" | "n" => Keyword::Unsupported(format!("`{word}` (only 3D OFF files are read)")),
        _ => Keyword::Other,
    }
}

/// Parses a count or index token as a non-negative integer.
fn parse_index(tok: &str) -> Option<usize> {
    tok.parse::<usize>().ok()
}

/// Reads the header keyword line and the counts `(V, F)`.
fn read_counts(lines: &mut Lines<'_>, path: &Path) -> Result<(usize, usize)> {
    let Some((mut no, mut text)) = lines.next_line()? else {
        return Err(format_err(path, "the file is empty"));
    };
    let mut toks: Vec<&str> = text.split_ascii_whitespace().collect();
    match toks.first().map(|w| keyword(w)) {
        Some(Keyword::Off) => {
            if toks.get(1) == Some(&"BINARY") {
                return Err(Error::Unsupported {
                    path: path.to_owned(),
                    what: "binary OFF".to_owned(),
                });
            }
            toks.remove(0);
            if toks.is_empty() {
                // The counts are on the next line, as usual.
                let Some((n, t)) = lines.next_line()? else {
                    return Err(format_err(path, "the file ends after the `OFF` line"));
                };
                (no, text) = (n, t);
                toks = text.split_ascii_whitespace().collect();
            }
        }
        Some(Keyword::Unsupported(what)) => {
            return Err(Error::Unsupported {
                path: path.to_owned(),
                what,
            })
        }
        // Some writers omit the keyword; then the first line must be the counts.
        _ => {}
    }
    let bad = || {
        format_err(
            path,
            format!(
                "line {no}: expected the counts `VERTICES FACES EDGES`, found `{}`",
                clip(text.trim(), 60)
            ),
        )
    };
    if !(2..=3).contains(&toks.len()) {
        return Err(bad());
    }
    let v = parse_index(toks[0]).ok_or_else(bad)?;
    let f = parse_index(toks[1]).ok_or_else(bad)?;
    if toks.len() == 3 {
        parse_index(toks[2]).ok_or_else(bad)?;
    }
    Ok((v, f))
}

/// Reads an OFF mesh.
pub(super) fn read(bytes: &[u8], path: &Path) -> Result<RawMesh> {
    let mut lines = Lines {
        rest: bytes,
        line_no: 0,
        path,
    };
    let (n_vertices, n_faces) = read_counts(&mut lines, path)?;
    // Every vertex and face takes a line: check the counts against the lines before allocating.
    let available = lines.remaining();
    if n_vertices
        .checked_add(n_faces)
        .is_none_or(|n| n > available)
    {
        return Err(format_err(
            path,
            format!(
                "truncated: the counts line declares {n_vertices} vertices and {n_faces} faces, \
                 but only {available} lines follow"
            ),
        ));
    }
    if n_vertices > u32::MAX as usize {
        return Err(Error::Unsupported {
            path: path.to_owned(),
            what: format!("{n_vertices} vertices (at most 2^32 - 1)"),
        });
    }
    let mut vertices = Vec::with_capacity(n_vertices);
    let mut vertex_lines = Vec::with_capacity(n_vertices);
    for i in 0..n_vertices {
        let (no, text) = next_record(&mut lines, "vertex", i, path)?;
        vertices.push(parse_vertex(text, no, path)?);
        vertex_lines.push(no);
    }
    let mut triangles = Vec::with_capacity(n_faces);
    let mut corners = Vec::new();
    for i in 0..n_faces {
        let (no, text) = next_record(&mut lines, "face", i, path)?;
        parse_face(text, no, n_vertices, &mut corners, path)?;
        fan_triangulate(&corners, &mut triangles);
    }
    Ok(RawMesh {
        vertices,
        triangles,
        vertex_lines: Some(vertex_lines),
    })
}

fn next_record<'a>(
    lines: &mut Lines<'a>,
    what: &str,
    i: usize,
    path: &Path,
) -> Result<(usize, &'a str)> {
    lines
        .next_line()?
        .ok_or_else(|| format_err(path, format!("truncated: the file ends before {what} {i}")))
}

/// `x y z [extras]`: the first three numbers; per-vertex normals, colours or texture
/// coordinates after them are skipped.
fn parse_vertex(text: &str, no: usize, path: &Path) -> Result<[f32; 3]> {
    let mut toks = text.split_ascii_whitespace();
    let mut v = [0f32; 3];
    for c in &mut v {
        let tok = toks.next().ok_or_else(|| {
            format_err(path, format!("line {no}: a vertex needs three coordinates"))
        })?;
        *c = tok.parse::<f32>().map_err(|_| {
            format_err(
                path,
                format!("line {no}: `{}` is not a number", clip(tok, 40)),
            )
        })?;
    }
    Ok(v)
}

/// `n i0 ... i(n-1) [colour]` into `corners` (cleared first).
fn parse_face(
    text: &str,
    no: usize,
    n_vertices: usize,
    corners: &mut Vec<u32>,
    path: &Path,
) -> Result<()> {
    corners.clear();
    let mut toks = text.split_ascii_whitespace();
    let n_tok = toks.next().unwrap_or("");
    let n = parse_index(n_tok).ok_or_else(|| {
        format_err(
            path,
            format!(
                "line {no}: a face must start with its number of corners, found `{}`",
                clip(n_tok, 40)
            ),
        )
    })?;
    // Each corner must be on the line, so this loop is bounded by its length.
    for k in 0..n {
        let tok = toks.next().ok_or_else(|| {
            format_err(
                path,
                format!("line {no}: the face declares {n} corners but lists {k}"),
            )
        })?;
        let index = parse_index(tok)
            .filter(|&i| i < n_vertices)
            .ok_or_else(|| {
                format_err(
                    path,
                    format!(
                        "line {no}: vertex index `{}` is not in 0..{n_vertices}",
                        clip(tok, 40)
                    ),
                )
            })?;
        // Below `n_vertices`, which fits a u32 (checked by the caller).
        corners.push(index as u32);
    }
    // What follows the corners is an optional colour: not ours to read.
    Ok(())
}

/// Writes `mesh` (validated by the caller) as OFF text.
pub(super) fn write(w: &mut impl Write, mesh: &TriMesh, path: &Path) -> Result<()> {
    let io = |e| Error::io(path, e);
    writeln!(w, "OFF\n# written by gascn").map_err(io)?;
    writeln!(w, "{} {} 0", mesh.vertices.len(), mesh.triangles.len()).map_err(io)?;
    // `{}` on f32 prints the shortest text that parses back to the same value.
    for [x, y, z] in &mesh.vertices {
        writeln!(w, "{x} {y} {z}").map_err(io)?;
    }
    for [a, b, c] in &mesh.triangles {
        writeln!(w, "3 {a} {b} {c}").map_err(io)?;
    }
    Ok(())
}
