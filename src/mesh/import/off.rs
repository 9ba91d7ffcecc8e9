//! Object File Format (OFF) and its real-world variants.
//!
//! Layout, as text with `#` comments allowed anywhere:
//!
//! ```text
//! [ST][C][N][n]OFF            header keyword; optional (files without it start at the counts)
//! [dimension]                 only after `nOFF`; must be 3
//! V F [E]                     counts, on the header's line or the next; E is ignored
//! x y z [extra...]            V vertex lines; colours, normals, texture coordinates ignored
//! n i0 i1 ... [extra...]      F face lines, 0-based; a colour after the indices is ignored
//! ```
//!
//! Real files this accepts beyond the textbook: ModelNet40's header glued to the counts
//! (`OFF3514 3546 0`), the counts on the header's line (`OFF 8 6 0`), no header at all, and
//! polygons of any size (fan-triangulated). Each vertex and face is read from the start of its
//! line and the rest of that line is skipped, which is what makes the per-vertex and per-face
//! extras of `COFF`, `NOFF`, `STOFF` and friends harmless whatever the header says. `4OFF`
//! (homogeneous 4-D coordinates), `nOFF` with another dimension and `OFF BINARY` are refused.

use super::{
    Fan, Location, ParseError, Text, check_vertex_count, counted, finish, parse_f64, parse_u64,
    point, show,
};
use crate::math::Point3;
use crate::mesh::TriMesh;

/// Parses an OFF file's bytes.
pub fn parse(bytes: &[u8]) -> Result<TriMesh, ParseError> {
    let mut t = Text::new(bytes);
    let Some(first) = t.token(true) else {
        return Err(ParseError::Empty);
    };

    // The vertex count: glued to the header keyword, the token after it (or after an nOFF
    // dimension), or the first token of a file without a header.
    let vertex_tok: &[u8] = if first.iter().all(u8::is_ascii_digit) {
        first
    } else {
        let (glued, has_dimension) = header(first, t.at())?;
        let mut glued = (!glued.is_empty()).then_some(glued);
        if has_dimension {
            let tok = match glued.take() {
                Some(tok) => Some(tok),
                None => t.token(true),
            };
            if tok.and_then(parse_u64) != Some(3) {
                let what = match tok {
                    Some(tok) => format!("nOFF dimension {}, only 3 can be imported", show(tok)),
                    None => "nOFF file without its dimension".to_string(),
                };
                return Err(ParseError::Unsupported { at: t.at(), what });
            }
        }
        match glued {
            Some(tok) => tok,
            None => next_count(&mut t, "vertex count")?,
        }
    };
    if vertex_tok.eq_ignore_ascii_case(b"BINARY") {
        return Err(ParseError::Unsupported {
            at: t.at(),
            what: "binary off (`OFF BINARY`), convert it to ascii off".to_string(),
        });
    }
    let vertex_count = count(vertex_tok, "vertex count", t.at())?;
    let face_tok = next_count(&mut t, "face count")?;
    let declared_at = t.at();
    let face_count = count(face_tok, "face count", declared_at)?;
    // The edge count is optional and unused; take it only from the counts' own line.
    let _edges = t.token_in_line();
    t.skip_line();

    // Every vertex is at least three one-byte tokens and every face at least one (its corner
    // count), each followed by a separator except the last: bound the counts by that before
    // allocating for them. (A valid face has four tokens, but a too-short one deserves its own
    // error.)
    let available = t.remaining();
    let needed = (vertex_count.saturating_mul(3).saturating_add(face_count))
        .saturating_mul(2)
        .saturating_sub(1);
    if needed > available as u64 {
        return Err(ParseError::CountTooLarge {
            at: declared_at,
            declared: format!(
                "{} and {}",
                counted(vertex_count, "vertex", "vertices"),
                counted(face_count, "face", "faces")
            ),
            available,
        });
    }
    check_vertex_count(vertex_count, declared_at)?;
    if face_count == 0 {
        return Err(ParseError::NoFaces);
    }
    let vertex_count = vertex_count as usize;
    let face_count = face_count as usize;

    let mut vertices: Vec<Point3> = Vec::with_capacity(vertex_count);
    for v in 0..vertex_count {
        let mut xyz = [0.0f64; 3];
        for c in &mut xyz {
            let Some(tok) = t.token(true) else {
                return Err(ParseError::Truncated {
                    at: t.at(),
                    message: format!("vertex {v} of {vertex_count} is missing"),
                });
            };
            *c = parse_f64(tok).ok_or_else(|| ParseError::Malformed {
                at: t.at(),
                message: format!("expected a coordinate of vertex {v}, found {}", show(tok)),
            })?;
        }
        vertices.push(point(xyz[0], xyz[1], xyz[2], v, t.at())?);
        t.skip_line();
    }

    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(face_count.min(t.remaining() / 8));
    for f in 0..face_count {
        let missing = |at: Location| ParseError::Truncated {
            at,
            message: format!("face {f} of {face_count} is missing"),
        };
        let tok = t.token(true).ok_or_else(|| missing(t.at()))?;
        let line = t.at();
        let n = parse_u64(tok).ok_or_else(|| ParseError::Malformed {
            at: t.at(),
            message: format!("expected the vertex count of face {f}, found {}", show(tok)),
        })?;
        if n < 3 {
            return Err(ParseError::Malformed {
                at: t.at(),
                message: format!("face {f} has {n} vertices, at least 3 needed"),
            });
        }
        let mut fan = Fan::new();
        for _ in 0..n {
            let tok = t.token(true).ok_or_else(|| missing(line))?;
            let index = parse_u64(tok).ok_or_else(|| ParseError::Malformed {
                at: t.at(),
                message: format!("expected a vertex index of face {f}, found {}", show(tok)),
            })?;
            if index >= vertex_count as u64 {
                return Err(ParseError::IndexOutOfRange {
                    at: t.at(),
                    index: i64::try_from(index).unwrap_or(i64::MAX),
                    count: vertex_count,
                });
            }
            fan.push(index as u32, &mut faces);
        }
        // Indices may wrap onto following lines; skip the rest of the last one (face colours).
        t.skip_line();
    }
    finish(vertices, faces)
}

