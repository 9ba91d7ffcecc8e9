//! Wavefront OBJ: geometric vertices (`v`) and polygonal faces (`f`); every other statement is
//! skipped.
//!
//! Accepted: `v x y z [w]` with any further columns (vertex colours) ignored, and `w` ignored as
//! the spec allows for non-rational geometry; `f` with `i`, `i/t`, `i//n` or `i/t/n` corners,
//! negative indices counted back from the last vertex defined so far, and polygons of any size,
//! fan-triangulated. Lines may end in `\r\n`; a lone `\` at the end of a line continues it.
//! Positive indices may refer to vertices defined later in the file (some writers emit faces
//! first), so they are checked once the whole file is read; the error then names the line of the
//! largest offending index.

use super::{Fan, Location, ParseError, Text, finish, parse_f64, parse_i64, point, show};
use crate::math::Point3;
use crate::mesh::TriMesh;

/// Parses an OBJ file's bytes.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let mut t = Text::new(bytes);
    let mut vertices: Vec<Point3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    // The largest positive index that was beyond the vertices defined at its line, and that line.
    let mut forward: Option<(u64, usize)> = None;
    let mut any_token = false;

    loop {
        t.skip_space(false);
        if t.peek().is_none() {
            break;
        }
        any_token = true;
        let line = t.line;
        let keyword = t.word();
        match keyword {
            b"v" => {
                let mut xyz = [0.0f64; 3];
                for (k, c) in xyz.iter_mut().enumerate() {
                    let Some(tok) = next_in_statement(&mut t) else {
                        return Err(ParseError::Malformed {
                            at: Location::Line(line),
                            message: format!("vertex needs 3 coordinates, found {k}"),
                        });
                    };
                    *c = parse_f64(tok).ok_or_else(|| ParseError::Malformed {
                        at: t.at(),
                        message: format!("expected a vertex coordinate, found {}", show(tok)),
                    })?;
                }
                if vertices.len() >= u32::MAX as usize {
                    return Err(ParseError::Unsupported {
                        at: Location::Line(line),
                        what: "a mesh of more than 2^32 - 1 vertices".to_string(),
                    });
                }
                vertices.push(point(xyz[0], xyz[1], xyz[2], vertices.len(), Location::Line(line))?);
                skip_statement(&mut t);
            }
            b"f" => {
                let mut fan = Fan::new();
                let defined = vertices.len();
                while let Some(tok) = next_in_statement(&mut t) {
                    if tok[0] == b'#' {
                        break;
                    }
                    let index = corner_vertex(tok).ok_or_else(|| ParseError::Malformed {
                        at: t.at(),
                        message: format!(
                            "expected a face corner like `7` or `7/2/5`, found {}",
                            show(tok)
                        ),
                    })?;
                    let resolved = resolve(index, defined, t.at())?;
                    if resolved >= defined as u64 && forward.is_none_or(|(max, _)| resolved > max) {
                        forward = Some((resolved, t.line));
                    }
                    // `resolve` bounds the value by `u32::MAX`.
                    fan.push(resolved as u32, &mut faces);
                }
                if fan.len < 3 {
                    return Err(ParseError::Malformed {
                        at: Location::Line(line),
                        message: format!("face has {} vertices, at least 3 needed", fan.len),
                    });
                }
                skip_statement(&mut t);
            }
            _ => skip_statement(&mut t),
        }
    }

    if !any_token {
        return Err(ParseError::Empty);
    }
    if let Some((max, line)) = forward
        && max >= vertices.len() as u64
    {
        return Err(ParseError::IndexOutOfRange {
            at: Location::Line(line),
            index: max as i64 + 1,
            count: vertices.len(),
        });
    }
    finish(vertices, faces)
}

/// The vertex part of a face corner (`7`, `7/2`, `7//5`, `7/2/5`, `-1/...`), as written.
#[inline]
fn corner_vertex(tok: &[u8]) -> Option<i64> {
    let end = tok.iter().position(|&b| b == b'/').unwrap_or(tok.len());
    parse_i64(&tok[..end])
}

/// Turns a written index into a 0-based one. Negative indices count back from the `defined`
/// vertices so far; positive ones may point past them (checked at the end of the file).
#[inline]
fn resolve(index: i64, defined: usize, at: Location) -> Result<u64, ParseError> {
    let out_of_range = || ParseError::IndexOutOfRange { at, index, count: defined };
    if index > 0 {
        let i = (index - 1) as u64;
        if i > u64::from(u32::MAX) - 1 {
            return Err(out_of_range());
        }
        Ok(i)
    } else if index < 0 {
        let back = index.unsigned_abs();
        if back > defined as u64 {
            return Err(out_of_range());
        }
        Ok(defined as u64 - back)
    } else {
        Err(ParseError::Malformed {
            at,
            message: "vertex index 0 is invalid, obj indices start at 1".to_string(),
        })
    }
}

/// The next token of the current statement, following `\` line continuations.
#[inline]
fn next_in_statement<'a>(t: &mut Text<'a>) -> Option<&'a [u8]> {
    loop {
        let tok = t.token_in_line()?;
        if tok == b"\\" && continues(t) {
            t.skip_line();
            continue;
        }
        return Some(tok);
    }
}

/// After a `\` token: true when only blanks remain on the line, so the statement continues.
#[inline]
fn continues(t: &mut Text<'_>) -> bool {
    t.skip_blank();
    matches!(t.peek(), None | Some(b'\n'))
}