/// Checks the header keyword `[ST][C][N][4][n]OFF`. Returns what is glued after `OFF` (the
/// vertex count in ModelNet40's `OFF3514`, empty when nothing is) and whether an `n` prefix
/// announces a dimension before the counts.
fn header(tok: &[u8], at: Location) -> Result<(&[u8], bool), ParseError> {
    let mut rest = tok;
    let mut four = false;
    let mut dimension = false;
    for prefix in [&b"ST"[..], b"C", b"N", b"4", b"n"] {
        if let Some(r) = rest.strip_prefix(prefix) {
            four |= prefix == b"4";
            dimension |= prefix == b"n";
            rest = r;
        }
    }
    let bad_header = || ParseError::Malformed {
        at,
        message: format!(
            "expected an off header like `OFF` or the vertex count, found {}",
            show(tok)
        ),
    };
    let glued = rest.strip_prefix(b"OFF").ok_or_else(bad_header)?;
    if !glued.is_empty() && !glued[0].is_ascii_digit() {
        return Err(bad_header());
    }
    if four {
        return Err(ParseError::Unsupported {
            at,
            what: format!("4-dimensional off ({}), only 3-d meshes can be imported", show(tok)),
        });
    }
    Ok((glued, dimension))
}

/// The next token, which must exist, for a count named `what`.
fn next_count<'a>(t: &mut Text<'a>, what: &str) -> Result<&'a [u8], ParseError> {
    t.token(true).ok_or_else(|| ParseError::Truncated {
        at: t.at(),
        message: format!("the {what} is missing"),
    })
}

fn count(tok: &[u8], what: &str, at: Location) -> Result<u64, ParseError> {
    parse_u64(tok).ok_or_else(|| ParseError::Malformed {
        at,
        message: format!("expected the {what}, found {}", show(tok)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::import::tests::{CUBE_OFF, canonical, fuzz};

    const TRI: [[f64; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    fn ok(src: &str) -> TriMesh {
        parse(src.as_bytes()).unwrap_or_else(|e| panic!("{e} in:\n{src}"))
    }

    fn err(src: &str) -> String {
        parse(src.as_bytes()).expect_err("should fail").to_string()
    }

    fn assert_triangle(mesh: &TriMesh) {
        assert_eq!(mesh.faces, vec![[0, 1, 2]]);
        let got: Vec<[f64; 3]> = mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect();
        assert_eq!(got, TRI);
    }

    #[test]
    fn cube_quads() {
        let mesh = ok(CUBE_OFF);
        assert_eq!(mesh.vertices.len(), 8);
        assert_eq!(mesh.faces.len(), 12);
        // Counts on the header's line, comments and blank lines anywhere: the same cube.
        let messy = CUBE_OFF
            .replacen("OFF\n8 6 0\n", "# made by hand\n\nOFF 8 6 0 # counts\n\n# vertices\n", 1)
            .replace("4 2 3 7 6", "4 2 3 7 6 # top\n");
        assert_eq!(canonical(&ok(&messy)), canonical(&mesh));
    }

    #[test]
    fn real_world_variants() {
        let variants = [
            ("plain", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("glued modelnet header", "OFF3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("no header", "3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("counts on header line", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("no edge count", "OFF\n3 1\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("crlf", "OFF\r\n3 1 0\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n"),
            (
                "coff with rgba vertices",
                "COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n",
            ),
            ("noff with normals", "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"),
            (
                "cnoff",
                "CNOFF\n3 1 0\n0 0 0 0 0 1 0.1 0.2 0.3 1\n1 0 0 0 0 1 1 1 1 1\n0 1 0 0 0 1 0 0 0 1\n3 0 1 2\n",
            ),
            (
                "stoff with texture coords",
                "STOFF\n3 1 0\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n",
            ),
            ("face colour", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 0.8 0.1 0.1 1.0\n"),
            ("face colour ints", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n"),
            ("ndim 3", "nOFF\n3\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            (
                "comments everywhere",
                "# head\nOFF # keyword\n# counts next\n3 1 0 # counts\n# vertices\n0 0 0 # a\n\n1 0 0\n#\n0 1 0\n# faces\n3 0 1 2 # f\n# end",
            ),
            ("tabs and no final newline", "OFF\n3\t1\t0\n0\t0\t0\n1 0 0\n0 1 0\n3\t0 1 2"),
            ("bom", "\u{feff}OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            ("face wrapped over lines", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0\n1\n2\n"),
            ("exponents", "OFF\n3 1 0\n0e0 0 0\n1.0E+00 0 0\n0 1e-0 0\n3 0 1 2\n"),
        ];
        for (name, src) in variants {
            let mesh = parse(src.as_bytes()).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_triangle(&mesh);
        }
    }

    #[test]
    fn polygons_fan_and_repeats_are_kept() {
        let mesh = ok("OFF\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n5 0 1 2 3 4\n3 0 0 1\n");
        assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 0, 1]]);
    }

    #[test]
    fn refused_variants() {
        assert_eq!(
            err("4OFF\n3 1 0\n0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 2\n"),
            "line 1: unsupported 4-dimensional off (`4OFF`), only 3-d meshes can be imported"
        );
        assert_eq!(
            err("OFF BINARY\n"),
            "line 1: unsupported binary off (`OFF BINARY`), convert it to ascii off"
        );
        assert_eq!(
            err("nOFF\n4\n3 1 0\n"),
            "line 2: unsupported nOFF dimension `4`, only 3 can be imported"
        );
        assert_eq!(
            err("PLY\n3 1 0\n"),
            "line 1: expected an off header like `OFF` or the vertex count, found `PLY`"
        );
        assert_eq!(
            err("OFFX 3 1 0\n"),
            "line 1: expected an off header like `OFF` or the vertex count, found `OFFX`"
        );
    }

    #[test]
    fn absurd_counts_are_refused_before_allocating() {
        let start = std::time::Instant::now();
        assert_eq!(
            err("OFF\n1000000000000 1 0\n0 0 0\n"),
            "line 2: 1000000000000 vertices and 1 face declared, more than the 6 bytes that follow can hold"
        );
        assert_eq!(
            err("OFF18446744073709551615 18446744073709551615 0\n"),
            "line 1: 18446744073709551615 vertices and 18446744073709551615 faces declared, more than the 0 bytes that follow can hold"
        );
        assert_eq!(
            err("OFF\n3 1000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            "line 2: 3 vertices and 1000000 faces declared, more than the 26 bytes that follow can hold"
        );
        assert_eq!(
            err("OFF\n3 99999999999999999999 0\n"),
            "line 2: expected the face count, found `99999999999999999999`"
        );
        assert!(start.elapsed() < std::time::Duration::from_secs(1));
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"),
            "line 6: vertex index 3 is out of range for 3 vertices"
        );
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"),
            "line 4: vertex 1 has a non-finite coordinate"
        );
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 inf\n3 0 1 2\n"),
            "line 5: vertex 2 has a non-finite coordinate"
        );
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n"),
            "line 6: face 0 has 2 vertices, at least 3 needed"
        );
        assert_eq!(
            err("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1\n"),
            "line 7: file ends early, face 1 of 2 is missing"
        );
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 z\n3 0 1 2\n"),
            "line 5: expected a coordinate of vertex 2, found `z`"
        );
        assert_eq!(
            err("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n"),
            "line 6: expected a vertex index of face 0, found `-1`"
        );
        assert_eq!(err("OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n"), "no faces");
        assert_eq!(err("OFF\n"), "line 2: file ends early, the vertex count is missing");
        assert_eq!(err("# nothing\n"), "empty file");
    }

    #[test]
    fn survives_truncation_and_byte_flips() {
        fuzz(CUBE_OFF.as_bytes(), parse);
        fuzz(b"COFF4 2 0\n0 0 0 1 1 1\n1 0 0 1 1 1\n1 1 0 1 1 1\n0 1 0 1 1 1\n4 0 1 2 3 9 9 9\n3 0 0 0\n", parse);
    }
}