/// Skips to the start of the next statement, following continuation lines.
#[inline]
fn skip_statement(t: &mut Text<'_>) {
    loop {
        let start = t.pos;
        t.skip_line();
        // Did the line just skipped end in a `\` (before an optional `\r`)?
        let mut end = t.pos;
        if end > start && t.bytes[end - 1] == b'\n' {
            end -= 1;
        }
        while end > start && matches!(t.bytes[end - 1], b'\r' | b' ' | b'\t') {
            end -= 1;
        }
        if end > start && t.bytes[end - 1] == b'\\' && t.peek().is_some() {
            continue;
        }
        return;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::import::tests::{CUBE_OBJ, canonical, fuzz};

    fn err(src: &str) -> String {
        parse(src.as_bytes()).expect_err("should fail").to_string()
    }

    #[test]
    fn corner_forms_negative_indices_and_crlf() {
        let src = "mtllib cube.mtl\r\no cube\r\ng side\r\ns 1\r\nusemtl red\r\n\
                   v 0 0 0 1.0\r\nv 1 0 0 0.5 0.5 0.5\r\nv 1 1 0\r\nv 0 1 0\r\n\
                   vt 0 0\r\nvn 0 0 1\r\nvp 0.5\r\n\
                   f 1/1 2/1 3/1\r\nf -4//1 -2//1 -1//1\r\nf 1/1/1 3/1/1 4/1/1 # trailing\r\n\
                   l 1 2\r\np 3\r\ncurv 0 1 1 2\r\n";
        let mesh = parse(src.as_bytes()).expect("valid");
        assert_eq!(mesh.vertices.len(), 4);
        assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
    }

    #[test]
    fn quads_fan_like_the_reference_cube() {
        let mesh = parse(CUBE_OBJ.as_bytes()).expect("valid");
        assert_eq!(mesh.faces.len(), 12);
        assert_eq!(mesh.faces[0], [0, 3, 2]);
        assert_eq!(mesh.faces[1], [0, 2, 1]);
        // The same cube with relative indices gives the same triangles.
        let relative = CUBE_OBJ
            .lines()
            .map(|l| match l.strip_prefix("f ") {
                Some(rest) => {
                    let idx: Vec<String> = rest
                        .split(' ')
                        .map(|i| format!("{}//1", i.parse::<i64>().expect("index") - 9))
                        .collect();
                    format!("f {}", idx.join(" "))
                }
                None => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert_eq!(canonical(&parse(relative.as_bytes()).expect("valid")), canonical(&mesh));
    }

    #[test]
    fn polygons_line_continuation_and_forward_references() {
        let mesh = parse(b"f 1 2 3 \\\n 4 5\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1\nv 0 \\\r\n 0 1\n")
            .expect("valid");
        assert_eq!(mesh.vertices.len(), 5);
        assert_eq!(mesh.vertices[4], Point3::new(0.0, 0.0, 1.0));
        assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        // A continued comment does not swallow the statement after the continuation line.
        let mesh =
            parse(b"# note \\\ncontinued\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3").expect("valid");
        assert_eq!(mesh.faces.len(), 1);
    }

    #[test]
    fn repeated_indices_are_kept() {
        let mesh = parse(b"v 0 0 0\nv 1 0 0\nf 1 2 2\n").expect("valid");
        assert_eq!(mesh.faces, vec![[0, 1, 1]]);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"),
            "line 4: vertex index 4 is out of range for 3 vertices"
        );
        assert_eq!(
            err("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\nf 1 2 3\nf 7 1 2\n"),
            "line 4: vertex index 9 is out of range for 3 vertices"
        );
        assert_eq!(
            err("v 0 0 0\nv 1 0 0\nf -3 1 2\n"),
            "line 3: vertex index -3 is out of range for 2 vertices"
        );
        assert_eq!(
            err("v 0 0 0\nf 0 1 1\n"),
            "line 2: vertex index 0 is invalid, obj indices start at 1"
        );
        assert_eq!(err("v 0 0 0\n\nf 1 1\n"), "line 3: face has 2 vertices, at least 3 needed");
        assert_eq!(err("v 0 0\n"), "line 1: vertex needs 3 coordinates, found 2");
        assert_eq!(err("# c\nv 0 x 0\n"), "line 2: expected a vertex coordinate, found `x`");
        assert_eq!(
            err("v 0 0 0\nf 1 a 1\n"),
            "line 2: expected a face corner like `7` or `7/2/5`, found `a`"
        );
        assert_eq!(err("v 0 0 0\nv 1 nan 0\n"), "line 2: vertex 1 has a non-finite coordinate");
        assert_eq!(err("v 0 0 1e999\n"), "line 1: vertex 0 has a non-finite coordinate");
        assert_eq!(err("v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "no faces");
        assert_eq!(err("# only a comment\n"), "no faces");
        assert_eq!(err(""), "empty file");
        assert_eq!(
            err("v 0 0 0\nf 1 1 99999999999\n"),
            "line 2: vertex index 99999999999 is out of range for 1 vertex"
        );
    }

    #[test]
    fn survives_truncation_and_byte_flips() {
        fuzz(CUBE_OBJ.as_bytes(), parse);
        fuzz(b"v 0 0 0 \\\r\nv 1 0 0\nv 0 1 0\nf -1/1/1 -2//2 -3/3 \\\n 1\n", parse);
    }
}
